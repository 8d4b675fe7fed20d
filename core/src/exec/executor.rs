//! The executor as a system that a loop drives: [`Executor::tick`] takes what the robot
//! and the cameras report ([`Observation`]) and says what to do next ([`Step`]); the
//! outcome of that goes back in ([`Executor::commanded`], [`Executor::stepped`],
//! [`Executor::gripped`]). The simulator's loop in [`execute`](super::execute) drives it,
//! a robot's control timer can as well. What a tick produces goes to a [`Sink`] (a
//! recording, or nothing).

use super::backend::{BackendError, GripCommand, GroundTruth};
use super::camera_space::CameraSpace;
use super::fingers;
use super::{
    ExecOptions, GraspMoment, OnFailure, RunReport, RunStatus, SegmentController, SegmentResult,
    Solver, UnseenBody,
};
use crate::cell::Cell;
use crate::control::task::{Measure, Task, TaskKind, Value};
use crate::control::{
    solve_cascade, solve_nullspace, CustomTasks, Hqp, Reference, StackBuilder, TaskReading,
};
use crate::graph::Grasp;
use crate::graph::{Graph, StateKind};
use crate::math::pose_error;
use crate::model::{forward_kinematics, Data, Model};
use crate::plan::Plan;
use crate::record::EventLevel;
use crate::vision::{CueDetection, Estimator, Sensors, Sighting, TagCorners};
use nalgebra::{DVector, Isometry3};
use std::collections::{HashMap, HashSet};

/// A finger within this of its closed value (m or rad) has closed.
const FINGER_TOLERANCE: f64 = 1e-4;

/// A robot is at its reference within this on every actuated coordinate (rad or m).
const ARRIVAL_TOLERANCE: f64 = 2e-4;

/// The longest wait for fingers to close before a segment moves off (s).
const FINGER_WAIT: f64 = 1.0;

/// What the robot and the cameras reported for a tick.
pub struct Observation<'o> {
    /// The robot's state: its time stamp, or why it could not be read.
    pub stamp: Result<f64, BackendError>,
    /// The configuration read (cell layout), the executor's beliefs where the robot does
    /// not measure (see [`Executor::belief`]).
    pub q: &'o DVector<f64>,
    /// Whether `q`'s object poses were measured ([`super::Robot::measures_objects`]).
    pub objects_measured: bool,
    /// The tag detections that arrived since the last tick.
    pub tags: &'o [TagCorners],
    /// The cue detections (camera-space manipulation) that arrived since the last tick.
    pub cues: &'o [CueDetection],
    /// The bodies' poses that arrived since the last tick, estimated by the backend's own
    /// perception ([`super::Cameras::observe_poses`]).
    pub poses: &'o [Sighting],
    /// Ground truth, when the backend has it (a simulator): for the diagnosis of bodies
    /// a camera never saw.
    pub truth: Option<&'o mut dyn GroundTruth>,
}

/// What the driving loop does next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Send [`Executor::velocity`], report its outcome with [`Executor::commanded`]; then
    /// advance one period and report it with [`Executor::stepped`].
    Move,
    /// Stop the robot now; then tick again, at the same time.
    Stop,
    /// Send [`Executor::grip_commands`] (maybe none: a segment's end), report their outcome
    /// and the ground truth with [`Executor::gripped`]; then tick again, at the same time.
    Grip,
    /// The run is over: stop the robot, and [`Executor::finish`].
    Done,
}

/// What a tick made, for a [`Sink`].
#[derive(Debug)]
pub struct TickRecord<'r> {
    /// Run time (s).
    pub t: f64,
    /// The segment, by index in the plan.
    pub segment: usize,
    /// Its edge.
    pub edge: &'r str,
    /// The configuration read.
    pub q: &'r DVector<f64>,
    /// The velocity commanded.
    pub velocity: &'r DVector<f64>,
    /// Every task's error, in priority order.
    pub tasks: &'r [TaskReading],
}

