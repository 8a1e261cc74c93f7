//! Uniform-grid neighbour search (the paper's grid of cells of edge 2h).
//!
//! Particles are counting-sorted by cell (x fastest, then y, then z), so the particles of
//! one cell, and of three cells adjacent along x, are contiguous in memory. A particle's
//! neighbours within the kernel support are then in 9 contiguous index ranges (the 3 x 3
//! rows of cells around it). All buffers are allocated once; [`Grid::sort`] allocates
//! nothing.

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
    /// Period along each periodic axis (the domain's extent), 0 along the others.
    period: Vec3A,
    periodic: [bool; 3],
    /// `cell_start[c]..cell_start[c + 1]` is the sorted range of cell `c`.
    cell_start: Vec<u32>,
    /// Cell index of each particle (in the order given to `sort`).
    cell_of: Vec<u32>,
    /// `perm[k]`: which old particle index goes to sorted position `k`.
    perm: Vec<u32>,
    /// Sorted positions as three coordinate arrays, for the vectorised range filter.
    soa: [Vec<Real>; 3],
}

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
    pub fn with_periodic(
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
            period,
            periodic,
            cell_start: vec![0; cells + 1],
            cell_of: vec![0; capacity],
            perm: vec![0; capacity],
            soa: [
                vec![0.0; capacity],
                vec![0.0; capacity],
                vec![0.0; capacity],
            ],
        }
    }

    /// Number of cells along x, y, z.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Bytes the grid holds, for memory estimates.
    pub fn bytes(&self) -> usize {
        4 * (self.cell_start.len() + self.cell_of.len() + self.perm.len() + 3 * self.soa[0].len())
    }

    /// Bytes a grid over this domain would hold, without building it.
    pub fn bytes_for(min: Vec3A, max: Vec3A, cell: Real, capacity: usize) -> f64 {
        let e = (max - min) / cell;
        4.0 * ((e.x.floor() as f64 + 1.0) * (e.y.floor() as f64 + 1.0) * (e.z.floor() as f64 + 1.0)
            + 5.0 * capacity as f64)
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

    #[inline]
    fn index(&self, c: [usize; 3]) -> usize {
        c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])
    }

    /// Bins `positions` and computes the sorting permutation (counting sort, stable).
    /// After this, [`Grid::permutation`] says how to reorder every particle array, and
    /// ranges refer to the *reordered* indices.
    pub fn sort(&mut self, positions: &[Vec3A]) -> Result<(), OutOfDomain> {
        let n = positions.len();
        assert!(n <= self.perm.len(), "grid capacity exceeded");
        self.cell_start.fill(0);
        for (i, &x) in positions.iter().enumerate() {
            let c = self.coords(x).ok_or(OutOfDomain {
                index: i,
                position: x,
            })?;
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

    /// The permutation of the last [`Grid::sort`]: sorted slot `k` holds old particle `perm[k]`.
    pub fn permutation(&self, n: usize) -> &[u32] {
        &self.perm[..n]
    }

    /// The 9 contiguous rows (3 cells along x each) around `x` in a grid without periodic
    /// axes.
    #[inline]
    fn for_each_row(&self, x: Vec3A, mut f: impl FnMut(Range<usize>)) {
        let Some(c) = self.coords(x) else { return };
        let (x0, x1) = (c[0].saturating_sub(1), (c[0] + 1).min(self.dims[0] - 1));
        for z in c[2].saturating_sub(1)..=(c[2] + 1).min(self.dims[2] - 1) {
            for y in c[1].saturating_sub(1)..=(c[1] + 1).min(self.dims[1] - 1) {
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
    pub fn is_periodic(&self) -> bool {
        self.periodic.iter().any(|&p| p)
    }

    /// The minimum-image form of a separation `d = x_i - x_j` (identity along
    /// non-periodic axes).
    #[inline]
    pub fn min_image(&self, mut d: Vec3A) -> Vec3A {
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
    /// cells along x, each contiguous; a row that wraps along x is split per cell.
    #[inline]
    pub fn for_each_neighbor_range(&self, x: Vec3A, mut f: impl FnMut(Range<usize>, Vec3A)) {
        if !self.is_periodic() {
            self.for_each_row(x, |range| f(range, Vec3A::ZERO));
            return;
        }
        let Some(c) = self.coords(x) else { return };
        let mut emit = |first: usize, last: usize, shift: Vec3A| {
            let range = self.cell_start[first] as usize..self.cell_start[last + 1] as usize;
            if !range.is_empty() {
                f(range, shift);
            }
        };
        for oz in -1..=1 {
            let Some((z, sz)) = self.neighbor_cell(2, c[2], oz) else {
                continue;
            };
            for oy in -1..=1 {
                let Some((y, sy)) = self.neighbor_cell(1, c[1], oy) else {
                    continue;
                };
                let wraps_x = self.periodic[0] && (c[0] == 0 || c[0] + 1 == self.dims[0]);
                if wraps_x {
                    for ox in -1..=1 {
                        if let Some((xc, sx)) = self.neighbor_cell(0, c[0], ox) {
                            let i = self.index([xc, y, z]);
                            emit(i, i, Vec3A::new(sx, sy, sz));
                        }
                    }
                } else {
                    let (x0, x1) = (c[0].saturating_sub(1), (c[0] + 1).min(self.dims[0] - 1));
                    emit(
                        self.index([x0, y, z]),
                        self.index([x1, y, z]),
                        Vec3A::new(0.0, sy, sz),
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
    /// `i` itself) closer to `xi` than `sqrt(radius2)`, in increasing `j` order.
    /// `positions` are the sorted positions given to [`Grid::store_positions`].
    ///
    /// With 27 cells of edge 2h around a particle about 85% of candidates are out of
    /// range, so the filter dominates: it runs in two phases per chunk of candidates, a
    /// branch-free distance test over the coordinate arrays that the compiler vectorises,
    /// then a branch-free compaction of the indices in range.
    #[inline]
    pub fn for_each_neighbor<const PERIODIC: bool>(
        &self,
        positions: &[Vec3A],
        xi: Vec3A,
        radius2: Real,
        mut f: impl FnMut(usize, Vec3A, Real),
    ) {
        const CHUNK: usize = 128;
        let mut inside = [0u8; CHUNK];
        let mut buf = [0u32; CHUNK];
        let [xs, ys, zs] = &self.soa;
        // Particle j of a range is seen at x_j + shift: test x_i - shift against x_j.
        let mut scan = |range: Range<usize>, xs_i: Vec3A| {
            let mut start = range.start;
            while start < range.end {
                let end = (start + CHUNK).min(range.end);
                let len = end - start;
                let mask = &mut inside[..len];
                let coords = xs[start..end]
                    .iter()
                    .zip(&ys[start..end])
                    .zip(&zs[start..end]);
                for (m, ((&x, &y), &z)) in mask.iter_mut().zip(coords) {
                    let (dx, dy, dz) = (xs_i.x - x, xs_i.y - y, xs_i.z - z);
                    *m = (dx * dx + dy * dy + dz * dz < radius2) as u8;
                }
                let mut n = 0;
                for (k, &m) in mask.iter().enumerate() {
                    buf[n & (CHUNK - 1)] = (start + k) as u32;
                    n += m as usize;
                }
                for &j in &buf[..n] {
                    let d = xs_i - positions[j as usize];
                    f(j as usize, d, d.length_squared());
                }
                start = end;
            }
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
}

/// The neighbours found by pass 1, kept for pass 2 so the grid is scanned once per step:
/// up to `cap` sorted indices per particle in a fixed slot (allocated once). A particle
/// with more neighbours than `cap` keeps its true count, and pass 2 scans the grid for it.
#[derive(Clone, Debug, Default)]
pub struct NeighborList {
    cap: usize,
    count: Vec<u32>,
    index: Vec<u32>,
    /// The kernel's (1/r) dW/dr for each stored pair, so pass 2 skips the square root
    /// and the kernel evaluation.
    grad: Vec<Real>,
}

impl NeighborList {
    /// Room for `n` particles with `cap` neighbours each.
    pub fn new(n: usize, cap: usize) -> NeighborList {
        NeighborList {
            cap,
            count: vec![0; n],
            index: vec![0; n * cap],
            grad: vec![0.0; n * cap],
        }
    }

    /// Slots per particle.
    pub fn cap(&self) -> usize {
        self.cap
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        4 * (self.count.len() + self.index.len() + self.grad.len())
    }

    /// The stored neighbours of `i` and their kernel factors, or None if it had more
    /// than `cap`.
    #[inline]
    pub fn get(&self, i: usize) -> Option<(&[u32], &[Real])> {
        let n = self.count[i] as usize;
        let r = i * self.cap..i * self.cap + n;
        (n <= self.cap).then(|| (&self.index[r.clone()], &self.grad[r]))
    }

    /// Mutable (count, indices, kernel factors) slots for filling in parallel.
    pub fn slots_mut(
        &mut self,
    ) -> impl rayon::iter::IndexedParallelIterator<Item = (&mut u32, (&mut [u32], &mut [Real]))>
    {
        use rayon::prelude::*;
        let cap = self.cap.max(1);
        self.count.par_iter_mut().zip(
            self.index
                .par_chunks_mut(cap)
                .zip(self.grad.par_chunks_mut(cap)),
        )
    }
}

/// Reorders `data` by `perm` into `scratch` and swaps them (so `data[k] = old[perm[k]]`).
pub fn apply_permutation<T: Copy + Send + Sync>(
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

        /// Random clouds, with points snapped onto cell faces and duplicated.
        #[test]
        fn grid_equals_brute_force(
            raw in prop::collection::vec((0u32..41, 0u32..41, 0u32..41, 0u32..3), 1..300),
            radius in prop::sample::select(vec![0.25f32, 0.5, 1.0]),
        ) {
            let (min, max) = (Vec3A::ZERO, Vec3A::splat(4.0));
            let mut points = Vec::new();
            for (x, y, z, kind) in raw {
                // On a lattice of 0.1: many points lie exactly on cell faces.
                let p = Vec3A::new(x as f32, y as f32, z as f32) * 0.1;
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
        ) {
            // A radius that is no lattice distance, so no pair sits on the cutoff (where the
            // two rounding paths may disagree by an ulp).
            let (l, radius) = (4.0f32, 0.87f32);
            let points: Vec<Vec3A> = raw.iter().map(|&(x, y, z)| Vec3A::new(x as f32, y as f32, z as f32) * 0.1).collect();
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
