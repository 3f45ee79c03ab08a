//! Node keys and the reasons a node is out of date.
//!
//! A key is a blake3 hash of: the stage name, the stage's output-format version, the target
//! platform, the stage parameters in canonical JSON, every declared input as (project-relative
//! path, content hash), and every output path. Nothing absolute, no timestamps, no environment:
//! every machine computes the same key for the same sources (the lessons of Bazel's action keys
//! and Unity's artifact keys). Inputs of other nodes enter by their output hashes, so a rebuild
//! that reproduces identical bytes stops there (ninja's restat, "early cut-off").

use std::fmt;

use super::files::{FileState, Hash, hash_text};
use super::state::NodeRecord;

/// The one target platform sprig builds for today; part of every key so that adding platforms
/// later invalidates nothing by accident.
pub const TARGET_PLATFORM: &str = "pc";

/// Domain separation for keys; changing it (with [`super::state::VERSION`]) changes every key.
const KEY_CONTEXT: &str = "sprig asset graph node key, version 1";

/// Domain separation for chain keys ([`KeyParts::chain_key`]), which never equal a node key.
const CHAIN_CONTEXT: &str = "sprig asset graph chain key, version 1";

/// Everything a key is made of, borrowed from the node and the hashes of its inputs.
#[derive(Debug, Clone, Copy)]
pub struct KeyParts<'a> {
    pub stage: &'a str,
    pub format_version: u32,
    pub platform: &'a str,
    pub params_json: &'a str,
    pub inputs: &'a [(&'a str, Hash)],
    pub outputs: &'a [&'a str],
}

impl KeyParts<'_> {
    pub fn key(&self) -> Hash {
        self.hash_in(KEY_CONTEXT)
    }

    /// The key of a conversion named by its sources alone: the same parts, but each input another
    /// node makes enters by that node's chain key instead of its output's hash, so it is known
    /// before anything upstream is built. The remote cache finds a whole chain with it at once;
    /// an entry found so is used only once the node's real [`Self::key`] is known and equals the
    /// key the entry was made for (docs/remote-cache.md, "Chains").
    pub fn chain_key(&self) -> Hash {
        self.hash_in(CHAIN_CONTEXT)
    }

    fn hash_in(&self, context: &str) -> Hash {
        let mut hasher = blake3::Hasher::new_derive_key(context);
        let mut text = |text: &str| {
            hasher.update(&(text.len() as u64).to_le_bytes());
            hasher.update(text.as_bytes());
        };
        text(self.stage);
        text(&self.format_version.to_string());
        text(self.platform);
        text(self.params_json);
        text(&self.inputs.len().to_string());
        for (path, _) in self.inputs {
            text(path);
        }
        text(&self.outputs.len().to_string());
        for path in self.outputs {
            text(path);
        }
        for (_, hash) in self.inputs {
            hasher.update(hash);
        }
        *hasher.finalize().as_bytes()
    }

    /// The record a successful build of these parts leaves.
    pub fn record(&self, extra_inputs: Vec<(String, Hash)>, outputs: Vec<(String, Hash)>) -> NodeRecord {
        NodeRecord {
            key: self.key(),
            stage: self.stage.to_owned(),
            format_version: self.format_version,
            platform: self.platform.to_owned(),
            params_json: self.params_json.to_owned(),
            inputs: self.inputs.iter().map(|(path, hash)| ((*path).to_owned(), *hash)).collect(),
            extra_inputs,
            outputs,
        }
    }
}

/// Why a node must run: the first component that differs from its last build, in key order, then
/// the state of its outputs on disk.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Reason {
    NeverBuilt,
    StageRenamed { old: String, new: String },
    FormatVersion { stage: String, old: u32, new: u32 },
    Platform { old: String, new: String },
    Setting { path: String, old: String, new: String },
    InputChanged(String),
    NewDependency(String),
    DependencyRemoved(String),
    OutputsDeclared,
    ExtraInputChanged(String),
    ExtraInputGone(String),
    OutputMissing(String),
    OutputEdited(String),
    OutputUnusable(String),
}

impl fmt::Display for Reason {
    fn fmt(&self, formatter: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Reason::NeverBuilt => write!(formatter, "never built"),
            Reason::StageRenamed { old, new } => write!(formatter, "stage {old} -> {new}"),
            Reason::FormatVersion { stage, old, new } => write!(formatter, "stage {stage} format {old} -> {new}"),
            Reason::Platform { old, new } => write!(formatter, "platform {old} -> {new}"),
            Reason::Setting { path, old, new } => write!(formatter, "setting {path} {old} -> {new}"),
            Reason::InputChanged(path) => write!(formatter, "input {path} changed"),
            Reason::NewDependency(path) => write!(formatter, "new dependency {path}"),
            Reason::DependencyRemoved(path) => write!(formatter, "dependency {path} removed"),
            Reason::OutputsDeclared => write!(formatter, "the set of outputs changed"),
            Reason::ExtraInputChanged(path) => write!(formatter, "discovered dependency {path} changed"),
            Reason::ExtraInputGone(path) => write!(formatter, "discovered dependency {path} is gone"),
            Reason::OutputMissing(path) => write!(formatter, "output {path} missing"),
            Reason::OutputEdited(path) => write!(formatter, "output {path} changed since it was built"),
            Reason::OutputUnusable(problem) => write!(formatter, "{problem}"),
        }
    }
}

