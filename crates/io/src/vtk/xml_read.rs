//! Reading VTK XML point sets (`.vtu`, `.vtp`): ooze's own and other tools'.

use super::{bad, PointSet, VtkType};
use crate::frame::{FrameError, FrameMeta};
use ooze_sim::kernel::KernelKind;
use std::path::Path;

/// Reads a `.vtu` or `.vtp` point set: positions and point data (ASCII, base64 `binary`
/// or appended raw/base64 arrays; compressed files are refused by name) and the `TIME`
/// and `ooze_*` field data.
pub fn read_vtu(bytes: &[u8], path: &Path) -> Result<PointSet, FrameError> {
    let doc = Document::parse(bytes, path)?;
    let mut set = PointSet::default();
    let mut field: Vec<(String, f64)> = Vec::new();
    let mut section = Section::None;
    let mut pos = 0;
    while let Some((tag, end)) = next_tag(doc.xml, pos, path)? {
        pos = end;
        let name = tag
            .split(|c: char| c.is_whitespace() || c == '/')
            .next()
            .unwrap_or("");
        if let Some(s) = Section::opened_by(name, tag) {
            section = s;
        } else if Section::closed_by(name) {
            section = Section::None;
        } else if name == "DataArray" && section.is_read() {
            let array = doc.read_array(tag, &mut pos, section)?;
            array.store(section, doc.n, &mut set, &mut field, path)?;
        }
    }
    if set.positions.len() != doc.n {
        return Err(bad(path, "no <Points> array"));
    }
    set.time = field_value(&field, "TIME");
    set.meta = ooze_meta(&field, set.time);
    Ok(set)
}

/// The part of the document an array belongs to.
#[derive(Clone, Copy, PartialEq)]
enum Section {
    None,
    Points,
    PointData,
    FieldData,
    /// Cells and cell data: skipped.
    Other,
}

impl Section {
    /// The section a start tag opens (a self-closing one opens nothing).
    fn opened_by(name: &str, tag: &str) -> Option<Section> {
        if tag.ends_with('/') {
            return None;
        }
        Some(match name {
            "Points" => Section::Points,
            "PointData" => Section::PointData,
            "FieldData" => Section::FieldData,
            "CellData" | "Cells" | "Verts" | "Lines" | "Strips" | "Polys" => Section::Other,
            _ => return None,
        })
    }

    fn closed_by(name: &str) -> bool {
        matches!(
            name,
            "/Points"
                | "/PointData"
                | "/CellData"
                | "/Cells"
                | "/FieldData"
                | "/Verts"
                | "/Lines"
                | "/Strips"
                | "/Polys"
        )
    }

    fn is_read(self) -> bool {
        matches!(
            self,
            Section::Points | Section::PointData | Section::FieldData
        )
    }
}

/// The next tag at or after `pos`: its text between `<` and `>`, and the position after it.
fn next_tag<'a>(
    xml: &'a str,
    pos: usize,
    path: &Path,
) -> Result<Option<(&'a str, usize)>, FrameError> {
    let Some(lt) = xml[pos..].find('<') else {
        return Ok(None);
    };
    let start = pos + lt;
    let end = start
        + xml[start..]
            .find('>')
            .ok_or_else(|| bad(path, "unterminated tag"))?;
    Ok(Some((&xml[start + 1..end], end + 1)))
}

/// The document's XML text and the file-wide facts its arrays are decoded with.
struct Document<'a> {
    xml: &'a str,
    path: &'a Path,
    little: bool,
    header64: bool,
    /// The raw bytes after `<AppendedData ...>_`, and whether they are base64.
    appended: Option<(&'a [u8], bool)>,
    /// Points in the piece.
    n: usize,
}

impl<'a> Document<'a> {
    fn parse(bytes: &'a [u8], path: &'a Path) -> Result<Self, FrameError> {
        let xml_end = find_bytes(bytes, b"<AppendedData").unwrap_or(bytes.len());
        let xml = std::str::from_utf8(&bytes[..xml_end])
            .map_err(|_| bad(path, "the XML part is not UTF-8 text"))?;
        let head_end = xml.find("?>").map_or(0, |i| i + 2);
        let root_start = xml[head_end..]
            .find("<VTKFile")
            .ok_or_else(|| bad(path, "no <VTKFile> element: not a VTK XML file"))?
            + head_end;
        let root = &xml[root_start..root_start + xml[root_start..].find('>').unwrap_or(0)];
        if let Some(c) = attr(root, "compressor") {
            return Err(bad(
                path,
                format!("compressed VTK XML ({c}) is not supported; save it uncompressed (ParaView: Data Mode binary or appended, no compression)"),
            ));
        }
        let appended = if xml_end < bytes.len() {
            Some(appended_block(bytes, xml_end, path)?)
        } else {
            None
        };
        let piece = xml
            .find("<Piece")
            .ok_or_else(|| bad(path, "no <Piece> element"))?;
        let piece_tag = &xml[piece..piece + xml[piece..].find('>').unwrap_or(0)];
        let n: usize = attr(piece_tag, "NumberOfPoints")
            .and_then(|v| v.trim().parse().ok())
            .ok_or_else(|| bad(path, "<Piece> has no NumberOfPoints"))?;
        Ok(Document {
            xml,
            path,
            little: attr(root, "byte_order") != Some("BigEndian"),
            header64: attr(root, "header_type") == Some("UInt64"),
            appended,
            n,
        })
    }

