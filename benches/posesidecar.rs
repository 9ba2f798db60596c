// SPDX-License-Identifier: MPL-2.0
// posesidecar's core: loading a trajectory of 1,000,000 poses (target < 1 s, < 64 bytes a
// pose) and the per-frame lookup (target O(log n), well under 1 µs), with a linear scan as
// the plain reference for the lookup.
//
//     cargo bench --bench posesidecar

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use gstnovelty::core::pose::{PoseAt, PoseFormat, PoseTrack};

const POSES: usize = 1_000_000;

/// A TUM trajectory at 30 Hz: a walk round a room with head turns, as SLAM writes it.
fn trajectory() -> String {
    let mut text = String::with_capacity(POSES * 90);
    text.push_str("# timestamp tx ty tz qx qy qz qw\n");
    for i in 0..POSES {
        let t = 1_765_700_000.0 + i as f64 / 30.0;
        let a = i as f64 * 0.001;
        let yaw = a * 3.0 + (a * 17.0).sin() * 0.5;
        text.push_str(&format!(
            "{t:.6} {:.6} {:.6} 1.600000 0.000000 0.000000 {:.9} {:.9}\n",
            4.0 * a.cos(),
            3.0 * a.sin(),
            (yaw / 2.0).sin(),
            (yaw / 2.0).cos()
        ));
    }
    text
}

fn bench(c: &mut Criterion) {
    let text = trajectory();
    let (track, _) = PoseTrack::parse(&text, PoseFormat::Tum).unwrap();
    println!(
        "{} poses, {} bytes of text, {:.1} bytes a pose in memory",
        track.len(),
        text.len(),
        track.heap_bytes() as f64 / track.len() as f64
    );

    let mut group = c.benchmark_group("posesidecar");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(12));
    group.bench_function("load-1M-poses", |b| {
        b.iter(|| PoseTrack::parse(black_box(&text), PoseFormat::Auto).unwrap())
    });
    group.finish();

    let t0 = track.time(0);
    let span = track.time(track.len() - 1) - t0;
    let mut k = 0u64;
    let mut next_time = || {
        // A pseudo-random time within the span, mostly between samples.
        k = k
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        t0 + (k >> 11) as f64 / (1u64 << 53) as f64 * span
    };
    let mut group = c.benchmark_group("posesidecar-lookup");
    // The element's case: frames in order (30 fps video on a 30 Hz trajectory, offset so
    // that every frame falls between two samples), searched from the previous answer.
    let mut hint = 0;
    let mut frame = 0u64;
    group.bench_function(
        "frames in order (search beside the last sample + slerp)",
        |b| {
            b.iter(|| {
                frame = (frame + 1) % (POSES as u64 - 2);
                let t = t0 + (frame as f64 + 0.37) / 30.0;
                track.at_near(black_box(t), 1.0, &mut hint)
            })
        },
    );
    // After a seek: anywhere in the file.
    group.bench_function("random times (coarse index + binary search + slerp)", |b| {
        b.iter(|| track.at(black_box(next_time()), 1.0))
    });
    // The plain reference: find the interval by walking the samples.
    group.sample_size(10);
    group.bench_function("linear scan (reference)", |b| {
        b.iter(|| {
            let t = black_box(next_time());
            let mut i = 0;
            while i + 1 < track.len() && track.time(i + 1) < t {
                i += 1;
            }
            i
        })
    });
    group.finish();
    assert!(matches!(track.at(t0 + 1.0, 1.0), PoseAt::Pose { .. }));
}

criterion_group!(benches, bench);
criterion_main!(benches);
