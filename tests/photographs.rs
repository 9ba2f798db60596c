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

use std::path::{Path, PathBuf};

use common::quantile_threshold;
use gstnovelty::core::detector::Judgement;
use novelty_testkit::masks::{MaskFigures, side_by_side};
use novelty_testkit::site::{Pass, PhotoSite, Recording};
use novelty_testkit::world::{CameraPose, PhotoRoom, WallObject};

fn scratch_dir(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("novelty-photographs-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A recorded pass with its sidecar written out.
struct Walk {
    pass: Pass,
    sidecar: PathBuf,
}

fn walk(dir: &Path, name: &str, pass: Pass) -> Walk {
    let sidecar = dir.join(format!("{name}.tum"));
    std::fs::write(&sidecar, &pass.sidecar).unwrap();
    Walk { pass, sidecar }
}

/// How a configuration is run: colorhist's and gngmemory's properties, with a pose or without.
#[derive(Clone)]
struct Config {
    name: String,
    colorhist: String,
    memory: String,
    pose: bool,
    /// The walks scaled to this size (`videoscale`, bilinear) before the chain.
    scale: Option<(u32, u32)>,
}

impl Config {
    fn new(name: &str, colorhist: &str, memory: &str, pose: bool) -> Self {
        Config {
            name: name.into(),
            colorhist: colorhist.into(),
            memory: memory.into(),
            pose,
            scale: None,
        }
    }

    fn scaled(self, width: u32, height: u32) -> Self {
        Config {
            scale: Some((width, height)),
            ..self
        }
    }
}

impl Config {
    fn run(&self, walk: &Walk, model: &Path, mode: &str, extra: &str) -> common::PassOutput {
        self.run_with(walk, model, mode, extra, false)
    }

    /// A detection pass keeping each output frame's bytes (in a format without row padding:
    /// the walks' RGB at 320 pixels).
    fn run_keeping(&self, walk: &Walk, model: &Path, extra: &str) -> common::PassOutput {
        self.run_with(walk, model, "detect", extra, true)
    }

    fn run_with(
        &self,
        walk: &Walk,
        model: &Path,
        mode: &str,
        extra: &str,
        keep: bool,
    ) -> common::PassOutput {
        let pose = if self.pose {
            format!("posesidecar location=\"{}\" ! ", walk.sidecar.display())
        } else {
            String::new()
        };
        let scale = self.scale.map_or_else(String::new, |(w, h)| {
            format!("videoscale ! video/x-raw,width={w},height={h} ! ")
        });
        let r = common::run_frames_keeping(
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
struct Figures {
    units: u32,
    model_bytes: u64,
    /// The model file without its thumbnails, which are counted apart.
    file_bytes: u64,
    thumbnails: usize,
    thumbnail_bytes: u64,
    recall_1: f64,
    recall_5: f64,
    changed_flagged: f64,
    unchanged_flagged: f64,
    unchanged_alarm_frames: usize,
    exceedance: f64,
    objects_alarmed: usize,
    moved_recall_1: [f64; 2],
    moved_flagged: [f64; 2],
    /// Per object walk: its incidents (spans of frames showing it, apart by more than
    /// changeevents' end-after) and the events changeevents gave.
    events: Vec<(usize, usize)>,
    unchanged_events: usize,
}

/// Frames (at 10 fps) of changeevents' default end-after, 2 s.
const END_AFTER_FRAMES: usize = 20;

/// Spans of `frames` (sorted) apart by more than `END_AFTER_FRAMES`.
fn incidents(frames: &[usize]) -> usize {
    if frames.is_empty() {
        return 0;
    }
    1 + frames
        .windows(2)
        .filter(|w| w[1] - w[0] > END_AFTER_FRAMES)
        .count()
}

/// Events begun in a pass.
fn events_begun(r: &common::PassOutput) -> usize {
    r.events
        .iter()
        .filter(|s| s.get::<&str>("type") == Ok("new"))
        .count()
}

/// Frames where the object covers at least this share count as showing it.
const SHOWN: f64 = 0.01;

/// Learns, calibrates and detects with `config`; `objects` and `moved` are the test walks with
/// the new and the moved objects.
fn measure(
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
struct Walks {
    site: PhotoSite,
    learn: Walk,
    calibration: Walk,
    unchanged: Walk,
    objects: Vec<Walk>,
    moved: Vec<Walk>,
}

impl Walks {
    /// `measure` of `config` on these walks.
    fn measure(&self, config: &Config, dir: &Path) -> Figures {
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

fn walks(dir: &Path) -> Walks {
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

    // Issue 34: a walk that looks where the learning never looked, the test walk's path with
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
    // Issue 18: a familiar picture hung elsewhere, flagged on most of the frames showing it.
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
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The figures of gngmemory.md's "Choosing the insertion threshold": the defaults with
/// `insertion-threshold` changed.
///
///     cargo test --release --test photographs insertion_threshold -- --ignored --nocapture
#[test]
#[ignore = "a measurement for the documents, a few minutes"]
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
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The figures of colorhist.md's "Resolution": the defaults on the same walks scaled up to
/// 480, 720, 960 and 1080 lines (4:3, as rendered), where the automatic `subsample` counts
/// every 2nd, 3rd, 4th and 4th pixel, beside the native 320×240 (every pixel), and as
/// references 720 lines at every 2nd and 4th pixel and 1080 lines at every pixel. The
/// defaults' rows are held to the native one's (recall within 3 points, no alarm on the
/// unchanged walk, every object alarmed, one event an incident).
///
///     cargo test --release --test photographs resolution -- --ignored --nocapture
#[test]
#[ignore = "a measurement for the documents, about five minutes"]
fn resolution_sweep() {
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
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(failures.is_empty(), "{failures:#?}");
}

/// `changeoverlay mode=mask` (and `overlay`'s properties) on each walk of `objects` with the
/// model `model`: the figures of
/// the masks of the frames judged changed against the object's pixels, and the pass (its
/// frames kept). A frame left unchanged keeps its picture: it has no mask, and its missed object
/// pixels are not counted here (how many frames are flagged is `measure`'s recall).
fn object_masks(
    config: &Config,
    model: &Path,
    objects: &[Walk],
    overlay: &str,
) -> Vec<(MaskFigures, common::PassOutput)> {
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

/// `changeoverlay mode=mask` against OpenCV's MOG2 (`segmentation`, on the same frames) on
/// the new objects' walks: the pixels of the masks against the objects' true pixels. Every
/// property at its default, and (as a diagnosis of where the paint goes) with the strips'
/// matches unshifted, `gngmemory shift=0`, learnt, calibrated and detected so.
#[test]
#[ignore = "a measurement for the documents, a few minutes"]
fn masks_against_the_objects_and_mog2() {
    common::init();
    assert!(
        gst::ElementFactory::find("segmentation").is_some(),
        "MOG2 is OpenCV's `segmentation` element (Debian: apt-get install gstreamer1.0-opencv)"
    );
    let dir = scratch_dir("masks");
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
            assert_eq!(r.pixels.len(), p.frames.len());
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
        // What can fail here: no mask at all, MOG2 giving none, or (at the defaults) issue
        // 18's acceptance: F1 ≥ 0.6 and 2.5 times MOG2's on the same frames, and on ≥ 90 % of
        // the flagged frames the mask covering 10 % of the object, and 70 % of it on the object.
        assert!(
            ours.frames > 0,
            "{}: no flagged frame had a mask",
            config.name
        );
        assert!(mog2_shown.on_object > 0, "MOG2 found none of the objects");
        if config.name == "defaults" {
            assert!(
                ours.f1() >= 0.6 && ours.f1() >= 2.5 * mog2_same.f1(),
                "the mask's F1 {:.2} against MOG2's {:.2} on the same frames",
                ours.f1(),
                mog2_same.f1()
            );
            assert!(
                ours.covering_share() >= 90.0 && ours.precise_share() >= 90.0,
                "covering on {:.0} %, on the object on {:.0} % of the flagged frames",
                ours.covering_share(),
                ours.precise_share()
            );
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The figures of gngmemory.md's "Cells": the defaults with colorhist `rows`, gngmemory
/// `vertical-shift` and `neighbors` changed, on the new objects (recall, the masks) and the
/// moved pictures.
///
///     cargo test --release --test photographs cells_sweep -- --ignored --nocapture
///
/// `NOVELTY_CELLS=rows:vertical-shift[:neighbors],...` runs only those.
#[test]
#[ignore = "a measurement for the documents, about twenty minutes"]
fn cells_sweep() {
    common::init();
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
