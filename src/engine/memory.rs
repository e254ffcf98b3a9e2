//! Fresh memory, mapped ahead of the writes that fill it.
//!
//! A large new array (the curvature pass's outputs, `L`, the face terms, the topology: about
//! 470 MB for a million vertices, by the arrays' sizes) comes from the allocator as address space; the kernel maps
//! each 4 KiB page at its first write, one page fault each. On this project's VMs a fault
//! costs about 2.6 us (measured: 256 MiB written page by page in 170 ms, of which the writes
//! themselves take 18 ms), and a full set at 1M took 78,500 of them. Two hints cut that cost:
//!
//! - [`populate_for_write`]: the kernel maps a whole range in one call (`MADV_POPULATE_WRITE`,
//!   Linux 5.14), the same zeroing without a trap per page (about 1.6 us per page). The
//!   parallel passes call it on each chunk just before they write it, so the zeroed pages are
//!   still in cache when the writes come. It is nearly free where the pages are already
//!   mapped (memory the allocator reuses, as in a long-running service).
//! - [`advise_huge_pages`]: arrays above 32 MiB, which glibc always maps afresh, ask for
//!   transparent huge pages (one page table entry per 2 MiB). Smaller arrays are left alone:
//!   asking for huge pages on the heap memory a service reuses made its 1M-vertex requests
//!   about 10 % slower (benches/SPEED_LOG.md, 2026-12-18).
//!
//! Neither changes a byte; both are skipped on other systems, and a kernel that refuses them
//! leaves the writes to fault as before.

use std::mem::MaybeUninit;

