//! Keeping the pool's other threads awake through a step ([`KeepWarm`]).
//!
//! A step is a dozen short parallel regions with serial work between them (the kick, the
//! sort's bookkeeping, the constitutive update at small sizes). Rayon puts an idle thread
//! to sleep after a few dozen microseconds of finding no work, and waking it costs more:
//! measured on the 2-core development machine (a KVM guest), a `join` of two 20 us halves
//! took 40 us after a serial gap of 20 us and 53 us after 50 us or more (22 us right
//! after another join). At 2.6k particles, where a pass is ~0.3 ms, two threads then ran
//! the step only 1.05-1.16x faster than one. So each step keeps the other threads spinning on
//! [`rayon::yield_now`], which runs any work the step makes available the moment it
//! appears, in jobs of [`CHUNK`] that hand over to each other, and lets them go back to
//! rayon's own idle loop (and sleep) when the step ends. Scheduling only: the work and
//! its order, hence the results, are unchanged.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// While alive, the other threads of the current rayon pool look for work without
/// sleeping; they stop when it is dropped. Does nothing outside a pool's thread (the
/// caller is then not part of the pool whose threads would spin), with one thread, or
/// with more than [`MAX_THREADS`].
pub(crate) struct KeepWarm(Option<Arc<AtomicBool>>);

/// How long one spin job looks for work before it hands over to the next. A job never
/// waits for anything, so it cannot hold up a job it runs inside of: a thread that
/// waits for a latch within some job (a join half) runs whatever job is pending, a spin
/// job too, and returns to its latch within this time. (A spin job that looped until the
/// step ended deadlocked the divergence-free solver: run inside a stolen job of the step,
/// it kept that job, hence the step, from finishing.)
const CHUNK: Duration = Duration::from_micros(20);

/// Pools larger than this are left to rayon's own idle loop: each hand-over is a
/// broadcast to every thread (rayon's only way to give a job to one thread), and the
/// threads' waits matter most when each has a large share of a short step.
const MAX_THREADS: usize = 4;

impl KeepWarm {
    pub(crate) fn start() -> KeepWarm {
        let Some(me) = rayon::current_thread_index() else {
            return KeepWarm(None);
        };
        let threads = rayon::current_num_threads();
        if !(2..=MAX_THREADS).contains(&threads) {
            return KeepWarm(None);
        }
        let done = Arc::new(AtomicBool::new(false));
        let flag = done.clone();
        rayon::spawn_broadcast(move |ctx| {
            if ctx.index() != me {
                spin(flag.clone(), ctx.index());
            }
        });
        KeepWarm(Some(done))
    }
}

/// Thread `target` looks for work for [`CHUNK`], running what it finds, then hands over
/// to a new job for itself, until `done`.
fn spin(done: Arc<AtomicBool>, target: usize) {
    #[cfg(test)]
    SPINNING.fetch_add(1, Ordering::SeqCst);
    let t = Instant::now();
    while !done.load(Ordering::Acquire) {
        if t.elapsed() >= CHUNK {
            rayon::spawn_broadcast(move |ctx| {
                if ctx.index() == target {
                    spin(done.clone(), target);
                }
            });
            break;
        }
        if rayon::yield_now() != Some(rayon::Yield::Executed) {
            std::hint::spin_loop();
        }
    }
    #[cfg(test)]
    SPINNING.fetch_sub(1, Ordering::SeqCst);
}

/// Spin jobs running now (for the tests).
#[cfg(test)]
static SPINNING: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

impl Drop for KeepWarm {
    fn drop(&mut self) {
        if let Some(done) = &self.0 {
            done.store(true, Ordering::Release);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    /// `f` on a 2-thread pool of its own, on a thread of its own, with a watchdog that
    /// turns a hang into a failure after `limit`.
    fn in_pool<T: Send + 'static>(
        limit: Duration,
        f: impl FnOnce(&rayon::ThreadPool) -> T + Send + 'static,
    ) -> T {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(2)
                .build()
                .unwrap();
            tx.send(f(&pool)).unwrap();
        });
        rx.recv_timeout(limit).expect("the pool hung")
    }

    /// Inside a 2-thread pool the other thread spins while a guard lives, runs the work
    /// given meanwhile, and leaves the spin loop when the guard drops (a watchdog turns
    /// a hang into a failure).
    #[test]
    fn the_other_threads_are_released() {
        let (sums, seen, left) = in_pool(Duration::from_secs(20), |pool| {
            let sums: Vec<u64> = pool.install(|| {
                (0..200u64)
                    .map(|round| {
                        let warm = KeepWarm::start();
                        assert!(warm.0.is_some());
                        let (a, b) = rayon::join(|| round, || 2 * round);
                        drop(warm);
                        a + b
                    })
                    .collect()
            });
            let seen: Vec<usize> = pool.broadcast(|ctx| ctx.index());
            // Every spin loop ends soon after its guard dropped.
            let t = std::time::Instant::now();
            while SPINNING.load(Ordering::SeqCst) > 0 && t.elapsed() < Duration::from_secs(5) {
                std::thread::sleep(Duration::from_millis(1));
            }
            (sums, seen, SPINNING.load(Ordering::SeqCst))
        });
        assert_eq!(left, 0, "threads left spinning");
        assert_eq!(sums, (0..200u64).map(|r| 3 * r).collect::<Vec<_>>());
        assert_eq!(seen, vec![0, 1]);
        // Outside a pool's thread it does nothing.
        assert!(KeepWarm::start().0.is_none());
    }

    /// Parallel loops of nested joins while the other thread spins: a thread waiting
    /// inside a stolen half runs pending jobs, a spin job among them, which must hand
    /// back. A spin job that looped until the guard dropped hung here (checked by
    /// setting `CHUNK` to an hour).
    #[test]
    fn nested_joins_finish_while_warm() {
        use rayon::prelude::*;
        let total = in_pool(Duration::from_secs(30), |pool| {
            pool.install(|| {
                (0..300u64)
                    .map(|round| {
                        let _warm = KeepWarm::start();
                        (0..4096usize)
                            .into_par_iter()
                            .with_max_len(16)
                            .map(|i| i as u64 ^ round)
                            .sum::<u64>()
                    })
                    .sum::<u64>()
            })
        });
        let want: u64 = (0..300u64)
            .map(|r| (0..4096u64).map(|i| i ^ r).sum::<u64>())
            .sum();
        assert_eq!(total, want);
    }
}
