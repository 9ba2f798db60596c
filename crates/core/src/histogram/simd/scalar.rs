// SPDX-License-Identifier: MPL-2.0
// The histogram's portable kernels, which define what every vector kernel must give: each
// works on the pixels from `from` on (a vector kernel did those before).

use super::{Bin16, Chroma420, Gather};
use crate::colour::YuvToRgb;
use crate::histogram::binning::multiply16_bin;

/// 3-byte pixels into three planes, from pixel `from`.
pub fn deinterleave3(row: &[u8], offsets: [usize; 3], [r, g, b]: [&mut [u8]; 3], from: usize) {
    let [or, og, ob] = offsets;
    let pixels = row[from * 3..].chunks_exact(3);
    for (((px, r), g), b) in pixels
        .zip(&mut r[from..])
        .zip(&mut g[from..])
        .zip(&mut b[from..])
    {
        *r = px[or];
        *g = px[og];
        *b = px[ob];
    }
}

/// `YuvToRgb::convert` of each pixel from `from`, one Y, U and V a pixel.
pub fn yuv_to_rgb(k: &YuvToRgb, [y, u, v]: [&[u8]; 3], [r, g, b]: [&mut [u8]; 3], from: usize) {
    let px = y[from..].iter().zip(&u[from..]).zip(&v[from..]);
    let out = r[from..]
        .iter_mut()
        .zip(g[from..].iter_mut().zip(&mut b[from..]));
    for (((&yv, &u), &v), (r, (g, b))) in px.zip(out) {
        [*r, *g, *b] = k.convert(yv, u, v);
    }
}

/// `YuvToRgb::convert` of each pixel from `from` of a luma row and its 4:2:0 chroma.
pub fn yuv420_to_rgb(
    k: &YuvToRgb,
    y: &[u8],
    chroma: Chroma420,
    [r, g, b]: [&mut [u8]; 3],
    from: usize,
) {
    for x in from..y.len().min(r.len()) {
        let (u, v) = match chroma {
            Chroma420::Planar(u_row, v_row) => (u_row[x / 2], v_row[x / 2]),
            Chroma420::Interleaved(uv) => (uv[x / 2 * 2], uv[x / 2 * 2 + 1]),
            Chroma420::InterleavedVu(vu) => (vu[x / 2 * 2 + 1], vu[x / 2 * 2]),
        };
        [r[x], g[x], b[x]] = k.convert(y[x], u, v);
    }
}

/// The bin index of each pixel from `from`, by `Binner::Multiply16`'s constants.
pub fn bin16(k: Bin16, [r, g, b]: [&[u16]; 3], out: &mut [u16], from: usize) {
    let px = out[from..]
        .iter_mut()
        .zip(&r[from..])
        .zip(&g[from..])
        .zip(&b[from..]);
    let bin =
        |s: u16, c: usize| multiply16_bin(s.into(), k.mul[c], k.shift[c], k.top, k.saturated[c]);
    for (((idx, &sr), &sg), &sb) in px {
        *idx = bin(sr, 0) * k.gr + bin(sg, 1) * k.gg + bin(sb, 2);
    }
}

/// `out[i] = src[gather.position(i)]`, from output `from`.
pub fn gather(gather: &Gather, src: &[u8], out: &mut [u8], from: usize) {
    for (i, o) in out.iter_mut().enumerate().skip(from) {
        *o = src[gather.position(i)];
    }
}
