//! The start of the sphere drop (scenes/sphere_drop_b.toml's ball, mu = 100, k = 1) from
//! the lattice and from the conforming sample (`particles.sampling`), with the weakly
//! compressible and the divergence-free solver: in free fall every particle's velocity is
//! g t (the reference), so any spread of the velocities about their mean is a pressure
//! (or stress) kick from the sample's unevenness.
//!
//! Measured (docs/model.md, "Initial condition"): the weakly compressible solver starts
//! from the continuity density rho0 and keeps every velocity equal to the mean (to the
//! f32 output: spread 0) from either sample. The divergence-free solver reads the
//! summation density (conforming ball: 0.32% mean, 1.24% max error deeper than 2h, an
//! under-density since the sampler's density pass; the lattice's 0.27% is uniform) but
//! signs its density solve against each particle's own starting summation density, so the
//! sample's unevenness gives no kick either: the spread is the f32 rounding of the
//! translated sums, 1.3e-5 to 2.7e-5 m/s (lattice) and 1.5e-5 to 2.3e-5 m/s (conforming)
//! over 0.02-0.4 s. (Before the per-particle rest density the conforming sample's kick was
//! 7.9e-4 m/s at 0.02 s, and before the sampler's density pass, 1.5e-2 m/s.) Bands 1.5x.

use glam::DVec3;
use ooze_sim::{sphere_drop, Body, PressureSolver, Sampling, Simulation};

/// The largest |u_i - mean u| (m/s) and the mean speed at each of `times` (s), and the
/// starting summation-density error of the particles deeper than 2h (mean, max), for
/// `sampling` and `solver`.
fn kick(sampling: Sampling, solver: PressureSolver, times: &[f64]) -> (Vec<(f64, f64)>, f64, f64) {
    let (mut cfg, mut initial) = sphere_drop(100.0, 1.0, 1.0);
    cfg.solver.pressure = solver;
    let body = Body::Sphere {
        center: [0.0, 2.0, 0.0],
        radius: 1.0,
        velocity: [0.0; 3],
    };
    let dx = cfg.particles.effective_spacing();
    initial.positions = body.sample_with(dx, None, sampling);
    initial.velocities = vec![DVec3::ZERO; initial.positions.len()];
    let rho = summation_error(&initial.positions, dx, 1.3 * dx);
    let mut sim = Simulation::new(cfg, initial).unwrap();
    let spreads = times
        .iter()
        .map(|&t| {
            sim.advance_to(t, |_| ()).unwrap();
            spread(&sim)
        })
        .collect();
    (spreads, rho.0, rho.1)
}

/// The largest |u_i - mean u| (m/s) and the mean speed.
fn spread(sim: &Simulation) -> (f64, f64) {
    let s = sim.snapshot();
    let n = s.velocities.len() as f64;
    let mean = s
        .velocities
        .iter()
        .fold(DVec3::ZERO, |a, v| a + DVec3::from(v.map(f64::from)))
        / n;
    let spread = s
        .velocities
        .iter()
        .map(|v| (DVec3::from(v.map(f64::from)) - mean).length())
        .fold(0.0, f64::max);
    (spread, mean.length())
}

/// The summation density error |sum_j dx^3 W_ij - 1| of the particles deeper than 2h
/// below the ball's surface (mean, max), brute force, cubic spline.
fn summation_error(x: &[DVec3], dx: f64, h: f64) -> (f64, f64) {
    let c = DVec3::new(0.0, 2.0, 0.0);
    let sigma = 1.0 / (std::f64::consts::PI * h.powi(3));
    let w = |d: f64| {
        let q = d / h;
        sigma
            * if q < 1.0 {
                1.0 - 1.5 * q * q + 0.75 * q.powi(3)
            } else if q < 2.0 {
                0.25 * (2.0 - q).powi(3)
            } else {
                0.0
            }
    };
    let errs: Vec<f64> = x
        .iter()
        .filter(|p| 1.0 - (**p - c).length() > 2.0 * h)
        .map(|p| {
            (x.iter()
                .map(|q| dx.powi(3) * w((*p - *q).length()))
                .sum::<f64>()
                - 1.0)
                .abs()
        })
        .collect();
    let mean = errs.iter().sum::<f64>() / errs.len() as f64;
    (mean, errs.iter().copied().fold(0.0, f64::max))
}

#[test]
fn conforming_start_gives_no_pressure_kick() {
    let times = [0.02, 0.05, 0.1, 0.2, 0.4];
    for solver in [
        PressureSolver::WeaklyCompressible,
        PressureSolver::DivergenceFree,
    ] {
        for sampling in [Sampling::Lattice, Sampling::Conforming] {
            let (spreads, mean, max) = kick(sampling, solver, &times);
            eprintln!(
                "{solver:?} {sampling:?}: summation density error deeper than 2h mean {:.3}% max {:.3}%",
                100.0 * mean,
                100.0 * max
            );
            for (t, (spread, speed)) in times.iter().zip(&spreads) {
                eprintln!(
                    "  t = {t} s: mean speed {speed:.5} m/s (g t = {:.5}), largest |u - mean| {spread:.3e} m/s",
                    9.81 * t
                );
                assert!(
                    (speed - 9.81 * t).abs() < 1e-4,
                    "{solver:?} {sampling:?}: {speed}"
                );
            }
            let (first, last) = (spreads[0].0, spreads[times.len() - 1].0);
            if solver == PressureSolver::DivergenceFree {
                // DFSPH's density solve is signed against each particle's own initial
                // summation density (dfsph.rs): in free fall it answers the f32 rounding of
                // the summation density of the translated sample, lattice or conforming
                // alike. Measured: largest |u - mean| 1.3e-5 to 2.7e-5 m/s (lattice) and
                // 1.5e-5 to 2.3e-5 m/s (conforming) over 0.02-0.4 s (3.9 m/s mean speed).
                assert!(
                    first < 4e-5 && last < 4e-5,
                    "{solver:?} {sampling:?}: {spreads:?}"
                );
            } else {
                assert!(
                    first < 1e-6 && last < 1e-6,
                    "{solver:?} {sampling:?}: {spreads:?}"
                );
            }
        }
    }
}
