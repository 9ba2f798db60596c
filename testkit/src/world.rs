// SPDX-License-Identifier: MPL-2.0
// A small synthetic world for end-to-end tests of a moving camera: a round room whose wall is
// papered with coloured pictures, seen by a pinhole camera that walks paths with head turns.
// The view is ray-cast per column, so moving the camera changes what enters and leaves the
// frame and how big things look (parallax), as real footage does. A pass can have an object
// hung on the wall, pose noise in its sidecar and a light level; the renderer reports, per
// frame, the share of pixels that show the object (the ground truth).

use std::sync::Arc;

use crate::photos::{self, PhotoError, Picture};
use crate::reference::Rng;

pub const ROOM_RADIUS: f64 = 3.0;
pub const WALL_HEIGHT: f64 = 2.6;
pub const EYE_HEIGHT: f64 = 1.5;
const TEXTURE_W: usize = 1536;
const TEXTURE_H: usize = 160;
const HFOV: f64 = 1.2; // radians, about 69°
const VFOV: f64 = 0.9;

/// A rectangle on the wall, in wall coordinates: angle (radians) and height (metres).
#[derive(Clone, Debug)]
pub struct WallObject {
    pub angle: f64,
    pub width: f64,
    pub bottom: f64,
    pub height: f64,
    pub look: Look,
}

/// What an object on the wall looks like.
#[derive(Clone, Debug)]
pub enum Look {
    /// A panel of one colour.
    Flat([u8; 3]),
    /// A picture stretched over the object.
    Picture(Arc<Picture>),
}

pub struct Room {
    texture: Vec<[u8; 3]>,
    texture_w: usize,
    texture_h: usize,
    // Texels interpolated bilinearly (photographs), or the nearest one (flat colours).
    smooth: bool,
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
        Room {
            texture,
            texture_w: TEXTURE_W,
            texture_h: TEXTURE_H,
            smooth: false,
        }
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
        Room {
            texture,
            texture_w: TEXTURE_W,
            texture_h: TEXTURE_H,
            smooth: false,
        }
    }
}

impl Room {
    /// The texture at texel coordinates (x, y), interpolated bilinearly: round the wall in x,
    /// clamped at the top and bottom in y.
    fn texel_bilinear(&self, x: f64, y: f64) -> [u8; 3] {
        let (tw, th) = (self.texture_w, self.texture_h);
        let fx = (x - 0.5).rem_euclid(tw as f64);
        let fy = (y - 0.5).clamp(0.0, (th - 1) as f64);
        let (x0, y0) = (fx as usize % tw, fy as usize);
        let (x1, y1) = ((x0 + 1) % tw, (y0 + 1).min(th - 1));
        let (ax, ay) = (fx.fract(), fy - y0 as f64);
        let t = |x: usize, y: usize| self.texture[y * tw + x];
        let (a, b, c, d) = (t(x0, y0), t(x1, y0), t(x0, y1), t(x1, y1));
        std::array::from_fn(|k| {
            let top = f64::from(a[k]) * (1.0 - ax) + f64::from(b[k]) * ax;
            let bottom = f64::from(c[k]) * (1.0 - ax) + f64::from(d[k]) * ax;
            (top * (1.0 - ay) + bottom * ay).round() as u8
        })
    }
}

/// Texels per metre of the photographic room's wall, in both directions.
const PHOTO_TEXELS_PER_METRE: f64 = 163.0;

/// A photograph hung on the wall of a `PhotoRoom`, in wall coordinates (as a `WallObject`).
#[derive(Clone, Debug)]
pub struct Hung {
    pub name: &'static str,
    pub picture: Arc<Picture>,
    /// The centre, in radians round the wall.
    pub angle: f64,
    /// Its width, in radians round the wall.
    pub width: f64,
    pub bottom: f64,
    pub height: f64,
}

/// A room papered with real photographs (`photos::WALL_PHOTOS`, OpenCV's samples) on a
/// mottled off-white paint, hung as a gallery wall is: in columns round the room, two pictures
/// of 0.55–0.95 m a column, in an order shuffled by the seed (so that look-alike
/// pairs hang apart).
pub struct PhotoRoom {
    pub room: Room,
    pub hung: Vec<Hung>,
}

