//! A global allocator that can back large blocks with transparent huge pages; **off unless
//! `BELTRAMI_LARGE_PAGES=1`** (read once, at the first large allocation).
//!
//! Why it exists: a curvature pass on a million vertices writes a few hundred MB of fresh
//! arrays (the outputs, `L`, the face terms, the topology). Fresh memory from the system arrives
//! one 4 KiB page per fault: about 47,000 faults per full set at 1M, and the kernel's fault
//! handling and page zeroing were a fifth of the CPU time of repeated full sets (`perf`,
//! README, Speed). When on, blocks of at least [`LARGE_BLOCK`] are mapped directly, 2 MiB
//! aligned, with `madvise(MADV_HUGEPAGE)`, so that where the system allows transparent huge
//! pages one fault brings in 2 MiB; everything smaller goes to the system allocator unchanged.
//!
//! Why it is off by default: measured on this project's 2-core VM (README, Speed), it makes
//! back-to-back full sets 7 to 10 % faster, but the service 12 to 25 % slower on repeated
//! requests (1M and 262k vertices), where glibc reuses the freed memory of earlier requests
//! without any fault while every large block here is mapped, faulted and zeroed anew. Off, it
//! is the system allocator exactly.
//!
//! Memory: a large block occupies its size rounded up to whole 2 MiB pages (less than 2 MiB
//! more, on blocks of at least 4 MiB), and goes back to the system when freed. Growing a large
//! block remaps it (`mremap`) instead of copying, as glibc does for its own large blocks.
//!
//! Install it in a binary with `#[global_allocator] static A: LargePageAlloc = LargePageAlloc;`.
//! The library never installs it.

use std::alloc::{GlobalAlloc, Layout, System};

/// The transparent huge page size of x86-64 and of aarch64 with 4 KiB base pages.
const HUGE_PAGE: usize = 2 << 20;

/// The smallest base page of the supported systems: `mremap` keeps this alignment.
const BASE_PAGE: usize = 4096;

/// Blocks of at least this many bytes are mapped with huge pages (rounded up to a multiple of
/// [`HUGE_PAGE`]: at most 2 MiB of rounding on 4 MiB, usually much less).
pub const LARGE_BLOCK: usize = 4 << 20;

/// The allocator: see the module docs.
#[derive(Debug, Clone, Copy, Default)]
pub struct LargePageAlloc;

/// `len` rounded up to whole huge pages.
fn mapped_len(len: usize) -> usize {
    len.div_ceil(HUGE_PAGE) * HUGE_PAGE
}

fn is_large(layout: &Layout) -> bool {
    layout.size() >= LARGE_BLOCK && layout.align() <= HUGE_PAGE && enabled()
}

/// 0: not read yet, 1: on, 2: off.
static STATE: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// On with `BELTRAMI_LARGE_PAGES=1` (read once).
fn enabled() -> bool {
    use std::sync::atomic::Ordering;
    match STATE.load(Ordering::Relaxed) {
        1 => true,
        2 => false,
        _ => {
            // `var_os` allocates only small strings, which take the system path.
            let on = std::env::var_os("BELTRAMI_LARGE_PAGES").is_some_and(|v| v == "1");
            STATE.store(if on { 1 } else { 2 }, Ordering::Relaxed);
            on
        }
    }
}

/// A fresh zeroed mapping of `mapped_len(size)` bytes at a 2 MiB boundary, advised for huge
/// pages; null on failure.
unsafe fn map_large(size: usize) -> *mut u8 {
    let len = mapped_len(size);
    let Some(reserve) = len.checked_add(HUGE_PAGE) else {
        return std::ptr::null_mut();
    };
    // SAFETY: an anonymous private mapping at an address of the kernel's choice touches no
    // existing memory.
    let raw = unsafe {
        libc::mmap(
            std::ptr::null_mut(),
            reserve,
            libc::PROT_READ | libc::PROT_WRITE,
            libc::MAP_PRIVATE | libc::MAP_ANONYMOUS,
            -1,
            0,
        )
    };
    if raw == libc::MAP_FAILED {
        return std::ptr::null_mut();
    }
    let start = raw as usize;
    let aligned = start.next_multiple_of(HUGE_PAGE);
    let head = aligned - start;
    let tail = reserve - head - len;
    // SAFETY: the head and the tail are the parts of the fresh mapping outside
    // `aligned..aligned + len`, which nobody else knows of; both are whole pages.
    unsafe {
        if head > 0 {
            libc::munmap(raw, head);
        }
        if tail > 0 {
            libc::munmap((aligned + len) as *mut libc::c_void, tail);
        }
        // Advice only: ignored where huge pages are off.
        libc::madvise(aligned as *mut libc::c_void, len, libc::MADV_HUGEPAGE);
    }
    aligned as *mut u8
}

