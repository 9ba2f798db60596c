// SPDX-License-Identifier: MPL-2.0
// One stream's judging, frame after frame, in plain Rust: `gngmemory`'s sequence for each
// frame (make the memory at the first frame, check the histograms are those it learnt, score,
// decide, record the calibration, learn or adapt, ask for another light, say when a thumbnail
// or a checkpoint is due), so that the element only turns buffers into calls of `Stream::frame`
// and the outcome into metas and messages.
//
// `learn` scores each frame against the memory as it stood before the frame, leaving out the
// units the last `REVISIT_GAP` of the walk met (test, then train): a frame that comes back to a
// place learnt earlier is scored as a return there, and its score kept as the learning walk's
// own calibration. One walk then makes a model that detects.

use crate::detector::{self, Decision, DecisionSettings, Detector, Judgement, Mode};
use crate::gng::GngParams;
use crate::histogram::{Gain, GridView, HistogramParams, Normalize};
use crate::memory::coverage::{ViewGeometry, views_within};
use crate::memory::features::{FeatureLayout, POSE_DIMS, pose_features};
use crate::memory::growth::Growth;
use crate::memory::light::LightMode;
use crate::memory::{Assessment, FrameError, Memory, Scoring};
use crate::pose::Pose;

/// A learning frame is scored against the units no frame of the last this many nanoseconds of
/// stream time met: 3 s, past which a hand-held camera's return is a return, not its next look.
pub const REVISIT_GAP: u64 = 3_000_000_000;
/// A learning frame is a return to a place when a unit of before the gap is a view within this
/// distance (m) and turn (°) of it: where a new walk is still "the same view".
pub const REVISIT_METRES: f32 = 0.1;
pub const REVISIT_DEGREES: f32 = 10.0;
/// Stream time given a frame without a timestamp, after the one before: 30 fps.
const FRAME_TIME: u64 = 33_333_333;

/// One frame as the memory takes it.
#[derive(Clone, Copy, Debug)]
pub struct FrameInput<'a> {
    pub histogram: HistogramParams,
    pub counts: &'a [u32],
    pub pixels: u64,
    /// The gain colorhist scaled the values by.
    pub gain: Gain,
    pub pose: Option<Pose>,
    /// A PTZ camera's zoom (1: the grid's own view). Zoomed in, the histogram holds the
    /// grid's middle cells only (`GridView::at_zoom`): the frame is judged on them, and not
    /// learnt, as a unit holds every cell.
    pub zoom: f64,
    /// Stream time, ns.
    pub time: Option<u64>,
}

/// The settings a frame is judged with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StreamSettings {
    pub gng: GngParams,
    pub growth: Growth,
    /// Bytes the memory may take.
    pub budget: usize,
    /// A new model's pose weights and camera.
    pub pose_weight: f64,
    pub orientation_weight: f64,
    pub geometry: ViewGeometry,
    pub seed: u64,
    pub scoring: Scoring,
    pub decision: DecisionSettings,
    /// Thumbnails are kept (and the frames' pixels can make them).
    pub thumbnails: bool,
    /// Save every this much stream time in the modes that write (ns; 0: never).
    pub checkpoint_interval: u64,
    /// The expected counts are made for every frame scored, not only those judged changed
    /// (which `changeoverlay` back-projects): for a heat map of every frame, or a reader of
    /// the score meta's `expected`.
    pub expected_always: bool,
}

/// What a frame did.
#[derive(Clone, Debug, Default)]
pub struct Outcome {
    /// In the modes that score: what the memory expected, and how surprising the frame was.
    pub assessment: Option<Assessment>,
    pub decision: Option<Decision>,
    /// The gain to ask colorhist for.
    pub light_request: Option<Gain>,
    /// A thumbnail of this frame is wanted for this unit, which it moved so far.
    pub thumbnail_due: Option<(usize, f32)>,
    /// The modes that write should save the model now.
    pub checkpoint_due: bool,
    /// The memory reached its budget and merged units for the first time this stream.
    pub first_merge: bool,
    /// A learning frame came back to a place learnt before; its score was kept.
    pub revisit: Option<f64>,
}

