//! Stacking: box `b` put down on box `a`, both movable (`scripts/stack.rhai`). `a`'s top
//! is a support contact, a surface on `a`'s link, so a placement on it follows `a`; while
//! `b` rests there `a` is locked. Checked against hand-derived numbers: the boxes are
//! 5 cm cubes, `a` rests 0.1 mm above the table (z = 0.0251) and `b` 0.1 mm above `a`'s
//! top, so `b`'s centre is 0.05 + 0.0001 m above `a`'s.

use crate::planning::{check_edges, run_scenario};
use crate::{file, root};
use nalgebra::DVector;
use std::time::Instant;
use strata_core::cell::Cell;
use strata_core::graph::{resting, Graph};
use strata_core::model::Data;
use strata_core::plan::{solve, Plan, Problem, SolveOptions};
use strata_dsl::api::{PlanRef, ProblemRef};
use strata_dsl::{Session, SessionOptions};

/// Centre of `b` over centre of `a` when stacked: a box height and the 0.1 mm gap.
const STACKED: f64 = 0.05 + 0.0001;

/// The surface `object` rests on at `q` (its name), if any.
fn rests_on(cell: &Cell, graph: &Graph, q: &DVector<f64>, object: &str) -> Option<String> {
    let mut data = Data::new(&cell.model);
    resting(&cell.model, graph, &mut data, q, object)
        .ok()
        .map(|r| graph.env_surfaces[r.env].name.clone())
}

/// Over 2001 evenly spaced times: wherever `b` rests on `a`'s top, `a` is where it is at
/// the next sample (to 1e-12: it is not moved at all). The number of samples where `b`
/// rests on `a`.
fn a_still_under_b(cell: &Cell, graph: &Graph, plan: &Plan) -> usize {
    let n = 2000;
    let mut on = 0;
    let q_at = |k: usize| plan.at(cell, plan.duration() * k as f64 / n as f64);
    let mut q = q_at(0);
    for k in 1..=n {
        let next = q_at(k);
        if rests_on(cell, graph, &q, "b").as_deref() == Some("a/top") {
            on += 1;
            let (p, p2) = (
                cell.object_pose(&q, "a").unwrap(),
                cell.object_pose(&next, "a").unwrap(),
            );
            assert!(
                (p.translation.vector - p2.translation.vector).norm() < 1e-12
                    && p.rotation.angle_to(&p2.rotation) < 1e-12,
                "`a` moves at t = {:.3} s while `b` rests on it",
                plan.duration() * k as f64 / n as f64
            );
        }
        q = next;
    }
    on
}

/// The end of a stacking plan: `b` exactly on `a` (the goal's numbers, derived by hand),
/// on `a`'s top by `resting`, `a` on the table.
fn check_stacked(cell: &Cell, problem: &Problem, plan: &Plan) {
    let graph = &problem.graph;
    check_edges(cell, problem, plan);
    let end = plan.at(cell, plan.duration());
    let (a, b) = (
        cell.object_pose(&end, "a").unwrap(),
        cell.object_pose(&end, "b").unwrap(),
    );
    let d = b.translation.vector - a.translation.vector;
    assert!(
        d.x.abs() < 1e-4 && d.y.abs() < 1e-4 && (d.z - STACKED).abs() < 1e-4,
        "b - a = {d:?}"
    );
    assert!((a.translation.z - 0.0251).abs() < 1e-9, "{a}");
    assert!((b.translation.z - 0.0752).abs() < 1e-4, "{b}");
    assert!(a.rotation.angle_to(&b.rotation) < 1e-4);
    assert_eq!(rests_on(cell, graph, &end, "b").as_deref(), Some("a/top"));
    assert_eq!(
        rests_on(cell, graph, &end, "a").as_deref(),
        Some("table/top")
    );
    assert!(a_still_under_b(cell, graph, plan) > 0, "b never rests on a");
}

