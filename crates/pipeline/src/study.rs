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

use crate::compare::compare_files;
use crate::mesh::mesh_run;
use crate::progress::{Event, NoProgress, Progress, Stage};
use crate::report::RunReport;
use crate::run::{run, RunSettings};
use crate::run_dir::RunDir;
use crate::scene::{parse_value, Scene};
use anyhow::{bail, Context, Result};
use ooze_io::write_atomic;
use ooze_mesh::MeshFormat;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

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

/// Splits `s` at commas outside brackets and quotes, so `[1, 2],[3, 4]` is two values.
fn split_top(s: &str) -> Vec<String> {
    let (mut out, mut cur, mut depth, mut quote) = (Vec::new(), String::new(), 0i32, None);
    for c in s.chars() {
        match (c, quote) {
            ('"' | '\'', None) => quote = Some(c),
            (q, Some(open)) if q == open => quote = None,
            ('[' | '{', None) => depth += 1,
            (']' | '}', None) => depth -= 1,
            (',', None) if depth == 0 => {
                out.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        cur.push(c);
    }
    out.push(cur);
    out
}

/// Parses `KEY=V1,V2,...`.
pub fn parse_knob(spec: &str) -> Result<Knob> {
    let Some((key, list)) = spec.split_once('=') else {
        bail!("--vary {spec}: expected KEY=V1,V2,... (e.g. particles.resolution=0.5,1,2)")
    };
    let key = key.trim().to_string();
    if key.is_empty() {
        bail!("--vary {spec}: no key before `=`");
    }
    let mut values = Vec::new();
    for v in split_top(list) {
        let parsed = parse_value(&v).map_err(|e| anyhow::anyhow!("--vary {spec}: {e}"))?;
        if values.contains(&parsed) {
            bail!("--vary {spec}: {key} = {parsed} is listed twice");
        }
        values.push(parsed);
    }
    Ok(Knob { key, values })
}

/// Parses `--reference KEY=V,KEY=V`.
pub fn parse_reference(spec: &str) -> Result<Vec<(String, toml::Value)>> {
    split_top(spec)
        .iter()
        .map(|a| {
            crate::scene::parse_assignment(a)
                .map_err(|e| anyhow::anyhow!("--reference {spec}: {e}"))
        })
        .collect()
}

/// The finest of a knob's values (see [`StudySettings::reference`]).
pub fn finest(knob: &Knob) -> toml::Value {
    let num = |v: &toml::Value| match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    };
    let pick = |larger: bool| {
        knob.values
            .iter()
            .filter(|v| num(v).is_some())
            .max_by(|a, b| {
                let (a, b) = (num(a).unwrap_or(0.0), num(b).unwrap_or(0.0));
                let o = a.partial_cmp(&b).unwrap_or(std::cmp::Ordering::Equal);
                if larger {
                    o
                } else {
                    o.reverse()
                }
            })
            .cloned()
    };
    let v = match knob.key.as_str() {
        "particles.resolution" => pick(true),
        "particles.spacing" | "time.cfl" | "time.dt" | "time.dt_max" | "mesh.cell_size" => {
            pick(false)
        }
        _ => None,
    };
    v.unwrap_or_else(|| knob.values[0].clone())
}

/// Every combination of the knobs' values, the first knob varying slowest.
pub fn combinations(knobs: &[Knob]) -> Vec<Vec<toml::Value>> {
    let mut out = vec![Vec::new()];
    for k in knobs {
        out = out
            .into_iter()
            .flat_map(|prefix| {
                k.values.iter().map(move |v| {
                    let mut c = prefix.clone();
                    c.push(v.clone());
                    c
                })
            })
            .collect();
    }
    out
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

/// Peak resident memory so far (VmHWM), in bytes.
fn peak_rss() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: u64 = s
        .lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    Some(kb * 1024)
}

/// Resets VmHWM to the current resident size (Linux: `5` to /proc/self/clear_refs).
fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// A planned run: its keys and its loaded scene.
struct Plan {
    values: Vec<toml::Value>,
    overrides: Vec<(String, toml::Value)>,
    scene: Scene,
}

/// Runs the study.
pub fn study(args: &StudySettings, progress: &dyn Progress) -> Result<StudyOutcome> {
    let scene_path = args.scene.clone();
    // ---- Everything checked before anything runs or is written.
    let mut knobs: Vec<Knob> = Vec::new();
    for spec in &args.vary {
        let k = parse_knob(spec)?;
        if knobs.iter().any(|o| o.key == k.key) {
            bail!("--vary {}: the key is varied twice", k.key);
        }
        knobs.push(k);
    }
    let mut fixed = Vec::new();
    for s in &args.set {
        let a = crate::scene::parse_assignment(s).map_err(|e| anyhow::anyhow!("--set {s}: {e}"))?;
        if knobs.iter().any(|k| k.key == a.0) {
            bail!("--set {s}: {} is also varied", a.0);
        }
        fixed.push(a);
    }
    if let Some(t) = args.until {
        anyhow::ensure!(
            t.is_finite() && t > 0.0,
            "--until = {t}: must be positive and finite"
        );
    }
    if args.threads == Some(0) {
        bail!("--threads = 0: must be at least 1");
    }
    let combos = combinations(&knobs);
    let mut reference: Vec<toml::Value> = knobs.iter().map(finest).collect();
    let mut reference_extra = Vec::new();
    if let Some(spec) = &args.reference {
        for (key, value) in parse_reference(spec)? {
            match knobs.iter().position(|k| k.key == key) {
                Some(i) => reference[i] = value,
                None => reference_extra.push((key, value)),
            }
        }
    }
    let reference_is_combo = reference_extra.is_empty() && combos.contains(&reference);
    let total = combos.len() + usize::from(!reference_is_combo);
    if total > MAX_RUNS && !args.force {
        bail!(
            "--vary: {} combinations{} make {total} runs, more than the limit of {MAX_RUNS}; \
             vary fewer values, or pass --force",
            combos.len(),
            if reference_is_combo {
                ""
            } else {
                " and the reference"
            }
        );
    }
    let plan = |values: &[toml::Value], extra: &[(String, toml::Value)]| -> Result<Plan> {
        let mut overrides = fixed.clone();
        overrides.extend(
            knobs
                .iter()
                .map(|k| k.key.clone())
                .zip(values.iter().cloned()),
        );
        overrides.extend(extra.iter().cloned());
        let scene = Scene::load_with_overrides(&scene_path, None, &overrides)?;
        scene
            .file
            .mesh
            .validate()
            .map_err(|e| anyhow::anyhow!("{}: {e}", scene_path.display()))?;
        Ok(Plan {
            values: values.to_vec(),
            overrides,
            scene,
        })
    };
    let mut plans = Vec::new();
    for c in &combos {
        plans.push(plan(c, &[])?);
    }
    let reference_index = if reference_is_combo {
        combos.iter().position(|c| *c == reference).unwrap_or(0)
    } else {
        plans.push(plan(&reference, &reference_extra).context("the reference run")?);
        plans.len() - 1
    };
    let scene_name = plans[0].scene.name();
    let out_dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(format!("study_{scene_name}")));

    // ---- The runs, the reference first so a failure there stops the study early.
    let runs_dir = out_dir.join("runs");
    std::fs::create_dir_all(&runs_dir)
        .with_context(|| format!("cannot create {}", runs_dir.display()))?;
    progress.begin(Stage::Study, plans.len() as u64);
    let mut order: Vec<usize> = vec![reference_index];
    order.extend((0..plans.len()).filter(|&i| i != reference_index));
    // (report, mesh seconds, peak RSS, run folder, why it failed)
    type Measured = (RunReport, f64, u64, PathBuf, Option<String>);
    let mut measured: Vec<Option<Measured>> = vec![None; plans.len()];
    // Runs whose scenes differ only in [mesh] / [render] simulate the same thing (the
    // simulation does not depend on the thread count): the first one runs, the others mesh
    // a copy of its final particle frame with their own settings and are charged its
    // simulation time.
    let sim_key = |p: &Plan| {
        let mut f = p.scene.file.clone();
        f.mesh = Default::default();
        f.render = Default::default();
        serde_json::to_string(&f).unwrap_or_default()
    };
    let mut simulated: std::collections::HashMap<String, usize> = Default::default();
    let mut reused_from: Vec<Option<usize>> = vec![None; plans.len()];
    for i in order {
        let p = &plans[i];
        let label = if i == reference_index && !reference_is_combo {
            format!("reference {}", label_of(&knobs, &p.values))
        } else {
            label_of(&knobs, &p.values)
        };
        progress.event(Event::Working(label.clone()));
        let run_dir = runs_dir.join(format!("run_{i:02}"));
        let dir = RunDir::new(&run_dir);
        let key = sim_key(p);
        if let Some(&j) = simulated.get(&key) {
            let (mut report, _, rss, src_dir, failure) =
                measured[j].clone().expect("the source ran");
            reused_from[i] = Some(j);
            report.scene = p.scene.file.clone();
            let _ = std::fs::remove_dir_all(&run_dir);
            dir.prepare_particles()?;
            dir.write_report(&report)?;
            if failure.is_some() {
                measured[i] = Some((report, 0.0, rss, run_dir, failure));
                progress.advance(Stage::Study);
                continue;
            }
            let last = report.frames.len().saturating_sub(1) as u32;
            let from = RunDir::new(&src_dir).particle_frame(last);
            let to = dir.particle_frame(last);
            std::fs::copy(&from, &to)
                .with_context(|| format!("cannot copy {} to {}", from.display(), to.display()))?;
            let mesh_s = mesh_final_frame(&p.scene.file.mesh, &run_dir, last)
                .with_context(|| format!("study run {i} ({label}): meshing the final frame"))?;
            measured[i] = Some((report, mesh_s, rss, run_dir, None));
            progress.advance(Stage::Study);
            continue;
        }
        simulated.insert(key, i);
        let have_reset = reset_peak_rss();
        let run_settings = RunSettings {
            until: args.until,
            threads: args.threads,
            no_mesh: true,
            no_render: true,
            overrides: p.overrides.clone(),
            // The study owns its run folders: a rerun of the study replaces them.
            force: true,
            ..RunSettings::new(&scene_path, &run_dir)
        };
        // A run that fails (a NaN, a particle leaving the domain) is a result, not the end of
        // the study: it is recorded with its error and no accuracy. The reference must run.
        let outcome = match run(&run_settings, &NoProgress) {
            Ok(o) => o,
            Err(e) if i != reference_index => {
                let report = dir
                    .read_report()
                    .with_context(|| format!("study run {i} ({label}) failed: {e:#}"))?;
                let rss = if have_reset {
                    peak_rss().unwrap_or(0)
                } else {
                    0
                };
                measured[i] = Some((report, 0.0, rss, run_dir, Some(format!("{e:#}"))));
                progress.event(Event::Log(format!("study run {i} ({label}) failed: {e:#}")));
                progress.advance(Stage::Study);
                continue;
            }
            Err(e) => return Err(e.context(format!("study: the reference run ({label})"))),
        };
        let last = outcome.report.frames.len().saturating_sub(1) as u32;
        let mesh_s = mesh_final_frame(&p.scene.file.mesh, &run_dir, last)
            .with_context(|| format!("study run {i} ({label}): meshing the final frame"))?;
        let rss = if have_reset {
            peak_rss().unwrap_or(0)
        } else {
            0
        };
        measured[i] = Some((outcome.report, mesh_s, rss, run_dir, None));
        progress.advance(Stage::Study);
    }
    progress.end(Stage::Study);

    // ---- Errors against the reference.
    let final_mesh = |dir: &Path, report: &RunReport| {
        RunDir::new(dir).mesh_frame(report.frames.len().saturating_sub(1) as u32, "ply")
    };
    let (ref_report, _, _, ref_dir, _) = measured[reference_index]
        .clone()
        .expect("the reference ran");
    let ref_mesh = final_mesh(&ref_dir, &ref_report);
    let mut rows = Vec::new();
    for (i, (p, m)) in plans.iter().zip(&measured).enumerate() {
        let (report, mesh_s, rss, run_dir, failure) = m.clone().expect("every run ran");
        let (hausdorff, mean_distance) = if failure.is_some() {
            (f64::NAN, f64::NAN)
        } else {
            let c = compare_files(&final_mesh(&run_dir, &report), &ref_mesh)
                .with_context(|| format!("study run {i}: comparing with the reference"))?;
            (c.hausdorff, 0.5 * (c.mean_a_to_b + c.mean_b_to_a))
        };
        let nan_if_failed = |v: f64| if failure.is_some() { f64::NAN } else { v };
        let top = |r: &RunReport| r.frames.last().map(|f| f.bbox_max[1]).unwrap_or(f64::NAN);
        let is_reference = i == reference_index;
        let mut label = label_of(&knobs, &p.values);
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
            sim_reused_from: reused_from[i].map(|j| format!("run_{j:02}")),
        });
    }
    // The front is taken over the candidates, not the yardstick: the reference's zero error
    // is there by construction, and would otherwise dominate every costlier run.
    let points: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| {
            if r.is_reference {
                (f64::NAN, f64::NAN)
            } else {
                (r.wall_s, args.metric.of(r))
            }
        })
        .collect();
    for (r, on) in rows.iter_mut().zip(pareto_front(&points)) {
        r.pareto = on;
    }

    // ---- The outputs.
    let outcome = StudyOutcome {
        out_dir: out_dir.clone(),
        knobs,
        rows,
    };
    let csv = out_dir.join("study.csv");
    write_atomic(&csv, |w| w.write_all(to_csv(&outcome).as_bytes()))
        .with_context(|| format!("cannot write {}", csv.display()))?;
    let md = out_dir.join("study.md");
    let text = to_markdown(&outcome, &command_line(args), args.metric, &scene_name);
    write_atomic(&md, |w| w.write_all(text.as_bytes()))
        .with_context(|| format!("cannot write {}", md.display()))?;
    let title = format!("{scene_name}: error against cost");
    crate::plot::write_plots(
        &out_dir.join("study"),
        &title,
        &plot_points(&outcome, args.metric),
        args.metric.label(),
    )?;
    Ok(outcome)
}

