//! `--watch`: refresh whenever something under `assets-src/` changes. The watcher only hints (the
//! graph looks at every file and decides what is stale); events are debounced, so an editor's
//! save (a temporary file, a rename) is one refresh.

use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use notify::{EventKind, RecursiveMode, Watcher};

use super::session::Session;

/// Quiet time after the last event before refreshing.
pub const DEBOUNCE: Duration = Duration::from_millis(30);
/// A refresh starts at the latest this long after the first event, even while events go on.
pub const MAX_DELAY: Duration = Duration::from_millis(300);

/// Paths an event names that are worth a refresh: real changes, not reads or sprig's own
/// temporary files.
fn interesting(event: &notify::Event) -> Vec<PathBuf> {
    if matches!(event.kind, EventKind::Access(_) | EventKind::Other) {
        return Vec::new();
    }
    event
        .paths
        .iter()
        .filter(|path| {
            let name = path.file_name().map(|name| name.to_string_lossy()).unwrap_or_default();
            !name.starts_with('.') && !crate::fsio::is_temporary(&name) && !name.ends_with('~')
        })
        .cloned()
        .collect()
}

/// Watches `assets-src/` and refreshes on every change until the process is stopped (or, for
/// tests, `max_refreshes` refreshes have been made).
pub fn watch(session: &mut Session, max_refreshes: Option<u64>) -> Result<()> {
    let (sender, events) = mpsc::channel();
    let mut watcher = notify::recommended_watcher(move |event: notify::Result<notify::Event>| {
        let _ = sender.send(event);
    })
    .context("cannot start the file watcher")?;
    let sources = session.project_root().join(crate::graph::paths::SOURCE_DIR);
    watcher
        .watch(&sources, RecursiveMode::Recursive)
        .with_context(|| format!("{}: cannot watch", sources.display()))?;
    eprintln!("sprig: watching {} (Ctrl-C stops); the page reloads itself", sources.display());
    let mut refreshes = 0;
    loop {
        if max_refreshes.is_some_and(|max| refreshes >= max) {
            return Ok(());
        }
        // Wait for the first interesting event.
        let mut changed: Vec<PathBuf> = Vec::new();
        let first_seen;
        loop {
            let event = events.recv().context("the file watcher stopped")?;
            match event {
                Ok(event) => changed.extend(interesting(&event)),
                Err(error) => eprintln!("sprig: warning: file watcher: {error}"),
            }
            if !changed.is_empty() {
                first_seen = Instant::now();
                break;
            }
        }
        // Debounce: until quiet, or the longest delay.
        loop {
            let left = MAX_DELAY.saturating_sub(first_seen.elapsed());
            if left.is_zero() {
                break;
            }
            match events.recv_timeout(DEBOUNCE.min(left)) {
                Ok(Ok(event)) => changed.extend(interesting(&event)),
                Ok(Err(error)) => eprintln!("sprig: warning: file watcher: {error}"),
                Err(mpsc::RecvTimeoutError::Timeout) => break,
                Err(mpsc::RecvTimeoutError::Disconnected) => anyhow::bail!("the file watcher stopped"),
            }
        }
        changed.sort();
        changed.dedup();
        match session.refresh(&changed, first_seen) {
            Ok(outcome) => eprintln!("sprig: {}", super::session::describe(&outcome.status)),
            Err(error) => eprintln!("sprig: error: refresh failed: {error:#}"),
        }
        refreshes += 1;
    }
}
