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

/// A channel's balance is held within `1 / MAX_BALANCE … MAX_BALANCE`: a lamp 1,000 K warmer
/// than the learnt light (5,500 to 4,500 K, a blackbody's radiance at 610, 550 and 465 nm)
/// needs about 0.88, 0.97 and 1.17.
pub const MAX_BALANCE: f64 = 4.0 / 3.0;

/// The white balance on top of the gain with `normalize=memory`: a factor for each of R, G
/// and B, their product 1, that undoes a change of the light's colour since the memory was
/// learnt (a lamp of another colour temperature, a camera's automatic white balance) as the
/// gain undoes a change of its brightness. Channel c is binned with gain · factor c. Held as
/// 1/65536ths, each within `1 / MAX_BALANCE … MAX_BALANCE`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Balance([u32; 3]);

impl Default for Balance {
    fn default() -> Self {
        Balance::ONE
    }
}

impl Balance {
    /// No balance: every channel as the gain scales it.
    pub const ONE: Balance = Balance([GAIN_ONE; 3]);

    /// The balance nearest `factors` (R, G, B): scaled so that their product is 1, each held
    /// within its limits with the product still 1 (so `from_f64`, as a meta's reader, takes
    /// it back); `ONE` for factors that are not finite and positive.
    pub fn nearest(factors: [f64; 3]) -> Balance {
        if !factors.iter().all(|f| f.is_finite() && *f > 0.0) {
            return Balance::ONE;
        }
        // In logarithms: the shift s for which the factors, each held within ±limit, sum to
        // zero. The held sum falls as s grows, so halving the interval finds it.
        let logs = factors.map(f64::ln);
        let limit = MAX_BALANCE.ln();
        let held = |s: f64| logs.map(|l| (l - s).clamp(-limit, limit));
        let (mut lo, mut hi) = (
            logs.iter().copied().fold(f64::INFINITY, f64::min) - limit,
            logs.iter().copied().fold(f64::NEG_INFINITY, f64::max) + limit,
        );
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if held(mid).iter().sum::<f64>() > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Balance(held(0.5 * (lo + hi)).map(|l| (l.exp() * f64::from(GAIN_ONE)).round() as u32))
    }

    /// The balance of `factors` exactly, to the nearest 1/65536th, when each is within its
    /// limits and their product is 1 within a thousandth (as a meta or an event carries them).
    /// The limits are checked on the rounded factors, so that what is accepted, written out
    /// with `to_f64`, is accepted again: a product of 1.0009997 rounds to 1.0010071.
    /// (A cast saturates: a factor far out, negative or NaN rounds to one the checks refuse.)
    pub fn from_f64(factors: [f64; 3]) -> Option<Balance> {
        let balance = Balance(factors.map(|f| (f * f64::from(GAIN_ONE)).round() as u32));
        let rounded = balance.to_f64();
        let within = |f: &f64| (1.0 / MAX_BALANCE - 1e-9..=MAX_BALANCE + 1e-9).contains(f);
        let product: f64 = rounded.iter().product();
        (rounded.iter().all(within) && (product - 1.0).abs() <= 1e-3).then_some(balance)
    }

    /// The factors, R, G, B.
    pub fn to_f64(self) -> [f64; 3] {
        self.0.map(|q| f64::from(q) / f64::from(GAIN_ONE))
    }

    /// What each channel is binned with under `gain`: gain · factor, held within the gain's
    /// limits. `ONE` gives `gain` itself in each.
    pub fn channel_gains(self, gain: Gain) -> [Gain; 3] {
        if self == Balance::ONE {
            return [gain; 3];
        }
        self.0.map(|q| {
            Gain::clamped_q16(
                ((u64::from(gain.q16()) * u64::from(q) + u64::from(GAIN_ONE / 2)) >> 16) as u32,
            )
        })
    }
}

impl fmt::Display for Balance {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let [r, g, b] = self.to_f64();
        write!(f, "{r:.4}, {g:.4}, {b:.4}")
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
    fn a_balance_keeps_its_product_at_one_and_its_factors_within_limits() {
        assert_eq!(Balance::nearest([1.0, 1.0, 1.0]), Balance::ONE);
        assert_eq!(Balance::nearest([2.0, 2.0, 2.0]), Balance::ONE);
        assert_eq!(Balance::nearest([f64::NAN, 1.0, 1.0]), Balance::ONE);
        assert_eq!(Balance::nearest([0.0, 1.0, 1.0]), Balance::ONE);
        let [r, g, b] = Balance::nearest([0.9, 1.0, 1.2]).to_f64();
        assert!((r * g * b - 1.0).abs() < 1e-4, "{r} {g} {b}");
        assert!(r < g && g < b);
        let [r, _, b] = Balance::nearest([0.1, 1.0, 10.0]).to_f64();
        assert!(
            (r - 0.75).abs() < 1e-4 && (b - MAX_BALANCE).abs() < 1e-4,
            "{r} {b}"
        );
        // Held at a limit, the others still make a product of 1: what a meta records of it
        // reads back.
        for factors in [
            [0.1, 1.0, 1.0],
            [1.0, 1.0, 50.0],
            [0.5, 3.0, 1.0],
            [1e-9, 1e9, 1.0],
        ] {
            let held = Balance::nearest(factors);
            let f = held.to_f64();
            assert!(
                (f.iter().product::<f64>() - 1.0).abs() < 1e-4,
                "{factors:?}: {f:?}"
            );
            assert!(
                f.iter()
                    .all(|&x| (0.75 - 1e-4..=MAX_BALANCE + 1e-4).contains(&x)),
                "{factors:?}: {f:?}"
            );
            assert_eq!(Balance::from_f64(f), Some(held), "{factors:?}");
        }
        let balance = Balance::nearest([0.95, 1.0, 1.05]);
        assert_eq!(Balance::from_f64(balance.to_f64()), Some(balance));
        assert_eq!(Balance::from_f64([1.0, 1.0, 1.1]), None);
        assert_eq!(Balance::from_f64([0.5, 1.0, 2.0]), None);
        assert_eq!(Balance::from_f64([f64::INFINITY, 1.0, 0.0]), None);
        assert_eq!(Balance::from_f64([f64::NAN, 1.0, 1.0]), None);
        assert_eq!(Balance::from_f64([-1.0, -1.0, 1.0]), None);
        assert_eq!(Balance::from_f64([1e30, 1e-30, 1.0]), None);
        // Accepted before rounding, refused after: what is accepted reads back.
        assert_eq!(Balance::from_f64([1.0009997, 1.0, 1.0]), None);
        for factors in [
            [1.000991, 1.0, 1.0],
            [0.999001, 1.0, 1.0],
            [0.75, 1.0, 4.0 / 3.0],
        ] {
            let b = Balance::from_f64(factors).unwrap();
            assert_eq!(Balance::from_f64(b.to_f64()), Some(b), "{factors:?}");
        }
        // Each channel's gain: the gain times its factor.
        let gains = balance.channel_gains(Gain::from_f64(1.1).unwrap());
        for (g, f) in gains.iter().zip(balance.to_f64()) {
            assert!((g.to_f64() - 1.1 * f).abs() < 1e-4);
        }
        assert_eq!(Balance::ONE.channel_gains(Gain::MAX), [Gain::MAX; 3]);
    }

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
