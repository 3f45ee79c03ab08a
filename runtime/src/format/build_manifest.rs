//! `build-out/manifest.json`: every output of the last build with its content hash and the node
//! that made it, sorted by path, so that CI can diff two builds and a reader can verify files.

use serde::{Deserialize, Serialize};

use super::ContentHash;

pub const BUILD_MANIFEST_FORMAT: &str = "sprig-build-manifest";
/// Bumped whenever the meaning or layout of the build manifest changes.
pub const BUILD_MANIFEST_VERSION: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BuildManifest {
    pub format: String,
    pub format_version: u32,
    /// Sorted by `path`.
    pub outputs: Vec<BuiltOutput>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BuiltOutput {
    /// Relative to `build-out/`, with `/` separators.
    pub path: String,
    pub hash: ContentHash,
    /// The graph node that wrote it: `KIND:NAME`.
    pub node: String,
}
