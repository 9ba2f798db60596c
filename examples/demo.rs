// SPDX-License-Identifier: MPL-2.0
// The whole product on a built-in default: walks through a room papered with photographs,
// with a pose sidecar; learn, calibrate, then detect with a new picture hung on the wall,
// all through real GStreamer pipelines of the plugin's elements. Writes to demo-output/:
// scores.csv, score.png (drawn with plotters: the score over time with the threshold, the
// alarm spans and the frames with the new picture in view, like the paper's Fig. 4), stills of
// changed frames, the events (changeevents: events.jsonl, and events/ with a snapshot of each
// one's peak), and the detection video (H.264 MP4 when x264enc is installed, else numbered PNG
// frames).
//
// On a user's own footage, `--video FILE [--pose FILE] [--model FILE]`: when the model does not
// exist yet, the video is learnt and calibrated into it; when it does, the video is detected
// against it, with the same outputs.
//
//     cargo run --release --example demo [-- --frames N --out DIR --save-walks]
//     cargo run --release --example demo -- --video walk.mp4 [--pose walk.tum] [--model lab.gng]

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use clap::Parser;
use gst::prelude::*;
use gstnovelty::meta::ScoreMeta;

#[allow(dead_code)]
mod common;
#[path = "common/plot.rs"]
mod plot;
use novelty_testkit::site::{self, PhotoSite, Recording};

const W: usize = 160;
const H: usize = 120;
const FPS: u64 = 10;

/// The whole product on a built-in default: walks through a room papered with photographs,
/// learnt, calibrated and detected with a new picture hung up; or, with --video, your own
/// footage (learnt and calibrated into --model when it does not exist yet, else detected).
#[derive(Parser, Debug)]
#[command(name = "demo")]
struct Args {
    /// Frames a pass of the built-in walk (at least 20)
    #[arg(long, default_value_t = 300, value_parser = parse_frames)]
    frames: usize,
    /// Where everything is written
    #[arg(long, default_value = "demo-output")]
    out: PathBuf,
    /// Also write the three walks as video files with their sidecars
    #[arg(long)]
    save_walks: bool,
    /// Your own footage instead of the built-in walk
    #[arg(long)]
    video: Option<PathBuf>,
    /// Its trajectory (TUM or CSV)
    #[arg(long, requires = "video")]
    pose: Option<PathBuf>,
    /// Its model (default OUT/model.gng)
    #[arg(long, requires = "video")]
    model: Option<PathBuf>,
}

fn parse_frames(v: &str) -> Result<usize, String> {
    match v.parse::<usize>() {
        Ok(n) if n >= 20 => Ok(n),
        Ok(_) => Err("must be at least 20".into()),
        Err(_) => Err("takes a whole number".into()),
    }
}

fn parse_args() -> Result<Args, String> {
    let args = Args::parse();
    for (flag, file) in [("--video", &args.video), ("--pose", &args.pose)] {
        if let Some(f) = file
            && !f.is_file()
        {
            return Err(format!("{flag} {}: no such file", f.display()));
        }
    }
    Ok(args)
}

fn launch(description: &str) -> gst::Pipeline {
    gst::parse::launch(description)
        .unwrap_or_else(|e| panic!("{description}: {e}"))
        .downcast::<gst::Pipeline>()
        .expect("a pipeline")
}

