// SPDX-License-Identifier: MPL-2.0
// The metas our elements exchange: GStreamer custom metas (a GstStructure on the buffer), so
// that C, Python and Rust applications read and write them alike. Each has a typed Rust API
// here, used by the elements, the tests and the examples.
//
// Large arrays travel as one little-endian GBytes field, never as a GValue per bin.

use std::fmt;
use std::sync::Once;

use gst::meta::CustomMeta;

use crate::core::detector::{Judgement, ThresholdSource};
use crate::core::histogram::{self, Gain, HistogramParams, Normalize};
use crate::core::memory::strips::worst_strip;
use crate::core::memory::thumbnails::is_thumbnail_jpeg;
use crate::core::pose::Pose;

pub const POSE_META_NAME: &str = "GstNoveltyPoseMeta";
pub const HISTOGRAM_META_NAME: &str = "GstNoveltyHistogramMeta";
pub const SCORE_META_NAME: &str = "GstNoveltyScoreMeta";
pub const REFERENCE_META_NAME: &str = "GstNoveltyReferenceMeta";
/// The custom upstream event gngmemory sends to `colorhist normalize=memory`, with `gain`
/// (double): the gain that brings the frames back to the light of the memory.
pub const LIGHT_EVENT_NAME: &str = "novelty-light";

/// The `novelty-light` event asking colorhist to bin the next frames with `gain`.
pub fn light_event(gain: Gain) -> gst::Event {
    gst::event::CustomUpstream::new(
        gst::Structure::builder(LIGHT_EVENT_NAME)
            .field("gain", gain.to_f64())
            .build(),
    )
}

/// The gain a `novelty-light` event asks for, held within the gain's limits; `None` for any
/// other event, an error naming the field for a malformed one.
pub fn light_event_gain(event: &gst::Event) -> Option<Result<Gain, String>> {
    let gst::EventView::CustomUpstream(e) = event.view() else {
        return None;
    };
    let s = e.structure().filter(|s| s.name() == LIGHT_EVENT_NAME)?;
    Some(match s.get::<f64>("gain") {
        Ok(g) if g.is_finite() && g > 0.0 => Ok(Gain::nearest(g)),
        Ok(g) => Err(format!("`gain` is {g}, expected a positive number")),
        Err(e) => Err(format!("`gain`: {e}")),
    })
}

/// Registers the custom metas; safe to call any number of times.
///
/// The pose meta has no tags, so converters and scalers keep it. The histogram and score metas
/// describe the pixels' colours, so they are tagged `video`, `colorspace` and `size`, and a
/// converter or scaler drops them.
pub fn register() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let pixel_tags = ["video", "colorspace", "size"];
        CustomMeta::register(POSE_META_NAME, &[]);
        CustomMeta::register(HISTOGRAM_META_NAME, &pixel_tags);
        CustomMeta::register(SCORE_META_NAME, &pixel_tags);
        CustomMeta::register(REFERENCE_META_NAME, &pixel_tags);
    });
}

/// Why a meta on a buffer could not be read.
#[derive(Clone, Debug, PartialEq)]
pub struct MetaError {
    pub meta: &'static str,
    pub reason: String,
}

impl fmt::Display for MetaError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "malformed {}: {}", self.meta, self.reason)
    }
}

impl std::error::Error for MetaError {}

fn meta_error(meta: &'static str, reason: impl Into<String>) -> MetaError {
    MetaError {
        meta,
        reason: reason.into(),
    }
}

/// Removes every custom meta called `name` from `buffer`.
fn remove_all(buffer: &mut gst::BufferRef, name: &str) {
    while let Ok(meta) = CustomMeta::from_mut_buffer(buffer, name) {
        if meta.remove().is_err() {
            break;
        }
    }
}

fn add_structure(
    buffer: &mut gst::BufferRef,
    name: &str,
    fill: impl FnOnce(&mut gst::StructureRef),
) -> Result<(), glib::BoolError> {
    register();
    remove_all(buffer, name);
    let mut meta = CustomMeta::add(buffer, name)?;
    fill(meta.mut_structure());
    Ok(())
}

