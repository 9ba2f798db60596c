// A small synthetic world for end-to-end tests of a moving camera: a round room whose wall is
// papered with coloured pictures, seen by a pinhole camera that walks paths with head turns.
// The view is ray-cast per column, so moving the camera changes what enters and leaves the
// frame and how big things look (parallax), as real footage does. A pass can have an object
// hung on the wall, pose noise in its sidecar and a light level; the renderer reports, per
// frame, the share of pixels that show the object (the ground truth).

use super::reference::Rng;

pub const ROOM_RADIUS: f64 = 3.0;
pub const WALL_HEIGHT: f64 = 2.6;
pub const EYE_HEIGHT: f64 = 1.5;
const TEXTURE_W: usize = 1536;
const TEXTURE_H: usize = 160;
const HFOV: f64 = 1.2; // radians, about 69°
const VFOV: f64 = 0.9;

/// A rectangle on the wall, in wall coordinates: angle (radians) and height (metres).
#[derive(Clone, Copy, Debug)]
pub struct WallObject {
    pub angle: f64,
    pub width: f64,
    pub bottom: f64,
    pub height: f64,
    pub rgb: [u8; 3],
}

pub struct Room {
    texture: Vec<[u8; 3]>,
}

impl Room {
    pub fn new(seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let mut texture = vec![[0u8; 3]; TEXTURE_W * TEXTURE_H];
        // Wall paint with a slow gradient.
        for y in 0..TEXTURE_H {
            for x in 0..TEXTURE_W {
                let g = (x * 40 / TEXTURE_W) as u8;
                texture[y * TEXTURE_W + x] = [170 + g / 2, 160 + g / 3, 140];
            }
        }
        // Pictures: rectangles of strong colours, some with an inner frame.
        for _ in 0..70 {
            let w = 20 + rng.below(110) as usize;
            let h = 15 + rng.below(80) as usize;
            let x0 = rng.below(TEXTURE_W as u64) as usize;
            let y0 = rng.below((TEXTURE_H - h) as u64) as usize;
            let c = [
                rng.below(256) as u8,
                rng.below(256) as u8,
                rng.below(256) as u8,
            ];
            let inner = [
                rng.below(256) as u8,
                rng.below(256) as u8,
                rng.below(256) as u8,
            ];
            for y in y0..y0 + h {
                for dx in 0..w {
                    let x = (x0 + dx) % TEXTURE_W;
                    let border = dx < 3 || dx + 3 >= w || y < y0 + 3 || y + 3 >= y0 + h;
                    texture[y * TEXTURE_W + x] = if border { c } else { inner };
                }
            }
        }
        // Fine texture noise.
        for px in &mut texture {
            for ch in px.iter_mut() {
                *ch = (i32::from(*ch) + rng.below(13) as i32 - 6).clamp(0, 255) as u8;
            }
        }
        Room { texture }
    }
}

