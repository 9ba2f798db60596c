// SPDX-License-Identifier: MPL-2.0
// A PTZ camera at the centre of the room of photographs, through the chain of the elements in
// plain Rust (testkit's `chain`: posesidecar's `ptz` format, colorhist and gngmemory as they
// run, every property at its default). It learns on a wide patrol (two slow sweeps round the
// room at zoom 1, two tilts), then tours seven presets, wide and zoomed in up to 3×, dwelling
// at each and moving between them: once unchanged, once with a new photograph hung where one
// preset looks. The tour's positions are logged as a PTZ camera reports them (0.3° of noise,
// in the `time,pan,tilt,zoom` file posesidecar reads), the frames have sensor noise and ±2 %
// of light drift. A zoomed frame is judged on the cells of the wide grid it shows
// (`GridView::at_zoom`); beside it, the same tour with the zoom left out of the file, as a
// memory that does not know the zoom sees it.
//
//     cargo test --release -p novelty-core --test ptz -- --nocapture

use std::path::PathBuf;

use novelty_core::detector::{Judgement, Mode};
use novelty_core::pose::{PoseFormat, PoseTrack};
use novelty_core::stream::Outcome;
use novelty_testkit::chain::{self, ChainSettings, Frames};
use novelty_testkit::photos::PhotoError;
use novelty_testkit::reference::Rng;
use novelty_testkit::world::{Exposure, PhotoRoom, PtzView, WallObject, render_ptz};

const W: usize = 320;
const H: usize = 240;
const FPS: f64 = 10.0;
/// gngmemory's default field of view, which the camera has at zoom 1.
const HFOV: f64 = 60.0;
/// What a PTZ camera's reported position is off by, in degrees.
const POSITION_NOISE: f64 = 0.3;

/// A camera position: pan (degrees to the right), tilt (degrees up), zoom factor.
#[derive(Clone, Copy, Debug)]
struct Ptz {
    pan: f64,
    tilt: f64,
    zoom: f64,
}

/// The wide patrol: sweeps round the room at 12° a second, one at each of the tilts 2°, 0°,
/// −2° and −4°, the other way round each time. The memory knows a cell seen within a third of
/// a row (1.6° of tilt at 60° across and 5 rows): a tour's presets are explored at the tilts
/// a patrol swept.
fn patrol() -> Vec<Ptz> {
    let n = (360.0 / 12.0 * FPS) as usize;
    let sweep = |tilt: f64, from: f64, to: f64| {
        (0..n).map(move |i| Ptz {
            pan: from + (to - from) * i as f64 / n as f64,
            tilt,
            zoom: 1.0,
        })
    };
    sweep(2.0, 0.0, 360.0)
        .chain(sweep(0.0, 360.0, 0.0))
        .chain(sweep(-2.0, 0.0, 360.0))
        .chain(sweep(-4.0, 360.0, 0.0))
        .collect()
}

/// The presets of the tour, the fourth and fifth looking at the wall where the new photograph
/// hangs (`new_object`: 126° round the wall, which is a pan of −126°).
const PRESETS: [Ptz; 7] = [
    Ptz {
        pan: 20.0,
        tilt: 0.0,
        zoom: 1.0,
    },
    Ptz {
        pan: 60.0,
        tilt: -2.0,
        zoom: 2.5,
    },
    Ptz {
        pan: 150.0,
        tilt: -4.0,
        zoom: 1.0,
    },
    Ptz {
        pan: -126.0,
        tilt: -2.0,
        zoom: 1.0,
    },
    Ptz {
        pan: -126.0,
        tilt: -2.0,
        zoom: 3.0,
    },
    Ptz {
        pan: -60.0,
        tilt: 2.0,
        zoom: 2.0,
    },
    Ptz {
        pan: -15.0,
        tilt: -3.0,
        zoom: 1.5,
    },
];

