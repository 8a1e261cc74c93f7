//! Mesh settings: the `[mesh]` section of a scene file, and what `ooze mesh` overrides.
//!
//! Every knob trades speed for accuracy; each field says how. Lengths are relative to the
//! frame's own particle spacing `dx` or smoothing length `h` (both read from the frame), so one
//! setting fits every resolution of a scene.

use crate::anisotropy::AnisotropyParams;
pub use crate::smoothing::SmoothingKind;
use serde::{Deserialize, Serialize};
use std::fmt;

/// The shape of each particle's kernel in the colour field.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum KernelShape {
    /// The frame's own spherical kernel around each particle (Müller et al. 2003).
    Isotropic,
    /// Ellipsoids from each particle's neighbourhood, centres diffused (Yu & Turk 2013;
    /// [`crate::AnisotropyParams`]).
    Anisotropic,
}

impl KernelShape {
    /// The scene-file and command-line spelling.
    pub fn name(self) -> &'static str {
        match self {
            KernelShape::Isotropic => "isotropic",
            KernelShape::Anisotropic => "anisotropic",
        }
    }

    /// Parses `isotropic` or `anisotropic` (case-insensitive).
    pub fn from_name(name: &str) -> Option<Self> {
        match name.trim().to_ascii_lowercase().as_str() {
            "isotropic" => Some(KernelShape::Isotropic),
            "anisotropic" => Some(KernelShape::Anisotropic),
            _ => None,
        }
    }
}

impl fmt::Display for KernelShape {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A mesh file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MeshFormat {
    /// Binary little-endian PLY with per-vertex normals (`nx ny nz`): `frame_NNNN.ply`.
    Ply,
    /// Binary STL (facet normals only, unwelded): `frame_NNNN.stl`.
    Stl,
    /// Wavefront OBJ with vertex normals (Blender, Houdini, Maya): `frame_NNNN.obj`.
    Obj,
    /// Binary VTK XML PolyData with normals and attributes (ParaView): `frame_NNNN.vtp`,
    /// listed with their times in `meshes.pvd`. Spelled `vtk` (or `vtp`).
    #[serde(alias = "vtp")]
    Vtk,
}

impl MeshFormat {
    /// All formats, in the order they are written.
    pub const ALL: [MeshFormat; 4] = [
        MeshFormat::Ply,
        MeshFormat::Stl,
        MeshFormat::Obj,
        MeshFormat::Vtk,
    ];
    /// What is written when nothing is said.
    pub const DEFAULT: [MeshFormat; 2] = [MeshFormat::Ply, MeshFormat::Stl];

    /// The file extension.
    pub fn extension(self) -> &'static str {
        match self {
            MeshFormat::Ply => "ply",
            MeshFormat::Stl => "stl",
            MeshFormat::Obj => "obj",
            MeshFormat::Vtk => "vtp",
        }
    }

    /// The scene-file and command-line spelling.
    pub fn name(self) -> &'static str {
        match self {
            MeshFormat::Vtk => "vtk",
            other => other.extension(),
        }
    }

    /// Parses `ply`, `stl`, `obj` or `vtk` (also `vtp`; case-insensitive).
    pub fn from_name(name: &str) -> Option<Self> {
        match name.trim().to_ascii_lowercase().as_str() {
            "ply" => Some(MeshFormat::Ply),
            "stl" => Some(MeshFormat::Stl),
            "obj" => Some(MeshFormat::Obj),
            "vtk" | "vtp" => Some(MeshFormat::Vtk),
            _ => None,
        }
    }
}