/// Pushes `frames` through `description` (which starts with `appsrc name=src` and may end in
/// `appsink name=sink`), showing progress; returns what the sink got and the bus messages.
fn run(
    label: &str,
    description: &str,
    frames: &[Vec<u8>],
) -> Result<(Vec<gst::Buffer>, Vec<gst::Structure>), String> {
    let pipeline = launch(description);
    let src = pipeline
        .by_name("src")
        .and_downcast::<gst_app::AppSrc>()
        .expect("an appsrc called src");
    let sink = pipeline.by_name("sink").and_downcast::<gst_app::AppSink>();
    pipeline
        .set_state(gst::State::Playing)
        .map_err(|_| format!("{label}: the pipeline did not start"))?;
    let mut out = Vec::new();
    for (i, rgb) in frames.iter().enumerate() {
        let mut b = gst::Buffer::from_slice(rgb.clone());
        {
            let b = b.get_mut().unwrap();
            b.set_pts(gst::ClockTime::from_mseconds(i as u64 * 1000 / FPS));
            b.set_duration(gst::ClockTime::from_mseconds(1000 / FPS));
        }
        if src.push_buffer(b).is_err() {
            break;
        }
        if let Some(sink) = &sink
            && let Ok(sample) = sink.pull_sample()
        {
            out.push(sample.buffer_owned().unwrap());
        }
        // Progress: redrawn in place on a terminal, a line a quarter elsewhere.
        let done = i + 1;
        if std::io::stdout().is_terminal() {
            if done % 10 == 0 || done == frames.len() {
                print!("\r  {label}: {done:>4}/{} frames", frames.len());
                let _ = std::io::stdout().flush();
            }
        } else if done == frames.len() || done % (frames.len() / 4).max(1) == 0 {
            println!("  {label}: {done}/{} frames", frames.len());
        }
    }
    if std::io::stdout().is_terminal() {
        println!();
    }
    let _ = src.end_of_stream();
    let bus = pipeline.bus().unwrap();
    let mut messages = Vec::new();
    let mut error = None;
    while let Some(msg) = bus.timed_pop(gst::ClockTime::from_seconds(60)) {
        match msg.view() {
            gst::MessageView::Eos(_) => break,
            gst::MessageView::Error(e) => {
                error = Some(format!("{label}: {}", common::describe(e)));
                break;
            }
            _ => {
                if let Some(s) = msg.structure().filter(|s| s.name().starts_with("novelty")) {
                    messages.push(s.to_owned());
                }
            }
        }
    }
    pipeline.set_state(gst::State::Null).unwrap();
    match error {
        Some(e) => Err(e),
        None => Ok((out, messages)),
    }
}

/// RGB frames as PNGs: one file per frame, through pngenc.
fn write_pngs(frames: &[&[u8]], pattern: &Path, width: usize, height: usize) -> Result<(), String> {
    let list: Vec<Vec<u8>> = frames.iter().map(|f| f.to_vec()).collect();
    run(
        "png",
        &format!(
            "appsrc name=src format=time caps=video/x-raw,format=RGB,width={width},height={height},framerate={FPS}/1 \
             ! videoconvert ! pngenc ! multifilesink location=\"{}\"",
            pattern.display()
        ),
        &list,
    )
    .map(|_| ())
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("demo: {e}");
            std::process::exit(2);
        }
    };
    let result = gst::init()
        .map_err(|e| e.to_string())
        .and_then(|_| gstnovelty::plugin_register_static().map_err(|e| e.to_string()))
        .and_then(|_| {
            std::fs::create_dir_all(args.out.join("frames"))
                .map_err(|e| format!("cannot create {}: {e}", args.out.display()))
        })
        .and_then(|_| match &args.video {
            Some(video) => footage(&args, video),
            None => demo(&args),
        });
    if let Err(e) = result {
        eprintln!("demo: {e}");
        std::process::exit(1);
    }
}

/// What a detect pass gave, frame by frame.
#[derive(Default)]
struct Detection {
    /// (score, threshold, changed) of each frame.
    scores: Vec<(f64, f64, bool)>,
    /// Whether each frame was in alarm (the alarm rule: 4 of the last 6 frames changed).
    alarms: Vec<bool>,
    /// Seconds from the start of each frame.
    times: Vec<f64>,
    /// The camera's (x, y) on each frame, NaN without a pose.
    poses: Vec<(f64, f64)>,
    /// Frames with regions painted.
    regions: usize,
    /// A few changed frames as painted, RGB: (frame, pixels).
    stills: Vec<(usize, Vec<u8>)>,
    /// Frames in alarm since the last still, that one included (none yet: no still).
    changed_since_still: Option<usize>,
    width: usize,
    height: usize,
    /// The events changeevents ended: id, start, end, peak time and score, snapshot.
    events: Vec<EventSummary>,
}

