// SPDX-License-Identifier: MPL-2.0
// Scoring a frame against the memory: the paper's whole-frame score, or cell by cell under
// view shifts (`strips`) with the light measured and undone (`light`), judged on the cells the
// nearby units saw (`coverage`).

use super::coverage::{self, CoverGrid};
use super::features::{self, POSE_DIMS, feature_distribution, kl_divergence, pose_features};
use super::light::{LightMode, LightTracker, light_ratio, step_of};
use super::strips::{self, FrameStrip, Grid, StripScale, match_strips};
use super::workspace::RelitFrom;
use super::{Assessment, FrameError, Memory, POSE_NEIGHBOURS, Scoring};
use crate::gng::Weights;
use crate::histogram::GridView;
use crate::pose::Pose;

/// How a frame is scored by strips.
struct StripQuery {
    neighbors: usize,
    grid: Grid,
    tolerance: f64,
    light: LightMode,
    /// Units met since this stream time are left out; `recent` is how many they are.
    since: Option<u64>,
    recent: usize,
    /// The cells the frame shows (all but a zoomed PTZ frame's).
    view: GridView,
}

impl Memory {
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
        let whole = GridView::whole(&self.histogram);
        self.assess_in_view(counts, pixels, pose, scoring, light, whole)
    }

    /// `assess` of a frame that shows only the cells of `view` (a PTZ camera's, zoomed in):
    /// the others are not judged, and the frame's explored share is that of the cells in
    /// view. The paper's scoring, of the whole frame, judges none of a frame not all in view.
    pub fn assess_in_view(
        &mut self,
        counts: &[u32],
        pixels: u64,
        pose: Option<&Pose>,
        scoring: Scoring,
        light: LightMode,
        view: GridView,
    ) -> Result<Option<Assessment>, FrameError> {
        self.assess_among(counts, pixels, pose, scoring, light, None, view)
    }

    /// `assess` against the memory as it was before the units met since stream time `since`
    /// (ns): the units the frames just before it grew or moved are left out, so that a frame
    /// of a learning walk is scored as a return to its place, not as the next frame of a
    /// view (test, then train). `None` when no unit is left.
    pub fn assess_revisit(
        &mut self,
        counts: &[u32],
        pixels: u64,
        pose: Option<&Pose>,
        scoring: Scoring,
        light: LightMode,
        since: u64,
    ) -> Result<Option<Assessment>, FrameError> {
        let view = GridView::whole(&self.histogram);
        self.assess_among(counts, pixels, pose, scoring, light, Some(since), view)
    }

    #[allow(
        clippy::too_many_arguments,
        reason = "the three public ways in, in one place"
    )]
    fn assess_among(
        &mut self,
        counts: &[u32],
        pixels: u64,
        pose: Option<&Pose>,
        scoring: Scoring,
        light: LightMode,
        since: Option<u64>,
        view: GridView,
    ) -> Result<Option<Assessment>, FrameError> {
        let recent = since.map_or(0, |t| self.touched_since(t));
        if self.gng.len() <= recent {
            return Ok(None);
        }
        // Only a pose's features can be other than finite: a histogram's are ln(1 + c·s), with
        // c·s at most 2³² · 1000. So only they are checked here; scoring by strips with a pose
        // never needs the histogram's, which cost more than the check (12 strips' bins).
        if let Some(pose) = pose {
            let mut q = [0.0f32; POSE_DIMS];
            pose_features(pose, &self.layout, self.geometry.axes, &mut q);
            if !q.iter().all(|v| v.is_finite()) {
                return Err(FrameError::FeaturesNotFinite);
            }
        }
        let assessment = match scoring {
            Scoring::Paper if since.is_some() => return Ok(None),
            Scoring::Paper => self.assess_paper(counts, pixels, pose).map(|mut a| {
                if !view.is_whole(&self.histogram) {
                    a.explored = 0.0;
                }
                a
            }),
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
                let query = StripQuery {
                    neighbors: neighbors.max(1),
                    grid: Grid {
                        columns: self.histogram.columns as usize,
                        rows: self.histogram.rows as usize,
                        shift,
                        vertical_shift,
                    },
                    tolerance: light_tolerance,
                    light,
                    since,
                    recent,
                    view,
                };
                self.assess_strips(counts, pixels, pose, &query)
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
                pose_features(pose, &self.layout, self.geometry.axes, &mut q);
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
                let axes = self.geometry.axes;
                let mask = self
                    .work
                    .frame
                    .fill(&self.layout, axes, counts, pixels, None);
                let [(best, _), _] = self
                    .gng
                    .weights()
                    .nearest_two(&self.work.frame.features, mask, None)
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
            coverage: Vec::new(),
            explored: 1.0,
            cells_in_view: self.histogram.cells(),
        })
    }

    /// The units met at or after stream time `since`.
    fn touched_since(&self, since: u64) -> usize {
        self.touched
            .iter()
            .filter(|t| t.is_some_and(|t| t >= since))
            .count()
    }

    /// Whether unit `u` is left out of a query that leaves out the units met since `since`.
    fn left_out(&self, u: usize, since: Option<u64>) -> bool {
        since.is_some_and(|s| self.touched[u].is_some_and(|t| t >= s))
    }

    /// The units a frame's strips are matched against, nearest first (in pose, or in
    /// histogram without a pose; the frame's held bins filled), less those `query` leaves
    /// out; and the frame's pose features.
    fn strip_candidates(
        &mut self,
        pixels: u64,
        pose: Option<&Pose>,
        query: &StripQuery,
    ) -> Result<(Vec<usize>, Option<[f32; POSE_DIMS]>), FrameError> {
        // The units left out are sought too, then dropped.
        let wanted = query.neighbors + query.recent;
        let mut frame_pose = None;
        let mut candidates: Vec<usize> = match pose {
            Some(pose) => {
                let mut q = [0.0f32; POSE_DIMS];
                pose_features(pose, &self.layout, self.geometry.axes, &mut q);
                frame_pose = Some(q);
                let nearest = self.nearest_in_pose(&q, wanted);
                if nearest.first().is_none_or(|&(_, d2)| !d2.is_finite()) {
                    return Err(FrameError::NoFiniteDistance);
                }
                nearest.into_iter().map(|(u, _)| u).collect()
            }
            None => {
                let hist_dims = self.layout.hist_dims;
                let frame = &mut self.work.frame;
                let (x, xn) = frame
                    .feature_table
                    .frame_features(&frame.held, pixels, hist_dims);
                self.gng.weights().nearest_in_histogram(x, xn, wanted)
            }
        };
        if query.since.is_some() {
            candidates.retain(|&u| !self.left_out(u, query.since));
            candidates.truncate(query.neighbors);
        }
        if candidates.is_empty() {
            return Err(FrameError::NoFiniteDistance);
        }
        Ok((candidates, frame_pose))
    }

    fn assess_strips(
        &mut self,
        counts: &[u32],
        pixels: u64,
        pose: Option<&Pose>,
        query: &StripQuery,
    ) -> Result<Assessment, FrameError> {
        let (grid, tolerance, light_mode) = (query.grid, query.tolerance, query.light);
        let n = self.histogram.bins_per_strip();
        let cells = grid.cells();
        self.work.frame.held.fill(counts);
        let (candidates, frame_pose) = self.strip_candidates(pixels, pose, query)?;
        let in_view = (!query.view.is_whole(&self.histogram))
            .then(|| query.view.mask(grid.columns, grid.rows));
        let scale = StripScale {
            alpha: features::strip_smoothing(cells),
            strip_pixels: pixels as f64 / query.view.cells().max(1) as f64,
            bins: n,
        };
        let units = self.gng.weights();
        let bins = self.histogram.bins as usize;
        let (frame_scratch, work) = (&mut self.work.frame, &mut self.work.matching);
        work.strip_cache.fill(units, &candidates, &scale);
        // Each strip of the frame, made once for every comparison below, borrowing the frame's
        // part of the workspace while the matching's is used.
        let table = frame_scratch.plogp.for_alpha(scale.alpha);
        let frame = FrameStrip::cells(counts, &frame_scratch.held, &scale, table);
        if strips::side_by_side(grid.shift) {
            work.side.fill(&frame, &grid);
        }
        let mut strips = match_strips(&frame, &work.side, &candidates, &work.strip_cache, &grid);
        let from = RelitFrom {
            units,
            scale: &scale,
            bins_per_channel: bins,
        };
        let mut light = 1.0;
        match light_mode {
            LightMode::Off => {}
            LightMode::Upstream { gain } => {
                // The frame was scaled by `gain` upstream: the light it shows over the memory,
                // over that gain, is the scene's; the gain to ask for next is its inverse.
                let shown = work.probe_light(from, &frame, &mut strips, &grid, in_view.as_deref());
                light = self
                    .light
                    .follow((shown / gain.to_f64()).clamp(1.0 - tolerance, 1.0 + tolerance));
            }
            LightMode::Relight => {
                work.match_distributions(units, n, &strips);
                // When the frame's light differs from the memory's by a step or more, each
                // strip is also matched against the strips relit to it, and keeps the better
                // match.
                let ratio = light_ratio(counts, &work.matched, bins, tolerance);
                light = self.light.update(ratio);
                if light != 1.0 {
                    work.match_relit(from, &frame, &mut strips, &grid, step_of(light));
                }
            }
        }
        // What the nearby units saw of the frame; without a pose, nothing tells, and every
        // cell is judged.
        let mut coverage = Vec::with_capacity(cells);
        match frame_pose {
            Some(q) => {
                let cover = CoverGrid {
                    columns: grid.columns,
                    rows: grid.rows,
                    shift: grid.shift,
                    vertical_shift: grid.vertical_shift,
                };
                let seen = candidates.iter().map(|&u| units.pose(u));
                let (layout, geometry) = (&self.layout, &self.geometry);
                work.coverage
                    .cells(&q, seen, layout, geometry, cover, &mut coverage);
            }
            None => coverage.resize(cells, 1.0),
        }
        // The cells a zoomed frame does not show are not judged.
        if let Some(in_view) = &in_view {
            for (c, &shown) in coverage.iter_mut().zip(in_view) {
                if !shown {
                    *c = 0.0;
                }
            }
        }
        // The frame scores as its worst explored cell.
        let score = strips
            .iter()
            .zip(&coverage)
            .filter(|(_, c)| coverage::explored(**c))
            .map(|(m, _)| m.score)
            .fold(0.0, f64::max);
        Ok(Assessment {
            unit: candidates[0],
            // Made only where it is read (`fill_expected`): at 100 units and 60 cells, a
            // third of a 64×48 frame's cost went to the 240 KB of them.
            expected: Vec::new(),
            score,
            strips,
            light,
            explored: match &in_view {
                None => coverage::explored_share(&coverage),
                Some(in_view) => coverage::explored_share_in(&coverage, in_view),
            },
            coverage,
            cells_in_view: query.view.cells(),
        })
    }

    /// Fills `a.expected`, the counts the memory expected of the frame `counts` (of `pixels`)
    /// that `a` assessed by strips, as the score meta carries them: each cell's best match,
    /// relit as matched, holding the cell's pixels. The paper's scoring has them already.
    /// To be called before the memory learns another frame, which may move the matched units.
    pub fn fill_expected(&mut self, counts: &[u32], pixels: u64, a: &mut Assessment) {
        if a.strips.is_empty() || !a.expected.is_empty() {
            return;
        }
        let n = self.histogram.bins_per_strip();
        let cells = counts.len() / n.max(1);
        // As `assess_strips` had it: the pixels over the cells in view.
        let in_view = if a.cells_in_view > 0 {
            a.cells_in_view
        } else {
            cells
        };
        let scale = StripScale {
            alpha: features::strip_smoothing(cells),
            strip_pixels: pixels as f64 / in_view as f64,
            bins: n,
        };
        let from = RelitFrom {
            units: self.gng.weights(),
            scale: &scale,
            bins_per_channel: self.histogram.bins as usize,
        };
        let each = counts
            .chunks_exact(n)
            .map(|cell| cell.iter().map(|&c| u64::from(c)).sum());
        let mut expected = Vec::with_capacity(self.layout.hist_dims);
        self.work
            .matching
            .expectations(from, &a.strips, each, &mut expected);
        debug_assert_eq!(expected.len(), self.layout.hist_dims);
        a.expected = expected;
    }

    /// Forgets the light of the frames assessed so far (after a seek, say).
    pub fn reset_light(&mut self) {
        self.light = LightTracker::default();
    }
}
