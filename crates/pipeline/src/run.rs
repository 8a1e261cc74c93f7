//! `ooze run`: simulate a scene, writing particle frames, checkpoints and `run.json`, then
//! mesh and render as the scene says. A run killed at any point continues from its latest
//! checkpoint with [`RunSettings::resume`].

use crate::cancel::Interrupted;
use crate::mesh::mesh_run;
use crate::progress::{Progress, Stage};
pub(crate) use crate::quality::Quality;
use crate::render::render_run;
use crate::report::{Interruption, Resume, RunReport, RunStatus};
use crate::run_dir::{frame_file_name, RunDir};
use crate::run_files::{checkpoint_job, particle_frame_job, report_job};
use crate::scene::Scene;
use crate::writer::{Job, Writer};
use anyhow::{Context, Result};
use ooze_sim::Simulation;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The scene `ooze run` takes when given none.
pub(crate) const DEFAULT_SCENE: &str = "scenes/sphere_drop_b.toml";

/// What to run and how.
#[derive(Debug, Clone, Default)]
pub struct RunSettings {
    /// Scene file (TOML). Default: scenes/sphere_drop_b.toml, or with `resume` the resumed
    /// run's.
    pub scene: Option<PathBuf>,
    /// Output directory. Default: `out/<scene name>`, or with `resume` that folder.
    pub out: Option<PathBuf>,
    /// Stop at this simulated time (s) instead of the scene's time.end.
    pub until: Option<f64>,
    /// Worker threads (default: all cores).
    pub threads: Option<usize>,
    /// Particle-count multiplier (overrides particles.resolution): 10, 100, 400 ...
    pub resolution: Option<f64>,
    /// Do not mesh the frames, whatever the scene's `[mesh]` section says.
    pub no_mesh: bool,
    /// Do not render the frames, whatever the scene's `[render]` section says.
    pub no_render: bool,
    /// Speed/accuracy preset (knob values from the sphere-drop study, docs/tradeoff.md);
    /// `overrides` and `resolution` override its values.
    pub quality: Option<Quality>,
    /// Scene keys set for this run (`--set`, or a caller such as `ooze study`), after the
    /// preset.
    pub overrides: Vec<(String, toml::Value)>,
    /// Continue the run in this folder from its latest checkpoint (its scene, scene keys,
    /// `--resolution` and `--until` are taken from its run.json; a changed scene is refused).
    pub resume: Option<PathBuf>,
    /// Replace an earlier run in the output folder (its particles, meshes, pov, frames,
    /// run.json and checkpoint are removed first). Without it such a folder is refused.
    pub force: bool,
    /// Run even when the run would write more than [`MAX_FRAMES`] frames or take more than
    /// [`MAX_STEPS`] steps (estimated before the run from the first step).
    pub allow_large: bool,
}

