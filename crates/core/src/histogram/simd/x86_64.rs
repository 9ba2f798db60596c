// SPDX-License-Identifier: MPL-2.0
// The histogram's kernels for x86-64: SSSE3 and AVX2. Each does what its namesake in `scalar`
// does to as many pixels as fill its vectors, and says how many that was; the scalar kernel
// finishes the row. Tests check every one against the scalar set.

use std::arch::x86_64::*;

use super::{Bin16, Chroma420, Gather, blocks_of};
use crate::colour::{YUV_SHIFT, YuvToRgb};
use crate::histogram::binning::NOT_SATURATED;

// For byte k of a 3-byte pixel: which of three 16-byte loads holds it for output lane i,
// as three pshufb masks (-128 clears the lane).
const fn masks(k: usize) -> [[i8; 16]; 3] {
    let mut m = [[-128i8; 16]; 3];
    let mut i = 0;
    while i < 16 {
        let src = 3 * i + k;
        m[src / 16][i] = (src % 16) as i8;
        i += 1;
    }
    m
}

const MASKS: [[[i8; 16]; 3]; 3] = [masks(0), masks(1), masks(2)];

/// Splits 3-byte pixels into three planes, 16 pixels at a time; `offsets` gives the byte
/// of each output plane within a pixel. Returns how many pixels it wrote.
#[target_feature(enable = "ssse3")]
pub fn deinterleave3(row: &[u8], offsets: [usize; 3], mut out: [&mut [u8]; 3]) -> usize {
    let blocks = (row.len() / 48).min(out.iter().map(|o| o.len() / 16).min().unwrap_or(0));
    let masks = offsets.map(|k| {
        // SAFETY: each mask is 16 bytes, read unaligned.
        MASKS[k].map(|m| unsafe { _mm_loadu_si128(m.as_ptr().cast()) })
    });
    for blk in 0..blocks {
        let src = &row[blk * 48..blk * 48 + 48];
        // SAFETY: `src` holds 48 bytes, read as three unaligned 16-byte loads.
        let v = unsafe {
            [
                _mm_loadu_si128(src.as_ptr().cast()),
                _mm_loadu_si128(src[16..].as_ptr().cast()),
                _mm_loadu_si128(src[32..].as_ptr().cast()),
            ]
        };
        for (plane, m) in out.iter_mut().zip(&masks) {
            let x = _mm_or_si128(
                _mm_or_si128(_mm_shuffle_epi8(v[0], m[0]), _mm_shuffle_epi8(v[1], m[1])),
                _mm_shuffle_epi8(v[2], m[2]),
            );
            let dst = &mut plane[blk * 16..blk * 16 + 16];
            // SAFETY: `dst` holds 16 bytes, written unaligned.
            unsafe { _mm_storeu_si128(dst.as_mut_ptr().cast(), x) };
        }
    }
    blocks * 16
}

/// `Kernels::gather` a block of 16 outputs at a time: each of the block's 16-byte loads
/// shuffled into the lanes it holds, the shuffles OR-ed. Returns how many outputs it wrote.
#[target_feature(enable = "ssse3")]
pub fn gather(gather: &Gather, src: &[u8], out: &mut [u8]) -> usize {
    // The loads of a block unrolled: a loop over them costs as much as they do.
    match gather.loads {
        1 => gather_loads::<1>(gather, src, out),
        2 => gather_loads::<2>(gather, src, out),
        3 => gather_loads::<3>(gather, src, out),
        4 => gather_loads::<4>(gather, src, out),
        5 => gather_loads::<5>(gather, src, out),
        6 => gather_loads::<6>(gather, src, out),
        7 => gather_loads::<7>(gather, src, out),
        8 => gather_loads::<8>(gather, src, out),
        _ => gather_loads::<16>(gather, src, out),
    }
}

