// SPDX-License-Identifier: MPL-2.0
// gngmemory through real pipelines (appsrc ! posesidecar ! colorhist ! gngmemory ! appsink) on
// the synthetic room: the paper's configuration end to end with changeoverlay after it, the
// messages and metas, coverage, checkpoints, and every bad input's error. What the memory
// detects on a moving camera and under light changes is measured in the core, through the
// same chain without GStreamer (crates/core/tests/rooms.rs).

mod common;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use common::world::{self, CameraPose, Room};
use gst::prelude::*;
use gstnovelty::core::detector::ThresholdSource;
use gstnovelty::meta::{PoseMeta, ScoreMeta};
use novelty_testkit::coloured::{
    FPS, FRAMES, H, LARGE, Pass, SMALL, W, learn_walk, lit, recall_at, render_pass,
};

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
    run_pass_with(frames, sidecar, "", props)
}

/// As `run_pass`, with the paper's configuration: one whole-frame histogram
/// (`colorhist columns=1 rows=1`); `props` should say `scoring=paper`.
fn run_paper(frames: &[Vec<u8>], sidecar: Option<&Path>, props: &str) -> PassResult {
    run_pass_with(frames, sidecar, "columns=1 rows=1", props)
}

/// As `run_pass`, with properties for colorhist too.
fn run_pass_with(
    frames: &[Vec<u8>],
    sidecar: Option<&Path>,
    colorhist: &str,
    props: &str,
) -> PassResult {
    common::init();
    let pose = sidecar
        .map(|p| format!("posesidecar location=\"{}\" ! ", p.display()))
        .unwrap_or_default();
    let pipeline = common::launch(&format!(
        "appsrc name=src format=time caps=video/x-raw,format=RGB,width={W},height={H},framerate=10/1 \
         ! {pose}colorhist {colorhist} ! gngmemory name=memory {props} ! appsink name=sink sync=false"
    ));
    let src = common::app_src(&pipeline, "src");
    let sink = common::app_sink(&pipeline, "sink");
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
    for msg in bus.iter_timed(gst::ClockTime::NONE) {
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

/// `pass`'s poses written as the TUM sidecar `name`.tum in `dir`, for posesidecar.
fn sidecar(dir: &Path, name: &str, pass: &Pass) -> PathBuf {
    let path = dir.join(format!("{name}.tum"));
    std::fs::write(&path, &pass.tum).unwrap();
    path
}

fn scores(r: &PassResult) -> Vec<f64> {
    assert!(r.error.is_none(), "{:?}", r.error);
    r.scores
        .iter()
        .map(|s| s.as_ref().expect("a score meta").score)
        .collect()
}

/// The paper's memory: Fritzke's GNG with a unit every λ frames (here 6, up to 150 units, so
/// that a few hundred frames grow it), and its whole-frame score.
const PAPER_MEMORY: &str = "scoring=paper growth=gng max-units=150 lambda=6 epsilon-n=0.002";

#[test]
fn learns_a_room_and_detects_what_was_added() {
    let dir = scratch_dir();
    let room = Room::new(42);
    let model = dir.join("room.gng");
    let model_props = |mode: &str| {
        format!(
            "mode={mode} model-location=\"{}\" {PAPER_MEMORY} message=all",
            model.display()
        )
    };
    // Learn on three loops, calibrate on a fourth: paths the detect passes never walk.
    let frames = FRAMES;
    let learn = learn_walk(&room);
    let learnt = run_paper(
        &learn.frames,
        Some(&sidecar(&dir, "learn", &learn)),
        &model_props("learn"),
    );
    assert!(learnt.error.is_none(), "{:?}", learnt.error);
    assert!(
        learnt.scores.iter().all(Option::is_none),
        "learn scores nothing"
    );
    assert!(model.exists(), "the model is written at EOS");

    let calibration = render_pass(
        &room,
        &world::loop_path(frames, 1.25, 1.3, 0.35, 0.1),
        None,
        &lit(1.0),
        10,
    );
    let calibrated = run_paper(
        &calibration.frames,
        Some(&sidecar(&dir, "calibrate", &calibration)),
        &model_props("calibrate"),
    );
    assert_eq!(scores(&calibrated).len(), frames);

    // The detect path, under the learning light (light drift is measured at the end: the
    // paper's histograms do not tolerate it; colorhist's `normalize` does).
    let path = world::loop_path(frames, 0.8, 0.4, 0.3, 0.08);
    let light = lit(1.0);
    let unchanged = render_pass(&room, &path, None, &light, 20);
    let with_large = render_pass(&room, &path, Some(&LARGE), &light, 20);
    let with_small = render_pass(&room, &path, Some(&SMALL), &light, 20);
    let unchanged_tum = sidecar(&dir, "unchanged", &unchanged);
    let large_tum = sidecar(&dir, "large", &with_large);
    let small_tum = sidecar(&dir, "small", &with_small);

    let detect = model_props("detect");
    let base = run_paper(&unchanged.frames, Some(&unchanged_tum), &detect);
    let base_scores = scores(&base);
    let large_scores = scores(&run_paper(&with_large.frames, Some(&large_tum), &detect));
    let small_scores = scores(&run_paper(&with_small.frames, Some(&small_tum), &detect));
    let no_pose_base = scores(&run_paper(&unchanged.frames, None, &detect));
    let no_pose_small = scores(&run_paper(&with_small.frames, None, &detect));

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
    let large_run = run_paper(&with_large.frames, Some(&large_tum), &detect);
    let big_flagged = big
        .iter()
        .filter(|&&i| large_run.scores[i].as_ref().unwrap().changed)
        .count() as f64
        / big.len().max(1) as f64;

    // 4. The small change: recall at the thresholds that flag 1 % and 5 % of unchanged frames.
    let small_share = with_small.shares.iter().copied().fold(0.0, f64::max);
    // The same unchanged walk with the light 3 % brighter.
    let brighter = render_pass(&room, &path, None, &lit(1.03), 20);
    let bright_run = run_paper(
        &brighter.frames,
        Some(&sidecar(&dir, "brighter", &brighter)),
        &detect,
    );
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

    // changeoverlay after it: where the large object covers 15 % or more, the regions it
    // reports lie on the object.
    let overlay = overlay_pass(&with_large, &large_tum, &model, "mode=overlay");
    let (mut on_object, mut region_pixels, mut frames_with_regions) = (0usize, 0usize, 0usize);
    for &i in &big {
        let (_, rois) = &overlay[i];
        frames_with_regions += usize::from(!rois.is_empty());
        for &(x, y, w, h) in rois {
            for yy in y..y + h {
                for xx in x..x + w {
                    region_pixels += 1;
                    on_object += usize::from(with_large.masks[i][(yy * W as u32 + xx) as usize]);
                }
            }
        }
    }
    let precision = on_object as f64 / region_pixels.max(1) as f64;
    println!(
        "changeoverlay on the large object: regions on {frames_with_regions} of {} frames, \
         {:.1} % of their box pixels on the object",
        big.len(),
        100.0 * precision
    );
    assert!(frames_with_regions as f64 >= 0.8 * big.len() as f64);
    assert!(precision >= 0.5, "{precision}");
    if let Some(out) = std::env::var_os("NOVELTY_DOC_IMAGES") {
        // plugin-docs/changeoverlay.png: the frame where the object is largest, as seen, with
        // the overlay, and as the heat map.
        let best = (0..frames)
            .max_by(|&a, &b| with_large.shares[a].total_cmp(&with_large.shares[b]))
            .unwrap();
        let heat = overlay_pass(&with_large, &large_tum, &model, "mode=heatmap always=true");
        let row: Vec<&[u8]> = vec![&with_large.frames[best], &overlay[best].0, &heat[best].0];
        write_png_row(&row, Path::new(&out));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A few frames of the room, and a model learnt from them.
fn small_model(dir: &Path) -> (PathBuf, Vec<Vec<u8>>) {
    let room = Room::new(7);
    let frames: Vec<Vec<u8>> = world::loop_path(60, 1.0, 0.0, 0.3, 0.0)
        .iter()
        .map(|&p| world::render(&room, p, W, H, None, 1.0).rgb)
        .collect();
    let model = dir.join("small.gng");
    let props = format!(
        "mode=learn model-location=\"{}\" growth=gng lambda=5 max-units=20",
        model.display()
    );
    let r = run_pass(&frames, None, &props);
    assert!(r.error.is_none(), "{:?}", r.error);
    (model, frames)
}

/// Calibrates `model` on `frames`, at the defaults.
fn calibrate(model: &Path, frames: &[Vec<u8>]) {
    let c = run_pass(
        frames,
        None,
        &format!("mode=calibrate model-location=\"{}\"", model.display()),
    );
    assert!(c.error.is_none(), "{:?}", c.error);
}

fn expect_error(r: &PassResult, domain: impl glib::error::ErrorDomain, needles: &[&str]) {
    let (err, message) = r.error.as_ref().expect("an error");
    assert!(err.matches(domain), "{err:?}: {message}");
    for n in needles {
        assert!(message.contains(n), "“{message}” lacks “{n}”");
    }
}

#[test]
fn detect_and_calibrate_need_a_model_that_exists() {
    let dir = scratch_dir();
    let frames = vec![vec![128u8; W * H * 3]; 2];
    let missing = dir.join("none.gng");
    for mode in ["detect", "calibrate", "adapt"] {
        let r = run_pass(
            &frames,
            None,
            &format!(
                "mode={mode} threshold=1 model-location=\"{}\"",
                missing.display()
            ),
        );
        expect_error(
            &r,
            gst::ResourceError::NotFound,
            &["none.gng", "does not exist"],
        );
    }
    let r = run_pass(&frames, None, "mode=detect");
    expect_error(&r, gst::ResourceError::NotFound, &["model-location"]);
    let r = run_pass(&frames, None, "mode=learn");
    expect_error(&r, gst::ResourceError::NotFound, &["model-location"]);
}

#[test]
fn damaged_foreign_and_newer_models_are_refused_at_start() {
    let dir = scratch_dir();
    let (model, frames) = small_model(&dir);
    let good = std::fs::read(&model).unwrap();
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("truncated", good[..good.len() / 2].to_vec(), "truncated"),
        ("empty", Vec::new(), "not a gngmemory model"),
        (
            "foreign",
            b"\x89PNG\r\n\x1a\n....................".to_vec(),
            "not a gngmemory model",
        ),
        (
            "newer",
            {
                let mut b = good.clone();
                b[8..12].copy_from_slice(&9u32.to_le_bytes());
                b
            },
            "newer version",
        ),
        (
            "corrupt",
            {
                let mut b = good.clone();
                let n = b.len();
                b[n / 2] ^= 0x40;
                b
            },
            "corrupt",
        ),
    ];
    for (name, bytes, needle) in cases {
        let path = dir.join(format!("{name}.gng"));
        std::fs::write(&path, bytes).unwrap();
        for mode in ["detect threshold=1", "calibrate", "learn"] {
            let r = run_pass(
                &frames[..2],
                None,
                &format!("mode={mode} model-location=\"{}\"", path.display()),
            );
            expect_error(
                &r,
                gst::StreamError::Format,
                &[needle, path.to_str().unwrap()],
            );
        }
    }
    // The good model still works.
    let r = run_pass(
        &frames[..2],
        None,
        &format!(
            "mode=detect threshold=1 model-location=\"{}\"",
            model.display()
        ),
    );
    assert!(r.error.is_none(), "{:?}", r.error);
    assert!(r.scores.iter().all(Option::is_some));
}

#[test]
fn a_model_learnt_with_other_bins_is_refused() {
    let dir = scratch_dir();
    let (model, frames) = small_model(&dir);
    let props = format!(
        "mode=detect threshold=1 model-location=\"{}\"",
        model.display()
    );
    let r = run_pass_with(&frames[..2], None, "bins=8", &props);
    expect_error(
        &r,
        gst::StreamError::Format,
        &["bins=10", "bins=8", "learn a new model"],
    );
    // So is the strip layout: a model of 12 strips (the default) against whole frames.
    let r = run_pass_with(&frames[..2], None, "columns=1 rows=1", &props);
    expect_error(
        &r,
        gst::StreamError::Format,
        &["columns=12", "columns=1 ", "learn a new model"],
    );
    // And the cells: the same strips cut into 3 rows instead of the model's 5.
    let r = run_pass_with(&frames[..2], None, "rows=3", &props);
    expect_error(
        &r,
        gst::StreamError::Format,
        &["rows=5", "rows=3", "learn a new model"],
    );
    // The normalisation is part of what the model was learnt with ...
    let r = run_pass_with(&frames[..2], None, "normalize=gain", &props);
    expect_error(
        &r,
        gst::StreamError::Format,
        &[
            "normalize=memory",
            "normalize=gain",
            "set colorhist to match",
        ],
    );
    // ... though `none` and `memory` (the default) bin the learnt light alike: either reads a
    // model of the other.
    let r = run_pass_with(&frames[..2], None, "normalize=none", &props);
    assert!(r.error.is_none(), "{:?}", r.error);
    assert_eq!(r.scores.len(), 2);
    // The decimation is not: a model learnt on every pixel detects on every 2nd, as it does
    // on a smaller frame.
    let r = run_pass_with(&frames[..2], None, "subsample=2", &props);
    assert!(r.error.is_none(), "{:?}", r.error);
    assert_eq!(r.scores.len(), 2);
}

#[test]
fn changeoverlay_always_asks_gngmemory_for_every_frames_expected_counts() {
    // Scored by cells, gngmemory makes the expected counts of changed frames only; a heat map
    // of every frame gets them all, by asking upstream.
    let dir = scratch_dir();
    let (model, frames) = small_model(&dir);
    calibrate(&model, &frames);
    let painted = |overlay: &str| -> (usize, usize) {
        let elements = format!(
            "colorhist ! gngmemory mode=detect model-location=\"{}\" ! changeoverlay {overlay}",
            model.display()
        );
        let out = common::run_frames_keeping(&frames, W, H, FPS, &elements, true);
        assert_eq!(out.pixels.len(), frames.len());
        let changed = out.changed().iter().filter(|&&c| c).count();
        let painted = out
            .pixels
            .iter()
            .zip(&frames)
            .filter(|(o, f)| o != f)
            .count();
        (changed, painted)
    };
    let (changed, painted_changed) = painted("mode=heatmap");
    assert_eq!(
        painted_changed, changed,
        "only the changed frames are painted"
    );
    assert!(
        changed < frames.len() / 4,
        "{changed} of the calibration walk changed"
    );
    let (_, painted_always) = painted("mode=heatmap always=true");
    assert_eq!(painted_always, frames.len(), "every frame is shaded");
}

#[test]
fn detect_without_calibration_needs_a_threshold() {
    let dir = scratch_dir();
    let (model, frames) = small_model(&dir);
    let r = run_pass(
        &frames[..2],
        None,
        &format!("mode=detect model-location=\"{}\"", model.display()),
    );
    expect_error(
        &r,
        gst::LibraryError::Settings,
        &["no calibration", "mode=calibrate"],
    );
    // Calibrated, it starts with the automatic threshold.
    calibrate(&model, &frames);
    let r = run_pass(
        &frames,
        None,
        &format!("mode=detect model-location=\"{}\"", model.display()),
    );
    assert!(r.error.is_none(), "{:?}", r.error);
    let s = r.scores[5].as_ref().unwrap();
    assert!(s.threshold > 0.0 && s.score.is_finite());
    // Set by the false-alarm rate asked for, and said so; a fixed threshold and the σ rule are
    // named too, in the meta and in the message.
    assert_eq!(s.threshold_rule, ThresholdSource::FalseAlarmRate);
    for (extra, rule) in [
        ("threshold=1.5", ThresholdSource::Fixed),
        ("false-alarm-rate=0", ThresholdSource::Sigma),
    ] {
        let r = run_pass(
            &frames[..3],
            None,
            &format!(
                "mode=detect model-location=\"{}\" message=all {extra}",
                model.display()
            ),
        );
        assert!(r.error.is_none(), "{:?}", r.error);
        assert_eq!(r.scores[1].as_ref().unwrap().threshold_rule, rule);
        assert_eq!(
            r.messages[1].get::<&str>("threshold-rule").unwrap(),
            rule.nick()
        );
    }
    // The defaults: twelve strips of five cells, scored by cells, each cell's match reported.
    assert_eq!(s.strips.len(), 12 * 5);
    assert_eq!(
        s.worst_strip().map(|k| f64::from(s.strips[k].score)),
        Some(s.score).map(|v| f64::from(v as f32))
    );
    // The expected counts are made for the frames judged changed only, unless asked for.
    for s in r.scores.iter().flatten() {
        let want = if s.changed { 12 * 5 * 1000 } else { 0 };
        assert_eq!(s.expected.len(), want, "changed: {}", s.changed);
    }
    assert!(!s.changed, "the calibration walk itself");
    let r = run_pass(
        &frames,
        None,
        &format!(
            "mode=detect model-location=\"{}\" expected-always=true",
            model.display()
        ),
    );
    assert!(r.error.is_none(), "{:?}", r.error);
    let s = r.scores[5].as_ref().unwrap();
    assert_eq!(s.expected.len(), 12 * 5 * 1000);
    let total: f32 = s.expected.iter().sum();
    assert!(
        (total - (W * H) as f32).abs() < 1.0,
        "expected counts sum to {total}"
    );
    // The message names the worst cell and its match, and the match's shift across and down
    // (cells are numbered row after row of the 12 strips), as the meta has them.
    let r = run_pass(
        &frames[..3],
        None,
        &format!(
            "mode=detect model-location=\"{}\" message=all",
            model.display()
        ),
    );
    assert!(r.error.is_none(), "{:?}", r.error);
    let (m, s) = (&r.messages[1], r.scores[1].as_ref().unwrap());
    let k = m.get::<u32>("strip").unwrap();
    assert_eq!(Some(k as usize), s.worst_strip());
    let j = m.get::<u32>("match-strip").unwrap();
    assert_eq!(j, s.strips[k as usize].strip);
    assert_eq!(
        m.get::<u32>("match-unit").unwrap(),
        s.strips[k as usize].unit
    );
    let (k, j) = (k as i32, j as i32);
    assert_eq!(m.get::<i32>("shift").unwrap(), j % 12 - k % 12);
    assert_eq!(m.get::<i32>("vertical-shift").unwrap(), j / 12 - k / 12);
}

#[test]
fn an_empty_model_location_is_refused_at_start() {
    let frames = vec![vec![128u8; W * H * 3]; 2];
    for mode in ["learn", "detect threshold=1"] {
        let r = run_pass(&frames, None, &format!("mode={mode} model-location=\"\""));
        expect_error(&r, gst::ResourceError::NotFound, &["model-location"]);
        assert!(r.scores.is_empty(), "refused before the first frame");
    }
}

#[test]
fn a_full_memory_merges_warns_once_and_stays_within_its_budget() {
    // Frames of ever new colours, a colour of its own every 8 columns: every one a new place,
    // so the memory grows until its budget (1 MiB, some 600 units here) and then merges.
    let mut rng = common::reference::Rng::new(17);
    let frames: Vec<Vec<u8>> = (0..1500)
        .map(|_| {
            let colours: Vec<[u64; 3]> = (0..W / 8)
                .map(|_| [rng.below(256), rng.below(256), rng.below(256)])
                .collect();
            (0..W * H * 3)
                .map(|i| {
                    let base = colours[(i / 3) % W / 8][i % 3];
                    ((base + rng.below(60)) % 256) as u8
                })
                .collect()
        })
        .collect();
    common::init();
    let dir = scratch_dir();
    let model = dir.join("full.gng");
    let pipeline = common::launch(&format!(
        "appsrc name=src format=time caps=video/x-raw,format=RGB,width={W},height={H},framerate=10/1 \
         ! colorhist ! gngmemory name=memory mode=learn memory-budget=1 model-location=\"{}\" \
         ! fakesink",
        model.display()
    ));
    let src = common::app_src(&pipeline, "src");
    pipeline.set_state(gst::State::Playing).unwrap();
    for (i, rgb) in frames.iter().enumerate() {
        let mut b = gst::Buffer::from_slice(rgb.clone());
        b.get_mut()
            .unwrap()
            .set_pts(gst::ClockTime::from_mseconds(100 * i as u64));
        src.push_buffer(b).unwrap();
    }
    src.end_of_stream().unwrap();
    let bus = pipeline.bus().unwrap();
    let mut warnings = Vec::new();
    for msg in bus.iter_timed(gst::ClockTime::NONE) {
        match msg.view() {
            gst::MessageView::Warning(w) => warnings.push(w.error().message().to_string()),
            gst::MessageView::Error(e) => panic!("{}", e.error()),
            gst::MessageView::Eos(_) => break,
            _ => {}
        }
    }
    let memory = pipeline.by_name("memory").unwrap();
    let bytes = memory.property::<u64>("model-bytes");
    let units = memory.property::<u32>("units");
    pipeline.set_state(gst::State::Null).unwrap();
    assert_eq!(
        warnings.len(),
        1,
        "{warnings:?} ({units} units, {bytes} bytes)"
    );
    assert!(
        warnings[0].contains("memory is full") && warnings[0].contains("memory-budget"),
        "{}",
        warnings[0]
    );
    assert!(bytes <= 1 << 20, "{bytes} bytes");
    assert!(units > 200, "{units} units in 1 MiB");
    let saved = gstnovelty::core::model::load(&model).unwrap();
    assert_eq!(saved.units() as u32, units);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_calibration_without_scores_needs_calibrating_again_for_a_false_alarm_rate() {
    // As a model of format 2 loads: per-unit statistics, no scores kept.
    let dir = scratch_dir();
    let (model, frames) = small_model(&dir);
    calibrate(&model, &frames);
    let m = gstnovelty::core::model::load(&model).unwrap();
    let stats_only = m
        .calibration()
        .iter()
        .map(|c| gstnovelty::core::memory::calibration::UnitCalibration {
            stats: c.stats,
            scores: Vec::new(),
        })
        .collect();
    let old = gstnovelty::core::memory::Memory::from_parts(
        m.histogram,
        m.layout,
        m.gng().clone(),
        m.growth(),
        stats_only,
    );
    gstnovelty::core::model::save(&old, &model).unwrap();
    let detect = |extra: &str| {
        run_pass(
            &frames[..3],
            None,
            &format!("mode=detect model-location=\"{}\" {extra}", model.display()),
        )
    };
    expect_error(
        &detect(""),
        gst::LibraryError::Settings,
        &["no scores", "mode=calibrate", "false-alarm-rate=0"],
    );
    let r = detect("false-alarm-rate=0");
    assert!(r.error.is_none(), "{:?}", r.error);
    assert_eq!(
        r.scores[0].as_ref().unwrap().threshold_rule,
        ThresholdSource::Sigma
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn learn_refuses_an_unwritable_location_at_start() {
    let dir = scratch_dir();
    let frames = vec![vec![128u8; W * H * 3]; 2];
    let blocker = dir.join("a-file");
    std::fs::write(&blocker, b"x").unwrap();
    let path = blocker.join("model.gng");
    let r = run_pass(
        &frames,
        None,
        &format!("mode=learn model-location=\"{}\"", path.display()),
    );
    expect_error(&r, gst::ResourceError::OpenWrite, &["model.gng"]);
    assert!(r.scores.is_empty(), "refused before the first frame");
}

#[test]
fn a_second_writer_is_refused_and_a_killed_saves_temp_file_is_removed() {
    common::init();
    let dir = scratch_dir();
    let model = dir.join("shared.gng");
    let frames = vec![vec![128u8; W * H * 3]; 2];
    // A save cut short by a kill left its temporary file.
    let stale = dir.join(".shared.gng.tmp-4194999");
    std::fs::write(&stale, b"half a model").unwrap();
    let first = common::launch(&format!(
        "appsrc name=src format=time caps=video/x-raw,format=RGB,width={W},height={H},framerate=10/1 \
         ! colorhist ! gngmemory mode=learn model-location=\"{}\" ! fakesink",
        model.display()
    ));
    first.set_state(gst::State::Paused).unwrap();
    assert!(
        !stale.exists(),
        "the first writer removes the stale temporary file"
    );
    for mode in ["learn", "calibrate"] {
        let r = run_pass(
            &frames,
            None,
            &format!("mode={mode} model-location=\"{}\"", model.display()),
        );
        expect_error(
            &r,
            gst::ResourceError::Busy,
            &[
                "shared.gng",
                &format!("being written by process {}", std::process::id()),
                "choose another model-location",
            ],
        );
        assert!(r.scores.is_empty(), "refused before the first frame");
    }
    first.set_state(gst::State::Null).unwrap();
    // Once the first has stopped, the lock is free.
    let r = run_pass(
        &frames,
        None,
        &format!("mode=learn model-location=\"{}\"", model.display()),
    );
    assert!(r.error.is_none(), "{:?}", r.error);
    // A directory is refused at start too.
    let r = run_pass(
        &frames,
        None,
        &format!("mode=learn model-location=\"{}\"", dir.display()),
    );
    expect_error(&r, gst::ResourceError::OpenWrite, &["is a directory"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_failed_save_keeps_the_previous_model() {
    let dir = scratch_dir();
    let (model, frames) = small_model(&dir);
    let before = std::fs::read(&model).unwrap();
    // The temporary file the save writes first cannot be created: a directory is in its way.
    common::init();
    let pipeline = common::launch(&format!(
        "appsrc name=src format=time caps=video/x-raw,format=RGB,width={W},height={H},framerate=10/1 \
         ! colorhist ! gngmemory mode=learn model-location=\"{}\" ! fakesink",
        model.display()
    ));
    let src = common::app_src(&pipeline, "src");
    pipeline.set_state(gst::State::Playing).unwrap();
    let tmp = dir.join(format!(".small.gng.tmp-{}", std::process::id()));
    std::fs::create_dir_all(tmp.join("blocked")).unwrap();
    for (i, rgb) in frames.iter().enumerate() {
        let mut b = gst::Buffer::from_slice(rgb.clone());
        b.get_mut()
            .unwrap()
            .set_pts(gst::ClockTime::from_mseconds(100 * i as u64));
        src.push_buffer(b).unwrap();
    }
    src.end_of_stream().unwrap();
    let bus = pipeline.bus().unwrap();
    let msg = bus
        .timed_pop_filtered(
            gst::ClockTime::from_seconds(30),
            &[gst::MessageType::Error, gst::MessageType::Eos],
        )
        .unwrap();
    pipeline.set_state(gst::State::Null).unwrap();
    let gst::MessageView::Error(err) = msg.view() else {
        panic!("the save should fail, got {msg:?}")
    };
    assert!(err.error().matches(gst::ResourceError::Write), "{err:?}");
    assert!(
        err.error().message().contains("previous model"),
        "{}",
        err.error().message()
    );
    assert_eq!(
        std::fs::read(&model).unwrap(),
        before,
        "the previous model changed"
    );
    assert!(gstnovelty::core::model::load(&model).is_ok());
}

#[test]
fn no_histogram_meta_says_to_put_colorhist_upstream() {
    common::init();
    let mut h = gst_check::Harness::new_parse(
        "gngmemory mode=learn model-location=/tmp/novelty-unused.gng",
    );
    h.set_src_caps_str("video/x-raw,format=RGB,width=4,height=4,framerate=10/1");
    let bus = gst::Bus::new();
    h.element().unwrap().set_bus(Some(&bus));
    let mut b = gst::Buffer::with_size(48).unwrap();
    b.get_mut().unwrap().set_pts(gst::ClockTime::ZERO);
    assert_eq!(h.push(b), Err(gst::FlowError::Error));
    let msg = bus
        .pop_filtered(&[gst::MessageType::Error])
        .expect("an error");
    let gst::MessageView::Error(err) = msg.view() else {
        unreachable!()
    };
    assert!(
        err.error().message().contains("put colorhist upstream"),
        "{}",
        err.error().message()
    );
}

#[test]
fn absurd_pose_metas_are_refused_with_a_warning_and_learning_goes_on() {
    // Poses an application might forge: finite but absurd, or NaN. Each such frame is learnt
    // without its pose, and the bus says so once.
    common::init();
    let dir = scratch_dir();
    let model = dir.join("forged.gng");
    let (mut h, bus) = harness(&format!(
        "mode=learn model-location=\"{}\"",
        model.display()
    ));
    let room = Room::new(5);
    let good = PoseMeta {
        x: 0.5,
        y: 0.0,
        z: 0.0,
        qx: 0.0,
        qy: 0.0,
        qz: 0.0,
        qw: 1.0,
        interpolated: false,
        zoom: 1.0,
    };
    let poses = [
        PoseMeta { x: 1e38, ..good },
        PoseMeta {
            qx: 1e200,
            qw: 0.0,
            ..good
        },
        PoseMeta { x: 3e18, ..good },
        PoseMeta {
            y: f64::NAN,
            ..good
        },
        good,
        PoseMeta { x: 0.52, ..good },
    ];
    for (i, pose) in poses.iter().enumerate() {
        let camera = CameraPose {
            x: pose.x.clamp(-1.0, 1.0),
            y: 0.0,
            heading: 0.02 * i as f64,
        };
        let rgb = world::render(&room, camera, W, H, None, 1.0).rgb;
        let mut b = gst::Buffer::from_slice(rgb);
        let bm = b.get_mut().unwrap();
        bm.set_pts(gst::ClockTime::from_mseconds(100 * i as u64));
        pose.add(bm).unwrap();
        assert_eq!(h.push(b), Ok(gst::FlowSuccess::Ok), "frame {i}");
        h.pull().unwrap();
    }
    let memory = h.element().unwrap();
    let memory = memory
        .downcast_ref::<gst::Bin>()
        .and_then(|bin| {
            bin.iterate_elements()
                .find(|e| e.factory().unwrap().name() == "gngmemory")
        })
        .unwrap();
    assert_eq!(memory.property::<u64>("frames-learned"), 6);
    let warnings: Vec<String> =
        std::iter::from_fn(|| bus.pop_filtered(&[gst::MessageType::Warning]))
            .map(|m| match m.view() {
                gst::MessageView::Warning(w) => w.error().message().to_string(),
                _ => unreachable!(),
            })
            .collect();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("Refusing a pose meta") && warnings[0].contains("position x is 1e38"),
        "{}",
        warnings[0]
    );
    assert!(bus.pop_filtered(&[gst::MessageType::Error]).is_none());
    drop(h);
    let saved = gstnovelty::core::model::load(&model).unwrap();
    assert!(saved.units() >= 2, "{} units", saved.units());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn frames_with_and_without_pose_can_be_mixed() {
    // The sidecar covers the first half of the walk only: the rest has no pose meta.
    let dir = scratch_dir();
    let room = Room::new(3);
    let path = world::loop_path(80, 1.0, 0.0, 0.3, 0.0);
    let frames: Vec<Vec<u8>> = path
        .iter()
        .map(|&p| world::render(&room, p, W, H, None, 1.0).rgb)
        .collect();
    let sidecar = dir.join("half.tum");
    std::fs::write(&sidecar, world::tum_sidecar(&path[..40], FPS, 0.0, 0.0, 1)).unwrap();
    let model = dir.join("mixed.gng");
    let at = |mode: &str| {
        format!(
            "mode={mode} model-location=\"{}\" growth=gng lambda=5 message=all",
            model.display()
        )
    };
    let learnt = run_pass(&frames, Some(&sidecar), &at("learn"));
    assert!(learnt.error.is_none(), "{:?}", learnt.error);
    let calibrated = run_pass(&frames, Some(&sidecar), &at("calibrate"));
    assert!(calibrated.error.is_none(), "{:?}", calibrated.error);
    let detected = run_pass(&frames, Some(&sidecar), &at("detect"));
    assert_eq!(scores(&detected).len(), 80);
    let with_pose = detected
        .messages
        .iter()
        .filter(|m| m.get::<bool>("has-pose").unwrap())
        .count();
    assert_eq!(with_pose, 40, "the first half has poses, the second none");
    assert!(!detected.messages[60].has_field("x"));
}

#[test]
fn checkpoints_save_the_model_while_learning() {
    common::init();
    let dir = scratch_dir();
    let model = dir.join("checkpointed.gng");
    let room = Room::new(5);
    let pipeline = common::launch(&format!(
        "appsrc name=src format=time caps=video/x-raw,format=RGB,width={W},height={H},framerate=10/1 \
         ! colorhist ! gngmemory name=memory mode=learn lambda=5 checkpoint-interval=1000000000 \
         model-location=\"{}\" ! appsink name=sink sync=false",
        model.display()
    ));
    let src = common::app_src(&pipeline, "src");
    let sink = common::app_sink(&pipeline, "sink");
    pipeline.set_state(gst::State::Playing).unwrap();
    for (i, &p) in world::loop_path(25, 1.0, 0.0, 0.3, 0.0).iter().enumerate() {
        let mut b = gst::Buffer::from_slice(world::render(&room, p, W, H, None, 1.0).rgb);
        b.get_mut()
            .unwrap()
            .set_pts(gst::ClockTime::from_mseconds(100 * i as u64));
        src.push_buffer(b).unwrap();
        sink.pull_sample().unwrap();
    }
    // 2.4 s of stream, no EOS yet: checkpoints at 1 s and 2 s have written the model.
    let saved = gstnovelty::core::model::load(&model).expect("a checkpointed model");
    assert_eq!(saved.gng().inputs(), 21, "saved at the frame of 2.0 s");
    let memory = pipeline.by_name("memory").unwrap();
    assert_eq!(memory.property::<u64>("frames-learned"), 25);
    assert!(memory.property::<u32>("units") >= 2);
    pipeline.set_state(gst::State::Null).unwrap();
    // Stopping without EOS saves what was learnt since.
    assert_eq!(
        gstnovelty::core::model::load(&model)
            .unwrap()
            .gng()
            .inputs(),
        25
    );
}

/// An output frame's pixels and its region-of-interest boxes (x, y, width, height).
type OverlaidFrame = (Vec<u8>, Vec<(u32, u32, u32, u32)>);

/// A pass through `posesidecar ! colorhist ! gngmemory mode=detect ! changeoverlay PROPS`:
/// each output frame's pixels and ROI boxes.
fn overlay_pass(pass: &Pass, sidecar: &Path, model: &Path, overlay: &str) -> Vec<OverlaidFrame> {
    let pipeline = common::launch(&format!(
        "appsrc name=src format=time caps=video/x-raw,format=RGB,width={W},height={H},framerate=10/1 \
         ! posesidecar location=\"{}\" ! colorhist columns=1 rows=1 ! gngmemory mode=detect \
         scoring=paper model-location=\"{}\" ! changeoverlay {overlay} ! appsink name=sink sync=false",
        sidecar.display(),
        model.display()
    ));
    let src = common::app_src(&pipeline, "src");
    let sink = common::app_sink(&pipeline, "sink");
    pipeline.set_state(gst::State::Playing).unwrap();
    for (i, rgb) in pass.frames.iter().enumerate() {
        let mut buffer = gst::Buffer::from_slice(rgb.clone());
        buffer
            .get_mut()
            .unwrap()
            .set_pts(gst::ClockTime::from_nseconds((i as f64 / FPS * 1e9) as u64));
        src.push_buffer(buffer).unwrap();
    }
    src.end_of_stream().unwrap();
    let mut out = Vec::new();
    while let Ok(sample) = sink.pull_sample() {
        let b = sample.buffer().unwrap();
        let rois = b
            .iter_meta::<gst_video::VideoRegionOfInterestMeta>()
            .map(|m| m.rect())
            .collect();
        out.push((b.map_readable().unwrap().to_vec(), rois));
    }
    pipeline.set_state(gst::State::Null).unwrap();
    out
}

/// Frames side by side, scaled ×4, as one PNG (through pngenc).
fn write_png_row(frames: &[&[u8]], path: &Path) {
    let n = frames.len();
    let mut row = vec![0u8; W * n * H * 3];
    for (k, f) in frames.iter().enumerate() {
        for y in 0..H {
            let dst = (y * W * n + k * W) * 3;
            row[dst..dst + W * 3].copy_from_slice(&f[y * W * 3..(y + 1) * W * 3]);
        }
    }
    let pipeline = common::launch(&format!(
        "appsrc name=src format=time caps=video/x-raw,format=RGB,width={},height={H},framerate=1/1 \
         ! videoscale method=nearest-neighbour ! video/x-raw,width={},height={} ! videoconvert \
         ! pngenc ! filesink location=\"{}\"",
        W * n,
        W * n * 4,
        H * 4,
        path.display()
    ));
    let src = common::app_src(&pipeline, "src");
    pipeline.set_state(gst::State::Playing).unwrap();
    let mut b = gst::Buffer::from_slice(row);
    b.get_mut().unwrap().set_pts(gst::ClockTime::ZERO);
    src.push_buffer(b).unwrap();
    src.end_of_stream().unwrap();
    let _ = pipeline
        .bus()
        .unwrap()
        .timed_pop_filtered(gst::ClockTime::from_seconds(10), &[gst::MessageType::Eos]);
    pipeline.set_state(gst::State::Null).unwrap();
}

#[test]
fn the_alarm_needs_min_frames_of_the_last_window() {
    // An absolute threshold between the room's own frames and a frame of one flat colour, so
    // that which frames are changed is known; the alarm must follow the k-of-n rule exactly.
    let dir = scratch_dir();
    let (model, frames) = small_model(&dir);
    let flat = vec![30u8; W * H * 3];
    let pattern = [
        false, true, true, false, true, true, true, false, false, false, false, true, true,
    ];
    let input: Vec<Vec<u8>> = pattern
        .iter()
        .enumerate()
        .map(|(i, &c)| if c { flat.clone() } else { frames[i].clone() })
        .collect();
    let props = |threshold: f64| {
        format!(
            "mode=detect model-location=\"{}\" threshold={threshold} window=4 min-frames=3",
            model.display()
        )
    };
    // First the scores, to put the threshold between the two kinds of frame.
    let probe = run_pass(&input, None, &props(1e9));
    let s = scores(&probe);
    let low = (0..pattern.len())
        .filter(|&i| !pattern[i])
        .map(|i| s[i])
        .fold(0.0, f64::max);
    let high = (0..pattern.len())
        .filter(|&i| pattern[i])
        .map(|i| s[i])
        .fold(f64::INFINITY, f64::min);
    assert!(
        high > low,
        "flat frames {high} must score above the room's {low}"
    );
    let r = run_pass(&input, None, &props((low + high) / 2.0));
    let got: Vec<(bool, bool)> = r
        .scores
        .iter()
        .map(|s| {
            let s = s.as_ref().unwrap();
            (s.changed, s.alarm)
        })
        .collect();
    for (i, &(changed, alarm)) in got.iter().enumerate() {
        assert_eq!(changed, pattern[i], "frame {i} changed");
        let recent = pattern[i.saturating_sub(3)..=i]
            .iter()
            .filter(|&&c| c)
            .count();
        assert_eq!(
            alarm,
            recent >= 3,
            "frame {i}: {recent} of the last 4 changed"
        );
    }
    // The alarm frames of this pattern: 4 to 7, none for the last two changed frames.
    let alarms: Vec<usize> = (0..got.len()).filter(|&i| got[i].1).collect();
    assert_eq!(alarms, [4, 5, 6, 7]);
    // Messages carry it.
    let r = run_pass(
        &input,
        None,
        &format!("{} message=all", props((low + high) / 2.0)),
    );
    let flags: Vec<bool> = r
        .messages
        .iter()
        .map(|m| m.get::<bool>("alarm").unwrap())
        .collect();
    assert_eq!(flags, got.iter().map(|g| g.1).collect::<Vec<_>>());
    // message=alarms posts for the frames in alarm only.
    let r = run_pass(
        &input,
        None,
        &format!("{} message=alarms", props((low + high) / 2.0)),
    );
    let stamps: Vec<u64> = r
        .messages
        .iter()
        .map(|m| m.get::<u64>("timestamp").unwrap())
        .collect();
    let expected: Vec<u64> = alarms
        .iter()
        .map(|&i| (i as f64 / FPS * 1e9) as u64)
        .collect();
    assert_eq!(stamps, expected);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Pushes `camera`'s view of `room` with its pose (optical axes, as TUM gives them) through the
/// harness and pulls the frame.
fn push_posed(h: &mut gst_check::Harness, room: &Room, camera: CameraPose, i: u64) -> gst::Buffer {
    let rgb = world::render(room, camera, W, H, None, 1.0).rgb;
    let [qx, qy, qz, qw] = world::optical_orientation(camera.heading);
    let mut b = gst::Buffer::from_slice(rgb);
    let bm = b.get_mut().unwrap();
    bm.set_pts(gst::ClockTime::from_mseconds(100 * i));
    PoseMeta {
        x: camera.x,
        y: camera.y,
        z: world::EYE_HEIGHT,
        qx,
        qy,
        qz,
        qw,
        interpolated: false,
        zoom: 1.0,
    }
    .add(bm)
    .unwrap();
    assert_eq!(h.push(b), Ok(gst::FlowSuccess::Ok), "frame {i}");
    h.pull().unwrap()
}

fn harness(props: &str) -> (gst_check::Harness, gst::Bus) {
    let mut h = gst_check::Harness::new_parse(&format!("colorhist ! gngmemory {props}"));
    h.set_src_caps_str(&format!(
        "video/x-raw,format=RGB,width={W},height={H},framerate=10/1"
    ));
    let bus = gst::Bus::new();
    h.element().unwrap().set_bus(Some(&bus));
    (h, bus)
}

#[test]
fn a_view_the_memory_never_saw_is_unexplored_not_changed() {
    // A memory of one wall, looked at from along a short track; then the same track looking
    // at the wall, and turned round to the wall behind, which no learnt view saw.
    common::init();
    let dir = scratch_dir();
    let model = dir.join("one-wall.gng");
    let room = Room::new(7);
    let track = |i: u64| CameraPose {
        x: -0.3 + 0.02 * (i % 30) as f64,
        y: 0.0,
        heading: std::f64::consts::FRAC_PI_2,
    };
    {
        let (mut h, _bus) = harness(&format!(
            "mode=learn model-location=\"{}\"",
            model.display()
        ));
        for i in 0..60 {
            push_posed(&mut h, &room, track(i), i);
        }
    }
    let (mut h, bus) = harness(&format!(
        "mode=detect model-location=\"{}\" threshold=2 message=all ! changeevents",
        model.display()
    ));
    let mut judged = Vec::new();
    for i in 0..20 {
        let mut camera = track(i);
        if i >= 10 {
            camera.heading = -std::f64::consts::FRAC_PI_2;
        }
        let out = push_posed(&mut h, &room, camera, i);
        judged.push(ScoreMeta::read(&out).unwrap().expect("a score meta"));
    }
    let messages: Vec<gst::Structure> =
        std::iter::from_fn(|| bus.pop_filtered(&[gst::MessageType::Element]))
            .filter_map(|m| m.structure().map(|s| s.to_owned()))
            .collect();
    // changeevents makes no event of frames in no alarm.
    assert!(
        messages.iter().all(|s| s.name() != "novelty-event"),
        "{messages:?}"
    );
    let messages: Vec<&gst::Structure> =
        messages.iter().filter(|s| s.name() == "novelty").collect();
    assert_eq!(messages.len(), 20);
    for (i, (s, m)) in judged.iter().zip(&messages).enumerate() {
        let state = m.get::<&str>("state").unwrap();
        let explored = m.get::<f64>("explored").unwrap();
        assert_eq!(state, s.state.nick(), "frame {i}");
        assert_eq!(explored, s.explored, "frame {i}");
        if i < 10 {
            // Where the learning looked: judged, and on the wall it knows, unchanged.
            assert_eq!(state, "unchanged", "frame {i}: {s:?}");
            assert!(s.explored >= 0.9, "frame {i}: explored {}", s.explored);
        } else {
            // Turned round: a wall no learnt view saw, whose cells match nothing the memory
            // holds, yet neither changed nor in alarm; each cell's coverage is in the meta.
            let worst = s.strips.iter().map(|m| m.score).fold(0.0, f32::max);
            assert!(
                f64::from(worst) > s.threshold,
                "frame {i}: cells score {worst}"
            );
            assert_eq!(state, "unexplored", "frame {i}: {s:?}");
            assert!(s.explored < 0.25, "frame {i}: explored {}", s.explored);
            assert!(!s.changed && !s.alarm, "frame {i}: {s:?}");
            assert_eq!(s.coverage.len(), s.strips.len());
            assert!(s.coverage.iter().all(|&c| c < 1.0), "{:?}", s.coverage);
        }
    }
    drop(h);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_ptz_camera_zoomed_in_is_judged_on_the_cells_it_shows() {
    // posesidecar's `ptz` log through the chain: a wide sweep learnt, then the camera zoomed
    // in twice where it swept. The zoomed frames show columns 3–8 of row 2 of the 12 × 5
    // grid (colorhist's zoomed frames): judged there, all explored, unchanged; the cells
    // out of view are unexplored in the meta's coverage.
    common::init();
    let dir = scratch_dir();
    let model = dir.join("ptz.gng");
    let room = Room::new(7);
    let hfov = 60.0;
    let run = |log: &str, frames: &[(f64, f64)], props: &str| -> (Vec<ScoreMeta>, u32) {
        let path = dir.join(format!("{}.csv", frames.len()));
        std::fs::write(&path, log).unwrap();
        let mut h = gst_check::Harness::new_parse(&format!(
            "posesidecar location=\"{}\" ! colorhist ! gngmemory name=memory {props} \
             model-location=\"{}\"",
            path.display(),
            model.display()
        ));
        h.set_src_caps_str(&format!(
            "video/x-raw,format=RGB,width={W},height={H},framerate=10/1"
        ));
        let mut out = Vec::new();
        for (i, &(pan, zoom)) in frames.iter().enumerate() {
            let view = world::PtzView {
                pan,
                tilt: 0.0,
                hfov: 2.0
                    * ((hfov / 2.0f64).to_radians().tan() / zoom)
                        .atan()
                        .to_degrees(),
            };
            let exposure = world::Exposure::lit(1.0);
            let rgb = world::render_ptz(&room, view, W, H, &[], exposure).rgb;
            let mut b = gst::Buffer::from_slice(rgb);
            b.get_mut()
                .unwrap()
                .set_pts(gst::ClockTime::from_mseconds(100 * i as u64));
            let pulled = h.push_and_pull(b).unwrap();
            if let Some(s) = ScoreMeta::read(&pulled).unwrap() {
                out.push(s);
            }
        }
        let bin = h.element().unwrap().downcast::<gst::Bin>().unwrap();
        let units = bin.by_name("memory").unwrap().property::<u32>("units");
        (out, units)
    };
    let log = |frames: &[(f64, f64)]| {
        let mut text = String::from("time,pan,tilt,zoom\n");
        for (i, (pan, zoom)) in frames.iter().enumerate() {
            text.push_str(&format!("{:.1},{pan},0,{zoom}\n", i as f64 / 10.0));
        }
        text
    };
    let sweep: Vec<(f64, f64)> = (0..120).map(|i| (f64::from(i), 1.0)).collect();
    let zoomed: Vec<(f64, f64)> = (0..20).map(|i| (40.0 + f64::from(i), 2.0)).collect();
    // Zoomed frames alone teach a new memory nothing: a unit holds every cell.
    let (_, units) = run(&log(&zoomed), &zoomed, "mode=learn");
    assert_eq!(units, 0, "zoomed frames learnt");
    let (_, units) = run(&log(&sweep), &sweep, "mode=learn");
    assert!(units > 0);
    let (judged, _) = run(&log(&zoomed), &zoomed, "mode=detect threshold=2");
    assert_eq!(judged.len(), 20);
    for (i, s) in judged.iter().enumerate() {
        assert_eq!(s.state.nick(), "unchanged", "frame {i}: {s:?}");
        assert_eq!(s.explored, 1.0, "frame {i}");
        assert_eq!(s.coverage.len(), 60, "frame {i}");
        for (k, &c) in s.coverage.iter().enumerate() {
            let in_view = k / 12 == 2 && (3..9).contains(&(k % 12));
            assert_eq!(c == 1.0, in_view, "frame {i}, cell {k}: {c}");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
