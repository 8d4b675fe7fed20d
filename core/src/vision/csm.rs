//! Camera-space manipulation's camera: the orthographic model with six view parameters
//! of "Vision-Based Stratified Robotic Manipulation" (after Skaar). A camera whose pose
//! and intrinsics are unknown maps a point `P` (in the robot's frame) to
//!
//! ```text
//! x = (C1²+C2²−C3²−C4²) X + 2(C2C3 + C1C4) Y + 2(C2C4 − C1C3) Z + C5
//! y = 2(C2C3 − C1C4) X + (C1²−C2²+C3²−C4²) Y + 2(C3C4 + C1C2) Z + C6
//! ```
//!
//! that is `s · [first two rows of Rᵀ] · P + (C5, C6)` with `s = C1²+…+C4²` and `R` the
//! rotation of the unit quaternion `(C1, …, C4)/√s` (w first): a scaled orthographic
//! camera. The parameters are estimated from samples (points from the nominal kinematics
//! and where they were seen) by a linear affine fit and weighted Gauss–Newton; a point is
//! triangulated from two or more such cameras in one linear step.

use super::{point_jacobian, project_world, Pinhole};
use crate::{Error, Result};
use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix2x3, Matrix3, Point3, Rotation3, UnitQuaternion, Vector2,
    Vector3,
};

/// The view parameters `C1..C6` of one camera (for one robot's frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewParameters(pub [f64; 6]);

/// A sample: a point (robot frame, from the nominal kinematics) and where it was seen
/// (px).
pub type Sample = (Vector3<f64>, Vector2<f64>);

/// What estimating the view parameters found.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewEstimate {
    /// The parameters, `C1 ≥ 0`.
    pub c: ViewParameters,
    /// The weighted RMS residual (px).
    pub rms: f64,
    /// Gauss–Newton iterations.
    pub iterations: usize,
    /// Each iteration's step norm.
    pub steps: Vec<f64>,
    /// The predicted standard deviation of each parameter for the residual's own pixel
    /// noise, `√diag(σ̂² (JᵀWJ)⁻¹)`.
    pub std: [f64; 6],
}

impl ViewParameters {
    /// The scale `s = C1² + C2² + C3² + C4²`.
    pub fn scale(&self) -> f64 {
        self.0[..4].iter().map(|c| c * c).sum()
    }

    /// The 2 × 3 matrix of the (affine) map: `s · [first two rows of Rᵀ]`.
    pub fn matrix(&self) -> Matrix2x3<f64> {
        let [c1, c2, c3, c4, _, _] = self.0;
        Matrix2x3::new(
            c1 * c1 + c2 * c2 - c3 * c3 - c4 * c4,
            2.0 * (c2 * c3 + c1 * c4),
            2.0 * (c2 * c4 - c1 * c3),
            2.0 * (c2 * c3 - c1 * c4),
            c1 * c1 - c2 * c2 + c3 * c3 - c4 * c4,
            2.0 * (c3 * c4 + c1 * c2),
        )
    }

    /// Where `p` is seen (px).
    pub fn project(&self, p: &Vector3<f64>) -> Vector2<f64> {
        self.matrix() * p + Vector2::new(self.0[4], self.0[5])
    }

    /// `∂(x, y)/∂C` at `p`.
    pub fn jacobian(&self, p: &Vector3<f64>) -> nalgebra::Matrix2x6<f64> {
        let [c1, c2, c3, c4, _, _] = self.0;
        let (x, y, z) = (p.x, p.y, p.z);
        nalgebra::Matrix2x6::new(
            2.0 * (c1 * x + c4 * y - c3 * z),
            2.0 * (c2 * x + c3 * y + c4 * z),
            2.0 * (-c3 * x + c2 * y - c1 * z),
            2.0 * (-c4 * x + c1 * y + c2 * z),
            1.0,
            0.0,
            2.0 * (-c4 * x + c1 * y + c2 * z),
            2.0 * (c3 * x - c2 * y + c1 * z),
            2.0 * (c2 * x + c3 * y + c4 * z),
            2.0 * (-c1 * x - c4 * y + c3 * z),
            0.0,
            1.0,
        )
    }

    /// The camera's optical axis (unit, in the arm's frame, away from the camera): the
    /// third axis of the frame whose first two rows the model images along.
    pub fn axis(&self) -> Vector3<f64> {
        let m = self.matrix();
        let (x, y) = (m.row(0).transpose(), m.row(1).transpose());
        x.cross(&y).normalize()
    }

    /// The same camera with `C1 ≥ 0` (`−C` images identically).
    pub fn canonical(&self) -> ViewParameters {
        let mut c = self.0;
        if c[0] < 0.0 {
            for v in &mut c[..4] {
                *v = -*v;
            }
        }
        ViewParameters(c)
    }
}

/// Fails unless the samples' points span three dimensions: coplanar points are imaged
/// identically by a camera and its reflection, so the parameters would be ambiguous.
fn spread(samples: &[Sample]) -> Result<Vector3<f64>> {
    if samples.len() < 4 {
        return Err(Error::Estimation {
            what: "view parameters",
            reason: format!(
                "{} samples: at least 4 points not in one plane",
                samples.len()
            ),
        });
    }
    let n = samples.len() as f64;
    let mean = samples.iter().map(|s| s.0).sum::<Vector3<f64>>() / n;
    let cov: Matrix3<f64> = samples
        .iter()
        .map(|s| (s.0 - mean) * (s.0 - mean).transpose())
        .sum();
    let sv = cov.singular_values();
    let (lo, hi) = (sv.min(), sv.max());
    if !(hi > 0.0 && lo > 1e-12 * hi) {
        return Err(Error::Estimation {
            what: "view parameters",
            reason: "the sample points lie in one plane (or a line): a camera and its reflection image them alike; sample points off that plane".into(),
        });
    }
    Ok(mean)
}

