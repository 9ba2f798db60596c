// SPDX-License-Identifier: MPL-2.0
// A video frame as the core reads it: the pixel layouts it knows, and a borrowed frame whose
// planes were checked to hold every row it needs, so that no reading goes out of bounds
// whatever a caller passes.

use std::fmt;

use crate::colour::YuvToRgb;

/// The pixel layouts the histogram code reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PixelFormat {
    Rgb,
    Bgr,
    Rgbx,
    Bgrx,
    Xrgb,
    Xbgr,
    Rgba,
    Bgra,
    Argb,
    Abgr,
    I420,
    Nv12,
    Yuy2,
    /// NV12 with V before U in the chroma pairs.
    Nv21,
    /// Planar 4:2:2: chroma planes of half the width, every row.
    Y42b,
    /// Planar 4:4:4.
    Y444,
    /// I420 with 10-bit samples in the low bits of little-endian u16 (`sample_10le`).
    I420_10le,
    /// NV12 with 10-bit samples in the high bits of little-endian u16 (`sample_p010`).
    P010,
}

/// The 8-bit sample the histogram reads of an I420_10LE one (10 bits in the low bits of a
/// little-endian u16): its top 8 bits, 255 for a value beyond 10 bits.
#[inline(always)]
pub fn sample_10le(lo: u8, hi: u8) -> u8 {
    (u16::from_le_bytes([lo, hi]) >> 2).min(255) as u8
}

/// The 8-bit sample the histogram reads of a P010 one (10 bits in the high bits of a
/// little-endian u16): its high byte, the top 8 bits.
#[inline(always)]
pub fn sample_p010(_lo: u8, hi: u8) -> u8 {
    hi
}

impl PixelFormat {
    pub const ALL: [PixelFormat; 18] = [
        PixelFormat::Rgb,
        PixelFormat::Bgr,
        PixelFormat::Rgbx,
        PixelFormat::Bgrx,
        PixelFormat::Xrgb,
        PixelFormat::Xbgr,
        PixelFormat::Rgba,
        PixelFormat::Bgra,
        PixelFormat::Argb,
        PixelFormat::Abgr,
        PixelFormat::I420,
        PixelFormat::Nv12,
        PixelFormat::Yuy2,
        PixelFormat::Nv21,
        PixelFormat::Y42b,
        PixelFormat::Y444,
        PixelFormat::I420_10le,
        PixelFormat::P010,
    ];

    /// For packed RGB layouts: bytes per pixel and the offsets of R, G and B.
    pub fn packed_rgb(self) -> Option<(usize, [usize; 3])> {
        use PixelFormat::*;
        Some(match self {
            Rgb => (3, [0, 1, 2]),
            Bgr => (3, [2, 1, 0]),
            Rgbx | Rgba => (4, [0, 1, 2]),
            Bgrx | Bgra => (4, [2, 1, 0]),
            Xrgb | Argb => (4, [1, 2, 3]),
            Xbgr | Abgr => (4, [3, 2, 1]),
            I420 | Nv12 | Yuy2 | Nv21 | Y42b | Y444 | I420_10le | P010 => return None,
        })
    }

    pub fn is_yuv(self) -> bool {
        self.packed_rgb().is_none()
    }

    /// Where a YUV layout keeps its samples; `None` for packed RGB.
    pub fn yuv_layout(self) -> Option<YuvLayout> {
        use PixelFormat::*;
        use SampleDepth::*;
        let l = |sx, sy, chroma, depth| {
            Some(YuvLayout {
                sx,
                sy,
                chroma,
                depth,
            })
        };
        let (uv, vu) = (
            ChromaPlacement::Pairs { u_first: true },
            ChromaPlacement::Pairs { u_first: false },
        );
        match self {
            I420 => l(1, 1, ChromaPlacement::Planar, Eight),
            Nv12 => l(1, 1, uv, Eight),
            Nv21 => l(1, 1, vu, Eight),
            Y42b => l(1, 0, ChromaPlacement::Planar, Eight),
            Y444 => l(0, 0, ChromaPlacement::Planar, Eight),
            I420_10le => l(1, 1, ChromaPlacement::Planar, Low10),
            P010 => l(1, 1, uv, High10),
            Yuy2 => l(1, 0, ChromaPlacement::Packed, Eight),
            _ => None,
        }
    }

