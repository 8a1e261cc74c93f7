//! Planning a study: the `--vary`, `--set` and `--reference` specs parsed, every
//! combination's scene loaded and checked before anything runs or is written.

use super::{Knob, StudySettings, MAX_RUNS};
use crate::scene::{parse_value, Scene};
use anyhow::{bail, Context, Result};
use std::path::PathBuf;

/// Splits `s` at commas outside brackets and quotes, so `[1, 2],[3, 4]` is two values.
pub(super) fn split_top(s: &str) -> Vec<String> {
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
pub(super) fn parse_reference(spec: &str) -> Result<Vec<(String, toml::Value)>> {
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

/// A planned run: its keys and its loaded scene.
pub(super) struct Plan {
    pub values: Vec<toml::Value>,
    pub overrides: Vec<(String, toml::Value)>,
    pub scene: Scene,
}

/// A scene key and its value.
type Assignment = (String, toml::Value);

/// Everything a study will run, checked.
pub(super) struct StudyPlan {
    pub knobs: Vec<Knob>,
    /// The combinations in order, then the reference where it is not one of them.
    pub plans: Vec<Plan>,
    pub reference_index: usize,
    /// Whether the reference is one of the combinations (else it is the last plan).
    pub reference_is_combo: bool,
    pub scene_name: String,
    pub out_dir: PathBuf,
}

/// Parses the `--vary` specs; a key varied twice is an error.
fn parse_knobs(vary: &[String]) -> Result<Vec<Knob>> {
    let mut knobs: Vec<Knob> = Vec::new();
    for spec in vary {
        let k = parse_knob(spec)?;
        if knobs.iter().any(|o| o.key == k.key) {
            bail!("--vary {}: the key is varied twice", k.key);
        }
        knobs.push(k);
    }
    Ok(knobs)
}

/// Parses the `--set` specs; a key that is also varied is an error.
fn parse_fixed(set: &[String], knobs: &[Knob]) -> Result<Vec<(String, toml::Value)>> {
    let mut fixed = Vec::new();
    for s in set {
        let a = crate::scene::parse_assignment(s).map_err(|e| anyhow::anyhow!("--set {s}: {e}"))?;
        if knobs.iter().any(|k| k.key == a.0) {
            bail!("--set {s}: {} is also varied", a.0);
        }
        fixed.push(a);
    }
    Ok(fixed)
}

/// The reference's values of the knobs and any keys it sets beyond them.
fn reference_values(
    knobs: &[Knob],
    spec: Option<&str>,
) -> Result<(Vec<toml::Value>, Vec<Assignment>)> {
    let mut reference: Vec<toml::Value> = knobs.iter().map(finest).collect();
    let mut extra = Vec::new();
    if let Some(spec) = spec {
        for (key, value) in parse_reference(spec)? {
            match knobs.iter().position(|k| k.key == key) {
                Some(i) => reference[i] = value,
                None => extra.push((key, value)),
            }
        }
    }
    Ok((reference, extra))
}

/// Checks the settings and loads every run's scene; nothing is run or written.
pub(super) fn plan(args: &StudySettings) -> Result<StudyPlan> {
    let scene_path = &args.scene;
    let knobs = parse_knobs(&args.vary)?;
    let fixed = parse_fixed(&args.set, &knobs)?;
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
    let (reference, reference_extra) = reference_values(&knobs, args.reference.as_deref())?;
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
        let scene = Scene::load_with_overrides(scene_path, None, &overrides)?;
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
    Ok(StudyPlan {
        knobs,
        plans,
        reference_index,
        reference_is_combo,
        scene_name,
        out_dir,
    })
}
