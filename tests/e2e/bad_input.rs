//! Bad input, careless or hostile: every value a script, a plan file or a Rust
//! caller gives is checked where it enters, and refused with an error that names it (the
//! option, the argument, the segment and field) at the script's line, never turned into a
//! NaN, an infinite duration or a run that does not end. And a plan saved to run later
//! runs: loaded in a new session, it executes to the same result as the original.

use crate::{file, root};
use nalgebra::DVector;
use serde_json::{json, Value};
use std::path::PathBuf;
use std::sync::OnceLock;
use strata_core::exec::{ExecOptions, Faults, Simulator};
use strata_core::plan::{Plan, SolveOptions};
use strata_core::vision::Sensors;
use strata_dsl::api::{PlanRef, ProblemRef, RunRef};
use strata_dsl::{Session, SessionOptions};

/// A session whose script folder is `dir`, reading the repository's robots.
fn session_in(dir: &std::path::Path) -> Session {
    Session::new(SessionOptions {
        script_dir: dir.to_path_buf(),
        paths: vec![root()],
        capture_output: true,
        ..Default::default()
    })
}

/// The pick-and-place cell, its graph and problem, without solving.
fn declarations() -> String {
    let src = std::fs::read_to_string(file("scripts/pick_and_place.rhai")).unwrap();
    src[..src.find("let plan =").unwrap()].to_string()
}

fn declared(dir: &std::path::Path) -> Session {
    let mut s = session_in(dir);
    if let Err(d) = s.eval("pick_and_place", &declarations()) {
        panic!("{d}");
    }
    s
}

