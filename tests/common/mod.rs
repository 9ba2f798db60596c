// SPDX-License-Identifier: MPL-2.0
// Shared by the integration tests: plugin registration, pipelines, and (from the testkit
// crate) the test worlds and the histogram reference.
#![allow(dead_code)]

#[allow(unused_imports)]
pub use novelty_testkit::{photos, reference, world};

pub mod events;
pub mod photo_walks;

use std::sync::Once;

/// Initialises GStreamer and registers the plugin statically, once per test binary.
pub fn init() {
    static INIT: Once = Once::new();
    INIT.call_once(|| {
        gst::init().unwrap();
        gstnovelty::plugin_register_static().expect("registering the novelty plugin");
    });
}

/// A pipeline from a gst-launch-1.0 description.
pub fn launch(description: &str) -> gst::Pipeline {
    use gst::prelude::*;
    init();
    gst::parse::launch(description)
        .unwrap_or_else(|e| panic!("{description}: {e}"))
        .downcast::<gst::Pipeline>()
        .expect("a pipeline")
}

/// The appsrc called `name` in `pipeline`.
pub fn app_src(pipeline: &gst::Pipeline, name: &str) -> gst_app::AppSrc {
    use gst::prelude::*;
    pipeline
        .by_name(name)
        .unwrap()
        .downcast()
        .expect("an appsrc")
}

/// The appsink called `name` in `pipeline`.
pub fn app_sink(pipeline: &gst::Pipeline, name: &str) -> gst_app::AppSink {
    use gst::prelude::*;
    pipeline
        .by_name(name)
        .unwrap()
        .downcast()
        .expect("an appsink")
}

/// Calls `f` with a core view of `buffer`'s frame as `info` lays it out.
pub fn with_core_frame<R>(
    buffer: &gst::Buffer,
    info: &gst_video::VideoInfo,
    format: gstnovelty::core::frame::PixelFormat,
    yuv: gstnovelty::core::colour::YuvToRgb,
    f: impl FnOnce(&gstnovelty::core::frame::Frame) -> R,
) -> R {
    use gst_video::prelude::*;
    let frame = gst_video::VideoFrameRef::from_buffer_ref_readable(buffer.as_ref(), info)
        .expect("a mappable frame");
    let n = frame.n_planes() as usize;
    let planes: Vec<&[u8]> = (0..n)
        .map(|p| frame.plane_data(p as u32).unwrap())
        .collect();
    let strides: Vec<usize> = frame.plane_stride()[..n]
        .iter()
        .map(|&s| s as usize)
        .collect();
    let core = gstnovelty::core::frame::Frame::new(
        format,
        info.width() as usize,
        info.height() as usize,
        &planes,
        &strides,
        yuv,
    )
    .expect("a whole frame");
    f(&core)
}

/// What a pass through a pipeline gave: each output buffer's score meta, the `novelty`
/// messages, the first error, and the memory's read-only properties at the end.
pub struct PassOutput {
    pub scores: Vec<Option<gstnovelty::meta::ScoreMeta>>,
    /// Each output buffer's bytes, with `run_frames_keeping`.
    pub pixels: Vec<Vec<u8>>,
    pub messages: Vec<gst::Structure>,
    /// The `novelty-event` messages, where `changeevents` is in the pipeline.
    pub events: Vec<gst::Structure>,
    pub error: Option<(glib::Error, String)>,
    pub units: u32,
    pub model_bytes: u64,
}

impl PassOutput {
    /// Each frame's score (every frame must have one, and no error happened).
    pub fn scores(&self) -> Vec<f64> {
        assert!(self.error.is_none(), "{:?}", self.error);
        self.scores
            .iter()
            .map(|s| s.as_ref().expect("a score meta").score)
            .collect()
    }

    /// Frames judged changed by the automatic threshold.
    pub fn changed(&self) -> Vec<bool> {
        assert!(self.error.is_none(), "{:?}", self.error);
        self.scores
            .iter()
            .map(|s| s.as_ref().expect("a score meta").changed)
            .collect()
    }

    /// Frames in alarm.
    pub fn alarms(&self) -> Vec<bool> {
        assert!(self.error.is_none(), "{:?}", self.error);
        self.scores
            .iter()
            .map(|s| s.as_ref().expect("a score meta").alarm)
            .collect()
    }
}

/// Pushes RGB `frames` (`width`×`height`, at `fps`) through `appsrc ! ELEMENTS ! appsink`,
/// where `elements` names the memory `gngmemory name=memory ...` when there is one, and
/// collects what comes out.
pub fn run_frames(
    frames: &[Vec<u8>],
    width: usize,
    height: usize,
    fps: f64,
    elements: &str,
) -> PassOutput {
    run_frames_keeping(frames, width, height, fps, elements, false)
}

