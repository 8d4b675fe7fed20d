//! Two grippers: the states of the graph are grasp combinations, and the handover
//! scenario's plan passes the box from one arm to the other through the state where both
//! hold it. Checked as the planning tests check a plan: real edges, grasps held to 1e-6
//! (both of them where both hold), collision-free on a dense re-check, start and goal.

use crate::planning::run_scenario;
use nalgebra::{DVector, Isometry3};
use strata_core::cell::Cell;
use strata_core::collision::CollisionData;
use strata_core::graph::{Graph, Grasp, GraspRules, StateKind};
use strata_core::model::{forward_kinematics, Data};
use strata_core::plan::{solve, Plan, Problem, Segment, SolveOptions};

/// The factory's graph of the scenario's parts under `rules`.
fn factory(g: &Graph, rules: &GraspRules) -> Graph {
    Graph::factory(
        g.grippers.clone(),
        g.handles.clone(),
        g.env_surfaces.clone(),
        g.object_surfaces.clone(),
        rules,
    )
    .unwrap()
}

/// Largest masked error of grasp `gi` holding `hi` at `q` (`pre`: at the pre-grasp), computed
/// from the frames, not from the planner's constraint.
pub(crate) fn grasp_error(
    cell: &Cell,
    graph: &Graph,
    kin: &mut Data,
    q: &DVector<f64>,
    Grasp {
        gripper: gi,
        handle: hi,
    }: Grasp,
    pre: bool,
) -> f64 {
    forward_kinematics(&cell.model, kin, q);
    let (g, h) = (&graph.grippers[gi], &graph.handles[hi]);
    let tool = kin.link_poses[g.link] * g.frame;
    let handle = kin.link_poses[h.link] * h.frame;
    let want = if pre {
        h.pregrasp(g)
    } else {
        Isometry3::identity()
    };
    let rel = want.inverse() * (handle.inverse() * tool);
    let (t, r) = (rel.translation.vector, rel.rotation.scaled_axis());
    (0..6)
        .filter(|&c| h.mask[c])
        .map(|c| if c < 3 { t[c] } else { r[c - 3] })
        .fold(0.0f64, |m, x| m.max(x.abs()))
}

/// Every constraint of `state` at `q`: its grasps, and a pre-grasp's offset.
pub(crate) fn state_error(
    cell: &Cell,
    graph: &Graph,
    kin: &mut Data,
    q: &DVector<f64>,
    state: usize,
) -> f64 {
    let s = &graph.states[state];
    let mut worst = s
        .grasps()
        .iter()
        .map(|&g| grasp_error(cell, graph, kin, q, g, false))
        .fold(0.0, f64::max);
    if s.kind == StateKind::Pregrasp {
        let g = s.grasp.unwrap();
        worst = worst.max(grasp_error(cell, graph, kin, q, g, true));
    }
    worst
}

/// Both ends of segment `k` satisfy every constraint of their state, to 1e-6; its first
/// configuration.
pub(crate) fn check_segment_ends(
    cell: &Cell,
    graph: &Graph,
    kin: &mut Data,
    k: usize,
    seg: &Segment,
    edge: &strata_core::graph::Edge,
) -> DVector<f64> {
    let first = DVector::from_column_slice(&seg.waypoints[0]);
    let last = DVector::from_column_slice(seg.waypoints.last().unwrap());
    for (q, s) in [(&first, edge.from), (&last, edge.to)] {
        let err = state_error(cell, graph, kin, q, s);
        assert!(
            err < 1e-6,
            "segment {k} `{}`: state `{}` off by {err:e}",
            seg.edge,
            graph.states[s].name
        );
    }
    first
}

/// 200 samples along segment `k` of `plan`: at each, [`check_sample`] with the grasps
/// `along`, the objects `held` and the segment's `first` configuration, and no collision
/// but of a pair `allowed` (in either order).
pub(crate) fn check_dense(
    cell: &Cell,
    graph: &Graph,
    plan: &Plan,
    (kin, data): (&mut Data, &mut CollisionData),
    (k, seg): (usize, &Segment),
    (along, held, first): (&[Grasp], &[&str], &DVector<f64>),
    allowed: &dyn Fn(&str, &str) -> bool,
) {
    for i in 0..=200 {
        let t = seg.start() + (seg.end() - seg.start()) * i as f64 / 200.0;
        let q = plan.at_with(cell, kin, t);
        check_sample(cell, graph, kin, (k, seg, t), &q, along, held, first);
        let hits = cell.checker.collisions(&cell.model, data, &q, 0.0);
        let bad: Vec<_> = hits
            .iter()
            .filter(|c| !allowed(&c.links.0, &c.links.1) && !allowed(&c.links.1, &c.links.0))
            .collect();
        assert!(
            bad.is_empty(),
            "segment {k} `{}` collides at t = {t}: {bad:?}",
            seg.edge
        );
    }
}

