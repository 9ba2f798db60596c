// SPDX-License-Identifier: MPL-2.0
// Strip scoring (`scoring=strips`): each cell of a frame (a vertical strip, or with rows one
// row of a strip) against the cells of the candidate units up to `shift` strips and
// `vertical_shift` rows away, by the KL divergence with the smoothing shared among the cells; a
// cell keeps its best match. "Strip" below is a cell when there are rows: cell (row r, strip c)
// is strip r · columns + c.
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

use super::features::{Held, LOG_EPSILON, NonZero, feature_mass, normalise};
use super::light::{light_of, relight_sparse};
use super::units::{StripRef, Units};
use crate::math;

mod side;

pub use side::{SideBySide, side_by_side};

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

/// The cells of a frame, and how far a cell's match may lie from it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Grid {
    pub columns: usize,
    pub rows: usize,
    /// Strips either way.
    pub shift: usize,
    /// Rows either way.
    pub vertical_shift: usize,
}

impl Grid {
    pub fn cells(&self) -> usize {
        self.columns * self.rows
    }

    /// The strips within `shift` of strip `c`.
    fn near_columns(&self, c: usize) -> std::ops::RangeInclusive<usize> {
        c.saturating_sub(self.shift)..=(c + self.shift).min(self.columns - 1)
    }

    /// The rows within `vertical_shift` of row `r`.
    fn near_rows(&self, r: usize) -> std::ops::RangeInclusive<usize> {
        r.saturating_sub(self.vertical_shift)..=(r + self.vertical_shift).min(self.rows - 1)
    }

    /// The cells cell `k` is matched against, in ascending order (so are ties settled).
    pub fn near(&self, k: usize) -> impl Iterator<Item = usize> + '_ {
        let (r, c) = (k / self.columns, k % self.columns);
        self.near_rows(r)
            .flat_map(move |r| self.near_columns(c).map(move |c| r * self.columns + c))
    }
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

/// What one strip's levels stand for, each worked out once a strip: a strip's features are
/// levels (0–255) of one step, which its entries share, so its masses take an exponential a
/// level met rather than an entry, and its δ a logarithm, and those of a strip are taken
/// together (`math`), within a few ulp of what `feature_mass` and `StripScale::delta` give.
/// Making a unit's strips was most of the cost of a frame at a place not met for a while, and
/// most of that was these two functions, one value at a time.
#[derive(Clone, Debug)]
struct LevelMemo {
    /// 1 for each level of the strip being worked on, 0 between strips.
    seen: Box<[u8; 256]>,
    mass: Box<[f64; 256]>,
    delta: Box<[f64; 256]>,
    /// The levels of the strip being worked on, each once, in increasing order.
    distinct: Vec<u8>,
    /// Room for the values of `distinct`, worked out together.
    values: Vec<f64>,
}

impl Default for LevelMemo {
    fn default() -> Self {
        LevelMemo {
            seen: Box::new([0; 256]),
            mass: Box::new([0.0; 256]),
            delta: Box::new([0.0; 256]),
            distinct: Vec::with_capacity(256),
            values: Vec::with_capacity(256),
        }
    }
}

impl LevelMemo {
    /// Works out the masses of `strip`'s levels (`feature_mass`, the exponentials together);
    /// returns their sum over its entries.
    fn masses(&mut self, strip: &StripRef) -> f64 {
        // Which levels the strip holds: a byte a level set at each entry (stores only: a table
        // read and written at each entry made each entry wait on the last), then read eight
        // at a time, their low bits gathered by a multiplication, and cleared for the next.
        let seen = &mut *self.seen;
        for &l in strip.raw_levels() {
            seen[usize::from(l)] = 1;
        }
        self.distinct.clear();
        for (c, eight) in seen.chunks_exact_mut(8).enumerate() {
            let x = u64::from_le_bytes(eight.try_into().expect("eight bytes"));
            if x == 0 {
                continue;
            }
            eight.fill(0);
            let mut bits = (x.wrapping_mul(0x0102_0408_1020_4080) >> 56) as u8;
            while bits != 0 {
                self.distinct
                    .push((8 * c) as u8 + bits.trailing_zeros() as u8);
                bits &= bits - 1;
            }
        }
        let step = strip.step();
        self.values.clear();
        self.values.extend(
            self.distinct
                .iter()
                .map(|&l| f64::from((f32::from(l) * step).max(0.0))),
        );
        math::exp_m1s(&mut self.values);
        for (&l, &v) in self.distinct.iter().zip(&self.values) {
            self.mass[usize::from(l)] = v * f64::from(LOG_EPSILON);
        }
        sum_of_levels(strip.raw_levels(), &self.mass)
    }

