//! The relaxation of a conforming sample: particle shifting (Lind et al. 2012) over the
//! band near the surface, with a hard core that keeps every pair at least the sample's
//! least spacing apart.

use glam::DVec3;
use rayon::prelude::*;

use super::density::densify;
use super::lists::Lists;
use super::near::Near;
use super::{Surface, BAND, H_RATIO, MIN_DEPTH, MIN_GAP, RELAX_ITERATIONS, SHELL_DEPTH};

/// Shifting coefficient D in units of h^2.
const SHIFT: f64 = 0.25;
/// Largest move of one particle in one iteration, in spacings.
pub(super) const MAX_MOVE: f64 = 0.05;
/// The neighbour lists' skin, in spacings: they hold every pair within `2h + SKIN dx` and
/// are rebuilt once the two particles that have moved most since they were built have
/// gone `SKIN dx` together (no pair can then have closed in from outside the lists'
/// radius to within `2h`: see [`Lists::stale`]).
pub(super) const SKIN: f64 = 0.4;
/// The lists' pool's skin beyond theirs, in spacings: the pool is refreshed once the two
/// particles that have gone most from their rows' anchors have gone this far together
/// (see [`Lists::rebuild`]). On the paper's bunny 0.5 and 1.0 took more of the set-up's
/// instructions (more whole rebuilds; longer rows to filter).
pub(super) const POOL_SKIN: f64 = 0.8;
/// Samples of the plane marginal's table over [0, 2h].
const TABLE: usize = 512;

/// Relaxes the band near the surface; the interior points first, then the shell. No
/// iteration brings a pair nearer than `min(MIN_GAP dx, its distance before)`: a move is
/// taken only if it keeps that distance to every neighbour, whether the neighbour moves
/// in the same iteration or not, so the sample's least spacing is at least
/// `min(MIN_GAP dx, the starting sample's least spacing)`.
pub(super) fn relax(
    s: &impl Surface,
    interior: Vec<DVec3>,
    shell: Vec<DVec3>,
    dx: f64,
) -> Vec<DVec3> {
    let n_int = interior.len();
    let mut x = interior;
    x.extend(shell);
    let h = H_RATIO * dx;
    // The particles that move: the shell, and the interior within BAND spacings.
    let moving: Vec<usize> = (0..x.len())
        .into_par_iter()
        .filter(|&i| {
            i >= n_int
                || s.nearest(x[i])
                    .is_some_and(|(q, _)| (x[i] - q).length() < BAND * dx)
        })
        .collect();
    let marginal = Marginal::new(h);
    let mut lists = Lists::new(&x, &moving, 2.0 * h + SKIN * dx, POOL_SKIN * dx);
    let mut cand = x.clone();
    let mut near = vec![Near::default(); moving.len()];
    for _ in 0..RELAX_ITERATIONS {
        if lists.stale(&x, &moving, SKIN * dx) {
            lists.rebuild(&x, &moving);
        }
        let next: Vec<DVec3> = moving
            .par_iter()
            .zip(near.par_iter_mut())
            .enumerate()
            .map(|(k, (&i, nr))| {
                let (mv, depth) = shift(s, &x, i, lists.of(k), n_int, &marginal, dx, nr);
                // An interior particle deeper than MIN_DEPTH by more than its move stays
                // deep (the distance to the surface changes by at most the move): no
                // second nearest-point query.
                if i < n_int && depth > (MIN_DEPTH + MAX_MOVE) * dx {
                    x[i] + mv
                } else {
                    constrain_near(s, x[i] + mv, i >= n_int, dx, nr)
                }
            })
            .collect();
        accept(
            &mut x,
            &mut cand,
            moving.iter().copied().zip(next),
            |k| lists.of(k),
            dx,
        );
    }
    densify(s, &mut x, &moving, n_int, dx, &mut near, lists);
    x
}

