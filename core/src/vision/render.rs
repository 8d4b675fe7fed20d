//! A small software rasteriser for the cameras' images: coloured spheres with Lambert
//! shading over a cluttered table, and pixel noise, at the camera's pose at the exposure.
//! It is what the pose tracker sees in simulation; no GPU, no allocation per frame (the
//! caller keeps the image).
//!
//! The table is the plane `z = height` of the world, tiled with blocks whose colours come
//! from a hash of their index (so the clutter is fixed in the world and moves in the image
//! as the cameras do), most of them dull, some of them saturated distractors.

use super::camera::Pinhole;
use crate::{Error, Result};
use nalgebra::{Isometry3, Point3, Vector3};

/// An RGB colour, 8 bits a channel.
pub type Rgb = [u8; 3];

/// An RGB image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// The pixels, `width × height`, row after row.
    pub pixels: Vec<Rgb>,
}

impl Image {
    /// A black image.
    pub fn new(width: u32, height: u32) -> Image {
        Image {
            width,
            height,
            pixels: vec![[0; 3]; width as usize * height as usize],
        }
    }

    /// The pixel at `(u, v)`, `None` off the image.
    #[inline]
    pub fn get(&self, u: i64, v: i64) -> Option<Rgb> {
        if u < 0 || v < 0 || u >= self.width as i64 || v >= self.height as i64 {
            return None;
        }
        Some(self.pixels[v as usize * self.width as usize + u as usize])
    }
}

/// A sphere in the world, with its colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ball {
    /// Centre (m, world).
    pub centre: Point3<f64>,
    /// Radius (m).
    pub radius: f64,
    /// Its albedo.
    pub colour: Rgb,
}

/// A coloured convex solid to render: the half-spaces `n · x ≤ h` of its faces and its
/// vertices (world frame).
#[derive(Debug, Clone, PartialEq)]
pub struct Solid {
    /// Its faces (`n` outward, unit).
    pub planes: Vec<(Vector3<f64>, f64)>,
    /// Its vertices.
    pub vertices: Vec<Point3<f64>>,
    /// Its albedo.
    pub colour: Rgb,
}

/// What the scene is made of besides the balls.
#[derive(Debug, Clone, PartialEq)]
pub struct Backdrop {
    /// Height of the table plane (m, world z).
    pub height: f64,
    /// Side of a clutter block (m).
    pub block: f64,
    /// Fraction of the blocks that are saturated distractors (of any hue, the markers'
    /// included), in [0, 1].
    pub distractors: f64,
    /// Seed of the clutter's colours.
    pub seed: u64,
    /// Standard deviation of the pixel noise (grey levels), on every channel.
    pub noise: f64,
    /// Direction the light comes from (world, towards the light).
    pub light: Vector3<f64>,
}

impl Default for Backdrop {
    fn default() -> Self {
        Backdrop {
            height: -0.05,
            block: 0.04,
            distractors: 0.1,
            seed: 1,
            noise: 6.0,
            light: Vector3::new(0.3, -0.2, 1.0),
        }
    }
}

impl Backdrop {
    /// Fails on a non-finite figure, a block that is not positive, a distractor fraction
    /// outside [0, 1] or a negative noise.
    pub fn check(&self) -> Result<()> {
        let bad = |what: &str| Err(Error::Invalid(format!("backdrop: {what}")));
        if !self.height.is_finite() {
            return bad("height must be finite");
        }
        if !(self.block.is_finite() && self.block > 0.0) {
            return bad("block must be positive");
        }
        if !(0.0..=1.0).contains(&self.distractors) {
            return bad("distractors must be in [0, 1]");
        }
        if !(self.noise.is_finite() && self.noise >= 0.0) {
            return bad("noise must be finite and non-negative");
        }
        if !(self.light.iter().all(|x| x.is_finite()) && self.light.norm() > 0.0) {
            return bad("light must be a non-zero direction");
        }
        Ok(())
    }
}