// Readers accept what C and Python applications naturally write: a uint or a non-negative int,
// a double or an int where a double is expected.
fn get_u64(meta: &'static str, s: &gst::StructureRef, field: &str) -> Result<u64, MetaError> {
    if let Ok(v) = s.get::<u64>(field) {
        return Ok(v);
    }
    if let Ok(v) = s.get::<u32>(field) {
        return Ok(v.into());
    }
    if let Ok(v) = s.get::<i64>(field) {
        return u64::try_from(v).map_err(|_| meta_error(meta, format!("`{field}` is negative")));
    }
    if let Ok(v) = s.get::<i32>(field) {
        return u64::try_from(v).map_err(|_| meta_error(meta, format!("`{field}` is negative")));
    }
    Err(meta_error(
        meta,
        format!("field `{field}` is missing or not an unsigned integer"),
    ))
}

fn get_u32(meta: &'static str, s: &gst::StructureRef, field: &str) -> Result<u32, MetaError> {
    let v = get_u64(meta, s, field)?;
    u32::try_from(v).map_err(|_| meta_error(meta, format!("`{field}` = {v} is too large")))
}

fn get_f64(meta: &'static str, s: &gst::StructureRef, field: &str) -> Result<f64, MetaError> {
    if let Ok(v) = s.get::<f64>(field) {
        return Ok(v);
    }
    if let Ok(v) = s.get::<i32>(field) {
        return Ok(v.into());
    }
    Err(meta_error(
        meta,
        format!("field `{field}` is missing or not a double"),
    ))
}

fn get_bool(meta: &'static str, s: &gst::StructureRef, field: &str) -> Result<bool, MetaError> {
    s.get::<bool>(field)
        .map_err(|_| meta_error(meta, format!("field `{field}` is missing or not a boolean")))
}

fn get_str(meta: &'static str, s: &gst::StructureRef, field: &str) -> Result<String, MetaError> {
    s.get::<&str>(field)
        .map(String::from)
        .map_err(|_| meta_error(meta, format!("field `{field}` is missing or not a string")))
}

fn get_bytes(
    meta: &'static str,
    s: &gst::StructureRef,
    field: &str,
) -> Result<glib::Bytes, MetaError> {
    s.get::<glib::Bytes>(field)
        .map_err(|_| meta_error(meta, format!("field `{field}` is missing or not a GBytes")))
}

/// A GBytes field of little-endian 4-byte values (u32 or f32), refusing a length that is not a
/// whole number of them; `words` reads them in place.
fn get_words(
    meta: &'static str,
    s: &gst::StructureRef,
    field: &str,
) -> Result<glib::Bytes, MetaError> {
    let b = get_bytes(meta, s, field)?;
    if b.len() % 4 != 0 {
        return Err(meta_error(
            meta,
            format!("`{field}` holds {} bytes, not whole 4-byte values", b.len()),
        ));
    }
    Ok(b)
}

/// The 4-byte values of a field that `get_words` checked.
fn words(bytes: &[u8]) -> &[[u8; 4]] {
    bytes.as_chunks::<4>().0
}

/// Values held by a `glib::Bytes` as their little-endian bytes, without a copy: a histogram is
/// 60,000 values a frame, and converting them one by one into a new buffer cost more than any
/// of gngmemory's sums over them.
struct LeBytes<T>(Vec<T>);

/// `values` (of four bytes each) as a `glib::Bytes` of their little-endian bytes, which holds
/// them.
fn le_bytes<T: bytemuck::Pod + Send>(mut values: Vec<T>) -> glib::Bytes {
    // The metas' fields are words of four bytes; another size would be a wrong field on a
    // little-endian machine, not an error.
    const { assert!(std::mem::size_of::<T>() == 4) };
    if cfg!(target_endian = "big") {
        for word in bytemuck::cast_slice_mut::<T, [u8; 4]>(&mut values) {
            word.reverse();
        }
    }
    glib::Bytes::from_owned(LeBytes(values))
}

