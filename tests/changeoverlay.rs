// SPDX-License-Identifier: MPL-2.0
// changeoverlay: synthetic frames whose expected histogram is that of the unchanged scene, with
// a coloured patch added; the element must find exactly the patch, in every mode and layout.

mod common;

use gst::prelude::*;
use gst_video::prelude::*;
use gstnovelty::core::colour::{YuvMatrix, YuvRange, YuvToRgb};
use gstnovelty::core::frame::PixelFormat;
use gstnovelty::core::histogram::{
    Balance, Gain, Histogram, HistogramParams, Histogrammer, Normalize,
};
use gstnovelty::core::paint::{FrameMut, paint};
use gstnovelty::meta::{HistogramMeta, ScoreMeta, StripScore, UnpaintedMeta};

const W: u32 = 48;
const H: u32 = 32;
const RED: [u8; 3] = [240, 20, 20];

fn params() -> HistogramParams {
    HistogramParams {
        bins: 8,
        blur: 0,
        subsample: 1,
        columns: 1,
        rows: 1,
        normalize: Normalize::None,
    }
}

fn layout(format: &str) -> PixelFormat {
    match format {
        "RGB" => PixelFormat::Rgb,
        "BGRx" => PixelFormat::Bgrx,
        "I420" => PixelFormat::I420,
        "NV12" => PixelFormat::Nv12,
        "NV21" => PixelFormat::Nv21,
        "YUY2" => PixelFormat::Yuy2,
        "Y42B" => PixelFormat::Y42b,
        "Y444" => PixelFormat::Y444,
        "I420_10LE" => PixelFormat::I420_10le,
        "P010_10LE" => PixelFormat::P010,
        other => panic!("{other}"),
    }
}

/// Every layout the element reads that differs in where it keeps its samples.
const LAYOUTS: [&str; 10] = [
    "RGB",
    "BGRx",
    "I420",
    "NV12",
    "NV21",
    "YUY2",
    "Y42B",
    "Y444",
    "I420_10LE",
    "P010_10LE",
];

/// The pixels that share one chroma sample, horizontally and vertically.
fn chroma_block(format: &str) -> (u32, u32) {
    match format {
        "I420" | "NV12" | "NV21" | "I420_10LE" | "P010_10LE" => (2, 2),
        "YUY2" | "Y42B" => (2, 1),
        _ => (1, 1),
    }
}

fn info(format: &str) -> gst_video::VideoInfo {
    common::init();
    let caps: gst::Caps = format!(
        "video/x-raw,format={format},width={W},height={H},framerate=10/1,colorimetry=bt601"
    )
    .parse()
    .unwrap();
    gst_video::VideoInfo::from_caps(&caps).unwrap()
}

/// The scene: left half light grey, right half dark blue; then `patches` of RED on top.
fn scene(format: &str, patches: &[[u32; 4]]) -> gst::Buffer {
    scene_lit(format, patches, RED, [1.0; 3])
}

/// The scene with patches of `patch` colour, every colour multiplied by `light`.
/// `light` scales each channel (R, G, B): a brighter or darker light, or one of another colour.
fn scene_lit(format: &str, patches: &[[u32; 4]], patch: [u8; 3], light: [f64; 3]) -> gst::Buffer {
    let info = info(format);
    let mut buffer = gst::Buffer::with_size(info.size()).unwrap();
    {
        let b = buffer.get_mut().unwrap();
        let mut frame = gst_video::VideoFrameRef::from_buffer_ref_writable(b, &info).unwrap();
        let n = frame.n_planes() as usize;
        let strides: Vec<usize> = frame.plane_stride()[..n]
            .iter()
            .map(|&s| s as usize)
            .collect();
        let planes: Vec<&mut [u8]> = frame.planes_data_mut().into_iter().take(n).collect();
        let mut f = FrameMut {
            format: layout(format),
            width: W as usize,
            height: H as usize,
            planes,
            strides,
        };
        let inside = |i: usize| {
            let (x, y) = ((i % W as usize) as u32, (i / W as usize) as u32);
            patches
                .iter()
                .any(|&[x0, y0, x1, y1]| (x0..x1).contains(&x) && (y0..y1).contains(&y))
        };
        let palette = [[200, 200, 200], [30, 30, 150], patch].map(|c: [u8; 3]| {
            std::array::from_fn(|k| (f64::from(c[k]) * light[k]).round().min(255.0) as u8)
        });
        paint(
            &mut f,
            &palette,
            1.0,
            YuvMatrix::Bt601,
            YuvRange::Limited,
            |i| {
                Some(if inside(i) {
                    2
                } else if i % W as usize >= W as usize / 2 {
                    1
                } else {
                    0
                })
            },
        )
        .unwrap();
    }
    buffer
}

