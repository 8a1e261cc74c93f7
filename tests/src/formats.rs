//! Issue 13: the files other tools read (VTU, PVD, VTP, OBJ), checked by those tools'
//! own readers (Python `vtk`, meshio, trimesh; scripts/check_vtk.py); `ooze mesh` on
//! particle files of other tools against splashsurf 0.14.1; `ooze render --color`.
//!
//! A checker that is missing fails the test under CI (CI=true) and skips it, with a
//! message, elsewhere.

use crate::util::{root, temp_dir};
use ooze_pipeline::MeshRequest as MeshArgs;
use ooze_pipeline::NoProgress;
use ooze_pipeline::{run, RunSettings};

fn mesh_run(
    dir: &std::path::Path,
    settings: &MeshSettings,
    frames: Option<std::ops::RangeInclusive<u32>>,
    _quiet: bool,
) -> anyhow::Result<ooze_pipeline::MeshSummary> {
    ooze_pipeline::mesh_run(dir, settings, frames, &NoProgress)
}

fn mesh_cmd(request: &MeshArgs) -> anyhow::Result<ooze_pipeline::MeshSummary> {
    ooze_pipeline::mesh(request, &NoProgress)
}
use ooze_mesh::{read_mesh_file, MeshFormat, MeshSettings};
use std::path::{Path, PathBuf};
use std::process::Command;

fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true")
}

/// True when `python3 -c "import MODULES"` works; otherwise fails under CI, or says why it
/// skips.
fn python_has(modules: &str, test: &str) -> bool {
    let ok = Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            !in_ci(),
            "{test}: python modules {modules} are missing under CI (scripts/setup.sh installs them)"
        );
        eprintln!("{test}: SKIPPED: python modules {modules} missing (scripts/setup.sh)");
    }
    ok
}

fn drop_run(name: &str, until: f64, set: &[&str]) -> PathBuf {
    let out = temp_dir(name);
    let args = RunSettings {
        until: Some(until),
        no_mesh: true,
        no_render: true,
        overrides: set
            .iter()
            .map(|s| ooze_pipeline::parse_assignment(s).expect("a valid --set"))
            .collect(),
        ..RunSettings::new(root().join("scenes/sphere_drop_b.toml"), &out)
    };
    run(&args, &NoProgress).unwrap_or_else(|e| panic!("{name}: {e:#}"));
    out
}

#[test]
fn vtu_pvd_vtp_and_obj_are_read_by_vtk_meshio_and_trimesh() {
    let dir = drop_run("formats-vtk", 0.1, &[]);
    let settings = MeshSettings {
        formats: MeshFormat::ALL.to_vec(),
        ..Default::default()
    };
    mesh_run(&dir, &settings, None, true).unwrap();
    for f in ["particles.pvd", "meshes.pvd", "particles/frame_0003.vtu"] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    for f in ["obj", "vtp", "ply", "stl"] {
        assert!(dir.join(format!("meshes/frame_0003.{f}")).is_file(), "{f}");
    }
    if !python_has("vtk, meshio, trimesh, numpy", "vtk readers") {
        return;
    }
    let out = Command::new("python3")
        .arg(root().join("scripts/check_vtk.py"))
        .arg(&dir)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // 4 frames: 4 .vtu, 4 .vtp and 4 .obj checked.
    assert_eq!(text.lines().count(), 12, "{text}");
}

#[test]
fn particle_formats_key_picks_the_files_and_vtu_only_runs_mesh() {
    let dir = drop_run(
        "formats-vtu-only",
        0.0334,
        &["output.particle_formats=[\"vtu\"]"],
    );
    let p = dir.join("particles");
    assert!(p.join("frame_0001.vtu").is_file() && !p.join("frame_0001.ply").exists());
    let s = mesh_run(&dir, &MeshSettings::default(), None, true).unwrap();
    assert_eq!(s.frames.len(), 2);
    // The VTU frame meshes to the same surface as the PLY frame of the same run.
    let both = drop_run(
        "formats-ply-only",
        0.0334,
        &["output.particle_formats=[\"ply\"]"],
    );
    assert!(
        !both.join("particles/frame_0001.vtu").exists() && !both.join("particles.pvd").exists()
    );
    let t = mesh_run(&both, &MeshSettings::default(), None, true).unwrap();
    assert_eq!(s.frames[1].triangles, t.frames[1].triangles);
    assert_eq!(s.frames[1].volume, t.frames[1].volume);
    let e = ooze_pipeline::Scene::load_with_overrides(
        &root().join("scenes/sphere_drop_b.toml"),
        None,
        &[ooze_pipeline::parse_assignment("output.particle_formats=[\"vtk\"]").unwrap()],
    )
    .unwrap_err();
    assert!(
        format!("{e:#}").contains("output.particle_formats"),
        "{e:#}"
    );
}

