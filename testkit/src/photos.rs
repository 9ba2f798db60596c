// SPDX-License-Identifier: MPL-2.0
// Real photographs for the test worlds: OpenCV's sample images, as Debian's `opencv-doc`
// package installs them (`scripts/setup` does). Saturated random colours flatter colour
// histograms; photographs have the smooth, crowded, overlapping colours of real footage.

use std::fmt;
use std::path::{Path, PathBuf};

/// Where Debian's `opencv-doc` puts OpenCV's sample images.
pub const DEFAULT_DIR: &str = "/usr/share/doc/opencv-doc/examples/data";
/// Set to another folder holding the same files to use those instead.
pub const DIR_VARIABLE: &str = "NOVELTY_PHOTOS";

/// The photographs hung on the walls of the photographic room: OpenCV's sample photographs,
/// grey ones and the pairs of near-identical shots (stereo pairs, two exposures, an edited
/// copy) among them, as a building has look-alike places.
pub const WALL_PHOTOS: [&str; 41] = [
    "baboon.jpg",
    "fruits.jpg",
    "building.jpg",
    "home.jpg",
    "orange.jpg",
    "apple.jpg",
    "starry_night.jpg",
    "squirrel_cls.jpg",
    "aero1.jpg",
    "aero3.jpg",
    "board.jpg",
    "stuff.jpg",
    "leuvenA.jpg",
    "leuvenB.jpg",
    "graf1.png",
    "graf3.png",
    "rubberwhale1.png",
    "rubberwhale2.png",
    "chicky_512.png",
    "pca_test1.jpg",
    "left.jpg",
    "right.jpg",
    "aloeL.jpg",
    "aloeR.jpg",
    "ela_original.jpg",
    "ela_modified.jpg",
    "Blender_Suzanne1.jpg",
    "Blender_Suzanne2.jpg",
    "licenseplate_motion.jpg",
    "text_defocus.jpg",
    "text_motion.jpg",
    "sudoku.png",
    "blox.jpg",
    "basketball1.png",
    "basketball2.png",
    "box.png",
    "box_in_scene.png",
    "left01.jpg",
    "left02.jpg",
    "right01.jpg",
    "right02.jpg",
];

/// Colour photographs that are never on the walls: the new objects are cut from these.
pub const OBJECT_PHOTOS: [&str; 4] = [
    "smarties.png",
    "HappyFish.jpg",
    "butterfly.jpg",
    "messi5.jpg",
];

/// Why a photograph could not be read.
#[derive(Debug)]
pub struct PhotoError {
    pub path: PathBuf,
    pub reason: String,
}

impl fmt::Display for PhotoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: {} (the photographic test world needs OpenCV's sample images: install \
             Debian's opencv-doc, as scripts/setup does, or set {DIR_VARIABLE} to a folder \
             holding them)",
            self.path.display(),
            self.reason
        )
    }
}

impl std::error::Error for PhotoError {}

/// The folder the photographs are read from.
pub fn dir() -> PathBuf {
    std::env::var_os(DIR_VARIABLE)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(DEFAULT_DIR))
}

/// An RGB picture, row-major, 3 bytes a pixel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Picture {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

impl Picture {
    /// The photograph `name` from `dir()`.
    pub fn load(name: &str) -> Result<Picture, PhotoError> {
        Self::load_path(&dir().join(name))
    }

    pub fn load_path(path: &Path) -> Result<Picture, PhotoError> {
        let img = image::open(path).map_err(|e| PhotoError {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        let rgb = img.to_rgb8();
        Ok(Picture {
            width: rgb.width() as usize,
            height: rgb.height() as usize,
            rgb: rgb.into_raw(),
        })
    }

    /// The part of the picture from (x0, y0) to (x1, y1), as fractions of its size.
    pub fn crop(&self, x0: f64, y0: f64, x1: f64, y1: f64) -> Picture {
        let px = |f: f64, n: usize| ((f.clamp(0.0, 1.0) * n as f64).round() as usize).min(n);
        let (ax, bx) = (
            px(x0, self.width),
            px(x1, self.width).max(px(x0, self.width) + 1),
        );
        let (ay, by) = (
            px(y0, self.height),
            px(y1, self.height).max(px(y0, self.height) + 1),
        );
        let (bx, by) = (bx.min(self.width), by.min(self.height));
        let mut rgb = Vec::with_capacity((bx - ax) * (by - ay) * 3);
        for y in ay..by {
            rgb.extend_from_slice(&self.rgb[(y * self.width + ax) * 3..(y * self.width + bx) * 3]);
        }
        Picture {
            width: bx - ax,
            height: by - ay,
            rgb,
        }
    }

    /// The picture resampled to `width`×`height` (a triangle filter, as a camera's optics blur).
    pub fn resized(&self, width: usize, height: usize) -> Picture {
        let src =
            image::RgbImage::from_raw(self.width as u32, self.height as u32, self.rgb.clone())
                .expect("a whole picture");
        let out = image::imageops::resize(
            &src,
            width.max(1) as u32,
            height.max(1) as u32,
            image::imageops::FilterType::Triangle,
        );
        Picture {
            width: out.width() as usize,
            height: out.height() as usize,
            rgb: out.into_raw(),
        }
    }

    /// Writes the picture as a PNG file.
    pub fn save_png(&self, path: &Path) -> Result<(), String> {
        image::save_buffer(
            path,
            &self.rgb,
            self.width as u32,
            self.height as u32,
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| format!("{}: {e}", path.display()))
    }

    /// The colour at (u, v), fractions of the width and height, interpolated bilinearly.
    pub fn at(&self, u: f64, v: f64) -> [u8; 3] {
        let fx = (u * self.width as f64 - 0.5).clamp(0.0, (self.width - 1) as f64);
        let fy = (v * self.height as f64 - 0.5).clamp(0.0, (self.height - 1) as f64);
        let (x0, y0) = (fx as usize, fy as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (tx, ty) = (fx - x0 as f64, fy - y0 as f64);
        let p = |x: usize, y: usize, c: usize| f64::from(self.rgb[(y * self.width + x) * 3 + c]);
        std::array::from_fn(|c| {
            let top = p(x0, y0, c) * (1.0 - tx) + p(x1, y0, c) * tx;
            let bottom = p(x0, y1, c) * (1.0 - tx) + p(x1, y1, c) * tx;
            (top * (1.0 - ty) + bottom * ty).round() as u8
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checker() -> Picture {
        Picture {
            width: 2,
            height: 2,
            rgb: vec![0, 0, 0, 200, 200, 200, 200, 200, 200, 0, 0, 0],
        }
    }

    #[test]
    fn bilinear_sampling_meets_the_pixels_at_their_centres() {
        let p = checker();
        assert_eq!(p.at(0.25, 0.25), [0, 0, 0]);
        assert_eq!(p.at(0.75, 0.25), [200, 200, 200]);
        assert_eq!(p.at(0.5, 0.25), [100, 100, 100]);
    }

    #[test]
    fn a_crop_keeps_the_pixels_it_covers() {
        let p = checker();
        let c = p.crop(0.5, 0.0, 1.0, 0.5);
        assert_eq!((c.width, c.height), (1, 1));
        assert_eq!(c.rgb, vec![200, 200, 200]);
    }

    #[test]
    fn a_missing_photograph_names_the_file_and_the_package() {
        let err = Picture::load_path(Path::new("/nonexistent/none.jpg")).unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains("/nonexistent/none.jpg") && text.contains("opencv-doc"),
            "{text}"
        );
    }
}
