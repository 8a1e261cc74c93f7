//! The stable explicit time step (model.md, "Stable time step", with the viscous bound
//! corrected as derived in docs/timestep.md).
//!
//! docs/timestep.md linearises one step of the discrete update (kick-drift-kick leapfrog,
//! the strain update with the lagged plastic rate, the viscoplastic stress of the new
//! strain) for one Fourier mode. With `a = k dt`, `g = lambda_nu dt` (the viscous operator's
//! eigenvalue, <= 6.8 nu / (rho0 h^2)) and `b = (omega dt)^2` (omega the mode's frequency
//! with the stiffness c^2 rho0 + mu + eta' k, eta' the viscoplastic tangent viscosity), the
//! step is stable iff `b <= (2 - a)(2 - g)` with `a < 2`, `g < 2`. The viscoplastic stress
//! is a function of the elastic strain: it enters only `b`, through c_eff, and not the
//! viscous bound (model.md counted eta_max eta1 there too, which made dt ~ h^2). The
//! separate bounds below imply the coupled condition for every `time.cfl <= 1`
//! (docs/timestep.md, "The bounds together"; `coupled_condition_holds` tests it).

use serde::{Deserialize, Serialize};

/// The viscous bound's factor: dt <= VISCOUS rho0 h^2 / nu. The Morris operator's largest
/// eigenvalue on a lattice is at most 6.81 nu / (rho0 h^2) (Wendland C2 at h = 2 dx; 5.97
/// for the cubic spline at 1.3 dx), so lambda_nu dt <= 1.36 against the limit 2, and with
/// the CFL bound at cfl = 1 and k dt = 1 binding at once the coupled ratio stays <= 0.98
/// (`coupled_condition_holds`). It was Morris et al.'s 0.125 (lambda_nu dt <= 0.85), which
/// set the divergence-free solver's step in the paper scenes (2.8 ms in sphere_drop_b;
/// without it the force bound sets most steps, mean 6.4 ms): docs/timestep.md, "The
/// viscous factor".
pub const VISCOUS: f64 = 0.2;

/// Which bound set a step's dt.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DtLimit {
    /// dt <= cfl h / (c_eff + |u|max).
    Cfl,
    /// dt <= VISCOUS rho0 h^2 / nu (docs/timestep.md; no viscoplastic term).
    Viscous,
    /// dt <= 0.25 sqrt(h / |a|max).
    Force,
    /// k dt <= 1: no overshoot past the yield surface.
    Plastic,
    /// The scene's `time.dt_max`.
    Cap,
    /// The scene's fixed `time.dt`.
    Fixed,
    /// Shortened to land exactly on the next frame time.
    Frame,
}

impl DtLimit {
    pub fn name(self) -> &'static str {
        match self {
            DtLimit::Cfl => "cfl",
            DtLimit::Viscous => "viscous",
            DtLimit::Force => "force",
            DtLimit::Plastic => "plastic",
            DtLimit::Cap => "cap",
            DtLimit::Fixed => "fixed",
            DtLimit::Frame => "frame",
        }
    }
}

/// The parts of the bounds fixed by the scene; [`StepBounds::stable`] adds the state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepBounds {
    pub h: f64,
    pub cfl: f64,
    pub c: f64,
    pub rho0: f64,
    pub nu: f64,
    pub mu: f64,
    pub k: f64,
    /// Whether the viscoplastic term is on.
    pub plastic: bool,
    /// The viscoplastic tangent viscosity's supremum eta1 sup_T max(eta, d(T eta)/dT)
    /// where it is finite (n <= 1: 11.5326 eta1 for J = 10, n = 0.5, against model.md's
    /// eta_max 11.4731; [`crate::rheology::eta_tangent_max`]). None for n > 1, where eta
    /// grows without bound: then the bound uses the state (see [`StepBounds::eta_bound`]).
    pub eta_sup: Option<f64>,
    /// The power index n (for the n > 1 tangent, n eta at large T).
    pub n: f64,
    pub cap: f64,
}

