//! All-or-nothing replacement of several files on the real disk (a node's outputs), and the
//! recovery of a commit a killed run left half done.
//!
//! POSIX renames one file atomically, never several, so a commit of more than one file keeps the
//! old ones aside until every new one is in place:
//!
//! 1. every file is staged beside its destination (under a temporary name when it replaces one);
//! 2. a journal naming each destination and its backup is written whole into the journal folder;
//! 3. for each file in turn, the old file is hard-linked to its backup (a temporary name beside
//!    it, so the destination never goes missing) and the staged file renamed over it;
//! 4. the journal is removed: the commit point;
//! 5. the backups are removed.
//!
//! A commit where no destination had an old file has nothing to restore, so it writes no journal:
//! its files are linked into place in turn (see [`crate::fsio::PendingFile`]), and a failure
//! midway removes those already placed. A kill midway leaves some of them with no record vouching
//! for them, which the next build replaces.
//!
//! A failure in step 3 renames every backup back and removes new files that had no old one, so
//! the old set stands. A kill before step 4 leaves the journal, and the next build (see
//! [`recover`]) rolls back the same way; a kill after it leaves the new set and backups with
//! temporary names, which that build's sweep removes. A journal that does not parse was torn
//! while being written, before any old file was touched, and is removed. Rolling back is
//! idempotent, so a kill during recovery is recovered by the next one.

use std::fs::Metadata;
use std::io;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow};
use serde::{Deserialize, Serialize};

use super::fault;
use crate::fsio::PendingFile;

/// Bumped when the journal's layout changes; a journal of another version is not trusted.
const VERSION: u32 = 1;
const JOURNAL_PREFIX: &str = "commit-";
const JOURNAL_SUFFIX: &str = ".json";

#[derive(Deserialize)]
struct Journal {
    version: u32,
    entries: Vec<Entry>,
}

/// One destination of a commit.
#[derive(Serialize, Deserialize)]
struct Entry {
    destination: PathBuf,
    /// Where the old file is kept while the commit runs; `None` when there was no old file (then
    /// rolling back removes the new one).
    backup: Option<PathBuf>,
}

/// Replaces every file of `files` or none of them (see the module's comment), and returns the
/// metadata each has in place, in order (read from the open files: no path is looked up again).
pub(super) fn write_together(files: &[(PathBuf, &[u8])], journal_folder: &Path) -> Result<Vec<Metadata>> {
    let mut staged = Vec::with_capacity(files.len());
    let mut has_old = Vec::with_capacity(files.len());
    for (path, bytes) in files {
        // An old file is replaced from a temporary name (renaming over it; a backup is named
        // after it); a new one is linked into place.
        let old = std::fs::symlink_metadata(path).is_ok();
        staged.push(PendingFile::write(path, bytes, old)?);
        has_old.push(old);
        fault::step(format_args!("staged {}", path.display()));
    }
    commit_staged(staged, &has_old, journal_folder)
}

/// [`write_together`] of files whose bytes `fill` writes, each on a thread of its own (the first
/// on this one). A new file is filled while it has no name; one that replaces an old file, or
/// where the file system gives no unnamed files, is filled in memory and then staged as
/// [`write_together`] stages it. So bytes `fill` did not finish never have a name, and when it
/// fails on any file none is placed: the first failure, in order, is returned.
pub(super) fn write_together_from(
    paths: &[PathBuf],
    fill: &super::Fill<'_>,
    journal_folder: &Path,
) -> Result<Vec<Metadata>> {
    let has_old: Vec<bool> = paths.iter().map(|path| std::fs::symlink_metadata(path).is_ok()).collect();
    let stage = |index: usize| -> Result<PendingFile> {
        let path = &paths[index];
        if !has_old[index]
            && let Some(mut pending) = PendingFile::unnamed(path)?
        {
            fill(index, pending.file())?;
            return Ok(pending);
        }
        let mut bytes = Vec::new();
        fill(index, &mut bytes)?;
        PendingFile::write(path, &bytes, has_old[index])
    };
    let stage = &stage;
    let staged: Vec<Result<PendingFile>> = std::thread::scope(|scope| {
        let others: Vec<_> = (1..paths.len()).map(|index| scope.spawn(move || stage(index))).collect();
        let mut staged = Vec::with_capacity(paths.len());
        if !paths.is_empty() {
            staged.push(stage(0));
        }
        staged.extend(
            others.into_iter().map(|other| other.join().unwrap_or_else(|_| Err(anyhow!("a writing thread panicked")))),
        );
        staged
    });
    // A failure drops every staged file, which deletes it.
    let staged = staged.into_iter().collect::<Result<Vec<_>>>()?;
    for path in paths {
        fault::step(format_args!("staged {}", path.display()));
    }
    commit_staged(staged, &has_old, journal_folder)
}

