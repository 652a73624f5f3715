//! Procedural textures mixed with real photographs.
//!
//! Feature matchers need texture that is locally distinctive: multi-octave value noise
//! gives corners at every scale, photograph crops give natural structure, and every object
//! gets its own crop, tint and pattern so that two objects never look alike.

use std::path::Path;

use image::RgbImage;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::error::{Result, SceneError};

/// A tiling RGB texture, sampled in metres.
#[derive(Debug, Clone)]
pub struct Texture {
    pub width: usize,
    pub height: usize,
    /// RGB, row-major, linear 0..1 stored as f32 for cheap bilinear filtering.
    pub texels: Vec<[f32; 3]>,
    pub texels_per_metre: f64,
}

impl Texture {
    /// Bilinear sample at surface coordinates (metres), wrapping at the edges.
    #[inline]
    pub fn sample(&self, s: f64, t: f64) -> [f32; 3] {
        let x = s * self.texels_per_metre - 0.5;
        let y = t * self.texels_per_metre - 0.5;
        let xf = x.floor();
        let yf = y.floor();
        let fx = (x - xf) as f32;
        let fy = (y - yf) as f32;
        let w = self.width as i64;
        let h = self.height as i64;
        let x0 = (xf as i64).rem_euclid(w) as usize;
        let y0 = (yf as i64).rem_euclid(h) as usize;
        let x1 = if x0 + 1 == self.width { 0 } else { x0 + 1 };
        let y1 = if y0 + 1 == self.height { 0 } else { y0 + 1 };
        let a = self.texels[y0 * self.width + x0];
        let b = self.texels[y0 * self.width + x1];
        let c = self.texels[y1 * self.width + x0];
        let d = self.texels[y1 * self.width + x1];
        let mut out = [0.0f32; 3];
        for k in 0..3 {
            let top = a[k] + (b[k] - a[k]) * fx;
            let bot = c[k] + (d[k] - c[k]) * fx;
            out[k] = top + (bot - top) * fy;
        }
        out
    }
}

/// The photographs used as texture sources.
#[derive(Debug, Clone)]
pub struct Photos {
    images: Vec<RgbImage>,
}

/// File names read from the images directory (data/images in the repository).
pub const PHOTO_FILES: [&str; 3] = ["astronaut.png", "chelsea.png", "coffee.png"];

impl Photos {
    pub fn load(dir: &Path) -> Result<Photos> {
        let mut images = Vec::new();
        for name in PHOTO_FILES {
            let path = dir.join(name);
            let img = image::open(&path)
                .map_err(|source| SceneError::Image {
                    path: path.clone(),
                    source,
                })?
                .to_rgb8();
            images.push(img);
        }
        Ok(Photos { images })
    }

    /// Mirrored-repeat sample of photo `k` at pixel coordinates, 0..1 per channel.
    fn sample(&self, k: usize, x: f64, y: f64) -> [f32; 3] {
        let img = &self.images[k % self.images.len()];
        let (w, h) = (img.width() as i64, img.height() as i64);
        let mirror = |v: i64, n: i64| {
            let p = v.rem_euclid(2 * n);
            if p < n {
                p
            } else {
                2 * n - 1 - p
            }
        };
        let px = img.get_pixel(mirror(x as i64, w) as u32, mirror(y as i64, h) as u32);
        [
            px[0] as f32 / 255.0,
            px[1] as f32 / 255.0,
            px[2] as f32 / 255.0,
        ]
    }
}

/// Periodic value noise: lattice values from a hash, smooth interpolation, `period` cells.
struct Noise {
    seed: u32,
}

impl Noise {
    fn lattice(&self, x: i64, y: i64, period: i64) -> f32 {
        let xi = x.rem_euclid(period) as u32;
        let yi = y.rem_euclid(period) as u32;
        let mut h = xi.wrapping_mul(0x8da6_b343) ^ yi.wrapping_mul(0xd816_3841) ^ self.seed;
        h ^= h >> 13;
        h = h.wrapping_mul(0x85eb_ca6b);
        h ^= h >> 16;
        (h & 0xffff) as f32 / 65535.0
    }

