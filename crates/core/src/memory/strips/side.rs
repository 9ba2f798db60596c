// SPDX-License-Identifier: MPL-2.0
// The frame's cells side by side, so that one pass over a strip of the memory scores it against
// `SIDE_BY_SIDE` cells of the frame at once: for each bin, its count in every cell, and for each
// cell what its divergences are made of. The best match of every cell is kept in the same
// layout (`Lanes`), so that eight of them are offered a match at a time, without a branch.

use std::ops::RangeInclusive;

use super::super::light::light_of;
use super::{CachedUnit, FrameStrip, Grid, Relighting, StripMatch};

/// Frame strips compared with one strip of the memory at once: up to this many.
pub(super) const SIDE_BY_SIDE: usize = 8;

/// Whether strips are compared side by side at `shift`: the 2·shift + 1 frame strips of a row
/// that a strip of the memory meets fit in `SIDE_BY_SIDE` lanes.
pub fn side_by_side(shift: usize) -> bool {
    2 * shift < SIDE_BY_SIDE
}

/// A frame's strips side by side: for each bin, its count in every strip (as f32), a row of
/// cells after another, each row with `shift` empty strips before its first and enough after
/// its last that `SIDE_BY_SIDE` strips from any strip j − shift of the row can be read at once.
/// Per strip (lane) also Σ p ln p − L0 and the smoothed total, of which a divergence is made
/// (`FrameStrip::kl_of_cross`); an empty lane's Σ p ln p − L0 is +∞, so that nothing matches
/// it. Kept from frame to frame.
#[derive(Clone, Debug, Default)]
pub struct SideBySide {
    counts: Vec<f32>,
    base: Vec<f64>,
    total: Vec<f64>,
    alpha: f64,
    // Where `counts` is not zero.
    written: Vec<usize>,
    // Per bin, where in `counts` the row its comparisons read starts: its own when some strip
    // of the frame holds it, else the row past the last bin, which stays zero. A memory
    // strip's bins that the frame does not hold (most of a relit strip's, which the light
    // spread) then read one line that is in the cache rather than lines of zeros no frame has
    // touched for a while; count · δ is +0 or −0 either way, which leaves a sum as it was.
    row_at: Vec<u32>,
    width: usize,
    // One row of cells with its padding.
    stride: usize,
}

impl SideBySide {
    /// Lays out `frame`'s strips as `grid` arranges them.
    pub fn fill(&mut self, frame: &[FrameStrip], grid: &Grid) {
        let bins = frame.first().map_or(0, |f| f.counts.len());
        let stride = grid.columns + SIDE_BY_SIDE - 1;
        let width = grid.rows * stride;
        // One row more than the bins: the zero row (`row_at`).
        if (stride, width) == (self.stride, self.width) && self.counts.len() == (bins + 1) * width {
            // Most counts are zero: only those the last frame set are cleared.
            for &i in &self.written {
                self.counts[i] = 0.0;
            }
        } else {
            self.counts.clear();
            self.counts.resize((bins + 1) * width, 0.0);
        }
        self.written.clear();
        self.row_at.clear();
        self.row_at.resize(bins, (bins * width) as u32);
        (self.stride, self.width) = (stride, width);
        self.base.clear();
        self.base.resize(width, f64::INFINITY);
        self.total.clear();
        self.total.resize(width, 1.0);
        self.alpha = frame.first().map_or(0.0, |f| f.alpha);
        for (k, strip) in frame.iter().enumerate() {
            let at = self.lane(grid, k);
            let (counts, written) = (&mut self.counts, &mut self.written);
            for (i, c) in strip.held.iter() {
                self.row_at[i] = (i * width) as u32;
                let i = i * width + at;
                counts[i] = c as f32;
                written.push(i);
            }
            self.base[at] = strip.plogp - strip.empty_log;
            self.total[at] = strip.total;
        }
    }

    /// Where the frame's strips of row `r` compared with a memory strip of column `c` start:
    /// strip c − shift of the row (an empty one before the first).
    pub(super) fn at(&self, r: usize, c: usize) -> usize {
        r * self.stride + c
    }

    /// The lane of the frame's cell `k`.
    fn lane(&self, grid: &Grid, k: usize) -> usize {
        self.at(k / grid.columns, k % grid.columns + grid.shift)
    }