    /// Bytes of a binary block's length header.
    fn header_len(&self) -> usize {
        if self.header64 {
            8
        } else {
            4
        }
    }

    /// Reads the `<DataArray>` whose start tag is `tag`; `pos` moves past its inline text.
    fn read_array(
        &self,
        tag: &str,
        pos: &mut usize,
        section: Section,
    ) -> Result<Array, FrameError> {
        let path = self.path;
        let name = attr(tag, "Name").unwrap_or("").to_string();
        let ty_name = attr(tag, "type").unwrap_or("");
        let ty = VtkType::from_vtk_name(ty_name).ok_or_else(|| {
            bad(
                path,
                format!(
                    "array `{name}` has type `{ty_name}`, which is not a number type ooze reads"
                ),
            )
        })?;
        let comps: usize = attr(tag, "NumberOfComponents")
            .and_then(|v| v.parse().ok())
            .unwrap_or(1);
        let inline = if tag.ends_with('/') {
            ""
        } else {
            let close = self.xml[*pos..]
                .find("</DataArray>")
                .ok_or_else(|| bad(path, format!("array `{name}` is not closed")))?;
            let text = &self.xml[*pos..*pos + close];
            *pos += close;
            text
        };
        let tuples = match section {
            Section::FieldData => attr(tag, "NumberOfTuples")
                .and_then(|v| v.parse().ok())
                .unwrap_or(1),
            _ => self.n,
        };
        let expected = tuples * comps;
        let values = match attr(tag, "format").unwrap_or("ascii") {
            "ascii" => ascii_values(inline, &name, path)?,
            "binary" => {
                let raw = base64_decode(inline.trim())
                    .ok_or_else(|| bad(path, format!("array `{name}`: bad base64 data")))?;
                decode_block(
                    raw.get(self.header_len()..).unwrap_or(&[]),
                    ty,
                    self.little,
                    expected,
                )
                .ok_or_else(|| bad(path, format!("array `{name}` is short")))?
            }
            "appended" => self.appended_values(tag, &name, ty, comps, expected)?,
            other => return Err(bad(path, format!("array `{name}` has format `{other}`"))),
        };
        if values.len() < expected {
            return Err(FrameError::Truncated {
                path: path.to_path_buf(),
                expected: self.n,
                found: values.len() / comps.max(1),
            });
        }
        Ok(Array {
            name,
            comps,
            expected,
            values,
        })
    }

    /// The values of an array stored in the `<AppendedData>` block at its `offset`.
    fn appended_values(
        &self,
        tag: &str,
        name: &str,
        ty: VtkType,
        comps: usize,
        expected: usize,
    ) -> Result<Vec<f64>, FrameError> {
        let path = self.path;
        let (data, base64) = self.appended.ok_or_else(|| {
            bad(
                path,
                format!("array `{name}` is appended but there is no <AppendedData>"),
            )
        })?;
        let offset: usize = attr(tag, "offset")
            .and_then(|v| v.trim().parse().ok())
            .ok_or_else(|| bad(path, format!("array `{name}` has no offset")))?;
        if base64 {
            return Err(bad(
                path,
                "base64-encoded <AppendedData> is not supported; use raw or inline binary",
            ));
        }
        let block =
            data.get(offset + self.header_len()..)
                .ok_or_else(|| FrameError::Truncated {
                    path: path.to_path_buf(),
                    expected: self.n,
                    found: 0,
                })?;
        decode_block(block, ty, self.little, expected).ok_or(FrameError::Truncated {
            path: path.to_path_buf(),
            expected: self.n,
            found: block.len() / (ty.size() * comps.max(1)),
        })
    }
}

