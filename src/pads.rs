// What the elements' pads share: each is an analyser or tagger with one always-present sink
// and src pad of the same caps.

/// An always sink pad and an always src pad, both with `caps`.
pub(crate) fn same_caps_templates(caps: &gst::Caps) -> Vec<gst::PadTemplate> {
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
