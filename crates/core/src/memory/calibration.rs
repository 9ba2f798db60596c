// SPDX-License-Identifier: MPL-2.0
// The automatic threshold (paper V, the adaptive policy it leaves to future work). Calibration
// scores unchanged footage and keeps, per unit, a sample of the scores it gave. A frame's
// threshold is set from the scores of its unit's neighbourhood: its own and those of the
// units nearest it in the network (breadth first along the edges, which join the views seen
// one after another), until `POOL_SCORES` scores are pooled. A unit seen often stands on its
// own scores; one seen rarely borrows from its neighbours; none is left with two scores, and
// none is judged by the place at the other end of the building.
//
// The rule users think in is a false-alarm rate: the threshold is the score that a share
// `rate` of the pool exceeds. Scores have a heavy tail, so the quantile is not taken from the
// few highest scores themselves: above the pool's (1 − `TAIL_SHARE`) quantile u the excesses are
// fitted with an exponential tail (peaks over a threshold, a generalised Pareto of shape 0),
// and the threshold is u + σ·ln(TAIL_SHARE / rate), σ the mean excess. The σ rule of earlier
// versions (mean + k·σ of the pool) stays as `ThresholdRule::Sigma`.

use super::Memory;

/// Scores kept per unit, at most (a uniform sample of all it gave, by reservoir sampling).
pub const MAX_UNIT_SCORES: usize = 64;
/// The share of the pool above the tail's start.
pub const TAIL_SHARE: f64 = 0.1;
/// A neighbourhood pools this many scores when the network has them: ten or more excesses
/// for the tail fit.
pub const POOL_SCORES: usize = 200;
/// Fewer pooled scores than this make no threshold.
pub const MIN_SCORES: usize = 2;
/// A calibration walk whose mean score is under this share of the learning walk's revisits'
/// repeats the learning walk rather than walking again: on `tum-fr1-rpy` the odd frames of
/// the learnt even ones score 0.30 of the revisits (a walk of its own, the next third: 0.72;
/// the room of photographs' calibration walk: 0.69).
pub const REPEATED_WALK: f64 = 0.5;

/// How the automatic threshold is set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ThresholdRule {
    /// The score a share `rate` of unchanged frames at the place exceeds.
    FalseAlarmRate(f64),
    /// The mean + `k` standard deviations of the place's scores.
    Sigma(f64),
}

/// Running count, mean and variance of a unit's scores on unchanged footage (Welford): every
/// score counts here, also when the sample has no room for it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UnitStats {
    pub count: u64,
    pub mean: f64,
    pub m2: f64,
}

impl UnitStats {
    pub fn add(&mut self, x: f64) {
        // Counts come from model files too: they saturate rather than wrap.
        self.count = self.count.saturating_add(1);
        let delta = x - self.mean;
        self.mean += delta / self.count as f64;
        self.m2 += delta * (x - self.mean);
    }

    pub fn merge(&mut self, other: &UnitStats) {
        if other.count == 0 {
            return;
        }
        let n = self.count.saturating_add(other.count);
        let delta = other.mean - self.mean;
        self.mean += delta * other.count as f64 / n as f64;
        self.m2 += other.m2 + delta * delta * self.count as f64 * other.count as f64 / n as f64;
        self.count = n;
    }

    pub fn std_dev(&self) -> f64 {
        if self.count < 2 {
            0.0
        } else {
            (self.m2 / (self.count - 1) as f64).sqrt()
        }
    }
}

/// One unit's calibration: its statistics and a sample of its scores.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UnitCalibration {
    pub stats: UnitStats,
    pub scores: Vec<f32>,
}

impl UnitCalibration {
    /// Takes a score; `draw` is a uniform draw (for the reservoir) in 0..2⁶⁴.
    pub fn add(&mut self, score: f64, draw: u64) {
        self.stats.add(score);
        if self.scores.len() < MAX_UNIT_SCORES {
            self.scores.push(score as f32);
        } else {
            // Reservoir sampling: the new score replaces a kept one with probability k/n.
            let slot = ((u128::from(draw) * u128::from(self.stats.count)) >> 64) as usize;
            if slot < MAX_UNIT_SCORES {
                self.scores[slot] = score as f32;
            }
        }
    }

