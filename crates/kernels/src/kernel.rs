//! SPH smoothing kernels (model.md, "Kernel").
//!
//! `h` is the smoothing length and both kernels have support `2h` (model.md reads the
//! paper's "support radius h" as the smoothing length, so that grid cells of edge `2h`
//! hold every neighbour). Each kernel is a small `Copy` type with its `h`-dependent
//! constants precomputed, used through the [`Kernel`] trait as a generic parameter so the
//! pair loops have no dynamic dispatch.

use crate::Real;
use serde::{Deserialize, Serialize};
use std::f32::consts::PI;
use std::ops::{Add, Div, Mul, Sub};
use wide::{f32x4, CmpLt};

/// A radially symmetric smoothing kernel with compact support `2h`.
pub trait Kernel: Copy + Send + Sync + 'static {
    /// Builds the kernel for smoothing length `h` (m).
    fn new(h: Real) -> Self;
    /// The smoothing length `h` (m).
    fn h(&self) -> Real;
    /// Support radius, `2h` (m).
    fn support(&self) -> Real {
        2.0 * self.h()
    }
    /// W(r, h) (1/m^3).
    fn w(&self, r: Real) -> Real;
    /// W(r, h) in row form: the same polynomial written without branches (each piece
    /// clamped at 0 instead of selected), so that a loop over a row of points vectorises.
    /// The mesher's splat and summation densities evaluate it 8 points at a time. Equal to
    /// [`Kernel::w`] to rounding for every r >= 0 (tested against it below), and exactly 0
    /// for r >= 2h, so lanes past the support add nothing.
    fn w_row(&self, r: Real) -> Real;
    /// (1/r) dW/dr (1/m^5), finite at r = 0, so that grad_i W_ij = x_ij * grad_over_r(r).
    fn grad_over_r(&self, r: Real) -> Real;
    /// The Laplacian of W, d2W/dr2 + (2/r) dW/dr (1/m^5). Used only by the paper's literal
    /// viscosity form (model.md, "The kernel Laplacian").
    fn laplacian(&self, r: Real) -> Real;
    /// [`Kernel::grad_over_r`] of several distances at once (the pair loops' SIMD lanes,
    /// of any width), branch-free: both pieces are computed and one is selected per lane.
    /// Each lane's value does not depend on the width (the same IEEE operations in the
    /// same order).
    fn grad_over_r_lanes<L: KernelLanes>(&self, r: L) -> L;
    /// [`Kernel::laplacian`] of several distances at once, branch-free.
    fn laplacian_lanes<L: KernelLanes>(&self, r: L) -> L;
    /// [`Kernel::grad_over_r_lanes`] on 4 lanes.
    #[inline(always)]
    fn grad_over_r4(&self, r: f32x4) -> f32x4 {
        self.grad_over_r_lanes(r)
    }
    /// [`Kernel::laplacian_lanes`] on 4 lanes.
    #[inline(always)]
    fn laplacian4(&self, r: f32x4) -> f32x4 {
        self.laplacian_lanes(r)
    }
}

/// The lane arithmetic the kernels' branch-free forms are written in: `wide::f32x4` here,
/// wider registers in the simulator's pair loops. Every operation acts on each lane alone,
/// as IEEE f32 arithmetic, so a lane's result is the same at every width.
pub trait KernelLanes:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self>
{
    /// Every lane `v`.
    fn splat(v: Real) -> Self;
    /// Per lane: `yes` where `self < b`, else `no`.
    fn lt_select(self, b: Self, yes: Self, no: Self) -> Self;
}

impl KernelLanes for f32x4 {
    #[inline(always)]
    fn splat(v: Real) -> Self {
        f32x4::splat(v)
    }
    #[inline(always)]
    fn lt_select(self, b: Self, yes: Self, no: Self) -> Self {
        self.cmp_lt(b).blend(yes, no)
    }
}

/// Which kernel a scene uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KernelKind {
    /// Monaghan's (1992) cubic spline, the paper's kernel.
    #[default]
    CubicSpline,
    /// Wendland C2, the kernel the paper cites; smoother, no pairing instability.
    WendlandC2,
}

