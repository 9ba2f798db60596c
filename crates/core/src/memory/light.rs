// SPDX-License-Identifier: MPL-2.0
// The light of a frame relative to the memory (`light-tolerance`), one idea in two modes that
// say which way the frame's light is undone:
// - `LightMode::Upstream`: colorhist binned the frame with a gain (`normalize=memory`) that the
//   memory asked for; the memory probes the light the frame still shows (`probe_offset`, on
//   its strip matches relit a few steps either way) and follows the scene's light, unquantised
//   (`LightTracker::follow`), so that the next gain asked for undoes it.
// - `LightMode::Relight`: the frame was binned as it is; its light is estimated as a ratio of
//   mean brightness to its matches' (`light_ratio`), smoothed and held to steps of 1 %
//   (`LightTracker::update`), and the memory's strips are relit to it (`relight`).

use crate::histogram::Gain;

/// How the frames' light is undone.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightMode {
    /// Not at all (`light-tolerance` 0, or the paper's scoring).
    Off,
    /// Upstream: the frame was binned with this gain, asked for by the memory.
    Upstream { gain: Gain },
    /// By relighting the memory's strips to the frame's light.
    Relight,
}

/// The memory is relit in steps of 1 %.
pub const LIGHT_STEP: f64 = 0.01;
/// The share of a new frame in the smoothed light ratio: light drifts over many frames, while
/// a frame's own estimate moves with what is in view.
pub const LIGHT_SMOOTHING: f64 = 0.2;
/// The same share when the frames are brought back to the memory's light upstream: each
/// frame's measure is then made near its true light, where it is exact to about 1 %.
pub const FOLLOW_SMOOTHING: f64 = 0.5;
/// The light is probed this many steps (`LIGHT_STEP`) either side of the frame's.
pub const PROBE_STEPS: i32 = 2;
/// Differences of probed sums below this are no evidence either way (a frame just as learnt).
const FLAT: f64 = 1e-4;

/// The light ratio of the frames to the memory, smoothed over frames, and the step the
/// memory is relit to: the step moves only when the smoothed ratio is three quarters of a
/// step away, so a ratio between two steps does not flip between them (and their caches)
/// frame by frame.
#[derive(Clone, Copy, Debug, Default)]
pub struct LightTracker {
    smoothed: Option<f64>,
    step: i32,
}

impl LightTracker {
    /// Takes a frame's light as measured through the gain it was binned with; returns the
    /// smoothed light, unquantised (colorhist bins with any gain as cheaply as another).
    pub fn follow(&mut self, light: f64) -> f64 {
        let smoothed = match self.smoothed {
            Some(s) => s + FOLLOW_SMOOTHING * (light - s),
            None => light,
        };
        self.smoothed = Some(smoothed);
        smoothed
    }

    /// Takes a frame's ratio; returns the light to relight the memory to.
    pub fn update(&mut self, ratio: f64) -> f64 {
        let smoothed = match self.smoothed {
            Some(s) => s + LIGHT_SMOOTHING * (ratio - s),
            None => ratio,
        };
        self.smoothed = Some(smoothed);
        let at = |step: i32| 1.0 + f64::from(step) * LIGHT_STEP;
        if (smoothed - at(self.step)).abs() > 0.75 * LIGHT_STEP {
            self.step = ((smoothed - 1.0) / LIGHT_STEP).round() as i32;
        }
        at(self.step)
    }
}

/// The light step of a light (1 + step · `LIGHT_STEP`).
pub fn step_of(light: f64) -> i32 {
    ((light - 1.0) / LIGHT_STEP).round() as i32
}

/// The light of a step.
pub fn light_of(step: i32) -> f64 {
    1.0 + f64::from(step) * LIGHT_STEP
}

/// Where a parabola through the sums of the strips' scores probed `PROBE_STEPS` darker, as
/// they are and `PROBE_STEPS` brighter has its lowest point, as a light (within ±`PROBE_STEPS`
/// steps of 1); an edge when the sums fall that way, 1 when they are flat.
pub fn probe_offset([down, here, up]: [f64; 3]) -> f64 {
    let curvature = down - 2.0 * here + up;
    let offset = if curvature > FLAT {
        (0.5 * (down - up) / curvature).clamp(-1.0, 1.0)
    } else if down < here.min(up) - FLAT {
        -1.0
    } else if up < here.min(down) - FLAT {
        1.0
    } else {
        0.0
    };
    1.0 + offset * f64::from(PROBE_STEPS) * LIGHT_STEP
}

