// SPDX-License-Identifier: MPL-2.0
//! gst-plugin-novelty's algorithm core, `novelty-core`: plain Rust, no GStreamer among its
//! dependencies. Each element of the plugin (which re-exports this crate as `gstnovelty::core`)
//! is a thin shell that turns a buffer into a call of one of these modules.

pub mod backprojection;
pub mod colour;
pub mod defaults;
pub mod detector;
pub mod events;
pub mod frame;
pub mod gng;
pub mod histogram;
pub mod math;
pub mod memory;
pub mod model;
pub mod paint;
pub mod pose;
pub mod ros2;
pub mod simd;
pub mod snapshot;
pub mod stream;
