// SPDX-License-Identifier: MPL-2.0
// The memory's own tests: queries by pose, strips under shifts and light, growth, the budget,
// the compact units' scores against dense ones, and the pooled thresholds.

use super::*;
use crate::gng::SplitMix;
use crate::histogram::Gain;
use crate::pose::Pose;
use calibration::tail_quantile;
use features::feature_distribution;
use features::histogram_features;
use light::LightMode;
use light::relight;

fn layout() -> FeatureLayout {
    FeatureLayout {
        hist_dims: 8,
        pose_weight: 1.0,
        orientation_weight: 1.0,
    }
}

#[test]
fn a_masked_query_returns_the_unit_nearest_in_pose() {
    // Two places with the same colours: only the pose tells them apart.
    let hist = HistogramParams {
        bins: 2,
        ..HistogramParams::default()
    };
    let mut m = Memory::new(
        hist,
        layout(),
        GngParams {
            lambda: 10,
            ..GngParams::default()
        },
        Growth::Gng,
        1,
    );
    let place = |x: f64| Pose {
        position: [x, 0.0, 0.0],
        orientation: [0.0, 0.0, 0.0, 1.0],
    };
    let red = [100u32, 0, 0, 0, 0, 0, 0, 0];
    let blue = [0u32, 0, 0, 0, 0, 0, 0, 100];
    for i in 0..3000 {
        if i % 2 == 0 {
            m.learn(&red, 100, Some(&place(0.0)))
                .expect("a finite frame");
        } else {
            m.learn(&blue, 100, Some(&place(10.0)))
                .expect("a finite frame");
        }
    }
    let at_red = m
        .assess(&red, 100, Some(&place(0.2)), Scoring::Paper, LightMode::Off)
        .expect("a finite frame")
        .unwrap();
    let at_blue = m
        .assess(&red, 100, Some(&place(9.8)), Scoring::Paper, LightMode::Off)
        .expect("a finite frame")
        .unwrap();
    // Expected counts, of the frame's 100 pixels.
    assert!(at_red.expected[0] > 90.0, "{:?}", at_red.expected);
    assert!(at_blue.expected[7] > 90.0, "{:?}", at_blue.expected);
    assert!(
        at_blue.score > 10.0 * at_red.score.max(1e-3),
        "{} {}",
        at_blue.score,
        at_red.score
    );
    let w = m.gng().weights().pose(at_blue.unit);
    assert!(
        (w[0] - 10.0).abs() < 1.0,
        "unit {} at x = {}",
        at_blue.unit,
        w[0]
    );
}

