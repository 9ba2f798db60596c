// SPDX-License-Identifier: MPL-2.0
// Offline transcoding with overlays: decode a file, score every frame against a learnt model,
// paint where the change is, and encode the result, with a progress bar.
//
//     cargo run --release --example transcode -- --input walk.mp4 --model lab.gng \
//         [--pose walk.tum] [--output walk-changes.mp4] [--mode overlay|heatmap|mask] \
//         [--threshold T]
//
// The output is H.264 in MP4 when x264enc is installed, else Motion JPEG in AVI.

use std::io::{IsTerminal, Write};

use clap::Parser;
use gst::prelude::*;

mod common;
use common::{describe, first_error};

/// Decodes a file, scores every frame against a learnt model, paints where the change is, and
/// encodes the result (H.264 MP4 with x264enc, else Motion JPEG AVI), with a progress bar.
#[derive(Parser, Debug)]
#[command(name = "transcode")]
struct Args {
    /// The video to score
    #[arg(long)]
    input: String,
    /// The model, learnt (and calibrated) with gngmemory
    #[arg(long)]
    model: String,
    /// The camera's trajectory beside the video (TUM or CSV)
    #[arg(long)]
    pose: Option<String>,
    /// The file to write (changes.mp4, or changes.avi without x264enc)
    #[arg(long)]
    output: Option<String>,
    /// What to paint: changeoverlay's mode
    #[arg(long, default_value = "overlay", value_parser = ["overlay", "heatmap", "mask"])]
    mode: String,
    /// A fixed threshold instead of the calibrated one
    #[arg(long)]
    threshold: Option<f64>,
}

fn main() {
    let args = Args::parse();
    if let Err(e) = transcode(&args) {
        eprintln!("transcode: {e}");
        std::process::exit(1);
    }
}

fn transcode(args: &Args) -> Result<(), String> {
    gst::init().map_err(|e| e.to_string())?;
    gstnovelty::plugin_register_static().map_err(|e| e.to_string())?;
    let h264 = gst::ElementFactory::find("x264enc").is_some()
        && gst::ElementFactory::find("mp4mux").is_some();
    let (encode, default_out) = if h264 {
        ("x264enc ! mp4mux", "changes.mp4")
    } else {
        ("jpegenc ! avimux", "changes.avi")
    };
    let output = args.output.clone().unwrap_or_else(|| default_out.into());
    let pose = args
        .pose
        .as_ref()
        .map(|p| format!("posesidecar location=\"{p}\" ! "))
        .unwrap_or_default();
    let threshold = args
        .threshold
        .map(|t| format!(" threshold={t}"))
        .unwrap_or_default();
    let description = format!(
        "filesrc location=\"{}\" ! decodebin ! videoconvert ! {pose}colorhist \
         ! gngmemory mode=detect model-location=\"{}\"{threshold} message=changes \
         ! changeoverlay mode={} draw-boxes=true ! videoconvert ! {encode} \
         ! filesink location=\"{output}\"",
        args.input, args.model, args.mode
    );
    let pipeline = gst::parse::launch(&description)
        .map_err(|e| format!("{e}"))?
        .downcast::<gst::Pipeline>()
        .map_err(|_| "not a pipeline".to_string())?;
    if pipeline.set_state(gst::State::Playing).is_err() {
        let why = first_error(&pipeline).unwrap_or_else(|| "the pipeline did not start".into());
        pipeline.set_state(gst::State::Null).unwrap();
        return Err(why);
    }

    let bus = pipeline.bus().unwrap();
    let (mut changed, mut regions) = (0u64, 0u64);
    let tty = std::io::stdout().is_terminal();
    let mut last_percent = -1i64;
    let result = loop {
        let Some(msg) = bus.timed_pop(gst::ClockTime::from_mseconds(200)) else {
            // Progress from the pipeline's position and the file's duration.
            let pos = pipeline.query_position::<gst::ClockTime>();
            let dur = pipeline.query_duration::<gst::ClockTime>();
            if let (Some(pos), Some(dur)) = (pos, dur) {
                let percent = (pos.nseconds() * 100 / dur.nseconds().max(1)) as i64;
                if tty {
                    let bar = "#".repeat((percent / 4) as usize);
                    print!("\r  [{bar:<25}] {percent:>3} %  {changed} changed frames");
                    let _ = std::io::stdout().flush();
                } else if percent / 25 != last_percent / 25 {
                    println!("  {percent} %, {changed} changed frames");
                }
                last_percent = percent;
            }
            continue;
        };
        match msg.view() {
            gst::MessageView::Eos(_) => break Ok(()),
            gst::MessageView::Error(e) => {
                break Err(describe(e));
            }
            gst::MessageView::Element(_) => match msg.structure().map(|s| s.name().as_str()) {
                Some("novelty") => changed += 1,
                Some("novelty-regions") => regions += 1,
                _ => {}
            },
            _ => {}
        }
    };
    if tty {
        println!();
    }
    pipeline.set_state(gst::State::Null).unwrap();
    result?;
    println!("{changed} frames judged changed, {regions} with regions painted; wrote {output}");
    Ok(())
}
