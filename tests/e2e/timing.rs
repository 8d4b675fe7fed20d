//! Time parameterisation of plans: a straight piece against the closed form of the
//! time-optimal bang-coast-bang profile, a blended corner passed without stopping within
//! the limits (finite differences of `Plan::at` over the whole plan), plans saved before
//! blends existed sampled exactly as their trapezoids say, sampling that allocates
//! nothing, and the pick and place's plans against the least time its grasps allow.

use crate::{allocations, file};
use nalgebra::{DVector, Isometry3};
use strata_core::cell::{Base, Cell, CellBuilder};
use strata_core::model::urdf::UrdfOptions;
use strata_core::model::Data;
use strata_core::plan::{Plan, Segment};

/// The UR5 of `robots/` alone (6 coordinates, velocity limits 3.15 rad/s).
fn ur5() -> Cell {
    let mut b = CellBuilder::new("ur5 alone");
    b.robot(
        "ur5",
        &file("robots/ur5_gripper.urdf"),
        Base::Fixed(Isometry3::identity()),
        &UrdfOptions::default(),
    )
    .unwrap();
    b.build().unwrap()
}

/// A one-segment plan through `waypoints` with `blends`, timed under the URDF velocity
/// limits times `scale` and `acc` on every joint.
fn timed(cell: &Cell, waypoints: Vec<Vec<f64>>, blends: Vec<f64>, scale: f64, acc: f64) -> Plan {
    let vmax: Vec<f64> = cell
        .model
        .velocity_limits()
        .iter()
        .map(|v| v * scale)
        .collect();
    let amax = vec![acc; cell.model.nv()];
    let mut seg = Segment {
        edge: "move".into(),
        from: "free".into(),
        to: "free".into(),
        waypoints,
        times: Vec::new(),
        fractions: Vec::new(),
        blends,
        knots: Vec::new(),
        carried: Vec::new(),
        flow: None,
    };
    seg.retime(&cell.model, 0.0, &vmax, &amax);
    let plan = Plan {
        segments: vec![seg],
        q_names: cell.model.q_names().to_vec(),
        planning_time: 0.0,
        optimization_time: 0.0,
        seed: 0,
    };
    plan.validate().unwrap();
    plan.check(cell).unwrap();
    plan
}

/// Peak |q̇| / v and |q̈| / a over the whole plan, by central differences of `Plan::at`
/// (step 1e-4 s) at 20 000 instants, and the largest jump of q̇ between consecutive
/// instants divided by what the acceleration limit allows over that time.
fn peaks(cell: &Cell, plan: &Plan, vmax: f64, amax: f64) -> (f64, f64, f64) {
    let (h, n) = (1e-4, 20_000);
    let t_end = plan.duration();
    let (mut pv, mut pa, mut jump) = (0.0f64, 0.0f64, 0.0f64);
    let mut prev: Option<DVector<f64>> = None;
    for i in 0..=n {
        let t = (t_end * i as f64 / n as f64).clamp(h, t_end - h);
        let (a, b, c) = (plan.at(cell, t - h), plan.at(cell, t), plan.at(cell, t + h));
        let v = (&c - &a) / (2.0 * h);
        let acc = (&c - 2.0 * &b + &a) / (h * h);
        pv = pv.max(v.amax() / vmax);
        pa = pa.max(acc.amax() / amax);
        if let Some(p) = &prev {
            jump = jump.max((&v - p).amax() / (amax * t_end / n as f64));
        }
        prev = Some(v);
    }
    (pv, pa, jump)
}

