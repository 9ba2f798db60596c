// SPDX-License-Identifier: MPL-2.0
// Where in the image the change is: the paper's Algorithm 2, in plain Rust. Per bin, the
// relative excess of the actual count over the expected one; pixels whose (blurred) colour
// falls in a bin over the ratio threshold τ form the change mask; 8-connected regions of at
// least λ pixels are kept. A per-pixel counter adds the temporal filter the paper asks for:
// a pixel counts only once it has been in the mask that many consecutive frames.

use std::ops::Range;

use crate::core::frame::Frame;
use crate::core::histogram::{
    Gain, HistogramError, HistogramParams, Histogrammer, strip_columns, strip_of,
};
use crate::core::paint::Area;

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
    if strip_scores.len() * bins_per_strip != excess.len() {
        return false;
    }
    for (strip, score) in excess.chunks_exact_mut(bins_per_strip).zip(strip_scores) {
        if f64::from(score) <= threshold {
            strip.fill(f32::MIN);
        }
    }
    true
}

/// Back-projects histogram deviations onto frames, keeping its buffers between frames.
pub struct BackProjector {
    params: HistogramParams,
    histogrammer: Histogrammer,
    // The gain of the histogram being back-projected (`colorhist normalize`).
    gain: Gain,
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
    // Per strip, a power of two of flags (1 = the bin's excess is over the ratio threshold).
    flags: Vec<u8>,
    // Per strip, the run of `runs` it lies in: None for a strip with no flagged bin, whose
    // pixels cannot be in the mask and are not binned.
    strip_run: Vec<Option<usize>>,
    // Consecutive strips with flagged bins, each binned on its own (`run_bins`, reused).
    runs: Vec<Run>,
    run_bins: Vec<Vec<u16>>,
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
            strip_run: Vec::new(),
            runs: Vec::new(),
            run_bins: Vec::new(),
        })
    }

    pub fn params(&self) -> &HistogramParams {
        &self.params
    }

    /// Bins the pixels with `gain`, the gain the histogram meta records, until told otherwise.
    pub fn set_gain(&mut self, gain: Gain) {
        self.gain = gain;
    }

    /// Each pixel's bin (within its strip), as `colorhist` bins it. `find` does not make
    /// this map: it bins only the strips that can hold changed pixels.
    pub fn bin_map(&mut self, frame: &Frame) -> &[u16] {
        self.histogrammer.bin_map(frame, self.gain, &mut self.bins);
        &self.bins
    }

    /// The global bin index (strip · bins³ + bin) of pixel `i` of the last `bin_map`, for a
    /// frame `width` pixels wide.
    #[inline]
    pub fn global_bin(&self, i: usize, width: usize) -> usize {
        let n = self.params.bins_per_strip();
        strip_of(i % width, width, self.params.columns) * n + self.bins[i] as usize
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
        let (w, h) = (frame.width(), frame.height());
        self.flag_bins(excess, tau);
        self.map_runs(frame);
        self.mark(w, h, persistence);
        let regions = self.label_regions(w, h, min_area);
        Changes { regions }
    }

    /// Flags the bins whose excess is over `tau`, and groups the strips that have any into
    /// runs of consecutive strips.
    fn flag_bins(&mut self, excess: &[f32], tau: f32) {
        let n = self.params.bins_per_strip();
        let columns = self.params.columns as usize;
        // A power of two of flags per strip, so that masking a pixel's bin proves it in range.
        let span = n.next_power_of_two();
        self.flags.clear();
        self.flags.resize(columns * span, 0);
        self.strip_run.clear();
        self.runs.clear();
        for (k, flags) in self.flags.chunks_exact_mut(span).enumerate() {
            let strip = excess.get(k * n..).unwrap_or_default();
            let mut any = false;
            for (f, &e) in flags.iter_mut().zip(strip.iter().take(n)) {
                *f = u8::from(e > tau);
                any |= e > tau;
            }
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
            self.histogrammer.bin_map(&crop, self.gain, bins);
        }
    }

    /// The change mask, as its runs into `spans`: pixels of flagged bins, held for
    /// `persistence` frames.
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
        for y in 0..h {
            for k in 0..columns {
                let Range { start: x0, end: x1 } = strip_columns(k, w, columns);
                let range = y * w + x0..y * w + x1;
                let Some(run) = self.strip_run[k] else {
                    self.row_mask[x0..x1].fill(0);
                    if hold > 1 {
                        self.held[range].fill(0);
                    }
                    continue;
                };
                let Run { first, width, .. } = self.runs[run];
                let at = y * width + x0 - first;
                let flags = &self.flags[k * span..(k + 1) * span];
                let cells = self.run_bins[run][at..at + (x1 - x0)]
                    .iter()
                    .zip(&mut self.row_mask[x0..x1]);
                if hold == 1 {
                    for (&bin, m) in cells {
                        *m = flags[bin as usize & (span - 1)];
                    }
                } else {
                    for ((&bin, m), run) in cells.zip(&mut self.held[range]) {
                        let flagged = flags[bin as usize & (span - 1)];
                        *run = run.saturating_add(1) * u16::from(flagged);
                        *m = u8::from(*run >= hold);
                    }
                }
            }
            push_runs(&self.row_mask, y as u32, &mut self.spans);
        }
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

