// SPDX-License-Identifier: MPL-2.0
// changeoverlay on 1920×1080 (target: a changed frame ≤ 1.5 ms; a frame judged unchanged ≤
// 0.05 ms), with colorhist's histogram of the same frame as the reference cost in the same run:
// - a changed frame in overlay mode (bins of the flagged strips, mask, regions, paint), its
//   object in 2 of the 12 strips, only those strips flagged as gngmemory's default strip
//   scoring makes them; and the worst case, a new colour in every strip (as with
//   `scoring=whole` or `always=true`), where every pixel is binned; each with the paper's
//   mask (`method=paper`) and the default's (`method=density`);
// - the same through the element (also keeping what it paints over, as changeevents' clean
//   snapshots ask), and a frame judged unchanged;
// - the three ways to a clean snapshot: the painted boxes kept, the whole frame copied, the
//   regions found a second time.
//
//     cargo bench --bench changeoverlay

use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use gst::prelude::*;
use gstnovelty::core::backprojection::{BackProjector, Method, bin_excess, keep_changed_strips};
use gstnovelty::core::colour::{YuvMatrix, YuvRange, YuvToRgb};
use gstnovelty::core::frame::PixelFormat;
use gstnovelty::core::histogram::{HistogramParams, Histogrammer, strip_of};
use gstnovelty::core::paint::{Area, FrameMut, Unpainted, paint_area};
use gstnovelty::meta::{HistogramMeta, ScoreMeta, StripScore, UnpaintedMeta};

// Shared with the tests; only its scene generator is used here.
use novelty_testkit::reference;

const W: usize = 1920;
const H: usize = 1080;

