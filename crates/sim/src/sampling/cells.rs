//! Points binned into cubic cells, for the conforming sampler's neighbour queries.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use glam::DVec3;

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

/// Points binned in a dense grid of cubic cells over their bounding box, counting-sorted
/// by cell (x fastest, then y, then z; by index within a cell), their positions copied
/// in that order. Why dense and copied: a query reads the cells of one x-row as one
/// contiguous run of positions, no hash lookup and no gather (the hashed cells with
/// a gather of `points[j]` were 26% of the bunny's set-up).
pub(super) struct Cells {
    /// The cell edge (at least the one asked for).
    cell: f64,
    /// The key of the grid's lowest cell.
    lo: [i64; 3],
    /// Cells along each axis.
    dims: [i64; 3],
    /// Cells around a query's cell along each axis (the query reaches `span` cells).
    span: i64,
    /// Cell `c`'s points are `order[start[c]..start[c + 1]]`.
    start: Vec<u32>,
    order: Vec<u32>,
    pos: Vec<DVec3>,
}

impl Cells {
    /// The points `points[i]`, `i` in `which`, binned so that [`Cells::around`] visits
    /// every point within `reach` of a query: cells of edge `reach / span` (or more,
    /// where the grid would otherwise hold many more cells than points).
    pub(super) fn new(points: &[DVec3], which: &[usize], reach: f64, span: usize) -> Cells {
        let span = span.max(1) as i64;
        let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
        for &i in which {
            lo = lo.min(points[i]);
            hi = hi.max(points[i]);
        }
        // A sparse set (a thin diagonal body) would make a huge box of empty cells: cap
        // the cells at a few per point. Larger cells still hold every point within
        // `reach` of a query in its `span` cells around.
        // The margin: a point at the reach (to rounding) lands within `span` cells.
        let mut cell = reach / span as f64 * (1.0 + 1e-9);
        let cap = (8 * which.len() + 4096) as f64;
        if !which.is_empty() {
            let ext = (hi - lo).max(DVec3::ZERO);
            while ((ext / cell).floor() + DVec3::ONE).element_product() > cap {
                cell *= 2.0;
            }
        }
        let (klo, khi) = if which.is_empty() {
            ([0; 3], [0; 3])
        } else {
            (key(lo, cell), key(hi, cell))
        };
        let dims = [0, 1, 2].map(|a| khi[a] - klo[a] + 1);
        let index =
            |k: [i64; 3]| ((k[2] - klo[2]) * dims[1] + (k[1] - klo[1])) * dims[0] + (k[0] - klo[0]);
        let n_cells = (dims[0] * dims[1] * dims[2]) as usize;
        let of: Vec<u32> = which
            .iter()
            .map(|&i| index(key(points[i], cell)) as u32)
            .collect();
        let mut start = vec![0u32; n_cells + 1];
        for &c in &of {
            start[c as usize + 1] += 1;
        }
        for c in 0..n_cells {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut order = vec![0u32; which.len()];
        let mut pos = vec![DVec3::ZERO; which.len()];
        for (&i, &c) in which.iter().zip(&of) {
            let s = &mut fill[c as usize];
            order[*s as usize] = i as u32;
            pos[*s as usize] = points[i];
            *s += 1;
        }
        Cells {
            cell,
            lo: klo,
            dims,
            span,
            start,
            order,
            pos,
        }
    }

    /// Calls `f` with each run of point indices and their positions in the cells about
    /// `p` (every point within the grid's reach of `p`, and some further), one run per
    /// x-row of cells.
    pub(super) fn runs(&self, p: DVec3, mut f: impl FnMut(&[u32], &[DVec3])) {
        if self.order.is_empty() {
            return;
        }
        let k = key(p, self.cell);
        let rel = [0, 1, 2].map(|a| k[a] - self.lo[a]);
        let x0 = (rel[0] - self.span).max(0);
        let x1 = (rel[0] + self.span).min(self.dims[0] - 1);
        if x0 > x1 {
            return;
        }
        let z0 = (rel[2] - self.span).max(0);
        let z1 = (rel[2] + self.span).min(self.dims[2] - 1);
        let y0 = (rel[1] - self.span).max(0);
        let y1 = (rel[1] + self.span).min(self.dims[1] - 1);
        for z in z0..=z1 {
            for y in y0..=y1 {
                let row = (z * self.dims[1] + y) * self.dims[0];
                let a = self.start[(row + x0) as usize] as usize;
                let b = self.start[(row + x1) as usize + 1] as usize;
                if a < b {
                    f(&self.order[a..b], &self.pos[a..b]);
                }
            }
        }
    }

    /// Calls `f` with each point index in the cells about `p` (every point within the
    /// grid's reach of `p`, and some further).
    pub(super) fn around(&self, p: DVec3, mut f: impl FnMut(u32)) {
        self.runs(p, |ids, _| ids.iter().copied().for_each(&mut f));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every point within the reach of a query is visited, once, on random points
    /// (some queries outside their box), for spans 1 to 3 and a sparse diagonal set
    /// (the capped grid).
    #[test]
    fn runs_hold_every_point_within_reach() {
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for (span, diagonal) in [(1, false), (2, false), (3, false), (1, true)] {
            let pts: Vec<DVec3> = (0..600)
                .map(|_| {
                    if diagonal {
                        DVec3::splat(rnd() * 50.0) + DVec3::new(rnd(), rnd(), rnd()) * 0.1
                    } else {
                        DVec3::new(rnd(), rnd(), rnd()) * 3.0
                    }
                })
                .collect();
            let which: Vec<usize> = (0..pts.len()).filter(|i| i % 3 != 0).collect();
            let reach = 0.37;
            let cells = Cells::new(&pts, &which, reach, span);
            for _ in 0..300 {
                let p = pts[(rnd() * 600.0) as usize] + (DVec3::new(rnd(), rnd(), rnd()) - 0.5);
                let mut seen = vec![0; pts.len()];
                cells.runs(p, |ids, pos| {
                    for (&j, q) in ids.iter().zip(pos) {
                        assert_eq!(*q, pts[j as usize]);
                        seen[j as usize] += 1;
                    }
                });
                for i in 0..pts.len() {
                    let want = which.contains(&i) && (pts[i] - p).length() <= reach;
                    assert!(seen[i] <= 1 && (!want || seen[i] == 1), "{i} {p}");
                    assert!(which.contains(&i) || seen[i] == 0);
                }
            }
        }
    }
}
