//! The manifest: every `sprig.toml` under `assets-src/`, parsed with spans so that each problem is
//! reported with its file, line and column. A file declares assets by kind (`[sdf.terrain]`) and
//! folder defaults (`[defaults.sdf]`, applying to assets declared in that folder and below it).
//! Defaults of each kind live in code; nothing is ever written into `assets-src/`.

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::ops::Range;

use anyhow::{Context, Result};
use toml::Spanned;
use toml::de::{DeArray, DeTable, DeValue};

use super::diagnostic::{AssetLabel, Diagnostic};
use super::kind::{DynKind, LoadUnit, LoadedAsset};
use super::paths::{Project, ProjectPath, Root};

pub use super::discovery::MANIFEST_FILE_NAME;
/// The table of folder defaults.
pub const DEFAULTS_TABLE: &str = "defaults";

/// The root manifest's table naming the team's remote cache (docs/remote-cache.md); the command
/// line reads it, the graph ignores it.
pub const REMOTE_CACHE_TABLE: &str = "remote-cache";

/// One manifest file's text; its spans are offset by `base` so that spans of all files share one
/// address space and a span alone says which file it is in.
#[derive(Debug)]
struct SourceText {
    name: String,
    folder: String,
    text: String,
    base: usize,
    line_starts: Vec<usize>,
}

/// The text of every manifest (plus the built-in defaults, as virtual files).
#[derive(Debug, Default)]
pub struct ManifestSources {
    files: Vec<SourceText>,
    next_base: usize,
}

impl ManifestSources {
    /// Finds and reads every manifest under `assets-src/`, in path order. Folders whose name starts
    /// with `.` and symbolic links to folders are not entered.
    pub fn discover(project: &Project) -> Result<Self> {
        Self::discover_remembering(project, false)
    }

    /// [`Self::discover`], which may use and (with `remember`, for a run holding the exclusive
    /// lock) record the last walk of `assets-src/` ([`super::discovery`]).
    pub fn discover_remembering(project: &Project, remember: bool) -> Result<Self> {
        let (found, _) = super::discovery::manifests(project, remember)?;
        let mut sources = Self::default();
        for relative in found {
            let path = ProjectPath::new(Root::Source, &relative);
            // A manifest may be a link, but only to a file inside assets-src/.
            project.check_inside(&path).map_err(crate::error::input_error)?;
            let text = project
                .disk()
                .read_to_string(&project.path(&path))
                .with_context(|| format!("{path}: cannot read"))
                .map_err(crate::error::as_input_error)?;
            let folder = path.relative_folder().to_owned();
            sources.add(path.as_str().to_owned(), folder, text);
        }
        Ok(sources)
    }

    /// Adds a text (a manifest, or a virtual file such as a kind's built-in defaults).
    pub fn add(&mut self, name: String, folder: String, text: String) -> usize {
        let mut line_starts = vec![0];
        line_starts.extend(text.match_indices('\n').map(|(index, _)| index + 1));
        let base = self.next_base;
        // One byte of gap keeps an end-of-file span inside its own file.
        self.next_base += text.len() + 1;
        self.files.push(SourceText { name, folder, text, base, line_starts });
        self.files.len() - 1
    }

    /// The manifest files (not the virtual ones) and their bytes.
    pub fn texts(&self) -> Vec<(ProjectPath, Vec<u8>)> {
        self.files
            .iter()
            .filter_map(|file| ProjectPath::parse(&file.name).map(|path| (path, file.text.clone().into_bytes())))
            .collect()
    }

    /// The manifest files (not the virtual ones), as project paths.
    pub fn manifest_paths(&self) -> Vec<ProjectPath> {
        self.files.iter().filter_map(|file| ProjectPath::parse(&file.name)).collect()
    }