/// `gather` of blocks of `L` loads (or, with `L` = 16, up to 16).
#[inline]
#[target_feature(enable = "ssse3")]
fn gather_loads<const L: usize>(gather: &Gather, src: &[u8], out: &mut [u8]) -> usize {
    let blocks = gather.blocks(src, out);
    let loads = gather.loads.min(L);
    // SAFETY: each mask is 16 bytes, read unaligned.
    let masks: [__m128i; L] =
        std::array::from_fn(|l| unsafe { _mm_loadu_si128(gather.masks[l].as_ptr().cast()) });
    for blk in 0..blocks {
        let block = &src[blk * gather.advance..blk * gather.advance + 16 * loads];
        let mut x = _mm_setzero_si128();
        for (load, mask) in block.as_chunks::<16>().0.iter().zip(&masks) {
            // SAFETY: `load` holds 16 bytes, read unaligned.
            let v = unsafe { _mm_loadu_si128(load.as_ptr().cast()) };
            x = _mm_or_si128(x, _mm_shuffle_epi8(v, *mask));
        }
        let dst = &mut out[blk * 16..blk * 16 + 16];
        // SAFETY: `dst` holds 16 bytes, written unaligned.
        unsafe { _mm_storeu_si128(dst.as_mut_ptr().cast(), x) };
    }
    blocks * 16
}

/// The high halves of the 16×16-bit products, as one `vpmulhuw`. The intrinsic is written
/// in the standard library as a widening multiply that the compiler here lowers to two
/// multiplies of 32-bit lanes and a pack, at twice the cost; the instruction is pure.
#[target_feature(enable = "avx2")]
#[inline]
fn mulhi_epu16(a: __m256i, b: __m256i) -> __m256i {
    let r: __m256i;
    // SAFETY: `vpmulhuw` reads two registers and writes a third, nothing else; callers are
    // AVX2 functions.
    unsafe {
        std::arch::asm!(
            "vpmulhuw {r}, {a}, {b}",
            r = lateout(ymm_reg) r,
            a = in(ymm_reg) a,
            b = in(ymm_reg) b,
            options(pure, nomem, nostack, preserves_flags),
        );
    }
    r
}

/// Bin indices of blurred channel sums as `Binner::Multiply16` gives them, 16 pixels at a
/// time (the compiler's own vectorisation widens the product to 32 bits). Returns how many
/// pixels it wrote.
#[target_feature(enable = "avx2")]
pub fn bin16(k: Bin16, channels: [&[u16]; 3], out: &mut [u16]) -> usize {
    if k.saturated == [NOT_SATURATED; 3] {
        bin16_with::<false>(k, channels, out)
    } else {
        bin16_with::<true>(k, channels, out)
    }
}

/// `bin16`, with (`SATURATED`) or without the rule that a saturated window bins to the top.
#[target_feature(enable = "avx2")]
fn bin16_with<const SATURATED: bool>(k: Bin16, [r, g, b]: [&[u16]; 3], out: &mut [u16]) -> usize {
    let blocks = r.len().min(g.len()).min(b.len()).min(out.len()) / 16;
    let mul = k.mul.map(|m| _mm256_set1_epi16(m as i16));
    let shift = k.shift.map(|s| _mm_cvtsi32_si128(i32::from(s)));
    let top = _mm256_set1_epi16(k.top as i16);
    let (gr, gg) = (
        _mm256_set1_epi16(k.gr as i16),
        _mm256_set1_epi16(k.gg as i16),
    );
    // A channel without the rule has NOT_SATURATED, which no sum equals.
    let saturated = k.saturated.map(|s| _mm256_set1_epi16(s as i16));
    let bin = |s: &[u16], c: usize| {
        // SAFETY: `s` holds 16 values, read unaligned.
        let v = unsafe { _mm256_loadu_si256(s.as_ptr().cast()) };
        let b = _mm256_min_epu16(_mm256_srl_epi16(mulhi_epu16(v, mul[c]), shift[c]), top);
        if SATURATED {
            // All ones where the window is saturated: the top bin there.
            let at_top = _mm256_and_si256(_mm256_cmpeq_epi16(v, saturated[c]), top);
            _mm256_max_epu16(b, at_top)
        } else {
            b
        }
    };
    for blk in 0..blocks {
        let at = blk * 16..blk * 16 + 16;
        let idx = _mm256_add_epi16(
            _mm256_add_epi16(
                _mm256_mullo_epi16(bin(&r[at.clone()], 0), gr),
                _mm256_mullo_epi16(bin(&g[at.clone()], 1), gg),
            ),
            bin(&b[at.clone()], 2),
        );
        // SAFETY: `out[at]` holds 16 values, written unaligned.
        unsafe { _mm256_storeu_si256(out[at].as_mut_ptr().cast(), idx) };
    }
    blocks * 16
}

