//! A body's triangle mesh for the conforming sampler: scaled and moved, in a bounding
//! volume hierarchy for nearest-point queries, with its volume and points spread over it
//! by area.

use glam::DVec3;

use super::bvh::{Bvh, Hit};
use super::near::{Near, MARGIN};
use super::{Surface, BAND};
use crate::mesh::Mesh;

/// A triangle mesh scaled and moved, with its hierarchy for nearest-point queries within
/// `BAND + 1` spacings.
pub(super) struct TriMesh {
    v: Vec<DVec3>,
    /// Area-weighted vertex normals (unit).
    vn: Vec<DVec3>,
    t: Vec<[u32; 3]>,
    pub(super) volume: f64,
    cell: f64,
    bvh: Bvh,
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
        let bvh = Bvh::new(&v, &m.triangles);
        TriMesh {
            v,
            vn,
            t: m.triangles.clone(),
            volume,
            cell: dx,
            bvh,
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

impl TriMesh {
    /// Triangle `ti`'s point nearest to `p` and its barycentric coordinates.
    fn closest(&self, ti: u32, p: DVec3) -> (DVec3, [f64; 3]) {
        let t = self.t[ti as usize].map(|i| self.v[i as usize]);
        closest_on_triangle(p, t[0], t[1], t[2])
    }

    /// The nearest point and the interpolated vertex normal there.
    fn answer(&self, hit: Hit) -> (DVec3, DVec3) {
        let t = self.t[hit.tri as usize].map(|i| i as usize);
        let n =
            self.vn[t[0]] * hit.bary[0] + self.vn[t[1]] * hit.bary[1] + self.vn[t[2]] * hit.bary[2];
        (hit.point, n.normalize_or_zero())
    }

    /// How far a query looks: `BAND + 1` spacings (further points are deep inside).
    fn reach(&self) -> f64 {
        (BAND + 1.0) * self.cell
    }
}

impl Surface for TriMesh {
    fn nearest(&self, p: DVec3) -> Option<(DVec3, DVec3)> {
        let hit = self
            .bvh
            .nearest(p, self.reach(), |ti, p| self.closest(ti, p))?;
        Some(self.answer(hit))
    }

    fn nearest_near(&self, p: DVec3, near: &mut Near) -> Option<(DVec3, DVec3)> {
        let (m, reach) = (MARGIN * self.cell, self.reach());
        let closest = |ti, p| self.closest(ti, p);
        let hit = if let Some(go) = near.covers(p, m) {
            // The slack's 1e-9 dx: far above the rounding of the distances (~1e-15 m).
            Bvh::nearest_among(p, reach, &near.tris, go + 1e-9 * self.cell, closest)
        } else {
            let hit = self.bvh.nearest(p, reach, closest);
            let radius = hit.as_ref().map_or(reach, |h| h.dist2.sqrt()) + m;
            let mut tris: Vec<(u32, f64)> = (self.bvh.within(p, radius, closest).into_iter())
                .map(|(t, d2)| (t, d2.sqrt()))
                .collect();
            tris.sort_unstable_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
            near.tris = tris;
            near.at = Some(p);
            hit
        };
        hit.map(|h| self.answer(h))
    }
}

/// The point of triangle abc nearest to `p`, and its barycentric coordinates (Ericson,
/// Real-Time Collision Detection, 5.1.5).
pub(super) fn closest_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> (DVec3, [f64; 3]) {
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

#[cfg(test)]
mod tests {
    use super::super::bvh::soup;
    use super::*;

    /// A particle's kept triangles give exactly the full query's answer (point and normal,
    /// bit for bit), on random walks over a soup of small triangles with steps up to the
    /// relaxation's largest move and occasional jumps (a projection).
    #[test]
    fn nearest_near_matches_nearest() {
        let (v, triangles, mut rnd) = soup(0x9e37_79b9_7f4a_7c15, 400);
        let mesh = Mesh {
            vertices: v.iter().map(|p| p.as_vec3().to_array()).collect(),
            normals: vec![],
            triangles,
        };
        let dx = 0.1;
        let tm = TriMesh::new(&mesh, 1.0, DVec3::ZERO, dx);
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..200 {
            let mut p = DVec3::new(rnd(), rnd(), rnd()) * 4.4 - DVec3::splat(0.2);
            let mut near = Near::default();
            for step in 0..60 {
                let d = DVec3::new(rnd(), rnd(), rnd()) - DVec3::splat(0.5);
                let len = if step % 17 == 16 { 0.5 } else { 0.1 * rnd() };
                p += d.normalize_or_zero() * len * dx;
                let full = tm.nearest(p);
                assert_eq!(tm.nearest_near(p, &mut near), full, "{p}");
                if full.is_some() {
                    hits += 1;
                } else {
                    misses += 1;
                }
            }
        }
        // Both kinds of answer are exercised.
        assert!(hits > 1000 && misses > 1000, "{hits} hits, {misses} misses");
    }
}
