//! `sprig clean [--dead]`.

use anyhow::Result;

use crate::cli::CleanArgs;
use crate::graph::lock::Contention;
use crate::graph::paths::Project;
use crate::graph::report::{MessageFormat, Reporter};
use crate::graph::{clean, stages};

pub fn run(args: &CleanArgs) -> Result<u8> {
    let project = Project::open(&args.project.project)?;
    let contention = if args.no_wait { Contention::Fail } else { Contention::Wait };
    let reporter = Reporter::new(MessageFormat::Human, false);
    let cleaned = if args.dead {
        clean::clean_dead(&project, stages::builtin(), contention, &reporter, args.dry_run)?
    } else {
        clean::clean_all(&project, contention, &reporter, args.dry_run)?
    };
    let verb = if args.dry_run { "would remove" } else { "removed" };
    if args.dead || args.dry_run {
        for file in &cleaned.files {
            println!("{verb} {file}");
        }
    }
    for file in &cleaned.kept {
        println!("kept {file} (sprig did not write it)");
    }
    if cleaned.kept.is_empty() {
        println!("{verb} {} files", cleaned.files.len());
    } else {
        println!("{verb} {} files, kept {} files sprig did not write", cleaned.files.len(), cleaned.kept.len());
    }
    Ok(0)
}
