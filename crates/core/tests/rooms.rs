// SPDX-License-Identifier: MPL-2.0
// The memory on the rendered rooms, through the chain of the elements in plain Rust
// (testkit's `chain`: posesidecar, colorhist and gngmemory as they run): learn on three loops,
// calibrate on a fourth, detect on a fifth path with 2 cm / 1° pose noise, light drift and
// objects of a few percent of the frame. What each configuration detects, and what light
// does to it. No GStreamer: `cargo test -p novelty-core --test rooms`.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use novelty_core::detector::Mode;
use novelty_core::histogram::Normalize;
use novelty_core::pose::{PoseFormat, PoseTrack};
use novelty_testkit::chain::ChainSettings;
use novelty_testkit::coloured::*;
use novelty_testkit::world::{Look, PhotoRoom, Room, WallObject};

fn scratch_dir() -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "novelty-rooms-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::SeqCst)
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Frames a light-changed pass takes for the light to be caught up (colorhist's gain follows
/// gngmemory's measure, half of each new one, from the first frame's light).
const CATCH_UP: usize = 10;

#[test]
fn strips_beat_the_paper_on_a_moving_camera() {
    // The detect path with the light drifting along the walk (a sine of 1 %, 2 %, then 3 %),
    // unchanged and with each of three objects of a few percent of the frame. The paper's
    // whole-frame score (one column, no normalisation) against the defaults (cells, the light
    // followed), on the same frames and the same memory growth.
    let dir = scratch_dir();
    let site = site(Room::new(42));
    let (room, path) = (&site.room, &site.path);
    let objects = [
        SMALL,
        WallObject {
            angle: 2.4,
            width: 0.3,
            bottom: 0.5,
            height: 0.45,
            look: Look::Flat([60, 160, 70]),
        },
        WallObject {
            angle: 5.6,
            width: 0.25,
            bottom: 1.2,
            height: 0.35,
            look: Look::Flat([230, 200, 60]),
        },
    ];
    let drifts = [0.01, 0.02, 0.03];
    // Per drift: the unchanged pass and one pass per object.
    let passes: Vec<(Pass, Vec<Pass>)> = drifts
        .iter()
        .map(|&d| {
            let light =
                move |i: usize| 1.0 + d * (i as f64 / FRAMES as f64 * std::f64::consts::TAU).sin();
            let unchanged = render_pass(room, path, None, &light, 20);
            let changed = objects
                .iter()
                .map(|o| render_pass(room, path, Some(o), &light, 20))
                .collect();
            (unchanged, changed)
        })
        .collect();
    let largest = passes[0]
        .1
        .iter()
        .flat_map(|p| p.shares.iter().copied())
        .fold(0.0, f64::max);

    // The paper's scoring with a dense memory, a unit every other frame: its best chance.
    let configurations = [
        (
            "paper",
            with_paper_memory(cells(1, 5, Normalize::None), 600, 2),
        ),
        ("strips", ChainSettings::default()),
    ];
    // (scoring, drift) → (recall at 1 %, unchanged alarm frames, objects alarmed on)
    let mut figures = Vec::new();
    for (scoring, settings) in configurations {
        let columns = settings.histogram.columns as usize;
        let memory = site.train(dir.join(format!("room-{scoring}.gng")), settings);
        for (&drift, (unchanged, with_objects)) in drifts.iter().zip(&passes) {
            let base = memory.detect(unchanged);
            let base_scores = scores(&base);
            let base_alarms = base.iter().filter(|o| alarm(o)).count();
            let (mut all_scores, mut all_shares, mut all_base) =
                (Vec::new(), Vec::new(), Vec::new());
            let mut events = 0;
            let mut on_object = (0usize, 0usize);
            for pass in with_objects {
                let r = memory.detect(pass);
                events += usize::from((0..FRAMES).any(|i| pass.shares[i] >= 0.01 && alarm(&r[i])));
                if columns > 1 {
                    // The worst cell reported covers the object, where it is flagged (cell
                    // k is row k / columns, strip k % columns).
                    let rows = settings.histogram.rows as usize;
                    for i in (0..FRAMES).filter(|&i| pass.shares[i] >= 0.01 && changed(&r[i])) {
                        let a = r[i].assessment.as_ref().unwrap();
                        let k = a.worst_strip().expect("cells reported");
                        let (row, strip) = (k / columns, k % columns);
                        let xs = strip * W / columns..(strip + 1) * W / columns;
                        let hit = (row * H / rows..(row + 1) * H / rows)
                            .any(|y| xs.clone().any(|x| pass.masks[i][y * W + x]));
                        on_object.0 += usize::from(hit);
                        on_object.1 += 1;
                    }
                }
                all_scores.extend(scores(&r));
                all_shares.extend(pass.shares.iter().copied());
                all_base.extend(base_scores.iter().copied());
            }
            let r1 = recall_at(&all_scores, &all_shares, &all_base, 0.01);
            let r5 = recall_at(&all_scores, &all_shares, &all_base, 0.05);
            println!(
                "scoring={scoring} columns={columns}, light drift {:.0} %: recall at 1 % / 5 % \
                 false alarms {:.1} % / {:.1} %; unchanged pass {:.1} % of frames flagged, \
                 {base_alarms} in alarm; alarm raised on {events} of {} objects{}",
                100.0 * drift,
                100.0 * r1,
                100.0 * r5,
                100.0 * share_flagged(&base),
                objects.len(),
                if on_object.1 > 0 {
                    format!(
                        "; the worst cell is on the object in {} of {} flagged frames",
                        on_object.0, on_object.1
                    )
                } else {
                    String::new()
                }
            );
            figures.push((r1, base_alarms, events));
        }
    }
    println!(
        "(objects cover at most {:.1} % of the frame)",
        100.0 * largest
    );
    // At every drift, the defaults (colorhist following the light gngmemory measures) find
    // most changed frames, raise an alarm on every object and none on the unchanged walk.
    for (k, &drift) in drifts.iter().enumerate() {
        let (paper, strips) = (figures[k], figures[drifts.len() + k]);
        assert!(
            strips.0 >= 0.6,
            "strips recall at 1 %, drift {drift}: {}",
            strips.0
        );
        assert!(
            strips.0 >= 2.0 * paper.0,
            "drift {drift}: strips {} paper {}",
            strips.0,
            paper.0
        );
        assert_eq!(strips.2, objects.len(), "objects alarmed, drift {drift}");
        assert_eq!(
            strips.1, 0,
            "alarm frames on the unchanged walk, drift {drift}"
        );
    }
    // The paper's score loses most of its recall as the drift grows; at 3 %, strips find ten
    // times as many changed frames (the figures: plugin-docs/gngmemory.md).
    let (paper3, strips3) = (figures[2].0, figures[5].0);
    assert!(
        strips3 >= 10.0 * paper3,
        "3 % drift: strips {strips3} paper {paper3}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// What a configuration does with light: the shares of the +12 % and −12 % passes flagged
/// once the light is caught up (from frame `CATCH_UP` on), the share of the large object's big
/// frames flagged, the small object's recall at 1 % false alarms, and the share of the
/// unchanged pass (normal light) flagged.
struct LightFigures {
    bright: f64,
    dark: f64,
    large: f64,
    recall: f64,
    unchanged: f64,
}

/// Learn and calibrate under the normal light; then unchanged passes 12 % brighter and 12 %
/// darker, and passes with a small and a large object under the normal light, on a path the
/// learning never walked, with pose noise; each configuration on the same frames.
fn light_passes(
    site: &Site,
    dir: &Path,
    configurations: &[(&str, ChainSettings)],
) -> Vec<LightFigures> {
    let (room, path) = (&site.room, &site.path);
    let unchanged = render_pass(room, path, None, &lit(1.0), 20);
    let changed = render_pass(room, path, Some(&SMALL), &lit(1.0), 20);
    let with_large = render_pass(room, path, Some(&LARGE), &lit(1.0), 20);
    let big: Vec<usize> = (0..FRAMES)
        .filter(|&i| with_large.shares[i] >= 0.15)
        .collect();
    let brighter = render_pass(room, path, None, &lit(1.12), 21);
    let darker = render_pass(room, path, None, &lit(0.88), 22);

    let mut report = Vec::new();
    let mut figures = Vec::new();
    for (k, &(name, settings)) in configurations.iter().enumerate() {
        let normalize = settings.histogram.normalize;
        let memory = site.train(dir.join(format!("room-{k}.gng")), settings);
        let base = memory.detect(&unchanged);
        let (bright_run, dark_run) = (memory.detect(&brighter), memory.detect(&darker));
        let (bright, dark) = (
            share_flagged_from(&bright_run, CATCH_UP),
            share_flagged_from(&dark_run, CATCH_UP),
        );
        if normalize == Normalize::Memory && name == "strips" {
            // gngmemory measures the light, and colorhist bins with the gain that undoes it:
            // the mean within 1 %, every frame within 4 % (the estimate of a frame moves by a
            // few percent with what is in view, most in the room of real photographs).
            for (run, light) in [(&bright_run, 1.12), (&dark_run, 0.88)] {
                let measured: Vec<f64> = run[30..]
                    .iter()
                    .map(|o| o.assessment.as_ref().unwrap().light)
                    .collect();
                let mean = measured.iter().sum::<f64>() / measured.len() as f64;
                assert!(
                    (mean - light).abs() < 0.01,
                    "light {light} measured as {mean}"
                );
                let worst = measured
                    .iter()
                    .map(|&l| (l - light).abs())
                    .fold(0.0, f64::max);
                assert!(
                    worst < 0.04,
                    "light {light}: a frame off by {worst}: {measured:?}"
                );
            }
        }
        let base_scores = scores(&base);
        let changed_scores = scores(&memory.detect(&changed));
        let r1 = recall_at(&changed_scores, &changed.shares, &base_scores, 0.01);
        let r5 = recall_at(&changed_scores, &changed.shares, &base_scores, 0.05);
        let large_run = memory.detect(&with_large);
        let large = big
            .iter()
            .filter(|&&i| self::changed(&large_run[i]))
            .count() as f64
            / big.len().max(1) as f64;
        report.push(format!(
            "{name} normalize={normalize}: automatic threshold flags {:.1} % of the unchanged \
             pass, {:.1} % at +12 % light, {:.1} % at -12 % (from frame {CATCH_UP} on), and \
             {:.1} % of the {} frames where the large object covers 15 % or more; small object \
             recall at 1 % / 5 % false alarms {:.1} % / {:.1} %",
            100.0 * share_flagged(&base),
            100.0 * bright,
            100.0 * dark,
            100.0 * large,
            big.len(),
            100.0 * r1,
            100.0 * r5
        ));
        figures.push(LightFigures {
            bright,
            dark,
            large,
            recall: r1,
            unchanged: share_flagged(&base),
        });
    }
    println!(
        "light test ({FRAMES} frames a pass, {W}x{H}, pose noise 2 cm / 1°):\n{}",
        report.join("\n")
    );
    figures
}

#[test]
fn light_changes_are_not_changes() {
    // Every normalisation: the paper's configuration, then strips, then the defaults; `memory`
    // only with strips, where gngmemory measures the light (the paper's scoring does not:
    // `memory` would bin as `none`).
    let dir = scratch_dir();
    let site = site(Room::new(42));
    let figures = light_passes(
        &site,
        &dir,
        &[
            ("paper", paper(Normalize::None)),
            ("paper", paper(Normalize::Gain)),
            ("strips", cells(12, 1, Normalize::None)),
            ("strips", cells(12, 1, Normalize::Gain)),
            ("strips", cells(12, 1, Normalize::Memory)),
            ("cells", ChainSettings::default()),
        ],
    );
    let [
        paper_none,
        paper_gain,
        strips_none,
        strips_gain,
        strips_memory,
        defaults,
    ] = &figures[..]
    else {
        unreachable!()
    };
    // The defaults, strips cut into cells, as strips with `memory`: a 12 % brighter light
    // flags a few more frames in cells (a flat picture moved across a bin edge is a larger
    // share of a cell than of a strip), still a fraction of what no normalisation flags.
    assert!(
        defaults.bright <= 0.2 * strips_none.bright && defaults.dark <= 0.05,
        "cells memory: {} / {}",
        defaults.bright,
        defaults.dark
    );
    assert!(
        defaults.recall >= strips_none.recall && defaults.large >= 0.5,
        "cells memory recall {}, large {}",
        defaults.recall,
        defaults.large
    );
    // Strips with `memory`: the light is measured against the memory and undone upstream, so
    // the light-changed passes are mostly not changes, and the changed pass is found as well as
    // with no normalisation at all. In this room of flat, saturated colours and no sensor
    // noise, a 12 % brighter light clips channels and moves whole flat pictures across a bin
    // edge, which the memory's views (single frames, since they grow when required) see: a
    // tenth or so of the brighter pass is flagged, against all of it with no normalisation.
    // The room of real photographs keeps both under 5 % (the next test).
    assert!(
        strips_memory.bright <= 0.2 * strips_none.bright && strips_memory.dark <= 0.05,
        "strips memory: {} / {}",
        strips_memory.bright,
        strips_memory.dark
    );
    assert!(
        strips_memory.recall >= strips_none.recall,
        "strips memory recall {}, none {}",
        strips_memory.recall,
        strips_none.recall
    );
    assert!(
        strips_memory.large >= 0.5,
        "memory: large object flagged on {}",
        strips_memory.large
    );
    // Without it, strips take the brighter light for a change (the memory relit to the light
    // it estimates does not reach 12 %); a gain per frame does not, but loses recall.
    assert!(
        strips_none.bright >= 0.5,
        "strips none: {}",
        strips_none.bright
    );
    assert!(
        strips_gain.bright <= 0.05 && strips_gain.dark <= 0.05,
        "strips gain: {} / {}",
        strips_gain.bright,
        strips_gain.dark
    );
    // The paper's histograms take a light change for a change of the room ...
    assert!(
        paper_none.bright >= 0.5 && paper_none.dark >= 0.5,
        "none: {} / {}",
        paper_none.bright,
        paper_none.dark
    );
    // ... the gain does not, and still sees a large change, though not the small one as well
    // as `none` (see plugin-docs/colorhist.md).
    assert!(
        paper_gain.bright <= 0.05 && paper_gain.dark <= 0.05,
        "gain: {} / {} of the brighter / darker pass flagged",
        paper_gain.bright,
        paper_gain.dark
    );
    assert!(
        paper_gain.large >= 0.5,
        "gain: large object flagged on {}",
        paper_gain.large
    );
    assert!(paper_none.recall > 0.0);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn light_changes_are_not_changes_in_a_photographic_room() {
    // The same on the room papered with real photographs (smooth colours, highlights that a
    // brighter light clips), for the defaults against no normalisation.
    let dir = scratch_dir();
    let photos = PhotoRoom::new(42).unwrap_or_else(|e| panic!("{e}"));
    let site = site(photos.room);
    let figures = light_passes(
        &site,
        &dir,
        &[
            ("strips", cells(12, 5, Normalize::None)),
            ("strips", ChainSettings::default()),
        ],
    );
    let [none, defaults] = &figures[..] else {
        unreachable!()
    };
    assert!(none.bright >= 0.5, "none: {}", none.bright);
    // The light-changed passes are flagged about as often as the unchanged one (which, with
    // 300 calibration frames of 96×72 on another path, is more than the 1 % asked: 2–4 %;
    // the photographs test at 320×240 measures the rate itself).
    assert!(
        defaults.bright <= defaults.unchanged + 0.03 && defaults.dark <= defaults.unchanged + 0.03,
        "memory: {} / {}, unchanged {}",
        defaults.bright,
        defaults.dark,
        defaults.unchanged
    );
    assert!(
        defaults.recall >= none.recall,
        "memory {}, none {}",
        defaults.recall,
        none.recall
    );
    assert!(
        defaults.large >= 0.5,
        "memory: large object flagged on {}",
        defaults.large
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `tum`'s poses written as EuRoC's ground truth: its header, times in nanoseconds, the
/// quaternion w first.
fn as_euroc(tum: &str) -> String {
    let mut out = String::from(
        "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], \
         q_RS_z []\n",
    );
    for line in tum
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
    {
        let f: Vec<&str> = line.split_whitespace().collect();
        let ns = (f[0].parse::<f64>().unwrap() * 1e9).round() as u64;
        out.push_str(&format!(
            "{ns},{},{},{},{},{},{},{}\n",
            f[1], f[2], f[3], f[7], f[4], f[5], f[6]
        ));
    }
    out
}

/// `tum`'s poses written as KITTI's: a 3×4 matrix `[R | t]` a line, and the times apart (the
/// sequence's times.txt).
fn as_kitti(tum: &str) -> (String, String) {
    let (mut poses, mut times) = (String::new(), String::new());
    for line in tum
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
    {
        let f: Vec<f64> = line
            .split_whitespace()
            .map(|v| v.parse().unwrap())
            .collect();
        let r = novelty_core::pose::rotation_matrix([f[4], f[5], f[6], f[7]]);
        let row = |i: usize| format!("{:e} {:e} {:e} {:e}", r[i][0], r[i][1], r[i][2], f[1 + i]);
        poses.push_str(&format!("{} {} {}\n", row(0), row(1), row(2)));
        times.push_str(line.split_whitespace().next().unwrap());
        times.push('\n');
    }
    (poses, times)
}

/// `tum`'s poses as a ROS 2 bag: geometry_msgs/msg/PoseStamped on /camera/pose, CDR as ROS 2
/// encodes it (the header's stamp and a 4-byte frame id "map", then seven doubles), written
/// by the mcap crate.
fn as_mcap(tum: &str) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    let mut w = mcap::Writer::new(&mut out).unwrap();
    let schema = w
        .add_schema(novelty_core::ros2::POSE_STAMPED, "ros2msg", b"")
        .unwrap();
    let channel = w
        .add_channel(schema, "/camera/pose", "cdr", &Default::default())
        .unwrap();
    for (k, line) in tum
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .enumerate()
    {
        let f: Vec<f64> = line
            .split_whitespace()
            .map(|v| v.parse().unwrap())
            .collect();
        let ns = (f[0] * 1e9).round() as u64;
        let mut m = vec![0, 1, 0, 0];
        m.extend(((ns / 1_000_000_000) as i32).to_le_bytes());
        m.extend(((ns % 1_000_000_000) as u32).to_le_bytes());
        m.extend(4u32.to_le_bytes());
        m.extend(b"map\0");
        for v in &f[1..8] {
            m.extend(v.to_le_bytes());
        }
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: k as u32,
            log_time: ns,
            publish_time: ns,
        };
        w.write_to_known_channel(&header, &m).unwrap();
    }
    w.finish().unwrap();
    drop(w);
    out.into_inner()
}

/// The track of `tum`'s poses written again in `format` (`tum`, `euroc`, `kitti` or `mcap`)
/// and read back as posesidecar reads that format.
fn track_as(format: &str, tum: &str) -> PoseTrack {
    match format {
        "kitti" => {
            let (poses, times) = as_kitti(tum);
            let times = novelty_core::pose::parse_times(&times).unwrap();
            PoseTrack::parse_kitti(&poses, &times).unwrap().0
        }
        "mcap" => {
            let bag = as_mcap(tum);
            let selection = novelty_core::ros2::Selection::default();
            novelty_core::ros2::parse_mcap([(&bag[..], bag.len() as u64)], &selection)
                .unwrap()
                .0
        }
        _ => {
            let (text, format) = if format == "euroc" {
                (as_euroc(tum), PoseFormat::Euroc)
            } else {
                (tum.to_string(), PoseFormat::Tum)
            };
            let track = PoseTrack::parse(&text, PoseFormat::Auto).unwrap().0;
            assert_eq!(track, PoseTrack::parse(&text, format).unwrap().0);
            track
        }
    }
}

/// Each format's outcomes against the TUM file's (the first): the same judgements, the scores
/// within a millionth (KITTI's matrix, turned back into a quaternion, is the pose to rounding;
/// so are a bag's stamps, split into seconds and nanoseconds).
fn assert_formats_agree(outcomes: &[(&str, Vec<novelty_core::stream::Outcome>)]) {
    let tum = &outcomes[0].1;
    for (format, other) in &outcomes[1..] {
        assert_eq!(tum.len(), other.len());
        for (i, (a, b)) in tum.iter().zip(other).enumerate() {
            let (sa, sb) = (
                a.assessment.as_ref().unwrap(),
                b.assessment.as_ref().unwrap(),
            );
            assert!(
                (sa.score - sb.score).abs() <= 1e-6 * sa.score.abs().max(1.0),
                "{format:?}, frame {i}: {} against {}",
                sa.score,
                sb.score
            );
            assert_eq!(a.decision, b.decision, "{format:?}, frame {i}");
        }
    }
}

#[test]
fn the_photographic_room_s_walks_are_judged_alike_from_every_pose_format() {
    // The room of photographs' walks (its three learning loops, calibration loop and test
    // path, with their pose noise, light drift and sensor noise), at 160×120 and a third of
    // the frames, the test walk with a new photograph: learnt, calibrated and detected with
    // each walk's poses from its TUM sidecar, then written as EuRoC, as KITTI and as a ROS 2
    // bag. Every default.
    let recording = novelty_testkit::site::Recording {
        width: 160,
        height: 120,
        loop_frames: 270,
        walk_frames: 300,
        fps: 10.0 / 3.0,
        ..Default::default()
    };
    let site = match novelty_testkit::site::PhotoSite::new(recording) {
        Ok(site) => site,
        Err(e) => {
            eprintln!("skipping: {e}");
            return;
        }
    };
    let object = site.room.new_objects().unwrap().swap_remove(1);
    let passes = [
        site.learn_walk(),
        site.calibration_walk(),
        site.test_walk(&[&object]),
    ];
    let mut outcomes = Vec::new();
    for format in ["tum", "euroc", "kitti", "mcap"] {
        let dir = scratch_dir();
        let model = dir.join("model.gng");
        let settings = ChainSettings::default();
        let mut last = Vec::new();
        for (pass, mode) in passes
            .iter()
            .zip([Mode::Learn, Mode::Calibrate, Mode::Detect])
        {
            let poses = track_as(format, &pass.sidecar);
            let frames = novelty_testkit::chain::Frames {
                rgb: &pass.frames,
                width: pass.width,
                height: pass.height,
                fps: recording.fps,
                poses: Some(&poses),
            };
            last = novelty_testkit::chain::run(&model, mode, &frames, &settings).unwrap();
        }
        outcomes.push((format, last));
        std::fs::remove_dir_all(&dir).unwrap();
    }
    let showing = passes[2].showing(0.01);
    let found = showing
        .iter()
        .filter(|&&i| changed(&outcomes[0].1[i]))
        .count();
    println!(
        "the photographic room at 160×120, every pose format: the photograph flagged on {found} \
         of the {} frames that show it",
        showing.len()
    );
    assert!(
        found * 2 > showing.len(),
        "the photograph is found: {found}"
    );
    assert_formats_agree(&outcomes);
}

#[test]
fn a_walk_posed_from_euroc_kitti_or_ros2_files_is_judged_as_from_its_tum_file() {
    // One loop learnt, another calibrates, a third with the small panel detected: once with
    // each pass's poses from its TUM sidecar, then from the same poses written as EuRoC, as
    // KITTI and as a ROS 2 bag.
    let room = Room::new(42);
    let paths = [
        novelty_testkit::world::loop_path(FRAMES, 1.0, 0.7, 0.35, 0.1),
        novelty_testkit::world::loop_path(FRAMES, 1.25, 1.3, 0.35, 0.1),
        novelty_testkit::world::loop_path(FRAMES, 0.8, 0.4, 0.3, 0.08),
    ];
    let mut outcomes = Vec::new();
    for format in ["tum", "euroc", "kitti", "mcap"] {
        let dir = scratch_dir();
        let memory = Trained {
            model: dir.join("model.gng"),
            settings: ChainSettings::default(),
        };
        let mut passes = Vec::new();
        for (k, path) in paths.iter().enumerate() {
            let mut pass =
                render_pass(&room, path, (k == 2).then_some(&SMALL), &lit(1.0), k as u64);
            // The sidecar the pass was posed from, written again in `format`.
            let tum = std::mem::take(&mut pass.tum);
            pass.poses = track_as(format, &tum);
            passes.push(pass);
        }
        memory.run(&passes[0], Mode::Learn);
        memory.run(&passes[1], Mode::Calibrate);
        outcomes.push((format, memory.detect(&passes[2])));
        std::fs::remove_dir_all(&dir).unwrap();
    }
    assert!(outcomes[0].1.iter().any(changed), "the panel is found");
    assert_formats_agree(&outcomes);
}
