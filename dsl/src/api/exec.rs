//! Execution as script values: rules and tasks, the simulator, runs.

use super::cell::CellRef;
use super::graph::GraphRef;
use super::plan::{check_keys, opt_num, PlanRef};
use super::values::{Config, Matrix, Pose};
use super::{number, numbers, script_error, whole, Fallible};
use crate::docs::Registry;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rhai::{Array, Dynamic, FnPtr, Map, NativeCallContext};
use std::cell::RefCell;
use std::rc::Rc;
use strata_core::cell::Cell;
use strata_core::exec::{
    compile, execute, ExecOptions, Faults, OnFailure, Rules, RunReport, RunStatus, Simulator,
    Solver,
};

/// Rules that compile a plan into segment controllers, with the script's own tasks:
/// closures (evaluated through the script) and tasks of the built-in kinds.
#[derive(Clone)]
pub struct RulesRef(
    pub(crate) Rc<Rules>,
    pub(crate) Rc<Vec<UserTask>>,
    pub(crate) Rc<Vec<UserTask>>,
);

/// What a script-declared task computes.
#[derive(Clone)]
enum UserKind {
    /// `|q| #{ value, jacobian }`.
    Closure(FnPtr),
    /// The world pose of a frame on a link (full cell link name).
    Pose(String, Isometry3<f64>),
    /// The world position of a frame's origin.
    Position(String, Isometry3<f64>),
    /// The world orientation of a frame.
    Orientation(String, Isometry3<f64>),
    /// Frame b in frame a, from the model or measured by the cameras.
    Relative(String, Isometry3<f64>, String, Isometry3<f64>, bool),
    /// A point on a camera frame's optical axis.
    Gaze(String, Isometry3<f64>, String, Isometry3<f64>),
}

/// A task whose value and Jacobian a script closure computes: `|q| #{ value, jacobian }`.
#[derive(Clone)]
pub struct UserTask {
    name: String,
    dim: usize,
    gain: f64,
    kind: UserKind,
}

impl UserTask {
    /// The engine task of a built-in kind, its links resolved in `cell`.
    fn resolve(&self, cell: &Cell) -> Fallible<Option<strata_core::control::task::Task>> {
        use strata_core::control::task::{Measure, Task, TaskKind};
        use strata_core::model::Anchor;
        let anchor = |l: &str, f: &Isometry3<f64>| -> Fallible<Anchor> {
            Ok(Anchor {
                link: cell
                    .model
                    .link_id(l)
                    .map_err(|e| script_error(format!("task `{}`: {e}", self.name)))?,
                offset: *f,
            })
        };
        let (kind, measure) = match &self.kind {
            UserKind::Closure(_) => return Ok(None),
            UserKind::Pose(l, f) => (TaskKind::Pose(anchor(l, f)?), Measure::Model),
            UserKind::Position(l, f) => (TaskKind::Position(anchor(l, f)?), Measure::Model),
            UserKind::Orientation(l, f) => (TaskKind::Orientation(anchor(l, f)?), Measure::Model),
            UserKind::Relative(la, fa, lb, fb, cam) => (
                TaskKind::Relative {
                    a: anchor(la, fa)?,
                    b: anchor(lb, fb)?,
                    measured: None,
                },
                if *cam {
                    Measure::Camera
                } else {
                    Measure::Model
                },
            ),
            UserKind::Gaze(lc, fc, lp, fp) => (
                TaskKind::Gaze {
                    camera: anchor(lc, fc)?,
                    point: anchor(lp, fp)?,
                },
                Measure::Model,
            ),
        };
        Ok(Some(Task {
            name: self.name.clone(),
            kind,
            gain: self.gain,
            measure,
        }))
    }
}

/// A simulator description: faults and rate.
#[derive(Clone)]
pub struct SimRef {
    faults: Faults,
    rate: f64,
    joint_offsets: Vec<(String, f64)>,
    origin_errors: Vec<(String, Isometry3<f64>)>,
}

impl SimRef {
    /// A simulator of `cell` seen by `sensors`, from `q0`, with these faults and rate.
    pub(crate) fn simulator(
        &self,
        cell: &Cell,
        sensors: &strata_core::vision::Sensors,
        q0: &nalgebra::DVector<f64>,
    ) -> Fallible<Simulator> {
        Simulator::new(
            cell,
            sensors.clone(),
            self.faults_on(cell)?,
            q0,
            1.0 / self.rate,
        )
        .map_err(script_error)
    }

    /// Its faults, with the encoder offsets and joint-origin errors resolved on `cell`.
    fn faults_on(&self, cell: &Cell) -> Fallible<Faults> {
        let mut faults = self.faults.clone();
        for (name, off) in &self.joint_offsets {
            faults
                .offset_encoder(&cell.model, name, *off)
                .map_err(script_error)?;
        }
        for (name, pose) in &self.origin_errors {
            faults
                .misplace_joint(&cell.model, name, *pose)
                .map_err(script_error)?;
        }
        Ok(faults)
    }
}

/// What a relocalisation measured, as a script value.
#[derive(Clone)]
pub struct RelocalisationRef(pub(crate) Rc<strata_core::exec::Relocalisation>);

/// `cell.relocalise(plan, sim, options)`: hold the robot still at the plan's start on the
/// simulator and measure where its base really is.
fn relocalise(c: &CellRef, p: &PlanRef, s: &SimRef, m: &Map) -> Fallible<RelocalisationRef> {
    check_keys(m, "relocalise", &["duration", "at"])?;
    let duration = opt_num(m, "duration", 1.0)?;
    let at = opt_num(m, "at", 0.0)?;
    if !(0.0..=p.plan.duration()).contains(&at) {
        return Err(script_error(format!(
            "relocalise: `at` {at} s is not in the plan (0 to {:.3} s)",
            p.plan.duration()
        )));
    }
    let cell = &p.cell;
    let sensors = super::sensors::sensors(c, cell)?;
    let q0 = p.plan.at(cell, at);
    let mut sim = Simulator::new(cell, sensors.clone(), s.faults_on(cell)?, &q0, 1.0 / s.rate)
        .map_err(script_error)?;
    let mut r = strata_core::exec::relocalise(cell, &sensors, &mut sim, &q0, duration)
        .map_err(script_error)?;
    // Measured on the plan's cell, which may itself be relocalised: kept as the whole
    // correction from the cell as declared, whatever problem it is applied to.
    r.correction *= cell.localisation;
    Ok(RelocalisationRef(Rc::new(r)))
}

/// The outcome of a run.
#[derive(Clone)]
pub struct RunRef {
    /// The report.
    pub report: Rc<RunReport>,
    /// The recording written, if any.
    pub record: Option<String>,
    /// The Rerun recording written, if any.
    pub rerun: Option<String>,
    names: Rc<Vec<String>>,
}

