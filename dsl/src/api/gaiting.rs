//! Finger gaiting from a script: a ball held by fingertips of the cell's arms, the gait
//! that turns it, and the gait run on the simulator.

use super::cell::CellRef;
use super::exec::SimRef;
use super::plan::{check_keys, opt_num};
use super::values::{vec3, Config};
use super::{script_error, whole, Fallible};
use crate::docs::Registry;
use rhai::{Array, Dynamic, Map};
use std::rc::Rc;
use strata_core::exec::{run_gait, GaitRun, GaitRunOptions, Hand, Robot};
use strata_core::lie::SteerOptions;
use strata_core::lie::{Ball, BallGait, BallState, GaitOptions};

/// A ball in a cell and the fingers that hold it.
#[derive(Clone)]
pub struct HandRef {
    pub(super) cell: CellRef,
    pub(super) hand: Rc<Hand>,
}

/// A planned rotation of the ball.
#[derive(Clone)]
pub struct BallGaitRef(Rc<BallGait>);

/// What running a gait did.
#[derive(Clone)]
pub struct GaitRunRef(Rc<GaitRun>);

const GAIT_KEYS: [&str; 8] = [
    "axis",
    "angle",
    "step",
    "order",
    "lift",
    "passes",
    "tol",
    "flow_step",
];

fn gait_options(m: &Map) -> Fallible<(nalgebra::Vector3<f64>, f64, GaitOptions)> {
    let d = GaitOptions::default();
    let axis = match m.get("axis") {
        Some(v) => vec3(
            &v.read_lock::<Array>()
                .ok_or_else(|| script_error("gait `axis`: expected an array of 3 numbers"))?
                .clone(),
            "gait `axis`",
        )?,
        None => return Err(script_error("a gait needs an `axis` ([x, y, z])")),
    };
    let angle = match m.get("angle") {
        Some(_) => opt_num(m, "angle", 0.0)?,
        None => return Err(script_error("a gait needs an `angle` (rad)")),
    };
    let order = match m.get("order") {
        Some(v) => whole(
            v,
            "gait `order`",
            strata_core::bounds::Range::closed(1.0, 4.0, ""),
        )? as usize,
        None => d.order,
    };
    let passes = match m.get("passes") {
        Some(v) => whole(
            v,
            "gait `passes`",
            strata_core::bounds::Range::closed(1.0, 50.0, ""),
        )? as usize,
        None => d.steer.passes,
    };
    let o = GaitOptions {
        step: opt_num(m, "step", d.step)?,
        order,
        lift: opt_num(m, "lift", d.lift)?,
        steer: SteerOptions {
            tol: opt_num(m, "tol", d.steer.tol)?,
            passes,
            step: opt_num(m, "flow_step", d.steer.step)?,
            ..d.steer
        },
    };
    for (k, v) in [
        ("step", o.step),
        ("lift", o.lift),
        ("tol", o.steer.tol),
        ("flow_step", o.steer.step),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(script_error(format!(
                "gait `{k}` must be positive, got {v}"
            )));
        }
    }
    Ok((axis, angle, o))
}

