//! The pose of a square tag from its four corner pixels: a planar-homography start and
//! Levenberg–Marquardt on SE(3) over the eight reprojection residuals.
//!
//! A plane seen small or far is ambiguous: the tag and its mirror image about the line
//! of sight image almost alike, so the reprojection error has two minima and pixel noise
//! decides which is lower. Without a prior the estimator refines both and keeps the lower
//! (the maximum-likelihood choice); a tracker should pass its previous pose as `initial`.

use super::camera::{pose_jacobian, project, Pinhole, MIN_DEPTH};
use super::tag::tag_corners;
use crate::math::{exp_se3, pose_error};
use crate::{Error, Result};
use nalgebra::{
    Isometry3, Matrix3, Matrix6, Point3, Rotation3, SMatrix, SVector, Translation3, UnitQuaternion,
    Vector2, Vector3, Vector6,
};

/// Most linear solves (accepted or rejected steps) before giving up. From the homography
/// start a handful suffice; the margin covers starts tens of degrees off.
pub const PNP_MAX_ITERATIONS: usize = 100;

/// Converged when a step moves the pose by less than this (rad, and m relative to the
/// distance): what is left of a noise-free fit at the rounding floor.
const STEP_TOLERANCE: f64 = 1e-12;

/// Converged, with noisy corners, when the step's predicted cost decrease is below this
/// fraction of the cost, i.e. the step moves the image by under 1e-6 of the residual.
/// Along any direction the pose is then within about 1e-6 of its noise standard
/// deviation (which is residual-sized over the Jacobian's gain) of the minimum. Finer
/// steps are below what the cost resolves (it is known to about 1e-12 relative:
/// residuals of 0.1 px are differences of coordinates of a few hundred pixels), so they
/// only get rejected while the damping grows.
const GAIN_TOLERANCE: f64 = 1e-12;

/// Three corners whose triangle has less than this fraction of the squared corner spread
/// count as collinear: no pose can be fitted stably through them.
const COLLINEAR_TOLERANCE: f64 = 1e-6;

/// Two local minima closer than this (rad, m) are the same solution.
const DISTINCT_SOLUTIONS: f64 = 1e-6;

/// A tag pose fitted to its corner pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PnpEstimate {
    /// The tag frame in the camera frame.
    pub pose: Isometry3<f64>,
    /// Root mean square of the eight reprojection residuals (px).
    pub rms: f64,
    /// Linear solves of the refinement that produced `pose`, accepted or rejected (1 when
    /// its start was already a minimum).
    pub iterations: usize,
    /// The other minimum of the planar ambiguity and its RMS residual (px), when the
    /// start was the homography and the mirrored start converged elsewhere. An RMS close
    /// to `rms` means the corners cannot tell the two poses apart.
    pub alternative: Option<(Isometry3<f64>, f64)>,
}

/// The pose, in the camera frame, of a square tag of side `size` whose corners (in the
/// order of [`tag_corners`](super::tag_corners)) were detected at `pixels`.
///
/// Without `initial`, the fit starts from the planar homography of the four
/// correspondences decomposed with the intrinsics (exact for noise-free corners); it is
/// refined by Levenberg–Marquardt on the reprojection error with updates `T ← T exp(δ)`,
/// the fit's mirror about the line of sight is refined too, and the lower minimum is
/// returned. With `initial`, only that start is refined.
///
/// Fails on invalid intrinsics or size, non-finite or degenerate corners (three of them
/// collinear), a start that puts a corner behind the camera, or no convergence within
/// [`PNP_MAX_ITERATIONS`].
pub fn estimate_tag_pose(
    intr: &Pinhole,
    size: f64,
    pixels: &[Vector2<f64>; 4],
    initial: Option<Isometry3<f64>>,
) -> Result<PnpEstimate> {
    intr.check()?;
    if !(size.is_finite() && size > 0.0) {
        return Err(Error::Invalid(format!(
            "tag pose: the tag size must be positive and finite, got {size}"
        )));
    }
    check_corners(pixels)?;
    let corners = tag_corners(size);
    if let Some(start) = initial {
        return refine(intr, &corners, pixels, start);
    }
    let first = refine(intr, &corners, pixels, homography_pose(intr, size, pixels)?)?;
    // The mirrored start may leave a corner behind the camera or fail to converge; then
    // there is no second minimum to compare with.
    let second = mirrored(&first.pose)
        .and_then(|start| refine(intr, &corners, pixels, start).ok())
        .filter(|e| pose_error(&first.pose, &e.pose).abs().max() > DISTINCT_SOLUTIONS);
    Ok(match second {
        None => first,
        Some(second) => {
            let (best, other) = if second.rms < first.rms {
                (second, first)
            } else {
                (first, second)
            };
            PnpEstimate {
                alternative: Some((other.pose, other.rms)),
                ..best
            }
        }
    })
}

