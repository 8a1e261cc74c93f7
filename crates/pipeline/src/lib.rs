//! The ooze application as a library: what `ooze run`, `mesh`, `render`, `compare`,
//! `study` and `figure` do, as functions taking plain settings structs and a
//! [`Progress`] observer, returning typed results. The `ooze` command (`crates/cli`) only
//! parses arguments into these settings and prints what comes back.
//!
//! - [`scene`]: scene files, dotted-key overrides, body checks, sampling, memory estimate.
//! - [`run_dir`]: the run-directory layout ([`RunDir`]), the only place that knows it.
//! - [`report`]: `run.json` ([`RunReport`]).
//! - [`run`], [`mesh`], [`render`], [`compare`], [`study`], [`figure`]: the stages.

pub mod cancel;
pub mod compare;
pub mod figure;
pub mod mesh;
pub mod mesh_files;
pub mod plot;
pub mod progress;
pub mod quality;
pub mod render;
pub mod report;
pub mod run;
pub mod run_dir;
pub mod scene;
pub mod study;

pub use progress::{Event, NoProgress, Progress, Stage};
pub use quality::Quality;
pub use report::RunReport;
pub use run_dir::RunDir;
pub use scene::Scene;
