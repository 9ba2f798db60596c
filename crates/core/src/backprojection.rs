// SPDX-License-Identifier: MPL-2.0
// Where in the image the change is: the paper's Algorithm 2, in plain Rust. Per bin, the
// relative excess of the actual count over the expected one; pixels whose (blurred) colour
// falls in a bin over the ratio threshold τ form the change mask; 8-connected regions of at
// least λ pixels are kept. A per-pixel counter adds the temporal filter the paper asks for:
// a pixel counts only once it has been in the mask that many consecutive frames.

use std::ops::Range;

use crate::frame::Frame;
use crate::histogram::{
    Balance, Gain, HistogramError, HistogramParams, Histogrammer, MAX_COLUMNS, strip_columns,
    strip_of,
};
use crate::paint::Area;

mod heat_map;
mod look_up;
mod window;

pub use heat_map::HeatMap;
use look_up::{TABLE_PAD, look_up};
pub use window::Window;

/// How the mask is made from the bins flagged in the changed cells.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Method {
    /// The paper's Algorithm 2: every pixel of a flagged bin.
    #[default]
    Paper,
    /// Each pixel of a flagged bin weighs the share of its bin's pixels the memory did not
    /// expect (its excess); the mask is the pixels whose neighbourhood (`density_radius`) has
    /// a mean weight of at least `DENSITY`: the object's pixels, which are unexpected together,
    /// and not the scattered pixels elsewhere in the cell that share its colours.
    Density,
}

/// With `Method::Density`: the mean weight (0 … 1) a pixel's neighbourhood needs. Of 0.25,
/// 0.35 and 0.5 (and radii of a 48th and a 96th of the frame), 0.35 and a 48th gave the
/// photographic room's masks their best F1 (changeoverlay.md).
pub const DENSITY: f64 = 0.35;

/// With `Method::Density`: the radius of a pixel's neighbourhood in a `w`×`h` frame, a 48th of
/// its smaller side (at least 1), so that the mask is the same at any resolution.
pub fn density_radius(w: usize, h: usize) -> usize {
    (w.min(h) / 48).clamp(1, 127)
}

/// Columns of the density mask's blocks, each left out whole where no window centred in it
/// can reach its limit.
const DENSE_BLOCK: usize = 32;

/// A kept region: its bounding box and its number of pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Region {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
    pub area: u32,
}

impl Region {
    /// The region's bounding box, in pixels.
    pub fn bounds(&self) -> Area {
        Area {
            x0: self.x as usize,
            y0: self.y as usize,
            x1: (self.x + self.width) as usize,
            y1: (self.y + self.height) as usize,
        }
    }
}

/// The relative excess of each bin: (actual − expected) / (expected + 1). The +1 keeps a
/// colour the memory never saw finite (its excess is then its count).
pub fn bin_excess(actual: &[u32], expected: &[f32], out: &mut Vec<f32>) {
    out.clear();
    out.extend(
        actual
            .iter()
            .zip(expected)
            .map(|(&a, &e)| (a as f32 - e) / (e.max(0.0) + 1.0)),
    );
}

/// The heat map's grey level for a bin of excess `e`: 255 / (1 + e), so no excess is white
/// and the larger the excess the darker (the paper's Fig. 5c).
pub fn heat_level(e: f32) -> u8 {
    (255.0 / (1.0 + e.max(0.0))).round() as u8
}

/// Scored by strips: keeps the flags of only the strips whose own score is over `threshold`,
/// by setting the excess of every other strip's bins (`bins_per_strip` each) below any ratio
/// threshold. `strip_scores` must have one score a strip; otherwise nothing is changed and
/// `false` is returned.
pub fn keep_changed_strips(
    excess: &mut [f32],
    strip_scores: impl ExactSizeIterator<Item = f32>,
    threshold: f64,
    bins_per_strip: usize,
) -> bool {
    clear_strips(
        excess,
        strip_scores.map(|score| f64::from(score) <= threshold),
        bins_per_strip,
    )
}