fn hand(c: &CellRef, object: &str, m: &Map) -> Fallible<HandRef> {
    check_keys(m, "hand", &["radius", "tip_radius", "fingers"])?;
    let radius = match m.get("radius") {
        Some(_) => opt_num(m, "radius", 0.0)?,
        None => return Err(script_error("a hand needs the ball's `radius` (m)")),
    };
    let tip = opt_num(m, "tip_radius", 0.0)?;
    let list = m
        .get("fingers")
        .and_then(|v| v.read_lock::<Array>().map(|a| a.clone()))
        .ok_or_else(|| script_error("a hand needs `fingers`: [#{ robot, link, home, point }]"))?;
    let mut fingers = Vec::new();
    let mut approaches = Vec::new();
    for (k, f) in list.iter().enumerate() {
        let f = f
            .read_lock::<Map>()
            .ok_or_else(|| {
                script_error(format!(
                    "fingers[{k}]: expected #{{ robot, link, home, point }}"
                ))
            })?
            .clone();
        check_keys(
            &f,
            &format!("fingers[{k}]"),
            &["robot", "link", "home", "point", "approach"],
        )?;
        let text = |key: &str| -> Fallible<String> {
            f.get(key)
                .and_then(|v| v.clone().into_string().ok())
                .ok_or_else(|| script_error(format!("fingers[{k}].{key}: expected a string")))
        };
        let arr = |key: &str| -> Fallible<Option<nalgebra::Vector3<f64>>> {
            match f.get(key) {
                Some(v) => Ok(Some(vec3(
                    &v.read_lock::<Array>()
                        .ok_or_else(|| {
                            script_error(format!("fingers[{k}].{key}: expected [x, y, z]"))
                        })?
                        .clone(),
                    &format!("fingers[{k}].{key}"),
                )?)),
                None => Ok(None),
            }
        };
        let home = arr("home")?
            .ok_or_else(|| script_error(format!("fingers[{k}].home: expected [x, y, z]")))?;
        fingers.push((
            text("robot")?,
            text("link")?,
            arr("point")?.unwrap_or_else(nalgebra::Vector3::zeros),
            home,
        ));
        approaches.push(arr("approach")?);
    }
    let cell = c.cell()?;
    let mut h = Hand::new(&cell, object, radius, tip, &fingers).map_err(script_error)?;
    for (i, a) in approaches.into_iter().enumerate() {
        if let Some(a) = a {
            h.approach(i, a).map_err(script_error)?;
        }
    }
    Ok(HandRef {
        cell: c.clone(),
        hand: Rc::new(h),
    })
}

/// The options of a run (or a plan) of a gait: the gait's, and the rates.
fn run_options(m: &Map) -> Fallible<(nalgebra::Vector3<f64>, f64, GaitRunOptions)> {
    let (axis, angle, gait) = gait_options(m)?;
    let d = GaitRunOptions::default();
    let replan = match m.get("replan") {
        Some(v) => v.as_bool().map_err(|t| {
            script_error(format!("gaiting `replan`: expected true or false, got {t}"))
        })?,
        None => false,
    };
    let flag = |key: &str| -> Fallible<bool> {
        match m.get(key) {
            Some(v) => v.as_bool().map_err(|t| {
                script_error(format!("gaiting `{key}`: expected true or false, got {t}"))
            }),
            None => Ok(false),
        }
    };
    let o = GaitRunOptions {
        gait,
        replan,
        camera_space: flag("camera_space")?,
        drift: opt_num(m, "drift", d.drift)?,
        turn_rate: opt_num(m, "turn_rate", d.turn_rate)?,
        swing_rate: opt_num(m, "swing_rate", d.swing_rate)?,
        lift_rate: opt_num(m, "lift_rate", d.lift_rate)?,
        hold: opt_num(m, "hold", d.hold)?,
    };
    Ok((axis, angle, o))
}

/// The gait planned from the ball's pose at home (the contacts at their homes).
fn planned(
    h: &HandRef,
    axis: nalgebra::Vector3<f64>,
    angle: f64,
    o: &GaitOptions,
) -> Fallible<BallGait> {
    let b = &h.hand.ball;
    let from = BallState {
        orientation: nalgebra::UnitQuaternion::identity(),
        contacts: vec![(0.0, 0.0); b.fingers.len()],
    };
    b.rotate(&from, axis, angle, o).map_err(script_error)
}

const RATES: [&str; 7] = [
    "replan",
    "camera_space",
    "drift",
    "turn_rate",
    "swing_rate",
    "lift_rate",
    "hold",
];

