//! Stability at extreme parameters (issue 5's matrix, from issue 2's scene machinery):
//! short sphere drops with each extreme alone, plus the all-stiff and all-soft corners, at
//! a tenth of the paper's particles. Each run must complete with no NaN, no particle below
//! the floor, and kinetic + gravitational energy never above 1.01 times its initial value.
//! And the degenerate particle sets: one, two, two at the same place, one on the floor.
//! Every row takes `scenes/sphere_drop_b.toml`'s `time.cfl` (1.0, the paper scenes' value;
//! docs/tradeoff.md, "The Courant number") unless it sets its own.

use crate::util::root;
use glam::DVec3;
use ooze_pipeline::Scene;
use ooze_sim::{DtLimit, DtStats, InitialState, SimConfig, Simulation, UnstableDt};

/// Runs `cfg` from `initial` to `end` (s), checking the invariants at 30 frames per second;
/// returns the time-step statistics (printed with --nocapture).
fn check_stable(name: &str, cfg: SimConfig, initial: InitialState, end: f64) -> DtStats {
    let mut sim = Simulation::new(cfg, initial).unwrap_or_else(|e| panic!("{name}: {e}"));
    let energy = |s: &Simulation| {
        let st = s.stats();
        st.kinetic + st.potential
    };
    let e0 = energy(&sim);
    let frames = (end * 30.0).round() as u32;
    for f in 1..=frames {
        sim.advance_to(f as f64 / 30.0, |_| {})
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let st = sim.stats();
        assert!(
            st.bbox_min[1] >= 0.0,
            "{name}: particle below the floor at t = {}",
            sim.time()
        );
        let e = energy(&sim);
        assert!(
            e.is_finite() && e <= e0 + 0.01 * e0.abs().max(1e-12),
            "{name}: energy {e} above 1.01 x {e0} at t = {}",
            sim.time()
        );
    }
    let dt = sim.dt_stats().clone();
    eprintln!(
        "{name}: {} steps, dt {:.3e}..{:.3e} s, set by {:?}",
        dt.steps, dt.min, dt.max, dt.limited_by
    );
    dt
}

fn sphere_drop(edit: impl Fn(&mut SimConfig)) -> (SimConfig, InitialState) {
    let scene = Scene::load(&root().join("scenes/sphere_drop_b.toml"), Some(0.1)).unwrap();
    let mut cfg = scene.file.sim_config();
    edit(&mut cfg);
    (cfg, scene.initial_state())
}

type Edit = fn(&mut SimConfig);

fn run_cases(cases: &[(&str, Edit)]) -> Vec<DtStats> {
    cases
        .iter()
        .map(|(name, edit)| {
            let (cfg, initial) = sphere_drop(edit);
            check_stable(name, cfg, initial, 0.5)
        })
        .collect()
}

/// The matrix's rows (issue 11), with DFSPH: each runs 0.5 s with no particle below the
/// floor and finite energies, or stops with the simulator's error (named step, particle,
/// quantity). Prints each row's outcome and the solves' iterations.
fn run_cases_dfsph(cases: &[(&str, Edit)]) {
    for (name, edit) in cases {
        let (mut cfg, initial) = sphere_drop(edit);
        cfg.solver.pressure = ooze_sim::PressureSolver::DivergenceFree;
        let mut sim = match Simulation::new(cfg, initial) {
            Ok(sim) => sim,
            Err(e) => {
                eprintln!("DFSPH {name}: stopped at the start: {e}");
                continue;
            }
        };
        let mut outcome = String::from("completed");
        for f in 1..=15 {
            if let Err(e) = sim.advance_to(f as f64 / 30.0, |_| {}) {
                let msg = e.to_string();
                assert!(msg.starts_with("step "), "{name}: {msg}");
                outcome = format!("stopped: {msg}");
                break;
            }
            let st = sim.stats();
            assert!(st.bbox_min[1] >= 0.0, "{name}: particle below the floor");
            assert!(st.kinetic.is_finite() && st.potential.is_finite(), "{name}");
        }
        let t = sim.solver_totals().cloned().unwrap_or_default();
        eprintln!(
            "DFSPH {name}: {outcome}; {} steps, {:.1} density and {:.1} divergence iterations per step, {} warnings",
            t.steps,
            t.density_iterations as f64 / t.steps.max(1) as f64,
            t.divergence_iterations as f64 / t.steps.max(1) as f64,
            sim.solver_warnings().len()
        );
    }
}

