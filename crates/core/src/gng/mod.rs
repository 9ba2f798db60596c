// SPDX-License-Identifier: MPL-2.0
// Growing Neural Gas (Fritzke, "A Growing Neural Gas Network Learns Topologies", NIPS 1995)
// and the Grow-When-Required network (Marsland, Shapiro & Nehmzow, "A self-organising network
// that grows when required", Neural Networks 2002), online, one input at a time. Plain Rust,
// over any storage of the units' weights (`Weights`): dense vectors here, the memory's compact
// units in `memory::units`.
//
// GNG, each input: find the nearest unit s1 and the second nearest s2; age s1's edges; add the
// *squared* distance to s1's error; move s1 by ε_b and its neighbours by ε_n towards the
// input; refresh (or create) the edge s1–s2; drop edges older than a_max and units left with
// no edge. Every λ inputs, while below `max_units`, insert a unit halfway between the unit q of
// largest error and its neighbour f of largest error, rewire q–r–f, and scale the errors of q
// and f by α (r takes q's new error). Every input, all errors decay by d.
//
// GWR, each input: s1 and s2 as above, and the edge s1–s2 refreshed. When the input is further
// than the insertion threshold from s1, it is badly represented: a unit r is inserted at the
// input itself, wired to s1 and s2 in place of their edge. Otherwise s1 moves by ε_b·h(s1) and
// its neighbours by ε_n·h(n) towards the input, h the habituation of a firing counter
// (Marsland's dh = τ(α(1 − h) − 1) per firing): a unit settles as it keeps firing. Then s1's
// edges age, and old edges and lone units go. A revisited place finds units within the
// threshold and adds nothing; a new place adds units as it is seen.
//
// Two departures from Marsland, for a memory of the views of a video: r is the input itself
// (his is halfway between s1 and the input), a view that was seen rather than a blend of two;
// and insertion does not wait for s1 to be habituated. His inputs are independent samples of a
// distribution, where a fresh unit must be trained before another is added beside it; a
// video's frames follow each other, r is already the view, and waiting left gaps along the
// path that a second walk over the same footage filled (plugin-docs/gngmemory.md).
//
// A mask restricts which dimensions the distances (and the adaptation) use, so that inputs
// missing part of their features (a frame without a pose) still learn from the rest.

use std::ops::Range;

/// GNG rates and ages.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GngParams {
    /// ε_b: how far the winner moves towards the input.
    pub eps_b: f32,
    /// ε_n: how far the winner's neighbours move.
    pub eps_n: f32,
    /// λ: inputs between insertions (GNG).
    pub lambda: u32,
    /// a_max: the age at which an edge is dropped.
    pub max_age: u32,
    /// α: error scaling of the two units a new one is put between (GNG).
    pub alpha: f32,
    /// d: error decay per input (GNG).
    pub decay: f32,
    /// Units never exceed this.
    pub max_units: u32,
}

impl Default for GngParams {
    fn default() -> Self {
        GngParams {
            eps_b: 0.05,
            eps_n: 0.0006,
            lambda: 100,
            max_age: 50,
            alpha: 0.5,
            decay: 0.995,
            max_units: 500,
        }
    }
}

/// GWR habituation per firing, of the winner and of its neighbours (Marsland's τ_b, τ_n), and
/// its α: h falls from 1 towards 1 − 1/α, below 0.1 after 8 firings as a winner.
pub const TAU_WINNER: f32 = 0.3;
pub const TAU_NEIGHBOUR: f32 = 0.1;
pub const HABITUATION_ALPHA: f32 = 1.05;

/// A small deterministic generator (splitmix64), so that a given seed gives a given network.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SplitMix(pub u64);

impl SplitMix {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [-1, 1).
    pub fn signed_unit(&mut self) -> f32 {
        ((self.next_u64() >> 40) as f32 / (1u64 << 23) as f32) - 1.0
    }
}

/// An undirected edge with its age.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Edge {
    pub a: u32,
    pub b: u32,
    pub age: u32,
}

