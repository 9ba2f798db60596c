// SPDX-License-Identifier: MPL-2.0
// A frame as the memory sees it: the feature vector of its histogram and pose (paper III-B),
// the distribution a vector of histogram features stands for, and the KL divergence between a
// histogram and an expected distribution (paper IV).

use super::coverage::CameraAxes;
use crate::pose::Pose;

/// Pose features: position (3), and the camera's forward and up directions in the world
/// (3 + 3), which together fix the orientation continuously (359° and 1° are close). Forward
/// and up, not the pose's own x and z axes: which of those the camera looks along depends on
/// the convention (`CameraAxes`), and a turn about the vertical would otherwise weigh twice as
/// much in an optical pose (x and z both turn) as in a body's (z stays up).
pub const POSE_DIMS: usize = 9;

/// Histogram features are ln(1 + p/ε) of the normalised counts p: 0 for an empty bin, and the
/// log damps the large bins (the wall's colour), as the paper does.
pub const LOG_EPSILON: f32 = 1e-3;

/// Additive smoothing of both histograms in the KL divergence, in counts per bin.
pub const KL_SMOOTHING: f64 = 0.5;

/// How a frame becomes a feature vector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeatureLayout {
    /// Histogram dimensions: columns · bins³.
    pub hist_dims: usize,
    /// Metres → feature units.
    pub pose_weight: f32,
    /// Unit axis vectors → feature units.
    pub orientation_weight: f32,
}

impl FeatureLayout {
    pub fn dim(&self) -> usize {
        self.hist_dims + POSE_DIMS
    }

    pub fn hist_range(&self) -> std::ops::Range<usize> {
        0..self.hist_dims
    }

    pub fn pose_range(&self) -> std::ops::Range<usize> {
        self.hist_dims..self.hist_dims + POSE_DIMS
    }
}

/// ln(1 + p/ε) of each bin's share of `pixels`.
pub fn histogram_features(counts: &[u32], pixels: u64, out: &mut [f32]) {
    let scale = feature_scale(pixels);
    // Most bins of a view are empty, and ln(1 + 0) is exactly 0: the logarithm only for the
    // others, and runs of empty bins passed over a block at a time.
    out.fill(0.0);
    for_nonzero(counts, |i, c| out[i] = feature(c, scale));
}

fn feature_scale(pixels: u64) -> f32 {
    1.0 / (pixels.max(1) as f32 * LOG_EPSILON)
}

#[inline]
fn feature(count: u32, scale: f32) -> f32 {
    (count as f32 * scale).ln_1p()
}

/// Counts below this are looked up in a `FeatureTable`: a cell holds a few thousand pixels.
const FEATURE_TABLE: usize = 4096;

/// `histogram_features` with the features of the small counts taken from a table, kept while
/// the frames' pixels stay the same (a stream's resolution and sampling): the same values,
/// without a logarithm for each of the tens of thousands of bins a frame's cells hold.
#[derive(Clone, Debug, Default)]
pub struct FeatureTable {
    pixels: u64,
    values: Vec<f32>,
    // `frame_features`' vector, and its bins that are not zero.
    frame: Vec<f32>,
    written: Vec<usize>,
}

impl FeatureTable {
    /// The features of a histogram whose bins `held` holds into `out`; returns Σ f², the same
    /// sum as over `out` whole (the bins left empty add nothing, and the others come in the
    /// same order).
    pub fn features(&mut self, held: &NonZero, pixels: u64, out: &mut [f32]) -> f32 {
        out.fill(0.0);
        self.write(held, pixels, out, |_| {})
    }

    /// `features` into a vector of `len` kept here, of which only the bins the last frame set
    /// are cleared (a dense vector of 60,000 features is mostly zeros, and clearing it whole
    /// at every frame cost more than writing the features); with Σ f².
    pub fn frame_features(&mut self, held: &NonZero, pixels: u64, len: usize) -> (&[f32], f32) {
        let mut frame = std::mem::take(&mut self.frame);
        let mut written = std::mem::take(&mut self.written);
        if frame.len() == len {
            for &i in &written {
                frame[i] = 0.0;
            }
        } else {
            frame.clear();
            frame.resize(len, 0.0);
        }
        written.clear();
        let norm2 = self.write(held, pixels, &mut frame, |i| written.push(i));
        (self.frame, self.written) = (frame, written);
        (&self.frame, norm2)
    }

