//! Initial particle sets: cubic lattices of spacing `dx` clipped to a body's inside.
//!
//! Lattices are aligned so that a body's lowest layer sits `dx/2` above its lowest point
//! (a body standing on the floor touches it with a half-spacing gap, as a particle's
//! volume would). Meshes use an exact inside test: a ray along +x from each lattice row
//! is intersected with every triangle once, and the signed crossings give the winding
//! number of each point in the row (non-zero = inside).

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::mesh::Mesh;

/// `[[body]]`: one body of material, sampled on a lattice.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum Body {
    /// A ball: `center` (m), `radius` (m).
    Sphere {
        center: [f64; 3],
        radius: f64,
        /// Initial velocity (m/s).
        #[serde(default)]
        velocity: [f64; 3],
    },
    /// An axis-aligned box between `min` and `max` (m).
    Box {
        min: [f64; 3],
        max: [f64; 3],
        #[serde(default)]
        velocity: [f64; 3],
    },
    /// A vertical cylinder: base centre `base` (m), `radius` (m), `height` (m).
    Cylinder {
        base: [f64; 3],
        radius: f64,
        height: f64,
        #[serde(default)]
        velocity: [f64; 3],
    },
    /// A closed triangle mesh (PLY) at `path` (relative to the scene file), scaled by
    /// `scale` about the origin, then moved by `translate` (m).
    Mesh {
        path: String,
        #[serde(default = "unit")]
        scale: f64,
        #[serde(default)]
        translate: [f64; 3],
        #[serde(default)]
        velocity: [f64; 3],
    },
}

fn unit() -> f64 {
    1.0
}

impl Body {
    /// Initial velocity of the body's particles (m/s).
    pub fn velocity(&self) -> [f64; 3] {
        match self {
            Body::Sphere { velocity, .. }
            | Body::Box { velocity, .. }
            | Body::Cylinder { velocity, .. }
            | Body::Mesh { velocity, .. } => *velocity,
        }
    }

    /// The body's volume (m^3), for estimating particle counts before sampling. For a
    /// mesh, pass its (unscaled) enclosed volume.
    pub fn volume(&self, mesh_volume: Option<f64>) -> f64 {
        match self {
            Body::Sphere { radius, .. } => 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3),
            Body::Box { min, max, .. } => (0..3).map(|a| (max[a] - min[a]).max(0.0)).product(),
            Body::Cylinder { radius, height, .. } => {
                std::f64::consts::PI * radius * radius * height
            }
            Body::Mesh { scale, .. } => mesh_volume.unwrap_or(0.0) * scale.powi(3),
        }
    }
}

/// The vertices of a body's surface (f32, as mesh files store them) in f64, scaled about
/// the origin and moved: the one place where the sampler leaves f32 (exactly: every f32 is
/// an f64).
fn vertices_f64(surface: &Mesh, scale: f64, translate: DVec3) -> Vec<DVec3> {
    surface
        .vertices
        .iter()
        .map(|v| DVec3::from(v.map(f64::from)) * scale + translate)
        .collect()
}

/// Lattice points `origin + dx (i, j, k)` covering `[lo, hi]`, kept where `inside` holds.
/// Lattice layers per axis covering `lo..hi`: an extent of a whole number of spacings
/// that rounding leaves a hair over (0.15 / 0.05 = 3.0000000000000004) gets no extra layer.
fn layers(lo: DVec3, hi: DVec3, dx: f64) -> glam::UVec3 {
    ((hi - lo) / dx - DVec3::splat(1e-9))
        .ceil()
        .max(DVec3::ONE)
        .as_uvec3()
}

fn lattice(lo: DVec3, hi: DVec3, dx: f64, mut inside: impl FnMut(DVec3) -> bool) -> Vec<DVec3> {
    let origin = lo + DVec3::splat(0.5 * dx);
    let n = layers(lo, hi, dx);
    let mut out = Vec::new();
    for k in 0..n.z {
        for j in 0..n.y {
            for i in 0..n.x {
                let p = origin + DVec3::new(i as f64, j as f64, k as f64) * dx;
                if inside(p) {
                    out.push(p);
                }
            }
        }
    }
    out
}

