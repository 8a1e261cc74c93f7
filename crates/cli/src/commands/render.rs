//! `ooze render`: POV-Ray scenes for a run's surface meshes, rendered with POV-Ray, plus
//! the run's contact sheet and animated GIF.
//!
//! Reads `RUN_DIR/meshes/frame_NNNN.ply`; writes `RUN_DIR/pov/frame_NNNN.inc`,
//! `RUN_DIR/pov/scene.pov`, `RUN_DIR/pov/scene.ini`, `RUN_DIR/frames/frame_NNNN.png`,
//! `RUN_DIR/sheet.png` and `RUN_DIR/animation.gif`, each atomically.

use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use ooze_io::write_atomic;
use ooze_pov::compose::{contact_sheet_with_legend, decode_rgb, encode_png, load_rgb, write_gif};
use ooze_pov::{Bounds, Camera, CameraPreset, Material, RenderSettings};
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Run directory (holds meshes/ and run.json).
    pub run_dir: PathBuf,
    /// Image width in pixels (overrides the scene's render.width).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height in pixels (overrides render.height).
    #[arg(long)]
    pub height: Option<u32>,
    /// Frames to render: `A..B` (inclusive), `A..`, `..B` or `A`. Default: all.
    #[arg(long, value_parser = parse_frames)]
    pub frames: Option<RangeInclusive<u32>>,
    /// POV-Ray quality +Q, 0..=11 (overrides render.quality).
    #[arg(long)]
    pub quality: Option<u8>,
    /// Material preset: clay, jelly, toothpaste, honey (overrides render.material).
    #[arg(long, value_parser = parse_material)]
    pub material: Option<Material>,
    /// Camera preset: auto, sphere_drop, bunny (overrides render.camera).
    #[arg(long, value_parser = parse_camera)]
    pub camera: Option<CameraPreset>,
    /// Colour the surface by a mesh vertex attribute: speed, strain, plastic_rate
    /// (overrides render.color_by), viridis map, legend in the contact sheet.
    #[arg(long, value_parser = parse_color)]
    pub color: Option<ooze_pov::ColorBy>,
    /// Turn anti-aliasing off (faster).
    #[arg(long)]
    pub no_antialias: bool,
    /// POV-Ray render threads (0: POV-Ray's default).
    #[arg(long)]
    pub threads: Option<u32>,
    /// Write the POV-Ray scene files only; do not run POV-Ray.
    #[arg(long)]
    pub scene_only: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Parses `A..B`, `A..=B`, `A..`, `..B` or `A` (the syntax of `ooze mesh --frames`) as an
/// inclusive frame range; open ends become 0 and `u32::MAX`.
pub fn parse_frames(s: &str) -> Result<RangeInclusive<u32>, String> {
    let span = crate::commands::mesh::parse_frames(s)?;
    Ok(span.first.unwrap_or(0)..=span.last.unwrap_or(u32::MAX))
}

fn parse_material(s: &str) -> Result<Material, String> {
    Material::from_name(s).ok_or_else(|| {
        let names: Vec<_> = Material::ALL.iter().map(|m| m.name()).collect();
        format!("unknown material `{s}` (one of: {})", names.join(", "))
    })
}

fn parse_color(s: &str) -> Result<ooze_pov::ColorBy, String> {
    ooze_pov::ColorBy::from_name(s).ok_or_else(|| {
        let names: Vec<_> = ooze_pov::ColorBy::ALL.iter().map(|m| m.name()).collect();
        format!(
            "unknown colour attribute `{s}` (one of: {})",
            names.join(", ")
        )
    })
}

