//! Physics checks of the simulator against exact answers (issue 2's acceptance list).

use glam::{DMat3, DVec3};
use ooze_sim::Body;
use ooze_sim::Sym3;
use ooze_sim::{Domain, SimConfig, ViscosityForm};
use ooze_sim::{InitialState, Simulation};

mod common;
use common::{config, start};

/// A ball of radius 0.5 m falling at 3 m/s onto the floor, with gravity, under `cfg`.
fn falling_ball(cfg: SimConfig) -> Simulation {
    falling_ball_at(cfg, 0.1)
}

/// [`falling_ball`] sampled at spacing `dx` (`cfg`'s spacing is set to it).
fn falling_ball_at(mut cfg: SimConfig, dx: f64) -> Simulation {
    cfg.particles.spacing = dx;
    cfg.domain.gravity = [0.0, -9.81, 0.0];
    cfg.domain.floor = true;
    cfg.domain.min[1] = 0.0;
    let ball = Body::Sphere {
        center: [0.0, 0.6, 0.0],
        radius: 0.5,
        velocity: [0.0; 3],
    };
    let positions = Body::sample(&ball, dx, None);
    let velocities = vec![DVec3::new(0.0, -3.0, 0.0); positions.len()];
    start(cfg, positions, velocities)
}

fn lattice_box(half: f64, dx: f64) -> Vec<DVec3> {
    Body::sample(
        &Body::Box {
            min: [-half; 3],
            max: [half; 3],
            velocity: [0.0; 3],
        },
        dx,
        None,
    )
}

/// A deterministic pseudo-random sequence in [-1, 1).
fn noise(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

#[test]
fn velocity_gradient_of_a_linear_field_is_exact_in_the_lattice_interior() {
    let a = DMat3::from_cols_array(&[0.3, -1.2, 0.5, 0.7, 0.1, -0.4, 2.0, 0.25, -0.6]);
    let cfg = config(10.0, 0.0, 0.0);
    let positions = lattice_box(0.8, 0.1);
    let velocities = positions.iter().map(|&x| a * x).collect();
    let sim = start(cfg, positions, velocities);
    let p = sim.particles();
    let sym = |m: &DMat3| {
        let s = (*m + m.transpose()) * 0.5;
        [
            s.x_axis.x, s.y_axis.y, s.z_axis.z, s.y_axis.x, s.z_axis.x, s.z_axis.y,
        ]
    };
    let want = sym(&a);
    let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut checked = 0;
    for i in 0..p.len() {
        // The correction makes it exact up to the surface, bar corner particles whose
        // neighbourhood is too thin; check everything beyond one spacing of the faces.
        if p.x[i].abs().max_element() > 0.8 - 0.1 {
            continue;
        }
        let r = p.strain_rate[i];
        let got = [r.xx, r.yy, r.zz, r.xy, r.xz, r.yz].map(|v| v as f64);
        for c in 0..6 {
            assert!(
                (got[c] - want[c]).abs() <= 1e-3 * scale,
                "particle {i} component {c}: {} vs {}",
                got[c],
                want[c]
            );
        }
        checked += 1;
    }
    assert!(checked > 100, "only {checked} interior particles");
}

/// Linear momentum of a gravity-free blob with random velocities, for every combination
/// of terms: the symmetric pair forms conserve it to round-off.
#[test]
fn linear_momentum_is_conserved_without_boundaries_or_gravity() {
    for (mu, k, nu) in [
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 1.0),
        (100.0, 0.0, 0.0),
        (100.0, 1.0, 1.0),
    ] {
        let mut cfg = config(mu, k, nu);
        cfg.material.yield_strain = 0.01;
        let positions = Body::sample(
            &Body::Sphere {
                center: [0.0; 3],
                radius: 0.5,
                velocity: [0.0; 3],
            },
            0.1,
            None,
        );
        let mut rnd = noise(7);
        let velocities: Vec<DVec3> = positions
            .iter()
            .map(|_| DVec3::new(rnd(), rnd(), rnd()))
            .collect();
        let mut sim = start(cfg, positions, velocities);
        let p0 = DVec3::from(sim.stats().momentum);
        let l0 = DVec3::from(sim.stats().angular_momentum);
        let l_scale: f64 = sim
            .particles()
            .x
            .iter()
            .zip(&sim.particles().u)
            .zip(&sim.particles().mass)
            .map(|((x, u), &m)| x.length() as f64 * u.length() as f64 * m as f64)
            .sum();
        let scale: f64 = sim
            .particles()
            .u
            .iter()
            .zip(&sim.particles().mass)
            .map(|(u, &m)| u.length() as f64 * m as f64)
            .sum();
        sim.advance_to(0.05, |_| {}).unwrap();
        assert!(sim.steps() > 20);
        let drift = (DVec3::from(sim.stats().momentum) - p0).length() / scale;
        // Reported, not asserted (model.md): the angular momentum drift, relative to
        // sum m |x| |u| at the start.
        let l_drift = (DVec3::from(sim.stats().angular_momentum) - l0).length() / l_scale;
        eprintln!("mu={mu} k={k} nu={nu}: linear momentum drift {drift:.2e}, angular momentum drift {l_drift:.2e} (relative, 0.05 s)");
        assert!(
            drift < 1e-5,
            "mu={mu} k={k} nu={nu}: momentum drift {drift:e} of sum m|u|"
        );
    }
}