impl Room {
    /// A room papered with photograph-like pictures instead of flat colours: each picture is
    /// a field of fractal (1/f) noise in brightness and colour about a muted colour of its own,
    /// from deep shadow to highlights near the top of the range, hung edge to edge on a wall of
    /// textured paint. Its colours spread smoothly within and across the histogram's bins, as
    /// those of real footage do, and a brighter light drives its highlights into clipping.
    pub fn photographic(seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let mut unit = move || rng.below(1 << 24) as f64 / f64::from(1 << 24);
        // Fractal noise on the texture grid, periodic round the wall: octaves of bilinear
        // value noise, each octave's amplitude in proportion to its scale.
        let mut fractal = |roughness: f64| -> Vec<f64> {
            let mut field = vec![0.0f64; TEXTURE_W * TEXTURE_H];
            let mut total = 0.0;
            for scale in [256usize, 128, 64, 32, 16, 8, 4, 2] {
                let amplitude = (scale as f64).powf(roughness);
                total += amplitude;
                let gw = TEXTURE_W / scale;
                let gh = TEXTURE_H / scale + 2;
                let grid: Vec<f64> = (0..gw * gh).map(|_| unit() * 2.0 - 1.0).collect();
                for y in 0..TEXTURE_H {
                    let fy = y as f64 / scale as f64;
                    let (y0, ty) = (fy.floor() as usize, fy.fract());
                    for x in 0..TEXTURE_W {
                        let fx = x as f64 / scale as f64;
                        let (x0, tx) = (fx.floor() as usize, fx.fract());
                        let g = |gx: usize, gy: usize| grid[gy * gw + gx % gw];
                        let top = g(x0, y0) * (1.0 - tx) + g(x0 + 1, y0) * tx;
                        let bottom = g(x0, y0 + 1) * (1.0 - tx) + g(x0 + 1, y0 + 1) * tx;
                        field[y * TEXTURE_W + x] += amplitude * (top * (1.0 - ty) + bottom * ty);
                    }
                }
            }
            field.iter_mut().for_each(|v| *v /= total);
            field
        };
        let luma = fractal(0.9);
        let hue_a = fractal(1.0);
        let hue_b = fractal(1.0);
        let grain = fractal(0.3);
        let mut texture = vec![[0u8; 3]; TEXTURE_W * TEXTURE_H];
        // The paint: a warm off-white, lightly mottled.
        for (i, px) in texture.iter_mut().enumerate() {
            let v = 175.0 + 40.0 * grain[i] + 15.0 * luma[i];
            *px = [v + 8.0, v, v - 14.0].map(|c| c.round().clamp(0.0, 255.0) as u8);
        }
        // Pictures edge to edge, of 40–160 texels (10–40 cm) by most of the wall's height.
        let mut x0 = 0;
        while x0 + 40 < TEXTURE_W {
            let w = 40 + (unit() * 120.0) as usize;
            let (y0, y1) = (
                4 + (unit() * 30.0) as usize,
                TEXTURE_H - 4 - (unit() * 30.0) as usize,
            );
            // A muted colour of its own, a brightness and a contrast.
            let level = 60.0 + unit() * 120.0;
            let contrast = 50.0 + unit() * 70.0;
            let tint = [unit() - 0.5, unit() - 0.5, unit() - 0.5].map(|t| t * 70.0);
            let colourful = 30.0 + unit() * 50.0;
            for y in y0..y1 {
                for dx in 0..w.min(TEXTURE_W - x0) {
                    let i = y * TEXTURE_W + x0 + dx;
                    let l = level + contrast * 2.0 * luma[i];
                    let (a, b) = (colourful * 2.0 * hue_a[i], colourful * 2.0 * hue_b[i]);
                    let rgb = [
                        l + tint[0] + a,
                        l + tint[1] - 0.5 * a + 0.4 * b,
                        l + tint[2] - 0.9 * b,
                    ];
                    texture[i] = rgb.map(|c| c.round().clamp(0.0, 255.0) as u8);
                }
            }
            x0 += w + 6 + (unit() * 30.0) as usize;
        }
        Room { texture }
    }
}

/// Where the camera is: position on the floor plane (metres) and heading (radians).
#[derive(Clone, Copy, Debug)]
pub struct CameraPose {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
}

/// A walk round the room: a loop of `radius` about the centre, starting at `phase`, with the
/// head swinging ±`swing` radians about the direction of travel's inward normal.
pub fn loop_path(
    frames: usize,
    radius: f64,
    phase: f64,
    swing: f64,
    wobble: f64,
) -> Vec<CameraPose> {
    (0..frames)
        .map(|i| {
            let s = i as f64 / frames as f64;
            let a = phase + s * std::f64::consts::TAU;
            let r = radius * (1.0 + wobble * (5.0 * a).sin());
            let (x, y) = (r * a.cos(), r * a.sin());
            // Looking outwards at the wall, head turning slowly.
            let heading = a + swing * (3.0 * std::f64::consts::TAU * s).sin();
            CameraPose { x, y, heading }
        })
        .collect()
}

pub struct Frame {
    pub rgb: Vec<u8>,
    /// Share of the frame's pixels that show the object.
    pub object_share: f64,
    /// Which pixels show the object (row-major).
    pub object_mask: Vec<bool>,
}

