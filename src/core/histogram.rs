// Colour histograms of video frames (paper section III-A), in plain Rust.
//
// A frame is blurred with a (2·blur+1)² box, each of R, G, B is quantised into `bins` equal bins
// and the pixels are counted, one histogram per vertical strip (`columns`). YUV frames are
// converted to RGB per pixel first, so a model learnt on RGB works on YUV.
//
// Definitions that the fast code and the reference in the tests share, exactly:
// - the box is clamped at the frame's edges (edge pixels are repeated);
// - a blurred channel is the window's sum `s` over `n = (2·blur+1)²` pixels, and its bin is
//   `s · bins / (256 · n)` in integers, i.e. `floor(mean · bins / 256)`;
// - with `subsample = k`, the frame is first decimated to its pixels at x, y multiples of k,
//   and the blur and the count work on that smaller frame (so the cost falls as k², and
//   subsample 2 of a 1080p frame is the 540p frame of the same view);
// - the pixel at column x belongs to strip `x · columns / width`;
// - chroma is taken from the sample that covers the pixel (x/2 for 4:2:2 and 4:2:0, y/2 for
//   4:2:0), and YUV → RGB uses `YuvToRgb::convert`;
// - with `normalize = gain`, the frame's brightness is the mean of R + G + B over the middle
//   half (`interquartile`) of the pixels at x, y multiples of `gain_grid(width, height)` of the
//   source frame (before any subsampling), ranked by R + G + B; over those m pixels the gain is
//   `g = clamp(round(3 · GAIN_TARGET · 65536 · m / ΣRGB), MIN_GAIN, MAX_GAIN)` in 1/65536ths
//   (`gain_for_sum`), and a blurred channel's bin becomes
//   `min(bins − 1, s · g · bins / (256 · n · 65536))`, with the scale applied as a 16-bit
//   multiplier and shift (`gain_multiplier`, within about a thousandth of a bin): the values are
//   scaled so that the mean is GAIN_TARGET, clipping at the top bin. With `normalize = none` the
//   gain is exactly 1 and the bin is the one above, exactly;
// - with `normalize = memory`, the gain is the one asked for (`set_requested_gain`, from
//   gngmemory downstream), binned as above except that a channel sum of 255 · n (saturated over
//   the whole window) is the top bin whatever the gain (`channel_bin_normalized`).

use std::fmt;

pub const MIN_BINS: u32 = 2;
pub const MAX_BINS: u32 = 32;
pub const MAX_BLUR: u32 = 3;
pub const MIN_SUBSAMPLE: u32 = 1;
pub const MAX_SUBSAMPLE: u32 = 8;
pub const MIN_COLUMNS: u32 = 1;
pub const MAX_COLUMNS: u32 = 32;

/// A gain of 1, in the 1/65536ths gains are expressed in.
pub const GAIN_ONE: u32 = 1 << 16;
/// The brightness (mean of R, G, B, 0–255, over the middle half of the pixels) that
/// `normalize = gain` scales every frame to.
pub const GAIN_TARGET: u32 = 128;
/// The gain is held within 1/4 … 4: a black frame is not stretched to grey.
pub const MIN_GAIN: u32 = GAIN_ONE / 4;
pub const MAX_GAIN: u32 = GAIN_ONE * 4;
/// The mean brightness is taken over at least this many pixels when the frame has them.
pub const GAIN_SAMPLES: usize = 8000;

/// How a frame's values are scaled before binning, against changes of light.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Normalize {
    /// The paper: the values as they are.
    #[default]
    None,
    /// One gain a frame, so that the mean brightness of its middle half is `GAIN_TARGET`.
    Gain,
    /// The gain that gngmemory downstream asks for (`novelty-light` upstream events): the one
    /// that brings the frame back to the light its memory was learnt in; 1 until it asks.
    Memory,
}

impl Normalize {
    pub const ALL: [Normalize; 3] = [Normalize::None, Normalize::Gain, Normalize::Memory];

    /// The name used in metas, model files' messages and properties.
    pub fn nick(self) -> &'static str {
        match self {
            Normalize::None => "none",
            Normalize::Gain => "gain",
            Normalize::Memory => "memory",
        }
    }

    pub fn from_nick(nick: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|n| n.nick() == nick)
    }

    /// The code stored in model files.
    pub fn code(self) -> u32 {
        match self {
            Normalize::None => 0,
            Normalize::Gain => 1,
            Normalize::Memory => 2,
        }
    }

    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|n| n.code() == code)
    }

    /// Whether histograms taken with `self` and with `other` bin the same light alike: `memory`
    /// bins as `none` until a memory asks for a gain, and then only to undo a change of light.
    pub fn compatible(self, other: Normalize) -> bool {
        let scale = |n: Normalize| if n == Normalize::Gain { 1 } else { 0 };
        scale(self) == scale(other)
    }
}

impl fmt::Display for Normalize {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.nick())
    }
}

/// `gain` when it is within `MIN_GAIN..=MAX_GAIN`, else the error that says so.
pub fn check_gain(gain: u32) -> Result<u32, HistogramError> {
    if (MIN_GAIN..=MAX_GAIN).contains(&gain) {
        Ok(gain)
    } else {
        Err(HistogramError::Gain(gain))
    }
}

/// The spacing of the pixels (in both directions, of the source frame) that the mean
/// brightness is taken over: the coarsest of 16, 8, 4, 2 that still leaves `GAIN_SAMPLES`
/// pixels (1080p: every 16th, 8160 pixels), else every pixel.
pub fn gain_grid(width: usize, height: usize) -> usize {
    [16, 8, 4, 2]
        .into_iter()
        .find(|&g| width.div_ceil(g) * height.div_ceil(g) >= GAIN_SAMPLES)
        .unwrap_or(1)
}

/// Of values counted per level (`levels[v]` values equal to v), ranked from 0: the sum of the
/// values ranked ⌊n/4⌋ up to (not including) max(⌊3n/4⌋, ⌊n/4⌋ + 1), and how many those are.
/// The mean of the middle half: a picture or a window entering the view moves it less than the
/// mean.
pub fn interquartile(levels: &[u32]) -> (u64, u64) {
    let n: u64 = levels.iter().map(|&c| u64::from(c)).sum();
    let lo = n / 4;
    let hi = (3 * n / 4).max(lo + 1).min(n);
    let (mut seen, mut sum, mut count) = (0u64, 0u64, 0u64);
    for (level, &c) in levels.iter().enumerate() {
        let c = u64::from(c);
        let (a, b) = (seen.max(lo), (seen + c).min(hi));
        if b > a {
            sum += level as u64 * (b - a);
            count += b - a;
        }
        seen += c;
    }
    (sum, count)
}

/// The gain (in 1/65536ths) for `n` sampled pixels whose R + G + B add up to `rgb_sum`.
pub fn gain_for_sum(rgb_sum: u64, n: u64) -> u32 {
    if rgb_sum == 0 {
        return MAX_GAIN;
    }
    let num = 3 * u128::from(GAIN_TARGET) * u128::from(GAIN_ONE) * u128::from(n);
    let gain = (2 * num + u128::from(rgb_sum)) / (2 * u128::from(rgb_sum));
    gain.clamp(u128::from(MIN_GAIN), u128::from(MAX_GAIN)) as u32
}