    /// After `masses` of the same strip, the δ of its levels for `scale` (`StripScale::delta`,
    /// the logarithms together), their masses shares of `total`.
    fn deltas(&mut self, total: f64, scale: &StripScale) -> &[f64; 256] {
        // e·N/α for each mass's share e of `total`, by one factor rather than a division
        // each.
        let factor = scale.strip_pixels / (scale.alpha * total);
        self.values.clear();
        self.values.extend(
            self.distinct
                .iter()
                .map(|&l| self.mass[usize::from(l)] * factor),
        );
        math::ln_1ps(&mut self.values);
        for (&l, &v) in self.distinct.iter().zip(&self.values) {
            self.delta[usize::from(l)] = v;
        }
        &self.delta
    }
}

/// Σ `value[l]` over `levels`, in four sums: one would wait on each addition before the next.
fn sum_of_levels(levels: &[u8], value: &[f64; 256]) -> f64 {
    let mut sums = [0.0; 4];
    let mut chunks = levels.chunks_exact(4);
    for c in &mut chunks {
        for (s, &l) in sums.iter_mut().zip(c) {
            *s += value[usize::from(l)];
        }
    }
    for (s, &l) in sums.iter_mut().zip(chunks.remainder()) {
        *s += value[usize::from(l)];
    }
    (sums[0] + sums[1]) + (sums[2] + sums[3])
}

/// Room to relight a strip sparse (`relight_sparse`): bins³ sums, zero between uses, the bins
/// set in them, and the strip's distribution as (bin, share) pairs.
#[derive(Clone, Debug, Default)]
pub struct RelightScratch {
    acc: Vec<f64>,
    touched: Vec<usize>,
    entries: Vec<(usize, f64)>,
    memo: LevelMemo,
    /// A relit strip's δ's arguments, then their logarithms (then its spread's).
    logs: Vec<f64>,
    /// The relighting's spread's terms: each bin's smoothed share as learnt and its ratio to
    /// the relit one.
    spread: Vec<(f64, f64)>,
}

impl RelightScratch {
    /// Strip `k` of `unit`, its distribution in `entries` (uniform over `n` bins for an empty
    /// strip, as `strip_distribution`), relit to `light` in `acc` at the bins `touched`, in
    /// increasing order.
    fn relight(
        &mut self,
        units: &Units,
        (unit, k): (usize, usize),
        bins_per_channel: usize,
        light: f64,
        n: usize,
    ) {
        self.entries.clear();
        let strip = units.strip(unit, k);
        self.memo.masses(&strip);
        let mass = &self.memo.mass;
        self.entries
            .extend(strip.levels().map(|(i, l)| (i, mass[usize::from(l)])));
        let total: f64 = self.entries.iter().map(|e| e.1).sum();
        if total > 0.0 {
            self.entries.iter_mut().for_each(|e| e.1 /= total);
        } else {
            self.entries.clear();
            self.entries.extend((0..n).map(|i| (i, 1.0 / n as f64)));
        }
        self.acc.resize(n, 0.0);
        self.touched.clear();
        relight_sparse(
            self.entries.iter().copied(),
            bins_per_channel,
            light,
            &mut self.acc,
            &mut self.touched,
        );
        // As learnt, the bins come in the strip's order, which is increasing. Relit, the bins
        // set are those holding something, found in order by a pass over the bins³: sorting
        // the list of them was a tenth of a frame walking through places not met for a while.
        if light != 1.0 {
            self.touched.clear();
            self.touched.extend(
                self.acc
                    .iter()
                    .enumerate()
                    .filter(|&(_, &a)| a > 0.0)
                    .map(|(i, _)| i),
            );
        }
        debug_assert!(self.touched.is_sorted());
    }

