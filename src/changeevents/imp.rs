// SPDX-License-Identifier: MPL-2.0
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, LazyLock, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};

use gst::glib;
use gst::prelude::*;
use gst::subclass::prelude::*;
use gst_base::prelude::*;
use gst_base::subclass::prelude::*;

use super::MqttLayout;
use super::broker::Mqtt;
use super::frigate::WallClock;
use super::messages::{check_name, notice_json, notice_structure, open_journal};
use super::snapshots::{Job, Slot, SnapshotWriter, Snapshots};
use crate::changeoverlay::ROI_TYPE;
use crate::core::detector::Judgement;
use crate::core::events::{
    EventKind, EventSettings, Incidents, Notice, NoticeKind, Observation, Rect,
    TAMPER_CELL_FRACTION, TamperSettings, Times,
};
use crate::core::pose::Pose;
use crate::meta::{MetaError, PoseMeta, ReferenceMeta, ScoreMeta};
use crate::video::RawVideo;

pub(super) static CAT: LazyLock<gst::DebugCategory> = LazyLock::new(|| {
    gst::DebugCategory::new(
        "changeevents",
        gst::DebugColorFlags::empty(),
        Some("Change events out of the novelty alarm"),
    )
});

const DEFAULT_CAMERA: &str = "camera";
const DEFAULT_MQTT_PREFIX: &str = "novelty";
const DEFAULT_MQTT_LAYOUT: MqttLayout = MqttLayout::Novelty;
const DEFAULT_DISCOVERY_PREFIX: &str = "homeassistant";
// Wide enough to tell what changed, small enough for a phone notification.
const DEFAULT_SNAPSHOT_WIDTH: u32 = 1280;

#[derive(Debug, Clone)]
struct Settings {
    camera: String,
    events: EventSettings,
    tamper: TamperSettings,
    location: Option<String>,
    snapshot_dir: Option<String>,
    snapshot_width: u32,
    mqtt_broker: Option<String>,
    mqtt_prefix: String,
    mqtt_layout: MqttLayout,
    discovery: bool,
    discovery_prefix: String,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            camera: DEFAULT_CAMERA.into(),
            events: EventSettings::default(),
            tamper: TamperSettings::default(),
            location: None,
            snapshot_dir: None,
            snapshot_width: DEFAULT_SNAPSHOT_WIDTH,
            mqtt_broker: None,
            mqtt_prefix: DEFAULT_MQTT_PREFIX.into(),
            mqtt_layout: DEFAULT_MQTT_LAYOUT,
            discovery: false,
            discovery_prefix: DEFAULT_DISCOVERY_PREFIX.into(),
        }
    }
}

impl State {
    /// Where snapshots go, when they are taken (snapshot-dir set, and raw video).
    fn snapshot_dir(&self) -> Option<PathBuf> {
        self.snapshots
            .as_ref()
            .filter(|_| self.video.is_some())
            .and_then(|s| s.dir.clone())
    }
}

struct State {
    /// Change and tamper events.
    incidents: Incidents,
    camera: String,
    journal: Option<(PathBuf, BufWriter<File>)>,
    video: Option<RawVideo>,
    snapshots: Option<Snapshots>,
    mqtt: Option<Mqtt>,
    warned_no_score: bool,
    warned_journal: bool,
}

pub struct ChangeEvents {
    settings: Mutex<Settings>,
    /// `detect`: events are raised; the broker's `detect/set` sets it too.
    detect: Arc<AtomicBool>,
    /// A snapshot of the next frame was asked for.
    snapshot_due: Arc<AtomicBool>,
    state: Mutex<Option<State>>,
    /// Events begun since the element was made: the sequence number in their ids.
    started: AtomicU64,
    /// A malformed pose or reference meta was warned about (once a stream).
    warned_meta: AtomicBool,
}

impl Default for ChangeEvents {
    fn default() -> Self {
        ChangeEvents {
            settings: Mutex::default(),
            detect: Arc::new(AtomicBool::new(true)),
            snapshot_due: Arc::new(AtomicBool::new(false)),
            state: Mutex::default(),
            started: AtomicU64::default(),
            warned_meta: AtomicBool::default(),
        }
    }
}

#[glib::object_subclass]
impl ObjectSubclass for ChangeEvents {
    const NAME: &'static str = "GstChangeEvents";
    type Type = super::ChangeEvents;
    type ParentType = gst_base::BaseTransform;
}

