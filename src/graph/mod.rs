//! The asset graph (docs/techniques.md §2.1): every conversion runs from one dependency graph,
//! incremental by content, parallel, pruned to the scenes asked for, and safe to interrupt at any
//! moment.
//!
//! - [`manifest`] reads every `sprig.toml` in `assets-src/` (found by [`discovery`]) with spans,
//!   reporting [`diagnostic`]s; [`kind`] turns entries into nodes of a [`stage::Stage`]; [`plan`]
//!   links them into a checked, ordered [`plan::Graph`].
//! - [`files`] keeps signatures and content hashes (the stat cache); [`key`] makes node keys and
//!   explains what changed; [`state`] remembers each node's last build.
//! - [`exec`] runs a build under the [`lock`], on rayon, within the limits of [`jobs`], reporting
//!   through [`report`]; [`outputs`] writes `build-out/manifest.json` and cleans; [`export`]
//!   writes the graph as DOT, JSON or `build.ninja`; [`fastpath`] and [`snapshot`] keep what the
//!   next run can reuse (the no-op answer, the planned graph).
//! - [`disk`] is the one seam to the file system: every file the graph reads, writes or locks
//!   goes through the [`disk::Disk`] its [`paths::Project`] holds.
//! - [`remote`] speaks Bazel's HTTP remote-cache protocol, so a team shares converted outputs.
//! - [`stages`] holds the built-in stages.

pub mod clean;
pub mod diagnostic;
pub mod discovery;
pub mod disk;
pub mod exec;
pub mod export;
pub mod fastpath;
pub mod files;
pub mod jobs;
pub mod key;
pub mod kind;
pub mod lock;
pub mod manifest;
pub mod outputs;
pub mod paths;
pub mod plan;
pub mod remote;
pub mod report;
pub mod snapshot;
pub mod stage;
pub mod stages;
pub mod state;
mod store;
#[cfg(test)]
mod tests;
