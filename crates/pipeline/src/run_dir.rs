//! The run directory, the one place that knows its layout:
//!
//! ```text
//! RUN_DIR/run.json               the run report (RunReport)
//! RUN_DIR/checkpoint.bin         the latest checkpoint (for `--resume`)
//! RUN_DIR/particles/frame_NNNN.ply
//! RUN_DIR/meshes/frame_NNNN.{ply,stl}
//! RUN_DIR/pov/frame_NNNN.inc, scene.pov, scene.ini
//! RUN_DIR/frames/frame_NNNN.png
//! RUN_DIR/sheet.png, animation.gif
//! ```
//!
//! Frame files are named `frame_` + the frame number in at least four digits + `.EXT`,
//! and every listing uses that one rule ([`list_frames`]).

use crate::report::RunReport;
use anyhow::{Context, Result};
use ooze_mesh::MeshSettings;
use ooze_pov::RenderSettings;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The run report's file name.
pub(crate) const REPORT_FILE: &str = "run.json";

/// The checkpoint's file name (the latest; replaced atomically).
pub(crate) const CHECKPOINT_FILE: &str = "checkpoint.bin";

/// The folders of a run's outputs (what `--force` clears).
const OUTPUT_DIRS: [&str; 4] = ["particles", "meshes", "pov", "frames"];

/// The file name of frame `n`: `frame_NNNN.EXT`.
pub(crate) fn frame_file_name(n: u32, ext: &str) -> String {
    format!("frame_{n:04}.{ext}")
}

/// The frame number of a file named `frame_NNNN.EXT` (four digits or more), else None.
pub(crate) fn frame_number(name: &str, ext: &str) -> Option<u32> {
    let digits = name.strip_prefix("frame_")?.strip_suffix(ext)?;
    let digits = digits.strip_suffix('.')?;
    if digits.len() >= 4 && digits.bytes().all(|b| b.is_ascii_digit()) {
        digits.parse().ok()
    } else {
        None
    }
}

/// The digits of a file named `frame_NNNN.EXT` (four or more), parsed or not.
fn frame_number_digits<'a>(name: &'a str, ext: &str) -> Option<&'a str> {
    let digits = name.strip_prefix("frame_")?.strip_suffix(ext)?;
    let digits = digits.strip_suffix('.')?;
    (digits.len() >= 4 && digits.bytes().all(|b| b.is_ascii_digit())).then_some(digits)
}

/// The `frame_NNNN.EXT` files in `dir`, by frame number; a frame number beyond 32 bits is
/// an error naming the file.
pub(crate) fn list_frames(dir: &Path, ext: &str) -> Result<Vec<(u32, PathBuf)>> {
    let cannot = || format!("{}: cannot list the folder", dir.display());
    let mut frames = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(cannot)? {
        let entry = entry.with_context(cannot)?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        if let Some(n) = frame_number(name, ext) {
            frames.push((n, entry.path()));
        } else if frame_number_digits(name, ext).is_some() {
            anyhow::bail!(
                "{}: frame number {} is not a 32-bit frame number",
                entry.path().display(),
                frame_number_digits(name, ext).unwrap_or_default()
            );
        }
    }
    frames.sort();
    Ok(frames)
}