/// SplitMix64: the block hash and the noise stream (cheap, and the same on every machine).
#[inline]
fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// The colour of clutter block `(i, j)`: a dull grey-brown, or a saturated distractor.
fn block_colour(backdrop: &Backdrop, i: i64, j: i64) -> Rgb {
    let h = mix(backdrop.seed ^ mix((i as u64) ^ ((j as u64) << 32)));
    let pick = (h & 0xffff) as f64 / 65536.0;
    let [a, b, c] = [(h >> 16) as u8, (h >> 24) as u8, (h >> 32) as u8];
    if pick < backdrop.distractors {
        // Saturated: one channel high, the others low, hue from the hash.
        match (h >> 40) % 6 {
            0 => [200 + a % 56, b % 50, c % 50],
            1 => [b % 50, 200 + a % 56, c % 50],
            2 => [b % 50, c % 50, 200 + a % 56],
            3 => [200 + a % 56, 200 + b % 56, c % 50],
            4 => [a % 50, 200 + b % 56, 200 + c % 56],
            _ => [200 + a % 56, b % 50, 200 + c % 56],
        }
    } else {
        // Dull: grey to brown, low chroma.
        let base = 60 + a % 140;
        [
            base,
            base.saturating_sub(b % 25),
            base.saturating_sub(20 + c % 25),
        ]
    }
}

/// `⌊x⌋` without the library call `f64::floor` is on a baseline x86-64 (no SSE 4.1):
/// the renderer takes two a pixel. Exact for |x| < 2⁶³.
#[inline]
fn floor(x: f64) -> i64 {
    let t = x as i64;
    t - ((x < t as f64) as i64)
}

/// A noise table: Gaussian samples read at random offsets, so per-pixel noise costs a
/// hash and a lookup (it is the renderer's hot loop).
const NOISE_TABLE: usize = 4096; // a power of two: the index wraps by a mask

/// Strides through the noise table: 1, 3, ..., 121 (odd, so each visits all of it).
const STRIDES: usize = 61;
/// Channel bytes (64 pixels) that take the noise from one offset and stride.
const NOISE_RUN: usize = 192;

/// The rasteriser: a lens, the backdrop, and its noise table.
#[derive(Debug, Clone)]
pub struct Renderer {
    lens: Pinhole,
    backdrop: Backdrop,
    /// Per stride `2j + 1`, the table read along it (`noise[(2j + 1) m]` at `m`), the
    /// first [`NOISE_RUN`] again at its end: a run of samples along a stride is a slice,
    /// so adding it to a run of bytes is one vectorised pass.
    strided: Vec<i16>,
}

impl Renderer {
    /// A renderer for images of `lens` over `backdrop`.
    pub fn new(lens: Pinhole, backdrop: Backdrop) -> Result<Renderer> {
        lens.check()?;
        backdrop.check()?;
        let mut noise = Vec::with_capacity(NOISE_TABLE);
        let mut s = mix(backdrop.seed ^ 0x006e_6f69_7365);
        while noise.len() < NOISE_TABLE {
            s = mix(s);
            let u1 = ((s >> 11) as f64 + 1.0) / (1u64 << 53) as f64;
            s = mix(s);
            let u2 = (s >> 11) as f64 / (1u64 << 53) as f64;
            let g = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
            noise.push((g * backdrop.noise).round().clamp(-128.0, 127.0) as i16);
        }
        let len = NOISE_TABLE + NOISE_RUN;
        let mut strided = Vec::with_capacity(STRIDES * len);
        for j in 0..STRIDES {
            let step = 1 + 2 * j;
            strided.extend((0..len).map(|m| noise[(step * m) & (NOISE_TABLE - 1)]));
        }
        Ok(Renderer {
            lens,
            backdrop,
            strided,
        })
    }

    /// The lens.
    pub fn lens(&self) -> &Pinhole {
        &self.lens
    }