    /// D(frame strip ‖ memory strip) for the `SIDE_BY_SIDE` lanes from `at` on, from their
    /// cross terms and the memory strip's Σ δ, as `FrameStrip::kl_of_cross` makes it.
    #[inline(always)]
    fn kl(&self, at: usize, cross: &[f32; SIDE_BY_SIDE], sum: f64) -> [f64; SIDE_BY_SIDE] {
        let (base, total) = (lanes(&self.base, at), lanes(&self.total, at));
        std::array::from_fn(|i| base[i] - (f64::from(cross[i]) + self.alpha * sum) / total[i])
    }
}

/// The `SIDE_BY_SIDE` lanes of `v` from `at` on.
#[inline(always)]
fn lanes<T>(v: &[T], at: usize) -> &[T; SIDE_BY_SIDE] {
    v[at..at + SIDE_BY_SIDE]
        .try_into()
        .expect("SIDE_BY_SIDE lanes")
}

/// `lanes`, to write.
#[inline(always)]
fn lanes_mut<T>(v: &mut [T], at: usize) -> &mut [T; SIDE_BY_SIDE] {
    (&mut v[at..at + SIDE_BY_SIDE])
        .try_into()
        .expect("SIDE_BY_SIDE lanes")
}

/// The best match of each of the frame's cells so far, in the lanes of `SideBySide`.
struct Lanes {
    score: Vec<f64>,
    unit: Vec<u32>,
    strip: Vec<u32>,
    light: Vec<f64>,
    /// Lanes from `at` on that are within the shift of the memory's strip (the first
    /// 2·shift + 1).
    near: [bool; SIDE_BY_SIDE],
    /// `near` as a bit a lane, for the AVX2 offer.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    near_bits: u32,
}

impl Lanes {
    fn new(side: &SideBySide, grid: &Grid, strips: &[StripMatch]) -> Self {
        let mut lanes = Lanes {
            score: vec![f64::INFINITY; side.width],
            unit: vec![u32::MAX; side.width],
            strip: vec![0; side.width],
            light: vec![1.0; side.width],
            near: std::array::from_fn(|i| i <= 2 * grid.shift),
            near_bits: 0,
        };
        lanes.near_bits =
            (lanes.near.iter().enumerate()).fold(0, |b, (i, &n)| b | (u32::from(n) << i));
        for (k, m) in strips.iter().enumerate() {
            let at = side.lane(grid, k);
            lanes.score[at] = m.score;
            lanes.unit[at] = m.unit as u32;
            lanes.strip[at] = m.strip as u32;
            lanes.light[at] = m.light;
        }
        lanes
    }

    /// Offers the lanes from `at` on strip `j` of `unit` at `light`, with divergences `kl`: a
    /// lane near it takes it when it scores better than the lane's match (and, with `only`,
    /// when the lane matched `unit`).
    #[inline(always)]
    fn offer(
        &mut self,
        at: usize,
        kl: [f64; SIDE_BY_SIDE],
        unit: u32,
        j: u32,
        light: f64,
        only: bool,
    ) {
        let score = lanes_mut(&mut self.score, at);
        let units = lanes_mut(&mut self.unit, at);
        let strips = lanes_mut(&mut self.strip, at);
        let lights = lanes_mut(&mut self.light, at);
        for i in 0..SIDE_BY_SIDE {
            let better = self.near[i] && kl[i] < score[i] && (!only || units[i] == unit);
            score[i] = if better { kl[i] } else { score[i] };
            units[i] = if better { unit } else { units[i] };
            strips[i] = if better { j } else { strips[i] };
            lights[i] = if better { light } else { lights[i] };
        }
    }

