// SPDX-License-Identifier: MPL-2.0
// What the examples share: reading errors off a pipeline's bus.

/// An error message as one line: the error and, when there is one, its debug detail.
pub fn describe(e: &gst::message::Error) -> String {
    format!(
        "{}{}",
        e.error(),
        e.debug().map(|d| format!(" ({d})")).unwrap_or_default()
    )
}

/// The first error the pipeline posts within five seconds (after a failed state change).
pub fn first_error(pipeline: &gst::Pipeline) -> Option<String> {
    use gst::prelude::*;
    let msg = pipeline
        .bus()?
        .timed_pop_filtered(gst::ClockTime::from_seconds(5), &[gst::MessageType::Error])?;
    match msg.view() {
        gst::MessageView::Error(e) => Some(describe(e)),
        _ => None,
    }
}
