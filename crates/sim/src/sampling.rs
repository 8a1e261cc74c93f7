//! Boundary-conforming initial samples (`particles.sampling = "conforming"`).
//!
//! The lattice sampler ([`crate::shapes::sample`]) clips a cubic lattice to the body: its
//! outer particles sit where the lattice happens to cross the surface, so the particles' own
//! volume per direction carries the lattice's pattern (on the sphere drop's ball, +1.25 cm
//! along <110> and -1.24 cm along <111>, docs/mesh.md), and every surface reconstructed from
//! them shows it. The conforming sampler instead puts one shell of particles on the surface
//! offset `dx/2` inwards (so each shell particle's volume `dx^3` spans the outermost `dx` of
//! the body, as a lattice particle's does), evenly spread over it, and keeps the lattice
//! inside, clipped `dx` below the surface:
//!
//! 1. interior: the body's lattice points at least `dx` below the surface;
//! 2. shell: `N - N_interior` points on the inward offset surface, where
//!    `N = round(V / dx^3)` is the body's volume in particles, so that the mass
//!    `N rho0 dx^3` is `rho0 V` to half a particle (every particle keeps the mass
//!    `rho0 dx^3` the simulator gives it). A sphere's shell is a Fibonacci spiral (even
//!    by construction); a mesh's shell starts from points spread over its triangles by
//!    area;
//! 3. relaxation: particle shifting (Lind et al. 2012): every particle within `3 dx` of the
//!    surface moves by `-D grad C`, `C = sum_j dx^3 W(x - x_j, h)` with the cubic spline at
//!    `h = 1.3 dx`, which evens out the summation density; shell particles are projected
//!    back onto their offset surface, interior ones are kept at least `0.9 dx` deep, and the
//!    deeper lattice does not move.
//!
//! Boxes are sampled by the lattice (it already conforms: its faces lie `dx/2` inside the
//! box's), and so are cylinders (not implemented: their flat caps would need the box's
//! treatment and the side the sphere's).

use std::collections::HashMap;

use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::mesh::Mesh;
use crate::shapes::{self, Body};

/// `particles.sampling`: how a body's initial particles are placed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sampling {
    /// A cubic lattice clipped to the body ([`Body::sample`](crate::Body::sample)). The default.
    #[default]
    Lattice,
    /// A shell on the surface (offset `dx/2` inwards) over the clipped lattice, relaxed; see
    /// the module documentation.
    Conforming,
}

impl Sampling {
    /// True for the default (the scene file omits it).
    pub fn is_lattice(&self) -> bool {
        *self == Sampling::Lattice
    }
}

/// Smoothing ratio of the relaxation's kernel, h / dx (the scenes' 1.3).
const H_RATIO: f64 = 1.3;
/// Relaxation iterations.
pub const RELAX_ITERATIONS: usize = 60;
/// Shifting coefficient D in units of h^2.
const SHIFT: f64 = 0.25;
/// Largest move of one particle in one iteration, in spacings.
const MAX_MOVE: f64 = 0.05;
/// Depth of the band that relaxes, in spacings.
const BAND: f64 = 3.0;
/// Depth of the shell below the surface, in spacings.
pub const SHELL_DEPTH: f64 = 0.5;
/// Least depth of an interior particle during relaxation, in spacings.
const MIN_DEPTH: f64 = 1.2;

impl Body {
    /// The particle positions of the body at spacing `dx` (m) by `sampling`; `surface` as
    /// for [`Body::sample`](crate::Body::sample).
    pub fn sample_with(&self, dx: f64, surface: Option<&Mesh>, sampling: Sampling) -> Vec<DVec3> {
        match sampling {
            Sampling::Lattice => shapes::sample(self, dx, surface),
            Sampling::Conforming => conforming(self, dx, surface),
        }
    }
}

/// A body's surface as the sampler needs it.
trait Surface: Sync {
    /// The nearest surface point to `p` and the outward unit normal there, if one lies
    /// within `BAND + 1` spacings (further points are deep inside).
    fn nearest(&self, p: DVec3) -> Option<(DVec3, DVec3)>;
}

/// A sphere of centre `c` and radius `r`.
struct Ball {
    c: DVec3,
    r: f64,
    dx: f64,
}

impl Surface for Ball {
    fn nearest(&self, p: DVec3) -> Option<(DVec3, DVec3)> {
        let d = p - self.c;
        let l = d.length();
        if l < self.r - (BAND + 1.0) * self.dx || l == 0.0 {
            return None;
        }
        let n = d / l;
        Some((self.c + n * self.r, n))
    }
}

