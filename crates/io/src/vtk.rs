//! VTK files for ParaView: particle frames as binary XML unstructured grids (`.vtu`), the
//! time-stamped collections (`.pvd`) that let ParaView open a whole run with its times, and
//! readers for `.vtu` and legacy `.vtk` point sets (ooze's and other tools').
//!
//! A frame's `.vtu` holds one `VTK_VERTEX` cell per particle (so every ParaView
//! representation shows them), the positions, and the point arrays `velocity` (3
//! components, m/s), `density` (kg/m^3), `pressure` (Pa), `mass` (kg), `strain` (Frobenius
//! norm of epsE) and `plastic_rate` (Frobenius norm of R, 1/s), all `Float32`, inline
//! binary (base64, `header_type="UInt64"`, little-endian). Its field data carry `TIME` (s, which ParaView
//! shows), and ooze's header values `ooze_frame`, `ooze_h`, `ooze_spacing`, `ooze_rho0` and
//! `ooze_kernel` (0 = cubic spline, 1 = Wendland C2), so `ooze mesh` can mesh the file with
//! the simulation's own kernel.

use crate::frame::{FrameError, FrameMeta, ParticleFrame};
use ooze_sim::kernel::KernelKind;
use std::io::{self, Write};
use std::path::Path;

/// The point arrays of a frame's `.vtu`, in file order: name and components.
pub(crate) const VTU_ARRAYS: [(&str, usize); 6] = [
    ("velocity", 3),
    ("density", 1),
    ("pressure", 1),
    ("mass", 1),
    ("strain", 1),
    ("plastic_rate", 1),
];

fn kernel_code(k: KernelKind) -> i32 {
    match k {
        KernelKind::CubicSpline => 0,
        KernelKind::WendlandC2 => 1,
    }
}

/// Inline binary data arrays: each block is its byte count (UInt64, little-endian) and the
/// bytes, base64-encoded together, as VTK itself writes them. (Appended raw data would be
/// a third smaller, but meshio 5.3 mis-reads it whenever a block's base64 offset equals
/// another block's raw one, which equal-sized arrays make common.)
struct Appended {
    data: Vec<u8>,
}

impl Appended {
    /// Encodes a block; returns its text.
    fn push(&mut self, bytes: impl Iterator<Item = u8>, len: usize) -> String {
        self.data.clear();
        self.data.extend_from_slice(&(len as u64).to_le_bytes());
        self.data.extend(bytes);
        debug_assert_eq!(self.data.len(), 8 + len);
        base64_encode(&self.data)
    }
}

/// Standard base64 with padding.
pub(crate) fn base64_encode(bytes: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = Vec::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let v = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        out.push(T[(v >> 18) as usize & 63]);
        out.push(T[(v >> 12) as usize & 63]);
        out.push(if c.len() > 1 {
            T[(v >> 6) as usize & 63]
        } else {
            b'='
        });
        out.push(if c.len() > 2 {
            T[v as usize & 63]
        } else {
            b'='
        });
    }
    String::from_utf8(out).expect("ascii")
}

fn data_array(ty: &str, name: Option<&str>, comps: usize, text: &str) -> String {
    let name = name
        .map(|n| format!(" Name=\"{}\"", xml_escape(n)))
        .unwrap_or_default();
    format!("        <DataArray type=\"{ty}\"{name} NumberOfComponents=\"{comps}\" format=\"binary\">{text}</DataArray>\n")
}

fn f32s<'a>(v: impl Iterator<Item = f32> + 'a) -> impl Iterator<Item = u8> + 'a {
    v.flat_map(f32::to_le_bytes)
}