/// Compares a node's current key parts with its record. `None` when the key matches; the caller
/// then checks extra inputs and outputs with [`check_files`].
pub fn key_change(parts: &KeyParts<'_>, record: Option<&NodeRecord>) -> Option<Reason> {
    let Some(record) = record else { return Some(Reason::NeverBuilt) };
    if record.key == parts.key() {
        return None;
    }
    if record.stage != parts.stage {
        return Some(Reason::StageRenamed { old: record.stage.clone(), new: parts.stage.to_owned() });
    }
    if record.format_version != parts.format_version {
        return Some(Reason::FormatVersion {
            stage: parts.stage.to_owned(),
            old: record.format_version,
            new: parts.format_version,
        });
    }
    if record.platform != parts.platform {
        return Some(Reason::Platform { old: record.platform.clone(), new: parts.platform.to_owned() });
    }
    if record.params_json != parts.params_json {
        return Some(setting_change(&record.params_json, parts.params_json));
    }
    for (path, hash) in parts.inputs {
        match record.inputs.iter().find(|(old, _)| old == path) {
            None => return Some(Reason::NewDependency((*path).to_owned())),
            Some((_, old)) if old != hash => return Some(Reason::InputChanged((*path).to_owned())),
            _ => {}
        }
    }
    if let Some((path, _)) = record.inputs.iter().find(|(old, _)| !parts.inputs.iter().any(|(path, _)| path == old)) {
        return Some(Reason::DependencyRemoved(path.clone()));
    }
    // Same inputs in another order, or other outputs.
    if record.outputs.len() != parts.outputs.len()
        || record.outputs.iter().zip(parts.outputs).any(|((old, _), new)| old != new)
    {
        return Some(Reason::OutputsDeclared);
    }
    Some(Reason::InputChanged("(order of inputs)".into()))
}

/// With the key unchanged: every extra input must still hash the same, and every output must be on
/// disk with the hash it was built with (an output deleted or edited by hand is rebuilt).
pub fn check_files<'a>(record: &NodeRecord, state_of: impl Fn(&str) -> Option<&'a FileState>) -> Option<Reason> {
    for (path, hash) in &record.extra_inputs {
        match state_of(path) {
            Some(FileState::Present { hash: now, .. }) if now == hash => {}
            Some(FileState::Present { .. }) => return Some(Reason::ExtraInputChanged(path.clone())),
            _ => return Some(Reason::ExtraInputGone(path.clone())),
        }
    }
    for (path, hash) in &record.outputs {
        match state_of(path) {
            Some(FileState::Present { hash: now, .. }) if now == hash => {}
            Some(FileState::Present { .. }) => return Some(Reason::OutputEdited(path.clone())),
            Some(FileState::Unusable(problem)) => return Some(Reason::OutputUnusable(problem.clone())),
            _ => return Some(Reason::OutputMissing(path.clone())),
        }
    }
    None
}

/// The first parameter that differs, as `setting spread 8 -> 12` (dotted paths for nested values).
fn setting_change(old: &str, new: &str) -> Reason {
    let parse = |text: &str| {
        serde_json::from_str::<serde_json::Value>(text).unwrap_or(serde_json::Value::String(text.to_owned()))
    };
    let (old, new) = (parse(old), parse(new));
    let (path, old, new) = first_difference(&old, &new, String::new())
        .unwrap_or_else(|| ("(parameters)".into(), old.to_string(), new.to_string()));
    Reason::Setting { path: if path.is_empty() { "(parameters)".into() } else { path }, old, new }
}

fn first_difference(
    old: &serde_json::Value,
    new: &serde_json::Value,
    path: String,
) -> Option<(String, String, String)> {
    use serde_json::Value;
    let join = |key: &str| if path.is_empty() { key.to_owned() } else { format!("{path}.{key}") };
    match (old, new) {
        (Value::Object(old), Value::Object(new)) => {
            let mut keys: Vec<&String> = old.keys().chain(new.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|key| match (old.get(key), new.get(key)) {
                (Some(a), Some(b)) => first_difference(a, b, join(key)),
                (Some(a), None) => Some((join(key), a.to_string(), "(unset)".into())),
                (None, Some(b)) => Some((join(key), "(unset)".into(), b.to_string())),
                (None, None) => None,
            })
        }
        (Value::Array(a), Value::Array(b)) if a.len() == b.len() => {
            a.iter().zip(b).enumerate().find_map(|(index, (a, b))| first_difference(a, b, format!("{path}[{index}]")))
        }
        (a, b) if a == b => None,
        (a, b) => Some((path, a.to_string(), b.to_string())),
    }
}

