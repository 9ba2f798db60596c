// SPDX-License-Identifier: MPL-2.0
// changeevents: the alarm of score metas in, novelty-event messages and JSON lines out; one
// event per incident, new → update → end, split when too long, ended at end of stream; the
// regions, pose and units it gathers; a journal that cannot be written.

mod common;

use common::events::{Frame, H, W, alarm, buffer, events, events_with, incident, quiet};
use gst::prelude::*;

fn kinds(events: &[gst::Structure]) -> Vec<(String, String)> {
    events
        .iter()
        .map(|s| {
            (
                s.get::<String>("type").unwrap(),
                s.get::<String>("id").unwrap(),
            )
        })
        .collect()
}

#[test]
fn one_incident_is_one_event_with_new_updates_and_end_in_order() {
    let ev = events("camera=hall", &incident());
    let k = kinds(&ev);
    assert_eq!(k.first().unwrap().0, "new", "{k:?}");
    assert_eq!(k.last().unwrap().0, "end", "{k:?}");
    assert!(
        k[1..k.len() - 1].iter().all(|(t, _)| t == "update"),
        "{k:?}"
    );
    assert!(k.len() >= 3, "updates while the regions grow: {k:?}");
    let id = &k[0].1;
    assert!(k.iter().all(|(_, i)| i == id), "one id: {k:?}");
    assert!(id.starts_with("hall-"), "{id}");

    let end = ev.last().unwrap();
    let ms = |f: &str| end.get::<u64>(f).unwrap() / 1_000_000;
    assert_eq!(ms("start-timestamp"), 2000);
    assert_eq!(ms("peak-timestamp"), 3500);
    assert_eq!(ms("end-timestamp"), 4900, "the last frame in alarm");
    assert_eq!(ms("start-running-time"), 2000);
    assert_eq!(ms("end-stream-time"), 4900);
    assert_eq!(end.get::<f64>("peak-score").unwrap(), 9.0);
    assert_eq!(end.get::<u64>("frames").unwrap(), 30);
    assert_eq!(end.get::<u32>("peak-unit").unwrap(), 35 % 3);
    let units: Vec<u32> = end
        .get::<gst::Array>("units")
        .unwrap()
        .iter()
        .map(|v| v.get::<u32>().unwrap())
        .collect();
    assert_eq!(units, vec![2, 0, 1]);
    let region = end.get::<gst::Structure>("region").unwrap();
    let r = |s: &gst::Structure, f: &str| s.get::<u32>(f).unwrap();
    assert_eq!(
        (
            r(&region, "x"),
            r(&region, "y"),
            r(&region, "width"),
            r(&region, "height")
        ),
        (0, 10, 29 + 8, 6),
        "the union of the regions that moved right"
    );
    let pose = end.get::<gst::Structure>("peak-pose").unwrap();
    assert_eq!(pose.get::<f64>("x").unwrap(), f64::from(35 % 3));
    // Before the end, the end is unknown.
    assert_eq!(ev[0].get::<u64>("end-timestamp").unwrap(), u64::MAX);
}

#[test]
fn an_unchanged_walk_gives_no_event_and_a_stream_ending_in_alarm_ends_its_event() {
    assert!(events("", &(0..100).map(|_| quiet()).collect::<Vec<_>>()).is_empty());
    let frames: Vec<Frame> = (0..30)
        .map(|k| {
            if k < 20 {
                quiet()
            } else {
                alarm(2.0, 1, (1, 1, 4, 4))
            }
        })
        .collect();
    let ev = events("", &frames);
    let k = kinds(&ev);
    assert_eq!(
        k.iter().map(|(t, _)| t.as_str()).collect::<Vec<_>>(),
        ["new", "end"]
    );
    assert_eq!(
        ev[1].get::<u64>("end-timestamp").unwrap(),
        2_900_000_000,
        "ended at end of stream, at its last frame"
    );
}

