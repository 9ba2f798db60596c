// SPDX-License-Identifier: MPL-2.0
// posesidecar: poses from TUM and CSV files on the buffers, interpolation, time mapping,
// gaps, seeking, every bad input's error, and reading the pose from Python.

mod common;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use gst::prelude::*;
use gstnovelty::meta::PoseMeta;

/// Writes `text` to a fresh file in the temporary directory and returns its path.
fn pose_file(name: &str, text: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "novelty-posesidecar-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::SeqCst)
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

const SQRT_HALF: f64 = std::f64::consts::FRAC_1_SQRT_2;

/// A camera at 1 m/s along x, turning a quarter turn about z between t = 1 s and t = 2 s.
fn walk_tum() -> String {
    format!(
        "# timestamp tx ty tz qx qy qz qw\n\
         0.0 0.0 0.0 1.5 0 0 0 1\n\
         1.0 1.0 0.0 1.5 0 0 0 1\n\
         2.0 2.0 0.0 1.5 0 0 {SQRT_HALF} {SQRT_HALF}\n\
         5.0 5.0 0.0 1.5 0 0 {SQRT_HALF} {SQRT_HALF}\n"
    )
}

/// Sets properties; a string for a non-string property is parsed as gst-launch-1.0 would.
fn configure(element: &gst::Element, props: &[(&str, glib::Value)]) {
    for (name, value) in props {
        let pspec = element.find_property(name).unwrap();
        match value.get::<&str>() {
            Ok(text) if pspec.value_type() != glib::Type::STRING => {
                element.set_property_from_str(name, text)
            }
            _ => element.set_property_from_value(name, value),
        }
    }
}

fn harness(props: &[(&str, glib::Value)]) -> gst_check::Harness {
    common::init();
    // Configured before the harness starts it: start() loads the file.
    let element = gst::ElementFactory::make("posesidecar").build().unwrap();
    configure(&element, props);
    let mut h = gst_check::Harness::with_element(&element, Some("sink"), Some("src"));
    h.set_src_caps_str("video/x-raw,format=RGB,width=4,height=4,framerate=10/1");
    h
}

fn push_at(h: &mut gst_check::Harness, seconds: f64) -> gst::Buffer {
    let mut buffer = gst::Buffer::with_size(48).unwrap();
    buffer
        .get_mut()
        .unwrap()
        .set_pts(gst::ClockTime::from_nseconds((seconds * 1e9).round() as u64));
    h.push_and_pull(buffer).unwrap()
}

fn pose_at(h: &mut gst_check::Harness, seconds: f64) -> Option<PoseMeta> {
    PoseMeta::read(&push_at(h, seconds)).unwrap()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-6
}

#[test]
fn tum_poses_are_attached_and_interpolated() {
    let path = pose_file("walk.tum", &walk_tum());
    let mut h = harness(&[("location", path.to_str().unwrap().to_value())]);

    let p = pose_at(&mut h, 0.0).expect("a pose at the first sample");
    assert_eq!((p.x, p.y, p.z, p.qw), (0.0, 0.0, 1.5, 1.0));
    assert!(!p.interpolated);

    let p = pose_at(&mut h, 0.25).unwrap();
    assert!(close(p.x, 0.25) && close(p.z, 1.5), "{p:?}");
    assert!(p.interpolated);

    // Halfway through the quarter turn: an eighth turn about z.
    let p = pose_at(&mut h, 1.5).unwrap();
    let e = std::f64::consts::FRAC_PI_8;
    assert!(close(p.x, 1.5), "{p:?}");
    assert!(close(p.qz, e.sin()) && close(p.qw, e.cos()), "{p:?}");
    assert!(close(p.qx, 0.0) && close(p.qy, 0.0));

    // 2 s to 5 s is a 3 s gap, more than the default max-gap of 1 s.
    assert_eq!(pose_at(&mut h, 3.0), None);
    // Past the end of the file.
    assert_eq!(pose_at(&mut h, 6.0), None);
    // Back inside: poses again.
    assert!(pose_at(&mut h, 1.0).is_some());
}

#[test]
fn max_gap_decides_where_poses_stop() {
    let path = pose_file("walk.tum", &walk_tum());
    let mut h = harness(&[
        ("location", path.to_str().unwrap().to_value()),
        ("max-gap", 3_000_000_000u64.to_value()),
    ]);
    let p = pose_at(&mut h, 3.5).unwrap();
    assert!(close(p.x, 3.5));
    // Mutable while playing.
    h.element()
        .unwrap()
        .set_property("max-gap", 2_999_999_999u64);
    assert_eq!(pose_at(&mut h, 3.5), None);
}

#[test]
fn time_offset_shifts_the_lookup_both_ways() {
    let path = pose_file("walk.tum", &walk_tum());
    let mut h = harness(&[
        ("location", path.to_str().unwrap().to_value()),
        ("time-offset", 500_000_000i64.to_value()),
    ]);
    assert!(close(pose_at(&mut h, 0.0).unwrap().x, 0.5));
    h.element()
        .unwrap()
        .set_property("time-offset", -250_000_000i64);
    assert_eq!(
        pose_at(&mut h, 0.0),
        None,
        "stream time 0 − 0.25 s is before the file"
    );
    assert!(close(pose_at(&mut h, 1.0).unwrap().x, 0.75));
}

#[test]
fn csv_with_quaternions_and_extra_columns() {
    let path = pose_file(
        "log.csv",
        "frame,time,x,y,z,qx,qy,qz,qw,quality\n\
         0,0.0,1,2,3,0,0,0,1,good\n\
         1,2.0,3,2,3,0,0,0,1,good\n",
    );
    let mut h = harness(&[
        ("location", path.to_str().unwrap().to_value()),
        ("max-gap", 5_000_000_000u64.to_value()),
    ]);
    let p = pose_at(&mut h, 1.0).unwrap();
    assert!(
        close(p.x, 2.0) && close(p.y, 2.0) && close(p.z, 3.0),
        "{p:?}"
    );
}

#[test]
fn csv_with_yaw_for_ground_robots() {
    let path = pose_file(
        "odom.csv",
        "time,x,y,yaw\n0,0,0,0\n1,1,0,3.141592653589793\n",
    );
    let mut h = harness(&[("location", path.to_str().unwrap().to_value())]);
    let p = pose_at(&mut h, 1.0).unwrap();
    assert!(close(p.qz.abs(), 1.0) && close(p.qw, 0.0), "{p:?}");
    assert_eq!(p.z, 0.0);
    // Halfway, a quarter turn.
    let p = pose_at(&mut h, 0.5).unwrap();
    assert!(close(p.qz, SQRT_HALF) && close(p.qw, SQRT_HALF), "{p:?}");
}

#[test]
fn first_sample_time_base_for_epoch_timestamps() {
    let path = pose_file(
        "epoch.tum",
        "1765700000.000 0 0 0 0 0 0 1\n1765700001.000 2 0 0 0 0 0 1\n",
    );
    let mut h = harness(&[
        ("location", path.to_str().unwrap().to_value()),
        ("time-base", "first-sample".to_value()),
    ]);
    assert!(close(pose_at(&mut h, 0.5).unwrap().x, 1.0));
}

#[test]
fn euroc_ground_truth_is_found_and_read_w_first_in_nanoseconds() {
    // EuRoC MAV's header (ETH Zurich ASL) and two poses 0.5 s apart at epoch nanoseconds,
    // the quaternion w first: a quarter turn about z.
    let path = pose_file(
        "data.csv",
        "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], \
         q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1]\n\
         1403636580000000000,4.0,-1.0,0.5,1,0,0,0,0,0,0\n\
         1403636580500000000,5.0,-1.0,0.5,0.7071067811865476,0,0,0.7071067811865476,0,0,0\n",
    );
    for format in ["auto", "euroc"] {
        let mut h = harness(&[
            ("location", path.to_str().unwrap().to_value()),
            ("format", format.to_value()),
            ("time-base", "first-sample".to_value()),
        ]);
        let p = pose_at(&mut h, 0.5).unwrap();
        assert!(
            close(p.x, 5.0) && close(p.y, -1.0) && close(p.z, 0.5),
            "{format}: {p:?}"
        );
        assert!(
            close(p.qz, SQRT_HALF) && close(p.qw, SQRT_HALF),
            "{format}: {p:?}"
        );
        let p = pose_at(&mut h, 0.25).unwrap();
        assert!(close(p.x, 4.5) && p.interpolated, "{format}: {p:?}");
    }
    // A TUM file forced as EuRoC is refused at its first line.
    let tum = pose_file("walk.tum", &walk_tum());
    let err = start_error(&[
        ("location", tum.to_str().unwrap().to_value()),
        ("format", "euroc".to_value()),
    ]);
    assert!(err.1.contains(":1: not a EuRoC header"), "{err:?}");
}

#[test]
fn kitti_poses_are_read_at_the_times_of_their_times_file() {
    // KITTI odometry's sequence 00, its first two poses (CC BY-NC-SA 3.0), at 0 and 0.1 s.
    let poses = pose_file(
        "00.txt",
        "1.000000e+00 9.043680e-12 2.326809e-11 5.551115e-17 9.043683e-12 1.000000e+00 \
         2.392370e-10 3.330669e-16 2.326810e-11 2.392370e-10 9.999999e-01 -4.440892e-16\n\
         9.999978e-01 5.272628e-04 -2.066935e-03 -4.690294e-02 -5.296506e-04 9.999992e-01 \
         -1.154865e-03 -2.839928e-02 2.066324e-03 1.155958e-03 9.999971e-01 8.586941e-01\n",
    );
    let times = pose_file("times.txt", "0.000000e+00\n1.000000e-01\n");
    for format in ["auto", "kitti"] {
        let mut h = harness(&[
            ("location", poses.to_str().unwrap().to_value()),
            ("times-location", times.to_str().unwrap().to_value()),
            ("format", format.to_value()),
        ]);
        let p = pose_at(&mut h, 0.1).unwrap();
        assert!(
            close(p.z, 0.8586941) && close(p.x, -0.04690294),
            "{format}: {p:?}"
        );
        assert!(!p.interpolated);
        let p = pose_at(&mut h, 0.05).unwrap();
        assert!(
            close(p.z, 0.8586941 / 2.0) && p.interpolated,
            "{format}: {p:?}"
        );
    }
    let path = |p: &PathBuf| p.to_str().unwrap().to_value();
    // Without its times, with times of another sequence, with a times file that is not there,
    // and times given for another layout.
    let err = start_error(&[("location", path(&poses))]);
    assert!(
        err.1.contains("00.txt:1: KITTI poses hold no times"),
        "{err:?}"
    );
    let three = pose_file("times3.txt", "0\n0.1\n0.2\n");
    let err = start_error(&[("location", path(&poses)), ("times-location", path(&three))]);
    assert!(err.1.contains("00.txt: 2 poses for 3 times"), "{err:?}");
    let gone = poses.with_file_name("no-times.txt");
    let err = start_error(&[("location", path(&poses)), ("times-location", path(&gone))]);
    assert!(err.0.matches(gst::ResourceError::NotFound), "{err:?}");
    assert!(
        err.1.contains("Times file") && err.1.contains("no-times.txt"),
        "{err:?}"
    );
    let bad = pose_file("times-bad.txt", "0\nlater\n");
    let err = start_error(&[("location", path(&poses)), ("times-location", path(&bad))]);
    assert!(
        err.1
            .contains("times-bad.txt:2: time `later` is not a number"),
        "{err:?}"
    );
    let tum = pose_file("walk.tum", &walk_tum());
    let err = start_error(&[
        ("location", path(&tum)),
        ("times-location", path(&times)),
        ("format", "tum".to_value()),
    ]);
    assert!(err.0.matches(gst::LibraryError::Settings), "{err:?}");
    assert!(
        err.1.contains(
            "`times-location` is for KITTI poses (format=kitti or auto), not format=tum: unset it"
        ),
        "{err:?}"
    );
}

#[test]
fn a_ptz_camera_s_positions_give_its_pose_and_zoom() {
    // A tour's log: pan 90° to the right, tilted 30° up, zooming from 1 to 3.
    let path = pose_file("tour.csv", "time,pan,tilt,zoom\n0,0,0,1\n1,90,30,3\n");
    for format in ["auto", "ptz"] {
        let mut h = harness(&[
            ("location", path.to_str().unwrap().to_value()),
            ("format", format.to_value()),
        ]);
        let p = pose_at(&mut h, 1.0).unwrap();
        assert!(
            close(p.x, 0.0) && close(p.y, 0.0) && close(p.z, 0.0),
            "{p:?}"
        );
        assert!(close(p.zoom, 3.0), "{format}: {p:?}");
        // The optical z axis (forward) in the world: right is +x, up is −y.
        let r = gstnovelty::core::pose::rotation_matrix([p.qx, p.qy, p.qz, p.qw]);
        let forward = [r[0][2], r[1][2], r[2][2]];
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        assert!(
            close(forward[0], c) && close(forward[1], -s) && close(forward[2], 0.0),
            "{format}: {forward:?}"
        );
        let p = pose_at(&mut h, 0.5).unwrap();
        assert!(close(p.zoom, 2.0) && p.interpolated, "{format}: {p:?}");
        assert_eq!(pose_at(&mut h, 0.0).unwrap().zoom, 1.0);
    }
    // ONVIF's normalised positions on the camera's limits.
    let onvif = pose_file("onvif.csv", "time,pan,tilt,zoom\n0,0,0,0\n1,0.5,1,1\n");
    let mut h = harness(&[
        ("location", onvif.to_str().unwrap().to_value()),
        ("ptz-limits", "-180,180,-90,30,1,30".to_value()),
    ]);
    let p = pose_at(&mut h, 1.0).unwrap();
    assert!(close(p.zoom, 30.0), "{p:?}");
    let r = gstnovelty::core::pose::rotation_matrix([p.qx, p.qy, p.qz, p.qw]);
    let forward = [r[0][2], r[1][2], r[2][2]];
    // Pan 0.5 of -180..180 is 90°, tilt 1 of -90..30 is 30°.
    assert!(close(forward[0], 30f64.to_radians().cos()), "{forward:?}");
    assert!(
        close(forward[1], -(30f64.to_radians().sin())),
        "{forward:?}"
    );
    // Bad limits, limits for another format, and a position outside ONVIF's range.
    let err = start_error(&[
        ("location", onvif.to_str().unwrap().to_value()),
        ("ptz-limits", "-180,180".to_value()),
    ]);
    assert!(err.0.matches(gst::LibraryError::Settings), "{err:?}");
    assert!(
        err.1
            .contains("Invalid `ptz-limits` \"-180,180\": 2 values"),
        "{err:?}"
    );
    let tum = pose_file("walk.tum", &walk_tum());
    let err = start_error(&[
        ("location", tum.to_str().unwrap().to_value()),
        ("format", "tum".to_value()),
        ("ptz-limits", "-180,180,-90,30,1,30".to_value()),
    ]);
    assert!(
        err.1.contains("`ptz-limits` is for a PTZ camera"),
        "{err:?}"
    );
    let err = start_error(&[
        ("location", path.to_str().unwrap().to_value()),
        ("ptz-limits", "-180,180,-90,30,1,30".to_value()),
    ]);
    assert!(
        err.1
            .contains("tour.csv:3: pan 90 is outside ONVIF's normalised range"),
        "{err:?}"
    );
}

#[test]
fn forced_format_refuses_the_other_layout() {
    let path = pose_file("walk.tum", &walk_tum());
    let err = start_error(&[
        ("location", path.to_str().unwrap().to_value()),
        ("format", "csv".to_value()),
    ]);
    assert!(err.1.contains(":2:"), "{err:?}");
}

#[test]
fn a_new_segment_maps_buffers_to_their_stream_time() {
    // After a seek the segment says where the stream is: a buffer at running position 0
    // of a segment starting at stream time 4 s gets the pose at 4 s.
    let path = pose_file("walk.tum", &walk_tum());
    let mut h = harness(&[
        ("location", path.to_str().unwrap().to_value()),
        ("max-gap", 10_000_000_000u64.to_value()),
    ]);
    assert!(close(pose_at(&mut h, 1.0).unwrap().x, 1.0));
    let mut segment = gst::FormattedSegment::<gst::ClockTime>::new();
    segment.set_start(gst::ClockTime::from_seconds(10));
    segment.set_time(gst::ClockTime::from_seconds(4));
    assert!(h.push_event(gst::event::Segment::new(&segment)));
    assert!(close(pose_at(&mut h, 10.0).unwrap().x, 4.0));
    assert!(close(pose_at(&mut h, 10.5).unwrap().x, 4.5));
}

#[test]
fn seeking_backwards_and_forwards_gives_the_right_poses() {
    common::init();
    let path = pose_file("walk.tum", &walk_tum());
    let pipeline = common::launch(&format!(
        "videotestsrc ! video/x-raw,format=RGB,width=8,height=8,framerate=10/1 \
         ! posesidecar location=\"{}\" max-gap=10000000000 ! appsink name=sink sync=false",
        path.display()
    ));
    let sink = common::app_sink(&pipeline, "sink");
    pipeline.set_state(gst::State::Paused).unwrap();
    pipeline.state(gst::ClockTime::from_seconds(5)).0.unwrap();
    for target in [3.0, 0.5, 4.2, 1.0] {
        pipeline
            .seek_simple(
                gst::SeekFlags::FLUSH | gst::SeekFlags::ACCURATE,
                gst::ClockTime::from_nseconds((target * 1e9) as u64),
            )
            .unwrap();
        pipeline.state(gst::ClockTime::from_seconds(5)).0.unwrap();
        let sample = sink.pull_preroll().unwrap();
        let buffer = sample.buffer().unwrap();
        let pose = PoseMeta::read(buffer).unwrap().unwrap();
        assert!(
            close(pose.x, target),
            "after a seek to {target} s: {pose:?}"
        );
    }
    pipeline.set_state(gst::State::Null).unwrap();
}

#[test]
fn the_pose_survives_videoconvert_and_videoscale() {
    common::init();
    let path = pose_file("walk.tum", &walk_tum());
    let pipeline = common::launch(&format!(
        "videotestsrc num-buffers=5 ! video/x-raw,format=RGB,width=32,height=24,framerate=10/1 \
         ! posesidecar location=\"{}\" ! videoconvert ! video/x-raw,format=I420 ! videoscale \
         ! video/x-raw,width=16,height=12 ! appsink name=sink sync=false",
        path.display()
    ));
    let sink = common::app_sink(&pipeline, "sink");
    pipeline.set_state(gst::State::Playing).unwrap();
    let mut n = 0;
    while let Ok(sample) = sink.pull_sample() {
        let buffer = sample.buffer().unwrap();
        let t = buffer.pts().unwrap().nseconds() as f64 / 1e9;
        let pose = PoseMeta::read(buffer)
            .unwrap()
            .expect("the pose after conversion");
        assert!(close(pose.x, t), "{t}: {pose:?}");
        n += 1;
    }
    assert_eq!(n, 5);
    pipeline.set_state(gst::State::Null).unwrap();
}

/// Starts a pipeline with a posesidecar set up by `props` and returns the error it posts:
/// (domain check, message, debug).
fn start_error(props: &[(&str, glib::Value)]) -> (glib::Error, String, String) {
    common::init();
    let pipeline = gst::Pipeline::new();
    let src = gst::ElementFactory::make("videotestsrc")
        .property("num-buffers", 1)
        .build()
        .unwrap();
    let sidecar = gst::ElementFactory::make("posesidecar").build().unwrap();
    configure(&sidecar, props);
    let sink = gst::ElementFactory::make("fakesink").build().unwrap();
    pipeline.add_many([&src, &sidecar, &sink]).unwrap();
    gst::Element::link_many([&src, &sidecar, &sink]).unwrap();
    // The state change fails; what matters is the error it posts.
    let _ = pipeline.set_state(gst::State::Playing);
    let bus = pipeline.bus().unwrap();
    let msg = bus
        .timed_pop_filtered(gst::ClockTime::from_seconds(5), &[gst::MessageType::Error])
        .expect("an error message");
    pipeline.set_state(gst::State::Null).unwrap();
    let gst::MessageView::Error(err) = msg.view() else {
        unreachable!()
    };
    (
        err.error(),
        err.error().message().to_string(),
        err.debug().map(|d| d.to_string()).unwrap_or_default(),
    )
}

#[test]
fn missing_location_and_files_are_resource_errors_naming_the_path() {
    let (err, message, _) = start_error(&[]);
    assert!(err.matches(gst::ResourceError::NotFound), "{err:?}");
    assert!(message.contains("`location`"), "{message}");

    let missing = std::env::temp_dir().join("novelty-no-such-dir/none.tum");
    let (err, message, _) = start_error(&[("location", missing.to_str().unwrap().to_value())]);
    assert!(err.matches(gst::ResourceError::NotFound), "{err:?}");
    assert!(message.contains(missing.to_str().unwrap()), "{message}");

    // A directory cannot be read as a text file; found by `auto`, it is not a ROS 2 bag
    // either without an .mcap file.
    let dir = pose_file("x.tum", "");
    let dir = dir.parent().unwrap();
    let (err, message, _) = start_error(&[
        ("location", dir.to_str().unwrap().to_value()),
        ("format", "tum".to_value()),
    ]);
    assert!(err.matches(gst::ResourceError::OpenRead), "{err:?}");
    assert!(message.contains(dir.to_str().unwrap()), "{message}");
    let (err, message, _) = start_error(&[("location", dir.to_str().unwrap().to_value())]);
    assert!(err.matches(gst::ResourceError::NotFound), "{err:?}");
    assert!(
        message.contains(dir.to_str().unwrap()) && message.contains("without an .mcap file"),
        "{message}"
    );
}

#[test]
fn malformed_files_are_format_errors_naming_file_line_and_fault() {
    let cases: &[(&str, &str, &str)] = &[
        ("empty.tum", "", "holds no poses"),
        ("blank.tum", "# header only\n\n", "holds no poses"),
        ("semi.txt", "time;x;y;yaw\n0;0;0;0\n", ":1: unknown format"),
        (
            "short.tum",
            "0 0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n",
            ":2: 7 columns",
        ),
        (
            "word.tum",
            "0 0 0 0 0 0 0 1\n1 a 0 0 0 0 0 1\n",
            ":2: tx `a` is not a number",
        ),
        (
            "nan.tum",
            "0 0 0 0 0 0 0 1\n1 0 0 0 NaN 0 0 1\n",
            ":2: qx is NaN",
        ),
        ("inf.tum", "0 0 0 inf 0 0 0 1\n", ":1: tz is inf"),
        (
            "back.tum",
            "0 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n",
            ":3: timestamp 1 goes backwards (line 2 has 2)",
        ),
        (
            "zero.tum",
            "0 0 0 0 0 0 0 0\n",
            ":1: the orientation quaternion is zero",
        ),
        // Finite but absurd: a position or a quaternion past its bound, a time past the clock.
        (
            "far3e18.tum",
            "0 1 0 0 0 0 0 1\n1 3e18 0 0 0 0 0 1\n",
            ":2: position x is 3e18: a position must be finite and within ±1e6 m",
        ),
        (
            "far1e19.tum",
            "0 1 0 0 0 0 0 1\n1 1e19 0 0 0 0 0 1\n",
            ":2: position x is 1e19",
        ),
        (
            "far1e38.tum",
            "0 0 1e38 0 0 0 0 1\n",
            ":1: position y is 1e38",
        ),
        (
            "far1e300.tum",
            "0 0 0 -1e300 0 0 0 1\n",
            ":1: position z is -1e300",
        ),
        (
            "quat.tum",
            "0 0 0 0 1e200 0 0 0\n",
            ":1: quaternion qx is 1e200",
        ),
        (
            "late.tum",
            "0 0 0 0 0 0 0 1\n1e38 0 0 0 0 0 0 1\n",
            ":2: timestamp 1e38 s is beyond the ±1.8e10 s",
        ),
        (
            "far.csv",
            "time,x,y,yaw\n0,0,0,0\n1,-2e6,0,0\n",
            ":3: position x is -2e6",
        ),
        (
            "cols.csv",
            "time,x,y,yaw\n0,0,0\n",
            ":2: 3 columns, the header has 4",
        ),
        (
            "hdr.csv",
            "time,x,y,z,w\n0,0,0,0,1\n",
            ":1: the CSV header has no `qx",
        ),
    ];
    for (name, text, needle) in cases {
        let path = pose_file(name, text);
        let (err, message, _) = start_error(&[("location", path.to_str().unwrap().to_value())]);
        assert!(err.matches(gst::StreamError::Format), "{name}: {err:?}");
        assert!(
            message.contains(path.to_str().unwrap()),
            "{name}: {message}"
        );
        assert!(
            message.contains(needle),
            "{name}: “{message}” lacks “{needle}”"
        );
    }

    let path = pose_file("binary.tum", "");
    std::fs::write(&path, [0xff, 0xfe, 0x00, 0x81]).unwrap();
    let (err, message, _) = start_error(&[("location", path.to_str().unwrap().to_value())]);
    assert!(err.matches(gst::StreamError::Format), "{err:?}");
    assert!(message.contains("not a text file"), "{message}");
}

#[test]
fn long_quaternions_are_normalised() {
    let path = pose_file("long.tum", "0 0 0 0 0 0 0 2\n1 0 0 0 0 0 0 2\n");
    let mut h = harness(&[("location", path.to_str().unwrap().to_value())]);
    let p = pose_at(&mut h, 0.5).unwrap();
    assert!(close(p.qw, 1.0), "{p:?}");
}

#[test]
fn python_reads_the_pose_from_the_buffer() {
    // What users' own scripts do: PyGObject, Debian's python3-gst-1.0.
    common::init();
    let path = pose_file("walk.tum", &walk_tum());
    // target/<profile>/deps/<test>: `cargo test` builds the library's every crate type there,
    // the shared object Python loads among them, but links it up to target/<profile> only
    // when the library is built for itself. A folder of its own holds a link to it, so that
    // GStreamer scans that one file and not every shared object of deps (proc macros too).
    let deps = std::env::current_exe()
        .unwrap()
        .parent()
        .unwrap()
        .to_path_buf();
    let built = |dir: &Path| Some(dir.join("libgstnovelty.so")).filter(|p| p.exists());
    let so = match built(&deps).or_else(|| built(deps.parent().unwrap())) {
        Some(so) => so,
        None => {
            // Neither (a test binary run from elsewhere): build it, into the same target folder.
            let target_dir = deps.parent().unwrap().parent().unwrap();
            let status =
                std::process::Command::new(std::env::var("CARGO").unwrap_or("cargo".into()))
                    .args(["build", "--lib", "--manifest-path"])
                    .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml"))
                    .arg("--target-dir")
                    .arg(target_dir)
                    .status()
                    .expect("running cargo build --lib");
            assert!(status.success(), "cargo build --lib failed");
            built(deps.parent().unwrap()).expect("cargo build --lib made no libgstnovelty.so")
        }
    };
    let plugin_dir = std::env::temp_dir().join(format!("novelty-python-{}", std::process::id()));
    std::fs::create_dir_all(&plugin_dir).unwrap();
    let link = plugin_dir.join("libgstnovelty.so");
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink(&so, &link).unwrap();
    let script = format!(
        r#"
import gi
gi.require_version("Gst", "1.0")
from gi.repository import Gst
Gst.init(None)
p = Gst.parse_launch(
    "videotestsrc num-buffers=4 ! video/x-raw,width=16,height=16,framerate=4/1 "
    "! posesidecar location={path} ! appsink name=sink")
sink = p.get_by_name("sink")
p.set_state(Gst.State.PLAYING)
while True:
    sample = sink.emit("pull-sample")
    if sample is None:
        break
    buf = sample.get_buffer()
    meta = buf.get_custom_meta("GstNoveltyPoseMeta")
    s = meta.get_structure()
    print("%.6f %.6f %.6f %.6f %s" % (buf.pts / 1e9, s.get_double("x")[1],
          s.get_double("z")[1], s.get_double("qw")[1], s.get_boolean("interpolated")[1]))
p.set_state(Gst.State.NULL)
"#,
        path = path.display()
    );
    let out = std::process::Command::new("/usr/bin/python3")
        .arg("-c")
        .arg(&script)
        .env("GST_PLUGIN_PATH", &plugin_dir)
        .env("GST_REGISTRY", plugin_dir.join("registry.bin"))
        .output()
        .expect("running /usr/bin/python3 (Debian's python3-gst-1.0)");
    let _ = std::fs::remove_dir_all(&plugin_dir);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "python failed: {}\n{stdout}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: Vec<Vec<String>> = stdout
        .lines()
        .map(|l| l.split_whitespace().map(String::from).collect())
        .collect();
    assert_eq!(rows.len(), 4, "{stdout}");
    for row in rows {
        let t: f64 = row[0].parse().unwrap();
        let x: f64 = row[1].parse().unwrap();
        assert!(close(x, t), "{row:?}");
        assert_eq!(row[2], "1.500000");
        assert_eq!(row[4], if t == 0.0 { "False" } else { "True" });
    }
}

#[test]
fn each_gap_is_warned_about_once() {
    use std::sync::{Arc, Mutex};
    common::init();
    let warnings = Arc::new(Mutex::new(Vec::<String>::new()));
    let sink = warnings.clone();
    gst::log::set_threshold_for_name("posesidecar", gst::DebugLevel::Warning);
    gst::log::add_log_function(move |cat, level, _, _, _, object, msg| {
        let ours = object.is_some_and(|o| o.to_string().contains("gap-warnings"));
        if cat.name() == "posesidecar" && level == gst::DebugLevel::Warning && ours {
            sink.lock()
                .unwrap()
                .push(msg.get().map(|m| m.to_string()).unwrap_or_default());
        }
    });
    let path = pose_file(
        "gaps.tum",
        "0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n4 0 0 0 0 0 0 1\n5 0 0 0 0 0 0 1\n9 0 0 0 0 0 0 1\n",
    );
    let element = gst::ElementFactory::make("posesidecar")
        .name("gap-warnings")
        .property("location", path.to_str().unwrap())
        .build()
        .unwrap();
    let mut h = gst_check::Harness::with_element(&element, Some("sink"), Some("src"));
    h.set_src_caps_str("video/x-raw,format=RGB,width=4,height=4,framerate=10/1");
    for t in [0.5, 1.5, 2.0, 3.5, 4.5, 5.5, 6.0, 8.0, 10.0, 11.0] {
        push_at(&mut h, t);
    }
    let w = warnings.lock().unwrap().clone();
    assert_eq!(w.len(), 3, "{w:#?}");
    assert!(
        w[0].contains("1.000 s and 4.000 s are 3.000 s apart"),
        "{}",
        w[0]
    );
    assert!(w[1].contains("5.000 s and 9.000 s"), "{}", w[1]);
    assert!(w[2].contains("outside the file's span"), "{}", w[2]);
}

// ROS 2 bags. tests/data/ros2/walk was written by rosbags, a ROS 2 bag library of its own
// (tests/data/ros2/make_bag.py says how): a robot on a circle of 1 m at 0.5 rad/s, its camera
// on /tf through map → odom → base_link → camera_optical (the last on /tf_static), and the same
// poses on /camera/pose and /odom. The poses below are computed here as that script does.

fn bag() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/ros2/walk")
}

