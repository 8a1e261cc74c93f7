//! Stopping a run from outside: a [`Progress`] whose [`Progress::cancelled`] says yes makes
//! `ooze run` stop at the next step boundary (or before the next frame it meshes or
//! renders), write a checkpoint and `run.json` with status `interrupted`, and return
//! [`Interrupted`]. `ooze run --resume` continues it.

use crate::progress::{Event, Progress, Stage};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

/// `inner`, cancelled when `flag` is set (by a signal handler, another thread ...).
pub struct WithCancel<'a> {
    pub inner: &'a dyn Progress,
    pub flag: &'a AtomicBool,
}

impl Progress for WithCancel<'_> {
    fn event(&self, event: Event) {
        self.inner.event(event)
    }

    fn cancelled(&self) -> bool {
        self.flag.load(Ordering::Relaxed) || self.inner.cancelled()
    }
}

/// A run stopped because its [`Progress`] was cancelled. Its checkpoint and `run.json`
/// (status `interrupted`) are written; every file in its folder is whole.
#[derive(Clone, Debug, PartialEq)]
pub struct Interrupted {
    pub run_dir: PathBuf,
    /// The stage it stopped in: Simulate, Mesh, Scenes or Render.
    pub stage: Stage,
    /// The simulated time (s) and step reached, and the last particle frame written.
    pub time: f64,
    pub step: u64,
    pub frame: u32,
}

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let stage = match self.stage {
            Stage::Simulate => "simulating",
            Stage::Mesh => "meshing",
            Stage::Scenes | Stage::Render => "rendering",
            Stage::Study => "in a study",
        };
        write!(
            f,
            "interrupted while {stage} at t = {} s (step {}, frame {}); checkpoint and run.json written in {}; continue with: ooze run --resume {}",
            self.time,
            self.step,
            self.frame,
            self.run_dir.display(),
            self.run_dir.display()
        )
    }
}

impl std::error::Error for Interrupted {}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::{run, RunSettings};
    use crate::NoProgress;
    use std::sync::atomic::AtomicU64;

    /// About 500 particles, 8 frames at 40 fps, no mesh.
    const SCENE: &str = r#"version = 1
name = "cancel"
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
end = 0.2
fps = 40.0
[mesh]
enabled = false
[[body]]
shape = "sphere"
center = [0.0, 0.5, 0.0]
radius = 0.3
"#;

    /// Cancels once the simulation has taken `at` steps.
    struct AtStep {
        at: u64,
        steps: AtomicU64,
    }

    impl Progress for AtStep {
        fn event(&self, e: Event) {
            if let Event::Simulated { steps, .. } = e {
                self.steps.store(steps, Ordering::Relaxed);
            }
        }
        fn cancelled(&self) -> bool {
            self.steps.load(Ordering::Relaxed) >= self.at
        }
    }

    fn bytes(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
        let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir.join("particles"))
            .unwrap()
            .map(|e| {
                let p = e.unwrap().path();
                let name = p.file_name().unwrap().to_string_lossy().into_owned();
                (name, std::fs::read(&p).unwrap())
            })
            .collect();
        v.sort();
        v
    }

    /// Cancelled between two frames (at step 45; and at step 3, before frame 1, whose
    /// checkpoint is labelled frame 0), the run stops there with status `interrupted` and a
    /// checkpoint of that step; resumed, it writes the same bytes as a run never stopped
    /// (the reference: that run, the same code without a checkpoint), and run.json holds
    /// each frame once.
    #[test]
    fn a_run_cancelled_between_frames_resumes_to_the_same_bytes() {
        cancel_at_and_resume(45);
        cancel_at_and_resume(3);
    }

    fn cancel_at_and_resume(at: u64) {
        let tmp = std::env::temp_dir().join(format!("ooze-cancel-{}-{at}", std::process::id()));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).unwrap();
        let scene = tmp.join("cancel.toml");
        std::fs::write(&scene, SCENE).unwrap();
        let (whole, cut) = (tmp.join("whole"), tmp.join("cut"));
        let settings = |out: &std::path::Path| RunSettings {
            threads: Some(2),
            ..RunSettings::new(&scene, out)
        };
        run(&settings(&whole), &NoProgress).unwrap();

        let stop = AtStep {
            at,
            steps: AtomicU64::new(0),
        };
        let err = run(&settings(&cut), &stop).unwrap_err();
        let i = err
            .downcast_ref::<Interrupted>()
            .expect("an Interrupted error");
        assert_eq!((i.stage, i.step), (Stage::Simulate, at), "{i}");
        let frame_time = i.frame as f64 / 40.0;
        assert!(
            i.time > frame_time + 1e-9 && i.time < frame_time + 1.0 / 40.0,
            "step {at} at t = {} is not between frames {} and {}",
            i.time,
            i.frame,
            i.frame + 1
        );
        let dir = crate::RunDir::new(&cut);
        let report = dir.read_report().unwrap();
        assert_eq!(report.status, crate::report::RunStatus::Interrupted);
        assert_eq!(report.steps, at);
        let c = dir.read_checkpoint().unwrap();
        assert_eq!((c.frame, c.state.time), (i.frame, i.time));
        assert!(err.to_string().contains("ooze run --resume"), "{err}");

        let resume = RunSettings {
            resume: Some(cut.clone()),
            threads: Some(2),
            ..RunSettings::default()
        };
        let done = run(&resume, &NoProgress).unwrap();
        assert_eq!(done.report.status, crate::report::RunStatus::Complete);
        assert_eq!(done.report.resumes[0].from_step, at);
        assert_eq!(done.report.frames.len(), 9, "each frame once in run.json");
        let (a, b) = (bytes(&whole), bytes(&cut));
        assert_eq!(a.len(), 18, "9 frames as PLY and VTU");
        for ((na, xa), (nb, xb)) in a.iter().zip(&b) {
            assert!(na == nb && xa == xb, "{na} / {nb} differ after the resume");
        }
        assert_eq!(a.len(), b.len());
        let _ = std::fs::remove_dir_all(&tmp);
    }
}
