//! A PLY reader for any file: ASCII, binary little- or big-endian; every numeric type of
//! the format (`char`/`int8` .. `double`/`float64`), scalar and list properties, elements
//! in any order. A property of an unknown type is refused by name.
//!
//! The whole file is read into memory and each requested column decoded directly from the
//! bytes (no per-row allocation), so a 1M-particle frame reads in a fraction of a second.

use std::path::{Path, PathBuf};

/// A PLY scalar type: the scalar type the PLY and VTK readers share (PLY has no 64-bit
/// integers).
pub(crate) use crate::scalar::Scalar as PlyType;

impl PlyType {
    /// Parses a type name, both spellings (`uchar` and `uint8`, `float` and `float32`, ...).
    pub fn from_ply_name(name: &str) -> Option<PlyType> {
        Some(match name {
            "char" | "int8" => PlyType::I8,
            "uchar" | "uint8" => PlyType::U8,
            "short" | "int16" => PlyType::I16,
            "ushort" | "uint16" => PlyType::U16,
            "int" | "int32" => PlyType::I32,
            "uint" | "uint32" => PlyType::U32,
            "float" | "float32" => PlyType::F32,
            "double" | "float64" => PlyType::F64,
            _ => return None,
        })
    }
}

/// One property of an element.
#[derive(Clone, Debug, PartialEq)]
pub enum PropertyKind {
    Scalar(PlyType),
    /// `property list COUNT ITEM name`.
    List(PlyType, PlyType),
}

#[derive(Clone, Debug, PartialEq)]
pub struct PlyProperty {
    pub name: String,
    pub kind: PropertyKind,
}

#[derive(Clone, Debug, PartialEq)]
pub struct PlyElement {
    pub name: String,
    pub count: usize,
    pub properties: Vec<PlyProperty>,
}

impl PlyElement {
    /// The property called `name`.
    pub fn property(&self, name: &str) -> Option<&PlyProperty> {
        self.properties.iter().find(|p| p.name == name)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlyFormat {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

/// A parsed header.
#[derive(Clone, Debug, PartialEq)]
pub struct PlyHeader {
    pub format: PlyFormat,
    pub comments: Vec<String>,
    pub elements: Vec<PlyElement>,
}

impl PlyHeader {
    /// The element called `name`.
    pub fn element(&self, name: &str) -> Option<&PlyElement> {
        self.elements.iter().find(|e| e.name == name)
    }
}

/// A decoded column.
#[derive(Clone, Debug, PartialEq)]
pub enum Column {
    Scalar(Vec<f64>),
    /// Row `i` holds `values[offsets[i]..offsets[i + 1]]`.
    List {
        offsets: Vec<usize>,
        values: Vec<i64>,
    },
}

/// The requested columns of a file: `(element, property) -> column`.
#[derive(Clone, Debug, Default)]
pub struct PlyColumns {
    columns: Vec<(String, String, Column)>,
}

impl PlyColumns {
    /// The column of `element`'s `property`, if it was requested and exists.
    pub fn get(&self, element: &str, property: &str) -> Option<&Column> {
        self.columns
            .iter()
            .find(|(e, p, _)| e == element && p == property)
            .map(|(_, _, c)| c)
    }

    /// A scalar column.
    pub fn scalar(&self, element: &str, property: &str) -> Option<&[f64]> {
        match self.get(element, property)? {
            Column::Scalar(v) => Some(v),
            Column::List { .. } => None,
        }
    }

    /// Takes a scalar column out.
    pub fn take_scalar(&mut self, element: &str, property: &str) -> Option<Vec<f64>> {
        let i = self.columns.iter().position(|(e, p, c)| {
            e == element && p == property && matches!(c, Column::Scalar(_))
        })?;
        match self.columns.swap_remove(i).2 {
            Column::Scalar(v) => Some(v),
            Column::List { .. } => None,
        }
    }
}

/// Why a PLY file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum PlyError {
    #[error("{path}: not a valid PLY file: {message}")]
    Header { path: PathBuf, message: String },
    #[error("{path}: property `{property}` of element `{element}` has type `{type_name}`, which PLY does not define (expected char, uchar, short, ushort, int, uint, float, double or int8 .. float64)")]
    UnknownType {
        path: PathBuf,
        element: String,
        property: String,
        type_name: String,
    },
    #[error(
        "{path}: truncated or corrupt `{element}` data (header promises {expected}, {message})"
    )]
    Truncated {
        path: PathBuf,
        element: String,
        expected: usize,
        /// Whole rows of the element the file holds.
        found: usize,
        message: String,
    },
}

