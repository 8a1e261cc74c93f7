//! Points binned into cubic cells, for the conforming sampler's neighbour queries.

use glam::DVec3;

/// The cell of `p` in a grid of cubic cells of edge `cell`.
fn key(p: DVec3, cell: f64) -> [i64; 3] {
    (p / cell).floor().as_i64vec3().to_array()
}

/// A dense grid of cubic cells over a box: which cells a query about a point visits.
struct Frame {
    /// The cell edge (at least the one asked for).
    cell: f64,
    /// The key of the grid's lowest cell.
    lo: [i64; 3],
    /// Cells along each axis.
    dims: [i64; 3],
    /// Cells around a query's cell along each axis (the query reaches `span` cells).
    span: i64,
}

impl Frame {
    /// The grid over the box `lo..=hi` whose `span` cells around a point hold every
    /// point within `reach` of it: cells of edge `reach / span` (or more, where the grid
    /// would otherwise hold many more cells than its `points`).
    fn new(lo: DVec3, hi: DVec3, reach: f64, span: usize, points: usize) -> Frame {
        let span = span.max(1) as i64;
        // The margin: a point at the reach (to rounding) lands within `span` cells.
        let mut cell = reach / span as f64 * (1.0 + 1e-9);
        // A sparse set (a thin diagonal body) would make a huge box of empty cells: cap
        // the cells at a few per point. Larger cells still hold every point within
        // `reach` of a query in its `span` cells around.
        let cap = (8 * points + 4096) as f64;
        let ext = (hi - lo).max(DVec3::ZERO);
        if points > 0 {
            while ((ext / cell).floor() + DVec3::ONE).element_product() > cap {
                cell *= 2.0;
            }
        }
        let (klo, khi) = if points == 0 {
            ([0; 3], [0; 3])
        } else {
            (key(lo, cell), key(hi, cell))
        };
        Frame {
            cell,
            lo: klo,
            dims: [0, 1, 2].map(|a| khi[a] - klo[a] + 1),
            span,
        }
    }

    /// The cells of the grid.
    fn len(&self) -> usize {
        (self.dims[0] * self.dims[1] * self.dims[2]) as usize
    }

    /// The cell of `p` (which must lie in the box).
    fn index(&self, p: DVec3) -> usize {
        let k = key(p, self.cell);
        let r = [0, 1, 2].map(|a| k[a] - self.lo[a]);
        debug_assert!((0..3).all(|a| (0..self.dims[a]).contains(&r[a])));
        ((r[2] * self.dims[1] + r[1]) * self.dims[0] + r[0]) as usize
    }

    /// Calls `f(first, last)` with the first and last cell of each x-row of cells within
    /// `span` cells of `p`'s, clipped to the grid.
    fn rows(&self, p: DVec3, mut f: impl FnMut(usize, usize)) {
        let k = key(p, self.cell);
        let rel = [0, 1, 2].map(|a| k[a] - self.lo[a]);
        let clip = |a: usize| {
            (
                (rel[a] - self.span).max(0),
                (rel[a] + self.span).min(self.dims[a] - 1),
            )
        };
        let ((x0, x1), (y0, y1), (z0, z1)) = (clip(0), clip(1), clip(2));
        if x0 > x1 {
            return;
        }
        for z in z0..=z1 {
            for y in y0..=y1 {
                let row = (z * self.dims[1] + y) * self.dims[0];
                f((row + x0) as usize, (row + x1) as usize);
            }
        }
    }
}

/// The bounding box of `points[i]`, `i` in `which`.
fn bounds(points: &[DVec3], which: impl Iterator<Item = usize>) -> (DVec3, DVec3) {
    let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
    for i in which {
        lo = lo.min(points[i]);
        hi = hi.max(points[i]);
    }
    (lo, hi)
}

/// Points binned in a dense grid of cubic cells over their bounding box, counting-sorted
/// by cell (x fastest, then y, then z; by index within a cell), their positions copied
/// in that order. Why dense and copied: a query reads the cells of one x-row as one
/// contiguous run of positions, no hash lookup and no gather (the hashed cells with
/// a gather of `points[j]` were 26% of the bunny's set-up).
pub(super) struct Cells {
    frame: Frame,
    /// Cell `c`'s points are `order[start[c]..start[c + 1]]`.
    start: Vec<u32>,
    order: Vec<u32>,
    /// The points' coordinates in that order, one array per axis (a scan of a run
    /// computes its distances two lanes at a time).
    pos: [Vec<f64>; 3],
}

