//! The one triangle-mesh type of ooze, and its measures: area, enclosed volume, centroid,
//! bounding box, and a topology report (closed, manifold, oriented, Euler characteristic,
//! components). Sums are kept in f64.
//!
//! It lives here, in the lowest crate that needs it: a `mesh` body's surface is one
//! ([`crate::shapes::sample`]); the mesher writes them (`ooze_mesh::Mesh` is this type) and
//! the POV-Ray emitter draws them (`ooze_pov::Mesh` is this type too). Vertices are
//! f32, as mesh files store them; the body sampler turns them to f64 itself (exactly).

use rayon::prelude::*;

/// An indexed triangle mesh. Triangles wind counter-clockwise seen from outside, so their
/// normals (and `normals`, when present) point out of the enclosed volume.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions (m).
    pub vertices: Vec<[f32; 3]>,
    /// Unit vertex normals, one per vertex, or empty when the source had none.
    pub normals: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

/// What [`Mesh::topology`] found.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Topology {
    pub vertices: usize,
    pub edges: usize,
    pub triangles: usize,
    /// Edges not shared by exactly two triangles.
    pub boundary_or_nonmanifold_edges: usize,
    /// Edges whose two triangles run them in the same direction (inconsistent winding).
    pub misoriented_edges: usize,
    /// Triangles with a repeated vertex or zero area.
    pub degenerate: usize,
    /// V - E + F (2 per closed sphere-like component).
    pub euler: i64,
    /// Connected components (through shared vertices).
    pub components: usize,
}

impl Topology {
    /// Every edge shared by exactly two triangles, consistently wound, none degenerate.
    pub fn is_closed_manifold(&self) -> bool {
        self.boundary_or_nonmanifold_edges == 0
            && self.misoriented_edges == 0
            && self.degenerate == 0
    }
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl Mesh {
    /// True when the mesh has no triangle.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    fn corner(&self, t: &[u32; 3], k: usize) -> [f64; 3] {
        self.vertices[t[k] as usize].map(f64::from)
    }

