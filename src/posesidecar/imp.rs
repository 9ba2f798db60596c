// SPDX-License-Identifier: MPL-2.0
use std::sync::{LazyLock, Mutex};

use gst::glib;
use gst::prelude::*;
use gst::subclass::prelude::*;
use gst_base::prelude::*;
use gst_base::subclass::prelude::*;

use super::{PoseSidecarFormat, PoseSidecarTimeBase};
use crate::core::pose::{self, PoseAt, PoseError, PoseFormat, PoseTrack, PoseWarning};
use crate::core::ros2::{self, Selection};
use crate::meta::PoseMeta;

static CAT: LazyLock<gst::DebugCategory> = LazyLock::new(|| {
    gst::DebugCategory::new(
        "posesidecar",
        gst::DebugColorFlags::empty(),
        Some("Camera pose from a sidecar file"),
    )
});

const DEFAULT_FORMAT: PoseSidecarFormat = PoseSidecarFormat::Auto;
const DEFAULT_TIME_OFFSET: i64 = 0;
const DEFAULT_TIME_BASE: PoseSidecarTimeBase = PoseSidecarTimeBase::Stream;
const DEFAULT_MAX_GAP: u64 = gst::ClockTime::SECOND.nseconds();
// Parse warnings logged one by one before the rest are only counted.
const MAX_LOGGED_WARNINGS: usize = 10;

#[derive(Debug, Clone)]
struct Settings {
    location: Option<String>,
    times_location: Option<String>,
    format: PoseSidecarFormat,
    time_offset: i64,
    time_base: PoseSidecarTimeBase,
    max_gap: u64,
    topic: Option<String>,
    frame: Option<String>,
    parent: Option<String>,
    ptz_limits: Option<String>,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            location: None,
            times_location: None,
            format: DEFAULT_FORMAT,
            time_offset: DEFAULT_TIME_OFFSET,
            time_base: DEFAULT_TIME_BASE,
            max_gap: DEFAULT_MAX_GAP,
            topic: None,
            frame: None,
            parent: None,
            ptz_limits: None,
        }
    }
}

struct State {
    track: PoseTrack,
    // The last place without a pose that was warned about, so each gap is warned once.
    warned: Option<PoseAt>,
    // Where the previous buffer's pose was found: the next one is usually beside it.
    hint: usize,
}

#[derive(Default)]
pub struct PoseSidecar {
    settings: Mutex<Settings>,
    state: Mutex<Option<State>>,
}

impl PoseSidecar {
    fn load(&self, settings: &Settings) -> Result<PoseTrack, gst::ErrorMessage> {
        let Some(location) = settings.location.as_deref() else {
            return Err(gst::error_msg!(
                gst::ResourceError::NotFound,
                ("No pose file: set the `location` property to a TUM, CSV, EuRoC or KITTI \
                     trajectory, or a ROS 2 bag")
            ));
        };
        let mut track = match bag_files(location, settings.format)? {
            Some(files) => self.load_bag(location, &files, settings)?,
            None => {
                if let Some(p) = [
                    ("topic", &settings.topic),
                    ("frame", &settings.frame),
                    ("parent", &settings.parent),
                ]
                .into_iter()
                .find_map(|(name, v)| v.is_some().then_some(name))
                {
                    return Err(gst::error_msg!(
                        gst::LibraryError::Settings,
                        (
                            "`{}` is for ROS 2 bags (format=mcap), and \"{}\" is not one: \
                             unset it",
                            p,
                            location
                        )
                    ));
                }
                self.load_text(location, settings)?
            }
        };
        if settings.time_base == PoseSidecarTimeBase::FirstSample {
            track.rebase_to_first_sample();
        }
        gst::info!(
            CAT,
            imp = self,
            "Loaded {} poses from {location}, {:.3} s to {:.3} s",
            track.len(),
            track.time(0),
            track.time(track.len() - 1)
        );
        Ok(track)
    }

