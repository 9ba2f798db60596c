// SPDX-License-Identifier: MPL-2.0
// The visuo-spatial memory of the paper (sections III-B and IV), in plain Rust: a network of
// units over (histogram, pose) features that grows where the place is new (`growth`), stored
// compact (`units`), queried by pose (`pose_index`) or by histogram, scoring a frame by the KL
// divergence from what it expects: the whole frame (the paper) or strip by strip under view
// shifts (`strips`), with the light undone (`light`), and setting the threshold of each place
// from its calibration (`calibration`), judging only the cells of a frame that nearby units saw
// (`coverage`). Its size is bounded by a budget in bytes: when full, the closest pair of units
// near the place being learnt is merged. Learning is in `learning`, scoring in `assess`.

mod assess;
pub mod calibration;
pub mod coverage;
mod error;
pub mod features;
pub mod growth;
mod learning;
pub mod light;
pub mod pose_index;
pub mod strips;
pub mod thumbnails;
pub mod units;
mod workspace;

use std::ops::Range;

use crate::gng::{Gng, GngParams, SplitMix, StepReport, UnitState};
use crate::histogram::HistogramParams;
use calibration::{ThresholdRule, UnitCalibration};
use coverage::ViewGeometry;
pub use error::FrameError;
use features::{FeatureLayout, POSE_DIMS};
use growth::Growth;
use light::LightTracker;
use pose_index::PoseIndex;
use strips::StripMatch;
use thumbnails::Thumbnails;
use units::Units;
use workspace::Workspace;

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
    /// With strips: each cell's coverage, the share of it that one nearby unit saw within the
    /// match's reach (`coverage`), laid out as `strips`; every cell 1 without a pose. Empty for
    /// the paper's scoring.
    pub coverage: Vec<f32>,
    /// The share of the cells explored (1 for the paper's scoring); of a zoomed frame, the
    /// share of the cells in view.
    pub explored: f64,
    /// The cells the frame shows: all but a zoomed PTZ frame's (`GridView::at_zoom`).
    pub cells_in_view: usize,
}

impl Assessment {
    /// The explored cell that gave the frame's score (with strips): the worst of them.
    pub fn worst_strip(&self) -> Option<usize> {
        strips::worst_strip(self.strips.iter().enumerate().map(|(k, m)| {
            if self.is_explored(k) {
                m.score
            } else {
                f64::NEG_INFINITY
            }
        }))
        .filter(|&k| self.is_explored(k))
    }

