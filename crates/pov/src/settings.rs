//! Render settings: the `[render]` section of a scene file, and what `ooze render` overrides.
//!
//! Lengths are in the simulation's units (metres); colours are linear RGB in `0..=1`.

use crate::error::SettingsError;
use serde::{Deserialize, Serialize};
use std::fmt;

/// A surface material preset (POV-Ray 3.6 `texture` + `interior`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Material {
    /// Opaque terracotta modelling clay: matte, a faint broad highlight.
    Clay,
    /// Translucent red jelly: filtered light (`rgbf`, filter 0.6), refraction with `ior 1.35`,
    /// a sharp highlight and a little reflection. Refracted rays cost extra render time.
    Jelly,
    /// Opaque glossy mint toothpaste: bright, smooth, a tight specular highlight.
    Toothpaste,
    /// Translucent amber honey: filtered light (filter 0.5), `ior 1.5`, strong highlight.
    Honey,
}

impl Material {
    /// Every preset, in documentation order.
    pub const ALL: [Material; 4] = [
        Material::Clay,
        Material::Jelly,
        Material::Toothpaste,
        Material::Honey,
    ];

    /// The scene-file and command-line spelling.
    pub fn name(self) -> &'static str {
        match self {
            Material::Clay => "clay",
            Material::Jelly => "jelly",
            Material::Toothpaste => "toothpaste",
            Material::Honey => "honey",
        }
    }

    /// Parses a preset name (case-insensitive).
    pub fn from_name(name: &str) -> Option<Self> {
        let name = name.trim().to_ascii_lowercase();
        Self::ALL.into_iter().find(|m| m.name() == name)
    }

    /// The preset's base colour (linear RGB), used unless `render.color` overrides it.
    pub fn base_color(self) -> [f64; 3] {
        match self {
            Material::Clay => [0.80, 0.42, 0.26],
            Material::Jelly => [0.90, 0.12, 0.18],
            Material::Toothpaste => [0.55, 0.90, 0.80],
            Material::Honey => [1.00, 0.62, 0.12],
        }
    }

    /// Whether the preset lets light through (uses `rgbf` and an `interior`).
    pub fn is_translucent(self) -> bool {
        matches!(self, Material::Jelly | Material::Honey)
    }
}

impl fmt::Display for Material {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Where the camera stands. All presets look at the scene from the simulation's `+z` side,
/// slightly from above, so sim `+x` is on the right of the image and sim `+y` is up.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraPreset {
    /// Fitted to the bounding box of every mesh frame of the run (and the floor below it),
    /// so nothing leaves the picture; the same camera for all frames.
    Auto,
    /// The paper's experiment 1: a sphere of radius about 1 m dropped from 1-2 m onto the
    /// floor near `x = z = 0`, spreading to a radius of about 3 m. Camera at sim
    /// `(0, 2.5, 9)` looking at `(0, 1.6, 0)`, 45 degree horizontal field of view.
    SphereDrop,
    /// The paper's experiment 2: the Stanford bunny, about 2 m tall, standing on `y = 0`.
    /// Camera at sim `(2, 1.9, 6)` looking at `(0, 0.9, 0)`, 40 degree field of view.
    Bunny,
}

impl CameraPreset {
    /// Every preset, in documentation order.
    pub const ALL: [CameraPreset; 3] = [
        CameraPreset::Auto,
        CameraPreset::SphereDrop,
        CameraPreset::Bunny,
    ];

    /// The scene-file and command-line spelling.
    pub fn name(self) -> &'static str {
        match self {
            CameraPreset::Auto => "auto",
            CameraPreset::SphereDrop => "sphere_drop",
            CameraPreset::Bunny => "bunny",
        }
    }

    /// Parses a preset name (case-insensitive; `-` may stand for `_`).
    pub fn from_name(name: &str) -> Option<Self> {
        let name = name.trim().to_ascii_lowercase().replace('-', "_");
        Self::ALL.into_iter().find(|m| m.name() == name)
    }
}

