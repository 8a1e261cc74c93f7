//! Mesh files: binary little-endian PLY with normals and per-vertex attributes, binary STL
//! (via `stl_io`), Wavefront OBJ with normals and binary VTK XML PolyData (`.vtp`) with
//! normals and attributes, written to any `impl Write`; and a reader for PLY and STL that
//! checks what `compare` needs. Files on disk go through [`ooze_io::write_atomic`].

use crate::settings::MeshFormat;
use crate::Mesh;
use std::io::{self, BufRead, BufReader, Read, Seek, Write};
use std::path::{Path, PathBuf};

/// Why a mesh file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum MeshIoError {
    #[error("{path}: cannot read")]
    Io { path: PathBuf, source: io::Error },
    #[error("{path}: not a valid PLY file: {message}")]
    Ply { path: PathBuf, message: String },
    #[error("{path}: not a valid STL file")]
    Stl { path: PathBuf, source: io::Error },
    #[error("{path}: the PLY has no `{element}` element with property `{property}`")]
    MissingProperty {
        path: PathBuf,
        element: &'static str,
        property: &'static str,
    },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("{path}: unknown mesh format (expected a .ply or .stl file)")]
    UnknownFormat { path: PathBuf },
}

/// Writes `mesh` as binary little-endian PLY: `vertex` with `float x y z nx ny nz` (normals
/// only when the mesh has them) and `face` with `list uchar uint vertex_indices`.
pub fn write_ply<W: Write>(out: &mut W, mesh: &Mesh) -> io::Result<()> {
    write_ply_with(out, mesh, &[])
}

/// [`write_ply`] with per-vertex attributes: one `float` vertex property per entry of
/// `attributes` (name, one value per vertex), after the normals.
pub(crate) fn write_ply_with<W: Write>(
    out: &mut W,
    mesh: &Mesh,
    attributes: &[(&str, &[f32])],
) -> io::Result<()> {
    let n = mesh.vertices.len();
    let with_normals = mesh.normals.len() == n && n > 0;
    check_attributes(mesh, attributes)?;
    let mut header = String::from(
        "ply\nformat binary_little_endian 1.0\ncomment written by ooze (ooze-mesh): colour-field surface, marching cubes\n",
    );
    header.push_str(&format!("element vertex {n}\n"));
    let mut names = vec!["x", "y", "z"];
    if with_normals {
        names.extend(["nx", "ny", "nz"]);
    }
    names.extend(attributes.iter().map(|(a, _)| *a));
    for p in &names {
        header.push_str(&format!("property float {p}\n"));
    }
    header.push_str(&format!(
        "element face {}\nproperty list uchar uint vertex_indices\nend_header\n",
        mesh.triangles.len()
    ));
    out.write_all(header.as_bytes())?;
    let mut buf = Vec::with_capacity(1 << 16);
    for i in 0..n {
        for c in mesh.vertices[i] {
            buf.extend_from_slice(&c.to_le_bytes());
        }
        if with_normals {
            for c in mesh.normals[i] {
                buf.extend_from_slice(&c.to_le_bytes());
            }
        }
        for (_, v) in attributes {
            buf.extend_from_slice(&v[i].to_le_bytes());
        }
        if buf.len() > (1 << 16) - 256 {
            out.write_all(&buf)?;
            buf.clear();
        }
    }
    for t in &mesh.triangles {
        buf.push(3);
        for c in t {
            buf.extend_from_slice(&c.to_le_bytes());
        }
        if buf.len() > (1 << 16) - 256 {
            out.write_all(&buf)?;
            buf.clear();
        }
    }
    out.write_all(&buf)
}

fn check_attributes(mesh: &Mesh, attributes: &[(&str, &[f32])]) -> io::Result<()> {
    match attributes
        .iter()
        .find(|(_, v)| v.len() != mesh.vertices.len())
    {
        Some((name, v)) => Err(io::Error::other(format!(
            "attribute {name} has {} values for {} vertices",
            v.len(),
            mesh.vertices.len()
        ))),
        None => Ok(()),
    }
}