fn histogram_of(buffer: &gst::Buffer, format: &str) -> Vec<u32> {
    histogram_with(buffer, format, params(), Gain::ONE).counts
}

/// The histogram of `buffer` with `params`, binned with gain `requested` if they follow the
/// memory's light.
fn histogram_with(
    buffer: &gst::Buffer,
    format: &str,
    params: HistogramParams,
    requested: Gain,
) -> Histogram {
    histogram_balanced(buffer, format, params, requested, Balance::ONE)
}

/// `histogram_with`, each channel binned with `balance` on top of the gain.
fn histogram_balanced(
    buffer: &gst::Buffer,
    format: &str,
    params: HistogramParams,
    requested: Gain,
    balance: Balance,
) -> Histogram {
    common::with_core_frame(buffer, &info(format), layout(format), yuv(), |core| {
        let mut h = Histogrammer::new(params).unwrap();
        h.set_requested_gain(requested);
        h.set_requested_balance(balance);
        h.compute(core)
    })
}

fn yuv() -> YuvToRgb {
    YuvToRgb::new(YuvMatrix::Bt601, YuvRange::Limited)
}

/// A frame of `format` with `patches`, carrying its histogram and a score meta whose expected
/// histogram is the unchanged scene's.
fn frame_with_metas(format: &str, patches: &[[u32; 4]], changed: bool, pts_ms: u64) -> gst::Buffer {
    let mut buffer = scene(format, patches);
    let actual = histogram_of(&buffer, format);
    let expected = histogram_of(&scene(format, &[]), format);
    let b = buffer.get_mut().unwrap();
    b.set_pts(gst::ClockTime::from_mseconds(pts_ms));
    HistogramMeta {
        params: params(),
        pixels: u64::from(W * H),
        counts: actual.into(),
        gain: Gain::ONE,
        balance: Balance::ONE,
        zoom: 1.0,
    }
    .add(b)
    .unwrap();
    ScoreMeta {
        score: 1.0,
        threshold: 0.5,
        changed,
        unit: 0,
        expected: expected.iter().map(|&c| c as f32).collect(),
        alarm: false,
        strips: Vec::new(),
        light: 1.0,
        threshold_rule: gstnovelty::core::detector::ThresholdSource::Fixed,
        ..ScoreMeta::default()
    }
    .add(b)
    .unwrap();
    buffer
}

fn harness(format: &str, props: &str) -> gst_check::Harness {
    common::init();
    let mut h = gst_check::Harness::new_parse(&format!("changeoverlay name=overlay {props}"));
    h.set_src_caps_str(&format!(
        "video/x-raw,format={format},width={W},height={H},framerate=10/1,colorimetry=bt601"
    ));
    h
}

/// The RGB value of pixel (x, y) of an output buffer.
fn rgb_at(buffer: &gst::Buffer, format: &str, x: u32, y: u32) -> [u8; 3] {
    common::with_core_frame(buffer, &info(format), layout(format), yuv(), |core| {
        core.rgb_at(x as usize, y as usize)
    })
}

