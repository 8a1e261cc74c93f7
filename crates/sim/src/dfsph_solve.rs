//! The two solves of [`super`]: one linear system for the pressure, solved by a
//! warm-started, diagonally preconditioned conjugate gradient (CG).
//!
//! **The system.** With y_i = kappa_i / rho_i (= p_i / rho_i^2), a pressure changes the
//! velocity by dv = -dt G y, (G y)_i = sum_j m_j (y_i + y_j) grad W_ij + y_i grad rho_b,i
//! (wall samples and planes mirror y_i), and the predicted error
//! e_i(u) = offset_i + dt (D u)_i, (D u)_i = u_i . grad rho_b,i + sum_j m_j (u_i - u_j) .
//! grad W_ij, by -A y with A = dt^2 D G. With the mass-weighted product <a, b> = sum m_i
//! a_i b_i, D's adjoint is G (swap i and j in the double sum; grad W_ji = -grad W_ij), so
//! A = dt^2 G* G is symmetric and positive semi-definite: CG applies, and its diagonal
//! dt^2 rho_i / alpha_i is DFSPH's own stiffness factor (the Jacobi preconditioner).
//!
//! **Why not the papers' Jacobi iteration.** Relaxed Jacobi needs about (layers)^2
//! iterations to carry a pressure through a column of fluid: a hydrostatic column of 20
//! layers at rest stopped at the tolerance after 1-2 of them and its layer-mean pressure
//! was 3-24% off (crates/sim/tests/dfsph.rs). CG carries it in about as many iterations as
//! there are layers, and warm-started from last step's pressure (a physical quantity here,
//! p / rho^2, so no dt scaling) it needs the minimum in steady flow.
//!
//! **Constant-density solve: an active set.** kappa >= 0 (a free surface is not pulled
//! together): the particles whose predicted density after the warm start exceeds rho0, or
//! whose warm-start pressure is positive, are solved for; the others keep kappa = 0 (a
//! Dirichlet condition, the free surface). The divergence-free solve takes every fluid
//! particle, kappa of either sign.

use super::*;

/// Each solve starts from last step's pressure.
fn warm_start_on() -> bool { std::env::var("DF_WARM").map_or(true, |v| v == "1") }

/// The settings of one solve.
struct Kind {
    tol: f64,
    min_iter: u32,
    name: &'static str,
    density: bool,
}

/// Which particles are wall samples: ids from `fluid` on.
#[derive(Clone, Copy)]
struct Wall<'a> {
    id: &'a [u32],
    fluid: u32,
}

impl Wall<'_> {
    #[inline]
    fn at(&self, i: usize) -> bool {
        self.id[i] >= self.fluid
    }
}

/// The most active-set rounds of a constant-density solve.
const ROUNDS: u32 = 4;

/// The mass-weighted dot product sum m_i a_i b_i, in f64, in a thread-count-independent
/// order.
fn dot(m: &[Real], a: &[Real], b: &[Real]) -> f64 {
    let parts: Vec<f64> = m
        .par_chunks(SUM_CHUNK)
        .zip(a.par_chunks(SUM_CHUNK))
        .zip(b.par_chunks(SUM_CHUNK))
        .map(|((m, a), b)| {
            m.iter()
                .zip(a)
                .zip(b)
                .map(|((&m, &a), &b)| m as f64 * a as f64 * b as f64)
                .sum::<f64>()
        })
        .collect();
    parts.iter().sum()
}

/// out_i = (G y)_i for every fluid particle, zero at wall particles.
fn gradient(nbr: &Neighbours, ms: &[Real], pg: &[Vec3A], wall: Wall, y: &[Real], out: &mut [Vec3A]) {
    out.par_iter_mut()
        .enumerate()
        .with_min_len(MIN_LEN)
        .for_each(|(i, o)| {
            if wall.at(i) {
                *o = Vec3A::ZERO;
                return;
            }
            let yi = y[i];
            let mut acc = pg[i] * (MIRROR * yi);
            for (j, g) in nbr.of(i) {
                acc += g * (ms[j] * (yi + y[j]));
            }
            *o = acc;
        });
}

