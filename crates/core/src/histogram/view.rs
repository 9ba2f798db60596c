// SPDX-License-Identifier: MPL-2.0
// The grid's cells a zoomed frame shows. A PTZ camera's memory is learnt on one grid of cells
// laid over its widest view (zoom 1, the field of view gngmemory's `field-of-view` gives);
// zoomed in by z, the frame shows the middle 1/z of that view, at z times the detail. So that
// a zoomed frame is compared with what the wide ones learnt, its pixels are binned into the
// wide grid's cells: those it shows whole, each from the pixels that look where that cell of a
// wide frame looked (a pinhole camera: the frame's x is the tangent of the view's angle, so
// the wide grid lands on the zoomed frame stretched z times about its centre). The cells it
// shows only in part, or not at all, are out of view: counted empty, not judged, not learnt.
// Zoomed out (z < 1), every cell is in view, from the middle of the frame.

use std::ops::Range;

use super::{Histogram, HistogramError, HistogramParams, Histogrammer, subsample_for};
use crate::frame::Frame;

/// A zoom within this of 1 is the wide view itself: binned as any frame, bit for bit.
const UNZOOMED: f64 = 1e-6;
/// A cell at most this share of whose width (or height) falls outside the frame still counts
/// as shown: a zoom a little past 1 does not lose the edge cells for the few pixels they miss.
const EDGE_SLACK: f64 = 0.05;

/// The cells of the grid a frame shows: columns `left..right` of rows `top..bottom`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GridView {
    pub left: usize,
    pub right: usize,
    pub top: usize,
    pub bottom: usize,
}

impl GridView {
    /// The whole grid of `params`.
    pub fn whole(params: &HistogramParams) -> GridView {
        GridView {
            left: 0,
            right: params.columns as usize,
            top: 0,
            bottom: params.rows as usize,
        }
    }

    /// The cells of `params`' grid a frame at `zoom` shows.
    pub fn at_zoom(params: &HistogramParams, zoom: f64) -> GridView {
        if !zoom.is_finite() || zoom <= 1.0 + UNZOOMED {
            return GridView::whole(params);
        }
        // Edge k of n lies at 1/2 + (k/n − 1/2)·z of the frame: within it for
        // n/2·(1 − 1/z) ≤ k ≤ n/2·(1 + 1/z).
        let span = |n: u32| {
            let n = f64::from(n);
            let first = (n / 2.0 * (1.0 - 1.0 / zoom) - EDGE_SLACK).ceil().max(0.0) as usize;
            let end = (n / 2.0 * (1.0 + 1.0 / zoom) + EDGE_SLACK).floor().min(n) as usize;
            (first, end.max(first))
        };
        let (left, right) = span(params.columns);
        let (top, bottom) = span(params.rows);
        GridView {
            left,
            right,
            top,
            bottom,
        }
    }

    /// Cells in view.
    pub fn cells(&self) -> usize {
        (self.right - self.left) * (self.bottom - self.top)
    }

    /// Whether the view is the whole grid of `params`.
    pub fn is_whole(&self, params: &HistogramParams) -> bool {
        *self == GridView::whole(params)
    }

    /// Whether cell `k` (row · columns + column) of a grid `columns` wide is in view.
    pub fn contains(&self, k: usize, columns: usize) -> bool {
        let (r, c) = (k / columns.max(1), k % columns.max(1));
        (self.left..self.right).contains(&c) && (self.top..self.bottom).contains(&r)
    }

    /// Each cell of a grid `columns` × `rows`: whether it is in view.
    pub fn mask(&self, columns: usize, rows: usize) -> Vec<bool> {
        (0..columns * rows)
            .map(|k| self.contains(k, columns))
            .collect()
    }
}

/// Where the cells in view lie in a `width` × `height` frame at `zoom`: the pixels' columns
/// and rows (empty when no cell is in view).
pub fn view_pixels(
    params: &HistogramParams,
    view: &GridView,
    zoom: f64,
    width: usize,
    height: usize,
) -> (Range<usize>, Range<usize>) {
    let zoom = if zoom.is_finite() && zoom > 0.0 {
        zoom
    } else {
        1.0
    };
    let at = |k: usize, n: u32, size: usize| {
        let u = 0.5 + (k as f64 / f64::from(n) - 0.5) * zoom;
        (u * size as f64).round().clamp(0.0, size as f64) as usize
    };
    let x = at(view.left, params.columns, width)..at(view.right, params.columns, width);
    let y = at(view.top, params.rows, height)..at(view.bottom, params.rows, height);
    (x, y)
}

/// Histograms of zoomed frames: the cells in view binned as a grid of their own over the
/// pixels they cover, then set in the whole grid, the others empty. Keeps the histogrammer of
/// the last view between frames.
#[derive(Default)]
pub struct ZoomedHistogrammer {
    inner: Option<Histogrammer>,
}

