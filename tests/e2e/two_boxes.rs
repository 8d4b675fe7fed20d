//! Two grippers, each carrying its own object: `scripts/two_boxes.rhai` asks for both
//! boxes held at once (its goal lies in the state where each arm holds its box), so the
//! plan must go through states that hold grasps of two different objects, carry both
//! along one segment, and check every collision of them (the boxes against each other
//! included). Checked as the other planning tests check a plan.

use crate::handover::{check_dense, check_segment_ends, state_error};
use crate::planning::run_scenario;
use strata_core::cell::Cell;
use strata_core::graph::Graph;
use strata_core::graph::Grasp;
use strata_core::model::Data;
use strata_core::plan::{solve, Plan, Problem, SolveOptions};

/// The objects whose handles the grasps hold (handles on the environment left out).
fn objects_of<'g>(graph: &'g Graph, grasps: &[Grasp]) -> Vec<&'g str> {
    let mut out: Vec<&str> = grasps
        .iter()
        .filter(|g| !graph.handles[g.handle].fixed)
        .map(|g| graph.handles[g.handle].object.as_str())
        .collect();
    out.sort();
    out.dedup();
    out
}

/// The checks of a plan where grippers may carry different objects at once: real edges
/// that follow on, every constraint of a segment's states at its ends and of the state
/// it lies in along it (200 samples), resting objects still, the carried objects the
/// ones its state holds, no collision but of an object with the table or with a gripper
/// that takes or holds it. The number of segments that carry two objects.
fn check_multi_carry_plan(cell: &Cell, problem: &Problem, plan: &Plan) -> usize {
    let graph = &problem.graph;
    let edges = crate::planning::check_edges(cell, problem, plan);
    let mut kin = Data::new(&cell.model);
    let mut data = cell.data();
    let mut both = 0;
    for (k, (seg, &e)) in plan.segments.iter().zip(&edges).enumerate() {
        let edge = &graph.edges[e];
        let first = check_segment_ends(cell, graph, &mut kin, k, seg, edge);
        let along = graph.states[edge.along].grasps();
        let held = objects_of(graph, &along);
        let movable: Vec<Grasp> = along
            .iter()
            .copied()
            .filter(|&Grasp { handle: h, .. }| !graph.handles[h].fixed)
            .collect();
        let mut carried: Vec<&str> = seg
            .carried
            .iter()
            .map(|c| {
                let o = cell.objects.iter().find(|o| o.q_index == c.0);
                o.expect("a carried object of the cell").name.as_str()
            })
            .collect();
        carried.sort();
        assert_eq!(
            carried, held,
            "segment {k} `{}`: carried as its state holds",
            seg.edge
        );
        if carried.len() == 2 {
            both += 1;
        }
        // A gripper may touch an object it takes, holds or lets go of on this segment.
        let mut touching: Vec<(String, &str)> = Vec::new();
        for s in [edge.from, edge.to, edge.along] {
            let st = &graph.states[s];
            for &Grasp {
                gripper: g,
                handle: h,
            } in st.grasps().iter().chain(st.grasp.iter())
            {
                let robot = graph.grippers[g].name.split('/').next().unwrap();
                touching.push((format!("{robot}/gripper"), graph.handles[h].object.as_str()));
            }
        }
        let allowed = |a: &str, b: &str| {
            (held.contains(&a) || cell.objects.iter().any(|o| o.name == a))
                && (b == "table"
                    || touching
                        .iter()
                        .any(|(prefix, o)| *o == a && b.starts_with(prefix.as_str())))
        };
        check_dense(
            cell,
            graph,
            plan,
            (&mut kin, &mut data),
            (k, seg),
            (&movable, &held, &first),
            &allowed,
        );
    }
    both
}

/// Whether `state` holds grasps of two different objects.
fn two_objects(graph: &Graph, state: usize) -> bool {
    objects_of(graph, &graph.states[state].grasps()).len() == 2
}