    /// Takes another unit's calibration in (the units merged).
    pub fn absorb(&mut self, other: UnitCalibration) {
        self.stats.merge(&other.stats);
        self.scores.extend(other.scores);
        if self.scores.len() > MAX_UNIT_SCORES {
            // Keep an even spread of the sorted scores.
            self.scores.sort_by(f32::total_cmp);
            let n = self.scores.len();
            self.scores = (0..MAX_UNIT_SCORES)
                .map(|i| self.scores[i * n / MAX_UNIT_SCORES])
                .collect();
        }
    }
}

/// The threshold of a pool of scores under `rule`; `None` with fewer than `MIN_SCORES`.
pub fn pool_threshold(scores: &mut [f32], stats: &UnitStats, rule: ThresholdRule) -> Option<f64> {
    match rule {
        ThresholdRule::Sigma(k) => {
            (stats.count >= MIN_SCORES as u64).then(|| stats.mean + k * stats.std_dev())
        }
        ThresholdRule::FalseAlarmRate(rate) => tail_quantile(scores, rate),
    }
}

/// Which of a unit's calibrations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Sample {
    /// A calibration walk's (`calibrate`).
    Calibration = 0,
    /// The learning walk's own returns to places it had learnt (`learn`).
    Revisits = 1,
}

/// Whether a sample's pools are all of it (`Memory::everything_of`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Everything {
    /// No: each unit's neighbourhood is searched.
    Not,
    /// Yes, and this is every unit's threshold.
    Threshold(Option<f64>),
}

impl Memory {
    /// Records a calibration score for `unit`.
    pub fn record(&mut self, unit: usize, score: f64) {
        let draw = self.rng.next_u64();
        if let Some(c) = self.calibration.get_mut(unit) {
            c.add(score, draw);
            self.forget_thresholds();
        }
    }

    /// Records the score of a learning frame that came back to `unit`'s place
    /// (`assess_revisit`).
    pub fn record_revisit(&mut self, unit: usize, score: f64) {
        let draw = self.rng.next_u64();
        if let Some(c) = self.revisits.get_mut(unit) {
            c.add(score, draw);
            self.forget_thresholds();
        }
    }

    /// Forgets a calibration walk's scores (before a new one); the learning walk's stay.
    pub fn clear_calibration(&mut self) {
        self.calibration
            .iter_mut()
            .for_each(|c| *c = UnitCalibration::default());
        self.forget_thresholds();
    }

    /// Calibration scores recorded, over all units, a calibration walk's and the learning
    /// walk's revisits.
    pub fn calibration_scores(&self) -> u64 {
        self.calibration
            .iter()
            .chain(&self.revisits)
            .fold(0u64, |n, c| n.saturating_add(c.stats.count))
    }

    /// Whether the calibration keeps scores (models of format 2 kept only their statistics,
    /// which the σ rule can use but not the false-alarm rate).
    pub fn has_calibration_samples(&self) -> bool {
        self.calibration
            .iter()
            .chain(&self.revisits)
            .any(|c| !c.scores.is_empty())
    }

    /// The automatic threshold for a frame attributed to `unit`, under `rule`, from the
    /// unchanged scores of the unit's neighbourhood; `None` when uncalibrated. A calibration
    /// walk and the learning walk's revisits are pooled apart. A calibration walk of its own
    /// sets the threshold (it is scored against the whole memory, as detection will be; the
    /// revisits were scored against the memory as it stood, and run higher). One that
    /// repeats the learning walk (its odd frames, say) scores far below the revisits, lower
    /// than a new walk will: then the higher of the two thresholds holds. Without a
    /// calibration walk the revisits' threshold holds.
    pub fn threshold(&mut self, unit: usize, rule: ThresholdRule) -> Option<f64> {
        if unit >= self.gng.len() {
            return None;
        }
        if self.thresholds_rule != Some(rule) {
            self.thresholds_rule = Some(rule);
            self.forget_thresholds();
        }
        let cached = self.thresholds[unit];
        if !cached.is_nan() {
            return cached.is_finite().then_some(f64::from(cached));
        }
        let walk = self.pooled_threshold(unit, Sample::Calibration, rule);
        let returns = self.pooled_threshold(unit, Sample::Revisits, rule);
        let t = match (walk, returns) {
            (Some(w), Some(r)) if self.repeated_walk() => Some(w.max(r)),
            (Some(w), _) => Some(w),
            (None, r) => r,
        };
        self.thresholds[unit] = t.map_or(f32::INFINITY, |t| t as f32);
        t
    }