/// The pixel layouts the histogram code reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PixelFormat {
    Rgb,
    Bgr,
    Rgbx,
    Bgrx,
    Xrgb,
    Xbgr,
    Rgba,
    Bgra,
    Argb,
    Abgr,
    I420,
    Nv12,
    Yuy2,
}

impl PixelFormat {
    pub const ALL: [PixelFormat; 13] = [
        PixelFormat::Rgb,
        PixelFormat::Bgr,
        PixelFormat::Rgbx,
        PixelFormat::Bgrx,
        PixelFormat::Xrgb,
        PixelFormat::Xbgr,
        PixelFormat::Rgba,
        PixelFormat::Bgra,
        PixelFormat::Argb,
        PixelFormat::Abgr,
        PixelFormat::I420,
        PixelFormat::Nv12,
        PixelFormat::Yuy2,
    ];

    /// For packed RGB layouts: bytes per pixel and the offsets of R, G and B.
    pub fn packed_rgb(self) -> Option<(usize, [usize; 3])> {
        use PixelFormat::*;
        Some(match self {
            Rgb => (3, [0, 1, 2]),
            Bgr => (3, [2, 1, 0]),
            Rgbx | Rgba => (4, [0, 1, 2]),
            Bgrx | Bgra => (4, [2, 1, 0]),
            Xrgb | Argb => (4, [1, 2, 3]),
            Xbgr | Abgr => (4, [3, 2, 1]),
            I420 | Nv12 | Yuy2 => return None,
        })
    }

    pub fn is_yuv(self) -> bool {
        self.packed_rgb().is_none()
    }

    pub fn n_planes(self) -> usize {
        match self {
            PixelFormat::I420 => 3,
            PixelFormat::Nv12 => 2,
            _ => 1,
        }
    }

    /// Rows and bytes per row that plane `plane` needs for a `width`×`height` frame.
    pub fn plane_extent(self, plane: usize, width: usize, height: usize) -> (usize, usize) {
        let half_w = width.div_ceil(2);
        let half_h = height.div_ceil(2);
        match (self, plane) {
            (PixelFormat::I420, 0) | (PixelFormat::Nv12, 0) => (height, width),
            (PixelFormat::I420, _) => (half_h, half_w),
            (PixelFormat::Nv12, _) => (half_h, 2 * half_w),
            (PixelFormat::Yuy2, _) => (height, 4 * half_w),
            (f, _) => (height, width * f.packed_rgb().map_or(0, |(bpp, _)| bpp)),
        }
    }
}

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
const YUV_SHIFT: u32 = 6;
// Fraction bits of the luma gain (up to 1.17) and of the chroma coefficients (up to 2.2).
const LUMA_BITS: u32 = 14;
const CHROMA_BITS: u32 = 13;

/// Fixed-point YUV → RGB conversion, one definition for every code path: within one level of
/// the exact formula.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct YuvToRgb {
    y_offset: i16,
    y_gain: i16,
    r_from_v: i16,
    g_from_u: i16,
    g_from_v: i16,
    b_from_u: i16,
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

/// How a histogram is taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct HistogramParams {
    /// Bins per channel (the histogram has bins³ bins per strip).
    pub bins: u32,
    /// Box blur radius: the window is (2·blur+1)² pixels.
    pub blur: u32,
    /// Count every `subsample`-th pixel in each direction.
    pub subsample: u32,
    /// Vertical strips, one histogram each.
    pub columns: u32,
    /// How the values are scaled before binning.
    pub normalize: Normalize,
}

impl Default for HistogramParams {
    fn default() -> Self {
        HistogramParams {
            bins: 10,
            blur: 1,
            subsample: 1,
            columns: 1,
            normalize: Normalize::None,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum HistogramError {
    Param {
        name: &'static str,
        value: u32,
        min: u32,
        max: u32,
    },
    EmptyFrame,
    Gain(u32),
    Plane {
        plane: usize,
        needed: usize,
        got: usize,
    },
    Stride {
        plane: usize,
        stride: usize,
        row_bytes: usize,
    },
}

impl fmt::Display for HistogramError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HistogramError::Param {
                name,
                value,
                min,
                max,
            } => write!(f, "{name} = {value} is outside {min}..={max}"),
            HistogramError::EmptyFrame => write!(f, "the frame has no pixels"),
            HistogramError::Gain(g) => write!(
                f,
                "gain {} is outside {}..={}",
                f64::from(*g) / f64::from(GAIN_ONE),
                f64::from(MIN_GAIN) / f64::from(GAIN_ONE),
                f64::from(MAX_GAIN) / f64::from(GAIN_ONE)
            ),
            HistogramError::Plane { plane, needed, got } => write!(
                f,
                "plane {plane} holds {got} bytes, the frame needs {needed}"
            ),
            HistogramError::Stride {
                plane,
                stride,
                row_bytes,
            } => write!(
                f,
                "plane {plane} has stride {stride}, less than a row's {row_bytes} bytes"
            ),
        }
    }
}

impl std::error::Error for HistogramError {}

impl fmt::Display for HistogramParams {
    /// As `colorhist` properties: `bins=10 blur=1 subsample=1 columns=1 normalize=none`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "bins={} blur={} subsample={} columns={} normalize={}",
            self.bins, self.blur, self.subsample, self.columns, self.normalize
        )
    }
}

impl HistogramParams {
    pub fn validate(&self) -> Result<(), HistogramError> {
        let check = |name, value, min, max| {
            if (min..=max).contains(&value) {
                Ok(())
            } else {
                Err(HistogramError::Param {
                    name,
                    value,
                    min,
                    max,
                })
            }
        };
        check("bins", self.bins, MIN_BINS, MAX_BINS)?;
        check("blur", self.blur, 0, MAX_BLUR)?;
        check("subsample", self.subsample, MIN_SUBSAMPLE, MAX_SUBSAMPLE)?;
        check("columns", self.columns, MIN_COLUMNS, MAX_COLUMNS)
    }

    /// Bins in one strip's histogram: bins³.
    pub fn bins_per_strip(&self) -> usize {
        (self.bins as usize).pow(3)
    }

