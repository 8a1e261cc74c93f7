//! The time loop: leapfrog (kick-drift-kick) integration of eq. 14 (model.md,
//! "Positions"), with density and elastic strain advanced once per step with the
//! half-step velocity.
//!
//! One step of size dt, from the state (x, u, rho, epsE, R, a) at time t:
//!
//! 1. kick:  u += dt/2 a; a particle on a boundary takes its contact impulse
//! 2. drift: x += dt u, then boundaries
//! 3. sort particles by grid cell, when some particle has moved more than half the
//!    Verlet skin since the last sort (else the neighbour lists of that sort still hold
//!    every pair within the support: see [`verlet_skin`])
//! 4. pass 1 at (x, u): d rho/dt and sym(grad u); then rho += dt d rho/dt,
//!    epsE += dt (sym(grad u) - R), R = plastic rate of epsE, stress tensor
//! 5. pass 2: a = du/dt of eq. 14
//! 6. kick:  u += dt/2 a; boundaries; checks (non-finite state stops the run)
//!
//! This evaluates the neighbour sums once per step and is second order in x and u for
//! position-dependent forces. The time step is chosen before each step from the bounds
//! of model.md at the current maximum speed and acceleration.

use crate::boundary::Boundaries;
use crate::config::{Domain, PressureSolver, SimConfig, UnstableDt, ViscosityForm};
use crate::error::SimError;
use crate::kernel::{CubicSpline, Kernel, KernelKind, WendlandC2};
use crate::neighbors::{Grid, NeighborList};
use crate::particles::{Particles, Scratch, Terms};
use crate::passes::{self, Coefficients, VISC_LAPLACIAN, VISC_MORRIS, VISC_NONE};
use crate::rheology::eta_tangent_max;
use crate::stats::FrameStats;
use crate::tensor::Sym3;
use crate::timestep::{DtLimit, StepBounds};
use crate::walls::Walls;
use crate::Real;
use glam::{DVec3, Vec3A};
use rayon::prelude::*;
use std::collections::BTreeMap;

/// The initial particles: positions (m), velocities (m/s), and optionally elastic
/// strains (empty: zero). Mass is rho0 dx^3 each, the density rho0.
#[derive(Clone, Debug, Default)]
pub struct InitialState {
    pub positions: Vec<DVec3>,
    pub velocities: Vec<DVec3>,
    /// Initial elastic strain epsE per particle; ignored without elasticity.
    pub strain: Vec<Sym3>,
    /// Wall particles (`walls.rs`): positions (m) ...
    pub wall_positions: Vec<DVec3>,
    /// ... and each one's set velocity (m/s; empty: at rest).
    pub wall_velocities: Vec<DVec3>,
}

/// Running statistics of the time step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DtStats {
    pub steps: u64,
    pub min: f64,
    pub max: f64,
    pub sum: f64,
    /// How many steps each bound set.
    pub limited_by: BTreeMap<DtLimit, u64>,
}

impl DtStats {
    fn record(&mut self, dt: f64, limit: DtLimit) {
        if self.steps == 0 {
            self.min = dt;
            self.max = dt;
        }
        self.steps += 1;
        self.min = self.min.min(dt);
        self.max = self.max.max(dt);
        self.sum += dt;
        *self.limited_by.entry(limit).or_insert(0) += 1;
    }
    /// Mean dt (s).
    pub fn mean(&self) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            self.sum / self.steps as f64
        }
    }
    /// The bound that set dt most often.
    pub fn dominant(&self) -> Option<DtLimit> {
        self.limited_by
            .iter()
            .max_by_key(|(_, &n)| n)
            .map(|(&l, _)| l)
    }
}