/// Parses the header; returns it and the offset of the first payload byte.
pub fn parse_header(bytes: &[u8], path: &Path) -> Result<(PlyHeader, usize), PlyError> {
    let bad = |message: String| PlyError::Header {
        path: path.to_path_buf(),
        message,
    };
    let (text, body) = header_text(bytes).map_err(|m| bad(m.into()))?;
    let mut lines = text.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err(bad("the first line is not `ply`".into()));
    }
    let mut format = None;
    let mut comments = Vec::new();
    let mut elements: Vec<PlyElement> = Vec::new();
    for line in lines {
        let line = line.trim();
        let mut words = line.split_whitespace();
        match words.next() {
            None => {}
            Some("format") => {
                format = Some(match words.next() {
                    Some("ascii") => PlyFormat::Ascii,
                    Some("binary_little_endian") => PlyFormat::BinaryLittleEndian,
                    Some("binary_big_endian") => PlyFormat::BinaryBigEndian,
                    other => return Err(bad(format!("unknown format {other:?}"))),
                })
            }
            Some("comment") | Some("obj_info") => {
                comments.push(line.split_once(' ').map_or("", |x| x.1).trim().to_string())
            }
            Some("element") => elements.push(element_line(line, words, &elements).map_err(bad)?),
            Some("property") => {
                let element = elements
                    .last_mut()
                    .ok_or_else(|| bad(format!("`{line}` before any element")))?;
                let property = property_line(line, words.collect(), element, path)?;
                element.properties.push(property);
            }
            Some(other) => return Err(bad(format!("unknown header keyword `{other}`"))),
        }
    }
    let format = format.ok_or_else(|| bad("no `format` line".into()))?;
    // Rows without properties take no bytes, so nothing bounds their count by the file's
    // size (fuzzing: `element vex 8000001000000010` alone looped for 8e15 rows).
    if let Some(e) = elements
        .iter()
        .find(|e| e.count > 0 && e.properties.is_empty())
    {
        return Err(bad(format!(
            "element `{}` has {} rows but no properties",
            e.name, e.count
        )));
    }
    Ok((
        PlyHeader {
            format,
            comments,
            elements,
        },
        body,
    ))
}

/// The header's text (up to `end_header`) and the offset of the first payload byte.
fn header_text(bytes: &[u8]) -> Result<(&str, usize), &'static str> {
    let end = find(bytes, b"end_header").ok_or("no `end_header` line")?;
    let mut body = end + b"end_header".len();
    // The header ends with the newline after end_header (\n or \r\n).
    if bytes.get(body) == Some(&b'\r') {
        body += 1;
    }
    if bytes.get(body) == Some(&b'\n') {
        body += 1;
    }
    let text = std::str::from_utf8(&bytes[..end]).map_err(|_| "the header is not ASCII text")?;
    Ok((text, body))
}

