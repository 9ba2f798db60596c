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
// - with `subsample = k`, the pixels at x, y multiples of k are counted (the blur still reads
//   their full-resolution neighbours);
// - the pixel at column x belongs to strip `x · columns / width`;
// - chroma is taken from the sample that covers the pixel (x/2 for 4:2:2 and 4:2:0, y/2 for
//   4:2:0), and YUV → RGB uses `YuvToRgb::convert`.

use std::fmt;

pub const MIN_BINS: u32 = 2;
pub const MAX_BINS: u32 = 32;
pub const MAX_BLUR: u32 = 3;
pub const MIN_SUBSAMPLE: u32 = 1;
pub const MAX_SUBSAMPLE: u32 = 8;
pub const MIN_COLUMNS: u32 = 1;
pub const MAX_COLUMNS: u32 = 32;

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

const YUV_SHIFT: u32 = 14;

/// Fixed-point YUV → RGB conversion, one definition for every code path.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct YuvToRgb {
    y_offset: i32,
    y_gain: i32,
    r_from_v: i32,
    g_from_u: i32,
    g_from_v: i32,
    b_from_u: i32,
}

impl YuvToRgb {
    pub fn new(matrix: YuvMatrix, range: YuvRange) -> Self {
        let (kr, kb) = match matrix {
            YuvMatrix::Bt601 => (0.299, 0.114),
            YuvMatrix::Bt709 => (0.2126, 0.0722),
            YuvMatrix::Bt2020 => (0.2627, 0.0593),
        };
        let kg = 1.0 - kr - kb;
        let (y_offset, y_scale, c_scale) = match range {
            YuvRange::Limited => (16, 255.0 / 219.0, 255.0 / 224.0),
            YuvRange::Full => (0, 1.0, 1.0),
        };
        let one = f64::from(1u32 << YUV_SHIFT);
        let fix = |v: f64| (v * one).round() as i32;
        YuvToRgb {
            y_offset,
            y_gain: fix(y_scale),
            r_from_v: fix(2.0 * (1.0 - kr) * c_scale),
            g_from_u: fix(2.0 * kb * (1.0 - kb) / kg * c_scale),
            g_from_v: fix(2.0 * kr * (1.0 - kr) / kg * c_scale),
            b_from_u: fix(2.0 * (1.0 - kb) * c_scale),
        }
    }

    #[inline(always)]
    fn luma_term(&self, y: u8) -> i32 {
        (i32::from(y) - self.y_offset) * self.y_gain + (1 << (YUV_SHIFT - 1))
    }

    #[inline(always)]
    fn chroma_terms(&self, u: u8, v: u8) -> (i32, i32, i32) {
        let u = i32::from(u) - 128;
        let v = i32::from(v) - 128;
        (
            self.r_from_v * v,
            -(self.g_from_u * u + self.g_from_v * v),
            self.b_from_u * u,
        )
    }

    #[inline(always)]
    fn finish(term: i32) -> u8 {
        (term >> YUV_SHIFT).clamp(0, 255) as u8
    }