/// `code` run on line 2 of script `bad` must fail there, with `want` in the message.
#[track_caller]
fn refused(s: &mut Session, code: &str, want: &str) {
    let d = match s.eval("bad", &format!("\n{code}")) {
        Ok(v) => panic!("`{code}` was accepted: {v:?}"),
        Err(d) => d,
    };
    assert!(
        d.message.contains(want),
        "`{code}`: expected `{want}` in `{}`",
        d.message
    );
    assert_eq!((d.file.as_str(), d.line), ("bad", 2), "`{code}`: {d}");
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("strata-bad-input-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Every solve option finite and in range, named in the error.
#[test]
fn solve_options_out_of_range_are_refused() {
    let mut s = declared(&file("scripts"));
    for (option, want) in [
        (
            "acceleration: 0.0",
            "solve option `acceleration` must be in [0.001, 1000]",
        ),
        ("acceleration: -1", "solve option `acceleration` must be in"),
        (
            "acceleration: 1e308",
            "solve option `acceleration` must be in",
        ),
        (
            r#"acceleration: parse_float("NaN")"#,
            "solve option `acceleration`: expected a number, got NaN",
        ),
        (
            "velocity_scale: 0.0",
            "solve option `velocity_scale` must be in [0.001, 1], got 0",
        ),
        (
            "velocity_scale: 1.5",
            "solve option `velocity_scale` must be in [0.001, 1], got 1.5",
        ),
        (
            r#"velocity_scale: parse_float("NaN")"#,
            "solve option `velocity_scale`: expected a number, got NaN",
        ),
        (
            "blend: -0.1",
            "solve option `blend` must be in [0, 1] rad or m, got -0.1",
        ),
        ("blend: 1e308", "solve option `blend` must be in [0, 1]"),
        (
            "timeout: 0",
            "solve option `timeout` must be in (0, 86400] s, got 0",
        ),
        ("timeout: -5", "solve option `timeout` must be in"),
        (
            r#"timeout: parse_float("inf")"#,
            "solve option `timeout` must be in (0, 86400] s, got inf",
        ),
        (
            "seed: -1",
            "solve option `seed` must be in [0, 9007199254740992], got -1",
        ),
        ("seed: 1.5", "solve option `seed`: expected a whole number"),
        (
            "max_iterations: 0",
            "solve option `max_iterations` must be in [1, 100000000], got 0",
        ),
        (
            "max_iterations: 1e300",
            "solve option `max_iterations` must be in",
        ),
        (
            "shortcuts: -3",
            "solve option `shortcuts` must be in [0, 1000000], got -3",
        ),
        (r#"optimize: "yes""#, "optimize: expected true or false"),
        ("speed: 2", "unknown solve option `speed`"),
    ] {
        refused(&mut s, &format!("problem.solve(#{{ {option} }})"), want);
        refused(&mut s, &format!("problem.try_solve(#{{ {option} }})"), want);
    }
    // From Rust: the same ranges, before any search.
    let problem = s.scope.get_value::<ProblemRef>("problem").unwrap();
    let (p, cell) = problem.reach().unwrap();
    for bad in [
        SolveOptions {
            acceleration: 0.0,
            ..Default::default()
        },
        SolveOptions {
            acceleration: f64::NAN,
            ..Default::default()
        },
        SolveOptions {
            timeout: f64::INFINITY,
            ..Default::default()
        },
        SolveOptions {
            max_iterations: 0,
            ..Default::default()
        },
    ] {
        let e = strata_core::plan::solve(cell, p, &bad).unwrap_err();
        assert!(e.reason.contains("must be in") && e.iterations == 0, "{e}");
    }
}

/// Pose, vector and number builders refuse NaN and infinities; configurations are
/// finite and their quaternions normalisable (a zero one refused, others normalised).
#[test]
fn poses_numbers_and_configurations_are_finite() {
    let mut s = session_in(&file("scripts"));
    let nan = r#"parse_float("NaN")"#;
    let inf = r#"parse_float("inf")"#;
    for (code, want) in [
        (
            format!("at({nan}, 0, 0)"),
            "x: expected a finite number, got NaN",
        ),
        (
            format!("at(0, {inf}, 0)"),
            "y: expected a finite number, got inf",
        ),
        (
            format!("identity().rpy(0, {inf}, 0)"),
            "pitch: expected a finite number, got inf",
        ),
        (
            format!("identity().quat({inf}, 0, 0, 0)"),
            "w: expected a finite number, got inf",
        ),
        (
            "identity().quat(0, 0, 0, 0)".into(),
            "quat: the quaternion must not be zero",
        ),
        (
            format!("identity().axis_angle([0, 0, {nan}], 1)"),
            "axis[2]: expected a finite number",
        ),
        (
            "identity().axis_angle([0, 0, 0], 1)".into(),
            "the axis must not be zero",
        ),
        (
            format!("identity().axis_angle([0, 0, 1], {nan})"),
            "angle: expected a finite number",
        ),
        (
            format!("pose_exp([0, 0, 0, 0, 0, {nan}])"),
            "twist[5]: expected a finite number",
        ),
        (
            "at(1e308, 0, 0) * at(1e308, 0, 0)".into(),
            "a * b: the result is not a finite pose",
        ),
        (
            "at(1e308, 0, 0).compose(at(1e308, 0, 0))".into(),
            "compose: the result is not a finite pose",
        ),
        (
            "at(1e308, 0, 0).transform([1e308, 0, 0])".into(),
            "transform: the result is not finite",
        ),
        (
            format!("identity().transform([{nan}, 0, 0])"),
            "point[0]: expected a finite number",
        ),
        (
            format!("box(0.1, {nan}, 0.1)"),
            "box y: expected a finite number",
        ),
        (
            format!("sphere({inf})"),
            "sphere radius: expected a finite number",
        ),
    ] {
        refused(&mut s, &code, want);
    }
    // Huge but finite quaternion entries normalise without overflowing.
    let q = s
        .eval("ok", "identity().quat(1e300, 1e300, 0, 0).quaternion")
        .unwrap()
        .into_array()
        .unwrap();
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert!((q[0].as_float().unwrap() - h).abs() < 1e-15, "{q:?}");
    assert!((q[1].as_float().unwrap() - h).abs() < 1e-15, "{q:?}");

    // A cell of one free object: 7 coordinates x y z qx qy qz qw.
    let _ = s
        .eval(
            "cell",
            r#"let c = cell("c"); c.object("box", box(0.1, 0.1, 0.1), at(0, 0, 0.05));"#,
        )
        .unwrap();
    refused(
        &mut s,
        "c.config([0, 0, 0, 0, 0, 0, 0])",
        "the quaternion of `box/root_joint` (coordinates 3..6) is zero",
    );
    refused(
        &mut s,
        &format!("c.config([0, 0, {nan}, 0, 0, 0, 1])"),
        "q[2]: expected a finite number, got NaN",
    );
    refused(&mut s, "c.config([0, 0, 0])", "expected 7 values, got 3");
    // A near-unit (or any non-zero) quaternion is normalised.
    let q = s
        .eval("ok", "c.config([0, 0, 0, 0, 0, 0, 0.5]).to_array()")
        .unwrap()
        .into_array()
        .unwrap();
    assert_eq!(q[6].as_float().unwrap(), 1.0, "{q:?}");
    let q = s
        .eval("ok", "c.config([0, 0, 0, 0.6, 0, 0, 0.8000001]).to_array()")
        .unwrap()
        .into_array()
        .unwrap();
    let n: f64 = q[3..].iter().map(|x| x.as_float().unwrap().powi(2)).sum();
    assert!((n - 1.0).abs() < 1e-15, "{q:?}");
    refused(
        &mut s,
        r#"c.default_config().set("box/root_joint/qw", 0)"#,
        "set `box/root_joint/qw`: the quaternion of `box/root_joint` would be zero",
    );
    refused(
        &mut s,
        &format!(r#"c.default_config().set("box/root_joint/x", {nan})"#),
        "box/root_joint/x: expected a finite number, got NaN",
    );
    // The engine itself refuses a zero quaternion, so `in_collision` never sees one.
    let model = strata_core::model::Model::from_urdf_str(
        r#"<robot name="free"><link name="world"/><link name="b"/>
           <joint name="j" type="floating"><parent link="world"/><child link="b"/></joint></robot>"#,
    )
    .unwrap();
    let zero = DVector::from_vec(vec![0.0; 7]);
    let e = model.check_configuration(&zero).unwrap_err().to_string();
    assert!(
        e.contains("the quaternion of `j`") && e.contains("is zero"),
        "{e}"
    );
    let mut q = DVector::from_vec(vec![1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 2.0]);
    model.normalize_configuration(&mut q).unwrap();
    assert_eq!(q.as_slice(), &[1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0]);
}

/// Simulator faults, execution options, cameras, grippers and handles in range;
/// `settle: 1e308` and `rate: 1e9`, which ran without end, are refused before anything runs.
#[test]
fn simulator_execution_and_sensor_options_are_bounded() {
    let (mut s, _, plan) = crate::planning::run_scenario("scripts/pick_and_place.rhai");
    let nan = r#"parse_float("NaN")"#;
    for (faults, want) in [
        (
            format!("slip: [{nan}, 0, 0, 0, 0, 0]"),
            "slip[0]: expected a finite number, got NaN",
        ),
        (
            "slip: [0, 0, 2, 0, 0, 0]".into(),
            "sim `slip[2]` must be in [-1, 1] m or rad, got 2",
        ),
        ("slip: [0, 0, 0]".into(), "slip: expected 6 numbers, got 3"),
        (
            format!("base_error: [{nan}, 0, 0]"),
            "base_error[0]: expected a finite number",
        ),
        (
            format!(r#"joint_offsets: #{{ "ur5/shoulder_pan_joint": {nan} }}"#),
            "joint_offsets.ur5/shoulder_pan_joint: expected a finite number, got NaN",
        ),
        (
            r#"joint_offsets: #{ "ur5/shoulder_pan_joint": 5.0 }"#.into(),
            "sim `joint_offsets` of `ur5/shoulder_pan_joint` must be in [-1, 1] rad or m, got 5",
        ),
        (
            r#"origin_errors: #{ "ur5/elbow_joint": at(3, 0, 0) }"#.into(),
            "sim `origin_errors` of `ur5/elbow_joint`, translation[0] must be in [-1, 1] m, got 3",
        ),
        (
            format!("latency: {nan}"),
            "latency: expected a finite number, got NaN",
        ),
        (
            "latency: 1e308".into(),
            "sim `latency` must be in [0, 10] s, got 1e308",
        ),
        ("latency: -0.1".into(), "sim `latency` must be in [0, 10] s"),
        (
            "camera_rate: 0".into(),
            "sim `camera_rate` must be in (0, 1000] Hz, got 0",
        ),
        (
            "drop_rate: 2".into(),
            "sim `drop_rate` must be in [0, 1], got 2",
        ),
        (
            "camera_noise_px: -1".into(),
            "sim `camera_noise_px` must be in [0, 100] px, got -1",
        ),
        (
            "link_lost_at: -1".into(),
            "sim `link_lost_at` must be in [0, 86400] s, got -1",
        ),
        (
            format!("link_lost_at: {nan}"),
            "link_lost_at: expected a finite number",
        ),
        (
            "rate: 1e9".into(),
            "sim option `rate` must be in [1, 10000] Hz, got 1000000000",
        ),
        (
            "rate: 0.5".into(),
            "sim option `rate` must be in [1, 10000] Hz, got 0.5",
        ),
        ("seed: -2".into(), "sim option `seed` must be in"),
    ] {
        refused(&mut s, &format!("sim(#{{ {faults} }})"), want);
    }
    for (option, want) in [
        (
            format!("threshold: {nan}"),
            "threshold: expected a finite number, got NaN",
        ),
        (
            "threshold: 0".into(),
            "execute option `threshold` must be in (0, 1] m, got 0",
        ),
        (
            format!("dwell: {nan}"),
            "dwell: expected a finite number, got NaN",
        ),
        (
            format!("watchdog: {nan}"),
            "watchdog: expected a finite number, got NaN",
        ),
        (
            "watchdog: 0".into(),
            "execute option `watchdog` must be in (0, 60] s, got 0",
        ),
        (
            "settle: -1".into(),
            "execute option `settle` must be in [0, 60] s, got -1",
        ),
        (
            "settle: 1e308".into(),
            "execute option `settle` must be in [0, 60] s, got 1e308",
        ),
        (
            "dwell: 1e308".into(),
            "execute option `dwell` must be in [0, 60] s",
        ),
    ] {
        refused(
            &mut s,
            &format!("cell.execute(plan, rules(), sim(), #{{ {option} }})"),
            want,
        );
    }
    // Cameras: no silent default intrinsics, image sizes bounded.
    for (intrinsics, want) in [
        (
            "#{}",
            "camera `c`: the intrinsics need `fx`, `width` and `height`",
        ),
        ("#{ fx: 600, width: 640 }", "`height` is missing"),
        (
            "#{ fx: 600, width: 9223372036854775807, height: 480 }",
            "camera `c`: `width` must be in [1, 16384] px",
        ),
        (
            "#{ fx: 600, width: 640.5, height: 480 }",
            "camera `c`: `width`: expected a whole number",
        ),
        (
            "#{ fx: 600, width: 0, height: 480 }",
            "camera `c`: `width` must be in [1, 16384] px, got 0",
        ),
        (
            "#{ fx: -1, width: 640, height: 480 }",
            "camera `c`: pinhole intrinsics: focal lengths",
        ),
    ] {
        refused(
            &mut s,
            &format!(r#"cell.camera("c", identity(), {intrinsics})"#),
            want,
        );
    }
    // Grippers and handles: frames finite (the pose builders), clearances in range.
    for (code, want) in [
        (
            format!(r#"ur5.gripper("g", "wrist_3_link", at({nan}, 0, 0))"#),
            "x: expected a finite number, got NaN",
        ),
        (
            format!(r#"ur5.gripper("g", "wrist_3_link", identity(), #{{ clearance: {nan} }})"#),
            "clearance: expected a finite number, got NaN",
        ),
        (
            r#"ur5.gripper("g", "wrist_3_link", identity(), #{ clearance: -0.1 })"#.into(),
            "gripper option `clearance` must be in [0, 1] m, got -0.1",
        ),
        (
            format!(r#"cube.handle("h", identity(), #{{ approach: [{nan}, 0, 0] }})"#),
            "approach[0]: expected a finite number",
        ),
        (
            r#"cube.handle("h", identity(), #{ clearance: 2 })"#.into(),
            "handle option `clearance` must be in [0, 1] m, got 2",
        ),
    ] {
        refused(&mut s, &code, want);
    }

    // From Rust: the same checks in the core types.
    let (plan, cell) = plan.parts();
    let q0 = plan.at(cell, 0.0);
    let sim = |f: Faults, dt: f64| {
        Simulator::new(cell, Sensors::default(), f, &q0, dt)
            .map(|_| ())
            .unwrap_err()
            .to_string()
    };
    let e = sim(
        Faults {
            slip: [f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0],
            ..Default::default()
        },
        1e-3,
    );
    assert!(
        e.contains("sim `slip[0]` must be in [-1, 1]") && e.contains("got NaN"),
        "{e}"
    );
    let e = sim(
        Faults {
            joint_offsets: vec![(0, f64::NAN)],
            ..Default::default()
        },
        1e-3,
    );
    assert!(e.contains("sim `joint_offsets` of coordinate 0"), "{e}");
    let e = sim(
        Faults {
            camera_latency: 1e308,
            ..Default::default()
        },
        1e-3,
    );
    assert!(e.contains("sim `latency`"), "{e}");
    let e = sim(
        Faults {
            link_lost_at: Some(-1.0),
            ..Default::default()
        },
        1e-3,
    );
    assert!(e.contains("sim `link_lost_at`"), "{e}");
    let e = sim(Faults::default(), 1e-9);
    assert!(
        e.contains("simulator time step must be in [0.0001, 1] s"),
        "{e}"
    );
    for (o, want) in [
        (
            ExecOptions {
                settle: 1e308,
                ..Default::default()
            },
            "`settle`",
        ),
        (
            ExecOptions {
                settle: -1.0,
                ..Default::default()
            },
            "`settle`",
        ),
        (
            ExecOptions {
                threshold: f64::NAN,
                ..Default::default()
            },
            "`threshold`",
        ),
        (
            ExecOptions {
                dwell: f64::NAN,
                ..Default::default()
            },
            "`dwell`",
        ),
        (
            ExecOptions {
                watchdog: f64::NAN,
                ..Default::default()
            },
            "`watchdog`",
        ),
        (
            ExecOptions {
                max_age: f64::INFINITY,
                ..Default::default()
            },
            "`max_age`",
        ),
    ] {
        let e = o.validate().unwrap_err().to_string();
        assert!(e.contains(want) && e.contains("must be in"), "{e}");
    }
    assert!(ExecOptions::default().validate().is_ok() && Faults::default().validate().is_ok());
    let e = strata_core::vision::Pinhole::new(600.0, 600.0, 320.0, 240.0, u32::MAX, 480)
        .unwrap_err()
        .to_string();
    assert!(e.contains("`width` must be in [1, 16384] px"), "{e}");
}

/// What a solved pick-and-place plan did on the simulator, and the plan saved to a file.
struct Saved {
    dir: PathBuf,
    json: String,
    /// Open loop with slip: final grasp errors and final configuration.
    open: (Vec<(String, f64, f64)>, Vec<f64>),
    /// The default rule on a perfect simulator (no cameras: it stops at the approach).
    default: (String, Vec<f64>),
}

const OPEN_LOOP: &str =
    "rules(#{ servo: false }), sim(#{ slip: [0.0, 0.004, 0.0, 0.0, 0.0, 0.05], seed: 2 })";

fn outcome(r: &RunRef) -> (Vec<(String, f64, f64)>, Vec<f64>) {
    (r.report.final_errors(), r.report.final_q.clone())
}

fn status(r: &RunRef) -> String {
    format!("{:?}", r.report.status)
}

fn saved() -> &'static Saved {
    static SAVED: OnceLock<Saved> = OnceLock::new();
    SAVED.get_or_init(|| {
        let dir = scratch("saved");
        let mut s = session_in(&dir);
        let src = std::fs::read_to_string(file("scripts/pick_and_place.rhai")).unwrap();
        if let Err(d) = s.eval("pick_and_place", &src) {
            panic!("{d}");
        }
        let code = format!(
            "plan.save(\"plan.json\");\nlet open_run = cell.execute(plan, {OPEN_LOOP});\nlet default_run = cell.execute(plan, rules(), sim());"
        );
        if let Err(d) = s.eval("save", &code) {
            panic!("{d}");
        }
        let open = s.scope.get_value::<RunRef>("open_run").unwrap();
        let default = s.scope.get_value::<RunRef>("default_run").unwrap();
        let json = std::fs::read_to_string(dir.join("plan.json")).unwrap();
        let plan = s.scope.get_value::<PlanRef>("plan").unwrap();
        assert_eq!(json, plan.parts().0.to_json());
        Saved {
            dir,
            json,
            open: outcome(&open),
            default: (status(&default), default.report.final_q.clone()),
        }
    })
}

/// A plan saved, loaded in a new session and executed with
/// `cell.execute(plan, rules, sim)` ends as the original did; with a graph given, too.
#[test]
fn a_saved_plan_runs_in_a_new_session_as_the_original() {
    let saved = saved();
    assert!(
        !saved.open.0.is_empty(),
        "the open-loop run reached no grasp"
    );
    let same = |a: &(Vec<(String, f64, f64)>, Vec<f64>),
                b: &(Vec<(String, f64, f64)>, Vec<f64>)| {
        assert_eq!(a.0.len(), b.0.len(), "{:?} {:?}", a.0, b.0);
        for ((ha, pa, aa), (hb, pb, ab)) in a.0.iter().zip(&b.0) {
            assert_eq!(ha, hb);
            assert!(
                (pa - pb).abs() <= 1e-9 && (aa - ab).abs() <= 1e-9,
                "{pa} {pb} {aa} {ab}"
            );
        }
        assert_eq!(a.1.len(), b.1.len());
        for (x, y) in a.1.iter().zip(&b.1) {
            assert!((x - y).abs() <= 1e-9, "{x} {y}");
        }
    };
    let mut s = declared(&saved.dir);
    let code = format!(
        "let loaded = cell.load_plan(\"plan.json\");\nlet open_run = cell.execute(loaded, {OPEN_LOOP});\nlet default_run = cell.execute(loaded, rules(), sim());"
    );
    if let Err(d) = s.eval("load", &code) {
        panic!("{d}");
    }
    let loaded = s.scope.get_value::<PlanRef>("loaded").unwrap();
    assert_eq!(loaded.parts().0, &Plan::from_json(&saved.json).unwrap());
    same(
        &outcome(&s.scope.get_value::<RunRef>("open_run").unwrap()),
        &saved.open,
    );
    let default = s.scope.get_value::<RunRef>("default_run").unwrap();
    assert_eq!(status(&default), saved.default.0);
    same(
        &(Vec::new(), default.report.final_q.clone()),
        &(Vec::new(), saved.default.1.clone()),
    );

    // A graph given to `load_plan` and to `execute`: the same run.
    let code = format!(
        "let g = cell.graph();\nlet again = cell.execute(cell.load_plan(\"plan.json\", g), g, {OPEN_LOOP});"
    );
    if let Err(d) = s.eval("graph", &code) {
        panic!("{d}");
    }
    same(
        &outcome(&s.scope.get_value::<RunRef>("again").unwrap()),
        &saved.open,
    );

    // A cell that declares no gripper or handle has no graph: the plan loads (it can be
    // sampled) and `execute` asks for the graph, naming the call that takes it.
    let mut bare = session_in(&saved.dir);
    let src: String = declarations()
        .lines()
        .filter(|l| {
            !l.contains(".gripper(")
                && !l.contains(".handle(")
                && !l.contains("graph")
                && !l.contains("problem")
        })
        .map(|l| format!("{l}\n"))
        .collect();
    let _ = bare.eval("bare", &src).unwrap_or_else(|d| panic!("{d}"));
    let _ = bare
        .eval("bare", "let loaded = cell.load_plan(\"plan.json\");")
        .unwrap_or_else(|d| panic!("{d}"));
    refused(
        &mut bare,
        "cell.execute(loaded, rules(), sim())",
        "give the graph it was made on, `cell.execute(plan, graph, rules, sim)`",
    );
}

/// Plan files are checked when read. Every corruption of a solved plan (times out
/// of order, shifted, negative or huge; fractions out of [0, 0.5]; zero quaternions;
/// joints beyond their limits; edges and states that are not the graph's) is refused,
/// naming the segment and the field.
#[test]
fn corrupted_plan_files_are_refused_naming_segment_and_field() {
    let saved = saved();
    let s = declared(&saved.dir);
    let problem = s.scope.get_value::<ProblemRef>("problem").unwrap();
    let (p, cell) = problem.reach().unwrap();
    let graph = &p.graph;
    let load = |v: &Value| -> Result<Plan, String> {
        let plan = Plan::from_json(&v.to_string()).map_err(|e| e.to_string())?;
        plan.check(cell).map_err(|e| e.to_string())?;
        plan.check_graph(graph).map_err(|e| e.to_string())?;
        Ok(plan)
    };
    let original: Value = serde_json::from_str(&saved.json).unwrap();
    let plan = load(&original).expect("the saved plan loads");
    assert!(plan.segments.len() >= 3, "{}", plan.segments.len());
    let box_q = cell.objects[0].q_index;
    let n = plan.segments.len();
    // (what was done, the plan, text the error must hold)
    let mut cases: Vec<(String, Value, String)> = Vec::new();
    let mut add = |what: String, want: String, f: &dyn Fn(&mut Value)| {
        let mut v = original.clone();
        f(&mut v);
        cases.push((what, v, want));
    };
    for k in 0..n {
        let seg = &plan.segments[k];
        for i in 0..seg.times.len() {
            for bad in [-1.0, 1e308, -1e-9, 86_400.5] {
                add(
                    format!("segment {k} times[{i}] = {bad}"),
                    format!("segment {k}: times[{i}]"),
                    &|v| v["segments"][k]["times"][i] = json!(bad),
                );
            }
        }
        add(
            format!("segment {k} shifted by 0.25 s"),
            format!("segment {k}: times[0]"),
            &|v| {
                for t in v["segments"][k]["times"].as_array_mut().unwrap() {
                    *t = json!(t.as_f64().unwrap() + 0.25);
                }
            },
        );
        if seg.times.len() >= 3 {
            add(
                format!("segment {k} times out of order"),
                format!("segment {k}: times[2]"),
                &|v| {
                    let t = v["segments"][k]["times"].as_array_mut().unwrap();
                    t.swap(1, 2);
                    if t[1] == t[2] {
                        t[2] = json!(t[1].as_f64().unwrap() - 1e-3);
                    }
                },
            );
        }
        for i in 0..seg.fractions.len() {
            for bad in [-1.0, 2.0, 1e308, 0.75] {
                add(
                    format!("segment {k} fractions[{i}] = {bad}"),
                    format!("segment {k}: fractions[{i}]"),
                    &|v| v["segments"][k]["fractions"][i] = json!(bad),
                );
            }
        }
        // The timing along the blended path: every knot's fields out of range, knots that
        // disagree, a segment that ends moving, blends out of range or past half a piece.
        if !seg.knots.is_empty() {
            let last = seg.knots.len() - 1;
            let mut at = vec![0, last / 2, last];
            at.dedup();
            for &i in &at {
                for (f, name, bad) in [
                    (0, "time", -1.0),
                    (0, "time", 1e308),
                    (1, "arc length", -1.0),
                    (1, "arc length", 1e308),
                    (2, "speed", -1.0),
                    (2, "speed", 1e308),
                ] {
                    add(
                        format!("segment {k} knots[{i}] {name} = {bad}"),
                        format!("segment {k}: knots[{i}] {name}"),
                        &|v| v["segments"][k]["knots"][i][f] = json!(bad),
                    );
                }
            }
            if last >= 2 {
                let i = last / 2;
                add(
                    format!("segment {k} knots[{i}] twice as fast"),
                    format!("segment {k}: knots[{i}]"),
                    &|v| {
                        let x = v["segments"][k]["knots"][i][2].as_f64().unwrap();
                        v["segments"][k]["knots"][i][2] = json!(2.0 * x + 0.1);
                    },
                );
            }
            add(
                format!("segment {k} ends moving"),
                format!("segment {k}: knots[{last}]"),
                &|v| v["segments"][k]["knots"][last][2] = json!(0.5),
            );
            add(
                format!("segment {k} knots going on past the path"),
                format!("segment {k}: knots"),
                &|v| {
                    let knots = v["segments"][k]["knots"].as_array_mut().unwrap();
                    let [t, s] = [0, 1].map(|f| knots[last][f].as_f64().unwrap());
                    knots.push(json!([t + 1.0, s + 0.1, 0.0]));
                    knots[last][2] = json!(0.2);
                },
            );
            for i in 0..seg.blends.len() {
                for bad in [-1.0, 1e308, 50.0] {
                    add(
                        format!("segment {k} blends[{i}] = {bad}"),
                        format!("segment {k}: blends[{i}]"),
                        &|v| v["segments"][k]["blends"][i] = json!(bad),
                    );
                }
            }
            add(
                format!("segment {k} a blend too many"),
                format!("segment {k} has"),
                &|v| {
                    if let Some(b) = v["segments"][k]["blends"].as_array_mut() {
                        b.push(json!(0.0));
                    } else {
                        v["segments"][k]["blends"] = json!([0.0]);
                    }
                },
            );
        }
        for bad in ["", "ghost"] {
            add(
                format!("segment {k} edge `{bad}`"),
                format!("segment {k}: `edge`"),
                &|v| v["segments"][k]["edge"] = json!(bad),
            );
        }
        add(
            format!("segment {k} from `nowhere`"),
            format!("segment {k}"),
            &|v| v["segments"][k]["from"] = json!("nowhere"),
        );
        add(
            format!("segment {k} a joint at 1e308"),
            format!("segment {k}: waypoints[0]: joint `ur5/shoulder_pan_joint` (coordinate 0) must be in"),
            &|v| v["segments"][k]["waypoints"][0][0] = json!(1e308),
        );
        if seg.waypoints.len() >= 2 {
            add(
                format!("segment {k} a joint past its limit"),
                format!("segment {k}: waypoints[1]: joint `ur5/elbow_joint`"),
                &|v| v["segments"][k]["waypoints"][1][2] = json!(7.0),
            );
        }
        add(
            format!("segment {k} the box's quaternion zero"),
            format!("segment {k}: waypoints[0]: configuration"),
            &|v| {
                for c in 3..7 {
                    v["segments"][k]["waypoints"][0][box_q + c] = json!(0.0);
                }
            },
        );
        if !seg.carried.is_empty() {
            add(
                format!("segment {k} carried at a zero quaternion"),
                format!("segment {k}: carried[0]"),
                &|v| {
                    for c in 3..7 {
                        v["segments"][k]["carried"][0][2][c] = json!(0.0);
                    }
                },
            );
        }
        if k + 1 < n {
            add(
                format!("segments {k} and {} swapped", k + 1),
                format!("segment {k}"),
                &|v| v["segments"].as_array_mut().unwrap().swap(k, k + 1),
            );
        }
        if k > 0 && k + 1 < n {
            add(
                format!("segment {k} dropped"),
                format!("segment {k}"),
                &|v| {
                    v["segments"].as_array_mut().unwrap().remove(k);
                },
            );
        }
    }
    add("no segments".into(), "no segments".into(), &|v| {
        v["segments"] = json!([])
    });
    add("a coordinate fewer".into(), "coordinates".into(), &|v| {
        v["q_names"].as_array_mut().unwrap().pop();
    });
    add(
        "planning time negative".into(),
        "planning_time".into(),
        &|v| v["planning_time"] = json!(-1.0),
    );
    let total = cases.len();
    let mut accepted = Vec::new();
    for (what, v, want) in &cases {
        match load(v) {
            Ok(p) => accepted.push(format!("{what}: loaded, {} s", p.duration())),
            Err(e) if !e.contains(want.as_str()) => {
                accepted.push(format!("{what}: `{e}` does not name `{want}`"))
            }
            Err(_) => {}
        }
    }
    assert!(total > 150, "{total}");
    assert!(
        accepted.is_empty(),
        "{} of {total}:\n{}",
        accepted.len(),
        accepted.join("\n")
    );

    // Through the script: the file and the segment named at the `load_plan` line.
    let mut s = declared(&saved.dir);
    for (name, edit, want) in [
        (
            "late.json",
            &(|v: &mut Value| v["segments"][n - 1]["times"][1] = json!(1e308))
                as &dyn Fn(&mut Value),
            format!(
                "segment {}: times[1] must be in [0, 86400] s, got 1e308",
                n - 1
            ),
        ),
        (
            "ghost.json",
            &|v: &mut Value| v["segments"][1]["edge"] = json!("ghost"),
            "segment 1: `edge`: unknown edge `ghost`".to_string(),
        ),
        (
            "fraction.json",
            &|v: &mut Value| v["segments"][0]["fractions"][0] = json!(2.0),
            "segment 0: fractions[0] must be in [0, 0.5], got 2".to_string(),
        ),
    ] {
        let mut v = original.clone();
        edit(&mut v);
        std::fs::write(saved.dir.join(name), v.to_string()).unwrap();
        refused(&mut s, &format!("cell.load_plan(\"{name}\")"), &want);
        refused(&mut s, &format!("cell.load_plan(\"{name}\")"), name);
    }
    // A plan made on a graph of one's own: the hint says how to give it.
    refused(
        &mut s,
        "cell.load_plan(\"ghost.json\")",
        "give it: `cell.load_plan(file, graph)`",
    );
    refused(
        &mut s,
        "cell.load_plan(\"plan.json\").at(parse_float(\"NaN\"))",
        "t: expected a finite number",
    );
}
