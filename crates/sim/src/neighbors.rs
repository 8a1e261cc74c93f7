//! Uniform-grid neighbour search (the paper's grid of cells of edge 2h).
//!
//! Particles are counting-sorted by cell, one axis fastest (the *row* axis), then a second,
//! then the *layer* axis, so the particles of one cell, and of three cells adjacent along
//! the row axis, are contiguous in memory. A particle's neighbours within the kernel
//! support are then in 9 contiguous index ranges (the 3 x 3 rows of cells around it). Each
//! sort picks the layer axis from the particles' positions alone ([`Grid::sort`]): the
//! one whose layers split the work most evenly, which is what bounds the passes' 2-thread
//! speed. All buffers are allocated once; [`Grid::sort`] allocates nothing.
//!
//! Each pair is evaluated once in both passes: the particle that *owns* a pair finds it
//! (in the ranges of [`Grid::for_each_owned_range`]) and keeps it in its [`NeighborList`] (see
//! [`Grid::owned_bounds`]), and the pair's two contributions go to both particles. The owner's layer of cells is the
//! other's layer or the one below it, so a pass that runs the layers of one colour
//! ([`Grid::layer_colour`]) at a time writes disjoint memory from each layer, in an order
//! fixed by the geometry alone: results are the same for any number of threads.
//!
//! Code that needs a particle's whole neighbourhood (every `j`, both halves, e.g. a
//! pressure solver's `sum_j m_j grad W_ij`) calls [`Grid::for_each_neighbor`], or
//! [`Grid::for_each_neighbor_grad`] for the kernel gradient itself.

use crate::Real;
use glam::Vec3A;
use std::ops::Range;

/// A uniform grid over an axis-aligned domain with cells of edge `cell` (= 2h).
#[derive(Clone, Debug)]
pub struct Grid {
    origin: Vec3A,
    /// Cells per metre along each axis (1 / cell edge).
    inv_cell: Vec3A,
    dims: [usize; 3],
    /// The axes of the sort order (indices into x, y, z): `order[0]` the row axis
    /// (fastest), `order[2]` the layer axis (slowest). Chosen by each [`Grid::sort`].
    order: [usize; 3],
    /// `dims` in sort order: `dims[order[k]]`.
    sorted_dims: [usize; 3],
    /// Particles per layer of cells along each axis at the last sort, for the choice of
    /// the layer axis.
    per_layer: [Vec<u32>; 3],
    /// Period along each periodic axis (the domain's extent), 0 along the others.
    period: Vec3A,
    periodic: [bool; 3],
    /// `cell_start[c]..cell_start[c + 1]` is the sorted range of cell `c`.
    cell_start: Vec<u32>,
    /// Cell index of each particle (in the order given to `sort`).
    cell_of: Vec<u32>,
    /// `perm[k]`: which old particle index goes to sorted position `k`.
    perm: Vec<u32>,
    /// Sorted positions as three coordinate arrays, for the vectorised range filter
    /// (`GROUP` elements of padding at the end): the positions of the last
    /// [`Grid::store_positions`], the *reference* positions of a Verlet skin.
    soa: [Vec<Real>; 3],
    /// The Verlet skin (m): the particles may have moved up to `skin / 2` each since the
    /// reference positions were stored ([`Grid::set_skin`]).
    skin: Real,
}

/// Candidates the range filter tests at once.
const GROUP: usize = 8;

/// A particle outside the grid's domain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutOfDomain {
    pub index: usize,
    pub position: Vec3A,
}

impl Grid {
    /// A grid over `[min, max]` with cells of edge `cell`, for up to `capacity` particles.
    pub fn new(min: Vec3A, max: Vec3A, cell: Real, capacity: usize) -> Grid {
        Grid::with_periodic(min, max, cell, capacity, [false; 3])
    }

    /// As [`Grid::new`], periodic along the axes marked: there the domain's extent L is
    /// split into `floor(L / cell)` cells (so each is at least `cell` long; at least 3 are
    /// needed so that a particle's neighbour cells are distinct), and neighbours are found
    /// across the faces with their periodic image.
    pub(crate) fn with_periodic(
        min: Vec3A,
        max: Vec3A,
        cell: Real,
        capacity: usize,
        periodic: [bool; 3],
    ) -> Grid {
        let extent = max - min;
        let mut dims = [1usize; 3];
        let mut inv_cell = Vec3A::splat(1.0 / cell);
        let mut period = Vec3A::ZERO;
        for a in 0..3 {
            if periodic[a] {
                dims[a] = ((extent[a] / cell).floor() as usize).max(1);
                assert!(
                    dims[a] >= 3,
                    "periodic axis {a} needs at least 3 cells of edge {cell}"
                );
                inv_cell[a] = dims[a] as Real / extent[a];
                period[a] = extent[a];
            } else {
                dims[a] = ((extent[a] / cell).floor() as usize + 1).max(1);
            }
        }
        let cells = dims[0] * dims[1] * dims[2];
        Grid {
            origin: min,
            inv_cell,
            dims,
            order: [0, 1, 2],
            sorted_dims: dims,
            per_layer: dims.map(|d| vec![0; d]),
            period,
            periodic,
            cell_start: vec![0; cells + 1],
            cell_of: vec![0; capacity],
            perm: vec![0; capacity],
            // Padded so the range filter may load a whole group past a range's end.
            soa: [
                vec![0.0; capacity + GROUP],
                vec![0.0; capacity + GROUP],
                vec![0.0; capacity + GROUP],
            ],
            skin: 0.0,
        }
    }

    /// Lets the particles move up to `skin / 2` (m) each from the positions of the last
    /// [`Grid::store_positions`] before the next [`Grid::sort`]: the cell edge must be at
    /// least the largest search radius plus `skin`. [`Grid::for_each_neighbor`] then tests
    /// the stored positions against the radius plus the skin, and the current positions
    /// against the radius, so it finds exactly the pairs it finds right after a sort.
    pub(crate) fn set_skin(&mut self, skin: Real) {
        self.skin = skin;
    }

    /// Whether `x` lies in the grid's domain (a sort would place it).
    #[inline]
    pub(crate) fn contains(&self, x: Vec3A) -> bool {
        self.coords(x).is_some()
    }

    /// The position of particle `i` at the last [`Grid::store_positions`].
    #[inline(always)]
    pub(crate) fn reference(&self, i: usize) -> Vec3A {
        Vec3A::new(self.soa[0][i], self.soa[1][i], self.soa[2][i])
    }

