// SPDX-License-Identifier: MPL-2.0
// Back-projection: regions against a flood fill, the binning of flagged strips against the
// whole frame's, the density mask against its definition written out.

use super::*;
use crate::colour::YuvToRgb;
use crate::frame::PixelFormat;
use crate::histogram::Normalize;

const W: usize = 40;
const H: usize = 30;

/// Test data from `seed`: xorshift64, the same numbers on every run.
fn xorshift(mut state: u64) -> impl FnMut() -> u64 {
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    }
}

fn params() -> HistogramParams {
    HistogramParams {
        bins: 4,
        blur: 0,
        subsample: 1,
        columns: 1,
        rows: 1,
        normalize: Normalize::None,
    }
}

fn scene(patches: &[([usize; 4], [u8; 3])]) -> Vec<u8> {
    let mut rgb = vec![0u8; W * H * 3];
    for y in 0..H {
        for x in 0..W {
            let c = if x < W / 2 {
                [200, 200, 200]
            } else {
                [30, 30, 160]
            };
            rgb[(y * W + x) * 3..(y * W + x) * 3 + 3].copy_from_slice(&c);
        }
    }
    for &([x0, y0, x1, y1], c) in patches {
        for y in y0..y1 {
            for x in x0..x1 {
                rgb[(y * W + x) * 3..(y * W + x) * 3 + 3].copy_from_slice(&c);
            }
        }
    }
    rgb
}

/// A frame of packed RGB `rgb`, `w` × `h`.
fn rgb_frame(rgb: &[u8], w: usize, h: usize) -> Frame<'_> {
    Frame::new(
        PixelFormat::Rgb,
        w,
        h,
        &[rgb],
        &[w * 3],
        YuvToRgb::default(),
    )
    .unwrap()
}

fn run(bp: &mut BackProjector, rgb: &[u8], min_area: u32, persistence: u32) -> Changes {
    let frame = rgb_frame(rgb, W, H);
    let expected_scene = scene(&[]);
    let ef = rgb_frame(&expected_scene, W, H);
    let mut hg = Histogrammer::new(params()).unwrap();
    let expected: Vec<f32> = hg.compute(&ef).counts.iter().map(|&c| c as f32).collect();
    let actual = hg.compute(&frame).counts;
    let mut excess = Vec::new();
    bin_excess(&actual, &expected, &mut excess);
    bp.find(&frame, &excess, 0.75, min_area, persistence)
}

/// The obvious 8-connected flood fill, regions in the raster order of their first pixel.
fn flood_regions(mask: &[u8], w: usize, h: usize, min_area: u32) -> (Vec<Region>, Vec<bool>) {
    let mut seen = vec![false; w * h];
    let mut kept = vec![false; w * h];
    let mut regions = Vec::new();
    for start in 0..w * h {
        if mask[start] == 0 || seen[start] {
            continue;
        }
        let (mut members, mut stack) = (Vec::new(), vec![start]);
        seen[start] = true;
        while let Some(p) = stack.pop() {
            members.push(p);
            let (x, y) = ((p % w) as i64, (p / w) as i64);
            for (nx, ny) in (-1..=1).flat_map(|dy| (-1..=1).map(move |dx| (x + dx, y + dy))) {
                if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                    continue;
                }
                let q = ny as usize * w + nx as usize;
                if mask[q] != 0 && !seen[q] {
                    seen[q] = true;
                    stack.push(q);
                }
            }
        }
        if members.len() as u32 >= min_area {
            let xs = members.iter().map(|&p| (p % w) as u32);
            let ys = members.iter().map(|&p| (p / w) as u32);
            let (x0, x1) = (xs.clone().min().unwrap(), xs.max().unwrap());
            let (y0, y1) = (ys.clone().min().unwrap(), ys.max().unwrap());
            regions.push(Region {
                x: x0,
                y: y0,
                width: x1 - x0 + 1,
                height: y1 - y0 + 1,
                area: members.len() as u32,
            });
            members.iter().for_each(|&p| kept[p] = true);
        }
    }
    (regions, kept)
}

