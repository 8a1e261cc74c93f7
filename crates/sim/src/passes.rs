//! The two neighbour passes of each evaluation, and the per-particle constitutive update
//! between them.
//!
//! 1. [`rates`]: d rho/dt (eq. 3, with model.md's factor-rho fix) and, when elastic, the
//!    strain rate sym(grad u) (eqs. 8-9); it also builds pass 2's neighbour lists.
//! 2. [`update_fluid`] / [`update_elastic`]: continuity density, EOS, elastic strain
//!    (eqs. 7, 12 with model.md's k), plastic rate (eq. 11), viscoplastic stress (eq. 13),
//!    folded into one stress tensor per particle.
//! 3. [`momentum`]: eq. 14's four sums (pressure, viscosity, elastic, viscoplastic) in one
//!    pass: pressure, elastic and viscoplastic stresses share the symmetric form
//!    `sum_j m_j (S_i/rho_i^2 + S_j/rho_j^2) . grad_i W_ij`, so they are one tensor sum.
//!
//! Both passes evaluate each pair once, by its owner, and add its two halves in an order
//! fixed by the grid's layers (see [`rates`] and [`momentum`]): results do not depend on the
//! number of threads. Which terms run is
//! chosen by const generics, so a term a scene does not need costs nothing in the pair
//! loop. The pair arithmetic runs on [`LANES`] neighbours at once.

use crate::kernel::Kernel;
use crate::neighbors::{neighbor, Grid, NeighborList, RateSums};
use crate::particles::Particles;
use crate::rheology::{plastic_rate, viscoplastic_viscosity};
use crate::tensor::{Sym3, Sym3A};
use crate::Real;
use glam::{Mat3, Vec3A};
use rayon::prelude::*;
use wide::f32x4;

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
/// The same for loops of a few instructions a particle (fills).
const FILL_MIN_LEN: usize = 4096;

