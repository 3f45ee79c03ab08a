//! `plant-part`: a painted branch part traced into a segment list, a straightened strip (TGA and
//! DDS), the trace used and a report (docs/techniques.md §3.1, §3.5, §4.1), through
//! [`crate::trace::trace_part`].
//!
//! ```toml
//! [plant-part.fern-stem]
//! painting = "plants/fern/stem.tga"   # RGBA, alpha is the branch's coverage
//! trace = "plants/fern/stem.json"     # optional: a hand trace (.json or .svg); else automatic
//! depth = "plants/fern/depth.tga"     # optional: growth order, bright first
//! preview = true                      # optional: also build NAME.preview.png
//! max_segment_length = 12.0           # any setting of crate::trace::TraceSettings
//! ```
//!
//! Outputs go to `build-out/parts/`: `NAME.segments.json` (role `segments`), `NAME.strip.tga`,
//! `NAME.strip.dds`, `NAME.trace.json`, `NAME.report.json` and, with `preview`, `NAME.preview.png`.
//! A quality gate of the settings that fails makes the asset fail.

use serde::{Deserialize, Serialize};
use toml::Spanned;

use crate::graph::diagnostic::Diagnostic;
use crate::graph::kind::{AssetDecl, Kind, Links, NodePlan, Output};
use crate::graph::stage::{ExtraReads, Stage, StageInputs, StageOutput};
use crate::trace::{PartInput, Source, TRACE_STAGE_VERSION, TraceSettings};

/// Role of the segment list, which plants read.
pub const SEGMENTS_ROLE: &str = "segments";

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartEntry {
    pub painting: Spanned<String>,
    pub trace: Option<Spanned<String>>,
    pub depth: Option<Spanned<String>>,
    #[serde(default)]
    pub preview: bool,
}

/// The stage's parameters: names for messages (and for the trace format, chosen by extension),
/// which optional inputs follow the painting, and the settings.
#[derive(Debug, Serialize, Deserialize)]
pub struct PartParams {
    pub name: String,
    pub painting_name: String,
    pub trace_name: Option<String>,
    pub depth_name: Option<String>,
    pub preview: bool,
    #[serde(flatten)]
    pub settings: TraceSettings,
}

#[derive(Debug)]
pub struct PartKind;

impl Kind for PartKind {
    const TABLE: &'static str = "plant-part";
    const DESCRIPTION: &'static str = "traced branch part";
    const ENTRY_KEYS: &'static [&'static str] = &["painting", "trace", "depth", "preview"];
    const DEFAULTABLE_ENTRY_KEYS: &'static [&'static str] = &["preview"];
    type Entry = PartEntry;
    type Settings = TraceSettings;
    type Stage = PartStage;

    fn validate(_entry: &PartEntry, settings: &TraceSettings) -> Result<(), String> {
        settings.validate()
    }

    fn outputs(asset: &AssetDecl<'_, Self>) -> Vec<Output> {
        let name = asset.name;
        let mut outputs = vec![
            Output { role: SEGMENTS_ROLE, path: format!("parts/{name}.segments.json") },
            Output { role: "strip.tga", path: format!("parts/{name}.strip.tga") },
            Output { role: "strip.dds", path: format!("parts/{name}.strip.dds") },
            Output { role: "trace", path: format!("parts/{name}.trace.json") },
            Output { role: "report", path: format!("parts/{name}.report.json") },
        ];
        if asset.entry.preview {
            outputs.push(Output { role: "preview", path: format!("parts/{name}.preview.png") });
        }
        outputs
    }

    fn node(asset: &AssetDecl<'_, Self>, links: &Links<'_>) -> Result<NodePlan<PartParams>, Diagnostic> {
        let painting = links.source(&asset.entry.painting)?;
        let trace = asset.entry.trace.as_ref().map(|trace| links.source(trace)).transpose()?;
        let depth = asset.entry.depth.as_ref().map(|depth| links.source(depth)).transpose()?;
        let params = PartParams {
            name: asset.name.to_owned(),
            painting_name: painting.path.as_str().to_owned(),
            trace_name: trace.as_ref().map(|input| input.path.as_str().to_owned()),
            depth_name: depth.as_ref().map(|input| input.path.as_str().to_owned()),
            preview: asset.entry.preview,
            settings: asset.settings.clone(),
        };
        let mut inputs = vec![painting];
        inputs.extend(trace);
        inputs.extend(depth);
        Ok(NodePlan { params, inputs })
    }
}

#[derive(Debug)]
pub struct PartStage;

impl Stage for PartStage {
    const NAME: &'static str = "trace";
    const FORMAT_VERSION: u32 = TRACE_STAGE_VERSION;
    const HEAVY: bool = true;
    type Params = PartParams;

    fn run(params: &PartParams, inputs: &StageInputs<'_>, _reads: &mut dyn ExtraReads) -> anyhow::Result<StageOutput> {
        // Inputs are the painting, then the trace and the depth map when given.
        let trace_index = params.trace_name.as_ref().map(|_| 1);
        let depth_index = params.depth_name.as_ref().map(|_| 1 + usize::from(trace_index.is_some()));
        let trace = match (&params.trace_name, trace_index) {
            (Some(name), Some(index)) => Some(Source { name: name.as_str(), bytes: inputs.bytes(index)? }),
            _ => None,
        };
        let depth = match (&params.depth_name, depth_index) {
            (Some(name), Some(index)) => Some(Source { name: name.as_str(), bytes: inputs.bytes(index)? }),
            _ => None,
        };
        let input = PartInput {
            name: &params.name,
            painting: Source { name: &params.painting_name, bytes: inputs.bytes(0)? },
            trace,
            depth,
            preview: params.preview,
        };
        let traced = crate::trace::trace_part(&input, &params.settings)?;
        if !traced.report.passed {
            let failed: Vec<String> = traced
                .report
                .gates
                .iter()
                .filter(|gate| !gate.passed)
                .map(|gate| format!("{} {} (limit {})", gate.gate, gate.measured, gate.limit))
                .collect();
            anyhow::bail!("quality gates failed: {}", failed.join(", "));
        }
        let expected = [".segments.json", ".strip.tga", ".strip.dds", ".trace.json", ".report.json", ".preview.png"];
        let count = if params.preview { 6 } else { 5 };
        let mut files = Vec::with_capacity(count);
        for suffix in &expected[..count] {
            let wanted = format!("{}{suffix}", params.name);
            let file = traced
                .files
                .iter()
                .find(|file| file.name == wanted)
                .ok_or_else(|| anyhow::anyhow!("the tracer wrote no {wanted}"))?;
            files.push(file.bytes.clone());
        }
        let warnings = traced
            .report
            .warnings
            .iter()
            .map(|warning| match &warning.branch {
                Some(branch) => format!("{} (branch {branch}): {}", warning.code, warning.message),
                None => format!("{}: {}", warning.code, warning.message),
            })
            .collect();
        Ok(StageOutput { files, warnings })
    }
}
