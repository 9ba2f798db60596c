// SPDX-License-Identifier: MPL-2.0
// What the memory's queries work in, apart from the model: the frame's own scratch (its
// features, held bins, the tables that spare their logarithms) and the matching's (the cells
// side by side, the units' strips and relit strips cached, the distributions of the matches,
// the coverage's samples). None of it is saved and any of it can be dropped: a fresh
// workspace gives the same results, only slower for a few frames. Kept in two parts so that
// the frame's strips, which borrow the frame's part, are matched by the matching's part.

use std::ops::Range;

use super::coverage::{CameraAxes, Coverage};
use super::features::{FeatureLayout, FeatureTable, NonZero, pose_features};
use super::light::{PROBE_STEPS, step_of};
use super::strips::{
    self, FrameStrip, Grid, PlogpTable, Relighting, RelitCache, SideBySide, StripCache, StripMatch,
    StripScale, strip_distribution,
};
use super::units::Units;
use crate::pose::Pose;

/// The memory's workspace.
#[derive(Clone, Debug, Default)]
pub(super) struct Workspace {
    pub frame: FrameScratch,
    pub matching: MatchScratch,
}

impl Workspace {
    pub fn new(layout: FeatureLayout) -> Self {
        Workspace {
            frame: FrameScratch {
                features: vec![0.0; layout.dim()],
                ..FrameScratch::default()
            },
            matching: MatchScratch::default(),
        }
    }

    /// Bytes of the caches (the units' strips).
    pub fn cache_bytes(&self) -> usize {
        self.matching.strip_cache.heap_bytes()
    }

    /// The units `moved` learnt: their cached strips are stale.
    pub fn invalidate(&mut self, moved: &[usize]) {
        for &u in moved {
            self.matching.strip_cache.invalidate(u);
        }
        self.matching.relit.invalidate(moved);
    }

    /// Unit `removed` of `units_before` was removed, the last one moved in its place.
    pub fn swap_remove(&mut self, removed: usize, units_before: usize) {
        self.matching.strip_cache.swap_remove(removed, units_before);
    }

    /// Units were removed: the relit strips, kept by unit, are dropped.
    pub fn clear_relit(&mut self) {
        self.matching.relit.clear();
    }
}

/// The frame's part: its feature vector, the bins it holds, and the tables of ln(1 + p/ε)
/// and p ln p its cells are made with.
#[derive(Clone, Debug, Default)]
pub(super) struct FrameScratch {
    pub features: Vec<f32>,
    pub held: NonZero,
    pub feature_table: FeatureTable,
    pub plogp: PlogpTable,
}

impl FrameScratch {
    /// The feature vector of a frame into `features`; returns the dimensions it fills.
    pub fn fill(
        &mut self,
        layout: &FeatureLayout,
        axes: CameraAxes,
        counts: &[u32],
        pixels: u64,
        pose: Option<&Pose>,
    ) -> Range<usize> {
        self.held.fill(counts);
        self.feature_table
            .features(&self.held, pixels, &mut self.features[layout.hist_range()]);
        match pose {
            Some(pose) => {
                pose_features(pose, layout, axes, &mut self.features[layout.pose_range()]);
                0..layout.dim()
            }
            None => layout.hist_range(),
        }
    }
}

/// What relit strips are made from: the units, the strips' scale, the bins per channel.
#[derive(Clone, Copy)]
pub(super) struct RelitFrom<'a> {
    pub units: &'a Units,
    pub scale: &'a StripScale,
    pub bins_per_channel: usize,
}

/// The matching's part.
#[derive(Clone, Debug, Default)]
pub(super) struct MatchScratch {
    /// The frame's cells side by side, for the strip match.
    pub side: SideBySide,
    pub strip_cache: StripCache,
    pub relit: RelitCache,
    /// The distributions of a frame's strips' matches, strip after strip.
    pub matched: Vec<f64>,
    pub coverage: Coverage,
}

impl MatchScratch {
    /// The distributions of each strip's match, strip after strip, into `matched`.
    pub fn match_distributions(&mut self, units: &Units, bins_per_strip: usize, m: &[StripMatch]) {
        let n = bins_per_strip;
        self.matched.resize(m.len() * n, 0.0);
        for (m, e) in m.iter().zip(self.matched.chunks_exact_mut(n)) {
            strip_distribution(units, m.unit, m.strip, e);
        }
    }

