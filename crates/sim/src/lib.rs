//! ooze-sim: the unified particle model of Sun & Han (2010) for non-Newtonian fluids.
//!
//! Weakly compressible SPH whose momentum equation carries an elastic strain tensor with
//! a von Mises yield and a viscoplastic stress. The physics is written down in the
//! repository's `docs/model.md` (the paper restated, its typos fixed, every departure with
//! its measured reason); each module cites the paper's equation numbers and model.md's
//! sections.
//!
//! Physics only: no command line, no file formats. Parameters and initial positions in
//! ([`SimConfig`], [`InitialState`]), state out ([`Simulation::snapshot`]).

pub mod boundary;
mod checks;
pub mod config;
mod defaults;
pub mod error;
mod mesh;
pub mod neighbors;
pub mod particles;
pub mod passes;
pub mod presets;
pub mod rheology;
pub mod sampling;
pub mod shapes;
pub mod simulation;
pub mod stats;
pub mod tensor;
pub mod timestep;
pub mod walls;

pub use checks::MemoryEstimate;
pub use config::{
    ConfigError, Discretisation, Domain, Material, PressureSolver, SimConfig, Solver, TimeSettings,
    UnstableDt, ViscosityForm,
};
pub use error::SimError;
pub use kernel::KernelKind;
pub use mesh::{Mesh, Topology};
pub use sampling::Sampling;
pub use shapes::Body;
pub use simulation::checkpoint::{RestoreError, State};
pub use simulation::dfsph::{SolverFrame, SolverWarning};
pub use simulation::{DtStats, InitialState, Simulation, Snapshot};
pub use stats::FrameStats;
pub use timestep::DtLimit;

/// The kernels, from the leaf crate `ooze-kernels` (shared with the mesher); the paths
/// `ooze_sim::kernel::*` and `ooze_sim::Real` stay as they were.
pub use ooze_kernels as kernel;
/// The scalar type of the hot path. Reductions (energies, momenta, errors) use `f64`.
pub use ooze_kernels::Real;
