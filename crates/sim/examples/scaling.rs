//! Cost against particle count: the built-in sphere drop (`scenes/sphere_drop_b.toml`) at
//! several resolutions, a few timed steps each after one untimed warm-up step, with the
//! simulation's memory (`Simulation::memory_bytes`) and least-squares exponents of
//! time-per-step and memory against N on log-log axes.
//!
//! `cargo run --release -p ooze-sim --example scaling -- [steps] [resolution ...]`
//! (default: 3 steps at resolutions 4 16 64 128 385, about 10k to 1M particles).
//! Set RAYON_NUM_THREADS to fix the thread count.

use std::time::Instant;

/// Least-squares slope and intercept of y against x.
fn fit(xs: &[f64], ys: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
    let sxy: f64 = xs.iter().zip(ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
    let b = sxy / sxx;
    (b, my - b * mx)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let steps: usize = args.first().and_then(|s| s.parse().ok()).unwrap_or(3);
    let mut resolutions: Vec<f64> = args.iter().skip(1).filter_map(|s| s.parse().ok()).collect();
    if resolutions.is_empty() {
        resolutions = vec![4.0, 16.0, 64.0, 128.0, 385.0];
    }
    println!(
        "threads {}, {steps} timed steps per size",
        rayon::current_num_threads()
    );
    println!("| resolution | particles | set-up (s) | ms/step | ns/(particle step) | memory (MiB) | bytes/particle | mean neighbours |");
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|");
    let (mut ln_n, mut ln_t, mut ln_m) = (Vec::new(), Vec::new(), Vec::new());
    for &res in &resolutions {
        let t0 = Instant::now();
        let (cfg, initial) = ooze_sim::sphere_drop(100.0, 1.0, res);
        let mut sim = ooze_sim::Simulation::new(cfg, initial).expect("preset scene");
        let (dt, _) = sim.next_dt();
        sim.step_by(dt).expect("warm-up step");
        let setup = t0.elapsed().as_secs_f64();
        let start = Instant::now();
        for _ in 0..steps {
            let (dt, _) = sim.next_dt();
            sim.step_by(dt).expect("step");
        }
        let per_step = start.elapsed().as_secs_f64() / steps as f64;
        let n = sim.len();
        let mem = sim.memory_bytes();
        println!(
            "| {res} | {n} | {setup:.2} | {:.2} | {:.0} | {:.1} | {:.0} | {:.1} |",
            1e3 * per_step,
            1e9 * per_step / n as f64,
            mem as f64 / f64::from(1u32 << 20),
            mem as f64 / n as f64,
            sim.mean_neighbors()
        );
        ln_n.push((n as f64).ln());
        ln_t.push(per_step.ln());
        ln_m.push((mem as f64).ln());
    }
    if ln_n.len() >= 2 {
        let (bt, at) = fit(&ln_n, &ln_t);
        let (bm, am) = fit(&ln_n, &ln_m);
        println!();
        println!(
            "time per step ~ {:.3e} s * N^{bt:.3}; memory ~ {:.1} B * N^{bm:.3}",
            at.exp(),
            am.exp()
        );
    }
}