    /// `acc` zero again.
    fn clear(&mut self) {
        for &i in &self.touched {
            self.acc[i] = 0.0;
        }
    }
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
    /// The bins of `counts` that hold something.
    held: Held<'a>,
    /// Σ counts: the pixels in the strip.
    pub pixels: u64,
    total: f64,
    plogp: f64,
    empty_log: f64,
    alpha: f64,
}

/// (c + α) ln(c + α) for the counts c below `PLOGP_TABLE`, for one α: with T = Σ (c + α),
/// Σ p ln p = Σ (c + α) ln(c + α) / T − ln T, so a frame's cells take no logarithm for each of
/// the thousands of bins they hold.
#[derive(Clone, Debug, Default)]
pub struct PlogpTable {
    alpha: f64,
    values: Vec<f64>,
}

/// Counts below this are looked up: a cell holds a few thousand pixels.
const PLOGP_TABLE: u32 = 4096;

impl PlogpTable {
    fn term(count: u32, alpha: f64) -> f64 {
        let x = f64::from(count) + alpha;
        x * x.ln()
    }

    /// The table for `alpha`, made anew when α changed.
    pub fn for_alpha(&mut self, alpha: f64) -> &PlogpTable {
        if self.values.is_empty() || self.alpha != alpha {
            self.values.clear();
            self.values
                .extend((0..PLOGP_TABLE).map(|c| Self::term(c, alpha)));
            self.alpha = alpha;
        }
        self
    }

    fn get(&self, count: u32) -> f64 {
        match self.values.get(count as usize) {
            Some(&v) => v,
            None => Self::term(count, self.alpha),
        }
    }
}

