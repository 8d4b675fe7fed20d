//! The built-in simulator, with its faults, as a ROS 2 robot: [`SimNode`] publishes what a
//! `ros2_control` robot publishes (`joint_states`, `odom`, and the bodies its cameras
//! locate on `tf`) and takes its controllers' commands (a `joint_trajectory_controller`'s
//! trajectories, a `JointGroupVelocityController`'s velocities, a base's `cmd_vel`),
//! following them as those controllers do: a trajectory to its end and then at rest, a
//! velocity until the next, a base velocity until its timeout.

use crate::msg::{self, JointState, JointTrajectory, Odometry, TfMessage};
use crate::robot::{yaw_quaternion, Joints};
use crate::{node, reliable_qos, ros_now, Ros2Error};
use nalgebra::DVector;
use ros2_client::dds::{Publisher, Subscription};
use std::time::{Duration, Instant};
use strata_core::cell::Cell;
use strata_core::exec::{Cameras, GroundTruth, Robot, Simulator};
use strata_core::vision::{Estimator, Sensors, Sighting, TagCorners};

/// How the simulator node is reached and behaves.
#[derive(Debug, Clone, PartialEq)]
pub struct SimNodeOptions {
    /// The DDS domain.
    pub domain: u16,
    /// The robot's namespace.
    pub namespace: String,
    /// Which of the cell's robots (`None`: the only one).
    pub robot: Option<String>,
    /// Topics, relative to the namespace.
    pub joint_states: String,
    /// The base's odometry.
    pub odometry: String,
    /// The base's velocity command.
    pub cmd_vel: String,
    /// Where the bodies the cameras locate are published (`None`: not published).
    pub poses: Option<String>,
    /// The `joint_trajectory_controller`'s name.
    pub trajectory_controller: String,
    /// The `JointGroupVelocityController`'s name.
    pub velocity_controller: String,
    /// A base velocity older than this is dropped (s), as `diff_drive_controller`'s
    /// `cmd_vel_timeout`.
    pub cmd_vel_timeout: f64,
    /// Gain of the trajectory follower on the position error (1/s).
    pub gain: f64,
    /// A gripper command above this closes the gripper, below opens it.
    pub gripper_threshold: f64,
    /// Serve this long (s), or until stopped ([`strata_core::exec::request_stop`]).
    pub duration: Option<f64>,
    /// Take the base's velocity as `geometry_msgs/TwistStamped`, else `Twist`.
    pub stamped_cmd_vel: bool,
}

impl Default for SimNodeOptions {
    fn default() -> Self {
        SimNodeOptions {
            domain: 0,
            namespace: String::new(),
            robot: None,
            joint_states: "joint_states".into(),
            odometry: "odom".into(),
            cmd_vel: "cmd_vel".into(),
            poses: Some("tf".into()),
            trajectory_controller: "joint_trajectory_controller".into(),
            velocity_controller: "velocity_controller".into(),
            cmd_vel_timeout: 0.5,
            gain: 50.0,
            gripper_threshold: 0.5,
            duration: None,
            stamped_cmd_vel: true,
        }
    }
}

/// The robot moving on after the last command it heard, to rest.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Coast {
    /// Simulator time of the last command (s).
    pub at: f64,
    /// How far the joints really went after it (the joint-space norm, rad or m).
    pub distance: f64,
    /// The largest single joint's travel.
    pub largest: f64,
    /// How long until they rested (s).
    pub duration: f64,
    /// The fastest joint's speed when the last command came (rad/s or m/s).
    pub speed: f64,
}

/// What a serve did.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct NodeReport {
    /// Periods simulated.
    pub periods: usize,
    /// Periods that started more than a period late (the loop caught up).
    pub late: usize,
    /// Commands received (trajectories and velocities).
    pub commands: usize,
    /// Of which trajectories.
    pub trajectories: usize,
    /// Of which velocity commands.
    pub velocities: usize,
    /// Every coast to rest after the commands stopped.
    pub coasts: Vec<Coast>,
    /// Simulator time at the end (s).
    pub time: f64,
    /// Where each object really is at the end: its name and pose in the world.
    pub objects: Vec<(String, nalgebra::Isometry3<f64>)>,
}

/// A trajectory being followed: points `(time from its start, positions, velocities)` in
/// the joints' order, from the state it started at.
struct Following {
    start: f64,
    points: Vec<(f64, Vec<f64>, Vec<f64>)>,
}

