//! Frame 0 of the paper's scenes as the simulator samples it, shared by the quality test
//! (`tests/quality.rs`) and its sweep (`examples/surface_quality.rs`).
#![allow(dead_code)]

use glam::DVec3;
use ooze_io::{FrameMeta, ParticleFrame};
use ooze_mesh::Mesh;
use ooze_sim::{Body, KernelKind, Sampling};

/// The sphere drop's spacing (scenes/sphere_drop_b.toml).
pub const BALL_DX: f64 = 0.1167;
/// The bunny's spacing (scenes/bunny_b.toml).
pub const BUNNY_DX: f64 = 0.0852;

/// A frame 0 of `positions` at spacing `dx`: h = 1.3 dx, masses rho0 dx^3, densities rho0.
pub fn frame(positions: Vec<[f32; 3]>, dx: f32) -> ParticleFrame {
    let meta = FrameMeta {
        frame: 0,
        time: 0.0,
        kernel: KernelKind::CubicSpline,
        h: 1.3 * dx,
        spacing: dx,
        rho0: 1.0,
    };
    ParticleFrame::at_rest(meta, positions, dx * dx * dx, 1.0)
}

fn sampled(body: &Body, dx: f64, surface: Option<&Mesh>, sampling: Sampling) -> ParticleFrame {
    let pts: Vec<[f32; 3]> = body
        .sample_with(dx, surface, sampling)
        .iter()
        .map(|p| p.as_vec3().to_array())
        .collect();
    frame(pts, dx as f32)
}

/// The sphere drop's ball: R = 1 m at (0, 2, 0), sampled by the default sampler.
pub fn ball() -> ParticleFrame {
    ball_with(Sampling::default())
}

/// The sphere drop's ball sampled by `sampling`.
pub fn ball_with(sampling: Sampling) -> ParticleFrame {
    let body = Body::Sphere {
        center: [0.0, 2.0, 0.0],
        radius: 1.0,
        velocity: [0.0; 3],
    };
    sampled(&body, BALL_DX, None, sampling)
}

/// The bunny's frame 0 (the default sampler), and the input mesh scaled and moved as in
/// the scene (the reference).
pub fn bunny() -> (ParticleFrame, Mesh) {
    bunny_with(Sampling::default())
}

/// The bunny's frame 0 sampled by `sampling`, and the reference.
pub fn bunny_with(sampling: Sampling) -> (ParticleFrame, Mesh) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenes/meshes/bunny.ply");
    let input = ooze_mesh::read_mesh_file(std::path::Path::new(path)).unwrap();
    let (scale, tr) = (0.2f64, DVec3::new(0.0, 0.00063, 0.0));
    let body = Body::Mesh {
        path: String::new(),
        scale,
        translate: tr.to_array(),
        velocity: [0.0; 3],
    };
    let f = sampled(&body, BUNNY_DX, Some(&input), sampling);
    let to_d = |v: &[f32; 3]| DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64);
    let reference = Mesh {
        vertices: input
            .vertices
            .iter()
            .map(|v| (to_d(v) * scale + tr).as_vec3().to_array())
            .collect(),
        normals: vec![],
        triangles: input.triangles.clone(),
    };
    (f, reference)
}