    /// Renders what the camera at world pose `camera` sees of `balls` over the backdrop,
    /// into `image` (resized if it must be); `frame` picks the noise of this exposure.
    pub fn render(&self, camera: &Isometry3<f64>, balls: &[Ball], frame: u64, image: &mut Image) {
        self.render_scene(camera, balls, &[], frame, image);
    }

    /// As [`Renderer::render`], with convex solids too: balls and solids far to near (they
    /// do not interpenetrate).
    pub fn render_scene(
        &self,
        camera: &Isometry3<f64>,
        balls: &[Ball],
        solids: &[Solid],
        frame: u64,
        image: &mut Image,
    ) {
        let (w, h) = (self.lens.width, self.lens.height);
        if image.width != w || image.height != h {
            *image = Image::new(w, h);
        }
        self.table(camera, image);
        if solids.is_empty() {
            self.balls(camera, balls, image);
        } else {
            let to_cam = camera.inverse();
            let far = |p: &Point3<f64>| (to_cam * p).coords.norm();
            let mut order: Vec<(f64, Option<&Ball>, Option<&Solid>)> = balls
                .iter()
                .map(|b| (far(&b.centre), Some(b), None))
                .chain(solids.iter().map(|s| {
                    let c = s.vertices.iter().map(|v| v.coords).sum::<Vector3<f64>>()
                        / s.vertices.len().max(1) as f64;
                    (far(&Point3::from(c)), None, Some(s))
                }))
                .collect();
            order.sort_by(|a, b| b.0.total_cmp(&a.0));
            for (_, ball, solid) in order {
                if let Some(b) = ball {
                    self.balls(camera, std::slice::from_ref(b), image);
                }
                if let Some(s) = solid {
                    self.solid(camera, s, image);
                }
            }
        }
        if self.backdrop.noise > 0.0 {
            self.add_noise(frame, image);
        }
    }

    /// A convex solid over the pixels of its vertices' bounding box: a pixel whose ray
    /// enters it (clipped by every face, Cyrus–Beck) takes the colour shaded by the face
    /// it enters through. Not drawn when a vertex is behind the camera.
    fn solid(&self, camera: &Isometry3<f64>, solid: &Solid, image: &mut Image) {
        let l = &self.lens;
        let to_cam = camera.inverse();
        let light = (to_cam.rotation * self.backdrop.light).normalize();
        let (mut u0, mut v0, mut u1, mut v1) = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        for v in &solid.vertices {
            let c = to_cam * v;
            if c.z <= 1e-6 {
                return;
            }
            let (pu, pv) = (l.fx * c.x / c.z + l.cx, l.fy * c.y / c.z + l.cy);
            u0 = u0.min(pu);
            v0 = v0.min(pv);
            u1 = u1.max(pu);
            v1 = v1.max(pv);
        }
        let u0 = (u0 - 1.0).floor().max(0.0);
        let v0 = (v0 - 1.0).floor().max(0.0);
        let u1 = (u1 + 1.0).ceil().min(l.width as f64 - 1.0);
        let v1 = (v1 + 1.0).ceil().min(l.height as f64 - 1.0);
        if !(u1 >= u0 && v1 >= v0) {
            return;
        }
        // The faces in the camera's frame: n_c · x ≤ h_c.
        let planes: Vec<(Vector3<f64>, f64)> = solid
            .planes
            .iter()
            .map(|(n, h)| (to_cam.rotation * n, h - n.dot(&camera.translation.vector)))
            .collect();
        for v in v0 as usize..=v1 as usize {
            let y = (v as f64 - l.cy) / l.fy;
            for u in u0 as usize..=u1 as usize {
                let d = Vector3::new((u as f64 - l.cx) / l.fx, y, 1.0);
                let (mut enter, mut exit) = (0.0f64, f64::INFINITY);
                let mut face = None;
                let mut hit = true;
                for (k, (n, h)) in planes.iter().enumerate() {
                    let nd = n.dot(&d);
                    if nd.abs() < 1e-15 {
                        if *h < 0.0 {
                            hit = false;
                            break;
                        }
                        continue;
                    }
                    let t = h / nd;
                    if nd < 0.0 {
                        if t > enter {
                            enter = t;
                            face = Some(k);
                        }
                    } else if t < exit {
                        exit = t;
                    }
                    if enter > exit {
                        hit = false;
                        break;
                    }
                }
                let Some(k) = face.filter(|_| hit) else {
                    continue;
                };
                let shade = 0.35 + 0.65 * planes[k].0.dot(&light).max(0.0);
                let px = &mut image.pixels[v * l.width as usize + u];
                for (c, albedo) in px.iter_mut().zip(solid.colour) {
                    *c = (albedo as f64 * shade).round().min(255.0) as u8;
                }
            }
        }
    }

