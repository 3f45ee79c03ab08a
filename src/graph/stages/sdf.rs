//! `sdf`: a mask to a signed distance field (docs/techniques.md §1, §2.1), through
//! [`crate::sdf::convert()`].
//!
//! ```toml
//! [sdf.hills]
//! source = "masks/terrain.tga"
//! formats = ["tga", "pfm", "dds", "r32f.dds"]   # default: ["dds", "r32f.dds"], what the runtime reads
//! spread = 12                                  # any setting of crate::sdf::SdfSettings
//! ```
//!
//! Each format `EXT` builds `build-out/sdf/NAME.EXT` and its sidecar `NAME.EXT.json`; both are
//! outputs other assets can name by role (`dds`, `dds.json`, ...).

use std::path::Path;

use serde::{Deserialize, Serialize};
use toml::Spanned;

use crate::graph::diagnostic::Diagnostic;
use crate::graph::kind::{AssetDecl, Kind, Links, NodePlan, Output};
use crate::graph::stage::{ExtraReads, Stage, StageInputs, StageOutput};
use crate::sdf::{OutputKind, OutputRequest, SDF_STAGE_VERSION, SdfSettings};

/// The formats an sdf asset can build: (manifest name, payload role, sidecar role, kind).
const FORMATS: [(&str, &str, &str, OutputKind); 4] = [
    ("tga", "tga", "tga.json", OutputKind::Tga),
    ("pfm", "pfm", "pfm.json", OutputKind::Pfm),
    ("dds", "dds", "dds.json", OutputKind::Dds),
    ("r32f.dds", "r32f.dds", "r32f.dds.json", OutputKind::DdsR32f),
];

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SdfEntry {
    /// The mask, a TGA or PNG in `assets-src/`, relative to the manifest's folder.
    pub source: Spanned<String>,
    /// Which files to build; folders may default it.
    pub formats: Option<Spanned<Vec<String>>>,
}

impl SdfEntry {
    fn formats(&self) -> Vec<&'static (&'static str, &'static str, &'static str, OutputKind)> {
        let chosen: Vec<String> = match &self.formats {
            Some(formats) => formats.get_ref().clone(),
            None => vec!["dds".into(), "r32f.dds".into()],
        };
        FORMATS.iter().filter(|format| chosen.iter().any(|name| name == format.0)).collect()
    }
}

#[derive(Debug)]
pub struct SdfKind;

/// The stage's parameters: the settings (flattened, so `--explain` says `setting spread 8 -> 12`),
/// the outputs in order, and the source's name (for messages, and for TGA files, whose format only
/// their extension tells).
#[derive(Debug, Serialize, Deserialize)]
pub struct SdfParams {
    pub source_name: String,
    #[serde(flatten)]
    pub settings: SdfSettings,
    pub outputs: Vec<(OutputKind, String)>,
}

impl Kind for SdfKind {
    const TABLE: &'static str = "sdf";
    const DESCRIPTION: &'static str = "distance-field texture";
    const ENTRY_KEYS: &'static [&'static str] = &["source", "formats"];
    const DEFAULTABLE_ENTRY_KEYS: &'static [&'static str] = &["formats"];
    type Entry = SdfEntry;
    type Settings = SdfSettings;
    type Stage = SdfStage;

    fn validate(entry: &SdfEntry, settings: &SdfSettings) -> Result<(), String> {
        if let Some(formats) = &entry.formats {
            if formats.get_ref().is_empty() {
                return Err("formats is empty; name at least one of tga, pfm, dds, r32f.dds".into());
            }
            for (index, name) in formats.get_ref().iter().enumerate() {
                if !FORMATS.iter().any(|format| format.0 == name) {
                    return Err(format!("unknown format {name:?}; the formats are tga, pfm, dds, r32f.dds"));
                }
                if formats.get_ref()[..index].contains(name) {
                    return Err(format!("format {name:?} is listed twice"));
                }
            }
        }
        settings.validate().map_err(|error| error.to_string())
    }

    fn outputs(asset: &AssetDecl<'_, Self>) -> Vec<Output> {
        asset
            .entry
            .formats()
            .into_iter()
            .flat_map(|(extension, payload_role, sidecar_role, _)| {
                [
                    Output { role: payload_role, path: format!("sdf/{}.{extension}", asset.name) },
                    Output { role: sidecar_role, path: format!("sdf/{}.{extension}.json", asset.name) },
                ]
            })
            .collect()
    }

    fn node(asset: &AssetDecl<'_, Self>, links: &Links<'_>) -> Result<NodePlan<SdfParams>, Diagnostic> {
        let source = links.source(&asset.entry.source)?;
        let outputs = asset
            .entry
            .formats()
            .into_iter()
            .map(|(extension, _, _, kind)| (*kind, format!("{}.{extension}", asset.name)))
            .collect();
        let params =
            SdfParams { source_name: source.path.as_str().to_owned(), settings: asset.settings.clone(), outputs };
        Ok(NodePlan { params, inputs: vec![source] })
    }
}

#[derive(Debug)]
pub struct SdfStage;

impl Stage for SdfStage {
    const NAME: &'static str = "sdf";
    const FORMAT_VERSION: u32 = SDF_STAGE_VERSION;
    const HEAVY: bool = true;
    type Params = SdfParams;

    fn run(params: &SdfParams, inputs: &StageInputs<'_>, _reads: &mut dyn ExtraReads) -> anyhow::Result<StageOutput> {
        let requests: Vec<OutputRequest> = params
            .outputs
            .iter()
            .map(|(kind, file_name)| OutputRequest { kind: *kind, file_name: file_name.clone() })
            .collect();
        let conversion =
            crate::sdf::convert(inputs.bytes(0)?, Path::new(&params.source_name), &params.settings, &requests)?;
        let files = conversion.files.into_iter().flat_map(|file| [file.payload, file.sidecar_json]).collect();
        Ok(StageOutput::files(files))
    }
}
