//! Image-sized buffers on 2 MiB pages where the kernel allows it (Linux transparent huge pages,
//! whose common default mode, `madvise`, gives them only to regions that ask). A fresh 64 MiB
//! buffer then costs 32 page faults instead of 16,384; at 4096^2 those first touches cost more
//! than the dead-reckoning sweeps themselves (docs/perf/sdf-memory-wall.md, 2026-12-20 afternoon).

/// Huge pages are 2 MiB on x86-64 and most arm64 kernels.
const HUGE_PAGE: usize = 2 << 20;

/// Asks the kernel to back the 2 MiB-aligned part of `buffer` with huge pages. Call it before the
/// buffer is first written (a fresh `vec![0; n]` of this size is an untouched mapping); the
/// contents never change. A refusal (no THP, another OS) only leaves the small pages.
#[allow(unsafe_code)]
pub fn advise_huge_pages<T>(buffer: &mut [T]) {
    #[cfg(target_os = "linux")]
    {
        let start = buffer.as_mut_ptr() as usize;
        let end = start + std::mem::size_of_val(buffer);
        let (first, last) = (start.next_multiple_of(HUGE_PAGE), end / HUGE_PAGE * HUGE_PAGE);
        if last > first {
            // SAFETY: the range lies inside `buffer`, borrowed mutably, and MADV_HUGEPAGE changes
            // only how the kernel backs those pages, never what they hold.
            // A refusal (THP off or absent) is ignored: the buffer works the same on small pages.
            let _ = unsafe {
                rustix::mm::madvise(first as *mut std::ffi::c_void, last - first, rustix::mm::Advice::LinuxHugepage)
            };
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = buffer;
}

/// `len` zeroes, advised for huge pages before anything is written to them.
pub fn zeroed<T: Copy + Default>(len: usize) -> Vec<T> {
    let mut buffer = vec![T::default(); len];
    advise_huge_pages(&mut buffer);
    buffer
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn advised_buffers_of_every_size_stay_zeroed_writable_and_of_their_length() {
        for len in [0, 1, 1000, HUGE_PAGE / 4 - 1, HUGE_PAGE / 2 + 12_345, 3 * HUGE_PAGE / 4] {
            let mut buffer = zeroed::<i32>(len);
            assert_eq!(buffer.len(), len);
            assert!(buffer.iter().all(|&value| value == 0));
            for (index, value) in buffer.iter_mut().enumerate() {
                *value = index as i32 * 7 - 3;
            }
            advise_huge_pages(&mut buffer);
            assert!(buffer.iter().enumerate().all(|(index, &value)| value == index as i32 * 7 - 3), "{len}");
        }
    }
}