    /// Number of cells along x, y, z.
    #[cfg(test)]
    pub(crate) fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Bytes the grid holds, for memory estimates.
    pub(crate) fn bytes(&self) -> usize {
        let per_layer: usize = self.per_layer.iter().map(Vec::len).sum();
        4 * (self.cell_start.len()
            + self.cell_of.len()
            + self.perm.len()
            + 3 * self.soa[0].len()
            + per_layer)
    }

    /// Bytes a grid over this domain would hold, without building it.
    pub(crate) fn bytes_for(min: Vec3A, max: Vec3A, cell: Real, capacity: usize) -> f64 {
        let e = (max - min) / cell;
        let d = (e.floor() + Vec3A::ONE).as_dvec3();
        4.0 * (d.x * d.y * d.z + d.x + d.y + d.z + 5.0 * capacity as f64)
    }

    #[inline]
    fn coords(&self, x: Vec3A) -> Option<[usize; 3]> {
        let c = (x - self.origin) * self.inv_cell;
        let f = [c.x, c.y, c.z];
        let mut out = [0usize; 3];
        for a in 0..3 {
            // NaN fails this comparison too.
            if !(f[a] >= 0.0 && (f[a] as usize) < self.dims[a]) {
                // A periodic coordinate exactly at the upper face rounds into range.
                if self.periodic[a] && f[a] >= 0.0 && (f[a] as usize) == self.dims[a] {
                    out[a] = self.dims[a] - 1;
                    continue;
                }
                return None;
            }
            out[a] = f[a] as usize;
        }
        Some(out)
    }

    /// The cell of `x` as coordinates in sort order (row, middle, layer), or None
    /// outside the domain.
    #[inline(always)]
    fn sorted_coords(&self, x: Vec3A) -> Option<[usize; 3]> {
        let c = self.coords(x)?;
        Some(self.order.map(|a| c[a]))
    }

    /// The cell index of coordinates in sort order.
    #[inline]
    fn index(&self, c: [usize; 3]) -> usize {
        c[0] + self.sorted_dims[0] * (c[1] + self.sorted_dims[1] * c[2])
    }

    /// The layer axis (0, 1, 2 for x, y, z) of the last sort.
    #[cfg(test)]
    pub(crate) fn layer_axis(&self) -> usize {
        self.order[2]
    }

    /// Bins `positions` and computes the sorting permutation (counting sort, stable).
    /// After this, [`Grid::permutation`] says how to reorder every particle array, and
    /// ranges refer to the *reordered* indices.
    ///
    /// The layer axis is chosen here, from the positions alone (so a run restored from
    /// a checkpoint sorts as the run that wrote it, and the result does not depend on the
    /// thread count): the passes run the layers' pairs as tasks, and two adjacent layers
    /// share particles, so they never run at once. The axis whose heaviest two adjacent
    /// layers hold the fewest particles wins (ties: z, then x, then y). The other two
    /// axes keep their x, y, z order, so a body laid out along z sorts as it always did.
    pub fn sort(&mut self, positions: &[Vec3A]) -> Result<(), OutOfDomain> {
        let n = positions.len();
        assert!(n <= self.perm.len(), "grid capacity exceeded");
        for counts in &mut self.per_layer {
            counts.fill(0);
        }
        for (i, &x) in positions.iter().enumerate() {
            let c = self.coords(x).ok_or(OutOfDomain {
                index: i,
                position: x,
            })?;
            for (counts, &k) in self.per_layer.iter_mut().zip(&c) {
                counts[k] += 1;
            }
        }
        self.choose_layer_axis();
        self.cell_start.fill(0);
        for (i, &x) in positions.iter().enumerate() {
            // In the domain: checked above.
            let c = self.sorted_coords(x).expect("binned above");
            let c = self.index(c);
            self.cell_of[i] = c as u32;
            self.cell_start[c + 1] += 1;
        }
        for c in 1..self.cell_start.len() {
            self.cell_start[c] += self.cell_start[c - 1];
        }
        // Stable placement using cell_start as running cursors, then shift back.
        for i in 0..n {
            let c = self.cell_of[i] as usize;
            let slot = self.cell_start[c];
            self.perm[slot as usize] = i as u32;
            self.cell_start[c] += 1;
        }
        for c in (1..self.cell_start.len()).rev() {
            self.cell_start[c] = self.cell_start[c - 1];
        }
        self.cell_start[0] = 0;
        Ok(())
    }

    /// Sets the sort order from [`Grid::per_layer`]: the layer axis whose heaviest pair of
    /// adjacent layers (the two ends too, along a periodic axis) holds the fewest
    /// particles. One task per layer, and adjacent layers one after the other: that pair
    /// bounds how much of the pass two threads can share (the bunny of `bunny_b` stands
    /// in 6-7 layers along z, two adjacent ones holding 65% of it, and in 10 along x).
    fn choose_layer_axis(&mut self) {
        let heaviest_pair = |a: usize| -> u32 {
            let w = &self.per_layer[a];
            let mut worst = w.iter().copied().max().unwrap_or(0);
            for k in 1..w.len() {
                worst = worst.max(w[k - 1] + w[k]);
            }
            if self.periodic[a] && w.len() > 1 {
                worst = worst.max(w[0] + w[w.len() - 1]);
            }
            worst
        };
        let mut layer = 2;
        let mut best = heaviest_pair(2);
        for a in [0, 1] {
            let w = heaviest_pair(a);
            if w < best {
                (layer, best) = (a, w);
            }
        }
        self.order = match layer {
            0 => [1, 2, 0],
            1 => [0, 2, 1],
            _ => [0, 1, 2],
        };
        self.sorted_dims = self.order.map(|a| self.dims[a]);
    }

    /// The permutation of the last [`Grid::sort`]: sorted slot `k` holds old particle `perm[k]`.
    pub fn permutation(&self, n: usize) -> &[u32] {
        &self.perm[..n]
    }

    /// The 9 contiguous rows (3 cells along the row axis each) around `x` in a grid without periodic
    /// axes. (Always inlined, so that the AVX filter of [`Grid::for_each_neighbor_avx`]
    /// compiles into its caller's instruction set.)
    #[inline(always)]
    fn for_each_row(&self, x: Vec3A, mut f: impl FnMut(Range<usize>)) {
        let Some(c) = self.sorted_coords(x) else {
            return;
        };
        let d = self.sorted_dims;
        let (x0, x1) = (c[0].saturating_sub(1), (c[0] + 1).min(d[0] - 1));
        for z in c[2].saturating_sub(1)..=(c[2] + 1).min(d[2] - 1) {
            for y in c[1].saturating_sub(1)..=(c[1] + 1).min(d[1] - 1) {
                let (first, last) = (self.index([x0, y, z]), self.index([x1, y, z]));
                let range = self.cell_start[first] as usize..self.cell_start[last + 1] as usize;
                if !range.is_empty() {
                    f(range);
                }
            }
        }
    }

