//! `ooze render`: POV-Ray scenes for a run's surface meshes, rendered with POV-Ray, plus
//! the run's contact sheet and animated GIF.
//!
//! Reads `RUN_DIR/meshes/frame_NNNN.ply`; writes `RUN_DIR/pov/frame_NNNN.inc`,
//! `RUN_DIR/pov/scene.pov`, `RUN_DIR/pov/scene.ini`, `RUN_DIR/frames/frame_NNNN.png`,
//! `RUN_DIR/sheet.png` and `RUN_DIR/animation.gif`, each atomically.

use crate::mesh::FrameSpan;
use crate::progress::{Event, Progress, Stage};
use crate::run_dir::{stages, RunDir};
use anyhow::{bail, Context, Result};
use ooze_io::write_atomic;
use ooze_pov::{contact_sheet_with_legend, decode_rgb, encode_png, load_rgb, write_gif};
use ooze_pov::{Bounds, Camera, CameraPreset, Material, RenderSettings};
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

/// `ooze render`: which run, and what to change of the settings it was made with.
#[derive(Clone, Debug, Default)]
pub struct RenderRequest {
    /// Run directory (holds meshes/ and run.json).
    pub run_dir: PathBuf,
    /// Image width in pixels (`render.width`).
    pub width: Option<u32>,
    /// Image height in pixels (`render.height`).
    pub height: Option<u32>,
    /// Frames to render (None: all).
    pub frames: Option<RangeInclusive<u32>>,
    /// POV-Ray quality +Q, 0..=11 (`render.quality`).
    pub quality: Option<u8>,
    /// Material preset (`render.material`).
    pub material: Option<Material>,
    /// Camera preset (`render.camera`).
    pub camera: Option<CameraPreset>,
    /// Colour the surface by a mesh vertex attribute (`render.color_by`): speed, strain,
    /// plastic_rate; viridis map, legend in the contact sheet.
    pub color: Option<ooze_pov::ColorBy>,
    /// Turn anti-aliasing off.
    pub no_antialias: bool,
    /// POV-Ray render threads (0: POV-Ray's default).
    pub threads: Option<u32>,
    /// Write the POV-Ray scene files only; do not run POV-Ray.
    pub scene_only: bool,
}

impl RenderRequest {
    pub fn new(run_dir: impl Into<PathBuf>) -> RenderRequest {
        RenderRequest {
            run_dir: run_dir.into(),
            ..RenderRequest::default()
        }
    }
}

/// A frame span (see [`crate::mesh::parse_frames`]) as an inclusive range; open ends
/// become 0 and `u32::MAX`.
pub fn frame_range(span: FrameSpan) -> RangeInclusive<u32> {
    span.first.unwrap_or(0)..=span.last.unwrap_or(u32::MAX)
}

/// Parses a material preset name.
pub fn parse_material(s: &str) -> Result<Material, String> {
    Material::from_name(s).ok_or_else(|| {
        let names: Vec<_> = Material::ALL.iter().map(|m| m.name()).collect();
        format!("unknown material `{s}` (one of: {})", names.join(", "))
    })
}

/// Parses a colour attribute name: speed, strain, plastic_rate.
pub fn parse_color(s: &str) -> Result<ooze_pov::ColorBy, String> {
    ooze_pov::ColorBy::from_name(s).ok_or_else(|| {
        let names: Vec<_> = ooze_pov::ColorBy::ALL.iter().map(|m| m.name()).collect();
        format!(
            "unknown colour attribute `{s}` (one of: {})",
            names.join(", ")
        )
    })
}

/// Parses a camera preset name.
pub fn parse_camera(s: &str) -> Result<CameraPreset, String> {
    CameraPreset::from_name(s).ok_or_else(|| {
        let names: Vec<_> = CameraPreset::ALL.iter().map(|m| m.name()).collect();
        format!("unknown camera `{s}` (one of: {})", names.join(", "))
    })
}

