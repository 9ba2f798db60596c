// SPDX-License-Identifier: MPL-2.0
// Before and after: gngmemory keeps a thumbnail of what each unit saw (in the model), puts the
// matched unit's on frames judged changed (GstNoveltyReferenceMeta), and changeevents writes
// it beside each event's snapshot. A model without thumbnails (thumbnails=false, or a model
// of an earlier build) still detects, and its events simply have no reference.

mod common;

use std::path::{Path, PathBuf};

use gst::prelude::*;
use gstnovelty::meta::{ReferenceMeta, ScoreMeta};

fn dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("novelty-ref-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `videotestsrc pattern=PATTERN` (RGB 160×120) through `elements` to EOS; the buffers
/// out, with their metas.
fn run(pattern: &str, frames: u32, elements: &str) -> Vec<gst::Buffer> {
    common::init();
    let pipeline = common::launch(&format!(
        "videotestsrc pattern={pattern} num-buffers={frames} \
         ! video/x-raw,format=RGB,width=160,height=120,framerate=10/1 ! {elements} \
         ! appsink name=sink sync=false"
    ));
    let sink = common::app_sink(&pipeline, "sink");
    pipeline.set_state(gst::State::Playing).unwrap();
    let mut out = Vec::new();
    while let Ok(sample) = sink.pull_sample() {
        out.push(sample.buffer_owned().unwrap());
    }
    let bus = pipeline.bus().unwrap();
    while let Some(msg) = bus.pop() {
        if let gst::MessageView::Error(e) = msg.view() {
            panic!("{}: {:?}", e.error(), e.debug());
        }
    }
    pipeline.set_state(gst::State::Null).unwrap();
    out
}

fn learn(model: &Path, props: &str) {
    for (mode, pattern) in [("learn", "smpte"), ("calibrate", "smpte")] {
        run(
            pattern,
            40,
            &format!(
                "colorhist ! gngmemory mode={mode} model-location=\"{}\" {props}",
                model.display()
            ),
        );
    }
}

/// Detects the ball against `model` with changeoverlay and changeevents (journal and
/// snapshots in `d`): the buffers out, the journal's last line, the snapshot directory.
/// The ball detected on a model of the bars, with events and snapshots. The whole view
/// changes, which is a tampering by default (no snapshot); these tests are of a change
/// event's snapshot and reference, so tamper events are off.
fn detect_events(d: &Path, model: &Path) -> (Vec<gst::Buffer>, serde_json::Value, PathBuf) {
    let snaps = d.join("snaps");
    let journal = d.join("events.jsonl");
    let out = run(
        "ball",
        30,
        &format!(
            "colorhist ! gngmemory mode=detect model-location=\"{}\" ! changeoverlay \
             ! changeevents location=\"{}\" snapshot-dir=\"{}\" tamper-share=0",
            model.display(),
            journal.display(),
            snaps.display()
        ),
    );
    let text = std::fs::read_to_string(&journal).unwrap();
    let end = serde_json::from_str(text.lines().last().expect("an event")).unwrap();
    (out, end, snaps)
}

fn version(model: &Path) -> u32 {
    let b = std::fs::read(model).unwrap();
    u32::from_le_bytes(b[8..12].try_into().unwrap())
}

#[test]
fn units_keep_a_thumbnail_in_the_model_and_changed_frames_carry_their_units() {
    let d = dir("thumbs");
    let model = d.join("m.gng");
    learn(&model, "");
    // Every model is written as format 6 (core::model's tests read 3 to 5).
    assert_eq!(version(&model), 6, "a model is version 6");
    let memory = gstnovelty::core::model::load(&model).unwrap();
    let thumbs = memory.thumbnails();
    assert!(thumbs.count() > 0 && thumbs.count() <= memory.units());
    for t in thumbs.slots().iter().flatten() {
        let img = image::load_from_memory(&t.jpeg).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (160, 120));
    }
    // A frame judged changed carries the thumbnail of the unit it matched; others none.
    let out = run(
        "ball",
        20,
        &format!(
            "colorhist ! gngmemory mode=detect model-location=\"{}\"",
            model.display()
        ),
    );
    let mut references = 0;
    for b in &out {
        let score = ScoreMeta::read(b).unwrap().unwrap();
        let reference = ReferenceMeta::read(b).unwrap();
        match reference {
            Some(r) => {
                assert!(score.changed);
                assert_eq!(r.unit, score.unit);
                let t = thumbs.get(r.unit as usize).expect("the unit's thumbnail");
                assert_eq!(&r.jpeg[..], &t.jpeg[..]);
                references += 1;
            }
            None => assert!(
                !score.changed || thumbs.get(score.unit as usize).is_none(),
                "a changed frame whose unit has a thumbnail carries it"
            ),
        }
    }
    assert!(
        references > 0,
        "the ball is no SMPTE bars: frames judged changed"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn an_event_has_its_snapshot_and_the_memory_s_reference_beside_it() {
    let d = dir("event");
    let model = d.join("m.gng");
    learn(&model, "");
    let (_, end, _) = detect_events(&d, &model);
    assert_eq!(end["type"], "end");
    let snapshot = image::open(end["snapshot"].as_str().unwrap()).unwrap();
    assert_eq!((snapshot.width(), snapshot.height()), (160, 120));
    let reference_path = end["reference"].as_str().expect("a reference");
    assert!(reference_path.ends_with("-reference.jpg"));
    // The reference is the thumbnail of the unit matched at the peak, as the model has it.
    let memory = gstnovelty::core::model::load(&model).unwrap();
    let unit = end["peak_unit"].as_u64().unwrap() as usize;
    let bytes = std::fs::read(reference_path).unwrap();
    assert_eq!(&bytes[..], &memory.thumbnails().get(unit).unwrap().jpeg[..]);
    image::load_from_memory(&bytes).unwrap();
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn an_event_s_snapshot_is_the_frame_unpainted_with_its_regions_outlined() {
    let d = dir("clean");
    let model = d.join("m.gng");
    learn(&model, "");
    let (painted, end, _) = detect_events(&d, &model);
    let peak = end["peak"]["timestamp"].as_u64().unwrap();
    let at_peak = |buffers: &[gst::Buffer]| {
        let b = buffers
            .iter()
            .find(|b| b.pts().map(|t| t.nseconds()) == Some(peak))
            .expect("the peak frame");
        let map = b.map_readable().unwrap();
        image::RgbImage::from_raw(160, 120, map.to_vec()).unwrap()
    };
    let painted = at_peak(&painted);
    let camera = at_peak(&run("ball", 30, "identity"));
    let snapshot = image::open(end["snapshot"].as_str().unwrap())
        .unwrap()
        .to_rgb8();
    // Inside the peak's regions, off their 2-pixel outlines: the camera's pixels (JPEG's
    // loss aside), not changeoverlay's green.
    let mut inside = Vec::new();
    for r in end["peak_regions"].as_array().unwrap() {
        let v = |k: &str| r[k].as_u64().unwrap() as u32;
        let (x, y, w, h) = (v("x"), v("y"), v("width"), v("height"));
        for py in y + 3..(y + h).saturating_sub(3) {
            for px in x + 3..(x + w).saturating_sub(3) {
                inside.push((px, py));
            }
        }
    }
    assert!(
        inside.len() > 20,
        "regions with an inside: {}",
        end["peak_regions"]
    );
    let mean_diff = |a: &image::RgbImage, b: &image::RgbImage| {
        let sum: u32 = inside
            .iter()
            .flat_map(|&(x, y)| {
                let (p, q) = (a.get_pixel(x, y).0, b.get_pixel(x, y).0);
                (0..3).map(move |c| u32::from(p[c].abs_diff(q[c])))
            })
            .sum();
        f64::from(sum) / (3 * inside.len()) as f64
    };
    let (to_camera, to_painted) = (
        mean_diff(&snapshot, &camera),
        mean_diff(&snapshot, &painted),
    );
    println!(
        "inside the regions ({} pixels) the snapshot is {to_camera:.1} from the camera's frame, \
         {to_painted:.1} from the painted one",
        inside.len()
    );
    assert!(
        mean_diff(&painted, &camera) > 30.0,
        "changeoverlay painted the regions"
    );
    assert!(
        to_camera < 6.0 && to_painted > 30.0,
        "inside the regions the snapshot is {to_camera:.1} from the camera's frame, \
         {to_painted:.1} from the painted one"
    );
    // The outline is drawn: the regions' top-left corners are red.
    for r in end["peak_regions"].as_array().unwrap() {
        let p = snapshot.get_pixel(
            r["x"].as_u64().unwrap() as u32,
            r["y"].as_u64().unwrap() as u32,
        );
        assert!(p[0] > 180 && p[1] < 90 && p[2] < 90, "outline {p:?}");
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_model_without_thumbnails_still_works_and_its_events_have_no_reference() {
    let d = dir("none");
    let model = d.join("m.gng");
    learn(&model, "thumbnails=false");
    assert_eq!(version(&model), 6, "without thumbnails: still format 6");
    let memory = gstnovelty::core::model::load(&model).unwrap();
    assert!(memory.thumbnails().is_empty());
    let (out, end, snaps) = detect_events(&d, &model);
    assert!(
        out.iter()
            .all(|b| ReferenceMeta::read(b).unwrap().is_none())
    );
    assert!(
        out.iter()
            .any(|b| ScoreMeta::read(b).unwrap().unwrap().changed)
    );
    assert_eq!(end["type"], "end");
    assert!(end["reference"].is_null());
    assert!(Path::new(end["snapshot"].as_str().unwrap()).exists());
    let files: Vec<_> = std::fs::read_dir(&snaps).unwrap().flatten().collect();
    assert_eq!(files.len(), 1, "the snapshot alone");
    std::fs::remove_dir_all(&d).unwrap();
}
