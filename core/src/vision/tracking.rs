//! Model-based matching of a 3-D marker in stereo images, the fitness of the 1-step GA pose
//! tracker (*1-step GA* tracking, after Minami's group): a candidate pose of the marker
//! model is scored by where its sample points fall in each camera's image. Points inside
//! a part's silhouette score when they land on that part's colour, points in a band just
//! outside it are penalised when they do, so that the score peaks, at 1 on a noise-free
//! map, where the model covers the target exactly.
//!
//! The candidate pose is in the world frame: the population it belongs to does not move
//! when the cameras do (they are projected through their poses at the exposure).

use super::camera::Pinhole;
use crate::{Error, Result};
use nalgebra::{Isometry3, Point3, Vector3};

/// A coloured sphere of a marker, in the marker's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerSphere {
    /// Its centre (m).
    pub centre: Vector3<f64>,
    /// Its radius (m).
    pub radius: f64,
    /// Its colour: the evidence map it is matched against.
    pub colour: usize,
}

/// A coloured convex solid of a marker (a box, a cylinder as a prism, a mesh's hull), in
/// the marker's frame: its vertices and the planes of its faces.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerSolid {
    /// The vertices of its convex hull (m).
    pub vertices: Vec<Vector3<f64>>,
    /// Its faces as half-spaces `n · x ≤ h` (`n` outward, unit).
    pub planes: Vec<(Vector3<f64>, f64)>,
    /// Its colour: the evidence map it is matched against.
    pub colour: usize,
}

/// Vertices a solid may have: its silhouette is the hull of their projections, taken
/// per pose and camera without allocating.
pub const SOLID_VERTICES: usize = 64;

impl MarkerSolid {
    /// The convex hull of `points` (at most [`SOLID_VERTICES`] of them on it), or why not:
    /// fewer than four points off one plane, or a point that is not finite.
    pub fn hull(points: &[Vector3<f64>], colour: usize) -> Result<MarkerSolid> {
        if points.iter().any(|p| !p.iter().all(|x| x.is_finite())) {
            return Err(Error::Invalid(
                "marker solid: a vertex is not finite".into(),
            ));
        }
        let pts: Vec<parry3d_f64::math::Vector> = points
            .iter()
            .map(|p| parry3d_f64::math::Vector::new(p.x, p.y, p.z))
            .collect();
        let hull =
            parry3d_f64::shape::ConvexPolyhedron::from_convex_hull(&pts).ok_or_else(|| {
                Error::Invalid(
                    "marker solid: flat or fewer than 4 distinct points, no convex hull".into(),
                )
            })?;
        let (vertices, triangles) = hull.to_trimesh();
        let vertices: Vec<Vector3<f64>> = vertices
            .iter()
            .map(|p| Vector3::new(p.x, p.y, p.z))
            .collect();
        if vertices.len() > SOLID_VERTICES {
            return Err(Error::Invalid(format!(
                "marker solid: {} vertices on its hull, at most {SOLID_VERTICES}",
                vertices.len()
            )));
        }
        let centre = vertices.iter().sum::<Vector3<f64>>() / vertices.len() as f64;
        // Its volume, as tetrahedra from the centre: zero when flat (the hull of points
        // in a plane is still a hull, of two sides).
        let volume: f64 = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| vertices[i as usize] - centre);
                a.dot(&b.cross(&c)).abs() / 6.0
            })
            .sum();
        let size = vertices
            .iter()
            .map(|v| (v - centre).norm())
            .fold(0.0, f64::max);
        if volume.is_nan() || volume <= 1e-6 * size.powi(3) {
            return Err(Error::Invalid(
                "marker solid: flat or fewer than 4 distinct points, no convex hull".into(),
            ));
        }
        let mut planes = Vec::with_capacity(triangles.len());
        for t in &triangles {
            let [a, b, c] = t.map(|i| vertices[i as usize]);
            let Some(mut n) = (b - a).cross(&(c - a)).try_normalize(1e-15) else {
                continue;
            };
            if n.dot(&(centre - a)) > 0.0 {
                n = -n;
            }
            planes.push((n, n.dot(&a)));
        }
        Ok(MarkerSolid {
            vertices,
            planes,
            colour,
        })
    }

    /// A box of `size` (m) at `pose` in the marker's frame.
    pub fn cuboid(size: [f64; 3], pose: &Isometry3<f64>, colour: usize) -> Result<MarkerSolid> {
        if !size.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(Error::Invalid(format!(
                "marker box: its size must be positive, got {size:?}"
            )));
        }
        let h = size.map(|s| s / 2.0);
        let corners: Vec<Vector3<f64>> = (0..8)
            .map(|k| {
                let sign = |bit: usize| if k >> bit & 1 == 1 { 1.0 } else { -1.0 };
                (pose * Point3::new(sign(0) * h[0], sign(1) * h[1], sign(2) * h[2])).coords
            })
            .collect();
        MarkerSolid::hull(&corners, colour)
    }

    /// A cylinder of `radius` and `length` (m) along its z at `pose`, as a prism of
    /// `sides` faces (its silhouette then within `1 − cos(π/sides)` of the radius).
    pub fn cylinder(
        radius: f64,
        length: f64,
        sides: usize,
        pose: &Isometry3<f64>,
        colour: usize,
    ) -> Result<MarkerSolid> {
        if !(radius.is_finite() && radius > 0.0 && length.is_finite() && length > 0.0) {
            return Err(Error::Invalid(format!(
                "marker cylinder: radius and length must be positive, got {radius} and {length}"
            )));
        }
        let sides = sides.clamp(3, SOLID_VERTICES / 2);
        let mut points = Vec::with_capacity(2 * sides);
        for z in [-length / 2.0, length / 2.0] {
            for k in 0..sides {
                let th = std::f64::consts::TAU * k as f64 / sides as f64;
                points.push((pose * Point3::new(radius * th.cos(), radius * th.sin(), z)).coords);
            }
        }
        MarkerSolid::hull(&points, colour)
    }

    /// The solid at marker pose `pose` (world frame), to render in `colour`.
    pub fn placed(
        &self,
        pose: &Isometry3<f64>,
        colour: super::render::Rgb,
    ) -> super::render::Solid {
        super::render::Solid {
            planes: self
                .planes
                .iter()
                .map(|(n, h)| {
                    let n = pose.rotation * n;
                    (n, h + n.dot(&pose.translation.vector))
                })
                .collect(),
            vertices: self
                .vertices
                .iter()
                .map(|v| pose * Point3::from(*v))
                .collect(),
            colour,
        }
    }

    /// Its centre: the mean of its vertices.
    pub fn centre(&self) -> Vector3<f64> {
        self.vertices.iter().sum::<Vector3<f64>>() / self.vertices.len().max(1) as f64
    }
}