/// The light of a frame relative to its strips' best matches (`matched`, one distribution a
/// strip): the mean brightness of its strips (from the bins' centres) over theirs, within
/// 1 ± `tolerance`.
pub fn light_ratio(counts: &[u32], matched: &[f64], bins: usize, tolerance: f64) -> f64 {
    let n = bins * bins * bins;
    let bright: Vec<f64> = (0..n)
        .map(|i| (((i / (bins * bins)) + (i / bins) % bins + i % bins) as f64 + 1.5) / bins as f64)
        .collect();
    let (mut frame, mut memory, mut total) = (0.0, 0.0, 0.0);
    for (strip, e) in counts.chunks_exact(n).zip(matched.chunks_exact(n)) {
        let c: f64 = strip.iter().map(|&c| f64::from(c)).sum();
        frame += strip
            .iter()
            .zip(&bright)
            .map(|(&c, &b)| f64::from(c) * b)
            .sum::<f64>();
        memory += c * e.iter().zip(&bright).map(|(&p, &b)| p * b).sum::<f64>();
        total += c;
    }
    if total == 0.0 || memory <= 0.0 {
        return 1.0;
    }
    (frame / memory).clamp(1.0 - tolerance, 1.0 + tolerance)
}

/// How light moves one channel's values between its bins: per source bin i, the bins its
/// scaled interval [i·light, (i+1)·light) falls in and the share of it in each, assuming the
/// values spread evenly within a bin; what passes the top is kept in the top bin.
struct Transfer {
    shares: Vec<(usize, f64)>,
    starts: Vec<usize>,
}

impl Transfer {
    fn new(bins: usize, light: f64) -> Self {
        let mut shares = Vec::with_capacity(3 * bins);
        let mut starts = Vec::with_capacity(bins + 1);
        for i in 0..bins {
            starts.push(shares.len());
            let (lo, hi) = (i as f64 * light, (i + 1) as f64 * light);
            let mut j = lo.floor() as usize;
            while (j as f64) < hi && j < bins {
                let overlap = hi.min((j + 1) as f64) - lo.max(j as f64);
                if overlap > 0.0 {
                    shares.push((j, overlap / (hi - lo)));
                }
                j += 1;
            }
            if hi > bins as f64 {
                let past = (hi - lo.max(bins as f64)) / (hi - lo);
                match shares[starts[i]..].last_mut() {
                    Some((j, f)) if *j == bins - 1 => *f += past,
                    _ => shares.push((bins - 1, past)),
                }
            }
        }
        starts.push(shares.len());
        Transfer { shares, starts }
    }

    fn of(&self, i: usize) -> &[(usize, f64)] {
        &self.shares[self.starts[i]..self.starts[i + 1]]
    }
}

/// The distribution over bins³ colour bins that `e` becomes when every channel value is
/// multiplied by `light` (`Transfer`).
pub fn relight(e: &[f64], bins: usize, light: f64, out: &mut Vec<f64>) {
    out.clear();
    out.extend_from_slice(e);
    if light == 1.0 {
        return;
    }
    let transfer = Transfer::new(bins, light);
    let mut from = out.clone();
    for stride in [bins * bins, bins, 1] {
        out.iter_mut().for_each(|o| *o = 0.0);
        for (i, &m) in from.iter().enumerate() {
            if m == 0.0 {
                continue;
            }
            let c = (i / stride) % bins;
            let base = i - c * stride;
            for &(j, f) in transfer.of(c) {
                out[base + j * stride] += f * m;
            }
        }
        std::mem::swap(&mut from, out);
    }
    std::mem::swap(&mut from, out);
}

