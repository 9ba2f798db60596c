// SPDX-License-Identifier: MPL-2.0
//! What gst-plugin-novelty's tests, benchmarks and examples share, and the plugin itself does
//! not ship: the synthetic rooms a moving camera walks through (`world`), the real photographs
//! that paper one of them (`photos`), masks measured against an object's pixels (`masks`), and the plain reference code the fast code is checked
//! and timed against (`reference`).

pub mod chain;
pub mod coloured;
pub mod masks;
pub mod photos;
pub mod reference;
pub mod site;
pub mod tum;
pub mod world;
