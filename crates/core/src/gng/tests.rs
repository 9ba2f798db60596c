// SPDX-License-Identifier: MPL-2.0
// The GNG on 2-D points: clusters and rings learnt, determinism, masked inputs, and its edges and indices consistent through removals.

use super::*;

fn points_from(rng: &mut SplitMix, centres: &[[f32; 2]], spread: f32, n: usize) -> Vec<[f32; 2]> {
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

fn quantisation_error(g: &Gng<DenseWeights>, points: &[[f32; 2]]) -> f32 {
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
    let mut g = Gng::new(DenseWeights::new(2), params, 7);
    let test = points_from(&mut rng, &centres, 1.0, 400);
    let mut errors = Vec::new();
    for (i, p) in points_from(&mut rng, &centres, 1.0, 20_000)
        .iter()
        .enumerate()
    {
        g.learn(p, 0..2).expect("a finite input");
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
        let w = g.weights().weight(u);
        centres
            .iter()
            .position(|c| (w[0] - c[0]).abs() < 2.5 && (w[1] - c[1]).abs() < 2.5)
    };
    for u in 0..g.len() {
        assert!(
            cluster(u).is_some(),
            "unit {u} at {:?} is between clusters",
            g.weights().weight(u)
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
        DenseWeights::new(2),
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
        g.learn(&[r * a.cos(), r * a.sin()], 0..2)
            .expect("a finite input");
    }
    assert_eq!(g.len(), 30);
    for u in 0..g.len() {
        let w = g.weights().weight(u);
        let r = (w[0] * w[0] + w[1] * w[1]).sqrt();
        assert!((r - 5.0).abs() < 0.5, "unit {u} at radius {r}");
    }
    // Edges join neighbours along the ring: short, never across it.
    for e in g.edges() {
        let d = squared_distance(
            g.weights().weight(e.a as usize),
            g.weights().weight(e.b as usize),
        )
        .sqrt();
        assert!(d < 3.0, "edge {e:?} of length {d}");
    }
}

#[test]
fn the_same_seed_gives_the_same_network() {
    let run = |seed| {
        let mut g = Gng::new(
            DenseWeights::new(3),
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
            )
            .expect("a finite input");
        }
        g
    };
    assert!(run(5) == run(5));
    assert!(run(5).weights().as_slice() != run(6).weights().as_slice());
}

#[test]
fn a_masked_input_only_moves_the_dimensions_it_has() {
    let mut g = Gng::new(DenseWeights::new(4), GngParams::default(), 0);
    g.learn(&[0.0, 0.0, 5.0, 5.0], 0..4)
        .expect("a finite input");
    let before: Vec<f32> = g.weights().weight(0).to_vec();
    g.learn(&[1.0, 1.0, 100.0, 100.0], 0..2)
        .expect("a finite input");
    let w = g.weights().weight(0).to_vec();
    let w1 = g.weights().weight(1).to_vec();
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
    let mut g = Gng::new(DenseWeights::new(2), params, 2);
    let mut rng = SplitMix(4);
    for _ in 0..5000 {
        let r = g
            .learn(&[10.0 * rng.signed_unit(), 10.0 * rng.signed_unit()], 0..2)
            .expect("a finite input");
        assert!(r.winner < g.len());
        for (a, list) in g.adjacency.iter().enumerate() {
            for &(b, age) in list {
                assert!((b as usize) < g.len());
                assert!(g.adjacency[b as usize].contains(&(a as u32, age)));
            }
        }
    }
}

#[test]
fn an_input_that_cannot_be_learnt_is_an_error_and_changes_nothing() {
    let mut g = Gng::new(DenseWeights::new(2), GngParams::default(), 3);
    for p in [[0.0, 0.0], [1.0, 1.0], [0.5, 0.0]] {
        g.learn(&p, 0..2).expect("a finite input");
    }
    let weights = |g: &Gng<DenseWeights>| {
        (0..g.len())
            .map(|u| {
                let mut w = [0.0; 2];
                g.weights().get(u, &mut w);
                w
            })
            .collect::<Vec<_>>()
    };
    let (units, before, inputs) = (g.len(), weights(&g), g.inputs);
    assert_eq!(
        g.learn(&[f32::NAN, 0.0], 0..2),
        Err(StepError::InputNotFinite)
    );
    assert_eq!(
        g.learn(&[f32::INFINITY, 0.0], 0..2),
        Err(StepError::InputNotFinite)
    );
    // Finite, but its squared distance from every unit overflows f32.
    assert_eq!(
        g.learn_gwr(&[3e19, 0.0], 0..2, None, 0.1),
        Err(StepError::NoFiniteDistance)
    );
    assert_eq!(
        g.learn(&[0.0, -1e30], 0..2),
        Err(StepError::NoFiniteDistance)
    );
    assert_eq!((g.len(), weights(&g), g.inputs), (units, before, inputs));
    // A NaN outside the mask is not learnt from, so it is no error.
    g.learn(&[0.2, f32::NAN], 0..1)
        .expect("the masked dimension is finite");
}

#[test]
fn units_whose_weights_are_not_finite_are_never_winners() {
    let mut g = Gng::new(DenseWeights::new(2), GngParams::default(), 3);
    for p in [[0.0, 0.0], [1.0, 1.0]] {
        g.learn(&p, 0..2).expect("a finite input");
    }
    g.weights.set(0, &[f32::NAN, 0.0]);
    assert_eq!(
        g.learn(&[0.5, 0.5], 0..2),
        Err(StepError::NoFiniteDistance),
        "one unit at a finite distance is not two"
    );
    g.weights.set(0, &[0.0, 0.0]);
    let r = g.learn(&[0.5, 0.5], 0..2).expect("both units finite again");
    assert!(r.distance2.is_finite());
}