    /// The features of the bins `held` holds into `out` (zero there on entry), each bin
    /// written told to `wrote`; Σ f².
    fn write(
        &mut self,
        held: &NonZero,
        pixels: u64,
        out: &mut [f32],
        mut wrote: impl FnMut(usize),
    ) -> f32 {
        let scale = feature_scale(pixels);
        if self.values.is_empty() || self.pixels != pixels {
            self.values.clear();
            self.values
                .extend((0..FEATURE_TABLE as u32).map(|c| feature(c, scale)));
            self.pixels = pixels;
        }
        let table = &self.values;
        let mut norm2 = 0.0f32;
        for (i, c) in held.iter() {
            let f = match table.get(c as usize) {
                Some(&f) => f,
                None => feature(c, scale),
            };
            out[i] = f;
            wrote(i);
            norm2 += f * f;
        }
        norm2
    }
}

/// The bins of a histogram that hold something, in increasing order, with their counts: found
/// in one pass over a frame's tens of thousands of bins (most of them empty), for the sums
/// that need only these (the frame's features, each cell's own terms, the cells laid side by
/// side), each of which made that pass itself before.
#[derive(Clone, Debug, Default)]
pub struct NonZero {
    // The first `len` of each; the rest is room, kept from frame to frame.
    bins: Vec<u32>,
    counts: Vec<u32>,
    len: usize,
}

impl NonZero {
    pub fn of(counts: &[u32]) -> Self {
        let mut held = NonZero::default();
        held.fill(counts);
        held
    }

    /// Those of `counts`, in place of the last ones.
    pub fn fill(&mut self, counts: &[u32]) {
        // Room for every bin, and the eight a vector store writes past the last.
        let room = counts.len() + 8;
        if self.bins.len() < room {
            self.bins.resize(room, 0);
            self.counts.resize(room, 0);
        }
        #[cfg(target_arch = "x86_64")]
        if crate::simd::level().avx2() {
            // SAFETY: the level is AVX2 only when the CPU has it.
            self.len = unsafe { compact_avx2(counts, &mut self.bins, &mut self.counts) };
            return;
        }
        self.len = compact(counts, &mut self.bins, &mut self.counts);
    }

    /// (bin, count), in order.
    pub fn iter(&self) -> impl Iterator<Item = (usize, u32)> + '_ {
        self.bins[..self.len]
            .iter()
            .zip(&self.counts[..self.len])
            .map(|(&i, &c)| (i as usize, c))
    }

    /// Those of each block of `n` bins of a histogram of `blocks` · n (a frame's cells), with
    /// their bins counted from the block's start.
    pub fn blocks(&self, n: usize, blocks: usize) -> impl Iterator<Item = Held<'_>> + '_ {
        let mut at = 0;
        let (bins, counts) = (&self.bins[..self.len], &self.counts[..self.len]);
        (0..blocks).map(move |k| {
            let end = (k + 1) * n;
            let len = bins[at..].partition_point(|&i| (i as usize) < end);
            let held = Held {
                bins: &bins[at..at + len],
                counts: &counts[at..at + len],
                start: k * n,
            };
            at += len;
            held
        })
    }
}

/// What defines `NonZero::fill`: the bins of `counts` that hold something and their counts,
/// in order, into `bins` and `held` (as long as `counts` at least); how many. Every bin of a
/// block that holds something is written, and the next one a place further only if it held
/// something: no branch a bin, which a frame's scattered colours took the wrong way often.
/// The room is never short: a bin's place is at most its index.
fn compact(counts: &[u32], bins: &mut [u32], held: &mut [u32]) -> usize {
    let mut len = 0;
    for (b, block) in counts.chunks(NONZERO_BLOCK).enumerate() {
        if block.iter().fold(0, |any, &c| any | c) == 0 {
            continue;
        }
        for (i, &c) in block.iter().enumerate() {
            bins[len] = (b * NONZERO_BLOCK + i) as u32;
            held[len] = c;
            len += usize::from(c != 0);
        }
    }
    len
}

/// For each mask of eight lanes, the lanes set in it, first to last, then zeros: how
/// `compact_avx2` moves the held counts of eight bins to the front of a vector.
#[cfg(target_arch = "x86_64")]
static COMPACT_LANES: [[u32; 8]; 256] = {
    let mut table = [[0u32; 8]; 256];
    let mut mask = 0;
    while mask < 256 {
        let (mut lane, mut next) = (0, 0);
        while lane < 8 {
            if mask & (1 << lane) != 0 {
                table[mask][next] = lane as u32;
                next += 1;
            }
            lane += 1;
        }
        mask += 1;
    }
    table
};

