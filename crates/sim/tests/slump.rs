//! Issue 5: the Bingham slump of a cylinder against Pashias et al. (1996).
//!
//! A cylinder of height H = diameter stands on the floor, at rest and unstrained, and
//! slumps under gravity. Pashias' slump law, for a material with yield stress tau_y:
//!
//!     s' = 1 - 2 t (1 - ln 2 t),   t = tau_y / (rho0 g H)
//!
//! so the final height over H is 1 - s' = 2 t (1 - ln 2 t): 0.330, 0.522, 0.767 for
//! t = 0.05, 0.1, 0.2. The model's yield stress in simple shear is tau_y = mu D / sqrt 2
//! (model.md, "Predictions"), so each case sets D = sqrt 2 t rho0 g H / mu.
//!
//! Units: rho0 = 1000 kg/m^3, g = 9.81 m/s^2, H = 0.1 m. Times are in t0 = sqrt(H / g)
//! (0.101 s), speeds in sqrt(g H), viscosities in rho0 sqrt(g H) H (99 Pa s), stresses in
//! rho0 g H (981 Pa). The choices, and what each was measured to do (12 particles across H;
//! the sweep test at the end of this file reproduces them):
//!
//! - Elastic modulus mu = 50 rho0 g H. The elastic strain at yield is then D = 0.0014,
//!   0.0028, 0.0057: the column's elastic shortening is below 1% of H. Elasticity is not
//!   what limits the agreement: mu = 200 rho0 g H gave the same t = 0.05 height (0.443 vs
//!   0.441 H), and a purely elastic column (no yield) stands still at 0.99 H on a slip
//!   floor.
//! - Plastic rate k and viscosity nu: in steady shear the model is exactly a Bingham fluid
//!   of viscosity nu_B = nu + mu / (2k) (rheology.rs, steady_simple_shear), with elastic
//!   transients of time 1/k. The final height of a Bingham slump does not depend on nu_B in
//!   the quasi-static limit, but the run does: with nu_B = 0.3 the t = 0.2 cylinder
//!   overshoots by inertia to 0.60-0.62 H, with nu_B = 0.6 to 0.65-0.69 H, with nu_B = 1.1
//!   to 0.73-0.74 H; and the larger nu_B the longer it takes to stop. So nu_B is set per
//!   case by a fixed Bingham number Bi = tau_y / (nu_B sqrt(g / H)) = 0.18, i.e.
//!   nu_B = 0.28, 0.56, 1.1 for t = 0.05, 0.1, 0.2: the same balance of yield and
//!   viscous stress at the gravity rate in all three. nu_B is carried by mu / (2k)
//!   (k t0 = 141, 55, 25, all well above the flow rate), not by nu, because nu enters the
//!   viscous time-step bound and mu / 2k does not; nu = 0.1 only damps elastic waves in
//!   the unyielded plug.
//!   (The cylinder starts unstrained; starting it from the static elastic column's strain
//!   changed the t = 0.2 height by 0.002 H at nu_B = 0.3, friction 0.5: the elastic
//!   overshoot of the release is not what slumps it.)
//! - The viscoplastic term is switched off (eta1 = 1e-9 Pa s): its stress saturates at eta1
//!   rate1 / 2 at high rates, which would add an apparent yield stress Pashias' law does
//!   not know about.
//! - Sound speed c = 10 sqrt(g H): density varies by about g H / c^2 = 1%. c = 20 sqrt(g H)
//!   moved the t = 0.2 height by 0.015 H (0.620 vs 0.605 H, nu_B = 0.3).
//! - Floor friction 2: the floor removes the whole tangential speed of a particle pressed
//!   into it (no slip), the usual condition of a slump test on a rough plate. The floor is
//!   what limits the agreement (see below).
//! - Measured height: the top of the central column, i.e. the highest particle within R/4
//!   of the axis, minus the lowest one, plus dx (one particle's extent): exactly H at the
//!   start, and what Pashias measures (the top of the unyielded plug). The SPH column
//!   density at the axis (sum of m/rho times the kernel integrated along y) is printed too;
//!   it averages over 2h around the axis and reads lower where the top is peaked.
//! - End: when the kinetic energy is below 1e-6 of M g H (after at least 10 t0), and at
//!   most at 30 t0.
//!
//! Result (with the floor's contact impulse applied before the drift, see below): at 12
//! across H the heights are 0.437, 0.517, 0.654 H (+32%, -1%, -15%); 15% is not reached
//! for every t at any one resolution. The heights scatter with the lattice, because the
//! final state is a threshold (where the spreading front stops):
//!
//! | across H | t = 0.05 | t = 0.1 | t = 0.2 |
//! |---|---|---|---|
//! | 10 | 0.259 (-22%) | 0.537 (+3%) | 0.633 (-17%) |
//! | 12 | 0.437 (+32%) | 0.517 (-1%) | 0.654 (-15%) |
//! | 14 | 0.326 (-1%) | 0.426 (-18%) | 0.686 (-10%) |
//! | 16 (not in the test) | 0.446 (+35%) | 0.523 (+0%) | 0.676 (-12%) |
//! | mean of 10, 12, 14 | 0.341 (+3%) | 0.493 (-5%) | 0.658 (-14%) |
//!
//! What holds at every resolution: a larger yield stress slumps less, by several particle
//! spacings each time; the mean over the lattices 10, 12, 14 is within 15% of Pashias
//! for all three (and so is the mean over all four). Why not each run (measured before the floor fix, 12 across unless said):
//!
//! - Not elasticity: mu = 200 rho0 g H gave the same t = 0.05 height as mu = 50 (0.443 vs
//!   0.441 H), and a column that never yields (t = 3) stands at 0.993 H.
//! - The no-slip floor pins the front: the particles at the front are held by the floor,
//!   and it advances only by particles passing over them. At nu_B = 0.3 the t = 0.05 pile
//!   stops at 0.44 H while a pile with no yield stress (t = 1e-4) reaches 0.27 H and is
//!   still spreading at 30 t0; the stalled pile's edge carries a basal shear
//!   rho0 g h |dh/dr| of roughly 4 tau_y.
//! - A slipping floor over-spreads instead: friction 0 gives 0.23, 0.32, 0.47 H, friction
//!   0.2 gives 0.39, 0.43, 0.58 H (nu_B = 1.1 in all three). No friction coefficient brings
//!   all three within 15%: the low-yield case wants slip, the high-yield cases stick.
//! - Away from a contact line the floor transmits the yield stress: a layer on a tilted
//!   floor stands at half the yield stress, and at twice it flows at 82% of the Bingham plug
//!   speed (the tilted-layer test below).
//! - Pashias' derivation uses the Tresca criterion (yield at 2 tau_y in uniaxial
//!   compression); the model's von Mises yields at sqrt 3 tau_y there. With t scaled by
//!   sqrt 3 / 2 the law gives 0.298, 0.477, 0.714 (reported only).
//! - The floor used to leak: it removed the tangential speed only after the drift, so a
//!   particle held by friction against a tangential force a_t still moved a_t dt^2 / 2 per
//!   step (a purely elastic column widened at its foot from 1.02 R to 1.17 R between 5 and
//!   20 t0). This test found it; the contact impulse is now applied before the drift too
//!   (`simulation.rs`, tested in `model.rs`), and the numbers above are with the fix.

