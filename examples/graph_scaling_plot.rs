//! The scaling chart of docs/perf/graph.md from the JSON files `benches/graph_peers.py --json`
//! writes (one per project size): the no-op and one-change times of each tool, and their
//! difference, against the number of assets, log-log.
//!
//! `cargo run --example graph_scaling_plot -- RESULT.json... docs/perf/graph-scaling.svg`

use std::collections::BTreeMap;

use anyhow::{Context, Result};

fn main() -> Result<()> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let output = args.pop().filter(|_| !args.is_empty()).context("usage: graph_scaling_plot RESULT.json... OUT.svg")?;
    let mut series: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    for path in &args {
        let text = std::fs::read_to_string(path).with_context(|| format!("{path}: cannot read"))?;
        let result: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{path}: not JSON"))?;
        let assets = result["assets"].as_f64().with_context(|| format!("{path}: no \"assets\""))?;
        for (tool, entry) in result["tools"].as_object().with_context(|| format!("{path}: no \"tools\""))? {
            for (scenario, shown) in [("noop", "no-op"), ("one_changed", "one file changed")] {
                if let Some(ms) = entry[scenario]["median_ms"].as_f64() {
                    series.entry(format!("{tool}: {shown}")).or_default().push((assets, ms));
                }
            }
            // What the change itself costs: flat when it follows the change, not the project.
            if let (Some(one), Some(noop)) =
                (entry["one_changed"]["median_ms"].as_f64(), entry["noop"]["median_ms"].as_f64())
                && one > noop
            {
                series.entry(format!("{tool}: one change minus no-op")).or_default().push((assets, one - noop));
            }
        }
    }
    let mut series: Vec<(String, Vec<(f64, f64)>)> = series.into_iter().collect();
    for (_, points) in &mut series {
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    let svg = sprig::report::plot::curves(
        "Asset graph: one change and no-op against project size",
        "assets (two copy nodes each)",
        "median wall time, ms",
        &series,
    )?;
    std::fs::write(&output, svg).with_context(|| format!("{output}: cannot write"))?;
    Ok(())
}
