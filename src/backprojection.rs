// Where in the image the change is: the paper's Algorithm 2, in plain Rust. Per bin, the
// relative excess of the actual count over the expected one; pixels whose (blurred) colour
// falls in a bin over the ratio threshold τ form the change mask; 8-connected regions of at
// least λ pixels are kept. A per-pixel counter adds the temporal filter the paper asks for:
// a pixel counts only once it has been in the mask that many consecutive frames.

use crate::histogram::{
    Frame, GAIN_ONE, HistogramError, HistogramParams, Histogrammer, check_gain, strip_of,
};

/// A kept region: its bounding box and its number of pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Region {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
    pub area: u32,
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
    gain: u32,
    bins: Vec<u16>,
    mask: Vec<bool>,
    // Consecutive frames each pixel has been in the mask.
    runs: Vec<u16>,
    runs_size: (usize, usize),
    labels: Vec<u8>,
    stack: Vec<u32>,
    // Per global bin: over the ratio threshold.
    flags: Vec<bool>,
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
            gain: GAIN_ONE,
            bins: Vec::new(),
            mask: Vec::new(),
            runs: Vec::new(),
            runs_size: (0, 0),
            labels: Vec::new(),
            stack: Vec::new(),
            flags: Vec::new(),
        })
    }

    pub fn params(&self) -> &HistogramParams {
        &self.params
    }

    /// Bins the pixels with `gain` (1/65536ths), the gain the histogram meta records, until
    /// told otherwise.
    pub fn set_gain(&mut self, gain: u32) -> Result<(), HistogramError> {
        self.gain = check_gain(gain)?;
        Ok(())
    }

    fn map_bins(&mut self, frame: &Frame) {
        self.histogrammer
            .bin_map(frame, self.gain, &mut self.bins)
            .expect("a gain checked by set_gain");
    }

    /// Each pixel's bin (within its strip), as `colorhist` bins it.
    pub fn bin_map(&mut self, frame: &Frame) -> &[u16] {
        self.map_bins(frame);
        &self.bins
    }

    /// The global bin index (strip · bins³ + bin) of pixel `i` of the last bin map, for a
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
        self.map_bins(frame);
        if self.runs_size != (w, h) {
            self.runs.clear();
            self.runs.resize(w * h, 0);
            self.runs_size = (w, h);
        }
        self.mask.clear();
        self.mask.resize(w * h, false);
        let hold = persistence.max(1) as u16;
        let n = self.params.bins_per_strip();
        let columns = self.params.columns as usize;
        self.flags.clear();
        self.flags.extend(excess.iter().map(|&e| e > tau));
        self.flags.resize(columns * n, false);
        for y in 0..h {
            for k in 0..columns {
                // The columns of strip k: x with x · columns / w == k.
                let (x0, x1) = ((k * w).div_ceil(columns), ((k + 1) * w).div_ceil(columns));
                let range = y * w + x0..y * w + x1;
                let flags = &self.flags[k * n..(k + 1) * n];
                let cells = self.bins[range.clone()]
                    .iter()
                    .zip(&mut self.runs[range.clone()])
                    .zip(&mut self.mask[range]);
                for ((&bin, run), m) in cells {
                    let flagged = flags.get(bin as usize).copied().unwrap_or(false);
                    *run = if flagged { run.saturating_add(1) } else { 0 };
                    *m = *run >= hold;
                }
            }
        }
        let regions = self.label_regions(w, h, min_area);
        Changes { regions }
    }

    /// Marks the pixels of one more frame as unchanged for the temporal filter (a frame that
    /// was not back-projected, such as one judged unchanged).
    pub fn reset_runs(&mut self) {
        self.runs.iter_mut().for_each(|r| *r = 0);
    }

    /// Whether pixel `i` of the last `find` is in a kept region.
    #[inline]
    pub fn is_changed(&self, i: usize) -> bool {
        self.labels.get(i).is_some_and(|&l| l == KEPT)
    }

    /// The last bin map (after `find` or `bin_map`).
    pub fn bins(&self) -> &[u16] {
        &self.bins
    }

    // Flood fill (8-connected) of the mask. Labels: 0 unvisited or not in the mask, KEPT for
    // pixels of regions of at least min_area, DROPPED for the others.
    fn label_regions(&mut self, w: usize, h: usize, min_area: u32) -> Vec<Region> {
        self.labels.clear();
        self.labels.resize(w * h, 0);
        let mut regions = Vec::new();
        let mut members = Vec::new();
        for start in 0..w * h {
            if !self.mask[start] || self.labels[start] != 0 {
                continue;
            }
            members.clear();
            self.stack.clear();
            self.stack.push(start as u32);
            self.labels[start] = VISITING;
            let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
            while let Some(p) = self.stack.pop() {
                let p = p as usize;
                members.push(p as u32);
                let (x, y) = (p % w, p / w);
                (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
                for ny in y.saturating_sub(1)..=(y + 1).min(h - 1) {
                    for nx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                        let q = ny * w + nx;
                        if self.mask[q] && self.labels[q] == 0 {
                            self.labels[q] = VISITING;
                            self.stack.push(q as u32);
                        }
                    }
                }
            }
            let keep = members.len() as u32 >= min_area;
            for &m in &members {
                self.labels[m as usize] = if keep { KEPT } else { DROPPED };
            }
            if keep {
                regions.push(Region {
                    x: x0 as u32,
                    y: y0 as u32,
                    width: (x1 - x0 + 1) as u32,
                    height: (y1 - y0 + 1) as u32,
                    area: members.len() as u32,
                });
            }
        }
        regions
    }
}

const VISITING: u8 = 1;
const KEPT: u8 = 2;
const DROPPED: u8 = 3;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::histogram::{Normalize, PixelFormat, YuvToRgb};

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
}
