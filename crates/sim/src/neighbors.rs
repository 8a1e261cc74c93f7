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
    inv_cell: Real,
    dims: [usize; 3],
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
        let extent = max - min;
        let dim = |e: Real| ((e / cell).floor() as usize + 1).max(1);
        let dims = [dim(extent.x), dim(extent.y), dim(extent.z)];
        let cells = dims[0] * dims[1] * dims[2];
        Grid {
            origin: min,
            inv_cell: 1.0 / cell,
            dims,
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

    /// Calls `f` with each of the (up to 9) contiguous sorted-index ranges that hold every
    /// particle within one cell edge of `x`. `x` must lie in the domain (it does for every
    /// sorted particle).
    #[inline]
    pub fn for_each_neighbor_range(&self, x: Vec3A, mut f: impl FnMut(Range<usize>)) {
        let Some(c) = self.coords(x) else { return };
        let (x0, x1) = (c[0].saturating_sub(1), (c[0] + 1).min(self.dims[0] - 1));
        for z in c[2].saturating_sub(1)..=(c[2] + 1).min(self.dims[2] - 1) {
            for y in c[1].saturating_sub(1)..=(c[1] + 1).min(self.dims[1] - 1) {
                let first = self.index([x0, y, z]);
                let last = self.index([x1, y, z]);
                let range = self.cell_start[first] as usize..self.cell_start[last + 1] as usize;
                if !range.is_empty() {
                    f(range);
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
    pub fn for_each_neighbor(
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
        self.for_each_neighbor_range(xi, |range| {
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
                    let (dx, dy, dz) = (xi.x - x, xi.y - y, xi.z - z);
                    *m = (dx * dx + dy * dy + dz * dz < radius2) as u8;
                }
                let mut n = 0;
                for (k, &m) in mask.iter().enumerate() {
                    buf[n & (CHUNK - 1)] = (start + k) as u32;
                    n += m as usize;
                }
                for &j in &buf[..n] {
                    let d = xi - positions[j as usize];
                    f(j as usize, d, d.length_squared());
                }
                start = end;
            }
        });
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
            grid.for_each_neighbor(&sorted, x, radius * radius, |j, _, _| {
                if j != k {
                    pairs.push((perm[k], perm[j]));
                }
            });
        }
        pairs.sort_unstable();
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