const MATERIAL_ROWS: [(&str, Edit); 13] = [
    ("mu = 0", |c| c.material.mu = 0.0),
    ("mu = 1e4", |c| c.material.mu = 1e4),
    ("k = 0", |c| c.material.k = 0.0),
    ("k = 1e3", |c| c.material.k = 1e3),
    ("D = 0", |c| c.material.yield_strain = 0.0),
    ("D = 1e3", |c| c.material.yield_strain = 1e3),
    ("nu = 0", |c| c.material.nu = 0.0),
    ("n = 0.1", |c| c.material.power_index = 0.1),
    ("n = 1", |c| c.material.power_index = 1.0),
    ("n = 2", |c| c.material.power_index = 2.0),
    ("J = 0", |c| c.material.jump_number = 0.0),
    ("nu = 1e3", |c| c.material.nu = 1e3),
    ("J = 1e3", |c| c.material.jump_number = 1e3),
];

#[test]
fn extreme_rows_with_dfsph_complete_or_stop_cleanly() {
    // Not the nu = 1e3 rows: the viscous bound (the same for both solvers) holds dt at
    // 13 us there, 37,455 steps each, which was 90% of this test's time; the weakly
    // compressible matrix runs them.
    let rows: Vec<(&str, Edit)> = MATERIAL_ROWS
        .into_iter()
        .filter(|(name, _)| *name != "nu = 1e3")
        .collect();
    run_cases_dfsph(&rows);
    run_cases_dfsph(&[
        ("h = 1.0 dx", |c| c.particles.smoothing_ratio = 1.0),
        ("h = 2.0 dx", |c| c.particles.smoothing_ratio = 2.0),
        ("all soft", |c| {
            c.material.mu = 0.0;
            c.material.nu = 0.0;
            c.material.k = 1e3;
        }),
    ]);
}

#[test]
fn extreme_material_parameters_stay_stable() {
    run_cases(&[
        ("mu = 0", |c| c.material.mu = 0.0),
        ("mu = 1e4", |c| c.material.mu = 1e4),
        ("k = 0", |c| c.material.k = 0.0),
        ("k = 1e3", |c| c.material.k = 1e3),
        ("D = 0", |c| c.material.yield_strain = 0.0),
        ("D = 1e3", |c| c.material.yield_strain = 1e3),
        ("nu = 0", |c| c.material.nu = 0.0),
        ("n = 0.1", |c| c.material.power_index = 0.1),
        ("n = 1", |c| c.material.power_index = 1.0),
        ("n = 2", |c| c.material.power_index = 2.0),
        ("J = 0", |c| c.material.jump_number = 0.0),
    ]);
}

#[test]
fn extreme_viscosity_and_jump_number_stay_stable() {
    run_cases(&[
        ("nu = 1e3", |c| c.material.nu = 1e3),
        ("J = 1e3", |c| c.material.jump_number = 1e3),
    ]);
}

#[test]
fn extreme_discretisation_and_corners_stay_stable() {
    // The impact speed is 4.43 m/s (scenes/README.md).
    run_cases(&[
        ("c = 5 x impact", |c| c.material.sound_speed = 5.0 * 4.43),
        ("c = 100 x impact", |c| {
            c.material.sound_speed = 100.0 * 4.43
        }),
        ("h = 1.0 dx", |c| c.particles.smoothing_ratio = 1.0),
        ("h = 2.0 dx", |c| c.particles.smoothing_ratio = 2.0),
        ("all soft", |c| {
            c.material.mu = 0.0;
            c.material.nu = 0.0;
            c.material.k = 1e3;
        }),
        ("all stiff", |c| {
            c.material.mu = 1e4;
            c.material.k = 0.0;
            c.material.yield_strain = 1e3;
            c.material.nu = 1e3;
        }),
    ]);
}

