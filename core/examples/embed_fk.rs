//! Embedding the engine without scripting: load a URDF, compute forward kinematics and a
//! Jacobian, check a cell for collisions.
//!
//! cargo run --release -p strata-core --example embed_fk -- robots/panda.urdf panda_hand_tcp

use nalgebra::{DVector, Isometry3, Matrix6xX};
use std::error::Error;
use strata_core::cell::{Base, CellBuilder};
use strata_core::model::urdf::UrdfOptions;
use strata_core::model::{
    forward_kinematics, frame_jacobian, Data, Model, ReferenceFrame, ShapeSpec,
};

/// What `kinematics` computes at one configuration.
pub struct Kinematics {
    /// The configuration.
    pub q: DVector<f64>,
    /// The frame's pose in the world.
    pub pose: Isometry3<f64>,
    /// Its Jacobian, world-aligned at the frame (rows vx vy vz wx wy wz).
    pub jacobian: Matrix6xX<f64>,
    /// Whether the cell (the robot and the table) is in collision.
    pub in_collision: bool,
    /// The smallest distance between two bodies the checker checks (m).
    pub clearance: f64,
}

/// Forward kinematics and the Jacobian of `frame` of the robot in `urdf`, then the robot
/// on a table as a cell: in collision?
pub fn kinematics(urdf: &str, frame: &str) -> Result<Kinematics, Box<dyn Error>> {
    // One immutable model, one reusable buffer: nothing is allocated per evaluation.
    let model = Model::from_urdf(urdf)?;
    let mut data = Data::new(&model);
    let link = model.link_id(frame)?;
    let q = DVector::from_fn(model.nq(), |i, _| 0.1 * i as f64);
    forward_kinematics(&model, &mut data, &q);
    frame_jacobian(&model, &mut data, link, ReferenceFrame::LocalWorldAligned);
    let pose = *data.pose(link); // nalgebra::Isometry3<f64>
    let jacobian = data.jacobian.clone(); // nalgebra::Matrix6xX<f64>, linear rows first

    // A cell: the robot and a table; is q in collision?
    let mut cell = CellBuilder::new("embedded");
    cell.robot(
        "arm",
        urdf.as_ref(),
        Base::Fixed(Isometry3::identity()),
        &UrdfOptions::default(),
    )?;
    cell.obstacle(
        "table",
        vec![(
            ShapeSpec::Box {
                size: [1.0, 1.0, 0.04],
            },
            Isometry3::identity(),
        )],
        Isometry3::translation(0.5, 0.0, -0.02),
    )?;
    let cell = cell.build()?;
    let mut cq = cell.default_q.clone();
    cell.set_robot_q(&mut cq, "arm", q.as_slice())?;
    let mut buffers = cell.data();
    let clearance = cell
        .checker
        .distance(&cell.model, &mut buffers, &cq)
        .distance;
    let in_collision = cell.checker.in_collision(&cell.model, &mut buffers, &cq);
    Ok(Kinematics {
        q,
        pose,
        jacobian,
        in_collision,
        clearance,
    })
}

fn main() -> Result<(), Box<dyn Error>> {
    let mut args = std::env::args().skip(1);
    let urdf = args.next().unwrap_or_else(|| "robots/panda.urdf".into());
    let frame = args.next().unwrap_or_else(|| "panda_hand_tcp".into());
    let k = kinematics(&urdf, &frame)?;
    println!(
        "{} at q = {:?}:\n{}",
        frame,
        k.q.as_slice(),
        k.pose.to_homogeneous()
    );
    println!("Jacobian (vx vy vz wx wy wz):{}", k.jacobian);
    println!(
        "in collision: {}, clearance {:.4} m",
        k.in_collision, k.clearance
    );
    Ok(())
}
