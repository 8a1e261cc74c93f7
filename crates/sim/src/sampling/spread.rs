//! The initial shell of a mesh body: points picked from a dense candidate set on the
//! shell's offset surface, as far apart as `n` of them can be (a Poisson-disk selection),
//! and never nearer than the sample's least spacing to each other or to the interior.

use glam::DVec3;
use rayon::prelude::*;

use super::cells::{key, CellMap, Cells};

/// Bisection steps on the disk radius (between the least spacing and 1.5 dx: to 0.004 dx).
const BISECTIONS: usize = 8;

/// `n` of `candidates`, each at least `gap` from every point of `fixed` and from each
/// other, with the largest common disk radius `r` (>= `gap`, found by bisection) for which
/// a greedy pass over the candidates in a fixed pseudo-random order still finds `n`. Fewer
/// than `n` come back only if even `r = gap` finds fewer (the surface is too crowded); the
/// caller's particle count then falls short.
pub(super) fn spread(
    candidates: &[DVec3],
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
    let cells = Cells::new(fixed, &all, gap);
    let mut free: Vec<(u64, DVec3)> = candidates
        .par_iter()
        .enumerate()
        .filter(|(_, c)| {
            let mut clear = true;
            cells.around(**c, |j| clear &= (**c - fixed[j as usize]).length() >= gap);
            clear
        })
        .map(|(k, c)| (mix(k as u64), *c))
        .collect();
    free.par_sort_unstable_by_key(|e| e.0);
    let free: Vec<DVec3> = free.into_iter().map(|e| e.1).collect();
    let mut best = greedy(&free, gap, n);
    if best.len() < n {
        return best;
    }
    let (mut lo, mut hi) = (gap, 1.5 * dx);
    for _ in 0..BISECTIONS {
        let r = 0.5 * (lo + hi);
        let got = greedy(&free, r, n);
        if got.len() == n {
            (lo, best) = (r, got);
        } else {
            hi = r;
        }
    }
    best
}

/// The first `n` points of `free` (in order) that are at least `r` from every point taken
/// before them.
fn greedy(free: &[DVec3], r: f64, n: usize) -> Vec<DVec3> {
    let mut taken: Vec<DVec3> = Vec::with_capacity(n);
    let mut cells: CellMap<Vec<u32>> = CellMap::default();
    for &p in free {
        if taken.len() == n {
            break;
        }
        let k = key(p, r);
        let mut clear = true;
        'search: for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(v) = cells.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) {
                        if v.iter().any(|&j| (p - taken[j as usize]).length() < r) {
                            clear = false;
                            break 'search;
                        }
                    }
                }
            }
        }
        if clear {
            cells.entry(k).or_default().push(taken.len() as u32);
            taken.push(p);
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
