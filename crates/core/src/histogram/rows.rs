// SPDX-License-Identifier: MPL-2.0
// The rows the blur reads: each source row made once as planar R, G, B (deinterleaved, or
// converted from YUV, and decimated by `subsample`), kept while the blur's window needs it; and
// the box blur itself, a vertical then a horizontal sum, clamped at the frame's edges.

use super::simd::{Chroma420, Gather, Kernels};
use crate::colour::YuvToRgb;
use crate::frame::{
    ChromaPlacement, Frame, PixelFormat, SampleDepth, YuvLayout, sample_10le, sample_p010,
};

// Sums of up to 7 rows of bytes fit in u16 (7·255), and of 7×7 windows too (49·255).
pub(super) type Sum = u16;

/// For Y, U and V: the plane it is read from, and where in the plane's row.
type YuvGathers = [(usize, Gather); 3];

/// Planar R, G, B rows of the frame (deinterleaved or converted from YUV), each made once
/// although the blur reads it 2·blur+1 times. Slot = y mod window rows, so the rows of one
/// window never share a slot.
pub(super) struct RowCache {
    kernels: Kernels,
    slots: Vec<Vec<u8>>,
    rows: Vec<usize>,
    // Y, U and V per pixel of the row being converted.
    pub(super) samples: [Vec<u8>; 3],
    // A whole source row as planar R, G, B, to decimate.
    full: Vec<u8>,
    // The luma and chroma rows of a 10-bit frame as 8-bit samples.
    narrow: [Vec<u8>; 3],
    // The gathers of `gathers` for the layout and step last picked.
    plan: Option<(PixelFormat, usize, Option<YuvGathers>)>,
}

impl RowCache {
    pub(super) fn new(window_rows: usize, kernels: Kernels) -> Self {
        RowCache {
            kernels,
            slots: vec![Vec::new(); window_rows],
            rows: vec![usize::MAX; window_rows],
            samples: Default::default(),
            full: Vec::new(),
            narrow: Default::default(),
            plan: None,
        }
    }

    pub(super) fn invalidate(&mut self) {
        self.rows.fill(usize::MAX);
    }

    /// Makes row `y` of the frame decimated by `step` (planar R, G, B of `width.div_ceil(step)`
    /// bytes each, from source row `y · step`) ready for `get`.
    #[inline(always)]
    pub(super) fn load(&mut self, frame: &Frame, y: usize, step: usize) {
        let slot = y % self.slots.len();
        if self.rows[slot] != y {
            let mut buf = std::mem::take(&mut self.slots[slot]);
            buf.resize(frame.width().div_ceil(step) * 3, 0);
            match step {
                1 => self.fill(frame, y, &mut buf),
                // YUV from every 5th pixel on: the samples of every `step`-th pixel gathered,
                // then converted by the vectorised code. Denser, converting the whole row and
                // picking after cost less than picking sample by sample did
                // (benches/colorhist.rs, subsample 3, 4 and 6); against the vector gather that
                // replaced it, it has not been measured again.
                _ if frame.format().is_yuv() && step > 4 => {
                    self.fill_yuv_picked(frame, y * step, step, &mut buf)
                }
                // RGB: dense enough that the whole row, split into planes by the vectorised
                // code, then every `step`-th pixel of it, is faster than per-pixel code.
                2 => self.fill_picked::<2>(frame, y * 2, &mut buf),
                3 => self.fill_picked::<3>(frame, y * 3, &mut buf),
                4 => self.fill_picked::<4>(frame, y * 4, &mut buf),
                _ => fill_decimated(frame, y * step, step, &mut buf),
            }
            self.slots[slot] = buf;
            self.rows[slot] = y;
        }
    }

