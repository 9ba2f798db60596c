// SPDX-License-Identifier: MPL-2.0
// Strip scoring (`scoring=strips`): each vertical strip of a frame against strips k − shift …
// k + shift of the candidate units, by the KL divergence with the smoothing shared among the
// strips; a strip keeps its best match.
//
// A unit's strips are sparse, so a comparison runs over the unit strip's stored bins only. With
// q_i = (e_i·N + α)/(N + nα) for the unit's distribution e (N the pixels a strip is assumed to
// hold, n its bins, α the smoothing), ln q_i is L0 = ln(α/(N + nα)) for a bin the unit does not
// hold and L0 + δ_i with δ_i = ln(1 + e_i·N/α) for one it does, so for a frame strip of counts c
// (total T = Σc + nα, p_i = (c_i + α)/T):
//     D(p‖q) = Σ p ln p − L0 − (Σ_held c_i·δ_i + α·Σ_held δ_i) / T.
// The δ of the units met are cached (`StripCache`), and so are strips relit to a light
// (`RelitCache`).

use std::collections::HashMap;

use super::Memory;
use super::features::{feature_mass, for_nonzero, normalise};
use super::light::{light_of, relight};
use super::units::Units;

/// The best match of one strip of a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StripMatch {
    /// D(strip ‖ matched strip).
    pub score: f64,
    /// The unit matched.
    pub unit: usize,
    /// Which of the unit's strips: the frame's strip plus the shift.
    pub strip: usize,
    /// The light the unit's strip was relit to for the match (1 = as learnt).
    pub light: f64,
}

/// The frame's strip whose match scores worst, when there are strips.
pub fn worst_strip(scores: impl IntoIterator<Item = f64>) -> Option<usize> {
    scores
        .into_iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(k, _)| k)
}

/// The distribution of strip `k` of `unit` (sums to 1; uniform for an empty strip) into `out`
/// (bins³ long).
pub fn strip_distribution(units: &Units, unit: usize, k: usize, out: &mut [f64]) {
    out.fill(0.0);
    let mut total = 0.0;
    for (i, f) in units.strip(unit, k).entries() {
        let m = feature_mass(f);
        out[i] = m;
        total += m;
    }
    normalise(out, total);
}

/// How the strips of a frame are compared: the smoothing α and the pixels N a strip of the
/// memory is assumed to hold (the frame's pixels over its strips).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StripScale {
    pub alpha: f64,
    pub strip_pixels: f64,
    pub bins: usize,
}

impl StripScale {
    /// ln q of a bin the memory's strip does not hold.
    fn empty_log(&self) -> f64 {
        (self.alpha / (self.strip_pixels + self.bins as f64 * self.alpha)).ln()
    }

    /// δ of a bin holding `e` of the memory's strip.
    fn delta(&self, e: f64) -> f64 {
        (e * self.strip_pixels / self.alpha).ln_1p()
    }
}

/// One strip of a frame, ready to be compared with strips of the memory: its counts, its
/// smoothed total, Σ p ln p and L0.
pub struct FrameStrip<'a> {
    counts: &'a [u32],
    total: f64,
    plogp: f64,
    empty_log: f64,
    alpha: f64,
}

impl<'a> FrameStrip<'a> {
    pub fn new(counts: &'a [u32], scale: &StripScale) -> Self {
        let alpha = scale.alpha;
        let sum: u64 = counts.iter().map(|&c| u64::from(c)).sum();
        let total = sum as f64 + counts.len() as f64 * alpha;
        let p0 = alpha / total;
        let mut plogp = 0.0;
        let mut held = 0usize;
        for_nonzero(counts, |_, c| {
            let p = (f64::from(c) + alpha) / total;
            plogp += p * p.ln();
            held += 1;
        });
        let empty = counts.len() - held;
        plogp += empty as f64 * p0 * p0.ln();
        FrameStrip {
            counts,
            total,
            plogp,
            empty_log: scale.empty_log(),
            alpha,
        }
    }

