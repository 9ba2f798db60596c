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

    /// Σ count · δ over the bins of strip `j`, for each of the frame's strips (in one row)
    /// from `at` on, `SIDE_BY_SIDE` at once (`FrameStrip::kl`'s cross term; `SideBySide::at`).
    fn cross_side_by_side(&self, side: &SideBySide, j: usize, at: usize) -> [f32; SIDE_BY_SIDE] {
        let (a, b) = (self.starts[j] as usize, self.starts[j + 1] as usize);
        cross_side_by_side(&self.bins[a..b], &self.deltas[a..b], side, at)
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

    fn cross_side_by_side(&self, side: &SideBySide, at: usize) -> [f32; SIDE_BY_SIDE] {
        cross_side_by_side(&self.bins, &self.deltas, side, at)
    }
}

/// Σ count · δ over a strip of the memory held as `bins` with their δ, for each of the
/// frame's strips laid side by side from `at` on (`SideBySide::at`), `SIDE_BY_SIDE` at once
/// (`FrameStrip::kl`'s cross term).
fn cross_side_by_side(
    bins: &[u16],
    deltas: &[f32],
    side: &SideBySide,
    at: usize,
) -> [f32; SIDE_BY_SIDE] {
    #[cfg(target_arch = "x86_64")]
    if crate::core::simd::has_avx2() {
        // SAFETY: `has_avx2` is true only when the CPU has AVX2.
        return unsafe { cross_avx2(bins, deltas, side, at) };
    }
    cross_generic(bins, deltas, side, at)
}

/// `cross_generic` with eight lanes to a vector. The same sums in the same order (no fused
/// multiply-add), so the same result.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn cross_avx2(bins: &[u16], deltas: &[f32], side: &SideBySide, at: usize) -> [f32; SIDE_BY_SIDE] {
    cross_generic(bins, deltas, side, at)
}

