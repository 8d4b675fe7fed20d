//! The executor's tick on its own: a loop written here drives it with a robot written
//! here (joints only, commands integrated exactly), and checks what it commands.

use crate::planning::run_scenario;
use nalgebra::DVector;
use strata_core::exec::{
    compile, ExecOptions, Executor, GripCommand, Observation, Rules, RunStatus, Step,
};
use strata_core::vision::Sensors;

/// A perfect arm: each velocity command is applied for one period, exactly.
struct Arm {
    q: DVector<f64>,
    joints: Vec<(usize, usize)>,
    t: f64,
}

impl Arm {
    fn read(&self, q: &mut DVector<f64>) -> f64 {
        for &(qi, _) in &self.joints {
            q[qi] = self.q[qi];
        }
        self.t
    }
    fn apply(&mut self, v: &DVector<f64>, dt: f64) {
        for &(qi, vi) in &self.joints {
            self.q[qi] += v[vi] * dt;
        }
        self.t += dt;
    }
}

#[test]
fn the_executor_ticks_on_its_own() {
    let (_, problem, plan) = run_scenario("scripts/pick_and_place.rhai");
    let (problem, cell) = problem.reach().unwrap();
    let (plan, _) = plan.parts();
    let graph = &problem.graph;
    let rules = Rules {
        servo: false,
        ..Rules::default()
    };
    let ctrl = compile(cell, graph, plan, &rules).unwrap();
    let sensors = Sensors::default();
    let dt = 2e-3;
    let mut ex = Executor::new(
        cell,
        graph,
        plan,
        &ctrl,
        &sensors,
        &ExecOptions::default(),
        dt,
        None,
    )
    .unwrap();
    let joints: Vec<(usize, usize)> = cell
        .robots
        .iter()
        .flat_map(|r| r.q_indices.iter().copied().zip(r.v_indices.iter().copied()))
        .collect();
    let mut arm = Arm {
        q: plan.at(cell, 0.0),
        joints: joints.clone(),
        t: 0.0,
    };
    let mut q = ex.belief().clone();
    let (mut moves, mut grips): (usize, Vec<(f64, GripCommand)>) = (0, Vec::new());
    // The largest gap between a command and the plan's own velocity, over the first
    // segment's ticks (m or rad per s).
    let mut off_plan = 0.0_f64;
    let first_end = plan.segments[0].end();
    loop {
        q.copy_from(ex.belief());
        let stamp = Ok(arm.read(&mut q));
        let obs = Observation {
            stamp,
            q: &q,
            objects_measured: false,
            tags: &[],
            cues: &[],
            poses: &[],
            truth: None,
        };
        match ex.tick(obs, &mut ()).unwrap() {
            Step::Move => {
                let t = ex.time();
                let v = ex.velocity().clone();
                if t + dt < first_end {
                    let plan_v = (plan.at(cell, t + dt) - plan.at(cell, t)) / dt;
                    for &(_, vi) in &joints {
                        off_plan = off_plan.max((v[vi] - plan_v[vi]).abs());
                    }
                }
                // Only the robot's coordinates are driven.
                assert!(v
                    .iter()
                    .enumerate()
                    .all(|(i, x)| *x == 0.0 || joints.iter().any(|j| j.1 == i)));
                ex.commanded(Ok(()), &mut ()).unwrap();
                arm.apply(&v, dt);
                ex.stepped(Ok(()));
                moves += 1;
            }
            Step::Stop => panic!("stopped at {}: {:?}", ex.time(), ex.report().status),
            Step::Grip => {
                grips.extend(ex.grip_commands().iter().map(|c| (ex.time(), c.clone())));
                ex.gripped(Ok(()), None, &mut ()).unwrap();
            }
            Step::Done => break,
        }
    }
    let mut last = ex.belief().clone();
    arm.read(&mut last);
    let report = ex.finish(Some((&last, false)));
    assert_eq!(report.status, RunStatus::Completed);
    assert_eq!(report.ticks, moves);
    // The arm starts on the plan and follows each command exactly, so the posture task's
    // error stays at rounding and the command is the plan's own velocity.
    assert!(off_plan < 1e-9, "{off_plan} rad/s off the plan");
    // Open loop: every segment ends on time, lasting its planned duration (its clock held
    // while fingers close).
    assert_eq!(report.segments.len(), plan.segments.len());
    for (r, s) in report.segments.iter().zip(&plan.segments) {
        assert_eq!(r.ended_by, "time", "{}", r.edge);
        let (took, planned) = (r.end - r.start, s.end() - s.start());
        assert!(
            (took - planned).abs() <= dt + 1e-9,
            "{}: {took} vs {planned}",
            r.edge
        );
    }
    // One close, at the end of the approach into the grasp, and one open, at the start of
    // the retreat from the release; on the box.
    let the_box = cell.objects.iter().position(|o| o.name == "box");
    assert_eq!(grips.len(), 2, "{grips:?}");
    let (closed_at, close) = &grips[0];
    let (opened_at, open) = &grips[1];
    assert!(close.close && !open.close);
    assert_eq!((close.object, open.object), (the_box, the_box));
    assert_eq!(close.gripper, "ur5/gripper");
    let at_segment_end = |t: f64| report.segments.iter().any(|s| (s.end - t).abs() < 1e-9);
    let at_segment_start = |t: f64| report.segments.iter().any(|s| (s.start - t).abs() < 1e-9);
    assert!(at_segment_end(*closed_at) && at_segment_start(*opened_at));
    // The arm reports its joints only: the executor carried the box, and believes it where
    // the plan puts it.
    let end = plan.at(cell, plan.duration());
    let final_q = DVector::from_column_slice(&report.final_q);
    let b = cell.object_pose(&final_q, "box").unwrap();
    let want = cell.object_pose(&end, "box").unwrap();
    let gap = (b.translation.vector - want.translation.vector).norm();
    assert!(gap < 2e-3, "the box is believed {gap} m off its goal");
}

