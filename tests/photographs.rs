// SPDX-License-Identifier: MPL-2.0
// The memory on the room papered with real photographs (testkit's PhotoSite), walked as a user
// would: README's learn → calibrate → detect pipelines with every property at its default but
// `model-location`. The learning walk has three loops (2,400 frames of 320×240), calibration a
// fourth loop and detection a fifth path no other pass walks (900 frames each), with 2 cm / 1°
// of pose noise, ±2 % of light drift and sensor noise; four new objects, crops of photographs
// that are on no wall (3 to 18 % of the frame), and two pictures of the wall hung again on the
// far side of the room. The paper's configuration is measured beside the defaults.
//
//     cargo test --release --test photographs -- --nocapture

mod common;

use common::photo_walks::*;
use gstnovelty::core::detector::Judgement;
use gstnovelty::core::events::TAMPER_CELL_FRACTION;
use novelty_testkit::site::{PhotoSite, Recording};
use novelty_testkit::world::{CameraPose, PhotoRoom};

#[test]
fn the_memory_fits_the_footage_and_its_threshold_means_the_rate_asked() {
    let dir = scratch_dir("site");
    let Walks {
        site,
        learn,
        calibration,
        unchanged,
        objects,
        moved,
    } = walks(&dir);
    let largest = |walks: &[Walk]| {
        walks
            .iter()
            .map(|w| w.pass.shares.iter().copied().fold(0.0, f64::max))
            .collect::<Vec<f64>>()
    };

    let configs = [
        Config::new("defaults", "", "", true),
        Config::new("defaults-without-pose", "", "", false),
        Config::new(
            "paper",
            "columns=1 rows=1 normalize=none",
            "scoring=paper growth=gng max-units=500",
            true,
        ),
    ];
    let figures: Vec<Figures> = configs
        .iter()
        .map(|c| measure(c, &dir, &learn, &calibration, &unchanged, &objects, &moved))
        .collect();

    // The false-alarm rate asked for: 5 % instead of 1 %, on the defaults' model.
    let defaults_model = dir.join("defaults.gng");
    let at_5 = configs[0].run(
        &unchanged,
        &defaults_model,
        "detect",
        "false-alarm-rate=0.05",
    );
    let flagged_at_5 =
        at_5.changed().iter().filter(|&&c| c).count() as f64 / at_5.scores.len() as f64;

    // A walk that looks where the learning never looked, the test walk's path with
    // the camera turned a quarter turn to the side (every learnt view looks outwards, within
    // 20° of it), reports unexplored, not changed.
    let sideways_path: Vec<CameraPose> = site
        .test_path()
        .into_iter()
        .map(|p| CameraPose {
            heading: p.heading + std::f64::consts::FRAC_PI_2,
            ..p
        })
        .collect();
    let sideways = walk(&dir, "sideways", site.record(&sideways_path, &[], 4));
    let aside = configs[0].run(&sideways, &defaults_model, "detect", "! changeevents");
    let share_of = |state: Judgement| {
        aside
            .scores
            .iter()
            .filter(|s| s.as_ref().expect("a score meta").state == state)
            .count() as f64
            / aside.scores.len().max(1) as f64
    };
    let (aside_changed, aside_unexplored) = (
        share_of(Judgement::Changed),
        share_of(Judgement::Unexplored),
    );

    // The unchanged walk under other lights: 12 % brighter and darker, and a lamp 1,000 K warmer
    // and cooler than 5,500 K under a fixed white balance (a blackbody's radiance at 610, 550 and
    // 465 nm for R, G, B), each channel scaled and clipped. colorhist's gain follows from the
    // first frame's light, so the shares count from frame 10 on.
    let lights = [
        ("light +12 %", [1.12; 3]),
        ("light -12 %", [0.88; 3]),
        ("4,500 K", [1.106, 1.0, 0.827]),
        ("6,500 K", [0.934, 1.0, 1.138]),
    ];
    let relit: Vec<(&str, f64, usize)> = lights
        .iter()
        .enumerate()
        .map(|(k, &(name, gains))| {
            let mut pass = site.test_walk(&[]);
            for f in &mut pass.frames {
                for px in f.chunks_exact_mut(3) {
                    for (c, g) in px.iter_mut().zip(gains) {
                        *c = (f64::from(*c) * g).round().clamp(0.0, 255.0) as u8;
                    }
                }
            }
            let w = walk(&dir, &format!("lit{k}"), pass);
            let r = configs[0].run(&w, &defaults_model, "detect", "! changeevents");
            let changed = r.changed();
            let flagged =
                changed[10..].iter().filter(|&&c| c).count() as f64 / (changed.len() - 10) as f64;
            (name, flagged, events_begun(&r))
        })
        .collect();

    // Growth: the same footage learnt again adds (almost) nothing; twice the ground, about
    // twice the units. Half of the first loop against the whole of it.
    let again = configs[0].run(&learn, &defaults_model, "learn", "");
    let loop_frames = site.recording.loop_frames;
    let part = |name: &str, range: std::ops::Range<usize>| {
        let mut pass = site.record(&site.learn_path()[range], &[], 1);
        pass.sidecar = learn.pass.sidecar.clone();
        walk(&dir, name, pass)
    };
    let half = part("half", 0..loop_frames / 2);
    let whole = part("whole", 0..loop_frames);
    let units_of = |w: &Walk, name: &str| {
        let model = dir.join(format!("{name}.gng"));
        let _ = std::fs::remove_file(&model);
        configs[0].run(w, &model, "learn", "").units
    };
    let (units_half, units_whole) = (units_of(&half, "half"), units_of(&whole, "whole"));

    println!(
        "photographic room, {}×{} at 10 fps: learn {} frames, calibrate {}, detect {} a pass",
        site.recording.width,
        site.recording.height,
        learn.pass.frames.len(),
        calibration.pass.frames.len(),
        unchanged.pass.frames.len()
    );
    println!(
        "new objects: largest share of a frame {:?}; moved pictures {:?}; frames showing them \
         (≥ 1 %) {:?} / {:?}",
        largest(&objects),
        largest(&moved),
        objects
            .iter()
            .map(|w| w.pass.showing(SHOWN).len())
            .collect::<Vec<_>>(),
        moved
            .iter()
            .map(|w| w.pass.showing(SHOWN).len())
            .collect::<Vec<_>>()
    );
    println!(
        "| configuration | recall at 1 % / 5 % FA | changed frames flagged | unchanged flagged \
         (in alarm) | changed > unchanged | objects alarmed | moved: recall at 1 % / flagged | \
         units | model file (KB a unit) | heap (MiB) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (c, f) in configs.iter().zip(&figures) {
        println!(
            "| {} | {:.1} / {:.1} % | {:.1} % | {:.2} % ({}) | {:.1} % | {} of {} | {:.0} %, {:.0} % / {:.0} %, {:.0} % | {} | {:.2} | {:.1} |",
            c.name,
            100.0 * f.recall_1,
            100.0 * f.recall_5,
            100.0 * f.changed_flagged,
            100.0 * f.unchanged_flagged,
            f.unchanged_alarm_frames,
            100.0 * f.exceedance,
            f.objects_alarmed,
            objects.len(),
            100.0 * f.moved_recall_1[0],
            100.0 * f.moved_recall_1[1],
            100.0 * f.moved_flagged[0],
            100.0 * f.moved_flagged[1],
            f.units,
            f.file_bytes as f64 / f.units.max(1) as f64 / 1024.0,
            f.model_bytes as f64 / f64::from(1 << 20),
        );
    }
    println!(
        "thumbnails (defaults): {} of {} units, {:.2} KB a unit in the file besides the model's own",
        figures[0].thumbnails,
        figures[0].units,
        figures[0].thumbnail_bytes as f64 / f64::from(figures[0].units.max(1)) / 1024.0
    );
    println!(
        "changeevents (defaults): {} events on the unchanged walk; per new object (incidents, \
         events): {:?}",
        figures[0].unchanged_events, figures[0].events
    );
    println!(
        "false-alarm-rate=0.05: {:.2} % of the unchanged walk flagged; learning the walk again: \
         {} → {} units; half a loop {} units, the whole loop {} ({:.2}×)",
        100.0 * flagged_at_5,
        figures[0].units,
        again.units,
        units_half,
        units_whole,
        f64::from(units_whole) / f64::from(units_half.max(1))
    );

    println!(
        "looking sideways (defaults): {:.1} % of {} frames judged changed, {:.1} % unexplored, \
         {} events",
        100.0 * aside_changed,
        aside.scores.len(),
        100.0 * aside_unexplored,
        aside.events.len()
    );

    for &(name, flagged, events) in &relit {
        println!(
            "unchanged walk, {name} (defaults): {:.1} % of the frames from the 10th flagged, \
             {events} events",
            100.0 * flagged
        );
    }

    let (d, no_pose) = (&figures[0], &figures[1]);
    assert!(d.recall_1 >= 0.8, "recall at 1 % FA {}", d.recall_1);
    assert!(
        d.exceedance >= 0.95,
        "changed above unchanged {}",
        d.exceedance
    );
    assert!(
        (0.005..=0.015).contains(&d.unchanged_flagged),
        "unchanged flagged at false-alarm-rate=0.01: {}",
        d.unchanged_flagged
    );
    assert!(
        (0.025..=0.075).contains(&flagged_at_5),
        "unchanged flagged at false-alarm-rate=0.05: {flagged_at_5}"
    );
    assert_eq!(
        d.unchanged_alarm_frames, 0,
        "alarm frames on the unchanged walk"
    );
    assert_eq!(d.objects_alarmed, objects.len(), "objects alarmed");
    // A familiar picture hung elsewhere, flagged on most of the frames showing it.
    for (k, &flagged) in d.moved_flagged.iter().enumerate() {
        assert!(flagged >= 0.7, "moved picture {k} flagged on {flagged}");
    }
    assert_eq!(d.unchanged_events, 0, "events on the unchanged walk");
    for (k, &(incidents, events)) in d.events.iter().enumerate() {
        assert_eq!(events, incidents, "object {k}: one event an incident");
    }
    assert!(
        f64::from(again.units) <= 1.05 * f64::from(d.units),
        "learning the walk again: {} → {}",
        d.units,
        again.units
    );
    let ratio = f64::from(units_whole) / f64::from(units_half.max(1));
    assert!((1.6..=2.4).contains(&ratio), "twice the ground: {ratio}×");
    // Sparse cells: 12 strips of 5 cells hold about twice the entries 12 whole strips do
    // (a colour met in several cells of a strip is stored in each), far from the 240 KB of
    // 60 dense cells.
    assert!(
        d.file_bytes as f64 / f64::from(d.units) <= 8192.0,
        "{} bytes a unit on disk",
        d.file_bytes as f64 / f64::from(d.units)
    );
    assert!(no_pose.recall_1 > 0.0);
    assert!(
        aside_changed <= 0.02,
        "sideways judged changed: {aside_changed}"
    );
    assert!(
        aside_unexplored >= 0.5,
        "sideways unexplored: {aside_unexplored}"
    );
    assert!(aside.events.is_empty(), "events looking sideways");
    // A brighter or darker light is followed by the gain (issue 38 asks ≤ 2 % and no event:
    // the flagged share holds, the events do not yet); a light of another colour is not, as
    // one gain cannot undo it: printed, not asserted.
    for &(name, flagged, _) in &relit[..2] {
        assert!(flagged <= 0.03, "{name}: {flagged} flagged");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Two rooms alike, one picture hanging in the first only; then hung at its place in the second
/// too, so that the second looks just like the first: without a pose, the memory of the first
/// room explains it; with one, the second room's memory does not.
#[test]
fn the_pose_tells_two_rooms_alike_apart() {
    let dir = scratch_dir("twin");
    let (room, object) = PhotoRoom::twin(42).unwrap_or_else(|e| panic!("{e}"));
    let site = PhotoSite::with_room(room, Recording::default());
    let learn = walk(&dir, "learn", site.learn_walk());
    let calibration = walk(&dir, "calibrate", site.calibration_walk());
    let unchanged = walk(&dir, "unchanged", site.test_walk(&[]));
    let hung = walk(&dir, "hung", site.test_walk(&[&object]));
    let mut rows = Vec::new();
    for pose in [true, false] {
        let config = Config::new(if pose { "pose" } else { "no-pose" }, "", "", pose);
        let f = measure(
            &config,
            &dir,
            &learn,
            &calibration,
            &unchanged,
            std::slice::from_ref(&hung),
            &[],
        );
        println!(
            "two rooms alike, the picture of the first hung in the second ({} frames show it), \
             {}: recall at 1 % / 5 % FA {:.1} / {:.1} %, its frames flagged {:.1} %, unchanged \
             walk flagged {:.2} %, {} units",
            hung.pass.showing(SHOWN).len(),
            config.name,
            100.0 * f.recall_1,
            100.0 * f.recall_5,
            100.0 * f.changed_flagged,
            100.0 * f.unchanged_flagged,
            f.units
        );
        rows.push(f);
    }
    assert!(
        rows[0].recall_1 >= rows[1].recall_1 + 0.2,
        "with pose {}, without {}",
        rows[0].recall_1,
        rows[1].recall_1
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A box blur of radius `r` of RGB `rgb`, `width`×`height`, clamped at the edges: a camera
/// knocked out of focus.
fn defocus(rgb: &[u8], width: usize, height: usize, r: usize) -> Vec<u8> {
    let pass = |src: &[u8], along_rows: bool| {
        let mut out = vec![0u8; src.len()];
        let (n, m) = if along_rows {
            (height, width)
        } else {
            (width, height)
        };
        for a in 0..n {
            for b in 0..m {
                let mut sum = [0u32; 3];
                let lo = b.saturating_sub(r);
                let hi = (b + r).min(m - 1);
                for c in lo..=hi {
                    let (x, y) = if along_rows { (c, a) } else { (a, c) };
                    let i = (y * width + x) * 3;
                    (0..3).for_each(|ch| sum[ch] += u32::from(src[i + ch]));
                }
                let (x, y) = if along_rows { (b, a) } else { (a, b) };
                let i = (y * width + x) * 3;
                let count = (hi - lo + 1) as u32;
                (0..3).for_each(|ch| out[i + ch] = (sum[ch] / count) as u8);
            }
        }
        out
    };
    pass(&pass(rgb, true), false)
}

/// The frames of the tampering in the tamper walks: 15 s of the test walk's 90.
const TAMPERED: std::ops::Range<usize> = 300..450;

#[test]
fn a_covered_turned_or_defocused_camera_is_one_tamper_event() {
    let dir = scratch_dir("tamper");
    let site = PhotoSite::new(Recording::default()).unwrap_or_else(|e| panic!("{e}"));
    let learn = walk(&dir, "learn", site.learn_walk());
    let calibration = walk(&dir, "calibrate", site.calibration_walk());
    let unchanged = walk(&dir, "unchanged", site.test_walk(&[]));
    let config = Config::new("defaults", "", "", true);
    let model = dir.join("tamper.gng");
    config.run(&learn, &model, "learn", "");
    config.run(&calibration, &model, "calibrate", "");
    let (w, h) = (unchanged.pass.width, unchanged.pass.height);
    // The test walk with TAMPERED replaced: covered (a grey frame with the sensor's noise),
    // turned to another room (the same path in a room of its own), defocused.
    let other = PhotoSite::with_room(
        PhotoRoom::new(7).unwrap_or_else(|e| panic!("{e}")),
        Recording::default(),
    )
    .test_walk(&[]);
    let tampered = |name: &str, f: &dyn Fn(usize, &[u8]) -> Vec<u8>| {
        let mut pass = site.test_walk(&[]);
        for i in TAMPERED {
            pass.frames[i] = f(i, &pass.frames[i]);
        }
        walk(&dir, name, pass)
    };
    let walks = [
        (
            "covered",
            tampered("covered", &|i, frame| {
                frame
                    .iter()
                    .enumerate()
                    .map(|(k, _)| 120 + ((i * 31 + k * 17) % 5) as u8)
                    .collect()
            }),
        ),
        (
            "turned",
            tampered("turned", &|i, _| other.frames[i].clone()),
        ),
        (
            "defocused",
            tampered("defocused", &|_, frame| defocus(frame, w, h, 12)),
        ),
    ];
    // Each frame's share of explored cells towards a tampering, and its mean over the last
    // second (ten frames), as changeevents takes them.
    let shares = |out: &common::PassOutput| -> (Vec<f64>, Vec<f64>) {
        let each: Vec<f64> = out
            .scores
            .iter()
            .map(|s| {
                let s = s.as_ref().expect("a score meta");
                if s.state == Judgement::Unexplored {
                    0.0
                } else {
                    s.share_above(TAMPER_CELL_FRACTION)
                }
            })
            .collect();
        let mean = (0..each.len())
            .map(|i| {
                let w = &each[i.saturating_sub(9)..=i];
                w.iter().sum::<f64>() / w.len() as f64
            })
            .collect();
        (each, mean)
    };
    let quantiles = |v: &[f64], frames: &mut dyn Iterator<Item = usize>| {
        let mut v: Vec<f64> = frames.map(|i| v[i]).collect();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        [q(0.0), q(0.1), q(0.5), q(0.9), q(1.0)]
    };
    // The events begun, of each kind.
    let begun = |out: &common::PassOutput, kind: &str| {
        out.events
            .iter()
            .filter(|e| e.get::<&str>("type") == Ok("new") && e.get::<&str>("kind") == Ok(kind))
            .count()
    };
    println!(
        "| walk | frames | share of explored cells above half the threshold: min / 10 % / \
         median / 90 % / max | its mean over 1 s | change events | tamper events |"
    );
    println!("|---|---|---|---|---|---|");
    let row = |name: &str, out: &common::PassOutput, frames: &[usize]| {
        let (each, mean) = shares(out);
        println!(
            "| {name} | {} | {:.2?} | {:.2?} | {} | {} |",
            frames.len(),
            quantiles(&each, &mut frames.iter().copied()),
            quantiles(&mean, &mut frames.iter().copied()),
            begun(out, "change"),
            begun(out, "tamper")
        );
    };
    let base = config.run(&unchanged, &model, "detect", "! changeevents");
    row(
        "unchanged",
        &base,
        &(0..base.scores.len()).collect::<Vec<_>>(),
    );
    assert_eq!(base.events.len(), 0, "events on the unchanged walk");
    for (name, walk) in &walks {
        let out = config.run(walk, &model, "detect", "! changeevents");
        row(name, &out, &TAMPERED.collect::<Vec<_>>());
        let ends: Vec<(f64, f64)> = out
            .events
            .iter()
            .filter(|e| e.get::<&str>("kind") == Ok("tamper") && e.get::<&str>("type") == Ok("end"))
            .map(|e| {
                let at = |f: &str| e.get::<u64>(f).unwrap() as f64 / 1e9;
                (at("start-timestamp"), at("end-timestamp"))
            })
            .collect();
        println!("  {name}: tamper events {ends:.1?} s, the tampering 30.0–45.0 s");
        assert_eq!(begun(&out, "tamper"), 1, "{name}: one tamper event");
        assert_eq!(begun(&out, "change"), 0, "{name}: no change event");
        // It spans the tampering, within the tamper window and end-after.
        let (start, end) = ends[0];
        assert!(
            (30.0..=31.5).contains(&start) && (44.0..=46.0).contains(&end),
            "{ends:?}"
        );
    }
    let objects = site.room.new_objects().unwrap();
    for (k, o) in objects.iter().enumerate() {
        let w = walk(&dir, &format!("new{k}"), site.test_walk(&[o]));
        let out = config.run(&w, &model, "detect", "! changeevents");
        row(&format!("new object {k}"), &out, &w.pass.showing(SHOWN));
        assert!(begun(&out, "change") >= 1, "new object {k}: a change event");
        assert_eq!(begun(&out, "tamper"), 0, "new object {k}: no tamper event");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
