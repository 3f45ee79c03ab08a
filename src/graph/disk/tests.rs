//! The two disks answer alike: the same script of writes, reads, listings and removals runs on
//! the real one (in a temporary folder) and on the one in memory.

use std::io::ErrorKind;
use std::path::Path;
use std::time::{Duration, SystemTime};

use super::memory::MemoryDisk;
use super::real::RealDisk;
use super::*;

fn behaves_like_a_disk(disk: &dyn Disk, root: &Path) {
    let folder = root.join("a/b");
    disk.create_dir_all(&folder).expect("create");
    let file = folder.join("f.txt");
    assert_eq!(disk.read(&file).expect_err("missing").kind(), ErrorKind::NotFound);
    assert!(!disk.exists(&file));

    disk.write_atomic(&file, b"one").expect("write");
    assert_eq!(disk.read(&file).expect("read"), b"one");
    let first = disk.stat(&file).expect("stat");
    assert_eq!((first.kind, first.sig.size), (FileKind::File, 3));
    assert_eq!(disk.lstat(&file).expect("lstat"), first);
    assert_eq!(disk.stat(&folder).expect("stat").kind, FileKind::Folder);
    let mut pieces = Vec::new();
    disk.read_chunks(&file, &mut |bytes| pieces.extend_from_slice(bytes)).expect("chunks");
    assert_eq!(pieces, b"one");

    // A replaced file is another file: its signature changes even at the same size.
    disk.write_atomic(&file, b"two").expect("rewrite");
    assert_ne!(disk.stat(&file).expect("stat").sig, first.sig);

    let other = root.join("a/c/g.txt");
    let journal = root.join("journal");
    disk.write_together(&[(file.clone(), b"three".as_slice()), (other.clone(), b"four".as_slice())], &journal)
        .expect("both");
    // All or nothing: the second destination is a folder, so the first keeps its old bytes.
    let blocked = root.join("a/c/blocked");
    disk.create_dir_all(&blocked.join("inside")).expect("folder");
    assert!(
        disk.write_together(&[(file.clone(), b"five".as_slice()), (blocked.clone(), b"six".as_slice())], &journal)
            .is_err()
    );
    assert_eq!(disk.read_to_string(&file).expect("read"), "three");
    assert_eq!(disk.recover_commits(&journal).expect("nothing to recover"), 0);
    disk.remove_dir(&blocked.join("inside")).expect("remove");
    disk.remove_dir(&blocked).expect("remove");
    if disk.exists(&journal) {
        disk.remove_dir(&journal).expect("the journal folder is empty");
    }
    assert_eq!(disk.read_to_string(&file).expect("read"), "three");
    assert_eq!(disk.read_to_string(&other).expect("read"), "four");

    let mut entries = disk.list(&root.join("a")).expect("list");
    entries.sort_by(|x, y| x.name.cmp(&y.name));
    let listed: Vec<(&str, FileKind)> =
        entries.iter().map(|entry| (entry.name.to_str().expect("utf-8"), entry.kind)).collect();
    assert_eq!(listed, [("b", FileKind::Folder), ("c", FileKind::Folder)]);

    let canonical_root = disk.canonicalize(root).expect("root");
    assert_eq!(disk.canonicalize(&root.join("a/c/../b/./f.txt")).expect("canonical"), canonical_root.join("a/b/f.txt"));
    assert!(disk.canonicalize(&root.join("a/nothing")).is_err());

    assert!(disk.remove_dir(&root.join("a/c")).is_err(), "a folder with a file in it stays");
    disk.remove_file(&other).expect("remove");
    disk.remove_dir(&root.join("a/c")).expect("remove the empty folder");
    assert!(!disk.exists(&root.join("a/c")));
    assert_eq!(disk.remove_file(&other).expect_err("gone").kind(), ErrorKind::NotFound);

    // Stats from a folder equal stats by path, missing files included.
    let names = ["f.txt", "missing"];
    let from_folder = disk.lstat_in(&folder, &names);
    for (name, found) in names.iter().zip(&from_folder) {
        match (found, disk.lstat(&folder.join(name))) {
            (Ok(found), Ok(expected)) => assert_eq!(*found, expected, "{name}"),
            (Err(found), Err(expected)) => assert_eq!(found.kind(), expected.kind(), "{name}"),
            (found, expected) => panic!("{name}: {found:?} from the folder, {expected:?} by path"),
        }
    }
    assert_eq!(from_folder[0].as_ref().expect("f.txt").sig, disk.lstat(&file).expect("lstat").sig);
    assert!(disk.lstat_in(&root.join("nowhere"), &["f.txt"])[0].is_err());

    // Writing in place keeps the file (and its inode); writing past its end is refused.
    let before = disk.lstat(&file).expect("lstat").sig;
    disk.write_at(&file, 1, b"HR").expect("write at");
    assert_eq!(disk.read_to_string(&file).expect("read"), "tHRee");
    let after = disk.lstat(&file).expect("lstat").sig;
    assert_eq!((after.inode, after.size), (before.inode, before.size));
    assert!(disk.write_at(&file, 4, b"xy").is_err());
    assert_eq!(disk.read_at(&file, 1, 3).expect("read at"), b"HRe");

    // Locks: a shared lock needs the file; the exclusive one creates it and writes the pid.
    let lock = root.join("lock");
    assert!(disk.lock_shared(&lock, &mut |_| panic!("nobody holds it")).expect("shared").is_none());
    let held = disk.lock_exclusive(&lock, &mut |_| panic!("nobody holds it")).expect("exclusive");
    assert_eq!(disk.read_to_string(&lock).expect("pid"), format!("{}\n", std::process::id()));
    drop(held);
    assert!(disk.lock_shared(&lock, &mut |_| panic!("nobody holds it")).expect("shared").is_some());
}