/// Minimum particles per rayon task of the per-particle loops that cost a few dozen
/// instructions a particle (kick, drift, the step's checks): below twice this, one task
/// runs them with no fork-join. Since the step keeps the pool's other threads awake
/// (`warm.rs`), a join costs about a microsecond, so a paper scene's 2,500 particles
/// run in two tasks: measured 0.95-0.96x the step of 4096 (one task) at 2.6k particles on
/// 2 threads, alternated within one process (`examples/steps`); the passes' fills and
/// the constitutive update showed no gain from the same change (1.00-1.02x) and keep theirs.
const CHEAP_MIN_LEN: usize = 1024;

/// The Verlet skin, as a fraction of the kernel support 2h: the neighbour lists hold the
/// pairs within `2h (1 + VERLET_SKIN)` at the last sort, and the particles are sorted and
/// the lists rebuilt only when some particle has moved more than half the skin since:
/// until then every pair within 2h is in the lists, and the pairs beyond it add zero
/// (the kernel vanishes there), so the sums are exact. Larger skins rebuild less often
/// and evaluate more pairs; measured in docs/tradeoff.md ("Fourth round").
const VERLET_SKIN: f64 = 0.05;

/// The Verlet skin of `config` as a fraction of the support: [`VERLET_SKIN`], or 0 (sort
/// and rebuild every step) with DFSPH, whose solves read the grid every step, or a
/// periodic axis, whose cell count the larger cells could take below 3.
pub(crate) fn verlet_skin(config: &SimConfig) -> f64 {
    let periodic = config.domain.periodic.iter().any(|&p| p);
    let dfsph = config.solver.pressure == PressureSolver::DivergenceFree;
    if periodic || dfsph {
        0.0
    } else {
        VERLET_SKIN
    }
}

/// A simulation of one scene.
pub struct Simulation {
    config: SimConfig,
    terms: Terms,
    coef: Coefficients,
    bounds: StepBounds,
    boundaries: Boundaries,
    h: Real,
    spacing: f64,
    p: Particles,
    scratch: Scratch,
    grid: Grid,
    neighbors: NeighborList,
    /// Wall particles, if the scene has any.
    walls: Option<Walls>,
    time: f64,
    step: u64,
    max_speed: f64,
    max_accel: f64,
    /// Largest eta1 eta(T) of the last update (the viscoplastic viscosity present).
    eta_present: f64,
    dt_stats: DtStats,
    /// The divergence-free solver's state, with `solver.pressure = "divergence_free"`.
    dfsph: Option<dfsph::Dfsph>,
    /// The Verlet skin (m; 0: sort every step), [`verlet_skin`] times the support.
    skin: Real,
    /// The next step sorts whatever the particles' motion (a restored state without the
    /// positions of its last sort).
    sort_due: bool,
    /// The next pass 1 builds the lists (a restored state: the grid holds the positions
    /// of the last sort, but not its lists).
    lists_due: bool,
    /// Sorts (neighbour-list builds) since the simulation was built or restored.
    sorts: u64,
}

/// The time-step bounds of model.md for `config` (DFSPH: every bound but the sound
/// speed's).
fn step_bounds(config: &SimConfig, terms: Terms, divergence_free: bool) -> StepBounds {
    let m = &config.material;
    let t = &config.time;
    StepBounds {
        h: config.particles.h(),
        cfl: t.cfl,
        c: if divergence_free { 0.0 } else { m.sound_speed },
        rho0: m.rho0,
        nu: m.nu,
        mu: m.mu,
        k: m.k,
        plastic: terms.plastic,
        eta_sup: (m.power_index <= 1.0)
            .then(|| eta_tangent_max(m.jump_number, m.power_index) * m.eta1),
        n: m.power_index,
        cap: t.dt_max.unwrap_or(f64::INFINITY),
    }
}

/// The passes' constants: the material and gravity in the hot path's precision.
fn coefficients(config: &SimConfig) -> Coefficients {
    let m = &config.material;
    let g = config.domain.gravity;
    Coefficients {
        rho0: m.rho0 as Real,
        c2: (m.sound_speed * m.sound_speed) as Real,
        nu: m.nu as Real,
        mu: m.mu as Real,
        k: m.k as Real,
        yield_strain: m.yield_strain as Real,
        j: m.jump_number as Real,
        n: m.power_index as Real,
        eta1: m.eta1 as Real,
        rate1: m.rate1 as Real,
        gravity: Vec3A::new(g[0] as Real, g[1] as Real, g[2] as Real),
    }
}