/// Squared Euclidean distance.
#[inline(always)]
pub fn squared_distance(a: &[f32], b: &[f32]) -> f32 {
    // 32 independent sums: four vector registers' worth, so the additions do not wait on
    // each other and the loop vectorises.
    const LANES: usize = 32;
    let mut acc = [0.0f32; LANES];
    let mut ca = a.chunks_exact(LANES);
    let mut cb = b.chunks_exact(LANES);
    for (x, y) in (&mut ca).zip(&mut cb) {
        for k in 0..LANES {
            let d = x[k] - y[k];
            acc[k] += d * d;
        }
    }
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| (x - y) * (x - y))
        .sum();
    acc.iter().sum::<f32>() + tail
}

/// The two units nearest an input among those offered, as `Weights::nearest_two` returns them.
#[derive(Clone, Copy, Debug)]
pub struct NearestTwo([(usize, f32); 2]);

impl Default for NearestTwo {
    fn default() -> Self {
        NearestTwo([(usize::MAX, f32::INFINITY); 2])
    }
}

impl NearestTwo {
    /// The squared distance a unit must beat to be one of the two: a partial sum past it
    /// can stop.
    #[inline(always)]
    pub fn second(&self) -> f32 {
        self.0[1].1
    }

    /// Offers `unit` at squared distance `d`. A NaN or infinite `d` is never taken: both
    /// comparisons fail, so an input whose distances all overflowed finds no winner.
    #[inline(always)]
    pub fn offer(&mut self, unit: usize, d: f32) {
        if d < self.0[0].1 {
            self.0[1] = self.0[0];
            self.0[0] = (unit, d);
        } else if d < self.0[1].1 {
            self.0[1] = (unit, d);
        }
    }

    /// The nearest and the second (`usize::MAX` when only one was offered), if any was.
    pub fn get(self) -> Option<[(usize, f32); 2]> {
        (self.0[0].0 != usize::MAX).then_some(self.0)
    }
}

/// How a network's units' weights are stored.
pub trait Weights {
    fn len(&self) -> usize;

    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Dimensions of a unit.
    fn dim(&self) -> usize;

    /// The nearest and the second nearest of `candidates` (every unit when `None`) to `x` over
    /// the dimensions in `mask`, with their squared distances; the second is `usize::MAX` when
    /// there is only one. `None` when there is no candidate.
    fn nearest_two(
        &self,
        x: &[f32],
        mask: Range<usize>,
        candidates: Option<&[usize]>,
    ) -> Option<[(usize, f32); 2]>;

    /// Moves `unit` by `rate` of the way towards `x` in the dimensions of `mask`.
    fn move_towards(&mut self, unit: usize, x: &[f32], mask: &Range<usize>, rate: f32);

    /// Appends a unit at `x`.
    fn push(&mut self, x: &[f32]);

    /// The weights of `unit` into `out` (`dim` long).
    fn get(&self, unit: usize, out: &mut [f32]);

    /// Replaces the weights of `unit` by `x`.
    fn set(&mut self, unit: usize, x: &[f32]);

    /// Removes `unit`, moving the last unit into its place.
    fn swap_remove(&mut self, unit: usize);
}

/// Weights as one dense vector per unit.
#[derive(Clone, Debug, PartialEq)]
pub struct DenseWeights {
    dim: usize,
    data: Vec<f32>,
    // Chosen once: the distance loop compiled for AVX2 when the CPU has it.
    avx2: bool,
}

impl DenseWeights {
    pub fn new(dim: usize) -> Self {
        Self::from_vec(dim, Vec::new())
    }

    /// Units from their weights, one after another.
    pub fn from_vec(dim: usize, data: Vec<f32>) -> Self {
        DenseWeights {
            dim,
            data,
            avx2: crate::simd::level().avx2(),
        }
    }

    pub fn weight(&self, unit: usize) -> &[f32] {
        &self.data[unit * self.dim..(unit + 1) * self.dim]
    }