/// Appends the runs of 1s of one mask row (bytes 0 or 1), skipping 8 bytes at a time.
fn push_runs(row: &[u8], y: u32, out: &mut Vec<Span>) {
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
            x0: x0 as u32,
            x1: x as u32,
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
mod tests {
    use super::*;
    use crate::core::colour::YuvToRgb;
    use crate::core::frame::PixelFormat;
    use crate::core::histogram::Normalize;

    const W: usize = 40;
    const H: usize = 30;

    fn params() -> HistogramParams {
        HistogramParams {
            bins: 4,
            blur: 0,
            subsample: 1,
            columns: 1,
            normalize: Normalize::None,
        }
    }

    fn scene(patches: &[([usize; 4], [u8; 3])]) -> Vec<u8> {
        let mut rgb = vec![0u8; W * H * 3];
        for y in 0..H {
            for x in 0..W {
                let c = if x < W / 2 {
                    [200, 200, 200]
                } else {
                    [30, 30, 160]
                };
                rgb[(y * W + x) * 3..(y * W + x) * 3 + 3].copy_from_slice(&c);
            }
        }
        for &([x0, y0, x1, y1], c) in patches {
            for y in y0..y1 {
                for x in x0..x1 {
                    rgb[(y * W + x) * 3..(y * W + x) * 3 + 3].copy_from_slice(&c);
                }
            }
        }
        rgb
    }

    fn run(bp: &mut BackProjector, rgb: &[u8], min_area: u32, persistence: u32) -> Changes {
        let frame = Frame::new(
            PixelFormat::Rgb,
            W,
            H,
            &[rgb],
            &[W * 3],
            YuvToRgb::default(),
        )
        .unwrap();
        let expected_scene = scene(&[]);
        let ef = Frame::new(
            PixelFormat::Rgb,
            W,
            H,
            &[&expected_scene],
            &[W * 3],
            YuvToRgb::default(),
        )
        .unwrap();
        let mut hg = Histogrammer::new(params()).unwrap();
        let expected: Vec<f32> = hg.compute(&ef).counts.iter().map(|&c| c as f32).collect();
        let actual = hg.compute(&frame).counts;
        let mut excess = Vec::new();
        bin_excess(&actual, &expected, &mut excess);
        bp.find(&frame, &excess, 0.75, min_area, persistence)
    }

    /// The obvious 8-connected flood fill, regions in the raster order of their first pixel.
    fn flood_regions(mask: &[u8], w: usize, h: usize, min_area: u32) -> (Vec<Region>, Vec<bool>) {
        let mut seen = vec![false; w * h];
        let mut kept = vec![false; w * h];
        let mut regions = Vec::new();
        for start in 0..w * h {
            if mask[start] == 0 || seen[start] {
                continue;
            }
            let (mut members, mut stack) = (Vec::new(), vec![start]);
            seen[start] = true;
            while let Some(p) = stack.pop() {
                members.push(p);
                let (x, y) = ((p % w) as i64, (p / w) as i64);
                for (nx, ny) in (-1..=1).flat_map(|dy| (-1..=1).map(move |dx| (x + dx, y + dy))) {
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    let q = ny as usize * w + nx as usize;
                    if mask[q] != 0 && !seen[q] {
                        seen[q] = true;
                        stack.push(q);
                    }
                }
            }
            if members.len() as u32 >= min_area {
                let xs = members.iter().map(|&p| (p % w) as u32);
                let ys = members.iter().map(|&p| (p / w) as u32);
                let (x0, x1) = (xs.clone().min().unwrap(), xs.max().unwrap());
                let (y0, y1) = (ys.clone().min().unwrap(), ys.max().unwrap());
                regions.push(Region {
                    x: x0,
                    y: y0,
                    width: x1 - x0 + 1,
                    height: y1 - y0 + 1,
                    area: members.len() as u32,
                });
                members.iter().for_each(|&p| kept[p] = true);
            }
        }
        (regions, kept)
    }

    #[test]
    fn regions_from_runs_are_those_of_a_flood_fill() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut bp = BackProjector::new(params()).unwrap();
        let mut cases = 0;
        for &(w, h) in &[(1, 1), (1, 9), (9, 1), (7, 5), (17, 13), (64, 40), (33, 70)] {
            for density in [5, 30, 50, 70, 95] {
                for min_area in [1, 3, 20] {
                    // Random masks, and blobs grown from seeds: diagonal touches, U shapes that
                    // join two earlier runs, runs reaching the edges and 8-byte words.
                    let mut mask: Vec<u8> = (0..w * h)
                        .map(|_| u8::from(next() % 100 < density))
                        .collect();
                    if density == 50 {
                        mask.iter_mut().for_each(|m| *m = 0);
                        for _ in 0..4 {
                            let (cx, cy) = ((next() as usize) % w, (next() as usize) % h);
                            let r = (next() % 12) as i64;
                            for y in 0..h {
                                for x in 0..w {
                                    let (dx, dy) = (x as i64 - cx as i64, y as i64 - cy as i64);
                                    if dx * dx + dy * dy <= r * r && (dx + dy) % 3 != 0 {
                                        mask[y * w + x] = 1;
                                    }
                                }
                            }
                        }
                    }
                    bp.spans.clear();
                    for (y, row) in mask.chunks_exact(w).enumerate() {
                        push_runs(row, y as u32, &mut bp.spans);
                    }
                    let regions = bp.label_regions(w, h, min_area);
                    let (want, kept) = flood_regions(&mask, w, h, min_area);
                    assert_eq!(
                        regions, want,
                        "{w}x{h} density {density} min_area {min_area}"
                    );
                    for (i, &k) in kept.iter().enumerate() {
                        assert_eq!(bp.is_changed(i), k, "{w}x{h} pixel {i}");
                    }
                    cases += 1;
                }
            }
        }
        assert_eq!(cases, 7 * 5 * 3);
    }

    #[test]
    fn heat_levels_darken_with_the_excess() {
        assert_eq!(heat_level(-3.0), 255);
        assert_eq!(heat_level(0.0), 255);
        assert_eq!(heat_level(1.0), 128);
        assert_eq!(heat_level(100.0), 3);
        assert_eq!(heat_level(1000.0), 0);
    }

    #[test]
    fn the_mask_is_the_patch_of_a_new_colour() {
        let mut bp = BackProjector::new(params()).unwrap();
        let rgb = scene(&[([5, 4, 15, 12], [250, 20, 20])]);
        let changes = run(&mut bp, &rgb, 20, 1);
        assert_eq!(
            changes.regions,
            vec![Region {
                x: 5,
                y: 4,
                width: 10,
                height: 8,
                area: 80
            }]
        );
        for y in 0..H {
            for x in 0..W {
                let inside = (5..15).contains(&x) && (4..12).contains(&y);
                assert_eq!(bp.is_changed(y * W + x), inside, "({x}, {y})");
            }
        }
    }

    #[test]
    fn specks_under_min_area_are_dropped() {
        let mut bp = BackProjector::new(params()).unwrap();
        // A 4×4 patch (16 pixels) and a diagonal pair touching at a corner (8-connected).
        let rgb = scene(&[
            ([2, 2, 6, 6], [250, 20, 20]),
            ([30, 20, 35, 25], [250, 20, 20]),
            ([35, 25, 40, 30], [250, 20, 20]),
        ]);
        let changes = run(&mut bp, &rgb, 20, 1);
        assert_eq!(changes.regions.len(), 1, "{changes:?}");
        assert_eq!(
            changes.regions[0].area, 50,
            "two 5×5 squares joined at a corner"
        );
        assert!(!bp.is_changed(3 * W + 3));
    }

    #[test]
    fn a_frame_of_another_shape_with_as_many_pixels_keeps_no_old_label() {
        let mut bp = BackProjector::new(params()).unwrap();
        let changed = scene(&[([5, 4, 15, 12], [250, 20, 20])]);
        assert_eq!(run(&mut bp, &changed, 20, 1).regions.len(), 1);
        // The same pixels turned on their side, nothing changed in them.
        let tall = vec![100u8; W * H * 3];
        let frame = Frame::new(
            PixelFormat::Rgb,
            H,
            W,
            &[&tall],
            &[H * 3],
            YuvToRgb::default(),
        )
        .unwrap();
        let excess = vec![0.0f32; params().len()];
        assert!(bp.find(&frame, &excess, 0.75, 1, 1).regions.is_empty());
        assert!((0..W * H).all(|i| !bp.is_changed(i)));
    }

    #[test]
    fn a_one_frame_flicker_is_dropped_with_persistence() {
        let mut bp = BackProjector::new(params()).unwrap();
        let changed = scene(&[([5, 4, 15, 12], [250, 20, 20])]);
        let plain = scene(&[]);
        assert!(
            run(&mut bp, &changed, 20, 2).regions.is_empty(),
            "first frame"
        );
        assert!(run(&mut bp, &plain, 20, 2).regions.is_empty());
        assert!(
            run(&mut bp, &changed, 20, 2).regions.is_empty(),
            "a flicker"
        );
        assert_eq!(
            run(&mut bp, &changed, 20, 2).regions.len(),
            1,
            "held two frames"
        );
        // Frames at persistence 1 hold no count: raising it starts afresh, so the patch
        // seen at 1 is not yet held at 3 on the next frame; then it is, after three.
        assert_eq!(run(&mut bp, &changed, 20, 1).regions.len(), 1);
        assert!(
            run(&mut bp, &changed, 20, 3).regions.is_empty(),
            "count restarted"
        );
        assert!(run(&mut bp, &changed, 20, 3).regions.is_empty());
        assert_eq!(
            run(&mut bp, &changed, 20, 3).regions.len(),
            1,
            "held three frames"
        );
        // reset_runs forgets a count on the way.
        bp.reset_runs();
        assert!(
            run(&mut bp, &changed, 20, 3).regions.is_empty(),
            "after a reset"
        );
    }

    #[test]
    fn only_the_changed_strips_keep_their_excess() {
        let mut excess = vec![5.0f32; 6];
        assert!(keep_changed_strips(
            &mut excess,
            [0.2f32, 0.9, 0.5].into_iter(),
            0.5,
            2
        ));
        assert_eq!(&excess[2..4], &[5.0, 5.0]);
        assert!(
            excess[..2]
                .iter()
                .chain(&excess[4..])
                .all(|&e| e == f32::MIN)
        );
        // Scores that do not match the strips change nothing.
        let mut excess = vec![5.0f32; 6];
        assert!(!keep_changed_strips(
            &mut excess,
            [0.0f32; 2].into_iter(),
            0.5,
            2
        ));
        assert!(excess.iter().all(|&e| e == 5.0));
    }

    #[test]
    fn binning_only_the_flagged_strips_finds_what_binning_the_whole_frame_finds() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        // Odd sizes: strips of unequal widths, and chroma rounding up at the right edge.
        let (w, h) = (53, 19);
        let tau = 0.75;
        let mut cases = 0;
        for format in PixelFormat::ALL {
            // Blocks of one value with some noise, so that regions are more than specks.
            let planes: Vec<Vec<u8>> = (0..format.n_planes())
                .map(|p| {
                    let (rows, bytes) = format.plane_extent(p, w, h);
                    (0..rows * bytes)
                        .map(|i| {
                            let (y, x) = (i / bytes, i % bytes);
                            let block = ((x / 6) * 7 + (y / 4) * 13 + p * 5) as u8;
                            block.wrapping_mul(41).wrapping_add((next() % 24) as u8)
                        })
                        .collect()
                })
                .collect();
            let strides: Vec<usize> = (0..format.n_planes())
                .map(|p| format.plane_extent(p, w, h).1)
                .collect();
            let views: Vec<&[u8]> = planes.iter().map(Vec::as_slice).collect();
            let frame = Frame::new(format, w, h, &views, &strides, YuvToRgb::default()).unwrap();
            for blur in 0..=3 {
                for columns in [1, 4, 7] {
                    let params = HistogramParams {
                        bins: 4,
                        blur,
                        subsample: 1,
                        columns,
                        normalize: Normalize::None,
                    };
                    let n = params.bins_per_strip();
                    let mut bp = BackProjector::new(params).unwrap();
                    // Which strips have flagged bins: none, all, and patterns of runs.
                    for pattern in [0u32, u32::MAX, 0b1, 0b0101_1010, 0b1100_0110, 0b100_0001] {
                        let excess: Vec<f32> = (0..columns as usize * n)
                            .map(|i| {
                                let flagged = pattern >> (i / n) & 1 == 1;
                                if flagged && next() % 3 != 0 { 2.0 } else { 0.1 }
                            })
                            .collect();
                        let changes = bp.find(&frame, &excess, tau, 3, 1);
                        let map = bp.bin_map(&frame).to_vec();
                        let mask: Vec<u8> = (0..w * h)
                            .map(|i| {
                                let k = strip_of(i % w, w, columns);
                                u8::from(excess[k * n + map[i] as usize] > tau)
                            })
                            .collect();
                        let (want, kept) = flood_regions(&mask, w, h, 3);
                        let what = format!("{format:?} blur {blur} columns {columns} {pattern:b}");
                        assert_eq!(changes.regions, want, "{what}");
                        for (i, &k) in kept.iter().enumerate() {
                            assert_eq!(bp.is_changed(i), k, "{what}: pixel {i}");
                        }
                        cases += usize::from(!want.is_empty());

                        // Held for two frames: after B, A, B, the pixels in both A's and B's
                        // masks, although the strips A leaves unflagged are not binned in A.
                        let other: Vec<f32> = excess
                            .iter()
                            .enumerate()
                            .map(|(i, &e)| if (i / n).is_multiple_of(2) { e } else { 0.1 })
                            .collect();
                        bp.reset_runs();
                        for e in [&excess, &other] {
                            bp.find(&frame, e, tau, 3, 2);
                        }
                        let changes = bp.find(&frame, &excess, tau, 3, 2);
                        let both: Vec<u8> = (0..w * h)
                            .map(|i| {
                                let k = strip_of(i % w, w, columns);
                                mask[i] & u8::from(other[k * n + map[i] as usize] > tau)
                            })
                            .collect();
                        let (want, kept) = flood_regions(&both, w, h, 3);
                        assert_eq!(changes.regions, want, "{what}, held");
                        for (i, &k) in kept.iter().enumerate() {
                            assert_eq!(bp.is_changed(i), k, "{what}: pixel {i}, held");
                        }
                    }
                }
            }
        }
        // Most cases found regions: the comparison is not between empty masks.
        assert!(cases > PixelFormat::ALL.len() * 4 * 3 * 3, "{cases}");
    }
}
