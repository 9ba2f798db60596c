// SPDX-License-Identifier: MPL-2.0
// How the memory grows (`growth`). The paper's GNG inserts a unit every λ frames, which on a
// video seen once starves the memory (a few dozen units for a walk of thousands of frames,
// plugin-docs/gngmemory.md) and keeps growing on a walk it has already learnt. Grow-When-Required (`gng::Gng::learn_gwr`) inserts a unit where a
// frame lies further than an insertion threshold from the units that match it, and none on a
// revisit.
//
// The threshold is set from each frame itself, so that it fits any footage: a frame is new
// when its distance from its best unit exceeds `fraction` of its own length (the norm of its
// histogram features). Histogram features are shares of the frame, so that length is the same
// at any resolution, and a fraction of it means the same change of colour content in any room.
// (A threshold scaled by the footage's change of view between consecutive frames was tried:
// it fitted one room and starved another, where frames change faster, of units.)

/// How the memory grows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Growth {
    /// The paper: Fritzke's GNG, a unit every λ frames while below `max-units`.
    Gng,
    /// Grow when required: a unit where a frame is further than `fraction` of its own length
    /// from its best unit.
    Gwr { fraction: f32 },
}

/// The default fraction of a frame's length beyond which it is new.
pub const DEFAULT_INSERTION_FRACTION: f32 = 0.5;

impl Growth {
    /// The insertion distance for a frame whose histogram features have squared length
    /// `norm2`, with GWR.
    pub fn insertion_distance(&self, norm2: f32) -> Option<f32> {
        match *self {
            Growth::Gng => None,
            Growth::Gwr { fraction } => Some(fraction * norm2.max(0.0).sqrt()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_threshold_is_a_fraction_of_the_frames_length() {
        let g = Growth::Gwr { fraction: 0.5 };
        assert_eq!(g.insertion_distance(16.0), Some(2.0));
        assert_eq!(Growth::Gng.insertion_distance(16.0), None);
    }
}
