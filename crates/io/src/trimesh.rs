//! Closed triangle meshes read from PLY (ASCII or binary), for sampling bodies by an
//! inside test. A mesh that is not closed has no inside, so reading checks it.

use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{Property, PropertyAccess, PropertyAccessResult};
use std::collections::HashMap;
use std::io::BufReader;
use std::path::{Path, PathBuf};

/// A triangle mesh: vertex positions and counter-clockwise (outward) triangles.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    pub vertices: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

/// Why a mesh could not be used.
#[derive(Debug, thiserror::Error)]
pub enum TriMeshError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a valid PLY file: {message}")]
    Ply { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("{path}: mesh is not closed: {open} edges are not shared by exactly two triangles (first: vertices {first:?})")]
    NotClosed {
        path: PathBuf,
        open: usize,
        first: [u32; 2],
    },
}

#[derive(Default)]
struct Vertex([f64; 3]);

impl PropertyAccess for Vertex {
    fn new() -> Self {
        Vertex::default()
    }
    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        let i = match name {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => return PropertyAccessResult::Ignored,
        };
        match property {
            Property::Float(v) => self.0[i] = v as f64,
            Property::Double(v) => self.0[i] = v,
            _ => return PropertyAccessResult::Ignored,
        }
        PropertyAccessResult::Set
    }
}

#[derive(Default)]
struct Face(Vec<i64>);

impl PropertyAccess for Face {
    fn new() -> Self {
        Face::default()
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

/// Reads a closed triangle mesh from the PLY file at `path`.
pub fn read_trimesh_file(path: &Path) -> Result<TriMesh, TriMeshError> {
    let p = || path.to_path_buf();
    let file =
        std::fs::File::open(path).map_err(|source| TriMeshError::Io { path: p(), source })?;
    let mut reader = ply_rs_bw::parser::Reader::new(BufReader::new(file));
    let vparser = Parser::<Vertex>::new();
    let fparser = Parser::<Face>::new();
    let header = vparser
        .read_header(&mut reader)
        .map_err(|e| TriMeshError::Ply {
            path: p(),
            message: e.to_string(),
        })?;
    let (mut vertices, mut faces) = (Vec::new(), Vec::new());
    for (_, element) in &header.elements {
        let bad = |e: ply_rs_bw::parser::ParseError| TriMeshError::Ply {
            path: p(),
            message: e.to_string(),
        };
        match element.name.as_str() {
            "vertex" => {
                vertices = vparser
                    .read_payload_for_element(&mut reader, element, &header)
                    .map_err(bad)?
            }
            "face" => {
                faces = fparser
                    .read_payload_for_element(&mut reader, element, &header)
                    .map_err(bad)?
            }
            other => {
                return Err(TriMeshError::Invalid {
                    path: p(),
                    message: format!("unexpected element `{other}`"),
                })
            }
        }
    }
    let mesh = TriMesh {
        vertices: vertices
            .iter()
            .map(|v| [v.0[0] as f32, v.0[1] as f32, v.0[2] as f32])
            .collect(),
        triangles: faces
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let n = vertices.len() as i64;
                match f.0[..] {
                    [a, b, c] if [a, b, c].iter().all(|&v| (0..n).contains(&v)) => {
                        Ok([a as u32, b as u32, c as u32])
                    }
                    _ => Err(TriMeshError::Invalid {
                        path: p(),
                        message: format!(
                            "face {i} is not a triangle of valid vertex indices: {:?}",
                            f.0
                        ),
                    }),
                }
            })
            .collect::<Result<_, _>>()?,
    };
    if mesh.triangles.is_empty() {
        return Err(TriMeshError::Invalid {
            path: p(),
            message: "mesh has no triangles".into(),
        });
    }
    if let Some(v) = mesh
        .vertices
        .iter()
        .position(|v| v.iter().any(|c| !c.is_finite()))
    {
        return Err(TriMeshError::Invalid {
            path: p(),
            message: format!("vertex {v} is not finite"),
        });
    }
    check_closed(&mesh).map_err(|(open, first)| TriMeshError::NotClosed {
        path: p(),
        open,
        first,
    })?;
    Ok(mesh)
}

/// Checks that every edge is shared by exactly two triangles, once in each direction
/// (closed and consistently oriented). Returns the number of bad edges and the first one.
pub fn check_closed(mesh: &TriMesh) -> Result<(), (usize, [u32; 2])> {
    let mut directed: HashMap<(u32, u32), u32> = HashMap::with_capacity(mesh.triangles.len() * 3);
    for t in &mesh.triangles {
        for k in 0..3 {
            *directed.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
        }
    }
    let mut bad: Vec<[u32; 2]> = directed
        .iter()
        .filter(|(&(a, b), &n)| n != 1 || directed.get(&(b, a)) != Some(&1))
        .map(|(&(a, b), _)| [a.min(b), a.max(b)])
        .collect();
    bad.sort_unstable();
    bad.dedup();
    match bad.first() {
        None => Ok(()),
        Some(&first) => Err((bad.len(), first)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra() -> TriMesh {
        TriMesh {
            vertices: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        }
    }

    #[test]
    fn closed_tetrahedron_passes_and_open_one_fails() {
        assert!(check_closed(&tetra()).is_ok());
        let mut open = tetra();
        open.triangles.pop();
        assert_eq!(check_closed(&open).unwrap_err().0, 3);
        let mut flipped = tetra();
        flipped.triangles[0] = [0, 1, 2];
        assert!(check_closed(&flipped).is_err());
    }

    #[test]
    fn reads_the_shipped_bunny_as_closed() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/meshes/bunny.ply");
        let mesh = read_trimesh_file(&path).unwrap();
        // shared/data/README.md: 1839 vertices, 3674 triangles, watertight.
        assert_eq!((mesh.vertices.len(), mesh.triangles.len()), (1839, 3674));
    }
}
