//! Built-in configurations for benchmarks and tests that must not read files. The sphere
//! drop mirrors `scenes/sphere_drop_b.toml`; a test checks they agree.

use crate::config::*;
use crate::kernel::KernelKind;
use crate::shapes::{self, Body};
use crate::simulation::InitialState;

/// The sphere drop of `scenes/sphere_drop_b.toml`, with elastic modulus `mu` (Pa),
/// plastic rate `k` (1/s) and particle-count multiplier `resolution`.
pub fn sphere_drop(mu: f64, k: f64, resolution: f64) -> (SimConfig, InitialState) {
    let cfg = SimConfig {
        material: Material {
            rho0: 1.0,
            sound_speed: 100.0,
            nu: 1.0,
            mu,
            k,
            yield_strain: 0.05,
            jump_number: 10.0,
            power_index: 0.5,
            eta1: 1.0,
            rate1: 1.0,
            viscosity_form: ViscosityForm::Morris,
        },
        particles: Discretisation {
            spacing: 0.1167,
            smoothing_ratio: 1.3,
            kernel: KernelKind::CubicSpline,
            resolution,
        },
        domain: Domain {
            min: [-4.0, 0.0, -4.0],
            max: [4.0, 4.0, 4.0],
            gravity: [0.0, -9.81, 0.0],
            floor: true,
            friction: 0.5,
            walls: false,
            periodic: [false; 3],
        },
        time: TimeSettings {
            end: 4.0,
            fps: 30.0,
            cfl: 0.25,
            dt_max: None,
            dt: None,
            on_unstable_dt: UnstableDt::Error,
        },
        solver: Default::default(),
    };
    let body = Body::Sphere {
        center: [0.0, 2.0, 0.0],
        radius: 1.0,
        velocity: [0.0; 3],
    };
    let positions = shapes::sample(&body, cfg.particles.effective_spacing(), None);
    let initial = InitialState {
        velocities: vec![Default::default(); positions.len()],
        positions,
        ..Default::default()
    };
    (cfg, initial)
}
