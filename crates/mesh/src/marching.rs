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

use crate::field::{local, Block, SparseField, BLOCK};
use crate::table::{CORNERS, EDGES, TRIANGLES};
use crate::Mesh;
use rayon::prelude::*;

const B: i64 = BLOCK as i64;
/// Keeps interpolated vertices off the grid points, so no triangle collapses to a line.
const T_MIN: f32 = 1e-3;
/// Bits 0..BLOCK of a row mask: the block's own points.
const OWN: u32 = (1 << BLOCK) - 1;

/// A block and its 26 neighbours (`None` where not stored: c = 0), read at local
/// coordinates -1..=BLOCK+1 of the centre block.
struct Neighbourhood<'a> {
    blocks: [Option<&'a Block>; 27],
}

impl<'a> Neighbourhood<'a> {
    fn new(field: &'a SparseField, coord: [i64; 3]) -> Self {
        Neighbourhood {
            blocks: std::array::from_fn(|o| {
                let d = [o as i64 / 9 - 1, (o as i64 / 3) % 3 - 1, o as i64 % 3 - 1];
                field.block([coord[0] + d[0], coord[1] + d[1], coord[2] + d[2]])
            }),
        }
    }

    /// c at local point (x, y, z) of the centre block, each in -1..=BLOCK+1.
    #[inline]
    fn value(&self, x: i64, y: i64, z: i64) -> f32 {
        let o = |v: i64| (v >= 0) as i64 + (v >= B) as i64;
        let (ox, oy, oz) = (o(x), o(y), o(z));
        match self.blocks[(ox * 9 + oy * 3 + oz) as usize] {
            Some(b) => {
                let v = b.get(local(
                    (x - (ox - 1) * B) as usize,
                    (y - (oy - 1) * B) as usize,
                    (z - (oz - 1) * B) as usize,
                ));
                // A NaN point is outside (`v > iso` is false), so it reads as 0; infinities
                // as the largest finite values, so that interpolation stays finite.
                if v.is_nan() {
                    0.0
                } else {
                    v.clamp(-f32::MAX, f32::MAX)
                }
            }
            None => 0.0,
        }
    }

    /// Bit z (0..=BLOCK) set where the point (x, y, z) is inside (c > iso); x and y in
    /// 0..=BLOCK. The first BLOCK bits come from one block row, 16 comparisons that
    /// vectorise, the last from the block above.
    #[inline]
    fn row_mask(&self, x: i64, y: i64, iso: f32) -> u32 {
        let (ox, oy) = ((x >= B) as i64, (y >= B) as i64);
        let (lx, ly) = ((x - ox * B) as usize, (y - oy * B) as usize);
        let column = ((ox + 1) * 9 + (oy + 1) * 3) as usize;
        let inside = |v: f32| (v > iso) as u32;
        let own = match self.blocks[column + 1] {
            Some(b) if !b.is_deep() => {
                let row: &[f32; BLOCK] = b.values[local(lx, ly, 0)..][..BLOCK]
                    .try_into()
                    .expect("a block row is BLOCK long");
                row.iter()
                    .enumerate()
                    .fold(0, |m, (z, &v)| m | inside(v) << z)
            }
            Some(b) => OWN * inside(b.min),
            None => OWN * inside(0.0),
        };
        let top = self.blocks[column + 2].map_or(0.0, |b| b.get(local(lx, ly, 0)));
        own | inside(top) << BLOCK
    }
}

/// What pass 1 finds in one block: the vertices on the crossing edges it owns, sorted by
/// `key = local point index * 3 + axis`, and its cells that cross the level (lowest
/// corner in the block), sorted in the order their triangles are written (z slowest, x
/// fastest), each packed as `((z * BLOCK + y) * BLOCK + x) << 8 | case`.
#[derive(Default)]
struct Owned {
    keys: Vec<u32>,
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    cells: Vec<u32>,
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
    // Pass 1: vertices on the crossing edges each block owns, and its crossing cells.
    let owned: Vec<Owned> = candidates
        .par_iter()
        .map(|&bi| block_surface(field, field.blocks[bi].coord, iso))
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
    // Pass 2: the triangles of each block's crossing cells.
    let triangles: Vec<Vec<[u32; 3]>> = (0..candidates.len())
        .into_par_iter()
        .map(|ci| welded.block_triangles(field.blocks[candidates[ci]].coord, &owned[ci].cells))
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
    let range: Vec<(f32, f32)> = field.blocks.par_iter().map(extremes).collect();
    (0..field.blocks.len())
        .into_par_iter()
        .filter(|&bi| {
            let c = field.blocks[bi].coord;
            let (mut lo, mut hi) = range[bi];
            for o in 1..8 {
                let n = [c[0] + (o & 1), c[1] + ((o >> 1) & 1), c[2] + ((o >> 2) & 1)];
                match field.index.get(&crate::field::pack(n)) {
                    Some(&j) => {
                        lo = lo.min(range[j as usize].0);
                        hi = hi.max(range[j as usize].1);
                    }
                    None => lo = lo.min(0.0),
                }
            }
            lo <= iso && hi > iso
        })
        .collect()
}

