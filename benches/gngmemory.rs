// gngmemory's core: the cost of a `detect` frame (query by pose + KL score) and a `learn`
// frame at 500 units, bins=10 (1000 bins) with pose, and how `detect` grows with the number
// of units (500, 5,000, 50,000: the pose k-d tree against a scan of every unit, the plain
// reference, in the same run). Then `scoring=strips` at 12 strips, 500 units, 48 neighbours,
// shift 2, against the obvious code (every bin of every candidate strip, no cache) in the same
// run, and the size of that model's file; with the light followed upstream (colorhist
// normalize=memory, the default), too.
//
//     cargo bench --bench gngmemory

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use gstnovelty::core::gng::{Gng, GngParams, SplitMix};
use gstnovelty::core::histogram::HistogramParams;
use gstnovelty::core::memory::{FeatureLayout, Memory, POSE_DIMS, Scoring, UnitStats};
use gstnovelty::core::pose::Pose;

const BINS: usize = 1000;

fn layout() -> FeatureLayout {
    FeatureLayout {
        hist_dims: BINS,
        pose_weight: 10.0,
        orientation_weight: 10.0,
    }
}

/// A frame's histogram: a few dominant colours and a tail, as a room gives.
fn histogram(rng: &mut SplitMix) -> Vec<u32> {
    let mut h = vec![0u32; BINS];
    for _ in 0..40 {
        let bin = (rng.next_u64() % BINS as u64) as usize;
        h[bin] += (rng.next_u64() % 4000) as u32;
    }
    h
}

fn pose(rng: &mut SplitMix, span: f64) -> Pose {
    let yaw = f64::from(rng.signed_unit()) * std::f64::consts::PI;
    Pose {
        position: [
            span * f64::from(rng.signed_unit()),
            span * f64::from(rng.signed_unit()),
            1.5,
        ],
        orientation: [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()],
    }
}

/// A memory of `units` units spread over a room that grows with the memory (as a bigger site
/// needs more units), built directly rather than learnt, so that 50,000 units take seconds.
fn memory(units: usize, rng: &mut SplitMix) -> Memory {
    let dim = BINS + POSE_DIMS;
    let span = (units as f64).sqrt() * 0.5;
    let mut weights = Vec::with_capacity(units * dim);
    let mut scratch = vec![0.0f32; POSE_DIMS];
    for _ in 0..units {
        let h = histogram(rng);
        let total: u64 = h.iter().map(|&c| u64::from(c)).sum();
        let mut f = vec![0.0f32; BINS];
        gstnovelty::core::memory::histogram_features(&h, total, &mut f);
        weights.extend_from_slice(&f);
        gstnovelty::core::memory::pose_features(&pose(rng, span), &layout(), &mut scratch);
        weights.extend_from_slice(&scratch);
    }
    let params = GngParams {
        max_units: units as u32,
        ..GngParams::default()
    };
    let gng = Gng::from_parts(dim, params, weights, vec![0.0; units], &[], 0, 1);
    let stats = vec![
        UnitStats {
            count: 10,
            mean: 0.1,
            m2: 0.01
        };
        units
    ];
    let hist = HistogramParams::default();
    Memory::from_parts(hist, layout(), gng, stats)
}

