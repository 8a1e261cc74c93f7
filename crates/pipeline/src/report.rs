//! `run.json`: the scene as parsed, the version, steps, times, the time-step statistics
//! and per-frame statistics. Rewritten atomically after every frame; read and written by
//! [`crate::RunDir`].

use crate::scene::{Scene, SceneFile};
use ooze_sim::{FrameStats, Simulation};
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
    /// Set when the run stopped early.
    pub error: Option<String>,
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
            error: None,
        }
    }

    pub fn push_frame(&mut self, sim: &Simulation) {
        let mut s = sim.stats();
        s.time = sim.time();
        self.frames.push(s);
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
        self.error = error;
    }
}
