//! Volume-keeping smoothing of a welded triangle mesh, after marching cubes.
//!
//! Two filters, each followed by the same per-component volume correction:
//!
//! * **Laplacian** (the default, [`SmoothingKind::Laplacian`]): `x += lambda L(x)` per
//!   iteration with lambda = 0.5 and uniform (umbrella) weights,
//!   `L(x)_i = mean_{j ~ i} x_j - x_i` over the vertices j sharing an edge with i. It damps
//!   every wavelength, so it also flattens the long lumps a particle lattice leaves (several
//!   particle spacings long), and it shrinks convex parts, which the correction puts back.
//! * **Taubin** lambda|mu (Taubin 1995, "A signal processing approach to fair surface
//!   design"): two steps per iteration, lambda = 0.5 then mu = -0.53 (pass-band
//!   `1/lambda + 1/mu = 0.11`). It keeps wavelengths longer than about ten edges and does not
//!   shrink, but for that reason leaves the lattice lumps (measured on the sphere drop's
//!   frame 0: radial std 0.86% -> 0.83% after 50 iterations, against 0.49% after 20
//!   Laplacian ones).
//!
//! **Volume correction.** Each connected component's vertices then move along their normals
//! by `(V_before - V_after) / A` (A its area after smoothing), which restores the volume the
//! component enclosed before smoothing to first order (to 1e-4 relative in the tests). The
//! offset is computed up to five times (it is first order; it stops once every component is within 1e-6) and each round is capped at 30% of the
//! radius of the sphere of the component's volume, so a degenerate component is not blown up.
//!
//! **Boundaries and features.** The meshes are closed (marching cubes of a field), so there
//! are no boundary vertices to pin. Features get no special treatment: a sharp edge or a thin
//! part (the bunny's ears) is rounded by about one cell per few Laplacian iterations, which is
//! why the default keeps the count at 10 (measured on the bunny: Hausdorff distance to the
//! input 0.070 m unsmoothed, 0.103 m after 10 iterations, 0.117 m after 20). Vertex normals
//! are recomputed from the smoothed faces (area-weighted). Connectivity, and so closedness,
//! manifoldness and welding, is untouched; the winding stays outward as long as no triangle
//! flips, which the property tests check for every kernel and smoothing.

use crate::Mesh;
use rayon::prelude::*;

use serde::{Deserialize, Serialize};

/// The step factor lambda of both filters (the shrinking step).
pub const LAMBDA: f32 = 0.5;
/// Taubin's mu (the inflating step), with `1/lambda + 1/mu = 0.113`.
pub const MU: f32 = -0.53;

/// Which filter the mesh smoothing (`mesh.smoothing`) applies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SmoothingKind {
    /// Plain Laplacian steps of lambda, then the volume correction.
    Laplacian,
    /// Taubin's lambda|mu pairs, then the volume correction.
    Taubin,
}

/// Vertex adjacency in compressed rows: neighbours of `i` are `adj[start[i]..start[i+1]]`.
struct Adjacency {
    start: Vec<u32>,
    adj: Vec<u32>,
}

/// Each vertex's neighbours in increasing order: the two other corners of each triangle
/// it is in, counted into rows and then sorted and deduplicated per row (a few entries
/// each), so no global sort of the directed edges (before: a parallel sort of 6 per
/// triangle, the same rows in the same order).
fn adjacency(mesh: &Mesh) -> Adjacency {
    let n = mesh.vertices.len();
    let mut fill = vec![0u32; n + 1];
    for t in &mesh.triangles {
        for &v in t {
            fill[v as usize + 1] += 2;
        }
    }
    for i in 0..n {
        fill[i + 1] += fill[i];
    }
    let mut raw = vec![0u32; fill[n] as usize];
    for t in &mesh.triangles {
        for k in 0..3 {
            let u = t[k] as usize;
            let f = fill[u] as usize;
            raw[f] = t[(k + 1) % 3];
            raw[f + 1] = t[(k + 2) % 3];
            fill[u] += 2;
        }
    }
    // `fill[i]` is now the end of row i (the start of row i + 1 before filling).
    let mut start = vec![0u32; n + 1];
    let mut adj = Vec::with_capacity(raw.len() / 2);
    let mut begin = 0usize;
    for i in 0..n {
        let row = &mut raw[begin..fill[i] as usize];
        begin = fill[i] as usize;
        row.sort_unstable();
        let mut last = None;
        for &v in row.iter() {
            if last != Some(v) {
                adj.push(v);
                last = Some(v);
            }
        }
        start[i + 1] = adj.len() as u32;
    }
    Adjacency { start, adj }
}