    /// D(strip ‖ q) for a memory strip held as `bins` with their δ, and Σ δ.
    pub fn kl(&self, bins: &[u16], deltas: &[f32], sum: f64) -> f64 {
        let mut cross = [0.0f32; 4];
        let mut pairs = bins.chunks_exact(4).zip(deltas.chunks_exact(4));
        for (b, d) in &mut pairs {
            for k in 0..4 {
                cross[k] += self.counts[usize::from(b[k])] as f32 * d[k];
            }
        }
        let tail: f32 = bins[bins.len() / 4 * 4..]
            .iter()
            .zip(&deltas[deltas.len() / 4 * 4..])
            .map(|(&b, &d)| self.counts[usize::from(b)] as f32 * d)
            .sum();
        self.kl_of_cross(f64::from(cross.iter().sum::<f32>() + tail), sum)
    }

    /// D(strip ‖ q) from Σ count · δ over q's bins and Σ δ.
    #[inline]
    fn kl_of_cross(&self, cross: f64, sum: f64) -> f64 {
        self.plogp - self.empty_log - (cross + self.alpha * sum) / self.total
    }
}

/// A unit's strips as the comparison needs them: per strip, its bins, their δ and Σ δ.
#[derive(Clone, Debug)]
struct CachedUnit {
    starts: Box<[u32]>,
    bins: Box<[u16]>,
    deltas: Box<[f32]>,
    sums: Box<[f64]>,
    used: u64,
}

impl CachedUnit {
    fn new(units: &Units, unit: usize, scale: &StripScale) -> Self {
        let columns = units.columns();
        let mut starts = Vec::with_capacity(columns + 1);
        let mut bins = Vec::new();
        let mut deltas = Vec::new();
        let mut sums = Vec::with_capacity(columns);
        starts.push(0u32);
        for k in 0..columns {
            let strip = units.strip(unit, k);
            let total: f64 = strip.entries().map(|(_, f)| feature_mass(f)).sum();
            let mut sum = 0.0;
            if total > 0.0 {
                for (i, f) in strip.entries() {
                    let d = scale.delta(feature_mass(f) / total);
                    bins.push(i as u16);
                    deltas.push(d as f32);
                    sum += d;
                }
            } else {
                // An empty strip stands for the uniform distribution.
                let d = scale.delta(1.0 / scale.bins as f64);
                for i in 0..scale.bins {
                    bins.push(i as u16);
                    deltas.push(d as f32);
                    sum += d;
                }
            }
            sums.push(sum);
            starts.push(bins.len() as u32);
        }
        CachedUnit {
            starts: starts.into(),
            bins: bins.into(),
            deltas: deltas.into(),
            sums: sums.into(),
            used: 0,
        }
    }

    fn kl(&self, frame: &FrameStrip, k: usize) -> f64 {
        let (a, b) = (self.starts[k] as usize, self.starts[k + 1] as usize);
        frame.kl(&self.bins[a..b], &self.deltas[a..b], self.sums[k])
    }

    /// Σ count · δ over the bins of strip `j`, for each of the frame's strips j − shift …
    /// j − shift + SIDE_BY_SIDE − 1 at once (`FrameStrip::kl`'s cross term).
    fn cross_side_by_side(&self, side: &SideBySide, j: usize) -> [f32; SIDE_BY_SIDE] {
        let (a, b) = (self.starts[j] as usize, self.starts[j + 1] as usize);
        cross_side_by_side(&self.bins[a..b], &self.deltas[a..b], side, j)
    }

    fn heap_bytes(&self) -> usize {
        self.starts.len() * 4 + self.bins.len() * 6 + self.sums.len() * 8 + 96
    }
}

/// The units' strips as the comparison needs them, filled as units are first met and kept for
/// the last `MAX_CACHED_UNITS` met; a unit that learns is dropped from it.
#[derive(Clone, Debug, Default)]
pub struct StripCache {
    scale: Option<StripScale>,
    units: Vec<Option<Box<CachedUnit>>>,
    filled: usize,
    clock: u64,
}

/// Units whose strips the cache keeps at most (a few megabytes at 12 strips of 10³ bins).
pub const MAX_CACHED_UNITS: usize = 1024;

