// SPDX-License-Identifier: MPL-2.0
// The thumbnail of the place a changed frame matched: an event's "before".

use gst::meta::CustomMeta;

use super::{MetaError, REFERENCE_META_NAME, add_structure, get_bytes, get_u32, meta_error};
use crate::core::memory::thumbnails::is_thumbnail_jpeg;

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
