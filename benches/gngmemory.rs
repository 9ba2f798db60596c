// SPDX-License-Identifier: MPL-2.0
// gngmemory's core at the sizes a site grows to, with the default scoring (12 strips of
// bins=10, 48 neighbours in pose, shift 2) and views as sparse as a room's (about 100 of a
// strip's 1000 bins hold colour), over a walk whose camera pans a strip a step:
// - a `detect` frame (the strip match and the frame's threshold from its place's calibration)
//   at 500 and at 100,000 units, against the plain reference of finding the units nearest in
//   pose by scanning every unit, in the same run; with the light followed upstream too; at a
//   place not met for a while at every frame (the camera far from the last frame's place),
//   and, at 100,000 units, walking on through places not met for a while (a patrol's return:
//   each frame meets the few units the last did not);
// - a `detect` frame at 500 units with the strips cut into 1 to 5 rows of cells (colorhist
//   `rows`), each cell holding as many bins as a whole strip does (more than a real cell of a
//   fraction of the pixels would: a bound on the cost), and at 5 rows with each cell holding
//   2/5 of them, as the photographic room's do (plugin-docs/gngmemory.md), the light followed;
// - the coverage of a `detect` frame's 12 × 5 cells (which of them the 48 units nearest in
//   pose saw, as `assess` works it out) at 500 units of cells and at 100,000 of whole strips,
//   beside a whole `detect` frame of that memory, in the same run;
// - a `learn` frame into 10,000 units;
// - loading a model of 100,000 units, against reading its file, and the heap it holds (counted
//   by this benchmark's allocator).
// Memories are built directly (views along a walk, each joined to the next), not learnt, so
// that 100,000 units take seconds.
//
//     cargo bench --bench gngmemory

use std::alloc::{GlobalAlloc, Layout, System};
use std::hint::black_box;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use criterion::{BatchSize, BenchmarkId, Criterion, criterion_group, criterion_main};
use gstnovelty::core::gng::{Edge, Gng, GngParams, SplitMix, UnitState};
use gstnovelty::core::histogram::{Gain, HistogramParams};
use gstnovelty::core::memory::calibration::{ThresholdRule, UnitCalibration};
use gstnovelty::core::memory::coverage::{CameraAxes, CoverGrid, Coverage};
use gstnovelty::core::memory::features::{
    FeatureLayout, POSE_DIMS, histogram_features, pose_features,
};
use gstnovelty::core::memory::growth::Growth;
use gstnovelty::core::memory::light::LightMode;
use gstnovelty::core::memory::strips::MAX_CACHED_UNITS;
use gstnovelty::core::memory::units::Units;
use gstnovelty::core::memory::{Memory, Scoring};
use gstnovelty::core::pose::Pose;

/// The system allocator, counting the bytes held.
struct Counting;

static HELD: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is passed on to the system allocator unchanged; only a counter is kept.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        HELD.fetch_add(layout.size(), Ordering::Relaxed);
        // SAFETY: as the caller promised for `layout`.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        HELD.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: `ptr` came from `alloc` with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        HELD.fetch_add(new_size, Ordering::Relaxed);
        HELD.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: as the caller promised for `ptr` and `layout`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

const STRIPS: usize = 12;
const BINS: usize = 1000;
/// Pixels a strip holds: a 320×240 frame's twelfth.
const STRIP_PIXELS: u32 = 6400;

fn params(rows: usize) -> HistogramParams {
    HistogramParams {
        columns: STRIPS as u32,
        rows: rows as u32,
        ..HistogramParams::default()
    }
}

fn layout(rows: usize) -> FeatureLayout {
    FeatureLayout {
        hist_dims: STRIPS * rows * BINS,
        pose_weight: 10.0,
        orientation_weight: 10.0,
    }
}

/// How the strips are cut: into `rows` cells, each holding `share` of the bins a whole strip
/// holds.
#[derive(Clone, Copy)]
struct Cells {
    rows: usize,
    share: f64,
}

/// Whole strips.
const STRIP: Cells = Cells {
    rows: 1,
    share: 1.0,
};

