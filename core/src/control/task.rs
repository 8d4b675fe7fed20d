//! Tasks (the book's "Tasks and priorities"): maps from the configuration to R^n or SE(3), each with a
//! reference taken from the planned path (`T*(t) = T(Γ(t))`, eq. 3 of Mirabel et al.), an error, a
//! gain, and a source of measurement (the model at the believed configuration, or a
//! camera's estimate).
//!
//! A task becomes a priority [`Level`] `J q̇ = λ e + ė_ff`: the Jacobian is of the error's
//! own frame (SE(3) tasks use body twists), so a static reference gives `ė = −λ e`.

use super::Level;
use crate::math::{adjoint, pose_error};
use crate::model::{forward_kinematics, frame_jacobian, Anchor, Data, Model, ReferenceFrame};
use nalgebra::{DMatrix, DVector, Isometry3, Matrix6, Point3, Vector3};

/// What a task controls.
#[derive(Debug, Clone, PartialEq)]
pub enum TaskKind {
    /// The world pose of a frame.
    Pose(Anchor),
    /// The world position of a frame's origin.
    Position(Anchor),
    /// The world orientation of a frame (3 rows: the body rotation vector
    /// `log(Rᵀ R*)`), its position free.
    Orientation(Anchor),
    /// The pose of frame `b` in frame `a` (gripper in handle, object in surface).
    Relative {
        /// Reference frame.
        a: Anchor,
        /// Controlled frame.
        b: Anchor,
        /// The frame a camera measures in place of `b`, when the task moves `b` but sees
        /// another body: a held object is moved through its gripper's link (`b`) and seen
        /// by its own tags, so a slip in the grasp shows in the measurement.
        measured: Option<Anchor>,
    },
    /// Coordinates tracking the plan: `(q index, v index)` pairs of one-DoF or planar
    /// coordinates.
    Posture(Vec<(usize, usize)>),
    /// Keep `point` on the optical axis (+z) of `camera`: the error is the normalised image
    /// coordinates `(X/Z, Y/Z)` of the point, driven to zero.
    Gaze {
        /// The camera frame.
        camera: Anchor,
        /// The point looked at (its origin).
        point: Anchor,
    },
    /// Camera-space manipulation's task: the images of `point`'s origin in cameras known
    /// by their view parameters, stacked (`2m` rows, px), predicted through the nominal
    /// kinematics and the current parameters; the reference is where the point must
    /// appear. No calibration enters: the parameters were fitted to the same nominal
    /// kinematics, so its errors cancel near the samples.
    CameraSpace {
        /// The point (its origin).
        point: Anchor,
        /// Each camera's current view parameters (for this robot).
        views: Vec<crate::vision::csm::ViewParameters>,
    },
    /// Joint position limits as an inequality: for each `(q index, v index)`,
    /// `gain·(q_min − q) ≤ q̇ ≤ gain·(q_max − q)`, so a joint slows down as it nears a
    /// limit and never crosses it (a velocity damper). Solved by the hierarchical QP.
    JointLimits(Vec<(usize, usize)>),
    /// A task defined by the user (e.g. a script closure): its value and Jacobian come from
    /// the executor's callback for task `id`, `dim` rows.
    Custom {
        /// Which of the run's custom tasks.
        id: usize,
        /// Its dimension.
        dim: usize,
    },
}

/// Where a task's current value comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Measure {
    /// Forward kinematics of the believed configuration.
    Model,
    /// A camera's estimate (relative-pose tasks): the executor supplies it; while none is
    /// available the task waits (its level is left out).
    Camera,
    /// Camera-space manipulation's estimate (relative-pose tasks): the bodies' cues
    /// triangulated through view parameters fitted to the robot's own cues and nominal
    /// kinematics, so no camera or arm calibration enters. The executor supplies it; the
    /// task waits until it can.
    CameraSpace,
}

impl Measure {
    /// Whether a camera supplies the value (the task waits without one).
    pub fn is_camera(self) -> bool {
        self != Measure::Model
    }
}

/// A task with its gain.
#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    /// Name shown in recordings and reports (e.g. `gripper-rel-object`).
    pub name: String,
    /// What it controls.
    pub kind: TaskKind,
    /// Convergence rate λ (1/s).
    pub gain: f64,
    /// Where its value comes from.
    pub measure: Measure,
}

/// A task's value: a vector or a pose.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// In R^n.
    Vector(DVector<f64>),
    /// In SE(3).
    Pose(Isometry3<f64>),
}

