//! Reading surface meshes (`RUN_DIR/meshes/frame_NNNN.ply`) for rendering.
//!
//! A small PLY reader: ASCII, binary little- and big-endian; `vertex` with `x y z` and
//! optional `nx ny nz` (float or double); `face` with a `vertex_indices` (or
//! `vertex_index`) list, triangles only (polygons are fanned). Other elements and
//! properties are skipped. Every error names the file.

use anyhow::{bail, Context, Result};
use ooze_pov::shapes::Mesh;
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

#[derive(Debug)]
enum Prop {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Prop>,
}

#[derive(Clone, Copy, PartialEq)]
enum Format {
    Ascii,
    Le,
    Be,
}

/// Reads a triangle surface mesh from a PLY file.
pub fn read_surface_ply(path: &Path) -> Result<Mesh> {
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    parse_surface_ply(&bytes)
        .with_context(|| format!("{}: not a usable surface mesh", path.display()))
}

/// Parses PLY bytes (see the module docs).
pub fn parse_surface_ply(bytes: &[u8]) -> Result<Mesh> {
    let end = find(bytes, b"end_header").context("no `end_header` line")?;
    let mut body = end + b"end_header".len();
    if bytes.get(body) == Some(&b'\r') {
        body += 1;
    }
    if bytes.get(body) != Some(&b'\n') {
        bail!("`end_header` is not followed by a newline");
    }
    body += 1;
    let header = std::str::from_utf8(&bytes[..end]).context("header is not text")?;
    let mut lines = header.lines().map(str::trim);
    if lines.next() != Some("ply") {
        bail!("does not start with `ply`");
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for (n, line) in lines.enumerate() {
        let w: Vec<&str> = line.split_whitespace().collect();
        let bad = || format!("header line {}: cannot read `{line}`", n + 2);
        match w.first().copied() {
            None | Some("comment") | Some("obj_info") => {}
            Some("format") => {
                format = Some(match w.get(1).copied() {
                    Some("ascii") => Format::Ascii,
                    Some("binary_little_endian") => Format::Le,
                    Some("binary_big_endian") => Format::Be,
                    _ => bail!(bad()),
                })
            }
            Some("element") => {
                let (Some(name), Some(count)) = (w.get(1), w.get(2)) else {
                    bail!(bad())
                };
                let count = count.parse().with_context(bad)?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let el = elements
                    .last_mut()
                    .with_context(|| format!("{}: property before any element", bad()))?;
                if w.get(1) == Some(&"list") {
                    let (Some(c), Some(i), Some(name)) = (w.get(2), w.get(3), w.get(4)) else {
                        bail!(bad())
                    };
                    let c = Scalar::parse(c).with_context(bad)?;
                    let i = Scalar::parse(i).with_context(bad)?;
                    el.props.push(Prop::List(name.to_string(), c, i));
                } else {
                    let (Some(t), Some(name)) = (w.get(1), w.get(2)) else {
                        bail!(bad())
                    };
                    let t = Scalar::parse(t).with_context(bad)?;
                    el.props.push(Prop::Scalar(name.to_string(), t));
                }
            }
            Some(_) => bail!(bad()),
        }
    }
    let format = format.context("no `format` line in the header")?;
    let mut r = Reader {
        bytes,
        pos: body,
        format,
    };
    let mut mesh = Mesh::default();
    let mut saw_vertex = false;
    for el in &elements {
        match el.name.as_str() {
            "vertex" => {
                saw_vertex = true;
                let find_prop = |n: &str| {
                    el.props
                        .iter()
                        .position(|p| matches!(p, Prop::Scalar(name, _) if name == n))
                };
                let xyz = ["x", "y", "z"].map(find_prop);
                let nrm = ["nx", "ny", "nz"].map(find_prop);
                if xyz.iter().any(Option::is_none) {
                    bail!("the vertex element has no x, y and z properties");
                }
                let has_n = nrm.iter().all(Option::is_some);
                mesh.vertices.reserve(el.count);
                let mut vals = vec![0f64; el.props.len()];
                for v in 0..el.count {
                    for (k, p) in el.props.iter().enumerate() {
                        vals[k] = match p {
                            Prop::Scalar(_, t) => {
                                r.scalar(*t).with_context(|| format!("vertex {v}"))?
                            }
                            Prop::List(_, c, t) => {
                                let n = r.scalar(*c)? as usize;
                                for _ in 0..n {
                                    r.scalar(*t)?;
                                }
                                0.0
                            }
                        };
                    }
                    let g = |i: [Option<usize>; 3]| i.map(|k| vals[k.unwrap()] as f32);
                    mesh.vertices.push(g(xyz));
                    if has_n {
                        mesh.normals.push(g(nrm));
                    }
                }
            }
            "face" => {
                let idx = el
                    .props
                    .iter()
                    .position(|p| matches!(p, Prop::List(n, _, _) if n == "vertex_indices" || n == "vertex_index"))
                    .context("the face element has no vertex_indices list")?;
                mesh.triangles.reserve(el.count);
                let mut poly = Vec::new();
                for f in 0..el.count {
                    for (k, p) in el.props.iter().enumerate() {
                        match p {
                            Prop::Scalar(_, t) => {
                                r.scalar(*t)?;
                            }
                            Prop::List(_, c, t) => {
                                let n = r.scalar(*c).with_context(|| format!("face {f}"))?;
                                if !(0.0..=1e6).contains(&n) {
                                    bail!("face {f} has {n} corners");
                                }
                                poly.clear();
                                for _ in 0..n as usize {
                                    let i = r.scalar(*t).with_context(|| format!("face {f}"))?;
                                    if k == idx {
                                        if i < 0.0 || i > u32::MAX as f64 {
                                            bail!("face {f} refers to vertex {i}");
                                        }
                                        poly.push(i as u32);
                                    }
                                }
                                if k == idx {
                                    if poly.len() < 3 {
                                        bail!(
                                            "face {f} has {} corners (want at least 3)",
                                            poly.len()
                                        );
                                    }
                                    for j in 1..poly.len() - 1 {
                                        mesh.triangles.push([poly[0], poly[j], poly[j + 1]]);
                                    }
                                }
                            }
                        }
                    }
                }
            }
            _ => {
                for _ in 0..el.count {
                    for p in &el.props {
                        match p {
                            Prop::Scalar(_, t) => {
                                r.scalar(*t)?;
                            }
                            Prop::List(_, c, t) => {
                                let n = r.scalar(*c)? as usize;
                                for _ in 0..n {
                                    r.scalar(*t)?;
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    if !saw_vertex {
        bail!("no vertex element");
    }
    let n = mesh.vertices.len();
    if let Some((f, t)) = mesh
        .triangles
        .iter()
        .enumerate()
        .find(|(_, t)| t.iter().any(|&i| i as usize >= n))
    {
        bail!(
            "triangle {f} refers to vertex {}, but there are {n} vertices",
            t.iter().max().unwrap()
        );
    }
    Ok(mesh)
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    format: Format,
}

impl Reader<'_> {
    fn scalar(&mut self, t: Scalar) -> Result<f64> {
        if self.format == Format::Ascii {
            return self.ascii();
        }
        let n = t.size();
        let Some(raw) = self.bytes.get(self.pos..self.pos + n) else {
            bail!("file ends early (truncated at byte {})", self.bytes.len());
        };
        self.pos += n;
        let mut b = [0u8; 8];
        b[..n].copy_from_slice(raw);
        if self.format == Format::Be {
            b[..n].reverse();
        }
        Ok(match t {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(b),
        })
    }

    fn ascii(&mut self) -> Result<f64> {
        while self.pos < self.bytes.len() && self.bytes[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        let start = self.pos;
        while self.pos < self.bytes.len() && !self.bytes[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        if start == self.pos {
            bail!("file ends early");
        }
        let tok = std::str::from_utf8(&self.bytes[start..self.pos]).unwrap_or("?");
        tok.parse()
            .with_context(|| format!("`{tok}` is not a number"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn binary(vertices: &[[f32; 6]], faces: &[[u32; 3]]) -> Vec<u8> {
        let mut b = format!(
            "ply\nformat binary_little_endian 1.0\ncomment ooze\nelement vertex {}\n\
             property float x\nproperty float y\nproperty float z\n\
             property float nx\nproperty float ny\nproperty float nz\n\
             element face {}\nproperty list uchar uint vertex_indices\nend_header\n",
            vertices.len(),
            faces.len()
        )
        .into_bytes();
        for v in vertices {
            for c in v {
                b.extend_from_slice(&c.to_le_bytes());
            }
        }
        for f in faces {
            b.push(3);
            for i in f {
                b.extend_from_slice(&i.to_le_bytes());
            }
        }
        b
    }

    #[test]
    fn reads_binary_with_normals() {
        let v = [
            [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            [0.0, 1.5, -2.0, 0.0, 0.0, 1.0],
        ];
        let m = parse_surface_ply(&binary(&v, &[[0, 1, 2]])).unwrap();
        assert_eq!(
            m.vertices,
            vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.5, -2.0]]
        );
        assert_eq!(m.normals.len(), 3);
        assert_eq!(m.triangles, vec![[0, 1, 2]]);
    }

    #[test]
    fn reads_ascii_quads_as_two_triangles() {
        let text = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
                    property float z\nelement face 1\nproperty list uchar int vertex_index\nend_header\n\
                    0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
        let m = parse_surface_ply(text.as_bytes()).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert!(m.normals.is_empty());
    }

    #[test]
    fn truncated_and_bad_index_files_are_errors() {
        let v = [[0.0; 6]; 3];
        let mut b = binary(&v, &[[0, 1, 2]]);
        b.truncate(b.len() - 2);
        let e = format!("{:#}", parse_surface_ply(&b).unwrap_err());
        assert!(e.contains("ends early"), "{e}");
        let e = format!(
            "{:#}",
            parse_surface_ply(&binary(&v, &[[0, 1, 7]])).unwrap_err()
        );
        assert!(e.contains("refers to vertex 7"), "{e}");
        let e = format!("{:#}", parse_surface_ply(b"solid stl\n").unwrap_err());
        assert!(e.contains("end_header"), "{e}");
    }
}