/// An `element NAME COUNT` line (`words` after the keyword); a name declared before is
/// refused.
fn element_line<'a>(
    line: &str,
    mut words: impl Iterator<Item = &'a str>,
    elements: &[PlyElement],
) -> Result<PlyElement, String> {
    let name = words.next().ok_or_else(|| format!("bad line `{line}`"))?;
    let count = words
        .next()
        .and_then(|c| c.parse().ok())
        .ok_or_else(|| format!("bad element count in `{line}`"))?;
    // Readers look elements and properties up by name (fuzzing found two
    // `element vertex` lines read as columns of different lengths).
    if elements.iter().any(|e| e.name == name) {
        return Err(format!("element `{name}` is declared twice"));
    }
    Ok(PlyElement {
        name: name.to_string(),
        count,
        properties: Vec::new(),
    })
}

/// A `property TYPE NAME` or `property list COUNT ITEM NAME` line (`w`: the words after
/// the keyword) of `element`; a name declared before is refused.
fn property_line(
    line: &str,
    w: Vec<&str>,
    element: &PlyElement,
    path: &Path,
) -> Result<PlyProperty, PlyError> {
    let bad = |message: String| PlyError::Header {
        path: path.to_path_buf(),
        message,
    };
    let ty = |name: &str, prop: &str| {
        PlyType::from_ply_name(name).ok_or_else(|| PlyError::UnknownType {
            path: path.to_path_buf(),
            element: element.name.clone(),
            property: prop.to_string(),
            type_name: name.to_string(),
        })
    };
    let property = match w[..] {
        ["list", c, i, name] => PlyProperty {
            name: name.to_string(),
            kind: PropertyKind::List(ty(c, name)?, ty(i, name)?),
        },
        [t, name] if t != "list" => PlyProperty {
            name: name.to_string(),
            kind: PropertyKind::Scalar(ty(t, name)?),
        },
        _ => return Err(bad(format!("bad property line `{line}`"))),
    };
    if element.property(&property.name).is_some() {
        return Err(bad(format!(
            "property `{}` of element `{}` is declared twice",
            property.name, element.name
        )));
    }
    Ok(property)
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    // The header is short; stop looking after 1 MB.
    let hay = &hay[..hay.len().min(1 << 20)];
    hay.windows(needle.len()).position(|w| w == needle)
}

/// Reads the header and the columns named in `wanted` (`(element, properties)`); elements
/// and properties not named are skipped. Every element is decoded in file order, so any
/// element may come before the ones wanted.
pub fn read_columns(
    bytes: &[u8],
    path: &Path,
    wanted: &[(&str, &[&str])],
) -> Result<(PlyHeader, PlyColumns), PlyError> {
    let (header, start) = parse_header(bytes, path)?;
    let mut out = PlyColumns::default();
    let mut pos = start;
    let mut ascii = AsciiTokens { bytes, pos: start };
    for element in &header.elements {
        let mut rows = Rows {
            element,
            path,
            // Every row takes at least one byte, so no element holds more rows than the
            // file has bytes: a header's count alone never makes the reader allocate.
            cols: empty_columns(element, wanted, element.count.min(bytes.len())),
        };
        match header.format {
            PlyFormat::Ascii => rows.read_ascii(&mut ascii)?,
            PlyFormat::BinaryLittleEndian | PlyFormat::BinaryBigEndian => {
                let little = header.format == PlyFormat::BinaryLittleEndian;
                match fixed_stride(element) {
                    Some(stride) => rows.read_fixed(bytes, &mut pos, little, stride)?,
                    None => rows.read_variable(bytes, &mut pos, little)?,
                }
            }
        }
        for (p, col) in element.properties.iter().zip(rows.cols) {
            if let Some(c) = col {
                out.columns.push((element.name.clone(), p.name.clone(), c));
            }
        }
    }
    Ok((header, out))
}

/// An empty column for each property of `element` named in `wanted`, `None` for the rest.
fn empty_columns(
    element: &PlyElement,
    wanted: &[(&str, &[&str])],
    capacity: usize,
) -> Vec<Option<Column>> {
    element
        .properties
        .iter()
        .map(|p| {
            let want = wanted
                .iter()
                .any(|(e, props)| *e == element.name && props.contains(&p.name.as_str()));
            want.then(|| match p.kind {
                PropertyKind::Scalar(_) => Column::Scalar(Vec::with_capacity(capacity)),
                PropertyKind::List(..) => Column::List {
                    offsets: vec![0],
                    values: Vec::new(),
                },
            })
        })
        .collect()
}

