// SPDX-License-Identifier: MPL-2.0
// What part of a frame the memory has seen from near where the frame was taken. A memory that
// does not know where it has looked cannot tell a view it never saw from a change: both are
// colours it does not expect. With a pose, each cell of the frame is a bundle of directions
// (the camera's field of view cut as colorhist cuts the frame); a unit near the frame saw the
// cell when every one of the cell's sample directions falls in the unit's own view, within the
// cells the strip match compares it with (`shift` strips and `vertical_shift` rows either way).
// A cell no nearby unit saw so is unexplored: it is not scored as changed, and a frame with too
// few explored cells is not judged at all.
//
// Directions are compared as if the scene were far (no parallax): a unit counts only within
// `COVER_RADIUS` feature units of the frame's position (0.3 m at the default pose weight), so
// the scale of "near" follows `pose-weight`, as the choice of candidates does.

use super::features::{FeatureLayout, POSE_DIMS};

/// How a pose's orientation lies on the camera.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CameraAxes {
    /// z forward, x right, y down: the optical frame of TUM, OpenCV, ORB-SLAM and ROS's
    /// `*_optical_frame`s.
    #[default]
    Optical,
    /// x forward, y left, z up (ROS REP 103): a robot's or a drone's body, and posesidecar's
    /// `time,x,y,yaw` CSV.
    ForwardX,
}

impl CameraAxes {
    /// The code in a model file.
    pub fn code(self) -> u32 {
        match self {
            CameraAxes::Optical => 0,
            CameraAxes::ForwardX => 1,
        }
    }

    pub fn from_code(code: u32) -> Option<Self> {
        match code {
            0 => Some(CameraAxes::Optical),
            1 => Some(CameraAxes::ForwardX),
            _ => None,
        }
    }
}

/// The default field of view across the frame, in degrees: a common webcam's and about a
/// Kinect's (63°).
pub const DEFAULT_FIELD_OF_VIEW: f64 = 60.0;
/// The widest field of view a pinhole camera model takes, in degrees.
pub const MAX_FIELD_OF_VIEW: f64 = 170.0;
/// The smallest, in degrees.
pub const MIN_FIELD_OF_VIEW: f64 = 1.0;

/// How the frames of a memory were taken: the camera's axes and its field of view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewGeometry {
    pub axes: CameraAxes,
    /// Across the frame, in degrees.
    pub horizontal: f32,
    /// Down the frame, in degrees.
    pub vertical: f32,
}

impl Default for ViewGeometry {
    /// 60° across a 4:3 frame.
    fn default() -> Self {
        ViewGeometry::new(CameraAxes::Optical, DEFAULT_FIELD_OF_VIEW, 0.75)
    }
}

impl ViewGeometry {
    /// `horizontal` degrees across (clamped to the limits above) a frame `aspect` (height over
    /// width, its pixels square) high.
    pub fn new(axes: CameraAxes, horizontal: f64, aspect: f64) -> Self {
        let h = if horizontal.is_finite() {
            horizontal.clamp(MIN_FIELD_OF_VIEW, MAX_FIELD_OF_VIEW)
        } else {
            DEFAULT_FIELD_OF_VIEW
        };
        let aspect = if aspect.is_finite() && aspect > 0.0 {
            aspect.clamp(0.05, 20.0)
        } else {
            0.75
        };
        let v = 2.0 * ((h.to_radians() / 2.0).tan() * aspect).atan().to_degrees();
        ViewGeometry {
            axes,
            horizontal: h as f32,
            vertical: v as f32,
        }
    }

    /// Whether a model file's values make a geometry.
    pub fn is_valid(&self) -> bool {
        let ok = |d: f32| d.is_finite() && (MIN_FIELD_OF_VIEW as f32 * 0.5..=179.0).contains(&d);
        ok(self.horizontal) && ok(self.vertical)
    }

    fn half_tangents(&self) -> (f32, f32) {
        (
            (self.horizontal.to_radians() / 2.0).tan(),
            (self.vertical.to_radians() / 2.0).tan(),
        )
    }
}

