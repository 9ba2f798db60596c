use std::path::{Path, PathBuf};
use std::sync::{LazyLock, Mutex};

use gst::glib;
use gst::prelude::*;
use gst::subclass::prelude::*;
use gst_base::prelude::*;
use gst_base::subclass::prelude::*;

use super::{GngMemoryGrowth, GngMemoryMessage, GngMemoryMode, GngMemoryScoring};
use crate::core::detector::{self, Decision, Detector, Mode, ThresholdSettings};
use crate::core::gng::GngParams;
use crate::core::histogram::{GAIN_ONE, Normalize};
use crate::core::memory::features::FeatureLayout;
use crate::core::memory::growth::{DEFAULT_INSERTION_FRACTION, Growth};
use crate::core::memory::light::LightMode;
use crate::core::memory::{Memory, Scoring};
use crate::core::model::{self, ModelError};
use crate::meta::{HistogramMeta, LIGHT_EVENT_NAME, PoseMeta, ScoreMeta, StripScore};

static CAT: LazyLock<gst::DebugCategory> = LazyLock::new(|| {
    gst::DebugCategory::new(
        "gngmemory",
        gst::DebugColorFlags::empty(),
        Some("Growing Neural Gas visuo-spatial memory"),
    )
});

const DEFAULT_MODE: GngMemoryMode = GngMemoryMode::Detect;
// Growth when required, bounded by the budget: the count is no limit unless asked for.
const DEFAULT_GROWTH: GngMemoryGrowth = GngMemoryGrowth::Gwr;
const DEFAULT_INSERTION_THRESHOLD: f64 = DEFAULT_INSERTION_FRACTION as f64;
const DEFAULT_MEMORY_BUDGET: u32 = 128;
const MAX_MEMORY_BUDGET: u32 = 1 << 20;
const DEFAULT_MAX_UNITS: u32 = 1_000_000;
const DEFAULT_EPSILON_B: f64 = 0.05;
const DEFAULT_EPSILON_N: f64 = 0.0006;
const DEFAULT_LAMBDA: u32 = 100;
const DEFAULT_MAX_AGE: u32 = 50;
const DEFAULT_ALPHA: f64 = 0.5;
const DEFAULT_DECAY: f64 = 0.995;
const DEFAULT_POSE_WEIGHT: f64 = 10.0;
const DEFAULT_ORIENTATION_WEIGHT: f64 = 10.0;
const DEFAULT_THRESHOLD: f64 = 0.0;
const DEFAULT_FALSE_ALARM_RATE: f64 = 0.01;
const MAX_FALSE_ALARM_RATE: f64 = 0.5;
const DEFAULT_SENSITIVITY: f64 = 3.0;
const DEFAULT_MESSAGE: GngMemoryMessage = GngMemoryMessage::Changes;
const DEFAULT_CHECKPOINT_INTERVAL: u64 = 0;
const DEFAULT_SEED: u64 = 0;
// Strips: the best detection measured (plugin-docs/gngmemory.md); the paper's is
// `scoring=paper` with `colorhist columns=1`.
const DEFAULT_SCORING: GngMemoryScoring = GngMemoryScoring::Strips;
const DEFAULT_NEIGHBORS: u32 = 48;
const DEFAULT_SHIFT: u32 = 2;
const DEFAULT_WINDOW: u32 = 6;
const DEFAULT_MIN_FRAMES: u32 = 4;
// The light measured within ±15 %: with colorhist normalize=memory (its default), passes 12 %
// brighter or darker than the learning are not changes (plugin-docs/colorhist.md).
const DEFAULT_LIGHT_TOLERANCE: f64 = 0.15;
const MAX_LIGHT_TOLERANCE: f64 = 0.5;