#[inline(always)]
fn cross_generic(
    bins: &[u16],
    deltas: &[f32],
    side: &SideBySide,
    at: usize,
) -> [f32; SIDE_BY_SIDE] {
    let add = |cross: &mut [f32; SIDE_BY_SIDE], bin: u16, d: f32| {
        let at = usize::from(bin) * side.width + at;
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

/// Strips of units relit to a light, filled as frames need them; at most the strips of
/// `MAX_RELIT_UNITS` units.
#[derive(Clone, Debug, Default)]
pub struct RelitCache {
    scale: Option<StripScale>,
    strips: HashMap<RelitKey, RelitStrip>,
}

/// Units whose relit strips are kept, at most: light drifts slowly, so the strips of the units
/// in view at the current step, and a few steps around it (the light's probe alone relights
/// the 48 neighbours' strips at three steps). Counted in units, not strips: a bound in strips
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
        if self.scale.as_ref() != Some(scale)
            || self.strips.len() > MAX_RELIT_UNITS * units.columns()
        {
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
    let (columns, shift) = (grid.columns, grid.shift);
    let mut strips: Vec<StripMatch> = (0..frame.len())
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
        // Each of a unit's strips read once for the 2·shift + 1 strips of each row of the frame
        // it is compared with. Offered in the order below, so that ties go the same way.
        for &u in candidates {
            let unit = cache.unit(u);
            for j in 0..frame.len() {
                let (row, c) = (j / columns, j % columns);
                for r in grid.near_rows(row) {
                    let cross = unit.cross_side_by_side(side, j, side.at(r, c));
                    let near = grid.near_columns(c);
                    let first = *near.start();
                    for (kc, &x) in near.zip(&cross[first + shift - c..]) {
                        let k = r * columns + kc;
                        offer(k, frame[k].kl_of_cross(f64::from(x), unit.sums[j]), u, j);
                    }
                }
            }
        }
    } else {
        for (k, frame_strip) in frame.iter().enumerate() {
            for &u in candidates {
                for j in grid.near(k) {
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

/// Each strip k of the frame against the strips near it (`Grid::near`) of the unit it matched,
/// relit to light step `step` (`relit`); a better match replaces the strip's. `side` as for
/// `match_strips`.
#[allow(clippy::too_many_arguments)]
pub fn match_relit(
    frame: &[FrameStrip],
    side: &SideBySide,
    strips: &mut [StripMatch],
    grid: &Grid,
    step: i32,
    relit: &mut RelitCache,
    units: &Units,
    scale: &StripScale,
    bins_per_channel: usize,
) {
    let (columns, shift) = (grid.columns, grid.shift);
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
            for j in grid.near(k) {
                let strip = relit.get(units, unit, j, step, bins_per_channel, scale);
                offer(m, strip.kl(frame_strip).max(0.0), unit, j);
            }
        }
        return;
    }
    // Each relit strip j of a unit read once for each row of the frame's strips near it that
    // matched that unit; strip k is still offered j in ascending order.
    let matched: Vec<usize> = strips.iter().map(|m| m.unit).collect();
    let mut seen = Vec::with_capacity(frame.len());
    for &unit in &matched {
        if seen.contains(&unit) {
            continue;
        }
        seen.push(unit);
        for j in 0..frame.len() {
            let (row, c) = (j / columns, j % columns);
            let near = grid.near_columns(c);
            let row_matched = |r: usize| {
                matched[r * columns + near.start()..=r * columns + near.end()].contains(&unit)
            };
            if !grid.near_rows(row).any(row_matched) {
                continue;
            }
            let strip = relit.get(units, unit, j, step, bins_per_channel, scale);
            for r in grid.near_rows(row).filter(|&r| row_matched(r)) {
                let cross = strip.cross_side_by_side(side, side.at(r, c));
                for kc in near.clone() {
                    let k = r * columns + kc;
                    if matched[k] != unit {
                        continue;
                    }
                    let x = f64::from(cross[kc + shift - c]);
                    offer(
                        &mut strips[k],
                        frame[k].kl_of_cross(x, strip.sum).max(0.0),
                        unit,
                        j,
                    );
                }
            }
        }
    }
}

/// Frame strips compared with one strip of the memory at once: up to this many.
const SIDE_BY_SIDE: usize = 8;

/// Whether strips are compared side by side at `shift`: the 2·shift + 1 frame strips of a row
/// that a strip of the memory meets fit in `SIDE_BY_SIDE` lanes.
pub fn side_by_side(shift: usize) -> bool {
    2 * shift < SIDE_BY_SIDE
}

/// A frame's strips side by side: for each bin, its count in every strip (as f32), a row of
/// cells after another, each row with `shift` empty strips before its first and enough after
/// its last that `SIDE_BY_SIDE` strips from any strip j − shift of the row can be read at once.
/// Kept from frame to frame.
#[derive(Clone, Debug, Default)]
pub struct SideBySide {
    counts: Vec<f32>,
    width: usize,
    // One row of cells with its padding.
    stride: usize,
}

impl SideBySide {
    /// Lays out `frame`'s strips as `grid` arranges them.
    pub fn fill(&mut self, frame: &[FrameStrip], grid: &Grid) {
        self.stride = grid.columns + SIDE_BY_SIDE - 1;
        self.width = grid.rows * self.stride;
        let bins = frame.first().map_or(0, |f| f.counts.len());
        self.counts.clear();
        self.counts.resize(bins * self.width, 0.0);
        let (counts, width) = (&mut self.counts, self.width);
        for (k, strip) in frame.iter().enumerate() {
            let at = (k / grid.columns) * self.stride + k % grid.columns + grid.shift;
            for_nonzero(strip.counts, |i, c| counts[i * width + at] = c as f32);
        }
    }

    /// Where the frame's strips of row `r` compared with a memory strip of column `c` start:
    /// strip c − shift of the row (an empty one before the first).
    fn at(&self, r: usize, c: usize) -> usize {
        r * self.stride + c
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

    /// Whether cell `j` is within `shift` strips and `vertical` rows of cell `k`, in a grid of
    /// `columns` strips: the neighbourhood written out, apart from `Grid::near`.
    fn within(k: usize, j: usize, columns: usize, shift: usize, vertical: usize) -> bool {
        (k % columns).abs_diff(j % columns) <= shift
            && (k / columns).abs_diff(j / columns) <= vertical
    }

    #[test]
    fn the_side_by_side_match_finds_what_comparing_pair_by_pair_finds() {
        // Units of 5 strips (and of 5 × 3 cells) of 27 bins, sparse, and a frame alike; every
        // shift that runs side by side (0 … 3) and one that does not (4), with vertical shifts
        // 0 … 2, against D(frame strip ‖ unit strip) taken pair by pair, as learnt and relit.
        let (columns, bins) = (5usize, 27usize);
        let mut seed = 7u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as u32
        };
        for rows in [1usize, 3] {
            let cells = columns * rows;
            let mut units = Units::new(cells, bins);
            for _ in 0..4 {
                let counts: Vec<u32> = (0..cells * bins)
                    .map(|_| if next() % 3 == 0 { 10 + next() % 90 } else { 0 })
                    .collect();
                let mut x = vec![0.0f32; cells * bins + POSE_DIMS];
                let pixels: u32 = counts.iter().sum();
                histogram_features(&counts, u64::from(pixels), &mut x[..cells * bins]);
                units.push(&x);
            }
            let counts: Vec<u32> = (0..cells * bins)
                .map(|_| if next() % 2 == 0 { next() % 60 } else { 0 })
                .collect();
            let scale = StripScale {
                alpha: 0.5,
                strip_pixels: f64::from(counts.iter().sum::<u32>()) / cells as f64,
                bins,
            };
            let candidates = [2, 0, 3, 1];
            let mut cache = StripCache::default();
            cache.fill(&units, &candidates, &scale);
            let frame: Vec<FrameStrip> = counts
                .chunks_exact(bins)
                .map(|s| FrameStrip::new(s, &scale))
                .collect();
            for (shift, vertical_shift) in
                (0..=4).flat_map(|s| (0..rows.min(3)).map(move |v| (s, v)))
            {
                let grid = Grid {
                    columns,
                    rows,
                    shift,
                    vertical_shift,
                };
                let what = format!("rows {rows} shift {shift} vertical {vertical_shift}");
                let near = |k: usize| {
                    (0..cells).filter(move |&j| within(k, j, columns, shift, vertical_shift))
                };
                assert!(grid.near(0).eq(near(0)) && grid.near(cells - 1).eq(near(cells - 1)));
                let mut side = SideBySide::default();
                side.fill(&frame, &grid);
                let matched = match_strips(&frame, &side, &candidates, &cache, &grid);
                for (k, m) in matched.iter().enumerate() {
                    let mut best = (f64::INFINITY, 0, 0);
                    for &u in &candidates {
                        for j in near(k) {
                            let kl = cache.kl(&frame[k], u, j);
                            if kl < best.0 {
                                best = (kl, u, j);
                            }
                        }
                    }
                    assert_eq!((m.unit, m.strip), (best.1, best.2), "{what} strip {k}");
                    assert!(
                        (m.score - best.0.max(0.0)).abs() < 1e-4 * best.0.abs().max(1.0),
                        "{what} strip {k}: {} against {}",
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
                    &grid,
                    1,
                    &mut relit,
                    &units,
                    &scale,
                    3,
                );
                for (k, (m, was)) in relit_matched.iter().zip(&matched).enumerate() {
                    let mut best = (was.score, was.strip, was.light);
                    for j in near(k) {
                        let kl = relit.get(&units, was.unit, j, 1, 3, &scale).kl(&frame[k]);
                        if kl.max(0.0) < best.0 {
                            best = (kl.max(0.0), j, light_of(1));
                        }
                    }
                    assert_eq!(m.unit, was.unit, "{what} strip {k}");
                    assert_eq!((m.strip, m.light), (best.1, best.2), "{what} strip {k}");
                    assert!(
                        (m.score - best.0).abs() < 1e-4 * best.0.abs().max(1.0),
                        "{what} strip {k} relit: {} against {}",
                        m.score,
                        best.0
                    );
                }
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
