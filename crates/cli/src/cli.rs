//! Command-line arguments (clap derive). One variant per subcommand; the argument structs
//! live beside the code that runs them in `commands/`.

use crate::commands;
use clap::{Parser, Subcommand};

/// ooze: simulate non-Newtonian fluids with particles (Sun & Han 2010), extract their
/// surfaces and render them with POV-Ray.
#[derive(Debug, Parser)]
#[command(name = "ooze", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate a scene and write particle frames (then meshes and pictures, as the scene says).
    Run(commands::run::RunArgs),
    /// Extract surface meshes (PLY, STL) from a run's particle frames.
    Mesh(commands::mesh::MeshArgs),
    /// Compare two surfaces: Hausdorff and mean distance, area, volume, centroid.
    Compare(commands::compare::CompareArgs),
    /// Render a run's surface meshes with POV-Ray: scenes, frames, contact sheet, GIF.
    Render(commands::render::RenderArgs),
    /// Lay several rendered runs out as one labelled figure (runs x initial/middle/final).
    Figure(commands::figure::FigureArgs),
}