#[test]
fn stacking_puts_b_on_a_and_a_stays_still_under_it() {
    let (s, problem, plan) = run_scenario("scripts/stack.rhai");
    let (problem, cell) = problem.reach().expect("a reach problem");
    let (plan, _) = plan.parts();
    let g = &problem.graph;
    // Two boxes, each one grasp (4 states): 9 states; the transit loop and per grasp 8
    // chain edges and a transfer loop: 19 edges.
    assert_eq!((g.states.len(), g.edges.len()), (9, 19));
    // `a/top` is both a face of `a` and a surface others are put on; `b` has only its
    // bottom, the table its top.
    let names = |v: &[strata_core::graph::ContactSurface]| {
        v.iter().map(|s| s.name.clone()).collect::<Vec<_>>()
    };
    assert_eq!(names(&g.env_surfaces), ["a/top", "table/top"]);
    assert_eq!(names(&g.object_surfaces), ["a/bottom", "b/bottom", "a/top"]);
    assert_eq!(g.env_surfaces[0].link, cell.object("a").unwrap().link);
    check_stacked(cell, problem, plan);
    let out = s.take_output().join("\n");
    assert!(
        out.contains("b rests on table/top at the start, on a/top in the goal"),
        "{out}"
    );
    assert!(out.contains("resting on a/top"), "{out}");
    // Deterministic per seed, to the bit.
    let options = SolveOptions {
        seed: 1,
        timeout: 30.0,
        ..Default::default()
    };
    assert_eq!(
        solve(cell, problem, &options).unwrap().segments,
        plan.segments
    );
}

#[test]
fn stacking_solves_over_seeds() {
    let (_, problem, _) = run_scenario("scripts/stack.rhai");
    let (problem, cell) = problem.reach().expect("a reach problem");
    let mut times = Vec::new();
    for seed in 3..=8 {
        let options = SolveOptions {
            seed,
            timeout: 60.0,
            ..Default::default()
        };
        let t = Instant::now();
        let plan = solve(cell, problem, &options).unwrap_or_else(|f| panic!("seed {seed}: {f}"));
        times.push(t.elapsed().as_secs_f64());
        check_stacked(cell, problem, &plan);
    }
    eprintln!("stacking, seeds 3 to 8: planned in {times:.2?} s");
}