impl ZoomedHistogrammer {
    /// The histogram of `frame` at `zoom` on `params`' grid, and the view it holds; `None`
    /// for a frame at zoom 1 (bin it as any other). The cells in view hold about as many
    /// samples each as a wide frame's cells do at `params`: the subsample is chosen for the
    /// pixels they cover.
    pub fn compute(
        &mut self,
        frame: &Frame,
        params: HistogramParams,
        zoom: f64,
        requested_gain: super::Gain,
        requested_balance: super::Balance,
    ) -> Result<Option<(Histogram, GridView)>, HistogramError> {
        let view = GridView::at_zoom(&params, zoom);
        if view.is_whole(&params) && (zoom - 1.0).abs() <= UNZOOMED {
            return Ok(None);
        }
        let mut counts = vec![0u32; params.len()];
        let (xs, ys) = view_pixels(&params, &view, zoom, frame.width(), frame.height());
        if view.cells() == 0 || xs.is_empty() || ys.is_empty() {
            let h = Histogram {
                params,
                pixels: 0,
                counts,
                gain: super::Gain::ONE,
                balance: super::Balance::ONE,
            };
            return Ok(Some((
                h,
                GridView {
                    right: view.left,
                    ..view
                },
            )));
        }
        let crop = frame.crop(xs.clone(), ys.clone());
        // What a wide frame's cell holds, times the cells in view.
        let per_cell = params.pixels_counted(frame.width(), frame.height()) / params.cells() as u64;
        let sub = HistogramParams {
            columns: (view.right - view.left) as u32,
            rows: (view.bottom - view.top) as u32,
            subsample: subsample_for(
                crop.width(),
                crop.height(),
                (per_cell * view.cells() as u64).max(1),
            ),
            ..params
        };
        if self.inner.as_ref().is_none_or(|h| *h.params() != sub) {
            self.inner = Some(Histogrammer::new(sub)?);
        }
        let inner = self.inner.as_mut().expect("made above");
        inner.set_requested_gain(requested_gain);
        inner.set_requested_balance(requested_balance);
        let h = inner.compute(&crop);
        let n = params.bins_per_strip();
        let (columns, sub_columns) = (params.columns as usize, sub.columns as usize);
        for (j, cell) in h.counts.chunks_exact(n).enumerate() {
            let (r, c) = (view.top + j / sub_columns, view.left + j % sub_columns);
            let k = r * columns + c;
            counts[k * n..(k + 1) * n].copy_from_slice(cell);
        }
        Ok(Some((
            Histogram {
                params,
                pixels: h.pixels,
                counts,
                gain: h.gain,
                balance: h.balance,
            },
            view,
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::colour::YuvToRgb;
    use crate::frame::PixelFormat;
    use crate::histogram::{Balance, Gain, Normalize};

    fn params(columns: u32, rows: u32) -> HistogramParams {
        HistogramParams {
            bins: 4,
            blur: 0,
            subsample: 1,
            columns,
            rows,
            normalize: Normalize::None,
        }
    }

    #[test]
    fn a_zoomed_frame_shows_the_middle_cells() {
        let p = params(12, 5);
        assert!(GridView::at_zoom(&p, 1.0).is_whole(&p));
        assert!(GridView::at_zoom(&p, 0.5).is_whole(&p));
        assert!(GridView::at_zoom(&p, f64::NAN).is_whole(&p));
        // A hair past 1 keeps the edge cells.
        assert!(GridView::at_zoom(&p, 1.005).is_whole(&p));
        assert!(!GridView::at_zoom(&p, 1.02).is_whole(&p));
        // Twice: the middle half of the width, columns 3..9; rows' edges at 1.25 and 3.75.
        let v = GridView::at_zoom(&p, 2.0);
        assert_eq!((v.left, v.right, v.top, v.bottom), (3, 9, 2, 3));
        assert_eq!(v.cells(), 6);
        assert!(v.contains(2 * 12 + 3, 12) && !v.contains(2 * 12 + 2, 12));
        // Far in, nothing whole.
        assert_eq!(GridView::at_zoom(&p, 40.0).cells(), 0);
    }

    #[test]
    fn the_cells_in_view_hold_what_a_wide_frame_holds_there() {
        // A wide frame of 24 columns; the zoomed frame is its middle half, drawn twice the
        // size (each pixel four times): every cell in view counts the same colours.
        let (w, h) = (48usize, 24usize);
        let colour = |x: usize, y: usize| [(x * 10) as u8, (y * 10) as u8, ((x + y) * 5) as u8];
        let mut wide = vec![0u8; w * h * 3];
        let mut zoomed = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                wide[(y * w + x) * 3..][..3].copy_from_slice(&colour(x, y));
                let (sx, sy) = (w / 4 + x / 2, h / 4 + y / 2);
                zoomed[(y * w + x) * 3..][..3].copy_from_slice(&colour(sx, sy));
            }
        }
        let p = params(8, 4);
        fn frame(data: &[u8], w: usize, h: usize) -> Frame<'_> {
            Frame::new(
                PixelFormat::Rgb,
                w,
                h,
                &[data],
                &[w * 3],
                YuvToRgb::default(),
            )
            .unwrap()
        }
        let full = Histogrammer::new(p).unwrap().compute(&frame(&wide, w, h));
        let mut z = ZoomedHistogrammer::default();
        let (zh, view) = z
            .compute(&frame(&zoomed, w, h), p, 2.0, Gain::ONE, Balance::ONE)
            .unwrap()
            .expect("a zoomed histogram");
        assert_eq!((view.left, view.right, view.top, view.bottom), (2, 6, 1, 3));
        let n = p.bins_per_strip();
        let share = |c: &[u32]| {
            let t: u32 = c.iter().sum();
            c.iter()
                .map(|&v| f64::from(v) / f64::from(t))
                .collect::<Vec<_>>()
        };
        for k in 0..p.cells() {
            let cell = &zh.counts[k * n..(k + 1) * n];
            if view.contains(k, 8) {
                assert_eq!(share(cell), share(full.strip(k)), "cell {k}");
            } else {
                assert!(cell.iter().all(|&c| c == 0), "cell {k} out of view");
            }
        }
        // The cells in view hold about what a wide frame's do: 6 × 6 pixels each.
        assert_eq!(zh.pixels, 36 * view.cells() as u64);
        assert_eq!(
            zh.pixels,
            zh.counts.iter().map(|&c| u64::from(c)).sum::<u64>()
        );
        // At zoom 1 the frame is binned as any other.
        assert!(
            z.compute(&frame(&wide, w, h), p, 1.0, Gain::ONE, Balance::ONE)
                .unwrap()
                .is_none()
        );
    }
}