/// Places staged files (`has_old`: whether each replaces one) all or none, as the module's comment
/// says.
fn commit_staged(staged: Vec<PendingFile>, has_old: &[bool], journal_folder: &Path) -> Result<Vec<Metadata>> {
    if staged.len() <= 1 || !has_old.contains(&true) {
        // One rename is atomic by itself. Files that had no old version need no journal: a
        // node's outputs are trusted only once its record is saved, after the last is in place,
        // so a kill midway leaves new files that nothing vouches for and the next build replaces.
        let count = staged.len();
        let mut placed = Vec::with_capacity(count);
        for pending in staged {
            let destination = pending.destination().to_path_buf();
            match place(pending) {
                Ok(file) => placed.push((destination, file)),
                Err(error) if count > 1 => {
                    // The staged files not yet placed are deleted as they drop.
                    for (destination, _) in &placed {
                        let _ = std::fs::remove_file(destination);
                    }
                    return Err(error.context("the node's other outputs were left as they were"));
                }
                Err(error) => return Err(error),
            }
        }
        return metadata_of(&placed);
    }
    let entries: Vec<Entry> = staged
        .iter()
        .zip(has_old)
        .map(|(pending, &old)| Entry {
            destination: pending.destination().to_path_buf(),
            backup: pending.temporary_path().filter(|_| old).map(backup_name),
        })
        .collect();
    let journal = write_journal(journal_folder, &entries)?;
    let mut placed = Vec::with_capacity(staged.len());
    for (index, pending) in staged.into_iter().enumerate() {
        let destination = pending.destination().to_path_buf();
        let replaced = set_aside(&entries[index]).and_then(|()| place(pending));
        match replaced {
            Ok(file) => placed.push((destination, file)),
            Err(error) => {
                // The staged files not yet placed are deleted as they drop.
                return Err(match roll_back(&entries[..=index]) {
                    Ok(()) => {
                        remove_journal(&journal);
                        error.context("the node's other outputs were left as they were")
                    }
                    Err(restore) => error.context(format!(
                        "restoring the node's previous outputs failed too ({restore:#}); the next build \
                         restores them from {}",
                        journal.display()
                    )),
                });
            }
        }
    }
    std::fs::remove_file(&journal)
        .with_context(|| format!("{}: cannot remove the commit journal", journal.display()))?;
    fault::step(format_args!("committed {}", journal.display()));
    for entry in &entries {
        // Best effort: a backup left behind has a temporary name, which a later sweep removes.
        if let Some(backup) = &entry.backup {
            let _ = std::fs::remove_file(backup);
        }
    }
    metadata_of(&placed)
}

/// The metadata of each placed file, from its open handle.
fn metadata_of(placed: &[(PathBuf, std::fs::File)]) -> Result<Vec<Metadata>> {
    placed
        .iter()
        .map(|(destination, file)| {
            file.metadata().with_context(|| format!("{}: cannot read back", destination.display()))
        })
        .collect()
}

/// Rolls back every commit whose journal is in `journal_folder` (a run that died in the middle
/// of one): the old files are put back, new files that had none are removed. Returns how many
/// destinations were rolled back.
pub(super) fn recover(journal_folder: &Path) -> Result<usize> {
    let listing = match std::fs::read_dir(journal_folder) {
        Ok(listing) => listing,
        Err(error) if error.kind() == io::ErrorKind::NotFound => return Ok(0),
        Err(error) => return Err(error).with_context(|| format!("{}: cannot list", journal_folder.display())),
    };
    let mut rolled_back = 0;
    for entry in listing {
        let path = entry.with_context(|| format!("{}: cannot list", journal_folder.display()))?.path();
        let name = path.file_name().map(|name| name.to_string_lossy().into_owned()).unwrap_or_default();
        if !name.starts_with(JOURNAL_PREFIX) {
            continue;
        }
        let bytes = std::fs::read(&path).with_context(|| format!("{}: cannot read", path.display()))?;
        match serde_json::from_slice::<Journal>(&bytes) {
            Ok(journal) if journal.version == VERSION => {
                roll_back(&journal.entries).with_context(|| {
                    format!("{}: cannot restore the outputs of an interrupted commit", path.display())
                })?;
                rolled_back += journal.entries.len();
            }
            // Torn while being written (nothing was touched yet), or not ours to trust.
            _ => {}
        }
        std::fs::remove_file(&path).with_context(|| format!("{}: cannot remove", path.display()))?;
    }
    Ok(rolled_back)
}

