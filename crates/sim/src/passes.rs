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
//! loop. The pair arithmetic runs on several neighbours at once (the lanes of
//! [`lanes::Lanes`]: 8 with fused multiply-adds where the CPU has AVX2 and FMA, in AVX-512's
//! 32 registers where it has those too, else 4).

mod lanes;
mod schedule;

use crate::kernel::Kernel;
use crate::neighbors::{
    decode_into, Grid, LayerLists, ListBlock, NeighborList, PairRecord, RateSums,
};
use crate::particles::Particles;
use crate::rheology::{plastic_rate, viscoplastic_viscosity};
use crate::tensor::{Sym3, Sym3A};
use crate::Real;
use glam::{Mat3, Vec3A};
use lanes::{for_each_layer, Lanes, LayerPass};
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
/// The same for loops of a few instructions a particle (fills).
const FILL_MIN_LEN: usize = 4096;
/// Owned neighbours pass 1 buffers per particle before it sums them (a multiple of every
/// lane count; about 33 at h = 1.3 dx).
const BUF: usize = 256;
/// The most lanes of any [`Lanes`] width.
const MAX_LANES: usize = 8;
/// Owned neighbours pass 2 decodes from the list at a time (a multiple of every lane count).
const CHUNK: usize = 64;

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
/// sign together), so the owner computes `Q` once, adds `m_j Q` to itself and `m_i Q` to
/// `j`, the layers running one colour at a time. Only the owned half of the candidates is
/// tested.
///
/// The lists are Verlet lists: when `build`, every owned pair whose positions stored in
/// the grid ([`Grid::reference`]) are closer than `list_radius` (the support plus the
/// grid's skin) is listed; otherwise the pass reads the lists of the last build. A pair
/// of the list beyond the support adds zero (the kernel gradient vanishes there), and
/// every pair within the support is listed while no particle has moved more than half
/// the skin since the build (the caller's contract), so the sums are those of the pairs
/// within the support.
pub fn rates<K: Kernel, const ELASTIC: bool, const PERIODIC: bool>(
    p: &mut Particles,
    grid: &Grid,
    list: &mut NeighborList,
    kernel: K,
    (build, list_radius): (bool, Real),
) {
    let n = p.len();
    let (lists, sums) = list.layers_mut(ELASTIC);
    let pass = RatesPass::<K, ELASTIC, PERIODIC> {
        x: &p.x,
        u: &p.u,
        mass: &p.mass,
        grid,
        lists,
        kernel,
        build,
        list_radius2: list_radius * list_radius,
        drho: SharedSlice(p.drho.as_mut_ptr(), n),
        acc: SharedSlice(sums.as_mut_ptr(), sums.len()),
    };
    for_each_layer(grid, &pass);
    if ELASTIC {
        velocity_gradients(p, sums);
    }
}

/// The layers whose sums the pairs owned in layer `z` add to first, of the two they add to
/// (`z` and the one above): those whose other adder, if any, has a higher colour
/// ([`Grid::layer_colour`]) and so runs after `z` ([`schedule::run_layers`]). Pass 1
/// clears those sums before its first addition, and pass 2 sets those accelerations to
/// gravity, on the thread that then adds to them.
fn first_added(grid: &Grid, z: usize) -> [Option<usize>; 2] {
    let live = |w: usize| !grid.layer_range(w).is_empty();
    let colour = grid.layer_colour(z);
    let [below, above] = grid.adjacent_layers(z);
    // The other adder of z's own sums is the layer below; of the one above's, that layer.
    let own = below.is_none_or(|b| b == z || !live(b) || grid.layer_colour(b) > colour);
    let next = above.filter(|&a| a != z && live(a) && grid.layer_colour(a) > colour);
    [own.then_some(z), next]
}

/// The end of pass 1 when elastic: d rho/dt and sym(grad u) from each particle's
/// [`RateSums`], with the Bonet & Lok correction where the moment matrix allows it.
fn velocity_gradients(p: &mut Particles, sums: &[RateSums]) {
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

/// What pass 1 reads and writes, one z layer at a time ([`LayerPass`]).
struct RatesPass<'a, K, const ELASTIC: bool, const PERIODIC: bool> {
    // The arrays, not pass 2's `PairRecord`s: those share the memory of the sums this pass
    // writes (and gathering them measured no fewer instructions here).
    x: &'a [Vec3A],
    u: &'a [Vec3A],
    mass: &'a [Real],
    grid: &'a Grid,
    lists: LayerLists<'a>,
    kernel: K,
    /// Whether the lists are built (else read).
    build: bool,
    /// The squared radius of the lists (support plus skin).
    list_radius2: Real,
    /// d rho/dt, written directly when not elastic.
    drho: SharedSlice<Real>,
    /// The [`RateSums`] when elastic.
    acc: SharedSlice<RateSums>,
}

