//! The channel of the wall tests (Poiseuille and Couette start-up between wall particles)
//! and its analytic references, shared by walls.rs and dfsph.rs.

use glam::DVec3;
use ooze_sim::Body;
use ooze_sim::{Domain, SimConfig};
use ooze_sim::{InitialState, Simulation};
use std::f64::consts::PI;

/// Lattice points of the box `min..max` at spacing `dx`.
pub fn lattice(min: [f64; 3], max: [f64; 3], dx: f64) -> Vec<DVec3> {
    Body::sample(
        &Body::Box {
            min,
            max,
            velocity: [0.0; 3],
        },
        dx,
        None,
    )
}

/// Flow between two walls, y in [0, L] with L = 1 m, periodic along x and z: 20 particles
/// across, three wall layers (more than the kernel support 2h = 2.6 dx) on each side.
/// Body force `force` along x; the top wall moves at `top_speed` along x. rho0 = 1, nu = 1,
/// so one diffusion time L^2 / nu is 1 s.
pub fn channel(mut cfg: SimConfig, force: f64, top_speed: f64) -> Simulation {
    let (l, dx) = (1.0, 1.0 / 20.0);
    let side = 8.0 * dx; // 3 cells of 2h along each periodic axis
    let layers = 3.0 * dx;
    cfg.particles.spacing = dx;
    cfg.domain = Domain {
        min: [0.0, -layers - dx, 0.0],
        max: [side, l + layers + dx, side],
        gravity: [force, 0.0, 0.0],
        floor: false,
        friction: 0.0,
        face_planes: false,
        periodic: [true, false, true],
    };
    let positions = lattice([0.0; 3], [side, l, side], dx);
    let bottom = lattice([0.0, -layers, 0.0], [side, 0.0, side], dx);
    let top = lattice([0.0, l, 0.0], [side, l + layers, side], dx);
    let wall_velocities = std::iter::repeat_n(DVec3::ZERO, bottom.len())
        .chain(std::iter::repeat_n(DVec3::X * top_speed, top.len()))
        .collect();
    let initial = InitialState {
        velocities: vec![DVec3::ZERO; positions.len()],
        positions,
        wall_positions: [bottom, top].concat(),
        wall_velocities,
        ..Default::default()
    };
    Simulation::new(cfg, initial).unwrap()
}

/// Relative L2 error of the fluid's u_x against `exact(y)`, and the largest |u_y|, |u_z|.
pub fn l2_error(sim: &Simulation, exact: impl Fn(f64) -> f64) -> (f64, f64) {
    let s = sim.snapshot();
    let (mut num, mut den, mut cross) = (0.0, 0.0, 0.0f64);
    for (x, u) in s.positions.iter().zip(&s.velocities) {
        let want = exact(x[1] as f64);
        num += (u[0] as f64 - want).powi(2);
        den += want * want;
        cross = cross.max(u[1].abs().max(u[2].abs()) as f64);
    }
    ((num / den).sqrt(), cross)
}

/// Poiseuille start-up (Morris, Fox & Zhu 1997, eq. 21): from rest under a body force F,
/// u(y, t) = F/(2 nu) y (L - y) - sum_n 4 F L^2 / (nu pi^3 (2n+1)^3) sin((2n+1) pi y / L)
/// exp(-(2n+1)^2 pi^2 nu t / L^2).
pub fn poiseuille(force: f64, y: f64, t: f64) -> f64 {
    let steady = 0.5 * force * y * (1.0 - y);
    let transient: f64 = (0..200)
        .map(|n| {
            let m = (2 * n + 1) as f64;
            4.0 * force / (PI.powi(3) * m.powi(3))
                * (m * PI * y).sin()
                * (-(m * PI).powi(2) * t).exp()
        })
        .sum();
    steady - transient
}

/// Couette start-up, the top wall moving at U from t = 0:
/// u(y, t) = U y / L + sum_n 2 U (-1)^n / (n pi) sin(n pi y / L) exp(-n^2 pi^2 nu t / L^2).
pub fn couette(speed: f64, y: f64, t: f64) -> f64 {
    let transient: f64 = (1..2000)
        .map(|n| {
            let n = n as f64;
            let sign = if (n as u64).is_multiple_of(2) {
                1.0
            } else {
                -1.0
            };
            2.0 * speed * sign / (n * PI) * (n * PI * y).sin() * (-(n * PI).powi(2) * t).exp()
        })
        .sum();
    speed * y + transient
}
