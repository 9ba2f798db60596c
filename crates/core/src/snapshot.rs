// SPDX-License-Identifier: MPL-2.0
// Snapshots of events: a frame as RGB, scaled down to a width bound by nearest sampling (a
// snapshot is for a person to look at, not to measure), the regions outlined, JPEG-encoded with
// the `image` crate, and written so that a reader never sees half a file.

use std::io::Write;
use std::path::Path;

use crate::events::Rect;
use crate::frame::Frame;

/// JPEG quality of snapshots: the regions' edges stay sharp at a few hundred KB for 1080p.
pub const JPEG_QUALITY: u8 = 85;

/// The outline of regions: 2 pixels of red, seen on most scenes.
const OUTLINE: [u8; 3] = [255, 32, 32];
const OUTLINE_WIDTH: u32 = 2;

/// An RGB image, rows packed.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<u8>,
}

impl RgbImage {
    /// `frame` in RGB, at most `max_width` wide (0: its own width), its aspect kept.
    pub fn from_frame(frame: &Frame, max_width: u32) -> RgbImage {
        let (fw, fh) = (frame.width() as u32, frame.height() as u32);
        let width = if max_width == 0 {
            fw
        } else {
            fw.min(max_width)
        }
        .max(1);
        let height = ((u64::from(fh) * u64::from(width)).div_ceil(u64::from(fw.max(1))) as u32)
            .clamp(1, fh.max(1));
        let mut pixels = Vec::with_capacity(width as usize * height as usize * 3);
        for y in 0..height {
            let sy = (u64::from(y) * u64::from(fh) / u64::from(height)) as usize;
            for x in 0..width {
                let sx = (u64::from(x) * u64::from(fw) / u64::from(width)) as usize;
                pixels.extend_from_slice(&frame.rgb_at(sx, sy));
            }
        }
        RgbImage {
            width,
            height,
            pixels,
        }
    }

    /// Outlines `regions`, given in the pixels of a frame `frame_width` wide.
    pub fn outline(&mut self, regions: &[Rect], frame_width: u32) {
        let scale = f64::from(self.width) / f64::from(frame_width.max(1));
        for r in regions {
            let at = |v: u32| (f64::from(v) * scale) as u32;
            let (x0, y0) = (at(r.x), at(r.y));
            let x1 = at(r.x.saturating_add(r.width)).max(x0 + 1).min(self.width);
            let y1 = at(r.y.saturating_add(r.height))
                .max(y0 + 1)
                .min(self.height);
            if x0 >= self.width || y0 >= self.height {
                continue;
            }
            for y in y0..y1 {
                for x in x0..x1 {
                    let edge = x < x0 + OUTLINE_WIDTH
                        || x + OUTLINE_WIDTH >= x1
                        || y < y0 + OUTLINE_WIDTH
                        || y + OUTLINE_WIDTH >= y1;
                    if edge {
                        let i = (y as usize * self.width as usize + x as usize) * 3;
                        self.pixels[i..i + 3].copy_from_slice(&OUTLINE);
                    }
                }
            }
        }
    }

    /// The image as a JPEG of `quality` (1–100).
    pub fn to_jpeg(&self, quality: u8) -> Result<Vec<u8>, String> {
        let mut out = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality)
            .encode(
                &self.pixels,
                self.width,
                self.height,
                image::ExtendedColorType::Rgb8,
            )
            .map_err(|e| e.to_string())?;
        Ok(out)
    }
}

/// Writes `bytes` to `path` through a temporary file beside it and a rename: a reader sees the
/// previous file or the new one, whole.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    let result = std::fs::File::create(&tmp)
        .and_then(|mut f| f.write_all(bytes))
        .and_then(|_| std::fs::rename(&tmp, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::colour::{YuvMatrix, YuvRange, YuvToRgb};
    use crate::frame::PixelFormat;

    #[test]
    fn a_frame_scaled_outlined_and_encoded() {
        let (w, h) = (64usize, 32usize);
        let mut rgb = vec![0u8; w * h * 3];
        for p in rgb.chunks_exact_mut(3) {
            p.copy_from_slice(&[20, 40, 200]);
        }
        let frame = Frame::new(
            PixelFormat::Rgb,
            w,
            h,
            &[&rgb],
            &[w * 3],
            YuvToRgb::new(YuvMatrix::Bt601, YuvRange::Limited),
        )
        .unwrap();
        let mut image = RgbImage::from_frame(&frame, 32);
        assert_eq!((image.width, image.height), (32, 16));
        assert_eq!(&image.pixels[..3], &[20, 40, 200]);
        image.outline(
            &[Rect {
                x: 8,
                y: 8,
                width: 32,
                height: 16,
            }],
            64,
        );
        let px = |x: usize, y: usize| &image.pixels[(y * 32 + x) * 3..(y * 32 + x) * 3 + 3];
        assert_eq!(px(4, 4), &OUTLINE, "the box's corner");
        assert_eq!(px(10, 8), &[20, 40, 200], "inside the box");
        assert_eq!(px(2, 2), &[20, 40, 200], "outside it");
        let jpeg = image.to_jpeg(JPEG_QUALITY).unwrap();
        let decoded = image::load_from_memory(&jpeg).unwrap().to_rgb8();
        assert_eq!(decoded.dimensions(), (32, 16));
        let p = decoded.get_pixel(10, 9).0;
        assert!(p[2] > 150 && p[0] < 80, "{p:?}");
    }
}
