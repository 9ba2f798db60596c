// SPDX-License-Identifier: MPL-2.0
//! Where the placard of `tests/real_footage.rs` is lost: TUM RGB-D `freiburg1_rpy` through the
//! elements' chain in plain Rust (testkit's `chain`), every property at its default, the
//! JPEGs decoded to RGB by the `image` crate (the test's pipeline decodes them to I420 with
//! `jpegdec`, so a figure here can differ from the test's by a few frames). For each
//! `--pre-blur` (a box of 2·r+1 source pixels each way over the frames of every pass before
//! colorhist, an experiment, not a property), the three splits of the test and the placard
//! detected with the one-walk model; then, for the first `--pre-blur`, the unchanged last
//! third's frame scores by how fast the camera turns, and the placard's cell against the same
//! cell of the same frame without it. About 90 s a `--pre-blur`:
//!
//!     cargo run --release -p novelty-core --example real_footage -- --pre-blur 0 --pre-blur 16
//!
//! `--photographs` runs the room of photographs' walks instead (tests/photographs.rs's, 320×240,
//! through the same chain), with each `--pre-blur`: whether what helps the placard holds there.
//! About 90 s a `--pre-blur` too.
//!
//! `--statistics` sets frame statistics other than the worst explored cell (the worst over the
//! frame's median cell, the worst less it, the worst over its turning speed's median) against
//! their own 99th percentile on each split's calibration walk. About 30 s.
//!
//! `--persistence` does the same with the worst cell held over 2 to 6 consecutive frames
//! (a change stays where it is; what a fast turn smears does not), and says how many of the
//! placard's frames any threshold could find. About two minutes.
//!
//! Reads `../shared/data/tum-fr1-rpy` (or `NOVELTY_TUM`), and `butterfly.jpg` from Debian's
//! `opencv-doc`.

use std::path::Path;

use clap::Parser;
use novelty_core::detector::{Judgement, Mode};
use novelty_core::memory::Assessment;
use novelty_core::pose::{PoseFormat, PoseTrack};
use novelty_core::stream::Outcome;
use novelty_testkit::chain::{self, ChainSettings, Frames};
use novelty_testkit::photos::Picture;
use novelty_testkit::tum::{self, FR1_INTRINSICS, Placard, Sequence};

#[derive(Parser)]
struct Args {
    /// Radius in source pixels of a box blur over every frame before colorhist (0: none).
    #[arg(long = "pre-blur", default_values_t = [0usize])]
    pre_blur: Vec<usize>,
    /// Instead, the room of photographs (tests/photographs.rs's walks, 320×240) with each
    /// `--pre-blur`: whether what helps the placard holds there.
    #[arg(long)]
    photographs: bool,
    /// Instead, what dividing each cell's score by that cell's mean on the calibration walk
    /// would do, against the worst cell as it is, both at the calibration walk's 99th
    /// percentile (the splits that calibrate; no pre-blur).
    #[arg(long)]
    cell_scale: bool,
    /// Instead, frame statistics other than the worst cell against their own 99th percentile.
    #[arg(long)]
    statistics: bool,
    /// Instead, the worst cell held over consecutive frames (the least of its score and its
    /// neighbourhood's in the frames before) against its own 99th percentile.
    #[arg(long)]
    persistence: bool,
}

const W: usize = 640;
const H: usize = 480;
/// The placard of tests/real_footage.rs: where, how large, and what.
const PLACARD_CENTRE: [f64; 3] = [0.481, 0.802, 0.960];
const PLACARD_SIZE: (f64, f64) = (0.25, 0.20);
/// colorhist's defaults cut a frame into 12 × 5 cells.
const COLUMNS: usize = 12;
const ROWS: usize = 5;

/// A box blur of radius `r` (source pixels), clamped at the edges, of RGB `rgb`, `W`×`H`.
fn box_blur(rgb: &[u8], r: usize) -> Vec<u8> {
    box_blur_of(rgb, W, H, r)
}