#[test]
fn the_real_disk_behaves_like_a_disk() {
    let folder = tempfile::tempdir().expect("temp dir");
    behaves_like_a_disk(&RealDisk, folder.path());
}

/// Files filled through a writer: placed together with the bytes written; when one fill fails,
/// none is placed, old files keep their bytes and nothing else is left in the folder (on the real
/// disk the new files had no name while filled, the replaced one was filled in memory).
fn fills_files_together(disk: &dyn Disk, root: &Path) {
    let folder = root.join("filled");
    let journal = root.join("journal");
    let old = folder.join("old.bin");
    disk.write_atomic(&old, b"before").expect("write");
    let new = folder.join("new.bin");
    let big: Vec<u8> = (0..300_000u32).map(|index| (index * 7 % 251) as u8).collect();
    let contents = [b"after".to_vec(), big];
    let paths = [old.clone(), new.clone()];
    let failing = |index: usize, out: &mut dyn std::io::Write| -> anyhow::Result<()> {
        // Half of each file is written, then the second one fails.
        let bytes = &contents[index];
        out.write_all(&bytes[..bytes.len() / 2])?;
        anyhow::ensure!(index == 0, "the blob did not match");
        out.write_all(&bytes[bytes.len() / 2..])?;
        Ok(())
    };
    let error = disk.write_together_from(&paths, &failing, &journal).expect_err("the second fails");
    assert!(format!("{error:#}").contains("the blob did not match"), "{error:#}");
    assert_eq!(disk.read(&old).expect("read"), b"before");
    assert!(!disk.exists(&new));
    let listed: Vec<_> = disk.list(&folder).expect("list").into_iter().map(|entry| entry.name).collect();
    assert_eq!(listed, ["old.bin"], "nothing half written is left");

    // While a file is filled, nothing in the folder holds its bytes under any name (the other
    // file, once filled, may already be staged under a temporary one).
    let named_while_filling = std::sync::Mutex::new(Vec::new());
    let whole = |index: usize, out: &mut dyn std::io::Write| -> anyhow::Result<()> {
        for piece in contents[index].chunks(4096) {
            out.write_all(piece)?;
        }
        let own = paths[index].file_name().expect("name").to_string_lossy().into_owned();
        for entry in disk.list(&folder)? {
            let name = entry.name.to_string_lossy().into_owned();
            if name.starts_with(&format!(".{own}.")) || (name == own && index == 1) {
                named_while_filling.lock().expect("lock").push(name);
            }
        }
        Ok(())
    };
    let sigs = disk.write_together_from(&paths, &whole, &journal).expect("both");
    assert_eq!(named_while_filling.into_inner().expect("lock"), Vec::<String>::new());
    for ((path, bytes), sig) in paths.iter().zip(&contents).zip(&sigs) {
        assert_eq!(disk.read(path).expect("read"), *bytes);
        assert_eq!(*sig, disk.lstat(path).expect("lstat").sig);
    }
    let mut listed: Vec<_> = disk.list(&folder).expect("list").into_iter().map(|entry| entry.name).collect();
    listed.sort();
    assert_eq!(listed, ["new.bin", "old.bin"]);
}

