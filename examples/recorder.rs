// SPDX-License-Identifier: MPL-2.0
// A security-camera recorder with the plugin embedded: a camera (V4L2), a file or a test
// source, scored against a learnt memory of the place; the video, with the changes painted,
// is recorded in segments (H.264 MP4 with x264enc, else MJPEG Matroska), and every alert (a
// frame in alarm: gngmemory's min-frames of the last window judged changed) is written as a
// JSON line with its time, score, regions and pose. Ctrl-C stops cleanly: the last segment is finalised and, in adapt mode,
// the model saved.
//
//     cargo run --release --example recorder -- --model lab.gng \
//         [--device /dev/video0 | --file walk.mp4 | --test] [--pose walk.tum] \
//         [--out recordings] [--segment-seconds 60] [--adapt] [--threshold T]

use std::collections::VecDeque;
use std::fs::File;
use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use gst::prelude::*;

mod common;
use common::{describe, first_error};

enum Source {
    Device(String),
    File(String),
    Test,
}

struct Args {
    source: Source,
    model: String,
    pose: Option<String>,
    out: PathBuf,
    segment_seconds: u64,
    adapt: bool,
    threshold: Option<f64>,
    test_frames: Option<u32>,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        source: Source::Device("/dev/video0".into()),
        model: String::new(),
        pose: None,
        out: PathBuf::from("recordings"),
        segment_seconds: 60,
        adapt: false,
        threshold: None,
        test_frames: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = || it.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--device" => args.source = Source::Device(value()?),
            "--file" => args.source = Source::File(value()?),
            "--test" => args.source = Source::Test,
            "--test-frames" => {
                args.source = Source::Test;
                args.test_frames = Some(value()?.parse().map_err(|_| "--test-frames: a number")?);
            }
            "--model" => args.model = value()?,
            "--pose" => args.pose = Some(value()?),
            "--out" => args.out = PathBuf::from(value()?),
            "--segment-seconds" => {
                args.segment_seconds = value()?
                    .parse()
                    .map_err(|_| "--segment-seconds takes a whole number")?
            }
            "--adapt" => args.adapt = true,
            "--threshold" => {
                args.threshold = Some(value()?.parse().map_err(|_| "--threshold takes a number")?)
            }
            "--help" | "-h" => {
                println!(
                    "usage: recorder --model FILE [--device DEV | --file FILE | --test | \
                     --test-frames N] [--pose FILE] [--out DIR] [--segment-seconds S] [--adapt] \
                     [--threshold T]"
                );
                std::process::exit(0);
            }
            other => return Err(format!("unknown argument {other} (try --help)")),
        }
    }
    if args.model.is_empty() {
        return Err("--model FILE is required (learn and calibrate one with gngmemory)".into());
    }
    Ok(args)
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("recorder: {e}");
            std::process::exit(2);
        }
    };
    if let Err(e) = record(&args) {
        eprintln!("recorder: {e}");
        std::process::exit(1);
    }
}

/// A novelty alert waiting for the regions changeoverlay may report for the same frame.
struct Alert {
    timestamp: u64,
    json: String,
}

fn alert_json(s: &gst::StructureRef) -> (u64, String) {
    let ts = s.get::<u64>("timestamp").unwrap_or(u64::MAX);
    let mut json = format!(
        "{{\"time_s\":{:.3},\"running_time_ns\":{},\"score\":{:.5},\"threshold\":{:.5},\"unit\":{}",
        ts as f64 / 1e9,
        s.get::<u64>("running-time").unwrap_or(u64::MAX),
        s.get::<f64>("score").unwrap_or(f64::NAN),
        s.get::<f64>("threshold").unwrap_or(f64::NAN),
        s.get::<u32>("unit").unwrap_or(0)
    );
    if s.get::<bool>("has-pose").unwrap_or(false) {
        json.push_str(&format!(
            ",\"pose\":{{\"x\":{:.3},\"y\":{:.3},\"z\":{:.3}}}",
            s.get::<f64>("x").unwrap_or(f64::NAN),
            s.get::<f64>("y").unwrap_or(f64::NAN),
            s.get::<f64>("z").unwrap_or(f64::NAN)
        ));
    }
    (ts, json)
}