#[test]
fn strips_match_a_shifted_view_and_point_at_the_new_strip() {
    // Four strips of one colour each, learnt at one place; bins=2, so colours are the 8
    // corners of the cube.
    let hist = HistogramParams {
        bins: 2,
        columns: 4,
        ..HistogramParams::default()
    };
    let layout = FeatureLayout {
        hist_dims: 32,
        ..layout()
    };
    let mut m = Memory::new(
        hist,
        layout,
        GngParams {
            lambda: 10,
            ..GngParams::default()
        },
        Growth::Gng,
        1,
    );
    let frame = |colours: [usize; 4]| {
        let mut c = vec![0u32; 32];
        for (k, &colour) in colours.iter().enumerate() {
            c[k * 8 + colour] = 100;
        }
        c
    };
    let here = Pose {
        position: [0.0; 3],
        orientation: [0.0, 0.0, 0.0, 1.0],
    };
    for _ in 0..500 {
        m.learn(&frame([0, 1, 2, 3]), 400, Some(&here))
            .expect("a finite frame");
    }
    let strips = Scoring::Strips {
        neighbors: 4,
        shift: 1,
        vertical_shift: 0,
        light_tolerance: 0.0,
    };
    // The camera turned by one strip: each strip finds its match one to the right.
    let turned = frame([1, 2, 3, 3]);
    let mut a = m
        .assess(&turned, 400, Some(&here), strips, LightMode::Off)
        .expect("a finite frame")
        .unwrap();
    // The expected counts are made only when asked for.
    assert!(a.expected.is_empty());
    m.fill_expected(&turned, 400, &mut a);
    assert_eq!(a.expected.len(), turned.len());
    let paper = m
        .assess(&turned, 400, Some(&here), Scoring::Paper, LightMode::Off)
        .expect("a finite frame")
        .unwrap();
    assert!(a.score < 0.05, "strips {}", a.score);
    assert!(paper.score > 0.3, "paper {}", paper.score);
    assert_eq!(a.strips[0].strip, 1);
    assert_eq!(a.strips[2].strip, 3);
    // Expected counts per strip are the matched strips', with the strip's pixels.
    assert!(
        (a.expected[1] - 100.0).abs() < 5.0,
        "{:?}",
        &a.expected[..8]
    );
    // Without the shift, the turn is a change.
    let rigid = Scoring::Strips {
        neighbors: 4,
        shift: 0,
        vertical_shift: 0,
        light_tolerance: 0.0,
    };
    assert!(
        m.assess(&turned, 400, Some(&here), rigid, LightMode::Off)
            .expect("a finite frame")
            .unwrap()
            .score
            > 1.0
    );
    // A new colour in strip 2 is the frame's worst strip.
    let changed = m
        .assess(
            &frame([0, 1, 7, 3]),
            400,
            Some(&here),
            strips,
            LightMode::Off,
        )
        .expect("a finite frame")
        .unwrap();
    assert_eq!(changed.worst_strip(), Some(2));
    assert!(changed.score > 1.0, "{}", changed.score);
    assert!(changed.strips[0].score < 0.05 && changed.strips[3].score < 0.05);
    // And without a pose, the histogram finds the units.
    let no_pose = m
        .assess(&turned, 400, None, strips, LightMode::Off)
        .expect("a finite frame")
        .unwrap();
    assert!(no_pose.score < 0.05, "{}", no_pose.score);
}

/// that pose.
fn memory_of(frame: &[u32], columns: u32) -> (Memory, Pose) {
    let hist = HistogramParams {
        bins: 4,
        columns,
        ..HistogramParams::default()
    };
    let layout = FeatureLayout {
        hist_dims: frame.len(),
        pose_weight: 1.0,
        orientation_weight: 1.0,
    };
    let mut m = Memory::new(hist, layout, GngParams::default(), Growth::Gng, 1);
    let here = Pose {
        position: [0.0; 3],
        orientation: [0.0, 0.0, 0.0, 1.0],
    };
    let pixels: u32 = frame.iter().sum();
    for _ in 0..300 {
        m.learn(frame, u64::from(pixels), Some(&here))
            .expect("a finite frame");
    }
    (m, here)
}

/// `frame`'s strips of bins=4 under `light`, as `relight` models it.
fn relit_frame(frame: &[u32], light: f64) -> Vec<u32> {
    let mut out = Vec::new();
    for strip in frame.chunks_exact(64) {
        let e: Vec<f64> = strip.iter().map(|&c| f64::from(c)).collect();
        let mut relit = Vec::new();
        relight(&e, 4, light, &mut relit);
        out.extend(relit.iter().map(|&c| c.round() as u32));
    }
    out
}

#[test]
fn strips_relit_to_the_frames_light_match_it() {
    let n = 64;
    // A view of two colours near the top of their bins.
    let mut frame = vec![0u32; 2 * n];
    frame[(4 + 1) * 4 + 1] = 200;
    frame[n + (2 * 4 + 2) * 4 + 2] = 200;
    let (mut m, here) = memory_of(&frame, 2);
    // 8 % more light, as `relight` models it: part of each colour crossed into the bins
    // above.
    let brighter = relit_frame(&frame, 1.08);
    let scoring = |light_tolerance| Scoring::Strips {
        neighbors: 4,
        shift: 0,
        vertical_shift: 0,
        light_tolerance,
    };
    let rigid = m
        .assess(
            &brighter,
            400,
            Some(&here),
            scoring(0.0),
            LightMode::Relight,
        )
        .expect("a finite frame")
        .unwrap();
    let relit = m
        .assess(
            &brighter,
            400,
            Some(&here),
            scoring(0.15),
            LightMode::Relight,
        )
        .expect("a finite frame")
        .unwrap();
    assert_eq!(rigid.light, 1.0);
    assert!(relit.light > 1.0, "light {}", relit.light);
    assert!(
        relit.score < 0.5 * rigid.score,
        "relit {} rigid {}",
        relit.score,
        rigid.score
    );
    assert!(relit.strips.iter().all(|s| s.light == relit.light));
}

