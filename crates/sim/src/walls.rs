//! Wall particles: solid boundaries made of fixed particles that move at a set velocity
//! and take part in the fluid's sums (Adami, Hu & Adams 2012, "A generalized wall
//! boundary condition for smoothed particle hydrodynamics", J. Comput. Phys. 231).
//!
//! model.md has no solid boundary besides the floor plane; the floor's clamp (put a
//! particle back on the plane, remove its normal velocity) leaves the particles next to it
//! with half a neighbourhood, which carries no pressure (a hydrostatic column came out
//! 250% off) and no wall shear (no-slip is impossible). Wall particles fill that half.
//! Pass 1 (continuity and grad u) sees a wall particle moving at the wall's set velocity
//! `v_w`. Between the fluid's constitutive update and pass 2, every wall particle `w` gets
//! from its fluid neighbours `f` (Shepard-weighted by `W_wf`, one neighbour scan):
//!
//! - the no-slip velocity `u~_w = 2 v_w - sum_f u_f W_wf / sum_f W_wf`: the velocity
//!   interpolated halfway between the fluid and the wall particles is then the wall's own.
//!   Only the viscous term of pass 2 reads it. (Measured: with `u~_w` in continuity too,
//!   the fluid is compressed against a wall twice over; a hydrostatic column's bottom layer
//!   came out 3.5% high instead of 0.7%.)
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
pub(crate) struct Walls {
    /// Number of fluid particles; a particle with `id >= fluid` is a wall particle.
    pub fluid: u32,
    /// Set velocity of each wall particle, by `id - fluid` (m/s).
    pub velocity: Vec<Vec3A>,
    /// Sorted slots of the wall particles, refreshed after each sort.
    slots: Vec<u32>,
}

impl Walls {
    pub(crate) fn new(fluid: u32, velocity: Vec<Vec3A>) -> Walls {
        Walls {
            fluid,
            velocity,
            slots: Vec::new(),
        }
    }

    pub(crate) fn len(&self) -> usize {
        self.velocity.len()
    }

    /// Whether the particle of original index `id` is a wall particle.
    #[inline]
    pub(crate) fn is_wall(&self, id: u32) -> bool {
        id >= self.fluid
    }

    /// The set velocity of the particle `id`, a wall particle.
    #[inline]
    pub(crate) fn velocity_of(&self, id: u32) -> Vec3A {
        self.velocity[(id - self.fluid) as usize]
    }

    /// Finds the wall particles' slots in the sorted order `id`.
    pub(crate) fn refresh(&mut self, id: &[u32]) {
        self.slots.clear();
        let fluid = self.fluid;
        self.slots.extend(
            id.iter()
                .enumerate()
                .filter(|&(_, &i)| i >= fluid)
                .map(|(k, _)| k as u32),
        );
    }

    /// Discards the wall particles' own rates from pass 1, so the constitutive update
    /// leaves their strain at zero.
    pub(crate) fn clear_rates(&self, p: &mut Particles) {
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

    /// After the fluid's constitutive update, before pass 2: sets each wall particle's
    /// no-slip velocity `u~_w`, pressure and density from its fluid neighbours, in one
    /// neighbour scan (Shepard sums over the fluid particles within the support).
    pub(crate) fn extrapolate<K: Kernel, const P: bool>(
        &self,
        p: &mut Particles,
        grid: &Grid,
        kernel: K,
        c: &Coefficients,
    ) {
        #[derive(Default)]
        struct Sums {
            u: Vec3A,
            p: Real,
            rho_d: Vec3A,
            w: Real,
        }
        let support2 = kernel.support() * kernel.support();
        let (x, u, rho, id) = (&p.x, &p.u, &p.rho, &p.id);
        let sums: Vec<Sums> = self
            .slots
            .par_iter()
            .with_min_len(64)
            .map(|&w| {
                let mut s = Sums::default();
                grid.for_each_neighbor::<P>(x, x[w as usize], support2, |j, d, r2| {
                    if id[j] < self.fluid {
                        // d = x_w - x_j.
                        let wj = kernel.w(r2.sqrt());
                        s.u += u[j] * wj;
                        s.p += c.c2 * (rho[j] - c.rho0) * wj;
                        s.rho_d += d * (rho[j] * wj);
                        s.w += wj;
                    }
                });
                s
            })
            .collect();
        for (&w, s) in self.slots.iter().zip(sums) {
            let w = w as usize;
            let v = self.velocity_of(p.id[w]);
            let (velocity, pressure) = if s.w > 0.0 {
                (2.0 * v - s.u / s.w, (s.p + c.gravity.dot(s.rho_d)) / s.w)
            } else {
                (v, 0.0)
            };
            p.u[w] = velocity;
            let rho_w = c.rho0 + pressure / c.c2;
            p.rho[w] = rho_w;
            let stress = -pressure / (rho_w * rho_w);
            if p.stress_over_rho2.is_empty() {
                p.p_over_rho2[w] = -stress;
            } else {
                p.stress_over_rho2[w] = Sym3A::from(Sym3::diagonal(stress));
            }
        }
    }

    /// Zeroes the wall particles' accelerations (they move at their set velocity).
    pub(crate) fn clear_accelerations(&self, p: &mut Particles) {
        for &w in &self.slots {
            p.a[w as usize] = Vec3A::ZERO;
        }
    }
}
