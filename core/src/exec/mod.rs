//! Executing a plan: one controller per segment, switched by a finite-state machine at
//! segment ends (the rule of *Performing manufacturing tasks with a mobile manipulator*,
//! §III-B), on a [`Backend`] (the simulator here; a networked
//! robot later).
//!
//! The loop runs at a fixed rate. Each tick reads the robot's state, takes the camera
//! measurements that have arrived, builds every task's level against the plan's reference
//! at the segment's time, solves the stack in strict priority and sends the velocity. A
//! segment ends when its time has elapsed and its camera-measured tasks have stayed below
//! the threshold for the dwell time; if they do not within the settle time, the run stops
//! safely or hands back for replanning.

mod fingers;
pub mod rules;
pub mod sim;

pub use rules::{compile, Rules, SegmentController};
pub use sim::{Faults, Simulator};

use crate::cell::Cell;
use crate::control::task::{Measure, Task, TaskKind, Value};
use crate::control::{solve_cascade, solve_nullspace, Damping, Hqp, HqpLevel, Level};
use crate::graph::{Graph, StateKind};
use crate::model::{forward_kinematics, Data, Model};
use crate::plan::Plan;
use crate::record::foxglove::LogLevel;
use crate::record::{
    CameraMeasurement, Command, Event, EventLevel, ExecutorChannels, JointState, Recorder,
    SceneChannels, SegmentEvent, SegmentPhase, TaskError, TaskLevel,
};
use crate::vision::{Sensors, Sighting};
use nalgebra::{DMatrix, DVector, Isometry3};

/// What can go wrong with a robot link.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BackendError {
    /// The robot has not answered since `last` (s): the watchdog stops it.
    #[error("robot link lost (no state since t = {last:.3} s)")]
    LinkLost {
        /// Time of the last state received.
        last: f64,
    },
    /// The robot refused a command.
    #[error("command rejected: {0}")]
    Rejected(String),
}

/// Why a camera does not see a tag of a body, as the backend knows it (a simulator: at the
/// moment it is asked).
#[derive(Debug, Clone, PartialEq, serde::Serialize, thiserror::Error)]
#[serde(rename_all = "snake_case")]
pub enum TagUnseen {
    /// No tag is declared on the body (on its link, nor on a link bolted to it).
    #[error("no tag is on it, nor on a link bolted to it by fixed joints")]
    NoTag,
    /// The tag is behind the camera.
    #[error("tag {id} ({distance:.2} m away) is behind the camera")]
    Behind {
        /// The tag.
        id: u32,
        /// Its distance to the camera (m).
        distance: f64,
    },
    /// The tag is seen too obliquely to be decoded.
    #[error("tag {id} ({distance:.2} m away) is seen {angle:.0}° off its face, past the 80° a detector decodes")]
    Oblique {
        /// The tag.
        id: u32,
        /// Its distance to the camera (m).
        distance: f64,
        /// Angle between its normal and the direction to the camera (degrees).
        angle: f64,
    },
    /// Some corner images outside the picture.
    #[error("tag {id} ({distance:.2} m away) is out of the image")]
    OutOfImage {
        /// The tag.
        id: u32,
        /// Its distance to the camera (m).
        distance: f64,
    },
    /// A body hides some corner.
    #[error("tag {id} ({distance:.2} m away) is hidden by `{by}`")]
    Hidden {
        /// The tag.
        id: u32,
        /// Its distance to the camera (m).
        distance: f64,
        /// The link whose shape hides it.
        by: String,
    },
    /// The tag is in view now (it was not while the task waited, or its frames were
    /// dropped).
    #[error("tag {id} ({distance:.2} m away, {pixels:.0} px wide) is in view now")]
    InView {
        /// The tag.
        id: u32,
        /// Its distance to the camera (m).
        distance: f64,
        /// Its shortest side in the image (px).
        pixels: f64,
    },
}

/// A body a camera-measured task needed that a camera never saw during its segment.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct UnseenBody {
    /// The task.
    pub task: String,
    /// The body, by the link the task measures.
    pub body: String,
    /// The camera (empty when the cell has none).
    pub camera: String,
    /// Per tag of the body, why the camera does not see it (empty when the backend cannot
    /// tell).
    pub why: Vec<TagUnseen>,
}

impl std::fmt::Display for UnseenBody {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.camera.is_empty() {
            return write!(f, "no camera is declared to see `{}`", self.body);
        }
        write!(f, "camera `{}` never saw `{}`", self.camera, self.body)?;
        if !self.why.is_empty() {
            let why: Vec<String> = self.why.iter().map(|w| w.to_string()).collect();
            write!(f, " ({})", why.join("; "))?;
        }
        Ok(())
    }
}

