//! Progress bars (indicatif) for the pipeline's progress events: frames, simulated time,
//! steps/s, ETA; hidden with `--quiet` (warnings and notes are printed all the same).

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use ooze_pipeline::{Event, Progress, Stage};
use std::sync::Mutex;
use std::time::{Duration, Instant};

pub(crate) struct Bars {
    quiet: bool,
    state: Mutex<State>,
}

struct State {
    bar: Option<ProgressBar>,
    started: Instant,
    last: Instant,
}

impl Bars {
    pub(crate) fn new(quiet: bool) -> Bars {
        let now = Instant::now();
        Bars {
            quiet,
            state: Mutex::new(State {
                bar: None,
                started: now,
                last: now,
            }),
        }
    }
}

fn style(stage: Stage) -> ProgressStyle {
    let template = match stage {
        Stage::Simulate => "{prefix} [{bar:30}] frame {pos}/{len} {msg} ETA {eta}",
        Stage::Mesh => "meshing {bar:40} {pos}/{len} frames [{elapsed_precise}, eta {eta}]",
        Stage::Scenes | Stage::Render => {
            "{prefix:>8} [{bar:40}] {pos}/{len} {elapsed_precise} eta {eta}"
        }
        Stage::Study => "study [{bar:30}] run {pos}/{len} {msg} (elapsed {elapsed}, ETA {eta})",
    };
    let style =
        ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar());
    match stage {
        Stage::Mesh => style,
        _ => style.progress_chars("=> "),
    }
}

impl Progress for Bars {
    fn event(&self, event: Event) {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        match event {
            Event::Begin { stage, total } => {
                let bar = if self.quiet {
                    ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden())
                } else {
                    ProgressBar::new(total)
                };
                bar.set_style(style(stage));
                match stage {
                    Stage::Simulate => bar.set_prefix("simulate"),
                    Stage::Scenes => bar.set_prefix("scenes"),
                    Stage::Render => bar.set_prefix("frames"),
                    Stage::Study => bar.enable_steady_tick(Duration::from_millis(500)),
                    Stage::Mesh => {}
                }
                let now = Instant::now();
                (s.started, s.last) = (now, now);
                s.bar = Some(bar);
            }
            Event::Advance(_) => {
                if let Some(bar) = &s.bar {
                    bar.inc(1);
                }
            }
            Event::Simulated { time, steps } => {
                // The message at most ten times a second.
                let now = Instant::now();
                if now.duration_since(s.last) >= Duration::from_millis(100) {
                    s.last = now;
                    let rate = steps as f64 / now.duration_since(s.started).as_secs_f64().max(1e-9);
                    if let Some(bar) = &s.bar {
                        bar.set_message(format!("t = {time:.3} s, {rate:.0} steps/s"));
                    }
                }
            }
            Event::Working(message) => {
                if let Some(bar) = &s.bar {
                    bar.set_message(message);
                }
            }
            Event::Log(line) => {
                if let Some(bar) = &s.bar {
                    bar.println(line);
                }
            }
            Event::Warning(message) => match &s.bar {
                Some(bar) => bar.suspend(|| eprintln!("warning: {message}")),
                None => eprintln!("warning: {message}"),
            },
            Event::Note(message) => eprintln!("note: {message}"),
            Event::End(_) => {
                if let Some(bar) = s.bar.take() {
                    bar.finish_and_clear();
                }
            }
        }
    }
}
