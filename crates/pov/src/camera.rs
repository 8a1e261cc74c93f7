//! Camera placement, in simulation coordinates (right-handed, `y` up, metres).
//!
//! Every camera looks from the `+z` side towards `-z`, so, with `y` up, sim `+x` is on the
//! right of the image. POV-Ray is left-handed; [`to_pov`] converts points and directions by
//! negating `z`, which keeps `+x` on the right (POV-Ray's default `right` is `+x`).

use crate::settings::CameraPreset;

/// A pinhole camera in sim coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Eye position (m).
    pub location: [f64; 3],
    /// Point at the image centre (m).
    pub look_at: [f64; 3],
    /// Horizontal field of view (degrees).
    pub angle: f64,
}

/// An axis-aligned box in sim coordinates (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl Bounds {
    /// The box around `points`, or `None` if there are none.
    pub fn of(points: &[[f32; 3]]) -> Option<Bounds> {
        let mut it = points.iter().filter(|p| p.iter().all(|v| v.is_finite()));
        let first = it.next()?.map(f64::from);
        let mut b = Bounds {
            min: first,
            max: first,
        };
        for p in it {
            for (k, &c) in p.iter().enumerate() {
                b.min[k] = b.min[k].min(c as f64);
                b.max[k] = b.max[k].max(c as f64);
            }
        }
        Some(b)
    }

    /// The smallest box holding both.
    pub fn union(self, o: Bounds) -> Bounds {
        let mut b = self;
        for k in 0..3 {
            b.min[k] = b.min[k].min(o.min[k]);
            b.max[k] = b.max[k].max(o.max[k]);
        }
        b
    }
}

/// Converts a point or direction from sim (right-handed) to POV-Ray (left-handed)
/// coordinates: `(x, y, z) -> (x, y, -z)`. Its own inverse.
pub fn to_pov(p: [f64; 3]) -> [f64; 3] {
    [p[0], p[1], -p[2]]
}

impl Camera {
    /// The camera of a preset; `auto` is fitted to `bounds` (falls back to `sphere_drop`
    /// when there is nothing to frame). `aspect` is width / height.
    pub fn from_preset(preset: CameraPreset, bounds: Option<Bounds>, aspect: f64) -> Camera {
        match (preset, bounds) {
            (CameraPreset::SphereDrop, _) | (CameraPreset::Auto, None) => Camera {
                location: [0.0, 2.5, 9.0],
                look_at: [0.0, 1.6, 0.0],
                angle: 45.0,
            },
            (CameraPreset::Bunny, _) => Camera {
                location: [2.0, 1.9, 6.0],
                look_at: [0.0, 0.9, 0.0],
                angle: 40.0,
            },
            (CameraPreset::Auto, Some(b)) => Camera::fit(b, aspect),
        }
    }

    /// Looks at the box (extended down to the floor `y = 0`) from the `+z` side, 15 degrees
    /// from above, from far enough that its bounding sphere fits the smaller field of view.
    pub fn fit(b: Bounds, aspect: f64) -> Camera {
        let min = [b.min[0], b.min[1].min(0.0), b.min[2]];
        let max = b.max;
        let centre = [
            0.5 * (min[0] + max[0]),
            0.5 * (min[1] + max[1]),
            0.5 * (min[2] + max[2]),
        ];
        let half = [
            0.5 * (max[0] - min[0]),
            0.5 * (max[1] - min[1]),
            0.5 * (max[2] - min[2]),
        ];
        let radius = (half[0] * half[0] + half[1] * half[1] + half[2] * half[2])
            .sqrt()
            .max(0.05);
        let angle: f64 = 45.0;
        let half_h = (angle.to_radians() / 2.0).tan();
        let half_v = half_h / aspect.max(1e-3);
        let half_fov = half_h.min(half_v).atan();
        let distance = 1.05 * radius / half_fov.sin();
        let elev = 15f64.to_radians();
        let dir = [0.0, elev.sin(), elev.cos()];
        Camera {
            location: [
                centre[0] + distance * dir[0],
                centre[1] + distance * dir[1],
                centre[2] + distance * dir[2],
            ],
            look_at: centre,
            angle,
        }
    }

