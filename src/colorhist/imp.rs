// SPDX-License-Identifier: MPL-2.0
use std::sync::{LazyLock, Mutex};

use gst::glib;
use gst::prelude::*;
use gst::subclass::prelude::*;
use gst_base::subclass::prelude::*;

use super::NoveltyNormalize;
use crate::core::colour::YuvToRgb;
use crate::core::defaults::colorhist as defaults;
use crate::core::frame::PixelFormat;
use crate::core::histogram::{
    self, Balance, Gain, HistogramParams, Histogrammer, ZoomedHistogrammer,
};
use crate::meta::{HistogramMeta, PoseMeta};
use crate::video::{core_frame, pixel_format, yuv_conversion};

static CAT: LazyLock<gst::DebugCategory> = LazyLock::new(|| {
    gst::DebugCategory::new(
        "colorhist",
        gst::DebugColorFlags::empty(),
        Some("Colour histogram of video frames"),
    )
});

// The core's (`core::defaults`, with why each is what it is), so that what the core's tests
// measure "with the defaults" is what a pipeline does.
const DEFAULT_BINS: u32 = defaults::BINS;
const DEFAULT_BLUR: u32 = defaults::BLUR;
const DEFAULT_SUBSAMPLE: u32 = defaults::SUBSAMPLE;
const DEFAULT_MAX_SAMPLES: u64 = defaults::MAX_SAMPLES;
const MIN_MAX_SAMPLES: u64 = 1000;
const DEFAULT_COLUMNS: u32 = defaults::COLUMNS;
const DEFAULT_ROWS: u32 = defaults::ROWS;
const DEFAULT_NORMALIZE: NoveltyNormalize = NoveltyNormalize::Memory;

#[derive(Debug, Clone, Copy)]
struct Settings {
    /// The histogram's parameters, `subsample` as set: 0 for automatic.
    params: HistogramParams,
    max_samples: u64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            params: HistogramParams {
                bins: DEFAULT_BINS,
                blur: DEFAULT_BLUR,
                subsample: DEFAULT_SUBSAMPLE,
                columns: DEFAULT_COLUMNS,
                rows: DEFAULT_ROWS,
                normalize: DEFAULT_NORMALIZE.into(),
            },
            max_samples: DEFAULT_MAX_SAMPLES,
        }
    }
}

impl Settings {
    /// The parameters a frame of `info`'s size is measured with: an explicit `subsample` as
    /// set, an automatic one the least that keeps within `max-samples`.
    fn params_for(&self, info: &gst_video::VideoInfo) -> HistogramParams {
        let subsample = match self.params.subsample {
            0 => histogram::subsample_for(
                info.width() as usize,
                info.height() as usize,
                self.max_samples,
            ),
            k => k,
        };
        HistogramParams {
            subsample,
            ..self.params
        }
    }
}

struct State {
    info: gst_video::VideoInfo,
    format: PixelFormat,
    yuv: YuvToRgb,
    histogrammer: Histogrammer,
    // Frames a PTZ camera took zoomed in: the memory's grid over the cells they show.
    zoomed: ZoomedHistogrammer,
}

pub struct ColorHist {
    settings: Mutex<Settings>,
    state: Mutex<Option<State>>,
    // The gain and the balance the last `novelty-light` event from downstream asked for: apart
    // from the state, as the event may come from another thread while a frame is binned.
    requested: Mutex<(Gain, Balance)>,
}

impl Default for ColorHist {
    fn default() -> Self {
        ColorHist {
            settings: Mutex::default(),
            state: Mutex::default(),
            requested: Mutex::new((Gain::ONE, Balance::ONE)),
        }
    }
}

#[glib::object_subclass]
impl ObjectSubclass for ColorHist {
    const NAME: &'static str = "GstColorHist";
    type Type = super::ColorHist;
    type ParentType = gst_base::BaseTransform;
}