    /// `file:line:column` of a span's start (1-based, columns in characters).
    pub fn locate(&self, span: &Range<usize>) -> String {
        let Some(file) = self.files.iter().rev().find(|file| file.base <= span.start) else {
            return "<manifest>".into();
        };
        let offset = (span.start - file.base).min(file.text.len());
        let line = file.line_starts.partition_point(|&start| start <= offset);
        let line_start = file.line_starts[line - 1];
        let column = file.text.get(line_start..offset).map_or(1, |text| text.chars().count() + 1);
        format!("{}:{line}:{column}", file.name)
    }

    /// A diagnostic as the user reads it: `assets-src/sprig.toml:3:7: message`.
    pub fn render(&self, diagnostic: &Diagnostic) -> String {
        match &diagnostic.span {
            Some(span) => format!("{}: {}", self.locate(span), diagnostic.message),
            None => diagnostic.message.clone(),
        }
    }

    /// Renders every diagnostic as one input error (exit code 2).
    pub fn error(&self, diagnostics: &[Diagnostic]) -> anyhow::Error {
        const SHOWN: usize = 50;
        let mut sorted: Vec<&Diagnostic> = diagnostics.iter().collect();
        sorted.sort_by_key(|diagnostic| diagnostic.span.as_ref().map_or(usize::MAX, |span| span.start));
        let mut lines: Vec<String> = sorted.iter().take(SHOWN).map(|d| self.render(d)).collect();
        if diagnostics.len() > SHOWN {
            lines.push(format!("... and {} more problems", diagnostics.len() - SHOWN));
        }
        crate::error::input_error(lines.join("\n"))
    }
}

/// An asset as declared, defaults merged and its kind's types checked.
pub struct DeclaredAsset {
    pub name: String,
    pub kind: &'static dyn DynKind,
    /// Folder of the declaring manifest inside `assets-src/`.
    pub folder: String,
    /// Span of the name in `[kind.name]`.
    pub header: Range<usize>,
    pub loaded: Box<dyn LoadedAsset>,
}

impl DeclaredAsset {
    /// `kind 'name'`, as messages name the asset.
    pub fn label(&self) -> AssetLabel<'_> {
        AssetLabel { kind: self.kind.table(), name: &self.name }
    }
}

impl fmt::Debug for DeclaredAsset {
    fn fmt(&self, formatter: &mut fmt::Formatter<'_>) -> fmt::Result {
        formatter.debug_struct("DeclaredAsset").field("name", &self.name).field("kind", &self.kind.table()).finish()
    }
}

struct RawAsset<'i> {
    kind: &'static dyn DynKind,
    name: String,
    header: Range<usize>,
    folder: String,
    table: Spanned<DeValue<'i>>,
}

struct RawDefaults<'i> {
    folder: String,
    table: DeTable<'i>,
}

