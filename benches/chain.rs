// SPDX-License-Identifier: MPL-2.0
// What the chain costs on top of decoding, which a recorder pays anyway: the process's CPU time
// for an H.264 clip decoded alone (`avdec_h264 max-threads=1 ! fakesink`) and decoded through
// `colorhist ! gngmemory mode=detect ! changeoverlay`, each element at its defaults, at 720p,
// 1080p and 4K, in one run. The clip is built here: a real photograph (opencv-doc's
// building.jpg) scaled to half again the frame's width, panned across it 6 px a frame with
// sensor noise (σ about 2 levels), coded by x264enc at a camera's bitrate, so that decoding
// costs what real footage costs; the model is learnt and calibrated on the same clip. The sink
// keeps no last sample, as README advises after a decoder that keeps its reference frames:
// `colorhist` adds its meta to a light copy of the buffer the decoder still shares, and a sink
// holding that copy keeps its memory from the decoder's pool, which then allocates new frames.
//
// Criterion reports CPU time (not wall time) per clip, start-up included. The summary printed
// at the end gives, per resolution, a frame's CPU time two ways:
// - split within one run: demuxing, decoding and the chain run in one streaming thread, whose
//   CPU time is read when the decoder pushes a frame and when the frame reaches the sink, so
//   that the chain and the decode are timed on the same frames at the same moment, and the
//   host's load, which moves a whole run's CPU time by more than the chain costs, falls on both
//   alike (and the process's CPU time read with it tells what other threads spent
//   meanwhile);
// - whole process: the difference between the whole clip and its first fifth (`fakesink
//   num-buffers`), so that start-up and the model's load cancel out, from the best of seven
//   interleaved runs of each, decode alone against decode + chain. This one also holds what
//   the chain costs the decoder (the caches it takes), but on a shared host it is within noise
//   of the chain's whole cost.
//
// A last table splits README's other paths at 1080p the same way: `changeoverlay
// always=true`, `mode=heatmap always=true`, and the chain on RGB after `videoconvert` (timed
// from the converter's output, so that the rest is decode + convert).
//
//     cargo bench --bench chain

use std::path::{Path, PathBuf};
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use gst::prelude::*;

const PHOTO: &str = "/usr/share/doc/opencv-doc/examples/data/building.jpg";
const FPS: u32 = 25;
/// Interleaved runs of each pipeline for the whole-process figures.
const ROUNDS: usize = 7;

/// A resolution, its clip's frames and bitrate (kbit/s, as cameras stream it).
struct Size {
    name: &'static str,
    width: usize,
    height: usize,
    frames: usize,
    kbps: u32,
}

const SIZES: [Size; 3] = [
    Size {
        name: "720p",
        width: 1280,
        height: 720,
        frames: 75,
        kbps: 3000,
    },
    Size {
        name: "1080p",
        width: 1920,
        height: 1080,
        frames: 50,
        kbps: 6000,
    },
    Size {
        name: "4K",
        width: 3840,
        height: 2160,
        frames: 25,
        kbps: 16000,
    },
];