/// Why a frame could not be taken.
#[derive(Clone, Debug, PartialEq)]
pub enum StreamError {
    /// The frame's histograms are not the ones the model was learnt with (`layout()` of each).
    Histograms { model: String, frame: String },
    /// The memory could not `action` (learn, assess, adapt to) the frame.
    Frame {
        action: &'static str,
        error: FrameError,
    },
}

impl std::fmt::Display for StreamError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StreamError::Histograms { model, frame } => write!(
                f,
                "the model was learnt with histograms of {model}, these have {frame}: set \
                 colorhist to match, or learn a new model"
            ),
            StreamError::Frame { action, error } => {
                write!(
                    f,
                    "cannot {action} the frame: {error}; the memory is left as it was"
                )
            }
        }
    }
}

impl std::error::Error for StreamError {}

/// One stream's memory and decisions.
#[derive(Clone, Debug)]
pub struct Stream {
    mode: Mode,
    // None in learn mode until the first frame says what histograms to expect.
    memory: Option<Memory>,
    detector: Detector,
    frames_learned: u64,
    // Frames taken, for the time of frames without a timestamp.
    frames: u64,
    last_time: Option<u64>,
    // Changes not yet written to the model file.
    dirty: bool,
    warned_full: bool,
}

impl Stream {
    /// A stream in `mode` on `memory` (a loaded model, or none yet in learn mode).
    pub fn new(mode: Mode, memory: Option<Memory>) -> Self {
        Stream {
            mode,
            memory,
            detector: Detector::default(),
            frames_learned: 0,
            frames: 0,
            last_time: None,
            dirty: false,
            warned_full: false,
        }
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    pub fn memory(&self) -> Option<&Memory> {
        self.memory.as_ref()
    }

    pub fn memory_mut(&mut self) -> Option<&mut Memory> {
        self.memory.as_mut()
    }

    pub fn frames_learned(&self) -> u64 {
        self.frames_learned
    }

    /// Whether the memory changed since it was last saved (`saved`).
    pub fn is_dirty(&self) -> bool {
        self.dirty
    }

    pub fn saved(&mut self) {
        self.dirty = false;
    }

    /// Forgets the frames seen and their light (after a flushing seek).
    pub fn reset(&mut self) {
        self.detector.reset();
        if let Some(m) = self.memory.as_mut() {
            m.reset_light();
        }
    }

    /// The frame's stream time, or the one after the last frame's when it has none.
    fn time_of(&mut self, time: Option<u64>) -> u64 {
        let t = time.unwrap_or_else(|| {
            self.last_time
                .map_or(self.frames * FRAME_TIME, |t| t + FRAME_TIME)
        });
        self.frames += 1;
        self.last_time = Some(t);
        t
    }

    /// The memory, made at the first frame, set for this frame's settings; an error when the
    /// frame's histograms are not those it learnt.
    fn memory_for<'m>(
        memory: &'m mut Option<Memory>,
        mode: Mode,
        input: &FrameInput,
        s: &StreamSettings,
    ) -> Result<&'m mut Memory, StreamError> {
        let memory = memory.get_or_insert_with(|| {
            let layout = FeatureLayout {
                hist_dims: input.histogram.len(),
                pose_weight: s.pose_weight as f32,
                orientation_weight: s.orientation_weight as f32,
            };
            let mut m = Memory::new(input.histogram, layout, s.gng, s.growth, s.seed);
            m.set_geometry(s.geometry);
            m
        });
        if !memory.histogram.bins_alike(&input.histogram) {
            return Err(StreamError::Histograms {
                model: memory.histogram.layout(),
                frame: input.histogram.layout(),
            });
        }
        memory.set_growth(s.growth);
        memory.set_gng_params(if mode == Mode::Adapt {
            detector::adapt_params(s.gng)
        } else {
            s.gng
        });
        memory.set_budget(Some(s.budget));
        memory.set_thumbnails_enabled(s.thumbnails);
        Ok(memory)
    }

    /// Takes one frame.
    pub fn frame(
        &mut self,
        input: &FrameInput,
        s: &StreamSettings,
    ) -> Result<Outcome, StreamError> {
        let now = self.time_of(input.time);
        let mode = self.mode;
        let memory = Self::memory_for(&mut self.memory, mode, input, s)?;
        let follows_light = input.histogram.normalize == Normalize::Memory;
        let light = if follows_light {
            LightMode::Upstream { gain: input.gain }
        } else {
            LightMode::Relight
        };
        let pose = input.pose.as_ref();
        let mut out = Outcome::default();
        let mut merged = 0;
        let view = GridView::at_zoom(&input.histogram, input.zoom);
        let whole = view.is_whole(&input.histogram);
        if mode == Mode::Learn && !whole {
            // A unit holds every cell: a zoomed frame is judged against the memory, never
            // learnt (its cells are those a wide frame there shows in more detail).
        } else if mode == Mode::Learn {
            // Test, then train: the frame against the memory before it.
            let since = now.saturating_sub(REVISIT_GAP);
            let before = if pose.is_some() && now >= REVISIT_GAP {
                memory
                    .assess_revisit(input.counts, input.pixels, pose, s.scoring, light, since)
                    .map_err(|error| StreamError::Frame {
                        action: "assess",
                        error,
                    })?
            } else {
                None
            };
            let returned = |a: &Assessment| {
                let Some(pose) = pose else { return false };
                let mut q = [0.0f32; POSE_DIMS];
                pose_features(pose, &memory.layout, memory.geometry().axes, &mut q);
                views_within(
                    &q,
                    memory.gng().weights().pose(a.unit),
                    &memory.layout,
                    REVISIT_METRES,
                    REVISIT_DEGREES,
                )
            };
            if let Some(a) = before.filter(|a| a.explored >= s.decision.min_explored && returned(a))
            {
                memory.record_revisit(a.unit, a.score);
                out.revisit = Some(a.score);
            }
            let (m, thumbnail_due) = learn(memory, input, now, "learn")?;
            merged += m;
            out.thumbnail_due = thumbnail_due;
            self.frames_learned += 1;
            self.dirty = true;
        } else if let Some(mut a) = memory
            .assess_in_view(input.counts, input.pixels, pose, s.scoring, light, view)
            .map_err(|error| StreamError::Frame {
                action: "assess",
                error,
            })?
        {
            let calibrated = s
                .decision
                .thresholds
                .rule()
                .and_then(|rule| memory.threshold(a.unit, rule));
            let d = self.detector.decide(mode, &a, calibrated, &s.decision);
            // Before adapting moves the units they come from.
            if d.changed || s.expected_always {
                memory.fill_expected(input.counts, input.pixels, &mut a);
            }
            if d.record {
                memory.record(a.unit, a.score);
                self.dirty = true;
            }
            if d.learn && whole {
                let (m, thumbnail_due) = learn(memory, input, now, "adapt to")?;
                merged += m;
                out.thumbnail_due = thumbnail_due;
                self.frames_learned += 1;
                self.dirty = true;
            }
            if follows_light {
                out.light_request = detector::light_request(a.light, input.gain);
            }
            out.decision = Some(d);
            out.assessment = Some(a);
        }
        out.first_merge = merged > 0 && !self.warned_full;
        self.warned_full |= out.first_merge;
        out.checkpoint_due = mode.writes_model()
            && input.time.is_some()
            && self.detector.checkpoint_due(now, s.checkpoint_interval);
        Ok(out)
    }
}

/// Learns the frame at stream time `now`: the units merged, and the thumbnail due.
fn learn(
    memory: &mut Memory,
    input: &FrameInput,
    now: u64,
    action: &'static str,
) -> Result<(usize, Option<(usize, f32)>), StreamError> {
    let r = memory
        .learn_at(input.counts, input.pixels, input.pose.as_ref(), Some(now))
        .map_err(|error| StreamError::Frame { action, error })?;
    Ok((r.merged, r.thumbnail_due))
}

impl Decision {
    /// Whether the frame was judged at all (not `unexplored`).
    pub fn judged(&self) -> bool {
        self.state != Judgement::Unexplored
    }
}
