//! Asset kinds: how an entry of the manifest (`[sdf.terrain]`) becomes a node of a [`Stage`]. A kind
//! declares the keys the asset itself takes (its inputs and references), the stage's settings, the
//! outputs it produces, and how it links to the assets it references.

use std::marker::PhantomData;
use std::ops::Range;

use serde::Serialize;
use serde::de::{Deserialize, DeserializeOwned};
use toml::Spanned;
use toml::de::DeValue;

use super::diagnostic::{AssetLabel, Diagnostic};
use super::paths::{self, ProjectPath, Root};
use super::stage::{self, Params, Stage, StageInfo};

/// One kind of asset in the manifest. Implement it next to its [`Stage`], in the same module.
pub trait Kind: Sized + Send + Sync + 'static {
    /// The manifest table (`[sdf.NAME]`, `[defaults.sdf]`); also the first half of node ids.
    const TABLE: &'static str;
    /// What the kind is, for messages ("distance-field texture").
    const DESCRIPTION: &'static str;
    /// Keys the asset itself takes besides its stage settings (input paths, references).
    const ENTRY_KEYS: &'static [&'static str];
    /// Entry keys a folder's `[defaults.KIND]` may set (settings keys always may).
    const DEFAULTABLE_ENTRY_KEYS: &'static [&'static str] = &[];
    /// The entry keys, deserialised with `deny_unknown_fields`.
    type Entry: DeserializeOwned + Send + Sync + 'static;
    /// The stage settings, deserialised with `deny_unknown_fields` over `Default`, so an asset
    /// writes only what differs from the kind's and its folders' defaults.
    type Settings: DeserializeOwned + Serialize + Default + Send + Sync + 'static;
    type Stage: Stage;

    /// Value checks beyond types (ranges, NaN); the message is located at the asset's header.
    fn validate(_entry: &Self::Entry, _settings: &Self::Settings) -> Result<(), String> {
        Ok(())
    }

    /// The files the asset builds, from its own entry alone (other assets link to them by role).
    fn outputs(asset: &AssetDecl<'_, Self>) -> Vec<Output>;

    /// The node: its inputs (sources, other assets' outputs) and the stage's parameters.
    fn node(
        asset: &AssetDecl<'_, Self>,
        links: &Links<'_>,
    ) -> Result<NodePlan<<Self::Stage as Stage>::Params>, Diagnostic>;
}

/// One asset as its kind sees it while planning.
#[derive(Debug)]
pub struct AssetDecl<'a, K: Kind> {
    pub name: &'a str,
    /// Folder of the declaring manifest, relative to `assets-src/` (`""` at the top).
    pub folder: &'a str,
    pub entry: &'a K::Entry,
    pub settings: &'a K::Settings,
    /// Span of the asset's name in its manifest, where whole-asset problems are reported.
    pub header: Range<usize>,
}

impl<K: Kind> AssetDecl<'_, K> {
    /// `kind 'name'`, as messages name the asset.
    pub fn label(&self) -> AssetLabel<'_> {
        AssetLabel { kind: K::TABLE, name: self.name }
    }

    /// A problem with the whole asset.
    pub fn error(&self, message: impl Into<String>) -> Diagnostic {
        Diagnostic::of_asset(self.header.clone(), self.label(), message.into())
    }

    /// A problem with one value of the asset.
    pub fn error_at<T>(&self, value: &Spanned<T>, message: impl Into<String>) -> Diagnostic {
        Diagnostic::of_asset(value.span(), self.label(), message.into())
    }
}

/// A file an asset builds: its role (how other assets ask for it) and its path inside `build-out/`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Output {
    pub role: &'static str,
    pub path: String,
}

/// How a node uses an input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum InputUse {
    /// The stage reads the bytes.
    Read,
    /// Only the content hash enters the key (a scene naming a texture it does not read).
    KeyOnly,
}

/// One input of a node.
#[derive(Debug, Clone)]
pub struct InputDecl {
    pub path: ProjectPath,
    pub use_: InputUse,
    /// Where the manifest names it, for "missing input" errors.
    pub span: Option<Range<usize>>,
}

/// What [`Kind::node`] returns.
#[derive(Debug)]
pub struct NodePlan<P> {
    pub params: P,
    pub inputs: Vec<InputDecl>,
}