    /// Every `step`-th pixel of source row `y` as planar R, G, B (`width.div_ceil(step)`
    /// bytes each), for sparse reads such as the gain's grid. It is kept in the scratch of
    /// `fill_picked`, apart from the blur's rows.
    pub(super) fn sparse_row(&mut self, frame: &Frame, y: usize, step: usize) -> &[u8] {
        let mut buf = std::mem::take(&mut self.full);
        buf.resize(frame.width().div_ceil(step) * 3, 0);
        if frame.format().is_yuv() {
            self.fill_yuv_picked(frame, y, step, &mut buf);
        } else {
            fill_decimated(frame, y, step, &mut buf);
        }
        self.full = buf;
        &self.full
    }

    /// Row `y`, which `load` made ready.
    #[inline(always)]
    pub(super) fn get(&self, y: usize) -> &[u8] {
        &self.slots[y % self.slots.len()]
    }

    #[inline(always)]
    fn fill(&mut self, frame: &Frame, y: usize, out: &mut [u8]) {
        let w = frame.width();
        let (r, rest) = out.split_at_mut(w);
        let (g, b) = rest.split_at_mut(w);
        let row = frame.row(0, y);
        let k = self.kernels;
        use PixelFormat::*;
        match frame.format() {
            Rgb => k.deinterleave3(row, [0, 1, 2], [r, g, b]),
            Bgr => k.deinterleave3(row, [2, 1, 0], [r, g, b]),
            Rgbx | Rgba => deinterleave4::<0, 1, 2>(row, r, g, b),
            Bgrx | Bgra => deinterleave4::<2, 1, 0>(row, r, g, b),
            Xrgb | Argb => deinterleave4::<1, 2, 3>(row, r, g, b),
            Xbgr | Abgr => deinterleave4::<3, 2, 1>(row, r, g, b),
            I420 | Nv12 | Yuy2 | Nv21 | Y42b | Y444 | I420_10le | P010 => {
                self.convert(frame, y, [r, g, b])
            }
        }
    }

    /// Every `STEP`-th pixel of source row `y` as planar R, G, B (as `fill_decimated`).
    #[inline(always)]
    fn fill_picked<const STEP: usize>(&mut self, frame: &Frame, y: usize, out: &mut [u8]) {
        let (w, picked) = (frame.width(), frame.width().div_ceil(STEP));
        let mut full = std::mem::take(&mut self.full);
        full.resize(3 * w, 0);
        self.fill(frame, y, &mut full);
        for (plane, dst) in full.chunks_exact(w).zip(out.chunks_exact_mut(picked)) {
            let mut groups = plane.chunks_exact(STEP);
            for (d, g) in dst.iter_mut().zip(&mut groups) {
                *d = g[0];
            }
            if let Some(&first) = groups.remainder().first() {
                dst[picked - 1] = first;
            }
        }
        self.full = full;
    }

    /// Every `step`-th pixel of source row `y` of a YUV frame as planar R, G, B (as
    /// `fill_decimated`): its Y, U and V picked into one sample each a pixel, then converted.
    /// 8-bit samples are gathered by the vector kernels, 10-bit ones picked one by one.
    #[inline(always)]
    fn fill_yuv_picked(&mut self, frame: &Frame, y: usize, step: usize, out: &mut [u8]) {
        let picked = frame.width().div_ceil(step);
        let layout = frame
            .format()
            .yuv_layout()
            .expect("fill_yuv_picked of a YUV frame");
        prefetch_rows(frame, layout, y + step);
        if !matches!(self.plan, Some((format, s, _)) if format == frame.format() && s == step) {
            self.plan = Some((frame.format(), step, gathers(layout, step)));
        }
        // Borrowed, not copied: the three gathers' masks are most of a kilobyte.
        let plan = self.plan.as_ref().and_then(|(_, _, plan)| plan.as_ref());
        let [ys, us, vs] = &mut self.samples;
        for buf in [&mut *ys, &mut *us, &mut *vs] {
            buf.resize(picked, 0);
        }
        match plan {
            Some(plan) => {
                for ((plane, gather), samples) in plan.iter().zip([&mut *ys, &mut *us, &mut *vs]) {
                    let row = if *plane == 0 { y } else { y >> layout.sy };
                    self.kernels.gather(gather, frame.row(*plane, row), samples);
                }
            }
            None => pick_yuv(frame, layout, y, step, [ys, us, vs]),
        }
        let (r, rest) = out.split_at_mut(picked);
        let (g, b) = rest.split_at_mut(picked);
        let (ys, us, vs): (&[u8], &[u8], &[u8]) = (ys, us, vs);
        self.kernels
            .yuv_to_rgb(frame.yuv(), [ys, us, vs], [r, g, b]);
    }