    /// Value noise in 0..1 at (u, v) in cells, tiling every `period` cells.
    fn value(&self, u: f64, v: f64, period: i64) -> f32 {
        let x0 = u.floor();
        let y0 = v.floor();
        let fx = (u - x0) as f32;
        let fy = (v - y0) as f32;
        let sx = fx * fx * (3.0 - 2.0 * fx);
        let sy = fy * fy * (3.0 - 2.0 * fy);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let a = self.lattice(x0, y0, period);
        let b = self.lattice(x0 + 1, y0, period);
        let c = self.lattice(x0, y0 + 1, period);
        let d = self.lattice(x0 + 1, y0 + 1, period);
        let top = a + (b - a) * sx;
        let bot = c + (d - c) * sx;
        top + (bot - top) * sy
    }

    /// Fractal sum over octaves, 0..1, tiling over the texture when `base` divides it.
    fn fbm(&self, x: f64, y: f64, size: f64, base: i64, octaves: u32) -> f32 {
        let mut sum = 0.0;
        let mut amp = 0.5;
        let mut norm = 0.0;
        let mut cells = base;
        for _ in 0..octaves {
            sum += amp * self.value(x / size * cells as f64, y / size * cells as f64, cells);
            norm += amp;
            amp *= 0.5;
            cells *= 2;
        }
        sum / norm
    }
}

fn hsv(h: f64, s: f64, v: f64) -> [f32; 3] {
    let c = sm_memory::colour::hsv_to_rgb(h, s, v);
    [
        c[0] as f32 / 255.0,
        c[1] as f32 / 255.0,
        c[2] as f32 / 255.0,
    ]
}

/// Object texture: a tinted photograph crop modulated by noise and, for some objects, a
/// stripe or checker pattern.
pub fn object_texture(rng: &mut ChaCha8Rng, photos: &Photos, size: usize) -> Texture {
    let noise = Noise { seed: rng.random() };
    let photo = rng.random_range(0..PHOTO_FILES.len());
    let zoom = rng.random_range(0.6..1.6);
    let (ox, oy) = (rng.random_range(0.0..400.0), rng.random_range(0.0..400.0));
    let tint = hsv(
        rng.random_range(0.0..360.0),
        rng.random_range(0.4..0.9),
        1.0,
    );
    let tint_mix: f32 = rng.random_range(0.3..0.7);
    let pattern = rng.random_range(0..3);
    let period = rng.random_range(12.0..40.0);
    let angle: f64 = rng.random_range(0.0..std::f64::consts::PI);
    let (sa, ca) = angle.sin_cos();
    let mut texels = Vec::with_capacity(size * size);
    let s = size as f64;
    for y in 0..size {
        for x in 0..size {
            let (xf, yf) = (x as f64, y as f64);
            let p = photos.sample(
                photo,
                ox + xf * zoom * 512.0 / s,
                oy + yf * zoom * 512.0 / s,
            );
            let luma = 0.3 * p[0] + 0.59 * p[1] + 0.11 * p[2];
            let n = noise.fbm(xf, yf, s, 4, 4);
            let along = (xf * ca + yf * sa) / period;
            let pat = match pattern {
                0 => 1.0,
                1 => 0.8 + 0.2 * (along * std::f64::consts::TAU).sin() as f32,
                _ => {
                    let across = (-xf * sa + yf * ca) / period;
                    if (along.floor() as i64 + across.floor() as i64) % 2 == 0 {
                        1.0
                    } else {
                        0.75
                    }
                }
            };
            let m = (0.7 + 0.6 * n) * pat;
            let mut c = [0.0f32; 3];
            for k in 0..3 {
                c[k] = ((p[k] * (1.0 - tint_mix) + luma * tint[k] * tint_mix) * m).clamp(0.0, 1.0);
            }
            texels.push(c);
        }
    }
    Texture {
        width: size,
        height: size,
        texels,
        texels_per_metre: size as f64,
    }
}

