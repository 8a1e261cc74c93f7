//! `ooze run`: simulate a scene, writing particle frames and `run.json`, then mesh and
//! render as the scene says.

use crate::mesh::mesh_run;
use crate::progress::{Progress, Stage};
pub use crate::quality::Quality;
use crate::render::render_run;
use crate::report::RunReport;
use crate::run_dir::{frame_file_name, RunDir};
use crate::scene::{ParticleFormat, Scene};
use anyhow::{Context, Result};
use ooze_io::{write_atomic, write_frame, FrameMeta, ParticleFrame};
use ooze_sim::Simulation;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The scene `ooze run` takes when given none.
pub const DEFAULT_SCENE: &str = "scenes/sphere_drop_b.toml";

/// What to run and how.
#[derive(Debug, Clone, Default)]
pub struct RunSettings {
    /// Scene file (TOML). Default: scenes/sphere_drop_b.toml.
    pub scene: Option<PathBuf>,
    /// Output directory. Default: out/<scene name>.
    pub out: Option<PathBuf>,
    /// Stop at this simulated time (s) instead of the scene's time.end.
    pub until: Option<f64>,
    /// Worker threads (default: all cores).
    pub threads: Option<usize>,
    /// Particle-count multiplier (overrides particles.resolution): 10, 100, 400 ...
    pub resolution: Option<f64>,
    /// Do not mesh the frames, whatever the scene's [mesh] section says.
    pub no_mesh: bool,
    /// Do not render the frames, whatever the scene's [render] section says.
    pub no_render: bool,
    /// Speed/accuracy preset (knob values from the sphere-drop study, docs/tradeoff.md);
    /// `overrides` and `resolution` override its values.
    pub quality: Option<Quality>,
    /// Scene keys set for this run (`--set`, or a caller such as `ooze study`), after the
    /// preset.
    pub overrides: Vec<(String, toml::Value)>,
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

/// The particle frame file of frame `index` in `run_dir` ([`RunDir::particle_frame`]).
pub fn frame_path(run_dir: &Path, index: u32) -> PathBuf {
    RunDir::new(run_dir).particle_frame(index)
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

fn run_in_pool(args: &RunSettings, progress: &dyn Progress) -> Result<RunOutcome> {
    let scene_path = args
        .scene
        .clone()
        .unwrap_or_else(|| PathBuf::from(DEFAULT_SCENE));
    let overrides = args.scene_overrides();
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
    let dir = RunDir::new(&out_dir);
    let end = args.until.unwrap_or(scene.file.time.end);

    let started = Instant::now();
    let initial = scene.initial_state();
    let mut sim = Simulation::new(scene.file.sim_config(), initial)
        .map_err(|e| anyhow::anyhow!("{}: {e}", scene_path.display()))?;

    // Only now, with the scene known to be good, touch the output folder.
    dir.prepare_particles()?;

    let fps = scene.file.time.fps;
    let frames = (end * fps + 1e-9).floor() as u32;
    let mut report = RunReport::new(&scene, &sim);
    progress.begin(Stage::Simulate, frames as u64);
    let formats = &scene.file.output.particle_formats;
    anyhow::ensure!(
        !formats.is_empty(),
        "{}: output.particle_formats = []: must name at least one of \"ply\", \"vtu\"",
        scene_path.display()
    );
    let mut pvd = Vec::new();
    write_particle_frame(&dir, &sim, 0, formats, &mut pvd)?;
    report.push_frame(&mut sim);
    let mut result = Ok(());
    for f in 1..=frames {
        let target = f as f64 / fps;
        let step = sim.advance_to(target, |s| progress.simulated(s.time(), s.steps()));
        if let Err(e) = step {
            result = Err(anyhow::anyhow!("{}: {e}", scene_path.display()));
            break;
        }
        write_particle_frame(&dir, &sim, f, formats, &mut pvd)?;
        report.push_frame(&mut sim);
        progress.advance(Stage::Simulate);
        report.finish(&sim, started.elapsed().as_secs_f64(), None);
        dir.write_report(&report)?;
    }
    progress.end(Stage::Simulate);
    let error = result.as_ref().err().map(|e| format!("{e:#}"));
    report.finish(&sim, started.elapsed().as_secs_f64(), error);
    dir.write_report(&report)?;
    result?;
    let meshed = scene.file.mesh.enabled && !args.no_mesh;
    if meshed {
        mesh_run(&out_dir, &scene.file.mesh, None, progress)?;
    }
    if scene.file.render.enabled && !args.no_render {
        if !meshed {
            progress.note("not rendering: rendering needs the meshes, and meshing is off".into());
        } else if !ooze_pov::povray_available() {
            progress.note(format!(
                "povray is not installed, so no pictures were rendered (Debian/Ubuntu: apt-get install povray); \
                 the meshes are in {}",
                dir.meshes_dir().display()
            ));
        } else {
            render_run(&out_dir, &scene.file.render, None, progress)?;
        }
    }
    Ok(RunOutcome { out_dir, report })
}

/// Writes the current state of `sim` as frame `index`, in each of `formats`; with VTU,
/// rewrites `particles.pvd` (every frame so far with its time) after the frame.
fn write_particle_frame(
    dir: &RunDir,
    sim: &Simulation,
    index: u32,
    formats: &[ParticleFormat],
    pvd: &mut Vec<(f64, String)>,
) -> Result<()> {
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
        pressure: s.pressure,
        plastic_rate: s.plastic_rate,
    };
    if formats.contains(&ParticleFormat::Ply) {
        let path = dir.particle_frame(index);
        write_atomic(&path, |w| write_frame(w, &frame))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    if formats.contains(&ParticleFormat::Vtu) {
        let name = frame_file_name(index, "vtu");
        let path = dir.particles_dir().join(&name);
        write_atomic(&path, |w| ooze_io::vtk::write_frame_vtu(w, &frame))
            .with_context(|| format!("cannot write {}", path.display()))?;
        pvd.push((frame.meta.time, format!("particles/{name}")));
        let path = dir.particles_pvd_path();
        write_atomic(&path, |w| ooze_io::vtk::write_pvd(w, pvd))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}