/// out_i = (D v)_i for every fluid particle (wall particles read at their `v`), zero at
/// wall particles.
fn divergence(nbr: &Neighbours, ms: &[Real], pg: &[Vec3A], wall_rate: Option<&[Real]>, wall: Wall, v: &[Vec3A], out: &mut [Real]) {
    out.par_iter_mut()
        .enumerate()
        .with_min_len(MIN_LEN)
        .for_each(|(i, o)| {
            if wall.at(i) {
                *o = 0.0;
                return;
            }
            let vi = v[i];
            let mut div = mirror_d() * (vi.dot(pg[i]) - wall_rate.map_or(0.0, |r| r[i]));
            for (j, g) in nbr.of(i) {
                div += ms[j] * (vi - v[j]).dot(g);
            }
            *o = div;
        });
}

impl Simulation {
    /// One solve on `p.u`: the constant-density one (`density`) or the divergence-free
    /// one. Returns the iterations and the mean error reached.
    pub(super) fn solve_with(
        &mut self,
        s: &mut Dfsph,
        dt: Real,
        density: bool,
    ) -> Result<(u32, f64), SimError> {
        let kind = if density {
            Kind {
                tol: s.settings.density_tolerance,
                min_iter: 2,
                name: "density",
                density,
            }
        } else {
            Kind {
                tol: s.settings.divergence_tolerance,
                min_iter: 1,
                name: "divergence",
                density,
            }
        };
        let rho0 = s.rest;
        let n = self.p.len();
        let fluid = s.fluid;
        for v in [&mut s.y, &mut s.r, &mut s.dir, &mut s.q] {
            v.resize(n, 0.0);
        }
        s.w.resize(n, Vec3A::ZERO);
        s.fixed.clear();
        s.fixed.extend(self.p.id.iter().map(|&id| id >= fluid));
        self.warm_start(s, dt, &kind);
        // Active-set rounds: CG on the particles not fixed; then (density solve) release
        // those whose pressure came out negative and take in those the corrections
        // compressed, until the set stays.
        let mut l = 0;
        let mut error;
        let mut round = 0;
        loop {
            let changed = self.residual(s, dt, &kind, round == 0);
            error = self.error_of(s, &kind);
            if round > 0 && changed == 0 {
                break;
            }
            if round > 0 && l >= s.settings.max_iterations {
                break;
            }
            let (iters, _) = self.conjugate_gradient(s, dt, &kind, l)?;
            l += iters;
            round += 1;
            if !kind.density || round >= ROUNDS {
                error = self.error_of(s, &kind);
                break;
            }
            self.release_negative(s, dt);
        }
        if l >= s.settings.max_iterations && error > kind.tol {
            s.warnings.push(SolverWarning {
                step: self.step,
                time: self.time,
                solve: kind.name.to_string(),
                iterations: l,
                error,
                tolerance: kind.tol,
            });
        }
        if std::env::var("DF_DEBUG").is_ok() && self.step % 40 == 0 {
            let act = s.fixed.iter().filter(|&&f| !f).count();
            let ysum: f64 = s.y.iter().map(|&y| y as f64).sum();
            let ke: f64 = (0..self.p.len()).filter(|&i| self.p.id[i] < s.fluid).map(|i| 0.5 * self.p.mass[i] as f64 * self.p.u[i].length_squared() as f64).sum();
            let umax = (0..self.p.len()).filter(|&i| self.p.id[i] < s.fluid).map(|i| self.p.u[i].length()).fold(0.0f32, f32::max);
            eprintln!("step {} {}: {} iterations {} rounds, error {:.3e}, active {}, mean y {:.4e} ke {ke:.3e} umax {umax:.3e}", self.step, kind.name, l, round, error, act, ysum / self.len() as f64);
        }
        // kappa = rho y, for the output and the next step's warm start.
        let kappa = if density {
            &mut s.kappa
        } else {
            &mut s.kappa_v
        };
        let rho = &self.p.rho;
        kappa
            .par_iter_mut()
            .zip(s.y.par_iter())
            .zip(rho.par_iter())
            .for_each(|((k, &y), &r)| *k = y * r);
        Ok((l, error))
    }