/// Reads a frame's surface with the mesher's own reader (the format it wrote) and, when `attribute` is given, that vertex property (an error
/// naming the file when the mesh does not carry it).
fn read_surface_with(
    path: &Path,
    attribute: Option<ooze_pov::ColorBy>,
) -> Result<(ooze_mesh::Mesh, Vec<f32>)> {
    let (m, values) = match attribute {
        None => (ooze_mesh::read_mesh_file(path)?, Vec::new()),
        Some(a) => {
            let bytes =
                std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
            let (m, attrs) = ooze_mesh::read_ply_with_attributes(&bytes, path)?;
            let Some((_, v)) = attrs.into_iter().find(|(n, _)| n == a.name()) else {
                bail!(
                    "{}: the mesh has no vertex property `{}` to colour by; mesh the run again with this ooze (`ooze mesh RUN_DIR`)",
                    path.display(),
                    a.name()
                );
            };
            (m, v)
        }
    };
    Ok((m, values))
}

/// The 99th percentile of `v` (0 when empty).
fn percentile99(v: &[f32]) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s: Vec<f32> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return 0.0;
    }
    let k = ((s.len() - 1) as f64 * 0.99).round() as usize;
    let (_, x, _) = s.select_nth_unstable_by(k, |a, b| a.total_cmp(b));
    *x
}

/// What [`render_run`] did.
#[derive(Clone, Debug, Default)]
pub struct RenderSummary {
    /// Frames whose `.inc` was written (all selected mesh frames).
    pub scenes: Vec<u32>,
    /// Frames rendered to `frames/frame_NNNN.png` (empty with `--scene-only`).
    pub rendered: Vec<u32>,
    /// Frames without a surface (rendered without the fluid).
    pub empty_frames: Vec<u32>,
    /// Warnings (also printed to stderr).
    pub warnings: Vec<String>,
    pub pov_dir: PathBuf,
    pub sheet: Option<PathBuf>,
    pub gif: Option<PathBuf>,
    /// With `--color`: the top of the colour scale (the largest per-frame 99th percentile).
    pub color_scale: Option<f32>,
}

/// `ooze render`: settings from `RUN_DIR/run.json` (`scene.render`, defaults if absent),
/// changed as `request` says.
pub fn render(request: &RenderRequest, progress: &dyn Progress) -> Result<RenderSummary> {
    let mut s = RunDir::new(&request.run_dir).render_settings()?;
    if let Some(v) = request.width {
        s.width = v;
    }
    if let Some(v) = request.height {
        s.height = v;
    }
    if let Some(v) = request.quality {
        s.quality = v;
    }
    if let Some(v) = request.material {
        s.material = v;
    }
    if let Some(v) = request.camera {
        s.camera = v;
    }
    if let Some(v) = request.color {
        s.color_by = Some(v);
    }
    if let Some(v) = request.threads {
        s.threads = v;
    }
    if request.no_antialias {
        s.antialias = false;
    }
    let frames = request.frames.clone();
    if request.scene_only {
        Ok(write_scenes(&request.run_dir, &s, frames, progress)?.0)
    } else {
        render_run(&request.run_dir, &s, frames, progress)
    }
}

