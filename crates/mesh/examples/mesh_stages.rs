//! Times the stages of meshing one particle frame (read, field, marching cubes, write):
//! `cargo run --release -p ooze-mesh --example mesh_stages -- FRAME.ply [CELL_SIZE] [ISO] [exact]`.

use ooze_mesh::{marching_cubes, sample_field_deep, FieldInput, MeshSettings};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = std::path::Path::new(&args[0]);
    let mut s = MeshSettings::default();
    if let Some(c) = args.get(1) {
        s.cell_size = c.parse().unwrap();
    }
    if let Some(i) = args.get(2) {
        s.iso = i.parse().unwrap();
    }
    let t = Instant::now();
    let frame = ooze_io::read_frame_file(path).unwrap();
    println!(
        "read      {:7.3} s  ({} particles)",
        t.elapsed().as_secs_f64(),
        frame.len()
    );
    let t = Instant::now();
    let volumes = ooze_mesh::particle_volumes(&frame).unwrap();
    let input = FieldInput {
        positions: &frame.positions,
        volumes: &volumes,
        kernel: frame.meta.kernel,
        h: frame.meta.h * s.support_scale,
        cell: s.cell_size * frame.meta.spacing,
    };
    // A fourth argument `exact` samples every stored point (no deep blocks).
    let deep = (args.get(3).map(String::as_str) != Some("exact"))
        .then_some(s.iso + ooze_mesh::DEEP_MARGIN);
    let f = sample_field_deep(&input, deep).unwrap();
    println!(
        "field     {:7.3} s  ({} blocks, {} MB)",
        t.elapsed().as_secs_f64(),
        f.blocks.len(),
        f.bytes() >> 20
    );
    let t = Instant::now();
    let mesh = marching_cubes(&f, s.iso);
    println!(
        "marching  {:7.3} s  ({} triangles)",
        t.elapsed().as_secs_f64(),
        mesh.triangles.len()
    );
    let t = Instant::now();
    let mut buf = Vec::new();
    ooze_mesh::write_ply(&mut buf, &mesh).unwrap();
    println!(
        "ply       {:7.3} s  ({} MB, in memory)",
        t.elapsed().as_secs_f64(),
        buf.len() >> 20
    );
    let t = Instant::now();
    let mut buf = Vec::new();
    ooze_mesh::write_stl(&mut buf, &mesh).unwrap();
    println!(
        "stl       {:7.3} s  ({} MB, in memory)",
        t.elapsed().as_secs_f64(),
        buf.len() >> 20
    );
}