#[derive(Debug, Clone)]
struct Settings {
    mode: GngMemoryMode,
    location: Option<String>,
    gng: GngParams,
    growth: GngMemoryGrowth,
    insertion_threshold: f64,
    memory_budget: u32,
    pose_weight: f64,
    orientation_weight: f64,
    thresholds: ThresholdSettings,
    message: GngMemoryMessage,
    checkpoint_interval: u64,
    seed: u64,
    scoring: GngMemoryScoring,
    neighbors: u32,
    shift: u32,
    light_tolerance: f64,
    window: u32,
    min_frames: u32,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            mode: DEFAULT_MODE,
            location: None,
            gng: GngParams {
                eps_b: DEFAULT_EPSILON_B as f32,
                eps_n: DEFAULT_EPSILON_N as f32,
                lambda: DEFAULT_LAMBDA,
                max_age: DEFAULT_MAX_AGE,
                alpha: DEFAULT_ALPHA as f32,
                decay: DEFAULT_DECAY as f32,
                max_units: DEFAULT_MAX_UNITS,
            },
            growth: DEFAULT_GROWTH,
            insertion_threshold: DEFAULT_INSERTION_THRESHOLD,
            memory_budget: DEFAULT_MEMORY_BUDGET,
            pose_weight: DEFAULT_POSE_WEIGHT,
            orientation_weight: DEFAULT_ORIENTATION_WEIGHT,
            thresholds: ThresholdSettings {
                threshold: DEFAULT_THRESHOLD,
                false_alarm_rate: DEFAULT_FALSE_ALARM_RATE,
                sensitivity: DEFAULT_SENSITIVITY,
            },
            message: DEFAULT_MESSAGE,
            checkpoint_interval: DEFAULT_CHECKPOINT_INTERVAL,
            seed: DEFAULT_SEED,
            scoring: DEFAULT_SCORING,
            neighbors: DEFAULT_NEIGHBORS,
            shift: DEFAULT_SHIFT,
            light_tolerance: DEFAULT_LIGHT_TOLERANCE,
            window: DEFAULT_WINDOW,
            min_frames: DEFAULT_MIN_FRAMES,
        }
    }
}

/// The settings a frame uses (all but the location), copied without allocating.
#[derive(Clone, Copy)]
struct FrameSettings {
    gng: GngParams,
    growth: Growth,
    budget: usize,
    pose_weight: f64,
    orientation_weight: f64,
    thresholds: ThresholdSettings,
    message: GngMemoryMessage,
    checkpoint_interval: u64,
    seed: u64,
    scoring: Scoring,
    window: u32,
    min_frames: u32,
}

impl From<&Settings> for FrameSettings {
    fn from(s: &Settings) -> Self {
        FrameSettings {
            scoring: match s.scoring {
                GngMemoryScoring::Paper => Scoring::Paper,
                GngMemoryScoring::Strips => Scoring::Strips {
                    neighbors: s.neighbors as usize,
                    shift: s.shift as usize,
                    light_tolerance: s.light_tolerance,
                },
            },
            growth: match s.growth {
                GngMemoryGrowth::Gng => Growth::Gng,
                GngMemoryGrowth::Gwr => Growth::Gwr {
                    fraction: s.insertion_threshold as f32,
                },
            },
            budget: s.memory_budget as usize * (1 << 20),
            window: s.window,
            min_frames: s.min_frames,
            gng: s.gng,
            pose_weight: s.pose_weight,
            orientation_weight: s.orientation_weight,
            thresholds: s.thresholds,
            message: s.message,
            checkpoint_interval: s.checkpoint_interval,
            seed: s.seed,
        }
    }
}

fn core_mode(mode: GngMemoryMode) -> Mode {
    match mode {
        GngMemoryMode::Learn => Mode::Learn,
        GngMemoryMode::Calibrate => Mode::Calibrate,
        GngMemoryMode::Detect => Mode::Detect,
        GngMemoryMode::Adapt => Mode::Adapt,
    }
}

struct State {
    mode: Mode,
    location: PathBuf,
    // None in learn mode until the first frame says what histograms to expect.
    memory: Option<Memory>,
    frames_learned: u64,
    // Changes not yet written to the model file.
    dirty: bool,
    detector: Detector,
    // The memory reached its budget and merged units (said once).
    warned_full: bool,
}

#[derive(Default)]
pub struct GngMemory {
    settings: Mutex<Settings>,
    state: Mutex<Option<State>>,
    // Read-only properties, kept apart so reading them never waits for a frame.
    units: std::sync::atomic::AtomicU32,
    frames_learned: std::sync::atomic::AtomicU64,
    model_bytes: std::sync::atomic::AtomicU64,
}

fn model_error(path: &Path, err: ModelError) -> gst::ErrorMessage {
    match err {
        ModelError::Io { error, .. } if error.kind() == std::io::ErrorKind::NotFound => {
            gst::error_msg!(
                gst::ResourceError::NotFound,
                (
                    "Model file \"{}\" does not exist: learn one first with mode=learn",
                    path.display()
                ),
                ["{error}"]
            )
        }
        ModelError::Io { error, .. } => gst::error_msg!(
            gst::ResourceError::OpenRead,
            (
                "Could not read model file \"{}\": {}",
                path.display(),
                error
            ),
            ["{error:?}"]
        ),
        other => gst::error_msg!(
            gst::StreamError::Format,
            (
                "Refusing model file \"{}\": it is {}",
                path.display(),
                other
            ),
            ["{other:?}"]
        ),
    }
}