/// Writes `mesh` as Wavefront OBJ (text): `v x y z`, `vn nx ny nz` (when the mesh has
/// normals) and `f a//a b//b c//c` (1-based, counter-clockwise seen from outside), which
/// Blender, Houdini and Maya import with the normals.
pub(crate) fn write_obj<W: Write>(out: &mut W, mesh: &Mesh) -> io::Result<()> {
    let n = mesh.vertices.len();
    let with_normals = mesh.normals.len() == n && n > 0;
    let mut buf = Vec::with_capacity(1 << 16);
    writeln!(
        buf,
        "# written by ooze (ooze-mesh): colour-field surface, marching cubes\n# {n} vertices, {} triangles",
        mesh.triangles.len()
    )?;
    for v in &mesh.vertices {
        writeln!(buf, "v {} {} {}", v[0], v[1], v[2])?;
        if buf.len() > 1 << 16 {
            out.write_all(&buf)?;
            buf.clear();
        }
    }
    if with_normals {
        for v in &mesh.normals {
            writeln!(buf, "vn {} {} {}", v[0], v[1], v[2])?;
            if buf.len() > 1 << 16 {
                out.write_all(&buf)?;
                buf.clear();
            }
        }
    }
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| i + 1);
        if with_normals {
            writeln!(buf, "f {a}//{a} {b}//{b} {c}//{c}")?;
        } else {
            writeln!(buf, "f {a} {b} {c}")?;
        }
        if buf.len() > 1 << 16 {
            out.write_all(&buf)?;
            buf.clear();
        }
    }
    out.write_all(&buf)
}

/// Writes `mesh` as binary VTK XML PolyData (`.vtp`, ParaView) with its normals and
/// `attributes` as point arrays.
pub(crate) fn write_vtp<W: Write>(
    out: &mut W,
    mesh: &Mesh,
    attributes: &[(&str, &[f32])],
) -> io::Result<()> {
    let normals: &[[f32; 3]] = if mesh.normals.len() == mesh.vertices.len() {
        &mesh.normals
    } else {
        &[]
    };
    ooze_io::write_surface_vtp(out, &mesh.vertices, normals, &mesh.triangles, attributes)
}

/// Writes `mesh` as binary STL: one facet per triangle with its face normal, 80 zero bytes
/// of header.
pub fn write_stl<W: Write>(out: &mut W, mesh: &Mesh) -> io::Result<()> {
    let normals = mesh.face_normals();
    let v = |i: u32| stl_io::Vertex::new(mesh.vertices[i as usize]);
    let facets = mesh
        .triangles
        .iter()
        .zip(&normals)
        .map(|(t, n)| stl_io::Triangle {
            normal: stl_io::Normal::new(*n),
            vertices: [v(t[0]), v(t[1]), v(t[2])],
        });
    stl_io::write_stl(out, facets)
}

/// Writes `mesh` to `path` atomically in `format`.
pub fn write_mesh_file(path: &Path, mesh: &Mesh, format: MeshFormat) -> io::Result<()> {
    write_mesh_file_with(path, mesh, &[], format)
}

/// [`write_mesh_file`] with per-vertex attributes (written in PLY and VTK; STL and OBJ have
/// no place for them).
pub fn write_mesh_file_with(
    path: &Path,
    mesh: &Mesh,
    attributes: &[(&str, &[f32])],
    format: MeshFormat,
) -> io::Result<()> {
    ooze_io::write_atomic(path, |w| match format {
        MeshFormat::Ply => write_ply_with(w, mesh, attributes),
        MeshFormat::Stl => write_stl(w, mesh),
        MeshFormat::Obj => write_obj(w, mesh),
        MeshFormat::Vtk => write_vtp(w, mesh, attributes),
    })
}