fn laplacian_step(pos: &[[f32; 3]], out: &mut [[f32; 3]], a: &Adjacency, factor: f32) {
    out.par_iter_mut().enumerate().for_each(|(i, o)| {
        let (s, e) = (a.start[i] as usize, a.start[i + 1] as usize);
        let x = pos[i];
        if s == e {
            *o = x;
            return;
        }
        let mut m = [0.0f32; 3];
        for &j in &a.adj[s..e] {
            let p = pos[j as usize];
            for k in 0..3 {
                m[k] += p[k];
            }
        }
        let inv = 1.0 / (e - s) as f32;
        *o = [0, 1, 2].map(|k| x[k] + factor * (m[k] * inv - x[k]));
    });
}

/// Connected component of each vertex (through triangles), and the number of components.
fn components(mesh: &Mesh) -> (Vec<u32>, usize) {
    let n = mesh.vertices.len();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn root(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            parent[x as usize] = parent[parent[x as usize] as usize];
            x = parent[x as usize];
        }
        x
    }
    for t in &mesh.triangles {
        for k in 0..2 {
            let (a, b) = (root(&mut parent, t[k]), root(&mut parent, t[k + 1]));
            if a != b {
                parent[a.max(b) as usize] = a.min(b);
            }
        }
    }
    let mut label = vec![u32::MAX; n];
    let mut count = 0usize;
    for v in 0..n as u32 {
        let r = root(&mut parent, v) as usize;
        if label[r] == u32::MAX {
            label[r] = count as u32;
            count += 1;
        }
        label[v as usize] = label[r];
    }
    (label, count)
}

/// Per component: enclosed volume and area (f64), each relative to the component's first
/// vertex met.
fn volumes_and_areas(mesh: &Mesh, label: &[u32], count: usize) -> (Vec<f64>, Vec<f64>) {
    let mut origin: Vec<Option<[f64; 3]>> = vec![None; count];
    let (mut vol, mut area) = (vec![0.0f64; count], vec![0.0f64; count]);
    for t in &mesh.triangles {
        let c = label[t[0] as usize] as usize;
        let o = *origin[c].get_or_insert(mesh.vertices[t[0] as usize].map(f64::from));
        let [a, b, d] = t.map(|i| {
            let v = mesh.vertices[i as usize];
            [0, 1, 2].map(|k| v[k] as f64 - o[k])
        });
        let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let ad = [d[0] - a[0], d[1] - a[1], d[2] - a[2]];
        let n = [
            ab[1] * ad[2] - ab[2] * ad[1],
            ab[2] * ad[0] - ab[0] * ad[2],
            ab[0] * ad[1] - ab[1] * ad[0],
        ];
        area[c] += 0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        vol[c] += (a[0] * (b[1] * d[2] - b[2] * d[1])
            + a[1] * (b[2] * d[0] - b[0] * d[2])
            + a[2] * (b[0] * d[1] - b[1] * d[0]))
            / 6.0;
    }
    (vol, area)
}

/// Unit area-weighted vertex normals from the faces.
pub fn vertex_normals(mesh: &Mesh) -> Vec<[f32; 3]> {
    let mut acc = vec![[0.0f64; 3]; mesh.vertices.len()];
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.vertices[i as usize].map(f64::from));
        let (u, v) = (
            [b[0] - a[0], b[1] - a[1], b[2] - a[2]],
            [c[0] - a[0], c[1] - a[1], c[2] - a[2]],
        );
        // |u x v| = twice the area: the cross product itself is the area weight.
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        for &i in t {
            for k in 0..3 {
                acc[i as usize][k] += n[k];
            }
        }
    }
    acc.into_iter()
        .map(|n| {
            let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            if l > 0.0 {
                n.map(|v| (v / l) as f32)
            } else {
                [0.0; 3]
            }
        })
        .collect()
}

