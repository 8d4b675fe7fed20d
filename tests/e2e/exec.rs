//! Execution: task Jacobians against finite differences, the synthesis rule (the book's "Segment controllers and
//! execution"), the
//! deburring scenario with a base localisation error, the watchdog, and MCAP recordings.

use crate::file;
use crate::planning::run_scenario;
use nalgebra::{DVector, Isometry3, Translation3, UnitQuaternion, Vector3};
use strata_core::control::task::{Measure, Task, TaskKind, Value};
use strata_core::exec::{
    compile, execute, ExecOptions, Faults, GraspMoment, Rules, RunStatus, Simulator,
};
use strata_core::model::{forward_kinematics, Anchor, Data, Model};
use strata_core::vision::Sensors;
use strata_dsl::api::RunRef;

fn pose(x: f64, y: f64, z: f64, r: f64, p: f64, w: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, p, w),
    )
}

/// Every task's Jacobian against central differences of its value on the mobile
/// manipulator (planar base included), to 1e-6.
#[test]
fn task_jacobians_match_finite_differences() {
    let model = Model::from_urdf(file("robots/mobile_manipulator.urdf")).unwrap();
    let link = |n: &str| model.link_id(n).unwrap();
    let tip = Anchor {
        link: link("drill_tip"),
        offset: pose(0.01, -0.02, 0.03, 0.3, -0.2, 0.1),
    };
    let q = DVector::from_vec(vec![
        0.3, -0.2, 0.4, 0.1, 0.7, -0.5, -0.8, 1.2, -0.6, 0.4, 0.3, 0.02,
    ]);
    let mut data = Data::new(&model);
    // A camera on the torso looking at the tool (z toward it), so the gaze is defined.
    forward_kinematics(&model, &mut data, &q);
    let t_torso = data.link_poses[link("torso_lift_link")];
    let eye = Vector3::new(0.05, 0.0, 0.35);
    let target =
        t_torso.inverse() * (data.link_poses[link("drill_tip")] * nalgebra::Point3::origin());
    let z = (target.coords - eye).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let rot = UnitQuaternion::from_basis_unchecked(&[x, z.cross(&x), z]);
    // Look slightly past the tool, so the gaze error is not zero.
    let rot = rot * UnitQuaternion::from_euler_angles(0.05, -0.03, 0.0);
    let torso = Anchor {
        link: link("torso_lift_link"),
        offset: Isometry3::from_parts(Translation3::from(eye), rot),
    };
    let arm3 = Anchor {
        link: link("arm_3_link"),
        offset: pose(0.0, 0.02, -0.1, 0.0, 0.4, 0.0),
    };
    let tasks = [
        TaskKind::Pose(tip),
        TaskKind::Position(tip),
        TaskKind::Orientation(tip),
        TaskKind::Relative {
            a: arm3,
            b: tip,
            measured: None,
        },
        TaskKind::Gaze {
            camera: torso,
            point: tip,
        },
        TaskKind::Posture(vec![(1, 1), (4, 4), (7, 7)]),
    ];
    for kind in tasks {
        let task = Task {
            name: "t".into(),
            kind,
            gain: 1.0,
            measure: Measure::Model,
        };
        forward_kinematics(&model, &mut data, &q);
        let v0 = task.value(&data, &q);
        let j = task.jacobian(&model, &mut data);
        let h = 1e-6;
        for c in 0..model.nv() {
            let mut qp = q.clone();
            let mut qm = q.clone();
            qp[c] += h;
            qm[c] -= h;
            forward_kinematics(&model, &mut data, &qp);
            let vp = task.value(&data, &qp);
            forward_kinematics(&model, &mut data, &qm);
            let vm = task.value(&data, &qm);
            let fd: Vec<f64> = match (&v0, &vp, &vm) {
                // Body twist: log(T⁻¹ T(q ± h)) / 2h, central.
                (Value::Pose(t), Value::Pose(p), Value::Pose(m)) => {
                    let a = strata_core::math::pose_error(t, p);
                    let b = strata_core::math::pose_error(t, m);
                    ((a - b) / (2.0 * h)).iter().copied().collect()
                }
                (_, Value::Vector(p), Value::Vector(m)) => {
                    ((p - m) / (2.0 * h)).iter().copied().collect()
                }
                _ => unreachable!(),
            };
            // An orientation is a pure rotation: its rows are the twist's angular ones.
            let fd = match task.kind {
                TaskKind::Orientation(_) => fd[3..].to_vec(),
                _ => fd,
            };
            for (r, x) in fd.iter().enumerate() {
                assert!(
                    (j[(r, c)] - x).abs() < 1e-6,
                    "{:?}: J[{r},{c}] = {} vs {x}",
                    task.kind,
                    j[(r, c)]
                );
            }
        }
    }
}

/// The rule of Mirabel et al. ("Performing manufacturing tasks with a mobile manipulator",
/// §III-B): the relative pose of the gripper in the handle on
/// pre-grasp ↔ grasp edges, of the object on its surface on grasp ↔ pre-place edges, posture
/// last, and the base first for a mobile manipulator.
#[test]
fn controllers_follow_the_synthesis_rule() {
    let (_, problem, plan) = run_scenario("scripts/pick_and_place.rhai");
    let (problem, cell) = problem.reach().unwrap();
    let (plan, _) = plan.parts();
    let ctrl = compile(cell, &problem.graph, plan, &Rules::default()).unwrap();
    let got: Vec<(String, String)> = ctrl
        .iter()
        .map(|c| (c.edge.clone(), c.describe()))
        .collect();
    for (edge, stack) in &got {
        let expect = if edge.ends_with("_12") || edge.ends_with("_21") {
            "gripper-rel-object | posture"
        } else if edge.ends_with("_23") || edge.ends_with("_32") {
            "object-rel-surface | posture"
        } else {
            "posture"
        };
        assert_eq!(stack, expect, "{edge}");
    }
    // The chain of one grasp: free → pre-grasp → grasp-placement → pre-place → grasped and back.
    assert_eq!(
        got.iter().filter(|(_, s)| s != "posture").count(),
        4,
        "approach, lift, put down, retreat: {got:?}"
    );
    // Mobile: the base is level 1 everywhere.
    let (_, tour, plan) = run_scenario("scripts/deburring.rhai");
    let (tour, cell) = tour.tour().unwrap();
    let (plan, _) = plan.parts();
    let ctrl = compile(cell, &tour.graph, plan, &Rules::default()).unwrap();
    for c in &ctrl {
        // Servoed approaches and retreats rank the camera task above the base's: the base
        // moves when the arm cannot absorb the error (whole-body, the default).
        let expect = if c.edge.ends_with("_12") || c.edge.ends_with("_21") {
            "gripper-rel-object | base | posture"
        } else {
            "base | posture"
        };
        assert_eq!(c.describe(), expect, "{}", c.edge);
    }
    // Overrides by edge name, and bad names are errors that name the segment.
    let rules = Rules {
        overrides: vec![(ctrl[0].edge.clone(), vec!["posture".into()])],
        ..Rules::default()
    };
    assert_eq!(
        compile(cell, &tour.graph, plan, &rules).unwrap()[0].describe(),
        "posture"
    );
    let rules = Rules {
        overrides: vec![(ctrl[0].edge.clone(), vec!["object-rel-surface".into()])],
        ..Rules::default()
    };
    let e = compile(cell, &tour.graph, plan, &rules)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("segment 0") && e.contains("on the environment"),
        "{e}"
    );
}