fn bench(c: &mut Criterion) {
    let mut rng = SplitMix(5);
    let frames: Vec<(Vec<u32>, u64, Pose)> = (0..64)
        .map(|_| {
            let h = histogram(&mut rng);
            let total = h.iter().map(|&c| u64::from(c)).sum();
            (h, total, pose(&mut rng, 10.0))
        })
        .collect();

    let mut group = c.benchmark_group("gngmemory-500-units");
    group.measurement_time(Duration::from_secs(4));
    let mut m = memory(500, &mut rng);
    let mut i = 0;
    group.bench_function("detect frame (pose)", |b| {
        b.iter(|| {
            i = (i + 1) % frames.len();
            let (h, total, p) = &frames[i];
            m.assess(black_box(h), *total, Some(p))
        })
    });
    // Learning from a trained-size network: 500 units, insertions every λ frames.
    let mut learner = Memory::new(
        HistogramParams::default(),
        layout(),
        GngParams::default(),
        0,
    );
    for k in 0..60_000 {
        let (h, total, p) = &frames[k % frames.len()];
        learner.learn(h, *total, Some(p));
        if learner.units() >= 500 {
            break;
        }
    }
    group.bench_function(
        format!("learn frame (pose, {} units)", learner.units()),
        |b| {
            b.iter(|| {
                i = (i + 1) % frames.len();
                let (h, total, p) = &frames[i];
                learner.learn(black_box(h), *total, Some(p))
            })
        },
    );
    group.finish();

    let mut group = c.benchmark_group("gngmemory-detect-scaling");
    group.measurement_time(Duration::from_secs(4));
    for units in [500usize, 5_000, 50_000] {
        let mut m = memory(units, &mut rng);
        let (h, total, p) = frames[0].clone();
        let _ = m.assess(&h, total, Some(&p)); // builds the index
        group.bench_with_input(
            BenchmarkId::new("detect, k-d tree", units),
            &units,
            |b, _| {
                b.iter(|| {
                    i = (i + 1) % frames.len();
                    let (h, total, p) = &frames[i];
                    m.assess(black_box(h), *total, Some(p))
                })
            },
        );
        // The plain reference: the nearest units in pose by scanning every unit.
        let range = m.layout.pose_range();
        group.bench_with_input(
            BenchmarkId::new("pose scan of every unit", units),
            &units,
            |b, _| {
                let mut q = vec![0.0f32; POSE_DIMS];
                b.iter(|| {
                    i = (i + 1) % frames.len();
                    gstnovelty::core::memory::pose_features(&frames[i].2, &m.layout, &mut q);
                    let g = m.gng();
                    (0..g.len())
                        .map(|u| {
                            (
                                gstnovelty::core::gng::squared_distance(
                                    &g.weight(u)[range.clone()],
                                    &q,
                                ),
                                u,
                            )
                        })
                        .min_by(|a, b| a.0.total_cmp(&b.0))
                })
            },
        );
    }
    group.finish();
}

const STRIPS: usize = 12;

/// A memory of 500 units of 12 strips of bins=10 with poses, built directly.
fn strip_memory(rng: &mut SplitMix) -> Memory {
    let units = 500;
    let hist_dims = STRIPS * BINS;
    let layout = FeatureLayout {
        hist_dims,
        ..layout()
    };
    let dim = hist_dims + POSE_DIMS;
    let mut weights = Vec::with_capacity(units * dim);
    let mut scratch = vec![0.0f32; POSE_DIMS];
    for _ in 0..units {
        let h: Vec<u32> = (0..STRIPS).flat_map(|_| strip_histogram(rng)).collect();
        let total: u64 = h.iter().map(|&c| u64::from(c)).sum();
        let mut f = vec![0.0f32; hist_dims];
        gstnovelty::core::memory::histogram_features(&h, total, &mut f);
        weights.extend_from_slice(&f);
        gstnovelty::core::memory::pose_features(&pose(rng, 10.0), &layout, &mut scratch);
        weights.extend_from_slice(&scratch);
    }
    let params = GngParams {
        max_units: units as u32,
        ..GngParams::default()
    };
    let gng = Gng::from_parts(dim, params, weights, vec![0.0; units], &[], 0, 1);
    let stats = vec![UnitStats::default(); units];
    let hist = HistogramParams {
        columns: STRIPS as u32,
        ..HistogramParams::default()
    };
    Memory::from_parts(hist, layout, gng, stats)
}

/// One strip of a 1080p frame (160 × 1080 pixels, as every frame of a stream has): a few
/// dominant colours and a tail.
fn strip_histogram(rng: &mut SplitMix) -> Vec<u32> {
    const PIXELS: u32 = 160 * 1080;
    let mut h = vec![0u32; BINS];
    let mut left = PIXELS;
    for _ in 0..30 {
        let bin = (rng.next_u64() % BINS as u64) as usize;
        let n = ((rng.next_u64() % 12_000) as u32).min(left);
        h[bin] += n;
        left -= n;
    }
    h[(rng.next_u64() % BINS as u64) as usize] += left;
    h
}

/// The obvious strip scoring: for every strip, every candidate unit and every shift, the KL
/// divergence over every bin, the expected side taken from the unit's weights each time.
fn plain_strip_score(m: &Memory, counts: &[u32], candidates: &[usize], shift: usize) -> f64 {
    let alpha = gstnovelty::core::memory::strip_smoothing(STRIPS as u32);
    let pixels: u64 = counts.iter().map(|&c| u64::from(c)).sum();
    let strip_pixels = pixels as f64 / STRIPS as f64;
    let mut e = vec![0f64; BINS];
    let mut worst = 0.0f64;
    for k in 0..STRIPS {
        let strip = &counts[k * BINS..(k + 1) * BINS];
        let total = strip.iter().map(|&c| f64::from(c)).sum::<f64>() + BINS as f64 * alpha;
        let mut best = f64::INFINITY;
        for &u in candidates {
            for j in k.saturating_sub(shift)..=(k + shift).min(STRIPS - 1) {
                let w = &m.gng().weight(u)[j * BINS..(j + 1) * BINS];
                gstnovelty::core::memory::feature_distribution(w, &mut e);
                let denominator = strip_pixels + BINS as f64 * alpha;
                let kl: f64 = strip
                    .iter()
                    .zip(&e)
                    .map(|(&c, &q)| {
                        let p = (f64::from(c) + alpha) / total;
                        let q = (q * strip_pixels + alpha) / denominator;
                        p * (p / q).ln()
                    })
                    .sum();
                best = best.min(kl);
            }
        }
        worst = worst.max(best.max(0.0));
    }
    worst
}

