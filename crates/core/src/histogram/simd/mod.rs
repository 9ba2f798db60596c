// SPDX-License-Identifier: MPL-2.0
// The histogram's kernels: the portable scalar set (`scalar`), which defines every result, and
// the vector sets of each architecture (`x86_64`: SSSE3 and AVX2; `aarch64`: NEON), tested
// against it. Which
// runs is chosen once, when a `Histogrammer` is made (`Kernels::detect`), never per row; with
// `NOVELTY_FORCE_SCALAR` set (`core::simd`) only the scalar set runs, so that a test run checks
// it end to end. A vector kernel does the pixels that fill its vectors and the scalar one
// finishes the row.
// On any other target the scalar set runs (and the compiler vectorises what it can of it).

#[cfg(target_arch = "aarch64")]
pub(crate) mod aarch64;
pub(crate) mod scalar;
#[cfg(target_arch = "x86_64")]
pub(crate) mod x86_64;

use crate::colour::YuvToRgb;
use crate::simd::Level;

/// The constants of `Binner::Multiply16` for each of R, G and B (each channel has its own
/// gain under a white balance), and of the bin index.
#[derive(Clone, Copy)]
pub struct Bin16 {
    pub mul: [u16; 3],
    pub shift: [u16; 3],
    pub saturated: [u16; 3],
    pub top: u16,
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
    /// V, U pairs (NV21).
    InterleavedVu(&'a [u8]),
}

/// Bytes at positions that repeat every 16 outputs, as the samples of every `step`-th pixel of
/// a row lie: output i reads `src[(i / 16) · advance + offsets[i % 16]]`. A block of 16 outputs
/// reads at most 256 bytes, so a vector kernel makes it by shuffles of 16-byte loads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Gather {
    offsets: [u8; 16],
    advance: usize,
    // 16-byte loads a block reads, and for load l the shuffle that puts its bytes in their
    // lanes (−128 clears a lane, as `pshufb` and `tbl` both read it).
    loads: usize,
    masks: [[i8; 16]; 16],
}

impl Gather {
    /// Output i reads byte `scale · ((i · step) >> shift) + offset`: every `step`-th pixel of
    /// a row whose samples cover 2^shift pixels each and lie `scale` bytes apart from byte
    /// `offset` on. `None` when a block of 16 would span more than 256 bytes, or `step` or
    /// `scale` is 0, or `shift` above 1 (the positions would not repeat every 16 outputs).
    pub fn strided(step: usize, shift: u32, scale: usize, offset: usize) -> Option<Self> {
        if step == 0 || scale == 0 || shift > 1 {
            return None;
        }
        let pos = |i: usize| scale * ((i * step) >> shift) + offset;
        let last = u8::try_from(pos(15)).ok()?;
        let offsets: [u8; 16] = std::array::from_fn(|i| pos(i) as u8);
        let loads = usize::from(last) / 16 + 1;
        let mut masks = [[-128i8; 16]; 16];
        for (lane, &o) in offsets.iter().enumerate() {
            masks[usize::from(o) / 16][lane] = (o % 16) as i8;
        }
        Some(Gather {
            offsets,
            advance: pos(16) - pos(0),
            loads,
            masks,
        })
    }

    /// Where output `i` reads.
    #[inline(always)]
    pub fn position(&self, i: usize) -> usize {
        i / 16 * self.advance + usize::from(self.offsets[i % 16])
    }

    /// Whole blocks of 16 outputs that `src` holds every load of and `out` has room for.
    #[cfg_attr(
        not(any(target_arch = "x86_64", target_arch = "aarch64")),
        allow(dead_code)
    )]
    fn blocks(&self, src: &[u8], out: &[u8]) -> usize {
        let span = 16 * self.loads;
        if src.len() < span {
            return 0;
        }
        ((src.len() - span) / self.advance + 1).min(out.len() / 16)
    }
}