    /// Converts row `y` of a YUV frame into planar R, G, B. 4:2:0 and 4:2:2 rows go to the
    /// kernel that forms each chroma term once for the two pixels that share it (10-bit rows
    /// narrowed to 8-bit samples first); without one, and for YUY2, the samples are first
    /// spread to one Y, U, V per pixel, then converted in one elementwise (vectorisable) pass.
    #[inline(always)]
    fn convert(&mut self, frame: &Frame, y: usize, [r, g, b]: [&mut [u8]; 3]) {
        let layout = frame.format().yuv_layout().expect("a YUV frame");
        let k = *frame.yuv();
        let w = frame.width();
        if layout.chroma == ChromaPlacement::Packed {
            self.convert_yuy2(&k, frame.row(0, y), w, [r, g, b]);
            return;
        }
        // The luma row and the chroma row(s) the layout's subsampling puts beside it, as
        // 8-bit samples: the frame's own, or narrowed from 10 bits.
        let chroma_y = y >> layout.sy;
        let planar = layout.chroma == ChromaPlacement::Planar;
        let rows = [
            frame.row(0, y),
            frame.row(1, chroma_y),
            if planar { frame.row(2, chroma_y) } else { &[] },
        ];
        let mut narrow = std::mem::take(&mut self.narrow);
        let [p0, p1, p2]: [&[u8]; 3] = if layout.depth == SampleDepth::Eight {
            rows
        } else {
            for (row, out) in rows.iter().zip(narrow.iter_mut()) {
                match layout.depth {
                    SampleDepth::Low10 => narrow_row(row, sample_10le, out),
                    _ => narrow_row(row, sample_p010, out),
                }
            }
            let [n0, n1, n2] = &narrow;
            [n0, n1, n2]
        };
        let chroma = match layout.chroma {
            // 4:4:4: a chroma sample a pixel already.
            ChromaPlacement::Planar if layout.sx == 0 => {
                self.kernels.yuv_to_rgb(&k, [p0, p1, p2], [r, g, b]);
                self.narrow = narrow;
                return;
            }
            ChromaPlacement::Planar => Chroma420::Planar(p1, p2),
            ChromaPlacement::Pairs { u_first: true } => Chroma420::Interleaved(p1),
            _ => Chroma420::InterleavedVu(p1),
        };
        let out = [&mut *r, &mut *g, &mut *b];
        if self.kernels.yuv420_to_rgb(&k, p0, chroma, out).is_none() {
            let [_, u_px, v_px] = &mut self.samples;
            for buf in [&mut *u_px, &mut *v_px] {
                buf.resize(w.next_multiple_of(2), 0);
            }
            spread(chroma, u_px, v_px);
            let (u_px, v_px): (&[u8], &[u8]) = (u_px, v_px);
            self.kernels
                .yuv_to_rgb(&k, [&p0[..w], &u_px[..w], &v_px[..w]], [r, g, b]);
        }
        self.narrow = narrow;
    }

