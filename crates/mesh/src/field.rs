//! The colour field c(x) = sum_j m_j / rho_j W(x - x_j, h) (Müller, Charypar & Gross 2003;
//! model.md, "The paper's experiments"), sampled on a block-sparse grid.
//!
//! The grid is aligned to the world origin: point `(i, j, k)` sits at `(i, j, k) * cell`. Points
//! are grouped in cubic blocks of [`BLOCK`]^3; only blocks within the kernel support of some
//! particle (plus one cell below, so that every marching cube with a non-zero corner has its
//! lowest corner in a stored block) are stored, densely. Points outside stored blocks have
//! c = 0. Blocks are filled in parallel, each by gathering the particles of the neighbouring
//! blocks and splatting each one onto the block's points inside its support, so no two threads
//! write the same memory and the result does not depend on the thread count. The kernels
//! are the simulator's own ([`ooze_kernels`]), evaluated in their row form
//! ([`Kernel::w_row`]: branch-free, so a row's points vectorise 8 at a time).

use crate::anisotropy::Ellipsoid;
use ooze_kernels::{CubicSpline, Kernel, KernelKind, WendlandC2};
use rayon::prelude::*;
use std::collections::HashMap;

/// Points per block edge.
pub const BLOCK: usize = 16;
const B: i64 = BLOCK as i64;
const BLOCK_POINTS: usize = BLOCK * BLOCK * BLOCK;
/// Points per edge of the bins the particles are sorted into: half a block, so that a block
/// gathers its particles from the bins within the kernel's reach of it (4^3 bins for a
/// support under half a block) rather than from whole neighbouring blocks (27 blocks, of
/// which a support of 5 points reaches about 15%).
const BIN: usize = BLOCK / 2;
/// Points per vectorised chunk of a row (AVX2 holds 8 f32).
const LANES: usize = 8;
/// Block coordinates must stay within +-2^20 (packed in 21 bits each).
const KEY_LIMIT: i64 = 1 << 20;

/// Why a field could not be sampled.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FieldError {
    #[error("cell size {0} is not positive and finite")]
    BadCellSize(f32),
    #[error("smoothing length {0} is not positive and finite")]
    BadSmoothingLength(f32),
    #[error("particle {index} has volume m/rho = {volume}: must be positive and finite")]
    BadVolume { index: usize, volume: f32 },
    #[error(
        "particle {index} at {position:?} is too far from the origin for a grid of cell {cell}"
    )]
    OutOfRange {
        index: usize,
        position: [f32; 3],
        cell: f32,
    },
    #[error("the particles, the cell size and the arrays disagree: {0}")]
    Inconsistent(String),
    /// The grid would not fit in memory (checked before it is built).
    #[error("a grid of cell {cell} m around particles with kernel support {support} m needs up to {blocks:.3e} blocks of {BLOCK}^3 points ({gib:.1} GiB), more than the {avail_gib:.1} GiB of memory available (raise mesh.cell_size / --cell-size, or check the frame's smoothing length ooze_h)")]
    TooLarge {
        cell: f32,
        support: f32,
        blocks: f64,
        gib: f64,
        avail_gib: f64,
    },
}

/// Bytes one stored block costs: its values plus its key, index entry and bookkeeping.
const BLOCK_BYTES: f64 = (BLOCK_POINTS * 4 + 64) as f64;

/// MemAvailable from /proc/meminfo (bytes), or 8 GiB where it cannot be read.
pub fn available_memory_bytes() -> f64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("MemAvailable:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map(|kb| kb * 1024.0)
        .unwrap_or(8.0 * f64::from(1u32 << 30))
}

/// What to sample: particle positions (m) and volumes m/rho (m^3), the kernel and its
/// smoothing length h (m; support 2h), and the grid cell (m).
#[derive(Clone, Copy, Debug)]
pub struct FieldInput<'a> {
    pub positions: &'a [[f32; 3]],
    pub volumes: &'a [f32],
    pub kernel: KernelKind,
    pub h: f32,
    pub cell: f32,
}

/// Packs block coordinates into one sortable key.
#[inline]
pub(crate) fn pack(b: [i64; 3]) -> u64 {
    let f = |v: i64| (v + KEY_LIMIT) as u64;
    (f(b[0]) << 42) | (f(b[1]) << 21) | f(b[2])
}

#[inline]
pub(crate) fn unpack(key: u64) -> [i64; 3] {
    let m = (1u64 << 21) - 1;
    [
        ((key >> 42) & m) as i64 - KEY_LIMIT,
        ((key >> 21) & m) as i64 - KEY_LIMIT,
        (key & m) as i64 - KEY_LIMIT,
    ]
}

/// Index of point `(x, y, z)` (each in `0..BLOCK`) inside a block: z fastest, x slowest, so
/// that the splat's inner loop (along z) runs over contiguous memory and vectorises.
#[inline]
pub(crate) fn local(x: usize, y: usize, z: usize) -> usize {
    z + BLOCK * (y + BLOCK * x)
}

/// One stored block: its coordinates (the block holds points `coord * BLOCK + 0..BLOCK`),
/// the field values, and their range. A *deep* block (see [`sample`]) stores no values: every
/// point reads `min` (= `max`).
#[derive(Clone, Debug)]
pub struct Block {
    pub coord: [i64; 3],
    pub values: Box<[f32]>,
    pub min: f32,
    pub max: f32,
}

impl Block {
    /// The value at local index `l` (see `local`).
    #[inline]
    pub fn get(&self, l: usize) -> f32 {
        if self.values.is_empty() {
            self.min
        } else {
            self.values[l]
        }
    }

    /// True when the block is deep inside and holds no values.
    pub fn is_deep(&self) -> bool {
        self.values.is_empty()
    }
}

/// The sampled colour field.
#[derive(Debug)]
pub struct SparseField {
    /// Grid cell edge (m).
    pub cell: f32,
    /// Stored blocks, sorted by key (so the order is independent of the thread count).
    pub blocks: Vec<Block>,
    /// Block key -> index into `blocks`.
    pub index: HashMap<u64, u32>,
}

impl SparseField {
    /// An empty field (c = 0 everywhere).
    pub fn empty(cell: f32) -> Self {
        SparseField {
            cell,
            blocks: Vec::new(),
            index: HashMap::new(),
        }
    }

    /// The block with coordinates `b`, if stored.
    #[inline]
    pub fn block(&self, b: [i64; 3]) -> Option<&Block> {
        self.index.get(&pack(b)).map(|&i| &self.blocks[i as usize])
    }

