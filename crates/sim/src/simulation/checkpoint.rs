//! Checkpoints: the whole state of a simulation between two steps, out and back in, so a
//! run continued from one takes exactly the steps the uninterrupted run takes (issue 15).
//!
//! The state is everything a step reads that an earlier step wrote: the particle arrays in
//! their grid-sorted order (the order sets the summation order, hence the rounding), the
//! acceleration of the last evaluation (the next kick's), the plastic rate, the step and
//! time, the maximum speed and acceleration and the viscoplastic viscosity the next dt
//! depends on, and the dt statistics. The rates and stresses a pass recomputes before it
//! reads them are carried too (the arrays are copied whole; it costs disk, not care). The
//! file format is ooze-io's (`crates/io/src/checkpoint.rs`); this module is physics only.

use super::dfsph::SolverState;
use super::{DtStats, InitialState, Simulation};
use crate::config::SimConfig;
use crate::error::SimError;
use crate::particles::Particles;

/// The state of a [`Simulation`] between two steps.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct State {
    /// Simulated time (s).
    pub time: f64,
    /// Steps taken.
    pub step: u64,
    /// Largest speed (m/s) and acceleration (m/s^2) of the last step, for the next dt.
    pub max_speed: f64,
    pub max_accel: f64,
    /// Largest eta1 eta(T) of the last update (Pa s), for the next dt.
    pub eta_present: f64,
    pub dt_stats: DtStats,
    /// Every particle array, fluid and wall particles, in grid-sorted order.
    pub particles: Particles,
    /// DFSPH's statistics (iterations, errors, warnings) so far; None with the weakly
    /// compressible solver, or from a checkpoint written before they were kept.
    pub solver: Option<SolverState>,
    /// The positions at the last sort, in the same order (the reference of the Verlet
    /// skin: the next sort, and the neighbour lists until then, depend on them); empty
    /// where every step sorts, or from a checkpoint written before they were kept (the
    /// restored run then sorts at its first step).
    pub reference: Vec<glam::Vec3A>,
}

/// Why a state does not fit a simulation.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("the checkpoint does not fit this scene: {0}")]
pub struct StateMismatch(pub String);

impl Simulation {
    /// A copy of the whole state (see the module doc).
    pub fn state(&self) -> State {
        State {
            time: self.time,
            step: self.step,
            max_speed: self.max_speed,
            max_accel: self.max_accel,
            eta_present: self.eta_present,
            dt_stats: self.dt_stats.clone(),
            particles: self.p.clone(),
            solver: self.solver_state(),
            reference: if self.skin > 0.0 {
                (0..self.p.len()).map(|i| self.grid.reference(i)).collect()
            } else {
                Vec::new()
            },
        }
    }

    /// The simulation of `config` and `initial` (as [`Simulation::new`] builds it), then
    /// put into `state`: the steps that follow are the steps the simulation that wrote
    /// `state` would have taken. The particle counts and the stored arrays (which terms
    /// are on) must match the scene's.
    pub fn restore(
        config: SimConfig,
        initial: InitialState,
        state: State,
    ) -> Result<Simulation, RestoreError> {
        let mut sim = Simulation::new(config, initial)?;
        let (want, got) = (&sim.p, &state.particles);
        let n = want.len();
        let lens = |p: &Particles| {
            [
                p.id.len(),
                p.x.len(),
                p.u.len(),
                p.a.len(),
                p.mass.len(),
                p.rho.len(),
                p.drho.len(),
                p.p_over_rho2.len(),
                p.eps_e.len(),
                p.strain_rate.len(),
                p.plastic_rate.len(),
                p.stress_over_rho2.len(),
            ]
        };
        if lens(want) != lens(got) {
            return Err(RestoreError::Mismatch(StateMismatch(format!(
                "the scene has {n} particles (arrays {:?}), the checkpoint {} (arrays {:?})",
                lens(want),
                got.len(),
                lens(got)
            ))));
        }
        let mut seen = vec![false; n];
        for &id in &got.id {
            if (id as usize) >= n || std::mem::replace(&mut seen[id as usize], true) {
                return Err(RestoreError::Mismatch(StateMismatch(format!(
                    "particle id {id} is out of range or repeated"
                ))));
            }
        }
        sim.time = state.time;
        sim.step = state.step;
        sim.max_speed = state.max_speed;
        sim.max_accel = state.max_accel;
        sim.eta_present = state.eta_present;
        sim.dt_stats = state.dt_stats;
        sim.p = state.particles;
        if let Some(w) = &mut sim.walls {
            w.refresh(&sim.p.id);
        }
        sim.restore_reference(&state.reference);
        if sim.dfsph.is_some() {
            // DFSPH's step starts from the grid, alpha and neighbours of the current
            // positions (the state is sorted, so the sort keeps its order).
            sim.dfsph_restore()?;
            if let Some(solver) = state.solver {
                sim.set_solver_state(solver);
            }
        }
        Ok(sim)
    }
}

impl Simulation {
    /// After [`Simulation::restore`]: the grid of the positions of the state's last sort,
    /// whose lists the next pass 1 rebuilds, so that the run sorts and reads lists as the
    /// run that wrote the state would; without them (or if they are not in sorted order)
    /// the next step sorts.
    fn restore_reference(&mut self, reference: &[glam::Vec3A]) {
        if self.skin == 0.0 {
            return;
        }
        let n = self.p.len();
        let identity = reference.len() == n
            && self.grid.sort(reference).is_ok()
            && self
                .grid
                .permutation(n)
                .iter()
                .enumerate()
                .all(|(k, &p)| p as usize == k);
        if identity {
            self.grid.store_positions(reference);
            self.lists_due = true;
        } else {
            self.sort_due = true;
        }
    }
}

/// Why [`Simulation::restore`] failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RestoreError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Mismatch(#[from] StateMismatch),
}
