// SPDX-License-Identifier: MPL-2.0
// colorhist: the fast histogram against the plain reference, and the element through
// gst_check::Harness and real pipelines.

mod common;

use common::reference::{
    Rng, reference_histogram, reference_histogram_balanced, reference_histogram_with, scene_frame,
};
use gst::prelude::*;
use gstnovelty::core::colour::{YuvMatrix, YuvRange, YuvToRgb};
use gstnovelty::core::frame::{Frame, PixelFormat};
use gstnovelty::core::histogram::{Balance, Gain, HistogramParams, Histogrammer, Normalize};
use gstnovelty::meta::HistogramMeta;

fn all_params() -> Vec<HistogramParams> {
    let mut out = Vec::new();
    for bins in [2, 10, 32] {
        for blur in 0..=3 {
            // 5 and 7: odd steps over half-width chroma, picked in pairs of pixels.
            for subsample in [1, 2, 3, 4, 5, 7, 8, 11, 16] {
                // Strips of 1, 3 and 32 columns, and at 10 bins cells of 3 and 8 rows.
                for (columns, rows) in [(1, 1), (3, 1), (32, 1), (1, 3), (12, 8)] {
                    if (subsample >= 7 && columns == 3) || (rows > 1 && bins != 10) {
                        continue;
                    }
                    for normalize in Normalize::ALL {
                        out.push(HistogramParams {
                            bins,
                            blur,
                            subsample,
                            columns,
                            rows,
                            normalize,
                        });
                    }
                }
            }
        }
    }
    out
}

