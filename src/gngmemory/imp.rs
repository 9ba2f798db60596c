use std::path::{Path, PathBuf};
use std::sync::{LazyLock, Mutex};

use gst::glib;
use gst::prelude::*;
use gst::subclass::prelude::*;
use gst_base::prelude::*;
use gst_base::subclass::prelude::*;

use super::{GngMemoryMessage, GngMemoryMode, GngMemoryScoring};
use crate::core::gng::GngParams;
use crate::core::histogram::{GAIN_ONE, Normalize};
use crate::core::memory::{AlarmRule, FeatureLayout, Memory, Scoring};
use crate::core::model::{self, ModelError};
use crate::core::pose::Pose;
use crate::meta::{HistogramMeta, LIGHT_EVENT_NAME, PoseMeta, ScoreMeta, StripScore};

static CAT: LazyLock<gst::DebugCategory> = LazyLock::new(|| {
    gst::DebugCategory::new(
        "gngmemory",
        gst::DebugColorFlags::empty(),
        Some("Growing Neural Gas visuo-spatial memory"),
    )
});

const DEFAULT_MODE: GngMemoryMode = GngMemoryMode::Detect;
const DEFAULT_MAX_UNITS: u32 = 500;
const DEFAULT_EPSILON_B: f64 = 0.05;
const DEFAULT_EPSILON_N: f64 = 0.0006;
const DEFAULT_LAMBDA: u32 = 100;
const DEFAULT_MAX_AGE: u32 = 50;
const DEFAULT_ALPHA: f64 = 0.5;
const DEFAULT_DECAY: f64 = 0.995;
const DEFAULT_POSE_WEIGHT: f64 = 10.0;
const DEFAULT_ORIENTATION_WEIGHT: f64 = 10.0;
const DEFAULT_THRESHOLD: f64 = 0.0;
const DEFAULT_SENSITIVITY: f64 = 3.0;
const DEFAULT_MESSAGE: GngMemoryMessage = GngMemoryMessage::Changes;
const DEFAULT_CHECKPOINT_INTERVAL: u64 = 0;
const DEFAULT_SEED: u64 = 0;
// Strips: the best detection measured on the test world (plugin-docs/gngmemory.md); the
// paper's is `scoring=paper` with `colorhist columns=1`.
const DEFAULT_SCORING: GngMemoryScoring = GngMemoryScoring::Strips;
const DEFAULT_NEIGHBORS: u32 = 48;
const DEFAULT_SHIFT: u32 = 2;
const DEFAULT_WINDOW: u32 = 6;
const DEFAULT_MIN_FRAMES: u32 = 4;
// The light measured within ±15 %: with colorhist normalize=memory (its default) passes 12 %
// brighter or darker than the learning were not changes on the test worlds, and changed frames
// were found as without it (plugin-docs/colorhist.md).
const DEFAULT_LIGHT_TOLERANCE: f64 = 0.15;
// A new gain is asked of colorhist when it differs by this much (1/65536ths) from the frame's.
const LIGHT_REQUEST_STEP: f64 = GAIN_ONE as f64 / 1000.0;
const MAX_LIGHT_TOLERANCE: f64 = 0.5;
// In adapt mode the memory learns from unchanged frames at this fraction of the rates, so
// that a lasting change is absorbed over many frames, a passing one hardly at all.
const ADAPT_RATE: f32 = 0.1;

#[derive(Debug, Clone)]
struct Settings {
    mode: GngMemoryMode,
    location: Option<String>,
    gng: GngParams,
    pose_weight: f64,
    orientation_weight: f64,
    threshold: f64,
    sensitivity: f64,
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
            pose_weight: DEFAULT_POSE_WEIGHT,
            orientation_weight: DEFAULT_ORIENTATION_WEIGHT,
            threshold: DEFAULT_THRESHOLD,
            sensitivity: DEFAULT_SENSITIVITY,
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
    pose_weight: f64,
    orientation_weight: f64,
    threshold: f64,
    sensitivity: f64,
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
            window: s.window,
            min_frames: s.min_frames,
            gng: s.gng,
            pose_weight: s.pose_weight,
            orientation_weight: s.orientation_weight,
            threshold: s.threshold,
            sensitivity: s.sensitivity,
            message: s.message,
            checkpoint_interval: s.checkpoint_interval,
            seed: s.seed,
        }
    }
}

struct State {
    mode: GngMemoryMode,
    location: PathBuf,
    // None in learn mode until the first frame says what histograms to expect.
    memory: Option<Memory>,
    frames_learned: u64,
    // Changes not yet written to the model file.
    dirty: bool,
    last_checkpoint: Option<gst::ClockTime>,
    warned_uncalibrated: bool,
    // The last frames' decisions, for the alarm rule.
    alarm: AlarmRule,
}

#[derive(Default)]
pub struct GngMemory {
    settings: Mutex<Settings>,
    state: Mutex<Option<State>>,
    // Read-only properties, kept apart so reading them never waits for a frame.
    units: std::sync::atomic::AtomicU32,
    frames_learned: std::sync::atomic::AtomicU64,
}