struct EventSummary {
    id: String,
    start: f64,
    end: f64,
    peak: f64,
    peak_score: f64,
    snapshot: Option<String>,
}

/// changeevents after the overlay: events journalled in OUT/events.jsonl, snapshots of their
/// peaks in OUT/events/. An earlier run's are removed first (the journal is appended to).
fn events_stage(out: &Path) -> String {
    let journal = out.join("events.jsonl");
    let snapshots = out.join("events");
    let _ = std::fs::remove_file(&journal);
    let _ = std::fs::remove_dir_all(&snapshots);
    format!(
        "changeevents camera=demo location=\"{}\" snapshot-dir=\"{}\"",
        journal.display(),
        snapshots.display()
    )
}

impl Detection {
    /// Takes in one output buffer (RGB, `width`×`height`), keeping it as a still (four at
    /// most) when it starts an alarm or is the tenth frame in alarm since the last still.
    fn push(&mut self, buffer: &gst::BufferRef, time: f64) {
        let meta = ScoreMeta::read(buffer).ok().flatten();
        let alarm = meta.as_ref().is_some_and(|s| s.alarm);
        let s = meta.map_or((0.0, 0.0, false), |s| (s.score, s.threshold, s.changed));
        let starts_run = alarm && !self.alarms.last().is_some_and(|&a| a);
        let since_still = self.changed_since_still.unwrap_or(usize::MAX);
        if alarm
            && (starts_run || since_still >= 10)
            && self.stills.len() < 4
            && let Ok(map) = buffer.map_readable()
        {
            self.stills
                .push((self.scores.len(), map.as_slice().to_vec()));
            self.changed_since_still = Some(0);
        }
        if alarm {
            self.changed_since_still = self.changed_since_still.map(|n| n + 1);
        }
        self.alarms.push(alarm);
        self.scores.push(s);
        self.times.push(time);
    }

    /// Takes in the bus messages of the pass: poses from `novelty`, regions from
    /// `novelty-regions`.
    fn take_messages(&mut self, messages: &[gst::Structure]) {
        self.poses = messages
            .iter()
            .filter(|m| m.name() == "novelty")
            .map(|m| {
                (
                    m.get::<f64>("x").unwrap_or(f64::NAN),
                    m.get::<f64>("y").unwrap_or(f64::NAN),
                )
            })
            .collect();
        self.regions = messages
            .iter()
            .filter(|m| m.name() == "novelty-regions")
            .count();
        let seconds = |m: &gst::Structure, f: &str| m.get::<u64>(f).unwrap_or(0) as f64 / 1e9;
        self.events = messages
            .iter()
            .filter(|m| m.name() == "novelty-event" && m.get::<&str>("type") == Ok("end"))
            .map(|m| EventSummary {
                id: m.get::<String>("id").unwrap_or_default(),
                start: seconds(m, "start-stream-time"),
                end: seconds(m, "end-stream-time"),
                peak: seconds(m, "peak-stream-time"),
                peak_score: m.get::<f64>("peak-score").unwrap_or(f64::NAN),
                snapshot: m.get::<String>("snapshot").ok(),
            })
            .collect();
    }

    fn pose(&self, i: usize) -> (f64, f64) {
        self.poses.get(i).copied().unwrap_or((f64::NAN, f64::NAN))
    }
}