#[test]
fn a_straight_piece_takes_the_time_optimal_bang_coast_bang_time() {
    let cell = ur5();
    let a = 3.0;
    let mut q0 = vec![0.0; 6];
    let mut q1 = vec![0.0; 6];
    // Joint 0 moves 5 rad and limits; joint 1 moves 2 rad alongside. d > v²/a = 3.31 rad:
    // accelerate, cruise at 3.15 rad/s, brake — T = d/v + v/a.
    q0[0] = -2.5;
    q1[0] = 2.5;
    q1[1] = 2.0;
    let plan = timed(&cell, vec![q0.clone(), q1.clone()], vec![], 1.0, a);
    let v = 3.15;
    let want = 5.0 / v + v / a;
    assert!(
        (plan.duration() - want).abs() < 1e-3 * want,
        "{} vs {want}",
        plan.duration()
    );
    // Half the velocity limits, 2.5 rad: d > v²/a = 0.83 rad, still cruising.
    q1[0] = 0.0;
    q1[1] = 0.5;
    let plan = timed(&cell, vec![q0.clone(), q1.clone()], vec![], 0.5, a);
    let v = 3.15 * 0.5;
    let want = 2.5 / v + v / a;
    assert!(
        (plan.duration() - want).abs() < 1e-3 * want,
        "{} vs {want}",
        plan.duration()
    );
    // 1.5 rad at the full limits: d < v²/a, never cruising — T = 2 √(d/a).
    q1[0] = -1.0;
    let plan = timed(&cell, vec![q0, q1], vec![], 1.0, a);
    let want = 2.0 * (1.5f64 / a).sqrt();
    assert!(
        (plan.duration() - want).abs() < 1e-3 * want,
        "{} vs {want}",
        plan.duration()
    );
    let (pv, pa, _) = peaks(&cell, &plan, 3.15, a);
    assert!(pv <= 1.0 + 1e-6 && pa <= 1.0 + 1e-6, "{pv} {pa}");
    assert!(pa > 0.999, "at the acceleration limit: {pa}");
}

#[test]
fn a_blended_corner_is_passed_without_stopping_within_the_limits() {
    let cell = ur5();
    let a = 3.0;
    // Joint 0 by 1.5 rad, then joint 1 by 1.5 rad: a right angle in joint space, blended
    // 0.1 rad from the corner (ℓ = δ / tan(α/4)).
    let w = vec![
        vec![0.0; 6],
        vec![1.5, 0.0, 0.0, 0.0, 0.0, 0.0],
        vec![1.5, 1.5, 0.0, 0.0, 0.0, 0.0],
    ];
    let ell = 0.1 / (std::f64::consts::PI / 8.0).tan();
    let plan = timed(&cell, w.clone(), vec![ell], 1.0, a);
    let sharp = timed(&cell, w.clone(), vec![0.0], 1.0, a);
    // Stopping at the corner: two rest-to-rest moves of 1.5 rad (d < v²/a), 2 √(d/a) each.
    let rest_to_rest = 2.0 * 2.0 * (1.5f64 / a).sqrt();
    assert!(
        (sharp.duration() - rest_to_rest).abs() < 1e-3 * rest_to_rest,
        "{}",
        sharp.duration()
    );
    assert!(
        plan.duration() < 0.95 * rest_to_rest,
        "blended {} s, rest-to-rest {rest_to_rest} s",
        plan.duration()
    );
    // The corner's time is the middle of its arc, passed moving.
    let seg = &plan.segments[0];
    assert_eq!(seg.times.len(), 3);
    let tc = seg.times[1];
    let h = 1e-4;
    let speed = (plan.at(&cell, tc + h) - plan.at(&cell, tc - h)).norm() / (2.0 * h);
    assert!(speed > 0.5, "at the corner: {speed} rad/s");
    // Within 0.1 rad of the corner there.
    let dev = (plan.at(&cell, tc) - DVector::from_column_slice(&w[1])).norm();
    assert!((dev - 0.1).abs() < 1e-6, "deviation {dev}");
    // Limits by finite differences over the whole plan: speeds within 1e-6, accelerations
    // within 1e-3 of the limits (the arc's grid keeps the latter near 1e-4), and q̇
    // continuous: no jump between instants beyond what the acceleration allows.
    let (pv, pa, jump) = peaks(&cell, &plan, 3.15, a);
    eprintln!(
        "right angle: {} s blended, {} s rest-to-rest; peaks {pv} v, {pa} a, jump {jump}",
        plan.duration(),
        sharp.duration()
    );
    assert!(pv <= 1.0 + 1e-6, "speed {pv} of the limit");
    assert!(pa <= 1.0 + 1e-3, "acceleration {pa} of the limit");
    assert!(jump <= 1.0 + 1e-3, "velocity jump {jump}");
    assert!(pa > 0.99, "time-optimal: at the limit somewhere ({pa})");
    // Two corners at other angles, six joints moving, unequal pieces, blends 0.3, 0.4 rad.
    let w = vec![
        vec![0.0, -1.0, 0.5, 0.2, 0.0, 0.0],
        vec![0.8, -0.4, 1.0, -0.3, 0.4, 0.0],
        vec![1.0, 0.9, 0.4, -0.6, 1.2, 0.0],
        vec![0.2, 1.2, -0.5, 0.1, 1.0, 0.3],
    ];
    let plan = timed(&cell, w.clone(), vec![0.3, 0.4], 1.0, a);
    let sharp = timed(&cell, w, vec![0.0, 0.0], 1.0, a);
    assert!(
        plan.duration() < sharp.duration(),
        "{} {}",
        plan.duration(),
        sharp.duration()
    );
    let (pv, pa, jump) = peaks(&cell, &plan, 3.15, a);
    eprintln!(
        "two corners: {} s blended, {} s rest-to-rest; peaks {pv} v, {pa} a, jump {jump}",
        plan.duration(),
        sharp.duration()
    );
    assert!(
        pv <= 1.0 + 1e-6 && pa <= 1.0 + 1e-3 && jump <= 1.0 + 1e-3,
        "{pv} {pa} {jump}"
    );
}