fn writes_model(mode: GngMemoryMode) -> bool {
    mode != GngMemoryMode::Detect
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
                glib::ParamSpecUInt::builder("max-units")
                    .nick("Maximum units")
                    .blurb("The memory never grows past this many units (the paper: 497)")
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
                    .blurb("A frame scoring above this is changed; 0 = automatic, per unit, from the calibration")
                    .minimum(0.0)
                    .maximum(f64::MAX)
                    .default_value(DEFAULT_THRESHOLD)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecDouble::builder("sensitivity")
                    .nick("Sensitivity")
                    .blurb("The automatic threshold is the unit's calibration mean + this many standard deviations")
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
            "threshold" => s.threshold = value.get().expect("type checked upstream"),
            "sensitivity" => s.sensitivity = value.get().expect("type checked upstream"),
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
            "threshold" => s.threshold.to_value(),
            "sensitivity" => s.sensitivity.to_value(),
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
        let Some(location) = s.location.as_deref().map(PathBuf::from) else {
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
        };
        if writes_model(s.mode) {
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
        let memory = match s.mode {
            GngMemoryMode::Learn if !location.exists() => None,
            _ => Some(model::load(&location).map_err(|e| model_error(&location, e))?),
        };
        if let Some(m) = &memory {
            gst::info!(
                CAT,
                imp = self,
                "Loaded {} units learnt with bins={} blur={} subsample={} columns={} from {}",
                m.units(),
                m.histogram.bins,
                m.histogram.blur,
                m.histogram.subsample,
                m.histogram.columns,
                location.display()
            );
        }
        let mut memory = memory;
        match s.mode {
            GngMemoryMode::Calibrate => {
                if let Some(m) = memory.as_mut() {
                    m.clear_stats();
                }
            }
            GngMemoryMode::Detect | GngMemoryMode::Adapt if s.threshold == 0.0 => {
                let calibrated = memory.as_ref().is_some_and(|m| m.pooled_stats().count >= 2);
                if !calibrated {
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
            }
            _ => {}
        }
        self.units
            .store(memory.as_ref().map_or(0, |m| m.units() as u32), Relaxed);
        self.frames_learned.store(0, Relaxed);
        *self.state.lock().unwrap() = Some(State {
            mode: s.mode,
            location,
            memory,
            frames_learned: 0,
            dirty: false,
            last_checkpoint: None,
            warned_uncalibrated: false,
            alarm: AlarmRule::default(),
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
            state.alarm.reset();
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
        let pose = pose_meta.map(|p| Pose {
            position: [p.x, p.y, p.z],
            orientation: [p.qx, p.qy, p.qz, p.qw],
        });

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
            Memory::new(histogram.params, layout, s.gng, s.seed)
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

        let follows_light = histogram.params.normalize == Normalize::Memory;
        memory
            .set_frame_gain(follows_light.then(|| f64::from(histogram.gain) / f64::from(GAIN_ONE)));
        let mut light_request = None;
        let mut score = None;
        if state.mode == GngMemoryMode::Learn {
            memory.set_gng_params(s.gng);
            memory.learn(&histogram.counts, histogram.pixels, pose.as_ref());
            state.frames_learned += 1;
            state.dirty = true;
        } else if let Some(a) = memory.assess_with(
            &histogram.counts,
            histogram.pixels,
            pose.as_ref(),
            s.scoring,
        ) {
            let auto = memory.auto_threshold(a.unit, s.sensitivity);
            let threshold = if s.threshold > 0.0 {
                Some(s.threshold)
            } else {
                auto
            };
            let changed = match (state.mode, threshold) {
                (GngMemoryMode::Calibrate, _) => false,
                (_, Some(t)) => a.score > t,
                (_, None) => {
                    if !state.warned_uncalibrated {
                        gst::warning!(
                            CAT,
                            imp = self,
                            "Automatic threshold without calibration: nothing is judged changed"
                        );
                        state.warned_uncalibrated = true;
                    }
                    false
                }
            };
            match state.mode {
                GngMemoryMode::Calibrate => {
                    memory.record(a.unit, a.score);
                    state.dirty = true;
                }
                GngMemoryMode::Adapt if !changed => {
                    let mut slow = s.gng;
                    slow.eps_b *= ADAPT_RATE;
                    slow.eps_n *= ADAPT_RATE;
                    memory.set_gng_params(slow);
                    memory.learn(&histogram.counts, histogram.pixels, pose.as_ref());
                    state.frames_learned += 1;
                    state.dirty = true;
                }
                _ => {}
            }
            // Ask colorhist for the gain that undoes the light, when it is a thousandth or
            // more from the one this frame was binned with.
            let wanted = f64::from(GAIN_ONE) / a.light;
            if follows_light && (wanted - f64::from(histogram.gain)).abs() >= LIGHT_REQUEST_STEP {
                light_request = Some(1.0 / a.light);
            }
            let alarm = state.alarm.push(changed, s.window, s.min_frames);
            let pixels = histogram.pixels as f64;
            score = Some(ScoreMeta {
                score: a.score,
                threshold: threshold.unwrap_or(0.0),
                changed,
                unit: a.unit as u32,
                expected: a.expected.iter().map(|&p| (p * pixels) as f32).collect(),
                alarm,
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
            });
        }
        self.units.store(memory.units() as u32, Relaxed);
        self.frames_learned.store(state.frames_learned, Relaxed);

        // Checkpoints in the modes that write the model.
        let mut checkpoint_error = None;
        if s.checkpoint_interval > 0
            && writes_model(state.mode)
            && let Some(pts) = buf.pts()
        {
            let due = state
                .last_checkpoint
                .is_some_and(|last| pts.saturating_sub(last).nseconds() >= s.checkpoint_interval);
            if state.last_checkpoint.is_none() {
                state.last_checkpoint = Some(pts);
            } else if due {
                state.last_checkpoint = Some(pts);
                if let Err(err) = self.save_model(state) {
                    checkpoint_error = Some((state.location.clone(), err));
                }
            }
        }
        drop(guard);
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
                "score {:.4} threshold {:.4} changed {} unit {}",
                score.score,
                score.threshold,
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
