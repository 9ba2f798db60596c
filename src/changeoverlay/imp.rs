// SPDX-License-Identifier: MPL-2.0
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{LazyLock, Mutex};

use gst::glib;
use gst::prelude::*;
use gst::subclass::prelude::*;
use gst_base::prelude::*;
use gst_base::subclass::prelude::*;
use gst_video::subclass::prelude::*;

use super::{ChangeOverlayMethod, ChangeOverlayMode};
use crate::core::backprojection::{
    BackProjector, Changes, HeatMap, Region, Window, bin_excess, clear_strips, keep_changed_strips,
};
use crate::core::colour::{YuvMatrix, YuvRange, YuvToRgb};
use crate::core::frame::PixelFormat;
use crate::core::histogram::GridView;
use crate::core::paint::{Area, Unpainted, paint, paint_area, paint_box};
use crate::meta::{HistogramMeta, ScoreMeta, UnpaintedMeta};
use crate::video::{colorimetry, core_frame, core_frame_mut, pixel_format};

static CAT: LazyLock<gst::DebugCategory> = LazyLock::new(|| {
    gst::DebugCategory::new(
        "changeoverlay",
        gst::DebugColorFlags::empty(),
        Some("Back-projection of histogram changes onto the pixels"),
    )
});

const DEFAULT_RATIO_THRESHOLD: f64 = 0.75;
const DEFAULT_MIN_AREA: u32 = 20;
const DEFAULT_MODE: ChangeOverlayMode = ChangeOverlayMode::Overlay;
const DEFAULT_METHOD: ChangeOverlayMethod = ChangeOverlayMethod::Density;
const DEFAULT_COLOR: u32 = 0xff00_ff00;
const DEFAULT_ALPHA: f64 = 1.0;
const DEFAULT_DRAW_BOXES: bool = false;
const DEFAULT_ALWAYS: bool = false;
const DEFAULT_PERSISTENCE: u32 = 1;
pub(crate) const ROI_TYPE: &str = "novelty-change";

#[derive(Debug, Clone, Copy)]
struct Settings {
    ratio_threshold: f64,
    min_area: u32,
    mode: ChangeOverlayMode,
    method: ChangeOverlayMethod,
    color: u32,
    alpha: f64,
    draw_boxes: bool,
    always: bool,
    persistence: u32,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            ratio_threshold: DEFAULT_RATIO_THRESHOLD,
            min_area: DEFAULT_MIN_AREA,
            mode: DEFAULT_MODE,
            method: DEFAULT_METHOD,
            color: DEFAULT_COLOR,
            alpha: DEFAULT_ALPHA,
            draw_boxes: DEFAULT_DRAW_BOXES,
            always: DEFAULT_ALWAYS,
            persistence: DEFAULT_PERSISTENCE,
        }
    }
}

struct State {
    info: gst_video::VideoInfo,
    format: PixelFormat,
    yuv: YuvToRgb,
    matrix: YuvMatrix,
    range: YuvRange,
    projector: Option<BackProjector>,
    // A PTZ camera's frames zoomed in: the back-projection of the cells they show, over the
    // pixels those cells cover (`Window`), kept apart so that wide frames keep theirs.
    zoomed_projector: Option<BackProjector>,
    window: Option<Window>,
    excess: Vec<f32>,
    // The heat map's painter and its buffers, kept from frame to frame.
    heat_map: HeatMap,
    warned_no_score: bool,
    warned_no_histogram: bool,
    warned_strips: bool,
}

#[derive(Default)]
pub struct ChangeOverlay {
    settings: Mutex<Settings>,
    state: Mutex<Option<State>>,
    /// A `changeevents` downstream takes snapshots: what is painted over is kept on the
    /// frame (`GstNoveltyUnpaintedMeta`), so that its snapshots show the frame unpainted.
    keep_unpainted: AtomicBool,
}

#[glib::object_subclass]
impl ObjectSubclass for ChangeOverlay {
    const NAME: &'static str = "GstChangeOverlay";
    type Type = super::ChangeOverlay;
    type ParentType = gst_video::VideoFilter;
}

