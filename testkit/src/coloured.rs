// SPDX-License-Identifier: MPL-2.0
//! The coloured room's walks, the world of the memory's own measuring tests (the core's
//! `tests/rooms.rs`) and of the parameter sweep: learn on three loops, calibrate on a fourth,
//! detect on a fifth path that no other pass walks; 96×72 frames at 10 fps, 300 a pass, every
//! pose recorded with 2 cm and 1° of noise. Passes run through `chain`.

use std::path::PathBuf;

use novelty_core::detector::Mode;
use novelty_core::gng::GngParams;
use novelty_core::histogram::Normalize;
use novelty_core::memory::Scoring;
use novelty_core::memory::growth::Growth;
use novelty_core::pose::{PoseFormat, PoseTrack};
use novelty_core::stream::Outcome;

use crate::chain::{self, ChainSettings, Frames};
use crate::world::{self, CameraPose, Look, Room, WallObject};

pub const W: usize = 96;
pub const H: usize = 72;
pub const FPS: f64 = 10.0;
pub const FRAMES: usize = 300;

/// A pass: its frames, the share and mask of the object in each, and its recorded poses (as
/// a TUM sidecar's text, for posesidecar, and parsed).
pub struct Pass {
    pub frames: Vec<Vec<u8>>,
    pub shares: Vec<f64>,
    pub masks: Vec<Vec<bool>>,
    pub tum: String,
    pub poses: PoseTrack,
}

impl Pass {
    pub fn frames(&self) -> Frames<'_> {
        Frames {
            rgb: &self.frames,
            width: W,
            height: H,
            fps: FPS,
            poses: Some(&self.poses),
        }
    }
}

pub fn track(tum: &str) -> PoseTrack {
    PoseTrack::parse(tum, PoseFormat::Auto).unwrap().0
}

/// `path` through `room` with `object`, the light of frame i `light(i)`, and its poses
/// recorded with 2 cm and 1° of noise (drawn from `seed`).
pub fn render_pass(
    room: &Room,
    path: &[CameraPose],
    object: Option<&WallObject>,
    light: &dyn Fn(usize) -> f64,
    seed: u64,
) -> Pass {
    let tum = world::tum_sidecar(path, FPS, 0.02, 1f64.to_radians(), seed);
    let mut pass = Pass {
        frames: Vec::new(),
        shares: Vec::new(),
        masks: Vec::new(),
        poses: track(&tum),
        tum,
    };
    for (i, &pose) in path.iter().enumerate() {
        let f = world::render(room, pose, W, H, object, light(i));
        pass.frames.push(f.rgb);
        pass.shares.push(f.object_share);
        pass.masks.push(f.object_mask);
    }
    pass
}

pub fn lit(light: f64) -> impl Fn(usize) -> f64 {
    move |_| light
}

/// Three loops of FRAMES frames round the room, under the normal light, one after the other.
pub fn learn_walk(room: &Room) -> Pass {
    let mut frames = Vec::new();
    let mut tum = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for (k, (radius, phase)) in [(0.5, 0.0), (1.0, 0.7), (1.5, 2.1)].into_iter().enumerate() {
        let path = world::loop_path(FRAMES, radius, phase, 0.35, 0.1);
        for &pose in &path {
            frames.push(world::render(room, pose, W, H, None, 1.0).rgb);
        }
        let text = world::tum_sidecar(&path, FPS, 0.02, 1f64.to_radians(), k as u64);
        for line in text.lines().skip(1) {
            let mut fields: Vec<String> = line.split(' ').map(String::from).collect();
            let t: f64 = fields[0].parse().unwrap();
            fields[0] = format!("{:.6}", t + (k * FRAMES) as f64 / FPS);
            tum.push_str(&fields.join(" "));
            tum.push('\n');
        }
    }
    Pass {
        shares: vec![0.0; frames.len()],
        masks: Vec::new(),
        frames,
        poses: track(&tum),
        tum,
    }
}

/// The world every measuring test uses: the room, the learn walk (three loops), the
/// calibration pass (a fourth loop, normal light) and the detect path (a fifth, walked by no
/// other pass).
pub struct Site {
    pub room: Room,
    pub learn: Pass,
    pub calibration: Pass,
    pub path: Vec<CameraPose>,
}

