//! Parallel marching cubes on a [`SparseField`], with welded vertices.
//!
//! A point is inside when its value is above the iso level (strictly), so every grid point is
//! on exactly one side and neighbouring cells agree on every shared face: with the classic
//! table this gives closed meshes (checked for all 256 cases by the tests).
//!
//! One vertex per grid edge that crosses the level, owned by the block holding the edge's
//! lower end; blocks are processed in parallel in two passes (vertices, then triangles that
//! look up their vertices in the owning block), in a fixed block order, so the mesh does not
//! depend on the thread count. Normals are the normalised negative field gradient (central
//! differences at the edge's two ends, interpolated like the position), which points outward
//! because c falls off outside.

use crate::field::{local, SparseField, BLOCK};
use crate::table::{CORNERS, EDGES, TRIANGLES};
use crate::Mesh;
use rayon::prelude::*;

const B: i64 = BLOCK as i64;
/// Padded block edge: local coordinates -1..=BLOCK+1.
const P: usize = BLOCK + 3;
/// Keeps interpolated vertices off the grid points, so no triangle collapses to a line.
const T_MIN: f32 = 1e-3;

#[inline]
fn pidx(x: i64, y: i64, z: i64) -> usize {
    (x + 1) as usize + P * ((y + 1) as usize + P * (z + 1) as usize)
}

/// The block's values with a one-point frame below and two above, from its 26 neighbours.
fn padded(field: &SparseField, coord: [i64; 3], pad: &mut [f32]) {
    pad.fill(0.0);
    for ox in -1..=1i64 {
        for oy in -1..=1i64 {
            for oz in -1..=1i64 {
                let Some(nb) = field.block([coord[0] + ox, coord[1] + oy, coord[2] + oz]) else {
                    continue;
                };
                // The range of local coordinates (of the centre block) this neighbour covers.
                let span = |o: i64| match o {
                    -1 => (-1, -1),
                    0 => (0, B - 1),
                    _ => (B, B + 1),
                };
                let (sx, sy, sz) = (span(ox), span(oy), span(oz));
                for z in sz.0..=sz.1 {
                    for y in sy.0..=sy.1 {
                        for x in sx.0..=sx.1 {
                            let l = local(
                                (x - ox * B) as usize,
                                (y - oy * B) as usize,
                                (z - oz * B) as usize,
                            );
                            pad[pidx(x, y, z)] = nb.get(l);
                        }
                    }
                }
            }
        }
    }
}

/// Vertices owned by one block, sorted by `key = local point index * 3 + axis`.
#[derive(Default)]
struct Owned {
    keys: Vec<u32>,
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
}

impl Owned {
    fn find(&self, key: u32) -> Option<u32> {
        self.keys.binary_search(&key).ok().map(|i| i as u32)
    }
}

/// Triangulates the level set `c = iso` of `field`.
pub fn extract(field: &SparseField, iso: f32) -> Mesh {
    let candidates = crossing_blocks(field, iso);
    let mut slot = vec![u32::MAX; field.blocks.len()];
    for (ci, &bi) in candidates.iter().enumerate() {
        slot[bi] = ci as u32;
    }
    // Pass 1: vertices on the crossing edges each block owns.
    let owned: Vec<Owned> = candidates
        .par_iter()
        .map_init(
            || vec![0.0f32; P * P * P],
            |pad, &bi| block_vertices(field, field.blocks[bi].coord, iso, pad),
        )
        .collect();
    let mut offsets = Vec::with_capacity(owned.len() + 1);
    let mut total = 0u32;
    for o in &owned {
        offsets.push(total);
        total += o.keys.len() as u32;
    }
    let welded = Welded {
        field,
        slot: &slot,
        owned: &owned,
        offsets: &offsets,
    };
    // Pass 2: triangles of the cells whose lowest corner is in each block.
    let triangles: Vec<Vec<[u32; 3]>> = candidates
        .par_iter()
        .map_init(
            || vec![0.0f32; P * P * P],
            |pad, &bi| welded.block_triangles(field.blocks[bi].coord, iso, pad),
        )
        .collect();

    let mut mesh = Mesh::default();
    mesh.vertices.reserve(total as usize);
    mesh.normals.reserve(total as usize);
    for o in owned {
        mesh.vertices.extend(o.positions);
        mesh.normals.extend(o.normals);
    }
    mesh.triangles = triangles.concat();
    mesh
}

/// The blocks whose cells (lowest corner in the block) can cross the level: their own range
/// together with that of the seven blocks above (absent blocks hold zeros) straddles `iso`.
fn crossing_blocks(field: &SparseField, iso: f32) -> Vec<usize> {
    (0..field.blocks.len())
        .into_par_iter()
        .filter(|&bi| {
            let c = field.blocks[bi].coord;
            let (mut lo, mut hi) = (field.blocks[bi].min, field.blocks[bi].max);
            for o in 1..8 {
                let n = [c[0] + (o & 1), c[1] + ((o >> 1) & 1), c[2] + ((o >> 2) & 1)];
                match field.block(n) {
                    Some(b) => {
                        lo = lo.min(b.min);
                        hi = hi.max(b.max);
                    }
                    None => lo = lo.min(0.0),
                }
            }
            lo <= iso && hi > iso
        })
        .collect()
}