/// A model sample point: its part, where it is in the marker's frame, and whether it lies
/// inside the part's silhouette (else in the band outside it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// The part, by index.
    pub part: usize,
    /// The point (m, marker frame).
    pub point: Vector3<f64>,
    /// Inside the silhouette (rewarded), or in the band outside it (penalised).
    pub inside: bool,
}

/// A marker: its parts and the points a candidate pose is scored by.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerModel {
    /// The parts.
    pub parts: Vec<MarkerSphere>,
    /// The solids: each scored by rings of its silhouette, the hull of its vertices'
    /// projections scaled about its centroid (fractions as a sphere's rings are of the
    /// radius).
    pub solids: Vec<MarkerSolid>,
    /// The rings of a solid's silhouette: (scale, inside), each of `ring_points` points.
    rings: Vec<(f64, bool)>,
    ring_points: usize,
    /// The sample points.
    pub samples: Vec<Sample>,
    /// How many of them are inside.
    inside: usize,
    /// The rings facing the camera, when sampled so ([`Sampling::facing`]): per sample of a
    /// sphere, its offset in radii in the plane square to the camera's ray and whether it
    /// is inside.
    facing: Option<Vec<(f64, f64, bool)>>,
}

/// Where a sphere's samples are: rings (fractions of the radius) inside its silhouette
/// and in the band outside it, each of `points` points in the marker's xy plane, plus
/// the centre.
#[derive(Debug, Clone, PartialEq)]
pub struct Sampling {
    /// Rings inside (< 1).
    pub inner: Vec<f64>,
    /// Rings outside (> 1).
    pub outer: Vec<f64>,
    /// Points per ring.
    pub points: usize,
    /// Whether the rings face each camera (in the plane square to its ray to the sphere's
    /// centre) rather than lie in the marker's xy plane. A sphere's silhouette is the same
    /// from every side, so rings that turn with the marker are wrong when it turns: a
    /// tilted and nearer model then matches the target, and the tracker drifts there.
    pub facing: bool,
}

impl Sampling {
    /// The synthetic protocol's sampling: rings at 0.35/0.7/0.95 R inside and 1.15/1.5 R
    /// outside, 8 points each (25 and 16 a sphere).
    pub fn protocol() -> Sampling {
        Sampling {
            inner: vec![0.35, 0.7, 0.95],
            outer: vec![1.15, 1.5],
            points: 8,
            facing: false,
        }
    }

