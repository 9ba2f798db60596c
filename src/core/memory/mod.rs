// SPDX-License-Identifier: MPL-2.0
// The visuo-spatial memory of the paper (sections III-B and IV), in plain Rust: a network of
// units over (histogram, pose) features that grows where the place is new (`growth`), stored
// compact (`units`), queried by pose (`pose_index`) or by histogram, scoring a frame by the KL
// divergence from what it expects: the whole frame (the paper) or strip by strip under view
// shifts (`strips`), with the light undone (`light`), and setting the threshold of each place
// from its calibration (`calibration`). Its size is bounded by a budget in bytes: when full,
// the closest pair of units near the place being learnt is merged.

pub mod calibration;
mod error;
pub mod features;
pub mod growth;
pub mod light;
pub mod pose_index;
pub mod strips;
pub mod thumbnails;
pub mod units;

use std::ops::Range;

use crate::core::gng::{Gng, GngParams, SplitMix, StepReport, UnitState, Weights};
use crate::core::histogram::HistogramParams;
use crate::core::pose::Pose;
use calibration::{POOL_SCORES, ThresholdRule, UnitCalibration, UnitStats, pool_threshold};
pub use error::FrameError;
use features::{
    FeatureLayout, FeatureTable, NonZero, POSE_DIMS, feature_distribution, kl_divergence,
    pose_features,
};
use growth::Growth;
use light::{LightMode, LightTracker, PROBE_STEPS, light_ratio, probe_offset, step_of};
use pose_index::PoseIndex;
use strips::{
    FrameStrip, Grid, PlogpTable, Relighting, RelitCache, SideBySide, StripCache, StripMatch,
    StripScale, match_strips,
};
use thumbnails::Thumbnails;
use units::Units;

/// Units blended into the expected histogram when querying by pose (the paper's scoring).
pub const POSE_NEIGHBOURS: usize = 3;

/// A frame with a pose learns into (and is matched by growth against) the units nearest it in
/// pose, this many: a place is learnt from what was seen there.
pub const LEARN_CANDIDATES: usize = 32;

// In the modes that keep learning, the pose index is rebuilt after this many steps (units
// move slowly in between), at once when units are removed, and when this many units were
// inserted since it was built (they are searched one by one until then).
const INDEX_REFRESH_STEPS: u32 = 100;
const MAX_UNINDEXED: usize = 128;

/// When merging to stay within the budget, the closest pair is sought among this many units
/// nearest the place being learnt.
pub const MERGE_CANDIDATES: usize = 24;

/// How a frame is scored against the memory.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scoring {
    /// The paper: the whole histogram against the blend of the units nearest in pose (or the
    /// best match in histogram without a pose).
    Paper,
    /// Each vertical strip (each cell, with rows) against the strips of the `neighbors` units
    /// nearest in pose (or in histogram without a pose), shifted by up to `shift` strips and
    /// `vertical_shift` rows either way; a strip keeps its best match, and the frame scores as
    /// its worst strip. With `light_tolerance` > 0 the
    /// frame's light relative to its matches is measured within 1 ± `light_tolerance` and
    /// undone (`light`).
    Strips {
        neighbors: usize,
        shift: usize,
        vertical_shift: usize,
        light_tolerance: f64,
    },
}

/// What the memory expects at a frame, and how surprising the frame is.
#[derive(Clone, Debug, PartialEq)]
pub struct Assessment {
    /// The unit the frame is attributed to (nearest in pose, or best match in histogram).
    pub unit: usize,
    /// The expected counts, laid out as the frame's histogram and summing to its pixels (as
    /// the score meta carries them): with strips, each strip's best match, holding that
    /// strip's pixels.
    pub expected: Vec<f32>,
    /// D(actual ‖ expected), or with strips the worst strip's.
    pub score: f64,
    /// With strips: each strip's best match, in order; empty for the paper's scoring.
    pub strips: Vec<StripMatch>,
    /// The frame's light relative to the memory, as measured for the strips (1 when not
    /// measured, or within half a step of 1).
    pub light: f64,
}