/// A unit counts as near the frame within this distance of positions, in feature units (the
/// position × `pose-weight`): 0.6 m at the default 10 a metre. The room of photographs' test
/// walk, which no other walk walks, strays from the learning walk's path by more than 0.3 m
/// in places: at 3.0, 45 of its 900 frames were unexplored; at 6.0, none.
pub const COVER_RADIUS: f32 = 6.0;
/// A cell is explored when one unit saw this share of its sample directions: all of them.
pub const EXPLORED_COVERAGE: f32 = 1.0;
/// How much of the strips' reach counts: a sample seen by a unit within `shift` strips of
/// its cell but in the last half strip, or in another row, is matched by a strip that holds
/// only part of what the cell holds, and on real footage such matches score as a change.
/// On `tum-fr1-rpy` (the last third against the first two), with the whole reach 5–10 % of
/// the views past the learnt ones were judged changed; without the half strip and the row,
/// 0–2 %.
const UNMATCHED_STRIPS: f32 = 0.5;
const UNMATCHED_ROWS: f32 = 1.0;
/// Sample directions across and down a cell.
const SAMPLES: usize = 3;

/// A camera's place and axes in the world, from pose features.
#[derive(Clone, Copy, Debug, PartialEq)]
struct View {
    /// In feature units; `None` when the layout weighs positions by 0.
    position: Option<[f32; 3]>,
    right: [f32; 3],
    down: [f32; 3],
    forward: [f32; 3],
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn normalised(a: [f32; 3]) -> Option<[f32; 3]> {
    let n = dot(a, a).sqrt();
    (n.is_finite() && n > 1e-6).then(|| a.map(|v| v / n))
}

impl View {
    /// The view of pose features (position × pose weight, the forward and up directions ×
    /// orientation weight): `None` where they hold no orientation (a unit learnt without a
    /// pose, or an orientation weight of 0). A unit's directions, averaged by learning, are
    /// made orthonormal again.
    fn of(features: &[f32; POSE_DIMS], layout: &FeatureLayout) -> Option<View> {
        let forward = normalised([features[3], features[4], features[5]])?;
        let up = [features[6], features[7], features[8]];
        let along = dot(up, forward);
        let up = normalised([
            up[0] - along * forward[0],
            up[1] - along * forward[1],
            up[2] - along * forward[2],
        ])?;
        let right = cross(forward, up);
        let down = up.map(|v| -v);
        let position = (layout.pose_weight > 0.0).then(|| [features[0], features[1], features[2]]);
        Some(View {
            position,
            right,
            down,
            forward,
        })
    }

