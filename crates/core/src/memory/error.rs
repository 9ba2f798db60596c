// SPDX-License-Identifier: MPL-2.0
// Why the memory could not learn or assess a frame. The borders (pose files, metas, model
// files) refuse what would lead here; these are what is left for the core, which takes any
// value: an error, never a panic nor a frame skipped without a word.

use crate::gng::StepError;

/// Why a frame could not be learnt or assessed. The memory is left as it was.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// A feature of the frame is NaN or infinite: a pose beyond what the weights can scale
    /// in 32-bit floats.
    FeaturesNotFinite,
    /// No unit (or only one) is at a finite distance from the frame's features.
    NoFiniteDistance,
    /// The frame's score came out NaN or infinite.
    ScoreNotFinite,
}

impl From<StepError> for FrameError {
    fn from(e: StepError) -> Self {
        match e {
            StepError::InputNotFinite => FrameError::FeaturesNotFinite,
            StepError::NoFiniteDistance => FrameError::NoFiniteDistance,
        }
    }
}

impl std::fmt::Display for FrameError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FrameError::FeaturesNotFinite => {
                "its features are not finite (a pose too far out for the pose weights)"
            }
            FrameError::NoFiniteDistance => {
                "no unit of the memory is at a finite distance from it (the memory's \
                 weights or the frame's features are out of range)"
            }
            FrameError::ScoreNotFinite => "its score is not finite",
        })
    }
}

impl std::error::Error for FrameError {}