impl Assessment {
    /// The strip that gave the frame's score (with strips).
    pub fn worst_strip(&self) -> Option<usize> {
        strips::worst_strip(self.strips.iter().map(|m| m.score))
    }
}

/// What learning one frame did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LearnReport {
    /// A unit was inserted for the frame.
    pub inserted: bool,
    /// Pairs of units merged to stay within the budget.
    pub merged: usize,
    /// With thumbnails on: the unit whose thumbnail this frame should become, and how far
    /// the frame moved it (`set_thumbnail`). None when the budget merged units after it.
    pub thumbnail_due: Option<(usize, f32)>,
}

/// The memory: a network over (histogram, pose) features, compact units, their calibration.
#[derive(Clone, Debug)]
pub struct Memory {
    pub histogram: HistogramParams,
    pub layout: FeatureLayout,
    gng: Gng<Units>,
    growth: Growth,
    calibration: Vec<UnitCalibration>,
    // Per unit, the threshold under `thresholds_rule`, NaN until asked for.
    thresholds: Vec<f32>,
    thresholds_rule: Option<ThresholdRule>,
    index: Option<PoseIndex>,
    // Units inserted since the index was built.
    unindexed: Vec<usize>,
    stale_steps: u32,
    scratch: Vec<f32>,
    // The bins of the last frame that hold something.
    held: NonZero,
    feature_table: FeatureTable,
    plogp: PlogpTable,
    // The distributions of a frame's strips' matches, strip after strip (reused).
    matched: Vec<f64>,
    // The frame's strips side by side, for the strip match.
    side: SideBySide,
    // The last frame learnt: its features and the dimensions it has.
    previous: Option<(Vec<f32>, Range<usize>)>,
    strip_cache: StripCache,
    relit: RelitCache,
    light: LightTracker,
    budget: Option<usize>,
    merges: u64,
    rng: SplitMix,
    thumbnails: Thumbnails,
    thumbnails_on: bool,
}

impl Memory {
    pub fn new(
        histogram: HistogramParams,
        layout: FeatureLayout,
        params: GngParams,
        growth: Growth,
        seed: u64,
    ) -> Self {
        let units = Units::new(histogram.cells(), histogram.bins_per_strip());
        Self::from_parts(
            histogram,
            layout,
            Gng::new(units, params, seed),
            growth,
            Vec::new(),
        )
    }

    /// Rebuilds a memory from its parts (a loaded model); `calibration` has one entry a unit,
    /// or none.
    pub fn from_parts(
        histogram: HistogramParams,
        layout: FeatureLayout,
        gng: Gng<Units>,
        growth: Growth,
        mut calibration: Vec<UnitCalibration>,
    ) -> Self {
        calibration.resize(gng.len(), UnitCalibration::default());
        let mut thumbnails = Thumbnails::default();
        thumbnails.resize(gng.len());
        Memory {
            histogram,
            layout,
            scratch: vec![0.0; layout.dim()],
            held: NonZero::default(),
            feature_table: FeatureTable::default(),
            plogp: PlogpTable::default(),
            matched: Vec::new(),
            side: SideBySide::default(),
            thresholds: vec![f32::NAN; gng.len()],
            gng,
            growth,
            calibration,
            thresholds_rule: None,
            index: None,
            unindexed: Vec::new(),
            stale_steps: 0,
            previous: None,
            strip_cache: StripCache::default(),
            relit: RelitCache::default(),
            light: LightTracker::default(),
            budget: None,
            merges: 0,
            rng: SplitMix(0x006e_6f76_656c_7479),
            thumbnails,
            thumbnails_on: false,
        }
    }

    pub fn gng(&self) -> &Gng<Units> {
        &self.gng
    }

    pub fn units(&self) -> usize {
        self.gng.len()
    }