/// CPU time so far by `clock` (`CLOCK_PROCESS_CPUTIME_ID`: every thread's, the pipeline's
/// streaming threads; `CLOCK_THREAD_CPUTIME_ID`: the calling thread's).
fn cpu_clock(clock: libc::clockid_t) -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec for the call to fill.
    let rc = unsafe { libc::clock_gettime(clock, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime({clock})");
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

/// The pipeline `description`.
fn parse(description: &str) -> gst::Pipeline {
    gst::parse::launch(description)
        .unwrap_or_else(|e| panic!("{description}: {e}"))
        .downcast::<gst::Pipeline>()
        .unwrap()
}

/// Plays `pipeline` (made from `description`) to EOS; panics with the bus's error otherwise.
fn play(pipeline: &gst::Pipeline, description: &str) {
    pipeline.set_state(gst::State::Playing).unwrap();
    let msg = pipeline
        .bus()
        .unwrap()
        .timed_pop_filtered(
            gst::ClockTime::from_seconds(600),
            &[gst::MessageType::Eos, gst::MessageType::Error],
        )
        .expect("the pipeline ends");
    if let gst::MessageView::Error(e) = msg.view() {
        panic!("{description}: {} ({:?})", e.error(), e.debug());
    }
    pipeline.set_state(gst::State::Null).unwrap();
}

/// Runs `description` to EOS.
fn run(description: &str) {
    play(&parse(description), description);
}

/// The photograph as RGB, scaled (bilinear) to `w`×`h`.
fn photo(w: usize, h: usize) -> Vec<u8> {
    let img = image::open(PHOTO)
        .unwrap_or_else(|e| panic!("{PHOTO}: {e} (Debian: apt-get install opencv-doc)"))
        .to_rgb8();
    let (sw, sh) = (img.width() as usize, img.height() as usize);
    let src = img.as_raw();
    let mut out = vec![0u8; w * h * 3];
    for y in 0..h {
        let fy = (y as f64 + 0.5) * sh as f64 / h as f64 - 0.5;
        let (y0, ty) = (fy.floor().max(0.0) as usize, fy - fy.floor());
        let y1 = (y0 + 1).min(sh - 1);
        for x in 0..w {
            let fx = (x as f64 + 0.5) * sw as f64 / w as f64 - 0.5;
            let (x0, tx) = (fx.floor().max(0.0) as usize, fx - fx.floor());
            let x1 = (x0 + 1).min(sw - 1);
            for c in 0..3 {
                let p = |xx: usize, yy: usize| f64::from(src[(yy * sw + xx) * 3 + c]);
                let top = p(x0, y0) * (1.0 - tx) + p(x1, y0) * tx;
                let bottom = p(x0, y1) * (1.0 - tx) + p(x1, y1) * tx;
                out[(y * w + x) * 3 + c] = (top * (1.0 - ty) + bottom * ty).round() as u8;
            }
        }
    }
    out
}

/// The clip of `size`, made once into the temporary directory.
fn clip(size: &Size) -> PathBuf {
    let path = std::env::temp_dir().join(format!(
        "novelty-bench-chain-{}x{}-{}.mp4",
        size.width, size.height, size.frames
    ));
    if path.exists() {
        return path;
    }
    let (w, h) = (size.width, size.height);
    let wide = w * 3 / 2;
    let scene = photo(wide, h);
    let partial = path.with_extension("partial.mp4");
    let pipeline = gst::parse::launch(&format!(
        "appsrc name=src format=time caps=video/x-raw,format=RGB,width={w},height={h},framerate={FPS}/1 \
         ! videoconvert ! video/x-raw,format=I420 ! x264enc bitrate={} speed-preset=faster \
         key-int-max={} ! mp4mux ! filesink location=\"{}\"",
        size.kbps,
        2 * FPS,
        partial.display()
    ))
    .unwrap()
    .downcast::<gst::Pipeline>()
    .unwrap();
    let src = pipeline
        .by_name("src")
        .unwrap()
        .downcast::<gst_app::AppSrc>()
        .unwrap();
    pipeline.set_state(gst::State::Playing).unwrap();
    // A small generator for the sensor noise: the sum of two uniform draws in −2..2.
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut noise = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        ((state >> 40) % 5) as i16 + ((state >> 20) % 5) as i16 - 4
    };
    for i in 0..size.frames {
        let x0 = (i * 6) % (wide - w);
        let mut frame = vec![0u8; w * h * 3];
        for y in 0..h {
            let src_row = &scene[(y * wide + x0) * 3..(y * wide + x0 + w) * 3];
            for (d, &s) in frame[y * w * 3..(y + 1) * w * 3].iter_mut().zip(src_row) {
                *d = (i16::from(s) + noise()).clamp(0, 255) as u8;
            }
        }
        let mut buffer = gst::Buffer::from_mut_slice(frame);
        let b = buffer.get_mut().unwrap();
        b.set_pts(gst::ClockTime::SECOND * i as u64 / u64::from(FPS));
        b.set_duration(gst::ClockTime::SECOND / u64::from(FPS));
        src.push_buffer(buffer).unwrap();
    }
    src.end_of_stream().unwrap();
    let msg = pipeline
        .bus()
        .unwrap()
        .timed_pop_filtered(
            gst::ClockTime::from_seconds(600),
            &[gst::MessageType::Eos, gst::MessageType::Error],
        )
        .unwrap();
    if let gst::MessageView::Error(e) = msg.view() {
        panic!("encoding the clip: {} ({:?})", e.error(), e.debug());
    }
    pipeline.set_state(gst::State::Null).unwrap();
    std::fs::rename(&partial, &path).unwrap();
    path
}

fn decode(clip: &Path) -> String {
    format!(
        "filesrc location=\"{}\" ! qtdemux ! avdec_h264 max-threads=1 name=dec",
        clip.display()
    )
}

/// The model of `clip`: learnt on it, then calibrated on it.
fn model(clip: &Path) -> PathBuf {
    let model = clip.with_extension("gng");
    let _ = std::fs::remove_file(&model);
    for mode in ["learn", "calibrate"] {
        run(&format!(
            "{} ! colorhist ! gngmemory mode={mode} model-location=\"{}\" ! fakesink",
            decode(clip),
            model.display()
        ));
    }
    model
}

/// A frame's CPU time, split within one run.
#[derive(Clone, Copy, Default)]
struct Split {
    /// From one frame reaching the sink to the next: demuxing, decoding and the chain.
    whole: Duration,
    /// From the decoder pushing a frame to the frame reaching the sink: the chain alone.
    chain: Duration,
    /// The process's CPU time (every thread's) from one frame reaching the sink to the next.
    process: Duration,
    frames: u32,
}

impl Split {
    fn decode_ms(&self) -> f64 {
        (self.whole - self.chain).as_secs_f64() * 1e3 / f64::from(self.frames)
    }

    fn chain_ms(&self) -> f64 {
        self.chain.as_secs_f64() * 1e3 / f64::from(self.frames)
    }

    /// What the process's other threads spent a frame meanwhile.
    fn others_ms(&self) -> f64 {
        self.process.saturating_sub(self.whole).as_secs_f64() * 1e3 / f64::from(self.frames)
    }
}

/// Runs `description` (whose sink is named `sink`, with no queue from the decoder on, so that
/// demuxing, decoding and the chain run in one streaming thread) and times that thread's CPU at
/// two points of every frame: when element `from` (the decoder, or the converter after it)
/// pushes it and when it reaches the sink. The chain's time is the sum of the spans between
/// the two; the whole, the sum of the spans between frames reaching the sink. The first `skip`
/// frames (the decoder's and the memory's start) are left out.
fn split(description: &str, from: &str, skip: u32) -> Split {
    use std::sync::{Arc, Mutex};
    let pipeline = parse(description);
    // (the thread's time at the last push, the thread's and the process's at the last
    // arrival, frames arrived, the split)
    let state = Arc::new(Mutex::new((None, None, 0u32, Split::default())));
    let pad = |element: &str, pad: &str| {
        pipeline
            .by_name(element)
            .unwrap_or_else(|| panic!("{description}: no element {element}"))
            .static_pad(pad)
            .unwrap()
    };
    let pushed = state.clone();
    pad(from, "src").add_probe(gst::PadProbeType::BUFFER, move |_, _| {
        pushed.lock().unwrap().0 = Some(cpu_clock(libc::CLOCK_THREAD_CPUTIME_ID));
        gst::PadProbeReturn::Ok
    });
    let arrived = state.clone();
    pad("sink", "sink").add_probe(gst::PadProbeType::BUFFER, move |_, _| {
        let now = cpu_clock(libc::CLOCK_THREAD_CPUTIME_ID);
        let process = cpu_clock(libc::CLOCK_PROCESS_CPUTIME_ID);
        let mut guard = arrived.lock().unwrap();
        let (pushed, last, count, split) = &mut *guard;
        *count += 1;
        if *count > skip + 1 {
            let pushed = pushed.expect("the decoder pushed the frame");
            let (last, last_process) = last.expect("an earlier frame arrived");
            split.chain += now - pushed;
            split.whole += now - last;
            split.process += process - last_process;
            split.frames += 1;
        }
        *last = Some((now, process));
        gst::PadProbeReturn::Ok
    });
    play(&pipeline, description);
    let split = state.lock().unwrap().3;
    assert!(split.frames > 0, "{description}: no frame timed");
    split
}

/// `split` of each (description, element the chain starts after), five interleaved rounds of
/// them summed, so that the host's load falls on every pipeline alike.
fn interleaved_splits(runs: &[(&str, &str)], skip: u32) -> Vec<Split> {
    let mut totals = vec![Split::default(); runs.len()];
    for _ in 0..5 {
        for (total, &(description, from)) in totals.iter_mut().zip(runs) {
            let s = split(description, from, skip);
            total.whole += s.whole;
            total.chain += s.chain;
            total.process += s.process;
            total.frames += s.frames;
        }
    }
    totals
}

/// CPU time of `iters` runs of `description`.
fn timed(description: &str, iters: u64) -> Duration {
    let start = cpu_clock(libc::CLOCK_PROCESS_CPUTIME_ID);
    for _ in 0..iters {
        run(description);
    }
    cpu_clock(libc::CLOCK_PROCESS_CPUTIME_ID) - start
}

fn bench(c: &mut Criterion) {
    gst::init().unwrap();
    gstnovelty::plugin_register_static().unwrap();
    for element in ["x264enc", "avdec_h264", "mp4mux", "qtdemux"] {
        if gst::ElementFactory::find(element).is_none() {
            eprintln!(
                "chain: skipped, no {element} (Debian: gstreamer1.0-plugins-ugly, \
                 gstreamer1.0-libav, gstreamer1.0-plugins-good; scripts/setup installs them)"
            );
            return;
        }
    }
    let mut summary = Vec::new();
    let mut paths_summary = Vec::new();
    let mut group = c.benchmark_group("chain");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(8));
    for size in &SIZES {
        let clip = clip(size);
        let model = model(&clip);
        let alone = format!(
            "{} ! fakesink enable-last-sample=false name=sink",
            decode(&clip)
        );
        let chain = format!(
            "{} ! colorhist ! gngmemory mode=detect model-location=\"{}\" ! changeoverlay \
             ! fakesink enable-last-sample=false name=sink",
            decode(&clip),
            model.display()
        );
        for (name, description) in [("decode", &alone), ("decode+chain", &chain)] {
            group.bench_function(BenchmarkId::new(name, size.name), |b| {
                b.iter_custom(|iters| timed(description, iters))
            });
        }
        // A frame's CPU time: the difference between the whole clip and its first fifth, so
        // that start-up (the pipeline, the model's load) cancels out; the best of seven of
        // each, interleaved, so that the host's load falls on all four alike.
        let short = size.frames / 5;
        let cut = |description: &str| format!("{description} num-buffers={short}");
        let runs = [alone.clone(), cut(&alone), chain.clone(), cut(&chain)];
        let mut times: [Vec<Duration>; 4] = Default::default();
        for _ in 0..ROUNDS {
            for (t, description) in times.iter_mut().zip(&runs) {
                t.push(timed(description, 1));
            }
        }
        for t in &mut times {
            t.sort();
        }
        let per_frame = |long: Duration, short_run: Duration| {
            long.saturating_sub(short_run).as_secs_f64() * 1e3 / (size.frames - short) as f64
        };
        // The best of the rounds, and the median (a check on the best's falling one way).
        let at = |k: usize| {
            (
                per_frame(times[0][k], times[1][k]),
                per_frame(times[2][k], times[3][k]),
            )
        };
        let ((decode_ms, chain_ms), (decode_median, chain_median)) = (at(0), at(ROUNDS / 2));
        // Within one run: the streaming thread's CPU time split at the decoder's output, five
        // interleaved runs of each pipeline summed.
        let splits = interleaved_splits(&[(&alone, "dec"), (&chain, "dec")], short as u32);
        let [alone_split, chain_split] = [splits[0], splits[1]];
        // README's other paths, at 1080p: the chain marking every frame, and on RGB after
        // `videoconvert` (timed from the converter's output, so that the rest is decode +
        // convert). Five interleaved runs of each summed, as above.
        if size.name == "1080p" {
            let elements = format!(
                "colorhist ! gngmemory mode=detect model-location=\"{}\"",
                model.display()
            );
            let sink = "fakesink enable-last-sample=false name=sink";
            let i420 = decode(&clip);
            let rgb = format!(
                "{} ! videoconvert name=conv ! video/x-raw,format=RGB",
                decode(&clip)
            );
            let through = |upstream: &str, overlay: &str| {
                format!("{upstream} ! {elements} ! changeoverlay{overlay} ! {sink}")
            };
            let paths = [
                ("I420, the defaults", through(&i420, ""), "dec"),
                (
                    "I420, `changeoverlay always=true`",
                    through(&i420, " always=true"),
                    "dec",
                ),
                (
                    "I420, `changeoverlay mode=heatmap always=true`",
                    through(&i420, " mode=heatmap always=true"),
                    "dec",
                ),
                (
                    "RGB after `videoconvert`, the defaults",
                    through(&rgb, ""),
                    "conv",
                ),
                (
                    "RGB after `videoconvert`, `changeoverlay always=true`",
                    through(&rgb, " always=true"),
                    "conv",
                ),
            ];
            let runs: Vec<(&str, &str)> = paths
                .iter()
                .map(|(_, description, from)| (description.as_str(), *from))
                .collect();
            let totals = interleaved_splits(&runs, short as u32);
            for ((what, ..), total) in paths.iter().zip(totals) {
                paths_summary.push(format!(
                    "| {what} | {:.2} ms | {:.3} ms | {:.1} % |",
                    total.decode_ms(),
                    total.chain_ms(),
                    100.0 * total.chain_ms() / total.decode_ms()
                ));
            }
        }
        let bytes = std::fs::metadata(&clip).map_or(0, |m| m.len());
        summary.push(format!(
            "| {} | {:.2} Mbit/s | {:.2} ms | {:.2} ms | {:.3} ms | {:.1} % | {:.3} / {:.3} ms | {:.2} / {:.2} ms: {:.1} % | {:.2} / {:.2} ms: {:.1} % |",
            size.name,
            bytes as f64 * 8.0 / (size.frames as f64 / f64::from(FPS)) / 1e6,
            alone_split.decode_ms(),
            chain_split.decode_ms(),
            chain_split.chain_ms(),
            100.0 * chain_split.chain_ms() / chain_split.decode_ms(),
            alone_split.others_ms(),
            chain_split.others_ms(),
            decode_ms,
            chain_ms,
            100.0 * (chain_ms / decode_ms - 1.0),
            decode_median,
            chain_median,
            100.0 * (chain_median / decode_median - 1.0)
        ));
    }
    group.finish();
    println!(
        "\nCPU time a frame (one decoder thread). Split within each run: the streaming thread's \
         time from the decoder's output to the sink (the chain) and the rest (demuxing and \
         decoding), the first fifth of the frames left out, five runs of each summed, and what \
         the process's other threads spent meanwhile. Whole process: the clip less its first \
         fifth, the best and the median of seven runs each, decode alone and decode + chain:"
    );
    println!(
        "| resolution | clip | decode alone | decode, with the chain | the chain | chain / \
         decode, same run | other threads meanwhile: alone / with the chain | whole process, \
         best: decode / + chain | whole process, median |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for line in summary {
        println!("{line}");
    }
    println!(
        "\n1080p, the other paths, split within each run as above (the rest is decode, or \
         decode + convert for RGB):"
    );
    println!("| path | decode (+ convert) | the chain | chain / rest |");
    println!("|---|---|---|---|");
    for line in paths_summary {
        println!("{line}");
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
