// SPDX-License-Identifier: MPL-2.0
//! The sweeps behind the documents' tables on the photographic room's walks (README's
//! pipelines, testkit's PhotoSite, the figures of tests/photographs.rs), each a few minutes to
//! twenty:
//!
//!     cargo run --release --example photo_sweeps -- insertion-threshold   # gngmemory.md
//!     cargo run --release --example photo_sweeps -- resolution            # colorhist.md
//!     cargo run --release --example photo_sweeps -- masks                 # changeoverlay.md
//!     cargo run --release --example photo_sweeps -- cells                 # gngmemory.md
//!
//! `masks` needs OpenCV's `segmentation` element (MOG2; Debian: gstreamer1.0-opencv) and
//! writes its stills to `NOVELTY_MASK_STILLS` when set; `cells` runs only the settings of
//! `NOVELTY_CELLS=rows:vertical-shift[:neighbors],...` when set. A sweep that finds what its
//! page asserts untrue says so and exits with 1.

#[path = "../tests/common/mod.rs"]
mod common;

use std::path::Path;
use std::process::ExitCode;

use clap::{Parser, ValueEnum};
use common::photo_walks::*;
use novelty_testkit::masks::{MaskFigures, side_by_side};

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Sweep {
    /// gngmemory `insertion-threshold` from 0.25 to 1.
    InsertionThreshold,
    /// The walks scaled to 480–1080 lines, and colorhist's `subsample`.
    Resolution,
    /// changeoverlay's masks against the objects' pixels and OpenCV's MOG2.
    Masks,
    /// colorhist `rows`, gngmemory `vertical-shift` and `neighbors`.
    Cells,
}

#[derive(Parser)]
#[command(about = "The sweeps behind plugin-docs' tables, on the photographic room's walks")]
struct Args {
    sweep: Sweep,
}

fn main() -> ExitCode {
    let args = Args::parse();
    common::init();
    let result = match args.sweep {
        Sweep::InsertionThreshold => {
            insertion_threshold_sweep();
            Ok(())
        }
        Sweep::Resolution => resolution_sweep(),
        Sweep::Masks => masks_against_the_objects_and_mog2(),
        Sweep::Cells => {
            cells_sweep();
            Ok(())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{e}");
            ExitCode::FAILURE
        }
    }
}

/// The figures of gngmemory.md's "Choosing the insertion threshold": the defaults with
/// `insertion-threshold` changed.
fn insertion_threshold_sweep() {
    let dir = scratch_dir("sweep");
    let w = walks(&dir);
    println!(
        "| insertion-threshold | units | model file | recall at 1 % / 5 % FA | unchanged flagged | changed flagged |"
    );
    println!("|---|---|---|---|---|---|");
    for fraction in [0.25, 0.35, 0.5, 0.7, 1.0] {
        let config = Config::new(
            &format!("fraction-{fraction}"),
            "",
            &format!("insertion-threshold={fraction}"),
            true,
        );
        let f = w.measure(&config, &dir);
        println!(
            "| {fraction} | {} | {:.2} MiB | {:.1} / {:.1} % | {:.2} % | {:.1} % |",
            f.units,
            f.file_bytes as f64 / f64::from(1 << 20),
            100.0 * f.recall_1,
            100.0 * f.recall_5,
            100.0 * f.unchanged_flagged,
            100.0 * f.changed_flagged
        );
    }
    std::fs::remove_dir_all(&dir).expect("the scratch folder removed");
}