/// The total energy (kinetic + potential) of each frame, against time.
/// Meshes frame `last` of `run_dir` as PLY with the run's mesh settings; returns the seconds.
fn mesh_final_frame(settings: &ooze_mesh::MeshSettings, run_dir: &Path, last: u32) -> Result<f64> {
    let mut mesh = settings.clone();
    mesh.enabled = true;
    mesh.formats = vec![MeshFormat::Ply];
    let t = Instant::now();
    mesh_run(run_dir, &mesh, Some(last..=last), &NoProgress)?;
    Ok(t.elapsed().as_secs_f64())
}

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
pub fn energy_distance(run: &RunReport, reference: &RunReport) -> f64 {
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

fn plot_points(s: &StudyOutcome, metric: Metric) -> Vec<crate::plot::Point> {
    s.rows
        .iter()
        .map(|r| crate::plot::Point {
            cost: r.wall_s,
            error: metric.of(r),
            label: r.label.clone(),
            pareto: r.pareto,
            reference: r.is_reference,
        })
        .collect()
}

fn command_line(args: &StudySettings) -> String {
    let mut s = format!("ooze study {}", args.scene.display());
    for v in &args.vary {
        s.push_str(&format!(" --vary {v}"));
    }
    for v in &args.set {
        s.push_str(&format!(" --set {v}"));
    }
    if let Some(r) = &args.reference {
        s.push_str(&format!(" --reference {r}"));
    }
    if let Some(t) = args.until {
        s.push_str(&format!(" --until {t}"));
    }
    if let Some(t) = args.threads {
        s.push_str(&format!(" --threads {t}"));
    }
    if args.metric != Metric::Hausdorff {
        s.push_str(&format!(" --metric {:?}", args.metric).to_lowercase());
    }
    if let Some(o) = &args.out {
        s.push_str(&format!(" --out {}", o.display()));
    }
    s
}

/// The CSV columns after the varied keys.
pub const CSV_COLUMNS: [&str; 17] = [
    "reference",
    "pareto",
    "failed",
    "particles",
    "steps",
    "frames",
    "sim_wall_s",
    "mesh_wall_s",
    "wall_s",
    "sim_memory_bytes",
    "peak_rss_bytes",
    "hausdorff_m",
    "mean_distance_m",
    "height_error_m",
    "energy_distance",
    "sim_reused_from",
    "run_dir",
];

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// `study.csv`: one row per run; columns `run`, the varied keys, then [`CSV_COLUMNS`].
pub fn to_csv(s: &StudyOutcome) -> String {
    let mut out = String::from("run");
    for k in &s.knobs {
        out.push(',');
        out.push_str(&csv_field(&k.key));
    }
    for c in CSV_COLUMNS {
        out.push(',');
        out.push_str(c);
    }
    out.push('\n');
    for r in &s.rows {
        out.push_str(&r.name);
        for v in &r.values {
            out.push(',');
            out.push_str(&csv_field(&value_text(v)));
        }
        let _ = writeln!(
            out,
            ",{},{},{},{},{},{},{:.6},{:.6},{:.6},{},{},{:.6e},{:.6e},{:.6e},{:.6e},{},{}",
            r.is_reference,
            r.pareto,
            r.failure.is_some(),
            r.particles,
            r.steps,
            r.frames,
            r.sim_wall_s,
            r.mesh_wall_s,
            r.wall_s,
            r.sim_memory_bytes,
            r.peak_rss_bytes,
            r.hausdorff,
            r.mean_distance,
            r.height_error,
            r.energy_distance,
            r.sim_reused_from.as_deref().unwrap_or(""),
            csv_field(&r.run_dir.display().to_string())
        );
    }
    out
}

fn mib(b: f64) -> String {
    format!("{:.1}", b / f64::from(1u32 << 20))
}

/// `study.md`: the table, Pareto runs marked, sorted by cost.
pub fn to_markdown(s: &StudyOutcome, command: &str, metric: Metric, scene: &str) -> String {
    let mut out = format!("# Study of {scene}\n\n`{command}`\n\n");
    let _ = writeln!(
        out,
        "Errors are against the reference run (marked R); the Pareto front (marked P) is taken \
         over the other runs, on wall time (simulation + meshing the final frame) and the {}.\n",
        metric.label()
    );
    out.push_str("| run |");
    for k in &s.knobs {
        let _ = write!(out, " {} |", k.key);
    }
    out.push_str(
        " front | particles | steps | wall (s) | sim (s) | mesh (s) | sim memory (MiB) | peak RSS (MiB) | Hausdorff (m) | mean dist. (m) | height err. (m) | energy dist. |\n|---|",
    );
    for _ in &s.knobs {
        out.push_str("---|");
    }
    out.push_str("---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    let mut rows: Vec<&StudyRow> = s.rows.iter().collect();
    rows.sort_by(|a, b| a.wall_s.total_cmp(&b.wall_s));
    for r in rows {
        let _ = write!(out, "| {} |", r.name);
        for v in &r.values {
            let _ = write!(out, " {} |", value_text(v));
        }
        let mark = match (r.is_reference, r.pareto, r.failure.is_some()) {
            (_, _, true) => "failed",
            (true, _, _) => "R",
            (false, true, _) => "P",
            _ => "",
        };
        let _ = writeln!(
            out,
            " {mark} | {} | {} | {:.2} | {:.2} | {:.2} | {} | {} | {:.3e} | {:.3e} | {:.3e} | {:.3e} |",
            r.particles,
            r.steps,
            r.wall_s,
            r.sim_wall_s,
            r.mesh_wall_s,
            mib(r.sim_memory_bytes as f64),
            mib(r.peak_rss_bytes as f64),
            r.hausdorff,
            r.mean_distance,
            r.height_error,
            r.energy_distance
        );
    }
    for r in s.rows.iter() {
        if let Some(j) = &r.sim_reused_from {
            let _ = writeln!(
                out,
                "\n{} ({}) differs from {j} only in [mesh]/[render]: it meshes {j}'s final particle \
                 frame, and its sim time, steps and memory are {j}'s.",
                r.name, r.label
            );
        }
    }
    for r in s.rows.iter().filter(|r| r.failure.is_some()) {
        let _ = writeln!(
            out,
            "\n{} ({}) failed: {}",
            r.name,
            r.label,
            r.failure.as_deref().unwrap_or("")
        );
    }
    out.push_str("\n![error against wall time](study.svg)\n");
    out
}

/// `ooze study --replot DIR`: the plot again from `DIR/study.csv`, the front taken on
/// `metric`; returns the number of runs drawn from.
pub fn replot(dir: &Path, metric: Metric) -> Result<usize> {
    let path = dir.join("study.csv");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = text.lines();
    let header = split_top(lines.next().unwrap_or(""));
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{}: no column {name}", path.display()))
    };
    let first = col("reference")?;
    let (wall, reference) = (col("wall_s")?, col("reference")?);
    let err = col(match metric {
        Metric::Hausdorff => "hausdorff_m",
        Metric::Mean => "mean_distance_m",
        Metric::Height => "height_error_m",
        Metric::Energy => "energy_distance",
    })?;
    let mut points = Vec::new();
    for (n, line) in lines.enumerate() {
        let cells: Vec<String> = split_top(line)
            .into_iter()
            .map(|c| c.trim_matches('"').to_string())
            .collect();
        anyhow::ensure!(
            cells.len() == header.len(),
            "{}: row {} has {} cells, the header {}",
            path.display(),
            n + 1,
            cells.len(),
            header.len()
        );
        let num = |i: usize| cells[i].parse::<f64>().unwrap_or(f64::NAN);
        let label = (1..first)
            .map(|i| format!("{}={}", short_key(&header[i]), cells[i]))
            .collect::<Vec<_>>()
            .join(" ");
        points.push(crate::plot::Point {
            cost: num(wall),
            error: num(err),
            label,
            pareto: false,
            reference: cells[reference] == "true",
        });
    }
    let front = pareto_front(
        &points
            .iter()
            .map(|p| {
                if p.reference {
                    (f64::NAN, f64::NAN)
                } else {
                    (p.cost, p.error)
                }
            })
            .collect::<Vec<_>>(),
    );
    for (p, on) in points.iter_mut().zip(front) {
        p.pareto = on;
    }
    let name = std::fs::read_to_string(dir.join("study.md"))
        .ok()
        .and_then(|t| {
            t.lines()
                .next()
                .map(|l| l.trim_start_matches("# Study of ").to_string())
        })
        .unwrap_or_else(|| "study".into());
    crate::plot::write_plots(
        &dir.join("study"),
        &format!("{name}: error against cost"),
        &points,
        metric.label(),
    )?;
    Ok(points.len())
}
