//! Boundary-conforming initial samples (`particles.sampling = "conforming"`, the default).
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

mod bvh;
#[cfg(test)]
pub(crate) use bvh::soup;
mod cells;
mod density;
mod lists;
mod near;
mod relax;
mod spread;
mod trimesh;

use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::mesh::Mesh;
use crate::shapes::{self, Body};
use near::Near;
use relax::{constrain, relax};
use trimesh::TriMesh;

/// `particles.sampling`: how a body's initial particles are placed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sampling {
    /// A cubic lattice clipped to the body ([`Body::sample`](crate::Body::sample)): the
    /// paper's initial condition.
    Lattice,
    /// A shell on the surface (offset `dx/2` inwards) over the clipped lattice, relaxed; see
    /// the module documentation. The default; boxes and cylinders keep the lattice.
    #[default]
    Conforming,
}

impl Sampling {
    /// The conforming sample's least pair spacing, in spacings (guaranteed: see
    /// [`MIN_GAP`]).
    pub const MIN_GAP: f64 = MIN_GAP;

    /// True for the default (the scene file omits it).
    pub fn is_default(&self) -> bool {
        *self == Sampling::default()
    }
}

/// Smoothing ratio of the relaxation's kernel, h / dx (the scenes' 1.3).
const H_RATIO: f64 = 1.3;
/// Relaxation iterations.
pub const RELAX_ITERATIONS: usize = 60;
/// Depth of the band that relaxes, in spacings.
const BAND: f64 = 3.0;
/// Depth of the shell below the surface, in spacings.
pub const SHELL_DEPTH: f64 = 0.5;
/// Least depth of an interior particle during relaxation, in spacings.
const MIN_DEPTH: f64 = 1.2;
/// The sample's least pair spacing, in spacings: the shell's candidates are picked at
/// least this far from each other and from the interior, and no relaxation step brings a
/// pair nearer.
pub const MIN_GAP: f64 = 0.5;
/// Shell candidates per shell particle (a mesh body's).
const CANDIDATES: usize = 8;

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

    /// As [`Surface::nearest`], for a particle that asks again and again from about the
    /// same place: `near` keeps what its earlier queries found (the same answer, fewer
    /// triangles tested; see [`near`]).
    fn nearest_near(&self, p: DVec3, near: &mut Near) -> Option<(DVec3, DVec3)> {
        let _ = near;
        self.nearest(p)
    }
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
            let m = n.saturating_sub(interior.len());
            let candidates: Vec<(DVec3, DVec3)> = tm
                .area_points(CANDIDATES * m)
                .into_par_iter()
                .map(|(q, nrm)| (constrain(&tm, q - SHELL_DEPTH * dx * nrm, true, dx), nrm))
                .collect();
            let shell = spread::spread(&candidates, &interior, m, MIN_GAP * dx, dx);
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
        let (mut compression, mut most): (f64, f64) = (0.0, 0.0);
        for (i, p) in x.iter().enumerate() {
            let mut rho = 0.0;
            for (j, q) in x.iter().enumerate() {
                let d = (*p - *q).length();
                if i != j {
                    nn = nn.min(d);
                }
                rho += dx.powi(3) * w(d);
            }
            compression += (rho - 1.0).max(0.0) / x.len() as f64;
            most = most.max(rho - 1.0);
            // Particles with a full support: the SPH summation density against rho0 = 1
            // (brute force; the lattice's own is 1.0027 with h = 1.3 dx).
            if r - (*p - c).length() > 2.0 * h {
                worst = worst.max((rho - 1.0).abs());
            }
        }
        eprintln!(
            "nearest {} dx, interior error {worst}, mean compression {compression:.3e}, max {most:.3e}",
            nn / dx
        );
        // Measured: nearest neighbour 0.701 dx, worst interior density error 1.24% (an
        // under-density: 1.67% over rho0 before the density pass); the mean compression
        // over all particles, mean max(rho/rho0 - 1, 0), 2.5e-5 and the largest 8.1e-4
        // (3.0e-3 and 1.7e-2 before the density pass).
        assert!(nn >= 0.69 * dx, "nearest neighbour {} dx", nn / dx);
        assert!(worst < 0.019, "interior density error {worst}");
        assert!(compression < 4e-5, "mean compression {compression}");
        assert!(most < 1.2e-3, "largest compression {most}");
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