impl Cells {
    /// The points `points[i]`, `i` in `which`, binned so that [`Cells::runs`] visits
    /// every point within `reach` of a query (cells of edge `reach / span`, or more).
    pub(super) fn new(points: &[DVec3], which: &[usize], reach: f64, span: usize) -> Cells {
        let (lo, hi) = bounds(points, which.iter().copied());
        let frame = Frame::new(lo, hi, reach, span, which.len());
        let of: Vec<u32> = which
            .iter()
            .map(|&i| frame.index(points[i]) as u32)
            .collect();
        let mut start = vec![0u32; frame.len() + 1];
        for &c in &of {
            start[c as usize + 1] += 1;
        }
        for c in 0..frame.len() {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut order = vec![0u32; which.len()];
        let mut pos = [0; 3].map(|_| vec![0.0; which.len()]);
        for (&i, &c) in which.iter().zip(&of) {
            let s = &mut fill[c as usize];
            order[*s as usize] = i as u32;
            for (a, v) in pos.iter_mut().enumerate() {
                v[*s as usize] = points[i][a];
            }
            *s += 1;
        }
        Cells {
            frame,
            start,
            order,
            pos,
        }
    }

    /// Calls `f` with each run of point indices and their coordinates (x, y, z) in the
    /// cells about `p` (every point within the grid's reach of `p`, and some further), one
    /// run per x-row of cells.
    pub(super) fn runs(&self, p: DVec3, mut f: impl FnMut(&[u32], [&[f64]; 3])) {
        if self.order.is_empty() {
            return;
        }
        self.frame.rows(p, |c0, c1| {
            let (a, b) = (self.start[c0] as usize, self.start[c1 + 1] as usize);
            if a < b {
                f(&self.order[a..b], self.pos.each_ref().map(|v| &v[a..b]));
            }
        });
    }

    /// Calls `f` with each point index in the cells about `p` (every point within the
    /// grid's reach of `p`, and some further).
    pub(super) fn around(&self, p: DVec3, mut f: impl FnMut(u32)) {
        self.runs(p, |ids, _| ids.iter().copied().for_each(&mut f));
    }
}

/// Points added one at a time to a dense grid over a box known beforehand (a linked list
/// per cell), for the spread's greedy pass: it replaced a hash map of cells, whose 27
/// lookups per candidate were most of the pass.
pub(super) struct Linked {
    frame: Frame,
    /// Each cell's last point added (`u32::MAX`: none).
    head: Vec<u32>,
    /// Each point's previous point in its cell.
    next: Vec<u32>,
}

impl Linked {
    /// An empty grid over the box `lo..=hi` for up to `points` points, whose queries
    /// reach `reach` (cells of that edge, or more).
    pub(super) fn new(lo: DVec3, hi: DVec3, reach: f64, points: usize) -> Linked {
        let frame = Frame::new(lo, hi, reach, 1, points);
        Linked {
            head: vec![u32::MAX; frame.len()],
            next: Vec::with_capacity(points),
            frame,
        }
    }

    /// Adds point number `next.len()` at `p` (in the box).
    pub(super) fn push(&mut self, p: DVec3) {
        let c = self.frame.index(p);
        self.next.push(self.head[c]);
        self.head[c] = (self.next.len() - 1) as u32;
    }

    /// True if `f` holds for a point in the cells about `p` (every point within the
    /// reach of `p`, and some further).
    pub(super) fn any_around(&self, p: DVec3, mut f: impl FnMut(u32) -> bool) -> bool {
        let mut found = false;
        self.frame.rows(p, |c0, c1| {
            for c in c0..=c1 {
                let mut j = self.head[c];
                while !found && j != u32::MAX {
                    found = f(j);
                    j = self.next[j as usize];
                }
            }
        });
        found
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every point within the reach of a query is visited, once, on random points
    /// (some queries outside their box), for spans 1 to 3 and a sparse diagonal set
    /// (the capped grid); and by the linked grid (queries at the points).
    #[test]
    fn runs_hold_every_point_within_reach() {
        let mut rnd = super::super::bvh::xorshift(0x2545_f491_4f6c_dd1du64);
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
            let (lo, hi) = bounds(&pts, 0..pts.len());
            let mut linked = Linked::new(lo, hi, reach, pts.len());
            for p in &pts {
                linked.push(*p);
            }
            for _ in 0..300 {
                let p = pts[(rnd() * 600.0) as usize] + (DVec3::new(rnd(), rnd(), rnd()) - 0.5);
                let mut seen = vec![0; pts.len()];
                cells.runs(p, |ids, pos| {
                    for (t, &j) in ids.iter().enumerate() {
                        let q = DVec3::new(pos[0][t], pos[1][t], pos[2][t]);
                        assert_eq!(q, pts[j as usize]);
                        seen[j as usize] += 1;
                    }
                });
                let mut met = vec![0; pts.len()];
                let q = pts[(rnd() * 600.0) as usize];
                assert!(!linked.any_around(q, |j| {
                    met[j as usize] += 1;
                    false
                }));
                for i in 0..pts.len() {
                    let near = (pts[i] - q).length() <= reach;
                    assert!(met[i] <= 1 && (!near || met[i] == 1), "{i} {q}");
                    let want = which.contains(&i) && (pts[i] - p).length() <= reach;
                    assert!(seen[i] <= 1 && (!want || seen[i] == 1), "{i} {p}");
                    assert!(which.contains(&i) || seen[i] == 0);
                }
            }
        }
    }
}