/// A robot to execute on. A networked robot fits it: `state` returns the latest state
/// received with its time stamp (the executor's watchdog stops the robot when it is older
/// than allowed, or when the link reports it lost), `command` queues the velocity for the
/// next send, and `step` waits for the next tick.
pub trait Backend {
    /// The time stamp and configuration (cell layout: robots' readings, objects' poses)
    /// of the latest state.
    fn state(&mut self) -> Result<(f64, DVector<f64>), BackendError>;
    /// Joint velocities (cell velocity layout) to apply until the next command.
    fn command(&mut self, velocity: &DVector<f64>) -> Result<(), BackendError>;
    /// Advance one control period.
    fn step(&mut self) -> Result<(), BackendError>;
    /// Append the camera measurements that have become available since the last call.
    fn sightings(&mut self, out: &mut Vec<Sighting>);
    /// Close (`true`) or open the gripper on `link` around the object whose pose starts at
    /// coordinate `object_q` (None: a fixed handle, nothing to hold).
    fn grasp(&mut self, link: usize, object_q: Option<usize>, close: bool);
    /// Stop moving now.
    fn stop(&mut self);
    /// Ground truth, when the backend knows it (a simulator): the real model and
    /// configuration.
    fn truth(&self) -> Option<(&Model, DVector<f64>)>;
    /// The control period (s).
    fn dt(&self) -> f64;
    /// Why camera `camera` does not see the body of `link` (per tag on it or on a link
    /// bolted to it), when the backend can tell; `None` when it cannot (a real robot).
    fn unseen(&mut self, camera: usize, link: usize) -> Option<Vec<TagUnseen>> {
        let _ = (camera, link);
        None
    }
}

/// Evaluates the run's custom tasks: `(task id, configuration) → (value, Jacobian)`, or a
/// message that stops the run.
pub type CustomTasks<'a> =
    dyn FnMut(usize, &DVector<f64>) -> Result<(DVector<f64>, DMatrix<f64>), String> + 'a;

/// Which stack solver a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Solver {
    /// Damped null-space projection (equality levels), speeds scaled into their limits.
    /// Inequality levels (joint limits) are left out.
    NullSpace,
    /// The hierarchical QP (active set, warm-started from the last tick): inequality
    /// levels, and the speed and position limits as hard bounds.
    Qp,
    /// The cascade of QPs with Clarabel (interior point): the reference implementation,
    /// equality levels within the same bounds.
    Cascade,
}

/// What to do when a segment does not converge.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnFailure {
    /// Stop the robot and end the run.
    Abort,
    /// Stop the robot and return the state for replanning.
    HandBack,
}

/// How to run.
#[derive(Debug, Clone, PartialEq)]
pub struct ExecOptions {
    /// A camera-measured task has converged below this position error (m)...
    pub threshold: f64,
    /// ... held for this long (s).
    pub dwell: f64,
    /// Longest wait for convergence after a segment's time (s).
    pub settle: f64,
    /// Measurements older than this are not used (s).
    pub max_age: f64,
    /// The watchdog: a state older than this stops the robot (s).
    pub watchdog: f64,
    /// Stack solver.
    pub solver: Solver,
    /// Damping of the null-space solver.
    pub damping: Damping,
    /// On a segment that does not converge.
    pub on_failure: OnFailure,
    /// A wall-clock instant the run must not go past (a script's `--timeout`): the run is
    /// aborted there, the robot stopped. `None`: no limit but the plan's own length.
    pub deadline: Option<std::time::Instant>,
}

impl Default for ExecOptions {
    fn default() -> Self {
        ExecOptions {
            threshold: 2e-3,
            dwell: 0.5,
            settle: 5.0,
            max_age: 0.5,
            watchdog: 0.05,
            solver: Solver::Qp,
            damping: Damping {
                mu0: 0.02,
                sigma0: 0.05,
            },
            on_failure: OnFailure::Abort,
            deadline: None,
        }
    }
}

impl ExecOptions {
    /// Fails unless every option lies in its range ([`crate::bounds`]): durations finite
    /// and at most a minute, so that a run always ends. [`execute`] checks it first.
    pub fn validate(&self) -> crate::Result<()> {
        use crate::bounds::*;
        EXEC_THRESHOLD.check("execute option `threshold`", self.threshold)?;
        EXEC_DWELL.check("execute option `dwell`", self.dwell)?;
        EXEC_SETTLE.check("execute option `settle`", self.settle)?;
        EXEC_MAX_AGE.check("execute option `max_age`", self.max_age)?;
        EXEC_WATCHDOG.check("execute option `watchdog`", self.watchdog)?;
        EXEC_DAMPING.check("execute option `damping.mu0`", self.damping.mu0)?;
        EXEC_DAMPING.check("execute option `damping.sigma0`", self.damping.sigma0)?;
        Ok(())
    }
}

/// How a segment ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SegmentResult {
    /// Index in the plan.
    pub index: usize,
    /// Its edge.
    pub edge: String,
    /// The controller, as `level | level | ...`.
    pub controller: String,
    /// Run time at its start and end (s).
    pub start: f64,
    /// Run time at its end (s).
    pub end: f64,
    /// `time` (its time elapsed, nothing to wait for), `converged`, or `not converged`.
    pub ended_by: String,
    /// Per task: its name and final error norm (camera tasks: as measured).
    pub errors: Vec<(String, f64)>,
    /// When the segment reaches a grasp: the real gripper-to-handle position and angle
    /// error at its end (ground truth, from a simulator).
    pub grasp_error: Option<(String, f64, f64)>,
    /// With `grasp_error`: which moment of the grasp's chain the segment's end is.
    pub grasp_moment: Option<GraspMoment>,
    /// When it did not converge: the bodies its camera-measured tasks never got a
    /// measurement of, per camera, and why.
    pub unseen: Vec<UnseenBody>,
}

