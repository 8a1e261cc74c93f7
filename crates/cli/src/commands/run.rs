//! `ooze run`: simulate a scene, writing particle frames and `run.json`.

use crate::progress::Progress;
pub use crate::quality::Quality;
use crate::report::{RunReport, REPORT_FILE};
use crate::scene::Scene;
use anyhow::{Context, Result};
use clap::Args;
use ooze_io::{write_atomic, write_frame, FrameMeta, ParticleFrame};
use ooze_sim::Simulation;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The scene `ooze run` takes when given none.
pub const DEFAULT_SCENE: &str = "scenes/sphere_drop_b.toml";

#[derive(Debug, Args, Clone, Default)]
pub struct RunArgs {
    /// Scene file (TOML). Default: scenes/sphere_drop_b.toml.
    pub scene: Option<PathBuf>,
    /// Output directory. Default: out/<scene name>.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Stop at this simulated time (s) instead of the scene's time.end.
    #[arg(long)]
    pub until: Option<f64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Particle-count multiplier (overrides particles.resolution): 10, 100, 400 ...
    #[arg(long)]
    pub resolution: Option<f64>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Do not mesh the frames, whatever the scene's [mesh] section says.
    #[arg(long)]
    pub no_mesh: bool,
    /// Do not render the frames, whatever the scene's [render] section says.
    #[arg(long)]
    pub no_render: bool,
    /// Speed/accuracy preset (knob values from the sphere-drop study, docs/tradeoff.md);
    /// `--set` and `--resolution` override its values.
    #[arg(long, value_enum)]
    pub quality: Option<Quality>,
    /// Set a scene key for this run, e.g. `--set time.cfl=0.1 --set particles.kernel=wendland_c2`
    /// (dotted key path; repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Run even when the run would write more than `MAX_FRAMES` (100000) frames or take
    /// more than `MAX_STEPS` (1e8) steps (estimated before the run from the first step).
    #[arg(long)]
    pub allow_large: bool,
    /// Scene keys set by a caller (`ooze study`), after `--quality` and `--set`.
    #[arg(skip)]
    pub overrides: Vec<(String, toml::Value)>,
}

impl RunArgs {
    /// The scene keys this run sets, in the order they apply: the preset, `--set`, then
    /// [`RunArgs::overrides`].
    pub fn scene_overrides(&self) -> Result<Vec<(String, toml::Value)>> {
        let mut out = self.quality.map(Quality::overrides).unwrap_or_default();
        for s in &self.set {
            out.push(
                crate::scene::parse_assignment(s).map_err(|e| anyhow::anyhow!("--set {s}: {e}"))?,
            );
        }
        out.extend(self.overrides.iter().cloned());
        Ok(out)
    }
}

/// What a finished run produced.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    pub out_dir: PathBuf,
    pub report: RunReport,
}

/// The most frames a run writes without `--allow-large` (each frame is a file; 1e5 frames of
/// the paper scenes are about 10 GB).
pub const MAX_FRAMES: u64 = 100_000;
/// The most time steps a run takes without `--allow-large`, estimated before the run as
/// `end / dt` of the first step (about a day for a scene of a few thousand particles).
pub const MAX_STEPS: f64 = 1e8;

/// Refuses a frame count above [`MAX_FRAMES`] (unless `allow`) or above the frame file
/// names' range, before any work; the message names `time.fps` and the limit.
pub fn check_frames(scene: &Scene, end: f64, allow: bool) -> Result<u32> {
    let fps = scene.file.time.fps;
    let frames = (end * fps + 1e-9).floor();
    let hard = u32::MAX as f64 - 1.0;
    if frames > hard || (!allow && frames > MAX_FRAMES as f64) {
        anyhow::bail!(
            "{}: time.fps = {fps}: a run to t = {end} s would write {frames:.3e} frames, more than the limit of {}{}",
            scene.path.display(),
            if frames > hard { hard } else { MAX_FRAMES as f64 },
            if frames > hard {
                " (frame numbers are 32-bit)"
            } else {
                " (lower time.fps, or pass --allow-large if you mean it)"
            }
        );
    }
    Ok(frames as u32)
}

/// Refuses a run whose estimated step count `end / dt` (the first step's dt, plus up to two
/// landing steps per frame) exceeds [`MAX_STEPS`] unless `allow`; the message names the
/// scene key that sets dt.
pub fn check_steps(
    scene: &Scene,
    sim: &Simulation,
    end: f64,
    frames: u32,
    allow: bool,
) -> Result<()> {
    let (dt, limit) = sim.next_dt();
    let steps = end / dt + 2.0 * frames as f64;
    if allow || steps <= MAX_STEPS {
        return Ok(());
    }
    let t = &scene.file.time;
    let key = match limit {
        ooze_sim::DtLimit::Fixed => format!("time.dt = {}", t.dt.unwrap_or(dt)),
        ooze_sim::DtLimit::Cap => format!("time.dt_max = {}", t.dt_max.unwrap_or(dt)),
        ooze_sim::DtLimit::Cfl => format!(
            "time.cfl = {} (with material.sound_speed and particles.spacing)",
            t.cfl
        ),
        ooze_sim::DtLimit::Viscous => format!("material.nu = {}", scene.file.material.nu),
        ooze_sim::DtLimit::Plastic => format!("material.k = {}", scene.file.material.k),
        other => format!("the {} bound", other.name()),
    };
    anyhow::bail!(
        "{}: {key}: the first step is dt = {dt:.3e} s ({} bound), so a run to t = {end} s takes about {steps:.3e} steps, more than the limit of {MAX_STEPS:.0e} (pass --allow-large if you mean it)",
        scene.path.display(),
        limit.name()
    )
}