    /// The table: each pixel's ray met with the plane, coloured by its block; the sky
    /// (rays that miss it) black.
    fn table(&self, camera: &Isometry3<f64>, image: &mut Image) {
        let l = &self.lens;
        let r = camera.rotation.to_rotation_matrix().into_inner();
        let o = camera.translation.vector;
        let hz = self.backdrop.height - o.z;
        let inv_block = 1.0 / self.backdrop.block;
        // The world ray of pixel (u, v) is d0 + u·du + v·dv.
        let du = r.column(0) / l.fx;
        let dv = r.column(1) / l.fy;
        let d0 = r.column(2) - du * l.cx - dv * l.cy;
        let width = l.width as usize;
        let block = |row: &Vector3<f64>, u: usize| -> Option<(i64, i64)> {
            let d = row + du * u as f64;
            let t = hz / d.z;
            if t.is_nan() || t <= 0.0 {
                return None;
            }
            Some((
                floor((o.x + t * d.x) * inv_block),
                floor((o.y + t * d.y) * inv_block),
            ))
        };
        let mut last = (i64::MIN, i64::MIN, [0u8; 3]);
        let mut colour = |b: Option<(i64, i64)>| match b {
            None => [0; 3],
            Some((i, j)) => {
                if (i, j) != (last.0, last.1) {
                    last = (i, j, block_colour(&self.backdrop, i, j));
                }
                last.2
            }
        };
        // A row of pixels images a line of the plane, along which the block indices are
        // monotone: a span whose ends are in one block is all in it.
        const SPAN: usize = 8;
        for v in 0..l.height as usize {
            let row = d0 + dv * v as f64;
            let out = &mut image.pixels[v * width..(v + 1) * width];
            let mut u = 0;
            while u < width {
                let end = (u + SPAN).min(width) - 1;
                let (a, b) = (block(&row, u), block(&row, end));
                if a.is_some() && a == b {
                    let c = colour(a);
                    out[u..=end].fill(c);
                } else {
                    for (k, px) in out[u..=end].iter_mut().enumerate() {
                        *px = colour(block(&row, u + k));
                    }
                }
                u = end + 1;
            }
        }
    }

