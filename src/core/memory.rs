// The visuo-spatial memory of the paper (sections III-B and IV), in plain Rust: feature
// vectors made of a frame's histogram and pose, a Growing Neural Gas over them, the expected
// histogram for a place, the KL-divergence score, and per-unit score statistics for the
// automatic threshold.

use crate::core::gng::{Gng, GngParams, StepReport};
use crate::core::histogram::HistogramParams;
use crate::core::pose::Pose;

/// Pose features: position (3), and the rotated camera x and z axes (3 + 3), which together
/// fix the orientation continuously (359° and 1° are close) whatever the axis convention.
pub const POSE_DIMS: usize = 9;

/// Histogram features are ln(1 + p/ε) of the normalised counts p: 0 for an empty bin, and the
/// log damps the large bins (the wall's colour), as the paper does.
pub const LOG_EPSILON: f32 = 1e-3;

/// Additive smoothing of both histograms in the KL divergence, in counts per bin.
pub const KL_SMOOTHING: f64 = 0.5;

/// Units blended into the expected histogram when querying by pose.
pub const POSE_NEIGHBOURS: usize = 3;

/// Below this many calibration scores, a unit's threshold uses the pooled statistics of all
/// units instead of its own.
pub const MIN_UNIT_SAMPLES: u64 = 5;

/// How a frame becomes a feature vector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeatureLayout {
    /// Histogram dimensions: columns · bins³.
    pub hist_dims: usize,
    /// Metres → feature units.
    pub pose_weight: f32,
    /// Unit axis vectors → feature units.
    pub orientation_weight: f32,
}

impl FeatureLayout {
    pub fn dim(&self) -> usize {
        self.hist_dims + POSE_DIMS
    }

    pub fn hist_range(&self) -> std::ops::Range<usize> {
        0..self.hist_dims
    }

    pub fn pose_range(&self) -> std::ops::Range<usize> {
        self.hist_dims..self.hist_dims + POSE_DIMS
    }
}

/// ln(1 + p/ε) of each bin's share of `pixels`.
pub fn histogram_features(counts: &[u32], pixels: u64, out: &mut [f32]) {
    let scale = 1.0 / (pixels.max(1) as f32 * LOG_EPSILON);
    for (o, &c) in out.iter_mut().zip(counts) {
        *o = (c as f32 * scale).ln_1p();
    }
}

/// The share of each bin that histogram features stand for, normalised to sum to 1.
pub fn feature_distribution(features: &[f32], out: &mut [f64]) {
    let mut total = 0.0;
    for (o, &f) in out.iter_mut().zip(features) {
        *o = f64::from(f.max(0.0)).exp_m1() * f64::from(LOG_EPSILON);
        total += *o;
    }
    if total > 0.0 {
        out.iter_mut().for_each(|o| *o /= total);
    } else {
        let n = out.len() as f64;
        out.iter_mut().for_each(|o| *o = 1.0 / n);
    }
}

fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [x, y, z, w] = q;
    // v + 2w(u×v) + 2u×(u×v), u = (x, y, z)
    let u = [x, y, z];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let t = cross(u, v).map(|c| 2.0 * c);
    let ut = cross(u, t);
    [
        v[0] + w * t[0] + ut[0],
        v[1] + w * t[1] + ut[1],
        v[2] + w * t[2] + ut[2],
    ]
}

/// Position × `pose_weight`, then the rotated x and z axes × `orientation_weight`.
pub fn pose_features(pose: &Pose, layout: &FeatureLayout, out: &mut [f32]) {
    let ex = rotate(pose.orientation, [1.0, 0.0, 0.0]);
    let ez = rotate(pose.orientation, [0.0, 0.0, 1.0]);
    let pw = f64::from(layout.pose_weight);
    let ow = f64::from(layout.orientation_weight);
    for k in 0..3 {
        out[k] = (pose.position[k] * pw) as f32;
        out[3 + k] = (ex[k] * ow) as f32;
        out[6 + k] = (ez[k] * ow) as f32;
    }
}

/// D(actual ‖ expected), both smoothed by `KL_SMOOTHING` counts a bin; `expected` is a
/// distribution (sums to 1), scaled here to the actual total.
pub fn kl_divergence(actual: &[u32], pixels: u64, expected: &[f64]) -> f64 {
    let n = actual.len() as f64;
    let total = pixels as f64 + n * KL_SMOOTHING;
    let mut kl = 0.0;
    for (&c, &e) in actual.iter().zip(expected) {
        let p = (f64::from(c) + KL_SMOOTHING) / total;
        let q = (e * pixels as f64 + KL_SMOOTHING) / total;
        kl += p * (p / q).ln();
    }
    kl.max(0.0)
}

/// The additive smoothing of a strip's histograms, per bin: `KL_SMOOTHING` shared among the
/// strips, so that a strip's histogram is smoothed as much, relative to its pixels, as a
/// whole frame's.
pub fn strip_smoothing(columns: u32) -> f64 {
    KL_SMOOTHING / f64::from(columns.max(1))
}

/// The alarm rule: an alarm while at least `min_frames` of the last `window` frames were judged
/// changed (`min_frames` capped at `window`, `window` at least 1).
#[derive(Clone, Debug, Default)]
pub struct AlarmRule {
    recent: std::collections::VecDeque<bool>,
}

impl AlarmRule {
    /// Takes in one frame's decision and says whether the frame is in alarm.
    pub fn push(&mut self, changed: bool, window: u32, min_frames: u32) -> bool {
        let window = window.max(1) as usize;
        self.recent.push_back(changed);
        while self.recent.len() > window {
            self.recent.pop_front();
        }
        self.recent.iter().filter(|&&c| c).count() >= (min_frames as usize).clamp(1, window)
    }

    /// Forgets the frames seen (after a seek they are not the ones before the next).
    pub fn reset(&mut self) {
        self.recent.clear();
    }
}

/// Running count, mean and variance of a unit's scores on unchanged footage (Welford).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UnitStats {
    pub count: u64,
    pub mean: f64,
    pub m2: f64,
}

impl UnitStats {
    pub fn add(&mut self, x: f64) {
        self.count += 1;
        let delta = x - self.mean;
        self.mean += delta / self.count as f64;
        self.m2 += delta * (x - self.mean);
    }

    pub fn merge(&mut self, other: &UnitStats) {
        if other.count == 0 {
            return;
        }
        let n = self.count + other.count;
        let delta = other.mean - self.mean;
        self.mean += delta * other.count as f64 / n as f64;
        self.m2 += other.m2 + delta * delta * self.count as f64 * other.count as f64 / n as f64;
        self.count = n;
    }

    pub fn std_dev(&self) -> f64 {
        if self.count < 2 {
            0.0
        } else {
            (self.m2 / (self.count - 1) as f64).sqrt()
        }
    }
}

/// How a frame is scored against the memory.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scoring {
    /// The paper: the whole histogram against the blend of the units nearest in pose (or the
    /// best match in histogram without a pose).
    Paper,
    /// Each vertical strip against the strips of the `neighbors` units nearest in pose (or in
    /// histogram without a pose), shifted by up to `shift` strips either way; a strip keeps its
    /// best match, and the frame scores as its worst strip. With `light_tolerance` > 0, the
    /// frame's light relative to its matches is estimated (within 1 ± `light_tolerance`) and,
    /// when it differs by a step (`LIGHT_STEP`) or more, the strips are matched again against
    /// the memory's relit to it (`relight`), each keeping the better match.
    Strips {
        neighbors: usize,
        shift: usize,
        light_tolerance: f64,
    },
}