impl ObjectImpl for ChangeOverlay {
    fn properties() -> &'static [glib::ParamSpec] {
        static PROPERTIES: LazyLock<Vec<glib::ParamSpec>> = LazyLock::new(|| {
            vec![
                glib::ParamSpecDouble::builder("ratio-threshold")
                    .nick("Ratio threshold")
                    .blurb("τ: a bin is changed when (actual − expected) / (expected + 1) exceeds this")
                    .minimum(0.0)
                    .maximum(1e9)
                    .default_value(DEFAULT_RATIO_THRESHOLD)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt::builder("min-area")
                    .nick("Minimum area")
                    .blurb("λ: regions of fewer 8-connected changed pixels are dropped")
                    .minimum(1)
                    .maximum(u32::MAX)
                    .default_value(DEFAULT_MIN_AREA)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecEnum::builder_with_default("mode", DEFAULT_MODE)
                    .nick("Mode")
                    .blurb("What to paint: overlay, heatmap or mask")
                    .mutable_playing()
                    .build(),
                glib::ParamSpecEnum::builder_with_default("method", DEFAULT_METHOD)
                    .nick("Method")
                    .blurb("Which pixels of a changed cell are the change: paper (every pixel of a bin over ratio-threshold, Algorithm 2) or density (the pixels whose neighbourhood is mostly of such bins' unexpected share)")
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt::builder("color")
                    .nick("Color")
                    .blurb("Colour of the regions and boxes, as ARGB (0xAARRGGBB)")
                    .default_value(DEFAULT_COLOR)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecDouble::builder("alpha")
                    .nick("Alpha")
                    .blurb("Opacity of the painted regions (times the colour's own alpha)")
                    .minimum(0.0)
                    .maximum(1.0)
                    .default_value(DEFAULT_ALPHA)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecBoolean::builder("draw-boxes")
                    .nick("Draw boxes")
                    .blurb("Draw each kept region's bounding box")
                    .default_value(DEFAULT_DRAW_BOXES)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecBoolean::builder("always")
                    .nick("Always")
                    .blurb("Mark every frame, not only those gngmemory judged changed (for tuning); asks gngmemory upstream for every frame's expected counts")
                    .default_value(DEFAULT_ALWAYS)
                    .mutable_playing()
                    .build(),
                glib::ParamSpecUInt::builder("persistence")
                    .nick("Persistence")
                    .blurb("A pixel counts only after this many consecutive changed frames")
                    .minimum(1)
                    .maximum(10_000)
                    .default_value(DEFAULT_PERSISTENCE)
                    .mutable_playing()
                    .build(),
            ]
        });
        PROPERTIES.as_ref()
    }

    fn set_property(&self, _id: usize, value: &glib::Value, pspec: &glib::ParamSpec) {
        let mut s = self.settings.lock().unwrap();
        match pspec.name() {
            "ratio-threshold" => s.ratio_threshold = value.get().expect("type checked upstream"),
            "min-area" => s.min_area = value.get().expect("type checked upstream"),
            "mode" => s.mode = value.get().expect("type checked upstream"),
            "method" => s.method = value.get().expect("type checked upstream"),
            "color" => s.color = value.get().expect("type checked upstream"),
            "alpha" => s.alpha = value.get().expect("type checked upstream"),
            "draw-boxes" => s.draw_boxes = value.get().expect("type checked upstream"),
            "always" => {
                let always = value.get().expect("type checked upstream");
                if always != s.always {
                    s.always = always;
                    drop(s);
                    self.ask_expected_counts(always);
                    gst::info!(CAT, imp = self, "Set always to {always}");
                    return;
                }
            }
            "persistence" => s.persistence = value.get().expect("type checked upstream"),
            _ => unimplemented!(),
        }
        gst::info!(CAT, imp = self, "Set {} to {:?}", pspec.name(), value);
    }

    fn property(&self, _id: usize, pspec: &glib::ParamSpec) -> glib::Value {
        let s = self.settings.lock().unwrap();
        match pspec.name() {
            "ratio-threshold" => s.ratio_threshold.to_value(),
            "min-area" => s.min_area.to_value(),
            "mode" => s.mode.to_value(),
            "method" => s.method.to_value(),
            "color" => s.color.to_value(),
            "alpha" => s.alpha.to_value(),
            "draw-boxes" => s.draw_boxes.to_value(),
            "always" => s.always.to_value(),
            "persistence" => s.persistence.to_value(),
            _ => unimplemented!(),
        }
    }
}