impl GngMemory {
    fn save(&self, state: &mut State) -> Result<(), gst::ErrorMessage> {
        self.save_model(state).map_err(|err| {
            gst::error_msg!(
                gst::ResourceError::Write,
                (
                    "Could not save the model to \"{}\": {}; the previous model file, if any, \
                     is intact",
                    state.location.display(),
                    err
                ),
                ["{err:?}"]
            )
        })
    }

    fn save_model(&self, state: &mut State) -> Result<(), ModelError> {
        let Some(memory) = state.memory.as_ref() else {
            return Ok(());
        };
        model::save(memory, &state.location)?;
        state.dirty = false;
        gst::info!(
            CAT,
            imp = self,
            "Saved {} units to {}",
            memory.units(),
            state.location.display()
        );
        Ok(())
    }

    fn post_novelty(&self, buf: &gst::BufferRef, score: &ScoreMeta, pose: Option<&PoseMeta>) {
        let pts = buf.pts();
        let segment = self.obj().segment();
        let segment = segment.downcast_ref::<gst::ClockTime>();
        let ns = |t: Option<gst::ClockTime>| t.map_or(u64::MAX, |t| t.nseconds());
        let mut s = gst::Structure::builder("novelty")
            .field("timestamp", ns(pts))
            .field(
                "stream-time",
                ns(segment.and_then(|s| s.to_stream_time(pts?))),
            )
            .field(
                "running-time",
                ns(segment.and_then(|s| s.to_running_time(pts?))),
            )
            .field("score", score.score)
            .field("threshold", score.threshold)
            .field("changed", score.changed)
            .field("unit", score.unit)
            .field("alarm", score.alarm)
            .field("light", score.light)
            .field("threshold-rule", score.threshold_rule.nick())
            .field("has-pose", pose.is_some())
            .build();
        if let Some(k) = score.worst_strip() {
            let m = score.strips[k];
            s.set("strip", k as u32);
            s.set("strip-score", f64::from(m.score));
            s.set("match-unit", m.unit);
            s.set("match-strip", m.strip);
            s.set("shift", m.strip as i32 - k as i32);
        }
        if let Some(p) = pose {
            s.set("x", p.x);
            s.set("y", p.y);
            s.set("z", p.z);
        }
        let _ = self
            .obj()
            .post_message(gst::message::Element::builder(s).src(&*self.obj()).build());
    }
}

#[glib::object_subclass]
impl ObjectSubclass for GngMemory {
    const NAME: &'static str = "GstGngMemory";
    type Type = super::GngMemory;
    type ParentType = gst_base::BaseTransform;
}

