//! Divergence-free SPH (DFSPH): the pressure solver of Bender & Koschier, "Divergence-free
//! smoothed particle hydrodynamics" (SCA 2015) and "Divergence-Free SPH for Incompressible
//! and Viscous Fluids" (IEEE TVCG 23(3), 2017), beside the paper's weakly compressible
//! equation of state (`solver.pressure = "divergence_free"`; docs/model.md, "Divergence-free
//! solver", states what it is and how far it works).
//!
//! The density is the summation `rho_i = sum_j m_j W_ij` plus the boundaries' share, and
//! the pressure is what keeps it at rho0: no equation of state, so no sound speed in dt.
//! One step of size dt from (x, u) with u divergence-free:
//!
//! 1. Non-pressure accelerations a at (x, u): gravity, viscosity, and the elastic and
//!    viscoplastic stresses of eq. 14, through the weakly compressible path's own passes
//!    with c = 0 (the strain update from grad u of the current velocity is the same code).
//! 2. v* = u + dt a.
//! 3. Constant-density solve at x: relaxed Jacobi iterations on the pressure-like kappa
//!    (m^2/s^2, p = kappa rho) until the mean |rho*_i - rho_i(0)| / rho0 of the predicted
//!    density rho* = rho + dt D rho/Dt(v*) against each particle's initial summation
//!    density is below `solver.density_tolerance`.
//! 4. x += dt v* (the floor and box faces clamp as in the other path); new neighbours,
//!    rho and the stiffness factor alpha.
//! 5. Divergence-free solve: the same iteration on D rho/Dt(v*), kappa of either sign,
//!    until the mean dt |D rho/Dt|/rho0 is below `solver.divergence_tolerance`; u = v*.
//!
//! Both solves read the neighbours and kernel gradients that step 4 stored once per step
//! ([`Neighbours`], CSR): the divergence solve of this step and the density solve of the
//! next are at the same positions.
//!
//! **Why symplectic Euler and not leapfrog.** Both solves correct the velocity that the
//! positions then advance with: the density solve makes the *drift velocity* v* such that
//! the density after x += dt v* is rho0 (to first order), and the divergence solve makes
//! the velocity carried into the next step divergence-free. Leapfrog drifts with
//! u + dt/2 a(x_n) and then kicks again with a(x_{n+1}); a pressure in that second kick
//! would change the velocity after the density was enforced and undo both conditions
//! (and the solves would have to predict a velocity that depends on the pressure of a
//! position not yet known). DFSPH's derivation assumes the drift uses the corrected
//! velocity, which is symplectic Euler; the weakly compressible path keeps leapfrog.
//!
//! **Departures, with reasons.**
//! - **The elastic strain takes only the deviator of sym(grad u)** (the incompressible
//!   limit of eq. 7: tr D = -(D rho/Dt)/rho = 0; the pressure carries the volume). With
//!   the full rate the trace of epsE was integrated from a velocity whose expansion no
//!   solve corrects (and from the Bonet-Lok gradient, whose trace is not the solves'
//!   divergence), so it ratcheted up: in sphere_drop_b the mean |epsE| grew from 0.27 at
//!   1 s to 2.4 at 2.2 s, its isotropic tension was held against the solves' pressure,
//!   and the sphere gained energy until a particle left the domain at 1.86-2.23 s.
//! - **Signed, relaxed Jacobi iterations**, kappa += omega (residual) alpha / dt^2 with
//!   omega = [`OMEGA`] = 0.25 (the papers add the clamped residual, omega = 1). Both
//!   solves' kappa take either sign, so an expanding region is held together as a
//!   compressing one is pushed apart; with the papers' clamp only compression was
//!   corrected, and the sphere (whose elastic strain no longer resists a volume change)
//!   dilated by ratchet, its interior summation density down to 0.63 rho0 at 2 s, and
//!   spread over the floor. omega must stay below 0.41 (see [`OMEGA`]); 0.5 diverged.
//! - **Each particle's rest density is its own initial summation density** (the density
//!   solve's residual is rho*_i - rho_i(t = 0), not rho*_i - rho0), and the density solve
//!   is signed everywhere, free surfaces included. This is the summation-density form of
//!   what the paper's continuity density does (each particle keeps the volume it starts
//!   with; the EOS pressure is signed): the kernel's truncation at a free surface and the
//!   lattice's own deficit (a cubic lattice at h = 1.3 dx sums to 0.9973 rho0) are not
//!   read as an expansion. Measured: against rho0 with kappa >= 0 at the surface the
//!   sphere_drop_b body dilated (mean summation-density deficit 0.10 at 0 s, 0.19 at 4 s)
//!   and stood 1.542 m high at 4 s (+6.2% over the weakly compressible 1.452 m); with the
//!   own rest density the deficit stays 0.100 and the final height is 1.472 m (+1.4%). A
//!   lattice-wide rest density (the interior median) with kappa >= 0 only at particles
//!   whose support a free surface cuts gave 1.528 m. On the previous main sphere_drop_a
//!   stopped at 3.07 s with this rule (the divergence solve diverging at one particle);
//!   on this one all five paper scenes run to their end (docs/model.md, "Status").
//! - **A fluid that fills its container** (no particle starts below 0.9 rho0, i.e. no
//!   free surface) has the mean of its density residual dropped ([`Sweep::closed`]): with
//!   walls that mirror a pressure, a uniform kappa exerts no force, and a sheared lattice's
//!   summation density drifts at a fixed volume (Couette channel: 0.57% / 0.06% L2 at
//!   0.1 / 0.3 s with it; without it the uniform pressure grew until the channel was 50%
//!   off at 0.3 s).
//! - No warm start: each solve starts from zero pressure. Measured on the hydrostatic
//!   column (own rest density, wall extrapolation): with last step's kappa + kappa_v as
//!   the density solve's start the column swung (kinetic energy 0.66 of its peak after
//!   4 s at tolerance 1e-3); on the previous branch, with last step's kappa, 0.78 at 1e-3
//!   and 0.28 at 1e-4.
//! - The planes (floor, box faces) add the density of a half-space of rest density behind
//!   them, rho0 V(d), V(d) = the integral of W over the half-space at distance d,
//!   tabulated once per kernel; d is measured from half a spacing behind the plane, where
//!   the material of a lattice resting on the plane ends. In the solves a plane mirrors
//!   the particle's kappa (Akinci's single term).
//! - Wall particles are boundary samples of the fluid's mass rho0 dx^3, moving at their set
//!   velocity in D rho/Dt; they take part in alpha's first sum (they do not move, so not in
//!   the second). Akinci's volume Psi_b = rho0 / sum_k W_bk is meant for a single layer;
//!   this project's walls are at least 2h thick on the fluid's lattice, where it gives the
//!   surface layer about 1.7 times the mass, while rho0 dx^3 makes a wall the fluid's own
//!   lattice. A wall sample's kappa is the fluid's pressure extrapolated to it (Adami,
//!   Hu & Adams 2012, eq. 27, the [`WallRows`] of each step), and it enters the
//!   correction as a fluid neighbour's does, (kappa_i / rho_i + kappa_b / rho_b):
//!   p_b = (sum_f p_f W_bf + rho_f (g . n_b)(n_b . sum_f (x_b - x_f) W_bf)) / sum_f W_bf,
//!   with **only the wall-normal part of the hydrostatic term** (n_b the sample's unit
//!   normal into the fluid from the initial state, [`wall_normals`]; the full vector
//!   where a sample had no fluid neighbour then). The normal momentum balance at a wall
//!   sets dp/dn = rho g . n; along a wall the pressure is the fluid's own (in a channel
//!   driven along its walls the body force is held by viscosity, not pressure). Measured:
//!   the channels come out the same with the full term and with the normal part (the
//!   lattice's tangential moment averages out); the column's layer means are -0.70% to
//!   +0.85% with the normal part at tolerance 1e-4 (-1.2% to +1.1% with the full term on
//!   the previous branch). Akinci's mirror instead (kappa_b = kappa_i, one term) holds
//!   the column with a pressure that has no hydrostatic gradient at the wall: layer means
//!   2-107% off and the lattice lost; half the extrapolated kappa: 1-29%. What is left is
//!   a pressure mode that alternates between lattice planes (it exerts no force inside the
//!   fluid, so the solves do not see it). The viscous term sees the no-slip mirror
//!   velocity of [`crate::walls`], as in the other path.
//! - The pressure the step applied is the sum of both solves' kappa, so
//!   [`Simulation::pressures`] reports p = (kappa + kappa_v) rho.
//!
//! Every solve's iterations and the error it reached are recorded per frame
//! ([`SolverFrame`]); a solve that stops at `solver.max_iterations` is a
//! [`SolverWarning`]; one whose error grows tenfold, or a non-finite pressure, stops the
//! run with the step, the particle and the quantity.

