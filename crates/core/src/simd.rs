// SPDX-License-Identifier: MPL-2.0
// The one vector dispatch: which instruction-set level the kernels run at, decided once per
// process. The level is the CPU's best, capped by `NOVELTY_SIMD` (a level's name: `scalar`,
// `ssse3`, `avx2`, `neon`) or by `NOVELTY_FORCE_SCALAR` (set to anything but 0), which keep
// the kernels on the portable scalar code that defines their results, so that a test run can
// check that code end to end on a machine whose vector code would otherwise always be taken.
// Every kernel asks this module, and nothing else asks the CPU.
//
// Most kernels are their scalar definition compiled once more for AVX2 (`#[target_feature]`),
// where the compiler's wider vectors pay; on aarch64 NEON is the baseline every build is
// compiled with, so that definition is already NEON's and has no second copy. The kernels
// written with intrinsics (the histogram's, the held bins') are under a `simd/` of their area
// beside their scalar definition, and tested against it at every level the CPU has.

use std::sync::LazyLock;

/// The environment variable that forces the scalar kernels.
pub const FORCE_SCALAR_VARIABLE: &str = "NOVELTY_FORCE_SCALAR";
/// The environment variable that caps the level by its name.
pub const LEVEL_VARIABLE: &str = "NOVELTY_SIMD";

/// An instruction-set level, ordered: on x86-64 each includes the ones before it (AVX2 CPUs
/// have SSSE3); NEON is aarch64's.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    Scalar,
    Ssse3,
    Avx2,
    Neon,
}

impl Level {
    pub const ALL: [Level; 4] = [Level::Scalar, Level::Ssse3, Level::Avx2, Level::Neon];

    pub fn name(self) -> &'static str {
        match self {
            Level::Scalar => "scalar",
            Level::Ssse3 => "ssse3",
            Level::Avx2 => "avx2",
            Level::Neon => "neon",
        }
    }

    pub fn from_name(name: &str) -> Option<Level> {
        Level::ALL
            .into_iter()
            .find(|l| l.name().eq_ignore_ascii_case(name.trim()))
    }

    /// Whether this CPU runs the level's instructions.
    pub fn supported(self) -> bool {
        match self {
            Level::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Level::Ssse3 => std::arch::is_x86_feature_detected!("ssse3"),
            #[cfg(target_arch = "x86_64")]
            Level::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("ssse3")
            }
            #[cfg(target_arch = "aarch64")]
            Level::Neon => std::arch::is_aarch64_feature_detected!("neon"),
            #[allow(unreachable_patterns)]
            _ => false,
        }
    }

    /// The best level this CPU runs at or below `cap`.
    pub fn best_within(cap: Level) -> Level {
        Level::ALL
            .into_iter()
            .rev()
            .find(|&l| l <= cap && l.supported())
            .unwrap_or(Level::Scalar)
    }

    /// Whether the AVX2 kernels run at this level.
    pub fn avx2(self) -> bool {
        self == Level::Avx2
    }

    /// Whether the SSSE3 kernels run at this level (AVX2's includes them).
    pub fn ssse3(self) -> bool {
        matches!(self, Level::Ssse3 | Level::Avx2)
    }

    /// Whether the NEON kernels run at this level.
    pub fn neon(self) -> bool {
        self == Level::Neon
    }
}

/// The cap the environment sets: `NOVELTY_FORCE_SCALAR`, then `NOVELTY_SIMD`; none when
/// neither is set. An unknown name caps nothing, and says so once.
fn cap() -> Option<Level> {
    static CAP: LazyLock<Option<Level>> = LazyLock::new(|| {
        if std::env::var_os(FORCE_SCALAR_VARIABLE).is_some_and(|v| v != "0" && !v.is_empty()) {
            return Some(Level::Scalar);
        }
        let name = std::env::var(LEVEL_VARIABLE).ok()?;
        let level = Level::from_name(&name);
        if level.is_none() {
            eprintln!(
                "{LEVEL_VARIABLE}={name:?} is no level (scalar, ssse3, avx2, neon): the CPU's \
                 best is used"
            );
        }
        level
    });
    *CAP
}

/// The level every kernel of this process runs at.
pub fn level() -> Level {
    static LEVEL: LazyLock<Level> =
        LazyLock::new(|| Level::best_within(cap().unwrap_or(Level::Neon)));
    *LEVEL
}

/// Whether the environment forces the scalar kernels.
pub fn scalar_forced() -> bool {
    cap() == Some(Level::Scalar)
}

/// Every level this process may run, lowest first, up to `level()`: what the kernels' tests
/// hold to the scalar definition.
pub fn levels() -> impl Iterator<Item = Level> {
    Level::ALL
        .into_iter()
        .filter(|&l| l <= level() && l.supported())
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_levels_are_ordered_named_and_capped() {
        assert!(Level::Scalar < Level::Ssse3 && Level::Ssse3 < Level::Avx2);
        for l in Level::ALL {
            assert_eq!(Level::from_name(l.name()), Some(l));
        }
        assert_eq!(Level::from_name(" AVX2 "), Some(Level::Avx2));
        assert_eq!(Level::from_name("sse9"), None);
        assert!(Level::Scalar.supported());
        assert_eq!(Level::best_within(Level::Scalar), Level::Scalar);
        // A cap of another architecture's level falls to one this CPU has.
        #[cfg(target_arch = "aarch64")]
        assert_eq!(Level::best_within(Level::Avx2), Level::Scalar);
        assert!(Level::best_within(Level::Neon).supported());
        let levels: Vec<Level> = levels().collect();
        assert_eq!(levels.first(), Some(&Level::Scalar));
        assert_eq!(levels.last(), Some(&level()));
        if scalar_forced() {
            assert_eq!(level(), Level::Scalar);
        }
        assert!(Level::Avx2.ssse3() && !Level::Scalar.ssse3() && !Level::Neon.avx2());
    }
}