impl fmt::Display for CameraPreset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// How to turn the surface meshes of a run into pictures with POV-Ray.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderSettings {
    /// Render at the end of `ooze run` (`ooze render` always renders). Default `true`; when
    /// `povray` is not installed, `ooze run` skips rendering with a note instead.
    pub enabled: bool,
    /// Image width in pixels (16..=8192). Default `640`.
    pub width: u32,
    /// Image height in pixels (16..=8192). Default `480`.
    pub height: u32,
    /// POV-Ray render quality `+Q` (0..=11): 0-1 flat colour, 2-3 no shadows, 4-5 shadows,
    /// 6-7 textures, 8 reflection/refraction, 9-11 everything. Default `9`.
    pub quality: u8,
    /// Anti-aliasing (`+A`). Default `true`; costs up to ~2-4x render time at edges.
    pub antialias: bool,
    /// Anti-aliasing threshold (`+A<t>`, colour difference that triggers supersampling,
    /// 0 < t <= 3). Default `0.3`; smaller is smoother and slower.
    pub antialias_threshold: f64,
    /// Surface material preset. Default `clay`.
    pub material: Material,
    /// Overrides the material's base colour (linear RGB, each in `0..=1`). Default none.
    pub color: Option<[f64; 3]>,
    /// Colour the surface by a vertex attribute of the meshes (`speed`, `strain`,
    /// `plastic_rate`; the meshes must carry it, as `ooze mesh` writes them) through the
    /// viridis map, from 0 to the largest value over the rendered frames (99th percentile
    /// of each frame), with a legend in the contact sheet. Default none (the material's
    /// colour). The surface is then opaque with the material's finish.
    pub color_by: Option<crate::colormap::ColorBy>,
    /// Camera placement. Default `auto`.
    pub camera: CameraPreset,
    /// Draw the checkered floor plane `y = 0`. Default `true`.
    pub floor: bool,
    /// Digits after the decimal point of vertex coordinates in the `.inc` files, in metres
    /// (1..=7). Default `4` (0.1 mm, far below a marching-cubes cell). Fewer digits parse
    /// faster; see docs/render.md for measured parse times.
    pub decimals: u8,
    /// POV-Ray render threads (`+WT`, POV-Ray 3.7 and later); `0` leaves POV-Ray's default
    /// (one per core). Default `0`.
    pub threads: u32,
    /// Write `RUN_DIR/sheet.png` (initial, middle and final frame side by side). Default `true`.
    pub sheet: bool,
    /// Write `RUN_DIR/animation.gif` of all rendered frames. Default `true`.
    pub gif: bool,
    /// Time each GIF frame is shown, in milliseconds (10..=10000). Default `80`.
    pub gif_frame_ms: u32,
    /// Width of the GIF in pixels (16..=8192; height keeps the aspect ratio, never larger
    /// than the frames). Default `320`.
    pub gif_width: u32,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            enabled: true,
            width: 640,
            height: 480,
            quality: 9,
            antialias: true,
            antialias_threshold: 0.3,
            material: Material::Clay,
            color: None,
            color_by: None,
            camera: CameraPreset::Auto,
            floor: true,
            decimals: 4,
            threads: 0,
            sheet: true,
            gif: true,
            gif_frame_ms: 80,
            gif_width: 320,
        }
    }
}

impl RenderSettings {
    /// The fluid's base colour: `color` if set, else the material's.
    pub fn fluid_color(&self) -> [f64; 3] {
        self.color.unwrap_or_else(|| self.material.base_color())
    }

