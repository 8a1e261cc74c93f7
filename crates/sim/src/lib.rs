//! ooze-sim: the unified particle model of Sun & Han (2010) for non-Newtonian fluids.
//!
//! Weakly compressible SPH whose momentum equation carries an elastic strain tensor with
//! a von Mises yield and a viscoplastic stress. The physics follows
//! `shared/docs/model.md`, which restates the paper and fixes its typos; each module
//! cites the paper's equation numbers and model.md's decisions.
//!
//! Physics only: no command line, no file formats. Parameters and initial positions in
//! ([`SimConfig`], [`InitialState`]), state out ([`Simulation::snapshot`]).

pub mod boundary;
pub mod config;
pub mod error;
pub mod kernel;
pub mod neighbors;
pub mod particles;
pub mod passes;
pub mod presets;
pub mod rheology;
pub mod shapes;
pub mod simulation;
pub mod stats;
pub mod tensor;
pub mod timestep;
pub mod walls;

pub use config::{
    ConfigError, Discretisation, Domain, Material, PressureSolver, SimConfig, Solver, TimeSettings,
    UnstableDt, ViscosityForm,
};
pub use error::SimError;
pub use kernel::KernelKind;
pub use shapes::{Body, Surface};
pub use simulation::dfsph::{SolverFrame, SolverWarning};
pub use simulation::checkpoint::{RestoreError, State};
pub use simulation::{DtStats, InitialState, Simulation, Snapshot};
pub use stats::FrameStats;
pub use timestep::DtLimit;

/// The scalar type of the hot path. Reductions (energies, momenta, errors) use `f64`.
pub type Real = f32;
