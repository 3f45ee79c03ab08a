//! The build lock: an advisory lock on `build-out/.sprig/lock`, exclusive for every run that writes
//! (`build`, `clean`) and shared for runs that only read (`build --check`, `build --dry-run`). The
//! holder of the exclusive lock writes its pid into the file, so that a waiting run can say whom it
//! waits for (through the reporter, so that `--message-format json` stays JSON). The operating
//! system drops the lock when the process dies, even by `kill -9`.

use anyhow::{Context, Result, bail};

use super::disk::{Held, cannot};
use super::paths::Project;
use super::report::{Event, Reporter};

const FILE_NAME: &str = "lock";

/// Held for the whole run; dropping it releases the lock.
#[derive(Debug)]
pub struct BuildLock {
    _held: Held,
}

/// What to do when another run holds the lock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Contention {
    Wait,
    Fail,
}

/// Takes the exclusive lock, creating `build-out/.sprig/` and the lock file if needed. When another
/// run holds it, says so through `reporter` before waiting.
pub fn exclusive(project: &Project, contention: Contention, reporter: &Reporter) -> Result<BuildLock> {
    let state_dir = project.state_dir();
    project.disk().create_dir_all(&state_dir).with_context(cannot("create", &state_dir))?;
    let held = project.disk().lock_exclusive(&state_dir.join(FILE_NAME), &mut waiter(contention, reporter))?;
    Ok(BuildLock { _held: held })
}

/// Takes a shared lock if the lock file exists (a project never built has nothing to wait for, and
/// a read-only run creates nothing). `None` when there is no lock file.
pub fn shared(project: &Project, contention: Contention, reporter: &Reporter) -> Result<Option<BuildLock>> {
    let path = project.state_dir().join(FILE_NAME);
    let held = project.disk().lock_shared(&path, &mut waiter(contention, reporter))?;
    Ok(held.map(|held| BuildLock { _held: held }))
}

/// What a run does when the lock is taken: refuse at once, or report and wait.
fn waiter(contention: Contention, reporter: &Reporter) -> impl FnMut(Option<u32>) -> Result<()> {
    move |pid| {
        let who = pid.map_or_else(|| "another sprig run".to_owned(), |pid| format!("another sprig run (pid {pid})"));
        if contention == Contention::Fail {
            bail!("build-out/ is locked by {who}; not waiting (--no-wait)");
        }
        reporter.event(&Event::Waiting { pid, message: &format!("waiting for {who} to finish with build-out/ ...") });
        Ok(())
    }
}