/// Where what the executor does is written: a recording, a log. Every method is called
/// at the run time it reports, in that order.
pub trait Sink {
    /// A segment starts.
    fn segment_start(&mut self, t: f64, index: usize, edge: &str) -> crate::Result<()>;
    /// Grippers closed or opened.
    fn event(&mut self, t: f64, level: EventLevel, text: &str) -> crate::Result<()>;
    /// Camera sightings arrived.
    fn sightings(&mut self, sightings: &[Sighting]) -> crate::Result<()>;
    /// A tick's command was accepted by the robot.
    fn tick(&mut self, tick: &TickRecord<'_>) -> crate::Result<()>;
    /// A segment ended (`status`: the run's status then).
    fn segment_end(
        &mut self,
        t: f64,
        index: usize,
        edge: &str,
        status: &RunStatus,
        ended_by: &str,
    ) -> crate::Result<()>;
}

/// A sink that keeps nothing.
impl Sink for () {
    fn segment_start(&mut self, _: f64, _: usize, _: &str) -> crate::Result<()> {
        Ok(())
    }
    fn event(&mut self, _: f64, _: EventLevel, _: &str) -> crate::Result<()> {
        Ok(())
    }
    fn sightings(&mut self, _: &[Sighting]) -> crate::Result<()> {
        Ok(())
    }
    fn tick(&mut self, _: &TickRecord<'_>) -> crate::Result<()> {
        Ok(())
    }
    fn segment_end(
        &mut self,
        _: f64,
        _: usize,
        _: &str,
        _: &RunStatus,
        _: &str,
    ) -> crate::Result<()> {
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// The segment is about to start: its grippers open.
    Starting,
    /// Waiting for its grippers to have opened.
    Opening,
    /// Tracking its reference.
    Running,
    /// It stopped short: the robot is being stopped.
    Stopping,
    /// It ended: its grippers close.
    Ending,
    /// Waiting for them to have closed.
    Closing,
    /// The run is over.
    Done,
}

/// What one segment's run keeps.
#[derive(Debug, Default)]
struct SegmentRun {
    start: f64,
    /// Fingers that have just closed on an object (or opened) are waited for, the
    /// reference held at the segment's start, before the arm moves off: a gripper lifts
    /// what it holds. At most FINGER_WAIT.
    fingers_moving: bool,
    waited: f64,
    camera_tasks: bool,
    below_since: Option<f64>,
    /// Camera-measured errors low-passed over the dwell time.
    filtered: HashMap<String, DVector<f64>>,
    /// Camera-measured tasks that got a measurement in this segment.
    measured: HashSet<String>,
    /// Camera-measured tasks left out because their last measurement is stale.
    stale: HashSet<String>,
    unseen: Vec<UnseenBody>,
    ended_by: String,
}

/// A run of a plan, one controller per segment, switched at segment ends.
pub struct Executor<'a> {
    cell: &'a Cell,
    graph: &'a Graph,
    plan: &'a Plan,
    controllers: &'a [SegmentController],
    sensors: &'a Sensors,
    options: ExecOptions,
    /// Events of the tick, sent to the sink at its end.
    pending: Vec<String>,
    custom: Option<Box<CustomTasks<'a>>>,
    dt: f64,
    vmax: DVector<f64>,
    lower: DVector<f64>,
    upper: DVector<f64>,
    actuated: Vec<bool>,
    /// Cameras fixed in the cell, at their calibrated (model) pose.
    fixed: Vec<Option<Isometry3<f64>>>,
    /// Cameras on a moving link: the rigid body they are bolted to (its root link) and
    /// their pose in its root's frame. A body bolted to the same one is where the mount
    /// says, in every image (the gripper of an eye-in-hand camera).
    mounts: Vec<Option<(usize, Isometry3<f64>)>>,
    /// Per link: its rigid body's root and its pose there.
    rigid: Vec<(usize, Isometry3<f64>)>,
    n_links: usize,
    /// Per handle of the graph: its object, by index in the cell's objects (None: on the
    /// environment), resolved once.
    handle_object: Vec<Option<usize>>,
    data: Data,
    plan_data: Data,
    builder: StackBuilder,
    hqp: Hqp,
    estimator: Estimator,
    arrived: Vec<Sighting>,
    /// `latest[camera * n_links + link]`: each camera's last sighting of each body.
    latest: Vec<Option<Sighting>>,
    /// The configuration: the last one read, objects where the executor believes them.
    q: DVector<f64>,
    /// Objects the grippers hold, for robots that do not measure them: (object's first
    /// coordinate, gripper link, object's pose in the link).
    held: Vec<(usize, usize, Isometry3<f64>)>,
    qd: DVector<f64>,
    /// The configurations read over the last `max_age`, with their stamps: what the model
    /// said when an image was exposed.
    history: History,
    /// Forward kinematics at an exposure.
    exposure_data: Data,
    /// Camera-space manipulation's view parameters and cue images.
    camera_space: CameraSpace,
    /// What the cameras say the model has wrong, per pair of bodies a camera-measured task
    /// relates (`a`'s and `b`'s rigid roots). A pair of a body fixed in the cell and a
    /// robot's keeps it for the run (a base localised off stays off); any other pair (an
    /// object, whose grasp may slip) for its segment.
    corrections: HashMap<(usize, usize), Correction>,
    /// Per link: whether its body is fixed in the cell, and whether it is an object's.
    fixed_body: Vec<bool>,
    object_body: Vec<bool>,
    /// The plan's reference now and one period later.
    q_ref: DVector<f64>,
    q_next: DVector<f64>,
    readings: Vec<TaskReading>,
    /// Finger coordinates closed on held objects: (coordinate, value), in the reference
    /// from a gripper's close to its release.
    fingers: Vec<(usize, f64)>,
    grip: Vec<GripCommand>,
    grip_texts: Vec<String>,
    report: RunReport,
    t: f64,
    /// The backend's clock when the run started: a run after a hand-back, or on a real
    /// robot, starts where the clock is, and measurements are stamped on that clock.
    t0: f64,
    clock_started: bool,
    /// What the recording numbers the first segment (a plan made after a hand-back
    /// continues the numbering of the run).
    first: usize,
    segment: usize,
    phase: Phase,
    run: SegmentRun,
}

impl<'a> Executor<'a> {
    /// An executor of `plan` with one controller per segment, on a robot whose control
    /// period is `dt`. Fails when the options are out of range, the plan does not fit the
    /// cell, or the controllers were compiled for another plan.
    #[allow(clippy::too_many_arguments)] // what a run is made of, each the caller's
    pub fn new(
        cell: &'a Cell,
        graph: &'a Graph,
        plan: &'a Plan,
        controllers: &'a [SegmentController],
        sensors: &'a Sensors,
        options: &ExecOptions,
        dt: f64,
        custom: Option<Box<CustomTasks<'a>>>,
    ) -> crate::Result<Executor<'a>> {
        options.validate()?;
        plan.validate()?;
        plan.fits(cell)?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(crate::Error::Invalid(format!(
                "the control period must be positive, got {dt}"
            )));
        }
        if controllers.len() != plan.segments.len() {
            return Err(crate::Error::PlanMismatch(format!(
                "{} controllers for {} segments",
                controllers.len(),
                plan.segments.len()
            )));
        }
        for (k, (seg, ctrl)) in plan.segments.iter().zip(controllers).enumerate() {
            let name = |s: usize| graph.states.get(s).map(|s| s.name.as_str());
            if ctrl.edge != seg.edge
                || name(ctrl.states.0) != Some(seg.from.as_str())
                || name(ctrl.states.1) != Some(seg.to.as_str())
            {
                return Err(crate::Error::PlanMismatch(format!(
                    "controller {k} was compiled for another plan or graph: it runs `{}`, segment {k} is `{}`",
                    ctrl.edge, seg.edge
                )));
            }
        }
        let model = &cell.model;
        let nv = model.nv();
        let actuated = cell.actuated();
        let mut data = Data::new(model);
        let q0 = plan.at(cell, 0.0);
        forward_kinematics(model, &mut data, &q0);
        let fixed = sensors
            .cameras
            .iter()
            .map(|c| (!model.link_moves(c.link)).then(|| c.pose(data.pose(c.link))))
            .collect();
        let mounts = sensors
            .cameras
            .iter()
            .map(|c| {
                model.link_moves(c.link).then(|| {
                    let (root, in_root) = model.rigid_root(c.link);
                    (root, in_root * c.offset)
                })
            })
            .collect();
        let n_links = model.links().len();
        Ok(Executor {
            cell,
            graph,
            plan,
            controllers,
            sensors,
            options: options.clone(),
            pending: Vec::new(),
            custom,
            dt,
            vmax: model.velocity_limits(),
            lower: model.lower_limits(),
            upper: model.upper_limits(),
            builder: StackBuilder::new(model, actuated.clone()),
            actuated,
            fixed,
            mounts,
            rigid: (0..n_links).map(|l| model.rigid_root(l)).collect(),
            n_links,
            handle_object: graph
                .handles
                .iter()
                .map(|h| cell.objects.iter().position(|o| o.name == h.object))
                .collect(),
            data,
            plan_data: Data::new(model),
            hqp: Hqp::new(nv),
            estimator: Estimator::new(model, sensors)?,
            arrived: Vec::new(),
            latest: vec![None; sensors.cameras.len().max(1) * n_links],
            q: q0,
            held: Vec::new(),
            qd: DVector::zeros(nv),
            history: History::new(
                (options.max_age / dt).ceil() as usize + 2,
                &DVector::zeros(model.nq()),
            ),
            exposure_data: Data::new(model),
            camera_space: CameraSpace::new(cell, sensors),
            corrections: HashMap::new(),
            fixed_body: (0..n_links)
                .map(|l| !model.link_moves(model.rigid_root(l).0))
                .collect(),
            object_body: (0..n_links)
                .map(|l| {
                    let root = model.rigid_root(l).0;
                    cell.objects
                        .iter()
                        .any(|o| model.rigid_root(o.link).0 == root)
                })
                .collect(),
            q_ref: DVector::zeros(model.nq()),
            q_next: DVector::zeros(model.nq()),
            readings: Vec::new(),
            fingers: Vec::new(),
            grip: Vec::new(),
            grip_texts: Vec::new(),
            report: RunReport {
                status: RunStatus::Completed,
                segments: Vec::new(),
                duration: 0.0,
                ticks: 0,
                sightings: 0,
                final_q: Vec::new(),
                events: Vec::new(),
                grasps: planned_grasps(graph, plan, controllers),
                replanned: Vec::new(),
            },
            t: 0.0,
            t0: 0.0,
            clock_started: false,
            first: 0,
            segment: 0,
            phase: if plan.segments.is_empty() {
                Phase::Done
            } else {
                Phase::Starting
            },
            run: SegmentRun::default(),
        })
    }

    /// The configuration the robot's reading goes into: the last one read, with the
    /// objects where the executor believes them.
    pub fn belief(&self) -> &DVector<f64> {
        &self.q
    }

    /// The velocity to send (after [`Step::Move`]).
    pub fn velocity(&self) -> &DVector<f64> {
        &self.qd
    }

    /// The gripper commands to send (after [`Step::Grip`]).
    pub fn grip_commands(&self) -> &[GripCommand] {
        &self.grip
    }

    /// The backend's time (s): where its clock was at the start, plus the ticks advanced
    /// times the period.
    pub fn time(&self) -> f64 {
        self.t
    }

    /// Start the run's clock at the backend's time `t0` (its first reading's stamp), before
    /// the first tick: segment starts, events and the recording are then on the backend's
    /// clock, as its camera measurements are.
    pub fn start_clock(&mut self, t0: f64) {
        if !self.clock_started && self.report.ticks == 0 && t0.is_finite() {
            self.t = t0;
            self.t0 = t0;
            self.clock_started = true;
        }
    }

    /// Log `text` as a warning of the run: in its events and the sink's (a backend's
    /// notice).
    pub fn warn(&mut self, text: String, sink: &mut dyn Sink) -> crate::Result<()> {
        sink.event(self.t, EventLevel::Warn, &text)?;
        self.report.events.push((self.t, text));
        Ok(())
    }

    /// Number the segments in what the sink is given from `first` (the report keeps the
    /// plan's own numbers).
    pub fn number_from(&mut self, first: usize) {
        self.first = first;
    }

    /// The run so far.
    pub fn report(&self) -> &RunReport {
        &self.report
    }

    /// One tick: take `obs`, say what to do next.
    pub fn tick(&mut self, obs: Observation<'_>, sink: &mut dyn Sink) -> crate::Result<Step> {
        if self.phase == Phase::Done {
            return Ok(Step::Done);
        }
        if self.phase == Phase::Starting {
            self.start_segment(sink)?;
        }
        if let Ok(stamp) = obs.stamp {
            // The clock starts at the first reading that arrives.
            self.start_clock(stamp);
            self.take_state(obs.q, obs.objects_measured);
        }
        self.absorb(obs.tags, obs.poses, sink)?;
        let (space, history) = (&mut self.camera_space, &self.history);
        space.absorb(&self.cell.model, obs.cues, |t| history.at(t));
        match self.phase {
            Phase::Opening | Phase::Closing => Ok(Step::Grip),
            Phase::Stopping | Phase::Ending => {
                self.end_segment(sink)?;
                Ok(Step::Grip)
            }
            Phase::Done => Ok(Step::Done),
            Phase::Starting | Phase::Running => {
                self.phase = Phase::Running;
                let step = self.run_tick(obs.stamp, obs.truth)?;
                for text in std::mem::take(&mut self.pending) {
                    sink.event(self.t, EventLevel::Warn, &text)?;
                    self.report.events.push((self.t, text));
                }
                if self.phase == Phase::Ending {
                    // A normal end: the grippers close at once.
                    self.end_segment(sink)?;
                    return Ok(Step::Grip);
                }
                Ok(step)
            }
        }
    }

    /// The outcome of sending the velocity (after [`Step::Move`]): the tick is recorded,
    /// or the run aborts.
    pub fn commanded(
        &mut self,
        outcome: Result<(), BackendError>,
        sink: &mut dyn Sink,
    ) -> crate::Result<()> {
        if let Err(e) = outcome {
            self.abort(e.to_string(), "command rejected");
            return Ok(());
        }
        let k = self.segment;
        sink.tick(&TickRecord {
            t: self.t,
            segment: self.first + k,
            edge: &self.plan.segments[k].edge,
            q: &self.q,
            velocity: &self.qd,
            tasks: &self.readings,
        })
    }

    /// The outcome of advancing one period (after a [`Step::Move`] whose command was
    /// accepted): the clock advances, or the run aborts.
    pub fn stepped(&mut self, outcome: Result<(), BackendError>) {
        match outcome {
            Ok(()) => {
                self.t += self.dt;
                self.report.ticks += 1;
            }
            Err(e) => self.abort(e.to_string(), "link lost"),
        }
    }

    /// The outcome of the gripper commands (after [`Step::Grip`]), and the ground truth
    /// when the backend has it (for the real error of a grasp reached).
    pub fn gripped(
        &mut self,
        outcome: Result<(), BackendError>,
        truth: Option<&mut dyn GroundTruth>,
        sink: &mut dyn Sink,
    ) -> crate::Result<()> {
        let failed = outcome.err();
        match self.phase {
            Phase::Opening => {
                self.phase = Phase::Running;
                if let Some(e) = failed {
                    self.abort(e.to_string(), "gripper failed");
                }
                Ok(())
            }
            Phase::Closing => {
                if let (Some(e), RunStatus::Completed) = (&failed, &self.report.status) {
                    self.report.status = RunStatus::Aborted {
                        segment: self.segment,
                        reason: e.to_string(),
                    };
                    self.run.ended_by = "gripper failed".into();
                }
                self.finish_segment(truth.map(|t| t.truth()), sink)
            }
            _ => Ok(()),
        }
    }

    /// The report of a finished run, with the final configuration read (`Err`: the robot
    /// could not be read, the report has none).
    pub fn finish(mut self, last: Option<(&DVector<f64>, bool)>) -> RunReport {
        self.report.duration = self.t - self.t0;
        if let Some((q, objects_measured)) = last {
            self.take_state(q, objects_measured);
            self.report.final_q = self.q.iter().copied().collect();
        }
        self.report
    }

    /// Take a reading: the robot's coordinates, and the objects' when measured (otherwise
    /// the held ones are carried with their grippers).
    fn take_state(&mut self, q: &DVector<f64>, objects_measured: bool) {
        if q.len() != self.q.len() {
            return;
        }
        self.q.copy_from(q);
        if objects_measured || self.held.is_empty() {
            return;
        }
        forward_kinematics(&self.cell.model, &mut self.data, &self.q);
        for &(oq, link, offset) in &self.held {
            let pose = self.data.pose(link) * offset;
            crate::model::space::set_pose_in(&mut self.q, oq, &pose);
        }
    }

    /// The sightings of the detections that arrived: the latest per camera and body.
    fn absorb(
        &mut self,
        tags: &[TagCorners],
        poses: &[Sighting],
        sink: &mut dyn Sink,
    ) -> crate::Result<()> {
        self.arrived.clear();
        self.estimator.estimate(tags, &mut self.arrived);
        self.arrived.extend_from_slice(poses);
        let n = self.n_links;
        for s in &self.arrived {
            let slot = (s.link < n).then_some(s.camera * n + s.link);
            if let Some(l) = slot.and_then(|i| self.latest.get_mut(i)) {
                *l = Some(*s);
                self.report.sightings += 1;
            }
        }
        if !self.arrived.is_empty() {
            sink.sightings(&self.arrived)?;
        }
        Ok(())
    }

    fn start_segment(&mut self, sink: &mut dyn Sink) -> crate::Result<()> {
        let k = self.segment;
        let ctrl = &self.controllers[k];
        let (fixed_body, object_body) = (&self.fixed_body, &self.object_body);
        self.corrections
            .retain(|&key, _| lasting(fixed_body, object_body, key));
        for c in self.corrections.values_mut() {
            c.count = c.count.min(CORRECTION_CARRIED);
        }
        self.run = SegmentRun {
            start: self.t,
            fingers_moving: !self.fingers.is_empty(),
            camera_tasks: ctrl
                .levels
                .iter()
                .flatten()
                .any(|task| task.measure.is_camera()),
            ..SegmentRun::default()
        };
        sink.segment_start(self.t, self.first + k, &self.plan.segments[k].edge)?;
        // Open the gripper before retreating from a grasp.
        self.gripper_event(false);
        if !self.grip.is_empty() {
            self.grip_event(sink)?;
            self.phase = Phase::Opening;
        }
        Ok(())
    }

    fn grip_event(&mut self, sink: &mut dyn Sink) -> crate::Result<()> {
        if self.grip_texts.is_empty() {
            return Ok(());
        }
        let text = self.grip_texts.join("; ");
        sink.event(self.t, EventLevel::Info, &text)?;
        self.report.events.push((self.t, text));
        Ok(())
    }

    /// The segment's end: close the grippers it reaches a grasp with, unless the run stopped
    /// short of it.
    fn end_segment(&mut self, sink: &mut dyn Sink) -> crate::Result<()> {
        if matches!(self.report.status, RunStatus::Completed) {
            self.gripper_event(true);
            self.grip_event(sink)?;
        } else {
            // Stopped short of the grasp: nothing to close on.
            self.grip.clear();
            self.grip_texts.clear();
        }
        self.phase = Phase::Closing;
        Ok(())
    }

    fn finish_segment(
        &mut self,
        truth: Option<(&Model, DVector<f64>)>,
        sink: &mut dyn Sink,
    ) -> crate::Result<()> {
        let k = self.segment;
        let ctrl = &self.controllers[k];
        let seg = &self.plan.segments[k];
        let (from, to) = ctrl.states;
        let grasp_err = truth
            .as_ref()
            .and_then(|(m, q)| grasp_error(self.graph, to, m, q))
            .filter(|_| to != from);
        let grasp_moment = grasp_err
            .as_ref()
            .map(|_| grasp_moment(self.graph, from, to));
        let object_err = match (&grasp_err, &truth) {
            (Some(_), Some((_, q))) => self.object_error(to, q, seg.end()),
            _ => None,
        };
        let aborted = !matches!(self.report.status, RunStatus::Completed);
        if aborted {
            // Every stop is in the log and the report, with why.
            let why = match &self.report.status {
                RunStatus::Aborted { reason, .. } => {
                    format!("run stopped ({}): {reason}", self.run.ended_by)
                }
                RunStatus::HandedBack { reason, .. } => {
                    format!("run handed back ({}): {reason}", self.run.ended_by)
                }
                RunStatus::Completed => String::new(),
            };
            sink.event(self.t, EventLevel::Error, &why)?;
            self.report.events.push((self.t, why));
        }
        let run = std::mem::take(&mut self.run);
        sink.segment_end(
            self.t,
            self.first + k,
            &seg.edge,
            &self.report.status,
            &run.ended_by,
        )?;
        self.report.segments.push(SegmentResult {
            index: k,
            edge: seg.edge.clone(),
            controller: ctrl.describe(),
            start: run.start,
            end: self.t,
            ended_by: run.ended_by,
            errors: std::mem::take(&mut self.readings)
                .into_iter()
                .map(|r| (r.name, r.norm))
                .collect(),
            grasp_error: grasp_err,
            grasp_moment,
            object_error: object_err,
            unseen: run.unseen,
        });
        if aborted || k + 1 >= self.plan.segments.len() {
            self.phase = Phase::Done;
        } else {
            self.segment = k + 1;
            self.phase = Phase::Starting;
        }
        Ok(())
    }

    /// The object of the grasp state `to`: its real pose (in `truth_q`) against the plan's
    /// at plan time `t`, as distance and angle.
    fn object_error(
        &self,
        to: usize,
        truth_q: &DVector<f64>,
        t: f64,
    ) -> Option<(String, f64, f64)> {
        let hi = self.graph.states.get(to)?.grasp?.handle;
        let o = self
            .cell
            .objects
            .get(self.handle_object.get(hi).copied().flatten()?)?;
        let planned = self.plan.at(self.cell, t);
        let real = crate::model::space::pose_in(truth_q, o.q_index);
        let want = crate::model::space::pose_in(&planned, o.q_index);
        Some((
            o.name.clone(),
            (real.translation.vector - want.translation.vector).norm(),
            real.rotation.angle_to(&want.rotation),
        ))
    }

    /// Stop short: the run's status says why, the segment's end how.
    fn abort(&mut self, reason: String, ended_by: &str) {
        self.report.status = RunStatus::Aborted {
            segment: self.segment,
            reason,
        };
        self.stop_short(ended_by);
    }

    fn stop_short(&mut self, ended_by: &str) {
        self.run.ended_by = ended_by.to_string();
        self.phase = Phase::Stopping;
    }

    /// The segment ends normally.
    fn end(&mut self, ended_by: &str) -> crate::Result<Step> {
        self.run.ended_by = ended_by.to_string();
        self.phase = Phase::Ending;
        Ok(Step::Grip)
    }

    fn run_tick(
        &mut self,
        stamp: Result<f64, BackendError>,
        truth: Option<&mut dyn GroundTruth>,
    ) -> crate::Result<Step> {
        let k = self.segment;
        let (cell, plan, options) = (self.cell, self.plan, &self.options);
        let ctrl = &self.controllers[k];
        let seg = &plan.segments[k];
        let (t, dt) = (self.t, self.dt);
        // Read the robot; a quiet or lost link stops it.
        let stamp = match stamp {
            Ok(s) => s,
            Err(e) => {
                self.abort(e.to_string(), "link lost");
                return Ok(Step::Stop);
            }
        };
        if t - stamp > options.watchdog {
            self.abort(
                format!("watchdog: state {:.3} s old", t - stamp),
                "watchdog",
            );
            return Ok(Step::Stop);
        }
        self.history.push(stamp, &self.q);
        if super::stop_requested() {
            self.abort(
                "operator abort: the run was interrupted".into(),
                "operator abort",
            );
            return Ok(Step::Stop);
        }
        // The clock is read every 256 ticks: a few ns a tick.
        if self.report.ticks.is_multiple_of(256)
            && options
                .deadline
                .is_some_and(|d| std::time::Instant::now() >= d)
        {
            self.abort("the run's time limit was reached".into(), "time limit");
            return Ok(Step::Stop);
        }
        if self.run.fingers_moving {
            let off = self
                .fingers
                .iter()
                .any(|&(qi, v)| (self.q[qi] - v).abs() > FINGER_TOLERANCE);
            if off && self.run.waited < FINGER_WAIT {
                // The segment starts later: its clock waits.
                self.run.start += dt;
                self.run.waited += dt;
            } else {
                self.run.fingers_moving = false;
            }
        }
        let tp = (seg.start() + (t - self.run.start)).min(seg.end());
        let tn = (tp + dt).min(seg.end());
        plan.at_into(cell, &mut self.plan_data, tp, &mut self.q_ref);
        plan.at_into(cell, &mut self.plan_data, tn, &mut self.q_next);
        for &(qi, v) in &self.fingers {
            self.q_ref[qi] = v;
            self.q_next[qi] = v;
        }
        let model = &cell.model;
        let (latest, fixed, mounts, rigid, n_links) = (
            &self.latest,
            &self.fixed,
            &self.mounts,
            &self.rigid,
            self.n_links,
        );
        let cameras = &self.sensors.cameras;
        let (measured, corrections) = (&mut self.run.measured, &mut self.corrections);
        let (stale, events) = (&mut self.run.stale, &mut self.pending);
        let space = &mut self.camera_space;
        let (fixed_body, object_body) = (&self.fixed_body, &self.object_body);
        let (history, exposure_data) = (&self.history, &mut self.exposure_data);
        let max_age = options.max_age;
        // A camera measures a task's pose at an exposure, some frames ago, and only when one
        // image holds both its bodies; what it corrects (a base localised off, a part
        // misplaced, a calibration) changes slowly. So the correction of the model that
        // the measurement implies is kept, averaged over the measurements, and the task's
        // value every tick is the model's now, corrected: the correction holds between
        // images (while the drill hides the hole's tag as it goes in) and carries no
        // latency. Only a measurement younger than `max_age` updates it. A relative task's
        // value is `A⁻¹ · B` with `a` on the part and `b` on the robot: a base localised off
        // by `E` makes it `A⁻¹ · E · B`, a constant correction on the left in the cell
        // frame whatever the robot's posture, for every hole of the part; an object
        // slipped by `S` in the gripper makes it `A⁻¹ · B · S`, a constant on the right
        // (see `Correction`).
        let mut measure = |task: &Task, data: &Data, model_now: &Value| -> Option<Value> {
            let (Value::Pose(now), TaskKind::Relative { a, b, measured: m }) =
                (model_now, &task.kind)
            else {
                return None;
            };
            // By the bodies the camera sees: a held object's, not the gripper's it is
            // modelled on.
            let seen = m.as_ref().unwrap_or(b);
            let key = (rigid[a.link].0, rigid[seen.link].0);
            // A camera's pose at an exposure: calibrated when fixed in the cell, else the
            // model's at the configuration read then (a camera on the wrist).
            let mut camera_at = |c: usize, te: f64| -> Option<Isometry3<f64>> {
                if let Some(Some(w)) = fixed.get(c) {
                    return Some(*w);
                }
                let cam = cameras.get(c)?;
                forward_kinematics(model, exposure_data, history.at(te)?);
                Some(cam.pose(exposure_data.pose(cam.link)))
            };
            let rig = Rig {
                mounts,
                camera_at: &mut camera_at,
            };
            let found = match task.measure {
                Measure::CameraSpace => {
                    camera_space_relative(space, cell, history, exposure_data, task, t, max_age)
                }
                _ => measured_relative(latest, n_links, rig, rigid, task, t, max_age),
            };
            if let Some((te, pose)) = found {
                let newer = corrections.get(&key).is_none_or(|c| te > c.time);
                if let (true, Some(qe)) = (newer, history.at(te)) {
                    forward_kinematics(model, exposure_data, qe);
                    if let Value::Pose(then) = task.value(exposure_data, qe) {
                        let frame = a.pose(exposure_data);
                        match corrections.get_mut(&key) {
                            Some(c) => c.add(te, &frame, &then, &pose),
                            None => {
                                let window = if lasting(fixed_body, object_body, key) {
                                    CORRECTION_WINDOW
                                } else {
                                    SEGMENT_WINDOW
                                };
                                corrections
                                    .insert(key, Correction::new(te, window, &frame, &then, &pose));
                            }
                        }
                    }
                }
            }
            let c = corrections.get(&key)?;
            // No servoing on old data: with no image for `stale`, the task is left out and
            // the levels below it (the posture) drive until a camera sees the bodies again.
            if t - c.time > options.stale {
                if stale.insert(task.name.clone()) {
                    events.push(format!(
                        "camera measurement of task `{}` stale ({:.2} s old): the task is left out until a camera sees it again",
                        task.name,
                        t - c.time
                    ));
                }
                return None;
            }
            if stale.remove(&task.name) {
                events.push(format!("task `{}` measured again", task.name));
            }
            if !measured.contains(&task.name) {
                measured.insert(task.name.clone());
            }
            Some(Value::Pose(c.correct(&a.pose(data), now)))
        };
        let built = self.builder.build(
            model,
            &ctrl.levels,
            &self.q,
            Reference {
                now: &self.q_ref,
                next: &self.q_next,
                dt,
            },
            &mut measure,
            self.custom.as_deref_mut(),
        );
        let stack = match built {
            Ok(s) => s,
            Err(why) => {
                self.abort(why, "task failed");
                return Ok(Step::Stop);
            }
        };
        let mut converged = !stack.waiting;
        // Convergence is judged on the error low-passed over the dwell time: single
        // frames carry the camera's noise.
        let a = (dt / options.dwell.max(dt)).min(1.0);
        for r in stack.readings.iter().filter(|r| r.camera) {
            let e = &r.error;
            let f = match self.run.filtered.get_mut(&r.name) {
                Some(f) => f,
                None => self
                    .run
                    .filtered
                    .entry(r.name.clone())
                    .or_insert_with(|| DVector::from_column_slice(e)),
            };
            if f.len() == e.len() {
                for (fi, ei) in f.iter_mut().zip(e) {
                    *fi = *fi * (1.0 - a) + ei * a;
                }
            }
            if f.rows(0, 3.min(f.len())).norm() > options.threshold {
                converged = false;
            }
        }
        // The segment's report keeps the errors of its last tick evaluated.
        self.readings = stack.readings;
        // End of the segment: its time elapsed and, with camera tasks, converged.
        let mut waiting = false;
        if tp >= seg.end() - 1e-12 && (!self.run.camera_tasks || !ctrl.converge) {
            // A gripper closes on an object, or lets one go, once the robot is there: a
            // robot over a link lags its commands, and what it closes on at an offset it
            // carries at that offset, what it lets go of early is put down off its place.
            // Waited for at most the settle time, and said when it runs out.
            let waited = t - self.run.start - (seg.end() - seg.start());
            if !(self.closes_on_object() || self.releases_next()) || self.arrived() {
                return self.end("time");
            }
            if waited >= options.settle {
                self.pending.push(format!(
                    "the robot did not reach the grasp within the settle time ({:.1} s): the gripper closes or opens {:.2} mrad (or mm) off it",
                    options.settle,
                    self.arrival_error() * 1e3
                ));
                return self.end("time");
            }
            waiting = true;
        }
        if tp >= seg.end() - 1e-12 && !waiting {
            if converged {
                let since = *self.run.below_since.get_or_insert(t);
                if t - since >= options.dwell - 1e-12 {
                    return self.end("converged");
                }
            } else {
                self.run.below_since = None;
            }
            if t - self.run.start - (seg.end() - seg.start()) > options.settle {
                self.not_converged(truth);
                return Ok(Step::Stop);
            }
        }
        let nv = model.nv();
        let vmax = &self.vmax;
        self.qd = match options.solver {
            Solver::NullSpace => {
                let mut v = solve_nullspace(&stack.levels, nv, options.damping);
                // Keep the direction, scale into the speed limits.
                let s = (0..nv)
                    .map(|i| {
                        if vmax[i].is_finite() {
                            v[i].abs() / vmax[i]
                        } else {
                            0.0
                        }
                    })
                    .fold(1.0, f64::max);
                v /= s;
                v
            }
            Solver::Qp | Solver::Cascade => {
                let (q, lower, upper, actuated) =
                    (&self.q, &self.lower, &self.upper, &self.actuated);
                let lo = DVector::from_fn(nv, |i, _| {
                    if !actuated[i] {
                        return 0.0;
                    }
                    let l = if vmax[i].is_finite() { -vmax[i] } else { -1e3 };
                    qpos_bound(model, i, q, lower, dt, l, true)
                });
                let hi = DVector::from_fn(nv, |i, _| {
                    if !actuated[i] {
                        return 0.0;
                    }
                    let u = if vmax[i].is_finite() { vmax[i] } else { 1e3 };
                    qpos_bound(model, i, q, upper, dt, u, false)
                });
                let solved = if options.solver == Solver::Qp {
                    self.hqp
                        .solve(&stack.hqp, &lo, &hi)
                        .cloned()
                        .map_err(|e| e.to_string())
                } else {
                    solve_cascade(&stack.levels, &lo, &hi).map_err(|e| e.to_string())
                };
                match solved {
                    Ok(v) => v,
                    Err(why) => {
                        self.abort(format!("stack solver: {why}"), "solver failed");
                        return Ok(Step::Stop);
                    }
                }
            }
        };
        Ok(Step::Move)
    }

    /// The segment's time and settle time are up and its camera tasks have not converged:
    /// say which never got a measurement, and why (a simulator can tell).
    fn not_converged(&mut self, mut truth: Option<&mut dyn GroundTruth>) {
        let k = self.segment;
        let (ctrl, seg, options) = (&self.controllers[k], &self.plan.segments[k], &self.options);
        let mut reason = format!(
            "segment {k} `{}` did not converge within {} s",
            seg.edge, options.settle
        );
        let never = ctrl
            .levels
            .iter()
            .flatten()
            .filter(|task| task.measure.is_camera() && !self.run.measured.contains(&task.name));
        let mut unseen = Vec::new();
        for task in never {
            if task.measure == Measure::CameraSpace {
                let why = self.camera_space.why_unmeasured(self.cell, task);
                reason.push_str(&format!(
                    "; task `{}` never got a camera-space measurement: {why}",
                    task.name
                ));
                continue;
            }
            let found = unseen_bodies(
                &self.cell.model,
                self.sensors,
                &self.latest,
                self.n_links,
                &self.rigid,
                task,
                self.run.start,
                &mut truth,
            );
            let list: Vec<String> = found.iter().map(|u| u.to_string()).collect();
            reason.push_str(&format!(
                "; task `{}` never got a measurement: {}",
                task.name,
                if list.is_empty() {
                    "its bodies were seen, but never both in one exposure of one camera (nor of two fixed ones)".to_string()
                } else {
                    list.join(", ")
                }
            ));
            unseen.extend(found);
        }
        self.run.unseen.extend(unseen);
        self.report.status = match options.on_failure {
            OnFailure::Abort => RunStatus::Aborted { segment: k, reason },
            OnFailure::HandBack => RunStatus::HandedBack {
                segment: k,
                reason,
                q: self.q.iter().copied().collect(),
            },
        };
        self.stop_short("not converged");
    }

    /// Whether the robots are where the plan has them now, to [`ARRIVAL_TOLERANCE`] on
    /// every actuated coordinate.
    fn arrived(&self) -> bool {
        self.arrival_error() <= ARRIVAL_TOLERANCE
    }

    /// The largest distance of an actuated coordinate from the plan's now (rad or m).
    fn arrival_error(&self) -> f64 {
        let d = self.cell.space.difference(&self.q, &self.q_ref);
        d.iter()
            .zip(&self.actuated)
            .filter(|(_, &a)| a)
            .map(|(e, _)| e.abs())
            .fold(0.0, f64::max)
    }

    /// Whether the segment ends by closing a gripper on an object.
    fn closes_on_object(&self) -> bool {
        let (from, to) = self.controllers[self.segment].states;
        self.gains_object_grasp(from, to)
    }

    /// Whether the next segment starts by opening a gripper on an object: its end lacks a
    /// grasp of one its start has.
    fn releases_next(&self) -> bool {
        self.controllers
            .get(self.segment + 1)
            .is_some_and(|next| self.gains_object_grasp(next.states.1, next.states.0))
    }

    /// Whether state `to` has a grasp of an object (not a fixed handle) that state `from`
    /// has not.
    fn gains_object_grasp(&self, from: usize, to: usize) -> bool {
        let (Some(from), Some(to)) = (self.graph.states.get(from), self.graph.states.get(to))
        else {
            return false;
        };
        let before = from.grasps();
        to.grasps().iter().any(|g| {
            !before.contains(g)
                && self.graph.handles.get(g.handle).is_some_and(|h| !h.fixed)
                && self
                    .handle_object
                    .get(g.handle)
                    .copied()
                    .flatten()
                    .is_some()
        })
    }

    /// Close the grippers whose grasps the segment's end state holds and its start state
    /// does not (at the end of an approach), or open those it lets go (at the start of a
    /// retreat), into `self.grip`. By the states' grasps, not their kinds: on a handover
    /// or with a second object, one gripper keeps holding while another approaches or
    /// retreats, and must not be touched. Grasps of fixed handles close nothing.
    fn gripper_event(&mut self, close: bool) {
        self.grip.clear();
        self.grip_texts.clear();
        let (cell, graph) = (self.cell, self.graph);
        let ctrl = &self.controllers[self.segment];
        let seg = &self.plan.segments[self.segment];
        let (Some(from), Some(to)) = (
            graph.states.get(ctrl.states.0),
            graph.states.get(ctrl.states.1),
        ) else {
            return;
        };
        let (before, after) = (from.grasps(), to.grasps());
        let (gained, kept) = if close {
            (&after, &before)
        } else {
            (&before, &after)
        };
        for &Grasp {
            gripper: gi,
            handle: hi,
        } in gained.iter().filter(|g| !kept.contains(g))
        {
            let (Some(gripper), Some(handle)) = (graph.grippers.get(gi), graph.handles.get(hi))
            else {
                continue;
            };
            if handle.fixed {
                continue;
            }
            let index = self.handle_object.get(hi).copied().flatten();
            let object = index.and_then(|i| cell.objects.get(i));
            self.grip.push(GripCommand {
                gripper: gripper.name.clone(),
                link: gripper.link,
                object: index,
                close,
            });
            // The executor's own belief of what its grippers hold.
            if let Some(o) = object {
                self.held
                    .retain(|h| h.0 != o.q_index || (!close && h.1 != gripper.link));
                if close {
                    forward_kinematics(&cell.model, &mut self.data, &self.q);
                    let pose = crate::model::space::pose_in(&self.q, o.q_index);
                    let offset = self.data.pose(gripper.link).inverse() * pose;
                    self.held.push((o.q_index, gripper.link, offset));
                }
            }
            // The fingers close on the object where the plan grasps it, and open again
            // to the plan's value (see the `fingers` module).
            let own = fingers::of_gripper(cell, gripper.link);
            self.fingers.retain(|(qi, _)| !own.contains(qi));
            if let (true, Some(o), Some(w)) = (close, object, seg.waypoints.last()) {
                let at = DVector::from_column_slice(w);
                self.fingers
                    .extend(fingers::closed_on(cell, &own, o.link, &at));
            }
            self.grip_texts.push(if close {
                format!("{} closes on {}", gripper.name, handle.name)
            } else {
                format!("{} opens, releasing {}", gripper.name, handle.name)
            });
        }
    }
}

