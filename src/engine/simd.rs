//! The run-time choice between a kernel's AVX2 build and its portable one.
//!
//! Each vectorised kernel (the lane kernel, the face terms, the fan classification) is one
//! `#[inline(always)]` portable function and a `#[target_feature(enable = "avx2")]` twin that
//! only calls it, so that the same source compiles to 256-bit vectors where the processor has
//! them (never FMA: fused operations would change the bits). [`avx2_or_portable`] is the
//! dispatch every kernel's entry point ends with. [`prefetch`] is the one cache hint the
//! passes over scattered data share.

/// Returns `$avx2(args)` where the processor has AVX2 (x86_64 only), else `$portable(args)`:
/// the tail of a kernel's entry point, whose arguments it forwards unchanged.
macro_rules! avx2_or_portable {
    ($avx2:ident, $portable:ident($($arg:expr),* $(,)?)) => {{
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2, checked just above.
            return unsafe { $avx2($($arg),*) };
        }
        $portable($($arg),*)
    }};
}

pub(crate) use avx2_or_portable;

/// Asks the processor to start fetching `value`'s cache line, so that a pass can have what it
/// reads a little later arrive while it computes. A hint only: no effect on any result, and
/// nothing on other architectures than x86_64.
#[inline(always)]
pub(crate) fn prefetch<T>(value: &T) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let p: *const T = value;
        // SAFETY: a prefetch never faults and reads no value the program can observe; SSE is
        // part of the x86_64 baseline.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(p.cast()) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = value;
}
