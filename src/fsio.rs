//! The one place stage outputs are written: every file goes to a temporary file in its destination
//! folder and is renamed into place, so a reader (or a later build) never sees a half-written file.

use std::fs;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

/// Temporary files are named `.NAME.RANDOM.tmp~`: hidden, and never a name sprig gives an output.
const TEMPORARY_SUFFIX: &str = ".tmp~";

/// Whether `name` is one of the temporary files [`StagedOutputs`] writes (a killed build may
/// leave some behind).
pub fn is_temporary(name: &str) -> bool {
    name.starts_with('.') && name.ends_with(TEMPORARY_SUFFIX)
}

/// A set of outputs written to temporary files first and renamed into place together by
/// [`StagedOutputs::commit`]. Dropping it without committing deletes the temporary files.
#[derive(Debug, Default)]
pub struct StagedOutputs {
    staged: Vec<(tempfile::TempPath, PathBuf)>,
}

impl StagedOutputs {
    pub fn new() -> Self {
        Self::default()
    }

    /// Writes `bytes` to a temporary file beside `destination`.
    pub fn stage(&mut self, destination: &Path, bytes: &[u8]) -> Result<()> {
        let mut file = named_file_in(folder_of(destination), destination)?;
        file.write_all(bytes).with_context(|| format!("{}: cannot write", destination.display()))?;
        self.staged.push((file.into_temp_path(), destination.to_path_buf()));
        Ok(())
    }

    /// Stages `later`'s files after these, in their order.
    pub fn append(&mut self, mut later: StagedOutputs) {
        self.staged.append(&mut later.staged);
    }

    /// Stages the file a [`PartWriter`] wrote, as [`Self::stage`] stages bytes.
    pub fn stage_written(&mut self, written: WrittenFile) {
        self.staged.push((written.temporary, written.destination));
    }

    /// Renames every staged file into place, in the order they were staged.
    pub fn commit(self) -> Result<Vec<PathBuf>> {
        let mut written = Vec::with_capacity(self.staged.len());
        self.commit_each(|destination| written.push(destination.to_path_buf()))?;
        Ok(written)
    }

    /// The staged files (each deleted when dropped unless persisted) with their destinations, in
    /// the order they were staged, for a caller that renames them itself.
    pub fn into_parts(self) -> Vec<(tempfile::TempPath, PathBuf)> {
        self.staged
    }

    /// [`Self::commit`], calling `renamed` after each file is in place.
    pub fn commit_each(self, mut renamed: impl FnMut(&Path)) -> Result<()> {
        for (temporary, destination) in self.staged {
            temporary
                .persist(&destination)
                .with_context(|| format!("{}: cannot move the finished file into place", destination.display()))?;
            renamed(&destination);
        }
        Ok(())
    }

    /// [`Self::commit`], except that a destination that is already a regular file is swapped
    /// with its replacement in one step (Linux `renameat2(RENAME_EXCHANGE)`) and the old file,
    /// now at the temporary name, is then deleted. A reader still sees the old file or the new
    /// one, never neither. Why: ext4 (`auto_da_alloc`) starts writing a file back when a plain
    /// rename replaces another, and deleting the replaced file waits for its writeback; a 16 MiB
    /// output replaced run after run cost 36 ms a rename against 1.7 ms
    /// (docs/perf/sdf-memory-wall.md, 2026-12-20). The new data then reaches the disk as a new
    /// file's does, with the kernel's ordinary writeback. Elsewhere, or when the swap is refused,
    /// a plain rename.
    pub fn commit_swapping(self) -> Result<Vec<PathBuf>> {
        let mut written = Vec::with_capacity(self.staged.len());
        for (temporary, destination) in self.staged {
            if !swap_into_place(&temporary, &destination) {
                temporary
                    .persist(&destination)
                    .with_context(|| format!("{}: cannot move the finished file into place", destination.display()))?;
            }
            // Else dropping `temporary` deletes the old file, which now has its name.
            written.push(destination);
        }
        Ok(written)
    }
}

