//! Issue 15: a simulation put into the state of another continues exactly as the other
//! does, bit for bit (the reference is the uninterrupted run itself, which is independent
//! of the restore path: a restore that dropped or reordered anything shows as a difference).

use glam::DVec3;
use ooze_sim::{InitialState, RestoreError, Simulation, Snapshot};
use ooze_sim::{PressureSolver, SimConfig};

mod common;
use common::config;

fn lattice(lo: [f64; 3], hi: [f64; 3], dx: f64) -> Vec<DVec3> {
    let mut out = Vec::new();
    let n = |a: usize| ((hi[a] - lo[a]) / dx).round() as usize;
    for k in 0..n(2) {
        for j in 0..n(1) {
            for i in 0..n(0) {
                out.push(DVec3::new(
                    lo[0] + (i as f64 + 0.5) * dx,
                    lo[1] + (j as f64 + 0.5) * dx,
                    lo[2] + (k as f64 + 0.5) * dx,
                ));
            }
        }
    }
    out
}

/// Every term on, gravity, a floor with friction, a moving wall of wall particles.
fn scene() -> (SimConfig, InitialState) {
    let mut cfg = config(50.0, 2.0, 0.5);
    cfg.material.yield_strain = 0.01;
    cfg.domain.gravity = [0.0, -9.81, 0.0];
    cfg.domain.floor = true;
    cfg.domain.friction = 0.5;
    cfg.domain.min = [-1.0, 0.0, -1.0];
    cfg.domain.max = [1.0, 2.0, 1.0];
    let positions = lattice([-0.3, 0.4, -0.3], [0.3, 1.0, 0.3], 0.1);
    // A spinning start, so every array moves.
    let velocities = positions
        .iter()
        .map(|x| DVec3::new(-x.z, 0.0, x.x) * 2.0)
        .collect();
    let wall = lattice([-0.8, 0.0, -0.8], [-0.5, 0.3, 0.8], 0.1);
    let initial = InitialState {
        positions,
        velocities,
        wall_velocities: vec![DVec3::new(0.0, 0.0, 0.3); wall.len()],
        wall_positions: wall,
        ..Default::default()
    };
    (cfg, initial)
}

fn bits(s: &Snapshot) -> Vec<u32> {
    let mut out = vec![s.time.to_bits() as u32, (s.time.to_bits() >> 32) as u32];
    for i in 0..s.positions.len() {
        out.extend(s.positions[i].map(f32::to_bits));
        out.extend(s.velocities[i].map(f32::to_bits));
        out.push(s.densities[i].to_bits());
        out.push(s.strain[i].to_bits());
    }
    out
}

fn assert_same(a: &Simulation, b: &Simulation, f: usize) {
    let (x, y) = (bits(&a.snapshot()), bits(&b.snapshot()));
    let diff = x.iter().zip(&y).filter(|(a, b)| a != b).count();
    assert_eq!(
        diff,
        0,
        "frame {f}: {diff} of {} values differ (steps {} and {}, times {} and {})",
        x.len(),
        a.steps(),
        b.steps(),
        a.time(),
        b.time()
    );
}