impl<T: bytemuck::Pod> AsRef<[u8]> for LeBytes<T> {
    fn as_ref(&self) -> &[u8] {
        bytemuck::cast_slice(&self.0)
    }
}

/// The camera's pose at a frame: position in metres and orientation as a unit quaternion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseMeta {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub qx: f64,
    pub qy: f64,
    pub qz: f64,
    pub qw: f64,
    /// True when the pose was interpolated between two samples rather than read as is.
    pub interpolated: bool,
}

impl PoseMeta {
    /// The meta of `pose`.
    pub fn from_pose(pose: &Pose, interpolated: bool) -> Self {
        let [x, y, z] = pose.position;
        let [qx, qy, qz, qw] = pose.orientation;
        PoseMeta {
            x,
            y,
            z,
            qx,
            qy,
            qz,
            qw,
            interpolated,
        }
    }

    /// The pose the meta holds.
    pub fn pose(&self) -> Pose {
        Pose {
            position: [self.x, self.y, self.z],
            orientation: [self.qx, self.qy, self.qz, self.qw],
        }
    }

    /// Attaches the pose to `buffer`, replacing any pose meta it had.
    pub fn add(&self, buffer: &mut gst::BufferRef) -> Result<(), glib::BoolError> {
        add_structure(buffer, POSE_META_NAME, |s| {
            s.set("x", self.x);
            s.set("y", self.y);
            s.set("z", self.z);
            s.set("qx", self.qx);
            s.set("qy", self.qy);
            s.set("qz", self.qz);
            s.set("qw", self.qw);
            s.set("interpolated", self.interpolated);
        })
    }

    /// The pose on `buffer`: `Ok(None)` when it has none.
    pub fn read(buffer: &gst::BufferRef) -> Result<Option<PoseMeta>, MetaError> {
        let Ok(meta) = CustomMeta::from_buffer(buffer, POSE_META_NAME) else {
            return Ok(None);
        };
        let s = meta.structure();
        let m = POSE_META_NAME;
        let pose = PoseMeta {
            x: get_f64(m, s, "x")?,
            y: get_f64(m, s, "y")?,
            z: get_f64(m, s, "z")?,
            qx: get_f64(m, s, "qx")?,
            qy: get_f64(m, s, "qy")?,
            qz: get_f64(m, s, "qz")?,
            qw: get_f64(m, s, "qw")?,
            interpolated: s.get::<bool>("interpolated").unwrap_or(false),
        };
        let values = [pose.x, pose.y, pose.z, pose.qx, pose.qy, pose.qz, pose.qw];
        if values.iter().any(|v| !v.is_finite()) {
            return Err(meta_error(m, "a field is NaN or infinite"));
        }
        pose.pose().check().map_err(|e| meta_error(m, e))?;
        Ok(Some(pose))
    }
}

/// A histogram's counts: those a meta holds are borrowed from its bytes where they already
/// are the machine's `u32`s (little-endian and aligned: always, for what colorhist wrote), as
/// gngmemory and changeoverlay read 60,000 of them a frame; copied otherwise.
#[derive(Clone)]
pub struct Counts(CountsInner);

#[derive(Clone)]
enum CountsInner {
    Shared(glib::Bytes),
    Owned(Vec<u32>),
}

impl Counts {
    /// The counts of a field's bytes, which `get_words` checked.
    fn from_words(bytes: glib::Bytes) -> Counts {
        if cfg!(target_endian = "little") && bytemuck::try_cast_slice::<u8, u32>(&bytes).is_ok() {
            Counts(CountsInner::Shared(bytes))
        } else {
            Counts(CountsInner::Owned(
                words(&bytes)
                    .iter()
                    .map(|&w| u32::from_le_bytes(w))
                    .collect(),
            ))
        }
    }