    /// Checks every field; the error names the key and the value, e.g.
    /// `render.width = 0: must be at least 16`.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let bad = |key: &str, v: &dyn std::fmt::Display, why: &str| {
            Err(SettingsError::new(format!("render.{key}"), v, why))
        };
        let px = |key: &str, v: u32| {
            if v < 16 {
                bad(key, &v, "must be at least 16")
            } else if v > 8192 {
                bad(key, &v, "must be at most 8192")
            } else {
                Ok(())
            }
        };
        px("width", self.width)?;
        px("height", self.height)?;
        px("gif_width", self.gif_width)?;
        if self.quality > 11 {
            return bad("quality", &self.quality, "must be between 0 and 11");
        }
        let t = self.antialias_threshold;
        if !(t.is_finite() && t > 0.0 && t <= 3.0) {
            return bad(
                "antialias_threshold",
                &t,
                "must be greater than 0 and at most 3",
            );
        }
        if let Some(c) = self.color {
            if c.iter()
                .any(|v| !(v.is_finite() && (0.0..=1.0).contains(v)))
            {
                return bad(
                    "color",
                    &format!("[{}, {}, {}]", c[0], c[1], c[2]),
                    "each component must be between 0 and 1",
                );
            }
        }
        if !(1..=7).contains(&self.decimals) {
            return bad("decimals", &self.decimals, "must be between 1 and 7");
        }
        if self.threads > 512 {
            return bad("threads", &self.threads, "must be at most 512");
        }
        if !(10..=10_000).contains(&self.gif_frame_ms) {
            return bad(
                "gif_frame_ms",
                &self.gif_frame_ms,
                "must be between 10 and 10000",
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip_through_toml() {
        let s = RenderSettings::default();
        s.validate().unwrap();
        let text = toml::to_string(&s).unwrap();
        let back: RenderSettings = toml::from_str(&text).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn partial_section_keeps_defaults_and_parses_names() {
        let s: RenderSettings =
            toml::from_str("width = 64\nmaterial = \"jelly\"\ncamera = \"sphere_drop\"").unwrap();
        assert_eq!(s.width, 64);
        assert_eq!(s.height, 480);
        assert_eq!(s.material, Material::Jelly);
        assert_eq!(s.camera, CameraPreset::SphereDrop);
    }

    #[test]
    fn unknown_keys_and_materials_are_rejected() {
        let e = toml::from_str::<RenderSettings>("widht = 64")
            .unwrap_err()
            .to_string();
        assert!(e.contains("widht"), "{e}");
        let e = toml::from_str::<RenderSettings>("material = \"glass\"")
            .unwrap_err()
            .to_string();
        assert!(e.contains("glass"), "{e}");
    }

    #[test]
    fn validate_names_key_and_value() {
        let bad = |f: fn(&mut RenderSettings), want: &str| {
            let mut s = RenderSettings::default();
            f(&mut s);
            let e = s.validate().unwrap_err().to_string();
            assert_eq!(e, want);
        };
        bad(|s| s.width = 0, "render.width = 0: must be at least 16");
        bad(
            |s| s.height = 9000,
            "render.height = 9000: must be at most 8192",
        );
        bad(
            |s| s.quality = 12,
            "render.quality = 12: must be between 0 and 11",
        );
        bad(
            |s| s.antialias_threshold = 0.0,
            "render.antialias_threshold = 0: must be greater than 0 and at most 3",
        );
        bad(
            |s| s.color = Some([0.5, 1.5, 0.0]),
            "render.color = [0.5, 1.5, 0]: each component must be between 0 and 1",
        );
        bad(
            |s| s.decimals = 0,
            "render.decimals = 0: must be between 1 and 7",
        );
        bad(
            |s| s.gif_frame_ms = 5,
            "render.gif_frame_ms = 5: must be between 10 and 10000",
        );
    }

    #[test]
    fn names_round_trip() {
        for m in Material::ALL {
            assert_eq!(Material::from_name(m.name()), Some(m));
        }
        for c in CameraPreset::ALL {
            assert_eq!(CameraPreset::from_name(c.name()), Some(c));
        }
        assert_eq!(
            CameraPreset::from_name("Sphere-Drop"),
            Some(CameraPreset::SphereDrop)
        );
    }
}
