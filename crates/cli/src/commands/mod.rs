//! The subcommands, one module each.

pub mod compare;
pub mod figure;
pub mod mesh;
pub mod mesh_files;
pub mod render;
pub mod run;
pub mod study;

use crate::cli::{Cli, Command};

/// Runs the parsed command.
pub fn dispatch(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run(args) => {
            let outcome = run::run(&args)?;
            if !args.quiet {
                let r = &outcome.report;
                println!(
                    "ooze run: {} particles, {} frames, {} steps ({:.0} steps/s, {:.2} frames/s) in {:.1} s -> {}",
                    r.particles,
                    r.frames.len(),
                    r.steps,
                    r.steps_per_s,
                    r.frames_per_s,
                    r.wall_time_s,
                    outcome.out_dir.display()
                );
            }
            Ok(())
        }
        Command::Mesh(args) => mesh::run(&args).map(|_| ()),
        Command::Compare(args) => compare::run(&args).map(|_| ()),
        Command::Render(args) => render::render(&args).map(|_| ()),
        Command::Study(args) => {
            if let Some(dir) = &args.replot {
                let n = study::replot(dir, args.metric)?;
                if !args.quiet {
                    println!(
                        "ooze study: {n} runs -> {}",
                        dir.join("study.png").display()
                    );
                }
                return Ok(());
            }
            let out = study::study(&args)?;
            if !args.quiet {
                println!(
                    "ooze study: {} runs -> {}",
                    out.rows.len(),
                    out.out_dir.join("study.md").display()
                );
            }
            Ok(())
        }
        Command::Figure(args) => {
            let out = figure::figure_cmd(&args)?;
            println!("figure: {}", out.display());
            Ok(())
        }
    }
}