#[test]
fn the_probed_light_is_the_frames_over_the_gain_it_was_binned_with() {
    // Views whose colours spread over many bins, as a room's do.
    let frame: Vec<u32> = (0..4 * 64).map(|i| ((i * 37 + 11) % 23) * 10).collect();
    let (mut m, here) = memory_of(&frame, 4);
    let lit = |light: f64| relit_frame(&frame, light);
    let scoring = Scoring::Strips {
        neighbors: 4,
        shift: 1,
        vertical_shift: 0,
        light_tolerance: 0.15,
    };
    // As in a pipeline: each frame is binned with the gain that undoes the light measured
    // so far (here: its histogram as `relight` models the scene's light times the gain).
    for light in [1.0, 1.03, 0.97, 1.1, 0.9] {
        m.reset_light();
        let mut measured = Vec::new();
        let mut gain = Gain::ONE;
        for _ in 0..12 {
            let counts = lit(light * gain.to_f64());
            let total: u32 = counts.iter().sum();
            let a = m
                .assess(
                    &counts,
                    u64::from(total),
                    Some(&here),
                    scoring,
                    LightMode::Upstream { gain },
                )
                .expect("a finite frame")
                .unwrap();
            // At most 2 % a frame from the gain the frame was binned with.
            let shown = a.light * gain.to_f64();
            assert!((shown - 1.0).abs() <= 0.0201, "{shown}");
            measured.push(a.light);
            gain = Gain::undoing(a.light);
        }
        let last = measured[measured.len() - 1];
        assert!(
            (last - light).abs() < 0.01,
            "light {light} measured as {measured:?}"
        );
    }
    // Without the gain the light follows through the relit memory instead, and with no
    // tolerance not at all.
    m.reset_light();
    let counts = lit(1.0);
    let total: u32 = counts.iter().sum();
    let a = m
        .assess(
            &counts,
            u64::from(total),
            Some(&here),
            Scoring::Strips {
                neighbors: 4,
                shift: 1,
                vertical_shift: 0,
                light_tolerance: 0.0,
            },
            LightMode::Relight,
        )
        .expect("a finite frame")
        .unwrap();
    assert_eq!(a.light, 1.0);
}

/// A corridor of places: at place `x` (0.1 m a step), four strips of bins=2 whose colours
/// shift smoothly with `x` and repeat every 8 steps, so that places 8 apart look alike and only
/// the pose tells them apart.
fn corridor_frame(x: f64) -> (Vec<u32>, u64, Pose) {
    let mut counts = vec![0u32; 32];
    for k in 0..4 {
        let centre = (x + 2.0 * k as f64).rem_euclid(8.0);
        for c in 0..8 {
            let d = (c as f64 - centre).abs();
            let d = d.min(8.0 - d);
            counts[k * 8 + c] = (200.0 * (-d * d / 0.8).exp()).round() as u32;
        }
    }
    let pixels = counts.iter().map(|&c| u64::from(c)).sum();
    let pose = Pose {
        position: [0.1 * x, 0.0, 0.0],
        orientation: [0.0, 0.0, 0.0, 1.0],
    };
    (counts, pixels, pose)
}

