// SPDX-License-Identifier: MPL-2.0
// What changeevents says of an event: the `novelty-event` message's structure and the same as
// JSON (journal lines, MQTT's `after`), where its snapshot is, the journal it is appended to,
// and the names (camera, prefixes) that stand in its ids, files and topics.

use std::io::BufWriter;
use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use crate::core::events::{Event, Notice, Rect, Times};
use crate::core::pose::Pose;

pub(super) fn snapshot_path(dir: &Path, id: &str) -> PathBuf {
    dir.join(format!("{id}.jpg"))
}

/// The reference image beside a snapshot: `ID-reference.jpg`.
pub(super) fn reference_path(snapshot: &Path) -> PathBuf {
    let stem = snapshot
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    snapshot.with_file_name(format!("{stem}-reference.jpg"))
}

const NONE: u64 = u64::MAX;

fn rect_structure(r: &Rect) -> gst::Structure {
    gst::Structure::builder("region")
        .field("x", r.x)
        .field("y", r.y)
        .field("width", r.width)
        .field("height", r.height)
        .build()
}

fn pose_structure(p: &Pose) -> gst::Structure {
    let [x, y, z] = p.position;
    let [qx, qy, qz, qw] = p.orientation;
    gst::Structure::builder("pose")
        .field("x", x)
        .field("y", y)
        .field("z", z)
        .field("qx", qx)
        .field("qy", qy)
        .field("qz", qz)
        .field("qw", qw)
        .build()
}

/// The `novelty-event` message's structure.
pub(super) fn notice_structure(
    n: &Notice,
    camera: &str,
    snapshot_dir: Option<&Path>,
) -> gst::Structure {
    let e = &n.event;
    let mut b = gst::Structure::builder("novelty-event")
        .field("type", n.kind.as_str())
        .field("kind", e.kind.as_str())
        .field("id", &e.id)
        .field("camera", camera);
    for (name, t, known) in [
        ("start", e.start, true),
        ("peak", e.peak, true),
        ("end", e.last, e.ended),
    ] {
        let or_none = |v: Option<u64>| v.filter(|_| known).unwrap_or(NONE);
        b = b
            .field(format!("{name}-timestamp"), or_none(Some(t.timestamp)))
            .field(format!("{name}-stream-time"), or_none(t.stream_time))
            .field(format!("{name}-running-time"), or_none(t.running_time));
    }
    b = b
        .field("peak-score", e.peak_score)
        .field("peak-unit", e.peak_unit)
        .field("peak-moved", n.peak_moved)
        .field("frames", e.frames)
        .field("units", gst::Array::new(e.units.iter().copied()))
        .field("units-left-out", e.units_left_out)
        .field(
            "peak-regions",
            gst::List::new(e.peak_regions.iter().map(rect_structure)),
        );
    if let Some(u) = &e.union {
        b = b.field("region", rect_structure(u));
    }
    if let Some(l) = &e.largest {
        b = b.field("largest-region", rect_structure(l));
    }
    if let Some(p) = &e.peak_pose {
        b = b.field("peak-pose", pose_structure(p));
    }
    if let Some(dir) = snapshot_dir {
        let snapshot = snapshot_path(dir, &e.id);
        if e.peak_reference {
            b = b.field(
                "reference",
                reference_path(&snapshot).to_string_lossy().as_ref(),
            );
        }
        b = b.field("snapshot", snapshot.to_string_lossy().as_ref());
    }
    b.build()
}

fn times_json(t: &Times) -> Value {
    json!({
        "timestamp": t.timestamp,
        "stream_time": t.stream_time,
        "running_time": t.running_time,
    })
}

fn rect_json(r: &Rect) -> Value {
    json!({"x": r.x, "y": r.y, "width": r.width, "height": r.height})
}

/// The event as one line of the journal.
pub(super) fn notice_json(n: &Notice, camera: &str, snapshot_dir: Option<&Path>) -> Value {
    let e: &Event = &n.event;
    json!({
        "type": n.kind.as_str(),
        "kind": e.kind.as_str(),
        "id": e.id,
        "camera": camera,
        "start": times_json(&e.start),
        "peak": times_json(&e.peak),
        "end": if e.ended { times_json(&e.last) } else { Value::Null },
        "peak_score": e.peak_score,
        "peak_unit": e.peak_unit,
        "peak_pose": e.peak_pose.map(|p| json!({
            "x": p.position[0], "y": p.position[1], "z": p.position[2],
            "qx": p.orientation[0], "qy": p.orientation[1], "qz": p.orientation[2],
            "qw": p.orientation[3],
        })),
        "peak_moved": n.peak_moved,
        "frames": e.frames,
        "units": e.units,
        "units_left_out": e.units_left_out,
        "peak_regions": e.peak_regions.iter().map(rect_json).collect::<Vec<_>>(),
        "region": e.union.as_ref().map(rect_json),
        "largest_region": e.largest.as_ref().map(rect_json),
        "snapshot": snapshot_dir.map(|d| snapshot_path(d, &e.id).to_string_lossy().into_owned()),
        "reference": snapshot_dir
            .filter(|_| e.peak_reference)
            .map(|d| reference_path(&snapshot_path(d, &e.id)).to_string_lossy().into_owned()),
    })
}

/// Refuses a name that cannot stand in an id, a file name (`/` unless `slashes`) or an MQTT
/// topic: empty, with a control character, `+` or `#`.
pub(super) fn check_name(
    property: &str,
    value: &str,
    slashes: bool,
) -> Result<(), gst::ErrorMessage> {
    let bad = value
        .chars()
        .find(|&c| c.is_control() || c == '+' || c == '#' || (!slashes && c == '/'));
    if value.is_empty() || bad.is_some() {
        return Err(gst::error_msg!(
            gst::ResourceError::Settings,
            (
                "{} \"{}\" cannot name events, files and MQTT topics{}: use letters, digits, \
                 '-', '_' or '.'",
                property,
                value.escape_debug(),
                bad.map_or(" (it is empty)".to_string(), |c| format!(
                    " (it holds {:?})",
                    c
                ))
            )
        ));
    }
    Ok(())
}

/// The journal of events `location` names, opened to append; none without one.
pub(super) fn open_journal(
    location: Option<&str>,
) -> Result<Option<(PathBuf, BufWriter<std::fs::File>)>, gst::ErrorMessage> {
    Ok(match location {
        None | Some("") => None,
        Some(l) => {
            let path = PathBuf::from(l);
            let file = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&path)
                .map_err(|e| {
                    gst::error_msg!(
                        gst::ResourceError::OpenWrite,
                        (
                            "Cannot append events to \"{}\": {}; set `location` to a \
                             file in a directory that exists and can be written",
                            path.display(),
                            e
                        ),
                        ["{e:?}"]
                    )
                })?;
            Some((path, BufWriter::new(file)))
        }
    })
}
