// SPDX-License-Identifier: MPL-2.0
// The binning definitions every code path shares: a blurred channel's bin, with or without a
// gain, the bin index of a colour and the strip of a column; and the `Binner` that reproduces
// them exactly with the cheapest integer arithmetic for a given gain.

use super::gain::{GAIN_ONE, Gain, Normalize};

/// The bin of a blurred channel whose window sums to `sum` over `window` pixels.
#[inline]
pub fn channel_bin(sum: u32, window: u32, bins: u32) -> u32 {
    sum * bins / (256 * window)
}

/// The bin of a blurred channel whose window sums to `sum` over `window` pixels, after the
/// values were scaled by `gain` (1/65536ths), clipped to the top bin. A gain of exactly 1 is
/// `channel_bin`; any other is applied through `gain_multiplier`.
#[inline]
pub fn channel_bin_gain(sum: u32, window: u32, bins: u32, gain: Gain) -> u32 {
    if gain == Gain::ONE {
        return channel_bin(sum, window, bins);
    }
    let (mul, shift) = gain_multiplier(window, bins, gain);
    (((sum * u32::from(mul)) >> 16) >> shift).min(bins - 1)
}

/// `channel_bin_gain` as `normalize` bins: with `Normalize::Memory`, a channel at 255 in the
/// whole window stays in the top bin whatever the gain. That gain undoes a change of light
/// since the memory was learnt, and a highlight that the brighter light clipped was, as
/// learnt, at least where the clipped value is: a gain below 1 would move it to a lower bin.
#[inline]
pub fn channel_bin_normalized(
    sum: u32,
    window: u32,
    bins: u32,
    gain: Gain,
    normalize: Normalize,
) -> u32 {
    if normalize == Normalize::Memory && sum == 255 * window {
        return bins - 1;
    }
    channel_bin_gain(sum, window, bins, gain)
}

/// The 16-bit multiplier `m` and shift `k` that bin a channel sum `s` with `gain` as
/// `((s · m) >> 16) >> k`: `m / 2^(16+k)` is `gain · bins / (256 · window · 65536)` rounded,
/// with the largest `k` that keeps `m` within 16 bits (so within 2^-15 of it, about a
/// thousandth of a bin at the largest sum). One vector instruction multiplies 16 such sums.
pub fn gain_multiplier(window: u32, bins: u32, gain: Gain) -> (u16, u32) {
    let d = 256 * u64::from(window) * u64::from(GAIN_ONE);
    let num = u64::from(gain.q16()) * u64::from(bins);
    let rounded = |shift: u32| ((num << (16 + shift)) * 2 + d) / (2 * d);
    let mut shift = 0;
    while shift < 15 && rounded(shift + 1) < 1 << 16 {
        shift += 1;
    }
    (rounded(shift).min(u64::from(u16::MAX)) as u16, shift)
}

/// The index of an (r, g, b) bin triple in a strip's histogram.
#[inline]
pub fn bin_index(r: u32, g: u32, b: u32, bins: u32) -> usize {
    ((r * bins + g) * bins + b) as usize
}

/// The strip of column `x`.
#[inline]
pub fn strip_of(x: usize, width: usize, columns: u32) -> usize {
    x * columns as usize / width
}

/// The columns of strip `k` of `columns` in a frame `width` wide: the x with
/// `strip_of(x) == k`. Strip `columns` starts at `width`.
#[inline]
pub fn strip_columns(k: usize, width: usize, columns: usize) -> std::ops::Range<usize> {
    (k * width).div_ceil(columns)..((k + 1) * width).div_ceil(columns)
}

/// Blurred channel sum → bin (with a gain), as `min((sum · mul) >> shift, top)` when such a
/// pair reproduces `channel_bin_gain` exactly for every possible sum: in 16-bit lanes (the high
/// half of a 16×16-bit product, shifted further) when one fits, as twice the pixels go through
/// a vector instruction, else in 32-bit lanes, else through a table.
#[derive(Clone)]
pub(super) enum Binner {
    // `saturated`: the sum of a window at 255, which bins to `top` (`NOT_SATURATED` when the
    // product already does).
    Multiply16 {
        mul: u16,
        shift: u16,
        top: u16,
        saturated: u16,
    },
    Multiply {
        mul: u32,
        shift: u32,
        top: u32,
    },
    Table(Vec<u16>),
}

/// No channel sum is this large (255 · 49 at most): `Binner::Multiply16` without the rule.
pub(crate) const NOT_SATURATED: u16 = u16::MAX;

/// The bin of channel sum `sum` by `Binner::Multiply16`'s constants, one pixel at a time: the
/// high half of the 16×16-bit product (what one vector multiply gives 16 lanes of), shifted
/// and clipped to `top`; `saturated` bins to `top`.
#[inline(always)]
pub(crate) fn multiply16_bin(sum: u32, mul: u16, shift: u16, top: u16, saturated: u16) -> u16 {
    if sum == u32::from(saturated) {
        return top;
    }
    ((((sum * u32::from(mul)) >> 16) as u16) >> shift).min(top)
}

