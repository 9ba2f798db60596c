// SPDX-License-Identifier: MPL-2.0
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
// - with `rows` > 1 each strip is cut into cells by the same rule in y: the pixel at row y
//   belongs to cell row `y · rows / height`, and the histogram holds one bins³ block a cell,
//   cell (row r, strip k) at block `r · columns + k` (with `rows = 1`, the strips);
// - with `normalize = gain`, the frame's brightness is the mean of R + G + B over the middle
//   half (`interquartile`) of the pixels at x, y multiples of `gain_grid(width, height)` of the
//   source frame (before any subsampling), ranked by R + G + B; over those m pixels the gain is
//   `g = clamp(round(3 · GAIN_TARGET · 65536 · m / ΣRGB), MIN_GAIN, MAX_GAIN)` in 1/65536ths
//   (`gain_for_sum`), and a blurred channel's bin becomes
//   `min(bins − 1, s · g · bins / (256 · n · 65536))`, with the scale applied as a 16-bit
//   multiplier and shift (`gain_multiplier`, within about a thousandth of a bin): the values are
//   scaled so that the mean is GAIN_TARGET, clipping at the top bin. With `normalize = none` the
//   gain is exactly 1 and the bin is the one above, exactly;
// - with `normalize = memory`, the gain is the one asked for (`set_requested_gain`, by a memory
//   downstream), binned as above except that a channel sum of 255 · n (saturated over the whole
//   window) is the top bin whatever the gain (`channel_bin_normalized`).
//
// The parts: `gain` (the gain and the normalisations), `binning` (the definitions above and
// the integer binner that reproduces them), `rows` (the rows of the frame as planar RGB, and
// the blur), `simd` (the kernels, scalar and vector, chosen once); this file holds the
// parameters and the `Histogrammer`, which counts.

pub mod binning;
pub mod gain;
mod rows;
pub mod simd;
pub mod view;

use std::fmt;

use binning::Binner;
pub use binning::{
    bin_index, channel_bin, channel_bin_gain, channel_bin_normalized, gain_multiplier,
    strip_columns, strip_of,
};
pub use gain::{
    Balance, GAIN_SAMPLES, GAIN_TARGET, Gain, MAX_BALANCE, Normalize, gain_for_sum, gain_grid,
    interquartile,
};
use gain::{GAIN_ONE, MAX_GAIN, MIN_GAIN};
use rows::{RowCache, Sum, box_sum_row, vertical_sum};
use simd::{Bin16, Kernels};
pub use view::{GridView, ZoomedHistogrammer, view_pixels};

use crate::frame::Frame;

pub const MIN_BINS: u32 = 2;
pub const MAX_BINS: u32 = 32;
pub const MAX_BLUR: u32 = 3;
pub const MIN_SUBSAMPLE: u32 = 1;
pub const MAX_SUBSAMPLE: u32 = 16;
pub const MIN_COLUMNS: u32 = 1;
pub const MAX_COLUMNS: u32 = 32;
pub const MIN_ROWS: u32 = 1;
pub const MAX_ROWS: u32 = 8;

/// How a histogram is taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct HistogramParams {
    /// Bins per channel (the histogram has bins³ bins per strip).
    pub bins: u32,
    /// Box blur radius: the window is (2·blur+1)² pixels.
    pub blur: u32,
    /// Count every `subsample`-th pixel in each direction.
    pub subsample: u32,
    /// Vertical strips.
    pub columns: u32,
    /// Rows each strip is cut into: one histogram a cell (strip × row).
    pub rows: u32,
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
            rows: 1,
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
    Gain(u32),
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
            HistogramError::Gain(g) => write!(
                f,
                "gain {} is outside {}..={}",
                f64::from(*g) / f64::from(GAIN_ONE),
                f64::from(MIN_GAIN) / f64::from(GAIN_ONE),
                f64::from(MAX_GAIN) / f64::from(GAIN_ONE)
            ),
        }
    }
}

impl std::error::Error for HistogramError {}