/// The simulator as a ROS 2 robot.
pub struct SimNode {
    sim: Simulator,
    options: SimNodeOptions,
    joints: Joints,
    names: Vec<String>,
    dt: f64,
    estimator: Estimator,
    cameras: Vec<String>,
    links: Vec<String>,
    states: Publisher<JointState>,
    odometry: Option<Publisher<Odometry>>,
    tf: Option<Publisher<TfMessage>>,
    trajectories: Subscription<JointTrajectory>,
    velocities: Subscription<msg::Float64MultiArray>,
    twists: Option<Subscription<msg::Twist>>,
    twists_stamped: Option<Subscription<msg::TwistStamped>>,
    /// Per gripper of the robot: its command's reader, and the object it holds.
    grippers: Vec<(
        strata_core::graph::Gripper,
        Subscription<msg::Float64MultiArray>,
        Option<usize>,
    )>,
    /// Where the fingers are driven (by `q` index), as a gripper's position controller.
    finger_targets: Vec<(usize, usize, f64)>,
    /// Where each gripper's fingers were before it closed, to open them back to.
    opened: Vec<Vec<(usize, f64)>>,
    /// The handles on objects: the object (by index), its link, the handle's frame there.
    handles: Vec<(usize, usize, nalgebra::Isometry3<f64>)>,
    /// The cell, for its objects' poses.
    cell: Cell,
    _node: ros2_client::dds::Node,
}

impl SimNode {
    /// The simulator `sim` of `cell` (its sensors `sensors`) as a ROS 2 robot.
    pub fn new(
        cell: &Cell,
        sensors: &Sensors,
        sim: Simulator,
        options: &SimNodeOptions,
    ) -> Result<SimNode, Ros2Error> {
        let joints = Joints::of(cell, options.robot.as_deref(), 1.0)?;
        let ns = options.namespace.as_str();
        let mut node = node(options.domain, ns, "strata_sim")?;
        let dds = |what: String| {
            move |e: ros2_client::CreateError| Ros2Error::Dds {
                what,
                why: format!("{e:?}"),
            }
        };
        let rq = reliable_qos();
        let t = crate::make_topic::<JointState>(&node, ns, &options.joint_states, &rq)?;
        let states = node
            .create_publisher(&t, Some(rq.clone()))
            .map_err(dds("joint states".into()))?;
        let odometry = match joints.base {
            Some(_) => {
                let t = crate::make_topic::<Odometry>(&node, ns, &options.odometry, &rq)?;
                Some(
                    node.create_publisher(&t, Some(rq.clone()))
                        .map_err(dds("odometry".into()))?,
                )
            }
            None => None,
        };
        let tf = match &options.poses {
            Some(p) => {
                let t = crate::make_topic::<TfMessage>(&node, ns, p, &rq)?;
                Some(
                    node.create_publisher(&t, Some(rq.clone()))
                        .map_err(dds("tf".into()))?,
                )
            }
            None => None,
        };
        // Commands are read reliably, as the controllers do.
        let topic = format!("{}/joint_trajectory", options.trajectory_controller);
        let t = crate::make_topic::<JointTrajectory>(&node, ns, &topic, &rq)?;
        let trajectories = node
            .create_subscription(&t, Some(rq.clone()))
            .map_err(dds(topic))?;
        let topic = format!("{}/commands", options.velocity_controller);
        let t = crate::make_topic::<msg::Float64MultiArray>(&node, ns, &topic, &rq)?;
        let velocities = node
            .create_subscription(&t, Some(rq.clone()))
            .map_err(dds(topic))?;
        let (mut twists, mut twists_stamped) = (None, None);
        if joints.base.is_some() {
            if options.stamped_cmd_vel {
                let t = crate::make_topic::<msg::TwistStamped>(&node, ns, &options.cmd_vel, &rq)?;
                twists_stamped = Some(
                    node.create_subscription(&t, Some(rq.clone()))
                        .map_err(dds("cmd_vel".into()))?,
                );
            } else {
                let t = crate::make_topic::<msg::Twist>(&node, ns, &options.cmd_vel, &rq)?;
                twists = Some(
                    node.create_subscription(&t, Some(rq.clone()))
                        .map_err(dds("cmd_vel".into()))?,
                );
            }
        }
        let mut grippers = Vec::new();
        for (gi, name, _) in &joints.grippers {
            let topic = crate::Ros2Options::gripper_topic(name);
            let t = crate::make_topic::<msg::Float64MultiArray>(&node, ns, &topic, &rq)?;
            let r = node
                .create_subscription(&t, Some(rq.clone()))
                .map_err(dds(topic))?;
            grippers.push((cell.grippers[*gi].clone(), r, None));
        }
        let handles = cell
            .handles
            .iter()
            .filter_map(|h| {
                let o = cell.objects.iter().position(|o| o.link == h.link)?;
                Some((o, h.link, h.frame))
            })
            .collect();
        let (q0, _) = {
            let (m, q) = sim.truth();
            (q, m.nv())
        };
        let finger_targets = joints
            .fingers
            .iter()
            .map(|(_, qi, vi)| (*qi, *vi, q0[*qi]))
            .collect();
        Ok(SimNode {
            opened: vec![Vec::new(); grippers.len()],
            finger_targets,
            twists_stamped,
            cell: cell.clone(),
            grippers,
            handles,
            dt: sim.dt(),
            sim,
            names: joints.state_names(),
            joints,
            options: options.clone(),
            estimator: Estimator::new(&cell.model, sensors)?,
            cameras: sensors.cameras.iter().map(|c| c.name.clone()).collect(),
            links: cell.model.links().iter().map(|l| l.name.clone()).collect(),
            states,
            odometry,
            tf,
            trajectories,
            velocities,
            twists,
            _node: node,
        })
    }