/// The conforming sample of `body` (see the module documentation).
pub fn conforming(body: &Body, dx: f64, surface: Option<&Mesh>) -> Vec<DVec3> {
    match body {
        Body::Sphere { center, radius, .. } => {
            let c = DVec3::from(*center);
            let ball = Ball { c, r: *radius, dx };
            let interior: Vec<DVec3> = shapes::sample(body, dx, None)
                .into_iter()
                .filter(|p| (*p - c).length() <= radius - dx)
                .collect();
            let n = target_count(body.volume(None), dx);
            let shell = fibonacci(
                c,
                radius - SHELL_DEPTH * dx,
                n.saturating_sub(interior.len()),
            );
            relax(&ball, interior, shell, dx)
        }
        Body::Mesh {
            scale, translate, ..
        } => {
            let surface = surface.expect("mesh body sampled without its surface");
            let tm = TriMesh::new(surface, *scale, DVec3::from(*translate), dx);
            let interior: Vec<DVec3> = shapes::sample(body, dx, Some(surface))
                .into_iter()
                .filter(|p| tm.nearest(*p).is_none_or(|(q, _)| (*p - q).length() >= dx))
                .collect();
            let n = target_count(tm.volume, dx);
            let shell: Vec<DVec3> = tm
                .area_points(n.saturating_sub(interior.len()))
                .into_iter()
                .map(|(q, nrm)| q - SHELL_DEPTH * dx * nrm)
                .collect();
            relax(&tm, interior, shell, dx)
        }
        Body::Box { .. } | Body::Cylinder { .. } => shapes::sample(body, dx, surface),
    }
}

/// The body's volume in particles of volume `dx^3`.
fn target_count(volume: f64, dx: f64) -> usize {
    (volume / dx.powi(3)).round().max(0.0) as usize
}

/// `n` points evenly on the sphere of centre `c` and radius `r` (the Fibonacci spiral).
pub fn fibonacci(c: DVec3, r: f64, n: usize) -> Vec<DVec3> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - (2 * i + 1) as f64 / n as f64;
            let s = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as f64;
            c + r * DVec3::new(s * phi.cos(), z, s * phi.sin())
        })
        .collect()
}

/// The cubic spline's dW/dr (3-D normalisation) at distance `r`.
fn dw(r: f64, h: f64) -> f64 {
    let q = r / h;
    let sigma = 1.0 / (std::f64::consts::PI * h.powi(4));
    if q < 1.0 {
        sigma * (-3.0 * q + 2.25 * q * q)
    } else if q < 2.0 {
        -0.75 * sigma * (2.0 - q).powi(2)
    } else {
        0.0
    }
}

/// The cubic spline's plane marginal P(s) = 2 pi int_|s|^2h W(r) r dr: the kernel's mass
/// per unit thickness at distance `s` from a plane, i.e. the rate at which a continuum
/// half-space's share of the kernel grows with the depth of its centre (Simpson, 64
/// intervals).
fn marginal(s: f64, h: f64) -> f64 {
    let (a, b) = (s.abs(), 2.0 * h);
    if a >= b {
        return 0.0;
    }
    let sigma = 1.0 / (std::f64::consts::PI * h.powi(3));
    let w = |r: f64| {
        let q = r / h;
        let v = if q < 1.0 {
            1.0 - 1.5 * q * q + 0.75 * q * q * q
        } else {
            0.25 * (2.0 - q).powi(3)
        };
        sigma * v * r
    };
    let m = 64;
    let step = (b - a) / m as f64;
    let mut sum = w(a) + w(b);
    for k in 1..m {
        sum += if k % 2 == 1 { 4.0 } else { 2.0 } * w(a + k as f64 * step);
    }
    2.0 * std::f64::consts::PI * sum * step / 3.0
}

/// Points binned into cubic cells of edge `cell`.
struct Bins {
    cell: f64,
    map: HashMap<[i64; 3], Vec<u32>>,
}

impl Bins {
    /// The points `points[i]`, `i` in `which`, binned by their index.
    fn new(points: &[DVec3], which: &[usize], cell: f64) -> Bins {
        let mut map: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        for &i in which {
            map.entry(key(points[i], cell)).or_default().push(i as u32);
        }
        Bins { cell, map }
    }

    /// Calls `f` with each point index in the 27 cells about `p`.
    fn around(&self, p: DVec3, mut f: impl FnMut(u32)) {
        let k = key(p, self.cell);
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(v) = self.map.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) {
                        v.iter().copied().for_each(&mut f);
                    }
                }
            }
        }
    }
}