impl ObjectImpl for ChangeEvents {
    fn properties() -> &'static [glib::ParamSpec] {
        static PROPERTIES: LazyLock<Vec<glib::ParamSpec>> = LazyLock::new(|| {
            let d = EventSettings::default();
            let d_tamper = TamperSettings::default();
            vec![
                glib::ParamSpecString::builder("camera")
                    .nick("Camera")
                    .blurb("The camera's name: the first part of each event's id")
                    .default_value(Some(DEFAULT_CAMERA))
                    .mutable_ready()
                    .build(),
                glib::ParamSpecUInt64::builder("end-after")
                    .nick("End after")
                    .blurb("An event ends once the alarm has been down this long (ns)")
                    .minimum(1)
                    .default_value(d.end_after)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt64::builder("max-duration")
                    .nick("Maximum duration")
                    .blurb("An event this long is ended and a new one begun (ns; 0: no bound)")
                    .default_value(d.max_duration)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt64::builder("update-interval")
                    .nick("Update interval")
                    .blurb(
                        "Updates of an event, when its peak or regions grow, at most this \
                         often (ns)",
                    )
                    .default_value(d.update_interval)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecDouble::builder("tamper-share")
                    .nick("Tamper share")
                    .blurb(
                        "A tamper event (the camera covered, turned or out of focus) while the \
                         explored cells above the threshold, averaged over tamper-window, are \
                         at least this share of them; no change event begins meanwhile (0: \
                         no tamper events)",
                    )
                    .minimum(0.0)
                    .maximum(1.0)
                    .default_value(d_tamper.share)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt64::builder("tamper-window")
                    .nick("Tamper window")
                    .blurb("The time tamper-share is averaged over (ns)")
                    .minimum(1)
                    .default_value(d_tamper.window)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecString::builder("location")
                    .nick("Location")
                    .blurb(
                        "A file each event message is appended to as a line of JSON (none \
                         when unset)",
                    )
                    .mutable_ready()
                    .build(),
                glib::ParamSpecString::builder("snapshot-dir")
                    .nick("Snapshot directory")
                    .blurb(
                        "A directory (made if missing) for each event's snapshot, ID.jpg: the \
                         frame at its peak, without changeoverlay's paint, the regions \
                         outlined (none when unset)",
                    )
                    .mutable_ready()
                    .build(),
                glib::ParamSpecUInt::builder("snapshot-width")
                    .nick("Snapshot width")
                    .blurb("Snapshots at most this wide, scaled down to it (0: the frame's width)")
                    .default_value(DEFAULT_SNAPSHOT_WIDTH)
                    .mutable_ready()
                    .build(),
                glib::ParamSpecUInt64::builder("snapshots-dropped")
                    .nick("Snapshots dropped")
                    .blurb(
                        "Snapshots of a peak not written because the writer was behind (an \
                         event's final one always is)",
                    )
                    .read_only()
                    .build(),
                glib::ParamSpecString::builder("mqtt-broker")
                    .nick("MQTT broker")
                    .blurb(
                        "Publish events, snapshots and state to this broker, \
                         mqtt://HOST[:PORT] (none when unset)",
                    )
                    .mutable_ready()
                    .build(),
                glib::ParamSpecString::builder("mqtt-prefix")
                    .nick("MQTT prefix")
                    .blurb("The first part of every topic (mqtt-layout says the rest)")
                    .default_value(Some(DEFAULT_MQTT_PREFIX))
                    .mutable_ready()
                    .build(),
                glib::ParamSpecEnum::builder_with_default("mqtt-layout", DEFAULT_MQTT_LAYOUT)
                    .nick("MQTT layout")
                    .blurb(
                        "The topics and payloads: ours, or Frigate's (events and reviews on \
                         PREFIX/events and PREFIX/reviews, the camera in the payload)",
                    )
                    .mutable_ready()
                    .build(),
                glib::ParamSpecBoolean::builder("discovery")
                    .nick("Home Assistant discovery")
                    .blurb(
                        "Announce the camera to Home Assistant (MQTT discovery): a device with \
                         a change binary sensor, a peak score sensor, a snapshot image, a \
                         detection switch and a snapshot button",
                    )
                    .default_value(false)
                    .mutable_ready()
                    .build(),
                glib::ParamSpecString::builder("discovery-prefix")
                    .nick("Discovery prefix")
                    .blurb("Home Assistant's discovery prefix")
                    .default_value(Some(DEFAULT_DISCOVERY_PREFIX))
                    .mutable_ready()
                    .build(),
                glib::ParamSpecBoolean::builder("detect")
                    .nick("Detect")
                    .blurb(
                        "Raise events (frames pass either way; turning it off ends an open \
                         event); PREFIX/CAMERA/detect/set ON or OFF sets it from the broker",
                    )
                    .default_value(true)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt64::builder("mqtt-dropped")
                    .nick("MQTT messages dropped")
                    .blurb(
                        "Messages for the broker dropped, the oldest first, while it could not \
                         take them",
                    )
                    .read_only()
                    .build(),
                glib::ParamSpecUInt64::builder("events")
                    .nick("Events")
                    .blurb("Events begun since the element was made")
                    .read_only()
                    .build(),
            ]
        });
        PROPERTIES.as_ref()
    }

    fn signals() -> &'static [glib::subclass::Signal] {
        static SIGNALS: LazyLock<Vec<glib::subclass::Signal>> = LazyLock::new(|| {
            vec![
                // Removes the camera's device from Home Assistant: its discovery configs are
                // replaced by empty retained messages.
                glib::subclass::Signal::builder("remove-discovery")
                    .action()
                    .class_handler(|args| {
                        let element = args[0].get::<super::ChangeEvents>().expect("the element");
                        element.imp().remove_discovery();
                        None
                    })
                    .build(),
            ]
        });
        SIGNALS.as_ref()
    }

    fn set_property(&self, _id: usize, value: &glib::Value, pspec: &glib::ParamSpec) {
        if pspec.name() == "detect" {
            self.set_detect(value.get().expect("type checked upstream"));
            return;
        }
        let mut s = self.settings.lock().unwrap();
        match pspec.name() {
            "camera" => {
                s.camera = value
                    .get::<Option<String>>()
                    .expect("type checked upstream")
                    .unwrap_or_else(|| DEFAULT_CAMERA.into())
            }
            "end-after" => s.events.end_after = value.get().expect("type checked upstream"),
            "max-duration" => s.events.max_duration = value.get().expect("type checked upstream"),
            "update-interval" => {
                s.events.update_interval = value.get().expect("type checked upstream")
            }
            "tamper-share" => s.tamper.share = value.get().expect("type checked upstream"),
            "tamper-window" => s.tamper.window = value.get().expect("type checked upstream"),
            "location" => s.location = value.get().expect("type checked upstream"),
            "snapshot-dir" => s.snapshot_dir = value.get().expect("type checked upstream"),
            "snapshot-width" => s.snapshot_width = value.get().expect("type checked upstream"),
            "mqtt-broker" => s.mqtt_broker = value.get().expect("type checked upstream"),
            "mqtt-prefix" => {
                s.mqtt_prefix = value
                    .get::<Option<String>>()
                    .expect("type checked upstream")
                    .unwrap_or_else(|| DEFAULT_MQTT_PREFIX.into())
            }
            "mqtt-layout" => s.mqtt_layout = value.get().expect("type checked upstream"),
            "discovery" => s.discovery = value.get().expect("type checked upstream"),
            "discovery-prefix" => {
                s.discovery_prefix = value
                    .get::<Option<String>>()
                    .expect("type checked upstream")
                    .unwrap_or_else(|| DEFAULT_DISCOVERY_PREFIX.into())
            }
            other => unreachable!("no property {other}"),
        }
        gst::info!(CAT, imp = self, "Set {} to {:?}", pspec.name(), value);
    }

    fn property(&self, _id: usize, pspec: &glib::ParamSpec) -> glib::Value {
        let s = self.settings.lock().unwrap();
        match pspec.name() {
            "camera" => s.camera.to_value(),
            "end-after" => s.events.end_after.to_value(),
            "max-duration" => s.events.max_duration.to_value(),
            "update-interval" => s.events.update_interval.to_value(),
            "tamper-share" => s.tamper.share.to_value(),
            "tamper-window" => s.tamper.window.to_value(),
            "location" => s.location.to_value(),
            "snapshot-dir" => s.snapshot_dir.to_value(),
            "snapshot-width" => s.snapshot_width.to_value(),
            "snapshots-dropped" => {
                drop(s);
                self.state
                    .lock()
                    .unwrap()
                    .as_ref()
                    .and_then(|st| st.snapshots.as_ref())
                    .map_or(0, |sn| sn.writer.dropped())
                    .to_value()
            }
            "mqtt-broker" => s.mqtt_broker.to_value(),
            "mqtt-prefix" => s.mqtt_prefix.to_value(),
            "mqtt-layout" => s.mqtt_layout.to_value(),
            "discovery" => s.discovery.to_value(),
            "discovery-prefix" => s.discovery_prefix.to_value(),
            "detect" => self.detect.load(Ordering::Relaxed).to_value(),
            "mqtt-dropped" => {
                drop(s);
                self.state
                    .lock()
                    .unwrap()
                    .as_ref()
                    .and_then(|st| st.mqtt.as_ref())
                    .map_or(0, |m| m.publisher.dropped())
                    .to_value()
            }
            "events" => self.started.load(Ordering::Relaxed).to_value(),
            other => unreachable!("no property {other}"),
        }
    }
}