    fn near(&self, other: &View) -> bool {
        match (self.position, other.position) {
            (Some(a), Some(b)) => {
                let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
                dot(d, d) <= COVER_RADIUS * COVER_RADIUS
            }
            _ => true,
        }
    }
}

/// Whether two pose features (a frame's, a unit's) are views within `metres` and `degrees` of
/// each other (positions not compared where the layout weighs them by 0; `false` where either
/// holds no orientation).
pub fn views_within(
    a: &[f32; POSE_DIMS],
    b: &[f32; POSE_DIMS],
    layout: &FeatureLayout,
    metres: f32,
    degrees: f32,
) -> bool {
    let (Some(va), Some(vb)) = (View::of(a, layout), View::of(b, layout)) else {
        return false;
    };
    let close = match (va.position, vb.position) {
        (Some(pa), Some(pb)) => {
            let d = [pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]];
            dot(d, d).sqrt() <= metres * layout.pose_weight
        }
        _ => true,
    };
    // The rotation between the two: its angle from the trace of R_a^T R_b.
    let trace = dot(va.right, vb.right) + dot(va.down, vb.down) + dot(va.forward, vb.forward);
    let angle = ((trace - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees();
    close && angle <= degrees
}

/// The cells of a frame and how far a cell's match may lie, as the strip match has them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CoverGrid {
    pub columns: usize,
    pub rows: usize,
    pub shift: usize,
    pub vertical_shift: usize,
}

/// Works out coverage; keeps the frame's sample directions between frames.
#[derive(Clone, Debug, Default)]
pub struct Coverage {
    key: Option<(CoverGrid, [u32; 2])>,
    // Each cell's sample directions in the camera's axes (x right, y down, z = 1), cell after
    // cell, `SAMPLES`² a cell.
    tx: Vec<f32>,
    ty: Vec<f32>,
    // Per sample, the columns and rows of a unit's grid where it counts as seen: those of its
    // cell and the match's reach around it, [left, right) and [top, bottom), in the grid.
    reach: Vec<[f32; 4]>,
    // The samples' columns and rows in the cell grid (continuous), per unit compared.
    seen: Vec<u8>,
}

impl Coverage {
    fn prepare(&mut self, grid: CoverGrid, geometry: &ViewGeometry) {
        let key = (
            grid,
            [geometry.horizontal.to_bits(), geometry.vertical.to_bits()],
        );
        if self.key == Some(key) {
            return;
        }
        self.key = Some(key);
        let (th, tv) = geometry.half_tangents();
        self.tx.clear();
        self.ty.clear();
        self.reach.clear();
        let across = (grid.shift as f32 - UNMATCHED_STRIPS).max(0.0);
        let down = (grid.vertical_shift as f32 - UNMATCHED_ROWS).max(0.0);
        let (columns, rows) = (grid.columns as f32, grid.rows as f32);
        for r in 0..grid.rows {
            for c in 0..grid.columns {
                let (cf, rf) = (c as f32, r as f32);
                let reach = [
                    (cf - across).max(0.0),
                    (cf + 1.0 + across).min(columns),
                    (rf - down).max(0.0),
                    (rf + 1.0 + down).min(rows),
                ];
                self.reach
                    .extend(std::iter::repeat_n(reach, SAMPLES * SAMPLES));
                for j in 0..SAMPLES {
                    for i in 0..SAMPLES {
                        let x =
                            (c as f32 + (i as f32 + 0.5) / SAMPLES as f32) / grid.columns as f32;
                        let y = (r as f32 + (j as f32 + 0.5) / SAMPLES as f32) / grid.rows as f32;
                        self.tx.push((2.0 * x - 1.0) * th);
                        self.ty.push((2.0 * y - 1.0) * tv);
                    }
                }
            }
        }
    }

