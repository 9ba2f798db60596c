// SPDX-License-Identifier: MPL-2.0
// changeevents on the broker: the MQTT client of one element, its topics in the layout asked
// for, and each notice as that layout publishes it (ours, or Frigate's events and reviews).

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use gst::glib;
use serde_json::{Value, json};

use super::MqttLayout;
use super::discovery::{self, Topics};
use super::frigate::{self, WallClock};
use super::messages::{notice_json, snapshot_path};
use super::mqtt::{self, Broker, Commands, Message, Publisher};
use crate::core::events::{EventKind, Notice, NoticeKind};

/// MQTT: the publisher, its layout and topics, the discovery configs' topics, the last event
/// and review as published (the `before` of the next), and, for Frigate's times, the wall
/// clock of the stream's first frame.
pub(super) struct Mqtt {
    pub(super) publisher: Publisher,
    layout: MqttLayout,
    pub(super) topics: Topics,
    pub(super) commands: Arc<Commands>,
    discovery: Vec<String>,
    /// By event id: a change and a tamper event can be open at once.
    last: HashMap<String, Value>,
    last_review: HashMap<String, Value>,
    pub(super) clock: Option<WallClock>,
}

impl Mqtt {
    /// Connects to the broker at `url` (in the background) for `camera`: its retained states
    /// (detection on or off, no event open) and, with `discovery_prefix`, Home Assistant's
    /// configs are queued first. `flags` are `detect` and `snapshot_due`, which the broker's
    /// commands set.
    pub fn start(
        url: &str,
        layout: MqttLayout,
        prefix: &str,
        camera: &str,
        discovery_prefix: Option<&str>,
        flags: (Arc<AtomicBool>, Arc<AtomicBool>),
        element: glib::WeakRef<super::ChangeEvents>,
    ) -> Result<Mqtt, gst::ErrorMessage> {
        let broker = Broker::parse(url).map_err(|e| {
            gst::error_msg!(
                gst::ResourceError::Settings,
                (
                    "mqtt-broker \"{}\" is not a broker's address: {}; give \
                     mqtt://HOST[:PORT]",
                    url,
                    e
                )
            )
        })?;
        // Frigate says `stopped` when it stops, and leaves `offline` to its last will.
        let stopped = match layout {
            MqttLayout::Novelty => "offline",
            MqttLayout::Frigate => "stopped",
        };
        let topics = Topics::new(layout, prefix, camera);
        let commands = Arc::new(Commands {
            detect: flags.0,
            snapshot_due: flags.1,
            detect_set: topics.detect_set.clone(),
            detect_state: topics.detect_state.clone(),
            snapshot_set: topics.snapshot_set.clone(),
        });
        let publisher = Publisher::start(
            &broker,
            &mqtt::client_id(camera),
            prefix,
            stopped,
            commands.clone(),
            element,
        )
        .map_err(|e| {
            gst::error_msg!(
                gst::ResourceError::Failed,
                ("Cannot start the MQTT client: {}", e)
            )
        })?;
        // Retained, so kept and published again on each new connection. No event is
        // open at start: the change and tamper states are OFF (as Frigate publishes its
        // counts at 0), so Home Assistant shows off rather than unknown.
        publisher.send(commands.detect_state());
        for topic in [&topics.state, &topics.tamper] {
            publisher.send(Message {
                topic: topic.clone(),
                payload: b"OFF".to_vec(),
                retain: true,
            });
        }
        let configs = discovery_prefix
            .map(|d| discovery::configs(camera, &topics, d))
            .unwrap_or_default();
        for (topic, config) in &configs {
            publisher.send(Message {
                topic: topic.clone(),
                payload: config.to_string().into_bytes(),
                retain: true,
            });
        }
        Ok(Mqtt {
            publisher,
            layout,
            topics,
            commands,
            discovery: configs.into_iter().map(|(t, _)| t).collect(),
            last: Default::default(),
            last_review: Default::default(),
            clock: None,
        })
    }

    /// Publishes `n` as the layout does.
    pub fn publish(&mut self, n: &Notice, camera: &str, dir: Option<&Path>, has_snapshot: bool) {
        match self.layout {
            MqttLayout::Novelty => mqtt_publish(self, n, camera, dir),
            MqttLayout::Frigate => frigate_publish(self, n, camera, dir, has_snapshot),
        }
    }