fn corridor_memory(growth: Growth) -> Memory {
    let hist = HistogramParams {
        bins: 2,
        columns: 4,
        ..HistogramParams::default()
    };
    let layout = FeatureLayout {
        hist_dims: 32,
        pose_weight: 10.0,
        orientation_weight: 10.0,
    };
    Memory::new(hist, layout, GngParams::default(), growth, 3)
}

fn walk_corridor(m: &mut Memory, from: f64, to: f64) {
    let mut x = from;
    while x < to {
        let (c, p, pose) = corridor_frame(x);
        m.learn(&c, p, Some(&pose)).expect("a finite frame");
        x += 0.05;
    }
}

#[test]
fn growth_adds_units_where_the_place_is_new_and_none_on_a_revisit() {
    let mut m = corridor_memory(Growth::Gwr { fraction: 0.5 });
    walk_corridor(&mut m, 0.0, 8.0);
    let once = m.units();
    assert!(once > 8, "{once} units for 160 frames of a changing view");
    walk_corridor(&mut m, 0.0, 8.0);
    assert!(
        m.units() as f64 <= 1.05 * once as f64,
        "{once} → {}",
        m.units()
    );
    // The next 8 steps look like the first 8, but are elsewhere: the pose makes them new.
    walk_corridor(&mut m, 8.0, 16.0);
    let ratio = m.units() as f64 / once as f64;
    assert!(
        (1.6..=2.4).contains(&ratio),
        "twice the ground: {ratio}× the units"
    );
    // A smaller fraction keeps more views.
    let mut fine = corridor_memory(Growth::Gwr { fraction: 0.25 });
    walk_corridor(&mut fine, 0.0, 8.0);
    assert!(fine.units() > once, "{} against {once}", fine.units());
}

#[test]
fn the_papers_growth_is_a_unit_every_lambda_frames() {
    let mut m = corridor_memory(Growth::Gng);
    m.set_gng_params(GngParams {
        lambda: 20,
        ..GngParams::default()
    });
    walk_corridor(&mut m, 0.0, 8.0);
    // Two units to start, one every 20 of the 160 frames, none removed.
    assert_eq!(m.units(), 2 + 160 / 20);
    // And it keeps growing on a walk it has seen.
    walk_corridor(&mut m, 0.0, 8.0);
    assert_eq!(m.units(), 2 + 320 / 20);
}

#[test]
fn a_full_memory_merges_the_closest_units_and_stays_within_its_budget() {
    let mut free = corridor_memory(Growth::Gwr { fraction: 0.2 });
    walk_corridor(&mut free, 0.0, 24.0);
    let mut bounded = corridor_memory(Growth::Gwr { fraction: 0.2 });
    bounded
        .learn(
            &corridor_frame(0.0).0,
            corridor_frame(0.0).1,
            Some(&corridor_frame(0.0).2),
        )
        .expect("a finite frame");
    let budget = bounded.heap_bytes() + free.units() / 2 * (free.heap_bytes() / free.units());
    bounded.set_budget(Some(budget));
    let mut x = 0.05;
    let mut merged = 0;
    while x < 24.0 {
        let (c, p, pose) = corridor_frame(x);
        merged += bounded
            .learn(&c, p, Some(&pose))
            .expect("a finite frame")
            .merged;
        assert!(
            bounded.heap_bytes() <= budget,
            "{} > {budget}",
            bounded.heap_bytes()
        );
        x += 0.05;
    }
    assert!(merged > 0 && bounded.merges() == merged as u64);
    assert!(
        bounded.units() < free.units(),
        "{} {}",
        bounded.units(),
        free.units()
    );
    // Merging kept the memory spread along the corridor: every place still has a unit near it.
    for x in [1.0, 7.0, 12.0, 20.0, 23.5] {
        let (c, p, pose) = corridor_frame(x);
        let a = bounded
            .assess(
                &c,
                p,
                Some(&pose),
                Scoring::Strips {
                    neighbors: 8,
                    shift: 0,
                    vertical_shift: 0,
                    light_tolerance: 0.0,
                },
                LightMode::Off,
            )
            .expect("a finite frame")
            .unwrap();
        let near = bounded.gng().weights().pose(a.unit)[0];
        assert!(
            (near - x as f32).abs() < 1.5,
            "place {x}: nearest unit at {near}"
        );
    }
}

