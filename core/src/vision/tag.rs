//! Square fiducial tags (AprilTag-like): geometry, visibility, and the relative pose of
//! two tagged bodies.

use super::camera::{project, Pinhole};
use nalgebra::{Isometry3, Point3, Vector2, Vector3};

/// Tags seen more obliquely than this (angle between the tag normal and the direction to
/// the camera, rad) count as not visible: beyond ~80° the square shrinks to a sliver a
/// few pixels wide, detectors stop decoding it, and the pose from its corners is badly
/// conditioned.
pub const TAG_MAX_VIEWING_ANGLE: f64 = 80.0 * std::f64::consts::PI / 180.0;

/// A square tag of side `size`, centred on its frame, lying in the frame's xy plane and
/// facing +z (it can be seen only from `z > 0`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tag {
    /// The code the tag carries.
    pub id: u32,
    /// Side length of the square whose corners are detected (m).
    pub size: f64,
    /// The link it is fixed to.
    pub link: usize,
    /// The tag frame in the link frame.
    pub offset: Isometry3<f64>,
}

impl Tag {
    /// The corners in the tag frame, in the order of [`tag_corners`].
    pub fn corners(&self) -> [Point3<f64>; 4] {
        tag_corners(self.size)
    }

    /// The world pose of the tag frame when its link is at `link_pose`.
    pub fn pose(&self, link_pose: &Isometry3<f64>) -> Isometry3<f64> {
        link_pose * self.offset
    }
}

/// The corners of a square tag of side `size` in its own frame:
/// `(−s/2, −s/2), (s/2, −s/2), (s/2, s/2), (−s/2, s/2)` at `z = 0`, counter-clockwise
/// seen from +z. Pixel arrays passed to the pose estimator follow this order.
pub fn tag_corners(size: f64) -> [Point3<f64>; 4] {
    let h = size / 2.0;
    [
        Point3::new(-h, -h, 0.0),
        Point3::new(h, -h, 0.0),
        Point3::new(h, h, 0.0),
        Point3::new(-h, h, 0.0),
    ]
}

/// The pixels of the four corners (order of [`tag_corners`]) of a tag of side `size` at
/// `tag_pose`, seen by a camera at `cam_pose` (both in the same frame, e.g. the world).
/// `None` when a corner is not in front of the camera; image bounds are not checked.
pub fn project_tag(
    cam_pose: &Isometry3<f64>,
    intr: &Pinhole,
    tag_pose: &Isometry3<f64>,
    size: f64,
) -> Option<[Vector2<f64>; 4]> {
    let in_cam = cam_pose.inverse() * tag_pose;
    let c = tag_corners(size);
    Some([
        project(intr, &(in_cam * c[0]))?,
        project(intr, &(in_cam * c[1]))?,
        project(intr, &(in_cam * c[2]))?,
        project(intr, &(in_cam * c[3]))?,
    ])
}

/// Whether a camera can detect a tag: the tag faces the camera within
/// [`TAG_MAX_VIEWING_ANGLE`] and all four corners image inside the picture. Occlusion is
/// not considered.
pub fn tag_visible(
    cam_pose: &Isometry3<f64>,
    intr: &Pinhole,
    tag_pose: &Isometry3<f64>,
    size: f64,
) -> bool {
    let normal = tag_pose.rotation * Vector3::z();
    let to_camera = cam_pose.translation.vector - tag_pose.translation.vector;
    // The comparison is done unnormalised so a camera at the tag centre (zero distance)
    // is simply not visible instead of a NaN.
    if normal.dot(&to_camera) <= TAG_MAX_VIEWING_ANGLE.cos() * to_camera.norm() {
        return false;
    }
    project_tag(cam_pose, intr, tag_pose, size)
        .is_some_and(|px| px.iter().all(|p| intr.contains(p)))
}