impl StripCache {
    /// Makes sure `candidates` are cached for `scale`.
    pub fn fill(&mut self, units: &Units, candidates: &[usize], scale: &StripScale) {
        if self.scale.as_ref() != Some(scale) {
            self.units.clear();
            self.filled = 0;
            self.scale = Some(*scale);
        }
        if self.units.len() < units.len() {
            self.units.resize(units.len(), None);
        }
        self.clock += 1;
        for &u in candidates {
            match &mut self.units[u] {
                Some(c) => c.used = self.clock,
                slot => {
                    let mut c = CachedUnit::new(units, u, scale);
                    c.used = self.clock;
                    *slot = Some(Box::new(c));
                    self.filled += 1;
                }
            }
        }
        if self.filled > MAX_CACHED_UNITS {
            self.evict();
        }
    }

    /// Drops the older half of the units cached (never those of the last fill).
    fn evict(&mut self) {
        let mut stamps: Vec<u64> = self.units.iter().flatten().map(|c| c.used).collect();
        let mid = stamps.len() / 2;
        let (_, &mut cut, _) = stamps.select_nth_unstable(mid);
        let cut = cut.min(self.clock - 1);
        for slot in &mut self.units {
            if slot.as_ref().is_some_and(|c| c.used <= cut) {
                *slot = None;
                self.filled -= 1;
            }
        }
    }

    /// D(frame strip ‖ strip `k` of `unit`), for a unit `fill` cached: `match_strips` only
    /// compares the candidates it was given after `fill` cached them.
    pub fn kl(&self, frame: &FrameStrip, unit: usize, k: usize) -> f64 {
        self.unit(unit).kl(frame, k)
    }

    fn unit(&self, unit: usize) -> &CachedUnit {
        self.units[unit]
            .as_ref()
            .expect("a candidate filled before it is compared")
    }

    /// Forgets `unit` (it learnt).
    pub fn invalidate(&mut self, unit: usize) {
        if let Some(slot) = self.units.get_mut(unit)
            && slot.take().is_some()
        {
            self.filled -= 1;
        }
    }

    /// Follows the units' removal of `unit` (the last one takes its place).
    pub fn swap_remove(&mut self, unit: usize, units_before: usize) {
        self.invalidate(unit);
        if self.units.len() >= units_before && units_before > 0 {
            self.units.swap(unit, units_before - 1);
            self.units.truncate(units_before - 1);
        }
    }

    pub fn clear(&mut self) {
        self.units.clear();
        self.filled = 0;
    }

    pub fn heap_bytes(&self) -> usize {
        self.units.len() * 8
            + self
                .units
                .iter()
                .flatten()
                .map(|c| c.heap_bytes())
                .sum::<usize>()
    }
}

/// A strip of a unit relit to a light: its bins with their δ, Σ δ, and the divergence of the
/// strip as learnt from itself relit (what the relighting alone costs a match).
#[derive(Clone, Debug)]
pub struct RelitStrip {
    bins: Box<[u16]>,
    deltas: Box<[f32]>,
    sum: f64,
    pub spread: f64,
}

impl RelitStrip {
    fn new(
        units: &Units,
        unit: usize,
        k: usize,
        bins_per_channel: usize,
        light: f64,
        scale: &StripScale,
    ) -> Self {
        let n = scale.bins;
        let mut e = vec![0.0; n];
        strip_distribution(units, unit, k, &mut e);
        let mut r = Vec::with_capacity(n);
        relight(&e, bins_per_channel, light, &mut r);
        let denominator = scale.strip_pixels + n as f64 * scale.alpha;
        let (mut bins, mut deltas, mut sum, mut spread) = (Vec::new(), Vec::new(), 0.0, 0.0);
        for i in 0..n {
            let (p, q) = (e[i], r[i]);
            if q > 0.0 {
                let d = scale.delta(q);
                bins.push(i as u16);
                deltas.push(d as f32);
                sum += d;
            }
            if light != 1.0 && (p > 0.0 || q > 0.0) {
                let ps = (p * scale.strip_pixels + scale.alpha) / denominator;
                let qs = (q * scale.strip_pixels + scale.alpha) / denominator;
                spread += ps * (ps / qs).ln();
            }
        }
        RelitStrip {
            bins: bins.into(),
            deltas: deltas.into(),
            sum,
            spread,
        }
    }

