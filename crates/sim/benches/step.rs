//! One full time step of the sphere drop (scene `sphere_drop_b`, built here in code) at
//! 2.6k, ~100k and ~1M particles, and of its Newtonian variant (mu = k = 0), which skips
//! the strain storage and the elastic/viscoplastic sums.
//!
//! `cargo bench -p ooze-sim --bench step` (set RAYON_NUM_THREADS=1 for one thread).
//! `OOZE_BENCH_SIZES=1,40` limits the resolutions (particle-count multipliers).
//! Prints neighbours per particle so pair evaluations per second can be derived:
//! pairs/s = particles * neighbours * 2 passes / (time per step).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use ooze_sim::sphere_drop;
use ooze_sim::Simulation;
use std::time::Duration;

fn bench_step(c: &mut Criterion) {
    // The calling thread joins the pool (RAYON_NUM_THREADS threads in all), as `ooze run`
    // steps on one of its pool's threads: a step then keeps the others awake
    // (`warm.rs`), which it cannot do for a caller outside the pool.
    let _pool = rayon::ThreadPoolBuilder::new()
        .use_current_thread()
        .build()
        .expect("the bench's thread pool");
    let sizes: Vec<f64> = std::env::var("OOZE_BENCH_SIZES")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![1.0, 40.0, 400.0]);
    let mut group = c.benchmark_group("step");
    group
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4))
        .sample_size(10);
    for &res in &sizes {
        for (label, mu, k) in [("unified", 100.0, 1.0), ("newtonian", 0.0, 0.0)] {
            let (cfg, initial) = sphere_drop(mu, k, res);
            let mut sim = Simulation::new(cfg, initial).expect("bench scene");
            let n = sim.len();
            // Fall a little so the state is not the perfect lattice.
            for _ in 0..5 {
                let (dt, _) = sim.next_dt();
                sim.step_by(dt).unwrap();
            }
            let nb = sim.mean_neighbors();
            eprintln!(
                "step/{label}/{n}: {n} particles, {nb:.1} neighbours per particle, {} threads",
                rayon::current_num_threads()
            );
            group.throughput(Throughput::Elements(n as u64));
            group.bench_function(BenchmarkId::new(label, n), |b| {
                b.iter(|| {
                    let (dt, _) = sim.next_dt();
                    sim.step_by(dt).unwrap();
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