fn rules(m: &Map) -> Fallible<RulesRef> {
    check_keys(
        m,
        "rules",
        &[
            "servo",
            "servo_gain",
            "posture_gain",
            "system_gain",
            "overrides",
            "tasks",
            "joint_limits",
            "limits_gain",
            "whole_body",
            "camera_space",
        ],
    )?;
    let mut tasks: Vec<UserTask> = Vec::new();
    if let Some(t) = m.get("tasks") {
        let a = t.read_lock::<Array>().ok_or_else(|| {
            script_error("tasks: expected an array of tasks made with `task(...)`")
        })?;
        for (k, x) in a.iter().enumerate() {
            let u = x.clone().try_cast::<UserTask>().ok_or_else(|| {
                script_error(format!(
                    "tasks[{k}]: expected a task made with `task(...)`, got {}",
                    x.type_name()
                ))
            })?;
            if tasks.iter().any(|o| o.name == u.name)
                || strata_core::exec::rules::BUILT_IN_TASKS.contains(&u.name.as_str())
            {
                return Err(script_error(format!(
                    "tasks[{k}]: the name `{}` is taken (built-in tasks: {})",
                    u.name,
                    strata_core::exec::rules::BUILT_IN_TASKS.join(", ")
                )));
            }
            tasks.push(u);
        }
    }
    let (closures, builtins): (Vec<UserTask>, Vec<UserTask>) = tasks
        .into_iter()
        .partition(|t| matches!(t.kind, UserKind::Closure(_)));
    let d = Rules::default();
    let servo = match m.get("servo") {
        Some(v) => v
            .as_bool()
            .map_err(|t| script_error(format!("servo: expected true or false, got {t}")))?,
        None => d.servo,
    };
    let mut overrides = Vec::new();
    if let Some(o) = m.get("overrides") {
        let o = o.read_lock::<Map>().ok_or_else(|| {
            script_error("overrides: expected a map of edge or state name to level names")
        })?;
        for (k, v) in o.iter() {
            let a = v.read_lock::<Array>().ok_or_else(|| {
                script_error(format!("overrides `{k}`: expected an array of level names"))
            })?;
            let names = a
                .iter()
                .map(|x| {
                    x.clone().into_string().map_err(|t| {
                        script_error(format!("overrides `{k}`: expected level names, got {t}"))
                    })
                })
                .collect::<Fallible<Vec<String>>>()?;
            overrides.push((k.to_string(), names));
        }
    }
    let gain = |k: &str, dv: f64| -> Fallible<f64> {
        let g = opt_num(m, k, dv)?;
        if !(g > 0.0 && g.is_finite()) {
            return Err(script_error(format!("{k} must be positive, got {g}")));
        }
        Ok(g)
    };
    Ok(RulesRef(
        Rc::new(Rules {
            joint_limits: match m.get("joint_limits") {
                Some(v) => v.as_bool().map_err(|t| {
                    script_error(format!("joint_limits: expected true or false, got {t}"))
                })?,
                None => d.joint_limits,
            },
            whole_body: match m.get("whole_body") {
                Some(v) => v.as_bool().map_err(|t| {
                    script_error(format!("whole_body: expected true or false, got {t}"))
                })?,
                None => d.whole_body,
            },
            camera_space: match m.get("camera_space") {
                Some(v) => v.as_bool().map_err(|t| {
                    script_error(format!("camera_space: expected true or false, got {t}"))
                })?,
                None => d.camera_space,
            },
            limits_gain: gain("limits_gain", d.limits_gain)?,
            system_gain: gain("system_gain", d.system_gain)?,
            servo_gain: gain("servo_gain", d.servo_gain)?,
            posture_gain: gain("posture_gain", d.posture_gain)?,
            servo,
            overrides,
            named: Vec::new(),
            custom: closures
                .iter()
                .map(|t| (t.name.clone(), t.dim, t.gain))
                .collect(),
        }),
        Rc::new(closures),
        Rc::new(builtins),
    ))
}

fn user_task(name: &str, dim: i64, gain: Dynamic, f: FnPtr) -> Fallible<UserTask> {
    if !(1..=64).contains(&dim) {
        return Err(script_error(format!(
            "task `{name}`: dimension must be 1..64, got {dim}"
        )));
    }
    let gain = number(&gain, "gain")?;
    if !(gain > 0.0 && gain.is_finite()) {
        return Err(script_error(format!(
            "task `{name}`: gain must be positive, got {gain}"
        )));
    }
    Ok(UserTask {
        name: name.into(),
        dim: dim as usize,
        gain,
        kind: UserKind::Closure(f),
    })
}

fn builtin_task(name: &str, gain: &Dynamic, dim: usize, kind: UserKind) -> Fallible<UserTask> {
    let gain = number(gain, "gain")?;
    if !(gain > 0.0 && gain.is_finite()) {
        return Err(script_error(format!(
            "task `{name}`: gain must be positive, got {gain}"
        )));
    }
    Ok(UserTask {
        name: name.into(),
        dim,
        gain,
        kind,
    })
}

type Eval = Result<(nalgebra::DVector<f64>, nalgebra::DMatrix<f64>), String>;

/// Call a user task's closure at `q` and read back `#{ value, jacobian }`.
fn eval_user(
    ctx: &NativeCallContext,
    t: &UserTask,
    q: &nalgebra::DVector<f64>,
    names: &Rc<Vec<String>>,
) -> Eval {
    let cfg = Config {
        q: q.clone(),
        names: names.clone(),
    };
    let out: Dynamic = match &t.kind {
        UserKind::Closure(f) => f,
        _ => return Err(format!("task `{}` is not a closure", t.name)),
    }
    .call_within_context(ctx, (cfg,))
    .map_err(|e| format!("task `{}`: {e}", t.name))?;
    let shape = || {
        format!(
            "task `{}`: the closure must return #{{ value: [...], jacobian: Matrix or rows }}",
            t.name
        )
    };
    let m = out.read_lock::<Map>().ok_or_else(shape)?;
    let value = match m
        .get("value")
        .and_then(|v| v.read_lock::<Array>().map(|a| numbers(&a, "value")))
    {
        Some(Ok(v)) => v,
        Some(Err(e)) => return Err(format!("task `{}`: {e}", t.name)),
        None => return Err(shape()),
    };
    let jac = match m.get("jacobian") {
        Some(j) => {
            if let Some(mx) = j.read_lock::<Matrix>() {
                mx.0.clone()
            } else if let Some(rows) = j.read_lock::<Array>() {
                let mut out = Vec::new();
                for r in rows.iter() {
                    let a = r.read_lock::<Array>().ok_or_else(shape)?;
                    out.push(
                        numbers(&a, "jacobian").map_err(|e| format!("task `{}`: {e}", t.name))?,
                    );
                }
                let c = out.first().map_or(0, Vec::len);
                if out.iter().any(|r| r.len() != c) {
                    return Err(format!(
                        "task `{}`: jacobian rows of different lengths",
                        t.name
                    ));
                }
                nalgebra::DMatrix::from_fn(out.len(), c, |i, k| out[i][k])
            } else {
                return Err(shape());
            }
        }
        None => return Err(shape()),
    };
    Ok((nalgebra::DVector::from_vec(value), jac))
}

fn sim(m: &Map) -> Fallible<SimRef> {
    check_keys(
        m,
        "sim",
        &[
            "base_error",
            "slip",
            "contact_slip",
            "camera_noise_px",
            "latency",
            "camera_rate",
            "drop_rate",
            "joint_offsets",
            "origin_errors",
            "link_lost_at",
            "occlusion",
            "seed",
            "rate",
        ],
    )?;
    let d = Faults::default();
    let arr = |k: &str, n: usize| -> Fallible<Option<Vec<f64>>> {
        match m.get(k) {
            Some(v) => {
                let a = v.read_lock::<Array>().ok_or_else(|| {
                    script_error(format!("{k}: expected an array of {n} numbers"))
                })?;
                let x = numbers(&a, k)?;
                if x.len() != n {
                    return Err(script_error(format!(
                        "{k}: expected {n} numbers, got {}",
                        x.len()
                    )));
                }
                Ok(Some(x))
            }
            None => Ok(None),
        }
    };
    let base_error = arr("base_error", 3)?
        .map(|v| [v[0], v[1], v[2]])
        .unwrap_or(d.base_error);
    let slip = arr("slip", 6)?
        .map(|v| [v[0], v[1], v[2], v[3], v[4], v[5]])
        .unwrap_or(d.slip);
    let mut joint_offsets = Vec::new();
    if let Some(o) = m.get("joint_offsets") {
        let o = o.read_lock::<Map>().ok_or_else(|| {
            script_error("joint_offsets: expected a map of coordinate name to offset")
        })?;
        for (k, v) in o.iter() {
            joint_offsets.push((k.to_string(), number(v, &format!("joint_offsets.{k}"))?));
        }
    }
    let mut origin_errors = Vec::new();
    if let Some(o) = m.get("origin_errors") {
        let o = o
            .read_lock::<Map>()
            .ok_or_else(|| script_error("origin_errors: expected a map of joint name to Pose"))?;
        for (k, v) in o.iter() {
            let p = v
                .clone()
                .try_cast::<Pose>()
                .ok_or_else(|| script_error(format!("origin_errors.{k}: expected a Pose")))?;
            origin_errors.push((k.to_string(), p.0));
        }
    }
    use strata_core::bounds;
    let seed = match m.get("seed") {
        Some(v) => whole(v, "sim option `seed`", bounds::SEED)?,
        None => d.seed,
    };
    let rate = bounds::SIM_RATE
        .check("sim option `rate`", opt_num(m, "rate", 1000.0)?)
        .map_err(script_error)?;
    let link_lost_at = match m.get("link_lost_at") {
        Some(v) => Some(number(v, "link_lost_at")?),
        None => None,
    };
    for (name, v) in &joint_offsets {
        bounds::SIM_JOINT_OFFSET
            .check(&format!("sim `joint_offsets` of `{name}`"), *v)
            .map_err(script_error)?;
    }
    for (name, p) in &origin_errors {
        for (i, &v) in p.translation.vector.iter().enumerate() {
            bounds::SIM_ORIGIN_ERROR
                .check(
                    &format!("sim `origin_errors` of `{name}`, translation[{i}]"),
                    v,
                )
                .map_err(script_error)?;
        }
    }
    let faults = Faults {
        base_error,
        joint_offsets: Vec::new(),
        origin_errors: Vec::new(),
        slip,
        contact_slip: opt_num(m, "contact_slip", d.contact_slip)?,
        camera_noise_px: opt_num(m, "camera_noise_px", d.camera_noise_px)?,
        camera_latency: opt_num(m, "latency", d.camera_latency)?,
        camera_rate: opt_num(m, "camera_rate", d.camera_rate)?,
        drop_rate: opt_num(m, "drop_rate", d.drop_rate)?,
        link_lost_at,
        occlusion: match m.get("occlusion") {
            Some(v) => v
                .as_bool()
                .map_err(|t| script_error(format!("occlusion: expected true or false, got {t}")))?,
            None => d.occlusion,
        },
        seed,
    };
    // Every fault in its range, checked here so the error points at `sim(...)`.
    faults.validate().map_err(script_error)?;
    Ok(SimRef {
        faults,
        rate,
        joint_offsets,
        origin_errors,
    })
}