impl<K: Kernel, const ELASTIC: bool, const PERIODIC: bool> LayerPass
    for RatesPass<'_, K, ELASTIC, PERIODIC>
{
    #[inline(always)]
    fn run<L: Lanes>(&self, z: usize) {
        let grid = self.grid;
        let bounds = grid.owned_bounds_of_layer(z);
        // SAFETY: one task per layer, and layers are disjoint.
        let mut block = unsafe { self.lists.layer(grid.layer_range(z)) };
        // The owned neighbours of one particle, in chunks of BUF (one, but for very
        // large smoothing ratios).
        let mut js = [0u32; BUF + MAX_LANES];
        let n = self.x.len();
        for w in first_added(grid, z).into_iter().flatten() {
            for i in grid.layer_range(w) {
                // SAFETY: i is in layer z or the next, which no task running meanwhile
                // touches (the layers' order, `schedule.rs`).
                unsafe {
                    if ELASTIC {
                        *self.acc.ptr(i) = [wide::f32x4::ZERO; 4];
                    } else {
                        *self.drho.ptr(i) = 0.0;
                    }
                }
            }
        }
        for i in grid.layer_range(z) {
            let mut own = [L::zero(); 16];
            match if self.build { None } else { block.get(i) } {
                Some(offsets) => {
                    // The list of the last build, BUF at a time (the build's lane groups).
                    for chunk in offsets.chunks(BUF) {
                        decode(i, chunk, n, &mut js);
                        self.add_pairs(i, &js, chunk.len(), &mut own);
                    }
                }
                None => self.build_or_scan::<L>(i, bounds, &mut block, &mut js, &mut own),
            }
            // SAFETY: i is in layer z, written by this task only.
            unsafe { self.store_own(i, &own) };
        }
    }
}

impl<K: Kernel, const ELASTIC: bool, const PERIODIC: bool> RatesPass<'_, K, ELASTIC, PERIODIC> {
    /// The pairs of `i` from the range filter over the stored positions, into `own` and
    /// the neighbours; and, when building, its list (or its overflow mark).
    #[inline(always)]
    fn build_or_scan<L: Lanes>(
        &self,
        i: usize,
        bounds: (usize, usize),
        block: &mut ListBlock<'_>,
        js: &mut [u32; BUF + MAX_LANES],
        own: &mut [L; 16],
    ) {
        // The range filter first, then the sums: the filter loop holds no sums.
        let xr = self.grid.reference(i);
        let count = self.padded_window::<L>(i, xr, bounds, 0, js);
        if count <= BUF {
            self.add_pairs(i, js, count, own);
            if self.build {
                block.set(i, &js[..count]);
            }
        } else {
            // More than BUF: the sums take them BUF at a time, one scan each (pass 2
            // scans the grid for this particle too).
            if self.build {
                block.overflow(i);
            }
            for first in (0..count).step_by(BUF) {
                self.padded_window::<L>(i, xr, bounds, first, js);
                self.add_pairs(i, js, (count - first).min(BUF), own);
            }
        }
    }

    /// [`RatesPass::owned_window`] into the first [`BUF`] slots of `js`, padded ([`pad`]).
    #[inline(always)]
    fn padded_window<L: Lanes>(
        &self,
        i: usize,
        xi: Vec3A,
        bounds: (usize, usize),
        first: usize,
        js: &mut [u32; BUF + MAX_LANES],
    ) -> usize {
        let count = self.owned_window::<L>(i, xi, bounds, first, scan_slots(js));
        pad(i, js, (count - first).min(BUF));
        count
    }

    /// Writes the owned neighbours of `i` (stored at `xi`) from the `first`-th on (as many
    /// as fit) to `js`: those within the list radius at the stored positions; returns how
    /// many `i` owns. The range filter runs on `L`'s lanes over the grid's coordinate
    /// arrays.
    #[inline(always)]
    fn owned_window<L: Lanes>(
        &self,
        i: usize,
        xi: Vec3A,
        bounds: (usize, usize),
        first: usize,
        js: &mut [u32; BUF],
    ) -> usize {
        let [xs, ys, zs] = self.grid.coordinates();
        let radius2 = L::splat(self.list_radius2);
        let mut k = 0usize;
        self.grid.for_each_owned_range::<PERIODIC>(
            i,
            xi,
            bounds,
            #[inline(always)]
            |range, c| {
                let (cx, cy, cz) = (L::splat(c.x), L::splat(c.y), L::splat(c.z));
                let mut s = range.start;
                while s < range.end {
                    // SAFETY: s < range.end <= the particle count, and the arrays hold
                    // Grid::PADDING >= L::N elements past it.
                    let (dx, dy, dz) = unsafe {
                        (
                            cx - L::load(xs.as_ptr().add(s)),
                            cy - L::load(ys.as_ptr().add(s)),
                            cz - L::load(zs.as_ptr().add(s)),
                        )
                    };
                    // The grid filter's order of operations, so that both find the
                    // same pairs.
                    let r2 = (dx * dx + dy * dy) + dz * dz;
                    let mut bits = r2.lt_bits(radius2);
                    let left = range.end - s;
                    if left < L::N {
                        bits &= (1 << left) - 1;
                    }
                    while bits != 0 {
                        let j = s + bits.trailing_zeros() as usize;
                        // Below `first` this wraps to a large slot, which is skipped.
                        if let Some(slot) = js.get_mut(k.wrapping_sub(first)) {
                            *slot = j as u32;
                        }
                        k += 1;
                        bits &= bits - 1;
                    }
                    s += L::N;
                }
            },
        );
        k
    }

    /// Adds the pair terms of `i` and its owned neighbours `js[..count]`, `L::N` at a
    /// time, to `own` (per lane, in the order of [`RateSums`]: d rho/dt, grad u, moment;
    /// only the first when not elastic) and their other halves to the neighbours. A short
    /// last group is padded with the particle itself ([`pad`]: zero separation, zero
    /// terms), whose lanes are not scattered.
    #[inline(always)]
    fn add_pairs<L: Lanes>(&self, i: usize, js: &[u32], count: usize, own: &mut [L; 16]) {
        let (u, mass) = (self.u, self.mass);
        let (ui, mi) = (u[i], mass[i]);
        for first in (0..count).step_by(L::N) {
            let group = &js[first..first + L::N];
            let len = (count - first).min(L::N);
            let idx = |l: usize| lane(group, l);
            let d = separations::<L, PERIODIC>(self.x, self.grid, i, idx);
            // SAFETY: the indices come from the grid's sorted range of particles (or are
            // the particle itself), all below the length of each array read here.
            let du = differences(
                ui,
                L::gather3(
                    #[inline(always)]
                    |l| unsafe { *u.get_unchecked(idx(l)) },
                ),
            );
            let m = L::gather(
                #[inline(always)]
                |l| unsafe { *mass.get_unchecked(idx(l)) },
            );
            let (_, g) = kernel_gradients(self.kernel, d);
            // Eq. 3: d rho_i/dt = sum_j m_j (u_i - u_j) . grad_i W_ij.
            let q = dot(du, g);
            own[0] = m.mul_add(q, own[0]);
            if ELASTIC {
                let pq = velocity_moment_terms(q, du, d, g);
                // Eq. 8: (grad u)_ab = sum_j m_j/rho_i (u_j - u_i)_a (grad_i W)_b; and the
                // moment sum_j m_j (x_j - x_i)_a (grad_i W)_b: -m Q with Q = du (x) g and
                // d (x) g.
                for k in 1..16 {
                    own[k] = m.neg_mul_add(pq[k], own[k]);
                }
                let neg_mi = L::splat(-mi);
                let mut other = [L::splat(mi) * q; 16];
                for k in 1..16 {
                    other[k] = neg_mi * pq[k];
                }
                // SAFETY: j is owned by i, so it lies in layer z or the next one (see
                // `Grid::owned_bounds`); no task running meanwhile writes there; the
                // neighbours of a group are distinct.
                unsafe {
                    L::scatter_add16(
                        &other,
                        len,
                        #[inline(always)]
                        |l| self.acc.ptr16(idx(l)),
                    )
                };
            } else {
                (L::splat(mi) * q).for_each_lane(
                    len,
                    #[inline(always)]
                    |l, v| {
                        // SAFETY: as above.
                        unsafe { self.drho.add(idx(l), v) }
                    },
                );
            }
        }
    }

    /// Adds the owner's sums (lanes in a fixed order) to its [`RateSums`], or its
    /// d rho/dt. Safety: no other task accesses particle `i` meanwhile.
    #[inline(always)]
    unsafe fn store_own<L: Lanes>(&self, i: usize, own: &[L; 16]) {
        if ELASTIC {
            let s = L::sum16(own);
            // SAFETY: i is a particle of the pass.
            let p = unsafe { self.acc.ptr16(i) };
            for (k, v) in s.iter().enumerate() {
                // SAFETY: 16 floats at p, accessed by this task only (the contract).
                unsafe { *p.add(k) += v };
            }
        } else {
            unsafe { self.drho.add(i, own[0].lane_sum()) };
        }
    }
}

