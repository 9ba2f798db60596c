// Growing Neural Gas (Fritzke, "A Growing Neural Gas Network Learns Topologies", NIPS 1995),
// online, one input at a time, bounded by a maximum number of units. Plain Rust.
//
// Each input: find the nearest unit s1 and the second nearest s2; age s1's edges; add the
// *squared* distance to s1's error; move s1 by ε_b and its neighbours by ε_n towards the
// input; refresh (or create) the edge s1–s2; drop edges older than a_max and units left with
// no edge. Every λ inputs, while below `max_units`, insert a unit halfway between the unit q of
// largest error and its neighbour f of largest error, rewire q–r–f, and scale the errors of q
// and f by α (r takes q's new error). Every input, all errors decay by d.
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
    /// λ: inputs between insertions.
    pub lambda: u32,
    /// a_max: the age at which an edge is dropped.
    pub max_age: u32,
    /// α: error scaling of the two units a new one is put between.
    pub alpha: f32,
    /// d: error decay per input.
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

/// The network: units (weight vectors and accumulated errors) and the edges between them.
#[derive(Clone, Debug)]
pub struct Gng {
    dim: usize,
    params: GngParams,
    weights: Vec<f32>,
    errors: Vec<f64>,
    // Per unit: (neighbour, age).
    adjacency: Vec<Vec<(u32, u32)>>,
    inputs: u64,
    rng: SplitMix,
}

/// Two networks are equal when their units, edges (in any order) and state are.
impl PartialEq for Gng {
    fn eq(&self, other: &Self) -> bool {
        let sorted = |g: &Gng| {
            let mut e = g.edges();
            e.sort_by_key(|e| (e.a, e.b));
            e
        };
        self.dim == other.dim
            && self.params == other.params
            && self.weights == other.weights
            && self.errors == other.errors
            && self.inputs == other.inputs
            && self.rng == other.rng
            && sorted(self) == sorted(other)
    }
}

/// What one learning step did to the units, so that owners of per-unit data can follow.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct StepReport {
    /// The winner (index after the step's removals).
    pub winner: usize,
    /// A unit appended at the end.
    pub inserted: bool,
    /// Units removed, in order, each by swap-remove: unit `removed` took the last unit's place.
    pub removed: Vec<usize>,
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

impl Gng {
    /// An empty network of `dim`-dimensional units; the first input creates its two units.
    pub fn new(dim: usize, params: GngParams, seed: u64) -> Self {
        Gng {
            dim,
            params,
            weights: Vec::new(),
            errors: Vec::new(),
            adjacency: Vec::new(),
            inputs: 0,
            rng: SplitMix(seed),
        }
    }

    /// Rebuilds a network from its parts (a loaded model). The caller has checked them.
    pub fn from_parts(
        dim: usize,
        params: GngParams,
        weights: Vec<f32>,
        errors: Vec<f64>,
        edges: &[Edge],
        inputs: u64,
        rng_state: u64,
    ) -> Self {
        let n = errors.len();
        let mut adjacency = vec![Vec::new(); n];
        for e in edges {
            adjacency[e.a as usize].push((e.b, e.age));
            adjacency[e.b as usize].push((e.a, e.age));
        }
        Gng {
            dim,
            params,
            weights,
            errors,
            adjacency,
            inputs,
            rng: SplitMix(rng_state),
        }
    }