/// The measurements a correction is averaged over, at most: the mean of all of them until
/// then (a correction is a constant: a base localised off, a part misplaced, a slip), then
/// a running average over about this many, so that one that changes slowly (a
/// calibration error that depends on the posture) is followed. At 30 frames/s, 6.7 s.
const CORRECTION_WINDOW: usize = 200;

/// The measurements a correction of an object is averaged over, at most: its estimates
/// get better as the gripper closes in, and a grasp changes it. At 30 frames/s, 0.33 s.
const SEGMENT_WINDOW: usize = 10;

/// What a lasting correction counts for when a new segment starts: as many measurements
/// at most, so that the new segment's own soon outweigh it.
const CORRECTION_CARRIED: usize = 40;

/// Whether the correction of a pair of bodies (by their rigid roots) lasts for the run: a
/// body fixed in the cell seen against a robot's (not an object's, whose grasp may slip).
fn lasting(fixed_body: &[bool], object_body: &[bool], (a, b): (usize, usize)) -> bool {
    fixed_body[a] && !object_body[b]
}

/// What the cameras say the model has wrong about a pair of bodies, on either side of the
/// relative pose `a⁻¹ · b`: an error on `a`'s side or beyond the robot's base (a base
/// localised off, a part misplaced) is a constant pose on the left, in the cell frame; an
/// error at `b`'s end (an object slipped in the gripper, a tool held off) is a constant
/// on the right. Both are kept, and the one that has predicted the measurements better
/// corrects the model.
#[derive(Debug, Clone, Copy)]
struct Correction {
    /// Exposure of the latest measurement.
    time: f64,
    /// Measurements averaged.
    count: usize,
    /// How many it averages over at most.
    window: usize,
    /// The left correction, in the cell frame: `A · measured · model⁻¹ · A⁻¹`.
    world: Isometry3<f64>,
    /// The right correction, in `b`'s frame: `model⁻¹ · measured`.
    local: Isometry3<f64>,
    /// Mean squared distance by which each predicted the next measurement (m²).
    world_miss: f64,
    local_miss: f64,
}

