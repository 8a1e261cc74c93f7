//! `ooze run --quality draft|default|high` ([`crate::run::RunSettings::quality`]): named sets of knob values, each taken from the
//! Pareto front of the sphere-drop study (`docs/tradeoff.md`, where their measured cost and
//! error are). `particles.resolution` is a multiplier on the scene's own particle count, so
//! a preset scales every scene the same way.

/// A speed/accuracy preset.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// A quarter of the particles: about 10x faster than `default`, for checking a set-up.
    Draft,
    /// The paper's particle count.
    Default,
    /// Twice the paper's particle count: about 4x the cost of `default`.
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
        // CFL 1.0, the paper scenes' value: the Courant number study (docs/tradeoff.md, "The
        // Courant number") found its error against cfl 0.1 a tenth of the resolution's, for
        // 3.9x fewer steps than the 0.25 these points were first measured at.
        match self {
            // Sphere drop to 0.6 s against a resolution-4 reference (docs/tradeoff.md):
            // run_03, 0.9 s, Hausdorff 0.068 m.
            Quality::Draft => (0.25, 1.0, "wendland_c2"),
            // run_10, 9.6 s, Hausdorff 0.052 m.
            Quality::Default => (1.0, 1.0, "cubic_spline"),
            // run_15, 41 s, Hausdorff 0.042 m.
            Quality::High => (2.0, 1.0, "wendland_c2"),
        }
    }
}