/// The issue's scenario: 5 cm of base localisation error. Open loop misses each hole by
/// about the base error; the camera-measured relative pose brings the tool within 2 mm.
#[test]
fn deburring_open_loop_misses_by_the_base_error_and_servoing_reaches_2_mm() {
    let (s, _, _) = run_scenario("scripts/deburring.rhai");
    let open = s.scope.get_value::<RunRef>("open_loop").unwrap();
    let servo = s.scope.get_value::<RunRef>("servoed").unwrap();
    assert_eq!(open.report.status, RunStatus::Completed);
    assert_eq!(servo.report.status, RunStatus::Completed);
    let (a, b) = (open.report.final_errors(), servo.report.final_errors());
    assert_eq!(a.len(), 4);
    assert_eq!(b.len(), 4);
    // The base is off by |(0.05, −0.03)| = 5.8 cm and turned 0.02 rad, which moves a tool
    // about 0.8–1 m ahead by up to 2 cm more.
    for (h, p, _) in &a {
        assert!(*p > 0.03 && *p < 0.08, "{h}: open loop {p}");
    }
    for (h, p, ang) in &b {
        assert!(*p < 2e-3, "{h}: servoed {p}");
        assert!(*ang < 0.02, "{h}: servoed angle {ang}");
    }
    assert!(servo.report.sightings > 1000, "{}", servo.report.sightings);
    // Servoed segments wait for convergence; open-loop ones end on time.
    for seg in &servo.report.segments {
        if seg.edge.ends_with("_12") {
            assert_eq!(seg.ended_by, "converged", "{}", seg.edge);
        }
    }
    assert!(open.report.segments.iter().all(|s| s.ended_by == "time"));
}

/// Run `ctrl` on `sim` without cameras, default options.
fn run_sim(
    cell: &strata_core::cell::Cell,
    graph: &strata_core::graph::Graph,
    plan: &strata_core::plan::Plan,
    ctrl: &[strata_core::exec::SegmentController],
    sim: &mut Simulator,
    rec: Option<&mut strata_core::record::Recorder>,
) -> strata_core::exec::RunReport {
    execute(
        cell,
        graph,
        plan,
        ctrl,
        &Sensors::default(),
        sim,
        &ExecOptions::default(),
        rec,
        None,
    )
    .unwrap()
}

/// A robot that stops answering is stopped: the run aborts at the segment running, the
/// reason says why, and nothing panics.
#[test]
fn a_lost_link_aborts_the_run_safely() {
    let (_, problem, plan) = run_scenario("scripts/pick_and_place.rhai");
    let (problem, cell) = problem.reach().unwrap();
    let (plan, _) = plan.parts();
    let ctrl = compile(cell, &problem.graph, plan, &Rules::default()).unwrap();
    let faults = Faults {
        link_lost_at: Some(0.5),
        ..Faults::default()
    };
    let q0 = plan.at(cell, 0.0);
    let mut sim = Simulator::new(cell, Sensors::default(), faults, &q0, 1e-3).unwrap();
    let r = run_sim(cell, &problem.graph, plan, &ctrl, &mut sim, None);
    match &r.status {
        RunStatus::Aborted { segment, reason } => {
            assert_eq!(*segment, 0);
            assert!(reason.contains("link lost"), "{reason}");
        }
        s => panic!("{s:?}"),
    }
    assert!((r.duration - 0.5).abs() < 2e-3, "{}", r.duration);
    // Without faults and cameras, the posture stack tracks the plan: the run ends where
    // the plan does (camera tasks have nothing to see, so they are left out, and their
    // segments wait the settle time before aborting: use an open-loop rule).
    let rules = Rules {
        servo: false,
        ..Rules::default()
    };
    let ctrl = compile(cell, &problem.graph, plan, &rules).unwrap();
    let mut sim = Simulator::new(cell, Sensors::default(), Faults::default(), &q0, 1e-3).unwrap();
    let r = run_sim(cell, &problem.graph, plan, &ctrl, &mut sim, None);
    assert_eq!(r.status, RunStatus::Completed);
    let (_, q) = strata_core::exec::GroundTruth::truth(&sim);
    let end = plan.at(cell, plan.duration());
    let robot = &cell.robot("ur5").unwrap().q_indices;
    let off = robot
        .iter()
        .map(|&i| (q[i] - end[i]).abs())
        .fold(0.0, f64::max);
    assert!(off < 1e-3, "robot ends {off} rad off the plan");
    // The box went where the plan put it, carried by the simulated gripper.
    let b = cell.object_pose(&q, "box").unwrap();
    let want = cell.object_pose(&end, "box").unwrap();
    assert!(
        (b.translation.vector - want.translation.vector).norm() < 2e-3,
        "{b} vs {want}"
    );
}

/// An MCAP recording of a run: channels with JSON schemas, one joint state, command and
/// task error per tick, a start and an end per segment.
#[test]
fn runs_are_recorded_to_mcap() {
    open_loop_pick_and_place(|cell, problem, plan, ctrl, mut sim| {
        let path = std::env::temp_dir().join(format!("strata-run-{}.mcap", std::process::id()));
        let mut rec = strata_core::record::Recorder::create(&path).unwrap();
        let r = run_sim(cell, &problem.graph, plan, ctrl, &mut sim, Some(&mut rec));
        rec.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        let mut counts = std::collections::BTreeMap::<String, usize>::new();
        let mut last = 0u64;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            assert_eq!(m.channel.message_encoding, "json");
            assert_eq!(m.channel.schema.as_ref().unwrap().encoding, "jsonschema");
            assert!(m.log_time >= last || m.channel.topic == "/segment");
            last = last.max(m.log_time);
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            // Strata's own messages carry their run time; Foxglove's, a `timestamp`.
            let schema = &m.channel.schema.as_ref().unwrap().name;
            if schema.starts_with("strata.") {
                assert!(v["t"].is_number(), "{}", m.channel.topic);
            }
            *counts.entry(m.channel.topic.clone()).or_default() += 1;
        }
        assert_eq!(counts["/joint_state"], r.ticks);
        assert_eq!(counts["/command"], r.ticks);
        assert_eq!(counts["/task_error"], r.ticks);
        assert_eq!(counts["/segment"], 2 * plan.segments.len());
        // One event when the gripper closes on the box, one when it opens.
        assert_eq!(counts["/event"], 2);
    });
}