/// `compact` with AVX2, eight bins at a time (not skipping empty blocks): their held counts
/// and indices moved to the front of two vectors and stored whole at the next place (`bins`
/// and `held` have eight places of room past `counts.len()`), the place advanced by how many
/// held something. The same bins and counts in the same order.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn compact_avx2(counts: &[u32], bins: &mut [u32], held: &mut [u32]) -> usize {
    use std::arch::x86_64::*;
    assert!(bins.len() >= counts.len() + 8 && held.len() >= counts.len() + 8);
    let mut len = 0;
    let mut octets = counts.chunks_exact(8);
    let mut index = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    for octet in &mut octets {
        // SAFETY: `octet` holds eight u32.
        let c = unsafe { _mm256_loadu_si256(octet.as_ptr().cast()) };
        let empty = _mm256_cmpeq_epi32(c, _mm256_setzero_si256());
        let mask = !_mm256_movemask_ps(_mm256_castsi256_ps(empty)) & 0xff;
        // Stored whatever the mask, without a branch: what an empty octet writes is past the
        // place, and written over by the next.
        let lanes = &COMPACT_LANES[mask as usize];
        // SAFETY: `lanes` holds eight u32; `len` ≤ the octet's first index, so the eight
        // places from `len` on are within the room asserted above.
        unsafe {
            let order = _mm256_loadu_si256(lanes.as_ptr().cast());
            let (c, i) = (
                _mm256_permutevar8x32_epi32(c, order),
                _mm256_permutevar8x32_epi32(index, order),
            );
            _mm256_storeu_si256(held.as_mut_ptr().add(len).cast(), c);
            _mm256_storeu_si256(bins.as_mut_ptr().add(len).cast(), i);
        }
        len += mask.count_ones() as usize;
        index = _mm256_add_epi32(index, _mm256_set1_epi32(8));
    }
    let start = counts.len() - octets.remainder().len();
    for (i, &c) in octets.remainder().iter().enumerate() {
        bins[len] = (start + i) as u32;
        held[len] = c;
        len += usize::from(c != 0);
    }
    len
}

/// The bins of one block of a histogram that hold something (`NonZero::blocks`).
#[derive(Clone, Copy, Debug)]
pub struct Held<'a> {
    bins: &'a [u32],
    counts: &'a [u32],
    start: usize,
}

impl Held<'_> {
    /// (bin within the block, count), in order.
    pub fn iter(&self) -> impl Iterator<Item = (usize, u32)> + '_ {
        self.bins
            .iter()
            .zip(self.counts)
            .map(|(&i, &c)| (i as usize - self.start, c))
    }

    pub fn len(&self) -> usize {
        self.bins.len()
    }

    pub fn is_empty(&self) -> bool {
        self.bins.is_empty()
    }

    /// Σ counts.
    pub fn total(&self) -> u64 {
        self.counts.iter().map(|&c| u64::from(c)).sum()
    }
}

/// Bins tested for holding anything at once (`for_nonzero`, `NonZero::fill`).
const NONZERO_BLOCK: usize = 16;

/// `f(i, counts[i])` for every bin `i` that holds something, in order. Blocks of empty bins
/// (most of a view's) are passed over by one vectorised test each.
#[inline(always)]
pub fn for_nonzero(counts: &[u32], mut f: impl FnMut(usize, u32)) {
    for (b, block) in counts.chunks(NONZERO_BLOCK).enumerate() {
        if block.iter().fold(0, |any, &c| any | c) == 0 {
            continue;
        }
        for (i, &c) in block.iter().enumerate() {
            if c != 0 {
                f(b * NONZERO_BLOCK + i, c);
            }
        }
    }
}

/// The share of a bin that a histogram feature stands for, before normalisation.
#[inline]
pub fn feature_mass(f: f32) -> f64 {
    f64::from(f.max(0.0)).exp_m1() * f64::from(LOG_EPSILON)
}

/// The share of each bin that histogram features stand for, normalised to sum to 1.
pub fn feature_distribution(features: &[f32], out: &mut [f64]) {
    let mut total = 0.0;
    for (o, &f) in out.iter_mut().zip(features) {
        *o = feature_mass(f);
        total += *o;
    }
    normalise(out, total);
}

/// `out` divided by `total`, or uniform when it holds nothing.
pub fn normalise(out: &mut [f64], total: f64) {
    if total > 0.0 {
        out.iter_mut().for_each(|o| *o /= total);
    } else {
        let n = out.len() as f64;
        out.iter_mut().for_each(|o| *o = 1.0 / n);
    }
}

fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [x, y, z, w] = q;
    // v + 2w(u×v) + 2u×(u×v), u = (x, y, z)
    let u = [x, y, z];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let t = cross(u, v).map(|c| 2.0 * c);
    let ut = cross(u, t);
    [
        v[0] + w * t[0] + ut[0],
        v[1] + w * t[1] + ut[1],
        v[2] + w * t[2] + ut[2],
    ]
}

