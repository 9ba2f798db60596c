// SPDX-License-Identifier: MPL-2.0
// What the examples share: reading errors off a pipeline's bus.

/// An error message as one line: the error and, when there is one, its debug detail.
pub fn describe(e: &gst::message::Error) -> String {
    one_line(e.error(), e.debug())
}

/// A warning message as one line, as `describe` does errors.
#[allow(dead_code)]
pub fn describe_warning(w: &gst::message::Warning) -> String {
    one_line(w.error(), w.debug())
}

fn one_line(error: gst::glib::Error, debug: Option<gst::glib::GString>) -> String {
    format!(
        "{error}{}",
        debug.map(|d| format!(" ({d})")).unwrap_or_default()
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
