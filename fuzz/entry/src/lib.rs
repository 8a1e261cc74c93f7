//! One function per fuzz target: each feeds arbitrary bytes to one of ooze's input readers
//! and must return (an error is fine) without a panic, an abort or unbounded memory.

use ooze_pipeline::{parse_assignment, Scene};
use std::io::Cursor;
use std::path::{Path, PathBuf};

/// Particles up to which a fuzzed scene is also sampled and its simulation built (the
/// audit's panic was in building the neighbour grid).
const SIMULATE_BELOW: f64 = 2000.0;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ooze-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn build(scene: &Scene) {
    let _ = ooze_pipeline::check_frames(scene, scene.file.time.end, false);
    if scene.estimated_particles() < SIMULATE_BELOW {
        let initial = scene.initial_state();
        if initial.positions.len() as f64 <= 2.0 * SIMULATE_BELOW {
            let _ = ooze_sim::Simulation::new(scene.file.sim_config(), initial);
        }
    }
}

/// A scene file: parsed and checked, then sampled and built when it is small.
pub fn scene(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    // Mesh bodies name files: only the fixtures beside the scratch file exist.
    let path = scratch("scene.toml");
    std::fs::write(&path, text).unwrap();
    if let Ok(scene) = Scene::load(&path, None) {
        build(&scene);
    }
}

const BASE: &str = r#"version = 1
[material]
rho0 = 1.0
sound_speed = 20.0
nu = 1.0
mu = 10.0
k = 1.0
D = 0.05
[particles]
spacing = 0.1
[domain]
min = [-1.0, 0.0, -1.0]
max = [1.0, 1.5, 1.0]
[time]
end = 0.1
[[body]]
shape = "sphere"
center = [0.0, 0.5, 0.0]
radius = 0.3
"#;

/// `--set KEY=VALUE` lines (one per line), applied to a small valid scene.
pub fn set(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let mut overrides = Vec::new();
    for line in text.lines().take(8) {
        match parse_assignment(line) {
            Ok(kv) => overrides.push(kv),
            Err(_) => return,
        }
    }
    let path = scratch("base.toml");
    if !path.exists() {
        std::fs::write(&path, BASE).unwrap();
    }
    if let Ok(scene) = Scene::load_with_overrides(&path, None, &overrides) {
        build(&scene);
    }
}

/// A mesh body's PLY file.
pub fn ply(data: &[u8]) {
    if let Ok(m) = ooze_mesh::read_ply(data, Path::new("fuzz.ply")) {
        let _ = m.topology();
        let _ = m.signed_volume();
    }
}

/// A mesh body's STL file.
pub fn stl(data: &[u8]) {
    if let Ok(m) = ooze_mesh::read_stl(&mut Cursor::new(data), Path::new("fuzz.stl")) {
        let _ = m.topology();
    }
}

/// A particle frame (`ooze mesh` reads these): read, then meshed when the reader accepts it.
pub fn frame(data: &[u8]) {
    if let Ok(f) = ooze_io::read_frame(data, Path::new("fuzz.ply")) {
        if f.len() < 5000 {
            let _ = ooze_mesh::mesh_frame(&f, &ooze_mesh::MeshSettings::default());
        }
    }
}

/// A foreign particle file for `ooze mesh FILE`: the first byte picks the format (PLY,
/// legacy VTK, VTK XML, splashsurf's XYZ), the rest is the file. Read, turned into a frame
/// with a given radius as `--particle-radius` does, then meshed when it is small.
pub fn points(data: &[u8]) {
    use ooze_io::{read_points, PointFormat};
    let Some((&pick, bytes)) = data.split_first() else {
        return;
    };
    let (format, name) = match pick % 4 {
        0 => (PointFormat::Ply, "fuzz.ply"),
        1 => (PointFormat::LegacyVtk, "fuzz.vtk"),
        2 => (PointFormat::Vtu, "fuzz.vtu"),
        _ => (PointFormat::Xyz, "fuzz.xyz"),
    };
    let path = Path::new(name);
    let Ok(set) = read_points(bytes, path, format) else {
        return;
    };
    if set.positions.len() >= 5000 || set.positions.iter().flatten().any(|c| !c.is_finite()) {
        return;
    }
    let params = ooze_pipeline::ForeignParams {
        radius: Some(0.05),
        ..Default::default()
    };
    if let Ok((f, _)) = ooze_pipeline::frame_from_points(set, path, &params) {
        let _ = ooze_mesh::mesh_frame(&f, &ooze_mesh::MeshSettings::default());
    }
}