/// The vertices on the crossing edges whose lower end lies in block `coord`, with their
/// normals (see the module text); `pad` is scratch of `P^3` values.
fn block_vertices(field: &SparseField, coord: [i64; 3], iso: f32, pad: &mut [f32]) -> Owned {
    padded(field, coord, pad);
    let cell = field.cell;
    let mut out = Owned::default();
    let grad = |pad: &[f32], x: i64, y: i64, z: i64| -> [f32; 3] {
        [
            pad[pidx(x + 1, y, z)] - pad[pidx(x - 1, y, z)],
            pad[pidx(x, y + 1, z)] - pad[pidx(x, y - 1, z)],
            pad[pidx(x, y, z + 1)] - pad[pidx(x, y, z - 1)],
        ]
    };
    // x, y, z order: keys come out sorted (z is fastest in `local`).
    for x in 0..B {
        for y in 0..B {
            for z in 0..B {
                let v0 = pad[pidx(x, y, z)];
                for a in 0..3 {
                    let q = [
                        x + (a == 0) as i64,
                        y + (a == 1) as i64,
                        z + (a == 2) as i64,
                    ];
                    let v1 = pad[pidx(q[0], q[1], q[2])];
                    if (v0 > iso) == (v1 > iso) {
                        continue;
                    }
                    let t = ((iso - v0) / (v1 - v0)).clamp(T_MIN, 1.0 - T_MIN);
                    let mut p = [
                        (coord[0] * B + x) as f32,
                        (coord[1] * B + y) as f32,
                        (coord[2] * B + z) as f32,
                    ];
                    p[a] += t;
                    let (g0, g1) = (grad(pad, x, y, z), grad(pad, q[0], q[1], q[2]));
                    let g = [0, 1, 2].map(|k| -(g0[k] + t * (g1[k] - g0[k])));
                    let len = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
                    let n = if len > 0.0 && len.is_finite() {
                        g.map(|v| v / len)
                    } else {
                        let mut n = [0.0; 3];
                        n[a] = if v0 > iso { 1.0 } else { -1.0 };
                        n
                    };
                    out.keys
                        .push(local(x as usize, y as usize, z as usize) as u32 * 3 + a as u32);
                    out.positions.push(p.map(|v| v * cell));
                    out.normals.push(n);
                }
            }
        }
    }
    out
}

/// The vertices of pass 1, as pass 2 finds them: block index -> candidate slot, each
/// candidate's owned vertices and the offset of its first vertex in the mesh.
struct Welded<'a> {
    field: &'a SparseField,
    slot: &'a [u32],
    owned: &'a [Owned],
    offsets: &'a [u32],
}