/// The 8-bit luma of a YUV pixel.
fn luma_at(buffer: &gst::Buffer, format: &str, x: u32, y: u32) -> u8 {
    common::with_core_frame(buffer, &info(format), layout(format), yuv(), |core| {
        core.yuv_at(x as usize, y as usize).0
    })
}

fn in_patch(x: u32, y: u32, p: [u32; 4]) -> bool {
    (p[0]..p[2]).contains(&x) && (p[1]..p[3]).contains(&y)
}

const PATCH: [u32; 4] = [6, 4, 18, 14];

/// The pixels `mode=mask` marks when a frame under `light` (R, G, B), with a yellow patch, is
/// compared with the memory of the scene under the normal light, both binned with `normalize`.
fn mask_under_light(format: &str, normalize: Normalize, light: [f64; 3]) -> Vec<bool> {
    let params = HistogramParams {
        normalize,
        ..params()
    };
    // Yellow as bright as the grey it covers, so the patch barely moves the frame's mean.
    let yellow = [250, 250, 100];
    let expected = histogram_with(&scene(format, &[]), format, params, Gain::ONE);
    let mut buffer = scene_lit(format, &[PATCH], yellow, light);
    // With normalize=memory, the gain and the balance gngmemory would ask for: the light and
    // its colour undone.
    let brightness = light.iter().product::<f64>().cbrt();
    let undo = Gain::undoing(brightness);
    let balance = Balance::nearest(light.map(|l| 1.0 / l));
    let actual = histogram_balanced(&buffer, format, params, undo, balance);
    let b = buffer.get_mut().unwrap();
    HistogramMeta::from(actual).add(b).unwrap();
    ScoreMeta {
        score: 1.0,
        threshold: 0.5,
        changed: true,
        unit: 0,
        expected: expected.counts.iter().map(|&c| c as f32).collect(),
        alarm: false,
        strips: Vec::new(),
        light: 1.0,
        threshold_rule: gstnovelty::core::detector::ThresholdSource::Fixed,
        ..ScoreMeta::default()
    }
    .add(b)
    .unwrap();
    let mut h = harness(format, "mode=mask");
    let out = h.push_and_pull(buffer).unwrap();
    (0..W * H)
        .map(|i| rgb_at(&out, format, i % W, i / W).iter().all(|&c| c > 240))
        .collect()
}

#[test]
fn the_mask_follows_the_histograms_gain_under_other_light() {
    for format in ["RGB", "BGRx"] {
        // 30 % darker: the grey and the blue fall into other bins as they are, but not after
        // the gain that brings the frame back to the memory's brightness.
        let gain = mask_under_light(format, Normalize::Gain, [0.7; 3]);
        for (i, &marked) in gain.iter().enumerate() {
            let (x, y) = (i as u32 % W, i as u32 / W);
            assert_eq!(marked, in_patch(x, y, PATCH), "{format} gain ({x},{y})");
        }
        // So does the gain gngmemory asks for (normalize=memory), darker or brighter, and its
        // balance under a light of another colour (warmer, cooler).
        for light in [[0.7; 3], [1.15; 3], [1.1, 1.0, 0.85], [0.92, 1.0, 1.12]] {
            let memory = mask_under_light(format, Normalize::Memory, light);
            for (i, &marked) in memory.iter().enumerate() {
                let (x, y) = (i as u32 % W, i as u32 / W);
                assert_eq!(
                    marked,
                    in_patch(x, y, PATCH),
                    "{format} memory, light {light:?} ({x},{y})"
                );
            }
        }
        // Without normalisation the whole darkened grey half is "changed".
        let none = mask_under_light(format, Normalize::None, [0.7; 3]);
        let marked = none.iter().filter(|&&m| m).count();
        assert!(
            marked >= (W * H / 2) as usize,
            "{format} none: {marked} pixels"
        );
    }
}