/// A run directory.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    pub fn new(root: impl Into<PathBuf>) -> RunDir {
        RunDir { root: root.into() }
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn particles_dir(&self) -> PathBuf {
        self.root.join("particles")
    }

    pub fn meshes_dir(&self) -> PathBuf {
        self.root.join("meshes")
    }

    pub fn pov_dir(&self) -> PathBuf {
        self.root.join("pov")
    }

    pub fn frames_dir(&self) -> PathBuf {
        self.root.join("frames")
    }

    pub fn report_path(&self) -> PathBuf {
        self.root.join(REPORT_FILE)
    }

    pub fn sheet_path(&self) -> PathBuf {
        self.root.join("sheet.png")
    }

    pub fn gif_path(&self) -> PathBuf {
        self.root.join("animation.gif")
    }

    pub fn scene_pov_path(&self) -> PathBuf {
        self.pov_dir().join("scene.pov")
    }

    pub fn scene_ini_path(&self) -> PathBuf {
        self.pov_dir().join("scene.ini")
    }

    /// `particles/frame_NNNN.ply`.
    pub fn particle_frame(&self, n: u32) -> PathBuf {
        self.particles_dir().join(frame_file_name(n, "ply"))
    }

    /// `meshes/frame_NNNN.EXT` (`ext`: ply or stl).
    pub fn mesh_frame(&self, n: u32, ext: &str) -> PathBuf {
        self.meshes_dir().join(frame_file_name(n, ext))
    }

    /// `pov/frame_NNNN.inc`.
    pub fn pov_frame(&self, n: u32) -> PathBuf {
        self.pov_dir().join(frame_file_name(n, "inc"))
    }

    /// `frames/frame_NNNN.png`.
    pub fn picture(&self, n: u32) -> PathBuf {
        self.frames_dir().join(frame_file_name(n, "png"))
    }

    /// `particles.pvd`: the particle frames' VTU files with their times (ParaView).
    pub fn particles_pvd_path(&self) -> PathBuf {
        self.root.join("particles.pvd")
    }

    /// `meshes.pvd`: the meshes' VTP files with their times (ParaView).
    pub fn meshes_pvd_path(&self) -> PathBuf {
        self.root.join("meshes.pvd")
    }

    /// The particle frames, by number: `frame_NNNN.ply`, or `.vtu` where a frame has no PLY
    /// (a run whose `output.particle_formats` holds only `vtu`).
    pub fn particle_frames(&self) -> Result<Vec<(u32, PathBuf)>> {
        let mut frames: std::collections::BTreeMap<u32, PathBuf> =
            list_frames(&self.particles_dir(), "vtu")?
                .into_iter()
                .collect();
        frames.extend(list_frames(&self.particles_dir(), "ply")?);
        Ok(frames.into_iter().collect())
    }

    /// The surface meshes of one format (`ply`, `stl`, `obj`, `vtp`), by number.
    pub fn mesh_frames_of(&self, ext: &str) -> Result<Vec<(u32, PathBuf)>> {
        list_frames(&self.meshes_dir(), ext)
    }

    /// The PLY surface meshes, by number.
    pub fn mesh_frames(&self) -> Result<Vec<(u32, PathBuf)>> {
        list_frames(&self.meshes_dir(), "ply")
            .context("mesh the run first (ooze run meshes it when the scene's mesh.enabled is on)")
    }

    /// The rendered pictures, by number.
    pub fn pictures(&self) -> Result<Vec<(u32, PathBuf)>> {
        list_frames(&self.frames_dir(), "png")
    }

    /// Creates `particles/` and removes what an earlier run left there and its `run.json`,
    /// so the folder holds one run.
    pub fn prepare_particles(&self) -> Result<()> {
        let dir = self.particles_dir();
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        for ext in ["ply", "vtu"] {
            for (_, path) in list_frames(&dir, ext)? {
                std::fs::remove_file(&path)
                    .with_context(|| format!("cannot remove stale {}", path.display()))?;
            }
        }
        let _ = std::fs::remove_file(self.particles_pvd_path());
        let _ = std::fs::remove_file(self.report_path());
        Ok(())
    }

    /// `checkpoint.bin`.
    pub fn checkpoint_path(&self) -> PathBuf {
        self.root.join(CHECKPOINT_FILE)
    }

    /// The output folders (particles, meshes, pov, frames).
    fn output_dirs(&self) -> impl Iterator<Item = PathBuf> + '_ {
        OUTPUT_DIRS.iter().map(|d| self.root.join(d))
    }

    /// Whether the folder holds the outputs of an earlier run, and what says so.
    pub fn earlier_run(&self) -> Option<String> {
        if let Ok(r) = self.read_report() {
            return Some(format!(
                "{} (status {:?}, {} frames)",
                REPORT_FILE,
                r.status,
                r.frames.len()
            ));
        }
        if self.report_path().exists() {
            return Some(REPORT_FILE.to_string());
        }
        if self.checkpoint_path().exists() {
            return Some(CHECKPOINT_FILE.to_string());
        }
        OUTPUT_DIRS
            .iter()
            .find(|d| std::fs::read_dir(self.root.join(d)).is_ok_and(|mut e| e.next().is_some()))
            .map(|d| format!("{d}/"))
    }

    /// `--force`: removes an earlier run's outputs (only ooze's own names).
    pub fn clear_earlier_run(&self) -> Result<()> {
        for path in self.output_dirs() {
            if path.exists() {
                std::fs::remove_dir_all(&path)
                    .with_context(|| format!("--force: cannot remove {}", path.display()))?;
            }
        }
        for path in [self.report_path(), self.checkpoint_path()] {
            if path.exists() {
                std::fs::remove_file(&path)
                    .with_context(|| format!("--force: cannot remove {}", path.display()))?;
            }
        }
        Ok(())
    }

    /// Removes the temp files a killed writer left in the folder and its output folders.
    pub fn remove_stale_temps(&self) -> Result<()> {
        for d in std::iter::once(self.root.clone()).chain(self.output_dirs()) {
            ooze_io::remove_stale_temps(&d)
                .with_context(|| format!("cannot clear stale temp files in {}", d.display()))?;
        }
        Ok(())
    }

    /// Writes `checkpoint.bin` atomically.
    pub fn write_checkpoint(&self, c: &ooze_io::Checkpoint) -> Result<()> {
        let path = self.checkpoint_path();
        ooze_io::write_atomic(&path, |w| ooze_io::write_checkpoint(w, c))
            .with_context(|| format!("cannot write {}", path.display()))
    }

    /// Reads `checkpoint.bin`.
    pub fn read_checkpoint(&self) -> Result<ooze_io::Checkpoint> {
        Ok(ooze_io::read_checkpoint_file(&self.checkpoint_path())?)
    }

    /// Writes `run.json` atomically.
    pub fn write_report(&self, report: &RunReport) -> Result<()> {
        let path = self.report_path();
        ooze_io::write_atomic(&path, |w| {
            serde_json::to_writer_pretty(&mut *w, report).map_err(std::io::Error::other)
        })
        .with_context(|| format!("cannot write {}", path.display()))
    }

    /// Reads the whole `run.json` as ooze writes it.
    pub fn read_report(&self) -> Result<RunReport> {
        let path = self.report_path();
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        serde_json::from_str(&text)
            .with_context(|| format!("{}: not a valid run report", path.display()))
    }

    /// The parts of `run.json` that meshing, rendering and figures use, read leniently
    /// (other keys may be absent); None when there is no `run.json`.
    pub fn read_info(&self) -> Result<Option<RunInfo>> {
        let path = self.report_path();
        let bytes = match std::fs::read(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(e).with_context(|| format!("{}: cannot read", path.display())),
            Ok(b) => b,
        };
        serde_json::from_slice(&bytes).map(Some).map_err(|e| {
            let what = match e.classify() {
                serde_json::error::Category::Data => "not a valid run report",
                _ => "not valid JSON",
            };
            anyhow::Error::new(e).context(format!("{}: {what}", path.display()))
        })
    }

    /// The mesh settings the run was made with (`scene.mesh`), the defaults when absent.
    pub fn mesh_settings(&self) -> Result<MeshSettings> {
        Ok(self
            .read_info()?
            .and_then(|i| i.scene.mesh)
            .unwrap_or_default())
    }

    /// The render settings the run was made with (`scene.render`), the defaults when absent.
    pub fn render_settings(&self) -> Result<RenderSettings> {
        Ok(self
            .read_info()?
            .and_then(|i| i.scene.render)
            .unwrap_or_default())
    }
}

