//! Command-line arguments (clap derive), one struct per subcommand, each turned into the
//! settings of the `ooze_pipeline` function that runs it.

use anyhow::Result;
use clap::{Args, Parser, Subcommand, ValueEnum};
use ooze_mesh::MeshFormat;
use ooze_pipeline::parse_assignment;
use ooze_pipeline::RunSettings;
use ooze_pipeline::{frame_range, parse_camera, parse_material, RenderRequest};
use ooze_pipeline::{parse_format, parse_frames, FrameSpan, MeshRequest};
use ooze_pipeline::{FigureSettings, Quality};
use ooze_pipeline::{Metric, StudySettings};
use ooze_pov::{CameraPreset, Material};
use std::ops::RangeInclusive;
use std::path::PathBuf;

/// ooze: simulate non-Newtonian fluids with particles (Sun & Han 2010), extract their
/// surfaces and render them with POV-Ray.
#[derive(Debug, Parser)]
#[command(name = "ooze", version, about)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub(crate) enum Command {
    /// Simulate a scene and write particle frames (then meshes and pictures, as the scene says).
    Run(RunArgs),
    /// Extract surface meshes (PLY, STL) from a run's particle frames.
    Mesh(MeshArgs),
    /// Compare two surfaces: Hausdorff and mean distance, area, volume, centroid.
    Compare(CompareArgs),
    /// Render a run's surface meshes with POV-Ray: scenes, frames, contact sheet, GIF.
    Render(RenderArgs),
    /// Lay several rendered runs out as one labelled figure (runs x initial/middle/final).
    Figure(FigureArgs),
    /// Measure the speed/accuracy trade: run every combination of the varied scene keys,
    /// compare each with a reference run, and write a CSV, a table and a plot.
    Study(StudyArgs),
}