/// The pick-and-place plan of `scripts/pick_and_place.rhai`, compiled open loop (no
/// servoing), and a fault-free simulator at its start at 500 Hz, handed to `f`.
pub(crate) fn open_loop_pick_and_place<R>(
    f: impl FnOnce(
        &strata_core::cell::Cell,
        &strata_core::plan::Problem,
        &strata_core::plan::Plan,
        &[strata_core::exec::SegmentController],
        Simulator,
    ) -> R,
) -> R {
    let (_, problem, plan) = run_scenario("scripts/pick_and_place.rhai");
    let (problem, cell) = problem.reach().unwrap();
    let (plan, _) = plan.parts();
    let rules = Rules {
        servo: false,
        ..Rules::default()
    };
    let ctrl = compile(cell, &problem.graph, plan, &rules).unwrap();
    let q0 = plan.at(cell, 0.0);
    let sim = Simulator::new(cell, Sensors::default(), Faults::default(), &q0, 2e-3).unwrap();
    f(cell, problem, plan, &ctrl, sim)
}

/// `plan` run open loop (no servoing) on a fault-free simulator at 1 kHz from its start.
pub(crate) fn run_open_loop(
    cell: &strata_core::cell::Cell,
    graph: &strata_core::graph::Graph,
    plan: &strata_core::plan::Plan,
) -> strata_core::exec::RunReport {
    let rules = Rules {
        servo: false,
        ..Rules::default()
    };
    let ctrl = compile(cell, graph, plan, &rules).unwrap();
    let q0 = plan.at(cell, 0.0);
    let mut sim = Simulator::new(cell, Sensors::default(), Faults::default(), &q0, 1e-3).unwrap();
    strata_core::exec::execute(
        cell,
        graph,
        plan,
        &ctrl,
        &Sensors::default(),
        &mut sim,
        &strata_core::exec::ExecOptions::default(),
        None,
        None,
    )
    .unwrap()
}

/// Sim faults are validated: a base error for a cell without a mobile base is an error.
#[test]
fn bad_faults_are_errors() {
    let (mut s, problem, plan) = run_scenario("scripts/pick_and_place.rhai");
    // In the script: a bad option value, and a Rerun file from a build without Rerun, are
    // refused before anything runs, at the call's position.
    for (options, want) in [
        ("#{ occlusion: 1 }", "occlusion: expected true or false"),
        ("#{ rerun: \"x.rrd\" }", "no Rerun writer"),
    ] {
        let (sim, exec) = if options.contains("occlusion") {
            (options, "#{}")
        } else {
            ("#{}", options)
        };
        let code = format!("cell.execute(plan, rules(#{{ servo: false }}), sim({sim}), {exec})");
        let e = s.eval("bad", &code).map(|_| ()).unwrap_err().to_string();
        assert!(e.contains(want) && e.contains("bad:1:"), "{e}");
    }
    assert!(!file("x.rrd").exists() && !file("scripts/x.rrd").exists());
    let (_, cell) = problem.reach().unwrap();
    let (plan, _) = plan.parts();
    let q0 = plan.at(cell, 0.0);
    let f = Faults {
        base_error: [0.05, 0.0, 0.0],
        ..Faults::default()
    };
    let e = Simulator::new(cell, Sensors::default(), f, &q0, 1e-3)
        .unwrap_err()
        .to_string();
    assert!(e.contains("no mobile base"), "{e}");
    let e = Simulator::new(cell, Sensors::default(), Faults::default(), &q0, 0.0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("time step"), "{e}");
    let _ = Vector3::<f64>::zeros();
}

/// Fig. 6 of "Performing manufacturing tasks with a mobile manipulator": the box slips in the gripper at every grasp. Open loop, the errors
/// add up over the grasps; with the camera-measured relative poses the box still ends
/// upside down where the plan puts it.
#[test]
fn box_flip_with_slip_ends_upright_when_servoed() {
    let (s, _, plan) = run_scenario("scripts/box_flip.rhai");
    // The book shows what the script prints.
    let book = std::fs::read_to_string(file("book/src/execution.md")).unwrap();
    let out = s.take_output();
    let lines: Vec<&String> = out
        .iter()
        .filter(|l| l.contains("off the goal") || l.starts_with("box/") || l.starts_with("grasp "))
        .collect();
    assert_eq!(lines.len(), 2 + 1 + 9, "{out:?}");
    for line in lines {
        assert!(book.contains(line.as_str()), "the book lacks `{line}`");
    }
    let (plan, cell) = plan.parts();
    let open = s.scope.get_value::<RunRef>("open_loop").unwrap();
    let servo = s.scope.get_value::<RunRef>("servoed").unwrap();
    assert_eq!(
        servo.report.status,
        RunStatus::Completed,
        "{:?}",
        servo.report.status
    );
    let goal = cell
        .object_pose(&plan.at(cell, plan.duration()), "box")
        .unwrap();
    let off = |r: &RunRef| {
        let q = DVector::from_column_slice(&r.report.final_q);
        let p = cell.object_pose(&q, "box").unwrap();
        (
            (p.translation.vector - goal.translation.vector).norm(),
            (p.rotation.inverse() * goal.rotation).angle(),
        )
    };
    let (po, ao) = off(&open);
    let (ps, as_) = off(&servo);
    // Three or more grasps, each 0.1 rad of slip about the box's own axes (they add up to
    // 0.3 rad for three about one axis, less when the axes differ).
    assert!(po > 0.02 && ao > 0.2, "open loop {po} m, {ao} rad");
    assert!(ps < 2e-3 && as_ < 0.02, "servoed {ps} m, {as_} rad");
    // With occlusion on: the wrist camera keeps the box in view.
    let faults = s.scope.get_value::<rhai::Map>("faults").unwrap();
    assert!(faults["occlusion"].as_bool().unwrap());
    // Each put-down takes the slip out: the box within 1 mm and 0.01 rad of where the plan
    // puts it; held, it is the slip off (1 cm, 0.1 rad); open loop the slips add up.
    let (eo, es) = (open.report.grasp_errors(), servo.report.grasp_errors());
    assert_eq!((eo.len(), es.len()), (9, 9));
    for (k, (o, e)) in eo.iter().zip(&es).enumerate() {
        let grasps = (k / 3 + 1) as f64;
        assert!((o.object_position - 0.01 * grasps).abs() < 1e-3, "{o:?}");
        match e.moment {
            GraspMoment::PutDown => {
                assert!(e.object_position < 1e-3 && e.object_angle < 0.01, "{e:?}")
            }
            _ => assert!(
                (e.object_position - 0.01).abs() < 1e-3 && (e.object_angle - 0.1).abs() < 0.005,
                "{e:?}"
            ),
        }
    }
    // Upside down: the box's z axis points down.
    let q = DVector::from_column_slice(&servo.report.final_q);
    let p = cell.object_pose(&q, "box").unwrap();
    assert!((p.rotation * Vector3::z()).z < -0.999, "{p}");
    // Every approach into a grasp and every put-down waited for the cameras.
    for seg in &servo.report.segments {
        if seg.edge.ends_with("_12") || seg.edge.ends_with("_32") {
            assert_eq!(seg.ended_by, "converged", "{}", seg.edge);
        }
    }
}