impl GstObjectImpl for ChangeEvents {}

impl ElementImpl for ChangeEvents {
    fn metadata() -> Option<&'static gst::subclass::ElementMetadata> {
        static ELEMENT_METADATA: LazyLock<gst::subclass::ElementMetadata> = LazyLock::new(|| {
            gst::subclass::ElementMetadata::new(
                "Change events",
                "Filter/Analyzer/Video",
                "Turns the novelty alarm into events (new, update, end) with their times, peak, \
                 pose and regions, as novelty-event messages and JSON lines",
                "gst-plugin-novelty developers",
            )
        });
        Some(&*ELEMENT_METADATA)
    }

    fn pad_templates() -> &'static [gst::PadTemplate] {
        crate::pads::any_templates()
    }
}

impl BaseTransformImpl for ChangeEvents {
    const MODE: gst_base::subclass::BaseTransformMode =
        gst_base::subclass::BaseTransformMode::AlwaysInPlace;
    const PASSTHROUGH_ON_SAME_CAPS: bool = false;
    const TRANSFORM_IP_ON_PASSTHROUGH: bool = false;

    fn start(&self) -> Result<(), gst::ErrorMessage> {
        let s = self.settings.lock().unwrap().clone();
        self.warned_meta.store(false, Ordering::Relaxed);
        // The camera names ids, files and topics; the prefix, topics. A `/` in the camera
        // would make a snapshot's name a path, and MQTT refuses `+` and `#` in topics it
        // publishes to: the client would retry such a message for ever.
        check_name("camera", &s.camera, false)?;
        if s.mqtt_broker.as_deref().is_some_and(|b| !b.is_empty()) {
            check_name("mqtt-prefix", &s.mqtt_prefix, true)?;
            if s.discovery {
                check_name("discovery-prefix", &s.discovery_prefix, true)?;
            }
        }
        let journal = open_journal(s.location.as_deref())?;
        let mqtt = match s.mqtt_broker.as_deref() {
            None | Some("") => None,
            Some(url) => Some(Mqtt::start(
                url,
                s.mqtt_layout,
                &s.mqtt_prefix,
                &s.camera,
                s.discovery.then_some(s.discovery_prefix.as_str()),
                (self.detect.clone(), self.snapshot_due.clone()),
                self.obj().downgrade(),
            )?),
        };
        let snapshot_dir = match s.snapshot_dir.as_deref() {
            None | Some("") => None,
            Some(d) => {
                let dir = PathBuf::from(d);
                std::fs::create_dir_all(&dir).map_err(|e| {
                    gst::error_msg!(
                        gst::ResourceError::OpenWrite,
                        (
                            "Cannot make the snapshot directory \"{}\": {}; set \
                             `snapshot-dir` to a directory that can be written",
                            dir.display(),
                            e
                        ),
                        ["{e:?}"]
                    )
                })?;
                Some(dir)
            }
        };
        let snapshots = (snapshot_dir.is_some() || mqtt.is_some()).then(|| Snapshots {
            dir: snapshot_dir,
            writer: SnapshotWriter::start(self.obj().downgrade(), s.snapshot_width),
            change: Slot::default(),
            tamper: Slot::default(),
        });
        *self.state.lock().unwrap() = Some(State {
            incidents: Incidents::new(s.events, s.tamper),
            camera: s.camera,
            journal,
            video: None,
            snapshots,
            mqtt,
            warned_no_score: false,
            warned_journal: false,
        });
        Ok(())
    }

