//! Forward kinematics, frame Jacobians, and frames on links.

use super::{JointKind, Model};
use nalgebra::{DVector, Isometry3, Matrix6xX, Translation3, UnitQuaternion, Vector3};

/// The frame in which a Jacobian expresses a link's velocity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReferenceFrame {
    /// Spatial velocity in world axes, linear part of the point at the world origin.
    World,
    /// Body velocity in the link's own axes, at the link's origin.
    Local,
    /// Velocity of the link's origin and angular velocity, both in world axes.
    LocalWorldAligned,
}

/// A frame rigidly attached to a link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Anchor {
    /// The link.
    pub link: usize,
    /// The frame in the link's frame.
    pub offset: Isometry3<f64>,
}

impl Anchor {
    /// World pose after forward kinematics.
    pub fn pose(&self, data: &Data) -> Isometry3<f64> {
        data.link_poses[self.link] * self.offset
    }
}

/// Buffers of one kinematic evaluation. Make one per thread with [`Data::new`] and reuse
/// it: nothing is allocated afterwards.
#[derive(Debug, Clone)]
pub struct Data {
    /// World pose of every link frame, after [`forward_kinematics`].
    pub link_poses: Vec<Isometry3<f64>>,
    /// World pose of every joint frame (parent pose × origin, before the joint's motion).
    pub joint_frames: Vec<Isometry3<f64>>,
    /// The last Jacobian computed by [`frame_jacobian`], 6 × nv, linear rows first.
    pub jacobian: Matrix6xX<f64>,
}

impl Data {
    /// Buffers sized for `model`.
    pub fn new(model: &Model) -> Self {
        Data {
            link_poses: vec![Isometry3::identity(); model.links().len()],
            joint_frames: vec![Isometry3::identity(); model.joints().len()],
            jacobian: Matrix6xX::zeros(model.nv()),
        }
    }
    /// World pose of link `link` (valid after [`forward_kinematics`]).
    pub fn pose(&self, link: usize) -> &Isometry3<f64> {
        &self.link_poses[link]
    }
}

/// The motion a joint adds at position `q` (read from the configuration slice).
fn joint_motion(model: &Model, ji: usize, q: &DVector<f64>) -> Isometry3<f64> {
    let j = &model.joints()[ji];
    match j.kind {
        JointKind::Fixed => Isometry3::identity(),
        JointKind::Revolute | JointKind::Continuous => {
            let a = model.joint_position(ji, q);
            Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&j.axis, a),
            )
        }
        JointKind::Prismatic => {
            let a = model.joint_position(ji, q);
            Isometry3::from_parts(
                Translation3::from(j.axis.into_inner() * a),
                UnitQuaternion::identity(),
            )
        }
        JointKind::Planar => {
            let i = j.q_index;
            let local = crate::math::planar(q[i], q[i + 1], q[i + 2]);
            let p = Isometry3::from_parts(Translation3::identity(), j.plane);
            p * local * p.inverse()
        }
        JointKind::Floating => {
            let i = j.q_index;
            let quat = nalgebra::Quaternion::new(q[i + 6], q[i + 3], q[i + 4], q[i + 5]);
            Isometry3::from_parts(
                Translation3::new(q[i], q[i + 1], q[i + 2]),
                UnitQuaternion::from_quaternion(quat),
            )
        }
    }
}

/// World poses of every link at configuration `q`, written into `data.link_poses`.
///
/// `q` must have `model.nq()` entries (see [`Model::check_configuration`]); the root
/// link sits at the identity.
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &DVector<f64>) {
    debug_assert_eq!(q.len(), model.nq());
    data.link_poses[0] = Isometry3::identity();
    for (ji, j) in model.joints().iter().enumerate() {
        let frame = data.link_poses[j.parent] * j.origin;
        data.joint_frames[ji] = frame;
        data.link_poses[j.child] = if j.kind == JointKind::Fixed {
            frame
        } else {
            frame * joint_motion(model, ji, q)
        };
    }
}

/// The columns one joint contributes to a Jacobian, in the local-world-aligned
/// convention at point `p` (linear velocity of `p`, angular velocity, world axes).
/// Calls `put(column offset, linear, angular)` once per velocity coordinate.
pub fn joint_jacobian_column(
    model: &Model,
    data: &Data,
    ji: usize,
    p: &Vector3<f64>,
    mut put: impl FnMut(usize, Vector3<f64>, Vector3<f64>),
) {
    let j = &model.joints()[ji];
    let frame = &data.joint_frames[ji];
    let child = &data.link_poses[j.child];
    let rot = |axis: Vector3<f64>, through: &Vector3<f64>| (axis.cross(&(p - through)), axis);
    match j.kind {
        JointKind::Fixed => {}
        JointKind::Revolute | JointKind::Continuous => {
            let (v, w) = rot(
                frame.rotation * j.axis.into_inner(),
                &frame.translation.vector,
            );
            put(0, v, w);
        }
        JointKind::Prismatic => put(0, frame.rotation * j.axis.into_inner(), Vector3::zeros()),
        JointKind::Planar => {
            let r = frame.rotation * j.plane;
            put(0, r * Vector3::x(), Vector3::zeros());
            put(1, r * Vector3::y(), Vector3::zeros());
            let (v, w) = rot(r * Vector3::z(), &child.translation.vector);
            put(2, v, w);
        }
        JointKind::Floating => {
            // The velocity is the child's body twist: axes of the child frame.
            for k in 0..3 {
                let e = child.rotation * Vector3::ith(k, 1.0);
                put(k, e, Vector3::zeros());
                let (v, w) = rot(e, &child.translation.vector);
                put(3 + k, v, w);
            }
        }
    }
}

/// The 6 × nv Jacobian of link `link`, written into `data.jacobian` (linear rows first),
/// in the convention `frame`. Call [`forward_kinematics`] with the same `q` first.
pub fn frame_jacobian(model: &Model, data: &mut Data, link: usize, frame: ReferenceFrame) {
    let mut jac = std::mem::replace(&mut data.jacobian, Matrix6xX::zeros(0));
    jac.fill(0.0);
    let pose = data.link_poses[link];
    let p = pose.translation.vector;
    for &ji in model.support(link) {
        let j = &model.joints()[ji];
        let scale = j.mimic.map_or(1.0, |m| m.multiplier);
        joint_jacobian_column(model, data, ji, &p, |k, v, w| {
            let (v, w) = match frame {
                ReferenceFrame::LocalWorldAligned => (v, w),
                ReferenceFrame::World => (v - w.cross(&p), w),
                ReferenceFrame::Local => (
                    pose.rotation.inverse_transform_vector(&v),
                    pose.rotation.inverse_transform_vector(&w),
                ),
            };
            let c = j.v_index + k;
            for r in 0..3 {
                jac[(r, c)] += scale * v[r];
                jac[(r + 3, c)] += scale * w[r];
            }
        });
    }
    data.jacobian = jac;
}
