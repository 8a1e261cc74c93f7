//! `Default` for the configuration sections, so tests, presets and library users set only
//! the keys they mean. A key that a scene file may leave out defaults to the same value
//! here (a test checks it); a key that a scene file must give (`material.rho0`,
//! `sound_speed`, `particles.spacing`, `domain.min`/`max`, `time.end`) defaults to the
//! sphere drop's value (`scenes/sphere_drop_b.toml`, [`crate::presets::sphere_drop`]).

use crate::config::{Discretisation, Domain, Material, TimeSettings, UnstableDt, ViscosityForm};
use crate::kernel::KernelKind;

impl Default for Material {
    /// rho0 = 1, c = 100 and no elasticity, plasticity or viscosity (nu = mu = k = D = 0);
    /// the paper's J = 10, n = 0.5, eta1 = rate1 = 1.
    fn default() -> Self {
        Material {
            rho0: 1.0,
            sound_speed: 100.0,
            nu: 0.0,
            mu: 0.0,
            k: 0.0,
            yield_strain: 0.0,
            jump_number: 10.0,
            power_index: 0.5,
            eta1: 1.0,
            rate1: 1.0,
            viscosity_form: ViscosityForm::Morris,
        }
    }
}

impl Default for Discretisation {
    /// dx = 0.1167 m, h = 1.3 dx, the cubic spline, resolution 1.
    fn default() -> Self {
        Discretisation {
            spacing: 0.1167,
            smoothing_ratio: 1.3,
            kernel: KernelKind::CubicSpline,
            resolution: 1.0,
            sampling: crate::Sampling::Conforming,
        }
    }
}

impl Default for Domain {
    /// The 8 x 4 x 8 m box of the sphere drop over the floor y = 0, g = 9.81 m/s^2 down,
    /// friction 0.5, no face planes, nothing periodic.
    fn default() -> Self {
        Domain {
            min: [-4.0, 0.0, -4.0],
            max: [4.0, 4.0, 4.0],
            gravity: [0.0, -9.81, 0.0],
            floor: true,
            friction: 0.5,
            face_planes: false,
            periodic: [false; 3],
        }
    }
}

impl Default for TimeSettings {
    /// 4 s at 30 frames/s, CFL 0.25, the adaptive step.
    fn default() -> Self {
        TimeSettings {
            end: 4.0,
            fps: 30.0,
            cfl: 0.25,
            dt_max: None,
            dt: None,
            on_unstable_dt: UnstableDt::Error,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::SimConfig;

    /// The defaults of the keys a scene may leave out are the scene parser's own: a file
    /// giving only the required keys (at their default values) parses to `Default`.
    #[test]
    fn defaults_agree_with_the_scene_files_optional_keys() {
        let m: Material = toml::from_str("rho0 = 1.0\nsound_speed = 100.0").unwrap();
        assert_eq!(m, Material::default());
        let p: Discretisation = toml::from_str("spacing = 0.1167").unwrap();
        assert_eq!(p, Discretisation::default());
        let d: Domain = toml::from_str("min = [-4.0, 0.0, -4.0]\nmax = [4.0, 4.0, 4.0]").unwrap();
        assert_eq!(d, Domain::default());
        let t: TimeSettings = toml::from_str("end = 4.0").unwrap();
        assert_eq!(t, TimeSettings::default());
        assert!(SimConfig::default().validate().is_ok());
    }
}
