// SPDX-License-Identifier: MPL-2.0
use std::path::PathBuf;
use std::sync::{LazyLock, Mutex};

use gst::glib;
use gst::prelude::*;
use gst::subclass::prelude::*;
use gst_base::prelude::*;
use gst_base::subclass::prelude::*;

use super::settings::{self, FrameSettings, Settings, core_mode};
use super::{GngMemoryMessage, GngMemoryMode};
use crate::core::detector::Mode;
use crate::core::histogram::{Balance, Gain, GridView};
use crate::core::memory::thumbnails::{THUMBNAIL_QUALITY, THUMBNAIL_WIDTH};
use crate::core::model::{self, ModelError, OpenError};
use crate::core::stream::{FrameInput, Stream, StreamError};
use crate::meta::{HistogramMeta, MetaError, PoseMeta, ReferenceMeta, ScoreMeta, light_event};
use crate::video::RawVideo;

static CAT: LazyLock<gst::DebugCategory> = LazyLock::new(|| {
    gst::DebugCategory::new(
        "gngmemory",
        gst::DebugColorFlags::empty(),
        Some("Growing Neural Gas visuo-spatial memory"),
    )
});

struct State {
    location: PathBuf,
    // The memory and the decisions of this stream.
    stream: Stream,
    // A pose meta was refused (said once a stream; each such frame goes on without a pose).
    warned_pose: bool,
    // A zoomed frame came in a mode that learns (said once a stream: it is not learnt).
    warned_zoom: bool,
    // The writer's lock on the model, in the modes that write it; released at stop.
    _writer_lock: Option<model::WriterLock>,
    // Raw video as negotiated, for thumbnails; None for other caps (no thumbnails then).
    video: Option<RawVideo>,
    // The frames' height over width (4:3 until the caps say), for a new model's camera.
    aspect: f64,
}

/// What judging a frame gave, to attach and to say once the state's lock is released.
struct Judged {
    score: Option<ScoreMeta>,
    reference: Option<ReferenceMeta>,
    // A refused pose meta, the first of the stream.
    pose_error: Option<MetaError>,
    // The zoom of the stream's first zoomed frame in a mode that learns.
    zoom_not_learnt: Option<f64>,
    // The budget was first filled: the units, and the budget in bytes.
    full: Option<(usize, usize)>,
    warn_uncalibrated: bool,
    light_request: Option<Gain>,
    checkpoint_error: Option<(PathBuf, ModelError)>,
}

#[derive(Default)]
pub struct GngMemory {
    settings: Mutex<Settings>,
    state: Mutex<Option<State>>,
    // Read-only properties, kept apart so reading them never waits for a frame.
    units: std::sync::atomic::AtomicU32,
    frames_learned: std::sync::atomic::AtomicU64,
    model_bytes: std::sync::atomic::AtomicU64,
    thumbnail_bytes: std::sync::atomic::AtomicU64,
    // A changeoverlay downstream marks every frame (`novelty-expected-counts`).
    expected_asked: std::sync::atomic::AtomicBool,
}

