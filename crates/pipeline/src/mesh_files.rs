//! `ooze mesh FILE` and `ooze mesh 'frame_{}.ply'`: meshing particle files of any tool.
//!
//! A file written by ooze (PLY with its header comments, or VTU with its field data) is
//! meshed with the simulation's kernel, h, spacing, masses and densities. Any other file
//! needs the particle radius r (`--particle-radius`, as splashsurf's `-r`): the spacing is
//! 2r, h is `--smoothing-length` radii (default 2.6), the kernel the cubic spline, masses
//! `rest_density (2r)^3` unless the file has a `mass` array, and densities the file's
//! `density` array or, without one, the SPH sum `sum_j m W(x_i - x_j, h)` (what splashsurf
//! computes, so both tools see the same colour field).

use crate::mesh::{
    apply_flags, mesh_and_write, FrameMeshStats, FrameSpan, MeshRequest, MeshSummary,
};
use crate::progress::{Progress, Stage};
use anyhow::{bail, Context};
use ooze_io::PointSet;
use ooze_io::{FrameMeta, ParticleFrame};
use ooze_mesh::{MeshFormat, MeshSettings};
use ooze_sim::kernel::KernelKind;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What a particle file without ooze's header needs, from the flags.
#[derive(Clone, Debug, Default)]
pub struct ForeignParams {
    /// Particle radius (m).
    pub radius: Option<f32>,
    /// Smoothing length in radii.
    pub smoothing_length: Option<f32>,
    /// Rest density (kg/m^3).
    pub rest_density: Option<f32>,
}

/// Default smoothing length for files without ooze's header, in radii (h = 1.3 dx, the
/// default `particles.smoothing_ratio`).
pub(crate) const DEFAULT_SMOOTHING_RADII: f32 = 2.6;
/// Default rest density, as splashsurf's.
pub(crate) const DEFAULT_REST_DENSITY: f32 = 1000.0;

/// Which surface attributes a frame built from a file can give: the ones whose particle
/// quantities the file carries.
#[derive(Clone, Copy, Debug, Default)]
pub struct Present {
    pub velocity: bool,
    pub strain: bool,
    pub plastic_rate: bool,
}

/// Builds a frame from a point set (see the module text). `path` names the file in errors.
pub fn frame_from_points(
    set: PointSet,
    path: &Path,
    params: &ForeignParams,
) -> anyhow::Result<(ParticleFrame, Present)> {
    let n = set.positions.len();
    let mut meta = match (&set.meta, params.radius) {
        (Some(m), None) => m.clone(),
        (m, Some(r)) => {
            if !(r.is_finite() && r > 0.0) {
                bail!("--particle-radius = {r}: must be positive and finite");
            }
            let l = params.smoothing_length.unwrap_or(DEFAULT_SMOOTHING_RADII);
            if !(l.is_finite() && l > 0.0) {
                bail!("--smoothing-length = {l}: must be positive and finite");
            }
            FrameMeta {
                frame: m.as_ref().map_or(0, |m| m.frame),
                time: m.as_ref().map_or(0.0, |m| m.time),
                kernel: KernelKind::CubicSpline,
                h: l * r,
                spacing: 2.0 * r,
                rho0: params.rest_density.unwrap_or(DEFAULT_REST_DENSITY),
            }
        }
        (None, None) => bail!(
            "{}: the file has no ooze header (ooze_h, ooze_spacing), so the particle radius is unknown: give --particle-radius R (m)",
            path.display()
        ),
    };
    if set.meta.is_some() && params.radius.is_none() {
        if let Some(l) = params.smoothing_length {
            meta.h = l * meta.spacing / 2.0;
        }
    }
    if let Some(t) = set.time {
        meta.time = t;
    }
    let rho0 = params.rest_density.unwrap_or(meta.rho0);
    if !(rho0.is_finite() && rho0 > 0.0) {
        bail!("--rest-density = {rho0}: must be positive and finite");
    }
    let scalar = |name: &str| set.array(name, 1).map(|v| v.to_vec());
    let masses = scalar("mass").unwrap_or_else(|| vec![rho0 * meta.spacing.powi(3); n]);
    let densities = match scalar("density") {
        Some(d) => d,
        None => {
            let m = masses.first().copied().unwrap_or(0.0);
            if masses.iter().any(|&x| x != m) {
                bail!(
                    "{}: the particles have different masses but no densities; ooze computes summation densities for equal masses only",
                    path.display()
                );
            }
            ooze_mesh::summation_densities(&set.positions, m, meta.kernel, meta.h)
        }
    };
    let velocities: Option<Vec<[f32; 3]>> = set
        .array("velocity", 3)
        .or_else(|| set.array("v", 3))
        .map(|v| v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect());
    let present = Present {
        velocity: velocities.is_some(),
        strain: set.array("strain", 1).is_some(),
        plastic_rate: set.array("plastic_rate", 1).is_some(),
    };
    let frame = ParticleFrame {
        meta,
        velocities: velocities.unwrap_or_else(|| vec![[0.0; 3]; n]),
        densities,
        masses,
        strain: scalar("strain").unwrap_or_else(|| vec![0.0; n]),
        pressure: scalar("pressure").unwrap_or_else(|| vec![0.0; n]),
        plastic_rate: scalar("plastic_rate").unwrap_or_else(|| vec![0.0; n]),
        positions: set.positions,
    };
    Ok((frame, present))
}