    /// The bytes of a meta's field: shared ones as they are, owned ones without a copy.
    fn into_bytes(self) -> glib::Bytes {
        match self.0 {
            CountsInner::Shared(bytes) => bytes,
            CountsInner::Owned(values) => le_bytes(values),
        }
    }
}

impl std::ops::Deref for Counts {
    type Target = [u32];

    fn deref(&self) -> &[u32] {
        match &self.0 {
            // Checked when made.
            CountsInner::Shared(bytes) => bytemuck::cast_slice(bytes),
            CountsInner::Owned(values) => values,
        }
    }
}

impl<'a> IntoIterator for &'a Counts {
    type Item = &'a u32;
    type IntoIter = std::slice::Iter<'a, u32>;

    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl From<Vec<u32>> for Counts {
    fn from(values: Vec<u32>) -> Counts {
        Counts(CountsInner::Owned(values))
    }
}

impl From<Counts> for Vec<u32> {
    fn from(counts: Counts) -> Vec<u32> {
        match counts.0 {
            CountsInner::Owned(values) => values,
            CountsInner::Shared(_) => counts.to_vec(),
        }
    }
}

impl PartialEq for Counts {
    fn eq(&self, other: &Counts) -> bool {
        **self == **other
    }
}

impl Eq for Counts {}

impl PartialEq<Vec<u32>> for Counts {
    fn eq(&self, other: &Vec<u32>) -> bool {
        **self == **other
    }
}

impl fmt::Debug for Counts {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        (**self).fmt(f)
    }
}

/// Σ `values` in u64, in eight lanes, which the compiler keeps in vectors (a single running
/// sum was a widening add at a time); with AVX2's wider vectors when the CPU has them.
fn sum_u32(values: &[u32]) -> u64 {
    #[cfg(target_arch = "x86_64")]
    if crate::core::simd::has_avx2() {
        // SAFETY: `has_avx2` is true only when the CPU has AVX2.
        return unsafe { sum_u32_avx2(values) };
    }
    sum_u32_generic(values)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sum_u32_avx2(values: &[u32]) -> u64 {
    sum_u32_generic(values)
}

#[inline(always)]
fn sum_u32_generic(values: &[u32]) -> u64 {
    const LANES: usize = 8;
    let mut lanes = [0u64; LANES];
    let mut groups = values.chunks_exact(LANES);
    for g in &mut groups {
        for (l, &v) in lanes.iter_mut().zip(g) {
            *l += u64::from(v);
        }
    }
    let tail: u64 = groups.remainder().iter().map(|&v| u64::from(v)).sum();
    lanes.iter().sum::<u64>() + tail
}

/// The colour histogram of a frame, as `colorhist` measured it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct HistogramMeta {
    pub params: HistogramParams,
    /// Pixels counted, over all strips.
    pub pixels: u64,
    /// `columns` · `rows` cells of bins³ counts, row after row of strips, bin
    /// `(r·bins + g)·bins + b` within a cell.
    pub counts: Counts,
    /// The gain the values were scaled by before binning (1 without normalisation); in the
    /// structure, `gain` as a double.
    pub gain: Gain,
}

impl From<histogram::Histogram> for HistogramMeta {
    fn from(h: histogram::Histogram) -> Self {
        HistogramMeta {
            params: h.params,
            pixels: h.pixels,
            counts: h.counts.into(),
            gain: h.gain,
        }
    }
}