impl Body {
    /// The particle positions of the body at spacing `dx` (m). `surface` is required for
    /// [`Body::Mesh`]: its closed, outward-wound surface as read, before `scale` and
    /// `translate`.
    pub fn sample(&self, dx: f64, surface: Option<&Mesh>) -> Vec<DVec3> {
        sample(self, dx, surface)
    }
}

/// [`Body::sample`].
pub(crate) fn sample(body: &Body, dx: f64, surface: Option<&Mesh>) -> Vec<DVec3> {
    match body {
        Body::Sphere { center, radius, .. } => {
            let c = DVec3::from(*center);
            // Centre the lattice on the sphere so the sample is symmetric.
            let r = *radius;
            let m = (r / dx).floor() + 1.0;
            let lo = c - DVec3::splat((m + 0.5) * dx);
            lattice(lo, c + DVec3::splat((m + 0.5) * dx), dx, |p| {
                (p - c).length_squared() <= r * r
            })
        }
        Body::Box { min, max, .. } => lattice(DVec3::from(*min), DVec3::from(*max), dx, |_| true),
        Body::Cylinder {
            base,
            radius,
            height,
            ..
        } => {
            let b = DVec3::from(*base);
            let (r, hgt) = (*radius, *height);
            let lo = b - DVec3::new(r, 0.0, r);
            let hi = b + DVec3::new(r, hgt, r);
            lattice(lo, hi, dx, |p| {
                let d = p - b;
                d.x * d.x + d.z * d.z <= r * r && d.y >= 0.0 && d.y <= hgt
            })
        }
        Body::Mesh {
            scale, translate, ..
        } => {
            let surface = surface.expect("mesh body sampled without its surface");
            let vertices = vertices_f64(surface, *scale, DVec3::from(*translate));
            points_inside(&vertices, &surface.triangles, dx)
        }
    }
}

/// Lattice points strictly inside a closed, outward-wound surface, by per-row signed ray
/// crossings.
#[cfg(test)]
fn sample_inside(surface: &Mesh, dx: f64) -> Vec<DVec3> {
    let vertices = vertices_f64(surface, 1.0, DVec3::ZERO);
    points_inside(&vertices, &surface.triangles, dx)
}

/// The lattice points strictly inside a closed, outward-wound surface (f64 vertices), by
/// per-row signed ray crossings.
fn points_inside(vertices: &[DVec3], triangles: &[[u32; 3]], dx: f64) -> Vec<DVec3> {
    points_inside_by(vertices, triangles, dx, false)
}