/// `relocalise: #{ problem, at, duration, seed, timeout }` of `cell.execute`.
struct Replan {
    goal: Rc<super::plan::Goal>,
    at: f64,
    duration: f64,
    solve: strata_core::plan::SolveOptions,
}

fn replan_option(m: &Map, plan: &strata_core::plan::Plan) -> Fallible<Option<Replan>> {
    let Some(v) = m.get("relocalise") else {
        return Ok(None);
    };
    let r = v.read_lock::<Map>().ok_or_else(|| {
        script_error("relocalise: expected #{ problem, at, duration, seed, timeout }")
    })?;
    check_keys(
        &r,
        "relocalise",
        &["problem", "at", "duration", "seed", "timeout"],
    )?;
    let problem = r
        .get("problem")
        .and_then(|p| p.clone().try_cast::<super::plan::ProblemRef>())
        .ok_or_else(|| {
            script_error(
                "relocalise: `problem` must be the Problem to plan again on the cell as measured",
            )
        })?;
    let at = opt_num(&r, "at", 0.0)?;
    if !(0.0..=plan.duration()).contains(&at) {
        return Err(script_error(format!(
            "relocalise: `at` {at} s is not in the plan (0 to {:.3} s)",
            plan.duration()
        )));
    }
    let (duration, solve) = hold_and_solve(&r, "relocalise")?;
    Ok(Some(Replan {
        goal: problem.problem.clone(),
        at,
        duration,
        solve,
    }))
}

/// The time held still to relocalise (`duration`, default 1 s) and the options of the
/// new plans (`seed`, `timeout`) of a `relocalise` or `replan` option.
fn hold_and_solve(r: &Map, what: &str) -> Fallible<(f64, strata_core::plan::SolveOptions)> {
    let hold = strata_core::bounds::RELOCALISE_TIME
        .check(&format!("{what} `duration`"), opt_num(r, "duration", 1.0)?)
        .map_err(script_error)?;
    let mut solve = Map::new();
    for k in ["seed", "timeout"] {
        if let Some(v) = r.get(k) {
            solve.insert(k.into(), v.clone());
        }
    }
    Ok((hold, super::plan::options(&solve)?))
}

/// `replan: #{ problem, retries, duration, seed, timeout }` of `cell.execute`.
struct Retry {
    goal: Rc<super::plan::Goal>,
    retries: usize,
    hold: f64,
    solve: strata_core::plan::SolveOptions,
}

fn retry_option(m: &Map, relocalise: Option<&Replan>) -> Fallible<Option<Retry>> {
    let Some(v) = m.get("replan") else {
        return Ok(None);
    };
    let what = "replan: expected #{ problem, retries, duration, seed, timeout }";
    let r = v.read_lock::<Map>().ok_or_else(|| script_error(what))?;
    check_keys(
        &r,
        "replan",
        &["problem", "retries", "duration", "seed", "timeout"],
    )?;
    let goal = match r.get("problem") {
        Some(p) => p
            .clone()
            .try_cast::<super::plan::ProblemRef>()
            .map(|p| p.problem.clone())
            .ok_or_else(|| script_error("replan: `problem` must be the Problem the plan was made for: what is left of it is planned again"))?,
        None => relocalise.map(|rp| rp.goal.clone()).ok_or_else(|| {
            script_error("replan: give `problem`, the Problem the plan was made for (or a `relocalise` option that names it)")
        })?,
    };
    if let Some(Ok(f)) = m.get("on_failure").map(|v| v.clone().into_string()) {
        if f != "hand_back" {
            return Err(script_error(format!(
                "replan plans again when a segment hands back: `on_failure` must be \"hand_back\" (the default with `replan`), not {f:?}"
            )));
        }
    }
    let retries = match r.get("retries") {
        Some(v) => super::whole(v, "replan `retries`", strata_core::bounds::REPLAN_RETRIES)?,
        None => 2,
    } as usize;
    let (hold, solve) = hold_and_solve(&r, "replan")?;
    Ok(Some(Retry {
        goal,
        retries,
        hold,
        solve,
    }))
}

/// What [`prepare_run`] takes of a [`Replan`], shareable between a sweep's threads.
struct Remake<'a> {
    goal: &'a super::plan::Goal,
    at: f64,
    duration: f64,
    solve: &'a strata_core::plan::SolveOptions,
}

/// One run relocalised and replanned: the robot held still at the plan's configuration at
/// `at` on a simulator with `faults`, the cell corrected by what its cameras measured, the
/// goal planned again on it, its controllers compiled.
#[allow(clippy::too_many_arguments)] // what a run is made of
fn prepare_run(
    cell: &Cell,
    graph: &strata_core::graph::Graph,
    plan: &strata_core::plan::Plan,
    rules: &Rules,
    sensors: &strata_core::vision::Sensors,
    faults: &Faults,
    dt: f64,
    rp: &Remake<'_>,
) -> strata_core::Result<strata_core::sweep::Prepared> {
    let q_at = plan.at(cell, rp.at);
    let mut sim = Simulator::new(cell, sensors.clone(), faults.clone(), &q_at, dt)?;
    let r = strata_core::exec::relocalise(cell, sensors, &mut sim, &q_at, rp.duration)?;
    let measured = cell.relocalised(&r.correction)?;
    let plan = rp.goal.solve(&measured, rp.solve).map_err(|e| {
        strata_core::Error::Invalid(format!("planning again after the relocalisation: {e}"))
    })?;
    let controllers = compile(&measured, graph, &plan, rules)?;
    Ok(strata_core::sweep::Prepared {
        cell: measured,
        plan,
        controllers,
    })
}

/// Files a run records to, as the script names them (inside its folders).
pub(super) struct RecordFiles {
    mcap: Option<String>,
    rrd: Option<String>,
}

