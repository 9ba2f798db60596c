// SPDX-License-Identifier: MPL-2.0
// The topics of a camera in each layout, and Home Assistant's MQTT discovery
// (home-assistant.io/integrations/mqtt, "MQTT Discovery"): one device per camera with a
// binary sensor (a change event is open), another (a tamper event is), a sensor (the last event's peak score), an image (the
// last snapshot), a switch (detection on or off) and a button (a snapshot now), each config
// retained on `DISCOVERY/<component>/<node>/<object>/config` so that Home Assistant, started
// before or after, finds them.

use serde_json::{Value, json};

use super::MqttLayout;
use super::frigate;
use crate::core::events::EventKind;

/// Every topic a camera's element publishes on or listens to.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct Topics {
    pub available: String,
    /// Events (`{type, before, after}`): the camera's own, or, Frigate's, every camera's.
    pub events: String,
    /// Frigate's review items; none in our layout.
    pub reviews: Option<String>,
    /// `ON` while a change event is open, `OFF` after (retained).
    pub state: String,
    /// The same of tamper events.
    pub tamper: String,
    pub snapshot: String,
    /// The last event's peak score (retained).
    pub score: String,
    pub detect_set: String,
    pub detect_state: String,
    /// Any payload: a snapshot of the next frame.
    pub snapshot_set: String,
}

impl Topics {
    /// The `ON`/`OFF` topic of events of `kind`.
    pub fn state_of(&self, kind: EventKind) -> &str {
        match kind {
            EventKind::Change => &self.state,
            EventKind::Tamper => &self.tamper,
        }
    }

    pub fn new(layout: MqttLayout, prefix: &str, camera: &str) -> Topics {
        let stem = format!("{prefix}/{camera}");
        let (events, reviews, state) = match layout {
            MqttLayout::Novelty => (format!("{stem}/events"), None, format!("{stem}/state")),
            MqttLayout::Frigate => (
                format!("{prefix}/events"),
                Some(format!("{prefix}/reviews")),
                format!("{stem}/{}", frigate::LABEL),
            ),
        };
        let (snapshot, score) = match layout {
            MqttLayout::Novelty => (format!("{stem}/snapshot"), format!("{stem}/score")),
            MqttLayout::Frigate => (format!("{state}/snapshot"), format!("{state}/score")),
        };
        Topics {
            available: format!("{prefix}/available"),
            tamper: format!("{stem}/tamper"),
            events,
            reviews,
            state,
            snapshot,
            score,
            detect_set: format!("{stem}/detect/set"),
            detect_state: format!("{stem}/detect/state"),
            snapshot_set: format!("{stem}/snapshot/set"),
        }
    }
}

/// Home Assistant's node id and unique ids take letters, digits, `_` and `-`: the camera's
/// name with anything else as `_`.
pub(super) fn node_id(camera: &str) -> String {
    let clean: String = camera
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("novelty_{clean}")
}

/// The discovery configs of `camera`'s device: (topic, payload), retained.
pub(super) fn configs(
    camera: &str,
    topics: &Topics,
    discovery_prefix: &str,
) -> Vec<(String, Value)> {
    let node = node_id(camera);
    let version = env!("CARGO_PKG_VERSION");
    let device = json!({
        "identifiers": [node],
        "name": camera,
        "manufacturer": "gst-plugin-novelty",
        "model": "changeevents",
        "sw_version": version,
    });
    // Available while `online`; `offline` (the last will) and `stopped` (Frigate's word for a
    // stop) are not.
    let availability = json!([{
        "topic": topics.available,
        "value_template": "{{ 'online' if value == 'online' else 'offline' }}",
        "payload_available": "online",
        "payload_not_available": "offline",
    }]);
    let origin = json!({
        "name": "gst-plugin-novelty",
        "sw_version": version,
    });
    let entity = |component: &str, object: &str, name: &str, mut fields: Value| {
        let common = json!({
            "name": name,
            "unique_id": format!("{node}_{object}"),
            "device": device,
            "availability": availability,
            "origin": origin,
        });
        let map = fields.as_object_mut().expect("an object");
        for (k, v) in common.as_object().expect("an object") {
            map.insert(k.clone(), v.clone());
        }
        (
            format!("{discovery_prefix}/{component}/{node}/{object}/config"),
            fields,
        )
    };
    vec![
        entity(
            "binary_sensor",
            "change",
            "Change",
            json!({
                "state_topic": topics.state,
                "payload_on": "ON",
                "payload_off": "OFF",
                "icon": "mdi:image-search",
            }),
        ),
        entity(
            "binary_sensor",
            "tamper",
            "Tamper",
            json!({
                "state_topic": topics.tamper,
                "payload_on": "ON",
                "payload_off": "OFF",
                "device_class": "tamper",
            }),
        ),
        entity(
            "sensor",
            "peak_score",
            "Peak score",
            json!({
                "state_topic": topics.score,
                "state_class": "measurement",
                "icon": "mdi:chart-bell-curve",
            }),
        ),
        entity(
            "image",
            "snapshot",
            "Snapshot",
            json!({
                "image_topic": topics.snapshot,
                "content_type": "image/jpeg",
            }),
        ),
        entity(
            "switch",
            "detect",
            "Detection",
            json!({
                "command_topic": topics.detect_set,
                "state_topic": topics.detect_state,
                "payload_on": "ON",
                "payload_off": "OFF",
                "state_on": "ON",
                "state_off": "OFF",
                "optimistic": false,
                "icon": "mdi:eye",
            }),
        ),
        entity(
            "button",
            "take_snapshot",
            "Take snapshot",
            json!({
                "command_topic": topics.snapshot_set,
                "payload_press": "PRESS",
                "icon": "mdi:camera",
            }),
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_layout_has_its_topics() {
        let ours = Topics::new(MqttLayout::Novelty, "novelty", "hall");
        assert_eq!(ours.events, "novelty/hall/events");
        assert_eq!(ours.state, "novelty/hall/state");
        assert_eq!(ours.snapshot, "novelty/hall/snapshot");
        assert_eq!(ours.reviews, None);
        let frigate = Topics::new(MqttLayout::Frigate, "frigate", "hall");
        assert_eq!(frigate.events, "frigate/events");
        assert_eq!(frigate.reviews.as_deref(), Some("frigate/reviews"));
        assert_eq!(frigate.state, "frigate/hall/change");
        assert_eq!(frigate.snapshot, "frigate/hall/change/snapshot");
        assert_eq!(frigate.detect_set, "frigate/hall/detect/set");
    }

    #[test]
    fn node_ids_take_only_what_home_assistant_allows() {
        assert_eq!(node_id("front door.1"), "novelty_front_door_1");
        assert_eq!(node_id("hall-2_b"), "novelty_hall-2_b");
    }
}
