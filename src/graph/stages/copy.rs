//! `copy`: a file shipped as it is (fonts, audio, level data): `[copy.NAME]` with `source = PATH`
//! (in `assets-src/`) or `from = ASSET` (another copy's output), built to `build-out/files/NAME`.
//! The cheapest possible stage, which makes it the one the graph benchmarks run.

use serde::{Deserialize, Serialize};
use toml::Spanned;

use crate::graph::diagnostic::Diagnostic;
use crate::graph::kind::{AssetDecl, Kind, Links, NodePlan, Output};
use crate::graph::stage::{ExtraReads, Stage, StageInputs, StageOutput};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CopyEntry {
    /// A file in `assets-src/`, relative to the manifest's folder.
    pub source: Option<Spanned<String>>,
    /// Another `copy` asset whose output this one copies.
    pub from: Option<Spanned<String>>,
}

/// `copy` has no settings.
#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoSettings {}

#[derive(Debug)]
pub struct CopyKind;

impl Kind for CopyKind {
    const TABLE: &'static str = "copy";
    const DESCRIPTION: &'static str = "file shipped as it is";
    const ENTRY_KEYS: &'static [&'static str] = &["source", "from"];
    type Entry = CopyEntry;
    type Settings = NoSettings;
    type Stage = CopyStage;

    fn validate(entry: &CopyEntry, _settings: &NoSettings) -> Result<(), String> {
        match (&entry.source, &entry.from) {
            (Some(_), None) | (None, Some(_)) => Ok(()),
            _ => Err("give exactly one of `source` (a file) and `from` (another copy asset)".into()),
        }
    }

    fn outputs(asset: &AssetDecl<'_, Self>) -> Vec<Output> {
        vec![Output { role: "file", path: format!("files/{}", asset.name) }]
    }

    fn node(asset: &AssetDecl<'_, Self>, links: &Links<'_>) -> Result<NodePlan<()>, Diagnostic> {
        let input = match (&asset.entry.source, &asset.entry.from) {
            (Some(source), _) => links.source(source)?,
            (None, Some(from)) => {
                let other = links.asset(from, &[Self::TABLE])?;
                let path = other.output("file").ok_or_else(|| asset.error_at(from, "that asset has no file output"))?;
                crate::graph::kind::InputDecl {
                    path: path.clone(),
                    use_: crate::graph::kind::InputUse::Read,
                    span: Some(from.span()),
                }
            }
            (None, None) => return Err(asset.error("give `source` or `from`")),
        };
        Ok(NodePlan { params: (), inputs: vec![input] })
    }
}

#[derive(Debug)]
pub struct CopyStage;

impl Stage for CopyStage {
    const NAME: &'static str = "copy";
    const FORMAT_VERSION: u32 = 1;
    type Params = ();

    fn run(_params: &(), inputs: &StageInputs<'_>, _reads: &mut dyn ExtraReads) -> anyhow::Result<StageOutput> {
        Ok(StageOutput::files(vec![inputs.bytes(0)?.to_vec()]))
    }
}