#[test]
fn the_real_disk_fills_files_together() {
    let folder = tempfile::tempdir().expect("tempdir");
    fills_files_together(&RealDisk, folder.path());
}

#[test]
fn the_memory_disk_fills_files_together() {
    fills_files_together(&MemoryDisk::new(), Path::new("/project"));
}

#[test]
fn the_memory_disk_behaves_like_a_disk() {
    behaves_like_a_disk(&MemoryDisk::new(), Path::new("/project"));
}

#[test]
fn the_real_disk_asks_before_waiting_for_a_lock() {
    let folder = tempfile::tempdir().expect("temp dir");
    let lock = folder.path().join("lock");
    let _held = RealDisk.lock_exclusive(&lock, &mut |_| panic!("nobody holds it")).expect("exclusive");
    let mut asked = None;
    let refused = RealDisk.lock_shared(&lock, &mut |pid| {
        asked = Some(pid);
        anyhow::bail!("not waiting")
    });
    assert_eq!(refused.expect_err("refused").to_string(), "not waiting");
    assert_eq!(asked, Some(Some(std::process::id())));
}

#[test]
fn a_signature_is_racy_only_within_the_margin() {
    let at = |seconds: f64| SystemTime::UNIX_EPOCH + Duration::from_secs_f64(seconds);
    // Whole-second timestamps: a coarse file system, three seconds of margin.
    let coarse = FileSig { size: 1, mtime_ns: 10_000_000_000, ctime_ns: 10_000_000_000, inode: 1 };
    assert!(coarse.is_racy(at(10.0)));
    assert!(coarse.is_racy(at(12.9)));
    assert!(!coarse.is_racy(at(13.1)));
    // Nanosecond timestamps: a tick of the coarse clock is at most 10 ms; 100 ms of margin.
    let fine = FileSig { size: 1, mtime_ns: 10_000_000_123, ctime_ns: 10_000_000_123, inode: 1 };
    assert!(fine.is_racy(at(10.05)));
    assert!(!fine.is_racy(at(10.2)));
    // A clock behind the file (a file from the future) is racy, never trusted.
    assert!(coarse.is_racy(at(5.0)));
    assert!(fine.is_racy(at(5.0)));
}

#[test]
fn memory_signatures_are_never_racy_and_edits_keep_the_inode() {
    let disk = MemoryDisk::new();
    let path = Path::new("/f");
    disk.write(path, b"a");
    let first = disk.stat(path).expect("stat").sig;
    assert!(!first.is_racy(SystemTime::now()));
    disk.write(path, b"b");
    let edited = disk.stat(path).expect("stat").sig;
    assert_ne!(edited, first);
    assert_eq!(edited.inode, first.inode);
}