/// The best match of one strip of a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StripMatch {
    /// D(strip ‖ matched strip).
    pub score: f64,
    /// The unit matched.
    pub unit: usize,
    /// Which of the unit's strips: the frame's strip plus the shift.
    pub strip: usize,
    /// The light the unit's strip was relit to for the match (1 = as learnt).
    pub light: f64,
}

/// What the memory expects at a frame, and how surprising the frame is.
#[derive(Clone, Debug, PartialEq)]
pub struct Assessment {
    /// The unit the frame is attributed to (nearest in pose, or best match in histogram).
    pub unit: usize,
    /// The expected distribution over the histogram's bins (sums to 1): with strips, each
    /// strip's best match, holding that strip's share of the frame's pixels.
    pub expected: Vec<f64>,
    /// D(actual ‖ expected), or with strips the worst strip's.
    pub score: f64,
    /// With strips: each strip's best match, in order; empty for the paper's scoring.
    pub strips: Vec<StripMatch>,
    /// The frame's light relative to the memory, as estimated for the strips (1 when not
    /// estimated, or within half a step of 1).
    pub light: f64,
}

impl Assessment {
    /// The strip that gave the frame's score (with strips).
    pub fn worst_strip(&self) -> Option<usize> {
        (0..self.strips.len())
            .max_by(|&a, &b| self.strips[a].score.total_cmp(&self.strips[b].score))
    }
}

/// Per unit, the smoothed log-probabilities of each strip's expected distribution, for the
/// strip scoring: filled when a unit is first a candidate, cleared when the network learns.
#[derive(Clone, Debug, Default)]
struct StripCache {
    /// The pixels a strip is assumed to hold for the smoothing of the expected side.
    strip_pixels: f64,
    units: Vec<Option<UnitLogs>>,
}

/// A relit strip: unit, strip, light step.
type RelitKey = (u32, u32, i32);

/// A strip of a unit relit to a light: ln q, Σ ln q, and the divergence of the strip as
/// learnt from itself relit (what the relighting alone costs a match).
#[derive(Clone, Debug)]
struct RelitStrip {
    logq: Box<[f32]>,
    sum: f64,
    spread: f64,
}

/// One unit's strips for the strip scoring: columns · bins³ values of ln q, and per strip Σ ln q.
type UnitLogs = (Box<[f32]>, Box<[f64]>);

/// The memory: a GNG over (histogram, pose) features, with per-unit score statistics.
#[derive(Clone, Debug)]
pub struct Memory {
    pub histogram: HistogramParams,
    pub layout: FeatureLayout,
    gng: Gng,
    stats: Vec<UnitStats>,
    index: Option<PoseIndex>,
    // Learning steps since the pose index was built.
    stale_steps: u32,
    scratch: Vec<f32>,
    strip_cache: StripCache,
    // Single strips of units relit to a light (its step), as (ln q, Σ ln q), filled as frames
    // need them: (unit, strip, step) → logs.
    relit: std::collections::HashMap<RelitKey, RelitStrip>,
    relit_pixels: f64,
    light: LightTracker,
    frame_gain: Option<f64>,
}

// Relit strips kept, at most (4 KiB each at 10 bins): light drifts slowly, so the strips of
// the units in view at the current step, and a few steps around it.
const RELIT_STRIPS: usize = 4096;

// In the modes that keep learning, the pose index is rebuilt after this many steps, or at
// once when a unit is inserted or removed; units move slowly in between.
const INDEX_REFRESH_STEPS: u32 = 100;

impl Memory {
    pub fn new(
        histogram: HistogramParams,
        layout: FeatureLayout,
        params: GngParams,
        seed: u64,
    ) -> Self {
        Memory {
            histogram,
            layout,
            gng: Gng::new(layout.dim(), params, seed),
            stats: Vec::new(),
            index: None,
            stale_steps: 0,
            scratch: vec![0.0; layout.dim()],
            strip_cache: StripCache::default(),
            relit: Default::default(),
            relit_pixels: 0.0,
            light: LightTracker::default(),
            frame_gain: None,
        }
    }

    pub fn from_parts(
        histogram: HistogramParams,
        layout: FeatureLayout,
        gng: Gng,
        stats: Vec<UnitStats>,
    ) -> Self {
        Memory {
            histogram,
            layout,
            scratch: vec![0.0; layout.dim()],
            gng,
            stats,
            index: None,
            stale_steps: 0,
            strip_cache: StripCache::default(),
            relit: Default::default(),
            relit_pixels: 0.0,
            light: LightTracker::default(),
            frame_gain: None,
        }
    }

    pub fn gng(&self) -> &Gng {
        &self.gng
    }

    pub fn set_gng_params(&mut self, params: GngParams) {
        self.gng.set_params(params);
    }

    pub fn stats(&self) -> &[UnitStats] {
        &self.stats
    }

    pub fn units(&self) -> usize {
        self.gng.len()
    }

    /// The feature vector of a frame into the scratch buffer; returns the dimensions it fills.
    fn features(
        &mut self,
        counts: &[u32],
        pixels: u64,
        pose: Option<&Pose>,
    ) -> std::ops::Range<usize> {
        let layout = self.layout;
        histogram_features(counts, pixels, &mut self.scratch[layout.hist_range()]);
        match pose {
            Some(pose) => {
                pose_features(pose, &layout, &mut self.scratch[layout.pose_range()]);
                0..layout.dim()
            }
            None => layout.hist_range(),
        }
    }

    /// Learns from one frame. Frames without a pose train the histogram part only.
    pub fn learn(&mut self, counts: &[u32], pixels: u64, pose: Option<&Pose>) -> StepReport {
        let mask = self.features(counts, pixels, pose);
        let x = std::mem::take(&mut self.scratch);
        let report = self.gng.learn(&x, mask);
        self.scratch = x;
        self.strip_cache.units.clear();
        self.relit.clear();
        // Per-unit statistics follow the units: removals swap the last one in.
        for &removed in &report.removed {
            self.stats.swap_remove(removed);
        }
        self.stats.resize(self.gng.len(), UnitStats::default());
        self.stale_steps += 1;
        if report.inserted || !report.removed.is_empty() || self.stale_steps >= INDEX_REFRESH_STEPS
        {
            self.index = None;
        }
        report
    }