/// The floor, face planes and periodic axes of `d`.
fn boundaries(d: &Domain) -> Boundaries {
    Boundaries {
        floor: d.floor,
        face_planes: d.face_planes,
        min: DVec3::from(d.min).as_vec3().into(),
        max: DVec3::from(d.max).as_vec3().into(),
        friction: d.friction as Real,
        periodic: d.periodic,
    }
}

/// The particle arrays, fluid particles first and then the wall particles, each at rest
/// density with mass rho0 dx^3, or the first initial position that is not finite, outside
/// the domain or (a fluid particle) below the floor.
fn place_particles(
    config: &SimConfig,
    initial: &InitialState,
    terms: Terms,
    spacing: f64,
) -> Result<Particles, SimError> {
    let (m, d) = (&config.material, &config.domain);
    let (min, max) = (DVec3::from(d.min), DVec3::from(d.max));
    let n = initial.positions.len();
    let n_wall = initial.wall_positions.len();
    let mut p = Particles::with_terms(n + n_wall, terms);
    let mass = (m.rho0 * spacing.powi(3)) as Real;
    for i in 0..n + n_wall {
        let wall = i >= n;
        let x = if wall {
            initial.wall_positions[i - n]
        } else {
            initial.positions[i]
        };
        let problem = if !x.is_finite() {
            Some("not finite")
        } else if !(x.cmpge(min).all() && x.cmple(max).all()) {
            Some("outside the domain")
        } else if d.floor && x.y < 0.0 && !wall {
            Some("below the floor (y < 0)")
        } else {
            None
        };
        if let Some(problem) = problem {
            return Err(SimError::BadInitialParticle {
                kind: if wall { "wall particle" } else { "particle" },
                particle: if wall { i - n } else { i } as u32,
                position: x.to_array(),
                problem,
            });
        }
        p.x[i] = x.as_vec3().into();
        let u = if wall {
            initial.wall_velocities.get(i - n)
        } else {
            initial.velocities.get(i)
        };
        p.u[i] = u.copied().unwrap_or(DVec3::ZERO).as_vec3().into();
        p.mass[i] = mass;
        p.rho[i] = m.rho0 as Real;
        if terms.elastic && !wall {
            p.eps_e[i] = initial.strain.get(i).copied().unwrap_or(Sym3::ZERO);
        }
    }
    Ok(p)
}

/// Runs `$body` with `K` bound to the scene's kernel type.
macro_rules! with_kernel {
    ($kind:expr, $h:expr, |$k:ident: $K:ident| $body:expr) => {
        match $kind {
            KernelKind::CubicSpline => {
                type $K = CubicSpline;
                let $k = CubicSpline::new($h);
                $body
            }
            KernelKind::WendlandC2 => {
                type $K = WendlandC2;
                let $k = WendlandC2::new($h);
                $body
            }
        }
    };
}

/// The divergence-free pressure solver (a child module: it drives the same state).
#[path = "dfsph.rs"]
pub(crate) mod dfsph;

