//! What a run is asked to do: build, dry run or check, of which targets, within which limits.

use crate::graph::lock::Contention;
use crate::graph::plan::Targets;

/// What a run does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Build what is stale.
    Build,
    /// Plan and explain; execute and write nothing.
    DryRun,
    /// For CI: report stale, missing and edited outputs; write nothing.
    Check,
}

impl Mode {
    pub(super) fn name(self) -> &'static str {
        match self {
            Mode::Build => "build",
            Mode::DryRun => "dry-run",
            Mode::Check => "check",
        }
    }
}

#[derive(Debug, Clone)]
pub struct BuildOptions {
    pub targets: Targets,
    pub jobs: usize,
    pub heavy_jobs: usize,
    /// Bytes the memory-heavy stages running together may need, by each node's estimate
    /// ([`crate::graph::jobs::heavy_peak_bytes`] of its input image); one always runs. `None`: no
    /// bound beyond `heavy_jobs`.
    pub heavy_memory: Option<u64>,
    pub mode: Mode,
    pub contention: Contention,
    /// Make's jobserver (see [`crate::graph::jobs::inherited`]): every job beyond the first needs a token.
    pub jobserver: Option<jobserver::Client>,
    /// The team's remote cache (docs/remote-cache.md); `None`: local state only.
    pub remote: Option<crate::graph::remote::Remote>,
}

impl BuildOptions {
    /// A build of `targets` with `jobs` jobs as `sprig build` runs it by default: as many heavy
    /// stages as jobs within 3/4 of free memory, waiting for another build's lock, no jobserver and
    /// no remote cache. Callers change what differs with struct update syntax.
    pub fn build(targets: Targets, jobs: usize) -> Self {
        Self {
            targets,
            jobs,
            heavy_jobs: jobs,
            heavy_memory: crate::graph::jobs::default_heavy_memory(),
            mode: Mode::Build,
            contention: Contention::Wait,
            jobserver: None,
            remote: None,
        }
    }
}