use super::*;
use crate::config::Solver;
use crate::kernel::Kernel;
use crate::neighbors::apply_permutation;
use crate::passes::update_elastic;
use serde::{Deserialize, Serialize};

/// Minimum work per rayon task.
const MIN_LEN: usize = 256;
/// Per-particle errors are summed in chunks of this size, then in order: the same sum for
/// any thread count.
const SUM_CHUNK: usize = 4096;
/// A solve whose mean error exceeds this many times its starting error (or the
/// tolerance, if larger) has diverged.
const DIVERGED: f64 = 10.0;
/// Relaxation of the signed Jacobi iterations at h = 1.3 dx: the solves' matrix has the
/// diagonal 1 / alpha, and its largest eigenvalue is 4.9 times that on a cubic lattice at
/// h = 1.3 dx (computed over the Brillouin zone for the cubic spline: the short modes,
/// for which every neighbour's push adds to the particle's own), so Jacobi converges only
/// for omega < 2 / 4.9 = 0.41. Measured: 0.5 diverged at the sphere drop's impact. The
/// ratio grows with the neighbourhood: 2.8, 4.9, 9.0, 17.6 at h = 1.0, 1.3, 1.6, 2.0 dx,
/// so [`omega`] scales this as (1.3 dx / h)^3 above 1.3 dx (omega x ratio 1.7 at 1.6 and
/// 2.0 dx; at 2.0 dx 0.35 diverged in the stability matrix's sphere drop). The lattice's
/// 4.9 is not the worst case: an irregular sample packs some particles closer, and on the
/// conforming sample (`particles.sampling = "conforming"`, the spheres' default) 0.35
/// (omega x ratio 1.7 on the lattice) diverged in sphere_drop_a as the spread body settled
/// (step 496, t = 1.38 s: the density solve at 100 iterations, then the divergence solve
/// growing tenfold). 0.25 (1.2 on the lattice) runs every paper scene to its end from
/// either sample, for 15% more density iterations on sphere_drop_a (3,998 against 3,482).
const OMEGA: Real = 0.25;

/// The relaxation for the smoothing ratio h / dx (see [`OMEGA`]).
fn omega(smoothing_ratio: f64) -> Real {
    OMEGA * (1.3 / smoothing_ratio).powi(3).min(1.0) as Real
}
/// Entries of the half-space table.
const TABLE: usize = 256;

/// The solves of the steps since the last [`Simulation::take_solver_frame`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SolverFrame {
    pub steps: u64,
    /// Iterations of the constant-density solves, summed over the steps, and the most in one.
    pub density_iterations: u64,
    pub density_iterations_max: u32,
    /// The same for the divergence-free solves.
    pub divergence_iterations: u64,
    pub divergence_iterations_max: u32,
    /// The largest mean |rho*_i - rho_i(0)| / rho0 a density solve stopped at (rho_i(0) the
    /// particle's rest density, its initial summation density).
    pub density_error: f64,
    /// The largest mean dt |D rho/Dt|/rho0 a divergence solve stopped at.
    pub divergence_error: f64,
    /// Smallest and largest dt of these steps (s).
    pub dt_min: f64,
    pub dt_max: f64,
}

/// A solve that stopped at `solver.max_iterations` above its tolerance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolverWarning {
    pub step: u64,
    pub time: f64,
    /// "density" or "divergence".
    pub solve: String,
    pub iterations: u32,
    pub error: f64,
    pub tolerance: f64,
}

/// The solver's statistics a checkpoint carries, so that a resumed run reports what the
/// uninterrupted one does: this frame's so far, the run's, and the warnings. (The solves
/// start from zero pressure, and alpha and the neighbours are recomputed on restore, so
/// nothing else of the solver's state carries.)
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SolverState {
    pub frame: SolverFrame,
    pub total: SolverFrame,
    pub warnings: Vec<SolverWarning>,
}

/// Why [`SolverState::from_bytes`] refused its input.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("solver statistics: {0}")]
pub struct SolverStateError(pub String);

impl SolverFrame {
    fn put(&self, out: &mut Vec<u8>) {
        for v in [
            self.steps,
            self.density_iterations,
            self.divergence_iterations,
        ] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for v in [self.density_iterations_max, self.divergence_iterations_max] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for v in [
            self.density_error,
            self.divergence_error,
            self.dt_min,
            self.dt_max,
        ] {
            out.extend_from_slice(&v.to_bits().to_le_bytes());
        }
    }

    fn get(r: &mut Bytes) -> Result<SolverFrame, SolverStateError> {
        Ok(SolverFrame {
            steps: r.u64()?,
            density_iterations: r.u64()?,
            divergence_iterations: r.u64()?,
            density_iterations_max: r.u32()?,
            divergence_iterations_max: r.u32()?,
            density_error: r.f64()?,
            divergence_error: r.f64()?,
            dt_min: r.f64()?,
            dt_max: r.f64()?,
        })
    }
}

/// A little-endian reader over a byte slice.
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N], SolverStateError> {
        if self.0.len() < N {
            return Err(SolverStateError(format!(
                "{} bytes left, {N} wanted",
                self.0.len()
            )));
        }
        let (head, rest) = self.0.split_at(N);
        self.0 = rest;
        Ok(head.try_into().expect("N bytes"))
    }
    fn u32(&mut self) -> Result<u32, SolverStateError> {
        Ok(u32::from_le_bytes(self.take()?))
    }
    fn u64(&mut self) -> Result<u64, SolverStateError> {
        Ok(u64::from_le_bytes(self.take()?))
    }
    fn f64(&mut self) -> Result<f64, SolverStateError> {
        Ok(f64::from_bits(self.u64()?))
    }
}

impl SolverState {
    /// Little-endian bytes: the frame's and the total's fields (3 u64, 2 u32, 4 f64 as
    /// bits), a u32 warning count, and per warning its step (u64), time (f64), solve (0
    /// density, 1 divergence), iterations (u32), error and tolerance (f64). Exact.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        self.frame.put(&mut out);
        self.total.put(&mut out);
        out.extend_from_slice(&(self.warnings.len() as u32).to_le_bytes());
        for w in &self.warnings {
            out.extend_from_slice(&w.step.to_le_bytes());
            out.extend_from_slice(&w.time.to_bits().to_le_bytes());
            out.push(u8::from(w.solve != "density"));
            out.extend_from_slice(&w.iterations.to_le_bytes());
            out.extend_from_slice(&w.error.to_bits().to_le_bytes());
            out.extend_from_slice(&w.tolerance.to_bits().to_le_bytes());
        }
        out
    }

    /// Reads [`SolverState::to_bytes`]'s output; all of `bytes` must be used.
    pub fn from_bytes(bytes: &[u8]) -> Result<SolverState, SolverStateError> {
        let mut r = Bytes(bytes);
        let frame = SolverFrame::get(&mut r)?;
        let total = SolverFrame::get(&mut r)?;
        let n = r.u32()? as usize;
        // Each warning takes 37 bytes: a count beyond what is left is corrupt.
        if n > r.0.len() / 37 {
            return Err(SolverStateError(format!(
                "{n} warnings in {} bytes",
                r.0.len()
            )));
        }
        let mut warnings = Vec::with_capacity(n);
        for _ in 0..n {
            let step = r.u64()?;
            let time = r.f64()?;
            let solve = match r.take::<1>()?[0] {
                0 => "density",
                1 => "divergence",
                c => return Err(SolverStateError(format!("solve code {c}"))),
            };
            warnings.push(SolverWarning {
                step,
                time,
                solve: solve.to_string(),
                iterations: r.u32()?,
                error: r.f64()?,
                tolerance: r.f64()?,
            });
        }
        if !r.0.is_empty() {
            return Err(SolverStateError(format!("{} trailing bytes", r.0.len())));
        }
        Ok(SolverState {
            frame,
            total,
            warnings,
        })
    }
}

