//! The order of a pass's layers of cells ([`run_layers`]; along the axis the last sort
//! chose, called z here): each layer as soon as the layers it shares particles with
//! allow, not one colour after the other, the largest of the first ones first.
//!
//! The pairs owned in layer `z` write to the particles of `z` and `z + 1` only, so two
//! layers' tasks touch the same particles only when the layers are adjacent
//! ([`Grid::adjacent_layers`]). Run one colour at a time ([`Grid::layer_colour`]), every
//! particle takes its additions from its two layers' tasks in the order of their
//! colours. This schedule keeps exactly that order, so the sums are bit-identical to
//! the colour-by-colour order for any thread count: a layer waits for its adjacent
//! layers of a lower colour, and nothing else. What it removes is the wait of every
//! layer of the second colour for every layer of the first: with a body a few layers
//! thick (the paper's bunny b spans 6-7 layers of 2.3 h), the colour phases each split
//! 3-4 unequal layers over the threads, and the 2-thread efficiency of the best split
//! is 0.78 (docs/tradeoff.md, "Fifth round"). Which layers start first does not change
//! the sums either; the big ones do, since the layers of the next colour wait for them
//! (docs/tradeoff.md, "Sixth round": 0.86x the time per step at 2.6k).

use crate::neighbors::Grid;
use std::sync::atomic::{AtomicU32, Ordering};

/// Runs `run(z)` once for every non-empty layer of `grid`, in parallel (rayon), each
/// layer after its adjacent non-empty layers of a lower colour.
pub(super) fn run_layers(grid: &Grid, run: impl Fn(usize) + Sync) {
    let n = grid.layer_count();
    let live = |z: usize| !grid.layer_range(z).is_empty();
    let before = |z: usize, a: usize| live(a) && grid.layer_colour(a) < grid.layer_colour(z);
    let count = |z: usize| {
        let w = grid.adjacent_layers(z).into_iter().flatten();
        w.filter(|&a| before(z, a)).count() as u32
    };
    let waits = (0..n).map(|z| AtomicU32::new(count(z))).collect();
    let schedule = &Schedule {
        grid,
        waits,
        run: &run,
    };
    // The layers that wait for none, from the counts as they start, not the live ones: a
    // layer started here may already have finished and started a layer further on
    // (whose live count is then 0), which must not be started twice.
    let mut ready: Vec<usize> = (0..n).filter(|&z| live(z) && count(z) == 0).collect();
    // Largest first for every thread: the layers that the others wait for are the big
    // ones. This thread takes the last spawned first and a thief the first spawned, so
    // the largest, the third largest, ... are spawned first and the second largest last.
    ready.sort_by_key(|&z| std::cmp::Reverse(grid.layer_range(z).len()));
    let m = ready.len();
    rayon::scope(|scope| {
        for k in (0..m).step_by(2).chain((1..m).step_by(2).rev()) {
            let z = ready[k];
            scope.spawn(move |scope| schedule.go(scope, z));
            // Tests widen the window in which a started layer finishes before the loop
            // goes on (`quick_layers_run_once_each`).
            #[cfg(test)]
            std::thread::sleep(std::time::Duration::from_micros(20));
        }
    });
}

/// The layers' dependencies while they run.
struct Schedule<'a, F> {
    grid: &'a Grid,
    /// How many adjacent layers of a lower colour have still to run before layer `z`.
    waits: Vec<AtomicU32>,
    run: &'a F,
}

