//! A body's triangle mesh for the conforming sampler: scaled and moved, binned for
//! nearest-point queries, with its volume and points spread over it by area.

use std::collections::HashMap;

use glam::DVec3;

use super::cells::CellMap;
use super::{key, Surface, BAND};
use crate::mesh::Mesh;

/// A triangle mesh scaled and moved, binned for nearest-point queries within
/// `BAND + 1` spacings.
pub(super) struct TriMesh {
    v: Vec<DVec3>,
    /// Area-weighted vertex normals (unit).
    vn: Vec<DVec3>,
    t: Vec<[u32; 3]>,
    pub(super) volume: f64,
    cell: f64,
    bins: HashMap<[i64; 3], Vec<u32>>,
    /// For a mesh finer than dx (`fine`): its vertices in cells of edge `dx / 2`, each
    /// vertex's triangles (compressed rows) and the longest edge; `bins` is then empty.
    fine: Option<Fine>,
}

/// A fine mesh's vertex index (see [`TriMesh::nearest`]).
struct Fine {
    cell: f64,
    /// The cells of edge `coarse` that hold a vertex: a point with none in the 27 about
    /// it has no vertex within `coarse`, so no surface point within `BAND + 1` spacings.
    occupied: CellMap<()>,
    coarse: f64,
    vbins: CellMap<Vec<u32>>,
    start: Vec<usize>,
    tris: Vec<u32>,
    lmax: f64,
}

impl TriMesh {
    pub(super) fn new(m: &Mesh, scale: f64, translate: DVec3, dx: f64) -> TriMesh {
        let v: Vec<DVec3> = m
            .vertices
            .iter()
            .map(|p| DVec3::from(p.map(f64::from)) * scale + translate)
            .collect();
        let mut vn = vec![DVec3::ZERO; v.len()];
        let mut volume = 0.0;
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| v[i as usize]);
            let n = (b - a).cross(c - a);
            for &i in t {
                vn[i as usize] += n;
            }
            volume += a.dot(b.cross(c)) / 6.0;
        }
        for n in &mut vn {
            *n = n.normalize_or_zero();
        }
        let cell = dx;
        let reach = (BAND + 1.0) * dx;
        let mut bins: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        let fine = Fine::new(&v, &m.triangles, dx);
        for (ti, t) in m.triangles.iter().enumerate() {
            if fine.is_some() {
                break;
            }
            let [a, b, c] = t.map(|i| v[i as usize]);
            let lo = key(a.min(b).min(c) - DVec3::splat(reach), cell);
            let hi = key(a.max(b).max(c) + DVec3::splat(reach), cell);
            for z in lo[2]..=hi[2] {
                for y in lo[1]..=hi[1] {
                    for x in lo[0]..=hi[0] {
                        bins.entry([x, y, z]).or_default().push(ti as u32);
                    }
                }
            }
        }
        TriMesh {
            v,
            vn,
            t: m.triangles.clone(),
            volume,
            cell,
            bins,
            fine,
        }
    }

    /// `n` points spread over the triangles by area (a stratified walk along the
    /// cumulative area with a fixed low-discrepancy offset inside each triangle), with the
    /// interpolated vertex normal at each.
    pub(super) fn area_points(&self, n: usize) -> Vec<(DVec3, DVec3)> {
        let areas: Vec<f64> = self
            .t
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.v[i as usize]);
                0.5 * (b - a).cross(c - a).length()
            })
            .collect();
        let total: f64 = areas.iter().sum();
        let mut out = Vec::with_capacity(n);
        let (mut acc, mut ti) = (0.0, 0);
        for k in 0..n {
            let target = (k as f64 + 0.5) / n as f64 * total;
            while ti + 1 < areas.len() && acc + areas[ti] < target {
                acc += areas[ti];
                ti += 1;
            }
            // R2 sequence (Roberts 2018) for the point inside the triangle, folded.
            let g = 1.324_717_957_244_746;
            let (mut u, mut w) = (
                (0.5 + k as f64 / g).fract(),
                (0.5 + k as f64 / (g * g)).fract(),
            );
            if u + w > 1.0 {
                (u, w) = (1.0 - u, 1.0 - w);
            }
            let t = self.t[ti].map(|i| i as usize);
            let p = self.v[t[0]] * (1.0 - u - w) + self.v[t[1]] * u + self.v[t[2]] * w;
            let nrm = (self.vn[t[0]] * (1.0 - u - w) + self.vn[t[1]] * u + self.vn[t[2]] * w)
                .normalize_or_zero();
            out.push((p, nrm));
        }
        out
    }
}