impl ChangeOverlay {
    /// Asks gngmemory upstream for the expected counts of every frame (`always`), or of the
    /// changed ones only; before negotiation the caps ask again.
    fn ask_expected_counts(&self, always: bool) {
        let _ = self
            .obj()
            .sink_pad()
            .push_event(crate::meta::expected_counts_event(always));
    }
}

impl GstObjectImpl for ChangeOverlay {}

impl ElementImpl for ChangeOverlay {
    fn metadata() -> Option<&'static gst::subclass::ElementMetadata> {
        static ELEMENT_METADATA: LazyLock<gst::subclass::ElementMetadata> = LazyLock::new(|| {
            gst::subclass::ElementMetadata::new(
                "Change overlay",
                "Filter/Effect/Video",
                "Back-projects the histogram deviation gngmemory found onto the pixels: paints \
                 the changed regions and reports them as region-of-interest metas and messages",
                "gst-plugin-novelty developers",
            )
        });
        Some(&*ELEMENT_METADATA)
    }

    fn pad_templates() -> &'static [gst::PadTemplate] {
        crate::pads::video_templates()
    }
}

impl BaseTransformImpl for ChangeOverlay {
    const MODE: gst_base::subclass::BaseTransformMode =
        gst_base::subclass::BaseTransformMode::AlwaysInPlace;
    const PASSTHROUGH_ON_SAME_CAPS: bool = false;
    const TRANSFORM_IP_ON_PASSTHROUGH: bool = false;

    fn stop(&self) -> Result<(), gst::ErrorMessage> {
        *self.state.lock().unwrap() = None;
        self.keep_unpainted.store(false, Ordering::Relaxed);
        Ok(())
    }

    fn src_event(&self, event: gst::Event) -> bool {
        // Asked by changeevents, for its snapshots; passed on for a changeoverlay upstream.
        if crate::meta::is_keep_unpainted_event(&event)
            && !self.keep_unpainted.swap(true, Ordering::Relaxed)
        {
            gst::debug!(
                CAT,
                imp = self,
                "Keeping what is painted over, for snapshots"
            );
        }
        self.parent_src_event(event)
    }

    // The buffer itself is needed (to add ROI metas), so this replaces VideoFilter's
    // frame-mapping transform_ip; frames are mapped writable only when something is painted.
    fn transform_ip(&self, buf: &mut gst::BufferRef) -> Result<gst::FlowSuccess, gst::FlowError> {
        let settings = *self.settings.lock().unwrap();
        let mut guard = self.state.lock().unwrap();
        let state = guard.as_mut().ok_or(gst::FlowError::NotNegotiated)?;
        let Some((score, histogram)) = self.metas_to_paint(buf, state, &settings) else {
            return Ok(gst::FlowSuccess::Ok);
        };
        // A zoomed frame is back-projected over the pixels of the grid's cells it shows, as a
        // grid of its own; one that shows none passes untouched.
        let view = GridView::at_zoom(&histogram.params, histogram.zoom);
        state.window = if view.is_whole(&histogram.params) {
            None
        } else if view.cells() == 0 {
            return Ok(gst::FlowSuccess::Ok);
        } else {
            let (w, h) = (state.info.width() as usize, state.info.height() as usize);
            Some(Window::of(&histogram.params, &view, histogram.zoom, w, h))
        };
        let (slot, params) = match &state.window {
            None => (&mut state.projector, histogram.params),
            Some(window) => (&mut state.zoomed_projector, window.params),
        };
        let projector = match slot {
            Some(p) if *p.params() == params => p,
            slot => slot.insert(BackProjector::new(params).map_err(|e| {
                gst::element_imp_error!(self, gst::StreamError::Format, ("Bad histogram: {}", e));
                gst::FlowError::Error
            })?),
        };
        projector.set_gain(histogram.gain);
        projector.set_balance(histogram.balance);
        self.flag_bins(state, &score, &histogram, &settings);
        if let Some(window) = &state.window {
            window.keep_cells(&mut state.excess, histogram.params.bins_per_strip());
        }
        let changes = self.find_changes(buf, state, &settings)?;
        let unpainted =
            if settings.mode != ChangeOverlayMode::Overlay || !changes.regions.is_empty() {
                self.paint_changes(buf, state, &settings, &changes)?
            } else {
                None
            };
        let frame = (state.info.width(), state.info.height(), state.info.format());
        drop(guard);
        if let Some(unpainted) = unpainted {
            self.add_unpainted(buf, frame, unpainted);
        }

        for reg in &changes.regions {
            gst_video::VideoRegionOfInterestMeta::add(
                buf,
                ROI_TYPE,
                (reg.x, reg.y, reg.width, reg.height),
            );
        }
        if !changes.regions.is_empty() {
            self.post_regions(buf, &changes.regions);
        }
        gst::log!(CAT, imp = self, "{} regions", changes.regions.len());
        Ok(gst::FlowSuccess::Ok)
    }
}

