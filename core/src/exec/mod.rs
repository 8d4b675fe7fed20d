//! Executing a plan: one controller per segment, switched by a finite-state machine at
//! segment ends (the rule of *Performing manufacturing tasks with a mobile manipulator*,
//! §III-B), on a [`Backend`]'s ports (the simulator here; a networked robot later). The
//! [`Executor`] is a system that a loop drives tick by tick; [`execute`] is that loop.
//!
//! The loop runs at a fixed rate. Each tick reads the robot's state, takes the camera
//! measurements that have arrived, builds every task's level against the plan's reference
//! at the segment's time, solves the stack in strict priority and sends the velocity. A
//! segment ends when its time has elapsed and its camera-measured tasks have stayed below
//! the threshold for the dwell time; if they do not within the settle time, the run stops
//! safely or hands back for replanning.

mod backend;
mod camera_space;
pub mod csm;
mod executor;
mod fingers;
mod gaiting;
mod relocalise;
mod replan;
pub mod rules;
pub mod sim;
mod sink;
pub mod vergence;

pub use backend::{
    Backend, BackendError, CameraImage, Cameras, GripCommand, GroundTruth, Robot, TagUnseen,
};
pub use executor::{Executor, Observation, Sink, Step, TickRecord};
pub use gaiting::{run_gait, GaitRun, GaitRunOptions, GaitSample, Hand, HandFinger};
pub use relocalise::{relocalise, Relocalisation};
pub use replan::{execute_replanning, Replan, Replanned};
pub use rules::{compile, Rules, SegmentController};
pub use sim::{Faults, Simulator};
pub use sink::RecordSink;

/// Evaluates the run's custom tasks (see [`crate::control::CustomTasks`]).
pub use crate::control::CustomTasks;

use crate::cell::Cell;
use crate::control::Damping;
use crate::graph::Graph;
use crate::plan::Plan;
use crate::record::Recorder;
use crate::vision::Sensors;

/// The configuration coordinates (indices in `q`) of the fingers of the gripper on
/// `link`: the robot's end-effector joints that move a part of the gripper.
pub fn gripper_fingers(cell: &Cell, link: usize) -> Vec<usize> {
    fingers::of_gripper(cell, link)
}

/// The fingers of the gripper on `link` closed on the object on `object_link` from `q`:
/// each moved toward its closed value together, stopped as one would touch the object
/// (what the executor's reference does; a simulator of a robot's gripper does the same).
/// `(coordinate in q, value)`.
pub fn close_fingers(
    cell: &Cell,
    link: usize,
    object_link: usize,
    q: &nalgebra::DVector<f64>,
) -> Vec<(usize, f64)> {
    fingers::closed_on(cell, &fingers::of_gripper(cell, link), object_link, q)
}

/// Set by [`request_stop`]: every run in the process stops at its next tick.
static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Ask every run of the process to stop at its next tick, the robot commanded to rest and
/// the stop logged as an operator abort (what a Ctrl-C handler calls). Runs started later
/// stop at once, until [`clear_stop`].
pub fn request_stop() {
    STOP.store(true, std::sync::atomic::Ordering::SeqCst);
}

/// Let runs go again after [`request_stop`].
pub fn clear_stop() {
    STOP.store(false, std::sync::atomic::Ordering::SeqCst);
}

/// Whether [`request_stop`] was called.
pub fn stop_requested() -> bool {
    STOP.load(std::sync::atomic::Ordering::Relaxed)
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
    /// A camera-measured task whose last measurement is older than this is left out, the
    /// levels below it (the posture) driving, until a camera sees its bodies again (s).
    pub stale: f64,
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
            stale: 10.0,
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
        EXEC_STALE.check("execute option `stale`", self.stale)?;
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
    /// When the grasp is of an object: how far the object really is from where the plan
    /// has it at the segment's end, `(object, position m, angle rad)` (ground truth). A
    /// slip in the gripper shows in `grasp_error`; whether the task still puts the object
    /// where it belongs shows here.
    pub object_error: Option<(String, f64, f64)>,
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
    /// For a handle on an object: the object's distance from where the plan has it (m);
    /// NaN for a handle on the environment or where the segment did not run.
    pub object_position: f64,
    /// The object's angle from where the plan has it (rad); NaN likewise.
    pub object_angle: f64,
    /// Whether the segment ran to its end (not aborted, not handed back, not left to run).
    /// `position` and `angle` are NaN where there is no ground truth or the segment did
    /// not run.
    pub reached: bool,
}

