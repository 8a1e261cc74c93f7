//! `ooze study SCENE --vary KEY=V1,V2,... [--vary ...]`: the speed/accuracy trade, measured.
//!
//! Every combination of the varied scene keys is run as a normal `ooze run` (sequentially,
//! so the timings do not compete), its final frame meshed, and compared with one reference
//! run: symmetric Hausdorff and mean surface distance of the final surfaces, the error of the
//! final height (top of the particles), and the distance of the energy histories. The study
//! writes `study.csv`, `study.md` (a table) and `study.png` / `study.svg` (error against wall
//! time on log axes, the Pareto front drawn and labelled).
//!
//! Everything is checked before the first run: every combination's scene is loaded with its
//! keys set (an unknown key or a value of the wrong type or range is an error naming both),
//! and more than [`MAX_RUNS`] runs need `--force`.

mod metrics;
mod plan;
mod rss;
mod runs;
mod tables;

pub use metrics::pareto_front;
pub use plan::{combinations, finest, parse_knob};
pub use tables::{replot, CSV_COLUMNS};

use crate::progress::Progress;
use anyhow::Result;
use std::path::PathBuf;

/// The most runs (combinations plus the reference) a study starts without `force`.
pub const MAX_RUNS: usize = 64;

/// What a study varies and how it runs (the `ooze study` flags).
#[derive(Debug, Clone, Default)]
pub struct StudySettings {
    /// Scene file (TOML).
    pub scene: PathBuf,
    /// `KEY=V1,V2,...`, one per varied key; every combination is run.
    pub vary: Vec<String>,
    /// The reference run's values, `KEY=V,...`. None: the finest of each varied key's
    /// values (largest `particles.resolution`; smallest `particles.spacing`, `time.cfl`,
    /// `time.dt`, `time.dt_max`, `mesh.cell_size`; the first value listed for any other key).
    pub reference: Option<String>,
    /// `KEY=VALUE` scene keys set for every run.
    pub set: Vec<String>,
    /// Output directory. None: `out/study_<scene name>`.
    pub out: Option<PathBuf>,
    /// Stop every run at this simulated time (s) instead of the scene's `time.end`.
    pub until: Option<f64>,
    /// Worker threads per run (None: all cores).
    pub threads: Option<usize>,
    /// The error on the plot's vertical axis and the one the Pareto front is taken on.
    pub metric: Metric,
    /// Start more than [`MAX_RUNS`] runs.
    pub force: bool,
}

/// An error measure against the reference.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Metric {
    /// Symmetric Hausdorff distance of the final surfaces (m).
    #[default]
    Hausdorff,
    /// Mean surface distance of the final surfaces, both ways averaged (m).
    Mean,
    /// |final height - reference final height| (m), height = top of the particles.
    Height,
    /// RMS distance of the total-energy histories over the reference's largest |energy|.
    Energy,
}

impl Metric {
    /// The axis label.
    pub fn label(self) -> &'static str {
        match self {
            Metric::Hausdorff => "Hausdorff distance to reference (m)",
            Metric::Mean => "mean surface distance to reference (m)",
            Metric::Height => "final-height error (m)",
            Metric::Energy => "energy-history distance (relative to max |E_ref|)",
        }
    }

    pub fn of(self, r: &StudyRow) -> f64 {
        match self {
            Metric::Hausdorff => r.hausdorff,
            Metric::Mean => r.mean_distance,
            Metric::Height => r.height_error,
            Metric::Energy => r.energy_distance,
        }
    }
}

/// One varied key and its values.
#[derive(Clone, Debug, PartialEq)]
pub struct Knob {
    pub key: String,
    pub values: Vec<toml::Value>,
}

/// One run of the study and its measures.
#[derive(Clone, Debug)]
pub struct StudyRow {
    /// `run_NN`, the run's folder under `runs/`.
    pub name: String,
    /// Short label: `resolution=1 cfl=0.25`.
    pub label: String,
    /// The varied keys' values, in `--vary` order.
    pub values: Vec<toml::Value>,
    pub is_reference: bool,
    pub pareto: bool,
    pub particles: usize,
    pub steps: u64,
    pub frames: usize,
    /// Simulation wall time (s), as `run.json` has it.
    pub sim_wall_s: f64,
    /// Meshing the final frame (s).
    pub mesh_wall_s: f64,
    /// sim + mesh (s): the cost the plot and the Pareto front use.
    pub wall_s: f64,
    /// The simulation's state (`Simulation::memory_bytes`).
    pub sim_memory_bytes: usize,
    /// Peak resident memory of the process during the run (VmHWM, reset before each run;
    /// 0 where /proc cannot say).
    pub peak_rss_bytes: u64,
    pub hausdorff: f64,
    pub mean_distance: f64,
    pub height_error: f64,
    pub energy_distance: f64,
    pub run_dir: PathBuf,
    /// Why the run stopped early, where it did (its errors are then NaN).
    pub failure: Option<String>,
    /// The run whose simulation this one shares (its scene differs only in `[mesh]` or
    /// `[render]`): its final particle frame was meshed with this run's settings, and its
    /// simulation time and memory are this run's.
    pub sim_reused_from: Option<String>,
}

/// What a study produced.
#[derive(Clone, Debug)]
pub struct StudyOutcome {
    pub out_dir: PathBuf,
    pub knobs: Vec<Knob>,
    /// The combinations in order, then the reference where it is not one of them.
    pub rows: Vec<StudyRow>,
}

/// Runs the study: plans and checks every run, runs them, measures them against the
/// reference, marks the Pareto front and writes the outputs.
pub fn study(args: &StudySettings, progress: &dyn Progress) -> Result<StudyOutcome> {
    let sp = plan::plan(args)?;
    for note in &sp.plans[0].scene.notes {
        progress.note(note.clone());
    }
    let measured = runs::run_all(args, &sp, progress)?;
    let mut rows = metrics::rows(&sp, measured)?;
    metrics::mark_pareto(&mut rows, args.metric);
    let outcome = StudyOutcome {
        out_dir: sp.out_dir.clone(),
        knobs: sp.knobs,
        rows,
    };
    tables::write_outputs(&outcome, args, &sp.scene_name)?;
    Ok(outcome)
}

fn short_key(key: &str) -> &str {
    key.rsplit('.').next().unwrap_or(key)
}

fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

fn label_of(knobs: &[Knob], values: &[toml::Value]) -> String {
    knobs
        .iter()
        .zip(values)
        .map(|(k, v)| format!("{}={}", short_key(&k.key), value_text(v)))
        .collect::<Vec<_>>()
        .join(" ")
}
