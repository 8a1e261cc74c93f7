//! Helpers shared by the simulator's integration tests.
#![allow(dead_code)]

pub mod channel;

use glam::DVec3;
use ooze_sim::config::*;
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