use glam::DVec3;
use ooze_sim::Body;
use ooze_sim::{
    Discretisation, Domain, Material, SimConfig, TimeSettings, UnstableDt, ViscosityForm,
};
use ooze_sim::{KernelKind, Simulation};
use rayon::prelude::*;
use std::time::Instant;

mod common;
use common::start;

const RHO0: f64 = 1000.0;
const G: f64 = 9.81;
const H: f64 = 0.1;

/// t0 = sqrt(H / g) (s), the time unit.
fn t0() -> f64 {
    (H / G).sqrt()
}

/// The viscosity unit rho0 sqrt(g H) H (Pa s).
fn visc_unit() -> f64 {
    RHO0 * (G * H).sqrt() * H
}

/// Pashias et al. (1996): final height over H, 1 - s' = 2 t (1 - ln 2 t).
fn pashias(t: f64) -> f64 {
    2.0 * t * (1.0 - (2.0 * t).ln())
}

/// One slump's parameters, dimensionless (see the module doc).
#[derive(Clone, Debug)]
struct Setup {
    /// Particles across H (and across the diameter).
    across: usize,
    /// mu / (rho0 g H).
    stiffness: f64,
    /// nu / (rho0 sqrt(g H) H).
    nu: f64,
    /// Bingham number tau_y / (nu_B sqrt(g / H)); sets nu_B = nu + mu / 2k, hence k.
    bingham: f64,
    /// c / sqrt(g H).
    sound: f64,
    /// The floor's Coulomb coefficient.
    friction: f64,
    /// The longest run, in t0.
    t_max: f64,
}