/// Writes the `.inc` of every selected mesh frame, `scene.pov` and `scene.ini`. Returns
/// the summary so far and the frames (selected, in order).
fn write_scenes(
    run_dir: &Path,
    settings: &RenderSettings,
    frames: Option<RangeInclusive<u32>>,
    progress: &dyn Progress,
) -> Result<(RenderSummary, Vec<u32>)> {
    settings
        .validate()
        .map_err(|e| anyhow::anyhow!("invalid render settings: {e}"))?;
    let dir = RunDir::new(run_dir);
    let all = dir.mesh_frames()?;
    let selected = select_frames(&dir, &all, frames.as_ref())?;
    let pov_dir = dir.pov_dir();
    std::fs::create_dir_all(&pov_dir)
        .with_context(|| format!("{}: cannot create the folder", pov_dir.display()))?;
    let mut summary = RenderSummary {
        pov_dir: pov_dir.clone(),
        ..Default::default()
    };
    let auto = settings.camera == CameraPreset::Auto;
    let scale = color_scale(settings, &selected)?;
    summary.color_scale = scale;
    progress.begin(Stage::Scenes, all.len() as u64);
    let mut bounds: Option<Bounds> = None;
    let mut dropped = Dropped::default();
    for (n, path) in &all {
        let wanted = frames.as_ref().is_none_or(|r| r.contains(n));
        if !wanted && !auto {
            continue;
        }
        let (mesh, values) = read_surface_with(path, settings.color_by.filter(|_| wanted))?;
        if auto {
            if let Some(b) = Bounds::of(&mesh.vertices) {
                bounds = Some(bounds.map_or(b, |a| a.union(b)));
            }
        }
        if wanted {
            let stats = write_frame_scene(&dir, *n, path, &mesh, &values, scale, settings)?;
            if stats.empty {
                summary.empty_frames.push(*n);
                warn(
                    &mut summary,
                    progress,
                    format!(
                        "frame {n}: {} has no surface; its picture shows the floor only",
                        path.display()
                    ),
                );
            } else if stats.dropped_degenerate > 0 {
                dropped.add(stats.dropped_degenerate, mesh.triangles.len());
            }
            summary.scenes.push(*n);
        }
        progress.advance(Stage::Scenes);
    }
    progress.end(Stage::Scenes);
    if dropped.frames > 0 {
        warn(&mut summary, progress, dropped.message(settings.decimals));
    }
    write_camera_and_ini(&dir, settings, bounds, all[0].0, all[all.len() - 1].0)?;
    let selected = selected.iter().map(|(n, _)| *n).collect();
    Ok((summary, selected))
}

/// The mesh frames of `all` in `frames` (all of them for None); an error when there are
/// none.
fn select_frames<'a>(
    dir: &RunDir,
    all: &'a [(u32, PathBuf)],
    frames: Option<&RangeInclusive<u32>>,
) -> Result<Vec<&'a (u32, PathBuf)>> {
    if all.is_empty() {
        bail!("{}: no frame_NNNN.ply meshes", dir.meshes_dir().display());
    }
    let selected: Vec<&(u32, PathBuf)> = all
        .iter()
        .filter(|(n, _)| frames.is_none_or(|r| r.contains(n)))
        .collect();
    if selected.is_empty() {
        let r = frames.expect("only a range selects nothing");
        bail!(
            "{}: no mesh frame in {}..={} (the run has frames {}..={})",
            dir.meshes_dir().display(),
            r.start(),
            r.end(),
            all[0].0,
            all[all.len() - 1].0
        );
    }
    Ok(selected)
}

/// With colour by attribute: one scale for the whole run, so frames compare (the largest
/// per-frame 99th percentile). None without `color_by`.
fn color_scale(settings: &RenderSettings, selected: &[&(u32, PathBuf)]) -> Result<Option<f32>> {
    let Some(a) = settings.color_by else {
        return Ok(None);
    };
    let mut hi = 0.0f32;
    for (_, path) in selected {
        hi = hi.max(percentile99(&read_surface_with(path, Some(a))?.1));
    }
    Ok(Some(hi))
}

/// Writes `pov/frame_NNNN.inc` for mesh frame `n` (read from `path`).
fn write_frame_scene(
    dir: &RunDir,
    n: u32,
    path: &Path,
    mesh: &ooze_mesh::Mesh,
    values: &[f32],
    scale: Option<f32>,
    settings: &RenderSettings,
) -> Result<ooze_pov::IncStats> {
    let inc = dir.pov_frame(n);
    let mut stats = None;
    write_atomic(&inc, |w| {
        let levels: Option<Vec<u32>> = scale.map(|hi| {
            values
                .iter()
                .map(|&v| ooze_pov::color_level(v, hi))
                .collect()
        });
        let s = ooze_pov::write_frame_inc_colored(
            w,
            n,
            &ooze_pov::MeshRef::from(mesh),
            settings.decimals,
            levels.as_deref(),
        )
        .map_err(std::io::Error::other)?;
        stats = Some(s);
        Ok(())
    })
    .with_context(|| {
        format!(
            "{}: cannot write the scene of {}",
            inc.display(),
            path.display()
        )
    })?;
    Ok(stats.expect("written"))
}

