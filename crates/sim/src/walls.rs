//! Wall particles: solid boundaries made of fixed particles that move at a set velocity
//! and take part in the fluid's sums (Adami, Hu & Adams 2012, "A generalized wall
//! boundary condition for smoothed particle hydrodynamics", J. Comput. Phys. 231).
//!
//! model.md has no solid boundary besides the floor plane; the floor's clamp (put a
//! particle back on the plane, remove its normal velocity) leaves the particles next to it
//! with half a neighbourhood, which carries no pressure (a hydrostatic column came out
//! 250% off) and no wall shear (no-slip is impossible). Wall particles fill that half.
//! Each step, before the fluid's sums read them, every wall particle `w` gets from its
//! fluid neighbours `f` (Shepard-weighted by `W_wf`):
//!
//! - the no-slip velocity `u~_w = 2 v_w - sum_f u_f W_wf / sum_f W_wf`, with `v_w` the
//!   wall's set velocity: the velocity interpolated halfway between the fluid and the wall
//!   particles is then the wall's own. Pass 1 (continuity and grad u) and the viscous term
//!   of pass 2 read `u~_w`.
//! - the pressure `p_w = (sum_f p_f W_wf + (g - a_w) . sum_f rho_f (x_w - x_f) W_wf) /
//!   sum_f W_wf` (Adami eq. 27: the fluid's pressure carried to the wall along the
//!   hydrostatic gradient, a_w = 0 for a wall at constant velocity), and the density
//!   from the equation of state, `rho_w = rho0 + p_w / c^2`. Pass 2 reads `p_w`, `rho_w`.
//!
//! A wall particle has the fluid's mass `rho0 dx^3`. It carries pressure only: its
//! deviatoric (elastic, viscoplastic) stress is zero, and its own strain and density
//! rates are discarded. It moves rigidly at `v_w` and is never kicked. Walls must be at
//! least one kernel support (2h) thick, so a fluid particle touching one sees a full
//! neighbourhood.

use crate::kernel::Kernel;
use crate::neighbors::Grid;
use crate::particles::Particles;
use crate::passes::Coefficients;
use crate::tensor::{Sym3, Sym3A};
use crate::Real;
use glam::Vec3A;
use rayon::prelude::*;

/// The wall particles of a simulation: they follow the fluid's ids, `fluid..`.
#[derive(Clone, Debug, Default)]
pub struct Walls {
    /// Number of fluid particles; a particle with `id >= fluid` is a wall particle.
    pub fluid: u32,
    /// Set velocity of each wall particle, by `id - fluid` (m/s).
    pub velocity: Vec<Vec3A>,
    /// Sorted slots of the wall particles, refreshed after each sort.
    slots: Vec<u32>,
}

impl Walls {
    pub fn new(fluid: u32, velocity: Vec<Vec3A>) -> Walls {
        Walls {
            fluid,
            velocity,
            slots: Vec::new(),
        }
    }

    pub fn len(&self) -> usize {
        self.velocity.len()
    }

    pub fn is_empty(&self) -> bool {
        self.velocity.is_empty()
    }

    /// Whether the particle of original index `id` is a wall particle.
    #[inline]
    pub fn is_wall(&self, id: u32) -> bool {
        id >= self.fluid
    }

    /// The set velocity of the particle `id`, a wall particle.
    #[inline]
    pub fn velocity_of(&self, id: u32) -> Vec3A {
        self.velocity[(id - self.fluid) as usize]
    }

    /// Finds the wall particles' slots in the sorted order `id`.
    pub fn refresh(&mut self, id: &[u32]) {
        self.slots.clear();
        let fluid = self.fluid;
        self.slots.extend(
            id.iter()
                .enumerate()
                .filter(|&(_, &i)| i >= fluid)
                .map(|(k, _)| k as u32),
        );
    }