impl StepBounds {
    /// c_eff = sqrt(c^2 + (mu + eta k) / rho0) (m/s), with `eta` the viscoplastic
    /// viscosity bound in force (0 without plasticity): the fastest wave, whose stiffness
    /// holds the viscoplastic stress's, eta k per unit strain (docs/timestep.md). A solver
    /// without the equation of state (incompressible) sets `c = 0`.
    pub fn c_eff(&self, eta: f64) -> f64 {
        (self.c * self.c + (self.mu + eta * self.k) / self.rho0).sqrt()
    }

    /// The viscous bound [`VISCOUS`] rho0 h^2 / nu (s), infinite for nu = 0. The
    /// viscoplastic stress is not a viscosity on grad u and has no place here
    /// (docs/timestep.md).
    pub fn viscous(&self) -> f64 {
        if self.nu > 0.0 {
            VISCOUS * self.rho0 * self.h * self.h / self.nu
        } else {
            f64::INFINITY
        }
    }

    /// The viscoplastic tangent viscosity that enters c_eff: its supremum where it is
    /// finite; for n > 1 twice the tangent n eta of the largest eta1 eta(T) present, and at
    /// least eta1 (J + 1) = eta1 eta(0) (departure from model.md, whose bound is infinite
    /// there; the factor 2 leaves room for the rate to grow within a step).
    pub fn eta_bound(&self, eta_present: f64, eta_at_zero: f64) -> f64 {
        if !self.plastic {
            return 0.0;
        }
        self.eta_sup
            .unwrap_or_else(|| (2.0 * self.n.max(1.0) * eta_present).max(eta_at_zero))
    }