#[test]
fn mask_mode_marks_exactly_the_patch_in_every_layout() {
    for format in LAYOUTS {
        let (bx, by) = chroma_block(format);
        let mut h = harness(format, "mode=mask");
        let out = h
            .push_and_pull(frame_with_metas(format, &[PATCH], true, 0))
            .unwrap();
        for y in 0..H {
            for x in 0..W {
                let px = rgb_at(&out, format, x, y);
                let white = px.iter().all(|&c| c > 240);
                let black = px.iter().all(|&c| c < 15);
                if x % bx != 0 || y % by != 0 {
                    // Chroma is shared by a block of pixels and painted from the top-left one:
                    // judge the others by their luma.
                    let luma = luma_at(&out, format, x, y);
                    assert_eq!(
                        luma == 235,
                        in_patch(x, y, PATCH),
                        "{format} ({x},{y}) Y {luma}"
                    );
                    assert_eq!(
                        luma == 16,
                        !in_patch(x, y, PATCH),
                        "{format} ({x},{y}) Y {luma}"
                    );
                    continue;
                }
                assert_eq!(white, in_patch(x, y, PATCH), "{format} ({x},{y}) = {px:?}");
                assert_eq!(black, !in_patch(x, y, PATCH), "{format} ({x},{y}) = {px:?}");
            }
        }
    }
}

#[test]
fn overlay_mode_paints_the_patch_green_and_leaves_the_rest() {
    for format in LAYOUTS {
        let mut h = harness(format, "mode=overlay");
        let input = frame_with_metas(format, &[PATCH], true, 0);
        let before = input.copy_deep().unwrap();
        let out = h.push_and_pull(input).unwrap();
        for y in (0..H).step_by(2) {
            for x in (0..W).step_by(2) {
                let px = rgb_at(&out, format, x, y);
                if in_patch(x, y, PATCH) {
                    assert!(
                        px[1] > 200 && px[0] < 40 && px[2] < 40,
                        "{format} ({x},{y}) = {px:?}"
                    );
                } else {
                    assert_eq!(px, rgb_at(&before, format, x, y), "{format} ({x},{y})");
                }
            }
        }
    }
}

#[test]
fn heatmap_mode_is_dark_where_the_excess_is_large() {
    for format in ["RGB", "I420", "Y444", "P010_10LE"] {
        let mut h = harness(format, "mode=heatmap");
        let out = h
            .push_and_pull(frame_with_metas(format, &[PATCH], true, 0))
            .unwrap();
        let patch = rgb_at(&out, format, 8, 6);
        let outside = rgb_at(&out, format, 40, 28);
        assert!(patch[0] < 10, "{format}: patch {patch:?}");
        // Bins that lost pixels to the patch have no excess: white.
        assert!(outside[0] > 245, "{format}: outside {outside:?}");
    }
}

#[test]
fn regions_come_out_as_roi_metas_and_a_message_and_specks_are_dropped() {
    let mut h = harness("RGB", "min-area=20");
    let bus = gst::Bus::new();
    h.element().unwrap().set_bus(Some(&bus));
    // The patch (120 pixels) and a 4×4 speck (16 pixels, under min-area).
    let speck = [40, 24, 44, 28];
    let out = h
        .push_and_pull(frame_with_metas("RGB", &[PATCH, speck], true, 300))
        .unwrap();
    let rois: Vec<(u32, u32, u32, u32)> = out
        .iter_meta::<gst_video::VideoRegionOfInterestMeta>()
        .map(|m| {
            assert_eq!(m.roi_type(), "novelty-change");
            m.rect()
        })
        .collect();
    assert_eq!(rois, vec![(6, 4, 12, 10)]);
    let msg = bus
        .pop_filtered(&[gst::MessageType::Element])
        .expect("a message");
    let s = msg.structure().unwrap();
    assert_eq!(s.name(), "novelty-regions");
    assert_eq!(s.get::<u64>("timestamp").unwrap(), 300_000_000);
    let regions = s.get::<gst::List>("regions").unwrap();
    assert_eq!(regions.len(), 1);
    let r = regions
        .iter()
        .next()
        .unwrap()
        .get::<gst::Structure>()
        .unwrap();
    assert_eq!(
        (
            r.get::<u32>("x").unwrap(),
            r.get::<u32>("y").unwrap(),
            r.get::<u32>("width").unwrap(),
            r.get::<u32>("height").unwrap(),
            r.get::<u32>("area").unwrap()
        ),
        (6, 4, 12, 10, 120)
    );
    assert!(
        bus.pop_filtered(&[gst::MessageType::Element]).is_none(),
        "one message a frame"
    );
}