/// Parses every manifest and loads every asset. All problems are collected, so that one run
/// reports them all; the result is `Err` when there is any.
pub fn declare(
    sources: &mut ManifestSources,
    kinds: &[&'static dyn DynKind],
) -> Result<Vec<DeclaredAsset>, Vec<Diagnostic>> {
    // Built-in defaults become virtual files first so that their spans have a home.
    let default_files: Vec<Option<usize>> = kinds
        .iter()
        .map(|kind| {
            kind.default_settings()
                .map(|text| sources.add(format!("<built-in defaults of {}>", kind.table()), String::new(), text))
        })
        .collect();
    let sources = &*sources;
    let mut diagnostics = Vec::new();
    let mut assets: Vec<RawAsset<'_>> = Vec::new();
    let mut defaults: HashMap<&'static str, Vec<RawDefaults<'_>>> = HashMap::new();
    let mut built_in: HashMap<&'static str, DeTable<'_>> = HashMap::new();

    for (kind, file) in kinds.iter().zip(&default_files) {
        let Some(file) = file else { continue };
        let source = &sources.files[*file];
        match DeTable::parse(&source.text) {
            Ok(table) => {
                if let DeValue::Table(table) = shift(spanned_table(table), source.base).into_inner() {
                    built_in.insert(kind.table(), table);
                }
            }
            Err(error) => diagnostics.push(Diagnostic::general(format!(
                "sprig bug: the built-in defaults of {} do not parse: {}",
                kind.table(),
                error.message()
            ))),
        }
    }

    for source in sources.files.iter().filter(|file| !file.name.starts_with('<')) {
        let table = match DeTable::parse(&source.text) {
            Ok(table) => shift(spanned_table(table), source.base),
            Err(error) => {
                let span =
                    error.span().map_or(source.base..source.base, |s| s.start + source.base..s.end + source.base);
                diagnostics.push(Diagnostic::at(span, error.message().trim_end().to_owned()));
                continue;
            }
        };
        let DeValue::Table(top) = table.into_inner() else { continue };
        for (key, value) in top {
            let key_span = key.span();
            let table_name = key.into_inner();
            if table_name == DEFAULTS_TABLE {
                collect_defaults(value, &source.folder, kinds, &mut defaults, &mut diagnostics);
                continue;
            }
            if table_name == REMOTE_CACHE_TABLE && source.folder.is_empty() {
                continue;
            }
            let Some(kind) = kinds.iter().find(|kind| kind.table() == table_name) else {
                diagnostics.push(Diagnostic::at(
                    key_span,
                    format!(
                        "unknown asset kind `{table_name}`; the kinds are {}, and `{DEFAULTS_TABLE}`",
                        kind_list(kinds)
                    ),
                ));
                continue;
            };
            let value_span = value.span();
            let DeValue::Table(entries) = value.into_inner() else {
                diagnostics.push(Diagnostic::at(
                    value_span,
                    format!("`{table_name}` must be a table of assets: [{table_name}.NAME]"),
                ));
                continue;
            };
            for (name, table) in entries {
                let header = name.span();
                let name = name.into_inner().into_owned();
                if let Err(problem) = check_name(&name) {
                    diagnostics.push(Diagnostic::at(header.clone(), format!("asset name {name:?}: {problem}")));
                    continue;
                }
                if !matches!(table.get_ref(), DeValue::Table(_)) {
                    diagnostics
                        .push(Diagnostic::at(table.span(), format!("{table_name} '{name}' must be a table of keys")));
                    continue;
                }
                assets.push(RawAsset { kind: *kind, name, header, folder: source.folder.clone(), table });
            }
        }
    }

    // Names are unique within a kind (a scene and its terrain may share a name); a name that
    // differs only in case would collide on case-insensitive file systems.
    let mut by_name: BTreeMap<(&str, String), &RawAsset<'_>> = BTreeMap::new();
    for asset in &assets {
        let folded = (asset.kind.table(), asset.name.to_ascii_lowercase());
        if let Some(first) = by_name.get(&folded) {
            let what = if first.name == asset.name { "is declared twice" } else { "differs only in case from another" };
            let label = AssetLabel { kind: asset.kind.table(), name: &asset.name };
            diagnostics.push(Diagnostic::at(
                asset.header.clone(),
                format!("{label} {what}; the other is '{}' at {}", first.name, sources.locate(&first.header)),
            ));
        } else {
            by_name.insert(folded, asset);
        }
    }

    for (kind, layers) in &defaults {
        let Some(kind) = kinds.iter().find(|candidate| candidate.table() == *kind) else { continue };
        for layer in layers {
            check_defaults_layer(*kind, layer, built_in.get(kind.table()), &mut diagnostics);
        }
    }

    let mut declared = Vec::with_capacity(assets.len());
    for asset in assets {
        let mut merged = built_in.get(asset.kind.table()).cloned().unwrap_or_default();
        let mut entry = DeTable::new();
        if let Some(layers) = defaults.get(asset.kind.table()) {
            // Shallow folders first, so that deeper ones override them.
            let mut applicable: Vec<&RawDefaults<'_>> =
                layers.iter().filter(|layer| folder_contains(&layer.folder, &asset.folder)).collect();
            applicable.sort_by_key(|layer| layer.folder.matches('/').count() + usize::from(!layer.folder.is_empty()));
            for layer in applicable {
                for (key, value) in &layer.table {
                    let name = key.get_ref().as_ref();
                    if asset.kind.entry_keys().contains(&name) {
                        // Others were reported by `check_defaults_layer`.
                        if asset.kind.defaultable_entry_keys().contains(&name) {
                            entry.insert(key.clone(), value.clone());
                        }
                    } else {
                        merged.insert(key.clone(), value.clone());
                    }
                }
            }
        }
        let table_span = asset.table.span();
        let DeValue::Table(own) = asset.table.into_inner() else { continue };
        for (key, value) in own {
            if asset.kind.entry_keys().contains(&key.get_ref().as_ref()) {
                entry.insert(key, value);
            } else {
                merged.insert(key, value);
            }
        }
        let unit = LoadUnit {
            name: &asset.name,
            folder: &asset.folder,
            header: asset.header.clone(),
            entry: Spanned::new(table_span.clone(), DeValue::Table(entry)),
            settings: Spanned::new(table_span, DeValue::Table(merged)),
        };
        match asset.kind.load(unit) {
            Ok(loaded) => declared.push(DeclaredAsset {
                name: asset.name,
                kind: asset.kind,
                folder: asset.folder,
                header: asset.header,
                loaded,
            }),
            Err(diagnostic) => diagnostics.push(diagnostic),
        }
    }

    if diagnostics.is_empty() { Ok(declared) } else { Err(diagnostics) }
}

fn collect_defaults<'i>(
    value: Spanned<DeValue<'i>>,
    folder: &str,
    kinds: &[&'static dyn DynKind],
    defaults: &mut HashMap<&'static str, Vec<RawDefaults<'i>>>,
    diagnostics: &mut Vec<Diagnostic>,
) {
    let span = value.span();
    let DeValue::Table(tables) = value.into_inner() else {
        diagnostics.push(Diagnostic::at(
            span,
            format!("`{DEFAULTS_TABLE}` must hold one table per kind: [{DEFAULTS_TABLE}.KIND]"),
        ));
        return;
    };
    for (kind_name, table) in tables {
        let Some(kind) = kinds.iter().find(|kind| kind.table() == kind_name.get_ref().as_ref()) else {
            diagnostics.push(Diagnostic::at(
                kind_name.span(),
                format!(
                    "[{DEFAULTS_TABLE}.{}]: unknown asset kind; the kinds are {}",
                    kind_name.get_ref(),
                    kind_list(kinds)
                ),
            ));
            continue;
        };
        let table_span = table.span();
        let DeValue::Table(table) = table.into_inner() else {
            diagnostics
                .push(Diagnostic::at(table_span, format!("[{DEFAULTS_TABLE}.{}] must be a table", kind.table())));
            continue;
        };
        defaults.entry(kind.table()).or_default().push(RawDefaults { folder: folder.to_owned(), table });
    }
}

/// A folder default may set any settings key (checked against the kind's settings type) and only
/// the entry keys its kind allows.
fn check_defaults_layer(
    kind: &dyn DynKind,
    layer: &RawDefaults<'_>,
    built_in: Option<&DeTable<'_>>,
    diagnostics: &mut Vec<Diagnostic>,
) {
    let mut settings = built_in.cloned().unwrap_or_default();
    let mut span = None;
    for (key, value) in &layer.table {
        span.get_or_insert(key.span());
        let name = key.get_ref().as_ref();
        if kind.entry_keys().contains(&name) {
            if !kind.defaultable_entry_keys().contains(&name) {
                diagnostics.push(Diagnostic::at(
                    key.span(),
                    format!(
                        "[{DEFAULTS_TABLE}.{}]: `{name}` belongs to each asset and cannot have a folder default",
                        kind.table()
                    ),
                ));
            }
        } else {
            settings.insert(key.clone(), value.clone());
        }
    }
    let span = span.unwrap_or(0..0);
    if let Err(error) = kind.check_settings(Spanned::new(span.clone(), DeValue::Table(settings))) {
        diagnostics.push(Diagnostic::at(
            error.span().unwrap_or(span),
            format!("[{DEFAULTS_TABLE}.{}]: {}", kind.table(), error.message().trim_end()),
        ));
    }
}

fn folder_contains(outer: &str, inner: &str) -> bool {
    outer.is_empty() || inner == outer || inner.strip_prefix(outer).is_some_and(|rest| rest.starts_with('/'))
}

fn kind_list(kinds: &[&'static dyn DynKind]) -> String {
    kinds.iter().map(|kind| format!("`{}`", kind.table())).collect::<Vec<_>>().join(", ")
}

/// Asset names become file names in `build-out/` and node ids, so they are restricted to a
/// portable alphabet: letters, digits, `-`, `_` and `.`, starting with a letter or digit.
pub fn check_name(name: &str) -> Result<(), &'static str> {
    const MAX: usize = 128;
    let mut chars = name.chars();
    match chars.next() {
        None => return Err("names cannot be empty"),
        Some(first) if !first.is_ascii_alphanumeric() => {
            return Err("names start with an ASCII letter or digit (a-z, A-Z, 0-9)");
        }
        _ => {}
    }
    if name.len() > MAX {
        return Err("names are at most 128 characters");
    }
    if !chars.all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.')) {
        return Err("names use only ASCII letters, digits, '-', '_' and '.' (they become file names)");
    }
    Ok(())
}