/// A box blur of radius `r` of RGB `rgb`, `width`×`height`.
fn box_blur_of(rgb: &[u8], width: usize, height: usize, r: usize) -> Vec<u8> {
    if r == 0 {
        return rgb.to_vec();
    }
    let mut across = vec![0u8; rgb.len()];
    for y in 0..height {
        for x in 0..width {
            let (a, b) = (x.saturating_sub(r), (x + r).min(width - 1));
            for c in 0..3 {
                let s: u32 = (a..=b)
                    .map(|i| u32::from(rgb[(y * width + i) * 3 + c]))
                    .sum();
                across[(y * width + x) * 3 + c] = (s / (b - a + 1) as u32) as u8;
            }
        }
    }
    let mut out = vec![0u8; rgb.len()];
    for y in 0..height {
        let (a, b) = (y.saturating_sub(r), (y + r).min(height - 1));
        for x in 0..width {
            for c in 0..3 {
                let s: u32 = (a..=b)
                    .map(|j| u32::from(across[(j * width + x) * 3 + c]))
                    .sum();
                out[(y * width + x) * 3 + c] = (s / (b - a + 1) as u32) as u8;
            }
        }
    }
    out
}

/// The sequence's JPEG quality, as the test writes the placard's frames.
fn as_jpeg(rgb: &[u8]) -> Vec<u8> {
    let mut buf = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut buf, 92)
        .encode(rgb, W as u32, H as u32, image::ExtendedColorType::Rgb8)
        .expect("JPEG encoding");
    image::load_from_memory(&buf)
        .expect("JPEG decoding")
        .to_rgb8()
        .into_raw()
}

