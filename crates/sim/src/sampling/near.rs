//! A particle's nearby triangles, kept between its nearest-surface-point queries.
//!
//! The relaxation asks for the surface point nearest to each moving particle once or twice
//! an iteration, 60 + 30 iterations, while the particle moves at most `MAX_MOVE` spacings
//! an iteration: the same few triangles answer again and again. A [`Near`] holds, from a
//! full query at `at` whose answer lay at distance `d` (or none within the reach `R`),
//! every triangle within `min(d, R) + MARGIN` of `at`; while the particle stays within
//! `MARGIN / 2` of `at` its nearest triangle is among them, so a scan of them gives the
//! full query's answer exactly (same point, same tie rule). Why: at `p`, `|p - at| <= m/2`,
//! the answer lies at most `d + m/2` from `p` (the old nearest point is that near), so at
//! most `d + m` from `at`; and any point within the reach of `p` lies within `R + m/2` of
//! `at`. On the paper's bunny a full query tests 33 triangles (3,674 in the mesh); a
//! particle's list holds ~26, nearest first, of which a query tests the first few.

use glam::DVec3;

/// How far beyond the last answer the list reaches, in spacings (a particle refreshes it
/// after going half of this: every 3 or more iterations at `MAX_MOVE`). On the paper's
/// bunny 0.3 took 1.4% fewer of the set-up's instructions than 0.5 (shorter lists to
/// find, though more often), 0.2 the same as 0.3, 1.0 3% more.
pub(super) const MARGIN: f64 = 0.3;

/// One particle's nearby triangles (empty until its first query).
#[derive(Clone, Debug, Default)]
pub(super) struct Near {
    /// Where the list was made; `None` until then.
    pub at: Option<DVec3>,
    /// The triangles within the list's radius of `at`, each with its distance from `at`,
    /// nearest first (ties by index).
    pub tris: Vec<(u32, f64)>,
}

impl Near {
    /// `|p - at|` if a query at `p` may be answered from the list (`p` within `m / 2` of
    /// where it was made, `m` the margin in metres), else `None`.
    pub fn covers(&self, p: DVec3, m: f64) -> Option<f64> {
        self.at
            .map(|a| (p - a).length())
            .filter(|&go| go <= 0.5 * m)
    }
}
