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

/// Estimated peak memory of one memory-heavy stage per pixel of its input image, bytes. The trace
/// stage is the heavier: it holds the painting as float RGBA several times over (measured: 107
/// bytes a pixel for the automatic trace of a 1024x1024 painting, preview included; the distance
/// field of a 4096x4096 mask 21; docs/reliability.md).
pub const HEAVY_PEAK_BYTES_PER_PIXEL: u64 = 112;

/// Share of the available memory the heavy pool may plan to use; the rest is headroom for the
/// light stages, the page cache and estimates that run short.
const HEAVY_MEMORY_SHARE: f64 = 0.75;

/// Estimated peak memory of one heavy stage whose input has `pixels` pixels.
pub fn heavy_peak_bytes(pixels: u64) -> u64 {
    pixels.saturating_mul(HEAVY_PEAK_BYTES_PER_PIXEL)
}

/// The default bound on concurrent memory-heavy stages: as many stages at an input of
/// `max_pixels` pixels (the pixel limit, so the bound holds for every input a stage accepts) as
/// fit in three quarters of the available memory; at least one, at most `jobs`.
pub fn default_heavy_jobs(jobs: usize, max_pixels: u64) -> usize {
    available_memory().map_or(jobs.max(1), |bytes| heavy_jobs_within(bytes, heavy_peak_bytes(max_pixels), jobs))
}

/// How many stages of `peak_bytes` each fit in the share of `available_bytes`, within `1..=jobs`.
pub fn heavy_jobs_within(available_bytes: u64, peak_bytes: u64, jobs: usize) -> usize {
    let budget = available_bytes as f64 * HEAVY_MEMORY_SHARE;
    ((budget / peak_bytes.max(1) as f64) as usize).clamp(1, jobs.max(1))
}

/// `MemAvailable` from `/proc/meminfo` on Linux; `None` elsewhere.
fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|line| line.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_heavy_pool_holds_as_many_peaks_as_three_quarters_of_memory() {
        const GIB: u64 = 1 << 30;
        // 24 GiB available, 4 GiB stages: 18 GiB hold 4 of them (the old rule allowed 21).
        assert_eq!(heavy_jobs_within(24 * GIB, 4 * GIB, 32), 4);
        assert_eq!(heavy_jobs_within(24 * GIB, 4 * GIB, 2), 2);
        assert_eq!(heavy_jobs_within(GIB, 4 * GIB, 8), 1, "one heavy stage always runs");
        assert_eq!(heavy_peak_bytes(1 << 28), (1 << 28) * HEAVY_PEAK_BYTES_PER_PIXEL);
    }
}