/// The particle frame file of frame `index` in `run_dir`.
pub fn frame_path(run_dir: &Path, index: u32) -> PathBuf {
    run_dir
        .join("particles")
        .join(format!("frame_{index:04}.ply"))
}

/// Runs `ooze run` with `args`, on a thread pool of `--threads` workers.
pub fn run(args: &RunArgs) -> Result<RunOutcome> {
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(n) = args.threads {
        anyhow::ensure!(n > 0, "--threads = 0: must be at least 1");
        pool = pool.num_threads(n);
    }
    let pool = pool.build().context("cannot start the worker threads")?;
    pool.install(|| run_in_pool(args))
}

fn run_in_pool(args: &RunArgs) -> Result<RunOutcome> {
    let scene_path = args
        .scene
        .clone()
        .unwrap_or_else(|| PathBuf::from(DEFAULT_SCENE));
    let overrides = args.scene_overrides()?;
    let scene = Scene::load_with_overrides(&scene_path, args.resolution, &overrides)?;
    if let Some(t) = args.until {
        anyhow::ensure!(
            t.is_finite() && t >= 0.0,
            "--until = {t}: must be zero or positive, and finite"
        );
    }
    let out_dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(scene.name()));
    let end = args.until.unwrap_or(scene.file.time.end);
    let frames = check_frames(&scene, end, args.allow_large)?;

    let started = Instant::now();
    let initial = scene.initial_state();
    let mut sim = Simulation::new(scene.file.sim_config(), initial)
        .map_err(|e| anyhow::anyhow!("{}: {e}", scene_path.display()))?;
    check_steps(&scene, &sim, end, frames, args.allow_large)?;

    // Only now, with the scene known to be good, touch the output folder.
    let particles_dir = out_dir.join("particles");
    std::fs::create_dir_all(&particles_dir)
        .with_context(|| format!("cannot create {}", particles_dir.display()))?;
    remove_stale_frames(&particles_dir)?;

    let fps = scene.file.time.fps;
    let mut report = RunReport::new(&scene, &sim);
    let progress = Progress::new(frames as u64, args.quiet);
    write_particle_frame(&out_dir, &sim, 0)?;
    report.push_frame(&sim);
    let mut result = Ok(());
    for f in 1..=frames {
        let target = f as f64 / fps;
        let step = sim.advance_to(target, |s| progress.step(s.time(), s.steps()));
        if let Err(e) = step {
            result = Err(anyhow::anyhow!("{}: {e}", scene_path.display()));
            break;
        }
        write_particle_frame(&out_dir, &sim, f)?;
        report.push_frame(&sim);
        progress.frame(f as u64);
        report.finish(&sim, started.elapsed().as_secs_f64(), None);
        report.write(&out_dir)?;
    }
    progress.done();
    let error = result.as_ref().err().map(|e| format!("{e:#}"));
    report.finish(&sim, started.elapsed().as_secs_f64(), error);
    report.write(&out_dir)?;
    result?;
    let meshed = scene.file.mesh.enabled && !args.no_mesh;
    if meshed {
        crate::commands::mesh::mesh_run(&out_dir, &scene.file.mesh, None, args.quiet)?;
    }
    if scene.file.render.enabled && !args.no_render {
        if !meshed {
            eprintln!("note: not rendering: rendering needs the meshes, and meshing is off");
        } else if !ooze_pov::povray_available() {
            eprintln!(
                "note: povray is not installed, so no pictures were rendered (Debian/Ubuntu: apt-get install povray); \
                 the meshes are in {}",
                out_dir.join("meshes").display()
            );
        } else {
            crate::commands::render::render_run(&out_dir, &scene.file.render, None, args.quiet)?;
        }
    }
    Ok(RunOutcome { out_dir, report })
}

/// Writes the current state of `sim` as frame `index`.
fn write_particle_frame(out_dir: &Path, sim: &Simulation, index: u32) -> Result<()> {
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
    let path = frame_path(out_dir, index);
    write_atomic(&path, |w| write_frame(w, &frame))
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Removes frames of an earlier run in the same folder, so the folder holds one run.
fn remove_stale_frames(dir: &Path) -> Result<()> {
    for entry in std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))? {
        let path = entry?.path();
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if name.starts_with("frame_") && name.ends_with(".ply") {
            std::fs::remove_file(&path)
                .with_context(|| format!("cannot remove stale {}", path.display()))?;
        }
    }
    let _ = std::fs::remove_file(dir.parent().unwrap_or(dir).join(REPORT_FILE));
    Ok(())
}