    /// The residual e = offset + dt D u of the current velocity into `s.r` (zero where
    /// fixed). For the density solve it first updates the active set: at the first round
    /// a particle is solved for if e > 0 or its warm-start y > 0; later, a fixed fluid
    /// particle joins when the corrections compressed it by more than the tolerance.
    /// Returns how many joined.
    fn residual(&mut self, s: &mut Dfsph, dt: Real, kind: &Kind, first: bool) -> usize {
        let p = &self.p;
        let wall = Wall {
            id: &p.id,
            fluid: s.fluid,
        };
        let (ms, pg, nbr) = (&p.mass, &s.plane_grad, &s.nbr);
        if !first {
            divergence(nbr, ms, pg, Some(&s.wall_rate), wall, &p.u, &mut s.r);
        }
        let (rho, rest) = (&p.rho, s.rest);
        let join = kind.tol as Real * rest;
        let joined = std::sync::atomic::AtomicUsize::new(0);
        s.r.par_iter_mut()
            .zip(s.y.par_iter())
            .zip(s.fixed.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_LEN)
            .for_each(|(i, ((r, &y), fixed))| {
                if wall.at(i) {
                    *r = 0.0;
                    return;
                }
                let e = if kind.density { rho[i] - rest } else { 0.0 } + dt * *r;
                if kind.density {
                    let active = if first {
                        e > 0.0 || y > 0.0
                    } else {
                        !*fixed || e > join
                    };
                    if !first && active && *fixed {
                        joined.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    }
                    *fixed = !active;
                }
                *r = if *fixed { 0.0 } else { e };
            });
        joined.into_inner()
    }

    /// The solve's error: the mean compression max(e, 0) / rest (density) or mean |e| /
    /// rest (divergence) over the fluid, from `s.r`.
    fn error_of(&self, s: &Dfsph, kind: &Kind) -> f64 {
        let parts: Vec<f64> = s
            .r
            .par_chunks(SUM_CHUNK)
            .map(|c| {
                c.iter()
                    .map(|&e| e.abs() as f64)
                    .sum::<f64>()
            })
            .collect();
        parts.iter().sum::<f64>() / (self.len().max(1) as f64 * s.rest as f64)
    }

    /// Density solve: sets y = 0 where it came out negative (a pressure may only push),
    /// with its velocity change, and fixes those particles.
    fn release_negative(&mut self, s: &mut Dfsph, dt: Real) {
        let p = &mut self.p;
        let wall = Wall {
            id: &p.id,
            fluid: s.fluid,
        };
        s.dir
            .par_iter_mut()
            .zip(s.y.par_iter_mut())
            .zip(s.fixed.par_iter_mut())
            .with_min_len(1024)
            .for_each(|((d, y), fixed)| {
                if *y < 0.0 {
                    *d = -*y;
                    *y = 0.0;
                    *fixed = true;
                } else {
                    *d = 0.0;
                }
            });
        let (ms, pg, nbr) = (&p.mass, &s.plane_grad, &s.nbr);
        gradient(nbr, ms, pg, wall, &s.dir, &mut s.w);
        p.u.par_iter_mut()
            .zip(s.w.par_iter())
            .with_min_len(1024)
            .for_each(|(u, &w)| *u -= w * dt);
    }

    /// y = last step's kappa / rho (projected on y >= 0 for the density solve), applied to
    /// the velocity; leaves D u of the corrected velocity in `s.r`.
    fn warm_start(&mut self, s: &mut Dfsph, dt: Real, kind: &Kind) {
        let p = &mut self.p;
        let kappa = if kind.density { &s.kappa } else { &s.kappa_v };
        let warm = warm_start_on() && (kind.density || std::env::var("DF_WARMV").is_ok());
        let wall = Wall {
            id: &p.id,
            fluid: s.fluid,
        };
        s.y.par_iter_mut()
            .zip(kappa.par_iter())
            .zip(p.rho.par_iter())
            .zip(s.fixed.par_iter())
            .for_each(|(((y, &k), &r), &fixed)| {
                *y = if fixed || !warm {
                    0.0
                } else if kind.density {
                    (k / r).max(0.0)
                } else {
                    k / r
                };
            });
        let (ms, pg, nbr) = (&p.mass, &s.plane_grad, &s.nbr);
        if warm {
            gradient(nbr, ms, pg, wall, &s.y, &mut s.w);
            p.u.par_iter_mut()
                .zip(s.w.par_iter())
                .with_min_len(1024)
                .for_each(|(u, &w)| *u -= w * dt);
        }
        divergence(nbr, ms, pg, Some(&s.wall_rate), wall, &p.u, &mut s.r);
    }