    pub fn dim(&self) -> usize {
        self.dim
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

    pub fn weight(&self, unit: usize) -> &[f32] {
        &self.weights[unit * self.dim..(unit + 1) * self.dim]
    }

    pub fn weights(&self) -> &[f32] {
        &self.weights
    }

    pub fn error(&self, unit: usize) -> f64 {
        self.errors[unit]
    }

    pub fn errors(&self) -> &[f64] {
        &self.errors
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

    /// The nearest and second nearest units to `x` over the dimensions in `mask`, with their
    /// squared distances. `None` for an empty network.
    pub fn nearest_two(&self, x: &[f32], mask: Range<usize>) -> Option<[(usize, f32); 2]> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { self.nearest_two_avx2(x, mask) };
        }
        self.nearest_two_generic(x, mask)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn nearest_two_avx2(&self, x: &[f32], mask: Range<usize>) -> Option<[(usize, f32); 2]> {
        self.nearest_two_generic(x, mask)
    }

    #[inline(always)]
    fn nearest_two_generic(&self, x: &[f32], mask: Range<usize>) -> Option<[(usize, f32); 2]> {
        // Distances are summed a block at a time, and a unit is dropped as soon as its
        // partial sum passes the second best: most units are ruled out early.
        const BLOCK: usize = 256;
        let x = &x[mask.clone()];
        let mut best = [(usize::MAX, f32::INFINITY); 2];
        for unit in 0..self.len() {
            let w = &self.weight(unit)[mask.clone()];
            let mut d = 0.0;
            for (wb, xb) in w.chunks(BLOCK).zip(x.chunks(BLOCK)) {
                d += squared_distance(wb, xb);
                if d >= best[1].1 {
                    break;
                }
            }
            if d < best[0].1 {
                best[1] = best[0];
                best[0] = (unit, d);
            } else if d < best[1].1 {
                best[1] = (unit, d);
            }
        }
        (best[0].0 != usize::MAX).then_some(best)
    }

    /// Learns from one input, using and adapting only the dimensions in `mask`.
    pub fn learn(&mut self, x: &[f32], mask: Range<usize>) -> StepReport {
        assert_eq!(x.len(), self.dim, "input dimension");
        self.inputs += 1;
        if self.len() < 2 {
            // Fritzke starts from two units; ours start at the first input, jittered by the
            // seed so that they can separate.
            while self.len() < 2 {
                let jitter: Vec<f32> = x
                    .iter()
                    .map(|&v| v + 1e-3 * self.rng.signed_unit())
                    .collect();
                self.weights.extend_from_slice(&jitter);
                self.errors.push(0.0);
                self.adjacency.push(Vec::new());
            }
            self.connect(0, 1);
            return StepReport::default();
        }
        let [(s1, d1), (s2, _)] = self.nearest_two(x, mask.clone()).expect("two units");
        for k in 0..self.adjacency[s1].len() {
            let n = self.adjacency[s1][k].0 as usize;
            self.adjacency[s1][k].1 += 1;
            if let Some(edge) = self.adjacency[n]
                .iter_mut()
                .find(|(m, _)| *m as usize == s1)
            {
                edge.1 += 1;
            }
        }
        self.errors[s1] += f64::from(d1);
        let dim = self.dim;
        let move_towards = |w: &mut [f32], rate: f32| {
            for (wi, &xi) in w[mask.clone()].iter_mut().zip(&x[mask.clone()]) {
                *wi += rate * (xi - *wi);
            }
        };
        move_towards(
            &mut self.weights[s1 * dim..(s1 + 1) * dim],
            self.params.eps_b,
        );
        for k in 0..self.adjacency[s1].len() {
            let n = self.adjacency[s1][k].0 as usize;
            move_towards(&mut self.weights[n * dim..(n + 1) * dim], self.params.eps_n);
        }
        self.connect(s1, s2);

        let mut report = StepReport {
            winner: s1,
            ..StepReport::default()
        };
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
            let dim = self.dim;
            let (head, tail) = self.weights.split_at_mut(last * dim);
            head[unit * dim..(unit + 1) * dim].copy_from_slice(&tail[..dim]);
            for (n, _) in self.adjacency[last].clone() {
                for edge in &mut self.adjacency[n as usize] {
                    if edge.0 as usize == last {
                        edge.0 = unit as u32;
                    }
                }
            }
        }
        self.weights.truncate(last * self.dim);
        self.errors.swap_remove(unit);
        self.adjacency.swap_remove(unit);
    }

