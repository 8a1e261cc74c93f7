//! The relaxation's last pass: the band's SPH summation density pushed down to `rho0`
//! where it exceeds it, so that the sample starts uncompressed.
//!
//! Shifting evens the sample out but leaves it a little denser than the lattice: an even,
//! disordered packing of `1 / dx^3` particles per volume sums `W` to about 1% over
//! `rho0` (the lattice: 0.27% under), and the density solvers read that excess as
//! compression. This pass is a unilateral density constraint solved as in position based
//! fluids (Macklin & Mueller 2013): per particle `C_i = rho_i / rho0 - 1` with
//! `rho_i = sum_j rho0 dx^3 W(x_i - x_j, h)` (self included, as the simulator sums it),
//! `lambda_i = -max(C_i, 0) / (sum_k |grad_k C_i|^2 + eps)`, and every moving particle goes
//! by `dx^3 sum_j (lambda_i + lambda_j) grad W_ij`, under-relaxed (Jacobi), at most
//! `MAX_MOVE dx`, put back on its shell or below its least depth, and taken only if it
//! keeps the sample's least spacing. The deep lattice does not move but its compression
//! counts (its `lambda` pushes the band's particles off it). A particle with no compressed
//! neighbour is not moved, and the pass ends early once none is compressed.

use glam::DVec3;
use rayon::prelude::*;

use super::lists::Lists;
use super::near::Near;
use super::relax::{accept, constrain_near, dw, MAX_MOVE, SKIN};
use super::{Surface, H_RATIO, MIN_DEPTH};

/// Iterations of the pass.
pub const DENSITY_ITERATIONS: usize = 30;
/// The density the pass aims under, in `rho0`.
const TARGET: f64 = 1.0;
/// Under-relaxation of the Jacobi step.
const OMEGA: f64 = 0.5;
/// The constraint's regulariser, in `1 / dx^2`.
const EPS: f64 = 1e-3;

/// Pushes the summation density of `moving` (and of the particles within 2h of them)
/// under `TARGET rho0`; `x[..n_int]` is the interior, the rest the shell; `near[k]` is
/// the `k`-th moving particle's nearby triangles; `lists` are the shifting pass's lists
/// of `moving` (radius `2h + SKIN dx`, pool skin `POOL_SKIN dx`).
pub(super) fn densify(
    s: &impl Surface,
    x: &mut [DVec3],
    moving: &[usize],
    n_int: usize,
    dx: f64,
    near: &mut [Near],
    lists: Lists,
) {
    let h = H_RATIO * dx;
    // The band and every particle within the lists' radius of it, and their lists.
    let (active, mut lists) = lists.with_neighbours(x, moving);
    // Where each particle sits in `active` (u32::MAX: not there).
    let mut slot = vec![u32::MAX; x.len()];
    for (k, &i) in active.iter().enumerate() {
        slot[i] = k as u32;
    }
    let mut cand = x.to_vec();
    // Each interior particle's depth at the start: while it has gone less than its depth
    // less MIN_DEPTH from there it needs no nearest-point query (see `constrain`).
    let start = x.to_vec();
    let depth: Vec<f64> = moving
        .par_iter()
        .zip(near.par_iter_mut())
        .map(
            |(&i, nr)| match (i < n_int).then(|| s.nearest_near(x[i], nr)) {
                None => 0.0,
                Some(Some((q, n))) => (q - x[i]).dot(n),
                Some(None) => f64::INFINITY,
            },
        )
        .collect();
    for _ in 0..DENSITY_ITERATIONS {
        if lists.stale(x, &active, SKIN * dx) {
            lists.rebuild(x, &active);
        }
        let xr = &*x;
        let lambda: Vec<f64> = active
            .par_iter()
            .enumerate()
            .map(|(k, &i)| multiplier(xr, i, lists.of(k), dx))
            .collect();
        if lambda.iter().all(|&l| l == 0.0) {
            break;
        }
        let pushed = |k: usize| {
            lambda[k] != 0.0
                || lists.of(k).iter().any(|&j| {
                    let lj = slot[j as usize];
                    lj != u32::MAX && lambda[lj as usize] != 0.0
                })
        };
        let next: Vec<DVec3> = moving
            .par_iter()
            .zip(near.par_iter_mut())
            .enumerate()
            .map(|(k, (&i, nr))| {
                if !pushed(k) {
                    return xr[i];
                }
                let mut mv = DVec3::ZERO;
                for &j in lists.of(k) {
                    let d = xr[i] - xr[j as usize];
                    let r = d.length();
                    let lj = slot[j as usize];
                    if r > 0.0 && r < 2.0 * h && lj != u32::MAX {
                        let l = lambda[k] + lambda[lj as usize];
                        mv += l * dx.powi(3) / TARGET * dw(r, h) * d / r;
                    }
                }
                mv *= OMEGA;
                let len = mv.length();
                if len > MAX_MOVE * dx {
                    mv *= MAX_MOVE * dx / len;
                }
                let p = xr[i] + mv;
                if i < n_int && depth[k] - (p - start[i]).length() > MIN_DEPTH * dx {
                    p
                } else {
                    constrain_near(s, p, i >= n_int, dx, nr)
                }
            })
            .collect();
        accept(
            x,
            &mut cand,
            moving.iter().copied().zip(next),
            |k| lists.of(k),
            dx,
        );
    }
}

/// Particle `i`'s multiplier: `-C_i / (sum_k |grad_k C_i|^2 + eps)` where its summation
/// density exceeds the target, else 0.
fn multiplier(x: &[DVec3], i: usize, nbrs: &[u32], dx: f64) -> f64 {
    let h = H_RATIO * dx;
    let vol = dx.powi(3) / TARGET;
    let support2 = 4.0 * h * h;
    let mut c = vol * w(0.0, h);
    for &j in nbrs {
        let r2 = x[i].distance_squared(x[j as usize]);
        if r2 < support2 {
            c += vol * w(r2.sqrt(), h);
        }
    }
    let excess = c - 1.0;
    if excess <= 0.0 {
        return 0.0;
    }
    let (mut grad, mut sq) = (DVec3::ZERO, 0.0);
    for &j in nbrs {
        let d = x[i] - x[j as usize];
        let r = d.length();
        if r > 0.0 && r < 2.0 * h {
            let g = vol * dw(r, h) * d / r;
            grad += g;
            sq += g.length_squared();
        }
    }
    -excess / (grad.length_squared() + sq + EPS / (dx * dx))
}

/// The cubic spline W(r) (3-D normalisation).
pub(super) fn w(r: f64, h: f64) -> f64 {
    let q = r / h;
    let sigma = 1.0 / (std::f64::consts::PI * h.powi(3));
    sigma
        * if q < 1.0 {
            1.0 - 1.5 * q * q + 0.75 * q * q * q
        } else if q < 2.0 {
            0.25 * (2.0 - q).powi(3)
        } else {
            0.0
        }
}
