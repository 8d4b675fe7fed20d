//! Execute a plan on a robot over ROS 2 from Rust: the pick-and-place of
//! `scripts/pick_and_place.rhai` (the cell built in Rust, see
//! `core/examples/pick_and_place/mod.rs`), planned, compiled open loop, and run on a UR5
//! driven by ros2_control instead of the simulator: the same `execute`, another backend.
//!
//! strata sim-node tests/fixtures/ros2/pick.rhai --path . --ros-domain 7 &
//! cargo run --release -p strata-ros2 --example on_a_robot -- 7

#[path = "../../core/examples/pick_and_place/mod.rs"]
mod pick_and_place;

use std::error::Error;
use std::path::Path;
use strata_core::exec::{compile, execute, ExecOptions, Rules, RunReport};
use strata_core::plan::{solve, SolveOptions};
use strata_ros2::{Ros2Options, Ros2Robot};

/// Plan, and run on the robot in DDS domain `domain` and `namespace`.
pub fn on_a_robot(
    robots: &Path,
    domain: u16,
    namespace: &str,
) -> Result<RunReport, Box<dyn Error>> {
    let (cell, problem) = pick_and_place::problem(robots)?;
    let plan = solve(
        &cell,
        &problem,
        &SolveOptions {
            seed: 1,
            timeout: 30.0,
            ..Default::default()
        },
    )?;
    let open_loop = Rules {
        servo: false,
        ..Default::default()
    };
    let controllers = compile(&cell, &problem.graph, &plan, &open_loop)?;
    let sensors = cell.sensors();

    // The robot: joint states in, short trajectories out (the next 5 periods at 500 Hz),
    // and the gripper's controller told to open and close. `connect` waits for a joint
    // state carrying every joint the cell has of the UR5.
    let options = Ros2Options {
        domain,
        namespace: namespace.into(),
        ..Default::default()
    };
    let mut robot = Ros2Robot::connect(&cell, &sensors, &options)?;
    // It must be where the plan starts: the way from anywhere else was not planned.
    robot.check_start(&plan.at(&cell, 0.0))?;

    // The watchdog: no fresh state for the connection's 3 periods stops the run.
    let run = ExecOptions {
        watchdog: options.deadline * options.dt(),
        ..Default::default()
    };
    Ok(execute(
        &cell,
        &problem.graph,
        &plan,
        &controllers,
        &sensors,
        &mut robot,
        &run,
        None,
        None,
    )?)
}

fn main() -> Result<(), Box<dyn Error>> {
    let domain = std::env::args().nth(1).map_or(Ok(0), |d| d.parse())?;
    let report = on_a_robot(Path::new("robots"), domain, "")?;
    for (t, text) in &report.events {
        println!("at {t:.3} s: {text}");
    }
    println!("{:?} after {} ticks", report.status, report.ticks);
    Ok(())
}
