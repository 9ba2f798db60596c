// SPDX-License-Identifier: MPL-2.0
// Long runs that a leak would show in: a soak of a million frames through the whole chain
// (posesidecar, colorhist, gngmemory in detect, changeoverlay), and a thousand NULL ↔
// PLAYING cycles of the chain writing its model. Both sample the process's resident memory
// (VmRSS) and its open files. The soak takes minutes: `#[ignore]`, run with
//   cargo test --release --test soak -- --include-ignored --nocapture --test-threads=1
// Each test runs itself again in a child with glibc's malloc held to one arena
// (MALLOC_ARENA_MAX=1): by default glibc opens another per-thread arena when a streaming
// thread meets a busy one, now and then, a step of about a megabyte in RSS that says nothing
// of a leak. One arena leaves what the code itself keeps.

mod common;

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use gst::prelude::*;

const WIDTH: u32 = 64;
const HEIGHT: u32 = 48;
const FPS: u32 = 30;
const KIB: f64 = 1024.0;

/// Runs `test` again in a child process with one malloc arena, unless this is that child;
/// true in the child, which then does the work.
fn in_one_arena(test: &str) -> bool {
    if std::env::var_os("MALLOC_ARENA_MAX").is_some() {
        return true;
    }
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", test, "--include-ignored", "--nocapture"])
        .args(["--test-threads=1"])
        .env("MALLOC_ARENA_MAX", "1")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    print!("{stdout}");
    eprint!("{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        out.status.success(),
        "{test} in one malloc arena: {}",
        out.status
    );
    assert!(
        stdout.contains("test result: ok. 1 passed"),
        "the child ran {test}"
    );
    false
}

/// The process's resident memory in KiB, from /proc/self/status.
fn rss_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .expect("VmRSS in /proc/self/status")
}

fn open_files() -> usize {
    std::fs::read_dir("/proc/self/fd").unwrap().count()
}