/// The constants of `YuvToRgb` in every lane.
#[derive(Clone, Copy)]
struct Yuv {
    y_offset: __m256i,
    y_gain: __m256i,
    r_v: __m256i,
    g_u: __m256i,
    g_v: __m256i,
    b_u: __m256i,
    half: __m256i,
    c128: __m256i,
}

impl Yuv {
    #[target_feature(enable = "avx2")]
    fn new(k: &YuvToRgb) -> Self {
        let c = |x: i16| _mm256_set1_epi16(x);
        Yuv {
            y_offset: c(k.y_offset),
            y_gain: c(k.y_gain),
            r_v: c(k.r_from_v),
            g_u: c(k.g_from_u),
            g_v: c(k.g_from_v),
            b_u: c(k.b_from_u),
            half: c(1 << (YUV_SHIFT - 1)),
            c128: c(128),
        }
    }

    /// `YuvToRgb::luma_term` of 16 samples.
    #[target_feature(enable = "avx2")]
    fn luma(&self, y: __m256i) -> __m256i {
        _mm256_mulhrs_epi16(
            _mm256_slli_epi16::<7>(_mm256_sub_epi16(y, self.y_offset)),
            self.y_gain,
        )
    }

    /// `YuvToRgb::chroma_terms` of 16 samples, the green one not negated.
    #[target_feature(enable = "avx2")]
    fn chroma(&self, u: __m256i, v: __m256i) -> [__m256i; 3] {
        let cu = _mm256_slli_epi16::<8>(_mm256_sub_epi16(u, self.c128));
        let cv = _mm256_slli_epi16::<8>(_mm256_sub_epi16(v, self.c128));
        [
            _mm256_mulhrs_epi16(cv, self.r_v),
            _mm256_add_epi16(
                _mm256_mulhrs_epi16(cu, self.g_u),
                _mm256_mulhrs_epi16(cv, self.g_v),
            ),
            _mm256_mulhrs_epi16(cu, self.b_u),
        ]
    }

    /// `YuvToRgb::finish` of the three sums, with saturation: a sum past the 16-bit range
    /// is over 255 anyway, and packing clamps.
    #[target_feature(enable = "avx2")]
    fn rgb(&self, l: __m256i, [cr, cg, cb]: [__m256i; 3]) -> [__m256i; 3] {
        let finish = |t| _mm256_srai_epi16::<{ YUV_SHIFT as i32 }>(_mm256_adds_epi16(t, self.half));
        [
            finish(_mm256_adds_epi16(l, cr)),
            finish(_mm256_subs_epi16(l, cg)),
            finish(_mm256_adds_epi16(l, cb)),
        ]
    }
}

/// 32 bytes as two vectors of 16 words.
#[target_feature(enable = "avx2")]
fn widen(s: &[u8]) -> [__m256i; 2] {
    // SAFETY: `s` holds 32 bytes, read unaligned.
    let x = unsafe { _mm256_loadu_si256(s[..32].as_ptr().cast()) };
    [
        _mm256_cvtepu8_epi16(_mm256_castsi256_si128(x)),
        _mm256_cvtepu8_epi16(_mm256_extracti128_si256::<1>(x)),
    ]
}

