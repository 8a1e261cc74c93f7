//! Comparing two closed surfaces: symmetric Hausdorff distance, mean surface distance both
//! ways, and the area, enclosed volume, bounding box and centroid of each, with differences.
//!
//! Distances are from the vertices of one surface to the nearest point of the other surface's
//! triangles, found through a bounding-volume hierarchy searched nearest-box-first, so each
//! query touches only nearby triangles. The mean is area-weighted (each vertex carries a
//! third of the area of its triangles). Sampled at vertices, the Hausdorff distance may fall
//! short of the exact one by at most the distance from a surface point to its nearest vertex
//! (under one edge length; for marching-cubes meshes, under one cell).

use crate::Mesh;
use rayon::prelude::*;
use serde::Serialize;

/// Why two meshes could not be compared.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CompareError {
    #[error("mesh {which} has no triangles")]
    Empty { which: &'static str },
    #[error("mesh {which} is not closed: {edges} edges are not shared by exactly two consistently wound triangles, so it encloses no volume")]
    NotClosed { which: &'static str, edges: usize },
}

/// Measures of one surface.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SurfaceStats {
    pub vertices: usize,
    pub triangles: usize,
    /// Connected components.
    pub components: usize,
    /// Area (m^2).
    pub area: f64,
    /// Enclosed volume (m^3), positive when wound outward.
    pub volume: f64,
    pub bbox_min: [f64; 3],
    pub bbox_max: [f64; 3],
    /// Centroid of the enclosed volume (m).
    pub centroid: [f64; 3],
}

/// The result of [`compare`]; lengths in the meshes' unit (m).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    pub a: SurfaceStats,
    pub b: SurfaceStats,
    /// max(max_a_to_b, max_b_to_a).
    pub hausdorff: f64,
    /// Largest distance from a sample of A to B.
    pub max_a_to_b: f64,
    pub max_b_to_a: f64,
    /// Area-weighted mean distance from A to B.
    pub mean_a_to_b: f64,
    pub mean_b_to_a: f64,
    /// B minus A.
    pub area_difference: f64,
    pub volume_difference: f64,
    /// (B - A) / A.
    pub volume_relative_difference: f64,
    pub centroid_difference: [f64; 3],
    pub centroid_distance: f64,
    pub bbox_min_difference: [f64; 3],
    pub bbox_max_difference: [f64; 3],
}

/// Measures one closed mesh.
pub(crate) fn stats(mesh: &Mesh, which: &'static str) -> Result<SurfaceStats, CompareError> {
    if mesh.triangles.is_empty() {
        return Err(CompareError::Empty { which });
    }
    let t = mesh.topology();
    if t.boundary_or_nonmanifold_edges + t.misoriented_edges > 0 {
        return Err(CompareError::NotClosed {
            which,
            edges: t.boundary_or_nonmanifold_edges + t.misoriented_edges,
        });
    }
    let (lo, hi) = mesh
        .bounding_box()
        .expect("a mesh with triangles has vertices");
    Ok(SurfaceStats {
        vertices: mesh.vertices.len(),
        triangles: mesh.triangles.len(),
        components: t.components,
        area: mesh.area(),
        volume: mesh.signed_volume(),
        bbox_min: lo.map(f64::from),
        bbox_max: hi.map(f64::from),
        centroid: mesh.centroid_with(true).expect("non-empty"),
    })
}

/// Compares two closed meshes.
pub fn compare(a: &Mesh, b: &Mesh) -> Result<Comparison, CompareError> {
    let (sa, sb) = (stats(a, "A")?, stats(b, "B")?);
    let (ia, ib) = (TriangleIndex::new(a), TriangleIndex::new(b));
    let (max_ab, mean_ab) = one_way(a, &ib);
    let (max_ba, mean_ba) = one_way(b, &ia);
    let d3 = |x: [f64; 3], y: [f64; 3]| [y[0] - x[0], y[1] - x[1], y[2] - x[2]];
    let cd = d3(sa.centroid, sb.centroid);
    Ok(Comparison {
        hausdorff: max_ab.max(max_ba),
        max_a_to_b: max_ab,
        max_b_to_a: max_ba,
        mean_a_to_b: mean_ab,
        mean_b_to_a: mean_ba,
        area_difference: sb.area - sa.area,
        volume_difference: sb.volume - sa.volume,
        volume_relative_difference: (sb.volume - sa.volume) / sa.volume,
        centroid_difference: cd,
        centroid_distance: (cd[0] * cd[0] + cd[1] * cd[1] + cd[2] * cd[2]).sqrt(),
        bbox_min_difference: d3(sa.bbox_min, sb.bbox_min),
        bbox_max_difference: d3(sa.bbox_max, sb.bbox_max),
        a: sa,
        b: sb,
    })
}