/// The view parameters of the affine camera fitted to `samples` by linear least squares
/// (exact for noise-free data): `M = U Σ Vᵀ`, `s = (σ1+σ2)/2`, `[r1; r2] = U Vᵀ`,
/// `r3 = r1 × r2`, `(C1..C4) = √s · quat(R)`, `(C5, C6)` the offset.
pub fn initialise(samples: &[Sample]) -> Result<ViewParameters> {
    let mean = spread(samples)?;
    let n = samples.len();
    let mut a = DMatrix::zeros(n, 4);
    let mut bx = DVector::zeros(n);
    let mut by = DVector::zeros(n);
    for (i, (p, o)) in samples.iter().enumerate() {
        let d = p - mean;
        a[(i, 0)] = d.x;
        a[(i, 1)] = d.y;
        a[(i, 2)] = d.z;
        a[(i, 3)] = 1.0;
        bx[i] = o.x;
        by[i] = o.y;
    }
    let svd = a.svd(true, true);
    let solve = |b: &DVector<f64>| {
        svd.solve(b, 1e-12).map_err(|e| Error::Estimation {
            what: "view parameters",
            reason: format!("the affine fit: {e}"),
        })
    };
    let (ux, uy) = (solve(&bx)?, solve(&by)?);
    let m = Matrix2x3::new(ux[0], ux[1], ux[2], uy[0], uy[1], uy[2]);
    let msvd = m.svd(true, true);
    let (Some(u), Some(vt)) = (msvd.u, msvd.v_t) else {
        return Err(Error::Estimation {
            what: "view parameters",
            reason: "the affine fit has no SVD".into(),
        });
    };
    let s = (msvd.singular_values[0] + msvd.singular_values[1]) / 2.0;
    let rows = u * vt;
    let r1: Vector3<f64> = rows.row(0).transpose();
    let r2: Vector3<f64> = rows.row(1).transpose();
    let r3 = r1.cross(&r2);
    // The image rows are the first two rows of Rᵀ: R's columns are r1, r2, r3.
    let r = Matrix3::from_columns(&[r1, r2, r3]);
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let q = if q.w < 0.0 {
        -q.into_inner()
    } else {
        q.into_inner()
    };
    let k = s.sqrt();
    let offset = Vector2::new(ux[3], uy[3]) - m * mean;
    Ok(ViewParameters([k * q.w, k * q.i, k * q.j, k * q.k, offset.x, offset.y]).canonical())
}

/// Refine `start` on `samples` by weighted Gauss–Newton (`weights`, one per sample, all 1
/// if `None`), damped when a step does not lower the cost, until a step is under
/// `1e-12 (1 + |C|)` or 50 iterations.
pub fn refine(
    samples: &[Sample],
    weights: Option<&[f64]>,
    start: ViewParameters,
) -> Result<ViewEstimate> {
    spread(samples)?;
    if let Some(w) = weights {
        if w.len() != samples.len() || w.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(Error::Estimation {
                what: "view parameters",
                reason: format!(
                    "{} weights for {} samples, or one negative or not finite",
                    w.len(),
                    samples.len()
                ),
            });
        }
    }
    if samples
        .iter()
        .any(|(p, o)| !(p.iter().chain(o.iter()).all(|v| v.is_finite())))
    {
        return Err(Error::Estimation {
            what: "view parameters",
            reason: "a sample is not finite".into(),
        });
    }
    let w = |i: usize| weights.map_or(1.0, |w| w[i]);
    let cost = |c: &ViewParameters| -> f64 {
        samples
            .iter()
            .enumerate()
            .map(|(i, (p, o))| w(i) * (o - c.project(p)).norm_squared())
            .sum()
    };
    let normal = |c: &ViewParameters| {
        let mut jtj = nalgebra::Matrix6::zeros();
        let mut jtr = nalgebra::Vector6::zeros();
        for (i, (p, o)) in samples.iter().enumerate() {
            let j = c.jacobian(p);
            let r = o - c.project(p);
            jtj += j.transpose() * j * w(i);
            jtr += j.transpose() * r * w(i);
        }
        (jtj, jtr)
    };
    let mut c = start;
    let mut f = cost(&c);
    let mut steps = Vec::new();
    let mut mu = 0.0;
    for _ in 0..50 {
        let (jtj, jtr) = normal(&c);
        let damped = jtj + nalgebra::Matrix6::from_diagonal(&jtj.diagonal()) * mu;
        let Some(delta) = damped.lu().solve(&jtr) else {
            return Err(Error::Estimation {
                what: "view parameters",
                reason: "the normal equations are singular".into(),
            });
        };
        let mut next = c.0;
        for (k, v) in next.iter_mut().enumerate() {
            *v += delta[k];
        }
        let next = ViewParameters(next);
        let fn_ = cost(&next);
        if fn_ > f && delta.norm() > 1e-12 * (1.0 + c.0.iter().map(|v| v * v).sum::<f64>().sqrt()) {
            mu = if mu == 0.0 { 1e-3 } else { mu * 10.0 };
            if mu > 1e8 {
                break;
            }
            continue;
        }
        mu = 0.0;
        steps.push(delta.norm());
        c = next;
        f = fn_;
        let size = 1.0 + c.0.iter().map(|v| v * v).sum::<f64>().sqrt();
        if delta.norm() < 1e-12 * size {
            break;
        }
    }
    let total: f64 = samples.iter().enumerate().map(|(i, _)| w(i)).sum();
    let rms = (f / total.max(f64::MIN_POSITIVE)).sqrt();
    // σ̂² from the residual: 2n observations, 6 parameters.
    let dof = (2 * samples.len()).saturating_sub(6).max(1) as f64;
    let sigma2 = f / dof;
    let (jtj, _) = normal(&c);
    let cov = jtj.try_inverse().unwrap_or_else(nalgebra::Matrix6::zeros) * sigma2;
    let std = std::array::from_fn(|k| cov[(k, k)].max(0.0).sqrt());
    Ok(ViewEstimate {
        c: c.canonical(),
        rms,
        iterations: steps.len(),
        steps,
        std,
    })
}

/// Estimate a camera's view parameters from `samples`: the linear fit, then Gauss–Newton.
pub fn estimate(samples: &[Sample], weights: Option<&[f64]>) -> Result<ViewEstimate> {
    refine(samples, weights, initialise(samples)?)
}

/// A point from where two or more view-parameter cameras see it: the model is affine in
/// the point, so one linear least-squares step, `P = A⁺(y − c)`; with the covariance of
/// `P` for unit pixel noise, `(AᵀA)⁻¹`.
pub fn triangulate(
    views: &[(ViewParameters, Vector2<f64>)],
) -> Result<(Vector3<f64>, Matrix3<f64>)> {
    if views.len() < 2 {
        return Err(Error::Estimation {
            what: "cue position",
            reason: format!("{} camera(s): at least 2", views.len()),
        });
    }
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for (c, y) in views {
        let a = c.matrix();
        let r = y - Vector2::new(c.0[4], c.0[5]);
        ata += a.transpose() * a;
        atb += a.transpose() * r;
    }
    let inv = ata.try_inverse().ok_or_else(|| Error::Estimation {
        what: "cue position",
        reason: "the cameras look along one direction: no depth".into(),
    })?;
    let p = inv * atb;
    if !p.iter().all(|v| v.is_finite()) {
        return Err(Error::Estimation {
            what: "cue position",
            reason: "not finite".into(),
        });
    }
    Ok((p, inv))
}