    /// The RGB value of one YUV sample, rounded to nearest and clamped.
    #[inline(always)]
    pub fn convert(&self, y: u8, u: u8, v: u8) -> [u8; 3] {
        let l = self.luma_term(y);
        let (cr, cg, cb) = self.chroma_terms(u, v);
        [Self::finish(l + cr), Self::finish(l + cg), Self::finish(l + cb)]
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
}

impl Default for HistogramParams {
    fn default() -> Self {
        HistogramParams {
            bins: 10,
            blur: 1,
            subsample: 1,
            columns: 1,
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

    /// Pixels counted in a `width`×`height` frame.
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
}

impl Histogram {
    pub fn strip(&self, strip: usize) -> &[u32] {
        let n = self.params.bins_per_strip();
        &self.counts[strip * n..(strip + 1) * n]
    }
}

// Sums of up to 7 rows of bytes fit in u16 (7·255), and of 7×7 windows too (49·255).
type Sum = u16;

/// RGB rows of a YUV frame, converted once each although the blur reads them several times.
struct RowCache {
    slots: Vec<Vec<u8>>,
    rows: Vec<usize>,
}

impl RowCache {
    fn new(window_rows: usize) -> Self {
        RowCache {
            slots: vec![Vec::new(); window_rows],
            rows: vec![usize::MAX; window_rows],
        }
    }

    fn invalidate(&mut self) {
        self.rows.fill(usize::MAX);
    }

    /// Row `y` as packed bytes: the frame's own row for RGB layouts, a converted RGB row
    /// for YUV ones. Rows of one window never share a slot (slot = y mod window rows).
    fn row<'f>(&'f mut self, frame: &Frame<'f>, y: usize) -> &'f [u8] {
        if frame.format.packed_rgb().is_some() {
            return frame.row(0, y);
        }
        let slot = y % self.slots.len();
        let buf = &mut self.slots[slot];
        if self.rows[slot] != y {
            buf.resize(frame.width * 3, 0);
            convert_row(frame, y, buf);
            self.rows[slot] = y;
        }
        buf
    }
}

/// Computes histograms, reusing its buffers from frame to frame.
pub struct Histogrammer {
    params: HistogramParams,
    // Per channel, blurred sum → that channel's share of the bin index.
    luts: [Box<[u16; 65536]>; 3],
    vsum: Vec<Sum>,
    hsum: Vec<Sum>,
    indices: Vec<u16>,
    cache: RowCache,
}

impl Histogrammer {
    pub fn new(params: HistogramParams) -> Result<Self, HistogramError> {
        params.validate()?;
        let window = params.window();
        let bins = params.bins;
        let max_sum = 255 * window;
        let mut luts = [
            Box::new([0u16; 65536]),
            Box::new([0u16; 65536]),
            Box::new([0u16; 65536]),
        ];
        for sum in 0..=max_sum {
            let bin = channel_bin(sum, window, bins);
            luts[0][sum as usize] = (bin * bins * bins) as u16;
            luts[1][sum as usize] = (bin * bins) as u16;
            luts[2][sum as usize] = bin as u16;
        }
        Ok(Histogrammer {
            params,
            luts,
            vsum: Vec::new(),
            hsum: Vec::new(),
            indices: Vec::new(),
            cache: RowCache::new(2 * params.blur as usize + 1),
        })
    }

    pub fn params(&self) -> &HistogramParams {
        &self.params
    }

    /// The histogram of `frame`.
    pub fn compute(&mut self, frame: &Frame) -> Histogram {
        let mut counts = vec![0u32; self.params.len()];
        let pixels = self.accumulate(frame, &mut counts);
        Histogram {
            params: self.params,
            pixels,
            counts,
        }
    }

    /// Adds the pixels of `frame` to `counts` (of length `params().len()`) and returns how
    /// many were counted.
    pub fn accumulate(&mut self, frame: &Frame, counts: &mut [u32]) -> u64 {
        assert_eq!(counts.len(), self.params.len(), "histogram length");
        self.cache.invalidate();
        let width = frame.width;
        let step = self.params.subsample as usize;
        let n = self.params.bins_per_strip();
        let columns = self.params.columns as usize;
        // Index (among the sampled pixels of a row) where each strip starts, and the end.
        let mut bounds = [0usize; MAX_COLUMNS as usize + 1];
        for (k, bound) in bounds.iter_mut().enumerate().take(columns + 1) {
            *bound = (k * width).div_ceil(columns).div_ceil(step);
        }
        let mut y = 0;
        while y < frame.height {
            self.bin_row(frame, y);
            for k in 0..columns {
                let strip = &mut counts[k * n..(k + 1) * n];
                for &idx in &self.indices[bounds[k]..bounds[k + 1]] {
                    strip[idx as usize] += 1;
                }
            }
            y += step;
        }
        self.params.pixels_counted(width, frame.height)
    }

    /// The bin index (within a strip) of every sampled pixel of row `y`, into `self.indices`.
    fn bin_row(&mut self, frame: &Frame, y: usize) {
        let r = self.params.blur as usize;
        let step = self.params.subsample as usize;
        let width = frame.width;
        let (bpp, [or, og, ob]) = frame.format.packed_rgb().unwrap_or((3, [0, 1, 2]));
        let row_len = width * bpp;

        let vsum = &mut self.vsum;
        vsum.clear();
        vsum.resize(row_len, 0);
        let last = frame.height - 1;
        for dy in 0..=2 * r {
            let row = self.cache.row(frame, (y + dy).saturating_sub(r).min(last));
            for (acc, &v) in vsum.iter_mut().zip(row) {
                *acc += Sum::from(v);
            }
        }

        let indices = &mut self.indices;
        indices.clear();
        indices.resize(width.div_ceil(step), 0);
        let [lr, lg, lb] = &self.luts;
        if step == 1 && width > 2 * r {
            // Horizontal sums of the interior in contiguous passes, the edges by clamping.
            let hsum = &mut self.hsum;
            hsum.clear();
            hsum.resize(row_len, 0);
            let (lo, hi) = (r * bpp, (width - r) * bpp);
            for d in 0..=2 * r {
                let src = &vsum[d * bpp..d * bpp + (hi - lo)];
                for (h, &s) in hsum[lo..hi].iter_mut().zip(src) {
                    *h += s;
                }
            }
            for x in (0..r).chain(width - r..width) {
                for c in 0..bpp {
                    hsum[x * bpp + c] = (0..=2 * r)
                        .map(|dx| vsum[(x + dx).saturating_sub(r).min(width - 1) * bpp + c])
                        .sum();
                }
            }
            for (idx, px) in indices.iter_mut().zip(hsum.chunks_exact(bpp)) {
                *idx = lr[px[or] as usize] + lg[px[og] as usize] + lb[px[ob] as usize];
            }
        } else {
            for (j, idx) in indices.iter_mut().enumerate() {
                let x = j * step;
                let mut s = [0 as Sum; 3];
                for dx in 0..=2 * r {
                    let px = (x + dx).saturating_sub(r).min(width - 1) * bpp;
                    s[0] += vsum[px + or];
                    s[1] += vsum[px + og];
                    s[2] += vsum[px + ob];
                }
                *idx = lr[s[0] as usize] + lg[s[1] as usize] + lb[s[2] as usize];
            }
        }
    }
}

#[inline(always)]
fn put_rgb(out: &mut [u8], k: &YuvToRgb, luma: u8, (cr, cg, cb): (i32, i32, i32)) {
    let l = k.luma_term(luma);
    out[0] = YuvToRgb::finish(l + cr);
    out[1] = YuvToRgb::finish(l + cg);
    out[2] = YuvToRgb::finish(l + cb);
}

/// Converts row `y` of a YUV frame into packed RGB (`out` holds width · 3 bytes).
fn convert_row(frame: &Frame, y: usize, out: &mut [u8]) {
    let k = &frame.yuv;
    let luma = frame.row(0, y);
    match frame.format {
        PixelFormat::I420 | PixelFormat::Nv12 => {
            let (u_row, v_row, c_step) = if frame.format == PixelFormat::I420 {
                (frame.row(1, y / 2), frame.row(2, y / 2), 1)
            } else {
                let uv = frame.row(1, y / 2);
                (uv, &uv[1..], 2)
            };
            for (pair, (out2, y2)) in out.chunks_mut(6).zip(luma.chunks(2)).enumerate() {
                let c = k.chroma_terms(u_row[pair * c_step], v_row[pair * c_step]);
                for (o, &yv) in out2.chunks_exact_mut(3).zip(y2) {
                    put_rgb(o, k, yv, c);
                }
            }
        }
        _ => {
            for (out2, mp) in out.chunks_mut(6).zip(luma.chunks_exact(4)) {
                let c = k.chroma_terms(mp[1], mp[3]);
                for (o, yv) in out2.chunks_exact_mut(3).zip([mp[0], mp[2]]) {
                    put_rgb(o, k, yv, c);
                }
            }
        }
    }
}
