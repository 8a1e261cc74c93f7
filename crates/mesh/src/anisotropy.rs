//! Anisotropic kernels for the colour field (Yu & Turk 2013, "Reconstructing surfaces of
//! particle-based fluids using anisotropic kernels", ACM TOG 32(1), sections 4 and 5).
//!
//! Per particle i, over its neighbours j within `r = 2h` and with the weights
//! `w_ij = 1 - (|x_i - x_j| / r)^3`:
//!
//! * the kernel centre is diffused towards the neighbours' weighted mean,
//!   `xbar_i = (1 - lambda) x_i + lambda xw_i`, `xw_i = sum_j w_ij x_j / sum_j w_ij`
//!   (the particles themselves do not move);
//! * the weighted covariance `C_i = sum_j w_ij (x_j - xw_i)(x_j - xw_i)^T / sum_j w_ij`,
//!   decomposed as `R diag(s1, s2, s3) R^T` (s1 >= s2 >= s3, Jacobi rotations in f64), gives
//!   `Sigma_i = k_s diag(s1, max(s2, s1/k_r), max(s3, s1/k_r))` when the particle has more
//!   than `N_eps` neighbours, else `k_n I`, and the kernel matrix `G_i = R Sigma_i^-1 R^T / h`;
//! * the particle's kernel is `W(d, G_i) = sigma det(G_i) P(|G_i d|)`, with `P` and `sigma`
//!   the frame's isotropic kernel profile and normalisation at h = 1, so that every
//!   ellipsoidal kernel still integrates to 1 and `G = I / h` is the isotropic kernel.
//!
//! **k_s.** The paper's 1400 belongs to its own units and neighbourhoods. Here k_s is derived
//! so that a particle inside a cubic lattice of the frame's spacing `dx` gets `Sigma = I`,
//! i.e. exactly the isotropic kernel: on an infinite lattice the weighted covariance is
//! `s_lat I` with `s_lat = sum_j w_ij (x_j - x_i)_x^2 / sum_j w_ij` (the sum runs over the
//! lattice points within 2h, the particle itself included with weight 1), so
//! `k_s = 1 / s_lat`. For h = 1.3 dx, `s_lat = 1.0709 dx^2` (summed shell by shell in the
//! test).
//!
//! **Neighbours.** The neighbours within 2h are found in a hashed grid of cells of edge 2h
//! and summed eight candidates at a time ([`crate::moments`]); the count `N_i` excludes the
//! particle itself. (Before: the simulation's dense uniform grid, with the hashed one for
//! boxes too sparse for it; the same neighbours, the sums in another order.)
//!
//! **Departure:** the longest axis of an ellipsoid is capped at [`MAX_STRETCH`] times the
//! isotropic support, so that a particle on a sparse, stretched filament cannot splat over an
//! unbounded region (the paper does not bound it). Measured on frame 0 of the sphere drop
//! and the bunny (`surface_quality` example, `AXES=1`): the largest bounding half-extent is
//! 1.05 and 1.40 support lengths with the defaults (1.05 and 1.35 with k_r = 4), so the cap
//! is reached only by stray, stretched neighbourhoods.

use crate::moments;
use crate::settings::SettingsError;
use serde::{Deserialize, Serialize};

/// The longest ellipsoid axis, relative to the isotropic support 2h.
pub const MAX_STRETCH: f32 = 2.0;