/// The frame's bytes, plane by plane, each row without its padding.
fn frame_bytes(buffer: &gst::BufferRef, format: &str) -> Vec<Vec<u8>> {
    let info = info(format);
    let frame = gst_video::VideoFrameRef::from_buffer_ref_readable(buffer, &info).unwrap();
    (0..frame.n_planes())
        .map(|p| {
            let (rows, row_bytes) = layout(format).plane_extent(p as usize, W as usize, H as usize);
            let stride = frame.plane_stride()[p as usize] as usize;
            let data = frame.plane_data(p).unwrap();
            (0..rows)
                .flat_map(|y| &data[y * stride..y * stride + row_bytes])
                .copied()
                .collect()
        })
        .collect()
}

#[test]
fn asked_by_a_snapshot_taker_it_keeps_what_it_paints_over_exactly() {
    for format in LAYOUTS {
        for props in ["mode=overlay draw-boxes=true", "mode=mask", "mode=heatmap"] {
            let mut h = harness(format, props);
            // Not asked: nothing kept.
            let out = h
                .push_and_pull(frame_with_metas(format, &[PATCH], true, 0))
                .unwrap();
            assert!(
                UnpaintedMeta::read(&out).unwrap().is_none(),
                "{format} {props}"
            );
            assert!(h.push_upstream_event(gstnovelty::meta::keep_unpainted_event()));
            let input = frame_with_metas(format, &[PATCH], true, 100);
            let before = frame_bytes(&input, format);
            let mut out = h.push_and_pull(input).unwrap();
            assert_ne!(
                frame_bytes(&out, format),
                before,
                "{format} {props}: painted"
            );
            let meta = UnpaintedMeta::read(&out).unwrap().expect("kept");
            assert_eq!(
                (meta.width, meta.height, meta.format.as_str()),
                (W, H, format)
            );
            let info = info(format);
            let mut frame =
                gst_video::VideoFrameRef::from_buffer_ref_writable(out.make_mut(), &info).unwrap();
            let n = frame.n_planes() as usize;
            let strides: Vec<usize> = frame.plane_stride()[..n]
                .iter()
                .map(|&s| s as usize)
                .collect();
            let mut target = FrameMut {
                format: layout(format),
                width: W as usize,
                height: H as usize,
                planes: frame.planes_data_mut().into_iter().take(n).collect(),
                strides,
            };
            meta.unpainted.restore(&mut target).unwrap();
            drop(frame);
            assert_eq!(
                frame_bytes(&out, format),
                before,
                "{format} {props}: had back"
            );
        }
    }
}

#[test]
fn boxes_are_drawn_around_regions() {
    let mut h = harness("RGB", "draw-boxes=true color=0xffff00ff alpha=0");
    let out = h
        .push_and_pull(frame_with_metas("RGB", &[PATCH], true, 0))
        .unwrap();
    // alpha 0 leaves the region itself alone; the box outline is opaque magenta.
    assert_eq!(rgb_at(&out, "RGB", 6, 4), [255, 0, 255]);
    assert_eq!(rgb_at(&out, "RGB", 17, 13), [255, 0, 255]);
    assert_eq!(rgb_at(&out, "RGB", 10, 8), RED);
}

