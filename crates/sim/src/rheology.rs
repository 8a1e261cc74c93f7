//! The paper's constitutive terms, per particle, with no SPH sums (paper eqs. 10-13;
//! model.md "Equations").

use crate::tensor::Sym3;
use crate::Real;

/// Defines the viscosity function for one float type (the hot path's and f64).
macro_rules! define_eta {
    ($(#[$doc:meta])* $name:ident, $t:ty) => {
        $(#[$doc])*
        #[inline]
        pub fn $name(t: $t, j: $t, n: $t) -> $t {
            let j1 = j + 1.0;
            if t <= 0.0 {
                return j1;
            }
            let x = j1 * t;
            let bracket = if x < 1e-8 { j1 * (1.0 - 0.5 * x) } else { -(-x).exp_m1() / t };
            bracket * (1.0 + t.powf(n))
        }
    };
}

define_eta!(
    /// The de Souza Mendes et al. (2007) dimensionless viscosity function of paper eq. 13,
    /// eta(T) = (1 - exp(-(J+1) T)) (T^(n-1) + 1/T), evaluated as model.md prescribes:
    /// `(-expm1(-(J+1) T) / T) (1 + T^n)`, the bracket replaced by its series
    /// `(J+1)(1 - (J+1) T / 2)` where `(J+1) T < 1e-8`, and `J+1` for `T <= 0`. The naive form
    /// is NaN at T = 0 and loses all precision below T ~ 1e-9 in f32.
    eta,
    Real
);

define_eta!(
    /// `eta` in f64, for the time-step bound and tests.
    eta_f64,
    f64
);

/// The maximum of eta(T) over T >= 0, which the stable time step needs (model.md: 11.4731
/// at T ~ 0.00721 for J = 10, n = 0.5; for n >= 1 the maximum can be at large T, so the
/// search spans 1e-12..1e6 and is bounded by eta at the ends).
pub(crate) fn eta_max(j: f64, n: f64) -> f64 {
    // Log-spaced scan, then golden-section refinement around the best sample.
    let (lo, hi, samples) = (-12.0f64, 6.0f64, 1801);
    let at = |s: f64| eta_f64(10f64.powf(s), j, n);
    let step = (hi - lo) / (samples - 1) as f64;
    let best =
        (0..samples)
            .map(|i| lo + i as f64 * step)
            .fold(lo, |b, s| if at(s) > at(b) { s } else { b });
    let (mut a, mut b) = ((best - step).max(lo), (best + step).min(hi));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..100 {
        let (c, d) = (b - g * (b - a), a + g * (b - a));
        if at(c) > at(d) {
            b = d;
        } else {
            a = c;
        }
    }
    at(0.5 * (a + b)).max(eta_f64(0.0, j, n))
}

/// The supremum over T >= 0 of the viscoplastic tangent viscosity, max(eta, d(T eta)/dT),
/// for n <= 1 (docs/timestep.md: the stiffness that a perturbation of a flowing state
/// feels is the tangent of the stress T eta(T), not the secant eta; 11.5326 for J = 10,
/// n = 0.5, against eta_max 11.4731). d(T eta)/dT is taken by central differences in f64
/// on the same log-spaced scan as `eta_max`, refined by golden section.
pub fn eta_tangent_max(j: f64, n: f64) -> f64 {
    let f = |t: f64| t * eta_f64(t, j, n);
    let tangent = |s: f64| {
        let t = 10f64.powf(s);
        let dt = 1e-6 * t;
        (f(t + dt) - f(t - dt)) / (2.0 * dt)
    };
    let (lo, hi, samples) = (-12.0f64, 6.0f64, 1801);
    let step = (hi - lo) / (samples - 1) as f64;
    let best = (0..samples).map(|i| lo + i as f64 * step).fold(lo, |b, s| {
        if tangent(s) > tangent(b) {
            s
        } else {
            b
        }
    });
    let (mut a, mut b) = ((best - step).max(lo), (best + step).min(hi));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..100 {
        let (c, d) = (b - g * (b - a), a + g * (b - a));
        if tangent(c) > tangent(d) {
            b = d;
        } else {
            a = c;
        }
    }
    tangent(0.5 * (a + b)).max(eta_max(j, n))
}

/// The plastic strain rate of paper eq. 11 (von Mises yield on the deviatoric *elastic*
/// strain, model.md's reading of eq. 10): `k eps'/|eps'| max(|eps'| - D, 0)`, zero where
/// `|eps'| = 0`.
#[inline]
pub fn plastic_rate(eps_e: &Sym3, k: Real, d: Real) -> Sym3 {
    let dev = eps_e.deviator();
    let norm = dev.norm();
    let excess = norm - d;
    if excess > 0.0 && norm > 0.0 {
        dev * (k * excess / norm)
    } else {
        Sym3::ZERO
    }
}

/// The viscoplastic viscosity `eta1 eta(T / rate1)` of a plastic strain rate, with
/// `T = sqrt(2 tr(epsP_rate^2))` (paper eq. 13; model.md's dimensional form, eta1 = rate1 = 1
/// reproducing the paper).
#[inline]
pub fn viscoplastic_viscosity(
    plastic_rate: &Sym3,
    j: Real,
    n: Real,
    eta1: Real,
    rate1: Real,
) -> Real {
    let t = (2.0 * plastic_rate.double_dot_self()).sqrt();
    eta1 * eta(t / rate1, j, n)
}

/// The viscoplastic stress of paper eq. 13 ("plastic strain" epsP there):
/// `eta1 eta(T / rate1) epsP_rate`.
#[inline]
#[cfg(test)]
fn viscoplastic_stress(plastic_rate: &Sym3, j: Real, n: Real, eta1: Real, rate1: Real) -> Sym3 {
    *plastic_rate * viscoplastic_viscosity(plastic_rate, j, n, eta1, rate1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eta_matches_model_md_reference_values() {
        // model.md, J = 10, n = 0.5.
        let refs = [
            (0.0, 11.0),
            (0.01, 11.45824512),
            (0.1, 8.780936031),
            (1.0, 1.999966597),
            (10.0, 0.416227766),
            (100.0, 0.11),
        ];
        for (t, want) in refs {
            let got32 = eta(t as f32, 10.0, 0.5) as f64;
            let got64 = eta_f64(t, 10.0, 0.5);
            assert!(
                (got32 - want).abs() <= 1e-6 * want,
                "f32 eta({t}) = {got32}, want {want}"
            );
            assert!(
                (got64 - want).abs() <= 1e-8 * want,
                "f64 eta({t}) = {got64}, want {want}"
            );
        }
    }

    #[test]
    fn eta_is_finite_and_continuous_near_zero_in_f32() {
        for t in [0.0f32, 1e-30, 1e-20, 1e-12, 1e-9, 1e-8, 1e-6] {
            let v = eta(t, 10.0, 0.5);
            assert!(v.is_finite(), "eta({t}) = {v}");
            // Near 0 eta -> J + 1 = 11 (plus the T^n term).
            let exact = eta_f64(t as f64, 10.0, 0.5);
            assert!(
                (v as f64 - exact).abs() < 1e-5 * exact,
                "eta({t}) = {v}, f64 {exact}"
            );
        }
        assert_eq!(eta(1e-30, 10.0, 0.5), 11.0);
    }

    #[test]
    fn eta_max_matches_model_md() {
        let m = eta_max(10.0, 0.5);
        assert!((m - 11.4731).abs() < 1e-4, "eta_max = {m}");
        // Brute force over a fine grid never exceeds it.
        let brute = (1..200_000)
            .map(|i| eta_f64(i as f64 * 1e-7, 10.0, 0.5))
            .fold(0.0, f64::max);
        assert!(brute <= m + 1e-9 && brute > m - 1e-6);
    }

    #[test]
    fn eta_tangent_max_matches_brute_force() {
        // Independent: the slope of T eta(T) between neighbouring points of a fine grid.
        for (j, n) in [(10.0, 0.5), (0.0, 0.5), (10.0, 1.0), (1e3, 0.1)] {
            let m = eta_tangent_max(j, n);
            let f = |t: f64| t * eta_f64(t, j, n);
            let brute = (0..400_000)
                .map(|i| {
                    let t = 1e-9 * 1.0001f64.powi(i);
                    (f(t * 1.00001) - f(t)) / (t * 1e-5)
                })
                .filter(|v| v.is_finite())
                .fold(0.0, f64::max);
            assert!(
                (m - brute).abs() < 1e-3 * brute && m >= eta_max(j, n),
                "J {j} n {n}: {m} against {brute}"
            );
        }
        assert!((eta_tangent_max(10.0, 0.5) - 11.5326).abs() < 1e-3);
    }

    #[test]
    fn plastic_rate_is_zero_below_yield_and_deviatoric_above() {
        let e = Sym3 {
            xx: 0.01,
            yy: -0.005,
            zz: 0.02,
            xy: 0.003,
            xz: 0.0,
            yz: -0.002,
        };
        assert_eq!(plastic_rate(&e, 1.0, 1.0), Sym3::ZERO);
        assert_eq!(plastic_rate(&Sym3::diagonal(0.3), 1.0, 0.0), Sym3::ZERO);
        let r = plastic_rate(&e, 2.0, 0.01);
        let dev = e.deviator();
        assert!(r.trace().abs() < 1e-7);
        let want = 2.0 * (dev.norm() - 0.01);
        assert!((r.norm() - want).abs() < 1e-6 * want.abs().max(1e-3));
    }

    /// Steady simple shear at rate gamma, with the strain update alone (no SPH sums):
    /// the shear stress must settle at mu D/sqrt(2) + (nu + mu/(2k)) gamma
    /// + (1/2)(1 - exp(-(J+1) gamma))(1 + gamma^n) (issue 5; model.md "Predictions").
    #[test]
    fn steady_simple_shear_stress_matches_the_closed_form() {
        let (mu, k, d, nu, j, n) = (100.0f64, 0.5f64, 0.05f64, 1.0f64, 10.0f64, 0.5f64);
        for gamma in [0.01f64, 1.0, 100.0] {
            // Strain rate of u_x = gamma y: e_xy = gamma / 2. Integrate epsE with
            // explicit Euler at k dt = 0.01 until it is steady.
            let rate = Sym3 {
                xy: (0.5 * gamma) as f32,
                ..Sym3::ZERO
            };
            let dt = 0.01 / k;
            let mut eps = Sym3::ZERO;
            let mut prate = Sym3::ZERO;
            for _ in 0..20_000 {
                eps += (rate - prate) * dt as f32;
                prate = plastic_rate(&eps, k as f32, d as f32);
            }
            let visco = viscoplastic_stress(&prate, j as f32, n as f32, 1.0, 1.0);
            let stress = mu * eps.xy as f64 + nu * gamma + visco.xy as f64;
            let want = mu * d / 2f64.sqrt()
                + (nu + mu / (2.0 * k)) * gamma
                + 0.5 * (1.0 - (-(j + 1.0) * gamma).exp()) * (1.0 + gamma.powf(n));
            assert!(
                ((stress - want) / want).abs() < 1e-4,
                "gamma {gamma}: stress {stress}, want {want}"
            );
        }
    }
}
