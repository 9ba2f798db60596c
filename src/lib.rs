// SPDX-License-Identifier: MPL-2.0
// gst-plugin-novelty: change detection for moving cameras, after Kit, Sullivan and Ballard,
// "Novelty Detection Using Growing Neural Gas for Visuo-Spatial Memory" (IROS 2011).
#![allow(clippy::non_send_fields_in_send_ty, unused_doc_comments)]

/**
 * plugin-novelty:
 *
 * A visual memory for moving cameras: `colorhist` measures the colours of each frame,
 * `posesidecar` says where the camera was, `gngmemory` learns what belongs where and scores
 * how surprising each frame is, `changeoverlay` shows where the change is, and `changeevents`
 * turns the alarm into events.
 *
 * Since: plugins-rs-0.1.0
 */
use gst::glib;

pub mod changeevents;
pub mod changeoverlay;
pub mod colorhist;
pub use novelty_core as core;
pub mod gngmemory;
pub mod meta;
mod pads;
pub mod posesidecar;
mod video;

fn plugin_init(plugin: &gst::Plugin) -> Result<(), glib::BoolError> {
    meta::register();
    colorhist::register(plugin)?;
    posesidecar::register(plugin)?;
    gngmemory::register(plugin)?;
    changeoverlay::register(plugin)?;
    changeevents::register(plugin)?;
    Ok(())
}

gst::plugin_define!(
    novelty,
    env!("CARGO_PKG_DESCRIPTION"),
    plugin_init,
    concat!(env!("CARGO_PKG_VERSION"), "-", env!("COMMIT_ID")),
    "MPL",
    env!("CARGO_PKG_NAME"),
    env!("CARGO_PKG_NAME"),
    env!("CARGO_PKG_REPOSITORY"),
    env!("BUILD_REL_DATE")
);