impl KernelKind {
    /// The scene-file spelling of this kernel.
    pub fn name(self) -> &'static str {
        match self {
            KernelKind::CubicSpline => "cubic_spline",
            KernelKind::WendlandC2 => "wendland_c2",
        }
    }

    /// Parses the scene-file spelling.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "cubic_spline" => Some(KernelKind::CubicSpline),
            "wendland_c2" => Some(KernelKind::WendlandC2),
            _ => None,
        }
    }

    /// W(r, h) for this kernel; a convenience for code off the hot path (meshing, tests).
    pub fn w(self, r: Real, h: Real) -> Real {
        match self {
            KernelKind::CubicSpline => CubicSpline::new(h).w(r),
            KernelKind::WendlandC2 => WendlandC2::new(h).w(r),
        }
    }
}

/// Monaghan's cubic spline (model.md): sigma = 1/(pi h^3), q = r/h.
#[derive(Clone, Copy, Debug)]
pub struct CubicSpline {
    h: Real,
    inv_h: Real,
    sigma: Real,
    sigma5: Real,
}

impl Kernel for CubicSpline {
    fn new(h: Real) -> Self {
        CubicSpline {
            h,
            inv_h: 1.0 / h,
            sigma: 1.0 / (PI * h * h * h),
            sigma5: 1.0 / (PI * h.powi(5)),
        }
    }
    #[inline]
    fn h(&self) -> Real {
        self.h
    }
    #[inline]
    fn w(&self, r: Real) -> Real {
        let q = r * self.inv_h;
        if q < 1.0 {
            self.sigma * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
        } else if q < 2.0 {
            let t = 2.0 - q;
            self.sigma * 0.25 * t * t * t
        } else {
            0.0
        }
    }
    /// sigma (0.25 (2 - q)+^3 - (1 - q)+^3): for q < 1 this is 1 - 1.5 q^2 + 0.75 q^3
    /// expanded, for 1 <= q < 2 the outer piece, beyond 2 zero.
    #[inline(always)]
    fn w_row(&self, r: Real) -> Real {
        let q = r * self.inv_h;
        let a = (2.0 - q).max(0.0);
        let b = (1.0 - q).max(0.0);
        self.sigma * (0.25 * a * a * a - b * b * b)
    }
    #[inline]
    fn grad_over_r(&self, r: Real) -> Real {
        let q = r * self.inv_h;
        if q < 1.0 {
            // (1/r) dW/dr = (-3 + 2.25 q) / (pi h^5): no 0/0 at r = 0 (model.md).
            self.sigma5 * (-3.0 + 2.25 * q)
        } else if q < 2.0 {
            let t = 2.0 - q;
            self.sigma5 * (-0.75 * t * t / q)
        } else {
            0.0
        }
    }
    #[inline]
    fn laplacian(&self, r: Real) -> Real {
        let q = r * self.inv_h;
        if q < 1.0 {
            self.sigma5 * (-9.0 + 9.0 * q)
        } else if q < 2.0 {
            self.sigma5 * 3.0 * (2.0 - q) * (q - 1.0) / q
        } else {
            0.0
        }
    }
    #[inline(always)]
    fn grad_over_r_lanes<L: KernelLanes>(&self, r: L) -> L {
        let q = r * L::splat(self.inv_h);
        let inner = L::splat(-3.0) + L::splat(2.25) * q;
        let two = L::splat(2.0);
        let t = q.lt_select(two, two - q, L::splat(0.0));
        // -inf at q = 0, where the inner piece is selected.
        let outer = L::splat(-0.75) * t * t / q;
        L::splat(self.sigma5) * q.lt_select(L::splat(1.0), inner, outer)
    }
    #[inline(always)]
    fn laplacian_lanes<L: KernelLanes>(&self, r: L) -> L {
        let q = r * L::splat(self.inv_h);
        let two = L::splat(2.0);
        let t = q.lt_select(two, two - q, L::splat(0.0));
        // The scalar form's order of operations, so the values are the same.
        let outer = L::splat(self.sigma5 * 3.0) * t * (q - L::splat(1.0)) / q;
        let inner = L::splat(self.sigma5) * (L::splat(-9.0) + L::splat(9.0) * q);
        q.lt_select(L::splat(1.0), inner, outer)
    }
}

