//! The baseline the GA tracker is measured against: what a user would write instead, a
//! direct least-squares fit from the last pose. Each part of the marker is looked for in a
//! window around where the last pose puts it in each image; the centroid of its colour
//! there is its image; the two images are triangulated into the part's centre; the marker's
//! pose is the rigid least-squares fit ([`fit_rigid`], Kabsch) of its model centres to those points.
//!
//! It is exact and cheap while the target stays near the last pose and nothing else of its
//! colour is in the windows. It has no way back once a part leaves its window, and clutter
//! of the target's colour in a window pulls the centroid.

use super::ga::Estimate;
use super::tracking::{fitness, MarkerModel, View};
use crate::math::fit_rigid;
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};

/// The least-squares tracker's state: the last pose.
#[derive(Debug, Clone)]
pub struct LeastSquaresTracker {
    model: MarkerModel,
    last: Isometry3<f64>,
    /// Window half-size, in projected radii of the part, plus a margin of pixels.
    pub window: (f64, f64),
}

impl LeastSquaresTracker {
    /// A tracker of `model` starting at `guess` (world frame).
    pub fn new(model: MarkerModel, guess: &Isometry3<f64>) -> LeastSquaresTracker {
        LeastSquaresTracker {
            model,
            last: *guess,
            window: (2.0, 6.0),
        }
    }

    /// The last estimate.
    pub fn last(&self) -> Isometry3<f64> {
        self.last
    }

    /// One frame: the new fit, or the last pose again when fewer than three parts were
    /// found in two views; the fitness is the GA's on the same views, for comparison.
    pub fn step(&mut self, views: &[View<'_>]) -> Estimate {
        let mut found: Vec<(Vector3<f64>, Vector3<f64>)> = Vec::new();
        for part in &self.model.parts {
            let centre = self.last * Point3::from(part.centre);
            let mut rays = Vec::new();
            for view in views {
                if let Some(ray) = part_ray(view, part.colour, &centre, part.radius, self.window) {
                    rays.push(ray);
                }
            }
            if rays.len() >= 2 {
                if let Some(p) = nearest_point(&rays) {
                    found.push((part.centre, p.coords));
                }
            }
        }
        if found.len() >= 3 {
            self.last = fit_rigid(&found, self.last.rotation);
        }
        Estimate {
            pose: self.last,
            fitness: fitness(&self.model, &self.last, views),
        }
    }
}

/// The world ray (origin, unit direction) through the centroid of `colour` in the window
/// around where `centre` projects, if enough of the window has the colour.
fn part_ray(
    view: &View<'_>,
    colour: usize,
    centre: &Point3<f64>,
    radius: f64,
    window: (f64, f64),
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let l = &view.lens;
    let c = view.pose.inverse_transform_point(centre);
    if c.z <= radius {
        return None;
    }
    let (pu, pv) = (l.fx * c.x / c.z + l.cx, l.fy * c.y / c.z + l.cy);
    let rho = l.fx * radius / c.z;
    let half = (window.0 * rho + window.1).min(200.0);
    if !(pu.is_finite() && pv.is_finite()) {
        return None;
    }
    let (u0, u1) = ((pu - half).floor() as i64, (pu + half).ceil() as i64);
    let (v0, v1) = ((pv - half).floor() as i64, (pv + half).ceil() as i64);
    let (mut n, mut su, mut sv) = (0.0, 0.0, 0.0);
    for v in v0..=v1 {
        for u in u0..=u1 {
            let e = view.map.evidence(colour, u, v);
            if e > 0.0 {
                n += e;
                su += e * u as f64;
                sv += e * v as f64;
            }
        }
    }
    // A fifth of the part's disc at least: fewer is noise or a sliver.
    if n < (0.2 * std::f64::consts::PI * rho * rho).max(4.0) {
        return None;
    }
    let d = Vector3::new((su / n - l.cx) / l.fx, (sv / n - l.cy) / l.fy, 1.0);
    Some((
        view.pose.translation.vector,
        (view.pose.rotation * d).normalize(),
    ))
}

/// The point nearest, in least squares, to lines given by a point and a unit direction:
/// the solution of `Σ (I − d dᵀ)(p − o) = 0`; `None` when the lines are parallel (or
/// fewer than two).
pub fn nearest_point(lines: &[(Vector3<f64>, Vector3<f64>)]) -> Option<Point3<f64>> {
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for (o, d) in lines {
        let m = Matrix3::identity() - d * d.transpose();
        a += m;
        b += m * o;
    }
    let det = a.determinant();
    if lines.len() < 2 || det.is_nan() || det.abs() <= 1e-12 {
        return None;
    }
    a.try_inverse().map(|inv| Point3::from(inv * b))
}