/// With no flow (isolated particles), |dev epsE| - D decays exactly as (1 - k dt)^n.
#[test]
fn plastic_relaxation_decays_as_one_minus_k_dt_to_the_n() {
    let (k, d, dt) = (2.0, 0.01, 0.005);
    let mut cfg = config(100.0, k, 0.0);
    cfg.material.yield_strain = d;
    cfg.time.dt = Some(dt);
    // h = 1.3 m keeps the viscoplastic time-step bound above dt; particles 4 m apart have
    // no neighbours, so grad u = 0 and nothing moves.
    cfg.particles.spacing = 1.0;
    cfg.domain.min = [-20.0; 3];
    cfg.domain.max = [20.0; 3];
    let positions: Vec<DVec3> = (0..3)
        .map(|i| DVec3::new(4.0 * i as f64, 0.0, 0.0))
        .collect();
    let strain = vec![
        Sym3 {
            xx: 0.2,
            yy: -0.1,
            zz: -0.1,
            ..Sym3::ZERO
        },
        Sym3 {
            xy: 0.3,
            ..Sym3::ZERO
        },
        Sym3 {
            xx: 0.05,
            yy: 0.02,
            zz: 0.1,
            xy: -0.04,
            xz: 0.03,
            yz: 0.06,
        },
    ];
    let excess0: Vec<f64> = strain
        .iter()
        .map(|e| e.deviator().norm() as f64 - d)
        .collect();
    let sim0 = InitialState {
        velocities: vec![DVec3::ZERO; 3],
        positions,
        strain,
        ..Default::default()
    };
    let mut sim = Simulation::new(cfg, sim0).unwrap();
    let n = 100;
    for _ in 0..n {
        sim.step_by(dt).unwrap();
    }
    let p = sim.particles();
    for i in 0..3 {
        let id = p.id[i] as usize;
        let excess = p.eps_e[i].deviator().norm() as f64 - d;
        let want = excess0[id] * (1.0 - k * dt).powi(n);
        assert!(
            (excess - want).abs() < 1e-5 * excess0[id],
            "particle {id}: {excess} vs {want}"
        );
    }
}

