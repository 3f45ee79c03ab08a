//! The build lock: an advisory lock on `build-out/.sprig/lock`, exclusive for every run that writes
//! (`build`, `clean`) and shared for runs that only read (`build --check`, `build --dry-run`). The
//! holder of the exclusive lock writes its pid into the file, so that a waiting run can say whom it
//! waits for. The operating system drops the lock when the process dies, even by `kill -9`.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::Path;

use anyhow::{Context, Result, bail};

const FILE_NAME: &str = "lock";

/// Held for the whole run; dropping it releases the lock.
#[derive(Debug)]
pub struct BuildLock {
    _file: File,
}

/// What to do when another run holds the lock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Contention {
    Wait,
    Fail,
}

/// Takes the exclusive lock, creating `state_dir` and the lock file if needed. `on_wait` is called
/// once with the holder's pid (when known) before blocking.
pub fn exclusive(state_dir: &Path, contention: Contention, on_wait: impl FnOnce(Option<u32>)) -> Result<BuildLock> {
    std::fs::create_dir_all(state_dir).with_context(|| format!("{}: cannot create", state_dir.display()))?;
    let path = state_dir.join(FILE_NAME);
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .with_context(|| format!("{}: cannot open the build lock", path.display()))?;
    take(&file, &path, true, contention, on_wait)?;
    file.set_len(0)?;
    file.rewind()?;
    writeln!(file, "{}", std::process::id())?;
    Ok(BuildLock { _file: file })
}

/// Takes a shared lock if the lock file exists (a project never built has nothing to wait for, and
/// a read-only run creates nothing). `None` when there is no lock file.
pub fn shared(
    state_dir: &Path,
    contention: Contention,
    on_wait: impl FnOnce(Option<u32>),
) -> Result<Option<BuildLock>> {
    let path = state_dir.join(FILE_NAME);
    let file = match File::open(&path) {
        Ok(file) => file,
        Err(error) if error.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(error) => return Err(error).with_context(|| format!("{}: cannot open the build lock", path.display())),
    };
    take(&file, &path, false, contention, on_wait)?;
    Ok(Some(BuildLock { _file: file }))
}

fn take(
    file: &File,
    path: &Path,
    exclusive: bool,
    contention: Contention,
    on_wait: impl FnOnce(Option<u32>),
) -> Result<()> {
    let attempt = if exclusive { file.try_lock() } else { file.try_lock_shared() };
    match attempt {
        Ok(()) => Ok(()),
        Err(TryLockError::WouldBlock) => {
            let holder = holder_pid(path);
            let who =
                holder.map_or_else(|| "another sprig run".to_owned(), |pid| format!("another sprig run (pid {pid})"));
            if contention == Contention::Fail {
                bail!("build-out/ is locked by {who}; not waiting (--no-wait)");
            }
            on_wait(holder);
            let locked = if exclusive { file.lock() } else { file.lock_shared() };
            locked.with_context(|| format!("{}: cannot take the build lock", path.display()))
        }
        Err(TryLockError::Error(error)) => {
            Err(error).with_context(|| format!("{}: cannot take the build lock", path.display()))
        }
    }
}

/// The pid the current holder wrote, if it is readable.
pub fn holder_pid(path: &Path) -> Option<u32> {
    let mut text = String::new();
    File::open(path).ok()?.read_to_string(&mut text).ok()?;
    text.trim().parse().ok()
}