/// Row `row` of strip `index` of the panorama the walk sees, cut as `cells` says: a dozen
/// dominant colours and a tail of rare ones, about 100 bins in all for a whole strip, the same
/// every time it is asked for.
fn panorama_cell(index: usize, row: usize, cells: Cells) -> Vec<u32> {
    let rows = cells.rows;
    let mut rng = SplitMix(index as u64 ^ 0x5eed_0000 ^ ((row as u64) << 40));
    let mut h = vec![0u32; BINS];
    let pixels = STRIP_PIXELS / rows as u32;
    let mut left = pixels;
    let rare = (90.0 * cells.share).round() as usize;
    let dominant = ((11.0 * cells.share).round() as usize).max(2);
    for _ in 0..rare {
        let bin = (rng.next_u64() % BINS as u64) as usize;
        let n = ((rng.next_u64() % 8) as u32 + 1).min(left);
        h[bin] += n;
        left -= n;
    }
    for _ in 0..dominant {
        let bin = (rng.next_u64() % BINS as u64) as usize;
        let n = ((rng.next_u64() % (1200 / rows as u64)) as u32).min(left);
        h[bin] += n;
        left -= n;
    }
    h[(rng.next_u64() % BINS as u64) as usize] += left;
    h
}

/// The view `i` steps along the walk: strips i … i + 11 of the panorama (the camera pans a
/// strip a step) in `rows` rows, each bin's count off by up to ±10 % (a frame, `noise`) and
/// each cell still holding its pixels, as the histogram.
fn view(i: usize, cells: Cells, noise: Option<&mut SplitMix>) -> (Vec<u32>, u64) {
    let mut h: Vec<u32> = (0..cells.rows)
        .flat_map(|r| (0..STRIPS).flat_map(move |k| panorama_cell(i + k, r, cells)))
        .collect();
    let pixels = STRIP_PIXELS / cells.rows as u32;
    if let Some(rng) = noise {
        for strip in h.chunks_exact_mut(BINS) {
            for c in strip.iter_mut().filter(|c| **c > 0) {
                let f = 1.0 + 0.1 * f64::from(rng.signed_unit());
                *c = (f64::from(*c) * f).round().max(1.0) as u32;
            }
            let total: u32 = strip.iter().sum();
            let largest = strip.iter_mut().max().expect("a strip");
            *largest = (*largest + pixels).saturating_sub(total);
        }
    }
    let total = h.iter().map(|&c| u64::from(c)).sum();
    (h, total)
}

/// The pose `i` steps along a walk that winds over a site of `side` metres.
fn walk_pose(i: usize, units: usize, side: f64) -> Pose {
    let rows = (units as f64).sqrt().ceil() as usize;
    let (row, col) = (i / rows, i % rows);
    let x = side * col as f64 / rows as f64;
    let y = side * row as f64 / rows as f64;
    let yaw = 0.4 * (i as f64 * 0.05).sin()
        + if row % 2 == 0 {
            0.0
        } else {
            std::f64::consts::PI
        };
    Pose {
        position: [x, y, 1.5],
        orientation: [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()],
    }
}

/// A memory of `units` views along a walk over a site that grows with it (a bigger site needs
/// more views: 10 cm between them), each joined to the next and calibrated with 10 scores.
fn memory(units: usize, rng: &mut SplitMix) -> Memory {
    memory_of_cells(units, STRIP, rng)
}

/// `memory` with the strips cut into `cells`.
fn memory_of_cells(units: usize, cells: Cells, rng: &mut SplitMix) -> Memory {
    let rows = cells.rows;
    let side = (units as f64).sqrt() * 0.1;
    let dims = STRIPS * rows * BINS;
    let mut store = Units::new(STRIPS * rows, BINS);
    let mut x = vec![0.0f32; layout(rows).dim()];
    for i in 0..units {
        let (h, total) = view(i, cells, None);
        histogram_features(&h, total, &mut x[..dims]);
        pose_features(
            &walk_pose(i, units, side),
            &layout(rows),
            CameraAxes::default(),
            &mut x[dims..],
        );
        store.push(&x);
    }
    let edges: Vec<Edge> = (1..units as u32)
        .map(|b| Edge {
            a: b - 1,
            b,
            age: 0,
        })
        .collect();
    let state = UnitState {
        errors: vec![0.0; units],
        habituation: vec![0.0; units],
        wins: vec![10; units],
    };
    let gng = Gng::from_parts(store, GngParams::default(), state, &edges, 0, 1);
    let calibration = (0..units)
        .map(|_| {
            let mut c = UnitCalibration::default();
            for _ in 0..10 {
                c.add(
                    0.2 + 0.1 * f64::from(rng.signed_unit().abs()),
                    rng.next_u64(),
                );
            }
            c
        })
        .collect();
    let mut m = Memory::from_parts(
        params(rows),
        layout(rows),
        gng,
        Growth::Gwr { fraction: 0.5 },
        calibration,
    );
    m.set_budget(None);
    m
}

