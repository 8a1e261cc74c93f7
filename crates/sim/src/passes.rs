//! The two neighbour passes of each evaluation, and the per-particle constitutive update
//! between them.
//!
//! 1. [`rates`]: d rho/dt (eq. 3, with model.md's factor-rho fix) and, when elastic, the
//!    strain rate sym(grad u) (eqs. 8-9).
//! 2. [`update_fluid`] / [`update_elastic`]: continuity density, EOS, elastic strain
//!    (eqs. 7, 12 with model.md's k), plastic rate (eq. 11), viscoplastic stress (eq. 13),
//!    folded into one stress tensor per particle.
//! 3. [`momentum`]: eq. 14's four sums (pressure, viscosity, elastic, viscoplastic) in one
//!    pass: pressure, elastic and viscoplastic stresses share the symmetric form
//!    `sum_j m_j (S_i/rho_i^2 + S_j/rho_j^2) . grad_i W_ij`, so they are one tensor sum.
//!
//! Pass 1's sums are gathered per particle in a fixed neighbour order; pass 2 evaluates
//! each pair once and adds its two halves in an order fixed by the grid's layers (see
//! [`momentum`]): results do not depend on the number of threads. Which terms run is chosen by const generics, so a term a
//! scene does not need costs nothing in the pair loop.

use crate::kernel::Kernel;
use crate::neighbors::{Grid, ListBlock, NeighborList, LIST_BLOCK};
use crate::particles::Particles;
use crate::rheology::{plastic_rate, viscoplastic_viscosity};
use crate::tensor::{Sym3, Sym3A};
use crate::Real;
use glam::{Mat3, Vec3A};
use rayon::prelude::*;

/// Material constants in the hot path's precision.
#[derive(Clone, Copy, Debug)]
pub struct Coefficients {
    pub rho0: Real,
    pub c2: Real,
    pub nu: Real,
    pub mu: Real,
    pub k: Real,
    pub yield_strain: Real,
    pub j: Real,
    pub n: Real,
    pub eta1: Real,
    pub rate1: Real,
    pub gravity: Vec3A,
}

/// Minimum work per rayon task: keeps scheduling overhead small for small scenes.
const MIN_LEN: usize = 256;

/// Pass 1: d rho/dt and (if `ELASTIC`) sym(grad u), into `p.drho` and `p.strain_rate`.
///
/// The velocity gradient is eq. 8's sum with the Bonet & Lok (1999) first-order
/// correction: `grad u = (sum_j m_j (u_j - u_i) (x) grad W) (sum_j m_j (x_j - x_i) (x)
/// grad W)^-1`. Departure from model.md: the plain sum is off by the lattice's kernel
/// moment, measured 0.65% in a cubic lattice interior at h = 1.3 dx and much more at a free
/// surface (half the support is empty), where it would create spurious elastic strain; the corrected sum is
/// exact for linear fields. Where the moment matrix is near-singular (fewer than a
/// plane's worth of neighbours) the plain sum is used.
pub fn rates<K: Kernel, const ELASTIC: bool, const PERIODIC: bool>(
    p: &mut Particles,
    grid: &Grid,
    list: &mut NeighborList,
    kernel: K,
) {
    let (x, u, mass, rho) = (&p.x, &p.u, &p.mass, &p.rho);
    let support2 = kernel.support() * kernel.support();
    let body = |i: usize, block: &mut ListBlock| -> (Real, Sym3) {
        let (xi, ui) = (x[i], u[i]);
        let (hi, wrap) = grid.owned_bounds(xi);
        let mut drho = 0.0;
        // Columns of sum_j m_j (u_j - u_i) (x) grad W and sum_j m_j (x_j - x_i) (x) grad W,
        // as SIMD vectors: column b accumulates w * g_b.
        let mut grad_u = [Vec3A::ZERO; 3];
        let mut moment = [Vec3A::ZERO; 3];
        grid.for_each_neighbor::<PERIODIC>(x, xi, support2, |j, d, r2| {
            block.push(j as u32, (j > i && j < hi) || j < wrap);
            let g = d * kernel.grad_over_r(r2.sqrt());
            let du = ui - u[j];
            // Eq. 3: d rho_i/dt = sum_j m_j (u_i - u_j) . grad_i W_ij.
            drho += mass[j] * du.dot(g);
            if ELASTIC {
                // Eq. 8: (grad u)_ab = sum_j m_j/rho_i (u_j - u_i)_a (grad_i W)_b.
                let w = -mass[j] * du;
                let v = -mass[j] * d;
                for b in 0..3 {
                    grad_u[b] += w * g[b];
                    moment[b] += v * g[b];
                }
            }
        });
        let rate = if ELASTIC {
            let inv_rho = 1.0 / rho[i];
            let grad_u = Mat3::from_cols(grad_u[0].into(), grad_u[1].into(), grad_u[2].into());
            let moment = Mat3::from_cols(moment[0].into(), moment[1].into(), moment[2].into());
            // moment / rho_i is the identity for a full, regular neighbourhood.
            if (moment * inv_rho).determinant() > 0.05 {
                Sym3::sym_part(&(grad_u * moment.inverse()))
            } else {
                Sym3::sym_part(&grad_u) * inv_rho
            }
        } else {
            Sym3::ZERO
        };
        (drho, rate)
    };
    const BLOCK_MIN: usize = MIN_LEN / LIST_BLOCK;
    if ELASTIC {
        p.drho
            .par_chunks_mut(LIST_BLOCK)
            .zip(p.strain_rate.par_chunks_mut(LIST_BLOCK))
            .zip(list.blocks_mut())
            .enumerate()
            .with_min_len(BLOCK_MIN)
            .for_each(|(b, ((drho, rate), mut block))| {
                for (l, (drho, rate)) in drho.iter_mut().zip(rate).enumerate() {
                    (*drho, *rate) = body(b * LIST_BLOCK + l, &mut block);
                    block.finish(l);
                }
            });
    } else {
        p.drho
            .par_chunks_mut(LIST_BLOCK)
            .zip(list.blocks_mut())
            .enumerate()
            .with_min_len(BLOCK_MIN)
            .for_each(|(b, (drho, mut block))| {
                for (l, drho) in drho.iter_mut().enumerate() {
                    *drho = body(b * LIST_BLOCK + l, &mut block).0;
                    block.finish(l);
                }
            });
    }
}

