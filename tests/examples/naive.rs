//! A naive implementation of ooze's model, the baseline of `scripts/bench_paper.sh`.
//!
//! The same physics as `ooze_sim::Simulation` for the scenes it accepts (floor and domain
//! walls, Morris viscosity, no wall particles, no periodic axes): continuity density,
//! Bonet-Lok corrected grad u, elastic strain with the lagged plastic rate, the
//! viscoplastic stress, one symmetric stress sum, kick-drift-kick leapfrog and the same
//! time-step rule (`ooze_sim::StepBounds`) with frame landing. What is naive is
//! the neighbour search and the data layout: every step a plain grid of cells of edge 2h
//! (one `Vec` per cell) is rebuilt, and each of the two passes scans the 27 cells around
//! every particle anew (no neighbour list, no sort, an array of structs in f32). The
//! passes run in parallel with rayon, so the ratio to ooze is not a thread count.
//!
//! usage: naive SCENE.toml [--until T]   (threads: RAYON_NUM_THREADS)
//! Prints one line: particles, steps, wall s, ms/step, simulated s per wall s, dominant
//! bound.

use glam::{Mat3, Vec3, Vec3A};
use ooze_pipeline::Scene;
use ooze_sim::kernel::{CubicSpline, Kernel, KernelKind, WendlandC2};
use ooze_sim::Boundaries;
use ooze_sim::Sym3;
use ooze_sim::{eta_tangent_max, plastic_rate, viscoplastic_viscosity};
use ooze_sim::{DtLimit, StepBounds};
use ooze_sim::{SimConfig, ViscosityForm};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::time::Instant;

#[derive(Clone, Copy)]
struct P {
    x: Vec3A,
    u: Vec3A,
    a: Vec3A,
    rho: f32,
    drho: f32,
    eps: Sym3,
    rate: Sym3,
    prate: Sym3,
    /// (-p I + mu epsE + eta R) / rho^2.
    s: Sym3,
}

struct Naive<K: Kernel> {
    cfg: SimConfig,
    kernel: K,
    bounds: StepBounds,
    b: Boundaries,
    mass: f32,
    p: Vec<P>,
    cells: Vec<Vec<u32>>,
    dims: [usize; 3],
    eta_present: f64,
}

impl<K: Kernel> Naive<K> {
    fn cell_of(&self, x: Vec3A) -> [usize; 3] {
        let rel = (x - self.b.min) / (2.0 * self.kernel.h());
        [0, 1, 2].map(|a| (rel[a].max(0.0) as usize).min(self.dims[a] - 1))
    }

    fn rebuild_cells(&mut self) {
        for c in &mut self.cells {
            c.clear();
        }
        for i in 0..self.p.len() {
            let [cx, cy, cz] = self.cell_of(self.p[i].x);
            self.cells[(cz * self.dims[1] + cy) * self.dims[0] + cx].push(i as u32);
        }
    }

    /// Calls `f(j, x_i - x_j, r)` for every particle j within 2h of `xi` (i itself too).
    fn scan(&self, xi: Vec3A, mut f: impl FnMut(usize, Vec3A, f32)) {
        let [cx, cy, cz] = self.cell_of(xi);
        let s2 = 4.0 * self.kernel.h() * self.kernel.h();
        for z in cz.saturating_sub(1)..(cz + 2).min(self.dims[2]) {
            for y in cy.saturating_sub(1)..(cy + 2).min(self.dims[1]) {
                for x in cx.saturating_sub(1)..(cx + 2).min(self.dims[0]) {
                    for &j in &self.cells[(z * self.dims[1] + y) * self.dims[0] + x] {
                        let d = xi - self.p[j as usize].x;
                        let r2 = d.length_squared();
                        if r2 < s2 {
                            f(j as usize, d, r2.sqrt());
                        }
                    }
                }
            }
        }
    }

