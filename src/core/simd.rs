// SPDX-License-Identifier: MPL-2.0
// Which vector instructions the kernels may use, decided once per process: the CPU's own
// features, unless `NOVELTY_FORCE_SCALAR` is set (to anything but 0), which keeps every kernel
// on the portable scalar code that defines the results, so that a test run can check that
// code end to end on a machine whose vector code would otherwise always be taken.

use std::sync::LazyLock;

/// The environment variable that forces the scalar kernels.
pub const FORCE_SCALAR_VARIABLE: &str = "NOVELTY_FORCE_SCALAR";

/// Whether the scalar kernels are forced.
pub fn scalar_forced() -> bool {
    static FORCED: LazyLock<bool> = LazyLock::new(|| {
        std::env::var_os(FORCE_SCALAR_VARIABLE).is_some_and(|v| v != "0" && !v.is_empty())
    });
    *FORCED
}

/// Whether AVX2 kernels may run: the CPU has AVX2 and the scalar ones are not forced.
pub fn has_avx2() -> bool {
    static AVX2: LazyLock<bool> = LazyLock::new(|| {
        #[cfg(target_arch = "x86_64")]
        {
            !scalar_forced() && std::arch::is_x86_feature_detected!("avx2")
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    });
    *AVX2
}

/// Whether NEON kernels may run: on aarch64 (where every CPU has NEON), unless the scalar ones
/// are forced.
pub fn has_neon() -> bool {
    static NEON: LazyLock<bool> = LazyLock::new(|| {
        #[cfg(target_arch = "aarch64")]
        {
            !scalar_forced() && std::arch::is_aarch64_feature_detected!("neon")
        }
        #[cfg(not(target_arch = "aarch64"))]
        {
            false
        }
    });
    *NEON
}

/// Whether SSSE3 kernels may run (as `has_avx2`).
pub fn has_ssse3() -> bool {
    static SSSE3: LazyLock<bool> = LazyLock::new(|| {
        #[cfg(target_arch = "x86_64")]
        {
            !scalar_forced() && std::arch::is_x86_feature_detected!("ssse3")
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    });
    *SSSE3
}
