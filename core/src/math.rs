//! SO(3) and SE(3): exponential, logarithm, pose and quaternion errors.
//!
//! Twists are `(v, ω)`, linear part first. Every formula has a series branch for
//! small angles, and the SO(3) logarithm goes through the quaternion so it has no
//! 0/0 near θ = π (`ω = 2 atan2(|q_v|, q_w) q_v/|q_v|` with `q_w ≥ 0`).

use nalgebra::{Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3, Vector6};

/// Below this angle the closed-form coefficients lose digits to cancellation (D's closed
/// form already loses eight near 1e-4 rad); the series, taken to θ⁴, are exact to
/// rounding there (the next terms are below 1e-17).
const SMALL_ANGLE: f64 = 1e-2;

/// The skew-symmetric matrix of `w`, so that `hat(w) * x == w.cross(&x)`.
pub fn hat(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// The vector of a skew-symmetric matrix: the inverse of [`hat`].
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

/// `A = sin θ / θ`, `B = (1 − cos θ)/θ²`, `C = (θ − sin θ)/θ³` of the Rodrigues formulas.
fn rodrigues_coefficients(theta: f64) -> (f64, f64, f64) {
    if theta < SMALL_ANGLE {
        let t2 = theta * theta;
        let t4 = t2 * t2;
        (
            1.0 - t2 / 6.0 + t4 / 120.0,
            0.5 - t2 / 24.0 + t4 / 720.0,
            1.0 / 6.0 - t2 / 120.0 + t4 / 5040.0,
        )
    } else {
        let (s, c) = theta.sin_cos();
        let t2 = theta * theta;
        (s / theta, (1.0 - c) / t2, (theta - s) / (t2 * theta))
    }
}

/// The rotation `exp(hat(w))`.
pub fn exp_so3(w: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*w)
}

/// The rotation vector `w` with `exp_so3(w) == r` and `|w| ≤ π`.
///
/// Computed from the quaternion (`q_w ≥ 0` enforced), which stays accurate both near
/// the identity and near a half-turn.
pub fn log_so3(r: &UnitQuaternion<f64>) -> Vector3<f64> {
    let q = r.quaternion();
    let (w, v) = if q.w < 0.0 {
        (-q.w, -q.imag())
    } else {
        (q.w, q.imag())
    };
    let s = v.norm();
    if s < 1e-6 {
        // θ = 2 atan2(s, w) ≈ 2 s / w (1 − s²/(3w²)); the factor θ/s follows.
        let w2 = w * w;
        return v * (2.0 / w) * (1.0 - s * s / (3.0 * w2));
    }
    v * (2.0 * s.atan2(w) / s)
}

/// The left Jacobian factor `V(ω)` of SE(3): `exp(v, ω).translation = V v`.
pub fn so3_left_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
    let theta = w.norm();
    let (_, b, c) = rodrigues_coefficients(theta);
    let wh = hat(w);
    Matrix3::identity() + wh * b + wh * wh * c
}

/// `V(ω)⁻¹ = I − W/2 + D W²` with `D = (1 − θ sin θ / (2(1 − cos θ)))/θ²`.
pub fn so3_left_jacobian_inverse(w: &Vector3<f64>) -> Matrix3<f64> {
    let theta = w.norm();
    let d = if theta < SMALL_ANGLE {
        let t2 = theta * theta;
        1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    } else {
        let (s, c) = theta.sin_cos();
        (1.0 - theta * s / (2.0 * (1.0 - c))) / (theta * theta)
    };
    let wh = hat(w);
    Matrix3::identity() - wh * 0.5 + wh * wh * d
}

/// The rigid motion `exp(hat6(ξ))` of the twist `ξ = (v, ω)`.
pub fn exp_se3(xi: &Vector6<f64>) -> Isometry3<f64> {
    let v = xi.fixed_rows::<3>(0).into_owned();
    let w = xi.fixed_rows::<3>(3).into_owned();
    let t = so3_left_jacobian(&w) * v;
    Isometry3::from_parts(Translation3::from(t), exp_so3(&w))
}

/// The twist `ξ = (v, ω)` with `exp_se3(ξ) == m` and `|ω| ≤ π`.
pub fn log_se3(m: &Isometry3<f64>) -> Vector6<f64> {
    let w = log_so3(&m.rotation);
    let v = so3_left_jacobian_inverse(&w) * m.translation.vector;
    let mut xi = Vector6::zeros();
    xi.fixed_rows_mut::<3>(0).copy_from(&v);
    xi.fixed_rows_mut::<3>(3).copy_from(&w);
    xi
}

/// The pose error `log(T1⁻¹ T2)`: the constant body twist, in `T1`'s frame, that
/// carries `T1` to `T2` in unit time (`T1 · exp(e) = T2`). Zero iff the poses match.
pub fn pose_error(t1: &Isometry3<f64>, t2: &Isometry3<f64>) -> Vector6<f64> {
    log_se3(&(t1.inverse() * t2))
}