/// The bytes of one row when every property is a scalar; `None` with a list property.
fn fixed_stride(element: &PlyElement) -> Option<usize> {
    element
        .properties
        .iter()
        .map(|p| match p.kind {
            PropertyKind::Scalar(t) => Some(t.size()),
            PropertyKind::List(..) => None,
        })
        .sum()
}

/// Decodes one element's rows into its wanted columns.
struct Rows<'a> {
    element: &'a PlyElement,
    path: &'a Path,
    cols: Vec<Option<Column>>,
}

/// The error for `element`'s data cut or corrupt after `found` whole rows.
fn truncated(element: &PlyElement, path: &Path, found: usize, message: String) -> PlyError {
    PlyError::Truncated {
        path: path.to_path_buf(),
        element: element.name.clone(),
        expected: element.count,
        found,
        message,
    }
}

impl Rows<'_> {
    fn read_ascii(&mut self, ascii: &mut AsciiTokens) -> Result<(), PlyError> {
        let missing = |row: usize, name: &str| {
            format!("row {row} property `{name}` is missing or not a number")
        };
        for row in 0..self.element.count {
            for k in 0..self.element.properties.len() {
                self.read_value(k, row, &mut |_| ascii.next_number(), missing)?;
            }
        }
        Ok(())
    }

    /// Rows of scalars only: each wanted column decoded with a stride.
    fn read_fixed(
        &mut self,
        bytes: &[u8],
        pos: &mut usize,
        little: bool,
        stride: usize,
    ) -> Result<(), PlyError> {
        let len = stride * self.element.count;
        let held = bytes.len().saturating_sub(*pos);
        if held < len {
            return Err(truncated(
                self.element,
                self.path,
                held / stride.max(1),
                format!("the file holds {held} of {len} bytes"),
            ));
        }
        let rows = &bytes[*pos..*pos + len];
        let mut offset = 0;
        for (p, col) in self.element.properties.iter().zip(&mut self.cols) {
            let PropertyKind::Scalar(t) = p.kind else {
                unreachable!("a fixed stride has scalar properties only")
            };
            if let Some(Column::Scalar(v)) = col {
                v.extend(
                    rows.chunks_exact(stride.max(1))
                        .map(|r| t.decode(&r[offset..], little)),
                );
            }
            offset += t.size();
        }
        *pos += len;
        Ok(())
    }

    /// Rows with list properties: decoded value by value.
    fn read_variable(
        &mut self,
        bytes: &[u8],
        pos: &mut usize,
        little: bool,
    ) -> Result<(), PlyError> {
        let ends = |row: usize, _: &str| format!("the file ends in row {row}");
        for row in 0..self.element.count {
            for k in 0..self.element.properties.len() {
                let mut take = |t: PlyType| {
                    let b = bytes.get(*pos..*pos + t.size())?;
                    *pos += t.size();
                    Some(t.decode(b, little))
                };
                self.read_value(k, row, &mut take, ends)?;
            }
        }
        Ok(())
    }

    /// Reads property `k` of row `row` with `next` (which decodes one value of a type, or
    /// `None` where the data ends or is not a number: the error `missing(row, property)`),
    /// keeping it when its column is wanted.
    fn read_value(
        &mut self,
        k: usize,
        row: usize,
        next: &mut impl FnMut(PlyType) -> Option<f64>,
        missing: fn(usize, &str) -> String,
    ) -> Result<(), PlyError> {
        let property = &self.element.properties[k];
        let (element, path) = (self.element, self.path);
        let mut next = |t: PlyType| {
            next(t).ok_or_else(|| truncated(element, path, row, missing(row, &property.name)))
        };
        match (&property.kind, &mut self.cols[k]) {
            (PropertyKind::Scalar(t), Some(Column::Scalar(v))) => v.push(next(*t)?),
            (PropertyKind::Scalar(t), _) => {
                next(*t)?;
            }
            (PropertyKind::List(c, i), col) => {
                let n = next(*c)?;
                if !(n >= 0.0 && n.fract() == 0.0) {
                    let message = format!("row {row}: list length {n}");
                    return Err(truncated(element, path, row, message));
                }
                for _ in 0..n as usize {
                    let v = next(*i)?;
                    if let Some(Column::List { values, .. }) = col {
                        values.push(v as i64);
                    }
                }
                if let Some(Column::List { offsets, values }) = col {
                    offsets.push(values.len());
                }
            }
        }
        Ok(())
    }
}