// SAFETY: large blocks are whole private mappings, disjoint, aligned to 2 MiB (enough for every
// alignment `is_large` admits) and unmapped exactly once with the length they were mapped
// with (`mapped_len` of the same layout size); everything else is the system allocator's.
unsafe impl GlobalAlloc for LargePageAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if is_large(&layout) {
            // SAFETY: see the impl.
            unsafe { map_large(layout.size()) }
        } else {
            // SAFETY: the caller's contract, passed on.
            unsafe { System.alloc(layout) }
        }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if is_large(&layout) {
            // SAFETY: see the impl; fresh anonymous mappings are zeroed.
            unsafe { map_large(layout.size()) }
        } else {
            // SAFETY: the caller's contract, passed on.
            unsafe { System.alloc_zeroed(layout) }
        }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if is_large(&layout) {
            // SAFETY: `ptr` came from `map_large(layout.size())`.
            unsafe { libc::munmap(ptr.cast(), mapped_len(layout.size())) };
        } else {
            // SAFETY: the caller's contract, passed on.
            unsafe { System.dealloc(ptr, layout) }
        }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: the caller's contract: `new_size` is a valid size for `layout.align()`.
        let new_layout = unsafe { Layout::from_size_align_unchecked(new_size, layout.align()) };
        match (is_large(&layout), is_large(&new_layout)) {
            // SAFETY: the caller's contract, passed on.
            (false, false) => unsafe { System.realloc(ptr, layout, new_size) },
            (true, true) if mapped_len(layout.size()) == mapped_len(new_size) => ptr,
            // SAFETY: `ptr` is a whole mapping of `mapped_len(layout.size())` bytes; the kernel
            // moves its pages to a mapping of the new length without copying, at an address
            // aligned to the base page only (hence the bound on the alignment).
            (true, true) if layout.align() <= BASE_PAGE => unsafe {
                let new_len = mapped_len(new_size);
                let new = libc::mremap(
                    ptr.cast(),
                    mapped_len(layout.size()),
                    new_len,
                    libc::MREMAP_MAYMOVE,
                );
                if new == libc::MAP_FAILED {
                    return std::ptr::null_mut();
                }
                libc::madvise(new, new_len, libc::MADV_HUGEPAGE);
                new.cast()
            },
            _ => {
                // SAFETY: a fresh block, then the common prefix copied and the old block
                // freed, as `GlobalAlloc::realloc`'s default does.
                unsafe {
                    let new = self.alloc(new_layout);
                    if !new.is_null() {
                        std::ptr::copy_nonoverlapping(ptr, new, layout.size().min(new_size));
                        self.dealloc(ptr, layout);
                    }
                    new
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tests call the allocator directly (the lib test binary does not install it), with
    /// the large path on whatever the environment says.
    fn turn_on() {
        STATE.store(1, std::sync::atomic::Ordering::Relaxed);
    }

    /// Writes a pattern over `len` bytes at `ptr` and checks it reads back.
    unsafe fn fill_and_check(ptr: *mut u8, len: usize, seed: u8) {
        let bytes = unsafe { std::slice::from_raw_parts_mut(ptr, len) };
        for (i, b) in bytes.iter_mut().enumerate() {
            *b = (i as u8).wrapping_mul(31).wrapping_add(seed);
        }
        assert!(
            bytes
                .iter()
                .enumerate()
                .all(|(i, &b)| b == (i as u8).wrapping_mul(31).wrapping_add(seed))
        );
    }

    #[test]
    fn large_blocks_are_aligned_zeroed_and_usable() {
        turn_on();
        let a = LargePageAlloc;
        for size in [LARGE_BLOCK, LARGE_BLOCK + 1, 3 * HUGE_PAGE + 4096 + 7] {
            let layout = Layout::from_size_align(size, 64).unwrap();
            unsafe {
                let p = a.alloc_zeroed(layout);
                assert!(!p.is_null());
                assert!((p as usize).is_multiple_of(HUGE_PAGE), "size {size}");
                let bytes = std::slice::from_raw_parts(p, size);
                assert!(bytes.iter().all(|&b| b == 0), "size {size}");
                fill_and_check(p, size, 3);
                a.dealloc(p, layout);
            }
        }
    }

    #[test]
    fn realloc_keeps_the_prefix_across_the_threshold_both_ways() {
        turn_on();
        let a = LargePageAlloc;
        let small = 1 << 16;
        // small -> large -> larger (remapped) -> same mapped length -> small
        let sizes = [
            small,
            LARGE_BLOCK + 5,
            5 * LARGE_BLOCK,
            5 * LARGE_BLOCK - 100,
            small / 2,
        ];
        unsafe {
            let mut layout = Layout::from_size_align(sizes[0], 8).unwrap();
            let mut p = a.alloc(layout);
            assert!(!p.is_null());
            let pattern = |i: usize| (i as u8).wrapping_mul(7) ^ 0x5a;
            for i in 0..sizes[0] {
                *p.add(i) = pattern(i);
            }
            let mut valid = sizes[0];
            for &new_size in &sizes[1..] {
                p = a.realloc(p, layout, new_size);
                assert!(!p.is_null(), "realloc to {new_size}");
                valid = valid.min(new_size);
                let bytes = std::slice::from_raw_parts(p, valid);
                assert!(
                    bytes.iter().enumerate().all(|(i, &b)| b == pattern(i)),
                    "prefix lost at {new_size}"
                );
                // The whole new block is writable.
                for i in valid..new_size {
                    *p.add(i) = pattern(i);
                }
                valid = new_size;
                layout = Layout::from_size_align(new_size, 8).unwrap();
            }
            a.dealloc(p, layout);
        }
    }

    #[test]
    fn small_blocks_and_large_alignments_take_the_system_path() {
        turn_on();
        let a = LargePageAlloc;
        assert_eq!(
            is_large(&Layout::from_size_align(LARGE_BLOCK, 8).unwrap()),
            enabled()
        );
        assert!(!is_large(
            &Layout::from_size_align(LARGE_BLOCK - 1, 8).unwrap()
        ));
        assert!(!is_large(
            &Layout::from_size_align(LARGE_BLOCK, 2 * HUGE_PAGE).unwrap()
        ));
        let layout = Layout::from_size_align(1000, 16).unwrap();
        unsafe {
            let p = a.alloc(layout);
            assert!(!p.is_null());
            fill_and_check(p, 1000, 9);
            a.dealloc(p, layout);
        }
    }
}
