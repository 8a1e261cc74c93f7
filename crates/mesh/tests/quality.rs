//! Surface quality of frame 0 of the paper's scenes, meshed with the default settings
//! (anisotropic kernels, iso 0.47, 10 Laplacian smoothing iterations), against analytic references:
//! the sphere drop's ball (scenes/sphere_drop_b.toml) against a sphere and its particles'
//! volume N dx^3, the bunny (scenes/bunny_b.toml) against the input mesh scaled as in the
//! scene. Frame 0 is the simulator's own initial lattice (`ooze_sim::Body::sample`), with
//! the masses rho0 dx^3 and densities rho0 it writes. Bands are about 1.5x the measured values
//! (docs/mesh.md, "Anisotropic kernels and smoothing"); the isotropic figures are quoted for
//! comparison only.

use ooze_mesh::{compare, mesh_frame, MeshSettings};

mod common;

#[test]
fn sphere_drop_frame_zero_is_round_and_keeps_its_volume() {
    let dx = common::BALL_DX;
    let f = common::ball();
    assert_eq!(f.len(), 2601);
    let mesh = mesh_frame(&f, &MeshSettings::default()).unwrap();
    let t = mesh.topology();
    assert!(t.is_closed_manifold(), "{t:?}");
    assert_eq!((t.euler, t.components), (2, 1));
    // Radius of each vertex about the volume centroid, against the sphere of the particles'
    // volume (R_eq = 0.9956 m).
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
        "sphere: std {:.3}% worst {:.3}% volume {:+.3}%",
        100.0 * std,
        100.0 * worst,
        100.0 * dv
    );
    // Measured: std 0.82%, worst 2.01%, volume +0.42% (isotropic, unsmoothed, at the old
    // iso 0.5: 0.86%, 2.31%, -2.36%). The targets (0.2%, 0.6%) are not met; see
    // docs/mesh.md. The volume band is 1.5x the measured, inside the 1%.
    assert!(std < 0.0125, "radial std {std}");
    assert!(worst < 0.030, "worst radial deviation {worst}");
    assert!(dv.abs() < 0.0065, "volume {dv} against N dx^3");
}

#[test]
fn bunny_frame_zero_follows_the_input_mesh() {
    let (f, reference) = common::bunny();
    let mesh = mesh_frame(&f, &MeshSettings::default()).unwrap();
    assert!(mesh.topology().is_closed_manifold());
    let cmp = compare(&reference, &mesh).unwrap();
    eprintln!(
        "bunny: hausdorff {:.3} mean {:.4} / {:.4} volume {:+.2}%",
        cmp.hausdorff,
        cmp.mean_a_to_b,
        cmp.mean_b_to_a,
        100.0 * cmp.volume_relative_difference
    );
    // Measured: Hausdorff 0.110 m, mean distance 0.0123 m (input -> mesh) / 0.0095 m
    // (mesh -> input), volume -0.69% (isotropic, unsmoothed, at the old iso 0.5: 0.341 m,
    // 0.0190 / 0.0114 m, -4.52%). Mean distance not halved: see docs/mesh.md. The volume
    // band is 1.5x the measured, inside the 1.5%.
    assert!(cmp.hausdorff < 0.165, "{cmp:?}");
    assert!(
        cmp.mean_a_to_b < 0.0185 && cmp.mean_b_to_a < 0.0143,
        "{cmp:?}"
    );
    assert!(cmp.volume_relative_difference.abs() < 0.0105, "{cmp:?}");
}

/// Frame 0 sampled by the boundary-conforming sampler (`particles.sampling = "conforming"`,
/// `ooze_sim::sampling`), meshed with the default settings. Measured (docs/mesh.md,
/// "Conforming samples"): ball std 0.085%, worst 0.441%, volume -1.39% against N dx^3;
/// bunny Hausdorff 0.089 m, mean distance 0.0093 / 0.0061 m, volume -1.61% (with the least
/// spacing of 0.5 dx, which shortens the ears: 0.059 m, 0.0086 / 0.0061 m, -1.56% without
/// it). Bands 1.5x. At iso 0.44, the conforming sample's level, every frame-0 target of
/// issue 14 but the bunny's mesh -> input distance is met (docs/mesh.md).
#[test]
fn conforming_samples_mesh_round_and_close_to_the_input() {
    let dx = common::BALL_DX;
    let f = common::ball_with(ooze_sim::Sampling::Conforming);
    let mesh = mesh_frame(&f, &MeshSettings::default()).unwrap();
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
        "conforming sphere: std {:.3}% worst {:.3}% volume {:+.3}%",
        100.0 * std,
        100.0 * worst,
        100.0 * dv
    );
    assert!(std < 0.0013, "radial std {std}");
    assert!(worst < 0.0066, "worst radial deviation {worst}");
    assert!(dv.abs() < 0.021, "volume {dv} against N dx^3");

    let (f, reference) = common::bunny_with(ooze_sim::Sampling::Conforming);
    let mesh = mesh_frame(&f, &MeshSettings::default()).unwrap();
    assert!(mesh.topology().is_closed_manifold());
    let cmp = compare(&reference, &mesh).unwrap();
    eprintln!(
        "conforming bunny: hausdorff {:.3} mean {:.4} / {:.4} volume {:+.2}%",
        cmp.hausdorff,
        cmp.mean_a_to_b,
        cmp.mean_b_to_a,
        100.0 * cmp.volume_relative_difference
    );
    assert!(cmp.hausdorff < 0.134, "{cmp:?}");
    assert!(
        cmp.mean_a_to_b < 0.014 && cmp.mean_b_to_a < 0.0092,
        "{cmp:?}"
    );
    assert!(cmp.volume_relative_difference.abs() < 0.0242, "{cmp:?}");
}
