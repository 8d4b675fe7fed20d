//! Plan a pick-and-place from Rust and execute it on the simulator: the cell of
//! `scripts/pick_and_place.rhai` with a camera and tags (see `pick_and_place/mod.rs`),
//! solved by the manipulation planner, one controller per segment compiled by the default
//! rule, run open loop on a perfect simulator, then servoed by the camera on one whose
//! gripper lets the box slip as it closes.
//!
//! cargo run --release -p strata-core --example plan_and_execute

mod pick_and_place;

use nalgebra::DVector;
use std::error::Error;
use std::path::Path;
use strata_core::exec::{
    compile, execute, ExecOptions, Faults, Rules, RunReport, RunStatus, Simulator,
};
use strata_core::plan::{solve, Plan, SolveOptions};

/// What a run gives back.
pub struct Outcome {
    /// The plan.
    pub plan: Plan,
    /// The run's report.
    pub report: RunReport,
    /// How far the box ended from its goal (m).
    pub box_error: f64,
    /// The servoed run's report, with the box slipping in the gripper.
    pub servoed: RunReport,
    /// How far the box ended from its goal in the servoed run (m).
    pub servoed_box_error: f64,
}

/// Plan and execute; `robots` is the folder of the robot descriptions.
pub fn plan_and_execute(robots: &Path) -> Result<Outcome, Box<dyn Error>> {
    let (cell, problem) = pick_and_place::problem(robots)?;

    // Plan: the same seed gives the same plan. A failure (`PlanFailure`) reports what
    // each edge of the graph went through.
    let options = SolveOptions {
        seed: 1,
        timeout: 30.0,
        ..Default::default()
    };
    let plan = solve(&cell, &problem, &options)?;

    // A run: one controller per segment compiled by `rules`, executed at 1 kHz on a
    // simulator with `faults` and the cell's camera and tags, starting where the plan starts.
    let sensors = cell.sensors();
    let q0 = plan.at(&cell, 0.0);
    let run = |rules: &Rules, faults: Faults| -> Result<RunReport, Box<dyn Error>> {
        let controllers = compile(&cell, &problem.graph, &plan, rules)?;
        let mut sim = Simulator::new(&cell, sensors.clone(), faults, &q0, 1e-3)?;
        Ok(execute(
            &cell,
            &problem.graph,
            &plan,
            &controllers,
            &sensors,
            &mut sim,
            &ExecOptions::default(),
            None, // no recording (`strata_core::record::Recorder` writes MCAP)
            None, // no custom tasks
        )?)
    };

    // Open loop on a perfect simulator: the default rule without its camera level, the
    // posture task tracking the plan.
    let open_loop = Rules {
        servo: false,
        ..Default::default()
    };
    let report = run(&open_loop, Faults::default())?;

    // Where the box really is at the end.
    let goal = cell.object_pose(&problem.goal, "box")?;
    let box_error_of = |r: &RunReport| -> Result<f64, Box<dyn Error>> {
        let end = cell.object_pose(&DVector::from_column_slice(&r.final_q), "box")?;
        Ok((end.translation.vector - goal.translation.vector).norm())
    };
    let box_error = box_error_of(&report)?;

    // The same plan where the box slips 1 cm as the gripper closes: the default rule's
    // camera level servos the gripper onto the handle and the box onto the table from the
    // camera's view of the tags (seen through the arm: this UR5's gripper body covers the
    // box's tags from above).
    let slipping = Faults {
        slip: [0.0, 0.01, 0.0, 0.0, 0.0, 0.0],
        occlusion: false,
        ..Default::default()
    };
    let servoed = run(&Rules::default(), slipping)?;
    let servoed_box_error = box_error_of(&servoed)?;
    Ok(Outcome {
        plan,
        report,
        box_error,
        servoed,
        servoed_box_error,
    })
}

fn main() -> Result<(), Box<dyn Error>> {
    let Outcome {
        plan,
        report,
        box_error,
        servoed,
        servoed_box_error,
    } = plan_and_execute(Path::new("robots"))?;
    println!(
        "plan: {} segments, {:.2} s",
        plan.segments.len(),
        plan.duration()
    );
    for (s, r) in plan.segments.iter().zip(&report.segments) {
        println!(
            "  {:6.2} s .. {:6.2} s  {:<45} {} ({})",
            s.start(),
            s.end(),
            s.edge,
            r.controller,
            r.ended_by
        );
    }
    for (t, text) in &report.events {
        println!("  at {t:.3} s: {text}");
    }
    if report.status != RunStatus::Completed {
        return Err(format!("the run stopped: {:?}", report.status).into());
    }
    println!(
        "run: {} ticks, {:.2} s; the box ends {:.2} mm from its goal",
        report.ticks,
        report.duration,
        box_error * 1e3
    );
    println!(
        "servoed with the box slipping 1 cm: {:?}, {} camera measurements; the box ends {:.2} mm from its goal",
        servoed.status,
        servoed.sightings,
        servoed_box_error * 1e3
    );
    Ok(())
}
