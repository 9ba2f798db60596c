// SPDX-License-Identifier: MPL-2.0
// Camera poses from a sidecar file, in plain Rust: parsing (TUM RGB-D trajectories and CSV),
// and the pose at any time, interpolated linearly in position and by slerp in orientation.

use std::fmt;

mod ptz;

pub use ptz::{MAX_ZOOM, PtzLimits, ptz_orientation};

/// A camera pose: position in metres, orientation as a unit quaternion (x, y, z, w).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub position: [f64; 3],
    pub orientation: [f64; 4],
}

/// The furthest a position may be from its trajectory's origin on any axis, in metres: no
/// camera's trajectory reaches it, and feature distances stay far from overflow within it.
pub const MAX_POSITION: f64 = 1e6;
/// The largest a quaternion's component may be before normalisation: its squared length stays
/// far from overflow.
pub const MAX_QUATERNION: f64 = 1e6;
/// The largest time a pose may have, in seconds either way: GStreamer's clock (nanoseconds in
/// 64 bits) ends at about 1.8·10¹⁰ s.
pub const MAX_TIME: f64 = 1.8e10;

impl Pose {
    /// Checks that the pose is one a camera can have: a finite position within
    /// `MAX_POSITION`, and a finite, non-zero quaternion within `MAX_QUATERNION`.
    pub fn check(&self) -> Result<(), String> {
        check_pose(self.position, self.orientation).map(|_| ())
    }
}

/// As `Pose::check`; gives the quaternion's length.
fn check_pose(position: [f64; 3], q: [f64; 4]) -> Result<f64, String> {
    for (v, name) in position.iter().zip(["x", "y", "z"]) {
        if !v.is_finite() || v.abs() > MAX_POSITION {
            return Err(format!(
                "position {name} is {v:e}: a position must be finite and within ±{MAX_POSITION:e} m"
            ));
        }
    }
    for (v, name) in q.iter().zip(["qx", "qy", "qz", "qw"]) {
        if !v.is_finite() || v.abs() > MAX_QUATERNION {
            return Err(format!(
                "quaternion {name} is {v:e}: a component must be finite and within \
                 ±{MAX_QUATERNION:e}"
            ));
        }
    }
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if norm < ZERO_QUATERNION {
        return Err("the orientation quaternion is zero, which is no rotation".into());
    }
    Ok(norm)
}

/// The layouts a pose file can have.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PoseFormat {
    /// Decide from the content: a first line with letters and commas is a CSV header.
    Auto,
    /// `timestamp tx ty tz qx qy qz qw`, whitespace separated, `#` comments.
    Tum,
    /// A header naming the columns: `time,x,y,z,qx,qy,qz,qw` or `time,x,y,yaw`.
    Csv,
    /// EuRoC MAV's ground truth (ASL CSV): a `#timestamp, p_RS_R_x [m], …, q_RS_w [], q_RS_x [],
    /// …` header, times in nanoseconds, the quaternion w first (read by its columns' names);
    /// further columns (velocities, biases) are ignored.
    Euroc,
    /// KITTI odometry poses: a 3×4 matrix `[R | t]` a line, row by row, twelve numbers; the
    /// times are in a file of their own (`PoseTrack::parse_kitti`, `parse_times`).
    Kitti,
    /// A PTZ camera's positions: `time,pan,tilt,zoom` in seconds, degrees and a zoom factor
    /// (`PoseTrack::parse_ptz`, which also reads ONVIF's normalised values); found by `Auto`
    /// from a CSV header with `pan` and `tilt` columns.
    Ptz,
}

/// Why a pose file was refused: its line (1-based) when one is to blame.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseError {
    pub line: Option<usize>,
    pub message: String,
}

impl fmt::Display for PoseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(line) => write!(f, "line {line}: {}", self.message),
            None => f.write_str(&self.message),
        }
    }
}

impl std::error::Error for PoseError {}

fn error_at(line: usize, message: impl Into<String>) -> PoseError {
    PoseError {
        line: Some(line),
        message: message.into(),
    }
}

/// Something in the file worth telling the user that did not stop it loading.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseWarning {
    pub line: usize,
    pub message: String,
}

// Quaternions whose length is further than this from 1 are worth a warning when normalised.
const UNIT_TOLERANCE: f64 = 1e-3;
const ZERO_QUATERNION: f64 = 1e-9;

/// A trajectory: poses at increasing times. Stored column-wise, about 48 bytes a pose (the
/// orientation as f32, ample for a unit quaternion).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PoseTrack {
    times: Vec<f64>,
    coarse: Vec<f64>,
    positions: Vec<[f64; 3]>,
    orientations: Vec<[f32; 4]>,
    // A PTZ camera's zoom factor at each sample; empty for every other track (zoom 1).
    zooms: Vec<f32>,
}

/// What the track says about a moment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PoseAt {
    /// A pose; `interpolated` when it lies strictly between two samples.
    Pose { pose: Pose, interpolated: bool },
    /// Between samples `before` and `before + 1`, further apart than the allowed gap.
    Gap { before: usize },
    /// Before the first sample or after the last.
    OutsideSpan,
}