type Rigid = ([f64; 3], [f64; 4]);

fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let ([x1, y1, z1, w1], [x2, y2, z2, w2]) = (a, b);
    [
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
    ]
}

fn then(a: Rigid, b: Rigid) -> Rigid {
    let v = qmul(
        qmul(a.1, [b.0[0], b.0[1], b.0[2], 0.0]),
        [-a.1[0], -a.1[1], -a.1[2], a.1[3]],
    );
    (
        [a.0[0] + v[0], a.0[1] + v[1], a.0[2] + v[2]],
        qmul(a.1, b.1),
    )
}

fn yaw(deg: f64) -> [f64; 4] {
    let h = deg.to_radians() / 2.0;
    [0.0, 0.0, h.sin(), h.cos()]
}

const MAP_ODOM: Rigid = (
    [2.0, 0.0, 0.0],
    [0.0, 0.0, 0.258_819_045_102_520_74, 0.965_925_826_289_068_3],
);
const BASE_CAMERA: Rigid = ([0.2, 0.0, 0.4], [-0.5, 0.5, -0.5, 0.5]);

fn odom_base(t: f64) -> Rigid {
    let a = 0.5 * t;
    ([a.cos(), a.sin(), 0.0], yaw(a.to_degrees() + 90.0))
}

/// Within 1 mm and 1e-3 of the quaternion (either sign): linear interpolation between 20 Hz
/// samples on a 1 m circle is off by under 0.1 mm.
fn assert_pose(h: &mut gst_check::Harness, t: f64, expected: Rigid) {
    let p = pose_at(h, t).unwrap_or_else(|| panic!("a pose at {t} s"));
    let got = ([p.x, p.y, p.z], [p.qx, p.qy, p.qz, p.qw]);
    let position = (0..3).all(|k| (got.0[k] - expected.0[k]).abs() < 1e-3);
    let dot: f64 = (0..4).map(|k| got.1[k] * expected.1[k]).sum();
    assert!(
        position && dot.abs() > 1.0 - 1e-6,
        "at {t} s: {got:?}, expected {expected:?}"
    );
}

