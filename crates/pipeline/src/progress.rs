//! What a long stage tells its caller while it works. The library never draws: the
//! command line turns these events into progress bars, a library user may ignore them
//! ([`NoProgress`]).

/// The stage an event belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Simulating, counted in frames.
    Simulate,
    /// Meshing, counted in frames.
    Mesh,
    /// Writing POV-Ray scenes, counted in mesh frames.
    Scenes,
    /// Rendering pictures with POV-Ray, counted in frames.
    Render,
    /// A study, counted in runs.
    Study,
}

/// One progress event.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// A stage starts, with this many units of work.
    Begin { stage: Stage, total: u64 },
    /// One more unit of the stage is done.
    Advance(Stage),
    /// The simulation stepped: simulated time (s) and steps so far.
    Simulated { time: f64, steps: u64 },
    /// What the stage works on now (a study: the run's label).
    Working(String),
    /// A line of the stage's log (a study: a run that failed); shown only with progress.
    Log(String),
    /// A warning about the output (always worth showing).
    Warning(String),
    /// A note about what was not done (always worth showing).
    Note(String),
    /// The stage is over.
    End(Stage),
}

/// Receives progress events; called from worker threads too (meshing is parallel).
pub trait Progress: Sync {
    fn event(&self, event: Event);

    /// [`Event::Begin`].
    fn begin(&self, stage: Stage, total: u64) {
        self.event(Event::Begin { stage, total });
    }

    /// [`Event::Advance`].
    fn advance(&self, stage: Stage) {
        self.event(Event::Advance(stage));
    }

    /// [`Event::Simulated`].
    fn simulated(&self, time: f64, steps: u64) {
        self.event(Event::Simulated { time, steps });
    }

    /// [`Event::End`].
    fn end(&self, stage: Stage) {
        self.event(Event::End(stage));
    }

    /// [`Event::Note`].
    fn note(&self, message: String) {
        self.event(Event::Note(message));
    }

    /// Whether the caller wants the work stopped (`ooze run` on SIGINT/SIGTERM). Asked at
    /// each step boundary of a run's simulation and before each frame is meshed or
    /// rendered; the run then stops as [`crate::cancel::Interrupted`]. Never, by default;
    /// [`crate::cancel::WithCancel`] asks an `AtomicBool`.
    fn cancelled(&self) -> bool {
        false
    }
}

/// Ignores every event.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn event(&self, _: Event) {}
}

impl<F: Fn(Event) + Sync> Progress for F {
    fn event(&self, event: Event) {
        self(event)
    }
}
