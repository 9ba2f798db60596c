// Shared by the integration tests: plugin registration and the histogram reference.
#![allow(dead_code)]

pub mod reference;
pub mod world;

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
