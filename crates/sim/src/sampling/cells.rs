//! Points binned into cubic cells, for the conforming sampler's neighbour queries.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use glam::DVec3;
use rayon::prelude::*;

/// The cell of `p` in a grid of cubic cells of edge `cell`.
pub(super) fn key(p: DVec3, cell: f64) -> [i64; 3] {
    (p / cell).floor().as_i64vec3().to_array()
}

/// A hasher for cell keys (three `i64`s): a multiply-xorshift mix, several times cheaper
/// than the standard library's SipHash on the sampler's millions of lookups.
#[derive(Default)]
pub(super) struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }

    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(21) ^ v).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }

    fn write_i64(&mut self, v: i64) {
        self.write_u64(v as u64);
    }

    fn write_usize(&mut self, v: usize) {
        self.write_u64(v as u64);
    }
}

/// A hash map keyed by cell.
pub(super) type CellMap<V> = HashMap<[i64; 3], V, BuildHasherDefault<KeyHasher>>;

/// Points binned by cell, each cell's indices contiguous (sorted by cell, then index).
pub(super) struct Cells {
    cell: f64,
    ranges: CellMap<(u32, u32)>,
    order: Vec<u32>,
}

impl Cells {
    /// The points `points[i]`, `i` in `which`, in cells of edge `cell`.
    pub(super) fn new(points: &[DVec3], which: &[usize], cell: f64) -> Cells {
        let mut keyed: Vec<([i64; 3], u32)> = which
            .par_iter()
            .map(|&i| (key(points[i], cell), i as u32))
            .collect();
        keyed.par_sort_unstable();
        let mut ranges = CellMap::default();
        let mut start = 0;
        for k in 1..=keyed.len() {
            if k == keyed.len() || keyed[k].0 != keyed[start].0 {
                ranges.insert(keyed[start].0, (start as u32, k as u32));
                start = k;
            }
        }
        Cells {
            cell,
            ranges,
            order: keyed.into_iter().map(|(_, i)| i).collect(),
        }
    }

    /// Calls `f` with each point index in the 27 cells about `p` (every point within
    /// `cell` of `p`, and some further).
    pub(super) fn around(&self, p: DVec3, mut f: impl FnMut(u32)) {
        let k = key(p, self.cell);
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(&(a, b)) = self.ranges.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) {
                        self.order[a as usize..b as usize]
                            .iter()
                            .copied()
                            .for_each(&mut f);
                    }
                }
            }
        }
    }
}