/// Strip scores as the dense memory of earlier versions gave them: each strip against strips
/// k − shift … k + shift of each candidate's dense features, the worst strip's best match.
fn dense_strip_score(
    units: &[Vec<f32>],
    counts: &[u32],
    pixels: u64,
    columns: usize,
    n: usize,
    shift: usize,
) -> f64 {
    let alpha = features::strip_smoothing(columns);
    let strip_pixels = pixels as f64 / columns as f64;
    let mut worst: f64 = 0.0;
    for k in 0..columns {
        let strip = &counts[k * n..(k + 1) * n];
        let total = strip.iter().map(|&c| f64::from(c)).sum::<f64>() + n as f64 * alpha;
        let mut best = f64::INFINITY;
        for w in units {
            for j in k.saturating_sub(shift)..=(k + shift).min(columns - 1) {
                let mut e = vec![0.0; n];
                feature_distribution(&w[j * n..(j + 1) * n], &mut e);
                let d = strip_pixels + n as f64 * alpha;
                let kl: f64 = strip
                    .iter()
                    .zip(&e)
                    .map(|(&c, &e)| {
                        let p = (f64::from(c) + alpha) / total;
                        let q = (e * strip_pixels + alpha) / d;
                        p * (p / q).ln()
                    })
                    .sum();
                best = best.min(kl.max(0.0));
            }
        }
        worst = worst.max(best);
    }
    worst
}

#[test]
fn compact_units_score_as_dense_ones_within_the_quantisation() {
    // Views of 4 strips of bins=10 whose colours spread over many bins, as a room's do: units
    // are such views, stored compact; frames are other views and changed ones.
    let (columns, bins) = (4usize, 10u32);
    let n = (bins as usize).pow(3);
    let mut rng = SplitMix(12);
    let view = |rng: &mut SplitMix, seed: usize| -> Vec<u32> {
        (0..columns * n)
            .map(|i| {
                let v = rng.next_u64();
                let near = (i * 7 + seed * 131) % 97 < 9;
                if near {
                    (v % 300) as u32
                } else if v.is_multiple_of(23) {
                    (v % 4) as u32
                } else {
                    0
                }
            })
            .collect()
    };
    let hist = HistogramParams {
        bins,
        columns: columns as u32,
        ..HistogramParams::default()
    };
    let layout = FeatureLayout {
        hist_dims: columns * n,
        pose_weight: 1.0,
        orientation_weight: 1.0,
    };
    let mut store = Units::new(columns, n);
    let mut dense = Vec::new();
    for u in 0..6 {
        let c = view(&mut rng, u);
        let pixels: u64 = c.iter().map(|&c| u64::from(c)).sum();
        let mut x = vec![0.0f32; layout.dim()];
        histogram_features(&c, pixels, &mut x[..columns * n]);
        store.push(&x);
        dense.push(x[..columns * n].to_vec());
    }
    let gng = Gng::from_parts(
        store,
        GngParams::default(),
        UnitState {
            errors: vec![0.0; 6],
            habituation: vec![1.0; 6],
            wins: vec![1; 6],
        },
        &[],
        0,
        0,
    );
    let mut m = Memory::from_parts(hist, layout, gng, Growth::Gng, Vec::new());
    let scoring = Scoring::Strips {
        neighbors: 6,
        shift: 1,
        vertical_shift: 0,
        light_tolerance: 0.0,
    };
    let mut largest: f64 = 0.0;
    for seed in 0..12 {
        let c = view(&mut rng, seed % 8);
        let pixels: u64 = c.iter().map(|&c| u64::from(c)).sum();
        let compact = m
            .assess(&c, pixels, None, scoring, LightMode::Off)
            .expect("a finite frame")
            .unwrap()
            .score;
        let reference = dense_strip_score(&dense, &c, pixels, columns, n, 1);
        let diff = (compact - reference).abs();
        largest = largest.max(diff / reference.max(0.1));
        assert!(
            diff <= 0.01 + 0.02 * reference,
            "frame {seed}: compact {compact}, dense {reference}"
        );
    }
    assert!(
        largest > 0.0,
        "the quantisation changes scores a little, never nothing"
    );
}