    /// The balls, far to near (they do not interpenetrate), each over the pixels of its
    /// bounding square: a pixel whose ray meets the sphere takes its shaded colour.
    fn balls(&self, camera: &Isometry3<f64>, balls: &[Ball], image: &mut Image) {
        let l = &self.lens;
        let to_cam = camera.inverse();
        let light = (to_cam.rotation * self.backdrop.light).normalize();
        let mut order: Vec<(f64, Point3<f64>, &Ball)> = balls
            .iter()
            .map(|b| {
                let c = to_cam * b.centre;
                (c.coords.norm(), c, b)
            })
            .collect();
        order.sort_by(|a, b| b.0.total_cmp(&a.0));
        for (dist, c, ball) in order {
            let r = ball.radius;
            if !(c.z > r && dist > r && r > 0.0) {
                continue;
            }
            // The silhouette lies within the cone of half-angle asin(r/dist); bound it by
            // a square around the projected centre.
            let half = (l.fx.max(l.fy) * r / (dist * dist - r * r).sqrt()) * dist / c.z + 2.0;
            let (pu, pv) = (l.fx * c.x / c.z + l.cx, l.fy * c.y / c.z + l.cy);
            let u0 = (pu - half).floor().max(0.0) as usize;
            let v0 = (pv - half).floor().max(0.0) as usize;
            let u1 = ((pu + half).ceil()).min(l.width as f64 - 1.0);
            let v1 = ((pv + half).ceil()).min(l.height as f64 - 1.0);
            if u1 < 0.0 || v1 < 0.0 {
                continue;
            }
            let (u1, v1) = (u1 as usize, v1 as usize);
            let cc = c.coords.norm_squared() - r * r;
            for v in v0..=v1 {
                let y = (v as f64 - l.cy) / l.fy;
                for u in u0..=u1 {
                    let x = (u as f64 - l.cx) / l.fx;
                    let d = Vector3::new(x, y, 1.0);
                    let b = d.dot(&c.coords);
                    let a = d.norm_squared();
                    let disc = b * b - a * cc;
                    if disc < 0.0 {
                        continue;
                    }
                    let t = (b - disc.sqrt()) / a;
                    let n = (d * t - c.coords) / r;
                    let shade = 0.35 + 0.65 * n.dot(&light).max(0.0);
                    let px = &mut image.pixels[v * l.width as usize + u];
                    for (c, albedo) in px.iter_mut().zip(ball.colour) {
                        *c = (albedo as f64 * shade).round().min(255.0) as u8;
                    }
                }
            }
        }
    }

    /// Noise from the table, a fresh offset and stride every 64 pixels: the channel bytes
    /// of a run take the samples at `k + step`, `k + 2 step`, ... (mod the table), which
    /// are consecutive in the table read along the stride, from `k / step + 1` on.
    fn add_noise(&self, frame: u64, image: &mut Image) {
        let mut s = mix(self.backdrop.seed ^ frame.wrapping_mul(0x2545_f491_4f6c_dd1d));
        let len = NOISE_TABLE + NOISE_RUN;
        for chunk in image.pixels.as_flattened_mut().chunks_mut(NOISE_RUN) {
            s = mix(s);
            let k = s as usize & (NOISE_TABLE - 1);
            let j = (s >> 32) as usize % STRIDES;
            let m = (inverse_mod_table(1 + 2 * j) * k + 1) & (NOISE_TABLE - 1);
            let run = &self.strided[j * len + m..][..chunk.len()];
            for (c, n) in chunk.iter_mut().zip(run) {
                *c = (*c as i16 + n).clamp(0, 255) as u8;
            }
        }
    }
}

/// The inverse of odd `step` modulo the table's size (a power of two), by Newton's
/// iteration on the integers: each step doubles the bits that are right.
fn inverse_mod_table(step: usize) -> usize {
    let mut x = step;
    for _ in 0..5 {
        x = x.wrapping_mul(2usize.wrapping_sub(step.wrapping_mul(x)));
    }
    x & (NOISE_TABLE - 1)
}

/// A colour the tracker looks for: a pixel has it when its chromaticity
/// `(r, g, b)/(r + g + b)` is within `tolerance` of the colour's and it is bright enough.
/// Chromaticity does not change with the shading, so a shaded sphere keeps its colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColourClass {
    /// Chromaticity (r, g) of the colour.
    chroma: [f64; 2],
    /// Largest chromaticity distance accepted.
    tolerance: f64,
    /// Smallest r + g + b accepted (dark pixels have no reliable colour).
    brightness: u16,
}

impl ColourClass {
    /// The class of albedo `colour`, with the default tolerance (0.1) and brightness (90).
    pub fn of(colour: Rgb) -> ColourClass {
        let s = colour.iter().map(|&c| c as f64).sum::<f64>().max(1.0);
        ColourClass {
            chroma: [colour[0] as f64 / s, colour[1] as f64 / s],
            tolerance: 0.1,
            brightness: 90,
        }
    }

