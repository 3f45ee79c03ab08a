//! Finding the manifests: a walk of `assets-src/` that lists every folder (folders whose name
//! starts with `.` and links to folders are not entered). Listing a folder of 10,000 masks costs
//! about as much as 2,800 stats, so a build remembers what its walk found, with the signature
//! each folder had just before it was listed, in `build-out/.sprig/manifest-walk`.
//!
//! A folder's signature (its modification and change times) moves whenever an entry is created,
//! removed or renamed in it, so while every listed folder keeps its signature the same walk finds
//! the same manifests: the next run stats those folders instead of listing them. What this proves
//! is the list of manifest files only; their bytes are read by every run as before. A folder
//! stamped so recently that a second change could keep its signature (racy, as for files) is not
//! remembered, nor is anything on a disk whose folders carry no such stamps (the memory disk).
//! The record is only a cache: a missing, damaged or outdated one means a walk.

use std::path::Path;
use std::time::SystemTime;

use anyhow::{Context, Result};

use super::disk::{Disk, FileKind, FileSig, cannot};
use super::paths::Project;

/// The name of a manifest file; every folder of `assets-src/` may have one.
pub const MANIFEST_FILE_NAME: &str = "sprig.toml";

const FILE_NAME: &str = "manifest-walk";
const MAGIC: &[u8] = b"sprig-manifest-walk\n";
const VERSION: u32 = 1;
const CHECK_LEN: usize = 16;

/// How [`manifests`] knew the list.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Found {
    /// Every folder was listed.
    Walked,
    /// The last walk's record held: every folder it listed has the signature it had then.
    Remembered,
}

/// Every manifest under `assets-src/` (paths relative to it, sorted). `remember`: this run holds
/// the exclusive lock and may record its walk.
pub fn manifests(project: &Project, remember: bool) -> Result<(Vec<String>, Found)> {
    let disk = project.disk();
    let record = project.state_dir().join(FILE_NAME);
    if disk.stamps_folders()
        && let Some(found) = disk.read(&record).ok().and_then(|bytes| recalled(project, &bytes))
    {
        return Ok((found, Found::Remembered));
    }
    // Taken before any folder is stamped: a stamp within the racy margin of it proves nothing.
    let seen = SystemTime::now();
    let (mut found, mut folders) = (Vec::new(), Vec::new());
    walk(disk, &project.source_dir(), "", &mut found, &mut folders)?;
    found.sort();
    let provable = folders.iter().all(|(_, sig)| sig.is_some_and(|sig| !sig.is_racy(seen)));
    if remember && disk.stamps_folders() && provable {
        // Only a cache: without it the next run walks again.
        let _ = disk.write_atomic(&record, &encode(&found, &folders));
    }
    Ok((found, Found::Walked))
}

/// Lists `folder` (at `relative` inside `assets-src/`) and the folders under it, collecting the
/// manifests and each folder's signature from just before it was listed (`None`: no stat).
fn walk(
    disk: &dyn Disk,
    folder: &Path,
    relative: &str,
    found: &mut Vec<String>,
    folders: &mut Vec<(String, Option<FileSig>)>,
) -> Result<()> {
    let stamp = disk.stat(folder).ok().filter(|stat| stat.kind == FileKind::Folder).map(|stat| stat.sig);
    folders.push((relative.to_owned(), stamp));
    let entries = disk.list(folder).with_context(cannot("list", folder)).map_err(crate::error::as_input_error)?;
    for entry in entries {
        let Some(name) = entry.name.to_str() else { continue };
        if name.starts_with('.') {
            continue;
        }
        let child = if relative.is_empty() { name.to_owned() } else { format!("{relative}/{name}") };
        match entry.kind {
            FileKind::Folder => walk(disk, &folder.join(name), &child, found, folders)?,
            FileKind::File | FileKind::Link if name == MANIFEST_FILE_NAME => found.push(child),
            _ => {}
        }
    }
    Ok(())
}