/// The whole state just after the ball has hit the floor, bit for bit, with 1, 2 and 3
/// threads.
/// At 4169 particles the pair passes' layers and the constitutive update are split between
/// threads (the kick, drift and check loops run as one task below 2 x 4096 particles; they
/// are per particle, or exact maxima, so their split cannot change a bit), and the test checks that this size does expose an order-dependent
/// reduction: rayon's own f32 sum of the same state differs between thread counts, so
/// a pass that summed pairs in a thread-dependent order would fail the comparison (checked:
/// scaling pass 2's sums by 1 + 1e-7 on rayon's second thread only makes it fail).
#[test]
fn results_do_not_depend_on_the_thread_count() {
    use rayon::prelude::*;
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut sim = falling_ball_at(config(100.0, 1.0, 1.0), 0.05);
            assert!(sim.len() > 4 * 1024, "{} particles", sim.len());
            sim.advance_to(0.06, |_| {}).unwrap();
            let snap = sim.snapshot();
            // An order-dependent reduction: f32 sums split wherever rayon splits.
            let speeds: f32 = snap.velocities.par_iter().map(|v| v[0] + v[1] + v[2]).sum();
            let heights: f32 = snap.positions.par_iter().map(|x| x[1]).sum();
            (snap, [speeds, heights])
        })
    };
    let (one, sums1) = run(1);
    // The ball has hit the floor: its bottom has been slowed from its free fall (< -3 m/s).
    assert!(one.velocities.iter().any(|v| v[1] > -2.0));
    for threads in [2, 3] {
        let (other, sums) = run(threads);
        assert_ne!(
            sums1, sums,
            "{threads} threads: the check cannot see reduction order"
        );
        assert!(
            one == other,
            "{threads} threads: the state differs from one thread's"
        );
    }
}

#[test]
fn zero_coefficients_store_nothing() {
    let positions = lattice_box(0.2, 0.1);
    let init = || InitialState {
        velocities: vec![DVec3::ZERO; positions.len()],
        positions: positions.clone(),
        ..Default::default()
    };
    let newtonian = Simulation::new(config(0.0, 0.0, 1.0), init()).unwrap();
    assert!(
        newtonian.particles().eps_e.is_empty() && newtonian.particles().plastic_rate.is_empty()
    );
    let elastic = Simulation::new(config(10.0, 0.0, 1.0), init()).unwrap();
    assert!(!elastic.particles().eps_e.is_empty() && elastic.particles().plastic_rate.is_empty());
    let unified = Simulation::new(config(10.0, 1.0, 1.0), init()).unwrap();
    assert!(
        newtonian.memory_bytes() < elastic.memory_bytes()
            && elastic.memory_bytes() < unified.memory_bytes()
    );
}

#[test]
fn a_non_finite_state_stops_with_the_step_particle_and_quantity() {
    let positions = lattice_box(0.3, 0.1);
    let mut velocities = vec![DVec3::ZERO; positions.len()];
    velocities[5] = DVec3::new(0.0, f64::NAN, 0.0);
    let err = Simulation::new(
        config(10.0, 1.0, 1.0),
        InitialState {
            positions,
            velocities,
            ..Default::default()
        },
    )
    .err()
    .expect("a NaN velocity must stop the run");
    let msg = err.to_string();
    assert!(
        msg.contains("step 0") && msg.contains("particle 5") && msg.contains("velocity"),
        "{msg}"
    );
}

#[test]
fn a_particle_leaving_the_domain_stops_the_run_naming_it() {
    let mut cfg = config(0.0, 0.0, 0.0);
    cfg.domain.min = [-1.0; 3];
    cfg.domain.max = [1.0; 3];
    let positions = lattice_box(0.2, 0.1);
    let mut velocities = vec![DVec3::ZERO; positions.len()];
    velocities[3] = DVec3::new(500.0, 0.0, 0.0);
    let mut sim = start(cfg, positions, velocities);
    let err = sim.advance_to(1.0, |_| {}).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("particle 3 left the domain"), "{msg}");
    assert!(matches!(
        err,
        ooze_sim::SimError::LeftDomain { particle: 3, .. }
    ));
}

