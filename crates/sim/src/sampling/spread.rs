//! The initial shell of a mesh body: points picked from a dense candidate set on the
//! shell's offset surface, as far apart as `n` of them can be (a Poisson-disk selection),
//! and never nearer than the sample's least spacing to each other or to the interior.
//! The disk radius holds between points on the same side of the body (normals within
//! 120 degrees); points on opposite sides of a thin part (a bunny's ear) need only the
//! least spacing, so a part between 1.5 and 2 dx thick keeps a shell on each side (its
//! volume) instead of one shared one.

use glam::DVec3;
use rayon::prelude::*;

use super::cells::{Cells, Linked};

/// Normals whose dot product exceeds this are on the same side (within 120 degrees).
const SAME_SIDE: f64 = -0.5;
/// Bisection steps on the disk radius (between the least spacing and 1.5 dx: to 0.004 dx).
const BISECTIONS: usize = 8;

/// `n` of `candidates` (points and outward normals), each at least `gap` from every point of `fixed` and from each
/// other, with the largest common disk radius `r` (>= `gap`, found by bisection) for which
/// a greedy pass over the candidates in a fixed pseudo-random order still finds `n`. Fewer
/// than `n` come back only if even `r = gap` finds fewer (the surface is too crowded); the
/// caller's particle count then falls short.
pub(super) fn spread(
    candidates: &[(DVec3, DVec3)],
    fixed: &[DVec3],
    n: usize,
    gap: f64,
    dx: f64,
) -> Vec<DVec3> {
    if n == 0 {
        return Vec::new();
    }
    // The candidates clear of the interior (this does not depend on r), shuffled.
    let all: Vec<usize> = (0..fixed.len()).collect();
    let cells = Cells::new(fixed, &all, gap, 1);
    let mut free: Vec<(u64, (DVec3, DVec3))> = candidates
        .par_iter()
        .enumerate()
        .filter(|(_, c)| {
            let mut clear = true;
            cells.around(c.0, |j| clear &= (c.0 - fixed[j as usize]).length() >= gap);
            clear
        })
        .map(|(k, c)| (mix(k as u64), *c))
        .collect();
    free.par_sort_unstable_by_key(|e| e.0);
    let free: Vec<(DVec3, DVec3)> = free.into_iter().map(|e| e.1).collect();
    let mut best = greedy(&free, gap, gap, n);
    if best.len() < n {
        return best;
    }
    let (mut lo, mut hi) = (gap, 1.5 * dx);
    for _ in 0..BISECTIONS {
        let r = 0.5 * (lo + hi);
        let got = greedy(&free, r, gap, n);
        if got.len() == n {
            (lo, best) = (r, got);
        } else {
            hi = r;
        }
    }
    best
}

/// The first `n` points of `free` (in order) that are at least `r` from every point taken
/// before them on the same side, and at least `gap` from every other.
fn greedy(free: &[(DVec3, DVec3)], r: f64, gap: f64, n: usize) -> Vec<DVec3> {
    let mut taken: Vec<DVec3> = Vec::with_capacity(n);
    let mut normals: Vec<DVec3> = Vec::with_capacity(n);
    let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
    for &(p, _) in free {
        lo = lo.min(p);
        hi = hi.max(p);
    }
    let mut cells = Linked::new(lo, hi, r, n);
    for &(p, nrm) in free {
        if taken.len() == n {
            break;
        }
        let blocked = cells.any_around(p, |j| {
            let (j, d) = (j as usize, (p - taken[j as usize]).length());
            d < gap || (d < r && nrm.dot(normals[j]) > SAME_SIDE)
        });
        if !blocked {
            cells.push(p);
            taken.push(p);
            normals.push(nrm);
        }
    }
    taken
}

/// SplitMix64's finaliser: a fixed pseudo-random order of the candidates.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}
