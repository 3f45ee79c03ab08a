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

/// The default bound on the memory the heavy stages running together may plan to use: three
/// quarters of the available memory (`None` where the system does not say). Each heavy node
/// reserves its own estimate from its input image, so small assets run side by side and two
/// masks at the pixel limit do not.
pub fn default_heavy_memory() -> Option<u64> {
    available_memory().map(|bytes| (bytes as f64 * HEAVY_MEMORY_SHARE) as u64)
}

/// Whether one more heavy stage of `estimate` bytes may start while `running` others hold
/// `reserved` bytes: within the `--heavy-jobs` count and the memory budget, and always when no
/// heavy stage runs (one too large for the budget still runs, alone).
pub fn heavy_fits(running: usize, reserved: u64, estimate: u64, heavy_jobs: usize, budget: Option<u64>) -> bool {
    running == 0
        || (running < heavy_jobs.max(1) && budget.is_none_or(|budget| reserved.saturating_add(estimate) <= budget))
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
    fn heavy_stages_start_while_their_estimates_fit_the_budget() {
        const GIB: u64 = 1 << 30;
        let budget = Some(18 * GIB);
        // Four 4 GiB stages fit in 18 GiB, a fifth does not.
        assert!(heavy_fits(3, 12 * GIB, 4 * GIB, 32, budget));
        assert!(heavy_fits(4, 16 * GIB, 0, 32, budget), "an empty estimate always fits the memory");
        assert!(!heavy_fits(4, 16 * GIB, 4 * GIB, 32, budget));
        // Small stages run up to the count bound.
        assert!(heavy_fits(1, GIB, GIB, 2, budget));
        assert!(!heavy_fits(2, GIB, GIB, 2, budget), "--heavy-jobs still bounds the count");
        // One stage over the whole budget still runs, alone.
        assert!(heavy_fits(0, 0, 40 * GIB, 8, budget));
        assert!(!heavy_fits(1, 40 * GIB, GIB, 8, budget));
        assert!(heavy_fits(7, u64::MAX, u64::MAX, 8, None), "no budget: only the count");
        assert_eq!(heavy_peak_bytes(1 << 28), (1 << 28) * HEAVY_PEAK_BYTES_PER_PIXEL);
        assert_eq!(heavy_peak_bytes(u64::MAX), u64::MAX);
    }
}