#[test]
fn a_restored_simulation_continues_bit_for_bit() {
    let (cfg, initial) = scene();
    let mut whole = Simulation::new(cfg.clone(), initial.clone()).unwrap();
    let mut first = Simulation::new(cfg.clone(), initial.clone()).unwrap();
    let mut frames = Vec::new();
    for f in 1..=6 {
        whole.advance_to(f as f64 * 0.02, |_| {}).unwrap();
        frames.push(bits(&whole.snapshot()));
    }
    // Interrupted after frame 2 and after a step that lands nowhere in particular.
    first.advance_to(0.04, |_| {}).unwrap();
    let (dt, _) = first.next_dt();
    first.step_by(0.37 * dt).unwrap();
    let odd = first.state();
    let mut second = Simulation::restore(cfg.clone(), initial.clone(), first.state()).unwrap();
    assert_eq!(second.state(), first.state());
    for f in 3..=6 {
        second.advance_to(f as f64 * 0.02, |_| {}).unwrap();
        first.advance_to(f as f64 * 0.02, |_| {}).unwrap();
        assert_same(&second, &first, f);
    }
    assert_eq!(second.state(), first.state());
    assert_eq!(second.dt_stats(), first.dt_stats());
    // And from a frame boundary, against the uninterrupted run.
    // (Frame by frame, as the run lands on each: the landing steps are part of the path.)
    let mut at_frame = Simulation::new(cfg.clone(), initial.clone()).unwrap();
    at_frame.advance_to(0.02, |_| {}).unwrap();
    at_frame.advance_to(0.04, |_| {}).unwrap();
    let mut resumed = Simulation::restore(cfg.clone(), initial.clone(), at_frame.state()).unwrap();
    for f in 3..=6 {
        resumed.advance_to(f as f64 * 0.02, |_| {}).unwrap();
        let got = bits(&resumed.snapshot());
        let diff = got
            .iter()
            .zip(&frames[f - 1])
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(diff, 0, "frame {f}: {diff} of {} values differ", got.len());
    }
    assert_eq!(resumed.steps(), whole.steps());
    assert!(odd.step > 0 && odd.particles.eps_e.len() == odd.particles.len());
    // The Verlet skin is on: the run sorted at some steps and not at others, and the
    // state carries the positions of its last sort.
    assert!(
        whole.sorts() > 2 && whole.sorts() < whole.steps(),
        "{} sorts",
        whole.sorts()
    );
    assert_eq!(odd.reference.len(), odd.particles.len());
}

/// Issue 11: the same with DFSPH, whose step reads the grid, alpha and the neighbours of
/// the current positions (a restore that left them at the initial ones differs at once).
#[test]
fn a_restored_dfsph_simulation_continues_bit_for_bit() {
    let (mut cfg, initial) = scene();
    cfg.solver.pressure = PressureSolver::DivergenceFree;
    let mut whole = Simulation::new(cfg.clone(), initial.clone()).unwrap();
    let mut first = Simulation::new(cfg.clone(), initial.clone()).unwrap();
    first.advance_to(0.04, |_| {}).unwrap();
    whole.advance_to(0.04, |_| {}).unwrap();
    let mut second = Simulation::restore(cfg, initial, first.state()).unwrap();
    for f in 3..=6 {
        second.advance_to(f as f64 * 0.02, |_| {}).unwrap();
        whole.advance_to(f as f64 * 0.02, |_| {}).unwrap();
        assert_same(&second, &whole, f);
    }
    assert_eq!(second.steps(), whole.steps());
    // The solver's statistics carry too: run.json's totals and warnings of a resumed run
    // are the uninterrupted run's (the totals count every step from the start).
    let totals = whole.solver_totals().unwrap();
    assert_eq!(second.solver_totals(), Some(totals));
    assert_eq!(totals.steps, whole.steps());
    assert_eq!(second.solver_warnings(), whole.solver_warnings());
    assert_eq!(second.take_solver_frame(), whole.take_solver_frame());
}

#[test]
fn a_state_of_another_scene_is_refused() {
    let (cfg, initial) = scene();
    let sim = Simulation::new(cfg.clone(), initial.clone()).unwrap();
    let mut state = sim.state();
    let mut fewer = initial.clone();
    fewer.positions.pop();
    fewer.velocities.pop();
    let err = Simulation::restore(cfg.clone(), fewer, state.clone())
        .err()
        .unwrap();
    assert!(matches!(err, RestoreError::Mismatch(_)), "{err}");
    state.particles.id[0] = state.particles.id[1];
    let err = Simulation::restore(cfg, initial, state).err().unwrap();
    assert!(err.to_string().contains("repeated"), "{err}");
}