    /// c at global point `p` (0 outside stored blocks).
    pub fn value(&self, p: [i64; 3]) -> f32 {
        let b = [p[0].div_euclid(B), p[1].div_euclid(B), p[2].div_euclid(B)];
        match self.block(b) {
            Some(block) => {
                let l = |a: usize| (p[a] - b[a] * B) as usize;
                block.get(local(l(0), l(1), l(2)))
            }
            None => 0.0,
        }
    }

    /// Bytes held by the field values.
    pub fn bytes(&self) -> usize {
        self.blocks
            .iter()
            .map(|b| b.values.len() * std::mem::size_of::<f32>())
            .sum()
    }
}

/// Samples the colour field of the particles onto the sparse grid.
///
/// `deep_above`: when `Some(t)`, blocks lying deep inside the fluid are not sampled point by
/// point. The blocks whose particle bins, and the ring of bins around them, are at least
/// half full are first sampled on a coarse sub-grid (every `S`-th point, `S` the largest
/// power of two with `S * cell <= h`; none when that is 1); the others are filled. A candidate whose coarse values, and its
/// neighbours' values on the coarse points next to it, all exceed `t` is stored as deep: one
/// constant (its smallest coarse value) instead of its points (see `fill_or_deep`).
/// Marching cubes reads such a block only as "inside": no crossing cell touches it, since
/// its neighbours are all sampled exactly. The sampling cost then scales with the surface
/// instead of the volume.
///
/// A cavity would be missed only if c dipped below the iso level between coarse points at
/// most `h` apart while staying above `t` at every one of them. With `t = iso + 0.25`
/// ([`crate::DEEP_MARGIN`]) and `iso = 0.5`, the cavity must be empty out to about 0.9h to
/// bring c down to 0.5 at its centre (model.md's kernels put 53% of their weight within
/// 0.9h), and c is then below 0.75 at the nearest coarse point.
pub fn sample_with_deep(
    input: &FieldInput<'_>,
    deep_above: Option<f32>,
) -> Result<SparseField, FieldError> {
    match input.kernel {
        KernelKind::CubicSpline => {
            sample_with(|_| Iso(CubicSpline::new(input.h)), input, deep_above)
        }
        KernelKind::WendlandC2 => sample_with(|_| Iso(WendlandC2::new(input.h)), input, deep_above),
    }
}

/// Refuses, before any work, a field whose isotropic kernels (support `input.h`'s) would
/// need more memory than is available (the check [`sample_with_deep`] makes). The
/// anisotropic path runs it before computing its kernels, whose neighbour search would
/// otherwise take the whole frame at that support (issue 15's huge `ooze_h`).
pub fn check_isotropic_size(input: &FieldInput<'_>) -> Result<(), FieldError> {
    let cell = input.cell;
    if !(cell.is_finite() && cell > 0.0) {
        return Err(FieldError::BadCellSize(cell));
    }
    if !(input.h.is_finite() && input.h > 0.0) {
        return Err(FieldError::BadSmoothingLength(input.h));
    }
    if input.positions.is_empty() {
        return Ok(());
    }
    let binned = bin(input, cell * BIN as f32)?;
    match input.kernel {
        KernelKind::CubicSpline => {
            let k = Iso(CubicSpline::new(input.h));
            check_size(&binned, &k, cell, k.reach())
        }
        KernelKind::WendlandC2 => {
            let k = Iso(WendlandC2::new(input.h));
            check_size(&binned, &k, cell, k.reach())
        }
    }
}

/// Samples the anisotropic colour field `c(x) = sum_j V_j det(G_j) sigma P(|G_j (x - xbar_j)|)`
/// (Yu & Turk 2013; [`anisotropic_kernels`](crate::anisotropic_kernels)): `input.positions` are the kernel centres `xbar`,
/// `ellipsoids[j]` particle j's kernel; `input.h` sets only the coarse stride of the deep
/// blocks (see [`sample_with_deep`]). Each particle is splatted onto the points inside its
/// ellipsoid `|G d| < 2`: the x and y ranges from the ellipsoid's bounding box, the z range of
/// each row solved exactly from the quadratic `|G d|^2 = 4`.
pub fn sample_anisotropic(
    input: &FieldInput<'_>,
    ellipsoids: &[Ellipsoid],
    deep_above: Option<f32>,
) -> Result<SparseField, FieldError> {
    if ellipsoids.len() != input.positions.len() {
        return Err(FieldError::Inconsistent(format!(
            "{} positions but {} ellipsoids",
            input.positions.len(),
            ellipsoids.len()
        )));
    }
    if let Some((index, _)) = ellipsoids.iter().enumerate().find(|(_, e)| {
        !(e.det.is_finite()
            && e.det > 0.0
            && e.extent.iter().all(|v| v.is_finite() && *v > 0.0)
            && e.q.iter().all(|v| v.is_finite()))
    }) {
        return Err(FieldError::Inconsistent(format!(
            "particle {index} has a degenerate kernel ellipsoid"
        )));
    }
    let make = |order: &[u32]| {
        let ell: Vec<Ellipsoid> = order.iter().map(|&i| ellipsoids[i as usize]).collect();
        let reach = ell.iter().flat_map(|e| e.extent).fold(0.0f32, f32::max);
        (ell, reach)
    };
    match input.kernel {
        KernelKind::CubicSpline => sample_with(
            |order| {
                let (ell, reach) = make(order);
                Aniso {
                    profile: CubicSpline::new(1.0),
                    h: input.h,
                    ell,
                    reach,
                }
            },
            input,
            deep_above,
        ),
        KernelKind::WendlandC2 => sample_with(
            |order| {
                let (ell, reach) = make(order);
                Aniso {
                    profile: WendlandC2::new(1.0),
                    h: input.h,
                    ell,
                    reach,
                }
            },
            input,
            deep_above,
        ),
    }
}

/// How one particle (sorted index `k`, at `p` with volume `vol`) adds to the field: the
/// isotropic kernel ([`Iso`]) or its own ellipsoid ([`Aniso`]).
trait Splatter: Sync {
    /// Smoothing length setting the coarse stride of the deep pass (m).
    fn h(&self) -> f32;
    /// The largest support half-extent of any particle along any axis (m).
    fn reach(&self) -> f32;
    /// Particle k's support half-extents along x, y, z (m).
    fn extent(&self, k: usize) -> [f32; 3];
    /// Adds particle k to the `N`^3 values of lattice `lat`.
    fn splat<const N: usize>(
        &self,
        values: &mut [f32],
        lat: &Lattice,
        p: [f32; 3],
        vol: f32,
        k: usize,
    );
}

/// The isotropic kernel, the same for every particle.
struct Iso<K>(K);