/// Pass 1: d rho/dt and (if `ELASTIC`) sym(grad u), into `p.drho` and `p.strain_rate`;
/// and the owned neighbour lists for pass 2, into `list`.
///
/// The velocity gradient is eq. 8's sum with the Bonet & Lok (1999) first-order
/// correction: `grad u = (sum_j m_j (u_j - u_i) (x) grad W) (sum_j m_j (x_j - x_i) (x)
/// grad W)^-1`. Departure from model.md: the plain sum is off by the lattice's kernel
/// moment, measured 0.65% in a cubic lattice interior at h = 1.3 dx and much more at a free
/// surface (half the support is empty), where it would create spurious elastic strain; the corrected sum is
/// exact for linear fields. Where the moment matrix is near-singular (fewer than a
/// plane's worth of neighbours) the plain sum is used.
///
/// Each pair is evaluated once, by its owner, as in [`momentum`]: every pair term of the
/// three sums is `m_j Q_ij` for `i` and `m_i Q_ij` for `j` (`Q` is `(u_i - u_j) . grad_i
/// W_ij` for d rho/dt, `(u_j - u_i) (x) grad_i W_ij` and `(x_j - x_i) (x) grad_i W_ij`
/// for the gradient and the moment; the pair's two grad W and two differences change
/// sign together), so the owner adds one half to itself and the other to `j`, the
/// layers run one colour at a time. Only the owned half of the candidates is tested.
pub fn rates<K: Kernel, const ELASTIC: bool, const PERIODIC: bool>(
    p: &mut Particles,
    grid: &Grid,
    list: &mut NeighborList,
    kernel: K,
) {
    let n = p.len();
    let support2 = kernel.support() * kernel.support();
    let (lists, sums) = list.layers_mut(ELASTIC);
    if !ELASTIC {
        p.drho
            .par_iter_mut()
            .with_min_len(FILL_MIN_LEN)
            .for_each(|d| *d = 0.0);
    }
    {
        let (x, u, mass) = (&p.x, &p.u, &p.mass);
        let drho = SharedSlice(p.drho.as_mut_ptr(), n);
        let acc = SharedSlice(sums.as_mut_ptr(), sums.len());
        let layer = |z: usize| {
            let bounds = grid.owned_bounds_of_layer(z);
            // SAFETY: one task per layer, and layers are disjoint.
            let mut block = unsafe { lists.layer(grid.layer_range(z)) };
            // The owned neighbours of one particle, in chunks of BUF (one, but for very
            // large smoothing ratios).
            let mut js = [0u32; BUF];
            for i in grid.layer_range(z) {
                let xi = x[i];
                let ctx = PairCtx {
                    i,
                    xi,
                    ui: u[i],
                    mi: mass[i],
                    x,
                    u,
                    mass,
                    grid,
                    drho,
                    acc,
                };
                let mut own = PairSums([f32x4::ZERO; 16]);
                // The range filter first, then the sums: the filter loop holds no sums.
                let mut k = 0;
                grid.for_each_owned_neighbor::<PERIODIC>(x, i, xi, bounds, support2, |j, _| {
                    if k < BUF {
                        js[k] = j as u32;
                    }
                    k += 1;
                });
                if k <= BUF {
                    own.add::<K, ELASTIC, PERIODIC>(&js[..k], &ctx, kernel);
                    block.set(i, &js[..k]);
                } else {
                    // More than BUF: a second scan sums them BUF at a time (pass 2 scans
                    // the grid for this particle too).
                    block.overflow(i);
                    k = 0;
                    grid.for_each_owned_neighbor::<PERIODIC>(x, i, xi, bounds, support2, |j, _| {
                        js[k] = j as u32;
                        k += 1;
                        if k == BUF {
                            own.add::<K, ELASTIC, PERIODIC>(&js, &ctx, kernel);
                            k = 0;
                        }
                    });
                    own.add::<K, ELASTIC, PERIODIC>(&js[..k], &ctx, kernel);
                }
                // SAFETY: i is in layer z, written by this task only.
                unsafe { own.store::<ELASTIC>(&ctx) };
            }
        };
        for colour in 0..grid.colour_count() {
            (0..grid.layer_count())
                .into_par_iter()
                .filter(|&z| grid.layer_colour(z) == colour && !grid.layer_range(z).is_empty())
                .for_each(|z| vex(|| layer(z)));
        }
    }
    if ELASTIC {
        p.drho
            .par_iter_mut()
            .zip(p.strain_rate.par_iter_mut())
            .zip(p.rho.par_iter())
            .zip(sums.par_iter())
            .with_min_len(4 * MIN_LEN)
            .for_each(|(((drho, rate), &rho), s)| {
                let s: [Real; 16] = std::array::from_fn(|k| s[k / 4].as_array_ref()[k % 4]);
                *drho = s[0];
                let inv_rho = 1.0 / rho;
                // s[1 + 3 b + a] sums the row a, column b entry.
                let grad_u = Mat3::from_cols_array(&std::array::from_fn(|k| s[1 + k]));
                let [xx, yy, zz, xy, xz, yz] = std::array::from_fn(|k| s[10 + k]);
                let moment = Mat3::from_cols_array(&[xx, xy, xz, xy, yy, yz, xz, yz, zz]);
                // moment / rho_i is the identity for a full, regular neighbourhood.
                *rate = if (moment * inv_rho).determinant() > 0.05 {
                    Sym3::sym_part(&(grad_u * moment.inverse()))
                } else {
                    Sym3::sym_part(&grad_u) * inv_rho
                };
            });
    }
}

/// Runs `f` compiled for AVX2 where the CPU has it, else as it is. Only the instruction
/// encoding changes (VEX: three operands, fewer register copies and spills; measured 17%
/// fewer instructions per step): `f` does the same operations in the same order, and LLVM
/// fuses no `a * b + c` into an FMA without a flag Rust never sets, so results are
/// bit-identical either way. `f` is inlined into the AVX2 function (a closure with one
/// call site).
#[inline(always)]
fn vex<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2")]
        unsafe fn with_avx2<R>(f: impl FnOnce() -> R) -> R {
            f()
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2.
            return unsafe { with_avx2(f) };
        }
    }
    f()
}