fn regions_json(s: &gst::StructureRef) -> String {
    let regions: Vec<String> = s
        .get::<gst::List>("regions")
        .map(|list| {
            list.iter()
                .filter_map(|v| v.get::<gst::Structure>().ok())
                .map(|r| {
                    let f = |k: &str| r.get::<u32>(k).unwrap_or(0);
                    format!(
                        "{{\"x\":{},\"y\":{},\"width\":{},\"height\":{},\"area\":{}}}",
                        f("x"),
                        f("y"),
                        f("width"),
                        f("height"),
                        f("area")
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    format!(",\"regions\":[{}]", regions.join(","))
}

fn record(args: &Args) -> Result<(), String> {
    gst::init().map_err(|e| e.to_string())?;
    gstnovelty::plugin_register_static().map_err(|e| e.to_string())?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let source = match &args.source {
        Source::Device(d) => format!("v4l2src device=\"{d}\" ! decodebin"),
        Source::File(f) => format!("filesrc location=\"{f}\" ! decodebin"),
        Source::Test => format!(
            "videotestsrc is-live=true pattern=ball {} ! video/x-raw,width=320,height=240,framerate=10/1",
            args.test_frames
                .map(|n| format!("num-buffers={n}"))
                .unwrap_or_default()
        ),
    };
    let pose = args
        .pose
        .as_ref()
        .map(|p| format!("posesidecar location=\"{p}\" ! "))
        .unwrap_or_default();
    let mode = if args.adapt { "adapt" } else { "detect" };
    let threshold = args
        .threshold
        .map(|t| format!(" threshold={t}"))
        .unwrap_or_default();
    // H.264 in MP4 where x264enc is installed (gstreamer1.0-plugins-ugly), else Motion JPEG in
    // Matroska, which every system with gstreamer1.0-plugins-good can write.
    let (encoder, muxer, extension) = if gst::ElementFactory::find("x264enc").is_some() {
        ("x264enc tune=zerolatency key-int-max=30", "mp4mux", "mp4")
    } else {
        ("jpegenc", "matroskamux", "mkv")
    };
    let segments = args.out.join(format!("segment-%05d.{extension}"));
    let description = format!(
        "{source} ! videoconvert ! {pose}colorhist ! gngmemory mode={mode} \
         model-location=\"{}\"{threshold} message=alarms ! changeoverlay draw-boxes=true \
         ! tee name=t \
         t. ! queue ! videoconvert ! {encoder} ! splitmuxsink location=\"{}\" \
              muxer-factory={muxer} max-size-time={} \
         t. ! queue ! fakesink sync=false",
        args.model,
        segments.display(),
        args.segment_seconds * 1_000_000_000
    );
    let pipeline = gst::parse::launch(&description)
        .map_err(|e| e.to_string())?
        .downcast::<gst::Pipeline>()
        .map_err(|_| "not a pipeline".to_string())?;

    // Ctrl-C: ask for EOS, so that the segment is finalised and the model saved.
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .map_err(|e| format!("cannot handle Ctrl-C: {e}"))?;

    let alerts_path = args.out.join("alerts.jsonl");
    let mut alerts = File::create(&alerts_path)
        .map_err(|e| format!("cannot write {}: {e}", alerts_path.display()))?;
    if pipeline.set_state(gst::State::Playing).is_err() {
        let why = first_error(&pipeline).unwrap_or_else(|| "the pipeline did not start".into());
        pipeline.set_state(gst::State::Null).unwrap();
        return Err(why);
    }
    println!(
        "recording to {} ({mode}, alerts in {}); Ctrl-C to stop",
        args.out.display(),
        alerts_path.display()
    );
    let bus = pipeline.bus().unwrap();
    let mut pending: VecDeque<Alert> = VecDeque::new();
    let mut written = 0u64;
    let mut eos_sent = false;
    let mut write = |a: Alert, regions: &str| -> Result<(), String> {
        writeln!(alerts, "{}{regions}}}", a.json).map_err(|e| e.to_string())
    };
    let result = loop {
        if stop.load(Ordering::SeqCst) && !eos_sent {
            println!("stopping: finishing the segment and the model");
            pipeline.send_event(gst::event::Eos::new());
            eos_sent = true;
        }
        let Some(msg) = bus.timed_pop(gst::ClockTime::from_mseconds(100)) else {
            continue;
        };
        match msg.view() {
            gst::MessageView::Eos(_) => break Ok(()),
            gst::MessageView::Error(e) => {
                break Err(describe(e));
            }
            gst::MessageView::Element(_) => {
                let Some(s) = msg.structure() else { continue };
                match s.name().as_str() {
                    "novelty" => {
                        let (timestamp, json) = alert_json(s);
                        // An earlier frame's alert got no regions: write it as it is.
                        while pending.len() > 8 {
                            write(pending.pop_front().unwrap(), ",\"regions\":[]")?;
                            written += 1;
                        }
                        pending.push_back(Alert { timestamp, json });
                    }
                    "novelty-regions" => {
                        let ts = s.get::<u64>("timestamp").unwrap_or(u64::MAX);
                        if let Some(pos) = pending.iter().position(|a| a.timestamp == ts) {
                            for a in pending.drain(..pos).collect::<Vec<_>>() {
                                write(a, ",\"regions\":[]")?;
                                written += 1;
                            }
                            let a = pending.pop_front().unwrap();
                            write(a, &regions_json(s))?;
                            written += 1;
                        }
                    }
                    _ => {}
                }
            }
            _ => {}
        }
    };
    for a in pending.drain(..) {
        write(a, ",\"regions\":[]")?;
        written += 1;
    }
    pipeline.set_state(gst::State::Null).unwrap();
    result?;
    println!("{written} alerts written to {}", alerts_path.display());
    Ok(())
}