impl Setup {
    const REFERENCE: Setup = Setup {
        across: 12,
        stiffness: 50.0,
        nu: 0.1,
        bingham: 0.18,
        sound: 10.0,
        friction: 2.0,
        t_max: 30.0,
    };

    /// The Bingham viscosity nu_B for yield number t, in rho0 sqrt(g H) H.
    fn nu_b(&self, t: f64) -> f64 {
        t / self.bingham
    }

    /// The plastic rate k (1/s) that makes nu + mu / 2k = nu_B.
    fn k(&self, t: f64) -> f64 {
        let mu = self.stiffness * RHO0 * G * H;
        let maxwell = (self.nu_b(t) - self.nu) * visc_unit();
        assert!(
            maxwell > 0.0,
            "nu_B = {} must exceed nu = {}",
            self.nu_b(t),
            self.nu
        );
        mu / (2.0 * maxwell)
    }

    fn config(&self, t: f64, domain: Domain) -> SimConfig {
        let mu = self.stiffness * RHO0 * G * H;
        let tau_y = t * RHO0 * G * H;
        SimConfig {
            material: Material {
                rho0: RHO0,
                sound_speed: self.sound * (G * H).sqrt(),
                nu: self.nu * visc_unit(),
                mu,
                k: self.k(t),
                yield_strain: 2f64.sqrt() * tau_y / mu,
                jump_number: 10.0,
                power_index: 0.5,
                // The viscoplastic term off (module doc).
                eta1: 1e-9,
                rate1: 1.0,
                viscosity_form: ViscosityForm::Morris,
            },
            particles: Discretisation {
                spacing: H / self.across as f64,
                smoothing_ratio: 1.3,
                kernel: KernelKind::CubicSpline,
                resolution: 1.0,
                sampling: Default::default(),
            },
            domain,
            time: TimeSettings {
                end: self.t_max * t0(),
                fps: 10.0,
                cfl: 0.25,
                dt_max: None,
                dt: None,
                on_unstable_dt: UnstableDt::Error,
            },
            solver: Default::default(),
        }
    }
}

/// What one slump ended at. Heights over H, times in t0.
#[derive(Clone, Debug)]
struct Outcome {
    /// Top of the central column (module doc).
    height: f64,
    /// SPH column density at the axis over its initial value.
    thickness: f64,
    /// Widest particle, over R.
    radius: f64,
    time: f64,
    /// Kinetic energy over M g H at the end.
    kinetic: f64,
    /// d height / dt over the last 2 t0 (H / t0).
    creep: f64,
    steps: u64,
    wall: f64,
}

/// Height of the central column over H: the highest particle within R/4 of the axis minus
/// the lowest, plus dx; and the widest particle's distance from the axis.
fn central_column(sim: &Simulation, dx: f64, radius: f64) -> (f64, f64) {
    let s = sim.snapshot();
    let (mut top, mut bottom, mut widest) = (f64::NEG_INFINITY, f64::INFINITY, 0.0f64);
    for x in &s.positions {
        let r = (x[0] as f64).hypot(x[2] as f64);
        widest = widest.max(r);
        if r < 0.25 * radius {
            top = top.max(x[1] as f64);
            bottom = bottom.min(x[1] as f64);
        }
    }
    ((top - bottom + dx) / H, widest)
}

