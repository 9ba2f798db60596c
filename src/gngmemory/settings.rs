// SPDX-License-Identifier: MPL-2.0
// gngmemory's settings: the properties' defaults, limits and specs, and the settings a frame
// uses, converted once to the core's types.

use std::sync::LazyLock;

use gst::glib;
use gst::prelude::*;

use super::{
    GngMemoryCameraAxes, GngMemoryGrowth, GngMemoryMessage, GngMemoryMode, GngMemoryScoring,
};
use crate::core::defaults::gngmemory as defaults;
use crate::core::detector::{DEFAULT_MIN_EXPLORED, DecisionSettings, Mode, ThresholdSettings};
use crate::core::gng::GngParams;
use crate::core::memory::Scoring;
use crate::core::memory::coverage::{
    CameraAxes, DEFAULT_FIELD_OF_VIEW, MAX_FIELD_OF_VIEW, MIN_FIELD_OF_VIEW, ViewGeometry,
};
use crate::core::memory::growth::{DEFAULT_INSERTION_FRACTION, Growth};
use crate::core::stream::StreamSettings;

const DEFAULT_MODE: GngMemoryMode = GngMemoryMode::Detect;
// The rest are the core's (`core::defaults`, with why each is what it is), so that what the
// core's tests measure "with the defaults" is what a pipeline does.
const DEFAULT_GROWTH: GngMemoryGrowth = GngMemoryGrowth::Gwr;
const DEFAULT_INSERTION_THRESHOLD: f64 = DEFAULT_INSERTION_FRACTION as f64;
const DEFAULT_MEMORY_BUDGET: u32 = defaults::MEMORY_BUDGET;
const MAX_MEMORY_BUDGET: u32 = 1 << 20;
const DEFAULT_GNG: GngParams = defaults::GNG;
const DEFAULT_MAX_UNITS: u32 = DEFAULT_GNG.max_units;
const DEFAULT_EPSILON_B: f64 = defaults::EPSILON_B;
const DEFAULT_EPSILON_N: f64 = defaults::EPSILON_N;
const DEFAULT_LAMBDA: u32 = DEFAULT_GNG.lambda;
const DEFAULT_MAX_AGE: u32 = DEFAULT_GNG.max_age;
const DEFAULT_ALPHA: f64 = defaults::ALPHA;
const DEFAULT_DECAY: f64 = defaults::DECAY;
const DEFAULT_POSE_WEIGHT: f64 = defaults::POSE_WEIGHT;
const DEFAULT_ORIENTATION_WEIGHT: f64 = defaults::ORIENTATION_WEIGHT;
const DEFAULT_THRESHOLD: f64 = defaults::THRESHOLDS.threshold;
const DEFAULT_FALSE_ALARM_RATE: f64 = defaults::THRESHOLDS.false_alarm_rate;
const MAX_FALSE_ALARM_RATE: f64 = 0.5;
const DEFAULT_SENSITIVITY: f64 = defaults::THRESHOLDS.sensitivity;
const DEFAULT_MESSAGE: GngMemoryMessage = GngMemoryMessage::Changes;
const DEFAULT_CHECKPOINT_INTERVAL: u64 = defaults::CHECKPOINT_INTERVAL;
const DEFAULT_SEED: u64 = defaults::SEED;
const DEFAULT_SCORING: GngMemoryScoring = GngMemoryScoring::Strips;
const DEFAULT_NEIGHBORS: u32 = defaults::NEIGHBORS;
const DEFAULT_SHIFT: u32 = defaults::SHIFT;
const DEFAULT_VERTICAL_SHIFT: u32 = defaults::VERTICAL_SHIFT;
const DEFAULT_WINDOW: u32 = defaults::WINDOW;
const DEFAULT_MIN_FRAMES: u32 = defaults::MIN_FRAMES;
const DEFAULT_LIGHT_TOLERANCE: f64 = defaults::LIGHT_TOLERANCE;
const MAX_LIGHT_TOLERANCE: f64 = 0.5;
const DEFAULT_THUMBNAILS: bool = defaults::THUMBNAILS;
const DEFAULT_CAMERA_AXES: GngMemoryCameraAxes = GngMemoryCameraAxes::Optical;