    /// Each cell's coverage (the largest share of its sample directions one of `units` saw
    /// within the match's reach) into `out`, for a frame at pose features `frame` among units
    /// at pose features `units`. Every cell is covered (1) when the frame's features hold no
    /// orientation: there is then nothing to decide from.
    pub fn cells<'a>(
        &mut self,
        frame: &[f32; POSE_DIMS],
        units: impl IntoIterator<Item = &'a [f32; POSE_DIMS]>,
        layout: &FeatureLayout,
        geometry: &ViewGeometry,
        grid: CoverGrid,
        out: &mut Vec<f32>,
    ) {
        let cells = grid.columns * grid.rows;
        out.clear();
        let Some(view) = View::of(frame, layout) else {
            out.resize(cells, 1.0);
            return;
        };
        out.resize(cells, 0.0);
        if cells == 0 {
            return;
        }
        self.prepare(grid, geometry);
        let (th, tv) = geometry.half_tangents();
        let per_cell = SAMPLES * SAMPLES;
        // A direction's place in a unit's grid: column (tx'/th + 1)·columns/2.
        let (sx, sy) = (
            grid.columns as f32 / (2.0 * th),
            grid.rows as f32 / (2.0 * tv),
        );
        let (cx, cy) = (grid.columns as f32 / 2.0, grid.rows as f32 / 2.0);
        let mut open = cells;
        self.seen.resize(per_cell * cells, 0);
        for features in units {
            let Some(unit) = View::of(features, layout) else {
                continue;
            };
            if !unit.near(&view) {
                continue;
            }
            // The frame's camera axes in the unit's: a sample (tx, ty, 1) of the frame looks
            // along m · (tx, ty, 1) in the unit's camera.
            let axes = [view.right, view.down, view.forward];
            let m: [[f32; 3]; 3] =
                [unit.right, unit.down, unit.forward].map(|row| axes.map(|a| dot(row, a)));
            // The unit sees nothing of a frame turned away from it by more than both views'
            // half diagonals.
            let reach = (1.0 + th * th + tv * tv).sqrt().recip();
            if m[2][2] < 2.0 * reach * reach - 1.0 {
                continue;
            }
            for (((tx, ty), reach), seen) in self
                .tx
                .iter()
                .zip(&self.ty)
                .zip(&self.reach)
                .zip(self.seen.iter_mut())
            {
                let z = m[2][0] * tx + m[2][1] * ty + m[2][2];
                let x = m[0][0] * tx + m[0][1] * ty + m[0][2];
                let y = m[1][0] * tx + m[1][1] * ty + m[1][2];
                let (col, row) = (x / z * sx + cx, y / z * sy + cy);
                let [left, right, top, bottom] = *reach;
                // Without a branch, so that the samples go through in vectors.
                let within =
                    (z > 1e-6) & (col >= left) & (col < right) & (row >= top) & (row < bottom);
                *seen = u8::from(within);
            }
            for (cell, share) in out.iter_mut().enumerate() {
                if *share >= EXPLORED_COVERAGE {
                    continue;
                }
                let sl = &self.seen[cell * per_cell..(cell + 1) * per_cell];
                let hits: u32 = sl.iter().map(|&s| u32::from(s)).sum();
                let s = hits as f32 / per_cell as f32;
                if s > *share {
                    *share = s;
                    if s >= EXPLORED_COVERAGE {
                        open -= 1;
                    }
                }
            }
            if open == 0 {
                break;
            }
        }
    }
}

/// Whether a cell of coverage `share` is explored.
pub fn explored(share: f32) -> bool {
    share >= EXPLORED_COVERAGE
}

/// The share of the cells in view (`in_view`, laid out as `coverage`) explored; 0 when none is
/// in view.
pub fn explored_share_in(coverage: &[f32], in_view: &[bool]) -> f64 {
    let shown = in_view.iter().filter(|&&v| v).count();
    if shown == 0 {
        return 0.0;
    }
    let explored = coverage
        .iter()
        .zip(in_view)
        .filter(|&(&s, &v)| v && explored(s))
        .count();
    explored as f64 / shown as f64
}

