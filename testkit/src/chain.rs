// SPDX-License-Identifier: MPL-2.0
//! `posesidecar ! colorhist ! gngmemory` in plain Rust, as the elements run them: a pose for
//! each frame from a track at the frame's time, the histogram taken with the gain the memory
//! last asked for (colorhist's `normalize=memory`), one `Stream::frame` a frame, the model
//! opened and saved by the core's calls the element makes. The core's measuring tests run
//! on it without GStreamer and give a pipeline's figures: the rendered rooms' passes score
//! the same to the last digit either way.

use std::path::Path;

use novelty_core::colour::YuvToRgb;
use novelty_core::detector::Mode;
use novelty_core::frame::{Frame, PixelFormat};
use novelty_core::histogram::{
    Balance, Gain, HistogramParams, Histogrammer, ZoomedHistogrammer, subsample_for,
};
use novelty_core::model::{self, OpenError};
use novelty_core::pose::{PoseAt, PoseTrack};
use novelty_core::stream::{FrameInput, Outcome, Stream, StreamSettings};

/// What the chain is set to: colorhist's histogram (`subsample` 0 for the automatic one, as
/// the property) and gngmemory's frame settings (the geometry's aspect is the frames').
#[derive(Clone, Copy, Debug)]
pub struct ChainSettings {
    pub histogram: HistogramParams,
    pub max_samples: u64,
    pub stream: StreamSettings,
    /// gngmemory's `field-of-view`, degrees across the frame.
    pub field_of_view: f64,
}

impl Default for ChainSettings {
    /// Every property unset.
    fn default() -> Self {
        use novelty_core::defaults::{colorhist, gngmemory};
        ChainSettings {
            histogram: HistogramParams {
                subsample: colorhist::SUBSAMPLE,
                ..colorhist::histogram(1, 1)
            },
            max_samples: colorhist::MAX_SAMPLES,
            stream: gngmemory::stream(0.75),
            field_of_view: gngmemory::FIELD_OF_VIEW,
        }
    }
}

/// One pass's frames: RGB, `width`×`height`, at `fps`, posed by `poses` (posesidecar's
/// defaults: the track's times are stream times, a gap of up to 1 s interpolated).
pub struct Frames<'a> {
    pub rgb: &'a [Vec<u8>],
    pub width: usize,
    pub height: usize,
    pub fps: f64,
    pub poses: Option<&'a PoseTrack>,
}

/// Why a pass could not run: the model could not be opened, or a frame not taken.
#[derive(Debug)]
pub enum ChainError {
    Open(OpenError),
    Frame(usize, String),
    Save(String),
}

impl std::fmt::Display for ChainError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ChainError::Open(e) => write!(f, "{e}"),
            ChainError::Frame(i, e) => write!(f, "frame {i}: {e}"),
            ChainError::Save(e) => write!(f, "saving the model: {e}"),
        }
    }
}

impl std::error::Error for ChainError {}

/// posesidecar's `max-gap` default: poses further apart are not interpolated.
const MAX_GAP_SECONDS: f64 = 1.0;

/// Runs `frames` through the chain in `mode` on the model at `path` (opened as gngmemory opens
/// it, and saved at the end in the modes that write it, as at EOS): each frame's outcome.
pub fn run(
    path: &Path,
    mode: Mode,
    frames: &Frames,
    settings: &ChainSettings,
) -> Result<Vec<Outcome>, ChainError> {
    let rule = settings.stream.decision.thresholds.rule();
    let opened = model::open(path, mode, rule).map_err(ChainError::Open)?;
    let mut stream = Stream::new(mode, opened.memory);
    let outcomes = frames_through(&mut stream, frames, settings)?;
    if stream.is_dirty()
        && let Some(memory) = stream.memory()
    {
        model::save(memory, path).map_err(|e| ChainError::Save(e.to_string()))?;
    }
    Ok(outcomes)
}

/// The frames through `stream`, without a model file.
pub fn frames_through(
    stream: &mut Stream,
    frames: &Frames,
    settings: &ChainSettings,
) -> Result<Vec<Outcome>, ChainError> {
    let (w, h) = (frames.width, frames.height);
    let mut params = settings.histogram;
    if params.subsample == 0 {
        params.subsample = subsample_for(w, h, settings.max_samples);
    }
    let mut histogrammer =
        Histogrammer::new(params).map_err(|e| ChainError::Frame(0, e.to_string()))?;
    let mut stream_settings = settings.stream;
    stream_settings.geometry = novelty_core::memory::coverage::ViewGeometry::new(
        stream_settings.geometry.axes,
        settings.field_of_view,
        h as f64 / w as f64,
    );
    // Without pixels to make them from, as gngmemory on caps other than raw video.
    stream_settings.thumbnails = false;
    let mut zoomed = ZoomedHistogrammer::default();
    let mut requested = Gain::ONE;
    let mut hint = 0;
    let mut outcomes = Vec::with_capacity(frames.rgb.len());
    for (i, rgb) in frames.rgb.iter().enumerate() {
        let time = (i as f64 / frames.fps * 1e9) as u64;
        let t = time as f64 / 1e9;
        let pose =
            frames
                .poses
                .and_then(|track| match track.at_near(t, MAX_GAP_SECONDS, &mut hint) {
                    PoseAt::Pose { pose, .. } => pose.check().is_ok().then_some(pose),
                    _ => None,
                });
        // A PTZ track's zoom, as posesidecar puts it in the pose meta.
        let zoom = match (pose, frames.poses) {
            (Some(_), Some(track)) => track.zoom_at(t, hint),
            _ => 1.0,
        };
        histogrammer.set_requested_gain(requested);
        let frame = Frame::new(
            PixelFormat::Rgb,
            w,
            h,
            &[rgb],
            &[w * 3],
            YuvToRgb::default(),
        )
        .map_err(|e| ChainError::Frame(i, e.to_string()))?;
        let (histogram, zoom) = match zoomed
            .compute(&frame, params, zoom, requested, Balance::ONE)
            .map_err(|e| ChainError::Frame(i, e.to_string()))?
        {
            Some((histogram, _)) => (histogram, zoom),
            None => (histogrammer.compute(&frame), 1.0),
        };
        let input = FrameInput {
            histogram: histogram.params,
            counts: &histogram.counts,
            pixels: histogram.pixels,
            gain: histogram.gain,
            pose,
            zoom,
            time: Some(time),
        };
        let outcome = stream
            .frame(&input, &stream_settings)
            .map_err(|e| ChainError::Frame(i, e.to_string()))?;
        if let Some(gain) = outcome.light_request {
            requested = gain;
        }
        outcomes.push(outcome);
    }
    Ok(outcomes)
}