    /// True when some axis is periodic.
    #[inline]
    pub(crate) fn is_periodic(&self) -> bool {
        self.periodic.iter().any(|&p| p)
    }

    /// The minimum-image form of a separation `d = x_i - x_j` (identity along
    /// non-periodic axes).
    #[inline]
    pub(crate) fn min_image(&self, mut d: Vec3A) -> Vec3A {
        for a in 0..3 {
            if self.periodic[a] {
                let l = self.period[a];
                d[a] -= l * (d[a] / l).round();
            }
        }
        d
    }

    /// Neighbour cell coordinate `c + o` along axis `a`, and the image shift of that
    /// cell's particles (+-period where it wrapped), or None outside a non-periodic grid.
    #[inline]
    fn neighbor_cell(&self, a: usize, c: usize, o: isize) -> Option<(usize, Real)> {
        let n = self.dims[a] as isize;
        let k = c as isize + o;
        if (0..n).contains(&k) {
            Some((k as usize, 0.0))
        } else if self.periodic[a] {
            Some((
                k.rem_euclid(n) as usize,
                if k < 0 {
                    -self.period[a]
                } else {
                    self.period[a]
                },
            ))
        } else {
            None
        }
    }

    /// Calls `f(range, shift)` for each contiguous sorted-index range of particles that
    /// may lie within one cell edge of `x`; a particle `j` of the range is seen at
    /// `x_j + shift` (its periodic image). Without periodic axes these are the 9 rows of 3
    /// cells along the row axis, each contiguous; a row that wraps is split per cell.
    /// (Always inlined, as [`Grid::for_each_row`].)
    #[inline(always)]
    pub(crate) fn for_each_neighbor_range(&self, x: Vec3A, mut f: impl FnMut(Range<usize>, Vec3A)) {
        if !self.is_periodic() {
            self.for_each_row(x, |range| f(range, Vec3A::ZERO));
            return;
        }
        let Some(c) = self.sorted_coords(x) else {
            return;
        };
        let [ax, ay, az] = self.order;
        let mut emit = |first: usize, last: usize, shift: Vec3A| {
            let range = self.cell_start[first] as usize..self.cell_start[last + 1] as usize;
            if !range.is_empty() {
                f(range, shift);
            }
        };
        // Coordinates in sort order (x the row axis, z the layer axis); the shift is a
        // vector along the physical axes.
        let shift = |sx: Real, sy: Real, sz: Real| {
            let mut s = Vec3A::ZERO;
            (s[ax], s[ay], s[az]) = (sx, sy, sz);
            s
        };
        for oz in -1..=1 {
            let Some((z, sz)) = self.neighbor_cell(az, c[2], oz) else {
                continue;
            };
            for oy in -1..=1 {
                let Some((y, sy)) = self.neighbor_cell(ay, c[1], oy) else {
                    continue;
                };
                let wraps_x = self.periodic[ax] && (c[0] == 0 || c[0] + 1 == self.dims[ax]);
                if wraps_x {
                    for ox in -1..=1 {
                        if let Some((xc, sx)) = self.neighbor_cell(ax, c[0], ox) {
                            let i = self.index([xc, y, z]);
                            emit(i, i, shift(sx, sy, sz));
                        }
                    }
                } else {
                    let (x0, x1) = (c[0].saturating_sub(1), (c[0] + 1).min(self.dims[ax] - 1));
                    emit(
                        self.index([x0, y, z]),
                        self.index([x1, y, z]),
                        shift(0.0, sy, sz),
                    );
                }
            }
        }
    }
}

impl Grid {
    /// Copies the sorted positions into the coordinate arrays the filter reads; call
    /// after reordering the particles by [`Grid::permutation`].
    pub fn store_positions(&mut self, sorted: &[Vec3A]) {
        for (k, x) in sorted.iter().enumerate() {
            self.soa[0][k] = x.x;
            self.soa[1][k] = x.y;
            self.soa[2][k] = x.z;
        }
    }

    /// Calls `f(j, x_i - x_j, |x_i - x_j|^2)` for every sorted particle `j` (including
    /// `i` itself) closer to `xi` than `sqrt(radius2)`, in increasing `j` order within each
    /// range (and, without periodic axes, overall). `positions` are the sorted positions
    /// given to [`Grid::store_positions`]; `x_i - x_j` is the minimum image.
    ///
    /// With 27 cells of edge 2h around a particle about 85% of candidates are out of
    /// range, so the filter dominates: it tests groups of 8 candidates branch-free over
    /// the coordinate arrays (SSE2 on x86_64) into a bit mask, and visits the set bits.
    #[inline]
    pub fn for_each_neighbor<const PERIODIC: bool>(
        &self,
        positions: &[Vec3A],
        xi: Vec3A,
        radius2: Real,
        f: impl FnMut(usize, Vec3A, Real),
    ) {
        self.neighbors_with::<PERIODIC, false>(positions, xi, radius2, f)
    }