/// [`points_inside`], each row's ray tested against the triangles whose box it meets, or
/// (`every`, for the tests) against every triangle.
fn points_inside_by(
    vertices: &[DVec3],
    triangles: &[[u32; 3]],
    dx: f64,
    every: bool,
) -> Vec<DVec3> {
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for &v in vertices {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if triangles.is_empty() {
        return Vec::new();
    }
    let origin = lo + DVec3::splat(0.5 * dx);
    let n = layers(lo, hi, dx);
    // Tiny irrational offset of the ray off the lattice row, so no ray passes exactly
    // through a vertex or along an edge of a mesh whose coordinates are "round".
    let jitter = DVec3::new(
        0.0,
        1.0e-7 * std::f64::consts::SQRT_2,
        1.0e-7 * std::f64::consts::PI,
    ) * dx;
    let (start, order) = if every {
        let rows = (n.y * n.z) as usize;
        let len = triangles.len() as u32;
        (
            (0..=rows as u32).map(|r| r * len).collect(),
            (0..rows as u32).flat_map(|_| 0..len).collect(),
        )
    } else {
        rows_of_triangles(vertices, triangles, origin + jitter, n, dx)
    };
    let mut crossings: Vec<(f64, i32)> = Vec::new();
    let mut out = Vec::new();
    for k in 0..n.z {
        for j in 0..n.y {
            let row = origin + DVec3::new(0.0, j as f64, k as f64) * dx;
            let (y, z) = (row.y + jitter.y, row.z + jitter.z);
            crossings.clear();
            let r = (k * n.y + j) as usize;
            for &t in &order[start[r] as usize..start[r + 1] as usize] {
                let [a, b, c] = triangles[t as usize].map(|i| vertices[i as usize]);
                if let Some(hit) = ray_x_crossing(a, b, c, y, z) {
                    crossings.push(hit);
                }
            }
            crossings.sort_by(|p, q| p.0.total_cmp(&q.0));
            for i in 0..n.x {
                let x = row.x + i as f64 * dx;
                // Winding number: signed crossings to the right of x.
                let w: i32 = crossings.iter().filter(|c| c.0 > x).map(|c| c.1).sum();
                if w != 0 {
                    out.push(DVec3::new(x, row.y, row.z));
                }
            }
        }
    }
    out
}

/// The triangles each lattice row's ray may cross, as compressed rows (row `k n.y + j`'s
/// are `order[start[r]..start[r + 1]]`, ascending): those whose box in (y, z), widened by
/// 0.01 dx for rounding, holds the ray's (y, z) (`o`: the ray of row (0, 0)). A ray
/// outside a triangle's box cannot cross it (`ray_x_crossing` is None), so each row meets
/// the same crossings in the same order as a scan of every triangle, which tested every
/// triangle in every row (the bunny's 3.5% of its set-up, serial).
fn rows_of_triangles(
    vertices: &[DVec3],
    triangles: &[[u32; 3]],
    o: DVec3,
    n: glam::UVec3,
    dx: f64,
) -> (Vec<u32>, Vec<u32>) {
    // The rows j (or k) whose coordinate lies within lo..=hi, widened by 0.01 dx.
    let span = |lo: f64, hi: f64, o: f64, len: u32| {
        let a = ((lo - o) / dx - 0.01).floor().max(0.0);
        let b = ((hi - o) / dx + 0.01).ceil().min(f64::from(len) - 1.0);
        (a as u32)..=(b as u32)
    };
    let spans: Vec<_> = triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| vertices[i as usize]);
            let (lo, hi) = (a.min(b).min(c), a.max(b).max(c));
            (span(lo.y, hi.y, o.y, n.y), span(lo.z, hi.z, o.z, n.z))
        })
        .collect();
    let mut start = vec![0u32; (n.y * n.z) as usize + 1];
    for (js, ks) in &spans {
        for k in ks.clone() {
            for j in js.clone() {
                start[(k * n.y + j) as usize + 1] += 1;
            }
        }
    }
    for r in 0..start.len() - 1 {
        start[r + 1] += start[r];
    }
    let mut fill = start.clone();
    let mut order = vec![0u32; *start.last().unwrap() as usize];
    for (t, (js, ks)) in spans.iter().enumerate() {
        for k in ks.clone() {
            for j in js.clone() {
                let f = &mut fill[(k * n.y + j) as usize];
                order[*f as usize] = t as u32;
                *f += 1;
            }
        }
    }
    (start, order)
}

