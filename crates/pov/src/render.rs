//! Running POV-Ray on one frame of an emitted scene.

use crate::error::RenderError;
use crate::settings::RenderSettings;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// One rendered frame: the PNG bytes POV-Ray wrote, and the warnings it printed.
#[derive(Clone, Debug)]
pub struct RenderedFrame {
    pub png: Vec<u8>,
    /// POV-Ray's warning lines, without the note about a missing per-user configuration
    /// file (which every headless install prints).
    pub warnings: Vec<String>,
}

/// The `povray` arguments for frame `frame` of `RUN_DIR/pov/scene.ini`, run with
/// `RUN_DIR/frames` as the working directory (POV-Ray writes only under the current
/// directory and /tmp by default). `output` is the image file name, relative to `frames`;
/// POV-Ray appends the frame number to it.
pub fn povray_args(settings: &RenderSettings, frame: u32, output: &str) -> Vec<String> {
    let mut args = vec![
        "../pov/scene.ini".to_string(),
        format!("+SF{frame}"),
        format!("+EF{frame}"),
        "-D".to_string(),
        "-V".to_string(),
        "+FN".to_string(),
        format!("+O{output}"),
        format!("+W{}", settings.width),
        format!("+H{}", settings.height),
        format!("+Q{}", settings.quality),
    ];
    if settings.antialias {
        args.push(format!("+A{}", settings.antialias_threshold));
    } else {
        args.push("-A".to_string());
    }
    if settings.threads > 0 {
        args.push(format!("+WT{}", settings.threads));
    }
    args
}

/// Renders frame `frame` with POV-Ray: `frames_dir` is `RUN_DIR/frames` (it must exist,
/// beside `RUN_DIR/pov` holding `scene.ini`, `scene.pov` and the frame's `.inc`). The image
/// goes to a hidden temporary name, is read back and removed; the caller writes it where
/// it belongs (atomically).
pub fn render_frame(
    povray: &Path,
    frames_dir: &Path,
    frame: u32,
    settings: &RenderSettings,
) -> Result<RenderedFrame, RenderError> {
    let prefix = format!(".ooze-render-{}-{frame:04}-", std::process::id());
    let io = |source| RenderError::Io {
        frame,
        dir: frames_dir.to_path_buf(),
        source,
    };
    remove_outputs(frames_dir, &prefix).map_err(io)?;
    let output = Command::new(povray)
        .args(povray_args(settings, frame, &format!("{prefix}.png")))
        .current_dir(frames_dir)
        .stdin(Stdio::null())
        .output()
        .map_err(|source| RenderError::Spawn {
            program: povray.to_path_buf(),
            source,
        })?;
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned()
        + &String::from_utf8_lossy(&output.stdout);
    let found = outputs(frames_dir, &prefix).map_err(io)?;
    if !output.status.success() {
        let _ = remove_outputs(frames_dir, &prefix);
        return Err(RenderError::Failed {
            frame,
            status: output.status.to_string(),
            message: error_text(&stderr),
        });
    }
    let Some(path) = found.first() else {
        return Err(RenderError::NoOutput {
            frame,
            dir: frames_dir.to_path_buf(),
            message: error_text(&stderr),
        });
    };
    let png = std::fs::read(path).map_err(io)?;
    remove_outputs(frames_dir, &prefix).map_err(io)?;
    Ok(RenderedFrame {
        png,
        warnings: warnings(&stderr),
    })
}

fn outputs(dir: &Path, prefix: &str) -> std::io::Result<Vec<PathBuf>> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir)? {
        let e = e?;
        let name = e.file_name();
        let name = name.to_string_lossy();
        if name.starts_with(prefix) && name.ends_with(".png") {
            v.push(e.path());
        }
    }
    v.sort();
    Ok(v)
}

fn remove_outputs(dir: &Path, prefix: &str) -> std::io::Result<()> {
    for p in outputs(dir, prefix)? {
        std::fs::remove_file(p)?;
    }
    Ok(())
}

/// Whether a line of POV-Ray's output is the note about the missing per-user
/// configuration file (harmless; printed by every install without `~/.povray`).
pub(crate) fn is_user_config_note(line: &str) -> bool {
    line.contains("cannot open the user configuration file")
}

/// POV-Ray's warning lines (`Parse Warning`, `Warning:`, `Possible ... Error`).
pub(crate) fn warnings(text: &str) -> Vec<String> {
    text.lines()
        .map(str::trim)
        .filter(|l| !is_user_config_note(l))
        .filter(|l| {
            l.contains("Warning:") || l.contains("Parse Warning") || l.starts_with("Possible ")
        })
        .map(str::to_string)
        .collect()
}

/// The part of POV-Ray's output that explains a failure: the lines that mention an error,
/// with the source line POV-Ray quotes before them; the last 20 lines if none does.
pub(crate) fn error_text(text: &str) -> String {
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim_end)
        .filter(|l| !is_user_config_note(l))
        .collect();
    let mut keep = vec![false; lines.len()];
    for (i, l) in lines.iter().enumerate() {
        let lower = l.to_ascii_lowercase();
        if lower.contains("error") || lower.starts_with("file ") || lower.contains("failed") {
            keep[i] = true;
            keep[i.saturating_sub(3)..i].fill(true);
        }
    }
    let picked: Vec<&str> = lines
        .iter()
        .zip(&keep)
        .filter(|(_, &k)| k)
        .map(|(l, _)| *l)
        .collect();
    let picked = if picked.is_empty() {
        lines[lines.len().saturating_sub(20)..].to_vec()
    } else {
        picked
    };
    picked.join("\n")
}
