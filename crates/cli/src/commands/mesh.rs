//! `ooze mesh RUN_DIR`: surface meshes of a run's particle frames.
//!
//! Reads `RUN_DIR/particles/frame_NNNN.ply`, writes `RUN_DIR/meshes/frame_NNNN.{ply,stl}`
//! (each file atomically), frames in parallel, with a progress bar. Settings come from
//! `RUN_DIR/run.json` (`scene.mesh`, else the defaults), overridden by the flags.

use anyhow::{bail, Context};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use ooze_mesh::{MeshFormat, MeshSettings};
use rayon::prelude::*;
use serde::Serialize;
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, Args)]
pub struct MeshArgs {
    /// Run directory (holds `particles/frame_NNNN.ply`).
    pub run_dir: PathBuf,
    /// Marching-cubes cell edge, in particle spacings (default 0.5, or the run's scene).
    #[arg(long)]
    pub cell_size: Option<f32>,
    /// Iso level of the colour field (default 0.5, or the run's scene).
    #[arg(long)]
    pub iso: Option<f32>,
    /// Smoothing length for the field, in units of the simulation's h (default 1).
    #[arg(long)]
    pub support_scale: Option<f32>,
    /// Formats to write, comma separated: ply, stl (default both).
    #[arg(long, value_delimiter = ',', value_parser = parse_format)]
    pub format: Option<Vec<MeshFormat>>,
    /// Frames to mesh: `A..B` (inclusive), `A..`, `..B` or `N` (default all).
    #[arg(long, value_parser = parse_frames)]
    pub frames: Option<FrameSpan>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// A span of frames as given on the command line; open ends are bounded by what exists.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameSpan {
    pub first: Option<u32>,
    pub last: Option<u32>,
}

fn parse_format(s: &str) -> Result<MeshFormat, String> {
    MeshFormat::from_name(s)
        .ok_or_else(|| format!("unknown mesh format `{s}` (expected ply or stl)"))
}

/// Parses `A..B`, `A..=B`, `A..`, `..B` or `N`.
pub fn parse_frames(s: &str) -> Result<FrameSpan, String> {
    let num = |t: &str| -> Result<Option<u32>, String> {
        let t = t.trim();
        if t.is_empty() {
            Ok(None)
        } else {
            t.parse()
                .map(Some)
                .map_err(|_| format!("bad frame number `{t}` in `{s}`"))
        }
    };
    let span = match s.split_once("..") {
        Some((a, b)) => FrameSpan {
            first: num(a)?,
            last: num(b.strip_prefix('=').unwrap_or(b))?,
        },
        None => {
            let n = num(s)?.ok_or_else(|| "empty frame range".to_string())?;
            FrameSpan {
                first: Some(n),
                last: Some(n),
            }
        }
    };
    if let (Some(a), Some(b)) = (span.first, span.last) {
        if a > b {
            return Err(format!("frame range `{s}` is empty ({a} > {b})"));
        }
    }
    Ok(span)
}

/// One meshed frame.
#[derive(Clone, Debug, Serialize)]
pub struct FrameMeshStats {
    pub frame: u32,
    pub particles: usize,
    pub vertices: usize,
    pub triangles: usize,
    /// Enclosed volume (m^3).
    pub volume: f64,
    /// Seconds to read, mesh and write this frame.
    pub seconds: f64,
}

/// What [`mesh_run`] did.
#[derive(Clone, Debug, Serialize)]
pub struct MeshSummary {
    pub meshes_dir: PathBuf,
    pub settings: MeshSettings,
    /// In frame order.
    pub frames: Vec<FrameMeshStats>,
    pub total_triangles: usize,
    pub wall_seconds: f64,
}

/// Frames larger than this (about 230k particles) are meshed one at a time.
const LARGE_FRAME_BYTES: u64 = 8 << 20;

/// The frame files of a run, sorted by frame number.
pub fn particle_frames(run_dir: &Path) -> anyhow::Result<Vec<(u32, PathBuf)>> {
    let dir = run_dir.join("particles");
    let entries = std::fs::read_dir(&dir)
        .with_context(|| format!("{}: cannot list particle frames", dir.display()))?;
    let mut frames = Vec::new();
    for entry in entries {
        let entry =
            entry.with_context(|| format!("{}: cannot list particle frames", dir.display()))?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        let number = name
            .strip_prefix("frame_")
            .and_then(|n| n.strip_suffix(".ply"));
        if let Some(n) = number.filter(|n| n.len() >= 4 && n.bytes().all(|b| b.is_ascii_digit())) {
            let number = n.parse::<u32>().with_context(|| {
                format!(
                    "{}: frame number {n} is not a 32-bit frame number",
                    entry.path().display()
                )
            })?;
            frames.push((number, entry.path()));
        }
    }
    frames.sort();
    Ok(frames)
}

/// The file name of frame `n`: `frame_NNNN.EXT`.
pub fn frame_file_name(n: u32, ext: &str) -> String {
    format!("frame_{n:04}.{ext}")
}

/// The mesh settings a run was made with: `scene.mesh` in `RUN_DIR/run.json`; the defaults
/// when the file is absent or has no such key.
pub fn run_mesh_settings(run_dir: &Path) -> anyhow::Result<MeshSettings> {
    let path = run_dir.join("run.json");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(MeshSettings::default()),
        Err(e) => return Err(e).with_context(|| format!("{}: cannot read", path.display())),
    };
    let json: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("{}: not valid JSON", path.display()))?;
    match json.get("scene").and_then(|s| s.get("mesh")) {
        None => Ok(MeshSettings::default()),
        Some(mesh) => serde_json::from_value(mesh.clone())
            .with_context(|| format!("{}: bad `scene.mesh` settings", path.display())),
    }
}