impl HistogramMeta {
    /// Attaches the histogram to `buffer`, replacing any histogram meta it had. Taken by value:
    /// the meta then holds the counts without a copy.
    #[allow(
        clippy::should_implement_trait,
        reason = "named as the other metas' `add`"
    )]
    pub fn add(self, buffer: &mut gst::BufferRef) -> Result<(), glib::BoolError> {
        add_structure(buffer, HISTOGRAM_META_NAME, |s| {
            s.set("bins", self.params.bins);
            s.set("blur", self.params.blur);
            s.set("subsample", self.params.subsample);
            s.set("columns", self.params.columns);
            s.set("rows", self.params.rows);
            s.set("normalize", self.params.normalize.nick());
            s.set("gain", self.gain.to_f64());
            s.set("pixels", self.pixels);
            s.set("counts", self.counts.into_bytes());
        })
    }

    /// The histogram on `buffer`: `Ok(None)` when it has none, an error when the meta is there
    /// but inconsistent (so that a bad meta from another application never panics us).
    pub fn read(buffer: &gst::BufferRef) -> Result<Option<HistogramMeta>, MetaError> {
        let Ok(meta) = CustomMeta::from_buffer(buffer, HISTOGRAM_META_NAME) else {
            return Ok(None);
        };
        let s = meta.structure();
        let m = HISTOGRAM_META_NAME;
        let params = HistogramParams {
            bins: get_u32(m, s, "bins")?,
            blur: get_u32(m, s, "blur")?,
            subsample: get_u32(m, s, "subsample")?,
            // Written by every version of colorhist; absent means the paper's one histogram.
            columns: if s.has_field("columns") {
                get_u32(m, s, "columns")?
            } else {
                1
            },
            // Absent (before cells) means whole strips.
            rows: if s.has_field("rows") {
                get_u32(m, s, "rows")?
            } else {
                1
            },
            // Absent means the paper's values as they are.
            normalize: if s.has_field("normalize") {
                let nick = get_str(m, s, "normalize")?;
                Normalize::from_nick(&nick).ok_or_else(|| {
                    meta_error(
                        m,
                        format!(
                            "`normalize` is \"{nick}\", expected \"none\", \"gain\" or \"memory\""
                        ),
                    )
                })?
            } else {
                Normalize::None
            },
        };
        params
            .validate()
            .map_err(|e| meta_error(m, e.to_string()))?;
        let gain = if s.has_field("gain") {
            let g = get_f64(m, s, "gain")?;
            if !g.is_finite() {
                return Err(meta_error(m, format!("`gain` is {g}")));
            }
            Gain::from_f64(g).map_err(|e| meta_error(m, e.to_string()))?
        } else {
            Gain::ONE
        };
        if params.normalize == Normalize::None && gain != Gain::ONE {
            return Err(meta_error(m, "a gain other than 1 with `normalize` none"));
        }
        let pixels = get_u64(m, s, "pixels")?;
        let bytes = get_words(m, s, "counts")?;
        let words = words(&bytes);
        if words.len() != params.len() {
            return Err(meta_error(
                m,
                format!(
                    "`counts` holds {} bytes, {}×{} cells of {}³ u32 bins need {}",
                    words.len() * 4,
                    params.columns,
                    params.rows,
                    params.bins,
                    params.len() * 4
                ),
            ));
        }
        let counts = Counts::from_words(bytes);
        let total = sum_u32(&counts);
        if total != pixels {
            return Err(meta_error(
                m,
                format!("the counts add up to {total}, `pixels` says {pixels}"),
            ));
        }
        Ok(Some(HistogramMeta {
            params,
            pixels,
            counts,
            gain,
        }))
    }
}

/// How surprising a frame was for the memory, and what the memory expected.
#[derive(Clone, Debug, PartialEq)]
pub struct ScoreMeta {
    pub score: f64,
    pub threshold: f64,
    pub changed: bool,
    /// The best-matching unit of the memory.
    pub unit: u32,
    /// The expected counts, scaled to the frame's `pixels`, laid out as the histogram's.
    pub expected: Vec<f32>,
    /// The temporal rule's alarm: enough of the last frames were judged changed.
    pub alarm: bool,
    /// With `scoring=strips`: each strip's score and best match, in order.
    pub strips: Vec<StripScore>,
    /// The frame's light relative to the memory's, as `gngmemory light-tolerance` estimated
    /// it (1 when not estimated).
    pub light: f64,
    /// Which rule set `threshold`.
    pub threshold_rule: ThresholdSource,
    /// What the frame was judged: `changed` (as `changed`), `unchanged` or `unexplored`.
    pub state: Judgement,
    /// With strips and a pose: each cell's coverage, the share of it a unit near the frame saw
    /// within the match's reach, laid out as `strips`; empty when every cell is explored.
    pub coverage: Vec<f32>,
    /// The share of the frame's cells explored.
    pub explored: f64,
}