#[test]
fn regions_from_runs_are_those_of_a_flood_fill() {
    let mut next = xorshift(0x9e37_79b9_7f4a_7c15u64);
    let mut bp = BackProjector::new(params()).unwrap();
    let mut cases = 0;
    for &(w, h) in &[(1, 1), (1, 9), (9, 1), (7, 5), (17, 13), (64, 40), (33, 70)] {
        for density in [5, 30, 50, 70, 95] {
            for min_area in [1, 3, 20] {
                // Random masks, and blobs grown from seeds: diagonal touches, U shapes that
                // join two earlier runs, runs reaching the edges and 8-byte words.
                let mut mask: Vec<u8> = (0..w * h)
                    .map(|_| u8::from(next() % 100 < density))
                    .collect();
                if density == 50 {
                    mask.iter_mut().for_each(|m| *m = 0);
                    for _ in 0..4 {
                        let (cx, cy) = ((next() as usize) % w, (next() as usize) % h);
                        let r = (next() % 12) as i64;
                        for y in 0..h {
                            for x in 0..w {
                                let (dx, dy) = (x as i64 - cx as i64, y as i64 - cy as i64);
                                if dx * dx + dy * dy <= r * r && (dx + dy) % 3 != 0 {
                                    mask[y * w + x] = 1;
                                }
                            }
                        }
                    }
                }
                bp.spans.clear();
                for (y, row) in mask.chunks_exact(w).enumerate() {
                    push_runs(row, 0, y as u32, &mut bp.spans);
                }
                let regions = bp.label_regions(w, h, min_area);
                let (want, kept) = flood_regions(&mask, w, h, min_area);
                assert_eq!(
                    regions, want,
                    "{w}x{h} density {density} min_area {min_area}"
                );
                for (i, &k) in kept.iter().enumerate() {
                    assert_eq!(bp.is_changed(i), k, "{w}x{h} pixel {i}");
                }
                cases += 1;
            }
        }
    }
    assert_eq!(cases, 7 * 5 * 3);
}

#[test]
fn pixel_levels_are_the_levels_of_each_pixels_global_bin() {
    // Cells that do not divide the frame evenly, and a level table one bin short.
    let params = HistogramParams {
        columns: 7,
        rows: 3,
        ..params()
    };
    let mut bp = BackProjector::new(params).unwrap();
    let rgb = scene(&[
        ([5, 4, 15, 12], [250, 20, 20]),
        ([22, 9, 37, 29], [20, 20, 250]),
    ]);
    let frame = rgb_frame(&rgb, W, H);
    bp.bin_map(&frame);
    // The table ends at the last pixel's bin, which then has no level.
    let last = bp.global_bin(W * H - 1, W, H);
    let levels: Vec<u8> = (0..last).map(|b| (b * 7 % 256) as u8).collect();
    let mut out = Vec::new();
    bp.pixel_levels(&levels, W, H, &mut out);
    assert_eq!(out.len(), W * H);
    for (i, &g) in out.iter().enumerate() {
        let want = levels
            .get(bp.global_bin(i, W, H))
            .map_or(u16::MAX, |&l| u16::from(l));
        assert_eq!(g, want, "pixel {i}");
    }
    assert_eq!(out[W * H - 1], u16::MAX);
    assert!(out.iter().filter(|&&g| g != u16::MAX).count() > W * H / 2);
}

#[test]
fn heat_levels_darken_with_the_excess() {
    assert_eq!(heat_level(-3.0), 255);
    assert_eq!(heat_level(0.0), 255);
    assert_eq!(heat_level(1.0), 128);
    assert_eq!(heat_level(100.0), 3);
    assert_eq!(heat_level(1000.0), 0);
}

#[test]
fn the_mask_is_the_patch_of_a_new_colour() {
    let mut bp = BackProjector::new(params()).unwrap();
    let rgb = scene(&[([5, 4, 15, 12], [250, 20, 20])]);
    let changes = run(&mut bp, &rgb, 20, 1);
    assert_eq!(
        changes.regions,
        vec![Region {
            x: 5,
            y: 4,
            width: 10,
            height: 8,
            area: 80
        }]
    );
    for y in 0..H {
        for x in 0..W {
            let inside = (5..15).contains(&x) && (4..12).contains(&y);
            assert_eq!(bp.is_changed(y * W + x), inside, "({x}, {y})");
        }
    }
}