    /// Whether cell `k` is explored.
    pub fn is_explored(&self, k: usize) -> bool {
        self.coverage.get(k).is_none_or(|&s| coverage::explored(s))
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
    // How the frames were taken: the camera's axes and field of view (saved).
    geometry: ViewGeometry,
    // Per unit, the scores of unchanged footage: a calibration walk's (`calibrate`) and the
    // learning walk's own revisits (`learn`, test then train).
    calibration: Vec<UnitCalibration>,
    revisits: Vec<UnitCalibration>,
    // Per unit, the stream time (ns) it last won or was inserted at in this session; `None`
    // for the units it has not met.
    touched: Vec<Option<u64>>,
    // Per unit, the threshold under `thresholds_rule`, NaN until asked for.
    thresholds: Vec<f32>,
    thresholds_rule: Option<ThresholdRule>,
    // Whether the calibration walk repeats the learning one (`threshold`), `None` until
    // asked for.
    repeated_walk: Option<bool>,
    // Per sample (a calibration walk's, the revisits), the threshold when its pool is every
    // score the memory holds (`calibration::Everything`), `None` until asked for.
    everything: [Option<calibration::Everything>; 2],
    index: Option<PoseIndex>,
    // Units inserted since the index was built.
    unindexed: Vec<usize>,
    stale_steps: u32,
    // The last frame learnt: its features and the dimensions it has.
    previous: Option<(Vec<f32>, Range<usize>)>,
    light: LightTracker,
    // Scratch space and caches, none of it saved (`workspace`).
    work: Workspace,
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
        let revisits = vec![UnitCalibration::default(); gng.len()];
        let touched = vec![None; gng.len()];
        let mut thumbnails = Thumbnails::default();
        thumbnails.resize(gng.len());
        Memory {
            histogram,
            layout,
            work: Workspace::new(layout),
            thresholds: vec![f32::NAN; gng.len()],
            gng,
            growth,
            geometry: ViewGeometry::default(),
            calibration,
            revisits,
            touched,
            thresholds_rule: None,
            repeated_walk: None,
            everything: [None; 2],
            index: None,
            unindexed: Vec::new(),
            stale_steps: 0,
            previous: None,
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

    /// How the frames are taken (the camera's axes and field of view): set once for a new
    /// model, kept in its file.
    pub fn geometry(&self) -> ViewGeometry {
        self.geometry
    }

    pub fn set_geometry(&mut self, geometry: ViewGeometry) {
        self.geometry = geometry;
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
            .chain(&self.revisits)
            .map(|c| std::mem::size_of::<UnitCalibration>() + c.scores.capacity() * 4 + 16)
            .sum();
        self.gng.weights().heap_bytes()
            + self.touched.len() * std::mem::size_of::<Option<u64>>()
            + self.gng.state_heap_bytes()
            + calibration
            + self.thresholds.len() * 4
            + self.index.as_ref().map_or(0, PoseIndex::heap_bytes)
    }

    /// Bytes of the caches: the scoring's, and the dense copies of the units being learnt.
    pub fn cache_bytes(&self) -> usize {
        self.work.cache_bytes() + self.gng.weights().learning_bytes()
    }

    pub fn calibration(&self) -> &[UnitCalibration] {
        &self.calibration
    }

    /// The learning walk's own calibration: the scores of the frames it took at places it had
    /// learnt before (`learn_at`).
    pub fn revisits(&self) -> &[UnitCalibration] {
        &self.revisits
    }

    /// Sets the revisits' calibration of a loaded model (one entry a unit, or none).
    pub fn set_revisits(&mut self, mut revisits: Vec<UnitCalibration>) {
        revisits.resize(self.gng.len(), UnitCalibration::default());
        self.revisits = revisits;
        self.forget_thresholds();
    }

    /// Per-unit data follows a learning step (taken from `before` units): caches of the units
    /// that moved are dropped, units appended get an empty calibration, removals are followed.
    fn update_after_step(&mut self, step: &StepReport, before: usize) {
        self.work.invalidate(&step.moved);
        let appended = self.gng.len() + step.removed.len() - before;
        for _ in 0..appended {
            self.calibration.push(UnitCalibration::default());
            self.revisits.push(UnitCalibration::default());
            self.touched.push(None);
            self.thresholds.push(f32::NAN);
            self.thumbnails.push_empty();
        }
        if step.removed.is_empty() {
            self.unindexed.extend(before..before + appended);
        }
        for &removed in &step.removed {
            let units_before = self.calibration.len();
            self.calibration.swap_remove(removed);
            self.revisits.swap_remove(removed);
            self.touched.swap_remove(removed);
            self.thresholds.swap_remove(removed);
            self.thumbnails.swap_remove(removed);
            self.work.swap_remove(removed, units_before);
        }
        if !step.removed.is_empty() {
            self.work.clear_relit();
            self.index = None;
            self.unindexed.clear();
        }
        if appended > 0 || !step.removed.is_empty() {
            // Neighbourhoods changed: thresholds are pooled afresh.
            self.forget_thresholds();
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
            let rb = std::mem::take(&mut self.revisits[b]);
            self.revisits[a].absorb(rb);
            self.touched[a] = self.touched[a].max(self.touched[b]);
            self.update_after_step(&step, before);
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
            let hist = &x[self.layout.hist_range()];
            let norm2 = hist.iter().map(|v| v * v).sum();
            self.gng
                .weights()
                .nearest_in_histogram(hist, norm2, MERGE_CANDIDATES)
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
                let d = crate::gng::squared_distance(&dense[i], &dense[j]);
                if best.is_none_or(|b| d < b.0) {
                    best = Some((d, near[i], near[j]));
                }
            }
        }
        best.map(|(_, a, b)| (a.min(b), a.max(b)))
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
                let d = crate::gng::squared_distance(units.pose(u), q);
                near.push((u, d));
            }
            near.sort_by(|a, b| a.1.total_cmp(&b.1));
            near.truncate(k);
        }
        near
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