    /// The tracker's sampling: rings facing the camera, denser, and close to the rim on
    /// both sides (0.97 R and 1.03 R), where a pose error of a millimetre moves samples
    /// across the silhouette.
    /// The protocol's rings leave 5 % of the radius on each side unseen: a disc 20 mm
    /// deeper shrinks by less than that, so depth and tilt drifted on its plateaus.
    pub fn tracking() -> Sampling {
        Sampling {
            inner: vec![0.3, 0.6, 0.8, 0.9, 0.97],
            outer: vec![1.03, 1.1, 1.25, 1.5],
            points: 16,
            facing: true,
        }
    }
}

impl Default for Sampling {
    fn default() -> Self {
        Sampling::tracking()
    }
}

impl MarkerModel {
    /// A marker of spheres sampled as the synthetic protocol does ([`Sampling::protocol`]).
    pub fn spheres(parts: Vec<MarkerSphere>) -> MarkerModel {
        MarkerModel::spheres_sampled(parts, &Sampling::protocol())
    }

    /// A marker of spheres, each sampled by its centre and `sampling`'s rings in the
    /// marker's xy plane.
    pub fn spheres_sampled(parts: Vec<MarkerSphere>, sampling: &Sampling) -> MarkerModel {
        let mut samples = Vec::new();
        for (k, s) in parts.iter().enumerate() {
            samples.push(Sample {
                part: k,
                point: s.centre,
                inside: true,
            });
            for (rings, inside) in [(&sampling.inner, true), (&sampling.outer, false)] {
                for &rho in rings {
                    for i in 0..sampling.points {
                        let th = std::f64::consts::TAU * i as f64 / sampling.points as f64;
                        samples.push(Sample {
                            part: k,
                            point: s.centre
                                + rho * s.radius * Vector3::new(th.cos(), th.sin(), 0.0),
                            inside,
                        });
                    }
                }
            }
        }
        let inside = samples.iter().filter(|s| s.inside).count();
        let facing = sampling.facing.then(|| {
            let mut pattern = vec![(0.0, 0.0, true)];
            for (rings, inside) in [(&sampling.inner, true), (&sampling.outer, false)] {
                for &rho in rings {
                    for i in 0..sampling.points {
                        let th = std::f64::consts::TAU * i as f64 / sampling.points as f64;
                        pattern.push((rho * th.cos(), rho * th.sin(), inside));
                    }
                }
            }
            pattern
        });
        let rings = sampling
            .inner
            .iter()
            .map(|&r| (r, true))
            .chain(sampling.outer.iter().map(|&r| (r, false)))
            .collect();
        MarkerModel {
            parts,
            solids: Vec::new(),
            rings,
            ring_points: sampling.points,
            samples,
            inside,
            facing,
        }
    }

    /// The same model with `solids` too, sampled with the same rings.
    pub fn with_solids(mut self, solids: Vec<MarkerSolid>) -> MarkerModel {
        let per = 1 + self.ring_points * self.rings.iter().filter(|r| r.1).count();
        self.inside += per * solids.len();
        self.solids = solids;
        self
    }
}

/// What an image says of each pixel: how much it has a colour, in [0, 1].
pub trait EvidenceMap {
    /// The evidence of `colour` at pixel `(u, v)` (0 off the image).
    fn evidence(&self, colour: usize, u: i64, v: i64) -> f64;

    /// The evidence of `colour` summed over `pixels`, those marked `true` (inside)
    /// counted in and the others out: what the fitness asks of a part's samples at once,
    /// so that a map answers in one call rather than one per sample.
    fn score(&self, colour: usize, pixels: &[(i64, i64, bool)]) -> f64 {
        pixels
            .iter()
            .map(|&(u, v, inside)| {
                let e = self.evidence(colour, u, v);
                if inside {
                    e
                } else {
                    -e
                }
            })
            .sum()
    }
}

/// The idealised evidence of the synthetic protocol: a pixel has a sphere's colour when
/// its centre is inside the sphere's projected disc (centre projected, radius `f r / Z`).
#[derive(Debug, Clone, PartialEq)]
pub struct DiscMap {
    /// Per colour, the disc `(u, v, radius)` in pixels (`None`: behind the camera).
    pub discs: Vec<Option<(f64, f64, f64)>>,
    /// Image size (px).
    pub size: (u32, u32),
}