    /// A YUY2 row (Y0 U Y1 V) spread to one Y, U, V per pixel and converted.
    #[inline(always)]
    fn convert_yuy2(&mut self, k: &YuvToRgb, row: &[u8], w: usize, out: [&mut [u8]; 3]) {
        let [luma, u_px, v_px] = &mut self.samples;
        for buf in [&mut *luma, &mut *u_px, &mut *v_px] {
            buf.resize(w.next_multiple_of(2), 0);
        }
        let spread = u_px.chunks_exact_mut(2).zip(v_px.chunks_exact_mut(2));
        let src = luma.chunks_exact_mut(2).zip(row.chunks_exact(4));
        for ((u2, v2), (y2, mp)) in spread.zip(src) {
            u2.fill(mp[1]);
            v2.fill(mp[3]);
            y2[0] = mp[0];
            y2[1] = mp[2];
        }
        let (luma, u_px, v_px): (&[u8], &[u8], &[u8]) = (luma, u_px, v_px);
        self.kernels
            .yuv_to_rgb(k, [&luma[..w], &u_px[..w], &v_px[..w]], out);
    }
}

/// Each 2-byte sample of `src` as the 8-bit one `sample` makes of it.
#[inline(always)]
fn narrow_row(src: &[u8], sample: impl Fn(u8, u8) -> u8, out: &mut Vec<u8>) {
    out.clear();
    out.extend(src.chunks_exact(2).map(|p| sample(p[0], p[1])));
}

/// Where the Y, U and V samples of every `step`-th pixel of a row of an 8-bit YUV layout are
/// (the plane of each and its gather within the plane's row), as `Frame::yuv_at` reads them;
/// `None` for 10-bit samples and for steps too wide for a gather.
fn gathers(layout: YuvLayout, step: usize) -> Option<YuvGathers> {
    if layout.depth != SampleDepth::Eight {
        return None;
    }
    let luma = |scale| Gather::strided(step, 0, scale, 0);
    let chroma = |scale, offset| Gather::strided(step, layout.sx, scale, offset);
    Some(match layout.chroma {
        ChromaPlacement::Planar => [(0, luma(1)?), (1, chroma(1, 0)?), (2, chroma(1, 0)?)],
        ChromaPlacement::Pairs { u_first } => {
            let (u, v) = if u_first { (0, 1) } else { (1, 0) };
            [(0, luma(1)?), (1, chroma(2, u)?), (1, chroma(2, v)?)]
        }
        // YUY2: Y0 U Y1 V, one U and V in each 4 bytes of two pixels.
        ChromaPlacement::Packed => [(0, luma(2)?), (0, chroma(4, 1)?), (0, chroma(4, 3)?)],
    })
}

/// Prefetches the rows of every plane that source row `next` reads. The next row read is
/// `step` rows down: every cache line of it is read (the samples are closer than a line) but
/// the hardware prefetcher does not foresee the jump, and a frame just decoded is mostly out
/// of the cache.
#[inline(always)]
fn prefetch_rows(frame: &Frame, layout: YuvLayout, next: usize) {
    if next < frame.height() {
        for plane in 0..frame.format().n_planes() {
            let row = if plane == 0 { next } else { next >> layout.sy };
            crate::simd::prefetch(frame.row(plane, row));
        }
    }
}

/// The Y, U and V samples of every `step`-th pixel of source row `y` of a YUV frame of
/// `layout`, as `Frame::yuv_at` reads them, into `ys`, `us` and `vs` (of
/// `width.div_ceil(step)` each), one by one.
fn pick_yuv(frame: &Frame, layout: YuvLayout, y: usize, step: usize, [ys, us, vs]: [&mut [u8]; 3]) {
    let row = frame.row(0, y);
    if layout.chroma == ChromaPlacement::Packed {
        // YUY2: Y0 U Y1 V.
        pick(
            row.as_chunks::<2>().0,
            step,
            false,
            ys.iter_mut(),
            |o, p| *o = p[0],
        );
        let chroma = us.iter_mut().zip(vs.iter_mut());
        pick(row.as_chunks::<4>().0, step, true, chroma, |(u, v), m| {
            (*u, *v) = (m[1], m[3]);
        });
        return;
    }
    match layout.depth {
        SampleDepth::Eight => pick_planes::<1>(frame, layout, y, step, [ys, us, vs]),
        _ => pick_planes::<2>(frame, layout, y, step, [ys, us, vs]),
    }
}

