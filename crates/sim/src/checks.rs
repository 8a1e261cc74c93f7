//! Checks of a simulation's inputs that `SimConfig::validate` cannot make alone: a body's
//! shape ([`Body::check`]), a wall's thickness ([`Body::check_wall_thickness`]), and the
//! memory a particle count will need ([`SimConfig::memory_estimate`]), so that a caller
//! can refuse a scene before sampling or allocating anything.

use crate::config::{ConfigError, Material, SimConfig};
use crate::neighbors::{Grid, NeighborList};
use crate::particles::{Particles, Terms};
use crate::shapes::Body;

impl Terms {
    /// The terms `material` needs (a zero coefficient turns its term off).
    pub fn of(material: &Material) -> Terms {
        Terms {
            elastic: material.mu > 0.0,
            plastic: material.mu > 0.0 && material.k > 0.0,
            viscous: material.nu > 0.0,
        }
    }
}

impl Body {
    /// Checks the body's values: finite positions and velocity, positive finite sizes. The
    /// error's key is `prefix.FIELD` (`body[0].radius`).
    pub fn check(&self, prefix: &str) -> Result<(), ConfigError> {
        let bad = |key: &str, v: String, why: &str| {
            Err(ConfigError::new(format!("{prefix}.{key}"), v, why))
        };
        let finite3 = |v: &[f64; 3]| v.iter().all(|c| c.is_finite());
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !finite3(&self.velocity()) {
            return bad(
                "velocity",
                format!("{:?}", self.velocity()),
                "must be finite",
            );
        }
        match self {
            Body::Sphere { center, radius, .. } => {
                if !finite3(center) {
                    return bad("center", format!("{center:?}"), "must be finite");
                }
                if !positive(*radius) {
                    return bad("radius", radius.to_string(), "must be positive and finite");
                }
            }
            Body::Box { min, max, .. } => {
                if !finite3(min) || !finite3(max) || (0..3).any(|a| max[a] <= min[a]) {
                    return bad(
                        "max",
                        format!("{max:?}"),
                        "must be finite and exceed min on every axis",
                    );
                }
            }
            Body::Cylinder {
                base,
                radius,
                height,
                ..
            } => {
                if !finite3(base) {
                    return bad("base", format!("{base:?}"), "must be finite");
                }
                if !positive(*radius) {
                    return bad("radius", radius.to_string(), "must be positive and finite");
                }
                if !positive(*height) {
                    return bad("height", height.to_string(), "must be positive and finite");
                }
            }
            Body::Mesh {
                scale, translate, ..
            } => {
                if !positive(*scale) {
                    return bad("scale", scale.to_string(), "must be positive and finite");
                }
                if !finite3(translate) {
                    return bad("translate", format!("{translate:?}"), "must be finite");
                }
            }
        }
        Ok(())
    }

    /// A wall must be at least one kernel support (2h) thick, so a fluid particle touching
    /// it sees a full neighbourhood (`crate::walls`). Checked for the analytic shapes; `key`
    /// names the wall (`wall[0]`).
    pub fn check_wall_thickness(&self, key: &str, h: f64) -> Result<(), ConfigError> {
        let support = 2.0 * h;
        let (name, value, thickness) = match self {
            Body::Box { min, max, .. } => {
                let t = (0..3)
                    .map(|a| max[a] - min[a])
                    .fold(f64::INFINITY, f64::min);
                ("max", format!("{max:?}"), t)
            }
            Body::Sphere { radius, .. } => ("radius", radius.to_string(), 2.0 * radius),
            Body::Cylinder { radius, height, .. } => {
                ("radius", radius.to_string(), (2.0 * radius).min(*height))
            }
            Body::Mesh { .. } => return Ok(()),
        };
        if thickness < support * (1.0 - 1e-9) {
            return Err(ConfigError::new(
                format!("{key}.{name}"),
                value,
                format!("the wall is {thickness:.4} m thick, thinner than the kernel support 2h = {support:.4} m (particles.smoothing_ratio x spacing x 2); fluid could see through it"),
            ));
        }
        Ok(())
    }
}

/// What a simulation of a given particle count will hold, estimated before it is built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MemoryEstimate {
    /// Bytes in all: the state, the neighbour lists, the f64 initial positions, one output
    /// snapshot, and the neighbour grid.
    pub bytes: f64,
    /// Cells of the neighbour grid over the domain.
    pub grid_cells: f64,
}

impl SimConfig {
    /// The memory a simulation of `particles` particles (fluid and walls) will need.
    pub fn memory_estimate(&self, particles: f64) -> MemoryEstimate {
        let terms = Terms::of(&self.material);
        let skin = crate::simulation::verlet_skin(self);
        let lists = NeighborList::bytes_per_particle(self.particles.smoothing_ratio, skin);
        // State, the neighbour lists, the f64 initial positions and one output snapshot.
        let per = (Particles::bytes_per_particle(terms) + lists) as f64 + 48.0 + 36.0;
        let d = &self.domain;
        let cell = (2.0 * self.particles.h() * (1.0 + skin)) as f32;
        let grid = Grid::bytes_for(
            glam::DVec3::from(d.min).as_vec3().into(),
            glam::DVec3::from(d.max).as_vec3().into(),
            cell,
            particles as usize,
        );
        MemoryEstimate {
            bytes: particles * per + grid,
            grid_cells: grid / 4.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_body_with_a_bad_size_is_refused_naming_its_key_and_value() {
        let ball = |radius| Body::Sphere {
            center: [0.0; 3],
            radius,
            velocity: [0.0; 3],
        };
        assert!(ball(0.1).check("body[0]").is_ok());
        let e = ball(-0.1).check("body[0]").unwrap_err();
        assert_eq!(
            (e.key.as_str(), e.value.as_str()),
            ("body[0].radius", "-0.1")
        );
        let e = ball(f64::NAN).check("body[2]").unwrap_err();
        assert_eq!(e.key, "body[2].radius");
    }

    #[test]
    fn a_wall_thinner_than_the_kernel_support_is_refused() {
        let slab = |t: f64| Body::Box {
            min: [0.0; 3],
            max: [1.0, t, 1.0],
            velocity: [0.0; 3],
        };
        // 2h = 0.1: a slab 0.1 thick passes, 0.099 does not.
        assert!(slab(0.1).check_wall_thickness("wall[0]", 0.05).is_ok());
        let e = slab(0.099)
            .check_wall_thickness("wall[0]", 0.05)
            .unwrap_err();
        assert_eq!(e.key, "wall[0].max");
    }

    #[test]
    fn the_memory_estimate_bounds_what_a_simulation_holds() {
        // The estimate counts the state, the lists and the grid that `memory_bytes` counts,
        // plus the initial positions and one snapshot (84 B per particle), which it does
        // not: so it is never below.
        let (config, initial) = crate::presets::sphere_drop(1.0, 1.0, 0.25);
        let n = initial.positions.len();
        let estimate = config.memory_estimate(n as f64).bytes;
        let held = crate::Simulation::new(config, initial)
            .unwrap()
            .memory_bytes() as f64;
        assert!(estimate >= held, "estimate {estimate} < held {held}");
        // Measured 1.16 x (sphere drop at resolution 0.25); the band is 1.5 x that excess.
        assert!(
            estimate <= 1.25 * held,
            "estimate {estimate} > 1.25 x held {held}"
        );
    }
}
