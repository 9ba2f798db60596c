// SPDX-License-Identifier: MPL-2.0
// A frame's colour histogram, as colorhist measured it, and its counts borrowed from the meta.

use std::fmt;

use gst::meta::CustomMeta;

use super::{
    HISTOGRAM_META_NAME, MetaError, add_structure, get_f64, get_str, get_u32, get_u64, get_words,
    le_bytes, meta_error, optional, words,
};
use crate::core::histogram::{Balance, Gain, Histogram, HistogramParams, Normalize};
use crate::core::pose::MAX_ZOOM;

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

/// The colour histogram of a frame, as `colorhist` measured it.
#[derive(Clone, Debug, PartialEq)]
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
    /// With `normalize` memory, the white balance on top of the gain (channel c binned with
    /// gain · factor c); in the structure, `balance`, an array of three doubles (R, G, B, their
    /// product 1), only when not 1.
    pub balance: Balance,
    /// The zoom of the frame (its pose meta's, a PTZ camera's): above 1 only the grid's
    /// middle cells are in view (`GridView::at_zoom`), the others empty. In the structure only
    /// when not 1.
    pub zoom: f64,
}

impl From<Histogram> for HistogramMeta {
    fn from(h: Histogram) -> Self {
        HistogramMeta {
            params: h.params,
            pixels: h.pixels,
            counts: h.counts.into(),
            gain: h.gain,
            balance: h.balance,
            zoom: 1.0,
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
            if self.balance != Balance::ONE {
                s.set("balance", super::balance_array(self.balance));
            }
            s.set("pixels", self.pixels);
            if self.zoom != 1.0 {
                s.set("zoom", self.zoom);
            }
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
            columns: optional(m, s, "columns", get_u32, 1)?,
            // Absent (before cells) means whole strips.
            rows: optional(m, s, "rows", get_u32, 1)?,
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
        let balance = super::balance_field(s).map_err(|e| meta_error(m, e))?;
        if params.normalize != Normalize::Memory && balance != Balance::ONE {
            return Err(meta_error(
                m,
                format!("a balance with `normalize` {}", params.normalize),
            ));
        }
        let zoom = optional(m, s, "zoom", get_f64, 1.0)?;
        if !(1.0 / MAX_ZOOM..=MAX_ZOOM).contains(&zoom) {
            return Err(meta_error(
                m,
                format!("`zoom` is {zoom}, not a factor from 1/{MAX_ZOOM} to {MAX_ZOOM}"),
            ));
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
        let total = crate::core::histogram::total_count(&counts);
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
            balance,
            zoom,
        }))
    }
}
