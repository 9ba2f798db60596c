// SPDX-License-Identifier: MPL-2.0
// GStreamer glue the video elements share: the formats they read, and views of mapped
// frames for the plain-Rust core.

use gst_video::prelude::*;
use gst_video::{VideoColorMatrix, VideoColorRange, VideoFormat};

use crate::core::colour::{YuvMatrix, YuvRange, YuvToRgb};
use crate::core::frame::{Frame, PixelFormat};
use crate::core::paint::FrameMut;

/// The formats the video elements read, and the core layout of each.
pub(crate) const FORMATS: [(VideoFormat, PixelFormat); 18] = [
    (VideoFormat::Rgb, PixelFormat::Rgb),
    (VideoFormat::Bgr, PixelFormat::Bgr),
    (VideoFormat::Rgbx, PixelFormat::Rgbx),
    (VideoFormat::Bgrx, PixelFormat::Bgrx),
    (VideoFormat::Xrgb, PixelFormat::Xrgb),
    (VideoFormat::Xbgr, PixelFormat::Xbgr),
    (VideoFormat::Rgba, PixelFormat::Rgba),
    (VideoFormat::Bgra, PixelFormat::Bgra),
    (VideoFormat::Argb, PixelFormat::Argb),
    (VideoFormat::Abgr, PixelFormat::Abgr),
    (VideoFormat::I420, PixelFormat::I420),
    (VideoFormat::Nv12, PixelFormat::Nv12),
    (VideoFormat::Yuy2, PixelFormat::Yuy2),
    (VideoFormat::Nv21, PixelFormat::Nv21),
    (VideoFormat::Y42b, PixelFormat::Y42b),
    (VideoFormat::Y444, PixelFormat::Y444),
    (VideoFormat::I42010le, PixelFormat::I420_10le),
    (VideoFormat::P01010le, PixelFormat::P010),
];

/// The YUV matrix and range the caps' colorimetry asks for.
pub(crate) fn colorimetry(info: &gst_video::VideoInfo) -> (YuvMatrix, YuvRange) {
    let colorimetry = info.colorimetry();
    let matrix = match colorimetry.matrix() {
        VideoColorMatrix::Bt709 | VideoColorMatrix::Smpte240m => YuvMatrix::Bt709,
        VideoColorMatrix::Bt2020 => YuvMatrix::Bt2020,
        VideoColorMatrix::Bt601 | VideoColorMatrix::Fcc => YuvMatrix::Bt601,
        // What GStreamer assumes for unlabelled video: BT.709 from HD up, BT.601 below.
        _ if info.height() >= 720 => YuvMatrix::Bt709,
        _ => YuvMatrix::Bt601,
    };
    let range = match colorimetry.range() {
        VideoColorRange::Range0_255 => YuvRange::Full,
        _ => YuvRange::Limited,
    };
    (matrix, range)
}

/// The YUV → RGB conversion the caps' colorimetry asks for.
pub(crate) fn yuv_conversion(info: &gst_video::VideoInfo) -> YuvToRgb {
    let (matrix, range) = colorimetry(info);
    YuvToRgb::new(matrix, range)
}

pub(crate) fn pixel_format(format: VideoFormat) -> Option<PixelFormat> {
    FORMATS
        .iter()
        .find(|(f, _)| *f == format)
        .map(|&(_, layout)| layout)
}

/// A core view of a mapped video frame.
pub(crate) fn core_frame<'a, T>(
    frame: &'a gst_video::VideoFrameRef<T>,
    format: PixelFormat,
    yuv: YuvToRgb,
) -> Result<Frame<'a>, crate::core::frame::PlaneError> {
    let n = frame.n_planes() as usize;
    let mut planes: [&[u8]; 3] = [&[]; 3];
    let mut strides = [0usize; 3];
    for p in 0..n.min(3) {
        planes[p] = frame.plane_data(p as u32).unwrap_or(&[]);
        strides[p] = usize::try_from(frame.plane_stride()[p]).unwrap_or(0);
    }
    Frame::new(
        format,
        frame.width() as usize,
        frame.height() as usize,
        &planes[..n.min(3)],
        &strides[..n.min(3)],
        yuv,
    )
}

/// A core view of a video frame mapped writable.
pub(crate) fn core_frame_mut<'a>(
    frame: &'a mut gst_video::VideoFrameRef<&mut gst::BufferRef>,
    format: PixelFormat,
) -> FrameMut<'a> {
    let n = frame.n_planes() as usize;
    let strides: Vec<usize> = frame.plane_stride()[..n]
        .iter()
        .map(|&s| usize::try_from(s).unwrap_or(0))
        .collect();
    let (width, height) = (frame.width() as usize, frame.height() as usize);
    let planes: Vec<&mut [u8]> = frame.planes_data_mut().into_iter().take(n).collect();
    FrameMut {
        format,
        width,
        height,
        planes,
        strides,
    }
}

/// Raw video in a format the elements read, as negotiated: enough to view a buffer's frame.
#[derive(Clone, Debug)]
pub(crate) struct RawVideo {
    pub(crate) info: gst_video::VideoInfo,
    pub(crate) format: PixelFormat,
    pub(crate) yuv: YuvToRgb,
}

impl RawVideo {
    /// The caps' video, `None` for caps that are not raw video in one of `FORMATS`.
    pub(crate) fn from_caps(caps: &gst::CapsRef) -> Option<RawVideo> {
        let info = gst_video::VideoInfo::from_caps(caps).ok()?;
        let format = pixel_format(info.format())?;
        let yuv = yuv_conversion(&info);
        Some(RawVideo { info, format, yuv })
    }

    /// `buffer`'s frame in RGB, at most `max_width` wide (0: its own width).
    pub(crate) fn rgb(
        &self,
        buffer: &gst::BufferRef,
        max_width: u32,
    ) -> Result<crate::core::snapshot::RgbImage, String> {
        let frame = gst_video::VideoFrameRef::from_buffer_ref_readable(buffer, &self.info)
            .map_err(|_| "the frame cannot be mapped".to_string())?;
        let core = core_frame(&frame, self.format, self.yuv).map_err(|e| e.to_string())?;
        Ok(crate::core::snapshot::RgbImage::from_frame(
            &core, max_width,
        ))
    }

    /// Writes back into `buffer` the bytes `meta` kept of it before it was painted; refused,
    /// the buffer untouched, when the meta is of another frame or its bytes do not fit.
    pub(crate) fn unpaint(
        &self,
        buffer: &mut gst::BufferRef,
        meta: &crate::meta::UnpaintedMeta,
    ) -> Result<(), String> {
        let (w, h, f) = (
            self.info.width(),
            self.info.height(),
            self.info.format().to_str(),
        );
        if (meta.width, meta.height, meta.format.as_str()) != (w, h, f.as_str()) {
            return Err(format!(
                "the pixels were kept of a {}×{} {} frame, this one is {w}×{h} {f}",
                meta.width, meta.height, meta.format
            ));
        }
        let mut frame = gst_video::VideoFrameRef::from_buffer_ref_writable(buffer, &self.info)
            .map_err(|_| "the frame cannot be mapped for writing".to_string())?;
        meta.unpainted
            .restore(&mut core_frame_mut(&mut frame, self.format))
    }
}
