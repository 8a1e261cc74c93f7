//! Writes a run directory holding one particle frame of a lattice ball, for benchmarks and
//! for trying `ooze mesh` without simulating:
//!
//! ```text
//! cargo run --release -p ooze-mesh --example ball_frame -- OUT_DIR PARTICLES \
//!     [--spacing DX] [--smoothing-ratio H_OVER_DX] [--jitter J] [--density summation|rest] [--rho0 R]
//! ```
//!
//! The ball is the cubic lattice of spacing DX (default 0.01 m) inside the radius that holds
//! about PARTICLES points, each moved by up to J*DX per axis (default 0; deterministic).
//! Masses are rho0 DX^3 (rho0 default 1000 kg/m^3). Densities are either rho0 (`rest`, what
//! the simulator writes at frame 0) or the SPH sum sum_j m_j W_ij with the cubic spline
//! (`summation`, default; what splashsurf computes from the positions, so both tools see the
//! same colour field). Output: OUT_DIR/particles/frame_0000.ply.
//!
//! `ball_frame OUT_DIR --resum FRAME.ply` instead copies an existing (cubic-spline) frame
//! with its densities replaced by the SPH sum.

use ooze_io::{FrameMeta, ParticleFrame};
use ooze_sim::kernel::{CubicSpline, Kernel, KernelKind};
use rayon::prelude::*;
use std::collections::HashMap;
use std::path::PathBuf;

fn main() {
    if let Err(e) = run() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut pos = Vec::new();
    let (mut dx, mut ratio, mut jitter, mut summation, mut rho0) =
        (0.01f32, 1.2f32, 0.0f32, true, 1000.0f32);
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut val = |name: &str| -> Result<String, String> {
            it.next().cloned().ok_or(format!("{name} needs a value"))
        };
        let num = |s: String| s.parse::<f32>().map_err(|_| format!("bad number {s}"));
        match a.as_str() {
            "--spacing" => dx = num(val(a)?)?,
            "--smoothing-ratio" => ratio = num(val(a)?)?,
            "--jitter" => jitter = num(val(a)?)?,
            "--rho0" => rho0 = num(val(a)?)?,
            "--resum" => return resum(&pos, &val(a)?),
            "--density" => {
                summation = match val(a)?.as_str() {
                    "summation" => true,
                    "rest" => false,
                    other => return Err(format!("--density {other}: expected summation or rest")),
                }
            }
            _ => pos.push(a.clone()),
        }
    }
    let [out, n] = &pos[..] else {
        return Err("usage: ball_frame OUT_DIR PARTICLES [options]".into());
    };
    let n: usize = n.parse().map_err(|_| format!("bad particle count {n}"))?;
    let out = PathBuf::from(out);
    let (positions, radius) = jittered_ball(n, dx, jitter);
    let h = ratio * dx;
    let mass = rho0 * dx * dx * dx;
    let densities = if summation {
        summation_density(&positions, h, mass)
    } else {
        vec![rho0; positions.len()]
    };
    let count = positions.len();
    let meta = FrameMeta {
        frame: 0,
        time: 0.0,
        kernel: KernelKind::CubicSpline,
        h,
        spacing: dx,
        rho0,
    };
    let frame = ParticleFrame {
        densities,
        ..ParticleFrame::at_rest(meta, positions, mass, rho0)
    };
    let dir = out.join("particles");
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let path = dir.join("frame_0000.ply");
    ooze_io::write_atomic(&path, |w| ooze_io::write_frame(w, &frame))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    println!(
        "{}: {count} particles, radius {radius} m, spacing {dx} m, h {h} m",
        path.display()
    );
    Ok(())
}

/// A lattice ball of about `n` particles of spacing `dx` about the origin, each moved by up
/// to `jitter` spacings along each axis (a fixed pseudo-random sequence); and its radius.
fn jittered_ball(n: usize, dx: f32, jitter: f32) -> (Vec<[f32; 3]>, f32) {
    let radius = (3.0 * n as f64 / (4.0 * std::f64::consts::PI)).cbrt() as f32 * dx;
    let m = (radius / dx).ceil() as i32 + 1;
    let mut s = 0x9e3779b97f4a7c15u64;
    let mut rnd = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    };
    let mut positions = Vec::with_capacity(n + n / 10);
    for i in -m..=m {
        for j in -m..=m {
            for k in -m..=m {
                let p = [i as f32 * dx, j as f32 * dx, k as f32 * dx];
                if p[0] * p[0] + p[1] * p[1] + p[2] * p[2] <= radius * radius {
                    positions.push(p.map(|c| c + jitter * dx * rnd()));
                }
            }
        }
    }
    (positions, radius)
}

/// Copies the frame at `input` into `pos[0]/particles/` with summation densities.
fn resum(pos: &[String], input: &str) -> Result<(), String> {
    let [out] = pos else {
        return Err("usage: ball_frame OUT_DIR --resum FRAME.ply".into());
    };
    let mut frame =
        ooze_io::read_frame_file(std::path::Path::new(input)).map_err(|e| e.to_string())?;
    if frame.meta.kernel != KernelKind::CubicSpline
        || frame.masses.iter().any(|&m| m != frame.masses[0])
    {
        return Err(format!(
            "{input}: --resum needs a cubic-spline frame of equal masses"
        ));
    }
    frame.densities = summation_density(&frame.positions, frame.meta.h, frame.masses[0]);
    let dir = PathBuf::from(out).join("particles");
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let path = dir.join("frame_0000.ply");
    ooze_io::write_atomic(&path, |w| ooze_io::write_frame(w, &frame))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    println!(
        "{}: {} particles, summation densities",
        path.display(),
        frame.len()
    );
    Ok(())
}

/// rho_i = sum_j m W(|x_i - x_j|, h), self included, by a hashed grid of cell 2h.
fn summation_density(positions: &[[f32; 3]], h: f32, mass: f32) -> Vec<f32> {
    let kernel = CubicSpline::new(h);
    let cell = kernel.support();
    let key = |p: &[f32; 3]| p.map(|c| (c / cell).floor() as i32);
    let mut grid: HashMap<[i32; 3], Vec<u32>> = HashMap::new();
    for (i, p) in positions.iter().enumerate() {
        grid.entry(key(p)).or_default().push(i as u32);
    }
    positions
        .par_iter()
        .map(|p| {
            let c = key(p);
            let mut rho = 0.0f32;
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        if let Some(list) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) {
                            for &j in list {
                                let q = positions[j as usize];
                                let r = ((p[0] - q[0]).powi(2)
                                    + (p[1] - q[1]).powi(2)
                                    + (p[2] - q[2]).powi(2))
                                .sqrt();
                                rho += kernel.w(r);
                            }
                        }
                    }
                }
            }
            rho * mass
        })
        .collect()
}
