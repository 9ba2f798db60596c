// SPDX-License-Identifier: MPL-2.0
// The cost of `colorhist` on a 1080p frame, for each kind of layout, against the plain
// per-pixel loop (blur, bin, count) of the tests' reference on the same frame.
//
//     cargo bench --bench colorhist
//
// Criterion's figures are means over samples; after them, the best of 100 runs of the fast
// path and of 3 runs of the plain loop are printed with their ratio, and the cost of
// `normalize=gain` and of `normalize=memory` (binning with a gain gngmemory asked for) against
// `none` on the same frames, timed interleaved.
//
// Every case alternates between two frames of slightly different brightness, so that with
// `normalize=gain` each frame has a new gain (as in a video) and its binning is set up anew.
// The cases of one histogram (`columns=1`) measure the layouts; those named `cells-12xR` are
// the element's defaults (12 strips, the 1080p decimation of 5 that `max-samples` picks, the
// gain of `normalize=memory`) with the strips cut into R rows, and then at every pixel.

use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use gstnovelty::core::colour::YuvToRgb;
use gstnovelty::core::frame::PixelFormat;
use gstnovelty::core::histogram::{Gain, HistogramParams, Histogrammer, Normalize};

use novelty_testkit::reference;

const W: usize = 1920;
const H: usize = 1080;

fn params(subsample: u32, normalize: Normalize) -> HistogramParams {
    HistogramParams {
        subsample,
        normalize,
        ..HistogramParams::default()
    }
}

/// The element's defaults on a 1080p frame, its strips cut into `rows`, at `subsample`.
fn cells(rows: u32, subsample: u32) -> HistogramParams {
    HistogramParams {
        columns: 12,
        rows,
        ..params(subsample, Normalize::Memory)
    }
}

/// The gain `normalize=memory` is asked for in these cases: 10 % more light undone.
fn memory_gain() -> Gain {
    Gain::undoing(1.1)
}

/// A histogrammer for `params`, asked for `memory_gain()` when it follows the memory.
fn histogrammer(params: HistogramParams) -> Histogrammer {
    let mut h = Histogrammer::new(params).unwrap();
    h.set_requested_gain(memory_gain());
    h
}

/// Two 1080p frames of the scene, the second 2 % darker.
fn frames(format: PixelFormat) -> [reference::OwnedFrame; 2] {
    [1.0, 0.98].map(|light| reference::scene_frame(format, W, H, 0, 7).scaled(light))
}