    pub fn kl(&self, frame: &FrameStrip) -> f64 {
        frame.kl(&self.bins, &self.deltas, self.sum)
    }

    fn cross_side_by_side(&self, side: &SideBySide, j: usize) -> [f32; SIDE_BY_SIDE] {
        cross_side_by_side(&self.bins, &self.deltas, side, j)
    }
}

/// Σ count · δ over a strip of the memory held as `bins` with their δ, for each of the
/// frame's strips j − shift … j − shift + SIDE_BY_SIDE − 1 at once (`FrameStrip::kl`'s cross
/// term).
fn cross_side_by_side(
    bins: &[u16],
    deltas: &[f32],
    side: &SideBySide,
    j: usize,
) -> [f32; SIDE_BY_SIDE] {
    #[cfg(target_arch = "x86_64")]
    if crate::core::simd::has_avx2() {
        // SAFETY: `has_avx2` is true only when the CPU has AVX2.
        return unsafe { cross_avx2(bins, deltas, side, j) };
    }
    cross_generic(bins, deltas, side, j)
}

/// `cross_generic` with eight lanes to a vector. The same sums in the same order (no fused
/// multiply-add), so the same result.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn cross_avx2(bins: &[u16], deltas: &[f32], side: &SideBySide, j: usize) -> [f32; SIDE_BY_SIDE] {
    cross_generic(bins, deltas, side, j)
}

#[inline(always)]
fn cross_generic(bins: &[u16], deltas: &[f32], side: &SideBySide, j: usize) -> [f32; SIDE_BY_SIDE] {
    let add = |cross: &mut [f32; SIDE_BY_SIDE], bin: u16, d: f32| {
        let at = usize::from(bin) * side.width + j;
        let counts: &[f32; SIDE_BY_SIDE] = side.counts[at..at + SIDE_BY_SIDE]
            .try_into()
            .expect("SIDE_BY_SIDE counts");
        for (c, &n) in cross.iter_mut().zip(counts) {
            *c += n * d;
        }
    };
    // Four sums taken in turn, so that each addition need not wait for the one before (one
    // sum made the adder's latency, not the loads, the limit).
    let mut sums = [[0.0f32; SIDE_BY_SIDE]; 4];
    let mut quads = bins.chunks_exact(4).zip(deltas.chunks_exact(4));
    for (b, d) in &mut quads {
        for (sum, (&bin, &d)) in sums.iter_mut().zip(b.iter().zip(d)) {
            add(sum, bin, d);
        }
    }
    let tail = bins.len() / 4 * 4;
    for (&bin, &d) in bins[tail..].iter().zip(&deltas[tail..]) {
        add(&mut sums[0], bin, d);
    }
    let [a, b, c, d] = sums;
    std::array::from_fn(|i| (a[i] + b[i]) + (c[i] + d[i]))
}

/// A relit strip: unit, strip, light step.
type RelitKey = (u32, u32, i32);

/// Strips of units relit to a light, filled as frames need them; at most `MAX_RELIT_STRIPS`.
#[derive(Clone, Debug, Default)]
pub struct RelitCache {
    scale: Option<StripScale>,
    strips: HashMap<RelitKey, RelitStrip>,
}

/// Relit strips kept, at most: light drifts slowly, so the strips of the units in view at the
/// current step, and a few steps around it.
pub const MAX_RELIT_STRIPS: usize = 4096;

impl RelitCache {
    /// Strip `k` of `unit` relit to light step `step`.
    pub fn get(
        &mut self,
        units: &Units,
        unit: usize,
        k: usize,
        step: i32,
        bins_per_channel: usize,
        scale: &StripScale,
    ) -> &RelitStrip {
        if self.scale.as_ref() != Some(scale) || self.strips.len() > MAX_RELIT_STRIPS {
            self.strips.clear();
            self.scale = Some(*scale);
        }
        self.strips
            .entry((unit as u32, k as u32, step))
            .or_insert_with(|| {
                RelitStrip::new(units, unit, k, bins_per_channel, light_of(step), scale)
            })
    }