    pub fn as_slice(&self) -> &[f32] {
        &self.data
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn nearest_two_avx2(
        &self,
        x: &[f32],
        mask: Range<usize>,
        candidates: Option<&[usize]>,
    ) -> Option<[(usize, f32); 2]> {
        self.nearest_two_generic(x, mask, candidates)
    }

    #[inline(always)]
    fn nearest_two_generic(
        &self,
        x: &[f32],
        mask: Range<usize>,
        candidates: Option<&[usize]>,
    ) -> Option<[(usize, f32); 2]> {
        // Distances are summed a block at a time, and a unit is dropped as soon as its
        // partial sum passes the second best: most units are ruled out early.
        const BLOCK: usize = 256;
        let x = &x[mask.clone()];
        let mut best = NearestTwo::default();
        let mut consider = |unit: usize| {
            let w = &self.weight(unit)[mask.clone()];
            let mut d = 0.0;
            for (wb, xb) in w.chunks(BLOCK).zip(x.chunks(BLOCK)) {
                d += squared_distance(wb, xb);
                if d >= best.second() {
                    break;
                }
            }
            best.offer(unit, d);
        };
        match candidates {
            Some(c) => c.iter().for_each(|&u| consider(u)),
            None => (0..self.len()).for_each(consider),
        }
        best.get()
    }
}

impl Weights for DenseWeights {
    fn len(&self) -> usize {
        self.data.len() / self.dim.max(1)
    }

    fn dim(&self) -> usize {
        self.dim
    }

    fn nearest_two(
        &self,
        x: &[f32],
        mask: Range<usize>,
        candidates: Option<&[usize]>,
    ) -> Option<[(usize, f32); 2]> {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only when the CPU has AVX2.
            return unsafe { self.nearest_two_avx2(x, mask, candidates) };
        }
        self.nearest_two_generic(x, mask, candidates)
    }

    fn move_towards(&mut self, unit: usize, x: &[f32], mask: &Range<usize>, rate: f32) {
        let w = &mut self.data[unit * self.dim..(unit + 1) * self.dim];
        for (wi, &xi) in w[mask.clone()].iter_mut().zip(&x[mask.clone()]) {
            *wi += rate * (xi - *wi);
        }
    }

    fn push(&mut self, x: &[f32]) {
        self.data.extend_from_slice(&x[..self.dim]);
    }

    fn get(&self, unit: usize, out: &mut [f32]) {
        out.copy_from_slice(self.weight(unit));
    }

    fn set(&mut self, unit: usize, x: &[f32]) {
        self.data[unit * self.dim..(unit + 1) * self.dim].copy_from_slice(&x[..self.dim]);
    }

    fn swap_remove(&mut self, unit: usize) {
        let last = self.len() - 1;
        if unit != last {
            let dim = self.dim;
            let (head, tail) = self.data.split_at_mut(last * dim);
            head[unit * dim..(unit + 1) * dim].copy_from_slice(&tail[..dim]);
        }
        self.data.truncate(last * self.dim);
    }
}

/// The network: units (their weights, accumulated errors, habituation and firings) and the
/// edges between them.
#[derive(Clone, Debug)]
pub struct Gng<W> {
    params: GngParams,
    weights: W,
    errors: Vec<f64>,
    habituation: Vec<f32>,
    wins: Vec<u32>,
    // Per unit: (neighbour, age).
    adjacency: Vec<Vec<(u32, u32)>>,
    inputs: u64,
    rng: SplitMix,
}

/// Two networks are equal when their units, edges (in any order) and state are.
impl<W: Weights + PartialEq> PartialEq for Gng<W> {
    fn eq(&self, other: &Self) -> bool {
        let sorted = |g: &Gng<W>| {
            let mut e = g.edges();
            e.sort_by_key(|e| (e.a, e.b));
            e
        };
        self.params == other.params
            && self.weights == other.weights
            && self.errors == other.errors
            && self.habituation == other.habituation
            && self.wins == other.wins
            && self.inputs == other.inputs
            && self.rng == other.rng
            && sorted(self) == sorted(other)
    }
}

/// What one learning step did to the units, so that owners of per-unit data can follow.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepReport {
    /// The winner (index after the step's removals).
    pub winner: usize,
    /// The winner's squared distance from the input, before the step.
    pub distance2: f32,
    /// A unit appended at the end.
    pub inserted: bool,
    /// Units whose weights moved (indices before the step's removals).
    pub moved: Vec<usize>,
    /// Units removed, in order, each by swap-remove: unit `removed` took the last unit's place.
    pub removed: Vec<usize>,
    /// The unit that stands for the input after the step (index after the removals): the
    /// winner, or a unit inserted at the input; and how far it moved towards the input (all
    /// the way from the winner for one inserted there).
    pub input_unit: usize,
    pub input_unit_moved: f32,
}

