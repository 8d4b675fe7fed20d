//! The 1-step GA pose tracker (after Minami's group, *1-step GA* model-based tracking):
//! a population of candidate marker poses in the world frame, evolved by exactly one
//! generation per stereo frame and carried to the next, its best individual the pose
//! estimate of the frame. The estimate converges over frames and then tracks; the
//! tracker's own dynamics (a frame's delay and the steps a generation can take) are part
//! of the closed loop.
//!
//! Genes are `(x, y, z, ε1, ε2, ε3)`: the position and the vector part of the unit
//! quaternion (scalar part `√(1 − |ε|²)`, so turns up to π), each within a range around
//! the first guess. Two encodings, compared by measurement in the book's chapter on pose
//! tracking:
//!
//! - [`Encoding::Binary`]: 12-bit genes (the original scheme): single-point crossover of
//!   the 72-bit chromosome, per-bit flips, and a flip of one low-order bit per gene as
//!   the local move.
//! - [`Encoding::Real`]: real genes, uniform crossover, and Gaussian steps whose scale is
//!   drawn log-uniformly over two decades every time: most steps refine, a few are large
//!   enough to find the target again after it was lost.
//!
//! What holds lock, in both: elites kept and re-evaluated on every frame (the image
//! changed); a share of every generation bred from the elites by local steps alone (the
//! target moved a little since the last frame); the rest by selection from the better half
//! and crossover (diversity). Everything random comes from the tracker's seeded RNG, so a
//! run replays exactly.

use super::tracking::{fitness, MarkerModel, View};
use crate::{Error, Result};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// How the genes are coded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// 12 bits a gene, as in the original scheme.
    Binary,
    /// A real number a gene.
    Real,
}

/// The tracker's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerOptions {
    /// Individuals (≥ 4).
    pub population: usize,
    /// Individuals kept unchanged each generation (≥ 1, < population).
    pub elites: usize,
    /// The gene coding.
    pub encoding: Encoding,
    /// Mutation rate: binary, the per-bit flip probability; real, the probability a gene of
    /// a crossed child takes a step.
    pub mutation: f64,
    /// Share of each generation bred from the elites by local steps alone, in [0, 1].
    pub local: f64,
    /// Half-width of the position genes' range (m), around [`TrackerOptions::centre`].
    /// Binary genes cannot leave it; real genes are not bounded in position.
    pub position_range: f64,
    /// Centre of the position range (world, m); the first guess's position when `None`.
    pub centre: Option<[f64; 3]>,
    /// Half-width of the ε genes' range around the first guess's.
    pub rotation_range: f64,
    /// The smallest and largest position step of the real coding (m); ε steps are these
    /// over [`TrackerOptions::step_length`].
    pub steps: (f64, f64),
    /// The length that turns a position step into an ε step (m): about the marker's size.
    pub step_length: f64,
    /// Whether the population is moved, before each frame, by the target's velocity
    /// estimated from the best individuals (a constant-velocity prediction), so a
    /// generation corrects only what the target's speed changed.
    pub predict: bool,
    /// How many of the best individuals the estimate averages (1: the best alone).
    /// Neighbouring poses of equal fitness (a plateau of the weakly seen tilt and depth)
    /// take turns at the top from frame to frame; their mean does not jump.
    pub average: usize,
    /// The best fitness under which the target counts as lost: the next generation's
    /// steps then reach across the whole position range, and the prediction stops.
    pub lost: f64,
    /// The RNG seed.
    pub seed: u64,
}

impl Default for TrackerOptions {
    fn default() -> Self {
        TrackerOptions {
            population: 100,
            elites: 6,
            encoding: Encoding::Real,
            mutation: 0.3,
            local: 0.8,
            position_range: 0.25,
            centre: None,
            rotation_range: 0.5,
            steps: (0.0005, 0.05),
            step_length: 0.5,
            predict: true,
            average: 6,
            lost: 0.3,
            seed: 1,
        }
    }
}

