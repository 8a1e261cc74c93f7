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
type CellRange<'a> = (&'a (i32, i32, i32), &'a (u32, u32));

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
pub(crate) struct ParticleGrid<'a> {
    positions: &'a [[f32; 3]],
    cell: f32,
    /// Particle indices sorted by cell.
    order: Vec<u32>,
    /// Cell key -> range in `order`.
    ranges: HashMap<(i32, i32, i32), (u32, u32), BuildCellHasher>,
}

impl<'a> ParticleGrid<'a> {
    /// Bins `positions` in cells of edge `support` (m).
    pub(crate) fn new(positions: &'a [[f32; 3]], support: f32) -> Self {
        let key = |p: &[f32; 3]| {
            (
                (p[0] / support).floor() as i32,
                (p[1] / support).floor() as i32,
                (p[2] / support).floor() as i32,
            )
        };
        let mut keyed: Vec<((i32, i32, i32), u32)> = positions
            .par_iter()
            .enumerate()
            .map(|(i, p)| (key(p), i as u32))
            .collect();
        keyed.par_sort_unstable();
        let mut ranges = HashMap::with_capacity_and_hasher(keyed.len() / 8, BuildCellHasher);
        let mut start = 0;
        for i in 1..=keyed.len() {
            if i == keyed.len() || keyed[i].0 != keyed[start].0 {
                ranges.insert(keyed[start].0, (start as u32, i as u32));
                start = i;
            }
        }
        ParticleGrid {
            positions,
            cell: support,
            order: keyed.into_iter().map(|(_, i)| i).collect(),
            ranges,
        }
    }