/// A plane particles rest on: `x[axis]` stays on the `sign` side of `face`.
#[derive(Clone, Copy, Debug)]
struct Plane {
    axis: usize,
    face: Real,
    sign: Real,
}

/// V(d), the integral of W over a half-space at distance d, and A(d) = -V'(d) (the
/// integral of W over the plane at distance d), tabulated on [0, 2h].
#[derive(Clone, Debug)]
pub(crate) struct HalfSpace {
    step: Real,
    v: Vec<Real>,
    a: Vec<Real>,
}

impl HalfSpace {
    /// Integrates the kernel in f64: A(z) = 2 pi int_z^2h W(r) r dr, V(d) = int_d^2h A.
    pub(crate) fn new<K: Kernel>(k: K) -> HalfSpace {
        let s = k.support() as f64;
        let fine = 16 * (TABLE - 1);
        let dz = s / fine as f64;
        let w = |r: f64| k.w(r as Real) as f64 * r;
        // A at half steps, from the top down (Simpson per half interval).
        let half = 2 * fine;
        let hz = s / half as f64;
        let mut a = vec![0.0f64; half + 1];
        for i in (0..half).rev() {
            let (z0, z1) = (i as f64 * hz, (i + 1) as f64 * hz);
            let simpson = hz / 6.0 * (w(z0) + 4.0 * w(0.5 * (z0 + z1)) + w(z1));
            a[i] = a[i + 1] + 2.0 * std::f64::consts::PI * simpson;
        }
        let mut v = vec![0.0f64; fine + 1];
        for i in (0..fine).rev() {
            v[i] = v[i + 1] + dz / 6.0 * (a[2 * i] + 4.0 * a[2 * i + 1] + a[2 * i + 2]);
        }
        HalfSpace {
            step: (s / (TABLE - 1) as f64) as Real,
            v: (0..TABLE).map(|i| v[16 * i] as Real).collect(),
            a: (0..TABLE).map(|i| a[32 * i] as Real).collect(),
        }
    }

    /// (V(d), A(d)), linearly interpolated; zero beyond the support.
    #[inline]
    pub(crate) fn at(&self, d: Real) -> (Real, Real) {
        let t = (d.max(0.0)) / self.step;
        let i = t as usize;
        if i >= TABLE - 1 {
            return (0.0, 0.0);
        }
        let f = t - i as Real;
        (
            self.v[i] + f * (self.v[i + 1] - self.v[i]),
            self.a[i] + f * (self.a[i + 1] - self.a[i]),
        )
    }
}

/// The solver's state, kept between steps in the particles' sorted order.
pub(crate) struct Dfsph {
    settings: Solver,
    fluid: u32,
    alpha: Vec<Real>,
    /// Gradient of the planes' density share, sum rho0 V'(d) n (kg/m^4).
    plane_grad: Vec<Vec3A>,
    /// Total kappa of the last density and divergence solves (for the pressure output).
    kappa: Vec<Real>,
    kappa_v: Vec<Real>,
    /// This iteration's kappa increment, and each particle's error (scratch).
    delta: Vec<Real>,
    err: Vec<Real>,
    scratch: Vec<Real>,
    planes: Vec<Plane>,
    table: HalfSpace,
    half_dx: Real,
    frame: SolverFrame,
    total: SolverFrame,
    warnings: Vec<SolverWarning>,
    /// Every fluid particle's neighbours (wall samples included, itself not) and
    /// grad_i W_ij, built once per step by [`density_with`].
    nbr: Neighbours,
    /// Each particle's kappa increment over its density, dk_i / rho_i, for
    /// [`correct`] (formed once per particle, not once per pair).
    ratio: Vec<Real>,
    /// The iterations' relaxation, [`omega`] of the scene's h / dx.
    omega: Real,
    /// Each wall sample's fluid neighbours, for its extrapolated pressure.
    walls: WallRows,
    /// Each fluid particle's rest density, by id: its own summation density in the
    /// initial state (see the module documentation).
    rest: Vec<Real>,
    /// Whether the fluid fills its container (no free surface in the initial state): the
    /// density solve then drops the mean of its residual (see [`Sweep::closed`]).
    closed: bool,
}

/// The wall samples' fluid neighbours, rebuilt every step: wall sample `b[r]` takes the
/// pressure extrapolated from fluid particles `j[start[r]..start[r + 1]]` with weights
/// `w` (rho_f W_bf / sum_f W_bf) and the hydrostatic term `hydro[r]` (Adami et al. 2012,
/// "A generalized wall boundary condition for smoothed particle hydrodynamics", eq. 27:
/// p_b = (sum_f p_f W_bf + g . sum_f rho_f (x_b - x_f) W_bf) / sum_f W_bf, here with only
/// the wall-normal part of the hydrostatic term, (g . n_b)(n_b . sum_f rho_f (x_b - x_f)
/// W_bf), n_b from [`WallRows::normal`]), both divided by the wall's density, so that they
/// give the wall's kappa = p_b / rho_b.
#[derive(Default)]
struct WallRows {
    b: Vec<u32>,
    start: Vec<u32>,
    j: Vec<u32>,
    w: Vec<Real>,
    hydro: Vec<Real>,
    /// Each wall sample's unit normal into the fluid, by `id - fluid`, from its fluid
    /// neighbours in the initial state (zero where it had none).
    normal: Vec<Vec3A>,
    /// Per-task rows that [`wall_rows_with`] fills before joining them, kept between steps
    /// so that the step allocates nothing (as [`Dfsph::chunks`]).
    chunks: Vec<WallChunk>,
}

/// One task's wall rows: the samples, each one's neighbour count, neighbours, weights and
/// hydrostatic term.
#[derive(Default)]
struct WallChunk {
    b: Vec<u32>,
    count: Vec<u32>,
    j: Vec<u32>,
    w: Vec<Real>,
    hydro: Vec<Real>,
}

/// Particles per task of [`density_with`], and so per part of [`Neighbours`].
const LIST_CHUNK: usize = 512;

/// One task's part of the neighbour structure, particles `c * LIST_CHUNK..` of part `c`:
/// local particle `l`'s entries are `start[l]..start[l + 1]` of `j` and `grad`.
#[derive(Default)]
struct ChunkLists {
    start: Vec<u32>,
    j: Vec<u32>,
    grad: Vec<Vec3A>,
}

/// The solves' neighbour structure (see [`Dfsph::nbr`]): CSR lists, one part per task of
/// [`density_with`], read where the tasks wrote them. (Joined into one list per step,
/// the copy took 2.7% of a sphere_drop_b run's samples.) The parts are kept between
/// steps so that their memory is reused: allocated anew every step, they grew by doubling
/// and were returned to the system, 2.2-2.5 s of system time in a whole sphere_drop_b run.
#[derive(Default)]
struct Neighbours {
    parts: Vec<ChunkLists>,
}

