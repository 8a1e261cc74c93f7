//! A bounding-volume hierarchy over a triangle mesh, for the conforming sampler's
//! nearest-surface-point queries.
//!
//! Binary, axis-aligned boxes, split at the median centroid along the longest axis of the
//! centroids' box, at most [`LEAF`] triangles a leaf. A query walks the tree nearest box
//! first and skips every box farther than the best point found so far (or than the
//! query's reach), so it tests the few triangles near the answer whatever the mesh's
//! resolution against the spacing. It replaced bins of triangles per sampling cell, which
//! tested every triangle within the sampler's band of a point (a few hundred on the paper's
//! bunny) and spent 59% of the bunny's sampling time there (`perf`).

use glam::DVec3;

/// Most triangles in a leaf.
const LEAF: usize = 4;

/// The hierarchy: nodes in depth-first order, the root first.
pub(super) struct Bvh {
    nodes: Vec<Node>,
    /// Triangle indices, leaves' ranges into it.
    order: Vec<u32>,
}

struct Node {
    lo: DVec3,
    hi: DVec3,
    /// A leaf's range of `order` (`count > 0`), or an inner node's second child (its first
    /// child follows it) with `count == 0`.
    first: u32,
    count: u32,
}

impl Node {
    /// Squared distance from `p` to the box (0 inside).
    fn dist2(&self, p: DVec3) -> f64 {
        let d = (self.lo - p).max(p - self.hi).max(DVec3::ZERO);
        d.length_squared()
    }
}

/// The nearest point found by [`Bvh::nearest`]: triangle, point, barycentric coordinates,
/// squared distance.
pub(super) struct Hit {
    pub tri: u32,
    pub point: DVec3,
    pub bary: [f64; 3],
    pub dist2: f64,
}

impl Bvh {
    /// Builds the hierarchy over triangles `t` of vertices `v`.
    pub(super) fn new(v: &[DVec3], t: &[[u32; 3]]) -> Bvh {
        let mut order: Vec<u32> = (0..t.len() as u32).collect();
        let centroid: Vec<DVec3> = t
            .iter()
            .map(|t| (v[t[0] as usize] + v[t[1] as usize] + v[t[2] as usize]) / 3.0)
            .collect();
        let mut bvh = Bvh {
            nodes: Vec::with_capacity(2 * t.len() / LEAF + 1),
            order: Vec::new(),
        };
        if !t.is_empty() {
            bvh.build(v, t, &centroid, &mut order, 0);
        }
        bvh.order = order;
        bvh
    }

