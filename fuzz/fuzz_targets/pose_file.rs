// SPDX-License-Identifier: MPL-2.0
// The pose file parser on any text: an error or a track, never a panic; every pose a track
// gives, sampled or interpolated, is within the bounds a pose is checked against.
#![no_main]

use gstnovelty::core::pose::{PoseAt, PoseFormat, PoseTrack};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    for format in [
        PoseFormat::Auto,
        PoseFormat::Tum,
        PoseFormat::Csv,
        PoseFormat::Euroc,
    ] {
        let Ok((track, _warnings)) = PoseTrack::parse(text, format) else {
            continue;
        };
        assert!(!track.is_empty());
        let (first, last) = (track.time(0), track.time(track.len() - 1));
        for i in 0..track.len().min(64) {
            track.sample(i).check().expect("a sample within bounds");
        }
        for k in 0..=16 {
            let t = first + (last - first) * f64::from(k) / 16.0;
            if let PoseAt::Pose { pose, .. } = track.at(t, f64::INFINITY) {
                pose.check().expect("an interpolated pose within bounds");
                let n: f64 = pose.orientation.iter().map(|v| v * v).sum();
                assert!((n - 1.0).abs() < 1e-3, "a unit quaternion, not {n}");
            }
        }
    }
});