fn spanned_table(table: Spanned<DeTable<'_>>) -> Spanned<DeValue<'_>> {
    let span = table.span();
    Spanned::new(span, DeValue::Table(table.into_inner()))
}

/// Moves every span of a parsed file by `base` into the shared address space.
fn shift(value: Spanned<DeValue<'_>>, base: usize) -> Spanned<DeValue<'_>> {
    let span = value.span();
    let moved = span.start + base..span.end + base;
    let inner = match value.into_inner() {
        DeValue::Array(array) => {
            DeValue::Array(array.into_iter().map(|item| shift(item, base)).collect::<DeArray<'_>>())
        }
        DeValue::Table(table) => DeValue::Table(
            table
                .into_iter()
                .map(|(key, item)| {
                    let key_span = key.span();
                    (Spanned::new(key_span.start + base..key_span.end + base, key.into_inner()), shift(item, base))
                })
                .collect(),
        ),
        other => other,
    };
    Spanned::new(moved, inner)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locate_counts_lines_and_characters_from_one() {
        let mut sources = ManifestSources::default();
        sources.add("a.toml".into(), String::new(), "x = 1\n".into());
        sources.add("b.toml".into(), String::new(), "[t]\nké = 2\n  y = 3\n".into());
        let b = sources.files[1].base;
        assert_eq!(sources.locate(&(0..1)), "a.toml:1:1");
        assert_eq!(sources.locate(&(b + 4..b + 5)), "b.toml:2:1");
        let y = sources.files[1].text.find('y').expect("y");
        assert_eq!(sources.locate(&(b + y..b + y + 1)), "b.toml:3:3");
        let two = sources.files[1].text.find('2').expect("2");
        assert_eq!(sources.locate(&(b + two..b + two + 1)), "b.toml:2:6");
    }

    #[test]
    fn names_are_portable_file_names() {
        assert!(check_name("terrain").is_ok());
        assert!(check_name("a00001-s1").is_ok());
        assert!(check_name("fern.stem_2").is_ok());
        assert!(check_name("").is_err());
        assert!(check_name(".hidden").is_err());
        assert!(check_name("a/b").is_err());
        assert!(check_name("a b").is_err());
        assert!(check_name(&"x".repeat(129)).is_err());
    }

    #[test]
    fn folder_defaults_apply_to_their_folder_and_below() {
        assert!(folder_contains("", "plants/fern"));
        assert!(folder_contains("plants", "plants/fern"));
        assert!(folder_contains("plants/fern", "plants/fern"));
        assert!(!folder_contains("plants/fern", "plants"));
        assert!(!folder_contains("plant", "plants/fern"));
    }
}