/// A rigid body located from points on it: the motion that takes the points where a
/// model has them onto where they were measured, with its covariance.
#[derive(Debug, Clone, PartialEq)]
pub struct Located {
    /// The motion (`measured ≈ motion · model`).
    pub motion: nalgebra::Isometry3<f64>,
    /// Its covariance, `(v, ω)` about the measured points' centroid, from the points'
    /// covariances (6 × 6; the rotation block is infinite with fewer than three points).
    pub covariance: nalgebra::Matrix6<f64>,
    /// RMS distance of the measured points from the moved model points (m).
    pub rms: f64,
}

/// The rigid motion that best takes each model point onto its measured one (Kabsch;
/// with fewer than three points a translation), and its covariance: the inverse of
/// `Σ Aᵀ Σ⁻¹ A` with `A = [I, −[p − c]×]`, the linearised fit of point `p` about the
/// centroid `c`, and `Σ` the point's covariance.
pub fn locate(points: &[(Vector3<f64>, Vector3<f64>, Matrix3<f64>)]) -> Result<Located> {
    if points.is_empty() {
        return Err(Error::Estimation {
            what: "body pose",
            reason: "no point of it was measured".into(),
        });
    }
    let pairs: Vec<(Vector3<f64>, Vector3<f64>)> = points.iter().map(|p| (p.0, p.1)).collect();
    let motion = crate::math::fit_rigid(&pairs, UnitQuaternion::identity());
    let c = points.iter().map(|p| p.1).sum::<Vector3<f64>>() / points.len() as f64;
    let mut n = nalgebra::Matrix6::zeros();
    let mut sq = 0.0;
    for (model, measured, cov) in points {
        let w = cov.try_inverse().ok_or_else(|| Error::Estimation {
            what: "body pose",
            reason: "a point's covariance is singular".into(),
        })?;
        let mut a = nalgebra::Matrix3x6::zeros();
        a.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&Matrix3::identity());
        a.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(-crate::math::hat(&(measured - c))));
        n += a.transpose() * w * a;
        sq += (motion * nalgebra::Point3::from(*model) - nalgebra::Point3::from(*measured))
            .norm_squared();
    }
    let covariance = if points.len() >= 3 {
        n.try_inverse()
            .unwrap_or_else(|| nalgebra::Matrix6::from_diagonal_element(f64::INFINITY))
    } else {
        let mut cv = nalgebra::Matrix6::from_diagonal_element(f64::INFINITY);
        let t = n.fixed_view::<3, 3>(0, 0).into_owned();
        if let Some(t) = t.try_inverse() {
            cv.fixed_view_mut::<3, 3>(0, 0).copy_from(&t);
        }
        cv
    };
    Ok(Located {
        motion,
        covariance,
        rms: (sq / points.len() as f64).sqrt(),
    })
}

/// A sighting by a camera whose parameters may have been fitted to flattened images:
/// its parameters, their flattening, and the pixel.
pub type FlatView = (ViewParameters, Option<Flattening>, Vector2<f64>);

/// [`triangulate`] for cameras whose parameters were fitted to flattened images: the
/// point from the raw pixels first, then from the pixels flattened at its depth, twice.
pub fn triangulate_flattened(views: &[FlatView]) -> Result<(Vector3<f64>, Matrix3<f64>)> {
    let raw: Vec<(ViewParameters, Vector2<f64>)> = views.iter().map(|v| (v.0, v.2)).collect();
    let mut out = triangulate(&raw)?;
    if views.iter().all(|v| v.1.is_none()) {
        return Ok(out);
    }
    for _ in 0..2 {
        let flat: Vec<(ViewParameters, Vector2<f64>)> = views
            .iter()
            .map(|(c, f, px)| (*c, f.map_or(*px, |f| f.flatten(c, &out.0, px))))
            .collect();
        out = triangulate(&flat)?;
    }
    Ok(out)
}

/// A body located from its cues: each cue's model point (where the body's believed pose
/// puts it) and where two or more cameras saw it; each cue is triangulated (with its
/// covariance for unit pixel noise) and the body fitted to them by [`locate`] (flattened where the parameters were, see
/// [`triangulate_flattened`]). Cues seen by fewer than two cameras are skipped.
pub fn locate_cues(cues: &[(Vector3<f64>, Vec<FlatView>)]) -> Result<Located> {
    let mut points = Vec::new();
    for (model, seen) in cues {
        if seen.len() < 2 {
            continue;
        }
        let (p, cov) = triangulate_flattened(seen)?;
        points.push((*model, p, cov));
    }
    locate(&points)
}

/// A camera model: where a point images and how that moves with the point. The
/// orthographic view-parameter camera and the placed pinhole are both one, so a cue is
/// triangulated the same way from either.
pub trait Projection {
    /// The image of `p` (px), or `None` where the model has none (behind a pinhole).
    fn image(&self, p: &Vector3<f64>) -> Option<Vector2<f64>>;
    /// `∂image/∂p` at `p`.
    fn image_jacobian(&self, p: &Vector3<f64>) -> Option<Matrix2x3<f64>>;
}

impl Projection for ViewParameters {
    fn image(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        Some(self.project(p))
    }
    fn image_jacobian(&self, _: &Vector3<f64>) -> Option<Matrix2x3<f64>> {
        Some(self.matrix())
    }
}

/// A pinhole camera placed in the world: its frame's pose and its lens.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacedPinhole {
    /// The world pose of the camera frame.
    pub pose: Isometry3<f64>,
    /// Its intrinsics.
    pub lens: Pinhole,
}

impl Projection for PlacedPinhole {
    fn image(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        project_world(&self.pose, &self.lens, &Point3::from(*p))
    }
    fn image_jacobian(&self, p: &Vector3<f64>) -> Option<Matrix2x3<f64>> {
        let pc = self.pose.inverse_transform_point(&Point3::from(*p));
        let r = self.pose.rotation.to_rotation_matrix().into_inner();
        point_jacobian(&self.lens, &pc).map(|j| j * r.transpose())
    }
}

/// A point triangulated from its images.
#[derive(Debug, Clone, PartialEq)]
pub struct Triangulation {
    /// The point.
    pub point: Vector3<f64>,
    /// Its covariance for unit pixel noise, `(AᵀA)⁻¹` at the solution (times σ² for
    /// noise σ px).
    pub covariance: Matrix3<f64>,
    /// Gauss–Newton iterations taken.
    pub iterations: usize,
    /// RMS reprojection residual (px).
    pub rms: f64,
}