impl Neighbours {
    #[inline]
    fn of(&self, i: usize) -> impl Iterator<Item = (usize, Vec3A)> + '_ {
        let part = &self.parts[i / LIST_CHUNK];
        let l = i % LIST_CHUNK;
        let r = part.start[l] as usize..part.start[l + 1] as usize;
        part.j[r.clone()]
            .iter()
            .zip(&part.grad[r])
            .map(|(&j, &g)| (j as usize, g))
    }
}

impl Dfsph {
    pub(crate) fn new(config: &SimConfig, fluid: usize, total: usize) -> Dfsph {
        let h = config.particles.h() as Real;
        let table = with_kernel!(config.particles.kernel, h, |k: K| HalfSpace::new::<K>(k));
        let d = &config.domain;
        let mut planes = Vec::new();
        if d.floor {
            planes.push(Plane {
                axis: 1,
                face: 0.0,
                sign: 1.0,
            });
        }
        if d.face_planes {
            for axis in (0..3).filter(|&a| !d.periodic[a]) {
                if !(axis == 1 && d.floor && d.min[1] >= 0.0) {
                    planes.push(Plane {
                        axis,
                        face: d.min[axis] as Real,
                        sign: 1.0,
                    });
                }
                planes.push(Plane {
                    axis,
                    face: d.max[axis] as Real,
                    sign: -1.0,
                });
            }
        }
        Dfsph {
            settings: config.solver.clone(),
            fluid: fluid as u32,
            alpha: vec![0.0; total],
            plane_grad: vec![Vec3A::ZERO; total],
            kappa: vec![0.0; total],
            kappa_v: vec![0.0; total],
            delta: vec![0.0; total],
            err: vec![0.0; total],
            scratch: Vec::new(),
            planes,
            table,
            half_dx: (0.5 * config.particles.effective_spacing()) as Real,
            frame: SolverFrame::default(),
            total: SolverFrame::default(),
            warnings: Vec::new(),
            nbr: Neighbours::default(),
            ratio: vec![0.0; total],
            omega: omega(config.particles.smoothing_ratio),
            walls: WallRows::default(),
            rest: Vec::new(),
            closed: false,
        }
    }

    fn record(&mut self, dt: f64, density: (u32, f64), divergence: (u32, f64)) {
        for f in [&mut self.frame, &mut self.total] {
            if f.steps == 0 {
                f.dt_min = dt;
                f.dt_max = dt;
            }
            f.steps += 1;
            f.dt_min = f.dt_min.min(dt);
            f.dt_max = f.dt_max.max(dt);
            f.density_iterations += density.0 as u64;
            f.density_iterations_max = f.density_iterations_max.max(density.0);
            f.divergence_iterations += divergence.0 as u64;
            f.divergence_iterations_max = f.divergence_iterations_max.max(divergence.0);
            f.density_error = f.density_error.max(density.1);
            f.divergence_error = f.divergence_error.max(divergence.1);
        }
    }
}

/// Sums `v` over `n` values in a thread-count-independent order.
fn ordered_sum(v: &[Real]) -> f64 {
    let parts: Vec<f64> = v
        .par_chunks(SUM_CHUNK)
        .map(|c| c.iter().map(|&e| e as f64).sum::<f64>())
        .collect();
    parts.iter().sum()
}

impl Simulation {
    /// Sets up the solver's state after the first sort: summation density, alpha, and the
    /// initial non-pressure accelerations.
    pub(super) fn dfsph_init(&mut self) {
        self.dfsph_density();
        let s = self.dfsph.as_mut().expect("DFSPH state");
        s.rest = vec![self.coef.rho0; s.fluid as usize];
        for (&id, &rho) in self.p.id.iter().zip(&self.p.rho) {
            if id < s.fluid {
                s.rest[id as usize] = rho;
            }
        }
        // No free surface: every fluid particle starts with at least 0.9 rho0 (a particle
        // whose support a free surface cuts has 0.5-0.75 rho0).
        s.closed = s.rest.iter().all(|&r| r > 0.9 * self.coef.rho0);
        if self.walls.is_some() {
            let (p, grid) = (&self.p, &self.grid);
            let periodic = grid.is_periodic();
            s.walls.normal = with_kernel!(self.config.particles.kernel, self.h, |k: K| {
                if periodic {
                    wall_normals::<K, true>(p, grid, k, s.fluid)
                } else {
                    wall_normals::<K, false>(p, grid, k, s.fluid)
                }
            });
            self.dfsph_density();
        }
        self.eta_present = self.dfsph_nonpressure(0.0) as f64;
    }

    /// After [`Simulation::restore`]: the grid and the solver's per-particle state of the
    /// restored positions (the solves start from zero pressure, so nothing else carries).
    pub(super) fn dfsph_restore(&mut self) -> Result<(), SimError> {
        self.sort()?;
        self.dfsph_density();
        Ok(())
    }

    /// After a sort: the summation density, the planes' share, alpha; stores the
    /// neighbours for the solves (one grid scan).
    fn dfsph_density(&mut self) {
        let s = self.dfsph.as_mut().expect("DFSPH state");
        let p = &mut self.p;
        let rho0 = self.coef.rho0;
        let grid = &self.grid;
        let periodic = grid.is_periodic();
        let g = self.coef.gravity;
        let has_walls = self.walls.is_some();
        with_kernel!(self.config.particles.kernel, self.h, |k: K| {
            if periodic {
                density_with::<K, true>(p, grid, k, s, rho0);
                if has_walls {
                    wall_rows_with::<K, true>(p, grid, k, s, g);
                }
            } else {
                density_with::<K, false>(p, grid, k, s, rho0);
                if has_walls {
                    wall_rows_with::<K, false>(p, grid, k, s, g);
                }
            }
        });
    }

    /// The non-pressure accelerations into `p.a` (and the strain update with step `dt`);
    /// returns the largest viscoplastic viscosity, as [`Simulation::evaluate_passes`].
    fn dfsph_nonpressure(&mut self, dt: Real) -> Real {
        let (p, grid, list, terms, walls) = (
            &mut self.p,
            &self.grid,
            &mut self.neighbors,
            self.terms,
            self.walls.as_ref(),
        );
        let visc = match (terms.viscous, self.config.material.viscosity_form) {
            (false, _) => VISC_NONE,
            (true, ViscosityForm::Morris) => VISC_MORRIS,
            (true, ViscosityForm::Laplacian) => VISC_LAPLACIAN,
        };
        // No equation of state: c = 0 drops the pressure from the stress tensor.
        let c = Coefficients {
            c2: 0.0,
            ..self.coef
        };
        let periodic = grid.is_periodic();
        // The non-pressure terms see rho0, the density the solves hold: the summation
        // density's deficit at a free surface is kernel truncation (down to 0.5 rho0), and
        // in S / rho^2 it would make the surface layer up to 4x stiffer. Measured on
        // sphere_drop_b: with the summation density the elastic sphere gained energy
        // after the impact and particles left the domain at t = 1.9 s.
        let s = self.dfsph.as_mut().expect("DFSPH state");
        s.scratch.clear();
        s.scratch.resize(p.rho.len(), c.rho0);
        std::mem::swap(&mut p.rho, &mut s.scratch);
        let eta = with_kernel!(self.config.particles.kernel, self.h, |k: K| {
            if periodic {
                nonpressure_with::<K, true>(p, grid, list, k, &c, terms, visc, walls, dt)
            } else {
                nonpressure_with::<K, false>(p, grid, list, k, &c, terms, visc, walls, dt)
            }
        });
        std::mem::swap(&mut p.rho, &mut s.scratch);
        eta
    }