/// The paint of the photographic rooms on a `tw`×`th` wall: a warm off-white, lightly
/// mottled, with a slow change of tone round the room.
fn paint(tw: usize, th: usize, seed: u64) -> Vec<[u8; 3]> {
    let mut grain = Rng::new(seed ^ 0x5eed);
    let mut texture = Vec::with_capacity(tw * th);
    for y in 0..th {
        for x in 0..tw {
            let a = x as f64 / tw as f64 * std::f64::consts::TAU;
            let tone = 6.0 * (3.0 * a).sin() + 4.0 * (y as f64 / th as f64 - 0.5);
            let n = grain.below(9) as f64 - 4.0;
            let v = 190.0 + tone + n;
            texture.push([v + 6.0, v, v - 12.0].map(|c| c.round().clamp(0.0, 255.0) as u8));
        }
    }
    texture
}

impl PhotoRoom {
    pub fn new(seed: u64) -> Result<PhotoRoom, PhotoError> {
        Self::hang(seed, std::f64::consts::TAU * ROOM_RADIUS)
    }

    /// Two rooms alike, as a building has: the photographs of `new` hung over half the wall,
    /// and the other half the same, but for one picture that hangs in the first half only.
    /// Returns the room and that picture as an object hung at its place in the second half
    /// (which makes the second half look just like the first).
    pub fn twin(seed: u64) -> Result<(PhotoRoom, WallObject), PhotoError> {
        let half = std::f64::consts::PI * ROOM_RADIUS;
        let mut twin = Self::hang(seed, half)?;
        let (tw, th) = (twin.room.texture_w, twin.room.texture_h);
        let missing = twin.hung.len() / 2;
        for y in 0..th {
            for x in 0..tw / 2 {
                twin.room.texture[y * tw + x + tw / 2] = twin.room.texture[y * tw + x];
            }
        }
        // The missing picture's place in the second half, bare paint (the first half's).
        let h = twin.hung[missing].clone();
        let bare = paint(tw, th, seed);
        let texel = |m: f64| (m * PHOTO_TEXELS_PER_METRE).round() as usize;
        let (x0, x1) = (
            texel((h.angle - h.width / 2.0) * ROOM_RADIUS) + tw / 2,
            texel((h.angle + h.width / 2.0) * ROOM_RADIUS) + tw / 2 + 1,
        );
        let (y0, y1) = (
            texel(WALL_HEIGHT - h.bottom - h.height),
            texel(WALL_HEIGHT - h.bottom) + 1,
        );
        for y in y0..y1.min(th) {
            for x in x0..x1.min(tw) {
                twin.room.texture[y * tw + x] = bare[y * tw + x - tw / 2];
            }
        }
        let copies: Vec<Hung> = twin
            .hung
            .iter()
            .enumerate()
            .filter(|&(k, _)| k != missing)
            .map(|(_, h)| Hung {
                angle: h.angle + std::f64::consts::PI,
                ..h.clone()
            })
            .collect();
        let object = WallObject {
            angle: h.angle + std::f64::consts::PI,
            width: h.width,
            bottom: h.bottom,
            height: h.height,
            look: Look::Picture(Arc::clone(&h.picture)),
        };
        twin.hung.extend(copies);
        Ok((twin, object))
    }

