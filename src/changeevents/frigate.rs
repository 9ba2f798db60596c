// SPDX-License-Identifier: MPL-2.0
// `mqtt-layout=frigate`: the payloads of Frigate's MQTT API (docs.frigate.video/integrations/
// mqtt), so that what consumes Frigate's `events` and `reviews` (Home Assistant automations,
// notification blueprints, Node-RED flows) takes ours unchanged. Frigate tracks objects; an
// event of ours is one tracked "object" of label `change`, and one review item of severity
// `alert` holding it. Frigate's fields with nothing of ours behind them are there with the
// value Frigate gives an object without them (no zones, never stationary, no clip), so that a
// consumer reading them finds what it expects.

use serde_json::{Value, json};

use crate::core::events::{Event, Notice, Rect, Times};

/// What a change event is, to Frigate: its object label.
pub(super) const LABEL: &str = "change";

/// Frigate's times are seconds since 1970 on the wall clock; ours are the stream's. The wall
/// clock when the stream's first frame came, plus each frame's running time since: live, the
/// wall-clock time the frame was taken (as near as the pipeline's latency); from a file played
/// as fast as it goes, the time it would have been played at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct WallClock {
    first_wall: f64,
    first_running: u64,
}

impl WallClock {
    /// The first frame, `first`, came at `wall` (seconds since 1970).
    pub fn new(wall: f64, first: &Times) -> WallClock {
        WallClock {
            first_wall: wall,
            first_running: running(first),
        }
    }

    /// Seconds since 1970 of a frame at `t`.
    pub fn epoch(&self, t: &Times) -> f64 {
        let since = running(t) as i128 - self.first_running as i128;
        self.first_wall + since as f64 / 1e9
    }
}

/// The running time, or the timestamp where the stream has no segment.
fn running(t: &Times) -> u64 {
    t.running_time.unwrap_or(t.timestamp)
}

/// Frigate's boxes: `[x1, y1, x2, y2]` in the frame's pixels.
fn corners(r: &Rect) -> [u64; 4] {
    let (x, y) = (u64::from(r.x), u64::from(r.y));
    [x, y, x + u64::from(r.width), y + u64::from(r.height)]
}

fn bounding(regions: &[Rect]) -> Option<Rect> {
    let (first, rest) = regions.split_first()?;
    Some(rest.iter().fold(*first, |u, r| u.union(r)))
}

/// The object's box: the peak frame's regions together (what the snapshot outlines), else
/// every region of the event; none without changeoverlay upstream.
fn object_box(e: &Event) -> Option<Rect> {
    bounding(&e.peak_regions).or(e.union)
}

/// The `before` or `after` of a `PREFIX/events` message: the event as a Frigate tracked
/// object. `ours` is the event as our journal has it, carried along under `novelty` (the pose,
/// the units, the stream's times).
pub(super) fn event(
    n: &Notice,
    camera: &str,
    clock: &WallClock,
    has_snapshot: bool,
    ours: Value,
) -> Value {
    let e = &n.event;
    let boxed = object_box(e);
    let area = boxed.map(|r| r.area());
    let ratio = boxed
        .filter(|r| r.height > 0)
        .map(|r| f64::from(r.width) / f64::from(r.height));
    let region = e.union.as_ref().or(boxed.as_ref()).map(corners);
    json!({
        "id": e.id,
        "camera": camera,
        "frame_time": clock.epoch(&e.last),
        "snapshot": has_snapshot.then(|| json!({
            "frame_time": clock.epoch(&e.peak),
            "box": boxed.as_ref().map(corners),
            "area": area,
            "region": region,
            "score": e.peak_score,
            "attributes": [],
        })),
        "label": LABEL,
        "sub_label": [e.kind.as_str(), e.peak_score],
        "top_score": e.peak_score,
        "false_positive": false,
        "start_time": clock.epoch(&e.start),
        "end_time": e.ended.then(|| clock.epoch(&e.last)),
        "score": e.peak_score,
        "box": boxed.as_ref().map(corners),
        "area": area,
        "ratio": ratio,
        "region": region,
        "current_zones": [],
        "entered_zones": [],
        "thumbnail": null,
        "has_snapshot": has_snapshot,
        "has_clip": false,
        "active": true,
        "stationary": false,
        "motionless_count": 0,
        "position_changes": 0,
        "attributes": {},
        "current_attributes": [],
        "novelty": ours,
    })
}

/// The `before` or `after` of a `PREFIX/reviews` message: the event as a review item of its
/// own, severity `alert` (a change is what the user asked to be told of), with the event as
/// its one detection. `snapshot` is the snapshot's file, when written to one.
pub(super) fn review(
    n: &Notice,
    camera: &str,
    clock: &WallClock,
    snapshot: Option<String>,
) -> Value {
    let e = &n.event;
    json!({
        "id": e.id,
        "camera": camera,
        "start_time": clock.epoch(&e.start),
        "end_time": e.ended.then(|| clock.epoch(&e.last)),
        "severity": "alert",
        "thumb_path": snapshot,
        "data": {
            "detections": [e.id],
            "objects": [LABEL],
            "sub_labels": [e.kind.as_str()],
            "zones": [],
            "audio": [],
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(running_s: f64) -> Times {
        Times {
            timestamp: 7,
            stream_time: None,
            running_time: Some((running_s * 1e9) as u64),
        }
    }

    #[test]
    fn times_are_the_first_frames_wall_clock_plus_the_running_time() {
        let clock = WallClock::new(1_700_000_000.25, &at(10.0));
        assert_eq!(clock.epoch(&at(10.0)), 1_700_000_000.25);
        assert!((clock.epoch(&at(12.5)) - 1_700_000_002.75).abs() < 1e-6);
        // Before the first frame (a segment that starts later than a frame kept): earlier.
        assert!((clock.epoch(&at(9.0)) - 1_699_999_999.25).abs() < 1e-6);
        // Without a segment, the timestamp stands in.
        let bare = Times {
            timestamp: 3_000_000_000,
            stream_time: None,
            running_time: None,
        };
        assert!((WallClock::new(100.0, &bare).epoch(&bare) - 100.0).abs() < 1e-9);
    }

    #[test]
    fn boxes_are_corners_of_the_peak_regions_together() {
        let r = |x, y, width, height| Rect {
            x,
            y,
            width,
            height,
        };
        assert_eq!(corners(&r(10, 20, 30, 40)), [10, 20, 40, 60]);
        assert_eq!(
            bounding(&[r(10, 20, 30, 40), r(0, 50, 5, 5)]),
            Some(r(0, 20, 40, 40))
        );
        assert_eq!(bounding(&[]), None);
    }
}