/// The manifests of the record `bytes`, if every folder it lists has its recorded signature.
fn recalled(project: &Project, bytes: &[u8]) -> Option<Vec<String>> {
    let (manifests, folders) = decode(bytes)?;
    let root = project.source_dir();
    let unchanged = folders.iter().all(|(relative, sig)| {
        let folder = if relative.is_empty() { root.clone() } else { root.join(relative) };
        project.disk().stat(&folder).is_ok_and(|stat| stat.kind == FileKind::Folder && stat.sig == *sig)
    });
    unchanged.then_some(manifests)
}

fn put_text(bytes: &mut Vec<u8>, text: &str) {
    bytes.extend_from_slice(&(text.len() as u32).to_le_bytes());
    bytes.extend_from_slice(text.as_bytes());
}

fn encode(manifests: &[String], folders: &[(String, Option<FileSig>)]) -> Vec<u8> {
    let mut bytes = MAGIC.to_vec();
    bytes.extend_from_slice(&VERSION.to_le_bytes());
    bytes.extend_from_slice(&(folders.len() as u32).to_le_bytes());
    for (relative, sig) in folders {
        put_text(&mut bytes, relative);
        let sig = sig.unwrap_or(FileSig { size: 0, mtime_ns: 0, ctime_ns: 0, inode: 0 });
        for field in [sig.size, sig.mtime_ns as u64, sig.ctime_ns as u64, sig.inode] {
            bytes.extend_from_slice(&field.to_le_bytes());
        }
    }
    bytes.extend_from_slice(&(manifests.len() as u32).to_le_bytes());
    for manifest in manifests {
        put_text(&mut bytes, manifest);
    }
    let check = blake3::hash(&bytes);
    bytes.extend_from_slice(&check.as_bytes()[..CHECK_LEN]);
    bytes
}

type Record = (Vec<String>, Vec<(String, FileSig)>);

/// The record's manifests and folders; `None` when it is damaged or of another version.
fn decode(bytes: &[u8]) -> Option<Record> {
    let body = bytes.get(..bytes.len().checked_sub(CHECK_LEN)?)?;
    if blake3::hash(body).as_bytes()[..CHECK_LEN] != bytes[body.len()..] {
        return None;
    }
    let mut reader = Reader { bytes: body.strip_prefix(MAGIC)? };
    if reader.u32()? != VERSION {
        return None;
    }
    let mut folders = Vec::new();
    for _ in 0..reader.u32()? {
        let relative = reader.text()?;
        let sig = FileSig {
            size: reader.u64()?,
            mtime_ns: reader.u64()? as i64,
            ctime_ns: reader.u64()? as i64,
            inode: reader.u64()?,
        };
        folders.push((relative, sig));
    }
    let mut manifests = Vec::new();
    for _ in 0..reader.u32()? {
        manifests.push(reader.text()?);
    }
    reader.bytes.is_empty().then_some((manifests, folders))
}

struct Reader<'a> {
    bytes: &'a [u8],
}