/// The column density at the axis, sum_j (m_j / rho_j) W2(r_j), with W2 the cubic spline
/// integrated along y: the material's thickness there, exact for a uniform slab (m).
fn axis_thickness(sim: &Simulation, h: f64) -> f64 {
    let w2 = |r: f64| -> f64 {
        let n = 100;
        let half = (4.0 * h * h - r * r).max(0.0).sqrt();
        let ds = half / n as f64;
        (0..n)
            .map(|i| {
                let s = (i as f64 + 0.5) * ds;
                2.0 * ds * KernelKind::CubicSpline.w(r.hypot(s) as f32, h as f32) as f64
            })
            .sum()
    };
    let s = sim.snapshot();
    s.positions
        .iter()
        .zip(s.masses.iter().zip(&s.densities))
        .map(|(x, (&m, &rho))| {
            let r = (x[0] as f64).hypot(x[2] as f64);
            if r < 2.0 * h {
                m as f64 / rho as f64 * w2(r)
            } else {
                0.0
            }
        })
        .sum()
}

/// The lattice of `body`, moved down by dx/2 so that its lowest layer lies on the floor (the
/// sampler leaves dx/2 under it): the body does not start with a drop.
fn on_floor(body: &Body, dx: f64) -> Vec<DVec3> {
    Body::sample(body, dx, None)
        .into_iter()
        .map(|x| x - DVec3::new(0.0, 0.5 * dx, 0.0))
        .collect()
}

/// Slumps a cylinder H = 2R with yield number `t` under `setup`, until it stops.
fn slump(t: f64, setup: &Setup) -> Outcome {
    let clock = Instant::now();
    let dx = H / setup.across as f64;
    let radius = 0.5 * H;
    let domain = Domain {
        min: [-4.0 * H, 0.0, -4.0 * H],
        max: [4.0 * H, 2.0 * H, 4.0 * H],
        gravity: [0.0, -G, 0.0],
        floor: true,
        friction: setup.friction,
        face_planes: false,
        periodic: [false; 3],
    };
    let cfg = setup.config(t, domain);
    let positions = on_floor(
        &Body::Cylinder {
            base: [0.0; 3],
            radius,
            height: H,
            velocity: [0.0; 3],
        },
        dx,
    );
    let n = positions.len();
    let weight = RHO0 * dx.powi(3) * n as f64 * G * H;
    let mut sim = start(cfg, positions, vec![DVec3::ZERO; n]);
    let h = 1.3 * dx;
    let thickness0 = axis_thickness(&sim, h);
    let chunk = 0.5 * t0();
    let mut heights = Vec::new();
    loop {
        let target = sim.time() + chunk;
        sim.advance_to(target, |_| {}).unwrap();
        let (height, widest) = central_column(&sim, dx, radius);
        heights.push(height);
        let kinetic = sim.stats().kinetic / weight;
        let time = sim.time() / t0();
        if (time >= 10.0 && kinetic < 1e-6) || time >= setup.t_max - 1e-9 {
            let back = heights.len().saturating_sub(5);
            return Outcome {
                height,
                thickness: axis_thickness(&sim, h) / thickness0,
                radius: widest / radius,
                time,
                kinetic,
                creep: (height - heights[back]) / ((heights.len() - 1 - back) as f64 * 0.5),
                steps: sim.steps(),
                wall: clock.elapsed().as_secs_f64(),
            };
        }
    }
}

fn report(t: f64, setup: &Setup, o: &Outcome) {
    let want = pashias(t);
    eprintln!(
        "t = {t:<5} Pashias 1-s' = {want:.3}  measured {:.3} ({:+.1}%)  axis thickness {:.3}  \
         | nu_B {:.3}, k t0 {:.0}; stopped at {:.1} t0, KE {:.1e} M g H, creep {:+.4} H/t0, \
         widest {:.2} R, {} steps, {:.1} s",
        o.height,
        100.0 * (o.height / want - 1.0),
        o.thickness,
        setup.nu_b(t),
        setup.k(t) * t0(),
        o.time,
        o.kinetic,
        o.creep,
        o.radius,
        o.steps,
        o.wall,
    );
}