impl Default for ScoreMeta {
    /// An unchanged frame, fully explored, of score 0 against no threshold.
    fn default() -> Self {
        ScoreMeta {
            score: 0.0,
            threshold: 0.0,
            changed: false,
            unit: 0,
            expected: Vec::new(),
            alarm: false,
            strips: Vec::new(),
            light: 1.0,
            threshold_rule: ThresholdSource::None,
            state: Judgement::Unchanged,
            coverage: Vec::new(),
            explored: 1.0,
        }
    }
}

/// One strip's score and the strip of the memory it matched best.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StripScore {
    pub score: f32,
    /// The unit matched.
    pub unit: u32,
    /// Which of the unit's strips (the frame's strip plus the shift).
    pub strip: u32,
}

impl ScoreMeta {
    /// The explored strip (cell) that gave the frame's score, with strips.
    pub fn worst_strip(&self) -> Option<usize> {
        worst_strip(self.strips.iter().enumerate().map(|(k, m)| {
            if self.is_explored(k) {
                f64::from(m.score)
            } else {
                f64::NEG_INFINITY
            }
        }))
        .filter(|&k| self.is_explored(k))
    }

    /// Whether strip (cell) `k` is explored: every one is when the meta has no coverage.
    pub fn is_explored(&self, k: usize) -> bool {
        self.coverage
            .get(k)
            .is_none_or(|&c| crate::core::memory::coverage::explored(c))
    }
}

impl ScoreMeta {
    /// The score of a frame the memory assessed as `a` and the detector decided as `d`.
    pub fn of(a: crate::core::memory::Assessment, d: &crate::core::detector::Decision) -> Self {
        // Coverage is carried only where some cell is unexplored.
        let coverage = if a
            .coverage
            .iter()
            .all(|&c| crate::core::memory::coverage::explored(c))
        {
            Vec::new()
        } else {
            a.coverage
        };
        ScoreMeta {
            score: a.score,
            threshold: d.threshold.unwrap_or(0.0),
            changed: d.changed,
            unit: a.unit as u32,
            expected: a.expected,
            alarm: d.alarm,
            strips: a
                .strips
                .iter()
                .map(|m| StripScore {
                    score: m.score as f32,
                    unit: m.unit as u32,
                    strip: m.strip as u32,
                })
                .collect(),
            light: a.light,
            threshold_rule: d.source,
            state: d.state,
            coverage,
            explored: a.explored,
        }
    }