/// How many whole blocks of `width` pixels the input rows (`lens`) and the three output planes
/// all hold.
#[cfg_attr(
    not(any(target_arch = "x86_64", target_arch = "aarch64")),
    allow(dead_code)
)]
fn blocks_of(lens: impl IntoIterator<Item = usize>, out: &[&mut [u8]; 3], width: usize) -> usize {
    lens.into_iter()
        .chain(out.iter().map(|o| o.len()))
        .min()
        .unwrap_or(0)
        / width
}

/// The kernels a histogrammer runs: those of one level (`core::simd`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Kernels {
    level: Level,
}

impl Kernels {
    /// The process's level: the fastest set this CPU runs, unless capped.
    pub fn detect() -> Self {
        Self::at(crate::simd::level())
    }

    /// The scalar set alone.
    pub fn scalar() -> Self {
        Self::at(Level::Scalar)
    }

    /// The set of `level`, which the CPU must run (`Level::supported`).
    pub fn at(level: Level) -> Self {
        assert!(level.supported(), "this CPU has no {}", level.name());
        Kernels { level }
    }

    pub fn level(&self) -> Level {
        self.level
    }

    /// Whether the AVX2 set runs (the counting loops are then compiled for it too).
    pub fn avx2(&self) -> bool {
        self.level.avx2()
    }

    /// Splits 3-byte pixels into three planes; `offsets` gives the byte of each plane within
    /// a pixel.
    pub fn deinterleave3(&self, row: &[u8], offsets: [usize; 3], [r, g, b]: [&mut [u8]; 3]) {
        #[allow(unused_mut)]
        let mut done = 0;
        #[cfg(target_arch = "x86_64")]
        {
            if self.level.avx2() {
                // SAFETY: `avx2` is set only when the CPU has AVX2.
                done = unsafe {
                    x86_64::deinterleave3_avx2(row, offsets, [&mut *r, &mut *g, &mut *b])
                };
            }
            if self.level.ssse3() {
                let planes = [&mut r[done..], &mut g[done..], &mut b[done..]];
                // SAFETY: `ssse3` is set only when the CPU has SSSE3.
                done += unsafe { x86_64::deinterleave3(&row[done * 3..], offsets, planes) };
            }
        }
        #[cfg(target_arch = "aarch64")]
        if self.level.neon() {
            // SAFETY: `neon` is set only when the CPU has NEON.
            done = unsafe { aarch64::deinterleave3(row, offsets, [&mut *r, &mut *g, &mut *b]) };
        }
        scalar::deinterleave3(row, offsets, [r, g, b], done);
    }

