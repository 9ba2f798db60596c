// SPDX-License-Identifier: MPL-2.0
// The gain a frame's values are scaled by before binning (`normalize`), against changes of
// light: in 1/65536ths (`GAIN_ONE` is 1). With `normalize=gain` it brings the frame's mean
// brightness to `GAIN_TARGET`; with `normalize=memory` it is the one asked for, the inverse of
// the light the memory downstream measured (a frame of light 1.1 is binned with gain 1/1.1).

use std::fmt;

use super::HistogramError;

/// A gain of 1, in the 1/65536ths gains are expressed in.
pub const GAIN_ONE: u32 = 1 << 16;
/// The brightness (mean of R, G, B, 0–255, over the middle half of the pixels) that
/// `normalize = gain` scales every frame to.
pub const GAIN_TARGET: u32 = 128;
/// The gain is held within 1/4 … 4: a black frame is not stretched to grey.
pub const MIN_GAIN: u32 = GAIN_ONE / 4;
pub const MAX_GAIN: u32 = GAIN_ONE * 4;
/// The mean brightness is taken over at least this many pixels when the frame has them.
pub const GAIN_SAMPLES: usize = 8000;

/// How a frame's values are scaled before binning, against changes of light.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Normalize {
    /// The paper: the values as they are.
    #[default]
    None,
    /// One gain a frame, so that the mean brightness of its middle half is `GAIN_TARGET`.
    Gain,
    /// The gain asked for (`Histogrammer::set_requested_gain`, from a memory downstream): the
    /// one that brings the frame back to the light the memory was learnt in; 1 until asked.
    Memory,
}

impl Normalize {
    pub const ALL: [Normalize; 3] = [Normalize::None, Normalize::Gain, Normalize::Memory];

    /// The name used in metas, model files' messages and properties.
    pub fn nick(self) -> &'static str {
        match self {
            Normalize::None => "none",
            Normalize::Gain => "gain",
            Normalize::Memory => "memory",
        }
    }

    pub fn from_nick(nick: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|n| n.nick() == nick)
    }

    /// The code stored in model files.
    pub fn code(self) -> u32 {
        match self {
            Normalize::None => 0,
            Normalize::Gain => 1,
            Normalize::Memory => 2,
        }
    }

    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|n| n.code() == code)
    }

    /// Whether histograms taken with `self` and with `other` bin the same light alike: `memory`
    /// bins as `none` until a memory asks for a gain, and then only to undo a change of light.
    pub fn compatible(self, other: Normalize) -> bool {
        let scale = |n: Normalize| if n == Normalize::Gain { 1 } else { 0 };
        scale(self) == scale(other)
    }
}

impl fmt::Display for Normalize {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.nick())
    }
}

/// `gain` when it is within `MIN_GAIN..=MAX_GAIN`, else the error that says so.
pub fn check_gain(gain: u32) -> Result<u32, HistogramError> {
    if (MIN_GAIN..=MAX_GAIN).contains(&gain) {
        Ok(gain)
    } else {
        Err(HistogramError::Gain(gain))
    }
}

/// The spacing of the pixels (in both directions, of the source frame) that the mean
/// brightness is taken over: the coarsest of 16, 8, 4, 2 that still leaves `GAIN_SAMPLES`
/// pixels (1080p: every 16th, 8160 pixels), else every pixel.
pub fn gain_grid(width: usize, height: usize) -> usize {
    [16, 8, 4, 2]
        .into_iter()
        .find(|&g| width.div_ceil(g) * height.div_ceil(g) >= GAIN_SAMPLES)
        .unwrap_or(1)
}

/// Of values counted per level (`levels[v]` values equal to v), ranked from 0: the sum of the
/// values ranked ⌊n/4⌋ up to (not including) max(⌊3n/4⌋, ⌊n/4⌋ + 1), and how many those are.
/// The mean of the middle half: a picture or a window entering the view moves it less than the
/// mean.
pub fn interquartile(levels: &[u32]) -> (u64, u64) {
    let n: u64 = levels.iter().map(|&c| u64::from(c)).sum();
    let lo = n / 4;
    let hi = (3 * n / 4).max(lo + 1).min(n);
    let (mut seen, mut sum, mut count) = (0u64, 0u64, 0u64);
    for (level, &c) in levels.iter().enumerate() {
        let c = u64::from(c);
        let (a, b) = (seen.max(lo), (seen + c).min(hi));
        if b > a {
            sum += level as u64 * (b - a);
            count += b - a;
        }
        seen += c;
    }
    (sum, count)
}

/// The gain (in 1/65536ths) for `n` sampled pixels whose R + G + B add up to `rgb_sum`.
pub fn gain_for_sum(rgb_sum: u64, n: u64) -> u32 {
    if rgb_sum == 0 {
        return MAX_GAIN;
    }
    let num = 3 * u128::from(GAIN_TARGET) * u128::from(GAIN_ONE) * u128::from(n);
    let gain = (2 * num + u128::from(rgb_sum)) / (2 * u128::from(rgb_sum));
    gain.clamp(u128::from(MIN_GAIN), u128::from(MAX_GAIN)) as u32
}