/// The moments of a grasp's chain at which [`RunReport::final_errors`] measures the
/// gripper on its handle: one segment end each. A pick-and-place has three per grasp
/// (`Grasp`, `Held`, `PutDown`); a grasp of a handle on the environment (a hole to
/// deburr) or a handover has one (`Grasp`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GraspMoment {
    /// The end of the approach (`… | f_12`, or `f_12` into a fixed handle's or a
    /// handover's grasp): the gripper on the handle as it closes, the object still resting
    /// (or held by the other gripper).
    Grasp,
    /// The end of the lift (`… | f_34`): the object held, off its surface by the handle's
    /// clearance; a slip shows here.
    Held,
    /// The end of the put-down (`… < … _32`): the object back on a surface, just before
    /// the gripper opens.
    PutDown,
}

impl GraspMoment {
    /// `grasp`, `held` or `put down`.
    pub fn as_str(&self) -> &'static str {
        match self {
            GraspMoment::Grasp => "grasp",
            GraspMoment::Held => "held",
            GraspMoment::PutDown => "put down",
        }
    }
}

/// The real gripper-to-handle error at one moment of a grasp (ground truth, from a
/// simulator).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GraspError {
    /// The segment whose end it is measured at.
    pub segment: usize,
    /// Its edge.
    pub edge: String,
    /// The handle.
    pub handle: String,
    /// Which moment of the grasp.
    pub moment: GraspMoment,
    /// Distance of the gripper frame from the handle frame (m).
    pub position: f64,
    /// Angle between them, on the components the handle constrains (rad).
    pub angle: f64,
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Every segment ran.
    Completed,
    /// Stopped at a segment.
    Aborted {
        /// The segment.
        segment: usize,
        /// Why.
        reason: String,
    },
    /// Stopped and handed back for replanning from `q`.
    HandedBack {
        /// The segment.
        segment: usize,
        /// Why.
        reason: String,
        /// Where the robot stopped.
        q: Vec<f64>,
    },
}

/// The outcome of a run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunReport {
    /// How it ended.
    pub status: RunStatus,
    /// Each segment run.
    pub segments: Vec<SegmentResult>,
    /// Run time (s).
    pub duration: f64,
    /// Control ticks.
    pub ticks: usize,
    /// Camera measurements used.
    pub sightings: usize,
    /// The robot's last reading (cell layout).
    pub final_q: Vec<f64>,
    /// Gripper events `(time s, text)` in order, as the recording's `/event` channel has
    /// them: "a/gripper closes on box/top", "... opens, releasing ...".
    pub events: Vec<(f64, String)>,
}

impl RunReport {
    /// The real gripper-to-handle errors `(handle, position m, angle rad)` at the end of
    /// every segment that reaches a grasp, in order: for a placed object three per grasp
    /// (at the grasp, held after the lift, at the put-down: see [`GraspMoment`] and
    /// [`RunReport::grasp_errors`]), for a fixed handle or a handover one.
    pub fn final_errors(&self) -> Vec<(String, f64, f64)> {
        self.segments
            .iter()
            .filter_map(|s| s.grasp_error.clone())
            .collect()
    }

    /// [`RunReport::final_errors`] with the segment, its edge and the moment of each.
    pub fn grasp_errors(&self) -> Vec<GraspError> {
        self.segments
            .iter()
            .filter_map(|s| {
                let (handle, position, angle) = s.grasp_error.clone()?;
                Some(GraspError {
                    segment: s.index,
                    edge: s.edge.clone(),
                    handle,
                    moment: s.grasp_moment.unwrap_or(GraspMoment::Grasp),
                    position,
                    angle,
                })
            })
            .collect()
    }
}

/// The latest relative pose of two bodies measured in one exposure.
/// `latest[camera * n_links + link]` is each camera's last sighting of each body. One
/// camera that saw both is preferred (no calibration in the chain): the latest exposure,
/// then the most tags. Otherwise two cameras fixed in the cell (`fixed[camera]`: their
/// calibrated world pose) that saw one body each, triggered together.
/// A sighting of a link bolted to the task's link (`rigid[link]`: its rigid body's root
/// and its pose there, [`Model::rigid_root`]) counts for it, its pose carried over the
/// fixed joints.
fn measured_relative(
    latest: &[Option<Sighting>],
    n_links: usize,
    fixed: &[Option<Isometry3<f64>>],
    rigid: &[(usize, Isometry3<f64>)],
    task: &Task,
    now: f64,
    max_age: f64,
) -> Option<Isometry3<f64>> {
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
        if let (Some(sa), Some(sb)) = (seen(c, a.link), seen(c, b.link)) {
            if (sa.time - sb.time).abs() <= 1e-9 {
                consider(&mut best, (sa.time, sa.tags + sb.tags, sa.pose, sb.pose));
            }
        }
    }
    if best.is_none() {
        for ca in 0..cameras {
            for cb in 0..cameras {
                let (Some(Some(wa)), Some(Some(wb))) = (fixed.get(ca), fixed.get(cb)) else {
                    continue;
                };
                if let (Some(sa), Some(sb)) = (seen(ca, a.link), seen(cb, b.link)) {
                    if ca != cb && (sa.time - sb.time).abs() <= 1e-9 {
                        consider(
                            &mut best,
                            (sa.time, sa.tags + sb.tags, wa * sa.pose, wb * sb.pose),
                        );
                    }
                }
            }
        }
    }
    let (_, _, pa, pb) = best?;
    Some(a.offset.inverse() * pa.inverse() * pb * b.offset)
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
    backend: &mut dyn Backend,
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
                    why: backend.unseen(c, link).unwrap_or_default(),
                });
            }
        }
    }
    out
}

