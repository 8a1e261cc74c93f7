//! Per-frame statistics, reduced in f64 in a fixed order.

use crate::particles::Particles;
use serde::{Deserialize, Serialize};

/// Energies and extents of one state.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameStats {
    /// Simulated time (s); filled in by the caller that knows it.
    pub time: f64,
    /// Kinetic energy sum 1/2 m |u|^2 (J).
    pub kinetic: f64,
    /// Gravitational potential energy -sum m g . x (J), zero at the origin.
    pub potential: f64,
    /// Maximum speed (m/s).
    pub max_speed: f64,
    /// max |rho - rho0| / rho0.
    pub density_error_max: f64,
    /// mean |rho - rho0| / rho0.
    pub density_error_mean: f64,
    /// Mean Frobenius norm of the elastic strain (0 without elasticity).
    pub strain_mean: f64,
    /// Linear momentum sum m u (kg m/s).
    pub momentum: [f64; 3],
    /// Angular momentum about the origin, sum m x cross u (kg m^2/s). The stress and
    /// viscosity pair forms conserve it only approximately (model.md).
    #[serde(default)]
    pub angular_momentum: [f64; 3],
    /// Bounding box of the particles (m).
    pub bbox_min: [f64; 3],
    pub bbox_max: [f64; 3],
}

impl FrameStats {
    /// Statistics of the particles with `id < fluid` (the fluid; wall particles follow).
    pub fn compute(
        p: &Particles,
        fluid: u32,
        rho0: f64,
        gravity: [f64; 3],
        elastic: bool,
    ) -> FrameStats {
        let mut s = FrameStats {
            bbox_min: [f64::INFINITY; 3],
            bbox_max: [f64::NEG_INFINITY; 3],
            ..Default::default()
        };
        let n = fluid as usize;
        for i in (0..p.len()).filter(|&i| p.id[i] < fluid) {
            let m = p.mass[i] as f64;
            let x = p.x[i].to_array().map(|c| c as f64);
            let u = p.u[i].to_array().map(|c| c as f64);
            let u2 = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
            s.kinetic += 0.5 * m * u2;
            s.potential -= m * (gravity[0] * x[0] + gravity[1] * x[1] + gravity[2] * x[2]);
            s.max_speed = s.max_speed.max(u2.sqrt());
            let err = ((p.rho[i] as f64 - rho0) / rho0).abs();
            s.density_error_max = s.density_error_max.max(err);
            s.density_error_mean += err;
            if elastic {
                s.strain_mean += p.eps_e[i].norm() as f64;
            }
            let l = [
                x[1] * u[2] - x[2] * u[1],
                x[2] * u[0] - x[0] * u[2],
                x[0] * u[1] - x[1] * u[0],
            ];
            for a in 0..3 {
                s.momentum[a] += m * u[a];
                s.angular_momentum[a] += m * l[a];
                s.bbox_min[a] = s.bbox_min[a].min(x[a]);
                s.bbox_max[a] = s.bbox_max[a].max(x[a]);
            }
        }
        if n > 0 {
            s.density_error_mean /= n as f64;
            s.strain_mean /= n as f64;
        }
        s
    }
}