/// The outputs every detect pass writes: scores.csv (with the ground truth, the share of the
/// frame the added object covers, when known), score.png and the stills; then the summary.
fn report(
    out: &Path,
    title: &str,
    det: &Detection,
    truth: Option<&[f64]>,
    video_path: &Path,
) -> Result<(), String> {
    let mut csv = String::from("frame,time_s,score,threshold,changed,");
    csv.push_str(if truth.is_some() {
        "object_share,x,y\n"
    } else {
        "x,y\n"
    });
    for (i, &(s, t, c)) in det.scores.iter().enumerate() {
        let (x, y) = det.pose(i);
        csv.push_str(&format!(
            "{i},{:.3},{s:.5},{t:.5},{},",
            det.times[i],
            u8::from(c)
        ));
        if let Some(truth) = truth {
            csv.push_str(&format!("{:.4},", truth[i]));
        }
        csv.push_str(&format!("{x:.3},{y:.3}\n"));
    }
    std::fs::write(out.join("scores.csv"), csv).map_err(|e| e.to_string())?;
    let visible: Vec<bool> = truth.map_or_else(
        || vec![false; det.scores.len()],
        |t| t.iter().map(|&s| s > 0.01).collect(),
    );
    let frames: Vec<plot::Frame> = det
        .scores
        .iter()
        .enumerate()
        .map(|(i, &(score, threshold, _))| plot::Frame {
            time: det.times[i],
            score,
            threshold,
            alarm: det.alarms[i],
            in_view: truth.map(|_| visible[i]),
        })
        .collect();
    let (img, pw, ph) = plot::score_plot(title, &frames)?;
    write_pngs(&[&img], &out.join("score.png"), pw, ph)?;
    // Stills of an earlier run in the same folder would pass for this one's.
    if let Ok(entries) = std::fs::read_dir(out) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with("still-") && name.ends_with(".png") {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    for (i, still) in &det.stills {
        write_pngs(
            &[still],
            &out.join(format!("still-{i:05}.png")),
            det.width,
            det.height,
        )?;
    }

    let changed: Vec<usize> = (0..det.scores.len()).filter(|&i| det.scores[i].2).collect();
    println!("\nsummary");
    println!("  frames scored: {}", det.scores.len());
    println!(
        "  frames judged changed: {} (with regions painted: {})",
        changed.len(),
        det.regions
    );
    if truth.is_some() {
        let shown = visible.iter().filter(|&&v| v).count();
        let caught = changed.iter().filter(|&&i| visible[i]).count();
        println!(
            "  the new picture was visible (>1 % of the frame) in {shown} frames; {caught} of them judged changed"
        );
        println!(
            "  frames judged changed without the new picture in view: {}",
            changed.len() - caught
        );
    }
    // The alarms (the frames a user is told about), a line each.
    let alarms: Vec<usize> = (0..det.alarms.len()).filter(|&i| det.alarms[i]).collect();
    let alarm_spans = spans(&alarms);
    println!(
        "  alarms (4 of the last 6 frames changed): {} over {} frames",
        alarm_spans.len(),
        alarms.len()
    );
    for (a, b) in alarm_spans.iter().take(6) {
        let (x, y) = det.pose(*a);
        let place = if x.is_nan() {
            String::new()
        } else {
            format!(", camera near x={x:.2} m, y={y:.2} m")
        };
        let seen = if truth.is_some() {
            let with = (*a..=*b).filter(|&i| visible[i]).count();
            format!(
                "; the new picture in view on {with} of its {} frames",
                b - a + 1
            )
        } else {
            String::new()
        };
        println!(
            "  alarm: frames {a}–{b} ({:.1}–{:.1} s){place}{seen}",
            det.times[*a], det.times[*b]
        );
    }
    println!("  events (changeevents): {}", det.events.len());
    for e in det.events.iter().take(6) {
        println!(
            "  event {}: {:.1}–{:.1} s, peak {:.3} at {:.1} s{}",
            e.id,
            e.start,
            e.end,
            e.peak_score,
            e.peak,
            e.snapshot
                .as_ref()
                .map(|s| format!(", snapshot {s}"))
                .unwrap_or_default()
        );
    }
    println!("\nwritten to {}/", out.display());
    println!(
        "  scores.csv, score.png, {} stills, events.jsonl and events/ (a snapshot an event)",
        det.stills.len()
    );
    println!("  detection video: {}", video_path.display());
    Ok(())
}

/// H.264 in MP4 when x264enc is installed: the encoder and the file.
fn h264(out: &Path) -> Option<(String, PathBuf)> {
    let has = gst::ElementFactory::find("x264enc").is_some()
        && gst::ElementFactory::find("mp4mux").is_some();
    has.then(|| {
        let path = out.join("detection.mp4");
        // Behind a tee, as on footage from a file, x264enc holds its first frames until it
        // has seen more (lookahead): a filesink waiting for its first buffer to preroll would
        // stall the tee's other branch, itself prerolled. Not waiting (async=false) lets the
        // pipeline play.
        (
            format!(
                "x264enc ! mp4mux ! filesink async=false location=\"{}\"",
                path.display()
            ),
            path,
        )
    })
}

/// Runs a pipeline on a file to its end, showing progress from the position; collects the
/// `novelty*` messages, and hands each sample of `appsink name=sink`, if there is one, to
/// `each` with its time in seconds.
fn run_file(
    label: &str,
    description: &str,
    mut each: impl FnMut(&gst::Sample, f64),
) -> Result<Vec<gst::Structure>, String> {
    let pipeline = launch(description);
    let sink = pipeline.by_name("sink").and_downcast::<gst_app::AppSink>();
    let bus = pipeline.bus().unwrap();
    if pipeline.set_state(gst::State::Playing).is_err() {
        let e = common::first_error(&pipeline).unwrap_or_else(|| "it did not start".into());
        pipeline.set_state(gst::State::Null).unwrap();
        return Err(format!("{label}: {e}"));
    }
    let mut messages = Vec::new();
    let mut error = None;
    let mut last_report = std::time::Instant::now();
    let tty = std::io::stdout().is_terminal();
    let mut take = |sink: &gst_app::AppSink, wait: gst::ClockTime| {
        while let Some(sample) = sink.try_pull_sample(wait) {
            let t = sample
                .buffer()
                .and_then(|b| b.pts())
                .map_or(0.0, |t| t.nseconds() as f64 / 1e9);
            each(&sample, t);
            if wait > gst::ClockTime::ZERO {
                break;
            }
        }
    };
    'run: loop {
        match &sink {
            Some(sink) => take(sink, gst::ClockTime::from_mseconds(50)),
            None => std::thread::sleep(std::time::Duration::from_millis(50)),
        }
        while let Some(msg) = bus.pop() {
            match msg.view() {
                gst::MessageView::Eos(_) => break 'run,
                gst::MessageView::Error(e) => {
                    error = Some(format!("{label}: {}", common::describe(e)));
                    break 'run;
                }
                _ => {
                    if let Some(s) = msg.structure().filter(|s| s.name().starts_with("novelty")) {
                        messages.push(s.to_owned());
                    }
                }
            }
        }
        if last_report.elapsed().as_secs_f64() >= 1.0 {
            last_report = std::time::Instant::now();
            let pos = pipeline.query_position::<gst::ClockTime>();
            let dur = pipeline.query_duration::<gst::ClockTime>();
            if let (Some(pos), Some(dur)) = (pos, dur.filter(|d| !d.is_zero())) {
                let pct = 100.0 * pos.nseconds() as f64 / dur.nseconds() as f64;
                let line = format!(
                    "  {label}: {:.0} of {:.0} s ({pct:.0} %)",
                    pos.seconds_f64(),
                    dur.seconds_f64()
                );
                if tty {
                    print!("\r{line}");
                    let _ = std::io::stdout().flush();
                } else {
                    println!("{line}");
                }
            }
        }
    }
    if let Some(sink) = &sink {
        take(sink, gst::ClockTime::ZERO);
    }
    if tty {
        println!();
    }
    println!("  {label}: done");
    pipeline.set_state(gst::State::Null).unwrap();
    match error {
        Some(e) => Err(e),
        None => Ok(messages),
    }
}