impl fmt::Display for HistogramParams {
    /// As `colorhist` properties: `bins=10 blur=1 subsample=1 columns=1 rows=1
    /// normalize=none`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "bins={} blur={} subsample={} columns={} rows={} normalize={}",
            self.bins, self.blur, self.subsample, self.columns, self.rows, self.normalize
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
        check("columns", self.columns, MIN_COLUMNS, MAX_COLUMNS)?;
        check("rows", self.rows, MIN_ROWS, MAX_ROWS)
    }

    /// Bins in one cell's (or strip's) histogram: bins³.
    pub fn bins_per_strip(&self) -> usize {
        (self.bins as usize).pow(3)
    }

    /// Cells: columns · rows.
    pub fn cells(&self) -> usize {
        self.columns as usize * self.rows as usize
    }

    /// Length of the whole histogram: columns · rows · bins³.
    pub fn len(&self) -> usize {
        self.cells() * self.bins_per_strip()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Pixels in the blur window.
    pub fn window(&self) -> u32 {
        (2 * self.blur + 1).pow(2)
    }

    /// Whether histograms taken with `self` and `other` can be compared: the same layout and
    /// compatible normalisations (`Normalize::compatible`). The decimation is not part of it:
    /// like the frame's size, it changes how many pixels are counted, not what a bin means, and
    /// `colorhist` picks it from each stream's size.
    pub fn bins_alike(&self, other: &HistogramParams) -> bool {
        self.normalize.compatible(other.normalize)
            && HistogramParams {
                normalize: other.normalize,
                subsample: other.subsample,
                ..*self
            } == *other
    }

    /// What `bins_alike` compares, as `colorhist` properties: `bins=10 blur=1 columns=1
    /// rows=1 normalize=none`.
    pub fn layout(&self) -> String {
        format!(
            "bins={} blur={} columns={} rows={} normalize={}",
            self.bins, self.blur, self.columns, self.rows, self.normalize
        )
    }

    /// Pixels counted in a `width`×`height` frame: those of the decimated frame.
    pub fn pixels_counted(&self, width: usize, height: usize) -> u64 {
        let s = self.subsample as usize;
        (width.div_ceil(s) * height.div_ceil(s)) as u64
    }
}

/// The smallest decimation k (1 to `MAX_SUBSAMPLE`) that leaves at most `max_samples` pixels of
/// a `width`×`height` frame, ⌈width/k⌉·⌈height/k⌉; `MAX_SUBSAMPLE` when none does.
pub fn subsample_for(width: usize, height: usize, max_samples: u64) -> u32 {
    (MIN_SUBSAMPLE..=MAX_SUBSAMPLE)
        .find(|&k| {
            let k = k as usize;
            (width.div_ceil(k) as u64) * (height.div_ceil(k) as u64) <= max_samples
        })
        .unwrap_or(MAX_SUBSAMPLE)
}

/// A colour histogram of one frame: `columns` · `rows` cells of bins³ counts each.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Histogram {
    pub params: HistogramParams,
    /// Pixels counted, over all strips.
    pub pixels: u64,
    /// Cell after cell (row after row of strips), bin `(r·bins + g)·bins + b` within a cell.
    pub counts: Vec<u32>,
    /// The gain the values were scaled by before binning (1 with `Normalize::None`).
    pub gain: Gain,
    /// With `Normalize::Memory`, the white balance on top of the gain (`Balance::ONE` else).
    pub balance: Balance,
}

impl Histogram {
    /// The counts of cell `strip` (row · columns + strip of the row; with one row, the strip).
    pub fn strip(&self, strip: usize) -> &[u32] {
        let n = self.params.bins_per_strip();
        &self.counts[strip * n..(strip + 1) * n]
    }
}

// Copies of the histogram that consecutive pixels count into in turn: flat regions put runs of
// pixels in one bin, and a single copy would make each count wait for the previous one. Every
// copy is merged (read and cleared) at each frame, so a cell gets no more copies than its
// pixels fill (`lanes_for`): small cells of a decimated frame have more counters than pixels.
const MAX_LANES: usize = 8;
const MIN_LANES: usize = 2;
// Above this many counters (all copies), one copy is used so the scratch stays small.
const MAX_LANE_COUNTERS: usize = 1 << 19;

/// The copies of the counters for cells of `cell_pixels` pixels, `columns` strips of `span`
/// counters each: a power of two from `MIN_LANES` to `MAX_LANES`, about as many as the pixels
/// fill, and one when that many would pass `MAX_LANE_COUNTERS`.
fn lanes_for(cell_pixels: usize, span: usize, columns: usize) -> usize {
    let fill = (cell_pixels / span).max(1);
    let lanes = (1usize << fill.ilog2()).clamp(MIN_LANES, MAX_LANES);
    if columns * span * lanes <= MAX_LANE_COUNTERS {
        lanes
    } else {
        1
    }
}
// Rows binned before they are counted, strip by strip, when there are several strips.
const ROW_BLOCK: usize = 16;

