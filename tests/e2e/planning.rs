//! Manipulation planning: the HPP pick-and-place problem (shared/bench), checked as the
//! issue asks: collision-free (dense re-check), constraints held to 1e-6, ends where asked,
//! every segment on a real edge.

use crate::file;
use nalgebra::{DVector, Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use strata_core::cell::{Base, Cell, CellBuilder};
use strata_core::collision::ShapeSpec;
use strata_core::graph::{ContactSurface, Graph, Gripper, Handle, Rules};
use strata_core::model::urdf::UrdfOptions;
use strata_core::model::{forward_kinematics, Data};
use strata_core::plan::{solve, Plan, Problem, SolveOptions};

pub fn pick_and_place() -> (Cell, Problem) {
    let mut b = CellBuilder::new("pick and place");
    b.robot(
        "ur5",
        &file("robots/ur5_gripper.urdf"),
        Base::Fixed(Isometry3::identity()),
        &UrdfOptions::default(),
    )
    .unwrap();
    let bx = |x: f64, y: f64, z: f64| ShapeSpec::Box { size: [x, y, z] };
    b.obstacle(
        "table",
        vec![(bx(0.6, 1.0, 0.04), Isometry3::identity())],
        Isometry3::translation(0.45, 0.0, -0.02),
    )
    .unwrap();
    b.obstacle(
        "wall",
        vec![(bx(0.2, 0.04, 0.2), Isometry3::identity())],
        Isometry3::translation(0.45, 0.0, 0.1),
    )
    .unwrap();
    b.object(
        "box",
        vec![(bx(0.05, 0.05, 0.05), Isometry3::identity())],
        Isometry3::translation(0.45, -0.25, 0.0251),
    )
    .unwrap();
    let cell = b.build().unwrap();
    let m = &cell.model;
    let rot = Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0,
    ));
    let gripper = Gripper {
        name: "ur5/gripper".into(),
        link: m.link_id("ur5/wrist_3_link").unwrap(),
        frame: Isometry3::from_parts(
            Translation3::new(0.0, 0.1373, 0.0),
            UnitQuaternion::from_rotation_matrix(&rot),
        ),
        clearance: 0.03,
    };
    let handle = Handle {
        name: "box/handle".into(),
        object: "box".into(),
        link: m.link_id("box").unwrap(),
        frame: Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2),
        ),
        clearance: 0.025,
        approach: Vector3::x(),
        mask: [true; 6],
    };
    let h = 0.025;
    let face = ContactSurface::new(
        "box/surface",
        "box",
        m.link_id("box").unwrap(),
        &[
            Vector3::new(-h, -h, -h),
            Vector3::new(-h, h, -h),
            Vector3::new(h, h, -h),
            Vector3::new(h, -h, -h),
        ],
    )
    .unwrap();
    let top = ContactSurface::new(
        "table/top",
        "table",
        m.link_id("table").unwrap(),
        &[
            Vector3::new(-0.3, -0.5, 0.02),
            Vector3::new(0.3, -0.5, 0.02),
            Vector3::new(0.3, 0.5, 0.02),
            Vector3::new(-0.3, 0.5, 0.02),
        ],
    )
    .unwrap();
    let graph = Graph::factory(
        vec![gripper],
        vec![handle],
        vec![top],
        vec![face],
        &Rules::default(),
    )
    .unwrap();
    let hpi = std::f64::consts::FRAC_PI_2;
    let mut start = cell.default_q.clone();
    cell.set_robot_q(&mut start, "ur5", &[0.0, -hpi, hpi, -hpi, -hpi, 0.0])
        .unwrap();
    let mut goal = start.clone();
    cell.set_object_pose(
        &mut goal,
        "box",
        &Isometry3::translation(0.45, 0.25, 0.0251),
    )
    .unwrap();
    let problem = Problem::new(&cell, graph, start, goal).unwrap();
    (cell, problem)
}

