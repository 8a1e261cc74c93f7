//! The subcommands, one module each.

pub mod compare;
pub mod mesh;
pub mod run;

use crate::cli::{Cli, Command};

/// Runs the parsed command.
pub fn dispatch(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run(args) => run::run(&args).map(|_| ()),
        Command::Mesh(args) => mesh::run(&args).map(|_| ()),
        Command::Compare(args) => compare::run(&args).map(|_| ()),
    }
}
