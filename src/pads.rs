// SPDX-License-Identifier: MPL-2.0
// What the elements' pads share: each is an analyser or tagger with one always-present sink
// and src pad of the same caps.

use std::sync::LazyLock;

use crate::video::FORMATS;

/// An always sink pad and an always src pad, both with `caps`.
fn same_caps_templates(caps: &gst::Caps) -> Vec<gst::PadTemplate> {
    [
        ("src", gst::PadDirection::Src),
        ("sink", gst::PadDirection::Sink),
    ]
    .into_iter()
    .map(|(name, direction)| {
        gst::PadTemplate::new(name, direction, gst::PadPresence::Always, caps)
            .expect("a valid pad template")
    })
    .collect()
}

/// The pads of the elements that read pixels (`colorhist`, `changeoverlay`): raw video in the
/// formats the histogram code reads.
pub(crate) fn video_templates() -> &'static [gst::PadTemplate] {
    static TEMPLATES: LazyLock<Vec<gst::PadTemplate>> = LazyLock::new(|| {
        let caps = gst_video::VideoCapsBuilder::new()
            .format_list(FORMATS.iter().map(|(f, _)| *f))
            .build();
        same_caps_templates(&caps)
    });
    TEMPLATES.as_ref()
}

/// The pads of the elements that only read and write metas (`posesidecar`, `gngmemory`): any
/// caps.
pub(crate) fn any_templates() -> &'static [gst::PadTemplate] {
    static TEMPLATES: LazyLock<Vec<gst::PadTemplate>> =
        LazyLock::new(|| same_caps_templates(&gst::Caps::new_any()));
    TEMPLATES.as_ref()
}