impl Simulation {
    /// Validates `config`, places the initial particles and evaluates the initial
    /// accelerations.
    pub fn new(config: SimConfig, initial: InitialState) -> Result<Simulation, SimError> {
        config.validate()?;
        let n = initial.positions.len();
        if n == 0 {
            return Err(SimError::NoParticles);
        }
        let terms = Terms::of(&config.material);
        let spacing = config.particles.effective_spacing();
        let h = config.particles.h();
        let divergence_free = config.solver.pressure == PressureSolver::DivergenceFree;
        let bounds = step_bounds(&config, terms, divergence_free);
        let coef = coefficients(&config);
        let boundaries = boundaries(&config.domain);
        let n_wall = initial.wall_positions.len();
        let p = place_particles(&config, &initial, terms, spacing)?;
        let skin_ratio = verlet_skin(&config);
        let skin = (skin_ratio * 2.0 * h) as Real;
        let mut grid = Grid::with_periodic(
            boundaries.min,
            boundaries.max,
            2.0 * h as Real + skin,
            n + n_wall,
            config.domain.periodic,
        );
        grid.set_skin(skin);
        let walls = (n_wall > 0).then(|| Walls::new(n as u32, p.u[n..].to_vec()));
        let config_h_ratio = config.particles.smoothing_ratio;
        let dfsph = divergence_free.then(|| dfsph::Dfsph::new(&config, n, n + n_wall));
        let mut sim = Simulation {
            config,
            terms,
            coef,
            bounds,
            boundaries,
            h: h as Real,
            spacing,
            p,
            scratch: Scratch::default(),
            grid,
            neighbors: NeighborList::new(
                n + n_wall,
                NeighborList::slots_for(config_h_ratio, skin_ratio),
            ),
            walls,
            time: 0.0,
            step: 0,
            max_speed: 0.0,
            max_accel: 0.0,
            eta_present: 0.0,
            dt_stats: DtStats::default(),
            dfsph,
            skin,
            sort_due: false,
            lists_due: false,
            sorts: 0,
        };
        sim.sort()?;
        if sim.dfsph.is_some() {
            sim.dfsph_init();
        } else {
            sim.evaluate(0.0, true);
        }
        sim.finish_step(0.0)?;
        if let Some(dt) = sim.config.time.dt {
            sim.check_fixed_dt(dt)?;
        }
        Ok(sim)
    }