    pub fn n_planes(self) -> usize {
        match self.yuv_layout().map(|l| l.chroma) {
            Some(ChromaPlacement::Planar) => 3,
            Some(ChromaPlacement::Pairs { .. }) => 2,
            _ => 1,
        }
    }

    /// Rows and bytes per row that plane `plane` needs for a `width`×`height` frame.
    pub fn plane_extent(self, plane: usize, width: usize, height: usize) -> (usize, usize) {
        let Some(l) = self.yuv_layout() else {
            return (height, width * self.packed_rgb().map_or(0, |(bpp, _)| bpp));
        };
        let bytes = l.depth.bytes();
        let chroma_w = width.div_ceil(1 << l.sx);
        match (l.chroma, plane) {
            // Y0 U Y1 V: four bytes for every two pixels.
            (ChromaPlacement::Packed, _) => (height, 4 * chroma_w),
            (_, 0) => (height, width * bytes),
            (chroma, _) => {
                let pairs = if chroma == ChromaPlacement::Planar {
                    1
                } else {
                    2
                };
                (height.div_ceil(1 << l.sy), chroma_w * bytes * pairs)
            }
        }
    }
}

/// Where a YUV layout keeps its samples: the one definition that the histogram's readers, the
/// references and the painter share.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct YuvLayout {
    /// Chroma subsampling, log2, horizontally (1 for 4:2:x) and vertically (1 for 4:2:0):
    /// pixel (x, y) takes the chroma sample (x >> sx, y >> sy).
    pub sx: u32,
    pub sy: u32,
    pub chroma: ChromaPlacement,
    pub depth: SampleDepth,
}

/// Where a YUV layout's chroma is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChromaPlacement {
    /// U in plane 1, V in plane 2.
    Planar,
    /// U, V pairs in plane 1 (V, U without `u_first`).
    Pairs { u_first: bool },
    /// YUY2: Y0 U Y1 V in plane 0, luma every other sample.
    Packed,
}

/// How wide a YUV layout's samples are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleDepth {
    Eight,
    /// 10 bits in the low bits of a little-endian u16 (I420_10LE).
    Low10,
    /// 10 bits in the high bits of a little-endian u16 (P010).
    High10,
}

impl SampleDepth {
    pub fn bytes(self) -> usize {
        match self {
            SampleDepth::Eight => 1,
            SampleDepth::Low10 | SampleDepth::High10 => 2,
        }
    }

    /// The 8-bit sample the histogram reads of the one `s` starts with.
    #[inline(always)]
    pub fn read(self, s: &[u8]) -> u8 {
        match self {
            SampleDepth::Eight => s[0],
            SampleDepth::Low10 => sample_10le(s[0], s[1]),
            SampleDepth::High10 => sample_p010(s[0], s[1]),
        }
    }
}

/// Why a frame's planes were refused.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PlaneError {
    EmptyFrame,
    Plane {
        plane: usize,
        needed: usize,
        got: usize,
    },
    Stride {
        plane: usize,
        stride: usize,
        row_bytes: usize,
    },
}

impl fmt::Display for PlaneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlaneError::EmptyFrame => write!(f, "the frame has no pixels"),
            PlaneError::Plane { plane, needed, got } => write!(
                f,
                "plane {plane} holds {got} bytes, the frame needs {needed}"
            ),
            PlaneError::Stride {
                plane,
                stride,
                row_bytes,
            } => write!(
                f,
                "plane {plane} has stride {stride}, less than a row's {row_bytes} bytes"
            ),
        }
    }
}

impl std::error::Error for PlaneError {}

/// A borrowed video frame: its layout, planes and strides.
#[derive(Clone, Copy, Debug)]
pub struct Frame<'a> {
    format: PixelFormat,
    width: usize,
    height: usize,
    planes: [&'a [u8]; 3],
    strides: [usize; 3],
    yuv: YuvToRgb,
}

