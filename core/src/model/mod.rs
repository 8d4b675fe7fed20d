//! Kinematic models: an immutable [`Model`] (links, joints, limits, collision geometry)
//! and the per-evaluation buffers of [`Data`]; forward kinematics and Jacobians as free
//! functions over them.
//!
//! A configuration `q` has `nq` coordinates and a velocity has `nv`: they differ only for
//! floating joints (position + quaternion `x y z qx qy qz qw` against a 6-D body twist).

mod builder;
mod geometry;
mod kinematics;
pub(crate) mod space;
pub mod urdf;

pub use builder::{JointSpec, ModelBuilder};
pub(crate) use geometry::to_parry;
pub use geometry::{Geometry, ShapeSpec, TriangleMesh};
pub use kinematics::{
    forward_kinematics, frame_jacobian, joint_jacobian_column, Anchor, Data, ReferenceFrame,
};
pub use space::ConfigSpace;

use crate::{Error, Result};
use nalgebra::{DVector, Isometry3, Unit, UnitQuaternion, Vector3};
use std::collections::HashMap;

/// How a joint moves its child link relative to its parent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum JointKind {
    /// No motion.
    Fixed,
    /// Rotation about the axis, within position limits.
    Revolute,
    /// Rotation about the axis, unbounded.
    Continuous,
    /// Translation along the axis.
    Prismatic,
    /// Motion in the plane normal to the axis: `x, y, θ`.
    Planar,
    /// Free rigid motion: `x y z qx qy qz qw`, velocity a body twist.
    Floating,
}

impl JointKind {
    /// Configuration coordinates of this kind of joint.
    pub fn nq(self) -> usize {
        match self {
            JointKind::Fixed => 0,
            JointKind::Revolute | JointKind::Continuous | JointKind::Prismatic => 1,
            JointKind::Planar => 3,
            JointKind::Floating => 7,
        }
    }
    /// Velocity coordinates of this kind of joint.
    pub fn nv(self) -> usize {
        match self {
            JointKind::Floating => 6,
            k => k.nq(),
        }
    }
    /// The URDF name of the kind.
    pub fn as_str(self) -> &'static str {
        match self {
            JointKind::Fixed => "fixed",
            JointKind::Revolute => "revolute",
            JointKind::Continuous => "continuous",
            JointKind::Prismatic => "prismatic",
            JointKind::Planar => "planar",
            JointKind::Floating => "floating",
        }
    }
}

/// Position, velocity and effort limits of a one-DoF joint.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct JointLimit {
    /// Lowest position (rad or m); `-inf` when unbounded.
    pub lower: f64,
    /// Highest position; `+inf` when unbounded.
    pub upper: f64,
    /// Largest speed (rad/s or m/s); `+inf` when not given.
    pub velocity: f64,
    /// Largest effort (N·m or N); `+inf` when not given.
    pub effort: f64,
}

impl JointLimit {
    /// No limits at all.
    pub const NONE: JointLimit = JointLimit {
        lower: f64::NEG_INFINITY,
        upper: f64::INFINITY,
        velocity: f64::INFINITY,
        effort: f64::INFINITY,
    };
}

/// A joint that copies another: `q = multiplier · q_master + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mimic {
    /// Index of the master joint in [`Model::joints`].
    pub joint: usize,
    /// Gain on the master's position.
    pub multiplier: f64,
    /// Offset added to it.
    pub offset: f64,
}

/// A link: a rigid body with its frame.
#[derive(Debug, Clone)]
pub struct Link {
    /// Unique name (prefixed with the robot's name inside a cell).
    pub name: String,
    /// The joint that carries this link, `None` for the root.
    pub parent_joint: Option<usize>,
}