    fn build(&mut self, v: &[DVec3], t: &[[u32; 3]], c: &[DVec3], ids: &mut [u32], offset: usize) {
        let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
        let (mut clo, mut chi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
        for &i in ids.iter() {
            for &k in &t[i as usize] {
                lo = lo.min(v[k as usize]);
                hi = hi.max(v[k as usize]);
            }
            clo = clo.min(c[i as usize]);
            chi = chi.max(c[i as usize]);
        }
        let node = self.nodes.len();
        self.nodes.push(Node {
            lo,
            hi,
            first: offset as u32,
            count: ids.len() as u32,
        });
        if ids.len() <= LEAF {
            return;
        }
        let ext = chi - clo;
        let axis = if ext.x >= ext.y && ext.x >= ext.z {
            0
        } else if ext.y >= ext.z {
            1
        } else {
            2
        };
        let mid = ids.len() / 2;
        // total_cmp: a non-finite vertex (refused by the mesh loader) cannot panic here.
        ids.select_nth_unstable_by(mid, |a, b| {
            c[*a as usize][axis].total_cmp(&c[*b as usize][axis])
        });
        let (left, right) = ids.split_at_mut(mid);
        self.build(v, t, c, left, offset);
        let second = self.nodes.len() as u32;
        self.build(v, t, c, right, offset + mid);
        self.nodes[node].first = second;
        self.nodes[node].count = 0;
    }

    /// The point of the mesh nearest to `p` within `reach` (None if none is), computed
    /// by `closest` (a triangle's nearest point to `p` and its barycentric coordinates).
    /// Ties go to the lower triangle index, so the answer does not depend on the tree.
    pub(super) fn nearest(
        &self,
        p: DVec3,
        reach: f64,
        closest: impl Fn(u32, DVec3) -> (DVec3, [f64; 3]),
    ) -> Option<Hit> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best: Option<Hit> = None;
        let mut bound = reach * reach;
        // The tree's depth is at most log2(triangles / LEAF) + 1 (median splits), and the
        // stack holds at most one entry per level plus one: a fixed array, no allocation.
        let mut stack = [(0u32, 0.0f64); 66];
        let root = self.nodes[0].dist2(p);
        if root > bound {
            return None;
        }
        stack[0] = (0, root);
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let (ni, d2) = stack[top];
            if d2 > bound {
                continue;
            }
            let n = &self.nodes[ni as usize];
            if n.count > 0 {
                let range = n.first as usize..(n.first + n.count) as usize;
                for &tri in &self.order[range] {
                    offer(&mut best, bound, tri, p, closest(tri, p));
                }
                bound = best.as_ref().map_or(bound, |b| b.dist2);
            } else {
                let (a, b) = (ni + 1, n.first);
                let (da, db) = (
                    self.nodes[a as usize].dist2(p),
                    self.nodes[b as usize].dist2(p),
                );
                // The nearer child is popped first.
                let ((near, dn), (far, df)) = if da <= db {
                    ((a, da), (b, db))
                } else {
                    ((b, db), (a, da))
                };
                if df <= bound {
                    stack[top] = (far, df);
                    top += 1;
                }
                if dn <= bound {
                    stack[top] = (near, dn);
                    top += 1;
                }
            }
        }
        best
    }

    /// [`Bvh::nearest`] among the triangles `tris` only (the same answer wherever `tris`
    /// holds every triangle within the answer's distance of `p`): `tris` holds each
    /// triangle with its distance from a point `at`, ascending, and `slack` is at least
    /// `|p - at|` (plus rounding). A triangle `d` from `at` is at least `d - slack` from
    /// `p`, so the scan stops at the first one farther than that from the best answer so
    /// far (or than the reach): most queries test the first two or three triangles, not
    /// the whole list (~26 on the paper's bunny, all of them tested before).
    pub(super) fn nearest_among(
        p: DVec3,
        reach: f64,
        tris: &[(u32, f64)],
        slack: f64,
        closest: impl Fn(u32, DVec3) -> (DVec3, [f64; 3]),
    ) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        for &(tri, d) in tris {
            let bound = best.as_ref().map_or(reach, |b| b.dist2.sqrt());
            if d - slack > bound {
                break;
            }
            offer(&mut best, reach * reach, tri, p, closest(tri, p));
        }
        best
    }

    /// Every triangle whose nearest point (by `closest`) lies within `radius` of `p`, with
    /// the squared distance to that point, in ascending index order.
    pub(super) fn within(
        &self,
        p: DVec3,
        radius: f64,
        closest: impl Fn(u32, DVec3) -> (DVec3, [f64; 3]),
    ) -> Vec<(u32, f64)> {
        let r2 = radius * radius;
        let mut out = Vec::new();
        if self.nodes.is_empty() {
            return out;
        }
        // Depth-first; the stack holds at most one pending sibling per level.
        let mut stack = [0u32; 66];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let ni = stack[top];
            let n = &self.nodes[ni as usize];
            if n.dist2(p) > r2 {
                continue;
            }
            if n.count > 0 {
                let range = n.first as usize..(n.first + n.count) as usize;
                out.extend(
                    self.order[range]
                        .iter()
                        .map(|&t| (t, (p - closest(t, p).0).length_squared()))
                        .filter(|&(_, d2)| d2 <= r2),
                );
            } else {
                stack[top] = n.first;
                stack[top + 1] = ni + 1;
                top += 2;
            }
        }
        out.sort_unstable_by_key(|e| e.0);
        out
    }
}