    pub fn growth(&self) -> Growth {
        self.growth
    }

    pub fn set_growth(&mut self, growth: Growth) {
        self.growth = growth;
    }

    pub fn set_gng_params(&mut self, params: GngParams) {
        self.gng.set_params(params);
    }

    /// The most the memory may take, in bytes (`heap_bytes`); `None` for no bound.
    pub fn set_budget(&mut self, bytes: Option<usize>) {
        self.budget = bytes;
    }

    /// Pairs of units merged so far to stay within the budget.
    pub fn merges(&self) -> u64 {
        self.merges
    }

    /// The bytes the memory's model takes on the heap: the units, the network's state, the
    /// calibration and the pose index; not the caches (`cache_bytes`, a few MiB at most).
    pub fn heap_bytes(&self) -> usize {
        let calibration: usize = self
            .calibration
            .iter()
            .map(|c| std::mem::size_of::<UnitCalibration>() + c.scores.capacity() * 4 + 16)
            .sum();
        self.gng.weights().heap_bytes()
            + self.gng.state_heap_bytes()
            + calibration
            + self.thresholds.len() * 4
            + self.index.as_ref().map_or(0, PoseIndex::heap_bytes)
    }

    /// Bytes of the caches: the scoring's, and the dense copies of the units being learnt.
    pub fn cache_bytes(&self) -> usize {
        self.strip_cache.heap_bytes() + self.gng.weights().learning_bytes()
    }

    pub fn calibration(&self) -> &[UnitCalibration] {
        &self.calibration
    }

    /// The feature vector of a frame into the scratch buffer; returns the dimensions it fills.
    fn features(&mut self, counts: &[u32], pixels: u64, pose: Option<&Pose>) -> Range<usize> {
        self.held.fill(counts);
        let layout = self.layout;
        self.feature_table
            .features(&self.held, pixels, &mut self.scratch[layout.hist_range()]);
        match pose {
            Some(pose) => {
                pose_features(pose, &layout, &mut self.scratch[layout.pose_range()]);
                0..layout.dim()
            }
            None => layout.hist_range(),
        }
    }

    /// Learns from one frame. Frames without a pose train the histogram part only. A frame
    /// that cannot be learnt leaves the memory as it was.
    pub fn learn(
        &mut self,
        counts: &[u32],
        pixels: u64,
        pose: Option<&Pose>,
    ) -> Result<LearnReport, FrameError> {
        let mask = self.features(counts, pixels, pose);
        if !self.scratch[mask.clone()].iter().all(|v| v.is_finite()) {
            return Err(FrameError::FeaturesNotFinite);
        }
        let x = std::mem::take(&mut self.scratch);
        let candidates = match pose {
            Some(_) if !self.gng.is_empty() => {
                let q: [f32; POSE_DIMS] = std::array::from_fn(|k| x[self.layout.hist_dims + k]);
                Some(
                    self.nearest_in_pose(&q, LEARN_CANDIDATES)
                        .into_iter()
                        .map(|(u, _)| u)
                        .collect::<Vec<_>>(),
                )
            }
            _ => None,
        };
        let before = self.gng.len();
        let step = match self.growth {
            Growth::Gng => self.gng.learn_gng(&x, mask.clone(), None),
            growth @ Growth::Gwr { .. } => {
                let norm2: f32 = x[self.layout.hist_range()].iter().map(|v| v * v).sum();
                let t = growth.insertion_distance(norm2).unwrap_or(f32::INFINITY);
                self.gng
                    .learn_gwr(&x, mask.clone(), candidates.as_deref(), t)
            }
        };
        let step = match step {
            Ok(step) => step,
            Err(e) => {
                self.scratch = x;
                return Err(e.into());
            }
        };
        self.follow(&step, before);
        let mut report = LearnReport {
            inserted: step.inserted || before < 2,
            merged: 0,
            thumbnail_due: (self.thumbnails_on
                && step.input_unit < self.gng.len()
                && self
                    .thumbnails
                    .wanted(step.input_unit, step.input_unit_moved))
            .then_some((step.input_unit, step.input_unit_moved)),
        };
        match &mut self.previous {
            Some((prev, prev_mask)) => {
                prev.copy_from_slice(&x);
                *prev_mask = mask;
            }
            None => self.previous = Some((x.clone(), mask)),
        }
        self.scratch = x;
        report.merged = self.keep_within_budget();
        if report.merged > 0 {
            report.thumbnail_due = None;
        }
        Ok(report)
    }