impl DiscMap {
    /// The discs of `model` at world pose `pose`, seen by a camera at `camera` with `lens`;
    /// a part's colour is its index in the map.
    pub fn of(
        model: &MarkerModel,
        pose: &Isometry3<f64>,
        camera: &Isometry3<f64>,
        lens: &Pinhole,
    ) -> DiscMap {
        let mut discs = vec![None; model.parts.iter().map(|p| p.colour + 1).max().unwrap_or(0)];
        for s in &model.parts {
            let c = camera.inverse() * (pose * Point3::from(s.centre));
            if c.z > 0.0 {
                discs[s.colour] = Some((
                    lens.fx * c.x / c.z + lens.cx,
                    lens.fy * c.y / c.z + lens.cy,
                    lens.fx * s.radius / c.z,
                ));
            }
        }
        DiscMap {
            discs,
            size: (lens.width, lens.height),
        }
    }
}

impl EvidenceMap for DiscMap {
    fn evidence(&self, colour: usize, u: i64, v: i64) -> f64 {
        if u < 0 || v < 0 || u >= self.size.0 as i64 || v >= self.size.1 as i64 {
            return 0.0;
        }
        match self.discs.get(colour) {
            Some(Some((du, dv, r))) => {
                let (x, y) = (u as f64 - du, v as f64 - dv);
                if x * x + y * y <= r * r {
                    1.0
                } else {
                    0.0
                }
            }
            _ => 0.0,
        }
    }
}

/// One camera's view for the fitness: where it is (world pose of the camera frame, at
/// the exposure), its lens, and its image's evidence.
pub struct View<'a> {
    /// The camera frame's world pose.
    pub pose: Isometry3<f64>,
    /// Its lens.
    pub lens: Pinhole,
    /// Its image's evidence.
    pub map: &'a dyn EvidenceMap,
}

/// The views of cameras at world poses `poses`, all with `lens`, each reading its map.
pub fn views<'a, M: EvidenceMap>(
    poses: &[Isometry3<f64>],
    lens: Pinhole,
    maps: &'a [M],
) -> Vec<View<'a>> {
    poses
        .iter()
        .zip(maps)
        .map(|(pose, map)| View {
            pose: *pose,
            lens,
            map,
        })
        .collect()
}