    fn stop(&self) -> Result<(), gst::ErrorMessage> {
        self.finish();
        // The snapshots queued are written (and queued for MQTT), then what MQTT has queued
        // is sent: once stopped, both are out.
        let state = self.state.lock().unwrap().take();
        if let Some(mut state) = state {
            drop(state.snapshots.take());
            if let Some(mut mqtt) = state.mqtt.take() {
                mqtt.publisher.stop();
            }
        }
        Ok(())
    }

    fn set_caps(&self, incaps: &gst::Caps, _outcaps: &gst::Caps) -> Result<(), gst::LoggableError> {
        let video = RawVideo::from_caps(incaps);
        let mut guard = self.state.lock().unwrap();
        let Some(state) = guard.as_mut() else {
            return Ok(());
        };
        if state.snapshots.as_ref().is_some_and(|s| s.dir.is_some()) && video.is_none() {
            return Err(gst::loggable_error!(
                CAT,
                "snapshot-dir needs raw video in a format colorhist reads, not {incaps}"
            ));
        }
        state.video = video;
        let snapshots = state.snapshots.is_some();
        drop(guard);
        // A changeoverlay upstream then keeps what it paints over, for clean snapshots.
        if snapshots {
            let _ = self
                .obj()
                .sink_pad()
                .push_event(crate::meta::keep_unpainted_event());
        }
        Ok(())
    }