    /// Shepard sums over the fluid neighbours of each wall particle: `f(acc, j, W)` for
    /// every fluid `j`, then `finish(w, acc, sum W)`; results in slot order.
    fn gather<K: Kernel, const P: bool, T: Send + Default>(
        &self,
        p: &Particles,
        grid: &Grid,
        kernel: K,
        term: impl Fn(&mut T, usize, Vec3A, Real) + Sync,
    ) -> Vec<(T, Real)> {
        let support2 = kernel.support() * kernel.support();
        let (x, id) = (&p.x, &p.id);
        self.slots
            .par_iter()
            .with_min_len(64)
            .map(|&w| {
                let w = w as usize;
                let mut acc = T::default();
                let mut sum_w = 0.0;
                grid.for_each_neighbor::<P>(x, x[w], support2, |j, d, r2| {
                    if id[j] < self.fluid {
                        let wj = kernel.w(r2.sqrt());
                        term(&mut acc, j, d, wj);
                        sum_w += wj;
                    }
                });
                (acc, sum_w)
            })
            .collect()
    }

    /// Sets each wall particle's velocity to the no-slip extrapolation `u~_w`, for the
    /// sums of pass 1 and the viscous term of pass 2.
    pub fn extrapolate_velocity<K: Kernel, const P: bool>(
        &self,
        p: &mut Particles,
        grid: &Grid,
        kernel: K,
    ) {
        let u = &p.u;
        let sums = self.gather::<K, P, Vec3A>(p, grid, kernel, |acc, j, _, wj| *acc += u[j] * wj);
        for (&w, (sum_u, sum_w)) in self.slots.iter().zip(sums) {
            let w = w as usize;
            let v = self.velocity_of(p.id[w]);
            p.u[w] = if sum_w > 0.0 {
                2.0 * v - sum_u / sum_w
            } else {
                v
            };
        }
    }

    /// Discards the wall particles' own rates from pass 1, so the constitutive update
    /// leaves their strain at zero.
    pub fn clear_rates(&self, p: &mut Particles) {
        for &w in &self.slots {
            let w = w as usize;
            p.drho[w] = 0.0;
            if !p.eps_e.is_empty() {
                p.strain_rate[w] = Sym3::ZERO;
                p.eps_e[w] = Sym3::ZERO;
            }
            if !p.plastic_rate.is_empty() {
                p.plastic_rate[w] = Sym3::ZERO;
            }
        }
    }

    /// Sets each wall particle's pressure and density from its fluid neighbours (after
    /// the fluid's constitutive update), for pass 2.
    pub fn extrapolate_pressure<K: Kernel, const P: bool>(
        &self,
        p: &mut Particles,
        grid: &Grid,
        kernel: K,
        c: &Coefficients,
    ) {
        let rho = &p.rho;
        let sums = self.gather::<K, P, (Real, Vec3A)>(p, grid, kernel, |acc, j, d, wj| {
            // d = x_w - x_j.
            acc.0 += c.c2 * (rho[j] - c.rho0) * wj;
            acc.1 += d * (rho[j] * wj);
        });
        for (&w, ((sum_p, sum_rd), sum_w)) in self.slots.iter().zip(sums) {
            let w = w as usize;
            let pressure = if sum_w > 0.0 {
                (sum_p + c.gravity.dot(sum_rd)) / sum_w
            } else {
                0.0
            };
            let rho_w = c.rho0 + pressure / c.c2;
            p.rho[w] = rho_w;
            let s = -pressure / (rho_w * rho_w);
            if p.stress_over_rho2.is_empty() {
                p.p_over_rho2[w] = -s;
            } else {
                p.stress_over_rho2[w] = Sym3A::from(Sym3::diagonal(s));
            }
        }
    }

    /// Zeroes the wall particles' accelerations (they move at their set velocity).
    pub fn clear_accelerations(&self, p: &mut Particles) {
        for &w in &self.slots {
            p.a[w as usize] = Vec3A::ZERO;
        }
    }
}