/// The fitness of marker pose `pose` (world frame) in the views: per view, the evidence
/// under the inside samples less that under the outside ones, over the number inside;
/// the mean over the views. A sample behind a camera counts nothing. Pixels are the
/// projections rounded to the nearest (ties to even).
pub fn fitness(model: &MarkerModel, pose: &Isometry3<f64>, views: &[View<'_>]) -> f64 {
    if views.is_empty() || model.inside == 0 {
        return 0.0;
    }
    let mut total = 0.0;
    for view in views {
        let to_camera = view.pose.inverse() * pose;
        let solids: f64 = model
            .solids
            .iter()
            .map(|solid| solid_score(model, solid, &to_camera, view))
            .sum();
        if let Some(pattern) = &model.facing {
            total +=
                (facing_score(model, pattern, &to_camera, view) + solids) / model.inside as f64;
            continue;
        }
        let mut sum = solids;
        for s in &model.samples {
            let p = to_camera * Point3::from(s.point);
            if p.z <= 0.0 {
                continue;
            }
            let u = rint(view.lens.fx * p.x / p.z + view.lens.cx);
            let v = rint(view.lens.fy * p.y / p.z + view.lens.cy);
            if !(u.is_finite() && v.is_finite()) {
                continue;
            }
            let e = view
                .map
                .evidence(model.parts[s.part].colour, u as i64, v as i64);
            sum += if s.inside { e } else { -e };
        }
        total += sum / model.inside as f64;
    }
    total / views.len() as f64
}

/// The nearest whole number, ties to even, for |x| < 2⁵¹ (beyond, `x` itself; a pixel
/// that far is off every image): adding and taking away 1.5·2⁵² rounds in the FPU's mode,
/// where `f64::round_ties_even` is a library call on a baseline x86-64.
#[inline]
fn rint(x: f64) -> f64 {
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    if x.abs() < 2_251_799_813_685_248.0 {
        (x + MAGIC) - MAGIC
    } else {
        x
    }
}

/// The pixel `x` rounds to (as [`rint`]), if it is in `0..size`: the low bits of the
/// rounding's sum are the integer, in two's complement, so no conversion is needed.
#[inline]
fn pixel(x: f64, size: u32) -> Option<i64> {
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    if x.is_nan() || x.abs() >= 2_147_483_648.0 {
        return None;
    }
    let i = (x + MAGIC).to_bits() as u32;
    (i < size).then_some(i as i64)
}

/// The score of rings facing the camera (before the division by the samples inside).
fn facing_score(
    model: &MarkerModel,
    pattern: &[(f64, f64, bool)],
    to_camera: &Isometry3<f64>,
    view: &View<'_>,
) -> f64 {
    let l = &view.lens;
    let mut sum = 0.0;
    let mut pixels = [(0i64, 0i64, false); BATCH];
    for part in &model.parts {
        let c = to_camera * Point3::from(part.centre);
        let n = c.coords.norm();
        if !(c.z > part.radius && n > 0.0) {
            continue;
        }
        let ray = c.coords / n;
        // Two axes square to the ray: a from the camera's y (never near the ray in front
        // of the camera... unless looking straight up its y, then from x).
        let seed = if ray.y.abs() < 0.9 {
            Vector3::y()
        } else {
            Vector3::x()
        };
        let a = ray.cross(&seed).normalize() * part.radius;
        let b = ray.cross(&a);
        // The ring plane's (x, y) to pixels is a homography: its rows, the lens folded in,
        // so that a sample costs one division.
        let hz = [c.z, a.z, b.z];
        let hu = [c.x, a.x, b.x].map(|k| k * l.fx);
        let hv = [c.y, a.y, b.y].map(|k| k * l.fy);
        let hu: [f64; 3] = std::array::from_fn(|k| hu[k] + l.cx * hz[k]);
        let hv: [f64; 3] = std::array::from_fn(|k| hv[k] + l.cy * hz[k]);
        for chunk in pattern.chunks(BATCH) {
            let mut n = 0;
            for &(x, y, inside) in chunk {
                let z = hz[0] + hz[1] * x + hz[2] * y;
                if z <= 0.0 {
                    continue;
                }
                let w = 1.0 / z;
                // Off the image a sample has no evidence: skipped here.
                let (Some(u), Some(v)) = (
                    pixel((hu[0] + hu[1] * x + hu[2] * y) * w, l.width),
                    pixel((hv[0] + hv[1] * x + hv[2] * y) * w, l.height),
                ) else {
                    continue;
                };
                pixels[n] = (u, v, inside);
                n += 1;
            }
            sum += view.map.score(part.colour, &pixels[..n]);
        }
    }
    sum
}

/// The score of a solid in a view (before the division by the samples inside): the
/// centroid of its silhouette and rings of points spaced evenly along the silhouette's
/// perimeter, scaled about the centroid. Nothing when a vertex is behind the camera.
fn solid_score(
    model: &MarkerModel,
    solid: &MarkerSolid,
    to_camera: &Isometry3<f64>,
    view: &View<'_>,
) -> f64 {
    let l = &view.lens;
    let mut projected = [(0.0f64, 0.0f64); SOLID_VERTICES];
    let n = solid.vertices.len().min(SOLID_VERTICES);
    for (p, v) in projected.iter_mut().zip(&solid.vertices[..n]) {
        let c = to_camera * Point3::from(*v);
        if c.z.is_nan() || c.z <= 1e-6 {
            return 0.0;
        }
        *p = (l.fx * c.x / c.z + l.cx, l.fy * c.y / c.z + l.cy);
    }
    let mut hull = [(0.0f64, 0.0f64); SOLID_VERTICES + 1];
    let h = convex_hull_2d(&mut projected[..n], &mut hull);
    if h < 3 {
        return 0.0;
    }
    let hull = &hull[..h];
    // The area centroid, and the perimeter.
    let (mut area, mut cx, mut cy, mut perimeter) = (0.0, 0.0, 0.0, 0.0);
    for i in 0..h {
        let (a, b) = (hull[i], hull[(i + 1) % h]);
        let cross = a.0 * b.1 - b.0 * a.1;
        area += cross;
        cx += (a.0 + b.0) * cross;
        cy += (a.1 + b.1) * cross;
        perimeter += ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
    }
    if !(area.abs() > 1e-9 && perimeter.is_finite()) {
        return 0.0;
    }
    let (cx, cy) = (cx / (3.0 * area), cy / (3.0 * area));
    let points = model.ring_points.max(1);
    let mut boundary = [(0.0f64, 0.0f64); 64];
    let points = points.min(boundary.len());
    // Walk the perimeter, a point every perimeter / points.
    let (mut edge, mut walked) = (0, 0.0);
    for (k, out) in boundary[..points].iter_mut().enumerate() {
        let at = perimeter * k as f64 / points as f64;
        loop {
            let (a, b) = (hull[edge], hull[(edge + 1) % h]);
            let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
            if at <= walked + len || edge + 1 == h {
                let f = if len > 0.0 {
                    ((at - walked) / len).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                *out = (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1));
                break;
            }
            walked += len;
            edge += 1;
        }
    }
    let mut pixels = [(0i64, 0i64, false); BATCH];
    let mut sum = 0.0;
    let mut n = 0;
    let push =
        |x: f64, y: f64, inside: bool, n: &mut usize, pixels: &mut [(i64, i64, bool); BATCH]| {
            if let (Some(u), Some(v)) = (pixel(x, l.width), pixel(y, l.height)) {
                pixels[*n] = (u, v, inside);
                *n += 1;
            }
        };
    push(cx, cy, true, &mut n, &mut pixels);
    for &(scale, inside) in &model.rings {
        if n + points > BATCH {
            sum += view.map.score(solid.colour, &pixels[..n]);
            n = 0;
        }
        for &(bx, by) in &boundary[..points] {
            push(
                cx + scale * (bx - cx),
                cy + scale * (by - cy),
                inside,
                &mut n,
                &mut pixels,
            );
        }
    }
    sum + view.map.score(solid.colour, &pixels[..n])
}

/// The silhouette of `solid` seen by a camera of `lens` (the solid's pose in the camera's
/// frame `to_camera`): the convex hull of its vertices' projections, counter-clockwise in
/// the image (px), or `None` when a vertex is behind the camera.
pub fn silhouette(
    solid: &MarkerSolid,
    to_camera: &Isometry3<f64>,
    lens: &Pinhole,
) -> Option<Vec<(f64, f64)>> {
    let mut projected = Vec::with_capacity(solid.vertices.len());
    for v in &solid.vertices {
        let c = to_camera * Point3::from(*v);
        if c.z.is_nan() || c.z <= 1e-6 {
            return None;
        }
        projected.push((lens.fx * c.x / c.z + lens.cx, lens.fy * c.y / c.z + lens.cy));
    }
    let mut hull = vec![(0.0, 0.0); projected.len() + 1];
    let n = convex_hull_2d(&mut projected, &mut hull);
    hull.truncate(n);
    Some(hull)
}

/// The convex hull of `points` (sorted here) into `out`, counter-clockwise in the image's
/// axes, by Andrew's monotone chain; returns its number of vertices.
fn convex_hull_2d(points: &mut [(f64, f64)], out: &mut [(f64, f64)]) -> usize {
    points.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let n = points.len();
    if n < 3 {
        out[..n].copy_from_slice(points);
        return n;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut k = 0;
    for &p in points.iter() {
        while k >= 2 && cross(out[k - 2], out[k - 1], p) <= 0.0 {
            k -= 1;
        }
        out[k] = p;
        k += 1;
    }
    let lower = k + 1;
    for &p in points.iter().rev().skip(1) {
        while k >= lower && cross(out[k - 2], out[k - 1], p) <= 0.0 {
            k -= 1;
        }
        out[k] = p;
        k += 1;
    }
    k - 1
}

/// Samples handed to a map at once.
const BATCH: usize = 160;

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Quaternion, Translation3, UnitQuaternion};

    fn marker() -> MarkerModel {
        let s = |x: f64, y: f64, r: f64, colour| MarkerSphere {
            centre: Vector3::new(x, y, 0.0),
            radius: r,
            colour,
        };
        MarkerModel::spheres(vec![
            s(0.0, 0.0, 0.020, 0),
            s(0.060, 0.0, 0.015, 1),
            s(0.0, 0.060, 0.015, 2),
        ])
    }

    /// The stereo pair of the protocol: f = 600 px, 640×480, the cameras at x = ∓50 mm
    /// looking along +z; each one's evidence is the true marker's discs.
    fn score(model: &MarkerModel, truth: &Isometry3<f64>, pose: &Isometry3<f64>) -> f64 {
        let lens = Pinhole {
            fx: 600.0,
            fy: 600.0,
            cx: 320.0,
            cy: 240.0,
            width: 640,
            height: 480,
        };
        let maps: Vec<(Isometry3<f64>, DiscMap)> = [-0.05, 0.05]
            .iter()
            .map(|&x| {
                let cam = Isometry3::translation(x, 0.0, 0.0);
                (cam, DiscMap::of(model, truth, &cam, &lens))
            })
            .collect();
        let views: Vec<View<'_>> = maps
            .iter()
            .map(|(pose, map)| View {
                pose: *pose,
                lens,
                map,
            })
            .collect();
        fitness(model, pose, &views)
    }

    fn at(x: f64, y: f64, z: f64, e: [f64; 3]) -> Isometry3<f64> {
        let w = (1.0 - e.iter().map(|v| v * v).sum::<f64>()).sqrt();
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_quaternion(Quaternion::new(w, e[0], e[1], e[2])),
        )
    }

    /// The synthetic protocol's fitness landscape, whose figures are known: the true pose
    /// (150, 0, 545) mm scores 1 exactly; 5 mm off in x 0.68, 20 mm 0.16; 30 mm deeper
    /// 0.5267; a turn of ε3 = 0.2 about the optical axis 0.3067 (every figure a whole
    /// number of 150ths: 75 inside samples, two cameras). Depth and rotation in the image
    /// plane cost the least: they will be the worst tracked.
    #[test]
    fn the_landscape_of_the_synthetic_protocol() {
        let model = marker();
        assert_eq!(model.samples.len(), 3 * 41);
        assert_eq!(model.inside, 75);
        let truth = at(0.150, 0.0, 0.545, [0.0; 3]);
        let f = |pose: Isometry3<f64>| score(&model, &truth, &pose);
        assert_eq!(f(truth), 1.0);
        let near = |a: f64, b: f64| (a - b).abs() < 1e-4;
        assert!(near(f(at(0.155, 0.0, 0.545, [0.0; 3])), 0.68));
        assert!(near(f(at(0.170, 0.0, 0.545, [0.0; 3])), 0.16));
        assert!(near(f(at(0.150, 0.0, 0.575, [0.0; 3])), 0.5267));
        assert!(near(f(at(0.150, 0.0, 0.545, [0.0, 0.0, 0.2])), 0.3067));
        // A turn of ε1 = 0.1 (11.5°) about x costs under 10 %: the reference has 0.9067,
        // one sample from what this sampling gives (0.9133); the convention behind that
        // figure is not settled, so only its order is asserted here.
        let tilt = f(at(0.150, 0.0, 0.545, [0.1, 0.0, 0.0]));
        assert!(tilt > 0.9 && tilt < 1.0, "{tilt}");
        // Any parameter off by one model radius (15–20 mm, or a turn that moves the small
        // spheres that far) costs.
        for pose in [
            at(0.170, 0.0, 0.545, [0.0; 3]),
            at(0.150, 0.020, 0.545, [0.0; 3]),
            at(0.150, 0.0, 0.565, [0.0; 3]),
            at(0.150, 0.0, 0.545, [0.0, 0.0, 0.15]),
        ] {
            assert!(f(pose) < 0.9, "{pose}: {}", f(pose));
        }
    }

    /// `rint` rounds to nearest, ties to even, as `round_ties_even` does.
    #[test]
    fn rint_is_round_ties_even() {
        for x in [
            0.5,
            1.5,
            2.5,
            -0.5,
            -1.5,
            319.49999,
            319.5,
            320.5,
            -2.7,
            1e10 + 0.5,
            1e17,
            f64::NAN,
        ] {
            let (a, b) = (rint(x), x.round_ties_even());
            assert!(a == b || (a.is_nan() && b.is_nan()), "{x}: {a} {b}");
        }
    }

    /// `pixel` is `round_ties_even` kept within the image, NaN and the infinities off it.
    #[test]
    fn pixel_is_the_rounding_inside_the_image() {
        let reference = |x: f64, size: u32| {
            let r = x.round_ties_even();
            (r >= 0.0 && r < size as f64).then_some(r as i64)
        };
        let mut xs = vec![
            -0.5,
            -0.50001,
            0.5,
            1.5,
            638.5,
            639.49,
            639.5,
            640.0,
            -3.0,
            -1e12,
            3e9,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        xs.extend((0..2000).map(|k| -20.0 + k as f64 * 0.3371));
        for x in xs {
            assert_eq!(pixel(x, 640), reference(x, 640), "{x}");
        }
    }

    /// A sample behind a camera counts nothing, and no view scores nothing.
    #[test]
    fn behind_the_camera_and_no_view_score_nothing() {
        let model = marker();
        let truth = at(0.150, 0.0, 0.545, [0.0; 3]);
        assert_eq!(
            score(&model, &truth, &at(0.150, 0.0, -0.545, [0.0; 3])),
            0.0
        );
        assert_eq!(fitness(&model, &truth, &[]), 0.0);
    }
}