/// SIMD width of the pair loops: pair quantities are computed for `LANES` neighbours at
/// once (`wide::f32x4`, an SSE register on x86_64) and summed per lane; the lanes are
/// added in a fixed order at the end.
pub const LANES: usize = 4;
/// Owned neighbours pass 1 buffers per particle before it sums them (a multiple of
/// `LANES`; about 33 at h = 1.3 dx).
const BUF: usize = 256;

/// Four vectors as the lanes of three: `[v0, v1, v2, v3]` to `(x, y, z)`, lane `l` from `v_l`.
#[inline(always)]
fn transpose3(v: [Vec3A; LANES]) -> [f32x4; 3] {
    let [a, b, c, _] = f32x4::transpose(v.map(|v| f32x4::new(v.extend(0.0).to_array())));
    [a, b, c]
}

/// Three lane vectors back to four vectors: lane `l` of `(x, y, z)` to vector `l`.
#[inline(always)]
fn untranspose3(v: [f32x4; 3]) -> [Vec3A; LANES] {
    f32x4::transpose([v[0], v[1], v[2], f32x4::ZERO])
        .map(|v| Vec3A::from_vec4(glam::Vec4::from_array(v.to_array())))
}

/// What pass 1's pair sums of particle `i` read and write.
struct PairCtx<'a> {
    i: usize,
    xi: Vec3A,
    ui: Vec3A,
    mi: Real,
    x: &'a [Vec3A],
    u: &'a [Vec3A],
    mass: &'a [Real],
    grid: &'a Grid,
    /// d rho/dt, written directly when not elastic.
    drho: SharedSlice<Real>,
    /// The [`RateSums`] when elastic.
    acc: SharedSlice<RateSums>,
}

/// Pass 1's per-lane sums of the owner `i`, in the order of [`RateSums`] (d rho/dt, grad
/// u, moment); only the first when not elastic.
struct PairSums([f32x4; 16]);

