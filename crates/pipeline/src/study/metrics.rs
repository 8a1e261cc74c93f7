//! The study's measures: each run's errors against the reference, and the Pareto front.

use super::plan::StudyPlan;
use super::runs::Measured;
use super::{label_of, Metric, StudyRow};
use crate::compare::compare_files;
use crate::report::RunReport;
use crate::run_dir::RunDir;
use anyhow::{Context, Result};
use std::path::Path;

/// One row per plan: its costs, and its errors against the reference's final frame.
pub(super) fn rows(sp: &StudyPlan, measured: Vec<Measured>) -> Result<Vec<StudyRow>> {
    let final_mesh = |dir: &Path, report: &RunReport| {
        RunDir::new(dir).mesh_frame(report.frames.len().saturating_sub(1) as u32, "ply")
    };
    let reference = &measured[sp.reference_index];
    let ref_report = reference.report.clone();
    let ref_mesh = final_mesh(&reference.run_dir, &ref_report);
    let mut rows = Vec::new();
    for (i, (p, m)) in sp.plans.iter().zip(measured).enumerate() {
        let Measured {
            report,
            mesh_s,
            rss,
            run_dir,
            failure,
            reused_from,
        } = m;
        let (hausdorff, mean_distance) = if failure.is_some() {
            (f64::NAN, f64::NAN)
        } else {
            let c = compare_files(&final_mesh(&run_dir, &report), &ref_mesh)
                .with_context(|| format!("study run {i}: comparing with the reference"))?;
            (c.hausdorff, 0.5 * (c.mean_a_to_b + c.mean_b_to_a))
        };
        let nan_if_failed = |v: f64| if failure.is_some() { f64::NAN } else { v };
        let top = |r: &RunReport| r.frames.last().map(|f| f.bbox_max[1]).unwrap_or(f64::NAN);
        let is_reference = i == sp.reference_index;
        let mut label = label_of(&sp.knobs, &p.values);
        if is_reference {
            label.push_str(" (reference)");
        }
        rows.push(StudyRow {
            name: format!("run_{i:02}"),
            label,
            values: p.values.clone(),
            is_reference,
            pareto: false,
            particles: report.particles,
            steps: report.steps,
            frames: report.frames.len(),
            sim_wall_s: report.wall_time_s,
            mesh_wall_s: mesh_s,
            wall_s: report.wall_time_s + mesh_s,
            sim_memory_bytes: report.memory_bytes,
            peak_rss_bytes: rss,
            hausdorff,
            mean_distance,
            height_error: nan_if_failed((top(&report) - top(&ref_report)).abs()),
            energy_distance: nan_if_failed(energy_distance(&report, &ref_report)),
            run_dir,
            failure,
            sim_reused_from: reused_from.map(|j| format!("run_{j:02}")),
        });
    }
    Ok(rows)
}

/// Marks the rows on the Pareto front of (wall time, `metric`). The front is taken over the
/// candidates, not the yardstick: the reference's zero error is there by construction, and
/// would otherwise dominate every costlier run.
pub(super) fn mark_pareto(rows: &mut [StudyRow], metric: Metric) {
    let points: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| {
            if r.is_reference {
                (f64::NAN, f64::NAN)
            } else {
                (r.wall_s, metric.of(r))
            }
        })
        .collect();
    for (r, on) in rows.iter_mut().zip(pareto_front(&points)) {
        r.pareto = on;
    }
}

/// Which points lie on the Pareto front when both coordinates (cost, error) are to be
/// minimised: a point is on it when no other point is at least as good in both and better in
/// one. Points with a NaN coordinate are never on it.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<bool> {
    points
        .iter()
        .map(|&(c, e)| {
            !c.is_nan()
                && !e.is_nan()
                && !points
                    .iter()
                    .any(|&(c2, e2)| c2 <= c && e2 <= e && (c2 < c || e2 < e))
        })
        .collect()
}

/// The total energy (kinetic + potential) of each frame, against time.
fn energy_history(r: &RunReport) -> Vec<(f64, f64)> {
    r.frames
        .iter()
        .map(|f| (f.time, f.kinetic + f.potential))
        .collect()
}

/// RMS over the run's frames of its total energy minus the reference's (linearly
/// interpolated to the run's frame times), divided by the largest |energy| of the reference
/// (potential energy is zero on the floor, so this is about the drop's initial energy): 0 for
/// identical histories.
pub(super) fn energy_distance(run: &RunReport, reference: &RunReport) -> f64 {
    let a = energy_history(run);
    let b = energy_history(reference);
    if a.is_empty() || b.is_empty() {
        return f64::NAN;
    }
    let at = |t: f64| -> f64 {
        match b.iter().position(|&(tb, _)| tb >= t) {
            Some(0) => b[0].1,
            Some(j) => {
                let (t0, e0) = b[j - 1];
                let (t1, e1) = b[j];
                if t1 > t0 {
                    e0 + (e1 - e0) * (t - t0) / (t1 - t0)
                } else {
                    e1
                }
            }
            None => b[b.len() - 1].1,
        }
    };
    let sq: f64 = a.iter().map(|&(t, e)| (e - at(t)).powi(2)).sum::<f64>() / a.len() as f64;
    let scale = b.iter().fold(0.0f64, |m, &(_, e)| m.max(e.abs()));
    sq.sqrt() / scale.max(1e-300)
}
