// SPDX-License-Identifier: MPL-2.0
//! The table of plugin-docs/parameters.md: the paper's configuration with one setting changed
//! at a time, learnt, calibrated and detected on the coloured room's walks (testkit's
//! `coloured`), through the elements' chain in plain Rust. About a minute:
//!
//!     cargo run --release -p novelty-core --example parameter_sweep

use novelty_core::histogram::Normalize;
use novelty_testkit::chain::ChainSettings;
use novelty_testkit::coloured::*;
use novelty_testkit::world::Room;

/// A setting changed from the paper's.
type Change = fn(&mut ChainSettings);

fn main() {
    let dir = std::env::temp_dir().join(format!("novelty-sweep-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a scratch folder");
    let site = site(Room::new(42));
    let (room, path) = (&site.room, &site.path);
    let unchanged = render_pass(room, path, None, &lit(1.0), 20);
    let with_small = render_pass(room, path, Some(&SMALL), &lit(1.0), 20);
    let with_large = render_pass(room, path, Some(&LARGE), &lit(1.0), 20);
    let changes: &[(&str, Change)] = &[
        ("columns=1 scoring=paper", |_| {}),
        ("bins=6", |s| s.histogram.bins = 6),
        ("bins=8", |s| s.histogram.bins = 8),
        ("bins=12", |s| s.histogram.bins = 12),
        ("blur=0", |s| s.histogram.blur = 0),
        ("blur=2", |s| s.histogram.blur = 2),
        ("pose-weight=3", |s| s.stream.pose_weight = 3.0),
        ("pose-weight=30", |s| s.stream.pose_weight = 30.0),
        ("orientation-weight=3", |s| {
            s.stream.orientation_weight = 3.0
        }),
        ("orientation-weight=30", |s| {
            s.stream.orientation_weight = 30.0
        }),
        ("false-alarm-rate=0.005", |s| {
            s.stream.decision.thresholds.false_alarm_rate = 0.005
        }),
        ("false-alarm-rate=0.02", |s| {
            s.stream.decision.thresholds.false_alarm_rate = 0.02
        }),
        ("false-alarm-rate=0 sensitivity=2", |s| {
            s.stream.decision.thresholds.false_alarm_rate = 0.0;
            s.stream.decision.thresholds.sensitivity = 2.0;
        }),
        ("false-alarm-rate=0 sensitivity=4", |s| {
            s.stream.decision.thresholds.false_alarm_rate = 0.0;
            s.stream.decision.thresholds.sensitivity = 4.0;
        }),
    ];
    println!(
        "| setting | unchanged flagged | small: flagged / recall at 1 % / 5 % FA | large ≥ 15 %: flagged |\n|---|---|---|---|"
    );
    for (name, change) in changes {
        let model = dir.join("sweep.gng");
        let _ = std::fs::remove_file(&model);
        let mut settings = paper(Normalize::None);
        change(&mut settings);
        let memory = site.train(model, settings);
        let base = memory.detect(&unchanged);
        let small_run = memory.detect(&with_small);
        let large_run = memory.detect(&with_large);
        let (base_scores, small_scores) = (scores(&base), scores(&small_run));
        let flagged_where = |r: &[novelty_core::stream::Outcome], shares: &[f64], min: f64| {
            let idx: Vec<usize> = (0..FRAMES).filter(|&i| shares[i] >= min).collect();
            let n = idx.iter().filter(|&&i| changed(&r[i])).count();
            n as f64 / idx.len().max(1) as f64
        };
        println!(
            "| `{name}` | {:.1} % | {:.1} % / {:.1} % / {:.1} % | {:.1} % |",
            100.0 * share_flagged(&base),
            100.0 * flagged_where(&small_run, &with_small.shares, 0.01),
            100.0 * recall_at(&small_scores, &with_small.shares, &base_scores, 0.01),
            100.0 * recall_at(&small_scores, &with_small.shares, &base_scores, 0.05),
            100.0 * flagged_where(&large_run, &with_large.shares, 0.15),
        );
    }
    std::fs::remove_dir_all(&dir).expect("the scratch folder removed");
}
