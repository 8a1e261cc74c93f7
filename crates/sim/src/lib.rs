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

// Modules are private; what a user of the crate needs is re-exported below (the facade).
mod boundary;
mod checks;
mod config;
mod defaults;
mod error;
mod mesh;
mod neighbors;
mod particles;
mod passes;
mod presets;
mod rheology;
mod sampling;
mod shapes;
mod simulation;
mod stats;
mod tensor;
mod timestep;
mod walls;
mod warm;

// The scene's parameters and their checks.
pub use checks::MemoryEstimate;
pub use config::{
    ConfigError, Discretisation, Domain, Material, PressureSolver, SimConfig, Solver, TimeSettings,
    UnstableDt, ViscosityForm,
};
// Bodies and their particles; the triangle mesh of a `mesh` body (and of the mesher).
pub use mesh::{Mesh, Topology};
pub use presets::sphere_drop;
pub use sampling::Sampling;
pub use shapes::Body;
// The simulation, its input, output, statistics and checkpoint state.
pub use error::SimError;
pub use particles::{Particles, Terms};
pub use simulation::checkpoint::{RestoreError, State};
pub use simulation::dfsph::{SolverFrame, SolverState, SolverStateError, SolverWarning};
pub use simulation::{DtStats, InitialState, Simulation, Snapshot};
pub use stats::FrameStats;
pub use tensor::{Sym3, Sym3A};
pub use timestep::{DtLimit, StepBounds};
// The model's building blocks that a reference implementation (tests/examples/naive.rs)
// shares: the domain's planes, the constitutive law; and the cell grid the mesher uses for
// its neighbour search.
pub use boundary::Boundaries;
pub use neighbors::Grid as NeighborGrid;
pub use rheology::{eta_tangent_max, plastic_rate, viscoplastic_viscosity};

/// The kernels, from the leaf crate `ooze-kernels` (shared with the mesher); the paths
/// `ooze_sim::kernel::*`, `ooze_sim::KernelKind` and `ooze_sim::Real` stay as they were.
pub use ooze_kernels as kernel;
pub use ooze_kernels::KernelKind;
/// The scalar type of the hot path. Reductions (energies, momenta, errors) use `f64`.
pub use ooze_kernels::Real;