/// The pose with the tag normal reflected about the line of sight to the tag centre,
/// centre kept: under weak perspective it images like `pose`, so it seeds the other
/// basin of the planar ambiguity. `None` when the tag is seen exactly head-on (the two
/// coincide) or edge-on.
fn mirrored(pose: &Isometry3<f64>) -> Option<Isometry3<f64>> {
    let to_camera = -pose.translation.vector.normalize();
    let normal = pose.rotation * Vector3::z();
    let reflected = to_camera * (2.0 * normal.dot(&to_camera)) - normal;
    let turn = UnitQuaternion::rotation_between(&normal, &reflected)?;
    (turn.angle() > DISTINCT_SOLUTIONS)
        .then(|| Isometry3::from_parts(pose.translation, turn * pose.rotation))
}

/// `σ² (JᵀJ)⁻¹`: the first-order covariance of the right-perturbation error
/// `log(pose⁻¹ · estimate)` (`(v, ω)`, tag frame) under i.i.d. pixel noise of standard
/// deviation `sigma`, with `J` the 8×6 corner Jacobian at `pose`. Fails when a corner is
/// behind the camera or the pose is unobservable.
pub fn tag_pose_covariance(
    intr: &Pinhole,
    size: f64,
    pose: &Isometry3<f64>,
    sigma: f64,
) -> Result<Matrix6<f64>> {
    intr.check()?;
    if !(size.is_finite() && size > 0.0 && sigma.is_finite() && sigma >= 0.0) {
        return Err(Error::Invalid(format!(
            "tag pose covariance: need a positive size and a non-negative σ, got {size} and {sigma}"
        )));
    }
    let j = stacked_jacobian(intr, &tag_corners(size), pose).ok_or_else(|| Error::Estimation {
        what: "tag pose covariance",
        reason: "a corner is behind the camera".into(),
    })?;
    let inv = (j.transpose() * j)
        .cholesky()
        .ok_or_else(|| Error::Estimation {
            what: "tag pose covariance",
            reason: "the pose is unobservable".into(),
        })?
        .inverse();
    Ok(inv * (sigma * sigma))
}

/// Rejects non-finite and (nearly) collinear corners, where the homography and the
/// normal equations are singular.
fn check_corners(pixels: &[Vector2<f64>; 4]) -> Result<()> {
    if pixels.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
        return Err(Error::Estimation {
            what: "tag pose",
            reason: format!("corner pixels must be finite, got {pixels:?}"),
        });
    }
    let mut spread: f64 = 0.0;
    for i in 0..4 {
        for j in i + 1..4 {
            spread = spread.max((pixels[i] - pixels[j]).norm_squared());
        }
    }
    for skip in 0..4 {
        let [a, b, c] = [(skip + 1) % 4, (skip + 2) % 4, (skip + 3) % 4].map(|k| pixels[k]);
        let area2 = (b - a).perp(&(c - a)).abs();
        // `<=` so coincident corners (zero spread) are degenerate too.
        if area2 <= COLLINEAR_TOLERANCE * spread {
            return Err(Error::Estimation {
                what: "tag pose",
                reason: format!(
                    "degenerate corners (three of them collinear or coincident): {:?}",
                    pixels.map(|p| (p.x, p.y))
                ),
            });
        }
    }
    Ok(())
}

