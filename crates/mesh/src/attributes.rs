//! Particle quantities carried onto the surface, and SPH-summation densities for particle
//! files that have none.
//!
//! A vertex at `x` gets the Shepard-normalised SPH interpolation of a particle quantity `a`
//! with the field's own kernel and smoothing length:
//! `a(x) = sum_j V_j a_j W(x - x_j, h) / sum_j V_j W(x - x_j, h)`, `V_j = m_j / rho_j`.
//! The normalisation makes a constant field exact at the free surface, where the plain SPH
//! sum would fall to about half (the surface lies where the colour field is `iso`).
//! A vertex with no particle within the support (possible only for iso levels near 0) gets 0.

use ooze_kernels::{CubicSpline, Kernel, KernelKind, WendlandC2};
use rayon::prelude::*;
use std::collections::HashMap;

/// A cell key and its range of particles.
pub(crate) type CellRange<'a> = (&'a (i32, i32, i32), &'a (u32, u32));

/// A point's cell and its index.
type CellPoint = ((i32, i32, i32), u32);

/// A multiplicative hash for cell keys (the default SipHash costs more than the lookup).
#[derive(Clone, Copy, Default)]
pub(crate) struct BuildCellHasher;

impl std::hash::BuildHasher for BuildCellHasher {
    type Hasher = CellHasher;
    fn build_hasher(&self) -> CellHasher {
        CellHasher(0)
    }
}

/// See [`BuildCellHasher`].
pub(crate) struct CellHasher(u64);