    /// Assesses a frame: the expected histogram for where it was taken (the units nearest in
    /// pose, or the best histogram match without a pose) and the KL score.
    pub fn assess(
        &mut self,
        counts: &[u32],
        pixels: u64,
        pose: Option<&Pose>,
    ) -> Option<Assessment> {
        if self.gng.is_empty() {
            return None;
        }
        let hist = self.layout.hist_range();
        let mut expected = vec![0.0f64; hist.len()];
        let unit;
        match pose {
            Some(pose) => {
                let mut q = [0.0f32; POSE_DIMS];
                pose_features(pose, &self.layout, &mut q);
                let nearest = self.nearest_in_pose(&q, POSE_NEIGHBOURS);
                unit = nearest[0].0;
                // Inverse-distance blend of the nearest units' distributions.
                let mut part = vec![0.0f64; hist.len()];
                let mut total = 0.0;
                for &(u, d2) in &nearest {
                    let w = 1.0 / (f64::from(d2).sqrt() + 1e-6);
                    feature_distribution(&self.gng.weight(u)[hist.clone()], &mut part);
                    for (e, p) in expected.iter_mut().zip(&part) {
                        *e += w * p;
                    }
                    total += w;
                }
                expected.iter_mut().for_each(|e| *e /= total);
            }
            None => {
                let mask = self.features(counts, pixels, None);
                let [(best, _), _] = self.gng.nearest_two(&self.scratch, mask)?;
                unit = best;
                feature_distribution(&self.gng.weight(unit)[hist], &mut expected);
            }
        }
        let score = kl_divergence(counts, pixels, &expected);
        Some(Assessment {
            unit,
            expected,
            score,
            light: 1.0,
            strips: Vec::new(),
        })
    }

    /// Assesses a frame with `scoring`.
    pub fn assess_with(
        &mut self,
        counts: &[u32],
        pixels: u64,
        pose: Option<&Pose>,
        scoring: Scoring,
    ) -> Option<Assessment> {
        match scoring {
            Scoring::Paper => self.assess(counts, pixels, pose),
            Scoring::Strips {
                neighbors,
                shift,
                light_tolerance,
            } => self.assess_strips(
                counts,
                pixels,
                pose,
                neighbors.max(1),
                shift,
                light_tolerance,
            ),
        }
    }

    /// The `k` units nearest to the frame's histogram features (scratch), nearest first.
    fn nearest_in_histogram(&self, k: usize) -> Vec<usize> {
        let hist = self.layout.hist_range();
        let x = &self.scratch[hist.clone()];
        let mut d: Vec<(f32, usize)> = (0..self.gng.len())
            .map(|u| {
                let w = &self.gng.weight(u)[hist.clone()];
                (x.iter().zip(w).map(|(a, b)| (a - b) * (a - b)).sum(), u)
            })
            .collect();
        let k = k.min(d.len());
        if k < d.len() {
            d.select_nth_unstable_by(k, |a, b| a.0.total_cmp(&b.0));
            d.truncate(k);
        }
        d.sort_by(|a, b| a.0.total_cmp(&b.0));
        d.into_iter().map(|(_, u)| u).collect()
    }

    /// Fills `cache` for `unit`, for strips assumed to hold `strip_pixels` pixels.
    fn strip_logs(
        gng: &Gng,
        histogram: &HistogramParams,
        layout: &FeatureLayout,
        cache: &mut StripCache,
        unit: usize,
        strip_pixels: f64,
    ) {
        if cache.strip_pixels != strip_pixels {
            cache.units.clear();
            cache.strip_pixels = strip_pixels;
        }
        if cache.units.len() < gng.len() {
            cache.units.resize(gng.len(), None);
        }
        if cache.units[unit].is_some() {
            return;
        }
        let n = histogram.bins_per_strip();
        let columns = histogram.columns as usize;
        let weights = &gng.weight(unit)[layout.hist_range()];
        let mut logq = vec![0f32; columns * n].into_boxed_slice();
        let mut sums = vec![0f64; columns].into_boxed_slice();
        let mut scratch = (Vec::new(), Vec::new());
        for k in 0..columns {
            let w = &weights[k * n..(k + 1) * n];
            (sums[k], _) = strip_log(
                w,
                histogram,
                strip_pixels,
                1.0,
                &mut logq[k * n..(k + 1) * n],
                &mut scratch,
            );
        }
        cache.units[unit] = Some((logq, sums));
    }

    fn assess_strips(
        &mut self,
        counts: &[u32],
        pixels: u64,
        pose: Option<&Pose>,
        neighbors: usize,
        shift: usize,
        tolerance: f64,
    ) -> Option<Assessment> {
        if self.gng.is_empty() {
            return None;
        }
        let n = self.histogram.bins_per_strip();
        let columns = self.histogram.columns as usize;
        let candidates = match pose {
            Some(pose) => {
                let mut q = [0.0f32; POSE_DIMS];
                pose_features(pose, &self.layout, &mut q);
                let near: Vec<usize> = self
                    .nearest_in_pose(&q, neighbors)
                    .into_iter()
                    .map(|(u, _)| u)
                    .collect();
                near
            }
            None => {
                self.features(counts, pixels, None);
                self.nearest_in_histogram(neighbors)
            }
        };
        let strip_pixels = pixels as f64 / columns as f64;
        for &u in &candidates {
            let cache = &mut self.strip_cache;
            Self::strip_logs(
                &self.gng,
                &self.histogram,
                &self.layout,
                cache,
                u,
                strip_pixels,
            );
        }
        // Each strip of the frame, made once for every comparison below.
        let alpha = strip_smoothing(self.histogram.columns);
        let frame: Vec<FrameStrip> = counts
            .chunks_exact(n)
            .map(|s| FrameStrip::new(s, alpha))
            .collect();
        let mut strips = match_strips(&frame, n, columns, &candidates, &self.strip_cache, shift);
        let mut light = 1.0;
        let mut matched = None;
        if tolerance > 0.0
            && let Some(gain) = self.frame_gain
        {
            // The frame was scaled by `gain` upstream (`colorhist normalize=memory`): the light
            // it shows over the memory, over that gain, is the scene's; the gain to ask for
            // next is its inverse.
            let shown = self.probe_light(&frame, &mut strips, shift, strip_pixels);
            light = self
                .light
                .follow((shown / gain).clamp(1.0 - tolerance, 1.0 + tolerance));
        } else if tolerance > 0.0 {
            // Otherwise, when the frame's light differs from the memory's by a step or more,
            // each strip is also matched against the strips relit to it, and keeps the better
            // match.
            let mut m = self.match_distributions(&strips);
            let ratio = self.light_ratio(counts, &m, tolerance);
            light = self.light.update(ratio);
            if light != 1.0 {
                let step = ((light - 1.0) / LIGHT_STEP).round() as i32;
                let before: Vec<(usize, usize)> =
                    strips.iter().map(|m| (m.unit, m.strip)).collect();
                self.match_relit(&frame, &mut strips, shift, step, strip_pixels);
                for ((s, e), was) in strips.iter().zip(&mut m).zip(before) {
                    if (s.unit, s.strip) != was {
                        self.match_distribution(s, e);
                    }
                }
            }
            matched = Some(m);
        }
        let matched = matched.unwrap_or_else(|| self.match_distributions(&strips));
        // Each strip's expectation is its best match (relit when matched so), with the strip's
        // share of the pixels.
        let mut expected = vec![0.0f64; self.layout.hist_dims];
        let mut relit = Vec::with_capacity(n);
        for (k, (m, e)) in strips.iter().zip(&matched).enumerate() {
            let share = counts[k * n..(k + 1) * n]
                .iter()
                .map(|&c| f64::from(c))
                .sum::<f64>()
                / pixels.max(1) as f64;
            relight(e, self.histogram.bins as usize, m.light, &mut relit);
            for (o, &p) in expected[k * n..(k + 1) * n].iter_mut().zip(&relit) {
                *o = p * share;
            }
        }
        let score = strips.iter().map(|m| m.score).fold(0.0, f64::max);
        Some(Assessment {
            unit: candidates[0],
            expected,
            score,
            strips,
            light,
        })
    }

