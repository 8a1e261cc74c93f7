//! Helpers shared by the simulator's integration tests.
#![allow(dead_code)]

pub mod channel;

use glam::DVec3;
use ooze_sim::config::*;
use ooze_sim::{InitialState, KernelKind, Simulation};

/// A gravity-free scene at spacing 0.1 m in a 10 m box, rho0 = 1, c = 20, with these
/// elastic modulus, plastic rate and viscosity.
pub fn config(mu: f64, k: f64, nu: f64) -> SimConfig {
    SimConfig {
        material: Material {
            rho0: 1.0,
            sound_speed: 20.0,
            nu,
            mu,
            k,
            yield_strain: 0.0,
            jump_number: 10.0,
            power_index: 0.5,
            eta1: 1.0,
            rate1: 1.0,
            viscosity_form: ViscosityForm::Morris,
        },
        particles: Discretisation {
            spacing: 0.1,
            smoothing_ratio: 1.3,
            kernel: KernelKind::CubicSpline,
            resolution: 1.0,
        },
        domain: Domain {
            min: [-5.0; 3],
            max: [5.0; 3],
            gravity: [0.0; 3],
            floor: false,
            friction: 0.0,
            walls: false,
            periodic: [false; 3],
        },
        time: TimeSettings {
            end: 1.0,
            fps: 10.0,
            cfl: 0.25,
            dt_max: None,
            dt: None,
            on_unstable_dt: UnstableDt::Error,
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