/// A plan file as saved before blends existed: no `blends`, no `knots`; each piece a
/// trapezoid of acceleration fraction r. Sampled against the trapezoid's closed form.
#[test]
fn plans_saved_before_blends_play_their_trapezoids() {
    let cell = ur5();
    let names: Vec<String> = cell.model.q_names().to_vec();
    let json = format!(
        r#"{{"segments": [{{"edge": "move", "from": "free", "to": "free",
            "waypoints": [[0, 0, 0, 0, 0, 0], [1, 0.5, 0, 0, 0, 0], [1, 1.5, 0, 0, 0, 0]],
            "times": [0.0, 2.0, 3.0], "fractions": [0.25, 0.5], "carried": null}}],
            "q_names": {names:?}, "planning_time": 0.1, "optimization_time": 0.0, "seed": 3}}"#
    );
    let plan = Plan::from_json(&json).unwrap();
    plan.check(&cell).unwrap();
    assert!(plan.segments[0].knots.is_empty() && plan.segments[0].blends.is_empty());
    // Written back, still without the new fields.
    assert!(!plan.to_json().contains("knots") && !plan.to_json().contains("blends"));
    // The fraction done at u of a piece with ramps r: u²/(2r(1−r)) accelerating, then
    // linear at 1/(1−r), mirrored braking.
    let done = |u: f64, r: f64| {
        let v = 1.0 / (1.0 - r);
        if u < r {
            0.5 * v * u * u / r
        } else if u <= 1.0 - r {
            0.5 * v * r + v * (u - r)
        } else {
            1.0 - 0.5 * v * (1.0 - u).powi(2) / r
        }
    };
    for i in 0..=300 {
        let t = 3.0 * i as f64 / 300.0;
        let q = plan.at(&cell, t);
        let want = if t <= 2.0 {
            let f = done(t / 2.0, 0.25);
            [f, 0.5 * f]
        } else {
            [1.0, 0.5 + done(t - 2.0, 0.5)]
        };
        assert!(
            (q[0] - want[0]).abs() < 1e-12 && (q[1] - want[1]).abs() < 1e-12,
            "t = {t}: {} {} vs {want:?}",
            q[0],
            q[1]
        );
    }
}

#[test]
fn sampling_a_plan_into_a_buffer_allocates_nothing() {
    let cell = ur5();
    let w = vec![
        vec![0.0; 6],
        vec![1.0, 0.2, 0.0, 0.0, 0.0, 0.0],
        vec![1.2, 1.0, 0.3, 0.0, 0.0, 0.0],
    ];
    let plan = timed(&cell, w, vec![0.2], 1.0, 3.0);
    let mut data = Data::new(&cell.model);
    let mut q = DVector::zeros(cell.model.nq());
    plan.at_into(&cell, &mut data, 0.3, &mut q);
    let before = allocations();
    for i in 0..1000 {
        plan.at_into(
            &cell,
            &mut data,
            plan.duration() * i as f64 / 1000.0,
            &mut q,
        );
    }
    assert_eq!(allocations() - before, 0);
}