    /// The largest stable dt for the current maximum speed and acceleration and the
    /// viscoplastic viscosity bound `eta` ([`StepBounds::eta_bound`]), and which bound set it.
    pub fn stable(&self, max_speed: f64, max_accel: f64, eta: f64) -> (f64, DtLimit) {
        let force = if max_accel > 0.0 {
            0.25 * (self.h / max_accel).sqrt()
        } else {
            f64::INFINITY
        };
        let plastic = if self.plastic && self.k > 0.0 {
            1.0 / self.k
        } else {
            f64::INFINITY
        };
        let candidates = [
            (
                self.cfl * self.h / (self.c_eff(eta) + max_speed),
                DtLimit::Cfl,
            ),
            (self.viscous(), DtLimit::Viscous),
            (force, DtLimit::Force),
            (plastic, DtLimit::Plastic),
            (self.cap, DtLimit::Cap),
        ];
        candidates
            .into_iter()
            .fold((f64::INFINITY, DtLimit::Cfl), |best, c| {
                if c.0 < best.0 {
                    c
                } else {
                    best
                }
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::{CubicSpline, Kernel, WendlandC2};

    fn bounds(
        nu: f64,
        mu: f64,
        k: f64,
        plastic: bool,
        eta_sup: Option<f64>,
        cap: Option<f64>,
    ) -> StepBounds {
        StepBounds {
            h: 0.1,
            cfl: 0.25,
            c: 10.0,
            rho0: 1.0,
            nu,
            mu,
            k,
            plastic,
            eta_sup,
            n: 0.5,
            cap: cap.unwrap_or(f64::INFINITY),
        }
    }

    #[test]
    fn bounds_follow_docs_timestep_md() {
        let b = bounds(0.1, 100.0, 1.0, true, Some(11.5326), None);
        let eta = b.eta_bound(0.0, 11.0);
        assert_eq!(eta, 11.5326);
        assert!((b.c_eff(eta) - (100.0f64 + 111.5326).sqrt()).abs() < 1e-12);
        // The viscous bound holds nu alone: 0.2 rho0 h^2 / nu = 0.02 s, against
        // 0.125 rho0 h^2 / (nu + eta) = 1.07e-4 s in model.md.
        assert!((b.viscous() - 0.2 * 0.01 / 0.1).abs() < 1e-15);
        let (dt, limit) = b.stable(0.0, 9.81, eta);
        assert_eq!(limit, DtLimit::Cfl);
        assert!((dt - 0.25 * 0.1 / b.c_eff(eta)).abs() < 1e-15);
        let (dt, limit) = b.stable(1e4, 9.81, eta);
        assert_eq!(limit, DtLimit::Cfl);
        assert!((dt - 0.25 * 0.1 / (b.c_eff(eta) + 1e4)).abs() < 1e-15);
        let viscous = StepBounds { nu: 10.0, ..b };
        assert_eq!(
            viscous.stable(0.0, 9.81, eta),
            (viscous.viscous(), DtLimit::Viscous)
        );
        let plastic = StepBounds {
            k: 1e4,
            h: 1.0,
            ..b
        };
        assert_eq!(plastic.stable(0.0, 9.81, eta), (1e-4, DtLimit::Plastic));
        let inviscid = bounds(0.0, 0.0, 0.0, false, Some(11.0), Some(1e-3));
        assert_eq!(inviscid.eta_bound(5.0, 11.0), 0.0);
        assert_eq!(inviscid.viscous(), f64::INFINITY);
        assert_eq!(inviscid.stable(0.0, 0.0, 0.0), (1e-3, DtLimit::Cap));
        // n > 1: twice the tangent n eta of the present maximum, at least eta(0).
        let thickening = StepBounds {
            n: 2.0,
            ..bounds(1.0, 100.0, 1.0, true, None, None)
        };
        assert_eq!(thickening.eta_bound(2.0, 11.0), 11.0);
        assert_eq!(thickening.eta_bound(30.0, 11.0), 120.0);
    }

    /// One Fourier mode of the discrete update, iterated directly (docs/timestep.md):
    /// the volumetric strain `tr` (no plastic relaxation), the deviatoric strain `s`
    /// (relaxed by the lagged plastic rate, a = k dt), and the scaled half-step velocity `q`
    /// (g = viscous eigenvalue x dt; b_v, b_s the squared frequencies x dt^2 of the two
    /// stiffnesses). Returns the largest |state| over `steps` steps from a unit start.
    fn iterate_mode(a: f64, b_v: f64, b_s: f64, g: f64, steps: usize) -> f64 {
        let mut worst: f64 = 1.0;
        for start in [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]] {
            let [mut tr, mut s, mut q] = start;
            for _ in 0..steps {
                // Strain update with the half-step velocity and the old plastic rate k s.
                tr += q;
                s += q - a * s;
                // New acceleration from the new strain (elastic + viscoplastic + pressure)
                // and the viscous term at the half-step velocity; the two half kicks.
                q += -b_v * tr - b_s * s - g * q;
                worst = worst.max((tr * tr + s * s + q * q).sqrt());
            }
        }
        worst
    }

    #[test]
    fn the_derived_condition_separates_stable_from_unstable_modes() {
        // b_v + b_s <= (2 - a)(2 - g) is stable; a shear mode (b_v = 0) just beyond it is
        // not. Swept over a in [0, 1] (k dt <= 1), g in [0, 1.9], and the stiffness split.
        for ia in 0..=10 {
            let a = ia as f64 / 10.0;
            for ig in 0..=19 {
                let g = ig as f64 / 10.0;
                let limit = (2.0 - a) * (2.0 - g);
                for split in [0.0, 0.3, 0.7, 1.0] {
                    let b = 0.99 * limit;
                    let grown = iterate_mode(a, b * split, b * (1.0 - split), g, 4000);
                    assert!(grown < 1e3, "a {a} g {g} split {split}: grew to {grown}");
                }
                let grown = iterate_mode(a, 0.0, 1.02 * limit, g, 4000);
                assert!(grown > 1e3, "a {a} g {g}: beyond the limit but {grown}");
            }
        }
    }

    /// The separate bounds imply the coupled condition for each lattice mode: on a cubic
    /// lattice (spacing 1, volume 1 per particle) the symmetric SPH divergence of a mode
    /// exp(i kappa.x) is i kappa_D with kappa_D = sum_j sin(kappa.x_ij) grad W_ij, the
    /// corrected strain-rate gradient i kappa_D / m (m the kernel moment), and the Morris
    /// viscous operator's eigenvalue sum_j 2 |x_ij.grad W| / (r^2 + 0.01 h^2)
    /// (1 - cos kappa.x_ij). At cfl = 1 (the largest allowed), k dt = 1 and the viscous
    /// bound binding together, b(kappa) / ((2 - a)(2 - g(kappa))) must stay below 1 over
    /// the Brillouin zone.
    #[test]
    fn coupled_condition_holds() {
        fn worst<K: Kernel>(ratio: f64) -> (f64, f64, f64) {
            let h = ratio;
            let kernel = K::new(h as f32);
            let reach = (2.0 * h).ceil() as i32;
            let mut pairs = Vec::new();
            for x in -reach..=reach {
                for y in -reach..=reach {
                    for z in -reach..=reach {
                        let d = [x as f64, y as f64, z as f64];
                        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                        if r2 > 0.0 && r2 < 4.0 * h * h {
                            pairs.push((d, kernel.grad_over_r(r2.sqrt() as f32) as f64, r2));
                        }
                    }
                }
            }
            let moment: f64 = pairs.iter().map(|(d, gr, _)| -d[0] * d[0] * gr).sum();
            let (mut ratio_max, mut kd_max, mut visc_max) = (0.0f64, 0.0f64, 0.0f64);
            let steps = 24;
            for i in 0..=steps {
                for j in 0..=i {
                    for l in 0..=j {
                        let kappa =
                            [i, j, l].map(|v| std::f64::consts::PI * v as f64 / steps as f64);
                        let (mut kd, mut visc) = ([0.0f64; 3], 0.0f64);
                        for (d, gr, r2) in &pairs {
                            let phase = kappa[0] * d[0] + kappa[1] * d[1] + kappa[2] * d[2];
                            for c in 0..3 {
                                kd[c] += phase.sin() * d[c] * gr;
                            }
                            visc +=
                                2.0 * (r2 * gr).abs() / (r2 + 0.01 * h * h) * (1.0 - phase.cos());
                        }
                        let kd2 = kd[0] * kd[0] + kd[1] * kd[1] + kd[2] * kd[2];
                        // dt = cfl h / c_eff with cfl = 1: b = kd2 / m h^2 at worst; the
                        // viscous bound: g = VISCOUS h^2 visc.
                        let b = kd2 / moment * h * h;
                        let g = VISCOUS * h * h * visc;
                        ratio_max = ratio_max.max(b / ((2.0 - 1.0) * (2.0 - g)));
                        kd_max = kd_max.max(kd2.sqrt() * h);
                        visc_max = visc_max.max(visc * h * h);
                    }
                }
            }
            (ratio_max, kd_max, visc_max)
        }
        for ratio in [1.0, 1.3, 1.5, 2.0] {
            for (name, (r, kd, visc)) in [
                ("cubic spline", worst::<CubicSpline>(ratio)),
                ("Wendland C2", worst::<WendlandC2>(ratio)),
            ] {
                // docs/timestep.md's table: kappa_D h <= 1.16, lambda h^2 <= 6.82; the
                // coupled ratio (0.98 at most, Wendland C2 at h = 2 dx) below the stability
                // limit 1 at cfl = 1.
                assert!(
                    kd < 1.17 && visc < 6.9,
                    "{name} h = {ratio} dx: {kd} {visc}"
                );
                assert!(
                    r < 1.0,
                    "{name} h = {ratio} dx: coupled ratio {r} at cfl = 1"
                );
            }
        }
    }
}