/// The neighbours of `i` listed at `offsets`, into `js` (see [`decode_into`]), padded with
/// `i` itself ([`pad`]).
#[inline(always)]
fn decode(i: usize, offsets: &[u16], n: usize, js: &mut [u32]) {
    decode_into(i, offsets, n, js);
    pad(i, js, offsets.len());
}

/// Writes `i` to the [`MAX_LANES`] slots of `js` from `count` on: the lanes of a short
/// last group ([`LayerPass`]es pad with the particle itself, whose terms are zero).
#[inline(always)]
fn pad(i: usize, js: &mut [u32], count: usize) {
    js[count..count + MAX_LANES].fill(i as u32);
}

/// The first [`BUF`] slots of pass 1's buffer, where the grid's scan writes (the rest
/// is padding).
#[inline(always)]
fn scan_slots(js: &mut [u32; BUF + MAX_LANES]) -> &mut [u32; BUF] {
    js.first_chunk_mut::<BUF>().expect("BUF <= BUF + MAX_LANES")
}

/// The neighbour of lane `l` of a padded group of [`Lanes::N`] (`l` below it).
#[inline(always)]
fn lane(group: &[u32], l: usize) -> usize {
    debug_assert!(l < group.len());
    // SAFETY: the callers' groups are L::N long and l < L::N.
    (unsafe { *group.get_unchecked(l) }) as usize
}

/// `x_i - x_j` for the pair of each lane (`idx(l)` is `j`), the minimum image when
/// `PERIODIC`.
#[inline(always)]
fn separations<L: Lanes, const PERIODIC: bool>(
    x: &[Vec3A],
    grid: &Grid,
    i: usize,
    idx: impl Fn(usize) -> usize,
) -> [L; 3] {
    let xi = x[i];
    // SAFETY: every index is below x.len() (the callers' lists hold sorted indices of
    // this step's particles).
    let get = |l: usize| unsafe { *x.get_unchecked(idx(l)) };
    if PERIODIC {
        L::gather3(
            #[inline(always)]
            |l| grid.min_image(xi - get(l)),
        )
    } else {
        differences(xi, L::gather3(get))
    }
}

/// [`separations`] from the records, and `m_j`.
#[inline(always)]
fn record_separations<L: Lanes, const PERIODIC: bool>(
    records: &[PairRecord],
    grid: &Grid,
    i: usize,
    idx: impl Fn(usize) -> usize,
) -> ([L; 3], L) {
    let xi = Vec3A::from_vec4(records[i].xm);
    // SAFETY: every index is below records.len() (the callers' lists hold sorted indices
    // of this step's particles).
    let get = |l: usize| unsafe { records.get_unchecked(idx(l)) }.xm;
    if PERIODIC {
        let d = L::gather3(
            #[inline(always)]
            |l| grid.min_image(xi - Vec3A::from_vec4(get(l))),
        );
        (d, L::gather(|l| get(l).w))
    } else {
        let [x, y, z, m] = L::gather4(get);
        (differences(xi, [x, y, z]), m)
    }
}