/// Writes `frame` as a binary VTU (inline base64 arrays, `header_type="UInt64"`).
pub fn write_frame_vtu<W: Write>(out: &mut W, frame: &ParticleFrame) -> io::Result<()> {
    crate::frame::check_lengths(frame)?;
    let n = frame.len();
    let mut app = Appended {
        data: Vec::with_capacity(n * 12 + 16),
    };
    let m = &frame.meta;
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\"?>\n<!-- written by ooze: one particle frame -->\n");
    s.push_str("<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <UnstructuredGrid>\n    <FieldData>\n");
    let field = |name: &str, ty: &str, v: String| {
        format!("      <DataArray type=\"{ty}\" Name=\"{name}\" NumberOfTuples=\"1\" format=\"ascii\">{v}</DataArray>\n")
    };
    s.push_str(&field("TIME", "Float64", format!("{:e}", m.time)));
    s.push_str(&field("ooze_frame", "Int32", m.frame.to_string()));
    s.push_str(&field("ooze_h", "Float32", format!("{:e}", m.h)));
    s.push_str(&field(
        "ooze_spacing",
        "Float32",
        format!("{:e}", m.spacing),
    ));
    s.push_str(&field("ooze_rho0", "Float32", format!("{:e}", m.rho0)));
    s.push_str(&field(
        "ooze_kernel",
        "Int32",
        kernel_code(m.kernel).to_string(),
    ));
    s.push_str("    </FieldData>\n");
    s.push_str(&format!(
        "    <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">\n      <PointData Scalars=\"density\" Vectors=\"velocity\">\n"
    ));
    out.write_all(s.as_bytes())?;
    for (name, comps) in VTU_ARRAYS {
        let text = match name {
            "velocity" => app.push(f32s(frame.velocities.iter().flatten().copied()), n * 12),
            "density" => app.push(f32s(frame.densities.iter().copied()), n * 4),
            "pressure" => app.push(f32s(frame.pressure.iter().copied()), n * 4),
            "mass" => app.push(f32s(frame.masses.iter().copied()), n * 4),
            "strain" => app.push(f32s(frame.strain.iter().copied()), n * 4),
            _ => app.push(f32s(frame.plastic_rate.iter().copied()), n * 4),
        };
        out.write_all(data_array("Float32", Some(name), comps, &text).as_bytes())?;
    }
    out.write_all(b"      </PointData>\n      <Points>\n")?;
    let text = app.push(f32s(frame.positions.iter().flatten().copied()), n * 12);
    out.write_all(data_array("Float32", None, 3, &text).as_bytes())?;
    out.write_all(b"      </Points>\n      <Cells>\n")?;
    let text = app.push((0..n as i32).flat_map(i32::to_le_bytes), n * 4);
    out.write_all(data_array("Int32", Some("connectivity"), 1, &text).as_bytes())?;
    let text = app.push((1..=n as i32).flat_map(i32::to_le_bytes), n * 4);
    out.write_all(data_array("Int32", Some("offsets"), 1, &text).as_bytes())?;
    let text = app.push(std::iter::repeat_n(1u8, n), n);
    out.write_all(data_array("UInt8", Some("types"), 1, &text).as_bytes())?;
    out.write_all(b"      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n")
}

