// SPDX-License-Identifier: MPL-2.0
// The memory's units, compact. A unit is a feature vector (`features`): columns · bins³
// histogram features and 9 pose features. Most histogram bins of a view are empty, so each
// strip is kept sparse and quantised: the bins whose feature reaches `FEATURE_FLOOR`, each as
// its index (u16) and an 8-bit level of the strip's step (its largest feature / 255). The pose
// features stay f32. A unit of 12 strips of 10³ bins with ~100 bins a strip is ~3.5 KB where
// the dense vector was 48 KB.
//
// Learning moves units by small fractions of the way towards a frame; requantising after
// every step would let the rounding swallow those steps. The units being learnt are kept
// dense in a small cache (`HOT_UNITS`): each step moves the dense copy and encodes it afresh
// from it, so the rounding never accumulates while a unit is learnt.

use std::ops::Range;

use super::features::POSE_DIMS;
use crate::gng::{NearestTwo, Weights};

/// Units kept dense while they learn, the most recently learnt first out last.
const HOT_UNITS: usize = 32;

/// Levels of a strip's features: its largest is level 255.
pub const LEVELS: u32 = 255;

/// No feature exceeds ln(1 + 1/ε) ≈ 6.91: a step (largest feature / 255) above this is not
/// one the encoder writes.
pub const MAX_STEP: f32 = 7.0 / LEVELS as f32;

/// A pose feature larger than this is not one a real pose gives (10⁶ m at a weight of 10³).
pub const MAX_POSE_FEATURE: f32 = 1e9;

/// Why encoded unit bytes were refused.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnitError(pub String);

impl std::fmt::Display for UnitError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The units of a memory: pose features, and histogram features as sparse quantised strips.
/// Two are equal when they hold the same units as stored.
#[derive(Clone, Debug)]
pub struct Units {
    columns: usize,
    strip_bins: usize,
    pose: Vec<[f32; POSE_DIMS]>,
    // Per unit: [columns × u16 entries][columns × f32 step][entries × u16 bin][entries × u8 level].
    hist: Vec<Box<[u8]>>,
    // Σ f² of each unit's histogram features, as stored.
    norms: Vec<f32>,
    // Dense histogram features of the units being learnt, most recent last.
    hot: Vec<(usize, Box<[f32]>)>,
}

impl PartialEq for Units {
    fn eq(&self, other: &Self) -> bool {
        self.columns == other.columns
            && self.strip_bins == other.strip_bins
            && self.pose == other.pose
            && self.hist == other.hist
    }
}

/// One strip of a unit, as stored.
#[derive(Clone, Copy, Debug)]
pub struct StripRef<'a> {
    bins: &'a [u8],
    levels: &'a [u8],
    step: f32,
}

impl<'a> StripRef<'a> {
    pub fn len(&self) -> usize {
        self.levels.len()
    }

    pub fn is_empty(&self) -> bool {
        self.levels.is_empty()
    }

    /// The strip's step: an entry's feature is its level times it.
    pub fn step(&self) -> f32 {
        self.step
    }

    /// The stored levels, in the bins' order.
    pub fn raw_levels(&self) -> &'a [u8] {
        self.levels
    }

    /// The stored bins, in increasing order, as they are stored (little-endian u16).
    pub fn raw_bins(&self) -> &'a [u8] {
        self.bins
    }

    /// The stored bins and their levels, in increasing bin order (`entries` with the levels
    /// as stored).
    pub fn levels(&self) -> impl Iterator<Item = (usize, u8)> + use<'a> {
        self.bins
            .chunks_exact(2)
            .zip(self.levels)
            .map(|(b, &l)| (usize::from(u16::from_le_bytes([b[0], b[1]])), l))
    }

    /// The stored bins and their features, in increasing bin order.
    pub fn entries(&self) -> impl Iterator<Item = (usize, f32)> + 'a {
        let step = self.step;
        self.levels().map(move |(i, l)| (i, f32::from(l) * step))
    }
}

fn read_u16(b: &[u8], i: usize) -> usize {
    usize::from(u16::from_le_bytes([b[2 * i], b[2 * i + 1]]))
}

fn read_f32(b: &[u8], i: usize) -> f32 {
    f32::from_le_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]])
}