#[test]
fn a_ros2_bag_s_tf_chain_gives_the_camera_s_pose() {
    let location = bag().to_str().unwrap().to_value();
    // Three links: map → odom (2 Hz), odom → base_link (20 Hz), base_link → camera_optical
    // (static); the stamps are epoch times, so the first becomes stream time 0.
    let mut h = harness(&[
        ("location", location.clone()),
        ("frame", "camera_optical".to_value()),
        ("parent", "map".to_value()),
        ("time-base", "first-sample".to_value()),
    ]);
    for t in [0.0, 0.05, 1.234, 3.0, 4.71, 5.99] {
        assert_pose(&mut h, t, then(then(MAP_ODOM, odom_base(t)), BASE_CAMERA));
    }
    // In the odometry's frame instead; and the robot's own frame, up to the root (map).
    let mut h = harness(&[
        ("location", location.clone()),
        ("frame", "camera_optical".to_value()),
        ("parent", "odom".to_value()),
        ("time-base", "first-sample".to_value()),
    ]);
    assert_pose(&mut h, 2.5, then(odom_base(2.5), BASE_CAMERA));
    let mut h = harness(&[
        ("location", location),
        ("format", "mcap".to_value()),
        ("frame", "base_link".to_value()),
        ("time-base", "first-sample".to_value()),
    ]);
    assert_pose(&mut h, 2.5, then(MAP_ODOM, odom_base(2.5)));
}