/// Floor: wooden planks (per-plank tone, grain along the plank, seams).
pub fn floor_texture(rng: &mut ChaCha8Rng, size: usize, metres: f64) -> Texture {
    let noise = Noise { seed: rng.random() };
    let hue = rng.random_range(20.0..45.0);
    let base = hsv(
        hue,
        rng.random_range(0.35..0.65),
        rng.random_range(0.45..0.75),
    );
    let plank_w = 0.18; // metres
    let tpm = size as f64 / metres;
    let mut texels = Vec::with_capacity(size * size);
    let s = size as f64;
    for y in 0..size {
        for x in 0..size {
            let (xf, yf) = (x as f64, y as f64);
            let v_m = yf / tpm;
            let plank = (v_m / plank_w).floor() as i64;
            let tone = 0.75 + 0.5 * noise.lattice(plank, 7, 1 << 20);
            let seam = if (v_m / plank_w).fract() < 0.04 {
                0.55
            } else {
                1.0
            };
            // Planks end at staggered positions along u.
            let plank_len = 1.2 * tpm;
            let shift = noise.lattice(plank, 3, 1 << 20) as f64 * plank_len;
            let end = if ((xf + shift) / plank_len).fract() < 0.01 {
                0.6
            } else {
                1.0
            };
            let grain = noise.fbm(xf, yf * 8.0, s, 8, 3);
            let fine = noise.fbm(xf * 3.0, yf * 3.0, s * 3.0, 16, 2);
            let m = tone as f64 * seam * end * (0.7 + 0.4 * grain as f64 + 0.2 * fine as f64);
            texels.push([
                (base[0] as f64 * m).min(1.0) as f32,
                (base[1] as f64 * m).min(1.0) as f32,
                (base[2] as f64 * m).min(1.0) as f32,
            ]);
        }
    }
    Texture {
        width: size,
        height: size,
        texels,
        texels_per_metre: tpm,
    }
}

/// Walls: plaster noise with framed photograph posters and a skirting band; `metres` is
/// the width the texture spans (height spans `metres / 2`).
pub fn wall_texture(rng: &mut ChaCha8Rng, photos: &Photos, width: usize, metres: f64) -> Texture {
    let height = width / 2;
    let noise = Noise { seed: rng.random() };
    let base = hsv(
        rng.random_range(0.0..360.0),
        rng.random_range(0.05..0.3),
        rng.random_range(0.7..0.9),
    );
    let tpm = width as f64 / metres;
    let mut texels = vec![[0.0f32; 3]; width * height];
    let s = width as f64;
    for y in 0..height {
        for x in 0..width {
            // Plaster: broad clouds plus fine speckle, so that bare walls still carry
            // corners for feature matching.
            let n = noise.fbm(x as f64, y as f64, s, 16, 6);
            let fine = noise.lattice(x as i64, y as i64 + 7919, 1 << 20);
            let m = 0.65 + 0.5 * n + 0.12 * (fine - 0.5);
            texels[y * width + x] = [base[0] * m, base[1] * m, base[2] * m];
        }
    }
    // Posters: 2-4 photo crops with dark frames, between 1.0 and 2.0 m above the floor.
    // Texture row 0 is the wall's top (t axis runs downwards along the wall).
    let posters = rng.random_range(2..=4);
    for _ in 0..posters {
        let pw = rng.random_range(0.4..0.9) * tpm;
        let ph = rng.random_range(0.3..0.7) * tpm;
        let px0 = rng.random_range(0.0..(width as f64 - pw).max(1.0));
        let centre_from_top = rng.random_range(0.6..1.3) * tpm;
        let py0 = (centre_from_top - ph / 2.0).max(0.0);
        let photo = rng.random_range(0..PHOTO_FILES.len());
        let (ox, oy) = (rng.random_range(0.0..100.0), rng.random_range(0.0..100.0));
        let zoom = 400.0 / pw.max(1.0);
        let frame = 0.03 * tpm;
        for y in (py0 as usize)..((py0 + ph) as usize).min(height) {
            for x in (px0 as usize)..((px0 + pw) as usize).min(width) {
                let (dx, dy) = (x as f64 - px0, y as f64 - py0);
                let inner = dx > frame && dy > frame && dx < pw - frame && dy < ph - frame;
                texels[y * width + x] = if inner {
                    photos.sample(photo, ox + dx * zoom, oy + dy * zoom)
                } else {
                    [0.12, 0.1, 0.08]
                };
            }
        }
    }
    Texture {
        width,
        height,
        texels,
        texels_per_metre: tpm,
    }
}

/// Ceiling: bright, faint noise.
pub fn ceiling_texture(rng: &mut ChaCha8Rng, size: usize, metres: f64) -> Texture {
    let noise = Noise { seed: rng.random() };
    let mut texels = Vec::with_capacity(size * size);
    for y in 0..size {
        for x in 0..size {
            let n = noise.fbm(x as f64, y as f64, size as f64, 8, 3);
            let v = 0.85 + 0.12 * n;
            texels.push([v, v, v * 0.97]);
        }
    }
    Texture {
        width: size,
        height: size,
        texels,
        texels_per_metre: size as f64 / metres,
    }
}