    /// Forgets the strips of `units` (they learnt).
    pub fn invalidate(&mut self, units: &[usize]) {
        if !units.is_empty() && !self.strips.is_empty() {
            self.strips.retain(|k, _| !units.contains(&(k.0 as usize)));
        }
    }

    pub fn clear(&mut self) {
        self.strips.clear();
    }
}

/// Each strip of the frame against strips k − shift … k + shift of every candidate unit (as
/// learnt, all cached): the best match of each. `side` holds the frame's strips side by side
/// (`SideBySide::fill`) when `side_by_side(shift)`.
pub fn match_strips(
    frame: &[FrameStrip],
    side: &SideBySide,
    candidates: &[usize],
    cache: &StripCache,
    shift: usize,
) -> Vec<StripMatch> {
    let columns = frame.len();
    let mut strips: Vec<StripMatch> = (0..columns)
        .map(|k| StripMatch {
            score: f64::INFINITY,
            unit: candidates[0],
            strip: k,
            light: 1.0,
        })
        .collect();
    let mut offer = |k: usize, kl: f64, u: usize, j: usize| {
        if kl < strips[k].score {
            strips[k] = StripMatch {
                score: kl,
                unit: u,
                strip: j,
                light: 1.0,
            };
        }
    };
    if side_by_side(shift) {
        // Each of a unit's strips read once for the 2·shift + 1 strips of the frame it is
        // compared with. Offered in the order below, so that ties go the same way.
        for &u in candidates {
            let unit = cache.unit(u);
            for j in 0..columns {
                let cross = unit.cross_side_by_side(side, j);
                let lo = j.saturating_sub(shift);
                for (k, &c) in (lo..=(j + shift).min(columns - 1)).zip(&cross[lo + shift - j..]) {
                    offer(k, frame[k].kl_of_cross(f64::from(c), unit.sums[j]), u, j);
                }
            }
        }
    } else {
        for (k, frame_strip) in frame.iter().enumerate() {
            let lo = k.saturating_sub(shift);
            let hi = (k + shift).min(columns - 1);
            for &u in candidates {
                for j in lo..=hi {
                    offer(k, cache.kl(frame_strip, u, j), u, j);
                }
            }
        }
    }
    for m in &mut strips {
        m.score = m.score.max(0.0);
    }
    strips
}

/// Each strip k of the frame against strips k − shift … k + shift of the unit it matched,
/// relit to light step `step` (`relit`); a better match replaces the strip's. `side` as for
/// `match_strips`.
#[allow(clippy::too_many_arguments)]
pub fn match_relit(
    frame: &[FrameStrip],
    side: &SideBySide,
    strips: &mut [StripMatch],
    shift: usize,
    step: i32,
    relit: &mut RelitCache,
    units: &Units,
    scale: &StripScale,
    bins_per_channel: usize,
) {
    let columns = frame.len();
    let light = light_of(step);
    let offer = |m: &mut StripMatch, kl: f64, unit: usize, j: usize| {
        if kl < m.score {
            *m = StripMatch {
                score: kl,
                unit,
                strip: j,
                light,
            };
        }
    };
    if !side_by_side(shift) {
        for (k, (m, frame_strip)) in strips.iter_mut().zip(frame).enumerate() {
            let unit = m.unit;
            for j in k.saturating_sub(shift)..=(k + shift).min(columns - 1) {
                let strip = relit.get(units, unit, j, step, bins_per_channel, scale);
                offer(m, strip.kl(frame_strip).max(0.0), unit, j);
            }
        }
        return;
    }
    // Each relit strip j of a unit read once for the strips of the frame within `shift` of
    // it that matched that unit; strip k is still offered j in ascending order.
    let matched: Vec<usize> = strips.iter().map(|m| m.unit).collect();
    let mut seen = Vec::with_capacity(columns);
    for &unit in &matched {
        if seen.contains(&unit) {
            continue;
        }
        seen.push(unit);
        for j in 0..columns {
            let lo = j.saturating_sub(shift);
            let hi = (j + shift).min(columns - 1);
            if !matched[lo..=hi].contains(&unit) {
                continue;
            }
            let strip = relit.get(units, unit, j, step, bins_per_channel, scale);
            let cross = strip.cross_side_by_side(side, j);
            for k in (lo..=hi).filter(|&k| matched[k] == unit) {
                let c = f64::from(cross[k + shift - j]);
                offer(
                    &mut strips[k],
                    frame[k].kl_of_cross(c, strip.sum).max(0.0),
                    unit,
                    j,
                );
            }
        }
    }
}