impl Binner {
    /// The bin of channel sum `sum`.
    #[inline(always)]
    pub(super) fn bin(&self, sum: u32) -> u32 {
        match self {
            &Binner::Multiply16 {
                mul,
                shift,
                top,
                saturated,
            } => u32::from(multiply16_bin(sum, mul, shift, top, saturated)),
            &Binner::Multiply { mul, shift, top } => ((sum * mul) >> shift).min(top),
            Binner::Table(t) => u32::from(t[sum as usize]),
        }
    }

    /// The binner of `channel_bin_normalized`.
    pub(super) fn new(window: u32, bins: u32, gain: Gain, normalize: Normalize) -> Self {
        let max_sum = 255 * window;
        let top = bins - 1;
        if gain != Gain::ONE {
            // The definition of binning with a gain.
            let (mul, shift) = gain_multiplier(window, bins, gain);
            return Binner::Multiply16 {
                mul,
                shift: shift as u16,
                top: top as u16,
                saturated: if gain < Gain::ONE && normalize == Normalize::Memory {
                    max_sum as u16
                } else {
                    NOT_SATURATED
                },
            };
        }
        let exact = |s: u32| channel_bin_gain(s, window, bins, gain);
        let denominator = 256 * u64::from(window) * u64::from(GAIN_ONE);
        for shift in 0..16u32 {
            let mul =
                ((u64::from(gain.q16()) * u64::from(bins)) << (16 + shift)).div_ceil(denominator);
            let Ok(mul) = u16::try_from(mul) else {
                break;
            };
            let bin = |s: u32| (((s * u32::from(mul)) >> 16) >> shift).min(top);
            if (0..=max_sum).all(|s| bin(s) == exact(s)) {
                return Binner::Multiply16 {
                    mul,
                    shift: shift as u16,
                    top: top as u16,
                    saturated: NOT_SATURATED,
                };
            }
        }
        for shift in 0..32u32 {
            let mul = ((u64::from(gain.q16()) * u64::from(bins)) << shift).div_ceil(denominator);
            if mul * u64::from(max_sum) >= 1 << 32 {
                break;
            }
            let mul = mul as u32;
            if (0..=max_sum).all(|s| ((s * mul) >> shift).min(top) == exact(s)) {
                return Binner::Multiply { mul, shift, top };
            }
        }
        Binner::Table((0..=max_sum).map(|s| exact(s) as u16).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::histogram::HistogramParams;
    use crate::histogram::gain::{MAX_GAIN, MIN_GAIN};

    fn bin_with(binner: &Binner, sum: u32) -> u32 {
        binner.bin(sum)
    }

    #[test]
    fn binner_reproduces_the_channel_bin_and_uses_16_bit_lanes_for_the_defaults() {
        for bins in [2, 7, 10, 16, 32] {
            for blur in 0..=3u32 {
                let window = (2 * blur + 1).pow(2);
                for (gain, normalize) in [MIN_GAIN, GAIN_ONE * 9 / 10, GAIN_ONE, 77_777, MAX_GAIN]
                    .into_iter()
                    .map(|q| Gain::from_q16(q).unwrap())
                    .flat_map(|g| Normalize::ALL.map(|n| (g, n)))
                {
                    let binner = Binner::new(window, bins, gain, normalize);
                    for sum in 0..=255 * window {
                        // Within a thousandth of a bin of the exact scaling ...
                        let exact = f64::from(sum) * gain.to_f64() * f64::from(bins)
                            / (256.0 * f64::from(window));
                        let clipped = exact.min(f64::from(bins) - 0.5);
                        let got = f64::from(channel_bin_gain(sum, window, bins, gain));
                        assert!(
                            got <= clipped + 1e-3 && got > clipped - 1.0 - 1e-3,
                            "bins {bins} window {window} gain {gain} sum {sum}: {got} for {exact}"
                        );
                        // ... but for a saturated window following the memory's light.
                        let want = channel_bin_normalized(sum, window, bins, gain, normalize);
                        if normalize == Normalize::Memory && sum == 255 * window {
                            assert_eq!(want, bins - 1);
                        } else {
                            assert_eq!(want, channel_bin_gain(sum, window, bins, gain));
                        }
                        assert_eq!(
                            bin_with(&binner, sum),
                            want,
                            "bins {bins} window {window} gain {gain} sum {sum} {normalize}"
                        );
                    }
                }
            }
        }
        // The speed of colorhist's defaults rests on this path, with and without a gain.
        let p = HistogramParams::default();
        for gain in (MIN_GAIN..=MAX_GAIN).step_by(997).chain([GAIN_ONE, 72_803]) {
            let gain = Gain::from_q16(gain).unwrap();
            for normalize in Normalize::ALL {
                let binner = Binner::new(p.window(), p.bins, gain, normalize);
                assert!(matches!(binner, Binner::Multiply16 { .. }), "gain {gain}");
            }
        }
    }
}
