//! Stratified systems and driftless steering from scripts: the unicycle's errors per pass
//! and parking step against their closed forms, brackets of closures against the exact
//! ones, and what a script gets wrong refused, naming it.

use strata_dsl::{Session, SessionOptions};

fn session() -> Session {
    Session::new(SessionOptions {
        capture_output: true,
        ..Default::default()
    })
}

fn floats(d: strata_dsl::rhai::Dynamic) -> Vec<f64> {
    d.into_typed_array::<f64>().unwrap()
}

const UNICYCLE: &str = r#"
let drive = field("drive", 3, |x| [cos(x[2]), sin(x[2]), 0.0]);
let turn = field("turn", 3, |x| [0.0, 0.0, 1.0]);
let unicycle = system([drive, turn]);
"#;

/// The unicycle (drive, turn): `[drive, turn] = (sin θ, −cos θ, 0)` by differences to 1e-9;
/// the parking step by 0.1 ends at (ε(cos ε − 1), ε sin ε, 0) with ε = √0.1; the goal
/// (0.3, 0.2, 0.4) is reached with errors 4.107066e-3, 1.370273e-5, then under 1e-10.
#[test]
fn the_unicycle_is_steered_from_a_script() {
    let mut s = session();
    let _ = s.eval("setup", UNICYCLE).unwrap();
    let b = floats(
        s.eval("b", "unicycle.bracket(\"[X1,X2]\", [1.0, 2.0, PI / 3.0])")
            .unwrap(),
    );
    assert!(
        (b[0] - 0.866_025_403_8).abs() < 1e-9 && (b[1] + 0.5).abs() < 1e-9,
        "{b:?}"
    );
    let end = floats(
        s.eval(
            "park",
            "unicycle.plan([0.0, 0.0, 0.0], [0.0, 0.1, 0.0], #{ passes: 1 }).end",
        )
        .unwrap(),
    );
    let e = 0.1_f64.sqrt();
    assert!((end[0] - e * (e.cos() - 1.0)).abs() < 1e-9, "{end:?}");
    assert!((end[1] - e * e.sin()).abs() < 1e-9, "{end:?}");
    let errors = floats(
        s.eval(
            "goal",
            "unicycle.plan([0.0, 0.0, 0.0], [0.3, 0.2, 0.4], #{}).errors",
        )
        .unwrap(),
    );
    assert!((errors[0] - 4.107_066e-3).abs() < 1e-8, "{errors:?}");
    assert!((errors[1] - 1.370_273e-5).abs() < 1e-10, "{errors:?}");
    assert!(*errors.last().unwrap() < 1e-10, "{errors:?}");
}