/// Frame strips compared with one strip of the memory at once: up to this many.
const SIDE_BY_SIDE: usize = 8;

/// Whether strips are compared side by side at `shift`: the 2·shift + 1 frame strips a strip
/// of the memory meets fit in `SIDE_BY_SIDE` lanes.
pub fn side_by_side(shift: usize) -> bool {
    2 * shift < SIDE_BY_SIDE
}

/// A frame's strips side by side: for each bin, its count in every strip (as f32), with
/// `shift` empty strips before the first and enough after the last that `SIDE_BY_SIDE` strips
/// from any strip j − shift can be read at once. Kept from frame to frame.
#[derive(Clone, Debug, Default)]
pub struct SideBySide {
    counts: Vec<f32>,
    width: usize,
}

impl SideBySide {
    /// Lays out `frame`'s strips, `shift` empty strips first.
    pub fn fill(&mut self, frame: &[FrameStrip], shift: usize) {
        self.width = frame.len() + SIDE_BY_SIDE - 1;
        let bins = frame.first().map_or(0, |f| f.counts.len());
        self.counts.clear();
        self.counts.resize(bins * self.width, 0.0);
        let (counts, width) = (&mut self.counts, self.width);
        for (k, strip) in frame.iter().enumerate() {
            for_nonzero(strip.counts, |i, c| {
                counts[i * width + k + shift] = c as f32
            });
        }
    }
}
impl Memory {
    /// The distributions of the strips' matches, as learnt, strip after strip into `out`: for
    /// the light and the expectation.
    pub(super) fn match_distributions(&self, strips: &[StripMatch], out: &mut Vec<f64>) {
        let n = self.histogram.bins_per_strip();
        out.resize(strips.len() * n, 0.0);
        for (m, e) in strips.iter().zip(out.chunks_exact_mut(n)) {
            strip_distribution(self.gng.weights(), m.unit, m.strip, e);
        }
    }

