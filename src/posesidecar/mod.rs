// SPDX-License-Identifier: MPL-2.0
/**
 * SECTION:element-posesidecar
 *
 * Attaches the camera's pose to every buffer as a `GstNoveltyPoseMeta`, read from a sidecar
 * file of timestamped poses: a SLAM system's trajectory (TUM RGB-D format, as ORB-SLAM
 * writes), a tracker's log or a robot's odometry (CSV), or a dataset's ground truth (EuRoC
 * MAV, times in nanoseconds: use `time-base=first-sample`; KITTI odometry, with its times file
 * in `times-location`), or a ROS 2 bag (MCAP: `geometry_msgs/msg/PoseStamped`,
 * `PoseWithCovarianceStamped`, `nav_msgs/msg/Odometry`, or `/tf` with the camera's `frame` and
 * the fixed `parent`, its chain of transforms composed). The pose at each buffer's stream time
 * (plus `time-offset`) is interpolated linearly in position and by slerp in orientation
 * between the two samples around it; where those are further apart than `max-gap`, or the
 * buffer lies outside the file's span, no pose is attached.
 *
 * ## Example pipeline
 * |[
 * gst-launch-1.0 filesrc location=walk.mp4 ! decodebin ! posesidecar location=walk.tum \
 *     ! colorhist ! fakesink
 * ]|
 *
 * Since: plugins-rs-0.1.0
 */
use gst::glib;
use gst::prelude::*;

mod imp;

glib::wrapper! {
    pub struct PoseSidecar(ObjectSubclass<imp::PoseSidecar>)
        @extends gst_base::BaseTransform, gst::Element, gst::Object;
}

/// How the file's layout is chosen.
#[derive(Debug, Eq, PartialEq, Ord, PartialOrd, Hash, Clone, Copy, glib::Enum)]
#[repr(u32)]
#[enum_type(name = "GstPoseSidecarFormat")]
pub enum PoseSidecarFormat {
    #[enum_value(name = "Decide from the content", nick = "auto")]
    Auto = 0,
    #[enum_value(name = "TUM RGB-D: timestamp tx ty tz qx qy qz qw", nick = "tum")]
    Tum = 1,
    #[enum_value(
        name = "CSV with a header: time,x,y,z,qx,qy,qz,qw or time,x,y,yaw",
        nick = "csv"
    )]
    Csv = 2,
    #[enum_value(
        name = "EuRoC MAV ground truth: #timestamp [ns], p_RS_R_x..z, q_RS_w, q_RS_x..z, ...",
        nick = "euroc"
    )]
    Euroc = 3,
    #[enum_value(
        name = "KITTI odometry poses: a 3x4 matrix [R|t] a line, times from times-location",
        nick = "kitti"
    )]
    Kitti = 4,
    #[enum_value(
        name = "ROS 2 bag (MCAP): a pose topic, or /tf from parent to frame",
        nick = "mcap"
    )]
    Mcap = 5,
    #[enum_value(
        name = "A PTZ camera at a fixed place: time,pan,tilt,zoom (degrees; ONVIF's normalised \
                values with ptz-limits)",
        nick = "ptz"
    )]
    Ptz = 6,
}

/// How the file's timestamps map to the video's stream time.
#[derive(Debug, Eq, PartialEq, Ord, PartialOrd, Hash, Clone, Copy, glib::Enum)]
#[repr(u32)]
#[enum_type(name = "GstPoseSidecarTimeBase")]
pub enum PoseSidecarTimeBase {
    #[enum_value(name = "File time 0 is stream time 0", nick = "stream")]
    Stream = 0,
    #[enum_value(
        name = "The file's first sample is stream time 0 (for epoch timestamps)",
        nick = "first-sample"
    )]
    FirstSample = 1,
}

pub fn register(plugin: &gst::Plugin) -> Result<(), glib::BoolError> {
    gst::Element::register(
        Some(plugin),
        "posesidecar",
        gst::Rank::NONE,
        PoseSidecar::static_type(),
    )
}