    /// The distribution of a strip's match, as learnt, into `e`.
    fn match_distribution(&self, m: &StripMatch, e: &mut Vec<f64>) {
        let n = self.histogram.bins_per_strip();
        e.resize(n, 0.0);
        feature_distribution(&self.gng.weight(m.unit)[m.strip * n..(m.strip + 1) * n], e);
    }

    /// The distributions of the strips' matches, as learnt: for the light and the expectation.
    fn match_distributions(&self, strips: &[StripMatch]) -> Vec<Vec<f64>> {
        strips
            .iter()
            .map(|m| {
                let mut e = Vec::new();
                self.match_distribution(m, &mut e);
                e
            })
            .collect()
    }

    /// Each strip of the frame against strips k − shift … k + shift of the unit it matched,
    /// relit to light step `step`; a better match replaces the strip's.
    fn match_relit(
        &mut self,
        frame: &[FrameStrip],
        strips: &mut [StripMatch],
        shift: usize,
        step: i32,
        strip_pixels: f64,
    ) {
        let n = self.histogram.bins_per_strip();
        let columns = self.histogram.columns as usize;
        let light = 1.0 + f64::from(step) * LIGHT_STEP;
        let alpha = strip_smoothing(self.histogram.columns);
        if self.relit.len() > RELIT_STRIPS || self.relit_pixels != strip_pixels {
            self.relit.clear();
            self.relit_pixels = strip_pixels;
        }
        let mut scratch = (Vec::new(), Vec::new());
        for (k, (m, frame_strip)) in strips.iter_mut().zip(frame).enumerate() {
            let unit = m.unit;
            for j in k.saturating_sub(shift)..=(k + shift).min(columns - 1) {
                let key = (unit as u32, j as u32, step);
                if !self.relit.contains_key(&key) {
                    let w = &self.gng.weight(unit)[j * n..(j + 1) * n];
                    let mut logq = vec![0f32; n].into_boxed_slice();
                    let (sum, spread) = strip_log(
                        w,
                        &self.histogram,
                        strip_pixels,
                        light,
                        &mut logq,
                        &mut scratch,
                    );
                    self.relit.insert(key, RelitStrip { logq, sum, spread });
                }
                let r = &self.relit[&key];
                let kl = frame_strip.kl(&r.logq, r.sum, alpha).max(0.0);
                if kl < m.score {
                    *m = StripMatch {
                        score: kl,
                        unit,
                        strip: j,
                        light,
                    };
                }
            }
        }
    }

    /// The light the frame shows relative to the memory, within 1 ± `PROBE_STEPS` %: each
    /// strip's match (its unit, strips k − shift … k + shift) is tried relit `PROBE_STEPS`
    /// steps darker and brighter, and a parabola through the three sums of the strips' scores
    /// (the lowest three quarters of them, so that a changed strip does not pull) has its
    /// lowest point there. Relighting spreads a strip's colours over the neighbouring bins,
    /// more of them upwards than downwards, so each relit score is first lessened by that
    /// spreading's own cost (the memory's strip against itself relit): without it the
    /// estimate leans 1–2 % dark. A relit match better than a strip's own replaces it.
    fn probe_light(
        &mut self,
        frame: &[FrameStrip],
        strips: &mut [StripMatch],
        shift: usize,
        strip_pixels: f64,
    ) -> f64 {
        let kept = (strips.len() * 3).div_ceil(4);
        let total = |scores: &mut Vec<f64>| {
            scores.sort_by(f64::total_cmp);
            scores[..kept].iter().sum::<f64>()
        };
        let mut sums = [0.0; 3];
        let mut own: Vec<f64> = strips.iter().map(|m| m.score).collect();
        sums[1] = total(&mut own);
        for (side, step) in [(0, -PROBE_STEPS), (2, PROBE_STEPS)] {
            let mut probed: Vec<StripMatch> = strips
                .iter()
                .map(|m| StripMatch {
                    score: f64::INFINITY,
                    ..*m
                })
                .collect();
            self.match_relit(frame, &mut probed, shift, step, strip_pixels);
            let mut scores: Vec<f64> = probed
                .iter()
                .map(|m| m.score - self.relit[&(m.unit as u32, m.strip as u32, step)].spread)
                .collect();
            sums[side] = total(&mut scores);
            for (m, p) in strips.iter_mut().zip(&probed) {
                if p.score < m.score {
                    *m = *p;
                }
            }
        }
        let [down, here, up] = sums;
        let curvature = down - 2.0 * here + up;
        // Differences below this are no evidence either way (a frame just as learnt).
        const FLAT: f64 = 1e-4;
        let offset = if curvature > FLAT {
            (0.5 * (down - up) / curvature).clamp(-1.0, 1.0)
        } else if down < here.min(up) - FLAT {
            -1.0
        } else if up < here.min(down) - FLAT {
            1.0
        } else {
            0.0
        };
        1.0 + offset * f64::from(PROBE_STEPS) * LIGHT_STEP
    }

    /// The light of the frame relative to the memory: the mean brightness of its strips over
    /// that of their best matches (`matched`, one distribution a strip; from the bins'
    /// centres), within 1 ± `tolerance`.
    fn light_ratio(&self, counts: &[u32], matched: &[Vec<f64>], tolerance: f64) -> f64 {
        let n = self.histogram.bins_per_strip();
        let bins = self.histogram.bins as usize;
        let bright: Vec<f64> = (0..n)
            .map(|i| {
                (((i / (bins * bins)) + (i / bins) % bins + i % bins) as f64 + 1.5) / bins as f64
            })
            .collect();
        let (mut frame, mut memory, mut total) = (0.0, 0.0, 0.0);
        for (strip, e) in counts.chunks_exact(n).zip(matched) {
            let c: f64 = strip.iter().map(|&c| f64::from(c)).sum();
            frame += strip
                .iter()
                .zip(&bright)
                .map(|(&c, &b)| f64::from(c) * b)
                .sum::<f64>();
            memory += c * e.iter().zip(&bright).map(|(&p, &b)| p * b).sum::<f64>();
            total += c;
        }
        if total == 0.0 || memory <= 0.0 {
            return 1.0;
        }
        (frame / memory).clamp(1.0 - tolerance, 1.0 + tolerance)
    }

    /// The gain the next frames were scaled by upstream to undo the light (`normalize =
    /// memory`), or None when they were not: then strips are matched against the memory relit
    /// to the frame's light instead.
    pub fn set_frame_gain(&mut self, gain: Option<f64>) {
        self.frame_gain = gain;
    }

    /// Forgets the light of the frames assessed so far (after a seek, say).
    pub fn reset_light(&mut self) {
        self.light = LightTracker::default();
    }
}