/// Update without elasticity: rho += dt d rho/dt, p = c^2 (rho - rho0), store p / rho^2.
pub fn update_fluid(p: &mut Particles, c: &Coefficients, dt: Real) {
    p.rho
        .par_iter_mut()
        .zip(p.drho.par_iter())
        .zip(p.p_over_rho2.par_iter_mut())
        .with_min_len(MIN_LEN)
        .for_each(|((rho, &drho), out)| {
            *rho += dt * drho;
            *out = c.c2 * (*rho - c.rho0) / (*rho * *rho);
        });
}

/// Update with elasticity (and, if `PLASTIC`, plasticity). With the plastic rate R_n of
/// the current strain: epsE_{n+1} = epsE_n + dt (sym(grad u) - R_n) (eqs. 7, 12); then
/// R_{n+1} from epsE_{n+1} (eq. 11), the viscoplastic stress eta(T) R_{n+1} (eq. 13), and
/// the stress tensor S = (-p I + mu epsE + epsP) / rho^2 for the momentum pass. With no
/// flow this makes |dev epsE| - D decay exactly as (1 - k dt)^n (model.md). Returns the
/// largest viscoplastic viscosity eta1 eta(T) of the update (0 without plasticity).
pub fn update_elastic<const PLASTIC: bool>(p: &mut Particles, c: &Coefficients, dt: Real) -> Real {
    let state = p
        .rho
        .par_iter_mut()
        .zip(p.drho.par_iter())
        .zip(p.eps_e.par_iter_mut());
    let out = p
        .strain_rate
        .par_iter()
        .zip(p.stress_over_rho2.par_iter_mut());
    let finish = |rho: &mut Real,
                  drho: Real,
                  eps: &mut Sym3,
                  rate: Sym3,
                  prate: Option<&mut Sym3>,
                  s: &mut Sym3A|
     -> Real {
        *rho += dt * drho;
        let pressure = c.c2 * (*rho - c.rho0);
        let (visco, eta) = match prate {
            Some(r) => {
                *eps += (rate - *r) * dt;
                *r = plastic_rate(eps, c.k, c.yield_strain);
                let eta = viscoplastic_viscosity(r, c.j, c.n, c.eta1, c.rate1);
                (*r * eta, eta)
            }
            None => {
                *eps += rate * dt;
                (Sym3::ZERO, 0.0)
            }
        };
        *s = Sym3A::from((*eps * c.mu + visco + Sym3::diagonal(-pressure)) * (1.0 / (*rho * *rho)));
        eta
    };
    if PLASTIC {
        state
            .zip(out)
            .zip(p.plastic_rate.par_iter_mut())
            .with_min_len(MIN_LEN)
            .map(|((((rho, &drho), eps), (&rate, s)), r)| finish(rho, drho, eps, rate, Some(r), s))
            .reduce(|| 0.0, Real::max)
    } else {
        state
            .zip(out)
            .with_min_len(MIN_LEN)
            .for_each(|(((rho, &drho), eps), (&rate, s))| {
                finish(rho, drho, eps, rate, None, s);
            });
        0.0
    }
}

/// Viscosity discretisations, as const-generic codes.
pub const VISC_NONE: u8 = 0;
pub const VISC_MORRIS: u8 = 1;
pub const VISC_LAPLACIAN: u8 = 2;