    /// One DFSPH step of size `dt` (s); see the module documentation.
    pub(super) fn step_divergence_free(&mut self, dt: f64) -> Result<(), SimError> {
        let dtr = dt as Real;
        // 1. Non-pressure accelerations at (x, u); the neighbours stay stored for step 3.
        self.eta_present = self.dfsph_nonpressure(dtr) as f64;
        // 2. Predict v* (wall particles move at their set velocity).
        let walls = self.walls.as_ref();
        self.p
            .u
            .par_iter_mut()
            .zip(self.p.a.par_iter())
            .zip(self.p.id.par_iter())
            .with_min_len(1024)
            .for_each(|((u, &a), &id)| match walls {
                Some(w) if w.is_wall(id) => *u = w.velocity_of(id),
                _ => *u += a * dtr,
            });
        // 3. Constant-density solve at x.
        let density = self.dfsph_solve(dtr, true)?;
        // 4. Drift with the corrected velocity; the planes clamp as in the other path.
        let b = self.boundaries;
        let walls = self.walls.as_ref();
        self.p
            .x
            .par_iter_mut()
            .zip(self.p.u.par_iter_mut())
            .zip(self.p.id.par_iter())
            .with_min_len(1024)
            .for_each(|((x, u), &id)| match walls {
                Some(w) if w.is_wall(id) => {
                    *x += *u * dtr;
                    b.wrap(x);
                }
                _ => {
                    b.apply(x, u);
                    *x += *u * dtr;
                    b.apply(x, u);
                }
            });
        self.step += 1;
        self.sort()?;
        {
            let s = self.dfsph.as_mut().expect("DFSPH state");
            let perm = self.grid.permutation(self.p.len());
            apply_permutation(&mut s.kappa, &mut s.scratch, perm);
            apply_permutation(&mut s.kappa_v, &mut s.scratch, perm);
        }
        self.dfsph_density();
        // 5. Divergence-free solve at the new positions, then the floor's friction.
        let divergence = self.dfsph_solve(dtr, false)?;
        let walls = self.walls.as_ref();
        self.p
            .x
            .par_iter_mut()
            .zip(self.p.u.par_iter_mut())
            .zip(self.p.id.par_iter())
            .with_min_len(1024)
            .for_each(|((x, u), &id)| {
                if walls.is_none_or(|w| !w.is_wall(id)) {
                    b.apply(x, u);
                }
            });
        self.dfsph
            .as_mut()
            .expect("DFSPH state")
            .record(dt, density, divergence);
        self.time += dt;
        self.finish_step(dt)
    }

    /// One solve: the constant-density one (`density`) or the divergence-free one, on
    /// `p.u`. Returns the iterations and the mean error reached.
    fn dfsph_solve(&mut self, dt: Real, density: bool) -> Result<(u32, f64), SimError> {
        let mut s = self.dfsph.take().expect("DFSPH state");
        let result = self.solve_with(&mut s, dt, density);
        self.dfsph = Some(s);
        result
    }

    fn solve_with(
        &mut self,
        s: &mut Dfsph,
        dt: Real,
        density: bool,
    ) -> Result<(u32, f64), SimError> {
        let (tol, min_iter, name) = if density {
            (s.settings.density_tolerance, 2, "density")
        } else {
            (s.settings.divergence_tolerance, 1, "divergence")
        };
        let max_iter = s.settings.max_iterations;
        let rho0 = self.coef.rho0;
        let n_fluid = self.len().max(1) as f64;
        let p = &mut self.p;
        let fluid = s.fluid;
        // Both solves iterate on the signed residual, relaxed (see [`OMEGA`]), from zero
        // pressure, against each particle's own rest density (departures: see the module
        // documentation).
        let sweep = Sweep {
            rho0,
            relax: s.omega,
            inv_dt2: 1.0 / (dt * dt),
            dt,
            density,
            closed: density && s.closed,
            n_fluid,
        };
        let kappa = if density {
            &mut s.kappa
        } else {
            &mut s.kappa_v
        };
        kappa.fill(0.0);
        let walls = !s.walls.b.is_empty();
        if walls {
            // The walls' pressure starts from the hydrostatic term (density solve).
            s.delta.fill(0.0);
            s.walls.extrapolate(&mut s.delta, density);
            for &b in &s.walls.b {
                kappa[b as usize] = s.delta[b as usize];
            }
            if density {
                correct_with_delta(p, s, fluid, dt);
            }
        }
        let mut start = 0.0;
        let mut error;
        let mut l = 0u32;
        loop {
            sweep.run(p, s);
            error = ordered_sum(&s.err) / n_fluid;
            if l == 0 {
                start = error;
            }
            if !error.is_finite() || !s.delta.iter().all(|d| d.is_finite()) {
                return Err(non_finite_pressure(self.step, self.time, &p.id, s));
            }
            if l >= min_iter && error > DIVERGED * start.max(tol) {
                return Err(diverged(self.step, self.time, &p.id, s, name, start, error));
            }
            if walls {
                s.walls.extrapolate(&mut s.delta, false);
                let kappa = if density {
                    &mut s.kappa
                } else {
                    &mut s.kappa_v
                };
                for &b in &s.walls.b {
                    kappa[b as usize] += s.delta[b as usize];
                }
            }
            correct_with_delta(p, s, fluid, dt);
            l += 1;
            if l >= min_iter && error <= tol {
                break;
            }
            if l >= max_iter {
                s.warnings.push(SolverWarning {
                    step: self.step,
                    time: self.time,
                    solve: name.to_string(),
                    iterations: l,
                    error,
                    tolerance: tol,
                });
                break;
            }
        }
        Ok((l, error))
    }

    /// The solver's statistics since the last call (None with the weakly compressible
    /// solver), and resets them.
    pub fn take_solver_frame(&mut self) -> Option<SolverFrame> {
        self.dfsph.as_mut().map(|s| std::mem::take(&mut s.frame))
    }

    /// The solver's statistics over the whole run (None with the weakly compressible solver).
    pub fn solver_totals(&self) -> Option<&SolverFrame> {
        self.dfsph.as_ref().map(|s| &s.total)
    }

    /// The statistics a checkpoint carries (None with the weakly compressible solver).
    pub(super) fn solver_state(&self) -> Option<SolverState> {
        self.dfsph.as_ref().map(|s| SolverState {
            frame: s.frame.clone(),
            total: s.total.clone(),
            warnings: s.warnings.clone(),
        })
    }

    /// Puts back what [`Simulation::solver_state`] saved.
    pub(super) fn set_solver_state(&mut self, state: SolverState) {
        if let Some(s) = self.dfsph.as_mut() {
            (s.frame, s.total, s.warnings) = (state.frame, state.total, state.warnings);
        }
    }

    /// Solves that stopped at `solver.max_iterations`.
    pub fn solver_warnings(&self) -> &[SolverWarning] {
        self.dfsph.as_ref().map_or(&[], |s| &s.warnings)
    }

    /// DFSPH's pressure p = (kappa + kappa_v) rho of the last step's two solves (Pa), per
    /// fluid particle in id order; None with the weakly compressible solver (whose p = c^2 (rho - rho0)).
    pub fn pressures(&self) -> Option<Vec<f32>> {
        let s = self.dfsph.as_ref()?;
        let mut out = vec![0.0; self.len()];
        for i in 0..self.p.len() {
            let id = self.p.id[i] as usize;
            if id < out.len() {
                out[id] = (s.kappa[i] + s.kappa_v[i]) * self.p.rho[i];
            }
        }
        Some(out)
    }
}

/// [`correct`] with the solver's increment `s.delta` on the particles' velocities.
fn correct_with_delta(p: &mut Particles, s: &mut Dfsph, fluid: u32, dt: Real) {
    let (rho, id, ms) = (&p.rho, &p.id, &p.mass);
    s.ratio
        .par_iter_mut()
        .zip(s.delta.par_iter())
        .zip(rho.par_iter())
        .with_min_len(4 * MIN_LEN)
        .for_each(|((q, &dk), &rho)| *q = dk / rho);
    correct(&mut p.u, id, fluid, ms, &s.plane_grad, &s.nbr, &s.ratio, dt);
}

