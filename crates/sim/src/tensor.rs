//! Symmetric 3x3 tensors (strains and stresses), stored as six components.

use crate::Real;
use glam::{Mat3, Vec3A};
use std::ops::{Add, AddAssign, Mul, Sub};

/// A symmetric 3x3 tensor: `[xx, yy, zz, xy, xz, yz]`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sym3 {
    pub xx: Real,
    pub yy: Real,
    pub zz: Real,
    pub xy: Real,
    pub xz: Real,
    pub yz: Real,
}

impl Sym3 {
    pub const ZERO: Sym3 = Sym3 {
        xx: 0.0,
        yy: 0.0,
        zz: 0.0,
        xy: 0.0,
        xz: 0.0,
        yz: 0.0,
    };

    /// `s` times the identity.
    #[inline]
    pub fn diagonal(s: Real) -> Sym3 {
        Sym3 {
            xx: s,
            yy: s,
            zz: s,
            ..Sym3::ZERO
        }
    }

    /// The symmetric part of `m`, 0.5 (m + m^T) (paper eq. 9).
    #[inline]
    pub fn sym_part(m: &Mat3) -> Sym3 {
        let (c0, c1, c2) = (m.x_axis, m.y_axis, m.z_axis); // columns: c_b[a] = m_ab
        Sym3 {
            xx: c0.x,
            yy: c1.y,
            zz: c2.z,
            xy: 0.5 * (c1.x + c0.y),
            xz: 0.5 * (c2.x + c0.z),
            yz: 0.5 * (c2.y + c1.z),
        }
    }

    #[inline]
    pub fn trace(&self) -> Real {
        self.xx + self.yy + self.zz
    }

    /// The deviator, `self - tr/3 I` (paper eq. 10).
    #[inline]
    pub fn deviator(&self) -> Sym3 {
        let m = self.trace() / 3.0;
        Sym3 {
            xx: self.xx - m,
            yy: self.yy - m,
            zz: self.zz - m,
            ..*self
        }
    }

    /// `A : A`, the sum of squares of all nine components (= tr(A^2) for symmetric A).
    #[inline]
    pub fn double_dot_self(&self) -> Real {
        self.xx * self.xx
            + self.yy * self.yy
            + self.zz * self.zz
            + 2.0 * (self.xy * self.xy + self.xz * self.xz + self.yz * self.yz)
    }

    /// Frobenius norm.
    #[inline]
    pub fn norm(&self) -> Real {
        self.double_dot_self().sqrt()
    }

    /// The tensor applied to a vector, `A . v`.
    #[inline]
    pub fn dot(&self, v: Vec3A) -> Vec3A {
        Vec3A::new(
            self.xx * v.x + self.xy * v.y + self.xz * v.z,
            self.xy * v.x + self.yy * v.y + self.yz * v.z,
            self.xz * v.x + self.yz * v.y + self.zz * v.z,
        )
    }

    /// True when every component is finite.
    #[inline]
    pub fn is_finite(&self) -> bool {
        self.xx.is_finite()
            && self.yy.is_finite()
            && self.zz.is_finite()
            && self.xy.is_finite()
            && self.xz.is_finite()
            && self.yz.is_finite()
    }
}

/// A symmetric tensor as two SIMD vectors, `diag = (xx, yy, zz)` and `off = (xy, xz, yz)`,
/// for the momentum pass, where `(S_i + S_j) . g` runs once per pair.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sym3A {
    pub diag: Vec3A,
    pub off: Vec3A,
}

impl Sym3A {
    pub const ZERO: Sym3A = Sym3A {
        diag: Vec3A::ZERO,
        off: Vec3A::ZERO,
    };

    /// `A . v` with swizzles: row x is xx vx + xy vy + xz vz, and so on.
    #[inline]
    pub fn dot(&self, v: Vec3A) -> Vec3A {
        use glam::Vec3Swizzles;
        self.diag * v + self.off.xxy() * v.yxx() + self.off.yzz() * v.zzy()
    }
}

impl From<Sym3> for Sym3A {
    #[inline]
    fn from(s: Sym3) -> Sym3A {
        Sym3A {
            diag: Vec3A::new(s.xx, s.yy, s.zz),
            off: Vec3A::new(s.xy, s.xz, s.yz),
        }
    }
}

impl Add for Sym3A {
    type Output = Sym3A;
    #[inline]
    fn add(self, o: Sym3A) -> Sym3A {
        Sym3A {
            diag: self.diag + o.diag,
            off: self.off + o.off,
        }
    }
}

impl Add for Sym3 {
    type Output = Sym3;
    #[inline]
    fn add(self, o: Sym3) -> Sym3 {
        Sym3 {
            xx: self.xx + o.xx,
            yy: self.yy + o.yy,
            zz: self.zz + o.zz,
            xy: self.xy + o.xy,
            xz: self.xz + o.xz,
            yz: self.yz + o.yz,
        }
    }
}

impl Sub for Sym3 {
    type Output = Sym3;
    #[inline]
    fn sub(self, o: Sym3) -> Sym3 {
        self + o * -1.0
    }
}

impl AddAssign for Sym3 {
    #[inline]
    fn add_assign(&mut self, o: Sym3) {
        *self = *self + o;
    }
}

impl Mul<Real> for Sym3 {
    type Output = Sym3;
    #[inline]
    fn mul(self, s: Real) -> Sym3 {
        Sym3 {
            xx: self.xx * s,
            yy: self.yy * s,
            zz: self.zz * s,
            xy: self.xy * s,
            xz: self.xz * s,
            yz: self.yz * s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deviator_is_traceless_and_norm_counts_off_diagonals_twice() {
        let a = Sym3 {
            xx: 1.0,
            yy: 2.0,
            zz: 6.0,
            xy: 0.5,
            xz: -1.0,
            yz: 2.0,
        };
        assert!(a.deviator().trace().abs() < 1e-6);
        let full = [[1.0f32, 0.5, -1.0], [0.5, 2.0, 2.0], [-1.0, 2.0, 6.0]];
        let frob: f32 = full.iter().flatten().map(|v| v * v).sum::<f32>().sqrt();
        assert!((a.norm() - frob).abs() < 1e-6);
        let v = Vec3A::new(0.3, -0.7, 1.1);
        let mv = Mat3::from_cols_array_2d(&full) * glam::Vec3::from(v);
        assert!((a.dot(v) - Vec3A::from(mv)).length() < 1e-6);
        assert!((Sym3A::from(a).dot(v) - Vec3A::from(mv)).length() < 1e-6);
    }

    #[test]
    fn sym_part_of_outer_product() {
        // m_ab = u_a g_b, built as columns like the velocity-gradient sum does.
        let (u, g) = (Vec3A::new(1.0, 2.0, 3.0), Vec3A::new(-1.0, 0.5, 2.0));
        let m = Mat3::from_cols((u * g.x).into(), (u * g.y).into(), (u * g.z).into());
        let s = Sym3::sym_part(&m);
        assert_eq!(s.xy, 0.5 * (u.x * g.y + u.y * g.x));
        assert_eq!(s.yz, 0.5 * (u.y * g.z + u.z * g.y));
        assert_eq!(s.zz, u.z * g.z);
    }
}