/// Why a learning step could not use an input. The input is left unlearnt and the network
/// unchanged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepError {
    /// A value of the input, in the dimensions learnt, is NaN or infinite.
    InputNotFinite,
    /// Fewer than two units are at a finite distance from the input: its squared distance
    /// overflowed, or the units' weights are not finite.
    NoFiniteDistance,
}

impl std::fmt::Display for StepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StepError::InputNotFinite => f.write_str("a feature of the input is not finite"),
            StepError::NoFiniteDistance => {
                f.write_str("fewer than two units are at a finite distance from the input")
            }
        }
    }
}

impl std::error::Error for StepError {}

/// The per-unit state of a network, for a model file: errors, habituation, firings.
pub struct UnitState {
    pub errors: Vec<f64>,
    pub habituation: Vec<f32>,
    pub wins: Vec<u32>,
}

impl<W: Weights> Gng<W> {
    /// An empty network over `weights` (which must hold no unit); the first input creates its
    /// two units.
    pub fn new(weights: W, params: GngParams, seed: u64) -> Self {
        Gng {
            params,
            weights,
            errors: Vec::new(),
            habituation: Vec::new(),
            wins: Vec::new(),
            adjacency: Vec::new(),
            inputs: 0,
            rng: SplitMix(seed),
        }
    }

    /// Rebuilds a network from its parts (a loaded model). The caller has checked them: as
    /// many of each per-unit value as units, and edges between units that exist.
    pub fn from_parts(
        weights: W,
        params: GngParams,
        state: UnitState,
        edges: &[Edge],
        inputs: u64,
        rng_state: u64,
    ) -> Self {
        let n = weights.len();
        let mut adjacency = vec![Vec::new(); n];
        for e in edges {
            adjacency[e.a as usize].push((e.b, e.age));
            adjacency[e.b as usize].push((e.a, e.age));
        }
        Gng {
            params,
            weights,
            errors: state.errors,
            habituation: state.habituation,
            wins: state.wins,
            adjacency,
            inputs,
            rng: SplitMix(rng_state),
        }
    }

    pub fn params(&self) -> &GngParams {
        &self.params
    }

    /// Rates may change while learning; `max_units` only limits future insertions.
    pub fn set_params(&mut self, params: GngParams) {
        self.params = params;
    }

    pub fn len(&self) -> usize {
        self.errors.len()
    }

    pub fn is_empty(&self) -> bool {
        self.errors.is_empty()
    }

    pub fn inputs(&self) -> u64 {
        self.inputs
    }

    pub fn rng_state(&self) -> u64 {
        self.rng.0
    }

    pub fn weights(&self) -> &W {
        &self.weights
    }

    pub fn weights_mut(&mut self) -> &mut W {
        &mut self.weights
    }

    pub fn error(&self, unit: usize) -> f64 {
        self.errors[unit]
    }

    pub fn errors(&self) -> &[f64] {
        &self.errors
    }

    pub fn habituation(&self) -> &[f32] {
        &self.habituation
    }

    /// How often each unit has won.
    pub fn wins(&self) -> &[u32] {
        &self.wins
    }

