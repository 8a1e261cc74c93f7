//! The relaxation's neighbour lists: each moving particle's neighbours within a radius,
//! rebuilt when they may have gone stale, from a wider pool of candidates that is itself
//! refreshed only when it may have gone stale: the rows of the particles that have gone
//! far are found again (from a grid of cells), the others kept.
//!
//! Why two levels: the bunny's lists went stale 23 times in 90 iterations, and each
//! rebuild from the grid tested ~730 candidates a row and sorted the row; a rebuild from
//! the pool tests only the pool's row (its sphere, not 27 cells) and needs no sort (the
//! pool's rows are ascending, and so a filter of them is). The lists are exactly those a
//! rebuild from the grid would give (the same pairs, the same order): the pool holds every
//! pair that can be within the lists' radius (see [`Lists::rebuild`]).

use glam::DVec3;
use rayon::prelude::*;

use super::cells::Cells;

/// Moving particles per parallel task when rows are built.
const CHUNK: usize = 64;

/// Compressed rows: row `k`'s neighbours are `nbr[start[k]..start[k + 1]]`, ascending.
pub(super) struct Rows {
    start: Vec<usize>,
    nbr: Vec<u32>,
}

impl Rows {
    /// The neighbours within `radius` of each of `moving` among all of `x` (not the
    /// particle itself), from a grid of cells.
    pub(super) fn within(x: &[DVec3], moving: &[usize], radius: f64) -> Rows {
        let all: Vec<usize> = (0..x.len()).collect();
        // Cells of half the radius: the 125 cells about a particle span 2.5 radii, not
        // the 27 cells' 3 (~0.58 of their candidates; a third of the radius, 343 cells,
        // cost more in shorter runs).
        let cells = Cells::new(x, &all, radius, 2);
        let r2 = below(radius);
        Rows::chunked(moving, |_, i, out| {
            let s = out.len();
            cells.runs(x[i], |ids, [xs, ys, zs]| {
                // A branchless compaction of the run's pairs within the radius (the same
                // sums as `length_squared`'s, in the same order).
                let p = x[i];
                let mut n = out.len();
                out.resize(n + ids.len(), 0);
                for (t, &j) in ids.iter().enumerate() {
                    let (u, v, w) = (p.x - xs[t], p.y - ys[t], p.z - zs[t]);
                    out[n] = j;
                    n += usize::from(u * u + v * v + w * w < r2 && j as usize != i);
                }
                out.truncate(n);
            });
            sort(&mut out[s..]);
        })
    }

    /// The pairs of `self`'s rows (of `moving`) within `radius`, ascending as `self`'s.
    fn filter(&self, x: &[DVec3], moving: &[usize], radius: f64) -> Rows {
        let r2 = below(radius);
        Rows::chunked(moving, |k, i, out| {
            // Branchless, as the grid's scan (a third of the instructions of an
            // `extend` of a `filter`).
            let row = self.of(k);
            let p = x[i];
            let mut n = out.len();
            out.resize(n + row.len(), 0);
            for &j in row {
                out[n] = j;
                n += usize::from((p - x[j as usize]).length_squared() < r2);
            }
            out.truncate(n);
        })
    }

    /// Rows made by `row(k, i, out)` (which appends the `k`-th row, particle `i`'s, to
    /// `out`), in parallel over chunks of `moving`.
    fn chunked(moving: &[usize], row: impl Fn(usize, usize, &mut Vec<u32>) + Sync) -> Rows {
        let parts: Vec<(Vec<u32>, Vec<usize>)> = moving
            .par_chunks(CHUNK)
            .enumerate()
            .map(|(c, ch)| {
                let mut nbr = Vec::new();
                let mut len = Vec::with_capacity(ch.len());
                for (k, &i) in ch.iter().enumerate() {
                    let s = nbr.len();
                    row(c * CHUNK + k, i, &mut nbr);
                    len.push(nbr.len() - s);
                }
                (nbr, len)
            })
            .collect();
        let mut start = Vec::with_capacity(moving.len() + 1);
        start.push(0);
        let mut nbr = Vec::with_capacity(parts.iter().map(|p| p.0.len()).sum());
        for (n, len) in parts {
            for l in len {
                start.push(start.last().unwrap() + l);
            }
            nbr.extend(n);
        }
        Rows { start, nbr }
    }