/// Writes a triangle surface as binary (inline base64) VTK XML PolyData (`.vtp`): the
/// points, `Normals` (when given, one per point), one `Float32` point array per entry of
/// `attributes` (one value per point), and the triangles as `Polys`.
pub fn write_surface_vtp<W: Write>(
    out: &mut W,
    points: &[[f32; 3]],
    normals: &[[f32; 3]],
    triangles: &[[u32; 3]],
    attributes: &[(&str, &[f32])],
) -> io::Result<()> {
    let n = points.len();
    let t = triangles.len();
    if !normals.is_empty() && normals.len() != n {
        return Err(io::Error::other("normals and points differ in number"));
    }
    if let Some((name, v)) = attributes.iter().find(|(_, v)| v.len() != n) {
        return Err(io::Error::other(format!(
            "attribute {name} has {} values for {n} points",
            v.len()
        )));
    }
    let mut app = Appended {
        data: Vec::with_capacity(n * 12 + t * 12 + 16),
    };
    let mut s = String::from("<?xml version=\"1.0\"?>\n<!-- written by ooze: colour-field surface, marching cubes -->\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <PolyData>\n");
    let scalars = attributes
        .first()
        .map(|(a, _)| format!(" Scalars=\"{}\"", xml_escape(a)))
        .unwrap_or_default();
    let nattr = if normals.is_empty() {
        ""
    } else {
        " Normals=\"Normals\""
    };
    s.push_str(&format!("    <Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"0\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"{t}\">\n      <PointData{nattr}{scalars}>\n"));
    out.write_all(s.as_bytes())?;
    if !normals.is_empty() {
        let text = app.push(f32s(normals.iter().flatten().copied()), n * 12);
        out.write_all(data_array("Float32", Some("Normals"), 3, &text).as_bytes())?;
    }
    for (name, v) in attributes {
        let text = app.push(f32s(v.iter().copied()), n * 4);
        out.write_all(data_array("Float32", Some(name), 1, &text).as_bytes())?;
    }
    out.write_all(b"      </PointData>\n      <Points>\n")?;
    let text = app.push(f32s(points.iter().flatten().copied()), n * 12);
    out.write_all(data_array("Float32", None, 3, &text).as_bytes())?;
    out.write_all(b"      </Points>\n      <Polys>\n")?;
    let text = app.push(
        triangles
            .iter()
            .flatten()
            .flat_map(|i| (*i as i32).to_le_bytes()),
        t * 12,
    );
    out.write_all(data_array("Int32", Some("connectivity"), 1, &text).as_bytes())?;
    let text = app.push((1..=t as i32).flat_map(|i| (3 * i).to_le_bytes()), t * 4);
    out.write_all(data_array("Int32", Some("offsets"), 1, &text).as_bytes())?;
    out.write_all(b"      </Polys>\n    </Piece>\n  </PolyData>\n</VTKFile>\n")
}

/// Writes a ParaView collection: one `DataSet` per `(time in s, file relative to the
/// .pvd)`, in the order given.
pub fn write_pvd<W: Write>(out: &mut W, entries: &[(f64, String)]) -> io::Result<()> {
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<!-- written by ooze -->\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n",
    );
    for (t, file) in entries {
        s.push_str(&format!(
            "    <DataSet timestep=\"{t:e}\" group=\"\" part=\"0\" file=\"{}\"/>\n",
            xml_escape(file)
        ));
    }
    s.push_str("  </Collection>\n</VTKFile>\n");
    out.write_all(s.as_bytes())
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('"', "&quot;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// A point set read from a file of any tool: positions and the point arrays it carries.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointSet {
    pub positions: Vec<[f32; 3]>,
    /// Named arrays: name, components, values (row-major, `components` per point).
    pub arrays: Vec<(String, usize, Vec<f32>)>,
    /// ooze's header values, when the file was written by ooze.
    pub meta: Option<FrameMeta>,
    /// The file's time (s), when it records one (`TIME` field data).
    pub time: Option<f64>,
}

impl PointSet {
    /// The array called `name` with `components` components.
    pub fn array(&self, name: &str, components: usize) -> Option<&[f32]> {
        self.arrays
            .iter()
            .find(|(n, c, _)| n == name && *c == components)
            .map(|(_, _, v)| &v[..])
    }
}