/// The pose from the homography between the tag plane and the normalised image plane,
/// which is `λ [r1 r2 t]`.
fn homography_pose(
    intr: &Pinhole,
    size: f64,
    pixels: &[Vector2<f64>; 4],
) -> Result<Isometry3<f64>> {
    // Hartley conditioning: normalised image points centred and scaled to mean norm √2,
    // tag points scaled to the unit square ±1, so the 8×8 system is well balanced.
    let m = pixels.map(|p| intr.normalize(&p));
    let centroid = (m[0] + m[1] + m[2] + m[3]) / 4.0;
    let mean_dist = m.iter().map(|p| (p - centroid).norm()).sum::<f64>() / 4.0;
    let s = std::f64::consts::SQRT_2 / mean_dist;
    let unit = tag_corners(2.0);
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    let mut b = SVector::<f64, 8>::zeros();
    for i in 0..4 {
        let q = (m[i] - centroid) * s;
        let (u, v) = (unit[i].x, unit[i].y);
        // Fixing h33 = 1 is safe: h33 ∝ the tag centre's depth, positive for any tag in
        // front of the camera.
        a.row_mut(2 * i)
            .copy_from_slice(&[u, v, 1.0, 0.0, 0.0, 0.0, -q.x * u, -q.x * v]);
        a.row_mut(2 * i + 1)
            .copy_from_slice(&[0.0, 0.0, 0.0, u, v, 1.0, -q.y * u, -q.y * v]);
        b[2 * i] = q.x;
        b[2 * i + 1] = q.y;
    }
    let h = a.full_piv_lu().solve(&b).ok_or_else(|| Error::Estimation {
        what: "tag pose",
        reason: "the corner homography is singular (degenerate corners)".into(),
    })?;
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], 1.0);
    let denormalise = Matrix3::new(
        1.0 / s,
        0.0,
        centroid.x,
        0.0,
        1.0 / s,
        centroid.y,
        0.0,
        0.0,
        1.0,
    );
    let to_unit = Matrix3::from_diagonal(&Vector3::new(2.0 / size, 2.0 / size, 1.0));
    let hm = denormalise * hn * to_unit;
    let (h1, h2, h3) = (
        hm.column(0).into_owned(),
        hm.column(1).into_owned(),
        hm.column(2).into_owned(),
    );
    let scale = (h1.norm() + h2.norm()) / 2.0;
    let degenerate = || Error::Estimation {
        what: "tag pose",
        reason: "the corner homography is degenerate".into(),
    };
    // Also guards the SVD below, which would not terminate on NaNs.
    if !(hm.iter().all(|x| x.is_finite()) && scale > 0.0 && h3.z != 0.0) {
        return Err(degenerate());
    }
    // Of ±H, the sign that puts the tag in front of the camera.
    let lambda = h3.z.signum() / scale;
    let (r1, r2, t) = (h1 * lambda, h2 * lambda, h3 * lambda);
    // With noise [r1 r2] is not orthonormal; take the nearest rotation (polar factor).
    let svd = Matrix3::from_columns(&[r1, r2, r1.cross(&r2)])
        .try_svd(true, true, f64::EPSILON, 1000)
        .ok_or_else(degenerate)?;
    let (mut u, v_t) = (
        svd.u.ok_or_else(degenerate)?,
        svd.v_t.ok_or_else(degenerate)?,
    );
    if (u * v_t).determinant() < 0.0 {
        u.column_mut(2).neg_mut();
    }
    let r = Rotation3::from_matrix_unchecked(u * v_t);
    let pose = Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_rotation_matrix(&r),
    );
    if tag_corners(size).iter().any(|c| (pose * c).z <= MIN_DEPTH) {
        return Err(Error::Estimation {
            what: "tag pose",
            reason: format!(
                "no tag in front of the camera images at these corners: {:?}",
                pixels.map(|p| (p.x, p.y))
            ),
        });
    }
    Ok(pose)
}

/// Observed minus predicted corner pixels; `None` when a corner is not in front.
fn residuals(
    intr: &Pinhole,
    corners: &[Point3<f64>; 4],
    pixels: &[Vector2<f64>; 4],
    pose: &Isometry3<f64>,
) -> Option<SVector<f64, 8>> {
    let mut r = SVector::<f64, 8>::zeros();
    for i in 0..4 {
        let d = pixels[i] - project(intr, &(pose * corners[i]))?;
        r[2 * i] = d.x;
        r[2 * i + 1] = d.y;
    }
    Some(r)
}