/// Takes the proposed positions `proposed` (particle index, position) of the moving
/// particles, the `k`-th with the neighbours `nbrs(k)`: a move is taken only if it keeps
/// the particle at least `min(MIN_GAP dx, its distance before)` from every neighbour,
/// whether the neighbour moves too or not. `cand` equals `x` on entry and on return.
pub(super) fn accept<'a>(
    x: &mut [DVec3],
    cand: &mut [DVec3],
    proposed: impl Iterator<Item = (usize, DVec3)>,
    nbrs: impl Fn(usize) -> &'a [u32] + Sync,
    dx: f64,
) {
    let moving: Vec<usize> = proposed
        .map(|(i, p)| {
            cand[i] = p;
            i
        })
        .collect();
    let gap = MIN_GAP * dx;
    let gap2 = gap.powi(2);
    let (xr, cr) = (&*x, &*cand);
    // Each particle's proposed step (0 for those that do not move): a pair farther apart
    // than the least spacing plus both steps (and a margin far above rounding) keeps it
    // whatever happens, and needs neither of the two distances after.
    let mut step = vec![0.0; x.len()];
    for &i in &moving {
        step[i] = (cr[i] - xr[i]).length();
    }
    let ok: Vec<bool> = moving
        .par_iter()
        .enumerate()
        .map(|(k, &i)| {
            let reach = gap + step[i] + 1e-9 * dx;
            cr[i] == xr[i]
                || nbrs(k).iter().all(|&j| {
                    let j = j as usize;
                    let before = xr[i].distance_squared(xr[j]);
                    let far = reach + step[j];
                    if before >= far * far {
                        return true;
                    }
                    let lim = gap2.min(before);
                    cr[i].distance_squared(xr[j]) >= lim && cr[i].distance_squared(cr[j]) >= lim
                })
        })
        .collect();
    for (&i, take) in moving.iter().zip(ok) {
        if take {
            x[i] = cand[i];
        } else {
            cand[i] = x[i];
        }
    }
}

/// The shifting move of particle `i`, `-D grad C` with `C = sum_j dx^3 W(x - x_j, h)`, less
/// the gradient a continuum filling the body would give (the half-space below the nearest
/// surface point: what is left is the sample's unevenness, not the free surface, which
/// would pull the band outwards), at most `MAX_MOVE dx`. A shell particle is spread by the
/// shell alone (the interior's unevenness would clump it), an interior one by every
/// neighbour. Also an interior particle's depth below the surface along the normal there
/// (at most its distance to the surface; infinite beyond `BAND + 1` spacings, 0 for the
/// shell).
#[allow(clippy::too_many_arguments)]
fn shift(
    s: &impl Surface,
    x: &[DVec3],
    i: usize,
    nbrs: &[u32],
    n_int: usize,
    marginal: &Marginal,
    dx: f64,
    near: &mut Near,
) -> (DVec3, f64) {
    let h = H_RATIO * dx;
    let vol = dx.powi(3);
    let mut grad = DVec3::ZERO;
    // The row is ascending: a shell particle's skips its interior prefix.
    let from = if i >= n_int {
        nbrs.partition_point(|&j| (j as usize) < n_int)
    } else {
        0
    };
    for &j in &nbrs[from..] {
        let j = j as usize;
        let d = x[i] - x[j];
        let r = d.length();
        if r > 0.0 && r < 2.0 * h {
            grad += vol * dw(r, h) * d / r;
        }
    }
    let mut depth = 0.0;
    if i < n_int {
        depth = f64::INFINITY;
        if let Some((q, n)) = s.nearest_near(x[i], near) {
            depth = (q - x[i]).dot(n);
            grad += marginal.at(depth) * n;
        }
    }
    let mv = -SHIFT * h * h * grad;
    let l = mv.length();
    let mv = if l > MAX_MOVE * dx {
        mv * (MAX_MOVE * dx / l)
    } else {
        mv
    };
    (mv, depth)
}

/// `p` put back where it may be: a shell particle (`shell`) onto the offset surface
/// `SHELL_DEPTH` deep, an interior one at least `MIN_DEPTH` deep.
pub(super) fn constrain(s: &impl Surface, p: DVec3, shell: bool, dx: f64) -> DVec3 {
    place(s.nearest(p), p, shell, dx)
}

