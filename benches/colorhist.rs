// The cost of `colorhist` on a 1080p frame, for each kind of layout, against the plain
// per-pixel loop (blur, bin, count) of the tests' reference on the same frame.
//
//     cargo bench --bench colorhist
//
// Criterion's figures are means over samples; after them, the best of 100 runs of the fast
// path and of 3 runs of the plain loop are printed with their ratio.

use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use gstnovelty::histogram::{HistogramParams, Histogrammer, PixelFormat, YuvToRgb};

#[path = "../tests/common/reference.rs"]
mod reference;

const W: usize = 1920;
const H: usize = 1080;

fn params(subsample: u32) -> HistogramParams {
    HistogramParams {
        subsample,
        ..HistogramParams::default()
    }
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("colorhist-1080p");
    group
        .sample_size(30)
        .measurement_time(Duration::from_secs(4));
    let cases = [
        ("RGB", PixelFormat::Rgb, 1),
        ("BGRx", PixelFormat::Bgrx, 1),
        ("I420", PixelFormat::I420, 1),
        ("NV12", PixelFormat::Nv12, 1),
        ("YUY2", PixelFormat::Yuy2, 1),
        ("RGB-subsample2", PixelFormat::Rgb, 2),
    ];
    let mut fast_times = Vec::new();
    for (name, format, subsample) in cases {
        let owned = reference::scene_frame(format, W, H, 0, 7);
        let frame = owned.frame(YuvToRgb::default());
        let mut h = Histogrammer::new(params(subsample)).unwrap();
        group.bench_function(name, |b| b.iter(|| h.compute(&frame)));
        // The best of many runs: this shared machine's neighbours inflate the mean.
        let best = (0..100)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(h.compute(&frame));
                t.elapsed()
            })
            .min()
            .unwrap();
        fast_times.push((name, format, subsample, best));
    }
    group.finish();

    // The plain loop is slow: time a few frames of it directly rather than under criterion.
    println!("\nbest of 100 runs of the fast path against the plain per-pixel loop, same frame:");
    for (name, format, subsample, fast) in fast_times {
        let owned = reference::scene_frame(format, W, H, 0, 7);
        let frame = owned.frame(YuvToRgb::default());
        let plain = (0..3)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(reference::reference_histogram(&frame, params(subsample)));
                t.elapsed()
            })
            .min()
            .unwrap();
        println!(
            "  {name:16} fast {:8.3} ms   plain {:8.3} ms   ratio {:5.1}x",
            fast.as_secs_f64() * 1e3,
            plain.as_secs_f64() * 1e3,
            plain.as_secs_f64() / fast.as_secs_f64()
        );
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