impl Correction {
    /// From a first measurement `measured` of a relative pose the model had at `model`,
    /// `a`'s frame then at `frame`, averaged over `window` measurements at most.
    fn new(
        time: f64,
        window: usize,
        frame: &Isometry3<f64>,
        model: &Isometry3<f64>,
        measured: &Isometry3<f64>,
    ) -> Correction {
        Correction {
            time,
            count: 1,
            window,
            world: frame * measured * model.inverse() * frame.inverse(),
            local: model.inverse() * measured,
            world_miss: 0.0,
            local_miss: 0.0,
        }
    }

    fn add(
        &mut self,
        time: f64,
        frame: &Isometry3<f64>,
        model: &Isometry3<f64>,
        measured: &Isometry3<f64>,
    ) {
        let miss = |p: &Isometry3<f64>| {
            (p.translation.vector - measured.translation.vector).norm_squared()
        };
        let world_miss = miss(&self.predict_world(frame, model));
        let local_miss = miss(&(model * self.local));
        self.count += 1;
        self.time = time;
        let w = 1.0 / (self.count.min(self.window) as f64);
        let seen_world = frame * measured * model.inverse() * frame.inverse();
        let seen_local = model.inverse() * measured;
        self.world = blend(&self.world, &seen_world, w);
        self.local = blend(&self.local, &seen_local, w);
        let m = 1.0 / ((self.count - 1).min(self.window) as f64);
        self.world_miss += (world_miss - self.world_miss) * m;
        self.local_miss += (local_miss - self.local_miss) * m;
    }