    /// `other`'s rows after `self`'s.
    fn append(&mut self, other: Rows) {
        let base = self.nbr.len();
        self.start
            .extend(other.start[1..].iter().map(|&s| base + s));
        self.nbr.extend(other.nbr);
    }

    /// Row `k`.
    pub(super) fn of(&self, k: usize) -> &[u32] {
        &self.nbr[self.start[k]..self.start[k + 1]]
    }
}

/// Each moving particle's neighbours within a radius (compressed rows, each in ascending
/// index order, so that the sums over a row do not depend on when the lists were built),
/// where the moving particles were when they were found, and the pool they were found in.
pub(super) struct Lists {
    radius: f64,
    rows: Rows,
    at: Vec<DVec3>,
    /// Row `k` holds every particle whose anchor lies within `radius + pool_skin` of the
    /// `k`-th moving particle's anchor `pool_at[k]`, and maybe a few further (ascending,
    /// no repeats). A moving particle's anchor is where its row was last found; one that
    /// does not move is its own anchor.
    pool: Rows,
    pool_at: Vec<DVec3>,
    pool_skin: f64,
    /// Each particle's row, `u32::MAX` for those that do not move.
    slot: Vec<u32>,
}

/// The part of the pool's skin a moving particle may go from its anchor before a refresh
/// finds its row again ([`Lists::refresh`]).
const FAST: f64 = 0.25;
/// A refresh rebuilds the whole pool where more than this share of the moving particles
/// have gone that far.
const FULL: f64 = 0.25;

impl Lists {
    /// The neighbours within `radius` of each of `moving` among all of `x`, and a pool
    /// of those within `radius + pool_skin`.
    pub(super) fn new(x: &[DVec3], moving: &[usize], radius: f64, pool_skin: f64) -> Lists {
        let pool = Rows::within(x, moving, radius + pool_skin);
        let rows = pool.filter(x, moving, radius);
        let at: Vec<DVec3> = moving.iter().map(|&i| x[i]).collect();
        let mut slot = vec![u32::MAX; x.len()];
        for (k, &i) in moving.iter().enumerate() {
            slot[i] = k as u32;
        }
        Lists {
            radius,
            rows,
            pool,
            pool_at: at.clone(),
            at,
            pool_skin,
            slot,
        }
    }

    /// The lists rebuilt at `x` (the same as [`Lists::new`]'s): from the pool while no
    /// pair outside it can have come within the radius, else from the pool once
    /// [`Lists::refresh`] has made it whole again. A pair `(i, j)` outside the pool has
    /// anchors at least `radius + pool_skin` apart, and each particle has gone its
    /// distance from its anchor: while the two largest of those distances sum to at most
    /// the pool's skin (less a margin for rounding), the pair is at least `radius` apart.
    pub(super) fn rebuild(&mut self, x: &[DVec3], moving: &[usize]) {
        if moved(x, moving, &self.pool_at) > self.pool_skin * (1.0 - 1e-9) {
            self.refresh(x, moving);
        }
        self.rows = self.pool.filter(x, moving, self.radius);
        self.at = moving.iter().map(|&i| x[i]).collect();
    }