#[test]
fn a_ros2_bag_s_pose_topics_are_read_at_their_headers_times() {
    // The .mcap file itself, found by its magic.
    let file = bag().join("walk.mcap");
    let mut h = harness(&[
        ("location", file.to_str().unwrap().to_value()),
        ("topic", "/camera/pose".to_value()),
        ("time-base", "first-sample".to_value()),
    ]);
    for t in [0.0, 0.7, 0.75, 5.0] {
        assert_pose(&mut h, t, then(then(MAP_ODOM, odom_base(t)), BASE_CAMERA));
    }
    let mut h = harness(&[
        ("location", file.to_str().unwrap().to_value()),
        ("topic", "/odom".to_value()),
        ("time-base", "first-sample".to_value()),
    ]);
    for t in [0.0, 2.02, 6.0] {
        assert_pose(&mut h, t, odom_base(t));
    }
    assert!(pose_at(&mut h, 6.01).is_none(), "past the bag's last stamp");
}

/// A bag written by the mcap crate: `messages` (CDR bytes) on one channel of `schema`.
fn mcap_bag(name: &str, topic: &str, schema: &str, messages: &[Vec<u8>]) -> PathBuf {
    let path = pose_file(name, "");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&path).unwrap(),
    ))
    .unwrap();
    let schema_id = w.add_schema(schema, "ros2msg", b"").unwrap();
    let channel = w
        .add_channel(schema_id, topic, "cdr", &std::collections::BTreeMap::new())
        .unwrap();
    for (k, data) in messages.iter().enumerate() {
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: k as u32,
            log_time: k as u64 * 100_000_000,
            publish_time: k as u64 * 100_000_000,
        };
        w.write_to_known_channel(&header, data).unwrap();
    }
    w.finish().unwrap();
    path
}