    fn sink_event(&self, event: gst::Event) -> bool {
        if matches!(
            event.view(),
            gst::EventView::Eos(_) | gst::EventView::FlushStop(_)
        ) {
            self.finish();
        }
        self.parent_sink_event(event)
    }

    fn transform_ip(&self, buf: &mut gst::BufferRef) -> Result<gst::FlowSuccess, gst::FlowError> {
        let (events, tamper) = {
            let s = self.settings.lock().unwrap();
            (s.events, s.tamper)
        };
        if self.snapshot_due.swap(false, Ordering::Relaxed) {
            self.snapshot_now(buf);
        }
        if !self.detect.load(Ordering::Relaxed) {
            // Detection off: an open event ends at its last frame in alarm, and no other
            // begins.
            self.finish();
            return Ok(gst::FlowSuccess::Ok);
        }
        let FrameMetas {
            score,
            pose,
            reference,
            regions,
        } = self.frame_metas(buf);
        let times = self.times_of(buf);
        let mut guard = self.state.lock().unwrap();
        let state = guard.as_mut().ok_or(gst::FlowError::Flushing)?;
        state.incidents.set_settings(events, tamper);
        if let (Some(mqtt), Some(times)) = (state.mqtt.as_mut(), times.as_ref())
            && mqtt.clock.is_none()
        {
            let wall = SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0.0, |d| d.as_secs_f64());
            mqtt.clock = Some(WallClock::new(wall, times));
        }
        let (score, times) = match (score, times) {
            (Ok(Some(score)), Some(times)) => (score, times),
            (other, times) => {
                if !state.warned_no_score {
                    state.warned_no_score = true;
                    drop(guard);
                    gst::element_imp_warning!(
                        self,
                        gst::StreamError::Format,
                        (
                            "Frames without {}: they take no part in events; put gngmemory \
                             (mode detect or adapt) upstream (said once)",
                            if times.is_none() {
                                "a timestamp"
                            } else {
                                "a score meta"
                            }
                        ),
                        ["{other:?}"]
                    );
                }
                return Ok(gst::FlowSuccess::Ok);
            }
        };
        // A tampering is most of the view the memory knows changed at once: the share of the
        // cells that rose, of a place explored.
        let share = if score.state == Judgement::Unexplored {
            0.0
        } else {
            score.share_above(TAMPER_CELL_FRACTION)
        };
        let camera = &state.camera;
        let observation = Observation {
            times,
            alarm: score.alarm,
            score: score.score,
            unit: score.unit,
            pose,
            regions: &regions,
            reference: reference.is_some(),
        };
        let notices = state
            .incidents
            .observe(&observation, share, || self.new_id(camera));
        // The ends first, with the peak of the event they end; then this frame, if it is the
        // peak of the event now open; then the new event's and the updates' snapshots.
        let (ends, rest): (Vec<&Notice>, Vec<&Notice>) =
            notices.iter().partition(|n| n.kind == NoticeKind::End);
        ends.iter().for_each(|n| snapshot(state, n));
        keep_peak(state, EventKind::Change, buf, &times, &regions, &reference);
        keep_peak(state, EventKind::Tamper, buf, &times, &[], &None);
        rest.iter().for_each(|n| snapshot(state, n));
        if notices.is_empty() {
            return Ok(gst::FlowSuccess::Ok);
        }
        self.publish(state, &notices);
        let (camera, dir) = (state.camera.clone(), state.snapshot_dir());
        drop(guard);
        for notice in &notices {
            self.post(notice, &camera, dir.as_deref());
        }
        Ok(gst::FlowSuccess::Ok)
    }
}