/// Writes 32 pixels of each plane, from two vectors of 16 words each.
#[target_feature(enable = "avx2")]
fn store_rgb(out: &mut [&mut [u8]; 3], at: usize, [lo, hi]: [[__m256i; 3]; 2]) {
    for (c, plane) in out.iter_mut().enumerate() {
        // Packing works per 128-bit half: put the four 8-byte groups back in order.
        let bytes = _mm256_permute4x64_epi64::<0xD8>(_mm256_packus_epi16(lo[c], hi[c]));
        // SAFETY: `plane[at..at + 32]` holds 32 bytes, written unaligned.
        unsafe { _mm256_storeu_si256(plane[at..at + 32].as_mut_ptr().cast(), bytes) };
    }
}

/// `YuvToRgb::convert` of 32 pixels at a time, one U and V per pixel, in 16-bit lanes: the
/// terms of the scalar code. Returns how many pixels it wrote.
#[target_feature(enable = "avx2")]
pub fn yuv_to_rgb(k: &YuvToRgb, [y, u, v]: [&[u8]; 3], mut out: [&mut [u8]; 3]) -> usize {
    let blocks = blocks_of([y.len(), u.len(), v.len()], &out, 32);
    let k = Yuv::new(k);
    for at in (0..blocks).map(|b| b * 32) {
        let (ys, us, vs) = (widen(&y[at..]), widen(&u[at..]), widen(&v[at..]));
        let half = |h: usize| k.rgb(k.luma(ys[h]), k.chroma(us[h], vs[h]));
        store_rgb(&mut out, at, [half(0), half(1)]);
    }
    blocks * 32
}

/// As `yuv_to_rgb`, from a luma row and its 4:2:0 chroma row: the chroma terms are
/// formed once for the two pixels that share them.
#[target_feature(enable = "avx2")]
pub fn yuv420_to_rgb(k: &YuvToRgb, y: &[u8], chroma: Chroma420, mut out: [&mut [u8]; 3]) -> usize {
    let chroma_pixels = match chroma {
        Chroma420::Planar(u, v) => 2 * u.len().min(v.len()),
        Chroma420::Interleaved(uv) | Chroma420::InterleavedVu(uv) => uv.len(),
    };
    let blocks = blocks_of([y.len(), chroma_pixels], &out, 32);
    let k = Yuv::new(k);
    let low_byte = _mm256_set1_epi16(0xFF);
    for at in (0..blocks).map(|b| b * 32) {
        // The 16 U and V of these 32 pixels, as words.
        let (u, v) = match chroma {
            Chroma420::Planar(u, v) => {
                let c = at / 2;
                // SAFETY: `u[c..]` and `v[c..]` hold 16 bytes each, read unaligned.
                let load = |s: &[u8]| unsafe { _mm_loadu_si128(s[c..c + 16].as_ptr().cast()) };
                (_mm256_cvtepu8_epi16(load(u)), _mm256_cvtepu8_epi16(load(v)))
            }
            Chroma420::Interleaved(uv) => {
                // SAFETY: `uv[at..]` holds 32 bytes, read unaligned.
                let w = unsafe { _mm256_loadu_si256(uv[at..at + 32].as_ptr().cast()) };
                (_mm256_and_si256(w, low_byte), _mm256_srli_epi16::<8>(w))
            }
            Chroma420::InterleavedVu(vu) => {
                // SAFETY: `vu[at..]` holds 32 bytes, read unaligned.
                let w = unsafe { _mm256_loadu_si256(vu[at..at + 32].as_ptr().cast()) };
                (_mm256_srli_epi16::<8>(w), _mm256_and_si256(w, low_byte))
            }
        };
        // Each term twice, in pixel order: words 0–7 doubled for the first 16 pixels,
        // 8–15 for the next (unpacking works per 128-bit half).
        let twice = |t: __m256i| {
            let (a, b) = (_mm256_unpacklo_epi16(t, t), _mm256_unpackhi_epi16(t, t));
            [
                _mm256_permute2x128_si256::<0x20>(a, b),
                _mm256_permute2x128_si256::<0x31>(a, b),
            ]
        };
        let [cr, cg, cb] = k.chroma(u, v).map(twice);
        let ys = widen(&y[at..]);
        let half = |h: usize| k.rgb(k.luma(ys[h]), [cr[h], cg[h], cb[h]]);
        store_rgb(&mut out, at, [half(0), half(1)]);
    }
    blocks * 32
}