    /// Pass 1, the constitutive update with step dt, pass 2.
    fn evaluate(&mut self, dt: f32) {
        let m = &self.cfg.material;
        let (mass, k) = (self.mass, self.kernel);
        let elastic = m.mu > 0.0;
        let plastic = elastic && m.k > 0.0;
        // Pass 1: d rho/dt and sym(grad u).
        let rates: Vec<(f32, Sym3)> = (0..self.p.len())
            .into_par_iter()
            .map(|i| {
                let (xi, ui) = (self.p[i].x, self.p[i].u);
                let (mut drho, mut gu, mut mo) = (0.0, Mat3::ZERO, Mat3::ZERO);
                self.scan(xi, |j, d, r| {
                    let g = d * k.grad_over_r(r);
                    let du = ui - self.p[j].u;
                    drho += mass * du.dot(g);
                    let du3 = Vec3::from(du) * -mass;
                    gu += Mat3::from_cols(du3 * g.x, du3 * g.y, du3 * g.z);
                    let d3 = Vec3::from(d) * -mass;
                    mo += Mat3::from_cols(d3 * g.x, d3 * g.y, d3 * g.z);
                });
                let rate = if !elastic {
                    Sym3::ZERO
                } else if (mo * (1.0 / self.p[i].rho)).determinant() > 0.05 {
                    Sym3::sym_part(&(gu * mo.inverse()))
                } else {
                    Sym3::sym_part(&gu) * (1.0 / self.p[i].rho)
                };
                (drho, rate)
            })
            .collect();
        // The update.
        let (c2, rho0, mu) = (
            (m.sound_speed * m.sound_speed) as f32,
            m.rho0 as f32,
            m.mu as f32,
        );
        let (kk, dd, j, n, eta1, rate1) = (
            m.k as f32,
            m.yield_strain as f32,
            m.jump_number as f32,
            m.power_index as f32,
            m.eta1 as f32,
            m.rate1 as f32,
        );
        let eta = self
            .p
            .par_iter_mut()
            .zip(rates)
            .map(|(p, (drho, rate))| {
                p.drho = drho;
                p.rate = rate;
                p.rho += dt * drho;
                let pressure = c2 * (p.rho - rho0);
                let mut eta = 0.0;
                let mut visco = Sym3::ZERO;
                if plastic {
                    p.eps += (rate - p.prate) * dt;
                    p.prate = plastic_rate(&p.eps, kk, dd);
                    eta = viscoplastic_viscosity(&p.prate, j, n, eta1, rate1);
                    visco = p.prate * eta;
                } else if elastic {
                    p.eps += rate * dt;
                }
                p.s = (p.eps * mu + visco + Sym3::diagonal(-pressure)) * (1.0 / (p.rho * p.rho));
                eta
            })
            .reduce(|| 0.0, f32::max);
        self.eta_present = eta as f64;
        // Pass 2: eq. 14, scanning the cells again.
        let (nu, gravity) = (
            m.nu as f32,
            Vec3A::from(self.cfg.domain.gravity.map(|v| v as f32)),
        );
        let eps_h2 = 0.01 * k.h() * k.h();
        let acc: Vec<Vec3A> = (0..self.p.len())
            .into_par_iter()
            .map(|i| {
                let pi = &self.p[i];
                let (mut a, mut visc) = (Vec3A::ZERO, Vec3A::ZERO);
                self.scan(pi.x, |j, d, r| {
                    let pj = &self.p[j];
                    let g = d * k.grad_over_r(r);
                    a += (pi.s + pj.s).dot(g) * mass;
                    if nu > 0.0 {
                        visc +=
                            (pi.u - pj.u) * (2.0 * mass * d.dot(g) / (pj.rho * (r * r + eps_h2)));
                    }
                });
                a + visc * (nu / pi.rho) + gravity
            })
            .collect();
        for (p, a) in self.p.iter_mut().zip(acc) {
            p.a = a;
        }
    }

    fn step(&mut self, dt: f64) {
        let (dtr, b) = (dt as f32, self.b);
        self.p.par_iter_mut().for_each(|p| {
            p.u += p.a * (0.5 * dtr);
            b.apply(&mut p.x, &mut p.u);
            p.x += p.u * dtr;
            b.apply(&mut p.x, &mut p.u);
        });
        self.rebuild_cells();
        self.evaluate(dtr);
        self.p.par_iter_mut().for_each(|p| {
            p.u += p.a * (0.5 * dtr);
            b.apply(&mut p.x, &mut p.u);
        });
    }

    fn next_dt(&self) -> (f64, DtLimit) {
        let (speed, accel) = self.p.iter().fold((0.0f32, 0.0f32), |(s, a), p| {
            (s.max(p.u.length()), a.max(p.a.length()))
        });
        let m = &self.cfg.material;
        let eta = self
            .bounds
            .eta_bound(self.eta_present, (m.jump_number + 1.0) * m.eta1);
        self.bounds.stable(speed as f64, accel as f64, eta)
    }
}