/// Sets the excess of the strips (cells) `cleared` says below any ratio threshold, so that
/// nothing of them is flagged: `cleared` has one entry a strip; otherwise nothing is changed and
/// `false` is returned.
pub fn clear_strips(
    excess: &mut [f32],
    cleared: impl ExactSizeIterator<Item = bool>,
    bins_per_strip: usize,
) -> bool {
    if cleared.len() * bins_per_strip != excess.len() {
        return false;
    }
    for (strip, clear) in excess.chunks_exact_mut(bins_per_strip).zip(cleared) {
        if clear {
            strip.fill(f32::MIN);
        }
    }
    true
}

/// Back-projects histogram deviations onto frames, keeping its buffers between frames.
pub struct BackProjector {
    params: HistogramParams,
    histogrammer: Histogrammer,
    // The gain and the balance of the histogram being back-projected (`colorhist normalize`).
    gain: Gain,
    balance: Balance,
    bins: Vec<u16>,
    // One row of the change mask: 1 for the pixels in it, else 0.
    row_mask: Vec<u8>,
    // Consecutive frames each pixel has been in the mask, kept while `persistence` > 1.
    held: Vec<u16>,
    held_size: (usize, usize),
    // KEPT for the pixels of kept regions, else 0, for a frame of `labels_size`; `kept` lists
    // them as runs, so that the next frame of that size clears just those.
    labels: Vec<u8>,
    labels_size: (usize, usize),
    kept: Vec<Span>,
    // The mask's horizontal runs, row after row, and their union-find forest.
    spans: Vec<Span>,
    parent: Vec<u32>,
    stats: Vec<Region>,
    // Per cell, a power of two of flags (with `Method::Paper` 1 where the bin's excess is over
    // the ratio threshold, with `Method::Density` its weight, else 0).
    flags: Vec<u8>,
    method: Method,
    // With `Method::Density`: each pixel's weight, and its row's sums over the neighbourhood.
    // `column_sums` its columns' sums over the window's rows, `prefix` their prefix sums across
    // a row, `across` and `limit` what a window must sum to.
    weight: Vec<u8>,
    column_sums: Vec<u16>,
    prefix: Vec<u32>,
    across: Vec<u32>,
    limit: Vec<u32>,
    // Per block of `DENSE_BLOCK` columns, the prefix sums of the column sums and the least
    // of its windows' limits across.
    block_sums: Vec<u32>,
    block_least: Vec<u32>,
    // Per strip, the run of `runs` it lies in: None for a strip with no flagged bin, whose
    // pixels cannot be in the mask and are not binned.
    strip_run: Vec<Option<usize>>,
    // Consecutive strips with flagged bins, each binned on its own (`run_bins`, reused).
    runs: Vec<Run>,
    run_bins: Vec<Vec<u16>>,
    // Whether the last `find` read the whole frame's map (`bins`) rather than the runs' own.
    whole_map: bool,
}

/// Strips `strips` of the frame, whose pixels are columns `x0..x1`, binned as columns
/// `first..first + width` (the blur's margin either side, within the frame).
#[derive(Clone, Debug)]
struct Run {
    strips: Range<usize>,
    first: usize,
    width: usize,
}

/// A run of mask pixels `x0..x1` of row `y`.
#[derive(Clone, Copy, Debug)]
struct Span {
    y: u32,
    x0: u32,
    x1: u32,
}

/// What one frame's back-projection found.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Changes {
    pub regions: Vec<Region>,
}

impl BackProjector {
    /// For histograms taken with `params`; back-projection works at full resolution with the
    /// same bins, blur and strips (`subsample` is not applied to the pixels).
    pub fn new(params: HistogramParams) -> Result<Self, HistogramError> {
        let full = HistogramParams {
            subsample: 1,
            ..params
        };
        Ok(BackProjector {
            params,
            histogrammer: Histogrammer::new(full)?,
            gain: Gain::ONE,
            balance: Balance::ONE,
            bins: Vec::new(),
            row_mask: Vec::new(),
            held: Vec::new(),
            held_size: (0, 0),
            labels: Vec::new(),
            labels_size: (0, 0),
            kept: Vec::new(),
            spans: Vec::new(),
            parent: Vec::new(),
            stats: Vec::new(),
            flags: Vec::new(),
            method: Method::Paper,
            weight: Vec::new(),
            column_sums: Vec::new(),
            prefix: Vec::new(),
            across: Vec::new(),
            limit: Vec::new(),
            block_sums: Vec::new(),
            block_least: Vec::new(),
            strip_run: Vec::new(),
            runs: Vec::new(),
            run_bins: Vec::new(),
            whole_map: false,
        })
    }

