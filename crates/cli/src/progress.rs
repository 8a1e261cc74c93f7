//! Progress bars (indicatif): frames, simulated time, steps/s, ETA; silent with `--quiet`.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::cell::Cell;
use std::time::Instant;

pub struct Progress {
    bar: ProgressBar,
    started: Instant,
    last: Cell<Instant>,
}

impl Progress {
    /// A bar over `frames` frames; hidden when `quiet`.
    pub fn new(frames: u64, quiet: bool) -> Progress {
        let bar = if quiet {
            ProgressBar::with_draw_target(Some(frames), ProgressDrawTarget::hidden())
        } else {
            ProgressBar::new(frames)
        };
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] frame {pos}/{len} {msg} ETA {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_prefix("simulate");
        let now = Instant::now();
        Progress {
            bar,
            started: now,
            last: Cell::new(now),
        }
    }

    /// After each step: refreshes the message at most ten times a second.
    pub fn step(&self, time: f64, steps: u64) {
        let now = Instant::now();
        if now.duration_since(self.last.get()).as_millis() >= 100 {
            self.last.set(now);
            let rate = steps as f64 / now.duration_since(self.started).as_secs_f64().max(1e-9);
            self.bar
                .set_message(format!("t = {time:.3} s, {rate:.0} steps/s"));
        }
    }

    pub fn frame(&self, frame: u64) {
        self.bar.set_position(frame);
    }

    pub fn done(&self) {
        self.bar.finish_and_clear();
    }
}
