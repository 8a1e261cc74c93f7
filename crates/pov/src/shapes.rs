//! Simple closed meshes (sim coordinates, counter-clockwise outward), for tests, examples
//! and benchmarks.

/// ooze's one triangle-mesh type (`ooze_sim::Mesh`, also `ooze_mesh::Mesh`): this path is
/// a re-export, not a copy. [`crate::MeshRef::from`] borrows it for the emitter.
pub(crate) use ooze_sim::Mesh;

/// A UV sphere with `lat >= 2` bands and `lon >= 3` segments: `2 + lon (lat - 1)` vertices
/// and `2 lon (lat - 1)` triangles (`lat = 501, lon = 1000` gives exactly 1,000,000).
pub fn uv_sphere(centre: [f32; 3], radius: f32, lat: u32, lon: u32) -> Mesh {
    assert!(lat >= 2 && lon >= 3);
    let mut m = Mesh::default();
    let mut push = |n: [f64; 3]| {
        let n32 = [n[0] as f32, n[1] as f32, n[2] as f32];
        m.vertices.push([
            centre[0] + radius * n32[0],
            centre[1] + radius * n32[1],
            centre[2] + radius * n32[2],
        ]);
        m.normals.push(n32);
    };
    push([0.0, 1.0, 0.0]);
    for i in 1..lat {
        let theta = std::f64::consts::PI * i as f64 / lat as f64;
        for j in 0..lon {
            let phi = 2.0 * std::f64::consts::PI * j as f64 / lon as f64;
            push([
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            ]);
        }
    }
    push([0.0, -1.0, 0.0]);
    let bottom = 1 + lon * (lat - 1);
    let ring = |i: u32, j: u32| 1 + (i - 1) * lon + (j % lon);
    for j in 0..lon {
        m.triangles.push([0, ring(1, j), ring(1, j + 1)]);
        m.triangles
            .push([bottom, ring(lat - 1, j + 1), ring(lat - 1, j)]);
    }
    for i in 1..lat - 1 {
        for j in 0..lon {
            let (a, b, c, d) = (
                ring(i, j),
                ring(i, j + 1),
                ring(i + 1, j),
                ring(i + 1, j + 1),
            );
            m.triangles.push([a, c, b]);
            m.triangles.push([b, c, d]);
        }
    }
    orient_outward(&mut m, centre);
    m
}

/// Flips every triangle whose normal points towards `centre` (star-shaped meshes only).
fn orient_outward(m: &mut Mesh, centre: [f32; 3]) {
    for t in &mut m.triangles {
        let [a, b, c] = t.map(|i| m.vertices[i as usize].map(f64::from));
        let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let n = [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ];
        let g = [
            (a[0] + b[0] + c[0]) / 3.0,
            (a[1] + b[1] + c[1]) / 3.0,
            (a[2] + b[2] + c[2]) / 3.0,
        ];
        let out = [
            g[0] - centre[0] as f64,
            g[1] - centre[1] as f64,
            g[2] - centre[2] as f64,
        ];
        if n[0] * out[0] + n[1] * out[1] + n[2] * out[2] < 0.0 {
            t.swap(1, 2);
        }
    }
}

/// An axis-aligned box from `min` to `max`: 8 vertices, 12 triangles, normals along the
/// diagonals (good enough for a marker).
pub fn cuboid(min: [f32; 3], max: [f32; 3]) -> Mesh {
    let mut m = Mesh::default();
    let c = [
        (min[0] + max[0]) / 2.0,
        (min[1] + max[1]) / 2.0,
        (min[2] + max[2]) / 2.0,
    ];
    for i in 0..8 {
        let p = [
            if i & 1 == 0 { min[0] } else { max[0] },
            if i & 2 == 0 { min[1] } else { max[1] },
            if i & 4 == 0 { min[2] } else { max[2] },
        ];
        m.vertices.push(p);
        let d = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
        let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        m.normals.push([d[0] / l, d[1] / l, d[2] / l]);
    }
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    for q in quads {
        m.triangles.push([q[0], q[1], q[2]]);
        m.triangles.push([q[0], q[2], q[3]]);
    }
    orient_outward(&mut m, c);
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uv_sphere_counts_and_closedness() {
        let m = uv_sphere([0.0; 3], 1.0, 201, 250);
        assert_eq!(m.triangles.len(), 100_000);
        assert_eq!(m.vertices.len(), 2 + 250 * 200);
        // Closed: every directed edge appears once, and its reverse once.
        let mut edges = std::collections::HashSet::new();
        for t in &m.triangles {
            for k in 0..3 {
                assert!(edges.insert((t[k], t[(k + 1) % 3])));
            }
        }
        for &(a, b) in &edges {
            assert!(edges.contains(&(b, a)));
        }
    }
}
