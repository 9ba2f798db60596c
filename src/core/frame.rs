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
}

impl PixelFormat {
    pub const ALL: [PixelFormat; 13] = [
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
            I420 | Nv12 | Yuy2 => return None,
        })
    }

    pub fn is_yuv(self) -> bool {
        self.packed_rgb().is_none()
    }

    pub fn n_planes(self) -> usize {
        match self {
            PixelFormat::I420 => 3,
            PixelFormat::Nv12 => 2,
            _ => 1,
        }
    }

    /// Rows and bytes per row that plane `plane` needs for a `width`×`height` frame.
    pub fn plane_extent(self, plane: usize, width: usize, height: usize) -> (usize, usize) {
        let half_w = width.div_ceil(2);
        let half_h = height.div_ceil(2);
        match (self, plane) {
            (PixelFormat::I420, 0) | (PixelFormat::Nv12, 0) => (height, width),
            (PixelFormat::I420, _) => (half_h, half_w),
            (PixelFormat::Nv12, _) => (half_h, 2 * half_w),
            (PixelFormat::Yuy2, _) => (height, 4 * half_w),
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
        let (luma, u, v) = match self.format {
            PixelFormat::I420 => (
                self.row(0, y)[x],
                self.row(1, y / 2)[x / 2],
                self.row(2, y / 2)[x / 2],
            ),
            PixelFormat::Nv12 => {
                let uv = self.row(1, y / 2);
                (self.row(0, y)[x], uv[x / 2 * 2], uv[x / 2 * 2 + 1])
            }
            _ => {
                let row = self.row(0, y);
                (row[2 * x], row[x / 2 * 4 + 1], row[x / 2 * 4 + 3])
            }
        };
        self.yuv.convert(luma, u, v)
    }
}
