//! `sprig sim-report -o DIR`: runs [`crate::report::sim`] and writes its files into DIR, all or
//! none; the summary also goes to stdout.

use anyhow::Result;

use crate::cli::SimReportArgs;
use crate::fsio::StagedOutputs;
use crate::report::sim;

pub fn run(args: &SimReportArgs) -> Result<u8> {
    let quiet = std::env::var_os("CI").is_some();
    let mut progress = |message: &str| {
        if !quiet {
            eprintln!("sim-report: {message}");
        }
    };
    let report = sim::measure(args.quick, &mut progress)?;
    let mut staged = StagedOutputs::new();
    for (name, bytes) in sim::files(&report)? {
        staged.stage(&args.output.join(name), &bytes)?;
    }
    staged.commit()?;
    print!("{}", sim::summary(&report));
    Ok(0)
}