/// The journal, written whole under a fresh name before any old file is touched.
fn write_journal(folder: &Path, entries: &[Entry]) -> Result<PathBuf> {
    use std::io::Write;
    let bytes = serde_json::to_vec(&JournalRef { version: VERSION, entries })?;
    std::fs::create_dir_all(folder).with_context(|| format!("{}: cannot create the folder", folder.display()))?;
    let mut file = tempfile::Builder::new()
        .prefix(JOURNAL_PREFIX)
        .suffix(JOURNAL_SUFFIX)
        .tempfile_in(folder)
        .with_context(|| format!("{}: cannot create a commit journal", folder.display()))?;
    file.write_all(&bytes).with_context(|| format!("{}: cannot write", file.path().display()))?;
    let (_, path) = file.keep().map_err(|error| anyhow!("cannot keep the commit journal: {error}"))?;
    fault::step(format_args!("journal saved {}", path.display()));
    Ok(path)
}

/// [`Journal`], borrowed for writing.
#[derive(Serialize)]
struct JournalRef<'a> {
    version: u32,
    entries: &'a [Entry],
}

fn remove_journal(journal: &Path) {
    // If this fails the next build rolls back again, which changes nothing: every backup is gone.
    let _ = std::fs::remove_file(journal);
}

/// Keeps the old file under its backup name (a second link to it, so the destination stays).
fn set_aside(entry: &Entry) -> Result<()> {
    let Some(backup) = &entry.backup else { return Ok(()) };
    std::fs::hard_link(&entry.destination, backup)
        .with_context(|| format!("{}: cannot set the previous file aside", entry.destination.display()))?;
    fault::step(format_args!("set aside {}", entry.destination.display()));
    Ok(())
}

fn place(pending: PendingFile) -> Result<std::fs::File> {
    let destination = pending.destination().to_path_buf();
    let file = pending.place()?;
    fault::step(format_args!("renamed {}", destination.display()));
    Ok(file)
}

/// Puts back every old file that was set aside and removes new files that had none; a
/// destination whose old file was never set aside was never replaced.
fn roll_back(entries: &[Entry]) -> Result<()> {
    let mut failures = Vec::new();
    for entry in entries.iter().rev() {
        let restored = match &entry.backup {
            Some(backup) if std::fs::symlink_metadata(backup).is_ok() => std::fs::rename(backup, &entry.destination),
            Some(_) => Ok(()),
            None => match std::fs::remove_file(&entry.destination) {
                Err(error) if error.kind() == io::ErrorKind::NotFound => Ok(()),
                other => other,
            },
        };
        if let Err(error) = restored {
            failures.push(format!("{}: {error}", entry.destination.display()));
        }
    }
    if failures.is_empty() { Ok(()) } else { Err(anyhow!("{}", failures.join("; "))) }
}