    /// Makes the pool whole at `x`: the moving particles that have gone more than `FAST`
    /// of its skin from their anchors are anchored where they are, their rows found
    /// afresh (from a grid of every particle's anchor) and each of them added to the
    /// rows of the others whose anchors are within the pool's radius of its own (the
    /// distance is the same either way); the others' rows keep what they held (a pair
    /// whose particle has gone may stay in them, further than the radius, which the
    /// lists' filter drops). Afterwards no particle is more than `FAST` of the skin from
    /// its anchor, so the two largest sum to half the skin at most. Where more than
    /// `FULL` of the moving particles have gone that far, the pool is rebuilt whole.
    ///
    /// Why: on the paper's bunny 3 or 4 fast shell particles forced a pool rebuild
    /// every 8 or so iterations, each ~20% of the set-up's scans; a refresh finds
    /// their rows only.
    fn refresh(&mut self, x: &[DVec3], moving: &[usize]) {
        let reach = self.radius + self.pool_skin;
        let far = FAST * self.pool_skin;
        let fast: Vec<usize> = (0..moving.len())
            .filter(|&k| (x[moving[k]] - self.pool_at[k]).length() > far)
            .collect();
        if fast.len() as f64 > FULL * moving.len() as f64 {
            self.pool = Rows::within(x, moving, reach);
            self.pool_at = moving.iter().map(|&i| x[i]).collect();
            return;
        }
        for &k in &fast {
            self.pool_at[k] = x[moving[k]];
        }
        let anchor = self.anchors(x, moving);
        let of_fast: Vec<usize> = fast.iter().map(|&k| moving[k]).collect();
        let fresh = Rows::within(&anchor, &of_fast, reach);
        let mut is_fast = vec![false; moving.len()];
        for &k in &fast {
            is_fast[k] = true;
        }
        // (row, particle) for each fast particle within reach of another's anchor.
        let mut add: Vec<(u32, u32)> = Vec::new();
        for (t, &f) in of_fast.iter().enumerate() {
            for &j in fresh.of(t) {
                let k = self.slot[j as usize];
                if k != u32::MAX && !is_fast[k as usize] {
                    add.push((k, f as u32));
                }
            }
        }
        add.sort_unstable();
        let mut start = Vec::with_capacity(moving.len() + 1);
        start.push(0);
        let mut nbr = Vec::with_capacity(self.pool.nbr.len() + fresh.nbr.len() + add.len());
        let (mut t, mut a) = (0, 0);
        for (k, &found) in is_fast.iter().enumerate() {
            if found {
                nbr.extend_from_slice(fresh.of(t));
                t += 1;
            } else {
                let e = a + add[a..].partition_point(|&(r, _)| r as usize == k);
                merge(self.pool.of(k), add[a..e].iter().map(|p| p.1), &mut nbr);
                a = e;
            }
            start.push(nbr.len());
        }
        self.pool = Rows { start, nbr };
    }

    /// The lists of `moving` followed by every other particle within the radius of one of
    /// them at `x` (in the order in which `moving`'s rows meet them), and those particles:
    /// the same lists as [`Lists::new`]'s for them (the same pairs, the same order), from
    /// `self`'s pool (made whole if need be) and the new rows' pool, found from a grid
    /// (the new particles do not move: their anchors are where they are). The density
    /// pass starts from the shifting pass's lists so: a pool and a scan for the band's
    /// neighbours were 5% of the bunny's set-up.
    pub(super) fn with_neighbours(mut self, x: &[DVec3], moving: &[usize]) -> (Vec<usize>, Lists) {
        self.rebuild(x, moving);
        let mut seen = vec![false; x.len()];
        for &i in moving {
            seen[i] = true;
        }
        let mut active = moving.to_vec();
        for k in 0..moving.len() {
            for &j in self.of(k) {
                if !std::mem::replace(&mut seen[j as usize], true) {
                    active.push(j as usize);
                }
            }
        }
        let extra = &active[moving.len()..];
        let anchor = self.anchors(x, moving);
        let pool = Rows::within(&anchor, extra, self.radius + self.pool_skin);
        let rows = pool.filter(x, extra, self.radius);
        self.pool.append(pool);
        self.rows.append(rows);
        for (k, &i) in extra.iter().enumerate() {
            self.slot[i] = (moving.len() + k) as u32;
            self.pool_at.push(x[i]);
            self.at.push(x[i]);
        }
        (active, self)
    }

    /// Every particle's anchor at `x`: a moving particle's is `pool_at`'s, where its pool
    /// row was found; another's is where it is.
    fn anchors(&self, x: &[DVec3], moving: &[usize]) -> Vec<DVec3> {
        let mut anchor = x.to_vec();
        for (&i, &a) in moving.iter().zip(&self.pool_at) {
            anchor[i] = a;
        }
        anchor
    }