/// A box periodic along every axis, `nx x ny x nz` lattice cells of spacing `dx`, with
/// u_x = amp sin(2 pi y / L), L = ny dx (one wavelength along y).
fn periodic_shear_wave(
    mu: f64,
    nu: f64,
    c: f64,
    per_wavelength: usize,
    amp: f64,
    form: ViscosityForm,
) -> (Simulation, f64) {
    let l = 1.0;
    let dx = l / per_wavelength as f64;
    let side = 8.0 * dx; // 3 kernel supports at h = 1.3 dx
    let mut cfg = config(mu, 0.0, nu);
    cfg.material.sound_speed = c;
    cfg.material.viscosity_form = form;
    cfg.particles.spacing = dx;
    cfg.domain = Domain {
        min: [0.0; 3],
        max: [side, l, side],
        gravity: [0.0; 3],
        floor: false,
        friction: 0.0,
        face_planes: false,
        periodic: [true; 3],
    };
    let positions = Body::sample(
        &Body::Box {
            min: [0.0; 3],
            max: [side, l, side],
            velocity: [0.0; 3],
        },
        dx,
        None,
    );
    let k = 2.0 * std::f64::consts::PI / l;
    let velocities = positions
        .iter()
        .map(|p| DVec3::new(amp * (k * p.y).sin(), 0.0, 0.0))
        .collect();
    (start(cfg, positions, velocities), k)
}

/// The wave's amplitude: the projection of u_x on sin(k y).
fn shear_amplitude(sim: &Simulation, k: f64) -> f64 {
    let p = sim.particles();
    let sum: f64 =
        p.x.iter()
            .zip(&p.u)
            .map(|(x, u)| u.x as f64 * (k * x.y as f64).sin())
            .sum();
    2.0 * sum / p.len() as f64
}

/// Issue 5: u_x = A sin(2 pi y / L) decays as exp(-(nu / rho0) (2 pi / L)^2 t) at 20
/// particles per wavelength with the default (Morris) viscosity: measured -1.77%, asserted
/// within 2.7% (1.5x, issue 15).
#[test]
fn viscous_shear_wave_decays_at_the_analytic_rate() {
    let (nu, amp) = (0.05, 0.01);
    let decay = |form| {
        let (mut sim, k) = periodic_shear_wave(0.0, nu, 1.0, 20, amp, form);
        let a0 = shear_amplitude(&sim, k);
        let want = nu / 1.0 * k * k;
        let t = 1.0 / want; // one e-folding
        sim.advance_to(t, |_| {}).unwrap();
        (-(shear_amplitude(&sim, k) / a0).ln() / t, want)
    };
    let (rate, want) = decay(ViscosityForm::Morris);
    eprintln!(
        "shear wave decay (morris): {rate:.5} 1/s, analytic {want:.5} 1/s, error {:+.2}%",
        100.0 * (rate / want - 1.0)
    );
    // Reported, not asserted (issue 5): the paper's literal lap W form.
    let (literal, _) = decay(ViscosityForm::Laplacian);
    eprintln!(
        "shear wave decay (laplacian): {literal:.5} 1/s, error {:+.2}%",
        100.0 * (literal / want - 1.0)
    );
    assert!(
        (rate / want - 1.0).abs() < 0.027,
        "decay rate {rate:.4} 1/s, analytic {want:.4} 1/s"
    );
}