/// The files of an input: one file, or every file matching a `{}` pattern (the `{}`
/// standing for a run of digits), by number.
pub(crate) fn input_files(input: &Path) -> anyhow::Result<Vec<(Option<u32>, PathBuf)>> {
    let text = input.to_string_lossy();
    if !text.contains("{}") {
        if !input.is_file() {
            bail!(
                "{}: no such particle file or run directory",
                input.display()
            );
        }
        return Ok(vec![(None, input.to_path_buf())]);
    }
    let name = input
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let Some((prefix, suffix)) = name.split_once("{}") else {
        bail!(
            "{}: `{{}}` must be in the file name, not the folder",
            input.display()
        );
    };
    let dir = match input.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let mut files = Vec::new();
    for entry in
        std::fs::read_dir(&dir).with_context(|| format!("{}: cannot list", dir.display()))?
    {
        let entry = entry?;
        let n = entry.file_name();
        let n = n.to_string_lossy();
        if let Some(mid) = n.strip_prefix(prefix).and_then(|r| r.strip_suffix(suffix)) {
            if !mid.is_empty() && mid.bytes().all(|b| b.is_ascii_digit()) {
                files.push((Some(mid.parse::<u32>()?), entry.path()));
            }
        }
    }
    files.sort();
    if files.is_empty() {
        bail!("{}: no file matches the pattern", input.display());
    }
    Ok(files)
}

/// The output path of input `file` (number `n` in a sequence).
fn output_path(
    args: &MeshRequest,
    file: &Path,
    n: Option<u32>,
    sequence: bool,
) -> anyhow::Result<PathBuf> {
    match &args.output {
        Some(o) => {
            let t = o.to_string_lossy();
            match (sequence, t.contains("{}"), n) {
                (true, false, _) => bail!(
                    "--output {}: a sequence needs a pattern with `{{}}` for the frame number",
                    o.display()
                ),
                (_, true, Some(n)) => Ok(PathBuf::from(t.replace("{}", &n.to_string()))),
                _ => Ok(o.clone()),
            }
        }
        None => {
            let stem = file
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            Ok(file.with_file_name(format!("{stem}_surface.ply")))
        }
    }
}

/// The format of an output file, by extension.
fn output_format(path: &Path) -> anyhow::Result<MeshFormat> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "vtk" => bail!(
            "{}: ooze writes VTK meshes as XML PolyData; name the file .vtp",
            path.display()
        ),
        "ply" | "stl" | "obj" | "vtp" => Ok(MeshFormat::from_name(&ext).expect("known")),
        _ => bail!(
            "{}: unknown mesh format (expected .ply, .stl, .obj or .vtp)",
            path.display()
        ),
    }
}

/// One particle file to mesh: its frame number (if its name has one), the file, the
/// mesh file to write and that file's format.
type Job = (Option<u32>, PathBuf, PathBuf, MeshFormat);

