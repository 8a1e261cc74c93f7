//! The `ooze` command. `main` only calls [`main_with_args`]; each subcommand lives in
//! `commands/` and is a public function, so end-to-end tests call the same code.

pub mod cli;
pub mod commands;
pub mod plot;
pub mod progress;
pub mod quality;
pub mod report;
pub mod scene;

use clap::Parser;
use std::ffi::OsString;
use std::process::ExitCode;

/// Parses `args` (program name first), runs the subcommand, prints any error with its
/// causes, and returns the process exit code.
pub fn main_with_args<I: IntoIterator<Item = OsString>>(args: I) -> ExitCode {
    let cli = match cli::Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    match commands::dispatch(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
