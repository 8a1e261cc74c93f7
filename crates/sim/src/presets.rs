//! Built-in configurations for benchmarks and tests that must not read files. The sphere
//! drop mirrors `scenes/sphere_drop_b.toml`; a test checks they agree.

use crate::config::*;
use crate::shapes::Body;
use crate::simulation::InitialState;

/// The sphere drop of `scenes/sphere_drop_b.toml`, with elastic modulus `mu` (Pa),
/// plastic rate `k` (1/s) and particle-count multiplier `resolution`.
pub fn sphere_drop(mu: f64, k: f64, resolution: f64) -> (SimConfig, InitialState) {
    let cfg = SimConfig {
        material: Material {
            nu: 1.0,
            mu,
            k,
            yield_strain: 0.05,
            ..Default::default()
        },
        particles: Discretisation {
            resolution,
            ..Default::default()
        },
        ..Default::default()
    };
    let body = Body::Sphere {
        center: [0.0, 2.0, 0.0],
        radius: 1.0,
        velocity: [0.0; 3],
    };
    let dx = cfg.particles.effective_spacing();
    let positions = body.sample_with(dx, None, cfg.particles.sampling);
    let initial = InitialState {
        velocities: vec![Default::default(); positions.len()],
        positions,
        ..Default::default()
    };
    (cfg, initial)
}