impl TrackerOptions {
    /// The default options of `encoding` (binary: per-bit flips 0.005).
    pub fn with_encoding(encoding: Encoding) -> TrackerOptions {
        TrackerOptions {
            encoding,
            mutation: match encoding {
                Encoding::Binary => 0.005,
                Encoding::Real => 0.3,
            },
            ..TrackerOptions::default()
        }
    }

    /// Fails on a population under 4, elites not in `1..population`, a rate or share
    /// outside [0, 1], a range or step that is not positive and finite, or steps out of
    /// order.
    pub fn check(&self) -> Result<()> {
        let bad = |what: String| Err(Error::Invalid(format!("pose tracker: {what}")));
        if self.population < 4 || self.population > 100_000 {
            return bad(format!(
                "population must be in 4..=100000, got {}",
                self.population
            ));
        }
        if self.elites == 0 || self.elites >= self.population {
            return bad(format!(
                "elites must be in 1..{}, got {}",
                self.population, self.elites
            ));
        }
        for (name, v) in [
            ("mutation", self.mutation),
            ("local", self.local),
            ("lost", self.lost),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(format!("{name} must be in [0, 1], got {v}"));
            }
        }
        for (name, v) in [
            ("position_range", self.position_range),
            ("rotation_range", self.rotation_range),
            ("step_length", self.step_length),
            ("smallest step", self.steps.0),
            ("largest step", self.steps.1),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} must be positive, got {v}"));
            }
        }
        if self.average == 0 || self.average > self.population {
            return bad(format!(
                "average must be in 1..={}, got {}",
                self.population, self.average
            ));
        }
        if self.rotation_range > 1.0 {
            return bad(format!(
                "rotation_range must be at most 1, got {}",
                self.rotation_range
            ));
        }
        if self.steps.0 > self.steps.1 {
            return bad(format!(
                "steps must be (smallest, largest), got {:?}",
                self.steps
            ));
        }
        Ok(())
    }
}

/// A frame's estimate: the best individual's pose and its fitness.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The marker's world pose.
    pub pose: Isometry3<f64>,
    /// Its fitness on this frame (1 at best on a noise-free image).
    pub fitness: f64,
}

/// Largest code of a 12-bit gene.
const CODE_MAX: u16 = 4095;

/// The tracker: the population and its fitness on the last frame.
#[derive(Debug, Clone)]
pub struct PoseTracker {
    model: MarkerModel,
    options: TrackerOptions,
    /// Range centre and half-widths of the six genes.
    centre: [f64; 6],
    half: [f64; 6],
    /// The genomes in [-1, 1]⁶ (binary: decoded codes), best first after each step.
    genomes: Vec<[f64; 6]>,
    codes: Vec<[u16; 6]>,
    scores: Vec<f64>,
    order: Vec<usize>,
    next: Vec<[f64; 6]>,
    next_codes: Vec<[u16; 6]>,
    rng: ChaCha8Rng,
    frames: u64,
    /// The last best genome and the smoothed velocity (range units a frame).
    last_best: Option<[f64; 6]>,
    velocity: [f64; 6],
    /// Whether the last frame's best fitness was under [`TrackerOptions::lost`].
    lost: bool,
}