/// A jittered lattice ball of `radius` (m), spacing `dx`, deterministic.
fn ball_points(radius: f32, dx: f32) -> Vec<[f32; 3]> {
    let m = (radius / dx).ceil() as i32;
    let mut p = Vec::new();
    let mut seed = 12345u32;
    let mut rnd = || {
        seed = seed.wrapping_mul(1664525).wrapping_add(1013904223);
        (seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5
    };
    for i in -m..=m {
        for j in -m..=m {
            for k in -m..=m {
                let x = [i as f32 * dx, j as f32 * dx, k as f32 * dx];
                if x[0] * x[0] + x[1] * x[1] + x[2] * x[2] <= radius * radius {
                    p.push([
                        0.3 + x[0] + 0.1 * dx * rnd(),
                        1.0 + x[1] + 0.1 * dx * rnd(),
                        -0.2 + x[2] + 0.1 * dx * rnd(),
                    ]);
                }
            }
        }
    }
    p
}

fn splashsurf() -> Option<PathBuf> {
    let home = std::env::var("HOME").unwrap_or_default();
    let candidates = [
        PathBuf::from("splashsurf"),
        Path::new(&home).join(".cargo/bin/splashsurf"),
    ];
    candidates.into_iter().find(|c| {
        Command::new(c)
            .arg("--version")
            .output()
            .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains("0.14.1"))
    })
}

#[test]
fn foreign_xyz_and_ply_mesh_closed_with_splashsurfs_volume() {
    let dir = temp_dir("formats-foreign");
    std::fs::create_dir_all(&dir).unwrap();
    let (r, dx) = (0.01f32, 0.02f32);
    let pts = ball_points(0.3, dx);
    let xyz = dir.join("ball.xyz");
    ooze_io::write_atomic(&xyz, |w| ooze_io::write_xyz(w, &pts)).unwrap();
    // A PLY written by another tool: numpy, doubles, an extra property, an element first.
    let ply = dir.join("ball.ply");
    let have_numpy = python_has("numpy", "foreign PLY");
    if have_numpy {
        let script = format!(
            "import numpy as np\n\
             p = np.fromfile({:?}, dtype='<f4').reshape(-1, 3).astype('<f8')\n\
             v = np.zeros(len(p), dtype=[('x','<f8'),('y','<f8'),('z','<f8'),('id','<i4')])\n\
             v['x'], v['y'], v['z'], v['id'] = p[:,0], p[:,1], p[:,2], np.arange(len(p))\n\
             h = 'ply\\nformat binary_little_endian 1.0\\ncomment numpy\\nelement camera 1\\nproperty float fov\\n' \
                 f'element vertex {{len(p)}}\\nproperty double x\\nproperty double y\\nproperty double z\\nproperty int id\\nend_header\\n'\n\
             open({:?}, 'wb').write(h.encode() + np.float32(1.0).tobytes() + v.tobytes())\n",
            xyz.display().to_string(),
            ply.display().to_string()
        );
        let ok = Command::new("python3")
            .args(["-c", &script])
            .status()
            .unwrap();
        assert!(ok.success());
    }
    // No radius and no ooze header: a clear error naming the file and the flag.
    let e = mesh_cmd(&MeshArgs {
        run_dir: xyz.clone(),
        ..Default::default()
    })
    .unwrap_err();
    let msg = format!("{e:#}");
    assert!(
        msg.contains("ball.xyz") && msg.contains("--particle-radius"),
        "{msg}"
    );
    let ss = splashsurf();
    if ss.is_none() {
        assert!(
            !in_ci(),
            "splashsurf 0.14.1 is missing under CI (scripts/setup.sh installs it)"
        );
        eprintln!("foreign meshes: SKIPPED the splashsurf comparison: splashsurf 0.14.1 not installed (scripts/setup.sh)");
    }
    // splashsurf reads only `float` PLY coordinates, so it meshes the XYZ file, which
    // holds the same positions (f32 -> f64 -> f32 is exact).
    let reference = ss.as_ref().map(|ss| {
        let theirs = dir.join("ball.splashsurf.ply");
        let status = Command::new(ss)
            .arg("reconstruct")
            .arg(&xyz)
            .args([
                "-r",
                &r.to_string(),
                "-l",
                "2.0",
                "-c",
                "0.75",
                "-t",
                "0.6",
                "-q",
                "-o",
            ])
            .arg(&theirs)
            .status()
            .unwrap();
        assert!(status.success());
        read_mesh_file(&theirs).unwrap().signed_volume()
    });
    let mut inputs = vec![xyz];
    if have_numpy {
        inputs.push(ply);
    }
    for input in inputs {
        let s = mesh_cmd(&MeshArgs {
            run_dir: input.clone(),
            particle_radius: Some(r),
            smoothing_length: Some(2.0),
            cube_size: Some(0.75),
            surface_threshold: Some(0.6),
            output: Some(input.with_extension("ooze.ply")),
            ..Default::default()
        })
        .unwrap();
        assert_eq!(s.frames[0].particles, pts.len());
        let ours = read_mesh_file(&input.with_extension("ooze.ply")).unwrap();
        let topo = ours.topology();
        assert!(topo.is_closed_manifold(), "{}: {topo:?}", input.display());
        if let Some(b) = reference {
            let a = ours.signed_volume();
            // Measured: equal to 1e-6 (the same colour field); asserted within the issue's 2%.
            assert!(
                ((a - b) / b).abs() < 0.02,
                "{}: ooze volume {a}, splashsurf {b}",
                input.display()
            );
            eprintln!(
                "{}: ooze volume {a}, splashsurf {b}, relative {:+.2e}",
                input.display(),
                (a - b) / b
            );
        }
    }
}

