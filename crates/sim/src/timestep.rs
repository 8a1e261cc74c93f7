//! The stable explicit time step (model.md, "Stable time step").

use serde::{Deserialize, Serialize};

/// Which bound set a step's dt.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DtLimit {
    /// dt <= cfl h / (c_eff + |u|max).
    Cfl,
    /// dt <= 0.125 rho0 h^2 / (nu + eta_max eta1).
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
    /// sup over T of eta1 eta(T), where it is finite (n <= 1; model.md: 11.4731 eta1 for
    /// J = 10, n = 0.5). None for n > 1, where eta grows without bound: then the bound uses
    /// the largest eta1 eta(T) present in the state (see [`StepBounds::stable`]).
    pub eta_sup: Option<f64>,
    pub cap: f64,
}

impl StepBounds {
    /// c_eff = sqrt(c^2 + (mu + eta k) / rho0) (m/s), with `eta` the viscoplastic
    /// viscosity bound in force (0 without plasticity).
    pub fn c_eff(&self, eta: f64) -> f64 {
        (self.c * self.c + (self.mu + eta * self.k) / self.rho0).sqrt()
    }

    /// The viscous bound 0.125 rho0 h^2 / (nu + eta) (s), infinite with neither.
    pub fn viscous(&self, eta: f64) -> f64 {
        let v = self.nu + eta;
        if v > 0.0 {
            0.125 * self.rho0 * self.h * self.h / v
        } else {
            f64::INFINITY
        }
    }

    /// The viscoplastic viscosity that enters the bounds: model.md's eta_max eta1 where
    /// it is finite; for n > 1 twice the largest eta1 eta(T) of the current state, and at
    /// least eta1 (J + 1) = eta1 eta(0) (departure from model.md, whose bound is infinite
    /// there; the factor 2 leaves room for the rate to grow within a step).
    pub fn eta_bound(&self, eta_present: f64, eta_at_zero: f64) -> f64 {
        if !self.plastic {
            return 0.0;
        }
        self.eta_sup
            .unwrap_or_else(|| (2.0 * eta_present).max(eta_at_zero))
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
            (self.viscous(eta), DtLimit::Viscous),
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
            cap: cap.unwrap_or(f64::INFINITY),
        }
    }

    #[test]
    fn bounds_follow_model_md() {
        let b = bounds(1.0, 100.0, 1.0, true, Some(11.4731), None);
        let eta = b.eta_bound(0.0, 11.0);
        assert_eq!(eta, 11.4731);
        assert!((b.c_eff(eta) - (100.0f64 + 111.4731).sqrt()).abs() < 1e-12);
        assert!((b.viscous(eta) - 0.125 * 0.01 / 12.4731).abs() < 1e-15);
        let (dt, limit) = b.stable(0.0, 9.81, eta);
        assert_eq!(limit, DtLimit::Viscous);
        assert_eq!(dt, b.viscous(eta));
        let (dt, limit) = b.stable(1e4, 9.81, eta);
        assert_eq!(limit, DtLimit::Cfl);
        assert!((dt - 0.25 * 0.1 / (b.c_eff(eta) + 1e4)).abs() < 1e-15);
        let inviscid = bounds(0.0, 0.0, 0.0, false, Some(11.0), Some(1e-3));
        assert_eq!(inviscid.eta_bound(5.0, 11.0), 0.0);
        assert_eq!(inviscid.viscous(0.0), f64::INFINITY);
        assert_eq!(inviscid.stable(0.0, 0.0, 0.0), (1e-3, DtLimit::Cap));
        // n > 1: twice the present maximum, at least eta(0).
        let thickening = bounds(1.0, 100.0, 1.0, true, None, None);
        assert_eq!(thickening.eta_bound(3.0, 11.0), 11.0);
        assert_eq!(thickening.eta_bound(30.0, 11.0), 60.0);
    }
}