/// The pose of body B in body A's frame from two tag poses measured in one camera frame
/// (`tag_a_in_cam`, `tag_b_in_cam`, e.g. from the pose estimator) and each tag's offset
/// in its body (`tag pose = body pose · offset`):
/// `offset_a · tag_a⁻¹ · tag_b · offset_b⁻¹`. The camera's own pose cancels out.
pub fn relative_body_pose(
    tag_a_in_cam: &Isometry3<f64>,
    offset_a: &Isometry3<f64>,
    tag_b_in_cam: &Isometry3<f64>,
    offset_b: &Isometry3<f64>,
) -> Isometry3<f64> {
    offset_a * tag_a_in_cam.inverse() * tag_b_in_cam * offset_b.inverse()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::exp_se3;
    use crate::vision::visible;
    use nalgebra::{Translation3, UnitQuaternion, Vector6};
    use std::f64::consts::PI;

    fn vga() -> Pinhole {
        Pinhole::new(800.0, 800.0, 320.0, 240.0, 640, 480).unwrap()
    }

    /// A tag `distance` m in front of a camera at the identity, its normal turned by
    /// `angle` from the direction back to the camera, about the camera's y axis.
    fn facing(distance: f64, angle: f64) -> Isometry3<f64> {
        let toward_camera = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI);
        Isometry3::from_parts(
            Translation3::new(0.0, 0.0, distance),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), angle) * toward_camera,
        )
    }

    #[test]
    fn corners_are_counter_clockwise_from_above() {
        let c = tag_corners(0.2);
        // Shoelace: twice the signed area, positive for counter-clockwise.
        let area2: f64 = (0..4)
            .map(|i| {
                let (a, b) = (c[i], c[(i + 1) % 4]);
                a.x * b.y - b.x * a.y
            })
            .sum();
        assert!((area2 - 2.0 * 0.04).abs() < 1e-15);
        assert!(c
            .iter()
            .all(|p| p.z == 0.0 && p.x.abs() == 0.1 && p.y.abs() == 0.1));
        let tag = Tag {
            id: 3,
            size: 0.2,
            link: 0,
            offset: Isometry3::identity(),
        };
        assert_eq!(tag.corners(), c);
    }

    #[test]
    fn visibility_of_tags() {
        let k = vga();
        let cam = Isometry3::identity();
        assert!(tag_visible(&cam, &k, &facing(1.0, 0.0), 0.1));
        assert!(tag_visible(&cam, &k, &facing(1.0, 75f64.to_radians()), 0.1));
        // Edge-on: the corners image fine but the tag is past the viewing angle.
        let oblique = facing(1.0, 85f64.to_radians());
        assert!(project_tag(&cam, &k, &oblique, 0.1)
            .unwrap()
            .iter()
            .all(|p| k.contains(p)));
        assert!(!tag_visible(&cam, &k, &oblique, 0.1));
        assert!(!tag_visible(&cam, &k, &facing(1.0, PI / 2.0), 0.1));
        // Seen from behind.
        assert!(!tag_visible(&cam, &k, &facing(1.0, PI), 0.1));
        // Behind the camera with its face turned toward the camera centre, so that only
        // the depth test rejects it.
        let behind = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, -1.0),
            UnitQuaternion::identity(),
        );
        assert!(project_tag(&cam, &k, &behind, 0.1).is_none());
        assert!(!tag_visible(&cam, &k, &behind, 0.1));
        // Off to the side: 800·0.5/1 = 400 px from the centre of a 640 px wide image.
        let aside = Isometry3::translation(0.5, 0.0, 0.0) * facing(1.0, 0.0);
        assert!(!tag_visible(&cam, &k, &aside, 0.1));
        // Partly out: centre at x = 320 + 800·0.35 = 600 px, corners out to 640 px.
        let partly = Isometry3::translation(0.35, 0.0, 0.0) * facing(1.0, 0.0);
        assert!(visible(&cam, &k, &Point3::new(0.35, 0.0, 1.0)));
        assert!(!tag_visible(&cam, &k, &partly, 0.1));
        // Too close: at 5 cm a 10 cm tag spans 1600 px.
        assert!(!tag_visible(&cam, &k, &facing(0.05, 0.0), 0.1));
        // The camera at the tag centre.
        assert!(!tag_visible(&cam, &k, &Isometry3::identity(), 0.1));
    }

    #[test]
    fn relative_pose_of_two_bodies() {
        let world_a = exp_se3(&Vector6::new(0.3, -0.2, 0.1, 0.1, 0.2, -0.3));
        let world_b = exp_se3(&Vector6::new(-0.1, 0.4, 0.2, -0.4, 0.1, 0.6));
        let offset_a = exp_se3(&Vector6::new(0.05, 0.0, 0.02, 0.0, 0.3, 0.0));
        let offset_b = exp_se3(&Vector6::new(0.0, -0.03, 0.01, 0.2, 0.0, 0.1));
        let cam = exp_se3(&Vector6::new(0.1, 0.1, -1.0, 0.05, -0.1, 0.2));
        let a_in_cam = cam.inverse() * world_a * offset_a;
        let b_in_cam = cam.inverse() * world_b * offset_b;
        let got = relative_body_pose(&a_in_cam, &offset_a, &b_in_cam, &offset_b);
        let expect = world_a.inverse() * world_b;
        assert!((got.to_homogeneous() - expect.to_homogeneous()).abs().max() < 1e-14);
    }
}