/// Writes parts of one file at their offsets on a thread of its own, so that making the next
/// part overlaps writing the last: `sprig sdf` hands over its output in 256 KiB parts as they are
/// encoded, instead of one 16 MiB write after them, and needs no file-sized buffer. The file is a
/// temporary one beside its destination, created with the first part (so a run that fails before
/// it makes nothing, not even a missing folder) and staged with [`StagedOutputs::stage_written`];
/// dropped unfinished, it is deleted. Written buffers are kept for [`Self::buffer`] to hand out
/// again. The first failed write stops the thread; later parts are refused and [`Self::finish`]
/// gives the error.
#[derive(Debug)]
pub struct PartWriter {
    parts: Option<std::sync::mpsc::SyncSender<(u64, Vec<u8>)>>,
    spare: std::sync::Arc<std::sync::Mutex<Vec<Vec<u8>>>>,
    thread: Option<std::thread::JoinHandle<Result<Option<tempfile::NamedTempFile>>>>,
    destination: PathBuf,
}

/// A file [`PartWriter`] finished, to be staged.
#[derive(Debug)]
pub struct WrittenFile {
    temporary: tempfile::TempPath,
    destination: PathBuf,
}

/// Parts queued at most: [`PartWriter::put`] waits beyond it, so that a writer slower than its
/// producers costs waiting rather than fresh memory for the parts in flight.
const QUEUED_PARTS: usize = 4;
/// Written buffers kept for reuse: the queue, the part being written and a few being filled.
const SPARE_PARTS: usize = QUEUED_PARTS + 4;

impl PartWriter {
    /// A writer of the file that will be placed at `destination`.
    pub fn new(destination: &Path) -> Result<Self> {
        let (parts, received) = std::sync::mpsc::sync_channel::<(u64, Vec<u8>)>(QUEUED_PARTS);
        let spare = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let kept = std::sync::Arc::clone(&spare);
        let name = destination.to_path_buf();
        let thread = std::thread::Builder::new()
            .name("part writer".into())
            .spawn(move || {
                let mut file = None;
                for (offset, part) in received {
                    let file = match &mut file {
                        Some(file) => file,
                        None => file.insert(named_file_in(folder_of(&name), &name)?),
                    };
                    write_at(file.as_file(), &part, offset)
                        .with_context(|| format!("{}: cannot write", name.display()))?;
                    let mut spare = kept.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                    if spare.len() < SPARE_PARTS {
                        spare.push(part);
                    }
                }
                Ok(file)
            })
            .context("cannot start a thread to write the output")?;
        Ok(Self { parts: Some(parts), spare, thread: Some(thread), destination: destination.to_path_buf() })
    }

    /// A buffer of `len` bytes to fill and [`Self::put`] (a written one when there is one).
    pub fn buffer(&self, len: usize) -> Vec<u8> {
        let reused = self.spare.lock().unwrap_or_else(std::sync::PoisonError::into_inner).pop();
        let mut buffer = reused.unwrap_or_default();
        buffer.resize(len, 0);
        buffer
    }

    /// Queues `part`, the file's bytes from `offset` on, waiting while the queue is full. Any
    /// thread may call it, in any order.
    pub fn put(&self, offset: u64, part: Vec<u8>) -> Result<()> {
        let sent = self.parts.as_ref().is_some_and(|parts| parts.send((offset, part)).is_ok());
        anyhow::ensure!(sent, "{}: cannot write (an earlier write failed)", self.destination.display());
        Ok(())
    }

    /// Waits for every queued part to be written; the file, or the first error.
    pub fn finish(mut self) -> Result<WrittenFile> {
        let file = match self.stop()? {
            Some(file) => file,
            None => named_file_in(folder_of(&self.destination), &self.destination)?,
        };
        Ok(WrittenFile { temporary: file.into_temp_path(), destination: std::mem::take(&mut self.destination) })
    }

