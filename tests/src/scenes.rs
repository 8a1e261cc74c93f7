//! Every shipped scene parses, builds its particles, and runs 10 steps.

use crate::util::root;
use ooze_pipeline::Scene;
use ooze_sim::Simulation;

#[test]
fn every_shipped_scene_parses_and_runs_ten_steps() {
    let mut scenes: Vec<_> = std::fs::read_dir(root().join("scenes"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    scenes.sort();
    assert!(
        scenes.len() >= 5,
        "expected the five paper scenes, found {}",
        scenes.len()
    );
    for path in scenes {
        let scene =
            Scene::load(&path, None).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
        let mut sim = Simulation::new(scene.file.sim_config(), scene.initial_state()).unwrap();
        for _ in 0..10 {
            let (dt, _) = sim.next_dt();
            sim.step_by(dt)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        }
        let s = sim.stats();
        assert!(
            s.kinetic.is_finite() && s.bbox_min[1] >= 0.0,
            "{}: {s:?}",
            path.display()
        );
    }
}

/// The paper's particle counts: 2588 (sphere) and 2514 (bunny), within 2%.
#[test]
fn paper_scenes_have_the_papers_particle_counts() {
    for (name, want) in [
        ("sphere_drop_a", 2588.0),
        ("sphere_drop_b", 2588.0),
        ("sphere_drop_c", 2588.0),
        ("bunny_a", 2514.0),
        ("bunny_b", 2514.0),
    ] {
        let scene = Scene::load(&root().join(format!("scenes/{name}.toml")), None).unwrap();
        let n = scene.initial_state().positions.len() as f64;
        assert!(
            (n - want).abs() <= 0.02 * want,
            "{name}: {n} particles, paper {want}"
        );
    }
}

/// The resolution knob scales the particle count by the factor asked for.
#[test]
fn resolution_knob_scales_the_particle_count() {
    let path = root().join("scenes/sphere_drop_b.toml");
    let base = Scene::load(&path, None)
        .unwrap()
        .initial_state()
        .positions
        .len() as f64;
    for factor in [10.0, 100.0] {
        let n = Scene::load(&path, Some(factor))
            .unwrap()
            .initial_state()
            .positions
            .len() as f64;
        assert!(
            (n / base / factor - 1.0).abs() < 0.05,
            "x{factor}: {n} vs {base}"
        );
    }
    // 400x is estimated (not sampled) here: about a million particles.
    let big = Scene::load(&path, Some(400.0))
        .unwrap()
        .estimated_particles();
    assert!((big / base / 400.0 - 1.0).abs() < 0.05);
}

/// `[[wall]]` particles are sampled on the fluid's lattice, kept out of the frames and
/// the fluid count, and a scene with them runs.
#[test]
fn wall_particles_are_sampled_and_kept_out_of_the_frames() {
    let scene = Scene::load(&root().join("scenes/poiseuille.toml"), None).unwrap();
    let initial = scene.initial_state();
    // 0.4 x 1.0 x 0.4 m of fluid and two 0.4 x 0.15 x 0.4 m walls at dx = 0.05 m.
    assert_eq!(initial.positions.len(), 8 * 20 * 8);
    assert_eq!(initial.wall_positions.len(), 2 * 8 * 3 * 8);
    let mut sim = Simulation::new(scene.file.sim_config(), initial).unwrap();
    for _ in 0..10 {
        let (dt, _) = sim.next_dt();
        sim.step_by(dt).unwrap();
    }
    assert_eq!(sim.len(), 1280);
    assert_eq!(sim.wall_len(), 384);
    let snap = sim.snapshot();
    assert_eq!(snap.positions.len(), 1280);
    // Every fluid particle is still between the walls.
    assert!(snap.positions.iter().all(|x| x[1] > 0.0 && x[1] < 1.0));
}