impl<K: Kernel> Splatter for Iso<K> {
    fn h(&self) -> f32 {
        self.0.h()
    }
    fn reach(&self) -> f32 {
        self.0.support()
    }
    fn extent(&self, _: usize) -> [f32; 3] {
        [self.0.support(); 3]
    }
    #[inline(always)]
    fn splat<const N: usize>(
        &self,
        values: &mut [f32],
        lat: &Lattice,
        p: [f32; 3],
        vol: f32,
        _: usize,
    ) {
        splat_sphere::<K, N>(&self.0, values, lat, p, vol)
    }
}

/// Per-particle ellipsoids (sorted like the binned particles) and the kernel profile at h = 1.
struct Aniso<K> {
    profile: K,
    h: f32,
    ell: Vec<Ellipsoid>,
    reach: f32,
}

impl<K: Kernel> Splatter for Aniso<K> {
    fn h(&self) -> f32 {
        self.h
    }
    fn reach(&self) -> f32 {
        self.reach
    }
    fn extent(&self, k: usize) -> [f32; 3] {
        self.ell[k].extent
    }
    #[inline(always)]
    fn splat<const N: usize>(
        &self,
        values: &mut [f32],
        lat: &Lattice,
        p: [f32; 3],
        vol: f32,
        k: usize,
    ) {
        splat_ellipsoid::<K, N>(&self.profile, values, lat, p, vol, &self.ell[k])
    }
}

/// Samples every stored point exactly (no deep blocks); see [`sample_with_deep`].
pub fn sample(input: &FieldInput<'_>) -> Result<SparseField, FieldError> {
    sample_with_deep(input, None)
}

/// Particles sorted by the bin (of [`BIN`]^3 points) that holds them.
struct Binned {
    pos: Vec<[f32; 3]>,
    vol: Vec<f32>,
    /// Bin key -> range into `pos`/`vol`.
    ranges: HashMap<u64, (u32, u32)>,
    /// (key, start, end) of each bin, sorted by key.
    list: Vec<(u64, u32, u32)>,
    /// `order[k]`: the input index of sorted particle k.
    order: Vec<u32>,
}

fn bin(input: &FieldInput<'_>, bin_len: f32) -> Result<Binned, FieldError> {
    let n = input.positions.len();
    let mut keyed: Vec<(u64, u32)> = input
        .positions
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            // Checked in floating point: a finite coordinate far from the origin divides to
            // infinity, which saturates to i64::MIN, whose abs() overflows (found by fuzzing).
            let f = [0, 1, 2].map(|a| (p[a] / bin_len).floor());
            let b = f.map(|v| v as i64);
            if f.iter()
                .any(|v| v.is_nan() || v.abs() >= (KEY_LIMIT - 4) as f32)
                || p.iter().any(|v| !v.is_finite())
            {
                return Err(FieldError::OutOfRange {
                    index: i,
                    position: *p,
                    cell: input.cell,
                });
            }
            let v = input.volumes[i];
            if !(v.is_finite() && v > 0.0) {
                return Err(FieldError::BadVolume {
                    index: i,
                    volume: v,
                });
            }
            Ok((pack(b), i as u32))
        })
        .collect::<Result<_, _>>()?;
    keyed.par_sort_unstable();
    let pos: Vec<[f32; 3]> = keyed
        .par_iter()
        .map(|&(_, i)| input.positions[i as usize])
        .collect();
    let vol: Vec<f32> = keyed
        .par_iter()
        .map(|&(_, i)| input.volumes[i as usize])
        .collect();
    let mut list = Vec::new();
    let mut start = 0usize;
    for i in 1..=n {
        if i == n || keyed[i].0 != keyed[start].0 {
            list.push((keyed[start].0, start as u32, i as u32));
            start = i;
        }
    }
    let ranges = list.iter().map(|&(k, s, e)| (k, (s, e))).collect();
    let order = keyed.iter().map(|&(_, i)| i).collect();
    Ok(Binned {
        pos,
        vol,
        ranges,
        list,
        order,
    })
}

/// The particle blocks' support boxes, in blocks: `[b0, b1]` per axis, as the active set
/// below computes them.
fn support_blocks<S: Splatter>(
    binned: &Binned,
    range: (usize, usize),
    kernel: &S,
    cell: f32,
) -> ([i64; 3], [i64; 3]) {
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for k in range.0..range.1 {
        let (p, ext) = (binned.pos[k], kernel.extent(k));
        for a in 0..3 {
            lo[a] = lo[a].min(p[a] - ext[a]);
            hi[a] = hi[a].max(p[a] + ext[a]);
        }
    }
    // Saturating: a huge support (a frame's h) must reach the size check, not overflow
    // (found by fuzzing).
    let b0 = [0, 1, 2].map(|a| {
        ((lo[a] / cell).floor() as i64)
            .saturating_sub(1)
            .div_euclid(B)
    });
    let b1 = [0, 1, 2].map(|a| ((hi[a] / cell).ceil() as i64).div_euclid(B));
    (b0, b1)
}

/// Refuses, before anything is allocated, a grid whose stored blocks could exceed the
/// memory available: the bound is the smaller of the sum of the particle blocks' support
/// boxes and the box around all of them (issue 15: a frame with a huge `ooze_h`, or a tiny
/// cell size, grew without bound or aborted on an allocation).
fn check_size<S: Splatter>(
    binned: &Binned,
    kernel: &S,
    cell: f32,
    support: f32,
) -> Result<(), FieldError> {
    let count = |b0: [i64; 3], b1: [i64; 3]| -> f64 {
        (0..3).map(|a| b1[a] as f64 - b0[a] as f64 + 1.0).product()
    };
    let (mut lo, mut hi) = ([i64::MAX; 3], [i64::MIN; 3]);
    let mut sum = 0.0;
    for &(_, s, e) in &binned.list {
        let (b0, b1) = support_blocks(binned, (s as usize, e as usize), kernel, cell);
        sum += count(b0, b1);
        for a in 0..3 {
            lo[a] = lo[a].min(b0[a]);
            hi[a] = hi[a].max(b1[a]);
        }
    }
    let blocks = sum.min(count(lo, hi));
    let avail = available_memory_bytes();
    if !blocks.is_finite() || blocks * BLOCK_BYTES > avail {
        let gib = f64::from(1u32 << 30);
        return Err(FieldError::TooLarge {
            cell,
            support,
            blocks,
            gib: blocks * BLOCK_BYTES / gib,
            avail_gib: avail / gib,
        });
    }
    Ok(())
}