/// A joint between a parent and a child link.
#[derive(Debug, Clone)]
pub struct Joint {
    /// Unique name.
    pub name: String,
    /// How it moves.
    pub kind: JointKind,
    /// Index of the parent link.
    pub parent: usize,
    /// Index of the child link.
    pub child: usize,
    /// Pose of the joint frame in the parent link's frame.
    pub origin: Isometry3<f64>,
    /// Axis in the joint frame (rotation / translation axis, or the plane normal).
    pub axis: Unit<Vector3<f64>>,
    /// Limits of a one-DoF joint.
    pub limit: JointLimit,
    /// When this joint copies another.
    pub mimic: Option<Mimic>,
    /// First configuration coordinate (the master's for a mimic joint).
    pub q_index: usize,
    /// First velocity coordinate (the master's for a mimic joint).
    pub v_index: usize,
    /// Rotation taking the joint frame's z to `axis` (planar joints move in its xy plane).
    pub(crate) plane: UnitQuaternion<f64>,
}

impl Joint {
    /// Configuration coordinates this joint owns (0 for mimic joints).
    pub fn nq(&self) -> usize {
        if self.mimic.is_some() {
            0
        } else {
            self.kind.nq()
        }
    }
    /// Velocity coordinates this joint owns (0 for mimic joints).
    pub fn nv(&self) -> usize {
        if self.mimic.is_some() {
            0
        } else {
            self.kind.nv()
        }
    }
}

/// An immutable kinematic tree with its collision geometry.
///
/// Links are stored in topological order (a parent before its children), so one pass
/// over them computes forward kinematics.
#[derive(Debug, Clone)]
pub struct Model {
    /// The model's name (the URDF robot name, or the cell's name).
    pub name: String,
    links: Vec<Link>,
    joints: Vec<Joint>,
    /// Collision geometry attached to links.
    pub geometries: Vec<Geometry>,
    nq: usize,
    nv: usize,
    link_by_name: HashMap<String, usize>,
    joint_by_name: HashMap<String, usize>,
    /// For each link, the joints from the root down to it whose motion moves it.
    support: Vec<Vec<usize>>,
    /// Names of the configuration coordinates, in order.
    q_names: Vec<String>,
    /// Problems found while loading that did not stop it (missing meshes, ...).
    pub warnings: Vec<String>,
}

impl Model {
    /// A copy with joint `joint`'s origin replaced: the same tree with one placement
    /// changed, e.g. a simulated world whose calibration differs from the model's.
    pub fn with_joint_origin(&self, joint: usize, origin: Isometry3<f64>) -> Model {
        let mut m = self.clone();
        if let Some(j) = m.joints.get_mut(joint) {
            j.origin = origin;
        }
        m
    }

    /// Whether link `l` moves with some configuration coordinate (a joint between it and
    /// the root that is not fixed); `false` for links fixed in the world.
    pub fn link_moves(&self, l: usize) -> bool {
        let mut at = self.links.get(l);
        while let Some(link) = at {
            let Some(joint) = link.parent_joint.and_then(|j| self.joints.get(j)) else {
                return false;
            };
            if joint.kind.nq() > 0 {
                return true;
            }
            at = self.links.get(joint.parent);
        }
        false
    }

    /// The rigid body link `l` belongs to: the link it is bolted to by fixed joints up to
    /// the first moving joint (or a fixed joint on the root, which is not followed: what is
    /// bolted to the world stays a body of its own), and `l`'s pose in that link's frame.
    /// Links joined by fixed joints move as one: a tag on any of them shows the others.
    pub fn rigid_root(&self, l: usize) -> (usize, Isometry3<f64>) {
        let mut link = l;
        let mut pose = Isometry3::identity();
        while let Some(j) = self.links.get(link).and_then(|k| k.parent_joint) {
            let joint = &self.joints[j];
            if joint.kind != JointKind::Fixed || joint.parent == 0 {
                break;
            }
            pose = joint.origin * pose;
            link = joint.parent;
        }
        (link, pose)
    }

