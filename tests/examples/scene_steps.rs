//! A scene's simulation alone, with no file output: the steps of `ooze run SCENE
//! --no-mesh --no-render` without the frames, checkpoints and run.json, so that the
//! difference to `ooze run` is what the output costs (docs/tradeoff.md, "Fifth round").
//!
//! usage: scene_steps SCENE.toml [--until T]   (threads: RAYON_NUM_THREADS)
//! Prints one line: particles, steps, sorts (neighbour-list builds), wall s, ms/step,
//! simulated s per wall s.

use ooze_pipeline::Scene;
use ooze_sim::Simulation;
use std::path::Path;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .expect("usage: scene_steps SCENE.toml [--until T]");
    let until = match args.get(2).map(String::as_str) {
        Some("--until") => Some(args[3].parse::<f64>().expect("--until T: a number")),
        _ => None,
    };
    let scene = Scene::load(Path::new(path), None).expect("scene");
    let end = until.unwrap_or(scene.file.time.end);
    let fps = scene.file.time.fps;
    let mut sim = Simulation::new(scene.file.sim_config(), scene.initial_state()).expect("sim");
    let start = Instant::now();
    // Frame by frame, as `ooze run` lands on each frame's time.
    let frames = (end * fps + 1e-9).floor() as u32;
    for f in 1..=frames {
        sim.advance_to(f as f64 / fps, |_| {}).expect("step");
    }
    let wall = start.elapsed().as_secs_f64();
    let steps = sim.steps();
    println!(
        "particles {} steps {steps} sorts {} wall_s {wall:.3} ms_per_step {:.3} sim_s_per_wall_s {:.3}",
        sim.len(),
        sim.sorts(),
        1e3 * wall / steps as f64,
        sim.time() / wall
    );
}