/// The four corners' [`pose_jacobian`]s stacked.
fn stacked_jacobian(
    intr: &Pinhole,
    corners: &[Point3<f64>; 4],
    pose: &Isometry3<f64>,
) -> Option<SMatrix<f64, 8, 6>> {
    let mut j = SMatrix::<f64, 8, 6>::zeros();
    for (i, c) in corners.iter().enumerate() {
        j.fixed_view_mut::<2, 6>(2 * i, 0)
            .copy_from(&pose_jacobian(intr, pose, c)?);
    }
    Some(j)
}

/// Levenberg–Marquardt from `start`: Gauss–Newton on the normal equations with
/// Marquardt damping, steps applied on the right through the exponential.
fn refine(
    intr: &Pinhole,
    corners: &[Point3<f64>; 4],
    pixels: &[Vector2<f64>; 4],
    start: Isometry3<f64>,
) -> Result<PnpEstimate> {
    let behind = || Error::Estimation {
        what: "tag pose",
        reason: "the initial pose puts a corner behind the camera".into(),
    };
    let mut pose = start;
    let mut r = residuals(intr, corners, pixels, &pose).ok_or_else(behind)?;
    let mut cost = r.norm_squared();
    let mut j = stacked_jacobian(intr, corners, &pose).ok_or_else(behind)?;
    // Marquardt's scaling (damping ∝ diag JᵀJ) makes μ unit-free between metres and
    // radians; starting small keeps Gauss–Newton's quadratic convergence near a solution.
    let mut mu = 1e-3;
    // Nielsen's growth factor for consecutive rejections.
    let mut nu = 2.0;
    for iteration in 1..=PNP_MAX_ITERATIONS {
        let jtj = j.transpose() * j;
        let g = j.transpose() * r;
        let floor = 1e-12 * jtj.diagonal().max();
        let mut damped = jtj;
        for k in 0..6 {
            damped[(k, k)] += mu * jtj[(k, k)].max(floor);
        }
        let delta: Vector6<f64> = damped
            .cholesky()
            .ok_or_else(|| Error::Estimation {
                what: "tag pose",
                reason: "the normal equations are singular".into(),
            })?
            .solve(&g);
        // |r − Jδ|² = |r|² − (2δᵀg − δᵀJᵀJδ): the decrease the linear model promises.
        let gain = 2.0 * delta.dot(&g) - delta.dot(&(jtj * delta));
        let dv = delta.fixed_rows::<3>(0).norm();
        let dw = delta.fixed_rows::<3>(3).norm();
        let tiny_step =
            dv <= STEP_TOLERANCE * (1.0 + pose.translation.vector.norm()) && dw <= STEP_TOLERANCE;
        if tiny_step || gain <= GAIN_TOLERANCE * cost {
            return Ok(PnpEstimate {
                pose,
                rms: (cost / 8.0).sqrt(),
                iterations: iteration,
                alternative: None,
            });
        }
        let candidate = pose * exp_se3(&delta);
        match residuals(intr, corners, pixels, &candidate) {
            Some(rc) if rc.norm_squared() <= cost => {
                // Nielsen's update: a tenfold cut on every success and tenfold growth on
                // every failure zigzags far from the minimum; following the gain ratio
                // does not.
                let rho = (cost - rc.norm_squared()) / gain;
                mu *= (1.0 - (2.0 * rho - 1.0).powi(3)).max(1.0 / 3.0);
                mu = mu.max(1e-15);
                nu = 2.0;
                pose = candidate;
                r = rc;
                cost = rc.norm_squared();
                // All corners are in front (the residuals exist), so the Jacobian does.
                j = stacked_jacobian(intr, corners, &pose).ok_or_else(behind)?;
            }
            _ => {
                mu *= nu;
                nu *= 2.0;
            }
        }
    }
    Err(Error::Estimation {
        what: "tag pose",
        reason: format!(
            "no convergence in {PNP_MAX_ITERATIONS} iterations (RMS residual {:.3} px); \
         the corners may be mislabelled or the initial pose far off",
            (cost / 8.0).sqrt()
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::pose_error;
    use crate::vision::{add_pixel_noise, project_tag, relative_body_pose, tag_visible};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::PI;

    fn vga() -> Pinhole {
        Pinhole::new(800.0, 800.0, 320.0, 240.0, 640, 480).unwrap()
    }

    /// A tag at `t` in the camera frame, facing the camera, tilted by `tilt` (deg) about
    /// `axis` (camera frame) and spun by `spin` (deg) about its own normal.
    fn tag_pose(t: [f64; 3], axis: [f64; 3], tilt: f64, spin: f64) -> Isometry3<f64> {
        let facing = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI);
        let tilt =
            UnitQuaternion::from_scaled_axis(Vector3::from(axis).normalize() * tilt.to_radians());
        let spin = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), spin.to_radians());
        Isometry3::from_parts(Translation3::from(Vector3::from(t)), tilt * facing * spin)
    }

    fn image(intr: &Pinhole, pose: &Isometry3<f64>, size: f64) -> [Vector2<f64>; 4] {
        project_tag(&Isometry3::identity(), intr, pose, size).unwrap()
    }

    /// Largest component of `log(a⁻¹ b)`: metres and radians.
    fn distance(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
        pose_error(a, b).abs().max()
    }

    /// (size, translation, tilt axis, tilt°, spin°).
    type Case = (f64, [f64; 3], [f64; 3], f64, f64);

    /// 0.3 to 3 m, up to 60° of tilt.
    const CASES: [Case; 6] = [
        (0.1, [0.0, 0.0, 0.3], [1.0, 0.0, 0.0], 60.0, 10.0),
        (0.1, [0.1, -0.05, 1.0], [1.0, 1.0, 0.0], 45.0, 30.0),
        (0.2, [-0.4, 0.3, 2.0], [0.0, 1.0, 0.0], 20.0, -70.0),
        (0.1, [0.0, 0.0, 3.0], [1.0, 0.0, 0.0], 0.0, 0.0),
        (0.1, [0.3, -0.2, 3.0], [0.0, 1.0, 0.0], 60.0, 135.0),
        (0.15, [0.05, 0.05, 0.5], [-1.0, 0.3, 0.0], 35.0, 180.0),
    ];

    #[test]
    fn noise_free_recovery_from_the_homography() {
        let k = vga();
        for (n, (size, t, axis, tilt, spin)) in CASES.into_iter().enumerate() {
            let truth = tag_pose(t, axis, tilt, spin);
            assert!(
                tag_visible(&Isometry3::identity(), &k, &truth, size),
                "case {n}"
            );
            let px = image(&k, &truth, size);
            let start = homography_pose(&k, size, &px).unwrap();
            let est = estimate_tag_pose(&k, size, &px, None).unwrap();
            let (e0, e) = (distance(&truth, &start), distance(&truth, &est.pose));
            println!(
                "case {n}: homography error {e0:.2e}, refined {e:.2e}, rms {:.1e} px, {} iterations",
                est.rms, est.iterations
            );
            assert!(e0 < 1e-9, "case {n}: homography start off by {e0}");
            assert!(e < 1e-9, "case {n}: off by {e}");
            assert!(est.rms < 1e-9, "case {n}: rms {}", est.rms);
        }
    }

    #[test]
    fn noise_free_recovery_from_an_initial_guess() {
        let k = vga();
        // 3–5 cm and 2–4° off, in every direction.
        let offsets = [
            Vector6::new(0.03, -0.02, 0.04, 0.05, -0.04, 0.06),
            Vector6::new(-0.05, 0.03, -0.03, -0.06, 0.03, -0.04),
        ];
        for (n, (size, t, axis, tilt, spin)) in CASES.into_iter().enumerate() {
            let truth = tag_pose(t, axis, tilt, spin);
            let px = image(&k, &truth, size);
            for off in &offsets {
                let initial = truth * exp_se3(off);
                let est = estimate_tag_pose(&k, size, &px, Some(initial)).unwrap();
                let e = distance(&truth, &est.pose);
                println!(
                    "case {n}: from a guess, error {e:.2e} in {} iterations",
                    est.iterations
                );
                assert!(e < 1e-9, "case {n}: off by {e}");
            }
        }
    }

    /// σ = 0.5 px on every corner coordinate. The empirical spread of the right error
    /// `log(T⁻¹ T̂)` must match the first-order `σ²(JᵀJ)⁻¹` within ±15 % per component
    /// (the standard error of a std over 2000 trials is 1.6 %), and the mean must be
    /// under a tenth of the std (its standard error is 2.2 % of the std). Both tags
    /// image large enough (160 and 80 px) that the planar ambiguity never flips a trial;
    /// smaller ones are the next test.
    #[test]
    fn monte_carlo_matches_the_first_order_covariance() {
        let k = vga();
        let sigma = 0.5;
        let trials = 2000;
        let configs = [
            (
                0.16,
                tag_pose([0.05, -0.03, 0.8], [1.0, 0.5, 0.0], 30.0, 20.0),
            ),
            (
                0.1,
                tag_pose([-0.1, 0.1, 1.0], [0.0, 1.0, 0.3], 45.0, -40.0),
            ),
        ];
        for (n, (size, truth)) in configs.into_iter().enumerate() {
            let predicted = tag_pose_covariance(&k, size, &truth, sigma)
                .unwrap()
                .diagonal()
                .map(f64::sqrt);
            let clean = image(&k, &truth, size);
            let mut rng = ChaCha8Rng::seed_from_u64(20240601 + n as u64);
            let (mut sum, mut sum2) = (Vector6::zeros(), Vector6::zeros());
            let mut worst_iterations = 0;
            for _ in 0..trials {
                let mut px = clean;
                add_pixel_noise(&mut px, sigma, &mut rng).unwrap();
                let est = estimate_tag_pose(&k, size, &px, None).unwrap();
                worst_iterations = worst_iterations.max(est.iterations);
                let e = pose_error(&truth, &est.pose);
                sum += e;
                sum2 += e.component_mul(&e);
            }
            let nf = trials as f64;
            let mean = sum / nf;
            let std = (sum2 / nf - mean.component_mul(&mean)).map(|v| (v * nf / (nf - 1.0)).sqrt());
            let ratio = std.component_div(&predicted);
            let bias = mean.component_div(&predicted);
            let row = |v: &Vector6<f64>| {
                v.iter()
                    .map(|x| format!("{x:+.4e}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            };
            println!("config {n}: predicted std {}", row(&predicted));
            println!("config {n}: empirical std {}", row(&std));
            println!("config {n}: std ratio     {}", row(&ratio));
            println!("config {n}: mean / std    {}", row(&bias));
            println!("config {n}: at most {worst_iterations} iterations");
            for c in 0..6 {
                assert!(
                    (ratio[c] - 1.0).abs() < 0.15,
                    "config {n}, component {c}: ratio {}",
                    ratio[c]
                );
                assert!(
                    bias[c].abs() < 0.1,
                    "config {n}, component {c}: bias {} std",
                    bias[c]
                );
            }
        }
    }

    /// A 0.1 m tag at 2 m (40 px) under σ = 0.5 px: the mirrored pose often fits the
    /// noisy corners better than the true one. The estimator must return the lower of the
    /// two minima and report the other; a tracker passing the true pose as `initial`
    /// stays in the true basin.
    #[test]
    fn planar_ambiguity_returns_the_lower_minimum() {
        let k = vga();
        let size = 0.1;
        let truth = tag_pose([-0.1, 0.1, 2.0], [0.0, 1.0, 0.3], 45.0, -40.0);
        let clean = image(&k, &truth, size);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let trials = 1000;
        let (mut flips, mut iterations) = (0, 0);
        for n in 0..trials {
            let mut px = clean;
            add_pixel_noise(&mut px, 0.5, &mut rng).unwrap();
            let est = estimate_tag_pose(&k, size, &px, None).unwrap();
            let tracked = estimate_tag_pose(&k, size, &px, Some(truth)).unwrap();
            iterations = iterations.max(est.iterations);
            assert!(
                est.rms <= tracked.rms + 1e-9,
                "trial {n}: {} > {}",
                est.rms,
                tracked.rms
            );
            let (alt, alt_rms) = est
                .alternative
                .expect("a tilted tag has a mirrored minimum");
            assert!(alt_rms >= est.rms);
            // Tracked from the truth, the fit stays within a few first-order stds.
            let e = pose_error(&truth, &tracked.pose);
            assert!(
                e.fixed_rows::<3>(3).norm() < 0.2,
                "trial {n}: tracked off by {e}"
            );
            if pose_error(&truth, &est.pose).fixed_rows::<3>(3).norm() > 0.2 {
                flips += 1;
                // Then the reported alternative is the true-basin minimum.
                assert!(distance(&alt, &tracked.pose) < 1e-6, "trial {n}");
            } else {
                assert!(distance(&est.pose, &tracked.pose) < 1e-6, "trial {n}");
            }
        }
        println!("planar ambiguity: {flips}/{trials} flipped, at most {iterations} iterations");
        // A statistic of the seeded stream, not a bound of the method: 14 % of these
        // trials fit the mirror better.
        assert!(flips > 0 && flips < trials / 4);
    }

    #[test]
    fn relative_pose_from_two_estimates() {
        let k = vga();
        let cam = Isometry3::translation(0.0, 0.0, -1.0);
        let world_a = exp_se3(&Vector6::new(-0.1, 0.0, 0.0, 0.0, 0.0, 0.3));
        let world_b = exp_se3(&Vector6::new(0.12, 0.05, 0.1, 0.1, -0.1, -0.2));
        // Tags on the bodies' faces turned toward the camera.
        let offset_a = Isometry3::from_parts(
            Translation3::new(0.0, 0.02, -0.05),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
        );
        let offset_b = Isometry3::from_parts(
            Translation3::new(0.01, 0.0, -0.04),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI * 0.95),
        );
        let size = 0.08;
        let estimate = |body: &Isometry3<f64>, offset: &Isometry3<f64>| {
            let tag = body * offset;
            assert!(tag_visible(&cam, &k, &tag, size));
            let px = project_tag(&cam, &k, &tag, size).unwrap();
            estimate_tag_pose(&k, size, &px, None).unwrap().pose
        };
        let a = estimate(&world_a, &offset_a);
        let b = estimate(&world_b, &offset_b);
        let got = relative_body_pose(&a, &offset_a, &b, &offset_b);
        assert!(distance(&(world_a.inverse() * world_b), &got) < 1e-9);
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let k = vga();
        let v = |x, y| Vector2::new(x, y);
        let collinear = [
            v(100.0, 100.0),
            v(200.0, 100.0),
            v(300.0, 100.0),
            v(400.0, 100.0),
        ];
        let three_collinear = [
            v(100.0, 100.0),
            v(200.0, 100.0),
            v(300.0, 100.0),
            v(200.0, 300.0),
        ];
        let coincident = [v(100.0, 100.0); 4];
        let two_equal = [
            v(100.0, 100.0),
            v(200.0, 100.0),
            v(200.0, 100.0),
            v(100.0, 200.0),
        ];
        let nan = [
            v(100.0, 100.0),
            v(200.0, 100.0),
            v(f64::NAN, 200.0),
            v(100.0, 200.0),
        ];
        for px in [collinear, three_collinear, coincident, two_equal, nan] {
            let err = estimate_tag_pose(&k, 0.1, &px, None).unwrap_err();
            assert!(err.to_string().contains("tag pose"), "{err}");
        }
        let good = image(
            &k,
            &tag_pose([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], 20.0, 0.0),
            0.1,
        );
        // Corners 2 and 3 swapped: a bow-tie, which no tag in front of the camera images.
        let bow_tie = [good[0], good[1], good[3], good[2]];
        assert!(estimate_tag_pose(&k, 0.1, &bow_tie, None).is_err());
        for size in [0.0, -0.1, f64::NAN, f64::INFINITY] {
            assert!(estimate_tag_pose(&k, size, &good, None).is_err());
        }
        let behind = Isometry3::translation(0.0, 0.0, -1.0);
        assert!(estimate_tag_pose(&k, 0.1, &good, Some(behind)).is_err());
        let bad_k = Pinhole { fx: -1.0, ..k };
        assert!(estimate_tag_pose(&bad_k, 0.1, &good, None).is_err());
        assert!(tag_pose_covariance(&k, 0.1, &behind, 0.5).is_err());
    }
}