fn run(h: &HandRef, q: &Config, s: &SimRef, m: &Map) -> Fallible<GaitRunRef> {
    let mut keys = GAIT_KEYS.to_vec();
    keys.extend(RATES);
    keys.push("record");
    check_keys(m, "gaiting", &keys)?;
    let (axis, angle, o) = run_options(m)?;
    let cell = h.cell.cell()?;
    q.fits(&cell)?;
    let sensors = cell.sensors();
    let mut sim = s.simulator(&cell, &sensors, &q.q)?;
    let file = match m.get("record") {
        Some(v) => Some(v.clone().into_string().map_err(|t| {
            script_error(format!("gaiting `record`: expected a file name, got {t}"))
        })?),
        None => None,
    };
    let r = match file {
        None => run_gait(&cell, &h.hand, &mut sim, axis, angle, &o, &mut ()),
        Some(file) => {
            let path = h
                .cell
                .0
                .borrow()
                .shared
                .borrow()
                .files
                .writable(&file)
                .map_err(script_error)?;
            // The scene registers the gait planned open loop: the plan a replanned run
            // sets out on.
            let gait = planned(h, axis, angle, &o.gait)?;
            let plan = h
                .hand
                .plan(&cell, &q.q, &gait, &o, sim.dt())
                .map_err(script_error)?;
            let graph = empty_graph();
            let mut rec = strata_core::record::Recorder::create(&path).map_err(script_error)?;
            let r = {
                let mut sink = strata_core::exec::RecordSink::new(
                    &mut rec,
                    &cell,
                    &graph,
                    &plan,
                    &sensors,
                    sim.dt(),
                    0.0,
                )
                .map_err(script_error)?;
                run_gait(&cell, &h.hand, &mut sim, axis, angle, &o, &mut sink)
            };
            rec.finish().map_err(script_error)?;
            r
        }
    }
    .map_err(script_error)?;
    Ok(GaitRunRef(Rc::new(r)))
}

/// A graph of no grippers: a gait's segments are flows, not edges.
fn empty_graph() -> strata_core::graph::Graph {
    strata_core::graph::Graph {
        grippers: Vec::new(),
        handles: Vec::new(),
        env_surfaces: Vec::new(),
        object_surfaces: Vec::new(),
        states: Vec::new(),
        edges: Vec::new(),
    }
}

fn gait_plan(h: &HandRef, q: &Config, m: &Map) -> Fallible<super::plan::PlanRef> {
    let mut keys = GAIT_KEYS.to_vec();
    keys.extend(["turn_rate", "swing_rate", "lift_rate", "rate"]);
    check_keys(m, "hand.plan", &keys)?;
    let (axis, angle, o) = run_options(m)?;
    let rate = strata_core::bounds::SIM_RATE
        .check("hand.plan `rate`", opt_num(m, "rate", 100.0)?)
        .map_err(script_error)?;
    let cell = h.cell.cell()?;
    q.fits(&cell)?;
    let gait = planned(h, axis, angle, &o.gait)?;
    let plan = h
        .hand
        .plan(&cell, &q.q, &gait, &o, 1.0 / rate)
        .map_err(script_error)?;
    let shared = h.cell.0.borrow().shared.clone();
    Ok(super::plan::PlanRef {
        plan: Rc::new(plan),
        cell,
        shared,
        graph: None,
    })
}

fn finger_index(b: &Ball, name: &str) -> Fallible<usize> {
    b.fingers
        .iter()
        .position(|f| f.name == name)
        .ok_or_else(|| {
            script_error(strata_core::Error::unknown(
                "finger",
                name,
                b.fingers.iter().map(|f| f.name.as_str()),
            ))
        })
}

fn floats(v: &[f64]) -> Array {
    v.iter().map(|&x| Dynamic::from_float(x)).collect()
}