    /// The simulator.
    pub fn simulator(&self) -> &Simulator {
        &self.sim
    }

    /// Run in real time until `duration` has passed or a stop is requested; `coast` is
    /// called with each coast to rest as it ends.
    pub fn serve(&mut self, mut coast: impl FnMut(&Coast)) -> Result<NodeReport, Ros2Error> {
        let mut report = NodeReport::default();
        let nq = self.sim.true_q().len();
        let mut q = DVector::zeros(nq);
        // The simulator's clock on ROS time: its start now.
        let _ = self.sim.read(&mut q);
        let t_start = self.stamp_now(&mut q);
        let epoch = ros_now() - t_start;
        let wall = Instant::now();
        let mut v = DVector::zeros(self.velocity_len());
        let mut following: Option<Following> = None;
        let mut velocity: Option<Vec<f64>> = None;
        let mut twist: Option<(f64, msg::Twist)> = None;
        let mut last_command: Option<(f64, DVector<f64>)> = None;
        let mut speed = 0.0;
        let mut resting_since: Option<f64> = None;
        let (mut tags, mut seen) = (Vec::<TagCorners>::new(), Vec::<Sighting>::new());
        let mut t = t_start;
        loop {
            if strata_core::exec::stop_requested()
                || self.options.duration.is_some_and(|d| t - t_start >= d)
            {
                break;
            }
            // Commands.
            while let Ok(Some((m, _))) = self.trajectories.take() {
                report.commands += 1;
                report.trajectories += 1;
                let map: Vec<Option<usize>> = m
                    .joint_names
                    .iter()
                    .map(|j| self.joints.names.iter().position(|x| x == j))
                    .collect();
                // From where the joints are, at the speed the trajectory starts with (the
                // commanded speed: the sim's own includes the follower's correction, and
                // feeding it back would integrate it).
                let here: Vec<f64> = self.joints.q.iter().map(|&qi| q[qi]).collect();
                let mut going = vec![0.0; here.len()];
                if let Some(first) = m.points.first() {
                    for (k, i) in map.iter().enumerate() {
                        if let (Some(i), Some(x)) = (*i, first.velocities.get(k)) {
                            going[i] = if x.is_finite() { *x } else { 0.0 };
                        }
                    }
                }
                let mut points = vec![(0.0, here.clone(), going)];
                for p in &m.points {
                    let t = p.time_from_start.secs();
                    let finite = p
                        .positions
                        .iter()
                        .chain(&p.velocities)
                        .all(|x| x.is_finite());
                    // A point the controller would refuse: of the wrong size, not finite,
                    // not after the one before.
                    if p.positions.len() != map.len()
                        || !(p.velocities.is_empty() || p.velocities.len() == map.len())
                        || !finite
                        || points.last().is_some_and(|l| t <= l.0)
                    {
                        continue;
                    }
                    let (mut x, mut xd) = (here.clone(), vec![0.0; here.len()]);
                    for (k, i) in map.iter().enumerate() {
                        if let Some(i) = *i {
                            x[i] = p.positions[k];
                            xd[i] = p.velocities.get(k).copied().unwrap_or(0.0);
                        }
                    }
                    points.push((t, x, xd));
                }
                following = Some(Following { start: t, points });
                velocity = None;
                last_command = Some((t, self.sim.true_q()));
                resting_since = None;
            }
            while let Ok(Some((m, _))) = self.velocities.take() {
                report.commands += 1;
                report.velocities += 1;
                if m.data.len() == self.joints.names.len() && m.data.iter().all(|x| x.is_finite()) {
                    velocity = Some(m.data);
                    following = None;
                    last_command = Some((t, self.sim.true_q()));
                    resting_since = None;
                }
            }
            let mut twisted = Vec::new();
            if let Some(s) = &self.twists {
                while let Ok(Some((m, _))) = s.take() {
                    twisted.push(m);
                }
            }
            if let Some(s) = &self.twists_stamped {
                while let Ok(Some((m, _))) = s.take() {
                    twisted.push(m.twist);
                }
            }
            for m in twisted {
                let finite = [m.linear.x, m.linear.y, m.angular.z]
                    .iter()
                    .all(|x| x.is_finite());
                if finite {
                    twist = Some((t, m));
                    last_command = Some((t, self.sim.true_q()));
                    resting_since = None;
                }
            }
            self.grip();
            // What the controllers make of them.
            v.fill(0.0);
            for (k, (&qi, &vi)) in self.joints.q.iter().zip(&self.joints.v).enumerate() {
                v[vi] = match (&following, &velocity) {
                    (_, Some(vel)) => vel[k],
                    (Some(f), None) => follow(f, t, k, q[qi], self.options.gain),
                    (None, None) => 0.0,
                };
            }
            // The fingers' position controllers.
            for &(qi, vi, target) in &self.finger_targets {
                v[vi] = self.options.gain * (target - q[qi]);
            }
            if let (Some((qb, vb)), Some((at, tw))) = (self.joints.base, &twist) {
                if t - at <= self.options.cmd_vel_timeout {
                    let yaw = q[qb + 2];
                    let (c, s) = (yaw.cos(), yaw.sin());
                    v[vb] = c * tw.linear.x - s * tw.linear.y;
                    v[vb + 1] = s * tw.linear.x + c * tw.linear.y;
                    v[vb + 2] = tw.angular.z;
                }
            }
            if last_command.as_ref().is_some_and(|(at, _)| *at == t) {
                speed = self
                    .joints
                    .v
                    .iter()
                    .map(|&vi| v[vi].abs())
                    .fold(0.0, f64::max);
            }
            // A coast ends when the robot has rested for a few periods.
            if let Some((at, q_then)) = &last_command {
                if t - at > 2.0 * self.dt && v.norm() < 1e-4 {
                    let since = *resting_since.get_or_insert(t);
                    if t - since >= 5.0 * self.dt {
                        let now = self.sim.true_q();
                        let d: Vec<f64> = self
                            .joints
                            .q
                            .iter()
                            .map(|&qi| (now[qi] - q_then[qi]).abs())
                            .collect();
                        let c = Coast {
                            at: *at,
                            distance: d.iter().map(|x| x * x).sum::<f64>().sqrt(),
                            largest: d.iter().copied().fold(0.0, f64::max),
                            duration: since - at,
                            speed,
                        };
                        coast(&c);
                        report.coasts.push(c);
                        last_command = None;
                    }
                } else {
                    resting_since = None;
                }
            }
            // One period, in real time; a late loop steps again to catch up (at most 5).
            let _ = self.sim.command(&v);
            let mut steps = 0;
            loop {
                if self.sim.step().is_err() {
                    break;
                }
                report.periods += 1;
                steps += 1;
                t = self.stamp_now(&mut q);
                let behind = wall.elapsed().as_secs_f64() - (t - t_start);
                if behind < self.dt || steps >= 5 {
                    break;
                }
            }
            if steps > 1 {
                report.late += 1;
            }
            // What the robot publishes; a lost link (a fault) says nothing.
            if let Ok(stamp) = self.sim.read(&mut q) {
                let header = msg::Header {
                    stamp: msg::Time::from_secs(epoch + stamp),
                    frame_id: String::new(),
                };
                let state = JointState {
                    header: header.clone(),
                    name: self.names.clone(),
                    position: self
                        .joints
                        .q
                        .iter()
                        .chain(self.joints.fingers.iter().map(|(_, qi, _)| qi))
                        .map(|&qi| q[qi])
                        .collect(),
                    velocity: self
                        .joints
                        .v
                        .iter()
                        .chain(self.joints.fingers.iter().map(|(_, _, vi)| vi))
                        .map(|&vi| v[vi])
                        .collect(),
                    effort: Vec::new(),
                };
                let _ = self.states.publish(state);
                if let (Some(p), Some((qb, vb))) = (&self.odometry, self.joints.base) {
                    let mut o = Odometry {
                        header: msg::Header {
                            frame_id: "odom".into(),
                            ..header.clone()
                        },
                        child_frame_id: "base_link".into(),
                        ..Odometry::default()
                    };
                    o.pose.pose.position = msg::Vector3 {
                        x: q[qb],
                        y: q[qb + 1],
                        z: 0.0,
                    };
                    o.pose.pose.orientation = yaw_quaternion(q[qb + 2]);
                    let (c, s) = (q[qb + 2].cos(), q[qb + 2].sin());
                    o.twist.twist.linear = msg::Vector3 {
                        x: c * v[vb] + s * v[vb + 1],
                        y: -s * v[vb] + c * v[vb + 1],
                        z: 0.0,
                    };
                    o.twist.twist.angular.z = v[vb + 2];
                    let _ = p.publish(o);
                }
                tags.clear();
                self.sim.observe(&mut tags);
                if let (Some(p), false) = (&self.tf, tags.is_empty()) {
                    seen.clear();
                    self.estimator.estimate(&tags, &mut seen);
                    let transforms = seen
                        .iter()
                        .filter_map(|s| {
                            Some(msg::TransformStamped {
                                header: msg::Header {
                                    stamp: msg::Time::from_secs(epoch + s.time),
                                    frame_id: self.cameras.get(s.camera)?.clone(),
                                },
                                child_frame_id: self.links.get(s.link)?.clone(),
                                transform: (&s.pose).into(),
                            })
                        })
                        .collect::<Vec<_>>();
                    if !transforms.is_empty() {
                        let _ = p.publish(TfMessage { transforms });
                    }
                }
            }
            let due = Duration::from_secs_f64((t - t_start).max(0.0));
            if let Some(wait) = due.checked_sub(wall.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        report.time = t;
        let (_, truth) = self.sim.truth();
        report.objects = self
            .cell
            .objects
            .iter()
            .filter_map(|o| Some((o.name.clone(), self.cell.object_pose(&truth, &o.name).ok()?)))
            .collect();
        Ok(report)
    }

    /// A gripper told to close holds the object whose handle it is on (the nearest
    /// within 3 cm of its frame, as the simulator really has them); told to open, lets it go.
    fn grip(&mut self) {
        let mut told = Vec::new();
        for (k, (_, reader, _)) in self.grippers.iter().enumerate() {
            while let Ok(Some((m, _))) = reader.take() {
                if let Some(&value) = m.data.first() {
                    told.push((k, value));
                }
            }
        }
        // Most periods nothing is told: no kinematics then.
        if told.is_empty() {
            return;
        }
        let (model, q) = self.sim.truth();
        let mut data = strata_core::model::Data::new(model);
        strata_core::model::forward_kinematics(model, &mut data, &q);
        let mut commands = Vec::new();
        for (k, value) in told {
            let (g, _, held) = &mut self.grippers[k];
            {
                let close = value > self.options.gripper_threshold;
                let object = if close {
                    let at = data.pose(g.link) * g.frame;
                    self.handles
                        .iter()
                        .map(|(o, link, frame)| {
                            let h = data.pose(*link) * frame;
                            (*o, (h.translation.vector - at.translation.vector).norm())
                        })
                        .filter(|(_, d)| *d < 0.03)
                        .min_by(|a, b| a.1.total_cmp(&b.1))
                        .map(|(o, _)| o)
                } else {
                    held.take()
                };
                if close {
                    *held = object;
                }
                commands.push((k, close, object));
            }
        }
        for (k, close, object) in commands {
            // The fingers, as the gripper's position controller moves them: closed until
            // they touch the object, opened back to where they were.
            let g = self.grippers[k].0.clone();
            let moves = match (close, object) {
                (true, Some(o)) => {
                    let closed = strata_core::exec::close_fingers(
                        &self.cell,
                        g.link,
                        self.cell.objects[o].link,
                        &q,
                    );
                    self.opened[k] = closed.iter().map(|&(qi, _)| (qi, q[qi])).collect();
                    closed
                }
                (false, _) => std::mem::take(&mut self.opened[k]),
                _ => Vec::new(),
            };
            for (qi, value) in moves {
                if let Some(f) = self.finger_targets.iter_mut().find(|f| f.0 == qi) {
                    f.2 = value;
                }
            }
            let c = strata_core::exec::GripCommand {
                gripper: g.name.clone(),
                link: g.link,
                object,
                close,
            };
            if let Err(e) = self.sim.grip(&c) {
                eprintln!("sim-node: {e}");
            }
        }
    }

    fn velocity_len(&mut self) -> usize {
        let (model, _) = self.sim.truth();
        model.nv()
    }

    /// The simulator's time (s), read through its state.
    fn stamp_now(&mut self, q: &mut DVector<f64>) -> f64 {
        match self.sim.read(q) {
            Ok(t) => t,
            // A lost link still keeps time.
            Err(_) => self.sim.time(),
        }
    }
}

/// Joint `k`'s velocity following `f` at time `t` from position `x`: between points, the
/// cubic through their positions and velocities (a joint_trajectory_controller's spline),
/// its slope plus `gain` times the position error; at rest on the last point past it.
fn follow(f: &Following, t: f64, k: usize, x: f64, gain: f64) -> f64 {
    let tau = t - f.start;
    let Some(last) = f.points.last() else {
        return 0.0;
    };
    if tau >= last.0 {
        return gain * (last.1[k] - x);
    }
    let i = f
        .points
        .iter()
        .position(|p| p.0 > tau)
        .unwrap_or(f.points.len() - 1)
        .max(1);
    let (a, b) = (&f.points[i - 1], &f.points[i]);
    let h = (b.0 - a.0).max(1e-9);
    let s = ((tau - a.0) / h).clamp(0.0, 1.0);
    let (p0, p1, m0, m1) = (a.1[k], b.1[k], a.2[k] * h, b.2[k] * h);
    // Hermite basis and its derivative in s.
    let (s2, s3) = (s * s, s * s * s);
    let p = (2.0 * s3 - 3.0 * s2 + 1.0) * p0
        + (s3 - 2.0 * s2 + s) * m0
        + (-2.0 * s3 + 3.0 * s2) * p1
        + (s3 - s2) * m1;
    let dp = (6.0 * s2 - 6.0 * s) * p0
        + (3.0 * s2 - 4.0 * s + 1.0) * m0
        + (-6.0 * s2 + 6.0 * s) * p1
        + (3.0 * s2 - 2.0 * s) * m1;
    dp / h + gain * (p - x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// By hand: a trajectory from 0 to 0.01 over 10 ms at 1 rad/s at both ends is a
    /// straight line followed at 1 rad/s, the position error fed back; from rest to rest
    /// the cubic's slope peaks mid-way at 1.5 times the mean, 1.5 rad/s; at rest on its
    /// end point past it.
    #[test]
    fn a_trajectory_is_followed_then_held_at_its_end() {
        let line = Following {
            start: 1.0,
            points: vec![(0.0, vec![0.0], vec![1.0]), (0.01, vec![0.01], vec![1.0])],
        };
        assert!((follow(&line, 1.005, 0, 0.005, 50.0) - 1.0).abs() < 1e-12);
        assert!((follow(&line, 1.005, 0, 0.004, 50.0) - 1.05).abs() < 1e-12);
        assert_eq!(follow(&line, 1.02, 0, 0.01, 50.0), 0.0);
        assert!((follow(&line, 1.02, 0, 0.0098, 50.0) - 0.01).abs() < 1e-12);
        let rest = Following {
            start: 0.0,
            points: vec![(0.0, vec![0.0], vec![0.0]), (0.01, vec![0.01], vec![0.0])],
        };
        assert!((follow(&rest, 0.005, 0, 0.005, 50.0) - 1.5).abs() < 1e-12);
        assert!(follow(&rest, 0.0, 0, 0.0, 50.0).abs() < 1e-12);
    }
}
