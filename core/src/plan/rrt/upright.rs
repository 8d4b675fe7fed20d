//! Upright objects: an object declared upright keeps its z axis within a tolerance of the
//! world's z axis whenever a gripper holds it. Targets on transfer loops are projected
//! onto the upright set (the object's rotation made the nearest upright one, by moving the
//! robot), and every motion that carries such an object is checked along its way, so
//! shortcuts and corner blends keep it too.

use super::Planner;
use crate::graph::RelativePose;
use crate::model::{forward_kinematics, space, Anchor};
use nalgebra::{DVector, Isometry3, Rotation3, UnitQuaternion, Vector3};

/// The pair a motion reports when it fails by tilt, not by collision.
pub(super) const TILTED: (usize, usize) = (usize::MAX, usize::MAX);

/// Largest robot-coordinate distance between two checked points of a motion: the tilt of
/// a held object changes by at most about this much between them for arms of ~1 m.
const STEP: f64 = 0.005;

/// Largest robot-coordinate distance from the node to a target made upright.
const REACH: f64 = 0.3;

/// Angle between the z axis of `rotation` and the world's z axis.
pub(super) fn tilt(rotation: &UnitQuaternion<f64>) -> f64 {
    (rotation * Vector3::z()).z.clamp(-1.0, 1.0).acos()
}

impl Planner<'_> {
    /// The held objects of `state` that must stay upright, with their tolerance.
    fn upright_held(&self, state: usize) -> Vec<(usize, f64)> {
        self.carried_objects[state]
            .iter()
            .filter_map(|&o| self.cell.objects[o].upright.map(|t| (o, t)))
            .collect()
    }

    /// Whether every upright object `state` holds is within its tolerance at `q`.
    pub(super) fn upright_ok(&self, q: &DVector<f64>, state: usize) -> bool {
        self.upright_held(state).iter().all(|&(o, tol)| {
            tilt(&space::pose_in(q, self.cell.objects[o].q_index).rotation) <= tol + 1e-9
        })
    }

    /// `q` (a target of a loop in `state`) with the robot moved so that each upright
    /// object it holds is exactly upright, its yaw kept; `None` when that fails.
    pub(super) fn make_upright(
        &mut self,
        q: DVector<f64>,
        state: usize,
        near: &DVector<f64>,
    ) -> Option<DVector<f64>> {
        let held = self.upright_held(state);
        if held.is_empty() || self.upright_ok(&q, state) {
            return Some(q);
        }
        let world = self.cell.model.link_id(crate::cell::WORLD).ok()?;
        let grasps = self.carried[state].clone();
        // A straight motion between two upright configurations far apart tilts the object
        // on the way; one a short step away seldom does, so the target is brought near.
        let d = self.robot_distance(near, &q);
        let mut q = q;
        if d > REACH {
            q = self.cell.space.interpolate(near, &q, REACH / d);
            self.carry_all(&mut q, &grasps, near);
        }
        let mut constraints = Vec::new();
        for &(o, _) in &held {
            let g = *grasps.iter().find(|&&g| self.object_of_grasp(g) == o)?;
            let offset = self.held_offset(&q, g);
            let now = space::pose_in(&q, self.cell.objects[o].q_index).rotation;
            // The nearest upright rotation: the one that turns the object's z axis onto
            // the world's by the shortest way.
            let z = now * Vector3::z();
            let turn = Rotation3::rotation_between(&z, &Vector3::z())
                .map(|r| UnitQuaternion::from_rotation_matrix(&r))
                .unwrap_or_else(|| {
                    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                });
            constraints.push(RelativePose {
                name: format!("`{}` upright", self.cell.objects[o].name),
                a: Anchor {
                    link: world,
                    offset: Isometry3::identity(),
                },
                b: Anchor {
                    link: self.graph.grippers[g.gripper].link,
                    offset,
                },
                target: Isometry3::from_parts(Default::default(), turn * now),
                mask: [false, false, false, true, true, true],
            });
        }
        let dim = 3 * constraints.len();
        let mut out = self.project(&q, constraints, DVector::zeros(dim))?;
        if !self.within_limits(&mut out) {
            return None;
        }
        self.carry_all(&mut out, &grasps, near);
        self.upright_ok(&out, state).then_some(out)
    }

    /// Whether the objects carried from `a` to `b` by `attachments` stay within their
    /// upright tolerance on the way; the path parameter of the first point past it.
    pub(super) fn upright_along(
        &mut self,
        edge: usize,
        a: &DVector<f64>,
        b: &DVector<f64>,
        attachments: &[crate::collision::Attachment],
    ) -> Result<(), f64> {
        let held: Vec<(usize, f64)> = self.edge_carried[edge]
            .iter()
            .filter_map(|&g| {
                let o = self.object_of_grasp(g);
                self.cell.objects[o].upright.map(|t| (o, t))
            })
            .collect();
        if held.is_empty() {
            return Ok(());
        }
        let n = ((self.robot_distance(a, b) / STEP).ceil() as usize).clamp(2, 4000);
        for k in 0..=n {
            let s = k as f64 / n as f64;
            let q = self.cell.space.interpolate(a, b, s);
            forward_kinematics(&self.cell.model, &mut self.kin, &q);
            for &(o, tol) in &held {
                let obj_link = self.cell.objects[o].link;
                let Some(at) = attachments.iter().find(|at| {
                    at.geometries
                        .first()
                        .is_some_and(|&g| self.cell.model.geometries[g].link == obj_link)
                }) else {
                    continue;
                };
                let pose = self.kin.link_poses[at.link] * at.offset;
                if tilt(&pose.rotation) > tol + 1e-9 {
                    return Err(s);
                }
            }
        }
        Ok(())
    }
}