/// Reads a triangle mesh from PLY (ASCII or binary; `x y z` of any numeric type, optional
/// `nx ny nz`, `face` with `vertex_indices` (or `vertex_index`) of triangles; other
/// elements, before or after, are skipped). `path` names the source in errors.
pub fn read_ply<R: BufRead>(mut source: R, path: &Path) -> Result<Mesh, MeshIoError> {
    let mut bytes = Vec::new();
    source
        .read_to_end(&mut bytes)
        .map_err(|source| MeshIoError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    read_ply_bytes(&bytes, path)
}

/// Per-vertex scalar properties by name, one value per vertex.
pub type VertexAttributes = Vec<(String, Vec<f32>)>;

/// Reads a PLY mesh (with its per-vertex scalar properties other than `x y z nx ny nz`,
/// by name) from bytes in memory.
pub fn read_ply_with_attributes(
    bytes: &[u8],
    path: &Path,
) -> Result<(Mesh, VertexAttributes), MeshIoError> {
    read_ply_inner(bytes, path, true)
}

/// [`read_ply`] on bytes in memory.
pub(crate) fn read_ply_bytes(bytes: &[u8], path: &Path) -> Result<Mesh, MeshIoError> {
    read_ply_inner(bytes, path, false).map(|(m, _)| m)
}

fn read_ply_inner(
    bytes: &[u8],
    path: &Path,
    attributes: bool,
) -> Result<(Mesh, VertexAttributes), MeshIoError> {
    use ooze_io::{parse_ply_header, read_ply_columns};
    let conv = |e| ply_error(path, e);
    let (header, _) = parse_ply_header(bytes, path).map_err(conv)?;
    let layout = ply_layout(&header, path, attributes)?;
    let mut vertex_props = vec!["x", "y", "z", "nx", "ny", "nz"];
    vertex_props.extend(&layout.extra);
    let (_, mut cols) = read_ply_columns(
        bytes,
        path,
        &[("vertex", &vertex_props), ("face", &[layout.face_list])],
    )
    .map_err(conv)?;
    let mut take = |name: &str| cols.take_scalar("vertex", name).unwrap_or_default();
    let (x, y, z) = (take("x"), take("y"), take("z"));
    let normals = if layout.with_normals {
        let (a, b, c) = (take("nx"), take("ny"), take("nz"));
        (0..a.len())
            .map(|i| [a[i] as f32, b[i] as f32, c[i] as f32])
            .collect()
    } else {
        Vec::new()
    };
    let attrs: VertexAttributes = layout
        .extra
        .iter()
        .map(|name| {
            (
                name.to_string(),
                take(name).into_iter().map(|v| v as f32).collect(),
            )
        })
        .collect();
    let n = x.len() as i64;
    let mut mesh = Mesh {
        vertices: (0..x.len())
            .map(|i| [x[i] as f32, y[i] as f32, z[i] as f32])
            .collect(),
        normals,
        triangles: Vec::new(),
    };
    if let Some(PlyColumn::List { offsets, values }) = cols.get("face", layout.face_list) {
        mesh.triangles = ply_triangles(offsets, values, n, path)?;
    }
    check_finite(&mesh, path)?;
    Ok((mesh, attrs))
}

use ooze_io::{PlyColumn, PlyError, PlyPropertyKind};

/// A PLY reader's error as this crate's, naming `path`.
fn ply_error(path: &Path, e: PlyError) -> MeshIoError {
    match e {
        PlyError::Truncated {
            element,
            expected,
            message,
            ..
        } => MeshIoError::Invalid {
            path: path.to_path_buf(),
            message: format!(
                "truncated or corrupt `{element}` data (header promises {expected}): {message}"
            ),
        },
        other => MeshIoError::Ply {
            path: path.to_path_buf(),
            message: other.to_string(),
        },
    }
}

/// Which properties of a mesh PLY to read.
struct PlyLayout<'h> {
    /// The face list: `vertex_indices` or `vertex_index`.
    face_list: &'static str,
    /// `nx ny nz` are all there.
    with_normals: bool,
    /// The other scalar vertex properties (with `attributes`; else none).
    extra: Vec<&'h str>,
}

/// Checks that the header has `x y z` and a face list, and finds the rest.
fn ply_layout<'h>(
    header: &'h ooze_io::PlyHeader,
    path: &Path,
    attributes: bool,
) -> Result<PlyLayout<'h>, MeshIoError> {
    let scalar = |element: &str, property: &str| {
        header
            .element(element)
            .and_then(|e| e.property(property))
            .is_some_and(|p| matches!(p.kind, PlyPropertyKind::Scalar(_)))
    };
    for property in ["x", "y", "z"] {
        if !scalar("vertex", property) {
            return Err(MeshIoError::MissingProperty {
                path: path.to_path_buf(),
                element: "vertex",
                property,
            });
        }
    }
    let face_list = ["vertex_indices", "vertex_index"].into_iter().find(|name| {
        header
            .element("face")
            .and_then(|e| e.property(name))
            .is_some_and(|p| matches!(p.kind, PlyPropertyKind::List(..)))
    });
    let Some(face_list) = face_list else {
        return Err(MeshIoError::MissingProperty {
            path: path.to_path_buf(),
            element: "face",
            property: "vertex_indices",
        });
    };
    let with_normals = ["nx", "ny", "nz"].iter().all(|n| scalar("vertex", n));
    let extra: Vec<&str> = if attributes {
        header
            .element("vertex")
            .map(|e| {
                e.properties
                    .iter()
                    .filter(|p| matches!(p.kind, PlyPropertyKind::Scalar(_)))
                    .map(|p| p.name.as_str())
                    .filter(|n| !["x", "y", "z", "nx", "ny", "nz"].contains(n))
                    .collect()
            })
            .unwrap_or_default()
    } else {
        Vec::new()
    };
    Ok(PlyLayout {
        face_list,
        with_normals,
        extra,
    })
}