/// A closure of arithmetic runs on jets: the free nilpotent system of step 3 has its
/// brackets exact three deep (0, where nested differences give thousands), the unicycle's
/// `[turn,[drive,turn]]` is `drive`, and steering the step-3 system at order 3 leaves
/// exactly ε³/2 in x4 and x5 after one pass (error 0.1161895004), nothing after two.
#[test]
fn closures_of_arithmetic_have_exact_brackets_of_any_depth() {
    let mut s = session();
    let _ = s.eval("setup", UNICYCLE).unwrap();
    let _ = s
        .eval(
            "step 3",
            r#"let g1 = field("g1", 5, |x| [1.0, 0.0, 0.0, 0.0, 0.0]);
               let g2 = field("g2", 5, |x| [0.0, 1.0, x[0], 0.5 * x[0] ** 2, x[0] * x[1]]);
               let step3 = system([g1, g2]);"#,
        )
        .unwrap();
    let p = "[0.3, -0.7, 0.1, 0.2, 0.5]";
    let b = floats(
        s.eval("b", &format!(r#"step3.bracket("[X1,X2]", {p})"#))
            .unwrap(),
    );
    assert_eq!(b, [0.0, 0.0, 1.0, 0.3, -0.7]);
    let b = floats(
        s.eval("b", &format!(r#"step3.bracket("[X2,[X1,X2]]", {p})"#))
            .unwrap(),
    );
    assert_eq!(b, [0.0, 0.0, 0.0, 0.0, 1.0]);
    let b = floats(
        s.eval("b", &format!(r#"step3.bracket("[X1,[X1,[X1,X2]]]", {p})"#))
            .unwrap(),
    );
    assert!(b.iter().all(|v| v.abs() < 1e-15), "{b:?}");
    let b = floats(
        s.eval("b", r#"unicycle.bracket("[X2,[X1,X2]]", [1.0, 2.0, 0.4])"#)
            .unwrap(),
    );
    assert!((b[0] - 0.4_f64.cos()).abs() < 1e-15 && (b[1] - 0.4_f64.sin()).abs() < 1e-15);
    let errors = floats(
        s.eval(
            "steer",
            "step3.plan([0.0, 0.0, 0.0, 0.0, 0.0], [1.0, -0.5, 0.3, 0.2, -0.4], #{ order: 3 }).errors",
        )
        .unwrap(),
    );
    assert!((errors[0] - 0.116_189_500_4).abs() < 1e-9, "{errors:?}");
    assert_eq!(errors.len(), 2, "{errors:?}");
    assert!(errors[1] < 1e-10, "{errors:?}");
}

/// A piecewise field: its comparison compares values, so the closure runs on jets on the
/// branch its state is on, and a bracket two deep (which differences refuse) is exact:
/// with g2 = (0, x1²) for x1 > 0, [g1,g2] = (0, 2 x1) and [g1,[g1,g2]] = (0, 2).
#[test]
fn a_piecewise_field_has_its_branch_s_brackets() {
    let mut s = session();
    let _ = s
        .eval(
            "setup",
            r#"let g1 = field("g1", 2, |x| [1.0, 0.0]);
               let g2 = field("g2", 2, |x| if x[0] > 0.0 { [0.0, x[0] * x[0]] } else { [0.0, 0.0] });
               let piecewise = system([g1, g2]);"#,
        )
        .unwrap();
    let b = floats(
        s.eval("b", r#"piecewise.bracket("[X1,X2]", [0.5, 0.0])"#)
            .unwrap(),
    );
    assert_eq!(b, [0.0, 1.0]);
    let b = floats(
        s.eval("b", r#"piecewise.bracket("[X1,[X1,X2]]", [0.5, 0.0])"#)
            .unwrap(),
    );
    assert_eq!(b, [0.0, 2.0]);
    let b = floats(
        s.eval("b", r#"piecewise.bracket("[X1,[X1,X2]]", [-0.5, 0.0])"#)
            .unwrap(),
    );
    assert_eq!(b, [0.0, 0.0]);
    // A goal too far for one straight line is refused, saying so; the start as goal
    // takes no pass.
    let _ = s.eval("unicycle", UNICYCLE).unwrap();
    let e = s
        .eval(
            "far",
            "unicycle.plan([0.0, 0.0, 0.0], [0.0, 30.0, 0.0], #{})",
        )
        .map(|_| ())
        .unwrap_err()
        .message;
    assert!(
        e.contains("too far for one straight line") || e.contains("integration steps"),
        "{e}"
    );
    let end = floats(
        s.eval(
            "same",
            "unicycle.plan([0.1, 0.2, 0.3], [0.1, 0.2, 0.3], #{}).end",
        )
        .unwrap(),
    );
    assert_eq!(end, [0.1, 0.2, 0.3]);
}

/// Mistakes are errors naming what is wrong, not panics.
#[test]
fn bad_fields_and_systems_are_refused() {
    let mut s = session();
    let _ = s.eval("setup", UNICYCLE).unwrap();
    for (code, want) in [
        ("field(\"f\", 0, |x| [])", "a state of 1 to 1000 coordinates"),
        ("system([])", "system: no field"),
        ("system([1])", "system[0]: expected a Field"),
        (
            "system([drive, field(\"g\", 2, |x| [0.0, 0.0])])",
            "is on R^2, `drive` on R^3",
        ),
        ("unicycle.bracket(\"[X2,X1]\", [0.0, 0.0, 0.0])", "is not an element of the P. Hall basis"),
        ("unicycle.bracket(\"[X1,X2]\", [0.0, 0.0])", "2 numbers for a state of 3"),
        (
            "system([field(\"a\", 3, |x| [atan(x[2]), 0.0, 0.0]), turn]).bracket(\"[X2,[X1,X2]]\", [0.0, 0.0, 0.0])",
            "its brackets can be one deep",
        ),
        (
            "system([field(\"bad\", 3, |x| [1.0]), turn]).bracket(\"X1\", [0.0, 0.0, 0.0])",
            "field `bad` gave 1 components",
        ),
        (
            "unicycle.plan([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], #{ order: 1 })",
            "span 2 of the 3 directions",
        ),
        ("unicycle.plan([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], #{ tol: -1.0 })", "`tol` must be positive"),
        ("unicycle.plan([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], #{ speed: 1 })", "unknown plan option `speed`"),
        ("hall_basis(2, 9)", "hall_basis `order` must be in [1, 8]"),
        (
            "unicycle.bracket(\"[X1,[X1,[X1,[X1,[X1,[X1,[X1,[X1,X2]]]]]]]]\", [0.0, 0.0, 0.0])",
            "brackets of degree 9, more than 8",
        ),
        (
            "stratified(#{ names: [\"x\"], contacts: [#{ name: \"c\", gap: \"l\" }], fields: [], switches: [] })",
            "`l` is not one of the state's coordinates",
        ),
        (
            "stratified(#{ names: [\"x\", \"l\"], contacts: [#{ name: \"c\", gap: \"l\" }], fields: [#{ field: field(\"f\", 2, |x| [1.0, 0.0]), stratum: [\"d\"] }], switches: [field(\"s\", 2, |x| [0.0, 1.0])] })",
            "`d` is not a contact",
        ),
    ] {
        let e = s.eval("bad", code).map(|_| ()).unwrap_err().message;
        assert!(e.contains(want), "{code}: {e}");
    }
    // Every Witt count of two generators to order 6.
    let n = s.eval("n", "hall_basis(2, 6).len()").unwrap().cast::<i64>();
    assert_eq!(n, 2 + 1 + 2 + 3 + 6 + 9);
}

/// The four-finger ball of `scripts/finger_gaiting.rhai`: four Puma 560 arms turn the
/// ball by 7.308 rad about (0.287, 0, −0.958) in 63 cycles of four finger switches (and
/// four more, the last cycle's correction). With exact kinematics and no slip the ball
/// ends within 1e-6 rad of exp(û·7.308) R_0, the angle accumulated tick by tick is 7.308
/// while acos of the trace folds back past π (at 3.48 rad it reads 2π − 3.48); with the
/// arms' links and encoders off and 0.5° of slip at each switch, planning each cycle from
/// the cameras' measurement of the ball beats open loop on every one of 10 seeds and
/// keeps the error within a few times the slip of one switch.
#[test]
fn four_pumas_turn_the_ball_by_7_308_rad() {
    let mut s = session();
    let _ = s
        .run_file(&crate::file("scripts/finger_gaiting.rhai"))
        .unwrap_or_else(|d| panic!("{}", d.render("")));
    let num = |s: &mut Session, e: &str| s.eval(e, e).unwrap().as_float().unwrap();
    let int = |s: &mut Session, e: &str| s.eval(e, e).unwrap().as_int().unwrap();
    assert_eq!(int(&mut s, "gait.cycles"), 63);
    assert_eq!(int(&mut s, "gait.lifts"), 63 * 4 + 4);
    assert!(num(&mut s, "gait.error") < 1e-12);
    assert!(
        num(&mut s, "exact.error") < 1e-6,
        "{}",
        num(&mut s, "exact.error")
    );
    assert!((num(&mut s, "exact.angle") - 7.308).abs() < 1e-6);
    assert_eq!(int(&mut s, "exact.lifts"), 256);
    assert!(
        int(&mut s, "report.stacked") == 11
            && s.eval("c", "report.controllable")
                .unwrap()
                .as_bool()
                .unwrap()
    );
    // The fold of acos at π: 30 cycles in, the ball has turned 30 · 0.116 = 3.48 rad.
    let turned = num(&mut s, "exact.history[30].angle");
    let folded = num(&mut s, "exact.history[30].folded");
    assert!((turned - 3.48).abs() < 1e-6, "{turned}");
    assert!(
        (folded - (2.0 * std::f64::consts::PI - 3.48)).abs() < 1e-6,
        "{folded}"
    );
    let open = floats(s.eval("o", "open_errors").unwrap());
    let replanned = floats(s.eval("r", "replanned_errors").unwrap());
    let csm = floats(s.eval("c", "csm_errors").unwrap());
    assert_eq!((open.len(), replanned.len(), csm.len()), (10, 10, 10));
    let slip = 0.5f64.to_radians();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(replanned.iter().all(|r| *r < 8.0 * slip), "{replanned:?}");
    assert!(mean(&replanned) < 5.0 * slip, "{replanned:?}");
    assert!(
        mean(&open) > 2.0 * mean(&replanned),
        "{open:?} {replanned:?}"
    );
    // Measured in camera space (the cameras known by their view parameters only): as
    // well as by the calibrated cameras' tags.
    assert!(csm.iter().all(|r| *r < 8.0 * slip), "{csm:?}");
    assert!(
        mean(&csm) < 5.0 * slip && mean(&open) > 2.0 * mean(&csm),
        "{csm:?}"
    );
    // The camera-space chapter's table is what the script prints.
    let book = std::fs::read_to_string(crate::file("book/src/csm.md")).unwrap();
    let out = s.take_output();
    let from = out
        .iter()
        .position(|l| l.starts_with("seed "))
        .expect("the table");
    assert_eq!(out.len() - from, 20, "{out:?}");
    for line in &out[from..] {
        assert!(book.contains(line.as_str()), "the book lacks `{line}`");
    }
    // Open loop grows like the slip's random walk over 252 switches, √252 · 0.5° ≈ 7.9°.
    assert!(mean(&open) > 0.4 * 252f64.sqrt() * slip, "{open:?}");
}

/// Four Pumas on a ball, as the book sets them up, with the fingers put on it.
const HAND: &str = r#"
let cell = cell("ball");
let ball = cell.object("ball", sphere(0.08), at(0.0, 0.0, 0.3));
let homes = [[0.0, 0.3], [PI / 2, -0.3], [PI, 0.3], [3 * PI / 2, -0.3]];
let fingers = [];
for k in 0..4 {
    let az = homes[k][0];
    let el = homes[k][1];
    cell.robot(`p${k + 1}`, "robots/puma560.urdf", #{ base: at(0.55 * cos(az), 0.55 * sin(az), 0.0).rpy(0.0, 0.0, az + PI) });
    fingers.push(#{ robot: `p${k + 1}`, link: "flange", home: [cos(el) * cos(az), cos(el) * sin(az), sin(el)], approach: [-cos(az), -sin(az), 0.0] });
}
let hand = cell.hand("ball", #{ radius: 0.08, fingers: fingers });
let q0 = hand.grasp(cell.default_config());
let task = #{ axis: [0.287, 0.0, -0.958], angle: 0.5, step: 0.116, turn_rate: 1.0, swing_rate: 2.0 };
"#;

/// A gait is a plan of the engine: a segment per piece (5 cycles of 4 switches, the roll,
/// the last cycle's correction), each named by its flow, its waypoints the arms' joints.
/// At every segment's end `plan.at` has each fingertip on the ball (the flange 8 cm from
/// the centre when down, 8.5 cm up at a lift's end); the ball ends turned by 0.5 rad about
/// the axis; the plan's JSON reads back to the same plan. A recorded run has a /segment
/// start per piece and the ball's frame in /tf turning by 0.5 rad.
#[test]
fn a_gait_is_a_plan_and_its_run_is_recorded() {
    let dir = std::env::temp_dir().join(format!("strata-gait-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut s = Session::new(SessionOptions {
        script_dir: crate::file("scripts"),
        paths: vec![dir.clone()],
        capture_output: true,
        ..Default::default()
    });
    let _ = s
        .eval("hand.rhai", HAND)
        .unwrap_or_else(|d| panic!("{}", d.render(HAND)));
    let out = dir.join("gait.json");
    let mcap = dir.join("gait.mcap");
    let code = format!(
        r#"
let plan = hand.plan(q0, task);
plan.save({0:?});
let back = cell.load_plan({0:?});
let same = back.duration == plan.duration && cell.config_distance(back.at(1.7), plan.at(1.7)) == 0.0;
let run = cell.gaiting(hand, q0, sim(#{{ rate: 100.0 }}), task + #{{ record: {1:?} }});
let heights = [];
for seg in plan.segments {{
    let q = plan.at(seg.end);
    let c = cell.fk("ball", q).translation;
    let h = [];
    for k in 1..5 {{
        let p = cell.fk(`p${{k}}/flange`, q).translation;
        h.push(((p[0] - c[0]) ** 2 + (p[1] - c[1]) ** 2 + (p[2] - c[2]) ** 2) ** 0.5);
    }}
    heights.push(#{{ flow: seg.flow, h: h }});
}}
let turned = cell.fk("ball", plan.at(plan.duration)).angle(cell.fk("ball", plan.at(0.0)));
#{{ same: same, heights: heights, turned: turned, n: plan.segments.len(), error: run.error }}
"#,
        out.display().to_string(),
        mcap.display().to_string()
    );
    let r = s
        .eval("gait.rhai", &code)
        .unwrap_or_else(|d| panic!("{}", d.render(&code)));
    let r = r.cast::<strata_dsl::rhai::Map>();
    assert!(r["same"].as_bool().unwrap());
    let n = r["n"].as_int().unwrap();
    // 5 cycles of (4 × (lift, 2 swings, lower) + roll + the two correcting rolls at most).
    assert!((5 * 17..=5 * 19 + 17).contains(&n), "{n}");
    assert!(r["error"].as_float().unwrap() < 1e-6);
    let turned = r["turned"].as_float().unwrap();
    assert!((turned - 0.5).abs() < 1e-9, "{turned}");
    let heights = r["heights"]
        .clone()
        .into_typed_array::<strata_dsl::rhai::Map>()
        .unwrap();
    for h in &heights {
        let flow = h["flow"].clone().cast::<strata_dsl::rhai::Map>();
        let field = flow["field"].clone().into_string().unwrap();
        let d = floats(h["h"].clone());
        let lifted = field
            .strip_prefix("lift ")
            .map(|f| f[1..].parse::<usize>().unwrap() - 1);
        for (k, d) in d.iter().enumerate() {
            let want = if lifted == Some(k) { 0.085 } else { 0.08 };
            // A finger lifted and swinging stays 8.5 cm out until it is lowered.
            let up = (field.starts_with("swing") || lifted.is_some()) && (d - 0.085).abs() < 1e-9;
            assert!((d - want).abs() < 1e-9 || up, "{field}: finger {k} at {d}");
        }
    }
    // The recording: a segment start per piece, the ball's frame turning by 0.5 rad.
    let bytes = std::fs::read(&mcap).unwrap();
    let (mut starts, mut first, mut last) = (0, None, None);
    let (mut plotted, mut worst) = (0, 0.0f64);
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        match m.channel.topic.as_str() {
            "/segment" if v["event"] == "start" => starts += 1,
            // The ball's errors from where the gait believes it, every tick: none with
            // exact kinematics.
            "/task_error" => {
                for l in v["levels"].as_array().unwrap() {
                    if l["task"].as_str().unwrap().starts_with("ball-") {
                        plotted += 1;
                        worst = worst.max(l["norm"].as_f64().unwrap());
                    }
                }
            }
            "/tf" => {
                if let Some(t) = v["transforms"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|t| t["child_frame_id"] == "ball")
                {
                    let r = &t["rotation"];
                    let f = |k: &str| r[k].as_f64().unwrap();
                    let q = nalgebra::UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
                        f("w"),
                        f("x"),
                        f("y"),
                        f("z"),
                    ));
                    first.get_or_insert(q);
                    last = Some(q);
                }
            }
            _ => {}
        }
    }
    assert_eq!(starts as i64, n);
    assert!(plotted > 100 && worst < 1e-9, "{plotted} {worst}");
    let (first, last) = (first.unwrap(), last.unwrap());
    assert!(
        (last.angle_to(&first) - 0.5).abs() < 1e-3,
        "{}",
        last.angle_to(&first)
    );
}