impl PoseTrack {
    /// Parses a pose file's text. Returns the track and the warnings worth logging.
    pub fn parse(
        text: &str,
        format: PoseFormat,
    ) -> Result<(PoseTrack, Vec<PoseWarning>), PoseError> {
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty());
        // EuRoC's header is a `#` line: the first line says whether it is one.
        let Some((first_no, first)) = lines.next() else {
            return Err(PoseError {
                line: None,
                message: "the file holds no poses".into(),
            });
        };
        let euroc = match format {
            PoseFormat::Euroc => true,
            PoseFormat::Auto => is_euroc_header(first),
            _ => false,
        };
        let mut lines = std::iter::once((first_no, first))
            .chain(lines)
            .filter(|&(no, l)| !l.starts_with('#') || (euroc && no == first_no));
        let Some((first_no, first)) = lines.next() else {
            return Err(PoseError {
                line: None,
                message: "the file holds no poses".into(),
            });
        };
        let format = match format {
            PoseFormat::Auto if euroc => PoseFormat::Euroc,
            PoseFormat::Auto => match detect(first_no, first)? {
                PoseFormat::Csv if ptz::is_ptz_header(first) => PoseFormat::Ptz,
                f => f,
            },
            f => f,
        };
        if format == PoseFormat::Ptz {
            return PoseTrack::parse_ptz(text, None);
        }
        if format == PoseFormat::Kitti {
            return Err(error_at(
                first_no,
                "KITTI poses hold no times: read them with their times file (posesidecar's \
                 `times-location`, the sequence's times.txt)",
            ));
        }
        let mut builder = Builder::default();
        match format {
            PoseFormat::Csv | PoseFormat::Euroc => {
                if format == PoseFormat::Euroc && !is_euroc_header(first) {
                    return Err(error_at(
                        first_no,
                        format!(
                            "not a EuRoC header: expected `#timestamp, p_RS_R_x [m], p_RS_R_y \
                             [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []`, \
                             found `{}`",
                            truncate(first)
                        ),
                    ));
                }
                let columns = CsvColumns::from_header(first_no, first)?;
                for (no, line) in lines {
                    builder.push_csv(no, line, &columns)?;
                }
            }
            _ => {
                builder.push_tum(first_no, first)?;
                for (no, line) in lines {
                    builder.push_tum(no, line)?;
                }
            }
        }
        if builder.track.is_empty() {
            return Err(PoseError {
                line: None,
                message: "the file has a header but no poses".into(),
            });
        }
        builder.track.finish();
        Ok((builder.track, builder.warnings))
    }

    /// Parses KITTI poses, a 3×4 matrix `[R | t]` a line, the pose of line k at `times[k]`
    /// (`parse_times` of the sequence's times.txt): one time a pose.
    pub fn parse_kitti(
        text: &str,
        times: &[f64],
    ) -> Result<(PoseTrack, Vec<PoseWarning>), PoseError> {
        let mut builder = Builder::default();
        let mut count = 0;
        for (no, line) in text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
        {
            let Some(&t) = times.get(count) else {
                return Err(error_at(
                    no,
                    format!(
                        "pose {} has no time: the times file holds {}",
                        count + 1,
                        times.len()
                    ),
                ));
            };
            builder.push_kitti(no, line, t)?;
            count += 1;
        }
        if count == 0 {
            return Err(PoseError {
                line: None,
                message: "the file holds no poses".into(),
            });
        }
        if count != times.len() {
            return Err(PoseError {
                line: None,
                message: format!(
                    "{count} poses for {} times: the times file is not this sequence's",
                    times.len()
                ),
            });
        }
        builder.track.finish();
        Ok((builder.track, builder.warnings))
    }

    /// A track of `samples` (time in seconds, pose), sorted by time: poses a bag's messages
    /// gave, each already checked and of unit quaternion. Refused when there are none or a
    /// time is beyond GStreamer's clock.
    pub fn from_samples(mut samples: Vec<(f64, Pose)>) -> Result<PoseTrack, PoseError> {
        if samples.is_empty() {
            return Err(PoseError {
                line: None,
                message: "no poses".into(),
            });
        }
        samples.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut builder = Builder::default();
        for (k, (t, pose)) in samples.into_iter().enumerate() {
            builder
                .push(k + 1, t, pose.position, pose.orientation)
                .map_err(|e| PoseError {
                    line: None,
                    message: e.message,
                })?;
        }
        builder.track.finish();
        Ok(builder.track)
    }

    pub fn len(&self) -> usize {
        self.times.len()
    }

    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// Time of sample `i`, in the file's seconds.
    pub fn time(&self, i: usize) -> f64 {
        self.times[i]
    }

    /// Bytes the track holds on the heap.
    pub fn heap_bytes(&self) -> usize {
        (self.times.capacity() + self.coarse.capacity()) * size_of::<f64>()
            + self.positions.capacity() * size_of::<[f64; 3]>()
            + self.orientations.capacity() * size_of::<[f32; 4]>()
            + self.zooms.capacity() * size_of::<f32>()
    }

    /// Whether the track holds a zoom a sample (a PTZ camera's).
    pub fn has_zoom(&self) -> bool {
        !self.zooms.is_empty()
    }

    /// The zoom factor at time `t`, where `at_near` found a pose and left `hint`: linear
    /// between the samples around `t`; 1 for a track without zooms.
    pub fn zoom_at(&self, t: f64, hint: usize) -> f64 {
        let n = self.zooms.len();
        if n == 0 {
            return 1.0;
        }
        let after = hint.min(n - 1);
        let (z1, t1) = (f64::from(self.zooms[after]), self.times[after]);
        if after == 0 || t >= t1 {
            return z1;
        }
        let (z0, t0) = (f64::from(self.zooms[after - 1]), self.times[after - 1]);
        let f = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
        z0 + f * (z1 - z0)
    }

    /// Shifts every time so that the first sample is at 0.
    pub fn rebase_to_first_sample(&mut self) {
        if let Some(&t0) = self.times.first() {
            for t in &mut self.times {
                *t -= t0;
            }
            self.finish();
        }
    }

    pub fn sample(&self, i: usize) -> Pose {
        Pose {
            position: self.positions[i],
            orientation: self.orientations[i].map(f64::from),
        }
    }

    /// The pose at time `t` (seconds), interpolated between the samples around it when they
    /// are at most `max_gap` seconds apart. O(log n).
    pub fn at(&self, t: f64, max_gap: f64) -> PoseAt {
        self.at_near(t, max_gap, &mut 0)
    }

    /// As `at`, starting the search from `hint` (a sample index, updated to where `t` was
    /// found): frames in order find their samples in O(1), a seek in O(log n).
    pub fn at_near(&self, t: f64, max_gap: f64, hint: &mut usize) -> PoseAt {
        let n = self.times.len();
        if n == 0 || !t.is_finite() || t < self.times[0] || t > self.times[n - 1] {
            return PoseAt::OutsideSpan;
        }
        // First sample at or after t.
        let after = self.first_at_or_after(t, (*hint).min(n - 1));
        *hint = after;
        if self.times[after] == t {
            return PoseAt::Pose {
                pose: self.sample(after),
                interpolated: false,
            };
        }
        let before = after - 1;
        let (t0, t1) = (self.times[before], self.times[after]);
        if t1 - t0 > max_gap {
            return PoseAt::Gap { before };
        }
        let f = (t - t0) / (t1 - t0);
        let (a, b) = (self.sample(before), self.sample(after));
        let position = std::array::from_fn(|k| a.position[k] + f * (b.position[k] - a.position[k]));
        PoseAt::Pose {
            pose: Pose {
                position,
                orientation: slerp(a.orientation, b.orientation, f),
            },
            interpolated: true,
        }
    }
}

