//! The `sprig` command: parse, run, print any error once, pick the exit code.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    // First, before any file is opened: the descriptors make passed are only trustworthy now.
    sprig::graph::jobs::connect_from_env();
    let cli = sprig::cli::Cli::parse();
    match sprig::commands::run(cli) {
        Ok(code) => ExitCode::from(code),
        Err(error) => {
            eprintln!("sprig: error: {}", sprig::error::cut_long_values(&format!("{error:#}")));
            ExitCode::from(sprig::error::exit_code_for(&error))
        }
    }
}