    /// [`Grid::for_each_neighbor`] with the filter's 8 candidates in one AVX register
    /// instead of two SSE ones: the same arithmetic, so the same neighbours in the same
    /// order.
    ///
    /// # Safety
    /// The CPU must have AVX. The caller must be compiled with it
    /// (`#[target_feature(enable = "avx")]`) for the filter to inline as AVX instructions.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    pub(crate) unsafe fn for_each_neighbor_avx<const PERIODIC: bool>(
        &self,
        positions: &[Vec3A],
        xi: Vec3A,
        radius2: Real,
        f: impl FnMut(usize, Vec3A, Real),
    ) {
        self.neighbors_with::<PERIODIC, true>(positions, xi, radius2, f)
    }

    /// [`Grid::for_each_neighbor`], on AVX where `AVX` (see
    /// [`Grid::for_each_neighbor_avx`]).
    #[inline(always)]
    fn neighbors_with<const PERIODIC: bool, const AVX: bool>(
        &self,
        positions: &[Vec3A],
        xi: Vec3A,
        radius2: Real,
        mut f: impl FnMut(usize, Vec3A, Real),
    ) {
        // Particle j of a range is seen at x_j + shift: test x_i - shift against x_j.
        // With a skin the stored positions are tested against the radius plus the skin
        // (a pair within the radius now was within it plus the skin then), the current
        // ones against the radius.
        let skin = self.skin;
        let stored2 = if skin > 0.0 {
            (radius2.sqrt() + skin) * (radius2.sqrt() + skin)
        } else {
            radius2
        };
        let mut scan = |range: Range<usize>, xs_i: Vec3A| {
            self.filter::<AVX>(range, xs_i, stored2, |j| {
                let d = xs_i - positions[j];
                let r2 = d.length_squared();
                if skin == 0.0 || r2 < radius2 {
                    f(j, d, r2);
                }
            });
        };
        // `PERIODIC` is a const so that only one of these is compiled per caller and
        // the scan inlines into it (measured: a runtime switch here cost 20% more
        // instructions per step on the non-periodic sphere drop).
        if PERIODIC {
            debug_assert!(self.is_periodic());
            self.for_each_neighbor_range(xi, |range, shift| scan(range, xi - shift));
        } else {
            debug_assert!(!self.is_periodic());
            self.for_each_row(xi, |range| scan(range, xi));
        }
    }

    /// The candidate ranges of the neighbours particle `i` owns (`i < j < hi` or `j < wrap`,
    /// [`Grid::owned_bounds`]), for a caller that runs
    /// its own range filter over [`Grid::coordinates`]: calls `f(range, c)` for each
    /// sorted-index range that may hold neighbours `i` owns, with `c` the point to test
    /// them against (`xi` or its periodic image), in increasing `j` order within each
    /// range (and, without periodic axes, overall). Without periodic axes only the 5 rows
    /// that can hold owned neighbours are visited: the rest of `i`'s row, the next row of
    /// its layer, and the 3 rows of the next layer.
    #[inline(always)]
    pub(crate) fn for_each_owned_range<const PERIODIC: bool>(
        &self,
        i: usize,
        xi: Vec3A,
        (hi, wrap): (usize, usize),
        mut f: impl FnMut(Range<usize>, Vec3A),
    ) {
        // The ranges are collected first and `f` called from this function's own loop,
        // never from a closure here: `f` may hold code that only inlines into this
        // function's caller (`passes`' lanes).
        if PERIODIC {
            debug_assert!(self.is_periodic());
            let mut ranges = [(0usize, 0usize, Vec3A::ZERO); 54];
            let mut count = 0;
            self.for_each_neighbor_range(xi, |range, shift| {
                let c = xi - shift;
                for r in [
                    range.start.max(i + 1)..range.end.min(hi),
                    range.start..range.end.min(wrap),
                ] {
                    if !r.is_empty() {
                        ranges[count] = (r.start, r.end, c);
                        count += 1;
                    }
                }
            });
            for &(start, end, c) in &ranges[..count] {
                f(start..end, c);
            }
        } else {
            debug_assert!(!self.is_periodic());
            let Some(c) = self.sorted_coords(xi) else {
                return;
            };
            let d = self.sorted_dims;
            let (x0, x1) = (c[0].saturating_sub(1), (c[0] + 1).min(d[0] - 1));
            let row = |y: usize, z: usize| {
                let (first, last) = (self.index([x0, y, z]), self.index([x1, y, z]));
                (
                    self.cell_start[first] as usize,
                    self.cell_start[last + 1] as usize,
                )
            };
            let mut rows = [(0usize, 0usize); 5];
            let (start, end) = row(c[1], c[2]);
            rows[0] = (start.max(i + 1), end);
            if c[1] + 1 < d[1] {
                rows[1] = row(c[1] + 1, c[2]);
            }
            if c[2] + 1 < d[2] {
                let y0 = c[1].saturating_sub(1);
                for y in y0..=(c[1] + 1).min(d[1] - 1) {
                    rows[2 + y - y0] = row(y, c[2] + 1);
                }
            }
            for &(start, end) in &rows {
                if start < end {
                    f(start..end, xi);
                }
            }
        }
    }

    /// The sorted positions as three coordinate arrays (see [`Grid::store_positions`]),
    /// each with [`Grid::PADDING`] elements past the particles, so that a range filter may
    /// load that many past a range's end.
    #[inline]
    pub(crate) fn coordinates(&self) -> [&[Real]; 3] {
        [&self.soa[0], &self.soa[1], &self.soa[2]]
    }

    /// [`Grid::for_each_neighbor`] with the kernel gradient: calls `f(j, grad_i W_ij)` for
    /// every particle `j` within `kernel`'s support of `xi` (`i` itself included, with a
    /// zero gradient). For sums over the whole neighbourhood, such as a pressure solver's
    /// `sum_j m_j grad_i W_ij`.
    #[inline]
    #[allow(dead_code)] // no caller at present; the whole-neighbourhood API of the module doc
    pub(crate) fn for_each_neighbor_grad<K: crate::kernel::Kernel, const PERIODIC: bool>(
        &self,
        positions: &[Vec3A],
        xi: Vec3A,
        kernel: K,
        mut f: impl FnMut(usize, Vec3A),
    ) {
        let s = kernel.support();
        self.for_each_neighbor::<PERIODIC>(positions, xi, s * s, |j, d, r2| {
            f(j, d * kernel.grad_over_r(r2.sqrt()))
        });
    }

    /// Calls `f(j)` for each `j` of `range` with `|c - x_j|^2 < radius2`, in increasing
    /// order: a branch-free distance test of `GROUP` candidates into a bit mask, then
    /// its set bits.
    /// With `AVX` the mask is [`group_mask_avx`]'s (the CPU must have AVX).
    #[inline(always)]
    fn filter<const AVX: bool>(
        &self,
        range: Range<usize>,
        c: Vec3A,
        radius2: Real,
        mut f: impl FnMut(usize),
    ) {
        let [xs, ys, zs] = &self.soa;
        let mut k = range.start;
        while k < range.end {
            let left = range.end - k;
            let keep = (1u32 << left.min(GROUP)) - 1;
            // SAFETY: k < range.end <= the particle count, and the arrays hold GROUP
            // elements of padding past it; AVX only where the CPU has it (the caller's
            // contract).
            #[cfg(target_arch = "x86_64")]
            let mask = if AVX {
                unsafe { group_mask_avx(xs, ys, zs, k, c, radius2) }
            } else {
                unsafe { group_mask(xs, ys, zs, k, c, radius2) }
            };
            #[cfg(not(target_arch = "x86_64"))]
            let mask = unsafe { group_mask(xs, ys, zs, k, c, radius2) };
            let mut bits = mask & keep;
            while bits != 0 {
                f(k + bits.trailing_zeros() as usize);
                bits &= bits - 1;
            }
            k += GROUP;
        }
    }
}

