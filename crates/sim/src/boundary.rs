//! Boundaries: the floor (plane y = 0), and optional planes on the domain's faces (the
//! scene's `domain.walls`; not the wall particles of `walls.rs`).
//!
//! A particle that would cross a boundary is put back on it, its normal velocity into
//! the boundary is removed (inelastic contact), and its tangential velocity is reduced
//! by Coulomb friction: by at most `friction` times the removed normal speed, never
//! reversing it. No particle ever ends a step beyond a boundary.

use crate::Real;
use glam::Vec3A;

/// The planes particles may not cross.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Boundaries {
    pub floor: bool,
    pub face_planes: bool,
    pub min: Vec3A,
    pub max: Vec3A,
    pub friction: Real,
    /// Axes along which the domain wraps: a particle leaving through one face re-enters
    /// through the opposite one.
    pub periodic: [bool; 3],
}

impl Boundaries {
    /// Applies every boundary to one particle.
    #[inline]
    pub fn apply(&self, x: &mut Vec3A, u: &mut Vec3A) {
        self.wrap(x);
        // On the plane counts as contact too, so a resting particle keeps no velocity
        // into it after the second half kick.
        if self.floor && x.y <= 0.0 {
            x.y = 0.0;
            self.contact(u, 1, 1.0);
        }
        if self.face_planes {
            for axis in (0..3).filter(|&a| !self.periodic[a]) {
                if x[axis] <= self.min[axis] {
                    x[axis] = self.min[axis];
                    self.contact(u, axis, 1.0);
                } else if x[axis] >= self.max[axis] {
                    x[axis] = self.max[axis];
                    self.contact(u, axis, -1.0);
                }
            }
        }
    }

    /// Wraps a position along the periodic axes only (wall particles get this alone).
    #[inline]
    pub fn wrap(&self, x: &mut Vec3A) {
        for axis in 0..3 {
            if self.periodic[axis] {
                let l = self.max[axis] - self.min[axis];
                if x[axis] < self.min[axis] {
                    x[axis] += l;
                } else if x[axis] >= self.max[axis] {
                    x[axis] -= l;
                }
            }
        }
    }

    /// Removes the velocity component into the wall of inward normal `sign * e_axis`, and
    /// applies friction to the rest.
    #[inline]
    fn contact(&self, u: &mut Vec3A, axis: usize, sign: Real) {
        let un = u[axis] * sign;
        if un >= 0.0 {
            return;
        }
        u[axis] = 0.0;
        let speed = u.length();
        if speed > 0.0 {
            let keep = (1.0 - self.friction * (-un) / speed).max(0.0);
            *u *= keep;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_stops_penetration_and_friction_is_coulomb() {
        let b = Boundaries {
            floor: true,
            face_planes: false,
            min: Vec3A::splat(-1.0),
            max: Vec3A::splat(1.0),
            friction: 0.5,
            periodic: [false; 3],
        };
        let (mut x, mut u) = (Vec3A::new(0.0, -0.01, 0.0), Vec3A::new(2.0, -1.0, 0.0));
        b.apply(&mut x, &mut u);
        assert_eq!(x.y, 0.0);
        assert_eq!(u.y, 0.0);
        // Tangential speed 2 reduced by 0.5 * 1.
        assert!((u.x - 1.5).abs() < 1e-6);
        // Friction never reverses the sliding direction.
        let (mut x, mut u) = (Vec3A::new(0.0, -0.01, 0.0), Vec3A::new(0.1, -10.0, 0.0));
        b.apply(&mut x, &mut u);
        assert_eq!(u, Vec3A::ZERO);
    }

    #[test]
    fn face_planes_keep_particles_inside() {
        let b = Boundaries {
            floor: false,
            face_planes: true,
            min: Vec3A::ZERO,
            max: Vec3A::ONE,
            friction: 0.0,
            periodic: [false; 3],
        };
        let (mut x, mut u) = (Vec3A::new(1.2, 0.5, -0.1), Vec3A::new(1.0, 0.3, -1.0));
        b.apply(&mut x, &mut u);
        assert_eq!(x, Vec3A::new(1.0, 0.5, 0.0));
        assert_eq!(u, Vec3A::new(0.0, 0.3, 0.0));
    }
}