    /// Whether pixel `px` has the colour.
    #[inline]
    pub fn has(&self, px: Rgb) -> bool {
        let s = px[0] as u16 + px[1] as u16 + px[2] as u16;
        // No early return for dark pixels: a branch on the pixel would make each sample's
        // load wait on the last one's outcome.
        let bright = s >= self.brightness;
        // |(r, g)/s − chroma| ≤ tolerance, times s.
        let s = s as f64;
        let (r, g) = (
            px[0] as f64 - self.chroma[0] * s,
            px[1] as f64 - self.chroma[1] * s,
        );
        bright & (r * r + g * g <= self.tolerance * self.tolerance * s * s)
    }
}

/// An image read as evidence of the marker's colours: 1 where a pixel has the colour, else
/// 0 (off the image too). A pixel is classified each time it is looked at, without a
/// branch: with no cache to consult, the samples' loads of pixels do not wait on each
/// other, and an image fresh from the camera (out of the processor's caches) costs little
/// more than one read before.
#[derive(Debug, Clone, Copy)]
pub struct ColourMap<'a> {
    image: &'a Image,
    classes: &'a [ColourClass],
}

impl<'a> ColourMap<'a> {
    /// The evidence of `classes` in `image`.
    pub fn new(image: &'a Image, classes: &'a [ColourClass]) -> ColourMap<'a> {
        ColourMap { image, classes }
    }
}

impl super::tracking::EvidenceMap for ColourMap<'_> {
    #[inline]
    fn evidence(&self, colour: usize, u: i64, v: i64) -> f64 {
        let (w, h) = (self.image.width as i64, self.image.height as i64);
        if u < 0 || v < 0 || u >= w || v >= h || colour >= self.classes.len() {
            return 0.0;
        }
        if self.classes[colour].has(self.image.pixels[(v * w + u) as usize]) {
            1.0
        } else {
            0.0
        }
    }

    fn score(&self, colour: usize, pixels: &[(i64, i64, bool)]) -> f64 {
        let Some(class) = self.classes.get(colour) else {
            return 0.0;
        };
        let (w, h) = (self.image.width as i64, self.image.height as i64);
        let mut sum = 0i64;
        for &(u, v, inside) in pixels {
            if u < 0 || v < 0 || u >= w || v >= h {
                continue;
            }
            let has = class.has(self.image.pixels[(v * w + u) as usize]);
            sum += has as i64 * (2 * inside as i64 - 1);
        }
        sum as f64
    }
}

#[cfg(test)]
mod tests {
    use super::super::tracking::EvidenceMap;
    use super::*;

    fn lens() -> Pinhole {
        Pinhole {
            fx: 600.0,
            fy: 600.0,
            cx: 320.0,
            cy: 240.0,
            width: 640,
            height: 480,
        }
    }