/// Maps the pages of `data` writable now, so that writing it takes no page faults. The range
/// runs from the first page that starts inside `data` to the end of the page holding its last
/// byte: a page shared by two neighbouring chunks of an array is populated by the chunk that
/// ends in it, and so the pieces of an array written chunk by chunk together cover it.
/// Populating changes no byte (a page not yet mapped reads as zeros before and after), so
/// reaching past `data` is harmless. Errors (an old kernel, another system, a range reaching
/// unmapped space) are ignored: the writes then fault as usual.
#[inline]
pub fn populate_for_write<T>(data: &mut [T]) {
    #[cfg(target_os = "linux")]
    {
        // Below a few pages the syscall costs more than the faults it saves.
        const MIN_BYTES: usize = 4 * 4096;
        let bytes = std::mem::size_of_val(data);
        if bytes < MIN_BYTES {
            return;
        }
        let page = page_size();
        let first = data.as_mut_ptr() as usize;
        let start = first.next_multiple_of(page);
        let end = (first + bytes).next_multiple_of(page);
        if end > start {
            // SAFETY: madvise reads and writes no byte of the range; it only maps its pages
            // (MADV_POPULATE_WRITE, Linux 5.14), which no reference can observe.
            unsafe {
                libc::madvise(
                    start as *mut libc::c_void,
                    end - start,
                    libc::MADV_POPULATE_WRITE,
                );
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = data;
}

/// Asks the kernel to back the 2 MiB-aligned interior of `data` with transparent huge pages
/// (`MADV_HUGEPAGE`), where the system allows them: one page then maps 2 MiB, so that filling a
/// large fresh array costs 512 times fewer page-table operations (the zeroing is the same).
/// For arrays of at least [`HUGE_ARRAY`] bytes; smaller ones and other systems are left alone.
/// Like [`populate_for_write`], a hint that changes no byte.
#[inline]
pub fn advise_huge_pages<T>(data: &mut [T]) {
    #[cfg(target_os = "linux")]
    {
        const HUGE_PAGE: usize = 2 << 20;
        let bytes = std::mem::size_of_val(data);
        if bytes < HUGE_ARRAY {
            return;
        }
        let first = data.as_mut_ptr() as usize;
        let start = first.next_multiple_of(HUGE_PAGE);
        let end = (first + bytes) / HUGE_PAGE * HUGE_PAGE;
        if end > start {
            // SAFETY: madvise reads and writes no byte of the range, which lies inside `data`.
            unsafe {
                libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = data;
}

/// The size from which [`advise_huge_pages`] asks for huge pages: above 32 MiB, the largest
/// block glibc's malloc ever serves from its heap (`DEFAULT_MMAP_THRESHOLD_MAX` on 64-bit
/// systems), so that the advice only ever falls on a fresh mapping of the block's own, never
/// on heap memory that earlier requests freed and that is already mapped.
pub const HUGE_ARRAY: usize = (32 << 20) + 1;

/// `(0..n).map(value).collect()`, in parallel, each piece's pages mapped just before it is
/// written ([`populate_for_write`]).
pub fn collect_populated<T: Send>(n: usize, value: impl Fn(usize) -> T + Sync) -> Vec<T> {
    use rayon::prelude::*;
    /// Elements per parallel piece: 64 KiB of `u32`s.
    const PIECE: usize = 1 << 14;
    let mut out = Vec::with_capacity(n);
    advise_huge_pages(out.spare_capacity_mut());
    out.spare_capacity_mut()[..n]
        .par_chunks_mut(PIECE)
        .enumerate()
        .for_each(|(p, piece)| {
            populate_for_write(piece);
            for (k, slot) in piece.iter_mut().enumerate() {
                slot.write(value(p * PIECE + k));
            }
        });
    // SAFETY: the pieces cover the first `n` elements, and each was written above.
    unsafe { out.set_len(n) };
    out
}

/// `n` unwritten entries (for arrays a pass writes once, in parallel: zero-filling them
/// first would cost a serial pass over memory the allocator reuses).
pub fn unfilled<T>(n: usize) -> Vec<MaybeUninit<T>> {
    let mut v = Vec::with_capacity(n);
    // SAFETY: `MaybeUninit<T>` needs no initialisation, and the capacity is `n`.
    unsafe { v.set_len(n) };
    advise_huge_pages(&mut v);
    v
}

/// The entries of `v`, all of which have been written.
///
/// # Safety
/// Every entry of `v` must have been written.
pub unsafe fn assume_filled<T>(v: Vec<MaybeUninit<T>>) -> Vec<T> {
    let mut v = std::mem::ManuallyDrop::new(v);
    // SAFETY: `MaybeUninit<T>` has the layout of `T`; the caller promises every entry is
    // initialised; the allocation, length and capacity are `v`'s own.
    unsafe { Vec::from_raw_parts(v.as_mut_ptr().cast::<T>(), v.len(), v.capacity()) }
}

/// The system's page size (read once).
#[cfg(target_os = "linux")]
fn page_size() -> usize {
    static PAGE: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *PAGE.get_or_init(|| {
        // SAFETY: sysconf has no preconditions.
        let size = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
        usize::try_from(size)
            .ok()
            .filter(|&s| s.is_power_of_two())
            .unwrap_or(4096)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn populating_changes_no_value() {
        let mut data: Vec<u64> = (0..100_000).map(|i| i * 7 + 1).collect();
        populate_for_write(&mut data[3..99_999]);
        assert!(data.iter().enumerate().all(|(i, &x)| x == i as u64 * 7 + 1));
        let mut fresh = vec![0.0f64; 1 << 20];
        populate_for_write(&mut fresh);
        assert!(fresh.iter().all(|&x| x == 0.0));
        populate_for_write::<u8>(&mut []);
        // Above HUGE_ARRAY (and not 2 MiB aligned at either end): advised, then populated.
        let mut large: Vec<u32> = (0..(HUGE_ARRAY / 4 + 300_001) as u32).collect();
        advise_huge_pages(&mut large[1..]);
        populate_for_write(&mut large[1..]);
        assert!(large.iter().enumerate().all(|(i, &x)| x == i as u32));
    }

    #[test]
    fn collect_populated_is_collect() {
        for n in [0, 1, 5, (1 << 14) - 1, 1 << 14, 3 * (1 << 14) + 17] {
            let expected: Vec<u64> = (0..n as u64).map(|i| i * i + 3).collect();
            assert_eq!(
                collect_populated(n, |i| (i * i + 3) as u64),
                expected,
                "n = {n}"
            );
        }
    }
}