#[test]
fn a_one_frame_flicker_is_dropped_with_persistence() {
    let mut h = harness("RGB", "persistence=2 mode=mask");
    let count = |b: &gst::Buffer| {
        b.iter_meta::<gst_video::VideoRegionOfInterestMeta>()
            .count()
    };
    let out = h
        .push_and_pull(frame_with_metas("RGB", &[PATCH], true, 0))
        .unwrap();
    assert_eq!(count(&out), 0, "the first frame of a change is held back");
    let out = h
        .push_and_pull(frame_with_metas("RGB", &[], true, 100))
        .unwrap();
    assert_eq!(count(&out), 0);
    let out = h
        .push_and_pull(frame_with_metas("RGB", &[PATCH], true, 200))
        .unwrap();
    assert_eq!(count(&out), 0, "a flicker");
    let out = h
        .push_and_pull(frame_with_metas("RGB", &[PATCH], true, 300))
        .unwrap();
    assert_eq!(count(&out), 1, "held two frames");
}

#[test]
fn unchanged_frames_and_frames_without_a_score_pass_untouched() {
    let mut h = harness("RGB", "");
    let input = frame_with_metas("RGB", &[PATCH], false, 0);
    let before = input.map_readable().unwrap().to_vec();
    let out = h.push_and_pull(input).unwrap();
    assert_eq!(out.map_readable().unwrap().as_slice(), before.as_slice());
    assert_eq!(
        out.iter_meta::<gst_video::VideoRegionOfInterestMeta>()
            .count(),
        0
    );

    // always=true marks it anyway.
    h.find_element("changeoverlay")
        .unwrap()
        .set_property("always", true);
    let out = h
        .push_and_pull(frame_with_metas("RGB", &[PATCH], false, 100))
        .unwrap();
    assert_eq!(
        out.iter_meta::<gst_video::VideoRegionOfInterestMeta>()
            .count(),
        1
    );

    let plain = scene("RGB", &[PATCH]);
    let before = plain.map_readable().unwrap().to_vec();
    let out = h.push_and_pull(plain).unwrap();
    assert_eq!(out.map_readable().unwrap().as_slice(), before.as_slice());
}

#[test]
fn scored_by_strips_only_the_changed_strips_are_marked() {
    let params = HistogramParams {
        columns: 2,
        ..params()
    };
    let right = [30, 4, 42, 14];
    let marked = |strip_scores: &[f32]| {
        let mut buffer = scene("RGB", &[PATCH, right]);
        let actual = histogram_with(&buffer, "RGB", params, Gain::ONE);
        let expected = histogram_with(&scene("RGB", &[]), "RGB", params, Gain::ONE);
        let b = buffer.get_mut().unwrap();
        HistogramMeta::from(actual).add(b).unwrap();
        ScoreMeta {
            score: 2.0,
            threshold: 0.5,
            changed: true,
            unit: 0,
            expected: expected.counts.iter().map(|&c| c as f32).collect(),
            alarm: true,
            strips: strip_scores
                .iter()
                .enumerate()
                .map(|(k, &score)| StripScore {
                    score,
                    unit: 0,
                    strip: k as u32,
                })
                .collect(),
            light: 1.0,
            threshold_rule: gstnovelty::core::detector::ThresholdSource::Fixed,
            ..ScoreMeta::default()
        }
        .add(b)
        .unwrap();
        let mut h = harness("RGB", "mode=mask");
        let out = h.push_and_pull(buffer).unwrap();
        let white = |x, y| rgb_at(&out, "RGB", x, y).iter().all(|&c| c > 240);
        (white(10, 8), white(35, 8))
    };
    // Both patches are new colours; only the strip over the threshold is marked.
    assert_eq!(marked(&[2.0, 0.1]), (true, false));
    assert_eq!(marked(&[0.1, 2.0]), (false, true));
    assert_eq!(marked(&[2.0, 0.9]), (true, true));
    // Strip scores that do not fit the histogram are not trusted: every strip is marked.
    assert_eq!(marked(&[2.0, 0.1, 0.1]), (true, true));
}

