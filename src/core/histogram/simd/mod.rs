// SPDX-License-Identifier: MPL-2.0
// The histogram's kernels: the portable scalar set (`scalar`), which defines every result, and
// the vector sets of each architecture (`x86_64`: SSSE3 and AVX2), tested against it. Which
// runs is chosen once, when a `Histogrammer` is made (`Kernels::detect`), never per row; with
// `NOVELTY_FORCE_SCALAR` set (`core::simd`) only the scalar set runs, so that a test run checks
// it end to end. A vector kernel does the pixels that fill its vectors and the scalar one
// finishes the row.
//
// There is no aarch64 set yet: on every target but x86-64 the scalar set runs (and the
// compiler vectorises what it can of it).

pub(crate) mod scalar;
#[cfg(target_arch = "x86_64")]
pub(crate) mod x86_64;

use crate::core::colour::YuvToRgb;

/// The constants of `Binner::Multiply16` and of the bin index.
#[derive(Clone, Copy)]
pub struct Bin16 {
    pub mul: u16,
    pub shift: u16,
    pub top: u16,
    pub saturated: u16,
    pub gr: u16,
    pub gg: u16,
}

/// The chroma of a 4:2:0 row: one U and V for every two pixels.
#[derive(Clone, Copy)]
pub enum Chroma420<'a> {
    /// U and V rows (I420).
    Planar(&'a [u8], &'a [u8]),
    /// U, V pairs (NV12).
    Interleaved(&'a [u8]),
}

/// The kernels a histogrammer runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Kernels {
    avx2: bool,
    ssse3: bool,
}

impl Kernels {
    /// The fastest set this CPU runs, unless the scalar one is forced.
    pub fn detect() -> Self {
        Kernels {
            avx2: crate::core::simd::has_avx2(),
            ssse3: crate::core::simd::has_ssse3(),
        }
    }

    /// The scalar set alone.
    pub fn scalar() -> Self {
        Kernels {
            avx2: false,
            ssse3: false,
        }
    }

    /// Whether the AVX2 set runs (the counting loops are then compiled for it too).
    pub fn avx2(&self) -> bool {
        self.avx2
    }

    /// Splits 3-byte pixels into three planes; `offsets` gives the byte of each plane within
    /// a pixel.
    pub fn deinterleave3(&self, row: &[u8], offsets: [usize; 3], [r, g, b]: [&mut [u8]; 3]) {
        #[allow(unused_mut)]
        let mut done = 0;
        #[cfg(target_arch = "x86_64")]
        {
            if self.avx2 {
                // SAFETY: `avx2` is set only when the CPU has AVX2.
                done = unsafe {
                    x86_64::deinterleave3_avx2(row, offsets, [&mut *r, &mut *g, &mut *b])
                };
            }
            if self.ssse3 {
                let planes = [&mut r[done..], &mut g[done..], &mut b[done..]];
                // SAFETY: `ssse3` is set only when the CPU has SSSE3.
                done += unsafe { x86_64::deinterleave3(&row[done * 3..], offsets, planes) };
            }
        }
        scalar::deinterleave3(row, offsets, [r, g, b], done);
    }

    /// `YuvToRgb::convert` of each pixel, one Y, U and V a pixel.
    pub fn yuv_to_rgb(&self, k: &YuvToRgb, yuv: [&[u8]; 3], [r, g, b]: [&mut [u8]; 3]) {
        #[allow(unused_mut)]
        let mut done = 0;
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only when the CPU has AVX2.
            done = unsafe { x86_64::yuv_to_rgb(k, yuv, [&mut *r, &mut *g, &mut *b]) };
        }
        scalar::yuv_to_rgb(k, yuv, [r, g, b], done);
    }

    /// `YuvToRgb::convert` of each pixel of a luma row and its 4:2:0 chroma; `None` when this
    /// set has no kernel for it (the caller spreads the chroma and uses `yuv_to_rgb`).
    pub fn yuv420_to_rgb(
        &self,
        k: &YuvToRgb,
        y: &[u8],
        chroma: Chroma420,
        [r, g, b]: [&mut [u8]; 3],
    ) -> Option<()> {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only when the CPU has AVX2.
            let done = unsafe { x86_64::yuv420_to_rgb(k, y, chroma, [&mut *r, &mut *g, &mut *b]) };
            scalar::yuv420_to_rgb(k, y, chroma, [r, g, b], done);
            return Some(());
        }
        let _ = (k, y, chroma, r, g, b);
        None
    }

    /// The bin indices of blurred channel sums, as `Binner::Multiply16` bins them.
    pub fn bin16(&self, k: Bin16, channels: [&[u16]; 3], out: &mut [u16]) {
        #[allow(unused_mut)]
        let mut done = 0;
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only when the CPU has AVX2.
            done = unsafe { x86_64::bin16(k, channels, out) };
        }
        scalar::bin16(k, channels, out, done);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forcing_the_scalar_kernels_chooses_them() {
        if crate::core::simd::scalar_forced() {
            assert_eq!(Kernels::detect(), Kernels::scalar());
            assert!(!crate::core::simd::has_avx2());
        }
        assert!(!Kernels::scalar().avx2());
    }
}