fn bench_strips(c: &mut Criterion) {
    let mut rng = SplitMix(9);
    let mut m = strip_memory(&mut rng);
    let frames: Vec<(Vec<u32>, u64, Pose)> = (0..16)
        .map(|_| {
            let h: Vec<u32> = (0..STRIPS)
                .flat_map(|_| strip_histogram(&mut rng))
                .collect();
            let total = h.iter().map(|&c| u64::from(c)).sum();
            (h, total, pose(&mut rng, 10.0))
        })
        .collect();
    // As learnt (the plain reference computes this), and with gngmemory's default light
    // tolerance.
    let scoring = Scoring::Strips {
        neighbors: 48,
        shift: 2,
        light_tolerance: 0.0,
    };
    let light_scoring = Scoring::Strips {
        neighbors: 48,
        shift: 2,
        light_tolerance: 0.15,
    };
    let mut group = c.benchmark_group("gngmemory-strips-12x1000-500-units");
    group.measurement_time(Duration::from_secs(4));
    // Detect freezes the model: the per-unit caches fill on the first frames.
    for (h, total, p) in &frames {
        let _ = m.assess_with(h, *total, Some(p), scoring);
        let _ = m.assess_with(h, *total, Some(p), light_scoring);
    }
    // The random frames' light, relative to their matches, is off 1 on most of them: the
    // relit pass runs.
    let off = frames
        .iter()
        .filter(|(h, total, p)| {
            m.assess_with(h, *total, Some(p), light_scoring)
                .unwrap()
                .light
                != 1.0
        })
        .count();
    println!(
        "frames with a light estimated off 1: {off} of {}",
        frames.len()
    );
    let mut i = 0;
    // The default pipeline: colorhist normalize=memory scales the frames, and each frame's
    // light is probed ±2 % (so the relit strips of its matches are cached too).
    for (name, set, sc, follow) in [
        (
            "detect frame (pose, 48 neighbours, shift 2)",
            &frames,
            scoring,
            false,
        ),
        (
            "detect frame, light-tolerance 0.15",
            &frames,
            light_scoring,
            false,
        ),
        (
            "detect frame, light-tolerance 0.15, followed upstream (the default)",
            &frames,
            light_scoring,
            true,
        ),
    ] {
        m.set_frame_gain(follow.then_some(1.0));
        for (h, total, p) in set {
            let _ = m.assess_with(h, *total, Some(p), sc);
        }
        group.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % set.len();
                let (h, total, p) = &set[i];
                m.assess_with(black_box(h), *total, Some(p), sc)
            })
        });
    }
    m.set_frame_gain(None);
    let (h, total, p) = &frames[0];
    let fast = m.assess_with(h, *total, Some(p), scoring).unwrap();
    let candidates: Vec<usize> = {
        let mut q = [0.0f32; POSE_DIMS];
        gstnovelty::core::memory::pose_features(p, &m.layout, &mut q);
        m.nearest_in_pose(&q, 48)
            .into_iter()
            .map(|(u, _)| u)
            .collect()
    };
    let plain = plain_strip_score(&m, h, &candidates, 2);
    assert!(
        (plain - fast.score).abs() < 1e-3 * plain.max(1.0),
        "plain {plain} fast {}",
        fast.score
    );
    // Learning into the 500 units: the winner search runs over 12,009 dimensions.
    let mut learner = m.clone();
    group.bench_function("learn frame (pose)", |b| {
        b.iter(|| {
            i = (i + 1) % frames.len();
            let (h, total, p) = &frames[i];
            learner.learn(black_box(h), *total, Some(p))
        })
    });
    group.sample_size(10);
    group.bench_function("detect frame, the plain reference", |b| {
        b.iter(|| plain_strip_score(&m, black_box(h), &candidates, 2))
    });
    group.finish();
    let bytes = gstnovelty::core::model::encode(&m).len();
    println!(
        "model file of 500 units x 12 strips x 1000 bins: {bytes} bytes ({:.1} MiB)",
        bytes as f64 / (1 << 20) as f64
    );
}

criterion_group!(benches, bench, bench_strips);
criterion_main!(benches);