/// 64 frames walked along the memory's walk from a place far into it, a unit's step a frame,
/// 3 cm beside the poses it was learnt at: consecutive frames meet much the same units, as a
/// camera's do. `jump` steps apart instead, each frame is at a place the last did not see.
fn frames_along(units: usize, jump: usize, rng: &mut SplitMix) -> Vec<(Vec<u32>, u64, Pose)> {
    frames_of_cells(units, STRIP, jump, rng)
}

/// `frames_along` with the strips cut into `cells`.
fn frames_of_cells(
    units: usize,
    cells: Cells,
    jump: usize,
    rng: &mut SplitMix,
) -> Vec<(Vec<u32>, u64, Pose)> {
    let side = (units as f64).sqrt() * 0.1;
    let start = units / 3;
    (0..64)
        .map(|k| {
            let i = (start + k * jump) % (units - STRIPS);
            let (h, total) = view(i, cells, Some(rng));
            let mut p = walk_pose(i, units, side);
            p.position[0] += 0.03;
            (h, total, p)
        })
        .collect()
}

const SCORING: Scoring = Scoring::Strips {
    neighbors: 48,
    shift: 2,
    vertical_shift: 1,
    light_tolerance: 0.15,
};
const RULE: ThresholdRule = ThresholdRule::FalseAlarmRate(0.01);

/// What gngmemory does with a detect frame: the assessment and its place's threshold.
fn detect(m: &mut Memory, (h, total, p): &(Vec<u32>, u64, Pose), light: LightMode) -> Option<f64> {
    let a = m
        .assess(black_box(h), *total, Some(p), SCORING, light)
        .ok()??;
    m.threshold(a.unit, RULE).map(|t| a.score - t)
}

fn bench_detect(c: &mut Criterion) {
    let mut rng = SplitMix(5);
    let mut group = c.benchmark_group("gngmemory-detect");
    group.measurement_time(Duration::from_secs(5));
    for units in [500usize, 100_000] {
        let mut m = memory(units, &mut rng);
        let frames = frames_along(units, 1, &mut rng);
        // Detect freezes the model; the caches fill on the first frames.
        for f in &frames {
            detect(&mut m, f, LightMode::Off);
            detect(&mut m, f, LightMode::Upstream { gain: Gain::ONE });
        }
        let mut i = 0;
        group.bench_with_input(BenchmarkId::new("detect frame", units), &units, |b, _| {
            b.iter(|| {
                i = (i + 1) % frames.len();
                detect(&mut m, &frames[i], LightMode::Off)
            })
        });
        group.bench_with_input(
            BenchmarkId::new("detect frame, light followed upstream (the default)", units),
            &units,
            |b, _| {
                b.iter(|| {
                    i = (i + 1) % frames.len();
                    detect(&mut m, &frames[i], LightMode::Upstream { gain: Gain::ONE })
                })
            },
        );
        // Frames far apart: every frame's candidates and relit strips are made afresh, as when
        // the camera comes to a place it has not been at for a while.
        let cold = frames_along(units, 997, &mut rng);
        group.bench_with_input(
            BenchmarkId::new("detect frame at a place not met for a while", units),
            &units,
            |b, _| {
                b.iter(|| {
                    i = (i + 1) % cold.len();
                    detect(&mut m, &cold[i], LightMode::Upstream { gain: Gain::ONE })
                })
            },
        );
        // A patrol walking back through places it has not met for a while: frame after frame
        // along the memory's walk, a unit's step a frame, from a place far from every frame
        // above, so that each frame meets the few units the last did not and none met before.
        // Only at 100,000 units: at 500 the walk would be back among cached units within
        // a lap.
        if units > 10 * MAX_CACHED_UNITS {
            let side = (units as f64).sqrt() * 0.1;
            let mut at = 2 * units / 3;
            let mut walk = SplitMix(11);
            group.bench_with_input(
                BenchmarkId::new(
                    "detect frame walking through places not met for a while",
                    units,
                ),
                &units,
                |b, _| {
                    b.iter_batched(
                        || {
                            at = (at + 1) % (units - STRIPS);
                            let (h, total) = view(at, STRIP, Some(&mut walk));
                            let mut p = walk_pose(at, units, side);
                            p.position[0] += 0.03;
                            (h, total, p)
                        },
                        |f| detect(&mut m, &f, LightMode::Upstream { gain: Gain::ONE }),
                        BatchSize::SmallInput,
                    )
                },
            );
        }
        // The plain reference: the nearest unit in pose by scanning every unit.
        group.bench_with_input(
            BenchmarkId::new("plain reference: pose scan of every unit", units),
            &units,
            |b, _| {
                let mut q = [0.0f32; POSE_DIMS];
                b.iter(|| {
                    i = (i + 1) % frames.len();
                    pose_features(&frames[i].2, &m.layout, m.geometry().axes, &mut q);
                    let store = m.gng().weights();
                    (0..store.len())
                        .map(|u| {
                            (
                                gstnovelty::core::gng::squared_distance(store.pose(u), &q),
                                u,
                            )
                        })
                        .min_by(|a, b| a.0.total_cmp(&b.0))
                })
            },
        );
        println!(
            "{units} units: {:.0} bytes a unit on the heap (model), {} bytes of scoring caches",
            m.heap_bytes() as f64 / units as f64,
            m.cache_bytes()
        );
    }
    group.finish();
}