impl ChangeOverlay {
    /// The frame's score and histogram when something is to be painted on it; `None` (the
    /// frame passing untouched) for an unchanged frame unless `always`, and, said once, for a
    /// frame without a usable score or a histogram that matches it.
    fn metas_to_paint(
        &self,
        buf: &gst::BufferRef,
        state: &mut State,
        settings: &Settings,
    ) -> Option<(ScoreMeta, HistogramMeta)> {
        let unchanged = |state: &mut State| {
            for p in [&mut state.projector, &mut state.zoomed_projector]
                .into_iter()
                .flatten()
            {
                p.reset_runs();
            }
            None
        };
        // An unchanged frame is left as it is: its score is not read further than that.
        if !settings.always && ScoreMeta::read_changed(buf) == Ok(Some(false)) {
            return unchanged(state);
        }
        let score = match ScoreMeta::read(buf) {
            Ok(Some(s)) => s,
            other => {
                if !state.warned_no_score {
                    gst::warning!(
                        CAT,
                        imp = self,
                        "No usable score meta ({other:?}): frames pass untouched; put \
                         gngmemory (mode detect, adapt or calibrate) upstream"
                    );
                    state.warned_no_score = true;
                }
                return None;
            }
        };
        // Also a frame scored before gngmemory took the ask for every frame's counts.
        if !score.changed && (!settings.always || score.expected.is_empty()) {
            return unchanged(state);
        }
        match HistogramMeta::read(buf) {
            Ok(Some(h)) if h.counts.len() == score.expected.len() => Some((score, h)),
            other => {
                if !state.warned_no_histogram {
                    gst::warning!(
                        CAT,
                        imp = self,
                        "No histogram meta matching the score ({:?}): frames pass untouched",
                        other.map(|h| h.map(|h| h.params))
                    );
                    state.warned_no_histogram = true;
                }
                None
            }
        }
    }

    /// The bins in excess over what the memory expected, in `state.excess`: none in the
    /// cells no unit near the frame saw, and of a frame judged changed by strips, only those
    /// of the strips over the threshold.
    fn flag_bins(
        &self,
        state: &mut State,
        score: &ScoreMeta,
        histogram: &HistogramMeta,
        settings: &Settings,
    ) {
        let per_cell = histogram.params.bins_per_strip();
        bin_excess(&histogram.counts, &score.expected, &mut state.excess);
        if !score.coverage.is_empty() {
            clear_strips(
                &mut state.excess,
                (0..score.coverage.len()).map(|k| !score.is_explored(k)),
                per_cell,
            );
        }
        // Each strip is back-projected against its own best match, which `expected` holds.
        if score.changed
            && !settings.always
            && !score.strips.is_empty()
            && !keep_changed_strips(
                &mut state.excess,
                score.strips.iter().map(|m| m.score),
                score.threshold,
                per_cell,
            )
            && !state.warned_strips
        {
            gst::warning!(
                CAT,
                imp = self,
                "The score meta has {} strip scores for a histogram of {} cells: every strip \
                 is back-projected",
                score.strips.len(),
                histogram.params.cells()
            );
            state.warned_strips = true;
        }
    }