    /// `offer` of the divergences `SideBySide::kl` makes of `cross` and `sum` (each first
    /// raised to 0 with `floor`): with AVX2 when the CPU has it, which compares the eight
    /// lanes at once and offers only to those it betters, the same result.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn offer_cross(
        &mut self,
        side: &SideBySide,
        at: usize,
        cross: &[f32; SIDE_BY_SIDE],
        sum: f64,
        (unit, j, light): (u32, u32, f64),
        only: bool,
        floor: bool,
    ) {
        #[cfg(target_arch = "x86_64")]
        if crate::simd::level().avx2() {
            // SAFETY: the level is AVX2 only when the CPU has it.
            return unsafe {
                self.offer_cross_avx2(side, at, cross, sum, (unit, j, light), only, floor)
            };
        }
        let mut kl = side.kl(at, cross, sum);
        if floor {
            kl = kl.map(|kl| kl.max(0.0));
        }
        self.offer(at, kl, unit, j, light, only);
    }

    /// `offer_cross` with AVX2: the divergences made by the same operations in the same order
    /// (convert, add, divide, subtract, never fused), compared with the lanes' scores at once;
    /// the lanes they better, most often none, then take the match one by one.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    fn offer_cross_avx2(
        &mut self,
        side: &SideBySide,
        at: usize,
        cross: &[f32; SIDE_BY_SIDE],
        sum: f64,
        (unit, j, light): (u32, u32, f64),
        only: bool,
        floor: bool,
    ) {
        use std::arch::x86_64::*;
        let (base, total) = (lanes(&side.base, at), lanes(&side.total, at));
        let score = lanes(&self.score, at);
        let added = _mm256_set1_pd(side.alpha * sum);
        // SAFETY: each array holds SIDE_BY_SIDE = 8 values, read as two vectors of four f64
        // or one of eight f32 (or u32).
        let (kl, better) = unsafe {
            let c = _mm256_loadu_ps(cross.as_ptr());
            let halves = [
                _mm256_cvtps_pd(_mm256_castps256_ps128(c)),
                _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(c)),
            ];
            let mut kl = [0.0f64; SIDE_BY_SIDE];
            let mut better = 0u32;
            for (h, c) in halves.into_iter().enumerate() {
                let o = 4 * h;
                let mut k = _mm256_sub_pd(
                    _mm256_loadu_pd(base.as_ptr().add(o)),
                    _mm256_div_pd(
                        _mm256_add_pd(c, added),
                        _mm256_loadu_pd(total.as_ptr().add(o)),
                    ),
                );
                if floor {
                    // max(k, 0) as f64::max takes it, 0 for a NaN.
                    k = _mm256_max_pd(k, _mm256_setzero_pd());
                }
                _mm256_storeu_pd(kl.as_mut_ptr().add(o), k);
                let lt = _mm256_cmp_pd::<_CMP_LT_OQ>(k, _mm256_loadu_pd(score.as_ptr().add(o)));
                better |= (_mm256_movemask_pd(lt) as u32) << o;
            }
            if only {
                let units = _mm256_loadu_si256(lanes(&self.unit, at).as_ptr().cast());
                let same = _mm256_cmpeq_epi32(units, _mm256_set1_epi32(unit as i32));
                better &= _mm256_movemask_ps(_mm256_castsi256_ps(same)) as u32;
            }
            (kl, better)
        };
        let mut better = better & self.near_bits;
        while better != 0 {
            let i = better.trailing_zeros() as usize;
            better &= better - 1;
            self.score[at + i] = kl[i];
            self.unit[at + i] = unit;
            self.strip[at + i] = j;
            self.light[at + i] = light;
        }
    }

    /// Back into `strips`.
    fn write(&self, side: &SideBySide, grid: &Grid, strips: &mut [StripMatch]) {
        for (k, m) in strips.iter_mut().enumerate() {
            let at = side.lane(grid, k);
            *m = StripMatch {
                score: self.score[at],
                unit: self.unit[at] as usize,
                strip: self.strip[at] as usize,
                light: self.light[at],
            };
        }
    }
}

/// `match_strips` side by side: each of a unit's strips read once for the 2·shift + 1 strips of
/// each row of the frame it is compared with, into `strips` (as they start, scoring +∞).
/// Offered in the order of the pair-by-pair search (unit, strip j, row, strip of the frame), so
/// that ties go the same way. (Strip j of every unit in turn, for the frame's counts to stay
/// in the nearest cache, measured slower: the units' strips are then read out of order.)
pub(super) fn match_side_by_side(
    side: &SideBySide,
    candidates: &[usize],
    units: &[&CachedUnit],
    grid: &Grid,
    strips: &mut [StripMatch],
) {
    #[cfg(target_arch = "x86_64")]
    if crate::simd::level().avx2() {
        // SAFETY: the level is AVX2 only when the CPU has it.
        return unsafe { match_avx2(side, candidates, units, grid, strips) };
    }
    match_generic(side, candidates, units, grid, strips)
}

/// `match_generic` with AVX2: the same operations in the same order, so the same result.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn match_avx2(
    side: &SideBySide,
    candidates: &[usize],
    units: &[&CachedUnit],
    grid: &Grid,
    strips: &mut [StripMatch],
) {
    match_generic(side, candidates, units, grid, strips)
}