/// The point that best explains its images in two or more cameras of any model, by
/// Gauss–Newton from `start` (which must image in every camera): one step for
/// orthographic cameras, a few for pinholes. A step that would put the point behind a
/// camera is halved.
pub fn triangulate_with(
    views: &[(&dyn Projection, Vector2<f64>)],
    start: Vector3<f64>,
) -> Result<Triangulation> {
    let fail = |reason: String| Error::Estimation {
        what: "cue position",
        reason,
    };
    if views.len() < 2 {
        return Err(fail(format!("{} camera(s): at least 2", views.len())));
    }
    let normal = |p: &Vector3<f64>| -> Option<(Matrix3<f64>, Vector3<f64>, f64)> {
        let mut ata = Matrix3::zeros();
        let mut atr = Vector3::zeros();
        let mut cost = 0.0;
        for (cam, y) in views {
            let (f, a) = (cam.image(p)?, cam.image_jacobian(p)?);
            let r = y - f;
            ata += a.transpose() * a;
            atr += a.transpose() * r;
            cost += r.norm_squared();
        }
        Some((ata, atr, cost))
    };
    let mut p = start;
    let Some((mut ata, mut atr, mut cost)) = normal(&p) else {
        return Err(fail(
            "the start point does not image in every camera (behind one)".into(),
        ));
    };
    let mut iterations = 0;
    while iterations < 50 {
        let delta = ata
            .try_inverse()
            .ok_or_else(|| fail("the cameras look along one direction: no depth".into()))?
            * atr;
        if !delta.iter().all(|v| v.is_finite()) {
            return Err(fail("not finite".into()));
        }
        let mut step = 1.0;
        let next = loop {
            let cand = p + delta * step;
            if let Some(n) = normal(&cand) {
                break Some((cand, n));
            }
            step /= 2.0;
            if step < 1e-6 {
                break None;
            }
        };
        let Some((cand, n)) = next else {
            return Err(fail("every step puts the point behind a camera".into()));
        };
        iterations += 1;
        p = cand;
        (ata, atr, cost) = n;
        if (delta * step).norm() < 1e-12 * (1.0 + p.norm()) {
            break;
        }
    }
    let covariance = ata
        .try_inverse()
        .ok_or_else(|| fail("the cameras look along one direction: no depth".into()))?;
    Ok(Triangulation {
        point: p,
        covariance,
        iterations,
        rms: (cost / (2 * views.len()) as f64).sqrt(),
    })
}

/// How much a sample counts: camera-space manipulation weights the samples near where
/// the work is, and the recent ones, above the rest.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Weighting {
    /// `(target, length)`: a sample whose point is `d` from `target` weighs
    /// `1/(1 + (d/length)²)`.
    pub near: Option<(Vector3<f64>, f64)>,
    /// A sample `age` s old weighs `2^(−age/half_life)`.
    pub half_life: Option<f64>,
}

impl Weighting {
    /// The weight of a sample at `point`, `age` s old.
    pub fn weight(&self, point: &Vector3<f64>, age: f64) -> f64 {
        let near = self.near.map_or(1.0, |(t, l)| {
            let d = (point - t).norm() / l;
            1.0 / (1.0 + d * d)
        });
        let recent = self
            .half_life
            .map_or(1.0, |h| (-age.max(0.0) / h * std::f64::consts::LN_2).exp());
        near * recent
    }

    /// Fails unless the length and the half-life are positive and finite.
    pub fn check(&self) -> Result<()> {
        let bad = |v: f64| !(v.is_finite() && v > 0.0);
        if self
            .near
            .is_some_and(|(t, l)| bad(l) || !t.iter().all(|v| v.is_finite()))
            || self.half_life.is_some_and(bad)
        {
            return Err(Error::Invalid(
                "sample weighting: `near` needs a finite target and a positive length, `half_life` a positive time".into(),
            ));
        }
        Ok(())
    }
}

/// Which predicted image each detected dot is: for every dot, the index of the predicted
/// point it is, when that point is its nearest, it is that point's nearest dot, they lie
/// within `gate` px, and the next nearest point is more than twice as far (a dot between
/// two predictions is left unlabelled rather than guessed).
pub fn label(predicted: &[Vector2<f64>], dots: &[Vector2<f64>], gate: f64) -> Vec<Option<usize>> {
    let nearest = |from: &Vector2<f64>, to: &[Vector2<f64>]| -> Option<(usize, f64, f64)> {
        let mut best: Option<(usize, f64, f64)> = None;
        for (k, t) in to.iter().enumerate() {
            let d = (t - from).norm();
            best = match best {
                None => Some((k, d, f64::INFINITY)),
                Some((_, d1, _)) if d < d1 => Some((k, d, d1)),
                Some((b, d1, d2)) => Some((b, d1, d2.min(d))),
            };
        }
        best
    };
    dots.iter()
        .enumerate()
        .map(|(i, dot)| {
            let (k, d1, d2) = nearest(dot, predicted)?;
            let mutual = nearest(&predicted[k], dots).is_some_and(|(j, _, _)| j == i);
            (mutual && d1 <= gate && d2 > 2.0 * d1).then_some(k)
        })
        .collect()
}

/// One image of a robot for estimating its camera's view parameters: the unique cues
/// seen (each a sample), the dots (non-unique cues) found, the robot's non-unique cues
/// where its nominal kinematics put them, and the image's weight.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CueImage {
    /// Unique cues: nominal point and where it was seen.
    pub unique: Vec<Sample>,
    /// Non-unique dots found (px).
    pub dots: Vec<Vector2<f64>>,
    /// The nominal points of the non-unique cues that may be among the dots.
    pub candidates: Vec<Vector3<f64>>,
    /// The image's weight `W_i`.
    pub weight: f64,
}

/// Skaar's flattening: a pinhole's image made orthographic, knowing roughly how far
/// the camera is from the work. A point `Δz` deeper than the reference along the
/// camera's optical axis images `Z/(Z + Δz)` times as far from the principal point as
/// the orthographic model would put it; scaling its image by `(Z + Δz)/Z` about the
/// principal point undoes that, so the six parameters fit a region far wider than the
/// orthographic model alone. The axis comes from the current parameters; an error in the
/// distance or the principal point leaves a residual that is that error's fraction of
/// the perspective effect, or affine (absorbed by the parameters).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flattening {
    /// The camera's distance from `reference` along its optical axis (m), roughly.
    pub distance: f64,
    /// The principal point (px); the image centre will do.
    pub principal: Vector2<f64>,
    /// The point the distance is to (the arm's frame): where the work is.
    pub reference: Vector3<f64>,
}