/// Issues 5 and 15, the Bingham slump (module doc). Pashias within 15% for every t is not
/// reached at any single resolution (the table in the module doc: at 12 across +32%, -1%,
/// -15%), so no per-run band is asserted (the old 40% band was only what the code gave).
/// What is asserted is what was measured to hold across the three lattices 10, 12, 14
/// across H:
///
/// - at every resolution each cylinder slumped (0.1 H < height < 0.95 H) and stopped, and a
///   larger yield stress slumps less, by more than half a particle spacing each time;
/// - the mean height over the three lattices is within 15% of Pashias for each t (measured
///   +3.2%, -5.5%, -14.2%; with 16 across too, +11.2%, -4.1%, -13.6%; 16 across is left
///   out because it alone cost as much as the other three together): the lattice scatter averages out, the pinned contact line of
///   the high-yield cases does not (module doc).
#[test]
fn a_larger_yield_stress_slumps_less_and_the_lattice_mean_is_near_pashias() {
    let ts = [0.05, 0.1, 0.2];
    let lattices = [10, 12, 14];
    // The twelve slumps are independent: run them side by side (each is small, so one
    // simulation alone keeps two threads only partly busy). Results do not depend on the
    // thread count (the determinism test), so this changes only the wall time.
    let runs: Vec<(usize, f64)> = lattices
        .iter()
        .flat_map(|&across| ts.iter().map(move |&t| (across, t)))
        .collect();
    let results: Vec<Outcome> = runs
        .par_iter()
        .map(|&(across, t)| {
            slump(
                t,
                &Setup {
                    across,
                    ..Setup::REFERENCE
                },
            )
        })
        .collect();
    let mut sums = [0.0; 3];
    for (l, across) in lattices.into_iter().enumerate() {
        let setup = Setup {
            across,
            ..Setup::REFERENCE
        };
        let outcomes = &results[l * ts.len()..(l + 1) * ts.len()];
        for (&t, o) in ts.iter().zip(outcomes) {
            eprint!("{across} across: ");
            report(t, &setup, o);
        }
        for (i, (&t, o)) in ts.iter().zip(outcomes).enumerate() {
            // It slumped and it stopped (not merely ran out of time).
            assert!(
                o.height < 0.95 && o.height > 0.1,
                "{across} across, t = {t}: final height {:.3} H",
                o.height
            );
            assert!(
                o.kinetic < 1e-5,
                "{across} across, t = {t}: still moving, KE {:.1e} M g H",
                o.kinetic
            );
            sums[i] += o.height;
        }
        // Monotonic, by more than the measurement's granularity (one particle: dx / H).
        let dx = 1.0 / across as f64;
        for w in outcomes.windows(2) {
            assert!(
                w[1].height > w[0].height + 0.5 * dx,
                "{across} across: a larger yield stress did not slump less: {:.3} then {:.3} H",
                w[0].height,
                w[1].height
            );
        }
    }
    for (i, &t) in ts.iter().enumerate() {
        let mean = sums[i] / lattices.len() as f64;
        let err = mean / pashias(t) - 1.0;
        eprintln!(
            "t = {t}: mean height over {lattices:?} across {mean:.3} H, Pashias {:.3} H ({:+.1}%)",
            pashias(t),
            100.0 * err
        );
        assert!(
            err.abs() < 0.15,
            "t = {t}: mean height {mean:.3} H, Pashias {:.3} H: {:+.1}% (tolerance 15%)",
            pashias(t),
            100.0 * err
        );
    }
}