impl std::hash::Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(5) ^ b as u64).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
        }
    }
    fn write_i32(&mut self, v: i32) {
        self.0 = (self.0.rotate_left(5) ^ v as u32 as u64).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

/// Particles binned in cubic cells of edge `2h` (the kernel support), for neighbour queries.
pub(crate) struct ParticleGrid {
    cell: f32,
    /// Particle indices sorted by cell.
    pub(crate) order: Vec<u32>,
    /// Cell key -> range in `order`.
    pub(crate) ranges: HashMap<(i32, i32, i32), (u32, u32), BuildCellHasher>,
}

impl ParticleGrid {
    /// Bins `positions` in cells of edge `support` (m).
    pub(crate) fn new(positions: &[[f32; 3]], support: f32) -> Self {
        let key = |p: &[f32; 3]| {
            (
                (p[0] / support).floor() as i32,
                (p[1] / support).floor() as i32,
                (p[2] / support).floor() as i32,
            )
        };
        // Cell and index packed into one u128 (each i32 offset to a u32, so the integers
        // sort like the tuples (x, y, z, i) did): one comparison per step of the sort
        // instead of four (the 1M ball: two of these sorts took 9% of its instructions).
        let flip = |v: i32| u128::from(v as u32 ^ 0x8000_0000);
        let mut keyed: Vec<u128> = positions
            .par_iter()
            .enumerate()
            .map(|(i, p)| {
                let (x, y, z) = key(p);
                flip(x) << 96 | flip(y) << 64 | flip(z) << 32 | i as u128
            })
            .collect();
        keyed.par_sort_unstable();
        let cell_of = |k: u128| {
            let unflip = |v: u128| (v as u32 ^ 0x8000_0000) as i32;
            (unflip(k >> 96), unflip(k >> 64), unflip(k >> 32))
        };
        let mut ranges = HashMap::with_capacity_and_hasher(keyed.len() / 8, BuildCellHasher);
        let mut start = 0;
        for i in 1..=keyed.len() {
            if i == keyed.len() || keyed[i] >> 32 != keyed[start] >> 32 {
                ranges.insert(cell_of(keyed[start]), (start as u32, i as u32));
                start = i;
            }
        }
        ParticleGrid {
            cell: support,
            order: keyed.into_iter().map(|k| k as u32).collect(),
            ranges,
        }
    }
}

/// SPH-summation densities `rho_i = sum_j m W(x_i - x_j, h)` (the particle itself
/// included), every particle of mass `mass`: what splashsurf computes when a file has no
/// densities.
pub fn summation_densities(
    positions: &[[f32; 3]],
    mass: f32,
    kernel: KernelKind,
    h: f32,
) -> Vec<f32> {
    match kernel {
        KernelKind::CubicSpline => summation_with(positions, mass, CubicSpline::new(h)),
        KernelKind::WendlandC2 => summation_with(positions, mass, WendlandC2::new(h)),
    }
}

/// The cell `(dx, dy, dz)` away from `c`. Coordinates beyond the `i32` range saturate into
/// the last cell (`as i32`), so the step wraps instead of overflowing (fuzzing: an `.xyz`
/// point at 3e16 m panicked here in a debug build); a wrapped cell's particles are far
/// away and fail the distance test, so the sums stay exact.
fn neighbour_cell(c: (i32, i32, i32), dx: i32, dy: i32, dz: i32) -> (i32, i32, i32) {
    (
        c.0.wrapping_add(dx),
        c.1.wrapping_add(dy),
        c.2.wrapping_add(dz),
    )
}

/// Lanes of the sums below (AVX2 holds 8 f32).
pub(crate) const LANES: usize = 8;

/// `LIVE[n]`: 1 in the first n lanes, 0 in the others.
pub(crate) const LIVE: [[f32; LANES]; LANES + 1] = {
    let mut t = [[0.0; LANES]; LANES + 1];
    let mut n = 0;
    while n <= LANES {
        let mut l = 0;
        while l < n {
            t[n][l] = 1.0;
            l += 1;
        }
        n += 1;
    }
    t
};

/// The particles copied in the order of a [`ParticleGrid`] (cells of edge `support`) into
/// coordinate arrays, so that the three cells `z - 1 ..= z + 1` of each of a cell's 9
/// neighbour columns are one contiguous run, summed `LANES` at a time.
pub(crate) struct CellOrdered {
    pub(crate) grid: ParticleGrid,
    /// x, y, z of the particles in cell order, with `LANES` entries of padding.
    pub(crate) xyz: [Vec<f32>; 3],
}

impl CellOrdered {
    pub(crate) fn new(positions: &[[f32; 3]], support: f32) -> Self {
        let grid = ParticleGrid::new(positions, support);
        let xyz = [0, 1, 2].map(|a| {
            let mut v: Vec<f32> = grid
                .order
                .iter()
                .map(|&i| positions[i as usize][a])
                .collect();
            v.extend([0.0; LANES]);
            v
        });
        CellOrdered { grid, xyz }
    }

    /// `v[order[k]]` for every k, padded like the coordinates.
    fn sorted(&self, v: &[f32]) -> Vec<f32> {
        let mut out: Vec<f32> = self.grid.order.iter().map(|&i| v[i as usize]).collect();
        out.extend([0.0; LANES]);
        out
    }

    /// The cell holding point `x`.
    fn cell_of(&self, x: [f32; 3]) -> (i32, i32, i32) {
        let c = |a: usize| (x[a] / self.grid.cell).floor() as i32;
        (c(0), c(1), c(2))
    }

    /// The runs (ranges in cell order) of the 27 cells around cell `c`, one per column.
    pub(crate) fn runs(&self, c: (i32, i32, i32)) -> Vec<(usize, usize)> {
        let mut runs = Vec::with_capacity(9);
        for dx in -1..=1 {
            for dy in -1..=1 {
                let run = (-1..=1)
                    .filter_map(|dz| self.grid.ranges.get(&neighbour_cell(c, dx, dy, dz)))
                    .fold(None, |acc: Option<(u32, u32)>, &(s, e)| {
                        Some(acc.map_or((s, e), |(s0, _)| (s0, e)))
                    });
                if let Some((s, e)) = run {
                    runs.push((s as usize, e as usize));
                }
            }
        }
        runs
    }
}

/// The density sum with the kernel's row form ([`Kernel::w_row`], exactly 0 outside the
/// support, so only the lanes past a run's end are masked), cell by cell.
fn summation_with<K: Kernel>(positions: &[[f32; 3]], mass: f32, kernel: K) -> Vec<f32> {
    let cells = CellOrdered::new(positions, kernel.support());
    let list: Vec<CellRange<'_>> = cells.grid.ranges.iter().collect();
    let per_cell: Vec<Vec<(u32, f32)>> = list
        .par_iter()
        .with_min_len(64)
        .map(|(c, &(a, b))| {
            let runs = cells.runs(**c);
            let sums = Runs {
                runs: &runs,
                xyz: [&cells.xyz[0], &cells.xyz[1], &cells.xyz[2]],
            };
            (a as usize..b as usize)
                .map(|k| {
                    let x = [cells.xyz[0][k], cells.xyz[1][k], cells.xyz[2][k]];
                    let rho = sums.weighted(x, &kernel, None, []).0 * mass;
                    (cells.grid.order[k], rho)
                })
                .collect()
        })
        .collect();
    let mut out = vec![0.0; positions.len()];
    for (i, rho) in per_cell.into_iter().flatten() {
        out[i as usize] = rho;
    }
    out
}

/// Contiguous runs of particles (ranges into the coordinate arrays `xyz`, which hold
/// `LANES` entries of padding) around one cell.
struct Runs<'a> {
    runs: &'a [(usize, usize)],
    xyz: [&'a [f32]; 3],
}

impl Runs<'_> {
    /// `(sum_j w_j, [sum_j w_j q_j for each q in quantities])` with
    /// `w_j = V_j W(|x - x_j|)` (`V_j = 1` without volumes) over the runs' particles, `LANES`
    /// at a time in f32, with AVX2 where the CPU has it (the same arithmetic, nothing fused).
    /// `volumes` and `quantities` are in cell order, padded like the coordinates.
    #[inline]
    fn weighted<K: Kernel, const Q: usize>(
        &self,
        x: [f32; 3],
        kernel: &K,
        volumes: Option<&[f32]>,
        quantities: [&[f32]; Q],
    ) -> (f32, [f32; Q]) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2, checked just above.
                return unsafe { self.weighted_avx2(x, kernel, volumes, quantities) };
            }
        }
        self.weighted_generic(x, kernel, volumes, quantities)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn weighted_avx2<K: Kernel, const Q: usize>(
        &self,
        x: [f32; 3],
        kernel: &K,
        volumes: Option<&[f32]>,
        quantities: [&[f32]; Q],
    ) -> (f32, [f32; Q]) {
        self.weighted_generic(x, kernel, volumes, quantities)
    }

    #[inline(always)]
    fn weighted_generic<K: Kernel, const Q: usize>(
        &self,
        x: [f32; 3],
        kernel: &K,
        volumes: Option<&[f32]>,
        quantities: [&[f32]; Q],
    ) -> (f32, [f32; Q]) {
        let lanes = |v: &[f32], j: usize| -> [f32; LANES] {
            v[j..j + LANES].try_into().expect("padded by LANES")
        };
        let [xs, ys, zs] = self.xyz;
        // Beyond this squared distance w_row is exactly 0 (q > 2 with room for rounding).
        let beyond = {
            let s = kernel.support() * 1.001;
            s * s
        };
        let mut norm = [0.0f32; LANES];
        let mut acc = [[0.0f32; LANES]; Q];
        for &(s, e) in self.runs {
            let mut j = s;
            while j < e {
                let left = e - j;
                let (cx, cy, cz) = (lanes(xs, j), lanes(ys, j), lanes(zs, j));
                let mut r2 = [0.0f32; LANES];
                for l in 0..LANES {
                    let d = [x[0] - cx[l], x[1] - cy[l], x[2] - cz[l]];
                    r2[l] = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                }
                // A chunk whose candidates all lie beyond the support adds only zeros: it
                // is skipped (the sums are the same bit for bit; most of the 27 cells'
                // candidates are that far).
                if r2.iter().fold(0u32, |m, &v| m | u32::from(v < beyond)) == 0 {
                    j += LANES;
                    continue;
                }
                // 1 for the run's particles, 0 for the lanes past its end (a multiply, not a
                // select, so that the loop vectorises whole).
                let live = &LIVE[left.min(LANES)];
                let mut w = [0.0f32; LANES];
                for l in 0..LANES {
                    w[l] = kernel.w_row(r2[l].sqrt()) * live[l];
                }
                if let Some(vol) = volumes {
                    let vol = lanes(vol, j);
                    for l in 0..LANES {
                        w[l] *= vol[l];
                    }
                }
                for l in 0..LANES {
                    norm[l] += w[l];
                }
                for (a, q) in acc.iter_mut().zip(quantities) {
                    let q = lanes(q, j);
                    for l in 0..LANES {
                        a[l] += w[l] * q[l];
                    }
                }
                j += LANES;
            }
        }
        (norm.iter().sum(), acc.map(|a| a.iter().sum()))
    }
}

