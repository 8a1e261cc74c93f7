//! `ooze figure`: several rendered runs as one picture, like the paper's Figures 1 and 2:
//! one row per run (labelled with its name and its mu, k, nu), one column per stage
//! (initial, middle, final frame).

use crate::run_dir::{stages, RunDir};
use anyhow::{bail, Context, Result};
use ooze_io::write_atomic;
use ooze_pov::{encode_png, figure as compose_figure, load_rgb, FigureRow};
use std::path::{Path, PathBuf};

/// `ooze figure`: which runs, where to, how large.
#[derive(Clone, Debug, Default)]
pub struct FigureSettings {
    /// Rendered run directories, one row each, top to bottom.
    pub runs: Vec<PathBuf>,
    /// Output PNG file.
    pub out: PathBuf,
    /// Tile width in pixels (None: the first run's frame width; height keeps its aspect).
    pub tile_width: Option<u32>,
}

/// A run's row label: its scene name (or the folder name), then `μ = .., k = .., ν = ..`
/// from `run.json` → `scene` → `material` (keys that are absent are left out).
pub fn run_label(run_dir: &Path) -> Result<Vec<String>> {
    let info = RunDir::new(run_dir).read_info()?.unwrap_or_default();
    let dir_name = run_dir
        .canonicalize()
        .ok()
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| run_dir.display().to_string());
    let name = info.scene.name.unwrap_or(dir_name);
    let mut params = Vec::new();
    if let Some(m) = info.scene.material {
        for (value, symbol) in [(m.mu, "\u{3bc}"), (m.k, "k"), (m.nu, "\u{3bd}")] {
            if let Some(v) = value {
                params.push(format!("{symbol} = {v}"));
            }
        }
    }
    let mut label = vec![name];
    if !params.is_empty() {
        label.push(params.join(", "));
    }
    Ok(label)
}

/// `ooze figure`: writes `args.out`; returns its path.
pub fn figure(args: &FigureSettings) -> Result<PathBuf> {
    match args.out.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("png") => {}
        _ => bail!(
            "{}: the figure is written as PNG; name it FILE.png",
            args.out.display()
        ),
    }
    let mut rows = Vec::new();
    for (i, run) in args.runs.iter().enumerate() {
        let frames_dir = RunDir::new(run).frames_dir();
        let pictures = RunDir::new(run).pictures().with_context(|| {
            format!(
                "{}: not a rendered run (run `ooze render {}` first)",
                run.display(),
                run.display()
            )
        })?;
        if pictures.is_empty() {
            bail!(
                "{}: no rendered frames (run `ooze render {}` first)",
                frames_dir.display(),
                run.display()
            );
        }
        let mut label = run_label(run)?;
        label[0] = format!("({}) {}", (b'a' + (i % 26) as u8) as char, label[0]);
        let mut images = Vec::new();
        for (_, (_, p)) in stages(&pictures) {
            images.push(load_rgb(p)?);
        }
        rows.push(FigureRow { label, images });
    }
    let tile = args.tile_width.map(|w| {
        let (fw, fh) = rows[0].images[0].dimensions();
        (
            w.max(16),
            ((fh as u64 * w.max(16) as u64) / fw as u64).max(1) as u32,
        )
    });
    let img = compose_figure(&rows, &["initial", "middle", "final"], tile)?;
    let png = encode_png(&img)?;
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create the folder", dir.display()))?;
    }
    write_atomic(&args.out, |w| std::io::Write::write_all(w, &png))
        .with_context(|| format!("{}: cannot write", args.out.display()))?;
    Ok(args.out.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn label_without_run_json_is_the_folder_name() {
        let dir = std::env::temp_dir().join(format!("ooze-label-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let want = dir.file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(run_label(&dir).unwrap(), vec![want]);
        std::fs::write(dir.join("run.json"), "{not json").unwrap();
        let e = format!("{:#}", run_label(&dir).unwrap_err());
        assert!(
            e.contains("run.json") && e.contains("not valid JSON"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
