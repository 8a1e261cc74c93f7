//! Comparing two closed surfaces: symmetric Hausdorff distance, mean surface distance both
//! ways, and the area, enclosed volume, bounding box and centroid of each, with differences.
//!
//! Distances are from sample points of one surface (every vertex and every triangle centroid)
//! to the nearest point of the other surface's triangles, found through a uniform grid of
//! triangles searched in growing shells, so each query touches only nearby triangles. The
//! mean is area-weighted (per triangle, (d(v0) + d(v1) + d(v2) + 3 d(centroid)) / 6).

use crate::mesh::Mesh;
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
pub fn stats(mesh: &Mesh, which: &'static str) -> Result<SurfaceStats, CompareError> {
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
        centroid: mesh.centroid().expect("non-empty"),
    })
}

/// Compares two closed meshes.
pub fn compare(a: &Mesh, b: &Mesh) -> Result<Comparison, CompareError> {
    let (sa, sb) = (stats(a, "A")?, stats(b, "B")?);
    let (ia, ib) = (TriangleGrid::new(a), TriangleGrid::new(b));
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

/// (max, area-weighted mean) distance from the samples of `from` to the surface in `to`.
fn one_way(from: &Mesh, to: &TriangleGrid<'_>) -> (f64, f64) {
    let dv: Vec<f64> = from
        .vertices
        .par_iter()
        .map(|v| to.distance(v.map(f64::from)))
        .collect();
    let (max, sum, area) = from
        .triangles
        .par_iter()
        .map(|t| {
            let p = t.map(|i| from.vertices[i as usize].map(f64::from));
            let c = [0, 1, 2].map(|k| (p[0][k] + p[1][k] + p[2][k]) / 3.0);
            let dc = to.distance(c);
            let s = 0.5 * norm(cross(sub(p[1], p[0]), sub(p[2], p[0])));
            let d = t.map(|i| dv[i as usize]);
            (
                dc.max(d[0]).max(d[1]).max(d[2]),
                s * (d[0] + d[1] + d[2] + 3.0 * dc) / 6.0,
                s,
            )
        })
        .reduce(
            || (0.0, 0.0, 0.0),
            |x, y| (x.0.max(y.0), x.1 + y.1, x.2 + y.2),
        );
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
pub fn point_triangle_distance2(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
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

/// Triangles bucketed in a uniform grid over their bounding box (compressed rows).
pub struct TriangleGrid<'a> {
    mesh: &'a Mesh,
    origin: [f64; 3],
    cell: f64,
    dims: [i64; 3],
    starts: Vec<u32>,
    items: Vec<u32>,
}

/// At most this many grid cells.
const MAX_CELLS: f64 = 8.0e6;

impl<'a> TriangleGrid<'a> {
    /// Builds the grid, cells about twice the mean edge length.
    pub fn new(mesh: &'a Mesh) -> Self {
        let (lo, hi) = mesh.bounding_box().unwrap_or(([0.0; 3], [0.0; 3]));
        let (lo, hi) = (lo.map(f64::from), hi.map(f64::from));
        let ext = sub(hi, lo);
        let vert = |i: u32| mesh.vertices[i as usize].map(f64::from);
        let mean_edge = if mesh.triangles.is_empty() {
            1.0
        } else {
            mesh.triangles
                .iter()
                .map(|t| norm(sub(vert(t[1]), vert(t[0]))))
                .sum::<f64>()
                / mesh.triangles.len() as f64
        };
        let mut cell = (2.0 * mean_edge).max(1e-9 * (1.0 + norm(ext)));
        let count = |cell: f64| {
            ext.iter()
                .map(|e| (e / cell).floor() + 1.0)
                .product::<f64>()
        };
        while count(cell) > MAX_CELLS {
            cell *= 1.25;
        }
        let dims = ext.map(|e| (e / cell).floor() as i64 + 1);
        let cell_of = |p: [f64; 3]| -> [i64; 3] {
            [0, 1, 2].map(|k| (((p[k] - lo[k]) / cell).floor() as i64).clamp(0, dims[k] - 1))
        };
        let flat = |c: [i64; 3]| (c[0] + dims[0] * (c[1] + dims[1] * c[2])) as usize;
        let ncells = (dims[0] * dims[1] * dims[2]) as usize;
        let ranges: Vec<([i64; 3], [i64; 3])> = mesh
            .triangles
            .iter()
            .map(|t| {
                let p = t.map(vert);
                let tlo = [0, 1, 2].map(|k| p[0][k].min(p[1][k]).min(p[2][k]));
                let thi = [0, 1, 2].map(|k| p[0][k].max(p[1][k]).max(p[2][k]));
                (cell_of(tlo), cell_of(thi))
            })
            .collect();
        let mut starts = vec![0u32; ncells + 1];
        let each = |r: &([i64; 3], [i64; 3]), f: &mut dyn FnMut(usize)| {
            for z in r.0[2]..=r.1[2] {
                for y in r.0[1]..=r.1[1] {
                    for x in r.0[0]..=r.1[0] {
                        f(flat([x, y, z]));
                    }
                }
            }
        };
        for r in &ranges {
            each(r, &mut |c| starts[c + 1] += 1);
        }
        for i in 0..ncells {
            starts[i + 1] += starts[i];
        }
        let mut fill = starts.clone();
        let mut items = vec![0u32; starts[ncells] as usize];
        for (t, r) in ranges.iter().enumerate() {
            each(r, &mut |c| {
                items[fill[c] as usize] = t as u32;
                fill[c] += 1;
            });
        }
        TriangleGrid {
            mesh,
            origin: lo,
            cell,
            dims,
            starts,
            items,
        }
    }

    /// Distance from `p` to the nearest triangle (infinite for a mesh with none).
    pub fn distance(&self, p: [f64; 3]) -> f64 {
        if self.mesh.triangles.is_empty() {
            return f64::INFINITY;
        }
        let c = [0, 1, 2].map(|k| {
            (((p[k] - self.origin[k]) / self.cell).floor() as i64).clamp(0, self.dims[k] - 1)
        });
        let vert = |i: u32| self.mesh.vertices[i as usize].map(f64::from);
        let mut best = f64::INFINITY;
        let max_ring = self.dims.iter().copied().max().unwrap_or(1);
        for ring in 0..=max_ring {
            let lo = c.map(|v| v - ring);
            let hi = c.map(|v| v + ring);
            for z in lo[2].max(0)..=hi[2].min(self.dims[2] - 1) {
                for y in lo[1].max(0)..=hi[1].min(self.dims[1] - 1) {
                    let on_shell_yz = z == lo[2] || z == hi[2] || y == lo[1] || y == hi[1];
                    let xs: Box<dyn Iterator<Item = i64>> = if on_shell_yz {
                        Box::new(lo[0].max(0)..=hi[0].min(self.dims[0] - 1))
                    } else {
                        Box::new(
                            [lo[0], hi[0]]
                                .into_iter()
                                .filter(|&x| x >= 0 && x < self.dims[0]),
                        )
                    };
                    for x in xs {
                        let f = (x + self.dims[0] * (y + self.dims[1] * z)) as usize;
                        for &t in &self.items[self.starts[f] as usize..self.starts[f + 1] as usize]
                        {
                            let tri = self.mesh.triangles[t as usize];
                            best = best.min(point_triangle_distance2(
                                p,
                                vert(tri[0]),
                                vert(tri[1]),
                                vert(tri[2]),
                            ));
                        }
                    }
                }
            }
            // Cells on later shells are at least `ring * cell` from p.
            if best.is_finite() && best.sqrt() <= ring as f64 * self.cell {
                break;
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
    fn grid_distance_matches_brute_force() {
        let mesh = icosphere(1.0, [0.3, -0.2, 0.1], 3);
        let grid = TriangleGrid::new(&mesh);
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
                (grid.distance(p) - brute).abs() < 1e-12,
                "{p:?}: {} vs {brute}",
                grid.distance(p)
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
