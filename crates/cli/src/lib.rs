//! The `ooze` command: clap arguments (`cli`), turned into `ooze_pipeline` settings, the
//! results printed (`commands`), progress bars (`progress`), SIGINT/SIGTERM during `ooze run` (`signals`). `main` only calls
//! [`main_with_args`].

// Modules are private: the crate's one entry point is `main_with_args`.
mod cli;
mod commands;
mod progress;
mod signals;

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
        Err(e) if e.is::<ooze_pipeline::Interrupted>() => {
            let (name, code) = signals::caught().unwrap_or(("a signal", 130));
            eprintln!("ooze run: {name}: {e}");
            ExitCode::from(code)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