    pub fn config(&self) -> &SimConfig {
        &self.config
    }
    pub fn terms(&self) -> Terms {
        self.terms
    }
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Sorts and neighbour-list builds since the simulation was built (or restored): every
    /// step's without a Verlet skin, else those of the steps where some particle had moved
    /// more than half the skin.
    pub fn sorts(&self) -> u64 {
        self.sorts
    }
    pub fn steps(&self) -> u64 {
        self.step
    }
    /// Number of fluid particles (wall particles not counted).
    pub fn len(&self) -> usize {
        self.p.len() - self.wall_len()
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Number of wall particles.
    pub fn wall_len(&self) -> usize {
        self.walls.as_ref().map_or(0, Walls::len)
    }
    /// Smoothing length h (m).
    pub fn h(&self) -> Real {
        self.h
    }
    /// Particle spacing after the resolution knob (m).
    pub fn spacing(&self) -> f64 {
        self.spacing
    }
    pub fn dt_stats(&self) -> &DtStats {
        &self.dt_stats
    }
    /// The particle state, fluid and wall particles, in grid-sorted order (see
    /// `Particles::id`; wall particles have ids from [`Simulation::len`] on).
    pub fn particles(&self) -> &Particles {
        &self.p
    }
    /// The state-independent time-step bounds.
    pub fn bounds(&self) -> &StepBounds {
        &self.bounds
    }
    /// Bytes held by the particle arrays and the grid.
    pub fn memory_bytes(&self) -> usize {
        Particles::bytes_per_particle(self.terms) * self.len()
            + self.grid.bytes()
            + self.neighbors.bytes()
    }

    /// The viscoplastic viscosity the time-step bounds use now.
    pub fn eta_bound(&self) -> f64 {
        let m = &self.config.material;
        self.bounds
            .eta_bound(self.eta_present, (m.jump_number + 1.0) * m.eta1)
    }

    /// The dt the next step would take (ignoring frame landing), and its bound.
    pub fn next_dt(&self) -> (f64, DtLimit) {
        let (stable, limit) = self
            .bounds
            .stable(self.max_speed, self.max_accel, self.eta_bound());
        match (self.config.time.dt, self.config.time.on_unstable_dt) {
            (Some(dt), UnstableDt::Error) => (dt, DtLimit::Fixed),
            (Some(dt), UnstableDt::Adapt) if dt <= stable => (dt, DtLimit::Fixed),
            _ => (stable, limit),
        }
    }

    fn check_fixed_dt(&self, dt: f64) -> Result<(), SimError> {
        let (stable, limit) = self
            .bounds
            .stable(self.max_speed, self.max_accel, self.eta_bound());
        if dt > stable && self.config.time.on_unstable_dt == UnstableDt::Error {
            return Err(SimError::UnstableDt {
                step: self.step,
                time: self.time,
                dt,
                limit: limit.name(),
                bound: stable,
            });
        }
        Ok(())
    }

    /// Advances to exactly `target` (s), the last step shortened to land on it. Calls
    /// `progress` after each step.
    pub fn advance_to(
        &mut self,
        target: f64,
        progress: impl FnMut(&Simulation),
    ) -> Result<(), SimError> {
        self.advance_to_or_stop(target, progress, || false)
            .map(|_| ())
    }

    /// [`Simulation::advance_to`], stopping early at a step boundary when `stop` says so
    /// (asked before each step): Ok(true) when `target` is reached, Ok(false) when stopped
    /// before. The state stopped at is a whole step's, as a checkpoint needs: advancing it
    /// later to `target` takes the same steps as an uninterrupted advance (each step
    /// depends only on the state and `target`).
    pub fn advance_to_or_stop(
        &mut self,
        target: f64,
        mut progress: impl FnMut(&Simulation),
        stop: impl Fn() -> bool,
    ) -> Result<bool, SimError> {
        while self.time < target {
            if stop() {
                return Ok(false);
            }
            let (mut dt, mut limit) = self.next_dt();
            if self.config.time.dt.is_some() && limit == DtLimit::Fixed {
                self.check_fixed_dt(dt)?;
            }
            let remaining = target - self.time;
            if dt >= remaining {
                dt = remaining;
                limit = DtLimit::Frame;
            } else if dt > 0.5 * remaining {
                // Two near-equal steps rather than a long one and a sliver.
                dt = 0.5 * remaining;
                limit = DtLimit::Frame;
            }
            self.step_by(dt)?;
            self.dt_stats.record(dt, limit);
            if limit == DtLimit::Frame && dt == remaining {
                self.time = target;
            }
            progress(self);
        }
        Ok(true)
    }

    /// One step of size `dt` (s): leapfrog, or DFSPH's (`dfsph.rs`).
    pub fn step_by(&mut self, dt: f64) -> Result<(), SimError> {
        let _warm = crate::warm::KeepWarm::start();
        if self.dfsph.is_some() {
            return self.step_divergence_free(dt);
        }
        let dtr = dt as Real;
        let half = 0.5 * dtr;
        let b = self.boundaries;
        // 1-2. kick and drift; and whether some particle is now further than half the
        // skin from where the last sort saw it (or outside the grid, or not finite).
        let (walls, grid) = (self.walls.as_ref(), &self.grid);
        let reach2 = 0.25 * self.skin * self.skin;
        let moved = self
            .p
            .x
            .par_iter_mut()
            .zip(self.p.u.par_iter_mut())
            .zip(self.p.a.par_iter())
            .zip(self.p.id.par_iter())
            .enumerate()
            .with_min_len(CHEAP_MIN_LEN)
            .map(|(k, (((x, u), &a), &id))| {
                match walls {
                    Some(w) if w.is_wall(id) => {
                        *u = w.velocity_of(id);
                        *x += *u * dtr;
                        b.wrap(x);
                    }
                    _ => {
                        *u += a * half;
                        // A particle in contact takes the boundary's impulse (no velocity
                        // into it, Coulomb friction) before it drifts: otherwise a particle
                        // that friction holds would still creep a_t dt^2 / 2 per step.
                        b.apply(x, u);
                        *x += *u * dtr;
                        b.apply(x, u);
                    }
                }
                reach2 > 0.0
                    && !((*x - grid.reference(k)).length_squared() <= reach2 && grid.contains(*x))
            })
            .reduce(|| false, |a, b| a || b);
        self.step += 1;
        // 3. sort, when the lists of the last one may miss a pair.
        let sort = moved || self.skin == 0.0 || self.sort_due;
        if sort {
            self.sort()?;
            self.sort_due = false;
        }
        // 4-5. passes.
        self.evaluate(dtr, sort || self.lists_due);
        self.lists_due = false;
        // 6. kick.
        let walls = self.walls.as_ref();
        self.p
            .u
            .par_iter_mut()
            .zip(self.p.x.par_iter_mut())
            .zip(self.p.a.par_iter())
            .zip(self.p.id.par_iter())
            .with_min_len(CHEAP_MIN_LEN)
            .for_each(|(((u, x), &a), &id)| {
                if walls.is_none_or(|w| !w.is_wall(id)) {
                    *u += a * half;
                    b.apply(x, u);
                }
            });
        self.time += dt;
        self.finish_step(dt)
    }

    fn sort(&mut self) -> Result<(), SimError> {
        self.sorts += 1;
        if let Err(out) = self.grid.sort(&self.p.x) {
            let particle = self.p.id[out.index];
            let position = out.position.to_array();
            if !out.position.is_finite() {
                return Err(SimError::NonFinite {
                    step: self.step,
                    time: self.time,
                    particle,
                    quantity: "position",
                    value: format!("{position:?}"),
                });
            }
            let d = &self.config.domain;
            return Err(SimError::LeftDomain {
                step: self.step,
                time: self.time,
                particle,
                position,
                min: d.min,
                max: d.max,
            });
        }
        let n = self.p.len();
        let perm = self.grid.permutation(n);
        self.p.permute(perm, &mut self.scratch);
        self.grid.store_positions(&self.p.x);
        if let Some(w) = &mut self.walls {
            w.refresh(&self.p.id);
        }
        Ok(())
    }

    /// Pass 1, the constitutive update with step `dt`, pass 2; pass 1 builds the
    /// neighbour lists when `build` (else reads those of the last build).
    fn evaluate(&mut self, dt: Real, build: bool) {
        self.eta_present = self.evaluate_passes(dt, build) as f64;
    }

    /// Runs the passes; returns the largest eta1 eta(T) of the update (0 without plasticity).
    fn evaluate_passes(&mut self, dt: Real, build: bool) -> Real {
        let (p, grid, list, c, terms, walls) = (
            &mut self.p,
            &self.grid,
            &mut self.neighbors,
            &self.coef,
            self.terms,
            self.walls.as_ref(),
        );
        let visc = match (terms.viscous, self.config.material.viscosity_form) {
            (false, _) => VISC_NONE,
            (true, ViscosityForm::Morris) => VISC_MORRIS,
            (true, ViscosityForm::Laplacian) => VISC_LAPLACIAN,
        };
        let periodic = grid.is_periodic();
        let lists = (build, 2.0 * self.h + self.skin);
        with_kernel!(self.config.particles.kernel, self.h, |k: K| {
            if periodic {
                evaluate_with::<K, true>(p, grid, list, k, c, terms, visc, walls, dt, lists)
            } else {
                evaluate_with::<K, false>(p, grid, list, k, c, terms, visc, walls, dt, lists)
            }
        })
    }

    /// Maximum speed and acceleration for the next dt; stops on non-finite state.
    fn finish_step(&mut self, _dt: f64) -> Result<(), SimError> {
        let p = &self.p;
        let (speed2, accel2, bad) =
            p.u.par_iter()
                .zip(p.a.par_iter())
                .zip(p.rho.par_iter())
                .with_min_len(CHEAP_MIN_LEN)
                .map(|((u, a), &rho)| {
                    let ok = u.is_finite() && a.is_finite() && rho.is_finite() && rho > 0.0;
                    (u.length_squared(), a.length_squared(), !ok)
                })
                .reduce(
                    || (0.0, 0.0, false),
                    |x, y| (x.0.max(y.0), x.1.max(y.1), x.2 || y.2),
                );
        let strain_bad = self.terms.elastic
            && !p
                .eps_e
                .par_iter()
                .with_min_len(CHEAP_MIN_LEN)
                .all(|e| e.is_finite());
        if bad || strain_bad || !speed2.is_finite() || !accel2.is_finite() {
            return Err(self.find_bad_particle());
        }
        self.max_speed = (speed2 as f64).sqrt();
        self.max_accel = (accel2 as f64).sqrt();
        Ok(())
    }

    /// The first bad quantity, in the order of the state (position, velocity, density,
    /// elastic strain, then the derived acceleration), at the lowest particle id with it:
    /// a NaN spreads to the neighbours' accelerations within one evaluation, so this order
    /// names where it started.
    fn find_bad_particle(&self) -> SimError {
        let p = &self.p;
        let (step, time) = (self.step, self.time);
        let lowest =
            |bad: &dyn Fn(usize) -> bool| (0..p.len()).filter(|&i| bad(i)).min_by_key(|&i| p.id[i]);
        let non_finite = |i: usize, quantity: &'static str, value: String| SimError::NonFinite {
            step,
            time,
            particle: p.id[i],
            quantity,
            value,
        };
        if let Some(i) = lowest(&|i| !p.x[i].is_finite()) {
            return non_finite(i, "position", format!("{:?}", p.x[i].to_array()));
        }
        if let Some(i) = lowest(&|i| !p.u[i].is_finite()) {
            return non_finite(i, "velocity", format!("{:?}", p.u[i].to_array()));
        }
        if let Some(i) = lowest(&|i| !p.rho[i].is_finite()) {
            return non_finite(i, "density", p.rho[i].to_string());
        }
        if let Some(i) = lowest(&|i| p.rho[i] <= 0.0) {
            return SimError::NonPositiveDensity {
                step,
                time,
                particle: p.id[i],
                value: p.rho[i],
            };
        }
        if self.terms.elastic {
            if let Some(i) = lowest(&|i| !p.eps_e[i].is_finite()) {
                return non_finite(i, "elastic strain", format!("{:?}", p.eps_e[i]));
            }
        }
        match lowest(&|i| !p.a[i].is_finite()) {
            Some(i) => non_finite(i, "acceleration", format!("{:?}", p.a[i].to_array())),
            None => SimError::NonFinite {
                step,
                time,
                particle: 0,
                quantity: "state",
                value: "unknown".into(),
            },
        }
    }