    /// Attaches the score to `buffer`, replacing any score meta it had. Taken by value: the
    /// meta then holds the expected counts without a copy.
    #[allow(
        clippy::should_implement_trait,
        reason = "named as the other metas' `add`"
    )]
    pub fn add(self, buffer: &mut gst::BufferRef) -> Result<(), glib::BoolError> {
        add_structure(buffer, SCORE_META_NAME, |s| {
            s.set("score", self.score);
            s.set("threshold", self.threshold);
            s.set("changed", self.changed);
            s.set("unit", self.unit);
            s.set("expected", le_bytes(self.expected));
            s.set("alarm", self.alarm);
            s.set("light", self.light);
            s.set("threshold-rule", self.threshold_rule.nick());
            // `changed` decides between changed and the rest; `state` tells unexplored apart.
            let state = match (self.changed, self.state) {
                (true, _) => Judgement::Changed,
                (false, Judgement::Unexplored) => Judgement::Unexplored,
                (false, _) => Judgement::Unchanged,
            };
            s.set("state", state.nick());
            s.set("explored", self.explored);
            if !self.coverage.is_empty() {
                s.set("coverage", le_bytes(self.coverage));
            }
            if !self.strips.is_empty() {
                let scores: Vec<f32> = self.strips.iter().map(|m| m.score).collect();
                let units: Vec<u32> = self.strips.iter().map(|m| m.unit).collect();
                let matches: Vec<u32> = self.strips.iter().map(|m| m.strip).collect();
                s.set("strip-scores", le_bytes(scores));
                s.set("strip-units", le_bytes(units));
                s.set("strip-matches", le_bytes(matches));
            }
        })
    }

    /// Whether the frame on `buffer` was judged changed, without reading the rest of its
    /// score (the expected histogram is most of it): `Ok(None)` when it has no score meta.
    pub fn read_changed(buffer: &gst::BufferRef) -> Result<Option<bool>, MetaError> {
        let Ok(meta) = CustomMeta::from_buffer(buffer, SCORE_META_NAME) else {
            return Ok(None);
        };
        get_bool(SCORE_META_NAME, meta.structure(), "changed").map(Some)
    }

    /// The score on `buffer`: `Ok(None)` when it has none.
    pub fn read(buffer: &gst::BufferRef) -> Result<Option<ScoreMeta>, MetaError> {
        let Ok(meta) = CustomMeta::from_buffer(buffer, SCORE_META_NAME) else {
            return Ok(None);
        };
        let s = meta.structure();
        let m = SCORE_META_NAME;
        let expected = get_words(m, s, "expected")?;
        // The strip fields are written with `scoring=strips` only.
        let strip_words = |field: &str| {
            if s.has_field(field) {
                get_words(m, s, field).map(|b| words(&b).to_vec())
            } else {
                Ok(Vec::new())
            }
        };
        let (scores, units, matches) = (
            strip_words("strip-scores")?,
            strip_words("strip-units")?,
            strip_words("strip-matches")?,
        );
        if units.len() != scores.len() || matches.len() != scores.len() {
            return Err(meta_error(
                m,
                format!(
                    "{} strip scores, {} strip units and {} strip matches: they go together",
                    scores.len(),
                    units.len(),
                    matches.len()
                ),
            ));
        }
        let strips = scores
            .iter()
            .zip(&units)
            .zip(&matches)
            .map(|((&sc, &u), &st)| StripScore {
                score: f32::from_le_bytes(sc),
                unit: u32::from_le_bytes(u),
                strip: u32::from_le_bytes(st),
            })
            .collect();
        let meta = ScoreMeta {
            score: get_f64(m, s, "score")?,
            threshold: get_f64(m, s, "threshold")?,
            changed: get_bool(m, s, "changed")?,
            unit: get_u32(m, s, "unit")?,
            expected: words(&expected)
                .iter()
                .map(|&w| f32::from_le_bytes(w))
                .collect(),
            alarm: if s.has_field("alarm") {
                get_bool(m, s, "alarm")?
            } else {
                false
            },
            strips,
            light: if s.has_field("light") {
                get_f64(m, s, "light")?
            } else {
                1.0
            },
            threshold_rule: match s.get::<&str>("threshold-rule") {
                Ok(nick) => ThresholdSource::from_nick(nick).ok_or_else(|| {
                    meta_error(m, format!("threshold-rule \"{nick}\" is none of fixed, false-alarm-rate, sigma, none"))
                })?,
                Err(_) if !s.has_field("threshold-rule") => ThresholdSource::None,
                Err(e) => return Err(meta_error(m, format!("threshold-rule: {e}"))),
            },
            state: Judgement::Unchanged,
            coverage: if s.has_field("coverage") {
                words(&get_words(m, s, "coverage")?)
                    .iter()
                    .map(|&w| f32::from_le_bytes(w))
                    .collect()
            } else {
                Vec::new()
            },
            explored: if s.has_field("explored") {
                get_f64(m, s, "explored")?
            } else {
                1.0
            },
        };
        // A meta from before `state` is changed or unchanged, as `changed` says.
        let mut meta = meta;
        meta.state = match s.get::<&str>("state") {
            Ok(nick) => Judgement::from_nick(nick).ok_or_else(|| {
                meta_error(
                    m,
                    format!("state \"{nick}\" is none of changed, unchanged, unexplored"),
                )
            })?,
            Err(_) if !s.has_field("state") => {
                if meta.changed {
                    Judgement::Changed
                } else {
                    Judgement::Unchanged
                }
            }
            Err(e) => return Err(meta_error(m, format!("state: {e}"))),
        };
        if (meta.state == Judgement::Changed) != meta.changed {
            return Err(meta_error(
                m,
                format!(
                    "`changed` is {} but `state` is {}: a frame is changed exactly when its \
                     state is",
                    meta.changed,
                    meta.state.nick()
                ),
            ));
        }
        if !meta.coverage.is_empty() && meta.coverage.len() != meta.strips.len() {
            return Err(meta_error(
                m,
                format!(
                    "{} cells' coverage for {} strip scores: they go together",
                    meta.coverage.len(),
                    meta.strips.len()
                ),
            ));
        }
        if !(0.0..=1.0).contains(&meta.explored)
            || meta.coverage.iter().any(|c| !(0.0..=1.0).contains(c))
        {
            return Err(meta_error(
                m,
                "`explored` and `coverage` are shares, within 0 and 1",
            ));
        }
        // What changeoverlay computes from these must stay finite.
        if !(meta.score.is_finite() && meta.threshold.is_finite() && meta.light.is_finite()) {
            return Err(meta_error(
                m,
                "`score`, `threshold` and `light` must be finite",
            ));
        }
        if meta.expected.iter().any(|e| !e.is_finite() || *e < 0.0) {
            return Err(meta_error(
                m,
                "`expected` holds a negative, NaN or infinite count",
            ));
        }
        if meta.strips.iter().any(|st| !st.score.is_finite()) {
            return Err(meta_error(
                m,
                "`strip-scores` holds a NaN or infinite score",
            ));
        }
        Ok(Some(meta))
    }
}