    /// Length of the whole histogram: columns · bins³.
    pub fn len(&self) -> usize {
        self.columns as usize * self.bins_per_strip()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Pixels in the blur window.
    pub fn window(&self) -> u32 {
        (2 * self.blur + 1).pow(2)
    }

    /// Whether histograms taken with `self` and `other` can be compared: the same layout and
    /// compatible normalisations (`Normalize::compatible`).
    pub fn bins_alike(&self, other: &HistogramParams) -> bool {
        self.normalize.compatible(other.normalize)
            && HistogramParams {
                normalize: other.normalize,
                ..*self
            } == *other
    }

    /// Pixels counted in a `width`×`height` frame: those of the decimated frame.
    pub fn pixels_counted(&self, width: usize, height: usize) -> u64 {
        let s = self.subsample as usize;
        (width.div_ceil(s) * height.div_ceil(s)) as u64
    }
}

/// The bin of a blurred channel whose window sums to `sum` over `window` pixels.
#[inline]
pub fn channel_bin(sum: u32, window: u32, bins: u32) -> u32 {
    sum * bins / (256 * window)
}

/// The bin of a blurred channel whose window sums to `sum` over `window` pixels, after the
/// values were scaled by `gain` (1/65536ths), clipped to the top bin. A gain of exactly 1 is
/// `channel_bin`; any other is applied through `gain_multiplier`.
#[inline]
pub fn channel_bin_gain(sum: u32, window: u32, bins: u32, gain: u32) -> u32 {
    if gain == GAIN_ONE {
        return channel_bin(sum, window, bins);
    }
    let (mul, shift) = gain_multiplier(window, bins, gain);
    (((sum * u32::from(mul)) >> 16) >> shift).min(bins - 1)
}

/// `channel_bin_gain` as `normalize` bins: with `Normalize::Memory`, a channel at 255 in the
/// whole window stays in the top bin whatever the gain. That gain undoes a change of light
/// since the memory was learnt, and a highlight that the brighter light clipped was, as
/// learnt, at least where the clipped value is: a gain below 1 would move it to a lower bin.
#[inline]
pub fn channel_bin_normalized(
    sum: u32,
    window: u32,
    bins: u32,
    gain: u32,
    normalize: Normalize,
) -> u32 {
    if normalize == Normalize::Memory && sum == 255 * window {
        return bins - 1;
    }
    channel_bin_gain(sum, window, bins, gain)
}

/// The 16-bit multiplier `m` and shift `k` that bin a channel sum `s` with `gain` as
/// `((s · m) >> 16) >> k`: `m / 2^(16+k)` is `gain · bins / (256 · window · 65536)` rounded,
/// with the largest `k` that keeps `m` within 16 bits (so within 2^-15 of it, about a
/// thousandth of a bin at the largest sum). One vector instruction multiplies 16 such sums.
pub fn gain_multiplier(window: u32, bins: u32, gain: u32) -> (u16, u32) {
    let d = 256 * u64::from(window) * u64::from(GAIN_ONE);
    let num = u64::from(gain) * u64::from(bins);
    let rounded = |shift: u32| ((num << (16 + shift)) * 2 + d) / (2 * d);
    let mut shift = 0;
    while shift < 15 && rounded(shift + 1) < 1 << 16 {
        shift += 1;
    }
    (rounded(shift).min(u64::from(u16::MAX)) as u16, shift)
}

/// The index of an (r, g, b) bin triple in a strip's histogram.
#[inline]
pub fn bin_index(r: u32, g: u32, b: u32, bins: u32) -> usize {
    ((r * bins + g) * bins + b) as usize
}

/// The strip of column `x`.
#[inline]
pub fn strip_of(x: usize, width: usize, columns: u32) -> usize {
    x * columns as usize / width
}

/// A borrowed video frame: its layout, planes and strides.
#[derive(Clone, Copy, Debug)]
pub struct Frame<'a> {
    format: PixelFormat,
    width: usize,
    height: usize,
    planes: [&'a [u8]; 3],
    strides: [usize; 3],
    yuv: YuvToRgb,
}

impl<'a> Frame<'a> {
    /// Checks that every plane holds the rows the frame needs, so that reading never goes out
    /// of bounds whatever the caller passes.
    pub fn new(
        format: PixelFormat,
        width: usize,
        height: usize,
        planes: &[&'a [u8]],
        strides: &[usize],
        yuv: YuvToRgb,
    ) -> Result<Self, HistogramError> {
        if width == 0 || height == 0 {
            return Err(HistogramError::EmptyFrame);
        }
        let mut p = [&[][..]; 3];
        let mut s = [0; 3];
        for plane in 0..format.n_planes() {
            let data = planes.get(plane).copied().unwrap_or(&[]);
            let stride = strides.get(plane).copied().unwrap_or(0);
            let (rows, row_bytes) = format.plane_extent(plane, width, height);
            if stride < row_bytes {
                return Err(HistogramError::Stride {
                    plane,
                    stride,
                    row_bytes,
                });
            }
            let needed = (rows - 1) * stride + row_bytes;
            if data.len() < needed {
                return Err(HistogramError::Plane {
                    plane,
                    needed,
                    got: data.len(),
                });
            }
            p[plane] = data;
            s[plane] = stride;
        }
        Ok(Frame {
            format,
            width,
            height,
            planes: p,
            strides: s,
            yuv,
        })
    }

    pub fn format(&self) -> PixelFormat {
        self.format
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn yuv(&self) -> &YuvToRgb {
        &self.yuv
    }

    /// Row `y` of plane `plane`, exactly the bytes the frame uses.
    #[inline]
    pub fn row(&self, plane: usize, y: usize) -> &'a [u8] {
        let (_, row_bytes) = self.format.plane_extent(plane, self.width, self.height);
        let start = y * self.strides[plane];
        &self.planes[plane][start..start + row_bytes]
    }

    /// The RGB value of pixel (x, y), unblurred. Slow; for references and tests.
    pub fn rgb_at(&self, x: usize, y: usize) -> [u8; 3] {
        if let Some((bpp, [r, g, b])) = self.format.packed_rgb() {
            let row = self.row(0, y);
            let p = &row[x * bpp..];
            return [p[r], p[g], p[b]];
        }
        let (luma, u, v) = match self.format {
            PixelFormat::I420 => (
                self.row(0, y)[x],
                self.row(1, y / 2)[x / 2],
                self.row(2, y / 2)[x / 2],
            ),
            PixelFormat::Nv12 => {
                let uv = self.row(1, y / 2);
                (self.row(0, y)[x], uv[x / 2 * 2], uv[x / 2 * 2 + 1])
            }
            _ => {
                let row = self.row(0, y);
                (row[2 * x], row[x / 2 * 4 + 1], row[x / 2 * 4 + 3])
            }
        };
        self.yuv.convert(luma, u, v)
    }
}

/// A colour histogram of one frame: `columns` strips of bins³ counts each.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Histogram {
    pub params: HistogramParams,
    /// Pixels counted, over all strips.
    pub pixels: u64,
    /// Strip after strip, bin `(r·bins + g)·bins + b` within a strip.
    pub counts: Vec<u32>,
    /// The gain the values were scaled by before binning, in 1/65536ths (`GAIN_ONE` unless
    /// `params.normalize` is `Gain`).
    pub gain: u32,
}

impl Histogram {
    pub fn strip(&self, strip: usize) -> &[u32] {
        let n = self.params.bins_per_strip();
        &self.counts[strip * n..(strip + 1) * n]
    }
}

// Sums of up to 7 rows of bytes fit in u16 (7·255), and of 7×7 windows too (49·255).
type Sum = u16;

// Copies of the histogram that consecutive pixels count into in turn: flat regions put runs of
// pixels in one bin, and a single copy would make each count wait for the previous one.
const LANES: usize = 8;
// Above this many counters (all copies), one copy is used so the scratch stays small.
const MAX_LANE_COUNTERS: usize = 1 << 19;
// Rows binned before they are counted, strip by strip, when there are several strips.
const ROW_BLOCK: usize = 16;

/// Planar R, G, B rows of the frame (deinterleaved or converted from YUV), each made once
/// although the blur reads it 2·blur+1 times. Slot = y mod window rows, so the rows of one
/// window never share a slot.
struct RowCache {
    slots: Vec<Vec<u8>>,
    rows: Vec<usize>,
    // Y, U and V per pixel of the row being converted.
    samples: [Vec<u8>; 3],
    // A whole source row as planar R, G, B, to decimate.
    full: Vec<u8>,
}

impl RowCache {
    fn new(window_rows: usize) -> Self {
        RowCache {
            slots: vec![Vec::new(); window_rows],
            rows: vec![usize::MAX; window_rows],
            samples: Default::default(),
            full: Vec::new(),
        }
    }