    /// The poses of a ROS 2 bag: its MCAP `files`.
    fn load_bag(
        &self,
        location: &str,
        files: &[std::path::PathBuf],
        settings: &Settings,
    ) -> Result<PoseTrack, gst::ErrorMessage> {
        let readers = files
            .iter()
            .map(|f| {
                std::fs::File::open(f)
                    .and_then(|file| Ok((file.metadata()?.len(), file)))
                    .map(|(size, file)| (std::io::BufReader::new(file), size))
                    .map_err(|e| open_error(&f.to_string_lossy(), "ROS 2 bag", e))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let selection = Selection {
            topic: settings.topic.clone(),
            frame: settings.frame.clone(),
            parent: settings.parent.clone(),
        };
        let (track, warnings) = ros2::parse_mcap(readers, &selection).map_err(|e| {
            gst::error_msg!(
                gst::StreamError::Format,
                (
                    "Cannot take poses from the ROS 2 bag \"{}\": {}",
                    location,
                    e.message
                )
            )
        })?;
        self.log_warnings(location, &warnings);
        Ok(track)
    }

    /// The poses of a text file: TUM, CSV, EuRoC or KITTI.
    fn load_text(
        &self,
        location: &str,
        settings: &Settings,
    ) -> Result<PoseTrack, gst::ErrorMessage> {
        let text = read_text(location, "Pose")?;
        let format = match settings.format {
            PoseSidecarFormat::Auto => PoseFormat::Auto,
            PoseSidecarFormat::Tum => PoseFormat::Tum,
            PoseSidecarFormat::Csv => PoseFormat::Csv,
            PoseSidecarFormat::Euroc => PoseFormat::Euroc,
            PoseSidecarFormat::Kitti => PoseFormat::Kitti,
            PoseSidecarFormat::Ptz => PoseFormat::Ptz,
            PoseSidecarFormat::Mcap => unreachable!("read as a bag"),
        };
        let limits = match settings.ptz_limits.as_deref() {
            None => None,
            Some(text) => {
                if !matches!(format, PoseFormat::Auto | PoseFormat::Ptz) {
                    return Err(gst::error_msg!(
                        gst::LibraryError::Settings,
                        (
                            "`ptz-limits` is for a PTZ camera's positions (format=ptz or auto), \
                             not format={}: unset it",
                            format!("{:?}", settings.format).to_lowercase()
                        )
                    ));
                }
                Some(pose::PtzLimits::parse(text).map_err(|e| {
                    gst::error_msg!(
                        gst::LibraryError::Settings,
                        ("Invalid `ptz-limits` \"{}\": {}", text, e)
                    )
                })?)
            }
        };
        let malformed = |file: &str, what: &str, err: PoseError| {
            let place = match err.line {
                Some(line) => format!("{file}:{line}"),
                None => file.to_string(),
            };
            gst::error_msg!(
                gst::StreamError::Format,
                ("Malformed {} {}: {}", what, place, err.message),
                ["format {:?}", settings.format]
            )
        };
        let parsed = match settings.times_location.as_deref() {
            // KITTI's poses, at the times of a file of their own.
            Some(times_location) => {
                if !matches!(format, PoseFormat::Auto | PoseFormat::Kitti) {
                    return Err(gst::error_msg!(
                        gst::LibraryError::Settings,
                        (
                            "`times-location` is for KITTI poses (format=kitti or auto), not \
                             format={}: unset it",
                            format!("{:?}", settings.format).to_lowercase()
                        )
                    ));
                }
                let times = pose::parse_times(&read_text(times_location, "Times")?)
                    .map_err(|e| malformed(times_location, "times file", e))?;
                PoseTrack::parse_kitti(&text, &times)
            }
            // ONVIF's normalised positions are a PTZ camera's whatever the header says.
            None if limits.is_some() => PoseTrack::parse_ptz(&text, limits.as_ref()),
            None => PoseTrack::parse(&text, format),
        };
        let (track, warnings) = parsed.map_err(|e| malformed(location, "pose file", e))?;
        self.log_warnings(location, &warnings);
        Ok(track)
    }

    fn log_warnings(&self, location: &str, warnings: &[PoseWarning]) {
        for w in warnings.iter().take(MAX_LOGGED_WARNINGS) {
            match w.line {
                0 => gst::warning!(CAT, imp = self, "{location}: {}", w.message),
                line => gst::warning!(CAT, imp = self, "{location}:{line}: {}", w.message),
            }
        }
        if warnings.len() > MAX_LOGGED_WARNINGS {
            gst::warning!(
                CAT,
                imp = self,
                "{location}: {} more quaternions normalised",
                warnings.len() - MAX_LOGGED_WARNINGS
            );
        }
    }
}

/// The MCAP files of the ROS 2 bag at `location` (a rosbag2 directory, its `.mcap` files in
/// name order, or an `.mcap` file), when it is one; `None` for a text file.
fn bag_files(
    location: &str,
    format: PoseSidecarFormat,
) -> Result<Option<Vec<std::path::PathBuf>>, gst::ErrorMessage> {
    use std::io::Read;
    let path = std::path::Path::new(location);
    let bag_format = matches!(format, PoseSidecarFormat::Auto | PoseSidecarFormat::Mcap);
    if path.is_dir() && bag_format {
        let mut files: Vec<_> = std::fs::read_dir(path)
            .map_err(|e| open_error(location, "ROS 2 bag", e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(gst::error_msg!(
                gst::ResourceError::NotFound,
                (
                    "\"{}\" is a directory without an .mcap file: a ROS 2 bag recorded with \
                     `ros2 bag record -s mcap` holds one",
                    location
                )
            ));
        }
        return Ok(Some(files));
    }
    if format == PoseSidecarFormat::Mcap {
        return Ok(Some(vec![path.to_path_buf()]));
    }
    if format != PoseSidecarFormat::Auto {
        return Ok(None);
    }
    // Auto: an MCAP file says so in its first bytes.
    let mut magic = [0u8; 8];
    let is_mcap = std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut magic))
        .is_ok_and(|()| magic == ros2::MCAP_MAGIC);
    Ok(is_mcap.then(|| vec![path.to_path_buf()]))
}

/// An error opening `path` (`what`: "ROS 2 bag", …), naming it.
fn open_error(path: &str, what: &str, err: std::io::Error) -> gst::ErrorMessage {
    match err.kind() {
        std::io::ErrorKind::NotFound => gst::error_msg!(
            gst::ResourceError::NotFound,
            ("{} \"{}\" does not exist", what, path),
            ["{err}"]
        ),
        _ => gst::error_msg!(
            gst::ResourceError::OpenRead,
            ("Could not read {} \"{}\": {}", what, path, err),
            ["{err:?}"]
        ),
    }
}

/// The text of the file at `path`, or an error naming it (`what`: "Pose" or "Times").
fn read_text(path: &str, what: &str) -> Result<String, gst::ErrorMessage> {
    std::fs::read_to_string(path).map_err(|err| match err.kind() {
        std::io::ErrorKind::NotFound => gst::error_msg!(
            gst::ResourceError::NotFound,
            ("{} file \"{}\" does not exist", what, path),
            ["{err}"]
        ),
        std::io::ErrorKind::InvalidData => gst::error_msg!(
            gst::StreamError::Format,
            (
                "{} file \"{}\" is not a text file (it is not valid UTF-8)",
                what,
                path
            ),
            ["{err}"]
        ),
        _ => gst::error_msg!(
            gst::ResourceError::OpenRead,
            (
                "Could not read {} file \"{}\": {}",
                what.to_lowercase(),
                path,
                err
            ),
            ["{err:?}"]
        ),
    })
}

#[glib::object_subclass]
impl ObjectSubclass for PoseSidecar {
    const NAME: &'static str = "GstPoseSidecar";
    type Type = super::PoseSidecar;
    type ParentType = gst_base::BaseTransform;
}

impl ObjectImpl for PoseSidecar {
    fn properties() -> &'static [glib::ParamSpec] {
        static PROPERTIES: LazyLock<Vec<glib::ParamSpec>> = LazyLock::new(|| {
            vec![
                glib::ParamSpecString::builder("location")
                    .nick("Location")
                    .blurb(
                        "The pose file: a TUM RGB-D trajectory, a CSV with a header, EuRoC's \
                         ground truth, KITTI's poses, a PTZ camera's positions, or a ROS 2 bag \
                         (an MCAP file or a rosbag2 directory)",
                    )
                    .mutable_ready()
                    .build(),
                glib::ParamSpecString::builder("topic")
                    .nick("Topic")
                    .blurb(
                        "For a ROS 2 bag: the topic of the camera's pose (PoseStamped, \
                         PoseWithCovarianceStamped, Odometry or /tf); unset, the bag's only one",
                    )
                    .mutable_ready()
                    .build(),
                glib::ParamSpecString::builder("frame")
                    .nick("Camera frame")
                    .blurb("For /tf in a ROS 2 bag: the camera's frame id")
                    .mutable_ready()
                    .build(),
                glib::ParamSpecString::builder("parent")
                    .nick("Fixed frame")
                    .blurb(
                        "For /tf in a ROS 2 bag: the frame the camera's pose is given in (map, \
                         odom); unset, the root of the camera's chain",
                    )
                    .mutable_ready()
                    .build(),
                glib::ParamSpecString::builder("ptz-limits")
                    .nick("PTZ limits")
                    .blurb(
                        "For format=ptz: the file holds ONVIF's normalised positions (pan and \
                         tilt -1 to 1, zoom 0 to 1), mapped onto the camera's limits \
                         pan-min,pan-max,tilt-min,tilt-max,zoom-min,zoom-max (degrees, zoom \
                         factors), e.g. -170,170,-90,0,1,30; unset, degrees and factors",
                    )
                    .mutable_ready()
                    .build(),
                glib::ParamSpecString::builder("times-location")
                    .nick("Times location")
                    .blurb(
                        "KITTI's times file (times.txt, a time in seconds a line) for the poses \
                         of `location`, one a line",
                    )
                    .mutable_ready()
                    .build(),
                glib::ParamSpecEnum::builder_with_default("format", DEFAULT_FORMAT)
                    .nick("Format")
                    .blurb("The pose file's layout")
                    .mutable_ready()
                    .build(),
                glib::ParamSpecInt64::builder("time-offset")
                    .nick("Time offset")
                    .blurb("Added to each buffer's stream time (ns) before looking up its pose")
                    .default_value(DEFAULT_TIME_OFFSET)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecEnum::builder_with_default("time-base", DEFAULT_TIME_BASE)
                    .nick("Time base")
                    .blurb("How the file's timestamps (seconds) map to stream time")
                    .mutable_ready()
                    .build(),
                glib::ParamSpecUInt64::builder("max-gap")
                    .nick("Maximum gap")
                    .blurb(
                        "No pose where the samples around a buffer are further apart than \
                         this (ns)",
                    )
                    .default_value(DEFAULT_MAX_GAP)
                    .mutable_playing()
                    .build(),
            ]
        });
        PROPERTIES.as_ref()
    }

