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

mod legacy;
mod xml_read;

pub use legacy::read_legacy_vtk;
#[cfg(test)]
use xml_read::base64_decode;
pub use xml_read::read_vtu;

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