    /// Energies and extents of the current state, in f64, summed in id-independent but
    /// thread-independent (sequential) order.
    pub fn stats(&self) -> FrameStats {
        FrameStats::compute(
            &self.p,
            self.len() as u32,
            self.coef.rho0 as f64,
            self.config.domain.gravity,
            self.terms.elastic,
        )
    }

    /// Mean number of neighbours within the support (including the particle itself).
    pub fn mean_neighbors(&self) -> f64 {
        let s2 = (2.0 * self.h) * (2.0 * self.h);
        let x = &self.p.x;
        let total: usize = (0..x.len())
            .into_par_iter()
            .map(|i| {
                let mut n = 0;
                if self.grid.is_periodic() {
                    self.grid
                        .for_each_neighbor::<true>(x, x[i], s2 as Real, |_, _, _| n += 1);
                } else {
                    self.grid
                        .for_each_neighbor::<false>(x, x[i], s2 as Real, |_, _, _| n += 1);
                }
                n
            })
            .sum();
        total as f64 / x.len().max(1) as f64
    }

    /// Copies the fluid particles' state into id order: positions, velocities, densities,
    /// masses, the Frobenius norm of epsE (0 without elasticity), the pressure and the
    /// Frobenius norm of the plastic rate R (0 without plasticity). Wall particles are
    /// not part of it.
    pub fn snapshot(&self) -> Snapshot {
        let n = self.len();
        let mut s = Snapshot {
            time: self.time,
            positions: vec![[0.0; 3]; n],
            velocities: vec![[0.0; 3]; n],
            densities: vec![0.0; n],
            masses: vec![0.0; n],
            strain: vec![0.0; n],
            pressure: vec![0.0; n],
            plastic_rate: vec![0.0; n],
        };
        for i in 0..self.p.len() {
            let id = self.p.id[i] as usize;
            if id >= n {
                continue;
            }
            s.positions[id] = self.p.x[i].to_array();
            s.velocities[id] = self.p.u[i].to_array();
            s.densities[id] = self.p.rho[i];
            s.masses[id] = self.p.mass[i];
            if self.terms.elastic {
                s.strain[id] = self.p.eps_e[i].norm();
            }
            // The equation of state of both update passes (model.md).
            s.pressure[id] = self.coef.c2 * (self.p.rho[i] - self.coef.rho0);
            if self.terms.plastic {
                s.plastic_rate[id] = self.p.plastic_rate[i].norm();
            }
        }
        s
    }
}

