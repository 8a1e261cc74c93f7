//! The paper's claims as scenario tests (issue 2's acceptance): the three sphere drops
//! and the two bunnies, run end to end through `ooze run` on the shipped scenes.
//!
//! Heights are vertical extents of the particle cloud (top minus bottom), so the drop
//! height does not enter: "final over initial" compares the resting blob with the
//! undeformed body, "recovery" the resting blob with its flattest moment.

use crate::util::{root, temp_dir};
use ooze_io::read_frame_file;
use ooze_pipeline::{run, RunSettings};
use ooze_pipeline::{NoProgress, RunDir, RunReport};
use std::path::PathBuf;

fn run_scene(name: &str) -> (PathBuf, RunReport) {
    run_scene_with(name, &[])
}

/// As [`run_scene`], with `--set` keys.
fn run_scene_with(name: &str, set: &[&str]) -> (PathBuf, RunReport) {
    let out = temp_dir(&format!("{name}{}", set.len()));
    let settings = RunSettings {
        no_mesh: true,
        no_render: true,
        overrides: set
            .iter()
            .map(|s| ooze_pipeline::parse_assignment(s).expect("a valid --set"))
            .collect(),
        ..RunSettings::new(root().join(format!("scenes/{name}.toml")), &out)
    };
    let outcome = run(&settings, &NoProgress).unwrap_or_else(|e| panic!("{name}: {e:#}"));
    (out, outcome.report)
}

struct Shape {
    final_over_initial: f64,
    recovery: f64,
}

/// Checks the invariants every paper run must hold, and returns its height ratios.
fn check_run(name: &str, report: &RunReport) -> Shape {
    assert!(report.error.is_none(), "{name}: {:?}", report.error);
    let frames = &report.frames;
    assert!(frames.len() > 10);
    let height = |f: &ooze_sim::FrameStats| f.bbox_max[1] - f.bbox_min[1];
    let peak_ke = frames.iter().map(|f| f.kinetic).fold(0.0, f64::max);
    for f in frames {
        assert!(
            f.bbox_min[1] >= 0.0,
            "{name}: a particle below the floor at t = {}",
            f.time
        );
        assert!(f.kinetic.is_finite() && f.potential.is_finite());
    }
    let last = frames.last().unwrap();
    assert!(
        last.kinetic < 0.01 * peak_ke,
        "{name}: final kinetic energy {} is not below 1% of its peak {peak_ke}",
        last.kinetic
    );
    let min_height = frames.iter().map(height).fold(f64::INFINITY, f64::min);
    let shape = Shape {
        final_over_initial: height(last) / height(&frames[0]),
        recovery: height(last) / min_height,
    };
    let density_error = frames
        .iter()
        .map(|f| f.density_error_max)
        .fold(0.0, f64::max);
    eprintln!(
        "{name}: final/initial {:.3}, recovery {:.3}, final height {:.3} m, max density error \
         {density_error:.3}; {} steps ({:?}), {:.1} s wall",
        shape.final_over_initial,
        shape.recovery,
        height(last),
        report.steps,
        report.dt.limited_by,
        report.wall_time_s
    );
    shape
}

#[test]
fn sphere_drops_rank_as_the_paper_says() {
    let shapes: Vec<Shape> = ["sphere_drop_a", "sphere_drop_b", "sphere_drop_c"]
        .iter()
        .map(|name| {
            let (out, report) = run_scene(name);
            let _ = std::fs::remove_dir_all(out);
            check_run(name, &report)
        })
        .collect();
    let (a, b, c) = (&shapes[0], &shapes[1], &shapes[2]);
    // Same k: the larger mu (b) is more elastic and keeps more height than a.
    // Same mu: the smaller k (c) flows less plastically and keeps more height than b.
    assert!(
        c.final_over_initial > b.final_over_initial && b.final_over_initial > a.final_over_initial,
        "final/initial heights a {:.3}, b {:.3}, c {:.3}",
        a.final_over_initial,
        b.final_over_initial,
        c.final_over_initial
    );
    // ... and recovers its shape better after the impact.
    assert!(
        c.recovery > b.recovery,
        "recovery b {:.3}, c {:.3}",
        b.recovery,
        c.recovery
    );
}

/// Mean distance from each initial particle, moved by the mean displacement, to the
/// nearest final particle (brute force).
fn shape_distance(out: &std::path::Path, last: u32) -> f64 {
    let dir = RunDir::new(out);
    let first = read_frame_file(&dir.particle_frame(0)).unwrap();
    let end = read_frame_file(&dir.particle_frame(last)).unwrap();
    let mean = |v: &[[f32; 3]]| {
        let mut m = [0.0f64; 3];
        for p in v {
            for a in 0..3 {
                m[a] += p[a] as f64 / v.len() as f64;
            }
        }
        m
    };
    let (m0, m1) = (mean(&first.positions), mean(&end.positions));
    let shift: Vec<f64> = (0..3).map(|a| m1[a] - m0[a]).collect();
    let total: f64 = first
        .positions
        .iter()
        .map(|p| {
            let q: Vec<f64> = (0..3).map(|a| p[a] as f64 + shift[a]).collect();
            end.positions
                .iter()
                .map(|r| (0..3).map(|a| (r[a] as f64 - q[a]).powi(2)).sum::<f64>())
                .fold(f64::INFINITY, f64::min)
                .sqrt()
        })
        .sum();
    total / first.positions.len() as f64
}

