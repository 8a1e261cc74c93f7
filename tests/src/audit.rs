//! Issue 15's audit: each hostile input found, as a test of its fix (the scene-level ones
//! are fixtures under `tests/fixtures/bad/`: `periodic_three_supports`, `fps_flood`,
//! `tiny_dt`).

use crate::util::{root, temp_dir};
use ooze_io::{write_atomic, write_frame, FrameMeta, ParticleFrame};
use ooze_mesh::MeshSettings;
use ooze_pipeline::mesh_run;
use ooze_pipeline::{check_frames, MAX_FRAMES};
use ooze_pipeline::{NoProgress, RunDir, Scene};
use ooze_sim::KernelKind;
use std::path::Path;

const SCENE: &str = r#"version = 1
name = "audit"

[material]
rho0 = 1.0
sound_speed = 50.0
nu = 1.0

[particles]
spacing = 0.1

[domain]
min = [-2.0, 0.0, -2.0]
max = [2.0, 3.0, 2.0]

[time]
end = 0.2
"#;

fn mesh_scene(dir: &Path, mesh: &str) -> Scene {
    let path = dir.join(format!("{mesh}.toml"));
    let body = format!(
        "{SCENE}\n[[body]]\nshape = \"mesh\"\npath = {:?}\ntranslate = [0.0, 0.5, 0.0]\n",
        root()
            .join("tests/fixtures")
            .join(mesh)
            .display()
            .to_string()
    );
    std::fs::write(&path, body).unwrap();
    Scene::load(&path, None).unwrap_or_else(|e| panic!("{mesh}: {e:#}"))
}

/// A closed mesh wound inward had a negative volume, so a negative particle estimate passed
/// the memory guard. It is now turned outward: the same particles as the outward cube.
#[test]
fn an_inward_wound_closed_mesh_is_turned_outward() {
    let dir = temp_dir("audit-inverted");
    let outward = mesh_scene(&dir, "outward_cube.ply");
    let inverted = mesh_scene(&dir, "inverted_cube.ply");
    let surface = inverted.surfaces[0].as_ref().unwrap();
    assert!(
        (surface.signed_volume() - 1.0).abs() < 1e-12,
        "{}",
        surface.signed_volume()
    );
    // Independent count: a unit cube at dx = 0.1 holds 10^3 lattice points.
    assert!((inverted.estimated_particles() - 1000.0).abs() < 1e-6);
    let (a, b) = (outward.initial_state(), inverted.initial_state());
    assert_eq!(a.positions.len(), b.positions.len());
    assert!(a.positions.len() > 500, "{}", a.positions.len());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn too_many_frames_are_refused_naming_time_fps_unless_allowed() {
    let dir = temp_dir("audit-frames");
    let path = dir.join("fps.toml");
    std::fs::write(
        &path,
        format!("{SCENE}fps = 1e6\n\n[[body]]\nshape = \"sphere\"\ncenter = [0.0, 1.0, 0.0]\nradius = 0.3\n"),
    )
    .unwrap();
    let scene = Scene::load(&path, None).unwrap();
    let err = format!("{:#}", check_frames(&scene, 0.2, false).unwrap_err());
    assert!(
        err.contains("fps.toml: time.fps = 1000000: a run to t = 0.2 s would write 2.000e5 frames")
            && err.contains(&format!("limit of {MAX_FRAMES}"))
            && err.contains("--allow-large"),
        "{err}"
    );
    assert_eq!(check_frames(&scene, 0.2, true).unwrap(), 200_000);
    // Beyond 32-bit frame numbers nothing helps.
    assert!(check_frames(&scene, 1e4, true).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

fn frame(h: f32, n: usize) -> ParticleFrame {
    let positions: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            [
                0.1 * (i % 4) as f32,
                0.1 * ((i / 4) % 4) as f32,
                0.1 * (i / 16) as f32,
            ]
        })
        .collect();
    let meta = FrameMeta {
        frame: 0,
        time: 0.0,
        kernel: KernelKind::CubicSpline,
        h,
        spacing: 0.1,
        rho0: 1.0,
    };
    ParticleFrame::at_rest(meta, positions, 1e-3, 1.0)
}

fn write_run(dir: &Path, f: &ParticleFrame) {
    let p = dir.join("particles");
    std::fs::create_dir_all(&p).unwrap();
    write_atomic(&p.join("frame_0000.ply"), |w| write_frame(w, f)).unwrap();
}

/// A 3.7 kB frame with `ooze_h 50` grew `ooze mesh` past 1 GB, and `--cell-size 0.001`
/// aborted on a 2.2 GB allocation: both are refused before the grid is built, naming the
/// frame file and the keys.
#[test]
fn a_mesh_grid_beyond_memory_is_refused_naming_the_file() {
    let dir = temp_dir("audit-mesh");
    write_run(&dir, &frame(50.0, 80));
    let err = format!(
        "{:#}",
        mesh_run(&dir, &MeshSettings::default(), None, &NoProgress).unwrap_err()
    );
    assert!(
        err.contains("frame_0000.ply") && err.contains("ooze_h") && err.contains("GiB of memory"),
        "{err}"
    );
    write_run(&dir, &frame(0.13, 80));
    let tiny = MeshSettings {
        cell_size: 0.001,
        ..MeshSettings::default()
    };
    let err = format!(
        "{:#}",
        mesh_run(&dir, &tiny, None, &NoProgress).unwrap_err()
    );
    assert!(err.contains("mesh.cell_size"), "{err}");
    // The same frame meshes at the defaults.
    mesh_run(&dir, &MeshSettings::default(), None, &NoProgress).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A frame number too large to parse was reported without the file's name.
#[test]
fn a_frame_number_beyond_32_bits_is_reported_with_its_file() {
    let dir = temp_dir("audit-number");
    write_run(&dir, &frame(0.13, 4));
    let big = dir.join("particles/frame_99999999999.ply");
    std::fs::copy(dir.join("particles/frame_0000.ply"), &big).unwrap();
    let err = format!("{:#}", RunDir::new(&dir).particle_frames().unwrap_err());
    assert!(
        err.contains("frame_99999999999.ply") && err.contains("32-bit"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
