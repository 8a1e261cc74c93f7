//! ooze-kernels: the scalar type of the hot paths ([`Real`]) and the SPH smoothing kernels
//! ([`Kernel`], [`CubicSpline`], [`WendlandC2`], [`KernelKind`]; model.md, "Kernel").
//!
//! A leaf crate, so that the simulator (`ooze-sim`, which re-exports it as
//! `ooze_sim::kernel` and `ooze_sim::Real`) and the mesher (`ooze-mesh`) use one
//! implementation, tested here once.

mod kernel;

pub use kernel::{CubicSpline, Kernel, KernelKind, KernelLanes, WendlandC2};

/// The scalar type of the hot path. Reductions (energies, momenta, errors) use `f64`.
pub type Real = f32;
