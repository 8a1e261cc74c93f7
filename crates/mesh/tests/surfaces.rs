//! Scenario tests: particle sets with known shapes, meshed end to end by `mesh_frame`.

use ooze_io::{FrameMeta, ParticleFrame};
use ooze_mesh::{mesh_frame, KernelShape, MeshSettings, SmoothingKind};
use ooze_sim::kernel::KernelKind;

const DX: f32 = 0.1;
const RHO0: f32 = 1000.0;

fn frame(positions: Vec<[f32; 3]>, kernel: KernelKind) -> ParticleFrame {
    let meta = FrameMeta {
        frame: 7,
        time: 0.0,
        kernel,
        h: 1.3 * DX,
        spacing: DX,
        rho0: RHO0,
    };
    ParticleFrame::at_rest(meta, positions, RHO0 * DX * DX * DX, RHO0)
}

/// Lattice points within `radius` of `centre`, each moved by up to `jitter * DX` per axis
/// (deterministic pseudo-random).
fn ball(centre: [f32; 3], radius: f32, jitter: f32, seed: u64) -> Vec<[f32; 3]> {
    let mut s = seed;
    let mut rnd = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    };
    let n = (radius / DX).ceil() as i32;
    let mut out = Vec::new();
    for i in -n..=n {
        for j in -n..=n {
            for k in -n..=n {
                let p = [i as f32 * DX, j as f32 * DX, k as f32 * DX];
                if (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() <= radius {
                    out.push([0, 1, 2].map(|a| centre[a] + p[a] + jitter * DX * rnd()));
                }
            }
        }
    }
    out
}

/// Every combination of kernel shape and smoothing the property tests run: isotropic and
/// anisotropic, each unsmoothed, with the default Laplacian smoothing and with Taubin's.
fn combinations() -> Vec<(String, MeshSettings)> {
    let mut out = Vec::new();
    for kernel in [KernelShape::Isotropic, KernelShape::Anisotropic] {
        for (iterations, smoothing) in [
            (0, SmoothingKind::Laplacian),
            (ooze_mesh::DEFAULT_SMOOTHING, SmoothingKind::Laplacian),
            (ooze_mesh::DEFAULT_SMOOTHING, SmoothingKind::Taubin),
        ] {
            let s = MeshSettings {
                kernel,
                smoothing_iterations: iterations,
                smoothing,
                ..Default::default()
            };
            out.push((format!("{kernel} {smoothing:?} x{iterations}"), s));
        }
    }
    out
}