    /// Replaces the discovery configs of `camera` (those published, or those it would have
    /// under `discovery_prefix`) by empty retained messages: Home Assistant removes the device.
    pub fn remove_discovery(&self, camera: &str, discovery_prefix: &str) {
        let topics = if self.discovery.is_empty() {
            discovery::configs(camera, &self.topics, discovery_prefix)
                .into_iter()
                .map(|(t, _)| t)
                .collect()
        } else {
            self.discovery.clone()
        };
        for topic in topics {
            self.publisher.send(Message {
                topic,
                payload: Vec::new(),
                retain: true,
            });
        }
    }
}

/// Publishes a notice the way camera-system users expect (Frigate's events): on
/// `PREFIX/CAMERA/events`, `{type, before, after}`, the event as last published and as it is
/// now; `ON` on `PREFIX/CAMERA/state` (retained) when it begins, `OFF` when it ends.
fn mqtt_publish(mqtt: &mut Mqtt, n: &Notice, camera: &str, dir: Option<&Path>) {
    let after = notice_json(n, camera, dir);
    let before = mqtt
        .last
        .remove(&n.event.id)
        .unwrap_or_else(|| after.clone());
    let payload = json!({"type": n.kind.as_str(), "before": before, "after": after});
    mqtt.publisher.send(Message {
        topic: mqtt.topics.events.clone(),
        payload: payload.to_string().into_bytes(),
        retain: false,
    });
    publish_score(mqtt, n);
    let state = match n.kind {
        NoticeKind::New => Some("ON"),
        NoticeKind::End => Some("OFF"),
        NoticeKind::Update => None,
    };
    if let Some(state) = state {
        mqtt.publisher.send(Message {
            topic: mqtt.topics.state_of(n.event.kind).to_string(),
            payload: state.into(),
            retain: true,
        });
    }
    if n.kind != NoticeKind::End {
        mqtt.last.insert(n.event.id.clone(), after);
    }
}

/// Publishes a notice as Frigate does (`mqtt-layout=frigate`): the event on `PREFIX/events` and
/// its review item on `PREFIX/reviews` (`new` and `end`: nothing in a review changes between),
/// each `{type, before, after}` with the camera inside; `ON` on `PREFIX/CAMERA/change`
/// (retained) when it begins, `OFF` when it ends.
fn frigate_publish(
    mqtt: &mut Mqtt,
    n: &Notice,
    camera: &str,
    dir: Option<&Path>,
    has_snapshot: bool,
) {
    // Set on the first frame with a timestamp, which every notice follows.
    let clock = mqtt
        .clock
        .unwrap_or_else(|| WallClock::new(0.0, &n.event.start));
    let ours = notice_json(n, camera, dir);
    let after = frigate::event(n, camera, &clock, has_snapshot, ours);
    let before = mqtt
        .last
        .remove(&n.event.id)
        .unwrap_or_else(|| after.clone());
    let kind = n.kind.as_str();
    let message = |topic: String, payload: Vec<u8>, retain| Message {
        topic,
        payload,
        retain,
    };
    let payload = json!({"type": kind, "before": before, "after": after});
    mqtt.publisher.send(message(
        mqtt.topics.events.clone(),
        payload.to_string().into_bytes(),
        false,
    ));
    publish_score(mqtt, n);
    if n.kind != NoticeKind::End {
        mqtt.last.insert(n.event.id.clone(), after);
    }
    if n.kind == NoticeKind::Update {
        return;
    }
    let snapshot = dir.map(|d| snapshot_path(d, &n.event.id).to_string_lossy().into_owned());
    let review = frigate::review(n, camera, &clock, snapshot);
    let before = mqtt
        .last_review
        .remove(&n.event.id)
        .unwrap_or_else(|| review.clone());
    let payload = json!({"type": kind, "before": before, "after": review});
    if let Some(reviews) = &mqtt.topics.reviews {
        mqtt.publisher.send(message(
            reviews.clone(),
            payload.to_string().into_bytes(),
            false,
        ));
    }
    let on = n.kind == NoticeKind::New;
    if on {
        mqtt.last_review.insert(n.event.id.clone(), review);
    }
    mqtt.publisher.send(message(
        mqtt.topics.state_of(n.event.kind).to_string(),
        if on { "ON" } else { "OFF" }.into(),
        true,
    ));
}

/// A change event's peak score, retained: the state of Home Assistant's sensor.
fn publish_score(mqtt: &Mqtt, n: &Notice) {
    if n.event.kind != EventKind::Change {
        return;
    }
    mqtt.publisher.send(Message {
        topic: mqtt.topics.score.clone(),
        payload: format!("{}", n.event.peak_score).into_bytes(),
        retain: true,
    });
}