impl Flattening {
    /// Fails unless the distance is positive and everything finite.
    pub fn check(&self) -> Result<()> {
        let finite = self
            .principal
            .iter()
            .chain(self.reference.iter())
            .all(|v| v.is_finite());
        if !(self.distance.is_finite() && self.distance > 0.0 && finite) {
            return Err(Error::Invalid(format!(
                "flattening: the camera's distance must be positive (m), got {}",
                self.distance
            )));
        }
        Ok(())
    }

    /// The image of `p` seen at `px`, flattened with the optical axis of `c`.
    pub fn flatten(&self, c: &ViewParameters, p: &Vector3<f64>, px: &Vector2<f64>) -> Vector2<f64> {
        let depth = self.distance + c.axis().dot(&(p - self.reference));
        self.principal + (px - self.principal) * (depth / self.distance)
    }

    /// Where a pinhole sees `p` whose flattened image is `flat`: [`Flattening::flatten`]
    /// undone.
    pub fn unflatten(
        &self,
        c: &ViewParameters,
        p: &Vector3<f64>,
        flat: &Vector2<f64>,
    ) -> Vector2<f64> {
        let depth = self.distance + c.axis().dot(&(p - self.reference));
        self.principal + (flat - self.principal) * (self.distance / depth)
    }

    /// `samples` flattened with the optical axis of `c`.
    pub fn samples(&self, c: &ViewParameters, samples: &[Sample]) -> Vec<Sample> {
        samples
            .iter()
            .map(|(p, px)| (*p, self.flatten(c, p, px)))
            .collect()
    }
}

/// What the staged estimate found.
#[derive(Debug, Clone, PartialEq)]
pub struct StagedEstimate {
    /// The estimate from every cue.
    pub estimate: ViewEstimate,
    /// The estimate from the unique cues only (the first stage).
    pub unique: ViewEstimate,
    /// Dots labelled and used.
    pub labelled: usize,
    /// Dots found.
    pub dots: usize,
    /// The flattening the estimate was fitted with: the images it maps to are flattened
    /// so.
    pub flattening: Option<Flattening>,
}