    /// Per-unit data follows a learning step (taken from `before` units): caches of the units
    /// that moved are dropped, units appended get an empty calibration, removals are followed.
    fn follow(&mut self, step: &StepReport, before: usize) {
        for &u in &step.moved {
            self.strip_cache.invalidate(u);
        }
        self.relit.invalidate(&step.moved);
        let appended = self.gng.len() + step.removed.len() - before;
        for _ in 0..appended {
            self.calibration.push(UnitCalibration::default());
            self.thresholds.push(f32::NAN);
            self.thumbnails.push_empty();
        }
        if step.removed.is_empty() {
            self.unindexed.extend(before..before + appended);
        }
        for &removed in &step.removed {
            let units_before = self.calibration.len();
            self.calibration.swap_remove(removed);
            self.thresholds.swap_remove(removed);
            self.thumbnails.swap_remove(removed);
            self.strip_cache.swap_remove(removed, units_before);
        }
        if !step.removed.is_empty() {
            self.relit.clear();
            self.index = None;
            self.unindexed.clear();
        }
        if appended > 0 || !step.removed.is_empty() {
            // Neighbourhoods changed: thresholds are pooled afresh.
            self.thresholds.fill(f32::NAN);
        }
        self.stale_steps += 1;
        if self.stale_steps >= INDEX_REFRESH_STEPS || self.unindexed.len() > MAX_UNINDEXED {
            self.index = None;
            self.unindexed.clear();
        }
    }

    /// While over the budget, merges the closest pair (in pose and histogram) of the units
    /// nearest the last frame learnt; returns how many pairs it merged.
    fn keep_within_budget(&mut self) -> usize {
        let Some(budget) = self.budget else {
            return 0;
        };
        let mut merged = 0;
        while self.heap_bytes() > budget && self.gng.len() > 2 {
            let Some((a, b)) = self.closest_pair() else {
                break;
            };
            let before = self.gng.len();
            self.thumbnails.merge(a, b);
            let step = self.gng.merge(a, b);
            let cb = std::mem::take(&mut self.calibration[b]);
            self.calibration[a].absorb(cb);
            self.follow(&step, before);
            self.merges += 1;
            merged += 1;
        }
        merged
    }

    /// The closest pair, by their distance over every dimension, of the `MERGE_CANDIDATES`
    /// units nearest in pose to the last frame learnt (or nearest in histogram without a pose).
    fn closest_pair(&mut self) -> Option<(usize, usize)> {
        let (x, mask) = self.previous.clone()?;
        let near: Vec<usize> = if mask.end > self.layout.hist_dims {
            let q: [f32; POSE_DIMS] = std::array::from_fn(|k| x[self.layout.hist_dims + k]);
            self.nearest_in_pose(&q, MERGE_CANDIDATES)
                .into_iter()
                .map(|(u, _)| u)
                .collect()
        } else {
            self.scratch.copy_from_slice(&x);
            let hist = self.layout.hist_range();
            let norm2 = self.scratch[hist.clone()].iter().map(|v| v * v).sum();
            self.gng
                .weights()
                .nearest_in_histogram(&self.scratch[hist], norm2, MERGE_CANDIDATES)
        };
        let units = self.gng.weights();
        let dim = units.dim();
        let dense: Vec<Vec<f32>> = near
            .iter()
            .map(|&u| {
                let mut w = vec![0.0; dim];
                units.get(u, &mut w);
                w
            })
            .collect();
        let mut best: Option<(f32, usize, usize)> = None;
        for i in 0..near.len() {
            for j in i + 1..near.len() {
                let d = crate::core::gng::squared_distance(&dense[i], &dense[j]);
                if best.is_none_or(|b| d < b.0) {
                    best = Some((d, near[i], near[j]));
                }
            }
        }
        best.map(|(_, a, b)| (a.min(b), a.max(b)))
    }