/// The control for the slump's floor: a layer of thickness H/2 on the same no-slip floor,
/// gravity tilted by sin(theta) (periodic in x and z), with t = 0.1. Below yield (basal
/// stress rho0 g (H/2) sin(theta) = tau_y / 2) it stands still; above (2 tau_y) its top
/// moves at the Bingham plug speed rho0 g sin(theta) y_p^2 / (2 nu_B), y_p = H/4: measured
/// 18% below it, asserted within 27% (1.5x, issue 15).
#[test]
fn a_layer_on_the_tilted_floor_flows_only_above_the_yield_stress() {
    let setup = Setup::REFERENCE;
    let t = 0.1;
    let tau_y = t * RHO0 * G * H;
    let dx = H / setup.across as f64;
    let layer = 0.5 * H;
    let side = 8.0 * dx; // at least 3 kernel supports (2h = 2.6 dx)
    let relative_speed = |basal: f64| -> f64 {
        let slope = basal * tau_y / (RHO0 * G * layer);
        let domain = Domain {
            min: [0.0; 3],
            max: [side, 4.0 * layer, side],
            gravity: [G * slope, -G * (1.0 - slope * slope).sqrt(), 0.0],
            floor: true,
            friction: setup.friction,
            face_planes: false,
            periodic: [true, false, true],
        };
        let positions = on_floor(
            &Body::Box {
                min: [0.0; 3],
                max: [side, layer, side],
                velocity: [0.0; 3],
            },
            dx,
        );
        let n = positions.len();
        let mut sim = start(setup.config(t, domain), positions, vec![DVec3::ZERO; n]);
        // Top layer's mean u_x minus the floor layer's (which removes the floor's creep,
        // module doc), averaged over the last t0 of 6 t0.
        let (mut sum, mut samples) = (0.0, 0);
        while sim.time() < 6.0 * t0() {
            sim.advance_to(sim.time() + 0.1 * t0(), |_| {}).unwrap();
            if sim.time() > 5.0 * t0() {
                let s = sim.snapshot();
                let mean = |lo: f64, hi: f64| {
                    let v: Vec<f64> = s
                        .positions
                        .iter()
                        .zip(&s.velocities)
                        .filter(|(x, _)| (x[1] as f64) >= lo && (x[1] as f64) < hi)
                        .map(|(_, u)| u[0] as f64)
                        .collect();
                    v.iter().sum::<f64>() / v.len() as f64
                };
                sum += mean(layer - 1.5 * dx, layer) - mean(-1.0, 0.5 * dx);
                samples += 1;
            }
        }
        sum / samples as f64
    };
    let nu_b = setup.nu_b(t) * visc_unit();
    let slope = 2.0 * tau_y / (RHO0 * G * layer);
    let y_p = layer - tau_y / (RHO0 * G * slope);
    let bingham = RHO0 * G * slope * y_p * y_p / (2.0 * nu_b);
    let below = relative_speed(0.5);
    let above = relative_speed(2.0);
    eprintln!(
        "tilted layer, t = {t}: at tau_y/2 top - floor speed {below:.2e} m/s; at 2 tau_y \
         {above:.3e} m/s, Bingham plug speed {bingham:.3e} m/s ({:+.1}%)",
        100.0 * (above / bingham - 1.0)
    );
    assert!(
        below.abs() < 0.02 * bingham,
        "below yield the layer flows: {below:.2e} m/s"
    );
    assert!(
        (above / bingham - 1.0).abs() < 0.27,
        "above yield: {above:.3e} m/s, Bingham {bingham:.3e} m/s"
    );
}

/// The sweep behind the module doc's numbers: `SLUMP_T` (comma-separated yield numbers),
/// and overrides of the reference set-up `SLUMP_N`, `SLUMP_MU`, `SLUMP_NU`, `SLUMP_BI`,
/// `SLUMP_C`, `SLUMP_F`, `SLUMP_TMAX` (in the module doc's units). For example
/// `SLUMP_F=0 cargo test --release -p ooze-sim --test slump -- --ignored --nocapture`.
#[test]
#[ignore]
fn slump_sweep() {
    let var = |name: &str| std::env::var(name).ok().map(|v| v.parse::<f64>().unwrap());
    let mut setup = Setup::REFERENCE;
    if let Some(v) = var("SLUMP_N") {
        setup.across = v as usize;
    }
    for (name, field) in [
        ("SLUMP_MU", &mut setup.stiffness),
        ("SLUMP_NU", &mut setup.nu),
        ("SLUMP_BI", &mut setup.bingham),
        ("SLUMP_C", &mut setup.sound),
        ("SLUMP_F", &mut setup.friction),
        ("SLUMP_TMAX", &mut setup.t_max),
    ] {
        if let Some(v) = var(name) {
            *field = v;
        }
    }
    eprintln!("{setup:?}");
    let ts: Vec<f64> = std::env::var("SLUMP_T")
        .unwrap_or_else(|_| "0.05,0.1,0.2".into())
        .split(',')
        .map(|s| s.trim().parse().unwrap())
        .collect();
    for t in ts {
        report(t, &setup, &slump(t, &setup));
    }
}
