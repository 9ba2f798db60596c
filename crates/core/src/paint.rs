// SPDX-License-Identifier: MPL-2.0
// Painting on video frames in place, in each format's own layout (no conversion): a pixel is
// given one of a few palette colours, blended by an alpha. For YUV layouts the palette is
// converted once with the stream's colorimetry, and chroma is painted from the pixel at the
// top-left of each chroma sample's block.

use std::ops::Range;

use crate::colour::{YuvMatrix, YuvRange, rgb_to_yuv};
use crate::frame::{ChromaPlacement, PixelFormat, SampleDepth};

/// A frame's planes, writable.
pub struct FrameMut<'a> {
    pub format: PixelFormat,
    pub width: usize,
    pub height: usize,
    pub planes: Vec<&'a mut [u8]>,
    pub strides: Vec<usize>,
}

impl FrameMut<'_> {
    /// Checks that the planes hold the frame (so painting never goes out of bounds).
    pub fn check(&self) -> Result<(), String> {
        for p in 0..self.format.n_planes() {
            let (rows, row_bytes) = self.format.plane_extent(p, self.width, self.height);
            let (Some(data), Some(&stride)) = (self.planes.get(p), self.strides.get(p)) else {
                return Err(format!("plane {p} is missing"));
            };
            if stride < row_bytes || data.len() < (rows.max(1) - 1) * stride + row_bytes {
                return Err(format!("plane {p} is too small for the frame"));
            }
        }
        Ok(())
    }
}

#[inline]
fn blend(old: u8, new: u8, alpha: u16) -> u8 {
    ((u16::from(new) * alpha + u16::from(old) * (256 - alpha) + 128) >> 8) as u8
}

/// Paints pixel i (row-major) with `palette[choose(i)]` where `choose` says so, blended by
/// `alpha` (0–1). Colours are RGB; the stream's `matrix` and `range` convert them for YUV.
pub fn paint(
    frame: &mut FrameMut,
    palette: &[[u8; 3]],
    alpha: f64,
    matrix: YuvMatrix,
    range: YuvRange,
    choose: impl Fn(usize) -> Option<usize>,
) -> Result<(), String> {
    let area = Area {
        x0: 0,
        y0: 0,
        x1: frame.width,
        y1: frame.height,
    };
    paint_area(frame, area, palette, alpha, matrix, range, choose)
}

/// Paints every pixel i opaque with `palette[index[i]]`, leaving pixels whose index is past
/// the palette (or past `index`) as they are: what `paint` at alpha 1 does with that choice,
/// to the byte, a row at a time. The heat map paints every pixel of every frame: by the
/// pixel, through `paint`'s choice, painting was nearly half of its time at 1080p.
pub fn paint_indexed(
    frame: &mut FrameMut,
    palette: &[[u8; 3]],
    matrix: YuvMatrix,
    range: YuvRange,
    index: &[u16],
) -> Result<(), String> {
    frame.check()?;
    let (w, h) = (frame.width, frame.height);
    // Row by row where the index covers the frame, in packed RGB and 8-bit planar or paired
    // YUV (the formats decoders and videoconvert hand on); pixel by pixel elsewhere.
    let layout = frame.format.yuv_layout();
    let by_rows = index.len() >= w * h
        && w > 0
        && layout
            .is_none_or(|l| l.depth == SampleDepth::Eight && l.chroma != ChromaPlacement::Packed);
    if !by_rows {
        return paint(frame, palette, 1.0, matrix, range, |i| {
            index.get(i).map(|&k| usize::from(k))
        });
    }
    let rows = index[..w * h].chunks_exact(w);
    let Some(layout) = layout else {
        let (bpp, channels) = frame.format.packed_rgb().expect("not YUV, so packed RGB");
        let stride = frame.strides[0];
        let data = &mut *frame.planes[0];
        match bpp {
            3 => paint_packed::<3>(data, stride, rows, palette, channels),
            _ => paint_packed::<4>(data, stride, rows, palette, channels),
        }
        return Ok(());
    };
    let yuv: Vec<[u8; 3]> = palette
        .iter()
        .map(|&c| rgb_to_yuv(matrix, range, c))
        .collect();
    let s0 = frame.strides[0];
    for (y, index) in rows.enumerate() {
        let row = &mut frame.planes[0][y * s0..y * s0 + w];
        for (v, &k) in row.iter_mut().zip(index) {
            if let Some(c) = yuv.get(usize::from(k)) {
                *v = c[0];
            }
        }
    }
    // Each chroma sample from the pixel at the top-left of its block.
    let (sx, sy) = (layout.sx, layout.sy);
    let (cw, ch) = (w.div_ceil(1 << sx), h.div_ceil(1 << sy));
    let (s1, s2) = (frame.strides[1], frame.strides.get(2).copied().unwrap_or(0));
    for cy in 0..ch {
        let index = &index[(cy << sy) * w..(cy << sy) * w + w];
        let ks = index.iter().step_by(1 << sx);
        match layout.chroma {
            ChromaPlacement::Pairs { u_first } => {
                let pairs = &mut frame.planes[1][cy * s1..cy * s1 + 2 * cw];
                let (first, second) = if u_first { (1, 2) } else { (2, 1) };
                for (pair, &k) in pairs.chunks_exact_mut(2).zip(ks) {
                    if let Some(c) = yuv.get(usize::from(k)) {
                        pair[0] = c[first];
                        pair[1] = c[second];
                    }
                }
            }
            _ => {
                let (u_plane, rest) = frame.planes.split_at_mut(2);
                let u = &mut u_plane[1][cy * s1..cy * s1 + cw];
                let v = &mut rest[0][cy * s2..cy * s2 + cw];
                for ((u, v), &k) in u.iter_mut().zip(v.iter_mut()).zip(ks) {
                    if let Some(c) = yuv.get(usize::from(k)) {
                        *u = c[1];
                        *v = c[2];
                    }
                }
            }
        }
    }
    Ok(())
}