/// The tour: 4 s at each preset, 2 s moving to the next (pan, tilt and zoom together). A
/// camera goes back to a preset within a few tenths of a degree: each visit is off by up to
/// ±0.5° of pan and tilt (drawn from `seed`).
fn tour(seed: u64) -> Vec<Ptz> {
    let mut rng = Rng::new(seed ^ 0x7072_6573);
    let mut off = move || (rng.below(1 << 20) as f64 / f64::from(1 << 20) - 0.5) * 1.0;
    let visits: Vec<Ptz> = PRESETS
        .iter()
        .map(|p| Ptz {
            pan: p.pan + off(),
            tilt: p.tilt + off(),
            zoom: p.zoom,
        })
        .collect();
    let (dwell, moving) = ((4.0 * FPS) as usize, (2.0 * FPS) as usize);
    let mut out = Vec::new();
    for (k, p) in visits.iter().enumerate() {
        out.extend(std::iter::repeat_n(*p, dwell));
        let next = visits[(k + 1) % visits.len()];
        for i in 0..moving {
            let f = (i + 1) as f64 / (moving + 1) as f64;
            let along = |a: f64, b: f64| a + f * (b - a);
            out.push(Ptz {
                pan: along(p.pan, next.pan),
                tilt: along(p.tilt, next.tilt),
                zoom: along(p.zoom, next.zoom),
            });
        }
    }
    out
}

/// A pass: the frames, the object's share of each, and the positions as logged.
struct Pass {
    frames: Vec<Vec<u8>>,
    shares: Vec<f64>,
    positions: Vec<Ptz>,
    poses: PoseTrack,
}

impl Pass {
    fn frames(&self) -> Frames<'_> {
        Frames {
            rgb: &self.frames,
            width: W,
            height: H,
            fps: FPS,
            poses: Some(&self.poses),
        }
    }
}

/// The `time,pan,tilt,zoom` file of `positions`, with the camera's reporting noise; without
/// the zoom column when `zoom` is false.
fn ptz_file(positions: &[Ptz], zoom: bool, seed: u64) -> String {
    let mut rng = Rng::new(seed);
    // Uniform, of standard deviation 1 (±√3).
    let mut noise = || (rng.below(1 << 20) as f64 / f64::from(1 << 20) - 0.5) * 2.0 * 3f64.sqrt();
    let mut out = String::from(if zoom {
        "time,pan,tilt,zoom\n"
    } else {
        "time,pan,tilt\n"
    });
    for (i, p) in positions.iter().enumerate() {
        let t = i as f64 / FPS;
        let (pan, tilt) = (
            p.pan + POSITION_NOISE * noise(),
            p.tilt + POSITION_NOISE * noise(),
        );
        if zoom {
            out.push_str(&format!("{t:.3},{pan:.3},{tilt:.3},{:.3}\n", p.zoom));
        } else {
            out.push_str(&format!("{t:.3},{pan:.3},{tilt:.3}\n"));
        }
    }
    out
}

fn record(room: &PhotoRoom, positions: Vec<Ptz>, object: Option<&WallObject>, seed: u64) -> Pass {
    let objects: Vec<&WallObject> = object.into_iter().collect();
    let (mut frames, mut shares) = (Vec::new(), Vec::new());
    for (i, p) in positions.iter().enumerate() {
        let light = 1.0 + 0.02 * (i as f64 / 150.0 * std::f64::consts::TAU).sin();
        let exposure = Exposure {
            light,
            noise: 2.0,
            seed: seed * 100_003 + i as u64,
        };
        let view = PtzView {
            pan: p.pan,
            tilt: p.tilt,
            hfov: hfov_at(p.zoom),
        };
        let f = render_ptz(&room.room, view, W, H, &objects, exposure);
        frames.push(f.rgb);
        shares.push(f.object_share);
    }
    let (poses, _) = PoseTrack::parse(&ptz_file(&positions, true, seed), PoseFormat::Auto)
        .expect("the PTZ positions");
    Pass {
        frames,
        shares,
        positions,
        poses,
    }
}

/// The field of view across the frame at `zoom`: the tangent of half of it shrinks as 1/zoom.
fn hfov_at(zoom: f64) -> f64 {
    2.0 * ((HFOV.to_radians() / 2.0).tan() / zoom).atan().to_degrees()
}

fn scratch_model() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("novelty-ptz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join("ptz.gng")
}