impl fmt::Display for MeshFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// How to turn a particle frame into a surface mesh.
///
/// The surface is the level set `c(x) = iso` of the colour field
/// `c(x) = sum_j m_j / rho_j W(x - x_j, h_mesh)` (Müller, Charypar & Gross 2003), sampled on a
/// grid of cubes of edge `cell_size * dx` and triangulated by marching cubes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MeshSettings {
    /// Mesh each frame at all (`ooze run` only; `ooze mesh` always meshes). Default `true`.
    pub enabled: bool,
    /// Edge of the marching-cubes cells, relative to the frame's particle spacing `dx`
    /// (dimensionless). Default `0.5`. Halving it gives about 4x the triangles, up to 8x the
    /// grid points to sample, and a surface that follows the field more closely; at `1.0` and
    /// above the mesh gets visibly faceted and small features (single droplets) may vanish.
    pub cell_size: f32,
    /// Iso level of the colour field (dimensionless: `c` is the local volume fraction of fluid,
    /// about 1 deep inside and 0 far outside). Default [`DEFAULT_ISO`] = 0.44: about half a
    /// particle spacing outside the outermost particle centres, so the enclosed volume matches
    /// the particles' volume `sum m/rho` on the conforming sample (whose outer particles lie
    /// dx/2 inside the body; 0.5 does on a flat lattice face; on the paper's 2.5k-particle
    /// bodies it encloses 0.5% to 4.5% less, from their curvature and the kernel centres'
    /// diffusion). Lower values inflate the surface and merge nearby droplets; higher values
    /// shrink it and break thin sheets apart.
    pub iso: f32,
    /// Smoothing length used for the field, relative to the frame's own `h` (dimensionless);
    /// the kernel support is `2 * support_scale * h`. Default `1.0` (the simulation's kernel
    /// exactly). Larger values give a smoother, blobbier surface and cost about
    /// `support_scale^3` times more to sample; smaller ones show the particles as bumps and,
    /// below about `0.7 dx / h`, break the surface into separate blobs.
    pub support_scale: f32,
    /// Which files to write per frame: any of `"ply"`, `"stl"`, `"obj"`, `"vtk"`. Default
    /// `["ply", "stl"]`.
    pub formats: Vec<MeshFormat>,
    /// Kernel shape of the colour field: `"isotropic"` or `"anisotropic"` (Yu & Turk 2013).
    /// Default `"anisotropic"`.
    pub kernel: KernelShape,
    /// Parameters of the anisotropic kernels (`[mesh.anisotropy]`); the paper's values by
    /// default. Ignored for the isotropic kernel.
    pub anisotropy: AnisotropyParams,
    /// Smoothing iterations applied to the extracted mesh, with each component's volume
    /// restored ([`SmoothingKind`]). Default [`DEFAULT_SMOOTHING`]; 0 turns it off. Each
    /// iteration costs about one pass over the vertices; more iterations round the lattice
    /// lumps further and thin features (ears, sheets) too.
    pub smoothing_iterations: u32,
    /// The smoothing filter: `"laplacian"` (default) or `"taubin"` (lambda|mu).
    pub smoothing: SmoothingKind,
}

/// Default of [`MeshSettings::iso`]: chosen on frame 0 of the sphere drop and the bunny
/// sampled by the default (conforming) sampler, so that both enclose their particles'
/// volume (docs/mesh.md, "Conforming samples"; 0.47 was the lattice's level).
pub const DEFAULT_ISO: f32 = 0.44;

/// Default of [`MeshSettings::smoothing_iterations`]: chosen on frame 0 of the sphere drop
/// and the bunny with the conforming sample (docs/mesh.md, "Conforming samples"): 3
/// iterations round the ball as well as 10 (radial std 0.077% against 0.078%) and keep
/// the bunny's ears and creases (mean distance to the input 0.0058 / 0.0036 m against
/// 0.0089 / 0.0060 m with 10).
pub const DEFAULT_SMOOTHING: u32 = 3;

impl Default for MeshSettings {
    fn default() -> Self {
        MeshSettings {
            enabled: true,
            cell_size: 0.5,
            iso: DEFAULT_ISO,
            support_scale: 1.0,
            formats: MeshFormat::DEFAULT.to_vec(),
            kernel: KernelShape::Anisotropic,
            anisotropy: AnisotropyParams::default(),
            smoothing_iterations: DEFAULT_SMOOTHING,
            smoothing: SmoothingKind::Laplacian,
        }
    }
}

/// A refused `[mesh]` setting: its dotted key, its value as given, and why.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{key} = {value}: {reason}")]
pub struct SettingsError {
    pub key: String,
    pub value: String,
    pub reason: String,
}