/// What [`RunDir::read_info`] reads of `run.json`.
#[derive(Clone, Debug, Default, Deserialize)]
pub struct RunInfo {
    #[serde(default)]
    pub scene: SceneInfo,
    #[serde(default)]
    pub frames: Vec<FrameInfo>,
}

impl RunInfo {
    /// The simulated time (s) of frame `n`, if recorded.
    pub fn frame_time(&self, n: u32) -> Option<f64> {
        self.frames.get(n as usize)?.time
    }
}

/// `run.json` → `scene`, as far as [`RunInfo`] reads it.
#[derive(Clone, Debug, Default, Deserialize)]
pub struct SceneInfo {
    pub name: Option<String>,
    pub material: Option<MaterialInfo>,
    pub mesh: Option<MeshSettings>,
    pub render: Option<RenderSettings>,
}

/// `run.json` → `scene` → `material`: the parameters a figure labels a run with.
#[derive(Clone, Debug, Default, Deserialize)]
pub struct MaterialInfo {
    pub mu: Option<f64>,
    pub k: Option<f64>,
    pub nu: Option<f64>,
}

/// `run.json` → `frames[n]`, as far as [`RunInfo`] reads it.
#[derive(Clone, Debug, Default, Deserialize)]
pub struct FrameInfo {
    pub time: Option<f64>,
}

/// The initial, middle and final of `items` (fewer when there are fewer than three).
pub(crate) fn stages<T>(items: &[T]) -> Vec<(&'static str, &T)> {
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
    fn frame_names_round_trip_and_one_rule_lists_them() {
        assert_eq!(frame_file_name(7, "ply"), "frame_0007.ply");
        assert_eq!(frame_number("frame_0007.ply", "ply"), Some(7));
        assert_eq!(frame_number("frame_12345.png", "png"), Some(12345));
        for bad in [
            "frame_7.ply",
            "frame_0007.stl",
            "frame_00a7.ply",
            "xframe_0007.ply",
        ] {
            assert_eq!(frame_number(bad, "ply"), None, "{bad}");
        }
    }

    #[test]
    fn frame_times_come_from_run_json() {
        let i: RunInfo =
            serde_json::from_str(r#"{"frames": [{"time": 0.0}, {"time": 0.0333}]}"#).unwrap();
        assert_eq!(i.frame_time(1), Some(0.0333));
        assert_eq!(i.frame_time(2), None);
        assert_eq!(RunInfo::default().frame_time(0), None);
    }

    #[test]
    fn stages_pick_first_middle_last() {
        let v: Vec<u32> = (0..41).collect();
        let s: Vec<u32> = stages(&v).into_iter().map(|(_, &n)| n).collect();
        assert_eq!(s, vec![0, 20, 40]);
        assert_eq!(stages(&[1u32]).len(), 1);
    }
}