#[test]
fn unexplored_cells_are_not_painted() {
    // Both patches are new colours and both strips over the threshold; the right-hand strip
    // is a part of the world no unit near the frame saw (unexplored): nothing is marked there.
    let params = HistogramParams {
        columns: 2,
        ..params()
    };
    let marked = |coverage: Vec<f32>| {
        let mut buffer = scene("RGB", &[PATCH, [30, 4, 42, 14]]);
        let actual = histogram_with(&buffer, "RGB", params, Gain::ONE);
        let expected = histogram_with(&scene("RGB", &[]), "RGB", params, Gain::ONE);
        let b = buffer.get_mut().unwrap();
        HistogramMeta::from(actual).add(b).unwrap();
        let explored = coverage.iter().filter(|&&c| c >= 1.0).count() as f64 / 2.0;
        ScoreMeta {
            score: 2.0,
            threshold: 0.5,
            changed: true,
            expected: expected.counts.iter().map(|&c| c as f32).collect(),
            alarm: true,
            strips: (0..2)
                .map(|k| StripScore {
                    score: 2.0,
                    unit: 0,
                    strip: k,
                })
                .collect(),
            light: 1.0,
            threshold_rule: gstnovelty::core::detector::ThresholdSource::Fixed,
            state: gstnovelty::core::detector::Judgement::Changed,
            coverage,
            explored,
            ..ScoreMeta::default()
        }
        .add(b)
        .unwrap();
        let mut h = harness("RGB", "mode=mask");
        let out = h.push_and_pull(buffer).unwrap();
        let white = |x, y| rgb_at(&out, "RGB", x, y).iter().all(|&c| c > 240);
        (white(10, 8), white(35, 8))
    };
    assert_eq!(marked(Vec::new()), (true, true));
    assert_eq!(marked(vec![1.0, 0.4]), (true, false));
    assert_eq!(marked(vec![0.0, 1.0]), (false, true));
}

