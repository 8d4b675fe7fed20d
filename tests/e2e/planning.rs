//! Manipulation planning: the HPP pick-and-place problem (HPP 9.0.2's benchmark), checked as the
//! issue asks: collision-free (dense re-check), constraints held to 1e-6, ends where asked,
//! every segment on a real edge.

use crate::file;
use nalgebra::{DVector, Isometry3};
use strata_core::graph::Grasp;

use strata_core::cell::Cell;
use strata_core::model::{forward_kinematics, Data};
use strata_core::plan::{solve, Plan, Problem, SolveOptions};
use strata_dsl::api::{PlanRef, ProblemRef};
use strata_dsl::{Session, SessionOptions};

/// Run a scenario script and take its `problem` and `plan` variables.
pub fn run_scenario(script: &str) -> (Session, ProblemRef, PlanRef) {
    let mut s = Session::new(SessionOptions {
        script_dir: file("scripts"),
        capture_output: true,
        ..Default::default()
    });
    if let Err(d) = s.run_file(&file(script)) {
        panic!(
            "{}",
            d.render(&std::fs::read_to_string(file(script)).unwrap_or_default())
        );
    }
    let problem = s
        .scope
        .get_value::<ProblemRef>("problem")
        .expect("the script defines `problem`");
    let plan = s
        .scope
        .get_value::<PlanRef>("plan")
        .expect("the script defines `plan`");
    (s, problem, plan)
}

/// The plan starts and ends where the problem asks, and its segments are real edges of
/// the graph, from and to the states they name, each starting where the last one ended:
/// each segment's edge.
pub fn check_edges(cell: &Cell, problem: &Problem, plan: &Plan) -> Vec<usize> {
    let graph = &problem.graph;
    let near = |a: &DVector<f64>, b: &DVector<f64>| cell.space.distance(a, b) < 1e-9;
    assert!(
        near(&plan.at(cell, 0.0), &problem.start),
        "the plan does not start at the start"
    );
    assert!(
        near(&plan.at(cell, plan.duration()), &problem.goal),
        "the plan does not end at the goal"
    );
    let mut edges = Vec::new();
    for (k, seg) in plan.segments.iter().enumerate() {
        let e = graph
            .edge(&seg.edge)
            .unwrap_or_else(|_| panic!("segment {k}: `{}` is not an edge", seg.edge));
        assert_eq!(graph.states[graph.edges[e].from].name, seg.from);
        assert_eq!(graph.states[graph.edges[e].to].name, seg.to);
        if k > 0 {
            assert_eq!(
                plan.segments[k - 1].to,
                seg.from,
                "segments {} and {k} do not meet in one state",
                k - 1
            );
        }
        edges.push(e);
    }
    edges
}

/// The checks every plan must pass.
pub fn check_plan(cell: &Cell, problem: &Problem, plan: &Plan) {
    let graph = &problem.graph;
    let edges = check_edges(cell, problem, plan);
    let mut data = cell.data();
    let mut kin = Data::new(&cell.model);
    let is_object = |name: &str| cell.objects.iter().any(|o| o.name == name);
    for (k, (seg, &e)) in plan.segments.iter().zip(&edges).enumerate() {
        let edge = &graph.edges[e];
        let grasp = graph.states[edge.along]
            .grasp
            .or(graph.states[edge.to].grasp)
            .or(graph.states[edge.from].grasp);
        let held = seg.carried.first().map(|_| {
            let Grasp { handle: hi, .. } = grasp.expect("a carrying segment concerns a grasp");
            graph.handles[hi].object.clone()
        });
        // Dense re-check: 200 samples per segment. The held object keeps the grasp it was
        // taken with: the gripper frame on the handle, in every component the handle's mask
        // constrains (a free rotation about the approach may take any value, but keeps
        // it); a resting object does not move (poses compared: q and −q are one rotation).
        let along: Vec<Grasp> = held.iter().filter_map(|_| grasp).collect();
        let held: Vec<&str> = held.iter().map(String::as_str).collect();
        let first = DVector::from_column_slice(&seg.waypoints[0]);
        let allowed =
            |a: &str, b: &str| is_object(a) && (b.starts_with("ur5/gripper") || b == "table");
        crate::handover::check_dense(
            cell,
            graph,
            plan,
            (&mut kin, &mut data),
            (k, seg),
            (&along, &held, &first),
            &allowed,
        );
    }
}

