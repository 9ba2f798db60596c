// SPDX-License-Identifier: MPL-2.0
// The histogram's kernels for aarch64: NEON, which every aarch64 CPU has. Each does what its
// namesake in `scalar` does to as many pixels as fill its vectors, and says how many that was;
// the scalar kernel finishes the row. The tests of `simd` check every one against the scalar
// set (on aarch64, or under qemu-aarch64).
//
// The x86-64 set's terms map one to one: `vqrdmulhq_s16` is `_mm_mulhrs_epi16` (they differ
// only for −32768 × −32768, which no coefficient is), `vqmovun_s16` is `packus`, and a
// structured load (`vld3q_u8`) splits 3-byte pixels without shuffles.

use std::arch::aarch64::*;

use super::{Bin16, Chroma420, Gather, blocks_of};
use crate::colour::{YUV_SHIFT, YuvToRgb};

/// Splits 3-byte pixels into three planes, 16 pixels at a time; `offsets` gives the byte of
/// each output plane within a pixel. Returns how many pixels it wrote.
#[target_feature(enable = "neon")]
pub fn deinterleave3(row: &[u8], offsets: [usize; 3], mut out: [&mut [u8]; 3]) -> usize {
    let blocks = (row.len() / 48).min(out.iter().map(|o| o.len() / 16).min().unwrap_or(0));
    for blk in 0..blocks {
        let src = &row[blk * 48..blk * 48 + 48];
        // SAFETY: `src` holds 48 bytes.
        let v = unsafe { vld3q_u8(src.as_ptr()) };
        let bytes = [v.0, v.1, v.2];
        for (plane, &k) in out.iter_mut().zip(&offsets) {
            let dst = &mut plane[blk * 16..blk * 16 + 16];
            // SAFETY: `dst` holds 16 bytes.
            unsafe { vst1q_u8(dst.as_mut_ptr(), bytes[k]) };
        }
    }
    blocks * 16
}

/// `Kernels::gather` a block of 16 outputs at a time: each of the block's 16-byte loads
/// looked up (`tbl`, which clears a lane whose index is −128, as `pshufb` does) into the
/// lanes it holds, the lookups OR-ed. Returns how many outputs it wrote.
#[target_feature(enable = "neon")]
pub fn gather(gather: &Gather, src: &[u8], out: &mut [u8]) -> usize {
    let blocks = gather.blocks(src, out);
    // SAFETY: each mask is 16 bytes.
    let masks = gather.masks.map(|m| unsafe { vld1q_u8(m.as_ptr().cast()) });
    for blk in 0..blocks {
        let block = &src[blk * gather.advance..blk * gather.advance + 16 * gather.loads];
        let mut x = vdupq_n_u8(0);
        for (load, &mask) in block.chunks_exact(16).zip(&masks) {
            // SAFETY: `load` holds 16 bytes.
            let v = unsafe { vld1q_u8(load.as_ptr()) };
            x = vorrq_u8(x, vqtbl1q_u8(v, mask));
        }
        let dst = &mut out[blk * 16..blk * 16 + 16];
        // SAFETY: `dst` holds 16 bytes.
        unsafe { vst1q_u8(dst.as_mut_ptr(), x) };
    }
    blocks * 16
}

/// Bin indices of blurred channel sums as `Binner::Multiply16` gives them, 8 pixels at a
/// time. Returns how many pixels it wrote.
#[target_feature(enable = "neon")]
pub fn bin16(k: Bin16, [r, g, b]: [&[u16]; 3], out: &mut [u16]) -> usize {
    let blocks = [r.len(), g.len(), b.len(), out.len()]
        .into_iter()
        .min()
        .unwrap_or(0)
        / 8;
    let mul = k.mul.map(|m| vdupq_n_u16(m));
    // A negative count shifts right.
    let shift = k.shift.map(|s| vdupq_n_s16(-(s as i16)));
    let top = vdupq_n_u16(k.top);
    // A channel without the rule has NOT_SATURATED, which no sum equals.
    let saturated = k.saturated.map(|s| vdupq_n_u16(s));
    let (gr, gg) = (vdupq_n_u16(k.gr), vdupq_n_u16(k.gg));
    let bin = |s: &[u16], c: usize| {
        // SAFETY: `s` holds 8 values.
        let v = unsafe { vld1q_u16(s.as_ptr()) };
        // The high halves of the 32-bit products.
        let lo = vmull_u16(vget_low_u16(v), vget_low_u16(mul[c]));
        let hi = vmull_high_u16(v, mul[c]);
        let p = vuzp2q_u16(vreinterpretq_u16_u32(lo), vreinterpretq_u16_u32(hi));
        let b = vminq_u16(vshlq_u16(p, shift[c]), top);
        // All ones where the window is saturated: the top bin there.
        vmaxq_u16(b, vandq_u16(vceqq_u16(v, saturated[c]), top))
    };
    for blk in 0..blocks {
        let at = blk * 8..blk * 8 + 8;
        let idx = vaddq_u16(
            vaddq_u16(
                vmulq_u16(bin(&r[at.clone()], 0), gr),
                vmulq_u16(bin(&g[at.clone()], 1), gg),
            ),
            bin(&b[at.clone()], 2),
        );
        // SAFETY: `out[at]` holds 8 values.
        unsafe { vst1q_u16(out[at].as_mut_ptr(), idx) };
    }
    blocks * 8
}

