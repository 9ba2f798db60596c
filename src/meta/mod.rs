// SPDX-License-Identifier: MPL-2.0
// The metas our elements exchange: GStreamer custom metas (a GstStructure on the buffer), so
// that C, Python and Rust applications read and write them alike. Each has a typed Rust API
// here, used by the elements, the tests and the examples: one file a meta (`pose`, `histogram`,
// `score`, `reference`, `unpainted`); this one holds their names, registration, the `novelty-light` event
// and the field readers they share.
//
// Large arrays travel as one little-endian GBytes field, never as a GValue per bin.

use std::fmt;
use std::sync::Once;

use gst::meta::CustomMeta;

use crate::core::histogram::{Balance, Gain, MAX_BALANCE};

mod histogram;
mod pose;
mod reference;
mod score;
mod unpainted;

pub use histogram::{Counts, HistogramMeta};
pub use pose::PoseMeta;
pub use reference::ReferenceMeta;
pub use score::{ScoreMeta, StripScore};
pub use unpainted::UnpaintedMeta;

pub const POSE_META_NAME: &str = "GstNoveltyPoseMeta";
pub const HISTOGRAM_META_NAME: &str = "GstNoveltyHistogramMeta";
pub const SCORE_META_NAME: &str = "GstNoveltyScoreMeta";
pub const REFERENCE_META_NAME: &str = "GstNoveltyReferenceMeta";
pub const UNPAINTED_META_NAME: &str = "GstNoveltyUnpaintedMeta";
/// The custom upstream event `changeevents` sends when it takes snapshots, asking
/// `changeoverlay` to keep what it paints over (`GstNoveltyUnpaintedMeta`).
pub const KEEP_UNPAINTED_EVENT_NAME: &str = "novelty-keep-unpainted";

/// The `novelty-keep-unpainted` event.
pub fn keep_unpainted_event() -> gst::Event {
    gst::event::CustomUpstream::new(gst::Structure::new_empty(KEEP_UNPAINTED_EVENT_NAME))
}

/// `event` is a `novelty-keep-unpainted` event.
pub fn is_keep_unpainted_event(event: &gst::Event) -> bool {
    matches!(event.view(), gst::EventView::CustomUpstream(e)
        if e.structure().is_some_and(|s| s.name() == KEEP_UNPAINTED_EVENT_NAME))
}
/// The custom upstream event `changeoverlay` sends, with `always` (boolean), when its own
/// `always` is set or unset: gngmemory then makes the expected counts of every frame it scores,
/// not only of those judged changed.
pub const EXPECTED_COUNTS_EVENT_NAME: &str = "novelty-expected-counts";

/// The `novelty-expected-counts` event.
pub fn expected_counts_event(always: bool) -> gst::Event {
    gst::event::CustomUpstream::new(
        gst::Structure::builder(EXPECTED_COUNTS_EVENT_NAME)
            .field("always", always)
            .build(),
    )
}

/// What a `novelty-expected-counts` event asks (its `always`); `None` for another event.
pub fn expected_counts_asked(event: &gst::Event) -> Option<bool> {
    match event.view() {
        gst::EventView::CustomUpstream(e) => e
            .structure()
            .filter(|s| s.name() == EXPECTED_COUNTS_EVENT_NAME)
            .map(|s| s.get::<bool>("always").unwrap_or(false)),
        _ => None,
    }
}

/// The custom upstream event gngmemory sends to `colorhist normalize=memory`, with `gain`
/// (double): the gain that brings the frames back to the light of the memory, and optionally
/// `balance` (an array of three doubles, R, G, B, their product 1): a white balance on top of
/// it, each channel binned with gain · its factor. Without `balance` (as gngmemory sends it),
/// none.
pub const LIGHT_EVENT_NAME: &str = "novelty-light";

/// The `novelty-light` event asking colorhist to bin the next frames with `gain` and
/// `balance`.
pub fn light_event(gain: Gain, balance: Balance) -> gst::Event {
    let mut s = gst::Structure::builder(LIGHT_EVENT_NAME).field("gain", gain.to_f64());
    if balance != Balance::ONE {
        s = s.field("balance", balance_array(balance));
    }
    gst::event::CustomUpstream::new(s.build())
}

/// A balance as a structure's field holds it: an array of three doubles.
pub(crate) fn balance_array(balance: Balance) -> gst::Array {
    gst::Array::new(balance.to_f64())
}

/// The balance of a structure's `balance` field (`Balance::ONE` without one), or what is
/// wrong with it.
pub(crate) fn balance_field(s: &gst::StructureRef) -> Result<Balance, String> {
    if !s.has_field("balance") {
        return Ok(Balance::ONE);
    }
    let array = s
        .get::<gst::Array>("balance")
        .map_err(|e| format!("`balance`: {e}"))?;
    let factors: Vec<f64> = array
        .iter()
        .map(|v| v.get::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| "`balance` holds a value that is not a double".to_string())?;
    let wrong = || {
        format!(
            "`balance` is {factors:?}, expected three factors (R, G, B) from {:.4} to {:.4} \
             whose product is 1",
            1.0 / MAX_BALANCE,
            MAX_BALANCE
        )
    };
    let three: [f64; 3] = factors.as_slice().try_into().map_err(|_| wrong())?;
    Balance::from_f64(three).ok_or_else(wrong)
}

/// The gain and the balance a `novelty-light` event asks for, the gain held within its
/// limits; `None` for any other event, an error naming the field for a malformed one.
pub fn read_light_event(event: &gst::Event) -> Option<Result<(Gain, Balance), String>> {
    let gst::EventView::CustomUpstream(e) = event.view() else {
        return None;
    };
    let s = e.structure().filter(|s| s.name() == LIGHT_EVENT_NAME)?;
    let gain = match s.get::<f64>("gain") {
        Ok(g) if g.is_finite() && g > 0.0 => Ok(Gain::nearest(g)),
        Ok(g) => Err(format!("`gain` is {g}, expected a positive number")),
        Err(e) => Err(format!("`gain`: {e}")),
    };
    Some(gain.and_then(|g| Ok((g, balance_field(s)?))))
}

/// Registers the custom metas; safe to call any number of times.
///
/// The pose meta has no tags, so converters and scalers keep it. The others describe the
/// pixels (their colours, the memory's picture of them, the bytes under the paint), so they
/// are tagged `video`, `colorspace` and `size`, and a converter or scaler drops them.
pub fn register() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let pixel_tags = ["video", "colorspace", "size"];
        CustomMeta::register(POSE_META_NAME, &[]);
        CustomMeta::register(HISTOGRAM_META_NAME, &pixel_tags);
        CustomMeta::register(SCORE_META_NAME, &pixel_tags);
        CustomMeta::register(REFERENCE_META_NAME, &pixel_tags);
        CustomMeta::register(UNPAINTED_META_NAME, &pixel_tags);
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

/// A field that metas of earlier versions (or of other settings) may lack: read by `get`
/// where it is there, `default` where it is not.
fn optional<T>(
    meta: &'static str,
    s: &gst::StructureRef,
    field: &str,
    get: fn(&'static str, &gst::StructureRef, &str) -> Result<T, MetaError>,
    default: T,
) -> Result<T, MetaError> {
    if s.has_field(field) {
        get(meta, s, field)
    } else {
        Ok(default)
    }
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