fn run<K: Kernel>(scene: &Scene, until: f64) {
    let cfg = scene.file.sim_config();
    let init = scene.initial_state();
    let m = &cfg.material;
    let d = &cfg.domain;
    assert!(
        init.wall_positions.is_empty() && !d.periodic.iter().any(|&p| p),
        "naive: wall particles and periodic axes are not implemented"
    );
    assert!(
        m.viscosity_form == ViscosityForm::Morris,
        "naive: Morris viscosity only"
    );
    let h = cfg.particles.h();
    let spacing = cfg.particles.effective_spacing();
    let plastic = m.mu > 0.0 && m.k > 0.0;
    let bounds = StepBounds {
        h,
        cfl: cfg.time.cfl,
        c: m.sound_speed,
        rho0: m.rho0,
        nu: m.nu,
        mu: m.mu,
        k: m.k,
        plastic,
        eta_sup: (m.power_index <= 1.0)
            .then(|| eta_tangent_max(m.jump_number, m.power_index) * m.eta1),
        n: m.power_index,
        cap: cfg.time.dt_max.unwrap_or(f64::INFINITY),
    };
    let b = Boundaries {
        floor: d.floor,
        face_planes: d.face_planes,
        min: Vec3A::from(d.min.map(|v| v as f32)),
        max: Vec3A::from(d.max.map(|v| v as f32)),
        friction: d.friction as f32,
        periodic: d.periodic,
    };
    let dims = [0, 1, 2].map(|a| (((d.max[a] - d.min[a]) / (2.0 * h)).ceil() as usize).max(1));
    let p = init
        .positions
        .iter()
        .enumerate()
        .map(|(i, x)| P {
            x: x.as_vec3().into(),
            u: init
                .velocities
                .get(i)
                .map_or(Vec3A::ZERO, |u| u.as_vec3().into()),
            a: Vec3A::ZERO,
            rho: m.rho0 as f32,
            drho: 0.0,
            eps: init.strain.get(i).copied().unwrap_or(Sym3::ZERO),
            rate: Sym3::ZERO,
            prate: Sym3::ZERO,
            s: Sym3::ZERO,
        })
        .collect();
    let mut sim = Naive {
        kernel: K::new(h as f32),
        bounds,
        b,
        mass: (m.rho0 * spacing.powi(3)) as f32,
        p,
        cells: vec![Vec::new(); dims[0] * dims[1] * dims[2]],
        dims,
        eta_present: 0.0,
        cfg: cfg.clone(),
    };
    sim.rebuild_cells();
    sim.evaluate(0.0);
    let (mut time, mut steps) = (0.0f64, 0u64);
    let mut limited: BTreeMap<DtLimit, u64> = BTreeMap::new();
    // Frames as `ooze run` takes them: every 1/fps up to `until`.
    let frames = (until * cfg.time.fps + 1e-9).floor() as u64;
    let start = Instant::now();
    for f in 1..=frames {
        let target = f as f64 / cfg.time.fps;
        while time < target {
            let (mut dt, mut limit) = sim.next_dt();
            let remaining = target - time;
            if dt >= remaining {
                (dt, limit) = (remaining, DtLimit::Frame);
            } else if dt > 0.5 * remaining {
                (dt, limit) = (0.5 * remaining, DtLimit::Frame);
            }
            sim.step(dt);
            time = if dt == remaining { target } else { time + dt };
            steps += 1;
            *limited.entry(limit).or_insert(0) += 1;
        }
    }
    let wall = start.elapsed().as_secs_f64();
    assert!(
        sim.p.iter().all(|p| p.x.is_finite() && p.u.is_finite()),
        "naive: the state went non-finite"
    );
    let dominant = limited
        .iter()
        .max_by_key(|(_, &n)| n)
        .map_or("none", |(l, _)| l.name());
    println!(
        "particles {} steps {steps} wall_s {wall:.3} ms_per_step {:.3} sim_s_per_wall_s {:.4} dominant {dominant}",
        sim.p.len(),
        1e3 * wall / steps.max(1) as f64,
        time / wall
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene_path = args.get(1).expect("usage: naive SCENE.toml [--until T]");
    let scene = Scene::load(std::path::Path::new(scene_path), None)
        .unwrap_or_else(|e| panic!("{scene_path}: {e:#}"));
    let until = match args.iter().position(|a| a == "--until") {
        Some(i) => args[i + 1].parse().expect("--until: a number of seconds"),
        None => scene.file.time.end,
    };
    match scene.file.particles.kernel {
        KernelKind::CubicSpline => run::<CubicSpline>(&scene, until),
        KernelKind::WendlandC2 => run::<WendlandC2>(&scene, until),
    }
}
