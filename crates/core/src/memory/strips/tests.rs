// SPDX-License-Identifier: MPL-2.0
use super::*;
use crate::memory::features::{POSE_DIMS, histogram_features, kl_divergence};
use crate::memory::light::{light_of, relight};

/// Whether cell `j` is within `shift` strips and `vertical` rows of cell `k`, in a grid of
/// `columns` strips: the neighbourhood written out, apart from `Grid::near`.
fn within(k: usize, j: usize, columns: usize, shift: usize, vertical: usize) -> bool {
    (k % columns).abs_diff(j % columns) <= shift && (k / columns).abs_diff(j / columns) <= vertical
}

#[test]
fn the_side_by_side_match_finds_what_comparing_pair_by_pair_finds() {
    // Units of 5 strips (and of 5 × 3 and 5 × 6 cells) of 27 bins, sparse, and a frame alike; every
    // shift that runs side by side (0 … 3) and one that does not (4), with vertical shifts
    // 0 … 2, against D(frame strip ‖ unit strip) taken pair by pair, as learnt and relit.
    let (columns, bins) = (5usize, 27usize);
    let mut seed = 7u64;
    let mut next = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 33) as u32
    };
    for rows in [1usize, 3, 6] {
        let cells = columns * rows;
        let mut units = Units::new(cells, bins);
        for _ in 0..4 {
            let counts: Vec<u32> = (0..cells * bins)
                .map(|_| if next() % 3 == 0 { 10 + next() % 90 } else { 0 })
                .collect();
            let mut x = vec![0.0f32; cells * bins + POSE_DIMS];
            let pixels: u32 = counts.iter().sum();
            histogram_features(&counts, u64::from(pixels), &mut x[..cells * bins]);
            units.push(&x);
        }
        // A fifth of the bins empty in every cell, which the units' strips hold: their rows of
        // the layout are the zero row's (`SideBySide::row_at`).
        let counts: Vec<u32> = (0..cells * bins)
            .map(|i| {
                let held = next() % 2 == 0 && i % bins % 5 != 2;
                if held { next() % 60 } else { 0 }
            })
            .collect();
        let scale = StripScale {
            alpha: 0.5,
            strip_pixels: f64::from(counts.iter().sum::<u32>()) / cells as f64,
            bins,
        };
        let candidates = [2, 0, 3, 1];
        let mut table = PlogpTable::default();
        let table = table.for_alpha(scale.alpha);
        let mut cache = StripCache::default();
        cache.fill(&units, &candidates, &scale);
        let held = NonZero::of(&counts);
        let frame = FrameStrip::cells(&counts, &held, &scale, table);
        // One layout for every grid below, kept from one to the next as from frame to frame, and
        // first filled with another frame: what a frame leaves in it must not reach the next.
        let mut side = SideBySide::default();
        let other: Vec<u32> = counts.iter().rev().map(|&c| c + 1).collect();
        let other_held = NonZero::of(&other);
        let other = FrameStrip::cells(&other, &other_held, &scale, table);
        for (shift, vertical_shift) in (0..=4).flat_map(|s| (0..rows.min(3)).map(move |v| (s, v))) {
            let grid = Grid {
                columns,
                rows,
                shift,
                vertical_shift,
            };
            let what = format!("rows {rows} shift {shift} vertical {vertical_shift}");
            let near = |k: usize| {
                (0..cells).filter(move |&j| within(k, j, columns, shift, vertical_shift))
            };
            assert!(grid.near(0).eq(near(0)) && grid.near(cells - 1).eq(near(cells - 1)));
            side.fill(&other, &grid);
            side.fill(&frame, &grid);
            let matched = match_strips(&frame, &side, &candidates, &cache, &grid);
            for (k, m) in matched.iter().enumerate() {
                let mut best = (f64::INFINITY, 0, 0);
                for &u in &candidates {
                    for j in near(k) {
                        let kl = cache.kl(&frame[k], u, j);
                        if kl < best.0 {
                            best = (kl, u, j);
                        }
                    }
                }
                assert_eq!((m.unit, m.strip), (best.1, best.2), "{what} strip {k}");
                assert!(
                    (m.score - best.0.max(0.0)).abs() < 1e-4 * best.0.abs().max(1.0),
                    "{what} strip {k}: {} against {}",
                    m.score,
                    best.0
                );
            }
            // Relit a step brighter: each strip against the strips of the unit it matched,
            // relit, pair by pair.
            let mut relit = RelitCache::default();
            let mut relit_matched = matched.clone();
            match_relit(
                &frame,
                &side,
                &mut relit_matched,
                &grid,
                &mut Relighting {
                    cache: &mut relit,
                    units: &units,
                    scale: &scale,
                    bins_per_channel: 3,
                    step: 1,
                },
            );
            for (k, (m, was)) in relit_matched.iter().zip(&matched).enumerate() {
                let mut best = (was.score, was.strip, was.light);
                for j in near(k) {
                    let kl = relit.get(&units, was.unit, j, 1, 3, &scale).kl(&frame[k]);
                    if kl.max(0.0) < best.0 {
                        best = (kl.max(0.0), j, light_of(1));
                    }
                }
                assert_eq!(m.unit, was.unit, "{what} strip {k}");
                assert_eq!((m.strip, m.light), (best.1, best.2), "{what} strip {k}");
                assert!(
                    (m.score - best.0).abs() < 1e-4 * best.0.abs().max(1.0),
                    "{what} strip {k} relit: {} against {}",
                    m.score,
                    best.0
                );
            }
        }
    }
}