/// `--quiet`, which every subcommand with a progress bar takes.
#[derive(Debug, Args, Clone, Default)]
pub(crate) struct ProgressArgs {
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// The simulation flags of `run` and `study` (for a study: of every run).
#[derive(Debug, Args, Clone, Default)]
pub(crate) struct SimArgs {
    /// Stop at this simulated time (s) instead of the scene's time.end.
    #[arg(long)]
    pub until: Option<f64>,
    /// Worker threads of the simulation (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Set a scene key, e.g. `--set time.cfl=0.1 --set particles.kernel=wendland_c2`
    /// (dotted key path; repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

#[derive(Debug, Args, Clone, Default)]
pub(crate) struct RunArgs {
    /// Scene file (TOML). Default: scenes/sphere_drop_b.toml.
    pub scene: Option<PathBuf>,
    /// Output directory. Default: out/<scene name>.
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub sim: SimArgs,
    /// Particle-count multiplier (overrides particles.resolution): 10, 100, 400 ...
    #[arg(long)]
    pub resolution: Option<f64>,
    #[command(flatten)]
    pub progress: ProgressArgs,
    /// Do not mesh the frames, whatever the scene's [mesh] section says.
    #[arg(long)]
    pub no_mesh: bool,
    /// Do not render the frames, whatever the scene's [render] section says.
    #[arg(long)]
    pub no_render: bool,
    /// Speed/accuracy preset (knob values from the sphere-drop study, docs/tradeoff.md);
    /// `--set` and `--resolution` override its values.
    #[arg(long, value_enum)]
    pub quality: Option<QualityArg>,
    /// Continue the run in this folder from its latest checkpoint (its scene, `--set`
    /// keys and `--until` are taken from its run.json; a changed scene is refused).
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
    /// Replace an earlier run in the output folder (its particles, meshes, pov, frames,
    /// run.json and checkpoint are removed first). Without it such a folder is refused.
    #[arg(long)]
    pub force: bool,
    /// Run even when the run would write more than 100000 frames or take more than 1e8
    /// steps (estimated before the run from the first step).
    #[arg(long)]
    pub allow_large: bool,
}

/// A speed/accuracy preset (`ooze_pipeline::Quality`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub(crate) enum QualityArg {
    /// A quarter of the particles: about 10x faster than `default`, for checking a set-up.
    Draft,
    /// The paper's particle count.
    Default,
    /// Twice the paper's particle count: about 4x the cost of `default`.
    High,
}

impl RunArgs {
    pub(crate) fn settings(&self) -> Result<RunSettings> {
        let mut overrides = Vec::new();
        for s in &self.sim.set {
            overrides.push(parse_assignment(s).map_err(|e| anyhow::anyhow!("--set {s}: {e}"))?);
        }
        Ok(RunSettings {
            scene: self.scene.clone(),
            out: self.out.clone(),
            until: self.sim.until,
            threads: self.sim.threads,
            resolution: self.resolution,
            no_mesh: self.no_mesh,
            no_render: self.no_render,
            quality: self.quality.map(|q| match q {
                QualityArg::Draft => Quality::Draft,
                QualityArg::Default => Quality::Default,
                QualityArg::High => Quality::High,
            }),
            overrides,
            resume: self.resume.clone(),
            force: self.force,
            allow_large: self.allow_large,
        })
    }
}

#[derive(Debug, Args)]
pub(crate) struct MeshArgs {
    /// A run directory (holds `particles/frame_NNNN.ply` or `.vtu`), a particle file
    /// (.ply, .vtk, .vtu, .vtp, .xyz), or a sequence of them with `{}` for the frame
    /// number (`frame_{}.ply`).
    pub run_dir: PathBuf,
    /// Marching-cubes cell edge, in particle spacings (default 0.5, or the run's scene).
    #[arg(long)]
    pub cell_size: Option<f32>,
    /// Iso level of the colour field (default 0.44, or the run's scene).
    #[arg(long)]
    pub iso: Option<f32>,
    /// Smoothing length for the field, in units of the simulation's h (default 1).
    #[arg(long)]
    pub support_scale: Option<f32>,
    /// Kernel shape of the colour field: isotropic or anisotropic (default anisotropic, or
    /// the run's scene).
    #[arg(long, value_parser = ooze_pipeline::parse_kernel)]
    pub kernel: Option<ooze_mesh::KernelShape>,
    /// Smoothing iterations on the extracted mesh, volume kept (default 3, or the run's
    /// scene; 0 = none).
    #[arg(long)]
    pub smoothing_iterations: Option<u32>,
    /// Formats to write, comma separated: ply, stl, obj, vtk (default ply,stl).
    #[arg(long, value_delimiter = ',', value_parser = parse_format)]
    pub format: Option<Vec<MeshFormat>>,
    /// Particle radius r (m) of a file without ooze's header (splashsurf's `-r`); ooze
    /// takes the particle spacing as 2r.
    #[arg(long, short = 'r')]
    pub particle_radius: Option<f32>,
    /// Smoothing length h in particle radii (splashsurf's `-l`; kernel support 2h).
    /// Default for files without ooze's header: 2.6 (h = 1.3 spacings).
    #[arg(long, short = 'l')]
    pub smoothing_length: Option<f32>,
    /// Marching-cubes cell edge in particle radii (splashsurf's `-c`; = 2 x --cell-size).
    #[arg(long, short = 'c')]
    pub cube_size: Option<f32>,
    /// Iso level of the colour field (splashsurf's `-t`; the same as --iso).
    #[arg(long, short = 't')]
    pub surface_threshold: Option<f32>,
    /// Rest density (kg/m^3) of a file without ooze's header: particle mass
    /// rest_density (2r)^3 (default 1000, as splashsurf).
    #[arg(long)]
    pub rest_density: Option<f32>,
    /// Output mesh file of a particle file (format by extension: .ply, .stl, .obj, .vtp), a
    /// pattern with `{}` for a sequence. Default: beside the input, `NAME_surface.ply`.
    #[arg(long, short = 'o')]
    pub output: Option<PathBuf>,
    /// Frames to mesh: `A..B` (inclusive), `A..`, `..B` or `N` (default all).
    #[arg(long, value_parser = parse_frames)]
    pub frames: Option<FrameSpan>,
    #[command(flatten)]
    pub progress: ProgressArgs,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

impl MeshArgs {
    pub(crate) fn request(&self) -> MeshRequest {
        MeshRequest {
            run_dir: self.run_dir.clone(),
            cell_size: self.cell_size,
            iso: self.iso,
            support_scale: self.support_scale,
            kernel: self.kernel,
            smoothing_iterations: self.smoothing_iterations,
            formats: self.format.clone(),
            particle_radius: self.particle_radius,
            smoothing_length: self.smoothing_length,
            cube_size: self.cube_size,
            surface_threshold: self.surface_threshold,
            rest_density: self.rest_density,
            output: self.output.clone(),
            frames: self.frames,
        }
    }
}

#[derive(Debug, Args)]
pub(crate) struct CompareArgs {
    /// First surface: a .ply/.stl mesh, or a run directory (with --frame).
    pub a: PathBuf,
    /// Second surface: a .ply/.stl mesh, or a run directory (with --frame or --frame-b).
    pub b: PathBuf,
    /// Frame to take from run directories.
    #[arg(long)]
    pub frame: Option<u32>,
    /// Frame to take from B when it is a run directory (default: --frame).
    #[arg(long)]
    pub frame_b: Option<u32>,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub(crate) struct RenderArgs {
    /// Run directory (holds meshes/ and run.json).
    pub run_dir: PathBuf,
    /// Image width in pixels (overrides the scene's render.width).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height in pixels (overrides render.height).
    #[arg(long)]
    pub height: Option<u32>,
    /// Frames to render: `A..B` (inclusive), `A..`, `..B` or `A`. Default: all.
    #[arg(long, value_parser = parse_frame_range)]
    pub frames: Option<RangeInclusive<u32>>,
    /// POV-Ray quality +Q, 0..=11 (overrides render.quality).
    #[arg(long)]
    pub quality: Option<u8>,
    /// Material preset: clay, jelly, toothpaste, honey (overrides render.material).
    #[arg(long, value_parser = parse_material)]
    pub material: Option<Material>,
    /// Camera preset: auto, sphere_drop, bunny (overrides render.camera).
    #[arg(long, value_parser = parse_camera)]
    pub camera: Option<CameraPreset>,
    /// Colour the surface by a mesh vertex attribute: speed, strain, plastic_rate
    /// (overrides render.color_by), viridis map, legend in the contact sheet.
    #[arg(long, value_parser = ooze_pipeline::parse_color)]
    pub color: Option<ooze_pov::ColorBy>,
    /// Turn anti-aliasing off (faster).
    #[arg(long)]
    pub no_antialias: bool,
    /// POV-Ray render threads (0: POV-Ray's default).
    #[arg(long)]
    pub threads: Option<u32>,
    /// Write the POV-Ray scene files only; do not run POV-Ray.
    #[arg(long)]
    pub scene_only: bool,
    #[command(flatten)]
    pub progress: ProgressArgs,
}

fn parse_frame_range(s: &str) -> Result<RangeInclusive<u32>, String> {
    parse_frames(s).map(frame_range)
}

impl RenderArgs {
    pub(crate) fn request(&self) -> RenderRequest {
        RenderRequest {
            run_dir: self.run_dir.clone(),
            width: self.width,
            height: self.height,
            frames: self.frames.clone(),
            quality: self.quality,
            material: self.material,
            camera: self.camera,
            color: self.color,
            no_antialias: self.no_antialias,
            threads: self.threads,
            scene_only: self.scene_only,
        }
    }
}

#[derive(Debug, Args)]
pub(crate) struct FigureArgs {
    /// Rendered run directories, one row each, top to bottom.
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// Output PNG file.
    #[arg(long)]
    pub out: PathBuf,
    /// Tile width in pixels (default: the first run's frame width; height keeps its aspect).
    #[arg(long)]
    pub tile_width: Option<u32>,
}

impl FigureArgs {
    pub(crate) fn settings(&self) -> FigureSettings {
        FigureSettings {
            runs: self.runs.clone(),
            out: self.out.clone(),
            tile_width: self.tile_width,
        }
    }
}

#[derive(Debug, Args, Clone)]
pub(crate) struct StudyArgs {
    /// Scene file (TOML).
    #[arg(required_unless_present = "replot")]
    pub scene: Option<PathBuf>,
    /// A scene key and the values to try, e.g. `--vary particles.resolution=0.5,1,2`,
    /// `--vary particles.kernel=cubic_spline,wendland_c2`, `--vary time.cfl=0.1,0.25`,
    /// `--vary material.viscosity_form=morris,laplacian`, `--vary mesh.cell_size=0.5,1`.
    /// Repeat for more keys; every combination is run.
    #[arg(
        long = "vary",
        value_name = "KEY=V1,V2,...",
        required_unless_present = "replot"
    )]
    pub vary: Vec<String>,
    /// Run nothing: redraw `DIR/study.png` and `.svg` from `DIR/study.csv` (with `--metric`,
    /// the front taken anew on that error).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["scene", "vary"])]
    pub replot: Option<PathBuf>,
    /// The reference run's values, e.g. `particles.resolution=4,time.cfl=0.1`. Default: the
    /// finest of each varied key's values (largest `particles.resolution`; smallest
    /// `particles.spacing`, `time.cfl`, `time.dt`, `time.dt_max`, `mesh.cell_size`; the first
    /// value listed for any other key).
    #[arg(long, value_name = "KEY=V,...")]
    pub reference: Option<String>,
    /// Output directory. Default: out/study_<scene name>.
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub sim: SimArgs,
    /// The error on the plot's vertical axis and the one the Pareto front is taken on.
    #[arg(long, value_enum, default_value_t = MetricArg::Hausdorff)]
    pub metric: MetricArg,
    /// Start more than 64 runs.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub progress: ProgressArgs,
}

/// An error measure against the reference (`ooze_pipeline::Metric`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub(crate) enum MetricArg {
    /// Symmetric Hausdorff distance of the final surfaces (m).
    Hausdorff,
    /// Mean surface distance of the final surfaces, both ways averaged (m).
    Mean,
    /// |final height - reference final height| (m), height = top of the particles.
    Height,
    /// RMS distance of the total-energy histories over the reference's largest |energy|.
    Energy,
}

impl MetricArg {
    pub(crate) fn metric(self) -> Metric {
        match self {
            MetricArg::Hausdorff => Metric::Hausdorff,
            MetricArg::Mean => Metric::Mean,
            MetricArg::Height => Metric::Height,
            MetricArg::Energy => Metric::Energy,
        }
    }
}

impl StudyArgs {
    pub(crate) fn settings(&self) -> Result<StudySettings> {
        let Some(scene) = self.scene.clone() else {
            anyhow::bail!("ooze study: give a SCENE (or --replot DIR)")
        };
        Ok(StudySettings {
            scene,
            vary: self.vary.clone(),
            reference: self.reference.clone(),
            set: self.sim.set.clone(),
            out: self.out.clone(),
            until: self.sim.until,
            threads: self.sim.threads,
            metric: self.metric.metric(),
            force: self.force,
        })
    }
}