    /// Preconditioned CG on A dy = r from the residual in `s.r` over the particles not in
    /// `s.fixed`; adds dy to `s.y` and -dt G dy to `p.u`.
    fn conjugate_gradient(
        &mut self,
        s: &mut Dfsph,
        dt: Real,
        kind: &Kind,
        done: u32,
    ) -> Result<(u32, f64), SimError> {
        let rho0 = s.rest as f64;
        let n_fluid = self.len().max(1) as f64;
        let max_iter = s.settings.max_iterations.saturating_sub(done);
        let p = &mut self.p;
        let (rho, ms, id) = (&p.rho, &p.mass, &p.id);
        let (alpha, pg, nbr) = (&s.alpha, &s.plane_grad, &s.nbr);
        let wall = Wall {
            id,
            fluid: s.fluid,
        };
        let dt2 = dt * dt;
        let precondition = |r: &[Real], z: &mut [Real]| {
            z.par_iter_mut()
                .zip(r.par_iter())
                .enumerate()
                .with_min_len(1024)
                .for_each(|(i, (z, &r))| *z = r * alpha[i] / (rho[i] * dt2));
        };
        let metric = |r: &[Real]| -> f64 {
            let parts: Vec<f64> = r
                .par_chunks(SUM_CHUNK)
                .map(|c| {
                    c.iter()
                        .map(|&e| e.abs() as f64)
                        .sum::<f64>()
                })
                .collect();
            parts.iter().sum::<f64>() / (n_fluid * rho0)
        };
        let start = metric(&s.r);
        let mut error = start;
        // z in q, the search direction in dir.
        precondition(&s.r, &mut s.q);
        s.dir.copy_from_slice(&s.q);
        let mut rz = dot(ms, &s.r, &s.q);
        let mut l = 0u32;
        loop {
            if l + done >= kind.min_iter && error <= kind.tol {
                break;
            }
            if l >= max_iter {
                break;
            }
            if rz <= 0.0 {
                // The residual is zero on the active set (or the preconditioner is).
                break;
            }
            gradient(nbr, ms, pg, wall, &s.dir, &mut s.w);
            divergence(nbr, ms, pg, None, wall, &s.w, &mut s.q);
            s.q.par_iter_mut()
                .zip(s.fixed.par_iter())
                .with_min_len(1024)
                .for_each(|(q, &fixed)| *q = if fixed { 0.0 } else { *q * dt2 });
            let pq = dot(ms, &s.dir, &s.q);
            if !(pq > 0.0) {
                if !pq.is_finite() {
                    return Err(non_finite(self.step, self.time, id, &s.q, "A p"));
                }
                break;
            }
            let a = (rz / pq) as Real;
            s.y.par_iter_mut()
                .zip(s.dir.par_iter())
                .with_min_len(1024)
                .for_each(|(y, &d)| *y += a * d);
            p.u.par_iter_mut()
                .zip(s.w.par_iter())
                .with_min_len(1024)
                .for_each(|(u, &w)| *u -= w * (a * dt));
            s.r.par_iter_mut()
                .zip(s.q.par_iter())
                .with_min_len(1024)
                .for_each(|(r, &q)| *r -= a * q);
            l += 1;
            error = metric(&s.r);
            if !error.is_finite() {
                return Err(non_finite(self.step, self.time, id, &s.r, "residual"));
            }
            if l >= kind.min_iter && error > DIVERGED * start.max(kind.tol) {
                let i = (0..s.r.len())
                    .max_by(|&a, &b| s.r[a].abs().total_cmp(&s.r[b].abs()))
                    .unwrap_or(0);
                return Err(SimError::SolverDiverged {
                    step: self.step,
                    time: self.time,
                    solve: kind.name,
                    particle: id[i],
                    quantity: if kind.density {
                        "predicted compression"
                    } else {
                        "compression rate x dt"
                    },
                    value: (s.r[i] as f64 / rho0).abs(),
                    start,
                    reached: error,
                });
            }
            precondition(&s.r, &mut s.q);
            let rz_new = dot(ms, &s.r, &s.q);
            let beta = (rz_new / rz) as Real;
            rz = rz_new;
            s.dir
                .par_iter_mut()
                .zip(s.q.par_iter())
                .with_min_len(1024)
                .for_each(|(d, &z)| *d = z + beta * *d);
        }
        Ok((l, error))
    }
}

/// The error for a non-finite value in `v` (the lowest id among them).
fn non_finite(step: u64, time: f64, id: &[u32], v: &[Real], what: &str) -> SimError {
    let i = (0..v.len())
        .filter(|&i| !v[i].is_finite())
        .min_by_key(|&i| id[i])
        .unwrap_or(0);
    SimError::NonFinite {
        step,
        time,
        particle: id[i],
        quantity: "pressure",
        value: format!("{what} {}", v[i]),
    }
}
fn mirror_d() -> Real { std::env::var("DF_MD").map_or(2.0, |v| v.parse().unwrap()) }