impl PairSums {
    /// Adds the sums over the owned neighbours `js` of `c.i`, `LANES` at a time; their other
    /// halves are scattered to the neighbours. A short last group is padded with the
    /// particle itself (zero separation: zero terms), whose lanes are not scattered.
    #[inline(always)]
    fn add<K: Kernel, const ELASTIC: bool, const PERIODIC: bool>(
        &mut self,
        js: &[u32],
        c: &PairCtx,
        kernel: K,
    ) {
        let sums = self;
        let (x, u, mass) = (c.x, c.u, c.mass);
        let mi = f32x4::splat(c.mi);
        for group in js.chunks(LANES) {
            let idx: [usize; LANES] =
                std::array::from_fn(|l| group.get(l).map_or(c.i, |&j| j as usize));
            debug_assert!(idx
                .iter()
                .all(|&j| j < x.len() && j < u.len() && j < mass.len()));
            // SAFETY: the indices come from the grid's sorted range of particles (or are
            // the particle itself), all below the length of each array read here.
            let get = |v: &[Vec3A], j: usize| unsafe { *v.get_unchecked(j) };
            let d = transpose3(idx.map(|j| {
                let d = c.xi - get(x, j);
                if PERIODIC {
                    c.grid.min_image(d)
                } else {
                    d
                }
            }));
            let du = transpose3(idx.map(|j| c.ui - get(u, j)));
            // SAFETY: as `get`.
            let m = f32x4::new(idx.map(|j| unsafe { *mass.get_unchecked(j) }));
            let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            let gr = kernel.grad_over_r4(r2.sqrt());
            let g = [d[0] * gr, d[1] * gr, d[2] * gr];
            // Eq. 3: d rho_i/dt = sum_j m_j (u_i - u_j) . grad_i W_ij.
            let q = du[0] * g[0] + du[1] * g[1] + du[2] * g[2];
            sums.0[0] += m * q;
            if ELASTIC {
                // Eq. 8: (grad u)_ab = sum_j m_j/rho_i (u_j - u_i)_a (grad_i W)_b; and the
                // moment sum_j m_j (x_j - x_i)_a (grad_i W)_b. Each with the mass folded
                // into the first factor, once for i (m_j) and once for j (m_i).
                let mut other = [f32x4::ZERO; 16];
                other[0] = mi * q;
                for (mass, s) in [(m, &mut sums.0), (mi, &mut other)] {
                    let w = [-mass * du[0], -mass * du[1], -mass * du[2]];
                    let v = [-mass * d[0], -mass * d[1], -mass * d[2]];
                    for b in 0..3 {
                        for a in 0..3 {
                            s[1 + 3 * b + a] += w[a] * g[b];
                        }
                    }
                    s[10] += v[0] * g[0];
                    s[11] += v[1] * g[1];
                    s[12] += v[2] * g[2];
                    s[13] += v[0] * g[1];
                    s[14] += v[0] * g[2];
                    s[15] += v[1] * g[2];
                }
                // Lane l of each group of four to the neighbour of lane l.
                let t: [[f32x4; 4]; 4] = std::array::from_fn(|b| {
                    f32x4::transpose(std::array::from_fn(|r| other[4 * b + r]))
                });
                for (l, &j) in group.iter().enumerate() {
                    // SAFETY: j is owned by i, so it lies in layer z or the next one
                    // (see `Grid::owned_bounds`); no task running meanwhile writes there.
                    unsafe {
                        c.acc
                            .add_sums(j as usize, [t[0][l], t[1][l], t[2][l], t[3][l]])
                    };
                }
            } else {
                let other = (mi * q).to_array();
                for (&j, &o) in group.iter().zip(&other) {
                    // SAFETY: as above.
                    unsafe { c.drho.add(j as usize, o) };
                }
            }
        }
    }

    /// Adds the owner's sums (lanes in a fixed order) to its [`RateSums`], or its
    /// d rho/dt. Safety: no other task accesses particle `c.i` meanwhile.
    #[inline(always)]
    unsafe fn store<const ELASTIC: bool>(&self, c: &PairCtx) {
        if ELASTIC {
            let v: [f32x4; 4] = std::array::from_fn(|b| {
                let [l0, l1, l2, l3] = f32x4::transpose(std::array::from_fn(|r| self.0[4 * b + r]));
                (l0 + l2) + (l1 + l3)
            });
            unsafe { c.acc.add_sums(c.i, v) };
        } else {
            unsafe { c.drho.add(c.i, lane_sum(self.0[0])) };
        }
    }
}

/// The lanes of a per-lane sum, added in a fixed order.
#[inline(always)]
fn lane_sum(v: f32x4) -> Real {
    let v = v.to_array();
    (v[0] + v[2]) + (v[1] + v[3])
}