/// The quaternion error `q_err = q_E* ⊗ q_Ed` of a current orientation `q_e` and a
/// desired one `q_d`, with `η_err ≥ 0` so a controller turns the short way round.
pub fn quaternion_error(
    q_e: &UnitQuaternion<f64>,
    q_d: &UnitQuaternion<f64>,
) -> UnitQuaternion<f64> {
    let e = q_e.inverse() * q_d;
    if e.w < 0.0 {
        UnitQuaternion::new_unchecked(-e.into_inner())
    } else {
        e
    }
}

/// The vector part of the quaternion error expressed in the world frame:
/// `ᵂε = η_E ε_d − η_d ε_E − ε_d × ε_E` (eq. 3 of "6-dof Eye-Vergence Visual Servoing by 1-step
/// GA Pose Tracking", with `q_err = q_Eᶜ ⊗ q_d`), sign following `η_err ≥ 0`.
pub fn quaternion_error_world(
    q_e: &UnitQuaternion<f64>,
    q_d: &UnitQuaternion<f64>,
) -> Vector3<f64> {
    let (a, b): (&Quaternion<f64>, &Quaternion<f64>) = (q_e.quaternion(), q_d.quaternion());
    let (eta_e, eps_e) = (a.w, a.imag());
    let (eta_d, eps_d) = (b.w, b.imag());
    let eps = eps_d * eta_e - eps_e * eta_d - eps_d.cross(&eps_e);
    let sign = if (q_e.inverse() * q_d).w < 0.0 {
        -1.0
    } else {
        1.0
    };
    eps * sign
}

/// `T · exp(ξ)`: move a pose by a body twist (the SE(3) retraction used by projectors
/// and integrators).
pub fn integrate_body(t: &Isometry3<f64>, xi: &Vector6<f64>) -> Isometry3<f64> {
    t * exp_se3(xi)
}

/// The 6×6 adjoint of `m`, mapping a twist `(v, ω)` in `m`'s frame to the parent frame:
/// `Ad = [[R, hat(p) R], [0, R]]`.
pub fn adjoint(m: &Isometry3<f64>) -> nalgebra::Matrix6<f64> {
    let r = m.rotation.to_rotation_matrix().into_inner();
    let p = hat(&m.translation.vector) * r;
    let mut ad = nalgebra::Matrix6::zeros();
    ad.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    ad.fixed_view_mut::<3, 3>(0, 3).copy_from(&p);
    ad.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    ad
}

/// The pose of a planar motion: a translation `(x, y, 0)` and a turn `theta` about z, as a
/// mobile base moves (and as its localisation errs).
pub fn planar(x: f64, y: f64, theta: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        nalgebra::Translation3::new(x, y, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta),
    )
}

/// The point `T(s) = T_a exp(s log(T_a⁻¹ T_b))` of the SE(3) geodesic between two poses.
pub fn interpolate_se3(a: &Isometry3<f64>, b: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    a * exp_se3(&(pose_error(a, b) * s))
}

/// The rigid motion `T` that best maps the first point of each pair onto the second
/// (least squares, Kabsch): `argmin Σ |T a − b|²`. With fewer than three pairs the
/// rotation is left `rotation` and only the centroids are matched: two points leave the
/// turn about their line undefined.
pub fn fit_rigid(
    pairs: &[(Vector3<f64>, Vector3<f64>)],
    rotation: UnitQuaternion<f64>,
) -> Isometry3<f64> {
    if pairs.is_empty() {
        return Isometry3::from_parts(nalgebra::Translation3::identity(), rotation);
    }
    let n = pairs.len() as f64;
    let a_bar = pairs.iter().map(|p| p.0).sum::<Vector3<f64>>() / n;
    let b_bar = pairs.iter().map(|p| p.1).sum::<Vector3<f64>>() / n;
    let rotation = if pairs.len() >= 3 {
        let h: Matrix3<f64> = pairs
            .iter()
            .map(|(a, b)| (a - a_bar) * (b - b_bar).transpose())
            .sum();
        let svd = h.svd(true, true);
        match (svd.u, svd.v_t) {
            (Some(u), Some(vt)) => {
                let v = vt.transpose();
                let d = (v * u.transpose()).determinant().signum();
                let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
                // V D Uᵀ is orthonormal already: no iterative projection.
                UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(r))
            }
            _ => rotation,
        }
    } else {
        rotation
    };
    Isometry3::from_parts(
        nalgebra::Translation3::from(b_bar - rotation * a_bar),
        rotation,
    )
}