#[test]
fn the_sparse_divergence_is_the_dense_one() {
    // A unit strip of 27 bins learnt from one histogram, and a frame strip of another.
    let learnt: Vec<u32> = (0..27)
        .map(|i| if i % 3 == 0 { 40 + i * 5 } else { 0 })
        .collect();
    let frame: Vec<u32> = (0..27)
        .map(|i| if i % 2 == 0 { 30 + i } else { 0 })
        .collect();
    let pixels: u32 = learnt.iter().sum();
    let mut x = vec![0.0f32; 27 + POSE_DIMS];
    histogram_features(&learnt, u64::from(pixels), &mut x[..27]);
    let mut units = Units::new(1, 27);
    units.push(&x);
    let frame_pixels: u32 = frame.iter().sum();
    let scale = StripScale {
        alpha: 0.5,
        strip_pixels: f64::from(frame_pixels),
        bins: 27,
    };
    let mut cache = StripCache::default();
    cache.fill(&units, &[0], &scale);
    let held = NonZero::of(&frame);
    let strip = FrameStrip::cells(
        &frame,
        &held,
        &scale,
        PlogpTable::default().for_alpha(scale.alpha),
    )
    .remove(0);
    let sparse = cache.kl(&strip, 0, 0);
    let mut e = vec![0.0; 27];
    strip_distribution(&units, 0, 0, &mut e);
    let dense = kl_divergence(&frame, u64::from(frame_pixels), &e);
    assert!((sparse - dense).abs() < 1e-4, "{sparse} {dense}");
    // Relit to 1: the same.
    let mut relit = RelitCache::default();
    let r = relit.get(&units, 0, 0, 0, 3, &scale).kl(&strip);
    assert!((r - dense).abs() < 1e-4, "{r} {dense}");
    // Relit darker and brighter (relit sparse): against the dense relighting, and the spread
    // against D(strip ‖ itself relit), both smoothed alike.
    for step in [-12, -3, 4, 15] {
        let mut q = Vec::new();
        relight(&e, 3, light_of(step), &mut q);
        let dense = kl_divergence(&frame, u64::from(frame_pixels), &q);
        let got = relit.get(&units, 0, 0, step, 3, &scale);
        let r = got.kl(&strip);
        assert!((r - dense).abs() < 1e-4, "step {step}: {r} {dense}");
        let n = scale.strip_pixels + 27.0 * scale.alpha;
        let spread: f64 = e
            .iter()
            .zip(&q)
            .map(|(p, q)| {
                let (ps, qs) = (
                    (p * scale.strip_pixels + scale.alpha) / n,
                    (q * scale.strip_pixels + scale.alpha) / n,
                );
                ps * (ps / qs).ln()
            })
            .sum();
        assert!(spread > 0.0, "step {step}");
        assert!(
            (got.spread - spread).abs() < 1e-12,
            "step {step}: {} {spread}",
            got.spread
        );
    }
}

#[test]
fn the_worst_strip_is_the_highest_score() {
    assert_eq!(worst_strip([0.1, 0.7, 0.3]), Some(1));
    assert_eq!(worst_strip(std::iter::empty::<f64>()), None);
}

/// `copies` units of one view of two strips of 27 bins (`counts`, 1,000 pixels), and a scale
/// of 250 pixels a strip for them.
fn two_strip_units(counts: &[u32], copies: usize) -> (Units, StripScale) {
    let mut x = vec![0.0f32; 54 + POSE_DIMS];
    histogram_features(counts, 1000, &mut x[..54]);
    let mut units = Units::new(2, 27);
    for _ in 0..copies {
        units.push(&x);
    }
    let scale = StripScale {
        alpha: 0.5,
        strip_pixels: 250.0,
        bins: 27,
    };
    (units, scale)
}

#[test]
fn a_strips_expectation_is_its_distribution_times_its_pixels_relit() {
    // Strip 0 of a unit holds a third of the bins, strip 1 none (the uniform distribution).
    let learnt: Vec<u32> = (0..54)
        .map(|i| if i < 27 && i % 3 == 0 { 40 + i * 5 } else { 0 })
        .collect();
    let (units, scale) = two_strip_units(&learnt, 1);
    let mut cache = RelitCache::default();
    for (k, step) in [(0, 0), (0, 5), (1, 0), (1, -5), (0, 0)] {
        let light = light_of(step);
        let mut e = vec![0.0; 27];
        strip_distribution(&units, 0, k, &mut e);
        let mut relit = Vec::new();
        relight(&e, 3, light, &mut relit);
        let mut out = vec![7.0f32; 3];
        cache
            .get(&units, 0, k, step, 3, &scale)
            .push_expectation(250.0, 27, &mut out);
        // Appended: what was there is kept.
        assert_eq!(out.drain(..3).collect::<Vec<_>>(), [7.0; 3]);
        assert_eq!(out.len(), 27);
        for (&o, p) in out.iter().zip(&relit) {
            let want = p * 250.0;
            assert!(
                (f64::from(o) - want).abs() <= want * 1e-6,
                "strip {k} at light {light}: {o} {want}"
            );
        }
    }
}