/// Update without elasticity: rho += dt d rho/dt, p = c^2 (rho - rho0), store p / rho^2.
pub fn update_fluid(p: &mut Particles, c: &Coefficients, dt: Real) {
    p.rho
        .par_iter_mut()
        .zip(p.drho.par_iter())
        .zip(p.p_over_rho2.par_iter_mut())
        .with_min_len(FILL_MIN_LEN)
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
        .with_min_len(FILL_MIN_LEN)
        .for_each(|a| *a = c.gravity);
    let acc = SharedSlice(p.a.as_mut_ptr(), n);
    let layer = |z: usize| {
        let (hi, wrap) = grid.owned_bounds_of_layer(z);
        for i in grid.layer_range(z) {
            let (xi, ui, rhoi, mi) = (x[i], u[i], rho[i], mass[i]);
            let (sti, pri) = if ELASTIC {
                (st[i], 0.0)
            } else {
                (Sym3A::ZERO, pr[i])
            };
            let mut own = [f32x4::ZERO; 3];
            // The owned pairs `js`, LANES at a time; a short group is padded with the
            // particle itself (zero separation: zero terms), whose lanes are not written.
            let mut pairs = |js: &[u32]| {
                for group in js.chunks(LANES) {
                    let idx: [usize; LANES] =
                        std::array::from_fn(|l| group.get(l).map_or(i, |&j| j as usize));
                    debug_assert!(idx.iter().all(|&j| j < n));
                    // SAFETY: every index is below n, the length of each particle array
                    // read here (the list holds sorted indices of this step's particles).
                    let get = |v: &[Vec3A], j: usize| unsafe { *v.get_unchecked(j) };
                    let gets = |v: &[Real], j: usize| unsafe { *v.get_unchecked(j) };
                    let d = transpose3(idx.map(|j| {
                        let d = xi - get(x, j);
                        if PERIODIC {
                            grid.min_image(d)
                        } else {
                            d
                        }
                    }));
                    let du = transpose3(idx.map(|j| ui - get(u, j)));
                    let m = f32x4::new(idx.map(|j| gets(mass, j)));
                    let rho_j = f32x4::new(idx.map(|j| gets(rho, j)));
                    let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                    let gr = kernel.grad_over_r4(r2.sqrt());
                    let g = [d[0] * gr, d[1] * gr, d[2] * gr];
                    let mut f = if ELASTIC {
                        // SAFETY: as `get`; `st` has one entry per particle when elastic.
                        let get_s = |j: usize| unsafe { *st.get_unchecked(j) };
                        // (S_i + S_j) . g, with S = (xx, yy, zz, xy, xz, yz).
                        let [xx, yy, zz] = transpose3(idx.map(|j| sti.diag + get_s(j).diag));
                        let [xy, xz, yz] = transpose3(idx.map(|j| sti.off + get_s(j).off));
                        [
                            xx * g[0] + xy * g[1] + xz * g[2],
                            xy * g[0] + yy * g[1] + yz * g[2],
                            xz * g[0] + yz * g[1] + zz * g[2],
                        ]
                    } else {
                        let q = -f32x4::new(idx.map(|j| pri + gets(pr, j)));
                        [g[0] * q, g[1] * q, g[2] * q]
                    };
                    let rr = f32x4::splat(rhoi) * rho_j;
                    match VISC {
                        // Morris et al. 1997 (model.md): always dissipative.
                        VISC_MORRIS => {
                            let dg = d[0] * g[0] + d[1] * g[1] + d[2] * g[2];
                            let v =
                                f32x4::splat(2.0 * c.nu) * dg / (rr * (r2 + f32x4::splat(eps_h2)));
                            for a in 0..3 {
                                f[a] += du[a] * v;
                            }
                        }
                        // The paper's literal form, nu m_j (u_j - u_i)/(rho_i rho_j) lap W.
                        VISC_LAPLACIAN => {
                            let v = f32x4::splat(-c.nu) * kernel.laplacian4(r2.sqrt()) / rr;
                            for a in 0..3 {
                                f[a] += du[a] * v;
                            }
                        }
                        _ => {}
                    }
                    for a in 0..3 {
                        own[a] += f[a] * m;
                    }
                    let mi = f32x4::splat(mi);
                    let out = untranspose3([f[0] * mi, f[1] * mi, f[2] * mi]);
                    for (&j, &v) in group.iter().zip(&out) {
                        // SAFETY: j is owned by i, so it lies in layer z or the next one
                        // (see `Grid::owned_bounds`); no task running meanwhile writes there.
                        unsafe { acc.sub(j as usize, v) };
                    }
                }
            };
            match list.get(i) {
                Some(offsets) => {
                    let mut buf = [0u32; 16 * LANES];
                    for chunk in offsets.chunks(buf.len()) {
                        for (j, &d) in buf.iter_mut().zip(chunk) {
                            *j = neighbor(i, d, n) as u32;
                        }
                        pairs(&buf[..chunk.len()]);
                    }
                }
                None => {
                    // More owned neighbours than the list had room for: from the grid.
                    let mut buf = [0u32; 16 * LANES];
                    let mut k = 0;
                    grid.for_each_neighbor::<PERIODIC>(x, xi, support2, |j, _, _| {
                        if (j > i && j < hi) || j < wrap {
                            buf[k] = j as u32;
                            k += 1;
                            if k == buf.len() {
                                pairs(&buf);
                                k = 0;
                            }
                        }
                    });
                    pairs(&buf[..k]);
                }
            }
            let own = Vec3A::new(lane_sum(own[0]), lane_sum(own[1]), lane_sum(own[2]));
            // SAFETY: i is in layer z, written by this task only.
            unsafe { acc.add(i, own) };
        }
    };
    for colour in 0..grid.colour_count() {
        (0..grid.layer_count())
            .into_par_iter()
            .filter(|&z| grid.layer_colour(z) == colour && !grid.layer_range(z).is_empty())
            .for_each(|z| vex(|| layer(z)));
    }
}