fn sample_with<S: Splatter>(
    make: impl FnOnce(&[u32]) -> S,
    input: &FieldInput<'_>,
    deep_above: Option<f32>,
) -> Result<SparseField, FieldError> {
    let cell = input.cell;
    if !(cell.is_finite() && cell > 0.0) {
        return Err(FieldError::BadCellSize(cell));
    }
    if !(input.h.is_finite() && input.h > 0.0) {
        return Err(FieldError::BadSmoothingLength(input.h));
    }
    if input.positions.len() != input.volumes.len() {
        return Err(FieldError::Inconsistent(format!(
            "{} positions but {} volumes",
            input.positions.len(),
            input.volumes.len()
        )));
    }
    if input.positions.is_empty() {
        return Ok(SparseField::empty(cell));
    }
    let bin_len = cell * BIN as f32;
    let binned = bin(input, bin_len)?;
    let kernel = make(&binned.order);
    let support = kernel.reach();
    check_size(&binned, &kernel, cell, support)?;
    let active = active_blocks(&binned, &kernel, cell);
    let index: HashMap<u64, u32> = active
        .iter()
        .enumerate()
        .map(|(i, &k)| (k, i as u32))
        .collect();
    let grid = Blocks {
        binned: &binned,
        kernel: &kernel,
        cell,
        reach: (support / bin_len).ceil() as i64,
    };
    let blocks = match deep_above {
        Some(threshold) => fill_or_deep(&grid, &active, &index, threshold),
        None => active
            .par_iter()
            .map(|&key| grid.fill(unpack(key)))
            .collect(),
    };
    Ok(SparseField {
        cell,
        blocks,
        index,
    })
}

/// The stored blocks' keys, sorted: those overlapping the support box of some particle
/// block's particles, grown by one cell downwards (see the module doc).
fn active_blocks<S: Splatter>(binned: &Binned, kernel: &S, cell: f32) -> Vec<u64> {
    let mut active: Vec<u64> = binned
        .list
        .par_iter()
        .flat_map_iter(|&(_, s, e)| {
            let (b0, b1) = support_blocks(binned, (s as usize, e as usize), kernel, cell);
            let mut keys = Vec::new();
            for x in b0[0]..=b1[0] {
                for y in b0[1]..=b1[1] {
                    for z in b0[2]..=b1[2] {
                        keys.push(pack([x, y, z]));
                    }
                }
            }
            keys
        })
        .collect();
    active.par_sort_unstable();
    active.dedup();
    active
}

/// The binned particles and their kernel, as the blocks of the grid see them.
struct Blocks<'a, S> {
    binned: &'a Binned,
    kernel: &'a S,
    cell: f32,
    /// How many bins away from a block a particle can still reach it.
    reach: i64,
}

impl<S: Splatter> Blocks<'_, S> {
    /// The particle ranges (into the binned arrays) that can reach block `coord`: the bins
    /// from `reach` below the block's own to `reach` above them.
    fn sources(&self, coord: [i64; 3]) -> Vec<(usize, usize)> {
        const PER: i64 = (BLOCK / BIN) as i64;
        let (lo, hi) = (-self.reach, PER - 1 + self.reach);
        let c = coord.map(|v| v * PER);
        let mut sources = Vec::with_capacity(64);
        for dx in lo..=hi {
            for dy in lo..=hi {
                for dz in lo..=hi {
                    let nb = [c[0] + dx, c[1] + dy, c[2] + dz];
                    if let Some(&(s, e)) = self.binned.ranges.get(&pack(nb)) {
                        sources.push((s as usize, e as usize));
                    }
                }
            }
        }
        sources
    }

    /// Block `coord` sampled at every point.
    fn fill(&self, coord: [i64; 3]) -> Block {
        let mut values = vec![0.0f32; BLOCK_POINTS].into_boxed_slice();
        let lat = Lattice::new(coord, 1, self.cell);
        splat_all::<S, BLOCK>(self, &lat, &self.sources(coord), &mut values);
        let (min, max) = values
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        Block {
            coord,
            values,
            min,
            max,
        }
    }
}

/// The `active` blocks, each filled at every point or, when deep (see
/// [`sample_with_deep`]), stored as one constant: its smallest coarse value.
///
/// The field is sampled on the coarse sub-grid (stride `S`, [`coarse_stride`]) of the
/// blocks that may be deep ([`deep_candidates`]); every other block is filled first. A
/// candidate is deep when its own coarse values and its neighbours' points on the coarse
/// sub-grid next to it (the layer at `-S` below, the two layers at `16` and `16 + S` above;
/// a filled neighbour's exact values there, a candidate's coarse ones) all exceed
/// `threshold`: every point from `-S` to `16 + S` is then inside, so a crossing edge ends
/// at the nearest on a point `-S` or `16 + S` or beyond, and both its ends and their
/// central-difference neighbours (marching cubes' normals) lie in sampled blocks. The mesh
/// is the one of the exact field. The candidates that are not deep are filled last.
fn fill_or_deep<S: Splatter>(
    grid: &Blocks<'_, S>,
    active: &[u64],
    index: &HashMap<u64, u32>,
    threshold: f32,
) -> Vec<Block> {
    let Some(stride) = coarse_stride(grid) else {
        return active
            .par_iter()
            .map(|&key| grid.fill(unpack(key)))
            .collect();
    };
    let candidate = deep_candidates(grid, active);
    let sampled: Vec<Sampled> = active
        .par_iter()
        .zip(&candidate)
        .map(|(&key, &candidate)| {
            let coord = unpack(key);
            if candidate {
                Sampled::Coarse(coarse_values(grid, coord, stride, &grid.sources(coord)))
            } else {
                Sampled::Filled(grid.fill(coord))
            }
        })
        .collect();
    let around = Around {
        sampled: &sampled,
        index,
        n: BLOCK / stride,
        stride,
    };
    let verdict: Vec<Option<f32>> = (0..active.len())
        .into_par_iter()
        .map(|i| around.deep_value(i, unpack(active[i]), threshold))
        .collect();
    sampled
        .into_par_iter()
        .zip(verdict)
        .zip(active)
        .map(|((sampled, verdict), &key)| match (sampled, verdict) {
            (Sampled::Filled(block), _) => block,
            (Sampled::Coarse(_), Some(v)) => Block {
                coord: unpack(key),
                values: Box::new([]),
                min: v,
                max: v,
            },
            (Sampled::Coarse(_), None) => grid.fill(unpack(key)),
        })
        .collect()
}

/// The stride `S` of the deep pass's coarse sub-grid: the largest power of two up to
/// [`BLOCK`] with `S * cell <= h`; none when that is 1 (no block can be deep).
fn coarse_stride<S: Splatter>(grid: &Blocks<'_, S>) -> Option<usize> {
    let mut stride = BLOCK;
    while stride > 1 && stride as f32 * grid.cell > grid.kernel.h() {
        stride /= 2;
    }
    (stride >= 2).then_some(stride)
}

