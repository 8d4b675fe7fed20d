//! The pose of a body from every tag on it seen in one image (a tag bundle): one
//! Gauss–Newton fit of all their corners. Tags on different faces have no planar
//! ambiguity, and a spread of tags gives a far better depth than one small square.

use super::{estimate_tag_pose, pose_jacobian, project, tag_corners, Pinhole};
use crate::math::exp_se3;
use crate::{Error, Result};
use nalgebra::{Isometry3, Matrix6, Point3, Vector2, Vector6};

/// One tag of a bundle as seen: its pose in the body, its side and its corner pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BundleTag {
    /// The tag frame in the body frame.
    pub offset: Isometry3<f64>,
    /// Side length (m).
    pub size: f64,
    /// Detected corners, in the order of [`tag_corners`].
    pub pixels: [Vector2<f64>; 4],
}

/// A body pose fitted to its tags' corners.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BundleEstimate {
    /// The body frame in the camera frame.
    pub pose: Isometry3<f64>,
    /// RMS reprojection residual over all corners (px).
    pub rms: f64,
    /// Gauss–Newton iterations.
    pub iterations: usize,
}

fn residuals(intr: &Pinhole, tags: &[BundleTag], pose: &Isometry3<f64>) -> Option<(f64, usize)> {
    let mut sum = 0.0;
    let mut n = 0;
    for t in tags {
        for (c, px) in tag_corners(t.size).iter().zip(&t.pixels) {
            let p = project(intr, &(pose * (t.offset * c)))?;
            sum += (p - px).norm_squared();
            n += 2;
        }
    }
    Some((sum, n))
}

