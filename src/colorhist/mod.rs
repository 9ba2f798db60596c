/**
 * SECTION:element-colorhist
 *
 * Measures the colour histogram of every frame (paper section III-A) and attaches it to the
 * buffer as a `GstNoveltyHistogramMeta`; the pixels pass through untouched.
 *
 * Each frame is blurred with a (2·blur+1)² box, each of R, G and B is quantised into `bins`
 * equal bins and the pixels are counted, one histogram per vertical strip (`columns`). YUV
 * input (I420, NV12, YUY2) is converted to RGB per pixel with the stream's colorimetry, so no
 * `videoconvert` is needed in front and a model learnt from RGB works on YUV.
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

pub fn register(plugin: &gst::Plugin) -> Result<(), glib::BoolError> {
    gst::Element::register(
        Some(plugin),
        "colorhist",
        gst::Rank::NONE,
        ColorHist::static_type(),
    )
}