/// Meshes the frames of `run_dir` (all, or those in `frames`, each of which must exist) with
/// `settings`, writing `run_dir/meshes/frame_NNNN.{ply,stl}`.
pub fn mesh_run(
    run_dir: &Path,
    settings: &MeshSettings,
    frames: Option<RangeInclusive<u32>>,
    quiet: bool,
) -> anyhow::Result<MeshSummary> {
    let start = Instant::now();
    settings
        .validate()
        .map_err(anyhow::Error::msg)
        .context("invalid mesh settings")?;
    let available = particle_frames(run_dir)?;
    let todo: Vec<(u32, PathBuf)> = match &frames {
        None => available,
        Some(range) => {
            let have: std::collections::BTreeMap<u32, PathBuf> = available.into_iter().collect();
            let mut todo = Vec::new();
            for n in range.clone() {
                match have.get(&n) {
                    Some(p) => todo.push((n, p.clone())),
                    None => bail!(
                        "{}: frame {n} is missing (asked for frames {}..{})",
                        run_dir
                            .join("particles")
                            .join(frame_file_name(n, "ply"))
                            .display(),
                        range.start(),
                        range.end()
                    ),
                }
            }
            todo
        }
    };
    if todo.is_empty() {
        bail!(
            "{}: no particle frames (frame_NNNN.ply) to mesh",
            run_dir.join("particles").display()
        );
    }
    let out_dir = run_dir.join("meshes");
    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("{}: cannot create", out_dir.display()))?;
    let formats = settings.unique_formats();
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(todo.len() as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "meshing {bar:40} {pos}/{len} frames [{elapsed_precise}, eta {eta}]",
        )
        .expect("valid template"),
    );
    let one = |(n, path): &(u32, PathBuf)| -> anyhow::Result<FrameMeshStats> {
        let t0 = Instant::now();
        let frame = ooze_io::read_frame_file(path)?;
        let mesh = ooze_mesh::mesh_frame(&frame, settings)
            .with_context(|| format!("{}", path.display()))?;
        for &format in &formats {
            let out = out_dir.join(frame_file_name(*n, format.extension()));
            ooze_mesh::write_mesh_file(&out, &mesh, format)
                .with_context(|| format!("{}: cannot write", out.display()))?;
        }
        bar.inc(1);
        Ok(FrameMeshStats {
            frame: *n,
            particles: frame.len(),
            vertices: mesh.vertices.len(),
            triangles: mesh.triangles.len(),
            volume: mesh.signed_volume(),
            seconds: t0.elapsed().as_secs_f64(),
        })
    };
    // Small frames are meshed several at a time; large ones (each already meshed by all
    // threads) one after the other, so memory stays at one large frame's worth.
    let largest = todo
        .iter()
        .filter_map(|(_, p)| std::fs::metadata(p).ok())
        .map(|m| m.len())
        .max();
    let results: Vec<anyhow::Result<FrameMeshStats>> = if largest.unwrap_or(0) > LARGE_FRAME_BYTES {
        todo.iter().map(one).collect()
    } else {
        todo.par_iter().map(one).collect()
    };
    bar.finish_and_clear();
    let frames = results.into_iter().collect::<anyhow::Result<Vec<_>>>()?;
    Ok(MeshSummary {
        meshes_dir: out_dir,
        settings: settings.clone(),
        total_triangles: frames.iter().map(|f| f.triangles).sum(),
        frames,
        wall_seconds: start.elapsed().as_secs_f64(),
    })
}

/// `ooze mesh`.
pub fn run(args: &MeshArgs) -> anyhow::Result<MeshSummary> {
    let mut settings = run_mesh_settings(&args.run_dir)?;
    if let Some(v) = args.cell_size {
        settings.cell_size = v;
    }
    if let Some(v) = args.iso {
        settings.iso = v;
    }
    if let Some(v) = args.support_scale {
        settings.support_scale = v;
    }
    if let Some(f) = &args.format {
        settings.formats = f.clone();
    }
    let frames = match args.frames {
        None => None,
        Some(FrameSpan { first, last }) => {
            let have = particle_frames(&args.run_dir)?;
            let lo = first.or(have.first().map(|f| f.0)).unwrap_or(0);
            let hi = last.or(have.last().map(|f| f.0)).unwrap_or(0);
            if lo > hi {
                bail!("--frames: no frames between {lo} and {hi}");
            }
            Some(lo..=hi)
        }
    };
    let summary = mesh_run(&args.run_dir, &settings, frames, args.quiet)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!(
            "meshed {} frames into {} ({} triangles in all) in {:.2} s",
            summary.frames.len(),
            summary.meshes_dir.display(),
            summary.total_triangles,
            summary.wall_seconds
        );
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_spans_parse() {
        assert_eq!(
            parse_frames("3..7"),
            Ok(FrameSpan {
                first: Some(3),
                last: Some(7)
            })
        );
        assert_eq!(
            parse_frames("3..=7"),
            Ok(FrameSpan {
                first: Some(3),
                last: Some(7)
            })
        );
        assert_eq!(
            parse_frames("5"),
            Ok(FrameSpan {
                first: Some(5),
                last: Some(5)
            })
        );
        assert_eq!(
            parse_frames("..4"),
            Ok(FrameSpan {
                first: None,
                last: Some(4)
            })
        );
        assert_eq!(
            parse_frames("4.."),
            Ok(FrameSpan {
                first: Some(4),
                last: None
            })
        );
        assert!(parse_frames("7..3").unwrap_err().contains("empty"));
        assert!(parse_frames("a..3").unwrap_err().contains("`a`"));
    }
}
