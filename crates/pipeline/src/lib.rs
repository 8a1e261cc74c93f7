//! The ooze application as a library: what `ooze run`, `mesh`, `render`, `compare`,
//! `study` and `figure` do, as functions taking plain settings structs and a
//! [`Progress`] observer, returning typed results. The `ooze` command (`crates/cli`) only
//! parses arguments into these settings and prints what comes back.
//!
//! - scene files, dotted-key overrides, body checks, sampling, memory estimate: [`Scene`];
//! - the run-directory layout, the only place that knows it: [`RunDir`];
//! - `run.json`: [`RunReport`];
//! - the stages, each with its settings struct: [`run()`], [`mesh()`], [`render()`],
//!   [`compare()`], [`study()`], [`figure()`].

// Modules are private; what a user of the crate needs is re-exported below (the facade).
mod cancel;
mod compare;
mod figure;
mod mesh;
mod mesh_files;
mod plot;
mod progress;
mod quality;
mod render;
mod report;
mod run;
mod run_dir;
mod run_files;
mod scene;
mod study;
mod writer;

// Observing and stopping a stage.
pub use cancel::{Interrupted, WithCancel};
pub use progress::{Event, NoProgress, Progress, Stage};
// Scenes, the run directory and run.json.
pub use quality::Quality;
pub use report::{DtReport, Interruption, Resume, RunReport, RunStatus};
pub use run_dir::RunDir;
pub use scene::{
    parse_assignment, parse_value, Location, OutputSettings, ParticleFormat, Scene, SceneError,
    SceneFile,
};
// The stages: settings in, a summary out.
pub use compare::{
    compare, compare_files, report as compare_report, resolve as resolve_mesh, Compared,
};
pub use figure::{figure, run_label, FigureSettings};
// A point set of another tool as a frame (what `ooze mesh FILE` meshes).
pub use mesh::{
    mesh, mesh_run, parse_format, parse_frames, parse_kernel, FrameMeshStats, FrameSpan,
    MeshRequest, MeshSummary,
};
pub use mesh_files::{frame_from_points, ForeignParams, Present};
/// The size (pixels) of the study's plot.
pub use plot::SIZE as PLOT_SIZE;
pub use render::{
    frame_range, parse_camera, parse_color, parse_material, render, render_run, RenderRequest,
    RenderSummary,
};
pub use run::{check_frames, run, RunOutcome, RunSettings, MAX_FRAMES, MAX_STEPS};
pub use study::{
    combinations as knob_combinations, finest as finest_value, pareto_front, parse_knob,
    replot as replot_study, study, Knob, Metric, StudyOutcome, StudyRow, StudySettings,
    CSV_COLUMNS as STUDY_CSV_COLUMNS, MAX_RUNS as MAX_STUDY_RUNS,
};