/// v_i -= dt sum_j m_j (dk_i / rho_i + dk_j / rho_j) grad W_ij, plus the planes' share
/// dt (dk_i / rho_i) grad(rho0 V): the velocity change of the kappa increments dk, given
/// as `ratio` = dk / rho (zero at wall particles, which do not move).
#[allow(clippy::too_many_arguments)]
fn correct(
    u: &mut [Vec3A],
    id: &[u32],
    fluid: u32,
    ms: &[Real],
    pg: &[Vec3A],
    nbr: &Neighbours,
    ratio: &[Real],
    dt: Real,
) {
    u.par_iter_mut()
        .enumerate()
        .with_min_len(MIN_LEN)
        .for_each(|(i, ui)| {
            if id[i] >= fluid {
                return;
            }
            let ki = ratio[i];
            let mut acc = pg[i] * ki;
            for (j, g) in nbr.of(i) {
                acc += g * (ms[j] * (ki + ratio[j]));
            }
            *ui -= acc * dt;
        });
}

/// One relaxed Jacobi sweep of a solve (see [`Simulation::solve_with`]).
struct Sweep {
    rho0: Real,
    relax: Real,
    inv_dt2: Real,
    dt: Real,
    /// The constant-density solve (offset rho - rest density), or the divergence-free.
    density: bool,
    /// The fluid fills a closed container: the residual's mean over the fluid is dropped.
    /// A uniform kappa then exerts no force (the walls mirror it), so no pressure can
    /// change the mean density, and the summation density of a sheared lattice drifts from
    /// its initial value at a fixed volume. Measured in the Couette channel: the mean
    /// residual grew to 7e-4 of rho0 by t = 0.2 s, the uniform pressure with it (to 48
    /// m^2/s^2 of kappa), and past the tolerance the solve iterated it up to 2,500 at
    /// 0.28 s, where the forces of its imperfect cancellation took the velocity 50% (L2)
    /// off the start-up solution.
    closed: bool,
    /// The number of fluid particles.
    n_fluid: f64,
}

impl Sweep {
    /// Each fluid particle's residual at `p.u`, the kappa update (into the solve's kappa
    /// and `s.delta`) and its error (`s.err`).
    fn run(&self, p: &Particles, s: &mut Dfsph) {
        let (rho, id, u, ms) = (&p.rho, &p.id, &p.u, &p.mass);
        let (alpha, pg, nbr, fluid) = (&s.alpha, &s.plane_grad, &s.nbr, s.fluid);
        let rest = &s.rest;
        let kappa = if self.density {
            &mut s.kappa
        } else {
            &mut s.kappa_v
        };
        let Sweep {
            rho0,
            relax,
            inv_dt2,
            dt,
            density,
            closed,
            n_fluid,
        } = *self;
        // The kappa update rides in the same loop (kappa_i is read at i only), except for a
        // closed fluid, whose increments wait for the mean residual.
        s.delta
            .par_iter_mut()
            .zip(s.err.par_iter_mut())
            .zip(kappa.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_LEN)
            .for_each(|(i, ((del, err), kappa))| {
                if id[i] >= fluid {
                    (*del, *err) = (0.0, 0.0);
                    return;
                }
                let (ui, ki) = (u[i], *kappa);
                let mut div = ui.dot(pg[i]);
                for (j, g) in nbr.of(i) {
                    div += ms[j] * (ui - u[j]).dot(g);
                }
                let offset = if density {
                    rho[i] - rest[id[i] as usize]
                } else {
                    0.0
                };
                let resid = offset + dt * div;
                if closed {
                    // The residual, its mean removed below.
                    *err = resid;
                    return;
                }
                let new = ki + relax * resid * inv_dt2 * alpha[i];
                *del = new - ki;
                *kappa += *del;
                // Either solve's error is its residual of either sign.
                *err = resid.abs() / rho0;
            });
        if closed {
            let mean = (ordered_sum(&s.err) / n_fluid) as Real;
            s.delta
                .par_iter_mut()
                .zip(s.err.par_iter_mut())
                .zip(kappa.par_iter_mut())
                .enumerate()
                .with_min_len(MIN_LEN)
                .for_each(|(i, ((del, err), kappa))| {
                    if id[i] < fluid {
                        let resid = *err - mean;
                        *del = relax * resid * inv_dt2 * alpha[i];
                        *kappa += *del;
                        *err = resid.abs() / rho0;
                    }
                });
        }
    }
}

/// The error for a non-finite kappa increment or error (the lowest id among them).
fn non_finite_pressure(step: u64, time: f64, id: &[u32], s: &Dfsph) -> SimError {
    let i = (0..id.len())
        .filter(|&i| !s.delta[i].is_finite() || !s.err[i].is_finite())
        .min_by_key(|&i| id[i])
        .unwrap_or(0);
    SimError::NonFinite {
        step,
        time,
        particle: id[i],
        quantity: "pressure",
        value: format!("kappa increment {}", s.delta[i]),
    }
}

/// The error for a solve whose mean error grew from `start` to `reached`, naming the
/// particle with the largest error.
fn diverged(
    step: u64,
    time: f64,
    id: &[u32],
    s: &Dfsph,
    solve: &'static str,
    start: f64,
    reached: f64,
) -> SimError {
    let i = (0..id.len())
        .max_by(|&a, &b| s.err[a].total_cmp(&s.err[b]))
        .unwrap_or(0);
    SimError::SolverDiverged {
        step,
        time,
        solve,
        particle: id[i],
        quantity: if solve == "density" {
            "predicted compression"
        } else {
            "compression rate x dt"
        },
        value: s.err[i] as f64,
        start,
        reached,
    }
}

/// Summation density (fluid, wall samples, planes), alpha and the planes' gradient for
/// every fluid particle; stores each fluid particle's neighbours and kernel gradients for
/// the solves ([`Dfsph::nbr`]), so that the grid is scanned once per step. Wall particles
/// keep rho0 and have no entries.
fn density_with<K: Kernel, const P: bool>(
    p: &mut Particles,
    grid: &Grid,
    k: K,
    s: &mut Dfsph,
    rho0: Real,
) {
    let task = DensityTask::<K, P> {
        grid,
        k,
        x: &p.x,
        ms: &p.mass,
        id: &p.id,
        fluid: s.fluid,
        planes: &s.planes,
        table: &s.table,
        half_dx: s.half_dx,
        rho0,
        // alpha's denominator is about (rho0 / h)^2 in a full neighbourhood.
        tiny: 1e-9 * (rho0 / k.h()) * (rho0 / k.h()),
    };
    #[cfg(target_arch = "x86_64")]
    let avx = std::arch::is_x86_feature_detected!("avx");
    let mut parts = std::mem::take(&mut s.nbr.parts);
    parts.resize_with(p.rho.len().div_ceil(LIST_CHUNK), ChunkLists::default);
    p.rho
        .par_chunks_mut(LIST_CHUNK)
        .zip(s.alpha.par_chunks_mut(LIST_CHUNK))
        .zip(s.plane_grad.par_chunks_mut(LIST_CHUNK))
        .zip(parts.par_iter_mut())
        .enumerate()
        .for_each(|(c, (((rho, alpha), pg), part))| {
            let out = (rho, alpha, pg, part);
            #[cfg(target_arch = "x86_64")]
            if avx {
                // SAFETY: the CPU has AVX (checked above).
                return unsafe { task.fill_avx(c * LIST_CHUNK, out) };
            }
            task.fill::<false>(c * LIST_CHUNK, out)
        });
    s.nbr.parts = parts;
}