/// The body Jacobian (6 × nv, linear rows first) of an anchor frame; FK must be current.
fn anchor_body_jacobian(model: &Model, data: &mut Data, a: &Anchor) -> DMatrix<f64> {
    frame_jacobian(model, data, a.link, ReferenceFrame::Local);
    let ad = adjoint(&a.offset.inverse());
    let j = &data.jacobian;
    DMatrix::from_fn(6, model.nv(), |r, c| {
        (0..6).map(|k| ad[(r, k)] * j[(k, c)]).sum::<f64>()
    })
}

/// Point Jacobian (3 × nv, world axes) of an anchor's origin; FK must be current.
fn anchor_point_jacobian(model: &Model, data: &mut Data, a: &Anchor) -> DMatrix<f64> {
    frame_jacobian(model, data, a.link, ReferenceFrame::LocalWorldAligned);
    let r = data.link_poses[a.link].rotation * a.offset.translation.vector;
    let j = &data.jacobian;
    DMatrix::from_fn(3, model.nv(), |row, c| {
        let w = Vector3::new(j[(3, c)], j[(4, c)], j[(5, c)]);
        j[(row, c)] + w.cross(&r)[row]
    })
}

fn mul6(ad: &Matrix6<f64>, j: &DMatrix<f64>) -> DMatrix<f64> {
    DMatrix::from_fn(6, j.ncols(), |r, c| {
        (0..6).map(|k| ad[(r, k)] * j[(k, c)]).sum::<f64>()
    })
}

impl Task {
    /// The task's value at the kinematics in `data` (FK of `q` must be current).
    pub fn value(&self, data: &Data, q: &DVector<f64>) -> Value {
        match &self.kind {
            TaskKind::Pose(a) => Value::Pose(a.pose(data)),
            TaskKind::Position(a) => Value::Vector(DVector::from_column_slice(
                a.pose(data).translation.vector.as_slice(),
            )),
            TaskKind::Orientation(a) => Value::Pose(Isometry3::from_parts(
                nalgebra::Translation3::identity(),
                a.pose(data).rotation,
            )),
            TaskKind::Relative { a, b, .. } => Value::Pose(a.pose(data).inverse() * b.pose(data)),
            TaskKind::Posture(c) => Value::Vector(DVector::from_iterator(
                c.len(),
                c.iter().map(|&(i, _)| q[i]),
            )),
            TaskKind::Gaze { camera, point } => {
                let p = camera
                    .pose(data)
                    .inverse_transform_point(&Point3::from(point.pose(data).translation.vector));
                let z = p.z.max(1e-6);
                Value::Vector(DVector::from_vec(vec![p.x / z, p.y / z]))
            }
            TaskKind::CameraSpace { point, views } => {
                let p = point.pose(data).translation.vector;
                Value::Vector(DVector::from_iterator(
                    2 * views.len(),
                    views.iter().flat_map(|c| {
                        let y = c.project(&p);
                        [y.x, y.y]
                    }),
                ))
            }
            // Evaluated by the executor's callback.
            TaskKind::Custom { dim, .. } => Value::Vector(DVector::zeros(*dim)),
            TaskKind::JointLimits(c) => Value::Vector(DVector::from_iterator(
                c.len(),
                c.iter().map(|&(i, _)| q[i]),
            )),
        }
    }