    fn invalidate(&mut self) {
        self.rows.fill(usize::MAX);
    }

    /// Makes row `y` of the frame decimated by `step` (planar R, G, B of `width.div_ceil(step)`
    /// bytes each, from source row `y · step`) ready for `get`.
    #[inline(always)]
    fn load(&mut self, frame: &Frame, y: usize, step: usize) {
        let slot = y % self.slots.len();
        if self.rows[slot] != y {
            let mut buf = std::mem::take(&mut self.slots[slot]);
            buf.resize(frame.width.div_ceil(step) * 3, 0);
            match step {
                1 => self.fill(frame, y, &mut buf),
                // Dense enough that the whole row, made by the vectorised code, then every
                // `step`-th pixel of it, is faster than per-pixel code.
                2 => self.fill_picked::<2>(frame, y * 2, &mut buf),
                3 => self.fill_picked::<3>(frame, y * 3, &mut buf),
                4 => self.fill_picked::<4>(frame, y * 4, &mut buf),
                _ => fill_decimated(frame, y * step, step, &mut buf),
            }
            self.slots[slot] = buf;
            self.rows[slot] = y;
        }
    }

    /// Row `y`, which `load` made ready.
    #[inline(always)]
    fn get(&self, y: usize) -> &[u8] {
        &self.slots[y % self.slots.len()]
    }

    #[inline(always)]
    fn fill(&mut self, frame: &Frame, y: usize, out: &mut [u8]) {
        let w = frame.width;
        let (r, rest) = out.split_at_mut(w);
        let (g, b) = rest.split_at_mut(w);
        let row = frame.row(0, y);
        use PixelFormat::*;
        match frame.format {
            Rgb => deinterleave::<3, 0, 1, 2>(row, r, g, b),
            Bgr => deinterleave::<3, 2, 1, 0>(row, r, g, b),
            Rgbx | Rgba => deinterleave::<4, 0, 1, 2>(row, r, g, b),
            Bgrx | Bgra => deinterleave::<4, 2, 1, 0>(row, r, g, b),
            Xrgb | Argb => deinterleave::<4, 1, 2, 3>(row, r, g, b),
            Xbgr | Abgr => deinterleave::<4, 3, 2, 1>(row, r, g, b),
            I420 | Nv12 | Yuy2 => self.convert(frame, y, [r, g, b]),
        }
    }

    /// Every `STEP`-th pixel of source row `y` as planar R, G, B (as `fill_decimated`).
    #[inline(always)]
    fn fill_picked<const STEP: usize>(&mut self, frame: &Frame, y: usize, out: &mut [u8]) {
        let (w, picked) = (frame.width, frame.width.div_ceil(STEP));
        let mut full = std::mem::take(&mut self.full);
        full.resize(3 * w, 0);
        self.fill(frame, y, &mut full);
        for (plane, dst) in full.chunks_exact(w).zip(out.chunks_exact_mut(picked)) {
            let mut groups = plane.chunks_exact(STEP);
            for (d, g) in dst.iter_mut().zip(&mut groups) {
                *d = g[0];
            }
            if let Some(&first) = groups.remainder().first() {
                dst[picked - 1] = first;
            }
        }
        self.full = full;
    }

    /// Converts row `y` of a YUV frame into planar R, G, B: the samples are first spread to
    /// one Y, U, V per pixel, then converted in one elementwise (vectorisable) pass.
    #[inline(always)]
    fn convert(&mut self, frame: &Frame, y: usize, [r, g, b]: [&mut [u8]; 3]) {
        let k = frame.yuv;
        let w = frame.width;
        let row = frame.row(0, y);
        #[cfg(target_arch = "x86_64")]
        if frame.format != PixelFormat::Yuy2 && std::arch::is_x86_feature_detected!("avx2") {
            // Chroma straight from its half-width row, no spreading pass.
            let chroma = match frame.format {
                PixelFormat::I420 => {
                    simd::Chroma420::Planar(frame.row(1, y / 2), frame.row(2, y / 2))
                }
                _ => simd::Chroma420::Interleaved(frame.row(1, y / 2)),
            };
            // SAFETY: the CPU has AVX2, checked just above.
            let done = unsafe { simd::yuv420_to_rgb(&k, row, chroma, [&mut *r, &mut *g, &mut *b]) };
            for x in done..w {
                let (u, v) = match chroma {
                    simd::Chroma420::Planar(u_row, v_row) => (u_row[x / 2], v_row[x / 2]),
                    simd::Chroma420::Interleaved(uv) => (uv[x / 2 * 2], uv[x / 2 * 2 + 1]),
                };
                [r[x], g[x], b[x]] = k.convert(row[x], u, v);
            }
            return;
        }
        let [luma, u_px, v_px] = &mut self.samples;
        for buf in [&mut *luma, &mut *u_px, &mut *v_px] {
            buf.resize(w.next_multiple_of(2), 0);
        }
        let spread = u_px.chunks_exact_mut(2).zip(v_px.chunks_exact_mut(2));
        // A byte twice, as the two bytes of a u16: a form the vectoriser handles.
        let twice = |d: &mut [u8], s: u8| d.copy_from_slice(&(u16::from(s) * 0x0101).to_le_bytes());
        let luma: &[u8] = match frame.format {
            PixelFormat::I420 => {
                let (u_row, v_row) = (frame.row(1, y / 2), frame.row(2, y / 2));
                for (d, &s) in u_px.chunks_exact_mut(2).zip(u_row) {
                    twice(d, s);
                }
                for (d, &s) in v_px.chunks_exact_mut(2).zip(v_row) {
                    twice(d, s);
                }
                row
            }
            PixelFormat::Nv12 => {
                for ((u2, v2), uv) in spread.zip(frame.row(1, y / 2).chunks_exact(2)) {
                    twice(u2, uv[0]);
                    twice(v2, uv[1]);
                }
                row
            }
            _ => {
                let src = luma.chunks_exact_mut(2).zip(row.chunks_exact(4));
                for ((u2, v2), (y2, mp)) in spread.zip(src) {
                    u2.fill(mp[1]);
                    v2.fill(mp[3]);
                    y2[0] = mp[0];
                    y2[1] = mp[2];
                }
                luma
            }
        };
        let mut done = 0;
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            done = unsafe { simd::yuv_to_rgb(&k, [luma, u_px, v_px], [&mut *r, &mut *g, &mut *b]) };
        }
        let px = luma[done..].iter().zip(&u_px[done..]).zip(&v_px[done..]);
        let out = r[done..]
            .iter_mut()
            .zip(g[done..].iter_mut().zip(&mut b[done..]));
        for (((&yv, &u), &v), (r, (g, b))) in px.zip(out) {
            [*r, *g, *b] = k.convert(yv, u, v);
        }
    }
}