/// What [`density_with`]'s tasks read.
struct DensityTask<'a, K, const P: bool> {
    grid: &'a Grid,
    k: K,
    x: &'a [Vec3A],
    ms: &'a [Real],
    id: &'a [u32],
    fluid: u32,
    planes: &'a [Plane],
    table: &'a HalfSpace,
    half_dx: Real,
    rho0: Real,
    /// Below this alpha's denominator counts as empty (alpha = 0).
    tiny: Real,
}

/// One task's outputs: density, alpha and the planes' gradient of its particles, and
/// its part of the lists.
type DensityOut<'o> = (
    &'o mut [Real],
    &'o mut [Real],
    &'o mut [Vec3A],
    &'o mut ChunkLists,
);

impl<K: Kernel, const P: bool> DensityTask<'_, K, P> {
    /// [`DensityTask::fill`] with the grid's filter on AVX (where the scan is most of
    /// this pass; measured in docs/tradeoff.md, "DFSPH step cost").
    ///
    /// # Safety
    /// The CPU must have AVX.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn fill_avx(&self, first: usize, out: DensityOut<'_>) {
        self.fill::<true>(first, out)
    }

    /// The particles from `first` on, as many as `out` holds.
    #[inline(always)]
    fn fill<const AVX: bool>(&self, first: usize, (rho, alpha, pg, part): DensityOut<'_>) {
        let (id, fluid, rho0) = (self.id, self.fluid, self.rho0);
        let ChunkLists {
            start,
            j: js,
            grad: gs,
        } = part;
        start.clear();
        js.clear();
        gs.clear();
        start.push(0);
        for (l, ((rho, alpha), pg)) in rho.iter_mut().zip(alpha).zip(pg).enumerate() {
            let i = first + l;
            if id[i] >= fluid {
                (*rho, *alpha, *pg) = (rho0, 0.0, Vec3A::ZERO);
                start.push(js.len() as u32);
                continue;
            }
            let (r, sum, sq) = self.neighbour_sums::<AVX>(i, js, gs);
            start.push(js.len() as u32);
            let (r, grad) = planes_share(self.planes, self.table, self.half_dx, rho0, self.x[i], r);
            let denom = (sum + grad).length_squared() + sq;
            *rho = r;
            *alpha = if denom > self.tiny { r / denom } else { 0.0 };
            *pg = grad;
        }
    }

    /// Particle i's summation density over the grid, sum_j m_j grad W_ij (wall samples
    /// included) and sum_j |m_j grad W_ij|^2 (fluid only); appends each neighbour j != i
    /// and grad W_ij to `js`, `gs`.
    #[inline(always)]
    fn neighbour_sums<const AVX: bool>(
        &self,
        i: usize,
        js: &mut Vec<u32>,
        gs: &mut Vec<Vec3A>,
    ) -> (Real, Vec3A, Real) {
        let (k, ms, id, fluid) = (self.k, self.ms, self.id, self.fluid);
        let s2 = k.support() * k.support();
        let (mut r, mut sum, mut sq) = (0.0, Vec3A::ZERO, 0.0);
        let add = |j: usize, d: Vec3A, r2: Real| {
            let dist = r2.sqrt();
            r += ms[j] * k.w(dist);
            if j == i {
                return;
            }
            let g = d * k.grad_over_r(dist);
            js.push(j as u32);
            gs.push(g);
            let mg = g * ms[j];
            sum += mg;
            if id[j] < fluid {
                sq += mg.length_squared();
            }
        };
        #[cfg(target_arch = "x86_64")]
        if AVX {
            // SAFETY: AVX only where the CPU has it ([`DensityTask::fill_avx`]).
            unsafe {
                self.grid
                    .for_each_neighbor_avx::<P>(self.x, self.x[i], s2, add)
            };
            return (r, sum, sq);
        }
        self.grid.for_each_neighbor::<P>(self.x, self.x[i], s2, add);
        (r, sum, sq)
    }
}

/// The planes' share of the density at `xi` added to `r`, and its gradient
/// grad(rho0 V) = -rho0 A(d) n, n the plane's normal into the material.
#[inline]
fn planes_share(
    planes: &[Plane],
    table: &HalfSpace,
    half_dx: Real,
    rho0: Real,
    xi: Vec3A,
    mut r: Real,
) -> (Real, Vec3A) {
    let mut grad = Vec3A::ZERO;
    for pl in planes {
        let dist = pl.sign * (xi[pl.axis] - pl.face) + half_dx;
        let (v, a) = table.at(dist);
        if v > 0.0 {
            r += rho0 * v;
            grad[pl.axis] -= rho0 * a * pl.sign;
        }
    }
    (r, grad)
}

/// [`WallRows`] of the current positions: each wall sample's fluid neighbours, weights
/// and hydrostatic term, its wall-normal part where the sample has a normal (walls are
/// static or move at a constant velocity: no acceleration term, and a normal of the initial
/// state stays one).
fn wall_rows_with<K: Kernel, const P: bool>(
    p: &Particles,
    grid: &Grid,
    k: K,
    s: &mut Dfsph,
    gravity: Vec3A,
) {
    /// Particles per task.
    const CHUNK: usize = 512;
    let (x, id, rho, fluid) = (&p.x, &p.id, &p.rho, s.fluid);
    let w = &mut s.walls;
    let (normals, n) = (&w.normal, p.len());
    let s2 = k.support() * k.support();
    w.chunks.resize_with(n.div_ceil(CHUNK), WallChunk::default);
    w.chunks.par_iter_mut().enumerate().for_each(|(c, out)| {
        out.b.clear();
        out.count.clear();
        out.j.clear();
        out.w.clear();
        out.hydro.clear();
        for b in (c * CHUNK..n.min((c + 1) * CHUNK)).filter(|&b| id[b] >= fluid) {
            let (before, (mut sum, mut moment)) = (out.j.len(), (0.0, Vec3A::ZERO));
            grid.for_each_neighbor::<P>(x, x[b], s2, |j, d, r2| {
                if id[j] < fluid {
                    let wj = k.w(r2.sqrt());
                    out.j.push(j as u32);
                    out.w.push(rho[j] * wj);
                    sum += wj;
                    moment += d * (rho[j] * wj);
                }
            });
            if out.j.len() == before {
                continue;
            }
            let norm = 1.0 / (sum * rho[b]);
            out.w[before..].iter_mut().for_each(|wj| *wj *= norm);
            let nb = normals
                .get((id[b] - fluid) as usize)
                .copied()
                .unwrap_or(Vec3A::ZERO);
            let hydro = if nb == Vec3A::ZERO {
                gravity.dot(moment)
            } else {
                gravity.dot(nb) * moment.dot(nb)
            };
            out.b.push(b as u32);
            out.count.push((out.j.len() - before) as u32);
            out.hydro.push(hydro * norm);
        }
    });
    w.b.clear();
    w.start.clear();
    w.j.clear();
    w.w.clear();
    w.hydro.clear();
    w.start.push(0);
    for ch in &w.chunks {
        w.b.extend_from_slice(&ch.b);
        w.j.extend_from_slice(&ch.j);
        w.w.extend_from_slice(&ch.w);
        w.hydro.extend_from_slice(&ch.hydro);
        for &c in &ch.count {
            let last = *w.start.last().unwrap();
            w.start.push(last + c);
        }
    }
}

/// Each wall sample's unit normal into the fluid, sum_f (x_f - x_b) W_bf normalised, by
/// `id - fluid` (zero without fluid neighbours).
fn wall_normals<K: Kernel, const P: bool>(
    p: &Particles,
    grid: &Grid,
    k: K,
    fluid: u32,
) -> Vec<Vec3A> {
    let (x, id) = (&p.x, &p.id);
    let s2 = k.support() * k.support();
    let mut out = vec![Vec3A::ZERO; p.len() - fluid as usize];
    for b in 0..p.len() {
        if id[b] < fluid {
            continue;
        }
        let mut m = Vec3A::ZERO;
        grid.for_each_neighbor::<P>(x, x[b], s2, |j, d, r2| {
            if id[j] < fluid {
                m -= d * k.w(r2.sqrt());
            }
        });
        out[(id[b] - fluid) as usize] = m.normalize_or_zero();
    }
    out
}

