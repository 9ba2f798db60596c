// Shared by the integration tests: plugin registration, pipelines, and (from the testkit
// crate) the test worlds and the histogram reference.
#![allow(dead_code)]

#[allow(unused_imports)]
pub use novelty_testkit::{photos, reference, world};

use std::sync::Once;

/// Initialises GStreamer and registers the plugin statically, once per test binary.
pub fn init() {
    static INIT: Once = Once::new();
    INIT.call_once(|| {
        gst::init().unwrap();
        gstnovelty::plugin_register_static().expect("registering the novelty plugin");
    });
}

/// A pipeline from a gst-launch-1.0 description.
pub fn launch(description: &str) -> gst::Pipeline {
    use gst::prelude::*;
    init();
    gst::parse::launch(description)
        .unwrap_or_else(|e| panic!("{description}: {e}"))
        .downcast::<gst::Pipeline>()
        .expect("a pipeline")
}

/// The appsrc called `name` in `pipeline`.
pub fn app_src(pipeline: &gst::Pipeline, name: &str) -> gst_app::AppSrc {
    use gst::prelude::*;
    pipeline
        .by_name(name)
        .unwrap()
        .downcast()
        .expect("an appsrc")
}

/// The appsink called `name` in `pipeline`.
pub fn app_sink(pipeline: &gst::Pipeline, name: &str) -> gst_app::AppSink {
    use gst::prelude::*;
    pipeline
        .by_name(name)
        .unwrap()
        .downcast()
        .expect("an appsink")
}

/// Calls `f` with a core view of `buffer`'s frame as `info` lays it out.
pub fn with_core_frame<R>(
    buffer: &gst::Buffer,
    info: &gst_video::VideoInfo,
    format: gstnovelty::core::histogram::PixelFormat,
    yuv: gstnovelty::core::histogram::YuvToRgb,
    f: impl FnOnce(&gstnovelty::core::histogram::Frame) -> R,
) -> R {
    use gst_video::prelude::*;
    let frame = gst_video::VideoFrameRef::from_buffer_ref_readable(buffer.as_ref(), info)
        .expect("a mappable frame");
    let n = frame.n_planes() as usize;
    let planes: Vec<&[u8]> = (0..n)
        .map(|p| frame.plane_data(p as u32).unwrap())
        .collect();
    let strides: Vec<usize> = frame.plane_stride()[..n]
        .iter()
        .map(|&s| s as usize)
        .collect();
    let core = gstnovelty::core::histogram::Frame::new(
        format,
        info.width() as usize,
        info.height() as usize,
        &planes,
        &strides,
        yuv,
    )
    .expect("a whole frame");
    f(&core)
}