    /// Gives up the file (deleting what was written) and returns the first write's error, if
    /// one failed: for a caller whose own work failed, to report the cause.
    pub fn abandon(mut self) -> Option<anyhow::Error> {
        self.stop().err()
    }

    /// Closes the queue and waits for the thread: the file, if a part was written.
    fn stop(&mut self) -> Result<Option<tempfile::NamedTempFile>> {
        self.parts = None;
        match self.thread.take().map(std::thread::JoinHandle::join) {
            Some(Ok(file)) => file,
            _ => anyhow::bail!("{}: the thread writing it stopped", self.destination.display()),
        }
    }
}

impl Drop for PartWriter {
    fn drop(&mut self) {
        // Closing the queue ends the thread, which deletes an unfinished file.
        self.parts = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

fn write_at(file: &fs::File, bytes: &[u8], offset: u64) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileExt;
        file.write_all_at(bytes, offset)
    }
    #[cfg(not(unix))]
    {
        use std::io::{Seek, SeekFrom};
        let mut file = file;
        file.seek(SeekFrom::Start(offset))?;
        file.write_all(bytes)
    }
}

/// Whether `temporary` and the regular file `destination` were swapped (see
/// [`StagedOutputs::commit_swapping`]).
fn swap_into_place(temporary: &Path, destination: &Path) -> bool {
    // A folder or a link at the destination takes the plain rename and its errors.
    if !fs::symlink_metadata(destination).is_ok_and(|metadata| metadata.is_file()) {
        return false;
    }
    #[cfg(target_os = "linux")]
    {
        use rustix::fs::{CWD, RenameFlags, renameat_with};
        renameat_with(CWD, temporary, CWD, destination, RenameFlags::EXCHANGE).is_ok()
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = temporary;
        false
    }
}

/// The whole of the file at `path`, in one read into a buffer of its size, on huge pages when it
/// is large ([`crate::huge_pages`]: a 16 MiB source costs 8 page faults instead of 4,096). A file
/// that changes size while it is read is read again as `fs::read` does.
pub fn read_whole(path: &Path) -> std::io::Result<Vec<u8>> {
    let mut file = fs::File::open(path)?;
    if let Ok(size) = usize::try_from(file.metadata()?.len()) {
        let mut buffer = crate::huge_pages::zeroed(size);
        if file.read_exact(&mut buffer).is_ok() && file.read(&mut [0; 1])? == 0 {
            return Ok(buffer);
        }
    }
    fs::read(path)
}

/// The bytes of a whole file: mapped from the page cache where possible ([`map_whole`]), else
/// read into memory.
#[derive(Debug)]
pub enum WholeFile {
    #[cfg(target_os = "linux")]
    Mapped(Mapping),
    Read(Vec<u8>),
}

impl std::ops::Deref for WholeFile {
    type Target = [u8];

    fn deref(&self) -> &[u8] {
        match self {
            #[cfg(target_os = "linux")]
            Self::Mapped(mapping) => mapping.bytes(),
            Self::Read(bytes) => bytes,
        }
    }
}

/// A read-only private mapping of a whole file, unmapped when dropped.
#[cfg(target_os = "linux")]
#[derive(Debug)]
pub struct Mapping {
    start: std::ptr::NonNull<u8>,
    len: usize,
}

#[cfg(target_os = "linux")]
#[allow(unsafe_code)]
impl Mapping {
    fn bytes(&self) -> &[u8] {
        // SAFETY: `start` is a readable mapping of `len` bytes that lives as long as `self`.
        unsafe { std::slice::from_raw_parts(self.start.as_ptr(), self.len) }
    }
}

#[cfg(target_os = "linux")]
#[allow(unsafe_code)]
impl Drop for Mapping {
    fn drop(&mut self) {
        // SAFETY: the mapping was made by `map_whole` with this length and nothing borrows it.
        let _ = unsafe { rustix::mm::munmap(self.start.as_ptr().cast(), self.len) };
    }
}

