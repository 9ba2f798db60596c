// gngmemory: through real pipelines (appsrc ! posesidecar ! colorhist ! gngmemory ! appsink)
// on the synthetic room of tests/common/world.rs: learn, calibrate and detect on different
// paths with pose noise and light drift; and every bad input's error.

mod common;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use common::world::{self, CameraPose, Room, WallObject};
use gst::prelude::*;
use gstnovelty::meta::ScoreMeta;

const W: usize = 96;
const H: usize = 72;
const FPS: f64 = 10.0;

fn scratch_dir() -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "novelty-gngmemory-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::SeqCst)
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

struct PassResult {
    scores: Vec<Option<ScoreMeta>>,
    messages: Vec<gst::Structure>,
    error: Option<(glib::Error, String)>,
}

/// Runs frames through `posesidecar ! colorhist ! gngmemory PROPS` (posesidecar only when a
/// sidecar is given), pushing `frames` RGB frames at FPS, and collects what comes out.
fn run_pass(frames: &[Vec<u8>], sidecar: Option<&Path>, props: &str) -> PassResult {
    common::init();
    let pose = sidecar
        .map(|p| format!("posesidecar location=\"{}\" ! ", p.display()))
        .unwrap_or_default();
    let pipeline = gst::parse::launch(&format!(
        "appsrc name=src format=time caps=video/x-raw,format=RGB,width={W},height={H},framerate=10/1 \
         ! {pose}colorhist ! gngmemory name=memory {props} ! appsink name=sink sync=false"
    ))
    .unwrap()
    .downcast::<gst::Pipeline>()
    .unwrap();
    let src = pipeline
        .by_name("src")
        .unwrap()
        .downcast::<gst_app::AppSrc>()
        .unwrap();
    let sink = pipeline
        .by_name("sink")
        .unwrap()
        .downcast::<gst_app::AppSink>()
        .unwrap();
    let bus = pipeline.bus().unwrap();
    let mut result = PassResult {
        scores: Vec::new(),
        messages: Vec::new(),
        error: None,
    };
    let take_error = |msg: &gst::Message| match msg.view() {
        gst::MessageView::Error(e) => Some((e.error(), e.error().message().to_string())),
        _ => None,
    };
    if pipeline.set_state(gst::State::Playing).is_err() {
        let msg = bus
            .timed_pop_filtered(gst::ClockTime::from_seconds(5), &[gst::MessageType::Error])
            .expect("an error message");
        result.error = take_error(&msg);
        pipeline.set_state(gst::State::Null).unwrap();
        return result;
    }
    for (i, rgb) in frames.iter().enumerate() {
        let mut buffer = gst::Buffer::from_slice(rgb.clone());
        buffer
            .get_mut()
            .unwrap()
            .set_pts(gst::ClockTime::from_nseconds((i as f64 / FPS * 1e9) as u64));
        if src.push_buffer(buffer).is_err() {
            break;
        }
    }
    let _ = src.end_of_stream();
    while let Ok(sample) = sink.pull_sample() {
        result
            .scores
            .push(ScoreMeta::read(sample.buffer().unwrap()).unwrap());
    }
    // Every message up to EOS or the first error (a filtered pop would drop the rest).
    while let Some(msg) = bus.timed_pop(gst::ClockTime::from_seconds(30)) {
        if let Some(s) = msg.structure().filter(|s| s.name() == "novelty") {
            result.messages.push(s.to_owned());
        }
        if let Some(e) = take_error(&msg) {
            result.error = Some(e);
            break;
        }
        if msg.type_() == gst::MessageType::Eos {
            break;
        }
    }
    pipeline.set_state(gst::State::Null).unwrap();
    result
}

struct Pass {
    frames: Vec<Vec<u8>>,
    shares: Vec<f64>,
    sidecar: PathBuf,
}

fn render_pass(
    room: &Room,
    dir: &Path,
    name: &str,
    path: &[CameraPose],
    object: Option<&WallObject>,
    light: f64,
    seed: u64,
) -> Pass {
    let mut frames = Vec::new();
    let mut shares = Vec::new();
    for &pose in path {
        let f = world::render(room, pose, W, H, object, light);
        frames.push(f.rgb);
        shares.push(f.object_share);
    }
    // Pose noise of 2 cm and 1° in every recorded pose.
    let sidecar = dir.join(format!("{name}.tum"));
    std::fs::write(
        &sidecar,
        world::tum_sidecar(path, FPS, 0.02, 1f64.to_radians(), seed),
    )
    .unwrap();
    Pass {
        frames,
        shares,
        sidecar,
    }
}