    /// The changed pixels and their regions, by back-projecting the flagged bins onto the
    /// frame (and, for the heat map, every pixel's bin).
    fn find_changes(
        &self,
        buf: &gst::BufferRef,
        state: &mut State,
        settings: &Settings,
    ) -> Result<Changes, gst::FlowError> {
        let frame =
            gst_video::VideoFrameRef::from_buffer_ref_readable(buf, &state.info).map_err(|_| {
                gst::element_imp_error!(
                    self,
                    gst::StreamError::Failed,
                    ("Failed to map the buffer")
                );
                gst::FlowError::Error
            })?;
        let core = core_frame(&frame, state.format, state.yuv).map_err(|e| {
            gst::element_imp_error!(self, gst::StreamError::Format, ("Bad frame: {}", e));
            gst::FlowError::Error
        })?;
        let (core, projector) = match &mut state.window {
            None => (core, state.projector.as_mut()),
            Some(window) => (window.crop(&core), state.zoomed_projector.as_mut()),
        };
        let projector = projector.expect("made for this frame");
        projector.set_method(settings.method.into());
        let (tau, min_area, persistence) = (
            settings.ratio_threshold as f32,
            settings.min_area,
            settings.persistence,
        );
        // `find` bins only the strips with flagged bins; the heat map greys every pixel, and
        // its mask reads the same map rather than binning those strips again.
        let mut changes = if settings.mode == ChangeOverlayMode::Heatmap {
            projector.find_and_map(&core, &state.excess, tau, min_area, persistence)
        } else {
            projector.find(&core, &state.excess, tau, min_area, persistence)
        };
        // The regions of a zoomed frame's window, in the frame.
        if let Some(window) = &state.window {
            for r in &mut changes.regions {
                r.x += window.x0 as u32;
                r.y += window.y0 as u32;
            }
        }
        Ok(changes)
    }

    /// Paints `changes` on the frame as `settings.mode` says, and their boxes if asked; the
    /// bytes painted over, as they were, when a snapshot downstream asked for them.
    fn paint_changes(
        &self,
        buf: &mut gst::BufferRef,
        state: &mut State,
        settings: &Settings,
        changes: &Changes,
    ) -> Result<Option<Unpainted>, gst::FlowError> {
        let (w, h) = (state.info.width() as usize, state.info.height() as usize);
        let mut frame = gst_video::VideoFrameRef::from_buffer_ref_writable(buf, &state.info)
            .map_err(|_| {
                gst::element_imp_error!(
                    self,
                    gst::StreamError::Failed,
                    ("Failed to map the buffer for writing")
                );
                gst::FlowError::Error
            })?;
        let mut target = core_frame_mut(&mut frame, state.format);
        // What is painted: the regions' boxes (their outlines within them), or every pixel.
        let unpainted = if self.keep_unpainted.load(Ordering::Relaxed) {
            let whole = [Area {
                x0: 0,
                y0: 0,
                x1: w,
                y1: h,
            }];
            let boxes: Vec<Area>;
            let areas = if settings.mode == ChangeOverlayMode::Overlay {
                boxes = changes.regions.iter().map(|r| r.bounds()).collect();
                &boxes[..]
            } else {
                &whole[..]
            };
            let mut kept = Unpainted::default();
            kept.save(&target, areas).map_err(|e| {
                gst::element_imp_error!(self, gst::StreamError::Format, ("Cannot paint: {}", e));
                gst::FlowError::Error
            })?;
            Some(kept)
        } else {
            None
        };
        let c = settings.color;
        let rgb = [(c >> 16) as u8, (c >> 8) as u8, c as u8];
        let alpha = settings.alpha * f64::from(c >> 24) / 255.0;
        let (m, r) = (state.matrix, state.range);
        let (projector, window) = match &state.window {
            None => (state.projector.as_ref(), None),
            Some(window) => (state.zoomed_projector.as_ref(), Some(window)),
        };
        let projector = projector.expect("made for this frame");
        // Pixel i of the frame as a pixel of what was back-projected: itself, or for a zoomed
        // frame its place in the window (`None` outside it).
        let at = |i: usize| match window {
            None => Some(i),
            Some(window) => window.inside(i, w),
        };
        let changed = |i: usize| at(i).is_some_and(|j| projector.is_changed(j));
        let result = match settings.mode {
            // Only the regions' boxes can hold kept pixels.
            ChangeOverlayMode::Overlay => changes.regions.iter().try_for_each(|reg| {
                paint_area(&mut target, reg.bounds(), &[rgb], alpha, m, r, |i| {
                    changed(i).then_some(0)
                })
            }),
            ChangeOverlayMode::Mask => {
                paint(&mut target, &[[0, 0, 0], [255, 255, 255]], 1.0, m, r, |i| {
                    Some(usize::from(changed(i)))
                })
            }
            ChangeOverlayMode::Heatmap => {
                state
                    .heat_map
                    .paint(&mut target, projector, &state.excess, window, (m, r))
            }
        };
        let result = result.and_then(|_| {
            if !settings.draw_boxes || changes.regions.is_empty() {
                return Ok(());
            }
            changes
                .regions
                .iter()
                .try_for_each(|reg| paint_box(&mut target, reg.bounds(), rgb, m, r))
        });
        result.map_err(|e| {
            gst::element_imp_error!(self, gst::StreamError::Format, ("Cannot paint: {}", e));
            gst::FlowError::Error
        })?;
        Ok(unpainted)
    }