/// The luma of each grey level in the stream's `matrix` and `range`: what `paint_indexed`
/// writes to a YUV frame's luma for the palette of greys.
pub fn grey_luma(matrix: YuvMatrix, range: YuvRange) -> [u8; 256] {
    std::array::from_fn(|g| rgb_to_yuv(matrix, range, [g as u8; 3])[0])
}

/// Sets every chroma sample of a frame of 8-bit YUV with planar or paired chroma to a grey's
/// (the same for every grey: `grey_luma`'s chroma), as `paint_indexed` with a palette of greys
/// leaves it; false, with nothing written, for other formats. With `grey_luma` written to the
/// luma, the heat map without `paint_indexed`'s lookup of each pixel's colour.
pub fn fill_grey_chroma(
    frame: &mut FrameMut,
    matrix: YuvMatrix,
    range: YuvRange,
) -> Result<bool, String> {
    frame.check()?;
    let Some(layout) = frame.format.yuv_layout() else {
        return Ok(false);
    };
    if layout.depth != SampleDepth::Eight || layout.chroma == ChromaPlacement::Packed {
        return Ok(false);
    }
    let [_, u, v] = rgb_to_yuv(matrix, range, [0; 3]);
    let (w, h) = (frame.width, frame.height);
    let (cw, ch) = (w.div_ceil(1 << layout.sx), h.div_ceil(1 << layout.sy));
    match layout.chroma {
        ChromaPlacement::Pairs { u_first } => {
            let (first, second) = if u_first { (u, v) } else { (v, u) };
            let s1 = frame.strides[1];
            for cy in 0..ch {
                for pair in frame.planes[1][cy * s1..cy * s1 + 2 * cw].chunks_exact_mut(2) {
                    pair.copy_from_slice(&[first, second]);
                }
            }
        }
        _ => {
            for (p, value) in [(1, u), (2, v)] {
                let s = frame.strides[p];
                for cy in 0..ch {
                    frame.planes[p][cy * s..cy * s + cw].fill(value);
                }
            }
        }
    }
    Ok(true)
}