/// As `deinterleave3`, 32 pixels at a time: each 256-bit register holds two blocks of 16
/// pixels, one per 128-bit half, which the same in-lane shuffles split.
#[target_feature(enable = "avx2")]
pub fn deinterleave3_avx2(row: &[u8], offsets: [usize; 3], mut out: [&mut [u8]; 3]) -> usize {
    let blocks = (row.len() / 96).min(out.iter().map(|o| o.len() / 32).min().unwrap_or(0));
    let masks = offsets.map(|k| {
        // SAFETY: each mask is 16 bytes, read unaligned.
        MASKS[k].map(|m| _mm256_broadcastsi128_si256(unsafe { _mm_loadu_si128(m.as_ptr().cast()) }))
    });
    for blk in 0..blocks {
        let src = &row[blk * 96..blk * 96 + 96];
        // SAFETY: `src` holds 96 bytes, read as six unaligned 16-byte loads.
        let v = std::array::from_fn::<_, 3, _>(|j| unsafe {
            let lo = _mm_loadu_si128(src[16 * j..].as_ptr().cast());
            let hi = _mm_loadu_si128(src[48 + 16 * j..].as_ptr().cast());
            _mm256_inserti128_si256::<1>(_mm256_castsi128_si256(lo), hi)
        });
        for (plane, m) in out.iter_mut().zip(&masks) {
            let x = _mm256_or_si256(
                _mm256_or_si256(
                    _mm256_shuffle_epi8(v[0], m[0]),
                    _mm256_shuffle_epi8(v[1], m[1]),
                ),
                _mm256_shuffle_epi8(v[2], m[2]),
            );
            let dst = &mut plane[blk * 32..blk * 32 + 32];
            // SAFETY: `dst` holds 32 bytes, written unaligned.
            unsafe { _mm256_storeu_si256(dst.as_mut_ptr().cast(), x) };
        }
    }
    blocks * 32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::colour::{YuvMatrix, YuvRange};

    // What each kernel gives is checked in `simd`'s tests, through the set a CPU runs; here,
    // that each does every pixel that fills its vectors (the scalar tail would hide one that
    // did none).
    #[test]
    fn each_kernel_does_its_whole_vectors() {
        if !crate::simd::Level::Avx2.supported() {
            return;
        }
        let k = YuvToRgb::new(YuvMatrix::Bt601, YuvRange::Limited);
        let (src, uv) = ([7u8; 300], [128u8; 50]);
        let mut out = [[0u8; 100]; 3];
        let [r, g, b] = &mut out;
        // SAFETY: the CPU has AVX2 and SSSE3, checked above.
        unsafe {
            assert_eq!(
                deinterleave3(&src, [2, 1, 0], [&mut *r, &mut *g, &mut *b]),
                96
            );
            assert_eq!(
                deinterleave3_avx2(&src, [2, 1, 0], [&mut *r, &mut *g, &mut *b]),
                96
            );
            assert_eq!(
                yuv_to_rgb(&k, [&src, &src, &src], [&mut *r, &mut *g, &mut *b]),
                96
            );
            let planar = Chroma420::Planar(&uv, &uv);
            assert_eq!(
                yuv420_to_rgb(&k, &src, planar, [&mut *r, &mut *g, &mut *b]),
                96
            );
        }
        let sums = [100u16; 40];
        let mut bins = [0u16; 40];
        let k16 = Bin16 {
            mul: [40_000; 3],
            shift: [3; 3],
            saturated: [2295; 3],
            top: 9,
            gr: 100,
            gg: 10,
        };
        // SAFETY: the CPU has AVX2, checked above.
        assert_eq!(unsafe { bin16(k16, [&sums, &sums, &sums], &mut bins) }, 32);
    }
}
