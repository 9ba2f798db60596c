// SPDX-License-Identifier: MPL-2.0
// Small frames through the whole chain (issue 39's target: at 64×48, at least 3,000 frames a
// second through `posesidecar ! colorhist ! gngmemory ! changeoverlay`, one core, 100 units),
// with `colorhist` alone on the same frames as the plain reference of the same run.
//
// The camera turns on the spot, a pixel a frame, inside a 360° panorama of 768 × 48 (a random
// scene of the test kit) seen 64 px (30°) at a time, with sensor noise; its poses come from a
// TUM file through `posesidecar`. The model is learnt on one turn (at most 100 units), then
// calibrated on the next, each through the elements at their defaults; the frames measured are a
// third turn's, so they are judged unchanged (the chain's usual frame).
//
//     cargo bench --bench small_frames

use std::io::Write;
use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use gst::prelude::*;
use gstnovelty::core::frame::PixelFormat;
use novelty_testkit::reference;

const W: usize = 64;
const H: usize = 48;
const PANORAMA: usize = 768;
const FPS: u64 = 30;
const UNITS: u32 = 100;

/// Frame `i` of the turn: the panorama's columns from i on, with noise of −2…2.
fn frame(panorama: &reference::OwnedFrame, i: usize, noise: &mut u64) -> Vec<u8> {
    let mut out = vec![0u8; W * H * 3];
    for y in 0..H {
        for x in 0..W {
            let px = (i + x) % PANORAMA;
            for c in 0..3 {
                *noise = noise
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let n = ((*noise >> 33) % 5) as i16 - 2;
                let v = i16::from(panorama.planes[0][(y * PANORAMA + px) * 3 + c]) + n;
                out[(y * W + x) * 3 + c] = v.clamp(0, 255) as u8;
            }
        }
    }
    out
}

/// The poses of `frames` frames turning a pixel (360°/768) a frame about the camera's y axis
/// (optical axes: y down), as a TUM file.
fn write_poses(path: &Path, frames: usize) {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    writeln!(f, "# timestamp tx ty tz qx qy qz qw").unwrap();
    for i in 0..frames {
        let yaw = std::f64::consts::TAU * (i as f64 + W as f64 / 2.0) / PANORAMA as f64;
        let t = i as f64 / FPS as f64;
        let (s, c) = (yaw / 2.0).sin_cos();
        writeln!(f, "{t:.6} 0 0 0 0 {s:.9} 0 {c:.9}").unwrap();
    }
}

fn harness(description: &str) -> gst_check::Harness {
    let mut h = gst_check::Harness::new_parse(description);
    h.set_src_caps_str(&format!(
        "video/x-raw,format=RGB,width={W},height={H},framerate={FPS}/1"
    ));
    h
}

fn push(h: &mut gst_check::Harness, pixels: &[u8], i: usize) {
    let mut buffer = gst::Buffer::from_slice(pixels.to_vec());
    let b = buffer.get_mut().unwrap();
    b.set_pts(gst::ClockTime::SECOND * i as u64 / FPS);
    b.set_duration(gst::ClockTime::SECOND / FPS);
    h.push(buffer).unwrap();
    drop(h.pull().unwrap());
}

fn bench(c: &mut Criterion) {
    gst::init().unwrap();
    gstnovelty::plugin_register_static().unwrap();
    let dir = std::env::temp_dir().join(format!("novelty-bench-small-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (poses, model) = (dir.join("turn.tum"), dir.join("turn.gng"));
    let turns = 3;
    write_poses(&poses, turns * PANORAMA);
    let panorama = reference::scene_frame(PixelFormat::Rgb, PANORAMA, H, 0, 11);
    let mut noise = 5u64;
    let frames: Vec<Vec<u8>> = (0..turns * PANORAMA)
        .map(|i| frame(&panorama, i, &mut noise))
        .collect();
    let location = format!(
        "location=\"{}\" ! colorhist ! gngmemory name=memory model-location=\"{}\" field-of-view=30",
        poses.display(),
        model.display()
    );
    for (mode, turn) in [("learn", 0), ("calibrate", 1)] {
        let mut h = harness(&format!(
            "posesidecar {location} mode={mode} max-units={UNITS}"
        ));
        let start = turn * PANORAMA;
        for (i, f) in frames[start..start + PANORAMA].iter().enumerate() {
            push(&mut h, f, start + i);
        }
        // The model is written when the harness stops its elements.
        drop(h);
    }
    let measured = &frames[2 * PANORAMA..];
    let first = 2 * PANORAMA;
    let mut chain = harness(&format!(
        "posesidecar {location} mode=detect ! changeoverlay"
    ));
    let mut reference = harness("colorhist");
    let mut group = c.benchmark_group("small-frames-64x48");
    group.measurement_time(Duration::from_secs(5));
    let mut i = 0;
    group.bench_function(
        "posesidecar ! colorhist ! gngmemory ! changeoverlay, 100 units",
        |b| {
            b.iter(|| {
                i = (i + 1) % measured.len();
                push(&mut chain, &measured[i], first + i)
            })
        },
    );
    let mut j = 0;
    group.bench_function("plain reference: colorhist alone", |b| {
        b.iter(|| {
            j = (j + 1) % measured.len();
            push(&mut reference, &measured[j], first + j)
        })
    });
    group.finish();
    let memory = chain
        .find_element("gngmemory")
        .expect("the chain's gngmemory");
    println!(
        "the chain's memory: {} units",
        memory.property::<u32>("units")
    );
    drop(chain);
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