impl ObjectImpl for GngMemory {
    fn properties() -> &'static [glib::ParamSpec] {
        static PROPERTIES: LazyLock<Vec<glib::ParamSpec>> = LazyLock::new(|| {
            vec![
                glib::ParamSpecEnum::builder_with_default("mode", DEFAULT_MODE)
                    .nick("Mode")
                    .blurb("learn, calibrate, detect or adapt")
                    .mutable_ready()
                    .build(),
                glib::ParamSpecString::builder("model-location")
                    .nick("Model location")
                    .blurb("The model file: read at start, written at EOS and stop in the modes that learn or calibrate")
                    .mutable_ready()
                    .build(),
                glib::ParamSpecEnum::builder_with_default("growth", DEFAULT_GROWTH)
                    .nick("Growth")
                    .blurb("gwr: a unit where a frame is further than insertion-threshold from the units that match it, none on a revisit; gng: the paper's, a unit every lambda frames")
                    .mutable_playing()
                    .build(),
                glib::ParamSpecDouble::builder("insertion-threshold")
                    .nick("Insertion threshold")
                    .blurb("With growth=gwr: a frame further from its best unit than this fraction of its own length (the norm of its histogram features) is new, and becomes a unit")
                    .minimum(0.01)
                    .maximum(10.0)
                    .default_value(DEFAULT_INSERTION_THRESHOLD)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt::builder("memory-budget")
                    .nick("Memory budget")
                    .blurb("The most the memory takes, in MiB (units, calibration, index); when full, the closest pair of units near the place being learnt is merged")
                    .minimum(1)
                    .maximum(MAX_MEMORY_BUDGET)
                    .default_value(DEFAULT_MEMORY_BUDGET)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt::builder("max-units")
                    .nick("Maximum units")
                    .blurb("The memory never grows past this many units (the paper: 497); the budget bounds it first by default")
                    .minimum(2)
                    .maximum(1_000_000)
                    .default_value(DEFAULT_MAX_UNITS)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecDouble::builder("epsilon-b")
                    .nick("Winner rate")
                    .blurb("ε_b: how far the best-matching unit moves towards each frame")
                    .minimum(0.0)
                    .maximum(1.0)
                    .default_value(DEFAULT_EPSILON_B)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecDouble::builder("epsilon-n")
                    .nick("Neighbour rate")
                    .blurb("ε_n: how far the best unit's neighbours move")
                    .minimum(0.0)
                    .maximum(1.0)
                    .default_value(DEFAULT_EPSILON_N)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt::builder("lambda")
                    .nick("Insertion interval")
                    .blurb("λ: frames learnt between unit insertions")
                    .minimum(1)
                    .maximum(1_000_000)
                    .default_value(DEFAULT_LAMBDA)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt::builder("max-age")
                    .nick("Maximum edge age")
                    .blurb("a_max: edges older than this are removed")
                    .minimum(1)
                    .maximum(1_000_000)
                    .default_value(DEFAULT_MAX_AGE)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecDouble::builder("alpha")
                    .nick("Insertion error factor")
                    .blurb("α: error scaling of the two units a new one is put between")
                    .minimum(0.0)
                    .maximum(1.0)
                    .default_value(DEFAULT_ALPHA)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecDouble::builder("decay")
                    .nick("Error decay")
                    .blurb("d: every unit's error is multiplied by this after each frame")
                    .minimum(0.0)
                    .maximum(1.0)
                    .default_value(DEFAULT_DECAY)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecDouble::builder("pose-weight")
                    .nick("Pose weight")
                    .blurb("Feature units per metre of camera position (a new model only; a loaded one keeps its own)")
                    .minimum(0.0)
                    .maximum(1e6)
                    .default_value(DEFAULT_POSE_WEIGHT)
                    .mutable_ready()
                    .build(),
                glib::ParamSpecDouble::builder("orientation-weight")
                    .nick("Orientation weight")
                    .blurb("Feature units per unit of viewing-axis vector (a new model only)")
                    .minimum(0.0)
                    .maximum(1e6)
                    .default_value(DEFAULT_ORIENTATION_WEIGHT)
                    .mutable_ready()
                    .build(),
                glib::ParamSpecDouble::builder("threshold")
                    .nick("Threshold")
                    .blurb("A frame scoring above this is changed; 0 = automatic, per place, from the calibration")
                    .minimum(0.0)
                    .maximum(f64::MAX)
                    .default_value(DEFAULT_THRESHOLD)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecDouble::builder("false-alarm-rate")
                    .nick("False-alarm rate")
                    .blurb("The automatic threshold flags this share of unchanged frames at each place (from the calibration scores of the place and its neighbours); 0 = the σ rule of sensitivity")
                    .minimum(0.0)
                    .maximum(MAX_FALSE_ALARM_RATE)
                    .default_value(DEFAULT_FALSE_ALARM_RATE)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecDouble::builder("sensitivity")
                    .nick("Sensitivity")
                    .blurb("With false-alarm-rate=0: the automatic threshold is the place's calibration mean + this many standard deviations")
                    .minimum(0.0)
                    .maximum(1000.0)
                    .default_value(DEFAULT_SENSITIVITY)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecEnum::builder_with_default("scoring", DEFAULT_SCORING)
                    .nick("Scoring")
                    .blurb("paper (the whole histogram, as the paper) or strips (each of colorhist's columns matched under view shifts)")
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt::builder("neighbors")
                    .nick("Neighbours")
                    .blurb("With scoring=strips: the units nearest in pose (or in histogram, without a pose) whose strips each strip is matched against")
                    .minimum(1)
                    .maximum(1024)
                    .default_value(DEFAULT_NEIGHBORS)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt::builder("shift")
                    .nick("Shift")
                    .blurb("With scoring=strips: how many strips left or right a strip may match (a turn of the head)")
                    .minimum(0)
                    .maximum(31)
                    .default_value(DEFAULT_SHIFT)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecDouble::builder("light-tolerance")
                    .nick("Light tolerance")
                    .blurb("With scoring=strips: the largest change of light between the memory and a frame that is measured and undone, as a fraction (0.15 = ±15 %): by colorhist upstream when it has normalize=memory (its default), else by relighting the memory's strips; 0 matches the strips as they are")
                    .minimum(0.0)
                    .maximum(MAX_LIGHT_TOLERANCE)
                    .default_value(DEFAULT_LIGHT_TOLERANCE)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt::builder("window")
                    .nick("Window")
                    .blurb("The alarm rule looks at the last this many frames")
                    .minimum(1)
                    .maximum(1000)
                    .default_value(DEFAULT_WINDOW)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt::builder("min-frames")
                    .nick("Minimum frames")
                    .blurb("An alarm is raised while at least this many of the last `window` frames are judged changed (capped at `window`)")
                    .minimum(1)
                    .maximum(1000)
                    .default_value(DEFAULT_MIN_FRAMES)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecEnum::builder_with_default("message", DEFAULT_MESSAGE)
                    .nick("Message")
                    .blurb("Which frames post a `novelty` element message")
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt64::builder("checkpoint-interval")
                    .nick("Checkpoint interval")
                    .blurb("Also save the model every this much stream time (ns) in the modes that write it; 0 = only at EOS and stop")
                    .default_value(DEFAULT_CHECKPOINT_INTERVAL)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt64::builder("seed")
                    .nick("Seed")
                    .blurb("Seed of a new model: the same frames and seed give the same model")
                    .default_value(DEFAULT_SEED)
                    .mutable_ready()
                    .build(),
                glib::ParamSpecUInt::builder("units")
                    .nick("Units")
                    .blurb("Units in the memory now")
                    .read_only()
                    .build(),
                glib::ParamSpecUInt64::builder("frames-learned")
                    .nick("Frames learned")
                    .blurb("Frames the memory has learnt from since it started")
                    .read_only()
                    .build(),
                glib::ParamSpecUInt64::builder("model-bytes")
                    .nick("Model bytes")
                    .blurb("Bytes the memory takes now (what memory-budget bounds)")
                    .read_only()
                    .build(),
            ]
        });
        PROPERTIES.as_ref()
    }

    fn set_property(&self, _id: usize, value: &glib::Value, pspec: &glib::ParamSpec) {
        let mut s = self.settings.lock().unwrap();
        let f32v = || value.get::<f64>().expect("type checked upstream") as f32;
        match pspec.name() {
            "mode" => s.mode = value.get().expect("type checked upstream"),
            "model-location" => s.location = value.get().expect("type checked upstream"),
            "max-units" => s.gng.max_units = value.get().expect("type checked upstream"),
            "epsilon-b" => s.gng.eps_b = f32v(),
            "epsilon-n" => s.gng.eps_n = f32v(),
            "lambda" => s.gng.lambda = value.get().expect("type checked upstream"),
            "max-age" => s.gng.max_age = value.get().expect("type checked upstream"),
            "alpha" => s.gng.alpha = f32v(),
            "decay" => s.gng.decay = f32v(),
            "pose-weight" => s.pose_weight = value.get().expect("type checked upstream"),
            "orientation-weight" => {
                s.orientation_weight = value.get().expect("type checked upstream")
            }
            "growth" => s.growth = value.get().expect("type checked upstream"),
            "insertion-threshold" => {
                s.insertion_threshold = value.get().expect("type checked upstream")
            }
            "memory-budget" => s.memory_budget = value.get().expect("type checked upstream"),
            "threshold" => s.thresholds.threshold = value.get().expect("type checked upstream"),
            "false-alarm-rate" => {
                s.thresholds.false_alarm_rate = value.get().expect("type checked upstream")
            }
            "sensitivity" => s.thresholds.sensitivity = value.get().expect("type checked upstream"),
            "message" => s.message = value.get().expect("type checked upstream"),
            "checkpoint-interval" => {
                s.checkpoint_interval = value.get().expect("type checked upstream")
            }
            "seed" => s.seed = value.get().expect("type checked upstream"),
            "scoring" => s.scoring = value.get().expect("type checked upstream"),
            "neighbors" => s.neighbors = value.get().expect("type checked upstream"),
            "shift" => s.shift = value.get().expect("type checked upstream"),
            "light-tolerance" => s.light_tolerance = value.get().expect("type checked upstream"),
            "window" => s.window = value.get().expect("type checked upstream"),
            "min-frames" => s.min_frames = value.get().expect("type checked upstream"),
            _ => unimplemented!(),
        }
        gst::info!(CAT, imp = self, "Set {} to {:?}", pspec.name(), value);
    }

    fn property(&self, _id: usize, pspec: &glib::ParamSpec) -> glib::Value {
        use std::sync::atomic::Ordering::Relaxed;
        let s = self.settings.lock().unwrap();
        match pspec.name() {
            "mode" => s.mode.to_value(),
            "model-location" => s.location.to_value(),
            "max-units" => s.gng.max_units.to_value(),
            "epsilon-b" => f64::from(s.gng.eps_b).to_value(),
            "epsilon-n" => f64::from(s.gng.eps_n).to_value(),
            "lambda" => s.gng.lambda.to_value(),
            "max-age" => s.gng.max_age.to_value(),
            "alpha" => f64::from(s.gng.alpha).to_value(),
            "decay" => f64::from(s.gng.decay).to_value(),
            "pose-weight" => s.pose_weight.to_value(),
            "orientation-weight" => s.orientation_weight.to_value(),
            "growth" => s.growth.to_value(),
            "insertion-threshold" => s.insertion_threshold.to_value(),
            "memory-budget" => s.memory_budget.to_value(),
            "threshold" => s.thresholds.threshold.to_value(),
            "false-alarm-rate" => s.thresholds.false_alarm_rate.to_value(),
            "sensitivity" => s.thresholds.sensitivity.to_value(),
            "message" => s.message.to_value(),
            "checkpoint-interval" => s.checkpoint_interval.to_value(),
            "seed" => s.seed.to_value(),
            "scoring" => s.scoring.to_value(),
            "neighbors" => s.neighbors.to_value(),
            "shift" => s.shift.to_value(),
            "light-tolerance" => s.light_tolerance.to_value(),
            "window" => s.window.to_value(),
            "min-frames" => s.min_frames.to_value(),
            "units" => self.units.load(Relaxed).to_value(),
            "frames-learned" => self.frames_learned.load(Relaxed).to_value(),
            "model-bytes" => self.model_bytes.load(Relaxed).to_value(),
            _ => unimplemented!(),
        }
    }
}