impl Welded<'_> {
    /// The triangles of the cells whose lowest corner lies in block `coord`, wound
    /// outwards; `pad` is scratch of `P^3` values.
    fn block_triangles(&self, coord: [i64; 3], iso: f32, pad: &mut [f32]) -> Vec<[u32; 3]> {
        padded(self.field, coord, pad);
        // Slot of the block at offset (ox, oy, oz) in {0, 1}^3.
        let nb_slot: [u32; 8] = std::array::from_fn(|o| {
            let n = [
                coord[0] + (o & 1) as i64,
                coord[1] + ((o >> 1) & 1) as i64,
                coord[2] + ((o >> 2) & 1) as i64,
            ];
            self.field
                .index
                .get(&crate::field::pack(n))
                .map_or(u32::MAX, |&i| self.slot[i as usize])
        });
        let vertex = |p: [i64; 3], axis: usize| -> u32 {
            let o =
                (p[0] >= B) as usize | ((p[1] >= B) as usize) << 1 | ((p[2] >= B) as usize) << 2;
            let l = [0, 1, 2].map(|k| (p[k] - if p[k] >= B { B } else { 0 }) as usize);
            let s = nb_slot[o];
            let key = local(l[0], l[1], l[2]) as u32 * 3 + axis as u32;
            let found = (s != u32::MAX)
                .then(|| self.owned[s as usize].find(key))
                .flatten();
            self.offsets[s as usize]
                + found.expect("marching cubes: a crossing edge has no vertex (invariant broken)")
        };
        let mut tris = Vec::new();
        for z in 0..B {
            for y in 0..B {
                for x in 0..B {
                    let mut case = 0usize;
                    for (v, c) in CORNERS.iter().enumerate() {
                        if pad[pidx(x + c[0] as i64, y + c[1] as i64, z + c[2] as i64)] > iso {
                            case |= 1 << v;
                        }
                    }
                    if case == 0 || case == 255 {
                        continue;
                    }
                    for t in TRIANGLES[case].chunks_exact(3).take_while(|t| t[0] >= 0) {
                        let id = |e: i8| {
                            let (o, axis) = EDGES[e as usize];
                            vertex([x + o[0] as i64, y + o[1] as i64, z + o[2] as i64], axis)
                        };
                        // The table winds clockwise seen from outside: reverse.
                        tris.push([id(t[2]), id(t[1]), id(t[0])]);
                    }
                }
            }
        }
        tris
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::{pack, Block};
    use std::collections::HashMap;

    /// A field from explicit point values (others 0).
    fn field_from(points: &[([i64; 3], f32)]) -> SparseField {
        let mut blocks: HashMap<u64, Block> = HashMap::new();
        for &(p, v) in points {
            let b = p.map(|c| c.div_euclid(B));
            let block = blocks.entry(pack(b)).or_insert_with(|| Block {
                coord: b,
                values: vec![0.0; BLOCK * BLOCK * BLOCK].into_boxed_slice(),
                min: 0.0,
                max: 0.0,
            });
            let l = [0, 1, 2].map(|k| (p[k] - b[k] * B) as usize);
            block.values[local(l[0], l[1], l[2])] = v;
        }
        // Stored blocks must include the one-cell margin below every non-zero point.
        for &(p, _) in points {
            for o in 0..8i64 {
                let q = [p[0] - (o & 1), p[1] - ((o >> 1) & 1), p[2] - ((o >> 2) & 1)];
                let b = q.map(|c| c.div_euclid(B));
                blocks.entry(pack(b)).or_insert_with(|| Block {
                    coord: b,
                    values: vec![0.0; BLOCK * BLOCK * BLOCK].into_boxed_slice(),
                    min: 0.0,
                    max: 0.0,
                });
            }
        }
        let mut list: Vec<(u64, Block)> = blocks.into_iter().collect();
        list.sort_by_key(|(k, _)| *k);
        let blocks: Vec<Block> = list
            .into_iter()
            .map(|(_, mut b)| {
                b.min = b.values.iter().cloned().fold(f32::INFINITY, f32::min);
                b.max = b.values.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
                b
            })
            .collect();
        let index = blocks
            .iter()
            .enumerate()
            .map(|(i, b)| (pack(b.coord), i as u32))
            .collect();
        SparseField {
            cell: 1.0,
            blocks,
            index,
        }
    }

    #[test]
    fn every_table_case_alone_gives_a_closed_surface() {
        // Each of the 256 corner configurations on one cube; all other points outside. The
        // cube straddles a block corner so that welding across blocks is exercised too.
        for case in 0..256usize {
            let base = [B - 1, B - 1, -1];
            let points: Vec<([i64; 3], f32)> = CORNERS
                .iter()
                .enumerate()
                .filter(|(v, _)| case & (1 << v) != 0)
                .map(|(v, c)| {
                    (
                        [
                            base[0] + c[0] as i64,
                            base[1] + c[1] as i64,
                            base[2] + c[2] as i64,
                        ],
                        0.3 + 0.05 * v as f32,
                    )
                })
                .collect();
            let mesh = extract(&field_from(&points), 0.2);
            if case == 0 {
                assert!(mesh.triangles.is_empty());
                continue;
            }
            let report = mesh.topology();
            assert!(report.is_closed_manifold(), "case {case}: {report:?}");
            assert_eq!(report.degenerate, 0, "case {case}");
            // Each inside corner is isolated or joined to others: volume enclosed is positive.
            assert!(
                mesh.signed_volume() > 0.0,
                "case {case}: volume {}",
                mesh.signed_volume()
            );
            // One component per face-connected group of inside corners.
            assert!(
                report.components >= 1 && report.components <= 4,
                "case {case}: {report:?}"
            );
        }
    }

    #[test]
    fn single_point_gives_an_octahedron() {
        let mesh = extract(&field_from(&[([3, 4, 5], 1.0)]), 0.5);
        assert_eq!((mesh.vertices.len(), mesh.triangles.len()), (6, 8));
        let report = mesh.topology();
        assert!(report.is_closed_manifold());
        assert_eq!(report.euler, 2);
        // Vertices at t = 0.5 on the six edges: an octahedron of "radius" 0.5, volume 1/6.
        assert!(
            (mesh.signed_volume() - 1.0 / 6.0).abs() < 1e-6,
            "{}",
            mesh.signed_volume()
        );
        for (v, n) in mesh.vertices.iter().zip(&mesh.normals) {
            let d = [v[0] - 3.0, v[1] - 4.0, v[2] - 5.0];
            assert!(
                d[0] * n[0] + d[1] * n[1] + d[2] * n[2] > 0.49,
                "normal {n:?} at {v:?}"
            );
        }
    }
}
