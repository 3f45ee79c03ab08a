//! `sprig build` (with `--dry-run`, `--check`, `--explain`) and `sprig build-node`.

use anyhow::Result;

use crate::cli::{BuildArgs, BuildNodeArgs, TargetArgs};
use crate::error::{EXIT_FAILED, input_error};
use crate::graph::exec::{self, BuildOptions, Mode};
use crate::graph::lock::Contention;
use crate::graph::paths::Project;
use crate::graph::plan::Targets;
use crate::graph::report::Reporter;
use crate::graph::{jobs, stages};

pub fn run(args: &BuildArgs) -> Result<u8> {
    if args.jobs == Some(0) || args.heavy_jobs == Some(0) {
        return Err(input_error("-j and --heavy-jobs take a number of jobs of at least 1"));
    }
    let project = Project::open(&args.project.project)?;
    let jobs = args.jobs.unwrap_or_else(jobs::default_jobs);
    let mode = match (args.dry_run, args.check) {
        (true, _) => Mode::DryRun,
        (_, true) => Mode::Check,
        _ => Mode::Build,
    };
    let options = BuildOptions {
        targets: targets(&args.targets),
        jobs,
        heavy_jobs: args.heavy_jobs.unwrap_or(jobs),
        heavy_memory: jobs::default_heavy_memory(),
        mode,
        contention: if args.no_wait { Contention::Fail } else { Contention::Wait },
        jobserver: jobs::inherited(),
    };
    let mut reporter = Reporter::new(args.message_format, args.explain || mode == Mode::DryRun);
    let summary = exec::run_then_exit(&project, stages::builtin(), &options, &mut reporter)?;
    let clean = match mode {
        Mode::Build => summary.failed == 0,
        Mode::DryRun | Mode::Check => summary.pending == 0 && summary.maybe == 0,
    };
    Ok(if clean { 0 } else { EXIT_FAILED })
}

pub fn targets(args: &TargetArgs) -> Targets {
    Targets { scenes: args.scenes.clone(), assets: args.assets.clone(), all: args.all }
}

pub fn run_node(args: &BuildNodeArgs) -> Result<u8> {
    let project = Project::open(&args.project.project)?;
    exec::run_single(&project, stages::builtin(), &args.node)?;
    Ok(0)
}