/// Bit `l` set when candidate `k + l` (of `GROUP`) lies within `sqrt(radius2)` of `c`.
/// The arrays have `GROUP` elements of padding, so this may read past the particles
/// (the caller masks those bits off).
///
/// # Safety
/// `k + GROUP` must not exceed any of the three lengths.
#[inline(always)]
unsafe fn group_mask(
    xs: &[Real],
    ys: &[Real],
    zs: &[Real],
    k: usize,
    c: Vec3A,
    radius2: Real,
) -> u32 {
    debug_assert!(k + GROUP <= xs.len() && k + GROUP <= ys.len() && k + GROUP <= zs.len());
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        // SAFETY: SSE2 is part of the x86_64 baseline, and the eight loads from each
        // array are in bounds (the caller's contract).
        unsafe {
            let half = |o: usize| {
                let dx = _mm_sub_ps(_mm_set1_ps(c.x), _mm_loadu_ps(xs.as_ptr().add(k + o)));
                let dy = _mm_sub_ps(_mm_set1_ps(c.y), _mm_loadu_ps(ys.as_ptr().add(k + o)));
                let dz = _mm_sub_ps(_mm_set1_ps(c.z), _mm_loadu_ps(zs.as_ptr().add(k + o)));
                let r2 = _mm_add_ps(
                    _mm_add_ps(_mm_mul_ps(dx, dx), _mm_mul_ps(dy, dy)),
                    _mm_mul_ps(dz, dz),
                );
                _mm_movemask_ps(_mm_cmplt_ps(r2, _mm_set1_ps(radius2))) as u32
            };
            half(0) | (half(4) << 4)
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let mut bits = 0;
        for l in 0..GROUP {
            let (dx, dy, dz) = (c.x - xs[k + l], c.y - ys[k + l], c.z - zs[k + l]);
            bits |= ((dx * dx + dy * dy + dz * dz < radius2) as u32) << l;
        }
        bits
    }
}

/// [`group_mask`] in one AVX register: the same operations on the same values, so the
/// same bits.
///
/// # Safety
/// As [`group_mask`]; and the CPU must have AVX.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn group_mask_avx(
    xs: &[Real],
    ys: &[Real],
    zs: &[Real],
    k: usize,
    c: Vec3A,
    radius2: Real,
) -> u32 {
    debug_assert!(k + GROUP <= xs.len() && k + GROUP <= ys.len() && k + GROUP <= zs.len());
    use std::arch::x86_64::*;
    // SAFETY: the eight loads from each array are in bounds, and the CPU has AVX (the
    // caller's contract).
    unsafe {
        let dx = _mm256_sub_ps(_mm256_set1_ps(c.x), _mm256_loadu_ps(xs.as_ptr().add(k)));
        let dy = _mm256_sub_ps(_mm256_set1_ps(c.y), _mm256_loadu_ps(ys.as_ptr().add(k)));
        let dz = _mm256_sub_ps(_mm256_set1_ps(c.z), _mm256_loadu_ps(zs.as_ptr().add(k)));
        let r2 = _mm256_add_ps(
            _mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)),
            _mm256_mul_ps(dz, dz),
        );
        _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(r2, _mm256_set1_ps(radius2))) as u32
    }
}

impl Grid {
    /// Number of layers of cells (along the layer axis of the last [`Grid::sort`]; the
    /// layers are named `z` below whatever that axis is).
    #[inline]
    pub(crate) fn layer_count(&self) -> usize {
        self.sorted_dims[2]
    }

    /// Whether the layer axis is periodic.
    #[inline]
    fn layers_wrap(&self) -> bool {
        self.periodic[self.order[2]]
    }

    /// The sorted index range of the particles in layer `z` (after [`Grid::sort`]).
    #[inline]
    pub(crate) fn layer_range(&self, z: usize) -> Range<usize> {
        let per = self.sorted_dims[0] * self.sorted_dims[1];
        self.cell_start[z * per] as usize..self.cell_start[(z + 1) * per] as usize
    }

    /// The colour of layer `z`: the layers of one colour are two or more layers apart
    /// (modulo the count along a periodic layer axis), so the pairs they own touch disjoint
    /// particles. Colours are 0 and 1 by parity, and 2 for the last layer of an odd
    /// count along a periodic layer axis.
    #[inline]
    pub(crate) fn layer_colour(&self, z: usize) -> usize {
        let n = self.layer_count();
        if self.layers_wrap() && n % 2 == 1 && z + 1 == n {
            2
        } else {
            z % 2
        }
    }

    /// The layers next to layer `z`, below and above (wrapping along a periodic layer
    /// axis; None beyond the grid): the only layers whose particles the pairs owned in `z`
    /// share with the pairs owned in another layer (the owner's layer is the other
    /// particle's or the one below it).
    #[inline]
    pub(crate) fn adjacent_layers(&self, z: usize) -> [Option<usize>; 2] {
        let n = self.layer_count();
        if self.layers_wrap() {
            [Some((z + n - 1) % n), Some((z + 1) % n)]
        } else {
            [z.checked_sub(1), (z + 1 < n).then_some(z + 1)]
        }
    }

    /// Which neighbours the particle `i` at `xi` owns: `j` is owned when
    /// `i < j < hi` or `j < wrap`. A particle owns its neighbours later in its own
    /// layer and those in the next layer (layer 0 after the last along a periodic layer
    /// axis), so each pair has exactly one owner (layers along a periodic axis number at
    /// least 3); without a periodic layer axis this is simply `j > i`.
    #[inline]
    #[allow(dead_code)] // no caller at present (passes use `owned_bounds_of_layer`); it states the rule
    pub(crate) fn owned_bounds(&self, xi: Vec3A) -> (usize, usize) {
        let z = self.sorted_coords(xi).map_or(0, |c| c[2]);
        self.owned_bounds_of_layer(z)
    }