impl ObjectImpl for ColorHist {
    fn properties() -> &'static [glib::ParamSpec] {
        static PROPERTIES: LazyLock<Vec<glib::ParamSpec>> = LazyLock::new(|| {
            vec![
                glib::ParamSpecUInt::builder("bins")
                    .nick("Bins")
                    .blurb("Bins per colour channel; the histogram has bins³ bins per strip")
                    .minimum(histogram::MIN_BINS)
                    .maximum(histogram::MAX_BINS)
                    .default_value(DEFAULT_BINS)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt::builder("blur")
                    .nick("Blur")
                    .blurb("Radius of the box blur before binning (1 = the paper's 3×3, 0 = none)")
                    .minimum(0)
                    .maximum(histogram::MAX_BLUR)
                    .default_value(DEFAULT_BLUR)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt::builder("subsample")
                    .nick("Subsample")
                    .blurb(
                        "Count every Nth pixel in each direction: the frame is decimated before \
                         the blur (0 = automatic: the least N that leaves at most max-samples \
                         pixels)",
                    )
                    .minimum(0)
                    .maximum(histogram::MAX_SUBSAMPLE)
                    .default_value(DEFAULT_SUBSAMPLE)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt64::builder("max-samples")
                    .nick("Max samples")
                    .blurb(
                        "With subsample=0: the most pixels of a frame to count; larger frames \
                         are decimated to within it (at most every 16th pixel)",
                    )
                    .minimum(MIN_MAX_SAMPLES)
                    .default_value(DEFAULT_MAX_SAMPLES)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt::builder("columns")
                    .nick("Columns")
                    .blurb("Vertical strips, one histogram each, for gngmemory scoring=strips (1 = the paper's whole frame)")
                    .minimum(histogram::MIN_COLUMNS)
                    .maximum(histogram::MAX_COLUMNS)
                    .default_value(DEFAULT_COLUMNS)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt::builder("rows")
                    .nick("Rows")
                    .blurb("Rows each strip is cut into, one histogram a cell, for gngmemory scoring=strips (1 = strips of the whole height)")
                    .minimum(histogram::MIN_ROWS)
                    .maximum(histogram::MAX_ROWS)
                    .default_value(DEFAULT_ROWS)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecEnum::builder_with_default("normalize", DEFAULT_NORMALIZE)
                    .nick("Normalize")
                    .blurb(
                        "How the values are scaled before binning, against changes of light: \
                         none (the paper), gain (each frame to a fixed mean brightness) or \
                         memory (by the gain gngmemory downstream measures against its memory; \
                         as none without one)",
                    )
                    .mutable_playing()
                    .build(),
            ]
        });
        PROPERTIES.as_ref()
    }

    fn set_property(&self, _id: usize, value: &glib::Value, pspec: &glib::ParamSpec) {
        let mut settings = self.settings.lock().unwrap();
        if pspec.name() == "normalize" {
            let n = value
                .get::<NoveltyNormalize>()
                .expect("type checked upstream");
            settings.params.normalize = n.into();
            gst::info!(
                CAT,
                imp = self,
                "Set normalize to {}",
                settings.params.normalize
            );
            return;
        }
        if pspec.name() == "max-samples" {
            settings.max_samples = value.get::<u64>().expect("type checked upstream");
            gst::info!(
                CAT,
                imp = self,
                "Set max-samples to {}",
                settings.max_samples
            );
            return;
        }
        let v = value.get::<u32>().expect("type checked upstream");
        match pspec.name() {
            "bins" => settings.params.bins = v,
            "blur" => settings.params.blur = v,
            "subsample" => settings.params.subsample = v,
            "columns" => settings.params.columns = v,
            "rows" => settings.params.rows = v,
            _ => unimplemented!(),
        }
        gst::info!(CAT, imp = self, "Set {} to {v}", pspec.name());
    }

    fn property(&self, _id: usize, pspec: &glib::ParamSpec) -> glib::Value {
        let settings = self.settings.lock().unwrap();
        match pspec.name() {
            "bins" => settings.params.bins.to_value(),
            "blur" => settings.params.blur.to_value(),
            "subsample" => settings.params.subsample.to_value(),
            "columns" => settings.params.columns.to_value(),
            "rows" => settings.params.rows.to_value(),
            "max-samples" => settings.max_samples.to_value(),
            "normalize" => NoveltyNormalize::from(settings.params.normalize).to_value(),
            _ => unimplemented!(),
        }
    }
}