/// Shares of `frames` (indices) judged changed, unexplored, and in alarm.
fn shares(outcomes: &[Outcome], frames: &[usize]) -> (f64, f64, f64) {
    let n = frames.len().max(1) as f64;
    let count = |f: &dyn Fn(&Outcome) -> bool| {
        frames.iter().filter(|&&i| f(&outcomes[i])).count() as f64 / n
    };
    let decision = |o: &Outcome| o.decision.expect("a decision");
    (
        count(&|o| decision(o).changed),
        count(&|o| decision(o).state == Judgement::Unexplored),
        count(&|o| decision(o).alarm),
    )
}

/// The scores of the `frames` judged (not unexplored).
fn judged_scores(outcomes: &[Outcome], frames: &[usize]) -> Vec<f64> {
    frames
        .iter()
        .map(|&i| &outcomes[i])
        .filter(|o| o.decision.is_some_and(|d| d.state != Judgement::Unexplored))
        .map(|o| o.assessment.as_ref().expect("an assessment").score)
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// The share of `changed` above the score that a share `rate` of `quiet` passes: the recall
/// at that false-alarm rate, whatever the threshold.
fn recall_at(changed: &[f64], quiet: &[f64], rate: f64) -> f64 {
    let mut q = quiet.to_vec();
    q.sort_by(f64::total_cmp);
    let k = ((1.0 - rate) * q.len() as f64).floor() as usize;
    let t = q[k.min(q.len() - 1)];
    changed.iter().filter(|&&s| s > t).count() as f64 / changed.len().max(1) as f64
}

#[test]
fn a_ptz_tour_is_judged_against_a_wide_patrol_zoomed_in_or_not() {
    let room = match PhotoRoom::new(42) {
        Ok(room) => room,
        Err(PhotoError { .. }) => {
            eprintln!("skipping: the photographs (Debian's opencv-doc) are not installed");
            return;
        }
    };
    let fish = room.new_objects().expect("the photographs")[1].clone();
    let model = scratch_model();
    let settings = ChainSettings::default();
    let run = |pass: &Pass, mode: Mode| {
        chain::run(&model, mode, &pass.frames(), &settings).expect("a pass")
    };
    let learn = record(&room, patrol(), None, 1);
    let unchanged = record(&room, tour(2), None, 2);
    let changed = record(&room, tour(3), Some(&fish), 3);
    // The unchanged tour, its file without the zoom: every frame taken as a wide one.
    let blind = Pass {
        poses: PoseTrack::parse(&ptz_file(&unchanged.positions, false, 2), PoseFormat::Ptz)
            .unwrap()
            .0,
        frames: unchanged.frames.clone(),
        shares: unchanged.shares.clone(),
        positions: unchanged.positions.clone(),
    };
    let blind_found = Pass {
        poses: PoseTrack::parse(&ptz_file(&changed.positions, false, 3), PoseFormat::Ptz)
            .unwrap()
            .0,
        frames: changed.frames.clone(),
        shares: changed.shares.clone(),
        positions: changed.positions.clone(),
    };
    let positions = &unchanged.positions;
    let at = |zoomed: bool| -> Vec<usize> {
        (0..positions.len())
            .filter(|&i| (positions[i].zoom > 1.0 + 1e-6) == zoomed)
            .collect()
    };
    let (wide, zoomed) = (at(false), at(true));
    // The frames the photograph covers 1 % or more of, wide and zoomed.
    let showing = |zoomed: bool| -> Vec<usize> {
        at(zoomed)
            .into_iter()
            .filter(|&i| changed.shares[i] >= 0.01)
            .collect()
    };
    let (fw, fz) = (showing(false), showing(true));
    assert!(!fw.is_empty() && !fz.is_empty());
    let not_showing: Vec<usize> = (0..changed.shares.len())
        .filter(|&i| changed.shares[i] == 0.0)
        .collect();

    // One recording: the patrol, learnt, calibrates on its own returns.
    run(&learn, Mode::Learn);
    let (quiet, found) = (run(&unchanged, Mode::Detect), run(&changed, Mode::Detect));
    let (blind_quiet, blind_changed) = (run(&blind, Mode::Detect), run(&blind_found, Mode::Detect));
    std::fs::remove_dir_all(model.parent().unwrap()).unwrap();
    let (w_changed, w_unexplored, w_alarm) = shares(&quiet, &wide);
    let (z_changed, z_unexplored, z_alarm) = shares(&quiet, &zoomed);
    let (b_changed, _, _) = shares(&blind_quiet, &zoomed);
    let (fw_flagged, _, fw_alarm) = shares(&found, &fw);
    let (fz_flagged, fz_unexplored, fz_alarm) = shares(&found, &fz);
    let (elsewhere, _, _) = shares(&found, &not_showing);
    // Whatever the threshold: the zoomed frames showing the photograph against the unchanged
    // tour's zoomed frames, at 1 % of false alarms.
    let z_recall = recall_at(
        &judged_scores(&found, &fz),
        &judged_scores(&quiet, &zoomed),
        0.01,
    );
    let b_recall = recall_at(
        &judged_scores(&blind_changed, &fz),
        &judged_scores(&blind_quiet, &zoomed),
        0.01,
    );
    // How well the unchanged zoomed frames match the memory: their median score against the
    // wide frames'.
    let (w_median, z_median, b_median) = (
        median(judged_scores(&quiet, &wide)),
        median(judged_scores(&quiet, &zoomed)),
        median(judged_scores(&blind_quiet, &zoomed)),
    );
    println!(
        "PTZ tour of {} frames ({} wide, {} zoomed in), learnt on a wide patrol of {} frames:\n\
         unchanged tour: wide frames {:.1} % changed, {:.1} % unexplored, {:.1} % in alarm; \
         zoomed {:.1} % changed, {:.1} % unexplored, {:.1} % in alarm (the zoom left out of \
         the file: {:.1} % changed)\n\
         median score of the unchanged tour: wide frames {:.2}, zoomed {:.2} (the zoom left \
         out: {:.2})\n\
         a new photograph: flagged on {:.1} % of the {} wide frames that show it ({:.1} % in \
         alarm), {:.1} % of the {} zoomed ones ({:.1} % in alarm, {:.1} % unexplored), {:.1} % \
         of the frames without it; zoomed, recall at 1 % false alarms {:.2} (the zoom left \
         out: {:.2})",
        positions.len(),
        wide.len(),
        zoomed.len(),
        learn.positions.len(),
        100.0 * w_changed,
        100.0 * w_unexplored,
        100.0 * w_alarm,
        100.0 * z_changed,
        100.0 * z_unexplored,
        100.0 * z_alarm,
        100.0 * b_changed,
        w_median,
        z_median,
        b_median,
        100.0 * fw_flagged,
        fw.len(),
        100.0 * fw_alarm,
        100.0 * fz_flagged,
        fz.len(),
        100.0 * fz_alarm,
        100.0 * fz_unexplored,
        100.0 * elsewhere,
        z_recall,
        b_recall,
    );

    // The zoomed views are judged against the wide memory where they overlap it, as quietly
    // as the wide ones; without their zoom they match it less well.
    assert!(
        z_unexplored <= 0.05,
        "zoomed frames unexplored: {z_unexplored}"
    );
    let quiet_flagged = w_changed + w_alarm + z_changed + z_alarm;
    assert!(
        quiet_flagged <= 0.05,
        "the unchanged tour flagged: {quiet_flagged}"
    );
    assert!(
        z_median <= 1.5 * w_median && b_median >= 1.5 * z_median,
        "median scores: wide {w_median}, zoomed {z_median}, the zoom left out {b_median}"
    );
    // The new photograph is found wide and zoomed in, and nowhere else.
    assert!(z_recall >= 0.9, "zoomed recall at 1 %: {z_recall}");
    assert!(
        fw_flagged >= 0.7,
        "wide frames showing it flagged: {fw_flagged}"
    );
    assert!(
        fz_flagged >= 0.5,
        "zoomed frames showing it flagged: {fz_flagged}"
    );
    assert!(elsewhere <= 0.02, "frames without it flagged: {elsewhere}");
}