impl Fine {
    /// The index of a mesh whose edges are all shorter than `dx` (else None: a coarse
    /// mesh's triangles are binned whole, which is cheap for few triangles).
    fn new(v: &[DVec3], t: &[[u32; 3]], dx: f64) -> Option<Fine> {
        let lmax = t
            .iter()
            .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
            .map(|(a, b)| (v[a as usize] - v[b as usize]).length())
            .fold(0.0, f64::max);
        if lmax >= dx {
            return None;
        }
        let cell = 0.5 * dx;
        let coarse = (BAND + 1.0) * dx + 2.0 * lmax + cell;
        let mut vbins: CellMap<Vec<u32>> = CellMap::default();
        let mut occupied: CellMap<()> = CellMap::default();
        for (i, p) in v.iter().enumerate() {
            vbins.entry(key(*p, cell)).or_default().push(i as u32);
            occupied.insert(key(*p, coarse), ());
        }
        let mut count = vec![0usize; v.len() + 1];
        for t in t {
            for &i in t {
                count[i as usize + 1] += 1;
            }
        }
        for i in 0..v.len() {
            count[i + 1] += count[i];
        }
        let start = count.clone();
        let mut tris = vec![0u32; count[v.len()]];
        for (ti, t) in t.iter().enumerate() {
            for &i in t {
                tris[count[i as usize]] = ti as u32;
                count[i as usize] += 1;
            }
        }
        Some(Fine {
            cell,
            occupied,
            coarse,
            vbins,
            start,
            tris,
            lmax,
        })
    }

    /// True if no vertex lies within `coarse` of `p` (the deep interior: the search below
    /// would find none within its largest radius, `reach + 2 lmax + cell`).
    fn is_far(&self, p: DVec3) -> bool {
        let k = key(p, self.coarse);
        !(-1..=1).any(|z| {
            (-1..=1).any(|y| {
                (-1..=1).any(|x| self.occupied.contains_key(&[k[0] + x, k[1] + y, k[2] + z]))
            })
        })
    }

    /// Calls `f` with each vertex within `r` of `p`.
    fn vertices_within(&self, v: &[DVec3], p: DVec3, r: f64, mut f: impl FnMut(u32, f64)) {
        let (lo, hi) = (
            key(p - DVec3::splat(r), self.cell),
            key(p + DVec3::splat(r), self.cell),
        );
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    for &i in self.vbins.get(&[x, y, z]).into_iter().flatten() {
                        let d = (v[i as usize] - p).length();
                        if d <= r {
                            f(i, d);
                        }
                    }
                }
            }
        }
    }

    /// The triangles that may hold the surface point nearest to `p`, within `reach`: those
    /// of the vertices within `d_v + lmax`, `d_v` the nearest vertex's distance (the
    /// nearest point's triangle has its vertices within that distance plus an edge).
    fn candidates(&self, v: &[DVec3], p: DVec3, reach: f64) -> Vec<u32> {
        if self.is_far(p) {
            return Vec::new();
        }
        // The nearest vertex, in growing cubes of cells.
        let mut dv = f64::INFINITY;
        let mut r = self.cell;
        while dv.is_infinite() && r <= reach + 2.0 * self.lmax + self.cell {
            self.vertices_within(v, p, r, |_, d| dv = dv.min(d));
            r *= 2.0;
        }
        if dv.is_infinite() {
            return Vec::new();
        }
        let mut out = Vec::new();
        self.vertices_within(v, p, dv + self.lmax, |i, _| {
            out.extend_from_slice(&self.tris[self.start[i as usize]..self.start[i as usize + 1]]);
        });
        out.sort_unstable();
        out.dedup();
        out
    }
}

impl Surface for TriMesh {
    fn nearest(&self, p: DVec3) -> Option<(DVec3, DVec3)> {
        let reach = (BAND + 1.0) * self.cell;
        let found;
        let list: &[u32] = match &self.fine {
            Some(f) => {
                found = f.candidates(&self.v, p, reach);
                &found
            }
            None => self.bins.get(&key(p, self.cell))?,
        };
        let mut best: Option<(f64, DVec3, DVec3)> = None;
        for &ti in list {
            let t = self.t[ti as usize].map(|i| i as usize);
            let (q, bary) = closest_on_triangle(p, self.v[t[0]], self.v[t[1]], self.v[t[2]]);
            let d2 = (p - q).length_squared();
            if best.is_none_or(|b| d2 < b.0) {
                let n = self.vn[t[0]] * bary[0] + self.vn[t[1]] * bary[1] + self.vn[t[2]] * bary[2];
                best = Some((d2, q, n.normalize_or_zero()));
            }
        }
        let (d2, q, n) = best?;
        (d2.sqrt() <= (BAND + 1.0) * self.cell).then_some((q, n))
    }
}

/// The point of triangle abc nearest to `p`, and its barycentric coordinates (Ericson,
/// Real-Time Collision Detection, 5.1.5).
fn closest_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> (DVec3, [f64; 3]) {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, [1.0, 0.0, 0.0]);
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return (b, [0.0, 1.0, 0.0]);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (a + v * ab, [1.0 - v, v, 0.0]);
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return (c, [0.0, 0.0, 1.0]);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (a + w * ac, [1.0 - w, 0.0, w]);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + w * (c - b), [0.0, 1.0 - w, w]);
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    (a + ab * v + ac * w, [1.0 - v - w, v, w])
}
