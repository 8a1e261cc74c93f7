//! `ooze run`: simulate a scene, writing particle frames and `run.json`.

use crate::progress::Progress;
pub use crate::quality::Quality;
use crate::report::{RunReport, REPORT_FILE};
use crate::scene::{ParticleFormat, Scene};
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

    let started = Instant::now();
    let initial = scene.initial_state();
    let mut sim = Simulation::new(scene.file.sim_config(), initial)
        .map_err(|e| anyhow::anyhow!("{}: {e}", scene_path.display()))?;

    // Only now, with the scene known to be good, touch the output folder.
    let particles_dir = out_dir.join("particles");
    std::fs::create_dir_all(&particles_dir)
        .with_context(|| format!("cannot create {}", particles_dir.display()))?;
    remove_stale_frames(&particles_dir)?;

    let fps = scene.file.time.fps;
    let frames = (end * fps + 1e-9).floor() as u32;
    let mut report = RunReport::new(&scene, &sim);
    let progress = Progress::new(frames as u64, args.quiet);
    let formats = &scene.file.output.particle_formats;
    anyhow::ensure!(
        !formats.is_empty(),
        "{}: output.particle_formats = []: must name at least one of \"ply\", \"vtu\"",
        scene_path.display()
    );
    let mut pvd = Vec::new();
    write_particle_frame(&out_dir, &sim, 0, formats, &mut pvd)?;
    report.push_frame(&sim);
    let mut result = Ok(());
    for f in 1..=frames {
        let target = f as f64 / fps;
        let step = sim.advance_to(target, |s| progress.step(s.time(), s.steps()));
        if let Err(e) = step {
            result = Err(anyhow::anyhow!("{}: {e}", scene_path.display()));
            break;
        }
        write_particle_frame(&out_dir, &sim, f, formats, &mut pvd)?;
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

/// Writes the current state of `sim` as frame `index`, in each of `formats`; with VTU,
/// rewrites `particles.pvd` (every frame so far with its time) after the frame.
fn write_particle_frame(
    out_dir: &Path,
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
        let path = frame_path(out_dir, index);
        write_atomic(&path, |w| write_frame(w, &frame))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    if formats.contains(&ParticleFormat::Vtu) {
        let name = format!("frame_{index:04}.vtu");
        let path = out_dir.join("particles").join(&name);
        write_atomic(&path, |w| ooze_io::vtk::write_frame_vtu(w, &frame))
            .with_context(|| format!("cannot write {}", path.display()))?;
        pvd.push((frame.meta.time, format!("particles/{name}")));
        let path = out_dir.join("particles.pvd");
        write_atomic(&path, |w| ooze_io::vtk::write_pvd(w, pvd))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// Removes frames of an earlier run in the same folder, so the folder holds one run.
fn remove_stale_frames(dir: &Path) -> Result<()> {
    for entry in std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))? {
        let path = entry?.path();
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if name.starts_with("frame_") && (name.ends_with(".ply") || name.ends_with(".vtu")) {
            std::fs::remove_file(&path)
                .with_context(|| format!("cannot remove stale {}", path.display()))?;
        }
    }
    let _ = std::fs::remove_file(dir.parent().unwrap_or(dir).join(REPORT_FILE));
    let _ = std::fs::remove_file(dir.parent().unwrap_or(dir).join("particles.pvd"));
    Ok(())
}