/// Zero-area triangles left out of the scenes: in how many frames, how many in all, the
/// largest share of a frame's triangles (per mille).
#[derive(Default)]
struct Dropped {
    frames: usize,
    triangles: usize,
    worst_per_mille: usize,
}

impl Dropped {
    fn add(&mut self, dropped: usize, of: usize) {
        self.frames += 1;
        self.triangles += dropped;
        self.worst_per_mille = self.worst_per_mille.max(dropped * 1000 / of);
    }

    /// Marching cubes makes slivers; once rounded to render.decimals some have no area,
    /// and POV-Ray would warn about each. One line for the whole run.
    fn message(&self, decimals: u8) -> String {
        format!(
            "left out {} triangles that have zero area at render.decimals = {} \
             ({} frames; at most {:.1}% of a frame's triangles)",
            self.triangles,
            decimals,
            self.frames,
            self.worst_per_mille as f64 / 10.0
        )
    }
}

/// Writes `scene.pov` (the camera framing `bounds`) and `scene.ini` (frames `first..=last`).
fn write_camera_and_ini(
    dir: &RunDir,
    settings: &RenderSettings,
    bounds: Option<Bounds>,
    first: u32,
    last: u32,
) -> Result<()> {
    let aspect = settings.width as f64 / settings.height as f64;
    let camera = Camera::from_preset(settings.camera, bounds, aspect);
    let pov = dir.scene_pov_path();
    write_atomic(&pov, |w| {
        ooze_pov::write_scene_pov(w, settings, &camera).map_err(std::io::Error::other)
    })
    .with_context(|| format!("{}: cannot write", pov.display()))?;
    let ini = dir.scene_ini_path();
    write_atomic(&ini, |w| {
        ooze_pov::write_scene_ini(w, settings, first, last).map_err(std::io::Error::other)
    })
    .with_context(|| format!("{}: cannot write", ini.display()))?;
    Ok(())
}

fn warn(summary: &mut RenderSummary, progress: &dyn Progress, message: String) {
    progress.event(Event::Warning(message.clone()));
    summary.warnings.push(message);
}

/// Renders a run: writes the `.inc` of each (selected) mesh frame, `scene.pov`,
/// `scene.ini`; runs POV-Ray per frame into `RUN_DIR/frames/frame_NNNN.png`; then writes
/// `RUN_DIR/sheet.png` (initial, middle, final frame) and `RUN_DIR/animation.gif` from
/// the frames rendered so far, as `settings` says. Errors, before writing anything, when
/// POV-Ray is not installed (see [`ooze_pov::povray_available`]).
pub fn render_run(
    run_dir: &Path,
    settings: &RenderSettings,
    frames: Option<RangeInclusive<u32>>,
    progress: &dyn Progress,
) -> Result<RenderSummary> {
    settings
        .validate()
        .map_err(|e| anyhow::anyhow!("invalid render settings: {e}"))?;
    let Some(povray) = ooze_pov::povray_path() else {
        bail!(
            "povray is not installed (not found on PATH): {}",
            ooze_pov::INSTALL_HINT
        );
    };
    let (mut summary, selected) = write_scenes(run_dir, settings, frames, progress)?;
    let dir = RunDir::new(run_dir);
    render_pictures(&dir, &povray, &selected, settings, &mut summary, progress)?;

    // Sheet and GIF from every mesh frame rendered so far (this call's and earlier ones).
    let meshes: std::collections::BTreeSet<u32> =
        dir.mesh_frames()?.into_iter().map(|(n, _)| n).collect();
    let pictures: Vec<(u32, PathBuf)> = dir
        .pictures()?
        .into_iter()
        .filter(|(n, _)| meshes.contains(n))
        .collect();
    if settings.sheet && !pictures.is_empty() {
        summary.sheet = Some(write_sheet(&dir, &pictures, settings, summary.color_scale)?);
    }
    if settings.gif && !pictures.is_empty() {
        summary.gif = Some(write_animation(&dir, &pictures, settings)?);
    }
    Ok(summary)
}