fn stack(levels: &[(Level, usize)], nv: usize) -> Level {
    let m: usize = levels.iter().map(|(l, _)| l.target.len()).sum();
    let mut jacobian = DMatrix::zeros(m, nv);
    let mut target = DVector::zeros(m);
    let mut r = 0;
    for (l, _) in levels {
        let k = l.target.len();
        jacobian.view_mut((r, 0), (k, nv)).copy_from(&l.jacobian);
        target.rows_mut(r, k).copy_from(&l.target);
        r += k;
    }
    Level { jacobian, target }
}

/// The real position and angle error of the grasp a segment reaches (simulators only).
fn grasp_error(graph: &Graph, to: usize, backend: &dyn Backend) -> Option<(String, f64, f64)> {
    let s = graph.states.get(to)?;
    if !matches!(s.kind, StateKind::Grasped | StateKind::Intersec) {
        return None;
    }
    let (gi, hi) = s.grasp?;
    let (model, q) = backend.truth()?;
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &q);
    let (g, h) = (&graph.grippers[gi], &graph.handles[hi]);
    let tool = data.link_poses[g.link] * g.frame;
    let handle = data.link_poses[h.link] * h.frame;
    let rel = handle.inverse() * tool;
    // Components the handle leaves free (a symmetric bit's spin) are not errors.
    let e = crate::math::pose_error(&handle, &tool);
    let pos = rel.translation.vector.norm();
    let ang = (0..3)
        .filter(|&k| h.mask[3 + k])
        .map(|k| e[3 + k] * e[3 + k])
        .sum::<f64>()
        .sqrt();
    Some((h.name.clone(), pos, ang))
}