    /// The neighbours of the `k`-th moving particle.
    pub(super) fn of(&self, k: usize) -> &[u32] {
        self.rows.of(k)
    }

    /// True once the lists built with radius `r + skin` may miss a pair now nearer than `r`:
    /// a pair's distance has shrunk since they were built by at most the sum of the
    /// distances its two particles have gone (a particle that does not move goes 0), so
    /// no pair outside them can have come within `r` while the two largest of those
    /// distances sum to at most `skin`. The pairwise bound, not twice the largest distance:
    /// on the paper's bunny a few shell particles go back and forth by 0.2 dx between
    /// two projections every iteration, and twice the largest rebuilt the lists in each of
    /// the 60 iterations (0.58 s of the bunny's 1.3 s set-up).
    pub(super) fn stale(&self, x: &[DVec3], moving: &[usize], skin: f64) -> bool {
        moved(x, moving, &self.at) > skin
    }
}

/// Sorts a row of distinct indices ascending (as `sort_unstable`, whose result it is):
/// by two passes of a radix sort on the index less the row's least where the row spans
/// fewer than 2^16 indices (the bunny's, the ball's at the paper's resolution), a third
/// of the comparison sort's cost on the pool's rows of ~230; else by `sort_unstable`.
fn sort(v: &mut [u32]) {
    let (Some(&lo), Some(&hi)) = (v.iter().min(), v.iter().max()) else {
        return;
    };
    if v.len() < 48 || hi - lo >= 1 << 16 {
        v.sort_unstable();
        return;
    }
    let mut tmp = vec![0u32; v.len()];
    for shift in [0, 8] {
        let digit = |e: u32| ((e - lo) >> shift) as usize & 255;
        // u32 counts (a row holds at most 2^16 indices here): half the table to clear.
        let mut at = [0u32; 257];
        for &e in v.iter() {
            at[digit(e) + 1] += 1;
        }
        for d in 0..256 {
            at[d + 1] += at[d];
        }
        for &e in v.iter() {
            let d = digit(e);
            tmp[at[d] as usize] = e;
            at[d] += 1;
        }
        v.copy_from_slice(&tmp);
    }
}

/// The least `t` with `sqrt(t) >= radius`: `d.length() < radius` exactly where
/// `d.length_squared() < t` (the square root is correctly rounded, so monotone), and the
/// rows' test needs no square root.
fn below(radius: f64) -> f64 {
    let mut t = radius * radius;
    while t.sqrt() < radius {
        t = t.next_up();
    }
    while t.next_down().sqrt() >= radius {
        t = t.next_down();
    }
    t
}

/// Appends to `out` the ascending `row` merged with the ascending `extra`, each index
/// once.
fn merge(row: &[u32], extra: impl Iterator<Item = u32>, out: &mut Vec<u32>) {
    let mut rest = row;
    for e in extra {
        let n = rest.partition_point(|&j| j < e);
        out.extend_from_slice(&rest[..n]);
        rest = &rest[n..];
        if rest.first() != Some(&e) {
            out.push(e);
        }
    }
    out.extend_from_slice(rest);
}