#[test]
fn specks_under_min_area_are_dropped() {
    let mut bp = BackProjector::new(params()).unwrap();
    // A 4×4 patch (16 pixels) and a diagonal pair touching at a corner (8-connected).
    let rgb = scene(&[
        ([2, 2, 6, 6], [250, 20, 20]),
        ([30, 20, 35, 25], [250, 20, 20]),
        ([35, 25, 40, 30], [250, 20, 20]),
    ]);
    let changes = run(&mut bp, &rgb, 20, 1);
    assert_eq!(changes.regions.len(), 1, "{changes:?}");
    assert_eq!(
        changes.regions[0].area, 50,
        "two 5×5 squares joined at a corner"
    );
    assert!(!bp.is_changed(3 * W + 3));
}

#[test]
fn a_frame_of_another_shape_with_as_many_pixels_keeps_no_old_label() {
    let mut bp = BackProjector::new(params()).unwrap();
    let changed = scene(&[([5, 4, 15, 12], [250, 20, 20])]);
    assert_eq!(run(&mut bp, &changed, 20, 1).regions.len(), 1);
    // The same pixels turned on their side, nothing changed in them.
    let tall = vec![100u8; W * H * 3];
    let frame = rgb_frame(&tall, H, W);
    let excess = vec![0.0f32; params().len()];
    assert!(bp.find(&frame, &excess, 0.75, 1, 1).regions.is_empty());
    assert!((0..W * H).all(|i| !bp.is_changed(i)));
}

#[test]
fn a_one_frame_flicker_is_dropped_with_persistence() {
    let mut bp = BackProjector::new(params()).unwrap();
    let changed = scene(&[([5, 4, 15, 12], [250, 20, 20])]);
    let plain = scene(&[]);
    assert!(
        run(&mut bp, &changed, 20, 2).regions.is_empty(),
        "first frame"
    );
    assert!(run(&mut bp, &plain, 20, 2).regions.is_empty());
    assert!(
        run(&mut bp, &changed, 20, 2).regions.is_empty(),
        "a flicker"
    );
    assert_eq!(
        run(&mut bp, &changed, 20, 2).regions.len(),
        1,
        "held two frames"
    );
    // Frames at persistence 1 hold no count: raising it starts afresh, so the patch
    // seen at 1 is not yet held at 3 on the next frame; then it is, after three.
    assert_eq!(run(&mut bp, &changed, 20, 1).regions.len(), 1);
    assert!(
        run(&mut bp, &changed, 20, 3).regions.is_empty(),
        "count restarted"
    );
    assert!(run(&mut bp, &changed, 20, 3).regions.is_empty());
    assert_eq!(
        run(&mut bp, &changed, 20, 3).regions.len(),
        1,
        "held three frames"
    );
    // reset_runs forgets a count on the way.
    bp.reset_runs();
    assert!(
        run(&mut bp, &changed, 20, 3).regions.is_empty(),
        "after a reset"
    );
}

#[test]
fn only_the_changed_strips_keep_their_excess() {
    let mut excess = vec![5.0f32; 6];
    assert!(keep_changed_strips(
        &mut excess,
        [0.2f32, 0.9, 0.5].into_iter(),
        0.5,
        2
    ));
    assert_eq!(&excess[2..4], &[5.0, 5.0]);
    assert!(
        excess[..2]
            .iter()
            .chain(&excess[4..])
            .all(|&e| e == f32::MIN)
    );
    // Scores that do not match the strips change nothing.
    let mut excess = vec![5.0f32; 6];
    assert!(!keep_changed_strips(
        &mut excess,
        [0.0f32; 2].into_iter(),
        0.5,
        2
    ));
    assert!(excess.iter().all(|&e| e == 5.0));
}