/// What a kind can look up while planning: source paths and the other assets.
pub struct Links<'a> {
    /// `kind 'name'` of the asset being planned, for messages.
    pub(crate) owner: String,
    pub(crate) folder: &'a str,
    pub(crate) lookup: &'a dyn Fn(&str, &[&str]) -> Vec<LinkedAsset<'a>>,
    pub(crate) kinds_named: &'a dyn Fn(&str) -> Vec<&'static str>,
    pub(crate) own_outputs: &'a [ProjectPath],
}

impl std::fmt::Debug for Links<'_> {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.debug_struct("Links").field("folder", &self.folder).finish_non_exhaustive()
    }
}

/// Another asset, as a referencing asset sees it.
#[derive(Debug, Clone, Copy)]
pub struct LinkedAsset<'a> {
    pub name: &'a str,
    pub kind: &'static str,
    pub roles: &'a [&'static str],
    pub outputs: &'a [ProjectPath],
}

impl<'a> LinkedAsset<'a> {
    pub fn output(&self, role: &str) -> Option<&'a ProjectPath> {
        self.roles.iter().position(|candidate| *candidate == role).map(|index| &self.outputs[index])
    }
}

impl<'a> Links<'a> {
    /// A source file named in the manifest, relative to the manifest's folder; read by the stage.
    pub fn source(&self, written: &Spanned<String>) -> Result<InputDecl, Diagnostic> {
        let relative = paths::normalise(self.folder, written.get_ref()).map_err(|error| {
            Diagnostic::at(written.span(), format!("{}: {:?}: {error}", self.owner, written.get_ref()))
        })?;
        Ok(InputDecl {
            path: ProjectPath::new(Root::Source, &relative),
            use_: InputUse::Read,
            span: Some(written.span()),
        })
    }

    /// Another asset named in the manifest, which must be of one of `kinds`.
    pub fn asset(&self, name: &Spanned<String>, kinds: &[&str]) -> Result<LinkedAsset<'a>, Diagnostic> {
        let found = (self.lookup)(name.get_ref(), kinds);
        match found.as_slice() {
            [one] => Ok(*one),
            [] => {
                let others = (self.kinds_named)(name.get_ref());
                let message = if others.is_empty() {
                    format!("{}: no asset is named '{}'", self.owner, name.get_ref())
                } else {
                    format!(
                        "{}: '{}' is a {} asset; expected {}",
                        self.owner,
                        name.get_ref(),
                        others.join(" and a "),
                        kinds.join(" or ")
                    )
                };
                Err(Diagnostic::at(name.span(), message))
            }
            several => Err(Diagnostic::at(
                name.span(),
                format!(
                    "{}: '{}' names several assets ({}); this reference takes one",
                    self.owner,
                    name.get_ref(),
                    several.iter().map(|asset| asset.kind).collect::<Vec<_>>().join(", ")
                ),
            )),
        }
    }

    /// The path of one of this asset's own outputs (by position in [`Kind::outputs`]).
    pub fn own_output(&self, index: usize) -> &'a ProjectPath {
        &self.own_outputs[index]
    }
}

/// A kind with its types erased, as the manifest loader holds it.
pub trait DynKind: Send + Sync {
    fn table(&self) -> &'static str;
    fn description(&self) -> &'static str;
    fn entry_keys(&self) -> &'static [&'static str];
    fn defaultable_entry_keys(&self) -> &'static [&'static str];
    fn stage(&self) -> &'static StageInfo;
    /// The default settings as TOML text, overlaid by folder defaults and the asset's own keys.
    fn default_settings(&self) -> Option<String>;
    /// Deserialises a settings table to check its keys and types (for folder defaults).
    fn check_settings(&self, settings: Spanned<DeValue<'_>>) -> Result<(), toml::de::Error>;
    fn load(&self, unit: LoadUnit<'_, '_>) -> Result<Box<dyn LoadedAsset>, Diagnostic>;
}

/// What [`DynKind::load`] gets: the asset's entry and settings tables, defaults already merged.
#[derive(Debug)]
pub struct LoadUnit<'a, 'i> {
    pub name: &'a str,
    pub folder: &'a str,
    pub header: Range<usize>,
    pub entry: Spanned<DeValue<'i>>,
    pub settings: Spanned<DeValue<'i>>,
}