/// The sum of the two largest distances `moving` have gone from `at`.
fn moved(x: &[DVec3], moving: &[usize], at: &[DVec3]) -> f64 {
    let top2 = |a: (f64, f64), b: (f64, f64)| {
        let mut v = [a.0, a.1, b.0, b.1];
        v.sort_by(|p, q| q.total_cmp(p));
        (v[0], v[1])
    };
    let (first, second) = moving
        .par_iter()
        .zip(at)
        .map(|(&i, a)| ((x[i] - *a).length(), 0.0))
        .reduce(|| (0.0, 0.0), top2);
    first + second
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The row sort is `sort_unstable`'s, on rows short and long, narrow and wide.
    #[test]
    fn row_sort_matches_sort_unstable() {
        let mut s = 0x2545_f491_4f6c_dd1du64;
        for (len, spread) in [
            (0, 10),
            (5, 100),
            (47, 1000),
            (48, 1000),
            (230, 3000),
            (900, 65535),
            (300, 70000),
            (400, 1 << 30),
        ] {
            let mut v: Vec<u32> = Vec::new();
            while v.len() < len {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                let e = 12345 + (s % spread) as u32;
                if !v.contains(&e) {
                    v.push(e);
                }
            }
            let mut want = v.clone();
            want.sort_unstable();
            sort(&mut v);
            assert_eq!(v, want, "{len} {spread}");
        }
    }

    /// The squared threshold agrees with the square root's test on either side of it.
    #[test]
    fn below_is_the_square_roots_threshold() {
        for radius in [0.3, 0.1167 * 3.0, 0.0852 * 3.0, 1.0, 7.77e-3, 12345.678] {
            let t = below(radius);
            assert!(
                t.sqrt() >= radius && t.next_down().sqrt() < radius,
                "{radius}"
            );
            for k in 0..2000 {
                let d2 = t * (1.0 + (k as f64 - 1000.0) * 1e-15);
                assert_eq!(d2.sqrt() < radius, d2 < t, "{radius} {d2}");
            }
        }
    }

    /// Lists rebuilt from their pool along a random walk, with a few particles that go
    /// back and forth fast, equal a brute-force scan and a full rebuild ([`Lists::new`]) at
    /// every rebuild (pairs and order), whether the pool was kept, refreshed in part or
    /// rebuilt whole; the pool's rows hold every pair within its reach of their anchors.
    #[test]
    fn rebuilt_lists_match_brute_force() {
        let mut rnd = super::super::bvh::xorshift(0x9e37_79b9_7f4a_7c15u64);
        let mut x: Vec<DVec3> = (0..800)
            .map(|_| DVec3::new(rnd(), rnd(), rnd()) * 2.0)
            .collect();
        let moving: Vec<usize> = (0..x.len()).filter(|i| i % 4 != 1).collect();
        // Every 97th moving particle goes 0.012 a step along a direction of its own,
        // turning back every 20 steps; every 50 steps all move together for 5 steps.
        let fast: Vec<(usize, DVec3)> = (0..moving.len())
            .step_by(97)
            .map(|k| {
                (
                    k,
                    (DVec3::new(rnd(), rnd(), rnd()) - 0.5).normalize() * 0.012,
                )
            })
            .collect();
        let (radius, skin, pool_skin) = (0.3, 0.04, 0.1);
        let brute = |x: &[DVec3], at: &[DVec3], reach: f64| -> Vec<Vec<u32>> {
            moving
                .iter()
                .enumerate()
                .map(|(k, &i)| brute_row(x, i, at[k], reach))
                .collect()
        };
        let mut lists = Lists::new(&x, &moving, radius, pool_skin);
        let (mut rebuilds, mut parts, mut wholes) = (0, 0, 0);
        for step in 0..200 {
            for &i in &moving {
                x[i] += (DVec3::new(rnd(), rnd(), rnd()) - 0.5) * 0.01;
            }
            for &(k, v) in &fast {
                x[moving[k]] += if step / 20 % 2 == 0 { v } else { -v };
            }
            if step % 50 < 5 {
                for &i in &moving {
                    x[i] += DVec3::new(0.01, -0.004, 0.002);
                }
            }
            if lists.stale(&x, &moving, skin) {
                let before = lists.pool_at.clone();
                lists.rebuild(&x, &moving);
                rebuilds += 1;
                let anchored = (0..moving.len())
                    .filter(|&k| lists.pool_at[k] != before[k])
                    .count();
                if anchored == moving.len() {
                    wholes += 1;
                } else if anchored > 0 {
                    parts += 1;
                }
                let whole = Lists::new(&x, &moving, radius, pool_skin);
                let current: Vec<DVec3> = moving.iter().map(|&i| x[i]).collect();
                for (k, row) in brute(&x, &current, radius).iter().enumerate() {
                    assert_eq!(lists.of(k), &row[..], "step {step}, row {k}");
                    assert_eq!(lists.of(k), whole.of(k), "step {step}, row {k}");
                }
                // The pool's invariant, against the anchors (a particle that does not
                // move is its own).
                let mut anchor = x.clone();
                for (k, &i) in moving.iter().enumerate() {
                    anchor[i] = lists.pool_at[k];
                }
                let want = brute(&anchor, &lists.pool_at, radius + pool_skin);
                for (k, row) in want.iter().enumerate() {
                    let got = lists.pool.of(k);
                    assert!(got.windows(2).all(|w| w[0] < w[1]), "step {step}, row {k}");
                    assert!(
                        row.iter().all(|j| got.binary_search(j).is_ok()),
                        "step {step}, pool row {k}"
                    );
                }
            }
        }
        eprintln!("{rebuilds} rebuilds, {parts} partial refreshes, {wholes} whole pools");
        // Every kind of rebuild is exercised.
        assert!(
            parts >= 3 && wholes >= 3 && rebuilds >= parts + wholes + 3,
            "{rebuilds} rebuilds, {parts} partial refreshes, {wholes} whole pools"
        );
    }

    /// The lists extended to the moving particles' neighbours (after a walk that moved
    /// their anchors) hold the neighbours in the order a scan of the rows meets them, and
    /// equal a brute-force scan at every rebuild of a walk after (in which only the first
    /// particles move).
    #[test]
    fn lists_with_neighbours_match_brute_force() {
        let mut rnd = super::super::bvh::xorshift(0x2545_f491_4f6c_dd1du64);
        let mut x: Vec<DVec3> = (0..900)
            .map(|_| DVec3::new(rnd(), rnd(), rnd()) * 2.0)
            .collect();
        // The band: the particles in a slab, as the sampler's band is a layer.
        let moving: Vec<usize> = (0..x.len()).filter(|&i| x[i].y < 0.5).collect();
        let (radius, skin, pool_skin) = (0.3, 0.04, 0.1);
        let mut walk = |x: &mut Vec<DVec3>, lists: &mut Lists, active: &[usize]| {
            for _ in 0..30 {
                for &i in &moving {
                    x[i] += (DVec3::new(rnd(), rnd(), rnd()) - 0.5) * 0.015;
                }
                if lists.stale(x, active, skin) {
                    lists.rebuild(x, active);
                    for (k, &i) in active.iter().enumerate() {
                        assert_eq!(lists.of(k), &brute_row(x, i, x[i], radius)[..], "row {k}");
                    }
                }
            }
        };
        let mut lists = Lists::new(&x, &moving, radius, pool_skin);
        walk(&mut x, &mut lists, &moving);
        let (active, mut lists) = lists.with_neighbours(&x, &moving);
        let mut want = moving.clone();
        for &i in &moving {
            for j in 0..x.len() {
                if j != i && (x[i] - x[j]).length() < radius && !want.contains(&j) {
                    want.push(j);
                }
            }
        }
        assert_eq!(active, want);
        assert!(active.len() > moving.len() + 50, "{}", active.len());
        let whole = Lists::new(&x, &active, radius, pool_skin);
        for k in 0..active.len() {
            assert_eq!(lists.of(k), whole.of(k), "row {k}");
        }
        walk(&mut x, &mut lists, &active);
    }

    /// The merge of a row with extra indices, some already in it.
    /// Every particle but `i` closer than `reach` to `centre`, by a scan of all of `x`.
    fn brute_row(x: &[DVec3], i: usize, centre: DVec3, reach: f64) -> Vec<u32> {
        (0..x.len() as u32)
            .filter(|&j| j as usize != i && (centre - x[j as usize]).length() < reach)
            .collect()
    }

    #[test]
    fn merge_keeps_rows_ascending_and_once() {
        let mut out = vec![7];
        merge(&[2, 5, 9], [1, 5, 6, 12].into_iter(), &mut out);
        assert_eq!(out, [7, 1, 2, 5, 6, 9, 12]);
        out.clear();
        merge(&[], [3].into_iter(), &mut out);
        merge(&[4], std::iter::empty(), &mut out);
        assert_eq!(out, [3, 4]);
    }
}
