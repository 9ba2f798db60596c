// SPDX-License-Identifier: MPL-2.0
/**
 * SECTION:element-colorhist
 *
 * Measures the colour histogram of every frame (paper section III-A) and attaches it to the
 * buffer as a `GstNoveltyHistogramMeta`; the pixels pass through untouched.
 *
 * Each frame is blurred with a (2·blur+1)² box, each of R, G and B is quantised into `bins`
 * equal bins and the pixels are counted, one histogram per cell: `columns` vertical strips,
 * each cut into `rows` (by default 12 strips of 5 cells; `columns=1 rows=1` is the paper's
 * whole frame). YUV
 * input (I420, NV12, YUY2) is converted to RGB per pixel with the stream's colorimetry, so no
 * `videoconvert` is needed in front and a model learnt from RGB works on YUV.
 *
 * Against changes of light or exposure, `normalize` scales every frame's values by a gain
 * before binning: `memory` (the default) by the gain a `novelty-light` upstream event from
 * `gngmemory` asks for, the inverse of the light it measured against its memory (1 until one
 * comes), and each channel by the event's white balance on top of it, when it has one;
 * `gain` so that the frame's mean brightness is mid-grey; `none` not at all (the paper). The
 * gain and the balance travel in the meta, and `changeoverlay` bins the pixels with them.
 *
 * ## Example pipeline
 * |[
 * gst-launch-1.0 videotestsrc num-buffers=100 ! colorhist bins=10 blur=1 ! fakesink
 * ]|
 *
 * Since: plugins-rs-0.1.0
 */
use gst::glib;
use gst::prelude::*;

mod imp;

glib::wrapper! {
    pub struct ColorHist(ObjectSubclass<imp::ColorHist>)
        @extends gst_base::BaseTransform, gst::Element, gst::Object;
}

#[derive(Debug, Eq, PartialEq, Ord, PartialOrd, Hash, Clone, Copy, glib::Enum)]
#[repr(u32)]
#[enum_type(name = "GstNoveltyNormalize")]
pub enum NoveltyNormalize {
    #[enum_value(name = "None: the values as they are (the paper)", nick = "none")]
    None = 0,
    #[enum_value(
        name = "Gain: scale each frame to a fixed mean brightness before binning",
        nick = "gain"
    )]
    Gain = 1,
    #[enum_value(
        name = "Memory: the gain gngmemory downstream measures against its memory, to undo a change of light",
        nick = "memory"
    )]
    Memory = 2,
}

impl From<NoveltyNormalize> for crate::core::histogram::Normalize {
    fn from(n: NoveltyNormalize) -> Self {
        match n {
            NoveltyNormalize::None => crate::core::histogram::Normalize::None,
            NoveltyNormalize::Gain => crate::core::histogram::Normalize::Gain,
            NoveltyNormalize::Memory => crate::core::histogram::Normalize::Memory,
        }
    }
}

impl From<crate::core::histogram::Normalize> for NoveltyNormalize {
    fn from(n: crate::core::histogram::Normalize) -> Self {
        match n {
            crate::core::histogram::Normalize::None => NoveltyNormalize::None,
            crate::core::histogram::Normalize::Gain => NoveltyNormalize::Gain,
            crate::core::histogram::Normalize::Memory => NoveltyNormalize::Memory,
        }
    }
}

pub fn register(plugin: &gst::Plugin) -> Result<(), glib::BoolError> {
    gst::Element::register(
        Some(plugin),
        "colorhist",
        gst::Rank::NONE,
        ColorHist::static_type(),
    )
}