/// A block's smallest and largest value as the row masks see them. A block with a NaN
/// (point, or `min` / `max`) spans everything: the masks count a NaN point as outside, which
/// `f32::min` would skip, and then a crossing cell of a neighbour could need a vertex from
/// this block that pass 1 never made (a panic before this test).
fn extremes(b: &Block) -> (f32, f32) {
    let nan =
        b.min.is_nan() || b.max.is_nan() || b.values.iter().fold(false, |any, v| any | v.is_nan());
    if nan {
        (f32::NEG_INFINITY, f32::INFINITY)
    } else {
        (b.min, b.max)
    }
}

/// Pass 1 on block `coord`: which points are inside, as one bit mask per row along z
/// (`masks[x][y]`, points 0..=BLOCK on each axis), from which the crossing edges and cells
/// follow by bit operations; then the vertices on the crossing edges the block owns, with
/// their normals (see the module text), and the crossing cells with their cases.
fn block_surface(field: &SparseField, coord: [i64; 3], iso: f32) -> Owned {
    const N: usize = BLOCK + 1;
    let around = Neighbourhood::new(field, coord);
    let mut masks = [[0u32; N]; N];
    for (x, column) in masks.iter_mut().enumerate() {
        for (y, m) in column.iter_mut().enumerate() {
            *m = around.row_mask(x as i64, y as i64, iso);
        }
    }
    let mut out = Owned::default();
    for x in 0..BLOCK {
        for y in 0..BLOCK {
            let m = masks[x][y];
            // Edges from each point of the row along x, y, z whose ends differ.
            let crossing =
                [m ^ masks[x + 1][y], m ^ masks[x][y + 1], m ^ (m >> 1)].map(|e| e & OWN);
            let mut any = crossing[0] | crossing[1] | crossing[2];
            while any != 0 {
                let z = any.trailing_zeros() as usize;
                any &= any - 1;
                for (a, edges) in crossing.iter().enumerate() {
                    if edges >> z & 1 != 0 {
                        out.add_vertex(&around, coord, [x, y, z], a, iso, field.cell);
                    }
                }
            }
            // Cells whose 8 corners are neither all inside nor all outside.
            let (m1, m2, m3) = (masks[x + 1][y], masks[x][y + 1], masks[x + 1][y + 1]);
            let (all, any) = (m & m1 & m2 & m3, m | m1 | m2 | m3);
            let mut mixed = (any | any >> 1) & !(all & all >> 1) & OWN;
            while mixed != 0 {
                let z = mixed.trailing_zeros() as usize;
                mixed &= mixed - 1;
                let case = CORNERS.iter().enumerate().fold(0u32, |case, (v, c)| {
                    case | (masks[x + c[0]][y + c[1]] >> (z + c[2]) & 1) << v
                });
                out.cells
                    .push((((z * BLOCK + y) * BLOCK + x) as u32) << 8 | case);
            }
        }
    }
    out.cells.sort_unstable();
    out
}

