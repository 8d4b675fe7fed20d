//! Execute a plan on your own backend: what a robot driver implements. `ArmDriver` stands
//! in for one: it integrates the velocity commands on its joints one control period late
//! (as a command sent over a network arrives), and counts what it receives. It reports its
//! joints only, as a real arm does: the executor carries the box its gripper holds, in its
//! belief of where the objects are.
//!
//! cargo run --release -p strata-core --example custom_backend

mod pick_and_place;

use nalgebra::DVector;
use std::error::Error;
use std::path::Path;
use strata_core::cell::Cell;
use strata_core::exec::{
    compile, execute, Backend, BackendError, ExecOptions, GripCommand, Robot, Rules, RunReport,
    RunStatus,
};
use strata_core::plan::{solve, SolveOptions};
use strata_core::vision::Sensors;

/// A robot driver's side of the executor.
pub struct ArmDriver {
    cell: Cell,
    /// The joints' positions, in the cell's layout (other coordinates unused).
    q: DVector<f64>,
    /// `(q index, v index)` of every robot joint.
    joints: Vec<(usize, usize)>,
    /// The command received this period, and the one being applied.
    received: DVector<f64>,
    applied: DVector<f64>,
    time: f64,
    dt: f64,
    /// Velocity commands received.
    pub commands: usize,
    /// The largest joint speed commanded (rad/s).
    pub peak_speed: f64,
    /// Gripper commands received: `(time s, link, closed)`.
    pub gripper: Vec<(f64, usize, bool)>,
}

impl ArmDriver {
    /// A driver of `cell`'s robots, starting at `q0`, with a control period `dt` (s).
    pub fn new(cell: &Cell, q0: &DVector<f64>, dt: f64) -> Self {
        let joints = cell
            .robots
            .iter()
            .flat_map(|r| r.q_indices.iter().copied().zip(r.v_indices.iter().copied()))
            .collect();
        let nv = cell.model.nv();
        ArmDriver {
            cell: cell.clone(),
            q: q0.clone(),
            joints,
            received: DVector::zeros(nv),
            applied: DVector::zeros(nv),
            time: 0.0,
            dt,
            commands: 0,
            peak_speed: 0.0,
            gripper: Vec::new(),
        }
    }
}

impl Robot for ArmDriver {
    fn read(&mut self, q: &mut DVector<f64>) -> Result<f64, BackendError> {
        // A real driver writes the latest joint state received and returns its time stamp;
        // the executor's watchdog stops the robot when it is older than allowed.
        for &(qi, _) in &self.joints {
            q[qi] = self.q[qi];
        }
        Ok(self.time)
    }

    fn command(&mut self, velocity: &DVector<f64>) -> Result<(), BackendError> {
        if velocity.len() != self.received.len() || velocity.iter().any(|v| !v.is_finite()) {
            return Err(BackendError::Rejected("bad velocity command".into()));
        }
        self.commands += 1;
        self.peak_speed = self.peak_speed.max(velocity.amax());
        self.received.copy_from(velocity);
        Ok(())
    }

    fn grip(&mut self, command: &GripCommand) -> Result<(), BackendError> {
        // A real driver sends the gripper its goal and says whether it was taken.
        self.gripper.push((self.time, command.link, command.close));
        Ok(())
    }

    fn stop(&mut self) {
        self.received.fill(0.0);
        self.applied.fill(0.0);
    }

    fn step(&mut self) -> Result<(), BackendError> {
        // The command sent last period arrives now.
        std::mem::swap(&mut self.applied, &mut self.received);
        for &(qi, vi) in &self.joints {
            self.q[qi] += self.applied[vi] * self.dt;
        }
        self.time += self.dt;
        Ok(())
    }

    fn dt(&self) -> f64 {
        self.dt
    }
}

/// No cameras, no ground truth: the defaults.
impl Backend for ArmDriver {}

/// Plan the pick-and-place and run it on an `ArmDriver` at 500 Hz.
pub fn run_on_driver(robots: &Path) -> Result<(RunReport, ArmDriver, f64), Box<dyn Error>> {
    let (cell, problem) = pick_and_place::problem(robots)?;
    let plan = solve(&cell, &problem, &SolveOptions::default())?;
    let rules = Rules {
        servo: false,
        ..Default::default()
    };
    let controllers = compile(&cell, &problem.graph, &plan, &rules)?;
    let mut driver = ArmDriver::new(&cell, &plan.at(&cell, 0.0), 2e-3);
    let report = execute(
        &cell,
        &problem.graph,
        &plan,
        &controllers,
        &Sensors::default(),
        &mut driver,
        &ExecOptions::default(),
        None,
        None,
    )?;
    let end = cell.object_pose(&DVector::from_column_slice(&report.final_q), "box")?;
    let goal = cell.object_pose(&problem.goal, "box")?;
    let box_error = (end.translation.vector - goal.translation.vector).norm();
    Ok((report, driver, box_error))
}

fn main() -> Result<(), Box<dyn Error>> {
    let (report, driver, box_error) = run_on_driver(Path::new("robots"))?;
    if report.status != RunStatus::Completed {
        return Err(format!("the run stopped: {:?}", report.status).into());
    }
    println!(
        "driver: {} velocity commands in {} ticks, peak joint speed {:.3} rad/s",
        driver.commands, report.ticks, driver.peak_speed
    );
    for (t, link, closed) in &driver.gripper {
        let name = &driver.cell.model.links()[*link].name;
        let what = if *closed { "close" } else { "open" };
        println!("  at {t:.3} s: {what} the gripper on {name}");
    }
    println!("the box ends {:.2} mm from its goal", box_error * 1e3);
    Ok(())
}