/// ln q of one strip of a unit (its features `w`), relit to `light`, for strips assumed to
/// hold `strip_pixels` pixels, into `out`; returns Σ ln q and the divergence of the strip as
/// learnt (smoothed as a frame's strip is) from q.
fn strip_log(
    w: &[f32],
    histogram: &HistogramParams,
    strip_pixels: f64,
    light: f64,
    out: &mut [f32],
    (e, relit): &mut (Vec<f64>, Vec<f64>),
) -> (f64, f64) {
    let n = w.len();
    e.resize(n, 0.0);
    feature_distribution(w, e);
    relight(e, histogram.bins as usize, light, relit);
    let alpha = strip_smoothing(histogram.columns);
    let denominator = strip_pixels + n as f64 * alpha;
    let mut sum = 0.0;
    for (l, &q) in out.iter_mut().zip(relit.iter()) {
        let v = ((q * strip_pixels + alpha) / denominator).ln();
        *l = v as f32;
        sum += v;
    }
    let mut spread = 0.0;
    if light != 1.0 {
        for (&l, &p) in out.iter().zip(e.iter()) {
            let p = (p * strip_pixels + alpha) / denominator;
            spread += p * (p.ln() - f64::from(l));
        }
    }
    (sum, spread)
}

/// One strip of a frame, ready to be compared with strips of the memory: its non-empty bins,
/// its smoothed total, and Σ p ln p (p = (c + α) / total, the empty bins at once).
struct FrameStrip {
    nonzero: Vec<(u32, f32)>,
    total: f64,
    plogp: f64,
}

impl FrameStrip {
    fn new(strip: &[u32], alpha: f64) -> Self {
        let nonzero: Vec<(u32, f32)> = strip
            .iter()
            .enumerate()
            .filter(|&(_, &c)| c > 0)
            .map(|(i, &c)| (i as u32, c as f32))
            .collect();
        let total = strip.iter().map(|&c| f64::from(c)).sum::<f64>() + strip.len() as f64 * alpha;
        let p0 = alpha / total;
        let plogp = nonzero
            .iter()
            .map(|&(_, c)| {
                let p = (f64::from(c) + alpha) / total;
                p * p.ln()
            })
            .sum::<f64>()
            + (strip.len() - nonzero.len()) as f64 * p0 * p0.ln();
        FrameStrip {
            nonzero,
            total,
            plogp,
        }
    }

    /// D(strip ‖ q), for ln q = `lq` (smoothed with `alpha`) and Σ ln q = `sum`: Σ p ln q is
    /// (Σ c ln q + α Σ ln q) / total, over the non-empty bins and all.
    fn kl(&self, lq: &[f32], sum: f64, alpha: f64) -> f64 {
        let cross: f64 = self
            .nonzero
            .iter()
            .map(|&(i, c)| c * lq[i as usize])
            .sum::<f32>()
            .into();
        self.plogp - (cross + alpha * sum) / self.total
    }
}

/// The memory is relit in steps of 1 %.
pub const LIGHT_STEP: f64 = 0.01;
/// The share of a new frame in the smoothed light ratio: light drifts over many frames, while
/// a frame's own estimate moves with what is in view.
pub const LIGHT_SMOOTHING: f64 = 0.2;
/// The same share when the frames are brought back to the memory's light upstream: each
/// frame's measure is then made near its true light, where it is exact to about 1 %.
pub const FOLLOW_SMOOTHING: f64 = 0.5;
/// The light is probed this many steps (`LIGHT_STEP`) either side of the frame's.
pub const PROBE_STEPS: i32 = 2;

/// The light ratio of the frames to the memory, smoothed over frames, and the step the
/// memory is relit to: the step moves only when the smoothed ratio is three quarters of a
/// step away, so a ratio between two steps does not flip between them (and their caches)
/// frame by frame.
#[derive(Clone, Copy, Debug, Default)]
pub struct LightTracker {
    smoothed: Option<f64>,
    step: i32,
}

impl LightTracker {
    /// Takes a frame's light as measured through the gain it was binned with; returns the
    /// smoothed light, unquantised (colorhist bins with any gain as cheaply as another).
    pub fn follow(&mut self, light: f64) -> f64 {
        let smoothed = match self.smoothed {
            Some(s) => s + FOLLOW_SMOOTHING * (light - s),
            None => light,
        };
        self.smoothed = Some(smoothed);
        smoothed
    }

    /// Takes a frame's ratio; returns the light to relight the memory to.
    pub fn update(&mut self, ratio: f64) -> f64 {
        let smoothed = match self.smoothed {
            Some(s) => s + LIGHT_SMOOTHING * (ratio - s),
            None => ratio,
        };
        self.smoothed = Some(smoothed);
        let at = |step: i32| 1.0 + f64::from(step) * LIGHT_STEP;
        if (smoothed - at(self.step)).abs() > 0.75 * LIGHT_STEP {
            self.step = ((smoothed - 1.0) / LIGHT_STEP).round() as i32;
        }
        at(self.step)
    }
}

/// The distribution over bins³ colour bins that `e` becomes when every channel value is
/// multiplied by `light`, assuming the values spread evenly within each bin; what passes the
/// top is kept in the top bin.
pub fn relight(e: &[f64], bins: usize, light: f64, out: &mut Vec<f64>) {
    out.clear();
    out.extend_from_slice(e);
    if light == 1.0 {
        return;
    }
    // Per source bin, the shares of its scaled interval [i·light, (i+1)·light) in each bin.
    let transfer: Vec<Vec<(usize, f64)>> = (0..bins)
        .map(|i| {
            let (lo, hi) = (i as f64 * light, (i + 1) as f64 * light);
            let mut shares = Vec::new();
            let mut j = lo.floor() as usize;
            while (j as f64) < hi && j < bins {
                let overlap = hi.min((j + 1) as f64) - lo.max(j as f64);
                if overlap > 0.0 {
                    shares.push((j, overlap / (hi - lo)));
                }
                j += 1;
            }
            if hi > bins as f64 {
                let past = (hi - lo.max(bins as f64)) / (hi - lo);
                match shares.last_mut() {
                    Some((j, f)) if *j == bins - 1 => *f += past,
                    _ => shares.push((bins - 1, past)),
                }
            }
            shares
        })
        .collect();
    let mut from = out.clone();
    for stride in [bins * bins, bins, 1] {
        out.iter_mut().for_each(|o| *o = 0.0);
        for (i, &m) in from.iter().enumerate() {
            if m == 0.0 {
                continue;
            }
            let c = (i / stride) % bins;
            let base = i - c * stride;
            for &(j, f) in &transfer[c] {
                out[base + j * stride] += f * m;
            }
        }
        std::mem::swap(&mut from, out);
    }
    std::mem::swap(&mut from, out);
}

/// Each strip of the frame against strips k − shift … k + shift of every candidate unit, in
/// `cache` (as learnt): the best match of each.
fn match_strips(
    frame: &[FrameStrip],
    n: usize,
    columns: usize,
    candidates: &[usize],
    cache: &StripCache,
    shift: usize,
) -> Vec<StripMatch> {
    let alpha = strip_smoothing(columns as u32);
    let mut strips = Vec::with_capacity(columns);
    for (k, frame_strip) in frame.iter().enumerate() {
        let mut best = StripMatch {
            score: f64::INFINITY,
            unit: candidates[0],
            strip: k,
            light: 1.0,
        };
        let lo = k.saturating_sub(shift);
        let hi = (k + shift).min(columns - 1);
        for &u in candidates {
            let (logq, sums) = cache.units[u].as_ref().expect("filled above");
            for j in lo..=hi {
                let kl = frame_strip.kl(&logq[j * n..(j + 1) * n], sums[j], alpha);
                if kl < best.score {
                    best = StripMatch {
                        score: kl,
                        unit: u,
                        strip: j,
                        light: 1.0,
                    };
                }
            }
        }
        best.score = best.score.max(0.0);
        strips.push(best);
    }
    strips
}

