//! `run.json`: the scene as parsed, the version, steps, times, the time-step statistics
//! and per-frame statistics, the run's status and resume history. Rewritten atomically
//! after every frame; read and written by [`crate::RunDir`].

use crate::scene::{Scene, SceneFile};
use ooze_sim::{FrameStats, Simulation, SolverFrame, SolverWarning};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct DtReport {
    pub min: f64,
    pub mean: f64,
    pub max: f64,
    /// The bound that set dt most often.
    pub dominant: Option<String>,
    /// Steps per bound.
    pub limited_by: BTreeMap<String, u64>,
}

/// Where a run stands. A run killed outright cannot say so: its run.json keeps `running`,
/// which `ooze run --resume` records as `interrupted` in the resume history.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Simulating, meshing or rendering (or killed while it was).
    #[default]
    Running,
    /// Every frame to the end time (or `--until`) is written, and meshed and rendered as
    /// the scene and the flags ask.
    Complete,
    /// Stopped with an error (`error` says which).
    Failed,
    /// Stopped before the end and not running: stopped by SIGINT/SIGTERM (`interrupted`
    /// says where), or a `running` run found by `--resume`.
    Interrupted,
}

/// Where a run stopped on SIGINT/SIGTERM (a [`crate::Progress`] that said
/// [`crate::Progress::cancelled`]): the stage, the simulated time (s) and step reached
/// (those of the checkpoint), and the last particle frame written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Interruption {
    /// `simulate`, `mesh` or `render`.
    pub stage: String,
    pub time: f64,
    pub step: u64,
    pub frame: u32,
}

/// One `ooze run --resume`: where it continued from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Resume {
    /// The checkpoint's frame, time (s) and step.
    pub from_frame: u32,
    pub from_time: f64,
    pub from_step: u64,
    /// The status run.json held before the resume (`running` read as `interrupted`).
    pub previous_status: RunStatus,
    /// The end time of the resumed run (s).
    pub until: f64,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunReport {
    pub ooze_version: String,
    pub scene_file: String,
    pub scene: SceneFile,
    /// Fluid particles.
    pub particles: usize,
    /// Wall particles (`[[wall]]`), not part of the frames.
    #[serde(default)]
    pub wall_particles: usize,
    /// Smoothing length (m) and particle spacing (m) after the resolution knob.
    pub h: f64,
    pub spacing: f64,
    pub threads: usize,
    pub steps: u64,
    pub simulated_time: f64,
    pub wall_time_s: f64,
    pub steps_per_s: f64,
    pub frames_per_s: f64,
    pub memory_bytes: usize,
    pub mean_neighbors: f64,
    pub dt: DtReport,
    pub frames: Vec<FrameStats>,
    /// With `solver.pressure = "divergence_free"`: per frame (aligned with `frames`), the
    /// steps since the previous frame: dt range, iterations of each solve, errors reached.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub solver_frames: Vec<SolverFrame>,
    /// ... the same over the whole run ...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver_totals: Option<SolverFrame>,
    /// ... and each solve that stopped at `solver.max_iterations` (step, error reached).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub solver_warnings: Vec<SolverWarning>,
    /// Set when the run stopped early.
    pub error: Option<String>,
    #[serde(default)]
    pub status: RunStatus,
    /// `--until` (s), when given.
    #[serde(default)]
    pub until: Option<f64>,
    /// The scene keys the run set (`--quality`, `--set`, a study's), in order, and
    /// `--resolution`: what `--resume` applies again.
    #[serde(default)]
    pub overrides: Vec<(String, toml::Value)>,
    #[serde(default)]
    pub resolution: Option<f64>,
    /// Every `--resume` of this run, oldest first.
    #[serde(default)]
    pub resumes: Vec<Resume>,
    /// With status `interrupted` by a signal: where it stopped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interrupted: Option<Interruption>,
}

impl RunReport {
    pub fn new(scene: &Scene, sim: &Simulation) -> RunReport {
        RunReport {
            ooze_version: env!("CARGO_PKG_VERSION").to_string(),
            scene_file: scene.path.display().to_string(),
            scene: scene.file.clone(),
            particles: sim.len(),
            wall_particles: sim.wall_len(),
            h: sim.h() as f64,
            spacing: sim.spacing(),
            threads: rayon::current_num_threads(),
            steps: 0,
            simulated_time: 0.0,
            wall_time_s: 0.0,
            steps_per_s: 0.0,
            frames_per_s: 0.0,
            memory_bytes: sim.memory_bytes(),
            mean_neighbors: sim.mean_neighbors(),
            dt: DtReport::default(),
            frames: Vec::new(),
            solver_frames: Vec::new(),
            solver_totals: None,
            solver_warnings: Vec::new(),
            error: None,
            status: RunStatus::Running,
            until: None,
            overrides: Vec::new(),
            resolution: None,
            resumes: Vec::new(),
            interrupted: None,
        }
    }

    pub fn push_frame(&mut self, sim: &mut Simulation) {
        let mut s = sim.stats();
        s.time = sim.time();
        self.frames.push(s);
        if let Some(f) = sim.take_solver_frame() {
            self.solver_frames.push(f);
        }
    }

    pub fn finish(&mut self, sim: &Simulation, wall: f64, error: Option<String>) {
        let d = sim.dt_stats();
        self.steps = sim.steps();
        self.simulated_time = sim.time();
        self.wall_time_s = wall;
        self.steps_per_s = self.steps as f64 / wall.max(1e-9);
        self.frames_per_s = self.frames.len().saturating_sub(1) as f64 / wall.max(1e-9);
        self.dt = DtReport {
            min: d.min,
            mean: d.mean(),
            max: d.max,
            dominant: d.dominant().map(|l| l.name().to_string()),
            limited_by: d
                .limited_by
                .iter()
                .map(|(l, n)| (l.name().to_string(), *n))
                .collect(),
        };
        self.solver_totals = sim.solver_totals().cloned();
        self.solver_warnings = sim.solver_warnings().to_vec();
        self.error = error;
    }
}