/// The simulator runs the plan: `b` ends where the plan puts it, resting on `a`'s top.
#[test]
fn stacking_runs_on_the_simulator() {
    let (mut s, _, _) = run_scenario("scripts/stack.rhai");
    s.take_output();
    let src = r#"
        let run = cell.execute(plan, rules(#{ servo: false }), sim(#{}));
        print(run);
        let end = plan.at(plan.duration);
        [box_b.pose(run.final_q).distance(box_b.pose(end)),
         box_a.pose(run.final_q).distance(box_a.pose(end)),
         box_b.pose(run.final_q).z - box_a.pose(run.final_q).z,
         graph.resting(run.final_q, box_b)]
    "#;
    let v = s
        .eval("run.rhai", src)
        .unwrap_or_else(|d| panic!("{}", d.render(src)))
        .into_array()
        .unwrap();
    let out = s.take_output().join("\n");
    assert!(out.contains("completed"), "{out}");
    let f = |k: usize| v[k].as_float().unwrap();
    assert!(
        f(0) < 1e-3 && f(1) < 1e-3,
        "off the plan by {} and {} m: {out}",
        f(0),
        f(1)
    );
    assert!((f(2) - STACKED).abs() < 1e-3, "b is {} m over a", f(2));
    assert_eq!(v[3].to_string(), "a/top");
}

/// The stacking cell with `b` on `a` at (0.45, -0.2) in the start, `b` given a handle or
/// not, and `goal` (a script expression) as the goal.
fn locked_cell(b_handle: bool, goal: &str) -> String {
    let src = std::fs::read_to_string(file("scripts/stack.rhai")).unwrap();
    let cell_part = src.split("let graph = cell.graph();").next().unwrap();
    let cell_part = cell_part.replace(
        "let box_b = cell.object(\"b\", box(0.05, 0.05, 0.05), at(0.45, -0.2, 0.0251));",
        "let box_b = cell.object(\"b\", box(0.05, 0.05, 0.05), at(0.45, -0.2, 0.0752));",
    );
    let cell_part = if b_handle {
        cell_part
    } else {
        cell_part.replace(
            "for o in [box_a, box_b] {",
            "box_b.contact(\"bottom\", [[-h, -h, -h], [-h, h, -h], [h, h, -h], [h, -h, -h]]);\nfor o in [box_a] {",
        )
    };
    format!(
        "{cell_part}
let graph = cell.graph();
let home = [0.0, -PI / 2, PI / 2, -PI / 2, -PI / 2, 0.0];
let start = cell.config(#{{ ur5: home, a: at(0.45, -0.2, 0.0251), b: at(0.45, -0.2, 0.0752) }});
let goal = cell.config(#{{ ur5: home, {goal} }});
let problem = cell.problem(graph, start, goal);
"
    )
}

fn session() -> Session {
    Session::new(SessionOptions {
        script_dir: root().join("scripts"),
        capture_output: true,
        ..Default::default()
    })
}

/// `b` starts on `a`, and the goal moves `a` across the table: `a` is locked until `b` is
/// off, so the plan takes `b` first, and `a` never moves while `b` rests on it.
#[test]
fn a_box_with_another_on_it_is_locked_until_that_is_taken_off() {
    let mut s = session();
    let src = locked_cell(true, "a: at(0.45, 0.2, 0.0251), b: at(0.35, 0.0, 0.0251)")
        + "let plan = problem.solve(#{ seed: 1, timeout: 60.0 }); print(plan);";
    let _ = s
        .eval("locked.rhai", &src)
        .unwrap_or_else(|d| panic!("{}", d.render(&src)));
    let problem = s.scope.get_value::<ProblemRef>("problem").unwrap();
    let plan = s.scope.get_value::<PlanRef>("plan").unwrap();
    let (problem, cell) = problem.reach().unwrap();
    let (plan, _) = plan.parts();
    let g = &problem.graph;
    check_edges(cell, problem, plan);
    assert_eq!(
        rests_on(cell, g, &problem.start, "b").as_deref(),
        Some("a/top")
    );
    let first_grasp = plan
        .segments
        .iter()
        .find(|seg| seg.edge.ends_with("| f_01"))
        .expect("a grasp");
    assert_eq!(first_grasp.edge, "ur5/gripper > b/handle | f_01");
    assert!(a_still_under_b(cell, g, plan) > 0);
    // `a` does get moved (after `b` is off), to the goal.
    let end = plan.at(cell, plan.duration());
    let a = cell.object_pose(&end, "a").unwrap();
    assert!((a.translation.vector - nalgebra::Vector3::new(0.45, 0.2, 0.0251)).norm() < 1e-9);
    assert!(plan
        .segments
        .iter()
        .any(|seg| seg.edge.contains("a/handle")));
}

/// Without a handle on `b` nothing can take it off `a`: the search never grasps `a`, and
/// the report says why.
#[test]
fn a_locked_box_that_must_move_fails_saying_why() {
    let mut s = session();
    let src = locked_cell(false, "a: at(0.45, 0.2, 0.0251), b: at(0.45, 0.2, 0.0752)")
        + "let r = problem.try_solve(#{ seed: 1, max_iterations: 200 }); print(r.report); r";
    let r = s
        .eval("locked.rhai", &src)
        .unwrap_or_else(|d| panic!("{}", d.render(&src)));
    let r = r.cast::<rhai::Map>();
    assert!(!r["solved"].as_bool().unwrap());
    let out = s.take_output().join("\n");
    assert!(
        out.contains("ur5/gripper grasping a/handle: never tried (")
            && out.contains("times left out): `b` rests on `a/top`, and `a` is not taken while something rests on it (`b` would float)"),
        "{out}"
    );
    // Both trees hold `b` on `a`: every one of the 200 iterations is in `free` and
    // leaves the grasp of `a` out.
    assert!(out.contains("never tried (200 times left out)"), "{out}");
    assert!(
        out.contains("ur5/gripper > a/handle | f_pregrasp                0 /      0"),
        "{out}"
    );
}

#[test]
fn a_bad_contact_option_is_refused() {
    let mut s = session();
    let base = r#"
        let cell = cell("opts");
        let a = cell.object("a", box(0.05, 0.05, 0.05), at(0.45, 0.2, 0.0251));
        let h = 0.025;
    "#;
    for (opts, want) in [
        (
            "#{ suport: true }",
            "unknown contact option `suport`: use support",
        ),
        (
            "#{ support: 1 }",
            "contact option `support`: expected true or false, got i64",
        ),
    ] {
        let src = format!(
            "{base} a.contact(\"top\", [[-h, -h, h], [h, -h, h], [h, h, h], [-h, h, h]], {opts});"
        );
        let e = match s.eval("opts.rhai", &src) {
            Ok(_) => panic!("{opts} accepted"),
            Err(d) => d.render(&src),
        };
        assert!(e.contains(want), "{opts}: {e}");
    }
}
