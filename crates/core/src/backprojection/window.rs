// SPDX-License-Identifier: MPL-2.0
// A zoomed frame's back-projection: colorhist bins the cells a zoomed frame shows as a grid of
// their own over the pixels they cover (`ZoomedHistogrammer`), so the mask and the heat map
// are made over that window, with the excess of those cells alone, and set back in the frame.

use crate::frame::Frame;
use crate::histogram::{GridView, HistogramParams, view_pixels};

/// Where a zoomed frame's cells in view lie: the pixels `x0..x0 + width` × `y0..y0 + height`
/// (those colorhist binned them from), cut into `params`' grid of those cells alone, each of
/// which is cell `cells[j]` of the whole grid.
#[derive(Clone, Debug)]
pub struct Window {
    pub x0: usize,
    pub y0: usize,
    pub width: usize,
    pub height: usize,
    pub params: HistogramParams,
    pub cells: Vec<usize>,
}

impl Window {
    /// The window of a `w` × `h` frame at `zoom`, which shows `view` of `params`' grid.
    pub fn of(params: &HistogramParams, view: &GridView, zoom: f64, w: usize, h: usize) -> Window {
        let (xs, ys) = view_pixels(params, view, zoom, w, h);
        let columns = params.columns as usize;
        let cells = (view.top..view.bottom)
            .flat_map(|r| (view.left..view.right).map(move |c| r * columns + c))
            .collect();
        Window {
            // Where `Frame::crop` starts them: on a chroma sample.
            x0: xs.start,
            y0: ys.start,
            width: xs.len(),
            height: ys.len(),
            params: HistogramParams {
                columns: (view.right - view.left) as u32,
                rows: (view.bottom - view.top) as u32,
                ..*params
            },
            cells,
        }
    }

    /// The window of `frame`, as colorhist cut it; the window moves to where that crop starts.
    pub fn crop<'a>(&mut self, frame: &Frame<'a>) -> Frame<'a> {
        let (x0, columns) = frame.columns(self.x0, self.x0 + self.width);
        let (y0, crop) = columns.rows(self.y0, self.y0 + self.height);
        (self.x0, self.y0, self.width, self.height) = (x0, y0, crop.width(), crop.height());
        crop
    }

    /// `excess` (of the whole grid, `n` bins a cell) left with the window's cells alone, in its
    /// grid's order.
    pub fn keep_cells(&self, excess: &mut Vec<f32>, n: usize) {
        // The cells in view come in the whole grid's order, so each moves to the same place
        // or an earlier one: in place, without a new vector every zoomed frame.
        if self.cells.windows(2).all(|p| p[0] < p[1])
            && self
                .cells
                .last()
                .is_none_or(|&k| (k + 1) * n <= excess.len())
        {
            for (j, &k) in self.cells.iter().enumerate() {
                excess.copy_within(k * n..(k + 1) * n, j * n);
            }
            excess.truncate(self.cells.len() * n);
            return;
        }
        let kept: Vec<f32> = self
            .cells
            .iter()
            .flat_map(|&k| excess[k * n..(k + 1) * n].iter().copied())
            .collect();
        *excess = kept;
    }

    /// Pixel `i` of a frame `w` wide as a pixel of the window, `None` outside it.
    pub fn inside(&self, i: usize, w: usize) -> Option<usize> {
        let (x, y) = (i % w, i / w);
        let (dx, dy) = (x.checked_sub(self.x0)?, y.checked_sub(self.y0)?);
        (dx < self.width && dy < self.height).then_some(dy * self.width + dx)
    }

    /// The window's values `inner` set in a `w`×`h` frame of `outside` into `out`.
    pub fn place(&self, inner: &[u16], w: usize, h: usize, outside: u16, out: &mut Vec<u16>) {
        out.clear();
        out.resize(w * h, outside);
        if inner.len() < self.width * self.height {
            return;
        }
        for (dy, row) in inner.chunks_exact(self.width).take(self.height).enumerate() {
            let start = (self.y0 + dy) * w + self.x0;
            out[start..start + self.width].copy_from_slice(row);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> HistogramParams {
        HistogramParams {
            bins: 2,
            columns: 4,
            rows: 4,
            ..HistogramParams::default()
        }
    }

    #[test]
    fn a_window_is_the_cells_in_view_and_the_pixels_they_cover() {
        // Zoomed 2×, a 4 × 4 grid shows the cells whose edges fall within the frame, its
        // middle two columns of its middle two rows: the window is the pixels they cover, its
        // grid those cells alone, in the whole grid's order.
        let p = params();
        let view = GridView::at_zoom(&p, 2.0);
        let w = Window::of(&p, &view, 2.0, 100, 60);
        let (xs, ys) = view_pixels(&p, &view, 2.0, 100, 60);
        assert_eq!((w.x0, w.width), (xs.start, xs.len()));
        assert_eq!((w.y0, w.height), (ys.start, ys.len()));
        assert_eq!(
            (w.params.columns as usize, w.params.rows as usize),
            (view.right - view.left, view.bottom - view.top)
        );
        let want: Vec<usize> = (view.top..view.bottom)
            .flat_map(|r| (view.left..view.right).map(move |c| r * 4 + c))
            .collect();
        assert_eq!(w.cells, want);
        assert_eq!(w.cells, [5, 6, 9, 10]);
    }

    #[test]
    fn the_window_keeps_its_cells_excess_and_places_its_values_in_the_frame() {
        let w = Window {
            x0: 2,
            y0: 1,
            width: 3,
            height: 2,
            params: params(),
            cells: vec![5, 1],
        };
        // Two bins a cell, eight cells: cell k's bins are 10k and 10k + 1.
        let mut excess: Vec<f32> = (0..8)
            .flat_map(|k| [10.0 * k as f32, 10.0 * k as f32 + 1.0])
            .collect();
        w.keep_cells(&mut excess, 2);
        assert_eq!(excess, [50.0, 51.0, 10.0, 11.0]);
        // Cells in the grid's order, as a view gives them, are kept in place.
        let ordered = Window {
            cells: vec![1, 2, 6],
            ..w.clone()
        };
        let mut excess: Vec<f32> = (0..16).map(|i| i as f32).collect();
        ordered.keep_cells(&mut excess, 2);
        assert_eq!(excess, [2.0, 3.0, 4.0, 5.0, 12.0, 13.0]);
        // Pixels of a 6 × 4 frame: inside the window, its own index; outside, none.
        assert_eq!(w.inside(6 + 2, 6), Some(0));
        assert_eq!(w.inside(2 * 6 + 4, 6), Some(5));
        for i in [0, 6 + 1, 6 + 5, 3 * 6 + 2] {
            assert_eq!(w.inside(i, 6), None, "pixel {i}");
        }
        let mut out = Vec::new();
        w.place(&[1, 2, 3, 4, 5, 6], 6, 4, 9, &mut out);
        #[rustfmt::skip]
        assert_eq!(out, [
            9, 9, 9, 9, 9, 9,
            9, 9, 1, 2, 3, 9,
            9, 9, 4, 5, 6, 9,
            9, 9, 9, 9, 9, 9,
        ]);
        // Values short of the window: the frame all `outside`.
        w.place(&[1, 2], 6, 4, 9, &mut out);
        assert_eq!(out, [9; 24]);
    }
}
