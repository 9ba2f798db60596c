// SPDX-License-Identifier: MPL-2.0
//! What a user gets without setting a property: `colorhist`'s and `gngmemory`'s defaults, in
//! one place, so that the elements' property specs and the core's own measuring tests and
//! examples are on the same settings (a figure measured "with the defaults" in the core is a
//! pipeline's).

use crate::detector::{DEFAULT_MIN_EXPLORED, DecisionSettings, ThresholdSettings};
use crate::gng::GngParams;
use crate::histogram::{self, HistogramParams, Normalize};
use crate::memory::Scoring;
use crate::memory::coverage::{CameraAxes, DEFAULT_FIELD_OF_VIEW, ViewGeometry};
use crate::memory::growth::{DEFAULT_INSERTION_FRACTION, Growth};
use crate::stream::StreamSettings;

/// `colorhist`'s.
pub mod colorhist {
    use super::*;

    pub const BINS: u32 = 10;
    pub const BLUR: u32 = 1;
    /// 0: chosen from the frame's size, within `MAX_SAMPLES`.
    pub const SUBSAMPLE: u32 = 0;
    /// The pixels of the 320×240 frames the detection figures were measured on (every 2nd
    /// pixel of VGA, every 4th of 720p, every 6th of 1080p, every 11th of 4K): the memory needs
    /// a fixed amount of colour evidence a frame, not every pixel, and a recorder pays for
    /// every pixel counted. plugin-docs/colorhist.md has the detection figures at 720 and 1080
    /// lines.
    pub const MAX_SAMPLES: u64 = 76_800;
    /// Twelve strips: what `gngmemory scoring=strips` (its default) measured best with; 1 is
    /// the paper's whole frame.
    pub const COLUMNS: u32 = 12;
    pub const ROWS: u32 = 5;
    /// Following the light gngmemory measures: with it the light-changed passes of the test
    /// world are not changes and changed frames are found as without it
    /// (plugin-docs/colorhist.md); with no gngmemory downstream it bins as `none`.
    pub const NORMALIZE: Normalize = Normalize::Memory;

    /// The histogram of a `width`×`height` frame, `subsample` chosen as colorhist chooses it.
    pub fn histogram(width: usize, height: usize) -> HistogramParams {
        HistogramParams {
            bins: BINS,
            blur: BLUR,
            subsample: histogram::subsample_for(width, height, MAX_SAMPLES),
            columns: COLUMNS,
            rows: ROWS,
            normalize: NORMALIZE,
        }
    }
}

/// `gngmemory`'s.
pub mod gngmemory {
    use super::*;

    /// Growth when required, bounded by the budget: the count is no limit unless asked for.
    pub const GROWTH: Growth = Growth::Gwr {
        fraction: DEFAULT_INSERTION_FRACTION,
    };
    /// MiB.
    pub const MEMORY_BUDGET: u32 = 128;
    // As the properties give them (doubles), and as the network takes them.
    pub const EPSILON_B: f64 = 0.05;
    pub const EPSILON_N: f64 = 0.0006;
    pub const ALPHA: f64 = 0.5;
    pub const DECAY: f64 = 0.995;
    pub const GNG: GngParams = GngParams {
        eps_b: EPSILON_B as f32,
        eps_n: EPSILON_N as f32,
        lambda: 100,
        max_age: 50,
        alpha: ALPHA as f32,
        decay: DECAY as f32,
        max_units: 1_000_000,
    };
    pub const POSE_WEIGHT: f64 = 10.0;
    pub const ORIENTATION_WEIGHT: f64 = 10.0;
    /// 0: the threshold is the calibration's, by the false-alarm rate.
    pub const THRESHOLDS: ThresholdSettings = ThresholdSettings {
        threshold: 0.0,
        false_alarm_rate: 0.01,
        sensitivity: 3.0,
    };
    pub const SEED: u64 = 0;
    /// Strips, cut into cells: the best detection measured (plugin-docs/gngmemory.md); the
    /// paper's is `Scoring::Paper` with one column and one row.
    pub const NEIGHBORS: u32 = 48;
    pub const SHIFT: u32 = 2;
    pub const VERTICAL_SHIFT: u32 = 1;
    /// The light measured within ±15 %: with colorhist's `normalize=memory`, passes 12 %
    /// brighter or darker than the learning are not changes (plugin-docs/colorhist.md).
    pub const LIGHT_TOLERANCE: f64 = 0.15;
    pub const SCORING: Scoring = Scoring::Strips {
        neighbors: NEIGHBORS as usize,
        shift: SHIFT as usize,
        vertical_shift: VERTICAL_SHIFT as usize,
        light_tolerance: LIGHT_TOLERANCE,
    };
    pub const WINDOW: u32 = 6;
    pub const MIN_FRAMES: u32 = 4;
    pub const DECISION: DecisionSettings = DecisionSettings {
        thresholds: THRESHOLDS,
        window: WINDOW,
        min_frames: MIN_FRAMES,
        min_explored: DEFAULT_MIN_EXPLORED,
    };
    /// A few KB a unit, for an event's picture of what was there before.
    pub const THUMBNAILS: bool = true;
    /// ns; 0: the model is written at the end only.
    pub const CHECKPOINT_INTERVAL: u64 = 0;
    /// What most pose sources give for a camera (SLAM, TUM, OpenCV); robots' bodies are
    /// forward-x.
    pub const CAMERA_AXES: CameraAxes = CameraAxes::Optical;
    pub const FIELD_OF_VIEW: f64 = DEFAULT_FIELD_OF_VIEW;

    /// Every frame setting as gngmemory has it unset, for frames `aspect` (height / width)
    /// high.
    pub fn stream(aspect: f64) -> StreamSettings {
        StreamSettings {
            gng: GNG,
            growth: GROWTH,
            budget: MEMORY_BUDGET as usize * (1 << 20),
            pose_weight: POSE_WEIGHT,
            orientation_weight: ORIENTATION_WEIGHT,
            geometry: ViewGeometry::new(CAMERA_AXES, FIELD_OF_VIEW, aspect),
            seed: SEED,
            scoring: SCORING,
            decision: DECISION,
            thumbnails: THUMBNAILS,
            checkpoint_interval: CHECKPOINT_INTERVAL,
            expected_always: false,
        }
    }
}
