//! The subcommands, one module each.

pub mod figure;
pub mod render;
pub mod run;

use crate::cli::{Cli, Command};

/// Runs the parsed command.
pub fn dispatch(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run(args) => run::run(&args).map(|_| ()),
        Command::Render(args) => render::render(&args).map(|_| ()),
        Command::Figure(args) => {
            let out = figure::figure_cmd(&args)?;
            println!("figure: {}", out.display());
            Ok(())
        }
    }
}