fn bench_detect_cells(c: &mut Criterion) {
    let mut rng = SplitMix(13);
    let mut group = c.benchmark_group("gngmemory-detect-cells");
    group.measurement_time(Duration::from_secs(5));
    let units = 500;
    let cases = (1..=5)
        .map(|rows| Cells { rows, share: 1.0 })
        .chain([Cells {
            rows: 5,
            share: 0.4,
        }]);
    for cells in cases {
        let Cells { rows, share } = cells;
        let mut m = memory_of_cells(units, cells, &mut rng);
        let frames = frames_of_cells(units, cells, 1, &mut rng);
        let light = LightMode::Upstream { gain: Gain::ONE };
        for f in &frames {
            detect(&mut m, f, light);
        }
        let mut i = 0;
        group.bench_with_input(
            BenchmarkId::new(
                format!(
                    "detect frame, 12 strips x {rows} rows, cells of {share} of a strip's bins, light followed"
                ),
                units,
            ),
            &units,
            |b, _| {
                b.iter(|| {
                    i = (i + 1) % frames.len();
                    detect(&mut m, &frames[i], light)
                })
            },
        );
    }
    group.finish();
}

fn bench_coverage(c: &mut Criterion) {
    let mut rng = SplitMix(17);
    let mut group = c.benchmark_group("gngmemory-coverage");
    group.measurement_time(Duration::from_secs(5));
    // The coverage of 12 × 5 cells (the default) depends on the units' poses alone: at
    // 100,000 units it is set beside a detect frame of whole strips (100,000 units of cells
    // would take some 7 GB, five times the default budget), the cheaper frame, so the ratio
    // there is an upper bound.
    let grid = CoverGrid {
        columns: STRIPS,
        rows: 5,
        shift: 2,
        vertical_shift: 1,
    };
    let cases = [
        (
            500,
            Cells {
                rows: 5,
                share: 0.4,
            },
        ),
        (100_000, STRIP),
    ];
    for (units, cells) in cases {
        let mut m = memory_of_cells(units, cells, &mut rng);
        let frames = frames_of_cells(units, cells, 1, &mut rng);
        let light = LightMode::Upstream { gain: Gain::ONE };
        // Each frame's pose features and the 48 units nearest them, as the strip match finds
        // them (found here once, by a scan, so that only the coverage is timed).
        let layout = layout(cells.rows);
        let views: Vec<([f32; POSE_DIMS], Vec<usize>)> = frames
            .iter()
            .take(64)
            .map(|(_, _, p)| {
                let mut q = [0.0; POSE_DIMS];
                pose_features(p, &layout, m.geometry().axes, &mut q);
                let poses = m.gng().weights();
                let mut near: Vec<(f32, usize)> = (0..m.units())
                    .map(|u| {
                        let d: f32 = poses
                            .pose(u)
                            .iter()
                            .zip(&q)
                            .map(|(a, b)| (a - b) * (a - b))
                            .sum();
                        (d, u)
                    })
                    .collect();
                near.sort_by(|a, b| a.0.total_cmp(&b.0));
                (q, near.iter().take(48).map(|&(_, u)| u).collect())
            })
            .collect();
        for f in &frames {
            detect(&mut m, f, light);
        }
        let mut i = 0;
        let name = format!("detect frame, 12 strips x {} rows", cells.rows);
        group.bench_with_input(BenchmarkId::new(name, units), &units, |b, _| {
            b.iter(|| {
                i = (i + 1) % frames.len();
                detect(&mut m, &frames[i], light)
            })
        });
        let (mut coverage, mut out, mut k) = (Coverage::default(), Vec::new(), 0);
        let geometry = m.geometry();
        group.bench_with_input(
            BenchmarkId::new("coverage of 12 x 5 cells among 48 units", units),
            &units,
            |b, _| {
                b.iter(|| {
                    k = (k + 1) % views.len();
                    let (q, near) = &views[k];
                    let poses = m.gng().weights();
                    coverage.cells(
                        black_box(q),
                        near.iter().map(|&u| poses.pose(u)),
                        &layout,
                        &geometry,
                        grid,
                        &mut out,
                    );
                    black_box(&out);
                })
            },
        );
    }
    group.finish();
}