    fn set_property(&self, _id: usize, value: &glib::Value, pspec: &glib::ParamSpec) {
        let mut settings = self.settings.lock().unwrap();
        match pspec.name() {
            "location" => settings.location = value.get().expect("type checked upstream"),
            "times-location" => {
                settings.times_location = value.get().expect("type checked upstream")
            }
            "format" => settings.format = value.get().expect("type checked upstream"),
            "time-offset" => settings.time_offset = value.get().expect("type checked upstream"),
            "time-base" => settings.time_base = value.get().expect("type checked upstream"),
            "max-gap" => settings.max_gap = value.get().expect("type checked upstream"),
            "topic" => {
                settings.topic = value
                    .get::<Option<String>>()
                    .expect("type checked upstream")
                    .filter(|v| !v.is_empty())
            }
            "frame" => {
                settings.frame = value
                    .get::<Option<String>>()
                    .expect("type checked upstream")
                    .filter(|v| !v.is_empty())
            }
            "parent" => {
                settings.parent = value
                    .get::<Option<String>>()
                    .expect("type checked upstream")
                    .filter(|v| !v.is_empty())
            }
            "ptz-limits" => {
                settings.ptz_limits = value
                    .get::<Option<String>>()
                    .expect("type checked upstream")
                    .filter(|v| !v.trim().is_empty())
            }
            _ => unimplemented!(),
        }
        gst::info!(CAT, imp = self, "Set {} to {:?}", pspec.name(), value);
    }