/// Paints every pixel of a frame of packed RGB the grey `greys[i]` (one byte a pixel, row
/// after row), keeping a fourth byte (x or alpha): what `paint_indexed` gives with the palette
/// of greys and those levels; false, with nothing written, for other formats or where `greys`
/// does not cover the frame.
pub fn paint_greys_packed(frame: &mut FrameMut, greys: &[u8]) -> Result<bool, String> {
    frame.check()?;
    let (w, h) = (frame.width, frame.height);
    let Some((bpp, channels)) = frame.format.packed_rgb() else {
        return Ok(false);
    };
    if greys.len() < w * h || w == 0 {
        return Ok(false);
    }
    let stride = frame.strides[0];
    for (y, greys) in greys[..w * h].chunks_exact(w).enumerate() {
        let row = &mut frame.planes[0][y * stride..y * stride + w * bpp];
        if bpp == 3 {
            // The three bytes are the three channels, in whichever order.
            for (px, &g) in row.chunks_exact_mut(3).zip(greys) {
                px.fill(g);
            }
        } else {
            for (px, &g) in row.chunks_exact_mut(4).zip(greys) {
                for &c in &channels {
                    px[c] = g;
                }
            }
        }
    }
    Ok(true)
}

/// `paint_indexed` on packed RGB of `N` bytes a pixel, its colour bytes at `channels`: each
/// palette colour made once as a pixel's bytes, the fourth byte (x or alpha) kept.
fn paint_packed<const N: usize>(
    data: &mut [u8],
    stride: usize,
    rows: std::slice::ChunksExact<u16>,
    palette: &[[u8; 3]],
    channels: [usize; 3],
) {
    let mut set = [0u8; N];
    for &c in &channels {
        set[c] = 0xff;
    }
    let colours: Vec<[u8; N]> = palette
        .iter()
        .map(|rgb| {
            let mut px = [0u8; N];
            for (&c, &v) in channels.iter().zip(rgb) {
                px[c] = v;
            }
            px
        })
        .collect();
    for (y, index) in rows.enumerate() {
        let row = &mut data[y * stride..y * stride + index.len() * N];
        for (px, &k) in row.as_chunks_mut::<N>().0.iter_mut().zip(index) {
            if let Some(c) = colours.get(usize::from(k)) {
                for ((p, &s), &c) in px.iter_mut().zip(&set).zip(c) {
                    *p = (*p & !s) | c;
                }
            }
        }
    }
}

/// A rectangle of pixels, `x0..x1` × `y0..y1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Area {
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
}

impl Area {
    /// The four edges of the rectangle, one pixel wide (none for an empty rectangle).
    pub fn edges(self) -> Vec<Area> {
        if self.x0 >= self.x1 || self.y0 >= self.y1 {
            return Vec::new();
        }
        let Area { x0, y0, x1, y1 } = self;
        vec![
            Area { y1: y0 + 1, ..self },
            Area { y0: y1 - 1, ..self },
            Area { x1: x0 + 1, ..self },
            Area { x0: x1 - 1, ..self },
        ]
    }

    /// The rows of `plane`, and the bytes of each, that painting `self` (clipped to a
    /// `width`×`height` frame in `format`) may write: what `paint_area` visits, chroma
    /// samples shared with pixels outside the area included.
    pub fn span(
        self,
        format: PixelFormat,
        plane: usize,
        width: usize,
        height: usize,
    ) -> (Range<usize>, Range<usize>) {
        let (x0, x1) = (self.x0.min(width), self.x1.min(width));
        let (y0, y1) = (self.y0.min(height), self.y1.min(height));
        if x0 >= x1 || y0 >= y1 {
            return (0..0, 0..0);
        }
        let Some(l) = format.yuv_layout() else {
            let bpp = format.packed_rgb().map_or(0, |(bpp, _)| bpp);
            return (y0..y1, x0 * bpp..x1 * bpp);
        };
        let bytes = l.depth.bytes();
        match (l.chroma, plane) {
            // Y0 U Y1 V: the four bytes of every pair of pixels touched.
            (ChromaPlacement::Packed, _) => (y0..y1, x0 / 2 * 4..x1.div_ceil(2) * 4),
            (_, 0) => (y0..y1, x0 * bytes..x1 * bytes),
            (chroma, _) => {
                let sample = if chroma == ChromaPlacement::Planar {
                    bytes
                } else {
                    2 * bytes
                };
                (
                    y0 >> l.sy..y1.div_ceil(1 << l.sy),
                    (x0 >> l.sx) * sample..x1.div_ceil(1 << l.sx) * sample,
                )
            }
        }
    }
}