impl Units {
    pub fn new(columns: usize, strip_bins: usize) -> Self {
        Units {
            columns,
            strip_bins,
            pose: Vec::new(),
            hist: Vec::new(),
            norms: Vec::new(),
            hot: Vec::new(),
        }
    }

    pub fn len(&self) -> usize {
        self.pose.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pose.is_empty()
    }

    pub fn columns(&self) -> usize {
        self.columns
    }

    pub fn strip_bins(&self) -> usize {
        self.strip_bins
    }

    pub fn hist_dims(&self) -> usize {
        self.columns * self.strip_bins
    }

    /// All dimensions: the histogram's, then the pose's.
    pub fn dim(&self) -> usize {
        self.hist_dims() + POSE_DIMS
    }

    pub fn pose(&self, unit: usize) -> &[f32; POSE_DIMS] {
        &self.pose[unit]
    }

    /// Σ f² of the unit's histogram features.
    pub fn hist_norm2(&self, unit: usize) -> f32 {
        self.norms[unit]
    }

    /// The entries `unit` stores, over all its strips.
    pub fn entries(&self, unit: usize) -> usize {
        let b = &self.hist[unit];
        (0..self.columns).map(|j| read_u16(b, j)).sum()
    }

    /// Strip `k` of `unit`.
    pub fn strip(&self, unit: usize, k: usize) -> StripRef<'_> {
        let b = &self.hist[unit];
        let c = self.columns;
        let start: usize = (0..k).map(|j| read_u16(b, j)).sum();
        let n = read_u16(b, k);
        let total = self.entries(unit);
        let bins_at = 2 * c + 4 * c;
        let levels_at = bins_at + 2 * total;
        StripRef {
            bins: &b[bins_at + 2 * start..bins_at + 2 * (start + n)],
            levels: &b[levels_at + start..levels_at + start + n],
            step: read_f32(&b[2 * c..], k),
        }
    }

    /// The strips of `unit` in order: `strip` for k = 0, 1, …, each found from the last one's
    /// end rather than by summing the lengths before it (which made a pass over a unit's
    /// strips quadratic in the cells: 60 at the defaults).
    pub fn strips(&self, unit: usize) -> impl Iterator<Item = StripRef<'_>> {
        let b = &self.hist[unit];
        let c = self.columns;
        let total = self.entries(unit);
        let bins_at = 2 * c + 4 * c;
        let levels_at = bins_at + 2 * total;
        let mut start = 0;
        (0..c).map(move |k| {
            let n = read_u16(b, k);
            let strip = StripRef {
                bins: &b[bins_at + 2 * start..bins_at + 2 * (start + n)],
                levels: &b[levels_at + start..levels_at + start + n],
                step: read_f32(&b[2 * c..], k),
            };
            start += n;
            strip
        })
    }

    /// The unit's histogram features as stored (what every score uses), dense, into `out`
    /// (hist_dims long).
    pub fn decode_hist(&self, unit: usize, out: &mut [f32]) {
        out.fill(0.0);
        for (strip, out) in self.strips(unit).zip(out.chunks_exact_mut(self.strip_bins)) {
            for (i, f) in strip.entries() {
                out[i] = f;
            }
        }
    }

    /// Strip `k` of the unit's histogram features, dense, into `out` (bins³ long).
    pub fn decode_strip(&self, unit: usize, k: usize, out: &mut [f32]) {
        out.fill(0.0);
        for (i, f) in self.strip(unit, k).entries() {
            out[i] = f;
        }
    }

    /// Σ f·x over the unit's histogram features, for `x` the histogram part of a frame's
    /// features.
    pub fn hist_dot(&self, unit: usize, x: &[f32]) -> f32 {
        let mut dot = 0.0;
        for (strip, xs) in self.strips(unit).zip(x.chunks_exact(self.strip_bins)) {
            let mut s = 0.0f32;
            for (b, &l) in strip.bins.chunks_exact(2).zip(strip.levels) {
                s += xs[usize::from(u16::from_le_bytes([b[0], b[1]]))] * f32::from(l);
            }
            dot += s * strip.step;
        }
        dot
    }

    /// The squared distance of `unit` from `x` (a full feature vector) over `mask`; `x_norm2`
    /// is Σ x² over the histogram dimensions of `mask`.
    pub fn distance2(&self, unit: usize, x: &[f32], mask: &Range<usize>, x_norm2: f32) -> f32 {
        let h = self.hist_dims();
        debug_assert!(
            mask.start == 0 || mask.start >= h,
            "a mask takes all the histogram or none"
        );
        let mut d = 0.0;
        if mask.start < h {
            d += (x_norm2 + self.norms[unit] - 2.0 * self.hist_dot(unit, &x[..h])).max(0.0);
        }
        if mask.end > h {
            let p = &self.pose[unit];
            for k in mask.start.max(h)..mask.end {
                let diff = x[k] - p[k - h];
                d += diff * diff;
            }
        }
        d
    }

    /// The `k` units nearest to histogram features `x` (Σ f² = `xn`), nearest first.
    pub fn nearest_in_histogram(&self, x: &[f32], xn: f32, k: usize) -> Vec<usize> {
        let hist = 0..x.len();
        let mut d: Vec<(f32, usize)> = (0..self.len())
            .map(|u| (self.distance2(u, x, &hist, xn), u))
            .collect();
        let k = k.min(d.len());
        if k < d.len() {
            d.select_nth_unstable_by(k, |a, b| a.0.total_cmp(&b.0));
            d.truncate(k);
        }
        d.sort_by(|a, b| a.0.total_cmp(&b.0));
        d.into_iter().map(|(_, u)| u).collect()
    }

    /// Appends a unit at `x` (a full feature vector).
    pub fn push(&mut self, x: &[f32]) {
        let h = self.hist_dims();
        let (hist, norm) = self.encode(&x[..h]);
        self.hist.push(hist);
        self.norms.push(norm);
        self.pose.push(std::array::from_fn(|k| x[h + k]));
    }

    /// The unit's full feature vector, dense, into `out`.
    pub fn get(&self, unit: usize, out: &mut [f32]) {
        let h = self.hist_dims();
        self.decode_hist(unit, &mut out[..h]);
        out[h..].copy_from_slice(&self.pose[unit]);
    }

    /// Replaces the unit's features by `x` (a full feature vector).
    pub fn set(&mut self, unit: usize, x: &[f32]) {
        let h = self.hist_dims();
        self.hot.retain(|(u, _)| *u != unit);
        let (hist, norm) = self.encode(&x[..h]);
        self.hist[unit] = hist;
        self.norms[unit] = norm;
        self.pose[unit] = std::array::from_fn(|k| x[h + k]);
    }

    /// Moves `unit` by `rate` of the way towards `x` in the dimensions of `mask`.
    pub fn move_towards(&mut self, unit: usize, x: &[f32], mask: &Range<usize>, rate: f32) {
        let h = self.hist_dims();
        if mask.end > h {
            let p = &mut self.pose[unit];
            for k in mask.start.max(h)..mask.end {
                p[k - h] += rate * (x[k] - p[k - h]);
            }
        }
        if mask.start >= h || rate == 0.0 {
            return;
        }
        let mut dense = match self.hot.iter().position(|(u, _)| *u == unit) {
            Some(i) => self.hot.remove(i).1,
            None => {
                let mut d = vec![0.0; h].into_boxed_slice();
                self.decode_hist(unit, &mut d);
                d
            }
        };
        for (w, &xi) in dense[mask.start..mask.end.min(h)]
            .iter_mut()
            .zip(&x[mask.start..mask.end.min(h)])
        {
            *w += rate * (xi - *w);
        }
        let (hist, norm) = self.encode(&dense);
        self.hist[unit] = hist;
        self.norms[unit] = norm;
        if self.hot.len() >= HOT_UNITS {
            self.hot.remove(0);
        }
        self.hot.push((unit, dense));
    }

    /// Forgets the dense copies of the units being learnt (their encoded form stays).
    pub fn drop_dense_copies(&mut self) {
        self.hot.clear();
    }

    /// Removes `unit`, moving the last unit into its place.
    pub fn swap_remove(&mut self, unit: usize) {
        let last = self.len() - 1;
        self.pose.swap_remove(unit);
        self.hist.swap_remove(unit);
        self.norms.swap_remove(unit);
        self.hot.retain(|(u, _)| *u != unit);
        for (u, _) in &mut self.hot {
            if *u == last {
                *u = unit;
            }
        }
    }

    /// Bytes the units take on the heap (with the allocations' own bookkeeping, 16 bytes
    /// each, as glibc's allocator has it), the dense copies of the units being learnt apart.
    pub fn heap_bytes(&self) -> usize {
        let per_unit = std::mem::size_of::<[f32; POSE_DIMS]>()
            + std::mem::size_of::<Box<[u8]>>()
            + std::mem::size_of::<f32>()
            + 16;
        self.len() * per_unit + self.hist.iter().map(|b| b.len()).sum::<usize>()
    }

    /// Bytes of the dense copies of the units being learnt (`HOT_UNITS` at most).
    pub fn learning_bytes(&self) -> usize {
        self.hot.iter().map(|(_, d)| d.len() * 4 + 32).sum()
    }

    /// The encoded histogram of `unit`, as the model file stores it.
    pub fn encoded(&self, unit: usize) -> &[u8] {
        &self.hist[unit]
    }

    /// Appends a unit from its pose features and its encoded histogram, checking every length,
    /// index, level and step first.
    pub fn push_encoded(
        &mut self,
        pose: [f32; POSE_DIMS],
        hist: Box<[u8]>,
    ) -> Result<(), UnitError> {
        if let Some(v) = pose
            .iter()
            .find(|v| !v.is_finite() || v.abs() > MAX_POSE_FEATURE)
        {
            return Err(UnitError(format!("a pose feature of {v}")));
        }
        let c = self.columns;
        if hist.len() < 6 * c {
            return Err(UnitError(
                "a unit's histogram is shorter than its header".into(),
            ));
        }
        let total: usize = (0..c).map(|j| read_u16(&hist, j)).sum();
        if hist.len() != 6 * c + 3 * total {
            return Err(UnitError(format!(
                "a unit's histogram holds {} bytes, its {total} entries need {}",
                hist.len(),
                6 * c + 3 * total
            )));
        }
        let mut norm = 0.0;
        let mut start = 0;
        for k in 0..c {
            let step = read_f32(&hist[2 * c..], k);
            if !step.is_finite() || !(0.0..=MAX_STEP).contains(&step) {
                return Err(UnitError(format!("a strip's step of {step}")));
            }
            let n = read_u16(&hist, k);
            let mut previous = None;
            for e in start..start + n {
                let bin = read_u16(&hist[6 * c..], e);
                let level = hist[6 * c + 2 * total + e];
                if bin >= self.strip_bins || previous.is_some_and(|p| p >= bin) || level == 0 {
                    return Err(UnitError(format!(
                        "entry {e} of a unit's histogram (bin {bin}, level {level})"
                    )));
                }
                previous = Some(bin);
                let f = f32::from(level) * step;
                norm += f * f;
            }
            start += n;
        }
        self.pose.push(pose);
        self.hist.push(hist);
        self.norms.push(norm);
        Ok(())
    }

    /// Encodes dense histogram features: per strip, each bin to the nearest level of the
    /// strip's step, the bins of level 0 left out; returns the bytes and Σ f² as stored.
    fn encode(&self, hist: &[f32]) -> (Box<[u8]>, f32) {
        let c = self.columns;
        let n = self.strip_bins;
        let mut counts = vec![0u16; c];
        let mut steps = vec![0f32; c];
        let mut bins: Vec<u16> = Vec::new();
        let mut levels: Vec<u8> = Vec::new();
        let mut norm = 0.0;
        for k in 0..c {
            let strip = &hist[k * n..(k + 1) * n];
            let max = strip.iter().fold(0.0f32, |m, &f| m.max(f));
            if max.is_nan() || max <= 0.0 {
                continue;
            }
            let step = (max / LEVELS as f32).min(MAX_STEP);
            let before = levels.len();
            for (i, &f) in strip.iter().enumerate() {
                let level = (f / step).round().min(LEVELS as f32);
                if level.is_nan() || level < 1.0 {
                    continue;
                }
                let level = level as u8;
                bins.push(i as u16);
                levels.push(level);
                let q = f32::from(level) * step;
                norm += q * q;
            }
            counts[k] = (levels.len() - before) as u16;
            steps[k] = step;
        }
        let mut out = Vec::with_capacity(6 * c + 3 * levels.len());
        for v in counts {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for v in steps {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for v in bins {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&levels);
        (out.into_boxed_slice(), norm)
    }
}

impl Weights for Units {
    fn len(&self) -> usize {
        Units::len(self)
    }

    fn dim(&self) -> usize {
        Units::dim(self)
    }

    /// Over every unit or the candidates, by `distance2`: Σ x² is taken once, and each unit
    /// costs its stored bins.
    fn nearest_two(
        &self,
        x: &[f32],
        mask: Range<usize>,
        candidates: Option<&[usize]>,
    ) -> Option<[(usize, f32); 2]> {
        let h = self.hist_dims();
        let x_norm2: f32 = x[mask.start.min(h)..mask.end.min(h)]
            .iter()
            .map(|v| v * v)
            .sum();
        let mut best = NearestTwo::default();
        let mut consider = |u: usize| best.offer(u, self.distance2(u, x, &mask, x_norm2));
        match candidates {
            Some(c) => c.iter().for_each(|&u| consider(u)),
            None => (0..self.len()).for_each(consider),
        }
        best.get()
    }

    fn move_towards(&mut self, unit: usize, x: &[f32], mask: &Range<usize>, rate: f32) {
        Units::move_towards(self, unit, x, mask, rate)
    }

    fn push(&mut self, x: &[f32]) {
        Units::push(self, x)
    }

    fn get(&self, unit: usize, out: &mut [f32]) {
        Units::get(self, unit, out)
    }

    fn set(&mut self, unit: usize, x: &[f32]) {
        Units::set(self, unit, x)
    }

    fn swap_remove(&mut self, unit: usize) {
        Units::swap_remove(self, unit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gng::SplitMix;

    fn random_features(rng: &mut SplitMix, n: usize) -> Vec<f32> {
        (0..n)
            .map(|_| {
                let r = rng.next_u64();
                if r.is_multiple_of(5) {
                    (r >> 40) as f32 / (1u64 << 24) as f32 * 4.0
                } else {
                    0.0
                }
            })
            .collect()
    }

    #[test]
    fn a_unit_decodes_within_half_a_level_and_drops_only_bins_of_level_0() {
        let mut rng = SplitMix(5);
        let mut units = Units::new(3, 64);
        let mut x = random_features(&mut rng, 3 * 64);
        x[5] = 1e-4;
        x.extend_from_slice(&[1.0; POSE_DIMS]);
        units.push(&x);
        let mut back = vec![0.0; units.dim()];
        units.get(0, &mut back);
        for k in 0..3 {
            let strip = &x[k * 64..(k + 1) * 64];
            let step = strip.iter().fold(0.0f32, |m, &f| m.max(f)) / 255.0;
            for i in 0..64 {
                let (want, got) = (strip[i], back[k * 64 + i]);
                if want < step / 2.0 {
                    assert_eq!(got, 0.0);
                } else {
                    assert!((want - got).abs() <= step / 2.0 + 1e-6, "{want} {got}");
                }
            }
        }
        assert_eq!(&back[192..], &[1.0; POSE_DIMS]);
        let norm: f32 = back[..192].iter().map(|f| f * f).sum();
        assert!((units.hist_norm2(0) - norm).abs() < 1e-3);
    }

    #[test]
    fn distances_match_the_dense_ones() {
        let mut rng = SplitMix(9);
        let mut units = Units::new(2, 27);
        let mut w = random_features(&mut rng, 54);
        w.extend((0..POSE_DIMS).map(|k| k as f32));
        units.push(&w);
        let mut stored = vec![0.0; units.dim()];
        units.get(0, &mut stored);
        let mut x = random_features(&mut rng, 54);
        x.extend((0..POSE_DIMS).map(|k| 2.0 * k as f32));
        for mask in [0..54, 0..63, 54..63] {
            let xn: f32 = x[mask.start..mask.end.min(54)].iter().map(|v| v * v).sum();
            let dense: f32 = (mask.clone()).map(|i| (x[i] - stored[i]).powi(2)).sum();
            let got = units.distance2(0, &x, &mask, xn);
            assert!(
                (dense - got).abs() < 1e-3 * dense.max(1.0),
                "{mask:?}: {dense} {got}"
            );
        }
    }

    #[test]
    fn the_strips_in_order_are_the_strips_one_by_one() {
        let mut rng = SplitMix(5);
        let mut units = Units::new(5, 16);
        let mut x = random_features(&mut rng, 80);
        // An empty strip among them, after one that holds something.
        x[32..48].fill(0.0);
        x[16] = 1.0;
        x.extend_from_slice(&[0.5; POSE_DIMS]);
        units.push(&x);
        let walked: Vec<_> = units
            .strips(0)
            .map(|s| s.entries().collect::<Vec<_>>())
            .collect();
        assert_eq!(walked.len(), 5);
        for (k, w) in walked.iter().enumerate() {
            assert_eq!(
                *w,
                units.strip(0, k).entries().collect::<Vec<_>>(),
                "strip {k}"
            );
        }
        assert!(walked[2].is_empty() && !walked[1].is_empty());
    }

    #[test]
    fn small_steps_accumulate_while_a_unit_learns() {
        // A rate far below the quantisation's resolution still gets the unit there.
        let mut units = Units::new(1, 8);
        let mut x = vec![0.0f32; 8 + POSE_DIMS];
        x[0] = 4.0;
        x[1] = 1.0;
        units.push(&x);
        let mut target = x.clone();
        target[1] = 1.5;
        for _ in 0..2000 {
            units.move_towards(0, &target, &(0..8 + POSE_DIMS), 0.002);
        }
        let mut back = vec![0.0; 8 + POSE_DIMS];
        units.get(0, &mut back);
        assert!((back[1] - 1.5).abs() < 0.05, "{}", back[1]);
        units.drop_dense_copies();
        units.get(0, &mut back);
        assert!((back[1] - 1.5).abs() < 0.05, "{}", back[1]);
    }

    #[test]
    fn encoded_units_are_checked_on_the_way_in() {
        let mut rng = SplitMix(2);
        let mut units = Units::new(2, 16);
        let mut x = random_features(&mut rng, 32);
        x.extend_from_slice(&[0.5; POSE_DIMS]);
        units.push(&x);
        let good = units.encoded(0).to_vec();
        let mut other = Units::new(2, 16);
        assert!(
            other
                .push_encoded([0.5; POSE_DIMS], good.clone().into())
                .is_ok()
        );
        assert!(
            other
                .push_encoded([f32::NAN; POSE_DIMS], good.clone().into())
                .is_err()
        );
        assert!(
            other
                .push_encoded([1e30; POSE_DIMS], good.clone().into())
                .is_err()
        );
        assert!(
            other
                .push_encoded([0.5; POSE_DIMS], good[..good.len() - 1].into())
                .is_err()
        );
        let mut bad_step = good.clone();
        bad_step[4..8].copy_from_slice(&f32::INFINITY.to_le_bytes());
        assert!(
            other
                .push_encoded([0.5; POSE_DIMS], bad_step.into())
                .is_err()
        );
        let mut bad_bin = good.clone();
        bad_bin[12..14].copy_from_slice(&99u16.to_le_bytes());
        assert!(
            other
                .push_encoded([0.5; POSE_DIMS], bad_bin.into())
                .is_err()
        );
        let mut other_units = Units::new(2, 16);
        other_units
            .push_encoded([0.5; POSE_DIMS], good.into())
            .unwrap();
        let (mut a, mut b) = (vec![0.0; 41], vec![0.0; 41]);
        units.get(0, &mut a);
        other_units.get(0, &mut b);
        assert_eq!(a, b);
    }

    #[test]
    fn swap_remove_keeps_the_hot_copies_with_their_units() {
        let mut units = Units::new(1, 4);
        for v in [1.0, 2.0, 3.0] {
            let mut x = vec![v; 4];
            x.extend_from_slice(&[v; POSE_DIMS]);
            units.push(&x);
        }
        let mut t = vec![3.5f32; 4 + POSE_DIMS];
        t[4..].fill(3.0);
        units.move_towards(2, &t, &(0..4 + POSE_DIMS), 0.5);
        units.swap_remove(0);
        let mut back = vec![0.0; 4 + POSE_DIMS];
        units.get(0, &mut back);
        assert!((back[0] - 3.25).abs() < 0.01, "{back:?}");
        assert_eq!(units.len(), 2);
    }
}