    fn property(&self, _id: usize, pspec: &glib::ParamSpec) -> glib::Value {
        let settings = self.settings.lock().unwrap();
        match pspec.name() {
            "location" => settings.location.to_value(),
            "times-location" => settings.times_location.to_value(),
            "format" => settings.format.to_value(),
            "time-offset" => settings.time_offset.to_value(),
            "time-base" => settings.time_base.to_value(),
            "max-gap" => settings.max_gap.to_value(),
            "topic" => settings.topic.to_value(),
            "frame" => settings.frame.to_value(),
            "parent" => settings.parent.to_value(),
            "ptz-limits" => settings.ptz_limits.to_value(),
            _ => unimplemented!(),
        }
    }
}

impl GstObjectImpl for PoseSidecar {}

impl ElementImpl for PoseSidecar {
    fn metadata() -> Option<&'static gst::subclass::ElementMetadata> {
        static ELEMENT_METADATA: LazyLock<gst::subclass::ElementMetadata> = LazyLock::new(|| {
            gst::subclass::ElementMetadata::new(
                "Pose sidecar",
                "Filter/Metadata",
                "Attaches the camera pose read from a trajectory file (TUM or CSV) to each \
                 buffer as a GstNoveltyPoseMeta",
                "gst-plugin-novelty developers",
            )
        });
        Some(&*ELEMENT_METADATA)
    }

    fn pad_templates() -> &'static [gst::PadTemplate] {
        crate::pads::any_templates()
    }
}