/// `pick_yuv` for a planar or semi-planar layout of `B`-byte samples.
#[inline(always)]
fn pick_planes<const B: usize>(
    frame: &Frame,
    layout: YuvLayout,
    y: usize,
    step: usize,
    [ys, us, vs]: [&mut [u8]; 3],
) {
    let read = |s: &[u8; B]| layout.depth.read(s);
    let (half, cy) = (layout.sx == 1, y >> layout.sy);
    let luma = frame.row(0, y).as_chunks::<B>().0;
    pick(luma, step, false, ys.iter_mut(), |o, s| *o = read(s));
    match layout.chroma {
        ChromaPlacement::Pairs { u_first } => {
            let (a, b) = if u_first { (0, 1) } else { (1, 0) };
            let pairs = frame.row(1, cy).as_chunks::<B>().0.as_chunks::<2>().0;
            let chroma = us.iter_mut().zip(vs.iter_mut());
            pick(pairs, step, half, chroma, |(u, v), p| {
                (*u, *v) = (read(&p[a]), read(&p[b]));
            });
        }
        _ => {
            for (plane, out) in [(1, us), (2, vs)] {
                let samples = frame.row(plane, cy).as_chunks::<B>().0;
                pick(samples, step, half, out.iter_mut(), |o, s| *o = read(s));
            }
        }
    }
}

/// For each pixel `i` of `out`, `put(out_i, &src[(i · step) >> half])`: the sample at every
/// `step`-th pixel of a row of samples, each covering one pixel or (`half`) two. Strided
/// iterators rather than computed indices: only an odd step over half-width samples checks an
/// index, one a pair of pixels.
#[inline(always)]
fn pick<T, O>(
    src: &[T],
    step: usize,
    half: bool,
    mut out: impl Iterator<Item = O>,
    mut put: impl FnMut(O, &T),
) {
    if !half {
        out.zip(src.iter().step_by(step))
            .for_each(|(o, s)| put(o, s));
    } else if step.is_multiple_of(2) {
        out.zip(src.iter().step_by(step / 2))
            .for_each(|(o, s)| put(o, s));
    } else {
        // Pixels 2j and 2j + 1 are at source samples j · step and j · step + step / 2.
        for c in src.chunks(step) {
            let Some(o) = out.next() else { return };
            put(o, &c[0]);
            let Some(o) = out.next() else { return };
            put(o, &c[step / 2]);
        }
    }
}

/// A row's chroma, one U and V for two pixels, spread to one each pixel.
#[inline(always)]
fn spread(chroma: Chroma420, u_px: &mut [u8], v_px: &mut [u8]) {
    // A byte twice, as the two bytes of a u16: a form the vectoriser handles.
    let twice = |d: &mut [u8], s: u8| d.copy_from_slice(&(u16::from(s) * 0x0101).to_le_bytes());
    let pairs = u_px.chunks_exact_mut(2).zip(v_px.chunks_exact_mut(2));
    match chroma {
        Chroma420::Planar(u_row, v_row) => {
            for ((u2, v2), (&u, &v)) in pairs.zip(u_row.iter().zip(v_row)) {
                twice(u2, u);
                twice(v2, v);
            }
        }
        Chroma420::Interleaved(uv) => {
            for ((u2, v2), c) in pairs.zip(uv.chunks_exact(2)) {
                twice(u2, c[0]);
                twice(v2, c[1]);
            }
        }
        Chroma420::InterleavedVu(vu) => {
            for ((u2, v2), c) in pairs.zip(vu.chunks_exact(2)) {
                twice(u2, c[1]);
                twice(v2, c[0]);
            }
        }
    }
}