    fn predict_world(&self, frame: &Isometry3<f64>, model: &Isometry3<f64>) -> Isometry3<f64> {
        frame.inverse() * self.world * frame * model
    }

    /// The relative pose the model has at `model`, `a`'s frame at `frame`, corrected.
    fn correct(&self, frame: &Isometry3<f64>, model: &Isometry3<f64>) -> Isometry3<f64> {
        if self.count >= 3 && self.local_miss < 0.25 * self.world_miss {
            model * self.local
        } else {
            self.predict_world(frame, model)
        }
    }
}

/// `a` moved toward `b` by `w` (0: `a`, 1: `b`): translations interpolated, rotations along
/// the shortest arc.
fn blend(a: &Isometry3<f64>, b: &Isometry3<f64>, w: f64) -> Isometry3<f64> {
    let t = a.translation.vector.lerp(&b.translation.vector, w);
    let r = a
        .rotation
        .try_slerp(&b.rotation, w, 1e-9)
        .unwrap_or(b.rotation);
    Isometry3::from_parts(t.into(), r)
}

/// The configurations of the last ticks with their stamps, in a ring allocated once.
#[derive(Debug, Clone)]
pub(crate) struct History {
    stamps: Vec<f64>,
    qs: Vec<DVector<f64>>,
    /// Where the next goes.
    next: usize,
    len: usize,
}