    /// `YuvToRgb::convert` of each pixel, one Y, U and V a pixel.
    pub fn yuv_to_rgb(&self, k: &YuvToRgb, yuv: [&[u8]; 3], [r, g, b]: [&mut [u8]; 3]) {
        #[allow(unused_mut)]
        let mut done = 0;
        #[cfg(target_arch = "x86_64")]
        if self.level.avx2() {
            // SAFETY: `avx2` is set only when the CPU has AVX2.
            done = unsafe { x86_64::yuv_to_rgb(k, yuv, [&mut *r, &mut *g, &mut *b]) };
        }
        #[cfg(target_arch = "aarch64")]
        if self.level.neon() {
            // SAFETY: `neon` is set only when the CPU has NEON.
            done = unsafe { aarch64::yuv_to_rgb(k, yuv, [&mut *r, &mut *g, &mut *b]) };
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
        if self.level.avx2() {
            // SAFETY: `avx2` is set only when the CPU has AVX2.
            let done = unsafe { x86_64::yuv420_to_rgb(k, y, chroma, [&mut *r, &mut *g, &mut *b]) };
            scalar::yuv420_to_rgb(k, y, chroma, [r, g, b], done);
            return Some(());
        }
        #[cfg(target_arch = "aarch64")]
        if self.level.neon() {
            // SAFETY: `neon` is set only when the CPU has NEON.
            let done = unsafe { aarch64::yuv420_to_rgb(k, y, chroma, [&mut *r, &mut *g, &mut *b]) };
            scalar::yuv420_to_rgb(k, y, chroma, [r, g, b], done);
            return Some(());
        }
        let _ = (k, y, chroma, r, g, b);
        None
    }

    /// `out[i] = src[gather.position(i)]` for every output.
    ///
    /// # Panics
    /// When a position is outside `src`.
    pub fn gather(&self, gather: &Gather, src: &[u8], out: &mut [u8]) {
        #[allow(unused_mut)]
        let mut done = 0;
        #[cfg(target_arch = "x86_64")]
        if self.level.ssse3() {
            // SAFETY: `ssse3` is set only when the CPU has SSSE3.
            done = unsafe { x86_64::gather(gather, src, out) };
        }
        #[cfg(target_arch = "aarch64")]
        if self.level.neon() {
            // SAFETY: `neon` is set only when the CPU has NEON.
            done = unsafe { aarch64::gather(gather, src, out) };
        }
        scalar::gather(gather, src, out, done);
    }

    /// The bin indices of blurred channel sums, as `Binner::Multiply16` bins them.
    pub fn bin16(&self, k: Bin16, channels: [&[u16]; 3], out: &mut [u16]) {
        #[allow(unused_mut)]
        let mut done = 0;
        #[cfg(target_arch = "x86_64")]
        if self.level.avx2() {
            // SAFETY: `avx2` is set only when the CPU has AVX2.
            done = unsafe { x86_64::bin16(k, channels, out) };
        }
        #[cfg(target_arch = "aarch64")]
        if self.level.neon() {
            // SAFETY: `neon` is set only when the CPU has NEON.
            done = unsafe { aarch64::bin16(k, channels, out) };
        }
        scalar::bin16(k, channels, out, done);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::colour::{YuvMatrix, YuvRange};
    use crate::histogram::binning::NOT_SATURATED;

    // Every kernel of the set this CPU runs against the scalar definitions (with the scalar
    // set forced, the scalar set against `YuvToRgb::convert`).
    #[test]
    fn the_yuv_conversion_is_the_scalar_one_for_every_sample() {
        let kernels = Kernels::detect();
        let ramp: Vec<u8> = (0..=255).collect();
        for matrix in [YuvMatrix::Bt601, YuvMatrix::Bt709, YuvMatrix::Bt2020] {
            for range in [YuvRange::Limited, YuvRange::Full] {
                let k = YuvToRgb::new(matrix, range);
                let mut out = [[0u8; 256]; 3];
                for u in 0..=255u8 {
                    for v in 0..=255u8 {
                        let (us, vs) = ([u; 256], [v; 256]);
                        let [r, g, b] = &mut out;
                        kernels.yuv_to_rgb(&k, [&ramp, &us, &vs], [r, g, b]);
                        for y in 0..=255u8 {
                            let got = [0, 1, 2].map(|c| out[c][usize::from(y)]);
                            assert_eq!(
                                got,
                                k.convert(y, u, v),
                                "{matrix:?} {range:?} ({y},{u},{v})"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn the_420_conversion_is_the_scalar_one_on_shared_chroma() {
        let kernels = Kernels::detect();
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut byte = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 24) as u8
        };
        for matrix in [YuvMatrix::Bt601, YuvMatrix::Bt709, YuvMatrix::Bt2020] {
            for range in [YuvRange::Limited, YuvRange::Full] {
                let k = YuvToRgb::new(matrix, range);
                for _ in 0..200 {
                    let y: Vec<u8> = (0..96).map(|_| byte()).collect();
                    let (u, v): (Vec<u8>, Vec<u8>) = (0..48).map(|_| (byte(), byte())).unzip();
                    let uv: Vec<u8> = u.iter().zip(&v).flat_map(|(&a, &b)| [a, b]).collect();
                    let expected: Vec<[u8; 3]> = (0..96)
                        .map(|x| k.convert(y[x], u[x / 2], v[x / 2]))
                        .collect();
                    let vu: Vec<u8> = u.iter().zip(&v).flat_map(|(&a, &b)| [b, a]).collect();
                    for chroma in [
                        Chroma420::Planar(&u, &v),
                        Chroma420::Interleaved(&uv),
                        Chroma420::InterleavedVu(&vu),
                    ] {
                        let mut out = [[0u8; 96]; 3];
                        let [r, g, b] = &mut out;
                        if kernels.yuv420_to_rgb(&k, &y, chroma, [r, g, b]).is_none() {
                            // This set spreads the chroma for `yuv_to_rgb`, tested above.
                            return;
                        }
                        for (x, want) in expected.iter().enumerate() {
                            assert_eq!(
                                [0, 1, 2].map(|c| out[c][x]),
                                *want,
                                "{matrix:?} {range:?} x {x}"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn deinterleave_and_binning_are_the_scalar_ones() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut word = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let scalar = Kernels::scalar();
        for width in [1usize, 15, 16, 33, 97, 200] {
            let row: Vec<u8> = (0..width * 3).map(|_| word() as u8).collect();
            let sums: Vec<Vec<u16>> = (0..3)
                .map(|_| (0..width).map(|_| (word() % 2296) as u16).collect())
                .collect();
            let planes = |k: &Kernels| {
                let mut out = [vec![0u8; width], vec![0u8; width], vec![0u8; width]];
                let [r, g, b] = &mut out;
                k.deinterleave3(&row, [2, 1, 0], [r, g, b]);
                out
            };
            let want = planes(&scalar);
            assert_eq!(want[0][0], row[2]);
            // Every level this CPU has: at SSSE3 its own kernels, at AVX2 AVX2's then SSSE3's
            // on what is left.
            for kernels in crate::simd::levels().map(Kernels::at) {
                assert_eq!(planes(&kernels), want, "{kernels:?} width {width}");
                // One constant for every channel, and a constant each (a white balance: one
                // channel with the saturated rule, the others without).
                for (mul, shift, saturated) in [
                    ([40_000u16; 3], [3u16; 3], [2295u16; 3]),
                    ([65_535; 3], [0; 3], [NOT_SATURATED; 3]),
                    (
                        [36_000, 40_000, 47_000],
                        [3, 3, 4],
                        [2295, NOT_SATURATED, NOT_SATURATED],
                    ),
                ] {
                    let k16 = Bin16 {
                        mul,
                        shift,
                        saturated,
                        top: 9,
                        gr: 100,
                        gg: 10,
                    };
                    let mut bins = [vec![0u16; width], vec![0u16; width]];
                    for (k, o) in [kernels, scalar].iter().zip(&mut bins) {
                        k.bin16(k16, [&sums[0], &sums[1], &sums[2]], o);
                    }
                    assert_eq!(bins[0], bins[1], "{kernels:?} width {width}");
                }
            }
        }
    }

    #[test]
    fn a_gather_reads_every_strided_sample_and_refuses_what_it_cannot_span() {
        let src: Vec<u8> = (0..1000u32).map(|i| (i * 7 + i / 256) as u8).collect();
        for kernels in crate::simd::levels().map(Kernels::at) {
            for step in 1..=16 {
                for shift in 0..=1 {
                    for scale in 1..=4 {
                        for offset in 0..4 {
                            let pos = |i: usize| scale * ((i * step) >> shift) + offset;
                            let Some(gather) = Gather::strided(step, shift, scale, offset) else {
                                assert!(pos(15) > 255, "{step} {shift} {scale} {offset}");
                                continue;
                            };
                            // Row lengths that end inside a block and on its last load.
                            for len in [1, 40, 255, 256, 700, 1000] {
                                let n = (0..).take_while(|&i| pos(i) < len).count();
                                let mut out = vec![0u8; n];
                                kernels.gather(&gather, &src[..len], &mut out);
                                let want: Vec<u8> = (0..n).map(|i| src[pos(i)]).collect();
                                assert_eq!(out, want, "{step} {shift} {scale} {offset} {len}");
                            }
                        }
                    }
                }
            }
        }
        assert!(Gather::strided(0, 0, 1, 0).is_none());
        assert!(Gather::strided(3, 2, 1, 0).is_none());
    }

    #[test]
    fn forcing_the_scalar_kernels_chooses_them() {
        if crate::simd::scalar_forced() {
            assert_eq!(Kernels::detect(), Kernels::scalar());
        }
        assert_eq!(Kernels::detect().level(), crate::simd::level());
        assert!(!Kernels::scalar().avx2());
    }
}