fn parse_camera(s: &str) -> Result<CameraPreset, String> {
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
) -> Result<(ooze_pov::shapes::Mesh, Vec<f32>)> {
    let (m, values) = match attribute {
        None => (ooze_mesh::io::read_mesh_file(path)?, Vec::new()),
        Some(a) => {
            let bytes =
                std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
            let (m, attrs) = ooze_mesh::io::read_ply_with_attributes(&bytes, path)?;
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
    Ok((
        ooze_pov::shapes::Mesh {
            vertices: m.vertices,
            normals: m.normals,
            triangles: m.triangles,
        },
        values,
    ))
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
/// overridden by the flags.
pub fn render(args: &RenderArgs) -> Result<RenderSummary> {
    let mut s = stored_settings(&args.run_dir)?;
    if let Some(v) = args.width {
        s.width = v;
    }
    if let Some(v) = args.height {
        s.height = v;
    }
    if let Some(v) = args.quality {
        s.quality = v;
    }
    if let Some(v) = args.material {
        s.material = v;
    }
    if let Some(v) = args.camera {
        s.camera = v;
    }
    if let Some(v) = args.color {
        s.color_by = Some(v);
    }
    if let Some(v) = args.threads {
        s.threads = v;
    }
    if args.no_antialias {
        s.antialias = false;
    }
    let summary = if args.scene_only {
        write_scenes(&args.run_dir, &s, args.frames.clone(), args.quiet)?.0
    } else {
        render_run(&args.run_dir, &s, args.frames.clone(), args.quiet)?
    };
    if !args.quiet {
        print_summary(&summary);
    }
    Ok(summary)
}

fn print_summary(s: &RenderSummary) {
    println!(
        "scenes: {} frames in {}",
        s.scenes.len(),
        s.pov_dir.display()
    );
    if !s.rendered.is_empty() {
        println!("rendered: {} frames", s.rendered.len());
    }
    if let Some(p) = &s.sheet {
        println!("contact sheet: {}", p.display());
    }
    if let Some(p) = &s.gif {
        println!("animation: {}", p.display());
    }
}

/// The render settings stored in `RUN_DIR/run.json` under `"scene"` → `"render"`;
/// defaults if the file or the key is absent.
pub fn stored_settings(run_dir: &Path) -> Result<RenderSettings> {
    let path = run_dir.join("run.json");
    let Some(json) = read_run_json(&path)? else {
        return Ok(RenderSettings::default());
    };
    match json.get("scene").and_then(|s| s.get("render")) {
        None => Ok(RenderSettings::default()),
        Some(v) => serde_json::from_value(v.clone())
            .with_context(|| format!("{}: scene.render is not valid", path.display())),
    }
}

/// Reads `run.json` if it exists.
pub fn read_run_json(path: &Path) -> Result<Option<serde_json::Value>> {
    match std::fs::read(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("{}: cannot read", path.display())),
        Ok(bytes) => serde_json::from_slice(&bytes)
            .map(Some)
            .with_context(|| format!("{}: not valid JSON", path.display())),
    }
}

/// The mesh frames of a run: `(frame number, path)` of `RUN_DIR/meshes/frame_NNNN.ply`,
/// in order.
pub fn mesh_frames(run_dir: &Path) -> Result<Vec<(u32, PathBuf)>> {
    numbered_files(&run_dir.join("meshes"), "ply").with_context(|| {
        "mesh the run first (ooze run meshes it when the scene's mesh.enabled is on)"
    })
}

/// `DIR/frame_NNNN.EXT` files, by number.
pub fn numbered_files(dir: &Path, ext: &str) -> Result<Vec<(u32, PathBuf)>> {
    let entries = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list the folder", dir.display()))?;
    let mut v = Vec::new();
    for e in entries {
        let e = e.with_context(|| format!("{}: cannot list the folder", dir.display()))?;
        let name = e.file_name();
        let name = name.to_string_lossy();
        let Some(num) = name
            .strip_prefix("frame_")
            .and_then(|n| n.strip_suffix(&format!(".{ext}")))
        else {
            continue;
        };
        if let Ok(n) = num.parse::<u32>() {
            if !num.is_empty() && num.bytes().all(|b| b.is_ascii_digit()) {
                v.push((n, e.path()));
            }
        }
    }
    v.sort();
    Ok(v)
}

fn frame_name(frame: u32, ext: &str) -> String {
    format!("frame_{frame:04}.{ext}")
}

/// Writes the `.inc` of every selected mesh frame, `scene.pov` and `scene.ini`. Returns
/// the summary so far and the frames (selected, in order).
fn write_scenes(
    run_dir: &Path,
    settings: &RenderSettings,
    frames: Option<RangeInclusive<u32>>,
    quiet: bool,
) -> Result<(RenderSummary, Vec<u32>)> {
    settings
        .validate()
        .map_err(|e| anyhow::anyhow!("invalid render settings: {e}"))?;
    let all = mesh_frames(run_dir)?;
    if all.is_empty() {
        bail!(
            "{}: no frame_NNNN.ply meshes",
            run_dir.join("meshes").display()
        );
    }
    let selected: Vec<&(u32, PathBuf)> = all
        .iter()
        .filter(|(n, _)| frames.as_ref().is_none_or(|r| r.contains(n)))
        .collect();
    if selected.is_empty() {
        let r = frames.unwrap();
        bail!(
            "{}: no mesh frame in {}..={} (the run has frames {}..={})",
            run_dir.join("meshes").display(),
            r.start(),
            r.end(),
            all[0].0,
            all[all.len() - 1].0
        );
    }
    let pov_dir = run_dir.join("pov");
    std::fs::create_dir_all(&pov_dir)
        .with_context(|| format!("{}: cannot create the folder", pov_dir.display()))?;
    let mut summary = RenderSummary {
        pov_dir: pov_dir.clone(),
        ..Default::default()
    };
    let auto = settings.camera == CameraPreset::Auto;
    // With colour by attribute: one scale for the whole run, so frames compare.
    let scale = match settings.color_by {
        None => None,
        Some(a) => {
            let mut hi = 0.0f32;
            for (_, path) in &selected {
                hi = hi.max(percentile99(&read_surface_with(path, Some(a))?.1));
            }
            Some(hi)
        }
    };
    summary.color_scale = scale;
    let bar = progress(quiet, all.len() as u64, "scenes");
    let mut bounds: Option<Bounds> = None;
    // Frames with zero-area triangles left out, how many in all, the largest share (per mille).
    let mut dropped = (0usize, 0usize, 0usize);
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
            let inc = pov_dir.join(frame_name(*n, "inc"));
            let mut stats = None;
            write_atomic(&inc, |w| {
                let levels: Option<Vec<u32>> = scale.map(|hi| {
                    values
                        .iter()
                        .map(|&v| ooze_pov::colormap::level(v, hi))
                        .collect()
                });
                let s = ooze_pov::write_frame_inc_colored(
                    w,
                    *n,
                    &mesh.as_ref(),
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
            let stats = stats.expect("written");
            if stats.empty {
                summary.empty_frames.push(*n);
                warn(
                    &mut summary,
                    &bar,
                    format!(
                        "frame {n}: {} has no surface; its picture shows the floor only",
                        path.display()
                    ),
                );
            } else if stats.dropped_degenerate > 0 {
                dropped.0 += 1;
                dropped.1 += stats.dropped_degenerate;
                dropped.2 = dropped
                    .2
                    .max(stats.dropped_degenerate * 1000 / mesh.triangles.len());
            }
            summary.scenes.push(*n);
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    if dropped.0 > 0 {
        // Marching cubes makes slivers; once rounded to render.decimals some have no area,
        // and POV-Ray would warn about each. One line for the whole run.
        warn(
            &mut summary,
            &bar,
            format!(
                "left out {} triangles that have zero area at render.decimals = {} \
                 ({} frames; at most {:.1}% of a frame's triangles)",
                dropped.1,
                settings.decimals,
                dropped.0,
                dropped.2 as f64 / 10.0
            ),
        );
    }
    let aspect = settings.width as f64 / settings.height as f64;
    let camera = Camera::from_preset(settings.camera, bounds, aspect);
    let pov = pov_dir.join("scene.pov");
    write_atomic(&pov, |w| {
        ooze_pov::write_scene_pov(w, settings, &camera).map_err(std::io::Error::other)
    })
    .with_context(|| format!("{}: cannot write", pov.display()))?;
    let ini = pov_dir.join("scene.ini");
    let (first, last) = (all[0].0, all[all.len() - 1].0);
    write_atomic(&ini, |w| {
        ooze_pov::write_scene_ini(w, settings, first, last).map_err(std::io::Error::other)
    })
    .with_context(|| format!("{}: cannot write", ini.display()))?;
    let selected = selected.iter().map(|(n, _)| *n).collect();
    Ok((summary, selected))
}

fn warn(summary: &mut RenderSummary, bar: &ProgressBar, message: String) {
    bar.suspend(|| eprintln!("warning: {message}"));
    summary.warnings.push(message);
}

fn progress(quiet: bool, len: u64, what: &'static str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix:>8} [{bar:40}] {pos}/{len} {elapsed_precise} eta {eta}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_prefix(what);
    bar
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
    quiet: bool,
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
    let (mut summary, selected) = write_scenes(run_dir, settings, frames, quiet)?;
    let frames_dir = run_dir.join("frames");
    std::fs::create_dir_all(&frames_dir)
        .with_context(|| format!("{}: cannot create the folder", frames_dir.display()))?;
    let bar = progress(quiet, selected.len() as u64, "frames");
    for &n in &selected {
        let out = ooze_pov::render_frame(&povray, &frames_dir, n, settings).with_context(|| {
            format!(
                "rendering {}",
                summary.pov_dir.join(frame_name(n, "inc")).display()
            )
        })?;
        for w in out.warnings {
            warn(&mut summary, &bar, format!("frame {n}: POV-Ray: {w}"));
        }
        let png = frames_dir.join(frame_name(n, "png"));
        decode_rgb(&out.png, &png).context("POV-Ray wrote an unreadable image")?;
        write_atomic(&png, |w| std::io::Write::write_all(w, &out.png))
            .with_context(|| format!("{}: cannot write", png.display()))?;
        summary.rendered.push(n);
        bar.inc(1);
    }
    bar.finish_and_clear();

    // Sheet and GIF from every mesh frame rendered so far (this call's and earlier ones).
    let meshes: std::collections::BTreeSet<u32> =
        mesh_frames(run_dir)?.into_iter().map(|(n, _)| n).collect();
    let pictures: Vec<(u32, PathBuf)> = numbered_files(&frames_dir, "png")?
        .into_iter()
        .filter(|(n, _)| meshes.contains(n))
        .collect();
    if settings.sheet && !pictures.is_empty() {
        let path = run_dir.join("sheet.png");
        let json = read_run_json(&run_dir.join("run.json"))?;
        let mut tiles = Vec::new();
        for (label, (n, p)) in stages(&pictures) {
            let text = match json.as_ref().and_then(|j| frame_time(j, *n)) {
                Some(t) => format!("{label}: t = {t:.2} s (frame {n})"),
                None => format!("{label} (frame {n})"),
            };
            tiles.push((text, load_rgb(p)?));
        }
        let legend = settings.color_by.map(|a| ooze_pov::compose::Legend {
            title: a.legend_title().to_string(),
            hi: summary.color_scale.unwrap_or(0.0) as f64,
        });
        let png = encode_png(&contact_sheet_with_legend(&tiles, legend.as_ref())?)?;
        write_atomic(&path, |w| std::io::Write::write_all(w, &png))
            .with_context(|| format!("{}: cannot write", path.display()))?;
        summary.sheet = Some(path);
    }
    if settings.gif && !pictures.is_empty() {
        let path = run_dir.join("animation.gif");
        let images = pictures.iter().map(|(_, p)| load_rgb(p));
        write_atomic(&path, |w| {
            write_gif(w, images, settings.gif_width, settings.gif_frame_ms)
                .map_err(std::io::Error::other)
        })
        .with_context(|| format!("{}: cannot write", path.display()))?;
        summary.gif = Some(path);
    }
    Ok(summary)
}

/// The simulated time (s) of frame `n` from `run.json` (`frames[n].time`), if recorded.
pub fn frame_time(run_json: &serde_json::Value, n: u32) -> Option<f64> {
    run_json
        .get("frames")?
        .get(n as usize)?
        .get("time")?
        .as_f64()
}

/// The initial, middle and final of `items` (fewer when there are fewer than three).
pub fn stages<T>(items: &[T]) -> Vec<(&'static str, &T)> {
    match items.len() {
        0 => vec![],
        1 => vec![("initial", &items[0])],
        2 => vec![("initial", &items[0]), ("final", &items[1])],
        n => vec![
            ("initial", &items[0]),
            ("middle", &items[n / 2]),
            ("final", &items[n - 1]),
        ],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_ranges() {
        assert_eq!(parse_frames("3..7").unwrap(), 3..=7);
        assert_eq!(parse_frames("3..=7").unwrap(), 3..=7);
        assert_eq!(parse_frames("5").unwrap(), 5..=5);
        assert_eq!(parse_frames("..4").unwrap(), 0..=4);
        assert_eq!(parse_frames("9..").unwrap(), 9..=u32::MAX);
        assert!(parse_frames("7..3").unwrap_err().contains("empty"));
        assert!(parse_frames("a..3").unwrap_err().contains("`a`"));
    }

    #[test]
    fn frame_times_come_from_run_json() {
        let j = serde_json::json!({"frames": [{"time": 0.0}, {"time": 0.0333}]});
        assert_eq!(frame_time(&j, 1), Some(0.0333));
        assert_eq!(frame_time(&j, 2), None);
        assert_eq!(frame_time(&serde_json::json!({}), 0), None);
    }

    #[test]
    fn stages_pick_first_middle_last() {
        let v: Vec<u32> = (0..41).collect();
        let s: Vec<u32> = stages(&v).into_iter().map(|(_, &n)| n).collect();
        assert_eq!(s, vec![0, 20, 40]);
        assert_eq!(stages(&[1u32]).len(), 1);
    }
}
