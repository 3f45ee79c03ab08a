//! `plant`: parts assembled into a plant (docs/techniques.md §4.1: what the game did by script,
//! here declarative), built to `build-out/plants/NAME.plant.json` through
//! [`crate::trace::plant::assemble_plant`]. The entry holds the tracer's plant description (its
//! `parts` list; the name is the asset's), whose part names are `plant-part` assets:
//!
//! ```toml
//! [plant.fern]
//! parts = [
//!   { name = "fern-stem" },
//!   { name = "fern-frond", scale = 0.8, attach = { part = "fern-stem", branch = "main", at_s = 140.0, angle_degrees = -35.0 } },
//! ]
//! ```

use serde::{Deserialize, Serialize};
use sprig_runtime::format::plant::{PLANT_VERSION, SegmentList};
use toml::Spanned;

use super::trace::SEGMENTS_ROLE;
use crate::graph::diagnostic::Diagnostic;
use crate::graph::kind::{AssetDecl, InputDecl, InputUse, Kind, Links, NodePlan, Output};
use crate::graph::paths::relative_from;
use crate::graph::stage::{ExtraReads, Stage, StageInputs, StageOutput};
use crate::trace::plant::{PartDescription, PartRef, PlantDescription, assemble_plant, plant_json};

/// Role of the assembly, which scenes read.
pub const PLANT_ROLE: &str = "plant";

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantEntry {
    pub parts: Spanned<Vec<PartDescription>>,
}

#[derive(Debug, Serialize, Deserialize)]
pub struct PlantParams {
    pub description: PlantDescription,
    /// Each part's segment list relative to the plant file, in description order (the inputs).
    pub segment_files: Vec<String>,
    /// The plant file, for messages.
    pub file: String,
}

#[derive(Debug)]
pub struct PlantKind;

impl Kind for PlantKind {
    const TABLE: &'static str = "plant";
    const DESCRIPTION: &'static str = "plant assembled from parts";
    const ENTRY_KEYS: &'static [&'static str] = &["parts"];
    type Entry = PlantEntry;
    type Settings = super::copy::NoSettings;
    type Stage = PlantStage;

    fn validate(entry: &PlantEntry, _settings: &super::copy::NoSettings) -> Result<(), String> {
        if entry.parts.get_ref().is_empty() { Err("parts is empty".into()) } else { Ok(()) }
    }

    fn outputs(asset: &AssetDecl<'_, Self>) -> Vec<Output> {
        vec![Output { role: PLANT_ROLE, path: format!("plants/{}.plant.json", asset.name) }]
    }

    fn node(asset: &AssetDecl<'_, Self>, links: &Links<'_>) -> Result<NodePlan<PlantParams>, Diagnostic> {
        let own = links.own_output(0);
        let mut inputs = Vec::new();
        let mut segment_files = Vec::new();
        for part in asset.entry.parts.get_ref() {
            let traced = part.part.as_ref().unwrap_or(&part.name);
            let written = Spanned::new(asset.entry.parts.span(), traced.clone());
            let linked = links.asset(&written, &["plant-part"])?;
            let segments = linked
                .output(SEGMENTS_ROLE)
                .ok_or_else(|| asset.error_at(&written, "that part builds no segment list"))?;
            inputs.push(InputDecl {
                path: segments.clone(),
                use_: InputUse::Read,
                span: Some(asset.entry.parts.span()),
            });
            segment_files.push(relative_from(own, segments));
        }
        let description = PlantDescription { name: asset.name.to_owned(), parts: asset.entry.parts.get_ref().clone() };
        Ok(NodePlan { params: PlantParams { description, segment_files, file: own.as_str().to_owned() }, inputs })
    }
}

#[derive(Debug)]
pub struct PlantStage;

impl Stage for PlantStage {
    const NAME: &'static str = "plant";
    const FORMAT_VERSION: u32 = PLANT_VERSION;
    type Params = PlantParams;

    fn run(params: &PlantParams, inputs: &StageInputs<'_>, _reads: &mut dyn ExtraReads) -> anyhow::Result<StageOutput> {
        let lists: Vec<SegmentList> = (0..params.segment_files.len())
            .map(|index| serde_json::from_slice(inputs.bytes(index)?).map_err(anyhow::Error::from))
            .collect::<anyhow::Result<_>>()?;
        let parts: Vec<PartRef<'_>> = params
            .description
            .parts
            .iter()
            .zip(&params.segment_files)
            .zip(&lists)
            .map(|((part, file), segments)| PartRef {
                name: part.part.as_deref().unwrap_or(&part.name),
                segments_file: file,
                segments,
            })
            .collect();
        let plant = assemble_plant(&params.description, &parts, &params.file).map_err(anyhow::Error::msg)?;
        Ok(StageOutput::files(vec![plant_json(&plant)]))
    }
}