/// The body's pose in the camera frame from the corners of its tags. Starts from
/// `initial`, or from the single-tag estimate of the largest tag, and refines with
/// Levenberg–Marquardt on all corners.
pub fn estimate_body_pose(
    intr: &Pinhole,
    tags: &[BundleTag],
    initial: Option<Isometry3<f64>>,
) -> Result<BundleEstimate> {
    // A detector's NaN would pass through the fit started from a tracked pose.
    if tags.iter().any(|t| {
        t.pixels
            .iter()
            .any(|p| !(p.x.is_finite() && p.y.is_finite()))
    }) {
        return Err(Error::Estimation {
            what: "body pose",
            reason: "corner pixels must be finite".into(),
        });
    }
    let biggest = tags
        .iter()
        .max_by(|a, b| a.size.total_cmp(&b.size))
        .ok_or_else(|| Error::Estimation {
            what: "body pose",
            reason: "no tags seen".into(),
        })?;
    let mut pose = match initial {
        Some(p) => p,
        None => {
            estimate_tag_pose(intr, biggest.size, &biggest.pixels, None)?.pose
                * biggest.offset.inverse()
        }
    };
    let (mut cost, n) = residuals(intr, tags, &pose).ok_or_else(|| Error::Estimation {
        what: "body pose",
        reason: "the start puts a corner behind the camera".into(),
    })?;
    let mut lambda = 1e-6;
    let mut iterations = 0;
    for _ in 0..50 {
        iterations += 1;
        let (mut h, mut g) = (Matrix6::zeros(), Vector6::zeros());
        for t in tags {
            for (c, px) in tag_corners(t.size).iter().zip(&t.pixels) {
                let p: Point3<f64> = t.offset * c;
                let (Some(j), Some(x)) =
                    (pose_jacobian(intr, &pose, &p), project(intr, &(pose * p)))
                else {
                    return Err(Error::Invalid(
                        "body pose: a corner went behind the camera".into(),
                    ));
                };
                let r = x - px;
                h += j.transpose() * j;
                g += j.transpose() * r;
            }
        }
        let mut accepted = false;
        for _ in 0..20 {
            let mut damped = h;
            for k in 0..6 {
                damped[(k, k)] += lambda * (1.0 + h[(k, k)]);
            }
            let Some(delta) = damped.cholesky().map(|c| c.solve(&(-g))) else {
                lambda *= 10.0;
                continue;
            };
            let next = pose * exp_se3(&delta);
            match residuals(intr, tags, &next) {
                Some((c, _)) if c <= cost => {
                    let small = delta.norm() < 1e-12 || cost - c <= 1e-12 * cost;
                    pose = next;
                    cost = c;
                    lambda = (lambda * 0.1).max(1e-12);
                    accepted = true;
                    if small {
                        return Ok(BundleEstimate {
                            pose,
                            rms: (cost / n as f64).sqrt(),
                            iterations,
                        });
                    }
                    break;
                }
                _ => lambda *= 10.0,
            }
        }
        if !accepted {
            // No step lowers the cost: a minimum (to rounding).
            break;
        }
    }
    Ok(BundleEstimate {
        pose,
        rms: (cost / n as f64).sqrt(),
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::{add_pixel_noise, project_tag};
    use nalgebra::{Translation3, UnitQuaternion};
    use rand::SeedableRng;

    fn cube_tags(h: f64, s: f64) -> Vec<Isometry3<f64>> {
        use std::f64::consts::PI;
        let r = |x: f64, y: f64, z: f64, a: f64, b: f64| {
            Isometry3::from_parts(
                Translation3::new(x, y, z),
                UnitQuaternion::from_euler_angles(a, b, 0.0),
            )
        };
        let _ = s;
        vec![
            r(0.0, 0.0, h, 0.0, 0.0),
            r(0.0, -h, 0.0, PI / 2.0, 0.0),
            r(h, 0.0, 0.0, 0.0, PI / 2.0),
        ]
    }

    /// A cube seen corner-on: three faces' tags, noise-free, recovered exactly from a
    /// start a few centimetres off; with 0.3 px noise the bundle beats its best single tag.
    #[test]
    fn bundle_recovers_a_cube_and_beats_single_tags() {
        let intr = Pinhole::new(2000.0, 2000.0, 960.0, 720.0, 1920, 1440).unwrap();
        let body = Isometry3::from_parts(
            Translation3::new(0.05, -0.03, 0.8),
            UnitQuaternion::from_euler_angles(2.5, 0.6, 0.4),
        );
        let (h, s) = (0.025, 0.04);
        let offsets = cube_tags(h, s);
        let seen = |noise: f64, rng: &mut rand_chacha::ChaCha8Rng| -> Vec<BundleTag> {
            offsets
                .iter()
                .filter_map(|o| {
                    let mut px = project_tag(&Isometry3::identity(), &intr, &(body * o), s)?;
                    add_pixel_noise(&mut px, noise, rng).ok()?;
                    Some(BundleTag {
                        offset: *o,
                        size: s,
                        pixels: px,
                    })
                })
                .collect()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let tags = seen(0.0, &mut rng);
        assert_eq!(tags.len(), 3);
        let start = body * exp_se3(&Vector6::new(0.02, -0.01, 0.03, 0.05, -0.04, 0.03));
        let est = estimate_body_pose(&intr, &tags, Some(start)).unwrap();
        let err = crate::math::pose_error(&body, &est.pose).norm();
        assert!(err < 1e-9 && est.rms < 1e-9, "{err} {}", est.rms);
        let est = estimate_body_pose(&intr, &tags, None).unwrap();
        assert!(crate::math::pose_error(&body, &est.pose).norm() < 1e-9);
        // Noise: RMS position error over 300 trials, bundle vs the best single tag.
        let (mut eb, mut es) = (0.0, 0.0);
        for _ in 0..300 {
            let tags = seen(0.3, &mut rng);
            let b = estimate_body_pose(&intr, &tags, Some(body)).unwrap();
            eb += (b.pose.translation.vector - body.translation.vector).norm_squared();
            let one = estimate_tag_pose(&intr, s, &tags[0].pixels, None)
                .unwrap()
                .pose
                * tags[0].offset.inverse();
            es += (one.translation.vector - body.translation.vector).norm_squared();
        }
        let (eb, es) = ((eb / 300.0).sqrt(), (es / 300.0).sqrt());
        assert!(eb < 0.5 * es, "bundle {eb} m vs single tag {es} m");
        assert!(eb < 1e-3, "{eb}");
    }

    #[test]
    fn no_tags_is_an_error() {
        let intr = Pinhole::new(800.0, 800.0, 320.0, 240.0, 640, 480).unwrap();
        assert!(estimate_body_pose(&intr, &[], None).is_err());
    }
}