fn key(p: DVec3, cell: f64) -> [i64; 3] {
    (p / cell).floor().as_i64vec3().to_array()
}

/// Relaxes the band near the surface (see the module documentation); the interior points
/// first, then the shell.
fn relax(s: &impl Surface, interior: Vec<DVec3>, shell: Vec<DVec3>, dx: f64) -> Vec<DVec3> {
    let n_int = interior.len();
    let mut x = interior;
    x.extend(shell);
    let h = H_RATIO * dx;
    let vol = dx.powi(3);
    // The particles that move: the shell, and the interior within BAND spacings.
    let moving: Vec<usize> = (0..x.len())
        .filter(|&i| {
            i >= n_int
                || s.nearest(x[i])
                    .is_some_and(|(q, _)| (x[i] - q).length() < BAND * dx)
        })
        .collect();
    // The particles a moving one can reach: those in the 5^3 cells of edge 2h about it
    // (at least 4h away, where a moving particle drifts by well under 2h); only they are
    // binned in each iteration.
    let all: Vec<usize> = (0..x.len()).collect();
    let wide = Bins::new(&x, &all, 4.0 * h);
    let mut near = vec![false; x.len()];
    for &i in &moving {
        wide.around(x[i], |j| near[j as usize] = true);
    }
    let active: Vec<usize> = (0..x.len()).filter(|&i| near[i]).collect();
    let mut step = vec![DVec3::ZERO; x.len()];
    for _ in 0..RELAX_ITERATIONS {
        let bins = Bins::new(&x, &active, 2.0 * h);
        let steps: Vec<DVec3> = moving
            .par_iter()
            .map(|&i| {
                let mut grad = DVec3::ZERO;
                bins.around(x[i], |j| {
                    // A shell particle is spread by the shell alone (the interior's unevenness
                    // would clump it); an interior one by every neighbour.
                    if i >= n_int && (j as usize) < n_int {
                        return;
                    }
                    let d = x[i] - x[j as usize];
                    let r = d.length();
                    if r > 0.0 && r < 2.0 * h {
                        grad += vol * dw(r, h) * d / r;
                    }
                });
                // Less the gradient a continuum filling the body would give (the half-space
                // below the nearest surface point): what is left is the sample's unevenness,
                // not the free surface, which would pull the band outwards.
                if i < n_int {
                    if let Some((q, n)) = s.nearest(x[i]) {
                        grad += marginal((q - x[i]).dot(n), h) * n;
                    }
                }
                let mv = -SHIFT * h * h * grad;
                let l = mv.length();
                if l > MAX_MOVE * dx {
                    mv * (MAX_MOVE * dx / l)
                } else {
                    mv
                }
            })
            .collect();
        for (&i, st) in moving.iter().zip(&steps) {
            step[i] = *st;
        }
        for &i in &moving {
            x[i] = constrain(s, x[i] + step[i], i >= n_int, dx);
        }
    }
    x
}

/// `p` put back where it may be: a shell particle (`shell`) onto the offset surface
/// `SHELL_DEPTH` deep, an interior one at least `MIN_DEPTH` deep.
fn constrain(s: &impl Surface, p: DVec3, shell: bool, dx: f64) -> DVec3 {
    let Some((q, n)) = s.nearest(p) else {
        return p;
    };
    // Away from the nearest surface point q, inwards (along the normal if p went
    // outside): points sharing a nearest vertex or edge stay apart.
    let d = p - q;
    let (dir, depth) = if d.dot(n) < 0.0 && d.length() > 1e-9 * dx {
        (d / d.length(), d.length())
    } else {
        (-n, 0.0)
    };
    if shell {
        q + SHELL_DEPTH * dx * dir
    } else if depth < MIN_DEPTH * dx {
        q + MIN_DEPTH * dx * dir
    } else {
        p
    }
}

/// A triangle mesh scaled and moved, binned for nearest-point queries within
/// `BAND + 1` spacings.
struct TriMesh {
    v: Vec<DVec3>,
    /// Area-weighted vertex normals (unit).
    vn: Vec<DVec3>,
    t: Vec<[u32; 3]>,
    volume: f64,
    cell: f64,
    bins: HashMap<[i64; 3], Vec<u32>>,
}