    /// Hangs the photographs over the first `span` metres of the wall.
    fn hang(seed: u64, span: f64) -> Result<PhotoRoom, PhotoError> {
        let mut rng = Rng::new(seed);
        let mut order: Vec<&'static str> = photos::WALL_PHOTOS.to_vec();
        for i in (1..order.len()).rev() {
            order.swap(i, rng.below(i as u64 + 1) as usize);
        }
        let mut unit = move || rng.below(1 << 24) as f64 / f64::from(1 << 24);
        let circumference = std::f64::consts::TAU * ROOM_RADIUS;
        let tw = (circumference * PHOTO_TEXELS_PER_METRE).round() as usize;
        let th = (WALL_HEIGHT * PHOTO_TEXELS_PER_METRE).round() as usize;
        let mut texture = paint(tw, th, seed);
        let mut hung = Vec::new();
        let mut photos = order.into_iter().peekable();
        let mut at = 0.1 + 0.2 * unit();
        'columns: while photos.peek().is_some() {
            let column = 0.7 + 0.4 * unit();
            if at + column + 0.1 > span {
                break;
            }
            let mut bottom = 0.35 + 0.3 * unit();
            let mut widest: f64 = 0.0;
            while let Some(&name) = photos.peek() {
                let picture = Picture::load(name)?;
                let aspect = picture.width as f64 / picture.height as f64;
                let mut height = 0.55 + 0.4 * unit();
                let mut width = height * aspect;
                if width > column {
                    width = column;
                    height = width / aspect;
                }
                if bottom + height > 2.45 {
                    break;
                }
                photos.next();
                // Centred in the column.
                let left = at + (column - width) / 2.0;
                let (pw, ph) = (
                    (width * PHOTO_TEXELS_PER_METRE).round() as usize,
                    (height * PHOTO_TEXELS_PER_METRE).round() as usize,
                );
                let scaled = picture.resized(pw, ph);
                let x0 = (left * PHOTO_TEXELS_PER_METRE).round() as usize;
                let y0 =
                    ((WALL_HEIGHT - bottom - height) * PHOTO_TEXELS_PER_METRE).round() as usize;
                for py in 0..ph.min(th - y0) {
                    for px in 0..pw {
                        // Seen from inside the room, the wall angle grows to the left: the
                        // picture is laid right to left so that it reads as it should.
                        let x = (x0 + pw - 1 - px) % tw;
                        let i = (py * pw + px) * 3;
                        texture[(y0 + py) * tw + x] =
                            [scaled.rgb[i], scaled.rgb[i + 1], scaled.rgb[i + 2]];
                    }
                }
                hung.push(Hung {
                    name,
                    picture: Arc::new(picture),
                    angle: (left + width / 2.0) / ROOM_RADIUS,
                    width: width / ROOM_RADIUS,
                    bottom,
                    height,
                });
                widest = widest.max(width);
                bottom += height + 0.08 + 0.12 * unit();
                if hung.len() == photos::WALL_PHOTOS.len() {
                    break 'columns;
                }
            }
            at += column.max(widest) + 0.08 + 0.15 * unit();
        }
        Ok(PhotoRoom {
            room: Room {
                texture,
                texture_w: tw,
                texture_h: th,
                smooth: true,
            },
            hung,
        })
    }

    /// New objects, each a crop of a photograph that is on no wall (`photos::OBJECT_PHOTOS`),
    /// from about 2 % of a frame to about 15 % at the distances the walks see them from, spread
    /// round the room.
    pub fn new_objects(&self) -> Result<Vec<WallObject>, PhotoError> {
        // Photo, crop (fractions), width and height (metres), angle (radians), bottom (metres).
        type Spec = (&'static str, [f64; 4], f64, f64, f64, f64);
        let specs: [Spec; 4] = [
            ("smarties.png", [0.0, 0.45, 0.75, 1.0], 0.4, 0.35, 0.7, 1.0),
            ("HappyFish.jpg", [0.0, 0.0, 1.0, 1.0], 0.55, 0.42, 2.2, 1.2),
            ("butterfly.jpg", [0.0, 0.0, 1.0, 1.0], 0.75, 0.55, 3.7, 0.8),
            ("messi5.jpg", [0.0, 0.0, 1.0, 1.0], 1.2, 0.75, 5.2, 0.6),
        ];
        specs
            .iter()
            .map(|&(name, [x0, y0, x1, y1], w, h, angle, bottom)| {
                Ok(WallObject {
                    angle,
                    width: w / ROOM_RADIUS,
                    bottom,
                    height: h,
                    look: Look::Picture(Arc::new(Picture::load(name)?.crop(x0, y0, x1, y1))),
                })
            })
            .collect()
    }

    /// Familiar objects moved: two pictures of the wall (the baboon, the fruit), each also hung,
    /// whole and at its size, on the far side of the room from where it is.
    pub fn moved_objects(&self) -> Vec<WallObject> {
        ["baboon.jpg", "fruits.jpg"]
            .iter()
            .map(|name| {
                let from = self
                    .hung
                    .iter()
                    .find(|h| h.name == *name)
                    .expect("the picture is on the wall");
                WallObject {
                    angle: (from.angle + std::f64::consts::PI + 0.4)
                        .rem_euclid(std::f64::consts::TAU),
                    width: from.width,
                    bottom: 0.9,
                    height: from.height,
                    look: Look::Picture(Arc::clone(&from.picture)),
                }
            })
            .collect()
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

/// How a frame is exposed: the light multiplying every value, and the camera's sensor noise
/// (its standard deviation in levels, drawn afresh for every frame from `seed`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exposure {
    pub light: f64,
    pub noise: f64,
    pub seed: u64,
}

impl Exposure {
    /// `light`, without noise.
    pub fn lit(light: f64) -> Self {
        Exposure {
            light,
            noise: 0.0,
            seed: 0,
        }
    }
}

/// The sensor's noise of `exposure`, a draw at each call: roughly Gaussian, the sum of three
/// uniforms scaled to the asked deviation.
fn sensor_noise(exposure: Exposure) -> impl FnMut() -> f64 {
    let mut rng = Rng::new(exposure.seed);
    move || {
        let u: f64 = (0..3)
            .map(|_| rng.below(1 << 20) as f64 / f64::from(1u32 << 20) - 0.5)
            .sum();
        u * 2.0 * exposure.noise
    }
}

/// `px` as the sensor records it under `exposure`, into `out` (three bytes).
fn expose(px: [u8; 3], exposure: Exposure, noise: &mut impl FnMut() -> f64, out: &mut [u8]) {
    for (o, &c) in out.iter_mut().zip(&px) {
        let n = if exposure.noise > 0.0 { noise() } else { 0.0 };
        *o = (f64::from(c) * exposure.light + n)
            .round()
            .clamp(0.0, 255.0) as u8;
    }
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
    let objects: Vec<&WallObject> = object.into_iter().collect();
    render_with(room, pose, width, height, &objects, Exposure::lit(light))
}

/// Renders one frame with any number of objects (the later ones in front) and `exposure`;
/// the ground truth is the union of the objects.
pub fn render_with(
    room: &Room,
    pose: CameraPose,
    width: usize,
    height: usize,
    objects: &[&WallObject],
    exposure: Exposure,
) -> Frame {
    let mut rgb = vec![0u8; width * height * 3];
    let mut object_pixels = 0usize;
    let mut object_mask = vec![false; width * height];
    let mut noise = sensor_noise(exposure);
    for u in 0..width {
        let phi = pose.heading + (0.5 - (u as f64 + 0.5) / width as f64) * HFOV;
        let (dx, dy) = (phi.cos(), phi.sin());
        // Ray from inside a circle: p + t·d with |p + t·d| = R.
        let b = pose.x * dx + pose.y * dy;
        let c = pose.x * pose.x + pose.y * pose.y - ROOM_RADIUS * ROOM_RADIUS;
        let t = -b + (b * b - c).sqrt();
        let (hx, hy) = (pose.x + t * dx, pose.y + t * dy);
        let wall_angle = hy.atan2(hx).rem_euclid(std::f64::consts::TAU);
        // Perpendicular distance for a flat image plane.
        let depth = t * (phi - pose.heading).cos();
        for v in 0..height {
            let e = (0.5 - (v as f64 + 0.5) / height as f64) * VFOV;
            let h = EYE_HEIGHT + depth * e.tan();
            let (px, on_object) = room.shade(wall_angle, h, objects);
            if on_object {
                object_pixels += 1;
                object_mask[v * width + u] = true;
            }
            let i = (v * width + u) * 3;
            expose(px, exposure, &mut noise, &mut rgb[i..i + 3]);
        }
    }
    Frame {
        rgb,
        object_share: object_pixels as f64 / (width * height) as f64,
        object_mask,
    }
}

impl Room {
    /// What a ray that meets the wall at `wall_angle` (radians) and height `h` (metres; below
    /// 0 the floor, above the wall the ceiling) sees, and whether it is one of `objects` (the
    /// later ones in front).
    fn shade(&self, wall_angle: f64, h: f64, objects: &[&WallObject]) -> ([u8; 3], bool) {
        let (tw, th) = (self.texture_w, self.texture_h);
        let tex_u = wall_angle / std::f64::consts::TAU * tw as f64;
        let mut px = if h < 0.0 {
            [90u8, 80, 70]
        } else if h >= WALL_HEIGHT {
            [220u8, 220, 215]
        } else if self.smooth {
            self.texel_bilinear(tex_u, (1.0 - h / WALL_HEIGHT) * th as f64)
        } else {
            let tex_x = tex_u as usize % tw;
            let tex_y = ((1.0 - h / WALL_HEIGHT) * th as f64) as usize;
            self.texture[tex_y.min(th - 1) * tw + tex_x]
        };
        let mut on_object = false;
        for o in objects {
            let mut da = (wall_angle - o.angle).rem_euclid(std::f64::consts::TAU);
            if da > std::f64::consts::PI {
                da -= std::f64::consts::TAU;
            }
            if da.abs() <= o.width / 2.0 && h >= o.bottom && h <= o.bottom + o.height {
                px = match &o.look {
                    Look::Flat(rgb) => *rgb,
                    // The wall angle grows to the left, seen from inside.
                    Look::Picture(p) => p.at(
                        (o.width / 2.0 - da) / o.width,
                        (o.bottom + o.height - h) / o.height,
                    ),
                };
                on_object = true;
            }
        }
        (px, on_object)
    }
}

/// Where a PTZ camera at the room's centre looks, in degrees: panned `pan` to the right of the
/// wall's angle 0, tilted `tilt` up (as posesidecar's `ptz` format has them), `hfov` across.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PtzView {
    pub pan: f64,
    pub tilt: f64,
    pub hfov: f64,
}