/// Computes histograms, reusing its buffers from frame to frame.
pub struct Histogrammer {
    params: HistogramParams,
    // R's, G's and B's, and the gains they bin with.
    binners: [Binner; 3],
    binner_gains: [Gain; 3],
    // With `Normalize::Memory`: the gain and the balance asked for.
    requested_gain: Gain,
    requested_balance: Balance,
    vsum: Vec<Sum>,
    hsum: Vec<Sum>,
    indices: Vec<u16>,
    lanes: Vec<u32>,
    // Whether `lanes` may hold counts: a frame's counting was cut short (by a panic).
    lanes_dirty: bool,
    cache: RowCache,
    // The kernels, chosen when the histogrammer is made.
    kernels: Kernels,
}

impl Histogrammer {
    /// A histogrammer with the fastest kernels this CPU runs (the scalar ones when
    /// `NOVELTY_FORCE_SCALAR` is set).
    pub fn new(params: HistogramParams) -> Result<Self, HistogramError> {
        Self::with_kernels(params, Kernels::detect())
    }

    /// A histogrammer with the scalar kernels alone, whatever the CPU.
    pub fn scalar(params: HistogramParams) -> Result<Self, HistogramError> {
        Self::with_kernels(params, Kernels::scalar())
    }

    fn with_kernels(params: HistogramParams, kernels: Kernels) -> Result<Self, HistogramError> {
        params.validate()?;
        Ok(Histogrammer {
            params,
            binners: std::array::from_fn(|_| {
                Binner::new(params.window(), params.bins, Gain::ONE, params.normalize)
            }),
            binner_gains: [Gain::ONE; 3],
            requested_gain: Gain::ONE,
            requested_balance: Balance::ONE,
            vsum: Vec::new(),
            hsum: Vec::new(),
            indices: Vec::new(),
            lanes: Vec::new(),
            lanes_dirty: false,
            cache: RowCache::new(2 * params.blur as usize + 1, kernels),
            kernels,
        })
    }

    pub fn params(&self) -> &HistogramParams {
        &self.params
    }

    /// With `normalize = memory`: the gain the next frames are binned with.
    pub fn set_requested_gain(&mut self, gain: Gain) {
        self.requested_gain = gain;
    }

    /// With `normalize = memory`: the white balance the next frames are binned with.
    pub fn set_requested_balance(&mut self, balance: Balance) {
        self.requested_balance = balance;
    }

    /// The white balance frames are binned with: the one asked for with `normalize = memory`,
    /// else none.
    pub fn frame_balance(&self) -> Balance {
        match self.params.normalize {
            Normalize::Memory => self.requested_balance,
            Normalize::None | Normalize::Gain => Balance::ONE,
        }
    }

    /// The histogram of `frame`.
    pub fn compute(&mut self, frame: &Frame) -> Histogram {
        let (gain, balance) = (self.frame_gain(frame), self.frame_balance());
        // Written in order, not added to zeros: the histogram is a new vector every frame (its
        // meta takes it), and zeroing 60,000 counts first cost as much as a fifth of counting.
        let mut counts = Vec::with_capacity(self.params.len());
        self.use_gains(balance.channel_gains(gain));
        let pixels = self.count(frame, Counts::Extend(&mut counts));
        debug_assert_eq!(counts.len(), self.params.len());
        Histogram {
            params: self.params,
            pixels,
            counts,
            gain,
            balance,
        }
    }