/// Every `step`-th pixel of source row `y` as planar R, G, B: a quarter of the pixels or fewer,
/// so plain per-pixel code.
fn fill_decimated(frame: &Frame, y: usize, step: usize, out: &mut [u8]) {
    let w = frame.width.div_ceil(step);
    let (r, rest) = out.split_at_mut(w);
    let (g, b) = rest.split_at_mut(w);
    let planes = r.iter_mut().zip(g.iter_mut().zip(b.iter_mut()));
    let row = frame.row(0, y);
    let k = frame.yuv;
    use PixelFormat::*;
    match frame.format {
        Rgb => return decimate::<3, 0, 1, 2>(row, step, planes),
        Bgr => return decimate::<3, 2, 1, 0>(row, step, planes),
        Rgbx | Rgba => return decimate::<4, 0, 1, 2>(row, step, planes),
        Bgrx | Bgra => return decimate::<4, 2, 1, 0>(row, step, planes),
        Xrgb | Argb => return decimate::<4, 1, 2, 3>(row, step, planes),
        Xbgr | Abgr => return decimate::<4, 3, 2, 1>(row, step, planes),
        I420 | Nv12 | Yuy2 => {}
    }
    let put = |(r, (g, b)): (&mut u8, (&mut u8, &mut u8)), rgb: [u8; 3]| {
        (*r, *g, *b) = (rgb[0], rgb[1], rgb[2]);
    };
    match frame.format {
        PixelFormat::I420 => {
            let (u_row, v_row) = (frame.row(1, y / 2), frame.row(2, y / 2));
            for (i, o) in planes.enumerate() {
                let x = i * step;
                put(o, k.convert(row[x], u_row[x / 2], v_row[x / 2]));
            }
        }
        PixelFormat::Nv12 => {
            let uv = frame.row(1, y / 2);
            for (i, o) in planes.enumerate() {
                let x = i * step;
                put(o, k.convert(row[x], uv[x / 2 * 2], uv[x / 2 * 2 + 1]));
            }
        }
        _ => {
            for (i, o) in planes.enumerate() {
                let x = i * step;
                let mp = &row[x / 2 * 4..x / 2 * 4 + 4];
                put(o, k.convert(row[2 * x], mp[1], mp[3]));
            }
        }
    }
}

#[inline(always)]
fn decimate<'a, const BPP: usize, const R: usize, const G: usize, const B: usize>(
    row: &[u8],
    step: usize,
    planes: impl Iterator<Item = (&'a mut u8, (&'a mut u8, &'a mut u8))>,
) {
    // Chunk i starts at pixel i · step, and holds at least that pixel.
    for (px, (r, (g, b))) in row.chunks(step * BPP).zip(planes) {
        (*r, *g, *b) = (px[R], px[G], px[B]);
    }
}

#[inline(always)]
fn deinterleave<const BPP: usize, const R: usize, const G: usize, const B: usize>(
    row: &[u8],
    r: &mut [u8],
    g: &mut [u8],
    b: &mut [u8],
) {
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if BPP == 3 {
        // Three-byte pixels defeat the compiler's vectoriser; byte shuffles do it 32 or 16 at
        // a time.
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            done = unsafe { simd::deinterleave3_avx2(row, [R, G, B], [&mut *r, &mut *g, &mut *b]) };
        }
        if std::arch::is_x86_feature_detected!("ssse3") {
            let [r, g, b] = [&mut r[done..], &mut g[done..], &mut b[done..]];
            // SAFETY: the CPU has SSSE3, checked just above.
            done += unsafe { simd::deinterleave3(&row[done * 3..], [R, G, B], [r, g, b]) };
        }
    }
    let tail = row[done * BPP..].chunks_exact(BPP);
    for (((px, r), g), b) in tail
        .zip(&mut r[done..])
        .zip(&mut g[done..])
        .zip(&mut b[done..])
    {
        *r = px[R];
        *g = px[G];
        *b = px[B];
    }
}

#[cfg(target_arch = "x86_64")]
mod simd {
    use std::arch::x86_64::*;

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

    /// Bin indices of blurred channel sums as `Binner::Multiply16` gives them, 16 pixels at a
    /// time (the compiler's own vectorisation widens the product to 32 bits). Returns how many
    /// pixels it wrote.
    #[target_feature(enable = "avx2")]
    pub fn bin16(k: Bin16, channels: [&[u16]; 3], out: &mut [u16]) -> usize {
        if k.saturated == super::NOT_SATURATED {
            bin16_with::<false>(k, channels, out)
        } else {
            bin16_with::<true>(k, channels, out)
        }
    }