/// A chain of `n` units, a metre apart in x, uncalibrated.
fn chain_memory(n: usize) -> Memory {
    let mut store = Units::new(1, 8);
    for u in 0..n {
        let mut x = vec![0.0f32; 8 + POSE_DIMS];
        x[8] = u as f32;
        store.push(&x);
    }
    let edges: Vec<crate::gng::Edge> = (1..n as u32)
        .map(|b| crate::gng::Edge {
            a: b - 1,
            b,
            age: 0,
        })
        .collect();
    let gng = Gng::from_parts(
        store,
        GngParams::default(),
        UnitState {
            errors: vec![0.0; n],
            habituation: vec![0.0; n],
            wins: vec![1; n],
        },
        &edges,
        0,
        0,
    );
    let hist = HistogramParams {
        bins: 2,
        ..HistogramParams::default()
    };
    Memory::from_parts(hist, layout(), gng, Growth::Gng, Vec::new())
}

#[test]
fn a_memory_of_fewer_scores_than_a_pool_pools_them_all_for_every_place() {
    // 90 scores over the first 30 of 2,000 units, and no revisits: every place's pool is all
    // 90, found without searching the memory for more.
    let mut m = chain_memory(2000);
    let mut rng = SplitMix(9);
    let mut all = Vec::new();
    for u in 0..30 {
        for _ in 0..3 {
            let s = 1.0 + (rng.next_u64() >> 40) as f64 / (1u64 << 24) as f64;
            m.record(u, s);
            all.push(s as f32);
        }
    }
    let rule = ThresholdRule::FalseAlarmRate(0.05);
    let want = tail_quantile(&mut all, 0.05).unwrap();
    for unit in [0, 15, 29, 30, 1000, 1999] {
        assert_eq!(m.threshold(unit, rule), Some(want), "unit {unit}");
    }
    // One score more still pools everything, and moves the threshold.
    m.record(1500, 9.0);
    all.push(9.0);
    let want = tail_quantile(&mut all, 0.05).unwrap();
    assert_eq!(m.threshold(3, rule), Some(want));
    // Without any score, no threshold.
    let mut empty = chain_memory(50);
    assert_eq!(empty.threshold(7, rule), None);
}