/// The figures of colorhist.md's "Resolution": the defaults on the same walks scaled up to
/// 480, 720, 960 and 1080 lines (4:3, as rendered), where the automatic `subsample` counts
/// every 2nd, 3rd, 4th and 4th pixel, beside the native 320×240 (every pixel), and as
/// references 720 lines at every 2nd and 4th pixel and 1080 lines at every pixel. The
/// defaults' rows are held to the native one's (recall within 3 points, no alarm on the
/// unchanged walk, every object alarmed, one event an incident).
fn resolution_sweep() -> Result<(), String> {
    let dir = scratch_dir("resolution");
    let w = walks(&dir);
    println!(
        "| resolution | colorhist | recall at 1 % / 5 % FA | changed flagged | unchanged flagged \
         (in alarm) | objects alarmed | events per incident | units |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let configs = [
        Config::new("native", "", "", true),
        Config::new("480", "", "", true).scaled(640, 480),
        Config::new("720", "", "", true).scaled(960, 720),
        Config::new("960", "", "", true).scaled(1280, 960),
        Config::new("1080", "", "", true).scaled(1440, 1080),
        // References: 720 lines decimated otherwise than the default does, 1080 undecimated.
        Config::new("720-every-2nd", "subsample=2", "", true).scaled(960, 720),
        Config::new("720-every-4th", "subsample=4", "", true).scaled(960, 720),
        Config::new("1080-every-pixel", "subsample=1", "", true).scaled(1440, 1080),
    ];
    let mut native_recall = None;
    let mut failures = Vec::new();
    for config in configs {
        let f = w.measure(&config, &dir);
        let native = *native_recall.get_or_insert(f.recall_1);
        let (width, height) = config.scale.unwrap_or((320, 240));
        println!(
            "| {width}×{height} | {} | {:.1} / {:.1} % | {:.1} % | {:.2} % ({}) | {} of {} | {:?} (unchanged: {}) | {} |",
            if config.colorhist.is_empty() {
                "defaults"
            } else {
                &config.colorhist
            },
            100.0 * f.recall_1,
            100.0 * f.recall_5,
            100.0 * f.changed_flagged,
            100.0 * f.unchanged_flagged,
            f.unchanged_alarm_frames,
            f.objects_alarmed,
            w.objects.len(),
            f.events,
            f.unchanged_events,
            f.units
        );
        // Checked after the table is whole, so that a failing row does not hide the others.
        if !config.colorhist.is_empty() {
            continue;
        }
        if f.recall_1 < native - 0.03 {
            failures.push(format!(
                "{}: recall at 1 % FA {} against {native} at 320×240",
                config.name, f.recall_1
            ));
        }
        if f.unchanged_alarm_frames != 0 {
            failures.push(format!(
                "{}: {} alarm frames on the unchanged walk",
                config.name, f.unchanged_alarm_frames
            ));
        }
        if f.objects_alarmed != w.objects.len() {
            failures.push(format!(
                "{}: {} of {} objects alarmed",
                config.name,
                f.objects_alarmed,
                w.objects.len()
            ));
        }
        if !(f.events.iter().all(|&(i, e)| i == e) && f.unchanged_events == 0) {
            failures.push(format!(
                "{}: events {:?}, unchanged {}",
                config.name, f.events, f.unchanged_events
            ));
        }
    }
    std::fs::remove_dir_all(&dir).expect("the scratch folder removed");
    if failures.is_empty() {
        Ok(())
    } else {
        Err(failures.join("\n"))
    }
}

/// `changeoverlay mode=mask` against OpenCV's MOG2 (`segmentation`, on the same frames) on
/// the new objects' walks: the pixels of the masks against the objects' true pixels. Every
/// property at its default, and (as a diagnosis of where the paint goes) with the strips'
/// matches unshifted, `gngmemory shift=0`, learnt, calibrated and detected so.
fn masks_against_the_objects_and_mog2() -> Result<(), String> {
    if gst::ElementFactory::find("segmentation").is_none() {
        return Err("MOG2 is OpenCV's `segmentation` element \
                    (Debian: apt-get install gstreamer1.0-opencv)"
            .into());
    }
    let dir = scratch_dir("masks");
    let mut failures = Vec::new();
    let w = walks(&dir);
    let mog2: Vec<Vec<Vec<u8>>> = w
        .objects
        .iter()
        .map(|walk| {
            let p = &walk.pass;
            let r = common::run_frames_keeping(
                &p.frames,
                p.width,
                p.height,
                10.0,
                "videoconvert ! video/x-raw,format=RGBA ! segmentation test-mode=true",
                true,
            );
            assert!(r.error.is_none(), "MOG2: {:?}", r.error);
            assert_eq!(
                r.pixels.len(),
                p.frames.len(),
                "a frame out of MOG2 a frame in"
            );
            r.pixels
        })
        .collect();
    println!(
        "| gngmemory | object | frames showing it | flagged (of them showing it) | mask F1, \
         flagged frames | covering ≥ 10 % (of those showing it) / ≥ 70 % on it | MOG2 F1, the \
         same frames | MOG2 F1, frames showing it |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for config in [
        Config::new("defaults", "", "", true),
        Config::new("shift=0", "", "shift=0", true),
    ] {
        let model = dir.join(format!("{}.gng", config.name));
        config.run(&w.learn, &model, "learn", "");
        config.run(&w.calibration, &model, "calibrate", "");
        let [mut ours, mut mog2_same, mut mog2_shown] = [MaskFigures::default(); 3];
        let detected = object_masks(&config, &model, &w.objects, "");
        for (k, ((walk, mog2), (o, masks))) in
            w.objects.iter().zip(&mog2).zip(&detected).enumerate()
        {
            let pass = &walk.pass;
            let changed = masks.changed();
            let shown = pass.showing(SHOWN);
            let [mut same, mut m_shown] = [MaskFigures::default(); 2];
            for (i, truth) in pass.masks.iter().enumerate() {
                if changed[i] {
                    same.add(&mog2[i][3..], 4, truth);
                }
            }
            // MOG2's foreground is the alpha channel (`segmentation` writes it there in every
            // mode; `test-mode` also paints it over the picture).
            for &i in &shown {
                m_shown.add(&mog2[i][3..], 4, &pass.masks[i]);
            }
            if let Some(dir) = std::env::var_os("NOVELTY_MASK_STILLS") {
                // The flagged frame that shows most of the object: the frame with the object's
                // outline, the mask, MOG2's mask, side by side.
                if let Some(&i) = shown
                    .iter()
                    .filter(|&&i| changed[i])
                    .max_by(|&&a, &&b| pass.shares[a].total_cmp(&pass.shares[b]))
                {
                    let still = side_by_side(pass, i, &[(&masks.pixels[i], 3), (&mog2[i][3..], 4)]);
                    let path = Path::new(&dir).join(format!("{}-new{k}.png", config.name));
                    still.save_png(&path).unwrap();
                }
            }
            println!(
                "| {} | new{k} | {} | {} ({}) | {:.2} | {:.0} / {:.0} % | {:.2} | {:.2} |",
                config.name,
                shown.len(),
                changed.iter().filter(|&&c| c).count(),
                shown.iter().filter(|&&i| changed[i]).count(),
                o.f1(),
                o.covering_share(),
                o.precise_share(),
                same.f1(),
                m_shown.f1()
            );
            ours.merge(o);
            mog2_same.merge(&same);
            mog2_shown.merge(&m_shown);
        }
        println!(
            "| {} | all | | | {:.2} | {:.0} / {:.0} % | {:.2} | {:.2} |",
            config.name,
            ours.f1(),
            ours.covering_share(),
            ours.precise_share(),
            mog2_same.f1(),
            mog2_shown.f1()
        );
        // What can fail here: no mask at all, MOG2 giving none, or (at the defaults) what
        // the masks were asked for: F1 ≥ 0.6 and 2.5 times MOG2's on the same frames, and on
        // ≥ 90 % of the flagged frames the mask covering 10 % of the object, and 70 % of it on
        // the object.
        if ours.frames == 0 {
            failures.push(format!("{}: no flagged frame had a mask", config.name));
        }
        if mog2_shown.on_object == 0 {
            failures.push("MOG2 found none of the objects".into());
        }
        if config.name == "defaults" {
            if !(ours.f1() >= 0.6 && ours.f1() >= 2.5 * mog2_same.f1()) {
                failures.push(format!(
                    "the mask's F1 {:.2} against MOG2's {:.2} on the same frames",
                    ours.f1(),
                    mog2_same.f1()
                ));
            }
            if !(ours.covering_share() >= 90.0 && ours.precise_share() >= 90.0) {
                failures.push(format!(
                    "covering on {:.0} %, on the object on {:.0} % of the flagged frames",
                    ours.covering_share(),
                    ours.precise_share()
                ));
            }
        }
    }
    std::fs::remove_dir_all(&dir).expect("the scratch folder removed");
    if failures.is_empty() {
        Ok(())
    } else {
        Err(failures.join("\n"))
    }
}

