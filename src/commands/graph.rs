//! `sprig graph --format dot|json|ninja`.

use anyhow::{Context, Result};

use crate::cli::{GraphArgs, GraphFormat};
use crate::graph::export;
use crate::graph::paths::Project;
use crate::graph::plan::Graph;
use crate::graph::stages;

pub fn run(args: &GraphArgs) -> Result<u8> {
    let project = Project::open(&args.project.project)?;
    let graph = Graph::load(&project, stages::builtin())?;
    let selection = graph.select(&super::build::targets(&args.targets))?;
    let text = match args.format {
        GraphFormat::Dot => export::to_dot(&graph, &selection.included),
        GraphFormat::Json => export::to_json(&graph, &selection.included),
        GraphFormat::Ninja => {
            let sprig = match &args.sprig {
                Some(command) => command.clone(),
                None => std::env::current_exe()
                    .context("cannot find this sprig's path; pass --sprig")?
                    .to_string_lossy()
                    .into_owned(),
            };
            export::to_ninja(&graph, &selection.included, &sprig)
        }
    };
    match &args.output {
        Some(path) => project.disk().write_atomic(path, text.as_bytes())?,
        None => print!("{text}"),
    }
    Ok(0)
}