/// Renders one frame of a PTZ camera at the room's centre, at eye height: a pinhole camera
/// (its pixels square, the frame's x the tangent of the view's angle, as a lens has it)
/// looking as `view` says.
pub fn render_ptz(
    room: &Room,
    view: PtzView,
    width: usize,
    height: usize,
    objects: &[&WallObject],
    exposure: Exposure,
) -> Frame {
    let PtzView { pan, tilt, hfov } = view;
    let mut rgb = vec![0u8; width * height * 3];
    let mut object_mask = vec![false; width * height];
    let mut noise = sensor_noise(exposure);
    // The camera's axes in the room (x, y on the floor, z up): panning right turns the
    // heading clockwise seen from above, as the wall angle grows to the left.
    let (heading, tilt) = ((-pan).to_radians(), tilt.to_radians());
    let level = [heading.cos(), heading.sin(), 0.0];
    let right = [heading.sin(), -heading.cos(), 0.0];
    let forward = [tilt.cos() * level[0], tilt.cos() * level[1], tilt.sin()];
    let down = [tilt.sin() * level[0], tilt.sin() * level[1], -tilt.cos()];
    let tx = (hfov.to_radians() / 2.0).tan();
    let ty = tx * height as f64 / width as f64;
    for v in 0..height {
        let b = (2.0 * (v as f64 + 0.5) / height as f64 - 1.0) * ty;
        for u in 0..width {
            let a = (2.0 * (u as f64 + 0.5) / width as f64 - 1.0) * tx;
            let d: [f64; 3] = std::array::from_fn(|k| forward[k] + a * right[k] + b * down[k]);
            let across = d[0].hypot(d[1]);
            let h = if across > 1e-9 {
                EYE_HEIGHT + ROOM_RADIUS / across * d[2]
            } else if d[2] > 0.0 {
                WALL_HEIGHT
            } else {
                -1.0
            };
            let wall_angle = d[1].atan2(d[0]).rem_euclid(std::f64::consts::TAU);
            let (px, on_object) = room.shade(wall_angle, h, objects);
            object_mask[v * width + u] = on_object;
            let i = (v * width + u) * 3;
            expose(px, exposure, &mut noise, &mut rgb[i..i + 3]);
        }
    }
    let object_pixels = object_mask.iter().filter(|&&m| m).count();
    Frame {
        rgb,
        object_share: object_pixels as f64 / (width * height) as f64,
        object_mask,
    }
}

