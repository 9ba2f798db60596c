// The cost of `colorhist` on a 1080p frame, for each kind of layout, against the plain
// per-pixel loop (blur, bin, count) of the tests' reference on the same frame.
//
//     cargo bench --bench colorhist
//
// The ratio of the two is printed after the timings.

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
        let t = Instant::now();
        for _ in 0..20 {
            std::hint::black_box(h.compute(&frame));
        }
        fast_times.push((name, format, subsample, t.elapsed() / 20));
    }
    group.finish();

    // The plain loop is slow: time a few frames of it directly rather than under criterion.
    println!("\nfast path against the plain per-pixel loop, same frame:");
    for (name, format, subsample, fast) in fast_times {
        let owned = reference::scene_frame(format, W, H, 0, 7);
        let frame = owned.frame(YuvToRgb::default());
        let t = Instant::now();
        let runs = 3;
        for _ in 0..runs {
            std::hint::black_box(reference::reference_histogram(&frame, params(subsample)));
        }
        let plain = t.elapsed() / runs;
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
