//! The simulator's errors. Each names the step, the simulated time, the particle (its
//! original index) and the quantity, so a failed run says where it broke.

use crate::config::ConfigError;

#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(
        "step {step} (t = {time:.6} s): particle {particle} has a non-finite {quantity} ({value})"
    )]
    NonFinite {
        step: u64,
        time: f64,
        particle: u32,
        quantity: &'static str,
        value: String,
    },
    #[error("step {step} (t = {time:.6} s): particle {particle} has density {value} <= 0")]
    NonPositiveDensity {
        step: u64,
        time: f64,
        particle: u32,
        value: f32,
    },
    /// A wall particle has an id from the fluid's count on (it moves at its wall's velocity).
    #[error("step {step} (t = {time:.6} s): particle {particle} left the domain at position {position:?} (domain {min:?} to {max:?})")]
    LeftDomain {
        step: u64,
        time: f64,
        particle: u32,
        position: [f32; 3],
        min: [f64; 3],
        max: [f64; 3],
    },
    /// `kind` is "particle" or "wall particle"; `particle` indexes the fluid's initial
    /// particles or the wall particles.
    #[error("initial {kind} {particle} at {position:?} is {problem}")]
    BadInitialParticle {
        kind: &'static str,
        particle: u32,
        position: [f64; 3],
        problem: &'static str,
    },
    #[error("step {step} (t = {time:.6} s): time.dt = {dt} s exceeds the {limit} stability limit {bound:.3e} s (set time.on_unstable_dt = \"adapt\" to let the adaptive step take over)")]
    UnstableDt {
        step: u64,
        time: f64,
        dt: f64,
        limit: &'static str,
        bound: f64,
    },
    /// A DFSPH pressure solve whose error grew instead of shrinking (`crate::simulation::dfsph`):
    /// `particle` is the one with the largest residual, `quantity` what it is.
    #[error("step {step} (t = {time:.6} s): the {solve} solve diverged: particle {particle} has {quantity} {value:.3e} (mean error grew from {start:.3e} to {reached:.3e})")]
    SolverDiverged {
        step: u64,
        time: f64,
        solve: &'static str,
        particle: u32,
        quantity: &'static str,
        value: f64,
        start: f64,
        reached: f64,
    },
    #[error("the scene has no particles")]
    NoParticles,
}