#[test]
fn the_density_mask_keeps_the_new_patch_and_drops_specks_of_its_colour() {
    // A patch of a new colour, and specks of two pixels of the same colour scattered over
    // the grey half: the paper paints every speck, the density method the patch alone
    // (40×30: a radius of 1; a speck is 2 of its pixels' 9 neighbours, under 0.35, and a
    // pixel beside the patch 3, the patch's corners 4).
    let mut patches = vec![([22, 6, 34, 20], [250, 20, 20])];
    for i in 0..6 {
        let (x, y) = (2 + 3 * i, 3 + 4 * (i % 5));
        patches.push(([x, y, x + 2, y + 1], [250, 20, 20]));
    }
    let rgb = scene(&patches);
    let mut paper = BackProjector::new(params()).unwrap();
    let with_specks = run(&mut paper, &rgb, 1, 1);
    assert_eq!(with_specks.regions.len(), 7, "{with_specks:?}");
    let mut density = BackProjector::new(params()).unwrap();
    density.set_method(Method::Density);
    let changes = run(&mut density, &rgb, 1, 1);
    assert_eq!(
        changes.regions,
        vec![Region {
            x: 22,
            y: 6,
            width: 12,
            height: 14,
            area: 12 * 14
        }],
        "{changes:?}"
    );
}

#[test]
fn the_density_mask_is_the_mean_weight_of_each_neighbourhood() {
    // Random blocks against random excesses, strips and cells, at sizes of radius 1, 2 and
    // 3 (the smallest with strips narrower than a window): the mask against the mean of the
    // weights over each clipped window, written out.
    let mut next = xorshift(0x9e37_79b9_7f4a_7c15u64);
    let tau = 0.75;
    let mut found = 0;
    for (w, h) in [(53, 19), (101, 97), (150, 150), (5, 3)] {
        let rgb: Vec<u8> = (0..w * h * 3)
            .map(|i| {
                let (x, y, c) = ((i / 3) % w, (i / 3) / w, i % 3);
                ((x / 5 * 7 + y / 4 * 13 + c * 5) as u8).wrapping_mul(41)
            })
            .collect();
        let frame = rgb_frame(&rgb, w, h);
        for (columns, rows) in [(1, 1), (4, 1), (4, 3), (12, 2)] {
            let params = HistogramParams {
                bins: 4,
                blur: 1,
                columns,
                rows,
                ..HistogramParams::default()
            };
            let n = params.bins_per_strip();
            let mut bp = BackProjector::new(params).unwrap();
            bp.set_method(Method::Density);
            let excess: Vec<f32> = (0..params.cells() * n)
                .map(|_| [0.1, 1.0, 3.0, 40.0][(next() % 4) as usize])
                .collect();
            let changes = bp.find(&frame, &excess, tau, 1, 1);
            let map = bp.bin_map(&frame).to_vec();
            let weight: Vec<f64> = (0..w * h)
                .map(|i| {
                    let cell =
                        strip_of(i / w, h, rows) * columns as usize + strip_of(i % w, w, columns);
                    let e = excess[cell * n + map[i] as usize];
                    if e > tau {
                        f64::from((255.0 * e / (1.0 + e)).round().max(1.0))
                    } else {
                        0.0
                    }
                })
                .collect();
            let r = density_radius(w, h) as i64;
            let mask: Vec<u8> = (0..w * h)
                .map(|i| {
                    let (x, y) = ((i % w) as i64, (i / w) as i64);
                    let (mut sum, mut count) = (0.0, 0.0);
                    for yy in (y - r).max(0)..=(y + r).min(h as i64 - 1) {
                        for xx in (x - r).max(0)..=(x + r).min(w as i64 - 1) {
                            sum += weight[yy as usize * w + xx as usize];
                            count += 1.0;
                        }
                    }
                    u8::from(sum >= (DENSITY * 255.0).floor() * count)
                })
                .collect();
            let (want, kept) = flood_regions(&mask, w, h, 1);
            let what = format!("{w}×{h} columns {columns} rows {rows}");
            assert_eq!(changes.regions, want, "{what}");
            for (i, &k) in kept.iter().enumerate() {
                assert_eq!(bp.is_changed(i), k, "{what}: pixel {i}");
            }
            // The same from the whole frame's map.
            let mut whole = BackProjector::new(params).unwrap();
            whole.set_method(Method::Density);
            let from_whole = whole.find_and_map(&frame, &excess, tau, 1, 1);
            assert_eq!(from_whole.regions, want, "{what}, whole map");
            for (i, &k) in kept.iter().enumerate() {
                assert_eq!(whole.is_changed(i), k, "{what}: pixel {i}, whole map");
            }
            found += want.len();
        }
    }
    assert!(
        found > 6,
        "{found} regions: the masks compared are not empty"
    );
}