#[derive(Debug, Clone)]
pub(super) struct Settings {
    pub(super) mode: GngMemoryMode,
    pub(super) location: Option<String>,
    pub(super) gng: GngParams,
    pub(super) growth: GngMemoryGrowth,
    pub(super) insertion_threshold: f64,
    pub(super) memory_budget: u32,
    pub(super) pose_weight: f64,
    pub(super) orientation_weight: f64,
    pub(super) thresholds: ThresholdSettings,
    pub(super) message: GngMemoryMessage,
    pub(super) checkpoint_interval: u64,
    pub(super) seed: u64,
    pub(super) scoring: GngMemoryScoring,
    pub(super) neighbors: u32,
    pub(super) shift: u32,
    pub(super) vertical_shift: u32,
    pub(super) light_tolerance: f64,
    pub(super) window: u32,
    pub(super) min_frames: u32,
    pub(super) thumbnails: bool,
    pub(super) field_of_view: f64,
    pub(super) camera_axes: GngMemoryCameraAxes,
    pub(super) min_explored: f64,
    pub(super) expected_always: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            mode: DEFAULT_MODE,
            location: None,
            gng: DEFAULT_GNG,
            growth: DEFAULT_GROWTH,
            insertion_threshold: DEFAULT_INSERTION_THRESHOLD,
            memory_budget: DEFAULT_MEMORY_BUDGET,
            pose_weight: DEFAULT_POSE_WEIGHT,
            orientation_weight: DEFAULT_ORIENTATION_WEIGHT,
            thresholds: defaults::THRESHOLDS,
            message: DEFAULT_MESSAGE,
            checkpoint_interval: DEFAULT_CHECKPOINT_INTERVAL,
            seed: DEFAULT_SEED,
            scoring: DEFAULT_SCORING,
            neighbors: DEFAULT_NEIGHBORS,
            shift: DEFAULT_SHIFT,
            vertical_shift: DEFAULT_VERTICAL_SHIFT,
            light_tolerance: DEFAULT_LIGHT_TOLERANCE,
            window: DEFAULT_WINDOW,
            min_frames: DEFAULT_MIN_FRAMES,
            thumbnails: DEFAULT_THUMBNAILS,
            field_of_view: DEFAULT_FIELD_OF_VIEW,
            camera_axes: DEFAULT_CAMERA_AXES,
            min_explored: DEFAULT_MIN_EXPLORED,
            expected_always: false,
        }
    }
}

/// The settings a frame uses (all but the location), copied without allocating.
#[derive(Clone, Copy)]
pub(super) struct FrameSettings {
    /// The core's, the new model's camera 4:3 until the caps say its aspect (`with_aspect`).
    pub(super) stream: StreamSettings,
    pub(super) message: GngMemoryMessage,
    field_of_view: f64,
}

impl FrameSettings {
    /// A new model's camera for frames `aspect` (height / width) high.
    pub(super) fn with_aspect(mut self, aspect: f64) -> Self {
        self.stream.geometry =
            ViewGeometry::new(self.stream.geometry.axes, self.field_of_view, aspect);
        self
    }
}

