//! `DIR/status.json` (and the same object as `DIR/status.js`, which the page polls): what the
//! last refresh did. Written atomically after everything else of a refresh, so a reader that sees
//! a new generation also sees its images and page.

use std::path::Path;

use anyhow::Result;
use serde::{Deserialize, Serialize};

/// Milliseconds spent in each phase of a refresh, so far (a refresh may publish several
/// generations: parts, then plants, then scenes).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Timings {
    /// From the first file-system event to the start of the rebuild (the debounce included).
    pub detect_ms: f64,
    /// The graph bringing the outputs up to date.
    pub rebuild_ms: f64,
    /// Stepping the runtime's simulation for animations.
    pub simulate_ms: f64,
    /// Drawing frames.
    pub render_ms: f64,
    /// Encoding images.
    pub encode_ms: f64,
    /// `sprig check` on the scenes redone.
    pub check_ms: f64,
    /// Reading outputs, copying images, writing the page.
    pub write_ms: f64,
    /// From the first event (or the start) to this status.
    pub total_ms: f64,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Status {
    /// Incremented by every refresh, failed ones included.
    pub generation: u64,
    /// When the refresh ended, UTC, RFC 3339.
    pub time: String,
    /// Graph nodes rebuilt by this refresh (`KIND:NAME`).
    pub rebuilt: Vec<String>,
    /// Cards redone by this refresh so far (`KIND:NAME`); the others kept their images.
    pub refreshed: Vec<String>,
    /// Cards still to be redone by the next generation (scenes follow their plants).
    pub pending: Vec<String>,
    /// Cards whose assets failed to build (`KIND:NAME`).
    pub failed: Vec<String>,
    /// Why the refresh as a whole failed (a manifest error); the page keeps the last good cards.
    pub error: Option<String>,
    /// Files the watcher reported, project-relative.
    pub changed: Vec<String>,
    pub timings: Timings,
}

impl Status {
    /// Writes `status.json` and `status.js`, each atomically.
    pub fn write(&self, folder: &Path) -> Result<()> {
        let json = serde_json::to_string_pretty(self)?;
        crate::fsio::write_atomic(&folder.join("status.js"), format!("sprigStatus({json});\n").as_bytes())?;
        crate::fsio::write_atomic(&folder.join("status.json"), format!("{json}\n").as_bytes())
    }
}

pub fn now() -> String {
    humantime::format_rfc3339_millis(std::time::SystemTime::now()).to_string()
}
