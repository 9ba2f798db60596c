// SPDX-License-Identifier: MPL-2.0
// The pose file parser on any text: an error or a track, never a panic; every pose a track
// gives, sampled or interpolated, is within the bounds a pose is checked against. For KITTI,
// the text before the first NUL is the times file and the rest the poses; for a PTZ camera's
// ONVIF positions, the text before the first NUL is the limits. A zoom is within its bounds.
#![no_main]

use gstnovelty::core::pose::{self, MAX_ZOOM, PoseAt, PoseFormat, PoseTrack, PtzLimits};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let mut tracks = Vec::new();
    for format in [
        PoseFormat::Auto,
        PoseFormat::Tum,
        PoseFormat::Csv,
        PoseFormat::Euroc,
        PoseFormat::Kitti,
        PoseFormat::Ptz,
    ] {
        tracks.extend(PoseTrack::parse(text, format).ok());
    }
    if let Some((times, poses)) = text.split_once('\0')
        && let Ok(times) = pose::parse_times(times)
    {
        assert!(times.windows(2).all(|w| w[0] <= w[1]), "times in order");
        tracks.extend(PoseTrack::parse_kitti(poses, &times).ok());
    }
    if let Some((limits, positions)) = text.split_once('\0')
        && let Ok(limits) = PtzLimits::parse(limits)
    {
        tracks.extend(PoseTrack::parse_ptz(positions, Some(&limits)).ok());
    }
    for (track, _warnings) in tracks {
        assert!(!track.is_empty());
        let (first, last) = (track.time(0), track.time(track.len() - 1));
        for i in 0..track.len().min(64) {
            track.sample(i).check().expect("a sample within bounds");
        }
        for k in 0..=16 {
            let t = first + (last - first) * f64::from(k) / 16.0;
            let mut hint = 0;
            if let PoseAt::Pose { pose, .. } = track.at_near(t, f64::INFINITY, &mut hint) {
                let zoom = track.zoom_at(t, hint);
                assert!((1.0 / MAX_ZOOM..=MAX_ZOOM).contains(&zoom), "zoom {zoom}");
                pose.check().expect("an interpolated pose within bounds");
                let n: f64 = pose.orientation.iter().map(|v| v * v).sum();
                assert!((n - 1.0).abs() < 1e-3, "a unit quaternion, not {n}");
            }
        }
    }
});