/// A state older than the watchdog allows stops the robot at once; the segment then ends
/// (no gripper to close there), and the run is over, aborted, saying why.
#[test]
fn a_stale_state_stops_the_tick() {
    let (_, problem, plan) = run_scenario("scripts/pick_and_place.rhai");
    let (problem, cell) = problem.reach().unwrap();
    let (plan, _) = plan.parts();
    let ctrl = compile(cell, &problem.graph, plan, &Rules::default()).unwrap();
    let sensors = Sensors::default();
    let options = ExecOptions::default();
    let mut ex = Executor::new(
        cell,
        &problem.graph,
        plan,
        &ctrl,
        &sensors,
        &options,
        1e-3,
        None,
    )
    .unwrap();
    // The run starts at backend time 0 (else its clock starts at the first reading).
    ex.start_clock(0.0);
    let q = ex.belief().clone();
    let obs = |stamp: f64| Observation {
        stamp: Ok(stamp),
        q: &q,
        objects_measured: true,
        tags: &[],
        cues: &[],
        poses: &[],
        truth: None,
    };
    // 0.1 s old at run time 0: twice the default watchdog.
    assert_eq!(ex.tick(obs(-0.1), &mut ()).unwrap(), Step::Stop);
    assert_eq!(ex.tick(obs(0.0), &mut ()).unwrap(), Step::Grip);
    assert!(ex.grip_commands().is_empty());
    ex.gripped(Ok(()), None, &mut ()).unwrap();
    assert_eq!(ex.tick(obs(0.0), &mut ()).unwrap(), Step::Done);
    let report = ex.finish(None);
    match &report.status {
        RunStatus::Aborted { segment: 0, reason } => {
            assert_eq!(reason, "watchdog: state 0.100 s old")
        }
        s => panic!("{s:?}"),
    }
    assert_eq!(report.segments.len(), 1);
    assert_eq!(report.segments[0].ended_by, "watchdog");
    assert_eq!(report.ticks, 0);
}

/// A servoed approach whose camera never sees anything (no cameras declared) stops short
/// of its grasp after the settle time: the gripper is not closed on nothing, and the
/// report lists the grasps of the plan as not reached.
#[test]
fn an_aborted_approach_closes_no_gripper() {
    use strata_core::exec::{execute, Faults, Simulator};
    let (_, problem, plan) = run_scenario("scripts/pick_and_place.rhai");
    let (problem, cell) = problem.reach().unwrap();
    let (plan, _) = plan.parts();
    let ctrl = compile(cell, &problem.graph, plan, &Rules::default()).unwrap();
    let sensors = Sensors::default();
    let q0 = plan.at(cell, 0.0);
    let mut sim = Simulator::new(cell, sensors.clone(), Faults::default(), &q0, 1e-3).unwrap();
    let options = ExecOptions {
        settle: 0.2,
        ..ExecOptions::default()
    };
    let r = execute(
        cell,
        &problem.graph,
        plan,
        &ctrl,
        &sensors,
        &mut sim,
        &options,
        None,
        None,
    )
    .unwrap();
    let RunStatus::Aborted { segment, reason } = &r.status else {
        panic!("{:?}", r.status);
    };
    assert!(
        plan.segments[*segment].edge.ends_with("| f_12"),
        "{}",
        plan.segments[*segment].edge
    );
    assert!(reason.contains("never got a measurement"), "{reason}");
    // No gripper event: only the stop, which says why.
    assert_eq!(r.events.len(), 1, "{:?}", r.events);
    assert!(
        r.events[0]
            .1
            .starts_with("run stopped (not converged): segment 2"),
        "{:?}",
        r.events
    );
    let grasps = r.grasp_errors();
    assert_eq!(grasps.len(), 3, "grasp, held, put down");
    assert!(grasps.iter().all(|g| !g.reached));
}