impl BaseTransformImpl for PoseSidecar {
    const MODE: gst_base::subclass::BaseTransformMode =
        gst_base::subclass::BaseTransformMode::AlwaysInPlace;
    const PASSTHROUGH_ON_SAME_CAPS: bool = false;
    const TRANSFORM_IP_ON_PASSTHROUGH: bool = false;

    fn start(&self) -> Result<(), gst::ErrorMessage> {
        let settings = self.settings.lock().unwrap().clone();
        let track = self.load(&settings)?;
        *self.state.lock().unwrap() = Some(State {
            track,
            warned: None,
            hint: 0,
        });
        Ok(())
    }

    fn stop(&self) -> Result<(), gst::ErrorMessage> {
        *self.state.lock().unwrap() = None;
        Ok(())
    }

    fn transform_ip(&self, buf: &mut gst::BufferRef) -> Result<gst::FlowSuccess, gst::FlowError> {
        let (time_offset, max_gap) = {
            let s = self.settings.lock().unwrap();
            (s.time_offset, s.max_gap)
        };
        let Some(pts) = buf.pts() else {
            gst::debug!(CAT, imp = self, "Buffer without timestamp: no pose");
            return Ok(gst::FlowSuccess::Ok);
        };
        let segment = self.obj().segment();
        let stream_time = segment
            .downcast_ref::<gst::ClockTime>()
            .and_then(|s| s.to_stream_time(pts));
        let Some(stream_time) = stream_time else {
            gst::debug!(
                CAT,
                imp = self,
                "Buffer at {pts} has no stream time: no pose"
            );
            return Ok(gst::FlowSuccess::Ok);
        };
        let t_ns = i128::from(stream_time.nseconds()) + i128::from(time_offset);
        let t = t_ns as f64 / 1e9;

        let mut state_guard = self.state.lock().unwrap();
        let state = state_guard.as_mut().ok_or(gst::FlowError::Flushing)?;
        let at = state
            .track
            .at_near(t, max_gap as f64 / 1e9, &mut state.hint);
        match at {
            PoseAt::Pose { pose, interpolated } => {
                state.warned = None;
                let zoom = state.track.zoom_at(t, state.hint);
                drop(state_guard);
                gst::trace!(CAT, imp = self, "Pose at {t:.6} s: {pose:?}");
                let meta = PoseMeta::from_pose(&pose, interpolated).with_zoom(zoom);
                meta.add(buf).map_err(|e| {
                    gst::element_imp_error!(
                        self,
                        gst::CoreError::Failed,
                        ("Failed to attach the pose meta"),
                        ["{e}"]
                    );
                    gst::FlowError::Error
                })?;
            }
            PoseAt::Gap { before } => {
                if state.warned != Some(at) {
                    let (t0, t1) = (state.track.time(before), state.track.time(before + 1));
                    gst::warning!(
                        CAT,
                        imp = self,
                        "No pose from {t:.3} s: the samples at {t0:.3} s and {t1:.3} s are \
                         {:.3} s apart, more than max-gap",
                        t1 - t0
                    );
                    state.warned = Some(at);
                }
            }
            PoseAt::OutsideSpan => {
                if state.warned != Some(at) {
                    let n = state.track.len();
                    gst::warning!(
                        CAT,
                        imp = self,
                        "No pose from {t:.3} s: outside the file's span, {:.3} s to {:.3} s",
                        state.track.time(0),
                        state.track.time(n - 1)
                    );
                    state.warned = Some(at);
                }
            }
        }
        Ok(gst::FlowSuccess::Ok)
    }
}