    /// The Jacobian of the task's value (SE(3): of its body twist) at the kinematics in
    /// `data` (FK current).
    pub fn jacobian(&self, model: &Model, data: &mut Data) -> DMatrix<f64> {
        match &self.kind {
            TaskKind::Pose(a) => anchor_body_jacobian(model, data, a),
            TaskKind::Position(a) => anchor_point_jacobian(model, data, a),
            TaskKind::Orientation(a) => anchor_body_jacobian(model, data, a).rows(3, 3).into(),
            TaskKind::Relative { a, b, .. } => {
                let jb = anchor_body_jacobian(model, data, b);
                let ja = anchor_body_jacobian(model, data, a);
                let ad = adjoint(&(b.pose(data).inverse() * a.pose(data)));
                jb - mul6(&ad, &ja)
            }
            TaskKind::Posture(c) | TaskKind::JointLimits(c) => {
                let mut j = DMatrix::zeros(c.len(), model.nv());
                for (r, &(_, v)) in c.iter().enumerate() {
                    j[(r, v)] = 1.0;
                }
                j
            }
            TaskKind::Custom { dim, .. } => DMatrix::zeros(*dim, model.nv()),
            TaskKind::CameraSpace { point, views } => {
                let jp = anchor_point_jacobian(model, data, point);
                let mut j = DMatrix::zeros(2 * views.len(), model.nv());
                for (k, c) in views.iter().enumerate() {
                    let m = c.matrix();
                    for col in 0..model.nv() {
                        for r in 0..2 {
                            j[(2 * k + r, col)] = (0..3).map(|i| m[(r, i)] * jp[(i, col)]).sum();
                        }
                    }
                }
                j
            }
            TaskKind::Gaze { camera, point } => {
                let tc = camera.pose(data);
                let pw = point.pose(data).translation.vector;
                let p = tc.inverse_transform_point(&Point3::from(pw));
                let z = p.z.max(1e-6);
                // d(x, y)/dP in camera axes, then dP = Rᵀ (dp − dc − ω_c × (p − c)).
                let dxy = nalgebra::Matrix2x3::new(
                    1.0 / z,
                    0.0,
                    -p.x / (z * z),
                    0.0,
                    1.0 / z,
                    -p.y / (z * z),
                );
                let jp = anchor_point_jacobian(model, data, point);
                let jc_point = anchor_point_jacobian(model, data, camera);
                frame_jacobian(model, data, camera.link, ReferenceFrame::LocalWorldAligned);
                let r = pw - tc.translation.vector;
                let rt = tc.rotation.to_rotation_matrix().into_inner().transpose();
                let j = &data.jacobian;
                DMatrix::from_fn(2, model.nv(), |row, c| {
                    let w = Vector3::new(j[(3, c)], j[(4, c)], j[(5, c)]);
                    let dp = Vector3::new(
                        jp[(0, c)] - jc_point[(0, c)],
                        jp[(1, c)] - jc_point[(1, c)],
                        jp[(2, c)] - jc_point[(2, c)],
                    ) - w.cross(&r);
                    (dxy * (rt * dp))[row]
                })
            }
        }
    }

    /// The error `e = T* ⊖ T`: SE(3) as the body twist `log(T⁻¹ T*)`, else `T* − T`.
    /// Gaze tasks ignore the reference: their goal is the optical axis.
    pub fn error(&self, current: &Value, reference: &Value) -> DVector<f64> {
        match (current, reference, &self.kind) {
            (Value::Vector(x), _, TaskKind::Gaze { .. }) => -x,
            (Value::Pose(t), Value::Pose(r), TaskKind::Orientation(_)) => {
                DVector::from_column_slice(&pose_error(t, r).as_slice()[3..])
            }
            (Value::Pose(t), Value::Pose(r), _) => {
                DVector::from_column_slice(pose_error(t, r).as_slice())
            }
            (Value::Vector(x), Value::Vector(r), _) => r - x,
            _ => DVector::zeros(0),
        }
    }

    /// The level `J q̇ = λ e + ff` of this task at the believed configuration `q` (FK of
    /// `q` current in `data`), with the value measured as `current`, and references at
    /// the plan's `t` and `t + dt` (their difference is the feed-forward).
    #[allow(clippy::too_many_arguments)]
    pub fn level(
        &self,
        model: &Model,
        data: &mut Data,
        current: &Value,
        reference: &Value,
        reference_next: &Value,
        dt: f64,
    ) -> (Level, DVector<f64>) {
        let e = self.error(current, reference);
        let jacobian = self.jacobian(model, data);
        let ff = match (current, reference, reference_next, &self.kind) {
            (_, _, _, TaskKind::Gaze { .. }) => DVector::zeros(e.len()),
            (Value::Pose(t), Value::Pose(r0), Value::Pose(r1), _) => {
                // The reference's body twist, carried into the current frame.
                let v = pose_error(r0, r1) / dt;
                let ad = adjoint(&(t.inverse() * r0));
                let ff = ad * v;
                // An orientation's values are pure rotations: its rows are the angular ones.
                let rows = if matches!(self.kind, TaskKind::Orientation(_)) {
                    3
                } else {
                    0
                };
                DVector::from_column_slice(&ff.as_slice()[rows..])
            }
            (_, Value::Vector(r0), Value::Vector(r1), _) => (r1 - r0) / dt,
            _ => DVector::zeros(e.len()),
        };
        let target = &e * self.gain + ff;
        (Level { jacobian, target }, e)
    }
}

/// The value of `task` at configuration `q` of `model` (runs FK in `data`).
pub fn value_at(task: &Task, model: &Model, data: &mut Data, q: &DVector<f64>) -> Value {
    forward_kinematics(model, data, q);
    task.value(data, q)
}
