// SPDX-License-Identifier: MPL-2.0
// Masks against an object's true pixels: the figures of a mask (pixel F1, and per frame how
// much of the object it covers and how much of it lies on the object), and a still of a frame
// beside its masks.

use crate::photos::Picture;
use crate::site::Pass;

/// Pixels of masks against the objects' true pixels, summed over frames.
#[derive(Clone, Copy, Debug, Default)]
pub struct MaskFigures {
    pub on_object: u64,
    pub off_object: u64,
    pub missed: u64,
    /// Frames with a mask, and of them those with at least 70 % of their pixels on the object;
    /// frames with a mask that show the object, and of them those covering at least 10 % of it.
    pub frames: usize,
    pub precise: usize,
    pub showing: usize,
    pub covering: usize,
}

impl MaskFigures {
    /// Adds one frame: `mask` a white-on-black mask of `bpp`-byte pixels (its first byte above
    /// half is in it) against `truth`, the object's pixels.
    pub fn add(&mut self, mask: &[u8], bpp: usize, truth: &[bool]) {
        // A frame of another size or with padded rows would be read wrongly, not refused.
        assert!(
            mask.len().abs_diff(truth.len() * bpp) < bpp,
            "a mask of {} bytes for {} pixels of {bpp} bytes",
            mask.len(),
            truth.len()
        );
        let (mut on, mut off, mut missed) = (0u64, 0u64, 0u64);
        for (i, &t) in truth.iter().enumerate() {
            match (mask[i * bpp] > 127, t) {
                (true, true) => on += 1,
                (true, false) => off += 1,
                (false, true) => missed += 1,
                (false, false) => {}
            }
        }
        self.on_object += on;
        self.off_object += off;
        self.missed += missed;
        if on + off > 0 {
            self.frames += 1;
            self.precise += usize::from(on * 10 >= 7 * (on + off));
            if on + missed > 0 {
                self.showing += 1;
                self.covering += usize::from(on * 10 >= on + missed);
            }
        }
    }

    pub fn merge(&mut self, other: &MaskFigures) {
        self.on_object += other.on_object;
        self.off_object += other.off_object;
        self.missed += other.missed;
        self.frames += other.frames;
        self.precise += other.precise;
        self.showing += other.showing;
        self.covering += other.covering;
    }

    /// Of the frames with a mask, the percentage with most of it on the object.
    pub fn precise_share(&self) -> f64 {
        100.0 * self.precise as f64 / self.frames.max(1) as f64
    }

    /// Of the frames with a mask that show the object, the percentage whose mask covers 10 %.
    pub fn covering_share(&self) -> f64 {
        100.0 * self.covering as f64 / self.showing.max(1) as f64
    }

    /// 2·TP / (2·TP + FP + FN) over the pixels added.
    pub fn f1(&self) -> f64 {
        let tp = 2 * self.on_object;
        tp as f64 / (tp + self.off_object + self.missed).max(1) as f64
    }
}

/// Frame `i` of `pass` with its object's outline in red, then each of `masks` (white-on-black,
/// of so many bytes a pixel) as green over the frame darkened, side by side.
pub fn side_by_side(pass: &Pass, i: usize, masks: &[(&[u8], usize)]) -> Picture {
    let (w, h) = (pass.width, pass.height);
    let panels = 1 + masks.len();
    let mut rgb = vec![0u8; panels * w * h * 3];
    let truth = &pass.masks[i];
    let on = |x: usize, y: usize| truth[y * w + x];
    for y in 0..h {
        for x in 0..w {
            let src: [u8; 3] = pass.frames[i][(y * w + x) * 3..][..3].try_into().unwrap();
            let edge = on(x, y)
                && (x == 0
                    || y == 0
                    || x == w - 1
                    || y == h - 1
                    || !on(x - 1, y)
                    || !on(x + 1, y)
                    || !on(x, y - 1)
                    || !on(x, y + 1));
            for p in 0..panels {
                let out = &mut rgb[(y * panels * w + p * w + x) * 3..][..3];
                if p == 0 {
                    out.copy_from_slice(if edge { &[255, 0, 0] } else { &src });
                } else {
                    let (mask, bpp) = masks[p - 1];
                    let dim = src.map(|v| v / 3);
                    out.copy_from_slice(&if mask[(y * w + x) * bpp] > 127 {
                        [dim[0], 255, dim[2]]
                    } else if edge {
                        [255, 0, 0]
                    } else {
                        dim
                    });
                }
            }
        }
    }
    Picture {
        width: panels * w,
        height: h,
        rgb,
    }
}
