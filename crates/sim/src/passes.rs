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
//! Sums are gathered per particle in a fixed neighbour order, so results do not depend
//! on the number of threads. Which terms run is chosen by const generics, so a term a
//! scene does not need costs nothing in the pair loop.

use crate::kernel::Kernel;
use crate::neighbors::{Grid, NeighborList};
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
    let body =
        |i: usize, count: &mut u32, (slot, grads): (&mut [u32], &mut [Real])| -> (Real, Sym3) {
            let (xi, ui) = (x[i], u[i]);
            let mut drho = 0.0;
            // Columns of sum_j m_j (u_j - u_i) (x) grad W and sum_j m_j (x_j - x_i) (x) grad W,
            // as SIMD vectors: column b accumulates w * g_b.
            let mut grad_u = [Vec3A::ZERO; 3];
            let mut moment = [Vec3A::ZERO; 3];
            let mut n = 0usize;
            grid.for_each_neighbor::<PERIODIC>(x, xi, support2, |j, d, r2| {
                let gr = kernel.grad_over_r(r2.sqrt());
                if n < slot.len() {
                    slot[n] = j as u32;
                    grads[n] = gr;
                }
                n += 1;
                let g = d * gr;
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
            *count = n as u32;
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
    if ELASTIC {
        p.drho
            .par_iter_mut()
            .zip(p.strain_rate.par_iter_mut())
            .zip(list.slots_mut())
            .enumerate()
            .with_min_len(MIN_LEN)
            .for_each(|(i, ((drho, rate), (count, slot)))| (*drho, *rate) = body(i, count, slot));
    } else {
        p.drho
            .par_iter_mut()
            .zip(list.slots_mut())
            .enumerate()
            .with_min_len(MIN_LEN)
            .for_each(|(i, (drho, (count, slot)))| *drho = body(i, count, slot).0);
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
    p.a.par_iter_mut()
        .enumerate()
        .with_min_len(MIN_LEN)
        .for_each(|(i, a)| {
            let (xi, ui, rhoi) = (x[i], u[i], rho[i]);
            let mut acc = Vec3A::ZERO;
            let mut visc = Vec3A::ZERO;
            let mut pair = |j: usize, d: Vec3A, r2: Real, gr: Real| {
                let g = d * gr;
                let mj = mass[j];
                if ELASTIC {
                    acc += (st[i] + st[j]).dot(g) * mj;
                } else {
                    acc -= g * (mj * (pr[i] + pr[j]));
                }
                match VISC {
                    // Morris et al. 1997 (model.md): always dissipative.
                    VISC_MORRIS => {
                        let f = 2.0 * mj * d.dot(g) / (rho[j] * (r2 + eps_h2));
                        visc += (ui - u[j]) * f;
                    }
                    // The paper's literal form, nu m_j (u_j - u_i)/(rho_i rho_j) lap W.
                    VISC_LAPLACIAN => {
                        visc += (u[j] - ui) * (mj * kernel.laplacian(r2.sqrt()) / rho[j])
                    }
                    _ => {}
                }
            };
            match list.get(i) {
                Some((js, grads)) => {
                    for (&j, &gr) in js.iter().zip(grads) {
                        let mut d = xi - x[j as usize];
                        if PERIODIC {
                            d = grid.min_image(d);
                        }
                        pair(j as usize, d, d.length_squared(), gr);
                    }
                }
                None => grid.for_each_neighbor::<PERIODIC>(x, xi, support2, |j, d, r2| {
                    pair(j, d, r2, kernel.grad_over_r(r2.sqrt()))
                }),
            }
            *a = acc + visc * (c.nu / rhoi) + c.gravity;
        });
}