#[test]
fn end_after_joins_short_dips_and_max_duration_splits_long_alarms() {
    // Alarm 2 s, down 1 s, alarm 2 s: one event with the default end-after of 2 s, two with 0.5 s.
    let frames = || -> Vec<Frame> {
        (0..80)
            .map(|k| {
                if (10..30).contains(&k) || (40..60).contains(&k) {
                    alarm(1.0, 0, (0, 0, 2, 2))
                } else {
                    quiet()
                }
            })
            .collect()
    };
    let ids = |ev: &[gst::Structure]| {
        let mut ids: Vec<String> = kinds(ev).into_iter().map(|k| k.1).collect();
        ids.dedup();
        ids.len()
    };
    assert_eq!(ids(&events("", &frames())), 1);
    assert_eq!(ids(&events("end-after=500000000", &frames())), 2);
    // 10 s in alarm with max-duration 3 s: four events, each ended before the next begins.
    let long: Vec<Frame> = (0..100).map(|_| alarm(1.0, 0, (0, 0, 2, 2))).collect();
    let ev = events(
        "max-duration=3000000000 update-interval=100000000000",
        &long,
    );
    let k: Vec<String> = kinds(&ev).into_iter().map(|k| k.0).collect();
    assert_eq!(k, ["new", "end", "new", "end", "new", "end", "new", "end"]);
}

#[test]
fn the_journal_has_a_json_line_per_message_and_an_unwritable_one_is_refused_at_start() {
    let dir = std::env::temp_dir().join(format!("novelty-events-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let journal = dir.join("events.jsonl");
    let ev = events(
        &format!("camera=door location=\"{}\"", journal.display()),
        &incident(),
    );
    let text = std::fs::read_to_string(&journal).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), ev.len());
    for (line, s) in lines.iter().zip(&ev) {
        assert_eq!(line["type"], s.get::<String>("type").unwrap());
        assert_eq!(line["id"], s.get::<String>("id").unwrap());
        assert_eq!(line["camera"], "door");
    }
    let end = lines.last().unwrap();
    assert_eq!(end["end"]["timestamp"], 4_900_000_000u64);
    assert_eq!(end["peak_score"], 9.0);
    assert_eq!(end["region"]["width"], 37);
    assert!(lines[0]["end"].is_null());
    // A second run appends.
    events(&format!("location=\"{}\"", journal.display()), &incident());
    let again = std::fs::read_to_string(&journal).unwrap().lines().count();
    assert_eq!(again, 2 * lines.len());

    let bad = dir.join("no-such-dir").join("events.jsonl");
    let text = common::start_error(&format!(
        "videotestsrc num-buffers=1 ! changeevents location=\"{}\" ! fakesink",
        bad.display()
    ));
    assert!(
        text.contains("Cannot append events to") && text.contains("no-such-dir"),
        "{text}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_camera_or_prefix_that_cannot_name_files_and_topics_is_refused_at_start() {
    for (props, says) in [
        ("camera=hall/left", "'/'"),
        ("camera=\"\"", "it is empty"),
        ("camera=door+1", "'+'"),
        ("mqtt-broker=mqtt://127.0.0.1:1 mqtt-prefix=site/#", "'#'"),
    ] {
        let text = common::start_error(&format!(
            "videotestsrc num-buffers=1 ! changeevents {props} ! fakesink"
        ));
        assert!(
            text.contains("cannot name events, files and MQTT topics") && text.contains(says),
            "{props}: {text}"
        );
    }
    // A prefix with levels is a topic like any other.
    let ev = events(
        "mqtt-broker=mqtt://127.0.0.1:1 mqtt-prefix=site/novelty",
        &incident(),
    );
    assert_eq!(ev.first().unwrap().get::<String>("type").unwrap(), "new");
}

#[test]
fn frames_without_a_score_pass_with_a_warning_once() {
    common::init();
    let mut h = gst_check::Harness::new("changeevents");
    let bus = gst::Bus::new();
    h.element().unwrap().set_bus(Some(&bus));
    h.set_src_caps_str("video/x-raw,format=RGB,width=64,height=48,framerate=10/1");
    for k in 0..5 {
        let mut b = gst::Buffer::with_size(3).unwrap();
        b.get_mut()
            .unwrap()
            .set_pts(gst::ClockTime::from_mseconds(k * 100));
        let out = h.push_and_pull(b).unwrap();
        assert_eq!(out.size(), 3);
    }
    let warnings: Vec<String> = std::iter::from_fn(|| bus.pop())
        .filter_map(|m| match m.view() {
            gst::MessageView::Warning(w) => Some(w.error().to_string()),
            _ => None,
        })
        .collect();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].contains("a score meta"), "{warnings:?}");
}