/// The constants of `YuvToRgb` in every lane.
#[derive(Clone, Copy)]
struct Yuv {
    y_offset: int16x8_t,
    y_gain: int16x8_t,
    r_v: int16x8_t,
    g_u: int16x8_t,
    g_v: int16x8_t,
    b_u: int16x8_t,
    half: int16x8_t,
    c128: int16x8_t,
}

impl Yuv {
    #[target_feature(enable = "neon")]
    fn new(k: &YuvToRgb) -> Self {
        let c = |x: i16| vdupq_n_s16(x);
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

    /// `YuvToRgb::luma_term` of 8 samples.
    #[target_feature(enable = "neon")]
    fn luma(&self, y: int16x8_t) -> int16x8_t {
        vqrdmulhq_s16(vshlq_n_s16::<7>(vsubq_s16(y, self.y_offset)), self.y_gain)
    }

    /// `YuvToRgb::chroma_terms` of 8 samples, the green one not negated.
    #[target_feature(enable = "neon")]
    fn chroma(&self, u: int16x8_t, v: int16x8_t) -> [int16x8_t; 3] {
        let cu = vshlq_n_s16::<8>(vsubq_s16(u, self.c128));
        let cv = vshlq_n_s16::<8>(vsubq_s16(v, self.c128));
        [
            vqrdmulhq_s16(cv, self.r_v),
            vaddq_s16(vqrdmulhq_s16(cu, self.g_u), vqrdmulhq_s16(cv, self.g_v)),
            vqrdmulhq_s16(cu, self.b_u),
        ]
    }

    /// `YuvToRgb::finish` of the three sums, with saturation: a sum past the 16-bit range
    /// is over 255 anyway, and narrowing clamps.
    #[target_feature(enable = "neon")]
    fn rgb(&self, l: int16x8_t, [cr, cg, cb]: [int16x8_t; 3]) -> [int16x8_t; 3] {
        let finish = |t| vshrq_n_s16::<{ YUV_SHIFT as i32 }>(vqaddq_s16(t, self.half));
        [
            finish(vqaddq_s16(l, cr)),
            finish(vqsubq_s16(l, cg)),
            finish(vqaddq_s16(l, cb)),
        ]
    }
}

/// 16 bytes as two vectors of 8 words.
#[target_feature(enable = "neon")]
fn widen(s: &[u8]) -> [int16x8_t; 2] {
    // SAFETY: `s` holds 16 bytes.
    let x = unsafe { vld1q_u8(s[..16].as_ptr()) };
    [
        vreinterpretq_s16_u16(vmovl_u8(vget_low_u8(x))),
        vreinterpretq_s16_u16(vmovl_high_u8(x)),
    ]
}

/// 8 bytes as a vector of 8 words.
#[target_feature(enable = "neon")]
fn widen8(x: uint8x8_t) -> int16x8_t {
    vreinterpretq_s16_u16(vmovl_u8(x))
}

/// Writes 16 pixels of each plane, from two vectors of 8 words each.
#[target_feature(enable = "neon")]
fn store_rgb(out: &mut [&mut [u8]; 3], at: usize, [lo, hi]: [[int16x8_t; 3]; 2]) {
    for (c, plane) in out.iter_mut().enumerate() {
        let bytes = vqmovun_high_s16(vqmovun_s16(lo[c]), hi[c]);
        // SAFETY: `plane[at..at + 16]` holds 16 bytes.
        unsafe { vst1q_u8(plane[at..at + 16].as_mut_ptr(), bytes) };
    }
}

/// `YuvToRgb::convert` of 16 pixels at a time, one U and V per pixel, in 16-bit lanes: the
/// terms of the scalar code. Returns how many pixels it wrote.
#[target_feature(enable = "neon")]
pub fn yuv_to_rgb(k: &YuvToRgb, [y, u, v]: [&[u8]; 3], mut out: [&mut [u8]; 3]) -> usize {
    let blocks = blocks_of([y.len(), u.len(), v.len()], &out, 16);
    let k = Yuv::new(k);
    for at in (0..blocks).map(|b| b * 16) {
        let (ys, us, vs) = (widen(&y[at..]), widen(&u[at..]), widen(&v[at..]));
        let half = |h: usize| k.rgb(k.luma(ys[h]), k.chroma(us[h], vs[h]));
        store_rgb(&mut out, at, [half(0), half(1)]);
    }
    blocks * 16
}

/// As `yuv_to_rgb`, from a luma row and its 4:2:0 chroma row: the chroma terms are
/// formed once for the two pixels that share them.
#[target_feature(enable = "neon")]
pub fn yuv420_to_rgb(k: &YuvToRgb, y: &[u8], chroma: Chroma420, mut out: [&mut [u8]; 3]) -> usize {
    let chroma_pixels = match chroma {
        Chroma420::Planar(u, v) => 2 * u.len().min(v.len()),
        Chroma420::Interleaved(uv) | Chroma420::InterleavedVu(uv) => uv.len(),
    };
    let blocks = blocks_of([y.len(), chroma_pixels], &out, 16);
    let k = Yuv::new(k);
    for at in (0..blocks).map(|b| b * 16) {
        // The 8 U and V of these 16 pixels, as words.
        let (u, v) = match chroma {
            Chroma420::Planar(u, v) => {
                let c = at / 2;
                // SAFETY: `u[c..]` and `v[c..]` hold 8 bytes each.
                let load = |s: &[u8]| unsafe { vld1_u8(s[c..c + 8].as_ptr()) };
                (widen8(load(u)), widen8(load(v)))
            }
            Chroma420::Interleaved(uv) => {
                // SAFETY: `uv[at..]` holds 16 bytes, split into U and V.
                let w = unsafe { vld2_u8(uv[at..at + 16].as_ptr()) };
                (widen8(w.0), widen8(w.1))
            }
            Chroma420::InterleavedVu(vu) => {
                // SAFETY: `vu[at..]` holds 16 bytes, split into V and U.
                let w = unsafe { vld2_u8(vu[at..at + 16].as_ptr()) };
                (widen8(w.1), widen8(w.0))
            }
        };
        // Each term twice, in pixel order.
        let twice = |t: int16x8_t| [vzip1q_s16(t, t), vzip2q_s16(t, t)];
        let [cr, cg, cb] = k.chroma(u, v).map(twice);
        let ys = widen(&y[at..]);
        let half = |h: usize| k.rgb(k.luma(ys[h]), [cr[h], cg[h], cb[h]]);
        store_rgb(&mut out, at, [half(0), half(1)]);
    }
    blocks * 16
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::colour::{YuvMatrix, YuvRange};

    // What each kernel gives is checked in `simd`'s tests, through the set a CPU runs; here,
    // that the CPU has NEON, and that each kernel does every pixel that fills
    // its vectors (the scalar tail would hide one that did none).
    #[test]
    fn each_kernel_does_its_whole_vectors() {
        assert!(crate::simd::Level::Neon.supported());
        let k = YuvToRgb::new(YuvMatrix::Bt601, YuvRange::Limited);
        let (src, uv) = ([7u8; 300], [128u8; 50]);
        let mut out = [[0u8; 100]; 3];
        let [r, g, b] = &mut out;
        // SAFETY: every aarch64 CPU has NEON.
        unsafe {
            assert_eq!(
                deinterleave3(&src, [2, 1, 0], [&mut *r, &mut *g, &mut *b]),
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
            let interleaved = Chroma420::Interleaved(&src[..100]);
            assert_eq!(
                yuv420_to_rgb(&k, &src, interleaved, [&mut *r, &mut *g, &mut *b]),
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
        // SAFETY: every aarch64 CPU has NEON.
        assert_eq!(unsafe { bin16(k16, [&sums, &sums, &sums], &mut bins) }, 40);
    }
}