#[test]
fn the_density_mask_leaves_out_only_the_blocks_that_cannot_reach_it() {
    // The mask sums its windows only in blocks of columns whose windows can reach their
    // limits. Frames whose radius is under, at and over the blocks' width, with a flagged
    // colour in solid patches (at the frame's edges too), in speckles dense enough to pass
    // and too sparse to, on a background of unflagged colours: the mask and its regions
    // against the windows' means from a summed-area table of the weights.
    let mut next = xorshift(0x2545_f491_4f6c_dd1du64);
    let flagged = [250u8, 20, 20];
    for (w, h, strips) in [(700, 480, 3), (1540, 1536, 4), (1700, 1680, 7)] {
        let r = density_radius(w, h);
        let mut rgb: Vec<u8> = (0..w * h * 3)
            .map(|i| [40u8, 90, 140, 200][(i / 3 / 7 + i % 3) % 4])
            .collect();
        let put = |x: usize, y: usize, rgb: &mut [u8]| {
            rgb[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&flagged);
        };
        // Solid patches, one on each edge, one narrower than a block, one wide.
        for [x0, y0, x1, y1] in [
            [0, h / 3, 3 * r, h / 2],
            [w - 2 * r, 0, w, 3 * r],
            [w / 2, h / 2, w / 2 + r, h / 2 + 4 * r],
            [w / 5, h - 3 * r, w / 5 + 12 * r, h],
        ] {
            for y in y0..y1 {
                for x in x0..x1 {
                    put(x, y, &mut rgb);
                }
            }
        }
        // Speckles: half the pixels of one band, a twentieth of another.
        for (y0, y1, one_in) in [
            (h / 10, h / 10 + 5 * r, 2),
            (h * 2 / 3, h * 2 / 3 + 5 * r, 20),
        ] {
            for y in y0..y1 {
                for x in 0..w {
                    if next().is_multiple_of(one_in) {
                        put(x, y, &mut rgb);
                    }
                }
            }
        }
        let frame = rgb_frame(&rgb, w, h);
        // No blur, so that a speckle keeps its colour's bin.
        let params = HistogramParams {
            bins: 4,
            blur: 0,
            columns: strips,
            rows: 2,
            ..HistogramParams::default()
        };
        let n = params.bins_per_strip();
        let mut bp = BackProjector::new(params).unwrap();
        bp.set_method(Method::Density);
        let map = bp.bin_map(&frame).to_vec();
        // The flagged colour's bin (a pixel of the left patch's), in every cell.
        let bin = usize::from(map[w * (h / 3 + 1) + 1]);
        let mut excess = vec![0.1f32; params.cells() * n];
        for cell in 0..params.cells() {
            excess[cell * n + bin] = 3.0;
        }
        let tau = 0.75;
        let changes = bp.find(&frame, &excess, tau, 1, 1);
        let weight = |i: usize| {
            let cell = strip_of(i / w, h, 2) * strips as usize + strip_of(i % w, w, strips);
            let e = excess[cell * n + map[i] as usize];
            if e > tau {
                u64::from((255.0 * e / (1.0 + e)).round().max(1.0) as u8)
            } else {
                0
            }
        };
        // sat[(y)(w + 1) + x]: the weights above and left of (x, y).
        let mut sat = vec![0u64; (w + 1) * (h + 1)];
        for y in 0..h {
            let mut row = 0;
            for x in 0..w {
                row += weight(y * w + x);
                sat[(y + 1) * (w + 1) + x + 1] = sat[y * (w + 1) + x + 1] + row;
            }
        }
        let threshold = (DENSITY * 255.0).floor() as u64;
        let mask: Vec<u8> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let (x0, x1) = (x.saturating_sub(r), (x + r + 1).min(w));
                let (y0, y1) = (y.saturating_sub(r), (y + r + 1).min(h));
                let at = |x: usize, y: usize| sat[y * (w + 1) + x];
                let sum = at(x1, y1) + at(x0, y0) - at(x0, y1) - at(x1, y0);
                u8::from(sum >= threshold * ((x1 - x0) * (y1 - y0)) as u64)
            })
            .collect();
        let (want, kept) = flood_regions(&mask, w, h, 1);
        let what = format!("{w}×{h}, radius {r}");
        // The four patches and the dense band, and not the sparse band.
        assert!(want.len() >= 5, "{what}: {} regions", want.len());
        let sparse = (h * 2 / 3 + r..h * 2 / 3 + 4 * r).map(|y| y * w + w / 2);
        assert!(
            sparse.clone().all(|i| mask[i] == 0),
            "{what}: the sparse band is left out"
        );
        assert_eq!(changes.regions, want, "{what}");
        for (i, &k) in kept.iter().enumerate() {
            assert_eq!(bp.is_changed(i), k, "{what}: pixel {i}");
        }
    }
}