/// Takes triangle `tri`'s point nearest to `p`, `(q, bary)`, into `best` if it is nearer
/// (ties to the lower triangle index, so that the answer does not depend on the order of
/// the offers), or if `best` is empty and it lies within `limit2` (squared).
fn offer(best: &mut Option<Hit>, limit2: f64, tri: u32, p: DVec3, (q, bary): (DVec3, [f64; 3])) {
    let e2 = (p - q).length_squared();
    let better = match best {
        None => e2 <= limit2,
        Some(b) => e2 < b.dist2 || (e2 == b.dist2 && tri < b.tri),
    };
    if better {
        *best = Some(Hit {
            tri,
            point: q,
            bary,
            dist2: e2,
        });
    }
}

/// A xorshift generator of uniform numbers in [0, 1), seeded by `seed`, for the
/// sampler's tests.
#[cfg(test)]
pub(super) fn xorshift(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A random soup of `count` small triangles (edges up to 0.3 m) in a 4 m box, from
/// [`xorshift`] seeded by `seed`, and the generator, for the sampler's and the lattice's
/// tests.
#[cfg(test)]
pub(crate) fn soup(seed: u64, count: u32) -> (Vec<DVec3>, Vec<[u32; 3]>, impl FnMut() -> f64) {
    let mut rnd = xorshift(seed);
    let mut v = Vec::new();
    let mut t = Vec::new();
    for i in 0..count {
        let c = DVec3::new(rnd(), rnd(), rnd()) * 4.0;
        for _ in 0..3 {
            v.push(c + DVec3::new(rnd(), rnd(), rnd()) * 0.3);
        }
        t.push([3 * i, 3 * i + 1, 3 * i + 2]);
    }
    (v, t, rnd)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against a brute-force scan of every triangle, on a random soup of small
    /// triangles, with and without a reach; and the triangles within a radius.
    #[test]
    fn nearest_matches_brute_force() {
        let (v, t, mut rnd) = soup(0x2545_f491_4f6c_dd1d, 500);
        let bvh = Bvh::new(&v, &t);
        let closest = |tri: u32, p: DVec3| {
            let [a, b, c] = t[tri as usize].map(|k| v[k as usize]);
            super::super::trimesh::closest_on_triangle(p, a, b, c)
        };
        for _ in 0..2000 {
            let p = DVec3::new(rnd(), rnd(), rnd()) * 6.0 - DVec3::splat(1.0);
            let reach = if rnd() < 0.5 { f64::INFINITY } else { 0.2 };
            let brute = (0..t.len() as u32)
                .map(|k| (k, (p - closest(k, p).0).length_squared()))
                .filter(|(_, d2)| *d2 <= reach * reach)
                .fold(None, |b: Option<(u32, f64)>, (k, d2)| match b {
                    Some((_, bd)) if bd <= d2 => b,
                    _ => Some((k, d2)),
                });
            let hit = bvh.nearest(p, reach, closest);
            match (brute, hit) {
                (None, None) => {}
                (Some((k, d2)), Some(h)) => {
                    assert_eq!(h.dist2, d2, "{p}");
                    assert_eq!(h.tri, k, "{p}");
                }
                (b, h) => panic!("{p}: brute {b:?}, bvh {:?}", h.map(|h| h.tri)),
            }
            let radius = 0.4 * rnd();
            let brute: Vec<(u32, f64)> = (0..t.len() as u32)
                .map(|k| (k, (p - closest(k, p).0).length_squared()))
                .filter(|&(_, d2)| d2 <= radius * radius)
                .collect();
            assert_eq!(bvh.within(p, radius, closest), brute, "{p}");
        }
    }
}