#[test]
fn fast_histogram_matches_reference_for_every_format_and_setting() {
    let yuv = YuvToRgb::new(YuvMatrix::Bt709, YuvRange::Limited);
    let sizes = [(1, 1), (2, 3), (5, 2), (7, 9), (33, 17), (64, 5)];
    let mut checked = 0;
    let mut gains = std::collections::BTreeSet::new();
    for format in PixelFormat::ALL {
        for (i, &(w, h)) in sizes.iter().enumerate() {
            // Padding at the end of rows must never be counted. Dark and bright scenes give
            // gains far from 1, and clipping at the top bin.
            let factor = [1.0, 0.3, 1.6][i % 3];
            let owned = scene_frame(format, w, h, [0, 1, 3, 16][i % 4], 11 + i as u64);
            let owned = owned.scaled(factor);
            let frame = owned.frame(yuv);
            for params in all_params() {
                if (w, h) == (1, 1) && params.cells() > 1 {
                    continue;
                }
                // normalize=memory with gains asked for below and above 1 (a bright scene's
                // saturated windows stay in the top bin below 1), and with a white balance on
                // top: each channel its own gain, G's exactly 1 in the last (at gain 1 some
                // settings bin through 32-bit lanes or a table, so G's binner is then of
                // another kind than R's and B's).
                let (requested, balance) = [
                    (Gain::nearest(7.0 / 8.0), Balance::ONE),
                    (Gain::ONE, Balance::ONE),
                    (Gain::nearest(9.0 / 8.0), Balance::ONE),
                    (Gain::nearest(9.0 / 8.0), Balance::nearest([0.8, 1.0, 1.2])),
                    (Gain::ONE, Balance::nearest([0.9, 1.0, 1.0 / 0.9])),
                ][checked % 5];
                let mut fast = Histogrammer::new(params).unwrap();
                fast.set_requested_gain(requested);
                fast.set_requested_balance(balance);
                let fast = fast.compute(&frame);
                let slow = reference_histogram_balanced(&frame, params, requested, balance);
                gains.insert(fast.gain);
                assert_eq!(
                    fast, slow,
                    "{format:?} {w}x{h} {params:?}: fast and reference histograms differ"
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 16_000, "only {checked} cases checked");
    // The gains met cover darkening and brightening, and both clamps.
    assert!(gains.contains(&Gain::ONE) && gains.len() > 20, "{gains:?}");
    assert!(gains.iter().any(|&g| g < Gain::nearest(0.9)), "{gains:?}");
    assert!(gains.contains(&Gain::MAX));
}

#[test]
fn histogrammer_is_reusable_across_sizes_and_formats() {
    // One Histogrammer, frames of changing size and layout: no state may leak between them.
    let params = HistogramParams::default();
    let mut h = Histogrammer::new(params).unwrap();
    let yuv = YuvToRgb::default();
    for (i, (format, w, hgt)) in [
        (PixelFormat::I420, 40, 30),
        (PixelFormat::Rgb, 17, 9),
        (PixelFormat::I420, 16, 12),
        (PixelFormat::Yuy2, 41, 3),
        (PixelFormat::Nv12, 40, 30),
        (PixelFormat::P010, 21, 7),
        (PixelFormat::Y444, 40, 30),
        (PixelFormat::Nv21, 40, 30),
        (PixelFormat::I420_10le, 13, 11),
        (PixelFormat::Y42b, 40, 30),
    ]
    .into_iter()
    .enumerate()
    {
        let owned = scene_frame(format, w, hgt, 2, i as u64);
        let frame = owned.frame(yuv);
        assert_eq!(h.compute(&frame), reference_histogram(&frame, params));
    }
    // Decimated and in strips: each layout's gathers (kept from row to row) and the lane
    // counters (cleared as they are merged) must follow the frames too. Rows wide enough that
    // the vector gathers run.
    let params = HistogramParams {
        subsample: 5,
        columns: 3,
        ..HistogramParams::default()
    };
    let mut h = Histogrammer::new(params).unwrap();
    for (i, format) in [
        PixelFormat::I420,
        PixelFormat::Nv12,
        PixelFormat::I420,
        PixelFormat::Yuy2,
        PixelFormat::Nv21,
        PixelFormat::Y444,
        PixelFormat::Y444,
    ]
    .into_iter()
    .enumerate()
    {
        let owned = scene_frame(format, 400, 24, 2, i as u64);
        let frame = owned.frame(yuv);
        assert_eq!(
            h.compute(&frame),
            reference_histogram(&frame, params),
            "{format:?}"
        );
    }
}

#[test]
fn every_number_of_counter_copies_counts_what_the_reference_counts() {
    // A cell's copies of its counters follow its pixels over its bins: 8, 4 and 2 below
    // (96 × 64, 24 × 16 and 8 × 16 pixels over 4³ bins), and one where all copies would be
    // too many counters (32³ bins in 12 strips); the default's cells last.
    let yuv = YuvToRgb::default();
    for (i, (bins, columns, rows, w, hgt)) in [
        (4, 1, 1, 96, 64),
        (4, 1, 1, 24, 16),
        (4, 1, 1, 8, 16),
        (32, 12, 1, 96, 8),
        (10, 12, 5, 400, 60),
    ]
    .into_iter()
    .enumerate()
    {
        let params = HistogramParams {
            bins,
            columns,
            rows,
            ..HistogramParams::default()
        };
        let mut h = Histogrammer::new(params).unwrap();
        for seed in 0..2 {
            let owned = scene_frame(PixelFormat::Rgb, w, hgt, 2, (10 * i + seed) as u64);
            let frame = owned.frame(yuv);
            assert_eq!(
                h.compute(&frame),
                reference_histogram(&frame, params),
                "{bins} bins, {columns} × {rows} cells, {w} × {hgt}"
            );
        }
    }
}

/// Each YUV layout's samples where GStreamer puts them, read back by `Frame::yuv_at`: a 4×2
/// frame whose pixel (x, y) has Y = 10·(x + 1) + y, and chroma sample (cx, cy) U = 100 + cx +
/// 10·cy, V = 200 + cx + 10·cy (over the pixels it covers).
#[test]
fn every_yuv_layout_is_read_where_its_samples_are() {
    let luma = |x: usize, y: usize| (10 * (x + 1) + y) as u8;
    let (u_of, v_of) = (
        |cx: usize, cy: usize| (100 + cx + 10 * cy) as u8,
        |cx: usize, cy: usize| (200 + cx + 10 * cy) as u8,
    );
    let wide_low = |v: u8| (u16::from(v) << 2 | 3).to_le_bytes();
    let wide_high = |v: u8| ((u16::from(v) << 8) | 0x3F).to_le_bytes();
    let (w, h) = (4usize, 2usize);
    let y_plane: Vec<u8> = (0..h)
        .flat_map(|y| (0..w).map(move |x| luma(x, y)))
        .collect();
    let half: Vec<u8> = (0..2).map(|cx| u_of(cx, 0)).collect();
    let half_v: Vec<u8> = (0..2).map(|cx| v_of(cx, 0)).collect();
    let uv: Vec<u8> = (0..2).flat_map(|cx| [u_of(cx, 0), v_of(cx, 0)]).collect();
    let vu: Vec<u8> = (0..2).flat_map(|cx| [v_of(cx, 0), u_of(cx, 0)]).collect();
    let u422: Vec<u8> = (0..h)
        .flat_map(|cy| (0..2).map(move |cx| u_of(cx, cy)))
        .collect();
    let v422: Vec<u8> = (0..h)
        .flat_map(|cy| (0..2).map(move |cx| v_of(cx, cy)))
        .collect();
    let u444: Vec<u8> = (0..h)
        .flat_map(|cy| (0..w).map(move |cx| u_of(cx, cy)))
        .collect();
    let v444: Vec<u8> = (0..h)
        .flat_map(|cy| (0..w).map(move |cx| v_of(cx, cy)))
        .collect();
    let widen = |p: &[u8], f: &dyn Fn(u8) -> [u8; 2]| p.iter().flat_map(|&v| f(v)).collect();
    // (format, its planes, the pixels a chroma sample covers across and down)
    type Case = (PixelFormat, Vec<Vec<u8>>, (usize, usize));
    let cases: Vec<Case> = vec![
        (
            PixelFormat::I420,
            vec![y_plane.clone(), half.clone(), half_v.clone()],
            (2, 2),
        ),
        (PixelFormat::Nv12, vec![y_plane.clone(), uv.clone()], (2, 2)),
        (PixelFormat::Nv21, vec![y_plane.clone(), vu], (2, 2)),
        (PixelFormat::Y42b, vec![y_plane.clone(), u422, v422], (2, 1)),
        (PixelFormat::Y444, vec![y_plane.clone(), u444, v444], (1, 1)),
        (
            PixelFormat::I420_10le,
            vec![
                widen(&y_plane, &wide_low),
                widen(&half, &wide_low),
                widen(&half_v, &wide_low),
            ],
            (2, 2),
        ),
        (
            PixelFormat::P010,
            vec![widen(&y_plane, &wide_high), widen(&uv, &wide_high)],
            (2, 2),
        ),
    ];
    for (format, planes, (sx, sy)) in cases {
        let strides: Vec<usize> = (0..planes.len())
            .map(|p| format.plane_extent(p, w, h).1)
            .collect();
        let refs: Vec<&[u8]> = planes.iter().map(Vec::as_slice).collect();
        let frame = Frame::new(format, w, h, &refs, &strides, YuvToRgb::default()).unwrap();
        for y in 0..h {
            for x in 0..w {
                let want = (luma(x, y), u_of(x / sx, y / sy), v_of(x / sx, y / sy));
                assert_eq!(frame.yuv_at(x, y), want, "{format:?} ({x},{y})");
            }
        }
    }
    // Beyond 10 bits, I420_10LE saturates; P010's low 6 bits are not read.
    assert_eq!(gstnovelty::core::frame::sample_10le(0xFF, 0xFF), 255);
    assert_eq!(gstnovelty::core::frame::sample_10le(0xFF, 0x03), 255);
    assert_eq!(gstnovelty::core::frame::sample_10le(0xFC, 0x02), 191);
    assert_eq!(gstnovelty::core::frame::sample_p010(0xFF, 0x80), 128);
}

#[test]
fn frame_refuses_short_planes_and_strides() {
    let data = vec![0u8; 10 * 3 * 4];
    let yuv = YuvToRgb::default();
    assert!(Frame::new(PixelFormat::Rgb, 10, 4, &[&data], &[30], yuv).is_ok());
    let err = Frame::new(PixelFormat::Rgb, 10, 5, &[&data], &[30], yuv).unwrap_err();
    assert!(err.to_string().contains("plane 0 holds 120 bytes"), "{err}");
    let err = Frame::new(PixelFormat::Rgb, 10, 4, &[&data], &[29], yuv).unwrap_err();
    assert!(err.to_string().contains("stride 29"), "{err}");
    let err = Frame::new(PixelFormat::I420, 10, 4, &[&data], &[10], yuv).unwrap_err();
    assert!(err.to_string().contains("plane 1"), "{err}");
    assert!(Frame::new(PixelFormat::Rgb, 0, 4, &[&data], &[30], yuv).is_err());
}

#[test]
fn yuv_conversion_is_within_one_level_of_the_exact_formula() {
    for matrix in [YuvMatrix::Bt601, YuvMatrix::Bt709, YuvMatrix::Bt2020] {
        for range in [YuvRange::Limited, YuvRange::Full] {
            let (kr, kb) = match matrix {
                YuvMatrix::Bt601 => (0.299, 0.114),
                YuvMatrix::Bt709 => (0.2126, 0.0722),
                YuvMatrix::Bt2020 => (0.2627, 0.0593),
            };
            let kg = 1.0 - kr - kb;
            let k = YuvToRgb::new(matrix, range);
            for y in (0..=255u8).step_by(3) {
                for u in (0..=255u8).step_by(5) {
                    for v in (0..=255u8).step_by(5) {
                        let (yy, uu, vv) = match range {
                            YuvRange::Limited => (
                                (f64::from(y) - 16.0) * 255.0 / 219.0,
                                (f64::from(u) - 128.0) * 255.0 / 224.0,
                                (f64::from(v) - 128.0) * 255.0 / 224.0,
                            ),
                            YuvRange::Full => {
                                (f64::from(y), f64::from(u) - 128.0, f64::from(v) - 128.0)
                            }
                        };
                        let r = yy + 2.0 * (1.0 - kr) * vv;
                        let b = yy + 2.0 * (1.0 - kb) * uu;
                        let g = (yy - kr * r - kb * b) / kg;
                        let got = k.convert(y, u, v);
                        for (c, exact) in [r, g, b].into_iter().enumerate() {
                            let exact = exact.round().clamp(0.0, 255.0);
                            assert!(
                                (f64::from(got[c]) - exact).abs() <= 1.0,
                                "{matrix:?} {range:?} yuv ({y},{u},{v}) channel {c}: {} vs {exact}",
                                got[c]
                            );
                        }
                    }
                }
            }
        }
    }
    // Limited-range black and white are exact.
    let k = YuvToRgb::new(YuvMatrix::Bt709, YuvRange::Limited);
    assert_eq!(k.convert(16, 128, 128), [0, 0, 0]);
    assert_eq!(k.convert(235, 128, 128), [255, 255, 255]);
}

// --- The element -------------------------------------------------------------------------

fn caps_for(format: &str, width: u32, height: u32, colorimetry: Option<&str>) -> gst::Caps {
    common::init();
    let mut s = format!("video/x-raw,format={format},width={width},height={height},framerate=30/1");
    if let Some(c) = colorimetry {
        s.push_str(&format!(",colorimetry=(string){c}"));
    }
    s.parse().unwrap()
}

/// A buffer of the caps' size, filled with a spatially correlated pattern (padding included).
fn pattern_buffer(info: &gst_video::VideoInfo, seed: u64) -> gst::Buffer {
    let mut rng = Rng::new(seed);
    let mut data = vec![0u8; info.size()];
    let mut value = rng.below(256) as u8;
    for (i, b) in data.iter_mut().enumerate() {
        if i % 7 == 0 {
            value = value.wrapping_add(rng.below(90) as u8);
        }
        *b = value ^ (rng.below(4) as u8);
    }
    gst::Buffer::from_mut_slice(data)
}

fn layout(format: gst_video::VideoFormat) -> PixelFormat {
    use gst_video::VideoFormat as F;
    match format {
        F::Rgb => PixelFormat::Rgb,
        F::Bgr => PixelFormat::Bgr,
        F::Rgbx => PixelFormat::Rgbx,
        F::Bgrx => PixelFormat::Bgrx,
        F::Xrgb => PixelFormat::Xrgb,
        F::Xbgr => PixelFormat::Xbgr,
        F::Rgba => PixelFormat::Rgba,
        F::Bgra => PixelFormat::Bgra,
        F::Argb => PixelFormat::Argb,
        F::Abgr => PixelFormat::Abgr,
        F::I420 => PixelFormat::I420,
        F::Nv12 => PixelFormat::Nv12,
        F::Yuy2 => PixelFormat::Yuy2,
        F::Nv21 => PixelFormat::Nv21,
        F::Y42b => PixelFormat::Y42b,
        F::Y444 => PixelFormat::Y444,
        F::I42010le => PixelFormat::I420_10le,
        F::P01010le => PixelFormat::P010,
        other => panic!("no layout for {other:?}"),
    }
}

/// What the histogram of `buffer` must be, by the reference code.
fn expected_histogram(
    buffer: &gst::Buffer,
    info: &gst_video::VideoInfo,
    params: HistogramParams,
    yuv: YuvToRgb,
) -> HistogramMeta {
    common::with_core_frame(buffer, info, layout(info.format()), yuv, |core| {
        reference_histogram(core, params).into()
    })
}

fn harness_with(props: &[(&str, u32)]) -> gst_check::Harness {
    common::init();
    let h = gst_check::Harness::new("colorhist");
    {
        let element = h.element().unwrap();
        for (name, value) in props {
            element.set_property(name, value);
        }
    }
    h
}

#[test]
fn element_attaches_the_reference_histogram_and_leaves_pixels_alone() {
    let cases: &[(&str, Option<&str>, YuvToRgb)] = &[
        ("RGB", None, YuvToRgb::default()),
        ("BGRx", None, YuvToRgb::default()),
        ("ARGB", None, YuvToRgb::default()),
        (
            "I420",
            Some("bt601"),
            YuvToRgb::new(YuvMatrix::Bt601, YuvRange::Limited),
        ),
        (
            "I420",
            Some("bt709"),
            YuvToRgb::new(YuvMatrix::Bt709, YuvRange::Limited),
        ),
        (
            "NV12",
            Some("1:4:0:0"),
            YuvToRgb::new(YuvMatrix::Bt601, YuvRange::Full),
        ),
        (
            "YUY2",
            Some("bt709"),
            YuvToRgb::new(YuvMatrix::Bt709, YuvRange::Limited),
        ),
        (
            "NV21",
            Some("bt601"),
            YuvToRgb::new(YuvMatrix::Bt601, YuvRange::Limited),
        ),
        (
            "Y42B",
            Some("bt709"),
            YuvToRgb::new(YuvMatrix::Bt709, YuvRange::Limited),
        ),
        (
            "Y444",
            Some("1:4:0:0"),
            YuvToRgb::new(YuvMatrix::Bt601, YuvRange::Full),
        ),
        (
            "I420_10LE",
            Some("bt709"),
            YuvToRgb::new(YuvMatrix::Bt709, YuvRange::Limited),
        ),
        (
            "P010_10LE",
            Some("bt2020"),
            YuvToRgb::new(YuvMatrix::Bt2020, YuvRange::Limited),
        ),
    ];
    for &(format, colorimetry, yuv) in cases {
        // Odd sizes give padded strides in GStreamer's default layout.
        let caps = caps_for(format, 37, 21, colorimetry);
        let info = gst_video::VideoInfo::from_caps(&caps).unwrap();
        let mut h = harness_with(&[("bins", 8), ("blur", 1), ("columns", 3), ("rows", 2)]);
        h.set_src_caps(caps.clone());
        let params = HistogramParams {
            bins: 8,
            blur: 1,
            subsample: 1,
            columns: 3,
            rows: 2,
            // The element's default: as none while no gngmemory asks for a gain.
            normalize: Normalize::Memory,
        };
        for seed in 0..3 {
            let input = pattern_buffer(&info, seed);
            let before = input.map_readable().unwrap().to_vec();
            let expected = expected_histogram(&input, &info, params, yuv);
            let out = h.push_and_pull(input).unwrap();
            assert_eq!(
                out.map_readable().unwrap().as_slice(),
                before.as_slice(),
                "{format}: pixels changed"
            );
            let meta = HistogramMeta::read(&out)
                .unwrap()
                .expect("a histogram meta on every buffer");
            assert_eq!(meta, expected, "{format} {colorimetry:?} seed {seed}");
            assert_eq!(meta.pixels, 37 * 21);
        }
    }
}

#[test]
fn colorimetry_changes_the_histogram_of_yuv() {
    // The same bytes read as BT.601 and as BT.709 must give different colours.
    let mut metas = Vec::new();
    for colorimetry in ["bt601", "bt709"] {
        let caps = caps_for("I420", 64, 48, Some(colorimetry));
        let info = gst_video::VideoInfo::from_caps(&caps).unwrap();
        let mut h = harness_with(&[("blur", 0), ("bins", 32)]);
        h.set_src_caps(caps);
        let out = h.push_and_pull(pattern_buffer(&info, 5)).unwrap();
        metas.push(HistogramMeta::read(&out).unwrap().unwrap());
    }
    assert_ne!(metas[0].counts, metas[1].counts);
}

#[test]
fn settings_and_resolution_can_change_mid_stream() {
    let mut h = harness_with(&[]);
    let caps = caps_for("RGB", 32, 24, None);
    let info = gst_video::VideoInfo::from_caps(&caps).unwrap();
    h.set_src_caps(caps);
    let out = h.push_and_pull(pattern_buffer(&info, 1)).unwrap();
    let meta = HistogramMeta::read(&out).unwrap().unwrap();
    // The element's defaults: the paper's bins and blur, in twelve strips of five cells,
    // following the light a gngmemory downstream measures.
    let defaults = HistogramParams {
        columns: 12,
        rows: 5,
        normalize: Normalize::Memory,
        ..HistogramParams::default()
    };
    assert_eq!(meta.params, defaults);
    assert_eq!(meta.counts.len(), 12 * 5 * 1000);
    assert_eq!(meta.pixels, 32 * 24);

    // Properties are mutable while playing.
    let element = h.element().unwrap();
    element.set_property("bins", 4u32);
    element.set_property("subsample", 2u32);
    element.set_property("columns", 2u32);
    let input = pattern_buffer(&info, 2);
    let params = HistogramParams {
        bins: 4,
        blur: 1,
        subsample: 2,
        columns: 2,
        rows: 5,
        normalize: Normalize::Memory,
    };
    let expected = expected_histogram(&input, &info, params, YuvToRgb::default());
    let out = h.push_and_pull(input).unwrap();
    let meta = HistogramMeta::read(&out).unwrap().unwrap();
    assert_eq!(meta, expected);
    assert_eq!(meta.pixels, 16 * 12);

    // A new resolution and format mid-stream.
    let caps = caps_for("NV12", 50, 10, Some("bt709"));
    let info = gst_video::VideoInfo::from_caps(&caps).unwrap();
    h.set_src_caps(caps);
    let input = pattern_buffer(&info, 3);
    let expected = expected_histogram(
        &input,
        &info,
        params,
        YuvToRgb::new(YuvMatrix::Bt709, YuvRange::Limited),
    );
    let out = h.push_and_pull(input).unwrap();
    assert_eq!(HistogramMeta::read(&out).unwrap().unwrap(), expected);
}

#[test]
fn the_decimation_follows_the_frame_size_unless_set() {
    // (format, width, height, max-samples, subsample set) and the decimation it must give.
    let cases = [
        ("I420", 1920, 1080, None, 0, 6),
        ("NV12", 1280, 720, None, 0, 4),
        ("RGB", 640, 480, None, 0, 2),
        ("RGB", 320, 240, None, 0, 1),
        // The budget holds exactly 320×240; one column more does not fit.
        ("RGB", 320, 240, None, 0, 1),
        ("RGB", 321, 240, None, 0, 2),
        ("I420", 3840, 2160, None, 0, 11),
        ("RGB", 1920, 1080, Some(307_200u64), 0, 3),
        ("RGB", 1920, 1080, Some(1000), 0, 16),
        // An explicit value wins, whatever the size.
        ("RGB", 1920, 1080, None, 1, 1),
        ("RGB", 64, 48, None, 4, 4),
    ];
    for (format, width, height, max_samples, subsample, expected) in cases {
        let mut h = harness_with(&[("subsample", subsample)]);
        if let Some(m) = max_samples {
            h.element().unwrap().set_property("max-samples", m);
        }
        let yuv = format != "RGB";
        let caps = caps_for(format, width, height, yuv.then_some("bt709"));
        let info = gst_video::VideoInfo::from_caps(&caps).unwrap();
        h.set_src_caps(caps);
        let input = pattern_buffer(&info, 5);
        let params = HistogramParams {
            columns: 12,
            rows: 5,
            normalize: Normalize::Memory,
            subsample: expected,
            ..HistogramParams::default()
        };
        let yuv = if yuv {
            YuvToRgb::new(YuvMatrix::Bt709, YuvRange::Limited)
        } else {
            YuvToRgb::default()
        };
        let want = expected_histogram(&input, &info, params, yuv);
        let meta = HistogramMeta::read(&h.push_and_pull(input).unwrap())
            .unwrap()
            .unwrap();
        let case =
            format!("{format} {width}×{height} max-samples {max_samples:?} subsample {subsample}");
        assert_eq!(meta.params.subsample, expected, "{case}");
        assert_eq!(
            meta.pixels,
            u64::from(width.div_ceil(expected) * height.div_ceil(expected)),
            "{case}"
        );
        assert!(meta == want, "{case}: not the reference's histogram");
    }

    // max-samples changed while playing: the next frame is decimated to it.
    let mut h = harness_with(&[]);
    let caps = caps_for("RGB", 1280, 720, None);
    let info = gst_video::VideoInfo::from_caps(&caps).unwrap();
    h.set_src_caps(caps);
    let pixels = |h: &mut gst_check::Harness| {
        let out = h.push_and_pull(pattern_buffer(&info, 6)).unwrap();
        HistogramMeta::read(&out).unwrap().unwrap().pixels
    };
    assert_eq!(pixels(&mut h), 320 * 180);
    h.element()
        .unwrap()
        .set_property("max-samples", 2_000_000u64);
    assert_eq!(pixels(&mut h), 1280 * 720);
}

#[test]
fn a_second_colorhist_replaces_the_meta_instead_of_adding_one() {
    common::init();
    let mut h = gst_check::Harness::new_parse("colorhist bins=4 ! colorhist bins=6");
    let caps = caps_for("RGB", 16, 16, None);
    let info = gst_video::VideoInfo::from_caps(&caps).unwrap();
    h.set_src_caps(caps);
    let out = h.push_and_pull(pattern_buffer(&info, 9)).unwrap();
    let n = out
        .iter_meta::<gst::Meta>()
        .filter(|m| {
            m.try_as_custom_meta()
                .is_some_and(|c| c.has_name("GstNoveltyHistogramMeta"))
        })
        .count();
    assert_eq!(n, 1);
    assert_eq!(HistogramMeta::read(&out).unwrap().unwrap().params.bins, 6);
}

#[test]
fn a_zoomed_frame_is_binned_into_the_wide_grid_s_cells_it_shows() {
    // A PTZ camera zoomed in twice shows the middle half of its wide view, each pixel of
    // which it draws four times: the cells of a 4×4 grid it shows whole (columns and rows 1
    // and 2) count what the wide frame's count there, the others nothing.
    let (w, h) = (96usize, 72usize);
    let colour = |x: usize, y: usize| [(x * 7 + y * 3) as u8, (y * 11) as u8, ((x ^ y) * 5) as u8];
    let image = |zoom: bool| {
        let mut rgb = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let (sx, sy) = if zoom {
                    (w / 4 + x / 2, h / 4 + y / 2)
                } else {
                    (x, y)
                };
                rgb[(y * w + x) * 3..][..3].copy_from_slice(&colour(sx, sy));
            }
        }
        gst::Buffer::from_mut_slice(rgb)
    };
    let props = [("columns", 4), ("rows", 4), ("blur", 0), ("subsample", 1)];
    let mut harness = harness_with(&props);
    harness.set_src_caps(caps_for("RGB", w as u32, h as u32, None));
    let wide = harness.push_and_pull(image(false)).unwrap();
    let wide = HistogramMeta::read(&wide).unwrap().unwrap();
    assert_eq!(wide.zoom, 1.0);
    let mut zoomed = image(true);
    let still = gstnovelty::core::pose::Pose {
        position: [0.0; 3],
        orientation: [0.0, 0.0, 0.0, 1.0],
    };
    let pose = gstnovelty::meta::PoseMeta::from_pose(&still, false).with_zoom(2.0);
    pose.add(zoomed.get_mut().unwrap()).unwrap();
    let out = harness.push_and_pull(zoomed).unwrap();
    let got = HistogramMeta::read(&out).unwrap().unwrap();
    assert_eq!(got.zoom, 2.0);
    assert_eq!(got.params, wide.params);
    let n = got.params.bins_per_strip();
    for k in 0..16 {
        let (r, c) = (k / 4, k % 4);
        let cell = &got.counts[k * n..(k + 1) * n];
        if (1..3).contains(&r) && (1..3).contains(&c) {
            // Every other pixel of the zoomed frame: each wide pixel once.
            assert_eq!(cell, &wide.counts[k * n..(k + 1) * n], "cell {k}");
        } else {
            assert!(cell.iter().all(|&v| v == 0), "cell {k} is out of view");
        }
    }
    assert_eq!(got.pixels, 4 * 24 * 18);
}

#[test]
fn unsupported_caps_are_refused_at_negotiation() {
    common::init();
    let colorhist = gst::ElementFactory::make("colorhist").build().unwrap();
    let sink = colorhist.static_pad("sink").unwrap();
    for bad in [
        "video/x-raw,format=GRAY8,width=16,height=16,framerate=30/1",
        "video/x-raw,format=Y41B,width=16,height=16,framerate=30/1",
        "video/x-raw,format=I420_12LE,width=16,height=16,framerate=30/1",
        "audio/x-raw,format=S16LE,rate=48000,channels=2,layout=interleaved",
    ] {
        let caps: gst::Caps = bad.parse().unwrap();
        assert!(!sink.query_accept_caps(&caps), "{bad} was accepted");
    }
    let good: gst::Caps = "video/x-raw,format=I420,width=16,height=16,framerate=30/1"
        .parse()
        .unwrap();
    assert!(sink.query_accept_caps(&good));
}

#[test]
fn properties_have_documented_ranges_and_defaults() {
    common::init();
    let colorhist = gst::ElementFactory::make("colorhist").build().unwrap();
    for (name, min, max, default) in [
        ("bins", 2, 32, 10),
        ("blur", 0, 3, 1),
        ("subsample", 0, 16, 0),
        ("columns", 1, 32, 12),
    ] {
        let pspec = colorhist.find_property(name).unwrap();
        let pspec = pspec.downcast_ref::<glib::ParamSpecUInt>().unwrap();
        assert_eq!(
            (pspec.minimum(), pspec.maximum(), pspec.default_value()),
            (min, max, default),
            "{name}"
        );
        assert!(
            pspec.flags().contains(gst::PARAM_FLAG_MUTABLE_PLAYING),
            "{name} should be changeable while playing"
        );
        assert_eq!(colorhist.property::<u32>(name), default);
    }
    let pspec = colorhist.find_property("max-samples").unwrap();
    let pspec = pspec.downcast_ref::<glib::ParamSpecUInt64>().unwrap();
    assert_eq!(
        (pspec.minimum(), pspec.default_value()),
        (1000, 76_800),
        "max-samples"
    );
    assert!(pspec.flags().contains(gst::PARAM_FLAG_MUTABLE_PLAYING));
    let pspec = colorhist.find_property("normalize").unwrap();
    assert!(pspec.flags().contains(gst::PARAM_FLAG_MUTABLE_PLAYING));
    let normalize = colorhist.property_value("normalize");
    let nick = |v: &glib::Value| v.get::<&glib::EnumValue>().unwrap().nick().to_string();
    assert_eq!(
        nick(&normalize),
        "memory",
        "following gngmemory's light by default"
    );
    let class = glib::EnumClass::with_type(pspec.value_type()).unwrap();
    let nicks: Vec<&str> = class.values().iter().map(|v| v.nick()).collect();
    assert_eq!(nicks, ["none", "gain", "memory"]);
}

#[test]
fn normalize_gain_brings_a_darker_frame_back_and_records_its_gain() {
    let caps = caps_for("RGB", 40, 30, None);
    let info = gst_video::VideoInfo::from_caps(&caps).unwrap();
    let mut h = harness_with(&[]);
    h.element()
        .unwrap()
        .set_property_from_str("normalize", "gain");
    h.set_src_caps(caps);
    let params = HistogramParams {
        normalize: Normalize::Gain,
        columns: 12,
        rows: 5,
        ..HistogramParams::default()
    };
    let bright = pattern_buffer(&info, 3);
    let mut metas = Vec::new();
    for light in [1.0, 0.6] {
        let data: Vec<u8> = bright
            .map_readable()
            .unwrap()
            .iter()
            .map(|&v| (f64::from(v) * light).round() as u8)
            .collect();
        let input = gst::Buffer::from_mut_slice(data);
        let expected = expected_histogram(&input, &info, params, YuvToRgb::default());
        let out = h.push_and_pull(input).unwrap();
        let meta = HistogramMeta::read(&out).unwrap().unwrap();
        assert_eq!(meta, expected, "light {light}");
        assert_eq!(meta.params.normalize, Normalize::Gain);
        metas.push(meta);
    }
    // The darker frame gets a gain 1/0.6 times as large (up to rounding of the pixels) ...
    let ratio = metas[1].gain.to_f64() / metas[0].gain.to_f64();
    assert!((ratio - 1.0 / 0.6).abs() < 0.02, "gain ratio {ratio}");
    // ... and a histogram close to the brighter one's: most pixels land in the same bins.
    let same: u32 = metas[0]
        .counts
        .iter()
        .zip(&metas[1].counts)
        .map(|(&a, &b)| a.min(b))
        .sum();
    assert!(
        same as f64 >= 0.8 * metas[0].pixels as f64,
        "{same} of {}",
        metas[0].pixels
    );
    // Without normalisation they share far fewer.
    h.element()
        .unwrap()
        .set_property_from_str("normalize", "none");
    let mut plain = Vec::new();
    for light in [1.0, 0.6] {
        let data: Vec<u8> = bright
            .map_readable()
            .unwrap()
            .iter()
            .map(|&v| (f64::from(v) * light).round() as u8)
            .collect();
        let out = h.push_and_pull(gst::Buffer::from_mut_slice(data)).unwrap();
        let meta = HistogramMeta::read(&out).unwrap().unwrap();
        assert_eq!(meta.gain, Gain::ONE);
        plain.push(meta.counts);
    }
    let plain_same: u32 = plain[0]
        .iter()
        .zip(&plain[1])
        .map(|(&a, &b)| a.min(b))
        .sum();
    assert!(
        plain_same < same / 2,
        "none shares {plain_same}, gain {same}"
    );
}

fn light_event<T: ToSendValue + Send>(gain: T) -> gst::Event {
    let mut s = gst::Structure::new_empty(gstnovelty::meta::LIGHT_EVENT_NAME);
    s.set_value("gain", gain.to_send_value());
    gst::event::CustomUpstream::new(s)
}

/// colorhist at its defaults on 40×30 frames of `format`, and the histogram parameters it
/// bins them with (`normalize=memory`).
fn memory_harness(format: &str) -> (gst_check::Harness, gst_video::VideoInfo, HistogramParams) {
    let caps = caps_for(format, 40, 30, None);
    let info = gst_video::VideoInfo::from_caps(&caps).unwrap();
    let mut h = harness_with(&[]);
    h.set_src_caps(caps);
    let params = HistogramParams {
        normalize: Normalize::Memory,
        columns: 12,
        rows: 5,
        ..HistogramParams::default()
    };
    (h, info, params)
}

#[test]
fn normalize_memory_bins_each_channel_with_the_balance_asked_from_downstream() {
    let (mut h, info, params) = memory_harness("I420");
    let frame = || pattern_buffer(&info, 4);
    let expected = |gain: Gain, balance: Balance| {
        common::with_core_frame(
            &frame(),
            &info,
            layout(info.format()),
            YuvToRgb::default(),
            |c| HistogramMeta::from(reference_histogram_balanced(c, params, gain, balance)),
        )
    };
    // A warmer light undone: less red, more blue, on top of a gain.
    let gain = Gain::nearest(1.05);
    let balance = Balance::nearest([0.9, 1.0, 1.12]);
    let mut s = gst::Structure::new_empty(gstnovelty::meta::LIGHT_EVENT_NAME);
    s.set("gain", gain.to_f64());
    s.set("balance", gst::Array::new(balance.to_f64()));
    assert!(h.push_upstream_event(gst::event::CustomUpstream::new(s)));
    let out = h.push_and_pull(frame()).unwrap();
    let meta = HistogramMeta::read(&out).unwrap().unwrap();
    assert_eq!((meta.gain, meta.balance), (gain, balance));
    assert_eq!(meta, expected(gain, balance));
    assert_ne!(meta.counts, expected(gain, Balance::ONE).counts);
    // The meta's structure carries it, and reads back.
    let raw =
        gst::meta::CustomMeta::from_buffer(&out, gstnovelty::meta::HISTOGRAM_META_NAME).unwrap();
    let factors: Vec<f64> = raw
        .structure()
        .get::<gst::Array>("balance")
        .unwrap()
        .iter()
        .map(|v| v.get::<f64>().unwrap())
        .collect();
    assert_eq!(factors, balance.to_f64());
    // A malformed balance leaves gain and balance as they were.
    for bad in [
        gst::Array::new([1.0, 1.0]),
        gst::Array::new([0.5, 1.0, 2.0]),
        gst::Array::new([1.0, 1.0, 1.1]),
    ] {
        let mut s = gst::Structure::new_empty(gstnovelty::meta::LIGHT_EVENT_NAME);
        s.set("gain", 2.0);
        s.set("balance", bad);
        h.push_upstream_event(gst::event::CustomUpstream::new(s));
        let out = h.push_and_pull(frame()).unwrap();
        let meta = HistogramMeta::read(&out).unwrap().unwrap();
        assert_eq!((meta.gain, meta.balance), (gain, balance));
    }
    // A request without a balance asks for none.
    h.push_upstream_event(light_event(1.0));
    let out = h.push_and_pull(frame()).unwrap();
    let meta = HistogramMeta::read(&out).unwrap().unwrap();
    assert_eq!((meta.gain, meta.balance), (Gain::ONE, Balance::ONE));
    assert!(!raw_has_balance(&out));
}

fn raw_has_balance(buffer: &gst::BufferRef) -> bool {
    gst::meta::CustomMeta::from_buffer(buffer, gstnovelty::meta::HISTOGRAM_META_NAME)
        .unwrap()
        .structure()
        .has_field("balance")
}

#[test]
fn normalize_memory_bins_with_the_gain_asked_from_downstream() {
    let (mut h, info, params) = memory_harness("RGB");
    // A frame 12 % brighter than `pattern_buffer`'s, with its highlights clipped.
    let brighter: Vec<u8> = pattern_buffer(&info, 4)
        .map_readable()
        .unwrap()
        .iter()
        .map(|&v| (f64::from(v) * 1.12).round().min(255.0) as u8)
        .collect();
    assert!(brighter.iter().filter(|&&v| v == 255).count() > 100);
    let frame = || gst::Buffer::from_slice(brighter.clone());
    let expected = |gain: Gain| {
        common::with_core_frame(
            &frame(),
            &info,
            layout(info.format()),
            YuvToRgb::default(),
            |c| HistogramMeta::from(reference_histogram_with(c, params, gain)),
        )
    };
    // Until asked, the gain is 1.
    let out = h.push_and_pull(frame()).unwrap();
    let meta = HistogramMeta::read(&out).unwrap().unwrap();
    assert_eq!(
        (meta.params.normalize, meta.gain),
        (Normalize::Memory, Gain::ONE)
    );
    assert_eq!(meta, expected(Gain::ONE));
    // Asked for 1/1.12, the next frames are binned with it (saturated windows staying in the
    // top bin), and the meta records it.
    assert!(h.push_upstream_event(light_event(1.0 / 1.12)));
    let wanted = Gain::undoing(1.12);
    for _ in 0..2 {
        let out = h.push_and_pull(frame()).unwrap();
        let meta = HistogramMeta::read(&out).unwrap().unwrap();
        assert_eq!(meta.gain, wanted);
        assert_eq!(meta, expected(wanted));
    }
    // A malformed request is ignored: the gain stays.
    for bad in [
        light_event(-1.0),
        light_event(f64::NAN),
        light_event("bright"),
    ] {
        h.push_upstream_event(bad);
        let out = h.push_and_pull(frame()).unwrap();
        assert_eq!(HistogramMeta::read(&out).unwrap().unwrap().gain, wanted);
    }
    // A request beyond 4 is held at 4; with normalize=none the request is not used.
    h.push_upstream_event(light_event(10.0));
    let out = h.push_and_pull(frame()).unwrap();
    assert_eq!(HistogramMeta::read(&out).unwrap().unwrap().gain, Gain::MAX);
    h.element()
        .unwrap()
        .set_property_from_str("normalize", "none");
    let out = h.push_and_pull(frame()).unwrap();
    let meta = HistogramMeta::read(&out).unwrap().unwrap();
    assert_eq!(
        (meta.params.normalize, meta.gain),
        (Normalize::None, Gain::ONE)
    );
}

#[test]
fn videotestsrc_pipeline_runs_to_eos_with_a_meta_on_every_frame() {
    common::init();
    let pipeline = common::launch(
        "videotestsrc num-buffers=12 pattern=smpte ! video/x-raw,format=NV12,width=320,height=240 \
         ! colorhist subsample=2 ! appsink name=sink sync=false",
    );
    let sink = common::app_sink(&pipeline, "sink");
    pipeline.set_state(gst::State::Playing).unwrap();
    let mut frames = 0;
    while let Ok(sample) = sink.pull_sample() {
        let buffer = sample.buffer().unwrap();
        let meta = HistogramMeta::read(buffer).unwrap().unwrap();
        assert_eq!(meta.pixels, 160 * 120);
        // SMPTE bars: white, yellow, cyan, green, magenta, red, blue and black all appear.
        let used = meta.counts.iter().filter(|&&c| c > 0).count();
        assert!(used >= 8, "only {used} bins used");
        frames += 1;
    }
    assert_eq!(frames, 12);
    let bus = pipeline.bus().unwrap();
    let msg = bus
        .timed_pop_filtered(
            gst::ClockTime::from_seconds(5),
            &[gst::MessageType::Eos, gst::MessageType::Error],
        )
        .unwrap();
    assert_eq!(msg.type_(), gst::MessageType::Eos);
    pipeline.set_state(gst::State::Null).unwrap();
}
