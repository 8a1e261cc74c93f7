//! Helpers shared by the simulator's integration tests.
#![allow(dead_code)]

pub mod channel;

use glam::DVec3;
use ooze_sim::{Discretisation, Domain, Material, SimConfig, TimeSettings};
use ooze_sim::{InitialState, Simulation};

/// A gravity-free scene at spacing 0.1 m in a 10 m box, rho0 = 1, c = 20, with these
/// elastic modulus, plastic rate and viscosity.
pub fn config(mu: f64, k: f64, nu: f64) -> SimConfig {
    SimConfig {
        material: Material {
            sound_speed: 20.0,
            nu,
            mu,
            k,
            ..Default::default()
        },
        particles: Discretisation {
            spacing: 0.1,
            ..Default::default()
        },
        domain: Domain {
            min: [-5.0; 3],
            max: [5.0; 3],
            gravity: [0.0; 3],
            floor: false,
            friction: 0.0,
            ..Default::default()
        },
        time: TimeSettings {
            end: 1.0,
            fps: 10.0,
            ..Default::default()
        },
        solver: Default::default(),
    }
}

/// A simulation of `cfg` from these positions and velocities.
pub fn start(cfg: SimConfig, positions: Vec<DVec3>, velocities: Vec<DVec3>) -> Simulation {
    Simulation::new(
        cfg,
        InitialState {
            positions,
            velocities,
            ..Default::default()
        },
    )
    .unwrap()
}

/// Runs `sim` in 0.02 s chunks until its kinetic energy is below 1e-5 of its peak (after
/// at least 1 s), at most to 4 s; returns the time reached and the final kinetic energy
/// over the peak.
pub fn settle(sim: &mut Simulation) -> (f64, f64) {
    let (mut peak, mut kinetic) = (0.0f64, 0.0);
    let mut t = 0.0;
    while t < 4.0 {
        t += 0.02;
        sim.advance_to(t, |_| {}).unwrap();
        kinetic = sim.stats().kinetic;
        peak = peak.max(kinetic);
        if t > 1.0 && kinetic < 1e-5 * peak {
            break;
        }
    }
    (t, kinetic / peak)
}