impl<'a, F: Fn(usize) + Sync> Schedule<'a, F> {
    /// Runs layer `z`, then starts each adjacent layer of a higher colour that no longer
    /// waits for another.
    fn go(&'a self, scope: &rayon::Scope<'a>, z: usize) {
        (self.run)(z);
        let colour = self.grid.layer_colour(z);
        for a in self.grid.adjacent_layers(z).into_iter().flatten() {
            let after = !self.grid.layer_range(a).is_empty() && self.grid.layer_colour(a) > colour;
            // AcqRel: the last layer to finish before `a` publishes its writes to `a`'s task
            // (rayon's spawn synchronises too).
            if after && self.waits[a].fetch_sub(1, Ordering::AcqRel) == 1 {
                scope.spawn(move |scope| self.go(scope, a));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3A;
    use std::sync::Mutex;

    /// Particles in layers 0-3, 5-9, 11 and the last of an `n`-layer grid (gaps: empty
    /// layers), unequal counts, on `threads` threads: every non-empty layer runs once, and
    /// of two adjacent layers the one of the lower colour ends before the other starts.
    fn check(periodic: bool, n: usize, threads: usize) {
        let cell = 0.1;
        let layers = [0usize, 1, 2, 3, 5, 6, 7, 8, 9, 11, n - 1];
        let mut x = Vec::new();
        for (k, &z) in layers.iter().enumerate() {
            for i in 0..(3 + 7 * k % 11) {
                x.push(Vec3A::new(
                    0.05 + 0.01 * i as f32,
                    0.05,
                    (z as f32 + 0.5) * cell,
                ));
            }
        }
        let max = Vec3A::new(1.0, 1.0, n as f32 * cell);
        let mut grid =
            Grid::with_periodic(Vec3A::ZERO, max, cell, x.len(), [false, false, periodic]);
        grid.sort(&x).unwrap();
        let log = Mutex::new(Vec::new());
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            run_layers(&grid, |z| {
                log.lock().unwrap().push((z, true));
                std::thread::sleep(std::time::Duration::from_micros(200 * (z as u64 % 3)));
                log.lock().unwrap().push((z, false));
            })
        });
        let log = log.into_inner().unwrap();
        let at = |z: usize, start: bool| log.iter().position(|&e| e == (z, start));
        let mut ran: Vec<usize> = log.iter().filter(|e| e.1).map(|e| e.0).collect();
        ran.sort();
        assert_eq!(
            ran, layers,
            "periodic {periodic}, {n} layers, {threads} threads"
        );
        if periodic {
            assert_eq!(grid.layer_count(), n);
        }
        for &z in &layers {
            for a in grid.adjacent_layers(z).into_iter().flatten() {
                if layers.contains(&a) && grid.layer_colour(a) < grid.layer_colour(z) {
                    assert!(at(a, false) < at(z, true), "layer {a} before {z}: {log:?}");
                }
            }
        }
    }

    /// Layers with no work, many times over: a layer that a finished one makes ready
    /// while the first layers are still being started must not be started twice. The
    /// starting loop once read the live wait counts and started such a layer again, so
    /// its pairs were added twice: `scenes/poiseuille.toml` (periodic z) gave different
    /// frames from one 2-thread run to the next. With the loop's test-only delay this
    /// failed in the first round on that rule ("layer 1 ran 2 times").
    #[test]
    fn quick_layers_run_once_each() {
        let cell = 0.1;
        // Odd periodic counts have a layer of colour 1 that waits only for a layer
        // started before it (its other neighbour has colour 2): the case that raced.
        for (n, periodic) in [(3usize, true), (13, true), (14, true), (14, false)] {
            let x: Vec<Vec3A> = (0..n)
                .map(|z| Vec3A::new(0.05, 0.05, (z as f32 + 0.5) * cell))
                .collect();
            let max = Vec3A::new(1.0, 1.0, n as f32 * cell);
            let mut grid =
                Grid::with_periodic(Vec3A::ZERO, max, cell, x.len(), [false, false, periodic]);
            grid.sort(&x).unwrap();
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(4)
                .build()
                .unwrap();
            for round in 0..2000 {
                let runs: Vec<AtomicU32> = (0..n).map(|_| AtomicU32::new(0)).collect();
                pool.install(|| {
                    run_layers(&grid, |z| {
                        runs[z].fetch_add(1, Ordering::Relaxed);
                    })
                });
                for (z, r) in runs.iter().enumerate() {
                    let r = r.load(Ordering::Relaxed);
                    assert_eq!(
                        r, 1,
                        "round {round}, periodic {periodic}: layer {z} ran {r} times"
                    );
                }
            }
        }
    }

    #[test]
    fn adjacent_layers_run_in_colour_order_and_every_layer_once() {
        for threads in [1, 2, 4] {
            check(false, 14, threads);
            check(true, 14, threads);
            // Three colours: the last of an odd count along a periodic z.
            check(true, 13, threads);
        }
    }
}
