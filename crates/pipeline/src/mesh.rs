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

/// `ooze mesh`: which run (or particle files), and what to change of the settings it was
/// made with.
#[derive(Clone, Debug, Default)]
pub struct MeshRequest {
    /// A run directory (holds `particles/frame_NNNN.ply` or `.vtu`), a particle file
    /// (.ply, .vtk, .vtu, .vtp, .xyz), or a sequence of them with `{}` for the frame
    /// number (`frame_{}.ply`).
    pub run_dir: PathBuf,
    /// Marching-cubes cell edge, in particle spacings.
    pub cell_size: Option<f32>,
    /// Iso level of the colour field.
    pub iso: Option<f32>,
    /// Smoothing length for the field, in units of the simulation's h.
    pub support_scale: Option<f32>,
    /// Kernel shape of the colour field (None: the run's scene).
    pub kernel: Option<ooze_mesh::KernelShape>,
    /// Smoothing iterations on the extracted mesh, volume kept (0 = none).
    pub smoothing_iterations: Option<u32>,
    /// Formats to write.
    pub formats: Option<Vec<MeshFormat>>,
    /// Particle radius r (m) of a file without ooze's header (splashsurf's `-r`); ooze
    /// takes the particle spacing as 2r.
    pub particle_radius: Option<f32>,
    /// Smoothing length h in particle radii (splashsurf's `-l`; kernel support 2h).
    pub smoothing_length: Option<f32>,
    /// Marching-cubes cell edge in particle radii (splashsurf's `-c`; = 2 x cell_size).
    pub cube_size: Option<f32>,
    /// Iso level of the colour field (splashsurf's `-t`; the same as `iso`).
    pub surface_threshold: Option<f32>,
    /// Rest density (kg/m^3) of a file without ooze's header.
    pub rest_density: Option<f32>,
    /// Output mesh file of a particle file (format by extension), a pattern with `{}` for
    /// a sequence. Default: beside the input, `NAME_surface.ply`.
    pub output: Option<PathBuf>,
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
/// Parses a colour-field kernel shape: `isotropic` or `anisotropic`.
pub fn parse_kernel(s: &str) -> Result<ooze_mesh::KernelShape, String> {
    ooze_mesh::KernelShape::from_name(s)
        .ok_or_else(|| format!("unknown kernel `{s}` (expected isotropic or anisotropic)"))
}

pub fn parse_format(s: &str) -> Result<MeshFormat, String> {
    MeshFormat::from_name(s)
        .ok_or_else(|| format!("unknown mesh format `{s}` (expected ply or stl)"))
}

/// One meshed frame.
#[derive(Clone, Debug, Serialize)]
pub struct FrameMeshStats {
    pub frame: u32,
    /// Simulated time of the frame (s), when the file records one.
    pub time: Option<f64>,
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

/// The particle frames of `dir` in `frames` (all for None), each of which must exist.
fn frames_to_mesh(
    dir: &RunDir,
    frames: Option<&RangeInclusive<u32>>,
) -> anyhow::Result<Vec<(u32, PathBuf)>> {
    let available = dir.particle_frames()?;
    let todo: Vec<(u32, PathBuf)> = match frames {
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
    Ok(todo)
}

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
    let todo = frames_to_mesh(&dir, frames.as_ref())?;
    let out_dir = dir.meshes_dir();
    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("{}: cannot create", out_dir.display()))?;
    let formats = settings.unique_formats();
    progress.begin(Stage::Mesh, todo.len() as u64);
    let one = |(n, path): &(u32, PathBuf)| -> anyhow::Result<FrameMeshStats> {
        if progress.cancelled() {
            bail!("cancelled before meshing frame {n}");
        }
        let t0 = Instant::now();
        let frame = read_run_frame(path)?;
        let stats = mesh_and_write(&frame, settings, path, &formats, &all_attributes(), |f| {
            dir.mesh_frame(*n, f.extension())
        })?;
        progress.advance(Stage::Mesh);
        Ok(FrameMeshStats {
            frame: *n,
            seconds: t0.elapsed().as_secs_f64(),
            ..stats
        })
    };
    let results = for_each_frame(&todo, one);
    progress.end(Stage::Mesh);
    let frames = results.into_iter().collect::<anyhow::Result<Vec<_>>>()?;
    if formats.contains(&MeshFormat::Vtk) {
        write_meshes_pvd(run_dir, &frames)?;
    }
    Ok(MeshSummary {
        meshes_dir: out_dir,
        settings: settings.clone(),
        total_triangles: frames.iter().map(|f| f.triangles).sum(),
        frames,
        wall_seconds: start.elapsed().as_secs_f64(),
    })
}

/// Runs `one` on every frame: small frames several at a time; large ones (each already
/// meshed by all threads) one after the other, so memory stays at one large frame's worth.
fn for_each_frame<T: Send>(
    todo: &[(u32, PathBuf)],
    one: impl Fn(&(u32, PathBuf)) -> T + Sync + Send,
) -> Vec<T> {
    let largest = todo
        .iter()
        .filter_map(|(_, p)| std::fs::metadata(p).ok())
        .map(|m| m.len())
        .max();
    if largest.unwrap_or(0) > LARGE_FRAME_BYTES {
        todo.iter().map(one).collect()
    } else {
        todo.par_iter().map(one).collect()
    }
}

/// `ooze mesh`: meshes the run with the settings in its `run.json` (`scene.mesh`, else
/// the defaults), changed as `args` says; or, when `args.run_dir` is not a directory, the
/// particle files it names.
pub fn mesh(args: &MeshRequest, progress: &dyn Progress) -> anyhow::Result<MeshSummary> {
    if !args.run_dir.is_dir() {
        return crate::mesh_files::mesh_files(args, progress);
    }
    if args.output.is_some() {
        bail!(
            "--output is for particle files; a run directory's meshes go to {}",
            RunDir::new(&args.run_dir).meshes_dir().display()
        );
    }
    let dir = RunDir::new(&args.run_dir);
    let mut settings = dir.mesh_settings()?;
    apply_flags(args, &mut settings)?;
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

/// Applies the flags that override mesh settings (`--cell-size`, `--iso`,
/// `--support-scale`, `--format`, `--kernel`, `--smoothing-iterations`, and splashsurf's `--cube-size` and
/// `--surface-threshold`, which must not contradict them).
pub(crate) fn apply_flags(args: &MeshRequest, settings: &mut MeshSettings) -> anyhow::Result<()> {
    if let (Some(a), Some(b)) = (args.cell_size, args.cube_size) {
        if (a * 2.0 - b).abs() > 1e-6 * b.abs() {
            bail!("--cell-size {a} (spacings) and --cube-size {b} (radii) disagree: give one");
        }
    }
    if let (Some(a), Some(b)) = (args.iso, args.surface_threshold) {
        if a != b {
            bail!("--iso {a} and --surface-threshold {b} disagree: give one");
        }
    }
    if let Some(v) = args.cell_size {
        settings.cell_size = v;
    }
    if let Some(c) = args.cube_size {
        // A particle spacing is two radii.
        settings.cell_size = c / 2.0;
    }
    if let Some(v) = args.iso.or(args.surface_threshold) {
        settings.iso = v;
    }
    if let Some(v) = args.support_scale {
        settings.support_scale = v;
    }
    if let Some(f) = &args.formats {
        settings.formats = f.clone();
    }
    if let Some(k) = args.kernel {
        settings.kernel = k;
    }
    if let Some(n) = args.smoothing_iterations {
        settings.smoothing_iterations = n;
    }
    Ok(())
}

/// The surface attributes of a run's meshes: all of [`ooze_mesh::SURFACE_ATTRIBUTES`].
fn all_attributes() -> Vec<&'static str> {
    ooze_mesh::SURFACE_ATTRIBUTES.to_vec()
}

/// Reads one of a run's particle frames, `.ply` or `.vtu` (ooze's own, with its header).
pub(crate) fn read_run_frame(path: &Path) -> anyhow::Result<ooze_io::ParticleFrame> {
    if path.extension().is_some_and(|e| e == "ply") {
        return Ok(ooze_io::read_frame_file(path)?);
    }
    let set = ooze_io::read_points_file(path)?;
    let (frame, _) = crate::mesh_files::frame_from_points(set, path, &Default::default())?;
    Ok(frame)
}

/// Meshes `frame` and writes it in each of `formats` to `out(format)`, with the surface
/// attributes named in `attributes` (interpolated from the particles) in PLY and VTK.
pub(crate) fn mesh_and_write(
    frame: &ooze_io::ParticleFrame,
    settings: &MeshSettings,
    source: &Path,
    formats: &[MeshFormat],
    attributes: &[&str],
    out: impl Fn(MeshFormat) -> PathBuf,
) -> anyhow::Result<FrameMeshStats> {
    let t0 = Instant::now();
    let mesh =
        ooze_mesh::mesh_frame(frame, settings).with_context(|| format!("{}", source.display()))?;
    let wants_attributes = formats
        .iter()
        .any(|f| matches!(f, MeshFormat::Ply | MeshFormat::Vtk));
    let values = if wants_attributes && !attributes.is_empty() && !mesh.vertices.is_empty() {
        ooze_mesh::surface_attributes(frame, settings, &mesh)
            .with_context(|| format!("{}", source.display()))?
    } else {
        Vec::new()
    };
    let named: Vec<(&str, &[f32])> = ooze_mesh::SURFACE_ATTRIBUTES
        .iter()
        .zip(&values)
        .filter(|(n, _)| attributes.contains(n))
        .map(|(n, v)| (*n, &v[..]))
        .collect();
    for &format in formats {
        let path = out(format);
        ooze_mesh::write_mesh_file_with(&path, &mesh, &named, format)
            .with_context(|| format!("{}: cannot write", path.display()))?;
    }
    Ok(FrameMeshStats {
        frame: frame.meta.frame,
        time: Some(frame.meta.time),
        particles: frame.len(),
        vertices: mesh.vertices.len(),
        triangles: mesh.triangles.len(),
        volume: mesh.signed_volume(),
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Writes `RUN_DIR/meshes.pvd`: every `meshes/frame_NNNN.vtp` with its time.
fn write_meshes_pvd(run_dir: &Path, frames: &[FrameMeshStats]) -> anyhow::Result<()> {
    let dir = RunDir::new(run_dir);
    // The frames of this call, and those of earlier calls still on disk.
    let have = dir.mesh_frames_of("vtp")?;
    let times: std::collections::BTreeMap<u32, f64> = frames
        .iter()
        .filter_map(|f| f.time.map(|t| (f.frame, t)))
        .collect();
    let info = dir.read_info()?;
    let mut entries: Vec<(f64, String)> = Vec::new();
    for (n, _) in have {
        let t = times
            .get(&n)
            .copied()
            .or_else(|| info.as_ref().and_then(|i| i.frame_time(n)))
            .unwrap_or(n as f64);
        entries.push((
            t,
            format!("meshes/{}", crate::run_dir::frame_file_name(n, "vtp")),
        ));
    }
    let path = dir.meshes_pvd_path();
    ooze_io::write_atomic(&path, |w| ooze_io::write_pvd(w, &entries))
        .with_context(|| format!("{}: cannot write", path.display()))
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
