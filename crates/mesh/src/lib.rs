//! ooze-mesh: surfaces from particle frames.
//!
//! The colour field of a frame (Müller, Charypar & Gross 2003) is splatted onto a sparse grid
//! around the particles ([`sample_field`], or [`sample_field_anisotropic`] with
//! [`anisotropic_kernels`]) and triangulated by marching cubes into a closed, welded mesh
//! ([`marching_cubes`]), then smoothed; meshes are written as PLY and STL
//! ([`write_mesh_file`]) and compared ([`compare`]: Hausdorff and mean surface distance,
//! area, volume).
//!
//! The whole pipeline for one frame is [`mesh_frame`]; the CLI (`ooze mesh`, `ooze run`)
//! calls exactly that.

// Modules are private; what a user of the crate needs is re-exported below (the facade).
mod anisotropy;
mod attributes;
mod compare;
mod field;
mod io;
mod marching;
mod moments;
mod settings;
mod smoothing;
mod table;

// Settings, meshing a frame (below), the mesh and its files, comparing two meshes.
pub use anisotropy::AnisotropyParams;
pub use compare::{compare, CompareError, Comparison, SurfaceStats};
pub use field::FieldError;
pub use io::{
    read_mesh_file, read_ply, read_ply_with_attributes, read_stl, write_mesh_file,
    write_mesh_file_with, write_ply, write_stl, MeshIoError, VertexAttributes,
};
/// The triangle mesh, defined in `ooze-sim` (the lowest crate that needs it: a `mesh`
/// body's surface is one); the same type, not a copy.
pub use ooze_sim::{Mesh, Topology};
pub use settings::{
    KernelShape, MeshFormat, MeshSettings, SettingsError, SmoothingKind, DEFAULT_ISO,
    DEFAULT_SMOOTHING,
};
// The stages of `mesh_frame` one by one, for the benchmarks, examples and tests that time
// or compare them: the colour field, marching cubes, the anisotropic kernels, the
// smoothing filters' loop, and the summation densities of `ooze mesh` on bare points.
pub use anisotropy::{kernels as anisotropic_kernels, Ellipsoid, Kernels as AnisotropicKernels};
pub use attributes::summation_densities;
pub use field::{
    sample as sample_field, sample_anisotropic as sample_field_anisotropic,
    sample_with_deep as sample_field_deep, FieldInput, SparseField,
};
pub use marching::extract as marching_cubes;
pub use smoothing::{smooth_with, LAMBDA as SMOOTHING_LAMBDA, MU as TAUBIN_MU};

use ooze_io::ParticleFrame;

/// Blocks whose coarse colour field stays this far above the iso level all around are not
/// sampled point by point (see [`sample_field_deep`]); the mesh is the same.
pub const DEEP_MARGIN: f32 = 0.25;

/// [`DEEP_MARGIN`] for the anisotropic field. A disordered interior ripples more under
/// anisotropic kernels (the 176k jittered dam-break of `scripts/bench_mesh.py`: smallest
/// value of an interior block 0.852, against 0.940 with the isotropic kernel), so at
/// `iso + 0.25` almost no block there was deep (5 of 672; 112 at 0.2, the mesh identical
/// to the exact field's: `deep_stats` example). Next to a cavity the kernels flatten along
/// its wall, so c falls into it faster than with the isotropic kernel the 0.25 was argued
/// for.
pub const DEEP_MARGIN_ANISOTROPIC: f32 = 0.2;

/// Why a frame could not be meshed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MeshError {
    #[error("invalid mesh settings: {0}")]
    Settings(SettingsError),
    #[error("frame {frame}: {message}")]
    BadFrame { frame: u32, message: String },
    #[error(transparent)]
    Field(#[from] FieldError),
}

/// The particle volumes m_j / rho_j of a frame, checked.
pub fn particle_volumes(frame: &ParticleFrame) -> Result<Vec<f32>, MeshError> {
    let bad = |message: String| MeshError::BadFrame {
        frame: frame.meta.frame,
        message,
    };
    if frame.masses.len() != frame.len() || frame.densities.len() != frame.len() {
        return Err(bad(
            "masses, densities and positions have different lengths".into(),
        ));
    }
    frame
        .masses
        .iter()
        .zip(&frame.densities)
        .enumerate()
        .map(|(i, (&m, &rho))| {
            let v = m / rho;
            if m > 0.0 && rho > 0.0 && v.is_finite() {
                Ok(v)
            } else {
                Err(bad(format!(
                    "particle {i} has mass {m} and density {rho}: both must be positive"
                )))
            }
        })
        .collect()
}