impl GstObjectImpl for GngMemory {}

impl ElementImpl for GngMemory {
    fn metadata() -> Option<&'static gst::subclass::ElementMetadata> {
        static ELEMENT_METADATA: LazyLock<gst::subclass::ElementMetadata> = LazyLock::new(|| {
            gst::subclass::ElementMetadata::new(
                "Growing Neural Gas memory",
                "Filter/Analyzer/Video",
                "Learns which colour histograms belong where the camera is, and scores how \
                 surprising each frame is (GstNoveltyScoreMeta, novelty messages)",
                "gst-plugin-novelty developers",
            )
        });
        Some(&*ELEMENT_METADATA)
    }

    fn pad_templates() -> &'static [gst::PadTemplate] {
        crate::pads::any_templates()
    }
}

impl BaseTransformImpl for GngMemory {
    const MODE: gst_base::subclass::BaseTransformMode =
        gst_base::subclass::BaseTransformMode::AlwaysInPlace;
    const PASSTHROUGH_ON_SAME_CAPS: bool = false;
    const TRANSFORM_IP_ON_PASSTHROUGH: bool = false;

    fn start(&self) -> Result<(), gst::ErrorMessage> {
        use std::sync::atomic::Ordering::Relaxed;
        let s = self.settings.lock().unwrap().clone();
        let mode = core_mode(s.mode);
        let location = match s.location.as_deref() {
            Some(l) if !l.is_empty() => PathBuf::from(l),
            _ => {
                return Err(gst::error_msg!(
                    gst::ResourceError::NotFound,
                    (
                        "No model file: set `model-location` (mode {:?} {})",
                        s.mode,
                        if s.mode == GngMemoryMode::Learn {
                            "writes it"
                        } else {
                            "reads it"
                        }
                    )
                ));
            }
        };
        if mode.writes_model() {
            // Refuse now, not after an hour of learning at EOS.
            model::check_writable(&location).map_err(|err| {
                gst::error_msg!(
                    gst::ResourceError::OpenWrite,
                    (
                        "Cannot write the model to \"{}\": {}",
                        location.display(),
                        match &err {
                            ModelError::Io { error, .. } => error.to_string(),
                            other => other.to_string(),
                        }
                    ),
                    ["{err:?}"]
                )
            })?;
        }
        let mut memory = match s.mode {
            GngMemoryMode::Learn if !location.exists() => None,
            _ => Some(model::load(&location).map_err(|e| model_error(&location, e))?),
        };
        if let Some(m) = &memory {
            gst::info!(
                CAT,
                imp = self,
                "Loaded {} units learnt with {} from {}",
                m.units(),
                m.histogram,
                location.display()
            );
        }
        match (mode, s.thresholds.rule(), memory.as_mut()) {
            (Mode::Calibrate, _, Some(m)) => m.clear_calibration(),
            (Mode::Detect | Mode::Adapt, Some(rule), m) => {
                let scores = m.as_ref().map_or(0, |m| m.calibration_scores());
                let samples = m.as_ref().is_some_and(|m| m.has_calibration_samples());
                use crate::core::memory::calibration::ThresholdRule;
                if scores < 2 {
                    return Err(gst::error_msg!(
                        gst::LibraryError::Settings,
                        (
                            "Model \"{}\" has no calibration, so there is no automatic \
                             threshold: run mode=calibrate on unchanged footage first, or set \
                             `threshold`",
                            location.display()
                        )
                    ));
                }
                if matches!(rule, ThresholdRule::FalseAlarmRate(_)) && !samples {
                    return Err(gst::error_msg!(
                        gst::LibraryError::Settings,
                        (
                            "Model \"{}\" was calibrated by an earlier version, which kept no \
                             scores to set a false-alarm rate from: run mode=calibrate again, \
                             or set false-alarm-rate=0 for the σ rule of `sensitivity`",
                            location.display()
                        )
                    ));
                }
            }
            _ => {}
        }
        self.units
            .store(memory.as_ref().map_or(0, |m| m.units() as u32), Relaxed);
        self.model_bytes.store(
            memory.as_ref().map_or(0, |m| m.heap_bytes() as u64),
            Relaxed,
        );
        self.frames_learned.store(0, Relaxed);
        *self.state.lock().unwrap() = Some(State {
            mode,
            location,
            memory,
            frames_learned: 0,
            dirty: false,
            detector: Detector::default(),
            warned_full: false,
        });
        Ok(())
    }

