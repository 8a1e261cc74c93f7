//! The meshing stages on fixed inputs: colour-field sampling (exact, and skipping deep
//! blocks), marching cubes, the whole `mesh_frame`, PLY writing, and `compare`.
//!
//! `cargo bench -p ooze-mesh --bench mesh` (set RAYON_NUM_THREADS to fix the threads).
//! Input: a jittered lattice ball of ~33k particles (radius 20 spacings, h = 1.2 dx), cells
//! of 0.25 and 0.5 spacings. The comparison with splashsurf is scripts/bench_mesh.py.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use ooze_io::{FrameMeta, ParticleFrame};
use ooze_mesh::{
    marching_cubes, mesh_frame, sample_field, sample_field_deep, FieldInput, MeshSettings,
};
use ooze_sim::kernel::KernelKind;
use std::time::Duration;

fn ball() -> ParticleFrame {
    let dx = 0.01f32;
    let mut s = 1u64;
    let mut rnd = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 40) as f32 / (1u64 << 24) as f32 - 0.5
    };
    let mut positions = Vec::new();
    for i in -20..=20 {
        for j in -20..=20 {
            for k in -20..=20 {
                if i * i + j * j + k * k <= 400 {
                    positions.push([i, j, k].map(|c| (c as f32 + 0.1 * rnd()) * dx));
                }
            }
        }
    }
    let meta = FrameMeta {
        frame: 0,
        time: 0.0,
        kernel: KernelKind::CubicSpline,
        h: 1.2 * dx,
        spacing: dx,
        rho0: 1000.0,
    };
    ParticleFrame::at_rest(meta, positions, 1000.0 * dx * dx * dx, 1000.0)
}

fn bench_mesh(c: &mut Criterion) {
    let frame = ball();
    let volumes = ooze_mesh::particle_volumes(&frame).unwrap();
    let mut group = c.benchmark_group("mesh");
    group
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4))
        .sample_size(10);
    group.throughput(Throughput::Elements(frame.len() as u64));
    for cell_size in [0.25f32, 0.5] {
        let input = FieldInput {
            positions: &frame.positions,
            volumes: &volumes,
            kernel: frame.meta.kernel,
            h: frame.meta.h,
            cell: cell_size * frame.meta.spacing,
        };
        group.bench_function(format!("field_exact/cell_{cell_size}"), |b| {
            b.iter(|| sample_field(&input).unwrap())
        });
        group.bench_function(format!("field_deep/cell_{cell_size}"), |b| {
            b.iter(|| sample_field_deep(&input, Some(0.5 + ooze_mesh::DEEP_MARGIN)).unwrap())
        });
        let f = sample_field_deep(&input, Some(0.5 + ooze_mesh::DEEP_MARGIN)).unwrap();
        group.bench_function(format!("marching/cell_{cell_size}"), |b| {
            b.iter(|| marching_cubes(&f, 0.5))
        });
        let settings = MeshSettings {
            cell_size,
            ..Default::default()
        };
        group.bench_function(format!("mesh_frame/cell_{cell_size}"), |b| {
            b.iter(|| mesh_frame(&frame, &settings).unwrap())
        });
    }
    let mesh = mesh_frame(&frame, &MeshSettings::default()).unwrap();
    group.bench_function("write_ply/cell_0.5", |b| {
        b.iter(|| {
            let mut buf = Vec::with_capacity(1 << 22);
            ooze_mesh::write_ply(&mut buf, &mesh).unwrap();
            buf
        })
    });
    let fine = mesh_frame(
        &frame,
        &MeshSettings {
            cell_size: 0.25,
            ..Default::default()
        },
    )
    .unwrap();
    group.bench_function("compare/cell_0.5_vs_0.25", |b| {
        b.iter(|| ooze_mesh::compare(&mesh, &fine).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench_mesh);
criterion_main!(benches);
