//! Running a study's plans: the reference first (a failure there stops the study early),
//! each run's final frame meshed, and runs whose simulations are the same simulated once.

use super::plan::{Plan, StudyPlan};
use super::rss::{peak_rss, reset_peak_rss};
use super::{label_of, StudySettings};
use crate::mesh::mesh_run;
use crate::progress::{Event, NoProgress, Progress, Stage};
use crate::report::RunReport;
use crate::run::{run, RunSettings};
use crate::run_dir::RunDir;
use anyhow::{Context, Result};
use ooze_mesh::MeshFormat;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What one run of a study measured.
#[derive(Clone)]
pub(super) struct Measured {
    pub report: RunReport,
    /// Meshing the final frame (s).
    pub mesh_s: f64,
    /// Peak RSS during the run (0 where unknown).
    pub rss: u64,
    pub run_dir: PathBuf,
    /// Why it failed, where it did.
    pub failure: Option<String>,
    /// The plan whose simulation this run shares.
    pub reused_from: Option<usize>,
}

/// Runs whose scenes differ only in `[mesh]` / `[render]` simulate the same thing (the
/// simulation does not depend on the thread count): the first one runs, the others mesh a
/// copy of its final particle frame with their own settings and are charged its simulation
/// time.
#[derive(Default)]
struct SimCache {
    simulated: HashMap<String, usize>,
}

impl SimCache {
    /// The scene with `[mesh]` and `[render]` cleared, as text: equal keys, equal simulations.
    fn key(p: &Plan) -> String {
        let mut f = p.scene.file.clone();
        f.mesh = Default::default();
        f.render = Default::default();
        serde_json::to_string(&f).unwrap_or_default()
    }
}

/// Runs every plan, the reference first; returns what each measured, in plan order.
pub(super) fn run_all(
    args: &StudySettings,
    sp: &StudyPlan,
    progress: &dyn Progress,
) -> Result<Vec<Measured>> {
    let runs_dir = sp.out_dir.join("runs");
    std::fs::create_dir_all(&runs_dir)
        .with_context(|| format!("cannot create {}", runs_dir.display()))?;
    progress.begin(Stage::Study, sp.plans.len() as u64);
    let mut order: Vec<usize> = vec![sp.reference_index];
    order.extend((0..sp.plans.len()).filter(|&i| i != sp.reference_index));
    let mut measured: Vec<Option<Measured>> = vec![None; sp.plans.len()];
    let mut cache = SimCache::default();
    for i in order {
        let p = &sp.plans[i];
        let label = if i == sp.reference_index && !sp.reference_is_combo {
            format!("reference {}", label_of(&sp.knobs, &p.values))
        } else {
            label_of(&sp.knobs, &p.values)
        };
        progress.event(Event::Working(label.clone()));
        let run_dir = runs_dir.join(format!("run_{i:02}"));
        let key = SimCache::key(p);
        let m = if let Some(&j) = cache.simulated.get(&key) {
            let source = measured[j].as_ref().expect("the source ran");
            reuse_simulation(p, source, j, run_dir, i, &label)?
        } else {
            cache.simulated.insert(key, i);
            let m = simulate(args, p, run_dir, i, i == sp.reference_index, &label)?;
            if let Some(failure) = &m.failure {
                progress.event(Event::Log(format!(
                    "study run {i} ({label}) failed: {failure}"
                )));
            }
            m
        };
        measured[i] = Some(m);
        progress.advance(Stage::Study);
    }
    progress.end(Stage::Study);
    Ok(measured
        .into_iter()
        .map(|m| m.expect("every run ran"))
        .collect())
}

/// Plan `i` shares the simulation of `source` (plan `j`): its report is the source's with
/// this plan's scene, and the source's final particle frame is meshed with this plan's
/// mesh settings.
fn reuse_simulation(
    p: &Plan,
    source: &Measured,
    j: usize,
    run_dir: PathBuf,
    i: usize,
    label: &str,
) -> Result<Measured> {
    let dir = RunDir::new(&run_dir);
    let mut report = source.report.clone();
    report.scene = p.scene.file.clone();
    let _ = std::fs::remove_dir_all(&run_dir);
    dir.prepare_particles()?;
    dir.write_report(&report)?;
    let mut m = Measured {
        report,
        mesh_s: 0.0,
        rss: source.rss,
        run_dir,
        failure: source.failure.clone(),
        reused_from: Some(j),
    };
    if m.failure.is_some() {
        return Ok(m);
    }
    let last = m.report.frames.len().saturating_sub(1) as u32;
    let from = RunDir::new(&source.run_dir).particle_frame(last);
    let to = dir.particle_frame(last);
    std::fs::copy(&from, &to)
        .with_context(|| format!("cannot copy {} to {}", from.display(), to.display()))?;
    m.mesh_s = mesh_final_frame(&p.scene.file.mesh, &m.run_dir, last)
        .with_context(|| format!("study run {i} ({label}): meshing the final frame"))?;
    Ok(m)
}

/// Runs plan `i` as a normal run and meshes its final frame. A run that fails (a NaN, a
/// particle leaving the domain) is a result, not the end of the study: it is recorded with
/// its error and no accuracy. The reference must run.
fn simulate(
    args: &StudySettings,
    p: &Plan,
    run_dir: PathBuf,
    i: usize,
    is_reference: bool,
    label: &str,
) -> Result<Measured> {
    let dir = RunDir::new(&run_dir);
    let have_reset = reset_peak_rss();
    let rss = || {
        if have_reset {
            peak_rss().unwrap_or(0)
        } else {
            0
        }
    };
    let run_settings = RunSettings {
        until: args.until,
        threads: args.threads,
        no_mesh: true,
        no_render: true,
        overrides: p.overrides.clone(),
        // The study owns its run folders: a rerun of the study replaces them.
        force: true,
        ..RunSettings::new(&args.scene, &run_dir)
    };
    let outcome = match run(&run_settings, &NoProgress) {
        Ok(o) => o,
        Err(e) if !is_reference => {
            let report = dir
                .read_report()
                .with_context(|| format!("study run {i} ({label}) failed: {e:#}"))?;
            return Ok(Measured {
                report,
                mesh_s: 0.0,
                rss: rss(),
                run_dir,
                failure: Some(format!("{e:#}")),
                reused_from: None,
            });
        }
        Err(e) => return Err(e.context(format!("study: the reference run ({label})"))),
    };
    let last = outcome.report.frames.len().saturating_sub(1) as u32;
    let mesh_s = mesh_final_frame(&p.scene.file.mesh, &run_dir, last)
        .with_context(|| format!("study run {i} ({label}): meshing the final frame"))?;
    Ok(Measured {
        report: outcome.report,
        mesh_s,
        rss: rss(),
        run_dir,
        failure: None,
        reused_from: None,
    })
}

/// Meshes frame `last` of `run_dir` as PLY with the run's mesh settings; returns the seconds.
fn mesh_final_frame(settings: &ooze_mesh::MeshSettings, run_dir: &Path, last: u32) -> Result<f64> {
    let mut mesh = settings.clone();
    mesh.enabled = true;
    mesh.formats = vec![MeshFormat::Ply];
    let t = Instant::now();
    mesh_run(run_dir, &mesh, Some(last..=last), &NoProgress)?;
    Ok(t.elapsed().as_secs_f64())
}