/// The kernels' parameters (Yu & Turk 2013, section 5); `k_s` is derived from the lattice.
/// `k_n` is the paper's; `lambda`, `k_r` and `n_eps` depart from it (measured reasons on
/// each field).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AnisotropyParams {
    /// Diffusion of kernel centres towards the neighbours' weighted mean (0 = none,
    /// 1 = replace by the mean). Default 0.1; paper: 0.9 (0.9 to 1), which at ooze's
    /// resolutions pulls every surface particle about 0.4 dx inwards and shrinks the sphere
    /// drop's ball by 16% and the bunny by 20% in volume (measured; see docs/mesh.md).
    pub lambda: f32,
    /// Largest ratio of the longest to the shortest axis (of `Sigma`). Default 2; paper: 4,
    /// which on a lattice ball jittered by 0.1 dx leaves dents whose normals point inwards
    /// (smallest cosine of normal and radius -0.57 to -0.89; 0.41 to 0.90 with 2).
    pub k_r: f32,
    /// Kernel of a particle with at most `n_eps` neighbours: `Sigma = k_n I`, i.e. a sphere of
    /// support `2 k_n h`. Paper: 0.5.
    pub k_n: f32,
    /// This many neighbours or fewer and the covariance is not trusted. Default 10; paper:
    /// 25, which with h = 1.3 dx (72 neighbours inside) also catches the particles at the
    /// bunny's ear tips and detaches them as separate droplets (measured: 3 components
    /// instead of 1).
    pub n_eps: u32,
}

impl Default for AnisotropyParams {
    fn default() -> Self {
        AnisotropyParams {
            lambda: 0.1,
            k_r: 2.0,
            k_n: 0.5,
            n_eps: 10,
        }
    }
}

impl AnisotropyParams {
    /// Checks every value; the error names the key (`mesh.anisotropy.KEY`) and the value.
    pub fn validate(&self) -> Result<(), SettingsError> {
        if !(self.lambda.is_finite() && (0.0..=1.0).contains(&self.lambda)) {
            return Err(SettingsError::new(
                "mesh.anisotropy.lambda",
                self.lambda,
                "must be between 0 and 1",
            ));
        }
        if !(self.k_r.is_finite() && self.k_r >= 1.0) {
            return Err(SettingsError::new(
                "mesh.anisotropy.k_r",
                self.k_r,
                "must be at least 1",
            ));
        }
        if !(self.k_n.is_finite() && self.k_n > 0.0 && self.k_n <= 2.0) {
            return Err(SettingsError::new(
                "mesh.anisotropy.k_n",
                self.k_n,
                "must be in (0, 2]",
            ));
        }
        Ok(())
    }
}

/// One particle's ellipsoidal kernel, ready to splat.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ellipsoid {
    /// `G^T G = G^2` (1/m^2) as xx, yy, zz, xy, xz, yz: `|G d|^2 = d^T Q d`.
    pub q: [f32; 6],
    /// `det G` (1/m^3).
    pub det: f32,
    /// Half-extent of the support ellipsoid `|G d| < 2` along x, y, z (m).
    pub extent: [f32; 3],
}

impl Ellipsoid {
    /// The isotropic kernel of smoothing length h.
    pub fn isotropic(h: f32) -> Self {
        let g2 = 1.0 / (h * h);
        Ellipsoid {
            q: [g2, g2, g2, 0.0, 0.0, 0.0],
            det: 1.0 / (h * h * h),
            extent: [2.0 * h; 3],
        }
    }

    /// `|G d|^2`.
    #[inline]
    pub fn q2(&self, d: [f32; 3]) -> f32 {
        let q = &self.q;
        q[0] * d[0] * d[0]
            + q[1] * d[1] * d[1]
            + q[2] * d[2] * d[2]
            + 2.0 * (q[3] * d[0] * d[1] + q[4] * d[0] * d[2] + q[5] * d[1] * d[2])
    }
}

/// What [`kernels`] computed: the smoothed centres and one ellipsoid per particle (in the
/// input order), and counts for reports.
#[derive(Clone, Debug)]
pub struct Kernels {
    pub centres: Vec<[f32; 3]>,
    pub ellipsoids: Vec<Ellipsoid>,
    /// Particles that fell back to the sphere `k_n I` (at most `n_eps` neighbours).
    pub sparse: usize,
}

/// Lattice points per support radius up to which [`lattice_variance`] sums the lattice.
const LATTICE_SUM_LIMIT: i64 = 64;