/// At time `t` of segment `k`, configuration `q`: the grasps `along` hold to 1e-6 and
/// every object not `held` is where it was at the segment's `first` configuration.
#[allow(clippy::too_many_arguments)]
fn check_sample(
    cell: &Cell,
    graph: &Graph,
    kin: &mut Data,
    (k, seg, t): (usize, &Segment, f64),
    q: &DVector<f64>,
    along: &[Grasp],
    held: &[&str],
    first: &DVector<f64>,
) {
    for &g in along {
        let err = grasp_error(cell, graph, kin, q, g, false);
        assert!(
            err < 1e-6,
            "segment {k} `{}`: grasp off by {err:e} at t = {t}",
            seg.edge
        );
    }
    for o in cell
        .objects
        .iter()
        .filter(|o| !held.contains(&o.name.as_str()))
    {
        let moved = strata_core::math::pose_error(
            &cell.object_pose(first, &o.name).unwrap(),
            &cell.object_pose(q, &o.name).unwrap(),
        )
        .norm();
        assert!(
            moved < 1e-6,
            "segment {k}: the resting `{}` moved by {moved:e}",
            o.name
        );
    }
}

/// The checks of a plan with any number of grippers; the number of segments that end in a
/// state where two grippers hold one object.
fn check_two_gripper_plan(cell: &Cell, problem: &Problem, plan: &Plan) -> usize {
    let graph = &problem.graph;
    let edges = crate::planning::check_edges(cell, problem, plan);
    let mut kin = Data::new(&cell.model);
    let mut data = cell.data();
    let mut both = 0;
    for (k, (seg, &e)) in plan.segments.iter().zip(&edges).enumerate() {
        let edge = &graph.edges[e];
        let closed = |s: usize| graph.states[s].grasps().len() == 2;
        assert!(
            !(closed(edge.from) && closed(edge.to)),
            "segment {k}: a motion inside the two-grasp state"
        );
        if closed(edge.to) {
            both += 1;
        }
        // Both ends satisfy every constraint of their state (both grasps in the two-grasp
        // state), to 1e-6.
        let first = check_segment_ends(cell, graph, &mut kin, k, seg, edge);
        // Along the motion: the grasps of the state it lies in hold, every object they do
        // not hold stays where it is.
        let along: Vec<Grasp> = graph.states[edge.along]
            .grasps()
            .into_iter()
            .filter(|&Grasp { handle: h, .. }| !graph.handles[h].fixed)
            .collect();
        let held: Vec<&str> = along
            .iter()
            .map(|&Grasp { handle: h, .. }| graph.handles[h].object.as_str())
            .collect();
        assert_eq!(
            !seg.carried.is_empty(),
            !held.is_empty(),
            "segment {k} `{}`: carried as its state holds",
            seg.edge
        );
        let allowed = |a: &str, b: &str| {
            a == "box" && (b.starts_with("a/gripper") || b.starts_with("b/gripper") || b == "table")
        };
        check_dense(
            cell,
            graph,
            plan,
            (&mut kin, &mut data),
            (k, seg),
            (&along, &held, &first),
            &allowed,
        );
    }
    both
}