/// Position × `pose_weight`, then the camera's forward and up directions (the pose's axes
/// that are forward and up under `axes`) × `orientation_weight`.
pub fn pose_features(pose: &Pose, layout: &FeatureLayout, axes: CameraAxes, out: &mut [f32]) {
    let (forward, up) = match axes {
        CameraAxes::ForwardX => ([1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        CameraAxes::Optical => ([0.0, 0.0, 1.0], [0.0, -1.0, 0.0]),
    };
    let forward = rotate(pose.orientation, forward);
    let up = rotate(pose.orientation, up);
    let pw = f64::from(layout.pose_weight);
    let ow = f64::from(layout.orientation_weight);
    for k in 0..3 {
        out[k] = (pose.position[k] * pw) as f32;
        out[3 + k] = (forward[k] * ow) as f32;
        out[6 + k] = (up[k] * ow) as f32;
    }
}

/// D(actual ‖ expected), both smoothed by `KL_SMOOTHING` counts a bin; `expected` is a
/// distribution (sums to 1), scaled here to the actual total.
pub fn kl_divergence(actual: &[u32], pixels: u64, expected: &[f64]) -> f64 {
    let n = actual.len() as f64;
    let total = pixels as f64 + n * KL_SMOOTHING;
    let mut kl = 0.0;
    for (&c, &e) in actual.iter().zip(expected) {
        let p = (f64::from(c) + KL_SMOOTHING) / total;
        let q = (e * pixels as f64 + KL_SMOOTHING) / total;
        kl += p * (p / q).ln();
    }
    kl.max(0.0)
}

/// The additive smoothing of a strip's (or cell's) histograms, per bin: `KL_SMOOTHING` shared
/// among the `cells`, so that a cell's histogram is smoothed as much, relative to its pixels,
/// as a whole frame's.
pub fn strip_smoothing(cells: usize) -> f64 {
    KL_SMOOTHING / cells.max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout() -> FeatureLayout {
        FeatureLayout {
            hist_dims: 8,
            pose_weight: 1.0,
            orientation_weight: 1.0,
        }
    }

    #[test]
    fn features_round_trip_to_the_distribution() {
        let counts = [0u32, 10, 30, 60, 0, 0, 0, 900];
        let mut f = [0.0f32; 8];
        histogram_features(&counts, 1000, &mut f);
        assert_eq!(f[0], 0.0);
        assert!(f[7] > f[3] && f[3] > f[1]);
        let mut p = [0.0f64; 8];
        feature_distribution(&f, &mut p);
        for (c, p) in counts.iter().zip(p) {
            assert!((f64::from(*c) / 1000.0 - p).abs() < 1e-4, "{c} {p}");
        }
    }

    #[test]
    fn histogram_features_are_finite_whatever_the_counts() {
        // `Memory::assess` checks only a pose's features for this reason.
        let counts = [u32::MAX, 1, 0, u32::MAX, 7, 0, 0, u32::MAX];
        for pixels in [0, 1, 2, u64::MAX] {
            let mut f = [f32::NAN; 8];
            histogram_features(&counts, pixels, &mut f);
            assert!(f.iter().all(|v| v.is_finite()), "{pixels} pixels: {f:?}");
        }
    }

    #[test]
    fn the_feature_table_gives_the_features_computed_one_by_one() {
        let counts: Vec<u32> = (0..9000u32).map(|i| (i * 7919) % 9000 * (i % 3)).collect();
        let mut table = FeatureTable::default();
        for pixels in [40_000u64, 83_000, 40_000] {
            let (mut want, mut got) = (vec![0.0; counts.len()], vec![f32::NAN; counts.len()]);
            histogram_features(&counts, pixels, &mut want);
            let norm2 = table.features(&NonZero::of(&counts), pixels, &mut got);
            assert_eq!(got, want, "{pixels} pixels");
            let dense: f32 = want.iter().map(|v| v * v).sum();
            assert_eq!(norm2.to_bits(), dense.to_bits(), "{pixels} pixels");
            // The table's own vector, cleared only where the last frame (another) wrote.
            let (frame, norm2) = table.frame_features(&NonZero::of(&counts), pixels, counts.len());
            assert_eq!(frame, &want[..], "{pixels} pixels");
            assert_eq!(norm2.to_bits(), dense.to_bits(), "{pixels} pixels");
            let other: Vec<u32> = counts.iter().map(|&c| (c + 1) % 5).collect();
            table.frame_features(&NonZero::of(&other), pixels, counts.len());
        }
    }

    #[test]
    fn headings_359_and_1_degrees_are_close() {
        let yaw = |deg: f64| {
            let a = deg.to_radians() / 2.0;
            Pose {
                position: [0.0; 3],
                orientation: [0.0, 0.0, a.sin(), a.cos()],
            }
        };
        let f = |deg| {
            let mut out = [0.0f32; POSE_DIMS];
            pose_features(&yaw(deg), &layout(), CameraAxes::ForwardX, &mut out);
            out
        };
        let d = |a: [f32; 9], b: [f32; 9]| crate::gng::squared_distance(&a, &b).sqrt();
        assert!(d(f(359.0), f(1.0)) < 0.05);
        assert!(d(f(90.0), f(270.0)) > 1.9);
    }

    #[test]
    fn kl_is_zero_for_the_expected_histogram_and_grows_with_change() {
        let counts = [100u32, 200, 300, 400];
        let expected = [0.1, 0.2, 0.3, 0.4];
        assert!(kl_divergence(&counts, 1000, &expected) < 1e-12);
        let changed = [100u32, 200, 100, 600];
        let more = [0u32, 0, 0, 1000];
        let a = kl_divergence(&changed, 1000, &expected);
        let b = kl_divergence(&more, 1000, &expected);
        assert!(a > 0.05 && b > a, "{a} {b}");
        // An empty expected bin stays finite.
        assert!(kl_divergence(&[1000, 0, 0, 0], 1000, &[0.0, 0.5, 0.5, 0.0]).is_finite());
    }

    #[test]
    fn the_held_bins_are_found_alike_with_and_without_vectors() {
        let mut rng = crate::gng::SplitMix(0x853c_49e6_748f_ea9b);
        let mut next = move || rng.next_u64();
        for len in [0, 1, 7, 8, 9, 16, 17, 100, 1003] {
            for density in [0, 3, 50, 97, 100] {
                let counts: Vec<u32> = (0..len)
                    .map(|_| {
                        let n = next();
                        if n % 100 < density {
                            (n >> 8) as u32 % 1000 + 1
                        } else {
                            0
                        }
                    })
                    .collect();
                let mut plain = (vec![0; len + 8], vec![0; len + 8]);
                let n = compact(&counts, &mut plain.0, &mut plain.1);
                let want: Vec<(u32, u32)> = (0..len as u32)
                    .zip(counts.iter().copied())
                    .filter(|&(_, c)| c != 0)
                    .collect();
                let got: Vec<(u32, u32)> = plain.0[..n]
                    .iter()
                    .copied()
                    .zip(plain.1[..n].iter().copied())
                    .collect();
                assert_eq!(got, want, "{len} bins, {density} % held");
                #[cfg(target_arch = "x86_64")]
                if crate::simd::level().avx2() {
                    let mut vector = (vec![0; len + 8], vec![0; len + 8]);
                    // SAFETY: the level is AVX2 only when the CPU has it.
                    let m = unsafe { compact_avx2(&counts, &mut vector.0, &mut vector.1) };
                    assert_eq!(
                        (&vector.0[..m], &vector.1[..m]),
                        (&plain.0[..n], &plain.1[..n]),
                        "{len} bins, {density} % held"
                    );
                }
            }
        }
    }

    #[test]
    fn the_held_bins_are_those_that_hold_something_from_frame_to_frame() {
        // Dense, then sparser and shorter, then empty: each fill is the plain filter of its
        // counts, whatever the one before left in the room.
        let dense: Vec<u32> = (0..100).map(|i| (i * 7 % 5) as u32).collect();
        let sparse: Vec<u32> = (0..70).map(|i| u32::from(i % 17 == 3) * 9).collect();
        let mut held = NonZero::default();
        for counts in [&dense[..], &sparse, &[0; 40], &dense] {
            held.fill(counts);
            let want: Vec<(usize, u32)> = counts
                .iter()
                .enumerate()
                .filter(|&(_, &c)| c != 0)
                .map(|(i, &c)| (i, c))
                .collect();
            assert_eq!(held.iter().collect::<Vec<_>>(), want);
            let blocks: Vec<Vec<(usize, u32)>> = held
                .blocks(10, counts.len() / 10)
                .map(|b| b.iter().collect())
                .collect();
            for (k, block) in blocks.iter().enumerate() {
                let within: Vec<(usize, u32)> = want
                    .iter()
                    .filter(|&&(i, _)| i / 10 == k)
                    .map(|&(i, c)| (i - k * 10, c))
                    .collect();
                assert_eq!(block, &within, "block {k}");
            }
        }
    }
}