/// The bytes under some areas of a frame, kept before painting them: the frame as the camera
/// gave it can then be had back (a clean snapshot of a painted frame). Several savings of one
/// frame, each made before its own painting, are undone latest first.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Unpainted {
    pub areas: Vec<Area>,
    /// Area after area, plane after plane, the bytes of each row of its span.
    pub bytes: Vec<u8>,
}

impl Unpainted {
    /// How many bytes `areas` hold in a `width`×`height` frame in `format`.
    pub fn len_of(areas: &[Area], format: PixelFormat, width: usize, height: usize) -> usize {
        areas
            .iter()
            .map(|&a| area_len(a, format, width, height))
            .sum()
    }

    /// Adds the bytes of `areas` as `frame` has them now (before it is painted there).
    pub fn save(&mut self, frame: &FrameMut, areas: &[Area]) -> Result<(), String> {
        frame.check()?;
        let (format, w, h) = (frame.format, frame.width, frame.height);
        self.bytes.reserve(Self::len_of(areas, format, w, h));
        for &area in areas {
            for p in 0..format.n_planes() {
                let (rows, cols) = area.span(format, p, w, h);
                let stride = frame.strides[p];
                for y in rows {
                    let row = &frame.planes[p][y * stride..];
                    self.bytes.extend_from_slice(&row[cols.clone()]);
                }
            }
            self.areas.push(area);
        }
        Ok(())
    }

    /// Writes the bytes kept back into `frame`, the areas saved last first; refused, with
    /// `frame` untouched, when they are not as many as the areas hold in this frame.
    pub fn restore(&self, frame: &mut FrameMut) -> Result<(), String> {
        frame.check()?;
        let (format, w, h) = (frame.format, frame.width, frame.height);
        let expected = Self::len_of(&self.areas, format, w, h);
        if self.bytes.len() != expected {
            return Err(format!(
                "{} bytes kept for {} areas that hold {} in a {}×{} frame",
                self.bytes.len(),
                self.areas.len(),
                expected,
                w,
                h
            ));
        }
        let mut end = self.bytes.len();
        for &area in self.areas.iter().rev() {
            let mut at = end - area_len(area, format, w, h);
            end = at;
            for p in 0..format.n_planes() {
                let (rows, cols) = area.span(format, p, w, h);
                let stride = frame.strides[p];
                for y in rows {
                    let row = &mut frame.planes[p][y * stride..];
                    row[cols.clone()].copy_from_slice(&self.bytes[at..at + cols.len()]);
                    at += cols.len();
                }
            }
        }
        Ok(())
    }
}

fn area_len(area: Area, format: PixelFormat, width: usize, height: usize) -> usize {
    (0..format.n_planes())
        .map(|p| {
            let (rows, cols) = area.span(format, p, width, height);
            rows.len() * cols.len()
        })
        .sum()
}

/// Draws the outline of `area`, one pixel wide, in the opaque colour `rgb`.
pub fn paint_box(
    frame: &mut FrameMut,
    area: Area,
    rgb: [u8; 3],
    matrix: YuvMatrix,
    range: YuvRange,
) -> Result<(), String> {
    area.edges()
        .into_iter()
        .try_for_each(|e| paint_area(frame, e, &[rgb], 1.0, matrix, range, |_| Some(0)))
}