    /// Appends `other` (indices shifted).
    pub fn append(&mut self, other: &Mesh) {
        let base = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.normals.extend_from_slice(&other.normals);
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
        );
    }

    /// Total area (m^2).
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let (a, b, c) = (self.corner(t, 0), self.corner(t, 1), self.corner(t, 2));
                0.5 * dot(cross(sub(b, a), sub(c, a)), cross(sub(b, a), sub(c, a))).sqrt()
            })
            .sum()
    }

    /// Signed enclosed volume (m^3) by the divergence theorem: positive for a closed mesh
    /// wound outward. Computed relative to the first vertex, to limit round-off.
    pub fn signed_volume(&self) -> f64 {
        let Some(o) = self.vertices.first().map(|v| v.map(f64::from)) else {
            return 0.0;
        };
        self.triangles
            .iter()
            .map(|t| {
                let (a, b, c) = (
                    sub(self.corner(t, 0), o),
                    sub(self.corner(t, 1), o),
                    sub(self.corner(t, 2), o),
                );
                dot(a, cross(b, c)) / 6.0
            })
            .sum()
    }

    /// Centroid of the enclosed volume (m), for a closed mesh with non-zero volume; else the
    /// area-weighted centroid of the surface; `None` for an empty mesh.
    pub fn centroid(&self) -> Option<[f64; 3]> {
        self.centroid_with(self.topology().is_closed_manifold())
    }

    /// [`Mesh::centroid`] when closedness is already known.
    pub fn centroid_with(&self, closed: bool) -> Option<[f64; 3]> {
        let o = self.vertices.first()?.map(f64::from);
        let (mut vol, mut mv) = (0.0, [0.0; 3]);
        let (mut area, mut ma) = (0.0, [0.0; 3]);
        for t in &self.triangles {
            let (a, b, c) = (
                sub(self.corner(t, 0), o),
                sub(self.corner(t, 1), o),
                sub(self.corner(t, 2), o),
            );
            let v = dot(a, cross(b, c)) / 6.0;
            let s = 0.5 * dot(cross(sub(b, a), sub(c, a)), cross(sub(b, a), sub(c, a))).sqrt();
            vol += v;
            area += s;
            for k in 0..3 {
                mv[k] += v * (a[k] + b[k] + c[k]) / 4.0;
                ma[k] += s * (a[k] + b[k] + c[k]) / 3.0;
            }
        }
        let (w, m) = if closed && vol.abs() > 0.0 {
            (vol, mv)
        } else {
            (area, ma)
        };
        if w == 0.0 {
            return Some(o);
        }
        Some([o[0] + m[0] / w, o[1] + m[1] / w, o[2] + m[2] / w])
    }

    /// Axis-aligned bounding box (min, max), `None` for a mesh with no vertex.
    pub fn bounding_box(&self) -> Option<([f32; 3], [f32; 3])> {
        let first = *self.vertices.first()?;
        Some(self.vertices.iter().fold((first, first), |(lo, hi), v| {
            (
                [lo[0].min(v[0]), lo[1].min(v[1]), lo[2].min(v[2])],
                [hi[0].max(v[0]), hi[1].max(v[1]), hi[2].max(v[2])],
            )
        }))
    }

    /// Counts edges, checks closedness and winding, and finds components.
    pub fn topology(&self) -> Topology {
        // Every directed edge as (min << 32 | max) << 1 | (runs min -> max), sorted, so each
        // undirected edge is one run.
        let degenerate = self
            .triangles
            .par_iter()
            .filter(|t| {
                let (a, b, c) = (self.corner(t, 0), self.corner(t, 1), self.corner(t, 2));
                let n = cross(sub(b, a), sub(c, a));
                t[0] == t[1] || t[1] == t[2] || t[0] == t[2] || dot(n, n) == 0.0
            })
            .count();
        let mut directed: Vec<u64> = self
            .triangles
            .par_iter()
            .flat_map_iter(|t| {
                (0..3).map(move |k| {
                    let (u, v) = (t[k], t[(k + 1) % 3]);
                    ((u.min(v) as u64) << 32 | u.max(v) as u64) << 1 | (u < v) as u64
                })
            })
            .collect();
        directed.par_sort_unstable();
        let (mut edges, mut boundary, mut misoriented) = (0usize, 0usize, 0usize);
        let mut i = 0;
        while i < directed.len() {
            let mut j = i;
            while j < directed.len() && directed[j] >> 1 == directed[i] >> 1 {
                j += 1;
            }
            let forward = directed[i..j].iter().filter(|&&d| d & 1 == 1).count();
            edges += 1;
            if j - i != 2 {
                boundary += 1;
            } else if forward != 1 {
                misoriented += 1;
            }
            i = j;
        }
        // Union-find over vertices used by triangles.
        let mut parent: Vec<u32> = (0..self.vertices.len() as u32).collect();
        fn root(parent: &mut [u32], mut x: u32) -> u32 {
            while parent[x as usize] != x {
                parent[x as usize] = parent[parent[x as usize] as usize];
                x = parent[x as usize];
            }
            x
        }
        let mut used = vec![false; self.vertices.len()];
        for t in &self.triangles {
            for k in 0..3 {
                used[t[k] as usize] = true;
                let (a, b) = (root(&mut parent, t[k]), root(&mut parent, t[(k + 1) % 3]));
                parent[a as usize] = b;
            }
        }
        let components = (0..self.vertices.len() as u32)
            .filter(|&v| used[v as usize] && root(&mut parent, v) == v)
            .count();
        let nv = used.iter().filter(|&&u| u).count();
        Topology {
            vertices: nv,
            edges,
            triangles: self.triangles.len(),
            boundary_or_nonmanifold_edges: boundary,
            misoriented_edges: misoriented,
            degenerate,
            euler: nv as i64 - edges as i64 + self.triangles.len() as i64,
            components,
        }
    }

    /// Unit normal of each triangle (zero for a degenerate one).
    pub fn face_normals(&self) -> Vec<[f32; 3]> {
        self.triangles
            .iter()
            .map(|t| {
                let (a, b, c) = (self.corner(t, 0), self.corner(t, 1), self.corner(t, 2));
                let n = cross(sub(b, a), sub(c, a));
                let l = dot(n, n).sqrt();
                if l > 0.0 {
                    n.map(|v| (v / l) as f32)
                } else {
                    [0.0; 3]
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unit cube [0,1]^3 as 12 outward triangles.
    pub(crate) fn cube() -> Mesh {
        let vertices = (0..8)
            .map(|i| [(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32])
            .collect();
        let triangles = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        Mesh {
            vertices,
            normals: vec![],
            triangles,
        }
    }

    #[test]
    fn unit_cube_measures() {
        let m = cube();
        assert!((m.area() - 6.0).abs() < 1e-12);
        assert!((m.signed_volume() - 1.0).abs() < 1e-12);
        let c = m.centroid().unwrap();
        assert!(c.iter().all(|v| (v - 0.5).abs() < 1e-12), "{c:?}");
        let t = m.topology();
        assert!(t.is_closed_manifold(), "{t:?}");
        assert_eq!((t.euler, t.components, t.edges), (2, 1, 18));
        assert_eq!(m.bounding_box(), Some(([0.0; 3], [1.0; 3])));
    }

    #[test]
    fn open_and_flipped_meshes_are_reported() {
        let mut open = cube();
        open.triangles.pop();
        assert_eq!(open.topology().boundary_or_nonmanifold_edges, 3);
        let mut flipped = cube();
        flipped.triangles[0] = [0, 1, 2];
        assert_eq!(flipped.topology().misoriented_edges, 3);
        let mut inverted = cube();
        inverted.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        assert!((inverted.signed_volume() + 1.0).abs() < 1e-12);
    }
}