impl PoseTracker {
    /// A tracker of `model` starting around `guess` (world frame): the guess itself and
    /// the rest of the population a step of the mixture away from it.
    pub fn new(
        model: MarkerModel,
        options: TrackerOptions,
        guess: &Isometry3<f64>,
    ) -> Result<Self> {
        options.check()?;
        if model.samples.is_empty() {
            return Err(Error::Invalid(
                "pose tracker: the marker has no sample points".into(),
            ));
        }
        let g = genes_of(guess);
        let mut centre = g;
        if let Some(c) = options.centre {
            if !c.iter().all(|v| v.is_finite()) {
                return Err(Error::Invalid("pose tracker: centre must be finite".into()));
            }
            centre[..3].copy_from_slice(&c);
        }
        let (p, r) = (options.position_range, options.rotation_range);
        let half = [p, p, p, r, r, r];
        let mut t = PoseTracker {
            model,
            rng: ChaCha8Rng::seed_from_u64(options.seed),
            centre,
            half,
            genomes: Vec::new(),
            codes: Vec::new(),
            scores: vec![0.0; options.population],
            order: (0..options.population).collect(),
            next: Vec::with_capacity(options.population),
            next_codes: Vec::with_capacity(options.population),
            options,
            frames: 0,
            last_best: None,
            velocity: [0.0; 6],
            lost: false,
        };
        let n = t.options.population;
        let start: [f64; 6] = std::array::from_fn(|i| (g[i] - centre[i]) / half[i]);
        for i in 0..n {
            let mut x = start;
            if i > 0 {
                t.local_step(&mut x);
            }
            let code = t.encode(&x);
            if t.options.encoding == Encoding::Binary {
                x = t.decode(&code);
            }
            t.genomes.push(x);
            t.codes.push(code);
        }
        Ok(t)
    }

    /// The options.
    pub fn options(&self) -> &TrackerOptions {
        &self.options
    }