impl From<&Settings> for FrameSettings {
    fn from(s: &Settings) -> Self {
        let axes = match s.camera_axes {
            GngMemoryCameraAxes::Optical => CameraAxes::Optical,
            GngMemoryCameraAxes::ForwardX => CameraAxes::ForwardX,
        };
        let stream = StreamSettings {
            scoring: match s.scoring {
                GngMemoryScoring::Paper => Scoring::Paper,
                GngMemoryScoring::Strips => Scoring::Strips {
                    neighbors: s.neighbors as usize,
                    shift: s.shift as usize,
                    vertical_shift: s.vertical_shift as usize,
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
            gng: s.gng,
            pose_weight: s.pose_weight,
            orientation_weight: s.orientation_weight,
            geometry: ViewGeometry::new(axes, s.field_of_view, 0.75),
            decision: DecisionSettings {
                thresholds: s.thresholds,
                window: s.window,
                min_frames: s.min_frames,
                min_explored: s.min_explored,
            },
            checkpoint_interval: s.checkpoint_interval,
            seed: s.seed,
            thumbnails: s.thumbnails,
            expected_always: s.expected_always,
        };
        FrameSettings {
            stream,
            message: s.message,
            field_of_view: s.field_of_view,
        }
    }
}

pub(super) fn core_mode(mode: GngMemoryMode) -> Mode {
    match mode {
        GngMemoryMode::Learn => Mode::Learn,
        GngMemoryMode::Calibrate => Mode::Calibrate,
        GngMemoryMode::Detect => Mode::Detect,
        GngMemoryMode::Adapt => Mode::Adapt,
    }
}

impl Settings {
    /// Sets the property `name` (a settable one, its type checked by GObject).
    pub(super) fn set(&mut self, name: &str, value: &glib::Value) {
        let f32v = || value.get::<f64>().expect("type checked upstream") as f32;
        match name {
            "mode" => self.mode = value.get().expect("type checked upstream"),
            "model-location" => self.location = value.get().expect("type checked upstream"),
            "max-units" => self.gng.max_units = value.get().expect("type checked upstream"),
            "epsilon-b" => self.gng.eps_b = f32v(),
            "epsilon-n" => self.gng.eps_n = f32v(),
            "lambda" => self.gng.lambda = value.get().expect("type checked upstream"),
            "max-age" => self.gng.max_age = value.get().expect("type checked upstream"),
            "alpha" => self.gng.alpha = f32v(),
            "decay" => self.gng.decay = f32v(),
            "pose-weight" => self.pose_weight = value.get().expect("type checked upstream"),
            "orientation-weight" => {
                self.orientation_weight = value.get().expect("type checked upstream")
            }
            "growth" => self.growth = value.get().expect("type checked upstream"),
            "insertion-threshold" => {
                self.insertion_threshold = value.get().expect("type checked upstream")
            }
            "memory-budget" => self.memory_budget = value.get().expect("type checked upstream"),
            "threshold" => self.thresholds.threshold = value.get().expect("type checked upstream"),
            "false-alarm-rate" => {
                self.thresholds.false_alarm_rate = value.get().expect("type checked upstream")
            }
            "sensitivity" => {
                self.thresholds.sensitivity = value.get().expect("type checked upstream")
            }
            "message" => self.message = value.get().expect("type checked upstream"),
            "checkpoint-interval" => {
                self.checkpoint_interval = value.get().expect("type checked upstream")
            }
            "seed" => self.seed = value.get().expect("type checked upstream"),
            "scoring" => self.scoring = value.get().expect("type checked upstream"),
            "neighbors" => self.neighbors = value.get().expect("type checked upstream"),
            "shift" => self.shift = value.get().expect("type checked upstream"),
            "vertical-shift" => self.vertical_shift = value.get().expect("type checked upstream"),
            "light-tolerance" => self.light_tolerance = value.get().expect("type checked upstream"),
            "window" => self.window = value.get().expect("type checked upstream"),
            "min-frames" => self.min_frames = value.get().expect("type checked upstream"),
            "thumbnails" => self.thumbnails = value.get().expect("type checked upstream"),
            "field-of-view" => self.field_of_view = value.get().expect("type checked upstream"),
            "camera-axes" => self.camera_axes = value.get().expect("type checked upstream"),
            "min-explored" => self.min_explored = value.get().expect("type checked upstream"),
            "expected-always" => self.expected_always = value.get().expect("type checked upstream"),
            _ => unimplemented!(),
        }
    }

    /// The property `name`, if it is a setting (not a read-only count).
    pub(super) fn get(&self, name: &str) -> Option<glib::Value> {
        Some(match name {
            "mode" => self.mode.to_value(),
            "model-location" => self.location.to_value(),
            "max-units" => self.gng.max_units.to_value(),
            "epsilon-b" => f64::from(self.gng.eps_b).to_value(),
            "epsilon-n" => f64::from(self.gng.eps_n).to_value(),
            "lambda" => self.gng.lambda.to_value(),
            "max-age" => self.gng.max_age.to_value(),
            "alpha" => f64::from(self.gng.alpha).to_value(),
            "decay" => f64::from(self.gng.decay).to_value(),
            "pose-weight" => self.pose_weight.to_value(),
            "orientation-weight" => self.orientation_weight.to_value(),
            "growth" => self.growth.to_value(),
            "insertion-threshold" => self.insertion_threshold.to_value(),
            "memory-budget" => self.memory_budget.to_value(),
            "threshold" => self.thresholds.threshold.to_value(),
            "false-alarm-rate" => self.thresholds.false_alarm_rate.to_value(),
            "sensitivity" => self.thresholds.sensitivity.to_value(),
            "message" => self.message.to_value(),
            "checkpoint-interval" => self.checkpoint_interval.to_value(),
            "seed" => self.seed.to_value(),
            "scoring" => self.scoring.to_value(),
            "neighbors" => self.neighbors.to_value(),
            "shift" => self.shift.to_value(),
            "vertical-shift" => self.vertical_shift.to_value(),
            "light-tolerance" => self.light_tolerance.to_value(),
            "window" => self.window.to_value(),
            "thumbnails" => self.thumbnails.to_value(),
            "min-frames" => self.min_frames.to_value(),
            "field-of-view" => self.field_of_view.to_value(),
            "camera-axes" => self.camera_axes.to_value(),
            "min-explored" => self.min_explored.to_value(),
            "expected-always" => self.expected_always.to_value(),
            _ => return None,
        })
    }
}

/// The element's properties: every setting, then the read-only counts.
pub(super) fn properties() -> &'static [glib::ParamSpec] {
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
        glib::ParamSpecDouble::builder("field-of-view")
            .nick("Field of view")
            .blurb("Degrees across the frame that the camera sees, for which cells a nearby unit saw (a new model only; a loaded one keeps its own, with the aspect of the frames it learnt)")
            .minimum(MIN_FIELD_OF_VIEW)
            .maximum(MAX_FIELD_OF_VIEW)
            .default_value(DEFAULT_FIELD_OF_VIEW)
            .mutable_ready()
            .build(),
        glib::ParamSpecEnum::builder_with_default("camera-axes", DEFAULT_CAMERA_AXES)
            .nick("Camera axes")
            .blurb("How the poses' orientation lies on the camera: optical (z forward, x right, y down) or forward-x (x forward, y left, z up); a new model only")
            .mutable_ready()
            .build(),
        glib::ParamSpecDouble::builder("min-explored")
            .nick("Minimum explored")
            .blurb("With a pose and scoring=strips: a frame with a smaller share of its cells seen by a nearby unit is judged unexplored, not changed")
            .minimum(0.0)
            .maximum(1.0)
            .default_value(DEFAULT_MIN_EXPLORED)
            .mutable_playing()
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
        glib::ParamSpecUInt::builder("vertical-shift")
            .nick("Vertical shift")
            .blurb("With scoring=strips and colorhist rows > 1: how many rows up or down a cell may match (a tilt of the head)")
            .minimum(0)
            .maximum(7)
            .default_value(DEFAULT_VERTICAL_SHIFT)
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
        glib::ParamSpecBoolean::builder("expected-always")
            .nick("Expected counts always")
            .blurb("Put the expected counts in the score meta of every frame scored, not only of those judged changed (changeoverlay always=true asks for them itself)")
            .default_value(false)
            .mutable_playing()
            .build(),
        glib::ParamSpecBoolean::builder("thumbnails")
            .nick("Thumbnails")
            .blurb("Keep a small picture (160 px wide JPEG) of what each unit saw, in the model, for events' reference images (raw video in a format colorhist reads)")
            .default_value(DEFAULT_THUMBNAILS)
            .mutable_ready()
            .build(),
        glib::ParamSpecUInt64::builder("thumbnail-bytes")
            .nick("Thumbnail bytes")
            .blurb("Bytes the units' thumbnails take, apart from model-bytes")
            .read_only()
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_unset_properties_are_the_cores_defaults() {
        let frame = FrameSettings::from(&Settings::default()).with_aspect(0.5625);
        assert_eq!(frame.stream, defaults::stream(0.5625));
        assert_eq!(core_mode(DEFAULT_MODE), Mode::Detect);
    }
}