/// docs/timestep.md's coupled condition b <= (2 - k dt)(2 - g): the rows where k dt = 1
/// binds, and where the CFL, viscous and plastic bounds coincide (h = 0.327 m at a tenth of
/// the particles: at cfl = 0.25, k = 2.4e3 and nu = 32 put cfl h / c_eff, 1 / k and
/// 0.125 h^2 / nu all at 4.2e-4 s at rest; at cfl = 1 and c = 22 m/s, k = 146 and nu = 1.95
/// put them at 6.9e-3 s). The other rows take the scene's cfl (1.0 since the Courant number
/// study, docs/tradeoff.md).
#[test]
fn the_plastic_bound_and_the_coupled_bounds_stay_stable() {
    let stats = run_cases(&[
        ("k dt = 1: k = 1e4, D = 0", |c| {
            c.material.k = 1e4;
            c.material.yield_strain = 0.0;
        }),
        ("k dt = 1: k = 1e4, n = 2", |c| {
            c.material.k = 1e4;
            c.material.power_index = 2.0;
        }),
        ("bounds coincide: k = 2.4e3, nu = 32, D = 0", |c| {
            // At the library default, not the paper scene's cfl = 1 (where 1/k alone binds).
            c.time.cfl = 0.25;
            c.material.k = 2.4e3;
            c.material.nu = 32.0;
            c.material.yield_strain = 0.0;
        }),
        (
            "bounds coincide at cfl = 1: k = 146, nu = 1.95, c = 5 x impact, D = 0",
            |c| {
                c.time.cfl = 1.0;
                c.material.k = 146.0;
                c.material.nu = 1.95;
                c.material.sound_speed = 5.0 * 4.43;
                c.material.yield_strain = 0.0;
            },
        ),
        ("nu = 0, mu = 1e4, D = 0, c = 5 x impact", |c| {
            c.material.nu = 0.0;
            c.material.mu = 1e4;
            c.material.yield_strain = 0.0;
            c.material.sound_speed = 5.0 * 4.43;
        }),
    ]);
    // The rows test what they name: k dt = 1 sets the step in the first two, and the
    // plastic or the viscous bound sets some steps where the bounds coincide.
    let by = |s: &DtStats, l: DtLimit| s.limited_by.get(&l).copied().unwrap_or(0);
    for s in &stats[..2] {
        assert!(by(s, DtLimit::Plastic) > s.steps / 2, "{s:?}");
    }
    for s in &stats[2..4] {
        assert!(
            by(s, DtLimit::Plastic) + by(s, DtLimit::Viscous) > 0,
            "{s:?}"
        );
    }
}

fn at(points: &[[f64; 3]]) -> InitialState {
    let positions: Vec<DVec3> = points.iter().map(|&p| DVec3::from(p)).collect();
    InitialState {
        velocities: vec![DVec3::ZERO; positions.len()],
        positions,
        ..Default::default()
    }
}

#[test]
fn degenerate_particle_sets_stay_stable() {
    let (cfg, _) = sphere_drop(|_| {});
    check_stable("one particle", cfg.clone(), at(&[[0.0, 1.0, 0.0]]), 1.0);
    check_stable(
        "two particles",
        cfg.clone(),
        at(&[[0.0, 1.0, 0.0], [0.1, 1.05, 0.0]]),
        1.0,
    );
    check_stable(
        "two at the same place",
        cfg.clone(),
        at(&[[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]]),
        1.0,
    );
    check_stable("one exactly on the floor", cfg, at(&[[0.0, 0.0, 0.0]]), 0.5);
}

#[test]
fn a_fixed_step_above_the_stable_limit_is_an_error_or_adapts() {
    let (mut cfg, initial) = sphere_drop(|_| {});
    cfg.time.dt = Some(0.01);
    let err = Simulation::new(cfg.clone(), initial.clone())
        .err()
        .expect("dt = 0.01 s is unstable");
    assert!(
        err.to_string().contains("time.dt = 0.01 s exceeds the"),
        "{err}"
    );
    cfg.time.on_unstable_dt = UnstableDt::Adapt;
    let mut sim = Simulation::new(cfg, initial).unwrap();
    sim.advance_to(0.05, |_| {}).unwrap();
    assert!(
        sim.dt_stats().max < 0.01,
        "the adaptive step took over: max dt {}",
        sim.dt_stats().max
    );
}