impl TriMesh {
    fn new(m: &Mesh, scale: f64, translate: DVec3, dx: f64) -> TriMesh {
        let v: Vec<DVec3> = m
            .vertices
            .iter()
            .map(|p| DVec3::from(p.map(f64::from)) * scale + translate)
            .collect();
        let mut vn = vec![DVec3::ZERO; v.len()];
        let mut volume = 0.0;
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| v[i as usize]);
            let n = (b - a).cross(c - a);
            for &i in t {
                vn[i as usize] += n;
            }
            volume += a.dot(b.cross(c)) / 6.0;
        }
        for n in &mut vn {
            *n = n.normalize_or_zero();
        }
        let cell = dx;
        let reach = (BAND + 1.0) * dx;
        let mut bins: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        for (ti, t) in m.triangles.iter().enumerate() {
            let [a, b, c] = t.map(|i| v[i as usize]);
            let lo = key(a.min(b).min(c) - DVec3::splat(reach), cell);
            let hi = key(a.max(b).max(c) + DVec3::splat(reach), cell);
            for z in lo[2]..=hi[2] {
                for y in lo[1]..=hi[1] {
                    for x in lo[0]..=hi[0] {
                        bins.entry([x, y, z]).or_default().push(ti as u32);
                    }
                }
            }
        }
        TriMesh {
            v,
            vn,
            t: m.triangles.clone(),
            volume,
            cell,
            bins,
        }
    }

    /// `n` points spread over the triangles by area (a stratified walk along the
    /// cumulative area with a fixed low-discrepancy offset inside each triangle), with the
    /// interpolated vertex normal at each.
    fn area_points(&self, n: usize) -> Vec<(DVec3, DVec3)> {
        let areas: Vec<f64> = self
            .t
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.v[i as usize]);
                0.5 * (b - a).cross(c - a).length()
            })
            .collect();
        let total: f64 = areas.iter().sum();
        let mut out = Vec::with_capacity(n);
        let (mut acc, mut ti) = (0.0, 0);
        for k in 0..n {
            let target = (k as f64 + 0.5) / n as f64 * total;
            while ti + 1 < areas.len() && acc + areas[ti] < target {
                acc += areas[ti];
                ti += 1;
            }
            // R2 sequence (Roberts 2018) for the point inside the triangle, folded.
            let g = 1.324_717_957_244_746;
            let (mut u, mut w) = (
                (0.5 + k as f64 / g).fract(),
                (0.5 + k as f64 / (g * g)).fract(),
            );
            if u + w > 1.0 {
                (u, w) = (1.0 - u, 1.0 - w);
            }
            let t = self.t[ti].map(|i| i as usize);
            let p = self.v[t[0]] * (1.0 - u - w) + self.v[t[1]] * u + self.v[t[2]] * w;
            let nrm = (self.vn[t[0]] * (1.0 - u - w) + self.vn[t[1]] * u + self.vn[t[2]] * w)
                .normalize_or_zero();
            out.push((p, nrm));
        }
        out
    }
}

impl Surface for TriMesh {
    fn nearest(&self, p: DVec3) -> Option<(DVec3, DVec3)> {
        let list = self.bins.get(&key(p, self.cell))?;
        let mut best: Option<(f64, DVec3, DVec3)> = None;
        for &ti in list {
            let t = self.t[ti as usize].map(|i| i as usize);
            let (q, bary) = closest_on_triangle(p, self.v[t[0]], self.v[t[1]], self.v[t[2]]);
            let d2 = (p - q).length_squared();
            if best.is_none_or(|b| d2 < b.0) {
                let n = self.vn[t[0]] * bary[0] + self.vn[t[1]] * bary[1] + self.vn[t[2]] * bary[2];
                best = Some((d2, q, n.normalize_or_zero()));
            }
        }
        let (d2, q, n) = best?;
        (d2.sqrt() <= (BAND + 1.0) * self.cell).then_some((q, n))
    }
}

