//! Concurrency limits: `-j`, the memory-heavy pool, and GNU make's jobserver. When sprig runs
//! under `make -jN` (from a recipe marked `+`, as the Makefile's `assets` target is), every job
//! beyond the first needs a token from make, so make and sprig together never run more than N
//! jobs (the protocol cargo speaks too).

use std::sync::OnceLock;

/// The jobserver inherited from make, if any; [`connect_from_env`] fills it.
static CLIENT: OnceLock<Option<jobserver::Client>> = OnceLock::new();

/// Connects to make's jobserver described in `MAKEFLAGS`. Call it first thing in `main`, before
/// any file is opened: the descriptors make passed are only trustworthy then.
#[allow(unsafe_code)]
pub fn connect_from_env() {
    CLIENT.get_or_init(|| {
        // SAFETY: `from_env_ext` takes ownership of the descriptors named in MAKEFLAGS. It runs
        // once, at the start of `main`, before sprig opens any file, so those descriptors are
        // the ones make passed (or closed), never one of ours; `check_pipe` makes it refuse
        // descriptors that are not pipes or FIFOs.
        unsafe { jobserver::Client::from_env_ext(true) }.client.ok()
    });
}

/// The inherited jobserver, when sprig was started by `make -jN` with one.
pub fn inherited() -> Option<jobserver::Client> {
    CLIENT.get().and_then(Clone::clone)
}

/// The default `-j`: one job per core.
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, |count| count.get())
}

/// The default bound on concurrent memory-heavy stages: one per GiB of available memory
/// (a 4096x4096 distance field needs about 0.3 GiB), at least one, at most `jobs`.
pub fn default_heavy_jobs(jobs: usize) -> usize {
    const PER_JOB: u64 = 1 << 30;
    available_memory().map_or(jobs, |bytes| ((bytes / PER_JOB) as usize).clamp(1, jobs.max(1)))
}

/// `MemAvailable` from `/proc/meminfo` on Linux; `None` elsewhere.
fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|line| line.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}