    /// All links, root first.
    pub fn links(&self) -> &[Link] {
        &self.links
    }
    /// All joints, in the order of their child links.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }
    /// Number of configuration coordinates.
    pub fn nq(&self) -> usize {
        self.nq
    }
    /// Number of velocity coordinates (columns of a Jacobian).
    pub fn nv(&self) -> usize {
        self.nv
    }
    /// The link called `name`.
    pub fn link_id(&self, name: &str) -> Result<usize> {
        self.link_by_name
            .get(name)
            .copied()
            .ok_or_else(|| Error::unknown("link", name, self.links.iter().map(|l| l.name.as_str())))
    }
    /// The joint called `name`.
    pub fn joint_id(&self, name: &str) -> Result<usize> {
        self.joint_by_name.get(name).copied().ok_or_else(|| {
            Error::unknown("joint", name, self.joints.iter().map(|j| j.name.as_str()))
        })
    }
    /// The joints whose motion moves `link`, root first.
    pub fn support(&self, link: usize) -> &[usize] {
        &self.support[link]
    }
    /// Names of the configuration coordinates: a one-DoF joint's name, or
    /// `joint/x`, `joint/qw`, ... for planar and floating joints.
    pub fn q_names(&self) -> &[String] {
        &self.q_names
    }
    /// Names of the velocity coordinates (the columns of a Jacobian): a one-DoF joint's
    /// name, `joint/x`, `joint/y`, `joint/theta` for a planar joint, and for a floating
    /// joint `joint/vx`, ... `joint/wz`: the body twist in the child's frame.
    pub fn v_names(&self) -> Vec<String> {
        let mut names = Vec::with_capacity(self.nv);
        for (_, j) in self.actuated_joints() {
            match j.kind {
                JointKind::Floating => names.extend(
                    ["vx", "vy", "vz", "wx", "wy", "wz"]
                        .iter()
                        .map(|s| format!("{}/{s}", j.name)),
                ),
                _ => names.extend(self.q_names[j.q_index..j.q_index + j.nq()].iter().cloned()),
            }
        }
        names
    }
    /// Joints that own configuration coordinates, in the order of those coordinates.
    pub fn actuated_joints(&self) -> impl Iterator<Item = (usize, &Joint)> {
        let mut v: Vec<(usize, &Joint)> = self
            .joints
            .iter()
            .enumerate()
            .filter(|(_, j)| j.nq() > 0)
            .collect();
        v.sort_by_key(|(_, j)| j.q_index);
        v.into_iter()
    }
    /// Lower position bounds of every configuration coordinate (`-inf` where unbounded).
    pub fn lower_limits(&self) -> DVector<f64> {
        self.limits_vector(|l| l.lower, f64::NEG_INFINITY, -1.0)
    }
    /// Upper position bounds of every configuration coordinate.
    pub fn upper_limits(&self) -> DVector<f64> {
        self.limits_vector(|l| l.upper, f64::INFINITY, 1.0)
    }
    fn limits_vector(
        &self,
        f: impl Fn(&JointLimit) -> f64,
        unbounded: f64,
        quat: f64,
    ) -> DVector<f64> {
        let mut v = DVector::from_element(self.nq, unbounded);
        for (_, j) in self.actuated_joints() {
            match j.kind {
                JointKind::Revolute | JointKind::Prismatic | JointKind::Continuous => {
                    v[j.q_index] = f(&j.limit)
                }
                // Quaternion coordinates live in [-1, 1].
                JointKind::Floating => v.rows_mut(j.q_index + 3, 4).fill(quat),
                _ => {}
            }
        }
        v
    }
    /// Velocity limit of every velocity coordinate (`+inf` where not given).
    pub fn velocity_limits(&self) -> DVector<f64> {
        let mut v = DVector::from_element(self.nv, f64::INFINITY);
        for (_, j) in self.actuated_joints() {
            if j.kind.nv() == 1 {
                v[j.v_index] = j.limit.velocity;
            }
        }
        v
    }
    /// The neutral configuration: zero joints, identity quaternions, clamped into the limits.
    pub fn neutral(&self) -> DVector<f64> {
        let mut q = DVector::zeros(self.nq);
        for (_, j) in self.actuated_joints() {
            match j.kind {
                JointKind::Floating => q[j.q_index + 6] = 1.0,
                JointKind::Revolute | JointKind::Prismatic => {
                    q[j.q_index] = 0.0_f64.clamp(j.limit.lower, j.limit.upper);
                }
                _ => {}
            }
        }
        q
    }
    /// Check that `q` has `nq` finite values, each joint within its limits (to 1e-6),
    /// coordinates without limits within the bounds of [`crate::bounds`], and no floating
    /// joint with a zero quaternion.
    pub fn check_configuration(&self, q: &DVector<f64>) -> Result<()> {
        self.check_within(q, 1e-6)
    }

