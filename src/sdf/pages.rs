//! Image-sized buffers on 2 MiB pages where the kernel allows it (Linux transparent huge pages
//! in `madvise` mode). A transform touches every page of its buffers once; on this machine's
//! 4 KiB pages the first touch of a 64 MiB buffer (16k faults) cost more than the dead-reckoning
//! sweeps themselves (docs/perf/sdf-memory-wall.md, 2026-12-20 afternoon).

/// Asks the kernel to back the 2 MiB-aligned part of `buffer` with huge pages. Call it before the
/// buffer is first written; the contents never change. A refusal (no THP, another OS) only
/// leaves the small pages.
#[allow(unsafe_code)]
pub(crate) fn advise_huge_pages<T>(buffer: &mut [T]) {
    #[cfg(target_os = "linux")]
    {
        const HUGE_PAGE: usize = 2 << 20;
        let start = buffer.as_mut_ptr() as usize;
        let end = start + std::mem::size_of_val(buffer);
        let (first, last) = (start.next_multiple_of(HUGE_PAGE), end / HUGE_PAGE * HUGE_PAGE);
        if last > first {
            // SAFETY: the range lies inside `buffer`, borrowed mutably, and MADV_HUGEPAGE changes
            // only how the kernel backs those pages, never what they hold.
            // A refusal (THP off or absent) leaves small pages, on which the buffer works the same.
            let _ = unsafe {
                rustix::mm::madvise(first as *mut std::ffi::c_void, last - first, rustix::mm::Advice::LinuxHugepage)
            };
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = buffer;
}