impl<'a> FrameStrip<'a> {
    /// The cells of `counts` (of `scale.bins` bins each), whose bins that hold something
    /// `held` found; `table` is `PlogpTable::for_alpha(scale.alpha)`.
    pub fn cells(
        counts: &'a [u32],
        held: &'a NonZero,
        scale: &StripScale,
        table: &PlogpTable,
    ) -> Vec<FrameStrip<'a>> {
        let n = scale.bins;
        counts
            .chunks_exact(n)
            .zip(held.blocks(n, counts.len() / n))
            .map(|(cell, held)| FrameStrip::new(cell, held, scale, table))
            .collect()
    }

    fn new(counts: &'a [u32], held: Held<'a>, scale: &StripScale, table: &PlogpTable) -> Self {
        debug_assert_eq!(table.alpha, scale.alpha, "the table of the scale's α");
        let alpha = scale.alpha;
        let sum = held.total();
        let total = sum as f64 + counts.len() as f64 * alpha;
        let mut terms = 0.0;
        for (_, c) in held.iter() {
            terms += table.get(c);
        }
        let empty = counts.len() - held.len();
        terms += empty as f64 * table.get(0);
        let plogp = terms / total - total.ln();
        FrameStrip {
            counts,
            held,
            pixels: sum,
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
#[derive(Clone, Debug, Default)]
struct CachedUnit {
    starts: Vec<u32>,
    bins: Vec<u16>,
    deltas: Vec<f32>,
    sums: Vec<f64>,
    used: u64,
}

impl CachedUnit {
    #[cfg(test)]
    fn new(units: &Units, unit: usize, scale: &StripScale, memo: &mut LevelMemo) -> Self {
        let mut c = CachedUnit::default();
        c.make(units, unit, scale, memo);
        c
    }

    /// Makes the strips of `unit` in place of what this held (a unit evicted from the cache
    /// lends its vectors: their allocations and frees were a tenth of a frame at a place not
    /// met for a while).
    fn make(&mut self, units: &Units, unit: usize, scale: &StripScale, memo: &mut LevelMemo) {
        let CachedUnit {
            starts,
            bins,
            deltas,
            sums,
            ..
        } = self;
        starts.clear();
        bins.clear();
        deltas.clear();
        sums.clear();
        let entries = units.entries(unit);
        bins.reserve(entries);
        deltas.reserve(entries);
        starts.push(0u32);
        for strip in units.strips(unit) {
            let total = memo.masses(&strip);
            let mut sum = 0.0;
            if total > 0.0 {
                let delta = memo.deltas(total, scale);
                bins.extend(
                    strip
                        .raw_bins()
                        .chunks_exact(2)
                        .map(|b| u16::from_le_bytes([b[0], b[1]])),
                );
                deltas.extend(
                    strip
                        .raw_levels()
                        .iter()
                        .map(|&l| delta[usize::from(l)] as f32),
                );
                sum = sum_of_levels(strip.raw_levels(), delta);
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
        self.used = 0;
    }

    fn kl(&self, frame: &FrameStrip, k: usize) -> f64 {
        let (a, b) = (self.starts[k] as usize, self.starts[k + 1] as usize);
        frame.kl(&self.bins[a..b], &self.deltas[a..b], self.sums[k])
    }

    fn heap_bytes(&self) -> usize {
        self.starts.capacity() * 4
            + self.bins.capacity() * 2
            + self.deltas.capacity() * 4
            + self.sums.capacity() * 8
            + 104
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
    memo: LevelMemo,
    /// Units evicted, whose vectors the next units met take. Boxed as in `units`, so that a
    /// unit moves between the two without an allocation.
    #[allow(clippy::vec_box)]
    spare: Vec<Box<CachedUnit>>,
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
                    let mut c = self.spare.pop().unwrap_or_default();
                    c.make(units, u, scale, &mut self.memo);
                    c.used = self.clock;
                    *slot = Some(c);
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
                self.spare.extend(slot.take());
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
        self.spare.clear();
        self.filled = 0;
    }

    pub fn heap_bytes(&self) -> usize {
        self.units.len() * 8
            + self.spare.capacity() * 8
            + self
                .units
                .iter()
                .flatten()
                .chain(&self.spare)
                .map(|c| c.heap_bytes())
                .sum::<usize>()
    }
}

/// A strip of a unit relit to a light (at step 0, as learnt): its bins with their share of the
/// relit distribution and their δ, Σ δ, and the divergence of the strip as learnt from itself
/// relit (what the relighting alone costs a match).
#[derive(Clone, Debug)]
pub struct RelitStrip {
    bins: Box<[u16]>,
    shares: Box<[f64]>,
    deltas: Box<[f32]>,
    sum: f64,
    pub spread: f64,
}

impl RelitStrip {
    fn new(
        units: &Units,
        (unit, k): (usize, usize),
        bins_per_channel: usize,
        light: f64,
        scale: &StripScale,
        scratch: &mut RelightScratch,
    ) -> Self {
        scratch.relight(units, (unit, k), bins_per_channel, light, scale.bins);
        let inverse_total = 1.0 / (scale.strip_pixels + scale.bins as f64 * scale.alpha);
        let (mut bins, mut shares, mut deltas) = (Vec::new(), Vec::new(), Vec::new());
        let (mut sum, mut spread) = (0.0, 0.0);
        // The bins held as learnt or relit, in increasing order: both lists are.
        let (held, relit) = (&scratch.entries, &scratch.touched);
        let (mut a, mut b) = (0, 0);
        while a < held.len() || b < relit.len() {
            let i = match (held.get(a), relit.get(b)) {
                (Some(&(x, _)), Some(&y)) => x.min(y),
                (Some(&(x, _)), None) => x,
                (None, Some(&y)) => y,
                (None, None) => unreachable!("the loop's condition"),
            };
            let p = match held.get(a) {
                Some(&(x, p)) if x == i => {
                    a += 1;
                    p
                }
                _ => 0.0,
            };
            let q = if relit.get(b) == Some(&i) {
                b += 1;
                scratch.acc[i]
            } else {
                0.0
            };
            if q > 0.0 {
                bins.push(i as u16);
                shares.push(q);
                // δ's argument (`StripScale::delta`); the logarithms are taken together.
                scratch.logs.push(q * scale.strip_pixels / scale.alpha);
            }
            if light != 1.0 && (p > 0.0 || q > 0.0) {
                // The smoothed shares' common denominator cancels in their ratio: one division
                // a bin where there were three.
                let pn = p * scale.strip_pixels + scale.alpha;
                let qn = q * scale.strip_pixels + scale.alpha;
                scratch.spread.push((pn * inverse_total, pn / qn));
            }
        }
        math::ln_1ps(&mut scratch.logs);
        for &d in &scratch.logs {
            deltas.push(d as f32);
            sum += d;
        }
        // Then the spread's ratios' logarithms, in the same room.
        scratch.logs.clear();
        scratch.logs.extend(scratch.spread.iter().map(|s| s.1));
        math::lns(&mut scratch.logs);
        for (&(ps, _), &l) in scratch.spread.iter().zip(&scratch.logs) {
            spread += ps * l;
        }
        scratch.logs.clear();
        scratch.spread.clear();
        scratch.clear();
        RelitStrip {
            bins: bins.into(),
            shares: shares.into(),
            deltas: deltas.into(),
            sum,
            spread,
        }
    }

    pub fn kl(&self, frame: &FrameStrip) -> f64 {
        frame.kl(&self.bins, &self.deltas, self.sum)
    }

    /// Brings what a comparison with the strip reads (its bins and their δ) into the caches,
    /// ahead of the comparison (`simd::prefetch`).
    pub fn prefetch(&self) {
        crate::simd::prefetch(&self.bins);
        crate::simd::prefetch(&self.deltas);
    }

    /// `prefetch`, of what `push_expectation` reads (its bins and their shares).
    pub fn prefetch_expectation(&self) {
        crate::simd::prefetch(&self.bins);
        crate::simd::prefetch(&self.shares);
    }

    /// The relit distribution times `pixels`, its `n` (bins³) values appended to `out`, the
    /// bins it does not hold as zeros (the frame's expectation is a new vector every frame,
    /// which its meta takes). A frame's expectation is made of its cells' matches, which stay
    /// the same from frame to frame, so each is kept here rather than decoded and relit again
    /// at every frame.
    pub fn push_expectation(&self, pixels: f64, n: usize, out: &mut Vec<f32>) {
        let start = out.len();
        // Zeros first, then the held bins: a fill is cheaper than growing the vector bin by
        // bin.
        out.resize(start + n, 0.0);
        let cell = &mut out[start..];
        for (&i, &q) in self.bins.iter().zip(&self.shares) {
            cell[usize::from(i)] = (q * pixels) as f32;
        }
    }
}

/// A unit's strips relit to a light: unit, light step.
type RelitKey = (u32, i32);

/// A fast fixed hash for the keys: SipHash's resistance to chosen keys buys nothing for two
/// small integers of our own, and took longer than the lookup it was for.
type RelitHash = foldhash::fast::FixedState;

/// Strips of units relit to a light, filled as frames need them; at most the strips of
/// `MAX_RELIT_UNITS` units. Kept by unit and light step, each unit's strips in a vector of their
/// own: a frame reads the strips of a few units in order, and a lookup a strip had missed the
/// cache on its table's buckets at every frame.
#[derive(Clone, Debug, Default)]
pub struct RelitCache {
    scale: Option<StripScale>,
    units: HashMap<RelitKey, RelitUnit, RelitHash>,
    // The strips made, for the bound.
    held: usize,
    // Counts the reads, for the units' `used`.
    clock: u64,
    scratch: RelightScratch,
}

/// A unit's strips relit to one light step, and when they were last read.
#[derive(Clone, Debug)]
struct RelitUnit {
    used: u64,
    strips: Vec<Option<RelitStrip>>,
}

/// Units whose relit strips are kept, at most: light drifts slowly, so the strips of the units
/// in view at the current step, and a few steps around it (the light's probe alone relights
/// the 48 neighbours' strips at three steps), and the strips matched as learnt (step 0), whose
/// expectations the frames give. Counted in units, not strips: a bound in strips
/// that fits 12 strips a unit was overrun by 60 cells at every frame, and refilled.
pub const MAX_RELIT_UNITS: usize = 340;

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
        self.strips(units, unit, step, bins_per_channel, scale)
            .into_strip(k)
    }

    /// The strips of `unit` relit to light step `step`, each made when first read.
    pub fn strips<'a, 'b>(
        &'a mut self,
        units: &'b Units,
        unit: usize,
        step: i32,
        bins_per_channel: usize,
        scale: &'b StripScale,
    ) -> RelitStrips<'a, 'b> {
        if self.scale.as_ref() != Some(scale) {
            self.units.clear();
            self.held = 0;
            self.scale = Some(*scale);
        } else if self.held > MAX_RELIT_UNITS * units.columns() {
            self.evict();
        }
        self.clock += 1;
        let relit = self
            .units
            .entry((unit as u32, step))
            .or_insert_with(|| RelitUnit {
                used: 0,
                strips: vec![None; units.columns()],
            });
        relit.used = self.clock;
        RelitStrips {
            strips: &mut relit.strips,
            held: &mut self.held,
            scratch: &mut self.scratch,
            units,
            unit,
            light: light_of(step),
            bins_per_channel,
            scale,
        }
    }

    /// Drops the units read longest ago, half of them: the strips of the units in view stay.
    /// Dropping them all, as this did, made a patrol walking through places not met for a
    /// while relight the 48 units of its frame again each time the bound was reached.
    fn evict(&mut self) {
        let mut stamps: Vec<u64> = self.units.values().map(|r| r.used).collect();
        let mid = stamps.len() / 2;
        let (_, &mut cut, _) = stamps.select_nth_unstable(mid);
        let held = &mut self.held;
        self.units.retain(|_, relit| {
            let keep = relit.used >= cut;
            if !keep {
                *held -= relit.strips.iter().flatten().count();
            }
            keep
        });
    }

    /// Forgets the strips of `units` (they learnt).
    pub fn invalidate(&mut self, units: &[usize]) {
        if !units.is_empty() && !self.units.is_empty() {
            let held = &mut self.held;
            self.units.retain(|k, relit| {
                let keep = !units.contains(&(k.0 as usize));
                if !keep {
                    *held -= relit.strips.iter().flatten().count();
                }
                keep
            });
        }
    }

    pub fn clear(&mut self) {
        self.units.clear();
        self.held = 0;
    }
}

/// One unit's strips relit to one light, from `RelitCache::strips`.
pub struct RelitStrips<'a, 'b> {
    strips: &'a mut Vec<Option<RelitStrip>>,
    held: &'a mut usize,
    scratch: &'a mut RelightScratch,
    units: &'b Units,
    unit: usize,
    light: f64,
    bins_per_channel: usize,
    scale: &'b StripScale,
}

impl<'a> RelitStrips<'a, '_> {
    /// Strip `k` relit.
    pub fn strip(&mut self, k: usize) -> &RelitStrip {
        RelitStrips {
            strips: &mut *self.strips,
            held: &mut *self.held,
            scratch: &mut *self.scratch,
            ..*self
        }
        .into_strip(k)
    }

    /// Strip `k` relit, if it has been made.
    pub fn made(&self, k: usize) -> Option<&RelitStrip> {
        self.strips[k].as_ref()
    }

    /// `strip`, for as long as the cache is borrowed.
    fn into_strip(self, k: usize) -> &'a RelitStrip {
        let RelitStrips {
            strips,
            held,
            scratch,
            units,
            unit,
            light,
            bins_per_channel,
            scale,
        } = self;
        let slot = &mut strips[k];
        if slot.is_none() {
            *held += 1;
        }
        slot.get_or_insert_with(|| {
            RelitStrip::new(units, (unit, k), bins_per_channel, light, scale, scratch)
        })
    }
}