#[test]
fn binning_only_the_flagged_strips_finds_what_binning_the_whole_frame_finds() {
    let mut next = xorshift(0x2545_f491_4f6c_dd1du64);
    // Odd sizes: strips of unequal widths, and chroma rounding up at the right edge.
    let (w, h) = (53, 19);
    let tau = 0.75;
    let mut cases = 0;
    for format in PixelFormat::ALL {
        // Blocks of one value with some noise, so that regions are more than specks.
        let planes: Vec<Vec<u8>> = (0..format.n_planes())
            .map(|p| {
                let (rows, bytes) = format.plane_extent(p, w, h);
                (0..rows * bytes)
                    .map(|i| {
                        let (y, x) = (i / bytes, i % bytes);
                        let block = ((x / 6) * 7 + (y / 4) * 13 + p * 5) as u8;
                        block.wrapping_mul(41).wrapping_add((next() % 24) as u8)
                    })
                    .collect()
            })
            .collect();
        let strides: Vec<usize> = (0..format.n_planes())
            .map(|p| format.plane_extent(p, w, h).1)
            .collect();
        let views: Vec<&[u8]> = planes.iter().map(Vec::as_slice).collect();
        let frame = Frame::new(format, w, h, &views, &strides, YuvToRgb::default()).unwrap();
        for blur in 0..=3 {
            // Strips, and cells of 2 and 3 rows (of unequal heights).
            for (columns, rows) in [(1, 1), (4, 1), (7, 1), (1, 2), (4, 3)] {
                let params = HistogramParams {
                    bins: 4,
                    blur,
                    subsample: 1,
                    columns,
                    rows,
                    normalize: Normalize::None,
                };
                let n = params.bins_per_strip();
                let cell = |i: usize| {
                    strip_of(i / w, h, rows) * columns as usize + strip_of(i % w, w, columns)
                };
                let mut bp = BackProjector::new(params).unwrap();
                // Which cells have flagged bins: none, all, and patterns of runs.
                for pattern in [0u32, u32::MAX, 0b1, 0b0101_1010, 0b1100_0110, 0b100_0001] {
                    let excess: Vec<f32> = (0..params.cells() * n)
                        .map(|i| {
                            let flagged = pattern >> (i / n) & 1 == 1;
                            if flagged && !next().is_multiple_of(3) {
                                2.0
                            } else {
                                0.1
                            }
                        })
                        .collect();
                    let changes = bp.find(&frame, &excess, tau, 3, 1);
                    let map = bp.bin_map(&frame).to_vec();
                    let mask: Vec<u8> = (0..w * h)
                        .map(|i| u8::from(excess[cell(i) * n + map[i] as usize] > tau))
                        .collect();
                    let (want, kept) = flood_regions(&mask, w, h, 3);
                    let what =
                        format!("{format:?} blur {blur} columns {columns} rows {rows} {pattern:b}");
                    assert_eq!(changes.regions, want, "{what}");
                    for (i, &k) in kept.iter().enumerate() {
                        assert_eq!(bp.is_changed(i), k, "{what}: pixel {i}");
                    }
                    cases += usize::from(!want.is_empty());
                    // Read from the whole frame's map, as the heat map has it made, the same
                    // regions and pixels, and the map itself as `bin_map` makes it.
                    let mut whole = BackProjector::new(params).unwrap();
                    let found = whole.find_and_map(&frame, &excess, tau, 3, 1);
                    assert_eq!(found, changes, "{what}, whole map");
                    assert_eq!(whole.bins[..w * h], map[..], "{what}, whole map");
                    for (i, &k) in kept.iter().enumerate() {
                        assert_eq!(whole.is_changed(i), k, "{what}: pixel {i}, whole map");
                    }

                    // Held for two frames: after B, A, B, the pixels in both A's and B's
                    // masks, although the strips A leaves unflagged are not binned in A.
                    let other: Vec<f32> = excess
                        .iter()
                        .enumerate()
                        .map(|(i, &e)| if (i / n).is_multiple_of(2) { e } else { 0.1 })
                        .collect();
                    bp.reset_runs();
                    for e in [&excess, &other] {
                        bp.find(&frame, e, tau, 3, 2);
                    }
                    let changes = bp.find(&frame, &excess, tau, 3, 2);
                    let both: Vec<u8> = (0..w * h)
                        .map(|i| mask[i] & u8::from(other[cell(i) * n + map[i] as usize] > tau))
                        .collect();
                    let (want, kept) = flood_regions(&both, w, h, 3);
                    assert_eq!(changes.regions, want, "{what}, held");
                    for (i, &k) in kept.iter().enumerate() {
                        assert_eq!(bp.is_changed(i), k, "{what}: pixel {i}, held");
                    }
                }
            }
        }
    }
    // Most cases found regions: the comparison is not between empty masks.
    assert!(cases > PixelFormat::ALL.len() * 4 * 5 * 3, "{cases}");
}