impl GstObjectImpl for ColorHist {}

impl ElementImpl for ColorHist {
    fn metadata() -> Option<&'static gst::subclass::ElementMetadata> {
        static ELEMENT_METADATA: LazyLock<gst::subclass::ElementMetadata> = LazyLock::new(|| {
            gst::subclass::ElementMetadata::new(
                "Colour histogram",
                "Filter/Analyzer/Video",
                "Attaches the blurred RGB colour histogram of each frame as a \
                 GstNoveltyHistogramMeta, leaving the pixels untouched",
                "gst-plugin-novelty developers",
            )
        });
        Some(&*ELEMENT_METADATA)
    }

    fn pad_templates() -> &'static [gst::PadTemplate] {
        crate::pads::video_templates()
    }
}

impl BaseTransformImpl for ColorHist {
    const MODE: gst_base::subclass::BaseTransformMode =
        gst_base::subclass::BaseTransformMode::AlwaysInPlace;
    const PASSTHROUGH_ON_SAME_CAPS: bool = false;
    const TRANSFORM_IP_ON_PASSTHROUGH: bool = false;

    fn stop(&self) -> Result<(), gst::ErrorMessage> {
        *self.state.lock().unwrap() = None;
        *self.requested.lock().unwrap() = (Gain::ONE, Balance::ONE);
        gst::debug!(CAT, imp = self, "Stopped");
        Ok(())
    }

    fn src_event(&self, event: gst::Event) -> bool {
        // gngmemory's measure of the light: taken here, not passed on.
        if let Some(asked) = crate::meta::read_light_event(&event) {
            match asked {
                Ok((gain, balance)) => {
                    let before =
                        std::mem::replace(&mut *self.requested.lock().unwrap(), (gain, balance));
                    if before != (gain, balance) {
                        gst::debug!(
                            CAT,
                            imp = self,
                            "Downstream asks for gain {gain}, balance {balance}"
                        );
                    }
                }
                Err(e) => gst::warning!(CAT, imp = self, "Ignoring a malformed light event: {e}"),
            }
            return true;
        }
        self.parent_src_event(event)
    }

    fn set_caps(&self, incaps: &gst::Caps, outcaps: &gst::Caps) -> Result<(), gst::LoggableError> {
        let info = gst_video::VideoInfo::from_caps(incaps)
            .map_err(|_| gst::loggable_error!(CAT, "Invalid video caps {incaps}"))?;
        let format = pixel_format(info.format())
            .ok_or_else(|| gst::loggable_error!(CAT, "Unsupported format {:?}", info.format()))?;
        let params = self.settings.lock().unwrap().params_for(&info);
        let histogrammer = Histogrammer::new(params)
            .map_err(|e| gst::loggable_error!(CAT, "Invalid settings: {e}"))?;
        let yuv = yuv_conversion(&info);
        gst::debug!(
            CAT,
            imp = self,
            "Configured for {incaps} -> {outcaps}, colorimetry {}, subsample {}: {} pixels \
             counted of {}×{}",
            info.colorimetry(),
            params.subsample,
            params.pixels_counted(info.width() as usize, info.height() as usize),
            info.width(),
            info.height()
        );
        *self.state.lock().unwrap() = Some(State {
            info,
            format,
            yuv,
            histogrammer,
            zoomed: ZoomedHistogrammer::default(),
        });
        Ok(())
    }

