//! Surface quality of frame 0 of the paper's scenes against their analytic shapes:
//! `cargo run --release -p ooze-mesh --example surface_quality -- [KEY=VALUE ...]`
//! with keys `kernel`, `smoothing_iterations`, `iso`, `cell_size`, `lambda`, `k_r`, `k_n`,
//! `n_eps`. Prints, for the sphere drop's ball (scenes/sphere_drop_b.toml: R = 1 m,
//! dx = 0.1167 m, h = 1.3 dx), the radial spread about the volume centroid and the volume
//! against N dx^3; for the bunny (scenes/bunny_b.toml) the distances to the scaled input mesh
//! and the volume difference; and the meshing time of each.
//! Both bodies are sampled by the default (boundary-conforming) sampler; `sampling=lattice`
//! takes the paper's lattice instead (`particles.sampling`); `STATS=1` also prints each sample's count, volume, nearest
//! neighbour distance and SPH summation density error.
//! With `DIRS=1` also the ball's mean radius along five lattice directions and the particles'
//! own volume in cones about them; with `AXES=1` the largest ellipsoid axes.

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

/// The command line: mesh settings, and how to run.
struct Args {
    settings: MeshSettings,
    repeat: usize,
    /// Own Taubin lambda|mu instead of the settings' smoothing.
    own: Option<(f32, f32)>,
    /// Mesh both frames `repeat` times and print nothing else.
    only: bool,
    sampling: ooze_sim::Sampling,
}

fn parse_args() -> Args {
    let mut s = MeshSettings::default();
    let mut repeat = 1;
    let (mut tl, mut tm) = (ooze_mesh::SMOOTHING_LAMBDA, ooze_mesh::TAUBIN_MU);
    let mut own = false;
    let mut only = false;
    let mut sampling = ooze_sim::Sampling::default();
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
            "sampling" => {
                sampling = match v {
                    "lattice" => ooze_sim::Sampling::Lattice,
                    "conforming" => ooze_sim::Sampling::Conforming,
                    _ => panic!("sampling {v}"),
                }
            }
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
    Args {
        settings: s,
        repeat,
        own: own.then_some((tl, tm)),
        only,
        sampling,
    }
}

/// Meshes `f` `repeat` times (at least once); the mesh and the seconds per meshing.
fn timed(f: &ParticleFrame, a: &Args) -> (Mesh, f64) {
    let t = Instant::now();
    let mut mesh = Mesh::default();
    for _ in 0..a.repeat.max(1) {
        mesh = mesh_it(f, &a.settings, a.own);
    }
    (mesh, t.elapsed().as_secs_f64() / a.repeat.max(1) as f64)
}