impl History {
    pub(crate) fn new(capacity: usize, q: &DVector<f64>) -> History {
        let capacity = capacity.max(1);
        History {
            stamps: vec![f64::NEG_INFINITY; capacity],
            qs: vec![q.clone(); capacity],
            next: 0,
            len: 0,
        }
    }

    pub(crate) fn push(&mut self, stamp: f64, q: &DVector<f64>) {
        let n = self.stamps.len();
        self.stamps[self.next] = stamp;
        if self.qs[self.next].len() == q.len() {
            self.qs[self.next].copy_from(q);
        }
        self.next = (self.next + 1) % n;
        self.len = (self.len + 1).min(n);
    }

    /// The configuration read last at or before `stamp`, if the ring reaches back to it.
    pub(crate) fn at(&self, stamp: f64) -> Option<&DVector<f64>> {
        let n = self.stamps.len();
        (1..=self.len)
            .map(|k| (self.next + n - k) % n)
            .find(|&i| self.stamps[i] <= stamp + 1e-9)
            .map(|i| &self.qs[i])
    }
}

/// Which moment of a grasp a segment from state `from` to state `to` reaches.
fn grasp_moment(graph: &Graph, from: usize, to: usize) -> GraspMoment {
    let kind = |s: usize| graph.states.get(s).map(|s| s.kind);
    match (kind(from), kind(to)) {
        (Some(StateKind::Preplace), Some(StateKind::Grasped)) => GraspMoment::Held,
        (Some(StateKind::Preplace), Some(StateKind::Intersec)) => GraspMoment::PutDown,
        _ => GraspMoment::Grasp,
    }
}

/// The grasps a plan reaches at its segments' ends: where the end state holds one grasp
/// and the start state is another (the same states [`grasp_error`] measures).
fn planned_grasps(
    graph: &Graph,
    plan: &Plan,
    controllers: &[SegmentController],
) -> Vec<super::PlannedGrasp> {
    plan.segments
        .iter()
        .zip(controllers)
        .enumerate()
        .filter_map(|(k, (seg, ctrl))| {
            let (from, to) = ctrl.states;
            let s = graph.states.get(to)?;
            if from == to || !matches!(s.kind, StateKind::Grasped | StateKind::Intersec) {
                return None;
            }
            let h = graph.handles.get(s.grasp?.handle)?;
            Some(super::PlannedGrasp {
                segment: k,
                edge: seg.edge.clone(),
                handle: h.name.clone(),
                moment: grasp_moment(graph, from, to),
            })
        })
        .collect()
}

/// The real position and angle error of the grasp a segment reaches (simulators only).
fn grasp_error(
    graph: &Graph,
    to: usize,
    model: &Model,
    q: &DVector<f64>,
) -> Option<(String, f64, f64)> {
    let s = graph.states.get(to)?;
    if !matches!(s.kind, StateKind::Grasped | StateKind::Intersec) {
        return None;
    }
    let Grasp {
        gripper: gi,
        handle: hi,
    } = s.grasp?;
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, q);
    let (g, h) = (graph.grippers.get(gi)?, graph.handles.get(hi)?);
    let tool = data.link_poses[g.link] * g.frame;
    let handle = data.link_poses[h.link] * h.frame;
    let rel = handle.inverse() * tool;
    // Components the handle leaves free (a symmetric bit's spin) are not errors.
    let e = pose_error(&handle, &tool);
    let pos = rel.translation.vector.norm();
    let ang = (0..3)
        .filter(|&k| h.mask[3 + k])
        .map(|k| e[3 + k] * e[3 + k])
        .sum::<f64>()
        .sqrt();
    Some((h.name.clone(), pos, ang))
}