/// The same on a user's own footage: learn and calibrate a model that does not exist yet, or
/// detect against one that does.
fn footage(args: &Args, video: &Path) -> Result<(), String> {
    let out = &args.out;
    let model = args.model.clone().unwrap_or_else(|| out.join("model.gng"));
    let pose = args
        .pose
        .as_ref()
        .map(|p| format!("posesidecar location=\"{}\" ! ", p.display()))
        .unwrap_or_default();
    let source = format!(
        "filesrc location=\"{}\" ! decodebin ! videoconvert ! {pose}colorhist",
        video.display()
    );
    println!(
        "gst-plugin-novelty demo on {}{}",
        video.display(),
        args.pose
            .as_ref()
            .map(|p| format!(" with the poses of {}", p.display()))
            .unwrap_or_default()
    );
    if !model.exists() {
        for mode in ["learn", "calibrate"] {
            run_file(
                mode,
                &format!(
                    "{source} ! gngmemory mode={mode} model-location=\"{}\" ! fakesink",
                    model.display()
                ),
                |_, _| {},
            )?;
        }
        println!(
            "\nlearnt and calibrated {} from {} (calibrated on the footage it learnt, so its \
             thresholds are strict; calibrate on another unchanged walk with \
             gngmemory mode=calibrate for fewer false alarms).\nNow detect on another walk \
             through the same place:\n  cargo run --release --example demo -- --video WALK2 \
             [--pose WALK2.tum] --model {}",
            model.display(),
            video.display(),
            model.display()
        );
        return Ok(());
    }
    let (writer, video_path) = h264(out).unwrap_or_else(|| {
        (
            format!(
                "pngenc ! multifilesink location=\"{}\"",
                out.join("frames/%05d.png").display()
            ),
            out.join("frames/"),
        )
    });
    let mut det = Detection::default();
    let description = format!(
        "{source} ! gngmemory mode=detect model-location=\"{}\" message=all \
         ! changeoverlay draw-boxes=true ! {} ! videoconvert ! video/x-raw,format=RGB ! tee name=t \
         t. ! queue ! appsink name=sink sync=false \
         t. ! queue ! videoconvert ! {writer}",
        model.display(),
        events_stage(out)
    );
    let messages = run_file("detect", &description, |sample, t| {
        if let Some(info) = sample
            .caps()
            .and_then(|c| gst_video::VideoInfo::from_caps(c).ok())
        {
            det.width = info.width() as usize;
            det.height = info.height() as usize;
        }
        if let Some(buffer) = sample.buffer() {
            det.push(buffer, t);
        }
    })?;
    det.take_messages(&messages);
    let title = format!(
        "Novelty score of {}",
        video.file_name().unwrap_or_default().to_string_lossy()
    );
    report(out, &title, &det, None, &video_path)
}

