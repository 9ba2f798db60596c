// gngmemory's core: the cost of a `detect` frame (query by pose + KL score) and a `learn`
// frame at 500 units, bins=10 (1000 bins) with pose, and how `detect` grows with the number
// of units (500, 5,000, 50,000: the pose k-d tree against a scan of every unit, the plain
// reference, in the same run).
//
//     cargo bench --bench gngmemory

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use gstnovelty::gng::{Gng, GngParams, SplitMix};
use gstnovelty::histogram::HistogramParams;
use gstnovelty::memory::{FeatureLayout, Memory, POSE_DIMS, UnitStats};
use gstnovelty::pose::Pose;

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
        gstnovelty::memory::histogram_features(&h, total, &mut f);
        weights.extend_from_slice(&f);
        gstnovelty::memory::pose_features(&pose(rng, span), &layout(), &mut scratch);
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
                    gstnovelty::memory::pose_features(&frames[i].2, &m.layout, &mut q);
                    let g = m.gng();
                    (0..g.len())
                        .map(|u| {
                            (
                                gstnovelty::gng::squared_distance(&g.weight(u)[range.clone()], &q),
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

criterion_group!(benches, bench);
criterion_main!(benches);