#[inline(always)]
fn match_generic(
    side: &SideBySide,
    candidates: &[usize],
    units: &[&CachedUnit],
    grid: &Grid,
    strips: &mut [StripMatch],
) {
    let mut lanes = Lanes::new(side, grid, strips);
    let cells = grid.cells();
    for (&u, unit) in candidates.iter().zip(units) {
        for j in 0..cells {
            let (row, c) = (j / grid.columns, j % grid.columns);
            let (a, b) = (unit.starts[j] as usize, unit.starts[j + 1] as usize);
            let (bins, deltas) = (&unit.bins[a..b], &unit.deltas[a..b]);
            let rows = grid.near_rows(row);
            let at = side.at(*rows.start(), c);
            cross_side_by_side(bins, deltas, side, at, rows, |at, cross| {
                let found = (u as u32, j as u32, 1.0);
                lanes.offer_cross(side, at, cross, unit.sums[j], found, false, false);
            });
        }
    }
    lanes.write(side, grid, strips);
}

/// `match_relit` side by side: each relit strip j of a unit read once for each row of the
/// frame's strips near it that matched that unit; strip k is still offered j in ascending
/// order.
pub(super) fn relit_side_by_side(
    side: &SideBySide,
    strips: &mut [StripMatch],
    grid: &Grid,
    relit: &mut Relighting,
) {
    let (columns, light) = (grid.columns, light_of(relit.step));
    let matched: Vec<usize> = strips.iter().map(|m| m.unit).collect();
    let mut lanes = Lanes::new(side, grid, strips);
    let mut seen = Vec::with_capacity(strips.len());
    let mut needed = Vec::with_capacity(strips.len());
    for &unit in &matched {
        if seen.contains(&unit) {
            continue;
        }
        seen.push(unit);
        // The unit's strips that a row of the frame's strips near them matched.
        needed.clear();
        needed.extend((0..strips.len()).filter(|&j| {
            let (row, c) = (j / columns, j % columns);
            let near = grid.near_columns(c);
            let row_matched = |r: usize| {
                matched[r * columns + near.start()..=r * columns + near.end()].contains(&unit)
            };
            grid.near_rows(row).any(row_matched)
        }));
        let mut relit = relit.strips(unit);
        for (i, &j) in needed.iter().enumerate() {
            let (row, c) = (j / columns, j % columns);
            // The next strip's bins come in while this one is compared: they were read a frame
            // ago, and the decoder has been through the caches since.
            if let Some(next) = needed.get(i + 1).and_then(|&n| relit.made(n)) {
                next.prefetch();
            }
            let strip = relit.strip(j);
            // Every row near, matched or not: a lane takes a match of its own unit only.
            let rows = grid.near_rows(row);
            let at = side.at(*rows.start(), c);
            let (bins, deltas) = (&strip.bins[..], &strip.deltas[..]);
            cross_side_by_side(bins, deltas, side, at, rows, |at, cross| {
                let found = (unit as u32, j as u32, light);
                lanes.offer_cross(side, at, cross, strip.sum, found, true, true);
            });
        }
    }
    lanes.write(side, grid, strips);
}

/// Σ count · δ over a strip of the memory held as `bins` with their δ, for each of the
/// frame's strips laid side by side from `at` on (`SideBySide::at`), `SIDE_BY_SIDE` at once
/// (`FrameStrip::kl`'s cross term), for each of `rows`: the row of cells `rows.start()` is at
/// `at`, the next one a row of the layout further, and so on. `out(at, cross)` takes each
/// row's.
#[inline(always)]
fn cross_side_by_side(
    bins: &[u16],
    deltas: &[f32],
    side: &SideBySide,
    at: usize,
    rows: RangeInclusive<usize>,
    mut out: impl FnMut(usize, &[f32; SIDE_BY_SIDE]),
) {
    let mut r = *rows.start();
    while r <= *rows.end() {
        let left = rows.end() - r + 1;
        let at = at + (r - rows.start()) * side.stride;
        let mut each = |cross: &[[f32; SIDE_BY_SIDE]]| {
            for (i, c) in cross.iter().enumerate() {
                out(at + i * side.stride, c);
            }
        };
        match left {
            1 => each(&cross::<1>(bins, deltas, side, at)),
            2 => each(&cross::<2>(bins, deltas, side, at)),
            _ => each(&cross::<FUSED>(bins, deltas, side, at)),
        }
        r += left.min(FUSED);
    }
}

/// Rows of cells whose cross terms are summed in one pass over a strip of the memory: the
/// three a cell meets at the default vertical shift of 1. Four sums for each (below) make 12
/// of AVX2's 16 vector registers.
const FUSED: usize = 3;

// `cross_avx2` holds a row of lanes in one vector of eight f32.
const _: () = assert!(SIDE_BY_SIDE == 8);