#[test]
fn two_grippers_make_grasp_combinations() {
    let (_, problem, _) = run_scenario("scripts/handover.rhai");
    let (problem, _) = problem.reach().expect("a reach problem");
    let g = &problem.graph;
    // With `a` on the top handle only and `b` on the bottom one: free; each arm's chain
    // from free (pre-grasp, grasp while placed, pre-place, grasped: 2 × 4); the two-grasp
    // state and one pre-grasp into it from either one-grasp state (no placement waypoints:
    // the other gripper holds the box). 1 + 8 + 1 + 2 = 12 states. Edges: the transit loop,
    // per chain from free 4 edges both ways and a transfer loop (2 × 9), per handover 2
    // edges both ways (2 × 4), no loop in the closed chain: 1 + 18 + 8 = 27.
    assert_eq!(g.states.len(), 12);
    assert_eq!(g.edges.len(), 27);
    let names: Vec<&str> = g.states.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(
        &names[8..],
        [
            "b/gripper grasps box/bottom",
            "b/gripper > box/bottom | 0-0_pregrasp",
            "a/gripper grasps box/top : b/gripper grasps box/bottom",
            "a/gripper > box/top | 1-1_pregrasp",
        ]
    );
    let both = g
        .state("a/gripper grasps box/top : b/gripper grasps box/bottom")
        .unwrap();
    assert_eq!(g.states[both].held, [Grasp::new(0, 0), Grasp::new(1, 1)]);
    assert_eq!(g.states[both].grasp, None);
    let into: Vec<&str> = g
        .edges
        .iter()
        .filter(|e| e.to == both)
        .map(|e| e.name.as_str())
        .collect();
    assert_eq!(
        into,
        [
            "b/gripper > box/bottom | 0-0_12",
            "a/gripper > box/top | 1-1_12"
        ]
    );
    let out: Vec<&str> = g
        .edges
        .iter()
        .filter(|e| e.from == both)
        .map(|e| e.name.as_str())
        .collect();
    assert_eq!(
        out,
        [
            "b/gripper < box/bottom | 0-0:1-1_21",
            "a/gripper < box/top | 0-0:1-1_21"
        ]
    );
    // Every handover edge lies in a one-grasp state: the box is carried meanwhile.
    for e in g.edges.iter().filter(|e| e.to == both || e.from == both) {
        assert_eq!(g.states[e.along].held.len(), 1, "{}", e.name);
    }
    // No rules: each arm may take either handle. 4 chains from free (4 × 4 states, 4 × 9
    // edges), 2 two-grasp states ({a top, b bottom} and {a bottom, b top}), each entered
    // from 2 one-grasp states through a pre-grasp (4 × 1 states, 4 × 4 edges).
    let all = factory(g, &GraspRules::default());
    assert_eq!(all.states.len(), 1 + 16 + 2 + 4);
    assert_eq!(all.edges.len(), 1 + 36 + 16);
    // Forbidding the combination leaves two independent chains: 1 + 8 states, 1 + 18 edges.
    let rules = GraspRules {
        forbid: vec![
            ("a/gripper".into(), "box/bottom".into()),
            ("b/gripper".into(), "box/top".into()),
        ],
        forbid_together: vec![vec![
            ("a/gripper".into(), "box/top".into()),
            ("b/gripper".into(), "box/bottom".into()),
        ]],
    };
    let apart = factory(g, &rules);
    assert_eq!((apart.states.len(), apart.edges.len()), (9, 19));
    assert!(apart.states.iter().all(|s| s.held.len() <= 1));
    let bad = GraspRules {
        forbid_together: vec![vec![("a/gripper".into(), "box/lid".into())]],
        ..Default::default()
    };
    let err = Graph::factory(
        g.grippers.clone(),
        g.handles.clone(),
        g.env_surfaces.clone(),
        g.object_surfaces.clone(),
        &bad,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("box/lid"), "{err}");
}

#[test]
fn handover_plan_passes_through_both_grasps_and_is_checked() {
    let (s, problem, plan) = run_scenario("scripts/handover.rhai");
    let (problem, cell) = problem.reach().expect("a reach problem");
    let (plan, _) = plan.parts();
    let both = check_two_gripper_plan(cell, problem, plan);
    assert!(both >= 1, "the plan never has both grippers on the box");
    let names: Vec<&str> = plan.segments.iter().map(|s| s.edge.as_str()).collect();
    // a takes the box from the table, hands it to b, which puts it down.
    let pos = |n: &str| names.iter().position(|x| *x == n);
    let take = pos("a/gripper > box/top | f_01").expect("a takes the box");
    let hand = pos("b/gripper > box/bottom | 0-0_12").expect("b takes it from a");
    let release = pos("a/gripper < box/top | 0-0:1-1_21").expect("a lets go");
    let put = pos("b/gripper < box/bottom | 1-1_43").expect("b puts it down");
    assert!(take < hand && hand < release && release < put, "{names:?}");
    assert_eq!(
        release,
        hand + 1,
        "the handover goes straight on: {names:?}"
    );
    let end = cell
        .object_pose(&plan.at(cell, plan.duration()), "box")
        .unwrap();
    assert!((end.translation.vector - nalgebra::Vector3::new(0.35, 0.65, 0.0251)).norm() < 1e-9);
    assert!(
        (end.rotation * nalgebra::Vector3::z()).z < -1.0 + 1e-9,
        "upside down: {end}"
    );
    assert!(s
        .take_output()
        .join("\n")
        .contains("box at the end: Pose(xyz: [0.350000, 0.650000, 0.025100]"));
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
    // Failure statistics: one entry per edge, in the graph's order, every attempt counted.
    let f = solve(
        cell,
        problem,
        &SolveOptions {
            max_iterations: 12,
            ..options
        },
    )
    .unwrap_err();
    assert_eq!(f.iterations, 12, "{}", f.reason);
    let edges: Vec<&str> = problem
        .graph
        .edges
        .iter()
        .map(|e| e.name.as_str())
        .collect();
    let stats: Vec<&str> = f.edges.iter().map(|e| e.edge.as_str()).collect();
    assert_eq!(stats, edges);
    let tried: usize = f.edges.iter().map(|e| e.attempts).sum();
    let added: usize = f.edges.iter().map(|e| e.successes).sum();
    assert!(tried >= 12 && added > 0, "{f}");
}