/// The latest relative pose of two bodies measured in one exposure, with the exposure's
/// time.
/// A camera-space relative task's value as the view-parameter cameras measure it: each
/// of its two bodies that is not the robot's is located from its cues in the robot's
/// nominal frame (the robot's own links are where its nominal kinematics put them at the
/// exposure: that is the frame the parameters were fitted in). `(exposure, A⁻¹ B)`, or
/// `None` while neither body is seen.
fn camera_space_relative(
    space: &mut CameraSpace,
    cell: &Cell,
    history: &History,
    data: &mut Data,
    task: &Task,
    now: f64,
    max_age: f64,
) -> Option<(f64, Isometry3<f64>)> {
    let TaskKind::Relative { a, b, measured } = &task.kind else {
        return None;
    };
    let seen = measured.as_ref().unwrap_or(b);
    let model = &cell.model;
    // The robot whose nominal frame the measurement is in: the one that moves `b`.
    let robot = cell
        .robot_of_link(b.link)
        .or_else(|| cell.robot_of_link(seen.link))
        .or_else(|| cell.robot_of_link(a.link))?;
    let mut locate = |link: usize| -> Option<Option<(f64, Isometry3<f64>)>> {
        if cell.robot_of_link(link) == Some(robot) {
            return Some(None);
        }
        let root = model.rigid_root(link).0;
        space
            .locate(model, root, robot, now, max_age, |t| history.at(t))
            .map(Some)
    };
    // A body of no robot that is not seen: the task waits.
    let (ta, ts) = (locate(a.link)?, locate(seen.link)?);
    let te = match (ta, ts) {
        (None, None) => return None,
        (Some((t1, _)), None) | (None, Some((t1, _))) => t1,
        (Some((t1, _)), Some((t2, _))) => t1.max(t2),
    };
    forward_kinematics(model, data, history.at(te)?);
    let moved =
        |m: Option<(f64, Isometry3<f64>)>, pose: Isometry3<f64>| m.map_or(pose, |(_, t)| t * pose);
    let frame_a = moved(ta, a.pose(data));
    let frame_s = moved(ts, seen.pose(data));
    Some((te, frame_a.inverse() * frame_s))
}

/// `latest[camera * n_links + link]` is each camera's last sighting of each body. One
/// camera that saw both is preferred (no calibration in the chain): the latest exposure,
/// then the most tags; a camera on a moving link "sees" a body bolted to its own link in
/// every image, where the mount puts it (`rig.mounts`). Otherwise two cameras that saw
/// one body each, triggered together, chained through their poses at the exposure
/// (`rig.camera_at`: calibrated, or from the configuration read then). A sighting of a link bolted to the task's link (`rigid[link]`: its rigid body's root
/// and its pose there, [`Model::rigid_root`]) counts for it, its pose carried over the
/// fixed joints.
fn measured_relative(
    latest: &[Option<Sighting>],
    n_links: usize,
    rig: Rig<'_>,
    rigid: &[(usize, Isometry3<f64>)],
    task: &Task,
    now: f64,
    max_age: f64,
) -> Option<(f64, Isometry3<f64>)> {
    let TaskKind::Relative { a, b, measured } = &task.kind else {
        return None;
    };
    let b = measured.as_ref().unwrap_or(b);
    let n = n_links.max(1);
    let seen_link = |camera: usize, link: usize| {
        latest
            .get(camera * n + link)
            .copied()
            .flatten()
            .filter(|s| link < n && now - s.time <= max_age)
    };
    let seen = |camera: usize, link: usize| -> Option<Sighting> {
        let direct = seen_link(camera, link);
        if direct.is_some() {
            return direct;
        }
        let &(root, in_root) = rigid.get(link)?;
        (0..n)
            .filter(|&x| x != link && rigid.get(x).is_some_and(|r| r.0 == root))
            .filter_map(|x| seen_link(camera, x).map(|s| (x, s)))
            .max_by(|p, q| p.1.time.total_cmp(&q.1.time))
            .map(|(x, mut s)| {
                s.pose = s.pose * rigid[x].1.inverse() * in_root;
                s
            })
    };
    // A body bolted to the camera's own: where the mount puts it, at any exposure.
    let mounted = |camera: usize, link: usize| -> Option<Isometry3<f64>> {
        let &(root, cam_in_root) = rig.mounts.get(camera)?.as_ref()?;
        let &(link_root, in_root) = rigid.get(link)?;
        (root == link_root).then(|| cam_in_root.inverse() * in_root)
    };
    let cameras = latest.len() / n;
    // (exposure, tags, a in the frame of the chain, b in it)
    let mut best: Option<Pair> = None;
    type Pair = (f64, usize, Isometry3<f64>, Isometry3<f64>);
    fn consider(best: &mut Option<Pair>, candidate: Pair) {
        let (time, tags) = (candidate.0, candidate.1);
        let better = best.as_ref().is_none_or(|(bt, bn, _, _)| {
            time > bt + 1e-9 || ((time - bt).abs() <= 1e-9 && tags > *bn)
        });
        if better {
            *best = Some(candidate);
        }
    }
    for c in 0..cameras {
        let (sa, sb) = (seen(c, a.link), seen(c, b.link));
        if let (Some(sa), Some(sb)) = (sa, sb) {
            if (sa.time - sb.time).abs() <= 1e-9 {
                consider(&mut best, (sa.time, sa.tags + sb.tags, sa.pose, sb.pose));
                continue;
            }
        }
        if let (Some(sa), Some(pb)) = (sa, mounted(c, b.link)) {
            consider(&mut best, (sa.time, sa.tags, sa.pose, pb));
        }
        if let (Some(pa), Some(sb)) = (mounted(c, a.link), sb) {
            consider(&mut best, (sb.time, sb.tags, pa, sb.pose));
        }
    }
    if best.is_none() {
        // Two cameras, one body each, in the same exposure (they are triggered together):
        // chained through the cameras' poses then.
        for ca in 0..cameras {
            let Some(sa) = seen(ca, a.link) else {
                continue;
            };
            for cb in (0..cameras).filter(|&cb| cb != ca) {
                let Some(sb) = seen(cb, b.link) else {
                    continue;
                };
                if (sa.time - sb.time).abs() > 1e-9 {
                    continue;
                }
                let (Some(wa), Some(wb)) =
                    ((rig.camera_at)(ca, sa.time), (rig.camera_at)(cb, sb.time))
                else {
                    continue;
                };
                consider(
                    &mut best,
                    (sa.time, sa.tags + sb.tags, wa * sa.pose, wb * sb.pose),
                );
            }
        }
    }
    let (time, _, pa, pb) = best?;
    Some((time, a.offset.inverse() * pa.inverse() * pb * b.offset))
}

/// What a relative measurement needs of the cameras besides their images.
struct Rig<'r> {
    /// Per camera on a moving link: its rigid body's root and its pose there.
    mounts: &'r [Option<(usize, Isometry3<f64>)>],
    /// A camera's world pose at an exposure, if known: calibrated for one fixed in the
    /// cell, from the configuration read then for one on a moving link.
    camera_at: &'r mut dyn FnMut(usize, f64) -> Option<Isometry3<f64>>,
}

/// The bodies of a camera-measured relative task that a camera saw in no sighting since
/// `since` (every camera's, when one saw none of them), with the backend's reasons.
#[allow(clippy::too_many_arguments)] // what was seen, and who can say why not
fn unseen_bodies(
    model: &Model,
    sensors: &Sensors,
    latest: &[Option<Sighting>],
    n_links: usize,
    rigid: &[(usize, Isometry3<f64>)],
    task: &Task,
    since: f64,
    truth: &mut Option<&mut dyn GroundTruth>,
) -> Vec<UnseenBody> {
    let TaskKind::Relative { a, b, measured } = &task.kind else {
        return Vec::new();
    };
    let b = measured.as_ref().unwrap_or(b);
    let name = |l: usize| {
        model
            .links()
            .get(l)
            .map_or(String::new(), |x| x.name.clone())
    };
    if sensors.cameras.is_empty() {
        return [a.link, b.link]
            .iter()
            .map(|&l| UnseenBody {
                task: task.name.clone(),
                body: name(l),
                camera: String::new(),
                why: Vec::new(),
            })
            .collect();
    }
    let root = |l: usize| rigid.get(l).map_or(l, |r| r.0);
    let saw = |c: usize, link: usize| {
        (0..n_links).any(|x| {
            root(x) == root(link)
                && latest
                    .get(c * n_links + x)
                    .copied()
                    .flatten()
                    .is_some_and(|s| s.time >= since - 1e-9)
        })
    };
    let mut out = Vec::new();
    for (c, cam) in sensors.cameras.iter().enumerate() {
        for link in [a.link, b.link] {
            if !saw(c, link) {
                out.push(UnseenBody {
                    task: task.name.clone(),
                    body: name(link),
                    camera: cam.name.clone(),
                    why: match truth {
                        Some(g) => g.unseen(c, link),
                        None => Vec::new(),
                    },
                });
            }
        }
    }
    out
}

