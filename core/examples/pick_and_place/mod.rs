//! The cell and problem of `scripts/pick_and_place.rhai`, built in Rust: a UR5 with a
//! gripper moves a 5 cm box from (0.45, −0.25) to (0.45, +0.25) on a table, around a wall.
//! Shared by the `plan_and_execute` and `custom_backend` examples.

use nalgebra::{DVector, Isometry3, Translation3, UnitQuaternion, Vector3};
use std::error::Error;
use std::f64::consts::PI;
use std::path::Path;
use strata_core::cell::{Base, Cell, CellBuilder};
use strata_core::graph::{Graph, GraspRules};
use strata_core::model::urdf::UrdfOptions;
use strata_core::model::ShapeSpec;
use strata_core::plan::Problem;
use strata_core::vision::Pinhole;

/// A pose from a translation and URDF-style roll, pitch, yaw.
fn pose(x: f64, y: f64, z: f64, roll: f64, pitch: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

/// A box shape with side lengths `x`, `y`, `z` (m), centred on its body's frame.
fn cuboid(x: f64, y: f64, z: f64) -> Vec<(ShapeSpec, Isometry3<f64>)> {
    vec![(ShapeSpec::Box { size: [x, y, z] }, Isometry3::identity())]
}

/// The UR5's home configuration (its six joints).
pub const HOME: [f64; 6] = [0.0, -PI / 2.0, PI / 2.0, -PI / 2.0, -PI / 2.0, 0.0];

/// Where the box starts and where it must end (its centre 0.1 mm above the table top).
pub fn box_start() -> Isometry3<f64> {
    Isometry3::translation(0.45, -0.25, 0.0251)
}
/// The box's goal pose.
pub fn box_goal() -> Isometry3<f64> {
    Isometry3::translation(0.45, 0.25, 0.0251)
}

/// The cell and the problem; `robots` is the folder of `ur5_gripper.urdf`.
pub fn problem(robots: &Path) -> Result<(Cell, Problem), Box<dyn Error>> {
    // The parts: a robot bolted at the origin, two obstacles, one free object.
    let mut b = CellBuilder::new("pick and place");
    b.robot(
        "ur5",
        &robots.join("ur5_gripper.urdf"),
        Base::Fixed(Isometry3::identity()),
        &UrdfOptions::default(),
    )?;
    b.obstacle(
        "table",
        cuboid(0.6, 1.0, 0.04),
        Isometry3::translation(0.45, 0.0, -0.02),
    )?;
    b.obstacle(
        "wall",
        cuboid(0.2, 0.04, 0.2),
        Isometry3::translation(0.45, 0.0, 0.1),
    )?;
    b.object("box", cuboid(0.05, 0.05, 0.05), box_start())?;

    // The parts the task is stated with. The gripper frame (x along the fingers) and the
    // handle at the box centre, its x axis pointing down: the box is grasped from above.
    b.gripper(
        "ur5",
        "gripper",
        "wrist_3_link",
        pose(0.0, 0.1373, 0.0, PI, 0.0, PI / 2.0),
        0.03,
    )?;
    b.handle(
        "box",
        "handle",
        pose(0.0, 0.0, 0.0, 0.0, PI / 2.0, 0.0),
        0.025,
        Vector3::x(),
        [true; 6],
    )?;
    // The box rests on its bottom face; the table top holds it. Corners in the body's
    // frame, counter-clockwise seen from outside the body.
    let v = |x: f64, y: f64, z: f64| Vector3::new(x, y, z);
    let (h, z) = (0.025, -0.025);
    b.contact(
        "box",
        "surface",
        vec![v(-h, -h, z), v(-h, h, z), v(h, h, z), v(h, -h, z)],
        false,
    )?;
    b.contact(
        "table",
        "top",
        vec![
            v(-0.3, -0.5, 0.02),
            v(0.3, -0.5, 0.02),
            v(0.3, 0.5, 0.02),
            v(-0.3, 0.5, 0.02),
        ],
        false,
    )?;
    // A camera 0.9 m above the table, looking down, and fiducial tags on the box's faces,
    // on the table and on the back of the gripper: what the executor servos the approaches
    // (gripper in handle) and the put-down (box on table) with.
    b.camera(
        "overhead",
        "world",
        pose(0.45, 0.0, 0.9, PI, 0.0, -PI / 2.0),
        Pinhole::new(2000.0, 2000.0, 960.0, 720.0, 1920, 1440)?,
    )?;
    b.tag(1, 0.04, "box", pose(0.0, 0.0, h, 0.0, 0.0, 0.0))?;
    b.tag(3, 0.04, "box", pose(0.0, -h, 0.0, PI / 2.0, 0.0, 0.0))?;
    b.tag(4, 0.04, "box", pose(0.0, h, 0.0, -PI / 2.0, 0.0, 0.0))?;
    b.tag(5, 0.04, "box", pose(h, 0.0, 0.0, 0.0, PI / 2.0, 0.0))?;
    b.tag(6, 0.04, "box", pose(-h, 0.0, 0.0, 0.0, -PI / 2.0, 0.0))?;
    b.tag(10, 0.08, "table", pose(0.15, -0.35, 0.02, 0.0, 0.0, 0.0))?;
    b.tag(12, 0.08, "table", pose(0.15, 0.35, 0.02, 0.0, 0.0, 0.0))?;
    b.tag(
        20,
        0.05,
        "ur5/wrist_3_link",
        pose(0.0, 0.09, 0.0, PI / 2.0, 0.0, 0.0),
    )?;
    b.tag(
        21,
        0.05,
        "ur5/wrist_3_link",
        pose(0.0, 0.09, -0.045, PI, 0.0, 0.0),
    )?;
    let cell = b.build()?;

    // HPP's factory over every declared gripper, handle and contact: free, pre-grasp,
    // grasp-while-placed, pre-place, grasped, and the edges between them.
    let parts = cell.graph_parts(None, None)?;
    let graph = Graph::factory(
        parts.grippers,
        parts.handles,
        parts.env,
        parts.faces,
        &GraspRules::default(),
    )?;

    // Start and goal: the arm at home, the box at either end of the table.
    let mut start: DVector<f64> = cell.default_q.clone();
    cell.set_robot_q(&mut start, "ur5", &HOME)?;
    cell.set_object_pose(&mut start, "box", &box_start())?;
    let mut goal = start.clone();
    cell.set_object_pose(&mut goal, "box", &box_goal())?;
    let problem = Problem::new(&cell, graph, start, goal)?;
    Ok((cell, problem))
}