/// The figures of gngmemory.md's "Cells": the defaults with colorhist `rows`, gngmemory
/// `vertical-shift` and `neighbors` changed, on the new objects (recall, the masks) and the
/// moved pictures.
///
/// `NOVELTY_CELLS=rows:vertical-shift[:neighbors],...` runs only those.
fn cells_sweep() {
    let dir = scratch_dir("cells");
    let w = walks(&dir);
    println!(
        "| rows | vertical-shift | neighbors | recall at 1 % / 5 % FA | changed flagged | \
         unchanged flagged (in alarm) | moved: flagged | mask F1 | covering ≥ 10 % / ≥ 70 % on \
         it | units |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let settings: Vec<(u32, u32, u32)> = match std::env::var("NOVELTY_CELLS") {
        Ok(list) => list
            .split(',')
            .map(|p| {
                let mut v = p
                    .split(':')
                    .map(|v| v.parse().expect("rows:vertical-shift"));
                let (r, v, n) = (v.next(), v.next(), v.next());
                (r.unwrap(), v.expect("rows:vertical-shift"), n.unwrap_or(48))
            })
            .collect(),
        Err(_) => [(1, 0), (2, 0), (2, 1), (3, 0), (3, 1), (4, 0), (4, 1)]
            .map(|(r, v)| (r, v, 48))
            .into(),
    };
    for (rows, vertical, neighbors) in settings {
        let config = Config::new(
            &format!("rows-{rows}-v{vertical}-n{neighbors}"),
            &format!("rows={rows}"),
            &format!("vertical-shift={vertical} neighbors={neighbors}"),
            true,
        );
        let f = w.measure(&config, &dir);
        let model = dir.join(format!("{}.gng", config.name));
        let [mut paper, mut masks] = [MaskFigures::default(); 2];
        for (m, _) in object_masks(&config, &model, &w.objects, "method=paper") {
            paper.merge(&m);
        }
        for (m, _) in object_masks(&config, &model, &w.objects, "") {
            masks.merge(&m);
        }
        println!(
            "| {rows} | {vertical} | {neighbors} | {:.1} / {:.1} % | {:.1} % | {:.2} % ({}) | {:.0} %, {:.0} % | {:.2}, paper {:.2} | {:.0} / {:.0} %, paper {:.0} / {:.0} % | {} |",
            100.0 * f.recall_1,
            100.0 * f.recall_5,
            100.0 * f.changed_flagged,
            100.0 * f.unchanged_flagged,
            f.unchanged_alarm_frames,
            100.0 * f.moved_flagged[0],
            100.0 * f.moved_flagged[1],
            masks.f1(),
            paper.f1(),
            masks.covering_share(),
            masks.precise_share(),
            paper.covering_share(),
            paper.precise_share(),
            f.units,
        );
    }
    std::fs::remove_dir_all(&dir).expect("the scratch folder removed");
}
