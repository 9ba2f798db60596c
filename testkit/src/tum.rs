// SPDX-License-Identifier: MPL-2.0
// Real footage with real poses: a sequence of the TUM RGB-D benchmark (`rgb.txt`,
// `groundtruth.txt`, the colour frames as files), replayed as a user would replay it
// (`multifilesrc` of the frames at the camera's rate, with a TUM sidecar of each frame's pose),
// split into passes, its frames sorted by whether they revisit a view of another pass, and an
// object projected into its frames at a fixed place in the world, with its true mask.

use std::fmt;
use std::path::{Path, PathBuf};

use crate::photos::Picture;

/// Where the shared data keeps `freiburg1_rpy`, from the repository's root.
pub const FR1_RPY: &str = "../shared/data/tum-fr1-rpy";
/// Set to another folder holding a TUM sequence to use it instead.
pub const DIR_VARIABLE: &str = "NOVELTY_TUM";

/// The Kinect's colour camera of the `freiburg1` sequences (the benchmark's published
/// calibration): focal lengths and principal point, in pixels of its 640×480 frames.
pub const FR1_INTRINSICS: Intrinsics = Intrinsics {
    fx: 517.3,
    fy: 516.5,
    cx: 318.6,
    cy: 255.3,
};

/// A pinhole camera's intrinsics, in pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// The field of view across a frame `width` pixels wide, in degrees.
    pub fn horizontal_fov_degrees(&self, width: usize) -> f64 {
        let half = (self.cx.atan2(self.fx)) + ((width as f64 - self.cx).atan2(self.fx));
        half.to_degrees()
    }
}

/// A camera pose: the optical centre in metres and the rotation from the camera's optical axes
/// (x right, y down, z forward) to the world's, as TUM's ground truth gives it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraPose {
    pub position: [f64; 3],
    /// Unit quaternion (x, y, z, w).
    pub orientation: [f64; 4],
}

impl CameraPose {
    /// The rotation matrix, rows of the world's axes in the camera's.
    pub fn rotation(&self) -> [[f64; 3]; 3] {
        novelty_core::pose::rotation_matrix(self.orientation)
    }

    /// The angle between two orientations, in degrees.
    pub fn angle_to(&self, other: &CameraPose) -> f64 {
        let d: f64 = self
            .orientation
            .iter()
            .zip(&other.orientation)
            .map(|(a, b)| a * b)
            .sum();
        (2.0 * d.abs().clamp(0.0, 1.0).acos()).to_degrees()
    }

    pub fn distance_to(&self, other: &CameraPose) -> f64 {
        self.position
            .iter()
            .zip(&other.position)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt()
    }
}

/// Why a sequence could not be read.
#[derive(Debug)]
pub struct SequenceError {
    pub path: PathBuf,
    pub line: usize,
    pub reason: String,
}

impl fmt::Display for SequenceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line > 0 {
            write!(f, "{}:{}: {}", self.path.display(), self.line, self.reason)
        } else {
            write!(f, "{}: {}", self.path.display(), self.reason)
        }
    }
}

impl std::error::Error for SequenceError {}

/// One frame of a sequence: its time (the benchmark's, in seconds), its file and its pose
/// interpolated from the ground truth at that time.
#[derive(Clone, Debug)]
pub struct SequenceFrame {
    pub time: f64,
    pub path: PathBuf,
    pub pose: CameraPose,
}

/// A TUM RGB-D sequence: its colour frames with their poses.
#[derive(Clone, Debug)]
pub struct Sequence {
    pub dir: PathBuf,
    pub frames: Vec<SequenceFrame>,
}

/// The folder of `freiburg1_rpy`: `NOVELTY_TUM` when set, else `../shared/data/tum-fr1-rpy`
/// beside the repository.
pub fn fr1_rpy_dir() -> PathBuf {
    std::env::var_os(DIR_VARIABLE)
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("..")
                .join(FR1_RPY)
        })
}

fn numbers(
    path: &Path,
    text: &str,
    columns: usize,
) -> Result<Vec<(usize, Vec<String>)>, SequenceError> {
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<String> = line.split_whitespace().map(str::to_owned).collect();
        if fields.len() != columns {
            return Err(SequenceError {
                path: path.to_path_buf(),
                line: i + 1,
                reason: format!("{} fields where {columns} were expected", fields.len()),
            });
        }
        rows.push((i + 1, fields));
    }
    Ok(rows)
}

fn read(path: &Path) -> Result<String, SequenceError> {
    std::fs::read_to_string(path).map_err(|e| SequenceError {
        path: path.to_path_buf(),
        line: 0,
        reason: e.to_string(),
    })
}