/// Runs POV-Ray on each of `selected` into `frames/frame_NNNN.png`.
fn render_pictures(
    dir: &RunDir,
    povray: &Path,
    selected: &[u32],
    settings: &RenderSettings,
    summary: &mut RenderSummary,
    progress: &dyn Progress,
) -> Result<()> {
    let frames_dir = dir.frames_dir();
    std::fs::create_dir_all(&frames_dir)
        .with_context(|| format!("{}: cannot create the folder", frames_dir.display()))?;
    progress.begin(Stage::Render, selected.len() as u64);
    for &n in selected {
        if progress.cancelled() {
            bail!("cancelled before rendering frame {n}");
        }
        let out = ooze_pov::render_frame(povray, &frames_dir, n, settings)
            .with_context(|| format!("rendering {}", dir.pov_frame(n).display()))?;
        for w in out.warnings {
            warn(summary, progress, format!("frame {n}: POV-Ray: {w}"));
        }
        let png = dir.picture(n);
        decode_rgb(&out.png, &png).context("POV-Ray wrote an unreadable image")?;
        write_atomic(&png, |w| std::io::Write::write_all(w, &out.png))
            .with_context(|| format!("{}: cannot write", png.display()))?;
        summary.rendered.push(n);
        progress.advance(Stage::Render);
    }
    progress.end(Stage::Render);
    Ok(())
}

/// `sheet.png`: the initial, middle and final of `pictures`, labelled with their times,
/// and the colour legend when colouring by an attribute.
fn write_sheet(
    dir: &RunDir,
    pictures: &[(u32, PathBuf)],
    settings: &RenderSettings,
    color_scale: Option<f32>,
) -> Result<PathBuf> {
    let path = dir.sheet_path();
    let info = dir.read_info()?;
    let mut tiles = Vec::new();
    for (label, (n, p)) in stages(pictures) {
        let text = match info.as_ref().and_then(|i| i.frame_time(*n)) {
            Some(t) => format!("{label}: t = {t:.2} s (frame {n})"),
            None => format!("{label} (frame {n})"),
        };
        tiles.push((text, load_rgb(p)?));
    }
    let legend = settings.color_by.map(|a| ooze_pov::Legend {
        title: a.legend_title().to_string(),
        hi: color_scale.unwrap_or(0.0) as f64,
    });
    let png = encode_png(&contact_sheet_with_legend(&tiles, legend.as_ref())?)?;
    write_atomic(&path, |w| std::io::Write::write_all(w, &png))
        .with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(path)
}

/// `animation.gif` of `pictures`.
fn write_animation(
    dir: &RunDir,
    pictures: &[(u32, PathBuf)],
    settings: &RenderSettings,
) -> Result<PathBuf> {
    let path = dir.gif_path();
    let images = pictures.iter().map(|(_, p)| load_rgb(p));
    write_atomic(&path, |w| {
        write_gif(w, images, settings.gif_width, settings.gif_frame_ms)
            .map_err(std::io::Error::other)
    })
    .with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_ranges() {
        let r = |s: &str| crate::mesh::parse_frames(s).map(frame_range);
        assert_eq!(r("3..7").unwrap(), 3..=7);
        assert_eq!(r("3..=7").unwrap(), 3..=7);
        assert_eq!(r("5").unwrap(), 5..=5);
        assert_eq!(r("..4").unwrap(), 0..=4);
        assert_eq!(r("9..").unwrap(), 9..=u32::MAX);
        assert!(r("7..3").unwrap_err().contains("empty"));
    }
}
