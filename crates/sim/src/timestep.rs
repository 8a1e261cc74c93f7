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

/// The state-independent parts of the bounds, computed once per scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepBounds {
    pub h: f64,
    pub cfl: f64,
    /// c_eff = sqrt(c^2 + (mu + eta_max k eta1) / rho0) (m/s).
    pub c_eff: f64,
    /// The viscous bound (s), infinite without viscosity or plasticity.
    pub viscous: f64,
    /// 1/k (s), infinite without plasticity.
    pub plastic: f64,
    pub cap: f64,
}

impl StepBounds {
    /// The bounds for the given constants. `eta_max` enters only where plasticity is on.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        h: f64,
        cfl: f64,
        c: f64,
        rho0: f64,
        nu: f64,
        mu: f64,
        k: f64,
        eta_max_eta1: f64,
        plastic: bool,
        cap: Option<f64>,
    ) -> Self {
        let vp = if plastic { eta_max_eta1 } else { 0.0 };
        let stiff = mu + vp * k;
        let visc = nu + vp;
        StepBounds {
            h,
            cfl,
            c_eff: (c * c + stiff / rho0).sqrt(),
            viscous: if visc > 0.0 {
                0.125 * rho0 * h * h / visc
            } else {
                f64::INFINITY
            },
            plastic: if plastic && k > 0.0 {
                1.0 / k
            } else {
                f64::INFINITY
            },
            cap: cap.unwrap_or(f64::INFINITY),
        }
    }

    /// The largest stable dt for the current maximum speed and acceleration, and which
    /// bound set it.
    pub fn stable(&self, max_speed: f64, max_accel: f64) -> (f64, DtLimit) {
        let force = if max_accel > 0.0 {
            0.25 * (self.h / max_accel).sqrt()
        } else {
            f64::INFINITY
        };
        let candidates = [
            (self.cfl * self.h / (self.c_eff + max_speed), DtLimit::Cfl),
            (self.viscous, DtLimit::Viscous),
            (force, DtLimit::Force),
            (self.plastic, DtLimit::Plastic),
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

    #[test]
    fn bounds_follow_model_md() {
        let b = StepBounds::new(0.1, 0.25, 10.0, 1.0, 1.0, 100.0, 1.0, 11.4731, true, None);
        assert!((b.c_eff - (100.0f64 + 111.4731).sqrt()).abs() < 1e-12);
        assert!((b.viscous - 0.125 * 0.01 / 12.4731).abs() < 1e-15);
        let (dt, limit) = b.stable(0.0, 9.81);
        assert_eq!(limit, DtLimit::Viscous);
        assert_eq!(dt, b.viscous);
        let (dt, limit) = b.stable(1e4, 9.81);
        assert_eq!(limit, DtLimit::Cfl);
        assert!((dt - 0.25 * 0.1 / (b.c_eff + 1e4)).abs() < 1e-15);
        let inviscid =
            StepBounds::new(0.1, 0.25, 10.0, 1.0, 0.0, 0.0, 0.0, 11.0, false, Some(1e-3));
        assert_eq!(inviscid.viscous, f64::INFINITY);
        assert_eq!(inviscid.stable(0.0, 0.0), (1e-3, DtLimit::Cap));
    }
}