impl Reader<'_> {
    fn take(&mut self, len: usize) -> Option<&[u8]> {
        let (taken, rest) = self.bytes.split_at_checked(len)?;
        self.bytes = rest;
        Some(taken)
    }

    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }

    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }

    fn text(&mut self) -> Option<String> {
        let len = self.u32()? as usize;
        String::from_utf8(self.take(len)?.to_vec()).ok()
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;
    use std::time::Duration;

    use super::*;

    /// Waits out the racy margin, so the folders just changed can be remembered.
    fn settle() {
        std::thread::sleep(Duration::from_millis(150));
    }

    fn write(root: &Path, relative: &str) {
        let path = root.join("assets-src").join(relative);
        std::fs::create_dir_all(path.parent().expect("parent")).expect("folder");
        std::fs::write(path, b"").expect("write");
    }

    /// The manifests a plain walk finds, as brute force.
    fn walked(project: &Project) -> Vec<String> {
        let (mut found, mut folders) = (Vec::new(), Vec::new());
        walk(project.disk(), &project.source_dir(), "", &mut found, &mut folders).expect("walk");
        found.sort();
        found
    }

    #[test]
    fn a_remembered_walk_is_used_until_a_folder_changes_and_always_finds_what_a_walk_finds() {
        let dir = tempfile::tempdir().expect("tempdir");
        let root: PathBuf = dir.path().to_path_buf();
        for relative in ["sprig.toml", "a/sprig.toml", "a/mask.tga", "b/c/mask.tga", ".hidden/sprig.toml"] {
            write(&root, relative);
        }
        std::fs::create_dir_all(root.join("build-out/.sprig")).expect("state folder");
        let project = Project::open(&root).expect("project");
        let record = project.state_dir().join(FILE_NAME);
        let expect = |found: (Vec<String>, Found), how: Found| {
            assert_eq!(found, (walked(&project), how));
        };
        settle();
        // Without the right to remember, a walk leaves no record.
        expect(manifests(&project, false).expect("find"), Found::Walked);
        assert!(!record.exists());
        expect(manifests(&project, true).expect("find"), Found::Walked);
        assert_eq!(walked(&project), ["a/sprig.toml", "sprig.toml"]);
        expect(manifests(&project, false).expect("find"), Found::Remembered);

        // Each change of entries, in the root, a folder or a folder below one, is seen; an edit
        // inside a file is not a change of entries.
        let changes: [(&str, &dyn Fn()); 6] = [
            ("a manifest added two folders down", &|| write(&root, "b/c/sprig.toml")),
            ("a folder renamed", &|| {
                std::fs::rename(root.join("assets-src/a"), root.join("assets-src/d")).expect("mv")
            }),
            ("a manifest removed", &|| std::fs::remove_file(root.join("assets-src/sprig.toml")).expect("rm")),
            ("a hidden folder revealed", &|| {
                std::fs::rename(root.join("assets-src/.hidden"), root.join("assets-src/shown")).expect("mv")
            }),
            ("a manifest replaced through a rename", &|| {
                write(&root, "b/c/new.toml");
                std::fs::rename(root.join("assets-src/b/c/new.toml"), root.join("assets-src/b/c/sprig.toml"))
                    .expect("mv")
            }),
            ("a new empty folder", &|| std::fs::create_dir(root.join("assets-src/b/e")).expect("mkdir")),
        ];
        for (what, change) in changes {
            change();
            expect(manifests(&project, true).expect(what), Found::Walked);
            settle();
            expect(manifests(&project, true).expect(what), Found::Walked);
            expect(manifests(&project, true).expect(what), Found::Remembered);
        }
        assert_eq!(walked(&project), ["b/c/sprig.toml", "d/sprig.toml", "shown/sprig.toml"]);
        std::fs::write(root.join("assets-src/d/sprig.toml"), b"[copy.x]\n").expect("edit");
        expect(manifests(&project, true).expect("edit"), Found::Remembered);

        // A damaged record is not used.
        let mut bytes = std::fs::read(&record).expect("record");
        let middle = bytes.len() / 2;
        bytes[middle] ^= 1;
        std::fs::write(&record, &bytes).expect("damage");
        expect(manifests(&project, false).expect("damaged"), Found::Walked);
    }

    #[test]
    fn the_record_reads_back_and_refuses_a_cut_or_another_version() {
        let sig = FileSig { size: 4096, mtime_ns: 7, ctime_ns: -9, inode: 12 };
        let bytes = encode(&["a/sprig.toml".into()], &[(String::new(), Some(sig)), ("a".into(), Some(sig))]);
        let (manifests, folders) = decode(&bytes).expect("decode");
        assert_eq!(manifests, ["a/sprig.toml"]);
        assert_eq!(folders, [(String::new(), sig), ("a".to_owned(), sig)]);
        assert!(decode(&bytes[..bytes.len() - 1]).is_none());
        let mut other = bytes[..bytes.len() - CHECK_LEN].to_vec();
        other[MAGIC.len()] ^= 1;
        let check = blake3::hash(&other);
        other.extend_from_slice(&check.as_bytes()[..CHECK_LEN]);
        assert!(decode(&other).is_none());
    }
}