/// An active block after the first step of [`fill_or_deep`].
enum Sampled {
    /// A candidate's values on the coarse sub-grid, `(i * n + j) * n + k`.
    Coarse(Vec<f32>),
    /// Every point.
    Filled(Block),
}

/// The sampled blocks and their index, for the deep test of each candidate.
struct Around<'a> {
    sampled: &'a [Sampled],
    index: &'a HashMap<u64, u32>,
    /// Coarse points per block edge, and the stride between them.
    n: usize,
    stride: usize,
}

impl Around<'_> {
    /// `Some(c)`, c the smallest coarse value of candidate `i` at `coord`, when it and the
    /// coarse points of its 26 neighbours next to it all exceed `threshold`; else `None`
    /// (also for a block that is no candidate, or one with a neighbour not stored).
    fn deep_value(&self, i: usize, coord: [i64; 3], threshold: f32) -> Option<f32> {
        let Sampled::Coarse(own) = &self.sampled[i] else {
            return None;
        };
        let own = own.iter().copied().fold(f32::INFINITY, f32::min);
        if own <= threshold {
            return None;
        }
        let n = self.n;
        // The coarse index range of a neighbour at offset o (-1, 0, 1) that borders a block.
        let span = |o: i64| match o {
            -1 => (n - 1, n),
            0 => (0, n),
            _ => (0, 2.min(n)),
        };
        for o in (0..27i64).filter(|&o| o != 13) {
            let d = [o % 3 - 1, (o / 3) % 3 - 1, o / 9 - 1];
            let j = *self
                .index
                .get(&pack([coord[0] + d[0], coord[1] + d[1], coord[2] + d[2]]))?;
            let value = |x: usize, y: usize, z: usize| match &self.sampled[j as usize] {
                Sampled::Coarse(v) => v[(x * n + y) * n + z],
                Sampled::Filled(b) => {
                    let s = self.stride;
                    b.get(local(x * s, y * s, z * s))
                }
            };
            let (sx, sy, sz) = (span(d[0]), span(d[1]), span(d[2]));
            for x in sx.0..sx.1 {
                for y in sy.0..sy.1 {
                    for z in sz.0..sz.1 {
                        if value(x, y, z) <= threshold {
                            return None;
                        }
                    }
                }
            }
        }
        Some(own)
    }
}

/// Which of the `active` blocks [`fill_or_deep`] tries: those whose bins, and the ring of bins
/// around them (half a block on each side), are all at least half filled with particle
/// volume. The others skip the coarse pass. This is a shortcut only; the coarse values
/// decide. (With the block's own bins only, the blocks along the surface were tried too and
/// nearly all failed: on the 176k dam-break 350 candidates, 112 deep, and the other 238 paid
/// a coarse pass, 0.45G instructions, before being filled. A deep block needs c above the
/// margin a coarse step beyond its faces, which a surface crossing the next bin's nearer half
/// rules out.)
fn deep_candidates<S: Splatter>(grid: &Blocks<'_, S>, active: &[u64]) -> Vec<bool> {
    const PER: i64 = (BLOCK / BIN) as i64;
    let half_full = 0.5 * (BIN as f32 * grid.cell).powi(3);
    let binned = grid.binned;
    let full_bins: std::collections::HashSet<u64> = binned
        .list
        .iter()
        .filter(|&&(_, s, e)| binned.vol[s as usize..e as usize].iter().sum::<f32>() >= half_full)
        .map(|&(k, _, _)| k)
        .collect();
    active
        .par_iter()
        .map(|&key| {
            let c = unpack(key).map(|v| v * PER);
            (-1..=PER).all(|x| {
                (-1..=PER).all(|y| {
                    (-1..=PER).all(|z| full_bins.contains(&pack([c[0] + x, c[1] + y, c[2] + z])))
                })
            })
        })
        .collect()
}

/// The field on the block's points `origin + stride * (i, j, k)`, at `(i * n + j) * n + k`
/// with `n = BLOCK / stride`.
fn coarse_values<S: Splatter>(
    grid: &Blocks<'_, S>,
    coord: [i64; 3],
    stride: usize,
    sources: &[(usize, usize)],
) -> Vec<f32> {
    let n = BLOCK / stride;
    let mut values = vec![0.0f32; n * n * n];
    let lat = Lattice::new(coord, stride as i64, grid.cell);
    match n {
        8 => splat_all::<S, 8>(grid, &lat, sources, &mut values),
        4 => splat_all::<S, 4>(grid, &lat, sources, &mut values),
        2 => splat_all::<S, 2>(grid, &lat, sources, &mut values),
        _ => splat_all::<S, 1>(grid, &lat, sources, &mut values),
    }
    values
}

/// The points of one block that a splat adds to: `N` per axis, point `i` along axis `a` at
/// grid index `origin[a] + i * stride` (so at `(origin[a] + i * stride) * cell` m), its
/// value at `(i * N + j) * N + k`. A block's own points have stride 1 and `N = BLOCK`; the
/// deep pass's coarse points a larger stride.
struct Lattice {
    origin: [i64; 3],
    stride: i64,
    inv: f32,
    /// `coord[a][i]`: the coordinate (m) of lattice point `i` along axis `a`, tabled once per
    /// lattice (a row's y and a particle's x and z then cost a load, not an integer product
    /// and a conversion; the values are the same).
    coord: [[f32; BLOCK]; 3],
}

impl Lattice {
    fn new(block: [i64; 3], stride: i64, cell: f32) -> Self {
        let origin = block.map(|v| v * B);
        let coord = [0, 1, 2].map(|a| {
            let mut c = [0.0f32; BLOCK];
            for (i, v) in c.iter_mut().enumerate() {
                *v = (origin[a] + i as i64 * stride) as f32 * cell;
            }
            c
        });
        Lattice {
            origin,
            stride,
            inv: 1.0 / cell,
            coord,
        }
    }

    /// Coordinate (m) of lattice point `i` (`0..N`) along axis `a`.
    #[inline(always)]
    fn at(&self, a: usize, i: i64) -> f32 {
        self.coord[a][i as usize]
    }

    /// The lattice points along axis `a` between grid indices `lo` and `hi` (inclusive):
    /// an inclusive range of lattice indices, empty when the first exceeds the second.
    #[inline(always)]
    fn clip<const N: usize>(&self, (lo, hi): (i64, i64), a: usize) -> (i64, i64) {
        // The stride is BLOCK / N: a constant, so the divisions below are shifts.
        let (o, s) = (self.origin[a], (BLOCK / N) as i64);
        debug_assert_eq!(s, self.stride);
        (
            (lo - o + s - 1).div_euclid(s).max(0),
            (hi - o).div_euclid(s).min(N as i64 - 1),
        )
    }