/// The lattice variance `s_lat` (m^2) of the weights `1 - (r / 2h)^3` on a cubic lattice of
/// spacing `dx`: `k_s = 1 / s_lat` gives a lattice interior particle `Sigma = I`.
///
/// Beyond [`LATTICE_SUM_LIMIT`] lattice points per support radius the sum is replaced by its
/// continuum limit `3 r^2 / 20` (r = 2h): the sum costs (2n + 1)^3 terms, and a frame whose h
/// is 10^4 spacings (fuzzing found one) took minutes; at n = 64 the two differ by well under
/// the kernels' own clamping.
pub fn lattice_variance(h: f32, dx: f32) -> f64 {
    let r = 2.0 * h as f64;
    let dx = dx as f64;
    let n = (r / dx).ceil();
    // Also for a NaN n (an infinite or NaN ratio), which no sum could take.
    if n.is_nan() || n > LATTICE_SUM_LIMIT as f64 {
        return 0.15 * r * r;
    }
    let n = n as i64;
    let (mut sw, mut sxx) = (0.0, 0.0);
    for i in -n..=n {
        for j in -n..=n {
            for k in -n..=n {
                let d = [i as f64 * dx, j as f64 * dx, k as f64 * dx];
                let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                if l < r {
                    let w = 1.0 - (l / r).powi(3);
                    sw += w;
                    sxx += w * d[0] * d[0];
                }
            }
        }
    }
    sxx / sw
}

