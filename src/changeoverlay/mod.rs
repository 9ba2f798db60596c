// SPDX-License-Identifier: MPL-2.0
/**
 * SECTION:element-changeoverlay
 *
 * Shows where in the image the change is: the paper's Algorithm 2. For a frame that
 * `gngmemory` judged changed, it compares, bin by bin, the frame's histogram
 * (`GstNoveltyHistogramMeta`) with the one the memory expected (`GstNoveltyScoreMeta`);
 * the bins with a relative excess above `ratio-threshold`, in the cells `gngmemory` found
 * changed, are flagged. With `method=paper` every pixel of a flagged bin is in the change
 * mask; with `method=density` (the default) the pixels whose neighbourhood is mostly the
 * unexpected share of flagged bins are. The mask's 8-connected regions of at least
 * `min-area` pixels are painted,
 * reported as `GstVideoRegionOfInterestMeta`s (roi type `novelty-change`) and in a
 * `novelty-regions` element message. Asked by a `changeevents` downstream (for its
 * snapshots), it keeps the bytes it paints over on the frame (`GstNoveltyUnpaintedMeta`).
 *
 * ## Example pipeline
 * |[
 * gst-launch-1.0 filesrc location=walk.mp4 ! decodebin ! posesidecar location=walk.tum \
 *     ! colorhist ! gngmemory mode=detect model-location=lab.gng ! changeoverlay \
 *     ! videoconvert ! autovideosink
 * ]|
 *
 * Since: plugins-rs-0.1.0
 */
use gst::glib;
use gst::prelude::*;

mod imp;

pub(crate) use imp::ROI_TYPE;

glib::wrapper! {
    pub struct ChangeOverlay(ObjectSubclass<imp::ChangeOverlay>)
        @extends gst_video::VideoFilter, gst_base::BaseTransform, gst::Element, gst::Object;
}

#[derive(Debug, Eq, PartialEq, Ord, PartialOrd, Hash, Clone, Copy, glib::Enum)]
#[repr(u32)]
#[enum_type(name = "GstChangeOverlayMode")]
pub enum ChangeOverlayMode {
    #[enum_value(
        name = "Paint the kept regions in `color`, blended by `alpha`",
        nick = "overlay"
    )]
    Overlay = 0,
    #[enum_value(
        name = "The deviation of each pixel's bin as grey levels, darker = larger",
        nick = "heatmap"
    )]
    Heatmap = 1,
    #[enum_value(name = "Kept regions white, the rest black", nick = "mask")]
    Mask = 2,
}

#[derive(Debug, Eq, PartialEq, Ord, PartialOrd, Hash, Clone, Copy, glib::Enum)]
#[repr(u32)]
#[enum_type(name = "GstChangeOverlayMethod")]
pub enum ChangeOverlayMethod {
    #[enum_value(
        name = "The paper's Algorithm 2: every pixel of a flagged bin in a changed cell",
        nick = "paper"
    )]
    Paper = 0,
    #[enum_value(
        name = "The pixels whose neighbourhood is mostly of colours the memory did not expect there, each weighed by its bin's excess",
        nick = "density"
    )]
    Density = 1,
}

impl From<ChangeOverlayMethod> for crate::core::backprojection::Method {
    fn from(m: ChangeOverlayMethod) -> Self {
        match m {
            ChangeOverlayMethod::Paper => Self::Paper,
            ChangeOverlayMethod::Density => Self::Density,
        }
    }
}

pub fn register(plugin: &gst::Plugin) -> Result<(), glib::BoolError> {
    gst::Element::register(
        Some(plugin),
        "changeoverlay",
        gst::Rank::NONE,
        ChangeOverlay::static_type(),
    )
}