    fn insert(&mut self) -> bool {
        let q = (0..self.len())
            .max_by(|&a, &b| self.errors[a].total_cmp(&self.errors[b]))
            .expect("units");
        let Some(f) = self
            .neighbours(q)
            .max_by(|&a, &b| self.errors[a].total_cmp(&self.errors[b]))
        else {
            return false;
        };
        let r = self.len();
        let w: Vec<f32> = self
            .weight(q)
            .iter()
            .zip(self.weight(f))
            .map(|(a, b)| 0.5 * (a + b))
            .collect();
        self.weights.extend_from_slice(&w);
        self.adjacency.push(Vec::new());
        self.disconnect(q, f);
        self.connect(q, r);
        self.connect(r, f);
        let alpha = f64::from(self.params.alpha);
        self.errors[q] *= alpha;
        self.errors[f] *= alpha;
        self.errors.push(self.errors[q]);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points_from(
        rng: &mut SplitMix,
        centres: &[[f32; 2]],
        spread: f32,
        n: usize,
    ) -> Vec<[f32; 2]> {
        (0..n)
            .map(|i| {
                let c = centres[i % centres.len()];
                [
                    c[0] + spread * rng.signed_unit(),
                    c[1] + spread * rng.signed_unit(),
                ]
            })
            .collect()
    }

    fn quantisation_error(g: &Gng, points: &[[f32; 2]]) -> f32 {
        points
            .iter()
            .map(|p| g.nearest_two(p, 0..2).unwrap()[0].1.sqrt())
            .sum::<f32>()
            / points.len() as f32
    }

    #[test]
    fn learns_clusters_and_links_only_within_them() {
        let centres = [[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0]];
        let mut rng = SplitMix(1);
        let params = GngParams {
            eps_b: 0.1,
            eps_n: 0.006,
            max_units: 40,
            ..GngParams::default()
        };
        let mut g = Gng::new(2, params, 7);
        let test = points_from(&mut rng, &centres, 1.0, 400);
        let mut errors = Vec::new();
        for (i, p) in points_from(&mut rng, &centres, 1.0, 20_000)
            .iter()
            .enumerate()
        {
            g.learn(p, 0..2);
            if i % 2000 == 1999 {
                errors.push(quantisation_error(&g, &test));
            }
            assert!(g.len() <= 40);
        }
        assert!(errors.first() > errors.last(), "{errors:?}");
        // Points are uniform in a 2×2 square around each centre: with ~10 units a cluster
        // the mean distance to the nearest unit is well under the square's half-width.
        assert!(*errors.last().unwrap() < 0.45, "{errors:?}");
        // Every unit sits near a cluster; no edge joins two clusters.
        let cluster = |u: usize| {
            let w = g.weight(u);
            centres
                .iter()
                .position(|c| (w[0] - c[0]).abs() < 2.5 && (w[1] - c[1]).abs() < 2.5)
        };
        for u in 0..g.len() {
            assert!(
                cluster(u).is_some(),
                "unit {u} at {:?} is between clusters",
                g.weight(u)
            );
        }
        for e in g.edges() {
            assert_eq!(
                cluster(e.a as usize),
                cluster(e.b as usize),
                "edge {e:?} joins clusters"
            );
        }
        // Every cluster is covered.
        for c in 0..4 {
            assert!((0..g.len()).any(|u| cluster(u) == Some(c)));
        }
    }

    #[test]
    fn learns_a_ring() {
        let mut rng = SplitMix(3);
        let mut g = Gng::new(
            2,
            GngParams {
                max_units: 30,
                eps_b: 0.1,
                eps_n: 0.006,
                ..GngParams::default()
            },
            1,
        );
        for _ in 0..30_000 {
            let a = std::f32::consts::TAU * (rng.signed_unit() + 1.0) / 2.0;
            let r = 5.0 + 0.3 * rng.signed_unit();
            g.learn(&[r * a.cos(), r * a.sin()], 0..2);
        }
        assert_eq!(g.len(), 30);
        for u in 0..g.len() {
            let w = g.weight(u);
            let r = (w[0] * w[0] + w[1] * w[1]).sqrt();
            assert!((r - 5.0).abs() < 0.5, "unit {u} at radius {r}");
        }
        // Edges join neighbours along the ring: short, never across it.
        for e in g.edges() {
            let d = squared_distance(g.weight(e.a as usize), g.weight(e.b as usize)).sqrt();
            assert!(d < 3.0, "edge {e:?} of length {d}");
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_network() {
        let run = |seed| {
            let mut g = Gng::new(
                3,
                GngParams {
                    max_units: 20,
                    ..GngParams::default()
                },
                seed,
            );
            let mut rng = SplitMix(9);
            for _ in 0..3000 {
                g.learn(
                    &[rng.signed_unit(), rng.signed_unit(), rng.signed_unit()],
                    0..3,
                );
            }
            g
        };
        assert!(run(5) == run(5));
        assert!(run(5).weights() != run(6).weights());
    }

    #[test]
    fn a_masked_input_only_moves_the_dimensions_it_has() {
        let mut g = Gng::new(4, GngParams::default(), 0);
        g.learn(&[0.0, 0.0, 5.0, 5.0], 0..4);
        let before: Vec<f32> = g.weight(0).to_vec();
        g.learn(&[1.0, 1.0, 100.0, 100.0], 0..2);
        let w = g.weight(0).to_vec();
        let w1 = g.weight(1).to_vec();
        // Whichever unit won, dimensions 2 and 3 did not move.
        assert!((w[2] - before[2]).abs() < 1e-2 && (w1[2] - before[2]).abs() < 1e-2);
    }

    #[test]
    fn edges_and_indices_stay_consistent_through_removals() {
        // A fast-ageing network removes units often; adjacency must stay symmetric.
        let params = GngParams {
            max_age: 3,
            lambda: 10,
            max_units: 50,
            ..GngParams::default()
        };
        let mut g = Gng::new(2, params, 2);
        let mut rng = SplitMix(4);
        for _ in 0..5000 {
            let r = g.learn(&[10.0 * rng.signed_unit(), 10.0 * rng.signed_unit()], 0..2);
            assert!(r.winner < g.len());
            for (a, list) in g.adjacency.iter().enumerate() {
                for &(b, age) in list {
                    assert!((b as usize) < g.len());
                    assert!(g.adjacency[b as usize].contains(&(a as u32, age)));
                }
            }
        }
    }
}
