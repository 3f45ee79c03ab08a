//! One module per command: turn the parsed arguments into work, run it, report.

mod sdf;
mod sdf_report;

use anyhow::Result;

use crate::cli::{Cli, Command};

/// Runs a command and returns its exit code; errors are printed by `main`.
pub fn run(cli: Cli) -> Result<u8> {
    match cli.command {
        Command::Sdf(args) => sdf::run(&args),
        Command::SdfReport(args) => sdf_report::run(&args),
    }
}