/// As `paint`, visiting only the pixels of `area` (clipped to the frame): for painting a few
/// regions without walking the whole frame.
pub fn paint_area(
    frame: &mut FrameMut,
    area: Area,
    palette: &[[u8; 3]],
    alpha: f64,
    matrix: YuvMatrix,
    range: YuvRange,
    choose: impl Fn(usize) -> Option<usize>,
) -> Result<(), String> {
    frame.check()?;
    let a = (alpha.clamp(0.0, 1.0) * 256.0).round() as u16;
    let w = frame.width;
    let (x0, x1) = (area.x0.min(w), area.x1.min(w));
    let (y0, y1) = (area.y0.min(frame.height), area.y1.min(frame.height));
    if let Some((bpp, [or, og, ob])) = frame.format.packed_rgb() {
        let stride = frame.strides[0];
        let data = &mut *frame.planes[0];
        for y in y0..y1 {
            let row = &mut data[y * stride + x0 * bpp..y * stride + x1 * bpp];
            for (x, px) in (x0..).zip(row.chunks_exact_mut(bpp)) {
                if let Some(c) = choose(y * w + x).and_then(|k| palette.get(k)) {
                    px[or] = blend(px[or], c[0], a);
                    px[og] = blend(px[og], c[1], a);
                    px[ob] = blend(px[ob], c[2], a);
                }
            }
        }
        return Ok(());
    }
    let yuv: Vec<[u8; 3]> = palette
        .iter()
        .map(|&c| rgb_to_yuv(matrix, range, c))
        .collect();
    let pick = |i: usize| choose(i).and_then(|k| yuv.get(k));
    let layout = frame.format.yuv_layout().expect("not packed RGB, so YUV");
    if layout.chroma == ChromaPlacement::Packed {
        // YUY2: Y0 U Y1 V.
        let s0 = frame.strides[0];
        for y in y0..y1 {
            let row = &mut frame.planes[0][y * s0..y * s0 + 4 * w.div_ceil(2)];
            for x in x0..x1 {
                if let Some(c) = pick(y * w + x) {
                    row[2 * x] = blend(row[2 * x], c[0], a);
                    if x % 2 == 0 {
                        let m = x / 2 * 4;
                        row[m + 1] = blend(row[m + 1], c[1], a);
                        row[m + 3] = blend(row[m + 3], c[2], a);
                    }
                }
            }
        }
        return Ok(());
    }
    let depth = layout.depth;
    let bytes = depth.bytes();
    let s0 = frame.strides[0];
    for y in y0..y1 {
        let row = &mut frame.planes[0][y * s0..];
        for x in x0..x1 {
            if let Some(c) = pick(y * w + x) {
                blend_sample(depth, row, x * bytes, c[0], a);
            }
        }
    }
    let (sx, sy) = (layout.sx, layout.sy);
    for cy in y0 >> sy..y1.div_ceil(1 << sy) {
        for cx in x0 >> sx..x1.div_ceil(1 << sx) {
            let Some(c) = pick((cy << sy) * w + (cx << sx)) else {
                continue;
            };
            let (s1, s2) = (frame.strides[1], frame.strides.get(2).copied().unwrap_or(0));
            if let ChromaPlacement::Pairs { u_first } = layout.chroma {
                let pair = &mut frame.planes[1][cy * s1..];
                let (first, second) = if u_first { (c[1], c[2]) } else { (c[2], c[1]) };
                blend_sample(depth, pair, 2 * cx * bytes, first, a);
                blend_sample(depth, pair, (2 * cx + 1) * bytes, second, a);
            } else {
                let u = &mut frame.planes[1][cy * s1..];
                blend_sample(depth, u, cx * bytes, c[1], a);
                let v = &mut frame.planes[2][cy * s2..];
                blend_sample(depth, v, cx * bytes, c[2], a);
            }
        }
    }
    Ok(())
}