    pub fn params(&self) -> &HistogramParams {
        &self.params
    }

    /// How the mask is made from the flagged bins, from the next `find` on.
    pub fn set_method(&mut self, method: Method) {
        self.method = method;
    }

    /// Bins the pixels with `gain`, the gain the histogram meta records, until told otherwise.
    pub fn set_gain(&mut self, gain: Gain) {
        self.gain = gain;
    }

    /// Bins the pixels with `balance` on top of the gain, the balance the histogram meta
    /// records, until told otherwise.
    pub fn set_balance(&mut self, balance: Balance) {
        self.balance = balance;
    }

    /// Each pixel's bin (within its strip), as `colorhist` bins it. `find` does not make
    /// this map: it bins only the strips that can hold changed pixels (`find_and_map` does).
    pub fn bin_map(&mut self, frame: &Frame) -> &[u16] {
        self.histogrammer
            .bin_map(frame, self.gain, self.balance, &mut self.bins);
        &self.bins
    }

    /// The global bin index (cell · bins³ + bin) of pixel `i` of the last `bin_map`, for a
    /// frame `width`×`height`.
    #[inline]
    pub fn global_bin(&self, i: usize, width: usize, height: usize) -> usize {
        let n = self.params.bins_per_strip();
        let cell = strip_of(i / width, height, self.params.rows) * self.params.columns as usize
            + strip_of(i % width, width, self.params.columns);
        cell * n + self.bins[i] as usize
    }

    /// `levels[global_bin(i)]` for every pixel i of the last `bin_map` (of a frame `width`×
    /// `height`), row after row, into `out`; `u16::MAX` where `levels` has no such bin. Made a
    /// row at a time and a strip at a time, each row's cells worked out once: by pixel,
    /// `global_bin`'s divisions were most of what a heat map of every frame cost to paint.
    pub fn pixel_levels(&self, levels: &[u8], width: usize, height: usize, out: &mut Vec<u16>) {
        let n = self.params.bins_per_strip();
        let columns = self.params.columns as usize;
        out.clear();
        if self.bins.len() < width * height {
            out.resize(width * height, u16::MAX);
            return;
        }
        out.reserve(width * height);
        for (y, row) in self.bins[..width * height]
            .chunks_exact(width.max(1))
            .enumerate()
        {
            let base = strip_of(y, height, self.params.rows) * columns;
            // The row strip by strip: the columns of strip k are those `strip_of` puts in it.
            for k in 0..columns {
                let cell = (base + k) * n;
                out.extend(row[strip_columns(k, width, columns)].iter().map(|&bin| {
                    levels
                        .get(cell + usize::from(bin))
                        .map_or(u16::MAX, |&g| u16::from(g))
                }));
            }
        }
    }

    /// `shade[levels[global_bin(i)]]` for every pixel i of the last `bin_map` (of a frame
    /// `width`×`height`) into one byte a pixel of `plane`: row y at `(y0 + y) · stride + x0`.
    /// What `pixel_levels` and painting those levels do for a frame's luma, in one pass, the
    /// pixels looked up eight at a time where the CPU has AVX2 (by the pixel the two took
    /// about a quarter each of a heat map's cost). False, with nothing written, where the
    /// last map does not cover the frame, `levels` has not a level for every bin of every
    /// cell, or `plane` is too small. `table` is room for the cells' shades, kept by the
    /// caller from frame to frame.
    #[allow(clippy::too_many_arguments)]
    pub fn shade_rows(
        &self,
        levels: &[u8],
        shade: &[u8; 256],
        (width, height): (usize, usize),
        plane: &mut [u8],
        stride: usize,
        (x0, y0): (usize, usize),
        table: &mut Vec<u8>,
    ) -> bool {
        let n = self.params.bins_per_strip();
        let (columns, rows) = (self.params.columns as usize, self.params.rows);
        let fits = width == 0
            || height == 0
            || (stride >= x0 + width && plane.len() >= (y0 + height - 1) * stride + x0 + width);
        if self.bins.len() < width * height || levels.len() < self.params.cells() * n || !fits {
            return false;
        }
        // Each cell's shades over a power of two of bins, so that a bin masked to it stays
        // in its cell's, and the pad the lookup reads past the last.
        let span = n.next_power_of_two();
        table.clear();
        table.resize(self.params.cells() * span + TABLE_PAD, 0);
        for (cell, out) in table.chunks_exact_mut(span).enumerate() {
            for (o, &l) in out.iter_mut().zip(&levels[cell * n..(cell + 1) * n]) {
                *o = shade[usize::from(l)];
            }
        }
        let level = crate::simd::level();
        for y in 0..height {
            let base = strip_of(y, height, rows) * columns;
            let at = (y0 + y) * stride + x0;
            let (bins, out) = (
                &self.bins[y * width..(y + 1) * width],
                &mut plane[at..at + width],
            );
            for k in 0..columns {
                let xs = strip_columns(k, width, columns);
                let mask = (span - 1) as u16;
                let (b, o) = (&bins[xs.clone()], &mut out[xs]);
                look_up(level, table, (base + k) * span, mask, b, o);
            }
        }
        true
    }