    /// The lattice points along axis `a` within `half` of coordinate `c` (m).
    #[inline(always)]
    fn range<const N: usize>(&self, c: f32, half: f32, a: usize) -> (i64, i64) {
        let lo = ((c - half) * self.inv).ceil() as i64;
        let hi = ((c + half) * self.inv).floor() as i64;
        self.clip::<N>((lo, hi), a)
    }
}

/// Adds every particle of `sources` (ranges into the binned arrays) to the lattice's
/// values, with AVX2 where the CPU has it (the same arithmetic with wider registers: the
/// values do not change, as no operation is fused).
fn splat_all<S: Splatter, const N: usize>(
    grid: &Blocks<'_, S>,
    lat: &Lattice,
    sources: &[(usize, usize)],
    values: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { splat_all_avx2::<S, N>(grid, lat, sources, values) };
        }
    }
    splat_all_generic::<S, N>(grid, lat, sources, values)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn splat_all_avx2<S: Splatter, const N: usize>(
    grid: &Blocks<'_, S>,
    lat: &Lattice,
    sources: &[(usize, usize)],
    values: &mut [f32],
) {
    splat_all_generic::<S, N>(grid, lat, sources, values)
}

#[inline(always)]
fn splat_all_generic<S: Splatter, const N: usize>(
    grid: &Blocks<'_, S>,
    lat: &Lattice,
    sources: &[(usize, usize)],
    values: &mut [f32],
) {
    let (pos, vol) = (&grid.binned.pos, &grid.binned.vol);
    for &(s, e) in sources {
        for i in s..e {
            grid.kernel.splat::<N>(values, lat, pos[i], vol[i], i);
        }
    }
}

/// The z offsets of a particle's rows: the rows' points are visited in whole chunks of
/// [`LANES`] (or one chunk of `N` where a row is shorter), fixed-length loops that
/// vectorise without a scalar remainder. The chunks start at the particle's lowest point
/// (moved down where the last would leave the row), so a particle spanning up to `LANES`
/// points costs one chunk per row wherever it lies. Every point of a chunk gets the
/// kernel's value: exactly 0 outside the support (the row form clamps at q = 2), so the
/// padding points are unchanged.
struct Chunks {
    /// Lattice index of the first chunk's first point.
    start: usize,
    count: usize,
    /// dz at each point of the chunks (m).
    dz: [f32; 2 * LANES],
    /// dz^2 at each point of the chunks (m^2).
    dz2: [f32; 2 * LANES],
    /// The smallest dz^2 of each chunk: a row at squared distance `dxy` from the particle
    /// reaches chunk c only if `dxy + min[c]` is inside the support.
    min: [f32; 2],
}

impl Chunks {
    /// The chunks covering lattice points `z0..=z1` (non-empty) along z, `pz` the
    /// particle's z (m).
    #[inline(always)]
    fn new<const N: usize>(lat: &Lattice, (z0, z1): (i64, i64), pz: f32) -> Self {
        let (start, count, width) = if N <= LANES {
            (0, 1, N)
        } else {
            let count = ((z1 - z0 + 1) as usize).div_ceil(LANES);
            ((z0 as usize).min(N - count * LANES), count, LANES)
        };
        let mut out = Chunks {
            start,
            count,
            dz: [0.0; 2 * LANES],
            dz2: [0.0; 2 * LANES],
            min: [f32::INFINITY; 2],
        };
        for c in 0..count {
            for l in 0..width {
                let dz = lat.at(2, (start + c * width + l) as i64) - pz;
                out.dz[c * width + l] = dz;
                out.dz2[c * width + l] = dz * dz;
                out.min[c] = out.min[c].min(dz * dz);
            }
        }
        out
    }

    /// Adds `value(dxy + dz^2)` to every point of the chunks of the row starting at `row`
    /// whose chunk reaches within `r2max` of the particle.
    #[inline(always)]
    fn add<const N: usize>(
        &self,
        values: &mut [f32],
        row: usize,
        dxy: f32,
        r2max: f32,
        value: impl Fn(f32) -> f32,
    ) {
        if N <= LANES {
            if dxy + self.min[0] < r2max {
                let chunk: &mut [f32; N] = (&mut values[row..row + N])
                    .try_into()
                    .expect("a row is N long");
                let dz2: &[f32; N] = self.dz2[..N].try_into().expect("N <= LANES");
                for (v, &d) in chunk.iter_mut().zip(dz2) {
                    *v += value(dxy + d);
                }
            }
            return;
        }
        for c in 0..self.count {
            if dxy + self.min[c] < r2max {
                let s = row + self.start + c * LANES;
                let chunk: &mut [f32; LANES] = (&mut values[s..s + LANES])
                    .try_into()
                    .expect("a chunk is LANES long");
                let dz2: &[f32; LANES] = self.dz2[c * LANES..(c + 1) * LANES]
                    .try_into()
                    .expect("two chunks");
                for (v, &d) in chunk.iter_mut().zip(dz2) {
                    *v += value(dxy + d);
                }
            }
        }
    }
}

impl Chunks {
    /// Adds `value(q2)` to every point of the chunks of the row starting at `row`, with
    /// `q2 = c0 + dz (c1 + c2 dz)` the ellipsoid's quadratic form along the row, skipping a
    /// chunk whose smallest q2 (at the parabola's vertex `-c1 / 2 c2`, clamped to the
    /// chunk's dz range) is outside the support `q2 < 4` (with a margin for rounding:
    /// `value` is exactly 0 there anyway).
    #[inline(always)]
    fn add_quadratic<const N: usize>(
        &self,
        values: &mut [f32],
        row: usize,
        (c0, c1, c2): (f32, f32, f32),
        vertex: f32,
        value: impl Fn(f32) -> f32,
    ) {
        const REACH: f32 = 4.0 * (1.0 + 1e-4);
        let width = if N <= LANES { N } else { LANES };
        let count = if N <= LANES { 1 } else { self.count };
        for c in 0..count {
            let (lo, hi) = (self.dz[c * width], self.dz[c * width + width - 1]);
            // The vertex clamped to [lo, hi] by comparisons (f32::max and min also handle
            // NaN, which costs four more instructions per chunk; the ellipsoids are finite).
            let t = if vertex < lo {
                lo
            } else if vertex > hi {
                hi
            } else {
                vertex
            };
            if c0 + t * (c1 + c2 * t) >= REACH {
                continue;
            }
            let s = row + self.start + c * width;
            let dz = &self.dz[c * width..c * width + width];
            for (v, &d) in values[s..s + width].iter_mut().zip(dz) {
                *v += value(c0 + d * (c1 + c2 * d));
            }
        }
    }
}

