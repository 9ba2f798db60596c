// SPDX-License-Identifier: MPL-2.0
// The walks of the photographic room that the detection figures come from, as a user would
// record them: a learning walk of three loops, a calibration walk on a fourth loop and a test
// walk on a fifth path that no other pass walks, each with its own drift of the light, the
// camera's sensor noise, and a pose sidecar with 2 cm / 1° of noise.

use crate::photos::PhotoError;
use crate::world::{self, CameraPose, Exposure, PhotoRoom, WallObject};

/// One recorded pass: its frames (RGB), the share and mask of the frames' pixels that show an
/// object, and its sidecar (TUM).
pub struct Pass {
    pub width: usize,
    pub height: usize,
    pub frames: Vec<Vec<u8>>,
    pub shares: Vec<f64>,
    pub masks: Vec<Vec<bool>>,
    pub sidecar: String,
}

impl Pass {
    /// Frames where objects cover at least `share` of the pixels.
    pub fn showing(&self, share: f64) -> Vec<usize> {
        (0..self.shares.len())
            .filter(|&i| self.shares[i] >= share)
            .collect()
    }
}

/// How the site's walks are recorded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Recording {
    pub width: usize,
    pub height: usize,
    pub fps: f64,
    /// Frames of each of the three learning loops.
    pub loop_frames: usize,
    /// Frames of the calibration walk and of the test walk.
    pub walk_frames: usize,
    /// The sensor's noise, its standard deviation in levels.
    pub noise: f64,
    /// The light's drift along each walk: a slow sine of this amplitude (0.02 = ±2 %).
    pub drift: f64,
}

impl Default for Recording {
    /// The measuring walks: 320×240 at 10 fps, 2,400 learning frames, 900-frame calibration and
    /// test walks, σ = 2 levels of sensor noise, ±2 % of light drift.
    fn default() -> Self {
        Recording {
            width: 320,
            height: 240,
            fps: 10.0,
            loop_frames: 800,
            walk_frames: 900,
            noise: 2.0,
            drift: 0.02,
        }
    }
}

/// The photographic room and its walks.
pub struct PhotoSite {
    pub room: PhotoRoom,
    pub recording: Recording,
}

/// Pose noise of every sidecar: 2 cm and 1°.
pub const POSITION_NOISE: f64 = 0.02;
pub const ANGLE_NOISE_DEGREES: f64 = 1.0;

impl PhotoSite {
    pub fn new(recording: Recording) -> Result<Self, PhotoError> {
        Ok(PhotoSite {
            room: PhotoRoom::new(42)?,
            recording,
        })
    }

    /// The same walks in another room.
    pub fn with_room(room: PhotoRoom, recording: Recording) -> Self {
        PhotoSite { room, recording }
    }

    /// The learning walk: three loops round the room (radii 0.5, 1.0 and 1.5 m), looking at
    /// the walls with the head swinging.
    pub fn learn_path(&self) -> Vec<CameraPose> {
        let n = self.recording.loop_frames;
        [(0.5, 0.0), (1.0, 0.7), (1.5, 2.1)]
            .into_iter()
            .flat_map(|(radius, phase)| world::loop_path(n, radius, phase, 0.35, 0.1))
            .collect()
    }

    /// The calibration walk: a fourth loop, 1.25 m.
    pub fn calibration_path(&self) -> Vec<CameraPose> {
        world::loop_path(self.recording.walk_frames, 1.25, 1.3, 0.35, 0.1)
    }

    /// The test walk: a fifth path (0.8 m, its own head swing) that no other pass walks.
    pub fn test_path(&self) -> Vec<CameraPose> {
        world::loop_path(self.recording.walk_frames, 0.8, 0.4, 0.3, 0.08)
    }

    pub fn learn_walk(&self) -> Pass {
        self.record(&self.learn_path(), &[], 1)
    }

    pub fn calibration_walk(&self) -> Pass {
        self.record(&self.calibration_path(), &[], 2)
    }

    /// The test walk with `objects` on the walls (none: the unchanged walk).
    pub fn test_walk(&self, objects: &[&WallObject]) -> Pass {
        self.record(&self.test_path(), objects, 3)
    }

    /// Renders `path` with `objects`, its light drifting by the recording's amplitude (a phase
    /// of its own per `seed`), and writes its sidecar with the pose noise; two threads.
    pub fn record(&self, path: &[CameraPose], objects: &[&WallObject], seed: u64) -> Pass {
        let r = self.recording;
        let n = path.len();
        let light = |i: usize| {
            let phase = seed as f64 * 1.7;
            1.0 + r.drift * (std::f64::consts::TAU * i as f64 / n.max(1) as f64 + phase).sin()
        };
        let render = |i: usize| {
            world::render_with(
                &self.room.room,
                path[i],
                r.width,
                r.height,
                objects,
                Exposure {
                    light: light(i),
                    noise: r.noise,
                    seed: seed * 1_000_003 + i as u64,
                },
            )
        };
        let half = n / 2;
        let (a, b) = std::thread::scope(|s| {
            let first = s.spawn(|| (0..half).map(render).collect::<Vec<_>>());
            let second: Vec<_> = (half..n).map(render).collect();
            (first.join().expect("rendering thread"), second)
        });
        let mut pass = Pass {
            width: r.width,
            height: r.height,
            frames: Vec::with_capacity(n),
            shares: Vec::with_capacity(n),
            masks: Vec::with_capacity(n),
            sidecar: world::tum_sidecar(
                path,
                r.fps,
                POSITION_NOISE,
                ANGLE_NOISE_DEGREES.to_radians(),
                seed,
            ),
        };
        for f in a.into_iter().chain(b) {
            pass.frames.push(f.rgb);
            pass.shares.push(f.object_share);
            pass.masks.push(f.object_mask);
        }
        pass
    }
}