/// The share of the cells explored.
pub fn explored_share(coverage: &[f32]) -> f64 {
    if coverage.is_empty() {
        return 1.0;
    }
    coverage.iter().filter(|&&s| explored(s)).count() as f64 / coverage.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    const LAYOUT: FeatureLayout = FeatureLayout {
        hist_dims: 0,
        pose_weight: 10.0,
        orientation_weight: 10.0,
    };
    const GRID: CoverGrid = CoverGrid {
        columns: 12,
        rows: 5,
        shift: 2,
        vertical_shift: 1,
    };

    /// Pose features of an optical camera at `x` metres along the world's x, looking level
    /// along the world's y turned `yaw` degrees left (about z, up) and rolled `roll` degrees.
    fn features(x: f32, yaw: f32, roll: f32) -> [f32; POSE_DIMS] {
        let (y, r) = (yaw.to_radians(), roll.to_radians());
        // Level: forward (cos y·ŷ − sin y·x̂), right (cos y·x̂ + sin y·ŷ), down −ẑ; then rolled
        // about forward.
        let forward = [-y.sin(), y.cos(), 0.0];
        let right0 = [y.cos(), y.sin(), 0.0];
        let down0 = [0.0, 0.0, -1.0];
        let right: [f32; 3] = std::array::from_fn(|k| r.cos() * right0[k] + r.sin() * down0[k]);
        // Up, −down: right × forward (optical axes are right-handed: right × down = forward).
        let up = cross(right, forward);
        let mut f = [0.0; POSE_DIMS];
        f[0] = x * 10.0;
        for k in 0..3 {
            f[3 + k] = forward[k] * 10.0;
            f[6 + k] = up[k] * 10.0;
        }
        f
    }

    fn cover(frame: [f32; POSE_DIMS], units: &[[f32; POSE_DIMS]]) -> Vec<f32> {
        let mut c = Coverage::default();
        let mut out = Vec::new();
        let geometry = ViewGeometry::default();
        c.cells(&frame, units, &LAYOUT, &geometry, GRID, &mut out);
        out
    }

    fn explored_columns(cov: &[f32]) -> Vec<usize> {
        (0..GRID.columns)
            .filter(|&c| (0..GRID.rows).all(|r| explored(cov[r * GRID.columns + c])))
            .collect()
    }

    #[test]
    fn the_same_view_is_explored_everywhere() {
        let f = features(0.0, 0.0, 0.0);
        let cov = cover(f, &[f]);
        assert!(cov.iter().all(|&s| explored(s)), "{cov:?}");
        assert_eq!(explored_share(&cov), 1.0);
    }

    #[test]
    fn a_turn_past_the_view_leaves_the_new_side_unexplored() {
        // 60° across 12 strips: 5° a strip. Turned 20° right (4 strips), the strips on the
        // right look where the unit never looked, and what the others show the unit saw 4
        // strips away, beyond the match's reach of 2: nothing is explored.
        let unit = features(0.0, 0.0, 0.0);
        assert!(explored_columns(&cover(features(0.0, -20.0, 0.0), &[unit])).is_empty());
        // Turned 4° right: the right-most strip's outer samples (29° out) are beyond the unit's
        // 30°, the others are in its view and within reach.
        let cols = explored_columns(&cover(features(0.0, -4.0, 0.0), &[unit]));
        assert_eq!(cols, (0..11).collect::<Vec<_>>());
        // Turned 7°: the two right-most strips are new.
        let cols = explored_columns(&cover(features(0.0, -7.0, 0.0), &[unit]));
        assert_eq!(cols, (0..10).collect::<Vec<_>>());
        // Turned 4° left: the left-most strip is new.
        let cols = explored_columns(&cover(features(0.0, 4.0, 0.0), &[unit]));
        assert_eq!(cols, (1..12).collect::<Vec<_>>());
    }

    #[test]
    fn units_turned_either_way_explore_a_view_between_them() {
        // A frame between two units 14° apart: neither unit saw all of it, the one turned
        // right its right side, the other its left, each within the match's reach.
        let units = [features(0.0, 7.0, 0.0), features(0.0, -7.0, 0.0)];
        let cov = cover(features(0.0, 0.0, 0.0), &units);
        assert!(cov.iter().all(|&s| explored(s)), "{cov:?}");
    }

    #[test]
    fn a_unit_too_far_away_explores_nothing() {
        let unit = features(0.7, 0.0, 0.0);
        let cov = cover(features(0.0, 0.0, 0.0), &[unit]);
        assert!(cov.iter().all(|&s| s == 0.0), "{cov:?}");
        // 0.5 m away (5 feature units): near enough.
        let cov = cover(features(0.0, 0.0, 0.0), &[features(0.5, 0.0, 0.0)]);
        assert!(cov.iter().all(|&s| explored(s)));
    }

    #[test]
    fn a_rolled_view_is_explored_at_its_centre_only() {
        // Rolled 20°: near the centre a cell's samples stay within its own row (the reach
        // down, `vertical-shift` less the row left out), further out they leave it.
        let unit = features(0.0, 0.0, 0.0);
        let cov = cover(features(0.0, 0.0, 20.0), &[unit]);
        let share = explored_share(&cov);
        assert!(share > 0.0 && share < 0.8, "{share}");
        // The centre cells (row 2, strips 5 and 6) are explored, the corners are not.
        assert!(explored(cov[2 * 12 + 5]) && explored(cov[2 * 12 + 6]));
        assert!(!explored(cov[0]) && !explored(cov[4 * 12 + 11]));
    }

    #[test]
    fn a_unit_looking_behind_sees_nothing_of_the_frame() {
        let cov = cover(features(0.0, 0.0, 0.0), &[features(0.0, 180.0, 0.0)]);
        assert!(cov.iter().all(|&s| s == 0.0));
    }

    #[test]
    fn without_an_orientation_everything_is_covered() {
        let cov = cover([0.0; POSE_DIMS], &[features(0.0, 0.0, 0.0)]);
        assert!(cov.iter().all(|&s| s == 1.0));
        // A unit without one covers nothing.
        let cov = cover(features(0.0, 0.0, 0.0), &[[0.0; POSE_DIMS]]);
        assert!(cov.iter().all(|&s| s == 0.0));
    }

    #[test]
    fn a_camera_is_the_same_view_in_either_axes() {
        // A camera turned, tilted and rolled, given as a body whose x looks forward and as the
        // optical frame on that body (optical z → body x, x → −y, y → −z): the same features,
        // and the view of them looks where the camera does.
        use super::super::features::pose_features;
        use crate::pose::Pose;
        let mul = |a: [f64; 4], b: [f64; 4]| {
            let ([ax, ay, az, aw], [bx, by, bz, bw]) = (a, b);
            [
                aw * bx + ax * bw + ay * bz - az * by,
                aw * by - ax * bz + ay * bw + az * bx,
                aw * bz + ax * by - ay * bx + az * bw,
                aw * bw - ax * bx - ay * by - az * bz,
            ]
        };
        let about = |axis: [f64; 3], deg: f64| {
            let (s, c) = (
                (deg.to_radians() / 2.0).sin(),
                (deg.to_radians() / 2.0).cos(),
            );
            [axis[0] * s, axis[1] * s, axis[2] * s, c]
        };
        let body = mul(
            mul(about([0.0, 0.0, 1.0], 30.0), about([0.0, 1.0, 0.0], -10.0)),
            about([1.0, 0.0, 0.0], 5.0),
        );
        let optical = mul(body, [-0.5, 0.5, -0.5, 0.5]);
        let features_of = |orientation: [f64; 4], axes| {
            let mut f = [0.0f32; POSE_DIMS];
            let pose = Pose {
                position: [1.0, 2.0, 0.5],
                orientation,
            };
            pose_features(&pose, &LAYOUT, axes, &mut f);
            f
        };
        let (a, b) = (
            features_of(body, CameraAxes::ForwardX),
            features_of(optical, CameraAxes::Optical),
        );
        for k in 0..POSE_DIMS {
            assert!((a[k] - b[k]).abs() < 1e-4, "{a:?} {b:?}");
        }
        // Forward: the body's x turned 30° left and pitched up 10°.
        let view = View::of(&a, &LAYOUT).unwrap();
        let (y, p) = (30f32.to_radians(), 10f32.to_radians());
        let forward = [p.cos() * y.cos(), p.cos() * y.sin(), p.sin()];
        for (got, want) in view.forward.iter().zip(forward) {
            assert!((got - want).abs() < 1e-4, "{:?}", view.forward);
        }
        // Right is forward × up, and down is −up.
        assert!(dot(view.right, view.forward).abs() < 1e-5);
        assert!(dot(view.right, view.down).abs() < 1e-5);
        assert!((dot(cross(view.right, view.down), view.forward) - 1.0).abs() < 1e-5);
    }

    #[test]
    fn the_vertical_field_follows_the_aspect() {
        let g = ViewGeometry::new(CameraAxes::Optical, 90.0, 1.0);
        assert!((g.vertical - 90.0).abs() < 1e-3);
        let g = ViewGeometry::new(CameraAxes::Optical, 60.0, 0.75);
        assert!((g.vertical - 46.83).abs() < 0.01, "{}", g.vertical);
        assert!(g.is_valid());
        let g = ViewGeometry::new(CameraAxes::Optical, f64::NAN, f64::INFINITY);
        assert_eq!(
            g,
            ViewGeometry::default(),
            "what is not a number takes the default"
        );
    }
}