/// Shortens a hash for messages.
pub fn short(hash: &Hash) -> String {
    hash_text(hash)[..7 + 12].to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parts<'a>(params: &'a str, inputs: &'a [(&'a str, Hash)], outputs: &'a [&'a str]) -> KeyParts<'a> {
        KeyParts { stage: "sdf", format_version: 3, platform: TARGET_PLATFORM, params_json: params, inputs, outputs }
    }

    #[test]
    fn keys_change_with_every_component_and_only_then() {
        let inputs = [("assets-src/a.tga", [1u8; 32])];
        let outputs = ["build-out/sdf/a.tga"];
        let base = parts(r#"{"spread":8}"#, &inputs, &outputs);
        assert_eq!(base.key(), parts(r#"{"spread":8}"#, &inputs, &outputs).key());
        let mut variants = vec![
            KeyParts { stage: "sdf2", ..base },
            KeyParts { format_version: 4, ..base },
            KeyParts { platform: "ps3", ..base },
            KeyParts { params_json: r#"{"spread":12}"#, ..base },
        ];
        let other_hash = [("assets-src/a.tga", [2u8; 32])];
        let other_path = [("assets-src/b.tga", [1u8; 32])];
        let other_output = ["build-out/sdf/b.tga"];
        variants.push(KeyParts { inputs: &other_hash, ..base });
        variants.push(KeyParts { inputs: &other_path, ..base });
        variants.push(KeyParts { outputs: &other_output, ..base });
        variants.push(KeyParts { inputs: &[], ..base });
        for variant in &variants {
            assert_ne!(variant.key(), base.key(), "{variant:?}");
        }
    }

    #[test]
    fn chain_keys_are_apart_from_node_keys() {
        let inputs = [("assets-src/a.tga", [1u8; 32])];
        let outputs = ["build-out/sdf/a.tga"];
        let base = parts("{}", &inputs, &outputs);
        assert_ne!(base.chain_key(), base.key());
        assert_eq!(base.chain_key(), parts("{}", &inputs, &outputs).chain_key());
        assert_ne!(base.chain_key(), KeyParts { params_json: "{ }", ..base }.chain_key());
    }

    #[test]
    fn length_prefixes_keep_components_apart() {
        let a = KeyParts { stage: "ab", params_json: "c", ..parts("", &[], &[]) };
        let b = KeyParts { stage: "a", params_json: "bc", ..parts("", &[], &[]) };
        assert_ne!(a.key(), b.key());
    }

    #[test]
    fn explain_names_the_first_component_that_changed() {
        let inputs = [("assets-src/a.tga", [1u8; 32])];
        let outputs = ["build-out/sdf/a.tga"];
        let old = parts(r#"{"spread":8,"method":"exact"}"#, &inputs, &outputs).record(vec![], vec![]);
        let changed_setting = parts(r#"{"spread":12,"method":"exact"}"#, &inputs, &outputs);
        assert_eq!(key_change(&changed_setting, Some(&old)).expect("stale").to_string(), "setting spread 8 -> 12");
        let bumped = KeyParts { format_version: 4, ..changed_setting };
        assert_eq!(key_change(&bumped, Some(&old)).expect("stale").to_string(), "stage sdf format 3 -> 4");
        let new_input = [("assets-src/a.tga", [9u8; 32])];
        let changed_input = parts(r#"{"spread":8,"method":"exact"}"#, &new_input, &outputs);
        assert_eq!(
            key_change(&changed_input, Some(&old)).expect("stale").to_string(),
            "input assets-src/a.tga changed"
        );
        let more = [("assets-src/a.tga", [1u8; 32]), ("assets-src/b.tga", [1u8; 32])];
        let added = parts(r#"{"spread":8,"method":"exact"}"#, &more, &outputs);
        assert_eq!(key_change(&added, Some(&old)).expect("stale").to_string(), "new dependency assets-src/b.tga");
        let same = parts(r#"{"spread":8,"method":"exact"}"#, &inputs, &outputs);
        assert_eq!(key_change(&same, Some(&old)), None);
        assert_eq!(key_change(&same, None), Some(Reason::NeverBuilt));
    }

    #[test]
    fn outputs_must_be_on_disk_with_their_recorded_hash() {
        let record = parts("{}", &[], &["build-out/x"]).record(vec![], vec![("build-out/x".into(), [5u8; 32])]);
        let sig = super::super::disk::FileSig { size: 1, mtime_ns: 0, ctime_ns: 0, inode: 1 };
        let good = FileState::Present { sig, hash: [5u8; 32] };
        let edited = FileState::Present { sig, hash: [6u8; 32] };
        assert_eq!(check_files(&record, |_| Some(&good)), None);
        assert_eq!(check_files(&record, |_| Some(&edited)), Some(Reason::OutputEdited("build-out/x".into())));
        assert_eq!(
            check_files(&record, |_| Some(&FileState::Missing)),
            Some(Reason::OutputMissing("build-out/x".into()))
        );
    }
}