    /// Where a sim point lands in the image, as `(u, v)` in `[-1, 1]`: `u` to the right,
    /// `v` up; `None` behind the camera. An independent model of POV-Ray's perspective
    /// camera (`look_at` with sky `y`, `right` = `x * aspect`), used by tests.
    pub fn project(&self, p: [f64; 3], aspect: f64) -> Option<(f64, f64)> {
        let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let cross = |a: [f64; 3], b: [f64; 3]| {
            [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ]
        };
        let norm = |a: [f64; 3]| {
            let l = dot(a, a).sqrt();
            [a[0] / l, a[1] / l, a[2] / l]
        };
        // Right-handed sim frame: forward f, right = f x up, true up = right x f.
        let f = norm(sub(self.look_at, self.location));
        let r = norm(cross(f, [0.0, 1.0, 0.0]));
        let u = cross(r, f);
        let d = sub(p, self.location);
        let depth = dot(d, f);
        if depth <= 0.0 {
            return None;
        }
        let half_h = (self.angle.to_radians() / 2.0).tan();
        let half_v = half_h / aspect;
        Some((dot(d, r) / depth / half_h, dot(d, u) / depth / half_v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_put_plus_x_on_the_right_and_up_up() {
        for preset in [CameraPreset::SphereDrop, CameraPreset::Bunny] {
            let c = Camera::from_preset(preset, None, 4.0 / 3.0);
            let (u0, v0) = c.project(c.look_at, 4.0 / 3.0).unwrap();
            assert!(u0.abs() < 1e-12 && v0.abs() < 1e-12);
            let t = c.look_at;
            let (ux, _) = c.project([t[0] + 0.5, t[1], t[2]], 4.0 / 3.0).unwrap();
            let (_, vy) = c.project([t[0], t[1] + 0.5, t[2]], 4.0 / 3.0).unwrap();
            assert!(ux > 0.05, "{preset}: +x at u = {ux}");
            assert!(vy > 0.05, "{preset}: +y at v = {vy}");
        }
    }

    #[test]
    fn sphere_drop_frames_the_drop_and_the_splash() {
        let c = Camera::from_preset(CameraPreset::SphereDrop, None, 4.0 / 3.0);
        // Top of a radius-1 sphere 2 m above the floor, and a splash of radius 3 on the floor.
        for p in [
            [0.0, 4.0, 0.0],
            [3.0, 0.0, 0.0],
            [-3.0, 0.0, 0.0],
            [0.0, 0.0, 3.0],
        ] {
            let (u, v) = c.project(p, 4.0 / 3.0).unwrap();
            assert!(u.abs() < 1.0 && v.abs() < 1.0, "{p:?} at ({u}, {v})");
        }
    }

    #[test]
    fn bunny_frames_a_two_metre_bunny_on_the_floor() {
        let c = Camera::from_preset(CameraPreset::Bunny, None, 4.0 / 3.0);
        for x in [-1.0, 1.0] {
            for z in [-1.0, 1.0] {
                for y in [0.0, 2.0] {
                    let (u, v) = c.project([x, y, z], 4.0 / 3.0).unwrap();
                    assert!(
                        u.abs() < 0.95 && v.abs() < 0.95,
                        "({x},{y},{z}) at ({u}, {v})"
                    );
                }
            }
        }
    }

    #[test]
    fn auto_fits_every_corner_of_the_box() {
        let b = Bounds {
            min: [-2.0, 0.3, -1.0],
            max: [1.0, 3.0, 2.5],
        };
        for aspect in [0.5, 4.0 / 3.0, 2.0] {
            let c = Camera::fit(b, aspect);
            for i in 0..8 {
                let p = [
                    if i & 1 == 0 { b.min[0] } else { b.max[0] },
                    if i & 2 == 0 { 0.0 } else { b.max[1] },
                    if i & 4 == 0 { b.min[2] } else { b.max[2] },
                ];
                let (u, v) = c.project(p, aspect).unwrap();
                assert!(
                    u.abs() < 1.0 && v.abs() < 1.0,
                    "aspect {aspect}: {p:?} at ({u}, {v})"
                );
            }
        }
    }

    #[test]
    fn to_pov_negates_z_only() {
        assert_eq!(to_pov([1.0, 2.0, 3.0]), [1.0, 2.0, -3.0]);
        assert_eq!(to_pov(to_pov([1.0, -2.0, 3.5])), [1.0, -2.0, 3.5]);
    }
}