/// `run_frames`, also keeping each output buffer's bytes (`PassOutput::pixels`) when `keep`:
/// for `elements` that end in a format whose rows have no padding (RGB or RGBA at a width whose
/// row is a multiple of 4 bytes).
pub fn run_frames_keeping(
    frames: &[Vec<u8>],
    width: usize,
    height: usize,
    fps: f64,
    elements: &str,
    keep: bool,
) -> PassOutput {
    let pipeline = launch(&format!(
        "appsrc name=src format=time caps=video/x-raw,format=RGB,width={width},height={height},\
         framerate={}/1 ! {elements} ! appsink name=sink sync=false",
        fps.round() as u32
    ));
    let src = app_src(&pipeline, "src");
    run_pipeline(pipeline, keep, move || {
        for (i, rgb) in frames.iter().enumerate() {
            let mut buffer = gst::Buffer::from_slice(rgb.clone());
            buffer
                .get_mut()
                .unwrap()
                .set_pts(gst::ClockTime::from_nseconds((i as f64 / fps * 1e9) as u64));
            if src.push_buffer(buffer).is_err() {
                break;
            }
        }
        let _ = src.end_of_stream();
    })
}

/// Runs `description`, a pipeline from a source of its own to `... ! ELEMENTS`, into an appsink,
/// and collects what comes out as `run_frames` does.
pub fn run_source(description: &str, keep: bool) -> PassOutput {
    let pipeline = launch(&format!("{description} ! appsink name=sink sync=false"));
    run_pipeline(pipeline, keep, || {})
}

/// Plays `pipeline` (whose sink is the appsink `sink`), calls `feed` once it plays, and collects
/// the score metas, messages and the first error until EOS.
fn run_pipeline(pipeline: gst::Pipeline, keep: bool, feed: impl FnOnce()) -> PassOutput {
    use gst::prelude::*;
    let sink = app_sink(&pipeline, "sink");
    let bus = pipeline.bus().unwrap();
    let mut out = PassOutput {
        scores: Vec::new(),
        pixels: Vec::new(),
        messages: Vec::new(),
        events: Vec::new(),
        error: None,
        units: 0,
        model_bytes: 0,
    };
    let take_error = |msg: &gst::Message| match msg.view() {
        gst::MessageView::Error(e) => Some((e.error(), e.error().message().to_string())),
        _ => None,
    };
    if pipeline.set_state(gst::State::Playing).is_err() {
        let msg = bus
            .timed_pop_filtered(gst::ClockTime::from_seconds(5), &[gst::MessageType::Error])
            .expect("an error message");
        out.error = take_error(&msg);
        pipeline.set_state(gst::State::Null).unwrap();
        return out;
    }
    // The sink is drained on its own thread, so that the source never waits for it.
    let drain = std::thread::spawn(move || {
        let (mut scores, mut pixels) = (Vec::new(), Vec::new());
        while let Ok(sample) = sink.pull_sample() {
            let buffer = sample.buffer().unwrap();
            scores.push(gstnovelty::meta::ScoreMeta::read(buffer).unwrap());
            if keep {
                pixels.push(buffer.map_readable().unwrap().to_vec());
            }
        }
        (scores, pixels)
    });
    feed();
    // Until EOS or an error, however long a loaded machine takes: a pass cut short would
    // read the units of a memory still learning, and its model saved half-way.
    for msg in bus.iter_timed(gst::ClockTime::NONE) {
        if let Some(s) = msg.structure().filter(|s| s.name() == "novelty") {
            out.messages.push(s.to_owned());
        }
        if let Some(s) = msg.structure().filter(|s| s.name() == "novelty-event") {
            out.events.push(s.to_owned());
        }
        if let Some(e) = take_error(&msg) {
            out.error = Some(e);
            break;
        }
        if msg.type_() == gst::MessageType::Eos {
            break;
        }
    }
    if let Some(memory) = pipeline.by_name("memory") {
        out.units = memory.property::<u32>("units");
        out.model_bytes = memory.property::<u64>("model-bytes");
    }
    pipeline.set_state(gst::State::Null).unwrap();
    (out.scores, out.pixels) = drain.join().expect("the sink's thread");
    out
}

/// The score above which a share `rate` of `baseline` lies.
pub fn quantile_threshold(baseline: &[f64], rate: f64) -> f64 {
    let mut s = baseline.to_vec();
    s.sort_by(f64::total_cmp);
    let k = ((1.0 - rate) * s.len() as f64).floor() as usize;
    s[k.min(s.len() - 1)]
}

/// The text of the error a pipeline posts when it is started, and it set back to NULL; fails
/// when none comes within ten seconds.
pub fn start_error(description: &str) -> String {
    use gst::prelude::*;
    init();
    let pipeline = launch(description);
    let _ = pipeline.set_state(gst::State::Playing);
    let msg = pipeline
        .bus()
        .unwrap()
        .timed_pop_filtered(gst::ClockTime::from_seconds(10), &[gst::MessageType::Error])
        .unwrap_or_else(|| panic!("no error at start of {description}"));
    let text = match msg.view() {
        gst::MessageView::Error(e) => e.error().to_string(),
        _ => unreachable!("filtered for errors"),
    };
    pipeline.set_state(gst::State::Null).unwrap();
    text
}