/// What a frame brings an event.
struct FrameMetas {
    score: Result<Option<ScoreMeta>, MetaError>,
    pose: Option<Pose>,
    reference: Option<std::sync::Arc<[u8]>>,
    regions: Vec<Rect>,
}

/// Keeps a copy of `buf` when it is the peak of the event of `kind` now open, for the event's
/// snapshot (only when a snapshot can be made of it: raw video).
fn keep_peak(
    state: &mut State,
    kind: EventKind,
    buf: &gst::BufferRef,
    times: &Times,
    regions: &[Rect],
    reference: &Option<std::sync::Arc<[u8]>>,
) {
    let open = state.incidents.open(kind);
    if let (Some(snapshots), Some(open), true) =
        (state.snapshots.as_mut(), open, state.video.is_some())
    {
        snapshots.keep(kind, open, buf, times, regions, reference);
    }
}

impl ChangeEvents {
    /// The metas of `buf` an event takes: its score, pose, reference and the regions
    /// changeoverlay found. A malformed pose or reference meta leaves the event without it,
    /// said once (posted before the state is locked: a bus handler may read a property that
    /// locks it).
    fn frame_metas(&self, buf: &gst::BufferRef) -> FrameMetas {
        let mut malformed = None;
        let pose = PoseMeta::read(buf)
            .map_err(|e| malformed = Some(e))
            .ok()
            .flatten()
            .map(|p| p.pose());
        let reference = ReferenceMeta::read(buf)
            .map_err(|e| malformed = Some(e))
            .ok()
            .flatten()
            .map(|r| std::sync::Arc::<[u8]>::from(r.jpeg));
        let regions: Vec<Rect> = buf
            .iter_meta::<gst_video::VideoRegionOfInterestMeta>()
            .filter(|m| m.roi_type() == ROI_TYPE)
            .map(|m| {
                let (x, y, width, height) = m.rect();
                Rect {
                    x,
                    y,
                    width,
                    height,
                }
            })
            .collect();
        if let Some(e) = malformed
            && !self.warned_meta.swap(true, Ordering::Relaxed)
        {
            gst::element_imp_warning!(
                self,
                gst::StreamError::Format,
                (
                    "Ignoring a meta: {}; events go on without it (said once)",
                    e
                )
            );
        }
        FrameMetas {
            score: ScoreMeta::read(buf),
            pose,
            reference,
            regions,
        }
    }

    /// The buffer's timestamp with its stream and running time; `None` without a timestamp.
    fn times_of(&self, buf: &gst::BufferRef) -> Option<Times> {
        let pts = buf.pts()?;
        let segment = self.obj().segment();
        let segment = segment.downcast_ref::<gst::ClockTime>();
        Some(Times {
            timestamp: pts.nseconds(),
            stream_time: segment
                .and_then(|s| s.to_stream_time(pts))
                .map(|t| t.nseconds()),
            running_time: segment
                .and_then(|s| s.to_running_time(pts))
                .map(|t| t.nseconds()),
        })
    }

