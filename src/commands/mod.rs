//! One module per command: turn the parsed arguments into work, run it, report.

mod build;
mod check;
mod clean;
mod graph;
mod preview;
mod sdf;
mod sdf_report;
mod sim_report;
mod trace;

use anyhow::Result;

use crate::cli::{Cli, Command};

/// Runs a command and returns its exit code; errors are printed by `main`.
pub fn run(cli: Cli) -> Result<u8> {
    match cli.command {
        Command::Sdf(args) => sdf::run(&args),
        Command::SdfReport(args) => sdf_report::run(&args),
        Command::Build(args) => build::run(&args),
        Command::Clean(args) => clean::run(&args),
        Command::Graph(args) => graph::run(&args),
        Command::BuildNode(args) => build::run_node(&args),
        Command::Check(args) => check::run(&args),
        Command::Trace(args) => trace::run(&args),
        Command::SimReport(args) => sim_report::run(&args),
        Command::Preview(args) => preview::run(&args),
    }
}