fn bench(c: &mut Criterion) {
    // colorhist's defaults: 12 strips (`subsample` is not applied to the back-projection).
    let params = HistogramParams {
        columns: 12,
        ..HistogramParams::default()
    };
    let unchanged = reference::scene_frame(PixelFormat::Rgb, W, H, 0, 7);
    let paint_object =
        |frame: &mut reference::OwnedFrame, x0: usize, y0: usize, w: usize, h: usize| {
            for y in y0..y0 + h {
                for x in x0..x0 + w {
                    frame.planes[0][(y * W + x) * 3..(y * W + x) * 3 + 3]
                        .copy_from_slice(&[250, 0, 250]);
                }
            }
        };
    // A 300×200 object of a colour the scene lacks, in strips 5 and 6 (of 160 columns each).
    let mut changed = reference::scene_frame(PixelFormat::Rgb, W, H, 0, 7);
    paint_object(&mut changed, 800, 400, 300, 200);
    // That colour in every strip: 40×40 at the middle of each.
    let mut everywhere = reference::scene_frame(PixelFormat::Rgb, W, H, 0, 7);
    let columns = params.columns as usize;
    for k in 0..columns {
        paint_object(&mut everywhere, k * W / columns + 60, 500, 40, 40);
    }
    let mut hg = Histogrammer::new(params).unwrap();
    let expected: Vec<f32> = hg
        .compute(&unchanged.frame(YuvToRgb::default()))
        .counts
        .iter()
        .map(|&c| c as f32)
        .collect();
    let actual = hg.compute(&changed.frame(YuvToRgb::default()));
    // As the element flags a frame scored by strips: only the strips over the threshold.
    let strip_scores: Vec<f32> = (0..columns)
        .map(|k| {
            if (strip_of(800, W, 12)..=strip_of(1099, W, 12)).contains(&k) {
                2.0
            } else {
                0.1
            }
        })
        .collect();
    let mut excess = Vec::new();
    bin_excess(&actual.counts, &expected, &mut excess);
    assert!(keep_changed_strips(
        &mut excess,
        strip_scores.iter().copied(),
        0.5,
        params.bins_per_strip()
    ));
    let mut excess_everywhere = Vec::new();
    let actual_everywhere = hg.compute(&everywhere.frame(YuvToRgb::default()));
    bin_excess(&actual_everywhere.counts, &expected, &mut excess_everywhere);

    let mut group = c.benchmark_group("changeoverlay-1080p");
    group
        .sample_size(30)
        .measurement_time(Duration::from_secs(5));
    let mut projector = BackProjector::new(params).unwrap();
    let mut pixels = changed.planes[0].clone();
    // The object is found; so are the 12 squares, so every strip was binned.
    let regions = |frame: &reference::OwnedFrame, excess: &[f32], projector: &mut BackProjector| {
        let found = projector.find(&frame.frame(YuvToRgb::default()), excess, 0.75, 20, 1);
        found.regions
    };
    let found = regions(&changed, &excess, &mut projector);
    assert!(found.iter().any(|r| r.area >= 300 * 200), "{found:?}");
    let found = regions(&everywhere, &excess_everywhere, &mut projector);
    assert!(found.len() >= columns, "{found:?}");
    for (name, source, excess, method) in [
        (
            "changed frame, method=paper, overlay (find + paint)",
            &changed,
            &excess,
            Method::Paper,
        ),
        (
            "changed frame, method=density (the default), overlay (find + paint)",
            &changed,
            &excess,
            Method::Density,
        ),
        (
            "changed frame, a new colour in every strip, method=paper, overlay (find + paint)",
            &everywhere,
            &excess_everywhere,
            Method::Paper,
        ),
        (
            "changed frame, a new colour in every strip, method=density, overlay (find + paint)",
            &everywhere,
            &excess_everywhere,
            Method::Density,
        ),
    ] {
        projector.set_method(method);
        group.bench_function(name, |b| {
            b.iter(|| {
                let frame = source.frame(YuvToRgb::default());
                let found = projector.find(&frame, excess, 0.75, 20, 1);
                let mut target = FrameMut {
                    format: PixelFormat::Rgb,
                    width: W,
                    height: H,
                    planes: vec![&mut pixels],
                    strides: vec![W * 3],
                };
                // As the element does: only inside the regions' boxes.
                for reg in &found.regions {
                    let area = Area {
                        x0: reg.x as usize,
                        y0: reg.y as usize,
                        x1: (reg.x + reg.width) as usize,
                        y1: (reg.y + reg.height) as usize,
                    };
                    let green = [[0, 255, 0]];
                    let (m, r) = (YuvMatrix::Bt601, YuvRange::Limited);
                    paint_area(&mut target, area, &green, 1.0, m, r, |i| {
                        projector.is_changed(i).then_some(0)
                    })
                    .unwrap();
                }
                found
            })
        });
    }
    // Clean snapshots (the frame unpainted, for changeevents downstream), three ways: what the
    // element does, keeping the bytes of the boxes it paints (the object's 300×200 region);
    // a copy of the whole frame before it is painted (a pad probe, or a copy in the element);
    // changeevents before changeoverlay, finding the regions itself (a second `find`).
    let boxes: Vec<Area> = regions(&changed, &excess, &mut projector)
        .iter()
        .map(|r| r.bounds())
        .collect();
    projector.set_method(Method::Density);
    group.bench_function(
        "clean snapshot: the painted boxes kept (the element's way)",
        |b| {
            let target = FrameMut {
                format: PixelFormat::Rgb,
                width: W,
                height: H,
                planes: vec![&mut pixels],
                strides: vec![W * 3],
            };
            b.iter(|| {
                let mut kept = Unpainted::default();
                kept.save(&target, &boxes).unwrap();
                kept
            })
        },
    );
    group.bench_function("clean snapshot: the whole frame copied", |b| {
        b.iter(|| changed.planes[0].to_vec())
    });
    group.bench_function("clean snapshot: the regions found a second time", |b| {
        b.iter(|| {
            let frame = changed.frame(YuvToRgb::default());
            projector.find(&frame, &excess, 0.75, 20, 1)
        })
    });
    group.bench_function("reference: colorhist histogram of the same frame", |b| {
        b.iter(|| hg.compute(&changed.frame(YuvToRgb::default())))
    });
    group.finish();

    // A frame judged unchanged, through the element: it reads the score meta and returns.
    gst::init().unwrap();
    gstnovelty::plugin_register_static().unwrap();
    let harness = || {
        let mut h = gst_check::Harness::new("changeoverlay");
        h.set_src_caps_str(&format!(
            "video/x-raw,format=RGB,width={W},height={H},framerate=30/1"
        ));
        h
    };
    // A frame with the histogram of the changed frame and the unchanged expectation, judged
    // `changed` or not.
    let with_metas = |pixels: &[u8], changed: bool| {
        let mut buffer = gst::Buffer::from_slice(pixels.to_vec());
        let b = buffer.get_mut().unwrap();
        HistogramMeta::from(actual.clone()).add(b).unwrap();
        ScoreMeta {
            score: if changed { 2.0 } else { 0.1 },
            threshold: 0.5,
            changed,
            unit: 0,
            expected: expected.clone(),
            alarm: changed,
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
        buffer
    };
    let mut h = harness();
    let buffer = with_metas(&unchanged.planes[0], false);
    // A changed frame, through the element: the same changed frame and expected histogram as
    // above, judged changed; the harness hands the element a shared buffer, so making it
    // writable (a copy of the frame) is part of this figure, as in a pipeline with a tee.
    let changed_buffer = with_metas(&changed.planes[0], true);
    let mut changed_h = harness();
    let out = changed_h.push_and_pull(changed_buffer.clone()).unwrap();
    let rois: Vec<_> = out
        .iter_meta::<gst_video::VideoRegionOfInterestMeta>()
        .map(|m| m.rect())
        .collect();
    assert!(
        rois.iter()
            .any(|&(x, y, w, h)| x <= 800 && y <= 400 && w >= 300 && h >= 200),
        "the changed frame's object is found: {rois:?}"
    );

    // The same, a changeevents downstream having asked for what is painted over.
    let mut keeping_h = harness();
    keeping_h.push_and_pull(changed_buffer.clone()).unwrap();
    assert!(keeping_h.push_upstream_event(gstnovelty::meta::keep_unpainted_event()));
    let out = keeping_h.push_and_pull(changed_buffer.clone()).unwrap();
    assert!(UnpaintedMeta::read(&out).unwrap().is_some());

    // Every frame marked (`always=true`), the frame judged unchanged: the heat map greys every
    // pixel, the overlay paints what its flagged bins make of the frame.
    let always = |mode: &str| {
        let h = harness();
        let e = h.element().unwrap();
        e.set_property_from_str("mode", mode);
        e.set_property("always", true);
        h
    };
    let (mut heat_h, mut overlay_always_h) = (always("heatmap"), always("overlay"));
    let out = heat_h.push_and_pull(buffer.clone()).unwrap();
    assert!(
        *out.map_readable().unwrap() != unchanged.planes[0][..],
        "the heat map shades an unchanged frame"
    );

    let mut group = c.benchmark_group("changeoverlay-element");
    group.bench_function(
        "unchanged frame, mode=heatmap always=true (harness push and pull)",
        |b| b.iter(|| heat_h.push_and_pull(buffer.clone()).unwrap()),
    );
    group.bench_function(
        "unchanged frame, overlay always=true (harness push and pull)",
        |b| b.iter(|| overlay_always_h.push_and_pull(buffer.clone()).unwrap()),
    );
    group.bench_function("changed frame, overlay (harness push and pull)", |b| {
        b.iter(|| changed_h.push_and_pull(changed_buffer.clone()).unwrap())
    });
    group.bench_function(
        "changed frame, overlay, keeping what it paints over (harness push and pull)",
        |b| b.iter(|| keeping_h.push_and_pull(changed_buffer.clone()).unwrap()),
    );
    group.bench_function("unchanged frame (harness push and pull)", |b| {
        b.iter(|| h.push_and_pull(buffer.clone()).unwrap())
    });
    group.bench_function("reference: the harness alone (identity)", |b| {
        let mut id = gst_check::Harness::new("identity");
        id.set_src_caps_str(&format!(
            "video/x-raw,format=RGB,width={W},height={H},framerate=30/1"
        ));
        b.iter(|| id.push_and_pull(buffer.clone()).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