    /// `bin16`, with (`SATURATED`) or without the rule that a saturated window bins to the top.
    #[target_feature(enable = "avx2")]
    fn bin16_with<const SATURATED: bool>(
        k: Bin16,
        [r, g, b]: [&[u16]; 3],
        out: &mut [u16],
    ) -> usize {
        let blocks = [r.len(), g.len(), b.len(), out.len()]
            .into_iter()
            .min()
            .unwrap()
            / 16;
        let mul = _mm256_set1_epi16(k.mul as i16);
        let shift = _mm_cvtsi32_si128(i32::from(k.shift));
        let top = _mm256_set1_epi16(k.top as i16);
        let (gr, gg) = (
            _mm256_set1_epi16(k.gr as i16),
            _mm256_set1_epi16(k.gg as i16),
        );
        let saturated = _mm256_set1_epi16(k.saturated as i16);
        let bin = |s: &[u16]| {
            // SAFETY: `s` holds 16 values, read unaligned.
            let v = unsafe { _mm256_loadu_si256(s.as_ptr().cast()) };
            let b = _mm256_min_epu16(_mm256_srl_epi16(mulhi_epu16(v, mul), shift), top);
            if SATURATED {
                // All ones where the window is saturated: the top bin there.
                let at_top = _mm256_and_si256(_mm256_cmpeq_epi16(v, saturated), top);
                _mm256_max_epu16(b, at_top)
            } else {
                b
            }
        };
        for blk in 0..blocks {
            let at = blk * 16..blk * 16 + 16;
            let idx = _mm256_add_epi16(
                _mm256_add_epi16(
                    _mm256_mullo_epi16(bin(&r[at.clone()]), gr),
                    _mm256_mullo_epi16(bin(&g[at.clone()]), gg),
                ),
                bin(&b[at.clone()]),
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
        fn new(k: &super::YuvToRgb) -> Self {
            let c = |x: i16| _mm256_set1_epi16(x);
            Yuv {
                y_offset: c(k.y_offset),
                y_gain: c(k.y_gain),
                r_v: c(k.r_from_v),
                g_u: c(k.g_from_u),
                g_v: c(k.g_from_v),
                b_u: c(k.b_from_u),
                half: c(1 << (super::YUV_SHIFT - 1)),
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
            let finish = |t| {
                _mm256_srai_epi16::<{ super::YUV_SHIFT as i32 }>(_mm256_adds_epi16(t, self.half))
            };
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

    fn blocks_of(lens: impl IntoIterator<Item = usize>, out: &[&mut [u8]; 3]) -> usize {
        lens.into_iter()
            .chain(out.iter().map(|o| o.len()))
            .min()
            .unwrap()
            / 32
    }

    /// `YuvToRgb::convert` of 32 pixels at a time, one U and V per pixel, in 16-bit lanes: the
    /// terms of the scalar code. Returns how many pixels it wrote.
    #[target_feature(enable = "avx2")]
    pub fn yuv_to_rgb(
        k: &super::YuvToRgb,
        [y, u, v]: [&[u8]; 3],
        mut out: [&mut [u8]; 3],
    ) -> usize {
        let blocks = blocks_of([y.len(), u.len(), v.len()], &out);
        let k = Yuv::new(k);
        for at in (0..blocks).map(|b| b * 32) {
            let (ys, us, vs) = (widen(&y[at..]), widen(&u[at..]), widen(&v[at..]));
            let half = |h: usize| k.rgb(k.luma(ys[h]), k.chroma(us[h], vs[h]));
            store_rgb(&mut out, at, [half(0), half(1)]);
        }
        blocks * 32
    }

    /// The chroma of a 4:2:0 row: one U and V for every two pixels.
    #[derive(Clone, Copy)]
    pub enum Chroma420<'a> {
        /// U and V rows (I420).
        Planar(&'a [u8], &'a [u8]),
        /// U, V pairs (NV12).
        Interleaved(&'a [u8]),
    }

    /// As `yuv_to_rgb`, from a luma row and its 4:2:0 chroma row: the chroma terms are
    /// formed once for the two pixels that share them.
    #[target_feature(enable = "avx2")]
    pub fn yuv420_to_rgb(
        k: &super::YuvToRgb,
        y: &[u8],
        chroma: Chroma420,
        mut out: [&mut [u8]; 3],
    ) -> usize {
        let chroma_pixels = match chroma {
            Chroma420::Planar(u, v) => 2 * u.len().min(v.len()),
            Chroma420::Interleaved(uv) => uv.len(),
        };
        let blocks = blocks_of([y.len(), chroma_pixels], &out);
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
            MASKS[k]
                .map(|m| _mm256_broadcastsi128_si256(unsafe { _mm_loadu_si128(m.as_ptr().cast()) }))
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
}

/// Blurred channel sum → bin (with a gain), as `min((sum · mul) >> shift, top)` when such a
/// pair reproduces `channel_bin_gain` exactly for every possible sum: in 16-bit lanes (the high
/// half of a 16×16-bit product, shifted further) when one fits, as twice the pixels go through
/// a vector instruction, else in 32-bit lanes, else through a table.
#[derive(Clone)]
enum Binner {
    // `saturated`: the sum of a window at 255, which bins to `top` (`NOT_SATURATED` when the
    // product already does).
    Multiply16 {
        mul: u16,
        shift: u16,
        top: u16,
        saturated: u16,
    },
    Multiply {
        mul: u32,
        shift: u32,
        top: u32,
    },
    Table(Vec<u16>),
}

/// No channel sum is this large (255 · 49 at most): `Binner::Multiply16` without the rule.
const NOT_SATURATED: u16 = u16::MAX;

/// The bin of channel sum `sum` by `Binner::Multiply16`'s constants, one pixel at a time: the
/// high half of the 16×16-bit product (what one vector multiply gives 16 lanes of), shifted
/// and clipped to `top`; `saturated` bins to `top`.
#[inline(always)]
fn multiply16_bin(sum: u32, mul: u16, shift: u16, top: u16, saturated: u16) -> u16 {
    if sum == u32::from(saturated) {
        return top;
    }
    ((((sum * u32::from(mul)) >> 16) as u16) >> shift).min(top)
}

impl Binner {
    /// The binner of `channel_bin_normalized`.
    fn new(window: u32, bins: u32, gain: u32, normalize: Normalize) -> Self {
        let max_sum = 255 * window;
        let top = bins - 1;
        if gain != GAIN_ONE {
            // The definition of binning with a gain.
            let (mul, shift) = gain_multiplier(window, bins, gain);
            return Binner::Multiply16 {
                mul,
                shift: shift as u16,
                top: top as u16,
                saturated: if gain < GAIN_ONE && normalize == Normalize::Memory {
                    max_sum as u16
                } else {
                    NOT_SATURATED
                },
            };
        }
        let exact = |s: u32| channel_bin_gain(s, window, bins, gain);
        let denominator = 256 * u64::from(window) * u64::from(GAIN_ONE);
        for shift in 0..16u32 {
            let mul = ((u64::from(gain) * u64::from(bins)) << (16 + shift)).div_ceil(denominator);
            let Ok(mul) = u16::try_from(mul) else {
                break;
            };
            let bin = |s: u32| (((s * u32::from(mul)) >> 16) >> shift).min(top);
            if (0..=max_sum).all(|s| bin(s) == exact(s)) {
                return Binner::Multiply16 {
                    mul,
                    shift: shift as u16,
                    top: top as u16,
                    saturated: NOT_SATURATED,
                };
            }
        }
        for shift in 0..32u32 {
            let mul = ((u64::from(gain) * u64::from(bins)) << shift).div_ceil(denominator);
            if mul * u64::from(max_sum) >= 1 << 32 {
                break;
            }
            let mul = mul as u32;
            if (0..=max_sum).all(|s| ((s * mul) >> shift).min(top) == exact(s)) {
                return Binner::Multiply { mul, shift, top };
            }
        }
        Binner::Table((0..=max_sum).map(|s| exact(s) as u16).collect())
    }
}

/// Computes histograms, reusing its buffers from frame to frame.
pub struct Histogrammer {
    params: HistogramParams,
    binner: Binner,
    // The gain `binner` bins with.
    binner_gain: u32,
    // With `Normalize::Memory`: the gain asked for.
    requested_gain: u32,
    vsum: Vec<Sum>,
    hsum: Vec<Sum>,
    indices: Vec<u16>,
    lanes: Vec<u32>,
    cache: RowCache,
}

impl Histogrammer {
    pub fn new(params: HistogramParams) -> Result<Self, HistogramError> {
        params.validate()?;
        Ok(Histogrammer {
            params,
            binner: Binner::new(params.window(), params.bins, GAIN_ONE, params.normalize),
            binner_gain: GAIN_ONE,
            requested_gain: GAIN_ONE,
            vsum: Vec::new(),
            hsum: Vec::new(),
            indices: Vec::new(),
            lanes: Vec::new(),
            cache: RowCache::new(2 * params.blur as usize + 1),
        })
    }

    pub fn params(&self) -> &HistogramParams {
        &self.params
    }

    /// With `normalize = memory`: the gain (1/65536ths, clamped to `MIN_GAIN..=MAX_GAIN`) the
    /// next frames are binned with.
    pub fn set_requested_gain(&mut self, gain: u32) {
        self.requested_gain = gain.clamp(MIN_GAIN, MAX_GAIN);
    }

    /// The histogram of `frame`.
    pub fn compute(&mut self, frame: &Frame) -> Histogram {
        let gain = self.frame_gain(frame);
        let mut counts = vec![0u32; self.params.len()];
        let pixels = self.accumulate(frame, gain, &mut counts);
        Histogram {
            params: self.params,
            pixels,
            counts,
            gain,
        }
    }

    /// The gain `frame` is binned with: `GAIN_ONE` without normalisation, else the one that
    /// brings its mean brightness to `GAIN_TARGET`.
    pub fn frame_gain(&mut self, frame: &Frame) -> u32 {
        match self.params.normalize {
            Normalize::None => GAIN_ONE,
            Normalize::Memory => self.requested_gain,
            Normalize::Gain => {
                let (sum, n) = self.brightness(frame);
                gain_for_sum(sum, n)
            }
        }
    }

    /// The sum of R + G + B over the middle half of the gain grid's pixels (ranked by it), and
    /// how many those are: see `interquartile`.
    fn brightness(&mut self, frame: &Frame) -> (u64, u64) {
        let g = gain_grid(frame.width, frame.height);
        let w = frame.width.div_ceil(g);
        // Borrow a row buffer of the cache: it is invalidated before every use anyway.
        let mut buf = std::mem::take(&mut self.cache.samples[0]);
        buf.resize(3 * w, 0);
        let mut levels = [0u32; 766];
        for y in (0..frame.height).step_by(g) {
            fill_decimated(frame, y, g, &mut buf);
            let (r, rest) = buf.split_at(w);
            let (gr, b) = rest.split_at(w);
            for ((&r, &g), &b) in r.iter().zip(gr).zip(b) {
                levels[usize::from(r) + usize::from(g) + usize::from(b)] += 1;
            }
        }
        self.cache.samples[0] = buf;
        interquartile(&levels)
    }

    fn use_gain(&mut self, gain: u32) -> Result<(), HistogramError> {
        check_gain(gain)?;
        if gain != self.binner_gain {
            self.binner = Binner::new(
                self.params.window(),
                self.params.bins,
                gain,
                self.params.normalize,
            );
            self.binner_gain = gain;
        }
        Ok(())
    }

    /// Adds the pixels of `frame`, binned with `gain` (as `frame_gain` gives it), to `counts`
    /// (of length `params().len()`) and returns how many were counted.
    ///
    /// # Panics
    /// When `counts` has the wrong length or `gain` is outside `MIN_GAIN..=MAX_GAIN`.
    pub fn accumulate(&mut self, frame: &Frame, gain: u32, counts: &mut [u32]) -> u64 {
        assert_eq!(counts.len(), self.params.len(), "histogram length");
        self.use_gain(gain).expect("a gain within range");
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { self.accumulate_avx2(frame, counts) };
        }
        self.accumulate_generic(frame, counts)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn accumulate_avx2(&mut self, frame: &Frame, counts: &mut [u32]) -> u64 {
        self.accumulate_generic(frame, counts)
    }

    #[inline(always)]
    fn accumulate_generic(&mut self, frame: &Frame, counts: &mut [u32]) -> u64 {
        self.cache.invalidate();
        let step = self.params.subsample as usize;
        let n = self.params.bins_per_strip();
        let columns = self.params.columns as usize;
        // The decimated frame: every `step`-th pixel of every `step`-th row.
        let (width, height) = (frame.width.div_ceil(step), frame.height.div_ceil(step));
        // Decimated column i is source column i · step; where each strip starts, and the end.
        let mut bounds = [0usize; MAX_COLUMNS as usize + 1];
        for (k, bound) in bounds.iter_mut().enumerate().take(columns + 1) {
            *bound = (k * frame.width).div_ceil(columns).div_ceil(step);
        }
        // Each strip's counters span a power of two, so that masking the index proves it in
        // bounds and the counting loop needs no checks.
        let span = n.next_power_of_two();
        let lanes = if columns * span * LANES <= MAX_LANE_COUNTERS {
            LANES
        } else {
            1
        };
        let mask = span * lanes - 1;
        self.lanes.clear();
        self.lanes.resize(columns * span * lanes, 0);
        // Rows are binned a block at a time and then counted strip by strip, so that one
        // strip's counters stay in the L1 cache for a whole block.
        let block = if columns == 1 { 1 } else { ROW_BLOCK };
        let mut indices = std::mem::take(&mut self.indices);
        indices.resize(block * width, 0);
        for y0 in (0..height).step_by(block) {
            let rows = block.min(height - y0);
            for (dy, out) in indices.chunks_exact_mut(width).take(rows).enumerate() {
                self.bin_row(frame, y0 + dy, width, height, out);
            }
            for k in 0..columns {
                let strip = &mut self.lanes[k * (mask + 1)..(k + 1) * (mask + 1)];
                for row in indices.chunks_exact(width).take(rows) {
                    let indices = &row[bounds[k]..bounds[k + 1]];
                    if lanes == LANES {
                        let mut groups = indices.chunks_exact(LANES);
                        for g in &mut groups {
                            for (lane, &idx) in g.iter().enumerate() {
                                strip[(idx as usize * LANES + lane) & mask] += 1;
                            }
                        }
                        for &idx in groups.remainder() {
                            strip[(idx as usize * LANES) & mask] += 1;
                        }
                    } else {
                        for &idx in indices {
                            strip[idx as usize & mask] += 1;
                        }
                    }
                }
            }
        }
        self.indices = indices;
        for (k, strip) in counts.chunks_exact_mut(n).enumerate() {
            let lanes_of = &self.lanes[k * (mask + 1)..];
            for (c, l) in strip.iter_mut().zip(lanes_of.chunks_exact(lanes)) {
                *c += l.iter().sum::<u32>();
            }
        }
        (width * height) as u64
    }

    /// The bin index (within its strip) of every pixel of the (decimated) frame, row after row,
    /// into `out`: the same blur, bins, colorimetry and `gain` (the histogram's) as the
    /// histogram, for back-projection.
    pub fn bin_map(
        &mut self,
        frame: &Frame,
        gain: u32,
        out: &mut Vec<u16>,
    ) -> Result<(), HistogramError> {
        self.use_gain(gain)?;
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            unsafe { self.bin_map_avx2(frame, out) };
            return Ok(());
        }
        self.bin_map_generic(frame, out);
        Ok(())
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn bin_map_avx2(&mut self, frame: &Frame, out: &mut Vec<u16>) {
        self.bin_map_generic(frame, out)
    }

    #[inline(always)]
    fn bin_map_generic(&mut self, frame: &Frame, out: &mut Vec<u16>) {
        self.cache.invalidate();
        let step = self.params.subsample as usize;
        let (width, height) = (frame.width.div_ceil(step), frame.height.div_ceil(step));
        out.clear();
        out.resize(width * height, 0);
        for (y, row) in out.chunks_exact_mut(width).enumerate() {
            self.bin_row(frame, y, width, height, row);
        }
    }

    /// The bin index (within a strip) of every pixel of row `y` of the decimated frame
    /// (`width`×`height`), into `indices` (`width` long).
    #[inline(always)]
    fn bin_row(
        &mut self,
        frame: &Frame,
        y: usize,
        width: usize,
        height: usize,
        indices: &mut [u16],
    ) {
        let r = self.params.blur as usize;
        let step = self.params.subsample as usize;
        let last = height - 1;
        let window_row = |dy: usize| (y + dy).saturating_sub(r).min(last);
        for dy in 0..=2 * r {
            self.cache.load(frame, window_row(dy), step);
        }
        let cache = &self.cache;
        let vsum = &mut self.vsum;
        vsum.resize(3 * width, 0);
        match r {
            0 => vertical_sum::<1>(std::array::from_fn(|d| cache.get(window_row(d))), vsum),
            1 => vertical_sum::<3>(std::array::from_fn(|d| cache.get(window_row(d))), vsum),
            2 => vertical_sum::<5>(std::array::from_fn(|d| cache.get(window_row(d))), vsum),
            _ => vertical_sum::<7>(std::array::from_fn(|d| cache.get(window_row(d))), vsum),
        }
        let hsum = &mut self.hsum;
        hsum.resize(3 * width, 0);
        for c in 0..3 {
            let seg = c * width..(c + 1) * width;
            box_sum_row(&vsum[seg.clone()], &mut hsum[seg], width, r);
        }
        let (h_r, rest) = hsum.split_at(width);
        let (h_g, h_b) = rest.split_at(width);

        let bins = self.params.bins;
        let (gr, gg) = (bins * bins, bins);
        let px = indices.iter_mut().zip(h_r).zip(h_g).zip(h_b);
        match &self.binner {
            &Binner::Multiply16 {
                mul,
                shift,
                top,
                saturated,
            } => {
                let (gr, gg) = (gr as u16, gg as u16);
                let mut done = 0;
                #[cfg(target_arch = "x86_64")]
                if std::arch::is_x86_feature_detected!("avx2") {
                    let binner = simd::Bin16 {
                        mul,
                        shift,
                        top,
                        saturated,
                        gr,
                        gg,
                    };
                    // SAFETY: the CPU has AVX2, checked just above.
                    done = unsafe { simd::bin16(binner, [h_r, h_g, h_b], indices) };
                }
                let px = indices[done..]
                    .iter_mut()
                    .zip(&h_r[done..])
                    .zip(&h_g[done..])
                    .zip(&h_b[done..]);
                let bin = |s: Sum| multiply16_bin(s.into(), mul, shift, top, saturated);
                for (((idx, &sr), &sg), &sb) in px {
                    *idx = bin(sr) * gr + bin(sg) * gg + bin(sb);
                }
            }
            &Binner::Multiply { mul, shift, top } => {
                for (((idx, &sr), &sg), &sb) in px {
                    let br = ((u32::from(sr) * mul) >> shift).min(top);
                    let bg = ((u32::from(sg) * mul) >> shift).min(top);
                    let bb = ((u32::from(sb) * mul) >> shift).min(top);
                    *idx = (br * gr + bg * gg + bb) as u16;
                }
            }
            Binner::Table(t) => {
                let bin = |s: Sum| u32::from(t[s as usize]);
                for (((idx, &sr), &sg), &sb) in px {
                    *idx = (bin(sr) * gr + bin(sg) * gg + bin(sb)) as u16;
                }
            }
        }
    }
}

/// Elementwise sums of `N` rows, in one pass.
#[inline(always)]
fn vertical_sum<const N: usize>(rows: [&[u8]; N], out: &mut [Sum]) {
    let len = out.len();
    let rows: [&[u8]; N] = rows.map(|row| &row[..len]);
    for (i, o) in out.iter_mut().enumerate() {
        *o = rows.iter().map(|row| Sum::from(row[i])).sum();
    }
}

/// Sums of every `N` consecutive values, in one pass.
#[inline(always)]
fn box_sum_interior<const N: usize>(v: &[Sum], out: &mut [Sum]) {
    for (o, w) in out.iter_mut().zip(v.windows(N)) {
        let w: &[Sum; N] = w.try_into().unwrap();
        *o = w.iter().sum();
    }
}

/// Horizontal box sums of one channel's row of `width` pixels: the interior in contiguous
/// passes, the `r` pixels at each edge with clamping.
#[inline(always)]
fn box_sum_row(v: &[Sum], h: &mut [Sum], width: usize, r: usize) {
    if width > 2 * r {
        let interior = &mut h[r..width - r];
        match r {
            0 => interior.copy_from_slice(v),
            1 => box_sum_interior::<3>(v, interior),
            2 => box_sum_interior::<5>(v, interior),
            _ => box_sum_interior::<7>(v, interior),
        }
    }
    let edges = (0..r.min(width)).chain(width.saturating_sub(r).max(r.min(width))..width);
    for x in edges {
        h[x] = (0..=2 * r)
            .map(|dx| v[(x + dx).saturating_sub(r).min(width - 1)])
            .sum();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bin_with(binner: &Binner, sum: u32) -> u32 {
        match binner {
            &Binner::Multiply16 {
                mul,
                shift,
                top,
                saturated,
            } => multiply16_bin(sum, mul, shift, top, saturated).into(),
            &Binner::Multiply { mul, shift, top } => ((sum * mul) >> shift).min(top),
            Binner::Table(t) => t[sum as usize].into(),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn vector_yuv_conversion_is_the_scalar_one_for_every_sample() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let ramp: Vec<u8> = (0..=255).collect();
        for matrix in [YuvMatrix::Bt601, YuvMatrix::Bt709, YuvMatrix::Bt2020] {
            for range in [YuvRange::Limited, YuvRange::Full] {
                let k = YuvToRgb::new(matrix, range);
                let mut out = [[0u8; 256]; 3];
                for u in 0..=255u8 {
                    for v in 0..=255u8 {
                        let (us, vs) = ([u; 256], [v; 256]);
                        let [r, g, b] = &mut out;
                        // SAFETY: the CPU has AVX2, checked above.
                        let done = unsafe { simd::yuv_to_rgb(&k, [&ramp, &us, &vs], [r, g, b]) };
                        assert_eq!(done, 256);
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

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn vector_420_conversion_is_the_scalar_one_on_shared_chroma() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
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
                    for chroma in [
                        simd::Chroma420::Planar(&u, &v),
                        simd::Chroma420::Interleaved(&uv),
                    ] {
                        let mut out = [[0u8; 96]; 3];
                        let [r, g, b] = &mut out;
                        // SAFETY: the CPU has AVX2, checked above.
                        let done = unsafe { simd::yuv420_to_rgb(&k, &y, chroma, [r, g, b]) };
                        assert_eq!(done, 96);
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
    fn binner_reproduces_the_channel_bin_and_uses_16_bit_lanes_for_the_defaults() {
        for bins in [2, 7, 10, 16, 32] {
            for blur in 0..=3u32 {
                let window = (2 * blur + 1).pow(2);
                for (gain, normalize) in [MIN_GAIN, GAIN_ONE * 9 / 10, GAIN_ONE, 77_777, MAX_GAIN]
                    .into_iter()
                    .flat_map(|g| Normalize::ALL.map(|n| (g, n)))
                {
                    let binner = Binner::new(window, bins, gain, normalize);
                    for sum in 0..=255 * window {
                        // Within a thousandth of a bin of the exact scaling ...
                        let exact = f64::from(sum) * f64::from(gain) * f64::from(bins)
                            / (256.0 * f64::from(window) * f64::from(GAIN_ONE));
                        let clipped = exact.min(f64::from(bins) - 0.5);
                        let got = f64::from(channel_bin_gain(sum, window, bins, gain));
                        assert!(
                            got <= clipped + 1e-3 && got > clipped - 1.0 - 1e-3,
                            "bins {bins} window {window} gain {gain} sum {sum}: {got} for {exact}"
                        );
                        // ... but for a saturated window following the memory's light.
                        let want = channel_bin_normalized(sum, window, bins, gain, normalize);
                        if normalize == Normalize::Memory && sum == 255 * window {
                            assert_eq!(want, bins - 1);
                        } else {
                            assert_eq!(want, channel_bin_gain(sum, window, bins, gain));
                        }
                        assert_eq!(
                            bin_with(&binner, sum),
                            want,
                            "bins {bins} window {window} gain {gain} sum {sum} {normalize}"
                        );
                    }
                }
            }
        }
        // The speed of colorhist's defaults rests on this path, with and without a gain.
        let p = HistogramParams::default();
        for gain in (MIN_GAIN..=MAX_GAIN).step_by(997).chain([GAIN_ONE, 72_803]) {
            for normalize in Normalize::ALL {
                let binner = Binner::new(p.window(), p.bins, gain, normalize);
                assert!(matches!(binner, Binner::Multiply16 { .. }), "gain {gain}");
            }
        }
    }
}