/// Run `plan` with one controller per segment on `backend`, recording to `recorder`.
// Nine inputs, each a separate concern the caller owns; the executor's reshape into a
// tick-driven system with ports takes them apart.
#[allow(clippy::too_many_arguments)]
pub fn execute(
    cell: &Cell,
    graph: &Graph,
    plan: &Plan,
    controllers: &[SegmentController],
    sensors: &Sensors,
    backend: &mut dyn Backend,
    options: &ExecOptions,
    mut recorder: Option<&mut Recorder>,
    mut custom: Option<&mut CustomTasks<'_>>,
) -> crate::Result<RunReport> {
    options.validate()?;
    plan.validate()?;
    plan.fits(cell)?;
    if controllers.len() != plan.segments.len() {
        return Err(crate::Error::Invalid(format!(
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
            return Err(crate::Error::Invalid(format!(
                "controller {k} was compiled for another plan or graph: it runs `{}`, segment {k} is `{}`",
                ctrl.edge, seg.edge
            )));
        }
    }
    let model = &cell.model;
    let nv = model.nv();
    let dt = backend.dt();
    let channels = match recorder.as_deref_mut() {
        Some(r) => Some(ExecutorChannels::register(r)?),
        None => None,
    };
    // Foxglove's view of the run: the TF tree, the scene, the log, the sightings.
    let mut scene = match recorder.as_deref_mut() {
        Some(r) => Some(SceneChannels::register(r, cell, graph, plan, sensors)?),
        None => None,
    };
    let names: Vec<String> = model.q_names().to_vec();
    let v_names: Vec<String> = model.v_names();
    let vmax = model.velocity_limits();
    let (lower, upper) = (model.lower_limits(), model.upper_limits());
    let mut data = Data::new(model);
    let mut hqp = Hqp::new(nv);
    // Velocity coordinates the robots drive.
    let mut actuated = vec![false; nv];
    for r in &cell.robots {
        for &v in &r.v_indices {
            actuated[v] = true;
        }
    }
    let mut ref_data = Data::new(model);
    let mut plan_data = Data::new(model);
    let n_links = model.links().len();
    // Cameras fixed in the cell, at their calibrated (model) pose.
    let fixed: Vec<Option<Isometry3<f64>>> = {
        forward_kinematics(model, &mut data, &plan.at(cell, 0.0));
        sensors
            .cameras
            .iter()
            .map(|c| (!model.link_moves(c.link)).then(|| c.pose(data.pose(c.link))))
            .collect()
    };
    let rigid: Vec<(usize, Isometry3<f64>)> = (0..n_links).map(|l| model.rigid_root(l)).collect();
    let mut latest: Vec<Option<Sighting>> = vec![None; sensors.cameras.len().max(1) * n_links];
    let mut arrived = Vec::new();
    let mut report = RunReport {
        status: RunStatus::Completed,
        segments: Vec::new(),
        duration: 0.0,
        ticks: 0,
        sightings: 0,
        final_q: Vec::new(),
        events: Vec::new(),
    };
    let mut t = 0.0;
    let mut qd = DVector::zeros(nv);
    let mut prev_q: Option<DVector<f64>> = None;
    // Log times: Unix nanoseconds from the run's wall-clock start.
    let start_ns = recorder.as_deref().map_or(0, Recorder::start_ns);
    let ns = |t: f64| start_ns.saturating_add(crate::record::seconds_to_ns(t));
    // Finger coordinates closed on held objects: (coordinate, value), in the reference
    // from a gripper's close to its release.
    let mut fingers: Vec<(usize, f64)> = Vec::new();
    for (k, (seg, ctrl)) in plan.segments.iter().zip(controllers).enumerate() {
        let mut seg_start = t;
        // Fingers that have just closed on an object (or opened) are waited for, the
        // reference held at the segment's start, before the arm moves off: a gripper lifts
        // what it holds. At most FINGER_WAIT.
        let mut fingers_moving = !fingers.is_empty();
        let mut waited = 0.0;
        if let (Some(r), Some(c)) = (recorder.as_deref_mut(), &channels) {
            r.write(
                c.segment,
                ns(t),
                &SegmentEvent {
                    t,
                    index: k,
                    edge: &seg.edge,
                    event: SegmentPhase::Start,
                    reason: "",
                },
            )?;
        }
        if let (Some(r), Some(s)) = (recorder.as_deref_mut(), &scene) {
            let text = format!("segment {k} start: {}", seg.edge);
            s.log(r, t, LogLevel::Info, "segment", &text)?;
        }
        // Open the gripper before retreating from a grasp.
        let opened = gripper_event(cell, graph, ctrl, seg, backend, false, &mut fingers);
        if let Some(text) = opened {
            record_event(
                recorder.as_deref_mut(),
                &channels,
                &scene,
                &mut report.events,
                t,
                EventLevel::Info,
                text,
            )?;
        }
        let camera_tasks = ctrl
            .levels
            .iter()
            .flatten()
            .any(|task| task.measure == Measure::Camera);
        let mut below_since: Option<f64> = None;
        let mut filtered: std::collections::HashMap<String, DVector<f64>> = Default::default();
        let mut last_errors: Vec<(String, f64)> = Vec::new();
        // Camera-measured tasks that got a measurement in this segment.
        let mut measured_tasks: std::collections::HashSet<String> = Default::default();
        let mut unseen: Vec<UnseenBody> = Vec::new();
        let ended_by;
        loop {
            // Read the robot; a quiet or lost link stops it.
            let (stamp, q) = match backend.state() {
                Ok(s) => s,
                Err(e) => {
                    backend.stop();
                    report.status = RunStatus::Aborted {
                        segment: k,
                        reason: e.to_string(),
                    };
                    ended_by = "link lost".to_string();
                    break;
                }
            };
            if t - stamp > options.watchdog {
                backend.stop();
                report.status = RunStatus::Aborted {
                    segment: k,
                    reason: format!("watchdog: state {:.3} s old", t - stamp),
                };
                ended_by = "watchdog".to_string();
                break;
            }
            // The clock is read every 256 ticks: a few ns a tick.
            if report.ticks.is_multiple_of(256)
                && options
                    .deadline
                    .is_some_and(|d| std::time::Instant::now() >= d)
            {
                backend.stop();
                report.status = RunStatus::Aborted {
                    segment: k,
                    reason: "the run's time limit was reached".into(),
                };
                ended_by = "time limit".to_string();
                break;
            }
            arrived.clear();
            backend.sightings(&mut arrived);
            for s in &arrived {
                let slot = (s.link < n_links).then_some(s.camera * n_links + s.link);
                if let Some(l) = slot.and_then(|i| latest.get_mut(i)) {
                    *l = Some(*s);
                    report.sightings += 1;
                }
                // A body's pose in the camera frame (tag_a = tag_b: its first tag, one body).
                if let (Some(r), Some(c)) = (recorder.as_deref_mut(), &channels) {
                    let tr = s.pose.translation.vector;
                    let qt = s.pose.rotation.coords;
                    let camera = sensors
                        .cameras
                        .get(s.camera)
                        .map_or("", |c| c.name.as_str());
                    r.write(
                        c.camera,
                        ns(s.available),
                        &CameraMeasurement {
                            t: s.time,
                            camera,
                            tag_a: s.tag,
                            tag_b: s.tag,
                            position: [tr.x, tr.y, tr.z],
                            quaternion: [qt.x, qt.y, qt.z, qt.w],
                            residual_px: s.rms,
                        },
                    )?;
                }
            }
            if let (Some(r), Some(sc)) = (recorder.as_deref_mut(), scene.as_mut()) {
                sc.sightings(r, &arrived)?;
            }
            if fingers_moving {
                let off = fingers
                    .iter()
                    .any(|&(qi, v)| (q[qi] - v).abs() > FINGER_TOLERANCE);
                if off && waited < FINGER_WAIT {
                    // The segment starts later: its clock waits.
                    seg_start += dt;
                    waited += dt;
                } else {
                    fingers_moving = false;
                }
            }
            let tp = (seg.start() + (t - seg_start)).min(seg.end());
            let tn = (tp + dt).min(seg.end());
            let mut q_ref = plan.at_with(cell, &mut plan_data, tp);
            let mut q_next = plan.at_with(cell, &mut plan_data, tn);
            for &(qi, v) in &fingers {
                q_ref[qi] = v;
                q_next[qi] = v;
            }
            forward_kinematics(model, &mut data, &q);
            let mut levels: Vec<Level> = Vec::new();
            let mut hqp_levels: Vec<HqpLevel> = Vec::new();
            let mut errs: Vec<(String, Vec<f64>, f64)> = Vec::new();
            let mut converged = true;
            let mut custom_error: Option<String> = None;
            for level in &ctrl.levels {
                let mut parts: Vec<(Level, usize)> = Vec::new();
                for task in level {
                    if let TaskKind::JointLimits(c) = &task.kind {
                        // An inequality of its own: the QP keeps it, the null space skips it.
                        let j = task.jacobian(model, &mut data);
                        let lo = DVector::from_iterator(
                            c.len(),
                            c.iter().map(|&(qi, _)| (lower[qi] - q[qi]) * task.gain),
                        );
                        let hi = DVector::from_iterator(
                            c.len(),
                            c.iter().map(|&(qi, _)| (upper[qi] - q[qi]) * task.gain),
                        );
                        let margin = c
                            .iter()
                            .map(|&(qi, _)| (q[qi] - lower[qi]).min(upper[qi] - q[qi]))
                            .fold(f64::INFINITY, f64::min);
                        errs.push((task.name.clone(), vec![margin], margin));
                        hqp_levels.push(HqpLevel::inequality(j, lo, hi));
                        continue;
                    }
                    if let TaskKind::Custom { id, dim } = task.kind {
                        let mut eval =
                            |q: &DVector<f64>| -> Result<(DVector<f64>, DMatrix<f64>), String> {
                                let f = custom
                                    .as_deref_mut()
                                    .ok_or("a custom task needs its evaluator")?;
                                let (v, j) = f(id, q)?;
                                if v.len() != dim || j.shape() != (dim, nv) {
                                    return Err(format!("task `{}`: expected a value of {dim} and a {dim}×{nv} Jacobian, got {} and {}×{}", task.name, v.len(), j.nrows(), j.ncols()));
                                }
                                Ok((v, j))
                            };
                        let got = eval(&q)
                            .and_then(|(v, j)| Ok((v, j, eval(&q_ref)?.0, eval(&q_next)?.0)));
                        match got {
                            Ok((v, j, r0, r1)) => {
                                let e = &r0 - &v;
                                let target = &e * task.gain + (&r1 - &r0) / dt;
                                errs.push((
                                    task.name.clone(),
                                    e.iter().copied().collect(),
                                    e.norm(),
                                ));
                                parts.push((
                                    Level {
                                        jacobian: j,
                                        target,
                                    },
                                    0,
                                ));
                            }
                            Err(why) => custom_error = Some(why),
                        }
                        continue;
                    }
                    let current = match task.measure {
                        Measure::Model => Some(task.value(&data, &q)),
                        Measure::Camera => measured_relative(
                            &latest,
                            n_links,
                            &fixed,
                            &rigid,
                            task,
                            t,
                            options.max_age,
                        )
                        .map(|p| {
                            measured_tasks.insert(task.name.clone());
                            Value::Pose(p)
                        }),
                    };
                    let Some(current) = current else {
                        // Waiting for a measurement: not converged, level left out.
                        converged = false;
                        continue;
                    };
                    forward_kinematics(model, &mut ref_data, &q_ref);
                    let r0 = task.value(&ref_data, &q_ref);
                    forward_kinematics(model, &mut ref_data, &q_next);
                    let r1 = task.value(&ref_data, &q_next);
                    let (lvl, e) = task.level(model, &mut data, &current, &r0, &r1, dt);
                    let norm = match task.kind {
                        TaskKind::Pose(_) | TaskKind::Relative { .. } => e.rows(0, 3).norm(),
                        _ => e.norm(),
                    };
                    if task.measure == Measure::Camera {
                        // Convergence is judged on the error low-passed over the dwell
                        // time: single frames carry the camera's noise.
                        let a = (dt / options.dwell.max(dt)).min(1.0);
                        let f = filtered
                            .entry(task.name.clone())
                            .or_insert_with(|| e.clone());
                        if f.len() == e.len() {
                            *f = &*f * (1.0 - a) + &e * a;
                        }
                        if f.rows(0, 3.min(f.len())).norm() > options.threshold {
                            converged = false;
                        }
                    }
                    errs.push((task.name.clone(), e.iter().copied().collect(), norm));
                    parts.push((lvl, 0));
                }
                if !parts.is_empty() {
                    let mut l = stack(&parts, nv);
                    // Only robots move: objects and obstacles have no actuators.
                    for (c, _) in actuated.iter().enumerate().filter(|(_, a)| !**a) {
                        l.jacobian.column_mut(c).fill(0.0);
                    }
                    hqp_levels.push(HqpLevel::equality(&l));
                    levels.push(l);
                }
            }
            if let Some(why) = custom_error.take() {
                backend.stop();
                report.status = RunStatus::Aborted {
                    segment: k,
                    reason: why,
                };
                ended_by = "task failed".to_string();
                break;
            }
            last_errors = errs.iter().map(|(n, _, x)| (n.clone(), *x)).collect();
            // End of the segment: its time elapsed and, with camera tasks, converged.
            if tp >= seg.end() - 1e-12 {
                if !camera_tasks || !ctrl.converge {
                    ended_by = "time".to_string();
                    break;
                }
                if converged {
                    let since = *below_since.get_or_insert(t);
                    if t - since >= options.dwell - 1e-12 {
                        ended_by = "converged".to_string();
                        break;
                    }
                } else {
                    below_since = None;
                }
                if t - seg_start - (seg.end() - seg.start()) > options.settle {
                    backend.stop();
                    let mut reason = format!(
                        "segment {k} `{}` did not converge within {} s",
                        seg.edge, options.settle
                    );
                    let never = ctrl.levels.iter().flatten().filter(|task| {
                        task.measure == Measure::Camera && !measured_tasks.contains(&task.name)
                    });
                    for task in never {
                        let found = unseen_bodies(
                            model, sensors, &latest, n_links, &rigid, task, seg_start, backend,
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
                    report.status = match options.on_failure {
                        OnFailure::Abort => RunStatus::Aborted { segment: k, reason },
                        OnFailure::HandBack => RunStatus::HandedBack {
                            segment: k,
                            reason,
                            q: q.iter().copied().collect(),
                        },
                    };
                    ended_by = "not converged".to_string();
                    break;
                }
            }
            qd = match options.solver {
                Solver::NullSpace => {
                    let mut v = solve_nullspace(&levels, nv, options.damping);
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
                    let lo = DVector::from_fn(nv, |i, _| {
                        if !actuated[i] {
                            return 0.0;
                        }
                        let l = if vmax[i].is_finite() { -vmax[i] } else { -1e3 };
                        qpos_bound(model, i, &q, &lower, dt, l, true)
                    });
                    let hi = DVector::from_fn(nv, |i, _| {
                        if !actuated[i] {
                            return 0.0;
                        }
                        let u = if vmax[i].is_finite() { vmax[i] } else { 1e3 };
                        qpos_bound(model, i, &q, &upper, dt, u, false)
                    });
                    let solved = if options.solver == Solver::Qp {
                        hqp.solve(&hqp_levels, &lo, &hi)
                            .cloned()
                            .map_err(|e| e.to_string())
                    } else {
                        solve_cascade(&levels, &lo, &hi).map_err(|e| e.to_string())
                    };
                    match solved {
                        Ok(v) => v,
                        Err(why) => {
                            backend.stop();
                            report.status = RunStatus::Aborted {
                                segment: k,
                                reason: format!("stack solver: {why}"),
                            };
                            ended_by = "solver failed".to_string();
                            break;
                        }
                    }
                }
            };
            if let Err(e) = backend.command(&qd) {
                backend.stop();
                report.status = RunStatus::Aborted {
                    segment: k,
                    reason: e.to_string(),
                };
                ended_by = "command rejected".to_string();
                break;
            }
            if let (Some(r), Some(c)) = (recorder.as_deref_mut(), &channels) {
                let velocity: Vec<f64> = match &prev_q {
                    Some(p) => cell
                        .space
                        .difference(p, &q)
                        .iter()
                        .map(|x| x / dt)
                        .collect(),
                    None => vec![0.0; nv],
                };
                r.write(
                    c.joint_state,
                    ns(t),
                    &JointState {
                        t,
                        names: &names,
                        position: q.as_slice(),
                        velocity_names: &v_names,
                        velocity: &velocity,
                    },
                )?;
                if let Some(sc) = scene.as_mut().filter(|sc| sc.due(t)) {
                    sc.tick(r, t, &q)?;
                }
                r.write(
                    c.command,
                    ns(t),
                    &Command {
                        t,
                        velocity: qd.as_slice(),
                    },
                )?;
                let lv: Vec<TaskLevel<'_>> = errs
                    .iter()
                    .enumerate()
                    .map(|(i, (n, e, x))| TaskLevel {
                        level: i + 1,
                        task: n,
                        error: e,
                        norm: *x,
                    })
                    .collect();
                r.write(
                    c.task_error,
                    ns(t),
                    &TaskError {
                        t,
                        segment: k,
                        edge: &seg.edge,
                        levels: &lv,
                    },
                )?;
            }
            prev_q = Some(q);
            if let Err(e) = backend.step() {
                backend.stop();
                report.status = RunStatus::Aborted {
                    segment: k,
                    reason: e.to_string(),
                };
                ended_by = "link lost".to_string();
                break;
            }
            t += dt;
            report.ticks += 1;
        }
        // Close the gripper when the approach has arrived.
        let closed = gripper_event(cell, graph, ctrl, seg, backend, true, &mut fingers);
        if let Some(text) = closed {
            record_event(
                recorder.as_deref_mut(),
                &channels,
                &scene,
                &mut report.events,
                t,
                EventLevel::Info,
                text,
            )?;
        }
        let (from, to) = ctrl.states;
        let grasp_err = grasp_error(graph, to, backend).filter(|_| to != from);
        let kind = |s: usize| graph.states.get(s).map(|s| s.kind);
        let grasp_moment = grasp_err.as_ref().map(|_| match (kind(from), kind(to)) {
            (Some(StateKind::Preplace), Some(StateKind::Grasped)) => GraspMoment::Held,
            (Some(StateKind::Preplace), Some(StateKind::Intersec)) => GraspMoment::PutDown,
            _ => GraspMoment::Grasp,
        });
        let aborted = !matches!(report.status, RunStatus::Completed);
        if let (Some(r), Some(c)) = (recorder.as_deref_mut(), &channels) {
            let why = match &report.status {
                RunStatus::Completed => None,
                RunStatus::Aborted { reason, .. } => Some(format!("aborted: {reason}")),
                RunStatus::HandedBack { reason, .. } => {
                    Some(format!("handed back for replanning: {reason}"))
                }
            };
            if let Some(text) = &why {
                r.write(
                    c.event,
                    ns(t),
                    &Event {
                        t,
                        level: EventLevel::Error,
                        text,
                    },
                )?;
            }
            let phase = if aborted {
                SegmentPhase::Abort
            } else {
                SegmentPhase::End
            };
            if let Some(sc) = scene.as_mut() {
                sc.flush_paths(r, t)?;
                if let Some(text) = &why {
                    sc.log(r, t, LogLevel::Error, "run", text)?;
                }
                let (word, level) = if aborted {
                    ("abort", LogLevel::Error)
                } else {
                    ("end", LogLevel::Info)
                };
                let text = format!("segment {k} {word}: {} ({ended_by})", seg.edge);
                sc.log(r, t, level, "segment", &text)?;
            }
            r.write(
                c.segment,
                ns(t),
                &SegmentEvent {
                    t,
                    index: k,
                    edge: &seg.edge,
                    event: phase,
                    reason: &ended_by,
                },
            )?;
        }
        report.segments.push(SegmentResult {
            index: k,
            edge: seg.edge.clone(),
            controller: ctrl.describe(),
            start: seg_start,
            end: t,
            ended_by,
            errors: last_errors,
            grasp_error: grasp_err,
            grasp_moment,
            unseen,
        });
        if aborted {
            break;
        }
    }
    backend.stop();
    let _ = qd;
    report.duration = t;
    if let Ok((_, q)) = backend.state() {
        report.final_q = q.iter().copied().collect();
    }
    Ok(report)
}

/// An event: into the report's list, and to the recording when there is one.
fn record_event(
    recorder: Option<&mut Recorder>,
    channels: &Option<ExecutorChannels>,
    scene: &Option<SceneChannels<'_>>,
    events: &mut Vec<(f64, String)>,
    t: f64,
    level: EventLevel,
    text: String,
) -> crate::Result<()> {
    if let (Some(r), Some(c)) = (recorder, channels) {
        r.write(
            c.event,
            r.log_time(t),
            &Event {
                t,
                level,
                text: &text,
            },
        )?;
        if let Some(sc) = scene {
            let level = match level {
                EventLevel::Info => LogLevel::Info,
                EventLevel::Warn => LogLevel::Warning,
                EventLevel::Error => LogLevel::Error,
            };
            sc.log(r, t, level, "gripper", &text)?;
        }
    }
    events.push((t, text));
    Ok(())
}

/// A finger within this of its closed value (m or rad) has closed.
const FINGER_TOLERANCE: f64 = 1e-4;

/// The longest wait for fingers to close before a segment moves off (s).
const FINGER_WAIT: f64 = 1.0;

/// Close the grippers whose grasps the segment's end state holds and its start state does
/// not (at the end of an approach), or open those it lets go (at the start of a retreat).
/// By the states' grasps, not their kinds: on a handover or with a second object, one
/// gripper keeps holding while another approaches or retreats, and must not be touched.
/// Grasps of fixed handles (a tool in a hole) close nothing.
fn gripper_event(
    cell: &Cell,
    graph: &Graph,
    ctrl: &SegmentController,
    seg: &crate::plan::Segment,
    backend: &mut dyn Backend,
    close: bool,
    fingers: &mut Vec<(usize, f64)>,
) -> Option<String> {
    let (Some(from), Some(to)) = (
        graph.states.get(ctrl.states.0),
        graph.states.get(ctrl.states.1),
    ) else {
        return None;
    };
    let (before, after) = (from.grasps(), to.grasps());
    let (gained, kept) = if close {
        (&after, &before)
    } else {
        (&before, &after)
    };
    let mut texts = Vec::new();
    for &(gi, hi) in gained.iter().filter(|g| !kept.contains(g)) {
        let (Some(gripper), Some(handle)) = (graph.grippers.get(gi), graph.handles.get(hi)) else {
            continue;
        };
        if handle.fixed {
            continue;
        }
        let object = cell.object(&handle.object).ok();
        let oq = object.map(|o| o.q_index);
        backend.grasp(gripper.link, oq, close);
        // The fingers close on the object where the plan grasps it, and open again to the
        // plan's value (see the `fingers` module).
        let own = fingers::of_gripper(cell, gripper.link);
        fingers.retain(|(qi, _)| !own.contains(qi));
        if let (true, Some(o), Some(w)) = (close, object, seg.waypoints.last()) {
            let at = DVector::from_column_slice(w);
            fingers.extend(fingers::closed_on(cell, &own, o.link, &at));
        }
        texts.push(if close {
            format!("{} closes on {}", gripper.name, handle.name)
        } else {
            format!("{} opens, releasing {}", gripper.name, handle.name)
        });
    }
    (!texts.is_empty()).then(|| texts.join("; "))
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
        assert!(close(
            measured_relative(&latest, n, &fixed, &rigid, &task, 0.52, 0.1),
            &truth
        ));
        // Not when one camera moves (no calibrated pose), nor across exposures, nor stale.
        assert!(
            measured_relative(&latest, n, &[fixed[0], None], &rigid, &task, 0.52, 0.1).is_none()
        );
        assert!(measured_relative(&latest, n, &fixed, &rigid, &task, 0.7, 0.1).is_none());
        latest[n + 2] = Some(seen(1, 2, 0.5 + 1.0 / 30.0, 1, cams[1].inverse() * wb));
        assert!(measured_relative(&latest, n, &fixed, &rigid, &task, 0.55, 0.1).is_none());
        // One camera that sees both wins over the calibrated pair, even when it is off: its
        // (here 1 cm wrong) relative pose is what comes out.
        let off = pose(0.01, 0.0, 0.0, 0.0, 0.0, 0.0);
        latest[n + 2] = Some(seen(1, 2, 0.5, 1, cams[1].inverse() * wb));
        latest[1] = Some(seen(0, 1, 0.5, 1, cams[0].inverse() * wa));
        latest[n + 1] = Some(seen(1, 1, 0.5, 1, cams[1].inverse() * wa * off));
        assert!(close(
            measured_relative(&latest, n, &fixed, &rigid, &task, 0.52, 0.1),
            &(off.inverse() * truth)
        ));
    }
}