/// `relight` of a distribution held sparse, as (bin, mass) pairs, added into `acc` (bins³
/// long): each bin it adds to that held zero is pushed on `touched`. A colour moves to at most
/// a few bins a channel, so this costs in the bins held, not in bins³; the masses are the
/// dense `relight`'s, summed in another order.
pub fn relight_sparse(
    entries: impl Iterator<Item = (usize, f64)>,
    bins: usize,
    light: f64,
    acc: &mut [f64],
    touched: &mut Vec<usize>,
) {
    // A share that underflows to nothing adds nothing: pushed, its bin would be pushed again
    // by the next share to reach it.
    let mut add = |i: usize, m: f64| {
        if m > 0.0 {
            if acc[i] == 0.0 {
                touched.push(i);
            }
            acc[i] += m;
        }
    };
    if light == 1.0 {
        entries.for_each(|(i, m)| add(i, m));
        return;
    }
    let transfer = Transfer::new(bins, light);
    for (i, m) in entries.filter(|&(_, m)| m > 0.0) {
        let (r, g, b) = (i / (bins * bins), (i / bins) % bins, i % bins);
        for &(jr, fr) in transfer.of(r) {
            for &(jg, fg) in transfer.of(g) {
                let (at, mrg) = ((jr * bins + jg) * bins, m * fr * fg);
                for &(jb, fb) in transfer.of(b) {
                    add(at + jb, mrg * fb);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relighting_moves_mass_up_or_down_a_bin_and_keeps_it() {
        let bins = 4;
        let mut e = vec![0.0; bins * bins * bins];
        // All in bin (1, 2, 3): the top bin in blue.
        e[(bins + 2) * bins + 3] = 1.0;
        let mut out = Vec::new();
        relight(&e, bins, 1.0, &mut out);
        assert_eq!(out, e);
        // 10 % more light: [1, 2) becomes [1.1, 2.2) → 9/11 stay in 1, 2/11 go to 2; [2, 3) →
        // [2.2, 3.3): 8/11 in 2, 3/11 in 3; blue stays in the top bin.
        relight(&e, bins, 1.1, &mut out);
        let at = |r: usize, g: usize, b: usize| out[(r * bins + g) * bins + b];
        assert!((at(1, 2, 3) - 9.0 / 11.0 * 8.0 / 11.0).abs() < 1e-12);
        assert!((at(2, 3, 3) - 2.0 / 11.0 * 3.0 / 11.0).abs() < 1e-12);
        assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        // Less light moves it down, and nothing below bin 0 is lost.
        relight(&e, bins, 0.8, &mut out);
        assert!(out[(bins + 1) * bins + 2] > 0.0);
        assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_sparse_relighting_is_the_dense_one() {
        let bins = 5;
        let n = bins * bins * bins;
        // A few colours, two at the top of a channel, one at the bottom.
        let held = [
            (0, 0.1),
            (7, 0.25),
            (31, 0.05),
            (62, 0.3),
            (124, 0.2),
            (99, 0.1),
        ];
        let mut e = vec![0.0; n];
        held.iter().for_each(|&(i, m)| e[i] = m);
        for light in [1.0, 1.03, 1.2, 0.97, 0.8] {
            let mut dense = Vec::new();
            relight(&e, bins, light, &mut dense);
            let mut acc = vec![0.0; n];
            let mut touched = Vec::new();
            relight_sparse(held.iter().copied(), bins, light, &mut acc, &mut touched);
            for i in 0..n {
                assert!((acc[i] - dense[i]).abs() < 1e-15, "light {light} bin {i}");
                assert_eq!(
                    touched.contains(&i),
                    dense[i] > 0.0,
                    "light {light} bin {i}"
                );
            }
            let mut sorted = touched.clone();
            sorted.sort_unstable();
            sorted.dedup();
            assert_eq!(sorted.len(), touched.len(), "each bin pushed once");
        }
    }

    #[test]
    fn the_light_step_moves_only_past_three_quarters_of_a_step() {
        let mut t = LightTracker::default();
        // The first frame sets the level at once.
        assert_eq!(t.update(1.021), 1.02);
        // A ratio half-way between two steps does not flip the step.
        for _ in 0..50 {
            assert_eq!(t.update(1.025), 1.02);
        }
        // A drift to 1.04 gets there, smoothed over a few frames, a step at a time.
        let lights: Vec<f64> = (0..30).map(|_| t.update(1.04)).collect();
        assert!(lights.windows(2).all(|w| w[1] >= w[0]), "{lights:?}");
        assert!(lights[0] < 1.04 - 1e-9, "{lights:?}");
        assert!((lights[29] - 1.04).abs() < 1e-12, "{lights:?}");
    }

    #[test]
    fn the_probe_finds_the_lowest_point_of_its_parabola() {
        // Scores lowest one step brighter: a parabola through (−2, 9), (0, 1), (2, 1).
        let l = probe_offset([9.0, 1.0, 1.0]);
        assert!((l - 1.01).abs() < 1e-12, "{l}");
        assert_eq!(probe_offset([1.0, 1.0, 1.0]), 1.0);
        // Falling all the way: the edge of the probe.
        assert!((probe_offset([3.0, 2.0, 1.0]) - 1.02).abs() < 1e-12);
        assert_eq!(step_of(light_of(-3)), -3);
    }
}