#[test]
fn the_heat_map_is_each_pixels_level_painted_from_the_greys() {
    // `HeatMap::paint` sets each pixel's grey once (on 8-bit YUV into the luma, the chroma a
    // grey's; on packed RGB through a plane of greys): against each pixel's level
    // (`pixel_levels`, set in the frame by the window for a zoomed frame, white outside it)
    // painted from the palette of greys (`paint_indexed`), byte for byte, in every format,
    // at odd sizes and strides and both ranges, whole and through a window.
    use crate::colour::{YuvMatrix, YuvRange};
    use crate::paint::{FrameMut, paint_indexed};
    let mut next = xorshift(0x1234_5678_9abc_def1u64);
    let greys: Vec<[u8; 3]> = (0..=255u8).map(|g| [g; 3]).collect();
    let params = HistogramParams {
        bins: 4,
        blur: 1,
        columns: 3,
        rows: 2,
        ..HistogramParams::default()
    };
    let n = params.bins_per_strip();
    let mut painted_some = 0;
    for format in PixelFormat::ALL {
        for (w, h, matrix, range) in [
            (38, 22, YuvMatrix::Bt601, YuvRange::Limited),
            (33, 17, YuvMatrix::Bt709, YuvRange::Full),
        ] {
            let planes: Vec<(usize, Vec<u8>)> = (0..format.n_planes())
                .map(|p| {
                    let (rows, row_bytes) = format.plane_extent(p, w, h);
                    let stride = row_bytes + 6;
                    (stride, (0..rows * stride).map(|_| next() as u8).collect())
                })
                .collect();
            let views: Vec<&[u8]> = planes.iter().map(|(_, d)| &d[..]).collect();
            let strides: Vec<usize> = planes.iter().map(|(s, _)| *s).collect();
            let yuv = YuvToRgb::new(matrix, range);
            let frame = Frame::new(format, w, h, &views, &strides, yuv).unwrap();
            // Whole, and a zoomed frame's window of two cells at (4, 2) of the frame (its
            // projector maps pixels of the same size from the frame's corner: what they hold
            // does not matter to how their levels are painted).
            let window = Window {
                x0: 4,
                y0: 2,
                width: w - 10,
                height: h - 6,
                params: HistogramParams {
                    columns: 2,
                    rows: 1,
                    ..params
                },
                cells: vec![3, 4],
            };
            for window in [None, Some(&window)] {
                let (p, (fw, fh)) = match window {
                    None => (params, (w, h)),
                    Some(win) => (win.params, (win.width, win.height)),
                };
                let mut bp = BackProjector::new(p).unwrap();
                bp.bin_map(&frame.rows(0, fh).1.columns(0, fw).1);
                let excess: Vec<f32> = (0..p.cells() * n)
                    .map(|_| [0.0, 0.4, 1.5, 9.0][(next() % 4) as usize])
                    .collect();
                let mut want: Vec<Vec<u8>> = planes.iter().map(|(_, d)| d.clone()).collect();
                let levels: Vec<u8> = excess.iter().map(|&e| heat_level(e)).collect();
                let (mut index, mut inner) = (Vec::new(), Vec::new());
                match window {
                    None => bp.pixel_levels(&levels, w, h, &mut index),
                    Some(win) => {
                        bp.pixel_levels(&levels, win.width, win.height, &mut inner);
                        win.place(&inner, w, h, u16::from(u8::MAX), &mut index);
                    }
                }
                let mut reference = FrameMut {
                    format,
                    width: w,
                    height: h,
                    planes: want.iter_mut().map(|p| &mut p[..]).collect(),
                    strides: strides.clone(),
                };
                paint_indexed(&mut reference, &greys, matrix, range, &index).unwrap();
                let mut got: Vec<Vec<u8>> = planes.iter().map(|(_, d)| d.clone()).collect();
                let mut painted = FrameMut {
                    format,
                    width: w,
                    height: h,
                    planes: got.iter_mut().map(|p| &mut p[..]).collect(),
                    strides: strides.clone(),
                };
                // Twice, as a stream paints its frames: the buffers kept are not stale.
                let mut heat_map = HeatMap::default();
                for _ in 0..2 {
                    heat_map
                        .paint(&mut painted, &bp, &excess, window, (matrix, range))
                        .unwrap();
                }
                let what = format!(
                    "{format:?} {w}×{h} {matrix:?} {range:?}, window {}",
                    window.is_some()
                );
                assert_eq!(got, want, "{what}");
                painted_some += usize::from(got.iter().zip(&planes).any(|(g, (_, d))| g != d));
            }
        }
    }
    assert!(
        painted_some >= PixelFormat::ALL.len() * 3,
        "{painted_some} frames changed"
    );
}

