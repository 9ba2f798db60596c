// SPDX-License-Identifier: MPL-2.0
// The photographic room's walks (testkit's PhotoSite) through README's pipelines, and what a
// configuration gives on them: shared by tests/photographs.rs and the sweeps of the documents'
// tables (examples/photo_sweeps.rs).

use std::path::{Path, PathBuf};

use novelty_testkit::masks::MaskFigures;
use novelty_testkit::site::{Pass, PhotoSite, Recording};
use novelty_testkit::world::WallObject;

use super::quantile_threshold;

pub fn scratch_dir(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("novelty-photographs-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A recorded pass with its sidecar written out.
pub struct Walk {
    pub pass: Pass,
    pub sidecar: PathBuf,
}

pub fn walk(dir: &Path, name: &str, pass: Pass) -> Walk {
    let sidecar = dir.join(format!("{name}.tum"));
    std::fs::write(&sidecar, &pass.sidecar).unwrap();
    Walk { pass, sidecar }
}

/// How a configuration is run: colorhist's and gngmemory's properties, with a pose or without.
#[derive(Clone)]
pub struct Config {
    pub name: String,
    pub colorhist: String,
    pub memory: String,
    pub pose: bool,
    /// The walks scaled to this size (`videoscale`, bilinear) before the chain.
    pub scale: Option<(u32, u32)>,
}

impl Config {
    pub fn new(name: &str, colorhist: &str, memory: &str, pose: bool) -> Self {
        Config {
            name: name.into(),
            colorhist: colorhist.into(),
            memory: memory.into(),
            pose,
            scale: None,
        }
    }

    pub fn scaled(self, width: u32, height: u32) -> Self {
        Config {
            scale: Some((width, height)),
            ..self
        }
    }
}

impl Config {
    pub fn run(&self, walk: &Walk, model: &Path, mode: &str, extra: &str) -> super::PassOutput {
        self.run_with(walk, model, mode, extra, false)
    }

    /// A detection pass keeping each output frame's bytes (in a format without row padding:
    /// the walks' RGB at 320 pixels).
    pub fn run_keeping(&self, walk: &Walk, model: &Path, extra: &str) -> super::PassOutput {
        self.run_with(walk, model, "detect", extra, true)
    }

    pub fn run_with(
        &self,
        walk: &Walk,
        model: &Path,
        mode: &str,
        extra: &str,
        keep: bool,
    ) -> super::PassOutput {
        let pose = if self.pose {
            format!("posesidecar location=\"{}\" ! ", walk.sidecar.display())
        } else {
            String::new()
        };
        let scale = self.scale.map_or_else(String::new, |(w, h)| {
            format!("videoscale ! video/x-raw,width={w},height={h} ! ")
        });
        let r = super::run_frames_keeping(
            &walk.pass.frames,
            walk.pass.width,
            walk.pass.height,
            10.0,
            &format!(
                "{scale}{pose}colorhist {} ! gngmemory name=memory mode={mode} model-location=\"{}\" {} {extra}",
                self.colorhist,
                model.display(),
                self.memory
            ),
            keep,
        );
        assert!(r.error.is_none(), "{} {mode}: {:?}", self.name, r.error);
        r
    }
}

/// What one configuration gave.
#[derive(Debug, Default)]
pub struct Figures {
    pub units: u32,
    pub model_bytes: u64,
    /// The model file without its thumbnails, which are counted apart.
    pub file_bytes: u64,
    pub thumbnails: usize,
    pub thumbnail_bytes: u64,
    pub recall_1: f64,
    pub recall_5: f64,
    pub changed_flagged: f64,
    pub unchanged_flagged: f64,
    pub unchanged_alarm_frames: usize,
    pub exceedance: f64,
    pub objects_alarmed: usize,
    pub moved_recall_1: [f64; 2],
    pub moved_flagged: [f64; 2],
    /// Per object walk: its incidents (spans of frames showing it, apart by more than
    /// changeevents' end-after) and the events changeevents gave.
    pub events: Vec<(usize, usize)>,
    pub unchanged_events: usize,
}

/// Frames (at 10 fps) of changeevents' default end-after, 2 s.
pub const END_AFTER_FRAMES: usize = 20;

/// Spans of `frames` (sorted) apart by more than `END_AFTER_FRAMES`.
pub fn incidents(frames: &[usize]) -> usize {
    if frames.is_empty() {
        return 0;
    }
    1 + frames
        .windows(2)
        .filter(|w| w[1] - w[0] > END_AFTER_FRAMES)
        .count()
}

/// Events begun in a pass.
pub fn events_begun(r: &super::PassOutput) -> usize {
    r.events
        .iter()
        .filter(|s| s.get::<&str>("type") == Ok("new"))
        .count()
}

/// Frames where the object covers at least this share count as showing it.
pub const SHOWN: f64 = 0.01;

/// Learns, calibrates and detects with `config`; `objects` and `moved` are the test walks with
/// the new and the moved objects.
pub fn measure(
    config: &Config,
    dir: &Path,
    learn: &Walk,
    calibration: &Walk,
    unchanged: &Walk,
    objects: &[Walk],
    moved: &[Walk],
) -> Figures {
    let model = dir.join(format!("{}.gng", config.name));
    let _ = std::fs::remove_file(&model);
    let learnt = config.run(learn, &model, "learn", "");
    config.run(calibration, &model, "calibrate", "");
    const EVENTS: &str = "! changeoverlay ! changeevents";
    let base = config.run(unchanged, &model, "detect", EVENTS);
    let base_scores = base.scores();
    let t1 = quantile_threshold(&base_scores, 0.01);
    let t5 = quantile_threshold(&base_scores, 0.05);
    // The thumbnails' part of the file (format 4): per unit 8 bytes and its JPEG.
    let memory = gstnovelty::core::model::load(&model).unwrap();
    let thumbs = memory.thumbnails().clone();
    let thumbnail_section = if thumbs.is_empty() {
        0
    } else {
        thumbs
            .slots()
            .iter()
            .map(|t| 8 + t.as_ref().map_or(0, |t| t.jpeg.len() as u64))
            .sum()
    };
    let share = |v: &[bool]| v.iter().filter(|&&c| c).count() as f64 / v.len().max(1) as f64;
    let mut f = Figures {
        units: learnt.units,
        model_bytes: learnt.model_bytes,
        file_bytes: std::fs::metadata(&model).unwrap().len() - thumbnail_section,
        thumbnails: thumbs.count(),
        thumbnail_bytes: thumbnail_section,
        unchanged_flagged: share(&base.changed()),
        unchanged_alarm_frames: base.alarms().iter().filter(|&&a| a).count(),
        unchanged_events: events_begun(&base),
        ..Figures::default()
    };
    let (mut shown, mut hit1, mut hit5, mut flagged, mut above) = (0, 0, 0, 0, 0);
    for w in objects {
        let r = config.run(w, &model, "detect", EVENTS);
        let (scores, changed, alarms) = (r.scores(), r.changed(), r.alarms());
        let frames = w.pass.showing(SHOWN);
        f.events.push((incidents(&frames), events_begun(&r)));
        shown += frames.len();
        hit1 += frames.iter().filter(|&&i| scores[i] > t1).count();
        hit5 += frames.iter().filter(|&&i| scores[i] > t5).count();
        flagged += frames.iter().filter(|&&i| changed[i]).count();
        // The paper's figure: the changed frame scores above the same frame unchanged.
        above += frames
            .iter()
            .filter(|&&i| scores[i] > base_scores[i])
            .count();
        f.objects_alarmed += usize::from(frames.iter().any(|&i| alarms[i]));
    }
    let n = shown.max(1) as f64;
    (f.recall_1, f.recall_5, f.changed_flagged, f.exceedance) = (
        hit1 as f64 / n,
        hit5 as f64 / n,
        flagged as f64 / n,
        above as f64 / n,
    );
    for (k, w) in moved.iter().enumerate() {
        let r = config.run(w, &model, "detect", "");
        let (scores, changed) = (r.scores(), r.changed());
        let frames = w.pass.showing(SHOWN);
        let n = frames.len().max(1) as f64;
        f.moved_recall_1[k] = frames.iter().filter(|&&i| scores[i] > t1).count() as f64 / n;
        f.moved_flagged[k] = frames.iter().filter(|&&i| changed[i]).count() as f64 / n;
    }
    f
}

/// The site's walks, recorded into `dir`.
pub struct Walks {
    pub site: PhotoSite,
    pub learn: Walk,
    pub calibration: Walk,
    pub unchanged: Walk,
    pub objects: Vec<Walk>,
    pub moved: Vec<Walk>,
}

impl Walks {
    /// `measure` of `config` on these walks.
    pub fn measure(&self, config: &Config, dir: &Path) -> Figures {
        measure(
            config,
            dir,
            &self.learn,
            &self.calibration,
            &self.unchanged,
            &self.objects,
            &self.moved,
        )
    }
}

pub fn walks(dir: &Path) -> Walks {
    let site = PhotoSite::new(Recording::default()).unwrap_or_else(|e| panic!("{e}"));
    let learn = walk(dir, "learn", site.learn_walk());
    let calibration = walk(dir, "calibrate", site.calibration_walk());
    let unchanged = walk(dir, "unchanged", site.test_walk(&[]));
    let new_objects = site.room.new_objects().unwrap();
    let moved_objects = site.room.moved_objects();
    let objects: Vec<Walk> = new_objects
        .iter()
        .enumerate()
        .map(|(k, o)| walk(dir, &format!("new{k}"), site.test_walk(&[o])))
        .collect();
    let moved: Vec<Walk> = moved_objects
        .iter()
        .enumerate()
        .map(|(k, o)| {
            walk(
                dir,
                &format!("moved{k}"),
                site.test_walk(&[o as &WallObject]),
            )
        })
        .collect();
    Walks {
        site,
        learn,
        calibration,
        unchanged,
        objects,
        moved,
    }
}

/// `changeoverlay mode=mask` (and `overlay`'s properties) on each walk of `objects` with the
/// model `model`: the figures of
/// the masks of the frames judged changed against the object's pixels, and the pass (its
/// frames kept). A frame left unchanged keeps its picture: it has no mask, and its missed object
/// pixels are not counted here (how many frames are flagged is `measure`'s recall).
pub fn object_masks(
    config: &Config,
    model: &Path,
    objects: &[Walk],
    overlay: &str,
) -> Vec<(MaskFigures, super::PassOutput)> {
    objects
        .iter()
        .map(|walk| {
            let pass = &walk.pass;
            let masks =
                config.run_keeping(walk, model, &format!("! changeoverlay mode=mask {overlay}"));
            assert_eq!(masks.pixels.len(), pass.frames.len());
            let changed = masks.changed();
            let mut figures = MaskFigures::default();
            for (i, truth) in pass.masks.iter().enumerate() {
                if changed[i] {
                    figures.add(&masks.pixels[i], 3, truth);
                }
            }
            (figures, masks)
        })
        .collect()
}