/// Adds `vol * W(|x - p|)` to every point x of the lattice with |x - p| < 2h. The per-row
/// work is two products and a sum: the x range is set once per particle, the y range once
/// per x, and the z chunks with their dz^2 once per particle ([`Chunks`]).
#[inline(always)]
fn splat_sphere<K: Kernel, const N: usize>(
    kernel: &K,
    values: &mut [f32],
    lat: &Lattice,
    p: [f32; 3],
    vol: f32,
) {
    let support = kernel.support();
    let r2max = support * support;
    let z = lat.range::<N>(p[2], support, 2);
    if z.0 > z.1 {
        return;
    }
    let chunks = Chunks::new::<N>(lat, z, p[2]);
    let (x0, x1) = lat.range::<N>(p[0], support, 0);
    for x in x0..=x1 {
        let dx = lat.at(0, x) - p[0];
        let rx = r2max - dx * dx;
        if rx <= 0.0 {
            continue;
        }
        let (y0, y1) = lat.range::<N>(p[1], rx.sqrt(), 1);
        for y in y0..=y1 {
            let dy = lat.at(1, y) - p[1];
            let dxy = dx * dx + dy * dy;
            let row = (x as usize * N + y as usize) * N;
            chunks.add::<N>(values, row, dxy, r2max, |r2| vol * kernel.w_row(r2.sqrt()));
        }
    }
}

/// Adds `vol det(G) P(|G (x - p)|)` to every lattice point x inside the ellipsoid
/// `|G (x - p)| < 2`. The x range is the ellipsoid's bounding box; for each x the y range
/// is the exact chord of the ellipsoid's shadow on the (x, y) plane (the Schur complement
/// of `Q`'s zz entry); the z chunks and their dz are set once per particle ([`Chunks`]), and
/// a row costs its quadratic's two coefficients and a test per chunk
/// ([`Chunks::add_quadratic`]) before its lanes are evaluated (points outside the ellipsoid
/// get P = 0 exactly).
#[inline(always)]
fn splat_ellipsoid<K: Kernel, const N: usize>(
    profile: &K,
    values: &mut [f32],
    lat: &Lattice,
    p: [f32; 3],
    vol: f32,
    e: &Ellipsoid,
) {
    let z = lat.range::<N>(p[2], e.extent[2], 2);
    if z.0 > z.1 {
        return;
    }
    let chunks = Chunks::new::<N>(lat, z, p[2]);
    let amp = vol * e.det;
    let [qxx, qyy, qzz, qxy, qxz, qyz] = e.q;
    let shadow = Shadow::new(e);
    let c2 = qzz;
    let inv2c2 = 0.5 / c2;
    let (x0, x1) = lat.range::<N>(p[0], e.extent[0], 0);
    for x in x0..=x1 {
        let dx = lat.at(0, x) - p[0];
        let Some((centre, half)) = shadow.chord(dx) else {
            continue;
        };
        let (y0, y1) = lat.range::<N>(p[1] + centre, half, 1);
        for y in y0..=y1 {
            let dy = lat.at(1, y) - p[1];
            let c1 = 2.0 * (qxz * dx + qyz * dy);
            let c0 = qxx * dx * dx + qyy * dy * dy + 2.0 * qxy * dx * dy;
            let row = (x as usize * N + y as usize) * N;
            chunks.add_quadratic::<N>(values, row, (c0, c1, c2), -c1 * inv2c2, |q2| {
                amp * profile.w_row(q2.max(0.0).sqrt())
            });
        }
    }
}

/// The shadow of an ellipsoid `d^T Q d < 4` on the (x, y) plane: the ellipse
/// `[dx dy] S [dx dy]^T < 4`, S the Schur complement of `Q_zz` (the smallest q2 over dz
/// for a given dx, dy).
struct Shadow {
    /// `S_xy / S_yy`: the chord's centre is at `dy = -ratio dx`.
    ratio: f32,
    /// `S_xx - S_xy^2 / S_yy`: the smallest q2 over dy and dz at a given dx is `a dx^2`.
    a: f32,
    inv_syy: f32,
    /// Added to every half chord (m), for rounding: rows outside get P = 0 exactly.
    pad: f32,
}

impl Shadow {
    #[inline(always)]
    fn new(e: &Ellipsoid) -> Self {
        let [qxx, qyy, qzz, qxy, qxz, qyz] = e.q.map(f64::from);
        let sxx = qxx - qxz * qxz / qzz;
        let sxy = qxy - qxz * qyz / qzz;
        let syy = qyy - qyz * qyz / qzz;
        Shadow {
            ratio: (sxy / syy) as f32,
            a: (sxx - sxy * sxy / syy) as f32,
            inv_syy: (1.0 / syy) as f32,
            pad: 1e-3 * e.extent[1],
        }
    }