fn exec_options(m: &Map) -> Fallible<(ExecOptions, RecordFiles)> {
    check_keys(
        m,
        "execute",
        &[
            "threshold",
            "dwell",
            "settle",
            "solver",
            "on_failure",
            "record",
            "rerun",
            "watchdog",
            "stale",
            "relocalise",
            "replan",
        ],
    )?;
    let d = ExecOptions::default();
    let solver = match m.get("solver").map(|v| v.clone().into_string()) {
        None => d.solver,
        Some(Ok(s)) if s == "nullspace" => Solver::NullSpace,
        Some(Ok(s)) if s == "qp" => Solver::Qp,
        Some(Ok(s)) if s == "clarabel" => Solver::Cascade,
        Some(other) => {
            return Err(script_error(format!(
                "solver: expected \"nullspace\" or \"qp\", got {other:?}"
            )))
        }
    };
    let on_failure = match m.get("on_failure").map(|v| v.clone().into_string()) {
        None => d.on_failure,
        Some(Ok(s)) if s == "abort" => OnFailure::Abort,
        Some(Ok(s)) if s == "hand_back" => OnFailure::HandBack,
        Some(other) => {
            return Err(script_error(format!(
                "on_failure: expected \"abort\" or \"hand_back\", got {other:?}"
            )))
        }
    };
    let record = record_files(m)?;
    let options = ExecOptions {
        threshold: opt_num(m, "threshold", d.threshold)?,
        dwell: opt_num(m, "dwell", d.dwell)?,
        settle: opt_num(m, "settle", d.settle)?,
        watchdog: opt_num(m, "watchdog", d.watchdog)?,
        stale: opt_num(m, "stale", d.stale)?,
        solver,
        on_failure,
        ..d
    };
    // Finite and bounded, so that a run ends: checked before anything runs.
    options.validate().map_err(script_error)?;
    Ok((options, record))
}

/// Where a run records: the MCAP file asked by the script (inside its folders) or by
/// `strata run --record` for every run, numbered from the second on (`run.mcap`,
/// `run-2.mcap`, ...); the same of the Rerun file; and, for a Rerun file without an MCAP
/// one, the scratch MCAP it is written from (in the first place, removed when dropped).
pub(super) fn recording_paths(
    shared: &Rc<RefCell<super::Shared>>,
    record: &RecordFiles,
) -> Fallible<(
    Option<std::path::PathBuf>,
    Option<std::path::PathBuf>,
    Option<Scratch>,
)> {
    let numbered = strata_core::record::numbered_path;
    let (path, rrd) = {
        let mut sh = shared.borrow_mut();
        // Each kind from the script's option, else from the command line's for every run.
        let cli_mcap = record.mcap.is_none() && sh.record.is_some();
        let cli_rrd = record.rrd.is_none() && sh.rerun.is_some();
        if cli_mcap || cli_rrd {
            sh.runs += 1;
        }
        let run = sh.runs;
        let mcap = match &record.mcap {
            Some(file) => Some(sh.files.writable(file).map_err(script_error)?),
            None => sh.record.as_deref().map(|p| numbered(p, run)),
        };
        let rrd = match &record.rrd {
            Some(file) => Some(sh.files.writable(file).map_err(script_error)?),
            None => sh.rerun.as_deref().map(|p| numbered(p, run)),
        };
        (mcap, rrd)
    };
    // A Rerun recording is written from the MCAP one: without one asked for, a scratch
    // file beside the `.rrd` (named so as not to meet a user's file), removed when the run
    // ends however it ends.
    let scratch = (path.is_none() && rrd.is_some())
        .then(|| {
            rrd.as_ref().map(|r| {
                std::path::PathBuf::from(format!(
                    "{}.{}.scratch.mcap",
                    r.display(),
                    std::process::id()
                ))
            })
        })
        .flatten()
        .map(Scratch);
    let path = path.or_else(|| scratch.as_ref().map(|s| s.0.clone()));
    Ok((path, rrd, scratch))
}

/// The files a run's options `record` and `rerun` name.
pub(super) fn record_files(m: &Map) -> Fallible<RecordFiles> {
    let file = |key: &str| -> Fallible<Option<String>> {
        m.get(key)
            .map(|v| {
                v.clone()
                    .into_string()
                    .map_err(|t| script_error(format!("{key}: expected a file name, got {t}")))
            })
            .transpose()
    };
    let record = RecordFiles {
        mcap: file("record")?,
        rrd: file("rerun")?,
    };
    if record.rrd.is_some() && !cfg!(feature = "rerun") {
        return Err(script_error(NO_RERUN));
    }
    Ok(record)
}

/// Why a build without the `rerun` feature cannot write `.rrd` files.
pub const NO_RERUN: &str = "this build of strata has no Rerun writer (build it with `cargo build --release --features rerun`); record to MCAP with `record` / `--record` and open that in Foxglove or any MCAP reader";

/// A scratch recording, removed when dropped (the run ended, or failed half-way).
pub(super) struct Scratch(std::path::PathBuf);

impl Scratch {
    /// The scratch file.
    pub(super) fn path(&self) -> &std::path::PathBuf {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        // The file is ours; failing to remove it loses nothing.
        let _ = std::fs::remove_file(&self.0);
    }
}

/// What `cell.execute` runs: a plan, and the graph it runs on when given.
struct Job<'a> {
    plan: &'a PlanRef,
    graph: Option<&'a GraphRef>,
}