/// A speed bound that also keeps a one-DoF coordinate inside its position limit within
/// one period.
fn qpos_bound(
    model: &Model,
    v: usize,
    q: &DVector<f64>,
    limit: &DVector<f64>,
    dt: f64,
    speed: f64,
    lower: bool,
) -> f64 {
    // Position limits apply to coordinates whose q and v indices coincide in kind; find
    // the joint of this velocity index.
    for (_, j) in model.actuated_joints() {
        if j.v_index == v && j.nq() == 1 && j.nv() == 1 {
            let room = (limit[j.q_index] - q[j.q_index]) / dt;
            if room.is_finite() {
                return if lower {
                    speed.max(room.min(0.0))
                } else {
                    speed.min(room.max(0.0))
                };
            }
        }
    }
    speed
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Anchor;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn pose(x: f64, y: f64, z: f64, rx: f64, ry: f64, rz: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_scaled_axis(Vector3::new(rx, ry, rz)),
        )
    }

    fn seen(camera: usize, link: usize, time: f64, tags: usize, pose: Isometry3<f64>) -> Sighting {
        Sighting {
            time,
            available: time,
            camera,
            link,
            tag: 0,
            tags,
            pose,
            rms: 0.0,
        }
    }

    /// Links 1 (a) and 2 (b) of a three-link cell, two fixed cameras and a relative task.
    #[test]
    fn relative_poses_come_from_one_camera_or_two_calibrated_ones() {
        let n = 3;
        let (wa, wb) = (
            pose(0.4, -0.2, 0.1, 0.1, 0.0, 0.3),
            pose(0.5, 0.1, 0.2, 0.0, 0.2, -0.1),
        );
        let cams = [
            pose(0.5, 0.0, 1.0, 3.1, 0.0, 0.0),
            pose(0.5, -1.0, 0.2, -1.4, 0.0, 0.0),
        ];
        let fixed: Vec<Option<Isometry3<f64>>> = cams.iter().map(|c| Some(*c)).collect();
        let anchor = |link| Anchor {
            link,
            offset: Isometry3::identity(),
        };
        let task = Task {
            name: "b in a".into(),
            kind: TaskKind::Relative {
                a: anchor(1),
                b: anchor(2),
                measured: None,
            },
            gain: 1.0,
            measure: Measure::Camera,
        };
        let truth = wa.inverse() * wb;
        // Every link a body of its own.
        let rigid: Vec<(usize, Isometry3<f64>)> =
            (0..n).map(|l| (l, Isometry3::identity())).collect();
        let close = |m: Option<Isometry3<f64>>, want: &Isometry3<f64>| {
            let m = m.expect("a measurement");
            (m.translation.vector - want.translation.vector).norm() < 1e-12
                && m.rotation.angle_to(&want.rotation) < 1e-12
        };
        // Camera 0 sees a, camera 1 sees b in the same exposure: through both calibrations.
        let mut latest = vec![None; 2 * n];
        latest[1] = Some(seen(0, 1, 0.5, 1, cams[0].inverse() * wa));
        latest[n + 2] = Some(seen(1, 2, 0.5, 1, cams[1].inverse() * wb));
        let none = [None, None];
        let measure = |latest: &[Option<Sighting>], known: [bool; 2], now: f64| {
            let mut at = |c: usize, _: f64| fixed[c].filter(|_| known[c]);
            measured_relative(
                latest,
                n,
                Rig {
                    mounts: &none,
                    camera_at: &mut at,
                },
                &rigid,
                &task,
                now,
                0.1,
            )
            .map(|m| m.1)
        };
        assert!(close(measure(&latest, [true; 2], 0.52), &truth));
        // Not when one camera's pose is not known, nor across exposures, nor stale.
        assert!(measure(&latest, [true, false], 0.52).is_none());
        assert!(measure(&latest, [true; 2], 0.7).is_none());
        latest[n + 2] = Some(seen(1, 2, 0.5 + 1.0 / 30.0, 1, cams[1].inverse() * wb));
        assert!(measure(&latest, [true; 2], 0.55).is_none());
        // One camera that sees both wins over the calibrated pair, even when it is off: its
        // (here 1 cm wrong) relative pose is what comes out.
        let off = pose(0.01, 0.0, 0.0, 0.0, 0.0, 0.0);
        latest[n + 2] = Some(seen(1, 2, 0.5, 1, cams[1].inverse() * wb));
        latest[1] = Some(seen(0, 1, 0.5, 1, cams[0].inverse() * wa));
        latest[n + 1] = Some(seen(1, 1, 0.5, 1, cams[1].inverse() * wa * off));
        assert!(close(
            measure(&latest, [true; 2], 0.52),
            &(off.inverse() * truth)
        ));
        // A camera bolted to b's body (at `mount` in it) that sees a: b is where the mount
        // says; the camera's own pose does not enter.
        let mount = pose(0.0, 0.05, 0.03, 0.4, 0.0, 0.0);
        let mut latest = vec![None; 2 * n];
        latest[n + 1] = Some(seen(1, 1, 0.5, 1, (wb * mount).inverse() * wa));
        let mounts = [None, Some((2, mount))];
        let mut unknown = |_: usize, _: f64| None;
        let m = measured_relative(
            &latest,
            n,
            Rig {
                mounts: &mounts,
                camera_at: &mut unknown,
            },
            &rigid,
            &task,
            0.52,
            0.1,
        );
        assert!(close(m.map(|m| m.1), &truth));
        assert!((m.map_or(0.0, |m| m.0) - 0.5).abs() < 1e-12);
    }

    /// The ring gives the configuration read last at or before a stamp, and nothing older
    /// than it holds.
    #[test]
    fn the_history_answers_by_stamp_within_its_capacity() {
        let mut h = History::new(3, &DVector::zeros(1));
        assert!(h.at(0.0).is_none());
        for k in 0..5 {
            h.push(k as f64 * 0.1, &DVector::from_element(1, k as f64));
        }
        // Holds stamps 0.2, 0.3, 0.4.
        assert_eq!(h.at(0.35).map(|q| q[0]), Some(3.0));
        assert_eq!(h.at(0.4).map(|q| q[0]), Some(4.0));
        assert_eq!(h.at(0.2).map(|q| q[0]), Some(2.0));
        assert!(h.at(0.15).is_none());
    }

    /// A base localised off by `E` gives the same left correction at every posture and a
    /// right one that changes; an object slipped by `S` the other way round. Each is then
    /// the one used, and corrects the model exactly.
    #[test]
    fn corrections_take_the_side_where_the_error_is_constant() {
        let hole = pose(1.5, 0.2, 0.9, 0.0, 0.1, 0.0);
        let e = pose(0.08, -0.05, 0.0, 0.0, 0.0, 0.05);
        let slip = pose(0.01, 0.0, 0.005, 0.05, 0.0, 0.0);
        let tools: Vec<Isometry3<f64>> = (0..6)
            .map(|k| {
                pose(
                    1.3 + 0.02 * k as f64,
                    0.1 * k as f64,
                    0.8,
                    0.2 * k as f64,
                    0.0,
                    -0.3,
                )
            })
            .collect();
        let apart = |p: &Isometry3<f64>, q: &Isometry3<f64>| {
            (p.translation.vector - q.translation.vector).norm() + p.rotation.angle_to(&q.rotation)
        };
        for (k, base_error) in [true, false].into_iter().enumerate() {
            let mut c: Option<Correction> = None;
            for (i, tool) in tools.iter().enumerate() {
                // The model's relative pose, and the one the camera measures.
                let model = hole.inverse() * tool;
                let measured = if base_error {
                    hole.inverse() * e * tool
                } else {
                    hole.inverse() * tool * slip
                };
                match &mut c {
                    None => c = Some(Correction::new(i as f64, 200, &hole, &model, &measured)),
                    Some(c) => {
                        // Before it learns from this image, it predicts it.
                        if i >= 3 {
                            assert!(
                                apart(&c.correct(&hole, &model), &measured) < 1e-9,
                                "case {k}, image {i}"
                            );
                        }
                        c.add(i as f64, &hole, &model, &measured)
                    }
                }
            }
            let c = c.unwrap();
            if base_error {
                assert!(
                    c.world_miss < 1e-20 && c.local_miss > 1e-6,
                    "{} {}",
                    c.world_miss,
                    c.local_miss
                );
            } else {
                assert!(
                    c.local_miss < 1e-20 && c.world_miss > 1e-6,
                    "{} {}",
                    c.world_miss,
                    c.local_miss
                );
            }
        }
    }
}