/// Eigen-decomposition of a symmetric 3x3 matrix by cyclic Jacobi rotations: returns the
/// eigenvalues, and the eigenvectors as the columns of the second value (`v[row][col]`).
pub fn symmetric_eigen(m: [[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut a = m;
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..32 {
        let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        let diag = a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2];
        if off <= 1e-30 * diag || off == 0.0 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            // A <- J^T A J with J the rotation in the (p, q) plane.
            for row in a.iter_mut() {
                let (akp, akq) = (row[p], row[q]);
                row[p] = c * akp - s * akq;
                row[q] = s * akp + c * akq;
            }
            let (rp, rq) = (a[p], a[q]);
            for k in 0..3 {
                a[p][k] = c * rp[k] - s * rq[k];
                a[q][k] = s * rp[k] + c * rq[k];
            }
            for row in v.iter_mut() {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    ([a[0][0], a[1][1], a[2][2]], v)
}

/// The smoothed centres and ellipsoidal kernels of `positions` (m), for smoothing length `h`
/// and lattice spacing `dx` (m). Parallel over particles; the result does not depend on the
/// thread count.
pub fn kernels(positions: &[[f32; 3]], h: f32, dx: f32, params: &AnisotropyParams) -> Kernels {
    let r = 2.0 * h;
    let k_s = 1.0 / lattice_variance(h, dx);
    let per = moments::each_particle(positions, r, |xi, m| {
        let centre = [0, 1, 2].map(|a| xi[a] + (params.lambda as f64 * m.mean[a]) as f32);
        if m.neighbours <= params.n_eps {
            (centre, sparse_sphere(params.k_n as f64 * h as f64), true)
        } else {
            let e = clamped_ellipsoid(m.covariance(), k_s, params.k_r as f64, h as f64);
            (centre, e, false)
        }
    });
    let sparse = per.iter().filter(|p| p.2).count();
    let (centres, ellipsoids) = per.into_iter().map(|(c, e, _)| (c, e)).unzip();
    Kernels {
        centres,
        ellipsoids,
        sparse,
    }
}

/// The kernel of a particle with too few neighbours: the sphere `Sigma = k_n I`, given as
/// `k_n h` (m).
fn sparse_sphere(kn_h: f64) -> Ellipsoid {
    let g = 1.0 / kn_h;
    Ellipsoid {
        q: [
            (g * g) as f32,
            (g * g) as f32,
            (g * g) as f32,
            0.0,
            0.0,
            0.0,
        ],
        det: (g * g * g) as f32,
        extent: [(2.0 * kn_h) as f32; 3],
    }
}

/// The ellipsoid of covariance `c`: eigenvalues scaled by `k_s`, the small ones raised to
/// `s1 / k_r`, axes capped at [`MAX_STRETCH`]; `h` in m.
fn clamped_ellipsoid(c: [[f64; 3]; 3], k_s: f64, k_r: f64, h: f64) -> Ellipsoid {
    unclamped_ellipsoid(c, k_s, k_r, h).unwrap_or_else(|| eigen_ellipsoid(c, k_s, k_r, h))
}

/// [`clamped_ellipsoid`] through the eigen-decomposition (any covariance).
fn eigen_ellipsoid(c: [[f64; 3]; 3], k_s: f64, k_r: f64, h: f64) -> Ellipsoid {
    let (s, rot) = symmetric_eigen(c);
    let s1 = s[0].max(s[1]).max(s[2]).max(0.0);
    // Sigma's eigenvalues (dimensionless): axis k of the support is 2 h sigma_k.
    let sigma = s.map(|v| (k_s * v.max(s1 / k_r)).clamp(1e-6, MAX_STRETCH as f64));
    // G = R Sigma^-1 R^T / h,  Q = G^2 = R Sigma^-2 R^T / h^2,
    // Q^-1 = h^2 R Sigma^2 R^T (its diagonal gives the bounding box).
    let mut q = [[0.0f64; 3]; 3];
    let mut qi = [[0.0f64; 3]; 3];
    for a in 0..3 {
        for b in 0..3 {
            for k in 0..3 {
                q[a][b] += rot[a][k] * rot[b][k] / (sigma[k] * sigma[k] * h * h);
                qi[a][b] += rot[a][k] * rot[b][k] * sigma[k] * sigma[k] * h * h;
            }
        }
    }
    let det = 1.0 / (sigma[0] * sigma[1] * sigma[2] * h * h * h);
    Ellipsoid {
        q: [q[0][0], q[1][1], q[2][2], q[0][1], q[0][2], q[1][2]].map(|v| v as f32),
        det: det as f32,
        extent: [0, 1, 2].map(|a| (2.0 * qi[a][a].sqrt()) as f32 * (1.0 + 1e-5)),
    }
}

/// [`clamped_ellipsoid`] without the eigen-decomposition, where Gershgorin's discs prove
/// that no eigenvalue is clamped (every one in [lo, hi] with `lo >= hi / k_r`, and `k_s` times
/// each inside (1e-6, [`MAX_STRETCH`])): then `Sigma = k_s C`, so `Q = C^-2 / (k_s h)^2`,
/// `Q^-1 = (k_s h)^2 C^2` and `det G = 1 / ((k_s h)^3 det C)`. This is the case of a
/// particle inside a fairly even neighbourhood (most of a frame); the results agree with
/// the Jacobi path's to rounding (test `the_unclamped_shortcut_matches_the_jacobi_path`).
fn unclamped_ellipsoid(c: [[f64; 3]; 3], k_s: f64, k_r: f64, h: f64) -> Option<Ellipsoid> {
    let radius = |a: usize| {
        (0..3)
            .filter(|&b| b != a)
            .map(|b| c[a][b].abs())
            .sum::<f64>()
    };
    let lo = (0..3)
        .map(|a| c[a][a] - radius(a))
        .fold(f64::INFINITY, f64::min);
    let hi = (0..3).map(|a| c[a][a] + radius(a)).fold(0.0, f64::max);
    let ok = lo > 0.0 && lo >= hi / k_r && k_s * hi < MAX_STRETCH as f64 && k_s * lo > 1e-6;
    if !ok {
        return None;
    }
    let det_c = c[0][0] * (c[1][1] * c[2][2] - c[1][2] * c[2][1])
        - c[0][1] * (c[1][0] * c[2][2] - c[1][2] * c[2][0])
        + c[0][2] * (c[1][0] * c[2][1] - c[1][1] * c[2][0]);
    // The inverse from the adjugate (C is symmetric, condition number below k_r).
    let inv = [0, 1, 2].map(|a| {
        [0, 1, 2].map(|b| {
            let (a1, a2) = ((b + 1) % 3, (b + 2) % 3);
            let (b1, b2) = ((a + 1) % 3, (a + 2) % 3);
            (c[a1][b1] * c[a2][b2] - c[a1][b2] * c[a2][b1]) / det_c
        })
    });
    let square = |m: [[f64; 3]; 3]| {
        [0, 1, 2].map(|a| [0, 1, 2].map(|b| (0..3).map(|k| m[a][k] * m[k][b]).sum::<f64>()))
    };
    let (q, qi) = (square(inv), square(c));
    let ksh2 = (k_s * h) * (k_s * h);
    Some(Ellipsoid {
        q: [q[0][0], q[1][1], q[2][2], q[0][1], q[0][2], q[1][2]].map(|v| (v / ksh2) as f32),
        det: (1.0 / (ksh2 * k_s * h * det_c)) as f32,
        extent: [0, 1, 2].map(|a| (2.0 * (qi[a][a] * ksh2).sqrt()) as f32 * (1.0 + 1e-5)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobi_recovers_a_rotated_diagonal() {
        // R diag(3, 2, 2) R^T with a repeated eigenvalue, R a rotation about (1, 1, 1).
        let (c, s) = (0.6f64, 0.8f64);
        let r = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
        let d = [3.0, 2.0, 2.0];
        let mut m = [[0.0; 3]; 3];
        for a in 0..3 {
            for b in 0..3 {
                for k in 0..3 {
                    m[a][b] += r[a][k] * d[k] * r[b][k];
                }
            }
        }
        let (ev, v) = symmetric_eigen(m);
        let mut sorted = ev;
        sorted.sort_by(|a, b| b.partial_cmp(a).unwrap());
        assert!((sorted[0] - 3.0).abs() < 1e-12 && (sorted[2] - 2.0).abs() < 1e-12);
        // M v = lambda v for each column.
        for k in 0..3 {
            for a in 0..3 {
                let mv: f64 = (0..3).map(|b| m[a][b] * v[b][k]).sum();
                assert!((mv - ev[k] * v[a][k]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn the_unclamped_shortcut_matches_the_jacobi_path() {
        let (k_s, h) = (1.0 / 1.07e-4, 0.013);
        let mut taken = 0;
        for i in 0..200 {
            // Covariances about 1.07e-4 m^2 (the lattice's for dx = 0.01 m), with off-diagonal
            // and diagonal spreads up to 20%.
            let t = i as f64 * 0.7;
            let e = [
                t.sin(),
                (1.3 * t).cos(),
                (2.1 * t).sin(),
                (0.7 * t).cos(),
                (1.9 * t).sin(),
            ];
            let s = 1.07e-4;
            let c = [
                [s * (1.0 + 0.2 * e[0]), s * 0.1 * e[1], s * 0.1 * e[2]],
                [s * 0.1 * e[1], s * (1.0 - 0.1 * e[3]), s * 0.1 * e[4]],
                [s * 0.1 * e[2], s * 0.1 * e[4], s * (1.0 + 0.05 * e[1])],
            ];
            let slow = eigen_ellipsoid(c, k_s, 2.0, h);
            let Some(fast) = unclamped_ellipsoid(c, k_s, 2.0, h) else {
                continue;
            };
            taken += 1;
            let close = |a: f32, b: f32, scale: f32| (a - b).abs() <= 1e-5 * scale;
            let qs = slow.q[0].max(slow.q[1]).max(slow.q[2]);
            assert!(
                fast.q.iter().zip(&slow.q).all(|(&a, &b)| close(a, b, qs)),
                "{fast:?} {slow:?}"
            );
            assert!(close(fast.det, slow.det, slow.det));
            assert!(fast
                .extent
                .iter()
                .zip(&slow.extent)
                .all(|(&a, &b)| close(a, b, b)));
        }
        assert!(taken > 100, "the shortcut was taken {taken} times of 200");
        // A flattened neighbourhood (one eigenvalue under s1 / k_r) takes the Jacobi path.
        let flat = [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 2e-5]];
        assert!(unclamped_ellipsoid(flat, k_s, 2.0, h).is_none());
    }

    /// The continuum limit that replaces the lattice sum beyond 64 points per radius,
    /// 3 r^2 / 20 (r = 2h: the integral of w l^2 / 3 over the ball against that of w), is
    /// checked against the lattice sum itself just below the limit.
    #[test]
    fn the_lattice_variance_tends_to_its_continuum_limit() {
        let dx = 0.01f32;
        let h = 31.5 * dx; // n = 63: still summed
        let r = 2.0 * h as f64;
        let summed = lattice_variance(h, dx);
        let rel = summed / (0.15 * r * r) - 1.0;
        eprintln!("lattice sum at n = 63 against 3 r^2 / 20: {rel:e}");
        assert!(rel.abs() < 3e-6, "{rel}"); // measured -1.8e-6
        let h = 1e4 * dx; // fuzzing: minutes of summing before the limit
        let r = 2.0 * h as f64;
        assert_eq!(lattice_variance(h, dx), 0.15 * r * r);
    }

    #[test]
    fn lattice_interior_gets_the_isotropic_kernel() {
        // h = 1.3 dx: points within 2.6 dx. The variance, summed by hand over the 7 shells
        // (|d|^2 = 1, 2, 3, 4, 5, 6 dx^2, with 6, 12, 8, 6, 24, 24 points):
        // sum w = 1 + 6 (1 - 1/2.6^3) + 12 (1 - 2^1.5/2.6^3) + ... ; see lattice_variance.
        let dx = 0.1f32;
        let s = lattice_variance(1.3 * dx, dx) / (dx as f64 * dx as f64);
        let shells: [(f64, f64); 6] = [
            (1.0, 6.0),
            (2.0, 12.0),
            (3.0, 8.0),
            (4.0, 6.0),
            (5.0, 24.0),
            (6.0, 24.0),
        ];
        let (mut sw, mut sxx) = (1.0, 0.0);
        for (d2, count) in shells {
            let w = 1.0 - (d2.sqrt() / 2.6).powi(3);
            sw += count * w;
            // Each shell is cubic-symmetric: its sum of x^2 is count * d2 / 3.
            sxx += count * w * d2 / 3.0;
        }
        assert!((s - sxx / sw).abs() < 1e-6, "{s} vs {}", sxx / sw);
        assert!((s - 1.0709).abs() < 1e-4, "{s}");
        // A lattice interior particle then gets G = I / h.
        let mut pts = Vec::new();
        for i in -5..=5 {
            for j in -5..=5 {
                for k in -5..=5 {
                    pts.push([i as f32 * dx, j as f32 * dx, k as f32 * dx]);
                }
            }
        }
        let params = AnisotropyParams::default();
        let k = kernels(&pts, 1.3 * dx, dx, &params);
        let centre = pts.iter().position(|p| *p == [0.0; 3]).unwrap();
        let e = k.ellipsoids[centre];
        let iso = Ellipsoid::isotropic(1.3 * dx);
        for a in 0..6 {
            assert!((e.q[a] - iso.q[a]).abs() < 1e-4 * iso.q[0], "{e:?}");
        }
        assert!((e.det / iso.det - 1.0).abs() < 1e-4);
        assert!(k.centres[centre].iter().all(|v| v.abs() < 1e-6));
    }

    #[test]
    fn flat_surface_particle_is_squashed_along_the_normal() {
        // A half-space lattice slab (y <= 0): the top particle's kernel is shorter along y.
        let dx = 0.1f32;
        let mut pts = Vec::new();
        for i in -5..=5 {
            for j in -6..=0 {
                for k in -5..=5 {
                    pts.push([i as f32 * dx, j as f32 * dx, k as f32 * dx]);
                }
            }
        }
        let k = kernels(&pts, 1.3 * dx, dx, &AnisotropyParams::default());
        let top = pts.iter().position(|p| *p == [0.0; 3]).unwrap();
        let e = k.ellipsoids[top];
        assert!(e.extent[1] < 0.8 * e.extent[0], "{e:?}");
        assert!((e.extent[0] - e.extent[2]).abs() < 1e-5, "{e:?}");
        // The centre moves inwards (towards the slab), not sideways.
        let c = k.centres[top];
        assert!(
            c[1] < -0.01 * dx && c[0].abs() < 1e-6 && c[2].abs() < 1e-6,
            "{c:?}"
        );
    }

    #[test]
    fn lone_particles_fall_back_to_the_small_sphere() {
        let k = kernels(
            &[[0.0; 3], [0.05, 0.0, 0.0]],
            0.13,
            0.1,
            &AnisotropyParams::default(),
        );
        assert_eq!(k.sparse, 2);
        let e = k.ellipsoids[0];
        assert!((e.extent[0] - 0.13).abs() < 1e-6, "{e:?}");
        assert!((e.det - 1.0 / (0.065f32).powi(3)).abs() < 1e-3 * e.det);
    }

    /// The hashed grid (for frames whose bounding box is mostly empty) finds the same
    /// neighbours as the dense one: the same kernels to rounding, on a jittered blob with
    /// a far outlier (which makes `kernels` itself take the hashed grid).
    #[test]
    fn kernels_match_a_brute_force_f64_reference() {
        let (h, dx) = (0.13f32, 0.1f32);
        let mut positions = Vec::new();
        let mut seed = 7u32;
        let mut jitter = || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32 * 0.3 * dx
        };
        for i in 0..8 {
            for j in 0..8 {
                for k in 0..8 {
                    let base = [i as f32, j as f32, k as f32].map(|c| c * dx);
                    positions.push([base[0] + jitter(), base[1] + jitter(), base[2] + jitter()]);
                }
            }
        }
        // A particle far away: alone, so the small sphere (and a hashed grid's sparse box).
        positions.push([5.0e3, 5.0e3, 0.0]);
        let params = AnisotropyParams::default();
        let got = kernels(&positions, h, dx, &params);
        let (r, k_s) = (2.0 * h as f64, 1.0 / lattice_variance(h, dx));
        let mut worst = 0.0f64;
        let mut sparse = 0;
        for (i, xi) in positions.iter().enumerate() {
            let (mut sw, mut sm, mut s2, mut n) = (0.0f64, [0.0f64; 3], [0.0f64; 6], 0u32);
            for xj in &positions {
                let e = [0, 1, 2].map(|a| xj[a] as f64 - xi[a] as f64);
                let l = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
                if l < r {
                    let w = 1.0 - (l / r).powi(3);
                    sw += w;
                    (0..3).for_each(|a| sm[a] += w * e[a]);
                    let pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
                    for (k, (a, b)) in pairs.into_iter().enumerate() {
                        s2[k] += w * e[a] * e[b];
                    }
                    n += 1;
                }
            }
            let m = moments::Moments {
                mean: sm.map(|v| v / sw),
                second: s2.map(|v| v / sw),
                neighbours: n - 1,
            };
            let want = if m.neighbours <= params.n_eps {
                sparse += 1;
                sparse_sphere(params.k_n as f64 * h as f64)
            } else {
                clamped_ellipsoid(m.covariance(), k_s, params.k_r as f64, h as f64)
            };
            let e = &got.ellipsoids[i];
            let scale = want.q[0].abs().max(want.q[1].abs()) as f64;
            for (x, y) in e.q.iter().zip(&want.q) {
                worst = worst.max((*x as f64 - *y as f64).abs() / scale);
            }
            for (a, &x) in xi.iter().enumerate() {
                let c = x as f64 + params.lambda as f64 * m.mean[a];
                worst = worst.max((got.centres[i][a] as f64 - c).abs() / dx as f64);
            }
        }
        assert_eq!(got.sparse, sparse);
        assert!(sparse >= 1);
        assert!(worst < 1e-5, "largest relative difference {worst}");
    }
}
