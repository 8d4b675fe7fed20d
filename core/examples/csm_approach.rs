//! Camera-space manipulation from Rust: the cell of `scripts/csm_approach.rhai` (a Puma
//! 560 finger, a ball, three cameras the engine knows by their image size only, cues on
//! the wrist and the ball), the finger's approach run open loop and in camera space on a
//! simulator whose arm is off its nominal kinematics, and the camera-space task made from
//! the fitted view parameters.
//!
//! cargo run --release -p strata-core --example csm_approach -- robots

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use std::error::Error;
use std::f64::consts::PI;
use std::path::Path;
use strata_core::cell::{Base, Cell, CellBuilder};
use strata_core::control::task::{Measure, Task, TaskKind, Value};
use strata_core::exec::csm::{approach, ApproachOptions, ApproachRun};
use strata_core::exec::{Faults, Hand, Simulator};
use strata_core::model::urdf::UrdfOptions;
use strata_core::model::{forward_kinematics, Anchor, Data, ShapeSpec};
use strata_core::vision::{Cue, Pinhole, ViewCamera};

/// A pose from a translation and roll, pitch, yaw (rad).
fn at(x: f64, y: f64, z: f64, roll: f64, pitch: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

/// The cell and its one-finger hand.
pub fn cell(robots: &Path) -> Result<(Cell, Hand), Box<dyn Error>> {
    let mut b = CellBuilder::new("csm_approach");
    let radius = 0.08;
    b.object(
        "ball",
        vec![(ShapeSpec::Sphere { radius }, Isometry3::identity())],
        at(0.0, 0.0, 0.3, 0.0, 0.0, 0.0),
    )?;
    b.robot(
        "p1",
        &robots.join("puma560.urdf"),
        Base::Fixed(at(0.7, 0.0, 0.0, 0.0, 0.0, PI)),
        &UrdfOptions::default(),
    )?;
    // Unique cues and dots on the wrist that carries the fingertip, each on its face.
    let cue = |name: String, point: [f64; 3], unique: bool, normal: [f64; 3]| Cue {
        name,
        link: (),
        point: Point3::from(point),
        unique,
        normal: Some(Vector3::from(normal)),
    };
    for k in 0..4 {
        let a = k as f64 * PI / 2.0;
        let (c, s) = (a.cos(), a.sin());
        let z = 0.038 + 0.005 * k as f64;
        b.cue(
            cue(
                format!("wrist{k}"),
                [0.03 * c, 0.03 * s, z],
                true,
                [c, s, 0.0],
            ),
            "p1/link6",
        )?;
    }
    for k in 0..8 {
        let a = k as f64 * PI / 4.0 + PI / 8.0;
        let (c, s) = (a.cos(), a.sin());
        let z = 0.046 + 0.006 * (k % 2) as f64;
        b.cue(
            cue(
                format!("dot{k}"),
                [0.03 * c, 0.03 * s, z],
                false,
                [c, s, 0.0],
            ),
            "p1/link6",
        )?;
    }
    // Cues on the ball, facing out.
    for el in [-0.5f64, 0.0, 0.5] {
        for j in 0..4 {
            let az = j as f64 * PI / 2.0 + el;
            let d = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
            let p = [d[0] * radius, d[1] * radius, d[2] * radius];
            b.cue(cue(format!("ball_{el}_{j}"), p, true, d), "ball")?;
        }
    }
    // Three cameras: the engine is told their image size and rough distance; their poses
    // and lens are for the simulator only.
    let lens = Pinhole::new(2500.0, 2500.0, 640.0, 512.0, 1280, 1024)?;
    for (name, pose, distance) in [
        (
            "wall_a",
            at(1.9605, -2.3364, 1.1, -1.827313, 0.0, 0.698132),
            3.0,
        ),
        (
            "wall_b",
            at(1.9605, 2.3364, 1.1, -1.827313, 0.0, 2.443461),
            3.0,
        ),
        ("ceiling", at(0.3, 0.0, 1.8, -2.944197, 0.0, PI / 2.0), 1.5),
    ] {
        b.view_camera(ViewCamera {
            name: name.into(),
            width: 1280,
            height: 1024,
            world: Some((pose, lens)),
            distance: Some(distance),
        })?;
    }
    let cell = b.build()?;
    // The fingertip: 8 cm along the flange's z, 1 cm in radius; its contact 0.3 rad above
    // the ball's equator, facing the arm, approached horizontally.
    let home = Vector3::new(0.3f64.cos(), 0.0, 0.3f64.sin());
    let finger = (
        "p1".into(),
        "flange".into(),
        Vector3::new(0.0, 0.0, 0.08),
        home,
    );
    let mut hand = Hand::new(&cell, "ball", radius, 0.01, &[finger])?;
    hand.approach(0, -Vector3::x())?;
    Ok((cell, hand))
}

/// What the example finds.
pub struct Outcome {
    /// The approach on the nominal kinematics.
    pub open: ApproachRun,
    /// The approach in camera space.
    pub csm: ApproachRun,
    /// The camera-space task's value at the end (px, stacked over the cameras).
    pub image: Vec<f64>,
    /// Where the fitted parameters put the fingertip's nominal point (px, stacked).
    pub predicted: Vec<f64>,
}

/// Approach open loop and in camera space with the arm's links 3 mm off and two
/// encoders 2 mrad off.
pub fn run(robots: &Path) -> Result<Outcome, Box<dyn Error>> {
    let (cell, hand) = cell(robots)?;
    let q0 = hand.grasp(&cell, &cell.default_q)?;
    let mut faults = Faults {
        camera_noise_px: 0.3,
        ..Faults::default()
    };
    for (joint, error) in [
        ("p1/joint2", Translation3::new(0.003, -0.002, 0.001)),
        ("p1/joint4", Translation3::new(-0.001, 0.003, 0.002)),
        ("p1/joint5", Translation3::new(0.002, 0.001, -0.003)),
    ] {
        faults.misplace_joint(
            &cell.model,
            joint,
            Isometry3::from_parts(error, UnitQuaternion::identity()),
        )?;
    }
    faults.offset_encoder(&cell.model, "p1/joint2", 0.002)?;
    faults.offset_encoder(&cell.model, "p1/joint3", -0.002)?;
    let sim = || Simulator::new(&cell, cell.sensors(), faults.clone(), &q0, 5e-3);
    let open = approach(
        &cell,
        &hand,
        0,
        &mut sim()?,
        &ApproachOptions {
            csm: false,
            ..Default::default()
        },
    )?;
    let mut s = sim()?;
    let csm = approach(&cell, &hand, 0, &mut s, &ApproachOptions::default())?;

    // The camera-space task of the fingertip, with the parameters the approach fitted.
    let finger = &hand.fingers[0];
    let views: Vec<_> = csm.views.iter().flatten().map(|v| v.estimate.c).collect();
    let task = Task {
        name: "fingertip".into(),
        kind: TaskKind::CameraSpace {
            point: Anchor {
                link: finger.link,
                offset: Isometry3::translation(finger.point.x, finger.point.y, finger.point.z),
            },
            views: views.clone(),
        },
        gain: 20.0,
        measure: Measure::Model,
    };
    let mut q = cell.default_q.clone();
    use strata_core::exec::Robot;
    s.read(&mut q).map_err(|e| e.to_string())?;
    let mut data = Data::new(&cell.model);
    forward_kinematics(&cell.model, &mut data, &q);
    let image = match task.value(&data, &q) {
        Value::Vector(v) => v.as_slice().to_vec(),
        Value::Pose(_) => Vec::new(),
    };
    let tip = (data.link_poses[finger.link] * Point3::from(finger.point)).coords;
    let predicted = views
        .iter()
        .flat_map(|c| {
            let y = c.project(&tip);
            [y.x, y.y]
        })
        .collect();
    Ok(Outcome {
        open,
        csm,
        image,
        predicted,
    })
}

fn main() -> Result<(), Box<dyn Error>> {
    let robots = std::env::args().nth(1).unwrap_or_else(|| "robots".into());
    let out = run(Path::new(&robots))?;
    println!("open loop: {:.2} mm", out.open.error * 1e3);
    println!("camera space: {:.3} mm", out.csm.error * 1e3);
    for s in &out.csm.stops {
        println!(
            "  stop at {:.1} in: real gap {:.2} mm, fingertip {:.3} mm off",
            s.gap / strata_core::exec::csm::INCH,
            s.true_gap * 1e3,
            s.error * 1e3
        );
    }
    println!("the fingertip in the cameras: {:?} px", out.image);
    Ok(())
}