#[test]
fn handover_solves_over_seeds() {
    let (_, problem, _) = run_scenario("scripts/handover.rhai");
    let (problem, cell) = problem.reach().expect("a reach problem");
    let mut solved = 0;
    for seed in 2..=5 {
        let options = SolveOptions {
            seed,
            timeout: 60.0,
            ..Default::default()
        };
        if let Ok(plan) = solve(cell, problem, &options) {
            solved += 1;
            assert!(
                check_two_gripper_plan(cell, problem, &plan) >= 1,
                "seed {seed}"
            );
        }
    }
    assert_eq!(solved, 4, "seeds 2 to 5");
}

/// The simulator runs the handover: `b` closes on the box `a` holds, `a` opens, and the
/// box ends where the plan puts it (it stays with `b` when `a` lets go).
#[test]
fn handover_plan_runs_on_the_simulator() {
    let (mut s, _, _) = run_scenario("scripts/handover.rhai");
    s.take_output();
    let src = r#"
        let run = cell.execute(plan, rules(#{ servo: false }), sim(#{}));
        for e in run.events { print(`event: ${e.text}`); }
        print(run);
        let p = cube.pose(run.final_q);
        print(`off by ${p.distance(cube.pose(plan.at(plan.duration)))}`);
        p.distance(cube.pose(plan.at(plan.duration)))
    "#;
    let off = s
        .eval("run.rhai", src)
        .unwrap_or_else(|d| panic!("{}", d.render(src)))
        .as_float()
        .unwrap();
    let lines = s.take_output();
    let out = lines.join("\n");
    assert!(out.contains("completed"), "{out}");
    // Each gripper closes once and opens once, and the holder is never touched while the
    // other approaches or backs off: a takes the box, b closes on it, then a lets go.
    let events: Vec<&str> = lines
        .iter()
        .filter_map(|l| l.strip_prefix("event: "))
        .collect();
    assert_eq!(
        events,
        [
            "a/gripper closes on box/top",
            "b/gripper closes on box/bottom",
            "a/gripper opens, releasing box/top",
            "b/gripper opens, releasing box/bottom",
        ],
        "{out}"
    );
    assert!(
        off < 1e-3,
        "the box ends {off} m from the plan's goal: {out}"
    );
}

/// Two arms and two boxes, one handle each: the combinations where each arm holds a box
/// are states too, and a grasp of the resting box while the other is held has the whole
/// placement chain. Sets: {}, 4 single grasps, {a box1, b box2}, {a box2, b box1}. From
/// free 4 chains (16 states, 36 edges); from each single grasp one chain into a pair, the
/// first into each pair making it (4 + 4 states, 9 + 9 edges with its transfer loop), the
/// second finding it (3 + 3 states, 8 + 8 edges): 31 states, 71 edges.
#[test]
fn two_arms_two_boxes_make_every_combination() {
    let mut s = strata_dsl::Session::new(strata_dsl::SessionOptions {
        script_dir: crate::file("scripts"),
        capture_output: true,
        ..Default::default()
    });
    let src = r#"
        let cell = cell("two boxes");
        let a = cell.robot("a", "robots/ur5_gripper.urdf", #{ base: at(0.0, -0.45, 0.0) });
        let b = cell.robot("b", "robots/ur5_gripper.urdf", #{ base: at(0.0, 0.45, 0.0) });
        let table = cell.obstacle("table", box(0.6, 1.8, 0.04), at(0.45, 0.0, -0.02));
        let frame = at(0.0, 0.1373, 0.0).rpy(PI, 0.0, PI / 2);
        a.gripper("gripper", "wrist_3_link", frame, #{ clearance: 0.03 });
        b.gripper("gripper", "wrist_3_link", frame, #{ clearance: 0.03 });
        let h = 0.025;
        for name in ["box1", "box2"] {
            let y = if name == "box1" { -0.2 } else { 0.2 };
            let o = cell.object(name, box(0.05, 0.05, 0.05), at(0.35, y, 0.0251));
            o.handle("handle", identity().rpy(0.0, PI / 2, 0.0), #{ clearance: 0.025 });
            o.contact("bottom", [[-h, -h, -h], [-h, h, -h], [h, h, -h], [h, -h, -h]]);
        }
        table.contact("top", [[-0.3, -0.9, 0.02], [0.3, -0.9, 0.02], [0.3, 0.9, 0.02], [-0.3, 0.9, 0.02]]);
        let g = cell.graph();
        [g.states().len(), g.edges().len(), g.states()]
    "#;
    let out = s
        .eval("two_boxes.rhai", src)
        .unwrap_or_else(|d| panic!("{}", d.render(src)))
        .into_array()
        .unwrap();
    assert_eq!(out[0].as_int().unwrap(), 31);
    assert_eq!(out[1].as_int().unwrap(), 71);
    let states: Vec<String> = out[2]
        .clone()
        .into_array()
        .unwrap()
        .iter()
        .map(|x| x.to_string())
        .collect();
    for name in [
        "b/gripper > box2/handle | 0-0_intersec",
        "a/gripper grasps box1/handle : b/gripper grasps box2/handle",
        "a/gripper > box2/handle | 1-0_preplace",
        "a/gripper grasps box2/handle : b/gripper grasps box1/handle",
    ] {
        assert!(states.iter().any(|s| s == name), "{name} not in {states:?}");
    }
}

/// The handover is needed: arm `a` cannot put its gripper frame on the box centre at the
/// goal in any orientation, nor `b` at the start (100 random starts of the projector each,
/// collisions ignored), while each reaches its own end (the goal is 1.16 m from `a`'s
/// shoulder, beyond a UR5's 1.06 m with this gripper).
#[test]
fn each_arm_reaches_only_its_own_end_of_the_table() {
    use rand::{RngExt, SeedableRng};
    use strata_core::graph::{ConstraintSet, RelativePose};
    use strata_core::model::Anchor;
    use strata_core::solve::{project, ProjectorOptions};
    let (_, problem, _) = run_scenario("scripts/handover.rhai");
    let (problem, cell) = problem.reach().expect("a reach problem");
    let g = &problem.graph;
    let hits = |robot: &str, gripper: usize, q: &DVector<f64>| -> usize {
        let c = RelativePose {
            name: "gripper on the box centre".into(),
            a: Anchor {
                link: cell.model.link_id("box").unwrap(),
                offset: Isometry3::identity(),
            },
            b: Anchor {
                link: g.grippers[gripper].link,
                offset: g.grippers[gripper].frame,
            },
            target: Isometry3::identity(),
            mask: [true, true, true, false, false, false],
        };
        let info = cell.robot(robot).unwrap();
        let mut free = vec![false; cell.model.nv()];
        for &v in &info.v_indices {
            free[v] = true;
        }
        let options = ProjectorOptions {
            tolerance: 1e-6,
            max_iterations: 100,
            ..Default::default()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        (0..100)
            .filter(|_| {
                let mut q0 = q.clone();
                for &i in &info.q_indices {
                    q0[i] = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
                }
                let mut set = ConstraintSet::new(&cell.model, vec![c.clone()]);
                let integrate = |q: &DVector<f64>, v: &DVector<f64>| cell.space.integrate(q, v);
                project(
                    &mut set,
                    &DVector::zeros(3),
                    &q0,
                    &free,
                    &integrate,
                    &options,
                )
                .is_ok()
            })
            .count()
    };
    let index = |n: &str| g.grippers.iter().position(|x| x.name == n).unwrap();
    let (a, b) = (index("a/gripper"), index("b/gripper"));
    let (start, goal) = (&problem.start, &problem.goal);
    let (a_start, a_goal) = (hits("a", a, start), hits("a", a, goal));
    let (b_start, b_goal) = (hits("b", b, start), hits("b", b, goal));
    println!("reached: a at the start {a_start}/100, b at the goal {b_goal}/100");
    assert!(a_start > 50 && b_goal > 50, "{a_start} {b_goal}");
    assert_eq!((a_goal, b_start), (0, 0));
}