    /// [`Grid::owned_bounds`] for a particle of layer `z`.
    #[inline]
    pub(crate) fn owned_bounds_of_layer(&self, z: usize) -> (usize, usize) {
        let per = self.sorted_dims[0] * self.sorted_dims[1];
        let hi = self.cell_start[((z + 2) * per).min(self.cell_start.len() - 1)] as usize;
        let wrap = if self.layers_wrap() && z + 1 == self.layer_count() {
            self.cell_start[per] as usize
        } else {
            0
        };
        (hi, wrap)
    }
}

/// The pairs found by pass 1, kept for pass 2 so the grid is scanned once per step: each
/// particle's *owned* neighbours ([`Grid::owned_bounds`]), as sorted indices only (pass 2
/// recomputes the distance and the kernel from the positions, which costs less than
/// storing them). An index `j` of particle `i`'s list is stored as the 16-bit offset
/// `(j - i) mod n` (owned neighbours lie within the next layer of cells, so the offset is
/// small; a particle with a larger one keeps no list). Storage is one region per layer
/// of cells, with room for `slots` indices per particle of the layer on average,
/// allocated once; a particle whose list does not fit keeps none, and pass 2 scans the
/// grid for it.
///
/// It also holds pass 1's per-particle sums ([`RateSums`]), which the pass scatters to
/// both particles of each pair.
#[derive(Clone, Debug, Default)]
pub(crate) struct NeighborList {
    /// Index slots per particle.
    slots: usize,
    /// First slot of each particle's list.
    start: Vec<u32>,
    /// Length of each particle's list, or [`OVERFLOW`].
    count: Vec<u32>,
    /// The offsets `(j - i) mod n`.
    index: Vec<u16>,
    /// Pass 1's sums per particle (elastic scenes only; empty until pass 1 needs them),
    /// and in the same memory pass 2's [`PairRecord`]s (the sums are spent by then: the
    /// step has turned them into strain rates).
    scratch: Vec<Scratch>,
}

/// One slot of [`NeighborList::scratch`]: a [`RateSums`] or two [`PairRecord`]s.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
struct Scratch(RateSums);

/// What pass 2 reads of a neighbour, in one 32-byte record (one load of each half per
/// neighbour, and one cache line per two neighbours, where four arrays took four loads
/// and four lines): the position with the mass as its fourth component, and the velocity
/// with the density.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(32))]
pub(crate) struct PairRecord {
    /// `(x, y, z, m)`.
    pub(crate) xm: glam::Vec4,
    /// `(u_x, u_y, u_z, rho)`.
    pub(crate) ur: glam::Vec4,
}

/// Pass 1's sums of one particle, four SIMD vectors: `[d rho/dt, grad u (9, entry (a, b)
/// at 1 + 3 b + a), moment (xx, yy, zz, xy, xz, yz)]` (see `passes::rates`).
pub(crate) type RateSums = [wide::f32x4; 4];

/// The count of a particle whose list did not fit.
pub(crate) const OVERFLOW: u32 = u32::MAX;

/// The list of particle `i` holds `j` as `offset(i, j, n)`; [`decode_into`] inverts it.
#[inline(always)]
fn offset(i: u32, j: u32, n: u32) -> u32 {
    let d = j.wrapping_sub(i);
    if j < i {
        d.wrapping_add(n)
    } else {
        d
    }
}

/// The neighbours of particle `i` at `offsets` among `n` particles, `(i + d) mod n` for
/// each offset `d`, into `js` (at least as long); in 32 bits, so that the loop vectorises.
#[inline(always)]
pub(crate) fn decode_into(i: usize, offsets: &[u16], n: usize, js: &mut [u32]) {
    debug_assert!(i < n && n <= (u32::MAX - u16::MAX as u32) as usize);
    let (i, n) = (i as u32, n as u32);
    for (j, &d) in js.iter_mut().zip(offsets) {
        let k = i + d as u32;
        // k - n where k >= n, else k (then k - n wraps above k).
        *j = k.min(k.wrapping_sub(n));
    }
}

/// The lists of one layer of cells being filled: the particles' (start, count) and the
/// layer's index slots. Fill with [`ListBlock::set`] per particle, in particle order.
pub(crate) struct ListBlock<'a> {
    /// The layer's first particle.
    first_particle: usize,
    /// The slot of `index[0]`.
    base: u32,
    n: u32,
    start: &'a mut [u32],
    count: &'a mut [u32],
    index: &'a mut [u16],
    first: usize,
}

impl ListBlock<'_> {
    /// The list of particle `i` of the layer as stored (by the last pass that built the
    /// lists), or None if it did not fit.
    #[inline]
    pub(crate) fn get(&self, i: usize) -> Option<&[u16]> {
        let local = i - self.first_particle;
        let n = self.count[local];
        let s = (self.start[local] - self.base) as usize;
        (n != OVERFLOW).then(|| &self.index[s..s + n as usize])
    }

    /// Marks the list of particle `i` (the next particle of the layer) [`OVERFLOW`].
    #[inline]
    pub(crate) fn overflow(&mut self, i: usize) {
        let local = i - self.first_particle;
        self.start[local] = self.base + self.first as u32;
        self.count[local] = OVERFLOW;
    }

    /// Sets the list of particle `i` (the next particle of the layer) to `js`; a list
    /// that does not fit, or has an offset beyond 16 bits, is marked [`OVERFLOW`].
    #[inline]
    pub(crate) fn set(&mut self, i: usize, js: &[u32]) {
        let local = i - self.first_particle;
        self.start[local] = self.base + self.first as u32;
        let end = self.first + js.len();
        let mut wide = false;
        if let Some(slots) = self.index.get_mut(self.first..end) {
            for (slot, &j) in slots.iter_mut().zip(js) {
                let d = offset(i as u32, j, self.n);
                wide |= d > u16::MAX as u32;
                *slot = d as u16;
            }
        } else {
            wide = true;
        }
        if wide {
            self.count[local] = OVERFLOW;
        } else {
            self.count[local] = js.len() as u32;
            self.first = end;
        }
    }
}

impl NeighborList {
    /// Room for `n` particles with `slots` owned neighbours each on average.
    pub(crate) fn new(n: usize, slots: usize) -> NeighborList {
        NeighborList {
            slots: slots.max(1),
            start: vec![0; n],
            count: vec![0; n],
            index: vec![0; n * slots.max(1)],
            scratch: Vec::new(),
        }
    }

    /// Average index slots per particle for smoothing ratio `h / dx` and a Verlet skin of
    /// `skin` times the support: 1.5 times half the count of a regular lattice within the
    /// support plus the skin (a particle owns about half its neighbours).
    pub(crate) fn slots_for(h_ratio: f64, skin: f64) -> usize {
        let lattice = 4.0 / 3.0 * std::f64::consts::PI * (2.0 * h_ratio * (1.0 + skin)).powi(3);
        (0.75 * lattice).ceil().max(16.0) as usize
    }

