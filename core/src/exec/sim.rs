//! The simulator backend: integrates velocity commands on a kinematic model that differs
//! from the planning model as asked (poor calibration, base localisation error, a tool
//! not where it is believed to be, an object slipping in the gripper), and sees the cell
//! through pinhole cameras with pixel noise, latency, a frame rate and dropped frames.

use super::{Backend, BackendError, Cameras, GripCommand, GroundTruth, Robot, TagUnseen};
use crate::cell::Cell;
use crate::model::{forward_kinematics, space, Data, JointKind, Model};
use crate::vision::{
    add_pixel_noise, project_tag, project_world, tag_corners, tag_visible, CueDetection, Sensors,
    TagCorners, TAG_MAX_VIEWING_ANGLE,
};
use crate::{Error, Result};
use nalgebra::{DVector, Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;

/// How the simulated world differs from the planning model, and how it is seen.
#[derive(Debug, Clone, PartialEq)]
pub struct Faults {
    /// Base localisation error `[dx, dy, dθ]` (m, m, rad): the base is really there
    /// relative to where it believes it is.
    pub base_error: [f64; 3],
    /// Encoder offsets: `(coordinate index, offset)`; the joint is really at the reading
    /// plus the offset.
    pub joint_offsets: Vec<(usize, f64)>,
    /// Joint origin errors (calibration, a tool held off its nominal pose):
    /// `(joint index, extra pose after the nominal origin)`.
    pub origin_errors: Vec<(usize, Isometry3<f64>)>,
    /// When a gripper closes on an object, the object ends up this far off in the
    /// gripper's frame (translation, then rotation vector) from where the plan holds it.
    pub slip: [f64; 6],
    /// When a link touches an object other links already touch (a finger switch), the
    /// object turns by this angle (rad) about a random axis through its origin: the grasp
    /// shifts as it changes.
    pub contact_slip: f64,
    /// Pixel noise σ of detected tag corners (px).
    pub camera_noise_px: f64,
    /// Time from exposure to the measurement being available (s).
    pub camera_latency: f64,
    /// Camera frame rate (Hz).
    pub camera_rate: f64,
    /// Probability that a frame is lost.
    pub drop_rate: f64,
    /// From this time on the robot stops answering (a lost link), if set.
    pub link_lost_at: Option<f64>,
    /// Whether bodies hide tags: a tag is detected only when the lines of sight from the
    /// camera to its four corners cross no collision shape, as a detector needs every
    /// corner. The shapes the tag is stuck on (its centre within 2 mm of them) and those
    /// the camera sits in do not count: a convex face that faces the camera does not hide
    /// its own tag. Another shape of the tag's body does.
    pub occlusion: bool,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for Faults {
    fn default() -> Self {
        Faults {
            base_error: [0.0; 3],
            joint_offsets: Vec::new(),
            origin_errors: Vec::new(),
            slip: [0.0; 6],
            contact_slip: 0.0,
            camera_noise_px: 0.0,
            camera_latency: 0.0,
            camera_rate: 30.0,
            drop_rate: 0.0,
            link_lost_at: None,
            occlusion: true,
            seed: 1,
        }
    }
}

impl Faults {
    /// Offset the encoder of coordinate `name` (a cell coordinate name, e.g.
    /// `ur5/shoulder_pan_joint`) of `model` by `offset`.
    pub fn offset_encoder(&mut self, model: &Model, name: &str, offset: f64) -> Result<()> {
        let names = model.q_names();
        let i = names
            .iter()
            .position(|n| n == name)
            .ok_or_else(|| Error::unknown("coordinate", name, names.iter().map(String::as_str)))?;
        self.joint_offsets.push((i, offset));
        Ok(())
    }

    /// Put joint `name` of `model` off its nominal origin by `error` (after it).
    pub fn misplace_joint(
        &mut self,
        model: &Model,
        name: &str,
        error: Isometry3<f64>,
    ) -> Result<()> {
        self.origin_errors.push((model.joint_id(name)?, error));
        Ok(())
    }

    /// Fails unless every fault lies in its range ([`crate::bounds`]): finite, and small
    /// enough to be a fault rather than another world (slip and encoder offsets within
    /// ±1, a latency of at most 10 s, a drop rate in [0, 1], ...). [`Simulator::new`]
    /// checks it first.
    pub fn validate(&self) -> Result<()> {
        use crate::bounds::*;
        for (i, &v) in self.base_error.iter().enumerate() {
            SIM_BASE_ERROR.check(&format!("sim `base_error[{i}]`"), v)?;
        }
        for (i, &v) in self.slip.iter().enumerate() {
            SIM_SLIP.check(&format!("sim `slip[{i}]`"), v)?;
        }
        for &(c, v) in &self.joint_offsets {
            SIM_JOINT_OFFSET.check(&format!("sim `joint_offsets` of coordinate {c}"), v)?;
        }
        for &(j, e) in &self.origin_errors {
            for (i, &v) in e.translation.vector.iter().enumerate() {
                SIM_ORIGIN_ERROR.check(
                    &format!("sim `origin_errors` of joint {j}, translation[{i}]"),
                    v,
                )?;
            }
            let q = e.rotation.quaternion();
            if !(q.coords.iter().all(|v| v.is_finite()) && (q.norm() - 1.0).abs() < 1e-6) {
                return Err(Error::Invalid(format!(
                    "sim `origin_errors` of joint {j}: the rotation is not a unit quaternion"
                )));
            }
        }
        SIM_SLIP.check("sim `contact_slip`", self.contact_slip)?;
        SIM_CAMERA_NOISE.check("sim `camera_noise_px`", self.camera_noise_px)?;
        SIM_LATENCY.check("sim `latency`", self.camera_latency)?;
        SIM_CAMERA_RATE.check("sim `camera_rate`", self.camera_rate)?;
        SIM_DROP_RATE.check("sim `drop_rate`", self.drop_rate)?;
        if let Some(t) = self.link_lost_at {
            SIM_LINK_LOST_AT.check("sim `link_lost_at`", t)?;
        }
        Ok(())
    }
}

/// A held object in the simulated world: its pose in the gripper link.
#[derive(Debug, Clone)]
struct Held {
    object_q: usize,
    link: usize,
    offset: Isometry3<f64>,
}

/// A point of a link touching an object: the object follows its touching points as a
/// rigid body (fitted to them), each touching point stuck to the material point it
/// touched.
#[derive(Debug, Clone)]
struct Touch {
    object_q: usize,
    link: usize,
    /// The touching point in the link's frame.
    point: Vector3<f64>,
    /// The object's material point under it, in the object's frame.
    material: Vector3<f64>,
}

/// How far from a shape's surface a tag's centre may be and still count as stuck on it
/// (m): tags are declared on faces to within a millimetre.
const TAG_SURFACE: f64 = 2e-3;

/// Mixed into the seed of the cue images' noise stream.
const CUE_STREAM: u64 = 0x9e37_79b9_7f4a_7c15;

/// How long cue detections wait to be collected before they are dropped (s).
const CUE_BUFFER: f64 = 10.0;

/// The simulator.
#[derive(Debug, Clone)]
pub struct Simulator {
    /// The world's real kinematics.
    pub truth: Model,
    faults: Faults,
    sensors: Sensors,
    /// The robot's readings (and the objects' real poses), cell layout.
    q: DVector<f64>,
    vmax: DVector<f64>,
    command: DVector<f64>,
    robot_v: Vec<(usize, usize)>,
    time: f64,
    dt: f64,
    held: Vec<Held>,
    touches: Vec<Touch>,
    data: Data,
    rng: ChaCha8Rng,
    /// The cue images' noise, a stream of its own: declaring view-parameter cameras does
    /// not change the draws of the other faults of a seed.
    cue_rng: ChaCha8Rng,
    next_frame: f64,
    /// Detections exposed and not yet delivered (the camera's latency).
    pending: VecDeque<TagCorners>,
    /// Cue detections exposed and not yet delivered.
    pending_cues: VecDeque<CueDetection>,
    /// Per link: its rigid body's root link (see [`Model::rigid_root`]).
    root: Vec<usize>,
    /// Per cell object: the first coordinate of its pose.
    object_q: Vec<usize>,
}

impl Simulator {
    /// A simulator of `cell` starting at `q0` (the robot's readings), stepping by `dt`.
    pub fn new(
        cell: &Cell,
        sensors: Sensors,
        faults: Faults,
        q0: &DVector<f64>,
        dt: f64,
    ) -> Result<Simulator> {
        cell.model.check_configuration(q0)?;
        crate::bounds::SIM_TIME_STEP.check("simulator time step", dt)?;
        faults.validate()?;
        let mut truth = cell.model.clone();
        for &(j, extra) in &faults.origin_errors {
            let origin = truth
                .joints()
                .get(j)
                .ok_or_else(|| Error::Invalid(format!("origin error: no joint {j}")))?
                .origin;
            truth = truth.with_joint_origin(j, origin * extra);
        }
        // A relocalised cell's bases were moved by its correction: the world stays where
        // it was, so the error is what remains of it.
        if faults.base_error != [0.0; 3] || cell.localisation != Isometry3::identity() {
            let [dx, dy, dth] = faults.base_error;
            let e = crate::math::planar(dx, dy, dth) * cell.localisation.inverse();
            let mut found = false;
            for (ji, j) in cell.model.actuated_joints() {
                if j.kind == JointKind::Planar {
                    let origin = truth.joints()[ji].origin;
                    truth = truth.with_joint_origin(ji, e * origin);
                    found = true;
                }
            }
            if !found {
                return Err(Error::Invalid(
                    "base_error: the cell has no mobile base".into(),
                ));
            }
        }
        for &(i, _) in &faults.joint_offsets {
            if i >= q0.len() {
                return Err(Error::Invalid(format!("joint offset: no coordinate {i}")));
            }
        }
        let mut robot_v = Vec::new();
        for r in &cell.robots {
            robot_v.extend(r.q_indices.iter().copied().zip(r.v_indices.iter().copied()));
        }
        let vl = cell.model.velocity_limits();
        let n_links = cell.model.links().len();
        let rigid: Vec<(usize, Isometry3<f64>)> =
            (0..n_links).map(|l| cell.model.rigid_root(l)).collect();
        for t in &sensors.tags {
            if t.link >= n_links {
                return Err(Error::Invalid(format!(
                    "tag {}: no link {} in a {n_links}-link cell",
                    t.id, t.link
                )));
            }
        }
        for c in &sensors.cues {
            if c.link >= n_links {
                return Err(Error::Invalid(format!(
                    "cue `{}`: no link {} in a {n_links}-link cell",
                    c.name, c.link
                )));
            }
        }
        if let Some(c) = sensors.view_cameras.iter().find(|c| c.world.is_none()) {
            return Err(Error::Invalid(format!(
                "view camera `{}` has no placement in the world (its `eye`, `target` and `focal`): the simulator cannot image through it",
                c.name
            )));
        }
        Ok(Simulator {
            data: Data::new(&truth),
            truth,
            rng: ChaCha8Rng::seed_from_u64(faults.seed),
            cue_rng: ChaCha8Rng::seed_from_u64(faults.seed ^ CUE_STREAM),
            faults,
            sensors,
            q: q0.clone(),
            vmax: vl,
            command: DVector::zeros(cell.model.nv()),
            robot_v,
            time: 0.0,
            dt,
            held: Vec::new(),
            touches: Vec::new(),
            next_frame: 0.0,
            pending: VecDeque::new(),
            pending_cues: VecDeque::new(),
            root: rigid.iter().map(|r| r.0).collect(),
            object_q: cell.objects.iter().map(|o| o.q_index).collect(),
        })
    }

    /// Its clock (s): the periods stepped times the period, from 0.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The real configuration: readings plus encoder offsets (objects as they are).
    pub fn true_q(&self) -> DVector<f64> {
        let mut q = self.q.clone();
        for &(i, off) in &self.faults.joint_offsets {
            q[i] += off;
        }
        q
    }

    fn expose(&mut self) {
        let q = self.true_q();
        forward_kinematics(&self.truth, &mut self.data, &q);
        let dropped =
            self.faults.drop_rate > 0.0 && self.rng.random_range(0.0..1.0) < self.faults.drop_rate;
        if dropped {
            return;
        }
        for c in 0..self.sensors.cameras.len() {
            let cam = &self.sensors.cameras[c];
            let cam_pose = cam.pose(&self.data.link_poses[cam.link]);
            // The detected corners of every visible tag: a detector's output.
            for t in 0..self.sensors.tags.len() {
                let tag = self.sensors.tags[t];
                let tag_pose = tag.pose(&self.data.link_poses[tag.link]);
                if !tag_visible(&cam_pose, &cam.intrinsics, &tag_pose, tag.size) {
                    continue;
                }
                if self.faults.occlusion && self.hidden(&cam_pose, &tag_pose, tag.size) {
                    continue;
                }
                let Some(mut px) = project_tag(&cam_pose, &cam.intrinsics, &tag_pose, tag.size)
                else {
                    continue;
                };
                if add_pixel_noise(&mut px, self.faults.camera_noise_px, &mut self.rng).is_err() {
                    continue;
                }
                self.pending.push_back(TagCorners {
                    time: self.time,
                    available: self.time + self.faults.camera_latency,
                    camera: c,
                    id: tag.id,
                    pixels: px,
                });
            }
        }
        self.expose_cues();
    }

    /// The cues every view-parameter camera sees, through its real pinhole: in front, on
    /// the image, facing it (within 80° of their face's normal) and, with occlusion on, in
    /// a line of sight no other shape crosses. A detector reports the non-unique ones as
    /// anonymous dots, in image order.
    fn expose_cues(&mut self) {
        // A driver that never asks for cue images (one that measures by tags) does not
        // make them pile up: like a camera's buffer, the queue keeps the last seconds.
        while self
            .pending_cues
            .front()
            .is_some_and(|d| d.available < self.time - CUE_BUFFER)
        {
            self.pending_cues.pop_front();
        }
        for c in 0..self.sensors.view_cameras.len() {
            let Some((cam_pose, lens)) = self.sensors.view_cameras[c].world else {
                continue;
            };
            let eye = nalgebra::Point3::from(cam_pose.translation.vector);
            let first = self.pending_cues.len();
            for k in 0..self.sensors.cues.len() {
                let cue = &self.sensors.cues[k];
                let at = self.data.link_poses[cue.link];
                let p = at * cue.point;
                if let Some(n) = cue.normal {
                    let to_eye = eye - p;
                    if (at.rotation * n).angle(&to_eye) > TAG_MAX_VIEWING_ANGLE {
                        continue;
                    }
                }
                let Some(px) = project_world(&cam_pose, &lens, &p) else {
                    continue;
                };
                if !self.sensors.view_cameras[c].contains(&px) {
                    continue;
                }
                if self.faults.occlusion && self.point_hidden(&eye, &p) {
                    continue;
                }
                let mut px = [px];
                if add_pixel_noise(&mut px, self.faults.camera_noise_px, &mut self.cue_rng).is_err()
                {
                    continue;
                }
                let unique = self.sensors.cues[k].unique;
                self.pending_cues.push_back(CueDetection {
                    time: self.time,
                    available: self.time + self.faults.camera_latency,
                    camera: c,
                    cue: unique.then_some(k),
                    pixel: px[0],
                });
            }
            // Unique cues first, then the dots by image column: nothing in the order
            // tells which dot is which.
            self.pending_cues.make_contiguous()[first..].sort_by(|a, b| {
                (a.cue.is_none(), a.pixel.x)
                    .partial_cmp(&(b.cue.is_none(), b.pixel.x))
                    .unwrap_or(std::cmp::Ordering::Equal)
            });
        }
    }

    /// Whether a shape other than the one `p` is on (within 2 mm) and one the eye is in
    /// crosses the line of sight from `eye` to `p`.
    fn point_hidden(&self, eye: &nalgebra::Point3<f64>, p: &nalgebra::Point3<f64>) -> bool {
        let poses = &self.data.link_poses;
        self.truth.geometries.iter().any(|g| {
            let at = &poses[g.link];
            g.blocks(at, eye, p) && !g.touches(at, p, TAG_SURFACE) && !g.touches(at, eye, 0.0)
        })
    }

    /// Whether a shape hides some corner of the tag (at `tag_pose`) from the camera (at
    /// `cam_pose`), with `self.data` at the true configuration. The shape the tag is
    /// stuck on and one the camera sits in (its housing) do not count: a tag that faces
    /// the camera on a convex shape is not hidden by that shape.
    fn hidden(&self, cam_pose: &Isometry3<f64>, tag_pose: &Isometry3<f64>, size: f64) -> bool {
        self.hidden_by(cam_pose, tag_pose, size).is_some()
    }

    /// The link of the first shape that hides a corner of the tag (see [`Self::hidden`]).
    fn hidden_by(
        &self,
        cam_pose: &Isometry3<f64>,
        tag_pose: &Isometry3<f64>,
        size: f64,
    ) -> Option<usize> {
        let eye = nalgebra::Point3::from(cam_pose.translation.vector);
        let centre = nalgebra::Point3::from(tag_pose.translation.vector);
        let poses = &self.data.link_poses;
        tag_corners(size).iter().find_map(|c| {
            let corner = tag_pose * c;
            self.truth
                .geometries
                .iter()
                .find(|g| {
                    let at = &poses[g.link];
                    g.blocks(at, &eye, &corner)
                        && !g.touches(at, &centre, TAG_SURFACE)
                        && !g.touches(at, &eye, 0.0)
                })
                .map(|g| g.link)
        })
    }

    fn n_links(&self) -> usize {
        self.truth.links().len()
    }

    /// `link`'s point `point` (its frame) touches cell object `object` from now on: the
    /// object follows the points that touch it. A `switch` (a finger put down on an object
    /// others hold, not the first grasp) slips the object by [`Faults::contact_slip`].
    pub fn touch(
        &mut self,
        object: usize,
        link: usize,
        point: Vector3<f64>,
        switch: bool,
    ) -> Result<()> {
        let oq = self.object_coordinate(object, link)?;
        self.touches
            .retain(|t| !(t.object_q == oq && t.link == link));
        let q = self.true_q();
        forward_kinematics(&self.truth, &mut self.data, &q);
        let mut pose = space::pose_in(&self.q, oq);
        if switch
            && self.faults.contact_slip != 0.0
            && self.touches.iter().any(|t| t.object_q == oq)
        {
            let (a, b) = crate::vision::standard_normal_pair(&mut self.rng);
            let (c, _) = crate::vision::standard_normal_pair(&mut self.rng);
            let axis = Vector3::new(a, b, c);
            if let Some(axis) = nalgebra::Unit::try_new(axis, 1e-12) {
                let turn = UnitQuaternion::from_axis_angle(&axis, self.faults.contact_slip);
                pose.rotation = turn * pose.rotation;
                space::set_pose_in(&mut self.q, oq, &pose);
            }
        }
        self.touches.push(Touch {
            object_q: oq,
            link,
            point,
            material: Vector3::zeros(),
        });
        // The grasp as it now is: every touching point on the material under it.
        for t in self.touches.iter_mut().filter(|t| t.object_q == oq) {
            let tip = self.data.link_poses[t.link] * nalgebra::Point3::from(t.point);
            t.material = pose.inverse_transform_point(&tip).coords;
        }
        Ok(())
    }

    /// `link` no longer touches `object`.
    pub fn release(&mut self, object: usize, link: usize) -> Result<()> {
        let oq = self.object_coordinate(object, link)?;
        self.touches
            .retain(|t| !(t.object_q == oq && t.link == link));
        Ok(())
    }

    fn object_coordinate(&self, object: usize, link: usize) -> Result<usize> {
        if link >= self.n_links() {
            return Err(Error::Invalid(format!(
                "no link {link} in a {}-link cell",
                self.n_links()
            )));
        }
        self.object_q.get(object).copied().ok_or_else(|| {
            Error::Invalid(format!(
                "no object {object} in a cell of {}",
                self.object_q.len()
            ))
        })
    }

    /// Move every touched object to the rigid pose that best fits its touching points
    /// (Kabsch; with fewer than three it only translates: two points leave the turn
    /// about their line undefined).
    fn follow(&mut self) {
        if self.touches.is_empty() {
            return;
        }
        let q = self.true_q();
        forward_kinematics(&self.truth, &mut self.data, &q);
        let mut objects: Vec<usize> = self.touches.iter().map(|t| t.object_q).collect();
        objects.sort_unstable();
        objects.dedup();
        for oq in objects {
            let pairs: Vec<(Vector3<f64>, Vector3<f64>)> = self
                .touches
                .iter()
                .filter(|t| t.object_q == oq)
                .map(|t| {
                    let tip = self.data.link_poses[t.link] * nalgebra::Point3::from(t.point);
                    (t.material, tip.coords)
                })
                .collect();
            let pose = space::pose_in(&self.q, oq);
            let fitted = crate::math::fit_rigid(&pairs, pose.rotation);
            if fitted.translation.vector.iter().all(|v| v.is_finite()) {
                space::set_pose_in(&mut self.q, oq, &fitted);
            }
        }
    }

    fn carry(&mut self) {
        if self.held.is_empty() {
            return;
        }
        let q = self.true_q();
        forward_kinematics(&self.truth, &mut self.data, &q);
        for h in &self.held {
            let pose = self.data.link_poses[h.link] * h.offset;
            space::set_pose_in(&mut self.q, h.object_q, &pose);
        }
    }
}

impl Robot for Simulator {
    fn read(&mut self, q: &mut DVector<f64>) -> std::result::Result<f64, BackendError> {
        if self.faults.link_lost_at.is_some_and(|t| self.time >= t) {
            return Err(BackendError::LinkLost {
                last: self.faults.link_lost_at.unwrap_or(0.0),
            });
        }
        if q.len() != self.q.len() {
            return Err(BackendError::Rejected(format!(
                "a state of {} coordinates read into {}",
                self.q.len(),
                q.len()
            )));
        }
        q.copy_from(&self.q);
        Ok(self.time)
    }

    fn measures_objects(&self) -> bool {
        // It knows where every object is: the executor is told, as by a motion-capture
        // system.
        true
    }

    fn command(&mut self, velocity: &DVector<f64>) -> std::result::Result<(), BackendError> {
        if velocity.len() != self.command.len() || velocity.iter().any(|v| !v.is_finite()) {
            return Err(BackendError::Rejected(
                "velocity command of the wrong size or not finite".into(),
            ));
        }
        self.command.copy_from(velocity);
        Ok(())
    }

    fn step(&mut self) -> std::result::Result<(), BackendError> {
        if self.time + 1e-12 >= self.next_frame {
            self.expose();
            self.next_frame += 1.0 / self.faults.camera_rate;
        }
        // Actuators saturate at their speed limits.
        for &(qi, vi) in &self.robot_v {
            let v = self.command[vi].clamp(-self.vmax[vi], self.vmax[vi]);
            self.q[qi] += v * self.dt;
        }
        self.time += self.dt;
        self.carry();
        self.follow();
        Ok(())
    }

    fn grip(&mut self, command: &GripCommand) -> std::result::Result<(), BackendError> {
        let Some(object) = command.object else {
            return Ok(());
        };
        let Some(&oq) = self.object_q.get(object) else {
            return Err(BackendError::Gripper {
                gripper: command.gripper.clone(),
                action: if command.close { "close" } else { "open" },
                reason: format!("no object {object} in the cell"),
            });
        };
        let link = command.link;
        if link >= self.n_links() {
            return Err(BackendError::Gripper {
                gripper: command.gripper.clone(),
                action: if command.close { "close" } else { "open" },
                reason: format!("no link {link} in the cell"),
            });
        }
        if command.close {
            let q = self.true_q();
            forward_kinematics(&self.truth, &mut self.data, &q);
            let s = self.faults.slip;
            let slip = Isometry3::from_parts(
                Translation3::new(s[0], s[1], s[2]),
                UnitQuaternion::from_scaled_axis(Vector3::new(s[3], s[4], s[5])),
            );
            let offset = self.data.link_poses[link].inverse() * space::pose_in(&self.q, oq) * slip;
            self.held.retain(|h| h.object_q != oq);
            self.held.push(Held {
                object_q: oq,
                link,
                offset,
            });
            self.carry();
        } else {
            // Only this gripper lets go: after a handover the other one holds the object.
            self.held.retain(|h| h.object_q != oq || h.link != link);
        }
        Ok(())
    }

    fn stop(&mut self) {
        self.command.fill(0.0);
    }

    fn dt(&self) -> f64 {
        self.dt
    }
}

impl Cameras for Simulator {
    fn observe_cues(&mut self, out: &mut Vec<CueDetection>) {
        self.deliver_cues(out);
    }

    fn observe(&mut self, out: &mut Vec<TagCorners>) {
        while self
            .pending
            .front()
            .is_some_and(|s| s.available <= self.time + 1e-12)
        {
            if let Some(s) = self.pending.pop_front() {
                out.push(s);
            }
        }
    }
}

impl Simulator {
    fn deliver_cues(&mut self, out: &mut Vec<CueDetection>) {
        while self
            .pending_cues
            .front()
            .is_some_and(|s| s.available <= self.time + 1e-12)
        {
            if let Some(s) = self.pending_cues.pop_front() {
                out.push(s);
            }
        }
    }
}

impl GroundTruth for Simulator {
    fn truth(&self) -> (&Model, DVector<f64>) {
        (&self.truth, self.true_q())
    }

    fn unseen(&mut self, camera: usize, link: usize) -> Vec<TagUnseen> {
        let (Some(&root), Some(cam)) = (self.root.get(link), self.sensors.cameras.get(camera))
        else {
            return Vec::new();
        };
        let cam = cam.clone();
        let q = self.true_q();
        forward_kinematics(&self.truth, &mut self.data, &q);
        let cam_pose = cam.pose(&self.data.link_poses[cam.link]);
        let mut out = Vec::new();
        for tag in &self.sensors.tags {
            if self.root.get(tag.link) != Some(&root) {
                continue;
            }
            let (id, size) = (tag.id, tag.size);
            let tag_pose = tag.pose(&self.data.link_poses[tag.link]);
            let to_camera = cam_pose.translation.vector - tag_pose.translation.vector;
            let distance = to_camera.norm();
            let normal = tag_pose.rotation * Vector3::z();
            let angle = normal.angle(&to_camera).to_degrees();
            let px = project_tag(&cam_pose, &cam.intrinsics, &tag_pose, size);
            out.push(match px {
                None => TagUnseen::Behind { id, distance },
                Some(_)
                    if !tag_visible(&cam_pose, &cam.intrinsics, &tag_pose, size)
                        && angle > TAG_MAX_VIEWING_ANGLE.to_degrees() =>
                {
                    TagUnseen::Oblique {
                        id,
                        distance,
                        angle,
                    }
                }
                Some(px) if !px.iter().all(|p| cam.intrinsics.contains(p)) => {
                    TagUnseen::OutOfImage { id, distance }
                }
                Some(px) => {
                    let side = (0..4)
                        .map(|k| (px[(k + 1) % 4] - px[k]).norm())
                        .fold(f64::INFINITY, f64::min);
                    let by = if self.faults.occlusion {
                        self.hidden_by(&cam_pose, &tag_pose, size)
                    } else {
                        None
                    };
                    match by {
                        Some(l) => TagUnseen::Hidden {
                            id,
                            distance,
                            by: self.truth.links()[l].name.clone(),
                        },
                        None => TagUnseen::InView {
                            id,
                            distance,
                            pixels: side,
                        },
                    }
                }
            });
        }
        if out.is_empty() {
            out.push(TagUnseen::NoTag);
        }
        out
    }
}

impl Backend for Simulator {
    fn cameras(&mut self) -> Option<&mut dyn Cameras> {
        Some(self)
    }
    fn ground_truth(&mut self) -> Option<&mut dyn GroundTruth> {
        Some(self)
    }
}