    fn stop(&self) -> Result<(), gst::ErrorMessage> {
        let mut guard = self.state.lock().unwrap();
        let result = match guard.as_mut() {
            Some(state) if state.dirty => {
                let r = self.save(state);
                state.dirty = false;
                r
            }
            _ => Ok(()),
        };
        *guard = None;
        result
    }

    fn sink_event(&self, event: gst::Event) -> bool {
        if let gst::EventView::FlushStop(_) = event.view()
            && let Some(state) = self.state.lock().unwrap().as_mut()
        {
            // After a seek the last frames are not the ones before this one, nor is their light.
            state.detector.reset();
            if let Some(memory) = state.memory.as_mut() {
                memory.reset_light();
            }
        }
        if let gst::EventView::Eos(_) = event.view() {
            let mut guard = self.state.lock().unwrap();
            if let Some(state) = guard.as_mut()
                && state.dirty
            {
                // Reported once: a failed save is not retried at stop.
                state.dirty = false;
                if let Err(err) = self.save(state) {
                    drop(guard);
                    self.post_error_message(err);
                }
            }
        }
        self.parent_sink_event(event)
    }

    fn transform_ip(&self, buf: &mut gst::BufferRef) -> Result<gst::FlowSuccess, gst::FlowError> {
        use std::sync::atomic::Ordering::Relaxed;
        let s = FrameSettings::from(&*self.settings.lock().unwrap());
        let histogram = match HistogramMeta::read(buf) {
            Ok(Some(h)) => h,
            Ok(None) => {
                gst::element_imp_error!(
                    self,
                    gst::StreamError::Format,
                    ("The buffers carry no GstNoveltyHistogramMeta: put colorhist upstream \
                         of gngmemory (and no converter or scaler between them)")
                );
                return Err(gst::FlowError::Error);
            }
            Err(e) => {
                gst::element_imp_error!(
                    self,
                    gst::StreamError::Format,
                    ("Malformed histogram meta on the buffer: {}", e)
                );
                return Err(gst::FlowError::Error);
            }
        };
        let pose_meta = match PoseMeta::read(buf) {
            Ok(p) => p,
            Err(e) => {
                gst::warning!(CAT, imp = self, "Ignoring a malformed pose meta: {e}");
                None
            }
        };
        let pose = pose_meta.as_ref().map(PoseMeta::pose);

        let mut guard = self.state.lock().unwrap();
        let state = guard.as_mut().ok_or(gst::FlowError::Flushing)?;
        let memory = state.memory.get_or_insert_with(|| {
            let layout = FeatureLayout {
                hist_dims: histogram.params.len(),
                pose_weight: s.pose_weight as f32,
                orientation_weight: s.orientation_weight as f32,
            };
            gst::info!(
                CAT,
                imp = self,
                "New model for {:?}, {layout:?}",
                histogram.params
            );
            Memory::new(histogram.params, layout, s.gng, s.growth, s.seed)
        });
        if !memory.histogram.bins_alike(&histogram.params) {
            let (m, h) = (memory.histogram, histogram.params);
            drop(guard);
            gst::element_imp_error!(
                self,
                gst::StreamError::Format,
                (
                    "The model was learnt with histograms of {}, these have {}: set colorhist \
                     to match, or learn a new model",
                    m,
                    h
                )
            );
            return Err(gst::FlowError::Error);
        }
        memory.set_growth(s.growth);
        memory.set_budget(Some(s.budget));

        let frame_gain = f64::from(histogram.gain) / f64::from(GAIN_ONE);
        let follows_light = histogram.params.normalize == Normalize::Memory;
        let light_mode = if follows_light {
            LightMode::Upstream { gain: frame_gain }
        } else {
            LightMode::Relight
        };
        let mut light_request = None;
        let mut score = None;
        let mut merged = 0;
        let learn = |memory: &mut Memory, params: GngParams| {
            memory.set_gng_params(params);
            memory.learn(&histogram.counts, histogram.pixels, pose.as_ref())
        };
        if state.mode == Mode::Learn {
            merged += learn(memory, s.gng).merged;
            state.frames_learned += 1;
            state.dirty = true;
        } else if let Some(a) = memory.assess(
            &histogram.counts,
            histogram.pixels,
            pose.as_ref(),
            s.scoring,
            light_mode,
        ) {
            let calibrated = s
                .thresholds
                .rule()
                .and_then(|rule| memory.threshold(a.unit, rule));
            let d: Decision = state.detector.decide(
                state.mode,
                a.score,
                calibrated,
                &s.thresholds,
                s.window,
                s.min_frames,
            );
            if d.warn_uncalibrated {
                gst::warning!(
                    CAT,
                    imp = self,
                    "Automatic threshold without calibration: nothing is judged changed"
                );
            }
            if d.record {
                memory.record(a.unit, a.score);
                state.dirty = true;
            }
            if d.learn {
                merged += learn(memory, detector::adapt_params(s.gng)).merged;
                state.frames_learned += 1;
                state.dirty = true;
            }
            if follows_light {
                light_request = detector::light_request(a.light, frame_gain);
            }
            score = Some(ScoreMeta {
                score: a.score,
                threshold: d.threshold.unwrap_or(0.0),
                changed: d.changed,
                unit: a.unit as u32,
                expected: a.expected_counts(histogram.pixels),
                alarm: d.alarm,
                strips: a
                    .strips
                    .iter()
                    .map(|m| StripScore {
                        score: m.score as f32,
                        unit: m.unit as u32,
                        strip: m.strip as u32,
                    })
                    .collect(),
                light: a.light,
                threshold_rule: d.source,
            });
        }
        let full = merged > 0 && !state.warned_full;
        state.warned_full |= full;
        let (units, bytes) = (memory.units(), memory.heap_bytes());
        self.units.store(units as u32, Relaxed);
        self.model_bytes.store(bytes as u64, Relaxed);
        self.frames_learned.store(state.frames_learned, Relaxed);

        // Checkpoints in the modes that write the model.
        let mut checkpoint_error = None;
        if state.mode.writes_model()
            && let Some(pts) = buf.pts()
            && state
                .detector
                .checkpoint_due(pts.nseconds(), s.checkpoint_interval)
            && let Err(err) = self.save_model(state)
        {
            checkpoint_error = Some((state.location.clone(), err));
        }
        drop(guard);
        if full {
            gst::element_imp_warning!(
                self,
                gst::ResourceError::NoSpaceLeft,
                (
                    "The memory is full ({} units in its budget of {} MiB): from now on the \
                     closest units near each new place are merged to make room; raise \
                     memory-budget to keep more views",
                    units,
                    s.budget >> 20
                )
            );
        }
        if let Some(gain) = light_request {
            gst::trace!(CAT, imp = self, "Asking upstream for gain {gain:.4}");
            let event = gst::event::CustomUpstream::new(
                gst::Structure::builder(LIGHT_EVENT_NAME)
                    .field("gain", gain)
                    .build(),
            );
            // Sent without the state's lock. Nothing upstream need take it.
            let _ = self.obj().sink_pad().push_event(event);
        }
        if let Some((path, err)) = checkpoint_error {
            gst::element_imp_warning!(
                self,
                gst::ResourceError::Write,
                (
                    "Checkpoint of the model to \"{}\" failed: {}; learning goes on, the \
                     previous file is intact",
                    path.display(),
                    err
                ),
                ["{err:?}"]
            );
        }

        if let Some(score) = score {
            let post = match s.message {
                GngMemoryMessage::None => false,
                GngMemoryMessage::Changes => score.changed,
                GngMemoryMessage::All => true,
                GngMemoryMessage::Alarms => score.alarm,
            };
            if post {
                self.post_novelty(buf, &score, pose_meta.as_ref());
            }
            gst::log!(
                CAT,
                imp = self,
                "score {:.4} threshold {:.4} ({}) changed {} unit {}",
                score.score,
                score.threshold,
                score.threshold_rule.nick(),
                score.changed,
                score.unit
            );
            score.add(buf).map_err(|e| {
                gst::element_imp_error!(
                    self,
                    gst::CoreError::Failed,
                    ("Failed to attach the score meta"),
                    ["{e}"]
                );
                gst::FlowError::Error
            })?;
        }
        Ok(gst::FlowSuccess::Ok)
    }
}
