//! Plan a pick-and-place from Rust and execute it on the simulator: the cell of
//! `scripts/pick_and_place.rhai` (see `pick_and_place/mod.rs`), solved by the manipulation
//! planner, one controller per segment compiled by the default rule, run open loop.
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
use strata_core::vision::Sensors;

/// What a run gives back.
pub struct Outcome {
    /// The plan.
    pub plan: Plan,
    /// The run's report.
    pub report: RunReport,
    /// How far the box ended from its goal (m).
    pub box_error: f64,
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

    // One controller per segment, by the default rule without its camera level (this
    // cell has no cameras): the posture task tracks the plan.
    let rules = Rules {
        servo: false,
        ..Default::default()
    };
    let controllers = compile(&cell, &problem.graph, &plan, &rules)?;

    // A perfect simulator at 1 kHz, starting where the plan starts.
    let sensors = Sensors::default();
    let q0 = plan.at(&cell, 0.0);
    let mut sim = Simulator::new(&cell, sensors.clone(), Faults::default(), &q0, 1e-3)?;
    let report = execute(
        &cell,
        &problem.graph,
        &plan,
        &controllers,
        &sensors,
        &mut sim,
        &ExecOptions::default(),
        None, // no recording (`strata_core::record::Recorder` writes MCAP)
        None, // no custom tasks
    )?;

    // Where the box really is at the end.
    let end = cell.object_pose(&DVector::from_column_slice(&report.final_q), "box")?;
    let goal = cell.object_pose(&problem.goal, "box")?;
    let box_error = (end.translation.vector - goal.translation.vector).norm();
    Ok(Outcome {
        plan,
        report,
        box_error,
    })
}

fn main() -> Result<(), Box<dyn Error>> {
    let Outcome {
        plan,
        report,
        box_error,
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
    Ok(())
}
