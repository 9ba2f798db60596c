// SPDX-License-Identifier: MPL-2.0
// The heat map (the paper's Fig. 5c): every pixel the grey of its bin's excess, 255 / (1 + e),
// painted on the frame. Each pixel's grey is set once: on 8-bit YUV with planar or paired
// chroma (what decoders hand on) a grey is its luma and a neutral chroma, so each pixel's
// shade goes from its cell's straight into the luma and the chroma planes are filled; on
// packed RGB each pixel's grey goes to a plane of its own, then to its three channels;
// elsewhere each pixel's level is painted from the palette of greys. By the pixel, a level
// into a u16 and then a colour looked up took about a quarter each of a heat map's cost.

use super::{BackProjector, Window, heat_level};
use crate::colour::{YuvMatrix, YuvRange};
use crate::paint::{FrameMut, fill_grey_chroma, grey_luma, paint_greys_packed, paint_indexed};

/// Each level as itself: the greys, on a plane of their own.
static IDENTITY: [u8; 256] = {
    let mut levels = [0u8; 256];
    let mut g = 0;
    while g < 256 {
        levels[g] = g as u8;
        g += 1;
    }
    levels
};

/// The palette: level g painted as the grey g.
static GREYS: [[u8; 3]; 256] = {
    let mut greys = [[0u8; 3]; 256];
    let mut g = 0;
    while g < 256 {
        greys[g] = [g as u8; 3];
        g += 1;
    }
    greys
};

/// Paints heat maps, keeping its buffers and the greys' luma between frames.
#[derive(Clone, Debug, Default)]
pub struct HeatMap {
    // Each bin's level, from its excess.
    levels: Vec<u8>,
    // The grey luma for a colorimetry, made when it changes.
    luma: Option<((YuvMatrix, YuvRange), [u8; 256])>,
    // Each cell's shades over the projector's span (`BackProjector::shade_rows`).
    shades: Vec<u8>,
    // On packed RGB, each pixel's grey.
    grey_plane: Vec<u8>,
    // Elsewhere, each pixel's level, and those of a zoomed frame's window.
    pixel_levels: Vec<u16>,
    window_levels: Vec<u16>,
}

impl HeatMap {
    /// Paints `target` with the greys of `excess` (one a bin of every cell of what `projector`
    /// last mapped, `bin_map` or `find_and_map`), in the stream's `matrix` and `range`; for a
    /// zoomed frame, over `window`'s pixels (what `projector` mapped) and white outside it.
    pub fn paint(
        &mut self,
        target: &mut FrameMut,
        projector: &BackProjector,
        excess: &[f32],
        window: Option<&Window>,
        (matrix, range): (YuvMatrix, YuvRange),
    ) -> Result<(), String> {
        let (w, h) = (target.width, target.height);
        self.levels.clear();
        self.levels.extend(excess.iter().map(|&e| heat_level(e)));
        let grey_yuv = fill_grey_chroma(target, matrix, range)?;
        let packed = !grey_yuv && target.format.packed_rgb().is_some();
        let shaded = (grey_yuv || packed) && {
            let (shade, stride, plane): (&[u8; 256], usize, &mut [u8]) = if grey_yuv {
                if !matches!(self.luma, Some((c, _)) if c == (matrix, range)) {
                    self.luma = Some(((matrix, range), grey_luma(matrix, range)));
                }
                let luma = &self.luma.as_ref().expect("made above").1;
                (luma, target.strides[0], &mut *target.planes[0])
            } else {
                self.grey_plane.resize(w * h, 0);
                (&IDENTITY, w, &mut self.grey_plane[..])
            };
            let (levels, table) = (&self.levels, &mut self.shades);
            match window {
                None => projector.shade_rows(levels, shade, (w, h), plane, stride, (0, 0), table),
                // Outside the window, white: no excess there.
                Some(window) => {
                    for row in plane.chunks_mut(stride).take(h) {
                        row[..w].fill(shade[usize::from(u8::MAX)]);
                    }
                    let inner = (window.width, window.height);
                    let at = (window.x0, window.y0);
                    projector.shade_rows(levels, shade, inner, plane, stride, at, table)
                }
            }
        };
        if shaded && (grey_yuv || paint_greys_packed(target, &self.grey_plane)?) {
            return Ok(());
        }
        let greys = &mut self.pixel_levels;
        match window {
            None => projector.pixel_levels(&self.levels, w, h, greys),
            Some(window) => {
                let inner = &mut self.window_levels;
                projector.pixel_levels(&self.levels, window.width, window.height, inner);
                window.place(inner, w, h, u16::from(u8::MAX), greys);
            }
        }
        paint_indexed(target, &GREYS, matrix, range, greys)
    }
}