/// The bytes after the `_` marker of the `<AppendedData>` tag at `start`, and whether
/// its encoding is base64.
fn appended_block<'a>(
    bytes: &'a [u8],
    start: usize,
    path: &Path,
) -> Result<(&'a [u8], bool), FrameError> {
    let tag_end = find_bytes(&bytes[start..], b">")
        .ok_or_else(|| bad(path, "unterminated <AppendedData>"))?
        + start;
    let tag = String::from_utf8_lossy(&bytes[start..tag_end]).into_owned();
    let base64 = attr(&tag, "encoding").unwrap_or("raw") == "base64";
    let data = find_bytes(&bytes[tag_end..], b"_")
        .ok_or_else(|| bad(path, "<AppendedData> without its `_` marker"))?
        + tag_end
        + 1;
    Ok((&bytes[data..], base64))
}

/// One decoded `<DataArray>`.
struct Array {
    name: String,
    comps: usize,
    /// Values the array must hold: tuples times components.
    expected: usize,
    values: Vec<f64>,
}

impl Array {
    /// Puts the array where its section says: the positions, a point array, or a field value.
    fn store(
        self,
        section: Section,
        n: usize,
        set: &mut PointSet,
        field: &mut Vec<(String, f64)>,
        path: &Path,
    ) -> Result<(), FrameError> {
        match section {
            Section::Points => {
                if self.comps != 3 {
                    return Err(bad(path, "the points do not have 3 components"));
                }
                set.positions = self
                    .values
                    .chunks_exact(3)
                    .take(n)
                    .map(|c| [c[0] as f32, c[1] as f32, c[2] as f32])
                    .collect();
            }
            Section::PointData => set.arrays.push((
                self.name,
                self.comps,
                self.values[..self.expected]
                    .iter()
                    .map(|&v| v as f32)
                    .collect(),
            )),
            _ => {
                if let Some(&v) = self.values.first() {
                    field.push((self.name, v));
                }
            }
        }
        Ok(())
    }
}

/// The first value of the field-data array `name`.
fn field_value(field: &[(String, f64)], name: &str) -> Option<f64> {
    field.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
}

/// ooze's header values from the field data, when the file carries them.
fn ooze_meta(field: &[(String, f64)], time: Option<f64>) -> Option<FrameMeta> {
    let get = |name: &str| field_value(field, name);
    let (h, spacing, rho0) = (get("ooze_h")?, get("ooze_spacing")?, get("ooze_rho0")?);
    Some(FrameMeta {
        frame: get("ooze_frame").unwrap_or(0.0) as u32,
        time: time.unwrap_or(0.0),
        kernel: if get("ooze_kernel") == Some(1.0) {
            KernelKind::WendlandC2
        } else {
            KernelKind::CubicSpline
        },
        h: h as f32,
        spacing: spacing as f32,
        rho0: rho0 as f32,
    })
}

fn ascii_values(text: &str, name: &str, path: &Path) -> Result<Vec<f64>, FrameError> {
    text.split_whitespace()
        .map(|t| t.parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad(path, format!("array `{name}`: a value is not a number")))
}

/// The value of attribute `name` in a tag's text.
fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let mut rest = tag;
    loop {
        let i = rest.find(name)?;
        let before = rest[..i].chars().last();
        let after = &rest[i + name.len()..];
        let after_t = after.trim_start();
        if before.is_some_and(|c| c.is_whitespace()) && after_t.starts_with('=') {
            let v = after_t[1..].trim_start();
            // XML quotes values with `"` or `'`; anything else (fuzzing: a multi-byte
            // character, which the slice below split) is no value.
            let q = v.chars().next().filter(|&q| q == '"' || q == '\'')?;
            let v = &v[1..];
            return v.find(q).map(|e| &v[..e]);
        }
        rest = after;
    }
}

pub(super) fn base64_decode(s: &str) -> Option<Vec<u8>> {
    let val = |c: u8| -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => (c - b'A') as u32,
            b'a'..=b'z' => (c - b'a') as u32 + 26,
            b'0'..=b'9' => (c - b'0') as u32 + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        })
    };
    let clean: Vec<u8> = s
        .bytes()
        .filter(|b| !b.is_ascii_whitespace() && *b != b'=')
        .collect();
    let mut out = Vec::with_capacity(clean.len() * 3 / 4);
    for chunk in clean.chunks(4) {
        let mut acc = 0u32;
        for (i, &c) in chunk.iter().enumerate() {
            acc |= val(c)? << (18 - 6 * i);
        }
        let bytes = acc.to_be_bytes();
        out.extend_from_slice(&bytes[1..chunk.len().max(1)]);
    }
    Some(out)
}

fn decode_block(b: &[u8], ty: VtkType, little: bool, count: usize) -> Option<Vec<f64>> {
    let s = ty.size();
    if b.len() < count * s {
        return None;
    }
    Some(
        b[..count * s]
            .chunks_exact(s)
            .map(|c| ty.decode(c, little))
            .collect(),
    )
}

fn find_bytes(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}