impl<'a> Frame<'a> {
    /// Checks that every plane holds the rows the frame needs, so that reading never goes out
    /// of bounds whatever the caller passes.
    pub fn new(
        format: PixelFormat,
        width: usize,
        height: usize,
        planes: &[&'a [u8]],
        strides: &[usize],
        yuv: YuvToRgb,
    ) -> Result<Self, PlaneError> {
        if width == 0 || height == 0 {
            return Err(PlaneError::EmptyFrame);
        }
        let mut p = [&[][..]; 3];
        let mut s = [0; 3];
        for plane in 0..format.n_planes() {
            let data = planes.get(plane).copied().unwrap_or(&[]);
            let stride = strides.get(plane).copied().unwrap_or(0);
            let (rows, row_bytes) = format.plane_extent(plane, width, height);
            if stride < row_bytes {
                return Err(PlaneError::Stride {
                    plane,
                    stride,
                    row_bytes,
                });
            }
            let needed = (rows - 1) * stride + row_bytes;
            if data.len() < needed {
                return Err(PlaneError::Plane {
                    plane,
                    needed,
                    got: data.len(),
                });
            }
            p[plane] = data;
            s[plane] = stride;
        }
        Ok(Frame {
            format,
            width,
            height,
            planes: p,
            strides: s,
            yuv,
        })
    }

    pub fn format(&self) -> PixelFormat {
        self.format
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn yuv(&self) -> &YuvToRgb {
        &self.yuv
    }

    /// Row `y` of plane `plane`, exactly the bytes the frame uses.
    #[inline]
    pub fn row(&self, plane: usize, y: usize) -> &'a [u8] {
        let (_, row_bytes) = self.format.plane_extent(plane, self.width, self.height);
        let start = y * self.strides[plane];
        &self.planes[plane][start..start + row_bytes]
    }

    /// Columns `x0..x1` (within the frame) as a frame of their own, the first column moved
    /// left to where a chroma sample starts (an even x in 4:2:x); returns that column too.
    /// Pixel (x, y) of the result is pixel (first + x, y) of the frame, the same samples.
    pub fn columns(&self, x0: usize, x1: usize) -> (usize, Frame<'a>) {
        let x1 = x1.clamp(1, self.width);
        let layout = self.format.yuv_layout();
        let align = layout.map_or(1, |l| 1 << l.sx);
        let first = x0.min(x1 - 1) / align * align;
        let mut planes = self.planes;
        for (plane, data) in planes.iter_mut().enumerate().take(self.format.n_planes()) {
            // The bytes of a row of `first` pixels in this plane: `first` starts a chroma
            // sample, so none is shared with the crop.
            *data = &data[self.format.plane_extent(plane, first, self.height).1..];
        }
        let crop = Frame {
            width: x1 - first,
            planes,
            ..*self
        };
        // Each plane's rows end where the frame's end, or before: every row still fits.
        (first, crop.checked())
    }

    /// A crop, checked as `new` checks a frame where debug assertions are on.
    fn checked(self) -> Self {
        debug_assert!(
            Frame::new(
                self.format,
                self.width,
                self.height,
                &self.planes,
                &self.strides,
                self.yuv
            )
            .is_ok()
        );
        self
    }

    /// Rows `y0..y1` (within the frame) as a frame of their own, the first row moved up to
    /// where a chroma sample starts (an even y in 4:2:0); returns that row too.
    pub fn rows(&self, y0: usize, y1: usize) -> (usize, Frame<'a>) {
        let y1 = y1.clamp(1, self.height);
        let align = self.format.yuv_layout().map_or(1, |l| 1 << l.sy);
        let first = y0.min(y1 - 1) / align * align;
        let mut planes = self.planes;
        for (plane, data) in planes.iter_mut().enumerate().take(self.format.n_planes()) {
            // `first` starts a chroma sample, so its rows of this plane are whole.
            let rows = self.format.plane_extent(plane, self.width, first).0;
            *data = &data[rows * self.strides[plane]..];
        }
        let crop = Frame {
            height: y1 - first,
            planes,
            ..*self
        };
        (first, crop.checked())
    }

    /// The pixels `xs` × `ys` (within the frame, not empty) as a frame of their own, moved to
    /// where chroma samples start as `columns` and `rows` do.
    pub fn crop(&self, xs: std::ops::Range<usize>, ys: std::ops::Range<usize>) -> Frame<'a> {
        self.columns(xs.start, xs.end).1.rows(ys.start, ys.end).1
    }

    /// The RGB value of pixel (x, y), unblurred. Slow; for references and tests.
    pub fn rgb_at(&self, x: usize, y: usize) -> [u8; 3] {
        if let Some((bpp, [r, g, b])) = self.format.packed_rgb() {
            let row = self.row(0, y);
            let p = &row[x * bpp..];
            return [p[r], p[g], p[b]];
        }
        let (luma, u, v) = self.yuv_at(x, y);
        self.yuv.convert(luma, u, v)
    }