#[test]
fn pick_and_place_is_solved_and_checked() {
    let (s, problem, plan) = run_scenario("scripts/pick_and_place.rhai");
    let (problem, cell) = problem.reach().expect("a reach problem");
    let (plan, _) = plan.parts();
    assert_eq!(problem.graph.states.len(), 5);
    let names: Vec<&str> = plan.segments.iter().map(|s| s.edge.as_str()).collect();
    assert!(
        names.contains(&"ur5/gripper > box/handle | f_01")
            && names.contains(&"ur5/gripper < box/handle | 0-0_10"),
        "{names:?}"
    );
    check_plan(cell, problem, plan);
    let out = s.take_output().join("\n");
    assert!(
        out.contains("box at the end: Pose(xyz: [0.450000, 0.250000, 0.025100]"),
        "{out}"
    );
    // Deterministic per seed, to the bit.
    let again = solve(
        cell,
        problem,
        &SolveOptions {
            seed: 1,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(plan.segments, again.segments);
    let other = solve(
        cell,
        problem,
        &SolveOptions {
            seed: 2,
            ..Default::default()
        },
    )
    .unwrap();
    assert_ne!(
        plan.segments, other.segments,
        "another seed explores differently"
    );
    check_plan(cell, problem, &other);
    // Timed within the limits: joint speeds from central differences of plan.at stay
    // within the URDF's velocity limits (3.15 rad/s) and accelerations within 3 rad/s².
    let vmax = cell.model.velocity_limits();
    let robot: Vec<usize> = cell.robot("ur5").unwrap().q_indices.clone();
    let h = 1e-4;
    let (mut peak_v, mut peak_a) = (0.0f64, 0.0f64);
    for seg in &plan.segments {
        for w in seg.times.windows(2) {
            for i in 1..40 {
                let t = w[0] + (w[1] - w[0]) * i as f64 / 40.0;
                let (a, b, c) = (plan.at(cell, t - h), plan.at(cell, t), plan.at(cell, t + h));
                for &k in &robot {
                    let v = (c[k] - a[k]) / (2.0 * h);
                    let acc = (c[k] - 2.0 * b[k] + a[k]) / (h * h);
                    assert!(
                        v.abs() <= vmax[k] * (1.0 + 1e-6),
                        "joint {k} at {v} rad/s at t = {t}"
                    );
                    peak_v = peak_v.max(v.abs() / vmax[k]);
                    peak_a = peak_a.max(acc.abs());
                }
            }
        }
    }
    assert!(peak_a <= 3.0 * (1.0 + 1e-3), "acceleration {peak_a}");
    assert!(
        peak_v > 0.5,
        "the timing uses the limits rather than crawling: peak {peak_v} of the limit"
    );
    // Serialisable: the plan reads back exactly.
    let back = Plan::from_json(&plan.to_json()).unwrap();
    assert_eq!(back.segments, plan.segments);
    // Damaged plans are refused with the reason, not used.
    let mut broken = plan.clone();
    broken.segments[2].times.pop();
    assert!(Plan::from_json(&broken.to_json())
        .unwrap_err()
        .to_string()
        .contains("segment 2 has 2 waypoints, 1 times"));
    broken.segments.clear();
    assert!(Plan::from_json(&broken.to_json())
        .unwrap_err()
        .to_string()
        .contains("no segments"));
    assert!(Plan::from_json("{\"segments\": 3}").is_err());
}

#[test]
fn failures_are_reported_per_edge() {
    let (_, problem, _) = run_scenario("scripts/pick_and_place.rhai");
    let (problem, cell) = problem.reach().expect("a reach problem");
    let f = solve(
        cell,
        problem,
        &SolveOptions {
            seed: 1,
            max_iterations: 3,
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(f.reason.contains("iteration budget of 3"), "{}", f.reason);
    assert_eq!(f.iterations, 3);
    let tried: usize = f.edges.iter().map(|e| e.attempts).sum();
    assert!(tried >= 3, "{f}");
    // Every state, in the graph's order, with the nodes of both trees.
    let names: Vec<&str> = f.states.iter().map(|s| s.state.as_str()).collect();
    let graph_names: Vec<&str> = problem
        .graph
        .states
        .iter()
        .map(|s| s.name.as_str())
        .collect();
    assert_eq!(names, graph_names);
    for t in 0..2 {
        assert_eq!(
            f.states.iter().map(|s| s.nodes[t]).sum::<usize>(),
            f.nodes[t],
            "{f}"
        );
    }
    // Both roots are in `free`.
    assert!(
        f.states[0].nodes[0] >= 1 && f.states[0].nodes[1] >= 1,
        "{f}"
    );
    let report = f.to_string();
    assert!(
        report.contains("Loop | f") || report.contains("f_01"),
        "{report}"
    );
    // A goal state set by hand that is not a state of the graph is refused, not indexed.
    let mut odd = problem.clone();
    odd.goal_state = 999;
    let f = solve(cell, &odd, &SolveOptions::default()).unwrap_err();
    assert!(f.reason.contains("goal state 999"), "{}", f.reason);
    // A goal in collision is refused before searching.
    let mut goal = problem.goal.clone();
    cell.set_object_pose(&mut goal, "box", &Isometry3::translation(0.45, 0.0, 0.0251))
        .unwrap();
    let err = Problem::new(
        cell,
        problem.graph.clone(),
        problem.start.clone(),
        goal.clone(),
    )
    .map(|p| solve(cell, &p, &SolveOptions::default()));
    match err {
        Ok(Err(f)) => assert!(
            f.reason.contains("goal configuration is in collision"),
            "{}",
            f.reason
        ),
        other => panic!(
            "expected a refused goal, got {:?}",
            other.map(|r| r.map(|p| p.segments.len()))
        ),
    }
    // A goal with the box in the air is not a placement.
    cell.set_object_pose(&mut goal, "box", &Isometry3::translation(0.45, 0.3, 0.2))
        .unwrap();
    let err = Problem::new(cell, problem.graph.clone(), problem.start.clone(), goal).unwrap_err();
    assert!(
        err.to_string()
            .contains("does not rest on any contact surface"),
        "{err}"
    );
}

#[test]
fn hpp_descriptions_load_unchanged_and_plan() {
    let (_, hpp, plan) = run_scenario("scripts/pick_and_place_hpp.rhai");
    let (_, mine, _) = run_scenario("scripts/pick_and_place.rhai");
    let (hp, cell) = hpp.reach().expect("a reach problem");
    let (mp, _) = mine.reach().expect("a reach problem");
    // The SRDF tags give the frames the hand-written script declares.
    let (a, b) = (&hp.graph.grippers[0], &mp.graph.grippers[0]);
    assert_eq!(a.name, b.name);
    assert!(
        (a.frame.to_homogeneous() - b.frame.to_homogeneous())
            .abs()
            .max()
            < 1e-12
            && a.clearance == b.clearance
    );
    let (a, b) = (&hp.graph.handles[0], &mp.graph.handles[0]);
    assert!(
        (a.frame.to_homogeneous() - b.frame.to_homogeneous())
            .abs()
            .max()
            < 1e-12
            && a.clearance == b.clearance
            && a.mask == b.mask
    );
    assert_eq!(hp.graph.env_surfaces[0].name, "table/top");
    let (pa, pb) = (
        &hp.graph.env_surfaces[0].polygon,
        &mp.graph.env_surfaces[0].polygon,
    );
    assert!(
        pa.iter().zip(pb).all(|(x, y)| (x - y).norm() < 1e-12),
        "{pa:?} vs {pb:?}"
    );
    check_plan(cell, hp, plan.parts().0);
}

/// The angle about the approach at which the gripper holds a symmetric handle along a
/// carrying segment (read from the object's pose in the gripper's link).
fn free_angle(problem: &Problem, seg: &strata_core::plan::Segment) -> f64 {
    let graph = &problem.graph;
    let (_, _, p) = seg.carried.first().copied().expect("a carrying segment");
    let held = Isometry3::from_parts(
        nalgebra::Translation3::new(p[0], p[1], p[2]),
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            p[6], p[3], p[4], p[5],
        )),
    );
    let e = graph.edge(&seg.edge).unwrap();
    let edge = &graph.edges[e];
    let Grasp {
        gripper: gi,
        handle: hi,
    } = graph.states[edge.along]
        .grasp
        .or(graph.states[edge.to].grasp)
        .or(graph.states[edge.from].grasp)
        .unwrap();
    let (g, h) = (&graph.grippers[gi], &graph.handles[hi]);
    let rel = (held * h.frame).inverse() * g.frame;
    rel.rotation.scaled_axis().dot(&h.approach)
}

/// A symmetric part (HPP's pick and place with a cylinder whose handle leaves the rotation
/// about its approach free): every angle is a leaf of the grasped state, a continuum of
/// them. The trees used to meet only on one leaf, with probability zero (the script's seed
/// timed out after 20 s, seeds 1 to 3 after 10 s and over 5000 iterations each); they now
/// aim grasps and releases at the other tree's leaves.
#[test]
fn symmetric_handle_trees_meet_on_a_leaf() {
    let (s, problem, plan) = run_scenario("scripts/pick_and_place_symmetric.rhai");
    let (problem, cell) = problem.reach().expect("a reach problem");
    assert_eq!(
        problem.graph.handles[0].mask,
        [true, true, true, false, true, true],
        "free rotation about the approach (x)"
    );
    check_plan(cell, problem, plan.parts().0);
    assert!(s
        .take_output()
        .join("\n")
        .contains("part at the end: Pose(xyz: [0.450000, 0.250000, 0.025100]"));
    let mut solved = 0;
    let mut angles = Vec::new();
    for seed in 1..=10 {
        let options = SolveOptions {
            seed,
            max_iterations: 3000,
            timeout: 120.0,
            ..Default::default()
        };
        let Ok(plan) = solve(cell, problem, &options) else {
            continue;
        };
        solved += 1;
        check_plan(cell, problem, &plan);
        // Each grasp keeps its angle from the lift to the put-down, across the place
        // where the trees met.
        let mut legs: Vec<Vec<f64>> = Vec::new();
        let mut carrying = false;
        for seg in &plan.segments {
            match (!seg.carried.is_empty(), carrying) {
                (true, false) => legs.push(vec![free_angle(problem, seg)]),
                (true, true) => legs.last_mut().unwrap().push(free_angle(problem, seg)),
                _ => {}
            }
            carrying = !seg.carried.is_empty();
        }
        assert!(!legs.is_empty(), "seed {seed}: the part is carried");
        for leg in &legs {
            // Angles compared modulo a turn (±π are one angle).
            let apart = |a: f64, b: f64| {
                let d = (a - b).rem_euclid(std::f64::consts::TAU);
                d.min(std::f64::consts::TAU - d)
            };
            let drift = leg.iter().map(|&a| apart(a, leg[0])).fold(0.0, f64::max);
            assert!(
                drift < 1e-9,
                "seed {seed}: the angle changes along a grasp: {leg:?}"
            );
            angles.push(leg[0]);
        }
        if seed == 1 {
            assert_eq!(
                plan.segments,
                solve(cell, problem, &options).unwrap().segments
            );
        }
    }
    assert!(
        solved >= 9,
        "{solved}/10 seeds solved within 3000 iterations"
    );
    // The angle is the planner's choice, not the handle's nominal one.
    let (lo, hi) = angles
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &a| {
            (l.min(a), h.max(a))
        });
    assert!(hi - lo > 0.1, "grasp angles over the seeds: {angles:?}");
}

/// The box flip of "Performing manufacturing tasks with a mobile manipulator": needs intermediate placements and regrasps (one gripper).
#[test]
fn box_flip_regrasps_through_intermediate_placements() {
    let (s, problem, plan) = run_scenario("scripts/box_flip.rhai");
    let (problem, cell) = problem.reach().expect("a reach problem");
    let (plan, _) = plan.parts();
    check_plan(cell, problem, plan);
    let grasps: Vec<&str> = plan
        .segments
        .iter()
        .filter(|s| s.edge.ends_with("_01"))
        .map(|s| s.edge.as_str())
        .collect();
    assert!(
        grasps.len() >= 2,
        "a flip takes at least two grasps: {grasps:?}"
    );
    let end = cell
        .object_pose(&plan.at(cell, plan.duration()), "box")
        .unwrap();
    // Upside down: the box's z axis points down.
    assert!(
        (end.rotation * nalgebra::Vector3::z()).z < -1.0 + 1e-9,
        "{end}"
    );
    assert!(s
        .take_output()
        .join("\n")
        .contains("rpy: [3.141593, 0.000000, 0.000000]"));
}

/// That paper's deburring: a tour of the holes of a part, each hole a fixed handle.
#[test]
fn deburring_tour_visits_every_hole_and_is_checked() {
    let (_, problem, plan) = run_scenario("scripts/deburring.rhai");
    let (tour, cell) = problem.tour().expect("a tour");
    let (plan, _) = plan.parts();
    let graph = &tour.graph;
    let near = |a: &DVector<f64>, b: &DVector<f64>| cell.space.distance(a, b) < 1e-9;
    assert!(near(&plan.at(cell, 0.0), &tour.start));
    assert!(near(
        &plan.at(cell, plan.duration()),
        tour.end.as_ref().unwrap()
    ));
    let mut kin = Data::new(&cell.model);
    let mut data = cell.data();
    let part = cell.model.link_id("part").unwrap();
    let mut reached = Vec::new();
    for (k, seg) in plan.segments.iter().enumerate() {
        let e = graph.edge(&seg.edge).expect("a real edge");
        let edge = &graph.edges[e];
        assert_eq!(graph.states[edge.from].name, seg.from);
        assert_eq!(graph.states[edge.to].name, seg.to);
        if k > 0 {
            assert_eq!(
                plan.segments[k - 1].to,
                seg.from,
                "segment {k} does not follow on"
            );
        }
        // The approach and the way out keep the bit on the hole's axis (at every waypoint
        // to 1e-6; between them, joint interpolation strays by well under a millimetre).
        let into = graph.states[edge.to].kind == strata_core::graph::StateKind::Grasped;
        let out = graph.states[edge.from].kind == strata_core::graph::StateKind::Grasped;
        let Grasp {
            gripper: gi,
            handle: hi,
        } = graph.states[edge.to]
            .grasp
            .or(graph.states[edge.from].grasp)
            .unwrap_or(Grasp::new(0, 0));
        let axis_error = |q: &DVector<f64>, kin: &mut Data| {
            forward_kinematics(&cell.model, kin, q);
            let tool = kin.link_poses[graph.grippers[gi].link] * graph.grippers[gi].frame;
            let hole = kin.link_poses[part] * graph.handles[hi].frame;
            let rel = hole.inverse() * tool;
            let off_axis = rel.translation.vector.yz().norm();
            let tilt = (rel.rotation * nalgebra::Vector3::x()).x;
            (off_axis, 1.0 - tilt, rel.translation.x)
        };
        if into || out {
            for w in &seg.waypoints {
                let (off, tilt, _) = axis_error(&DVector::from_column_slice(w), &mut kin);
                assert!(
                    off < 1e-6 && tilt < 1e-9,
                    "segment {k}: off the axis by {off:e} m"
                );
            }
            for i in 0..=100 {
                let t = seg.start() + (seg.end() - seg.start()) * i as f64 / 100.0;
                let (off, _, _) = axis_error(&plan.at_with(cell, &mut kin, t), &mut kin);
                assert!(off < 5e-4, "segment {k}: {off} m off the axis at t = {t}");
            }
            // Pre-grasp 10 cm out (both clearances), grasp in the hole.
            let first = DVector::from_column_slice(&seg.waypoints[0]);
            let last = DVector::from_column_slice(seg.waypoints.last().unwrap());
            let (_, _, x0) = axis_error(&first, &mut kin);
            let (_, _, x1) = axis_error(&last, &mut kin);
            let (pre, grasp) = if into { (x0, x1) } else { (x1, x0) };
            assert!(
                (pre + 0.1).abs() < 1e-6 && grasp.abs() < 1e-6,
                "{pre} {grasp}"
            );
            if into {
                reached.push(graph.handles[hi].name.clone());
            }
        }
        // Dense re-check: nothing collides but the bit in its hole.
        for i in 0..=200 {
            let t = seg.start() + (seg.end() - seg.start()) * i as f64 / 200.0;
            let q = plan.at_with(cell, &mut kin, t);
            let hits = cell.checker.collisions(&cell.model, &mut data, &q, 0.0);
            let bad: Vec<_> = hits
                .iter()
                .filter(|c| !((into || out) && (c.links.0 == "part" || c.links.1 == "part")))
                .collect();
            assert!(
                bad.is_empty(),
                "segment {k} `{}` collides at t = {t}: {bad:?}",
                seg.edge
            );
        }
    }
    assert_eq!(
        reached,
        ["part/hole_1", "part/hole_2", "part/hole_3", "part/hole_4"]
    );
    // The base moves between holes 1 m apart (the arm alone cannot reach them all).
    let base = cell.robot("tiago").unwrap().q_indices[0];
    let ys: Vec<f64> = plan
        .segments
        .iter()
        .filter(|s| s.edge.ends_with("_12"))
        .map(|s| s.waypoints.last().unwrap()[base + 1])
        .collect();
    assert!(ys[0] < ys[3] - 0.2, "base y at the holes: {ys:?}");
    // Deterministic per seed.
    let again = strata_core::plan::solve_tour(
        cell,
        tour,
        &SolveOptions {
            seed: 1,
            timeout: 60.0,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(again.segments, plan.segments);
}