/// Wendland C2 in 3D with support 2h (model.md): W = 21/(16 pi h^3) (1 - q/2)^4 (1 + 2q).
#[derive(Clone, Copy, Debug)]
pub struct WendlandC2 {
    h: Real,
    inv_h: Real,
    alpha: Real,
    alpha2: Real,
}

impl Kernel for WendlandC2 {
    fn new(h: Real) -> Self {
        let alpha = 21.0 / (16.0 * PI * h * h * h);
        WendlandC2 {
            h,
            inv_h: 1.0 / h,
            alpha,
            alpha2: alpha / (h * h),
        }
    }
    #[inline]
    fn h(&self) -> Real {
        self.h
    }
    #[inline]
    fn w(&self, r: Real) -> Real {
        let q = r * self.inv_h;
        if q < 2.0 {
            let t = 1.0 - 0.5 * q;
            let t2 = t * t;
            self.alpha * t2 * t2 * (1.0 + 2.0 * q)
        } else {
            0.0
        }
    }
    /// alpha (1 - q/2)+^4 (1 + 2q): the clamp makes it 0 from q = 2 on.
    #[inline(always)]
    fn w_row(&self, r: Real) -> Real {
        let q = r * self.inv_h;
        let t = (1.0 - 0.5 * q).max(0.0);
        let t2 = t * t;
        self.alpha * t2 * t2 * (1.0 + 2.0 * q)
    }
    #[inline]
    fn grad_over_r(&self, r: Real) -> Real {
        let q = r * self.inv_h;
        if q < 2.0 {
            let t = 1.0 - 0.5 * q;
            self.alpha2 * (-5.0 * t * t * t)
        } else {
            0.0
        }
    }
    #[inline]
    fn laplacian(&self, r: Real) -> Real {
        let q = r * self.inv_h;
        if q < 2.0 {
            let t = 1.0 - 0.5 * q;
            self.alpha2 * 15.0 * t * t * (q - 1.0)
        } else {
            0.0
        }
    }
    #[inline(always)]
    fn grad_over_r_lanes<L: KernelLanes>(&self, r: L) -> L {
        let q = r * L::splat(self.inv_h);
        let one = L::splat(1.0);
        let t = q.lt_select(L::splat(2.0), one - L::splat(0.5) * q, L::splat(0.0));
        L::splat(self.alpha2) * (L::splat(-5.0) * t * t * t)
    }
    #[inline(always)]
    fn laplacian_lanes<L: KernelLanes>(&self, r: L) -> L {
        let q = r * L::splat(self.inv_h);
        let one = L::splat(1.0);
        let t = q.lt_select(L::splat(2.0), one - L::splat(0.5) * q, L::splat(0.0));
        L::splat(self.alpha2 * 15.0) * t * t * (q - one)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Integrates f(r) 4 pi r^2 dr over [0, 2h] with a fine midpoint rule, in f64.
    fn radial_integral(f: impl Fn(Real) -> Real, h: Real) -> f64 {
        let n = 200_000;
        let dr = 2.0 * h as f64 / n as f64;
        (0..n)
            .map(|i| {
                let r = (i as f64 + 0.5) * dr;
                f(r as Real) as f64 * 4.0 * std::f64::consts::PI * r * r * dr
            })
            .sum()
    }

    fn check_kernel<K: Kernel>() {
        for h in [0.01, 0.37, 2.0] {
            let k = K::new(h);
            let integral = radial_integral(|r| k.w(r), h);
            assert!(
                (integral - 1.0).abs() < 1e-5,
                "integral of W = {integral} at h = {h}"
            );
            assert_eq!(k.w(2.0 * h), 0.0);
            assert_eq!(k.w(2.5 * h), 0.0);
            assert!(k.grad_over_r(0.0).is_finite());
            // grad_over_r against a central difference of W, and the Laplacian against a
            // central difference of r^2 dW/dr (lap W = r^-2 d/dr (r^2 dW/dr)).
            for i in 1..40 {
                let r = i as f64 * 0.049 * h as f64;
                let e = 1e-4 * h as f64;
                let w = |r: f64| k.w(r as Real) as f64;
                let dwdr = (w(r + e) - w(r - e)) / (2.0 * e);
                let g = k.grad_over_r(r as Real) as f64 * r;
                let scale = (k.grad_over_r(0.0) as f64 * h as f64).abs();
                assert!(
                    (g - dwdr).abs() < 2e-3 * scale,
                    "dW/dr at r = {r}: {g} vs {dwdr}"
                );
                let flux = |r: f64| r * r * k.grad_over_r(r as Real) as f64 * r;
                let lap = (flux(r + e) - flux(r - e)) / (2.0 * e) / (r * r);
                let got = k.laplacian(r as Real) as f64;
                let lscale = scale / h as f64;
                assert!(
                    (got - lap).abs() < 5e-3 * lscale,
                    "lap W at r = {r}: {got} vs {lap}"
                );
            }
        }
    }

    /// The 4-lane forms against the scalar ones, across both pieces, the support edge and
    /// r = 0: the same operations in the same order, so exactly the same values.
    fn check_lanes<K: Kernel>() {
        let k = K::new(0.37);
        for i in 0..=100 {
            let r = [
                i as Real,
                i as Real + 0.25,
                i as Real + 0.5,
                i as Real + 0.75,
            ]
            .map(|v| v * 0.0085);
            let (g, l) = (
                k.grad_over_r4(r.into()).to_array(),
                k.laplacian4(r.into()).to_array(),
            );
            for (lane, &r) in r.iter().enumerate() {
                assert_eq!(g[lane], k.grad_over_r(r), "grad at r = {r}");
                assert_eq!(l[lane], k.laplacian(r), "lap at r = {r}");
            }
        }
    }

    /// The row form against the point kernel at 200,001 distances from 0 to 2.5h (both
    /// pieces, q = 1 and the support edge among them), for three smoothing lengths: equal
    /// to a few ulps of W(0) (measured: at most 3.9e-7 W(0) for the cubic spline, whose
    /// inner piece 0.25 (2 - q)^3 - (1 - q)^3 cancels near q = 0, and 0 for Wendland, the
    /// same expression; asserted 6e-7 W(0)), and exactly 0 from 2h on.
    fn check_row_form<K: Kernel>() -> f64 {
        let mut worst = 0.0f64;
        for h in [0.01, 0.37, 2.0] {
            let k = K::new(h);
            let w0 = k.w(0.0) as f64;
            let n = 200_000;
            for i in 0..=n {
                let r = (2.5 * h as f64 * i as f64 / n as f64) as Real;
                let (row, point) = (k.w_row(r) as f64, k.w(r) as f64);
                let err = (row - point).abs() / w0;
                worst = worst.max(err);
                assert!(err < 6e-7, "h = {h}, r = {r}: row form {row} vs {point}");
                if r >= 2.0 * h {
                    assert_eq!(
                        row, 0.0,
                        "h = {h}, r = {r}: row form not 0 past the support"
                    );
                }
            }
            // The pieces' boundaries themselves, and just either side of them.
            for q in [1.0, 2.0] {
                let r = q * h;
                for r in [r, r.next_up(), r.next_down()] {
                    let err = (k.w_row(r) as f64 - k.w(r) as f64).abs() / w0;
                    assert!(err < 6e-7, "h = {h}, r = {r}: {err}");
                }
            }
        }
        worst
    }

    #[test]
    fn row_forms_match_the_point_kernels() {
        let cubic = check_row_form::<CubicSpline>();
        let wendland = check_row_form::<WendlandC2>();
        eprintln!("largest |w_row - w| / W(0): cubic {cubic:.2e}, Wendland {wendland:.2e}");
    }

    #[test]
    fn four_lane_forms_match_the_scalar_ones() {
        check_lanes::<CubicSpline>();
        check_lanes::<WendlandC2>();
    }

    #[test]
    fn cubic_spline_is_normalised_and_consistent() {
        check_kernel::<CubicSpline>();
    }

    #[test]
    fn wendland_c2_is_normalised_and_consistent() {
        check_kernel::<WendlandC2>();
    }

    #[test]
    fn cubic_spline_laplacian_changes_sign_at_h() {
        // model.md: lap W < 0 inside r = h and > 0 outside, the literal form's weakness.
        let k = CubicSpline::new(1.0);
        assert!(k.laplacian(0.9) < 0.0);
        assert!(k.laplacian(1.1) > 0.0);
    }
}