/// A grasp the plan reaches at the end of one of its segments.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PlannedGrasp {
    /// The segment.
    pub segment: usize,
    /// Its edge.
    pub edge: String,
    /// The handle.
    pub handle: String,
    /// Which moment of the grasp.
    pub moment: GraspMoment,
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
    /// Every grasp the plan reaches, run or not, in order. After hand-backs planned
    /// again ([`execute_replanning`]): the grasps reached before each, then the last
    /// plan's.
    pub grasps: Vec<PlannedGrasp>,
    /// Each hand-back planned again, in order (none for a run of one plan).
    pub replanned: Vec<Replanned>,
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

    /// Every grasp the plan reaches, with its segment, its edge, the moment, whether the
    /// run got there and the real error there (ground truth; NaN without one, or when the
    /// segment did not run): as many entries whatever the run's status.
    pub fn grasp_errors(&self) -> Vec<GraspError> {
        self.grasps
            .iter()
            .map(|g| {
                let run = self.segments.iter().find(|s| s.index == g.segment);
                let measured = run.and_then(|s| s.grasp_error.as_ref());
                let object = run.and_then(|s| s.object_error.as_ref());
                GraspError {
                    segment: g.segment,
                    edge: g.edge.clone(),
                    handle: g.handle.clone(),
                    moment: g.moment,
                    position: measured.map_or(f64::NAN, |m| m.1),
                    angle: measured.map_or(f64::NAN, |m| m.2),
                    object_position: object.map_or(f64::NAN, |m| m.1),
                    object_angle: object.map_or(f64::NAN, |m| m.2),
                    reached: run
                        .is_some_and(|s| matches!(s.ended_by.as_str(), "time" | "converged")),
                }
            })
            .collect()
    }
}

/// Run `plan` with one controller per segment on `backend`, recording to `recorder`: the
/// loop that drives an [`Executor`] at the backend's control period.
// Each input a separate concern the caller owns.
#[allow(clippy::too_many_arguments)]
pub fn execute(
    cell: &Cell,
    graph: &Graph,
    plan: &Plan,
    controllers: &[SegmentController],
    sensors: &Sensors,
    backend: &mut dyn Backend,
    options: &ExecOptions,
    recorder: Option<&mut Recorder>,
    custom: Option<&mut CustomTasks<'_>>,
) -> crate::Result<RunReport> {
    let run = Run {
        cell,
        graph,
        plan,
        controllers,
        sensors,
        options,
    };
    execute_numbered(&run, backend, recorder, custom, 0)
}

/// What one run of a plan is made of.
pub(crate) struct Run<'a> {
    pub cell: &'a Cell,
    pub graph: &'a Graph,
    pub plan: &'a Plan,
    pub controllers: &'a [SegmentController],
    pub sensors: &'a Sensors,
    pub options: &'a ExecOptions,
}

/// [`execute`], the recording numbering the segments from `first`.
pub(crate) fn execute_numbered(
    run: &Run<'_>,
    backend: &mut dyn Backend,
    recorder: Option<&mut Recorder>,
    custom: Option<&mut CustomTasks<'_>>,
    first: usize,
) -> crate::Result<RunReport> {
    let Run {
        cell,
        graph,
        plan,
        controllers,
        sensors,
        options,
    } = *run;
    let dt = backend.dt();
    let custom = custom.map(|c| Box::new(c) as Box<CustomTasks<'_>>);
    let mut ex = Executor::new(cell, graph, plan, controllers, sensors, options, dt, custom)?;
    ex.number_from(first);
    let measured = backend.measures_objects();
    let mut q = ex.belief().clone();
    // A backend's clock need not be at 0 (a run after a hand-back, a real robot): the run's
    // starts at its first reading, so that measurements stamped on it have their age.
    if let Ok(t0) = backend.read(&mut q) {
        ex.start_clock(t0);
    }
    let mut sink: Box<dyn Sink + '_> = match recorder {
        Some(r) => Box::new(RecordSink::new(
            r,
            cell,
            graph,
            plan,
            sensors,
            dt,
            ex.time(),
        )?),
        None => Box::new(()),
    };
    let (mut tags, mut cues, mut poses) = (Vec::new(), Vec::new(), Vec::new());
    let mut notices = Vec::new();
    loop {
        q.copy_from(ex.belief());
        let stamp = backend.read(&mut q);
        tags.clear();
        cues.clear();
        poses.clear();
        if let Some(c) = backend.cameras() {
            c.observe(&mut tags);
            c.observe_cues(&mut cues);
            c.observe_poses(&mut poses);
        }
        let obs = Observation {
            stamp,
            q: &q,
            objects_measured: measured,
            tags: &tags,
            cues: &cues,
            poses: &poses,
            truth: backend.ground_truth(),
        };
        match ex.tick(obs, sink.as_mut())? {
            Step::Move => {
                let sent = backend.command(ex.velocity());
                let accepted = sent.is_ok();
                ex.commanded(sent, sink.as_mut())?;
                backend.notices(&mut notices);
                for text in notices.drain(..) {
                    ex.warn(text, sink.as_mut())?;
                }
                if accepted {
                    ex.stepped(backend.step());
                }
            }
            Step::Stop => backend.stop(),
            Step::Grip => {
                let outcome = ex.grip_commands().iter().try_for_each(|c| backend.grip(c));
                ex.gripped(outcome, backend.ground_truth(), sink.as_mut())?;
            }
            Step::Done => break,
        }
    }
    backend.stop();
    q.copy_from(ex.belief());
    let last = backend.read(&mut q).is_ok();
    Ok(ex.finish(last.then_some((&q, measured))))
}