/// Issue 5: a standing elastic shear wave (nu = k = 0) oscillates with period L / c_s,
/// c_s = sqrt(mu / (2 rho0)): measured +2.91%, asserted within 4.4% (1.5x, issue 15); its
/// amplitude does not grow and the particles do not clump.
#[test]
fn elastic_shear_wave_oscillates_with_the_shear_wave_period() {
    let (mu, amp) = (2.0, 0.01);
    let (mut sim, k) = periodic_shear_wave(mu, 0.0, 10.0, 20, amp, ViscosityForm::Morris);
    let c_s = (mu / 2.0f64).sqrt();
    let period = 1.0 / c_s;
    let a0 = shear_amplitude(&sim, k);
    let (mut samples, mut max_late) = (vec![(0.0, a0)], 0.0f64);
    while sim.time() < 1.3 * period {
        let (dt, _) = sim.next_dt();
        sim.step_by(dt).unwrap();
        let a = shear_amplitude(&sim, k);
        samples.push((sim.time(), a));
        if sim.time() > 0.5 * period {
            max_late = max_late.max(a.abs());
        }
    }
    // A0 cos(2 pi t / T) crosses zero at T/4 (down) and 3T/4 (up).
    let crossing = |down: bool| {
        samples.windows(2).find_map(|w| {
            let ((t0, a), (t1, b)) = (w[0], w[1]);
            let hit = if down {
                a > 0.0 && b <= 0.0
            } else {
                a < 0.0 && b >= 0.0
            };
            hit.then(|| t0 + (t1 - t0) * a / (a - b))
        })
    };
    let (t1, t2) = (
        crossing(true).expect("no downward crossing"),
        crossing(false).expect("no upward crossing"),
    );
    let measured = 2.0 * (t2 - t1);
    eprintln!("elastic shear wave: period {measured:.4} s, analytic {period:.4} s, error {:+.2}%, late max amplitude {:.3} A0", 100.0 * (measured / period - 1.0), max_late / a0);
    assert!(
        (measured / period - 1.0).abs() < 0.044,
        "period {measured:.4} s, analytic {period:.4} s"
    );
    assert!(max_late <= 1.02 * a0, "amplitude grew: {max_late} > {a0}");
    // No clumping: the closest pair stays above half the spacing.
    let p = sim.particles();
    let dx = sim.spacing() as f32;
    let mut closest = f32::INFINITY;
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let mut d = p.x[i] - p.x[j];
            for a in 0..3 {
                let l = if a == 1 { 1.0 } else { 8.0 * dx };
                d[a] -= l * (d[a] / l).round();
            }
            closest = closest.min(d.length());
        }
    }
    assert!(
        closest > 0.5 * dx,
        "closest pair {closest} < half the spacing {dx}"
    );
}

/// Shear thickening (n > 1) has no finite sup of eta(T): the time step must follow the
/// viscosity actually present instead of collapsing, and the run stays finite.
#[test]
fn shear_thickening_runs_with_a_bounded_time_step() {
    let mut steps = Vec::new();
    for n in [0.5, 2.0] {
        let mut cfg = config(100.0, 1.0, 1.0);
        cfg.material.power_index = n;
        cfg.material.yield_strain = 0.01;
        let mut sim = falling_ball(cfg);
        sim.advance_to(0.2, |_| {}).unwrap();
        assert!(sim.stats().kinetic.is_finite());
        steps.push(sim.steps());
    }
    // The bound for n = 2 starts from eta(0) = J + 1 and follows the state: no more than a
    // few times the steps of n = 0.5, whose bound is the fixed tangent supremum.
    assert!(
        steps[1] < 4 * steps[0],
        "steps n = 0.5: {}, n = 2: {}",
        steps[0],
        steps[1]
    );
}

/// Coulomb friction at the floor: a particle resting on it under gravity g and a sideways
/// force a_t stays put while a_t < friction g (static friction holds, with no creep), and
/// slides with deceleration-reduced acceleration a_t - friction g beyond it.
#[test]
fn floor_friction_holds_below_the_coulomb_limit_and_slides_above_it() {
    let g = 9.81;
    let friction = 0.5;
    let run = |a_t: f64| {
        let mut cfg = config(0.0, 0.0, 0.0);
        cfg.domain.gravity = [a_t, -g, 0.0];
        cfg.domain.floor = true;
        cfg.domain.friction = friction;
        cfg.domain.min[1] = 0.0;
        let mut sim = start(cfg, vec![DVec3::new(0.0, 0.0, 0.0)], vec![DVec3::ZERO]);
        let dt = 1e-3;
        for _ in 0..1000 {
            sim.step_by(dt).unwrap();
        }
        sim.snapshot().positions[0]
    };
    let held = run(0.8 * friction * g);
    assert_eq!(held[1], 0.0);
    assert!(
        held[0].abs() < 1e-6,
        "held particle crept to x = {}",
        held[0]
    );
    // Sliding: x = (a_t - friction g) t^2 / 2 after t = 1 s.
    let a_t = 2.0 * friction * g;
    let slid = run(a_t)[0] as f64;
    let want = 0.5 * (a_t - friction * g);
    assert!(
        (slid / want - 1.0).abs() < 0.01,
        "slid {slid} m, Coulomb {want} m"
    );
}
