//! The embedding examples the book includes (`core/examples`, `dsl/examples`) are compiled
//! into this test as modules and run: kinematics of the Panda, a cell built in Rust that is
//! the script's (the same plan to the bit), its plan executed to within 1 mm of the goal on
//! the simulator and on the example's own backend, and a script run from Rust that hands
//! back its plan.

// Each example's `main` is not called here: it only prints what these functions return.
// Both pick-and-place examples have the cell module `pick_and_place`: two copies here.
#[allow(dead_code)]
#[path = "../../core/examples/csm_approach.rs"]
mod csm_approach;
#[allow(dead_code, clippy::duplicate_mod)]
#[path = "../../core/examples/custom_backend.rs"]
mod custom_backend;
#[allow(dead_code)]
#[path = "../../core/examples/embed_fk.rs"]
mod embed_fk;
#[allow(dead_code, clippy::duplicate_mod)]
#[path = "../../core/examples/plan_and_execute.rs"]
mod plan_and_execute;
#[allow(dead_code)]
#[path = "../../dsl/examples/run_script.rs"]
mod run_script;

use crate::file;
use crate::planning::{check_plan, run_scenario};
use strata_core::exec::RunStatus;

const GRIPPER_EVENTS: [&str; 2] = [
    "ur5/gripper closes on box/handle",
    "ur5/gripper opens, releasing box/handle",
];

#[test]
fn kinematics_from_rust() {
    let k = embed_fk::kinematics(
        file("robots/panda.urdf").to_str().unwrap(),
        "panda_hand_tcp",
    )
    .unwrap();
    // 7 revolute arm joints and the fingers' one coordinate (the second finger mimics
    // the first).
    assert_eq!(k.q.len(), 8);
    assert_eq!(k.jacobian.shape(), (6, 8));
    // A revolute joint's column turns the frame about the joint's unit axis; the fingers
    // move nothing of the hand's TCP.
    for c in 0..7 {
        let w = k.jacobian.fixed_view::<3, 1>(3, c).norm();
        assert!((w - 1.0).abs() < 1e-12, "column {c}: |w| = {w}");
    }
    assert!(k.jacobian.column(7).norm() < 1e-12, "finger column");
    let reach = k.pose.translation.vector.norm();
    assert!(reach > 0.2 && reach < 1.2, "TCP {reach} m from the base");
    // Above the table at this configuration.
    assert!(!k.in_collision && k.clearance > 0.0, "{}", k.clearance);
}

#[test]
fn plan_and_execute_from_rust_puts_the_box_on_its_goal() {
    let out = plan_and_execute::plan_and_execute(&file("robots")).unwrap();
    // The cell, graph and problem built in Rust are the script's: seed 1 gives the
    // script's plan to the bit, and it passes the dense checks.
    let (_, problem, script_plan) = run_scenario("scripts/pick_and_place.rhai");
    assert_eq!(out.plan.segments, script_plan.parts().0.segments);
    let (problem, cell) = problem.reach().unwrap();
    check_plan(cell, problem, &out.plan);
    assert_eq!(out.plan.segments.len(), 10);
    // The run: every segment, open loop, ends on time; the box within 1 mm of its goal.
    let r = &out.report;
    assert_eq!(r.status, RunStatus::Completed);
    assert_eq!(r.segments.len(), 10);
    assert!(r
        .segments
        .iter()
        .all(|s| s.controller == "posture" && s.ended_by == "time"));
    assert!(out.box_error < 1e-3, "the box ends {} m off", out.box_error);
    let texts: Vec<&str> = r.events.iter().map(|(_, t)| t.as_str()).collect();
    assert_eq!(texts, GRIPPER_EVENTS);
    // 1 kHz over the whole plan.
    assert!(
        (r.duration - out.plan.duration()).abs() < 0.05,
        "{}",
        r.duration
    );
    assert_eq!(r.ticks, (r.duration / 1e-3).round() as usize);
    // The camera and the tags declared in Rust: with the box slipping 1 cm as the gripper
    // closes, the camera level servos the approaches and the put-down, and the box still
    // ends within 2 mm of its goal (a fifth of the slip).
    let s = &out.servoed;
    assert_eq!(s.status, RunStatus::Completed, "{:?}", s.status);
    assert!(s.sightings > 100, "{} camera measurements", s.sightings);
    let servoed: Vec<&str> = s
        .segments
        .iter()
        .filter(|g| g.controller.contains("-rel-"))
        .map(|g| g.controller.as_str())
        .collect();
    assert!(
        servoed.contains(&"gripper-rel-object | posture")
            && servoed.contains(&"object-rel-surface | posture"),
        "{servoed:?}"
    );
    assert!(
        out.servoed_box_error < 2e-3,
        "servoed, the box ends {} m off",
        out.servoed_box_error
    );
}