struct AsciiTokens<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl AsciiTokens<'_> {
    fn next_number(&mut self) -> Option<f64> {
        let b = self.bytes;
        while self.pos < b.len() && b[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        let start = self.pos;
        while self.pos < b.len() && !b[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        std::str::from_utf8(&b[start..self.pos]).ok()?.parse().ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(format: &str, props: &str, count: usize) -> Vec<u8> {
        format!("ply\nformat {format} 1.0\ncomment hi there\nelement vertex {count}\n{props}end_header\n")
            .into_bytes()
    }

    /// Found by fuzzing (fuzz/corpus/ply/crash-duplicate-vertex-element.ply): two `vertex`
    /// elements gave x, y and z columns of different lengths and the mesh reader indexed
    /// past one. A name declared twice is refused, naming it.
    #[test]
    fn an_element_or_property_declared_twice_is_refused_by_name() {
        let p = Path::new("twice.ply");
        let twice = b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nelement vertex 1\nproperty float y\nend_header\n0\n1\n2\n";
        let e = parse_header(twice, p).unwrap_err().to_string();
        assert!(
            e.contains("twice.ply") && e.contains("element `vertex` is declared twice"),
            "{e}"
        );
        let twice = header("ascii", "property float x\nproperty float x\n", 1);
        let e = parse_header(&twice, p).unwrap_err().to_string();
        assert!(
            e.contains("property `x` of element `vertex` is declared twice"),
            "{e}"
        );
    }

    /// Found by fuzzing (fuzz/corpus/ply/timeout-element-without-properties.ply): an element
    /// of 8e15 rows and no properties took no bytes per row and looped; it is refused.
    #[test]
    fn an_element_with_rows_but_no_properties_is_refused() {
        let p = Path::new("empty.ply");
        let bytes = b"ply\nformat ascii 1.0\nelement vex 8000001000000010\nelement vertex 0\nproperty float x\nend_header\n";
        let e = parse_header(bytes, p).unwrap_err().to_string();
        assert!(
            e.contains("element `vex` has 8000001000000010 rows but no properties"),
            "{e}"
        );
        let empty = b"ply\nformat ascii 1.0\nelement vex 0\nend_header\n";
        assert!(parse_header(empty, p).is_ok());
    }

    #[test]
    fn every_numeric_type_reads_its_value_in_both_byte_orders() {
        let types = [
            ("char", PlyType::I8, -5.0f64),
            ("uchar", PlyType::U8, 200.0),
            ("int16", PlyType::I16, -300.0),
            ("ushort", PlyType::U16, 60000.0),
            ("int", PlyType::I32, -70000.0),
            ("uint32", PlyType::U32, 4e9),
            ("float", PlyType::F32, 1.5),
            ("float64", PlyType::F64, 0.1),
        ];
        for little in [true, false] {
            for (name, ty, value) in types {
                let mut bytes = header(
                    if little {
                        "binary_little_endian"
                    } else {
                        "binary_big_endian"
                    },
                    &format!("property {name} x\nproperty uchar pad\n"),
                    2,
                );
                for _ in 0..2 {
                    let raw: Vec<u8> = match ty {
                        PlyType::I8 => vec![value as i8 as u8],
                        PlyType::U8 => vec![value as u8],
                        PlyType::I16 if little => (value as i16).to_le_bytes().to_vec(),
                        PlyType::I16 => (value as i16).to_be_bytes().to_vec(),
                        PlyType::U16 if little => (value as u16).to_le_bytes().to_vec(),
                        PlyType::U16 => (value as u16).to_be_bytes().to_vec(),
                        PlyType::I32 if little => (value as i32).to_le_bytes().to_vec(),
                        PlyType::I32 => (value as i32).to_be_bytes().to_vec(),
                        PlyType::U32 if little => (value as u32).to_le_bytes().to_vec(),
                        PlyType::U32 => (value as u32).to_be_bytes().to_vec(),
                        PlyType::F32 if little => (value as f32).to_le_bytes().to_vec(),
                        PlyType::F32 => (value as f32).to_be_bytes().to_vec(),
                        PlyType::F64 if little => value.to_le_bytes().to_vec(),
                        PlyType::F64 => value.to_be_bytes().to_vec(),
                        PlyType::I64 | PlyType::U64 => unreachable!("not a PLY type"),
                    };
                    bytes.extend(raw);
                    bytes.push(7);
                }
                let (_, cols) =
                    read_columns(&bytes, Path::new("t.ply"), &[("vertex", &["x", "pad"])]).unwrap();
                assert_eq!(
                    cols.scalar("vertex", "x").unwrap(),
                    &[value, value],
                    "{name}"
                );
                assert_eq!(cols.scalar("vertex", "pad").unwrap(), &[7.0, 7.0]);
            }
        }
    }

    #[test]
    fn an_element_before_vertex_and_lists_are_skipped_or_read() {
        // A `material` element with a list comes first (as some exporters write).
        let text = "ply\nformat ascii 1.0\nelement material 2\nproperty list uchar int ids\nproperty float shine\n\
                    element vertex 3\nproperty double x\nproperty double y\nproperty double z\n\
                    element face 1\nproperty list uchar uint vertex_indices\nend_header\n\
                    2 1 2 0.5\n0 0.25\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
        let (h, cols) = read_columns(
            text.as_bytes(),
            Path::new("m.ply"),
            &[("vertex", &["x", "y", "z"]), ("face", &["vertex_indices"])],
        )
        .unwrap();
        assert_eq!(h.elements[0].name, "material");
        assert_eq!(cols.scalar("vertex", "x").unwrap(), &[0.0, 1.0, 0.0]);
        assert_eq!(
            cols.get("face", "vertex_indices"),
            Some(&Column::List {
                offsets: vec![0, 3],
                values: vec![0, 1, 2]
            })
        );
        // Binary with a list element before vertex.
        let mut b =
            b"ply\nformat binary_little_endian 1.0\nelement junk 2\nproperty list uchar short v\n\
                      element vertex 1\nproperty int x\nend_header\n"
                .to_vec();
        b.extend([1u8, 9, 0, 2, 1, 0, 2, 0]);
        b.extend(42i32.to_le_bytes());
        let (_, cols) = read_columns(&b, Path::new("j.ply"), &[("vertex", &["x"])]).unwrap();
        assert_eq!(cols.scalar("vertex", "x").unwrap(), &[42.0]);
    }

    #[test]
    fn unknown_types_and_short_files_are_named() {
        let bytes = header("ascii", "property float16 x\n", 1);
        let e = read_columns(&bytes, Path::new("h.ply"), &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("h.ply") && e.contains("float16") && e.contains("`x`"),
            "{e}"
        );
        let mut bytes = header("binary_little_endian", "property float x\n", 3);
        bytes.extend([0u8; 10]);
        let e = read_columns(&bytes, Path::new("s.ply"), &[("vertex", &["x"])])
            .unwrap_err()
            .to_string();
        assert!(e.contains("s.ply") && e.contains("truncated"), "{e}");
    }
}
