// SPDX-License-Identifier: MPL-2.0
// A video frame as the core reads it: the pixel layouts it knows, and a borrowed frame whose
// planes were checked to hold every row it needs, so that no reading goes out of bounds
// whatever a caller passes.

use std::fmt;

use crate::core::colour::YuvToRgb;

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

    pub fn n_planes(self) -> usize {
        use PixelFormat::*;
        match self {
            I420 | Y42b | Y444 | I420_10le => 3,
            Nv12 | Nv21 | P010 => 2,
            _ => 1,
        }
    }

    /// Rows and bytes per row that plane `plane` needs for a `width`×`height` frame.
    pub fn plane_extent(self, plane: usize, width: usize, height: usize) -> (usize, usize) {
        use PixelFormat::*;
        let half_w = width.div_ceil(2);
        let half_h = height.div_ceil(2);
        match (self, plane) {
            (I420 | Nv12 | Nv21 | Y42b | Y444, 0) => (height, width),
            (I420_10le | P010, 0) => (height, 2 * width),
            (I420, _) => (half_h, half_w),
            (Nv12 | Nv21, _) => (half_h, 2 * half_w),
            (Y42b, _) => (height, half_w),
            (Y444, _) => (height, width),
            (I420_10le, _) => (half_h, 2 * half_w),
            (P010, _) => (half_h, 4 * half_w),
            (Yuy2, _) => (height, 4 * half_w),
            (f, _) => (height, width * f.packed_rgb().map_or(0, |(bpp, _)| bpp)),
        }
    }
}

/// Why a frame's planes were refused.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FrameError {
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

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FrameError::EmptyFrame => write!(f, "the frame has no pixels"),
            FrameError::Plane { plane, needed, got } => write!(
                f,
                "plane {plane} holds {got} bytes, the frame needs {needed}"
            ),
            FrameError::Stride {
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

impl std::error::Error for FrameError {}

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
    ) -> Result<Self, FrameError> {
        if width == 0 || height == 0 {
            return Err(FrameError::EmptyFrame);
        }
        let mut p = [&[][..]; 3];
        let mut s = [0; 3];
        for plane in 0..format.n_planes() {
            let data = planes.get(plane).copied().unwrap_or(&[]);
            let stride = strides.get(plane).copied().unwrap_or(0);
            let (rows, row_bytes) = format.plane_extent(plane, width, height);
            if stride < row_bytes {
                return Err(FrameError::Stride {
                    plane,
                    stride,
                    row_bytes,
                });
            }
            let needed = (rows - 1) * stride + row_bytes;
            if data.len() < needed {
                return Err(FrameError::Plane {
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
        use PixelFormat::*;
        let wide = |row: &[u8], i: usize, f: fn(u8, u8) -> u8| f(row[2 * i], row[2 * i + 1]);
        match self.format {
            I420 => (
                self.row(0, y)[x],
                self.row(1, y / 2)[x / 2],
                self.row(2, y / 2)[x / 2],
            ),
            Nv12 | Nv21 => {
                let uv = self.row(1, y / 2);
                let (a, b) = (uv[x / 2 * 2], uv[x / 2 * 2 + 1]);
                let (u, v) = if self.format == Nv12 { (a, b) } else { (b, a) };
                (self.row(0, y)[x], u, v)
            }
            Y42b => (
                self.row(0, y)[x],
                self.row(1, y)[x / 2],
                self.row(2, y)[x / 2],
            ),
            Y444 => (self.row(0, y)[x], self.row(1, y)[x], self.row(2, y)[x]),
            I420_10le => (
                wide(self.row(0, y), x, sample_10le),
                wide(self.row(1, y / 2), x / 2, sample_10le),
                wide(self.row(2, y / 2), x / 2, sample_10le),
            ),
            P010 => {
                let uv = self.row(1, y / 2);
                (
                    wide(self.row(0, y), x, sample_p010),
                    wide(uv, x / 2 * 2, sample_p010),
                    wide(uv, x / 2 * 2 + 1, sample_p010),
                )
            }
            _ => {
                let row = self.row(0, y);
                (row[2 * x], row[x / 2 * 4 + 1], row[x / 2 * 4 + 3])
            }
        }
    }
}
