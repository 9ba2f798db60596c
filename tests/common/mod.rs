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