#[test]
fn two_boxes_plan_carries_both_and_is_checked() {
    let (s, problem, plan) = run_scenario("scripts/two_boxes.rhai");
    let (problem, cell) = problem.reach().expect("a reach problem");
    let (plan, _) = plan.parts();
    let g = &problem.graph;
    // free; each arm's chain from free (2 × 4); the pair state; the chain into it from
    // either one-grasp state (2 × 3). Edges: the transit loop, 2 × (4 both ways + a
    // transfer loop), the first chain into the pair (4 both ways + its loop), the second (4
    // both ways).
    assert_eq!((g.states.len(), g.edges.len()), (16, 36));
    let pair = g
        .state("a/gripper grasps left/top : b/gripper grasps right/top")
        .unwrap();
    assert_eq!(problem.goal_state, pair);
    let both = check_multi_carry_plan(cell, problem, plan);
    assert!(both >= 1, "no segment carries both boxes");
    let visits = plan
        .segments
        .iter()
        .filter(|s| two_objects(g, g.state(&s.to).unwrap()))
        .count();
    assert!(visits >= 1, "the plan never holds both boxes");
    assert_eq!(plan.segments.last().unwrap().to, g.states[pair].name);
    // At the goal each box hangs in its gripper, well above the table (it starts with
    // its centre 2.51 cm up), and the boxes are apart.
    let end = plan.at(cell, plan.duration());
    let (l, r) = (
        cell.object_pose(&end, "left").unwrap(),
        cell.object_pose(&end, "right").unwrap(),
    );
    assert!(l.translation.z > 0.3 && r.translation.z > 0.3, "{l} {r}");
    assert!((l.translation.vector - r.translation.vector).norm() > 0.5);
    let out = s.take_output().join("\n");
    assert!(out.contains("Graph: 16 states, 36 edges"), "{out}");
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
fn two_boxes_solves_over_seeds() {
    let (_, problem, _) = run_scenario("scripts/two_boxes.rhai");
    let (problem, cell) = problem.reach().expect("a reach problem");
    for seed in 2..=6 {
        let options = SolveOptions {
            seed,
            timeout: 60.0,
            ..Default::default()
        };
        let plan = solve(cell, problem, &options).unwrap_or_else(|f| panic!("seed {seed}: {f}"));
        assert!(
            check_multi_carry_plan(cell, problem, &plan) >= 1,
            "seed {seed}"
        );
    }
}

/// The simulator carries both boxes with their grippers: each ends where the plan puts
/// it, in the air.
#[test]
fn two_boxes_plan_runs_on_the_simulator() {
    let (mut s, _, _) = run_scenario("scripts/two_boxes.rhai");
    s.take_output();
    let src = r#"
        let run = cell.execute(plan, rules(#{ servo: false }), sim(#{}));
        print(run);
        let end = plan.at(plan.duration);
        [left.pose(run.final_q).distance(left.pose(end)),
         right.pose(run.final_q).distance(right.pose(end)),
         left.pose(run.final_q).z, right.pose(run.final_q).z]
    "#;
    let v: Vec<f64> = s
        .eval("run.rhai", src)
        .unwrap_or_else(|d| panic!("{}", d.render(src)))
        .into_array()
        .unwrap()
        .iter()
        .map(|x| x.as_float().unwrap())
        .collect();
    let out = s.take_output().join("\n");
    assert!(out.contains("completed"), "{out}");
    assert!(
        v[0] < 1e-3 && v[1] < 1e-3,
        "boxes off the plan by {} and {} m: {out}",
        v[0],
        v[1]
    );
    assert!(
        v[2] > 0.3 && v[3] > 0.3,
        "a box was dropped: z {} {}",
        v[2],
        v[3]
    );
}

/// A goal state must be a grasped state where each gripper holds its own object.
#[test]
fn a_goal_state_is_checked() {
    let (_, problem, _) = run_scenario("scripts/two_boxes.rhai");
    let (problem, cell) = problem.reach().expect("a reach problem");
    let (g, start, goal) = (&problem.graph, &problem.start, &problem.goal);
    let bad = |state: &str| {
        Problem::in_state(cell, g.clone(), start.clone(), goal.clone(), state)
            .unwrap_err()
            .to_string()
    };
    assert!(bad("free").contains("goal state `free`"), "{}", bad("free"));
    assert!(bad("a/gripper > left/top | f_pregrasp").contains("grasped state"));
    assert!(bad("nowhere").contains("nowhere"));
    // One box held, the other resting where the goal has it: accepted, and the held box
    // is put in its gripper.
    let one = Problem::in_state(
        cell,
        g.clone(),
        start.clone(),
        start.clone(),
        "a/gripper grasps left/top",
    )
    .unwrap();
    let q = &one.goal;
    let err = state_error(cell, g, &mut Data::new(&cell.model), q, one.goal_state);
    assert!(err < 1e-9, "{err:e}");
}

/// With both boxes to be moved apart and put down (a goal in `free`), the plan takes
/// each box with its own arm, carries both at once, and puts one down while the other
/// stays held (a release of one of two grasps) — the grasp chain of a second box goes on
/// from the first, so every seed passes through the two-object state. The simulator puts
/// both boxes where the plan does.
#[test]
fn two_boxes_moved_apart_release_one_of_two() {
    let (mut s, _, _) = run_scenario("scripts/two_boxes.rhai");
    s.take_output();
    let src = r#"
        let goal = cell.config(#{ a: home, b: home, left: at(0.3, -0.55, 0.0251), right: at(0.3, 0.55, 0.0251) });
        let apart = cell.problem(graph, start, goal);
        let plan = apart.solve(#{ seed: 1, timeout: 30.0 });
        let run = cell.execute(plan, rules(#{ servo: false }), sim(#{}));
        print(run);
        [apart, plan, left.pose(run.final_q).distance(at(0.3, -0.55, 0.0251)),
         right.pose(run.final_q).distance(at(0.3, 0.55, 0.0251))]
    "#;
    let out = s
        .eval("apart.rhai", src)
        .unwrap_or_else(|d| panic!("{}", d.render(src)))
        .into_array()
        .unwrap();
    let text = s.take_output().join("\n");
    assert!(text.contains("completed"), "{text}");
    let problem = out[0].clone().cast::<strata_dsl::api::ProblemRef>();
    let plan = out[1].clone().cast::<strata_dsl::api::PlanRef>();
    let (problem, cell) = problem.reach().expect("a reach problem");
    let (plan, _) = plan.parts();
    let (l, r) = (out[2].as_float().unwrap(), out[3].as_float().unwrap());
    assert!(
        l < 1e-3 && r < 1e-3,
        "boxes off the goal by {l} and {r} m: {text}"
    );
    let g = &problem.graph;
    assert_eq!(problem.goal_state, 0);
    let check = |plan: &Plan, seed: u64| {
        assert!(
            check_multi_carry_plan(cell, problem, plan) >= 1,
            "seed {seed}: never carries both"
        );
        // Out of the two-object state by a release: one box put down, the other held.
        let release = plan.segments.iter().find(|s| {
            let (from, to) = (g.state(&s.from).unwrap(), g.state(&s.to).unwrap());
            two_objects(g, from)
                && g.states[from].kind == strata_core::graph::StateKind::Grasped
                && g.states[to].kind == strata_core::graph::StateKind::Preplace
        });
        let release = release.unwrap_or_else(|| panic!("seed {seed}: no release of one of two"));
        assert_eq!(
            release.carried.len(),
            2,
            "seed {seed}: both carried while one is lowered"
        );
    };
    check(plan, 1);
    for seed in 2..=4 {
        let options = SolveOptions {
            seed,
            timeout: 60.0,
            ..Default::default()
        };
        let plan = solve(cell, problem, &options).unwrap_or_else(|f| panic!("seed {seed}: {f}"));
        check(&plan, seed);
    }
}

/// Collision checks carry every held object with its gripper and check the carried
/// objects against each other: `left` carried by `a` over the table, `right` carried by
/// `b` onto it.
#[test]
fn carried_objects_are_checked_against_each_other() {
    use strata_core::collision::{Attachment, PathValidation};
    use strata_core::model::forward_kinematics;
    let (_, problem, _) = run_scenario("scripts/two_boxes.rhai");
    let (problem, cell) = problem.reach().expect("a reach problem");
    let g = &problem.graph;
    let q0 = problem.start.clone();
    let link = |gripper: &str| g.grippers.iter().find(|x| x.name == gripper).unwrap().link;
    let (la, lb) = (link("a/gripper"), link("b/gripper"));
    let geoms = |object: &str| -> Vec<usize> {
        let l = cell.object(object).unwrap().link;
        (0..cell.model.geometries.len())
            .filter(|&i| cell.model.geometries[i].link == l)
            .collect()
    };
    // Arm `b` turned at the shoulder towards `a`'s side.
    let b_pan = cell
        .model
        .q_names()
        .iter()
        .position(|n| n.starts_with("b/"))
        .unwrap();
    let mut q1 = q0.clone();
    q1[b_pan] -= 0.6;
    let mut kin = Data::new(&cell.model);
    forward_kinematics(&cell.model, &mut kin, &q0);
    let over = nalgebra::Isometry3::translation(0.45, 0.0, 0.4);
    let left = Attachment {
        link: la,
        offset: kin.link_poses[la].inverse() * over,
        geometries: geoms("left"),
    };
    // `right` in `b`'s gripper ends 2 cm from `left` when `b` has turned.
    forward_kinematics(&cell.model, &mut kin, &q1);
    let right = Attachment {
        link: lb,
        offset: kin.link_poses[lb].inverse() * nalgebra::Isometry3::translation(0.45, 0.02, 0.4),
        geometries: geoms("right"),
    };
    let mut data = cell.data();
    let none = |_: usize, _: usize| false;
    let pair_of = |(x, y): (usize, usize)| {
        let mut names = [cell.model.geometries[x].link, cell.model.geometries[y].link]
            .map(|l| cell.model.links()[l].name.clone());
        names.sort();
        names
    };
    let boxes = ["left".to_string(), "right".to_string()];
    let both = [left.clone(), right.clone()];
    let hit = cell
        .checker
        .first_collision_with(&cell.model, &mut data, &q1, &both, &none)
        .expect("the boxes overlap at the end");
    assert_eq!(pair_of(hit), boxes);
    // Either box alone: nothing in collision (the other rests far away on the table).
    for one in [&left, &right] {
        let alone = cell.checker.first_collision_with(
            &cell.model,
            &mut data,
            &q1,
            std::slice::from_ref(one),
            &none,
        );
        assert!(alone.is_none(), "{:?}", alone.map(pair_of));
    }
    // Along `b`'s turn: free at the start, blocked by the boxes before the end.
    assert!(cell
        .checker
        .first_collision_with(&cell.model, &mut data, &q0, &both, &none)
        .is_none());
    let v = cell.checker.validate_motion(
        &cell.model,
        &mut data,
        &q0,
        &q1,
        &mut |s| cell.space.interpolate(&q0, &q1, s),
        &both,
        &none,
        &[],
    );
    let first = match v {
        PathValidation::Collision { s, pair, steps } => {
            assert_eq!(pair_of(pair), boxes);
            assert!(s > 0.5 && s < 1.0, "{s}");
            (s, steps)
        }
        other => panic!("the turn should be blocked: {other:?}"),
    };
    // Probed first (as the shortening asks), the answer is the same, by the same pair:
    // the march or a probe's overlap test finds it.
    let probed = cell.checker.validate_motion(
        &cell.model,
        &mut data,
        &q0,
        &q1,
        &mut |s| cell.space.interpolate(&q0, &q1, s),
        &both,
        &none,
        &[0.5, 0.25, 0.75],
    );
    match probed {
        PathValidation::Collision { s, pair, steps } => {
            assert_eq!(pair_of(pair), boxes);
            // At a probe it is found in at most three looks, else where the march finds it.
            assert!(
                (s == 0.75 && steps <= 3) || (s == first.0 && steps == first.1 + 3),
                "{s} in {steps} steps; march: {first:?}"
            );
        }
        other => panic!("the turn should be blocked: {other:?}"),
    }
}
