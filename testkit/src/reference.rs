// SPDX-License-Identifier: MPL-2.0
// The obvious histogram code, kept deliberately simple: with `normalize=gain`, the mean
// brightness of the middle half of the gain grid's pixels gives the gain (with
// `normalize=memory`, the gain asked for); take every
// `subsample`-th pixel, then for every pixel blur it by summing its clamped window, bin each
// channel with the gain, count. The fast code must match it exactly.
// Shared by the tests and the benchmark (which times it as the plain reference).

use novelty_core::colour::YuvToRgb;
use novelty_core::frame::{Frame, PixelFormat};
use novelty_core::histogram::{
    Balance, Gain, Histogram, HistogramParams, Normalize, bin_index, channel_bin_normalized,
    gain_for_sum, gain_grid, strip_of,
};

/// The gain of `frame`: 1, `requested` (normalize=memory), or the one that scales the mean
/// brightness of the middle half of the gain grid's pixels (sorted by R + G + B) to the target.
pub fn reference_gain(frame: &Frame, params: HistogramParams, requested: Gain) -> Gain {
    match params.normalize {
        Normalize::None => return Gain::ONE,
        Normalize::Memory => return requested,
        Normalize::Gain => {}
    }
    let g = gain_grid(frame.width(), frame.height());
    let mut values = Vec::new();
    for y in (0..frame.height()).step_by(g) {
        for x in (0..frame.width()).step_by(g) {
            values.push(
                frame
                    .rgb_at(x, y)
                    .iter()
                    .map(|&v| u64::from(v))
                    .sum::<u64>(),
            );
        }
    }
    values.sort_unstable();
    let n = values.len();
    let lo = n / 4;
    let hi = (3 * n / 4).max(lo + 1).min(n);
    let middle = &values[lo..hi];
    gain_for_sum(middle.iter().sum(), middle.len() as u64)
}

pub fn reference_histogram(frame: &Frame, params: HistogramParams) -> Histogram {
    reference_histogram_with(frame, params, Gain::ONE)
}

/// As `reference_histogram`, with `normalize=memory` binning with `requested`.
pub fn reference_histogram_with(
    frame: &Frame,
    params: HistogramParams,
    requested: Gain,
) -> Histogram {
    reference_histogram_balanced(frame, params, requested, Balance::ONE)
}

/// As `reference_histogram_with`, each channel binned with `requested` times its factor of
/// `balance` (`normalize=memory` only; the others bin without a balance).
pub fn reference_histogram_balanced(
    frame: &Frame,
    params: HistogramParams,
    requested: Gain,
    balance: Balance,
) -> Histogram {
    let balance = if params.normalize == Normalize::Memory {
        balance
    } else {
        Balance::ONE
    };
    let step = params.subsample as usize;
    // The decimated frame: every `step`-th pixel of every `step`-th row.
    let (w, h) = (frame.width().div_ceil(step), frame.height().div_ceil(step));
    let r = params.blur as i64;
    let window = params.window();
    let n = params.bins_per_strip();
    let gain = reference_gain(frame, params, requested);
    let gains = balance.channel_gains(gain);
    let mut counts = vec![0u32; params.len()];
    let mut pixels = 0;
    for y in 0..h {
        for x in 0..w {
            let mut sum = [0u32; 3];
            for dy in -r..=r {
                for dx in -r..=r {
                    let xx = (x as i64 + dx).clamp(0, w as i64 - 1) as usize;
                    let yy = (y as i64 + dy).clamp(0, h as i64 - 1) as usize;
                    let rgb = frame.rgb_at(xx * step, yy * step);
                    for c in 0..3 {
                        sum[c] += u32::from(rgb[c]);
                    }
                }
            }
            let [br, bg, bb] = std::array::from_fn(|c| {
                channel_bin_normalized(sum[c], window, params.bins, gains[c], params.normalize)
            });
            let cell = strip_of(y * step, frame.height(), params.rows) * params.columns as usize
                + strip_of(x * step, frame.width(), params.columns);
            counts[cell * n + bin_index(br, bg, bb, params.bins)] += 1;
            pixels += 1;
        }
    }
    Histogram {
        params,
        pixels,
        counts,
        gain,
        balance,
    }
}

/// A frame that owns its planes, for tests and benchmarks.
pub struct OwnedFrame {
    pub format: PixelFormat,
    pub width: usize,
    pub height: usize,
    pub planes: Vec<Vec<u8>>,
    pub strides: Vec<usize>,
}

