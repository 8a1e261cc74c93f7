//! Runs N steps of the built-in sphere drop and prints the wall time per step; for
//! profiling under `perf` or `valgrind --tool=callgrind`, where criterion's repetition
//! is in the way. `cargo run --release -p ooze-sim --example steps -- [steps] [resolution] [mu] [k]`
//!
//! With `OOZE_DUMP=FILE` it also writes the final positions (id order, one `x y z` line
//! per particle) and the simulated time, to compare two builds' trajectories.

fn main() {
    // The calling thread is one of the pool's (RAYON_NUM_THREADS of them), so that with
    // one thread callgrind's --toggle-collect=ooze_sim::passes::rates sees the pass's work.
    let pool = rayon::ThreadPoolBuilder::new()
        .use_current_thread()
        .build()
        .unwrap();
    pool.install(main2);
}

fn main2() {
    let arg = |i: usize, default: f64| {
        std::env::args()
            .nth(i)
            .and_then(|s| s.parse().ok())
            .unwrap_or(default)
    };
    let (steps, res, mu, k) = (
        arg(1, 300.0) as usize,
        arg(2, 1.0),
        arg(3, 100.0),
        arg(4, 1.0),
    );
    let (cfg, initial) = ooze_sim::sphere_drop(mu, k, res);
    let mut sim = ooze_sim::Simulation::new(cfg, initial).expect("preset scene");
    let start = std::time::Instant::now();
    for _ in 0..steps {
        let (dt, _) = sim.next_dt();
        sim.step_by(dt).expect("step");
    }
    let wall = start.elapsed().as_secs_f64();
    println!(
        "{} particles, {steps} steps, {:.3} ms/step, {} sorts, {:.0} B/particle held",
        sim.len(),
        1e3 * wall / steps as f64,
        sim.sorts(),
        sim.memory_bytes() as f64 / sim.len() as f64
    );
    if let Ok(path) = std::env::var("OOZE_DUMP") {
        let snap = sim.snapshot();
        let mut out = format!("# t = {}\n", snap.time);
        for x in &snap.positions {
            out += &format!("{} {} {}\n", x[0], x[1], x[2]);
        }
        std::fs::write(&path, out).expect("write OOZE_DUMP");
    }
}