/// The whole of the file at `path` for a one-shot reader (`sprig sdf`): a private read-only
/// mapping of the page cache, so there is no copy and no fresh buffer for the kernel to zero. It
/// is not populated up front (`MAP_POPULATE` took 2-10 ms on the calling thread alone): the pages
/// are mapped as they are first read, 16 at a time, by the threads that read them (`sprig sdf`
/// hashes the source on one while it decodes on the others). [`read_whole`] of a 16 MiB
/// mask was 9-11 % of a whole run's CPU samples, nearly all of it the kernel zeroing the fresh
/// buffer (docs/perf/sdf-memory-wall.md, 2026-12-20). As with any mapped file, another process
/// truncating the file while it is read ends this one (`SIGBUS`). Empty files, pipes and other
/// systems are read with [`read_whole`].
#[allow(unsafe_code)]
pub fn map_whole(path: &Path) -> std::io::Result<WholeFile> {
    #[cfg(target_os = "linux")]
    {
        use rustix::mm::{MapFlags, ProtFlags, mmap};
        let file = fs::File::open(path)?;
        let metadata = file.metadata()?;
        if let Ok(len) = usize::try_from(metadata.len())
            && metadata.is_file()
            && len > 0
        {
            // SAFETY: a fresh private read-only mapping of `len` bytes of `file`; nothing else
            // refers to the range, and `Mapping` unmaps it once.
            let mapped = unsafe { mmap(std::ptr::null_mut(), len, ProtFlags::READ, MapFlags::PRIVATE, &file, 0) };
            if let Ok(start) = mapped
                && let Some(start) = std::ptr::NonNull::new(start.cast::<u8>())
            {
                return Ok(WholeFile::Mapped(Mapping { start, len }));
            }
        }
    }
    read_whole(path).map(WholeFile::Read)
}

/// Outputs are ordinary files (tempfile would make them owner-only).
#[cfg(unix)]
fn output_permissions() -> fs::Permissions {
    use std::os::unix::fs::PermissionsExt;
    fs::Permissions::from_mode(0o644)
}

/// Writes one file atomically.
pub fn write_atomic(destination: &Path, bytes: &[u8]) -> Result<()> {
    PendingFile::write(destination, bytes, false)?.place().map(drop)
}

/// One file written in full before it appears at its destination. On Linux it is written to a
/// file with no name in the destination's folder (`O_TMPFILE`) and linked into place: the name
/// appears with every byte behind it, a kill before that leaves nothing to sweep, and the folder
/// gets one entry instead of a temporary one added and removed (a third of the kernel's time for
/// small outputs). Elsewhere, or when asked to, the file has a temporary name (as
/// [`StagedOutputs`] writes) and is renamed into place. Dropping it unplaced deletes it.
#[derive(Debug)]
pub struct PendingFile {
    file: fs::File,
    destination: PathBuf,
    named: Option<tempfile::TempPath>,
}

impl PendingFile {
    /// Writes `bytes` to a new file in `destination`'s folder, which is created only when it is
    /// missing. `named`: under a temporary name in any case (cheaper when a file is to be
    /// replaced, since linking cannot replace one).
    pub fn write(destination: &Path, bytes: &[u8], named: bool) -> Result<Self> {
        let unnamed = if named { None } else { Self::unnamed(destination)? };
        let mut pending = match unnamed {
            Some(pending) => pending,
            None => {
                let (file, path) = named_file_in(folder_of(destination), destination)?.into_parts();
                Self { file, destination: destination.to_path_buf(), named: Some(path) }
            }
        };
        pending.file.write_all(bytes).with_context(|| format!("{}: cannot write", destination.display()))?;
        Ok(pending)
    }