/// Every `step`-th pixel of source row `y` of a packed RGB frame as planar R, G, B: a quarter
/// of the pixels or fewer, so plain per-pixel code.
fn fill_decimated(frame: &Frame, y: usize, step: usize, out: &mut [u8]) {
    let w = frame.width().div_ceil(step);
    let (r, rest) = out.split_at_mut(w);
    let (g, b) = rest.split_at_mut(w);
    let planes = r.iter_mut().zip(g.iter_mut().zip(b.iter_mut()));
    let row = frame.row(0, y);
    match frame.format().packed_rgb() {
        Some((3, [0, 1, 2])) => decimate::<3, 0, 1, 2>(row, step, planes),
        Some((3, [2, 1, 0])) => decimate::<3, 2, 1, 0>(row, step, planes),
        Some((4, [0, 1, 2])) => decimate::<4, 0, 1, 2>(row, step, planes),
        Some((4, [2, 1, 0])) => decimate::<4, 2, 1, 0>(row, step, planes),
        Some((4, [1, 2, 3])) => decimate::<4, 1, 2, 3>(row, step, planes),
        Some((4, [3, 2, 1])) => decimate::<4, 3, 2, 1>(row, step, planes),
        // No other packed layout exists; YUV rows are picked by `pick_yuv`.
        _ => {}
    }
}

#[inline(always)]
fn decimate<'a, const BPP: usize, const R: usize, const G: usize, const B: usize>(
    row: &[u8],
    step: usize,
    planes: impl Iterator<Item = (&'a mut u8, (&'a mut u8, &'a mut u8))>,
) {
    // Chunk i starts at pixel i · step, and holds at least that pixel.
    for (px, (r, (g, b))) in row.chunks(step * BPP).zip(planes) {
        (*r, *g, *b) = (px[R], px[G], px[B]);
    }
}

/// 4-byte pixels into three planes (the compiler vectorises this one).
#[inline(always)]
fn deinterleave4<const R: usize, const G: usize, const B: usize>(
    row: &[u8],
    r: &mut [u8],
    g: &mut [u8],
    b: &mut [u8],
) {
    for (((px, r), g), b) in row.chunks_exact(4).zip(r).zip(g).zip(b) {
        *r = px[R];
        *g = px[G];
        *b = px[B];
    }
}

/// Elementwise sums of `N` rows, in one pass.
#[inline(always)]
pub(super) fn vertical_sum<const N: usize>(rows: [&[u8]; N], out: &mut [Sum]) {
    let len = out.len();
    let rows: [&[u8]; N] = rows.map(|row| &row[..len]);
    for (i, o) in out.iter_mut().enumerate() {
        *o = rows.iter().map(|row| Sum::from(row[i])).sum();
    }
}

/// Sums of every `N` consecutive values, in one pass.
#[inline(always)]
fn box_sum_interior<const N: usize>(v: &[Sum], out: &mut [Sum]) {
    for (o, w) in out.iter_mut().zip(v.windows(N)) {
        let w: &[Sum; N] = w.try_into().expect("windows(N) yields N values");
        *o = w.iter().sum();
    }
}

/// Horizontal box sums of one channel's row of `width` pixels: the interior in contiguous
/// passes, the `r` pixels at each edge with clamping.
#[inline(always)]
pub(super) fn box_sum_row(v: &[Sum], h: &mut [Sum], width: usize, r: usize) {
    if width > 2 * r {
        let interior = &mut h[r..width - r];
        match r {
            0 => interior.copy_from_slice(v),
            1 => box_sum_interior::<3>(v, interior),
            2 => box_sum_interior::<5>(v, interior),
            _ => box_sum_interior::<7>(v, interior),
        }
    }
    let edges = (0..r.min(width)).chain(width.saturating_sub(r).max(r.min(width))..width);
    for x in edges {
        h[x] = (0..=2 * r)
            .map(|dx| v[(x + dx).saturating_sub(r).min(width - 1)])
            .sum();
    }
}
