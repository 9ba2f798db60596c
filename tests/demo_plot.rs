// SPDX-License-Identifier: MPL-2.0
// The demo's score.png (examples/common/plot.rs), checked by its pixels: the shading, the alarm
// band, the score and the threshold are where the frames put them.

#[path = "../examples/common/plot.rs"]
mod plot;

use plot::{ALARM, Frame, HEIGHT, IN_VIEW, SCORE, THRESHOLD, WIDTH};
use plotters::style::RGBColor;

/// 100 frames over 10 s: the picture in view on frames 40–59, the alarm on 45–59; the score
/// 0.2 outside and 1.0 inside, the threshold 0.5 throughout.
fn frames() -> Vec<Frame> {
    (0..100)
        .map(|i| Frame {
            time: i as f64 / 10.0,
            score: if (40..60).contains(&i) { 1.0 } else { 0.2 },
            threshold: 0.5,
            alarm: (45..60).contains(&i),
            in_view: Some((40..60).contains(&i)),
        })
        .collect()
}

fn is(rgb: &[u8], x: usize, y: usize, c: RGBColor) -> bool {
    let p = (y * WIDTH as usize + x) * 3;
    rgb[p..p + 3] == [c.0, c.1, c.2]
}

/// The columns right of the legend (x ≥ 400) holding a pixel of colour `c`, as (first, last).
fn columns(rgb: &[u8], c: RGBColor) -> Vec<(usize, usize)> {
    plot::runs(WIDTH as usize, |x| {
        x >= 400 && (0..HEIGHT as usize).any(|y| is(rgb, x, y, c))
    })
}

/// The rows of column `x` holding colour `c`.
fn rows(rgb: &[u8], x: usize, c: RGBColor) -> Vec<usize> {
    (0..HEIGHT as usize).filter(|&y| is(rgb, x, y, c)).collect()
}

#[test]
fn the_plot_puts_each_frame_where_it_belongs() {
    let (rgb, w, h) = plot::score_plot("test", &frames()).expect("plot");
    assert_eq!((w, h), (WIDTH as usize, HEIGHT as usize));
    assert_eq!(rgb.len(), w * h * 3);

    // One shaded span (4–6 s, the middle of the time axis) and one alarm band inside it.
    let view = columns(&rgb, IN_VIEW);
    let alarm = columns(&rgb, ALARM);
    assert_eq!(view.len(), 1, "in view: {view:?}");
    assert_eq!(alarm.len(), 1, "alarm: {alarm:?}");
    let ((v0, v1), (a0, a1)) = (view[0], alarm[0]);
    assert!(
        v0 < a0 && a1 <= v1,
        "alarm {a0}–{a1} outside the shading {v0}–{v1}"
    );
    let middle = (v0 + v1) / 2;
    assert!(
        (w / 2 - 40..w / 2 + 40).contains(&middle),
        "shading centred at x={middle}"
    );
    // The alarm is a band along the top of the plot, not the whole height.
    let band = rows(&rgb, (a0 + a1) / 2, ALARM);
    assert!(band.len() < h / 8, "alarm band {} px high", band.len());

    // Outside the picture's frames the score (0.2) is below the threshold (0.5); inside (1.0),
    // above it, and above where it was.
    let outside = w - 60;
    let s_out = rows(&rgb, outside, SCORE);
    let t_out = rows(&rgb, outside, THRESHOLD);
    let s_in = rows(&rgb, middle, SCORE);
    let t_in = rows(&rgb, middle, THRESHOLD);
    assert!(!s_out.is_empty() && !t_out.is_empty() && !s_in.is_empty() && !t_in.is_empty());
    assert!(
        s_out[0] > t_out[t_out.len() - 1],
        "score above the threshold outside"
    );
    assert!(
        s_in[s_in.len() - 1] < t_in[0],
        "score below the threshold inside"
    );
    // The threshold is level: the same rows on both sides.
    assert_eq!(t_in, t_out);
}

#[test]
fn without_the_truth_nothing_is_shaded() {
    let frames: Vec<Frame> = frames()
        .into_iter()
        .map(|f| Frame { in_view: None, ..f })
        .collect();
    let (rgb, _, _) = plot::score_plot("test", &frames).expect("plot");
    assert!(columns(&rgb, IN_VIEW).is_empty());
    assert_eq!(columns(&rgb, ALARM).len(), 1);
}