    /// The gain `frame` is binned with: `GAIN_ONE` without normalisation, else the one that
    /// brings its mean brightness to `GAIN_TARGET`.
    pub fn frame_gain(&mut self, frame: &Frame) -> Gain {
        match self.params.normalize {
            Normalize::None => Gain::ONE,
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
        let g = gain_grid(frame.width(), frame.height());
        let w = frame.width().div_ceil(g);
        let mut levels = [0u32; 766];
        for y in (0..frame.height()).step_by(g) {
            let row = self.cache.sparse_row(frame, y, g);
            let (r, rest) = row.split_at(w);
            let (gr, b) = rest.split_at(w);
            for ((&r, &g), &b) in r.iter().zip(gr).zip(b) {
                levels[usize::from(r) + usize::from(g) + usize::from(b)] += 1;
            }
        }
        interquartile(&levels)
    }

    fn use_gains(&mut self, gains: [Gain; 3]) {
        for ((binner, had), gain) in self
            .binners
            .iter_mut()
            .zip(&mut self.binner_gains)
            .zip(gains)
        {
            if gain != *had {
                *binner = Binner::new(
                    self.params.window(),
                    self.params.bins,
                    gain,
                    self.params.normalize,
                );
                *had = gain;
            }
        }
    }

    /// Adds the pixels of `frame`, binned with `gain` (as `frame_gain` gives it), to `counts`
    /// (of length `params().len()`) and returns how many were counted.
    ///
    /// # Panics
    /// When `counts` has the wrong length.
    pub fn accumulate(&mut self, frame: &Frame, gain: Gain, counts: &mut [u32]) -> u64 {
        assert_eq!(counts.len(), self.params.len(), "histogram length");
        self.use_gains([gain; 3]);
        self.count(frame, Counts::Add(counts))
    }

    fn count(&mut self, frame: &Frame, counts: Counts) -> u64 {
        #[cfg(target_arch = "x86_64")]
        if self.kernels.avx2() {
            // SAFETY: the AVX2 kernels are chosen only when the CPU has AVX2.
            return unsafe { self.count_avx2(frame, counts) };
        }
        self.count_generic(frame, counts)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn count_avx2(&mut self, frame: &Frame, counts: Counts) -> u64 {
        self.count_generic(frame, counts)
    }

    #[inline(always)]
    fn count_generic(&mut self, frame: &Frame, mut counts: Counts) -> u64 {
        self.cache.invalidate();
        let step = self.params.subsample as usize;
        let n = self.params.bins_per_strip();
        let columns = self.params.columns as usize;
        let cell_rows = self.params.rows as usize;
        // The decimated frame: every `step`-th pixel of every `step`-th row.
        let (width, height) = (frame.width().div_ceil(step), frame.height().div_ceil(step));
        // Decimated column i is source column i · step; where each strip starts, and the end;
        // the same for the rows of cells.
        let mut bounds = [0usize; MAX_COLUMNS as usize + 1];
        for (k, bound) in bounds.iter_mut().enumerate().take(columns + 1) {
            *bound = strip_columns(k, frame.width(), columns)
                .start
                .div_ceil(step);
        }
        let mut row_bounds = [0usize; MAX_ROWS as usize + 1];
        for (k, bound) in row_bounds.iter_mut().enumerate().take(cell_rows + 1) {
            *bound = strip_columns(k, frame.height(), cell_rows)
                .start
                .div_ceil(step);
        }
        // Each strip's counters span a power of two, so that masking the index proves it in
        // bounds and the counting loop needs no checks. One row of cells is counted at a time,
        // in the counters of its strips.
        let span = n.next_power_of_two();
        let lanes = lanes_for(width * height / (columns * cell_rows), span, columns);
        let count = match lanes {
            8 => count_strip::<8>,
            4 => count_strip::<4>,
            2 => count_strip::<2>,
            _ => count_strip::<1>,
        };
        let mask = span * lanes - 1;
        // The counters are zero between frames (the merge below clears what it reads), so a
        // frame touches them once, not once more to zero them: at a decimated frame there are
        // more counters than pixels.
        if self.lanes_dirty || self.lanes.len() != columns * span * lanes {
            self.lanes.clear();
            self.lanes.resize(columns * span * lanes, 0);
        }
        self.lanes_dirty = true;
        // Rows are binned a block at a time and then counted strip by strip, so that one
        // strip's counters stay in the L1 cache for a whole block.
        let block = if columns == 1 { 1 } else { ROW_BLOCK };
        let mut indices = std::mem::take(&mut self.indices);
        indices.resize(block * width, 0);
        for cell_row in 0..cell_rows {
            let (first, end) = (row_bounds[cell_row], row_bounds[cell_row + 1]);
            for y0 in (first..end).step_by(block) {
                let rows = block.min(end - y0);
                for (dy, out) in indices.chunks_exact_mut(width).take(rows).enumerate() {
                    self.bin_row(frame, y0 + dy, width, height, out);
                }
                for k in 0..columns {
                    let strip = &mut self.lanes[k * (mask + 1)..(k + 1) * (mask + 1)];
                    let block_rows = indices.chunks_exact(width).take(rows);
                    count(strip, block_rows, bounds[k]..bounds[k + 1], span);
                }
            }
            for k in 0..columns {
                let lanes_of = &mut self.lanes[k * (mask + 1)..(k + 1) * (mask + 1)];
                let (strip, skip) = match &mut counts {
                    Counts::Add(counts) => {
                        let at = (cell_row * columns + k) * n;
                        (&mut counts[at..at + n], 0)
                    }
                    Counts::Extend(counts) => {
                        // The first copy of the counters as they are, the others added.
                        let start = counts.len();
                        counts.extend(lanes_of[..n].iter_mut().map(std::mem::take));
                        (&mut counts[start..], 1)
                    }
                };
                for copy in lanes_of.chunks_exact_mut(span).skip(skip) {
                    for (c, l) in strip.iter_mut().zip(copy) {
                        *c += std::mem::take(l);
                    }
                }
            }
        }
        self.indices = indices;
        self.lanes_dirty = false;
        (width * height) as u64
    }

    /// The bin index (within its strip) of every pixel of the (decimated) frame, row after row,
    /// into `out`: the same blur, bins, colorimetry and `gain` (the histogram's) as the
    /// histogram, and its `balance`, for back-projection.
    pub fn bin_map(&mut self, frame: &Frame, gain: Gain, balance: Balance, out: &mut Vec<u16>) {
        self.use_gains(balance.channel_gains(gain));
        #[cfg(target_arch = "x86_64")]
        if self.kernels.avx2() {
            // SAFETY: the AVX2 kernels are chosen only when the CPU has AVX2.
            unsafe { self.bin_map_avx2(frame, out) };
            return;
        }
        self.bin_map_generic(frame, out);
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
        let (width, height) = (frame.width().div_ceil(step), frame.height().div_ceil(step));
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
        if let [
            Binner::Multiply16 {
                mul: mr,
                shift: sr,
                top,
                saturated: tr,
            },
            Binner::Multiply16 {
                mul: mg,
                shift: sg,
                saturated: tg,
                ..
            },
            Binner::Multiply16 {
                mul: mb,
                shift: sb,
                saturated: tb,
                ..
            },
        ] = &self.binners
        {
            let binner = Bin16 {
                mul: [*mr, *mg, *mb],
                shift: [*sr, *sg, *sb],
                saturated: [*tr, *tg, *tb],
                top: *top,
                gr: gr as u16,
                gg: gg as u16,
            };
            self.kernels.bin16(binner, [h_r, h_g, h_b], indices);
            return;
        }
        let [br, bg, bb] = &self.binners;
        for (((idx, &sr), &sg), &sb) in px {
            *idx = (br.bin(sr.into()) * gr + bg.bin(sg.into()) * gg + bb.bin(sb.into())) as u16;
        }
    }
}

/// Where a frame's counts go: added to a histogram's, or appended, in order, to a vector
/// that ends holding the histogram.
enum Counts<'a> {
    Add(&'a mut [u32]),
    Extend(&'a mut Vec<u32>),
}

/// Counts the bin indices in `columns` of each of `rows` into `strip`: `L` copies of the
/// strip's histogram (copy `lane` of bin b is counter lane · span + b, so that the copies of a
/// bin are a span apart and the merge adds whole vectors of bins). `strip`'s length is a power
/// of two, so that masking an index proves it in bounds.
/// Not inlined: within the frame's loop, each row's few pixels of a strip began with a dozen
/// registers reloaded from the stack.
#[inline(never)]
fn count_strip<'a, const L: usize>(
    strip: &mut [u32],
    rows: std::iter::Take<std::slice::ChunksExact<'a, u16>>,
    columns: std::ops::Range<usize>,
    span: usize,
) {
    let mask = strip.len() - 1;
    debug_assert!(strip.len().is_power_of_two());
    for row in rows {
        let indices = &row[columns.clone()];
        let mut groups = indices.chunks_exact(L);
        for g in &mut groups {
            for (lane, &idx) in g.iter().enumerate() {
                strip[(idx as usize + lane * span) & mask] += 1;
            }
        }
        for &idx in groups.remainder() {
            strip[idx as usize & mask] += 1;
        }
    }
}

/// Σ `values` in u64 (a histogram's counts: the pixels it counted), in eight lanes, which the compiler keeps in vectors (a single running
/// sum was a widening add at a time); with AVX2's wider vectors when the CPU has them.
pub fn total_count(values: &[u32]) -> u64 {
    #[cfg(target_arch = "x86_64")]
    if crate::simd::level().avx2() {
        // SAFETY: the level is AVX2 only when the CPU has it.
        return unsafe { total_count_avx2(values) };
    }
    total_count_generic(values)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn total_count_avx2(values: &[u32]) -> u64 {
    total_count_generic(values)
}

#[inline(always)]
fn total_count_generic(values: &[u32]) -> u64 {
    const LANES: usize = 8;
    let mut lanes = [0u64; LANES];
    let mut groups = values.chunks_exact(LANES);
    for g in &mut groups {
        for (l, &v) in lanes.iter_mut().zip(g) {
            *l += u64::from(v);
        }
    }
    let tail: u64 = groups.remainder().iter().map(|&v| u64::from(v)).sum();
    lanes.iter().sum::<u64>() + tail
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_counts_are_summed_whole_past_u32_and_in_any_length() {
        // Lengths about the lanes' eight, and counts whose sum overflows u32.
        for len in [0usize, 1, 7, 8, 9, 15, 16, 17, 1003] {
            let values: Vec<u32> = (0..len as u32)
                .map(|i| u32::MAX - i.wrapping_mul(2_654_435_761))
                .collect();
            let want: u64 = values.iter().map(|&v| u64::from(v)).sum();
            assert_eq!(total_count(&values), want, "{len} counts");
            assert_eq!(
                total_count_generic(&values),
                want,
                "{len} counts, without vectors"
            );
        }
    }

    #[test]
    fn the_automatic_decimation_is_the_least_that_fits_the_budget() {
        // 1080p within 320×240 = 76 800: k = 6 (320×180 = 57 600; k = 5 leaves 82 944).
        assert_eq!(subsample_for(1920, 1080, 76_800), 6);
        assert_eq!(subsample_for(1280, 720, 76_800), 4);
        assert_eq!(subsample_for(640, 480, 76_800), 2);
        assert_eq!(subsample_for(320, 240, 76_800), 1);
        // 4K: k = 11 (350×197 = 68 950; k = 10 leaves 82 944).
        assert_eq!(subsample_for(3840, 2160, 76_800), 11);
        // 8K needs 17: the most is 16.
        assert_eq!(subsample_for(7680, 4320, 76_800), MAX_SUBSAMPLE);
        // Within VGA's 307 200, 1080p takes k = 3 (640×360; k = 2 leaves 518 400).
        assert_eq!(subsample_for(1920, 1080, 307_200), 3);
        assert_eq!(subsample_for(641, 480, 307_200), 2);
        // The budget is inclusive, and the grid rounds up: 7×5 at k = 2 is 4×3.
        assert_eq!(subsample_for(7, 5, 12), 2);
        assert_eq!(subsample_for(7, 5, 11), 3);
        // Nothing fits: the largest decimation.
        assert_eq!(subsample_for(7680, 4320, 1000), MAX_SUBSAMPLE);
    }

    #[test]
    fn a_cell_gets_the_counter_copies_its_pixels_fill() {
        // tests/colorhist.rs counts with each of these against the reference.
        assert_eq!(lanes_for(96 * 64, 64, 1), 8);
        assert_eq!(lanes_for(24 * 16, 64, 1), 4);
        assert_eq!(lanes_for(8 * 16, 64, 1), 2);
        assert_eq!(lanes_for(96 * 8 / 12, 32 * 32 * 32, 12), 1);
        // The default at 1080p (every 6th pixel, 12 × 5 cells of 10³ bins), and the budget
        // before it (every 5th): two copies. (One copy, for cells with fewer pixels than
        // counters, measured no faster in the 1080p chain.)
        assert_eq!(lanes_for(320 * 180 / 60, 1024, 12), 2);
        assert_eq!(lanes_for(384 * 216 / 60, 1024, 12), 2);
    }

    #[test]
    fn histograms_of_other_decimations_compare() {
        let a = HistogramParams::default();
        let b = HistogramParams { subsample: 3, ..a };
        assert!(a.bins_alike(&b) && b.bins_alike(&a));
        let c = HistogramParams { columns: 2, ..b };
        assert!(!a.bins_alike(&c));
    }
}