    /// Finds the changed regions of `frame`: pixels of bins whose excess is over `tau`, held
    /// for `persistence` consecutive frames, in 8-connected regions of at least `min_area`.
    /// Afterwards `is_changed(i)` tells whether pixel i belongs to a kept region.
    pub fn find(
        &mut self,
        frame: &Frame,
        excess: &[f32],
        tau: f32,
        min_area: u32,
        persistence: u32,
    ) -> Changes {
        self.whole_map = false;
        self.flag_bins(excess, tau);
        self.map_runs(frame);
        self.finish(frame, min_area, persistence)
    }

    /// As `find`, and makes the whole frame's `bin_map` on the way, which the mask then reads:
    /// each pixel binned once where `find` and `bin_map` (a heat map) would bin the flagged
    /// strips twice.
    pub fn find_and_map(
        &mut self,
        frame: &Frame,
        excess: &[f32],
        tau: f32,
        min_area: u32,
        persistence: u32,
    ) -> Changes {
        self.whole_map = true;
        self.flag_bins(excess, tau);
        self.histogrammer
            .bin_map(frame, self.gain, self.balance, &mut self.bins);
        let w = frame.width();
        for run in &mut self.runs {
            run.first = 0;
            run.width = w;
        }
        self.finish(frame, min_area, persistence)
    }

    fn finish(&mut self, frame: &Frame, min_area: u32, persistence: u32) -> Changes {
        let (w, h) = (frame.width(), frame.height());
        self.mark(w, h, persistence);
        let regions = self.label_regions(w, h, min_area);
        Changes { regions }
    }

    /// Flags the bins whose excess is over `tau`, and groups the strips that have any (in any
    /// of their cells) into runs of consecutive strips.
    fn flag_bins(&mut self, excess: &[f32], tau: f32) {
        let n = self.params.bins_per_strip();
        let columns = self.params.columns as usize;
        // A power of two of flags per cell, so that masking a pixel's bin keeps it in its
        // cell's; and the pad the lookup's gather reads past the last.
        let span = n.next_power_of_two();
        self.flags.clear();
        self.flags.resize(self.params.cells() * span + TABLE_PAD, 0);
        let mut flagged = [false; MAX_COLUMNS as usize];
        for (k, flags) in self.flags.chunks_exact_mut(span).enumerate() {
            let cell = excess.get(k * n..).unwrap_or_default();
            for (f, &e) in flags.iter_mut().zip(cell.iter().take(n)) {
                // Not flagged unless over τ (a NaN excess included).
                *f = if e > tau {
                    match self.method {
                        Method::Paper => 1,
                        // The share of the bin's pixels that the memory did not expect: with
                        // an excess of (a − e) / (e + 1), about (a − e) / a.
                        Method::Density => ((255.0 * e / (1.0 + e)).round() as u8).max(1),
                    }
                } else {
                    0
                };
                flagged[k % columns] |= e > tau;
            }
        }
        self.strip_run.clear();
        self.runs.clear();
        for (k, &any) in flagged[..columns].iter().enumerate() {
            if !any {
                self.strip_run.push(None);
                continue;
            }
            match self.runs.last_mut() {
                Some(run) if run.strips.end == k => run.strips.end += 1,
                _ => self.runs.push(Run {
                    strips: k..k + 1,
                    first: 0,
                    width: 0,
                }),
            }
            self.strip_run.push(Some(self.runs.len() - 1));
        }
    }

