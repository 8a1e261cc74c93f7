//! Colour by attribute: which vertex quantity colours the surface, and the perceptual
//! colour map (viridis, van der Walt & Smith 2015, matplotlib's default) it goes through.

use serde::{Deserialize, Serialize};
use std::fmt;

/// A per-vertex quantity that can colour the surface (`render.color_by`, `--color`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ColorBy {
    /// Particle speed |u| (m/s).
    Speed,
    /// Frobenius norm of the elastic strain epsE.
    Strain,
    /// Frobenius norm of the plastic rate R (1/s): where the material yields.
    PlasticRate,
}

impl ColorBy {
    pub const ALL: [ColorBy; 3] = [ColorBy::Speed, ColorBy::Strain, ColorBy::PlasticRate];

    /// The spelling in scene files, on the command line, and as the mesh vertex property.
    pub fn name(self) -> &'static str {
        match self {
            ColorBy::Speed => "speed",
            ColorBy::Strain => "strain",
            ColorBy::PlasticRate => "plastic_rate",
        }
    }

    /// Parses a name (case-insensitive, `-` for `_`).
    pub fn from_name(s: &str) -> Option<Self> {
        let s = s.trim().to_ascii_lowercase().replace('-', "_");
        Self::ALL.into_iter().find(|c| c.name() == s)
    }

    /// The legend's title, with the unit.
    pub fn legend_title(self) -> &'static str {
        match self {
            ColorBy::Speed => "speed (m/s)",
            ColorBy::Strain => "elastic strain |epsE|",
            ColorBy::PlasticRate => "plastic rate |R| (1/s)",
        }
    }
}

impl fmt::Display for ColorBy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Viridis at nine evenly spaced stops (sRGB, from matplotlib's table).
const VIRIDIS: [[f64; 3]; 9] = [
    [0.267, 0.005, 0.329],
    [0.283, 0.141, 0.458],
    [0.254, 0.265, 0.530],
    [0.207, 0.372, 0.553],
    [0.164, 0.471, 0.558],
    [0.128, 0.567, 0.551],
    [0.135, 0.659, 0.518],
    [0.4775, 0.8214, 0.3182],
    [0.993, 0.906, 0.144],
];

/// Viridis at `t` in `0..=1` (clamped), sRGB in `0..=1`, piecewise linear between stops.
pub(crate) fn viridis(t: f64) -> [f64; 3] {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    [
        a[0] + f * (b[0] - a[0]),
        a[1] + f * (b[1] - a[1]),
        a[2] + f * (b[2] - a[2]),
    ]
}

/// sRGB to linear (POV-Ray's `assumed_gamma 1.0` colours).
pub(crate) fn srgb_to_linear(c: f64) -> f64 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Number of colours in a coloured mesh's `texture_list`.
pub(crate) const LEVELS: usize = 32;

/// The colour level (0..LEVELS) of `v` on the scale `0..=hi`.
pub fn level(v: f32, hi: f32) -> u32 {
    if hi.is_nan() || hi <= 0.0 || !v.is_finite() {
        return 0;
    }
    ((v / hi).clamp(0.0, 1.0) * (LEVELS - 1) as f32).round() as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viridis_runs_dark_purple_to_yellow_with_rising_lightness() {
        assert_eq!(viridis(0.0), VIRIDIS[0]);
        let top = viridis(1.0);
        assert!(
            (0..3).all(|k| (top[k] - VIRIDIS[8][k]).abs() < 1e-12),
            "{top:?}"
        );
        // Perceptual: luminance rises monotonically along the map.
        let lum = |c: [f64; 3]| {
            0.2126 * srgb_to_linear(c[0])
                + 0.7152 * srgb_to_linear(c[1])
                + 0.0722 * srgb_to_linear(c[2])
        };
        let mut last = -1.0;
        for i in 0..=100 {
            let l = lum(viridis(i as f64 / 100.0));
            assert!(l > last, "{i}");
            last = l;
        }
        assert_eq!(level(0.5, 1.0), 16);
        assert_eq!(level(2.0, 1.0), 31);
        assert_eq!(level(1.0, 0.0), 0);
        assert_eq!(
            ColorBy::from_name("plastic-rate"),
            Some(ColorBy::PlasticRate)
        );
    }
}
