// SPDX-License-Identifier: MPL-2.0
// Learning one frame: its features, the candidates among which growth seeks its best units
// (those nearest in pose), the network's step, and the memory's per-unit data following it.

use super::features::POSE_DIMS;
use super::growth::Growth;
use super::{FrameError, LEARN_CANDIDATES, LearnReport, Memory};
use crate::pose::Pose;

impl Memory {
    /// Learns from one frame. Frames without a pose train the histogram part only. A frame
    /// that cannot be learnt leaves the memory as it was.
    pub fn learn(
        &mut self,
        counts: &[u32],
        pixels: u64,
        pose: Option<&Pose>,
    ) -> Result<LearnReport, FrameError> {
        self.learn_at(counts, pixels, pose, None)
    }

    /// `learn`, the frame taken at stream time `now` (ns): the unit it wins or becomes is
    /// marked as met then, so that `assess_revisit` leaves it out for a while.
    pub fn learn_at(
        &mut self,
        counts: &[u32],
        pixels: u64,
        pose: Option<&Pose>,
        now: Option<u64>,
    ) -> Result<LearnReport, FrameError> {
        let axes = self.geometry.axes;
        let mask = self
            .work
            .frame
            .fill(&self.layout, axes, counts, pixels, pose);
        let x = &self.work.frame.features;
        if !x[mask.clone()].iter().all(|v| v.is_finite()) {
            return Err(FrameError::FeaturesNotFinite);
        }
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
        let x = &self.work.frame.features;
        let before = self.gng.len();
        let step = match self.growth {
            Growth::Gng => self.gng.learn_gng(x, mask.clone(), None),
            growth @ Growth::Gwr { .. } => {
                let norm2: f32 = x[self.layout.hist_range()].iter().map(|v| v * v).sum();
                let t = growth.insertion_distance(norm2).unwrap_or(f32::INFINITY);
                self.gng
                    .learn_gwr(x, mask.clone(), candidates.as_deref(), t)
            }
        };
        let step = step?;
        self.update_after_step(&step, before);
        if let Some(now) = now {
            for u in [step.winner, step.input_unit] {
                if let Some(t) = self.touched.get_mut(u) {
                    *t = Some(now);
                }
            }
        }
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
        let x = &self.work.frame.features;
        match &mut self.previous {
            Some((prev, prev_mask)) => {
                prev.copy_from_slice(x);
                *prev_mask = mask;
            }
            None => self.previous = Some((x.clone(), mask)),
        }
        report.merged = self.keep_within_budget();
        if report.merged > 0 {
            report.thumbnail_due = None;
        }
        Ok(report)
    }
}
