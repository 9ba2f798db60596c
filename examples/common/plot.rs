// SPDX-License-Identifier: MPL-2.0
// The demo's score.png, drawn with plotters the way the paper's Fig. 4 is: the score over
// time, the threshold, the frames in alarm and the frames with the new picture in view.

use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

/// Where Debian's fonts-dejavu-core (installed by scripts/setup) and its usual neighbours put
/// a sans-serif font; the first that exists is used.
const FONTS: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/truetype/freefont/FreeSans.ttf",
];

pub const WIDTH: u32 = 1000;
pub const HEIGHT: u32 = 420;
pub const SCORE: RGBColor = RGBColor(0, 70, 200);
pub const THRESHOLD: RGBColor = RGBColor(215, 25, 28);
pub const ALARM: RGBColor = RGBColor(253, 174, 97);
pub const IN_VIEW: RGBColor = RGBColor(200, 220, 245);

/// One frame of the plot.
pub struct Frame {
    pub time: f64,
    pub score: f64,
    pub threshold: f64,
    pub alarm: bool,
    /// The new picture is in view (shaded); `None` when the truth is not known.
    pub in_view: Option<bool>,
}

/// plotters draws text only with a registered font; it is read once from the system.
fn register_sans() -> Result<(), String> {
    static DONE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    DONE.get_or_init(|| {
        let path = FONTS
            .iter()
            .find(|p| std::path::Path::new(p).exists())
            .ok_or_else(|| {
                format!(
                    "no font for score.png: none of {} exists (Debian: apt-get install fonts-dejavu-core)",
                    FONTS.join(", ")
                )
            })?;
        let bytes = std::fs::read(path).map_err(|e| format!("cannot read {path}: {e}"))?;
        // plotters keeps fonts for the life of the process.
        register_font("sans-serif", FontStyle::Normal, Vec::leak(bytes))
            .map_err(|_| format!("{path} is not a font plotters can read"))
    })
    .clone()
}

/// Runs of consecutive indices for which `on` holds, as (first, last).
pub fn runs(n: usize, on: impl Fn(usize) -> bool) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    for i in (0..n).filter(|&i| on(i)) {
        match out.last_mut() {
            Some((_, last)) if *last + 1 == i => *last = i,
            _ => out.push((i, i)),
        }
    }
    out
}

/// The plot as RGB pixels, with its width and height.
pub fn score_plot(title: &str, frames: &[Frame]) -> Result<(Vec<u8>, usize, usize), String> {
    register_sans()?;
    let mut rgb = vec![255u8; (WIDTH * HEIGHT * 3) as usize];
    draw(title, frames, &mut rgb).map_err(|e| format!("cannot draw score.png: {e}"))?;
    Ok((rgb, WIDTH as usize, HEIGHT as usize))
}

fn draw<'a>(
    title: &str,
    frames: &[Frame],
    rgb: &'a mut [u8],
) -> Result<(), Box<dyn std::error::Error + 'a>> {
    let root = BitMapBackend::with_buffer(rgb, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE)?;
    // A frame lasts until the next one starts; the last as long as the one before it.
    let step = match frames {
        [.., a, b] => b.time - a.time,
        _ => 0.1,
    };
    let end = |i: usize| frames.get(i + 1).map_or(frames[i].time + step, |f| f.time);
    let t_max = frames.last().map_or(1.0, |f| f.time + step);
    let y_max = frames
        .iter()
        .map(|f| f.score.max(f.threshold))
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max)
        .max(1e-6)
        * 1.15;

    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max, 0.0..y_max)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("time (s)")
        .x_label_formatter(&|t| format!("{t:.0}"))
        .y_desc("novelty score")
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .draw()?;

    // Shading first, so the lines are drawn over it: the object in view over the full height,
    // the alarm as a band along the top.
    let spans = |on: &dyn Fn(usize) -> bool| {
        runs(frames.len(), on)
            .into_iter()
            .map(|(a, b)| (frames[a].time, end(b)))
            .collect::<Vec<_>>()
    };
    let in_view = spans(&|i| frames[i].in_view == Some(true));
    if frames.iter().any(|f| f.in_view.is_some()) {
        chart
            .draw_series(
                in_view
                    .iter()
                    .map(|&(a, b)| Rectangle::new([(a, 0.0), (b, y_max)], IN_VIEW.filled())),
            )?
            .label("new picture in view (> 1 % of the frame)")
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], IN_VIEW.filled()));
    }
    let band = y_max * 0.94;
    chart
        .draw_series(
            spans(&|i| frames[i].alarm)
                .into_iter()
                .map(|(a, b)| Rectangle::new([(a, band), (b, y_max)], ALARM.filled())),
        )?
        .label("alarm (4 of the last 6 frames changed)")
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], ALARM.filled()));
    chart
        .draw_series(LineSeries::new(
            frames
                .iter()
                .filter(|f| f.threshold.is_finite())
                .map(|f| (f.time, f.threshold)),
            THRESHOLD.stroke_width(2),
        ))?
        .label("threshold")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 14, y)], THRESHOLD.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(
            frames
                .iter()
                .filter(|f| f.score.is_finite())
                .map(|f| (f.time, f.score)),
            SCORE.stroke_width(2),
        ))?
        .label("score")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 14, y)], SCORE.stroke_width(2)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font(("sans-serif", 14))
        .draw()?;
    root.present()?;
    Ok(())
}
