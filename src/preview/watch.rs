//! `--watch`: refresh whenever something under `assets-src/` changes. The graph trusts the paths
//! the watcher names and looks at only those sources (and every output); after a rescan, an
//! error, or a minute since it last did, a refresh looks at every file. Events are debounced, so
//! an editor's save (a temporary file, a rename) is one refresh.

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

/// A refresh looks at every file when the last one that did is this old.
const FULL_LOOK_EVERY: Duration = Duration::from_secs(60);

/// What one event from the watcher adds: paths worth a refresh, or that it must look at everything.
fn note(event: notify::Result<notify::Event>, changed: &mut Vec<PathBuf>, rescan: &mut bool) {
    match event {
        Ok(event) if event.need_rescan() => *rescan = true,
        Ok(event) => changed.extend(interesting(&event)),
        Err(error) => {
            eprintln!("sprig: warning: file watcher: {error}");
            *rescan = true;
        }
    }
}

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
    let mut last_full_look = Instant::now();
    loop {
        if max_refreshes.is_some_and(|max| refreshes >= max) {
            return Ok(());
        }
        // Wait for the first interesting event.
        let mut changed: Vec<PathBuf> = Vec::new();
        // The watcher lost events (its queue overflowed) or failed: the paths are no guide.
        let mut rescan = false;
        let first_seen;
        loop {
            let event = events.recv().context("the file watcher stopped")?;
            note(event, &mut changed, &mut rescan);
            if !changed.is_empty() || rescan {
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
                Ok(event) => note(event, &mut changed, &mut rescan),
                Err(mpsc::RecvTimeoutError::Timeout) => break,
                Err(mpsc::RecvTimeoutError::Disconnected) => anyhow::bail!("the file watcher stopped"),
            }
        }
        changed.sort();
        changed.dedup();
        // The graph trusts the paths; no paths makes it look at every file, after a rescan and
        // once in a while, so that a change the watcher missed is not missed for long.
        if rescan || last_full_look.elapsed() >= FULL_LOOK_EVERY {
            changed.clear();
            last_full_look = Instant::now();
        }
        match session.refresh(&changed, first_seen) {
            Ok(outcome) => eprintln!("sprig: {}", super::session::describe(&outcome.status)),
            Err(error) => eprintln!("sprig: error: refresh failed: {error:#}"),
        }
        refreshes += 1;
    }
}