/// Per-particle values written from several tasks at disjoint indices (see [`momentum`]).
struct SharedSlice<T>(*mut T, usize);

impl<T> Clone for SharedSlice<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for SharedSlice<T> {}

// SAFETY: the tasks that share it write disjoint elements (the layer colouring).
unsafe impl<T: Send> Send for SharedSlice<T> {}
unsafe impl<T: Send> Sync for SharedSlice<T> {}

impl<T: Copy + std::ops::AddAssign + std::ops::SubAssign> SharedSlice<T> {
    /// `a[k] += v`. Safety: no other thread accesses element `k` meanwhile.
    #[inline(always)]
    unsafe fn add(self, k: usize, v: T) {
        assert!(k < self.1);
        unsafe { *self.0.add(k) += v };
    }
    /// `a[k] -= v`. Safety: as [`SharedSlice::add`].
    #[inline(always)]
    unsafe fn sub(self, k: usize, v: T) {
        assert!(k < self.1);
        unsafe { *self.0.add(k) -= v };
    }
}

impl SharedSlice<RateSums> {
    /// `a[k] += v`, vector by vector. Safety: as [`SharedSlice::add`].
    #[inline(always)]
    unsafe fn add_sums(self, k: usize, v: RateSums) {
        assert!(k < self.1);
        let a = unsafe { &mut *self.0.add(k) };
        for (a, v) in a.iter_mut().zip(v) {
            *a += v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::CubicSpline;
    use crate::particles::{Scratch, Terms};

    /// A jittered 9 x 9 x 9 lattice with varied velocities, densities and stresses, sorted
    /// by the grid.
    fn cloud() -> (Particles, Grid, CubicSpline, Coefficients) {
        let (side, dx, h) = (9usize, 0.1f32, 0.13f32);
        let n = side * side * side;
        let terms = Terms {
            elastic: true,
            plastic: false,
            viscous: true,
        };
        let mut p = Particles::with_terms(n, terms);
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        };
        for i in 0..n {
            let (a, b, c) = (i % side, (i / side) % side, i / (side * side));
            p.x[i] = Vec3A::new(a as f32, b as f32, c as f32) * dx
                + Vec3A::new(rnd(), rnd(), rnd()) * (0.3 * dx)
                + Vec3A::splat(0.2);
            p.u[i] = Vec3A::new(rnd(), rnd(), rnd());
            p.mass[i] = 1e-3 * (1.0 + 0.2 * rnd());
            p.rho[i] = 1.0 + 0.1 * rnd();
        }
        let mut grid = Grid::new(Vec3A::ZERO, Vec3A::splat(1.4), 2.0 * h, n);
        grid.sort(&p.x).unwrap();
        let perm = grid.permutation(n).to_vec();
        p.permute(&perm, &mut Scratch::default());
        grid.store_positions(&p.x);
        for i in 0..n {
            let t = Sym3 {
                xx: rnd(),
                yy: rnd(),
                zz: rnd(),
                xy: rnd(),
                xz: rnd(),
                yz: rnd(),
            };
            p.stress_over_rho2[i] = Sym3A::from(t);
        }
        let c = Coefficients {
            rho0: 1.0,
            c2: 1.0,
            nu: 0.7,
            mu: 1.0,
            k: 0.0,
            yield_strain: 0.0,
            j: 0.0,
            n: 1.0,
            eta1: 0.0,
            rate1: 1.0,
            gravity: Vec3A::new(0.0, -9.81, 0.0),
        };
        (p, grid, CubicSpline::new(h), c)
    }

    /// Pass 2's accelerations with `slots` list slots per particle; and whether a list
    /// overflowed (so the grid fallback ran).
    fn accelerations(slots: usize) -> (Vec<Vec3A>, bool) {
        let (mut p, grid, k, c) = cloud();
        let mut list = NeighborList::new(p.len(), slots);
        let stress = p.stress_over_rho2.clone();
        rates::<CubicSpline, true, false>(&mut p, &grid, &mut list, k);
        p.stress_over_rho2 = stress;
        momentum::<CubicSpline, true, VISC_MORRIS, false>(&mut p, &grid, &list, k, &c);
        let overflowed = (0..p.len()).any(|i| list.get(i).is_none());
        (p.a, overflowed)
    }

    /// Each pair once, scattered to both particles, against eq. 14 summed over every
    /// neighbour of every particle directly, in f64 (the independent reference); and the
    /// grid fallback of an overflowing list giving the very same result as the list.
    #[test]
    fn momentum_pass_matches_the_direct_double_sum() {
        let (p, _, k, c) = cloud();
        let (a, overflowed) = accelerations(NeighborList::slots_for(1.3));
        assert!(!overflowed);
        let eps_h2 = 0.01 * (k.h() as f64).powi(2);
        let mut worst = 0.0f64;
        let mut scale = 0.0f64;
        for (i, ai) in a.iter().enumerate() {
            let mut want = c.gravity.as_dvec3();
            for j in 0..p.len() {
                let d = (p.x[i] - p.x[j]).as_dvec3();
                let r = d.length();
                if j == i || r >= k.support() as f64 {
                    continue;
                }
                let g = d * k.grad_over_r(r as f32) as f64;
                let (si, sj) = (p.stress_over_rho2[i], p.stress_over_rho2[j]);
                let s = |t: Sym3A| {
                    let (dg, o) = (t.diag.as_dvec3(), t.off.as_dvec3());
                    glam::DMat3::from_cols_array(&[dg.x, o.x, o.y, o.x, dg.y, o.z, o.y, o.z, dg.z])
                };
                let mj = p.mass[j] as f64;
                want += (s(si) + s(sj)) * g * mj;
                let du = (p.u[i] - p.u[j]).as_dvec3();
                let rr = p.rho[i] as f64 * p.rho[j] as f64;
                want += du * (2.0 * c.nu as f64 * mj * d.dot(g) / (rr * (r * r + eps_h2)));
            }
            worst = worst.max((ai.as_dvec3() - want).length());
            scale = scale.max(want.length());
        }
        // Measured: 2.92e-5 of 185.8 (1.6e-7, f32 round-off); 1.5x that.
        assert!(worst < 2.4e-7 * scale, "worst {worst} of {scale}");
        // Two slots per particle on average: the lists overflow and pass 2 scans the grid.
        let (b, overflowed) = accelerations(2);
        assert!(overflowed);
        assert_eq!(a, b);
    }
}