    /// An empty file with no name in `destination`'s folder (created if missing), for the caller
    /// to fill through [`PendingFile::file`] before placing it: bytes that turn out wrong never
    /// had a name. `None` where the file system gives no unnamed files.
    pub fn unnamed(destination: &Path) -> Result<Option<Self>> {
        let file = unnamed_file_in(folder_of(destination))?;
        Ok(file.map(|file| Self { file, destination: destination.to_path_buf(), named: None }))
    }

    /// The file being written.
    pub fn file(&mut self) -> &mut fs::File {
        &mut self.file
    }

    /// The temporary name, when the file has one.
    pub fn temporary_path(&self) -> Option<&Path> {
        self.named.as_deref()
    }

    pub fn destination(&self) -> &Path {
        &self.destination
    }

    /// Puts the file at its destination, replacing what is there, and hands back the open file
    /// (its metadata is the placed file's: a rename or a link changes its ctime, so read it after).
    pub fn place(self) -> Result<fs::File> {
        let Self { file, destination, named } = self;
        let moved = || format!("{}: cannot move the finished file into place", destination.display());
        match named {
            Some(temporary) => temporary.persist(&destination).map_err(|error| error.error).with_context(moved)?,
            None => place_unnamed(&file, &destination).with_context(moved)?,
        }
        Ok(file)
    }
}

