//! The conforming sample's least pair spacing and mass (`ooze_sim::sampling`), checked by
//! brute force over all pairs on frame 0 of the sphere drop's ball and the bunny: no pair
//! nearer than the guaranteed `MIN_GAP dx`, and N dx^3 within half a particle of the body's
//! volume (4/3 pi R^3; the input mesh's enclosed volume, scaled as in the scene).

mod common;

use ooze_io::ParticleFrame;
use ooze_sim::Sampling;

/// The least pair distance of `f` in spacings, and the pairs nearer than `below` dx.
fn nearest_pairs(f: &ParticleFrame, dx: f64, below: f64) -> (f64, usize) {
    let p: Vec<[f64; 3]> = f.positions.iter().map(|v| v.map(f64::from)).collect();
    let mut nn = f64::INFINITY;
    let mut close = 0;
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let d = (0..3)
                .map(|a| (p[i][a] - p[j][a]).powi(2))
                .sum::<f64>()
                .sqrt()
                / dx;
            nn = nn.min(d);
            close += usize::from(d < below);
        }
    }
    (nn, close)
}

#[test]
fn conforming_samples_keep_pairs_apart_and_their_mass() {
    let gap = Sampling::MIN_GAP;
    let dx = common::BALL_DX;
    let f = common::ball_with(Sampling::Conforming);
    let (nn, close) = nearest_pairs(&f, dx, 0.7);
    let v = 4.0 / 3.0 * std::f64::consts::PI;
    let dn = f.len() as f64 - v / dx.powi(3);
    eprintln!(
        "ball: N {} (V / dx^3 {:+.2}), nearest {nn:.4} dx, {close} pairs < 0.7 dx",
        f.len(),
        dn
    );
    // Measured 0.7005 dx: the shell R - dx/2 against the interior kept 1.2 dx deep.
    assert!(nn >= gap.max(0.69), "ball: nearest pair {nn} dx");
    assert!(dn.abs() <= 0.5, "ball: N - V / dx^3 = {dn}");

    let dx = common::BUNNY_DX;
    let (f, reference) = common::bunny_with(Sampling::Conforming);
    let (nn, close) = nearest_pairs(&f, dx, 0.7);
    let dn = f.len() as f64 - reference.signed_volume() / dx.powi(3);
    eprintln!(
        "bunny: N {} (V / dx^3 {:+.2}), nearest {nn:.4} dx, {close} pairs < 0.7 dx",
        f.len(),
        dn
    );
    // Measured 0.5002 dx (272 pairs under 0.7 dx, in the ears and other thin parts).
    assert!(nn >= gap, "bunny: nearest pair {nn} dx");
    assert!(dn.abs() <= 0.5, "bunny: N - V / dx^3 = {dn}");
}