/// `.NAME.RANDOM.old.tmp~` beside `.NAME.RANDOM.tmp~`: unique as the staged name is, and a
/// temporary file for the sweep and `sprig clean`.
fn backup_name(temporary: &Path) -> PathBuf {
    let name = temporary.file_name().map(|name| name.to_string_lossy().into_owned()).unwrap_or_default();
    let stem = name.strip_suffix(".tmp~").unwrap_or(&name);
    temporary.with_file_name(format!("{stem}.old.tmp~"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The second destination is a folder with a file in it, so its old "file" cannot be set
    /// aside: the first output, already replaced, is put back.
    #[test]
    fn a_failure_midway_restores_every_old_file() {
        let folder = tempfile::tempdir().expect("temp dir");
        let (first, second, third) =
            (folder.path().join("a.tga"), folder.path().join("b.dds"), folder.path().join("c.pfm"));
        std::fs::write(&first, b"old a").expect("write");
        std::fs::create_dir_all(second.join("inside")).expect("folder");
        let journal = folder.path().join("journal");
        let error = write_together(
            &[(first.clone(), b"new a"), (second.clone(), b"new b"), (third.clone(), b"new c")],
            &journal,
        )
        .expect_err("the second cannot be replaced");
        let message = format!("{error:#}");
        assert!(message.contains("b.dds: cannot set the previous file aside"), "{message}");
        assert_eq!(std::fs::read(&first).expect("read"), b"old a");
        assert!(second.join("inside").is_dir());
        assert!(!third.exists(), "a file that had no old version is not left behind");
        let mut names: Vec<String> = std::fs::read_dir(folder.path())
            .expect("list")
            .map(|entry| entry.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, ["a.tga", "b.dds", "journal"], "no temporary file or backup is left");
        assert_eq!(std::fs::read_dir(&journal).expect("list").count(), 0, "the journal is removed");
    }

    #[test]
    fn a_commit_replaces_every_file_and_leaves_nothing_else() {
        let folder = tempfile::tempdir().expect("temp dir");
        let (first, second) = (folder.path().join("a"), folder.path().join("b"));
        std::fs::write(&first, b"old a").expect("write");
        let journal = folder.path().join("journal");
        write_together(&[(first.clone(), b"new a"), (second.clone(), b"new b")], &journal).expect("commit");
        assert_eq!(std::fs::read(&first).expect("read"), b"new a");
        assert_eq!(std::fs::read(&second).expect("read"), b"new b");
        assert_eq!(std::fs::read_dir(folder.path()).expect("list").count(), 3);
        assert_eq!(std::fs::read_dir(&journal).expect("list").count(), 0);
    }

    /// New files (no old versions): no journal is written, each metadata is the placed file's,
    /// and a failure placing the second removes the first.
    #[cfg(unix)]
    #[test]
    fn a_commit_of_new_files_needs_no_journal_and_fails_whole() {
        use std::os::unix::fs::MetadataExt;
        let folder = tempfile::tempdir().expect("temp dir");
        let (first, second) = (folder.path().join("out/a"), folder.path().join("out/b"));
        let journal = folder.path().join("journal");
        let placed =
            write_together(&[(first.clone(), b"new a"), (second.clone(), b"new b")], &journal).expect("commit");
        let identity = |metadata: &Metadata| (metadata.ino(), metadata.len(), metadata.ctime(), metadata.ctime_nsec());
        let fresh = [&first, &second].map(|path| identity(&std::fs::symlink_metadata(path).expect("lstat")));
        assert_eq!(placed.iter().map(identity).collect::<Vec<_>>(), fresh);
        assert_eq!(std::fs::read(&second).expect("read"), b"new b");
        assert!(!journal.exists(), "no journal for files that had no old version");

        let (third, too_long) = (folder.path().join("more/c"), folder.path().join("more").join("x".repeat(300)));
        let error = write_together(&[(third.clone(), b"c"), (too_long, b"d")], &journal).expect_err("name too long");
        assert!(format!("{error:#}").contains("the node's other outputs were left as they were"), "{error:#}");
        assert_eq!(std::fs::read_dir(folder.path().join("more")).expect("list").count(), 0, "the first is removed");
        assert!(!journal.exists());
    }

    /// What a kill after the first rename leaves (the journal, one backup, one new file in place,
    /// one that had no old version), rolled back by the next run.
    #[test]
    fn recovery_after_a_kill_midway_restores_the_old_set() {
        let folder = tempfile::tempdir().expect("temp dir");
        let (first, second, third) = (folder.path().join("a"), folder.path().join("b"), folder.path().join("c"));
        let (backup_a, backup_b) = (folder.path().join(".a.x.old.tmp~"), folder.path().join(".b.y.old.tmp~"));
        std::fs::write(&backup_a, b"old a").expect("write");
        std::fs::write(&first, b"new a").expect("write");
        std::fs::write(&second, b"old b").expect("write");
        std::fs::write(&third, b"new c").expect("write");
        let journal = folder.path().join("journal");
        std::fs::create_dir_all(&journal).expect("folder");
        let entries = [
            Entry { destination: first.clone(), backup: Some(backup_a.clone()) },
            Entry { destination: second.clone(), backup: Some(backup_b) },
            Entry { destination: third.clone(), backup: None },
        ];
        let bytes = serde_json::to_vec(&JournalRef { version: VERSION, entries: &entries }).expect("json");
        std::fs::write(journal.join("commit-1.json"), bytes).expect("journal");
        // A journal torn while it was written: nothing was touched, it is only removed.
        std::fs::write(journal.join("commit-2.json"), b"{\"version\":1,\"entr").expect("torn");
        assert_eq!(recover(&journal).expect("recover"), 3);
        assert_eq!(std::fs::read(&first).expect("read"), b"old a");
        assert_eq!(std::fs::read(&second).expect("read"), b"old b");
        assert!(!third.exists() && !backup_a.exists());
        assert_eq!(std::fs::read_dir(&journal).expect("list").count(), 0);
        assert_eq!(recover(&journal).expect("again"), 0);
    }
}