pub fn site(room: Room) -> Site {
    let calibration = render_pass(
        &room,
        &world::loop_path(FRAMES, 1.25, 1.3, 0.35, 0.1),
        None,
        &lit(1.0),
        10,
    );
    Site {
        learn: learn_walk(&room),
        calibration,
        room,
        path: world::loop_path(FRAMES, 0.8, 0.4, 0.3, 0.08),
    }
}

/// A learnt and calibrated memory, and the settings it runs with.
pub struct Trained {
    pub model: PathBuf,
    pub settings: ChainSettings,
}

impl Site {
    /// A memory learnt on the learn walk and calibrated on the calibration pass into `model`.
    pub fn train(&self, model: PathBuf, settings: ChainSettings) -> Trained {
        let t = Trained { model, settings };
        t.run(&self.learn, Mode::Learn);
        t.run(&self.calibration, Mode::Calibrate);
        t
    }
}

impl Trained {
    pub fn run(&self, pass: &Pass, mode: Mode) -> Vec<Outcome> {
        chain::run(&self.model, mode, &pass.frames(), &self.settings)
            .unwrap_or_else(|e| panic!("{mode:?} on {}: {e}", self.model.display()))
    }

    pub fn detect(&self, pass: &Pass) -> Vec<Outcome> {
        self.run(pass, Mode::Detect)
    }
}

/// The defaults, with colorhist's normalisation `normalize` and `columns`×`rows` cells.
pub fn cells(columns: u32, rows: u32, normalize: Normalize) -> ChainSettings {
    let mut s = ChainSettings::default();
    s.histogram.columns = columns;
    s.histogram.rows = rows;
    s.histogram.normalize = normalize;
    s
}

/// `s` with the paper's memory: Fritzke's GNG with a unit every `lambda` frames up to
/// `max_units`, and its whole-frame score.
pub fn with_paper_memory(mut s: ChainSettings, max_units: u32, lambda: u32) -> ChainSettings {
    s.stream.scoring = Scoring::Paper;
    s.stream.growth = Growth::Gng;
    s.stream.gng = GngParams {
        max_units,
        lambda,
        eps_n: 0.002,
        ..s.stream.gng
    };
    s
}

/// The paper's configuration: one whole-frame histogram, no normalisation, and its memory,
/// here a unit every 6 frames up to 150 (so that a few hundred frames grow it).
pub fn paper(normalize: Normalize) -> ChainSettings {
    with_paper_memory(cells(1, 1, normalize), 150, 6)
}

/// A small red panel: at most about 6 % of the frame.
pub const SMALL: WallObject = WallObject {
    angle: 4.0,
    width: 0.22,
    bottom: 0.6,
    height: 0.5,
    look: Look::Flat([220, 40, 40]),
};

/// A large blue panel: up to a third of the frame.
pub const LARGE: WallObject = WallObject {
    angle: 1.2,
    width: 0.9,
    bottom: 0.2,
    height: 1.6,
    look: Look::Flat([40, 90, 200]),
};

pub fn scores(r: &[Outcome]) -> Vec<f64> {
    r.iter()
        .map(|o| o.assessment.as_ref().expect("an assessment").score)
        .collect()
}

pub fn changed(o: &Outcome) -> bool {
    o.decision.as_ref().expect("a decision").changed
}

pub fn alarm(o: &Outcome) -> bool {
    o.decision.as_ref().expect("a decision").alarm
}

/// The share of the frames from `first` on that were judged changed.
pub fn share_flagged_from(r: &[Outcome], first: usize) -> f64 {
    let r = &r[first.min(r.len())..];
    r.iter().filter(|o| changed(o)).count() as f64 / r.len().max(1) as f64
}

pub fn share_flagged(r: &[Outcome]) -> f64 {
    share_flagged_from(r, 0)
}

/// The score above which a share `rate` of `baseline` lies.
pub fn quantile_threshold(baseline: &[f64], rate: f64) -> f64 {
    let mut s = baseline.to_vec();
    s.sort_by(f64::total_cmp);
    let k = ((1.0 - rate) * s.len() as f64).floor() as usize;
    s[k.min(s.len() - 1)]
}

/// Recall of the frames where the object covers 1 % or more, at the threshold that flags a
/// share `rate` of the unchanged pass.
pub fn recall_at(changed: &[f64], shares: &[f64], base: &[f64], rate: f64) -> f64 {
    let t = quantile_threshold(base, rate);
    let visible: Vec<usize> = (0..shares.len()).filter(|&i| shares[i] >= 0.01).collect();
    visible.iter().filter(|&&i| changed[i] > t).count() as f64 / visible.len().max(1) as f64
}