/// [`constrain`] for a particle that keeps its nearby triangles in `near`.
pub(super) fn constrain_near(
    s: &impl Surface,
    p: DVec3,
    shell: bool,
    dx: f64,
    near: &mut Near,
) -> DVec3 {
    place(s.nearest_near(p, near), p, shell, dx)
}

/// `p` put back where it may be, given its nearest surface point and the normal there.
fn place(nearest: Option<(DVec3, DVec3)>, p: DVec3, shell: bool, dx: f64) -> DVec3 {
    let Some((q, n)) = nearest else {
        return p;
    };
    // Away from the nearest surface point q, inwards (along the normal if p went
    // outside): points sharing a nearest vertex or edge stay apart.
    let d = p - q;
    let (dir, depth) = if d.dot(n) < 0.0 && d.length() > 1e-9 * dx {
        (d / d.length(), d.length())
    } else {
        (-n, 0.0)
    };
    if shell {
        q + SHELL_DEPTH * dx * dir
    } else if depth < MIN_DEPTH * dx {
        q + MIN_DEPTH * dx * dir
    } else {
        p
    }
}

/// The cubic spline's dW/dr (3-D normalisation) at distance `r`.
pub(super) fn dw(r: f64, h: f64) -> f64 {
    let q = r / h;
    let sigma = 1.0 / (std::f64::consts::PI * h.powi(4));
    if q < 1.0 {
        sigma * (-3.0 * q + 2.25 * q * q)
    } else if q < 2.0 {
        -0.75 * sigma * (2.0 - q).powi(2)
    } else {
        0.0
    }
}

/// The cubic spline's plane marginal P(s) = 2 pi int_|s|^2h W(r) r dr, tabulated: the
/// kernel's mass per unit thickness at distance `s` from a plane, i.e. the rate at which a
/// continuum half-space's share of the kernel grows with the depth of its centre.
struct Marginal {
    step: f64,
    table: Vec<f64>,
}

impl Marginal {
    fn new(h: f64) -> Marginal {
        let step = 2.0 * h / TABLE as f64;
        let table = (0..=TABLE).map(|k| marginal(k as f64 * step, h)).collect();
        Marginal { step, table }
    }

    /// P(s), linear between the table's samples.
    fn at(&self, s: f64) -> f64 {
        let u = s.abs() / self.step;
        let k = u.floor() as usize;
        if k >= TABLE {
            return 0.0;
        }
        let f = u - k as f64;
        self.table[k] * (1.0 - f) + self.table[k + 1] * f
    }
}

/// P(s) by Simpson's rule (64 intervals).
fn marginal(s: f64, h: f64) -> f64 {
    let (a, b) = (s.abs(), 2.0 * h);
    if a >= b {
        return 0.0;
    }
    let sigma = 1.0 / (std::f64::consts::PI * h.powi(3));
    let w = |r: f64| {
        let q = r / h;
        let v = if q < 1.0 {
            1.0 - 1.5 * q * q + 0.75 * q * q * q
        } else {
            0.25 * (2.0 - q).powi(3)
        };
        sigma * v * r
    };
    let m = 64;
    let step = (b - a) / m as f64;
    let mut sum = w(a) + w(b);
    for k in 1..m {
        sum += if k % 2 == 1 { 4.0 } else { 2.0 } * w(a + k as f64 * step);
    }
    2.0 * std::f64::consts::PI * sum * step / 3.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marginal_table_matches_the_integral() {
        let h = 1.3;
        let m = Marginal::new(h);
        for k in 0..100 {
            let s = k as f64 * 0.027;
            assert!(
                (m.at(s) - marginal(s, h)).abs() < 1e-5 * marginal(0.0, h),
                "{s}"
            );
        }
        // The half-space's share grows from 0 to 1 with the depth: int_-2h^2h P = 1.
        let total: f64 = (0..4000)
            .map(|k| marginal(-2.0 * h + (k as f64 + 0.5) * h / 1000.0, h))
            .sum::<f64>()
            * h
            / 1000.0;
        assert!((total - 1.0).abs() < 1e-4, "{total}");
    }
}
