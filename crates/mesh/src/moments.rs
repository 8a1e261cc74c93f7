//! The weighted moments of every particle's neighbourhood for the anisotropic kernels
//! ([`crate::anisotropy`]), `LANES` candidates at a time.
//!
//! The particles are put in the cell order of a hashed grid of cells of edge `r`
//! ([`CellOrdered`], the summation densities' layout), so the three cells `z - 1 ..= z + 1`
//! of each of a cell's 9 neighbour columns are one contiguous run of coordinates. Every
//! candidate of a run gets its weight `w = max(0, 1 - (|d| / r)^3)` (0 beyond `r` and in the
//! lanes past the run's end) and is added to the ten sums branch-free, in f32 lanes (a group
//! of `LANES` with none inside `r`, about 9 in 10 of them, is skipped: it adds only zeros); the
//! lanes are summed in a fixed order, so the result does not depend on the thread count.
//! (Before: the simulation's neighbour grid with one call per neighbour, 1.8x the instructions
//! on the 176k dam-break with f64 sums, 1.4x with f32 ones: 1.01G and 0.80G against 0.57G.)

use crate::attributes::{CellOrdered, CellRange, LANES, LIVE};
use rayon::prelude::*;

/// Weighted first and second moments of a particle's neighbourhood within `r`, relative to
/// the particle.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Moments {
    /// `xw_i - x_i`.
    pub mean: [f64; 3],
    /// `E[d d^T]` as xx, yy, zz, xy, xz, yz.
    pub second: [f64; 6],
    /// Neighbours within `r`, the particle itself not counted.
    pub neighbours: u32,
}

impl Moments {
    /// The weighted covariance `C = E[d d^T] - E[d] E[d]^T`.
    pub fn covariance(&self) -> [[f64; 3]; 3] {
        let (m, s) = (&self.mean, &self.second);
        let c = |k: usize, a: usize, b: usize| s[k] - m[a] * m[b];
        [
            [c(0, 0, 0), c(3, 0, 1), c(4, 0, 2)],
            [c(3, 0, 1), c(1, 1, 1), c(5, 1, 2)],
            [c(4, 0, 2), c(5, 1, 2), c(2, 2, 2)],
        ]
    }
}

/// `f(x_i, moments_i)` for every particle, in the input order; parallel over cells.
pub(crate) fn each_particle<T: Send>(
    positions: &[[f32; 3]],
    r: f32,
    f: impl Fn([f32; 3], &Moments) -> T + Sync,
) -> Vec<T> {
    let cells = CellOrdered::new(positions, r);
    let list: Vec<CellRange<'_>> = cells.grid.ranges.iter().collect();
    let per_cell: Vec<Vec<(u32, T)>> = list
        .par_iter()
        .with_min_len(16)
        .map(|(c, &(a, b))| {
            let runs = cells.runs(**c);
            (a as usize..b as usize)
                .map(|k| {
                    let x = [0, 1, 2].map(|a| cells.xyz[a][k]);
                    let m = around(&cells, &runs, x, r);
                    (cells.grid.order[k], f(x, &m))
                })
                .collect()
        })
        .collect();
    let mut slots: Vec<Option<T>> = (0..positions.len()).map(|_| None).collect();
    for (i, v) in per_cell.into_iter().flatten() {
        slots[i as usize] = Some(v);
    }
    slots
        .into_iter()
        .map(|v| v.expect("every particle is in one cell"))
        .collect()
}

/// The moments of the neighbourhood of `x` over `runs`, with AVX2 where the CPU has it
/// (the same arithmetic, nothing fused).
fn around(cells: &CellOrdered, runs: &[(usize, usize)], x: [f32; 3], r: f32) -> Moments {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { around_avx2(cells, runs, x, r) };
        }
    }
    around_generic(cells, runs, x, r)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn around_avx2(
    cells: &CellOrdered,
    runs: &[(usize, usize)],
    x: [f32; 3],
    r: f32,
) -> Moments {
    around_generic(cells, runs, x, r)
}

#[inline(always)]
fn around_generic(cells: &CellOrdered, runs: &[(usize, usize)], x: [f32; 3], r: f32) -> Moments {
    let lanes = |v: &[f32], j: usize| -> [f32; LANES] {
        v[j..j + LANES].try_into().expect("padded by LANES")
    };
    let [xs, ys, zs] = [&cells.xyz[0], &cells.xyz[1], &cells.xyz[2]];
    let (inv_r, r2max) = (1.0 / r, r * r);
    // Sums: w, w e (3), w e e^T (6), and the count; e = x_j - x_i.
    let mut acc = [[0.0f32; LANES]; 11];
    for &(s, e) in runs {
        let mut j = s;
        while j < e {
            let live = &LIVE[(e - j).min(LANES)];
            let (cx, cy, cz) = (lanes(xs, j), lanes(ys, j), lanes(zs, j));
            let mut r2 = [0.0f32; LANES];
            for l in 0..LANES {
                let d = [cx[l] - x[0], cy[l] - x[1], cz[l] - x[2]];
                r2[l] = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            }
            // Most candidates of the 27 cells lie beyond r (about 9 in 10 on a lattice): a
            // chunk with none inside would add only zeros, so it is skipped (the sums are
            // the same bit for bit).
            if r2.iter().fold(0u32, |m, &v| m | u32::from(v < r2max)) == 0 {
                j += LANES;
                continue;
            }
            for l in 0..LANES {
                let d = [cx[l] - x[0], cy[l] - x[1], cz[l] - x[2]];
                let r2 = r2[l];
                let inside = if r2 < r2max { live[l] } else { 0.0 };
                let q = r2.sqrt() * inv_r;
                let w = (1.0 - q * q * q) * inside;
                let terms = [
                    w,
                    w * d[0],
                    w * d[1],
                    w * d[2],
                    w * d[0] * d[0],
                    w * d[1] * d[1],
                    w * d[2] * d[2],
                    w * d[0] * d[1],
                    w * d[0] * d[2],
                    w * d[1] * d[2],
                    inside,
                ];
                for (a, t) in acc.iter_mut().zip(terms) {
                    a[l] += t;
                }
            }
            j += LANES;
        }
    }
    let sum = acc.map(|a| a.iter().map(|&v| v as f64).sum::<f64>());
    let sw = sum[0];
    Moments {
        mean: [sum[1] / sw, sum[2] / sw, sum[3] / sw],
        second: [4, 5, 6, 7, 8, 9].map(|k| sum[k] / sw),
        neighbours: (sum[10] as u32).saturating_sub(1),
    }
}