/// The point of triangle abc nearest to `p`, and its barycentric coordinates (Ericson,
/// Real-Time Collision Detection, 5.1.5).
fn closest_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> (DVec3, [f64; 3]) {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, [1.0, 0.0, 0.0]);
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return (b, [0.0, 1.0, 0.0]);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (a + v * ab, [1.0 - v, v, 0.0]);
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return (c, [0.0, 0.0, 1.0]);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (a + w * ac, [1.0 - w, 0.0, w]);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + w * (c - b), [0.0, 1.0 - w, w]);
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    (a + ab * v + ac * w, [1.0 - v - w, v, w])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sphere drop's ball (R = 1 m, dx = 0.1167 m) and its conforming sample.
    fn ball() -> (DVec3, f64, f64, Vec<DVec3>) {
        let (c, r, dx) = (DVec3::new(0.0, 2.0, 0.0), 1.0, 0.1167);
        let body = Body::Sphere {
            center: c.to_array(),
            radius: r,
            velocity: [0.0; 3],
        };
        (c, r, dx, body.sample_with(dx, None, Sampling::Conforming))
    }

    #[test]
    fn conforming_ball_has_its_volume_and_a_spherical_shell() {
        let (c, r, dx, x) = ball();
        // The mass N rho0 dx^3 against rho0 4/3 pi R^3 (measured +0.016%; the lattice
        // has -1.3%).
        let v = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        let dv = x.len() as f64 * dx.powi(3) / v - 1.0;
        assert!(dv.abs() < 0.005, "N dx^3 / V - 1 = {dv}");
        // Every particle is on the shell R - dx/2 (to 1e-6 m) or at least MIN_DEPTH deep.
        let rs = r - SHELL_DEPTH * dx;
        let on_shell = x
            .iter()
            .filter(|p| ((**p - c).length() - rs).abs() < 1e-6)
            .count();
        assert!(x.iter().all(|p| {
            let l = (*p - c).length();
            (l - rs).abs() < 1e-6 || l <= r - MIN_DEPTH * dx + 1e-9
        }));
        // The shell holds about its area over dx^2 (measured 797 against 818.7: the
        // lattice clipped at R - dx holds a little more than its sphere's volume).
        let area = 4.0 * std::f64::consts::PI * rs * rs / (dx * dx);
        assert!(
            (on_shell as f64 / area - 1.0).abs() < 0.04,
            "{on_shell} on the shell, area / dx^2 = {area}"
        );
    }

    #[test]
    fn conforming_ball_keeps_particles_apart_and_its_density() {
        let (c, r, dx, x) = ball();
        let h = H_RATIO * dx;
        let sigma = 1.0 / (std::f64::consts::PI * h.powi(3));
        let w = |d: f64| {
            let q = d / h;
            sigma
                * if q < 1.0 {
                    1.0 - 1.5 * q * q + 0.75 * q.powi(3)
                } else if q < 2.0 {
                    0.25 * (2.0 - q).powi(3)
                } else {
                    0.0
                }
        };
        let mut nn = f64::INFINITY;
        let mut worst: f64 = 0.0;
        for (i, p) in x.iter().enumerate() {
            let mut rho = 0.0;
            for (j, q) in x.iter().enumerate() {
                let d = (*p - *q).length();
                if i != j {
                    nn = nn.min(d);
                }
                rho += dx.powi(3) * w(d);
            }
            // Particles with a full support: the SPH summation density against rho0 = 1
            // (brute force; the lattice's own is 1.0027 with h = 1.3 dx).
            if r - (*p - c).length() > 2.0 * h {
                worst = worst.max((rho - 1.0).abs());
            }
        }
        // Measured: nearest neighbour 0.700 dx, worst interior density error 1.67%.
        assert!(nn >= 0.69 * dx, "nearest neighbour {} dx", nn / dx);
        assert!(worst < 0.025, "interior density error {worst}");
    }

    #[test]
    fn conforming_mesh_cube_keeps_its_volume() {
        // A 1 m cube as a mesh at dx = 0.1: N dx^3 = 1 m^3 to half a particle, and every
        // particle at least dx/2 inside (to 0.05 dx), as a lattice particle would be.
        let v = |i: u32| [0, 1, 2].map(|a| if i >> a & 1 == 0 { 0.0f32 } else { 1.0 });
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let triangles = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        let cube = Mesh {
            vertices: (0..8).map(v).collect(),
            normals: vec![],
            triangles,
        };
        let body = Body::Mesh {
            path: String::new(),
            scale: 1.0,
            translate: [0.0; 3],
            velocity: [0.0; 3],
        };
        let dx = 0.1;
        let x = body.sample_with(dx, Some(&cube), Sampling::Conforming);
        assert_eq!(x.len(), 1000);
        // Near an edge the last projection onto one face's offset can leave a point nearer
        // the other face (measured: 0.063 dx at most).
        let eps = 0.1 * dx;
        assert!(x.iter().all(|p| p.cmpge(DVec3::splat(0.5 * dx - eps)).all()
            && p.cmple(DVec3::splat(1.0 - 0.5 * dx + eps)).all()));
    }

    #[test]
    fn lattice_sampling_is_the_lattice() {
        let body = Body::Sphere {
            center: [0.0; 3],
            radius: 0.5,
            velocity: [0.0; 3],
        };
        assert_eq!(
            body.sample_with(0.1, None, Sampling::Lattice),
            shapes::sample(&body, 0.1, None)
        );
    }
}