    /// Assesses a frame with `scoring`; `light` says how its light is undone (strips only).
    /// `None` while the memory is empty.
    pub fn assess(
        &mut self,
        counts: &[u32],
        pixels: u64,
        pose: Option<&Pose>,
        scoring: Scoring,
        light: LightMode,
    ) -> Result<Option<Assessment>, FrameError> {
        if self.gng.is_empty() {
            return Ok(None);
        }
        // Only a pose's features can be other than finite: a histogram's are ln(1 + c·s), with
        // c·s at most 2³² · 1000. So only they are checked here; scoring by strips with a pose
        // never needs the histogram's, which cost more than the check (12 strips' bins).
        if let Some(pose) = pose {
            let mut q = [0.0f32; POSE_DIMS];
            pose_features(pose, &self.layout, &mut q);
            if !q.iter().all(|v| v.is_finite()) {
                return Err(FrameError::FeaturesNotFinite);
            }
        }
        let assessment = match scoring {
            Scoring::Paper => self.assess_paper(counts, pixels, pose),
            Scoring::Strips {
                neighbors,
                shift,
                vertical_shift,
                light_tolerance,
            } => {
                let light = if light_tolerance > 0.0 {
                    light
                } else {
                    LightMode::Off
                };
                self.assess_strips(
                    counts,
                    pixels,
                    pose,
                    neighbors.max(1),
                    Grid {
                        columns: self.histogram.columns as usize,
                        rows: self.histogram.rows as usize,
                        shift,
                        vertical_shift,
                    },
                    light_tolerance,
                    light,
                )
            }
        }?;
        if !assessment.score.is_finite() {
            return Err(FrameError::ScoreNotFinite);
        }
        Ok(Some(assessment))
    }