/// `u_i - u_j` for the pair of each lane (`idx(l)` is `j`), and `rho_j`.
#[inline(always)]
fn velocities<L: Lanes>(
    records: &[PairRecord],
    i: usize,
    idx: impl Fn(usize) -> usize,
) -> ([L; 3], L) {
    // SAFETY: as in `record_separations`.
    let [x, y, z, rho] = L::gather4(
        #[inline(always)]
        |l| unsafe { records.get_unchecked(idx(l)) }.ur,
    );
    (differences(Vec3A::from_vec4(records[i].ur), [x, y, z]), rho)
}

/// Packs the particles' positions, masses, velocities and densities into `records`, one
/// [`PairRecord`] each, for pass 2's gathers.
fn pack(p: &Particles, records: &mut [PairRecord]) {
    records
        .par_iter_mut()
        .zip(p.x.par_iter().zip(p.u.par_iter()))
        .zip(p.mass.par_iter().zip(p.rho.par_iter()))
        .with_min_len(FILL_MIN_LEN)
        .for_each(|((r, (x, u)), (&m, &rho))| {
            *r = PairRecord {
                xm: x.extend(m),
                ur: u.extend(rho),
            }
        });
}

/// `a - b` per lane, with `a` the same in every lane.
#[inline(always)]
fn differences<L: Lanes>(a: Vec3A, b: [L; 3]) -> [L; 3] {
    [
        L::splat(a.x) - b[0],
        L::splat(a.y) - b[1],
        L::splat(a.z) - b[2],
    ]
}

/// `a + b` per lane, with `a` the same in every lane.
#[inline(always)]
fn sums<L: Lanes>(a: Vec3A, b: [L; 3]) -> [L; 3] {
    [
        L::splat(a.x) + b[0],
        L::splat(a.y) + b[1],
        L::splat(a.z) + b[2],
    ]
}

#[inline(always)]
fn dot<L: Lanes>(a: [L; 3], b: [L; 3]) -> L {
    a[2].mul_add(b[2], a[1].mul_add(b[1], a[0] * b[0]))
}

/// `|d|^2` and `grad_i W_ij = d (1/r) dW/dr` per lane.
#[inline(always)]
fn kernel_gradients<L: Lanes, K: Kernel>(kernel: K, d: [L; 3]) -> (L, [L; 3]) {
    let r2 = dot(d, d);
    let gr = L::grad_over_r(kernel, r2.sqrt());
    (r2, [d[0] * gr, d[1] * gr, d[2] * gr])
}

/// Pass 1's pair terms in the order of [`RateSums`]: `q`, then `du_a g_b` at `1 + 3 b + a`,
/// then `d (x) g` as (xx, yy, zz, xy, xz, yz).
#[inline(always)]
fn velocity_moment_terms<L: Lanes>(q: L, du: [L; 3], d: [L; 3], g: [L; 3]) -> [L; 16] {
    let mut t = [q; 16];
    for b in 0..3 {
        for a in 0..3 {
            t[1 + 3 * b + a] = du[a] * g[b];
        }
    }
    t[10] = d[0] * g[0];
    t[11] = d[1] * g[1];
    t[12] = d[2] * g[2];
    t[13] = d[0] * g[1];
    t[14] = d[0] * g[2];
    t[15] = d[1] * g[2];
    t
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
    list: &mut NeighborList,
    kernel: K,
    c: &Coefficients,
) {
    pack(p, list.records_mut(p.len()));
    let pass = MomentumPass::<K, ELASTIC, VISC, PERIODIC> {
        x: &p.x,
        records: list.records(p.len()),
        p_over_rho2: &p.p_over_rho2,
        stress: &p.stress_over_rho2,
        grid,
        list,
        kernel,
        support2: kernel.support() * kernel.support(),
        eps_h2: 0.01 * kernel.h() * kernel.h(),
        nu: c.nu,
        gravity: c.gravity,
        acc: SharedSlice(p.a.as_mut_ptr(), p.a.len()),
    };
    for_each_layer(grid, &pass);
}

/// What pass 2 reads and writes, one z layer at a time ([`LayerPass`]).
struct MomentumPass<'a, K, const ELASTIC: bool, const VISC: u8, const PERIODIC: bool> {
    /// The positions (for the grid scan of a particle without a list).
    x: &'a [Vec3A],
    /// The particles' positions, masses, velocities and densities ([`pack`]).
    records: &'a [PairRecord],
    p_over_rho2: &'a [Real],
    stress: &'a [Sym3A],
    grid: &'a Grid,
    list: &'a NeighborList,
    kernel: K,
    support2: Real,
    eps_h2: Real,
    nu: Real,
    /// Every acceleration's start, set by the layer that adds to it first ([`first_added`]).
    gravity: Vec3A,
    /// The accelerations.
    acc: SharedSlice<Vec3A>,
}

impl<K: Kernel, const ELASTIC: bool, const VISC: u8, const PERIODIC: bool> LayerPass
    for MomentumPass<'_, K, ELASTIC, VISC, PERIODIC>
{
    #[inline(always)]
    fn run<L: Lanes>(&self, z: usize) {
        let bounds = self.grid.owned_bounds_of_layer(z);
        for w in first_added(self.grid, z).into_iter().flatten() {
            for i in self.grid.layer_range(w) {
                // SAFETY: i is in layer z or the next, which no task running meanwhile
                // touches (the layers' order, `schedule.rs`).
                unsafe { *self.acc.ptr(i) = self.gravity };
            }
        }
        for i in self.grid.layer_range(z) {
            let mut own = [L::zero(); 3];
            self.for_each_owned_chunk(
                i,
                bounds,
                #[inline(always)]
                |js, count| self.add_forces(i, js, count, &mut own),
            );
            let own = Vec3A::new(own[0].lane_sum(), own[1].lane_sum(), own[2].lane_sum());
            // SAFETY: i is in layer z, written by this task only.
            unsafe { self.acc.add(i, own) };
        }
    }
}