impl OwnedFrame {
    pub fn frame(&self, yuv: YuvToRgb) -> Frame<'_> {
        let planes: Vec<&[u8]> = self.planes.iter().map(|p| p.as_slice()).collect();
        Frame::new(
            self.format,
            self.width,
            self.height,
            &planes,
            &self.strides,
            yuv,
        )
        .expect("a well-formed test frame")
    }
}

impl OwnedFrame {
    /// Every sample (padding too) multiplied by `factor`, clipped: a darker or brighter scene.
    /// Samples are bytes, or little-endian u16 in the 10-bit layouts.
    pub fn scaled(mut self, factor: f64) -> Self {
        let wide = matches!(self.format, PixelFormat::I420_10le | PixelFormat::P010);
        for plane in &mut self.planes {
            if wide {
                for v in plane.chunks_exact_mut(2) {
                    let x = f64::from(u16::from_le_bytes([v[0], v[1]]));
                    let x = (x * factor).round().min(f64::from(u16::MAX)) as u16;
                    v.copy_from_slice(&x.to_le_bytes());
                }
            } else {
                for v in plane.iter_mut() {
                    *v = (f64::from(*v) * factor).round().min(255.0) as u8;
                }
            }
        }
        self
    }
}

/// A small deterministic generator (xorshift64*).
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n
    }
}

/// A frame in `format` whose planes have `padding` spare bytes at the end of each row: a
/// scene of flat rectangles (walls, furniture) over gradients, with noise, so that both the
/// crowded bins of real footage and the boundaries between bins are exercised.
pub fn scene_frame(
    format: PixelFormat,
    width: usize,
    height: usize,
    padding: usize,
    seed: u64,
) -> OwnedFrame {
    let mut rng = Rng::new(seed);
    let rects: Vec<([usize; 4], [u8; 3])> = (0..12)
        .map(|_| {
            let x0 = rng.below(width as u64) as usize;
            let y0 = rng.below(height as u64) as usize;
            let x1 = x0 + 1 + rng.below(width as u64 / 2 + 1) as usize;
            let y1 = y0 + 1 + rng.below(height as u64 / 2 + 1) as usize;
            let c = [
                rng.below(256) as u8,
                rng.below(256) as u8,
                rng.below(256) as u8,
            ];
            ([x0, y0, x1, y1], c)
        })
        .collect();
    let value = |x: usize, y: usize, c: usize, rng: &mut Rng| -> u8 {
        let mut v = ((x * 255 / width.max(1)) * (c + 1) / 3 + y * 255 / height.max(1) / 2) as i64;
        for ([x0, y0, x1, y1], col) in &rects {
            if x >= *x0 && x < *x1 && y >= *y0 && y < *y1 {
                v = i64::from(col[c]);
            }
        }
        (v + rng.below(9) as i64 - 4).clamp(0, 255) as u8
    };
    let mut planes = Vec::new();
    let mut strides = Vec::new();
    for plane in 0..format.n_planes() {
        let (rows, row_bytes) = format.plane_extent(plane, width, height);
        let stride = row_bytes + padding;
        let mut data = vec![0xAAu8; rows * stride];
        for y in 0..rows {
            let row = &mut data[y * stride..y * stride + row_bytes];
            match format {
                // 10-bit samples: the 8-bit value with 2 more bits; in I420_10LE now and then
                // one beyond 10 bits, in P010 the low 6 bits not zero, both of which the
                // definitions must handle.
                PixelFormat::I420_10le | PixelFormat::P010 => {
                    for (i, sample) in row.chunks_exact_mut(2).enumerate() {
                        let v = value(i % width.max(1), y, i % 3, &mut rng);
                        let v10 = u16::from(v) << 2 | rng.below(4) as u16;
                        let stored = if format == PixelFormat::P010 {
                            v10 << 6 | rng.below(64) as u16
                        } else if rng.below(50) == 0 {
                            1024 + rng.below(64512) as u16
                        } else {
                            v10
                        };
                        sample.copy_from_slice(&stored.to_le_bytes());
                    }
                }
                // Each byte gets a plausible value for its component; padding keeps 0xAA.
                _ => {
                    for (i, b) in row.iter_mut().enumerate() {
                        *b = value(i % width.max(1), y, i % 3, &mut rng);
                    }
                }
            }
        }
        planes.push(data);
        strides.push(stride);
    }
    OwnedFrame {
        format,
        width,
        height,
        planes,
        strides,
    }
}
