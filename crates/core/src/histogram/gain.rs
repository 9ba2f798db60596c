// SPDX-License-Identifier: MPL-2.0
// The gain a frame's values are scaled by before binning (`normalize`), against changes of
// light: one type, `Gain`, 1/65536ths inside (what the integer binning multiplies by), f64 at
// the edges (events, metas, the memory). The light the memory measures is its inverse: a frame
// whose light is 1.1 times the memory's is binned with gain 1/1.1 (`Gain::undoing`). With
// `normalize=gain` the gain brings the frame's mean brightness to `GAIN_TARGET`; with
// `normalize=memory` it is the one asked for.

use std::fmt;

use super::HistogramError;

/// A gain of 1, in 1/65536ths.
pub(crate) const GAIN_ONE: u32 = 1 << 16;
/// The brightness (mean of R, G, B, 0–255, over the middle half of the pixels) that
/// `normalize = gain` scales every frame to.
pub const GAIN_TARGET: u32 = 128;
// The gain is held within 1/4 … 4: a black frame is not stretched to grey.
pub(crate) const MIN_GAIN: u32 = GAIN_ONE / 4;
pub(crate) const MAX_GAIN: u32 = GAIN_ONE * 4;

/// A gain, within 1/4 … 4, held as 1/65536ths.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Gain(u32);

impl Gain {
    pub const ONE: Gain = Gain(GAIN_ONE);
    pub const MIN: Gain = Gain(MIN_GAIN);
    pub const MAX: Gain = Gain(MAX_GAIN);

    /// A gain of `q16` 1/65536ths, when it is within `MIN..=MAX`.
    pub fn from_q16(q16: u32) -> Result<Gain, HistogramError> {
        if (MIN_GAIN..=MAX_GAIN).contains(&q16) {
            Ok(Gain(q16))
        } else {
            Err(HistogramError::Gain(q16))
        }
    }

    /// The gain nearest `q16` 1/65536ths within `MIN..=MAX`.
    pub fn clamped_q16(q16: u32) -> Gain {
        Gain(q16.clamp(MIN_GAIN, MAX_GAIN))
    }

    /// The gain `g`, to the nearest 1/65536th, when it is within `MIN..=MAX`.
    pub fn from_f64(g: f64) -> Result<Gain, HistogramError> {
        let q = (g * f64::from(GAIN_ONE)).round();
        if q.is_finite() && q >= f64::from(MIN_GAIN) && q <= f64::from(MAX_GAIN) {
            Ok(Gain(q as u32))
        } else {
            Err(HistogramError::Gain(
                q.clamp(0.0, f64::from(u32::MAX)) as u32
            ))
        }
    }

    /// The gain nearest `g` within `MIN..=MAX` (1 for a NaN).
    pub fn nearest(g: f64) -> Gain {
        if g.is_nan() {
            return Gain::ONE;
        }
        let q = (g * f64::from(GAIN_ONE)).round();
        Gain(q.clamp(f64::from(MIN_GAIN), f64::from(MAX_GAIN)) as u32)
    }

    /// The gain that brings a frame of `light` (relative to the memory's) back to the memory's.
    pub fn undoing(light: f64) -> Gain {
        Gain::nearest(1.0 / light)
    }

    /// In 1/65536ths.
    pub fn q16(self) -> u32 {
        self.0
    }

    pub fn to_f64(self) -> f64 {
        f64::from(self.0) / f64::from(GAIN_ONE)
    }
}

impl fmt::Display for Gain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:.4}", self.to_f64())
    }
}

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

/// The gain for `n` sampled pixels whose R + G + B add up to `rgb_sum`: the one that brings
/// their mean to `GAIN_TARGET`, to the nearest 1/65536th.
pub fn gain_for_sum(rgb_sum: u64, n: u64) -> Gain {
    if rgb_sum == 0 {
        return Gain::MAX;
    }
    let num = 3 * u128::from(GAIN_TARGET) * u128::from(GAIN_ONE) * u128::from(n);
    let gain = (2 * num + u128::from(rgb_sum)) / (2 * u128::from(rgb_sum));
    Gain(gain.clamp(u128::from(MIN_GAIN), u128::from(MAX_GAIN)) as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_gain_is_one_number_in_range_whichever_way_it_comes_in() {
        assert_eq!(Gain::from_f64(1.0).unwrap(), Gain::ONE);
        assert_eq!(Gain::from_q16(GAIN_ONE / 2).unwrap().to_f64(), 0.5);
        assert!(Gain::from_f64(5.0).is_err() && Gain::from_f64(f64::NAN).is_err());
        assert!(Gain::from_q16(MAX_GAIN + 1).is_err());
        assert_eq!(Gain::nearest(100.0), Gain::MAX);
        assert_eq!(Gain::nearest(f64::NAN), Gain::ONE);
        assert_eq!(Gain::clamped_q16(0), Gain::MIN);
        // A frame 10 % brighter than the memory is binned with 1/1.1.
        assert!((Gain::undoing(1.1).to_f64() - 1.0 / 1.1).abs() < 1e-5);
        assert_eq!(
            Gain::from_f64(Gain::from_q16(77_777).unwrap().to_f64())
                .unwrap()
                .q16(),
            77_777
        );
    }
}