    /// An id unique across restarts: the camera, the wall-clock time in ms, a sequence number.
    fn new_id(&self, camera: &str) -> String {
        let seq = self.started.fetch_add(1, Ordering::Relaxed) + 1;
        let ms = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_millis());
        format!("{camera}-{ms}-{seq}")
    }

    /// `detect` set, by the property or the broker: said on the broker (retained).
    fn set_detect(&self, on: bool) {
        if self.detect.swap(on, Ordering::Relaxed) == on {
            return;
        }
        gst::info!(
            CAT,
            imp = self,
            "Detection {}",
            if on { "on" } else { "off" }
        );
        if let Some(mqtt) = self
            .state
            .lock()
            .unwrap()
            .as_ref()
            .and_then(|s| s.mqtt.as_ref())
        {
            mqtt.publisher.send(mqtt.commands.detect_state());
        }
    }

    /// A snapshot of `buf` now, as asked on the broker: on the snapshot topic (and nowhere
    /// else: the snapshot directory holds events' snapshots), with the frame's regions.
    fn snapshot_now(&self, buf: &gst::BufferRef) {
        let regions = self.frame_metas(buf).regions;
        let guard = self.state.lock().unwrap();
        let Some(state) = guard.as_ref() else {
            return;
        };
        let (Some(snapshots), Some(video), Some(mqtt)) = (
            state.snapshots.as_ref(),
            state.video.as_ref(),
            state.mqtt.as_ref(),
        ) else {
            return;
        };
        let Ok(buffer) = buf.copy_deep() else {
            return;
        };
        snapshots.writer.submit(
            Job {
                buffer,
                video: video.clone(),
                regions,
                reference: None,
                path: None,
                mqtt: Some((mqtt.publisher.sender(), mqtt.topics.snapshot.clone())),
            },
            false,
        );
    }

    /// `remove-discovery`: the discovery configs replaced by empty retained messages, which
    /// Home Assistant takes as the entities' removal.
    fn remove_discovery(&self) {
        let s = self.settings.lock().unwrap().clone();
        let guard = self.state.lock().unwrap();
        let Some(mqtt) = guard.as_ref().and_then(|st| st.mqtt.as_ref()) else {
            gst::warning!(
                CAT,
                imp = self,
                "remove-discovery: not started with mqtt-broker, nothing to remove"
            );
            return;
        };
        mqtt.remove_discovery(&s.camera, &s.discovery_prefix);
    }

    /// Ends the open event, if any, and says so.
    fn finish(&self) {
        let mut guard = self.state.lock().unwrap();
        let Some(state) = guard.as_mut() else {
            return;
        };
        let notices = state.incidents.finish();
        if notices.is_empty() {
            return;
        }
        notices.iter().for_each(|n| snapshot(state, n));
        let camera = state.camera.clone();
        self.publish(state, &notices);
        let dir = state.snapshot_dir();
        drop(guard);
        for n in &notices {
            self.post(n, &camera, dir.as_deref());
        }
    }

    /// Appends the notices to the journal, if any; a failed write is warned about once and
    /// the events go on (on the bus).
    fn publish(&self, state: &mut State, notices: &[Notice]) {
        let dir = state.snapshot_dir();
        let has_snapshot = state.snapshots.is_some() && state.video.is_some();
        if let Some(mqtt) = state.mqtt.as_mut() {
            for n in notices {
                mqtt.publish(n, &state.camera, dir.as_deref(), has_snapshot);
            }
        }
        let Some((path, journal)) = state.journal.as_mut() else {
            return;
        };
        let mut result = Ok(());
        for n in notices {
            let line = notice_json(n, &state.camera, dir.as_deref()).to_string();
            result = result
                .and_then(|_| writeln!(journal, "{line}"))
                .and_then(|_| journal.flush());
        }
        if let Err(e) = result
            && !state.warned_journal
        {
            state.warned_journal = true;
            gst::element_imp_warning!(
                self,
                gst::ResourceError::Write,
                (
                    "Cannot append events to \"{}\": {}; they are still posted on the bus \
                     (said once)",
                    path.display(),
                    e
                ),
                ["{e:?}"]
            );
        }
    }

    fn post(&self, notice: &Notice, camera: &str, snapshot_dir: Option<&std::path::Path>) {
        gst::debug!(
            CAT,
            imp = self,
            "Event {} {}",
            notice.event.id,
            notice.kind.as_str()
        );
        let s = notice_structure(notice, camera, snapshot_dir);
        let _ = self
            .obj()
            .post_message(gst::message::Element::builder(s).src(&*self.obj()).build());
    }
}

/// Queues the snapshot of `notice`'s event, where snapshots are taken (`Snapshots::due`).
fn snapshot(state: &mut State, notice: &Notice) {
    if let (Some(snapshots), Some(video)) = (state.snapshots.as_mut(), state.video.as_ref()) {
        let mqtt = state
            .mqtt
            .as_ref()
            .map(|m| (m.publisher.sender(), m.topics.snapshot.clone()));
        snapshots.due(notice, video, mqtt);
    }
}
