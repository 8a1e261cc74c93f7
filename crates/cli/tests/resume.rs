//! Issue 15: `ooze run` killed with SIGKILL at a random frame and resumed with `--resume`
//! writes the same frames and meshes, byte for byte, as an uninterrupted run (the
//! reference is that run, made by the same binary without any checkpoint read back).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const OOZE: &str = env!("CARGO_BIN_EXE_ooze");

/// About 500 particles, 24 frames, a checkpoint every 3 frames.
const SCENE: &str = r#"version = 1
name = "resume"

[material]
rho0 = 1.0
sound_speed = 20.0
nu = 1.0
mu = 10.0
k = 1.0
D = 0.05

[particles]
spacing = 0.06

[domain]
min = [-1.0, 0.0, -1.0]
max = [1.0, 1.5, 1.0]

[time]
end = 0.6
fps = 40.0

[output]
checkpoint_every = 3

[[body]]
shape = "sphere"
center = [0.0, 0.5, 0.0]
radius = 0.3
"#;

struct Dir(PathBuf);
impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn ooze(args: &[&str]) -> std::process::Output {
    Command::new(OOZE).args(args).output().unwrap()
}

fn files(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    names
}

fn frames_in(dir: &Path) -> usize {
    std::fs::read_dir(dir.join("particles"))
        .map(|d| {
            d.filter(|e| {
                e.as_ref()
                    .is_ok_and(|e| e.file_name().to_string_lossy().ends_with(".ply"))
            })
            .count()
        })
        .unwrap_or(0)
}

fn run_json(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap()
}

#[test]
fn a_run_killed_and_resumed_writes_the_same_bytes() {
    let tmp = Dir(std::env::temp_dir().join(format!("ooze-resume-{}", std::process::id())));
    std::fs::create_dir_all(&tmp.0).unwrap();
    let scene = tmp.0.join("resume.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let (whole, cut) = (tmp.0.join("whole"), tmp.0.join("cut"));
    let s = |p: &Path| p.to_str().unwrap().to_string();

    let out = ooze(&[
        "run",
        &s(&scene),
        "--out",
        &s(&whole),
        "--quiet",
        "--no-render",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // A frame between 2 and 17 of 24, from the clock: a different cut each run.
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos() as usize;
    let kill_at = 2 + nanos % 16;
    let mut child = Command::new(OOZE)
        .args([
            "run",
            &s(&scene),
            "--out",
            &s(&cut),
            "--quiet",
            "--no-render",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while frames_in(&cut) < kill_at + 1 {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run finished before frame {kill_at}"
        );
        assert!(
            t0.elapsed() < Duration::from_secs(300),
            "no frame {kill_at}"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    eprintln!(
        "killed after frame {kill_at} ({} frames on disk)",
        frames_in(&cut)
    );
    assert_eq!(
        run_json(&cut)["status"],
        "running",
        "a killed run must not look finished"
    );
    // Stale temp files of a killed writer are removed at start.
    std::fs::write(cut.join("particles/.frame_0023.ply.99999.tmp"), b"half").unwrap();

    let out = ooze(&["run", "--resume", &s(&cut), "--quiet", "--no-render"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for sub in ["particles", "meshes"] {
        let (a, b) = (whole.join(sub), cut.join(sub));
        assert_eq!(files(&a), files(&b), "{sub}");
        for name in files(&a) {
            let (x, y) = (
                std::fs::read(a.join(&name)).unwrap(),
                std::fs::read(b.join(&name)).unwrap(),
            );
            assert!(
                x == y,
                "{sub}/{name} differs after the resume from frame {kill_at}"
            );
        }
    }
    // 25 frames, each as PLY and VTU (output.particle_formats' default).
    let particles = files(&whole.join("particles"));
    for ext in [".ply", ".vtu"] {
        assert_eq!(
            particles.iter().filter(|n| n.ends_with(ext)).count(),
            25,
            "{ext}"
        );
    }
    let report = run_json(&cut);
    assert_eq!(report["status"], "complete");
    assert_eq!(report["resumes"][0]["previous_status"], "interrupted");
    assert_eq!(report["frames"].as_array().unwrap().len(), 25);
    assert_eq!(report["steps"], run_json(&whole)["steps"]);

    // A finished run says so.
    let out = ooze(&["run", "--resume", &s(&cut), "--quiet", "--no-render"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("already complete"),
        "{err}"
    );
    // A changed scene is refused, naming the key.
    let out = ooze(&[
        "run",
        "--resume",
        &s(&cut),
        "--until",
        "2",
        "--set",
        "material.nu=2",
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("changed keys material.nu"),
        "{err}"
    );

    // Rerunning into a folder with a run is refused without --force; --force clears it.
    std::fs::write(whole.join("meshes/frame_0099.ply"), b"stale").unwrap();
    let out = ooze(&[
        "run",
        &s(&scene),
        "--out",
        &s(&whole),
        "--until",
        "0.05",
        "--quiet",
        "--no-render",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("holds an earlier run"),
        "{err}"
    );
    let out = ooze(&[
        "run",
        &s(&scene),
        "--out",
        &s(&whole),
        "--until",
        "0.05",
        "--force",
        "--quiet",
        "--no-render",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Frames 0..=2 as PLY and VTU: what the earlier run left is gone.
    assert_eq!(files(&whole.join("particles")).len(), 6);
    assert!(
        !whole.join("meshes/frame_0099.ply").exists(),
        "a stale mesh survived --force"
    );
}
