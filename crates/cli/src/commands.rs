//! Runs a parsed command: its settings to the pipeline, its results to stdout.

use crate::cli::{Cli, Command, StudyArgs};
use crate::progress::Bars;
use anyhow::{Context, Result};
use ooze_pipeline::MeshSummary;
use ooze_pipeline::RenderSummary;
use ooze_pipeline::RunOutcome;

/// Runs the parsed command.
pub(crate) fn dispatch(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run(args) => {
            let settings = args.settings()?;
            crate::signals::install();
            let bars = Bars::new(args.progress.quiet);
            let progress = ooze_pipeline::WithCancel {
                inner: &bars,
                flag: &crate::signals::CANCEL,
            };
            let outcome = ooze_pipeline::run(&settings, &progress)?;
            if !args.progress.quiet {
                print_run(&outcome);
            }
        }
        Command::Mesh(args) => {
            let summary = ooze_pipeline::mesh(&args.request(), &Bars::new(args.progress.quiet))?;
            print_mesh(&summary, args.json)?;
        }
        Command::Compare(args) => {
            let c = ooze_pipeline::compare(&args.a, &args.b, args.frame, args.frame_b)?;
            if args.json {
                let text = serde_json::to_string_pretty(&c).context("cannot format JSON")?;
                println!("{text}");
            } else {
                print!(
                    "{}",
                    ooze_pipeline::compare_report(&c.a_path, &c.b_path, &c.comparison)
                );
            }
        }
        Command::Render(args) => {
            let s = ooze_pipeline::render(&args.request(), &Bars::new(args.progress.quiet))?;
            if !args.progress.quiet {
                print_render(&s);
            }
        }
        Command::Study(args) => study_command(&args)?,
        Command::Figure(args) => {
            let out = ooze_pipeline::figure(&args.settings())?;
            println!("figure: {}", out.display());
        }
    }
    Ok(())
}

fn print_run(outcome: &RunOutcome) {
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

fn print_mesh(summary: &MeshSummary, json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(summary)?);
    } else {
        println!(
            "meshed {} frames into {} ({} triangles in all) in {:.2} s",
            summary.frames.len(),
            summary.meshes_dir.display(),
            summary.total_triangles,
            summary.wall_seconds
        );
    }
    Ok(())
}

fn print_render(s: &RenderSummary) {
    println!(
        "scenes: {} frames in {}",
        s.scenes.len(),
        s.pov_dir.display()
    );
    if !s.rendered.is_empty() {
        println!("rendered: {} frames", s.rendered.len());
    }
    if let Some(p) = &s.sheet {
        println!("contact sheet: {}", p.display());
    }
    if let Some(p) = &s.gif {
        println!("animation: {}", p.display());
    }
}

/// `ooze study`: a study, or with `--replot` its plot again.
fn study_command(args: &StudyArgs) -> Result<()> {
    let quiet = args.progress.quiet;
    if let Some(dir) = &args.replot {
        let n = ooze_pipeline::replot_study(dir, args.metric.metric())?;
        if !quiet {
            let plot = dir.join("study.png");
            println!("ooze study: {n} runs -> {}", plot.display());
        }
        return Ok(());
    }
    let out = ooze_pipeline::study(&args.settings()?, &Bars::new(quiet))?;
    if !quiet {
        let table = out.out_dir.join("study.md");
        println!("ooze study: {} runs -> {}", out.rows.len(), table.display());
    }
    Ok(())
}
