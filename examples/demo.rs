// The whole product on a built-in default: a synthetic walk through a room papered with
// pictures, with a pose sidecar; learn, calibrate, then detect with a panel added to the wall,
// all through real GStreamer pipelines of the plugin's elements. Writes to demo-output/:
// scores.csv, score.png (the score over the frames with the threshold and the frames judged
// changed, like the paper's Fig. 4), stills of changed frames, and the detection video
// (H.264 MP4 when x264enc is installed, else numbered PNG frames).
//
//     cargo run --release --example demo [-- --frames N --out DIR]

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use gst::prelude::*;
use gstnovelty::meta::ScoreMeta;

#[allow(dead_code)]
mod common;
#[allow(dead_code)]
#[path = "../tests/common/reference.rs"]
mod reference;
#[allow(dead_code)]
#[path = "../tests/common/world.rs"]
mod world;

const W: usize = 160;
const H: usize = 120;
const FPS: u64 = 10;

struct Args {
    frames: usize,
    out: PathBuf,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        frames: 300,
        out: PathBuf::from("demo-output"),
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = || it.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--frames" => {
                args.frames = value()?
                    .parse()
                    .map_err(|_| "--frames takes a whole number".to_string())?;
                if args.frames < 20 {
                    return Err("--frames must be at least 20".into());
                }
            }
            "--out" => args.out = PathBuf::from(value()?),
            "--help" | "-h" => {
                println!(
                    "usage: demo [--frames N (default 300)] [--out DIR (default demo-output)]"
                );
                std::process::exit(0);
            }
            other => return Err(format!("unknown argument {other} (try --help)")),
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

/// The score over the frames (the paper's Fig. 4): scores in blue, the threshold in red,
/// changed frames marked by a red tick, frames where the panel is visible shaded.
fn plot(scores: &[(f64, f64, bool)], visible: &[bool]) -> (Vec<u8>, usize, usize) {
    let (pw, ph) = (800usize, 300usize);
    let mut img = vec![255u8; pw * ph * 3];
    let max = scores
        .iter()
        .map(|s| s.0.max(s.1))
        .fold(f64::MIN_POSITIVE, f64::max)
        * 1.1;
    let n = scores.len().max(2);
    let x_of = |i: usize| i * (pw - 1) / (n - 1);
    let y_of = |v: f64| ph - 1 - ((v / max).clamp(0.0, 1.0) * (ph - 20) as f64) as usize;
    let mut put = |x: usize, y: usize, c: [u8; 3]| {
        if x < pw && y < ph {
            img[(y * pw + x) * 3..(y * pw + x) * 3 + 3].copy_from_slice(&c);
        }
    };
    for (i, &v) in visible.iter().enumerate() {
        if v {
            for x in x_of(i)..=x_of(i + 1).min(pw - 1) {
                for y in 0..ph {
                    put(x, y, [225, 235, 250]);
                }
            }
        }
    }
    for (i, &(score, threshold, changed)) in scores.iter().enumerate() {
        put(x_of(i), y_of(threshold), [220, 0, 0]);
        if changed {
            for y in 0..8 {
                put(x_of(i), y, [220, 0, 0]);
            }
        }
        if i + 1 < scores.len() {
            // A line to the next score.
            let (x0, y0, x1, y1) = (x_of(i), y_of(score), x_of(i + 1), y_of(scores[i + 1].0));
            let steps = (x1 - x0).max(y0.abs_diff(y1)).max(1);
            for s in 0..=steps {
                let x = x0 + (x1 - x0) * s / steps;
                let y = (y0 as i64 + (y1 as i64 - y0 as i64) * s as i64 / steps as i64) as usize;
                put(x, y, [0, 60, 200]);
                put(x, y + 1, [0, 60, 200]);
            }
        }
    }
    (img, pw, ph)
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("demo: {e}");
            std::process::exit(2);
        }
    };
    if let Err(e) = demo(&args) {
        eprintln!("demo: {e}");
        std::process::exit(1);
    }
}