/// The best of `runs` histograms, alternating between the two frames.
fn best_of(h: &mut Histogrammer, frames: &[reference::OwnedFrame; 2], runs: usize) -> Duration {
    let views = frames.each_ref().map(|f| f.frame(YuvToRgb::default()));
    (0..runs)
        .map(|i| {
            let t = Instant::now();
            std::hint::black_box(h.compute(&views[i % 2]));
            t.elapsed()
        })
        .min()
        .unwrap()
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("colorhist-1080p");
    group
        .sample_size(30)
        .measurement_time(Duration::from_secs(4));
    // The default, normalize=memory, as none until gngmemory asks for a gain, and with the
    // gain that undoes 10 % more light (saturated windows kept in the top bin).
    let layouts = [
        ("RGB", PixelFormat::Rgb, 1, Normalize::None),
        ("BGRx", PixelFormat::Bgrx, 1, Normalize::None),
        ("I420", PixelFormat::I420, 1, Normalize::None),
        ("NV12", PixelFormat::Nv12, 1, Normalize::None),
        ("YUY2", PixelFormat::Yuy2, 1, Normalize::None),
        ("NV21", PixelFormat::Nv21, 1, Normalize::None),
        ("Y42B", PixelFormat::Y42b, 1, Normalize::None),
        ("Y444", PixelFormat::Y444, 1, Normalize::None),
        ("I420_10LE", PixelFormat::I420_10le, 1, Normalize::None),
        ("P010", PixelFormat::P010, 1, Normalize::None),
        ("RGB-subsample2", PixelFormat::Rgb, 2, Normalize::None),
        // The defaults' picks on 1080p and 4K (subsample=0 within max-samples: 6 and 11) and
        // those of the budget before (5 and 8), with 3 for the denser path of the rows'
        // decimation.
        ("I420-subsample3", PixelFormat::I420, 3, Normalize::None),
        ("I420-subsample5", PixelFormat::I420, 5, Normalize::None),
        ("I420-subsample6", PixelFormat::I420, 6, Normalize::None),
        ("NV12-subsample6", PixelFormat::Nv12, 6, Normalize::None),
        ("I420-subsample8", PixelFormat::I420, 8, Normalize::None),
        ("I420-subsample11", PixelFormat::I420, 11, Normalize::None),
        ("RGB-gain", PixelFormat::Rgb, 1, Normalize::Gain),
        ("I420-gain", PixelFormat::I420, 1, Normalize::Gain),
        ("RGB-memory-1/1.1", PixelFormat::Rgb, 1, Normalize::Memory),
        ("I420-memory-1/1.1", PixelFormat::I420, 1, Normalize::Memory),
    ];
    let mut cases: Vec<(String, PixelFormat, HistogramParams)> = layouts
        .into_iter()
        .map(|(name, format, subsample, normalize)| {
            (name.to_string(), format, params(subsample, normalize))
        })
        .collect();
    for subsample in [6, 5, 1] {
        for rows in 1..=5 {
            let name = format!("I420-cells-12x{rows}-subsample{subsample}");
            cases.push((name, PixelFormat::I420, cells(rows, subsample)));
        }
    }
    let mut fast_times = Vec::new();
    for (name, format, p) in cases {
        let frames = frames(format);
        let views = frames.each_ref().map(|f| f.frame(YuvToRgb::default()));
        let mut h = histogrammer(p);
        let mut i = 0;
        group.bench_function(&name, |b| {
            b.iter(|| {
                i += 1;
                h.compute(&views[i % 2])
            })
        });
        // The best of many runs: this shared machine's neighbours inflate the mean.
        let best = best_of(&mut h, &frames, 100);
        fast_times.push((name, format, p, best));
    }
    // The part of the gain's cost that does not depend on the noise of a whole frame's timing:
    // the mean brightness over the gain grid.
    for (name, format) in [
        ("RGB-frame-gain", PixelFormat::Rgb),
        ("I420-frame-gain", PixelFormat::I420),
    ] {
        let frames = frames(format);
        let view = frames[0].frame(YuvToRgb::default());
        let mut h = histogrammer(params(1, Normalize::Gain));
        group.bench_function(name, |b| b.iter(|| h.frame_gain(&view)));
    }
    group.finish();

    // The plain loop is slow: time a few frames of it directly rather than under criterion.
    println!("\nbest of 100 runs of the fast path against the plain per-pixel loop, same frame:");
    for (name, format, p, fast) in fast_times {
        let owned = reference::scene_frame(format, W, H, 0, 7);
        let frame = owned.frame(YuvToRgb::default());
        let plain = (0..3)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(if p.normalize == Normalize::Memory {
                    reference::reference_histogram_with(&frame, p, memory_gain())
                } else {
                    reference::reference_histogram(&frame, p)
                });
                t.elapsed()
            })
            .min()
            .unwrap();
        println!(
            "  {name:32} fast {:8.3} ms   plain {:8.3} ms   ratio {:5.1}x",
            fast.as_secs_f64() * 1e3,
            plain.as_secs_f64() * 1e3,
            plain.as_secs_f64() / fast.as_secs_f64()
        );
    }

    // The cost of the gain: none and gain (or memory) in turn, 20 rounds of the best of 10.
    for other in [Normalize::Gain, Normalize::Memory] {
        println!("\nnormalize={other} against none, interleaved, best of 200 runs each:");
        for (name, format) in [("RGB", PixelFormat::Rgb), ("I420", PixelFormat::I420)] {
            let frames = frames(format);
            let mut none = histogrammer(params(1, Normalize::None));
            let mut gain = histogrammer(params(1, other));
            let (mut t_none, mut t_gain) = (Duration::MAX, Duration::MAX);
            for _ in 0..20 {
                t_none = t_none.min(best_of(&mut none, &frames, 10));
                t_gain = t_gain.min(best_of(&mut gain, &frames, 10));
            }
            println!(
                "  {name:5} none {:7.3} ms   {other} {:7.3} ms   cost {:+5.1} %",
                t_none.as_secs_f64() * 1e3,
                t_gain.as_secs_f64() * 1e3,
                100.0 * (t_gain.as_secs_f64() / t_none.as_secs_f64() - 1.0)
            );
        }
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
