//! Keeping the pool's other threads awake through a step ([`KeepWarm`]).
//!
//! A step is a dozen short parallel regions with serial work between them (the kick, the
//! sort's bookkeeping, the constitutive update at small sizes). Rayon puts an idle thread
//! to sleep after a few dozen microseconds of finding no work, and waking it costs more:
//! measured on the 2-core development machine (a KVM guest), a `join` of two 20 us halves
//! took 53 us after a serial gap of 20 us or more (22 us right after another join). At
//! 2.6k particles, where a pass is ~0.3 ms, two threads then ran the step only 1.1x
//! faster than one. So each step keeps the other threads spinning on
//! [`rayon::yield_now`], which runs any work the step makes available the moment it
//! appears, and lets them go back to rayon's own idle loop (and sleep) when the step
//! ends. Scheduling only: the work and its order, hence the results, are unchanged.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// While alive, the other threads of the current rayon pool look for work without
/// sleeping; they stop when it is dropped. Does nothing outside a pool's thread (the
/// caller is then not part of the pool whose threads would spin) or with one thread.
pub(crate) struct KeepWarm(Option<Arc<AtomicBool>>);

/// Idle rounds (no work found) between two `std::thread::yield_now` calls, so a spinning
/// thread gives its core up to other processes on a loaded machine now and then.
const ROUNDS_PER_OS_YIELD: u32 = 64;

/// Threads inside the spin loop now (for the tests).
#[cfg(test)]
static SPINNING: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

impl KeepWarm {
    pub(crate) fn start() -> KeepWarm {
        let Some(me) = rayon::current_thread_index() else {
            return KeepWarm(None);
        };
        if rayon::current_num_threads() < 2 {
            return KeepWarm(None);
        }
        let done = Arc::new(AtomicBool::new(false));
        let flag = done.clone();
        rayon::spawn_broadcast(move |ctx| {
            if ctx.index() == me {
                return;
            }
            #[cfg(test)]
            SPINNING.fetch_add(1, Ordering::SeqCst);
            let mut idle = 0u32;
            while !flag.load(Ordering::Acquire) {
                if rayon::yield_now() == Some(rayon::Yield::Executed) {
                    idle = 0;
                    continue;
                }
                idle += 1;
                if idle.is_multiple_of(ROUNDS_PER_OS_YIELD) {
                    std::thread::yield_now();
                } else {
                    std::hint::spin_loop();
                }
            }
            #[cfg(test)]
            SPINNING.fetch_sub(1, Ordering::SeqCst);
        });
        KeepWarm(Some(done))
    }
}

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

    /// Inside a 2-thread pool the other thread spins while a guard lives, runs the work
    /// given meanwhile, and leaves the spin loop when the guard drops (a watchdog turns
    /// a hang into a failure).
    #[test]
    fn the_other_threads_are_released() {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(2)
                .build()
                .unwrap();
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
            let left = SPINNING.load(Ordering::SeqCst);
            tx.send((sums, seen, left)).unwrap();
        });
        let (sums, seen, left) = rx
            .recv_timeout(Duration::from_secs(20))
            .expect("the pool hung");
        assert_eq!(left, 0, "threads left spinning");
        assert_eq!(sums, (0..200u64).map(|r| 3 * r).collect::<Vec<_>>());
        assert_eq!(seen, vec![0, 1]);
        // Outside a pool's thread it does nothing.
        assert!(KeepWarm::start().0.is_none());
    }
}