    /// The centre offset and half length (m) of the chord at `dx`, or none when the plane
    /// x = dx misses the ellipsoid (by more than the padding).
    #[inline(always)]
    fn chord(&self, dx: f32) -> Option<(f32, f32)> {
        let rest = 4.0 - self.a * dx * dx;
        let half = (rest.max(0.0) * self.inv_syy).sqrt() + self.pad;
        (rest > -1e-3 * 4.0).then_some((-self.ratio * dx, half))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(input: &FieldInput<'_>, x: [f32; 3]) -> f64 {
        input
            .positions
            .iter()
            .zip(input.volumes)
            .map(|(p, &v)| {
                let r =
                    ((x[0] - p[0]).powi(2) + (x[1] - p[1]).powi(2) + (x[2] - p[2]).powi(2)).sqrt();
                v as f64 * input.kernel.w(r, input.h) as f64
            })
            .sum()
    }

    #[test]
    fn sparse_field_matches_brute_force_everywhere() {
        // A scattered cloud, crossing block borders and negative coordinates.
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 40) as f32 / (1u64 << 24) as f32
        };
        let positions: Vec<[f32; 3]> = (0..300)
            .map(|_| [rnd() * 3.0 - 1.5, rnd() * 2.0 - 0.3, rnd() - 0.5])
            .collect();
        let volumes: Vec<f32> = (0..300).map(|_| 0.001 + 0.002 * rnd()).collect();
        for kernel in [KernelKind::CubicSpline, KernelKind::WendlandC2] {
            let input = FieldInput {
                positions: &positions,
                volumes: &volumes,
                kernel,
                h: 0.13,
                cell: 0.05,
            };
            let field = sample(&input).unwrap();
            let mut nonzero = 0;
            // Every point of a box enclosing the cloud and its support, stored or not.
            for i in -40..=40 {
                for j in -16..=36 {
                    for k in -16..=16 {
                        let x = [i as f32 * 0.05, j as f32 * 0.05, k as f32 * 0.05];
                        let want = brute(&input, x);
                        let got = field.value([i, j, k]) as f64;
                        assert!(
                            (got - want).abs() < 1e-5 * (1.0 + want.abs()),
                            "{kernel:?} at {x:?}: {got} vs {want}"
                        );
                        nonzero += (want > 0.0) as usize;
                    }
                }
            }
            assert!(nonzero > 10_000, "test box too empty: {nonzero}");
        }
    }

    #[test]
    fn anisotropic_field_matches_brute_force_everywhere() {
        // A jittered slab, whose surface particles get flattened, tilted ellipsoids.
        let mut s = 99u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 40) as f32 / (1u64 << 24) as f32 - 0.5
        };
        let dx = 0.1f32;
        let mut positions = Vec::new();
        for i in -6..=6 {
            for j in -2..=2 {
                for k in -6..=6 {
                    let p = [i as f32, j as f32, k as f32].map(|v| v * dx);
                    positions.push([
                        p[0] + 0.3 * dx * rnd(),
                        p[1] + 0.3 * dx * rnd(),
                        p[2] + 0.3 * dx * rnd(),
                    ]);
                }
            }
        }
        let volumes = vec![dx * dx * dx; positions.len()];
        let h = 1.3 * dx;
        let k = crate::anisotropy::kernels(&positions, h, dx, &Default::default());
        assert!(k.ellipsoids.iter().any(|e| e.extent[1] < 0.9 * e.extent[0]));
        for kernel in [KernelKind::CubicSpline, KernelKind::WendlandC2] {
            let input = FieldInput {
                positions: &k.centres,
                volumes: &volumes,
                kernel,
                h,
                cell: 0.05,
            };
            let field = sample_anisotropic(&input, &k.ellipsoids, None).unwrap();
            for i in -24..=24 {
                for j in -14..=14 {
                    for kk in -24..=24 {
                        let x = [i as f32 * 0.05, j as f32 * 0.05, kk as f32 * 0.05];
                        let want: f64 = k
                            .centres
                            .iter()
                            .zip(&k.ellipsoids)
                            .map(|(p, e)| {
                                let d = [x[0] - p[0], x[1] - p[1], x[2] - p[2]];
                                let q = (e.q2(d).max(0.0) as f64).sqrt();
                                dx.powi(3) as f64 * e.det as f64 * kernel.w(q as f32, 1.0) as f64
                            })
                            .sum();
                        let got = field.value([i, j, kk]) as f64;
                        assert!(
                            (got - want).abs() < 1e-5 * (1.0 + want.abs()),
                            "{kernel:?} at {x:?}: {got} vs {want}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn lattice_interior_is_one() {
        // On a lattice, sum V W ~ 1 inside (the kernels integrate to 1).
        let dx = 0.1f32;
        let mut positions = Vec::new();
        for i in -8..=8 {
            for j in -8..=8 {
                for k in -8..=8 {
                    positions.push([i as f32 * dx, j as f32 * dx, k as f32 * dx]);
                }
            }
        }
        let volumes = vec![dx * dx * dx; positions.len()];
        let input = FieldInput {
            positions: &positions,
            volumes: &volumes,
            kernel: KernelKind::CubicSpline,
            h: 1.3 * dx,
            cell: 0.05,
        };
        let field = sample(&input).unwrap();
        let c = field.value([1, 3, -2]);
        assert!((c - 1.0).abs() < 0.01, "c = {c}");
        assert_eq!(field.value([100, 0, 0]), 0.0);
    }

    #[test]
    fn empty_input_and_bad_values() {
        let none = FieldInput {
            positions: &[],
            volumes: &[],
            kernel: KernelKind::CubicSpline,
            h: 0.1,
            cell: 0.05,
        };
        assert!(sample(&none).unwrap().blocks.is_empty());
        let bad = FieldInput { cell: -1.0, ..none };
        assert_eq!(sample(&bad).unwrap_err(), FieldError::BadCellSize(-1.0));
        let far = FieldInput {
            positions: &[[1e9, 0.0, 0.0]],
            volumes: &[1.0],
            ..none
        };
        assert!(matches!(
            sample(&far).unwrap_err(),
            FieldError::OutOfRange { index: 0, .. }
        ));
        // Issue 15, found by fuzzing the frame reader: a finite coordinate whose block index
        // overflows (-3e38 / 0.8 is -inf in f32) panicked on i64::MIN.abs().
        let overflow = FieldInput {
            positions: &[[-3e38, 0.0, 0.0], [0.0, 3.4e38, 0.0]],
            volumes: &[1.0, 1.0],
            ..none
        };
        assert!(matches!(
            sample(&overflow).unwrap_err(),
            FieldError::OutOfRange { index: 0, .. }
        ));
    }

    /// Issue 15: a frame whose smoothing length is huge for its spacing (`ooze_h 50` at
    /// dx = 0.1) grew past 1 GB, and a tiny cell (`--cell-size 0.001`) aborted on a 2.2 GB
    /// allocation. Both are refused before any grid is allocated, naming the keys.
    #[test]
    fn a_grid_too_large_for_memory_is_refused_before_it_is_built() {
        let positions: Vec<[f32; 3]> = (0..80)
            .map(|i| {
                [
                    0.1 * (i % 4) as f32,
                    0.1 * ((i / 4) % 4) as f32,
                    0.1 * (i / 16) as f32,
                ]
            })
            .collect();
        let volumes = vec![1e-3; positions.len()];
        let huge_h = FieldInput {
            positions: &positions,
            volumes: &volumes,
            kernel: KernelKind::CubicSpline,
            h: 50.0,
            cell: 0.05,
        };
        let err = sample(&huge_h).unwrap_err();
        assert!(matches!(err, FieldError::TooLarge { .. }), "{err}");
        let msg = err.to_string();
        assert!(
            msg.contains("mesh.cell_size") && msg.contains("ooze_h"),
            "{msg}"
        );
        // Found by fuzzing: a support so large its block range overflows i64.
        let overflow = FieldInput { h: 1e30, ..huge_h };
        assert!(matches!(
            sample(&overflow).unwrap_err(),
            FieldError::TooLarge { .. }
        ));
        let tiny_cell = FieldInput {
            h: 0.13,
            cell: 0.0001,
            ..huge_h
        };
        assert!(matches!(
            sample(&tiny_cell).unwrap_err(),
            FieldError::TooLarge { .. }
        ));
        // The same particles at the default settings are meshed.
        let fine = FieldInput {
            h: 0.13,
            cell: 0.05,
            ..huge_h
        };
        assert!(!sample(&fine).unwrap().blocks.is_empty());
    }
}