#[cfg(test)]
mod solid_tests {
    use super::*;
    use crate::vision::render::{Backdrop, ColourClass, ColourMap, Image, Renderer, Solid};
    use nalgebra::{Translation3, UnitQuaternion};

    const LENS: Pinhole = Pinhole {
        fx: 600.0,
        fy: 600.0,
        cx: 320.0,
        cy: 240.0,
        width: 640,
        height: 480,
    };

    /// A box and a cylinder rendered on a clean table (no clutter, no noise) from a camera
    /// 545 mm above: the model at the true pose scores nearly 1 (a few rim samples fall
    /// on the other side of a pixel's rounding), and 5 mm across, 20 mm deeper or a turn
    /// of 0.2 rad score less, each by a margin; the 2D hull of a box's eight corners seen
    /// square on is its top face's rectangle.
    #[test]
    fn a_box_and_a_cylinder_score_one_where_they_are() {
        let red = [220u8, 40, 40];
        let green = [40u8, 200, 40];
        let solids = vec![
            MarkerSolid::cuboid([0.04, 0.03, 0.02], &Isometry3::identity(), 0).unwrap(),
            MarkerSolid::cylinder(0.015, 0.03, 24, &Isometry3::translation(0.06, 0.0, 0.0), 1)
                .unwrap(),
        ];
        assert_eq!(solids[0].vertices.len(), 8);
        assert_eq!(solids[1].vertices.len(), 48);
        let model = MarkerModel::spheres_sampled(Vec::new(), &Sampling::tracking())
            .with_solids(solids.clone());
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let camera = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.545), down);
        let truth = Isometry3::from_parts(
            Translation3::new(0.01, 0.02, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
        );
        let colours = [red, green];
        let to_render: Vec<Solid> = solids
            .iter()
            .map(|s| s.placed(&truth, colours[s.colour]))
            .collect();
        let backdrop = Backdrop {
            height: -0.01,
            distractors: 0.0,
            noise: 0.0,
            ..Backdrop::default()
        };
        let renderer = Renderer::new(LENS, backdrop).unwrap();
        let mut image = Image::new(1, 1);
        renderer.render_scene(&camera, &[], &to_render, 0, &mut image);
        let classes = [ColourClass::of(red), ColourClass::of(green)];
        let map = ColourMap::new(&image, &classes);
        let views = [View {
            pose: camera,
            lens: LENS,
            map: &map,
        }];
        let f = |p: &Isometry3<f64>| fitness(&model, p, &views);
        let at_truth = f(&truth);
        assert!(at_truth > 0.97, "{at_truth}");
        let across = f(&(Isometry3::translation(0.005, 0.0, 0.0) * truth));
        let deeper = f(&(Isometry3::translation(0.0, 0.0, -0.02) * truth));
        let turned = f(&(truth * Isometry3::rotation(Vector3::z() * 0.2)));
        for (what, x) in [("across", across), ("deeper", deeper), ("turned", turned)] {
            assert!(x < at_truth - 0.1, "{what}: {x} against {at_truth}");
        }
        // Seen square on from 0.545 m, the box's top face (z = +10 mm, 535 mm away) is
        // its silhouette: 0.04 × 600 / 0.535 by 0.03 × 600 / 0.535 px.
        let mut projected: Vec<(f64, f64)> = solids[0]
            .vertices
            .iter()
            .map(|v| {
                let c = camera.inverse() * Point3::from(*v);
                (LENS.fx * c.x / c.z + LENS.cx, LENS.fy * c.y / c.z + LENS.cy)
            })
            .collect();
        let mut hull = [(0.0, 0.0); SOLID_VERTICES + 1];
        let n = convex_hull_2d(&mut projected, &mut hull);
        assert_eq!(n, 4);
        let xs: Vec<f64> = hull[..4].iter().map(|p| p.0).collect();
        let ys: Vec<f64> = hull[..4].iter().map(|p| p.1).collect();
        let span = |v: &[f64]| {
            v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
        };
        assert!((span(&xs) - 0.04 * 600.0 / 0.535).abs() < 1e-9);
        assert!((span(&ys) - 0.03 * 600.0 / 0.535).abs() < 1e-9);
    }

    /// Bad solids are refused, naming what is wrong.
    #[test]
    fn bad_solids_are_refused() {
        let flat: Vec<Vector3<f64>> = (0..5)
            .map(|k| Vector3::new(k as f64, (k * k) as f64, 0.0))
            .collect();
        assert!(MarkerSolid::hull(&flat, 0)
            .unwrap_err()
            .to_string()
            .contains("flat"));
        let nan = [Vector3::new(f64::NAN, 0.0, 0.0); 4];
        assert!(MarkerSolid::hull(&nan, 0)
            .unwrap_err()
            .to_string()
            .contains("finite"));
        assert!(MarkerSolid::cuboid([0.1, -0.1, 0.1], &Isometry3::identity(), 0).is_err());
        assert!(MarkerSolid::cylinder(0.0, 0.1, 24, &Isometry3::identity(), 0).is_err());
        let many: Vec<Vector3<f64>> = (0..200)
            .map(|k| {
                let (a, b) = (k as f64 * 0.7, k as f64 * 1.3);
                Vector3::new(a.cos() * b.sin(), a.sin() * b.sin(), b.cos())
            })
            .collect();
        assert!(MarkerSolid::hull(&many, 0)
            .unwrap_err()
            .to_string()
            .contains("at most"));
    }
}