/// The orientation (x, y, z, w) of a level camera looking along `heading` (radians about the
/// vertical z, 0 along x) in its optical axes (z forward, x right, y down), as TUM and SLAM
/// trajectories give a camera's: the heading's turn about z after the turn that takes the
/// optical axes to a body looking along x (optical z → x, x → −y, y → −z).
pub fn optical_orientation(heading: f64) -> [f64; 4] {
    let (s, c) = ((heading / 2.0).sin(), (heading / 2.0).cos());
    // (0, 0, s, c) ⊗ (−½, ½, −½, ½).
    let (bx, by, bz, bw) = (-0.5, 0.5, -0.5, 0.5);
    [
        c * bx - s * by,
        c * by + s * bx,
        c * bz + s * bw,
        c * bw - s * bz,
    ]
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
        let [qx, qy, qz, qw] = optical_orientation(heading);
        out.push_str(&format!(
            "{t:.6} {:.5} {:.5} {:.5} {qx:.8} {qy:.8} {qz:.8} {qw:.8}\n",
            p.x + noise(pos_noise),
            p.y + noise(pos_noise),
            EYE_HEIGHT + noise(pos_noise)
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tum::CameraPose as Posed;

    #[test]
    fn an_optical_orientation_looks_along_the_heading_with_y_down() {
        for heading in [0.0f64, 0.7, -2.0] {
            let r = Posed {
                position: [0.0; 3],
                orientation: optical_orientation(heading),
            }
            .rotation();
            // Columns: the optical x, y, z axes in the world.
            let axis = |k: usize| [r[0][k], r[1][k], r[2][k]];
            let close =
                |a: [f64; 3], b: [f64; 3]| a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9);
            assert!(
                close(axis(2), [heading.cos(), heading.sin(), 0.0]),
                "forward"
            );
            assert!(close(axis(1), [0.0, 0.0, -1.0]), "down");
            assert!(
                close(axis(0), [heading.sin(), -heading.cos(), 0.0]),
                "right"
            );
        }
    }
}
