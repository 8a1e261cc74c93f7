//! Wall particles (`ooze_sim::walls`) against analytic flows (issue 5): Poiseuille and
//! Couette start-up between walls, and a hydrostatic column in a box.

use glam::DVec3;
use ooze_sim::{Domain, SimConfig};
use ooze_sim::{InitialState, Simulation};

mod common;
use common::channel::{channel, couette, l2_error, lattice, poiseuille};
use common::{config, settle};

/// The channel's material: rho0 = 1, nu = 1 (one diffusion time is 1 s), sound speed `c`.
fn config_c(c: f64) -> SimConfig {
    let mut cfg = config(0.0, 0.0, 1.0);
    cfg.material.sound_speed = c;
    cfg
}

/// Issue 5: L2 velocity error at 20 particles across, at 0.2, 0.5, 1 and 5 diffusion times,
/// with no-slip wall particles: measured at most 1.69%, asserted under 2.5% (1.5x, issue 15).
#[test]
fn poiseuille_start_up_matches_the_series_solution() {
    // F = 8 gives a steady centre-line speed F L^2 / (8 nu) = 1 m/s: Re = 1, Mach 0.05.
    let force = 8.0;
    let mut sim = channel(config_c(20.0), force, 0.0);
    let mut worst: f64 = 0.0;
    for t in [0.2, 0.5, 1.0, 5.0] {
        sim.advance_to(t, |_| {}).unwrap();
        let (err, cross) = l2_error(&sim, |y| poiseuille(force, y, t));
        eprintln!(
            "poiseuille t = {t} L^2/nu: L2 error {:.2}%, max cross-flow {cross:.2e} m/s",
            100.0 * err
        );
        assert!(err < 0.025, "t = {t}: L2 error {:.2}%", 100.0 * err);
        worst = worst.max(err);
    }
    eprintln!("poiseuille: worst L2 error {:.2}%", 100.0 * worst);
}

/// A moving wall: the top wall slides at U = 1 m/s from t = 0 and drags the fluid. L2 error
/// measured at most 0.58% (at 0.1 diffusion times), asserted under 0.9% (1.5x, issue 15).
#[test]
fn couette_start_up_follows_the_moving_wall() {
    let speed = 1.0;
    let mut sim = channel(config_c(20.0), 0.0, speed);
    for t in [0.1, 0.3, 1.0] {
        sim.advance_to(t, |_| {}).unwrap();
        let (err, cross) = l2_error(&sim, |y| couette(speed, y, t));
        eprintln!(
            "couette t = {t} L^2/nu: L2 error {:.2}%, max cross-flow {cross:.2e} m/s",
            100.0 * err
        );
        assert!(err < 0.009, "t = {t}: L2 error {:.2}%", 100.0 * err);
    }
}

/// Issue 5: a water column at rest in a box of wall particles (bottom and the x faces;
/// periodic along z), released from uniform density: once the acoustic transient has
/// died, p = c^2 (rho - rho0) against depth matches rho0 g depth within 3% below the top
/// two layers, and the kinetic energy is below 1e-4 of its peak.
#[test]
fn hydrostatic_column_settles_to_rho0_g_depth() {
    let (dx, g) = (0.05, 9.81);
    let (width, height, depth) = (10.0 * dx, 20.0 * dx, 8.0 * dx);
    let layers = 3.0 * dx;
    // Mach sqrt(2 g H) / c ~ 0.2 at the most; rho varies by g H / c^2 = 2.5%. The viscosity
    // damps the column's acoustic modes (period 4 H / c = 0.2 s): nu = 0.5 h c equalises
    // the viscous and the CFL step bounds, the fewest steps to settle.
    let c = 20.0;
    let mut cfg = config(0.0, 0.0, 0.5 * 1.3 * dx * c);
    cfg.material.sound_speed = c;
    cfg.particles.spacing = dx;
    cfg.domain = Domain {
        min: [-layers - dx, -layers - dx, 0.0],
        max: [width + layers + dx, height + 0.5, depth],
        gravity: [0.0, -g, 0.0],
        floor: false,
        friction: 0.0,
        face_planes: false,
        periodic: [false, false, true],
    };
    let positions = lattice([0.0; 3], [width, height, depth], dx);
    let top = height + 4.0 * dx;
    let walls = [
        lattice([-layers, -layers, 0.0], [width + layers, 0.0, depth], dx),
        lattice([-layers, 0.0, 0.0], [0.0, top, depth], dx),
        lattice([width, 0.0, 0.0], [width + layers, top, depth], dx),
    ]
    .concat();
    let initial = InitialState {
        velocities: vec![DVec3::ZERO; positions.len()],
        positions,
        wall_positions: walls,
        ..Default::default()
    };
    let mut sim = Simulation::new(cfg, initial).unwrap();
    let (t, kinetic) = settle(&mut sim);
    eprintln!(
        "hydrostatic: t = {t:.2} s, {} steps, kinetic energy {:.2e} of its peak",
        sim.steps(),
        kinetic
    );
    assert!(kinetic < 1e-4, "kinetic energy {kinetic:e} of its peak");
    // Depth below the free surface: the top layer's mean height plus half a spacing.
    let s = sim.snapshot();
    let highest = s
        .positions
        .iter()
        .map(|x| x[1] as f64)
        .fold(f64::MIN, f64::max);
    let top: Vec<f64> = s
        .positions
        .iter()
        .map(|x| x[1] as f64)
        .filter(|&y| y > highest - 0.5 * dx)
        .collect();
    let surface = top.iter().sum::<f64>() / top.len() as f64 + 0.5 * dx;
    // Per layer below the surface: (sum of errors, largest |error|, count).
    let mut layers = vec![(0.0f64, 0.0f64, 0usize); 24];
    for (x, &rho) in s.positions.iter().zip(&s.densities) {
        let d = surface - x[1] as f64;
        let layer = ((d / dx).floor().max(0.0) as usize).min(layers.len() - 1);
        let err = c * c * (rho as f64 - 1.0) / (g * d) - 1.0;
        let l = &mut layers[layer];
        (l.0, l.1, l.2) = (l.0 + err, l.1.max(err.abs()), l.2 + 1);
    }
    let (mut profile, mut deep) = (0.0f64, 0.0f64);
    for (k, &(sum, max, n)) in layers.iter().enumerate().filter(|(_, l)| l.2 > 0) {
        let mean = sum / n as f64;
        eprintln!(
            "hydrostatic: layer {:2} (depth {:.3} m): mean error {:+.2}%, largest {:.2}%, {n} particles",
            k + 1,
            (k as f64 + 0.5) * dx,
            100.0 * mean,
            100.0 * max
        );
        if k >= 2 {
            profile = profile.max(mean.abs());
        }
        if k >= 5 {
            deep = deep.max(max);
        }
    }
    // The pressure profile (each layer's mean) below the top two layers, and every single
    // particle below the top five (the corners where the free surface meets a wall are
    // noisier for a few layers).
    assert!(
        profile < 0.03,
        "layer-mean pressure error {:.2}%",
        100.0 * profile
    );
    assert!(
        deep < 0.03,
        "a particle below layer 5 is {:.2}% off",
        100.0 * deep
    );
}