    /// Each strip of the frame against the strips near it (`Grid::near`) of the unit it
    /// matched, relit to light step `step`; a better match replaces the strip's.
    pub fn match_relit(
        &mut self,
        from: RelitFrom<'_>,
        frame: &[FrameStrip],
        strips: &mut [StripMatch],
        grid: &Grid,
        step: i32,
    ) {
        let mut relit = Relighting {
            cache: &mut self.relit,
            units: from.units,
            scale: from.scale,
            bins_per_channel: from.bins_per_channel,
            step,
        };
        strips::match_relit(frame, &self.side, strips, grid, &mut relit);
    }

    /// Each strip's expectation into `expected`: its best match (relit when matched so),
    /// holding the strip's pixels (`pixels`, a strip's each).
    pub fn expectations(
        &mut self,
        from: RelitFrom<'_>,
        strips: &[StripMatch],
        pixels: impl IntoIterator<Item = u64>,
        expected: &mut Vec<f32>,
    ) {
        let (units, scale, bins) = (from.units, from.scale, from.bins_per_channel);
        for (i, (m, f)) in strips.iter().zip(pixels).enumerate() {
            // The next cell's match comes into the caches while this one's is written.
            if let Some(next) = strips.get(i + 1) {
                self.relit
                    .get(
                        units,
                        next.unit,
                        next.strip,
                        step_of(next.light),
                        bins,
                        scale,
                    )
                    .prefetch_expectation();
            }
            self.relit
                .get(units, m.unit, m.strip, step_of(m.light), bins, scale)
                .push_expectation(f as f64, scale.bins, expected);
        }
    }

    /// The light the frame shows relative to the memory, within 1 ± `PROBE_STEPS` %: each
    /// strip's match (its unit, the strips near it) is tried relit `PROBE_STEPS`
    /// steps darker and brighter, and a parabola through the three sums of the strips' scores
    /// (the lowest three quarters of them, so that a changed strip does not pull) has its
    /// lowest point there. Relighting spreads a strip's colours over the neighbouring bins,
    /// more of them upwards than downwards, so each relit score is first lessened by that
    /// spreading's own cost (the memory's strip against itself relit), without which the
    /// estimate leans dark. A relit match better than a strip's own replaces it.
    pub fn probe_light(
        &mut self,
        from: RelitFrom<'_>,
        frame: &[FrameStrip],
        strips: &mut [StripMatch],
        grid: &Grid,
        in_view: Option<&[bool]>,
    ) -> f64 {
        // Only the cells a frame shows say what its light is (a zoomed frame's others are
        // empty).
        let shown = |k: usize| in_view.is_none_or(|v| v[k]);
        let kept = ((0..strips.len()).filter(|&k| shown(k)).count() * 3).div_ceil(4);
        let total = |scores: &mut Vec<f64>| {
            scores.sort_by(f64::total_cmp);
            scores[..kept].iter().sum::<f64>()
        };
        let (units, scale, bins) = (from.units, from.scale, from.bins_per_channel);
        let mut sums = [0.0; 3];
        let mut own: Vec<f64> = strips
            .iter()
            .enumerate()
            .filter(|&(k, _)| shown(k))
            .map(|(_, m)| m.score)
            .collect();
        sums[1] = total(&mut own);
        for (side, step) in [(0, -PROBE_STEPS), (2, PROBE_STEPS)] {
            let mut probed: Vec<StripMatch> = strips
                .iter()
                .map(|m| StripMatch {
                    score: f64::INFINITY,
                    ..*m
                })
                .collect();
            self.match_relit(from, frame, &mut probed, grid, step);
            let mut scores: Vec<f64> = probed
                .iter()
                .enumerate()
                .filter(|&(k, _)| shown(k))
                .map(|(_, m)| {
                    m.score
                        - self
                            .relit
                            .get(units, m.unit, m.strip, step, bins, scale)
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
        super::light::probe_offset(sums)
    }
}