    /// Bins the columns of each run, with the `blur` columns either side that its edge pixels'
    /// windows read, so that each pixel's bin is the one a map of the whole frame gives it.
    fn map_runs(&mut self, frame: &Frame) {
        let (w, r) = (frame.width(), self.params.blur as usize);
        let columns = self.params.columns as usize;
        if self.run_bins.len() < self.runs.len() {
            self.run_bins.resize_with(self.runs.len(), Vec::new);
        }
        for (run, bins) in self.runs.iter_mut().zip(&mut self.run_bins) {
            let (x0, x1) = (
                strip_columns(run.strips.start, w, columns).start,
                strip_columns(run.strips.end - 1, w, columns).end,
            );
            let (first, crop) = frame.columns(x0.saturating_sub(r), (x1 + r).min(w));
            run.first = first;
            run.width = crop.width();
            self.histogrammer
                .bin_map(&crop, self.gain, self.balance, bins);
        }
    }

    /// The change mask, as its runs into `spans`: pixels of flagged bins (with
    /// `Method::Density`, pixels whose neighbourhood is mostly the excess of flagged bins), held
    /// for `persistence` frames.
    fn mark(&mut self, w: usize, h: usize, persistence: u32) {
        let n = self.params.bins_per_strip();
        let columns = self.params.columns as usize;
        let span = n.next_power_of_two();
        self.row_mask.resize(w, 0);
        self.spans.clear();
        let hold = persistence.max(1) as u16;
        if hold > 1 && self.held_size != (w, h) {
            self.held.clear();
            self.held.resize(w * h, 0);
            self.held_size = (w, h);
        } else if hold == 1 {
            // Nothing to hold: counting starts afresh when persistence is raised.
            self.held_size = (0, 0);
        }
        if self.runs.is_empty() {
            // Nothing flagged: no pixel is in the mask, and none is held.
            if hold > 1 {
                self.held.fill(0);
            }
            return;
        }
        let density = self.method == Method::Density;
        // With density: the columns whose weights are kept (the runs' and r either side).
        let (xa, xb) = self.density_columns(w, h);
        if density {
            // Every row is written below.
            self.weight.resize((xb - xa) * h, 0);
        }
        let rows = self.params.rows;
        let wide = xb - xa;
        let level = crate::simd::level();
        for y in 0..h {
            let row = strip_of(y, h, rows);
            // With density the flags go straight into the row's weights (columns xa..xb,
            // which hold every strip of a run), else into the row of the mask.
            let (out, x_out) = if density {
                (&mut self.weight[y * wide..(y + 1) * wide], xa)
            } else {
                (&mut self.row_mask[..w], 0)
            };
            for k in 0..columns {
                let Range { start: x0, end: x1 } = strip_columns(k, w, columns);
                let Some(run) = self.strip_run[k] else {
                    let (a, b) = (
                        x0.clamp(x_out, x_out + out.len()),
                        x1.clamp(x_out, x_out + out.len()),
                    );
                    out[a - x_out..b - x_out].fill(0);
                    continue;
                };
                let Run { first, width, .. } = self.runs[run];
                let at = y * width + x0 - first;
                let cell = row * columns + k;
                let bins = if self.whole_map {
                    &self.bins
                } else {
                    &self.run_bins[run]
                };
                look_up(
                    level,
                    &self.flags,
                    cell * span,
                    (span - 1) as u16,
                    &bins[at..at + (x1 - x0)],
                    &mut out[x0 - x_out..x1 - x_out],
                );
            }
            if !density {
                self.hold_row(y, w, hold, 0..w);
            }
        }
        if density {
            self.dense_rows(w, h, (xa, xb), hold);
        }
    }