fn slerp(a: [f64; 4], mut b: [f64; 4], f: f64) -> [f64; 4] {
    let mut d: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
    if d < 0.0 {
        b.iter_mut().for_each(|v| *v = -*v);
        d = -d;
    }
    let (wa, wb) = if d > 0.9995 {
        (1.0 - f, f)
    } else {
        let th = d.acos();
        (((1.0 - f) * th).sin() / th.sin(), (f * th).sin() / th.sin())
    };
    let q: [f64; 4] = std::array::from_fn(|k| wa * a[k] + wb * b[k]);
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    q.map(|v| v / n)
}

impl Sequence {
    /// The sequence in `dir`, or `None` when the folder is absent (a machine without the
    /// shared data); a folder that is there but unreadable or malformed is an error.
    pub fn open(dir: &Path) -> Result<Option<Sequence>, SequenceError> {
        if !dir.join("rgb.txt").exists() {
            return Ok(None);
        }
        let rgb_path = dir.join("rgb.txt");
        let gt_path = dir.join("groundtruth.txt");
        let rgb = numbers(&rgb_path, &read(&rgb_path)?, 2)?;
        let gt = numbers(&gt_path, &read(&gt_path)?, 8)?;
        let number = |path: &Path, line: usize, s: &str| {
            s.parse::<f64>().map_err(|e| SequenceError {
                path: path.to_path_buf(),
                line,
                reason: format!("{s:?} is not a number: {e}"),
            })
        };
        let mut truth = Vec::with_capacity(gt.len());
        for (line, f) in &gt {
            let v: Vec<f64> = f
                .iter()
                .map(|s| number(&gt_path, *line, s))
                .collect::<Result<_, _>>()?;
            truth.push((
                v[0],
                CameraPose {
                    position: [v[1], v[2], v[3]],
                    orientation: [v[4], v[5], v[6], v[7]],
                },
            ));
        }
        let mut frames = Vec::with_capacity(rgb.len());
        for (line, f) in &rgb {
            let time = number(&rgb_path, *line, &f[0])?;
            let i = truth.partition_point(|(t, _)| *t <= time);
            if i == 0 || i == truth.len() {
                // A frame outside the ground truth has no pose: left out, as a sidecar would.
                continue;
            }
            let ((ta, a), (tb, b)) = (truth[i - 1], truth[i]);
            let w = (time - ta) / (tb - ta);
            let pose = CameraPose {
                position: std::array::from_fn(|k| {
                    a.position[k] + w * (b.position[k] - a.position[k])
                }),
                orientation: slerp(a.orientation, b.orientation, w),
            };
            frames.push(SequenceFrame {
                time,
                path: dir.join(&f[1]),
                pose,
            });
        }
        if frames.is_empty() {
            return Err(SequenceError {
                path: rgb_path,
                line: 0,
                reason: "no frame falls within the ground truth".into(),
            });
        }
        Ok(Some(Sequence {
            dir: dir.to_path_buf(),
            frames,
        }))
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// A TUM sidecar of the poses of `frames` (indices into the sequence), the j-th at j / `fps`
    /// seconds: the times a `multifilesrc` at `fps` gives them.
    pub fn sidecar(&self, frames: &[usize], fps: f64) -> String {
        let mut out = String::from("# timestamp tx ty tz qx qy qz qw\n");
        for (j, &i) in frames.iter().enumerate() {
            let p = &self.frames[i].pose;
            out.push_str(&format!(
                "{:.6} {:.6} {:.6} {:.6} {:.8} {:.8} {:.8} {:.8}\n",
                j as f64 / fps,
                p.position[0],
                p.position[1],
                p.position[2],
                p.orientation[0],
                p.orientation[1],
                p.orientation[2],
                p.orientation[3]
            ));
        }
        out
    }

    /// Links `dir/00000.jpg`, `00001.jpg` … to the files of `frames`, for a `multifilesrc
    /// location=dir/%05d.jpg`.
    pub fn link(&self, frames: &[usize], dir: &Path) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        for (j, &i) in frames.iter().enumerate() {
            let link = dir.join(format!("{j:05}.jpg"));
            let _ = std::fs::remove_file(&link);
            let target = std::fs::canonicalize(&self.frames[i].path)?;
            std::os::unix::fs::symlink(target, link)?;
        }
        Ok(())
    }

    /// Per frame of `frames`, whether it comes back within `metres` and `degrees` of one of
    /// `learnt`'s views.
    pub fn revisits(
        &self,
        learnt: &[usize],
        frames: &[usize],
        metres: f64,
        degrees: f64,
    ) -> Vec<bool> {
        frames
            .iter()
            .map(|&i| {
                let p = &self.frames[i].pose;
                learnt.iter().any(|&j| {
                    let q = &self.frames[j].pose;
                    p.distance_to(q) <= metres && p.angle_to(q) <= degrees
                })
            })
            .collect()
    }
}