/// The element error of a model that cannot be opened: the core's message, in the domain a
/// GStreamer application tells apart (missing, unreadable, busy, bad format, bad settings).
fn open_error(err: OpenError) -> gst::ErrorMessage {
    let text = err.to_string();
    let debug = match err.model_error() {
        Some(e) => format!("{e:?}"),
        None => String::new(),
    };
    macro_rules! error {
        ($domain:expr) => {
            gst::error_msg!($domain, ("{}", text), ["{}", debug])
        };
    }
    match err {
        OpenError::IsDirectory(_) | OpenError::NotWritable(..) | OpenError::LockNotWritable(..) => {
            error!(gst::ResourceError::OpenWrite)
        }
        OpenError::Locked(..) => error!(gst::ResourceError::Busy),
        OpenError::Missing(..) => error!(gst::ResourceError::NotFound),
        OpenError::Unreadable(..) => error!(gst::ResourceError::OpenRead),
        OpenError::Refused(..) => error!(gst::StreamError::Format),
        OpenError::NoCalibration(_) | OpenError::NoCalibrationSamples(_) => {
            error!(gst::LibraryError::Settings)
        }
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
        let Some(memory) = state.stream.memory() else {
            return Ok(());
        };
        model::save(memory, &state.location)?;
        gst::info!(
            CAT,
            imp = self,
            "Saved {} units to {}",
            memory.units(),
            state.location.display()
        );
        state.stream.saved();
        Ok(())
    }

    /// Posts why the frame at `pts` could not be taken: histograms other than the model's, or
    /// a frame the memory could not learn or assess (the memory is then left as it was, and
    /// the stream stops rather than go on without the frame).
    fn stream_error(&self, pts: Option<gst::ClockTime>, e: StreamError) -> gst::FlowError {
        match e {
            StreamError::Histograms { .. } => {
                gst::element_imp_error!(
                    self,
                    gst::StreamError::Format,
                    ("{}", e.to_string().replacen('t', "T", 1))
                )
            }
            StreamError::Frame { action, error } => gst::element_imp_error!(
                self,
                gst::StreamError::Failed,
                (
                    "Cannot {} the frame at {}: {}; the memory is left as it was",
                    action,
                    pts.display(),
                    error
                ),
                ["{error:?}"]
            ),
        }
        gst::FlowError::Error
    }

    /// The histogram meta on `buf`, which every frame must carry.
    fn histogram_of(&self, buf: &gst::BufferRef) -> Result<HistogramMeta, gst::FlowError> {
        match HistogramMeta::read(buf) {
            Ok(Some(h)) => Ok(h),
            Ok(None) => {
                gst::element_imp_error!(
                    self,
                    gst::StreamError::Format,
                    ("The buffers carry no GstNoveltyHistogramMeta: put colorhist upstream \
                         of gngmemory (and no converter or scaler between them)")
                );
                Err(gst::FlowError::Error)
            }
            Err(e) => {
                gst::element_imp_error!(
                    self,
                    gst::StreamError::Format,
                    ("Malformed histogram meta on the buffer: {}", e)
                );
                Err(gst::FlowError::Error)
            }
        }
    }

    /// The frame through the stream, under the state's lock: its outcome, the thumbnail it
    /// is due to become, the figures of the read-only properties, a checkpoint, and what to
    /// say once the lock is released.
    fn judge(
        &self,
        buf: &gst::BufferRef,
        input: &FrameInput<'_>,
        s: &FrameSettings,
        pose_error: Option<MetaError>,
    ) -> Result<Judged, gst::FlowError> {
        use std::sync::atomic::Ordering::Relaxed;
        let mut guard = self.state.lock().unwrap();
        let state = guard.as_mut().ok_or(gst::FlowError::Flushing)?;
        let mut settings = s.with_aspect(state.aspect).stream;
        settings.thumbnails &= state.video.is_some();
        // A PTZ camera's zoomed frame is judged, never learnt (a unit holds every cell of the
        // wide grid): said once a stream, in the modes that learn, under this one lock.
        let zoomed = !GridView::at_zoom(&input.histogram, input.zoom).is_whole(&input.histogram);
        let learns = matches!(state.stream.mode(), Mode::Learn | Mode::Adapt);
        let zoom_not_learnt = (zoomed && learns && !state.warned_zoom).then_some(input.zoom);
        state.warned_zoom |= zoom_not_learnt.is_some();
        let outcome = match state.stream.frame(input, &settings) {
            Ok(o) => o,
            Err(e) => {
                drop(guard);
                return Err(self.stream_error(buf.pts(), e));
            }
        };
        // The thumbnail of the unit this frame now stands for, when it moved it the most.
        if let (Some((unit, moved)), Some(video)) = (outcome.thumbnail_due, &state.video)
            && let Ok(image) = video.rgb(buf, THUMBNAIL_WIDTH)
            && let Ok(jpeg) = image.to_jpeg(THUMBNAIL_QUALITY)
            && let Some(memory) = state.stream.memory_mut()
        {
            memory.set_thumbnail(unit, jpeg, moved);
        }
        let memory = state.stream.memory().expect("made at the first frame");
        let score = outcome
            .assessment
            .zip(outcome.decision)
            .map(|(a, d)| ScoreMeta::of(a, &d));
        // What the memory saw there, on a frame judged changed: an event's reference.
        let reference = score.as_ref().filter(|sc| sc.changed).and_then(|sc| {
            let t = memory.thumbnails().get(sc.unit as usize)?;
            Some(ReferenceMeta {
                unit: sc.unit,
                jpeg: t.jpeg.to_vec(),
            })
        });
        self.thumbnail_bytes
            .store(memory.thumbnails().bytes() as u64, Relaxed);
        let pose_error = pose_error.filter(|_| !state.warned_pose);
        state.warned_pose |= pose_error.is_some();
        let units = memory.units();
        self.units.store(units as u32, Relaxed);
        self.model_bytes.store(memory.heap_bytes() as u64, Relaxed);
        self.frames_learned
            .store(state.stream.frames_learned(), Relaxed);
        let checkpoint_error = outcome
            .checkpoint_due
            .then(|| self.save_model(state).err())
            .flatten()
            .map(|err| (state.location.clone(), err));
        Ok(Judged {
            score,
            reference,
            pose_error,
            zoom_not_learnt,
            full: outcome.first_merge.then_some((units, settings.budget)),
            warn_uncalibrated: outcome.decision.is_some_and(|d| d.warn_uncalibrated),
            light_request: outcome.light_request,
            checkpoint_error,
        })
    }

    /// Says what a frame's judging found to say, without the state's lock: warnings, and the
    /// light asked of colorhist.
    fn tell(&self, judged: &Judged) {
        if let Some(e) = &judged.pose_error {
            gst::element_imp_warning!(
                self,
                gst::StreamError::Format,
                (
                    "Refusing a pose meta: {}; such frames are matched without a pose (said \
                     once a stream)",
                    e
                ),
                ["{e:?}"]
            );
        }
        if let Some(zoom) = judged.zoom_not_learnt {
            gst::warning!(
                CAT,
                imp = self,
                "A frame at zoom {zoom}: frames zoomed in are not learnt, only judged against \
                 what the wide ones learnt; learn on the camera's widest zoom"
            );
        }
        if let Some((units, budget)) = judged.full {
            gst::element_imp_warning!(
                self,
                gst::ResourceError::NoSpaceLeft,
                (
                    "The memory is full ({} units in its budget of {} MiB): from now on the \
                     closest units near each new place are merged to make room; raise \
                     memory-budget to keep more views",
                    units,
                    budget >> 20
                )
            );
        }
        if judged.warn_uncalibrated {
            gst::warning!(
                CAT,
                imp = self,
                "Automatic threshold without calibration: nothing is judged changed"
            );
        }
        if let Some(gain) = judged.light_request {
            gst::trace!(CAT, imp = self, "Asking upstream for gain {gain}");
            // Sent without the state's lock. Nothing upstream need take it.
            let _ = self
                .obj()
                .sink_pad()
                .push_event(light_event(gain, Balance::ONE));
        }
        if let Some((path, err)) = &judged.checkpoint_error {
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
    }

    /// Posts the frame's `novelty` message when `message` asks for it, logs its score and
    /// attaches it to `buf`.
    fn publish(
        &self,
        buf: &mut gst::BufferRef,
        score: ScoreMeta,
        pose: Option<&PoseMeta>,
        histogram: &HistogramMeta,
        message: GngMemoryMessage,
    ) -> Result<(), gst::FlowError> {
        let post = match message {
            GngMemoryMessage::None => false,
            GngMemoryMessage::Changes => score.changed,
            GngMemoryMessage::All => true,
            GngMemoryMessage::Alarms => score.alarm,
        };
        if post {
            self.post_novelty(buf, &score, pose, histogram.params.columns);
        }
        gst::log!(
            CAT,
            imp = self,
            "score {:.4} threshold {:.4} ({}) {} unit {} explored {:.2}",
            score.score,
            score.threshold,
            score.threshold_rule.nick(),
            score.state.nick(),
            score.unit,
            score.explored
        );
        score.add(buf).map_err(|e| {
            gst::element_imp_error!(
                self,
                gst::CoreError::Failed,
                ("Failed to attach the score meta"),
                ["{e}"]
            );
            gst::FlowError::Error
        })
    }

    fn post_novelty(
        &self,
        buf: &gst::BufferRef,
        score: &ScoreMeta,
        pose: Option<&PoseMeta>,
        columns: u32,
    ) {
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
            .field("state", score.state.nick())
            .field("explored", score.explored)
            .field("has-pose", pose.is_some())
            .build();
        if let Some(k) = score.worst_strip() {
            let m = score.strips[k];
            s.set("strip", k as u32);
            s.set("strip-score", f64::from(m.score));
            s.set("match-unit", m.unit);
            s.set("match-strip", m.strip);
            // Cells are numbered row after row of strips.
            let columns = columns.max(1) as i32;
            let (k, j) = (k as i32, m.strip as i32);
            s.set("shift", j % columns - k % columns);
            s.set("vertical-shift", j / columns - k / columns);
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
        settings::properties()
    }

    fn set_property(&self, _id: usize, value: &glib::Value, pspec: &glib::ParamSpec) {
        self.settings.lock().unwrap().set(pspec.name(), value);
        gst::info!(CAT, imp = self, "Set {} to {:?}", pspec.name(), value);
    }

    fn property(&self, _id: usize, pspec: &glib::ParamSpec) -> glib::Value {
        use std::sync::atomic::Ordering::Relaxed;
        match pspec.name() {
            "units" => self.units.load(Relaxed).to_value(),
            "frames-learned" => self.frames_learned.load(Relaxed).to_value(),
            "model-bytes" => self.model_bytes.load(Relaxed).to_value(),
            "thumbnail-bytes" => self.thumbnail_bytes.load(Relaxed).to_value(),
            name => self
                .settings
                .lock()
                .unwrap()
                .get(name)
                .expect("every property is a setting or a count"),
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
        let opened = model::open(&location, mode, s.thresholds.rule()).map_err(open_error)?;
        for stale in &opened.removed {
            gst::info!(
                CAT,
                imp = self,
                "Removed {}, left by a save that was cut short",
                stale.display()
            );
        }
        let memory = opened.memory;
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
        self.units
            .store(memory.as_ref().map_or(0, |m| m.units() as u32), Relaxed);
        self.model_bytes.store(
            memory.as_ref().map_or(0, |m| m.heap_bytes() as u64),
            Relaxed,
        );
        self.frames_learned.store(0, Relaxed);
        *self.state.lock().unwrap() = Some(State {
            location,
            stream: Stream::new(mode, memory),
            warned_pose: false,
            warned_zoom: false,
            _writer_lock: opened.lock,
            video: None,
            aspect: 0.75,
        });
        Ok(())
    }

    fn set_caps(&self, incaps: &gst::Caps, _outcaps: &gst::Caps) -> Result<(), gst::LoggableError> {
        if let Some(state) = self.state.lock().unwrap().as_mut() {
            state.video = RawVideo::from_caps(incaps);
            if let Ok(info) = gst_video::VideoInfo::from_caps(incaps) {
                let par = info.par();
                let width = f64::from(info.width()) * f64::from(par.numer())
                    / f64::from(par.denom().max(1));
                if width > 0.0 {
                    state.aspect = f64::from(info.height()) / width;
                }
            }
        }
        Ok(())
    }

    fn stop(&self) -> Result<(), gst::ErrorMessage> {
        let mut guard = self.state.lock().unwrap();
        let result = match guard.as_mut() {
            Some(state) if state.stream.is_dirty() => {
                let r = self.save(state);
                state.stream.saved();
                r
            }
            _ => Ok(()),
        };
        *guard = None;
        // A changeoverlay asks again when it is negotiated again.
        self.expected_asked
            .store(false, std::sync::atomic::Ordering::Relaxed);
        result
    }

    fn sink_event(&self, event: gst::Event) -> bool {
        if let gst::EventView::FlushStop(_) = event.view()
            && let Some(state) = self.state.lock().unwrap().as_mut()
        {
            // After a seek the last frames are not the ones before this one, nor is their light.
            state.stream.reset();
        }
        if let gst::EventView::Eos(_) = event.view() {
            let mut guard = self.state.lock().unwrap();
            if let Some(state) = guard.as_mut()
                && state.stream.is_dirty()
            {
                // Reported once: a failed save is not retried at stop.
                state.stream.saved();
                if let Err(err) = self.save(state) {
                    drop(guard);
                    self.post_error_message(err);
                }
            }
        }
        self.parent_sink_event(event)
    }

    fn src_event(&self, event: gst::Event) -> bool {
        // Taken here: the counts are made here, and only one element makes them.
        if let Some(always) = crate::meta::expected_counts_asked(&event) {
            use std::sync::atomic::Ordering::Relaxed;
            if self.expected_asked.swap(always, Relaxed) != always {
                gst::debug!(
                    CAT,
                    imp = self,
                    "Expected counts asked for {}",
                    if always {
                        "every frame"
                    } else {
                        "changed frames"
                    }
                );
            }
            return true;
        }
        self.parent_src_event(event)
    }

    fn transform_ip(&self, buf: &mut gst::BufferRef) -> Result<gst::FlowSuccess, gst::FlowError> {
        let mut s = FrameSettings::from(&*self.settings.lock().unwrap());
        s.stream.expected_always |= self
            .expected_asked
            .load(std::sync::atomic::Ordering::Relaxed);
        let histogram = self.histogram_of(buf)?;
        let (pose_meta, pose_error) = match PoseMeta::read(buf) {
            Ok(p) => (p, None),
            Err(e) => {
                gst::warning!(CAT, imp = self, "Ignoring a malformed pose meta: {e}");
                (None, Some(e))
            }
        };
        let input = FrameInput {
            histogram: histogram.params,
            counts: &histogram.counts,
            pixels: histogram.pixels,
            gain: histogram.gain,
            pose: pose_meta.as_ref().map(PoseMeta::pose),
            zoom: histogram.zoom,
            time: buf.pts().map(|t| t.nseconds()),
        };
        let judged = self.judge(buf, &input, &s, pose_error)?;
        self.tell(&judged);
        if let Some(score) = judged.score {
            self.publish(buf, score, pose_meta.as_ref(), &histogram, s.message)?;
        }
        if let Some(reference) = judged.reference {
            reference.add(buf).map_err(|e| {
                gst::element_imp_error!(
                    self,
                    gst::CoreError::Failed,
                    ("Failed to attach the reference meta"),
                    ["{e}"]
                );
                gst::FlowError::Error
            })?;
        }
        Ok(gst::FlowSuccess::Ok)
    }
}