impl Memory {
    /// The `k` units nearest to pose features `q` in the pose sub-space, nearest first.
    pub fn nearest_in_pose(&mut self, q: &[f32; POSE_DIMS], k: usize) -> Vec<(usize, f32)> {
        if self.index.is_none() {
            self.index = Some(PoseIndex::build(&self.gng, self.layout.pose_range()));
            self.stale_steps = 0;
        }
        self.index.as_ref().expect("built above").nearest(q, k)
    }

    /// Records a calibration score for `unit`.
    pub fn record(&mut self, unit: usize, score: f64) {
        if let Some(s) = self.stats.get_mut(unit) {
            s.add(score);
        }
    }

    /// Forgets the calibration (before a new one).
    pub fn clear_stats(&mut self) {
        self.stats
            .iter_mut()
            .for_each(|s| *s = UnitStats::default());
    }

    /// The statistics of all units pooled.
    pub fn pooled_stats(&self) -> UnitStats {
        let mut all = UnitStats::default();
        for s in &self.stats {
            all.merge(s);
        }
        all
    }

    /// The automatic threshold for `unit`: mean + sensitivity·σ of its calibration scores, or
    /// of all units' when it has fewer than `MIN_UNIT_SAMPLES`. `None` when uncalibrated.
    pub fn auto_threshold(&self, unit: usize, sensitivity: f64) -> Option<f64> {
        let own = self.stats.get(unit).copied().unwrap_or_default();
        let s = if own.count >= MIN_UNIT_SAMPLES {
            own
        } else {
            self.pooled_stats()
        };
        (s.count >= 2).then(|| s.mean + sensitivity * s.std_dev())
    }
}

/// A k-d tree over the units' pose features, so that a query by pose costs O(log n) rather
/// than a scan of every unit.
#[derive(Clone, Debug)]
pub struct PoseIndex {
    points: Vec<[f32; POSE_DIMS]>,
    // Unit of each point; the tree is implicit: the median of each range splits it.
    units: Vec<usize>,
    split_dims: Vec<u8>,
}

impl PoseIndex {
    pub fn build(gng: &Gng, range: std::ops::Range<usize>) -> Self {
        let mut items: Vec<([f32; POSE_DIMS], usize)> = (0..gng.len())
            .map(|u| {
                let w = &gng.weight(u)[range.clone()];
                (std::array::from_fn(|k| w[k]), u)
            })
            .collect();
        let mut split_dims = vec![0u8; items.len()];
        Self::partition(&mut items, &mut split_dims);
        PoseIndex {
            points: items.iter().map(|(p, _)| *p).collect(),
            units: items.iter().map(|(_, u)| *u).collect(),
            split_dims,
        }
    }