/// The faces of a face list, each a triangle of indices below `n`.
fn ply_triangles(
    offsets: &[usize],
    values: &[i64],
    n: i64,
    path: &Path,
) -> Result<Vec<[u32; 3]>, MeshIoError> {
    let mut triangles = Vec::with_capacity(offsets.len().saturating_sub(1));
    for (i, w) in offsets.windows(2).enumerate() {
        match values[w[0]..w[1]] {
            [a, b, c] if [a, b, c].iter().all(|v| (0..n).contains(v)) => {
                triangles.push([a as u32, b as u32, c as u32])
            }
            ref f => {
                return Err(MeshIoError::Invalid {
                    path: path.to_path_buf(),
                    message: format!("face {i} is not a triangle of valid vertex indices: {f:?}"),
                })
            }
        }
    }
    Ok(triangles)
}

/// Reads a triangle mesh from STL (binary or ASCII), welding vertices with equal coordinates.
pub fn read_stl<R: Read + Seek>(source: &mut R, path: &Path) -> Result<Mesh, MeshIoError> {
    let stl = stl_io::read_stl(source).map_err(|source| MeshIoError::Stl {
        path: path.to_path_buf(),
        source,
    })?;
    let mesh = Mesh {
        vertices: stl.vertices.iter().map(|v| v.0).collect(),
        normals: Vec::new(),
        triangles: stl
            .faces
            .iter()
            .map(|f| f.vertices.map(|i| i as u32))
            .collect(),
    };
    check_finite(&mesh, path)?;
    Ok(mesh)
}

fn check_finite(mesh: &Mesh, path: &Path) -> Result<(), MeshIoError> {
    match mesh
        .vertices
        .iter()
        .position(|v| v.iter().any(|c| !c.is_finite()))
    {
        Some(i) => Err(MeshIoError::Invalid {
            path: path.to_path_buf(),
            message: format!("vertex {i} is not finite"),
        }),
        None => Ok(()),
    }
}