    /// The columns the density mask can reach: those of the runs of flagged strips, and r
    /// (`density_radius`) either side, within the frame. Outside them every weight is 0, and
    /// so is the mask further than r from them.
    fn density_columns(&self, w: usize, h: usize) -> (usize, usize) {
        let (r, columns) = (density_radius(w, h), self.params.columns as usize);
        match (self.runs.first(), self.runs.last()) {
            (Some(first), Some(last)) => (
                strip_columns(first.strips.start, w, columns)
                    .start
                    .saturating_sub(r),
                (strip_columns(last.strips.end - 1, w, columns).end + r).min(w),
            ),
            _ => (0, 0),
        }
    }

    /// With `Method::Density`, from the weights of columns `xa..xb` of every row (`weight`,
    /// `density_columns`): each row of the mask, the pixels whose (2r + 1)² neighbourhood,
    /// clipped to the frame, has a mean weight of at least `DENSITY`, held and into `spans`.
    /// Weights outside `xa..xb` are 0, so a window's sum clipped to those columns is its sum
    /// clipped to the frame.
    fn dense_rows(&mut self, w: usize, h: usize, (xa, xb): (usize, usize), hold: u16) {
        let r = density_radius(w, h);
        let span = xb - xa;
        // Each column's sum over the window's rows, kept running down the frame (vectors
        // across the columns): at most 255 · (2r + 2) on the way, within 16 bits for r ≤ 127,
        // so twice the lanes of 32-bit sums.
        let mut column = std::mem::take(&mut self.column_sums);
        column.clear();
        column.resize(span, 0);
        for weights in self.weight.chunks_exact(span).take(r) {
            for (c, &v) in column.iter_mut().zip(weights) {
                *c += u16::from(v);
            }
        }
        // What a pixel's window must sum to, for a window of one row: the threshold times the
        // window's pixels within the frame across; a row's limits are these times its rows.
        let threshold = (DENSITY * 255.0) as u32;
        let mut across = std::mem::take(&mut self.across);
        across.clear();
        across.extend(
            (xa..xb).map(|x| threshold * ((x + r).min(w - 1) + 1 - x.saturating_sub(r)) as u32),
        );
        // The columns in blocks: a block whose windows cannot reach their limits, the sum of
        // the blocks its windows overlap being under the least of them, is left out of the
        // mask without its windows summed. Most of a frame is (its flagged pixels are sparse
        // or scattered), so the windows are summed only where the mask can be.
        let blocks = span.div_ceil(DENSE_BLOCK);
        let mut least = std::mem::take(&mut self.block_least);
        least.clear();
        least.extend(
            across
                .chunks(DENSE_BLOCK)
                .map(|c| c.iter().copied().min().unwrap_or(0)),
        );
        // Per block, the blocks its windows overlap.
        let reach = |j: usize| {
            let lo = (j * DENSE_BLOCK).saturating_sub(r) / DENSE_BLOCK;
            let hi = (((j + 1) * DENSE_BLOCK - 1 + r) / DENSE_BLOCK + 1).min(blocks);
            (lo, hi)
        };
        let mut block_sums = std::mem::take(&mut self.block_sums);
        let mut prefix = std::mem::take(&mut self.prefix);
        let mut limit = std::mem::take(&mut self.limit);
        let mut limit_rows = 0;
        self.row_mask.fill(0);
        for y in 0..h {
            let added = (y + r < h).then(|| &self.weight[(y + r) * span..(y + r + 1) * span]);
            let gone = (y > r).then(|| &self.weight[(y - r - 1) * span..(y - r) * span]);
            match (added, gone) {
                (Some(added), Some(gone)) => {
                    for ((c, &v), &u) in column.iter_mut().zip(added).zip(gone) {
                        *c = *c + u16::from(v) - u16::from(u);
                    }
                }
                (Some(added), None) => {
                    for (c, &v) in column.iter_mut().zip(added) {
                        *c += u16::from(v);
                    }
                }
                (None, Some(gone)) => {
                    for (c, &u) in column.iter_mut().zip(gone) {
                        *c -= u16::from(u);
                    }
                }
                (None, None) => {}
            }
            let tall = ((y + r).min(h - 1) + 1 - y.saturating_sub(r)) as u32;
            if tall != limit_rows {
                limit.clear();
                limit.extend(across.iter().map(|&l| l * tall));
                limit_rows = tall;
            }
            // The blocks' sums, as prefix sums over the blocks.
            block_sums.clear();
            block_sums.push(0u32);
            let mut total = 0u32;
            for c in column.chunks(DENSE_BLOCK) {
                total += c.iter().map(|&v| u32::from(v)).sum::<u32>();
                block_sums.push(total);
            }
            let mask = &mut self.row_mask[xa..xb];
            let mut j = 0;
            while j < blocks {
                let live = |j: usize| {
                    let (lo, hi) = reach(j);
                    block_sums[hi] - block_sums[lo] >= least[j] * tall
                };
                if !live(j) {
                    let x0 = j * DENSE_BLOCK;
                    mask[x0..(x0 + DENSE_BLOCK).min(span)].fill(0);
                    j += 1;
                    continue;
                }
                // A run of live blocks, summed from the prefix sums of the columns its
                // windows reach: window(x) = P[min(x + r + 1, span)] − P[max(x − r, 0)].
                let first = j;
                while j < blocks && live(j) {
                    j += 1;
                }
                let (x0, x1) = (first * DENSE_BLOCK, (j * DENSE_BLOCK).min(span));
                let (s, e) = (x0.saturating_sub(r), (x1 + r).min(span));
                prefix.clear();
                prefix.push(0);
                let mut sum = 0;
                prefix.extend(column[s..e].iter().map(|&c| {
                    sum += u32::from(c);
                    sum
                }));
                let window =
                    |x: usize| prefix[(x + r + 1).min(span) - s] - prefix[x.saturating_sub(r) - s];
                // Where the window lies within the columns, without the clipping.
                let (a, b) = (x0.max(r), x1.min(span.saturating_sub(r)));
                let (a, b) = if a < b { (a, b) } else { (x1, x1) };
                for x in (x0..a).chain(b..x1) {
                    mask[x] = u8::from(window(x) >= limit[x]);
                }
                if a < b {
                    let middle = mask[a..b]
                        .iter_mut()
                        .zip(&prefix[a + r + 1 - s..])
                        .zip(&prefix[a - r - s..])
                        .zip(&limit[a..b]);
                    for (((m, &hi), &lo), &l) in middle {
                        *m = u8::from(hi - lo >= l);
                    }
                }
            }
            self.hold_row(y, w, hold, xa..xb);
        }
        self.column_sums = column;
        self.prefix = prefix;
        self.across = across;
        self.limit = limit;
        self.block_sums = block_sums;
        self.block_least = least;
    }