#[test]
fn a_units_strips_are_made_from_its_levels_as_from_its_features() {
    // Three units of four strips of 27 bins: strips whose entries share levels, the same
    // histogram at two scales (the same levels of different steps), and an empty strip. What
    // the level memo gives must be, bit for bit, what `feature_mass` and `delta` give entry by
    // entry, whichever strips and units came before.
    let strip = |s: u32, n: u32| -> Vec<u32> {
        (0..27)
            .map(|i| if i % 2 == 0 { s * (1 + i % n) } else { 0 })
            .collect()
    };
    let views = [
        [strip(40, 3), strip(400, 3), strip(7, 5), vec![0; 27]],
        [strip(400, 3), strip(40, 3), vec![0; 27], strip(9, 13)],
        [strip(1, 27), strip(3, 2), strip(40, 3), strip(40, 3)],
    ];
    let mut units = Units::new(4, 27);
    let mut x = vec![0.0f32; 4 * 27 + POSE_DIMS];
    for view in &views {
        for (k, s) in view.iter().enumerate() {
            let pixels = s.iter().map(|&c| u64::from(c)).sum::<u64>().max(1);
            histogram_features(s, pixels, &mut x[k * 27..(k + 1) * 27]);
        }
        units.push(&x);
    }
    let scale = StripScale {
        alpha: 0.5,
        strip_pixels: 300.0,
        bins: 27,
    };
    let mut memo = LevelMemo::default();
    for unit in [0, 1, 2, 0] {
        let made = CachedUnit::new(&units, unit, &scale, &mut memo);
        for k in 0..4 {
            let masses: Vec<(usize, f64)> = units
                .strip(unit, k)
                .entries()
                .map(|(i, f)| (i, feature_mass(f)))
                .collect();
            let total: f64 = masses.iter().map(|m| m.1).sum();
            let (a, b) = (made.starts[k] as usize, made.starts[k + 1] as usize);
            if total > 0.0 {
                let want: Vec<f64> = masses.iter().map(|m| scale.delta(m.1 / total)).collect();
                let bins: Vec<u16> = masses.iter().map(|m| m.0 as u16).collect();
                assert_eq!(made.bins[a..b], bins[..], "unit {unit} strip {k}");
                // The δ as an f32 within an ulp of the library's (the logarithms are taken
                // together, within a few f64 ulp of it), their sum within 10⁻¹⁴.
                for (&got, &want) in made.deltas[a..b].iter().zip(&want) {
                    let ulps = got.to_bits().abs_diff((want as f32).to_bits());
                    assert!(ulps <= 1, "unit {unit} strip {k}: {got} for {want}");
                }
                let sum = want.iter().fold(0.0, |s, d| s + d);
                assert!(
                    (made.sums[k] - sum).abs() <= 1e-14 * sum.abs(),
                    "unit {unit} strip {k}: {} for {sum}",
                    made.sums[k]
                );
            } else {
                assert_eq!(
                    b - a,
                    27,
                    "an empty strip is uniform: unit {unit} strip {k}"
                );
            }
        }
    }
    // Levels repeat within a strip: the memo saves something.
    let strip = units.strip(0, 0);
    let mut levels: Vec<u8> = strip.levels().map(|(_, l)| l).collect();
    let entries = levels.len();
    levels.sort_unstable();
    levels.dedup();
    assert!(
        levels.len() < entries,
        "{} levels of {entries}",
        levels.len()
    );
}

#[test]
fn the_relit_strips_past_the_bound_drop_the_units_read_longest_ago() {
    // Units of two strips, each read relit in turn, far past the bound; the units read last
    // keep their strips (made once, not again), those read first lose them.
    let view: Vec<u32> = (0..54)
        .map(|i| if i % 4 == 0 { 30 + i } else { 0 })
        .collect();
    let n = 3 * MAX_RELIT_UNITS;
    let (units, scale) = two_strip_units(&view, n);
    let mut cache = RelitCache::default();
    for u in 0..n {
        let mut strips = cache.strips(&units, u, 5, 3, &scale);
        strips.strip(0);
        strips.strip(1);
        assert!(
            cache.held <= (MAX_RELIT_UNITS + 1) * 2,
            "{} strips held after unit {u}",
            cache.held
        );
    }
    let made =
        |cache: &mut RelitCache, u: usize| cache.strips(&units, u, 5, 3, &scale).made(0).is_some();
    assert!(
        made(&mut cache, n - 1),
        "the unit read last keeps its strips"
    );
    assert!(
        made(&mut cache, n - 100),
        "a unit read 100 units ago keeps them"
    );
    assert!(!made(&mut cache, 0), "the unit read first has lost them");
}