pub(super) fn register(reg: &mut Registry<'_>) {
    reg.engine()
        .register_type_with_name::<HandRef>("Hand")
        .register_type_with_name::<BallGaitRef>("BallGait")
        .register_type_with_name::<GaitRunRef>("GaitRun");
    reg.section("Finger gaiting: a ball turned by fingertips");
    reg.doc("cell.hand(ball: string, spec: map) -> Hand", "The object `ball` (a sphere) held by fingertips of the cell's arms: `#{ radius (the ball's, m), tip_radius (the fingertips', m, default 0: point contacts), fingers: [#{ robot, link (that carries the fingertip), point ([x, y, z] of the fingertip's centre in the link, default 0), home ([x, y, z]: the direction from the ball's centre where its contact sits), approach ([x, y, z]: where the link's z axis points at the grasp, default at the centre) }] }`.")
        .register_fn("hand", |c: &mut CellRef, ball: &str, m: Map| hand(c, ball, &m));
    reg.doc("hand.grasp(q: Config) -> Config", "`q` with every fingertip on the ball at its home (the ball where `q` has it), by inverse kinematics of each arm from where `q` has it; an error names a finger that cannot reach.")
        .register_fn("grasp", |h: &mut HandRef, q: Config| -> Fallible<Config> {
            let cell = h.cell.cell()?;
            q.fits(&cell)?;
            let out = h.hand.grasp(&cell, &q.q).map_err(script_error)?;
            Ok(Config { q: out, names: q.names.clone() })
        });
    reg.doc("hand.check(axis: array) -> CheckReport", "Decoupling and stratified controllability of the hand's gait system at home (rolling about `axis` and two axes normal to it with every finger down, each finger swinging while the others hold, each finger's lift): the report of `stratified.check`.")
        .register_fn("check", |h: &mut HandRef, axis: Array| -> Fallible<super::lie::CheckRef> {
            let axis = vec3(&axis, "check `axis`")?;
            let axis = nalgebra::Unit::try_new(axis, 1e-9).ok_or_else(|| script_error("check `axis` must be nonzero"))?;
            let b = &h.hand.ball;
            let sys = b.system(&Ball::axes_about(axis)).map_err(script_error)?;
            let x = b.state(&vec![(0.0, 0.0); b.fingers.len()]).map_err(script_error)?;
            let r = sys.check(x.as_slice(), 2, 1e-9).map_err(script_error)?;
            Ok(super::lie::CheckRef(Rc::new(r)))
        });
    reg.doc("hand.system(axis: array) -> StratifiedSystem", "The hand's gait system as a stratified system of built-in fields (its state `rx ry rz`, `a_F b_F` per finger, `l_F` per finger): rolling about `axis` and two axes normal to it with every finger down, each finger swinging while the others hold, each finger's lift; for `check` and `plan` as any stratified system (`plan` steers in one chart: for rotations past a fraction of a turn, `hand.gait`).")
        .register_fn("system", |h: &mut HandRef, axis: Array| -> Fallible<super::lie::StrataRef> {
            let axis = vec3(&axis, "system `axis`")?;
            let axis = nalgebra::Unit::try_new(axis, 1e-9).ok_or_else(|| script_error("system `axis` must be nonzero"))?;
            let sys = h.hand.ball.system(&Ball::axes_about(axis)).map_err(script_error)?;
            Ok(super::lie::StrataRef::builtin(sys))
        });
    reg.doc("hand.roll(axis: array, fingers: array) -> Field", "The built-in roll: the ball turning about `axis` at unit rate, the fingers named in `fingers` rolling with it (their contacts carried at ρ/(ρ+ρ_f) of its turn), on the hand's state. Its brackets with other rolls are computed in closed form.")
        .register_fn("roll", |h: &mut HandRef, axis: Array, fingers: Array| -> Fallible<super::lie::FieldRef> {
            let axis = vec3(&axis, "roll `axis`")?;
            let axis = nalgebra::Unit::try_new(axis, 1e-9).ok_or_else(|| script_error("roll `axis` must be nonzero"))?;
            let b = &h.hand.ball;
            let followers = fingers.iter().map(|d| {
                let name = d.clone().into_string().map_err(|t| script_error(format!("roll `fingers`: expected finger names, got {t}")))?;
                b.fingers.iter().position(|f| f.name == name).ok_or_else(|| script_error(strata_core::Error::unknown("finger", &name, b.fingers.iter().map(|f| f.name.as_str()))))
            }).collect::<Fallible<Vec<usize>>>()?;
            let r = b.roll("roll", axis, &followers).map_err(script_error)?;
            Ok(super::lie::FieldRef::builtin(Rc::new(r)))
        });
    reg.doc("hand.slide(finger: string, coordinate: string) -> Field", "The built-in slide: finger `finger`'s contact moving over the ball along its chart's `a` or `b` coordinate (sliding on a stratum where the finger is down, swinging where it is lifted).")
        .register_fn("slide", |h: &mut HandRef, finger: &str, c: &str| -> Fallible<super::lie::FieldRef> {
            let b = &h.hand.ball;
            let i = finger_index(b, finger)?;
            let which = match c { "a" => 0, "b" => 1, _ => return Err(script_error(format!("slide: the coordinate is \"a\" or \"b\", not {c:?}"))) };
            let f = b.slide(&format!("slide_{c}_{finger}"), i, which).map_err(script_error)?;
            Ok(super::lie::FieldRef::builtin(Rc::new(f)))
        });
    reg.doc("hand.lift(finger: string) -> Field", "The built-in switching field of finger `finger`: its fingertip lifting off the ball at unit rate (backwards: lowering onto it).")
        .register_fn("lift", |h: &mut HandRef, finger: &str| -> Fallible<super::lie::FieldRef> {
            let b = &h.hand.ball;
            let i = finger_index(b, finger)?;
            let f = b.lift(&format!("lift_{finger}"), i).map_err(script_error)?;
            Ok(super::lie::FieldRef::builtin(Rc::new(f)))
        });
    reg.doc("hand.gait(options: map) -> BallGait", "Plan the ball's rotation by `angle` (rad, any size) about `axis` ([x, y, z], normalised) from its pose at home as a gait: ⌈|angle|/step⌉ cycles along the nominal rotation, each rolling the ball one step with every finger down, then bringing each finger back home in turn (lift, swing, lower); the chart is centred again at each cycle, and the last cycle iterated to `tol`. Options: `axis`, `angle`, `step` (largest rotation per cycle, default 0.116 rad), `order` (of brackets, [1, 4], default 1), `lift` (m, default 0.005), `passes` (of the last cycle, default 8), `tol` (default 1e-10), `flow_step` (the flows' integration step, default 0.01).")
        .register_fn("gait", |h: &mut HandRef, m: Map| -> Fallible<BallGaitRef> {
            check_keys(&m, "gait", &GAIT_KEYS)?;
            let (axis, angle, o) = gait_options(&m)?;
            Ok(BallGaitRef(Rc::new(planned(h, axis, angle, &o)?)))
        });
    reg.doc("hand.plan(q: Config, options: map) -> Plan", "The gait of `hand.gait` as a plan of the cell from `q` (the fingers on the ball): one segment per piece (its `flow`: #{ field, stratum, time }), its waypoints the flow mapped to the arms' joints every tick (1/`rate` s, default 100 Hz) by the Newton steps a run takes, the ball turned as the flow turns it, timed by `turn_rate`, `swing_rate`, `lift_rate` (as `cell.gaiting`); `plan.at(t)` interpolates between ticks, `plan.save` writes it. Options: those of `hand.gait`, the rates and `rate`.")
        .register_fn("plan", |h: &mut HandRef, q: Config, m: Map| gait_plan(h, &q, &m));
    reg.doc("ball_gait.cycles: int", "Its cycles.")
        .register_get("cycles", |g: &mut BallGaitRef| g.0.cycles.len() as i64);
    reg.doc(
        "ball_gait.lifts: int",
        "Finger switches (each finger lifted, swung and lowered).",
    )
    .register_get("lifts", |g: &mut BallGaitRef| g.0.lifts as i64);
    reg.doc(
        "ball_gait.error: float",
        "The orientation error of its end from the goal (rad).",
    )
    .register_get("error", |g: &mut BallGaitRef| g.0.error);
    reg.doc(
        "ball_gait.errors: array",
        "The last cycle's error after each of its passes.",
    )
    .register_get("errors", |g: &mut BallGaitRef| {
        floats(
            &g.0.cycles
                .last()
                .map(|c| c.errors.clone())
                .unwrap_or_default(),
        )
    });
    reg.doc(
        "ball_gait.pieces: int",
        "Its pieces (rolls, swings, lifts and lowerings) in all.",
    )
    .register_get("pieces", |g: &mut BallGaitRef| {
        g.0.cycles.iter().map(|c| c.pieces.len()).sum::<usize>() as i64
    });
    reg.doc(
        "to_string(ball_gait: BallGait) -> string",
        "`BallGait: N cycles, M finger switches, error E rad`.",
    )
    .register_fn("to_string", |g: &mut BallGaitRef| {
        format!(
            "BallGait: {} cycles, {} finger switches, error {:.2e} rad",
            g.0.cycles.len(),
            g.0.lifts,
            g.0.error
        )
    });
    reg.doc("cell.gaiting(hand: Hand, q: Config, sim: Sim, options: map) -> GaitRun", "Run the gait that turns the hand's ball on the simulator from `q` (the fingers on the ball: `hand.grasp`): each tick every fingertip's target from the gait's state (its orientation held as at the grasp), each arm's Jacobian mapping it to joint velocities; the simulated ball follows the fingertips that touch it, and slips by the sim's `contact_slip` at each finger switch. Options: those of `hand.gait`, `replan` (plan each cycle from the ball's pose measured by the cell's cameras and the contacts read from the joints, default false: open loop), `camera_space` (measure the ball in camera space: its cues through view parameters fitted to each arm's cues, the arms' measurements averaged, instead of its tags through calibrated cameras), `drift` (rad: plan again only when the measured orientation is this far from the belief, default 0: every cycle), `turn_rate` (rad/s, default 0.5), `swing_rate` (default 1), `lift_rate` (m/s, default 0.05), `hold` (s held still for each measurement, default 0.1), `record` (an MCAP file: the cell's frames every tick, the ball's included, one segment per piece, the fingers' touches and lifts as events, the cameras' sightings, and every tick on `/task_error` the ball's orientation and position errors from where the gait believes it, `ball-orientation-error` (rad) and `ball-position-error` (m): what a measurement corrects).")
        .register_fn("gaiting", |c: &mut CellRef, h: HandRef, q: Config, s: SimRef, m: Map| {
            let _ = c;
            run(&h, &q, &s, &m)
        });
    reg.doc(
        "gait_run.error: float",
        "The ball's final orientation error from the goal (rad).",
    )
    .register_get("error", |r: &mut GaitRunRef| r.0.error);
    reg.doc("gait_run.angle: float", "The rotation about the axis, accumulated tick by tick (rad: past π, where `acos` folds back).")
        .register_get("angle", |r: &mut GaitRunRef| r.0.angle);
    reg.doc("gait_run.history: array", "Per cycle: #{ time (s), angle (accumulated, rad), folded (acos((tr R − 1)/2) of the rotation from the start), orientation_error (rad: the ball against where the gait should have turned it by then), position_error (m: its centre from where it started) }.")
        .register_get("history", |r: &mut GaitRunRef| -> Array {
            r.0.history.iter().map(|s| {
                let mut m = Map::new();
                m.insert("time".into(), s.time.into());
                m.insert("angle".into(), s.angle.into());
                m.insert("folded".into(), s.folded.into());
                m.insert("orientation_error".into(), s.orientation_error.into());
                m.insert("position_error".into(), s.position_error.into());
                Dynamic::from_map(m)
            }).collect()
        });
    reg.doc("gait_run.cycles: int", "Cycles run.")
        .register_get("cycles", |r: &mut GaitRunRef| r.0.cycles as i64);
    reg.doc("gait_run.lifts: int", "Finger switches.")
        .register_get("lifts", |r: &mut GaitRunRef| r.0.lifts as i64);
    reg.doc(
        "gait_run.replans: int",
        "Cycles planned from a measurement.",
    )
    .register_get("replans", |r: &mut GaitRunRef| r.0.replans as i64);
    reg.doc(
        "gait_run.tip_error: float",
        "The largest distance of a fingertip from its target, as the arms' model sees it (m).",
    )
    .register_get("tip_error", |r: &mut GaitRunRef| r.0.tip_error);
    reg.doc("gait_run.duration: float", "How long it took (s).")
        .register_get("duration", |r: &mut GaitRunRef| r.0.duration);
    reg.doc("to_string(gait_run: GaitRun) -> string", "`GaitRun: N cycles, M finger switches (K planned from a measurement), turned A rad, error E rad, D s`.")
        .register_fn("to_string", |r: &mut GaitRunRef| {
            let r = &r.0;
            format!("GaitRun: {} cycles, {} finger switches ({} planned from a measurement), turned {:.4} rad, error {:.3e} rad, {:.1} s", r.cycles, r.lifts, r.replans, r.angle, r.error, r.duration)
        });
}