fn scores(r: &PassResult) -> Vec<f64> {
    assert!(r.error.is_none(), "{:?}", r.error);
    r.scores
        .iter()
        .map(|s| s.as_ref().expect("a score meta").score)
        .collect()
}

/// The score above which a share `rate` of `baseline` lies.
fn quantile_threshold(baseline: &[f64], rate: f64) -> f64 {
    let mut s = baseline.to_vec();
    s.sort_by(f64::total_cmp);
    let k = ((1.0 - rate) * s.len() as f64).floor() as usize;
    s[k.min(s.len() - 1)]
}

#[test]
fn learns_a_room_and_detects_what_was_added() {
    let dir = scratch_dir();
    let room = Room::new(42);
    let model = dir.join("room.gng");
    let model_props = |mode: &str| {
        format!(
            "mode={mode} model-location=\"{}\" max-units=150 lambda=6 epsilon-b=0.05 \
             epsilon-n=0.002 message=all",
            model.display()
        )
    };
    // Learn on three loops, calibrate on a fourth: paths the detect passes never walk.
    let frames = 300;
    let mut learn_frames = Vec::new();
    let mut learn_sidecar = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for (k, (radius, phase)) in [(0.5, 0.0), (1.0, 0.7), (1.5, 2.1)].into_iter().enumerate() {
        let path = world::loop_path(frames, radius, phase, 0.35, 0.1);
        for &pose in &path {
            learn_frames.push(world::render(&room, pose, W, H, None, 1.0).rgb);
        }
        let text = world::tum_sidecar(&path, FPS, 0.02, 1f64.to_radians(), k as u64);
        for line in text.lines().skip(1) {
            let mut fields: Vec<String> = line.split(' ').map(String::from).collect();
            let t: f64 = fields[0].parse().unwrap();
            fields[0] = format!("{:.6}", t + (k * frames) as f64 / FPS);
            learn_sidecar.push_str(&fields.join(" "));
            learn_sidecar.push('\n');
        }
    }
    let learn_tum = dir.join("learn.tum");
    std::fs::write(&learn_tum, learn_sidecar).unwrap();
    let learnt = run_pass(&learn_frames, Some(&learn_tum), &model_props("learn"));
    assert!(learnt.error.is_none(), "{:?}", learnt.error);
    assert!(
        learnt.scores.iter().all(Option::is_none),
        "learn scores nothing"
    );
    assert!(model.exists(), "the model is written at EOS");

    let calibration = render_pass(
        &room,
        &dir,
        "calibrate",
        &world::loop_path(frames, 1.25, 1.3, 0.35, 0.1),
        None,
        1.0,
        10,
    );
    let calibrated = run_pass(
        &calibration.frames,
        Some(&calibration.sidecar),
        &model_props("calibrate"),
    );
    assert_eq!(scores(&calibrated).len(), frames);

    // The detect path, under the learning light (light drift is measured at the end: the
    // paper's histograms do not tolerate it, which issue 8 addresses).
    let path = world::loop_path(frames, 0.8, 0.4, 0.3, 0.08);
    let light = 1.0;
    let unchanged = render_pass(&room, &dir, "unchanged", &path, None, light, 20);
    let large = WallObject {
        angle: 1.2,
        width: 0.9,
        bottom: 0.2,
        height: 1.6,
        rgb: [40, 90, 200],
    };
    let small = WallObject {
        angle: 4.0,
        width: 0.22,
        bottom: 0.6,
        height: 0.5,
        rgb: [220, 40, 40],
    };
    let with_large = render_pass(&room, &dir, "large", &path, Some(&large), light, 20);
    let with_small = render_pass(&room, &dir, "small", &path, Some(&small), light, 20);

    let detect = model_props("detect");
    let base = run_pass(&unchanged.frames, Some(&unchanged.sidecar), &detect);
    let base_scores = scores(&base);
    let large_scores = scores(&run_pass(
        &with_large.frames,
        Some(&with_large.sidecar),
        &detect,
    ));
    let small_scores = scores(&run_pass(
        &with_small.frames,
        Some(&with_small.sidecar),
        &detect,
    ));
    let no_pose_base = scores(&run_pass(&unchanged.frames, None, &detect));
    let no_pose_small = scores(&run_pass(&with_small.frames, None, &detect));

    // Messages: one per frame with message=all, with the pose.
    assert_eq!(base.messages.len(), frames);
    let m = &base.messages[10];
    assert!(m.get::<bool>("has-pose").unwrap());
    assert!(m.has_field("x") && m.has_field("running-time") && m.has_field("unit"));
    assert_eq!(m.get::<u64>("timestamp").unwrap(), 1_000_000_000);

    // 1. The paper's criterion: a changed frame scores above the same frame unchanged.
    let exceed = |changed: &[f64], shares: &[f64], base: &[f64]| {
        let visible: Vec<usize> = (0..shares.len()).filter(|&i| shares[i] > 0.0).collect();
        let above = visible.iter().filter(|&&i| changed[i] > base[i]).count();
        (above as f64 / visible.len().max(1) as f64, visible.len())
    };
    let (ex_large, n_large) = exceed(&large_scores, &with_large.shares, &base_scores);
    let (ex_small, n_small) = exceed(&small_scores, &with_small.shares, &base_scores);
    let (ex_small_np, _) = exceed(&no_pose_small, &with_small.shares, &no_pose_base);

    // 2. False alarms of the automatic threshold on the unchanged pass.
    let flagged = base
        .scores
        .iter()
        .filter(|s| s.as_ref().unwrap().changed)
        .count() as f64
        / frames as f64;

    // 3. The large change, where it covers 15 % of the frame or more.
    let big: Vec<usize> = (0..frames)
        .filter(|&i| with_large.shares[i] >= 0.15)
        .collect();
    let large_run = run_pass(&with_large.frames, Some(&with_large.sidecar), &detect);
    let big_flagged = big
        .iter()
        .filter(|&&i| large_run.scores[i].as_ref().unwrap().changed)
        .count() as f64
        / big.len().max(1) as f64;

    // 4. The small change: recall at the thresholds that flag 1 % and 5 % of unchanged frames.
    let recall_at = |changed: &[f64], shares: &[f64], base: &[f64], rate: f64| {
        let t = quantile_threshold(base, rate);
        let visible: Vec<usize> = (0..shares.len()).filter(|&i| shares[i] >= 0.01).collect();
        visible.iter().filter(|&&i| changed[i] > t).count() as f64 / visible.len().max(1) as f64
    };
    let small_share = with_small.shares.iter().copied().fold(0.0, f64::max);
    // The same unchanged walk with the light 3 % brighter.
    let brighter = render_pass(&room, &dir, "brighter", &path, None, 1.03, 20);
    let bright_run = run_pass(&brighter.frames, Some(&brighter.sidecar), &detect);
    let bright_flagged = bright_run
        .scores
        .iter()
        .filter(|s| s.as_ref().unwrap().changed)
        .count() as f64
        / frames as f64;
    println!(
        "world test ({frames} frames a pass, {W}x{H}, 3 learn loops, pose noise 2 cm / 1°):\n\
         exceedance, large object: {:.1} % of {n_large} frames where visible\n\
         exceedance, small object (≤ {:.1} % of the frame): {:.1} % of {n_small} frames; without pose {:.1} %\n\
         automatic threshold: {:.1} % of the unchanged pass flagged\n\
         large object ≥ 15 % of the frame: flagged on {:.1} % of {} frames\n\
         small object, recall at 1 % false alarms {:.1} %, at 5 % {:.1} % (with pose); without pose {:.1} % / {:.1} %\n\
         unchanged pass with the light 3 % brighter: {:.1} % flagged by the automatic threshold",
        100.0 * ex_large,
        100.0 * small_share,
        100.0 * ex_small,
        100.0 * ex_small_np,
        100.0 * flagged,
        100.0 * big_flagged,
        big.len(),
        100.0 * recall_at(&small_scores, &with_small.shares, &base_scores, 0.01),
        100.0 * recall_at(&small_scores, &with_small.shares, &base_scores, 0.05),
        100.0 * recall_at(&no_pose_small, &with_small.shares, &no_pose_base, 0.01),
        100.0 * recall_at(&no_pose_small, &with_small.shares, &no_pose_base, 0.05),
        100.0 * bright_flagged,
    );
    assert!(n_large > 20 && n_small > 20, "the objects are seen");
    assert!(ex_large >= 0.9, "large: {ex_large}");
    assert!(ex_small >= 0.9, "small: {ex_small}");
    assert!(flagged <= 0.02, "{flagged} of the unchanged pass flagged");
    assert!(
        big.len() >= 10,
        "the large object covers 15 % on {} frames",
        big.len()
    );
    assert!(big_flagged >= 0.8, "large object flagged on {big_flagged}");
    assert!(
        ex_small >= ex_small_np,
        "pose {ex_small} vs no pose {ex_small_np}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