#[test]
fn thresholds_pool_the_neighbourhood_and_mean_the_rate_asked() {
    // A chain of 200 units; the first 100 calibrated on scores 1 + Exp(0.1), the last 100 on
    // 3 + Exp(0.3); ten scores a unit except the units 40–49 and 140–149, which have none.
    let mut m = chain_memory(200);
    let mut rng = SplitMix(4);
    let mut exp = |scale: f64| {
        let u = ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
        -scale * u.ln()
    };
    for u in (0..200).filter(|u| !(40..50).contains(u) && !(140..150).contains(u)) {
        for _ in 0..10 {
            let s = if u < 100 {
                1.0 + exp(0.1)
            } else {
                3.0 + exp(0.3)
            };
            m.record(u, s);
        }
    }
    let rule = ThresholdRule::FalseAlarmRate(0.01);
    let quiet = 1.0 + 0.1 * 100f64.ln();
    let loud = 3.0 + 0.3 * 100f64.ln();
    // Each place's own scores, pooled with its neighbours' (20 units' worth): the units with
    // none borrow theirs.
    for (unit, want) in [
        (5, quiet),
        (45, quiet),
        (75, quiet),
        (125, loud),
        (145, loud),
        (195, loud),
    ] {
        let t = m.threshold(unit, rule).unwrap();
        assert!(
            (t - want).abs() < 0.2 * want,
            "unit {unit}: {t}, the place's 1 % is {want}"
        );
    }
    // A higher rate, a lower threshold; the σ rule still answers.
    let t5 = m.threshold(5, ThresholdRule::FalseAlarmRate(0.05)).unwrap();
    assert!(t5 < m.threshold(5, rule).unwrap());
    assert!(m.threshold(5, ThresholdRule::Sigma(3.0)).unwrap() > 1.0);
    // Pooled 200 scores of a place's 1 %: the tail fit, not the second highest score.
    let mut pool: Vec<f32> = (0..200).map(|_| (1.0 + exp(0.1)) as f32).collect();
    let t = tail_quantile(&mut pool, 0.01).unwrap();
    assert!((t - quiet).abs() < 0.2, "{t}");
    // The learning walk's returns, at 2 + Exp(0.1) everywhere: beside a calibration walk of
    // its own (as high on the whole) the walk's thresholds hold.
    let returns = 2.0 + 0.1 * 100f64.ln();
    for u in 0..200 {
        for _ in 0..10 {
            let s = 2.0 + exp(0.1);
            m.record_revisit(u, s);
        }
    }
    let t = m.threshold(5, rule).unwrap();
    assert!((t - quiet).abs() < 0.2 * quiet, "beside the revisits: {t}");
    // A calibration walk that repeats the learning one scores under half the returns: the
    // returns' threshold holds where it is higher.
    m.clear_calibration();
    for u in 0..200 {
        for _ in 0..10 {
            let s = 0.5 + exp(0.05);
            m.record(u, s);
        }
    }
    for unit in [5, 125] {
        let t = m.threshold(unit, rule).unwrap();
        assert!((t - returns).abs() < 0.2 * returns, "unit {unit}: {t}");
    }
    // The returns alone make a threshold: one walk is enough.
    m.clear_calibration();
    let t = m.threshold(125, rule).unwrap();
    assert!((t - returns).abs() < 0.2 * returns, "the walk alone: {t}");
    // Uncalibrated: none.
    m.set_revisits(Vec::new());
    assert_eq!(m.threshold(5, rule), None);
}

#[test]
fn a_pose_too_far_out_is_an_error_for_learning_and_scoring_and_changes_nothing() {
    // The core takes any pose (the borders refuse these before they get here): a position
    // whose features are not finite, or whose distance from every unit overflows, is an error.
    let hist = HistogramParams {
        bins: 2,
        ..HistogramParams::default()
    };
    let growth = Growth::Gwr {
        fraction: growth::DEFAULT_INSERTION_FRACTION,
    };
    let mut m = Memory::new(hist, layout(), GngParams::default(), growth, 1);
    let at = |x: f64| Pose {
        position: [x, 0.0, 0.0],
        orientation: [0.0, 0.0, 0.0, 1.0],
    };
    let red = [100u32, 0, 0, 0, 0, 0, 0, 0];
    for k in 0..20 {
        m.learn(&red, 100, Some(&at(0.05 * f64::from(k))))
            .expect("a finite frame");
    }
    let strips = Scoring::Strips {
        neighbors: 4,
        shift: 1,
        vertical_shift: 0,
        light_tolerance: 0.0,
    };
    let units = m.units();
    for (x, error) in [
        (1e38, FrameError::NoFiniteDistance),
        (1e300, FrameError::FeaturesNotFinite),
        (3e19, FrameError::NoFiniteDistance),
    ] {
        assert_eq!(
            m.learn(&red, 100, Some(&at(x))),
            Err(error),
            "learning at {x}"
        );
        for scoring in [Scoring::Paper, strips] {
            assert_eq!(
                m.assess(&red, 100, Some(&at(x)), scoring, LightMode::Off)
                    .map(|_| ()),
                Err(error),
                "scoring at {x} with {scoring:?}"
            );
        }
    }
    assert_eq!(m.units(), units);
    let a = m
        .assess(&red, 100, Some(&at(0.5)), strips, LightMode::Off)
        .expect("a finite frame")
        .expect("a memory");
    assert!(a.score.is_finite());
}