/// The files whose frame number is in `span` (all of them without one; a file with no
/// number is always kept).
fn in_span(
    files: Vec<(Option<u32>, PathBuf)>,
    span: Option<FrameSpan>,
) -> Vec<(Option<u32>, PathBuf)> {
    match span {
        None => files,
        Some(span) => files
            .into_iter()
            .filter(|(n, _)| {
                n.is_none_or(|n| {
                    span.first.is_none_or(|a| n >= a) && span.last.is_none_or(|b| n <= b)
                })
            })
            .collect(),
    }
}

/// Meshes one particle file and writes its mesh, with the surface attributes that the
/// file has (speed from velocities, strain, plastic rate).
fn mesh_file(
    (n, file, out, format): &Job,
    settings: &MeshSettings,
    params: &ForeignParams,
) -> anyhow::Result<FrameMeshStats> {
    let t0 = Instant::now();
    let set = ooze_io::read_points_file(file)?;
    let (mut frame, present) = frame_from_points(set, file, params)?;
    if let Some(n) = n {
        frame.meta.frame = *n;
    }
    let mut attributes = Vec::new();
    if present.velocity {
        attributes.push("speed");
    }
    if present.strain {
        attributes.push("strain");
    }
    if present.plastic_rate {
        attributes.push("plastic_rate");
    }
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
    }
    let stats = mesh_and_write(&frame, settings, file, &[*format], &attributes, |_| {
        out.clone()
    })?;
    Ok(FrameMeshStats {
        seconds: t0.elapsed().as_secs_f64(),
        ..stats
    })
}

/// `ooze mesh` on particle files.
pub(crate) fn mesh_files(
    args: &MeshRequest,
    progress: &dyn Progress,
) -> anyhow::Result<MeshSummary> {
    let start = Instant::now();
    let files = input_files(&args.run_dir)?;
    let sequence = args.run_dir.to_string_lossy().contains("{}");
    let files = in_span(files, args.frames);
    if files.is_empty() {
        bail!("{}: no file in the --frames range", args.run_dir.display());
    }
    if args.formats.is_some() {
        bail!("--format is for run directories; a particle file's mesh takes the format of --output's extension");
    }
    let mut settings = MeshSettings::default();
    apply_flags(args, &mut settings)?;
    settings
        .validate()
        .map_err(anyhow::Error::msg)
        .context("invalid mesh settings")?;
    let params = ForeignParams {
        radius: args.particle_radius,
        smoothing_length: args.smoothing_length,
        rest_density: args.rest_density,
    };
    // Check every output name before meshing anything.
    let jobs: Vec<Job> = files
        .into_iter()
        .map(|(n, f)| {
            let out = output_path(args, &f, n, sequence)?;
            let format = output_format(&out)?;
            Ok((n, f, out, format))
        })
        .collect::<anyhow::Result<_>>()?;
    progress.begin(Stage::Mesh, jobs.len() as u64);
    let one = |job: &Job| -> anyhow::Result<FrameMeshStats> {
        let stats = mesh_file(job, &settings, &params)?;
        progress.advance(Stage::Mesh);
        Ok(stats)
    };
    // Large files one at a time (each meshed by all threads), small ones in parallel.
    let largest = jobs
        .iter()
        .filter_map(|(_, p, _, _)| std::fs::metadata(p).ok())
        .map(|m| m.len())
        .max()
        .unwrap_or(0);
    let results: Vec<anyhow::Result<FrameMeshStats>> = if largest > (8 << 20) || jobs.len() == 1 {
        jobs.iter().map(one).collect()
    } else {
        jobs.par_iter().map(one).collect()
    };
    progress.end(Stage::Mesh);
    let frames = results.into_iter().collect::<anyhow::Result<Vec<_>>>()?;
    let meshes_dir = jobs[0]
        .2
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default();
    Ok(MeshSummary {
        meshes_dir,
        settings,
        total_triangles: frames.iter().map(|f| f.triangles).sum(),
        frames,
        wall_seconds: start.elapsed().as_secs_f64(),
    })
}
