//! Mesh files: binary little-endian PLY with normals (via `ply-rs-bw`) and binary STL (via
//! `stl_io`), written to any `impl Write`; and a reader for both that checks what `compare`
//! needs. Files on disk go through [`ooze_io::write_atomic`].

use crate::mesh::Mesh;
use crate::settings::MeshFormat;
use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{
    Addable, ElementDef, Encoding, Header, Property, PropertyAccess, PropertyAccessResult,
    PropertyDef, PropertyType, ScalarType,
};
use ply_rs_bw::writer::Writer;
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

struct VertexRow([f32; 6]);

impl PropertyAccess for VertexRow {
    fn new() -> Self {
        VertexRow([0.0; 6])
    }
    fn get_float(&self, name: &str) -> Option<f32> {
        let i = ["x", "y", "z", "nx", "ny", "nz"]
            .iter()
            .position(|p| *p == name)?;
        Some(self.0[i])
    }
}

struct FaceRow([u32; 3]);

impl PropertyAccess for FaceRow {
    fn new() -> Self {
        FaceRow([0; 3])
    }
    fn get_list_uint(&self, name: &str) -> Option<&[u32]> {
        (name == "vertex_indices").then_some(&self.0[..])
    }
}

/// Writes `mesh` as binary little-endian PLY: `vertex` with `float x y z nx ny nz` (normals
/// only when the mesh has them) and `face` with `list uchar uint vertex_indices`.
pub fn write_ply<W: Write>(out: &mut W, mesh: &Mesh) -> io::Result<()> {
    let with_normals = mesh.normals.len() == mesh.vertices.len() && !mesh.vertices.is_empty();
    let mut header = Header::new();
    header.encoding = Encoding::BinaryLittleEndian;
    header
        .comments
        .push("written by ooze (ooze-mesh): colour-field surface, marching cubes".to_string());
    let mut vertex = ElementDef::new("vertex".to_string());
    let names: &[&str] = if with_normals {
        &["x", "y", "z", "nx", "ny", "nz"]
    } else {
        &["x", "y", "z"]
    };
    for p in names {
        vertex.properties.add(PropertyDef::new(
            p.to_string(),
            PropertyType::Scalar(ScalarType::Float),
        ));
    }
    vertex.count = mesh.vertices.len();
    let mut face = ElementDef::new("face".to_string());
    face.properties.add(PropertyDef::new(
        "vertex_indices".to_string(),
        PropertyType::List(ScalarType::UChar, ScalarType::UInt),
    ));
    face.count = mesh.triangles.len();
    header.elements.add(vertex.clone());
    header.elements.add(face.clone());
    let vwriter = Writer::<VertexRow>::new();
    vwriter.write_header(out, &header)?;
    let rows: Vec<VertexRow> = (0..mesh.vertices.len())
        .map(|i| {
            let (v, n) = (
                mesh.vertices[i],
                mesh.normals.get(i).copied().unwrap_or([0.0; 3]),
            );
            VertexRow([v[0], v[1], v[2], n[0], n[1], n[2]])
        })
        .collect();
    vwriter.write_payload_of_element(out, &rows, &vertex, &header)?;
    drop(rows);
    let faces: Vec<FaceRow> = mesh.triangles.iter().map(|&t| FaceRow(t)).collect();
    Writer::<FaceRow>::new().write_payload_of_element(out, &faces, &face, &header)?;
    Ok(())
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
    ooze_io::write_atomic(path, |w| match format {
        MeshFormat::Ply => write_ply(w, mesh),
        MeshFormat::Stl => write_stl(w, mesh),
    })
}

#[derive(Default)]
struct ReadVertex([f64; 3], [f32; 3]);

impl PropertyAccess for ReadVertex {
    fn new() -> Self {
        ReadVertex::default()
    }
    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        let (slot, normal) = match name {
            "x" => (0, false),
            "y" => (1, false),
            "z" => (2, false),
            "nx" => (0, true),
            "ny" => (1, true),
            "nz" => (2, true),
            _ => return PropertyAccessResult::Ignored,
        };
        let v = match property {
            Property::Float(v) => v as f64,
            Property::Double(v) => v,
            _ => return PropertyAccessResult::Ignored,
        };
        if normal {
            self.1[slot] = v as f32;
        } else {
            self.0[slot] = v;
        }
        PropertyAccessResult::Set
    }
}