impl<K: Kernel, const ELASTIC: bool, const VISC: u8, const PERIODIC: bool>
    MomentumPass<'_, K, ELASTIC, VISC, PERIODIC>
{
    /// Calls `f(js, count)` with the owned neighbours of `i`, `js[..count]`, [`CHUNK`] at
    /// a time, in list order, padded ([`pad`]): from its list, or from the grid where the
    /// list had no room (one scan per chunk, so that `f` is never called from the scan's
    /// closures, which may be compiled out of line).
    #[inline(always)]
    fn for_each_owned_chunk(
        &self,
        i: usize,
        bounds: (usize, usize),
        mut f: impl FnMut(&[u32], usize),
    ) {
        let n = self.records.len();
        let mut buf = [0u32; CHUNK + MAX_LANES];
        match self.list.get(i) {
            Some(offsets) => {
                for chunk in offsets.chunks(CHUNK) {
                    decode(i, chunk, n, &mut buf);
                    f(&buf, chunk.len());
                }
            }
            None => {
                let mut first = 0;
                loop {
                    let slots = buf.first_chunk_mut::<CHUNK>().expect("CHUNK <= its room");
                    let count = self.owned_window(i, bounds, first, slots);
                    let len = count.saturating_sub(first).min(CHUNK);
                    pad(i, &mut buf, len);
                    f(&buf, len);
                    first += CHUNK;
                    if first >= count {
                        break;
                    }
                }
            }
        }
    }

    /// Writes the owned neighbours of `i` from the `first`-th on (as many as fit) to
    /// `buf`, found in the grid; returns how many `i` owns.
    #[inline(always)]
    fn owned_window(
        &self,
        i: usize,
        (hi, wrap): (usize, usize),
        first: usize,
        buf: &mut [u32; CHUNK],
    ) -> usize {
        let mut k = 0usize;
        self.grid
            .for_each_neighbor::<PERIODIC>(self.x, self.x[i], self.support2, |j, _, _| {
                if (j > i && j < hi) || j < wrap {
                    if let Some(slot) = k.checked_sub(first).and_then(|s| buf.get_mut(s)) {
                        *slot = j as u32;
                    }
                    k += 1;
                }
            });
        k
    }

    /// Adds `m_j F_ij` to `own` (per lane) and subtracts `m_i F_ij` from each owned
    /// neighbour `j` of `js[..count]`, `L::N` at a time; a short group is padded with the
    /// particle itself ([`pad`]: zero separation, zero terms), whose lanes are not written.
    #[inline(always)]
    fn add_forces<L: Lanes>(&self, i: usize, js: &[u32], count: usize, own: &mut [L; 3]) {
        let records = self.records;
        let mi = L::splat(records[i].xm.w);
        let rho_i = L::splat(records[i].ur.w);
        for first in (0..count).step_by(L::N) {
            let group = &js[first..first + L::N];
            let len = (count - first).min(L::N);
            let idx = |l: usize| lane(group, l);
            // Every index is below the particle count (the list holds sorted indices of
            // this step's particles).
            debug_assert!((0..L::N).all(|l| idx(l) < records.len()));
            let (d, m) = record_separations::<L, PERIODIC>(records, self.grid, i, idx);
            let (du, rho) = velocities::<L>(records, i, idx);
            let rr = rho_i * rho;
            let (r2, g) = kernel_gradients(self.kernel, d);
            let mut f = self.stress_force(i, &idx, g);
            self.add_viscous_force(&mut f, d, du, g, r2, rr);
            for a in 0..3 {
                own[a] = f[a].mul_add(m, own[a]);
            }
            L::scatter3(
                [f[0] * mi, f[1] * mi, f[2] * mi],
                len,
                #[inline(always)]
                |l, v| {
                    // SAFETY: j is owned by i, so it lies in layer z or the next one (see
                    // `Grid::owned_bounds`); no task running meanwhile writes there.
                    unsafe { self.acc.sub(idx(l), v) }
                },
            );
        }
    }

    /// `(S_i/rho_i^2 + S_j/rho_j^2) . grad_i W_ij` per lane: the stress tensors when
    /// `ELASTIC`, else the pressure alone, `-(p_i/rho_i^2 + p_j/rho_j^2) grad_i W_ij`.
    #[inline(always)]
    fn stress_force<L: Lanes>(&self, i: usize, idx: &impl Fn(usize) -> usize, g: [L; 3]) -> [L; 3] {
        if ELASTIC {
            let st = self.stress;
            let si = st[i];
            // SAFETY: as in `add_forces`; `stress` has one entry per particle when elastic.
            let get = |l: usize| unsafe { *st.get_unchecked(idx(l)) };
            // (S_i + S_j) . g, with S = (xx, yy, zz, xy, xz, yz); S_i added on the lanes
            // (the same sums as per neighbour).
            let [xx, yy, zz] = sums(
                si.diag,
                L::gather3(
                    #[inline(always)]
                    |l| get(l).diag,
                ),
            );
            let [xy, xz, yz] = sums(
                si.off,
                L::gather3(
                    #[inline(always)]
                    |l| get(l).off,
                ),
            );
            [
                xz.mul_add(g[2], xy.mul_add(g[1], xx * g[0])),
                yz.mul_add(g[2], yy.mul_add(g[1], xy * g[0])),
                zz.mul_add(g[2], yz.mul_add(g[1], xz * g[0])),
            ]
        } else {
            let pr = self.p_over_rho2;
            let pri = pr[i];
            // SAFETY: as in `add_forces`.
            let q = -(L::splat(pri)
                + L::gather(
                    #[inline(always)]
                    |l| unsafe { *pr.get_unchecked(idx(l)) },
                ));
            [g[0] * q, g[1] * q, g[2] * q]
        }
    }

    /// Adds the viscous force per unit mass of the form `VISC` to `f`.
    #[inline(always)]
    fn add_viscous_force<L: Lanes>(
        &self,
        f: &mut [L; 3],
        d: [L; 3],
        du: [L; 3],
        g: [L; 3],
        r2: L,
        rr: L,
    ) {
        let v = match VISC {
            // Morris et al. 1997 (model.md): always dissipative.
            VISC_MORRIS => {
                L::splat(2.0 * self.nu) * dot(d, g) / (rr * (r2 + L::splat(self.eps_h2)))
            }
            // The paper's literal form, nu m_j (u_j - u_i)/(rho_i rho_j) lap W.
            VISC_LAPLACIAN => L::splat(-self.nu) * L::laplacian(self.kernel, r2.sqrt()) / rr,
            _ => return,
        };
        for a in 0..3 {
            f[a] = du[a].mul_add(v, f[a]);
        }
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
    /// `a[k] += v`. Safety: `k` is below the length (checked in debug builds only: the
    /// pair loops' indices are particles), and no other thread accesses element `k`
    /// meanwhile.
    #[inline(always)]
    unsafe fn add(self, k: usize, v: T) {
        debug_assert!(k < self.1);
        unsafe { *self.0.add(k) += v };
    }
    /// `a[k] -= v`. Safety: as [`SharedSlice::add`].
    #[inline(always)]
    unsafe fn sub(self, k: usize, v: T) {
        debug_assert!(k < self.1);
        unsafe { *self.0.add(k) -= v };
    }
}

impl<T> SharedSlice<T> {
    /// Element `k`. Safety: `k` is below the length (checked in debug builds only), and
    /// no other thread accesses element `k` while the pointer is used.
    #[inline(always)]
    unsafe fn ptr(self, k: usize) -> *mut T {
        debug_assert!(k < self.1);
        unsafe { self.0.add(k) }
    }
}

impl SharedSlice<RateSums> {
    /// The 16 floats of element `k`, for [`Lanes::scatter_add16`]; they may be accessed
    /// only while no other thread accesses element `k`. Safety: `k` is below the length.
    #[inline(always)]
    unsafe fn ptr16(self, k: usize) -> *mut Real {
        debug_assert!(k < self.1);
        // SAFETY: in bounds (the callers' indices are particles, below the length); a
        // RateSums is 16 contiguous floats.
        unsafe { self.0.add(k) as *mut Real }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::CubicSpline;
    use crate::particles::{Scratch, Terms};
    use glam::DVec3;
    use lanes::Width;

    /// A jittered 9 x 9 x 9 lattice with varied velocities, densities and stresses, sorted
    /// by the grid.
    fn cloud() -> (Particles, Grid, CubicSpline, Coefficients) {
        cloud_with_skin(0.0)
    }

    /// [`cloud`] on a grid for a Verlet skin of `skin` (m).
    fn cloud_with_skin(skin: f32) -> (Particles, Grid, CubicSpline, Coefficients) {
        cloud_shaped(skin, [9, 9, 9])
    }

    /// [`cloud_with_skin`] with `shape` lattice sites along x, y, z (729 in all).
    fn cloud_shaped(skin: f32, shape: [usize; 3]) -> (Particles, Grid, CubicSpline, Coefficients) {
        let (dx, h) = (0.1f32, 0.13f32);
        let n = shape[0] * shape[1] * shape[2];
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
            let (a, b, c) = (
                i % shape[0],
                (i / shape[0]) % shape[1],
                i / (shape[0] * shape[1]),
            );
            p.x[i] = Vec3A::new(a as f32, b as f32, c as f32) * dx
                + Vec3A::new(rnd(), rnd(), rnd()) * (0.3 * dx)
                + Vec3A::splat(0.2);
            p.u[i] = Vec3A::new(rnd(), rnd(), rnd());
            p.mass[i] = 1e-3 * (1.0 + 0.2 * rnd());
            p.rho[i] = 1.0 + 0.1 * rnd();
        }
        let mut grid = Grid::new(Vec3A::ZERO, Vec3A::splat(3.0), 2.0 * h + skin, n);
        grid.set_skin(skin);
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

    /// d rho/dt (eq. 3) and eq. 14's acceleration of every particle, summed over every
    /// other particle directly in f64 (the independent reference of the tests below).
    fn direct_sums(p: &Particles, k: CubicSpline, c: &Coefficients) -> (Vec<f64>, Vec<DVec3>) {
        let eps_h2 = 0.01 * (k.h() as f64).powi(2);
        let mut drho = vec![0.0; p.len()];
        let mut acc = vec![c.gravity.as_dvec3(); p.len()];
        for i in 0..p.len() {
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
                let du = (p.u[i] - p.u[j]).as_dvec3();
                drho[i] += mj * du.dot(g);
                acc[i] += (s(si) + s(sj)) * g * mj;
                let rr = p.rho[i] as f64 * p.rho[j] as f64;
                acc[i] += du * (2.0 * c.nu as f64 * mj * d.dot(g) / (rr * (r * r + eps_h2)));
            }
        }
        (drho, acc)
    }

    /// The largest error of `got` against `want`, and the largest `want`.
    fn worst<T: Copy>(
        got: &[T],
        want: &[T],
        norm: impl Fn(T) -> f64,
        sub: impl Fn(T, T) -> T,
    ) -> (f64, f64) {
        got.iter().zip(want).fold((0.0, 0.0), |(w, s), (&g, &t)| {
            (w.max(norm(sub(g, t))), s.max(norm(t)))
        })
    }

    /// Both passes on Verlet lists of `list_radius` built at the stored positions of a
    /// [`cloud_shaped`] with a skin of `skin`, then read after every particle has moved by
    /// up to `amplitude` x 0.866 skin (random moves from `seed`) without a sort, against
    /// the direct sums at the moved positions: the largest errors of d rho/dt and of the
    /// acceleration relative to the largest value, and the grid's layer axis.
    fn errors_after_moves(
        shape: [usize; 3],
        skin: f32,
        list_radius: f32,
        (amplitude, seed): (f32, u64),
    ) -> (f64, f64, usize) {
        let (mut p, grid, k, c) = cloud_shaped(skin, shape);
        let mut list = NeighborList::new(p.len(), NeighborList::slots_for(1.3, 0.1));
        let stress = p.stress_over_rho2.clone();
        rates::<CubicSpline, true, false>(&mut p, &grid, &mut list, k, (true, list_radius));
        let mut s = seed;
        for x in p.x.iter_mut() {
            let mut rnd = || {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 40) as f32 / (1u64 << 24) as f32) - 0.5
            };
            *x += Vec3A::new(rnd(), rnd(), rnd()) * (amplitude * skin);
        }
        rates::<CubicSpline, true, false>(&mut p, &grid, &mut list, k, (false, list_radius));
        p.stress_over_rho2 = stress;
        p.a.fill(Vec3A::ZERO);
        momentum::<CubicSpline, true, VISC_MORRIS, false>(&mut p, &grid, &mut list, k, &c);
        assert!((0..p.len()).all(|i| list.get(i).is_some()));
        let (drho, acc) = direct_sums(&p, k, &c);
        let got_drho: Vec<f64> = p.drho.iter().map(|&v| v as f64).collect();
        let got_acc: Vec<DVec3> = p.a.iter().map(|v| v.as_dvec3()).collect();
        let d = worst(&got_drho, &drho, f64::abs, |a, b| a - b);
        let a = worst(&got_acc, &acc, |v: DVec3| v.length(), |a, b| a - b);
        (d.0 / d.1, a.0 / a.1, grid.layer_axis())
    }

    /// Verlet lists: built with the skin at the stored positions, then read after every
    /// particle has moved by up to (nearly) half the skin, without a sort: both passes
    /// against the direct sums at the moved positions. And the same lists built without
    /// the skin, which miss the pairs that came within the support (so the check can fail).
    #[test]
    fn verlet_lists_hold_every_pair_after_moves_within_half_the_skin() {
        let k0 = CubicSpline::new(0.13);
        let skin = 0.1 * k0.support();
        // Moves of up to 0.476 skin (each component below 0.275 skin).
        let errors = |list_radius: f32, amplitude: f32| {
            let moves = (amplitude, 99);
            let (drho, acc, _) = errors_after_moves([9, 9, 9], skin, list_radius, moves);
            (drho, acc)
        };
        let (drho, acc) = errors(k0.support() + skin, 0.55);
        eprintln!("with the skin: d rho/dt {drho:.2e}, acceleration {acc:.2e} (relative)");
        // Measured: 2.54e-7 (d rho/dt) and 1.56e-7 (acceleration) of the largest value,
        // f32 round-off (fresh lists on the unmoved cloud: 2.48e-7 and 1.31e-7); 1.5x that.
        assert!(drho < 3.8e-7 && acc < 2.4e-7, "{drho:e} {acc:e}");
        let (drho, acc) = errors(k0.support(), 0.55);
        eprintln!("without the skin: d rho/dt {drho:.2e}, acceleration {acc:.2e} (relative)");
        assert!(drho > 1e-4 && acc > 1e-4, "{drho:e} {acc:e}");
    }

    /// Pass 1's d rho/dt and strain rates and pass 2's accelerations with `slots` list
    /// slots per particle, on the instruction set `width`; and whether a list overflowed
    /// (so the grid fallback ran).
    fn passes_on(slots: usize, width: Width) -> (Vec<Real>, Vec<Sym3>, Vec<Vec3A>, bool) {
        lanes::WIDTH.with(|w| w.set(width));
        let (mut p, grid, k, c) = cloud();
        let mut list = NeighborList::new(p.len(), slots);
        let stress = p.stress_over_rho2.clone();
        rates::<CubicSpline, true, false>(&mut p, &grid, &mut list, k, (true, k.support()));
        p.stress_over_rho2 = stress;
        momentum::<CubicSpline, true, VISC_MORRIS, false>(&mut p, &grid, &mut list, k, &c);
        lanes::WIDTH.with(|w| w.set(Width::Widest));
        let overflowed = (0..p.len()).any(|i| list.get(i).is_none());
        (p.drho, p.strain_rate, p.a, overflowed)
    }

    /// Each pair once, scattered to both particles, against eq. 14 summed over every
    /// neighbour of every particle directly, in f64 (the independent reference); and the
    /// grid fallback of an overflowing list giving the very same result as the list. Every
    /// instruction set the CPU has (8 lanes with AVX-512's registers, 8 with AVX2, 4).
    #[test]
    fn momentum_pass_matches_the_direct_double_sum() {
        for width in [Width::Widest, Width::Avx2, Width::Four] {
            momentum_pass_matches_the_direct_double_sum_on(width);
        }
    }

    fn momentum_pass_matches_the_direct_double_sum_on(width: Width) {
        let (p, _, k, c) = cloud();
        let (_, _, a, overflowed) = passes_on(NeighborList::slots_for(1.3, 0.0), width);
        assert!(!overflowed);
        let (_, want) = direct_sums(&p, k, &c);
        let got: Vec<DVec3> = a.iter().map(|v| v.as_dvec3()).collect();
        let (worst, scale) = worst(&got, &want, |v: DVec3| v.length(), |a, b| a - b);
        // Measured: 2.92e-5 (4 lanes), 2.87e-5 (8 lanes with FMA, AVX2 or AVX-512) of
        // 185.8 (1.6e-7, f32 round-off); 1.5x that.
        assert!(
            worst < 2.4e-7 * scale,
            "worst {worst} of {scale} ({width:?})"
        );
        eprintln!("{width:?}: worst {worst:.3e} of {scale:.1}");
        // Two slots per particle on average: the lists overflow and pass 2 scans the grid.
        let (_, _, b, overflowed) = passes_on(2, width);
        assert!(overflowed);
        assert_eq!(a, b);
    }

    /// The 8-lane passes compiled with AVX-512's registers give the AVX2 build's sums to
    /// the bit (the same intrinsics, nothing contracted), so which one a CPU runs changes
    /// no result. Where the CPU lacks AVX-512 or is not AMD's (`lanes::amd`) both runs
    /// take the AVX2 build and this checks
    /// only that a run repeats itself; the sums themselves are checked against the direct
    /// ones above on every width.
    #[test]
    fn avx512_registers_change_no_bit_of_the_passes() {
        let slots = NeighborList::slots_for(1.3, 0.0);
        let widest = passes_on(slots, Width::Widest);
        let avx2 = passes_on(slots, Width::Avx2);
        assert_eq!(widest.0, avx2.0, "d rho/dt");
        assert_eq!(widest.1, avx2.1, "strain rate");
        assert_eq!(widest.2, avx2.2, "acceleration");
        // And the check can fail: 4 lanes sum in another order (where the CPU has 8).
        #[cfg(target_arch = "x86_64")]
        if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            let four = passes_on(slots, Width::Four);
            assert_ne!(widest.2, four.2, "4 lanes should round differently");
        }
    }

    /// Each non-empty layer's sums are cleared by exactly one of the two layers that add to
    /// them (itself and the one below), the one that runs first: on grids with empty
    /// layers, with and without a periodic layer axis, even and odd counts (three colours).
    #[test]
    fn each_layers_sums_are_cleared_once_by_their_first_adder() {
        for (n, periodic) in [
            (14usize, false),
            (13, false),
            (14, true),
            (13, true),
            (3, true),
        ] {
            let cell = 0.1;
            let layers: Vec<usize> = (0..n).filter(|z| z % 5 != 4 || *z == n - 1).collect();
            let x: Vec<Vec3A> = layers
                .iter()
                .map(|&z| Vec3A::new(0.05, 0.05, (z as f32 + 0.5) * cell))
                .collect();
            let max = Vec3A::new(1.0, 1.0, n as f32 * cell);
            let mut grid =
                Grid::with_periodic(Vec3A::ZERO, max, cell, x.len(), [false, false, periodic]);
            grid.sort(&x).unwrap();
            let live = |w: usize| !grid.layer_range(w).is_empty();
            for w in 0..n {
                let by: Vec<usize> = (0..n)
                    .filter(|&z| live(z) && first_added(&grid, z).contains(&Some(w)))
                    .collect();
                let case = format!("{n} layers, periodic {periodic}, layer {w}");
                if !live(w) {
                    assert!(by.is_empty(), "{case}: {by:?}");
                    continue;
                }
                assert_eq!(by.len(), 1, "{case}: cleared by {by:?}");
                // The adders of w: w and the layer below; the clearer runs first.
                let below = grid.adjacent_layers(w)[0].filter(|&b| live(b));
                let adders: Vec<usize> = [Some(w), below].into_iter().flatten().collect();
                assert!(adders.contains(&by[0]), "{case}: {by:?} adds nothing to it");
                for &a in &adders {
                    assert!(
                        grid.layer_colour(by[0]) <= grid.layer_colour(a),
                        "{case}: cleared by {} after {a}",
                        by[0]
                    );
                }
            }
        }
    }

    /// Bodies long along x, y and z: the sort lays the layers along the long axis (the one
    /// whose two heaviest adjacent layers hold the fewest particles), and both passes, on
    /// Verlet lists read after moves within half the skin, still match the direct sums.
    #[test]
    fn passes_match_the_direct_sums_along_every_layer_axis() {
        let k0 = CubicSpline::new(0.13);
        let skin = 0.1 * k0.support();
        for (axis, shape) in [(0, [27, 3, 9]), (1, [9, 27, 3]), (2, [3, 9, 27])] {
            let moves = (0.55, 7);
            let (drho, acc, got) = errors_after_moves(shape, skin, k0.support() + skin, moves);
            assert_eq!(got, axis, "shape {shape:?}");
            eprintln!("layers along {axis}: d rho/dt {drho:.2e}, acceleration {acc:.2e}");
            assert!(
                drho < 3.8e-7 && acc < 2.4e-7,
                "axis {axis}: {drho:e} {acc:e}"
            );
        }
    }
}