/// Refuses volumes whose colour field could overflow f32: the field at any point is at most
/// `sum_j V_j W(0)`, and an infinite value (or the NaN that inf - inf gives in the splat)
/// breaks marching cubes' inside test (fuzzing: a density of 5.8e-39 gave a volume of
/// 1.7e35 m^3 and a panic in the vertex lookup). The bound keeps a factor 1e3 for the
/// anisotropic kernels, whose `det G` exceeds `1 / h^3` by up to the clamping ratios.
fn check_field_range(
    volumes: &[f32],
    kernel: ooze_kernels::KernelKind,
    h: f32,
) -> Result<(), String> {
    let w0 = kernel.w(0.0, h) as f64;
    let total: f64 = volumes.iter().map(|&v| v as f64).sum();
    if (total * w0 * 1e3).is_finite() && total * w0 * 1e3 < f32::MAX as f64 {
        return Ok(());
    }
    let (i, v) = volumes
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or((0, 0.0), |(i, &v)| (i, v));
    Err(format!(
        "the particle volumes m / rho sum to {total:.3e} m^3 (largest {v:.3e} at particle {i}), so the colour field (up to {:.3e}) would overflow f32: check the densities and masses",
        total * w0
    ))
}

/// Meshes one particle frame: the level set `c = settings.iso` of its colour field, with
/// the frame's own kernel, smoothing length (times `settings.support_scale`), masses and
/// densities, on cells of `settings.cell_size` particle spacings. An empty frame gives an
/// empty mesh.
pub fn mesh_frame(frame: &ParticleFrame, settings: &MeshSettings) -> Result<Mesh, MeshError> {
    settings.validate().map_err(MeshError::Settings)?;
    let meta = &frame.meta;
    let bad = |message: String| MeshError::BadFrame {
        frame: meta.frame,
        message,
    };
    if !(meta.spacing.is_finite() && meta.spacing > 0.0) {
        return Err(bad(format!(
            "particle spacing {} is not positive and finite",
            meta.spacing
        )));
    }
    if !(meta.h.is_finite() && meta.h > 0.0) {
        return Err(bad(format!(
            "smoothing length h = {} is not positive and finite",
            meta.h
        )));
    }
    let volumes = particle_volumes(frame)?;
    check_field_range(&volumes, meta.kernel, meta.h * settings.support_scale).map_err(bad)?;
    let input = field::FieldInput {
        positions: &frame.positions,
        volumes: &volumes,
        kernel: meta.kernel,
        h: meta.h * settings.support_scale,
        cell: settings.cell_size * meta.spacing,
    };
    let deep = Some(settings.iso + DEEP_MARGIN);
    let field = match settings.kernel {
        KernelShape::Isotropic => field::sample_with_deep(&input, deep)?,
        KernelShape::Anisotropic => {
            field::check_isotropic_size(&input)?;
            // A box too sparse for the dense neighbour grid is searched with a hashed one
            // (crates/mesh/src/anisotropy.rs).
            let k = anisotropy::kernels(
                &frame.positions,
                input.h,
                meta.spacing,
                &settings.anisotropy,
            );
            let centred = field::FieldInput {
                positions: &k.centres,
                ..input
            };
            let deep = Some(settings.iso + DEEP_MARGIN_ANISOTROPIC);
            field::sample_anisotropic(&centred, &k.ellipsoids, deep)?
        }
    };
    let mut mesh = marching::extract(&field, settings.iso);
    if settings.kernel == KernelShape::Anisotropic && settings.smoothing_iterations == 0 {
        // The anisotropic field varies over a flattened kernel's short axis, under one cell
        // at the surface, so its central-difference gradient can disagree with the faces
        // (measured on a jittered ball); normals come from the faces instead.
        mesh.normals = smoothing::vertex_normals(&mesh);
    }
    smoothing::smooth(&mut mesh, settings.smoothing_iterations, settings.smoothing);
    Ok(mesh)
}

/// The per-vertex attributes `ooze mesh` writes, in file order.
pub const SURFACE_ATTRIBUTES: [&str; 3] = ["speed", "strain", "plastic_rate"];

/// The particles' speed |u|, strain norm and plastic-rate norm interpolated at the mesh's
/// vertices with the field's kernel and smoothing length (`crates/mesh/src/attributes.rs`), in
/// [`SURFACE_ATTRIBUTES`] order.
pub fn surface_attributes(
    frame: &ParticleFrame,
    settings: &MeshSettings,
    mesh: &Mesh,
) -> Result<Vec<Vec<f32>>, MeshError> {
    let volumes = particle_volumes(frame)?;
    let speed: Vec<f32> = frame
        .velocities
        .iter()
        .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
        .collect();
    let or_zero = |v: &[f32]| {
        if v.len() == frame.len() {
            v.to_vec()
        } else {
            vec![0.0; frame.len()]
        }
    };
    let strain = or_zero(&frame.strain);
    let plastic = or_zero(&frame.plastic_rate);
    Ok(attributes::interpolate(
        &frame.positions,
        &volumes,
        frame.meta.kernel,
        frame.meta.h * settings.support_scale,
        &[&speed, &strain, &plastic],
        &mesh.vertices,
    ))
}