// Every COARSE-th time, kept apart: a small index (1/64 of the times) that stays in cache, so
// a search anywhere in a long file touches few cache lines.
const COARSE: usize = 64;
// How far past the previous answer the next frame is looked for before a full search.
const NEAR: usize = 8;

impl PoseTrack {
    /// The first index whose time is ≥ `t` (which lies within the span): first beside `hint`,
    /// where the next frame of a playing stream lands, then through the coarse index.
    fn first_at_or_after(&self, t: f64, hint: usize) -> usize {
        let times = &self.times;
        let n = times.len();
        let lo = hint.saturating_sub(1);
        let hi = (hint + NEAR).min(n - 1);
        if times[lo] < t && t <= times[hi] {
            return lo + 1 + times[lo + 1..=hi].partition_point(|&s| s < t);
        }
        let k = self.coarse.partition_point(|&s| s < t);
        let start = k.saturating_sub(1) * COARSE;
        let end = (k * COARSE).min(n - 1);
        start + times[start..=end].partition_point(|&s| s < t)
    }

    fn finish(&mut self) {
        self.times.shrink_to_fit();
        self.positions.shrink_to_fit();
        self.orientations.shrink_to_fit();
        self.zooms.shrink_to_fit();
        self.coarse = self.times.iter().step_by(COARSE).copied().collect();
    }
}

/// Spherical linear interpolation between unit quaternions, along the shorter arc.
pub fn slerp(a: [f64; 4], b: [f64; 4], f: f64) -> [f64; 4] {
    let mut dot: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
    let mut b = b;
    if dot < 0.0 {
        b = b.map(|v| -v);
        dot = -dot;
    }
    let (wa, wb) = if dot > 0.9995 {
        // Nearly the same rotation: linear blend, normalised below.
        (1.0 - f, f)
    } else {
        let theta = dot.clamp(-1.0, 1.0).acos();
        let s = theta.sin();
        (((1.0 - f) * theta).sin() / s, (f * theta).sin() / s)
    };
    let q: [f64; 4] = std::array::from_fn(|k| wa * a[k] + wb * b[k]);
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    q.map(|v| v / norm)
}