/// The largest ellipsoid half-extent (in units of 2h) and the sparse particles of each frame.
fn print_axes(frames: [(&str, &ParticleFrame); 2], s: &MeshSettings) {
    for (name, f) in frames {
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

/// The mean radius of the vertices within 5 degrees of each lattice direction (all signs),
/// against the mean radius.
fn print_directions(mesh: &Mesh, c: [f64; 3], r: &[f64], mean: f64) {
    let s2 = std::f64::consts::FRAC_1_SQRT_2;
    for (name, d) in [
        ("100", [1.0, 0.0, 0.0]),
        ("110", [s2, s2, 0.0]),
        ("111", [0.57735, 0.57735, 0.57735]),
        ("210", [0.8944, 0.4472, 0.0]),
        ("211", [0.8165, 0.4082, 0.4082]),
    ] {
        let sel: Vec<f64> = mesh
            .vertices
            .iter()
            .zip(r)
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

/// The particles' own volume (each a cube dx^3, sampled at 6^3 points) in 10-degree cones
/// about each lattice direction, as the radius of the cone's equivalent sphere, against R_eq.
fn print_cones(f: &ParticleFrame) {
    let dx = common::BALL_DX;
    let n = f.len() as f64;
    let c: [f64; 3] = [0, 1, 2].map(|a| f.positions.iter().map(|p| p[a] as f64).sum::<f64>() / n);
    let r_eq = (3.0 * n * dx.powi(3) / (4.0 * std::f64::consts::PI)).cbrt();
    let cos_half = 10f64.to_radians().cos();
    let solid = 2.0 * std::f64::consts::PI * (1.0 - cos_half);
    for (name, d) in [
        ("100", [1.0f64, 0.0, 0.0]),
        ("110", [1.0, 1.0, 0.0]),
        ("111", [1.0, 1.0, 1.0]),
        ("210", [2.0, 1.0, 0.0]),
        ("211", [2.0, 1.0, 1.0]),
    ] {
        let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let d = d.map(|v| v / l);
        let mut inside = 0usize;
        for p in &f.positions {
            for i in 0..216 {
                let o = [i % 6, i / 6 % 6, i / 36].map(|k| (k as f64 + 0.5) / 6.0 - 0.5);
                let q = [0, 1, 2].map(|a| p[a] as f64 - c[a] + o[a] * dx);
                let r = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
                if q[0] * d[0] + q[1] * d[1] + q[2] * d[2] > cos_half * r {
                    inside += 1;
                }
            }
        }
        let v = inside as f64 * dx.powi(3) / 216.0;
        println!(
            "  particles' volume in the 10-degree cone about {name}: r_eff - R_eq {:+.4}",
            (3.0 * v / solid).cbrt() - r_eq
        );
    }
}

/// The ball's radial spread about its volume centroid and its volume against N dx^3.
fn sphere_report(f: &ParticleFrame, a: &Args) {
    let dx = common::BALL_DX;
    let (mesh, secs) = timed(f, a);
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
        print_directions(&mesh, c, &r, mean);
        print_cones(f);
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
}

/// The bunny's distances to the scaled input mesh and its volume difference.
fn bunny_report(f: &ParticleFrame, reference: &Mesh, a: &Args) {
    let dxb = common::BUNNY_DX;
    let (mesh, secs) = timed(f, a);
    let top = mesh.topology();
    let cmp = compare(reference, &mesh).unwrap();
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

/// Count, N dx^3 against the body's volume, the smallest nearest-neighbour distance, and the
/// SPH summation density rho_i = sum_j m W(x_i - x_j, h) (cubic spline, h = 1.3 dx,
/// m = rho0 dx^3) against rho0: over all particles, and over those deeper than 2h when
/// `depth` is given (the rest miss neighbours outside the body).
fn print_stats(
    name: &str,
    f: &ParticleFrame,
    dx: f64,
    volume: f64,
    depth: Option<&dyn Fn([f64; 3]) -> f64>,
) {
    let x: Vec<[f64; 3]> = f.positions.iter().map(|p| p.map(f64::from)).collect();
    let h = 1.3 * dx;
    let sigma = 1.0 / (std::f64::consts::PI * h.powi(3));
    let w = |r: f64| {
        let q = r / h;
        if q < 1.0 {
            sigma * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
        } else if q < 2.0 {
            sigma * 0.25 * (2.0 - q).powi(3)
        } else {
            0.0
        }
    };
    let mut nn = f64::INFINITY;
    let (mut all, mut deep) = (Vec::new(), Vec::new());
    for (i, p) in x.iter().enumerate() {
        let mut rho = 0.0;
        for (j, q) in x.iter().enumerate() {
            let r = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            if i != j {
                nn = nn.min(r);
            }
            rho += dx.powi(3) * w(r);
        }
        all.push((rho - 1.0).abs());
        if depth.is_some_and(|d| d(*p) > 2.0 * h) {
            deep.push((rho - 1.0).abs());
        }
    }
    let stat = |v: &[f64]| {
        (
            100.0 * v.iter().sum::<f64>() / v.len().max(1) as f64,
            100.0 * v.iter().copied().fold(0.0, f64::max),
        )
    };
    let (am, ax) = stat(&all);
    let (dm, dxm) = stat(&deep);
    println!(
        "{name} sample: N {} | N dx^3 / V - 1 {:+.3}% | nearest neighbour {:.3} dx | |rho/rho0 - 1| all mean {am:.2}% max {ax:.2}% | deeper than 2h ({}) mean {dm:.2}% max {dxm:.2}%",
        f.len(),
        100.0 * (f.len() as f64 * dx.powi(3) / volume - 1.0),
        nn / dx,
        deep.len()
    );
}

fn main() {
    let a = parse_args();
    // Sphere drop and bunny, frame 0 (tests/common, shared with the quality test).
    let sphere_frame = common::ball_with(a.sampling);
    let (bunny_frame, reference) = common::bunny_with(a.sampling);
    if std::env::var("STATS").is_ok() {
        let ball_depth =
            |p: [f64; 3]| 1.0 - (p[0] * p[0] + (p[1] - 2.0) * (p[1] - 2.0) + p[2] * p[2]).sqrt();
        print_stats(
            "sphere",
            &sphere_frame,
            common::BALL_DX,
            4.0 / 3.0 * std::f64::consts::PI,
            Some(&ball_depth),
        );
        print_stats(
            "bunny",
            &bunny_frame,
            common::BUNNY_DX,
            reference.signed_volume(),
            None,
        );
    }
    if std::env::var("AXES").is_ok() {
        print_axes(
            [("sphere", &sphere_frame), ("bunny", &bunny_frame)],
            &a.settings,
        );
    }
    if a.only {
        for _ in 0..a.repeat {
            std::hint::black_box(mesh_it(&sphere_frame, &a.settings, a.own));
            std::hint::black_box(mesh_it(&bunny_frame, &a.settings, a.own));
        }
        return;
    }
    sphere_report(&sphere_frame, &a);
    bunny_report(&bunny_frame, &reference, &a);
}