/// Pass 1, the update, pass 2, for one kernel and periodicity (const generics, so each
/// combination of terms compiles to its own loops).
#[allow(clippy::too_many_arguments)]
fn evaluate_with<K: Kernel, const P: bool>(
    p: &mut Particles,
    grid: &Grid,
    list: &mut NeighborList,
    k: K,
    c: &Coefficients,
    terms: Terms,
    visc: u8,
    walls: Option<&Walls>,
    dt: Real,
    lists: (bool, Real),
) -> Real {
    let mut eta = 0.0;
    if terms.elastic {
        passes::rates::<K, true, P>(p, grid, list, k, lists);
        if let Some(w) = walls {
            w.clear_rates(p);
        }
        eta = if terms.plastic {
            passes::update_elastic::<true>(p, c, dt)
        } else {
            passes::update_elastic::<false>(p, c, dt)
        };
        if let Some(w) = walls {
            w.extrapolate::<K, P>(p, grid, k, c);
        }
        match visc {
            VISC_MORRIS => passes::momentum::<K, true, VISC_MORRIS, P>(p, grid, list, k, c),
            VISC_LAPLACIAN => passes::momentum::<K, true, VISC_LAPLACIAN, P>(p, grid, list, k, c),
            _ => passes::momentum::<K, true, VISC_NONE, P>(p, grid, list, k, c),
        }
    } else {
        passes::rates::<K, false, P>(p, grid, list, k, lists);
        if let Some(w) = walls {
            w.clear_rates(p);
        }
        passes::update_fluid(p, c, dt);
        if let Some(w) = walls {
            w.extrapolate::<K, P>(p, grid, k, c);
        }
        match visc {
            VISC_MORRIS => passes::momentum::<K, false, VISC_MORRIS, P>(p, grid, list, k, c),
            VISC_LAPLACIAN => passes::momentum::<K, false, VISC_LAPLACIAN, P>(p, grid, list, k, c),
            _ => passes::momentum::<K, false, VISC_NONE, P>(p, grid, list, k, c),
        }
    }
    if let Some(w) = walls {
        w.clear_accelerations(p);
    }
    eta
}

/// The state in original particle order, for output.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Snapshot {
    pub time: f64,
    pub positions: Vec<[f32; 3]>,
    pub velocities: Vec<[f32; 3]>,
    pub densities: Vec<f32>,
    pub masses: Vec<f32>,
    pub strain: Vec<f32>,
    /// Pressure p = c^2 (rho - rho0) (Pa).
    pub pressure: Vec<f32>,
    /// Frobenius norm of the plastic rate R (1/s); 0 without plasticity.
    pub plastic_rate: Vec<f32>,
}

/// The whole state out and back in (issue 15: checkpoint and resume).
pub(crate) mod checkpoint;