#[test]
fn render_color_strain_shows_more_than_one_hue() {
    if !ooze_pov::povray_available() {
        assert!(
            !in_ci(),
            "povray is missing under CI (scripts/setup.sh installs it)"
        );
        eprintln!("render --color: SKIPPED: povray not installed");
        return;
    }
    // After impact (the sphere's bottom reaches the floor at about 0.45 s).
    let dir = drop_run("formats-color", 0.7, &["time.fps=10"]);
    mesh_run(&dir, &MeshSettings::default(), Some(7..=7), true).unwrap();
    let args = ooze_pipeline::RenderRequest {
        run_dir: dir.clone(),
        width: Some(160),
        height: Some(120),
        frames: Some(7..=7),
        quality: Some(4),
        material: None,
        camera: None,
        color: Some(ooze_pov::ColorBy::Strain),
        no_antialias: true,
        threads: None,
        scene_only: false,
    };
    let summary = ooze_pipeline::render(&args, &NoProgress).unwrap();
    assert!(summary.color_scale.unwrap() > 0.0);
    let img = ooze_pov::load_rgb(&dir.join("frames/frame_0007.png")).unwrap();
    // Hues of saturated pixels other than the sky's, in 30-degree bins: the floor is grey;
    // the viridis surface spans purple, blue, green and yellow.
    let sky = img.get_pixel(0, 0).0;
    let mut bins = [0usize; 12];
    for p in img.pixels() {
        if p.0.iter().zip(&sky).all(|(a, b)| a.abs_diff(*b) < 24) {
            continue;
        }
        let [r, g, b] = p.0.map(|c| c as f32 / 255.0);
        let (max, min) = (r.max(g).max(b), r.min(g).min(b));
        if max - min < 0.25 {
            continue;
        }
        let d = max - min;
        let h = if max == r {
            60.0 * (((g - b) / d).rem_euclid(6.0))
        } else if max == g {
            60.0 * ((b - r) / d + 2.0)
        } else {
            60.0 * ((r - g) / d + 4.0)
        };
        bins[(h / 30.0) as usize % 12] += 1;
    }
    let hues = bins.iter().filter(|&&n| n >= 20).count();
    assert!(hues >= 2, "hue histogram {bins:?}");
    let sheet = dir.join("sheet.png");
    assert!(sheet.is_file());
}
