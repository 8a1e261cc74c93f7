//! `ooze run`: simulate a scene, writing particle frames and `run.json`, then mesh and
//! render as the scene says.

use crate::mesh::mesh_run;
use crate::progress::{Event, Progress, Stage};
pub use crate::quality::Quality;
use crate::render::render_run;
use crate::report::RunReport;
use crate::run_dir::RunDir;
use crate::scene::Scene;
use anyhow::{Context, Result};
use ooze_io::{write_atomic, write_frame, FrameMeta, ParticleFrame};
use ooze_sim::Simulation;
use std::path::PathBuf;
use std::time::Instant;

/// The scene a run takes when given none.
pub const DEFAULT_SCENE: &str = "scenes/sphere_drop_b.toml";

/// What to run and how.
#[derive(Debug, Clone)]
pub struct RunSettings {
    /// Scene file (TOML).
    pub scene: PathBuf,
    /// Output directory. None: `out/<scene name>`.
    pub out: Option<PathBuf>,
    /// Stop at this simulated time (s) instead of the scene's `time.end`.
    pub until: Option<f64>,
    /// Worker threads (None: all cores).
    pub threads: Option<usize>,
    /// Particle-count multiplier, applied after every override (`particles.resolution`).
    pub resolution: Option<f64>,
    /// Mesh the frames when the scene's `[mesh]` section says so.
    pub mesh: bool,
    /// Render the meshes when the scene's `[render]` section says so.
    pub render: bool,
    /// Speed/accuracy preset; [`RunSettings::overrides`] override its values.
    pub quality: Option<Quality>,
    /// Scene keys set for this run (dotted key, value), after the preset.
    pub overrides: Vec<(String, toml::Value)>,
}

impl Default for RunSettings {
    fn default() -> RunSettings {
        RunSettings {
            scene: PathBuf::from(DEFAULT_SCENE),
            out: None,
            until: None,
            threads: None,
            resolution: None,
            mesh: true,
            render: true,
            quality: None,
            overrides: Vec::new(),
        }
    }
}

impl RunSettings {
    /// The run of `scene` into `out`, as the scene says otherwise.
    pub fn new(scene: impl Into<PathBuf>, out: impl Into<PathBuf>) -> RunSettings {
        RunSettings {
            scene: scene.into(),
            out: Some(out.into()),
            ..RunSettings::default()
        }
    }

    /// The scene keys this run sets, in the order they apply: the preset, then
    /// [`RunSettings::overrides`].
    pub fn scene_overrides(&self) -> Vec<(String, toml::Value)> {
        let mut out = self.quality.map(Quality::overrides).unwrap_or_default();
        out.extend(self.overrides.iter().cloned());
        out
    }
}

/// What a finished run produced.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    pub out_dir: PathBuf,
    pub report: RunReport,
}

/// Simulates the scene, writing particle frames and `run.json`, then meshes and renders
/// as the scene and `settings` say, on a thread pool of `settings.threads` workers.
pub fn run(settings: &RunSettings, progress: &dyn Progress) -> Result<RunOutcome> {
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(n) = settings.threads {
        anyhow::ensure!(n > 0, "--threads = 0: must be at least 1");
        pool = pool.num_threads(n);
    }
    let pool = pool.build().context("cannot start the worker threads")?;
    pool.install(|| run_in_pool(settings, progress))
}

fn run_in_pool(settings: &RunSettings, progress: &dyn Progress) -> Result<RunOutcome> {
    let scene_path = &settings.scene;
    let overrides = settings.scene_overrides();
    let scene = Scene::load_with_overrides(scene_path, settings.resolution, &overrides)?;
    if let Some(t) = settings.until {
        anyhow::ensure!(
            t.is_finite() && t >= 0.0,
            "--until = {t}: must be zero or positive, and finite"
        );
    }
    let out_dir = settings
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(scene.name()));
    let dir = RunDir::new(&out_dir);
    let end = settings.until.unwrap_or(scene.file.time.end);

    let started = Instant::now();
    let initial = scene.initial_state();
    let mut sim = Simulation::new(scene.file.sim_config(), initial)
        .map_err(|e| anyhow::anyhow!("{}: {e}", scene_path.display()))?;

    // Only now, with the scene known to be good, touch the output folder.
    dir.prepare_particles()?;

    let fps = scene.file.time.fps;
    let frames = (end * fps + 1e-9).floor() as u32;
    let mut report = RunReport::new(&scene, &sim);
    progress.event(Event::Begin {
        stage: Stage::Simulate,
        total: frames as u64,
    });
    write_particle_frame(&dir, &sim, 0)?;
    report.push_frame(&sim);
    let mut result = Ok(());
    for f in 1..=frames {
        let target = f as f64 / fps;
        let step = sim.advance_to(target, |s| {
            progress.event(Event::Simulated {
                time: s.time(),
                steps: s.steps(),
            })
        });
        if let Err(e) = step {
            result = Err(anyhow::anyhow!("{}: {e}", scene_path.display()));
            break;
        }
        write_particle_frame(&dir, &sim, f)?;
        report.push_frame(&sim);
        progress.event(Event::Advance(Stage::Simulate));
        report.finish(&sim, started.elapsed().as_secs_f64(), None);
        dir.write_report(&report)?;
    }
    progress.event(Event::End(Stage::Simulate));
    let error = result.as_ref().err().map(|e| format!("{e:#}"));
    report.finish(&sim, started.elapsed().as_secs_f64(), error);
    dir.write_report(&report)?;
    result?;
    let meshed = scene.file.mesh.enabled && settings.mesh;
    if meshed {
        mesh_run(&out_dir, &scene.file.mesh, None, progress)?;
    }
    if scene.file.render.enabled && settings.render {
        if !meshed {
            progress.event(Event::Note(
                "not rendering: rendering needs the meshes, and meshing is off".into(),
            ));
        } else if !ooze_pov::povray_available() {
            progress.event(Event::Note(format!(
                "povray is not installed, so no pictures were rendered (Debian/Ubuntu: apt-get install povray); \
                 the meshes are in {}",
                dir.meshes_dir().display()
            )));
        } else {
            render_run(&out_dir, &scene.file.render, None, progress)?;
        }
    }
    Ok(RunOutcome { out_dir, report })
}

/// Writes the current state of `sim` as frame `index`.
fn write_particle_frame(dir: &RunDir, sim: &Simulation, index: u32) -> Result<()> {
    let s = sim.snapshot();
    let cfg = sim.config();
    let frame = ParticleFrame {
        meta: FrameMeta {
            frame: index,
            time: s.time,
            kernel: cfg.particles.kernel,
            h: sim.h(),
            spacing: sim.spacing() as f32,
            rho0: cfg.material.rho0 as f32,
        },
        positions: s.positions,
        velocities: s.velocities,
        densities: s.densities,
        masses: s.masses,
        strain: s.strain,
    };
    let path = dir.particle_frame(index);
    write_atomic(&path, |w| write_frame(w, &frame))
        .with_context(|| format!("cannot write {}", path.display()))
}