    /// Bytes per particle of a list for smoothing ratio `h / dx` and skin `skin` (times
    /// the support), with pass 1's sums (pass 2's records share their memory).
    pub(crate) fn bytes_per_particle(h_ratio: f64, skin: f64) -> usize {
        2 * Self::slots_for(h_ratio, skin) + 8 + std::mem::size_of::<Scratch>()
    }

    /// Bytes held.
    pub(crate) fn bytes(&self) -> usize {
        4 * (self.start.len() + self.count.len())
            + 2 * self.index.len()
            + std::mem::size_of::<Scratch>() * self.scratch.len()
    }

    /// Room for `n` pair records, in the memory of pass 1's sums (which it overwrites;
    /// allocated only where pass 1 keeps no sums, on the first call).
    pub(crate) fn records_mut(&mut self, n: usize) -> &mut [PairRecord] {
        let slots = n.div_ceil(2);
        if self.scratch.len() < slots {
            self.scratch.resize(slots, Scratch([wide::f32x4::ZERO; 4]));
        }
        // SAFETY: a Scratch is 64 bytes aligned to 32, two PairRecords of 32 bytes aligned
        // to 32, all f32s (any bit pattern valid); 2 * slots >= n records fit; the
        // returned slice borrows the list mutably.
        unsafe { std::slice::from_raw_parts_mut(self.scratch.as_mut_ptr().cast(), n) }
    }

    /// The pair records as [`NeighborList::records_mut`] left them, `n` of them.
    pub(crate) fn records(&self, n: usize) -> &[PairRecord] {
        assert!(2 * self.scratch.len() >= n);
        // SAFETY: as in `records_mut`.
        unsafe { std::slice::from_raw_parts(self.scratch.as_ptr().cast(), n) }
    }

    /// The owned neighbours of `i` as offsets (see [`decode_into`]), or None if they did
    /// not fit.
    #[inline]
    pub(crate) fn get(&self, i: usize) -> Option<&[u16]> {
        let n = self.count[i];
        let s = self.start[i] as usize;
        (n != OVERFLOW).then(|| &self.index[s..s + n as usize])
    }

    /// The lists of every layer, to fill in parallel ([`LayerLists::layer`]); and pass 1's
    /// sums, one per particle, zeroed when `sums` (else empty). Allocates nothing after the
    /// first call.
    pub(crate) fn layers_mut(&mut self, sums: bool) -> (LayerLists<'_>, &mut [RateSums]) {
        let n = self.start.len();
        // The sums are not cleared here but by pass 1, layer by layer, in the task that adds
        // to them first (`passes::first_added`), so that each layer's are cleared on the
        // core that then adds to them.
        if sums && self.scratch.len() < n {
            self.scratch.resize(n, Scratch([wide::f32x4::ZERO; 4]));
        }
        let lists = LayerLists {
            start: self.start.as_mut_ptr(),
            count: self.count.as_mut_ptr(),
            index: self.index.as_mut_ptr(),
            slots: self.slots,
            n,
            _list: std::marker::PhantomData,
        };
        let sums: &mut [RateSums] = if sums {
            // SAFETY: a Scratch is a RateSums (repr(C), one field, stricter alignment).
            unsafe { std::slice::from_raw_parts_mut(self.scratch.as_mut_ptr().cast(), n) }
        } else {
            &mut []
        };
        (lists, sums)
    }
}

/// Every particle's list of a [`NeighborList`], handed out one layer at a time.
pub(crate) struct LayerLists<'a> {
    start: *mut u32,
    count: *mut u32,
    index: *mut u16,
    slots: usize,
    n: usize,
    _list: std::marker::PhantomData<&'a mut NeighborList>,
}

// SAFETY: the blocks handed out cover disjoint particles (the caller's contract).
unsafe impl Send for LayerLists<'_> {}
unsafe impl Sync for LayerLists<'_> {}

impl LayerLists<'_> {
    /// The lists of the particles `range` (a layer: a particle `i` has the slots from
    /// `i * slots`).
    ///
    /// # Safety
    /// No two blocks alive at the same time may have overlapping ranges.
    pub(crate) unsafe fn layer(&self, range: Range<usize>) -> ListBlock<'_> {
        assert!(range.start <= range.end && range.end <= self.n);
        let (len, slots) = (range.len(), self.slots);
        // SAFETY: in bounds (the arrays hold n and n * slots elements); disjoint from
        // every other live block (the caller's contract).
        unsafe {
            ListBlock {
                first_particle: range.start,
                base: (range.start * slots) as u32,
                n: self.n as u32,
                start: std::slice::from_raw_parts_mut(self.start.add(range.start), len),
                count: std::slice::from_raw_parts_mut(self.count.add(range.start), len),
                index: std::slice::from_raw_parts_mut(
                    self.index.add(range.start * slots),
                    len * slots,
                ),
                first: 0,
            }
        }
    }
}