fn bad(path: &Path, message: impl Into<String>) -> FrameError {
    FrameError::Ply {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

// ---------------------------------------------------------------- XML (.vtu) reading

fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let mut rest = tag;
    loop {
        let i = rest.find(name)?;
        let before = rest[..i].chars().last();
        let after = &rest[i + name.len()..];
        let after_t = after.trim_start();
        if before.is_some_and(|c| c.is_whitespace()) && after_t.starts_with('=') {
            let v = after_t[1..].trim_start();
            let q = v.chars().next()?;
            let v = &v[1..];
            return v.find(q).map(|e| &v[..e]);
        }
        rest = after;
    }
}

use crate::scalar::Scalar as VtkType;

impl VtkType {
    fn from_vtk_name(s: &str) -> Option<Self> {
        Some(match s.to_ascii_lowercase().as_str() {
            "int8" | "char" | "signed_char" => VtkType::I8,
            "uint8" | "unsigned_char" => VtkType::U8,
            "int16" | "short" => VtkType::I16,
            "uint16" | "unsigned_short" => VtkType::U16,
            "int32" | "int" | "vtktypeint32" => VtkType::I32,
            "uint32" | "unsigned_int" => VtkType::U32,
            "int64" | "long" | "vtkidtype" | "vtktypeint64" | "long_long" => VtkType::I64,
            "uint64" | "unsigned_long" | "vtktypeuint64" | "unsigned_long_long" => VtkType::U64,
            "float32" | "float" => VtkType::F32,
            "float64" | "double" => VtkType::F64,
            _ => return None,
        })
    }
}

fn base64_decode(s: &str) -> Option<Vec<u8>> {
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

/// Reads a `.vtu` or `.vtp` point set: positions and point data (ASCII, base64 `binary`
/// or appended raw/base64 arrays; compressed files are refused by name) and the `TIME`
/// and `ooze_*` field data.
pub fn read_vtu(bytes: &[u8], path: &Path) -> Result<PointSet, FrameError> {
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
    let little = attr(root, "byte_order") != Some("BigEndian");
    let header64 = attr(root, "header_type") == Some("UInt64");
    // The appended block, after its `_` marker.
    let (appended, app_base64) = if xml_end < bytes.len() {
        let tag_end = find_bytes(&bytes[xml_end..], b">")
            .ok_or_else(|| bad(path, "unterminated <AppendedData>"))?
            + xml_end;
        let tag = String::from_utf8_lossy(&bytes[xml_end..tag_end]).into_owned();
        let enc = attr(&tag, "encoding").unwrap_or("raw").to_string();
        let us = find_bytes(&bytes[tag_end..], b"_")
            .ok_or_else(|| bad(path, "<AppendedData> without its `_` marker"))?
            + tag_end
            + 1;
        (Some(&bytes[us..]), enc == "base64")
    } else {
        (None, false)
    };
    let piece = xml
        .find("<Piece")
        .ok_or_else(|| bad(path, "no <Piece> element"))?;
    let piece_tag = &xml[piece..piece + xml[piece..].find('>').unwrap_or(0)];
    let n: usize = attr(piece_tag, "NumberOfPoints")
        .and_then(|v| v.trim().parse().ok())
        .ok_or_else(|| bad(path, "<Piece> has no NumberOfPoints"))?;
    let mut set = PointSet::default();
    let mut section = "";
    let mut field: Vec<(String, f64)> = Vec::new();
    let mut pos = 0;
    while let Some(lt) = xml[pos..].find('<') {
        let start = pos + lt;
        let end = start
            + xml[start..]
                .find('>')
                .ok_or_else(|| bad(path, "unterminated tag"))?;
        let tag = &xml[start + 1..end];
        pos = end + 1;
        let name = tag
            .split(|c: char| c.is_whitespace() || c == '/')
            .next()
            .unwrap_or("");
        match name {
            "Points" | "PointData" | "CellData" | "Cells" | "FieldData" | "Verts" | "Lines"
            | "Strips" | "Polys"
                if !tag.ends_with('/') =>
            {
                section = match name {
                    "Points" => "Points",
                    "PointData" => "PointData",
                    "FieldData" => "FieldData",
                    _ => "other",
                }
            }
            "/Points" | "/PointData" | "/CellData" | "/Cells" | "/FieldData" | "/Verts"
            | "/Lines" | "/Strips" | "/Polys" => section = "",
            "DataArray" => {
                if section.is_empty() || section == "other" {
                    continue;
                }
                let aname = attr(tag, "Name").unwrap_or("").to_string();
                let ty_name = attr(tag, "type").unwrap_or("");
                let ty = VtkType::from_vtk_name(ty_name).ok_or_else(|| {
                    bad(path, format!("array `{aname}` has type `{ty_name}`, which is not a number type ooze reads"))
                })?;
                let comps: usize = attr(tag, "NumberOfComponents")
                    .and_then(|v| v.parse().ok())
                    .unwrap_or(1);
                let format = attr(tag, "format").unwrap_or("ascii");
                let inline = if tag.ends_with('/') {
                    ""
                } else {
                    let close = xml[pos..]
                        .find("</DataArray>")
                        .ok_or_else(|| bad(path, format!("array `{aname}` is not closed")))?;
                    let text = &xml[pos..pos + close];
                    pos += close;
                    text
                };
                let expected = match section {
                    "FieldData" => attr(tag, "NumberOfTuples")
                        .and_then(|v| v.parse().ok())
                        .unwrap_or(1),
                    _ => n,
                } * comps;
                let values: Vec<f64> = match format {
                    "ascii" => inline
                        .split_whitespace()
                        .map(|t| t.parse::<f64>())
                        .collect::<Result<_, _>>()
                        .map_err(|_| {
                            bad(path, format!("array `{aname}`: a value is not a number"))
                        })?,
                    "binary" => {
                        let raw = base64_decode(inline.trim()).ok_or_else(|| {
                            bad(path, format!("array `{aname}`: bad base64 data"))
                        })?;
                        let skip = if header64 { 8 } else { 4 };
                        decode_block(raw.get(skip..).unwrap_or(&[]), ty, little, expected)
                            .ok_or_else(|| bad(path, format!("array `{aname}` is short")))?
                    }
                    "appended" => {
                        let data = appended.ok_or_else(|| {
                            bad(
                                path,
                                format!(
                                    "array `{aname}` is appended but there is no <AppendedData>"
                                ),
                            )
                        })?;
                        let offset: usize = attr(tag, "offset")
                            .and_then(|v| v.trim().parse().ok())
                            .ok_or_else(|| bad(path, format!("array `{aname}` has no offset")))?;
                        let hl = if header64 { 8 } else { 4 };
                        if app_base64 {
                            return Err(bad(path, "base64-encoded <AppendedData> is not supported; use raw or inline binary"));
                        }
                        let block =
                            data.get(offset + hl..)
                                .ok_or_else(|| FrameError::Truncated {
                                    path: path.to_path_buf(),
                                    expected: n,
                                    found: 0,
                                })?;
                        decode_block(block, ty, little, expected).ok_or(FrameError::Truncated {
                            path: path.to_path_buf(),
                            expected: n,
                            found: block.len() / (ty.size() * comps.max(1)),
                        })?
                    }
                    other => {
                        return Err(bad(path, format!("array `{aname}` has format `{other}`")))
                    }
                };
                if values.len() < expected {
                    return Err(FrameError::Truncated {
                        path: path.to_path_buf(),
                        expected: n,
                        found: values.len() / comps.max(1),
                    });
                }
                match section {
                    "Points" => {
                        if comps != 3 {
                            return Err(bad(path, "the points do not have 3 components"));
                        }
                        set.positions = values
                            .chunks_exact(3)
                            .take(n)
                            .map(|c| [c[0] as f32, c[1] as f32, c[2] as f32])
                            .collect();
                    }
                    "PointData" => set.arrays.push((
                        aname,
                        comps,
                        values[..expected].iter().map(|&v| v as f32).collect(),
                    )),
                    _ => {
                        if let Some(&v) = values.first() {
                            field.push((aname, v));
                        }
                    }
                }
            }
            _ => {}
        }
    }
    if set.positions.len() != n {
        return Err(bad(path, "no <Points> array"));
    }
    let get = |k: &str| field.iter().find(|(n, _)| n == k).map(|(_, v)| *v);
    set.time = get("TIME");
    if let (Some(h), Some(spacing), Some(rho0)) =
        (get("ooze_h"), get("ooze_spacing"), get("ooze_rho0"))
    {
        set.meta = Some(FrameMeta {
            frame: get("ooze_frame").unwrap_or(0.0) as u32,
            time: set.time.unwrap_or(0.0),
            kernel: if get("ooze_kernel") == Some(1.0) {
                KernelKind::WendlandC2
            } else {
                KernelKind::CubicSpline
            },
            h: h as f32,
            spacing: spacing as f32,
            rho0: rho0 as f32,
        });
    }
    Ok(set)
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

// ---------------------------------------------------------------- legacy .vtk reading

struct Legacy<'a> {
    b: &'a [u8],
    pos: usize,
    binary: bool,
    path: &'a Path,
}

impl<'a> Legacy<'a> {
    fn line(&mut self) -> Option<&'a str> {
        if self.pos >= self.b.len() {
            return None;
        }
        let rest = &self.b[self.pos..];
        let end = rest.iter().position(|&c| c == b'\n').unwrap_or(rest.len());
        self.pos += (end + 1).min(rest.len());
        std::str::from_utf8(&rest[..end]).ok().map(|s| s.trim())
    }
    /// The next non-empty line.
    fn keyword_line(&mut self) -> Option<&'a str> {
        loop {
            let l = self.line()?;
            if !l.is_empty() {
                return Some(l);
            }
        }
    }
    fn values(&mut self, count: usize, ty: VtkType) -> Result<Vec<f64>, FrameError> {
        if self.binary {
            let len = count * ty.size();
            let b = self
                .b
                .get(self.pos..self.pos + len)
                .ok_or(FrameError::Truncated {
                    path: self.path.to_path_buf(),
                    expected: count,
                    found: (self.b.len().saturating_sub(self.pos)) / ty.size(),
                })?;
            self.pos += len;
            Ok(b.chunks_exact(ty.size())
                .map(|c| ty.decode(c, false))
                .collect())
        } else {
            let mut out = Vec::with_capacity(count);
            while out.len() < count {
                while self.pos < self.b.len() && self.b[self.pos].is_ascii_whitespace() {
                    self.pos += 1;
                }
                let start = self.pos;
                while self.pos < self.b.len() && !self.b[self.pos].is_ascii_whitespace() {
                    self.pos += 1;
                }
                if start == self.pos {
                    return Err(FrameError::Truncated {
                        path: self.path.to_path_buf(),
                        expected: count,
                        found: out.len(),
                    });
                }
                let t = std::str::from_utf8(&self.b[start..self.pos]).unwrap_or("");
                out.push(
                    t.parse()
                        .map_err(|_| bad(self.path, format!("`{t}` is not a number")))?,
                );
            }
            Ok(out)
        }
    }
}