/// The rotation matrix of unit quaternion `[qx, qy, qz, qw]`, row by row: it takes a vector in
/// the pose's own axes to the frame the pose is given in (its columns are the pose's axes
/// there), as KITTI's `R` does.
pub fn rotation_matrix(q: [f64; 4]) -> [[f64; 3]; 3] {
    let [x, y, z, w] = q;
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// Parses a times file (KITTI's times.txt): one time a line, in seconds, not going backwards.
pub fn parse_times(text: &str) -> Result<Vec<f64>, PoseError> {
    let mut times: Vec<f64> = Vec::new();
    for (no, line) in text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
    {
        let mut fields = line.split_ascii_whitespace();
        let t = number(no, fields.next().unwrap_or(""), "time")?;
        if let Some(extra) = fields.next() {
            return Err(error_at(
                no,
                format!("one time a line, found `{}` after it", truncate(extra)),
            ));
        }
        if t.abs() > MAX_TIME {
            return Err(error_at(
                no,
                format!("time {t:e} s is beyond the ±{MAX_TIME:e} s GStreamer's clock holds"),
            ));
        }
        if let Some(&prev) = times.last()
            && t < prev
        {
            return Err(error_at(
                no,
                format!("time {t} goes backwards (the one before is {prev})"),
            ));
        }
        times.push(t);
    }
    if times.is_empty() {
        return Err(PoseError {
            line: None,
            message: "the times file holds no times".into(),
        });
    }
    Ok(times)
}

/// The unit quaternion `[qx, qy, qz, qw]` of rotation matrix `r` (rows), or why `r` is no
/// rotation (its rows not orthonormal within 10⁻³, or a reflection).
fn quaternion_of(r: [[f64; 3]; 3]) -> Result<[f64; 4], String> {
    for i in 0..3 {
        for j in 0..3 {
            let d: f64 = (0..3).map(|k| r[i][k] * r[j][k]).sum();
            let want = if i == j { 1.0 } else { 0.0 };
            if (d - want).abs() > 1e-3 || !d.is_finite() {
                return Err(format!(
                    "the matrix is not a rotation (rows {i} and {j} have the product {d:.4}, \
                     not {want})"
                ));
            }
        }
    }
    let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
    if det < 0.0 {
        return Err("the matrix is a reflection (determinant −1), not a rotation".into());
    }
    // Shepperd's method: from the largest of the four squares, for precision.
    let trace = r[0][0] + r[1][1] + r[2][2];
    let q = if trace > 0.0 {
        let s = 2.0 * (trace + 1.0).sqrt();
        [
            (r[2][1] - r[1][2]) / s,
            (r[0][2] - r[2][0]) / s,
            (r[1][0] - r[0][1]) / s,
            s / 4.0,
        ]
    } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
        let s = 2.0 * (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt();
        [
            s / 4.0,
            (r[0][1] + r[1][0]) / s,
            (r[0][2] + r[2][0]) / s,
            (r[2][1] - r[1][2]) / s,
        ]
    } else if r[1][1] > r[2][2] {
        let s = 2.0 * (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt();
        [
            (r[0][1] + r[1][0]) / s,
            s / 4.0,
            (r[1][2] + r[2][1]) / s,
            (r[0][2] - r[2][0]) / s,
        ]
    } else {
        let s = 2.0 * (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt();
        [
            (r[0][2] + r[2][0]) / s,
            (r[1][2] + r[2][1]) / s,
            s / 4.0,
            (r[1][0] - r[0][1]) / s,
        ]
    };
    Ok(q)
}

/// Whether `line` is the header of EuRoC's ground truth: a `#` line of comma-separated names
/// with EuRoC's position and orientation columns.
fn is_euroc_header(line: &str) -> bool {
    let lower = line.to_ascii_lowercase();
    lower.starts_with('#')
        && lower.contains(',')
        && lower.contains("p_rs_r_x")
        && lower.contains("q_rs_w")
}

fn detect(line_no: usize, first: &str) -> Result<PoseFormat, PoseError> {
    let has_letters = first
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|t| !t.is_empty())
        .any(|t| t.parse::<f64>().is_err());
    if first.contains(',') && has_letters {
        return Ok(PoseFormat::Csv);
    }
    if !first.contains(',') && !has_letters {
        return Ok(if first.split_ascii_whitespace().count() == 12 {
            PoseFormat::Kitti
        } else {
            PoseFormat::Tum
        });
    }
    Err(error_at(
        line_no,
        format!(
            "unknown format: expected a TUM line `timestamp tx ty tz qx qy qz qw` or a CSV \
             header such as `time,x,y,z,qx,qy,qz,qw` or `time,x,y,yaw`, found `{}`",
            truncate(first)
        ),
    ))
}

fn truncate(s: &str) -> &str {
    match s.char_indices().nth(60) {
        Some((i, _)) => &s[..i],
        None => s,
    }
}

enum Orientation {
    Quaternion([usize; 4]),
    Yaw(usize),
}

struct CsvColumns {
    time: usize,
    // Seconds per unit of the time column: 1, or 1e-9 for nanoseconds.
    time_scale: f64,
    position: [Option<usize>; 3],
    orientation: Orientation,
    count: usize,
}

impl CsvColumns {
    fn from_header(line_no: usize, header: &str) -> Result<Self, PoseError> {
        // Names without quotes, case or a unit in brackets (EuRoC's `p_RS_R_x [m]`); the
        // time column's unit is kept apart: `[ns]`, or EuRoC's `#timestamp`, is nanoseconds.
        let columns: Vec<(String, String)> = header
            .split(',')
            .map(|n| {
                let n = n.trim().trim_matches('"').to_ascii_lowercase();
                match n.split_once('[') {
                    Some((name, unit)) => (
                        name.trim().to_string(),
                        unit.trim_end_matches(']').trim().to_string(),
                    ),
                    None => (n, String::new()),
                }
            })
            .collect();
        let names: Vec<String> = columns.iter().map(|(n, _)| n.clone()).collect();
        let find = |wanted: &[&str]| names.iter().position(|n| wanted.contains(&n.as_str()));
        let missing = |what: &str| {
            error_at(
                line_no,
                format!(
                    "the CSV header has no `{what}` column (found: {}); it needs \
                     time,x,y,z,qx,qy,qz,qw or time,x,y,yaw",
                    names.join(", ")
                ),
            )
        };
        let time =
            find(&["time", "timestamp", "t", "#timestamp"]).ok_or_else(|| missing("time"))?;
        let time_scale = if names[time] == "#timestamp" || columns[time].1 == "ns" {
            1e-9
        } else {
            1.0
        };
        let x = find(&["x", "tx", "p_rs_r_x"]).ok_or_else(|| missing("x"))?;
        let y = find(&["y", "ty", "p_rs_r_y"]).ok_or_else(|| missing("y"))?;
        let z = find(&["z", "tz", "p_rs_r_z"]);
        let quaternion = [
            find(&["qx", "q_rs_x"]),
            find(&["qy", "q_rs_y"]),
            find(&["qz", "q_rs_z"]),
            find(&["qw", "q_rs_w"]),
        ];
        let orientation = match (quaternion, find(&["yaw"])) {
            ([Some(a), Some(b), Some(c), Some(d)], _) => {
                if z.is_none() {
                    return Err(missing("z"));
                }
                Orientation::Quaternion([a, b, c, d])
            }
            (_, Some(yaw)) => Orientation::Yaw(yaw),
            _ => return Err(missing("qx, qy, qz, qw (or yaw)")),
        };
        Ok(CsvColumns {
            time,
            time_scale,
            position: [Some(x), Some(y), z],
            orientation,
            count: names.len(),
        })
    }
}

#[derive(Default)]
struct Builder {
    track: PoseTrack,
    warnings: Vec<PoseWarning>,
    last_line: usize,
}

fn number(line_no: usize, field: &str, what: &str) -> Result<f64, PoseError> {
    let v: f64 = field.trim().parse().map_err(|_| {
        error_at(
            line_no,
            format!("{what} `{}` is not a number", truncate(field.trim())),
        )
    })?;
    if !v.is_finite() {
        return Err(error_at(
            line_no,
            format!("{what} is {v}, not a finite number"),
        ));
    }
    Ok(v)
}

impl Builder {
    fn push_tum(&mut self, line_no: usize, line: &str) -> Result<(), PoseError> {
        const NAMES: [&str; 8] = ["timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"];
        let mut v = [0.0; 8];
        let mut fields = line.split_ascii_whitespace();
        for (i, slot) in v.iter_mut().enumerate() {
            let field = fields.next().ok_or_else(|| {
                error_at(
                    line_no,
                    format!("{i} columns, a TUM line has 8: timestamp tx ty tz qx qy qz qw"),
                )
            })?;
            *slot = number(line_no, field, NAMES[i])?;
        }
        let extra = fields.count();
        if extra > 0 {
            return Err(error_at(
                line_no,
                format!(
                    "{} columns, a TUM line has 8: timestamp tx ty tz qx qy qz qw",
                    8 + extra
                ),
            ));
        }
        self.push(line_no, v[0], [v[1], v[2], v[3]], [v[4], v[5], v[6], v[7]])
    }

    fn push_kitti(&mut self, line_no: usize, line: &str, t: f64) -> Result<(), PoseError> {
        let fields: Vec<&str> = line.split_ascii_whitespace().collect();
        if fields.len() != 12 {
            return Err(error_at(
                line_no,
                format!(
                    "{} numbers, a KITTI line has 12 (a 3×4 matrix, row by row)",
                    fields.len()
                ),
            ));
        }
        let mut m = [0.0; 12];
        for (k, (v, field)) in m.iter_mut().zip(&fields).enumerate() {
            *v = number(line_no, field, &format!("entry ({}, {})", k / 4, k % 4))?;
        }
        let r = [[m[0], m[1], m[2]], [m[4], m[5], m[6]], [m[8], m[9], m[10]]];
        let q = quaternion_of(r).map_err(|e| error_at(line_no, e))?;
        self.push(line_no, t, [m[3], m[7], m[11]], q)
    }

    fn push_csv(&mut self, line_no: usize, line: &str, c: &CsvColumns) -> Result<(), PoseError> {
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != c.count {
            return Err(error_at(
                line_no,
                format!("{} columns, the header has {}", fields.len(), c.count),
            ));
        }
        let get = |i: usize, what: &str| number(line_no, fields[i], what);
        let t = get(c.time, "time")? * c.time_scale;
        let mut position = [0.0; 3];
        for (k, (col, name)) in c.position.iter().zip(["x", "y", "z"]).enumerate() {
            if let Some(col) = col {
                position[k] = get(*col, name)?;
            }
        }
        let orientation = match c.orientation {
            Orientation::Quaternion(cols) => {
                let mut q = [0.0; 4];
                for (k, name) in ["qx", "qy", "qz", "qw"].iter().enumerate() {
                    q[k] = get(cols[k], name)?;
                }
                q
            }
            // A ground robot turning about the vertical (z) axis.
            Orientation::Yaw(col) => {
                let yaw = get(col, "yaw")?;
                [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()]
            }
        };
        self.push(line_no, t, position, orientation)
    }

    fn push(
        &mut self,
        line_no: usize,
        t: f64,
        position: [f64; 3],
        q: [f64; 4],
    ) -> Result<(), PoseError> {
        if let Some(&prev) = self.track.times.last()
            && t < prev
        {
            return Err(error_at(
                line_no,
                format!(
                    "timestamp {t} goes backwards (line {} has {prev})",
                    self.last_line
                ),
            ));
        }
        if t.abs() > MAX_TIME {
            return Err(error_at(
                line_no,
                format!("timestamp {t:e} s is beyond the ±{MAX_TIME:e} s GStreamer's clock holds"),
            ));
        }
        let norm = check_pose(position, q).map_err(|e| error_at(line_no, e))?;
        if (norm - 1.0).abs() > UNIT_TOLERANCE {
            self.warnings.push(PoseWarning {
                line: line_no,
                message: format!("quaternion of length {norm:.4} normalised to unit length"),
            });
        }
        self.track.times.push(t);
        self.track.positions.push(position);
        self.track.orientations.push(q.map(|v| (v / norm) as f32));
        self.last_line = line_no;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pose_is_checked_against_its_bounds() {
        let at = |x: f64, q: [f64; 4]| Pose {
            position: [x, 0.0, 0.0],
            orientation: q,
        };
        let unit = [0.0, 0.0, 0.0, 1.0];
        assert!(at(MAX_POSITION, unit).check().is_ok());
        assert!(
            at(-MAX_POSITION, [MAX_QUATERNION, 0.0, 0.0, 0.0])
                .check()
                .is_ok()
        );
        for (pose, needle) in [
            (at(1.000_001e6, unit), "position x is 1.000001e6"),
            (at(f64::NAN, unit), "position x is NaN"),
            (at(0.0, [1e200, 0.0, 0.0, 0.0]), "quaternion qx is 1e200"),
            (
                at(0.0, [0.0, f64::INFINITY, 0.0, 0.0]),
                "quaternion qy is inf",
            ),
            (at(0.0, [0.0; 4]), "quaternion is zero"),
        ] {
            let err = pose.check().unwrap_err();
            assert!(err.contains(needle), "“{err}” lacks “{needle}”");
        }
    }

    fn track(text: &str) -> PoseTrack {
        PoseTrack::parse(text, PoseFormat::Auto).unwrap().0
    }

    #[test]
    fn tum_lines_comments_and_blank_lines() {
        let t = track("# a comment\n\n1.0 1 2 3 0 0 0 1\n2.0 2 4 6 0 0 0 1\n");
        assert_eq!(t.len(), 2);
        assert_eq!(t.sample(1).position, [2.0, 4.0, 6.0]);
    }

    #[test]
    fn csv_by_column_name_with_extra_columns() {
        let t = track("frame,qw,time,x,y,z,qx,qy,qz,note\n7,1,0.5,1,2,3,0,0,0,a\n");
        assert_eq!(t.time(0), 0.5);
        assert_eq!(t.sample(0).position, [1.0, 2.0, 3.0]);
        assert_eq!(t.sample(0).orientation, [0.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn csv_yaw_is_a_rotation_about_z() {
        let t = track("time,x,y,yaw\n0,1,2,3.141592653589793\n");
        let q = t.sample(0).orientation;
        assert!(q[0].abs() < 1e-7 && q[1].abs() < 1e-7);
        assert!((q[2] - 1.0).abs() < 1e-6 && q[3].abs() < 1e-6, "{q:?}");
        assert_eq!(t.sample(0).position, [1.0, 2.0, 0.0]);
    }

    #[test]
    fn interpolation_is_linear_in_position_and_slerp_in_orientation() {
        // A quarter turn about z over one second.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let t = track(&format!("0 0 0 0 0 0 0 1\n1 2 4 0 0 0 {h} {h}\n"));
        let PoseAt::Pose { pose, interpolated } = t.at(0.5, 10.0) else {
            panic!("no pose")
        };
        assert!(interpolated);
        assert_eq!(pose.position, [1.0, 2.0, 0.0]);
        // Halfway: an eighth turn, (0, 0, sin(π/8), cos(π/8)).
        let e = std::f64::consts::FRAC_PI_8;
        assert!((pose.orientation[2] - e.sin()).abs() < 1e-6, "{pose:?}");
        assert!((pose.orientation[3] - e.cos()).abs() < 1e-6, "{pose:?}");
        assert_eq!(
            t.at(1.0, 10.0),
            PoseAt::Pose {
                pose: t.sample(1),
                interpolated: false
            }
        );
    }

    #[test]
    fn slerp_takes_the_short_way_round() {
        // q and -q are the same rotation: halfway between them is that rotation.
        let q = slerp([0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, -1.0], 0.5);
        assert!((q[3].abs() - 1.0).abs() < 1e-12, "{q:?}");
    }

    #[test]
    fn gaps_and_span() {
        let t = track("0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n5 0 0 0 0 0 0 1\n");
        assert!(matches!(t.at(0.5, 1.0), PoseAt::Pose { .. }));
        assert_eq!(t.at(3.0, 1.0), PoseAt::Gap { before: 1 });
        assert!(matches!(t.at(3.0, 4.0), PoseAt::Pose { .. }));
        assert_eq!(t.at(-0.1, 1.0), PoseAt::OutsideSpan);
        assert_eq!(t.at(5.1, 1.0), PoseAt::OutsideSpan);
    }

    #[test]
    fn errors_name_the_line_and_the_fault() {
        let cases = [
            ("", None, "no poses"),
            ("# only\n# comments\n", None, "no poses"),
            ("0 0 0 0 0 0 1\n", Some(1), "7 columns"),
            ("0 0 0 0 0 0 0 1 9\n", Some(1), "9 columns"),
            (
                "0 0 0 0 0 0 0 1\n1 0 zero 0 0 0 0 1\n",
                Some(2),
                "ty `zero` is not a number",
            ),
            ("0 0 0 NaN 0 0 0 1\n", Some(1), "tz is NaN"),
            ("0 0 0 inf 0 0 0 1\n", Some(1), "tz is inf"),
            (
                "2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n",
                Some(2),
                "goes backwards (line 1 has 2)",
            ),
            ("0 0 0 0 0 0 0 0\n", Some(1), "quaternion is zero"),
            ("time;x;y\n", Some(1), "unknown format"),
            (
                "time,x,y,z\n0,1,2,3\n",
                Some(1),
                "no `qx, qy, qz, qw (or yaw)` column",
            ),
            ("time,x,y\n", Some(1), "no `qx"),
            ("x,y,yaw\n", Some(1), "no `time` column"),
            (
                "time,x,y,yaw\n0,1,2\n",
                Some(2),
                "3 columns, the header has 4",
            ),
            ("time,x,y,yaw\n", None, "header but no poses"),
        ];
        for (text, line, needle) in cases {
            let err = PoseTrack::parse(text, PoseFormat::Auto).unwrap_err();
            assert_eq!(err.line, line, "{text:?}: {err}");
            assert!(
                err.to_string().contains(needle),
                "{text:?}: “{err}” lacks “{needle}”"
            );
        }
    }

    /// The header and first two lines of EuRoC MAV's `MH_01_easy` ground truth
    /// (`mav0/state_groundtruth_estimate0/data.csv`; ETH Zurich's Autonomous Systems Lab,
    /// Burri et al., IJRR 2016, under the terms of the dataset's page): times in ns, the
    /// quaternion w first, then velocities and biases.
    const EUROC_MH01: &str = "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], \
        q_RS_x [], q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], \
        b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], b_a_RS_S_x [m s^-2], \
        b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]\n\
        1403636580838555648,4.688319,-1.786938,0.783338,0.534108,-0.153029,-0.827383,-0.082152,\
        -0.027876,0.033207,0.800006,-0.003172,0.021267,0.078502,-0.025266,0.136696,0.075593\n\
        1403636580843555328,4.688177,-1.786770,0.787350,0.534640,-0.152990,-0.826976,-0.082863,\
        -0.029272,0.033992,0.804771,-0.003172,0.021267,0.078502,-0.025266,0.136696,0.075593\n";

    #[test]
    fn euroc_ground_truth_is_read_by_its_column_names() {
        for format in [PoseFormat::Auto, PoseFormat::Euroc] {
            let t = PoseTrack::parse(EUROC_MH01, format).unwrap().0;
            assert_eq!(t.len(), 2, "{format:?}");
            // Nanoseconds, read as seconds: 5 ms apart.
            assert!(
                (t.time(0) - 1_403_636_580.838_555_6).abs() < 1e-6,
                "{}",
                t.time(0)
            );
            assert!((t.time(1) - t.time(0) - 0.004_999_68).abs() < 1e-6);
            let p = t.sample(0);
            assert_eq!(p.position, [4.688319, -1.786938, 0.783338]);
            // w first in the file, last in a pose.
            let q = p.orientation;
            let want = [-0.153029, -0.827383, -0.082152, 0.534108];
            let norm = want.iter().map(|v: &f64| v * v).sum::<f64>().sqrt();
            for k in 0..4 {
                assert!((q[k] - want[k] / norm).abs() < 1e-6, "{q:?}");
            }
        }
    }

    #[test]
    fn a_euroc_file_is_refused_where_it_is_not_one() {
        // Forced on another layout, on a header without the orientation, on a short line.
        let err = PoseTrack::parse("0 0 0 0 0 0 0 1\n", PoseFormat::Euroc).unwrap_err();
        assert_eq!(err.line, Some(1));
        assert!(err.to_string().contains("not a EuRoC header"), "{err}");
        let header = "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m]\n1,0,0,0\n";
        let err = PoseTrack::parse(header, PoseFormat::Euroc).unwrap_err();
        assert_eq!(err.line, Some(1));
        assert!(err.to_string().contains("not a EuRoC header"), "{err}");
        let short = EUROC_MH01.replace(
            ",0.136696,0.075593\n1403636580843555328",
            "\n1403636580843555328",
        );
        let err = PoseTrack::parse(&short, PoseFormat::Auto).unwrap_err();
        assert_eq!(err.line, Some(2));
        assert!(
            err.to_string().contains("15 columns, the header has 17"),
            "{err}"
        );
        // A time column in nanoseconds by its unit, in a plain CSV.
        let t = track("time [ns],x,y,yaw\n2000000000,1,2,0\n");
        assert_eq!(t.time(0), 2.0);
    }

    /// The first two poses of KITTI odometry's sequence 00 (`poses/00.txt`; Geiger et al.,
    /// CVPR 2012; CC BY-NC-SA 3.0): the left camera's `[R | t]`, row by row.
    const KITTI_00: &str = "1.000000e+00 9.043680e-12 2.326809e-11 5.551115e-17 9.043683e-12 \
        1.000000e+00 2.392370e-10 3.330669e-16 2.326810e-11 2.392370e-10 9.999999e-01 \
        -4.440892e-16\n\
        9.999978e-01 5.272628e-04 -2.066935e-03 -4.690294e-02 -5.296506e-04 9.999992e-01 \
        -1.154865e-03 -2.839928e-02 2.066324e-03 1.155958e-03 9.999971e-01 8.586941e-01\n";

    #[test]
    fn kitti_poses_are_read_with_their_times() {
        let times = parse_times("0.000000e+00\n1.000000e-01\n").unwrap();
        let t = PoseTrack::parse_kitti(KITTI_00, &times).unwrap().0;
        assert_eq!(t.len(), 2);
        assert_eq!((t.time(0), t.time(1)), (0.0, 0.1));
        let q0 = t.sample(0).orientation;
        assert!(
            q0[..3].iter().all(|v| v.abs() < 1e-9) && (q0[3] - 1.0).abs() < 1e-9,
            "{q0:?}"
        );
        let p = t.sample(1);
        assert_eq!(p.position, [-4.690294e-02, -2.839928e-02, 8.586941e-01]);
        // The quaternion gives back the file's matrix.
        let r = rotation_matrix(p.orientation);
        let file = [
            [9.999978e-01, 5.272628e-04, -2.066935e-03],
            [-5.296506e-04, 9.999992e-01, -1.154865e-03],
            [2.066324e-03, 1.155958e-03, 9.999971e-01],
        ];
        for i in 0..3 {
            for j in 0..3 {
                assert!((r[i][j] - file[i][j]).abs() < 1e-6, "{r:?}");
            }
        }
        // Each of Shepperd's four branches: half turns about x, y and z, and a quarter turn.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        for (m, q) in [
            ("1 0 0 0 0 -1 0 0 0 0 -1 0", [1.0, 0.0, 0.0, 0.0]),
            ("-1 0 0 0 0 1 0 0 0 0 -1 0", [0.0, 1.0, 0.0, 0.0]),
            ("-1 0 0 0 0 -1 0 0 0 0 1 0", [0.0, 0.0, 1.0, 0.0]),
            ("0 -1 0 0 1 0 0 0 0 0 1 0", [0.0, 0.0, h, h]),
        ] {
            let t = PoseTrack::parse_kitti(m, &[0.0]).unwrap().0;
            let got = t.sample(0).orientation;
            for k in 0..4 {
                assert!((got[k] - q[k]).abs() < 1e-6, "{m}: {got:?}");
            }
        }
    }

    #[test]
    fn kitti_and_times_files_are_refused_with_their_line() {
        // Found by its twelve numbers, and refused without its times.
        let err = PoseTrack::parse(KITTI_00, PoseFormat::Auto).unwrap_err();
        assert_eq!(err.line, Some(1));
        assert!(err.to_string().contains("times-location"), "{err}");
        let cases: [(&str, &[f64], Option<usize>, &str); 5] = [
            (
                KITTI_00,
                &[0.0],
                Some(2),
                "pose 2 has no time: the times file holds 1",
            ),
            (KITTI_00, &[0.0, 0.1, 0.2], None, "2 poses for 3 times"),
            ("1 0 0 0 0 1 0 0 0 0 1\n", &[0.0], Some(1), "11 numbers"),
            (
                "1 0 0 0 0 1 0 0 0 1 1 0\n",
                &[0.0],
                Some(1),
                "not a rotation",
            ),
            ("1 0 0 0 0 1 0 0 0 0 -1 0\n", &[0.0], Some(1), "reflection"),
        ];
        for (text, times, line, needle) in cases {
            let err = PoseTrack::parse_kitti(text, times).unwrap_err();
            assert_eq!(err.line, line, "{text:?}: {err}");
            assert!(err.to_string().contains(needle), "“{err}” lacks “{needle}”");
        }
        for (text, line, needle) in [
            ("", None, "no times"),
            ("0\n0.1 0.2\n", Some(2), "one time a line"),
            ("0\nsoon\n", Some(2), "time `soon` is not a number"),
            ("1\n0.5\n", Some(2), "goes backwards"),
            ("1e11\n", Some(1), "beyond"),
        ] {
            let err = parse_times(text).unwrap_err();
            assert_eq!(err.line, line, "{text:?}: {err}");
            assert!(err.to_string().contains(needle), "“{err}” lacks “{needle}”");
        }
    }

    #[test]
    fn long_quaternions_are_normalised_with_a_warning() {
        let (t, warnings) =
            PoseTrack::parse("0 0 0 0 0 0 0 2\n1 0 0 0 0 0 0 1.00001\n", PoseFormat::Tum).unwrap();
        assert_eq!(t.sample(0).orientation, [0.0, 0.0, 0.0, 1.0]);
        assert_eq!(warnings.len(), 1);
        assert_eq!(warnings[0].line, 1);
        assert!(warnings[0].message.contains("length 2.0000"));
    }

    #[test]
    fn forced_format_is_honoured() {
        let err = PoseTrack::parse("time,x,y,yaw\n0,0,0,0\n", PoseFormat::Tum).unwrap_err();
        assert_eq!(err.line, Some(1));
        let t = PoseTrack::parse("t,x,y,yaw\n0,0,0,0\n", PoseFormat::Csv)
            .unwrap()
            .0;
        assert_eq!(t.len(), 1);
    }

    #[test]
    fn searching_from_any_hint_finds_the_same_sample() {
        let text: String = (0..1000)
            .map(|i| format!("{} {i} 0 0 0 0 0 1\n", (i * i) as f64 / 10.0))
            .collect();
        let t = track(&text);
        let span = t.time(t.len() - 1);
        for k in 0..=2000 {
            let time = span * k as f64 / 2000.0;
            let expected = t.at(time, 1e9);
            for hint in [0, 1, 7, 100, 198, 199, 640, 998, 999, 5000] {
                let mut h = hint;
                assert_eq!(
                    t.at_near(time, 1e9, &mut h),
                    expected,
                    "t {time} hint {hint}"
                );
                let exact = t.times.partition_point(|&s| s < time);
                assert_eq!(h, exact, "t {time} hint {hint}");
            }
        }
    }

    #[test]
    fn rebase_to_first_sample() {
        let mut t = track("1700000000.5 0 0 0 0 0 0 1\n1700000001.5 1 0 0 0 0 0 1\n");
        t.rebase_to_first_sample();
        assert_eq!(t.time(0), 0.0);
        assert_eq!(t.time(1), 1.0);
    }
}