#[test]
fn a_custom_backend_receives_every_command_and_carries_the_box() {
    let (report, driver, box_error) = custom_backend::run_on_driver(&file("robots")).unwrap();
    assert_eq!(report.status, RunStatus::Completed);
    // One velocity command per tick, at 500 Hz over the plan (8 s or more).
    assert!(report.ticks > 4000, "{} ticks", report.ticks);
    assert_eq!(driver.commands, report.ticks);
    assert!((report.duration - report.ticks as f64 * 2e-3).abs() < 1e-6);
    // Within the UR5's speed limits (3.15 rad/s), and it did move.
    assert!(
        driver.peak_speed > 0.5 && driver.peak_speed <= 3.15 + 1e-9,
        "{}",
        driver.peak_speed
    );
    // The gripper closed once and opened once, on the wrist link; the box went along.
    let closes: Vec<bool> = driver.gripper.iter().map(|&(_, _, c)| c).collect();
    assert_eq!(closes, [true, false]);
    assert!(driver.gripper[0].0 < driver.gripper[1].0);
    let texts: Vec<&str> = report.events.iter().map(|(_, t)| t.as_str()).collect();
    assert_eq!(texts, GRIPPER_EVENTS);
    assert!(box_error < 1e-3, "the box ends {box_error} m off");
    // No ground truth from a real robot: no grasp errors are reported.
    assert!(report.final_errors().is_empty());
}

#[test]
fn a_script_run_from_rust_hands_back_its_plan() {
    let out = run_script::run_script(&file("scripts/pick_and_place.rhai"), 7).unwrap();
    assert_eq!(out.printed[0], "Graph: 5 states, 10 edges");
    assert!(out
        .printed
        .iter()
        .any(|l| l.starts_with("box at the end: ")));
    assert_eq!(out.edges.len(), 10);
    assert_eq!(out.edges[0], "Loop | f");
    assert!(
        out.duration > 5.0 && out.duration < 60.0,
        "{}",
        out.duration
    );
    let [x, y, z] = out.box_end;
    let off = ((x - 0.45).powi(2) + (y - 0.25).powi(2) + (z - 0.0251).powi(2)).sqrt();
    assert!(off < 1e-3, "the box ends at {:?}", out.box_end);
    // Another seed, another plan, solved in the same session.
    assert!(
        out.replanned > 5.0 && out.replanned != out.duration,
        "{}",
        out.replanned
    );
}

/// The camera-space example: open loop the fingertip misses by several millimetres, in
/// camera space by under 1.5 mm, and the camera-space task's value at the end is the
/// fitted parameters' image of the fingertip.
#[test]
fn camera_space_manipulation_from_rust() {
    let out = csm_approach::run(&file("robots")).unwrap();
    assert!(out.open.error > 4e-3, "{}", out.open.error);
    assert!(out.csm.error < 1.5e-3, "{}", out.csm.error);
    assert!(out.csm.error < out.open.error / 4.0);
    assert_eq!(out.image.len(), 6);
    for (a, b) in out.image.iter().zip(&out.predicted) {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }
}