#[test]
fn shading_rows_into_a_window_leaves_the_rest_and_refuses_what_does_not_fit() {
    let params = HistogramParams {
        bins: 4,
        columns: 3,
        rows: 2,
        ..HistogramParams::default()
    };
    let (w, h) = (20, 9);
    let rgb: Vec<u8> = (0..w * h * 3).map(|i| (i * 37 % 251) as u8).collect();
    let frame = rgb_frame(&rgb, w, h);
    let mut bp = BackProjector::new(params).unwrap();
    bp.bin_map(&frame);
    let levels: Vec<u8> = (0..params.cells() * params.bins_per_strip())
        .map(|i| (i * 13 % 256) as u8)
        .collect();
    let shade: [u8; 256] = std::array::from_fn(|g| 255 - g as u8);
    let mut table = Vec::new();
    let mut whole = vec![0u8; w * h];
    assert!(bp.shade_rows(&levels, &shade, (w, h), &mut whole, w, (0, 0), &mut table));
    let map = bp.bin_map(&frame).to_vec();
    for (i, &v) in whole.iter().enumerate() {
        let cell = strip_of(i / w, h, 2) * 3 + strip_of(i % w, w, 3);
        let want = shade[usize::from(levels[cell * params.bins_per_strip() + usize::from(map[i])])];
        assert_eq!(v, want, "pixel {i}");
    }
    // Into a window at (2, 1) of a plane 5 wider and 3 taller: the rest left as it was.
    let stride = w + 5;
    let mut big = vec![7u8; stride * (h + 3)];
    assert!(bp.shade_rows(
        &levels,
        &shade,
        (w, h),
        &mut big,
        stride,
        (2, 1),
        &mut table
    ));
    for y in 0..h + 3 {
        for x in 0..stride {
            let inside = (1..h + 1).contains(&y) && (2..w + 2).contains(&x);
            let want = if inside {
                whole[(y - 1) * w + x - 2]
            } else {
                7
            };
            assert_eq!(big[y * stride + x], want, "({x}, {y})");
        }
    }
    // Levels short of a cell, or a plane too small: nothing written.
    let before = big.clone();
    assert!(!bp.shade_rows(
        &levels[1..],
        &shade,
        (w, h),
        &mut big,
        stride,
        (2, 1),
        &mut table
    ));
    assert!(!bp.shade_rows(
        &levels,
        &shade,
        (w, h),
        &mut big,
        stride,
        (6, 4),
        &mut table
    ));
    assert_eq!(big, before, "refused, untouched");
}