    /// A camera 0.545 m above a ball, looking down: the ball's silhouette is the disc of
    /// the cone tangent to it, radius f·r/√(d² − r²), centred on the principal point; its
    /// colour class holds over the whole disc (shading kept its chromaticity) and nowhere
    /// off it; the noise has the stated spread.
    #[test]
    fn a_ball_seen_from_above_is_its_tangent_cone_disc() {
        let backdrop = Backdrop {
            noise: 0.0,
            distractors: 0.0,
            ..Backdrop::default()
        };
        let r = Renderer::new(lens(), backdrop.clone()).unwrap();
        let down =
            nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let camera = Isometry3::from_parts(nalgebra::Translation3::new(0.0, 0.0, 0.545), down);
        let red = [220, 30, 30];
        let ball = Ball {
            centre: Point3::origin(),
            radius: 0.02,
            colour: red,
        };
        let mut image = Image::new(1, 1);
        r.render(&camera, &[ball], 0, &mut image);
        let radius = 600.0 * 0.02 / (0.545f64.powi(2) - 0.02f64.powi(2)).sqrt();
        let classes = [ColourClass::of(red)];
        let map = ColourMap::new(&image, &classes);
        let mut inside = 0;
        for v in 200..280i64 {
            for u in 280..360i64 {
                let d = (((u - 320).pow(2) + (v - 240).pow(2)) as f64).sqrt();
                let e = map.evidence(0, u, v);
                if d < radius - 0.75 {
                    assert_eq!(e, 1.0, "({u}, {v}) at {d} px");
                    inside += 1;
                } else if d > radius + 0.75 {
                    assert_eq!(e, 0.0, "({u}, {v}) at {d} px");
                }
            }
        }
        // π (22.03 − 0.75)² pixels, to within the ring's rounding.
        let expect = std::f64::consts::PI * (radius - 0.75).powi(2);
        assert!(
            (inside as f64 - expect).abs() < 0.03 * expect,
            "{inside} vs {expect}"
        );
        // The brightest pixel faces the light; the rim is at the ambient level.
        let centre = image.get(320, 240).unwrap();
        let n = Vector3::new(0.0, 0.0, 1.0);
        let shade = 0.35 + 0.65 * n.dot(&backdrop.light.normalize());
        assert_eq!(centre[0], (220.0 * shade).round() as u8);

        // With noise: the spread of a flat region is the stated σ.
        let noisy = Backdrop {
            noise: 6.0,
            distractors: 0.0,
            ..Backdrop::default()
        };
        let rn = Renderer::new(lens(), noisy).unwrap();
        let mut with = Image::new(1, 1);
        rn.render(&camera, &[ball], 3, &mut with);
        let diffs: Vec<f64> = image
            .pixels
            .iter()
            .zip(&with.pixels)
            .filter(|(a, _)| a.iter().all(|&c| c > 30 && c < 225))
            .flat_map(|(a, b)| (0..3).map(move |k| b[k] as f64 - a[k] as f64))
            .collect();
        let mean = diffs.iter().sum::<f64>() / diffs.len() as f64;
        let sd =
            (diffs.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / diffs.len() as f64).sqrt();
        assert!(mean.abs() < 0.2 && (sd - 6.0).abs() < 0.3, "{mean} {sd}");
        // Another frame, other noise; the same frame, the same image.
        let mut again = Image::new(1, 1);
        rn.render(&camera, &[ball], 3, &mut again);
        assert_eq!(again, with);
        rn.render(&camera, &[ball], 4, &mut again);
        assert_ne!(again, with);
    }

    /// The table is fixed in the world: a point of it keeps its block's colour when the
    /// camera moves, and the block pattern has the stated share of distractors.
    /// A map's batched score is the sum of its evidence, in less out, off the image and
    /// an unknown colour included.
    #[test]
    fn the_batched_score_is_the_sum_of_the_evidence() {
        let renderer = Renderer::new(lens(), Backdrop::default()).unwrap();
        let down = nalgebra::UnitQuaternion::from_axis_angle(
            &nalgebra::Vector3::x_axis(),
            std::f64::consts::PI,
        );
        let cam = Isometry3::from_parts(nalgebra::Translation3::new(0.0, 0.0, 0.545), down);
        let ball = Ball {
            centre: nalgebra::Point3::new(0.0, 0.0, 0.02),
            radius: 0.02,
            colour: [220, 30, 30],
        };
        let mut image = Image::new(1, 1);
        renderer.render(&cam, &[ball], 0, &mut image);
        let classes = [
            ColourClass::of([220, 30, 30]),
            ColourClass::of([30, 200, 40]),
        ];
        let map = ColourMap::new(&image, &classes);
        let pixels: Vec<(i64, i64, bool)> = (0..3000)
            .map(|k| {
                let u = 250 + (k * 37) % 150 - 20;
                let v = 170 + (k * 53) % 140 - 10;
                (if k % 97 == 0 { -3 } else { u }, v, k % 3 != 0)
            })
            .collect();
        for colour in 0..3 {
            let by_one: f64 = pixels
                .iter()
                .map(|&(u, v, inside)| {
                    let e = map.evidence(colour, u, v);
                    if inside {
                        e
                    } else {
                        -e
                    }
                })
                .sum();
            assert_eq!(map.score(colour, &pixels), by_one);
            if colour == 0 {
                assert!(
                    by_one.abs() > 30.0,
                    "the ball is among the pixels: {by_one}"
                );
            }
        }
    }