/// Reads the mesh at `path`, by extension (`.ply` or `.stl`).
pub fn read_mesh_file(path: &Path) -> Result<Mesh, MeshIoError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .and_then(MeshFormat::from_name);
    let format = ext
        .filter(|f| matches!(f, MeshFormat::Ply | MeshFormat::Stl))
        .ok_or_else(|| MeshIoError::UnknownFormat {
            path: path.to_path_buf(),
        })?;
    let file = std::fs::File::open(path).map_err(|source| MeshIoError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    match format {
        MeshFormat::Obj | MeshFormat::Vtk => unreachable!("refused above"),
        MeshFormat::Ply => read_ply(BufReader::new(file), path),
        MeshFormat::Stl => {
            let len = file.metadata().map(|m| m.len()).unwrap_or(0);
            let mut r = BufReader::new(file);
            let mesh = read_stl(&mut r, path)?;
            // stl_io stops at the promised facet count; a binary file that is shorter fails
            // inside it, one that is longer is suspicious but harmless.
            let _ = len;
            Ok(mesh)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra() -> Mesh {
        Mesh {
            vertices: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            normals: vec![
                [-0.5773503; 3],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
            ],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        }
    }

    #[test]
    fn ply_round_trip_is_exact_and_binary() {
        let mesh = tetra();
        let mut buf = Vec::new();
        write_ply(&mut buf, &mesh).unwrap();
        let header_len = buf.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        let header = String::from_utf8_lossy(&buf[..header_len]);
        assert!(
            header.contains("format binary_little_endian 1.0"),
            "{header}"
        );
        assert!(
            header.contains("property float nx")
                && header.contains("property list uchar uint vertex_indices")
        );
        // 4 vertices x 6 floats, 4 faces x (1 count byte + 3 uint).
        assert_eq!(buf.len() - header_len, 4 * 24 + 4 * 13);
        assert_eq!(buf[header_len + 96], 3, "first face's count byte");
        let back = read_ply(&buf[..], Path::new("mem.ply")).unwrap();
        assert_eq!(back, mesh);
    }

    #[test]
    fn empty_mesh_round_trips_in_both_formats() {
        let mut ply = Vec::new();
        write_ply(&mut ply, &Mesh::default()).unwrap();
        assert_eq!(
            read_ply(&ply[..], Path::new("e.ply")).unwrap(),
            Mesh::default()
        );
        let mut stl = Vec::new();
        write_stl(&mut stl, &Mesh::default()).unwrap();
        assert_eq!(stl.len(), 84);
        assert!(read_stl(&mut io::Cursor::new(stl), Path::new("e.stl"))
            .unwrap()
            .is_empty());
    }

    #[test]
    fn stl_round_trip_welds_back() {
        let mesh = tetra();
        let mut buf = Vec::new();
        write_stl(&mut buf, &mesh).unwrap();
        assert_eq!(buf.len(), 84 + 50 * 4);
        let back = read_stl(&mut io::Cursor::new(buf), Path::new("mem.stl")).unwrap();
        assert_eq!(back.vertices.len(), 4);
        assert_eq!(back.triangles.len(), 4);
        assert!((back.signed_volume() - 1.0 / 6.0).abs() < 1e-9);
    }

    #[test]
    fn bad_files_name_the_file_and_the_problem() {
        let no_faces = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n";
        let e = read_ply(no_faces.as_bytes(), Path::new("a.ply"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("a.ply") && e.contains("face") && e.contains("vertex_indices"),
            "{e}"
        );
        let no_z = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n";
        let e = read_ply(no_z.as_bytes(), Path::new("b.ply"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("b.ply") && e.contains("`z`"), "{e}");
        let mut buf = Vec::new();
        write_ply(&mut buf, &tetra()).unwrap();
        buf.truncate(buf.len() - 7);
        let e = read_ply(&buf[..], Path::new("cut.ply"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("cut.ply") && e.contains("truncated"), "{e}");
        let mut stl = Vec::new();
        write_stl(&mut stl, &tetra()).unwrap();
        stl.truncate(stl.len() - 10);
        let e = read_stl(&mut io::Cursor::new(stl), Path::new("cut.stl"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("cut.stl"), "{e}");
        let e = read_mesh_file(Path::new("x.obj")).unwrap_err().to_string();
        assert!(
            e.contains("x.obj") && e.contains("unknown mesh format"),
            "{e}"
        );
    }

    #[test]
    fn integer_coordinates_and_an_element_before_vertex_are_read() {
        // Issue 15: `int`/`uchar` coordinates were read as zeros, and an element before
        // `vertex` made the file "have no triangles".
        let text = "ply\nformat ascii 1.0\nelement material 1\nproperty uchar red\n\
                    element vertex 4\nproperty int x\nproperty uchar y\nproperty short z\n\
                    element face 4\nproperty list uchar int vertex_indices\nend_header\n\
                    255\n0 0 0\n2 0 0\n0 2 0\n0 0 2\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
        let m = read_ply(text.as_bytes(), Path::new("i.ply")).unwrap();
        assert_eq!(m.vertices[1], [2.0, 0.0, 0.0]);
        assert_eq!(m.vertices[3], [0.0, 0.0, 2.0]);
        assert_eq!(m.triangles.len(), 4);
        assert!((m.signed_volume() - 8.0 / 6.0).abs() < 1e-9);
        let mut b = b"ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nelement face 1\nproperty list uchar ushort vertex_indices\nend_header\n".to_vec();
        for v in [0.0f64, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
            b.extend(v.to_be_bytes());
        }
        b.push(3);
        for i in [0u16, 1, 2] {
            b.extend(i.to_be_bytes());
        }
        let m = read_ply(&b[..], Path::new("d.ply")).unwrap();
        assert_eq!(m.vertices[2], [0.0, 1.0, 0.0]);
        assert_eq!(m.triangles, vec![[0, 1, 2]]);
        let bad = "ply\nformat ascii 1.0\nelement vertex 1\nproperty half x\nend_header\n";
        let e = read_ply(bad.as_bytes(), Path::new("h.ply"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("h.ply") && e.contains("`half`"), "{e}");
    }

    #[test]
    fn attributes_round_trip_in_ply_and_obj_counts() {
        let mesh = tetra();
        let speed = [1.0f32, 2.0, 3.0, 4.0];
        let mut buf = Vec::new();
        write_ply_with(&mut buf, &mesh, &[("speed", &speed)]).unwrap();
        let (back, attrs) = read_ply_with_attributes(&buf, Path::new("a.ply")).unwrap();
        assert_eq!(back, mesh);
        assert_eq!(attrs, vec![("speed".to_string(), speed.to_vec())]);
        let mut obj = Vec::new();
        write_obj(&mut obj, &mesh).unwrap();
        let text = String::from_utf8(obj).unwrap();
        assert_eq!(text.lines().filter(|l| l.starts_with("v ")).count(), 4);
        assert_eq!(text.lines().filter(|l| l.starts_with("vn ")).count(), 4);
        assert!(text.contains("f 1//1 3//3 2//2"), "{text}");
        assert!(write_ply_with(&mut Vec::new(), &mesh, &[("speed", &speed[..2])]).is_err());
    }
}
