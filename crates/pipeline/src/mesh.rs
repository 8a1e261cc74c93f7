//! `ooze mesh RUN_DIR`: surface meshes of a run's particle frames.
//!
//! Reads `RUN_DIR/particles/frame_NNNN.ply`, writes `RUN_DIR/meshes/frame_NNNN.{ply,stl}`
//! (each file atomically), frames in parallel. Settings come from
//! `RUN_DIR/run.json` (`scene.mesh`, else the defaults), overridden by the flags.

use crate::progress::{Progress, Stage};
use crate::run_dir::RunDir;
use anyhow::{bail, Context};
use ooze_mesh::{MeshFormat, MeshSettings};
use rayon::prelude::*;
use serde::Serialize;
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `ooze mesh`: which run, and what to change of the settings it was made with.
#[derive(Clone, Debug, Default)]
pub struct MeshRequest {
    /// Run directory (holds `particles/frame_NNNN.ply`).
    pub run_dir: PathBuf,
    /// Marching-cubes cell edge, in particle spacings.
    pub cell_size: Option<f32>,
    /// Iso level of the colour field.
    pub iso: Option<f32>,
    /// Smoothing length for the field, in units of the simulation's h.
    pub support_scale: Option<f32>,
    /// Formats to write.
    pub formats: Option<Vec<MeshFormat>>,
    /// Frames to mesh (None: all).
    pub frames: Option<FrameSpan>,
}

impl MeshRequest {
    pub fn new(run_dir: impl Into<PathBuf>) -> MeshRequest {
        MeshRequest {
            run_dir: run_dir.into(),
            ..MeshRequest::default()
        }
    }
}

/// A span of frames as given on the command line (`A..B`); open ends are bounded by what
/// exists.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameSpan {
    pub first: Option<u32>,
    pub last: Option<u32>,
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

/// Parses a mesh format name (`ply`, `stl`).
pub fn parse_format(s: &str) -> Result<MeshFormat, String> {
    MeshFormat::from_name(s)
        .ok_or_else(|| format!("unknown mesh format `{s}` (expected ply or stl)"))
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

/// Meshes the frames of `run_dir` (all, or those in `frames`, each of which must exist) with
/// `settings`, writing `run_dir/meshes/frame_NNNN.{ply,stl}`.
pub fn mesh_run(
    run_dir: &Path,
    settings: &MeshSettings,
    frames: Option<RangeInclusive<u32>>,
    progress: &dyn Progress,
) -> anyhow::Result<MeshSummary> {
    let start = Instant::now();
    let dir = RunDir::new(run_dir);
    settings
        .validate()
        .map_err(anyhow::Error::msg)
        .context("invalid mesh settings")?;
    let available = dir.particle_frames()?;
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
                        dir.particle_frame(n).display(),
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
            dir.particles_dir().display()
        );
    }
    let out_dir = dir.meshes_dir();
    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("{}: cannot create", out_dir.display()))?;
    let formats = settings.unique_formats();
    progress.begin(Stage::Mesh, todo.len() as u64);
    let one = |(n, path): &(u32, PathBuf)| -> anyhow::Result<FrameMeshStats> {
        let t0 = Instant::now();
        let frame = ooze_io::read_frame_file(path)?;
        let mesh = ooze_mesh::mesh_frame(&frame, settings)
            .with_context(|| format!("{}", path.display()))?;
        for &format in &formats {
            let out = dir.mesh_frame(*n, format.extension());
            ooze_mesh::write_mesh_file(&out, &mesh, format)
                .with_context(|| format!("{}: cannot write", out.display()))?;
        }
        progress.advance(Stage::Mesh);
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
    progress.end(Stage::Mesh);
    let frames = results.into_iter().collect::<anyhow::Result<Vec<_>>>()?;
    Ok(MeshSummary {
        meshes_dir: out_dir,
        settings: settings.clone(),
        total_triangles: frames.iter().map(|f| f.triangles).sum(),
        frames,
        wall_seconds: start.elapsed().as_secs_f64(),
    })
}

/// `ooze mesh`: meshes the run with the settings in its `run.json` (`scene.mesh`, else
/// the defaults), changed as `args` says.
pub fn mesh(args: &MeshRequest, progress: &dyn Progress) -> anyhow::Result<MeshSummary> {
    let dir = RunDir::new(&args.run_dir);
    let mut settings = dir.mesh_settings()?;
    if let Some(v) = args.cell_size {
        settings.cell_size = v;
    }
    if let Some(v) = args.iso {
        settings.iso = v;
    }
    if let Some(v) = args.support_scale {
        settings.support_scale = v;
    }
    if let Some(f) = &args.formats {
        settings.formats = f.clone();
    }
    let frames = match args.frames {
        None => None,
        Some(FrameSpan { first, last }) => {
            let have = dir.particle_frames()?;
            let lo = first.or(have.first().map(|f| f.0)).unwrap_or(0);
            let hi = last.or(have.last().map(|f| f.0)).unwrap_or(0);
            if lo > hi {
                bail!("--frames: no frames between {lo} and {hi}");
            }
            Some(lo..=hi)
        }
    };
    mesh_run(&args.run_dir, &settings, frames, progress)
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