/// The checks every plan must pass.
pub fn check_plan(cell: &Cell, problem: &Problem, plan: &Plan) {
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
    let mut data = cell.data();
    let mut kin = Data::new(&cell.model);
    let box_link = cell.model.link_id("box").unwrap();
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
        // Dense re-check: 200 samples per segment.
        for i in 0..=200 {
            let t = seg.start() + (seg.end() - seg.start()) * i as f64 / 200.0;
            let q = plan.at(cell, t);
            forward_kinematics(&cell.model, &mut kin, &q);
            let box_pose = kin.link_poses[box_link];
            let tool = kin.link_poses[graph.grippers[0].link] * graph.grippers[0].frame;
            let handle = box_pose * graph.handles[0].frame;
            if seg.carried.is_some() {
                let err = strata_core::math::pose_error(&tool, &handle);
                assert!(
                    err.norm() < 1e-6,
                    "segment {k} `{}`: grasp off by {:e} at t = {t}",
                    seg.edge,
                    err.norm()
                );
            } else {
                // A resting box does not move.
                let first = DVector::from_column_slice(&seg.waypoints[0]);
                let o = cell.object("box").unwrap().q_index;
                assert!(
                    (0..7).all(|c| (q[o + c] - first[o + c]).abs() < 1e-6),
                    "segment {k} `{}`: the resting box moved",
                    seg.edge
                );
            }
            let hits = cell.checker.collisions(&cell.model, &mut data, &q, 0.0);
            let allowed = |a: &str, b: &str| {
                (a == "box" && b.starts_with("ur5/gripper"))
                    || (b == "box" && a.starts_with("ur5/gripper"))
                    || (a == "box" && b == "table")
                    || (b == "box" && a == "table")
            };
            let bad: Vec<_> = hits
                .iter()
                .filter(|c| !allowed(&c.links.0, &c.links.1))
                .collect();
            assert!(
                bad.is_empty(),
                "segment {k} `{}` collides at t = {t}: {bad:?}",
                seg.edge
            );
        }
    }
}

#[test]
fn pick_and_place_is_solved_and_checked() {
    let (cell, problem) = pick_and_place();
    assert_eq!(problem.graph.states.len(), 5);
    let plan = solve(
        &cell,
        &problem,
        &SolveOptions {
            seed: 1,
            ..Default::default()
        },
    )
    .unwrap_or_else(|f| panic!("{f}"));
    let names: Vec<&str> = plan.segments.iter().map(|s| s.edge.as_str()).collect();
    assert!(
        names.contains(&"ur5/gripper > box/handle | f_01")
            && names.contains(&"ur5/gripper < box/handle | 0-0_10"),
        "{names:?}"
    );
    check_plan(&cell, &problem, &plan);
    // Deterministic per seed.
    let again = solve(
        &cell,
        &problem,
        &SolveOptions {
            seed: 1,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(plan.segments.len(), again.segments.len());
    for (k, (a, b)) in plan.segments.iter().zip(&again.segments).enumerate() {
        assert_eq!(a.edge, b.edge);
        for (w, (x, y)) in a.waypoints.iter().zip(&b.waypoints).enumerate() {
            for (i, (u, v)) in x.iter().zip(y).enumerate() {
                assert!(
                    u.to_bits() == v.to_bits(),
                    "seed 1 twice: segment {k} `{}` waypoint {w} coordinate {i}: {u:e} vs {v:e}",
                    a.edge
                );
            }
        }
    }
    for (k, seg) in plan.segments.iter().enumerate() {
        for (w, q) in seg.waypoints.iter().enumerate() {
            assert!(
                q.iter().all(|x| x.is_finite()),
                "segment {k} `{}` waypoint {w} is not finite: {q:?}",
                seg.edge
            );
        }
        assert!(
            seg.times
                .iter()
                .chain(&seg.fractions)
                .all(|x| x.is_finite()),
            "segment {k} times {:?} fractions {:?}",
            seg.times,
            seg.fractions
        );
    }
    for (k, (a, b)) in plan.segments.iter().zip(&again.segments).enumerate() {
        assert_eq!(a.times, b.times, "segment {k} times");
        assert_eq!(a.fractions, b.fractions, "segment {k} fractions");
        assert_eq!(a.carried, b.carried, "segment {k} carried");
    }
    assert_eq!(plan.segments, again.segments);
    // Serialisable.
    let back = Plan::from_json(&plan.to_json()).unwrap();
    assert_eq!(back.segments, plan.segments);
}

#[test]
#[ignore]
fn timing_probe() {
    let (cell, problem) = pick_and_place();
    let mut times = Vec::new();
    let mut fails = 0;
    for seed in 1..=20 {
        let t = std::time::Instant::now();
        match solve(
            &cell,
            &problem,
            &SolveOptions {
                seed,
                optimize: false,
                ..Default::default()
            },
        ) {
            Ok(p) => times.push((t.elapsed().as_secs_f64(), p.planning_time)),
            Err(f) => {
                fails += 1;
                println!("seed {seed}: {f}");
            }
        }
    }
    let mut pt: Vec<f64> = times.iter().map(|t| t.1).collect();
    pt.sort_by(f64::total_cmp);
    println!(
        "ok {} fail {fails}: median {:.3} min {:.3} max {:.3}",
        pt.len(),
        pt[pt.len() / 2],
        pt[0],
        pt[pt.len() - 1]
    );
}
