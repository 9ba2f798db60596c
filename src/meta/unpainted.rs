// SPDX-License-Identifier: MPL-2.0
// The pixels changeoverlay painted over, as they were before: what a snapshot taken downstream
// needs to show the frame as the camera gave it, the regions outlined and nothing painted.

use gst::meta::CustomMeta;

use super::{
    MetaError, UNPAINTED_META_NAME, add_structure, get_bytes, get_str, get_u32, get_words,
    meta_error, words,
};
use crate::core::paint::{Area, Unpainted};

/// The bytes under what was painted on a frame, kept before painting (changeoverlay adds it
/// when a `changeevents` downstream asked for it with the `novelty-keep-unpainted` event).
#[derive(Clone, Debug, PartialEq)]
pub struct UnpaintedMeta {
    /// The frame the bytes were kept of: its width, height and GStreamer format name.
    pub width: u32,
    pub height: u32,
    pub format: String,
    pub unpainted: Unpainted,
}

impl UnpaintedMeta {
    /// Attaches the meta to `buffer`, replacing any it had; its bytes move into the meta
    /// uncopied (a frame's worth in `mask` and `heatmap` modes).
    pub fn attach(self, buffer: &mut gst::BufferRef) -> Result<(), glib::BoolError> {
        let areas: Vec<u8> = self
            .unpainted
            .areas
            .iter()
            .flat_map(|a| [a.x0, a.y0, a.x1, a.y1])
            .flat_map(|v| u32::try_from(v).unwrap_or(u32::MAX).to_le_bytes())
            .collect();
        add_structure(buffer, UNPAINTED_META_NAME, |s| {
            s.set("width", self.width);
            s.set("height", self.height);
            s.set("format", self.format.as_str());
            s.set("areas", glib::Bytes::from_owned(areas));
            s.set("pixels", glib::Bytes::from_owned(self.unpainted.bytes));
        })
    }

    /// The meta on `buffer`: `Ok(None)` when it has none. Whether its bytes fit the frame is
    /// checked when they are written back (`Unpainted::restore`).
    pub fn read(buffer: &gst::BufferRef) -> Result<Option<UnpaintedMeta>, MetaError> {
        let Ok(meta) = CustomMeta::from_buffer(buffer, UNPAINTED_META_NAME) else {
            return Ok(None);
        };
        let s = meta.structure();
        let m = UNPAINTED_META_NAME;
        let areas = get_words(m, s, "areas")?;
        let words = words(&areas);
        if !words.len().is_multiple_of(4) {
            return Err(meta_error(
                m,
                format!(
                    "`areas` holds {} values, not whole x0, y0, x1, y1 quadruples",
                    words.len()
                ),
            ));
        }
        let value = |w: &[u8; 4]| u32::from_le_bytes(*w) as usize;
        Ok(Some(UnpaintedMeta {
            width: get_u32(m, s, "width")?,
            height: get_u32(m, s, "height")?,
            format: get_str(m, s, "format")?,
            unpainted: Unpainted {
                areas: words
                    .chunks_exact(4)
                    .map(|q| Area {
                        x0: value(&q[0]),
                        y0: value(&q[1]),
                        x1: value(&q[2]),
                        y1: value(&q[3]),
                    })
                    .collect(),
                bytes: get_bytes(m, s, "pixels")?.to_vec(),
            },
        }))
    }
}