fn bench_learn(c: &mut Criterion) {
    let mut rng = SplitMix(7);
    let units = 10_000;
    let mut m = memory(units, &mut rng);
    m.set_budget(Some(1 << 30));
    let frames = frames_along(units, 1, &mut rng);
    let mut group = c.benchmark_group("gngmemory-learn");
    group.measurement_time(Duration::from_secs(5));
    let mut i = 0;
    group.bench_function(BenchmarkId::new("learn frame", units), |b| {
        b.iter(|| {
            i = (i + 1) % frames.len();
            let (h, total, p) = &frames[i];
            m.learn(black_box(h), *total, Some(p))
        })
    });
    group.finish();
    println!("learning: {} → {} units", units, m.units());
}

fn bench_load(c: &mut Criterion) {
    let mut rng = SplitMix(11);
    let units = 100_000;
    let path = std::env::temp_dir().join(format!("novelty-bench-{}.gng", std::process::id()));
    let file_bytes = {
        let m = memory(units, &mut rng);
        let bytes = gstnovelty::core::model::encode(&m);
        gstnovelty::core::model::save_bytes(&bytes, &path).expect("a model file");
        bytes.len()
    };
    // The heap a loaded model holds, the allocator's count before and after.
    let before = HELD.load(Ordering::Relaxed);
    let start = Instant::now();
    let loaded = gstnovelty::core::model::load(&path).expect("the model loads");
    let took = start.elapsed();
    let held = HELD.load(Ordering::Relaxed) - before;
    println!(
        "model of {} units: file {:.1} MiB ({:.0} bytes a unit), loaded in {:.2} s, holding \
         {:.1} MiB ({:.0} bytes a unit; the memory counts {:.1} MiB)",
        loaded.units(),
        file_bytes as f64 / f64::from(1 << 20),
        file_bytes as f64 / units as f64,
        took.as_secs_f64(),
        held as f64 / f64::from(1 << 20),
        held as f64 / units as f64,
        loaded.heap_bytes() as f64 / f64::from(1 << 20)
    );
    drop(loaded);
    let mut group = c.benchmark_group("gngmemory-model-100000-units");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(20));
    group.bench_function("load", |b| {
        b.iter(|| gstnovelty::core::model::load(black_box(&path)).expect("the model loads"))
    });
    group.bench_function("plain reference: read the file", |b| {
        b.iter(|| std::fs::read(black_box(&path)).expect("the file"))
    });
    group.finish();
    let _ = std::fs::remove_file(&path);
}

criterion_group!(
    benches,
    bench_detect,
    bench_detect_cells,
    bench_coverage,
    bench_learn,
    bench_load
);
criterion_main!(benches);
