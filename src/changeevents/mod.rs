// SPDX-License-Identifier: MPL-2.0
/**
 * SECTION:element-changeevents
 *
 * Turns the per-frame alarm of `gngmemory` (the `alarm` of its `GstNoveltyScoreMeta`) into
 * events, the shape camera-system users know: one event per incident, with an id that stays
 * the same for its whole life and is unique across restarts (`camera`, the wall-clock time it
 * began, a sequence number). Each event is posted as `novelty-event` element messages: `new`
 * when the alarm rises, `update` while it lasts, when its peak score or its regions grow (at
 * most every `update-interval`), and `end` once the alarm has been down for `end-after`. An
 * event longer than `max-duration` is ended and a new one begun. An event still open at end
 * of stream, a flush or a stop is ended there.
 *
 * An event carries its start, peak and end times (buffer timestamp, stream and running time),
 * the peak score and the unit matched at it, the pose at the peak (`GstNoveltyPoseMeta`, from
 * `posesidecar`), the regions of the peak frame and the union and largest of every region
 * during it (`GstVideoRegionOfInterestMeta`s of type `novelty-change`, from `changeoverlay`
 * upstream), and the units matched. With `location`, each message is also appended to a file
 * as a line of JSON. With `snapshot-dir`, each event leaves `ID.jpg`, the frame at its peak
 * with the regions outlined, written on a thread of its own: unpainted, for it asks a
 * `changeoverlay` upstream to keep what it paints over (`GstNoveltyUnpaintedMeta`).
 *
 * With `mqtt-broker` (`mqtt://HOST[:PORT]`), events are published as camera-system users
 * expect: `PREFIX/CAMERA/events` (JSON `{type, before, after}`), `PREFIX/CAMERA/snapshot` (the
 * peak's JPEG, retained), `PREFIX/CAMERA/state` (`ON`/`OFF`, retained) and `PREFIX/available`
 * (`online`, `offline` also as the last will). With `mqtt-layout=frigate`, Frigate's MQTT API
 * instead: `PREFIX/events` and `PREFIX/reviews` with Frigate's fields and the camera in the
 * payload (each event a tracked object of label `change`), `PREFIX/CAMERA/change` (`ON`/`OFF`)
 * and `PREFIX/CAMERA/change/snapshot`, so that a consumer of Frigate's takes them unchanged.
 * Either way `PREFIX/CAMERA/detect/set` `ON`/`OFF` turns events on and off (`detect`, echoed
 * on `PREFIX/CAMERA/detect/state`) and `PREFIX/CAMERA/snapshot/set` asks for a snapshot of the
 * next frame; with `discovery`, Home Assistant finds the camera as a device of its own (MQTT
 * discovery) with a change sensor, the peak score, the snapshot, a detection switch and a
 * snapshot button. Retained messages are published again on each reconnection, so a
 * restarted broker gets them back. The streaming thread never waits for the
 * network: messages queue up to a bound, the oldest dropped and counted (`mqtt-dropped`), a
 * broker that is down is retried every second, and what it had not acknowledged when the
 * connection was lost is sent again (QoS 1: at least once).
 *
 * A camera covered, turned away or out of focus is a **tamper** event (`kind` `tamper`) rather
 * than a change: while, averaged over `tamper-window`, at least `tamper-share` of the explored
 * cells score above half the threshold. No change event begins or goes on meanwhile.
 *
 * The element passes every buffer on untouched.
 *
 * ## Example pipeline
 * |[
 * gst-launch-1.0 -m filesrc location=walk3.mp4 ! decodebin ! posesidecar location=walk3.tum \
 *     ! colorhist ! gngmemory mode=detect model-location=lab.gng ! changeoverlay \
 *     ! changeevents camera=hall location=events.jsonl ! fakesink
 * ]|
 *
 * Since: plugins-rs-0.1.0
 */
use gst::glib;
use gst::prelude::*;

mod broker;
mod discovery;
mod frigate;
mod imp;
mod messages;
mod mqtt;
mod snapshots;

/// The topics and payloads of `mqtt-broker`.
#[derive(Debug, Eq, PartialEq, Ord, PartialOrd, Hash, Clone, Copy, glib::Enum)]
#[repr(u32)]
#[enum_type(name = "GstChangeEventsMqttLayout")]
pub enum MqttLayout {
    #[enum_value(
        name = "PREFIX/CAMERA/events with the journal's fields, PREFIX/CAMERA/snapshot, \
                PREFIX/CAMERA/state",
        nick = "novelty"
    )]
    Novelty = 0,
    #[enum_value(
        name = "Frigate's MQTT API: PREFIX/events and PREFIX/reviews with Frigate's fields \
                (label change), PREFIX/CAMERA/change, PREFIX/CAMERA/change/snapshot",
        nick = "frigate"
    )]
    Frigate = 1,
}

glib::wrapper! {
    pub struct ChangeEvents(ObjectSubclass<imp::ChangeEvents>)
        @extends gst_base::BaseTransform, gst::Element, gst::Object;
}

pub fn register(plugin: &gst::Plugin) -> Result<(), glib::BoolError> {
    gst::Element::register(
        Some(plugin),
        "changeevents",
        gst::Rank::NONE,
        ChangeEvents::static_type(),
    )
}
