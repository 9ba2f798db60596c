// SPDX-License-Identifier: MPL-2.0
// Frames for changeevents' tests: RGB buffers carrying a score meta (the alarm), ROI metas and a
// pose, pushed through the element in a harness.

use gst::prelude::*;
use gstnovelty::core::detector::ThresholdSource;
use gstnovelty::meta::{PoseMeta, ScoreMeta, StripScore};

pub const FRAME_MS: u64 = 100;

pub struct Frame {
    pub alarm: bool,
    pub score: f64,
    pub unit: u32,
    pub region: Option<(u32, u32, u32, u32)>,
    pub pose_x: Option<f64>,
    /// Of ten cells, how many score above the threshold (the rest far below): none gives a
    /// meta without cells.
    pub cells_changed: usize,
}

pub fn quiet() -> Frame {
    Frame {
        alarm: false,
        score: 0.1,
        unit: 0,
        region: None,
        pose_x: None,
        cells_changed: 0,
    }
}

pub fn alarm(score: f64, unit: u32, region: (u32, u32, u32, u32)) -> Frame {
    Frame {
        alarm: true,
        score,
        unit,
        region: Some(region),
        pose_x: Some(f64::from(unit)),
        cells_changed: 0,
    }
}

pub const W: usize = 64;
pub const H: usize = 48;
/// The colour of a frame: blue for the frame of the highest score (9), grey otherwise.
pub const PEAK: [u8; 3] = [20, 40, 220];
pub const GREY: [u8; 3] = [128, 128, 128];

pub fn buffer(k: u64, f: &Frame) -> gst::Buffer {
    let colour = if f.score >= 9.0 { PEAK } else { GREY };
    let mut buffer = gst::Buffer::from_slice(colour.repeat(W * H));
    let b = buffer.get_mut().unwrap();
    b.set_pts(gst::ClockTime::from_mseconds(k * FRAME_MS));
    b.set_duration(gst::ClockTime::from_mseconds(FRAME_MS));
    ScoreMeta {
        score: f.score,
        threshold: 0.5,
        changed: f.alarm,
        unit: f.unit,
        expected: vec![1.0; 8],
        alarm: f.alarm,
        light: 1.0,
        threshold_rule: ThresholdSource::Fixed,
        strips: (0..10 * usize::from(f.cells_changed > 0))
            .map(|k| StripScore {
                score: if k < f.cells_changed { 2.0 } else { 0.05 },
                unit: f.unit,
                strip: k as u32,
            })
            .collect(),
        ..ScoreMeta::default()
    }
    .add(b)
    .unwrap();
    if let Some(r) = f.region {
        gst_video::VideoRegionOfInterestMeta::add(b, "novelty-change", r);
        // Regions of other kinds are not the change's.
        gst_video::VideoRegionOfInterestMeta::add(b, "face", (0, 0, 1, 1));
    }
    if let Some(x) = f.pose_x {
        PoseMeta {
            x,
            y: 0.5,
            z: 1.5,
            qx: 0.0,
            qy: 0.0,
            qz: 0.0,
            qw: 1.0,
            interpolated: false,
            zoom: 1.0,
        }
        .add(b)
        .unwrap();
    }
    buffer
}

/// Pushes `frames` through `changeevents props`, then end of stream; the `novelty-event`
/// structures posted, in order.
pub fn events(props: &str, frames: &[Frame]) -> Vec<gst::Structure> {
    events_with(props, frames, |_, _| {})
}

/// As `events`, each buffer given to `edit` (with its frame's number) before it is pushed.
pub fn events_with(
    props: &str,
    frames: &[Frame],
    edit: impl Fn(u64, &mut gst::BufferRef),
) -> Vec<gst::Structure> {
    super::init();
    let mut h = gst_check::Harness::new_parse(&format!("changeevents {props}"));
    let bus = gst::Bus::new();
    h.element().unwrap().set_bus(Some(&bus));
    h.set_src_caps_str("video/x-raw,format=RGB,width=64,height=48,framerate=10/1");
    for (k, f) in frames.iter().enumerate() {
        let mut input = buffer(k as u64, f);
        edit(k as u64, input.make_mut());
        let out = h.push_and_pull(input).unwrap();
        assert_eq!(
            out.pts(),
            Some(gst::ClockTime::from_mseconds(k as u64 * FRAME_MS))
        );
    }
    assert!(h.push_event(gst::event::Eos::new()));
    let mut out = Vec::new();
    while let Some(msg) = bus.pop() {
        if let gst::MessageView::Element(m) = msg.view()
            && let Some(s) = m.structure()
            && s.name() == "novelty-event"
        {
            out.push(s.to_owned());
        }
    }
    out
}

/// 20 quiet frames, 30 in alarm with a peak at frame 35 and regions moving right, 40 quiet.
pub fn incident() -> Vec<Frame> {
    let mut frames: Vec<Frame> = (0..20).map(|_| quiet()).collect();
    for k in 20..50 {
        let score = if k == 35 {
            9.0
        } else {
            1.0 + (k % 5) as f64 * 0.1
        };
        frames.push(alarm(score, k % 3, (k - 20, 10, 8, 6)));
    }
    frames.extend((0..40).map(|_| quiet()));
    frames
}

/// 20 quiet frames, 50 (5 s) in alarm with `cells` of ten cells changed, 40 quiet.
pub fn tampering(cells: usize) -> Vec<Frame> {
    let mut frames: Vec<Frame> = (0..20).map(|_| quiet()).collect();
    frames.extend((0..50).map(|_| Frame {
        cells_changed: cells,
        ..alarm(1.5, 1, (0, 0, W as u32, H as u32))
    }));
    frames.extend((0..40).map(|_| quiet()));
    frames
}
