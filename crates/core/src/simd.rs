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

/// Asks the CPU to bring the memory of `data` into its caches, without waiting for it: for
/// data read soon after and likely evicted since it was last read (the decoder between two
/// frames reads several times the caches' size). Only a hint: it never faults, and changes no
/// result. Nothing on CPUs other than x86-64 and aarch64.
#[inline(always)]
pub fn prefetch<T>(data: &[T]) {
    const LINE: usize = 64;
    let start = data.as_ptr().cast::<u8>();
    // From the line the data starts in to the one it ends in.
    let skew = start as usize % LINE;
    let (start, bytes) = (start.wrapping_sub(skew), skew + std::mem::size_of_val(data));
    let mut offset = 0;
    while offset < bytes {
        let at = start.wrapping_add(offset);
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a prefetch reads nothing and may name any address.
        unsafe {
            std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(at.cast());
        }
        #[cfg(target_arch = "aarch64")]
        // SAFETY: as above; `prfm` only hints.
        unsafe {
            std::arch::asm!(
                "prfm pldl1keep, [{0}]",
                in(reg) at,
                options(nostack, preserves_flags, readonly)
            );
        }
        #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
        let _ = at;
        offset += LINE;
    }
}