/// What the memory saw where the frame was taken: the thumbnail (JPEG) of the unit the frame
/// matched, put on frames judged changed by gngmemory when that unit has one; the "before" of
/// an event.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceMeta {
    pub unit: u32,
    pub jpeg: Vec<u8>,
}

impl ReferenceMeta {
    /// Attaches the reference to `buffer`, replacing any it had.
    pub fn add(&self, buffer: &mut gst::BufferRef) -> Result<(), glib::BoolError> {
        add_structure(buffer, REFERENCE_META_NAME, |s| {
            s.set("unit", self.unit);
            s.set("jpeg", glib::Bytes::from(&self.jpeg[..]));
        })
    }

    /// The reference on `buffer`: `Ok(None)` when it has none.
    pub fn read(buffer: &gst::BufferRef) -> Result<Option<ReferenceMeta>, MetaError> {
        let Ok(meta) = CustomMeta::from_buffer(buffer, REFERENCE_META_NAME) else {
            return Ok(None);
        };
        let s = meta.structure();
        let m = REFERENCE_META_NAME;
        let unit = get_u32(m, s, "unit")?;
        let jpeg = get_bytes(m, s, "jpeg")?;
        if !is_thumbnail_jpeg(&jpeg) {
            return Err(meta_error(
                m,
                format!("`jpeg` ({} bytes) is not a JPEG thumbnail", jpeg.len()),
            ));
        }
        Ok(Some(ReferenceMeta {
            unit,
            jpeg: jpeg.to_vec(),
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_counts_are_summed_whole_past_u32_and_in_any_length() {
        // Lengths about the lanes' eight, and counts whose sum overflows u32.
        for len in [0usize, 1, 7, 8, 9, 15, 16, 17, 1003] {
            let values: Vec<u32> = (0..len as u32)
                .map(|i| u32::MAX - i.wrapping_mul(2_654_435_761))
                .collect();
            let want: u64 = values.iter().map(|&v| u64::from(v)).sum();
            assert_eq!(sum_u32(&values), want, "{len} counts");
            assert_eq!(
                sum_u32_generic(&values),
                want,
                "{len} counts, without vectors"
            );
        }
    }
}