    fn transform_ip(&self, buf: &mut gst::BufferRef) -> Result<gst::FlowSuccess, gst::FlowError> {
        let settings = *self.settings.lock().unwrap();
        let mut state_guard = self.state.lock().unwrap();
        let state = state_guard.as_mut().ok_or_else(|| {
            gst::element_imp_error!(
                self,
                gst::CoreError::Negotiation,
                ("No caps were negotiated before the first buffer")
            );
            gst::FlowError::NotNegotiated
        })?;
        let params = settings.params_for(&state.info);
        if *state.histogrammer.params() != params {
            // Properties are mutable while playing: the next frame uses the new settings.
            state.histogrammer = Histogrammer::new(params).map_err(|e| {
                gst::element_imp_error!(
                    self,
                    gst::LibraryError::Settings,
                    ("Invalid settings: {}", e)
                );
                gst::FlowError::Error
            })?;
        }

        let (gain, balance) = *self.requested.lock().unwrap();
        state.histogrammer.set_requested_gain(gain);
        state.histogrammer.set_requested_balance(balance);
        // A PTZ camera's zoom, from posesidecar: a bad pose meta is gngmemory's to report.
        let zoom = PoseMeta::read_zoom(buf);
        let (histogram, zoom) = {
            let frame = gst_video::VideoFrameRef::from_buffer_ref_readable(&*buf, &state.info)
                .map_err(|_| {
                    gst::element_imp_error!(
                        self,
                        gst::StreamError::Failed,
                        ("Failed to map the buffer for reading")
                    );
                    gst::FlowError::Error
                })?;
            let core = core_frame(&frame, state.format, state.yuv).map_err(|e| {
                gst::element_imp_error!(
                    self,
                    gst::StreamError::Format,
                    ("The buffer does not hold a whole frame of the negotiated caps"),
                    ["{e}"]
                );
                gst::FlowError::Error
            })?;
            match state.zoomed.compute(&core, params, zoom, gain, balance) {
                Ok(Some((histogram, _))) => (histogram, zoom),
                Ok(None) => (state.histogrammer.compute(&core), 1.0),
                Err(e) => {
                    gst::element_imp_error!(
                        self,
                        gst::LibraryError::Settings,
                        ("Invalid settings for a frame at zoom {}: {}", zoom, e)
                    );
                    return Err(gst::FlowError::Error);
                }
            }
        };
        drop(state_guard);

        if CAT.threshold() >= gst::DebugLevel::Log {
            gst::log!(
                CAT,
                imp = self,
                "{} at {}",
                summary(&histogram),
                buf.pts().display()
            );
        }
        let meta = HistogramMeta {
            zoom,
            ..HistogramMeta::from(histogram)
        };
        meta.add(buf).map_err(|e| {
            gst::element_imp_error!(
                self,
                gst::CoreError::Failed,
                ("Failed to attach the histogram meta"),
                ["{e}"]
            );
            gst::FlowError::Error
        })?;
        Ok(gst::FlowSuccess::Ok)
    }
}

/// One line on a histogram for the debug log: how many bins are used and the largest ones.
fn summary(h: &histogram::Histogram) -> String {
    let bins = h.params.bins as usize;
    let n = h.params.bins_per_strip();
    let mut totals = vec![0u64; n];
    for strip in h.counts.chunks_exact(n) {
        for (t, &c) in totals.iter_mut().zip(strip) {
            *t += u64::from(c);
        }
    }
    let used = totals.iter().filter(|&&c| c > 0).count();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(totals[i]));
    let top: Vec<String> = order
        .iter()
        .take(3)
        .filter(|&&i| totals[i] > 0)
        .map(|&i| {
            format!(
                "(r{} g{} b{}) {:.1}%",
                i / (bins * bins),
                i / bins % bins,
                i % bins,
                100.0 * totals[i] as f64 / h.pixels.max(1) as f64
            )
        })
        .collect();
    format!(
        "{} pixels in {used} of {n} bins; largest: {}",
        h.pixels,
        top.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_unset_properties_are_the_cores_defaults() {
        gst::init().unwrap();
        let info = gst_video::VideoInfo::builder(gst_video::VideoFormat::Rgb, 1920, 1080)
            .build()
            .unwrap();
        assert_eq!(
            Settings::default().params_for(&info),
            defaults::histogram(1920, 1080)
        );
    }
}