#[test]
fn bunnies_rank_as_the_paper_says() {
    let mut results = Vec::new();
    for name in ["bunny_a", "bunny_b"] {
        let (out, report) = run_scene(name);
        let shape = check_run(name, &report);
        let distance = shape_distance(&out, report.frames.len() as u32 - 1);
        let _ = std::fs::remove_dir_all(out);
        results.push((shape, distance));
    }
    let ((a, da), (b, db)) = (&results[0], &results[1]);
    eprintln!("bunny shape distance (mean, after removing the mean translation): a {da:.4} m, b {db:.4} m");
    // Larger k and smaller mu (a): more plastic, less elastic, so it sinks more ...
    assert!(
        b.final_over_initial > a.final_over_initial,
        "final/initial a {:.3}, b {:.3}",
        a.final_over_initial,
        b.final_over_initial
    );
    // ... and b's final cloud stays closer to its initial shape.
    assert!(db < da, "shape distance a {da:.4} m, b {db:.4} m");
}

const DFSPH: &str = "solver.pressure=divergence_free";

/// Issue 11: with DFSPH every frame's mean compression, mean over the particles of
/// max(rho - rho0, 0) / rho0 from the frame file's densities, is under the solver's
/// density tolerance (1e-3); the solver's own error, the mean |rho*_i - rho_i(0)| / rho0
/// against each particle's rest density (its initial summation density), is at most the
/// tolerance in every frame's statistics; no solve stopped at `max_iterations`, and
/// run.json holds the solver's statistics for every frame.
fn check_density(name: &str, out: &std::path::Path, report: &RunReport) {
    assert_eq!(report.solver_frames.len(), report.frames.len(), "{name}");
    assert!(
        report.solver_warnings.is_empty(),
        "{name}: {:?}",
        report.solver_warnings
    );
    let rho0 = report.scene.material.rho0;
    let tol = report.scene.solver.density_tolerance;
    let own = report
        .solver_frames
        .iter()
        .map(|f| f.density_error)
        .fold(0.0, f64::max);
    assert!(
        own <= tol,
        "{name}: density solve's error {own:e} over {tol:e}"
    );
    let mut worst = 0.0f64;
    for f in 0..report.frames.len() as u32 {
        let frame = read_frame_file(&RunDir::new(out).particle_frame(f)).unwrap();
        let n = frame.densities.len() as f64;
        let err: f64 = frame
            .densities
            .iter()
            .map(|&r| (r as f64 - rho0).max(0.0) / rho0)
            .sum::<f64>()
            / n;
        worst = worst.max(err);
    }
    eprintln!(
        "{name} (DFSPH): worst frame's mean compression {worst:.2e}, solver error against the \
         rest density {own:.2e}, tolerance {tol:e}"
    );
    assert!(
        worst < tol,
        "{name}: mean compression {worst:e} over {tol:e}"
    );
}

/// The paper's ranking of the sphere drops, with DFSPH.
#[test]
fn sphere_drops_rank_as_the_paper_says_with_dfsph() {
    let shapes: Vec<Shape> = ["sphere_drop_a", "sphere_drop_b", "sphere_drop_c"]
        .iter()
        .map(|name| {
            let (out, report) = run_scene_with(name, &[DFSPH]);
            check_density(name, &out, &report);
            let _ = std::fs::remove_dir_all(out);
            check_run(name, &report)
        })
        .collect();
    let (a, b, c) = (&shapes[0], &shapes[1], &shapes[2]);
    eprintln!(
        "DFSPH final/initial heights a {:.3}, b {:.3}, c {:.3}; recovery b {:.3}, c {:.3}",
        a.final_over_initial, b.final_over_initial, c.final_over_initial, b.recovery, c.recovery
    );
    assert!(
        c.final_over_initial > b.final_over_initial && b.final_over_initial > a.final_over_initial,
        "final/initial heights a {:.3}, b {:.3}, c {:.3}",
        a.final_over_initial,
        b.final_over_initial,
        c.final_over_initial
    );
    assert!(
        c.recovery > b.recovery,
        "recovery b {:.3}, c {:.3}",
        b.recovery,
        c.recovery
    );
}

/// The paper's ranking of the bunnies, with DFSPH (measured: final/initial a 0.441 < b
/// 0.771; bunny_b's final kinetic energy 7.3e-4 of its peak, `check_run` asks 1%).
#[test]
fn bunnies_rank_as_the_paper_says_with_dfsph() {
    let mut shapes = Vec::new();
    for name in ["bunny_a", "bunny_b"] {
        let (out, report) = run_scene_with(name, &[DFSPH]);
        check_density(name, &out, &report);
        let _ = std::fs::remove_dir_all(out);
        shapes.push(check_run(name, &report));
    }
    let (a, b) = (&shapes[0], &shapes[1]);
    eprintln!(
        "DFSPH bunny final/initial a {:.3}, b {:.3}",
        a.final_over_initial, b.final_over_initial
    );
    assert!(
        b.final_over_initial > a.final_over_initial,
        "final/initial a {:.3}, b {:.3}",
        a.final_over_initial,
        b.final_over_initial
    );
}
