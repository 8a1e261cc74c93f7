//! The study's outputs: `study.csv`, `study.md` and the plots, and `--replot`.

use super::metrics::pareto_front;
use super::plan::split_top;
use super::{short_key, value_text, Metric, StudyOutcome, StudyRow, StudySettings};
use anyhow::{Context, Result};
use ooze_io::write_atomic;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

/// Writes `study.csv`, `study.md` and `study.png` / `study.svg` into the outcome's folder.
pub(super) fn write_outputs(
    outcome: &StudyOutcome,
    args: &StudySettings,
    scene_name: &str,
) -> Result<()> {
    let out_dir = &outcome.out_dir;
    let csv = out_dir.join("study.csv");
    write_atomic(&csv, |w| w.write_all(to_csv(outcome).as_bytes()))
        .with_context(|| format!("cannot write {}", csv.display()))?;
    let md = out_dir.join("study.md");
    let text = to_markdown(outcome, &command_line(args), args.metric, scene_name);
    write_atomic(&md, |w| w.write_all(text.as_bytes()))
        .with_context(|| format!("cannot write {}", md.display()))?;
    let title = format!("{scene_name}: error against cost");
    crate::plot::write_plots(
        &out_dir.join("study"),
        &title,
        &plot_points(outcome, args.metric),
        args.metric.label(),
    )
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
pub(super) fn to_csv(s: &StudyOutcome) -> String {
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
pub(super) fn to_markdown(s: &StudyOutcome, command: &str, metric: Metric, scene: &str) -> String {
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