    /// `match_distributions` again for the strips whose match is no longer the one `before`
    /// holds.
    pub(super) fn rematch_distributions(
        &self,
        strips: &[StripMatch],
        before: &[(usize, usize)],
        out: &mut [f64],
    ) {
        let n = self.histogram.bins_per_strip();
        for ((m, &was), e) in strips.iter().zip(before).zip(out.chunks_exact_mut(n)) {
            if (m.unit, m.strip) != was {
                strip_distribution(self.gng.weights(), m.unit, m.strip, e);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::memory::features::{POSE_DIMS, histogram_features, kl_divergence};

    #[test]
    fn the_side_by_side_match_finds_what_comparing_pair_by_pair_finds() {
        // Units of 5 strips of 27 bins, sparse, and a frame of 5 strips; every shift that
        // runs side by side (0 … 3), against D(frame strip ‖ unit strip) taken pair by pair,
        // as learnt and relit.
        let (columns, bins) = (5usize, 27usize);
        let mut seed = 7u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as u32
        };
        let mut units = Units::new(columns, bins);
        for _ in 0..4 {
            let counts: Vec<u32> = (0..columns * bins)
                .map(|_| if next() % 3 == 0 { 10 + next() % 90 } else { 0 })
                .collect();
            let mut x = vec![0.0f32; columns * bins + POSE_DIMS];
            let pixels: u32 = counts.iter().sum();
            histogram_features(&counts, u64::from(pixels), &mut x[..columns * bins]);
            units.push(&x);
        }
        let counts: Vec<u32> = (0..columns * bins)
            .map(|_| if next() % 2 == 0 { next() % 60 } else { 0 })
            .collect();
        let scale = StripScale {
            alpha: 0.5,
            strip_pixels: f64::from(counts.iter().sum::<u32>()) / columns as f64,
            bins,
        };
        let candidates = [2, 0, 3, 1];
        let mut cache = StripCache::default();
        cache.fill(&units, &candidates, &scale);
        let frame: Vec<FrameStrip> = counts
            .chunks_exact(bins)
            .map(|s| FrameStrip::new(s, &scale))
            .collect();
        for shift in 0..=3 {
            let mut side = SideBySide::default();
            side.fill(&frame, shift);
            let matched = match_strips(&frame, &side, &candidates, &cache, shift);
            for (k, m) in matched.iter().enumerate() {
                let mut best = (f64::INFINITY, 0, 0);
                for &u in &candidates {
                    for j in k.saturating_sub(shift)..=(k + shift).min(columns - 1) {
                        let kl = cache.kl(&frame[k], u, j);
                        if kl < best.0 {
                            best = (kl, u, j);
                        }
                    }
                }
                assert_eq!(
                    (m.unit, m.strip),
                    (best.1, best.2),
                    "shift {shift} strip {k}"
                );
                assert!(
                    (m.score - best.0.max(0.0)).abs() < 1e-4 * best.0.abs().max(1.0),
                    "shift {shift} strip {k}: {} against {}",
                    m.score,
                    best.0
                );
            }
            // Relit a step brighter: each strip against the strips of the unit it matched,
            // relit, pair by pair.
            let mut relit = RelitCache::default();
            let mut relit_matched = matched.clone();
            match_relit(
                &frame,
                &side,
                &mut relit_matched,
                shift,
                1,
                &mut relit,
                &units,
                &scale,
                3,
            );
            for (k, (m, was)) in relit_matched.iter().zip(&matched).enumerate() {
                let mut best = (was.score, was.strip, was.light);
                for j in k.saturating_sub(shift)..=(k + shift).min(columns - 1) {
                    let kl = relit.get(&units, was.unit, j, 1, 3, &scale).kl(&frame[k]);
                    if kl.max(0.0) < best.0 {
                        best = (kl.max(0.0), j, light_of(1));
                    }
                }
                assert_eq!(m.unit, was.unit, "shift {shift} strip {k}");
                assert_eq!(
                    (m.strip, m.light),
                    (best.1, best.2),
                    "shift {shift} strip {k}"
                );
                assert!(
                    (m.score - best.0).abs() < 1e-4 * best.0.abs().max(1.0),
                    "shift {shift} strip {k} relit: {} against {}",
                    m.score,
                    best.0
                );
            }
        }
    }

    #[test]
    fn the_sparse_divergence_is_the_dense_one() {
        // A unit strip of 27 bins learnt from one histogram, and a frame strip of another.
        let learnt: Vec<u32> = (0..27)
            .map(|i| if i % 3 == 0 { 40 + i * 5 } else { 0 })
            .collect();
        let frame: Vec<u32> = (0..27)
            .map(|i| if i % 2 == 0 { 30 + i } else { 0 })
            .collect();
        let pixels: u32 = learnt.iter().sum();
        let mut x = vec![0.0f32; 27 + POSE_DIMS];
        histogram_features(&learnt, u64::from(pixels), &mut x[..27]);
        let mut units = Units::new(1, 27);
        units.push(&x);
        let frame_pixels: u32 = frame.iter().sum();
        let scale = StripScale {
            alpha: 0.5,
            strip_pixels: f64::from(frame_pixels),
            bins: 27,
        };
        let mut cache = StripCache::default();
        cache.fill(&units, &[0], &scale);
        let strip = FrameStrip::new(&frame, &scale);
        let sparse = cache.kl(&strip, 0, 0);
        let mut e = vec![0.0; 27];
        strip_distribution(&units, 0, 0, &mut e);
        let dense = kl_divergence(&frame, u64::from(frame_pixels), &e);
        assert!((sparse - dense).abs() < 1e-4, "{sparse} {dense}");
        // Relit to 1: the same.
        let mut relit = RelitCache::default();
        let r = relit.get(&units, 0, 0, 0, 3, &scale).kl(&strip);
        assert!((r - dense).abs() < 1e-4, "{r} {dense}");
    }

    #[test]
    fn the_worst_strip_is_the_highest_score() {
        assert_eq!(worst_strip([0.1, 0.7, 0.3]), Some(1));
        assert_eq!(worst_strip(std::iter::empty::<f64>()), None);
    }
}