/// Pass 2, eq. 14: du/dt into `p.a`. `ELASTIC` selects the tensor stress sum (pressure,
/// elastic and viscoplastic together) over the scalar pressure sum; `VISC` the viscous form.
///
/// Each pair is evaluated once, by its owner `i` (pass 1's [`NeighborList`]): every term
/// of eq. 14 is `m_j F_ij` for particle `i` and `-m_i F_ij` for `j`, with `F_ij` the
/// pair's force per unit mass, `(S_i/rho_i^2 + S_j/rho_j^2) . grad_i W_ij` plus the viscous
/// term (Morris: `2 nu (x_ij . grad_i W_ij) / (rho_i rho_j (r^2 + 0.01 h^2)) u_ij`), so the
/// pass adds `m_j F_ij` to `i` and subtracts `m_i F_ij` from `j`. The z layers of cells are
/// run one colour at a time ([`Grid::layer_colour`]), one task per layer, each layer's
/// particles in order: the writes of concurrent tasks are disjoint and the order of the
/// additions into each particle is fixed by the geometry, not by the threads.
pub fn momentum<K: Kernel, const ELASTIC: bool, const VISC: u8, const PERIODIC: bool>(
    p: &mut Particles,
    grid: &Grid,
    list: &NeighborList,
    kernel: K,
    c: &Coefficients,
) {
    let (x, u, mass, rho) = (&p.x, &p.u, &p.mass, &p.rho);
    let (pr, st) = (&p.p_over_rho2, &p.stress_over_rho2);
    let support2 = kernel.support() * kernel.support();
    let eps_h2 = 0.01 * kernel.h() * kernel.h();
    let n = x.len();
    p.a.par_iter_mut()
        .with_min_len(4 * MIN_LEN)
        .for_each(|a| *a = c.gravity);
    let acc = SharedSlice(p.a.as_mut_ptr(), n);
    let layer = |z: usize| {
        let (hi, wrap) = grid.owned_bounds_of_layer(z);
        for i in grid.layer_range(z) {
            let (xi, ui, rhoi, mi) = (x[i], u[i], rho[i], mass[i]);
            let mut own = Vec3A::ZERO;
            let mut pair = |j: usize, d: Vec3A, r2: Real| {
                let g = d * kernel.grad_over_r(r2.sqrt());
                let mut f = if ELASTIC {
                    (st[i] + st[j]).dot(g)
                } else {
                    -g * (pr[i] + pr[j])
                };
                match VISC {
                    // Morris et al. 1997 (model.md): always dissipative.
                    VISC_MORRIS => {
                        let s = 2.0 * c.nu * d.dot(g) / (rhoi * rho[j] * (r2 + eps_h2));
                        f += (ui - u[j]) * s;
                    }
                    // The paper's literal form, nu m_j (u_j - u_i)/(rho_i rho_j) lap W.
                    VISC_LAPLACIAN => {
                        let s = c.nu * kernel.laplacian(r2.sqrt()) / (rhoi * rho[j]);
                        f += (u[j] - ui) * s;
                    }
                    _ => {}
                }
                own += f * mass[j];
                // SAFETY: j is owned by i, so it lies in layer z or the next one (see
                // `Grid::owned_bounds`); no task running at the same time writes there.
                unsafe { acc.sub(j, f * mi) };
            };
            match list.get(i) {
                Some(js) => {
                    for &j in js {
                        let j = j as usize;
                        let mut d = xi - x[j];
                        if PERIODIC {
                            d = grid.min_image(d);
                        }
                        pair(j, d, d.length_squared());
                    }
                }
                None => grid.for_each_neighbor::<PERIODIC>(x, xi, support2, |j, d, r2| {
                    if (j > i && j < hi) || j < wrap {
                        pair(j, d, r2)
                    }
                }),
            }
            // SAFETY: i is in layer z, written by this task only.
            unsafe { acc.add(i, own) };
        }
    };
    for colour in 0..3 {
        (0..grid.layer_count())
            .into_par_iter()
            .filter(|&z| grid.layer_colour(z) == colour && !grid.layer_range(z).is_empty())
            .for_each(layer);
    }
}

/// The accelerations, written from several tasks at disjoint indices (see [`momentum`]).
#[derive(Clone, Copy)]
struct SharedSlice(*mut Vec3A, usize);

// SAFETY: the tasks that share it write disjoint elements (the layer colouring).
unsafe impl Send for SharedSlice {}
unsafe impl Sync for SharedSlice {}

impl SharedSlice {
    /// `a[k] += v`. Safety: no other thread accesses element `k` meanwhile.
    #[inline(always)]
    unsafe fn add(self, k: usize, v: Vec3A) {
        assert!(k < self.1);
        unsafe { *self.0.add(k) += v };
    }
    /// `a[k] -= v`. Safety: as [`SharedSlice::add`].
    #[inline(always)]
    unsafe fn sub(self, k: usize, v: Vec3A) {
        assert!(k < self.1);
        unsafe { *self.0.add(k) -= v };
    }
}