impl WallRows {
    /// Sets each wall sample's entry of `dk` from its fluid neighbours' (plus the
    /// hydrostatic term if `hydro`): the wall's share of a kappa increment.
    fn extrapolate(&self, dk: &mut [Real], hydro: bool) {
        for r in 0..self.b.len() {
            let range = self.start[r] as usize..self.start[r + 1] as usize;
            let mut v = if hydro { self.hydro[r] } else { 0.0 };
            for (&j, &w) in self.j[range.clone()].iter().zip(&self.w[range]) {
                v += w * dk[j as usize];
            }
            dk[self.b[r] as usize] = v;
        }
    }
}

/// The non-pressure half of [`evaluate_with`]: pass 1 (grad u; the continuity rate is
/// discarded, the density is summed), the constitutive update with c = 0 in `c`, the wall
/// particles' no-slip velocity with no wall pressure, pass 2.
#[allow(clippy::too_many_arguments)]
fn nonpressure_with<K: Kernel, const P: bool>(
    p: &mut Particles,
    grid: &Grid,
    list: &mut NeighborList,
    k: K,
    c: &Coefficients,
    terms: Terms,
    visc: u8,
    walls: Option<&Walls>,
    dt: Real,
) -> Real {
    if terms.elastic {
        passes::rates::<K, true, P>(p, grid, list, k, (true, k.support()));
    } else {
        passes::rates::<K, false, P>(p, grid, list, k, (true, k.support()));
    }
    p.drho.fill(0.0);
    if terms.elastic {
        // The incompressible limit: tr sym(grad u) = -(D rho/Dt)/rho = 0, so the elastic
        // strain takes only the deviatoric rate (departure: see the module documentation).
        p.strain_rate
            .par_iter_mut()
            .with_min_len(MIN_LEN)
            .for_each(|r| *r = r.deviator());
    }
    if let Some(w) = walls {
        w.clear_rates(p);
    }
    let eta = match (terms.elastic, terms.plastic) {
        (true, true) => update_elastic::<true>(p, c, dt),
        (true, false) => update_elastic::<false>(p, c, dt),
        _ => {
            passes::update_fluid(p, c, dt);
            0.0
        }
    };
    if let Some(w) = walls {
        // The Shepard mirror velocity for the viscous term; the extrapolated pressure is
        // not used (c2 = 1 only keeps its density finite): walls carry no stress here,
        // their pressure is the solves' boundary term.
        w.extrapolate::<K, P>(p, grid, k, &Coefficients { c2: 1.0, ..*c });
        for i in 0..p.len() {
            if w.is_wall(p.id[i]) {
                p.rho[i] = c.rho0;
                if p.stress_over_rho2.is_empty() {
                    p.p_over_rho2[i] = 0.0;
                } else {
                    p.stress_over_rho2[i] = Default::default();
                }
            }
        }
    }
    match (terms.elastic, visc) {
        (true, VISC_MORRIS) => passes::momentum::<K, true, VISC_MORRIS, P>(p, grid, list, k, c),
        (true, VISC_LAPLACIAN) => {
            passes::momentum::<K, true, VISC_LAPLACIAN, P>(p, grid, list, k, c)
        }
        (true, _) => passes::momentum::<K, true, VISC_NONE, P>(p, grid, list, k, c),
        (false, VISC_MORRIS) => passes::momentum::<K, false, VISC_MORRIS, P>(p, grid, list, k, c),
        (false, VISC_LAPLACIAN) => {
            passes::momentum::<K, false, VISC_LAPLACIAN, P>(p, grid, list, k, c)
        }
        (false, _) => passes::momentum::<K, false, VISC_NONE, P>(p, grid, list, k, c),
    }
    if let Some(w) = walls {
        w.clear_accelerations(p);
    }
    eta
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The relaxed Jacobi iteration converges on a lattice: the largest eigenvalue of
    /// the solves' matrix over its diagonal, max_k |sum_j grad W_j sin(k . x_j)|^2 /
    /// sum_j |grad W_j|^2 over the Brillouin zone (computed here directly, in f64), times
    /// omega stays below 2 for each smoothing ratio (and is 4.9 at h = 1.3 dx, the figure
    /// [`OMEGA`] quotes).
    #[test]
    fn relaxation_is_inside_the_jacobi_limit() {
        let cases: [(f64, Option<f64>); 4] =
            [(1.0, None), (1.3, Some(4.9)), (1.6, None), (2.0, None)];
        for (ratio, want) in cases {
            let k = CubicSpline::new(ratio as f32);
            let r = (2.0 * ratio).ceil() as i32;
            let mut g = Vec::new();
            for a in -r..=r {
                for b in -r..=r {
                    for c in -r..=r {
                        let x = glam::DVec3::new(a as f64, b as f64, c as f64);
                        let d = x.length();
                        if d > 0.0 && d < 2.0 * ratio {
                            g.push((x, x * k.grad_over_r(d as f32) as f64));
                        }
                    }
                }
            }
            let diag: f64 = g.iter().map(|(_, v)| v.length_squared()).sum();
            let steps = 16;
            let mut worst = 0.0f64;
            for i in 0..=steps {
                for j in 0..=steps {
                    for l in 0..=steps {
                        let q = glam::DVec3::new(i as f64, j as f64, l as f64)
                            * (std::f64::consts::PI / steps as f64);
                        let f: glam::DVec3 = g.iter().map(|(x, v)| *v * q.dot(*x).sin()).sum();
                        worst = worst.max(f.length_squared() / diag);
                    }
                }
            }
            let w = omega(ratio) as f64;
            eprintln!("h = {ratio} dx: largest eigenvalue {worst:.2} x diagonal, omega {w:.3}");
            if let Some(want) = want {
                assert!((worst - want).abs() < 0.05, "{worst}");
            }
            assert!(w * worst < 1.8, "h = {ratio} dx: omega {w} x {worst}");
        }
    }

    /// V(d) against a direct quadrature of W over the half-space y < -d (midpoint rule in
    /// cylindrical shells), and V(0) = 1/2 by symmetry.
    #[test]
    fn half_space_table_matches_direct_quadrature() {
        for h in [0.1f32, 1.3] {
            let k = CubicSpline::new(h);
            let t = HalfSpace::new(k);
            let (v0, _) = t.at(0.0);
            assert!((v0 - 0.5).abs() < 1e-4, "V(0) = {v0}");
            for frac in [0.1f64, 0.5, 0.9, 1.4] {
                let d = frac * h as f64;
                let s = 2.0 * h as f64;
                let n = 400;
                let (dz, dr) = ((s - d) / n as f64, s / n as f64);
                let mut direct = 0.0;
                for a in 0..n {
                    let z = d + (a as f64 + 0.5) * dz;
                    for b in 0..n {
                        let rr = (b as f64 + 0.5) * dr;
                        let r = (z * z + rr * rr).sqrt();
                        direct += k.w(r as f32) as f64 * 2.0 * std::f64::consts::PI * rr * dr * dz;
                    }
                }
                let (v, _) = t.at(d as f32);
                assert!(
                    (v as f64 - direct).abs() < 1e-3 * 0.5,
                    "V({frac} h) = {v}, direct {direct}"
                );
                // A = -V' by a central difference of the table.
                let e = 0.02 * h;
                let (vp, _) = t.at(d as f32 + e);
                let (vm, _) = t.at(d as f32 - e);
                let (_, a) = t.at(d as f32);
                let fd = -(vp - vm) / (2.0 * e);
                assert!((a - fd).abs() < 2e-2 * t.at(0.0).1, "A {a} vs -V' {fd}");
            }
        }
    }
}