/// Each strip of the frame against the strips near it (`Grid::near`) of every candidate unit
/// (as learnt, all cached): the best match of each. `side` holds the frame's strips side by
/// side (`SideBySide::fill`) when `side_by_side(grid.shift)`.
pub fn match_strips(
    frame: &[FrameStrip],
    side: &SideBySide,
    candidates: &[usize],
    cache: &StripCache,
    grid: &Grid,
) -> Vec<StripMatch> {
    let mut strips: Vec<StripMatch> = (0..frame.len())
        .map(|k| StripMatch {
            score: f64::INFINITY,
            unit: candidates[0],
            strip: k,
            light: 1.0,
        })
        .collect();
    if side_by_side(grid.shift) {
        let units: Vec<&CachedUnit> = candidates.iter().map(|&u| cache.unit(u)).collect();
        side::match_side_by_side(side, candidates, &units, grid, &mut strips);
    } else {
        for (k, (m, frame_strip)) in strips.iter_mut().zip(frame).enumerate() {
            for &u in candidates {
                for j in grid.near(k) {
                    let kl = cache.kl(frame_strip, u, j);
                    if kl < m.score {
                        *m = StripMatch {
                            score: kl,
                            unit: u,
                            strip: j,
                            light: 1.0,
                        };
                    }
                }
            }
        }
    }
    for m in &mut strips {
        m.score = m.score.max(0.0);
    }
    strips
}