/// Reorders `data` by `perm` into `scratch` and swaps them (so `data[k] = old[perm[k]]`).
pub(crate) fn apply_permutation<T: Copy + Send + Sync>(
    data: &mut Vec<T>,
    scratch: &mut Vec<T>,
    perm: &[u32],
) {
    use rayon::prelude::*;
    if data.is_empty() {
        return;
    }
    debug_assert_eq!(data.len(), perm.len());
    scratch.resize(data.len(), data[0]);
    let src = &data[..];
    scratch
        .par_iter_mut()
        .zip(perm.par_iter())
        .with_min_len(4096)
        .for_each(|(dst, &p)| *dst = src[p as usize]);
    std::mem::swap(data, scratch);
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// All pairs within `radius`, by the grid, as sorted (old_i, old_j) index pairs.
    fn grid_pairs(points: &[Vec3A], radius: Real, min: Vec3A, max: Vec3A) -> Vec<(u32, u32)> {
        let mut grid = Grid::new(min, max, radius, points.len());
        grid.sort(points).unwrap();
        let perm = grid.permutation(points.len()).to_vec();
        let sorted: Vec<Vec3A> = perm.iter().map(|&p| points[p as usize]).collect();
        grid.store_positions(&sorted);
        let mut pairs = Vec::new();
        for (k, &x) in sorted.iter().enumerate() {
            grid.for_each_neighbor::<false>(&sorted, x, radius * radius, |j, _, _| {
                if j != k {
                    pairs.push((perm[k], perm[j]));
                }
            });
        }
        pairs.sort_unstable();
        pairs
    }

    /// Brute force with the minimum image along periodic axes of extent `l`.
    fn brute_pairs_periodic(
        points: &[Vec3A],
        radius: Real,
        l: Real,
        periodic: [bool; 3],
    ) -> Vec<(u32, u32)> {
        let mut pairs = Vec::new();
        for (i, &a) in points.iter().enumerate() {
            for (j, &b) in points.iter().enumerate() {
                let mut d = a - b;
                for k in 0..3 {
                    if periodic[k] {
                        d[k] -= l * (d[k] / l).round();
                    }
                }
                if i != j && d.length_squared() < radius * radius {
                    pairs.push((i as u32, j as u32));
                }
            }
        }
        pairs
    }

    /// Scales for a cloud long along axis `long` (the others squashed to a quarter; none
    /// for `long` = 3).
    fn squash(long: usize) -> Vec3A {
        let mut s = Vec3A::splat(if long < 3 { 0.25 } else { 1.0 });
        if long < 3 {
            s[long] = 1.0;
        }
        s
    }

    fn brute_pairs(points: &[Vec3A], radius: Real) -> Vec<(u32, u32)> {
        let mut pairs = Vec::new();
        for (i, &a) in points.iter().enumerate() {
            for (j, &b) in points.iter().enumerate() {
                if i != j && (b - a).length_squared() < radius * radius {
                    pairs.push((i as u32, j as u32));
                }
            }
        }
        pairs
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// Random clouds, with points snapped onto cell faces and duplicated; some long
        /// along one axis, so that every layer axis is sorted along.
        #[test]
        fn grid_equals_brute_force(
            raw in prop::collection::vec((0u32..41, 0u32..41, 0u32..41, 0u32..3), 1..300),
            radius in prop::sample::select(vec![0.25f32, 0.5, 1.0]),
            long in 0usize..4,
        ) {
            let (min, max) = (Vec3A::ZERO, Vec3A::splat(4.0));
            let mut points = Vec::new();
            for (x, y, z, kind) in raw {
                // On a lattice of 0.1: many points lie exactly on cell faces.
                let p = Vec3A::new(x as f32, y as f32, z as f32) * 0.1 * squash(long);
                points.push(p);
                if kind == 0 {
                    points.push(p); // coincident particle
                }
            }
            prop_assert_eq!(grid_pairs(&points, radius, min, max), brute_pairs(&points, radius));
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        /// Periodic axes: pairs across the faces are found, with the right image.
        #[test]
        fn periodic_grid_equals_minimum_image_brute_force(
            raw in prop::collection::vec((0u32..40, 0u32..40, 0u32..40), 1..250),
            periodic in prop::array::uniform3(any::<bool>()),
            long in 0usize..4,
        ) {
            // A radius that is no lattice distance, so no pair sits on the cutoff (where the
            // two rounding paths may disagree by an ulp).
            let (l, radius) = (4.0f32, 0.87f32);
            let points: Vec<Vec3A> = raw.iter().map(|&(x, y, z)| Vec3A::new(x as f32, y as f32, z as f32) * 0.1 * squash(long)).collect();
            let mut grid = Grid::with_periodic(Vec3A::ZERO, Vec3A::splat(l), radius, points.len(), periodic);
            grid.sort(&points).unwrap();
            let perm = grid.permutation(points.len()).to_vec();
            let sorted: Vec<Vec3A> = perm.iter().map(|&p| points[p as usize]).collect();
            grid.store_positions(&sorted);
            let mut pairs = Vec::new();
            for (k, &x) in sorted.iter().enumerate() {
                grid.for_each_neighbor::<true>(&sorted, x, radius * radius, |j, d, _| {
                    // The separation handed over is the minimum image.
                    assert!((grid.min_image(d) - d).length() < 1e-4);
                    if j != k {
                        pairs.push((perm[k], perm[j]));
                    }
                });
            }
            pairs.sort_unstable();
            prop_assert_eq!(pairs, brute_pairs_periodic(&points, radius, l, periodic));
        }
    }

    /// The layer axis: a block 10 cells long along x, 3 along y, 6 along z (the bunny's
    /// shape, 65% of it in two adjacent z layers) sorts in x layers; the same block
    /// turned sorts along its long axis; a cube keeps z.
    #[test]
    fn sort_lays_layers_along_the_most_even_axis() {
        let block = |len: [usize; 3]| {
            let mut x = Vec::new();
            for k in 0..len[2] {
                // Layers 2 and 3 of z hold most of the block.
                let reps = if len[2] == 6 && (k == 2 || k == 3) {
                    5
                } else {
                    1
                };
                for _ in 0..reps {
                    for j in 0..len[1] {
                        for i in 0..len[0] {
                            x.push(Vec3A::new(i as f32 + 0.5, j as f32 + 0.5, k as f32 + 0.5));
                        }
                    }
                }
            }
            let mut grid = Grid::new(Vec3A::ZERO, Vec3A::splat(12.0), 1.0, x.len());
            grid.sort(&x).unwrap();
            let axis = grid.layer_axis();
            // The permutation is still a counting sort by cell along the chosen order:
            // layer ranges cover every particle once, in order.
            let mut next = 0;
            for z in 0..grid.layer_count() {
                let r = grid.layer_range(z);
                assert_eq!(r.start, next);
                next = r.end;
                let perm = grid.permutation(x.len());
                for &p in &perm[r] {
                    assert_eq!((x[p as usize][axis] - 0.5) as usize, z);
                }
            }
            assert_eq!(next, x.len());
            axis
        };
        assert_eq!(block([10, 3, 6]), 0);
        assert_eq!(block([3, 10, 4]), 1);
        assert_eq!(block([3, 4, 10]), 2);
        assert_eq!(block([5, 5, 5]), 2);
    }

    #[test]
    fn sort_reports_a_particle_outside_the_domain() {
        let mut grid = Grid::new(Vec3A::ZERO, Vec3A::ONE, 0.3, 3);
        let pts = [
            Vec3A::splat(0.5),
            Vec3A::new(0.5, 1.5, 0.5),
            Vec3A::splat(0.2),
        ];
        assert_eq!(grid.sort(&pts).unwrap_err().index, 1);
        let nan = [Vec3A::splat(f32::NAN)];
        assert!(grid.sort(&nan).is_err());
    }
}