    /// The Y, U and V of pixel (x, y) of a YUV frame, as 8-bit samples (10-bit ones by
    /// `sample_10le` and `sample_p010`). Slow; for references, tests and sparse reads.
    pub fn yuv_at(&self, x: usize, y: usize) -> (u8, u8, u8) {
        let l = self.format.yuv_layout().expect("yuv_at of a YUV frame");
        let (bytes, row) = (l.depth.bytes(), self.row(0, y));
        let read = |row: &[u8], i: usize| l.depth.read(&row[i * bytes..]);
        let (cx, cy) = (x >> l.sx, y >> l.sy);
        match l.chroma {
            ChromaPlacement::Packed => (row[2 * x], row[4 * cx + 1], row[4 * cx + 3]),
            ChromaPlacement::Planar => (
                read(row, x),
                read(self.row(1, cy), cx),
                read(self.row(2, cy), cx),
            ),
            ChromaPlacement::Pairs { u_first } => {
                let pairs = self.row(1, cy);
                let (a, b) = (read(pairs, 2 * cx), read(pairs, 2 * cx + 1));
                let (u, v) = if u_first { (a, b) } else { (b, a) };
                (read(row, x), u, v)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The planes and strides of a `w`×`h` frame of `format`, each row padded by `pad` bytes,
    /// its bytes a pattern of `seed`.
    fn planes_of(
        format: PixelFormat,
        w: usize,
        h: usize,
        pad: usize,
        seed: usize,
    ) -> (Vec<Vec<u8>>, Vec<usize>) {
        let planes = (0..format.n_planes())
            .map(|p| {
                let (rows, bytes) = format.plane_extent(p, w, h);
                (0..rows * (bytes + pad))
                    .map(|i| (i * seed + p * 101) as u8)
                    .collect()
            })
            .collect();
        let strides = (0..format.n_planes())
            .map(|p| format.plane_extent(p, w, h).1 + pad)
            .collect();
        (planes, strides)
    }

    #[test]
    fn crops_of_a_frame_read_its_samples() {
        let (w, h) = (9, 7);
        for format in PixelFormat::ALL {
            let (planes, strides) = planes_of(format, w, h, 5, 53);
            let views: Vec<&[u8]> = planes.iter().map(Vec::as_slice).collect();
            let frame = Frame::new(format, w, h, &views, &strides, YuvToRgb::default()).unwrap();
            for y0 in 0..h {
                for y1 in y0 + 1..=h {
                    let (top, rows) = frame.rows(y0, y1);
                    let align = format.yuv_layout().map_or(1, |l| 1 << l.sy);
                    assert!(top <= y0 && y0 - top < align && top.is_multiple_of(align));
                    assert_eq!(rows.height(), y1 - top);
                    let (left, _) = frame.columns(2, 8);
                    let crop = frame.crop(2..8, y0..y1);
                    for y in 0..crop.height() {
                        for x in 0..crop.width() {
                            assert_eq!(
                                crop.rgb_at(x, y),
                                frame.rgb_at(left + x, top + y),
                                "{format:?} rows {y0}..{y1}, pixel ({x}, {y})"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn columns_of_a_frame_read_its_samples() {
        // Odd sizes, so that chroma rounds up at the right edge, and padded strides.
        let (w, h) = (13, 5);
        for format in PixelFormat::ALL {
            let (planes, strides) = planes_of(format, w, h, 3, 37);
            let views: Vec<&[u8]> = planes.iter().map(Vec::as_slice).collect();
            let frame = Frame::new(format, w, h, &views, &strides, YuvToRgb::default()).unwrap();
            for x0 in 0..w {
                for x1 in x0 + 1..=w {
                    let (first, crop) = frame.columns(x0, x1);
                    let align = format.yuv_layout().map_or(1, |l| 1 << l.sx);
                    assert!(first <= x0 && x0 - first < align && first.is_multiple_of(align));
                    assert_eq!(crop.width(), x1 - first, "{format:?} {x0}..{x1}");
                    for y in 0..h {
                        for x in 0..crop.width() {
                            assert_eq!(
                                crop.rgb_at(x, y),
                                frame.rgb_at(first + x, y),
                                "{format:?} columns {x0}..{x1}, pixel ({x}, {y})"
                            );
                        }
                    }
                }
            }
        }
    }
}