    /// Whether the calibration walk repeats the learning one: a property of the walk, so
    /// judged on all its scores against all the revisits (`REPEATED_WALK`).
    fn repeated_walk(&mut self) -> bool {
        if let Some(r) = self.repeated_walk {
            return r;
        }
        let total = |pools: &[UnitCalibration]| {
            let mut all = UnitStats::default();
            pools.iter().for_each(|c| all.merge(&c.stats));
            all
        };
        let (walk, returns) = (total(&self.calibration), total(&self.revisits));
        let r = walk.count > 0 && returns.count > 0 && walk.mean < REPEATED_WALK * returns.mean;
        self.repeated_walk = Some(r);
        r
    }

    /// The threshold of `unit`'s pool of `sample` under `rule`.
    fn pooled_threshold(
        &mut self,
        unit: usize,
        sample: Sample,
        rule: ThresholdRule,
    ) -> Option<f64> {
        let everything = match self.everything[sample as usize] {
            Some(e) => e,
            None => {
                let e = self.everything_of(sample, rule);
                self.everything[sample as usize] = Some(e);
                e
            }
        };
        match everything {
            Everything::Threshold(t) => t,
            Everything::Not => {
                let (mut scores, stats) = self.pool(unit, sample);
                pool_threshold(&mut scores, &stats, rule)
            }
        }
    }

    /// Whether every unit's pool of `sample` is all the memory holds of it, and then its
    /// threshold: when the memory keeps fewer than `POOL_SCORES` of them, no neighbourhood
    /// is enough, and the search for more (breadth first, then ever more units nearest in
    /// pose) goes through every unit. At 100,000 units that took half a second for each
    /// place met, the revisits of a model learnt without them being the usual case. Pooled
    /// in the units' order: the false-alarm rate's quantile sorts the scores, so it is the
    /// one of the search; the σ rule's sums may differ in their last bits.
    fn everything_of(&self, sample: Sample, rule: ThresholdRule) -> Everything {
        let pools = match sample {
            Sample::Calibration => &self.calibration,
            Sample::Revisits => &self.revisits,
        };
        let kept: usize = pools.iter().map(|c| c.scores.len()).sum();
        // Counts saturate, as `UnitStats` does: a model file may hold any.
        let count = pools
            .iter()
            .fold(0u64, |n, c| n.saturating_add(c.stats.count));
        // The search stops at enough kept scores, or, keeping none, at enough counted.
        if kept >= POOL_SCORES || (kept == 0 && count >= POOL_SCORES as u64) {
            return Everything::Not;
        }
        let mut scores = Vec::with_capacity(kept);
        let mut stats = UnitStats::default();
        for c in pools {
            scores.extend_from_slice(&c.scores);
            stats.merge(&c.stats);
        }
        Everything::Threshold(pool_threshold(&mut scores, &stats, rule))
    }

    /// Thresholds are pooled afresh when next asked for.
    pub(super) fn forget_thresholds(&mut self) {
        self.thresholds.fill(f32::NAN);
        self.repeated_walk = None;
        self.everything = [None; 2];
    }

    fn sample(&self, unit: usize, sample: Sample) -> &UnitCalibration {
        match sample {
            Sample::Calibration => &self.calibration[unit],
            Sample::Revisits => &self.revisits[unit],
        }
    }

    /// The calibration of `unit`'s neighbourhood: its own and its neighbours' in the network,
    /// breadth first, until `POOL_SCORES` scores are pooled; a part of the network cut off
    /// from the rest with fewer is topped up from the units nearest in pose.
    fn pool(&mut self, unit: usize, sample: Sample) -> (Vec<f32>, UnitStats) {
        let mut scores: Vec<f32> = Vec::new();
        let mut stats = UnitStats::default();
        let mut seen = std::collections::HashSet::from([unit]);
        let mut queue = std::collections::VecDeque::from([unit]);
        let enough = |scores: &Vec<f32>, stats: &UnitStats| {
            scores.len() >= POOL_SCORES || stats.count as usize >= POOL_SCORES && scores.is_empty()
        };
        while let Some(u) = queue.pop_front() {
            let c = self.sample(u, sample);
            scores.extend_from_slice(&c.scores);
            stats.merge(&c.stats);
            if enough(&scores, &stats) {
                return (scores, stats);
            }
            for n in self.gng.neighbours(u) {
                if seen.insert(n) {
                    queue.push_back(n);
                }
            }
        }
        let q = *self.gng.weights().pose(unit);
        let mut k = 64;
        loop {
            let near = self.nearest_in_pose(&q, k);
            for &(u, _) in &near {
                if seen.insert(u) {
                    let c = self.sample(u, sample);
                    scores.extend_from_slice(&c.scores);
                    stats.merge(&c.stats);
                    if enough(&scores, &stats) {
                        return (scores, stats);
                    }
                }
            }
            if near.len() < k {
                return (scores, stats);
            }
            k *= 4;
        }
    }
}