/// Renders one frame, `width`×`height` RGB, with `light` multiplying every value.
pub fn render(
    room: &Room,
    pose: CameraPose,
    width: usize,
    height: usize,
    object: Option<&WallObject>,
    light: f64,
) -> Frame {
    let mut rgb = vec![0u8; width * height * 3];
    let mut object_pixels = 0usize;
    let mut object_mask = vec![false; width * height];
    let floor = [90u8, 80, 70];
    let ceiling = [220u8, 220, 215];
    for u in 0..width {
        let phi = pose.heading + (0.5 - (u as f64 + 0.5) / width as f64) * HFOV;
        let (dx, dy) = (phi.cos(), phi.sin());
        // Ray from inside a circle: p + t·d with |p + t·d| = R.
        let b = pose.x * dx + pose.y * dy;
        let c = pose.x * pose.x + pose.y * pose.y - ROOM_RADIUS * ROOM_RADIUS;
        let t = -b + (b * b - c).sqrt();
        let (hx, hy) = (pose.x + t * dx, pose.y + t * dy);
        let wall_angle = hy.atan2(hx).rem_euclid(std::f64::consts::TAU);
        let tex_x = ((wall_angle / std::f64::consts::TAU) * TEXTURE_W as f64) as usize % TEXTURE_W;
        // Perpendicular distance for a flat image plane.
        let depth = t * (phi - pose.heading).cos();
        for v in 0..height {
            let e = (0.5 - (v as f64 + 0.5) / height as f64) * VFOV;
            let h = EYE_HEIGHT + depth * e.tan();
            let mut px = if h < 0.0 {
                floor
            } else if h >= WALL_HEIGHT {
                ceiling
            } else {
                let tex_y = ((1.0 - h / WALL_HEIGHT) * TEXTURE_H as f64) as usize;
                room.texture[tex_y.min(TEXTURE_H - 1) * TEXTURE_W + tex_x]
            };
            if let Some(o) = object {
                let mut da = (wall_angle - o.angle).rem_euclid(std::f64::consts::TAU);
                if da > std::f64::consts::PI {
                    da -= std::f64::consts::TAU;
                }
                if da.abs() <= o.width / 2.0 && h >= o.bottom && h <= o.bottom + o.height {
                    px = o.rgb;
                    object_pixels += 1;
                    object_mask[v * width + u] = true;
                }
            }
            let i = (v * width + u) * 3;
            for k in 0..3 {
                rgb[i + k] = (f64::from(px[k]) * light).round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    Frame {
        rgb,
        object_share: object_pixels as f64 / (width * height) as f64,
        object_mask,
    }
}

/// The pass's sidecar in TUM format at `fps`, with Gaussian-ish noise of `pos_noise` metres
/// and `angle_noise` radians on the recorded poses (the rendering used the true ones).
pub fn tum_sidecar(
    path: &[CameraPose],
    fps: f64,
    pos_noise: f64,
    angle_noise: f64,
    seed: u64,
) -> String {
    let mut rng = Rng::new(seed);
    // Sum of three uniforms: close enough to Gaussian, with the given standard deviation.
    let mut noise = |sd: f64| {
        let u: f64 = (0..3)
            .map(|_| rng.below(1 << 20) as f64 / (1 << 20) as f64 - 0.5)
            .sum();
        u * 2.0 * sd
    };
    let mut out = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for (i, p) in path.iter().enumerate() {
        let t = i as f64 / fps;
        let heading = p.heading + noise(angle_noise);
        // Heading about the vertical (z) axis.
        let (qz, qw) = ((heading / 2.0).sin(), (heading / 2.0).cos());
        out.push_str(&format!(
            "{t:.6} {:.5} {:.5} {:.5} 0 0 {qz:.8} {qw:.8}\n",
            p.x + noise(pos_noise),
            p.y + noise(pos_noise),
            EYE_HEIGHT + noise(pos_noise)
        ));
    }
    out
}
