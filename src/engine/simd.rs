//! The run-time choice between a kernel's AVX2 build and its portable one.
//!
//! Each vectorised kernel (the lane kernel, the face terms, the fan classification) is one
//! `#[inline(always)]` portable function and a `#[target_feature(enable = "avx2")]` twin that
//! only calls it, so that the same source compiles to 256-bit vectors where the processor has
//! them (never FMA: fused operations would change the bits). [`avx2_or_portable`] is the
//! dispatch every kernel's entry point ends with.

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
