//! Surface quality of frame 0 of the paper's scenes against their analytic shapes:
//! `cargo run --release -p ooze-mesh --example surface_quality -- [KEY=VALUE ...]`
//! with keys `kernel`, `smoothing_iterations`, `iso`, `cell_size`, `lambda`, `k_r`, `k_n`,
//! `n_eps`. Prints, for the sphere drop's ball (scenes/sphere_drop_b.toml: R = 1 m,
//! dx = 0.1167 m, h = 1.3 dx), the radial spread about the volume centroid and the volume
//! against N dx^3; for the bunny (scenes/bunny_b.toml) the distances to the scaled input mesh
//! and the volume difference; and the meshing time of each.

use ooze_io::ParticleFrame;
use ooze_mesh::{compare, mesh_frame, KernelShape, Mesh, MeshSettings};
use std::time::Instant;

#[path = "../tests/common/mod.rs"]
mod common;

fn mesh_it(f: &ParticleFrame, s: &MeshSettings, own: Option<(f32, f32)>) -> Mesh {
    match own {
        None => mesh_frame(f, s).unwrap(),
        Some((l, m)) => {
            let mut t = s.clone();
            t.smoothing_iterations = 0;
            let mut mesh = mesh_frame(f, &t).unwrap();
            ooze_mesh::smooth_with(&mut mesh, s.smoothing_iterations, l, m);
            mesh
        }
    }
}

fn main() {
    let mut s = MeshSettings::default();
    let mut repeat = 1;
    let (mut tl, mut tm) = (ooze_mesh::SMOOTHING_LAMBDA, ooze_mesh::TAUBIN_MU);
    let mut own = false;
    let mut only = false;
    for arg in std::env::args().skip(1) {
        let (k, v) = arg.split_once('=').expect("KEY=VALUE");
        match k {
            "kernel" => s.kernel = KernelShape::from_name(v).expect("kernel"),
            "smoothing_iterations" => s.smoothing_iterations = v.parse().unwrap(),
            "smoothing" => {
                s.smoothing = match v {
                    "laplacian" => ooze_mesh::SmoothingKind::Laplacian,
                    _ => ooze_mesh::SmoothingKind::Taubin,
                }
            }
            "iso" => s.iso = v.parse().unwrap(),
            "support_scale" => s.support_scale = v.parse().unwrap(),
            "cell_size" => s.cell_size = v.parse().unwrap(),
            "lambda" => s.anisotropy.lambda = v.parse().unwrap(),
            "k_r" => s.anisotropy.k_r = v.parse().unwrap(),
            "k_n" => s.anisotropy.k_n = v.parse().unwrap(),
            "n_eps" => s.anisotropy.n_eps = v.parse().unwrap(),
            "repeat" => repeat = v.parse().unwrap(),
            // Mesh both frames `repeat` times and print nothing else (instruction counts:
            // the difference of repeat=1 and repeat=0 under callgrind is the meshing).
            "only" => only = v == "1",
            "taubin_lambda" => {
                tl = v.parse().unwrap();
                own = true
            }
            "taubin_mu" => {
                tm = v.parse().unwrap();
                own = true
            }
            _ => panic!("unknown key {k}"),
        }
    }
    // Sphere drop and bunny, frame 0 (tests/common, shared with the quality test).
    let sphere_frame = common::ball();
    let (bunny_frame, reference) = common::bunny();
    let dxb = common::BUNNY_DX;
    let dx = common::BALL_DX;
    if std::env::var("AXES").is_ok() {
        for (name, f) in [("sphere", &sphere_frame), ("bunny", &bunny_frame)] {
            let h = f.meta.h;
            let k = ooze_mesh::anisotropic_kernels(&f.positions, h, f.meta.spacing, &s.anisotropy);
            let longest = k
                .ellipsoids
                .iter()
                .flat_map(|e| e.extent)
                .fold(0.0f32, f32::max);
            println!(
                "{name}: largest bounding half-extent {:.3} x 2h, {} sparse particles",
                longest / (2.0 * h),
                k.sparse
            );
        }
    }
    if only {
        for _ in 0..repeat {
            std::hint::black_box(mesh_it(&sphere_frame, &s, own.then_some((tl, tm))));
            std::hint::black_box(mesh_it(&bunny_frame, &s, own.then_some((tl, tm))));
        }
        return;
    }
    let f = sphere_frame;
    let t = Instant::now();
    let mut mesh = Mesh::default();
    for _ in 0..repeat {
        mesh = mesh_it(&f, &s, own.then_some((tl, tm)));
    }
    let secs = t.elapsed().as_secs_f64() / repeat as f64;
    let top = mesh.topology();
    let c = mesh.centroid().unwrap();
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
    let std = (r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / r.len() as f64).sqrt();
    let worst = r.iter().map(|x| (x - mean).abs()).fold(0.0, f64::max);
    if std::env::var("DIRS").is_ok() {
        for (name, d) in [
            ("100", [1.0, 0.0, 0.0]),
            (
                "110",
                [
                    std::f64::consts::FRAC_1_SQRT_2,
                    std::f64::consts::FRAC_1_SQRT_2,
                    0.0,
                ],
            ),
            ("111", [0.57735, 0.57735, 0.57735]),
            ("210", [0.8944, 0.4472, 0.0]),
            ("211", [0.8165, 0.4082, 0.4082]),
        ] {
            let sel: Vec<f64> = mesh
                .vertices
                .iter()
                .zip(&r)
                .filter(|(v, rr)| {
                    let u = [0, 1, 2].map(|a| (v[a] as f64 - c[a]) / **rr);
                    let cos = u[0].abs() * d[0] + u[1].abs() * d[1] + u[2].abs() * d[2];
                    cos > 0.996
                })
                .map(|(_, rr)| *rr)
                .collect();
            let m = sel.iter().sum::<f64>() / sel.len().max(1) as f64;
            println!(
                "  dir {name}: {} vertices, mean r - mean {:+.4}",
                sel.len(),
                m - mean
            );
        }
    }
    let vp = f.len() as f64 * dx.powi(3);
    let r_eq = (3.0 * vp / (4.0 * std::f64::consts::PI)).cbrt();
    println!(
        "sphere: N {} tris {} closed {} euler {} comps {} | mean r {:.4} (R_eq {:.4}) std {:.3}% worst {:.3}% | volume {:+.3}% | {:.1} ms",
        f.len(),
        top.triangles,
        top.is_closed_manifold(),
        top.euler,
        top.components,
        mean,
        r_eq,
        100.0 * std / r_eq,
        100.0 * worst / r_eq,
        100.0 * (mesh.signed_volume() - vp) / vp,
        1e3 * secs
    );
    let f = bunny_frame;
    let t = Instant::now();
    for _ in 0..repeat {
        mesh = mesh_it(&f, &s, own.then_some((tl, tm)));
    }
    let secs = t.elapsed().as_secs_f64() / repeat as f64;
    let top = mesh.topology();
    let cmp = compare(&reference, &mesh).unwrap();
    println!(
        "bunny: N {} tris {} closed {} comps {} | hausdorff {:.3} mean ref->mesh {:.4} mesh->ref {:.4} | volume {:+.2}% (vs particles {:+.2}%) | {:.1} ms",
        f.len(),
        top.triangles,
        top.is_closed_manifold(),
        top.components,
        cmp.hausdorff,
        cmp.mean_a_to_b,
        cmp.mean_b_to_a,
        100.0 * cmp.volume_relative_difference,
        100.0 * (mesh.signed_volume() / (f.len() as f64 * dxb.powi(3)) - 1.0),
        1e3 * secs
    );
}