/// The book's deburring table is what the script prints.
#[test]
fn the_books_deburring_table_is_what_the_script_prints() {
    let (s, _, _) = run_scenario("scripts/deburring.rhai");
    let out = s.take_output();
    let book = std::fs::read_to_string(file("book/src/execution.md")).unwrap();
    let table: Vec<&String> = out
        .iter()
        .filter(|l| l.starts_with("hole ") || l.starts_with("part/hole_"))
        .collect();
    assert_eq!(table.len(), 5, "{out:?}");
    for line in table {
        assert!(book.contains(line.as_str()), "the book lacks `{line}`");
    }
}

/// Other faults on the deburring cell: a miscalibrated shoulder, a drill held 1 cm off its
/// nominal pose, and a third of the camera frames lost. Open loop misses; servoed reaches
/// every hole within 3 mm.
#[test]
fn calibration_errors_and_dropped_frames_are_absorbed_by_servoing() {
    let (mut s, _, _) = run_scenario("scripts/deburring.rhai");
    let faults = r#"#{ joint_offsets: #{ "tiago/arm_2_joint": 0.01 }, origin_errors: #{ "tiago/drill_tip_joint": at(0.01, 0.0, 0.005) },
                      camera_noise_px: 0.5, latency: 0.03, drop_rate: 0.3, seed: 3 }"#;
    let _ = s.eval("faults", &format!("let f2 = {faults};")).unwrap();
    let open = s
        .eval(
            "open",
            "cell.execute(plan, rules(#{ servo: false }), sim(f2))",
        )
        .unwrap()
        .cast::<RunRef>();
    // Calibration errors leave the camera's estimate of the tip-in-hole pose about 1 mm
    // off (the drill's tag is seen at a slant, part tags come and go behind the drill):
    // segments end once the measured error is below 1 mm, not the default 2 mm.
    let servo = s
        .eval(
            "servo",
            "cell.execute(plan, rules(), sim(f2), #{ threshold: 1e-3 })",
        )
        .unwrap()
        .cast::<RunRef>();
    assert_eq!(
        servo.report.status,
        RunStatus::Completed,
        "{:?}",
        servo.report.status
    );
    for ((h, po, _), (_, ps, _)) in open
        .report
        .final_errors()
        .iter()
        .zip(servo.report.final_errors())
    {
        assert!(*po > 0.008, "{h}: open loop only {po}");
        // What is left is the camera estimate's own error, which depends on the posture the
        // plan reaches each hole in (the drill's tag seen at a slant): 0.94, 1.82, 0.61 and
        // 2.45 mm on the plan of seed 1.
        assert!(ps < 3e-3, "{h}: servoed {ps}");
    }
    // A third of the frames lost: fewer measurements than the 30 Hz of a full run.
    let full = s
        .eval(
            "full",
            "cell.execute(plan, rules(), sim(#{ camera_noise_px: 0.5, seed: 3 }))",
        )
        .unwrap()
        .cast::<RunRef>();
    let rate = |r: &RunRef| r.report.sightings as f64 / r.report.duration;
    assert!(
        rate(&servo) < 0.8 * rate(&full),
        "{} vs {}",
        rate(&servo),
        rate(&full)
    );
    // Tasks of the built-in kinds, by name in an override: a camera-measured relative pose
    // of the drill tip in hole 1 replaces the default on its approach.
    let r = s
        .eval(
            "named",
            r#"let t = relative_task("tip in hole", "part", at(-0.045, -0.5, -0.05), "tiago/drill_tip", identity(), #{ gain: 4.0, camera: true });
               cell.execute(plan, rules(#{ tasks: [t], overrides: #{ "tiago/drill > part/hole_1 | f_12": ["base", "tip in hole", "posture"] } }), sim(#{ base_error: [0.05, -0.03, 0.02], camera_noise_px: 0.5, seed: 1 }))"#,
        )
        .unwrap()
        .cast::<RunRef>();
    let seg = r
        .report
        .segments
        .iter()
        .find(|s| s.edge.ends_with("hole_1 | f_12"))
        .unwrap();
    assert_eq!(seg.controller, "base | tip in hole | posture");
    assert!(
        r.report.final_errors()[0].1 < 2e-3,
        "{:?}",
        r.report.final_errors()
    );
}

/// The stack solvers on the deburring run: the hierarchical QP (default) and the damped
/// null-space path both reach every hole (the HQP agrees with Clarabel's cascade, which is
/// 100× slower, in the control module's tests); with the joint-limit inequality level
/// first the holes are still reached and every joint stays inside its limits.
#[test]
fn solvers_agree_and_joint_limits_hold() {
    let (mut s, _, _) = run_scenario("scripts/deburring.rhai");
    let run =
        |s: &mut strata_dsl::Session, code: &str| s.eval("run", code).unwrap().cast::<RunRef>();
    // Tags never hidden, so that the durations compare the solvers and not which frames
    // the drill happened to block.
    let _ = s
        .eval("clear", "let clear = faults; clear.occlusion = false;")
        .unwrap();
    let qp = run(
        &mut s,
        r#"cell.execute(plan, rules(), sim(clear), #{ solver: "qp" })"#,
    );
    // The damped path converges more slowly: near the third hole's approach of this plan
    // it needs more than the default 5 s of settling (the whole run: 32 s against 23 s).
    let ns = run(
        &mut s,
        r#"cell.execute(plan, rules(), sim(clear), #{ solver: "nullspace", settle: 20.0 })"#,
    );
    for (a, c) in qp
        .report
        .final_errors()
        .iter()
        .zip(ns.report.final_errors())
    {
        assert!(a.1 < 2e-3 && c.1 < 2e-3, "{a:?} {c:?}");
    }
    // The undamped HQP converges faster than the damped null-space path.
    assert!(
        qp.report.duration < ns.report.duration,
        "{} vs {}",
        qp.report.duration,
        ns.report.duration
    );
    let lim = run(
        &mut s,
        r#"cell.execute(plan, rules(#{ joint_limits: true }), sim(faults))"#,
    );
    assert!(lim.report.final_errors().iter().all(|e| e.1 < 2e-3));
    let seg = &lim.report.segments[0];
    assert!(
        seg.controller.starts_with("joint-limits | base"),
        "{}",
        seg.controller
    );
    let (_, cell) = s
        .scope
        .get_value::<strata_dsl::api::ProblemRef>("problem")
        .unwrap()
        .tour()
        .map(|(t, c)| (t.start.clone(), c.clone()))
        .unwrap();
    let q = DVector::from_column_slice(&lim.report.final_q);
    let (lo, hi) = (cell.model.lower_limits(), cell.model.upper_limits());
    assert!((0..q.len()).all(|i| q[i] >= lo[i] - 1e-9 && q[i] <= hi[i] + 1e-9));
}

/// Occlusion, on the pick-and-place cell: the wall (0.2 × 0.04 × 0.2 m at x = 0.45, y = 0)
/// stands between a camera at y = +0.6 and a tag on the box's +y face (the line of sight
/// crosses the wall's plane 4.7 cm above the table, inside it). A camera at y = −0.9 sees
/// the box's −y face tag either way. With `occlusion: false` both cameras see the box.
#[test]
fn bodies_hide_tags_from_cameras() {
    use strata_core::exec::{Cameras, Robot};
    use strata_core::vision::{Camera, Estimator, Pinhole, Tag};
    let (_, problem, plan) = run_scenario("scripts/pick_and_place.rhai");
    let (_, cell) = problem.reach().unwrap();
    let q0 = plan.parts().0.at(cell, 0.0);
    let body = cell.objects[0].link;
    // Optical axis (z) from `eye` to the box's centre, x to the right, y down.
    let target = Vector3::new(0.45, -0.25, 0.0251);
    let look = |eye: Vector3<f64>| {
        let z = (target - eye).normalize();
        let x = z.cross(&Vector3::z()).normalize();
        let r = nalgebra::Rotation3::from_basis_unchecked(&[x, z.cross(&x), z]);
        Isometry3::from_parts(
            Translation3::from(eye),
            UnitQuaternion::from_rotation_matrix(&r),
        )
    };
    let camera = |name: &str, eye| Camera {
        name: name.into(),
        intrinsics: Pinhole {
            fx: 1000.0,
            fy: 1000.0,
            cx: 640.0,
            cy: 480.0,
            width: 1280,
            height: 960,
        },
        link: 0,
        offset: look(eye),
    };
    let tag = |id, y: f64, rx: f64| Tag {
        id,
        size: 0.04,
        link: body,
        offset: pose(0.0, y, 0.0, rx, 0.0, 0.0),
    };
    let sensors = Sensors {
        cameras: vec![
            camera("behind the wall", Vector3::new(0.45, 0.6, 0.1)),
            camera("in front", Vector3::new(0.45, -0.9, 0.1)),
        ],
        // +y face: the tag's z turned onto +y (−90° about x); −y face: +90°.
        tags: vec![
            tag(1, 0.025, -std::f64::consts::FRAC_PI_2),
            tag(2, -0.025, std::f64::consts::FRAC_PI_2),
        ],
        ..Sensors::default()
    };
    for occlusion in [true, false] {
        let faults = Faults {
            occlusion,
            ..Faults::default()
        };
        let mut sim = Simulator::new(cell, sensors.clone(), faults, &q0, 1e-3).unwrap();
        // What the detector reports, made into sightings by the engine's estimator.
        let mut estimator = Estimator::new(&cell.model, &sensors).unwrap();
        let (mut corners, mut seen) = (Vec::new(), Vec::new());
        let still = DVector::zeros(cell.model.nv());
        for _ in 0..200 {
            sim.command(&still).unwrap();
            sim.step().unwrap();
            corners.clear();
            sim.observe(&mut corners);
            estimator.estimate(&corners, &mut seen);
        }
        let by = |c: usize| {
            seen.iter()
                .filter(|s| s.camera == c && s.link == body)
                .count()
        };
        // 0.2 s at 30 frames/s: 6 or 7 exposures.
        assert!((6..=7).contains(&by(1)), "in front: {}", by(1));
        if occlusion {
            assert_eq!(by(0), 0, "seen through the wall");
        } else {
            assert_eq!(by(0), by(1));
        }
    }
}

/// The built-in tasks of the DSL drive a real run: on pick-and-place, the transfer loop
/// (`Loop | 0-0`) runs with the tool's world pose, position or orientation as level 2 over
/// the posture (open loop: the cell has no camera). With the wrong
/// sign or frame in a Jacobian the tool would leave the planned path and fight the
/// posture; each run instead ends where the plan does and carries the box where it puts it.
#[test]
fn built_in_tasks_follow_the_plan() {
    let (mut s, _, plan) = run_scenario("scripts/pick_and_place.rhai");
    let (plan, cell) = plan.parts();
    let end = plan.at(cell, plan.duration());
    let robot = cell.robot("ur5").unwrap().q_indices.clone();
    let goal = cell.object_pose(&end, "box").unwrap();
    let tool = r#""ur5/wrist_3_link", at(0.0, 0.1373, 0.0)"#;
    for task in [
        format!(r#"pose_task("tool", {tool}, 10.0)"#),
        format!(r#"position_task("tool", {tool}, 10.0)"#),
        format!(r#"orientation_task("tool", {tool}, 10.0)"#),
    ] {
        let code = format!(
            r#"let t = {task};
               cell.execute(plan, rules(#{{ servo: false, tasks: [t], overrides: #{{ "Loop | 0-0": ["tool", "posture"] }} }}), sim(#{{}}))"#
        );
        let r = s.eval("run", &code).unwrap().cast::<RunRef>();
        assert_eq!(r.report.status, RunStatus::Completed, "{task}");
        let seg = r
            .report
            .segments
            .iter()
            .find(|g| g.edge == "Loop | 0-0")
            .unwrap();
        assert_eq!(seg.controller, "tool | posture", "{task}");
        let q = DVector::from_column_slice(&r.report.final_q);
        let off = robot
            .iter()
            .map(|&i| (q[i] - end[i]).abs())
            .fold(0.0, f64::max);
        assert!(off < 1e-3, "{task}: the robot ends {off} rad off the plan");
        let p = cell.object_pose(&q, "box").unwrap();
        assert!(
            (p.translation.vector - goal.translation.vector).norm() < 1e-3,
            "{task}: box at {p}"
        );
    }
}

/// Every built-in level's name is taken: a task called `joint-limits` (or `posture`) is
/// refused when the rules are made, naming the built-in levels, instead of being shadowed
/// by the built-in level; in Rust, `compile` refuses rules holding such a task.
#[test]
fn a_task_with_a_built_in_levels_name_is_refused() {
    use strata_core::exec::rules::{compile, Rules, BUILT_IN_TASKS};
    let (mut s, problem, plan) = run_scenario("scripts/pick_and_place.rhai");
    let tool = r#""ur5/wrist_3_link", at(0.0, 0.1373, 0.0)"#;
    for name in BUILT_IN_TASKS {
        let code = format!(
            r#"let t = pose_task("{name}", {tool}, 10.0);
               rules(#{{ tasks: [t] }})"#
        );
        let e = s.eval("run", &code).unwrap_err();
        assert!(
            e.message
                .contains(&format!("tasks[0]: the name `{name}` is taken"))
                && e.message.contains("joint-limits, base"),
            "{name}: {}",
            e.message
        );
    }
    let (problem, cell) = problem.reach().unwrap();
    let (plan, _) = plan.parts();
    let mut rules = Rules::default();
    assert!(compile(cell, &problem.graph, plan, &rules).is_ok());
    rules.custom.push(("joint-limits".into(), 1, 1.0));
    let e = compile(cell, &problem.graph, plan, &rules).unwrap_err();
    assert!(
        e.to_string()
            .contains("task `joint-limits`: the name is a built-in task's"),
        "{e}"
    );
    rules.custom = vec![("tip".into(), 1, 1.0), ("tip".into(), 2, 1.0)];
    let e = compile(cell, &problem.graph, plan, &rules).unwrap_err();
    assert!(
        e.to_string().contains("task `tip` is declared twice"),
        "{e}"
    );
}

/// A controller carries its segment's states by index, resolved once when compiled: a
/// controller list that does not fit the plan and the graph (another plan's, or edited) is
/// refused before the robot moves, naming the controller.
#[test]
fn controllers_compiled_for_another_plan_are_refused() {
    use strata_core::vision::Sensors;
    let (_, problem, plan) = run_scenario("scripts/pick_and_place.rhai");
    let (problem, cell) = problem.reach().unwrap();
    let (plan, _) = plan.parts();
    let graph = &problem.graph;
    let mut ctrl = compile(cell, graph, plan, &Rules::default()).unwrap();
    for (c, s) in ctrl.iter().zip(&plan.segments) {
        assert_eq!(graph.states[c.states.0].name, s.from);
        assert_eq!(graph.states[c.states.1].name, s.to);
    }
    ctrl.swap(1, 2);
    let sensors = Sensors::default();
    let q0 = plan.at(cell, 0.0);
    let mut sim = Simulator::new(cell, sensors.clone(), Faults::default(), &q0, 1e-3).unwrap();
    let e = execute(
        cell,
        graph,
        plan,
        &ctrl,
        &sensors,
        &mut sim,
        &ExecOptions::default(),
        None,
        None,
    )
    .unwrap_err();
    assert!(
        e.to_string().starts_with(&format!(
            "controller 1 was compiled for another plan or graph: it runs `{}`",
            plan.segments[2].edge
        )),
        "{e}"
    );
}

/// The issue's draws of a base localised up to 10 cm and 0.05 rad off: the cameras'
/// correction of the model, held between images, and the base moving on servoed
/// approaches (whole-body, the default) put every hole within 2 mm. With the base held to
/// its plan the arm alone runs into its joint limits; the run's final errors still list
/// every hole, marked reached or not.
#[test]
fn servoing_absorbs_a_base_localised_10_cm_off() {
    let (mut s, _, _) = run_scenario("scripts/deburring.rhai");
    for (k, faults) in [
        "#{ base_error: [0.10, -0.05, 0.05], camera_noise_px: 1.0, latency: 0.03, seed: 2 }",
        "#{ base_error: [-0.08, 0.06, -0.04], camera_noise_px: 0.5, latency: 0.03, seed: 3 }",
        "#{ base_error: [-0.0884, 0.0015, -0.0463], camera_noise_px: 0.434, latency: 0.003, drop_rate: 0.027, seed: 2 }",
    ]
    .iter()
    .enumerate()
    {
        let run = s
            .eval(
                "servo",
                &format!("cell.execute(plan, rules(), sim({faults}))"),
            )
            .unwrap()
            .cast::<RunRef>();
        assert_eq!(run.report.status, RunStatus::Completed, "draw {k}");
        let errors = run.report.grasp_errors();
        assert_eq!(errors.len(), 4);
        for e in &errors {
            assert!(e.reached, "draw {k}: {}", e.handle);
            assert!(e.position < 2e-3, "draw {k}: {} {}", e.handle, e.position);
        }
        // The base moved on the approaches: the controller ranks the camera task above it.
        let approach = &run.report.segments[1];
        assert_eq!(approach.controller, "gripper-rel-object | base | posture");
    }
    let held = s
        .eval(
            "held",
            "let held = cell.execute(plan, rules(#{ whole_body: false }), sim(#{ base_error: [-0.0884, 0.0015, -0.0463], camera_noise_px: 0.434, latency: 0.003, drop_rate: 0.027, seed: 2 })); held",
        )
        .unwrap()
        .cast::<RunRef>();
    assert_eq!(
        held.report.segments[1].controller,
        "base | gripper-rel-object | posture"
    );
    // The arm alone runs into its limits on the first approach.
    assert!(
        matches!(&held.report.status, RunStatus::Aborted { segment: 1, reason } if reason.contains("did not converge")),
        "{:?}",
        held.report.status
    );
    let errors = held.report.grasp_errors();
    assert_eq!(errors.len(), 4, "every hole the plan visits");
    assert!(errors.iter().all(|e| !e.reached));
    // Measured where the segment ran (the first hole, missed), not where it never did.
    for e in &errors {
        let ran = held.report.segments.iter().any(|s| s.index == e.segment);
        assert_eq!(ran, !e.position.is_nan(), "{}", e.handle);
    }
    assert!(errors[0].position > 2e-3, "{}", errors[0].position);
    // A script printing a table over them gets a row per hole.
    let rows = s
        .eval(
            "table",
            "let t = []; for e in held.final_errors() { t.push(`${e.handle} ${e.reached} ${e.position}`); } t.len()",
        )
        .unwrap()
        .cast::<i64>();
    assert_eq!(rows, 4);
}

/// Relocalisation: held still where the first approach starts, the robot's camera measures
/// the base error the simulator was given (8 cm, 0.04 rad) to 2 mm and 2 mrad; the task
/// replanned on the cell as measured reaches every hole within 2 mm open loop, where the
/// plan made before misses by centimetres. The book shows the script's table.
#[test]
fn relocalisation_measures_the_base_and_the_replanned_task_reaches_the_holes() {
    let (mut s, _, _) = run_scenario("scripts/relocalisation.rhai");
    let out = s.take_output();
    let book = std::fs::read_to_string(file("book/src/execution.md")).unwrap();
    let table: Vec<&String> = out
        .iter()
        .filter(|l| {
            l.starts_with("hole ")
                || l.starts_with("part/hole_")
                || l.starts_with("Relocalisation:")
        })
        .collect();
    assert_eq!(table.len(), 6, "{out:?}");
    for line in table {
        assert!(book.contains(line.as_str()), "the book lacks `{line}`");
    }
    let e: Vec<f64> = s
        .eval("t", "measured.error")
        .unwrap()
        .into_typed_array::<f64>()
        .unwrap();
    let truth = [0.06, -0.05, 0.04];
    assert!(
        (e[0] - truth[0]).abs() < 2e-3 && (e[1] - truth[1]).abs() < 2e-3,
        "{e:?}"
    );
    assert!((e[2] - truth[2]).abs() < 2e-3, "{e:?}");
    let open = s.scope.get_value::<RunRef>("open_loop").unwrap();
    let relocalised = s.scope.get_value::<RunRef>("relocalised").unwrap();
    assert_eq!(relocalised.report.status, RunStatus::Completed);
    for (o, r) in open
        .report
        .grasp_errors()
        .iter()
        .zip(relocalised.report.grasp_errors())
    {
        assert!(o.position > 0.03, "{o:?}");
        assert!(r.reached && r.position < 2e-3, "{r:?}");
    }
    // The same by hand: the problem relocalised by the measurement, solved with the same
    // seed, run on the same faults, is the very run the option made.
    let by_hand = s
        .eval(
            "by hand",
            "cell.execute(problem.relocalised(measured).solve(#{ seed: 1 }), rules(#{ servo: false }), sim(faults))",
        )
        .unwrap()
        .cast::<RunRef>();
    let (h, o) = (
        by_hand.report.grasp_errors(),
        relocalised.report.grasp_errors(),
    );
    assert_eq!(h.len(), o.len());
    for (h, o) in h.iter().zip(&o) {
        assert!((h.position - o.position).abs() < 1e-12, "{h:?} {o:?}");
    }
    // What cannot be relocalised is refused, naming why.
    for (code, want) in [
        (
            "cell.relocalise(plan, sim(faults), #{ at: -1.0 })",
            "`at` -1 s is not in the plan",
        ),
        (
            "cell.relocalise(plan, sim(faults), #{ duration: 0.0 })",
            "relocalisation time must be in (0, 60] s",
        ),
        (
            "cell.relocalise(plan, sim(faults))",
            "no camera on a mobile robot saw a tag on a body fixed in the cell",
        ),
        (
            "cell.execute(plan, rules(), sim(faults), #{ relocalise: #{ problem: 1 } })",
            "relocalise: `problem` must be the Problem",
        ),
        (
            "cell.execute(plan, rules(), sim(faults), #{ relocalise: #{ problem: problem, at: 1e9 } })",
            "relocalise: `at` 1000000000 s is not in the plan",
        ),
    ] {
        let e = s.eval("bad", code).map(|_| ()).unwrap_err().message;
        assert!(e.contains(want), "{code}: {e}");
    }
}

/// Handing back: with the base 8 cm off and holding its plan, the first approach does not
/// converge; planned again, the robot backs off to where that approach started, its camera
/// measures the base error the simulator was given (to 2 mm and 2 mrad), and the rest of
/// the tour, planned from there on the cell as measured, reaches every hole within 2 mm.
/// The joined report numbers the segments of both plans on, lists each hole once, and
/// records the hand-back; a recording of it holds both plans' ticks. The book shows the
/// script's table.
#[test]
fn a_segment_that_hands_back_is_planned_again_from_the_measured_state() {
    // The temporary folder is one of the cell's, for the recording.
    let scratch = std::env::temp_dir();
    let mut s = strata_dsl::Session::new(strata_dsl::SessionOptions {
        script_dir: file("scripts"),
        paths: vec![scratch.clone()],
        capture_output: true,
        ..Default::default()
    });
    let script = file("scripts/replanning.rhai");
    if let Err(d) = s.run_file(&script) {
        panic!("{}", d.render(&std::fs::read_to_string(&script).unwrap()));
    }
    let plan = s
        .scope
        .get_value::<strata_dsl::api::PlanRef>("plan")
        .unwrap();
    let out = s.take_output();
    let book = std::fs::read_to_string(file("book/src/execution.md")).unwrap();
    let table: Vec<&String> = out
        .iter()
        .filter(|l| {
            l.starts_with("hole ") || l.starts_with("part/hole_") || l.starts_with("hand-back at")
        })
        .collect();
    assert_eq!(table.len(), 6, "{out:?}");
    for line in table {
        assert!(book.contains(line.as_str()), "the book lacks `{line}`");
    }
    let aborted = s.scope.get_value::<RunRef>("aborted").unwrap();
    assert!(
        matches!(&aborted.report.status, RunStatus::Aborted { segment: 1, reason } if reason.contains("did not converge")),
        "{:?}",
        aborted.report.status
    );
    let run = s.scope.get_value::<RunRef>("replanned").unwrap();
    let r = &run.report;
    assert_eq!(r.status, RunStatus::Completed);
    assert_eq!(r.replanned.len(), 1, "{:?}", r.replanned);
    let again = &r.replanned[0];
    assert_eq!(again.segment, 1);
    assert!(again.backed_off, "{again:?}");
    assert_eq!(again.edge, plan.parts().0.segments[1].edge);
    let truth = [-0.08, 0.02, -0.03];
    for (e, t) in again.error.iter().zip(truth) {
        assert!((e - t).abs() < 2e-3, "{:?}", again.error);
    }
    // The first plan's two segments (the second handed back), then every segment of the
    // new one, numbered on.
    assert_eq!(r.segments.len(), 2 + again.segments, "{}", r.segments.len());
    for (k, seg) in r.segments.iter().enumerate() {
        assert_eq!(seg.index, k);
    }
    assert_eq!(r.segments[1].ended_by, "not converged");
    // After the hand-back the robot backs off and holds still before the new plan runs.
    assert!(
        r.segments[2].start > r.segments[1].end + 1.0,
        "{:?}",
        (r.segments[1].end, r.segments[2].start)
    );
    let holes: Vec<_> = r.grasp_errors();
    assert_eq!(
        holes.iter().map(|e| e.handle.as_str()).collect::<Vec<_>>(),
        ["part/hole_1", "part/hole_2", "part/hole_3", "part/hole_4"]
    );
    for e in &holes {
        assert!(e.reached && e.position < 2e-3, "{e:?}");
        assert!(e.segment >= 2, "{e:?}");
    }
    // Its duration is the simulator's clock: both runs, the back-off and the hold.
    let last = r.segments.last().unwrap().end;
    assert!((r.duration - last).abs() < 0.1, "{} {last}", r.duration);
    // Without retries, the same hand-back ends the run, saying why, every hole listed.
    let none = s
        .eval(
            "no retries",
            "cell.execute(plan, held, sim(faults), #{ replan: #{ problem: problem, retries: 0 } })",
        )
        .unwrap()
        .cast::<RunRef>();
    match &none.report.status {
        RunStatus::HandedBack {
            segment: 1, reason, ..
        } => {
            assert!(
                reason.contains("not planned again: 0 retries made"),
                "{reason}"
            )
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(none.report.grasp_errors().len(), 4);
    assert!(none.report.grasp_errors().iter().all(|e| !e.reached));
    // Recorded: one file, both plans' ticks on one clock.
    let path = scratch.join(format!("strata-replan-{}.mcap", std::process::id()));
    s.scope.push("path", path.display().to_string());
    let recorded = s
        .eval(
            "recorded",
            "cell.execute(plan, held, sim(faults), #{ replan: replan, record: path })",
        )
        .unwrap()
        .cast::<RunRef>();
    let bytes = std::fs::read(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    let (mut ticks, mut starts, mut last) = (0, Vec::new(), 0.0_f64);
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        match m.channel.topic.as_str() {
            "/joint_state" => {
                ticks += 1;
                last = last.max(v["t"].as_f64().unwrap());
            }
            "/segment" if v["event"] == "start" => starts.push(v["index"].as_u64().unwrap()),
            _ => {}
        }
    }
    assert_eq!(ticks, recorded.report.ticks);
    // Numbered as the report numbers them: on from one plan to the next.
    let want: Vec<u64> = recorded
        .report
        .segments
        .iter()
        .map(|s| s.index as u64)
        .collect();
    assert_eq!(starts, want);
    assert!(last > recorded.report.replanned[0].time + 1.0, "{last}");
    // What cannot be planned again is refused, naming why.
    for (code, want) in [
        (
            "cell.execute(plan, held, sim(faults), #{ replan: #{ retries: 1 } })",
            "replan: give `problem`",
        ),
        (
            "cell.execute(plan, held, sim(faults), #{ replan: #{ problem: problem, retries: 11 } })",
            "replan `retries` must be in [0, 10]",
        ),
        (
            "cell.execute(plan, held, sim(faults), #{ on_failure: \"abort\", replan: replan })",
            "`on_failure` must be \"hand_back\"",
        ),
        (
            "cell.execute(plan, held, sim(faults), #{ replan: #{ problem: problem, duration: 0.0 } })",
            "replan `duration` must be in (0, 60] s",
        ),
    ] {
        let e = s.eval("bad", code).map(|_| ()).unwrap_err().message;
        assert!(e.contains(want), "{code}: {e}");
    }
}

/// A camera-measured task with no image for `stale` is left out and the posture drives
/// until a camera sees its bodies again; both moments are events of the run. With 80 % of
/// the frames dropped and `stale` 0.2 s, the task goes stale 0.2 s after an image (later
/// for the first of a segment, whose correction comes from the segment before) and is
/// measured again at the next. Left out that often, the approach does not converge: the
/// drill goes in on the posture, off by the base's error, where it hides its tag.
#[test]
fn a_stale_camera_task_is_left_out_until_seen_again() {
    let fixture = file("tests/fixtures/ros2/drill.rhai");
    let script = std::fs::read_to_string(&fixture).unwrap().replace(
        "cell.execute(plan, rules(), sim(faults))",
        "cell.execute(plan, rules(), sim(#{ base_error: [0.05, -0.03, 0.02], camera_noise_px: 0.5, latency: 0.03, drop_rate: 0.8, seed: 2 }), #{ stale: 0.2 })",
    );
    assert!(script.contains("stale: 0.2"));
    let mut s = strata_dsl::Session::new(strata_dsl::SessionOptions {
        script_dir: file("tests/fixtures/ros2"),
        paths: vec![file("")],
        capture_output: true,
        ..Default::default()
    });
    if let Err(d) = s.eval("stale", &script) {
        panic!("{}", d.render(&script));
    }
    let run = s.scope.get_value::<RunRef>("run").unwrap();
    let events: Vec<&(f64, String)> = run
        .report
        .events
        .iter()
        .filter(|(_, e)| e.contains("stale (") || e.contains("measured again"))
        .collect();
    assert!(events.len() >= 6, "{:?}", run.report.events);
    // Stale, measured again, stale, ...: each stale 0.2 s after the last image.
    for (k, (_, e)) in events.iter().enumerate() {
        if k % 2 == 0 {
            let age: f64 = e
                .split("stale (")
                .nth(1)
                .unwrap()
                .split(' ')
                .next()
                .unwrap()
                .parse()
                .unwrap();
            assert!(age >= 0.2 && (k == 0 || age <= 0.21), "{e}");
        } else {
            assert!(
                e.contains("task `gripper-rel-object` measured again"),
                "{e}"
            );
        }
    }
    assert!(
        matches!(&run.report.status, RunStatus::Aborted { segment: 1, reason } if reason.contains("did not converge")),
        "{:?}",
        run.report.status
    );
}
