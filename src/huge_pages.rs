//! Large zeroed buffers on transparent huge pages where the kernel gives them. With THP in
//! `madvise` mode (the common default) only regions that ask get 2 MiB pages; a fresh 64 MiB
//! buffer then costs 32 page faults instead of 16,384, which at 4096^2 was most of the system
//! time of `sprig sdf` (docs/perf/sdf-memory-wall.md). Smaller buffers, other systems and a
//! refused mapping fall back to a plain `Vec`; the contents are the same either way.

use std::ops::{Deref, DerefMut};

use bytemuck::Pod;

/// Huge pages are 2 MiB on x86-64 and most arm64 kernels.
const HUGE_PAGE: usize = 2 << 20;
/// Below this a buffer is not worth a mapping of its own.
const MIN_MAPPED: usize = 2 * HUGE_PAGE;

/// `len` zeroed values of `T`, in an anonymous mapping advised for huge pages when large.
pub struct HugeBuffer<T: Pod> {
    storage: Storage<T>,
}

enum Storage<T> {
    /// The mapping, and where the 2 MiB-aligned part holding the values starts.
    Mapped {
        map: memmap2::MmapMut,
        start: usize,
        len: usize,
    },
    Heap(Vec<T>),
}

impl<T: Pod> HugeBuffer<T> {
    pub fn zeroed(len: usize) -> Self {
        let bytes = len.checked_mul(size_of::<T>()).expect("buffer size overflows");
        let storage = if bytes >= MIN_MAPPED { mapped(bytes, len) } else { None };
        Self { storage: storage.unwrap_or_else(|| Storage::Heap(vec![T::zeroed(); len])) }
    }

    /// Whether the values live in a huge-page-advised mapping (for tests and measurements).
    pub fn is_mapped(&self) -> bool {
        matches!(self.storage, Storage::Mapped { .. })
    }
}

/// One huge page more than needed, so that the values can start on a huge-page boundary: THP
/// backs only aligned 2 MiB ranges.
fn mapped<T>(bytes: usize, len: usize) -> Option<Storage<T>> {
    let map = memmap2::MmapMut::map_anon(bytes.checked_add(HUGE_PAGE)?).ok()?;
    let start = map.as_ptr().align_offset(HUGE_PAGE);
    // Only a hint: without THP the pages are ordinary ones.
    #[cfg(target_os = "linux")]
    let _ = map.advise(memmap2::Advice::HugePage);
    Some(Storage::Mapped { map, start, len })
}

impl<T: Pod> Deref for HugeBuffer<T> {
    type Target = [T];

    fn deref(&self) -> &[T] {
        match &self.storage {
            Storage::Mapped { map, start, len } => bytemuck::cast_slice(&map[*start..][..len * size_of::<T>()]),
            Storage::Heap(values) => values,
        }
    }
}

impl<T: Pod> DerefMut for HugeBuffer<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        match &mut self.storage {
            Storage::Mapped { map, start, len } => {
                bytemuck::cast_slice_mut(&mut map[*start..][..*len * size_of::<T>()])
            }
            Storage::Heap(values) => values,
        }
    }
}

impl<T: Pod + std::fmt::Debug> std::fmt::Debug for HugeBuffer<T> {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.debug_struct("HugeBuffer").field("len", &self.len()).field("mapped", &self.is_mapped()).finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buffers_of_every_size_are_zeroed_writable_and_of_their_length() {
        for len in [0, 1, 1000, MIN_MAPPED / 4 - 1, MIN_MAPPED / 4, MIN_MAPPED / 4 + 12_345] {
            let mut buffer = HugeBuffer::<i32>::zeroed(len);
            assert_eq!(buffer.len(), len);
            assert!(buffer.iter().all(|&value| value == 0));
            for (index, value) in buffer.iter_mut().enumerate() {
                *value = index as i32 * 7 - 3;
            }
            assert!(buffer.iter().enumerate().all(|(index, &value)| value == index as i32 * 7 - 3));
            if len >= MIN_MAPPED / 4 {
                assert!(buffer.is_mapped(), "{len} values are mapped");
                assert_eq!(buffer.as_ptr() as usize % HUGE_PAGE, 0, "huge-page aligned");
            }
        }
    }
}