/// What relighting the units' strips to one light step takes: the cache of relit strips and
/// what it fills itself from.
pub struct Relighting<'a> {
    pub cache: &'a mut RelitCache,
    pub units: &'a Units,
    pub scale: &'a StripScale,
    pub bins_per_channel: usize,
    pub step: i32,
}

impl Relighting<'_> {
    /// Strip `k` of `unit` relit.
    pub fn get(&mut self, unit: usize, k: usize) -> &RelitStrip {
        self.cache.get(
            self.units,
            unit,
            k,
            self.step,
            self.bins_per_channel,
            self.scale,
        )
    }

    /// The strips of `unit` relit, to read several.
    pub fn strips(&mut self, unit: usize) -> RelitStrips<'_, '_> {
        self.cache.strips(
            self.units,
            unit,
            self.step,
            self.bins_per_channel,
            self.scale,
        )
    }
}

/// Each strip k of the frame against the strips near it (`Grid::near`) of the unit it matched,
/// relit (`relit`); a better match replaces the strip's. `side` as for `match_strips`.
pub fn match_relit(
    frame: &[FrameStrip],
    side: &SideBySide,
    strips: &mut [StripMatch],
    grid: &Grid,
    relit: &mut Relighting,
) {
    if side_by_side(grid.shift) {
        side::relit_side_by_side(side, strips, grid, relit);
        return;
    }
    let light = light_of(relit.step);
    for (k, (m, frame_strip)) in strips.iter_mut().zip(frame).enumerate() {
        let unit = m.unit;
        for j in grid.near(k) {
            let kl = relit.get(unit, j).kl(frame_strip).max(0.0);
            if kl < m.score {
                *m = StripMatch {
                    score: kl,
                    unit,
                    strip: j,
                    light,
                };
            }
        }
    }
}

#[cfg(test)]
mod tests;