    /// Frames seen.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// One generation on the newest frame: every individual (elites too) scored on
    /// `views`, the best reported, the next generation bred from this one.
    pub fn step(&mut self, views: &[View<'_>]) -> Estimate {
        for (s, x) in self.scores.iter_mut().zip(&self.genomes) {
            *s = fitness(&self.model, &pose_of(&self.centre, &self.half, x), views);
        }
        let scores = &self.scores;
        self.order
            .sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
        let best = self.order[0];
        let estimate = Estimate {
            pose: self.mean_pose(),
            fitness: self.scores[best],
        };
        let b = self.genomes[best];
        self.lost = estimate.fitness < self.options.lost;
        self.breed();
        if self.options.predict {
            self.predict(&b);
        }
        if self.lost {
            self.immigrants(views, &b);
        }
        self.frames += 1;
        estimate
    }

    /// While lost, a fifth of the next generation (its last individuals) is replaced by
    /// immigrants seeded from the images: pixels of the largest sphere's colour (of a
    /// marker of solids only, the largest solid's) picked at
    /// random in the first view, each taken along its ray to the first depth where the
    /// second view has the colour too, the part's centre put there at the best's
    /// orientation. Clutter of that colour seeds some too; the fitness sorts them out. A
    /// search that only widens around a lock on clutter almost never finds the target
    /// again: it can be anywhere in the images.
    fn immigrants(&mut self, views: &[View<'_>], best: &[f64; 6]) {
        let (Some(a), Some(b)) = (views.first(), views.get(1)) else {
            return;
        };
        // The biggest sphere; a marker of solids only, its biggest solid.
        let biggest_solid = || {
            self.model
                .solids
                .iter()
                .map(|s| {
                    let c = s.centre();
                    let r = s
                        .vertices
                        .iter()
                        .map(|v| (v - c).norm())
                        .fold(0.0, f64::max);
                    super::tracking::MarkerSphere {
                        centre: c,
                        radius: r,
                        colour: s.colour,
                    }
                })
                .max_by(|x, y| x.radius.total_cmp(&y.radius))
        };
        let Some(part) = self
            .model
            .parts
            .iter()
            .max_by(|x, y| x.radius.total_cmp(&y.radius))
            .copied()
            .or_else(biggest_solid)
        else {
            return;
        };
        let n = self.genomes.len();
        let wanted = (n / 5).max(1);
        let pose = pose_of(&self.centre, &self.half, best);
        let (la, lb) = (a.lens, b.lens);
        let mut placed = 0;
        for _ in 0..4000 {
            if placed == wanted {
                break;
            }
            let u = self.rng.random_range(0..la.width) as i64;
            let v = self.rng.random_range(0..la.height) as i64;
            if a.map.evidence(part.colour, u, v) <= 0.0 {
                continue;
            }
            let dir = a.pose.rotation
                * nalgebra::Vector3::new(
                    (u as f64 - la.cx) / la.fx,
                    (v as f64 - la.cy) / la.fy,
                    1.0,
                );
            let origin = a.pose.translation.vector;
            // Depths (along the optical axis) from 5 cm to 3 m, 2 mm apart.
            let mut z = 0.05;
            while z < 3.0 {
                let p = nalgebra::Point3::from(origin + dir * z);
                if let Some(px) = super::camera::project_world(&b.pose, &lb, &p) {
                    let (ub, vb) = (px.x.round() as i64, px.y.round() as i64);
                    if b.map.evidence(part.colour, ub, vb) > 0.0 {
                        let centre = p.coords - pose.rotation * part.centre;
                        let slot = n - 1 - placed;
                        let mut g = genes_of(&pose);
                        g[..3].copy_from_slice(centre.as_slice());
                        let x: [f64; 6] =
                            std::array::from_fn(|i| (g[i] - self.centre[i]) / self.half[i]);
                        self.genomes[slot] = x;
                        if self.options.encoding == Encoding::Binary {
                            self.codes[slot] = self.encode(&x);
                            self.genomes[slot] = self.decode(&self.codes[slot]);
                        }
                        placed += 1;
                        break;
                    }
                }
                z += 0.002;
            }
        }
    }

    /// The best individual of the last frame (the guess before the first).
    pub fn best(&self) -> Isometry3<f64> {
        // Elites lead the next generation, the best first; the guess leads the first.
        pose_of(&self.centre, &self.half, &self.genomes[0])
    }

    fn breed(&mut self) {
        let n = self.options.population;
        let elites = self.options.elites;
        let local = ((n - elites) as f64 * self.options.local).round() as usize;
        let half = (n / 2).max(2);
        self.next.clear();
        self.next_codes.clear();
        for &i in &self.order[..elites] {
            self.next.push(self.genomes[i]);
            self.next_codes.push(self.codes[i]);
        }
        for k in 0..n - elites {
            let (mut x, mut c);
            if k < local {
                let e = self.order[self.rng.random_range(0..elites)];
                x = self.genomes[e];
                c = self.codes[e];
                match self.options.encoding {
                    Encoding::Real => self.local_step(&mut x),
                    Encoding::Binary => self.low_bit_flips(&mut c, 1.0),
                }
            } else {
                let a = self.tournament(half);
                let b = self.tournament(half);
                match self.options.encoding {
                    Encoding::Real => {
                        x = self.genomes[a];
                        for (g, gb) in x.iter_mut().zip(&self.genomes[b]) {
                            if self.rng.random_bool(0.5) {
                                *g = *gb;
                            }
                        }
                        for (g, v) in x.iter_mut().enumerate() {
                            if self.rng.random::<f64>() < self.options.mutation {
                                let s = self.step_scale(g);
                                *v += s * normal(&mut self.rng);
                            }
                        }
                        c = [0; 6];
                    }
                    Encoding::Binary => {
                        c = single_point(&self.codes[a], &self.codes[b], &mut self.rng);
                        let p = self.options.mutation;
                        for g in c.iter_mut() {
                            for bit in 0..12 {
                                if self.rng.random::<f64>() < p {
                                    *g ^= 1 << bit;
                                }
                            }
                        }
                        self.low_bit_flips(&mut c, 0.3);
                        x = [0.0; 6];
                    }
                }
            }
            match self.options.encoding {
                Encoding::Real => {
                    clamp_real(&mut x);
                    c = [0; 6];
                }
                Encoding::Binary => x = self.decode(&c),
            }
            self.next.push(x);
            self.next_codes.push(c);
        }
        std::mem::swap(&mut self.genomes, &mut self.next);
        std::mem::swap(&mut self.codes, &mut self.next_codes);
    }

    /// Moves the new generation by the velocity the best individuals show: the change of
    /// the best from the last frame, smoothed (half of it new each frame) and capped at a
    /// tenth of the range a frame, so one wrong best does not fling the population.
    fn predict(&mut self, best: &[f64; 6]) {
        if self.lost {
            // What the best does while the target is not seen says nothing of its speed.
            self.velocity = [0.0; 6];
            self.last_best = None;
            return;
        }
        if let Some(last) = self.last_best {
            for g in 0..6 {
                let d = (best[g] - last[g]).clamp(-0.1, 0.1);
                self.velocity[g] = 0.5 * self.velocity[g] + 0.5 * d;
            }
        }
        self.last_best = Some(*best);
        if self.options.encoding == Encoding::Binary {
            let v = self.velocity;
            for c in self.codes.iter_mut() {
                for g in 0..6 {
                    let k = c[g] as f64 + v[g] * 0.5 * CODE_MAX as f64;
                    c[g] = k.round().clamp(0.0, CODE_MAX as f64) as u16;
                }
            }
            for i in 0..self.genomes.len() {
                self.genomes[i] = self.decode(&self.codes[i]);
            }
        } else {
            for x in self.genomes.iter_mut() {
                for (g, v) in x.iter_mut().zip(&self.velocity) {
                    *g += v;
                }
                clamp_real(x);
            }
        }
        if let Some(last) = self.last_best.as_mut() {
            // The best, moved too, is what the next frame's best is compared with.
            for (g, v) in last.iter_mut().zip(&self.velocity) {
                *g += v;
            }
        }
    }

    /// The mean pose of the best [`TrackerOptions::average`] individuals (quaternions on
    /// the best one's side).
    fn mean_pose(&self) -> Isometry3<f64> {
        let k = self.options.average.min(self.order.len());
        let first = pose_of(&self.centre, &self.half, &self.genomes[self.order[0]]);
        if k <= 1 {
            return first;
        }
        let q0 = *first.rotation.quaternion();
        let (mut t, mut q) = (
            nalgebra::Vector3::zeros(),
            Quaternion::new(0.0, 0.0, 0.0, 0.0),
        );
        for &i in &self.order[..k] {
            let p = pose_of(&self.centre, &self.half, &self.genomes[i]);
            t += p.translation.vector;
            let qi = *p.rotation.quaternion();
            q += if qi.dot(&q0) < 0.0 { -qi } else { qi };
        }
        Isometry3::from_parts(
            Translation3::from(t / k as f64),
            UnitQuaternion::from_quaternion(q),
        )
    }

    /// A 2-way tournament among the better `half`.
    fn tournament(&mut self, half: usize) -> usize {
        let a = self.order[self.rng.random_range(0..half)];
        let b = self.order[self.rng.random_range(0..half)];
        if self.scores[a] >= self.scores[b] {
            a
        } else {
            b
        }
    }

    /// A step of gene `g` (in range units): log-uniform between the smallest and largest.
    fn step_scale(&mut self, g: usize) -> f64 {
        let (lo, hi) = self.step_range();
        let s = lo * (hi / lo).powf(self.rng.random::<f64>());
        self.gene_step(g, s)
    }

    /// Position step `s` for gene `g`, in range units: ε steps are `s` over the step
    /// length, and never longer than the largest step makes them (a search for a lost
    /// target widens in position; its orientation changed no faster than before).
    fn gene_step(&self, g: usize, s: f64) -> f64 {
        if g < 3 {
            s / self.half[g]
        } else {
            s.min(self.options.steps.1) / self.options.step_length / self.half[g]
        }
    }

    /// The smallest and largest step: while lost, the largest is the whole position
    /// range, so that the generation searches where the target may have gone.
    fn step_range(&self) -> (f64, f64) {
        let (lo, hi) = self.options.steps;
        if self.lost {
            (lo, hi.max(self.options.position_range))
        } else {
            (lo, hi)
        }
    }

    /// A Gaussian step at one scale of the mixture (the same for all, so a step is either
    /// small or large as a whole) on a random half of the genes, at least one: moves along
    /// a few genes at a time climb the fitness's narrow ridges (depth with tilt) that a
    /// step in all six at once keeps falling off.
    fn local_step(&mut self, x: &mut [f64; 6]) {
        let u: f64 = self.rng.random();
        let (lo, hi) = self.step_range();
        let s = lo * (hi / lo).powf(u);
        let forced = self.rng.random_range(0..6usize);
        for (g, v) in x.iter_mut().enumerate() {
            if g != forced && self.rng.random_bool(0.5) {
                continue;
            }
            let sg = self.gene_step(g, s);
            *v += sg * normal(&mut self.rng);
        }
        if self.options.encoding == Encoding::Real {
            clamp_real(x);
        }
    }

    /// With probability `p` per gene, a flip of one of its 8 low-order bits.
    fn low_bit_flips(&mut self, c: &mut [u16; 6], p: f64) {
        for g in c.iter_mut() {
            if p >= 1.0 || self.rng.random::<f64>() < p {
                *g ^= 1 << self.rng.random_range(0..8u32);
            }
        }
    }

    fn encode(&self, x: &[f64; 6]) -> [u16; 6] {
        x.map(|v| (((v + 1.0) * 0.5 * CODE_MAX as f64).round()).clamp(0.0, CODE_MAX as f64) as u16)
    }

    fn decode(&self, c: &[u16; 6]) -> [f64; 6] {
        c.map(|k| k.min(CODE_MAX) as f64 / CODE_MAX as f64 * 2.0 - 1.0)
    }
}

/// Real genes: ε within its range, position free.
fn clamp_real(x: &mut [f64; 6]) {
    for g in x[3..].iter_mut() {
        *g = g.clamp(-1.0, 1.0);
    }
}

/// Single-point crossover of two 72-bit chromosomes (gene 0's high bit first).
fn single_point<R: Rng + ?Sized>(a: &[u16; 6], b: &[u16; 6], rng: &mut R) -> [u16; 6] {
    let cut = rng.random_range(1..72usize);
    let mut c = [0u16; 6];
    for g in 0..6 {
        let (start, end) = (g * 12, g * 12 + 12);
        c[g] = if end <= cut {
            a[g]
        } else if start >= cut {
            b[g]
        } else {
            // The first (cut − start) bits, from the high end, are a's.
            let keep = (cut - start) as u32;
            let mask_a = (((1u32 << keep) - 1) << (12 - keep)) as u16;
            (a[g] & mask_a) | (b[g] & !mask_a & 0x0fff)
        };
    }
    c
}

/// A standard normal sample (Box–Muller, one of the pair).
fn normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The genes of a pose: position and ε (the quaternion with η ≥ 0).
pub fn genes_of(pose: &Isometry3<f64>) -> [f64; 6] {
    let t = pose.translation.vector;
    let q = pose.rotation.quaternion();
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [t.x, t.y, t.z, s * q.i, s * q.j, s * q.k]
}

/// The pose of genes in range units: `centre + half·x`, ε clamped to the unit ball.
fn pose_of(centre: &[f64; 6], half: &[f64; 6], x: &[f64; 6]) -> Isometry3<f64> {
    let g: [f64; 6] = std::array::from_fn(|i| centre[i] + half[i] * x[i]);
    pose_from_genes(&g)
}

/// The pose of genes `(x, y, z, ε1, ε2, ε3)`; ε beyond the unit ball is scaled onto it.
pub fn pose_from_genes(g: &[f64; 6]) -> Isometry3<f64> {
    let mut e = nalgebra::Vector3::new(g[3], g[4], g[5]);
    let n2 = e.norm_squared();
    if n2 > 1.0 {
        e /= n2.sqrt();
    }
    let w = (1.0 - e.norm_squared()).max(0.0).sqrt();
    Isometry3::from_parts(
        Translation3::new(g[0], g[1], g[2]),
        UnitQuaternion::new_unchecked(Quaternion::new(w, e.x, e.y, e.z)),
    )
}