    fn partition(items: &mut [([f32; POSE_DIMS], usize)], dims: &mut [u8]) {
        if items.len() <= 1 {
            return;
        }
        // Split on the dimension of largest spread.
        let dim = (0..POSE_DIMS)
            .max_by(|&a, &b| {
                let spread = |d: usize| {
                    let (lo, hi) = items
                        .iter()
                        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), (p, _)| {
                            (lo.min(p[d]), hi.max(p[d]))
                        });
                    hi - lo
                };
                spread(a).total_cmp(&spread(b))
            })
            .unwrap_or(0);
        let mid = items.len() / 2;
        items.select_nth_unstable_by(mid, |a, b| a.0[dim].total_cmp(&b.0[dim]));
        dims[mid] = dim as u8;
        let (left, right) = items.split_at_mut(mid);
        let (dl, dr) = dims.split_at_mut(mid);
        Self::partition(left, dl);
        Self::partition(&mut right[1..], &mut dr[1..]);
    }

    /// The `k` nearest units to `q` with squared distances, nearest first.
    pub fn nearest(&self, q: &[f32; POSE_DIMS], k: usize) -> Vec<(usize, f32)> {
        let mut best: Vec<(f32, usize)> = Vec::with_capacity(k + 1);
        self.search(0, self.points.len(), q, k, &mut best);
        best.into_iter().map(|(d, i)| (self.units[i], d)).collect()
    }

    fn search(
        &self,
        lo: usize,
        hi: usize,
        q: &[f32; POSE_DIMS],
        k: usize,
        best: &mut Vec<(f32, usize)>,
    ) {
        if lo >= hi {
            return;
        }
        let mid = lo + (hi - lo) / 2;
        let p = &self.points[mid];
        let d: f32 = p.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum();
        if best.len() < k || d < best[best.len() - 1].0 {
            let at = best.partition_point(|&(bd, _)| bd <= d);
            best.insert(at, (d, mid));
            best.truncate(k);
        }
        let dim = self.split_dims[mid] as usize;
        let diff = q[dim] - p[dim];
        let (near, far) = if diff < 0.0 {
            ((lo, mid), (mid + 1, hi))
        } else {
            ((mid + 1, hi), (lo, mid))
        };
        self.search(near.0, near.1, q, k, best);
        if best.len() < k || diff * diff < best[best.len() - 1].0 {
            self.search(far.0, far.1, q, k, best);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::gng::SplitMix;

    fn layout() -> FeatureLayout {
        FeatureLayout {
            hist_dims: 8,
            pose_weight: 1.0,
            orientation_weight: 1.0,
        }
    }

    #[test]
    fn features_round_trip_to_the_distribution() {
        let counts = [0u32, 10, 30, 60, 0, 0, 0, 900];
        let mut f = [0.0f32; 8];
        histogram_features(&counts, 1000, &mut f);
        assert_eq!(f[0], 0.0);
        assert!(f[7] > f[3] && f[3] > f[1]);
        let mut p = [0.0f64; 8];
        feature_distribution(&f, &mut p);
        for (c, p) in counts.iter().zip(p) {
            assert!((f64::from(*c) / 1000.0 - p).abs() < 1e-4, "{c} {p}");
        }
    }

    #[test]
    fn headings_359_and_1_degrees_are_close() {
        let yaw = |deg: f64| {
            let a = deg.to_radians() / 2.0;
            Pose {
                position: [0.0; 3],
                orientation: [0.0, 0.0, a.sin(), a.cos()],
            }
        };
        let f = |deg| {
            let mut out = [0.0f32; POSE_DIMS];
            pose_features(&yaw(deg), &layout(), &mut out);
            out
        };
        let d = |a: [f32; 9], b: [f32; 9]| crate::core::gng::squared_distance(&a, &b).sqrt();
        assert!(d(f(359.0), f(1.0)) < 0.05);
        assert!(d(f(90.0), f(270.0)) > 1.9);
    }

    #[test]
    fn kl_is_zero_for_the_expected_histogram_and_grows_with_change() {
        let counts = [100u32, 200, 300, 400];
        let expected = [0.1, 0.2, 0.3, 0.4];
        assert!(kl_divergence(&counts, 1000, &expected) < 1e-12);
        let changed = [100u32, 200, 100, 600];
        let more = [0u32, 0, 0, 1000];
        let a = kl_divergence(&changed, 1000, &expected);
        let b = kl_divergence(&more, 1000, &expected);
        assert!(a > 0.05 && b > a, "{a} {b}");
        // An empty expected bin stays finite.
        assert!(kl_divergence(&[1000, 0, 0, 0], 1000, &[0.0, 0.5, 0.5, 0.0]).is_finite());
    }

    #[test]
    fn welford_merges_like_one_pass() {
        let xs = [1.0, 2.0, 4.0, 8.0, 16.0, 3.0];
        let mut all = UnitStats::default();
        xs.iter().for_each(|&x| all.add(x));
        let (mut a, mut b) = (UnitStats::default(), UnitStats::default());
        xs[..2].iter().for_each(|&x| a.add(x));
        xs[2..].iter().for_each(|&x| b.add(x));
        a.merge(&b);
        assert!((a.mean - all.mean).abs() < 1e-12 && (a.m2 - all.m2).abs() < 1e-9);
        let mean = xs.iter().sum::<f64>() / 6.0;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / 5.0;
        assert!((all.std_dev() - var.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn the_pose_index_finds_what_a_scan_finds() {
        let params = GngParams {
            max_units: 300,
            lambda: 20,
            ..GngParams::default()
        };
        let mut g = Gng::new(POSE_DIMS + 2, params, 3);
        let mut rng = SplitMix(8);
        for _ in 0..8000 {
            let x: Vec<f32> = (0..POSE_DIMS + 2)
                .map(|_| 5.0 * rng.signed_unit())
                .collect();
            g.learn(&x, 0..POSE_DIMS + 2);
        }
        let index = PoseIndex::build(&g, 2..POSE_DIMS + 2);
        for _ in 0..200 {
            let q: [f32; POSE_DIMS] = std::array::from_fn(|_| 6.0 * rng.signed_unit());
            let mut scan: Vec<(f32, usize)> = (0..g.len())
                .map(|u| (crate::core::gng::squared_distance(&g.weight(u)[2..], &q), u))
                .collect();
            scan.sort_by(|a, b| a.0.total_cmp(&b.0));
            let got = index.nearest(&q, 3);
            assert_eq!(got.len(), 3);
            for (k, &(u, d)) in got.iter().enumerate() {
                assert!(
                    (d - scan[k].0).abs() < 1e-4,
                    "rank {k}: {u} {d} vs {:?}",
                    scan[k]
                );
            }
            assert_eq!(got[0].0, scan[0].1);
        }
    }

    #[test]
    fn a_masked_query_returns_the_unit_nearest_in_pose() {
        // Two places with the same colours: only the pose tells them apart.
        let hist = HistogramParams {
            bins: 2,
            ..HistogramParams::default()
        };
        let mut m = Memory::new(
            hist,
            layout(),
            GngParams {
                lambda: 10,
                ..GngParams::default()
            },
            1,
        );
        let place = |x: f64| Pose {
            position: [x, 0.0, 0.0],
            orientation: [0.0, 0.0, 0.0, 1.0],
        };
        let red = [100u32, 0, 0, 0, 0, 0, 0, 0];
        let blue = [0u32, 0, 0, 0, 0, 0, 0, 100];
        for i in 0..3000 {
            if i % 2 == 0 {
                m.learn(&red, 100, Some(&place(0.0)));
            } else {
                m.learn(&blue, 100, Some(&place(10.0)));
            }
        }
        let at_red = m.assess(&red, 100, Some(&place(0.2))).unwrap();
        let at_blue = m.assess(&red, 100, Some(&place(9.8))).unwrap();
        assert!(at_red.expected[0] > 0.9, "{:?}", at_red.expected);
        assert!(at_blue.expected[7] > 0.9, "{:?}", at_blue.expected);
        assert!(
            at_blue.score > 10.0 * at_red.score.max(1e-3),
            "{} {}",
            at_blue.score,
            at_red.score
        );
        let w = m.gng().weight(at_blue.unit);
        assert!(
            (w[8] - 10.0).abs() < 1.0,
            "unit {} at x = {}",
            at_blue.unit,
            w[8]
        );
    }

    #[test]
    fn strips_match_a_shifted_view_and_point_at_the_new_strip() {
        // Four strips of one colour each, learnt at one place; bins=2, so colours are the 8
        // corners of the cube.
        let hist = HistogramParams {
            bins: 2,
            columns: 4,
            ..HistogramParams::default()
        };
        let layout = FeatureLayout {
            hist_dims: 32,
            ..layout()
        };
        let mut m = Memory::new(
            hist,
            layout,
            GngParams {
                lambda: 10,
                ..GngParams::default()
            },
            1,
        );
        let frame = |colours: [usize; 4]| {
            let mut c = vec![0u32; 32];
            for (k, &colour) in colours.iter().enumerate() {
                c[k * 8 + colour] = 100;
            }
            c
        };
        let here = Pose {
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
        };
        for _ in 0..500 {
            m.learn(&frame([0, 1, 2, 3]), 400, Some(&here));
        }
        let strips = Scoring::Strips {
            neighbors: 4,
            shift: 1,
            light_tolerance: 0.0,
        };
        // The camera turned by one strip: each strip finds its match one to the right.
        let turned = frame([1, 2, 3, 3]);
        let a = m.assess_with(&turned, 400, Some(&here), strips).unwrap();
        let paper = m.assess(&turned, 400, Some(&here)).unwrap();
        assert!(a.score < 0.05, "strips {}", a.score);
        assert!(paper.score > 0.3, "paper {}", paper.score);
        assert_eq!(a.strips[0].strip, 1);
        assert_eq!(a.strips[2].strip, 3);
        // Expected counts per strip are the matched strips', with the strip's pixels.
        assert!(
            (a.expected[1] * 400.0 - 100.0).abs() < 5.0,
            "{:?}",
            &a.expected[..8]
        );
        // Without the shift, the turn is a change.
        let rigid = Scoring::Strips {
            neighbors: 4,
            shift: 0,
            light_tolerance: 0.0,
        };
        assert!(
            m.assess_with(&turned, 400, Some(&here), rigid)
                .unwrap()
                .score
                > 1.0
        );
        // A new colour in strip 2 is the frame's worst strip.
        let changed = m
            .assess_with(&frame([0, 1, 7, 3]), 400, Some(&here), strips)
            .unwrap();
        assert_eq!(changed.worst_strip(), Some(2));
        assert!(changed.score > 1.0, "{}", changed.score);
        assert!(changed.strips[0].score < 0.05 && changed.strips[3].score < 0.05);
        // And without a pose, the histogram finds the units.
        let no_pose = m.assess_with(&turned, 400, None, strips).unwrap();
        assert!(no_pose.score < 0.05, "{}", no_pose.score);
    }

    #[test]
    fn relighting_moves_mass_up_or_down_a_bin_and_keeps_it() {
        let bins = 4;
        let mut e = vec![0.0; bins * bins * bins];
        // All in bin (1, 2, 3): the top bin in blue.
        e[(bins + 2) * bins + 3] = 1.0;
        let mut out = Vec::new();
        relight(&e, bins, 1.0, &mut out);
        assert_eq!(out, e);
        // 10 % more light: [1, 2) becomes [1.1, 2.2) → 9/11 stay in 1, 2/11 go to 2; [2, 3) →
        // [2.2, 3.3): 8/11 in 2, 3/11 in 3; blue stays in the top bin.
        relight(&e, bins, 1.1, &mut out);
        let at = |r: usize, g: usize, b: usize| out[(r * bins + g) * bins + b];
        assert!((at(1, 2, 3) - 9.0 / 11.0 * 8.0 / 11.0).abs() < 1e-12);
        assert!((at(2, 3, 3) - 2.0 / 11.0 * 3.0 / 11.0).abs() < 1e-12);
        assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        // Less light moves it down, and nothing below bin 0 is lost.
        relight(&e, bins, 0.8, &mut out);
        assert!(out[(bins + 1) * bins + 2] > 0.0);
        assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_light_step_moves_only_past_three_quarters_of_a_step() {
        let mut t = LightTracker::default();
        // The first frame sets the level at once.
        assert_eq!(t.update(1.021), 1.02);
        // A ratio half-way between two steps does not flip the step.
        for _ in 0..50 {
            assert_eq!(t.update(1.025), 1.02);
        }
        // A drift to 1.04 gets there, smoothed over a few frames, a step at a time.
        let lights: Vec<f64> = (0..30).map(|_| t.update(1.04)).collect();
        assert!(lights.windows(2).all(|w| w[1] >= w[0]), "{lights:?}");
        assert!(lights[0] < 1.04 - 1e-9, "{lights:?}");
        assert!((lights[29] - 1.04).abs() < 1e-12, "{lights:?}");
    }

    /// A memory of strips of bins=4 (64 bins each) that has learnt `frame` at one pose, and
    /// that pose.
    fn memory_of(frame: &[u32], columns: u32) -> (Memory, Pose) {
        let hist = HistogramParams {
            bins: 4,
            columns,
            ..HistogramParams::default()
        };
        let layout = FeatureLayout {
            hist_dims: frame.len(),
            pose_weight: 1.0,
            orientation_weight: 1.0,
        };
        let mut m = Memory::new(hist, layout, GngParams::default(), 1);
        let here = Pose {
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
        };
        let pixels: u32 = frame.iter().sum();
        for _ in 0..300 {
            m.learn(frame, u64::from(pixels), Some(&here));
        }
        (m, here)
    }

    /// `frame`'s strips of bins=4 under `light`, as `relight` models it.
    fn relit_frame(frame: &[u32], light: f64) -> Vec<u32> {
        let mut out = Vec::new();
        for strip in frame.chunks_exact(64) {
            let e: Vec<f64> = strip.iter().map(|&c| f64::from(c)).collect();
            let mut relit = Vec::new();
            relight(&e, 4, light, &mut relit);
            out.extend(relit.iter().map(|&c| c.round() as u32));
        }
        out
    }

    #[test]
    fn strips_relit_to_the_frames_light_match_it() {
        let n = 64;
        // A view of two colours near the top of their bins.
        let mut frame = vec![0u32; 2 * n];
        frame[(4 + 1) * 4 + 1] = 200;
        frame[n + (2 * 4 + 2) * 4 + 2] = 200;
        let (mut m, here) = memory_of(&frame, 2);
        // 8 % more light, as `relight` models it: part of each colour crossed into the bins
        // above.
        let brighter = relit_frame(&frame, 1.08);
        let scoring = |light_tolerance| Scoring::Strips {
            neighbors: 4,
            shift: 0,
            light_tolerance,
        };
        let rigid = m
            .assess_with(&brighter, 400, Some(&here), scoring(0.0))
            .unwrap();
        let relit = m
            .assess_with(&brighter, 400, Some(&here), scoring(0.15))
            .unwrap();
        assert_eq!(rigid.light, 1.0);
        assert!(relit.light > 1.0, "light {}", relit.light);
        assert!(
            relit.score < 0.5 * rigid.score,
            "relit {} rigid {}",
            relit.score,
            rigid.score
        );
        assert!(relit.strips.iter().all(|s| s.light == relit.light));
    }

    #[test]
    fn the_probed_light_is_the_frames_over_the_gain_it_was_binned_with() {
        // Views whose colours spread over many bins, as a room's do.
        let frame: Vec<u32> = (0..4 * 64).map(|i| ((i * 37 + 11) % 23) * 10).collect();
        let (mut m, here) = memory_of(&frame, 4);
        let lit = |light: f64| relit_frame(&frame, light);
        let scoring = Scoring::Strips {
            neighbors: 4,
            shift: 1,
            light_tolerance: 0.15,
        };
        // As in a pipeline: each frame is binned with the gain that undoes the light measured
        // so far (here: its histogram as `relight` models the scene's light times the gain).
        for light in [1.0, 1.03, 0.97, 1.1, 0.9] {
            m.reset_light();
            let mut measured = Vec::new();
            let mut gain = 1.0;
            for _ in 0..12 {
                m.set_frame_gain(Some(gain));
                let counts = lit(light * gain);
                let total: u32 = counts.iter().sum();
                let a = m
                    .assess_with(&counts, u64::from(total), Some(&here), scoring)
                    .unwrap();
                // At most 2 % a frame from the gain the frame was binned with.
                assert!((a.light * gain - 1.0).abs() <= 0.0201, "{}", a.light * gain);
                measured.push(a.light);
                gain = 1.0 / a.light;
            }
            let last = measured[measured.len() - 1];
            assert!(
                (last - light).abs() < 0.01,
                "light {light} measured as {measured:?}"
            );
        }
        // Without the gain the light follows through the relit memory instead, and with no
        // tolerance not at all.
        m.reset_light();
        m.set_frame_gain(None);
        let counts = lit(1.0);
        let total: u32 = counts.iter().sum();
        let a = m
            .assess_with(
                &counts,
                u64::from(total),
                Some(&here),
                Scoring::Strips {
                    neighbors: 4,
                    shift: 1,
                    light_tolerance: 0.0,
                },
            )
            .unwrap();
        assert_eq!(a.light, 1.0);
    }

    #[test]
    fn the_alarm_rule_counts_the_last_window() {
        let mut rule = AlarmRule::default();
        let decisions = [true, true, false, true, false, false, true];
        let alarms: Vec<bool> = decisions.iter().map(|&c| rule.push(c, 4, 3)).collect();
        assert_eq!(alarms, [false, false, false, true, false, false, false]);
        // min-frames above the window is capped at the window.
        let mut rule = AlarmRule::default();
        assert!(!rule.push(true, 2, 9));
        assert!(rule.push(true, 2, 9));
        rule.reset();
        assert!(!rule.push(true, 2, 9), "reset forgets the frames seen");
        // A smaller window takes effect at once.
        let mut rule = AlarmRule::default();
        for _ in 0..5 {
            rule.push(false, 5, 1);
        }
        assert!(rule.push(true, 1, 1));
    }
}