/// Interpolates each of `quantities` (one value per particle) at each of `points`, with
/// Shepard normalisation (see the module text). Returns one vector per quantity.
pub(crate) fn interpolate(
    positions: &[[f32; 3]],
    volumes: &[f32],
    kernel: KernelKind,
    h: f32,
    quantities: &[&[f32]],
    points: &[[f32; 3]],
) -> Vec<Vec<f32>> {
    match kernel {
        KernelKind::CubicSpline => {
            interpolate_with(positions, volumes, CubicSpline::new(h), quantities, points)
        }
        KernelKind::WendlandC2 => {
            interpolate_with(positions, volumes, WendlandC2::new(h), quantities, points)
        }
    }
}

/// The interpolation, points grouped by grid cell (so each group finds its 9 column runs
/// once) and summed 8 particles at a time ([`Runs::weighted`]).
fn interpolate_with<K: Kernel>(
    positions: &[[f32; 3]],
    volumes: &[f32],
    kernel: K,
    quantities: &[&[f32]],
    points: &[[f32; 3]],
) -> Vec<Vec<f32>> {
    let cells = CellOrdered::new(positions, kernel.support());
    let vol = cells.sorted(volumes);
    let qs: Vec<Vec<f32>> = quantities.iter().map(|q| cells.sorted(q)).collect();
    let mut by_cell: Vec<CellPoint> = points
        .par_iter()
        .enumerate()
        .map(|(i, &x)| (cells.cell_of(x), i as u32))
        .collect();
    by_cell.par_sort_unstable();
    let groups: Vec<&[CellPoint]> = by_cell.chunk_by(|a, b| a.0 == b.0).collect();
    let k = quantities.len();
    // Per group: its points' values, k per point in group order.
    let rows: Vec<Vec<f32>> = groups
        .par_iter()
        .with_min_len(16)
        .map(|group| {
            let runs = cells.runs(group[0].0);
            let sums = Runs {
                runs: &runs,
                xyz: [&cells.xyz[0], &cells.xyz[1], &cells.xyz[2]],
            };
            let mut values = Vec::with_capacity(k * group.len());
            for &(_, i) in group.iter() {
                let x = points[i as usize];
                // Three quantities at a time (the surface's speed, strain and plastic rate
                // in one pass), each pass with its own normalisation sum.
                for q in qs.chunks(3) {
                    let vol = Some(&vol[..]);
                    let mut put = |norm: f32, s: &[f32]| {
                        values.extend(s.iter().map(|&a| if norm > 0.0 { a / norm } else { 0.0 }))
                    };
                    match q {
                        [a] => {
                            let (n, s) = sums.weighted(x, &kernel, vol, [a]);
                            put(n, &s)
                        }
                        [a, b] => {
                            let (n, s) = sums.weighted(x, &kernel, vol, [a, b]);
                            put(n, &s)
                        }
                        [a, b, c] => {
                            let (n, s) = sums.weighted(x, &kernel, vol, [a, b, c]);
                            put(n, &s)
                        }
                        _ => unreachable!("chunks of at most 3"),
                    }
                }
            }
            values
        })
        .collect();
    let mut out = vec![vec![0.0f32; points.len()]; k];
    for (group, values) in groups.iter().zip(&rows) {
        for (&(_, i), v) in group.iter().zip(values.chunks_exact(k.max(1))) {
            for q in 0..k {
                out[q][i as usize] = v[q];
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice(n: i32, dx: f32) -> Vec<[f32; 3]> {
        let mut p = Vec::new();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    p.push([i as f32 * dx, j as f32 * dx, k as f32 * dx]);
                }
            }
        }
        p
    }

    #[test]
    fn summation_density_matches_a_brute_force_sum() {
        let dx = 0.1;
        let mut p = lattice(6, dx);
        for (i, x) in p.iter_mut().enumerate() {
            x[0] += 0.013 * ((i * 7919) % 13) as f32 / 13.0;
        }
        let h = 1.3 * dx;
        let m = 2.5;
        let got = summation_densities(&p, m, KernelKind::CubicSpline, h);
        for (i, xi) in p.iter().enumerate() {
            let mut want = 0.0f64;
            for xj in &p {
                let r =
                    ((xi[0] - xj[0]).powi(2) + (xi[1] - xj[1]).powi(2) + (xi[2] - xj[2]).powi(2))
                        .sqrt();
                want += (m * KernelKind::CubicSpline.w(r, h)) as f64;
            }
            assert!(
                (got[i] as f64 - want).abs() < 1e-5 * want,
                "{i}: {} vs {want}",
                got[i]
            );
        }
    }

    #[test]
    fn a_linear_field_is_reproduced_inside_and_a_constant_one_everywhere() {
        let dx = 0.1;
        let p = lattice(12, dx);
        let vol = vec![dx * dx * dx; p.len()];
        let lin: Vec<f32> = p.iter().map(|x| 2.0 * x[0] + 1.0).collect();
        let one = vec![3.0f32; p.len()];
        let pts = vec![[0.55, 0.52, 0.61], [0.0, 0.3, 0.3], [-0.05, 0.5, 0.5]];
        let r = interpolate(
            &p,
            &vol,
            KernelKind::WendlandC2,
            1.3 * dx,
            &[&lin, &one],
            &pts,
        );
        // Deep inside, a symmetric lattice reproduces a linear field to well under dx.
        assert!((r[0][0] - (2.0 * 0.55 + 1.0)).abs() < 0.01, "{}", r[0][0]);
        for v in &r[1] {
            assert!((v - 3.0).abs() < 1e-5, "{v}");
        }
        // Far outside: no neighbours, 0.
        let far = interpolate(
            &p,
            &vol,
            KernelKind::WendlandC2,
            1.3 * dx,
            &[&one],
            &[[5.0, 5.0, 5.0]],
        );
        assert_eq!(far[0][0], 0.0);
    }
}
