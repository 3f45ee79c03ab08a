//! `plant`: parts assembled into a plant (digest §4.1, what the game did by script, here
//! declarative), built to `build-out/plants/NAME.plant.json` (`sprig_runtime::format::plant::Plant`).
//!
//! ```toml
//! [plant.fern]
//! parts = [
//!   { part = "fern-stem" },
//!   { part = "fern-frond", scale = 0.8, attach = { to = "fern-stem", branch = "main", segment = 3, at = 0.5, angle = 0.4 } },
//! ]
//! ```
//!
//! `to` names an earlier part of the list, `branch` a branch of it by name (or index), `segment`
//! a segment of that branch, `at` the position along it (0 start, 1 end) and `angle` the child's
//! first segment relative to it, radians. The stage reads the parts' segment lists to check them.

use serde::{Deserialize, Serialize};
use sprig_runtime::format::plant::{Attachment, PLANT_FORMAT, PLANT_VERSION, Plant, PlantPart, SegmentList};
use toml::Spanned;

use super::trace::SEGMENTS_ROLE;
use crate::graph::kind::{AssetDecl, InputDecl, InputUse, Kind, Links, NodePlan, Output};
use crate::graph::manifest::Diagnostic;
use crate::graph::paths::relative_from;
use crate::graph::stage::{ExtraReads, Stage, StageInputs, StageOutput};

/// Role of the assembly, which scenes read.
pub const PLANT_ROLE: &str = "plant";

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantEntry {
    pub parts: Spanned<Vec<PartUse>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartUse {
    pub part: Spanned<String>,
    #[serde(default = "one")]
    pub scale: f32,
    pub attach: Option<AttachEntry>,
}

fn one() -> f32 {
    1.0
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttachEntry {
    pub to: Spanned<String>,
    pub branch: BranchRef,
    pub segment: u32,
    pub at: f32,
    #[serde(default)]
    pub angle: f32,
}

/// A branch by name or by index.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum BranchRef {
    Index(u32),
    Name(String),
}

#[derive(Debug, Serialize, Deserialize)]
pub struct PlantParams {
    pub name: String,
    pub parts: Vec<PartParams>,
}

#[derive(Debug, Serialize, Deserialize)]
pub struct PartParams {
    /// The segment list, relative to the plant file.
    pub segments: String,
    pub scale: f32,
    /// (parent part index, branch, segment, at, angle).
    pub attach: Option<(u32, BranchRef, u32, f32, f32)>,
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
        let parts = entry.parts.get_ref();
        let Some(first) = parts.first() else { return Err("parts is empty".into()) };
        if first.attach.is_some() {
            return Err("the first part is the root and attaches to nothing".into());
        }
        for part in parts {
            if !(part.scale > 0.0 && part.scale.is_finite()) {
                return Err(format!("part '{}': scale {} must be a positive number", part.part.get_ref(), part.scale));
            }
            if let Some(attach) = &part.attach
                && !(attach.at >= 0.0 && attach.at <= 1.0 && attach.angle.is_finite())
            {
                return Err(format!("part '{}': at must be in [0, 1] and angle finite", part.part.get_ref()));
            }
        }
        Ok(())
    }

    fn outputs(asset: &AssetDecl<'_, Self>) -> Vec<Output> {
        vec![Output { role: PLANT_ROLE, path: format!("plants/{}.plant.json", asset.name) }]
    }

    fn node(asset: &AssetDecl<'_, Self>, links: &Links<'_>) -> Result<NodePlan<PlantParams>, Diagnostic> {
        let own = links.own_output(0);
        let mut inputs = Vec::new();
        let mut parts = Vec::new();
        let uses = asset.entry.parts.get_ref();
        for (index, part) in uses.iter().enumerate() {
            let linked = links.asset(&part.part, &["plant-part"])?;
            let segments = linked
                .output(SEGMENTS_ROLE)
                .ok_or_else(|| asset.error_at(&part.part, "that part builds no segment list"))?;
            inputs.push(InputDecl { path: segments.clone(), use_: InputUse::Read, span: Some(part.part.span()) });
            let attach = match &part.attach {
                None if index > 0 => {
                    return Err(asset.error_at(&part.part, "every part after the first needs `attach`"));
                }
                None => None,
                Some(attach) => {
                    let parent = uses[..index]
                        .iter()
                        .position(|earlier| earlier.part.get_ref() == attach.to.get_ref())
                        .ok_or_else(|| {
                            asset.error_at(
                                &attach.to,
                                format!("'{}' is not an earlier part of this plant", attach.to.get_ref()),
                            )
                        })?;
                    Some((parent as u32, attach.branch.clone(), attach.segment, attach.at, attach.angle))
                }
            };
            parts.push(PartParams { segments: relative_from(own, segments), scale: part.scale, attach });
        }
        Ok(NodePlan { params: PlantParams { name: asset.name.to_owned(), parts }, inputs })
    }
}

#[derive(Debug)]
pub struct PlantStage;

impl Stage for PlantStage {
    const NAME: &'static str = "plant";
    const FORMAT_VERSION: u32 = PLANT_VERSION;
    type Params = PlantParams;

    fn run(params: &PlantParams, inputs: &StageInputs<'_>, _reads: &mut dyn ExtraReads) -> anyhow::Result<StageOutput> {
        let lists: Vec<SegmentList> = (0..params.parts.len())
            .map(|index| serde_json::from_slice(inputs.bytes(index)?).map_err(anyhow::Error::from))
            .collect::<anyhow::Result<_>>()?;
        let mut parts = Vec::with_capacity(params.parts.len());
        for part in &params.parts {
            let attach = match &part.attach {
                None => None,
                Some((parent, branch, segment, at, angle)) => {
                    let list = &lists[*parent as usize];
                    let branch_index = match branch {
                        BranchRef::Index(index) => *index as usize,
                        BranchRef::Name(name) => list
                            .branches
                            .iter()
                            .position(|candidate| candidate.name == *name)
                            .ok_or_else(|| anyhow::anyhow!("part '{}' has no branch named {name:?}", list.name))?,
                    };
                    let found = list.branches.get(branch_index).ok_or_else(|| {
                        anyhow::anyhow!(
                            "part '{}' has {} branches; there is no branch {branch_index}",
                            list.name,
                            list.branches.len()
                        )
                    })?;
                    if *segment as usize >= found.segments.len() {
                        anyhow::bail!(
                            "branch {:?} of part '{}' has {} segments; there is no segment {segment}",
                            found.name,
                            list.name,
                            found.segments.len()
                        );
                    }
                    Some(Attachment {
                        part: *parent,
                        branch: branch_index as u32,
                        segment: *segment,
                        at: *at,
                        angle: *angle,
                    })
                }
            };
            parts.push(PlantPart { segments: part.segments.clone(), attach, scale: part.scale });
        }
        let plant =
            Plant { format: PLANT_FORMAT.into(), format_version: PLANT_VERSION, name: params.name.clone(), parts };
        let mut bytes = serde_json::to_vec_pretty(&plant)?;
        bytes.push(b'\n');
        Ok(StageOutput::files(vec![bytes]))
    }
}
