// SPDX-License-Identifier: MPL-2.0
// The ROS 2 bag reader on any messages: the input, after a first byte choosing the reading
// (below), is a run of records (a byte choosing the topic, two bytes of length, the message's
// bytes), written into an MCAP bag with the mcap crate on topics of each type posesidecar
// reads (/pose, /pose_cov, /odom, /tf, /tf_static), then read for a topic, /tf from "map" to
// "camera_optical": an error or a track, never a panic; every pose a track gives is within the
// bounds a pose is checked against. Or the input is read as an MCAP file of its own.
#![no_main]

use std::collections::BTreeMap;
use std::sync::LazyLock;

use gstnovelty::core::pose::PoseAt;
use gstnovelty::core::ros2::{self, Selection};
use libfuzzer_sys::fuzz_target;

const TOPICS: [(&str, &str); 5] = [
    ("/pose", ros2::POSE_STAMPED),
    ("/pose_cov", ros2::POSE_WITH_COVARIANCE_STAMPED),
    ("/odom", ros2::ODOMETRY),
    ("/tf", ros2::TF_MESSAGE),
    ("/tf_static", ros2::TF_MESSAGE),
];

fn bag(data: &[u8]) -> Vec<u8> {
    // Uncompressed and unchunked: compressing each input would take most of the time. Made
    // once: `WriteOptions::new` counts the host's cores from /proc, a tenth of an input's time.
    static OPTIONS: LazyLock<mcap::WriteOptions> = LazyLock::new(|| {
        mcap::WriteOptions::new()
            .compression(None)
            .use_chunks(false)
    });
    let mut out = std::io::Cursor::new(Vec::new());
    let mut w = OPTIONS
        .clone()
        .create(&mut out)
        .expect("a writer in memory");
    let channels: Vec<u16> = TOPICS
        .iter()
        .map(|(topic, schema)| {
            let s = w.add_schema(schema, "ros2msg", b"").unwrap();
            w.add_channel(s, topic, "cdr", &BTreeMap::new()).unwrap()
        })
        .collect();
    let mut rest = data;
    let mut sequence = 0;
    while let [k, a, b, tail @ ..] = rest {
        let len = usize::from(u16::from_le_bytes([*a, *b])).min(tail.len());
        let (message, after) = tail.split_at(len);
        let header = mcap::records::MessageHeader {
            channel_id: channels[usize::from(*k) % channels.len()],
            sequence,
            log_time: u64::from(sequence),
            publish_time: u64::from(sequence),
        };
        w.write_to_known_channel(&header, message).unwrap();
        sequence += 1;
        rest = after;
    }
    w.finish().unwrap();
    drop(w);
    out.into_inner()
}

fn check(
    result: Result<
        (
            gstnovelty::core::pose::PoseTrack,
            Vec<gstnovelty::core::pose::PoseWarning>,
        ),
        gstnovelty::core::pose::PoseError,
    >,
) {
    let Ok((track, _)) = result else {
        return;
    };
    assert!(!track.is_empty());
    let (first, last) = (track.time(0), track.time(track.len() - 1));
    for i in 0..track.len().min(64) {
        track.sample(i).check().expect("a sample within bounds");
    }
    for k in 0..=8 {
        let t = first + (last - first) * f64::from(k) / 8.0;
        if let PoseAt::Pose { pose, .. } = track.at(t, f64::INFINITY) {
            pose.check().expect("an interpolated pose within bounds");
        }
    }
}

/// libFuzzer's panic hook aborts on any panic, caught or not; `parse_mcap` catches those of
/// the mcap crate's reader (a known overflow in 0.26, plugin-docs/reliability.md), so those
/// alone are let through to it, and every other still aborts.
fn let_the_crate_s_panics_be_caught() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let fuzzer = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let in_mcap = info
                .location()
                .is_some_and(|l| l.file().contains("/mcap-0."));
            if !in_mcap {
                fuzzer(info);
            }
        }));
    });
}

// The first byte chooses one reading: a topic of the bag (`/tf` from "map" to
// "camera_optical"), or the input as an MCAP file of its own. One reading an input rather than
// all five: under the sanitizers a reading is most of an input's time, and libFuzzer mutates
// that byte like any other.
fuzz_target!(|data: &[u8]| {
    let_the_crate_s_panics_be_caught();
    let Some((&which, data)) = data.split_first() else {
        return;
    };
    let Some((topic, schema)) = TOPICS[..4].get(usize::from(which) % 5) else {
        check(ros2::parse_mcap(
            [(data, data.len() as u64)],
            &Selection::default(),
        ));
        return;
    };
    let bytes = bag(data);
    let tf = *schema == ros2::TF_MESSAGE;
    let selection = Selection {
        topic: Some(topic.to_string()),
        frame: tf.then(|| "camera_optical".to_string()),
        parent: tf.then(|| "map".to_string()),
    };
    check(ros2::parse_mcap(
        [(&bytes[..], bytes.len() as u64)],
        &selection,
    ));
});