    pub fn neighbours(&self, unit: usize) -> impl Iterator<Item = usize> + '_ {
        self.adjacency[unit].iter().map(|&(n, _)| n as usize)
    }

    /// Every edge once (a < b).
    pub fn edges(&self) -> Vec<Edge> {
        let mut out = Vec::new();
        for (a, list) in self.adjacency.iter().enumerate() {
            for &(b, age) in list {
                if (a as u32) < b {
                    out.push(Edge {
                        a: a as u32,
                        b,
                        age,
                    });
                }
            }
        }
        out
    }

    /// Bytes the network's own per-unit state takes on the heap (the weights not counted).
    pub fn state_heap_bytes(&self) -> usize {
        let per_unit = 8 + 4 + 4 + std::mem::size_of::<Vec<(u32, u32)>>();
        let edges: usize = self
            .adjacency
            .iter()
            .map(|l| l.capacity() * 8 + if l.capacity() > 0 { 16 } else { 0 })
            .sum();
        self.len() * per_unit + edges
    }

    /// The nearest and second nearest units to `x` over `mask` (see `Weights::nearest_two`).
    pub fn nearest_two(&self, x: &[f32], mask: Range<usize>) -> Option<[(usize, f32); 2]> {
        self.weights.nearest_two(x, mask, None)
    }

    fn push_unit(&mut self, x: &[f32], error: f64) -> usize {
        self.weights.push(x);
        self.errors.push(error);
        self.habituation.push(1.0);
        self.wins.push(0);
        self.adjacency.push(Vec::new());
        self.len() - 1
    }

    /// The first input: Fritzke starts from two units; ours start at the first input,
    /// jittered by the seed so that they can separate.
    fn start(&mut self, x: &[f32]) {
        while self.len() < 2 {
            let jitter: Vec<f32> = x
                .iter()
                .map(|&v| v + 1e-3 * self.rng.signed_unit())
                .collect();
            self.push_unit(&jitter, 0.0);
        }
        self.connect(0, 1);
    }

    /// Counts the input and finds its two winners among `candidates` (all units when `None`,
    /// or when fewer than two are given). `Ok(None)` while the network starts: under two
    /// units, the input becomes one.
    fn begin_step(
        &mut self,
        x: &[f32],
        mask: &Range<usize>,
        candidates: Option<&[usize]>,
    ) -> Result<Option<[(usize, f32); 2]>, StepError> {
        // The memory makes every input from its own layout, the dimension of its units.
        assert_eq!(x.len(), self.weights.dim(), "input dimension");
        if !x[mask.clone()].iter().all(|v| v.is_finite()) {
            return Err(StepError::InputNotFinite);
        }
        if self.len() < 2 {
            self.inputs = self.inputs.wrapping_add(1);
            self.start(x);
            return Ok(None);
        }
        let winners = self
            .winners(x, mask, candidates)
            .ok_or(StepError::NoFiniteDistance)?;
        self.inputs = self.inputs.wrapping_add(1);
        Ok(Some(winners))
    }

    /// The two units nearest `x`: `None` when fewer than two are at a finite distance (a NaN
    /// or infinite distance is never offered as a winner's).
    fn winners(
        &self,
        x: &[f32],
        mask: &Range<usize>,
        candidates: Option<&[usize]>,
    ) -> Option<[(usize, f32); 2]> {
        let candidates = candidates.filter(|c| c.len() >= 2);
        let best = self.weights.nearest_two(x, mask.clone(), candidates)?;
        (best[1].0 != usize::MAX).then_some(best)
    }

    fn age_edges_of(&mut self, s1: usize) {
        for k in 0..self.adjacency[s1].len() {
            let n = self.adjacency[s1][k].0 as usize;
            self.adjacency[s1][k].1 = self.adjacency[s1][k].1.saturating_add(1);
            if let Some(edge) = self.adjacency[n]
                .iter_mut()
                .find(|(m, _)| *m as usize == s1)
            {
                edge.1 = edge.1.saturating_add(1);
            }
        }
    }

    /// Learns from one input by GNG, using and adapting only the dimensions in `mask`; the
    /// winners are sought among every unit.
    pub fn learn(&mut self, x: &[f32], mask: Range<usize>) -> Result<StepReport, StepError> {
        self.learn_gng(x, mask, None)
    }

    /// Learns from one input by GNG, the winners sought among `candidates` when given.
    pub fn learn_gng(
        &mut self,
        x: &[f32],
        mask: Range<usize>,
        candidates: Option<&[usize]>,
    ) -> Result<StepReport, StepError> {
        let Some([(s1, d1), (s2, _)]) = self.begin_step(x, &mask, candidates)? else {
            return Ok(StepReport::default());
        };
        self.age_edges_of(s1);
        self.errors[s1] += f64::from(d1);
        self.wins[s1] = self.wins[s1].saturating_add(1);
        let mut report = StepReport {
            winner: s1,
            distance2: d1,
            moved: vec![s1],
            input_unit: s1,
            input_unit_moved: self.params.eps_b * d1.sqrt(),
            ..StepReport::default()
        };
        self.weights.move_towards(s1, x, &mask, self.params.eps_b);
        for k in 0..self.adjacency[s1].len() {
            let n = self.adjacency[s1][k].0 as usize;
            self.weights.move_towards(n, x, &mask, self.params.eps_n);
            report.moved.push(n);
        }
        self.connect(s1, s2);
        self.drop_old_edges(&mut report);

        if self
            .inputs
            .is_multiple_of(u64::from(self.params.lambda.max(1)))
            && self.len() < self.params.max_units as usize
        {
            report.inserted = self.insert();
        }
        let d = f64::from(self.params.decay);
        for e in &mut self.errors {
            *e *= d;
        }
        Ok(report)
    }

    /// Learns from one input by GWR with insertion threshold `threshold` (a distance), the
    /// winners sought among `candidates` when given.
    pub fn learn_gwr(
        &mut self,
        x: &[f32],
        mask: Range<usize>,
        candidates: Option<&[usize]>,
        threshold: f32,
    ) -> Result<StepReport, StepError> {
        let Some([(s1, d1), (s2, _)]) = self.begin_step(x, &mask, candidates)? else {
            return Ok(StepReport::default());
        };
        let mut report = StepReport {
            winner: s1,
            distance2: d1,
            ..StepReport::default()
        };
        let novel = d1 > threshold * threshold && self.len() < self.params.max_units as usize;
        if novel {
            // The unit starts where its features are known: at the input in `mask`, as the
            // winner elsewhere (a frame without a pose keeps the winner's place).
            let mut w = vec![0.0; self.weights.dim()];
            self.weights.get(s1, &mut w);
            w[mask.clone()].copy_from_slice(&x[mask.clone()]);
            let r = self.push_unit(&w, 0.0);
            self.disconnect(s1, s2);
            self.connect(r, s1);
            self.connect(r, s2);
            report.inserted = true;
            report.input_unit = r;
            report.input_unit_moved = d1.sqrt();
        } else {
            let h = self.habituation[s1];
            report.input_unit = s1;
            report.input_unit_moved = self.params.eps_b * h * d1.sqrt();
            self.weights
                .move_towards(s1, x, &mask, self.params.eps_b * h);
            report.moved.push(s1);
            for k in 0..self.adjacency[s1].len() {
                let n = self.adjacency[s1][k].0 as usize;
                let rate = self.params.eps_n * self.habituation[n];
                self.weights.move_towards(n, x, &mask, rate);
                report.moved.push(n);
            }
            self.connect(s1, s2);
        }
        self.age_edges_of(s1);
        let habituate = |h: &mut f32, tau: f32| {
            *h = (*h + tau * (HABITUATION_ALPHA * (1.0 - *h) - 1.0)).clamp(0.0, 1.0);
        };
        habituate(&mut self.habituation[s1], TAU_WINNER);
        for k in 0..self.adjacency[s1].len() {
            let n = self.adjacency[s1][k].0 as usize;
            habituate(&mut self.habituation[n], TAU_NEIGHBOUR);
        }
        self.wins[s1] = self.wins[s1].saturating_add(1);
        self.drop_old_edges(&mut report);
        Ok(report)
    }

    /// Merges unit `b` into unit `a`: a moves to their mean weighted by how often each won,
    /// takes b's edges, errors and firings, and b is removed (the last unit takes its place).
    /// Returns the report of the removal.
    pub fn merge(&mut self, a: usize, b: usize) -> StepReport {
        // The memory's budget passes two distinct units it found among the network's: never
        // an index from outside.
        assert!(
            a != b && a < self.len() && b < self.len(),
            "two units to merge"
        );
        let dim = self.weights.dim();
        let (mut wa, mut wb) = (vec![0.0; dim], vec![0.0; dim]);
        self.weights.get(a, &mut wa);
        self.weights.get(b, &mut wb);
        let (na, nb) = (self.wins[a].max(1) as f32, self.wins[b].max(1) as f32);
        let share = nb / (na + nb);
        for (x, y) in wa.iter_mut().zip(&wb) {
            *x += share * (y - *x);
        }
        self.weights.set(a, &wa);
        self.errors[a] += self.errors[b];
        self.habituation[a] = self.habituation[a].min(self.habituation[b]);
        self.wins[a] = self.wins[a].saturating_add(self.wins[b]);
        for (n, age) in self.adjacency[b].clone() {
            let n = n as usize;
            if n != a {
                self.connect(a, n);
                if let Some(e) = self.adjacency[a].iter_mut().find(|(m, _)| *m as usize == n) {
                    e.1 = e.1.min(age);
                }
                if let Some(e) = self.adjacency[n].iter_mut().find(|(m, _)| *m as usize == a) {
                    e.1 = e.1.min(age);
                }
            }
        }
        let mut report = StepReport {
            winner: if a == self.len() - 1 { b } else { a },
            moved: vec![a],
            ..StepReport::default()
        };
        self.swap_remove(b);
        report.removed.push(b);
        report
    }

    fn connect(&mut self, a: usize, b: usize) {
        for (x, y) in [(a, b), (b, a)] {
            match self.adjacency[x].iter_mut().find(|(n, _)| *n as usize == y) {
                Some(edge) => edge.1 = 0,
                None => self.adjacency[x].push((y as u32, 0)),
            }
        }
    }

    fn disconnect(&mut self, a: usize, b: usize) {
        self.adjacency[a].retain(|&(n, _)| n as usize != b);
        self.adjacency[b].retain(|&(n, _)| n as usize != a);
    }

    fn drop_old_edges(&mut self, report: &mut StepReport) {
        let max_age = self.params.max_age;
        let mut touched = false;
        for list in &mut self.adjacency {
            let before = list.len();
            list.retain(|&(_, age)| age <= max_age);
            touched |= list.len() != before;
        }
        if !touched {
            return;
        }
        // Units left without an edge go; never below two.
        let mut unit = 0;
        while unit < self.len() {
            if self.adjacency[unit].is_empty() && self.len() > 2 {
                self.swap_remove(unit);
                if report.winner == self.len() {
                    report.winner = unit;
                }
                if report.input_unit == self.len() {
                    report.input_unit = unit;
                }
                report.removed.push(unit);
            } else {
                unit += 1;
            }
        }
    }

    /// Removes `unit`, moving the last unit into its place and renumbering its edges.
    fn swap_remove(&mut self, unit: usize) {
        let last = self.len() - 1;
        for (n, _) in self.adjacency[unit].clone() {
            self.disconnect(unit, n as usize);
        }
        if unit != last {
            for (n, _) in self.adjacency[last].clone() {
                for edge in &mut self.adjacency[n as usize] {
                    if edge.0 as usize == last {
                        edge.0 = unit as u32;
                    }
                }
            }
        }
        self.weights.swap_remove(unit);
        self.errors.swap_remove(unit);
        self.habituation.swap_remove(unit);
        self.wins.swap_remove(unit);
        self.adjacency.swap_remove(unit);
    }

    fn insert(&mut self) -> bool {
        let Some(q) = (0..self.len()).max_by(|&a, &b| self.errors[a].total_cmp(&self.errors[b]))
        else {
            return false;
        };
        let Some(f) = self
            .neighbours(q)
            .max_by(|&a, &b| self.errors[a].total_cmp(&self.errors[b]))
        else {
            return false;
        };
        let dim = self.weights.dim();
        let (mut wq, mut wf) = (vec![0.0; dim], vec![0.0; dim]);
        self.weights.get(q, &mut wq);
        self.weights.get(f, &mut wf);
        let w: Vec<f32> = wq.iter().zip(&wf).map(|(a, b)| 0.5 * (a + b)).collect();
        let alpha = f64::from(self.params.alpha);
        self.errors[q] *= alpha;
        self.errors[f] *= alpha;
        let r = self.push_unit(&w, self.errors[q]);
        self.disconnect(q, f);
        self.connect(q, r);
        self.connect(r, f);
        true
    }
}

#[cfg(test)]
mod tests;