/// Where the line {(s, y, z)} crosses triangle abc, and the sign of the triangle's normal
/// x-component (+1 leaving the solid along +x, for outward winding).
fn ray_x_crossing(a: DVec3, b: DVec3, c: DVec3, y: f64, z: f64) -> Option<(f64, i32)> {
    // Edge functions in the (y, z) plane.
    let e = |p: DVec3, q: DVec3| (q.y - p.y) * (z - p.z) - (q.z - p.z) * (y - p.y);
    let (w0, w1, w2) = (e(b, c), e(c, a), e(a, b));
    let inside = (w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0) || (w0 <= 0.0 && w1 <= 0.0 && w2 <= 0.0);
    let sum = w0 + w1 + w2;
    if !inside || sum == 0.0 {
        return None;
    }
    let x = (w0 * a.x + w1 * b.x + w2 * c.x) / sum;
    let nx = (b - a).cross(c - a).x;
    Some((x, if nx > 0.0 { -1 } else { 1 }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An axis-aligned cube as 12 outward triangles.
    fn cube(lo: f32, hi: f32) -> Mesh {
        let v = |i: u32| {
            [
                if i & 1 == 0 { lo } else { hi },
                if i & 2 == 0 { lo } else { hi },
                if i & 4 == 0 { lo } else { hi },
            ]
        };
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let mut triangles = Vec::new();
        for q in quads {
            triangles.push([q[0], q[1], q[2]]);
            triangles.push([q[0], q[2], q[3]]);
        }
        Mesh {
            vertices: (0..8).map(v).collect(),
            normals: vec![],
            triangles,
        }
    }

    #[test]
    fn cube_surface_is_outward_and_samples_like_a_box() {
        let s = cube(0.0, 1.0);
        assert!((s.signed_volume() - 1.0).abs() < 1e-12);
        let pts = sample_inside(&s, 0.1);
        let boxed = sample(
            &Body::Box {
                min: [0.0; 3],
                max: [1.0; 3],
                velocity: [0.0; 3],
            },
            0.1,
            None,
        );
        assert_eq!(pts.len(), 1000);
        assert_eq!(pts.len(), boxed.len());
    }

    /// The rows' triangles found from their boxes give the same points as a scan of
    /// every triangle in every row: on a lumpy closed sphere (slivers at its poles), and
    /// on a soup of small triangles crossing the rows at random (not closed: the
    /// winding numbers are whatever the crossings sum to, the same either way).
    #[test]
    fn rows_of_triangles_match_every_triangle() {
        let (m, l) = (24u32, 48u32);
        let mut v = vec![DVec3::new(0.0, 0.0, -1.0), DVec3::new(0.0, 0.0, 1.0)];
        for i in 1..m {
            for j in 0..l {
                let (th, ph) = (
                    std::f64::consts::PI * f64::from(i) / f64::from(m),
                    std::f64::consts::TAU * f64::from(j) / f64::from(l),
                );
                let r = 1.0 + 0.15 * (3.0 * ph).sin() * (2.0 * th).cos();
                v.push(r * DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), -th.cos()));
            }
        }
        let at = |i: u32, j: u32| 2 + (i - 1) * l + j % l;
        let mut t = Vec::new();
        for j in 0..l {
            t.push([0, at(1, j + 1), at(1, j)]);
            t.push([1, at(m - 1, j), at(m - 1, j + 1)]);
            for i in 1..m - 1 {
                t.push([at(i, j), at(i, j + 1), at(i + 1, j + 1)]);
                t.push([at(i, j), at(i + 1, j + 1), at(i + 1, j)]);
            }
        }
        let lumpy: Vec<DVec3> = v
            .iter()
            .map(|p| *p * 1.7 + DVec3::new(0.3, -2.1, 5.0))
            .collect();
        let inside = points_inside(&lumpy, &t, 0.09);
        assert!(inside.len() > 20_000, "{}", inside.len());
        assert_eq!(inside, points_inside_by(&lumpy, &t, 0.09, true));
        let (v, t, _) = crate::sampling::soup(0x9e37_79b9_7f4a_7c15, 400);
        for dx in [0.05, 0.1, 0.37] {
            let soup = points_inside(&v, &t, dx);
            assert!(!soup.is_empty());
            assert_eq!(soup, points_inside_by(&v, &t, dx, true), "{dx}");
        }
    }

    #[test]
    fn a_box_gets_no_extra_layer_from_rounding() {
        // 0.15 / 0.05 rounds to 3.0000000000000004: still three layers, all inside.
        let pts = sample(
            &Body::Box {
                min: [0.0, -0.15, 0.0],
                max: [0.1, 0.0, 0.1],
                velocity: [0.0; 3],
            },
            0.05,
            None,
        );
        assert_eq!(pts.len(), 2 * 3 * 2);
        assert!(pts.iter().all(|p| p.y < 0.0 && p.y > -0.15));
    }

    #[test]
    fn sphere_sample_fills_its_volume() {
        let body = Body::Sphere {
            center: [0.0, 2.0, 0.0],
            radius: 1.0,
            velocity: [0.0; 3],
        };
        let dx = 0.05;
        let pts = sample(&body, dx, None);
        let expected = body.volume(None) / dx.powi(3);
        assert!(
            (pts.len() as f64 - expected).abs() < 0.01 * expected,
            "{} vs {expected}",
            pts.len()
        );
        assert!(pts
            .iter()
            .all(|p| (*p - DVec3::new(0.0, 2.0, 0.0)).length() <= 1.0));
    }
}