/// One pass of `frames` (indices into the sequence, with their pictures `rgb`), posed by a TUM
/// sidecar at 30 fps as the test's.
fn pass(
    model: &Path,
    mode: Mode,
    seq: &Sequence,
    frames: &[usize],
    rgb: &[Vec<u8>],
    pre_blur: usize,
) -> Vec<Outcome> {
    let (poses, _) =
        PoseTrack::parse(&seq.sidecar(frames, 30.0), PoseFormat::Tum).expect("the poses");
    let blurred: Vec<Vec<u8>> = rgb.iter().map(|f| box_blur(f, pre_blur)).collect();
    let frames = Frames {
        rgb: &blurred,
        width: W,
        height: H,
        fps: 30.0,
        poses: Some(&poses),
    };
    chain::run(model, mode, &frames, &ChainSettings::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// How a group of frames was judged.
#[derive(Default)]
struct Judged {
    frames: usize,
    changed: usize,
    unexplored: usize,
    alarm: usize,
}

impl Judged {
    fn add(&mut self, o: &Outcome) {
        let d = o.decision.expect("a decision");
        self.frames += 1;
        self.changed += usize::from(d.changed);
        self.unexplored += usize::from(d.state == Judgement::Unexplored);
        self.alarm += usize::from(d.alarm);
    }

    fn describe(&self) -> String {
        let share = |k: usize| 100.0 * k as f64 / self.frames.max(1) as f64;
        format!(
            "{:.1} / {:.1} / {}",
            share(self.changed),
            share(self.unexplored),
            self.alarm
        )
    }
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    let args = Args::parse();
    if args.photographs {
        photographs(&args.pre_blur);
        return;
    }
    let seq = match Sequence::open(&tum::fr1_rpy_dir()) {
        Ok(Some(seq)) => seq,
        Ok(None) => {
            eprintln!("no TUM sequence in {}", tum::fr1_rpy_dir().display());
            std::process::exit(2);
        }
        Err(e) => panic!("{e}"),
    };
    if args.cell_scale {
        cell_scale(&seq);
        return;
    }
    if args.statistics {
        statistics(&seq);
        return;
    }
    if args.persistence {
        persistence(&seq);
        return;
    }
    let n = seq.len();
    let pictures = pictures_of(&seq);
    let pick = |ix: &[usize]| ix.iter().map(|&i| pictures[i].clone()).collect::<Vec<_>>();
    let dir = std::env::temp_dir().join(format!("novelty-real-footage-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a scratch folder");
    let (third, two_thirds) = (n / 3, 2 * n / 3);
    let last: Vec<usize> = (two_thirds..n).collect();
    type Split = (&'static str, Vec<usize>, Option<Vec<usize>>);
    let splits: [Split; 3] = [
        (
            "even-odd",
            (0..two_thirds).step_by(2).collect(),
            Some((1..two_thirds).step_by(2).collect()),
        ),
        (
            "thirds",
            (0..third).collect(),
            Some((third..two_thirds).collect()),
        ),
        ("one walk", (0..two_thirds).collect(), None),
    ];
    let (with_placard, masks, showing) = placard_frames(&seq, &pictures, &last);

    println!(
        "| pre-blur | even-odd: revisits / other views (changed / unexplored / in alarm) | thirds | one walk | the placard, one walk: changed / unexplored / in alarm |"
    );
    println!("|---|---|---|---|---|");
    for (p, &pre_blur) in args.pre_blur.iter().enumerate() {
        let mut cells = Vec::new();
        let mut one_walk = None;
        for (name, learn, calibrate) in &splits {
            let model = dir.join(format!("{name}-{pre_blur}.gng"));
            let _ = std::fs::remove_file(&model);
            pass(&model, Mode::Learn, &seq, learn, &pick(learn), pre_blur);
            if let Some(c) = calibrate {
                pass(&model, Mode::Calibrate, &seq, c, &pick(c), pre_blur);
            }
            let out = pass(&model, Mode::Detect, &seq, &last, &pick(&last), pre_blur);
            let revisit = seq.revisits(learn, &last, 0.10, 10.0);
            let (mut back, mut other) = (Judged::default(), Judged::default());
            for (o, &r) in out.iter().zip(&revisit) {
                if r { back.add(o) } else { other.add(o) }
            }
            cells.push(format!(
                "{} frames: {}; {} frames: {}",
                back.frames,
                back.describe(),
                other.frames,
                other.describe()
            ));
            if learn.len() == two_thirds {
                one_walk = Some((model, out));
            }
        }
        let (model, unchanged) = one_walk.expect("the one-walk split");
        let out = pass(&model, Mode::Detect, &seq, &last, &with_placard, pre_blur);
        let mut judged = Judged::default();
        showing.iter().for_each(|&j| judged.add(&out[j]));
        println!(
            "| {pre_blur} | {} | {} | {} | {} frames: {} |",
            cells[0],
            cells[1],
            cells[2],
            judged.frames,
            judged.describe()
        );
        if p == 0 {
            details(&seq, &last, &unchanged, &out, &masks, &showing, pre_blur);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The placard in the frames `last` of `pictures`, written as JPEG and read back: the frames,
/// their true masks, and which of them show it (it covers 1 % of them, as in the test).
fn placard_frames(
    seq: &Sequence,
    pictures: &[Vec<u8>],
    last: &[usize],
) -> (Vec<Vec<u8>>, Vec<Vec<bool>>, Vec<usize>) {
    let n = seq.len();
    let facing = {
        let mut c = [0.0; 3];
        for f in &seq.frames {
            (0..3).for_each(|k| c[k] += f.pose.position[k] / n as f64);
        }
        c
    };
    let butterfly = Picture::load("butterfly.jpg").unwrap_or_else(|e| panic!("{e}"));
    let placard = Placard::facing(
        PLACARD_CENTRE,
        facing,
        PLACARD_SIZE.0,
        PLACARD_SIZE.1,
        butterfly,
    );
    let mut masks = Vec::new();
    let frames: Vec<Vec<u8>> = last
        .iter()
        .map(|&i| {
            let mut rgb = pictures[i].clone();
            masks.push(placard.project(&mut rgb, W, H, &seq.frames[i].pose, &FR1_INTRINSICS));
            as_jpeg(&rgb)
        })
        .collect();
    let showing = (0..masks.len())
        .filter(|&j| masks[j].iter().filter(|&&m| m).count() * 100 >= W * H)
        .collect();
    (frames, masks, showing)
}

/// Every frame of the sequence, decoded to RGB.
fn pictures_of(seq: &Sequence) -> Vec<Vec<u8>> {
    seq.frames
        .iter()
        .map(|f| {
            Picture::load_path(&f.path)
                .unwrap_or_else(|e| panic!("{e}"))
                .rgb
        })
        .collect()
}

/// What `--cell-scale` and `--statistics` work on: the pictures, the last third with and
/// without the placard, a scratch folder named after `name`, and the two splits that
/// calibrate (learning frames, calibration frames).
struct Calibrating {
    pictures: Vec<Vec<u8>>,
    last: Vec<usize>,
    with_placard: Vec<Vec<u8>>,
    showing: Vec<usize>,
    dir: std::path::PathBuf,
    splits: [(&'static str, Vec<usize>, Vec<usize>); 2],
}

impl Calibrating {
    /// The pictures of frames `ix`, for a pass.
    fn pick(&self, ix: &[usize]) -> Vec<Vec<u8>> {
        ix.iter().map(|&i| self.pictures[i].clone()).collect()
    }
}

fn calibrating(seq: &Sequence, name: &str) -> Calibrating {
    let n = seq.len();
    let pictures = pictures_of(seq);
    let (third, two_thirds) = (n / 3, 2 * n / 3);
    let last: Vec<usize> = (two_thirds..n).collect();
    let (with_placard, _, showing) = placard_frames(seq, &pictures, &last);
    let dir = std::env::temp_dir().join(format!("novelty-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a scratch folder");
    let splits = [
        (
            "even-odd",
            (0..two_thirds).step_by(2).collect(),
            (1..two_thirds).step_by(2).collect(),
        ),
        (
            "thirds",
            (0..third).collect(),
            (third..two_thirds).collect(),
        ),
    ];
    Calibrating {
        pictures,
        last,
        with_placard,
        showing,
        dir,
        splits,
    }
}

/// `--cell-scale`: per split that calibrates, the calibration walk's mean score of each cell
/// (over the frames where it is explored); a frame's worst explored cell as it is, and its
/// worst explored cell divided by that mean, each against the calibration walk's 99th
/// percentile of the same: the unchanged last third's judged frames above it, and the
/// placard's frames judged and above it.
fn cell_scale(seq: &Sequence) {
    let set_up = calibrating(seq, "cell-scale");
    let pick = |ix: &[usize]| set_up.pick(ix);
    let Calibrating {
        last,
        with_placard,
        showing,
        dir,
        splits,
        ..
    } = &set_up;
    println!(
        "| split | frame score | calibration's 99 % | unchanged last third: judged frames above | the placard: frames judged / above |"
    );
    println!("|---|---|---|---|---|");
    let judged = |o: &Outcome| o.decision.is_some_and(|d| d.judged());
    for (name, learn, calibrate) in splits {
        let model = dir.join(format!("{name}.gng"));
        let _ = std::fs::remove_file(&model);
        pass(&model, Mode::Learn, seq, learn, &pick(learn), 0);
        let walk = pass(&model, Mode::Calibrate, seq, calibrate, &pick(calibrate), 0);
        let unchanged = pass(&model, Mode::Detect, seq, last, &pick(last), 0);
        let placard = pass(&model, Mode::Detect, seq, last, with_placard, 0);
        let cells = COLUMNS * ROWS;
        let (mut sum, mut count) = (vec![0.0; cells], vec![0usize; cells]);
        for a in walk
            .iter()
            .filter(|o| judged(o))
            .filter_map(|o| o.assessment.as_ref())
        {
            for k in (0..cells).filter(|&k| a.is_explored(k)) {
                sum[k] += a.strips[k].score;
                count[k] += 1;
            }
        }
        let mean: Vec<f64> = (0..cells)
            .map(|k| sum[k] / count[k].max(1) as f64)
            .collect();
        // A cell the walk never explored takes the mean of all cells.
        let all = sum.iter().sum::<f64>() / count.iter().sum::<usize>().max(1) as f64;
        let scale: Vec<f64> = (0..cells)
            .map(|k| if count[k] > 0 { mean[k] } else { all })
            .collect();
        let explored: Vec<f64> = (0..cells)
            .filter(|&k| count[k] > 0)
            .map(|k| mean[k])
            .collect();
        eprintln!(
            "{name}: the calibration walk's cell means range from {:.2} to {:.2}",
            explored.iter().copied().fold(f64::INFINITY, f64::min),
            explored.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        );
        for (label, scaled) in [("worst cell", false), ("worst cell / its mean", true)] {
            let stat = |o: &Outcome| {
                let a = o.assessment.as_ref().expect("a score");
                (0..cells)
                    .filter(|&k| a.is_explored(k))
                    .map(|k| {
                        let s = a.strips[k].score;
                        if scaled { s / scale[k] } else { s }
                    })
                    .fold(f64::NEG_INFINITY, f64::max)
            };
            let mut walk_stats: Vec<f64> = walk.iter().filter(|o| judged(o)).map(stat).collect();
            let t = quantile(&mut walk_stats, 0.99);
            let base: Vec<&Outcome> = unchanged.iter().filter(|o| judged(o)).collect();
            let above = base.iter().filter(|o| stat(o) > t).count();
            let seen = showing.iter().filter(|&&j| judged(&placard[j])).count();
            let found = showing
                .iter()
                .filter(|&&j| judged(&placard[j]) && stat(&placard[j]) > t)
                .count();
            let share = |k: usize, of: usize| 100.0 * k as f64 / of.max(1) as f64;
            println!(
                "| {name} | {label} | {t:.2} | {:.1} % of {} | {:.1} % / {:.1} % of {} |",
                share(above, base.len()),
                base.len(),
                share(seen, showing.len()),
                share(found, showing.len()),
                showing.len()
            );
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// The one-walk model's unchanged frames' scores by the camera's turn, and the placard's cell
/// against the same cell of the same frame without it.
fn details(
    seq: &Sequence,
    last: &[usize],
    unchanged: &[Outcome],
    with_placard: &[Outcome],
    masks: &[Vec<bool>],
    showing: &[usize],
    pre_blur: usize,
) {
    println!("\npre-blur {pre_blur}, the one-walk model on the unchanged last third:\n");
    println!("| camera turning (°/s) | frames judged | frame score: median / 90 % / highest |");
    println!("|---|---|---|");
    let speed = |j: usize| {
        let (a, b) = (&seq.frames[last[j] - 1], &seq.frames[last[j]]);
        b.pose.angle_to(&a.pose) / (b.time - a.time)
    };
    for (lo, hi) in [(0.0, 60.0), (60.0, 100.0), (100.0, f64::INFINITY)] {
        let mut scores: Vec<f64> = (0..unchanged.len())
            .filter(|&j| (lo..hi).contains(&speed(j)))
            .filter(|&j| unchanged[j].decision.is_some_and(|d| d.judged()))
            .map(|j| unchanged[j].assessment.as_ref().expect("a score").score)
            .collect();
        println!(
            "| {lo:.0}–{hi:.0} | {} | {:.2} / {:.2} / {:.2} |",
            scores.len(),
            quantile(&mut scores, 0.5),
            quantile(&mut scores, 0.9),
            quantile(&mut scores, 1.0)
        );
    }
    // The cell the placard covers most, with and without it, where that cell is explored.
    let (mut on, mut off, mut worst_elsewhere, mut thresholds) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for &j in showing {
        let mut covered = [0usize; COLUMNS * ROWS];
        for (i, _) in masks[j].iter().enumerate().filter(|(_, m)| **m) {
            covered[(i / W) * ROWS / H * COLUMNS + (i % W) * COLUMNS / W] += 1;
        }
        let k = (0..covered.len())
            .max_by_key(|&k| covered[k])
            .expect("cells");
        let (a, b) = (
            with_placard[j].assessment.as_ref().expect("a score"),
            unchanged[j].assessment.as_ref().expect("a score"),
        );
        if !a.is_explored(k) || !unchanged[j].decision.is_some_and(|d| d.judged()) {
            continue;
        }
        on.push(a.strips[k].score);
        off.push(b.strips[k].score);
        worst_elsewhere.push(b.score);
        if let Some(t) = with_placard[j].decision.and_then(|d| d.threshold) {
            thresholds.push(t);
        }
    }
    println!(
        "\nThe placard's cell, on the {} frames where it is explored: median score {:.2} with the \
         placard, {:.2} without; the same frames' worst cell without the placard: median {:.2}, \
         90 % {:.2}; their threshold: median {:.2}.",
        on.len(),
        quantile(&mut on, 0.5),
        quantile(&mut off, 0.5),
        quantile(&mut worst_elsewhere.clone(), 0.5),
        quantile(&mut worst_elsewhere, 0.9),
        quantile(&mut thresholds, 0.5)
    );
    // The placard's frames by how much of the frame it covers.
    println!(
        "\n| the placard covers (% of the frame) | frames | unexplored | changed | its frame score: median |"
    );
    println!("|---|---|---|---|---|");
    for (lo, hi) in [(1.0, 2.0), (2.0, 4.0), (4.0, 8.0), (8.0, 100.0)] {
        let of = |j: usize| 100.0 * masks[j].iter().filter(|&&m| m).count() as f64 / (W * H) as f64;
        let group: Vec<usize> = showing
            .iter()
            .copied()
            .filter(|&j| (lo..hi).contains(&of(j)))
            .collect();
        let decisions: Vec<_> = group
            .iter()
            .map(|&j| with_placard[j].decision.expect("a decision"))
            .collect();
        let mut scores: Vec<f64> = group
            .iter()
            .filter(|&&j| with_placard[j].decision.is_some_and(|d| d.judged()))
            .map(|&j| with_placard[j].assessment.as_ref().expect("a score").score)
            .collect();
        println!(
            "| {lo:.0}–{hi:.0} | {} | {} | {} | {:.2} |",
            group.len(),
            decisions.iter().filter(|d| !d.judged()).count(),
            decisions.iter().filter(|d| d.changed).count(),
            quantile(&mut scores, 0.5)
        );
    }
}

/// The photographic room's walks (testkit's `site`) learnt, calibrated and detected with each
/// pre-blur: the unchanged walk's frames judged changed, the new objects' frames above its
/// 1 % score and flagged, and each moved picture's frames flagged (frames where they cover
/// 1 %, as tests/photographs.rs counts them).
fn photographs(pre_blurs: &[usize]) {
    use novelty_testkit::site::{Pass, PhotoSite, Recording};
    let site = PhotoSite::new(Recording::default()).unwrap_or_else(|e| panic!("{e}"));
    let run = |model: &Path, mode: Mode, pass: &Pass, r: usize| {
        let (poses, _) = PoseTrack::parse(&pass.sidecar, PoseFormat::Tum).expect("the poses");
        let rgb: Vec<Vec<u8>> = pass
            .frames
            .iter()
            .map(|f| box_blur_of(f, pass.width, pass.height, r))
            .collect();
        let frames = Frames {
            rgb: &rgb,
            width: pass.width,
            height: pass.height,
            fps: site.recording.fps,
            poses: Some(&poses),
        };
        chain::run(model, mode, &frames, &ChainSettings::default())
            .unwrap_or_else(|e| panic!("{e}"))
    };
    let changed = |o: &Outcome| o.decision.is_some_and(|d| d.changed);
    let score = |o: &Outcome| o.assessment.as_ref().map_or(0.0, |a| a.score);
    let (learn, calibration, unchanged) = (
        site.learn_walk(),
        site.calibration_walk(),
        site.test_walk(&[]),
    );
    let objects: Vec<Pass> = site
        .room
        .new_objects()
        .unwrap_or_else(|e| panic!("{e}"))
        .iter()
        .map(|o| site.test_walk(&[o]))
        .collect();
    let moved: Vec<Pass> = site
        .room
        .moved_objects()
        .iter()
        .map(|o| site.test_walk(&[o]))
        .collect();
    let dir = std::env::temp_dir().join(format!("novelty-photo-blur-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a scratch folder");
    println!(
        "| pre-blur (px of 320) | unchanged walk flagged (alarm frames) | new objects: above its 1 % score / flagged | moved pictures flagged |"
    );
    println!("|---|---|---|---|");
    for &r in pre_blurs {
        let model = dir.join(format!("photographs-{r}.gng"));
        let _ = std::fs::remove_file(&model);
        run(&model, Mode::Learn, &learn, r);
        run(&model, Mode::Calibrate, &calibration, r);
        let base = run(&model, Mode::Detect, &unchanged, r);
        let mut scores: Vec<f64> = base.iter().map(score).collect();
        let t1 = quantile(&mut scores, 0.99);
        let share = |k: usize, n: usize| 100.0 * k as f64 / n.max(1) as f64;
        let alarms = base
            .iter()
            .filter(|o| o.decision.is_some_and(|d| d.alarm))
            .count();
        let (mut shown, mut above, mut flagged) = (0, 0, 0);
        for pass in &objects {
            let out = run(&model, Mode::Detect, pass, r);
            for i in pass.showing(0.01) {
                shown += 1;
                above += usize::from(score(&out[i]) > t1);
                flagged += usize::from(changed(&out[i]));
            }
        }
        let moved: Vec<String> = moved
            .iter()
            .map(|pass| {
                let out = run(&model, Mode::Detect, pass, r);
                let frames = pass.showing(0.01);
                let k = frames.iter().filter(|&&i| changed(&out[i])).count();
                format!("{:.1} %", share(k, frames.len()))
            })
            .collect();
        println!(
            "| {r} | {:.2} % ({alarms}) | {:.1} % / {:.1} % | {} |",
            share(base.iter().filter(|o| changed(o)).count(), base.len()),
            share(above, shown),
            share(flagged, shown),
            moved.join(", ")
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--statistics`: frame statistics other than the worst explored cell, each against its own
/// 99th percentile on the split's calibration walk (its judged frames: `learn` gives no
/// assessment of the one walk's revisits): the unchanged last third's judged frames above, the
/// placard's above.
fn statistics(seq: &Sequence) {
    let set_up = calibrating(seq, "statistics");
    let pick = |ix: &[usize]| set_up.pick(ix);
    let Calibrating {
        last,
        with_placard,
        showing,
        dir,
        splits,
        ..
    } = &set_up;
    let speed = |i: usize| {
        let (a, b) = (&seq.frames[i.max(1) - 1], &seq.frames[i.max(1)]);
        b.pose.angle_to(&a.pose) / (b.time - a.time)
    };
    let judged = |o: &Outcome| o.decision.is_some_and(|d| d.judged());
    let explored_scores = |a: &Assessment| -> Vec<f64> {
        (0..a.strips.len())
            .filter(|&k| a.is_explored(k))
            .map(|k| a.strips[k].score)
            .collect()
    };
    let worst = |a: &Assessment| {
        explored_scores(a)
            .into_iter()
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let median = |a: &Assessment| {
        let mut s = explored_scores(a);
        quantile(&mut s, 0.5)
    };
    println!(
        "| split | statistic | calibration frames | its 99 % | unchanged last third above | the placard above |"
    );
    println!("|---|---|---|---|---|---|");
    for (name, learn, calibrate) in splits {
        let model = dir.join(format!("{name}.gng"));
        let _ = std::fs::remove_file(&model);
        pass(&model, Mode::Learn, seq, learn, &pick(learn), 0);
        // The calibration: (sequence frame, assessment).
        let calibration: Vec<(usize, Assessment)> =
            pass(&model, Mode::Calibrate, seq, calibrate, &pick(calibrate), 0)
                .into_iter()
                .zip(calibrate)
                .filter(|(o, _)| judged(o))
                .filter_map(|(o, &i)| o.assessment.map(|a| (i, a)))
                .collect();
        let unchanged = pass(&model, Mode::Detect, seq, last, &pick(last), 0);
        let placard = pass(&model, Mode::Detect, seq, last, with_placard, 0);
        // Speed classes by the calibration's speeds (quartiles), and each class's median worst
        // cell: the blur model.
        let mut speeds: Vec<f64> = calibration.iter().map(|(i, _)| speed(*i)).collect();
        let edges: Vec<f64> = [0.25, 0.5, 0.75]
            .iter()
            .map(|&q| quantile(&mut speeds, q))
            .collect();
        let class = |s: f64| edges.iter().filter(|&&e| s >= e).count();
        let mut class_median = [0.0f64; 4];
        for (c, m) in class_median.iter_mut().enumerate() {
            let mut w: Vec<f64> = calibration
                .iter()
                .filter(|(i, _)| class(speed(*i)) == c)
                .map(|(_, a)| worst(a))
                .collect();
            *m = quantile(&mut w, 0.5);
        }
        eprintln!("{name}: speed quartiles {edges:.0?} °/s, median worst cell {class_median:.2?}");
        type Stat<'a> = Box<dyn Fn(usize, &Assessment) -> f64 + 'a>;
        let stats: Vec<(&str, Stat)> = vec![
            ("worst cell", Box::new(|_, a| worst(a))),
            (
                "worst / median cell",
                Box::new(|_, a| worst(a) / (median(a) + 0.05)),
            ),
            ("worst − median cell", Box::new(|_, a| worst(a) - median(a))),
            (
                "worst / its speed class's median",
                Box::new(|i, a| worst(a) / class_median[class(speed(i))]),
            ),
        ];
        for (label, stat) in &stats {
            let mut cal: Vec<f64> = calibration.iter().map(|(i, a)| stat(*i, a)).collect();
            let t = quantile(&mut cal, 0.99);
            let base: Vec<(usize, &Outcome)> = last
                .iter()
                .zip(&unchanged)
                .filter(|(_, o)| judged(o))
                .map(|(&i, o)| (i, o))
                .collect();
            let above = base
                .iter()
                .filter(|(i, o)| stat(*i, o.assessment.as_ref().expect("a score")) > t)
                .count();
            let found = showing
                .iter()
                .filter(|&&j| {
                    judged(&placard[j])
                        && stat(last[j], placard[j].assessment.as_ref().expect("a score")) > t
                })
                .count();
            let share = |k: usize, of: usize| 100.0 * k as f64 / of.max(1) as f64;
            println!(
                "| {name} | {label} | {} | {t:.2} | {:.1} % of {} | {:.1} % of {} |",
                cal.len(),
                share(above, base.len()),
                base.len(),
                share(found, showing.len()),
                showing.len()
            );
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// A cell's score held over `frames` consecutive frames: for each explored cell of frame t, the
/// least of its score and, in each of the `frames` − 1 frames before, the highest explored
/// score within d · `reach` cells of it (d frames back; the camera moves between them); the
/// frame's worst of those. NaN for a frame not judged; 0 while frames before are missing.
fn persistent(outcomes: &[Option<&Assessment>], frames: usize, reach: usize) -> Vec<f64> {
    (0..outcomes.len())
        .map(|t| {
            let Some(a) = outcomes[t] else {
                return f64::NAN;
            };
            let mut worst = 0.0f64;
            for k in (0..a.strips.len()).filter(|&k| a.is_explored(k)) {
                let (r, c) = (k / COLUMNS, k % COLUMNS);
                let mut held = a.strips[k].score;
                for d in 1..frames {
                    let Some(p) = t.checked_sub(d).and_then(|u| outcomes[u]) else {
                        held = 0.0;
                        break;
                    };
                    let w = d * reach;
                    let mut best = 0.0f64;
                    for rr in r.saturating_sub(w)..=(r + w).min(ROWS - 1) {
                        for cc in c.saturating_sub(w)..=(c + w).min(COLUMNS - 1) {
                            let q = rr * COLUMNS + cc;
                            if p.is_explored(q) {
                                best = best.max(p.strips[q].score);
                            }
                        }
                    }
                    held = held.min(best);
                }
                worst = worst.max(held);
            }
            worst
        })
        .collect()
}

/// The assessments of `v`, borrowed.
fn refs(v: &[Option<Assessment>]) -> Vec<Option<&Assessment>> {
    v.iter().map(Option::as_ref).collect()
}

/// `--persistence`: per split, the worst cell held over consecutive frames (`persistent`)
/// against its own 99th percentile on the split's calibration walk (the one-walk split has
/// none: its calibration is the learning's revisits, of which a pass keeps only the frame's
/// score), and against the highest the unchanged last third gives, a bound no threshold set
/// beforehand can beat.
fn persistence(seq: &Sequence) {
    let set_up = calibrating(seq, "persistence");
    let pick = |ix: &[usize]| set_up.pick(ix);
    let Calibrating {
        last,
        with_placard,
        showing,
        dir,
        splits,
        ..
    } = &set_up;
    let judged = |o: &Outcome| o.decision.is_some_and(|d| d.judged());
    let assessed = |out: Vec<Outcome>| -> Vec<Option<Assessment>> {
        out.into_iter()
            .map(|o| if judged(&o) { o.assessment } else { None })
            .collect()
    };
    let share = |k: usize, of: usize| 100.0 * k as f64 / of.max(1) as f64;
    println!(
        "| split | frames held, reach | calibration's 99 % | unchanged last third above it (highest) | the placard above it | the placard above the unchanged's highest (its median) | the placard not judged |"
    );
    println!("|---|---|---|---|---|---|---|");
    let two_thirds = 2 * seq.len() / 3;
    let mut splits: Vec<(&str, Vec<usize>, Vec<usize>)> = splits.to_vec();
    splits.push(("one walk", (0..two_thirds).collect(), Vec::new()));
    for (name, learn, calibrate) in &splits {
        let model = dir.join(format!("{name}.gng"));
        let _ = std::fs::remove_file(&model);
        pass(&model, Mode::Learn, seq, learn, &pick(learn), 0);
        let calibration = if calibrate.is_empty() {
            Vec::new()
        } else {
            assessed(pass(
                &model,
                Mode::Calibrate,
                seq,
                calibrate,
                &pick(calibrate),
                0,
            ))
        };
        let unchanged = assessed(pass(&model, Mode::Detect, seq, last, &pick(last), 0));
        let placard = assessed(pass(&model, Mode::Detect, seq, last, with_placard, 0));
        for (frames, reach) in [(1, 0), (2, 1), (3, 1), (4, 1), (6, 1)] {
            let mut cal: Vec<f64> = persistent(&refs(&calibration), frames, reach)
                .into_iter()
                .filter(|v| !v.is_nan())
                .collect();
            let t = quantile(&mut cal, 0.99);
            let base: Vec<f64> = persistent(&refs(&unchanged), frames, reach)
                .into_iter()
                .filter(|v| !v.is_nan())
                .collect();
            let highest = base.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let p = persistent(&refs(&placard), frames, reach);
            let above = |t: f64| showing.iter().filter(|&&j| p[j] > t).count();
            let n = showing.len();
            let with_calibration = if t.is_nan() {
                format!("– | – ({highest:.2}) | –")
            } else {
                format!(
                    "{t:.2} | {:.1} % of {} ({highest:.2}) | {:.1} %",
                    share(base.iter().filter(|&&v| v > t).count(), base.len()),
                    base.len(),
                    share(above(t), n)
                )
            };
            let mut held: Vec<f64> = showing
                .iter()
                .map(|&j| p[j])
                .filter(|v| !v.is_nan())
                .collect();
            println!(
                "| {name} | {frames}, {reach} | {with_calibration} | {:.1} % (median {:.2}) | {:.1} % of {n} |",
                share(above(highest), n),
                quantile(&mut held, 0.5),
                share(showing.iter().filter(|&&j| p[j].is_nan()).count(), n),
            );
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}