fn demo(args: &Args) -> Result<(), String> {
    let out = &args.out;
    let caps = format!("video/x-raw,format=RGB,width={W},height={H},framerate={FPS}/1");
    let frames = args.frames;
    let site = PhotoSite::new(Recording {
        width: W,
        height: H,
        fps: FPS as f64,
        loop_frames: frames,
        walk_frames: frames,
        ..Recording::default()
    })
    .map_err(|e| e.to_string())?;
    println!(
        "gst-plugin-novelty demo: walks through a room papered with photographs, {W}x{H}, \
         {frames} frames a pass"
    );

    // Learn: three loops round the room; calibrate on a fourth; detect on a fifth path, with
    // a picture that was on no wall hung up. Every sidecar has 2 cm and 1° of pose noise, the
    // light drifts by 2 %, the camera has sensor noise.
    let model = out.join("room.gng");
    let _ = std::fs::remove_file(&model);
    let save = |name: &str, pass: site::Pass| {
        let sidecar = out.join(format!("{name}.tum"));
        std::fs::write(&sidecar, &pass.sidecar).map_err(|e| e.to_string())?;
        Ok::<_, String>((pass, sidecar))
    };
    let (learn, learn_tum) = save("learn", site.learn_walk())?;
    run(
        "learn",
        &format!(
            "appsrc name=src format=time caps={caps} ! posesidecar location=\"{}\" ! colorhist \
             ! gngmemory mode=learn model-location=\"{}\" ! fakesink",
            learn_tum.display(),
            model.display()
        ),
        &learn.frames,
    )?;
    let (calib, calib_tum) = save("calibrate", site.calibration_walk())?;
    run(
        "calibrate",
        &format!(
            "appsrc name=src format=time caps={caps} ! posesidecar location=\"{}\" ! colorhist \
             ! gngmemory mode=calibrate model-location=\"{}\" ! fakesink",
            calib_tum.display(),
            model.display()
        ),
        &calib.frames,
    )?;
    let objects = site.room.new_objects().map_err(|e| e.to_string())?;
    let picture = &objects[3];
    let (detect, detect_tum) = save("detect", site.test_walk(&[picture]))?;
    let (outputs, messages) = run(
        "detect",
        &format!(
            "appsrc name=src format=time caps={caps} ! posesidecar location=\"{}\" ! colorhist \
             ! gngmemory mode=detect model-location=\"{}\" message=all ! changeoverlay \
             draw-boxes=true ! {} ! appsink name=sink sync=false",
            detect_tum.display(),
            model.display(),
            events_stage(out)
        ),
        &detect.frames,
    )?;

    let mut det = Detection {
        width: W,
        height: H,
        ..Detection::default()
    };
    for (i, b) in outputs.iter().enumerate() {
        det.push(b, i as f64 / FPS as f64);
    }
    det.take_messages(&messages);
    let truth: Vec<f64> = detect.shares.clone();

    // The detection video.
    let video_data: Vec<Vec<u8>> = outputs
        .iter()
        .filter_map(|b| b.map_readable().ok().map(|m| m.as_slice().to_vec()))
        .collect();
    let video_path = match h264(out) {
        Some((writer, path)) => {
            run(
                "video",
                &format!("appsrc name=src format=time caps={caps} ! videoconvert ! {writer}"),
                &video_data,
            )?;
            path
        }
        None => {
            let video: Vec<&[u8]> = video_data.iter().map(Vec::as_slice).collect();
            write_pngs(&video, &out.join("frames/%05d.png"), W, H)?;
            out.join("frames/")
        }
    };

    // The passes as video files with their sidecars, for trying the pipelines of README.md.
    if args.save_walks {
        for (name, frames, tum) in [
            ("walk1", &learn, &learn_tum),
            ("walk2", &calib, &calib_tum),
            ("walk3", &detect, &detect_tum),
        ] {
            let path = out.join(format!("{name}.mkv"));
            run(
                name,
                &format!(
                    "appsrc name=src format=time caps={caps} ! matroskamux \
                     ! filesink location=\"{}\"",
                    path.display()
                ),
                &frames.frames,
            )?;
            std::fs::copy(tum, out.join(format!("{name}.tum"))).map_err(|e| e.to_string())?;
        }
        println!(
            "\nthe walks, as raw-RGB Matroska with their sidecars: walk1 (learnt), walk2 \
             (calibrated), walk3 (detected, with the new picture) .mkv and .tum in {}/",
            out.display()
        );
    }
    report(
        out,
        "Detect walk with a new picture hung up (cf. the paper's Fig. 4)",
        &det,
        Some(&truth),
        &video_path,
    )?;
    println!("  model: {}", model.display());
    Ok(())
}

/// Runs of consecutive indices, as (first, last).
fn spans(indices: &[usize]) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    for &i in indices {
        match out.last_mut() {
            Some((_, last)) if *last + 1 == i => *last = i,
            _ => out.push((i, i)),
        }
    }
    out
}