#[derive(Default)]
struct ReadFace(Vec<i64>);

impl PropertyAccess for ReadFace {
    fn new() -> Self {
        ReadFace::default()
    }
    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        if name != "vertex_indices" && name != "vertex_index" {
            return PropertyAccessResult::Ignored;
        }
        self.0 = match property {
            Property::ListInt(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUInt(v) => v.into_iter().map(i64::from).collect(),
            Property::ListShort(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUShort(v) => v.into_iter().map(i64::from).collect(),
            Property::ListChar(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUChar(v) => v.into_iter().map(i64::from).collect(),
            _ => return PropertyAccessResult::Ignored,
        };
        PropertyAccessResult::Set
    }
}

/// Reads a triangle mesh from PLY (ASCII or binary; `x y z` float or double, optional
/// `nx ny nz`, `face` with `vertex_indices`). `path` names the source in errors.
pub fn read_ply<R: BufRead>(source: R, path: &Path) -> Result<Mesh, MeshIoError> {
    let p = || path.to_path_buf();
    let ply_err = |e: &dyn std::fmt::Display| MeshIoError::Ply {
        path: p(),
        message: e.to_string(),
    };
    let mut reader = Reader::new(source);
    let vparser = Parser::<ReadVertex>::new();
    let fparser = Parser::<ReadFace>::new();
    let header = vparser.read_header(&mut reader).map_err(|e| ply_err(&e))?;
    let has = |element: &str, property: &str| {
        header
            .elements
            .get(element)
            .is_some_and(|e| e.properties.get(property).is_some())
    };
    for property in ["x", "y", "z"] {
        if !has("vertex", property) {
            return Err(MeshIoError::MissingProperty {
                path: p(),
                element: "vertex",
                property,
            });
        }
    }
    if !has("face", "vertex_indices") && !has("face", "vertex_index") {
        return Err(MeshIoError::MissingProperty {
            path: p(),
            element: "face",
            property: "vertex_indices",
        });
    }
    let with_normals = ["nx", "ny", "nz"].iter().all(|n| has("vertex", n));
    let (mut vertices, mut faces) = (Vec::new(), Vec::new());
    for (_, element) in &header.elements {
        let expected = element.count;
        let short = |e: &dyn std::fmt::Display| MeshIoError::Invalid {
            path: p(),
            message: format!(
                "truncated or corrupt `{}` data (header promises {expected}): {e}",
                element.name
            ),
        };
        match element.name.as_str() {
            "vertex" => {
                vertices = vparser
                    .read_payload_for_element(&mut reader, element, &header)
                    .map_err(|e| short(&e))?
            }
            "face" => {
                faces = fparser
                    .read_payload_for_element(&mut reader, element, &header)
                    .map_err(|e| short(&e))?
            }
            // Other elements come after the ones we need in every file we know; stop here.
            _ => break,
        }
    }
    let n = vertices.len() as i64;
    let mut mesh = Mesh {
        vertices: vertices.iter().map(|v| v.0.map(|c| c as f32)).collect(),
        normals: if with_normals {
            vertices.iter().map(|v| v.1).collect()
        } else {
            Vec::new()
        },
        triangles: Vec::with_capacity(faces.len()),
    };
    for (i, f) in faces.iter().enumerate() {
        match f.0[..] {
            [a, b, c] if [a, b, c].iter().all(|v| (0..n).contains(v)) => {
                mesh.triangles.push([a as u32, b as u32, c as u32])
            }
            _ => {
                return Err(MeshIoError::Invalid {
                    path: p(),
                    message: format!(
                        "face {i} is not a triangle of valid vertex indices: {:?}",
                        f.0
                    ),
                })
            }
        }
    }
    check_finite(&mesh, path)?;
    Ok(mesh)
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
    let format = ext.ok_or_else(|| MeshIoError::UnknownFormat {
        path: path.to_path_buf(),
    })?;
    let file = std::fs::File::open(path).map_err(|source| MeshIoError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    match format {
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
}