/// Blends the sample at byte `at` of `row` towards the 8-bit value `new`, at its own depth
/// (`new` widened to 10 bits by repeating its top bits, so 255 is 1023).
#[inline]
fn blend_sample(depth: SampleDepth, row: &mut [u8], at: usize, new: u8, alpha: u16) {
    if let SampleDepth::Eight = depth {
        row[at] = blend(row[at], new, alpha);
        return;
    }
    let old = u16::from_le_bytes([row[at], row[at + 1]]);
    let (old, shift) = match depth {
        SampleDepth::Low10 => (old.min(1023), 0),
        _ => (old >> 6, 6),
    };
    let new = (u32::from(new) << 2) | (u32::from(new) >> 6);
    let a = u32::from(alpha);
    let v = ((new * a + u32::from(old) * (256 - a) + 128) >> 8) as u16;
    row[at..at + 2].copy_from_slice(&(v << shift).to_le_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paints_rgb_and_i420_where_chosen() {
        let mut rgb = vec![10u8; 4 * 2 * 3];
        let mut f = FrameMut {
            format: PixelFormat::Rgb,
            width: 4,
            height: 2,
            planes: vec![&mut rgb],
            strides: vec![12],
        };
        paint(
            &mut f,
            &[[0, 255, 0]],
            1.0,
            YuvMatrix::Bt601,
            YuvRange::Limited,
            |i| (i == 5).then_some(0),
        )
        .unwrap();
        assert_eq!(&rgb[15..18], &[0, 255, 0]);
        assert_eq!(rgb.iter().filter(|&&v| v != 10).count(), 3);

        let (mut y, mut u, mut v) = (vec![16u8; 8], vec![128u8; 2], vec![128u8; 2]);
        let mut f = FrameMut {
            format: PixelFormat::I420,
            width: 4,
            height: 2,
            planes: vec![&mut y, &mut u, &mut v],
            strides: vec![4, 2, 2],
        };
        paint(
            &mut f,
            &[[255, 255, 255]],
            1.0,
            YuvMatrix::Bt601,
            YuvRange::Limited,
            |i| (i == 2).then_some(0),
        )
        .unwrap();
        assert_eq!(y, vec![16, 16, 235, 16, 16, 16, 16, 16]);
        assert_eq!((u[1], v[1]), (128, 128));
    }

    #[test]
    fn a_box_is_its_outline_clipped_to_the_frame() {
        let (w, h) = (6, 5);
        let mut rgb = vec![0u8; w * h * 3];
        let mut f = FrameMut {
            format: PixelFormat::Rgb,
            width: w,
            height: h,
            planes: vec![&mut rgb],
            strides: vec![w * 3],
        };
        let red = [255, 0, 0];
        let (m, r) = (YuvMatrix::Bt601, YuvRange::Limited);
        let area = Area {
            x0: 1,
            y0: 1,
            x1: 5,
            y1: 4,
        };
        paint_box(&mut f, area, red, m, r).unwrap();
        // Out of the frame, nothing is drawn and nothing fails; an empty box draws nothing.
        let outside = Area {
            x0: 4,
            y0: 3,
            x1: 9,
            y1: 9,
        };
        paint_box(&mut f, outside, red, m, r).unwrap();
        let empty = Area {
            x0: 2,
            y0: 2,
            x1: 2,
            y1: 4,
        };
        assert!(empty.edges().is_empty());
        paint_box(&mut f, empty, red, m, r).unwrap();
        let drawn: Vec<String> = rgb
            .chunks_exact(w * 3)
            .map(|row| {
                row.chunks_exact(3)
                    .map(|p| if p == red { '#' } else { '.' })
                    .collect()
            })
            .collect();
        assert_eq!(drawn, ["......", ".####.", ".#..#.", ".#####", "....#."]);
    }

    #[test]
    fn half_alpha_blends() {
        let mut rgb = vec![0u8; 3];
        let mut f = FrameMut {
            format: PixelFormat::Rgb,
            width: 1,
            height: 1,
            planes: vec![&mut rgb],
            strides: vec![3],
        };
        paint(
            &mut f,
            &[[200, 100, 0]],
            0.5,
            YuvMatrix::Bt601,
            YuvRange::Limited,
            |_| Some(0),
        )
        .unwrap();
        assert_eq!(rgb, vec![100, 50, 0]);
    }

    /// A frame of `format`, `w`×`h`, with 5 bytes of padding after each row, of varied bytes.
    fn planes(format: PixelFormat, w: usize, h: usize, seed: u32) -> (Vec<Vec<u8>>, Vec<usize>) {
        let mut x = seed;
        (0..format.n_planes())
            .map(|p| {
                let (rows, row_bytes) = format.plane_extent(p, w, h);
                let stride = row_bytes + 5;
                let data = (0..rows * stride)
                    .map(|_| {
                        x = x.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                        (x >> 16) as u8
                    })
                    .collect();
                (data, stride)
            })
            .unzip()
    }

    fn frame_mut<'a>(
        format: PixelFormat,
        w: usize,
        h: usize,
        data: &'a mut [Vec<u8>],
        strides: &[usize],
    ) -> FrameMut<'a> {
        FrameMut {
            format,
            width: w,
            height: h,
            planes: data.iter_mut().map(|p| &mut p[..]).collect(),
            strides: strides.to_vec(),
        }
    }

    #[test]
    fn painted_areas_are_had_back_exactly_in_every_format() {
        let (w, h) = (13, 9);
        let (m, r) = (YuvMatrix::Bt709, YuvRange::Limited);
        let a = |x0, y0, x1, y1| Area { x0, y0, x1, y1 };
        // Odd edges (chroma shared with pixels outside), overlaps, one past the frame, one
        // empty; then a second painting over the first.
        let first = [
            a(1, 1, 6, 4),
            a(3, 2, 9, 7),
            a(10, 6, 20, 12),
            a(4, 4, 4, 8),
        ];
        let second = [a(0, 0, 13, 9)];
        for format in PixelFormat::ALL {
            let (mut data, strides) = planes(format, w, h, 7);
            let original = data.clone();
            let mut kept = Unpainted::default();
            for areas in [&first[..], &second[..]] {
                let mut f = frame_mut(format, w, h, &mut data, &strides);
                kept.save(&f, areas).unwrap();
                for &area in areas {
                    paint_area(&mut f, area, &[[0, 255, 0]], 0.6, m, r, |_| Some(0)).unwrap();
                    paint_box(&mut f, area, [255, 0, 0], m, r).unwrap();
                }
            }
            assert_ne!(data, original, "{format:?} painted");
            assert_eq!(
                kept.bytes.len(),
                Unpainted::len_of(&kept.areas, format, w, h),
                "{format:?}"
            );
            kept.restore(&mut frame_mut(format, w, h, &mut data, &strides))
                .unwrap();
            assert_eq!(data, original, "{format:?} had back");
        }
    }

    #[test]
    fn indexed_painting_is_painting_at_alpha_one_in_every_format() {
        let (m, r) = (YuvMatrix::Bt709, YuvRange::Full);
        let palette: Vec<[u8; 3]> = (0..7u8).map(|k| [k * 30, 255 - k * 20, k * 7]).collect();
        // Odd sizes (chroma of a last half block) and a single pixel.
        for (w, h) in [(13, 9), (8, 6), (1, 1), (5, 2)] {
            let mut x = 99u32;
            // Indices in the palette, past it, and u16::MAX (a pixel left as it is).
            let index: Vec<u16> = (0..w * h)
                .map(|_| {
                    x = x.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                    match (x >> 16) % 10 {
                        8 => u16::MAX,
                        9 => 7,
                        k => k as u16 % 7,
                    }
                })
                .collect();
            for format in PixelFormat::ALL {
                // The whole index, and one shorter than the frame (the pixels it has painted).
                for (index, what) in [(&index[..], "whole"), (&index[..w * h / 2], "short")] {
                    let (original, strides) = planes(format, w, h, 11);
                    let (mut want, mut got) = (original.clone(), original.clone());
                    let f = &mut frame_mut(format, w, h, &mut want, &strides);
                    paint(f, &palette, 1.0, m, r, |i| {
                        index.get(i).map(|&k| usize::from(k))
                    })
                    .unwrap();
                    let f = &mut frame_mut(format, w, h, &mut got, &strides);
                    paint_indexed(f, &palette, m, r, index).unwrap();
                    assert_eq!(got, want, "{format:?} {w}×{h}, {what} index");
                    if !index.is_empty() {
                        assert_ne!(got, original, "{format:?} {w}×{h}, {what} index: painted");
                    }
                }
            }
        }
    }

    #[test]
    fn kept_bytes_that_do_not_fit_the_frame_are_refused_and_touch_nothing() {
        let format = PixelFormat::Nv12;
        let (mut data, strides) = planes(format, 8, 6, 3);
        let mut kept = Unpainted::default();
        let area = Area {
            x0: 2,
            y0: 2,
            x1: 6,
            y1: 5,
        };
        kept.save(&frame_mut(format, 8, 6, &mut data, &strides), &[area])
            .unwrap();
        let before = data.clone();
        // The same kept bytes for a frame of another size, and bytes cut short.
        let (mut small, small_strides) = planes(format, 4, 4, 3);
        let small_before = small.clone();
        let err = kept
            .restore(&mut frame_mut(format, 4, 4, &mut small, &small_strides))
            .unwrap_err();
        assert!(err.contains("bytes kept for 1 areas"), "{err}");
        assert_eq!(small, small_before);
        kept.bytes.pop();
        assert!(
            kept.restore(&mut frame_mut(format, 8, 6, &mut data, &strides))
                .is_err()
        );
        assert_eq!(data, before);
    }
}