/// The staged estimate of camera-space manipulation: the view parameters from the unique
/// cues first (from `start` when given, else the linear initialisation), then every dot
/// labelled by where those parameters predict the non-unique cues (within `gate` px, see
/// [`label`]), then all of them together, each sample weighted by its image's weight;
/// with `flattening`, the samples are then flattened with the fitted parameters' axis
/// and the parameters refitted, three times.
pub fn estimate_staged(
    images: &[CueImage],
    gate: f64,
    start: Option<ViewParameters>,
    flattening: Option<&Flattening>,
) -> Result<StagedEstimate> {
    if let Some(f) = flattening {
        f.check()?;
    }
    if !(gate.is_finite() && gate > 0.0) {
        return Err(Error::Invalid(format!(
            "view parameters: the labelling gate must be a positive number of pixels, got {gate}"
        )));
    }
    let mut samples: Vec<Sample> = Vec::new();
    let mut weights = Vec::new();
    for im in images {
        samples.extend_from_slice(&im.unique);
        weights.extend(std::iter::repeat_n(im.weight, im.unique.len()));
    }
    let first = match start {
        Some(c) => refine(&samples, Some(&weights), c)?,
        None => refine(&samples, Some(&weights), initialise(&samples)?)?,
    };
    // Dots are predicted through the unique cues' parameters, flattened like the final
    // fit when it will be (else the perspective the model leaves out shifts the
    // predictions), then taken back to the raw image where the dots are.
    let mut labeller = first.c;
    if let Some(f) = flattening {
        for _ in 0..3 {
            labeller = refine(&f.samples(&labeller, &samples), Some(&weights), labeller)?.c;
        }
    }
    let (mut labelled, mut dots) = (0, 0);
    let mut predicted = Vec::new();
    for im in images {
        dots += im.dots.len();
        predicted.clear();
        predicted.extend(im.candidates.iter().map(|p| {
            let flat = labeller.project(p);
            flattening.map_or(flat, |f| f.unflatten(&labeller, p, &flat))
        }));
        for (d, l) in im.dots.iter().zip(label(&predicted, &im.dots, gate)) {
            if let Some(k) = l {
                samples.push((im.candidates[k], *d));
                weights.push(im.weight);
                labelled += 1;
            }
        }
    }
    let mut estimate = if labelled > 0 {
        refine(&samples, Some(&weights), first.c)?
    } else {
        first.clone()
    };
    if let Some(f) = flattening {
        for _ in 0..3 {
            let flat = f.samples(&estimate.c, &samples);
            estimate = refine(&flat, Some(&weights), estimate.c)?;
        }
    }
    Ok(StagedEstimate {
        estimate,
        unique: first,
        labelled,
        dots,
        flattening: flattening.copied(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    const TRUE: ViewParameters = ViewParameters([1.2, 0.3, -0.4, 0.5, 320.0, 240.0]);

    /// The 27-point grid {−50, 0, 50}³, X outer, Y middle, Z inner.
    fn grid() -> Vec<Vector3<f64>> {
        let v = [-50.0, 0.0, 50.0];
        let mut out = Vec::new();
        for x in v {
            for y in v {
                for z in v {
                    out.push(Vector3::new(x, y, z));
                }
            }
        }
        out
    }

    fn samples(c: &ViewParameters) -> Vec<Sample> {
        grid().into_iter().map(|p| (p, c.project(&p))).collect()
    }

    /// The model is `s Rᵀ[0:2] P + (C5, C6)`; the first three images of the grid.
    #[test]
    fn the_model_is_a_scaled_orthographic_camera() {
        let s = TRUE.scale();
        assert!((s - 1.94).abs() < 1e-12);
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(1.2, 0.3, -0.4, 0.5));
        let rt = q.to_rotation_matrix().matrix().transpose();
        for p in grid() {
            let want = Vector2::new(
                s * rt.row(0).dot(&p.transpose()) + 320.0,
                s * rt.row(1).dot(&p.transpose()) + 240.0,
            );
            assert!((TRUE.project(&p) - want).norm() < 3e-13);
        }
        let first: Vec<Vector2<f64>> = grid()[..3].iter().map(|p| TRUE.project(p)).collect();
        for (a, b) in first
            .iter()
            .zip([(153.0, 233.0), (216.0, 249.0), (279.0, 265.0)])
        {
            assert!((a.x - b.0).abs() < 1e-9 && (a.y - b.1).abs() < 1e-9, "{a}");
        }
        // The Jacobian against central differences.
        let p = Vector3::new(10.0, -20.0, 30.0);
        let j = TRUE.jacobian(&p);
        for k in 0..6 {
            let mut a = TRUE.0;
            let mut b = TRUE.0;
            a[k] += 1e-6;
            b[k] -= 1e-6;
            let d = (ViewParameters(a).project(&p) - ViewParameters(b).project(&p)) / 2e-6;
            assert!((d - j.column(k)).norm() < 4e-6, "{k}");
        }
    }

    /// T4.2: the linear fit recovers C to 1e-13; Gauss–Newton from C + (0.1, −0.1, 0.1,
    /// 0.1, 5, −5) takes steps 7.0736, 1.303e-2, 2.647e-5, 5.5e-11 and ends within 1e-9.
    #[test]
    fn noise_free_samples_give_the_camera_back() {
        let s = samples(&TRUE);
        let c = initialise(&s).unwrap();
        for (a, b) in c.0.iter().zip(TRUE.0) {
            assert!((a - b).abs() < 1e-11, "{c:?}");
        }
        let mut start = TRUE.0;
        for (v, d) in start.iter_mut().zip([0.1, -0.1, 0.1, 0.1, 5.0, -5.0]) {
            *v += d;
        }
        let e = refine(&s, None, ViewParameters(start)).unwrap();
        let want = [7.0736, 1.303e-2, 2.647e-5, 5.5e-11];
        for (a, b) in e.steps.iter().zip(want) {
            assert!((a - b).abs() < 2e-3 * b.max(1e-10) + 1e-11, "{:?}", e.steps);
        }
        for (a, b) in e.c.0.iter().zip(TRUE.0) {
            assert!((a - b).abs() < 1e-9, "{:?}", e.c);
        }
        // −C images alike: canonicalised to C1 ≥ 0.
        let neg = ViewParameters([-1.2, -0.3, 0.4, -0.5, 320.0, 240.0]);
        assert_eq!(neg.canonical(), TRUE);
        assert!(
            (neg.project(&Vector3::new(1.0, 2.0, 3.0))
                - TRUE.project(&Vector3::new(1.0, 2.0, 3.0)))
            .norm()
                < 1e-12
        );
    }

    /// T4.3: with σ = 0.5 px the predicted standard deviations, and 1000 trials' empirical
    /// ones within 10 % of them.
    #[test]
    fn noisy_samples_scatter_as_predicted() {
        let clean = samples(&TRUE);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let want = [
            6.3568e-4, 8.1841e-4, 8.1841e-4, 6.3568e-4, 0.096225, 0.096225,
        ];
        let trials = 1000;
        let mut sum = [0.0; 6];
        let mut sq = [0.0; 6];
        for _ in 0..trials {
            let noisy: Vec<Sample> = clean
                .iter()
                .map(|(p, o)| {
                    let (a, b) = crate::vision::standard_normal_pair(&mut rng);
                    (*p, o + Vector2::new(a, b) * 0.5)
                })
                .collect();
            let e = estimate(&noisy, None).unwrap();
            for k in 0..6 {
                let d = e.c.0[k] - TRUE.0[k];
                sum[k] += d;
                sq[k] += d * d;
            }
        }
        for k in 0..6 {
            let mean = sum[k] / trials as f64;
            let std = (sq[k] / trials as f64 - mean * mean).sqrt();
            assert!(
                (std / want[k] - 1.0).abs() < 0.1,
                "C{}: {std} vs {}",
                k + 1,
                want[k]
            );
        }
        // The prediction from J at the truth for σ = 0.5.
        let mut jtj = nalgebra::Matrix6::zeros();
        for (p, _) in &clean {
            let j = TRUE.jacobian(p);
            jtj += j.transpose() * j;
        }
        let cov = jtj.try_inverse().unwrap() * 0.25;
        for k in 0..6 {
            assert!((cov[(k, k)].sqrt() / want[k] - 1.0).abs() < 1e-4, "{k}");
        }
    }

    /// Coplanar points: a camera and its reflection image the Z = 0 grid alike (and
    /// differ by up to 126 px in a coordinate off it), so estimating from them is refused.
    #[test]
    fn coplanar_points_are_refused() {
        let reflected = ViewParameters([1.2, -0.3, 0.4, 0.5, 320.0, 240.0]);
        let mut most: f64 = 0.0;
        for p in grid() {
            let d = (TRUE.project(&p) - reflected.project(&p)).amax();
            if p.z == 0.0 {
                assert!(d < 1e-12);
            }
            most = most.max(d);
        }
        assert!((most - 126.0).abs() < 1.0, "{most}");
        let flat: Vec<Sample> = samples(&TRUE)
            .into_iter()
            .filter(|s| s.0.z == 0.0)
            .collect();
        let e = estimate(&flat, None).unwrap_err().to_string();
        assert!(e.contains("one plane"), "{e}");
    }

    /// T4.4: a point from two and three cameras, exact, and its standard deviations for
    /// σ = 0.5 px.
    #[test]
    fn a_point_from_two_or_three_cameras() {
        let cams = [
            TRUE,
            ViewParameters([0.8, -0.5, 0.3, 0.2, 300.0, 250.0]),
            ViewParameters([1.0, 0.2, 0.6, -0.4, 310.0, 230.0]),
        ];
        let p = Vector3::new(10.0, -20.0, 30.0);
        let seen: Vec<(ViewParameters, Vector2<f64>)> =
            cams.iter().map(|c| (*c, c.project(&p))).collect();
        for (s, want) in seen
            .iter()
            .zip([(349.8, 210.0), (286.8, 214.6), (285.6, 214.8)])
        {
            assert!(
                (s.1.x - want.0).abs() < 1e-9 && (s.1.y - want.1).abs() < 1e-9,
                "{}",
                s.1
            );
        }
        for (m, want) in [
            (2, [0.28737, 0.40126, 0.40350]),
            (3, [0.21058, 0.26752, 0.26424]),
        ] {
            let (q, cov) = triangulate(&seen[..m]).unwrap();
            assert!((q - p).norm() < 1e-12, "{q}");
            for k in 0..3 {
                let std = (cov[(k, k)] * 0.25).sqrt();
                assert!((std - want[k]).abs() < 1e-5, "{m}: {std}");
            }
        }
        assert!(triangulate(&seen[..1]).is_err());
    }

    /// The three pinholes of T4.5: f = 800 px, principal point 0, each at `c` looking at
    /// the origin with `x = normalize(z × (0, 0, 1))`, `y = z × x`.
    fn pinholes() -> Vec<PlacedPinhole> {
        let lens = Pinhole::new(800.0, 800.0, 0.0, 0.0, 640, 480).unwrap();
        [
            Vector3::new(1000.0, 0.0, 200.0),
            Vector3::new(0.0, 1000.0, 200.0),
            Vector3::new(-700.0, -700.0, 500.0),
        ]
        .into_iter()
        .map(|c| {
            let z = (-c).normalize();
            let x = z.cross(&Vector3::z()).normalize();
            let y = z.cross(&x);
            let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
            PlacedPinhole {
                pose: Isometry3::from_parts(c.into(), UnitQuaternion::from_rotation_matrix(&r)),
                lens,
            }
        })
        .collect()
    }

    /// T4.5: the point (10, −20, 30) images as the reference says in each pinhole, and
    /// Gauss–Newton from the origin recovers it from two cameras in 5 iterations and from
    /// three in 4, give or take the one that finds the step below 1e-12 of the point.
    #[test]
    fn a_point_from_pinholes() {
        let cams = pinholes();
        let p = Vector3::new(10.0, -20.0, 30.0);
        let px: Vec<Vector2<f64>> = cams.iter().map(|c| c.image(&p).unwrap()).collect();
        for (got, want) in px.iter().zip([
            (-15.93443598, -21.875),
            (-7.74044708, -25.80645161),
            (15.58051703, -17.32645755),
        ]) {
            assert!(
                (got.x - want.0).abs() < 1e-8 && (got.y - want.1).abs() < 1e-8,
                "{got}"
            );
        }
        // The pinhole's Jacobian against central differences.
        let j = cams[2].image_jacobian(&p).unwrap();
        for k in 0..3 {
            let mut d = Vector3::zeros();
            d[k] = 1e-4;
            let fd = (cams[2].image(&(p + d)).unwrap() - cams[2].image(&(p - d)).unwrap()) / 2e-4;
            assert!((fd - j.column(k)).norm() < 1e-8, "{fd} vs {}", j.column(k));
        }
        for (m, iterations) in [(2, 5), (3, 4)] {
            let views: Vec<(&dyn Projection, Vector2<f64>)> = cams[..m]
                .iter()
                .zip(&px)
                .map(|(c, y)| (c as &dyn Projection, *y))
                .collect();
            let t = triangulate_with(&views, Vector3::zeros()).unwrap();
            // The cameras sit 1000 away: their coordinates carry 1e-13 of rounding.
            assert!((t.point - p).norm() < 1e-12, "{m}: {}", t.point);
            assert!(t.rms < 1e-12);
            assert!(
                t.iterations.abs_diff(iterations) <= 1,
                "{m} cameras: {} iterations",
                t.iterations
            );
        }
    }

    /// The same Gauss–Newton on orthographic cameras is the linear triangulation, in one
    /// step (and a second that finds nothing left to do), with the same covariance.
    #[test]
    fn gauss_newton_on_view_parameters_is_the_linear_solution() {
        let cams = [
            TRUE,
            ViewParameters([0.8, -0.5, 0.3, 0.2, 300.0, 250.0]),
            ViewParameters([1.0, 0.2, 0.6, -0.4, 310.0, 230.0]),
        ];
        let p = Vector3::new(10.0, -20.0, 30.0);
        let views: Vec<(&dyn Projection, Vector2<f64>)> = cams
            .iter()
            .map(|c| (c as &dyn Projection, c.project(&p)))
            .collect();
        let t = triangulate_with(&views, Vector3::new(500.0, 0.0, -300.0)).unwrap();
        let linear: Vec<(ViewParameters, Vector2<f64>)> =
            cams.iter().map(|c| (*c, c.project(&p))).collect();
        let (q, cov) = triangulate(&linear).unwrap();
        assert!((t.point - p).norm() < 1e-10 && (q - p).norm() < 1e-12);
        assert!((t.covariance - cov).norm() < 1e-15);
        assert!(t.iterations <= 2, "{}", t.iterations);
    }

    /// Dots are labelled by their nearest prediction when it is unambiguous: a dot between
    /// two predictions, or past the gate, is not labelled.
    #[test]
    fn dots_are_labelled_by_the_nearest_prediction() {
        let predicted = [
            Vector2::new(100.0, 100.0),
            Vector2::new(200.0, 100.0),
            Vector2::new(150.0, 300.0),
        ];
        let dots = [
            Vector2::new(203.0, 98.0),  // the second, 3.6 px off
            Vector2::new(101.0, 101.0), // the first
            Vector2::new(150.0, 200.0), // 100 px from anything: past the gate
            Vector2::new(175.0, 300.0), // 25 px from the third, past the gate
        ];
        assert_eq!(
            label(&predicted, &dots, 10.0),
            vec![Some(1), Some(0), None, None]
        );
        // Halfway between two predictions: no label even with a wide gate.
        let between = [Vector2::new(150.0, 100.0)];
        assert_eq!(label(&predicted, &between, 80.0), vec![None]);
        // Two dots near one prediction: only its nearest gets it.
        let two = [Vector2::new(101.0, 100.0), Vector2::new(99.0, 102.0)];
        assert_eq!(label(&predicted, &two, 10.0), vec![Some(0), None]);
    }

    /// The staged estimate: four unique cues per image (too few alone for a sharp
    /// estimate), the non-unique ones labelled through the first stage's parameters, and
    /// the final estimate from all of them better than the unique cues' alone, with every
    /// dot labelled correctly.
    #[test]
    fn the_staged_estimate_labels_the_dots_and_uses_them() {
        use rand::RngExt;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise = 0.5;
        let mut gauss = || crate::vision::standard_normal_pair(&mut rng).0 * noise;
        let pts = grid();
        let mut images = Vec::new();
        let mut order = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for shift in [-5.0, 0.0, 5.0] {
            let moved: Vec<Vector3<f64>> = pts
                .iter()
                .map(|p| p + Vector3::new(shift, 0.0, 0.0))
                .collect();
            let seen = |p: &Vector3<f64>, g: &mut dyn FnMut() -> f64| {
                TRUE.project(p) + Vector2::new(g(), g())
            };
            let unique: Vec<Sample> = moved[..4]
                .iter()
                .map(|p| (*p, seen(p, &mut gauss)))
                .collect();
            let mut dots: Vec<(usize, Vector2<f64>)> = moved[4..]
                .iter()
                .enumerate()
                .map(|(k, p)| (k, seen(p, &mut gauss)))
                .collect();
            // A detector's order says nothing about which dot is which.
            for i in (1..dots.len()).rev() {
                dots.swap(i, order.random_range(0..=i));
            }
            images.push((
                CueImage {
                    unique,
                    dots: dots.iter().map(|d| d.1).collect(),
                    candidates: moved[4..].to_vec(),
                    weight: 1.0,
                },
                dots.iter().map(|d| d.0).collect::<Vec<usize>>(),
            ));
        }
        let only: Vec<CueImage> = images.iter().map(|i| i.0.clone()).collect();
        let staged = estimate_staged(&only, 5.0, None, None).unwrap();
        assert_eq!(staged.dots, 3 * 23);
        assert_eq!(staged.labelled, 3 * 23);
        for (im, truth) in &images {
            let predicted: Vec<Vector2<f64>> = im
                .candidates
                .iter()
                .map(|p| staged.unique.c.project(p))
                .collect();
            let labels = label(&predicted, &im.dots, 5.0);
            assert_eq!(labels, truth.iter().map(|&k| Some(k)).collect::<Vec<_>>());
        }
        let err = |c: &ViewParameters| {
            c.0.iter()
                .zip(TRUE.0)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        assert!(staged.estimate.rms < 1.0, "{}", staged.estimate.rms);
        assert!(
            err(&staged.estimate.c) < err(&staged.unique.c),
            "{} vs {}",
            err(&staged.estimate.c),
            err(&staged.unique.c)
        );
        // Each C1..C4's predicted deviation shrinks with the labelled dots.
        for k in 0..4 {
            assert!(staged.estimate.std[k] < 0.5 * staged.unique.std[k]);
        }
        assert!(estimate_staged(&only, 0.0, None, None).is_err());
    }

    /// Weights favour samples near the target and recent ones.
    #[test]
    fn weights_by_distance_and_age() {
        let w = Weighting {
            near: Some((Vector3::new(1.0, 0.0, 0.0), 0.1)),
            half_life: Some(2.0),
        };
        assert!((w.weight(&Vector3::new(1.0, 0.0, 0.0), 0.0) - 1.0).abs() < 1e-15);
        // d = ℓ halves it, and so does one half-life.
        assert!((w.weight(&Vector3::new(1.1, 0.0, 0.0), 0.0) - 0.5).abs() < 1e-12);
        assert!((w.weight(&Vector3::new(1.0, 0.0, 0.0), 2.0) - 0.5).abs() < 1e-12);
        assert!((w.weight(&Vector3::new(1.0, 0.3, 0.0), 4.0) - 0.1 * 0.25).abs() < 1e-12);
        assert!(w.check().is_ok());
        assert!(Weighting {
            near: None,
            half_life: Some(0.0)
        }
        .check()
        .is_err());
    }

    /// A body moved by a known motion is located back exactly; its covariance for four
    /// points of equal isotropic variance σ² is σ²/4 on translation, and the rotation's
    /// about the centroid is σ² (Σ |p − c|² I − Σ (p − c)(p − c)ᵀ)⁻¹, as by hand.
    #[test]
    fn a_body_is_located_from_its_points() {
        let model = [
            Vector3::new(0.1, 0.0, 0.0),
            Vector3::new(-0.1, 0.0, 0.0),
            Vector3::new(0.0, 0.1, 0.0),
            Vector3::new(0.0, 0.0, 0.1),
        ];
        let motion = Isometry3::from_parts(
            nalgebra::Translation3::new(0.01, -0.02, 0.3),
            UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
        );
        let s2 = 1e-6;
        let pts: Vec<_> = model
            .iter()
            .map(|m| {
                (
                    *m,
                    (motion * Point3::from(*m)).coords,
                    Matrix3::identity() * s2,
                )
            })
            .collect();
        let l = locate(&pts).unwrap();
        assert!((l.motion.translation.vector - motion.translation.vector).norm() < 1e-12);
        assert!(l.motion.rotation.angle_to(&motion.rotation) < 1e-12);
        assert!(l.rms < 1e-12);
        for k in 0..3 {
            assert!((l.covariance[(k, k)] - s2 / 4.0).abs() < 1e-15);
        }
        let c = pts.iter().map(|p| p.1).sum::<Vector3<f64>>() / 4.0;
        let mut m = Matrix3::zeros();
        for p in &pts {
            let d = p.1 - c;
            m += Matrix3::identity() * d.norm_squared() - d * d.transpose();
        }
        let rot = m.try_inverse().unwrap() * s2;
        let got = l.covariance.fixed_view::<3, 3>(3, 3).into_owned();
        assert!(
            (got - rot).norm() < 1e-12 * rot.norm().max(1.0),
            "{got} vs {rot}"
        );
        // Two points: a translation, its rotation unknown.
        let two = locate(&pts[..2]).unwrap();
        assert!(two.covariance[(3, 3)].is_infinite());
        assert!((two.covariance[(0, 0)] - s2 / 2.0).abs() < 1e-15);
        assert!(locate(&[]).is_err());
    }

    /// Flattening undoes a pinhole's perspective: a grid imaged by a pinhole at 3 m,
    /// flattened with the true axis and distance, is fitted by the six parameters to
    /// 1e-9 px; unflattening gives the pinhole's image back.
    #[test]
    fn flattening_makes_a_pinhole_orthographic() {
        let lens = Pinhole::new(2500.0, 2500.0, 640.0, 512.0, 1280, 1024).unwrap();
        let eye = Vector3::new(0.0, -3.0, 0.5);
        let z = (-eye).normalize();
        let x = z.cross(&Vector3::z()).normalize();
        let y = z.cross(&x);
        let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        let cam = PlacedPinhole {
            pose: Isometry3::from_parts(eye.into(), UnitQuaternion::from_rotation_matrix(&r)),
            lens,
        };
        let pts: Vec<Vector3<f64>> = grid().iter().map(|p| p * 0.002).collect();
        let raw: Vec<Sample> = pts.iter().map(|p| (*p, cam.image(p).unwrap())).collect();
        let plain = estimate(&raw, None).unwrap();
        let f = Flattening {
            distance: eye.norm(),
            principal: Vector2::new(640.0, 512.0),
            reference: Vector3::zeros(),
        };
        let mut c = plain.c;
        for _ in 0..4 {
            c = refine(&f.samples(&c, &raw), None, c).unwrap().c;
        }
        let flat = refine(&f.samples(&c, &raw), None, c).unwrap();
        assert!(plain.rms > 0.1, "{}", plain.rms);
        assert!(flat.rms < 1e-9, "{}", flat.rms);
        for (p, px) in &raw {
            let back = f.unflatten(&flat.c, p, &flat.c.project(p));
            assert!((back - px).norm() < 1e-8, "{back} vs {px}");
        }
    }
}