/// The score a share `rate` of `scores` exceeds: the empirical quantile at and above
/// `TAIL_SHARE`, an exponential fit of the tail beyond it (see the head of this file).
pub fn tail_quantile(scores: &mut [f32], rate: f64) -> Option<f64> {
    let n = scores.len();
    if n < MIN_SCORES {
        return None;
    }
    scores.sort_by(f32::total_cmp);
    let quantile = |share: f64| {
        // The smallest score that at most `share` of the pool exceed.
        let k = ((1.0 - share) * n as f64).ceil() as usize;
        f64::from(scores[k.clamp(1, n) - 1])
    };
    if rate >= TAIL_SHARE {
        return Some(quantile(rate));
    }
    let u = quantile(TAIL_SHARE);
    let excesses: Vec<f64> = scores
        .iter()
        .map(|&s| f64::from(s) - u)
        .filter(|&e| e > 0.0)
        .collect();
    if excesses.is_empty() {
        return Some(u);
    }
    let sigma = excesses.iter().sum::<f64>() / excesses.len() as f64;
    let above = excesses.len() as f64 / n as f64;
    Some(u + sigma * (above / rate).ln().max(0.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gng::SplitMix;

    #[test]
    fn welford_merges_like_one_pass() {
        let xs = [1.0, 2.0, 4.0, 8.0, 16.0, 3.0];
        let mut all = UnitStats::default();
        xs.iter().for_each(|&x| all.add(x));
        let (mut a, mut b) = (UnitStats::default(), UnitStats::default());
        xs[..2].iter().for_each(|&x| a.add(x));
        xs[2..].iter().for_each(|&x| b.add(x));
        a.merge(&b);
        assert!((a.mean - all.mean).abs() < 1e-12 && (a.m2 - all.m2).abs() < 1e-9);
        let mean = xs.iter().sum::<f64>() / 6.0;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / 5.0;
        assert!((all.std_dev() - var.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn the_tail_fit_finds_the_quantile_of_an_exponential_tail() {
        // Scores 1 + Exp(0.2): the share above t is exp(−(t − 1)/0.2).
        let mut rng = SplitMix(3);
        let mut scores: Vec<f32> = (0..20_000)
            .map(|_| {
                let u = ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
                (1.0 - 0.2 * u.ln()) as f32
            })
            .collect();
        for rate in [0.05f64, 0.01, 0.001] {
            let want = 1.0 - 0.2 * rate.ln();
            let got = tail_quantile(&mut scores, rate).unwrap();
            assert!((got - want).abs() < 0.03, "rate {rate}: {got} {want}");
        }
        // At and above the tail's start it is the empirical quantile.
        let got = tail_quantile(&mut scores, 0.2).unwrap();
        assert!((got - (1.0 - 0.2 * 0.2f64.ln())).abs() < 0.02, "{got}");
        assert_eq!(tail_quantile(&mut [1.0], 0.01), None);
    }

    #[test]
    fn a_full_sample_stays_uniform_and_counts_everything() {
        let mut c = UnitCalibration::default();
        let mut rng = SplitMix(1);
        for i in 0..10_000 {
            c.add(f64::from(i), rng.next_u64());
        }
        assert_eq!(c.scores.len(), MAX_UNIT_SCORES);
        assert_eq!(c.stats.count, 10_000);
        let mean = c.scores.iter().map(|&s| f64::from(s)).sum::<f64>() / MAX_UNIT_SCORES as f64;
        assert!((mean - 5000.0).abs() < 1000.0, "{mean}");
        let mut d = UnitCalibration::default();
        d.add(1.0, 0);
        c.absorb(d);
        assert_eq!(c.scores.len(), MAX_UNIT_SCORES);
        assert_eq!(c.stats.count, 10_001);
    }
}