/// A flat picture at a fixed place in the world: its centre, its two axes (unit vectors along
/// its width and down its height) and its size in metres.
#[derive(Clone, Debug)]
pub struct Placard {
    pub centre: [f64; 3],
    pub across: [f64; 3],
    pub down: [f64; 3],
    pub width: f64,
    pub height: f64,
    pub picture: Picture,
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let n = dot(a, a).sqrt();
    a.map(|v| v / n)
}

impl Placard {
    /// A placard `width` × `height` metres at `centre`, facing a camera at `facing` and upright
    /// in a world whose vertical is z (as TUM's motion capture has it).
    pub fn facing(
        centre: [f64; 3],
        facing: [f64; 3],
        width: f64,
        height: f64,
        picture: Picture,
    ) -> Self {
        let normal = unit(std::array::from_fn(|k| facing[k] - centre[k]));
        let across = unit(cross([0.0, 0.0, 1.0], normal));
        let down = cross(normal, across);
        Placard {
            centre,
            across,
            down,
            width,
            height,
            picture,
        }
    }

    /// Paints the placard into `rgb` (`width` × `height`, 3 bytes a pixel) as the camera at
    /// `pose` with `k` sees it, and gives its true mask (the pixels it covers).
    pub fn project(
        &self,
        rgb: &mut [u8],
        width: usize,
        height: usize,
        pose: &CameraPose,
        k: &Intrinsics,
    ) -> Vec<bool> {
        let r = pose.rotation();
        let normal = cross(self.across, self.down);
        let to_centre: [f64; 3] = std::array::from_fn(|i| self.centre[i] - pose.position[i]);
        let mut mask = vec![false; width * height];
        for v in 0..height {
            for u in 0..width {
                // The pixel's ray in the camera's axes, then the world's.
                let c = [
                    (u as f64 + 0.5 - k.cx) / k.fx,
                    (v as f64 + 0.5 - k.cy) / k.fy,
                    1.0,
                ];
                let d: [f64; 3] = std::array::from_fn(|i| dot(r[i], c));
                let denom = dot(d, normal);
                if denom.abs() < 1e-9 {
                    continue;
                }
                let t = dot(to_centre, normal) / denom;
                if t <= 0.0 {
                    continue;
                }
                let hit: [f64; 3] =
                    std::array::from_fn(|i| pose.position[i] + t * d[i] - self.centre[i]);
                let (a, b) = (dot(hit, self.across), dot(hit, self.down));
                if a.abs() > self.width / 2.0 || b.abs() > self.height / 2.0 {
                    continue;
                }
                let px = self.picture.at(a / self.width + 0.5, b / self.height + 0.5);
                rgb[(v * width + u) * 3..][..3].copy_from_slice(&px);
                mask[v * width + u] = true;
            }
        }
        mask
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kinect_sees_about_63_degrees_across() {
        let fov = FR1_INTRINSICS.horizontal_fov_degrees(640);
        assert!((fov - 63.5).abs() < 0.5, "{fov}");
    }

    #[test]
    fn a_placard_straight_ahead_covers_the_frame_centre() {
        let picture = Picture {
            width: 1,
            height: 1,
            rgb: vec![10, 200, 30],
        };
        // The camera at the origin looking along the world's x (optical z → world x, optical x
        // → world −y, optical y → world −z).
        let pose = CameraPose {
            position: [0.0, 0.0, 0.0],
            orientation: [-0.5, 0.5, -0.5, 0.5],
        };
        let r = pose.rotation();
        assert!(
            (r[0][2] - 1.0).abs() < 1e-9,
            "optical z along world x: {r:?}"
        );
        let placard = Placard::facing([2.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.4, 0.3, picture);
        let (w, h) = (64, 48);
        let mut rgb = vec![0u8; w * h * 3];
        let k = Intrinsics {
            fx: 50.0,
            fy: 50.0,
            cx: 32.0,
            cy: 24.0,
        };
        let mask = placard.project(&mut rgb, w, h, &pose, &k);
        assert!(mask[24 * w + 32]);
        assert_eq!(&rgb[(24 * w + 32) * 3..][..3], &[10, 200, 30]);
        // 0.4 m at 2 m through f = 50 px: 10 pixels across, 7.5 down.
        let covered = mask.iter().filter(|&&m| m).count();
        assert!((60..=90).contains(&covered), "{covered}");
        assert!(!mask[0]);
    }
}