/// (max, area-weighted mean) distance from the vertices of `from` to the surface in `to`;
/// each vertex weighs a third of the area of its triangles.
fn one_way(from: &Mesh, to: &TriangleIndex<'_>) -> (f64, f64) {
    let dv: Vec<f64> = from
        .vertices
        .par_iter()
        .map(|v| to.distance(v.map(f64::from)))
        .collect();
    let mut weight = vec![0.0f64; from.vertices.len()];
    for t in &from.triangles {
        let p = t.map(|i| from.vertices[i as usize].map(f64::from));
        let s = 0.5 * norm(cross(sub(p[1], p[0]), sub(p[2], p[0])));
        for &i in t {
            weight[i as usize] += s / 3.0;
        }
    }
    let area: f64 = weight.iter().sum();
    let sum: f64 = dv.iter().zip(&weight).map(|(d, w)| d * w).sum();
    // Vertices that no triangle uses do not count.
    let max = dv
        .iter()
        .zip(&weight)
        .filter(|(_, &w)| w > 0.0)
        .map(|(d, _)| *d)
        .fold(0.0, f64::max);
    (max, if area > 0.0 { sum / area } else { 0.0 })
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// Squared distance from `p` to triangle `abc` (Ericson, "Real-Time Collision Detection",
/// 5.1.5: closest point by Voronoi regions).
pub(crate) fn point_triangle_distance2(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let (ab, ac, ap) = (sub(b, a), sub(c, a), sub(p, a));
    let (d1, d2) = (dot(ab, ap), dot(ac, ap));
    let at = |q: [f64; 3]| {
        let d = sub(p, q);
        dot(d, d)
    };
    let lerp = |x: [f64; 3], y: [f64; 3], t: f64| {
        [
            x[0] + t * (y[0] - x[0]),
            x[1] + t * (y[1] - x[1]),
            x[2] + t * (y[2] - x[2]),
        ]
    };
    if d1 <= 0.0 && d2 <= 0.0 {
        return at(a);
    }
    let bp = sub(p, b);
    let (d3, d4) = (dot(ab, bp), dot(ac, bp));
    if d3 >= 0.0 && d4 <= d3 {
        return at(b);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return at(lerp(a, b, d1 / (d1 - d3)));
    }
    let cp = sub(p, c);
    let (d5, d6) = (dot(ab, cp), dot(ac, cp));
    if d6 >= 0.0 && d5 <= d6 {
        return at(c);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return at(lerp(a, c, d2 / (d2 - d6)));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return at(lerp(b, c, (d4 - d3) / ((d4 - d3) + (d5 - d6))));
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    at([
        a[0] + ab[0] * v + ac[0] * w,
        a[1] + ab[1] * v + ac[1] * w,
        a[2] + ab[2] * v + ac[2] * w,
    ])
}

/// A bounding-volume hierarchy over a mesh's triangles (median splits along the longest
/// axis, leaves of at most [`LEAF`] triangles), searched nearest-box-first, so a query costs
/// about log(n) box tests however far the point is from the surface.
pub(crate) struct TriangleIndex<'a> {
    mesh: &'a Mesh,
    nodes: Vec<Node>,
    /// Triangle ids in leaf order.
    order: Vec<u32>,
}

const LEAF: usize = 4;

#[derive(Clone, Copy)]
struct Node {
    lo: [f64; 3],
    hi: [f64; 3],
    /// Leaf: first index into `order`; inner node: index of the left child (right = left + 1).
    start: u32,
    /// Leaf: number of triangles; inner node: 0.
    count: u32,
}

fn box_distance2(p: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> f64 {
    let mut d = 0.0;
    for k in 0..3 {
        let e = (lo[k] - p[k]).max(p[k] - hi[k]).max(0.0);
        d += e * e;
    }
    d
}

impl<'a> TriangleIndex<'a> {
    pub(crate) fn new(mesh: &'a Mesh) -> Self {
        let vert = |i: u32| mesh.vertices[i as usize].map(f64::from);
        let boxes: Vec<([f64; 3], [f64; 3], [f64; 3])> = mesh
            .triangles
            .par_iter()
            .map(|t| {
                let p = t.map(vert);
                let lo = [0, 1, 2].map(|k| p[0][k].min(p[1][k]).min(p[2][k]));
                let hi = [0, 1, 2].map(|k| p[0][k].max(p[1][k]).max(p[2][k]));
                (lo, hi, [0, 1, 2].map(|k| lo[k] + hi[k]))
            })
            .collect();
        let mut order: Vec<u32> = (0..mesh.triangles.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * mesh.triangles.len() / LEAF + 1);
        if !order.is_empty() {
            nodes.push(Node {
                lo: [0.0; 3],
                hi: [0.0; 3],
                start: 0,
                count: 0,
            });
            // (node, range) still to split.
            let mut stack = vec![(0usize, 0usize, order.len())];
            while let Some((node, a, b)) = stack.pop() {
                let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
                for &t in &order[a..b] {
                    let (tl, th, _) = boxes[t as usize];
                    for k in 0..3 {
                        lo[k] = lo[k].min(tl[k]);
                        hi[k] = hi[k].max(th[k]);
                    }
                }
                nodes[node].lo = lo;
                nodes[node].hi = hi;
                if b - a <= LEAF {
                    nodes[node].start = a as u32;
                    nodes[node].count = (b - a) as u32;
                    continue;
                }
                let axis = (0..3)
                    .max_by(|&i, &j| (hi[i] - lo[i]).total_cmp(&(hi[j] - lo[j])))
                    .unwrap_or(0);
                let mid = (a + b) / 2;
                order[a..b].select_nth_unstable_by(mid - a, |&x, &y| {
                    boxes[x as usize].2[axis].total_cmp(&boxes[y as usize].2[axis])
                });
                let left = nodes.len();
                nodes.push(Node {
                    lo,
                    hi,
                    start: 0,
                    count: 0,
                });
                nodes.push(Node {
                    lo,
                    hi,
                    start: 0,
                    count: 0,
                });
                nodes[node].start = left as u32;
                stack.push((left, a, mid));
                stack.push((left + 1, mid, b));
            }
        }
        TriangleIndex { mesh, nodes, order }
    }

    /// Distance from `p` to the nearest triangle (infinite for a mesh with none).
    pub(crate) fn distance(&self, p: [f64; 3]) -> f64 {
        if self.nodes.is_empty() {
            return f64::INFINITY;
        }
        let vert = |i: u32| self.mesh.vertices[i as usize].map(f64::from);
        let mut best = f64::INFINITY;
        let mut stack: Vec<(f64, u32)> = Vec::with_capacity(64);
        stack.push((box_distance2(p, self.nodes[0].lo, self.nodes[0].hi), 0));
        while let Some((d, n)) = stack.pop() {
            if d >= best {
                continue;
            }
            let node = self.nodes[n as usize];
            if node.count > 0 {
                for &t in &self.order[node.start as usize..(node.start + node.count) as usize] {
                    let tri = self.mesh.triangles[t as usize];
                    best = best.min(point_triangle_distance2(
                        p,
                        vert(tri[0]),
                        vert(tri[1]),
                        vert(tri[2]),
                    ));
                }
            } else {
                let (l, r) = (node.start, node.start + 1);
                let dl = box_distance2(p, self.nodes[l as usize].lo, self.nodes[l as usize].hi);
                let dr = box_distance2(p, self.nodes[r as usize].lo, self.nodes[r as usize].hi);
                // Nearer child on top of the stack, so it is searched first.
                if dl < dr {
                    stack.push((dr, r));
                    stack.push((dl, l));
                } else {
                    stack.push((dl, l));
                    stack.push((dr, r));
                }
            }
        }
        best.sqrt()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// An icosphere of radius `r` about `c`, subdivided `n` times (outward winding).
    pub(crate) fn icosphere(r: f64, c: [f64; 3], n: usize) -> Mesh {
        let t = (1.0 + 5f64.sqrt()) / 2.0;
        let mut v: Vec<[f64; 3]> = vec![
            [-1.0, t, 0.0],
            [1.0, t, 0.0],
            [-1.0, -t, 0.0],
            [1.0, -t, 0.0],
            [0.0, -1.0, t],
            [0.0, 1.0, t],
            [0.0, -1.0, -t],
            [0.0, 1.0, -t],
            [t, 0.0, -1.0],
            [t, 0.0, 1.0],
            [-t, 0.0, -1.0],
            [-t, 0.0, 1.0],
        ];
        let mut f: Vec<[u32; 3]> = vec![
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ];
        for _ in 0..n {
            let mut mid = std::collections::HashMap::new();
            let mut nf = Vec::new();
            let mut m = |a: u32, b: u32, v: &mut Vec<[f64; 3]>| {
                *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    let (p, q) = (v[a as usize], v[b as usize]);
                    v.push([
                        (p[0] + q[0]) / 2.0,
                        (p[1] + q[1]) / 2.0,
                        (p[2] + q[2]) / 2.0,
                    ]);
                    v.len() as u32 - 1
                })
            };
            for &[a, b, c] in &f {
                let (ab, bc, ca) = (m(a, b, &mut v), m(b, c, &mut v), m(c, a, &mut v));
                nf.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
            }
            f = nf;
        }
        let vertices = v
            .iter()
            .map(|p| {
                let l = norm(*p);
                [0, 1, 2].map(|k| (c[k] + r * p[k] / l) as f32)
            })
            .collect();
        Mesh {
            vertices,
            normals: vec![],
            triangles: f,
        }
    }

    #[test]
    fn index_distance_matches_brute_force() {
        let mesh = icosphere(1.0, [0.3, -0.2, 0.1], 3);
        let index = TriangleIndex::new(&mesh);
        let vert = |i: u32| mesh.vertices[i as usize].map(f64::from);
        let mut s = 7u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..500 {
            let p = [rnd() * 6.0 - 3.0, rnd() * 6.0 - 3.0, rnd() * 6.0 - 3.0];
            let brute = mesh
                .triangles
                .iter()
                .map(|t| point_triangle_distance2(p, vert(t[0]), vert(t[1]), vert(t[2])))
                .fold(f64::INFINITY, f64::min)
                .sqrt();
            assert!(
                (index.distance(p) - brute).abs() < 1e-12,
                "{p:?}: {} vs {brute}",
                index.distance(p)
            );
        }
    }

    #[test]
    fn point_triangle_distance_regions() {
        let (a, b, c) = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let d = |p| point_triangle_distance2(p, a, b, c).sqrt();
        assert!((d([0.2, 0.2, 0.5]) - 0.5).abs() < 1e-15); // face
        assert!((d([-1.0, -1.0, 0.0]) - 2f64.sqrt()).abs() < 1e-15); // vertex a
        assert!((d([0.5, -2.0, 0.0]) - 2.0).abs() < 1e-15); // edge ab
        assert!((d([1.0, 1.0, 0.0]) - 0.5f64.sqrt()).abs() < 1e-15); // edge bc
    }

    #[test]
    fn a_mesh_against_itself_is_zero() {
        let m = icosphere(1.0, [0.0; 3], 3);
        let c = compare(&m, &m).unwrap();
        // Centroid samples lie on their own triangle up to round-off.
        assert!(
            c.hausdorff < 1e-12 && c.mean_a_to_b < 1e-12 && c.mean_b_to_a < 1e-12,
            "{c:#?}"
        );
        assert_eq!(c.volume_difference, 0.0);
        assert!((c.a.volume - 4.0 / 3.0 * std::f64::consts::PI).abs() < 0.05);
    }

    #[test]
    fn concentric_spheres_are_a_tenth_apart() {
        let (a, b) = (icosphere(1.0, [0.5; 3], 5), icosphere(1.1, [0.5; 3], 5));
        let c = compare(&a, &b).unwrap();
        for d in [c.hausdorff, c.mean_a_to_b, c.mean_b_to_a] {
            assert!((d - 0.1).abs() < 0.002, "{c:#?}");
        }
        assert!(c.centroid_distance < 1e-4);
        let want = 4.0 / 3.0 * std::f64::consts::PI * (1.1f64.powi(3) - 1.0);
        assert!((c.volume_difference - want).abs() < 0.01 * want);
    }

    #[test]
    fn open_or_empty_meshes_are_refused() {
        let m = icosphere(1.0, [0.0; 3], 1);
        let mut open = m.clone();
        open.triangles.pop();
        assert_eq!(
            compare(&m, &open).unwrap_err(),
            CompareError::NotClosed {
                which: "B",
                edges: 3
            }
        );
        assert_eq!(
            compare(&Mesh::default(), &m).unwrap_err(),
            CompareError::Empty { which: "A" }
        );
    }
}