fn demo(args: &Args) -> Result<(), String> {
    gst::init().map_err(|e| e.to_string())?;
    gstnovelty::plugin_register_static().map_err(|e| e.to_string())?;
    let out = &args.out;
    std::fs::create_dir_all(out.join("frames"))
        .map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let caps = format!("video/x-raw,format=RGB,width={W},height={H},framerate={FPS}/1");
    let frames = args.frames;
    let room = world::Room::new(42);
    println!("gst-plugin-novelty demo: a walk through a room, {W}x{H}, {frames} frames a pass");

    // Learn: three loops round the room; calibrate on a fourth; detect on a fifth path, with
    // a blue panel hung on the wall. Every sidecar has 2 cm and 1° of pose noise.
    let model = out.join("room.gng");
    let _ = std::fs::remove_file(&model);
    let pass =
        |name: &str, path: &[world::CameraPose], object: Option<&world::WallObject>, seed| {
            let rendered: Vec<world::Frame> = path
                .iter()
                .map(|&p| world::render(&room, p, W, H, object, 1.0))
                .collect();
            let sidecar = out.join(format!("{name}.tum"));
            std::fs::write(
                &sidecar,
                world::tum_sidecar(path, FPS as f64, 0.02, 1f64.to_radians(), seed),
            )
            .map_err(|e| e.to_string())?;
            Ok::<_, String>((rendered, sidecar))
        };
    let mut learn_path = Vec::new();
    for (radius, phase) in [(0.5, 0.0), (1.0, 0.7), (1.5, 2.1)] {
        learn_path.extend(world::loop_path(frames, radius, phase, 0.35, 0.1));
    }
    let (learn, learn_tum) = pass("learn", &learn_path, None, 1)?;
    let gng = "max-units=200 lambda=6 epsilon-n=0.002";
    run(
        "learn",
        &format!(
            "appsrc name=src format=time caps={caps} ! posesidecar location=\"{}\" ! colorhist \
             ! gngmemory mode=learn model-location=\"{}\" {gng} ! fakesink",
            learn_tum.display(),
            model.display()
        ),
        &learn.iter().map(|f| f.rgb.clone()).collect::<Vec<_>>(),
    )?;
    let (calib, calib_tum) = pass(
        "calibrate",
        &world::loop_path(frames, 1.25, 1.3, 0.35, 0.1),
        None,
        2,
    )?;
    run(
        "calibrate",
        &format!(
            "appsrc name=src format=time caps={caps} ! posesidecar location=\"{}\" ! colorhist \
             ! gngmemory mode=calibrate model-location=\"{}\" ! fakesink",
            calib_tum.display(),
            model.display()
        ),
        &calib.iter().map(|f| f.rgb.clone()).collect::<Vec<_>>(),
    )?;
    let panel = world::WallObject {
        angle: 1.2,
        width: 0.9,
        bottom: 0.2,
        height: 1.6,
        rgb: [40, 90, 200],
    };
    let (detect, detect_tum) = pass(
        "detect",
        &world::loop_path(frames, 0.8, 0.4, 0.3, 0.08),
        Some(&panel),
        3,
    )?;
    let (outputs, messages) = run(
        "detect",
        &format!(
            "appsrc name=src format=time caps={caps} ! posesidecar location=\"{}\" ! colorhist \
             ! gngmemory mode=detect model-location=\"{}\" message=all ! changeoverlay \
             draw-boxes=true ! appsink name=sink sync=false",
            detect_tum.display(),
            model.display()
        ),
        &detect.iter().map(|f| f.rgb.clone()).collect::<Vec<_>>(),
    )?;

    // Scores, from the metas; regions, from the messages.
    let scores: Vec<(f64, f64, bool)> = outputs
        .iter()
        .map(|b| {
            ScoreMeta::read(b)
                .ok()
                .flatten()
                .map_or((0.0, 0.0, false), |s| (s.score, s.threshold, s.changed))
        })
        .collect();
    let poses: Vec<(f64, f64)> = messages
        .iter()
        .filter(|m| m.name() == "novelty")
        .map(|m| {
            (
                m.get::<f64>("x").unwrap_or(f64::NAN),
                m.get::<f64>("y").unwrap_or(f64::NAN),
            )
        })
        .collect();
    let visible: Vec<bool> = detect.iter().map(|f| f.object_share > 0.01).collect();
    let mut csv = String::from("frame,time_s,score,threshold,changed,object_share,x,y\n");
    for (i, &(s, t, c)) in scores.iter().enumerate() {
        let (x, y) = poses.get(i).copied().unwrap_or((f64::NAN, f64::NAN));
        csv.push_str(&format!(
            "{i},{:.2},{s:.5},{t:.5},{},{:.4},{x:.3},{y:.3}\n",
            i as f64 / FPS as f64,
            u8::from(c),
            detect[i].object_share
        ));
    }
    std::fs::write(out.join("scores.csv"), csv).map_err(|e| e.to_string())?;
    let (img, pw, ph) = plot(&scores, &visible);
    write_pngs(&[&img], &out.join("score.png"), pw, ph)?;

    // The detection video, and stills of a few changed frames.
    let video_data: Vec<Vec<u8>> = outputs
        .iter()
        .filter_map(|b| b.map_readable().ok().map(|m| m.as_slice().to_vec()))
        .collect();
    let video: Vec<&[u8]> = video_data.iter().map(Vec::as_slice).collect();
    let has_x264 = gst::ElementFactory::find("x264enc").is_some()
        && gst::ElementFactory::find("mp4mux").is_some();
    let video_path = if has_x264 {
        let path = out.join("detection.mp4");
        run(
            "video",
            &format!(
                "appsrc name=src format=time caps={caps} ! videoconvert ! x264enc ! mp4mux \
                 ! filesink location=\"{}\"",
                path.display()
            ),
            &video_data,
        )?;
        path
    } else {
        write_pngs(&video, &out.join("frames/%05d.png"), W, H)?;
        out.join("frames/")
    };
    let changed: Vec<usize> = (0..scores.len()).filter(|&i| scores[i].2).collect();
    let stills: Vec<usize> = changed
        .iter()
        .copied()
        .step_by((changed.len() / 4).max(1))
        .take(4)
        .collect();
    for &i in &stills {
        write_pngs(&[video[i]], &out.join(format!("still-{i:05}.png")), W, H)?;
    }

    // Summary.
    let regions = messages
        .iter()
        .filter(|m| m.name() == "novelty-regions")
        .count();
    let shown = visible.iter().filter(|&&v| v).count();
    let caught = (0..scores.len())
        .filter(|&i| visible[i] && scores[i].2)
        .count();
    let false_alarms = (0..scores.len())
        .filter(|&i| !visible[i] && scores[i].2)
        .count();
    println!("\nsummary");
    println!("  frames scored: {}", scores.len());
    println!(
        "  frames judged changed: {} (with regions painted: {regions})",
        changed.len()
    );
    println!(
        "  the panel was visible (>1 % of the frame) in {shown} frames; {caught} of them judged changed"
    );
    println!("  frames judged changed without the panel in view: {false_alarms}");
    let spans = spans(&changed);
    for (a, b) in spans.iter().take(6) {
        let (x, y) = poses.get(*a).copied().unwrap_or((f64::NAN, f64::NAN));
        println!(
            "  changed: frames {a}–{b} ({:.1}–{:.1} s), camera near x={x:.2} m, y={y:.2} m",
            *a as f64 / FPS as f64,
            *b as f64 / FPS as f64
        );
    }
    println!("\nwritten to {}/", out.display());
    println!(
        "  scores.csv, score.png, {} stills, model room.gng",
        stills.len()
    );
    println!("  detection video: {}", video_path.display());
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