/// A geometry_msgs/msg/PoseStamped at `sec`, as ROS 2 encodes it: CDR, little-endian, frame
/// "map", the position (x, 0, 0) and no rotation.
fn pose_stamped(sec: i32, x: f64) -> Vec<u8> {
    let mut m = vec![0, 1, 0, 0];
    m.extend(sec.to_le_bytes());
    m.extend(0u32.to_le_bytes());
    m.extend(4u32.to_le_bytes());
    m.extend(b"map\0");
    // The doubles align to 8 counted from the end of the 4-byte encapsulation: the header's 16
    // bytes leave them aligned.
    for v in [x, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0] {
        m.extend(f64::to_le_bytes(v));
    }
    m
}

#[test]
fn bad_ros2_bags_are_refused_naming_the_topic_and_the_message() {
    let location = bag().to_str().unwrap().to_value();
    let refused = |props: &[(&str, glib::Value)]| {
        let mut all = vec![("location", location.clone())];
        all.extend(props.iter().cloned());
        let (err, message, _) = start_error(&all);
        assert!(err.matches(gst::StreamError::Format), "{err:?}: {message}");
        message
    };
    let m = refused(&[]);
    assert!(
        m.contains("several pose topics") && m.contains("one of /camera/pose, /odom"),
        "{m}"
    );
    let m = refused(&[("topic", "/nope".to_value())]);
    assert!(
        m.contains("no topic \"/nope\"") && m.contains("/camera/image (sensor_msgs/msg/Image)"),
        "{m}"
    );
    let m = refused(&[("topic", "/camera/image".to_value())]);
    assert!(
        m.contains("sensor_msgs/msg/Image, not a type posesidecar reads"),
        "{m}"
    );
    let m = refused(&[("topic", "/tf".to_value())]);
    assert!(m.contains("set `frame`"), "{m}");
    let m = refused(&[
        ("frame", "camera_optical".to_value()),
        ("parent", "earth".to_value()),
    ]);
    assert!(
        m.contains("do not reach \"camera_optical\" from \"earth\"")
            && m.contains("camera_optical → base_link → odom → map"),
        "{m}"
    );
    let m = refused(&[("frame", "lens".to_value())]);
    assert!(
        m.contains("child frame \"lens\"") && m.contains("camera_optical"),
        "{m}"
    );

    // A message cut short, and one that is not CDR: named by topic and number.
    let mut cut = pose_stamped(3, 1.0);
    cut.truncate(40);
    let cut = mcap_bag(
        "cut.mcap",
        "/pose",
        "geometry_msgs/msg/PoseStamped",
        &[pose_stamped(1, 0.0), pose_stamped(2, 0.5), cut],
    );
    let (err, m, _) = start_error(&[("location", cut.to_str().unwrap().to_value())]);
    assert!(err.matches(gst::StreamError::Format), "{err:?}");
    assert!(
        m.contains(cut.to_str().unwrap()) && m.contains("message 3 on /pose: it ends at byte 40"),
        "{m}"
    );
    let mut xcdr2 = pose_stamped(1, 0.0);
    xcdr2[1] = 7;
    let other = mcap_bag(
        "xcdr2.mcap",
        "/pose",
        "geometry_msgs/msg/PoseStamped",
        &[xcdr2],
    );
    let (_, m, _) = start_error(&[("location", other.to_str().unwrap().to_value())]);
    assert!(
        m.contains("message 1 on /pose: its encapsulation is 0x0007"),
        "{m}"
    );
    // The magic and nothing after it.
    let broken = pose_file("broken.mcap", "");
    std::fs::write(&broken, b"\x89MCAP0\r\n\x01\x02").unwrap();
    let (_, m, _) = start_error(&[("location", broken.to_str().unwrap().to_value())]);
    assert!(m.contains("not a readable MCAP file"), "{m}");
    // A bag's properties on a text file.
    let tum = pose_file("walk.tum", &walk_tum());
    let (err, m, _) = start_error(&[
        ("location", tum.to_str().unwrap().to_value()),
        ("topic", "/odom".to_value()),
    ]);
    assert!(err.matches(gst::LibraryError::Settings), "{err:?}");
    assert!(m.contains("`topic` is for ROS 2 bags"), "{m}");
}

#[test]
fn a_bag_written_by_the_mcap_crate_is_read_as_ros_2_writes_it() {
    // Encoded here as ROS 2 does, stamps 1 s apart: a track of three poses along x.
    let bag = mcap_bag(
        "three.mcap",
        "/pose",
        "geometry_msgs/msg/PoseStamped",
        &[
            pose_stamped(10, 0.0),
            pose_stamped(11, 1.0),
            pose_stamped(12, 4.0),
        ],
    );
    let mut h = harness(&[("location", bag.to_str().unwrap().to_value())]);
    let p = pose_at(&mut h, 11.5).unwrap();
    assert!(close(p.x, 2.5) && close(p.qw, 1.0), "{p:?}");
    assert!(pose_at(&mut h, 9.9).is_none());
}