/// The cross terms of `ROWS` rows of the layout from `at` on, `SIDE_BY_SIDE` lanes each:
/// `cross_scalar`, with AVX2 when the CPU has it.
#[inline(always)]
fn cross<const ROWS: usize>(
    bins: &[u16],
    deltas: &[f32],
    side: &SideBySide,
    at: usize,
) -> [[f32; SIDE_BY_SIDE]; ROWS] {
    #[cfg(target_arch = "x86_64")]
    if crate::simd::level().avx2() {
        // SAFETY: the level is AVX2 only when the CPU has it.
        return unsafe { cross_avx2::<ROWS>(bins, deltas, side, at) };
    }
    cross_scalar::<ROWS>(bins, deltas, side, at)
}

/// The counts of `bin` in `ROWS` rows of the layout from `at` on: a row of the layout apart,
/// `SIDE_BY_SIDE` each.
#[inline(always)]
fn block<const ROWS: usize>(side: &SideBySide, at: usize, bin: u16) -> &[f32] {
    let at = side.row_at[usize::from(bin)] as usize + at;
    &side.counts[at..at + (ROWS - 1) * side.stride + SIDE_BY_SIDE]
}

/// What defines the cross terms: per row and lane, four sums taken in turn over the bins (so
/// that each addition need not wait for the one before), each count times δ then added, and
/// the four added as (a + b) + (c + d).
fn cross_scalar<const ROWS: usize>(
    bins: &[u16],
    deltas: &[f32],
    side: &SideBySide,
    at: usize,
) -> [[f32; SIDE_BY_SIDE]; ROWS] {
    let mut sums = [[[0.0f32; SIDE_BY_SIDE]; ROWS]; 4];
    let stride = side.stride;
    for (n, (&bin, &d)) in bins.iter().zip(deltas).enumerate() {
        // The tail after the last four goes to the first sum.
        let sum = if n < bins.len() / 4 * 4 { n % 4 } else { 0 };
        let block = block::<ROWS>(side, at, bin);
        for (r, row) in sums[sum].iter_mut().enumerate() {
            for (c, &x) in row
                .iter_mut()
                .zip(&block[r * stride..r * stride + SIDE_BY_SIDE])
            {
                *c += x * d;
            }
        }
    }
    let [a, b, c, d] = sums;
    std::array::from_fn(|r| std::array::from_fn(|i| (a[r][i] + b[r][i]) + (c[r][i] + d[r][i])))
}

/// `cross_scalar` with a vector to a row: the same operations in the same order (a multiply
/// then an add, never fused), so the same result.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn cross_avx2<const ROWS: usize>(
    bins: &[u16],
    deltas: &[f32],
    side: &SideBySide,
    at: usize,
) -> [[f32; SIDE_BY_SIDE]; ROWS] {
    use std::arch::x86_64::*;
    let stride = side.stride;
    let add = |sum: &mut [__m256; ROWS], bin: u16, d: f32| {
        let block = block::<ROWS>(side, at, bin);
        let d = _mm256_set1_ps(d);
        for (r, s) in sum.iter_mut().enumerate() {
            // SAFETY: `block` holds (ROWS − 1)·stride + SIDE_BY_SIDE counts, so the eight
            // from r·stride on are within it.
            let x = unsafe { _mm256_loadu_ps(block.as_ptr().add(r * stride)) };
            *s = _mm256_add_ps(*s, _mm256_mul_ps(x, d));
        }
    };
    let mut sums = [[_mm256_setzero_ps(); ROWS]; 4];
    let quads = bins.len() / 4 * 4;
    for (b, d) in bins[..quads]
        .chunks_exact(4)
        .zip(deltas[..quads].chunks_exact(4))
    {
        add(&mut sums[0], b[0], d[0]);
        add(&mut sums[1], b[1], d[1]);
        add(&mut sums[2], b[2], d[2]);
        add(&mut sums[3], b[3], d[3]);
    }
    for (&bin, &d) in bins[quads..].iter().zip(&deltas[quads..]) {
        add(&mut sums[0], bin, d);
    }
    let mut out = [[0.0f32; SIDE_BY_SIDE]; ROWS];
    for (r, o) in out.iter_mut().enumerate() {
        let row = _mm256_add_ps(
            _mm256_add_ps(sums[0][r], sums[1][r]),
            _mm256_add_ps(sums[2][r], sums[3][r]),
        );
        // SAFETY: `o` holds SIDE_BY_SIDE = 8 f32.
        unsafe { _mm256_storeu_ps(o.as_mut_ptr(), row) };
    }
    out
}