impl SettingsError {
    pub fn new(
        key: impl Into<String>,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        SettingsError {
            key: key.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

impl MeshSettings {
    /// Checks every value; the error names the key and the value, e.g.
    /// `mesh.cell_size = -1: must be positive and finite`.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let positive = |key: &str, v: f32| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SettingsError::new(
                    format!("mesh.{key}"),
                    v,
                    "must be positive and finite",
                ))
            }
        };
        positive("cell_size", self.cell_size)?;
        positive("iso", self.iso)?;
        positive("support_scale", self.support_scale)?;
        if self.cell_size > 10.0 {
            return Err(SettingsError::new(
                "mesh.cell_size",
                self.cell_size,
                "must be at most 10 (particle spacings); the surface would lose all detail",
            ));
        }
        if self.support_scale > 8.0 {
            return Err(SettingsError::new(
                "mesh.support_scale",
                self.support_scale,
                "must be at most 8",
            ));
        }
        if self.smoothing_iterations > 1000 {
            return Err(SettingsError::new(
                "mesh.smoothing_iterations",
                self.smoothing_iterations,
                "must be at most 1000",
            ));
        }
        self.anisotropy.validate()?;
        if self.formats.is_empty() {
            return Err(SettingsError::new(
                "mesh.formats",
                "[]",
                "must name at least one of \"ply\", \"stl\", \"obj\", \"vtk\"",
            ));
        }
        Ok(())
    }

    /// The formats to write, each once, in [`MeshFormat::ALL`] order.
    pub fn unique_formats(&self) -> Vec<MeshFormat> {
        MeshFormat::ALL
            .into_iter()
            .filter(|f| self.formats.contains(f))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_documented_values() {
        let s = MeshSettings::default();
        assert!(s.validate().is_ok());
        assert_eq!(
            (s.enabled, s.cell_size, s.iso, s.support_scale),
            (true, 0.5, 0.44, 1.0)
        );
        assert_eq!(s.formats, vec![MeshFormat::Ply, MeshFormat::Stl]);
        assert_eq!(
            (s.kernel, s.smoothing_iterations, s.smoothing),
            (KernelShape::Anisotropic, 3, SmoothingKind::Laplacian)
        );
        let a = s.anisotropy;
        assert_eq!((a.lambda, a.k_r, a.k_n, a.n_eps), (0.1, 2.0, 0.5, 10));
    }

    #[test]
    fn kernel_and_smoothing_keys_parse_and_validate() {
        let s: MeshSettings = serde_json::from_str(
            r#"{"kernel": "isotropic", "smoothing": "taubin", "smoothing_iterations": 3,
                "anisotropy": {"lambda": 0.9}}"#,
        )
        .unwrap();
        assert_eq!(s.kernel, KernelShape::Isotropic);
        assert_eq!(
            (s.smoothing, s.smoothing_iterations),
            (SmoothingKind::Taubin, 3)
        );
        assert_eq!((s.anisotropy.lambda, s.anisotropy.k_r), (0.9, 2.0));
        let err = serde_json::from_str::<MeshSettings>(r#"{"kernel": "round"}"#).unwrap_err();
        assert!(err.to_string().contains("round"), "{err}");
        let mut bad = MeshSettings::default();
        bad.anisotropy.lambda = 2.0;
        assert_eq!(
            bad.validate().unwrap_err().to_string(),
            "mesh.anisotropy.lambda = 2: must be between 0 and 1"
        );
        assert_eq!(
            KernelShape::from_name(" Anisotropic"),
            Some(KernelShape::Anisotropic)
        );
    }

    #[test]
    fn bad_values_name_key_and_value() {
        let s = MeshSettings {
            cell_size: -1.0,
            ..Default::default()
        };
        assert_eq!(
            s.validate().unwrap_err().to_string(),
            "mesh.cell_size = -1: must be positive and finite"
        );
        let s = MeshSettings {
            iso: f32::NAN,
            ..Default::default()
        };
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .starts_with("mesh.iso = NaN"));
        let s = MeshSettings {
            support_scale: 0.0,
            ..Default::default()
        };
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .starts_with("mesh.support_scale = 0"));
        let s = MeshSettings {
            formats: vec![],
            ..Default::default()
        };
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .starts_with("mesh.formats = []"));
    }

    #[test]
    fn json_round_trip_defaults_and_unknown_keys() {
        let s: MeshSettings =
            serde_json::from_str(r#"{"cell_size": 0.25, "formats": ["stl"]}"#).unwrap();
        assert_eq!(
            s,
            MeshSettings {
                cell_size: 0.25,
                formats: vec![MeshFormat::Stl],
                ..Default::default()
            }
        );
        let back: MeshSettings = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        assert_eq!(back, s);
        let err = serde_json::from_str::<MeshSettings>(r#"{"cellsize": 0.25}"#).unwrap_err();
        assert!(err.to_string().contains("cellsize"), "{err}");
        let err = serde_json::from_str::<MeshSettings>(r#"{"formats": ["dxf"]}"#).unwrap_err();
        assert!(err.to_string().contains("dxf"), "{err}");
        let s: MeshSettings =
            serde_json::from_str(r#"{"formats": ["obj", "vtk", "vtp"]}"#).unwrap();
        assert_eq!(
            s.formats,
            vec![MeshFormat::Obj, MeshFormat::Vtk, MeshFormat::Vtk]
        );
    }
}