/// A working directory with a TUM sidecar for `seconds` of a walk round a circle of 1 m
/// (a lap a minute, looking outwards), a pose every half second.
fn walk(name: &str, seconds: u32) -> (PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!("novelty-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut tum = String::new();
    for k in 0..=2 * seconds {
        let t = f64::from(k) / 2.0;
        let a = t * std::f64::consts::TAU / 60.0;
        let (s, c) = (a / 2.0).sin_cos();
        tum.push_str(&format!("{t} {} {} 1.5 0 0 {s} {c}\n", a.cos(), a.sin()));
    }
    let sidecar = dir.join("walk.tum");
    std::fs::write(&sidecar, tum).unwrap();
    (dir, sidecar)
}

fn chain(sidecar: &Path, model: &Path, mode: &str, frames: u64, tail: &str) -> String {
    format!(
        "videotestsrc pattern=ball num-buffers={frames} \
         ! video/x-raw,format=RGB,width={WIDTH},height={HEIGHT},framerate={FPS}/1 \
         ! posesidecar location=\"{}\" ! colorhist ! gngmemory mode={mode} \
         model-location=\"{}\" {tail}",
        sidecar.display(),
        model.display()
    )
}

/// Runs a pipeline to its end of stream, failing on an error.
fn run(description: &str) {
    let pipeline = common::launch(description);
    pipeline.set_state(gst::State::Playing).unwrap();
    wait_eos(&pipeline);
    pipeline.set_state(gst::State::Null).unwrap();
}

fn wait_eos(pipeline: &gst::Pipeline) {
    let bus = pipeline.bus().unwrap();
    for msg in bus.iter_timed(gst::ClockTime::NONE) {
        match msg.view() {
            gst::MessageView::Error(e) => panic!("{}: {:?}", e.error(), e.debug()),
            gst::MessageView::Eos(_) => return,
            _ => {}
        }
    }
}

/// A model learnt on two laps and calibrated on a third.
fn learnt_model(dir: &Path, sidecar: &Path) -> PathBuf {
    let model = dir.join("soak.gng");
    let lap = u64::from(60 * FPS);
    run(&chain(sidecar, &model, "learn", 2 * lap, "! fakesink"));
    run(&chain(sidecar, &model, "calibrate", lap, "! fakesink"));
    model
}

fn growth_line(what: &str, samples: &[(u64, u64)]) -> (f64, f64) {
    let (first, last) = (samples[0].1, samples[samples.len() - 1].1);
    let peak = samples.iter().map(|s| s.1).max().unwrap();
    let growth = (last as f64 - first as f64) / KIB;
    let peak_growth = (peak as f64 - first as f64) / KIB;
    println!(
        "{what}: RSS {:.1} MiB after the warm-up, {:.1} MiB at the end: growth {growth:+.2} MiB \
         (peak {peak_growth:+.2} MiB); samples (count, KiB): {samples:?}",
        first as f64 / KIB,
        last as f64 / KIB,
    );
    (growth, peak_growth)
}

#[test]
#[ignore = "a million frames: cargo test --release --test soak -- --include-ignored"]
fn a_million_frames_through_the_chain_keep_memory_flat() {
    const FRAMES: u64 = 1_000_000;
    const SAMPLE_EVERY: u64 = 50_000;
    const WARM_UP: u64 = 100_000;
    if !in_one_arena("a_million_frames_through_the_chain_keep_memory_flat") {
        return;
    }
    common::init();
    let seconds = (FRAMES / u64::from(FPS)) as u32 + 2;
    let (dir, sidecar) = walk("soak", seconds);
    let model = learnt_model(&dir, &sidecar);

    let pipeline = common::launch(&chain(
        &sidecar,
        &model,
        "detect",
        FRAMES,
        "! changeoverlay mode=overlay ! fakesink name=sink",
    ));
    let samples = Arc::new(Mutex::new(Vec::new()));
    let count = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let pad = pipeline
        .by_name("sink")
        .unwrap()
        .static_pad("sink")
        .unwrap();
    {
        let (samples, count) = (samples.clone(), count.clone());
        pad.add_probe(gst::PadProbeType::BUFFER, move |_, _| {
            let n = count.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            if n >= WARM_UP && n.is_multiple_of(SAMPLE_EVERY) {
                samples.lock().unwrap().push((n, rss_kib()));
            }
            gst::PadProbeReturn::Ok
        });
    }
    let files = open_files();
    let start = std::time::Instant::now();
    pipeline.set_state(gst::State::Playing).unwrap();
    // The bus is read throughout, as an application would: `novelty` messages do not pile up.
    let bus = pipeline.bus().unwrap();
    let mut novelty = 0u64;
    for msg in bus.iter_timed(gst::ClockTime::NONE) {
        match msg.view() {
            gst::MessageView::Error(e) => panic!("{}: {:?}", e.error(), e.debug()),
            gst::MessageView::Eos(_) => break,
            gst::MessageView::Element(m)
                if m.structure().is_some_and(|s| s.name() == "novelty") =>
            {
                novelty += 1
            }
            _ => {}
        }
    }
    pipeline.set_state(gst::State::Null).unwrap();
    let frames = count.load(std::sync::atomic::Ordering::Relaxed);
    let elapsed = start.elapsed().as_secs_f64();
    println!(
        "soak: {frames} frames in {elapsed:.0} s ({:.0} frames/s), {novelty} novelty messages, \
         open files {files} before and {} after",
        frames as f64 / elapsed,
        open_files()
    );
    let (growth, _) = growth_line("soak", &samples.lock().unwrap());
    assert_eq!(frames, FRAMES);
    assert!(growth <= 1.0, "RSS grew {growth:.2} MiB over the soak");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_thousand_state_cycles_keep_memory_and_files_flat() {
    const CYCLES: u64 = 1000;
    const WARM_UP: u64 = 100;
    if !in_one_arena("a_thousand_state_cycles_keep_memory_and_files_flat") {
        return;
    }
    common::init();
    let (dir, sidecar) = walk("cycles", 120);
    let model = learnt_model(&dir, &sidecar);
    // Calibrate writes the model at every stop, and takes and releases its lock each cycle.
    let pipeline = common::launch(&chain(
        &sidecar,
        &model,
        "calibrate",
        10,
        "! changeoverlay ! fakesink",
    ));
    let mut samples = Vec::new();
    let mut files = Vec::new();
    for cycle in 1..=CYCLES {
        pipeline.set_state(gst::State::Playing).unwrap();
        wait_eos(&pipeline);
        pipeline.set_state(gst::State::Null).unwrap();
        if cycle >= WARM_UP && cycle.is_multiple_of(100) {
            samples.push((cycle, rss_kib()));
            files.push(open_files());
        }
    }
    println!("cycles: open files at each sample {files:?}");
    let (growth, _) = growth_line("cycles", &samples);
    gstnovelty::core::model::load(&model).expect("the model of the last cycle loads");
    assert!(
        growth <= 1.0,
        "RSS grew {growth:.2} MiB over {CYCLES} cycles"
    );
    assert!(
        files.iter().all(|&f| f == files[0]),
        "open files changed: {files:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