/// Reads a legacy `.vtk` file's points and point data (`SCALARS`, `VECTORS`, `NORMALS`,
/// `FIELD` arrays); ASCII or BINARY (big-endian), any dataset that lists `POINTS`. Cells
/// are skipped (both the 4.x and the 5.x `OFFSETS`/`CONNECTIVITY` layout).
pub fn read_legacy_vtk(bytes: &[u8], path: &Path) -> Result<PointSet, FrameError> {
    let mut r = Legacy {
        b: bytes,
        pos: 0,
        binary: false,
        path,
    };
    let first = r.line().unwrap_or("");
    if !first.starts_with("# vtk DataFile") {
        return Err(bad(
            path,
            "not a legacy VTK file (no `# vtk DataFile` line)",
        ));
    }
    let _title = r.line();
    match r.keyword_line().map(|l| l.to_ascii_uppercase()) {
        Some(l) if l == "BINARY" => r.binary = true,
        Some(l) if l == "ASCII" => {}
        other => {
            return Err(bad(
                path,
                format!("expected ASCII or BINARY, found {other:?}"),
            ))
        }
    }
    let mut set = PointSet::default();
    let mut n = 0usize;
    let mut saw_points = false;
    let mut in_point_data = false;
    let ty = |s: &str| {
        VtkType::from_vtk_name(s).ok_or_else(|| bad(path, format!("unknown data type `{s}`")))
    };
    while let Some(line) = r.keyword_line() {
        let w: Vec<&str> = line.split_whitespace().collect();
        let key = w[0].to_ascii_uppercase();
        let num = |i: usize| -> Result<usize, FrameError> {
            w.get(i)
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| bad(path, format!("bad line `{line}`")))
        };
        match key.as_str() {
            "DATASET" => {}
            "POINTS" => {
                saw_points = true;
                n = num(1)?;
                let v = r.values(3 * n, ty(w.get(2).copied().unwrap_or("float"))?)?;
                set.positions = v
                    .chunks_exact(3)
                    .map(|c| [c[0] as f32, c[1] as f32, c[2] as f32])
                    .collect();
            }
            "VERTICES" | "LINES" | "POLYGONS" | "TRIANGLE_STRIPS" | "CELLS" => {
                let (cells, size) = (num(1)?, num(2)?);
                // 5.x: `OFFSETS type` + cells values, `CONNECTIVITY type` + size values.
                let save = r.pos;
                match r.keyword_line() {
                    Some(l) if l.to_ascii_uppercase().starts_with("OFFSETS") => {
                        let t = ty(l.split_whitespace().nth(1).unwrap_or("vtktypeint64"))?;
                        r.values(cells, t)?;
                        let l = r.keyword_line().unwrap_or("");
                        let t = ty(l.split_whitespace().nth(1).unwrap_or("vtktypeint64"))?;
                        r.values(size, t)?;
                    }
                    _ => {
                        r.pos = save;
                        r.values(size, VtkType::I32)?;
                    }
                }
            }
            "CELL_TYPES" => {
                r.values(num(1)?, VtkType::I32)?;
            }
            "POINT_DATA" => in_point_data = true,
            "CELL_DATA" => in_point_data = false,
            "METADATA" => {
                // Skipped up to the blank line that ends it.
                while let Some(l) = r.line() {
                    if l.is_empty() {
                        break;
                    }
                }
            }
            "SCALARS" | "VECTORS" | "NORMALS" => {
                let name = w.get(1).copied().unwrap_or("").to_string();
                let t = ty(w.get(2).copied().unwrap_or("float"))?;
                let comps = if key == "SCALARS" {
                    w.get(3).and_then(|v| v.parse().ok()).unwrap_or(1)
                } else {
                    3
                };
                if key == "SCALARS" {
                    let save = r.pos;
                    match r.keyword_line() {
                        Some(l) if l.to_ascii_uppercase().starts_with("LOOKUP_TABLE") => {}
                        _ => r.pos = save,
                    }
                }
                let count = if in_point_data { n } else { 0 };
                if !in_point_data {
                    return Err(bad(
                        path,
                        format!("`{line}` outside POINT_DATA is not supported"),
                    ));
                }
                let v = r.values(count * comps, t)?;
                set.arrays
                    .push((name, comps, v.into_iter().map(|x| x as f32).collect()));
            }
            "FIELD" => {
                let arrays = num(2)?;
                for _ in 0..arrays {
                    let l = r.keyword_line().unwrap_or("");
                    let a: Vec<&str> = l.split_whitespace().collect();
                    let (name, comps, tuples) = match a[..] {
                        [name, c, t, _] => (
                            name.to_string(),
                            c.parse::<usize>()
                                .map_err(|_| bad(path, format!("bad FIELD line `{l}`")))?,
                            t.parse::<usize>()
                                .map_err(|_| bad(path, format!("bad FIELD line `{l}`")))?,
                        ),
                        _ => return Err(bad(path, format!("bad FIELD line `{l}`"))),
                    };
                    let v = r.values(comps * tuples, ty(a[3])?)?;
                    if name == "TIME" && tuples == 1 {
                        set.time = v.first().copied();
                    } else if in_point_data && tuples == n {
                        set.arrays
                            .push((name, comps, v.into_iter().map(|x| x as f32).collect()));
                    }
                }
            }
            "LOOKUP_TABLE" => {
                let k = num(2)?;
                r.values(4 * k, VtkType::F32)?;
            }
            other => {
                return Err(bad(
                    path,
                    format!("legacy VTK keyword `{other}` is not supported"),
                ))
            }
        }
    }
    if !saw_points {
        return Err(bad(path, "no POINTS section"));
    }
    Ok(set)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::tests::sample;

    #[test]
    fn vtu_round_trips_through_our_reader() {
        let frame = sample(100);
        let mut buf = Vec::new();
        write_frame_vtu(&mut buf, &frame).unwrap();
        let set = read_vtu(&buf, Path::new("f.vtu")).unwrap();
        assert_eq!(set.positions, frame.positions);
        assert_eq!(set.meta, Some(frame.meta.clone()));
        assert_eq!(set.time, Some(frame.meta.time));
        assert_eq!(set.array("pressure", 1).unwrap(), &frame.pressure[..]);
        let v: Vec<f32> = frame.velocities.iter().flatten().copied().collect();
        assert_eq!(set.array("velocity", 3).unwrap(), &v[..]);
        // A cut file is an error naming the file.
        let cut = &buf[..buf.len() / 2];
        let e = read_vtu(cut, Path::new("cut.vtu")).unwrap_err().to_string();
        assert!(e.contains("cut.vtu"), "{e}");
    }

    #[test]
    fn legacy_ascii_and_binary_read() {
        let text = "# vtk DataFile Version 3.0\nparticles\nASCII\nDATASET POLYDATA\nPOINTS 2 float\n0 0 0 1 2 3\nVERTICES 2 4\n1 0\n1 1\nPOINT_DATA 2\nSCALARS density float 1\nLOOKUP_TABLE default\n5 6\nVECTORS velocity double\n1 1 1 2 2 2\n";
        let s = read_legacy_vtk(text.as_bytes(), Path::new("a.vtk")).unwrap();
        assert_eq!(s.positions, vec![[0.0; 3], [1.0, 2.0, 3.0]]);
        assert_eq!(s.array("density", 1).unwrap(), &[5.0, 6.0]);
        assert_eq!(
            s.array("velocity", 3).unwrap(),
            &[1.0, 1.0, 1.0, 2.0, 2.0, 2.0]
        );
        let mut b =
            b"# vtk DataFile Version 5.1\nx\nBINARY\nDATASET UNSTRUCTURED_GRID\nPOINTS 1 double\n"
                .to_vec();
        for v in [1.5f64, -2.0, 4.0] {
            b.extend(v.to_be_bytes());
        }
        b.extend(b"\nCELLS 2 1\nOFFSETS vtktypeint64\n");
        b.extend(0i64.to_be_bytes());
        b.extend(1i64.to_be_bytes());
        b.extend(b"\nCONNECTIVITY vtktypeint64\n");
        b.extend(0i64.to_be_bytes());
        b.extend(b"\nCELL_TYPES 1\n");
        b.extend(1i32.to_be_bytes());
        b.extend(b"\n");
        let s = read_legacy_vtk(&b, Path::new("b.vtk")).unwrap();
        assert_eq!(s.positions, vec![[1.5, -2.0, 4.0]]);
    }

    #[test]
    fn base64_decodes() {
        assert_eq!(base64_decode("aGVsbG8=").unwrap(), b"hello");
        assert_eq!(base64_decode("aGk=").unwrap(), b"hi");
        assert_eq!(base64_decode("YWJj").unwrap(), b"abc");
        for s in [&b"hello"[..], b"hi", b"abc", b"", b"\xff\x00\x10\x80"] {
            assert_eq!(base64_decode(&base64_encode(s)).unwrap(), s);
        }
        assert_eq!(base64_encode(b"hello"), "aGVsbG8=");
    }
}