fn folder_of(destination: &Path) -> &Path {
    destination.parent().filter(|parent| !parent.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

/// Calls `make` with a builder of temporary names beside `destination`: hidden, after it, and
/// ending as [`is_temporary`] expects, so an interrupted run's leftovers are swept.
fn with_temporary_names<R>(destination: &Path, make: impl FnOnce(&mut tempfile::Builder<'_, '_>) -> R) -> R {
    let file_name = destination.file_name().map(|name| name.to_string_lossy().into_owned()).unwrap_or_default();
    let prefix = format!(".{file_name}.");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(TEMPORARY_SUFFIX);
    make(&mut builder)
}

/// A file under a temporary name beside `destination` (its folder created if missing).
fn named_file_in(folder: &Path, destination: &Path) -> Result<tempfile::NamedTempFile> {
    with_temporary_names(destination, |builder| {
        #[cfg(unix)]
        builder.permissions(output_permissions());
        let cannot_create = || format!("{}: cannot create a temporary file", folder.display());
        match builder.tempfile_in(folder) {
            Err(error) if error.kind() == std::io::ErrorKind::NotFound => {
                fs::create_dir_all(folder)
                    .with_context(|| format!("{}: cannot create the folder", folder.display()))?;
                builder.tempfile_in(folder).with_context(cannot_create)
            }
            other => other.with_context(cannot_create),
        }
    })
}

#[cfg(target_os = "linux")]
mod unnamed {
    use std::fs;
    use std::path::Path;
    use std::sync::atomic::{AtomicBool, Ordering};

    use rustix::fs::{AtFlags, CWD, Mode, OFlags};
    use rustix::io::Errno;

    /// The file system refused an unnamed file once: this process names its files from then on.
    static UNSUPPORTED: AtomicBool = AtomicBool::new(false);
    /// `linkat(AT_EMPTY_PATH)` was refused (before Linux 6.10 it needs a capability): link
    /// through `/proc/self/fd` instead.
    static EMPTY_PATH_REFUSED: AtomicBool = AtomicBool::new(false);

    /// A new file with no name in `folder`; `None` when the file system has none to give (the
    /// named route then reports any real problem).
    pub(super) fn file_in(folder: &Path) -> anyhow::Result<Option<fs::File>> {
        if UNSUPPORTED.load(Ordering::Relaxed) {
            return Ok(None);
        }
        let open =
            || rustix::fs::open(folder, OFlags::RDWR | OFlags::TMPFILE | OFlags::CLOEXEC, Mode::from_raw_mode(0o644));
        let opened = match open() {
            Err(Errno::NOENT) => {
                fs::create_dir_all(folder)
                    .map_err(|error| anyhow::anyhow!("{}: cannot create the folder: {error}", folder.display()))?;
                open()
            }
            other => other,
        };
        match opened {
            Ok(fd) => Ok(Some(fs::File::from(fd))),
            Err(Errno::OPNOTSUPP | Errno::ISDIR | Errno::INVAL) => {
                UNSUPPORTED.store(true, Ordering::Relaxed);
                Ok(None)
            }
            Err(_) => Ok(None),
        }
    }

    /// Gives the unnamed `file` the name `path`; fails with `AlreadyExists` if something is there.
    pub(super) fn link(file: &fs::File, path: &Path) -> std::io::Result<()> {
        if !EMPTY_PATH_REFUSED.load(Ordering::Relaxed) {
            match rustix::fs::linkat(file, "", CWD, path, AtFlags::EMPTY_PATH) {
                Err(Errno::NOENT | Errno::PERM | Errno::ACCESS) => EMPTY_PATH_REFUSED.store(true, Ordering::Relaxed),
                other => return other.map_err(Into::into),
            }
        }
        use std::os::fd::AsRawFd;
        let by_proc = format!("/proc/self/fd/{}", file.as_raw_fd());
        Ok(rustix::fs::linkat(CWD, by_proc.as_str(), CWD, path, AtFlags::SYMLINK_FOLLOW)?)
    }
}

#[cfg(target_os = "linux")]
fn unnamed_file_in(folder: &Path) -> Result<Option<fs::File>> {
    unnamed::file_in(folder)
}

#[cfg(not(target_os = "linux"))]
fn unnamed_file_in(_folder: &Path) -> Result<Option<fs::File>> {
    Ok(None)
}

/// Links an unnamed file into place; over an existing file, under a temporary name first and
/// renamed over it. If it cannot be linked at all, its bytes are copied to a named file.
#[cfg(target_os = "linux")]
fn place_unnamed(file: &fs::File, destination: &Path) -> Result<()> {
    let error = match unnamed::link(file, destination) {
        Ok(()) => return Ok(()),
        Err(error) => error,
    };
    let folder = folder_of(destination);
    let temporary = if error.kind() == std::io::ErrorKind::AlreadyExists {
        with_temporary_names(destination, |builder| builder.make_in(folder, |path| unnamed::link(file, path)))?
            .into_temp_path()
    } else {
        let mut copy = named_file_in(folder, destination)?;
        let mut reader = file;
        std::io::Seek::rewind(&mut reader)?;
        std::io::copy(&mut reader, &mut copy)?;
        copy.into_temp_path()
    };
    temporary.persist(destination).map_err(|error| error.error)?;
    Ok(())
}

#[cfg(not(target_os = "linux"))]
fn place_unnamed(_file: &fs::File, _destination: &Path) -> Result<()> {
    unreachable!("unnamed files exist only on Linux")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uncommitted_outputs_leave_nothing_behind() {
        let folder = tempfile::tempdir().expect("temp dir");
        let destination = folder.path().join("field.tga");
        {
            let mut staged = StagedOutputs::new();
            staged.stage(&destination, b"half").expect("stage");
        }
        assert_eq!(fs::read_dir(folder.path()).expect("list").count(), 0);
    }

    /// Names in `folder`, sorted.
    fn names_in(folder: &Path) -> Vec<String> {
        let mut names: Vec<String> = fs::read_dir(folder)
            .expect("list")
            .map(|entry| entry.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn a_part_writer_makes_its_file_from_parts_in_any_order_and_nothing_before_the_first() {
        let folder = tempfile::tempdir().expect("temp dir");
        let out = folder.path().join("out");
        let destination = out.join("field.dds");
        drop(PartWriter::new(&destination).expect("writer"));
        assert!(PartWriter::new(&destination).expect("writer").abandon().is_none(), "nothing failed");
        assert!(!out.exists(), "no part, no folder");
        let writer = PartWriter::new(&destination).expect("writer");
        writer.put(0, b"unfinished".to_vec()).expect("put");
        drop(writer);
        assert_eq!(names_in(&out), Vec::<String>::new(), "dropped unfinished, nothing is left");

        fs::write(&destination, b"old").expect("write");
        let bytes: Vec<u8> = (0..100_000u32).map(|index| (index * 13 % 251) as u8).collect();
        let writer = PartWriter::new(&destination).expect("writer");
        for (index, chunk) in bytes.chunks(7_001).enumerate().rev() {
            let mut part = writer.buffer(chunk.len());
            assert_eq!(part.len(), chunk.len());
            part.copy_from_slice(chunk);
            writer.put(index as u64 * 7_001, part).expect("put");
        }
        let mut staged = StagedOutputs::new();
        staged.stage_written(writer.finish().expect("finish"));
        assert_eq!(fs::read(&destination).expect("read"), b"old", "not in place before the commit");
        staged.commit_swapping().expect("commit");
        assert!(fs::read(&destination).expect("read") == bytes);
        assert_eq!(names_in(&out), ["field.dds"]);

        let mut staged = StagedOutputs::new();
        staged.stage_written(PartWriter::new(&destination).expect("writer").finish().expect("finish"));
        staged.commit_swapping().expect("commit");
        assert_eq!(fs::read(&destination).expect("read"), b"", "no part is an empty file");
    }

    #[test]
    fn a_part_writer_that_cannot_write_names_its_file_and_leaves_what_is_in_the_way() {
        let folder = tempfile::tempdir().expect("temp dir");
        let blocked = folder.path().join("blocked");
        fs::write(&blocked, b"a file, not a folder").expect("write");
        let destination = blocked.join("field.dds");
        let writer = PartWriter::new(&destination).expect("writer");
        // Queued; the write fails on the writer's thread.
        writer.put(0, vec![7; 10]).expect("queued");
        let error = format!("{:#}", writer.finish().expect_err("cannot create the file"));
        assert!(error.contains(&blocked.display().to_string()), "{error}");
        let writer = PartWriter::new(&destination).expect("writer");
        writer.put(0, vec![7; 10]).expect("queued");
        let error = format!("{:#}", writer.abandon().expect("the write's error"));
        assert!(error.contains(&blocked.display().to_string()), "{error}");
        assert_eq!(fs::read(&blocked).expect("read"), b"a file, not a folder");
        assert_eq!(names_in(folder.path()), ["blocked"]);
    }

    #[test]
    fn a_whole_file_reads_back_as_written_at_every_size() {
        let folder = tempfile::tempdir().expect("temp dir");
        let path = folder.path().join("source.bin");
        for size in [0, 1, 4095, 4096, 5 << 20] {
            let bytes: Vec<u8> = (0..size).map(|index| (index * 7 % 253) as u8).collect();
            fs::write(&path, &bytes).expect("write");
            assert!(*read_whole(&path).expect("read") == *bytes, "{size} bytes");
        }
        assert!(read_whole(&folder.path().join("missing")).is_err());
    }

    /// Written without a name: dropped unplaced, nothing is left; placed, only the file is there,
    /// also over an old file; a folder removed since the last write is created again.
    #[cfg(unix)]
    #[test]
    fn pending_files_appear_whole_or_not_at_all() {
        let folder = tempfile::tempdir().expect("temp dir");
        let destination = folder.path().join("sdf/field.tga");
        drop(PendingFile::write(&destination, b"dropped", false).expect("write"));
        assert_eq!(fs::read_dir(folder.path().join("sdf")).expect("list").count(), 0, "nothing left unplaced");
        for (round, bytes) in [b"first".as_slice(), b"second"].into_iter().enumerate() {
            let placed = PendingFile::write(&destination, bytes, false).expect("write").place().expect("place");
            assert_eq!(fs::read(&destination).expect("read"), bytes, "round {round}");
            let names: Vec<_> = fs::read_dir(folder.path().join("sdf"))
                .expect("list")
                .map(|entry| entry.expect("entry").file_name())
                .collect();
            assert_eq!(names, ["field.tga"], "round {round}");
            let (held, at_path) =
                (placed.metadata().expect("fstat"), fs::symlink_metadata(&destination).expect("lstat"));
            use std::os::unix::fs::MetadataExt;
            assert_eq!(
                (held.ino(), held.ctime_nsec(), held.ctime()),
                (at_path.ino(), at_path.ctime_nsec(), at_path.ctime())
            );
            assert_eq!(at_path.mode() & 0o777, 0o644 & !umask());
        }
        fs::remove_dir_all(folder.path().join("sdf")).expect("remove the folder");
        write_atomic(&destination, b"third").expect("the folder is created again");
        assert_eq!(fs::read(&destination).expect("read"), b"third");
    }

    /// The process's umask, read back from a file created with mode 0o777.
    #[cfg(unix)]
    fn umask() -> u32 {
        use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
        let folder = tempfile::tempdir().expect("temp dir");
        let path = folder.path().join("probe");
        fs::OpenOptions::new().write(true).create_new(true).mode(0o777).open(&path).expect("create");
        0o777 & !fs::metadata(&path).expect("stat").permissions().mode()
    }

    #[test]
    fn swapped_outputs_replace_old_files_and_leave_only_the_new_ones() {
        let folder = tempfile::tempdir().expect("temp dir");
        let (old, fresh) = (folder.path().join("old.bin"), folder.path().join("fresh.bin"));
        fs::write(&old, b"old contents").expect("write");
        let mut staged = StagedOutputs::new();
        staged.stage(&old, b"new").expect("stage");
        staged.stage(&fresh, b"fresh").expect("stage");
        assert_eq!(staged.commit_swapping().expect("commit"), [old.clone(), fresh.clone()]);
        assert_eq!(fs::read(&old).expect("read"), b"new");
        assert_eq!(fs::read(&fresh).expect("read"), b"fresh");
        assert_eq!(fs::read_dir(folder.path()).expect("list").count(), 2, "no temporary file is left");
    }

    #[test]
    fn a_folder_in_the_way_of_a_swapped_output_is_an_error_and_stays_a_folder() {
        let folder = tempfile::tempdir().expect("temp dir");
        let destination = folder.path().join("field.dds");
        fs::create_dir(&destination).expect("folder");
        fs::write(destination.join("inside"), b"kept").expect("write");
        let mut staged = StagedOutputs::new();
        staged.stage(&destination, b"new").expect("stage");
        assert!(staged.commit_swapping().is_err());
        assert_eq!(fs::read(destination.join("inside")).expect("read"), b"kept");
        assert_eq!(fs::read_dir(folder.path()).expect("list").count(), 1, "no temporary file is left");
    }

    #[test]
    fn a_mapped_file_reads_back_as_written_at_every_size() {
        let folder = tempfile::tempdir().expect("temp dir");
        let path = folder.path().join("source.bin");
        for size in [0, 1, 4095, 4096, 5 << 20] {
            let bytes: Vec<u8> = (0..size).map(|index| (index * 11 % 251) as u8).collect();
            fs::write(&path, &bytes).expect("write");
            let whole = map_whole(&path).expect("map");
            assert!(*whole == *bytes, "{size} bytes");
            #[cfg(target_os = "linux")]
            assert_eq!(matches!(whole, WholeFile::Mapped(_)), size > 0, "{size} bytes mapped");
        }
        assert!(map_whole(&folder.path().join("missing")).is_err());
        assert!(map_whole(folder.path()).is_err(), "a folder is an error, as for a read");
    }

    #[test]
    fn committed_outputs_replace_old_files() {
        let folder = tempfile::tempdir().expect("temp dir");
        let destination = folder.path().join("a.bin");
        fs::write(&destination, b"old").expect("write");
        write_atomic(&destination, b"new").expect("atomic write");
        assert_eq!(fs::read(&destination).expect("read"), b"new");
        assert_eq!(fs::read_dir(folder.path()).expect("list").count(), 1);
    }
}
