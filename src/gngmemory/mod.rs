// SPDX-License-Identifier: MPL-2.0
/**
 * SECTION:element-gngmemory
 *
 * The visuo-spatial memory of Kit, Sullivan and Ballard (IROS 2011): a network of units that
 * learns which colour histograms (`GstNoveltyHistogramMeta`, from `colorhist`) belong where the
 * camera is (`GstNoveltyPoseMeta`, from `posesidecar`, when present), and scores each new
 * frame by how surprising it is for that place: the KL divergence between the frame's
 * histogram and the one the memory expects. The score travels on the buffer as a
 * `GstNoveltyScoreMeta` and on the bus as `novelty` element messages.
 *
 * Modes: `learn` trains on every frame, first scoring it against the memory as it was
 * before the last few seconds of the walk, and keeps the scores of the frames that come back
 * to places it learnt as its own calibration (so one walk makes a model that detects);
 * `calibrate` records, per unit, the scores of a walk of unchanged footage; `detect` scores and decides each frame;
 * `adapt` detects, then learns slowly from the frames judged unchanged. The memory lives in
 * the file named by `model-location`.
 *
 * `growth=gwr` (the default) adds a unit where a frame is further than `insertion-threshold`
 * of its own length from the units that match it, and none on a revisit; `growth=gng` is the
 * paper's, a unit every `lambda` frames. Units are kept sparse and quantised, and the memory
 * stays within `memory-budget` by merging its closest units.
 *
 * `scoring=strips` (with `colorhist columns=12 rows=5`) scores each cell against the cells
 * of the `neighbors` units nearest in pose, shifted by up to `shift` strips and
 * `vertical-shift` rows, and the frame as its worst cell: tolerant of the view shifts of a
 * moving camera. With a pose, only the cells that a unit near the frame saw (its
 * `field-of-view` and `camera-axes` say where each cell looks) are judged; the others are
 * unexplored, and a frame with less than `min-explored` of its cells explored is judged
 * `unexplored`, not changed (`state` in the meta and the message). With `light-tolerance`, the
 * frame's light relative to the memory is measured and, for `colorhist normalize=memory`, sent
 * upstream as a `novelty-light` event whose `gain` colorhist bins the next frames with.
 *
 * The automatic threshold flags `false-alarm-rate` of the unchanged frames at each place, from
 * the calibration scores of the place and its neighbours (`false-alarm-rate=0`: mean +
 * `sensitivity`·σ); `threshold` fixes one instead. `alarm` (meta and message) is raised while
 * `min-frames` of the last `window` frames were judged changed.
 *
 * With `thumbnails` (the default) and raw video, each unit keeps a 160 px JPEG of what it saw,
 * in the model; a frame judged changed carries its unit's as a `GstNoveltyReferenceMeta`, the
 * "before" that `changeevents` writes beside an event's snapshot.
 *
 * ## Example pipelines
 * |[
 * gst-launch-1.0 filesrc location=walk1.mp4 ! decodebin ! posesidecar location=walk1.tum \
 *     ! colorhist ! gngmemory mode=learn model-location=lab.gng ! fakesink
 * gst-launch-1.0 filesrc location=walk2.mp4 ! decodebin ! posesidecar location=walk2.tum \
 *     ! colorhist ! gngmemory mode=calibrate model-location=lab.gng ! fakesink
 * gst-launch-1.0 -m filesrc location=walk3.mp4 ! decodebin ! posesidecar location=walk3.tum \
 *     ! colorhist ! gngmemory mode=detect model-location=lab.gng ! fakesink
 * ]|
 *
 * Since: plugins-rs-0.1.0
 */
use gst::glib;
use gst::prelude::*;

mod imp;
mod settings;

glib::wrapper! {
    pub struct GngMemory(ObjectSubclass<imp::GngMemory>)
        @extends gst_base::BaseTransform, gst::Element, gst::Object;
}

#[derive(Debug, Eq, PartialEq, Ord, PartialOrd, Hash, Clone, Copy, glib::Enum)]
#[repr(u32)]
#[enum_type(name = "GstGngMemoryMode")]
pub enum GngMemoryMode {
    #[enum_value(name = "Learn: train on every frame, score nothing", nick = "learn")]
    Learn = 0,
    #[enum_value(
        name = "Calibrate: frozen model, record per-unit scores of unchanged footage",
        nick = "calibrate"
    )]
    Calibrate = 1,
    #[enum_value(
        name = "Detect: frozen model, score and decide each frame",
        nick = "detect"
    )]
    Detect = 2,
    #[enum_value(
        name = "Adapt: detect, then learn slowly from frames judged unchanged",
        nick = "adapt"
    )]
    Adapt = 3,
}

#[derive(Debug, Eq, PartialEq, Ord, PartialOrd, Hash, Clone, Copy, glib::Enum)]
#[repr(u32)]
#[enum_type(name = "GstGngMemoryMessage")]
pub enum GngMemoryMessage {
    #[enum_value(name = "No messages", nick = "none")]
    None = 0,
    #[enum_value(name = "One for each frame judged changed", nick = "changes")]
    Changes = 1,
    #[enum_value(name = "One for every frame scored", nick = "all")]
    All = 2,
    #[enum_value(
        name = "One for each frame in alarm (min-frames of the last window changed)",
        nick = "alarms"
    )]
    Alarms = 3,
}

#[derive(Debug, Eq, PartialEq, Ord, PartialOrd, Hash, Clone, Copy, glib::Enum)]
#[repr(u32)]
#[enum_type(name = "GstGngMemoryScoring")]
pub enum GngMemoryScoring {
    #[enum_value(
        name = "Paper: the whole histogram against the blend of the units nearest in pose",
        nick = "paper"
    )]
    Paper = 0,
    #[enum_value(
        name = "Strips: each strip against the nearby units' strips under shifts; the worst strip scores",
        nick = "strips"
    )]
    Strips = 1,
}

#[derive(Debug, Eq, PartialEq, Ord, PartialOrd, Hash, Clone, Copy, glib::Enum)]
#[repr(u32)]
#[enum_type(name = "GstGngMemoryGrowth")]
pub enum GngMemoryGrowth {
    #[enum_value(
        name = "GNG: the paper's, a unit every lambda frames while below max-units",
        nick = "gng"
    )]
    Gng = 0,
    #[enum_value(
        name = "GWR: grow when required, a unit where a frame is new, none on a revisit",
        nick = "gwr"
    )]
    Gwr = 1,
}

#[derive(Debug, Eq, PartialEq, Ord, PartialOrd, Hash, Clone, Copy, glib::Enum)]
#[repr(u32)]
#[enum_type(name = "GstGngMemoryCameraAxes")]
pub enum GngMemoryCameraAxes {
    #[enum_value(
        name = "Optical: z forward, x right, y down (TUM, OpenCV, ORB-SLAM, ROS optical frames)",
        nick = "optical"
    )]
    Optical = 0,
    #[enum_value(
        name = "Forward-x: x forward, y left, z up (ROS REP 103 bodies, posesidecar's time,x,y,yaw)",
        nick = "forward-x"
    )]
    ForwardX = 1,
}

pub fn register(plugin: &gst::Plugin) -> Result<(), glib::BoolError> {
    gst::Element::register(
        Some(plugin),
        "gngmemory",
        gst::Rank::NONE,
        GngMemory::static_type(),
    )
}