/// A sinusoid `x(t) = c + A cos(ω (t − delay))` fitted to samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sinusoid {
    /// Its amplitude A (≥ 0).
    pub amplitude: f64,
    /// Its delay (s): the phase lag over ω, in `(−π/ω, π/ω]`.
    pub delay: f64,
    /// Its offset c.
    pub offset: f64,
}

/// The least-squares fit of `a cos ωt + b sin ωt + c` to samples `(t, x)`, as an amplitude,
/// a delay and an offset; `None` with fewer than three samples or when they do not fix
/// the three coefficients (all at one phase).
pub fn fit_sinusoid(samples: &[(f64, f64)], omega: f64) -> Option<Sinusoid> {
    if samples.len() < 3 || !(omega.is_finite() && omega > 0.0) {
        return None;
    }
    let mut m = Matrix3::zeros();
    let mut r = Vector3::zeros();
    for &(t, x) in samples {
        let phi = Vector3::new((omega * t).cos(), (omega * t).sin(), 1.0);
        m += phi * phi.transpose();
        r += phi * x;
    }
    // Relative to the scale of the normal matrix: samples at one phase make it rank one.
    let det = m.determinant().abs();
    if det.is_nan() || det <= 1e-9 * m.norm().powi(3) {
        return None;
    }
    let c = m.try_inverse().map(|inv| inv * r)?;
    if !c.iter().all(|v| v.is_finite()) {
        return None;
    }
    Some(Sinusoid {
        amplitude: c.x.hypot(c.y),
        delay: c.y.atan2(c.x) / omega,
        offset: c.z,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use std::f64::consts::{FRAC_2_PI, PI};

    fn v6(a: [f64; 6]) -> Vector6<f64> {
        Vector6::from_row_slice(&a)
    }

    fn max_abs_diff(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
        (a.to_homogeneous() - b.to_homogeneous()).abs().max()
    }

    /// A sampled `2 + 0.7 cos(1.3 (t − 0.4))` is fitted back exactly; a single phase is
    /// refused.
    #[test]
    fn a_sinusoid_is_fitted_back() {
        let s: Vec<(f64, f64)> = (0..200)
            .map(|k| {
                let t = k as f64 * 0.05;
                (t, 2.0 + 0.7 * (1.3 * (t - 0.4)).cos())
            })
            .collect();
        let f = fit_sinusoid(&s, 1.3).unwrap();
        assert!((f.amplitude - 0.7).abs() < 1e-12 && (f.delay - 0.4).abs() < 1e-12);
        assert!((f.offset - 2.0).abs() < 1e-12);
        assert!(fit_sinusoid(&[(0.0, 1.0); 5], 1.0).is_none());
    }

    #[test]
    fn exp_so3_quarter_turn() {
        let r = exp_so3(&Vector3::new(0.0, 0.0, PI / 2.0)).to_rotation_matrix();
        let expect = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        assert!((r.matrix() - expect).abs().max() < 1e-15);
    }

    #[test]
    fn exp_se3_and_back() {
        let xi = v6([1.0, 2.0, 3.0, 0.0, 0.0, PI / 2.0]);
        let m = exp_se3(&xi);
        let t = m.translation.vector;
        assert!(
            // -2/π, 6/π, 3
            (t - Vector3::new(-FRAC_2_PI, 3.0 * FRAC_2_PI, 3.0))
                .abs()
                .max()
                < 1e-11
        );
        assert!((log_se3(&m) - xi).abs().max() < 1e-12);
    }

    #[test]
    fn pose_error_reference_values() {
        let t1 = exp_se3(&v6([0.1, -0.2, 0.3, 0.2, -0.1, 0.4]));
        let t2 = exp_se3(&v6([1.0, 0.5, -0.5, -0.3, 0.6, 0.2]));
        let e = pose_error(&t1, &t2);
        let expect = v6([
            1.075425673434,
            0.483884559444,
            -0.896455129333,
            -0.357599354498,
            0.767711755403,
            -0.232761286176,
        ]);
        assert!((e - expect).abs().max() < 1e-11, "{e}");
        assert!(max_abs_diff(&(t1 * exp_se3(&e)), &t2) < 1e-15 * 10.0);
    }

    #[test]
    fn log_at_pi() {
        let r = nalgebra::Rotation3::from_matrix_unchecked(Matrix3::new(
            0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0,
        ));
        let w = log_so3(&UnitQuaternion::from_rotation_matrix(&r));
        let expect = Vector3::new(2.221441469079, 2.221441469079, 0.0);
        assert!(
            (w - expect).abs().max() < 1e-11 || (w + expect).abs().max() < 1e-11,
            "{w}"
        );
    }

    #[test]
    fn small_angles() {
        let w = Vector3::new(1e-9, 2e-9, -1e-9);
        let back = log_so3(&exp_so3(&w));
        assert!(((back - w).norm() / w.norm()) < 1e-12);
        let xi = v6([1.0, 0.0, 0.0, 1e-5, 0.0, 0.0]);
        assert!((log_se3(&exp_se3(&xi)) - xi).abs().max() < 1e-15);
    }

    #[test]
    fn quaternion_error_reference_values() {
        let qe = exp_so3(&Vector3::new(0.1, 0.2, 0.3));
        let qd = exp_so3(&Vector3::new(0.3, -0.1, 0.5));
        let c = |q: &UnitQuaternion<f64>| [q.w, q.i, q.j, q.k];
        let close = |a: [f64; 4], b: [f64; 4]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-11);
        assert!(close(
            c(&qe),
            [
                0.982550982155,
                0.049708843325,
                0.099417686650,
                0.149126529975
            ]
        ));
        assert!(close(
            c(&qd),
            [
                0.956568081422,
                0.147822050399,
                -0.049274016800,
                0.246370083998
            ]
        ));
        let qerr = quaternion_error(&qe, &qd);
        assert!(close(
            c(&qerr),
            [
                0.979066577997,
                0.065851200960,
                -0.153311436903,
                0.116566970006
            ]
        ));
        let ew = quaternion_error_world(&qe, &qd);
        assert!(
            (ew - Vector3::new(0.129534414868, -0.133716601855, 0.082276008671))
                .abs()
                .max()
                < 1e-11
        );
        // The world-frame closed form is R_E times the hand-frame vector part.
        assert!((qe * qerr.imag() - ew).abs().max() < 1e-14);
        let l = log_so3(&(qe.inverse() * qd));
        assert!(
            (l - Vector3::new(0.132629160667, -0.308780506666, 0.234774448574))
                .abs()
                .max()
                < 1e-11
        );
    }

    /// With body twist λ·log(T⁻¹T*), the error decays exactly as e^{−λt}.
    /// Integrated with classical RK4 on the group (body-frame increments), step 1e-3.
    #[test]
    fn exponential_convergence() {
        let t1 = exp_se3(&v6([0.1, -0.2, 0.3, 0.2, -0.1, 0.4]));
        let target = exp_se3(&v6([1.0, 0.5, -0.5, -0.3, 0.6, 0.2]));
        let lambda = 2.0;
        let e0 = pose_error(&t1, &target);
        // RK4 on the group (RKMK). Every stage increment is parallel to e0 along the exact
        // solution, so the dexp⁻¹ correction vanishes and only RK4's O(h⁴) error remains.
        let f = |t: &Isometry3<f64>| pose_error(t, &target) * lambda;
        let h = 1e-3;
        let mut t = t1;
        for _ in 0..1000 {
            let k1 = f(&t);
            let k2 = f(&(t * exp_se3(&(k1 * h / 2.0))));
            let k3 = f(&(t * exp_se3(&(k2 * h / 2.0))));
            let k4 = f(&(t * exp_se3(&(k3 * h))));
            t *= exp_se3(&((k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)));
        }
        let e1 = pose_error(&t, &target);
        for i in 0..6 {
            assert!(
                (e1[i] / e0[i] - 0.135335283237).abs() < 1e-9,
                "component {i}: {}",
                e1[i] / e0[i]
            );
        }
    }

    #[test]
    fn property_exp_log_round_trip() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for k in 0..2000 {
            let axis = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalize();
            // A third of the samples sit within 1e-9 of a half-turn, where logs are fragile.
            let theta = match k % 3 {
                0 => PI - rng.random_range(0.0..1e-9),
                1 => rng.random_range(0.0..1e-7),
                _ => rng.random_range(0.0..PI),
            };
            let v = Vector3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
            );
            let mut xi = Vector6::zeros();
            xi.fixed_rows_mut::<3>(0).copy_from(&v);
            xi.fixed_rows_mut::<3>(3).copy_from(&(axis * theta));
            let m = exp_se3(&xi);
            let back = exp_se3(&log_se3(&m));
            assert!(max_abs_diff(&m, &back) < 1e-9, "sample {k}: theta {theta}");
            if theta < PI - 1e-6 {
                assert!((log_se3(&m) - xi).abs().max() < 1e-8, "sample {k}");
            }
        }
    }

    #[test]
    fn adjoint_maps_body_to_spatial_twists() {
        let m = exp_se3(&v6([0.3, -0.1, 0.7, 0.4, 0.2, -0.5]));
        let xi = v6([0.2, 0.1, -0.3, 0.05, -0.4, 0.3]);
        let spatial = adjoint(&m) * xi;
        // m exp(h ξ) = exp(h Ad ξ) m to first order.
        let h = 1e-6;
        let lhs = m * exp_se3(&(xi * h));
        let rhs = exp_se3(&(spatial * h)) * m;
        assert!(max_abs_diff(&lhs, &rhs) < 1e-11);
    }
}