/// What `cell.execute` runs on.
#[derive(Clone, Copy)]
pub(crate) enum Target<'a> {
    /// The built-in simulator.
    Sim(&'a SimRef),
    /// A robot over ROS 2.
    Ros2(&'a strata_ros2::Ros2Options),
}

/// What a script error says when `strata sim-node` has served its simulator: the script
/// ends there, and the command line reports what was served.
pub const SIM_NODE_SERVED: &str = "the simulator node has served this cell; the script ends here";

fn run(
    ctx: &NativeCallContext,
    c: &CellRef,
    job: Job<'_>,
    r: &RulesRef,
    target: Target<'_>,
    m: &Map,
) -> Fallible<RunRef> {
    let (mut options, record) = exec_options(m)?;
    // `strata run --backend ros2`: the script's simulators are the robot.
    let (on_robot, sim_node) = {
        let sh = job.plan.shared.borrow();
        (sh.backend.clone(), sh.sim_node.clone())
    };
    let target = match (target, &on_robot) {
        (Target::Sim(_), Some(o)) => Target::Ros2(o),
        (t, _) => t,
    };
    if let (Target::Sim(s), Some(node)) = (target, &sim_node) {
        return serve(c, job.plan, s, node);
    }
    let p = job.plan;
    if p.plan.segments.iter().any(|s| s.flow.is_some()) {
        return Err(script_error(
            "this plan is a gait (its segments are flows of a stratified system, not edges of a graph): run it with `cell.gaiting(hand, q, sim, options)`",
        ));
    }
    if let Some(left) = p.shared.borrow().remaining()? {
        options.deadline =
            Some(std::time::Instant::now() + std::time::Duration::from_secs_f64(left));
    }
    let graph = match job.graph {
        Some(g) => {
            p.plan.check_graph(g.graph()).map_err(script_error)?;
            Rc::new(g.graph().clone())
        }
        None => p.graph.clone().ok_or_else(|| {
            script_error(
                "this plan was loaded on a cell that has no graph (no gripper or handle declared when it was loaded): give the graph it was made on, `cell.execute(plan, graph, rules, sim)`",
            )
        })?,
    };
    let cell: &Cell = &p.cell;
    let sensors = super::sensors::sensors(c, cell)?;
    let faults = match target {
        Target::Sim(s) => s.faults_on(cell)?,
        Target::Ros2(_) => Faults::default(),
    };
    let mut rules = (*r.0).clone();
    for t in r.2.iter() {
        if let Some(task) = t.resolve(cell)? {
            rules.named.push(task);
        }
    }
    let controllers = compile(cell, &graph, &p.plan, &rules).map_err(script_error)?;
    let dt = match target {
        Target::Sim(s) => 1.0 / s.rate,
        Target::Ros2(o) => {
            for key in ["relocalise", "replan"] {
                if m.contains_key(key) {
                    return Err(script_error(format!(
                        "execute option `{key}` needs a simulator (it measures and plans again on one): not on a ROS 2 robot"
                    )));
                }
            }
            if p.shared.borrow().sweep.is_some() {
                return Err(script_error(
                    "`strata sweep` draws the simulator's faults: it does not run on a ROS 2 robot",
                ));
            }
            // The watchdog: `deadline` periods without a state, unless the script says.
            if !m.contains_key("watchdog") {
                options.watchdog = o.deadline / o.rate;
            }
            o.dt()
        }
    };
    // With `relocalise`, every run (the script's, and each draw of a sweep) first measures
    // where the base is on its own simulator, then runs a plan made on the cell as measured.
    let mut replan = replan_option(m, &p.plan)?;
    let mut retry = retry_option(m, replan.as_ref())?;
    // Planning again gets at most what is left of `strata run --timeout`.
    if let Some(left) = p.shared.borrow().remaining()? {
        if let Some(rp) = replan.as_mut() {
            rp.solve.timeout = rp.solve.timeout.min(left);
        }
        if let Some(rt) = retry.as_mut() {
            rt.solve.timeout = rt.solve.timeout.min(left);
        }
    }
    if retry.is_some() {
        options.on_failure = OnFailure::HandBack;
    }
    let retry = retry.as_ref().map(|rt| strata_core::exec::Replan {
        goal: &rt.goal,
        rules: &rules,
        solve: &rt.solve,
        hold: rt.hold,
        retries: rt.retries,
    });
    let (graph_ref, rules_ref, sensors_ref, plan_ref) = (&*graph, &rules, &sensors, &*p.plan);
    let prepare = replan.as_ref().map(|rp| {
        let how = Remake {
            goal: &rp.goal,
            at: rp.at,
            duration: rp.duration,
            solve: &rp.solve,
        };
        move |f: &Faults| {
            prepare_run(
                cell,
                graph_ref,
                plan_ref,
                rules_ref,
                sensors_ref,
                f,
                dt,
                &how,
            )
        }
    });
    let prepared = match &prepare {
        Some(f) => Some(f(&faults).map_err(script_error)?),
        None => None,
    };
    let (cell, plan, controllers_run) = match &prepared {
        Some(x) => (&x.cell, &x.plan, &x.controllers[..]),
        None => (cell, &*p.plan, &controllers[..]),
    };
    let q0 = plan.at(cell, 0.0);
    let swept = p.shared.borrow().sweep.is_some().then(|| faults.clone());
    let mut backend: Box<dyn strata_core::exec::Backend> = match target {
        Target::Sim(_) => {
            Box::new(Simulator::new(cell, sensors.clone(), faults, &q0, dt).map_err(script_error)?)
        }
        Target::Ros2(o) => {
            let mut robot =
                strata_ros2::Ros2Robot::connect(cell, &sensors, o).map_err(script_error)?;
            // A robot a little off the plan's start (the last run's end) is brought there
            // first, on a straight way checked free; farther off, the run is refused.
            if let Some(off) = robot.go_to_start(cell, &q0, 0.2).map_err(script_error)? {
                println!(
                    "ros2: the robot was {off:.4} from the plan's start: brought there on a straight way free of collision"
                );
            }
            Box::new(robot)
        }
    };
    let shared = p.shared.clone();
    let (path, rrd, scratch) = recording_paths(&shared, &record)?;
    let mut recorder = match &path {
        Some(p) => Some(strata_core::record::Recorder::create(p).map_err(script_error)?),
        None => None,
    };
    let names = Rc::new(cell.model.q_names().to_vec());
    let tasks = r.1.clone();
    // With one robot, a Jacobian over its own coordinates (as `robot.jacobian` gives) is
    // spread onto the cell's columns.
    let mut custom = |id: usize, q: &nalgebra::DVector<f64>| {
        let (v, j) = eval_user(ctx, &tasks[id], q, &names)?;
        Ok((v, cell.on_cell_columns(j)))
    };
    let report = match &retry {
        Some(rt) => strata_core::exec::execute_replanning(
            cell,
            &graph,
            plan,
            controllers_run,
            &sensors,
            backend.as_mut(),
            &options,
            recorder.as_mut(),
            Some(&mut custom),
            rt,
        ),
        None => execute(
            cell,
            &graph,
            plan,
            controllers_run,
            &sensors,
            backend.as_mut(),
            &options,
            recorder.as_mut(),
            Some(&mut custom),
        ),
    }
    .map_err(script_error)?;
    if let Some(r) = recorder {
        r.finish().map_err(script_error)?;
    }
    let rerun = match (&rrd, &path) {
        (Some(out), Some(mcap)) => {
            write_rrd(cell, &graph, plan, mcap, out)?;
            Some(out.display().to_string())
        }
        _ => None,
    };
    let record = path
        .filter(|p| Some(p) != scratch.as_ref().map(|s| &s.0))
        .map(|p| p.display().to_string());
    if let Some(faults) = swept {
        let job = strata_core::sweep::Job {
            cell: &p.cell,
            graph: &graph,
            plan: &p.plan,
            controllers: &controllers,
            sensors: &sensors,
            faults: &faults,
            dt,
            options: &options,
            prepare: prepare
                .as_ref()
                .map(|f| f as &strata_core::sweep::Prepare<'_>),
            replan: retry.as_ref(),
        };
        sweep(&shared, job, &mut custom, !tasks.is_empty())?;
    }
    Ok(RunRef {
        report: Rc::new(report),
        record,
        rerun,
        names: Rc::new(cell.model.q_names().to_vec()),
    })
}

/// `strata sim-node`: serve this execute's simulator (its faults, the plan's start) as a
/// ROS 2 robot until stopped, then end the script.
fn serve(
    c: &CellRef,
    p: &PlanRef,
    s: &SimRef,
    node: &strata_ros2::SimNodeOptions,
) -> Fallible<RunRef> {
    let cell: &Cell = &p.cell;
    let sensors = super::sensors::sensors(c, cell)?;
    let q0 = p.plan.at(cell, 0.0);
    let sim = s.simulator(cell, &sensors, &q0)?;
    let mut served = strata_ros2::SimNode::new(cell, &sensors, sim, node).map_err(script_error)?;
    let ns = if node.namespace.is_empty() {
        "/"
    } else {
        node.namespace.as_str()
    };
    println!(
        "sim-node: the simulator of `{}` at {} Hz on ROS 2 domain {}, namespace {ns}; Ctrl-C stops it",
        cell.name, s.rate, node.domain
    );
    let report = served
        .serve(|c| {
            println!(
                "sim-node: commands stopped at t = {:.3} s, the fastest joint at {:.4}; the robot coasted {:.6} (largest joint {:.6}) over {:.3} s to rest",
                c.at, c.speed, c.distance, c.largest, c.duration
            )
        })
        .map_err(script_error)?;
    println!(
        "sim-node: served {:.3} s ({} periods, {} late), {} commands: {} trajectories, {} velocity commands",
        report.time, report.periods, report.late, report.commands, report.trajectories, report.velocities
    );
    for (name, pose) in &report.objects {
        let t = pose.translation.vector;
        println!(
            "sim-node: object {name} at ({:.6}, {:.6}, {:.6})",
            t.x, t.y, t.z
        );
    }
    p.shared.borrow_mut().served = Some(report);
    Err(script_error(SIM_NODE_SERVED))
}

/// Sweep mode: run this `cell.execute` over the sweep's draws (in parallel, or one after
/// the other when the rules have script closures, which only the script's thread can call)
/// and print what they did.
fn sweep(
    shared: &std::cell::RefCell<super::Shared>,
    job: strata_core::sweep::Job<'_>,
    custom: &mut strata_core::exec::CustomTasks<'_>,
    closures: bool,
) -> Fallible<()> {
    use strata_core::sweep;
    // The sweep's settings, not the rows of the executes before.
    let Some((sweep_of, threads, tolerance, executes)) = shared
        .borrow()
        .sweep
        .as_ref()
        .map(|st| (st.sweep.clone(), st.threads, st.tolerance, st.executes))
    else {
        return Ok(());
    };
    let execute = executes + 1;
    let draws = sweep_of.draws();
    let started = std::time::Instant::now();
    let rows = if closures {
        draws
            .iter()
            .map(|&d| sweep::run_draw(&sweep_of, execute, job, d, Some(&mut *custom)))
            .collect()
    } else {
        sweep::run(&sweep_of, execute, job, threads).map_err(script_error)?
    };
    let mut summary = sweep::summarize(&rows, &tolerance).map_err(script_error)?;
    // A shard lacks the other shards' draws by design: only a merge says what is missing.
    if sweep_of.shard.count > 1 {
        for s in &mut summary {
            s.missing.clear();
        }
    }
    eprintln!(
        "sweep, execute {execute}: {} draws in {:.1} s{}",
        rows.len(),
        started.elapsed().as_secs_f64(),
        if closures {
            " (one after the other: the rules have script closures)"
        } else {
            ""
        }
    );
    for s in summary {
        print!("{s}");
    }
    let mut sh = shared.borrow_mut();
    if let Some(state) = sh.sweep.as_mut() {
        state.executes = execute;
        state.rows.extend(rows);
    }
    Ok(())
}

#[cfg(feature = "rerun")]
fn write_rrd(
    cell: &strata_core::cell::Cell,
    graph: &strata_core::graph::Graph,
    plan: &strata_core::plan::Plan,
    mcap: &std::path::Path,
    out: &std::path::Path,
) -> Fallible<()> {
    // The Rerun SDK opens the file itself: never through a link found there, nor through
    // a hard link (an existing file is removed first, as for MCAP recordings).
    strata_core::fs::clear_for_writing(out).map_err(script_error)?;
    crate::rrd::write(cell, graph, plan, mcap, out)
        .map(|_| ())
        .map_err(script_error)
}

#[cfg(not(feature = "rerun"))]
fn write_rrd(
    _: &strata_core::cell::Cell,
    _: &strata_core::graph::Graph,
    _: &strata_core::plan::Plan,
    _: &std::path::Path,
    _: &std::path::Path,
) -> Fallible<()> {
    Err(script_error(NO_RERUN))
}

fn pose_of(v: &[f64; 6]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        UnitQuaternion::from_scaled_axis(Vector3::new(v[3], v[4], v[5])),
    )
}

pub(super) fn register(reg: &mut Registry<'_>) {
    reg.engine()
        .register_type_with_name::<RulesRef>("Rules")
        .register_type_with_name::<SimRef>("Sim")
        .register_type_with_name::<RunRef>("Run")
        .register_type_with_name::<RelocalisationRef>("Relocalisation");
    super::stacks::register(reg);
    super::sensors::register(reg);
    reg.section("Execution: rules, simulator, runs");
    reg.doc("rules() -> Rules", "The default rule of Mirabel et al.'s *Performing manufacturing tasks with a mobile manipulator*: base trajectory, camera-measured relative pose on approach and lift edges, posture.")
        .register_fn("rules", || rules(&Map::new()));
    reg.doc("rules(options: map) -> Rules", "The default rule with `servo` (false: open loop), `whole_body` (true, the default: on servoed segments the camera task ranks above the base's, so the base moves when the arm cannot absorb the error; false: the base holds its plan), `joint_limits` (true: the joint-limit inequality level first), `camera_space` (true: the relative-pose tasks are measured in camera space, from the csm cameras' images of cues through view parameters fitted during the run to the robot's own cues and nominal kinematics, instead of from tags through calibrated cameras), `servo_gain`, `posture_gain`, `system_gain`, `limits_gain` (1/s), `tasks` (your own, from `task(...)`) and `overrides`: #{ edge or state: [task names, one per priority level] } from joint-limits, base, gripper-rel-object, object-rel-surface, posture and your tasks' names (a task may not take a built-in task's name).")
        .register_fn("rules", |m: Map| rules(&m));
    reg.engine().register_type_with_name::<UserTask>("Task");
    reg.doc(
        "to_string(task: Task) -> string",
        "`Task `name`: kind on link, dimension, gain`.",
    )
    .register_fn("to_string", |t: &mut UserTask| {
        let what = match &t.kind {
            UserKind::Closure(_) => "computed by a closure".to_string(),
            UserKind::Pose(l, _) => format!("pose of `{l}`"),
            UserKind::Position(l, _) => format!("position of `{l}`"),
            UserKind::Orientation(l, _) => format!("orientation of `{l}`"),
            UserKind::Relative(a, _, b, _, measured) => format!(
                "`{b}` relative to `{a}`{}",
                if *measured {
                    ", measured by the cameras"
                } else {
                    ""
                }
            ),
            UserKind::Gaze(c, _, l, _) => format!("`{l}` on the optical axis of `{c}`"),
        };
        format!(
            "Task `{}`: {what}, dimension {}, gain {} 1/s",
            t.name, t.dim, t.gain
        )
    });
    reg.doc("to_debug(task: Task) -> string", "`Task(name)`.")
        .register_fn("to_debug", |t: &mut UserTask| format!("Task({})", t.name));
    reg.doc(
        "to_string(sim: Sim) -> string",
        "The simulator's rate and the faults it injects.",
    )
    .register_fn("to_string", |s: &mut SimRef| {
        let f = &s.faults;
        let mut faults = Vec::new();
        if f.base_error != [0.0; 3] {
            faults.push(format!("base error {:?} (m, m, rad)", f.base_error));
        }
        if !s.joint_offsets.is_empty() {
            faults.push(format!("{} joint offset(s)", s.joint_offsets.len()));
        }
        if !s.origin_errors.is_empty() {
            faults.push(format!("{} joint origin error(s)", s.origin_errors.len()));
        }
        if f.slip != [0.0; 6] {
            faults.push(format!("grasp slip {:?}", f.slip));
        }
        if f.contact_slip != 0.0 {
            faults.push(format!("{} rad slip per finger switch", f.contact_slip));
        }
        if f.camera_noise_px > 0.0 {
            faults.push(format!("corner noise {} px", f.camera_noise_px));
        }
        if f.camera_latency > 0.0 {
            faults.push(format!("camera latency {} s", f.camera_latency));
        }
        if f.drop_rate > 0.0 {
            faults.push(format!("frame drop rate {}", f.drop_rate));
        }
        if let Some(t) = f.link_lost_at {
            faults.push(format!("link lost at {t} s"));
        }
        if f.occlusion {
            faults.push("occlusion".into());
        }
        format!(
            "Sim at {} Hz, cameras at {} Hz, seed {}: {}",
            s.rate,
            f.camera_rate,
            f.seed,
            if faults.is_empty() {
                "no faults".to_string()
            } else {
                faults.join(", ")
            }
        )
    });
    reg.doc("to_debug(sim: Sim) -> string", "`Sim`.")
        .register_fn("to_debug", |_: &mut SimRef| "Sim".to_string());
    reg.doc("task(name: string, dim: int, gain: number, f: closure) -> Task", "A task of your own: `f(q)` returns `#{ value: [dim numbers], jacobian: Matrix or rows }` at a configuration (dim × the cell's velocity coordinates, or × the robot's own when the cell has one robot); its reference is `f` on the planned path. Give it to `rules(#{ tasks: [...] })` and name it in `overrides`. It runs three times per tick (current, reference, next reference).")
        .register_fn("task", |name: &str, dim: i64, gain: Dynamic, f: FnPtr| user_task(name, dim, gain, f));
    reg.doc("pose_task(name: string, link: string, frame: Pose, gain: number) -> Task", "The world pose of `frame` on `link` (a full cell link name, e.g. `ur5/wrist_3_link`) tracking the plan.")
        .register_fn("pose_task", |name: &str, link: &str, f: Pose, gain: Dynamic| builtin_task(name, &gain, 6, UserKind::Pose(link.into(), f.0)));
    reg.doc(
        "position_task(name: string, link: string, frame: Pose, gain: number) -> Task",
        "The world position of `frame`'s origin on `link` tracking the plan.",
    )
    .register_fn(
        "position_task",
        |name: &str, link: &str, f: Pose, gain: Dynamic| {
            builtin_task(name, &gain, 3, UserKind::Position(link.into(), f.0))
        },
    );
    reg.doc(
        "orientation_task(name: string, link: string, frame: Pose, gain: number) -> Task",
        "The world orientation of `frame` on `link` tracking the plan (3 rows: the body rotation vector), its position left free: keep a tool level, or a camera pointing one way.",
    )
    .register_fn(
        "orientation_task",
        |name: &str, link: &str, f: Pose, gain: Dynamic| {
            builtin_task(name, &gain, 3, UserKind::Orientation(link.into(), f.0))
        },
    );
    reg.doc("relative_task(name: string, link_a: string, frame_a: Pose, link_b: string, frame_b: Pose, options: map) -> Task", "The pose of frame b in frame a tracking the plan; options `gain` (1/s, default 4) and `camera` (true: measured by the cameras from tags on both bodies; default false, the model).")
        .register_fn("relative_task", |name: &str, la: &str, fa: Pose, lb: &str, fb: Pose, m: Map| -> Fallible<UserTask> {
            check_keys(&m, "relative_task", &["gain", "camera"])?;
            let camera = match m.get("camera") {
                Some(v) => v.as_bool().map_err(|t| script_error(format!("camera: expected true or false, got {t}")))?,
                None => false,
            };
            let gain = m.get("gain").cloned().unwrap_or(Dynamic::from(4.0));
            builtin_task(name, &gain, 6, UserKind::Relative(la.into(), fa.0, lb.into(), fb.0, camera))
        });
    reg.doc("gaze_task(name: string, camera_link: string, camera_frame: Pose, link: string, frame: Pose, gain: number) -> Task", "Keep the origin of `frame` on `link` on the optical axis (+z) of the camera frame.")
        .register_fn("gaze_task", |name: &str, lc: &str, fc: Pose, lp: &str, fp: Pose, gain: Dynamic| builtin_task(name, &gain, 2, UserKind::Gaze(lc.into(), fc.0, lp.into(), fp.0)));
    reg.doc("sim(faults: map) -> Sim", "A simulator: `base_error` [dx, dy, dθ] (each within ±10), `joint_offsets` #{coordinate: rad, within ±1}, `origin_errors` #{joint: Pose, within ±1 m}, `slip` [x, y, z, rx, ry, rz] at grasp (each within ±1), `contact_slip` (rad the ball turns at each finger switch of a gait, about a random axis, within ±1), `camera_noise_px` ([0, 100]), `latency` (s, [0, 10]), `camera_rate` (Hz, (0, 1000]), `drop_rate` ([0, 1]), `link_lost_at` (s, [0, 86400]), `occlusion` (bodies hide tags, default true), `seed`, `rate` (control Hz, [1, 10000], default 1000).")
        .register_fn("sim", |m: Map| sim(&m));
    reg.doc("sim() -> Sim", "A perfect simulator at 1 kHz.")
        .register_fn("sim", || sim(&Map::new()));
    reg.doc("cell.relocalise(plan: Plan, sim: Sim) -> Relocalisation", "Relocalisation: hold the robot still at the plan's start on the simulator (the world as `sim` makes it) for 1 s and measure, from every image of a camera on the robot that shows a tag on a body fixed in the cell, where the mobile base really is (`error`: [dx, dy, dθ]). `problem.relocalised(r)` replans on the cell so corrected.")
        .register_fn("relocalise", |c: &mut CellRef, p: PlanRef, s: SimRef| relocalise(c, &p, &s, &Map::new()));
    reg.doc("cell.relocalise(plan: Plan, sim: Sim, options: map) -> Relocalisation", "Options: `duration` (s, (0, 60], default 1): how long the robot is held still; `at` (s, in the plan, default 0): where, the plan's configuration then (where the cameras see the part: the start of an approach).")
        .register_fn("relocalise", |c: &mut CellRef, p: PlanRef, s: SimRef, m: Map| relocalise(c, &p, &s, &m));
    reg.doc("relocalisation.error: array", "The measured base error [dx, dy, dθ] (m, m, rad): the base really is at this pose composed with the one its odometry gives.")
        .register_get("error", |r: &mut RelocalisationRef| -> Array { r.0.error.iter().map(|&v| Dynamic::from_float(v)).collect() });
    reg.doc("relocalisation.spread: array", "The standard deviation of one image's [dx, dy, dθ]; the average's is this over √measurements.")
        .register_get("spread", |r: &mut RelocalisationRef| -> Array { r.0.spread.iter().map(|&v| Dynamic::from_float(v)).collect() });
    reg.doc(
        "relocalisation.measurements: int",
        "How many measurements (camera, body, image) were averaged.",
    )
    .register_get("measurements", |r: &mut RelocalisationRef| {
        r.0.measurements as i64
    });
    reg.doc(
        "relocalisation.correction: Pose",
        "The correction as a pose in the world frame.",
    )
    .register_get("correction", |r: &mut RelocalisationRef| {
        Pose(r.0.correction)
    });
    reg.doc(
        "relocalisation.to_string() -> string",
        "`Relocalisation: base off by (dx, dy) m, dθ rad, from N measurements of BODIES`.",
    )
    .register_fn("to_string", |r: &mut RelocalisationRef| {
        let e = r.0.error;
        format!(
            "Relocalisation: base off by ({:.4}, {:.4}) m, {:.4} rad, from {} measurements of {}",
            e[0],
            e[1],
            e[2],
            r.0.measurements,
            r.0.bodies.join(", ")
        )
    });
    reg.doc("cell.execute(plan: Plan, rules: Rules, sim: Sim) -> Run", "Run the plan on the simulator, one controller per segment (compiled by the rules), with the cell's cameras and tags. A plan read with `cell.load_plan` runs on the graph it was checked against.")
        .register_fn("execute", |ctx: NativeCallContext, c: &mut CellRef, p: PlanRef, r: RulesRef, s: SimRef| run(&ctx, c, Job { plan: &p, graph: None }, &r, Target::Sim(&s), &Map::new()));
    reg.doc("cell.execute(plan: Plan, rules: Rules, sim: Sim, options: map) -> Run", "Options: `threshold` (m, (0, 1]), `dwell`, `settle` (s, [0, 60]), `solver` (\"nullspace\" or \"qp\"), `on_failure` (\"abort\" or \"hand_back\"), `watchdog` (s, (0, 60]), `stale` (s, (0, 60], default 10: a camera-measured task whose bodies no image has shown for this long is left out, the posture driving, until a camera sees them again; until then the correction the last images measured holds, as while a tool hides a tag), `record` (MCAP file), `rerun` (Rerun `.rrd` file; needs a build with the `rerun` feature), `relocalise` (`#{ problem, at, duration, seed, timeout }`: before the run, measure the base as `cell.relocalise` does on this run's simulator, plan `problem` again on the cell as measured with `seed` and `timeout`, and run that plan; in `strata sweep`, each draw does so), `replan` (`#{ problem, retries, duration, seed, timeout }`: when a segment does not converge, hand back instead of aborting: back off to where the segment started as planned, hold still there for `duration` s (default 1) to relocalise, plan what is left of `problem` (the one the plan was made for; by default the `relocalise` option's) from there on the cell as measured, and run that, at most `retries` times ([0, 10], default 2); `run.replanned` lists each).")
        .register_fn("execute", |ctx: NativeCallContext, c: &mut CellRef, p: PlanRef, r: RulesRef, s: SimRef, m: Map| run(&ctx, c, Job { plan: &p, graph: None }, &r, Target::Sim(&s), &m));
    reg.doc("cell.execute(plan: Plan, graph: Graph, rules: Rules, sim: Sim) -> Run", "Run the plan on `graph` (a plan loaded on a cell with no graph of its own, or made on another graph): every segment's edge must be one of the graph's.")
        .register_fn("execute", |ctx: NativeCallContext, c: &mut CellRef, p: PlanRef, g: GraphRef, r: RulesRef, s: SimRef| run(&ctx, c, Job { plan: &p, graph: Some(&g) }, &r, Target::Sim(&s), &Map::new()));
    reg.doc(
        "cell.execute(plan: Plan, graph: Graph, rules: Rules, sim: Sim, options: map) -> Run",
        "The same with options.",
    )
    .register_fn(
        "execute",
        |ctx: NativeCallContext,
         c: &mut CellRef,
         p: PlanRef,
         g: GraphRef,
         r: RulesRef,
         s: SimRef,
         m: Map| {
            run(
                &ctx,
                c,
                Job {
                    plan: &p,
                    graph: Some(&g),
                },
                &r,
                Target::Sim(&s),
                &m,
            )
        },
    );
    reg.doc("cell.execute(plan: Plan, rules: Rules, robot: Ros2) -> Run", "Run the plan on a robot over ROS 2 (see `ros2`): the same run as on the simulator, its measurements the robot's joint states and the poses its perception publishes, its commands held to the joints' limits. A run stops (an event in the report and the recording says why) when the robot's state is not fresh for `deadline` periods, a joint is found past its limits, a command cannot be sent, or on Ctrl-C.")
        .register_fn("execute", |ctx: NativeCallContext, c: &mut CellRef, p: PlanRef, r: RulesRef, o: super::ros2::Ros2Ref| run(&ctx, c, Job { plan: &p, graph: None }, &r, Target::Ros2(&o.0), &Map::new()));
    reg.doc("cell.execute(plan: Plan, rules: Rules, robot: Ros2, options: map) -> Run", "The same with the options of `cell.execute` on a simulator, but `relocalise` and `replan`, which need one.")
        .register_fn("execute", |ctx: NativeCallContext, c: &mut CellRef, p: PlanRef, r: RulesRef, o: super::ros2::Ros2Ref, m: Map| run(&ctx, c, Job { plan: &p, graph: None }, &r, Target::Ros2(&o.0), &m));
    reg.doc(
        "run.status: string",
        "`completed`, `aborted: reason` or `handed back: reason`.",
    )
    .register_get("status", |r: &mut RunRef| match &r.report.status {
        RunStatus::Completed => "completed".to_string(),
        RunStatus::Aborted { reason, .. } => format!("aborted: {reason}"),
        RunStatus::HandedBack { reason, .. } => format!("handed back: {reason}"),
    });
    reg.doc("run.duration: float", "Run time (s).")
        .register_get("duration", |r: &mut RunRef| r.report.duration);
    reg.doc("run.sightings: int", "Camera measurements received.")
        .register_get("sightings", |r: &mut RunRef| r.report.sightings as i64);
    reg.doc("run.record: string", "The MCAP file written, or \"\".")
        .register_get("record", |r: &mut RunRef| {
            r.record.clone().unwrap_or_default()
        });
    reg.doc(
        "run.events: array",
        "The gripper events in order, as maps `#{t, text}` (t in s): `a/gripper closes on box/top`, `... opens, releasing ...`.",
    )
    .register_get("events", |r: &mut RunRef| {
        r.report
            .events
            .iter()
            .map(|(t, text)| {
                let mut m = Map::new();
                m.insert("t".into(), (*t).into());
                m.insert("text".into(), text.clone().into());
                Dynamic::from_map(m)
            })
            .collect::<Array>()
    });
    reg.doc(
        "run.rerun: string",
        "The Rerun `.rrd` file written, or \"\" (needs a build with the `rerun` feature).",
    )
    .register_get("rerun", |r: &mut RunRef| {
        r.rerun.clone().unwrap_or_default()
    });
    reg.doc(
        "run.final_q: Config",
        "The last state read: the robots' readings and the objects' poses.",
    )
    .register_get("final_q", |r: &mut RunRef| Config {
        q: nalgebra::DVector::from_column_slice(&r.report.final_q),
        names: r.names.clone(),
    });
    reg.doc("run.final_errors() -> array", "The real gripper-to-handle error (ground truth) at the end of every segment the plan reaches a grasp at, in order, whatever the run's status: #{handle, position (m), angle (rad), object_position (m), object_angle (rad), at, edge, segment, reached}. `object_position` and `object_angle` say how far a grasped object really is from where the plan has it there (NaN for a handle on the environment). `reached` is false where the segment was aborted or never ran; there `position` and `angle` are NaN when the segment did not run. `at` is the moment: `grasp` (end of the approach, the gripper on the handle as it closes, the object still resting), `held` (end of the lift, the object off its surface), `put down` (end of the put-down, before the gripper opens). A pick-and-place gives three per grasp, a fixed handle (a hole) or a handover one (`grasp`).")
        .register_fn("final_errors", |r: &mut RunRef| -> Array {
            r.report.grasp_errors().into_iter().map(|e| {
                let mut m = Map::new();
                m.insert("handle".into(), e.handle.into());
                m.insert("position".into(), e.position.into());
                m.insert("angle".into(), e.angle.into());
                m.insert("object_position".into(), e.object_position.into());
                m.insert("object_angle".into(), e.object_angle.into());
                m.insert("at".into(), e.moment.as_str().into());
                m.insert("edge".into(), e.edge.into());
                m.insert("segment".into(), (e.segment as i64).into());
                m.insert("reached".into(), e.reached.into());
                Dynamic::from_map(m)
            }).collect()
        });
    reg.doc(
        "run.segments: array",
        "Per segment: #{edge, controller, start, end, ended_by, errors: #{task: norm}, unseen}: `unseen`, for a segment that did not converge, lists each body a camera-measured task never got a measurement of, with the camera and why (`camera `c` never saw `box` (tag 1 (0.98 m away) is hidden by `arm/link7`)`).",
    )
    .register_get("segments", |r: &mut RunRef| -> Array {
        r.report
            .segments
            .iter()
            .map(|s| {
                let mut m = Map::new();
                m.insert("edge".into(), s.edge.clone().into());
                m.insert("controller".into(), s.controller.clone().into());
                m.insert("start".into(), s.start.into());
                m.insert("end".into(), s.end.into());
                m.insert("ended_by".into(), s.ended_by.clone().into());
                let mut e = Map::new();
                for (n, x) in &s.errors {
                    e.insert(n.as_str().into(), (*x).into());
                }
                m.insert("errors".into(), Dynamic::from_map(e));
                let unseen: Array = s.unseen.iter().map(|u| u.to_string().into()).collect();
                m.insert("unseen".into(), unseen.into());
                Dynamic::from_map(m)
            })
            .collect()
    });
    reg.doc(
        "run.replanned: array",
        "Each hand-back planned again (the `replan` option of `cell.execute`), in order: #{segment, edge, reason, time (s), backed_off (whether the robot backed off to the segment's start; else it relocalised where it stopped), error: [dx, dy, dθ] (the base's error the relocalisation there measured, on top of the cell's correction; m, m, rad), measurements, planning (s), segments (of the new plan)}. Empty for a run of one plan.",
    )
    .register_get("replanned", |r: &mut RunRef| -> Array {
        r.report
            .replanned
            .iter()
            .map(|x| {
                let mut m = Map::new();
                m.insert("segment".into(), (x.segment as i64).into());
                m.insert("edge".into(), x.edge.clone().into());
                m.insert("reason".into(), x.reason.clone().into());
                m.insert("time".into(), x.time.into());
                m.insert("backed_off".into(), x.backed_off.into());
                let e: Array = x.error.iter().map(|&v| Dynamic::from_float(v)).collect();
                m.insert("error".into(), e.into());
                m.insert("measurements".into(), (x.measurements as i64).into());
                m.insert("planning".into(), x.planning.into());
                m.insert("segments".into(), (x.segments as i64).into());
                Dynamic::from_map(m)
            })
            .collect()
    });
    reg.doc("to_string(rules: Rules) -> string", "A summary of the rule.")
        .register_fn("to_string", |r: &mut RulesRef| {
            let x = &r.0;
            format!("Rules(servo: {}, gains: system {} / servo {} / posture {}, {} override(s), {} task(s) of your own)", x.servo, x.system_gain, x.servo_gain, x.posture_gain, x.overrides.len(), x.custom.len())
        });
    reg.doc("to_string(run: Run) -> string", "A summary.")
        .register_fn("to_string", |r: &mut RunRef| {
            let again = match r.report.replanned.len() {
                0 => String::new(),
                1 => " (planned again after 1 hand-back)".to_string(),
                n => format!(" (planned again after {n} hand-backs)"),
            };
            format!(
                "Run: {} segments, {:.2} s, {} camera measurements, {}{again}",
                r.report.segments.len(),
                r.report.duration,
                r.report.sightings,
                match &r.report.status {
                    RunStatus::Completed => "completed".to_string(),
                    RunStatus::Aborted { reason, .. } => format!("aborted: {reason}"),
                    RunStatus::HandedBack { reason, .. } => format!("handed back: {reason}"),
                }
            )
        });
    let _ = pose_of;
}