impl RunSettings {
    /// The run of `scene` into `out`, as the scene says otherwise.
    pub fn new(scene: impl Into<PathBuf>, out: impl Into<PathBuf>) -> RunSettings {
        RunSettings {
            scene: Some(scene.into()),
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
pub(crate) fn check_steps(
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

/// The scene as parsed, as the checkpoint and its hash see it.
fn scene_json(scene: &Scene) -> Result<String> {
    Ok(serde_json::to_string(&scene.file)?)
}

/// The dotted keys whose values differ between two JSON trees (`material.nu`,
/// `body.0.radius`), for naming what changed in a scene.
pub(crate) fn changed_keys(a: &serde_json::Value, b: &serde_json::Value) -> Vec<String> {
    use serde_json::Value;
    fn walk(a: &Value, b: &Value, prefix: &str, out: &mut Vec<String>) {
        let key = |k: &str| {
            if prefix.is_empty() {
                k.to_string()
            } else {
                format!("{prefix}.{k}")
            }
        };
        match (a, b) {
            (Value::Object(x), Value::Object(y)) => {
                let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
                keys.sort();
                keys.dedup();
                for k in keys {
                    let null = Value::Null;
                    walk(
                        x.get(k).unwrap_or(&null),
                        y.get(k).unwrap_or(&null),
                        &key(k),
                        out,
                    );
                }
            }
            (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
                // A numeric array is one value ([x, y, z]); an array of tables is walked.
                if x.iter().chain(y).all(|v| !v.is_object()) {
                    if x != y {
                        out.push(prefix.to_string());
                    }
                } else {
                    for (i, (p, q)) in x.iter().zip(y).enumerate() {
                        walk(p, q, &key(&i.to_string()), out);
                    }
                }
            }
            _ if a != b => out.push(prefix.to_string()),
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk(a, b, "", &mut out);
    out
}

/// Runs `ooze run` with `args` (simulates, then meshes and renders as the scene and `args`
/// say), on a thread pool of `args.threads` workers.
pub fn run(args: &RunSettings, progress: &dyn Progress) -> Result<RunOutcome> {
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(n) = args.threads {
        anyhow::ensure!(n > 0, "--threads = 0: must be at least 1");
        pool = pool.num_threads(n);
    }
    let pool = pool.build().context("cannot start the worker threads")?;
    pool.install(|| run_in_pool(args, progress))
}

/// What `--resume` continues from.
struct ResumePoint {
    report: RunReport,
    checkpoint: ooze_io::Checkpoint,
}

fn run_in_pool(args: &RunSettings, progress: &dyn Progress) -> Result<RunOutcome> {
    let mut run = prepare(args, progress)?;
    let simulated = simulate(&mut run, progress)?;
    let wall = run.wall();
    let (dir, report) = (&run.dir, &mut run.report);
    let error = match simulated {
        Simulated::Stopped => {
            report.finish(&run.sim, wall, None);
            return Err(interrupt(dir, report, Stage::Simulate)?.into());
        }
        Simulated::Failed(e) => Some(e),
        Simulated::Done => None,
    };
    // `complete` only once meshing and rendering are done too: a run killed (kill -9)
    // while meshing stays `running`, and `--resume` meshes it again.
    if error.is_some() {
        report.status = RunStatus::Failed;
    }
    report.finish(&run.sim, wall, error.as_ref().map(|e| format!("{e:#}")));
    dir.write_report(report)?;
    if let Some(e) = error {
        return Err(e);
    }
    if let Err(e) = mesh_and_render(&run.scene, args, dir, report, progress) {
        if report.status == RunStatus::Running {
            report.status = RunStatus::Failed;
            report.error = Some(format!("{e:#}"));
            dir.write_report(report)?;
        }
        return Err(e);
    }
    report.status = RunStatus::Complete;
    dir.write_report(report)?;
    Ok(RunOutcome {
        out_dir: run.out_dir,
        report: run.report,
    })
}

/// A run ready to simulate: its scene checked, the simulation started (or restored from
/// the checkpoint), the output folder prepared and the report begun (status `running`).
struct Prepared {
    scene_path: PathBuf,
    scene: Scene,
    out_dir: PathBuf,
    dir: RunDir,
    sim: Simulation,
    /// The frame the simulation stands at (0, or the resumed checkpoint's), and the last.
    first: u32,
    frames: u32,
    /// The scene as JSON, and its hash, for the checkpoints.
    json: String,
    hash: String,
    report: RunReport,
    resumed: bool,
    /// Wall-clock seconds of the runs this one resumes, and when this one started.
    wall_before: f64,
    started: Instant,
}

impl Prepared {
    /// The job writing the checkpoint of the simulation's current state, labelled `frame`.
    fn checkpoint_job(&self, frame: u32) -> Job {
        let checkpoint = ooze_io::Checkpoint {
            scene_json: self.json.clone(),
            scene_hash: self.hash.clone(),
            frame,
            state: self.sim.state(),
        };
        checkpoint_job(&self.dir, checkpoint)
    }

    /// Wall-clock seconds so far, the resumed runs' included.
    fn wall(&self) -> f64 {
        self.wall_before + self.started.elapsed().as_secs_f64()
    }
}

/// Loads and checks everything a run needs before it writes anything: the scene (with
/// the resumed run's overrides), the frame and step counts, the earlier run or checkpoint
/// in the output folder; then starts the simulation and prepares the folder.
fn prepare(args: &RunSettings, progress: &dyn Progress) -> Result<Prepared> {
    let resume = read_resume(args)?;
    let RunScene {
        scene_path,
        overrides,
        resolution,
        scene,
        until,
    } = load_run_scene(args, resume.as_ref())?;
    for note in &scene.notes {
        progress.note(note.clone());
    }
    let out_dir = match (&args.resume, &args.out) {
        (Some(d), _) => d.clone(),
        (None, Some(o)) => o.clone(),
        (None, None) => PathBuf::from("out").join(scene.name()),
    };
    let dir = RunDir::new(&out_dir);
    let end = until.unwrap_or(scene.file.time.end);
    let frames = check_frames(&scene, end, args.allow_large)?;
    let json = scene_json(&scene)?;
    let hash = ooze_io::scene_hash(&json);

    match &resume {
        Some(r) => check_resume(r, &hash, &json, frames, &out_dir, &scene_path)?,
        None => check_no_earlier_run(&dir, args.force)?,
    }

    let started = Instant::now();
    let initial = scene.initial_state();
    let (mut sim, first) =
        start_simulation(&scene, initial, resume.as_ref(), &scene_path, &out_dir)?;
    check_steps(
        &scene,
        &sim,
        end - sim.time(),
        frames - first,
        args.allow_large,
    )?;

    // Only now, with the scene known to be good, touch the output folder.
    prepare_out_dir(&dir, resume.is_none() && args.force)?;

    let resumed = resume.is_some();
    let (mut report, wall_before) = match resume {
        None => {
            let mut report = RunReport::new(&scene, &sim);
            report.until = args.until;
            report.overrides = overrides.clone();
            report.resolution = resolution;
            (report, 0.0)
        }
        Some(r) => resumed_report(r.report, &mut sim, first, end, until),
    };
    report.status = RunStatus::Running;
    Ok(Prepared {
        scene_path,
        scene,
        out_dir,
        dir,
        sim,
        first,
        frames,
        json,
        hash,
        report,
        resumed,
        wall_before,
        started,
    })
}

/// How the simulation of a run ended.
enum Simulated {
    /// At its last frame.
    Done,
    /// Cancelled (`Progress::cancelled`) at a step boundary, with a checkpoint there.
    Stopped,
    /// The simulator refused to go on (a NaN, a particle out of the domain, ...).
    Failed(anyhow::Error),
}

/// Simulates frame after frame from `run.first`: each frame's particle files, a checkpoint
/// every `output.checkpoint_interval` frames and at the last, and run.json after each,
/// written in that order by the writer thread (`writer.rs`) while the next frame's steps
/// run; every file is written when this returns.
fn simulate(run: &mut Prepared, progress: &dyn Progress) -> Result<Simulated> {
    let mut writer = Writer::start()?;
    let outcome = simulate_frames(run, progress, &mut writer);
    let written = writer.finish();
    let outcome = outcome?;
    written?;
    Ok(outcome)
}

/// [`simulate`]'s frame loop, handing the writes to `out`.
fn simulate_frames(
    run: &mut Prepared,
    progress: &dyn Progress,
    out: &mut Writer,
) -> Result<Simulated> {
    let (first, frames) = (run.first, run.frames);
    let fps = run.scene.file.time.fps;
    let every = run.scene.file.output.checkpoint_interval(frames);
    progress.begin(Stage::Simulate, (frames - first) as u64);
    let formats = &run.scene.file.output.particle_formats;
    anyhow::ensure!(
        !formats.is_empty(),
        "{}: output.particle_formats = []: must name at least one of \"ply\", \"vtu\"",
        run.scene_path.display()
    );
    let mut pvd = kept_pvd_entries(&run.report, first);
    // A new run only: one resumed from "frame 0" has frame 0 on disk and in run.json, and
    // its state may be past it (a SIGINT checkpoint within the first interval). Doing this
    // on a resume used to count frame 0 twice (26 frames of 25, found by the kill -9 test).
    if !run.resumed {
        out.submit(particle_frame_job(&run.dir, &run.sim, 0, formats, &mut pvd))?;
        // So that a run killed before its first interval still resumes.
        out.submit(run.checkpoint_job(0))?;
        run.report.push_frame(&mut run.sim);
    }
    run.report.finish(&run.sim, run.wall_before, None);
    out.submit(report_job(&run.dir, &run.report))?;
    let mut outcome = Simulated::Done;
    for f in first + 1..=frames {
        let target = f as f64 / fps;
        let step = run.sim.advance_to_or_stop(
            target,
            |s| progress.simulated(s.time(), s.steps()),
            || progress.cancelled(),
        );
        match step {
            Err(e) => {
                outcome = Simulated::Failed(anyhow::anyhow!("{}: {e}", run.scene_path.display()));
                break;
            }
            Ok(false) => {
                // Cancelled at a step boundary: the state so far, after frame f - 1.
                out.submit(run.checkpoint_job(f - 1))?;
                outcome = Simulated::Stopped;
                break;
            }
            Ok(true) => {}
        }
        out.submit(particle_frame_job(&run.dir, &run.sim, f, formats, &mut pvd))?;
        if f % every == 0 || f == frames {
            out.submit(run.checkpoint_job(f))?;
        }
        run.report.push_frame(&mut run.sim);
        progress.advance(Stage::Simulate);
        let wall = run.wall();
        run.report.finish(&run.sim, wall, None);
        out.submit(report_job(&run.dir, &run.report))?;
    }
    progress.end(Stage::Simulate);
    Ok(outcome)
}

/// The scene a run simulates and what it was loaded with.
struct RunScene {
    scene_path: PathBuf,
    /// The resumed run's overrides, then this call's.
    overrides: Vec<(String, toml::Value)>,
    resolution: Option<f64>,
    scene: Scene,
    until: Option<f64>,
}

/// Loads the scene of `args` (or of the resumed run), its keys set.
fn load_run_scene(args: &RunSettings, resume: Option<&ResumePoint>) -> Result<RunScene> {
    let scene_path = match (&args.scene, resume) {
        (Some(p), _) => p.clone(),
        (None, Some(r)) => PathBuf::from(&r.report.scene_file),
        (None, None) => PathBuf::from(DEFAULT_SCENE),
    };
    let mut overrides = resume
        .map(|r| r.report.overrides.clone())
        .unwrap_or_default();
    overrides.extend(args.scene_overrides());
    let resolution = args.resolution.or(resume.and_then(|r| r.report.resolution));
    let scene = Scene::load_with_overrides(&scene_path, resolution, &overrides)?;
    let until = args.until.or(resume.and_then(|r| r.report.until));
    if let Some(t) = until {
        anyhow::ensure!(
            t.is_finite() && t >= 0.0,
            "--until = {t}: must be zero or positive, and finite"
        );
    }
    Ok(RunScene {
        scene_path,
        overrides,
        resolution,
        scene,
        until,
    })
}

/// A new simulation, or the resumed one restored from its checkpoint; and its first frame.
fn start_simulation(
    scene: &Scene,
    initial: ooze_sim::InitialState,
    resume: Option<&ResumePoint>,
    scene_path: &Path,
    out_dir: &Path,
) -> Result<(Simulation, u32)> {
    Ok(match resume {
        None => {
            let sim = Simulation::new(scene.file.sim_config(), initial)
                .map_err(|e| anyhow::anyhow!("{}: {e}", scene_path.display()))?;
            (sim, 0)
        }
        Some(r) => {
            let sim =
                Simulation::restore(scene.file.sim_config(), initial, r.checkpoint.state.clone())
                    .map_err(|e| anyhow::anyhow!("--resume {}: {e}", out_dir.display()))?;
            (sim, r.checkpoint.frame)
        }
    })
}

/// Clears an earlier run (with `clear`), creates `particles/` and removes stale
/// temporary files.
fn prepare_out_dir(dir: &RunDir, clear: bool) -> Result<()> {
    if clear {
        dir.clear_earlier_run()?;
    }
    let particles_dir = dir.particles_dir();
    std::fs::create_dir_all(&particles_dir)
        .with_context(|| format!("cannot create {}", particles_dir.display()))?;
    dir.remove_stale_temps()?;

    Ok(())
}

/// `--resume DIR`: the earlier run's report and checkpoint (None without `--resume`).
fn read_resume(args: &RunSettings) -> Result<Option<ResumePoint>> {
    Ok(match &args.resume {
        None => None,
        Some(d) => {
            anyhow::ensure!(
                args.out.is_none() || args.out.as_deref() == Some(d.as_path()),
                "--resume {} --out {}: a resumed run writes into its own folder",
                d.display(),
                args.out.as_ref().unwrap().display()
            );
            let rd = RunDir::new(d);
            let report = rd
                .read_report()
                .with_context(|| format!("--resume {}: no run to resume", d.display()))?;
            let checkpoint = rd.read_checkpoint().with_context(|| {
                format!(
                    "--resume {}: no checkpoint to resume from (status {:?})",
                    d.display(),
                    report.status
                )
            })?;
            Some(ResumePoint { report, checkpoint })
        }
    })
}

/// A resumed run continues the same scene from a frame before its end.
fn check_resume(
    r: &ResumePoint,
    hash: &str,
    json: &str,
    frames: u32,
    out_dir: &Path,
    scene_path: &Path,
) -> Result<()> {
    let c = &r.checkpoint;
    if c.scene_hash != hash {
        let old: serde_json::Value = serde_json::from_str(&c.scene_json).with_context(|| {
            format!(
                "{}: corrupt scene",
                RunDir::new(out_dir).checkpoint_path().display()
            )
        })?;
        let new: serde_json::Value = serde_json::from_str(json)?;
        let keys = changed_keys(&old, &new);
        anyhow::bail!(
            "--resume {}: the scene changed since the checkpoint ({}: {}); rerun with --force to start over",
            out_dir.display(),
            scene_path.display(),
            if keys.is_empty() {
                "its hash differs".to_string()
            } else {
                format!("changed keys {}", keys.join(", "))
            }
        );
    }
    // A run interrupted after its simulation (meshing, rendering) resumes there; so does
    // one killed then (still `running` with its last frame checkpointed).
    let after_sim = r.report.status == RunStatus::Running
        || (r.report.status == RunStatus::Interrupted
            && r.report
                .interrupted
                .as_ref()
                .is_some_and(|i| i.stage != "simulate"));
    if c.frame >= frames && !after_sim {
        anyhow::bail!(
            "--resume {}: the run is already complete to frame {} (t = {} s, status {:?}); nothing to resume (pass --until with a later time to extend it)",
            out_dir.display(),
            c.frame,
            c.state.time,
            r.report.status
        );
    }
    Ok(())
}

/// A new run does not overwrite an earlier one without `--force`.
fn check_no_earlier_run(dir: &RunDir, force: bool) -> Result<()> {
    if let Some(what) = dir.earlier_run() {
        if !force {
            let out_dir = dir.root();
            anyhow::bail!(
                "{}: holds an earlier run ({what}); pass --force to replace it (its particles, meshes, pov and frames are removed), or --resume {} to continue it",
                out_dir.display(),
                out_dir.display()
            );
        }
    }
    Ok(())
}

/// The earlier run's report, cut back to the checkpoint's frame `first`, with the resume
/// recorded; and its wall time so far.
fn resumed_report(
    mut report: RunReport,
    sim: &mut Simulation,
    first: u32,
    end: f64,
    until: Option<f64>,
) -> (RunReport, f64) {
    let previous_status = match report.status {
        RunStatus::Running => RunStatus::Interrupted,
        s => s,
    };
    report.frames.truncate(first as usize + 1);
    // DFSPH's per-frame statistics are aligned with `frames`.
    report.solver_frames.truncate(first as usize + 1);
    // Killed between writing the checkpoint and run.json, the report lacks the checkpoint's
    // own frame: its statistics are those of the restored state (found by the kill -9
    // test, which then counted 24 frames of 25).
    if report.frames.len() == first as usize {
        report.push_frame(sim);
    } else if report.frames.last().is_some_and(|f| f.time == sim.time()) {
        // The checkpoint (written before run.json took its frame) carries DFSPH's
        // statistics of that frame's steps, which the report holds already. (A checkpoint
        // of a cancelled run is past its frame: those steps belong to the next frame.)
        let _ = sim.take_solver_frame();
    }
    report.resumes.push(Resume {
        from_frame: first,
        from_time: sim.time(),
        from_step: sim.steps(),
        previous_status,
        until: end,
    });
    report.until = until;
    report.error = None;
    report.interrupted = None;
    let wall = report.wall_time_s;
    (report, wall)
}

/// particles.pvd lists every VTU frame so far; a resumed run starts from those it kept.
fn kept_pvd_entries(report: &RunReport, first: u32) -> Vec<(f64, String)> {
    report
        .frames
        .iter()
        .enumerate()
        .take(first as usize + 1)
        .map(|(n, f)| {
            (
                f.time,
                format!("particles/{}", frame_file_name(n as u32, "vtu")),
            )
        })
        .collect()
}

/// After a complete simulation: meshes and renders as the scene and `args` say. Cancelled
/// while meshing or rendering (SIGINT also stops POV-Ray, an error then), it records the
/// interruption in `report`.
fn mesh_and_render(
    scene: &Scene,
    args: &RunSettings,
    dir: &RunDir,
    report: &mut RunReport,
    progress: &dyn Progress,
) -> Result<()> {
    let out_dir = dir.root();
    let stop = |report: &mut RunReport, stage, e: anyhow::Error| -> anyhow::Error {
        if !progress.cancelled() {
            return e;
        }
        match interrupt(dir, report, stage) {
            Ok(i) => i.into(),
            Err(e) => e,
        }
    };
    let meshed = scene.file.mesh.enabled && !args.no_mesh;
    if meshed {
        mesh_run(out_dir, &scene.file.mesh, None, progress)
            .map_err(|e| stop(report, Stage::Mesh, e))?;
    }
    if scene.file.render.enabled && !args.no_render {
        if !meshed {
            progress.note("not rendering: rendering needs the meshes, and meshing is off".into());
        } else if !ooze_pov::povray_available() {
            progress.note(format!(
                "povray is not installed, so no pictures were rendered (Debian/Ubuntu: apt-get install povray); \
                 the meshes are in {}",
                RunDir::new(out_dir).meshes_dir().display()
            ));
        } else {
            render_run(out_dir, &scene.file.render, None, progress)
                .map_err(|e| stop(report, Stage::Render, e))?;
        }
    }
    Ok(())
}

/// Records in `run.json` that the run stopped in `stage` on a cancel (status
/// `interrupted`, where it stopped); the checkpoint is already written.
fn interrupt(dir: &RunDir, report: &mut RunReport, stage: Stage) -> Result<Interrupted> {
    let i = Interrupted {
        run_dir: dir.root().to_path_buf(),
        stage,
        time: report.simulated_time,
        step: report.steps,
        frame: report.frames.len().saturating_sub(1) as u32,
    };
    report.status = RunStatus::Interrupted;
    report.interrupted = Some(Interruption {
        stage: match stage {
            Stage::Simulate => "simulate",
            Stage::Mesh => "mesh",
            _ => "render",
        }
        .to_string(),
        time: i.time,
        step: i.step,
        frame: i.frame,
    });
    dir.write_report(report)?;
    Ok(i)
}
