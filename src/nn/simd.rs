//! Runtime SIMD dispatch for the hand-written kernels.
//!
//! tempdata is built for baseline x86-64 (SSE2) so one binary runs everywhere; the element-wise
//! kernels are compiled a second and third time with AVX2+FMA and AVX-512 enabled and the widest
//! the CPU supports is picked at run time. The arithmetic is the same IEEE operations in the
//! same order on every path (Rust never contracts `a * b + c` into an FMA on its own), so the
//! results are bit-identical whichever path runs.

/// Defines `fn name(args)` whose body is compiled for SSE2, AVX2+FMA and AVX-512 and dispatched
/// by CPU feature detection.
macro_rules! multiversion {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $(#[$meta])*
        // The crate's one allowance of `unsafe` outside `sim/`: calling the feature-enabled builds.
        #[allow(unsafe_code)]
        $vis fn $name($($arg: $ty),*) {
            #[inline(always)]
            fn imp($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
                unsafe fn v4($($arg: $ty),*) {
                    imp($($arg),*)
                }
                #[target_feature(enable = "avx2,fma")]
                unsafe fn v3($($arg: $ty),*) {
                    imp($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("avx512vl") {
                    // SAFETY: the CPU supports every feature v4 was compiled with.
                    return unsafe { v4($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                    // SAFETY: the CPU supports every feature v3 was compiled with.
                    return unsafe { v3($($arg),*) };
                }
            }
            imp($($arg),*)
        }
    };
}

pub(crate) use multiversion;