    /// Holds row `y` of the mask (`row_mask`, 0 or 1 a pixel, 0 outside `set`) for `hold`
    /// frames and adds its runs to `spans`.
    fn hold_row(&mut self, y: usize, w: usize, hold: u16, set: Range<usize>) {
        if hold > 1 {
            for (m, run) in self
                .row_mask
                .iter_mut()
                .zip(&mut self.held[y * w..(y + 1) * w])
            {
                *run = run.saturating_add(1) * u16::from(*m);
                *m = u8::from(*run >= hold);
            }
        }
        let start = set.start as u32;
        push_runs(&self.row_mask[set], start, y as u32, &mut self.spans);
    }

    /// Marks the pixels of one more frame as unchanged for the temporal filter (a frame that
    /// was not back-projected, such as one judged unchanged).
    pub fn reset_runs(&mut self) {
        self.held.fill(0);
    }

    /// Whether pixel `i` of the last `find` is in a kept region.
    #[inline]
    pub fn is_changed(&self, i: usize) -> bool {
        self.labels.get(i).is_some_and(|&l| l == KEPT)
    }

    // 8-connected regions of the mask, from its horizontal runs: a run joins every run of the
    // row above that it touches (diagonally too), in a union-find forest whose root is the
    // component's first run in raster order, so regions come in the order of their first
    // pixel. Regions of at least `min_area` pixels are kept and their pixels labelled KEPT.
    fn label_regions(&mut self, w: usize, h: usize, min_area: u32) -> Vec<Region> {
        self.parent.clear();
        self.parent.extend(0..self.spans.len() as u32);
        // The runs of the row above (if it is the row above) and of this row.
        let mut above = 0..0;
        let mut start = 0;
        while start < self.spans.len() {
            let y = self.spans[start].y;
            let len = self.spans[start..].iter().take_while(|s| s.y == y).count();
            let here = start..start + len;
            start += len;
            if above.start == above.end || self.spans[above.start].y + 1 != y {
                above = 0..0;
            }
            let mut j = above.start;
            for i in here.clone() {
                let Span { x0, x1, .. } = self.spans[i];
                // Runs of the row above that end before this one's left neighbour are past.
                while j < above.end && self.spans[j].x1 < x0 {
                    j += 1;
                }
                let mut k = j;
                while k < above.end && self.spans[k].x0 <= x1 {
                    union(&mut self.parent, i as u32, k as u32);
                    k += 1;
                }
            }
            above = here;
        }
        self.stats.clear();
        self.stats.resize(self.spans.len(), Region::default());
        for i in 0..self.spans.len() {
            let root = find_root(&mut self.parent, i as u32) as usize;
            self.parent[i] = root as u32;
            let Span { y, x0, x1 } = self.spans[i];
            let r = &mut self.stats[root];
            if r.area == 0 {
                *r = Region {
                    x: x0,
                    y,
                    width: x1,
                    height: y,
                    area: 0,
                };
            }
            // Until the end: `width` holds the right edge, `height` the bottom row.
            r.x = r.x.min(x0);
            r.width = r.width.max(x1);
            r.height = y;
            r.area += x1 - x0;
        }
        // The same size, not just as many pixels: the runs of a 160×90 frame are not where a
        // 90×160 frame's labels are.
        if self.labels_size == (w, h) {
            for span in &self.kept {
                let row = span.y as usize * w;
                self.labels[row + span.x0 as usize..row + span.x1 as usize].fill(0);
            }
        } else {
            self.labels.clear();
            self.labels.resize(w * h, 0);
            self.labels_size = (w, h);
        }
        self.kept.clear();
        let mut regions = Vec::new();
        for (i, span) in self.spans.iter().enumerate() {
            let root = self.parent[i] as usize;
            if self.stats[root].area < min_area {
                continue;
            }
            let row = span.y as usize * w;
            self.labels[row + span.x0 as usize..row + span.x1 as usize].fill(KEPT);
            self.kept.push(*span);
            if root == i {
                let r = self.stats[root];
                regions.push(Region {
                    width: r.width - r.x,
                    height: r.height - r.y + 1,
                    ..r
                });
            }
        }
        regions
    }
}