/// A plan file saved by strata before blends existed (pick_and_place.rhai, seed 1: 11
/// segments of trapezoids, the box carried) loads and samples to what that strata printed
/// for it, to the bit.
#[test]
fn a_plan_file_saved_before_blends_plays_as_it_did() {
    use strata_dsl::{Session, SessionOptions};
    let mut s = Session::new(SessionOptions {
        script_dir: crate::root(),
        capture_output: true,
        ..Default::default()
    });
    let src = std::fs::read_to_string(file("scripts/pick_and_place.rhai")).unwrap();
    let cut = src.find("let plan = problem.solve").unwrap();
    let _ = s
        .eval("pick_and_place.rhai", &src[..cut])
        .unwrap_or_else(|d| panic!("{d}"));
    let out = s
        .eval(
            "load.rhai",
            r#"let p = cell.load_plan("tests/fixtures/plan_before_blends.json");
let out = [p.duration];
for i in 0..=40 { out.push(p.at(p.duration * i.to_float() / 40.0).to_array()); }
out"#,
        )
        .unwrap_or_else(|d| panic!("{d}"));
    let out = out.into_array().unwrap();
    let want: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(file("tests/fixtures/plan_before_blends_samples.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(
        out[0].as_float().unwrap(),
        want["duration"].as_f64().unwrap()
    );
    let samples = want["samples"].as_array().unwrap();
    assert_eq!(out.len(), samples.len() + 1);
    for (i, (got, want)) in out[1..].iter().zip(samples).enumerate() {
        let got: Vec<f64> = got
            .clone()
            .into_array()
            .unwrap()
            .into_iter()
            .map(|v| v.as_float().unwrap())
            .collect();
        let want: Vec<f64> = want
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(got, want, "sample {i}");
    }
}

/// `scripts/pick_and_place.rhai`, seeds 1 to 5, with and without the shortcut (without it,
/// seeds 3, 4 and 5 keep blended corners): every plan runs open loop on a fault-free
/// simulator at 1 kHz in its own time, the arm ending on the plan's end and the box where
/// the plan puts it.
#[test]
fn pick_and_place_plans_of_seeds_1_to_5_execute_as_planned() {
    use strata_core::exec::RunStatus;
    use strata_core::plan::{solve, SolveOptions};
    let (_, problem, _) = crate::planning::run_scenario("scripts/pick_and_place.rhai");
    let (problem, cell) = problem.reach().unwrap();
    let robot = &cell.robot("ur5").unwrap().q_indices;
    let mut blended = 0;
    for seed in 1..=5 {
        for optimize in [false, true] {
            let o = SolveOptions {
                seed,
                optimize,
                ..Default::default()
            };
            let plan = solve(cell, problem, &o).unwrap();
            blended += plan
                .segments
                .iter()
                .flat_map(|s| &s.blends)
                .filter(|&&b| b > 0.0)
                .count();
            let r = crate::exec::run_open_loop(cell, &problem.graph, &plan);
            assert_eq!(r.status, RunStatus::Completed, "seed {seed}");
            assert!(
                (r.duration - plan.duration()).abs() < 0.05,
                "seed {seed}: ran {} s for a {} s plan",
                r.duration,
                plan.duration()
            );
            let end = plan.at(cell, plan.duration());
            let q = &r.final_q;
            let off = robot
                .iter()
                .map(|&i| (q[i] - end[i]).abs())
                .fold(0.0, f64::max);
            assert!(
                off < 1e-3,
                "seed {seed}: the arm ends {off} rad off the plan"
            );
            let q = DVector::from_column_slice(q);
            let (b, want) = (
                cell.object_pose(&q, "box").unwrap(),
                cell.object_pose(&end, "box").unwrap(),
            );
            assert!(
                (b.translation.vector - want.translation.vector).norm() < 2e-3,
                "seed {seed}: {b} vs {want}"
            );
        }
    }
    assert!(blended >= 3, "{blended} blended corners");
}

/// Pick and place, seeds 1–5: the robot stops only where a grasp's chain needs it (at a
/// pre-grasp, on the handle, lifted, put down, retreated) and at the plan's ends. Where a
/// transit passes into a grasp's first step, or a transfer into a release, it goes on
/// moving: the segment ends at a path speed above zero, the next starts at that speed,
/// and the arm's velocity is the same on both sides (finite differences of `Plan::at`),
/// within the limits over the whole plan (3.15 rad/s, 3 rad/s²).
#[test]
fn pick_and_place_passes_from_transit_into_a_grasp_without_stopping() {
    use strata_core::graph::StateKind;
    use strata_core::plan::{solve, SolveOptions};
    let (_, problem, _) = crate::planning::run_scenario("scripts/pick_and_place.rhai");
    let (problem, cell) = problem.reach().unwrap();
    let robot = cell.robot("ur5").unwrap().q_indices.clone();
    let arm = |q: &DVector<f64>| DVector::from_iterator(robot.len(), robot.iter().map(|&i| q[i]));
    let kind = |name: &str| problem.graph.states[problem.graph.state(name).unwrap()].kind;
    let mut passed = 0;
    for seed in 1..=5 {
        let o = SolveOptions {
            seed,
            ..Default::default()
        };
        let plan = solve(cell, problem, &o).unwrap();
        plan.check(cell).unwrap();
        for (k, w) in plan.segments.windows(2).enumerate() {
            let (a, b) = (&w[0], &w[1]);
            assert!(
                (a.end_speed() - b.start_speed()).abs() < 1e-9,
                "seed {seed}, segment {k}"
            );
            let at = kind(&a.to);
            let h = 1e-4;
            let t = a.end();
            let left = (arm(&plan.at(cell, t)) - arm(&plan.at(cell, t - h))) / h;
            let right = (arm(&plan.at(cell, t + h)) - arm(&plan.at(cell, t))) / h;
            if matches!(at, StateKind::Free | StateKind::Grasped) && a.end_speed() > 0.0 {
                passed += 1;
                // q̇ changes by at most a h on either side of the instant.
                assert!(
                    (&left - &right).amax() < 2.0 * 3.0 * h + 1e-6,
                    "seed {seed}: q̇ jumps at the end of segment {k} `{}`: {left} vs {right}",
                    a.edge
                );
                assert!(
                    left.amax() > 0.05,
                    "seed {seed}: at rest at the end of segment {k}: {left}"
                );
            } else {
                assert_eq!(a.end_speed(), 0.0, "seed {seed}, segment {k} `{}`", a.edge);
                // At rest: the arm moves at most ½ a h² in h on either side.
                assert!(
                    left.amax() < 3.0 * h && right.amax() < 3.0 * h,
                    "seed {seed}, segment {k}: {left} {right}"
                );
                if !matches!(at, StateKind::Free | StateKind::Grasped) {
                    assert!(
                        matches!(
                            at,
                            StateKind::Pregrasp | StateKind::Intersec | StateKind::Preplace
                        ),
                        "{at:?}"
                    );
                }
            }
        }
        // Speeds and accelerations of the arm over the whole plan.
        let (n, h) = (20_000, 1e-4);
        let (mut pv, mut pa) = (0.0f64, 0.0f64);
        for i in 0..=n {
            let t = (plan.duration() * i as f64 / n as f64).clamp(h, plan.duration() - h);
            let (q0, q1, q2) = (
                arm(&plan.at(cell, t - h)),
                arm(&plan.at(cell, t)),
                arm(&plan.at(cell, t + h)),
            );
            pv = pv.max(((&q2 - &q0) / (2.0 * h)).amax() / 3.15);
            pa = pa.max(((&q2 - 2.0 * &q1 + &q0) / (h * h)).amax() / 3.0);
        }
        assert!(pv <= 1.0 + 1e-6, "seed {seed}: speed {pv} of the limit");
        assert!(
            pa <= 1.0 + 2e-3,
            "seed {seed}: acceleration {pa} of the limit"
        );
    }
    // Each plan has at least two such passes: into the grasp, into the release.
    assert!(passed >= 10, "{passed} segment ends passed moving");
}

/// A plan file whose segments disagree on the speed where one passes into the next is
/// refused, naming the segment: sampled, the arm would jump in speed.
#[test]
fn a_plan_file_with_a_speed_jump_between_segments_is_refused() {
    let cell = ur5();
    let w = |x: f64| {
        let mut q = vec![0.0; 6];
        q[0] = x;
        q
    };
    // One straight move of 1 rad at 1 rad/s² cut in the middle: 0.5 rad each side,
    // the cut passed at √(2 a s) = 1 rad/s after 1 s.
    let seg = |from: f64, to: f64, knots: Vec<[f64; 3]>, start: f64| Segment {
        edge: "move".into(),
        from: "free".into(),
        to: "free".into(),
        waypoints: vec![w(from), w(to)],
        times: vec![start, start + knots.last().unwrap()[0]],
        fractions: vec![0.5],
        blends: vec![],
        knots,
        carried: vec![],
        flow: None,
    };
    let plan = |v_end: f64| Plan {
        segments: vec![
            seg(0.0, 0.5, vec![[0.0, 0.0, 0.0], [1.0, 0.5, v_end]], 0.0),
            seg(0.5, 1.0, vec![[0.0, 0.0, 1.0], [1.0, 0.5, 0.0]], 1.0),
        ],
        q_names: cell.model.q_names().to_vec(),
        planning_time: 0.0,
        optimization_time: 0.0,
        seed: 0,
    };
    let ok = plan(1.0);
    ok.validate().unwrap();
    ok.check(&cell).unwrap();
    // In the middle, 1 rad/s; a quarter in, √(2 · 0.25) rad/s.
    let h = 1e-5;
    let v = (ok.at(&cell, 1.0 + h)[0] - ok.at(&cell, 1.0 - h)[0]) / (2.0 * h);
    assert!((v - 1.0).abs() < 1e-4, "{v}");
    let t = 0.5f64.sqrt();
    let v = (ok.at(&cell, t + h)[0] - ok.at(&cell, t - h)[0]) / (2.0 * h);
    assert!((v - t).abs() < 1e-4, "{v}");
    // The first ends at rest (accelerating, then braking), the second starts at 1 rad/s.
    let mut bad = plan(0.0);
    bad.segments[0].knots = vec![[0.0, 0.0, 0.0], [1.0, 0.25, 0.5], [2.0, 0.5, 0.0]];
    bad.segments[0].times[1] = 2.0;
    bad.segments[1].times = vec![2.0, 3.0];
    let e = bad.validate().unwrap_err().to_string();
    assert!(
        e.contains("segment 0: knots[2]: the segment ends at path speed 0")
            && e.contains("jump in speed"),
        "{e}"
    );
    // The last segment must end at rest.
    let mut bad = plan(1.0);
    bad.segments[1].knots[1] = [0.5, 0.5, 1.0];
    bad.segments[1].times[1] = 1.5;
    let e = bad.validate().unwrap_err().to_string();
    assert!(
        e.contains("segment 1: knots[1]: the segment ends at path speed 1"),
        "{e}"
    );
    assert!(e.contains("the plan is at rest"), "{e}");
    // Same speeds, but the second goes back the other way: refused by the cell check.
    let mut back = plan(1.0);
    back.segments[1].waypoints = vec![w(0.5), w(0.0)];
    back.validate().unwrap();
    let e = back.check(&cell).unwrap_err().to_string();
    assert!(e.contains("segment 0 ends moving"), "{e}");
}

/// Time from rest to rest over `d` (rad or m) under speed `v` and acceleration `a`: the
/// bang-bang or bang-coast-bang profile, the least time any timing can take.
fn rest_to_rest(d: f64, v: f64, a: f64) -> f64 {
    if d <= v * v / a {
        2.0 * (d / a).sqrt()
    } else {
        d / v + v / a
    }
}

/// How short any plan of the pick and place can be, against the plans made. The handle
/// fixes the gripper's pose at the grasp and at the release, so each is one of the arm's
/// IK solutions there (gathered here by pose goals from 200 random arms), and the arm is at
/// rest at both (the fingers close and open). Between two rests every joint covers at
/// least its displacement, which takes at least its rest-to-rest time: the sum of the
/// slowest joint's times over home → grasp → release → home, least over every pair of
/// solutions, bounds every plan whatever its path. With the grasp chain's other rests (the
/// pre-grasp, lifted, put down, retreated, solved on the grasp's own branch) the bound is
/// the one the planner's own plans (seeds 1–5) are held to: measured 6.47 s and 7.96 s
/// (two IK solutions at each place are free of the table and within limits), the plans
/// 8.07–8.60 s.
#[test]
fn no_pick_and_place_plan_is_shorter_than_its_grasps_allow() {
    use rand::{RngExt, SeedableRng};
    use strata_core::model::Anchor;
    use strata_core::plan::{pose_goal, solve, PoseGoalOptions, SolveOptions};
    let (_, problem, _) = crate::planning::run_scenario("scripts/pick_and_place.rhai");
    let (problem, cell) = problem.reach().unwrap();
    let graph = &problem.graph;
    let arm = cell.robot("ur5").unwrap().q_indices.clone();
    let vmax = cell.model.velocity_limits();
    let acc = SolveOptions::default().acceleration;
    let g = graph
        .grippers
        .iter()
        .find(|g| g.name == "ur5/gripper")
        .unwrap();
    let h = graph
        .handles
        .iter()
        .find(|h| h.name == "box/handle")
        .unwrap();
    let gripper = Anchor {
        link: g.link,
        offset: g.frame,
    };
    // The least time between two rests at `x` and `y` under acceleration `acc`.
    let hop_at = |acc: f64, x: &DVector<f64>, y: &DVector<f64>| {
        arm.iter()
            .map(|&i| rest_to_rest((y[i] - x[i]).abs(), vmax[i], acc))
            .fold(0.0, f64::max)
    };
    let one = PoseGoalOptions {
        seed: 1,
        attempts: 1,
        solutions: 1,
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    // Per IK solution of the grasp: (pre-grasp, grasp, lifted), on that solution's branch.
    let mut chains = |q: &DVector<f64>| {
        let handle = cell.object_pose(q, "box").unwrap() * h.frame;
        let lifted = Isometry3::translation(0.0, 0.0, h.clearance) * handle;
        let pre = handle * h.pregrasp(g);
        // The box out of the way: its own gripper touches it at the grasp, where the
        // planner lets it.
        let mut q = q.clone();
        let b = cell
            .objects
            .iter()
            .find(|o| o.name == "box")
            .unwrap()
            .q_index;
        q[b + 2] = 5.0;
        let mut found: Vec<[DVector<f64>; 3]> = Vec::new();
        for _ in 0..200 {
            let mut near = q.clone();
            for &i in &arm {
                near[i] = rng.random_range(-3.1..3.1);
            }
            let Ok(grasp) = pose_goal(cell, &gripper, &handle, &near, &one) else {
                continue;
            };
            if found.iter().any(|c| (&c[1] - &grasp).amax() < 1e-3) {
                continue;
            }
            let (Ok(p), Ok(l)) = (
                pose_goal(cell, &gripper, &pre, &grasp, &one),
                pose_goal(cell, &gripper, &lifted, &grasp, &one),
            ) else {
                continue;
            };
            found.push([p, grasp, l]);
        }
        found
    };
    let (picks, places) = (chains(&problem.start), chains(&problem.goal));
    assert!(
        picks.len() >= 2 && places.len() >= 2,
        "{} {}",
        picks.len(),
        places.len()
    );
    let home = &problem.start;
    let bounds = |acc: f64| {
        let hop = |x, y| hop_at(acc, x, y);
        let (mut rests, mut chain) = (f64::INFINITY, f64::INFINITY);
        for [p, gq, l] in &picks {
            for [p2, gq2, l2] in &places {
                rests = rests.min(hop(home, gq) + hop(gq, gq2) + hop(gq2, home));
                chain = chain.min(
                    hop(home, p)
                        + hop(p, gq)
                        + hop(gq, l)
                        + hop(l, l2)
                        + hop(l2, gq2)
                        + hop(gq2, p2)
                        + hop(p2, home),
                );
            }
        }
        (rests, chain)
    };
    let (rests, chain) = bounds(acc);
    // At the 5 rad/s² of the UR's own MoveIt configuration, still above 6 s.
    let (rests5, chain5) = bounds(5.0);
    eprintln!("at 5 rad/s²: {rests5:.3} s, {chain5:.3} s with the chain");
    assert!(chain5 > 6.0, "{chain5}");
    eprintln!(
        "{} grasp and {} release solutions; at least {rests:.3} s, {chain:.3} s with the chain",
        picks.len(),
        places.len()
    );
    // Hand-derived for the branch of the home posture: the wrist's last joint turns 2.4,
    // 5.3 and 2.9 rad, 1.8 + 2.7 + 1.9 s at 3 rad/s² and 3.15 rad/s.
    assert!(
        rests > 6.3 && rests < 6.7,
        "grasp and release alone: {rests} s"
    );
    assert!(chain > rests + 0.5, "with the chain's rests: {chain} s");
    for seed in 1..=5 {
        let o = SolveOptions {
            seed,
            ..Default::default()
        };
        let d = solve(cell, problem, &o).unwrap().duration();
        eprintln!("seed {seed}: {d:.3} s");
        assert!(
            d >= chain && d < 1.1 * chain,
            "seed {seed}: {d} s against at least {chain} s"
        );
    }
}