#[test]
fn jittered_ball_is_closed_outward_and_keeps_its_volume() {
    let mut failures = Vec::new();
    for kernel in [KernelKind::CubicSpline, KernelKind::WendlandC2] {
        for (name, settings) in combinations() {
            let kernel_name = format!("{kernel:?} {name}");
            let centre = [0.37, -1.21, 2.05];
            let f = frame(ball(centre, 1.0, 0.1, 3), kernel);
            let mesh = mesh_frame(&f, &settings).unwrap();
            let t = mesh.topology();
            assert!(t.is_closed_manifold(), "{kernel_name}: {t:?}");
            assert_eq!((t.euler, t.components), (2, 1), "{kernel_name}: {t:?}");
            // The particles' volume: sum m / rho.
            let particles = f.len() as f64 * (DX as f64).powi(3);
            let v = mesh.signed_volume();
            eprintln!(
                "{kernel_name}: {} particles, {} triangles, volume / particles' volume = {:.4}",
                f.len(),
                t.triangles,
                v / particles
            );
            assert!(
                v > 0.0 && (v - particles).abs() < 0.02 * particles,
                "{kernel_name}: volume {v} vs particles {particles}"
            );
            // Normals point away from the centre and agree with the winding.
            let faces = mesh.face_normals();
            let mut dots = vec![0.0f32; mesh.vertices.len()];
            for (tri, n) in mesh.triangles.iter().zip(&faces) {
                for &i in tri {
                    let m = mesh.normals[i as usize];
                    dots[i as usize] += m[0] * n[0] + m[1] * n[1] + m[2] * n[2];
                }
            }
            let mut worst = 1.0f32;
            for (i, (v, n)) in mesh.vertices.iter().zip(&mesh.normals).enumerate() {
                let d = [v[0] - centre[0], v[1] - centre[1], v[2] - centre[2]];
                let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                worst = worst.min((d[0] * n[0] + d[1] * n[1] + d[2] * n[2]) / r);
                assert!(
                    dots[i] > 0.0,
                    "{kernel_name}: vertex normal against its faces at {v:?}"
                );
            }
            eprintln!("{kernel_name}: smallest cosine of normal and radius {worst:.3}");
            // Measured smallest cosines (iso 0.44, 3 smoothing iterations): isotropic 0.92 to
            // 0.97; anisotropic with the default Laplacian smoothing 0.71 (cubic) / 0.68
            // (Wendland; with 10 iterations at iso 0.47: 0.88 / 0.90); anisotropic
            // unsmoothed or with Taubin's filter, which keeps the small dents of the
            // flattened kernels, 0.48 to 0.61.
            let smoothed = format!("Laplacian x{}", ooze_mesh::DEFAULT_SMOOTHING);
            let bound = if name.starts_with("anisotropic") && !name.contains(&smoothed) {
                0.27
            } else {
                0.5
            };
            if worst <= bound {
                failures.push(format!("{kernel_name}: a normal {worst} off the radius"));
            }
            // The surface is a sphere of the particles' radius, up to the lattice's roughness.
            let r_eq = (3.0 * particles / (4.0 * std::f64::consts::PI)).cbrt();
            for v in &mesh.vertices {
                let r = ((v[0] - centre[0]).powi(2)
                    + (v[1] - centre[1]).powi(2)
                    + (v[2] - centre[2]).powi(2))
                .sqrt() as f64;
                assert!(
                    (r - r_eq).abs() < 0.6 * DX as f64,
                    "{kernel_name}: vertex at radius {r}, sphere {r_eq}"
                );
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn two_balls_far_apart_are_two_closed_components() {
    let mut p = ball([0.0; 3], 0.5, 0.1, 1);
    p.extend(ball([3.0, 0.0, 0.0], 0.4, 0.1, 2));
    let f = frame(p, KernelKind::CubicSpline);
    for (name, settings) in combinations() {
        let mesh = mesh_frame(&f, &settings).unwrap();
        let t = mesh.topology();
        assert!(t.is_closed_manifold(), "{name}: {t:?}");
        assert_eq!((t.components, t.euler), (2, 4), "{name}: {t:?}");
    }
}

#[test]
fn empty_frame_gives_an_empty_mesh() {
    let mesh = mesh_frame(
        &frame(vec![], KernelKind::CubicSpline),
        &MeshSettings::default(),
    )
    .unwrap();
    assert!(mesh.is_empty() && mesh.vertices.is_empty());
}

#[test]
fn one_particle_is_one_small_closed_blob() {
    // A lone particle's colour field peaks at W(0) dx^3 = 1/(pi 1.3^3) = 0.145, so it needs a
    // lower iso level to show at all; at the default it vanishes.
    let f = frame(vec![[0.05, 0.02, -0.3]], KernelKind::CubicSpline);
    let iso = MeshSettings {
        kernel: KernelShape::Isotropic,
        smoothing_iterations: 0,
        ..Default::default()
    };
    assert!(mesh_frame(&f, &iso).unwrap().is_empty());
    let settings = MeshSettings {
        iso: 0.05,
        cell_size: 0.25,
        ..iso
    };
    let mesh = mesh_frame(&f, &settings).unwrap();
    let t = mesh.topology();
    assert!(t.is_closed_manifold(), "{t:?}");
    assert_eq!((t.components, t.euler), (1, 2), "{t:?}");
    // Radius where W(r) dx^3 = 0.05, solved on the cubic spline's outer branch:
    // 0.25 (2 - q)^3 / (pi 1.3^3) = 0.05  =>  q = 2 - (0.2 pi 1.3^3)^(1/3).
    let q = 2.0 - (0.2 * std::f64::consts::PI * 1.3f64.powi(3)).cbrt();
    let r = q * 1.3 * DX as f64;
    let v = mesh.signed_volume();
    let want = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    assert!(
        (v - want).abs() < 0.05 * want,
        "volume {v} vs sphere {want}"
    );
}

#[test]
fn bad_frames_are_errors() {
    let mut f = frame(vec![[0.0; 3]], KernelKind::CubicSpline);
    f.densities[0] = 0.0;
    let e = mesh_frame(&f, &MeshSettings::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("frame 7") && e.contains("particle 0") && e.contains("density 0"),
        "{e}"
    );
    let f = frame(vec![[0.0; 3]], KernelKind::CubicSpline);
    let e = mesh_frame(
        &f,
        &MeshSettings {
            cell_size: -1.0,
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("mesh.cell_size = -1"), "{e}");
}

/// A subnormal density (fuzzing: 5.8e-39) makes a volume m / rho whose colour field
/// overflows f32; it is refused by name for every kernel and smoothing, not meshed into a
/// panic. The next particles' volumes are ordinary.
#[test]
fn a_volume_whose_field_overflows_f32_is_refused() {
    let mut f = frame(ball([0.0; 3], 0.3, 0.0, 1), KernelKind::CubicSpline);
    f.densities[3] = 5.8e-39;
    for (name, settings) in combinations() {
        let e = mesh_frame(&f, &settings).unwrap_err().to_string();
        assert!(
            e.contains("frame 7") && e.contains("particle 3") && e.contains("overflow f32"),
            "{name}: {e}"
        );
    }
    f.densities[3] = RHO0;
    assert!(mesh_frame(&f, &MeshSettings::default()).is_ok());
}

#[test]
fn result_does_not_depend_on_the_thread_count() {
    let f = frame(ball([0.0; 3], 0.6, 0.2, 9), KernelKind::WendlandC2);
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap();
    for (name, settings) in combinations() {
        let a = one.install(|| mesh_frame(&f, &settings).unwrap());
        let b = two.install(|| mesh_frame(&f, &settings).unwrap());
        assert!(a == b, "{name}: the mesh depends on the thread count");
    }
}

#[test]
fn skipping_deep_blocks_leaves_the_mesh_unchanged() {
    // A ball big enough to have deep blocks, at a cell small enough to use them.
    let f = frame(
        ball([0.1, 0.0, -0.2], 1.2, 0.15, 5),
        KernelKind::CubicSpline,
    );
    let settings = MeshSettings {
        cell_size: 0.25,
        kernel: KernelShape::Isotropic,
        smoothing_iterations: 0,
        ..Default::default()
    };
    let volumes = ooze_mesh::particle_volumes(&f).unwrap();
    let input = ooze_mesh::FieldInput {
        positions: &f.positions,
        volumes: &volumes,
        kernel: f.meta.kernel,
        h: f.meta.h,
        cell: settings.cell_size * DX,
    };
    let exact = ooze_mesh::sample_field(&input).unwrap();
    let skipping =
        ooze_mesh::sample_field_deep(&input, Some(settings.iso + ooze_mesh::DEEP_MARGIN)).unwrap();
    let deep = skipping.blocks.iter().filter(|b| b.is_deep()).count();
    assert!(deep > 0, "no deep blocks: the test checks nothing");
    assert!(skipping.bytes() < exact.bytes());
    let a = ooze_mesh::marching_cubes(&exact, settings.iso);
    let b = ooze_mesh::marching_cubes(&skipping, settings.iso);
    assert!(a == b, "deep blocks changed the isotropic mesh");
    assert!(b == mesh_frame(&f, &settings).unwrap());
    // The same for the anisotropic field.
    let k = ooze_mesh::anisotropic_kernels(&f.positions, f.meta.h, DX, &Default::default());
    let centred = ooze_mesh::FieldInput {
        positions: &k.centres,
        ..input
    };
    let exact = ooze_mesh::sample_field_anisotropic(&centred, &k.ellipsoids, None).unwrap();
    let deep_threshold = Some(settings.iso + ooze_mesh::DEEP_MARGIN_ANISOTROPIC);
    let skipping =
        ooze_mesh::sample_field_anisotropic(&centred, &k.ellipsoids, deep_threshold).unwrap();
    assert!(skipping.blocks.iter().any(|b| b.is_deep()));
    let a = ooze_mesh::marching_cubes(&exact, settings.iso);
    let b = ooze_mesh::marching_cubes(&skipping, settings.iso);
    assert!(a == b, "deep blocks changed the anisotropic mesh");
    let aniso = MeshSettings {
        kernel: KernelShape::Anisotropic,
        ..settings
    };
    // mesh_frame takes the anisotropic mesh's normals from its faces: compare the geometry.
    let m = mesh_frame(&f, &aniso).unwrap();
    assert!(b.vertices == m.vertices && b.triangles == m.triangles);
}