    /// The paper: the expected histogram for where the frame was taken (the units nearest in
    /// pose, or the best histogram match without a pose) and the KL score.
    fn assess_paper(
        &mut self,
        counts: &[u32],
        pixels: u64,
        pose: Option<&Pose>,
    ) -> Result<Assessment, FrameError> {
        let hist = self.layout.hist_range();
        let mut expected = vec![0.0f64; hist.len()];
        let mut dense = vec![0.0f32; hist.len()];
        let unit;
        match pose {
            Some(pose) => {
                let mut q = [0.0f32; POSE_DIMS];
                pose_features(pose, &self.layout, &mut q);
                let nearest = self.nearest_in_pose(&q, POSE_NEIGHBOURS);
                if nearest.first().is_none_or(|&(_, d2)| !d2.is_finite()) {
                    return Err(FrameError::NoFiniteDistance);
                }
                unit = nearest[0].0;
                // Inverse-distance blend of the nearest units' distributions.
                let mut part = vec![0.0f64; hist.len()];
                let mut total = 0.0;
                for &(u, d2) in &nearest {
                    let w = 1.0 / (f64::from(d2).sqrt() + 1e-6);
                    self.gng.weights().decode_hist(u, &mut dense);
                    feature_distribution(&dense, &mut part);
                    for (e, p) in expected.iter_mut().zip(&part) {
                        *e += w * p;
                    }
                    total += w;
                }
                expected.iter_mut().for_each(|e| *e /= total);
            }
            None => {
                let mask = self.features(counts, pixels, None);
                let [(best, _), _] = self
                    .gng
                    .weights()
                    .nearest_two(&self.scratch, mask, None)
                    .ok_or(FrameError::NoFiniteDistance)?;
                unit = best;
                self.gng.weights().decode_hist(unit, &mut dense);
                feature_distribution(&dense, &mut expected);
            }
        }
        let score = kl_divergence(counts, pixels, &expected);
        let scale = pixels as f64;
        Ok(Assessment {
            unit,
            expected: expected.iter().map(|&p| (p * scale) as f32).collect(),
            score,
            light: 1.0,
            strips: Vec::new(),
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn assess_strips(
        &mut self,
        counts: &[u32],
        pixels: u64,
        pose: Option<&Pose>,
        neighbors: usize,
        grid: Grid,
        tolerance: f64,
        light_mode: LightMode,
    ) -> Result<Assessment, FrameError> {
        let n = self.histogram.bins_per_strip();
        let cells = grid.cells();
        self.held.fill(counts);
        let candidates: Vec<usize> = match pose {
            Some(pose) => {
                let mut q = [0.0f32; POSE_DIMS];
                pose_features(pose, &self.layout, &mut q);
                let nearest = self.nearest_in_pose(&q, neighbors);
                if nearest.first().is_none_or(|&(_, d2)| !d2.is_finite()) {
                    return Err(FrameError::NoFiniteDistance);
                }
                nearest.into_iter().map(|(u, _)| u).collect()
            }
            None => {
                let hist_dims = self.layout.hist_dims;
                let (x, xn) = self
                    .feature_table
                    .frame_features(&self.held, pixels, hist_dims);
                self.gng.weights().nearest_in_histogram(x, xn, neighbors)
            }
        };
        if candidates.is_empty() {
            return Err(FrameError::NoFiniteDistance);
        }
        let scale = StripScale {
            alpha: features::strip_smoothing(cells),
            strip_pixels: pixels as f64 / cells as f64,
            bins: n,
        };
        self.strip_cache
            .fill(self.gng.weights(), &candidates, &scale);
        // Each strip of the frame, made once for every comparison below. They borrow the
        // frame's held bins, taken out of the memory (whose methods below borrow it whole) and
        // put back at the end.
        let held = std::mem::take(&mut self.held);
        let table = self.plogp.for_alpha(scale.alpha);
        let frame = FrameStrip::cells(counts, &held, &scale, table);
        if strips::side_by_side(grid.shift) {
            self.side.fill(&frame, &grid);
        }
        let mut strips = match_strips(&frame, &self.side, &candidates, &self.strip_cache, &grid);
        let mut light = 1.0;
        match light_mode {
            LightMode::Off => {}
            LightMode::Upstream { gain } => {
                // The frame was scaled by `gain` upstream: the light it shows over the memory,
                // over that gain, is the scene's; the gain to ask for next is its inverse.
                let shown = self.probe_light(&frame, &mut strips, &grid, &scale);
                light = self
                    .light
                    .follow((shown / gain.to_f64()).clamp(1.0 - tolerance, 1.0 + tolerance));
            }
            LightMode::Relight => {
                let mut matched = std::mem::take(&mut self.matched);
                self.match_distributions(&strips, &mut matched);
                // When the frame's light differs from the memory's by a step or more, each
                // strip is also matched against the strips relit to it, and keeps the better
                // match.
                let ratio = light_ratio(counts, &matched, self.histogram.bins as usize, tolerance);
                self.matched = matched;
                light = self.light.update(ratio);
                if light != 1.0 {
                    self.match_relit(&frame, &mut strips, &grid, step_of(light), &scale);
                }
            }
        }
        // Each strip's expectation is its best match (relit when matched so), holding the
        // strip's pixels.
        let mut expected = Vec::with_capacity(self.layout.hist_dims);
        let bins = self.histogram.bins as usize;
        for (i, (m, f)) in strips.iter().zip(&frame).enumerate() {
            // The next cell's match comes into the caches while this one's is written.
            if let Some(next) = strips.get(i + 1) {
                let (units, step) = (self.gng.weights(), step_of(next.light));
                self.relit
                    .get(units, next.unit, next.strip, step, bins, &scale)
                    .prefetch_expectation();
            }
            self.relit
                .get(
                    self.gng.weights(),
                    m.unit,
                    m.strip,
                    step_of(m.light),
                    bins,
                    &scale,
                )
                .push_expectation(f.pixels as f64, n, &mut expected);
        }
        debug_assert_eq!(expected.len(), self.layout.hist_dims);
        drop(frame);
        self.held = held;
        let score = strips.iter().map(|m| m.score).fold(0.0, f64::max);
        Ok(Assessment {
            unit: candidates[0],
            expected,
            score,
            strips,
            light,
        })
    }

    /// Each strip of the frame against the strips near it (`Grid::near`) of the unit it
    /// matched, relit to light step `step`; a better match replaces the strip's.
    fn match_relit(
        &mut self,
        frame: &[FrameStrip],
        strips: &mut [StripMatch],
        grid: &Grid,
        step: i32,
        scale: &StripScale,
    ) {
        let mut relit = Relighting {
            cache: &mut self.relit,
            units: self.gng.weights(),
            scale,
            bins_per_channel: self.histogram.bins as usize,
            step,
        };
        strips::match_relit(frame, &self.side, strips, grid, &mut relit);
    }

    /// The light the frame shows relative to the memory, within 1 ± `PROBE_STEPS` %: each
    /// strip's match (its unit, the strips near it) is tried relit `PROBE_STEPS`
    /// steps darker and brighter, and a parabola through the three sums of the strips' scores
    /// (the lowest three quarters of them, so that a changed strip does not pull) has its
    /// lowest point there. Relighting spreads a strip's colours over the neighbouring bins,
    /// more of them upwards than downwards, so each relit score is first lessened by that
    /// spreading's own cost (the memory's strip against itself relit), without which the
    /// estimate leans dark. A relit match better than a strip's own replaces it.
    fn probe_light(
        &mut self,
        frame: &[FrameStrip],
        strips: &mut [StripMatch],
        grid: &Grid,
        scale: &StripScale,
    ) -> f64 {
        let kept = (strips.len() * 3).div_ceil(4);
        let total = |scores: &mut Vec<f64>| {
            scores.sort_by(f64::total_cmp);
            scores[..kept].iter().sum::<f64>()
        };
        let bins = self.histogram.bins as usize;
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
            self.match_relit(frame, &mut probed, grid, step, scale);
            let mut scores: Vec<f64> = probed
                .iter()
                .map(|m| {
                    m.score
                        - self
                            .relit
                            .get(self.gng.weights(), m.unit, m.strip, step, bins, scale)
                            .spread
                })
                .collect();
            sums[side] = total(&mut scores);
            for (m, p) in strips.iter_mut().zip(&probed) {
                if p.score < m.score {
                    *m = *p;
                }
            }
        }
        probe_offset(sums)
    }

    /// Forgets the light of the frames assessed so far (after a seek, say).
    pub fn reset_light(&mut self) {
        self.light = LightTracker::default();
    }

    /// The `k` units nearest to pose features `q` in the pose sub-space, nearest first.
    pub fn nearest_in_pose(&mut self, q: &[f32; POSE_DIMS], k: usize) -> Vec<(usize, f32)> {
        if self.index.is_none() {
            self.unindexed.clear();
            self.stale_steps = 0;
        }
        let index = self
            .index
            .get_or_insert_with(|| PoseIndex::build(self.gng.weights()));
        let mut near = index.nearest(q, k);
        if !self.unindexed.is_empty() {
            let units = self.gng.weights();
            for &u in &self.unindexed {
                let d = crate::core::gng::squared_distance(units.pose(u), q);
                near.push((u, d));
            }
            near.sort_by(|a, b| a.1.total_cmp(&b.1));
            near.truncate(k);
        }
        near
    }

    /// Records a calibration score for `unit`.
    pub fn record(&mut self, unit: usize, score: f64) {
        let draw = self.rng.next_u64();
        if let Some(c) = self.calibration.get_mut(unit) {
            c.add(score, draw);
            self.thresholds.fill(f32::NAN);
        }
    }

    /// Forgets the calibration (before a new one).
    pub fn clear_calibration(&mut self) {
        self.calibration
            .iter_mut()
            .for_each(|c| *c = UnitCalibration::default());
        self.thresholds.fill(f32::NAN);
    }

    /// Calibration scores recorded, over all units.
    pub fn calibration_scores(&self) -> u64 {
        self.calibration.iter().map(|c| c.stats.count).sum()
    }

    /// Whether the calibration keeps scores (models of format 2 kept only their statistics,
    /// which the σ rule can use but not the false-alarm rate).
    pub fn has_calibration_samples(&self) -> bool {
        self.calibration.iter().any(|c| !c.scores.is_empty())
    }

    /// The statistics of all units pooled.
    pub fn pooled_stats(&self) -> UnitStats {
        let mut all = UnitStats::default();
        for c in &self.calibration {
            all.merge(&c.stats);
        }
        all
    }

    /// The automatic threshold for a frame attributed to `unit`, under `rule`, from the
    /// calibration scores of the unit's neighbourhood (`calibration`); `None` when uncalibrated.
    pub fn threshold(&mut self, unit: usize, rule: ThresholdRule) -> Option<f64> {
        if unit >= self.gng.len() {
            return None;
        }
        if self.thresholds_rule != Some(rule) {
            self.thresholds_rule = Some(rule);
            self.thresholds.fill(f32::NAN);
        }
        let cached = self.thresholds[unit];
        if !cached.is_nan() {
            return cached.is_finite().then_some(f64::from(cached));
        }
        let (mut scores, stats) = self.pool(unit);
        let t = pool_threshold(&mut scores, &stats, rule);
        self.thresholds[unit] = t.map_or(f32::INFINITY, |t| t as f32);
        t
    }

    /// The calibration of `unit`'s neighbourhood: its own and its neighbours' in the network,
    /// breadth first, until `POOL_SCORES` scores are pooled; a part of the network cut off
    /// from the rest with fewer is topped up from the units nearest in pose.
    fn pool(&mut self, unit: usize) -> (Vec<f32>, UnitStats) {
        let mut scores: Vec<f32> = Vec::new();
        let mut stats = UnitStats::default();
        let mut seen = std::collections::HashSet::from([unit]);
        let mut queue = std::collections::VecDeque::from([unit]);
        let enough = |scores: &Vec<f32>, stats: &UnitStats| {
            scores.len() >= POOL_SCORES || stats.count as usize >= POOL_SCORES && scores.is_empty()
        };
        while let Some(u) = queue.pop_front() {
            let c = &self.calibration[u];
            scores.extend_from_slice(&c.scores);
            stats.merge(&c.stats);
            if enough(&scores, &stats) {
                return (scores, stats);
            }
            for n in self.gng.neighbours(u) {
                if seen.insert(n) {
                    queue.push_back(n);
                }
            }
        }
        let q = *self.gng.weights().pose(unit);
        let mut k = 64;
        loop {
            let near = self.nearest_in_pose(&q, k);
            for &(u, _) in &near {
                if seen.insert(u) {
                    let c = &self.calibration[u];
                    scores.extend_from_slice(&c.scores);
                    stats.merge(&c.stats);
                    if enough(&scores, &stats) {
                        return (scores, stats);
                    }
                }
            }
            if near.len() < k {
                return (scores, stats);
            }
            k *= 4;
        }
    }

    /// The network's state for a model file.
    pub fn unit_state(&self) -> UnitState {
        UnitState {
            errors: self.gng.errors().to_vec(),
            habituation: self.gng.habituation().to_vec(),
            wins: self.gng.wins().to_vec(),
        }
    }
}

#[cfg(test)]
mod tests;
