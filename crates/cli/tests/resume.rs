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

/// Fails with the run's stderr unless it succeeded.
fn assert_ok(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A frame between 2 and 17 of 24, from the clock: a different cut each run.
fn random_frame() -> usize {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos() as usize;
    2 + nanos % 16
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
    assert_ok(&out);

    let kill_at = random_frame();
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
    assert_ok(&out);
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

    // Killed in the window after the last checkpoint and before run.json took its frame
    // (and before meshing): run.json one frame short and `running`. --resume meshes the
    // run and run.json gets the checkpoint's frame back.
    let mut r = run_json(&cut);
    r["frames"].as_array_mut().unwrap().pop();
    r["status"] = "running".into();
    std::fs::write(cut.join("run.json"), serde_json::to_string(&r).unwrap()).unwrap();
    std::fs::remove_dir_all(cut.join("meshes")).unwrap();
    let out = ooze(&["run", "--resume", &s(&cut), "--quiet", "--no-render"]);
    assert_ok(&out);
    let report = run_json(&cut);
    assert_eq!(report["status"], "complete");
    assert_eq!(report["frames"].as_array().unwrap().len(), 25);
    assert_eq!(report["steps"], run_json(&whole)["steps"]);
    assert_eq!(files(&whole.join("meshes")), files(&cut.join("meshes")));
    assert_eq!(not_whole(&cut, &whole, "meshes"), Vec::<String>::new());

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
    assert_ok(&out);
    // Frames 0..=2 as PLY and VTU: what the earlier run left is gone.
    assert_eq!(files(&whole.join("particles")).len(), 6);
    assert!(
        !whole.join("meshes/frame_0099.ply").exists(),
        "a stale mesh survived --force"
    );
}

/// Sends `sig` (TERM, INT) to `child`.
fn signal(child: &std::process::Child, sig: &str) {
    let ok = Command::new("kill")
        .args([format!("-{sig}"), child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success(), "kill -{sig} failed");
}

/// `ooze run SCENE --out DIR ARGS`, started.
fn start(scene: &Path, out: &Path, args: &[&str]) -> std::process::Child {
    Command::new(OOZE)
        .args([
            "run",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits until `ready()` (the run still going), at most 300 s.
fn wait_for(child: &mut std::process::Child, what: &str, ready: impl Fn() -> bool) {
    let t0 = Instant::now();
    while !ready() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run finished before {what}"
        );
        assert!(t0.elapsed() < Duration::from_secs(300), "no {what}");
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// The files in `dir/sub` that are not byte-identical to `reference/sub`'s of the same name
/// (or have none), and the temp files there.
fn not_whole(dir: &Path, reference: &Path, sub: &str) -> Vec<String> {
    files(&dir.join(sub))
        .into_iter()
        .filter(|n| {
            n.ends_with(".tmp")
                || std::fs::read(dir.join(sub).join(n)).ok()
                    != std::fs::read(reference.join(sub).join(n)).ok()
        })
        .collect()
}

fn count(dir: &Path, ext: &str) -> usize {
    std::fs::read_dir(dir)
        .map(|d| {
            d.filter(|e| {
                e.as_ref()
                    .is_ok_and(|e| e.file_name().to_string_lossy().ends_with(ext))
            })
            .count()
        })
        .unwrap_or(0)
}

/// SIGTERM while simulating, SIGINT while meshing: `ooze run` exits 143 / 130, run.json
/// says `interrupted` (stage, time and step reached), every file it left is whole, and
/// `--resume` completes it to the bytes of an uninterrupted run (the reference: that run).
#[test]
fn sigterm_and_sigint_leave_an_interrupted_run_that_resumes_to_the_same_bytes() {
    let tmp = Dir(std::env::temp_dir().join(format!("ooze-signal-{}", std::process::id())));
    std::fs::create_dir_all(&tmp.0).unwrap();
    let scene = tmp.0.join("resume.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let (whole, term, int) = (tmp.0.join("whole"), tmp.0.join("term"), tmp.0.join("int"));
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let flags = ["--quiet", "--no-render"];
    let out = start(&scene, &whole, &flags).wait_with_output().unwrap();
    assert_ok(&out);

    // SIGTERM after a frame between 2 and 17 of 24.
    let at = random_frame();
    let mut child = start(&scene, &term, &flags);
    wait_for(&mut child, &format!("frame {at}"), || frames_in(&term) > at);
    signal(&child, "TERM");
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(143), "{err}");
    assert!(
        err.contains("SIGTERM") && err.contains(&format!("ooze run --resume {}", s(&term))),
        "{err}"
    );
    let report = run_json(&term);
    assert_eq!(report["status"], "interrupted");
    let i = &report["interrupted"];
    assert_eq!(i["stage"], "simulate", "{i}");
    // The checkpoint is at or after the last frame on disk, and run.json says where.
    let last = frames_in(&term) - 1;
    assert_eq!(i["frame"], last as u64, "{i}");
    assert_eq!(report["frames"].as_array().unwrap().len(), last + 1);
    let t_last = report["frames"][last]["time"].as_f64().unwrap();
    let t_stop = i["time"].as_f64().unwrap();
    assert!(
        t_stop >= t_last && t_stop < t_last + 1.0 / 40.0,
        "{i}, frame {last} at {t_last}"
    );
    assert_eq!(i["step"], report["steps"]);
    assert!(not_whole(&term, &whole, "particles").is_empty());

    let out = ooze(&["run", "--resume", &s(&term), "--quiet", "--no-render"]);
    assert_ok(&out);
    let report = run_json(&term);
    assert_eq!(report["status"], "complete");
    let r = &report["resumes"][0];
    assert_eq!(r["previous_status"], "interrupted");
    // The resume started from the checkpoint the signal wrote.
    assert_eq!((&r["from_time"], &r["from_step"]), (&i["time"], &i["step"]));
    assert!(report.get("interrupted").is_none());
    for sub in ["particles", "meshes"] {
        assert_eq!(files(&whole.join(sub)), files(&term.join(sub)), "{sub}");
        assert_eq!(not_whole(&term, &whole, sub), Vec::<String>::new(), "{sub}");
    }

    // SIGINT once the first mesh is written: meshing stops before the next frame.
    let mut child = start(&scene, &int, &flags);
    wait_for(&mut child, "the first mesh", || {
        count(&int.join("meshes"), ".ply") > 0
    });
    signal(&child, "INT");
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    let report = run_json(&int);
    assert_eq!(report["status"], "interrupted");
    assert_eq!(report["interrupted"]["stage"], "mesh");
    let meshed = count(&int.join("meshes"), ".ply");
    eprintln!("SIGINT left {meshed} of 25 meshes");
    assert!(
        meshed < 25,
        "every frame was meshed before the signal took effect"
    );
    // No half-written mesh: each one there is the uninterrupted run's, byte for byte.
    assert_eq!(not_whole(&int, &whole, "meshes"), Vec::<String>::new());
    let out = ooze(&["run", "--resume", &s(&int), "--quiet", "--no-render"]);
    assert_ok(&out);
    assert_eq!(run_json(&int)["status"], "complete");
    assert_eq!(files(&whole.join("meshes")), files(&int.join("meshes")));
    assert_eq!(not_whole(&int, &whole, "meshes"), Vec::<String>::new());

    // kill -9 while meshing: the run must not look finished (`complete` is written only
    // after the meshes), and --resume meshes it to the same bytes.
    let killed = tmp.0.join("killed");
    let mut child = start(&scene, &killed, &flags);
    wait_for(&mut child, "the first mesh", || {
        count(&killed.join("meshes"), ".ply") > 0
    });
    signal(&child, "KILL");
    child.wait().unwrap();
    let meshed = count(&killed.join("meshes"), ".ply");
    let report = run_json(&killed);
    if meshed < 25 {
        assert_eq!(
            report["status"], "running",
            "killed with {meshed} of 25 meshes"
        );
    }
    let out = ooze(&["run", "--resume", &s(&killed), "--quiet", "--no-render"]);
    assert_ok(&out);
    let report = run_json(&killed);
    assert_eq!(report["status"], "complete");
    assert_eq!(files(&whole.join("meshes")), files(&killed.join("meshes")));
    assert_eq!(not_whole(&killed, &whole, "meshes"), Vec::<String>::new());
}

/// SIGINT while POV-Ray renders: exit 130, status `interrupted` at stage `render`, every
/// picture there whole (decodes at the asked size). Needs POV-Ray (skipped only with
/// OOZE_SKIP_POVRAY=1, refused under CI=true).
#[test]
fn sigint_while_rendering_leaves_whole_pictures_and_an_interrupted_run() {
    if std::env::var_os("OOZE_SKIP_POVRAY").is_some() {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "OOZE_SKIP_POVRAY under CI=true"
        );
        return;
    }
    let tmp = Dir(std::env::temp_dir().join(format!("ooze-signal-render-{}", std::process::id())));
    std::fs::create_dir_all(&tmp.0).unwrap();
    let scene = tmp.0.join("resume.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let dir = tmp.0.join("run");
    let args = [
        "--quiet",
        "--until",
        "0.2",
        "--set",
        "render.width=64",
        "--set",
        "render.height=48",
    ];
    let mut child = start(&scene, &dir, &args);
    wait_for(&mut child, "the first picture", || {
        count(&dir.join("frames"), ".png") > 0
    });
    signal(&child, "INT");
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    let report = run_json(&dir);
    assert_eq!(report["status"], "interrupted");
    assert_eq!(report["interrupted"]["stage"], "render");
    let pictures = files(&dir.join("frames"));
    assert!(
        pictures.len() < 9,
        "every frame was rendered before the signal: {pictures:?}"
    );
    for p in &pictures {
        let dims = image::image_dimensions(dir.join("frames").join(p));
        assert!(matches!(dims, Ok((64, 48))), "frames/{p}: {dims:?}");
    }
}

/// Issue 11: with DFSPH, a run stopped with `--until` and resumed reports in run.json the
/// solver's statistics an uninterrupted run reports: the totals over every step, the
/// warnings and each frame's iterations (the totals used to restart from zero).
#[test]
fn a_resumed_dfsph_run_reports_the_uninterrupted_runs_solver_statistics() {
    let tmp = Dir(std::env::temp_dir().join(format!("ooze-resume-df-{}", std::process::id())));
    std::fs::create_dir_all(&tmp.0).unwrap();
    let scene = tmp.0.join("resume.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let (whole, cut) = (tmp.0.join("whole"), tmp.0.join("cut"));
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let run = |out: &Path, until: &[&str]| {
        let mut args = vec![
            "run".to_string(),
            s(&scene),
            "--out".into(),
            s(out),
            "--set".into(),
            "solver.pressure=divergence_free".into(),
            "--quiet".into(),
            "--no-mesh".into(),
            "--no-render".into(),
        ];
        args.extend(until.iter().map(|a| a.to_string()));
        let args: Vec<&str> = args.iter().map(|a| a.as_str()).collect();
        assert_ok(&ooze(&args));
    };
    run(&whole, &[]);
    run(&cut, &["--until", "0.3"]);
    assert_ok(&ooze(&[
        "run",
        "--resume",
        &s(&cut),
        "--until",
        "0.6",
        "--quiet",
        "--no-mesh",
        "--no-render",
    ]));
    let (a, b) = (run_json(&whole), run_json(&cut));
    assert_eq!(b["resumes"].as_array().unwrap().len(), 1);
    assert_eq!(a["steps"], b["steps"]);
    assert!(a["solver_totals"]["steps"].as_u64().unwrap() > 0);
    for key in ["solver_totals", "solver_frames", "solver_warnings"] {
        assert_eq!(a[key], b[key], "{key}");
    }
}
