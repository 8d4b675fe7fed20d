//! A robot of the cell driven over ROS 2: [`Ros2Robot`], a
//! [`Backend`](strata_core::exec::Backend).

use crate::limits::{braking_trajectory, JointLimits, LimitWatch, Limiter};
use crate::msg::{self, JointState, JointTrajectory, JointTrajectoryPoint, Odometry, TfMessage};
use crate::{node, reliable_qos, ros_now, state_qos, CommandMode, Ros2Error, Ros2Options};
use nalgebra::{DVector, UnitQuaternion};
use ros2_client::dds::{Publisher, Subscription};
use std::time::{Duration, Instant};
use strata_core::cell::Cell;
use strata_core::exec::{Backend, BackendError, Cameras, GripCommand, Robot};
use strata_core::model::JointKind;
use strata_core::vision::{Sensors, Sighting};

/// The cell's joints of the robot, as the robot names them.
#[derive(Debug, Clone)]
pub(crate) struct Joints {
    /// ROS names (the URDF's, without the cell's `robot/` prefix).
    pub names: Vec<String>,
    /// Their coordinates in the cell's `q` and velocity.
    pub q: Vec<usize>,
    pub v: Vec<usize>,
    /// The planar base joint's first coordinate and velocity, if the robot has one.
    pub base: Option<(usize, usize)>,
    /// Limits, per joint of `names`.
    pub limits: Vec<JointLimits>,
    /// The robot's grippers: by index in the cell's, their names in the robot, and the
    /// finger joints of each (indices in `fingers`).
    pub grippers: Vec<(usize, String, Vec<usize>)>,
    /// The end effectors' finger joints (the SRDF's): read from the joint states, moved by
    /// the grippers' own controllers, not in the arm's command. ROS name, `q` and `v` index.
    pub fingers: Vec<(String, usize, usize)>,
}

impl Joints {
    /// The names a joint state must carry: the driven joints, then the fingers.
    pub(crate) fn state_names(&self) -> Vec<String> {
        let fingers = self.fingers.iter().map(|(n, _, _)| n);
        self.names.iter().chain(fingers).cloned().collect()
    }

    /// The velocity coordinates the robot is driven on: its joints, then its base's.
    pub(crate) fn driven(&self) -> Vec<usize> {
        let base = self.base.iter().flat_map(|&(_, vb)| [vb, vb + 1, vb + 2]);
        self.v.iter().copied().chain(base).collect()
    }
}

