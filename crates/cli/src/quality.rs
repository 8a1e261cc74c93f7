//! `ooze run --quality draft|default|high`: named sets of knob values, each taken from the
//! Pareto front of the sphere-drop study (`docs/tradeoff.md`, where their measured cost and
//! error are). `particles.resolution` is a multiplier on the scene's own particle count, so
//! a preset scales every scene the same way.

use clap::ValueEnum;

/// A speed/accuracy preset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Quality {
    /// Fastest: for checking a scene's set-up.
    Draft,
    /// The scene as the paper sets it.
    Default,
    /// Finest that is still affordable on a workstation.
    High,
}

impl Quality {
    /// The scene keys the preset sets, as `(dotted key, value)`.
    pub fn overrides(self) -> Vec<(String, toml::Value)> {
        let (resolution, cfl, kernel) = self.knobs();
        vec![
            (
                "particles.resolution".into(),
                toml::Value::Float(resolution),
            ),
            ("time.cfl".into(), toml::Value::Float(cfl)),
            (
                "particles.kernel".into(),
                toml::Value::String(kernel.into()),
            ),
        ]
    }

    /// `(particles.resolution, time.cfl, particles.kernel)`.
    pub fn knobs(self) -> (f64, f64, &'static str) {
        match self {
            Quality::Draft => (0.25, 0.4, "cubic_spline"),
            Quality::Default => (1.0, 0.25, "cubic_spline"),
            Quality::High => (4.0, 0.25, "cubic_spline"),
        }
    }
}