/// Appends the runs of 1s of the part of mask row `y` from column `x_start` (bytes 0 or 1),
/// skipping 8 bytes at a time.
fn push_runs(row: &[u8], x_start: u32, y: u32, out: &mut Vec<Span>) {
    const ONES: u64 = 0x0101_0101_0101_0101;
    let word = |x: usize| {
        row.get(x..x + 8)
            .map(|b| u64::from_le_bytes(b.try_into().expect("a range of 8 bytes")))
    };
    let mut x = 0;
    while x < row.len() {
        // To the next 1.
        match word(x) {
            Some(0) => {
                x += 8;
                continue;
            }
            Some(v) => x += v.trailing_zeros() as usize / 8,
            None if row[x] == 0 => {
                x += 1;
                continue;
            }
            None => {}
        }
        let x0 = x;
        // To the next 0.
        loop {
            match word(x) {
                Some(ONES) => x += 8,
                Some(v) => {
                    x += (v ^ ONES).trailing_zeros() as usize / 8;
                    break;
                }
                None => {
                    while x < row.len() && row[x] != 0 {
                        x += 1;
                    }
                    break;
                }
            }
        }
        out.push(Span {
            y,
            x0: x_start + x0 as u32,
            x1: x_start + x as u32,
        });
    }
}

/// The root of `i`, halving the path on the way.
fn find_root(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let up = parent[parent[i as usize] as usize];
        parent[i as usize] = up;
        i = up;
    }
    i
}

/// Joins the trees of `a` and `b` under the smaller root (the earlier run).
fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find_root(parent, a), find_root(parent, b));
    let (lo, hi) = (ra.min(rb), ra.max(rb));
    parent[hi as usize] = lo;
}

const KEPT: u8 = 1;

#[cfg(test)]
mod tests;
