// SPDX-License-Identifier: MPL-2.0
// A security-camera recorder with the plugin embedded: a camera (V4L2), a file or a test
// source, scored against a learnt memory of the place; the video, with the changes painted, is
// recorded in segments (H.264 MP4 with x264enc, else MJPEG Matroska), and every incident is an
// event (changeevents): a JSON line per new / update / end in `alerts.jsonl`, a JPEG of its
// peak beside the segments, and, with --mqtt, the same on a broker. Ctrl-C stops cleanly: the
// last segment is finalised, the open event ended and, in adapt mode, the model saved.
//
//     cargo run --release --example recorder -- --model lab.gng \
//         [--device /dev/video0 | --file walk.mp4 | --test] [--pose walk.tum] \
//         [--out recordings] [--segment-seconds 60] [--adapt] [--threshold T] \
//         [--mqtt mqtt://127.0.0.1:1883] [--camera NAME]

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::Parser;
use gst::prelude::*;

mod common;
use common::{describe, describe_warning, first_error};

/// A security-camera recorder on the novelty plugin: segments with the changes painted, an
/// event per incident (JSON lines, snapshots, MQTT).
#[derive(Parser, Debug)]
#[command(name = "recorder")]
struct Args {
    /// The model, learnt and calibrated with gngmemory
    #[arg(long)]
    model: String,
    /// A V4L2 camera (the default source)
    #[arg(long, default_value = "/dev/video0", conflicts_with_all = ["file", "test", "test_frames"])]
    device: String,
    /// A video file instead of a camera
    #[arg(long, conflicts_with = "test")]
    file: Option<String>,
    /// videotestsrc instead of a camera (live, until Ctrl-C)
    #[arg(long)]
    test: bool,
    /// videotestsrc for this many frames, then stop (implies --test)
    #[arg(long, conflicts_with = "file")]
    test_frames: Option<u32>,
    /// The camera's trajectory beside the video (TUM or CSV), for posesidecar
    #[arg(long)]
    pose: Option<String>,
    /// Where segments, alerts.jsonl and snapshots go
    #[arg(long, default_value = "recordings")]
    out: PathBuf,
    /// Length of a segment
    #[arg(long, default_value_t = 60)]
    segment_seconds: u64,
    /// Learn slowly from the frames judged unchanged, and save the model at the end
    #[arg(long)]
    adapt: bool,
    /// A fixed threshold instead of the calibrated one
    #[arg(long)]
    threshold: Option<f64>,
    /// Publish the events on this MQTT broker (mqtt://HOST[:PORT])
    #[arg(long)]
    mqtt: Option<String>,
    /// The camera's name, in the events' ids and the MQTT topics
    #[arg(long, default_value = "camera")]
    camera: String,
}

fn main() {
    let args = Args::parse();
    if let Err(e) = record(&args) {
        eprintln!("recorder: {e}");
        std::process::exit(1);
    }
}

fn record(args: &Args) -> Result<(), String> {
    gst::init().map_err(|e| e.to_string())?;
    gstnovelty::plugin_register_static().map_err(|e| e.to_string())?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let source = if args.test || args.test_frames.is_some() {
        format!(
            "videotestsrc is-live=true pattern=ball {} ! video/x-raw,width=320,height=240,framerate=10/1",
            args.test_frames
                .map(|n| format!("num-buffers={n}"))
                .unwrap_or_default()
        )
    } else if let Some(f) = &args.file {
        format!("filesrc location=\"{f}\" ! decodebin")
    } else {
        format!("v4l2src device=\"{}\" ! decodebin", args.device)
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
    let mqtt = args
        .mqtt
        .as_ref()
        .map(|m| format!(" mqtt-broker=\"{m}\""))
        .unwrap_or_default();
    // H.264 in MP4 where x264enc is installed (gstreamer1.0-plugins-ugly), else Motion JPEG in
    // Matroska, which every system with gstreamer1.0-plugins-good can write.
    let (encoder, muxer, extension) = if gst::ElementFactory::find("x264enc").is_some() {
        ("x264enc tune=zerolatency key-int-max=30", "mp4mux", "mp4")
    } else {
        ("jpegenc", "matroskamux", "mkv")
    };
    let segments = args.out.join(format!("segment-%05d.{extension}"));
    let alerts = args.out.join("alerts.jsonl");
    let description = format!(
        "{source} ! videoconvert ! {pose}colorhist ! gngmemory mode={mode} \
         model-location=\"{}\"{threshold} ! changeoverlay draw-boxes=true \
         ! changeevents camera=\"{}\" location=\"{}\" snapshot-dir=\"{}\"{mqtt} \
         ! tee name=t \
         t. ! queue ! videoconvert ! {encoder} ! splitmuxsink location=\"{}\" \
              muxer-factory={muxer} max-size-time={} \
         t. ! queue ! fakesink sync=false",
        args.model,
        args.camera,
        alerts.display(),
        args.out.display(),
        segments.display(),
        args.segment_seconds * 1_000_000_000
    );
    let pipeline = gst::parse::launch(&description)
        .map_err(|e| e.to_string())?
        .downcast::<gst::Pipeline>()
        .map_err(|_| "not a pipeline".to_string())?;

    // Ctrl-C: ask for EOS, so that the segment is finalised, the event ended and the model
    // saved.
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .map_err(|e| format!("cannot handle Ctrl-C: {e}"))?;

    if pipeline.set_state(gst::State::Playing).is_err() {
        let why = first_error(&pipeline).unwrap_or_else(|| "the pipeline did not start".into());
        pipeline.set_state(gst::State::Null).unwrap();
        return Err(why);
    }
    println!(
        "recording to {} ({mode}; events in {}, snapshots beside the segments{}); Ctrl-C to stop",
        args.out.display(),
        alerts.display(),
        args.mqtt
            .as_ref()
            .map(|m| format!(", on {m}"))
            .unwrap_or_default()
    );
    let bus = pipeline.bus().unwrap();
    let mut events = 0u64;
    let mut eos_sent = false;
    let result = loop {
        if stop.load(Ordering::SeqCst) && !eos_sent {
            println!("stopping: finishing the segment, the event and the model");
            pipeline.send_event(gst::event::Eos::new());
            eos_sent = true;
        }
        let Some(msg) = bus.timed_pop(gst::ClockTime::from_mseconds(100)) else {
            continue;
        };
        match msg.view() {
            gst::MessageView::Eos(_) => break Ok(()),
            gst::MessageView::Error(e) => break Err(describe(e)),
            gst::MessageView::Warning(w) => eprintln!("recorder: warning: {}", describe_warning(w)),
            gst::MessageView::Element(_) => {
                let Some(s) = msg.structure().filter(|s| s.name() == "novelty-event") else {
                    continue;
                };
                let kind = s.get::<&str>("type").unwrap_or("?");
                let id = s.get::<&str>("id").unwrap_or("?");
                let at = |f: &str| s.get::<u64>(f).unwrap_or(u64::MAX) as f64 / 1e9;
                match kind {
                    "new" => {
                        events += 1;
                        println!("event {id} began at {:.1} s", at("start-stream-time"));
                    }
                    "end" => println!(
                        "event {id} ended at {:.1} s (peak {:.3} at {:.1} s)",
                        at("end-stream-time"),
                        s.get::<f64>("peak-score").unwrap_or(f64::NAN),
                        at("peak-stream-time")
                    ),
                    _ => {}
                }
            }
            _ => {}
        }
    };
    pipeline.set_state(gst::State::Null).unwrap();
    result?;
    println!("{events} events written to {}", alerts.display());
    Ok(())
}
