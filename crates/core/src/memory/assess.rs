// SPDX-License-Identifier: MPL-2.0
// Scoring a frame against the memory: the paper's whole-frame score, or cell by cell under
// view shifts (`strips`) with the light measured and undone (`light`), judged on the cells the
// nearby units saw (`coverage`).

use super::coverage::{self, CoverGrid};
use super::features::{self, POSE_DIMS, feature_distribution, kl_divergence, pose_features};
use super::light::{LightMode, LightTracker, PROBE_STEPS, light_ratio, probe_offset, step_of};
use super::strips::{self, FrameStrip, Grid, Relighting, StripMatch, StripScale, match_strips};
use super::{Assessment, FrameError, Memory, POSE_NEIGHBOURS, Scoring};
use crate::gng::Weights;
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
        self.assess_among(counts, pixels, pose, scoring, light, None)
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
        self.assess_among(counts, pixels, pose, scoring, light, Some(since))
    }

    fn assess_among(
        &mut self,
        counts: &[u32],
        pixels: u64,
        pose: Option<&Pose>,
        scoring: Scoring,
        light: LightMode,
        since: Option<u64>,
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
            coverage: Vec::new(),
            explored: 1.0,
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
        self.held.fill(counts);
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
                let (x, xn) = self
                    .feature_table
                    .frame_features(&self.held, pixels, hist_dims);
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
        // What the nearby units saw of the frame; without a pose, nothing tells, and every
        // cell is judged.
        let mut coverage = Vec::with_capacity(cells);
        match frame_pose {
            Some(q) => {
                let units = self.gng.weights();
                self.coverage.cells(
                    &q,
                    candidates.iter().map(|&u| units.pose(u)),
                    &self.layout,
                    &self.geometry,
                    CoverGrid {
                        columns: grid.columns,
                        rows: grid.rows,
                        shift: grid.shift,
                        vertical_shift: grid.vertical_shift,
                    },
                    &mut coverage,
                );
            }
            None => coverage.resize(cells, 1.0),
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
            expected,
            score,
            strips,
            light,
            explored: coverage::explored_share(&coverage),
            coverage,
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
}