    /// Calls `f(j, r)` for every particle `j` within distance `cell` of `x`.
    #[inline]
    pub(crate) fn for_each_within(&self, x: [f32; 3], mut f: impl FnMut(usize, f32)) {
        let c = [
            (x[0] / self.cell).floor() as i32,
            (x[1] / self.cell).floor() as i32,
            (x[2] / self.cell).floor() as i32,
        ];
        let r2max = self.cell * self.cell;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(&(a, b)) =
                        self.ranges
                            .get(&neighbour_cell((c[0], c[1], c[2]), dx, dy, dz))
                    else {
                        continue;
                    };
                    for &j in &self.order[a as usize..b as usize] {
                        let p = self.positions[j as usize];
                        let d = [x[0] - p[0], x[1] - p[1], x[2] - p[2]];
                        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                        if r2 < r2max {
                            f(j as usize, r2.sqrt());
                        }
                    }
                }
            }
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
    // The kernels of ooze_sim::kernel, term for term, with both pieces computed and one
    // selected, so that the lanes below vectorise (the tests compare with a brute-force sum).
    let inv_h = 1.0 / h;
    match kernel {
        KernelKind::CubicSpline => {
            let sigma = 1.0 / (std::f32::consts::PI * h * h * h);
            summation_with(positions, mass, 2.0 * h, move |r| {
                let q = r * inv_h;
                let t = 2.0 - q;
                let inner = sigma * (1.0 - 1.5 * q * q + 0.75 * q * q * q);
                let outer = sigma * 0.25 * t * t * t;
                if q < 1.0 {
                    inner
                } else if q < 2.0 {
                    outer
                } else {
                    0.0
                }
            })
        }
        KernelKind::WendlandC2 => {
            let alpha = 21.0 / (16.0 * std::f32::consts::PI * h * h * h);
            summation_with(positions, mass, 2.0 * h, move |r| {
                let q = r * inv_h;
                let t = 1.0 - 0.5 * q;
                let t2 = t * t;
                let v = alpha * t2 * t2 * (1.0 + 2.0 * q);
                if q < 2.0 {
                    v
                } else {
                    0.0
                }
            })
        }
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

/// Lanes of the density sum (AVX2 holds 8 f32).
const LANES: usize = 8;

/// The density sum with `w(r)`, the kernel inside its support `support` (outside it the
/// lanes are masked). Cell by cell (cells of edge `support`): the particles are copied in
/// cell order into coordinate arrays, so that the three cells `z - 1 ..= z + 1` of each of
/// the 9 neighbour columns are one contiguous run, summed `LANES` at a time.
fn summation_with(
    positions: &[[f32; 3]],
    mass: f32,
    support: f32,
    w: impl Fn(f32) -> f32 + Sync + Copy,
) -> Vec<f32> {
    let grid = ParticleGrid::new(positions, support);
    let coord = |a: usize| -> Vec<f32> {
        let mut v: Vec<f32> = grid
            .order
            .iter()
            .map(|&i| positions[i as usize][a])
            .collect();
        // Padding for the last run's whole chunk (masked by index).
        v.extend([0.0; LANES]);
        v
    };
    let (xs, ys, zs) = (coord(0), coord(1), coord(2));
    let cells: Vec<CellRange<'_>> = grid.ranges.iter().collect();
    let r2max = grid.cell * grid.cell;
    let per_cell: Vec<Vec<(u32, f32)>> = cells
        .par_iter()
        .with_min_len(64)
        .map(|(c, &(a, b))| {
            let mut runs: Vec<(usize, usize)> = Vec::with_capacity(9);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    let run = (-1..=1)
                        .filter_map(|dz| grid.ranges.get(&neighbour_cell(**c, dx, dy, dz)))
                        .fold(None, |acc: Option<(u32, u32)>, &(s, e)| {
                            Some(acc.map_or((s, e), |(s0, _)| (s0, e)))
                        });
                    if let Some((s, e)) = run {
                        runs.push((s as usize, e as usize));
                    }
                }
            }
            (a as usize..b as usize)
                .map(|k| {
                    let sum = Runs {
                        runs: &runs,
                        xyz: [&xs, &ys, &zs],
                        r2max,
                    };
                    (grid.order[k], sum.density([xs[k], ys[k], zs[k]], w) * mass)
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
/// `LANES` entries of padding) within the support `r2max` (squared) of a cell's particles.
struct Runs<'a> {
    runs: &'a [(usize, usize)],
    xyz: [&'a [f32]; 3],
    r2max: f32,
}

impl Runs<'_> {
    /// `sum_j w(|x - x_j|)` over the runs' particles within the support, with AVX2 where
    /// the CPU has it (the same arithmetic, nothing fused).
    #[inline]
    fn density(&self, x: [f32; 3], w: impl Fn(f32) -> f32 + Copy) -> f32 {
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2, checked just above.
                return unsafe { self.density_avx2(x, w) };
            }
        }
        self.density_generic(x, w)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn density_avx2(&self, x: [f32; 3], w: impl Fn(f32) -> f32 + Copy) -> f32 {
        self.density_generic(x, w)
    }

    #[inline(always)]
    fn density_generic(&self, x: [f32; 3], w: impl Fn(f32) -> f32 + Copy) -> f32 {
        let [xs, ys, zs] = self.xyz;
        let mut acc = [0.0f32; LANES];
        for &(s, e) in self.runs {
            let mut j = s;
            while j < e {
                let left = e - j;
                let (cx, cy, cz) = (&xs[j..j + LANES], &ys[j..j + LANES], &zs[j..j + LANES]);
                for l in 0..LANES {
                    let d = [x[0] - cx[l], x[1] - cy[l], x[2] - cz[l]];
                    let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                    let v = w(r2.sqrt());
                    acc[l] += if r2 < self.r2max && l < left { v } else { 0.0 };
                }
                j += LANES;
            }
        }
        acc.iter().sum()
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

fn interpolate_with<K: Kernel>(
    positions: &[[f32; 3]],
    volumes: &[f32],
    kernel: K,
    quantities: &[&[f32]],
    points: &[[f32; 3]],
) -> Vec<Vec<f32>> {
    let grid = ParticleGrid::new(positions, kernel.support());
    let k = quantities.len();
    let mut out = vec![vec![0.0f32; points.len()]; k];
    let rows: Vec<Vec<f32>> = points
        .par_iter()
        .with_min_len(1024)
        .map(|&x| {
            let mut acc = vec![0.0f64; k + 1];
            grid.for_each_within(x, |j, r| {
                let w = (volumes[j] * kernel.w(r)) as f64;
                acc[k] += w;
                for (a, q) in acc.iter_mut().zip(quantities) {
                    *a += w * q[j] as f64;
                }
            });
            let norm = acc[k];
            acc[..k]
                .iter()
                .map(|&a| if norm > 0.0 { (a / norm) as f32 } else { 0.0 })
                .collect()
        })
        .collect();
    for (i, r) in rows.iter().enumerate() {
        for q in 0..k {
            out[q][i] = r[q];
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