    /// The noise added run by run along the strided tables is, byte for byte, the table
    /// read with a stride per 64 pixels; and every stride's inverse is one.
    #[test]
    fn strided_noise_is_the_stride_walk() {
        for step in (1..=121).step_by(2) {
            assert_eq!(
                (inverse_mod_table(step) * step) & (NOISE_TABLE - 1),
                1,
                "{step}"
            );
        }
        let backdrop = Backdrop::default();
        let r = Renderer::new(lens(), backdrop.clone()).unwrap();
        let noise = &r.strided[..NOISE_TABLE];
        let mut image = Image::new(640, 480);
        for (i, px) in image.pixels.iter_mut().enumerate() {
            *px = [(i % 251) as u8, (i % 253) as u8, (i % 7 * 40) as u8];
        }
        let mut walked = image.clone();
        let frame = 17;
        r.add_noise(frame, &mut image);
        // The walk as it was first written.
        let mut s = mix(backdrop.seed ^ frame.wrapping_mul(0x2545_f491_4f6c_dd1d));
        for chunk in walked.pixels.chunks_mut(64) {
            s = mix(s);
            let mut k = s as usize & (NOISE_TABLE - 1);
            let step = 1 + ((s >> 32) as usize % 61) * 2;
            for px in chunk {
                for c in px.iter_mut() {
                    k = (k + step) & (NOISE_TABLE - 1);
                    *c = (*c as i16 + noise[k]).clamp(0, 255) as u8;
                }
            }
        }
        assert!(image == walked);
    }

    #[test]
    fn the_clutter_is_fixed_in_the_world() {
        let backdrop = Backdrop {
            noise: 0.0,
            ..Backdrop::default()
        };
        let r = Renderer::new(lens(), backdrop.clone()).unwrap();
        let down =
            nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let p = Point3::new(0.013, -0.027, backdrop.height);
        let mut image = Image::new(1, 1);
        let want = block_colour(
            &backdrop,
            (p.x / 0.04f64).floor() as i64,
            (p.y / 0.04f64).floor() as i64,
        );
        for x in [0.0, 0.05, -0.1] {
            let camera = Isometry3::from_parts(nalgebra::Translation3::new(x, 0.02, 0.5), down);
            r.render(&camera, &[], 0, &mut image);
            let px = super::super::camera::project_world(&camera, &lens(), &p).unwrap();
            assert_eq!(
                image.get(px.x.round() as i64, px.y.round() as i64),
                Some(want)
            );
        }
        let n = 20_000;
        let saturated = (0..n)
            .filter(|&i| {
                let c = block_colour(&backdrop, i % 141, i / 141);
                let (mx, mn) = (*c.iter().max().unwrap(), *c.iter().min().unwrap());
                mx >= 200 && mn < 50
            })
            .count();
        assert!(
            (saturated as f64 / n as f64 - 0.1).abs() < 0.01,
            "{saturated}"
        );
        assert!(Renderer::new(
            lens(),
            Backdrop {
                block: 0.0,
                ..Backdrop::default()
            }
        )
        .is_err());
        assert!(Renderer::new(
            lens(),
            Backdrop {
                distractors: 2.0,
                ..Backdrop::default()
            }
        )
        .is_err());
    }
}
