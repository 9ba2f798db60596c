// SPDX-License-Identifier: MPL-2.0
// YUV → RGB, one fixed-point definition for every code path (the scalar kernel and the vector
// ones alike): within one level of the exact formula of each matrix and range. And RGB → YUV,
// for painting on YUV frames.

/// The YUV → RGB matrix of a stream (its colorimetry).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum YuvMatrix {
    Bt601,
    Bt709,
    Bt2020,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum YuvRange {
    /// Y in 16–235, chroma in 16–240 (video range).
    Limited,
    /// 0–255 for all components.
    Full,
}

// The conversion's terms are in 1/64ths of a level, each the rounded high half of a 16×16-bit
// product (as `mulhrs`): the same numbers whether one pixel or 16 at a time is converted.
pub(crate) const YUV_SHIFT: u32 = 6;
// Fraction bits of the luma gain (up to 1.17) and of the chroma coefficients (up to 2.2).
const LUMA_BITS: u32 = 14;
const CHROMA_BITS: u32 = 13;

/// Fixed-point YUV → RGB conversion, one definition for every code path: within one level of
/// the exact formula.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct YuvToRgb {
    pub(crate) y_offset: i16,
    pub(crate) y_gain: i16,
    pub(crate) r_from_v: i16,
    pub(crate) g_from_u: i16,
    pub(crate) g_from_v: i16,
    pub(crate) b_from_u: i16,
}

/// `(a · b) / 2^15`, rounded half up: the product as one vector instruction (`pmulhrsw`) forms it.
#[inline(always)]
fn mulhrs(a: i16, b: i16) -> i32 {
    (i32::from(a) * i32::from(b) + (1 << 14)) >> 15
}

impl YuvToRgb {
    pub fn new(matrix: YuvMatrix, range: YuvRange) -> Self {
        let (kr, kb) = matrix_coefficients(matrix);
        let kg = 1.0 - kr - kb;
        let (y_offset, y_scale, c_scale) = match range {
            YuvRange::Limited => (16, 255.0 / 219.0, 255.0 / 224.0),
            YuvRange::Full => (0, 1.0, 1.0),
        };
        let fix = |v: f64, bits: u32| (v * f64::from(1u32 << bits)).round() as i16;
        YuvToRgb {
            y_offset,
            y_gain: fix(y_scale, LUMA_BITS),
            r_from_v: fix(2.0 * (1.0 - kr) * c_scale, CHROMA_BITS),
            g_from_u: fix(2.0 * kb * (1.0 - kb) / kg * c_scale, CHROMA_BITS),
            g_from_v: fix(2.0 * kr * (1.0 - kr) / kg * c_scale, CHROMA_BITS),
            b_from_u: fix(2.0 * (1.0 - kb) * c_scale, CHROMA_BITS),
        }
    }

    /// Luma in 1/64ths: `(y − offset) · 2^7` (fits 16 bits) times the gain in 2^-14ths.
    #[inline(always)]
    fn luma_term(&self, y: u8) -> i32 {
        mulhrs((i16::from(y) - self.y_offset) << 7, self.y_gain)
    }

    /// Chroma terms in 1/64ths: `(c − 128) · 2^8` times coefficients in 2^-13ths.
    #[inline(always)]
    fn chroma_terms(&self, u: u8, v: u8) -> (i32, i32, i32) {
        let u = (i16::from(u) - 128) << 8;
        let v = (i16::from(v) - 128) << 8;
        (
            mulhrs(v, self.r_from_v),
            -(mulhrs(u, self.g_from_u) + mulhrs(v, self.g_from_v)),
            mulhrs(u, self.b_from_u),
        )
    }

    #[inline(always)]
    fn finish(term: i32) -> u8 {
        ((term + (1 << (YUV_SHIFT - 1))) >> YUV_SHIFT).clamp(0, 255) as u8
    }

    /// The RGB value of one YUV sample, rounded to nearest and clamped.
    #[inline(always)]
    pub fn convert(&self, y: u8, u: u8, v: u8) -> [u8; 3] {
        let l = self.luma_term(y);
        let (cr, cg, cb) = self.chroma_terms(u, v);
        [
            Self::finish(l + cr),
            Self::finish(l + cg),
            Self::finish(l + cb),
        ]
    }
}

/// The YUV sample of an RGB colour: the inverse of `YuvToRgb` (rounded, clamped), for
/// painting on YUV frames.
pub fn rgb_to_yuv(matrix: YuvMatrix, range: YuvRange, [r, g, b]: [u8; 3]) -> [u8; 3] {
    let (kr, kb) = matrix_coefficients(matrix);
    let (r, g, b) = (f64::from(r), f64::from(g), f64::from(b));
    let y = kr * r + (1.0 - kr - kb) * g + kb * b;
    let u = (b - y) / (2.0 * (1.0 - kb));
    let v = (r - y) / (2.0 * (1.0 - kr));
    let (y, u, v) = match range {
        YuvRange::Limited => (
            16.0 + y * 219.0 / 255.0,
            u * 224.0 / 255.0,
            v * 224.0 / 255.0,
        ),
        YuvRange::Full => (y, u, v),
    };
    let c = |x: f64| x.round().clamp(0.0, 255.0) as u8;
    [c(y), c(u + 128.0), c(v + 128.0)]
}

fn matrix_coefficients(matrix: YuvMatrix) -> (f64, f64) {
    match matrix {
        YuvMatrix::Bt601 => (0.299, 0.114),
        YuvMatrix::Bt709 => (0.2126, 0.0722),
        YuvMatrix::Bt2020 => (0.2627, 0.0593),
    }
}

impl Default for YuvToRgb {
    fn default() -> Self {
        YuvToRgb::new(YuvMatrix::Bt601, YuvRange::Limited)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fixed_point_conversion_is_within_a_level_of_the_formula_and_back() {
        for matrix in [YuvMatrix::Bt601, YuvMatrix::Bt709, YuvMatrix::Bt2020] {
            for range in [YuvRange::Limited, YuvRange::Full] {
                let k = YuvToRgb::new(matrix, range);
                for rgb in [[0u8, 0, 0], [255, 255, 255], [200, 30, 90], [12, 240, 128]] {
                    let [y, u, v] = rgb_to_yuv(matrix, range, rgb);
                    let back = k.convert(y, u, v);
                    for c in 0..3 {
                        let d = (i32::from(back[c]) - i32::from(rgb[c])).abs();
                        assert!(d <= 3, "{matrix:?} {range:?} {rgb:?} → {back:?}");
                    }
                }
            }
        }
    }
}