    /// Puts `new` on `buf` (of `frame`: width, height, format), after what a changeoverlay
    /// upstream kept of the same frame (undone last).
    fn add_unpainted(
        &self,
        buf: &mut gst::BufferRef,
        (width, height, format): (u32, u32, gst_video::VideoFormat),
        new: Unpainted,
    ) {
        let format = format.to_str();
        let unpainted = match UnpaintedMeta::read(buf) {
            Ok(None) => new,
            Ok(Some(mut before))
                if (before.width, before.height, before.format.as_str())
                    == (width, height, format.as_str()) =>
            {
                before.unpainted.areas.extend(new.areas);
                before.unpainted.bytes.extend(new.bytes);
                before.unpainted
            }
            Ok(Some(before)) => {
                gst::warning!(
                    CAT,
                    imp = self,
                    "Replacing the unpainted pixels of a {}×{} {} frame on a {width}×{height} \
                     {format} one",
                    before.width,
                    before.height,
                    before.format
                );
                new
            }
            Err(e) => {
                gst::warning!(CAT, imp = self, "Replacing a malformed meta: {e}");
                new
            }
        };
        let meta = UnpaintedMeta {
            width,
            height,
            format: format.to_string(),
            unpainted,
        };
        if let Err(e) = meta.attach(buf) {
            gst::warning!(CAT, imp = self, "Cannot keep what was painted over: {e}");
        }
    }

    fn post_regions(&self, buf: &gst::BufferRef, regions: &[Region]) {
        let pts = buf.pts();
        let segment = self.obj().segment();
        let running = segment
            .downcast_ref::<gst::ClockTime>()
            .and_then(|s| s.to_running_time(pts?));
        let list = gst::List::new(regions.iter().map(|r| {
            gst::Structure::builder("region")
                .field("x", r.x)
                .field("y", r.y)
                .field("width", r.width)
                .field("height", r.height)
                .field("area", r.area)
                .build()
        }));
        let s = gst::Structure::builder("novelty-regions")
            .field("timestamp", pts.map_or(u64::MAX, |t| t.nseconds()))
            .field("running-time", running.map_or(u64::MAX, |t| t.nseconds()))
            .field("regions", list)
            .build();
        let _ = self
            .obj()
            .post_message(gst::message::Element::builder(s).src(&*self.obj()).build());
    }
}

impl VideoFilterImpl for ChangeOverlay {
    fn set_info(
        &self,
        incaps: &gst::Caps,
        in_info: &gst_video::VideoInfo,
        _outcaps: &gst::Caps,
        _out_info: &gst_video::VideoInfo,
    ) -> Result<(), gst::LoggableError> {
        let format = pixel_format(in_info.format())
            .ok_or_else(|| gst::loggable_error!(CAT, "Unsupported caps {incaps}"))?;
        let (matrix, range) = colorimetry(in_info);
        let mut guard = self.state.lock().unwrap();
        // Keep the temporal filter across a caps event that does not change the size.
        let projector = guard.take().and_then(|s| s.projector);
        *guard = Some(State {
            info: in_info.clone(),
            format,
            yuv: YuvToRgb::new(matrix, range),
            matrix,
            range,
            projector,
            zoomed_projector: None,
            window: None,
            excess: Vec::new(),
            heat_map: HeatMap::default(),
            warned_no_score: false,
            warned_no_histogram: false,
            warned_strips: false,
        });
        drop(guard);
        // gngmemory makes the expected counts of changed frames only, unless asked.
        if self.settings.lock().unwrap().always {
            self.ask_expected_counts(true);
        }
        Ok(())
    }
}
