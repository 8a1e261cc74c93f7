//! `ooze run`: simulate a scene.

use clap::Args;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct RunArgs {
    /// Scene file (TOML). Default: scenes/sphere_drop_b.toml.
    pub scene: Option<PathBuf>,
    /// Output directory. Default: out/<scene name>.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs a scene (work in progress: the simulator lands with issue 2).
pub fn run(_args: &RunArgs) -> anyhow::Result<PathBuf> {
    anyhow::bail!("not yet")
}