#[test]
fn a_zoomed_frame_is_painted_where_the_cells_it_shows_lie() {
    // A PTZ camera's frame at zoom 1.6 on a 4×4 grid: it shows columns and rows 1–2, the
    // pixels 5..43 × 3..29 (`view_pixels`), binned as colorhist bins them. A patch inside
    // them is found where it is; a red corner outside them, whose colour is the patch's, is
    // in no cell the frame shows and stays unpainted, as does everything else outside.
    use gstnovelty::core::histogram::{GridView, ZoomedHistogrammer, view_pixels};
    let params = HistogramParams {
        columns: 4,
        rows: 4,
        ..params()
    };
    let zoom = 1.6;
    let view = GridView::at_zoom(&params, zoom);
    let (xs, ys) = view_pixels(&params, &view, zoom, W as usize, H as usize);
    assert_eq!((xs.clone(), ys.clone()), (5..43, 3..29));
    let corner = [0, 29, 4, 32];
    // Away from the window's edges, where a neighbourhood of the density mask is cut short.
    let patch = [10, 8, 22, 18];
    for format in ["RGB", "I420"] {
        let zoomed = |buffer: &gst::Buffer| {
            common::with_core_frame(buffer, &info(format), layout(format), yuv(), |core| {
                ZoomedHistogrammer::default()
                    .compute(core, params, zoom, Gain::ONE, Balance::ONE)
                    .unwrap()
                    .expect("zoomed")
                    .0
            })
        };
        let expected = zoomed(&scene(format, &[corner]));
        for mode in ["mask", "overlay", "heatmap"] {
            let mut buffer = scene(format, &[patch, corner]);
            let actual = zoomed(&buffer);
            let b = buffer.get_mut().unwrap();
            HistogramMeta {
                zoom,
                ..HistogramMeta::from(actual)
            }
            .add(b)
            .unwrap();
            ScoreMeta {
                score: 1.0,
                threshold: 0.5,
                changed: true,
                expected: expected.counts.iter().map(|&c| c as f32).collect(),
                threshold_rule: gstnovelty::core::detector::ThresholdSource::Fixed,
                ..ScoreMeta::default()
            }
            .add(b)
            .unwrap();
            let mut h = harness(format, &format!("mode={mode}"));
            let out = h.push_and_pull(buffer).unwrap();
            let rois: Vec<(u32, u32, u32, u32)> = out
                .iter_meta::<gst_video::VideoRegionOfInterestMeta>()
                .map(|m| m.rect())
                .collect();
            assert_eq!(rois, vec![(10, 8, 12, 10)], "{format} {mode}");
            let scene = scene(format, &[patch, corner]);
            for y in (0..H).step_by(2) {
                for x in (0..W).step_by(2) {
                    let (px, was) = (rgb_at(&out, format, x, y), rgb_at(&scene, format, x, y));
                    let in_window = xs.contains(&(x as usize)) && ys.contains(&(y as usize));
                    match mode {
                        "mask" => {
                            let white = px.iter().all(|&c| c > 240);
                            assert_eq!(white, in_patch(x, y, patch), "{format} ({x},{y}) {px:?}");
                        }
                        "overlay" => {
                            assert_eq!(
                                px != was,
                                in_patch(x, y, patch),
                                "{format} {mode} ({x},{y}) {px:?}"
                            );
                        }
                        _ => {
                            // Dark on the patch, white elsewhere in the window and outside it.
                            let white = px.iter().all(|&c| c > 240);
                            assert_eq!(
                                !white,
                                in_patch(x, y, patch),
                                "{format} {mode} ({x},{y}) {px:?} in window {in_window}"
                            );
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn forged_metas_that_do_not_fit_the_frame_never_panic() {
    // Metas written by an application, consistent in themselves but not with the frame: more
    // strips than the frame has columns, strip and unit indices far out of range, an expected
    // histogram of zeros, a strip score for every other strip.
    let bins_per_strip = 8usize.pow(3);
    for columns in [W + 16, 1000] {
        for mode in ["mask", "overlay", "heatmap"] {
            let params = HistogramParams {
                columns,
                ..params()
            };
            let strips = columns as usize;
            let mut counts = vec![0u32; strips * bins_per_strip];
            counts[0] = W * H;
            let mut buffer = scene("RGB", &[PATCH]);
            let b = buffer.get_mut().unwrap();
            HistogramMeta {
                params,
                pixels: u64::from(W * H),
                counts: counts.into(),
                gain: Gain::ONE,
                balance: Balance::ONE,
                zoom: 1.0,
            }
            .add(b)
            .unwrap();
            ScoreMeta {
                score: 3.0,
                threshold: 0.5,
                changed: true,
                unit: u32::MAX,
                expected: vec![0.0; strips * bins_per_strip],
                alarm: true,
                strips: (0..strips / 2)
                    .map(|k| StripScore {
                        score: 2.0,
                        unit: u32::MAX - k as u32,
                        strip: 1_000_000_000 + k as u32,
                    })
                    .collect(),
                light: 1.0,
                threshold_rule: gstnovelty::core::detector::ThresholdSource::Fixed,
                ..ScoreMeta::default()
            }
            .add(b)
            .unwrap();
            let mut h = harness("RGB", &format!("mode={mode} draw-boxes=true"));
            let out = h
                .push_and_pull(buffer)
                .unwrap_or_else(|e| panic!("{columns} columns, {mode}: {e:?}"));
            assert_eq!(out.size(), (W * H * 3) as usize);
        }
    }
}