/// A loaded asset, types erased.
pub trait LoadedAsset: Send + Sync {
    fn outputs(&self) -> &[Output];
    fn plan(&self, links: &Links<'_>) -> Result<PlannedNode, Diagnostic>;
}

/// A node's erased plan.
#[derive(Debug)]
pub struct PlannedNode {
    pub params: Params,
    pub params_json: String,
    pub inputs: Vec<InputDecl>,
}

/// The erased form of kind `K`; register `&KindImpl::<K>::NEW` (see [`super::stages`]).
pub struct KindImpl<K>(PhantomData<fn() -> K>);

impl<K> std::fmt::Debug for KindImpl<K> {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.write_str("KindImpl")
    }
}

impl<K: Kind> KindImpl<K> {
    pub const NEW: Self = Self(PhantomData);
    const STAGE: StageInfo = StageInfo::of::<K::Stage>();
}

struct Loaded<K: Kind> {
    name: String,
    folder: String,
    header: Range<usize>,
    entry: K::Entry,
    settings: K::Settings,
    outputs: Vec<Output>,
}

impl<K: Kind> Loaded<K> {
    fn decl(&self) -> AssetDecl<'_, K> {
        AssetDecl {
            name: &self.name,
            folder: &self.folder,
            entry: &self.entry,
            settings: &self.settings,
            header: self.header.clone(),
        }
    }
}

impl<K: Kind> LoadedAsset for Loaded<K> {
    fn outputs(&self) -> &[Output] {
        &self.outputs
    }

    fn plan(&self, links: &Links<'_>) -> Result<PlannedNode, Diagnostic> {
        let plan = K::node(&self.decl(), links)?;
        let (params, params_json) = stage::erase_params(plan.params)
            .map_err(|error| self.decl().error(format!("cannot serialise the stage parameters: {error}")))?;
        Ok(PlannedNode { params, params_json, inputs: plan.inputs })
    }
}

fn deserialize<'i, T: Deserialize<'i>>(value: Spanned<DeValue<'i>>) -> Result<T, toml::de::Error> {
    T::deserialize(serde::de::IntoDeserializer::into_deserializer(value))
}

impl<K: Kind> DynKind for KindImpl<K> {
    fn table(&self) -> &'static str {
        K::TABLE
    }

    fn description(&self) -> &'static str {
        K::DESCRIPTION
    }

    fn entry_keys(&self) -> &'static [&'static str] {
        K::ENTRY_KEYS
    }

    fn defaultable_entry_keys(&self) -> &'static [&'static str] {
        K::DEFAULTABLE_ENTRY_KEYS
    }

    fn stage(&self) -> &'static StageInfo {
        &Self::STAGE
    }

    fn default_settings(&self) -> Option<String> {
        toml::to_string(&K::Settings::default()).ok()
    }

    fn check_settings(&self, settings: Spanned<DeValue<'_>>) -> Result<(), toml::de::Error> {
        deserialize::<K::Settings>(settings).map(drop)
    }

    fn load(&self, unit: LoadUnit<'_, '_>) -> Result<Box<dyn LoadedAsset>, Diagnostic> {
        let located = |error: toml::de::Error| {
            let span = error.span().unwrap_or(unit.header.clone());
            let asset = AssetLabel { kind: K::TABLE, name: unit.name };
            let mut message = format!("{asset}: {}", error.message().trim_end());
            if message.contains("unknown field") {
                message.push_str(&format!(" ({} assets also take: {})", K::TABLE, K::ENTRY_KEYS.join(", ")));
            }
            Diagnostic::at(span, message)
        };
        let entry: K::Entry = deserialize(unit.entry).map_err(located)?;
        let settings: K::Settings = deserialize(unit.settings).map_err(located)?;
        let mut loaded = Loaded::<K> {
            name: unit.name.to_owned(),
            folder: unit.folder.to_owned(),
            header: unit.header,
            entry,
            settings,
            outputs: Vec::new(),
        };
        K::validate(&loaded.entry, &loaded.settings).map_err(|message| loaded.decl().error(message))?;
        loaded.outputs = K::outputs(&loaded.decl());
        Ok(Box::new(loaded))
    }
}