impl Joints {
    /// The joints of robot `robot` (the only one when `None`) of `cell`.
    pub(crate) fn of(
        cell: &Cell,
        robot: Option<&str>,
        acceleration: f64,
    ) -> Result<Joints, Ros2Error> {
        let r = match robot {
            Some(name) => cell.robots.iter().find(|r| r.name == name).ok_or_else(|| {
                Ros2Error::Cell(format!(
                    "the cell has no robot `{name}` (robots: {})",
                    cell.robots
                        .iter()
                        .map(|r| r.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })?,
            None => match cell.robots.as_slice() {
                [r] => r,
                [] => return Err(Ros2Error::Cell("the cell has no robot".into())),
                rs => {
                    return Err(Ros2Error::Cell(format!(
                    "the cell has {} robots ({}): say which one this connection drives (`robot`)",
                    rs.len(),
                    rs.iter()
                        .map(|r| r.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                )))
                }
            },
        };
        let prefix = format!("{}/", r.name);
        let mut j = Joints {
            names: Vec::new(),
            q: Vec::new(),
            v: Vec::new(),
            base: None,
            limits: Vec::new(),
            grippers: Vec::new(),
            fingers: Vec::new(),
        };
        let vmax = cell.model.velocity_limits();
        for (_, joint) in cell.model.actuated_joints() {
            let Some(name) = joint.name.strip_prefix(&prefix) else {
                continue;
            };
            match joint.kind {
                JointKind::Planar => {
                    if j.base.is_some() {
                        return Err(Ros2Error::Cell(format!(
                            "robot `{}` has two planar base joints",
                            r.name
                        )));
                    }
                    j.base = Some((joint.q_index, joint.v_index));
                }
                JointKind::Floating => {
                    return Err(Ros2Error::Cell(format!(
                        "joint `{}` is floating: a robot's floating base is not driven over ROS 2",
                        joint.name
                    )))
                }
                _ if r.gripper_coordinates.contains(&joint.q_index) => {
                    j.fingers
                        .push((name.to_string(), joint.q_index, joint.v_index));
                }
                _ => {
                    j.names.push(name.to_string());
                    j.q.push(joint.q_index);
                    j.v.push(joint.v_index);
                    let l = joint.limit;
                    j.limits.push(JointLimits {
                        lower: if joint.kind == JointKind::Continuous {
                            f64::NEG_INFINITY
                        } else {
                            l.lower
                        },
                        upper: if joint.kind == JointKind::Continuous {
                            f64::INFINITY
                        } else {
                            l.upper
                        },
                        // As the executor holds it (the URDF's velocity).
                        velocity: vmax[joint.v_index],
                        acceleration,
                    });
                }
            }
        }
        for (gi, g) in cell.grippers.iter().enumerate() {
            if cell
                .robot_of_link(g.link)
                .is_some_and(|k| cell.robots[k].name == r.name)
            {
                let name = g.name.strip_prefix(&prefix).unwrap_or(&g.name);
                let own = strata_core::exec::gripper_fingers(cell, g.link);
                let fingers = (0..j.fingers.len())
                    .filter(|&k| own.contains(&j.fingers[k].1))
                    .collect();
                j.grippers.push((gi, name.to_string(), fingers));
            }
        }
        if j.names.is_empty() && j.base.is_none() {
            return Err(Ros2Error::Cell(format!(
                "robot `{}` has no joint to drive",
                r.name
            )));
        }
        Ok(j)
    }
}

/// How the loop kept its period.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RobotStats {
    /// Periods run.
    pub periods: usize,
    /// Periods that started later than one period after they were due.
    pub missed: usize,
    /// Joint states received.
    pub states: usize,
    /// Commands whose velocity the limiter changed.
    pub limited: usize,
}

/// A robot driven by `ros2_control` over ROS 2.
pub struct Ros2Robot {
    options: Ros2Options,
    joints: Joints,
    /// Per name of the last state's layout, its place in `names`; whether that layout
    /// has every one of them.
    index: Vec<Option<usize>>,
    layout: Vec<String>,
    covered: bool,
    /// What a state must carry ([`Joints::state_names`]), and the velocity coordinates
    /// driven ([`Joints::driven`]).
    names: Vec<String>,
    driven: Vec<usize>,
    states: Subscription<JointState>,
    odometry: Option<Subscription<Odometry>>,
    tf: Option<Subscription<TfMessage>>,
    trajectory: Option<Publisher<JointTrajectory>>,
    velocity: Option<Publisher<msg::Float64MultiArray>>,
    twist: Option<Publisher<msg::Twist>>,
    twist_stamped: Option<Publisher<msg::TwistStamped>>,
    /// Per gripper of the robot: its cell name, its command's publisher, its fingers.
    grippers: Vec<(String, Publisher<msg::Float64MultiArray>, usize)>,
    // Kept alive: its participant is the entities' own.
    _node: ros2_client::dds::Node,
    limiter: Limiter,
    /// The latest state: positions of the joints then the fingers, its stamp, when it
    /// arrived.
    position: Vec<f64>,
    stamp: f64,
    arrived: Instant,
    /// The base's pose (x, y, θ, its heading unwrapped) from odometry, if a base, and
    /// when it arrived.
    base: Option<[f64; 3]>,
    odometry_arrived: Instant,
    /// The last trajectory sent: when, from where, at what speed (for a stop that brakes
    /// from where the robot is heading).
    sent: Option<(Instant, Vec<f64>, Vec<f64>)>,
    /// A stop was sent since the last command.
    stopped: bool,
    /// Camera and link by ROS frame.
    cameras: Vec<String>,
    links: Vec<String>,
    poses: Vec<Sighting>,
    next: Instant,
    stats: RobotStats,
    /// Scratch, allocated once.
    v: DVector<f64>,
    q: DVector<f64>,
    vj: DVector<f64>,
    /// The joint the limiter last held at a position limit, and what to tell the run.
    at_limit: LimitWatch,
    notices: Vec<String>,
}

impl Ros2Robot {
    /// Connect to the robot of `cell` that `options` name: make the participant and its
    /// topics, and wait (up to `connect_timeout`) for a joint state carrying every joint
    /// the cell has of it (and an odometry for a mobile base).
    pub fn connect(
        cell: &Cell,
        sensors: &Sensors,
        options: &Ros2Options,
    ) -> Result<Ros2Robot, Ros2Error> {
        options.validate()?;
        let joints = Joints::of(cell, options.robot.as_deref(), options.acceleration)?;
        let ns = options.namespace.as_str();
        let mut node = node(options.domain, ns, "strata")?;
        let dds = |what: String| {
            move |e: ros2_client::CreateError| Ros2Error::Dds {
                what,
                why: format!("{e:?}"),
            }
        };
        let sqos = state_qos(options.reliable_state);
        let rqos = reliable_qos();
        let t = crate::make_topic::<JointState>(&node, ns, &options.joint_states, &sqos)?;
        let states = node
            .create_subscription(&t, Some(sqos.clone()))
            .map_err(dds(format!("reader of `{}`", options.joint_states)))?;
        let odometry = match joints.base {
            Some(_) => {
                let t = crate::make_topic::<Odometry>(&node, ns, &options.odometry, &sqos)?;
                Some(
                    node.create_subscription(&t, Some(sqos.clone()))
                        .map_err(dds(format!("reader of `{}`", options.odometry)))?,
                )
            }
            None => None,
        };
        let tf = match &options.poses {
            Some(p) => {
                let t = crate::make_topic::<TfMessage>(&node, ns, p, &sqos)?;
                Some(
                    node.create_subscription(&t, Some(sqos.clone()))
                        .map_err(dds(format!("reader of `{p}`")))?,
                )
            }
            None => None,
        };
        let command = options.command_topic();
        let (trajectory, velocity) = match options.command {
            CommandMode::Trajectory { .. } => {
                let t = crate::make_topic::<JointTrajectory>(&node, ns, &command, &rqos)?;
                (
                    Some(
                        node.create_publisher(&t, Some(rqos.clone()))
                            .map_err(dds(format!("writer of `{command}`")))?,
                    ),
                    None,
                )
            }
            CommandMode::Velocity { .. } => {
                let t = crate::make_topic::<msg::Float64MultiArray>(&node, ns, &command, &rqos)?;
                (
                    None,
                    Some(
                        node.create_publisher(&t, Some(rqos.clone()))
                            .map_err(dds(format!("writer of `{command}`")))?,
                    ),
                )
            }
        };
        let (mut twist, mut twist_stamped) = (None, None);
        if joints.base.is_some() {
            let what = format!("writer of `{}`", options.cmd_vel);
            if options.stamped_cmd_vel {
                let t = crate::make_topic::<msg::TwistStamped>(&node, ns, &options.cmd_vel, &rqos)?;
                twist_stamped = Some(
                    node.create_publisher(&t, Some(rqos.clone()))
                        .map_err(dds(what))?,
                );
            } else {
                let t = crate::make_topic::<msg::Twist>(&node, ns, &options.cmd_vel, &rqos)?;
                twist = Some(
                    node.create_publisher(&t, Some(rqos.clone()))
                        .map_err(dds(what))?,
                );
            }
        }
        let mut grippers = Vec::new();
        for (gi, name, fingers) in &joints.grippers {
            let topic = Ros2Options::gripper_topic(name);
            let t =
                crate::make_topic::<msg::Float64MultiArray>(&node, ns, &topic, &reliable_qos())?;
            let p = node
                .create_publisher(&t, Some(reliable_qos()))
                .map_err(dds(format!("writer of `{topic}`")))?;
            grippers.push((cell.grippers[*gi].name.clone(), p, fingers.len()));
        }
        let n = joints.names.len();
        let cruise = match options.command {
            CommandMode::Trajectory { horizon, .. } => horizon as f64 * options.dt(),
            CommandMode::Velocity { .. } => options.dt(),
        };
        let mut robot = Ros2Robot {
            grippers,
            limiter: Limiter::new(joints.limits.clone(), cruise),
            index: Vec::new(),
            layout: Vec::new(),
            covered: false,
            names: joints.state_names(),
            driven: joints.driven(),
            position: vec![f64::NAN; n + joints.fingers.len()],
            stamp: f64::NEG_INFINITY,
            arrived: Instant::now(),
            base: None,
            odometry_arrived: Instant::now(),
            sent: None,
            stopped: false,
            cameras: sensors.cameras.iter().map(|c| c.name.clone()).collect(),
            links: cell.model.links().iter().map(|l| l.name.clone()).collect(),
            poses: Vec::new(),
            next: Instant::now(),
            stats: RobotStats::default(),
            v: DVector::zeros(cell.model.nv()),
            q: DVector::zeros(n),
            vj: DVector::zeros(n),
            at_limit: LimitWatch::default(),
            notices: Vec::new(),
            options: options.clone(),
            joints,
            states,
            odometry,
            tf,
            trajectory,
            velocity,
            twist,
            twist_stamped,
            _node: node,
        };
        robot.wait_for_state()?;
        Ok(robot)
    }

    /// How the loop kept its period so far.
    pub fn stats(&self) -> RobotStats {
        self.stats
    }

    /// The joints driven, as the robot names them.
    pub fn joint_names(&self) -> &[String] {
        &self.joints.names
    }

    fn wait_for_state(&mut self) -> Result<(), Ros2Error> {
        let until = Instant::now() + Duration::from_secs_f64(self.options.connect_timeout);
        let mut missing: Vec<String> = Vec::new();
        let mut heard = false;
        loop {
            match self.drain() {
                Ok(()) => {}
                Err(why) => {
                    heard = true;
                    missing = why;
                }
            }
            let joints = self.position.iter().all(|p| p.is_finite());
            let base = self.joints.base.is_none() || self.base.is_some();
            if joints && base && self.stamp.is_finite() {
                self.arrived = Instant::now();
                self.next = Instant::now();
                return self.check_rate();
            }
            if strata_core::exec::stop_requested() {
                return Err(Ros2Error::Connect(
                    "interrupted while waiting for the robot".into(),
                ));
            }
            if Instant::now() >= until {
                let topic = crate::dds_topic(&self.options.namespace, &self.options.joint_states)
                    .unwrap_or_default();
                let why = if heard && !missing.is_empty() {
                    format!(
                        "the joint states on `{topic}` lack joints the cell drives: {}",
                        missing.join(", ")
                    )
                } else if joints && !base {
                    format!(
                        "no odometry on `{}` for the mobile base",
                        self.options.odometry
                    )
                } else {
                    format!(
                        "no joint state on `{topic}` (domain {}) within {} s: is the robot up, on this domain, and is its joint_state_broadcaster active?",
                        self.options.domain, self.options.connect_timeout
                    )
                };
                return Err(Ros2Error::Connect(why));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// The joint states come often enough for the watchdog: timed over 10 of them, their
    /// period must be at most half the deadline, or every run would stop at once.
    fn check_rate(&mut self) -> Result<(), Ros2Error> {
        let (first, start) = (self.stats.states, Instant::now());
        let deadline = self.options.deadline * self.options.dt();
        let until = start + Duration::from_secs_f64((20.0 * deadline).max(0.5));
        while self.stats.states < first + 10 && Instant::now() < until {
            let _ = self.drain();
            std::thread::sleep(Duration::from_micros(200));
        }
        let got = self.stats.states - first;
        let period = start.elapsed().as_secs_f64() / got.max(1) as f64;
        if got < 10 || period > deadline / 2.0 {
            return Err(Ros2Error::Connect(format!(
                "the joint states come every {:.1} ms, and the watchdog stops the robot after {:.1} ms without one ({} periods at {} Hz): publish them faster (the joint_state_broadcaster at the controller manager's rate), or raise `deadline`",
                period * 1e3,
                deadline * 1e3,
                self.options.deadline,
                self.options.rate
            )));
        }
        self.arrived = Instant::now();
        self.next = Instant::now();
        Ok(())
    }

    /// Whether the robot is where the plan starts (`q0`, the cell's layout) to
    /// `start_tolerance` on every joint and base coordinate it drives; if not, why. On the
    /// simulator a run starts there by construction; a robot starts where it is, and the
    /// way from there to the plan was not planned.
    pub fn check_start(&mut self, q0: &DVector<f64>) -> Result<(), Ros2Error> {
        let _ = self.drain();
        let tol = self.options.start_tolerance;
        let mut off = Vec::new();
        for (k, &qi) in self.joints.q.iter().enumerate() {
            let d = self.position[k] - q0.get(qi).copied().unwrap_or(f64::NAN);
            if d.is_nan() || d.abs() > tol {
                off.push(format!("{} by {d:+.4}", self.joints.names[k]));
            }
        }
        if let (Some((qb, _)), Some(b)) = (self.joints.base, self.base) {
            for (d, axis) in ["x", "y", "θ"].iter().enumerate() {
                let e = b[d] - q0.get(qb + d).copied().unwrap_or(f64::NAN);
                if e.is_nan() || e.abs() > tol {
                    off.push(format!("base {axis} by {e:+.4}"));
                }
            }
        }
        if off.is_empty() {
            return Ok(());
        }
        Err(Ros2Error::Connect(format!(
            "the robot is not where the plan starts (to {tol}): {}; bring it there first (a plan from where it is: `cell.problem` from its configuration)",
            off.join(", ")
        )))
    }

    /// Bring the robot to the plan's start `q0` when it is off by at most `reach` (rad or
    /// m) and the straight way there is free of collision on the cell's model: driven
    /// there slowly (a gain of 2/s, the limits held), until within half the start
    /// tolerance. How far off it was, if it moved; an error if it is farther, the way is
    /// not free, or it does not get there in 30 s.
    pub fn go_to_start(
        &mut self,
        cell: &Cell,
        q0: &DVector<f64>,
        reach: f64,
    ) -> Result<Option<f64>, Ros2Error> {
        let mut q = q0.clone();
        let off = |robot: &mut Ros2Robot,
                   q: &mut DVector<f64>|
         -> Result<(f64, DVector<f64>), Ros2Error> {
            q.copy_from(q0);
            robot
                .read(q)
                .map_err(|e| Ros2Error::Connect(e.to_string()))?;
            let d = cell.space.difference(q, q0);
            let worst = robot
                .driven
                .iter()
                .map(|&vi| d[vi].abs())
                .fold(0.0, f64::max);
            Ok((worst, d))
        };
        let (first, _) = off(self, &mut q)?;
        let tol = self.options.start_tolerance;
        if first <= tol {
            return Ok(None);
        }
        if first > reach {
            return self.check_start(q0).map(|_| None);
        }
        use strata_core::collision::PathCheck;
        let mut data = strata_core::collision::CollisionData::new(&cell.model);
        if !cell
            .checker
            .validate_path(&cell.model, &cell.space, &mut data, &q, q0)
            .is_free()
        {
            return Err(Ros2Error::Connect(format!(
                "the robot is {first:.4} from the plan's start and the straight way there is not free of collision: bring it there first"
            )));
        }
        let until = Instant::now() + Duration::from_secs(30);
        let mut v = DVector::zeros(cell.model.nv());
        loop {
            let (worst, d) = off(self, &mut q)?;
            if worst <= tol / 2.0 {
                break;
            }
            if Instant::now() > until || strata_core::exec::stop_requested() {
                self.stop();
                return Err(Ros2Error::Connect(format!(
                    "the robot did not reach the plan's start ({worst:.4} off after 30 s)"
                )));
            }
            v.fill(0.0);
            for &vi in &self.driven {
                v[vi] = 2.0 * d[vi];
            }
            self.command(&v)
                .map_err(|e| Ros2Error::Connect(e.to_string()))?;
            self.step().map_err(|e| Ros2Error::Connect(e.to_string()))?;
        }
        self.stop();
        // The next run's periods start afresh.
        self.stats.periods = 0;
        Ok(Some(first))
    }

    /// Take every message that has arrived; the joints a state lacked, if it lacked some.
    fn drain(&mut self) -> Result<(), Vec<String>> {
        let mut lacking = Vec::new();
        while let Ok(Some((s, _))) = self.states.take() {
            if s.name != self.layout {
                // A new name layout (the first state, or a driver that reorders): mapped
                // once, not per state.
                self.index = s
                    .name
                    .iter()
                    .map(|n| self.names.iter().position(|m| m == n))
                    .collect();
                self.covered = (0..self.names.len()).all(|k| self.index.contains(&Some(k)));
                self.layout = s.name.clone();
            }
            if !self.covered {
                lacking = (0..self.names.len())
                    .filter(|k| !self.index.contains(&Some(*k)))
                    .map(|k| self.names[k].clone())
                    .collect();
                continue;
            }
            if s.position.len() != s.name.len() || s.position.iter().any(|p| !p.is_finite()) {
                continue;
            }
            for (i, p) in self.index.iter().zip(&s.position) {
                if let Some(k) = *i {
                    self.position[k] = *p;
                }
            }
            let stamp = s.header.stamp.secs();
            // A driver that does not stamp (zero) is stamped on arrival.
            self.stamp = if stamp > 0.0 { stamp } else { ros_now() };
            self.arrived = Instant::now();
            self.stats.states += 1;
        }
        if let Some(o) = &self.odometry {
            while let Ok(Some((m, _))) = o.take() {
                if let Some(p) = m.pose.pose.isometry() {
                    let mut yaw = p.rotation.euler_angles().2;
                    // The heading unwrapped: odometry's is in (−π, π], the planar joint's
                    // is not wrapped.
                    if let Some([_, _, before]) = self.base {
                        let turn = (yaw - before + std::f64::consts::PI)
                            .rem_euclid(std::f64::consts::TAU)
                            - std::f64::consts::PI;
                        yaw = before + turn;
                    }
                    self.base = Some([p.translation.x, p.translation.y, yaw]);
                    self.odometry_arrived = Instant::now();
                }
            }
        }
        if let Some(tf) = &self.tf {
            while let Ok(Some((m, _))) = tf.take() {
                for t in &m.transforms {
                    let camera = self.cameras.iter().position(|c| *c == t.header.frame_id);
                    let link = self.links.iter().position(|l| *l == t.child_frame_id);
                    if let (Some(camera), Some(link), Some(pose)) =
                        (camera, link, t.transform.isometry())
                    {
                        let time = t.header.stamp.secs();
                        self.poses.push(Sighting {
                            time,
                            available: time,
                            camera,
                            link,
                            tag: 0,
                            tags: 1,
                            pose,
                            rms: 0.0,
                        });
                    }
                }
            }
        }
        if lacking.is_empty() {
            Ok(())
        } else {
            Err(lacking)
        }
    }

    /// Send the command: the limited velocity from the measured state, or (`hold`) a
    /// stop that brakes from where the last command has the robot heading.
    fn publish(&mut self, hold: bool) -> Result<(), BackendError> {
        let dt = self.options.dt();
        let n = self.joints.names.len();
        let send =
            |e: String| BackendError::Rejected(format!("the command could not be sent: {e}"));
        if let (Some(p), CommandMode::Trajectory { horizon, .. }) =
            (&self.trajectory, &self.options.command)
        {
            let (from, speed, cruise) = if hold && self.stopped {
                // Told to stop already: the braking it was sent ends at rest.
                (Vec::new(), Vec::new(), 0)
            } else if hold {
                match &self.sent {
                    // Still cruising on the last command: brake from there, at that speed,
                    // never back to a stale reading.
                    Some((at, q0, v)) if at.elapsed().as_secs_f64() < *horizon as f64 * dt => {
                        let tau = at.elapsed().as_secs_f64();
                        let here = (0..n).map(|i| q0[i] + v[i] * tau).collect();
                        (here, v.clone(), 0)
                    }
                    // Braking already, or never sent: it ends at rest on its own.
                    Some(_) => (Vec::new(), Vec::new(), 0),
                    None => (self.q.iter().copied().collect(), vec![0.0; n], 0),
                }
            } else {
                let v: Vec<f64> = (0..n).map(|i| self.q_vel(i)).collect();
                (self.q.iter().copied().collect(), v, *horizon)
            };
            if n > 0 && !from.is_empty() {
                let points = braking_trajectory(&from, &speed, &self.joints.limits, dt, cruise)
                    .into_iter()
                    .map(|(t, positions, velocities)| JointTrajectoryPoint {
                        positions,
                        velocities,
                        accelerations: Vec::new(),
                        effort: Vec::new(),
                        time_from_start: msg::Time::from_secs(t),
                    })
                    .collect();
                p.publish(JointTrajectory {
                    header: msg::Header::default(),
                    joint_names: self.joints.names.clone(),
                    points,
                })
                .map_err(|e| send(format!("{e:?}")))?;
            }
            self.sent = (!hold).then(|| (Instant::now(), from, speed));
        }
        self.stopped = hold;
        if let Some(p) = &self.velocity {
            let data = (0..n)
                .map(|i| if hold { 0.0 } else { self.q_vel(i) })
                .collect();
            p.publish(msg::Float64MultiArray {
                layout: msg::MultiArrayLayout::default(),
                data,
            })
            .map_err(|e| send(format!("{e:?}")))?;
        }
        if let (Some((_, vb)), Some([_, _, yaw])) = (self.joints.base, self.base) {
            let (mut vx, mut vy, mut w) = if hold {
                (0.0, 0.0, 0.0)
            } else {
                (self.v[vb], self.v[vb + 1], self.v[vb + 2])
            };
            // Into the base's speed and turn rate, scaled as a whole.
            let s = [
                1.0,
                self.options.base_speed / vx.hypot(vy),
                self.options.base_turn / w.abs(),
            ]
            .into_iter()
            .filter(|x| x.is_finite())
            .fold(f64::INFINITY, f64::min);
            if !(vx.is_finite() && vy.is_finite() && w.is_finite()) {
                (vx, vy, w) = (0.0, 0.0, 0.0);
            } else if s < 1.0 {
                (vx, vy, w) = (vx * s, vy * s, w * s);
            }
            // The planar joint moves in the odometry frame; the base takes its own.
            let (c, sn) = (yaw.cos(), yaw.sin());
            let twist = msg::Twist {
                linear: msg::Vector3 {
                    x: c * vx + sn * vy,
                    y: -sn * vx + c * vy,
                    z: 0.0,
                },
                angular: msg::Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: w,
                },
            };
            if let Some(p) = &self.twist {
                p.publish(twist).map_err(|e| send(format!("{e:?}")))?;
            }
            if let Some(p) = &self.twist_stamped {
                let header = msg::Header {
                    stamp: msg::Time::from_secs(ros_now()),
                    frame_id: "base_link".into(),
                };
                p.publish(msg::TwistStamped { header, twist })
                    .map_err(|e| send(format!("{e:?}")))?;
            }
        }
        Ok(())
    }

    /// Joint `i`'s commanded velocity (after the limits).
    fn q_vel(&self, i: usize) -> f64 {
        self.limiter.last()[i]
    }
}

impl Robot for Ros2Robot {
    fn read(&mut self, q: &mut DVector<f64>) -> Result<f64, BackendError> {
        // A state lacking joints is not a state: the watchdog sees no fresh one.
        let _ = self.drain();
        let deadline = self.options.deadline * self.options.dt();
        if self.arrived.elapsed().as_secs_f64() > deadline {
            return Err(BackendError::LinkLost { last: self.stamp });
        }
        // A base driven on a pose nobody updates is driven blind.
        if self.joints.base.is_some()
            && self.odometry_arrived.elapsed().as_secs_f64() > 10.0 * deadline
        {
            return Err(BackendError::Fault(format!(
                "no odometry on `{}` for {:.0} ms",
                self.options.odometry,
                self.odometry_arrived.elapsed().as_secs_f64() * 1e3
            )));
        }
        let n = self.joints.q.len();
        for (k, &qi) in self.joints.q.iter().enumerate() {
            if qi < q.len() {
                q[qi] = self.position[k];
            }
        }
        for (k, (_, qi, _)) in self.joints.fingers.iter().enumerate() {
            if *qi < q.len() {
                q[*qi] = self.position[n + k];
            }
        }
        if let (Some((qb, _)), Some([x, y, yaw])) = (self.joints.base, self.base) {
            if qb + 2 < q.len() {
                q[qb] = x;
                q[qb + 1] = y;
                q[qb + 2] = yaw;
            }
        }
        Ok(self.stamp)
    }

    fn command(&mut self, velocity: &DVector<f64>) -> Result<(), BackendError> {
        if velocity.len() != self.v.len() {
            return Err(BackendError::Rejected(format!(
                "a velocity of {} coordinates for a cell of {}",
                velocity.len(),
                self.v.len()
            )));
        }
        self.v.copy_from(velocity);
        let n = self.joints.names.len();
        for k in 0..n {
            self.q[k] = self.position[k];
        }
        // The limiter works on the robot's joints in its order.
        for (k, &vi) in self.joints.v.iter().enumerate() {
            self.vj[k] = velocity[vi];
        }
        for (k, l) in self.joints.limits.iter().enumerate() {
            // A joint found past its limits is a fault, not something to drive out of.
            let p = self.position[k];
            if p > l.upper + 0.01 || p < l.lower - 0.01 {
                return Err(BackendError::Fault(format!(
                    "joint `{}` at {p:.4}, past its limits [{:.4}, {:.4}]",
                    self.joints.names[k], l.lower, l.upper
                )));
            }
        }
        let limited = self.limiter.limit(&self.q, &mut self.vj, self.options.dt());
        if limited.velocity_scale < 1.0
            || limited.acceleration_scale < 1.0
            || limited.position.is_some()
        {
            self.stats.limited += 1;
        }
        // A joint held at a position limit is said once, until it moves off it.
        if let Some(k) = self.at_limit.watch(&limited) {
            let l = &self.joints.limits[k];
            self.notices.push(format!(
                "joint `{}` at {:.4} held short of its limits [{:.4}, {:.4}]: the command was slowed to stop there",
                self.joints.names[k], self.position[k], l.lower, l.upper
            ));
        }
        self.publish(false)
    }

    fn grip(&mut self, command: &GripCommand) -> Result<(), BackendError> {
        // The gripper's own controller is told to open or close, a value per finger joint
        // of the model (one when it models none); the executor waits for the fingers'
        // readings.
        let Some((_, p, fingers)) = self.grippers.iter().find(|(n, _, _)| *n == command.gripper)
        else {
            return Err(BackendError::Gripper {
                gripper: command.gripper.clone(),
                action: if command.close { "close" } else { "open" },
                reason: "it is not a gripper of the robot this connection drives".into(),
            });
        };
        let value = if command.close {
            self.options.gripper_closed
        } else {
            self.options.gripper_open
        };
        p.publish(msg::Float64MultiArray {
            layout: msg::MultiArrayLayout::default(),
            data: vec![value; (*fingers).max(1)],
        })
        .map_err(|e| BackendError::Gripper {
            gripper: command.gripper.clone(),
            action: if command.close { "close" } else { "open" },
            reason: format!("the command could not be sent: {e:?}"),
        })
    }

    fn stop(&mut self) {
        self.limiter.reset();
        for k in 0..self.joints.names.len() {
            self.q[k] = self.position[k];
        }
        // Best effort: a link that is gone cannot be told, and the trajectory sent last
        // ends within its horizon anyway.
        let _ = self.publish(true);
    }

    fn step(&mut self) -> Result<(), BackendError> {
        let period = Duration::from_secs_f64(self.options.dt());
        let now = Instant::now();
        if self.stats.periods == 0 {
            // The first period starts now, whatever was done since connecting.
            self.next = now;
        }
        self.next += period;
        if now > self.next + period {
            // Late by more than a period: the clock does not try to catch up.
            self.stats.missed += 1;
            self.next = now;
        } else if now < self.next {
            std::thread::sleep(self.next - now);
        }
        self.stats.periods += 1;
        Ok(())
    }

    fn dt(&self) -> f64 {
        self.options.dt()
    }

    fn notices(&mut self, out: &mut Vec<String>) {
        out.append(&mut self.notices);
    }
}

impl Cameras for Ros2Robot {
    fn observe(&mut self, _out: &mut Vec<strata_core::vision::TagCorners>) {}

    fn observe_poses(&mut self, out: &mut Vec<Sighting>) {
        out.append(&mut self.poses);
    }
}

impl Backend for Ros2Robot {
    fn cameras(&mut self) -> Option<&mut dyn Cameras> {
        Some(self)
    }
}

impl Drop for Ros2Robot {
    fn drop(&mut self) {
        // Leaving: the robot is told to rest.
        self.stop();
    }
}

/// A yaw as a quaternion (for odometry published by the simulator node).
pub(crate) fn yaw_quaternion(yaw: f64) -> msg::Quaternion {
    let q = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
    msg::Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}
