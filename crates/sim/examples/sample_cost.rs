//! The sphere drop's ball sampled at a resolution, to time the samplers:
//! `cargo run --release -p ooze-sim --example sample_cost -- [RESOLUTION] [lattice|conforming]`
//! (defaults 100, conforming; run under `/usr/bin/time` for the CPU time).

use ooze_sim::{sphere_drop, Body, Sampling};
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let res: f64 = args
        .next()
        .map_or(100.0, |a| a.parse().expect("resolution"));
    let sampling = match args.next().as_deref() {
        Some("lattice") => Sampling::Lattice,
        _ => Sampling::Conforming,
    };
    let (cfg, _) = sphere_drop(100.0, 1.0, 1.0);
    let mut particles = cfg.particles.clone();
    particles.resolution = res;
    let dx = particles.effective_spacing();
    let body = Body::Sphere {
        center: [0.0, 2.0, 0.0],
        radius: 1.0,
        velocity: [0.0; 3],
    };
    let t = Instant::now();
    let x = body.sample_with(dx, None, sampling);
    println!(
        "{sampling:?} at resolution {res}: {} particles, {:.2} s wall",
        x.len(),
        t.elapsed().as_secs_f64()
    );
}