impl Owned {
    /// The vertex on the crossing edge from local point `p` along axis `a`: position by
    /// linear interpolation, normal from the central-difference gradient at both ends.
    #[inline]
    fn add_vertex(
        &mut self,
        around: &Neighbourhood<'_>,
        coord: [i64; 3],
        p: [usize; 3],
        a: usize,
        iso: f32,
        cell: f32,
    ) {
        let [x, y, z] = p.map(|v| v as i64);
        let value = |x, y, z| around.value(x, y, z);
        let grad = |x: i64, y: i64, z: i64| -> [f32; 3] {
            [
                value(x + 1, y, z) - value(x - 1, y, z),
                value(x, y + 1, z) - value(x, y - 1, z),
                value(x, y, z + 1) - value(x, y, z - 1),
            ]
        };
        let q = [
            x + (a == 0) as i64,
            y + (a == 1) as i64,
            z + (a == 2) as i64,
        ];
        let (v0, v1) = (value(x, y, z), value(q[0], q[1], q[2]));
        let t = (iso - v0) / (v1 - v0);
        // Never NaN for the finite values `value` reads; kept finite whatever happens.
        let t = if t.is_nan() {
            0.5
        } else {
            t.clamp(T_MIN, 1.0 - T_MIN)
        };
        let mut pos = [
            (coord[0] * B + x) as f32,
            (coord[1] * B + y) as f32,
            (coord[2] * B + z) as f32,
        ];
        pos[a] += t;
        let (g0, g1) = (grad(x, y, z), grad(q[0], q[1], q[2]));
        let g = [0, 1, 2].map(|k| -(g0[k] + t * (g1[k] - g0[k])));
        let len = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
        let n = if len > 0.0 && len.is_finite() {
            g.map(|v| v / len)
        } else {
            let mut n = [0.0; 3];
            n[a] = if v0 > iso { 1.0 } else { -1.0 };
            n
        };
        self.keys
            .push(local(p[0], p[1], p[2]) as u32 * 3 + a as u32);
        self.positions.push(pos.map(|v| v * cell));
        self.normals.push(n);
    }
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
    /// The triangles of block `coord`'s crossing `cells` (from pass 1), wound outwards.
    fn block_triangles(&self, coord: [i64; 3], cells: &[u32]) -> Vec<[u32; 3]> {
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
        let mut tris = Vec::with_capacity(cells.len() * 2);
        for &packed in cells {
            let case = (packed & 0xff) as usize;
            let i = (packed >> 8) as i64;
            let (x, y, z) = (i % B, (i / B) % B, i / (B * B));
            for t in TRIANGLES[case].chunks_exact(3).take_while(|t| t[0] >= 0) {
                let id = |e: i8| {
                    let (o, axis) = EDGES[e as usize];
                    vertex([x + o[0] as i64, y + o[1] as i64, z + o[2] as i64], axis)
                };
                // The table winds clockwise seen from outside: reverse.
                tris.push([id(t[2]), id(t[1]), id(t[0])]);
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
    fn non_finite_values_neither_panic_nor_open_the_mesh() {
        // A slab x in 8..48 (y, z in 0..32) at 1, with a NaN next to the face of block
        // (1, 0, 0), whose recorded min and max (f32::min skips NaN) say "all inside": the
        // crossing cells of block (0, 0, 0) around the NaN needed that block's vertices,
        // which pass 1 skipped ("a crossing edge has no vertex"). Infinities inside too
        // (-inf away from that block's range, which it would otherwise open).
        let slab = |special: bool| {
            let mut points = Vec::new();
            for x in 8..48 {
                for y in 0..32 {
                    for z in 0..32 {
                        let v = match [x, y, z] {
                            [16, 5, 5] | [30, 20, 20] if special => f32::NAN,
                            [24, 10, 10] if special => f32::INFINITY,
                            [12, 24, 24] if special => f32::NEG_INFINITY,
                            _ => 1.0,
                        };
                        points.push(([x, y, z], v));
                    }
                }
            }
            extract(&field_from(&points), 0.5)
        };
        let (mesh, clean) = (slab(true), slab(false));
        assert!(mesh.vertices.iter().flatten().all(|v| v.is_finite()));
        assert!(mesh.normals.iter().flatten().all(|v| v.is_finite()));
        let report = mesh.topology();
        assert!(report.is_closed_manifold(), "{report:?}");
        // The slab and a closed bubble around each NaN and the -inf point (outside); +inf
        // is inside. A NaN reads as 0: its bubble is the octahedron of radius 0.5 (volume
        // 1/6); -inf puts the vertices at T_MIN from the inside neighbours (radius 0.999).
        assert_eq!(report.components, 4, "{report:?}");
        let bubbles = 2.0 / 6.0 + 4.0 / 3.0 * (1.0 - T_MIN as f64).powi(3);
        let lost = clean.signed_volume() - mesh.signed_volume();
        assert!((lost - bubbles).abs() < 1e-3, "{lost} against {bubbles}");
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