#[test]
fn each_event_leaves_a_snapshot_of_its_peak_with_the_regions_outlined() {
    let dir = std::env::temp_dir().join(format!("novelty-snapshots-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let ev = events(
        &format!(
            "camera=door snapshot-dir=\"{}\"",
            dir.join("snaps").display()
        ),
        &incident(),
    );
    let end = ev.last().unwrap();
    let path = std::path::PathBuf::from(end.get::<String>("snapshot").unwrap());
    assert_eq!(
        path.file_name().unwrap().to_string_lossy(),
        format!("{}.jpg", end.get::<String>("id").unwrap())
    );
    let image = image::open(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8();
    assert_eq!(image.dimensions(), (W as u32, H as u32));
    // The peak frame (blue), not the last one in alarm (grey); its region (15, 10, 8×6)
    // outlined in red.
    let p = image.get_pixel(40, 40).0;
    assert!(p[2] > 170 && p[0] < 70, "the peak frame's colour: {p:?}");
    let edge = image.get_pixel(15, 10).0;
    assert!(edge[0] > 180 && edge[2] < 120, "the outline: {edge:?}");
    let files: Vec<_> = std::fs::read_dir(dir.join("snaps")).unwrap().collect();
    assert_eq!(
        files.len(),
        1,
        "one file an event, no temporary left: {files:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_snapshot_puts_back_what_changeoverlay_painted_over_when_it_fits() {
    use gstnovelty::core::paint::{Area, Unpainted};
    use gstnovelty::meta::UnpaintedMeta;
    // The peak frame (35) as changeoverlay would leave it: its region (15, 10, 8×6) painted,
    // the bytes under it (white, as the camera saw them) kept; or kept one byte short.
    let area = Area {
        x0: 15,
        y0: 10,
        x1: 23,
        y1: 16,
    };
    let snapshot = |short: bool| {
        let dir =
            std::env::temp_dir().join(format!("novelty-unpaint-{short}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let ev = events_with(
            &format!("camera=door snapshot-dir=\"{}\"", dir.display()),
            &incident(),
            |k, b| {
                if k != 35 {
                    return;
                }
                let mut bytes = vec![255u8; 8 * 6 * 3];
                if short {
                    bytes.pop();
                }
                UnpaintedMeta {
                    width: W as u32,
                    height: H as u32,
                    format: "RGB".into(),
                    unpainted: Unpainted {
                        areas: vec![area],
                        bytes,
                    },
                }
                .attach(b)
                .unwrap();
            },
        );
        let path = ev.last().unwrap().get::<String>("snapshot").unwrap();
        let image = image::open(&path).unwrap().to_rgb8();
        std::fs::remove_dir_all(&dir).unwrap();
        image
    };
    let clean = snapshot(false);
    let inside = clean.get_pixel(19, 13).0;
    assert!(inside.iter().all(|&v| v > 215), "put back: {inside:?}");
    let outside = clean.get_pixel(40, 40).0;
    assert!(
        outside[2] > 170 && outside[0] < 70,
        "the rest as it was: {outside:?}"
    );
    assert!(clean.get_pixel(15, 10).0[0] > 180, "outlined");
    // Kept bytes that do not fit the frame: the snapshot is of the frame as it is.
    let painted = snapshot(true).get_pixel(19, 13).0;
    assert!(painted[2] > 170 && painted[0] < 70, "as it is: {painted:?}");
}

#[test]
fn snapshots_need_raw_video() {
    common::init();
    let dir = std::env::temp_dir().join(format!("novelty-snapraw-{}", std::process::id()));
    let mut h =
        gst_check::Harness::new_parse(&format!("changeevents snapshot-dir=\"{}\"", dir.display()));
    h.set_src_caps_str("application/x-other");
    let f = alarm(1.0, 0, (0, 0, 2, 2));
    assert_eq!(h.push(buffer(0, &f)), Err(gst::FlowError::NotNegotiated));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_malformed_reference_meta_is_warned_about_once_and_the_event_goes_on() {
    common::init();
    let mut h = gst_check::Harness::new("changeevents");
    let bus = gst::Bus::new();
    h.element().unwrap().set_bus(Some(&bus));
    h.set_src_caps_str("video/x-raw,format=RGB,width=64,height=48,framerate=10/1");
    for k in 0..3 {
        let mut b = buffer(k, &alarm(2.0, 1, (1, 1, 4, 4)));
        let mut m =
            gst::meta::CustomMeta::add(b.get_mut().unwrap(), "GstNoveltyReferenceMeta").unwrap();
        m.mut_structure().set("unit", 1u32);
        m.mut_structure()
            .set("jpeg", glib::Bytes::from(&b"not a jpeg"[..]));
        h.push_and_pull(b).unwrap();
    }
    let (mut warnings, mut events) = (Vec::new(), 0);
    while let Some(m) = bus.pop() {
        match m.view() {
            gst::MessageView::Warning(w) => warnings.push(w.error().to_string()),
            gst::MessageView::Element(e)
                if e.structure().is_some_and(|s| s.name() == "novelty-event") =>
            {
                events += 1
            }
            _ => {}
        }
    }
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("GstNoveltyReferenceMeta") && warnings[0].contains("not a JPEG"),
        "{warnings:?}"
    );
    assert_eq!(events, 1, "the event began without its reference");
}

#[test]
fn a_view_changed_nearly_whole_is_one_tamper_event_and_no_change_event() {
    let kind_of = |ev: &[gst::Structure]| {
        ev.iter()
            .map(|s| s.get::<String>("kind").unwrap())
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect::<Vec<_>>()
    };
    // Eight cells of ten changed for 5 s (2.0–6.9 s), the alarm up all along.
    let journal = std::env::temp_dir().join(format!("novelty-tamper-{}.jsonl", std::process::id()));
    let _ = std::fs::remove_file(&journal);
    let shots = std::env::temp_dir().join(format!("novelty-tamper-{}", std::process::id()));
    let ev = events(
        &format!(
            "camera=hall location={} snapshot-dir={}",
            journal.display(),
            shots.display()
        ),
        &common::events::tampering(8),
    );
    let k = kinds(&ev);
    assert_eq!(kind_of(&ev), ["tamper"], "{k:?}");
    assert_eq!(
        (k[0].0.as_str(), k.last().unwrap().0.as_str()),
        ("new", "end")
    );
    assert!(k.iter().all(|(_, id)| *id == k[0].1), "one event: {k:?}");
    let end = ev.last().unwrap();
    let ms = |f: &str| end.get::<u64>(f).unwrap() / 1_000_000;
    // It is on while the mean share over tamper-window (1 s, ten frames) reaches tamper-share
    // (0.3): from the fourth frame of 0.8 (with six quiet ones, 0.32) to the fourth quiet
    // frame after the last.
    assert_eq!(ms("start-timestamp"), 2300);
    assert_eq!(ms("end-timestamp"), 7500);
    assert!((end.get::<f64>("peak-score").unwrap() - 0.8).abs() < 1e-9);
    let lines = std::fs::read_to_string(&journal).unwrap();
    assert!(
        lines
            .lines()
            .all(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["kind"] == "tamper"),
        "{lines}"
    );
    std::fs::remove_file(&journal).unwrap();
    // Its snapshot is its peak frame, without outlines.
    let shot = image::open(end.get::<String>("snapshot").unwrap())
        .unwrap()
        .to_rgb8();
    assert_eq!(shot.dimensions(), (W as u32, H as u32));
    assert_eq!(
        shot.get_pixel(0, 0).0,
        common::events::GREY,
        "no outline at the corner"
    );
    std::fs::remove_dir_all(&shots).unwrap();

    // Two cells of ten: a change; and with tamper-share=0 no tampering at all.
    assert_eq!(
        kind_of(&events("camera=hall", &common::events::tampering(2))),
        ["change"]
    );
    assert_eq!(
        kind_of(&events(
            "camera=hall tamper-share=0",
            &common::events::tampering(8)
        )),
        ["change"]
    );
}