    fn check_within(&self, q: &DVector<f64>, tolerance: f64) -> Result<()> {
        use crate::bounds::{show, MAX_LENGTH, MAX_LIMIT, MIN_QUATERNION_NORM};
        if q.len() != self.nq {
            return Err(Error::Dimension {
                what: format!("configuration of `{}`", self.name),
                expected: self.nq,
                got: q.len(),
            });
        }
        if let Some(i) = q.iter().position(|x| !x.is_finite()) {
            return Err(Error::Invalid(format!(
                "configuration of `{}`: coordinate {} (`{}`) is {}",
                self.name, i, self.q_names[i], q[i]
            )));
        }
        // Values past the joint limits (or absurdly far on an unbounded coordinate) make
        // distances, and so path checks and planning, effectively endless.
        let out = |k: usize, name: &str, lo: f64, hi: f64, what: &str| {
            Error::out_of_range(
                format!("joint `{name}` (coordinate {k})"),
                show(q[k]),
                format!("[{lo}, {hi}] ({what})"),
            )
        };
        for (_, j) in self.actuated_joints() {
            let i = j.q_index;
            match j.kind {
                JointKind::Revolute | JointKind::Prismatic => {
                    let (lo, hi) = (j.limit.lower, j.limit.upper);
                    if q[i] < lo - tolerance || q[i] > hi + tolerance {
                        return Err(out(i, &j.name, lo, hi, "its limits"));
                    }
                    if q[i].abs() > MAX_LIMIT {
                        return Err(out(i, &j.name, -MAX_LIMIT, MAX_LIMIT, "any joint"));
                    }
                }
                JointKind::Continuous => {
                    if q[i].abs() > MAX_LIMIT {
                        return Err(out(i, &j.name, -MAX_LIMIT, MAX_LIMIT, "any joint"));
                    }
                }
                JointKind::Planar | JointKind::Floating => {
                    for k in i..i + 3 {
                        if q[k].abs() > MAX_LENGTH {
                            return Err(out(k, &j.name, -MAX_LENGTH, MAX_LENGTH, "any position"));
                        }
                    }
                    if j.kind == JointKind::Floating
                        && q.rows(i + 3, 4).norm() < MIN_QUATERNION_NORM
                    {
                        return Err(Error::Invalid(format!(
                            "configuration of `{}`: the quaternion of `{}` (coordinates {}..{}) is zero: a rotation needs a non-zero quaternion [qx, qy, qz, qw]",
                            self.name, j.name, i + 3, i + 6
                        )));
                    }
                }
                JointKind::Fixed => {}
            }
        }
        Ok(())
    }

    /// [`Model::check_configuration`], then every floating joint's quaternion scaled to
    /// unit length (a configuration typed by hand or read from a file).
    pub fn normalize_configuration(&self, q: &mut DVector<f64>) -> Result<()> {
        self.check_configuration(q)?;
        for (_, j) in self.actuated_joints() {
            if j.kind == JointKind::Floating {
                let mut r = q.rows_mut(j.q_index + 3, 4);
                let norm = r.norm();
                r /= norm;
            }
        }
        Ok(())
    }

    /// [`Model::check_configuration`] with the joint limits held to `tolerance`.
    pub fn check_limits(&self, q: &DVector<f64>, tolerance: f64) -> Result<()> {
        self.check_within(q, tolerance)
    }
    /// The position of a one-DoF joint (following mimic) in configuration `q`.
    pub fn joint_position(&self, joint: usize, q: &DVector<f64>) -> f64 {
        let j = &self.joints[joint];
        match j.mimic {
            Some(m) => m.multiplier * q[j.q_index] + m.offset,
            None => q[j.q_index],
        }
    }
}
