//! Surface quality of frame 0 of the paper's scenes with the defaults (the conforming
//! sample, `ooze_sim::Sampling`; anisotropic kernels, iso 0.44, 3 Laplacian smoothing
//! iterations), against analytic references: the sphere drop's ball
//! (scenes/sphere_drop_b.toml) against a sphere and its particles' volume N dx^3, the bunny
//! (scenes/bunny_b.toml) against the input mesh scaled as in the scene, with the masses
//! rho0 dx^3 and densities rho0 the simulator writes. Bands are about 1.5x the measured
//! values, or issue 14's target where that is tighter (docs/mesh.md, "Conforming
//! samples"); the lattice sample (the paper's) is checked at its own iso level 0.47.

use ooze_io::ParticleFrame;
use ooze_mesh::{compare, mesh_frame, Comparison, MeshSettings};
use ooze_sim::Sampling;

mod common;

/// The ball's meshed surface: radial std and worst deviation about the volume centroid
/// over R_eq (the sphere of the particles' volume N dx^3), and the enclosed volume against
/// N dx^3.
fn ball_figures(f: &ParticleFrame, s: &MeshSettings) -> (f64, f64, f64) {
    let dx = common::BALL_DX;
    let mesh = mesh_frame(f, s).unwrap();
    let t = mesh.topology();
    assert!(t.is_closed_manifold(), "{t:?}");
    assert_eq!((t.euler, t.components), (2, 1));
    let c = mesh.centroid().unwrap();
    let vp = f.len() as f64 * dx.powi(3);
    let r_eq = (3.0 * vp / (4.0 * std::f64::consts::PI)).cbrt();
    let r: Vec<f64> = mesh
        .vertices
        .iter()
        .map(|v| {
            (0..3)
                .map(|a| (v[a] as f64 - c[a]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .collect();
    let mean = r.iter().sum::<f64>() / r.len() as f64;
    let std = (r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / r.len() as f64).sqrt() / r_eq;
    let worst = r.iter().map(|x| (x - mean).abs()).fold(0.0, f64::max) / r_eq;
    let dv = (mesh.signed_volume() - vp) / vp;
    eprintln!(
        "sphere ({} particles): std {:.3}% worst {:.3}% volume {:+.3}%",
        f.len(),
        100.0 * std,
        100.0 * worst,
        100.0 * dv
    );
    (std, worst, dv)
}

/// The bunny's meshed surface against the input mesh.
fn bunny_figures(sampling: Sampling, s: &MeshSettings) -> Comparison {
    let (f, reference) = common::bunny_with(sampling);
    let mesh = mesh_frame(&f, s).unwrap();
    assert!(mesh.topology().is_closed_manifold());
    let cmp = compare(&reference, &mesh).unwrap();
    eprintln!(
        "bunny ({} particles): hausdorff {:.3} mean {:.4} / {:.4} volume {:+.2}%",
        f.len(),
        cmp.hausdorff,
        cmp.mean_a_to_b,
        cmp.mean_b_to_a,
        100.0 * cmp.volume_relative_difference
    );
    cmp
}

/// Issue 14's frame-0 targets with the defaults. Measured: ball std 0.077%, worst 0.306%,
/// volume -0.66% against N dx^3 (targets 0.2%, 0.6%, 1%); bunny mean distance 0.0058 m
/// (input -> mesh) and 0.0036 m (mesh -> input) against the isotropic lattice's 0.0190 /
/// 0.0114 m at iso 0.5 (halved: 0.0095 / 0.0057, both met), Hausdorff 0.067 m, volume
/// -0.64% (target 1.5%). Bands 1.5x the measured, the volume's the target's 1%.
#[test]
fn defaults_meet_the_frame_zero_targets() {
    let s = MeshSettings::default();
    let (std, worst, dv) = ball_figures(&common::ball(), &s);
    assert!(std < 0.0012, "radial std {std}");
    assert!(worst < 0.0046, "worst radial deviation {worst}");
    assert!(dv.abs() < 0.01, "volume {dv} against N dx^3");

    let cmp = bunny_figures(Sampling::default(), &s);
    assert!(cmp.hausdorff < 0.105, "{cmp:?}");
    assert!(cmp.mean_a_to_b < 0.0089, "{cmp:?}");
    assert!(cmp.mean_b_to_a < 0.0054, "{cmp:?}");
    assert!(cmp.volume_relative_difference.abs() < 0.010, "{cmp:?}");
}

/// The lattice sample (`particles.sampling = "lattice"`) at its iso level 0.47, defaults
/// otherwise. Measured: ball std 1.03%, worst 2.47%, volume +0.42% (with 10 smoothing
/// iterations, the default before the conforming sample: 0.82%, 2.01%; isotropic,
/// unsmoothed, at the old iso 0.5: 0.86%, 2.31%, -2.36%); bunny Hausdorff 0.091 m, mean
/// distance 0.0115 / 0.0100 m, volume -0.69% (isotropic, unsmoothed, iso 0.5: 0.341 m,
/// 0.0190 / 0.0114 m, -4.52%). The lumps are the lattice's (docs/mesh.md). Bands 1.5x.
#[test]
fn lattice_frame_zero_at_its_iso_level() {
    let s = MeshSettings {
        iso: 0.47,
        ..MeshSettings::default()
    };
    let f = common::ball_with(Sampling::Lattice);
    assert_eq!(f.len(), 2601);
    let (std, worst, dv) = ball_figures(&f, &s);
    assert!(std < 0.0155, "radial std {std}");
    assert!(worst < 0.037, "worst radial deviation {worst}");
    assert!(dv.abs() < 0.0065, "volume {dv} against N dx^3");

    let cmp = bunny_figures(Sampling::Lattice, &s);
    assert!(cmp.hausdorff < 0.137, "{cmp:?}");
    assert!(
        cmp.mean_a_to_b < 0.0173 && cmp.mean_b_to_a < 0.0150,
        "{cmp:?}"
    );
    assert!(cmp.volume_relative_difference.abs() < 0.0105, "{cmp:?}");
}