/// Smooths `mesh` in place by `iterations` steps of the filter `kind`, then restores each
/// component's enclosed volume and recomputes the vertex normals. Zero iterations leave the
/// mesh unchanged. The result does not depend on the thread count.
pub fn smooth(mesh: &mut Mesh, iterations: u32, kind: SmoothingKind) {
    match kind {
        SmoothingKind::Laplacian => smooth_with(mesh, iterations, LAMBDA, 0.0),
        SmoothingKind::Taubin => smooth_with(mesh, iterations, LAMBDA, MU),
    }
}

/// The filters' common loop: per iteration `x += lambda L(x)`, then, when `mu != 0`,
/// `x += mu L(x)`; then the volume correction.
pub fn smooth_with(mesh: &mut Mesh, iterations: u32, lambda: f32, mu: f32) {
    if iterations == 0 || mesh.triangles.is_empty() {
        return;
    }
    let (label, count) = components(mesh);
    let (v0, _) = volumes_and_areas(mesh, &label, count);
    let a = adjacency(mesh);
    let mut tmp = mesh.vertices.clone();
    for _ in 0..iterations {
        laplacian_step(&mesh.vertices, &mut tmp, &a, lambda);
        if mu != 0.0 {
            laplacian_step(&tmp, &mut mesh.vertices, &a, mu);
        } else {
            std::mem::swap(&mut tmp, &mut mesh.vertices);
        }
    }
    // The correction is first order in the offset: five rounds bring a component back to
    // 1e-4 or better (a 128-triangle droplet that 20 Laplacian steps shrank by 77%: 2e-5).
    for _ in 0..5 {
        let (v1, a1) = volumes_and_areas(mesh, &label, count);
        if (0..count).all(|c| (v1[c] - v0[c]).abs() <= 1e-6 * v0[c].abs()) {
            break;
        }
        let normals = vertex_normals(mesh);
        let offset: Vec<f32> = (0..count)
            .map(|c| {
                // A component that smoothing collapsed would need an offset larger than
                // itself along meaningless normals: cap each round at 30% of the radius of
                // the sphere of the component's volume before smoothing.
                if a1[c] > 0.0 && v0[c] > 0.0 {
                    let cap = 0.3 * (3.0 * v0[c] / (4.0 * std::f64::consts::PI)).cbrt();
                    ((v0[c] - v1[c]) / a1[c]).clamp(-cap, cap) as f32
                } else {
                    0.0
                }
            })
            .collect();
        mesh.vertices
            .par_iter_mut()
            .zip(&normals)
            .zip(&label)
            .for_each(|((v, n), &c)| {
                let d = offset[c as usize];
                for k in 0..3 {
                    v[k] += d * n[k];
                }
            });
    }
    mesh.normals = vertex_normals(mesh);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A UV-free icosphere-like test surface: the octahedron subdivided `n` times, projected
    /// onto the sphere of radius `r`, with every vertex pushed radially by `bump(v)`.
    fn sphere(n: u32, r: f32, mut bump: impl FnMut([f32; 3]) -> f32) -> Mesh {
        let mut v: Vec<[f32; 3]> = vec![
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
        ];
        let mut t: Vec<[u32; 3]> = vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        for _ in 0..n {
            let mut mid = std::collections::HashMap::new();
            let mut next = Vec::new();
            for tri in &t {
                let m = [0, 1, 2].map(|k| {
                    let (a, b) = (tri[k].min(tri[(k + 1) % 3]), tri[k].max(tri[(k + 1) % 3]));
                    *mid.entry((a, b)).or_insert_with(|| {
                        let (p, q) = (v[a as usize], v[b as usize]);
                        v.push([0, 1, 2].map(|i| 0.5 * (p[i] + q[i])));
                        (v.len() - 1) as u32
                    })
                });
                next.push([tri[0], m[0], m[2]]);
                next.push([m[0], tri[1], m[1]]);
                next.push([m[2], m[1], tri[2]]);
                next.push(m);
            }
            t = next;
        }
        for p in v.iter_mut() {
            let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            let u = p.map(|c| c / l);
            let s = r + bump(u);
            *p = u.map(|c| c * s);
        }
        Mesh {
            vertices: v,
            normals: vec![],
            triangles: t,
        }
    }

    fn radial_std(m: &Mesh) -> f64 {
        let r: Vec<f64> = m
            .vertices
            .iter()
            .map(|v| ((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) as f64).sqrt())
            .collect();
        let mean = r.iter().sum::<f64>() / r.len() as f64;
        (r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / r.len() as f64).sqrt()
    }

    #[test]
    fn ripples_go_volume_stays_topology_unchanged() {
        for kind in [SmoothingKind::Laplacian, SmoothingKind::Taubin] {
            // A ripple of wavelength ~2 edges on a unit sphere of ~32k triangles.
            let mut s = 7u64;
            let mut m = sphere(6, 1.0, |_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
                0.01 * ((s >> 40) as f32 / (1u64 << 24) as f32 - 0.5)
            });
            let before = (m.topology(), m.signed_volume(), radial_std(&m));
            smooth(&mut m, 10, kind);
            let after = (m.topology(), m.signed_volume(), radial_std(&m));
            eprintln!(
                "{kind:?}: radial std {} -> {}, volume {} -> {}",
                before.2, after.2, before.1, after.1
            );
            assert_eq!(before.0, after.0);
            assert!(after.0.is_closed_manifold());
            // Analytic reference: the unbumped sphere's radius is 1; the noise was uniform in
            // +-0.005 (std 0.0029). Measured after 10 iterations: Laplacian 8.5e-4 (the
            // octahedron's six valence-4 vertices shrink differently from the rest), Taubin
            // 1.09e-3.
            let bound = match kind {
                SmoothingKind::Laplacian => 0.0013,
                SmoothingKind::Taubin => 0.0016,
            };
            assert!(before.2 > 0.0025, "{}", before.2);
            assert!(
                after.2 < bound,
                "{kind:?}: radial std after smoothing {}",
                after.2
            );
            assert!(
                ((after.1 - before.1) / before.1).abs() < 1e-5,
                "{} -> {}",
                before.1,
                after.1
            );
            // Normals are unit and outward.
            for (v, n) in m.vertices.iter().zip(&m.normals) {
                let d = v[0] * n[0] + v[1] * n[1] + v[2] * n[2];
                assert!(d > 0.99, "{kind:?}: {v:?} {n:?}");
            }
        }
    }

    #[test]
    fn each_component_keeps_its_own_volume() {
        let mut a = sphere(4, 1.0, |_| 0.0);
        let b = sphere(2, 0.2, |_| 0.0);
        let off = a.vertices.len() as u32;
        a.vertices
            .extend(b.vertices.iter().map(|v| [v[0] + 3.0, v[1], v[2]]));
        a.triangles
            .extend(b.triangles.iter().map(|t| t.map(|i| i + off)));
        let (label, count) = components(&a);
        assert_eq!(count, 2);
        let (v0, _) = volumes_and_areas(&a, &label, count);
        smooth(&mut a, 20, SmoothingKind::Laplacian);
        let (v1, _) = volumes_and_areas(&a, &label, count);
        eprintln!("{v0:?} -> {v1:?}");
        for c in 0..2 {
            assert!(
                ((v1[c] - v0[c]) / v0[c]).abs() < 1e-4,
                "{c}: {} -> {}",
                v0[c],
                v1[c]
            );
        }
    }

    #[test]
    fn zero_iterations_leave_the_mesh_alone() {
        let mut m = sphere(2, 1.0, |_| 0.0);
        let before = m.clone();
        smooth(&mut m, 0, SmoothingKind::Laplacian);
        assert_eq!(m, before);
    }
}
