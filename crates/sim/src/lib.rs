//! ooze-sim: the unified particle model of Sun & Han (2010) for non-Newtonian fluids.
//!
//! The physics follows `shared/docs/model.md`, which restates the paper and fixes its
//! typos; each module cites the paper's equation numbers and model.md's decisions.

pub mod kernel;

/// The scalar type of the hot path. Reductions (energies, momenta, errors) use `f64`.
pub type Real = f32;
