//! Camera-space manipulation's camera: the orthographic model with six view parameters
//! of "Stratified motion planning with camera-space manipulation for finger gaiting"
//! (after Skaar). A camera whose pose and intrinsics are unknown maps a point `P` (in the
//! robot's frame) to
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

use crate::{Error, Result};
use nalgebra::{DMatrix, DVector, Matrix2x3, Matrix3, Rotation3, UnitQuaternion, Vector2, Vector3};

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
}
