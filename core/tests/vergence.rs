//! Eye-vergence visual servoing on the simulator: the Panda with a stereo head follows a
//! marker moving sideways as 150 cos(ωt) mm, its pose tracked by the 1-step GA in rendered
//! images; with the cameras verging and with them fixed.

use nalgebra::{DVector, Isometry3, Matrix3, Rotation3, UnitQuaternion};
use std::path::Path;
use strata_core::cell::{Base, Cell, CellBuilder};
use strata_core::exec::vergence::{servo, VergenceOptions};
use strata_core::model::urdf::UrdfOptions;

fn cell() -> Cell {
    let mut b = CellBuilder::new("vergence");
    let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("../robots/panda_stereo.urdf");
    b.robot(
        "panda",
        &urdf,
        Base::Fixed(Isometry3::identity()),
        &UrdfOptions::default(),
    )
    .unwrap();
    b.build().unwrap()
}

/// The hand looking down, the baseline along the world's y (the target's motion is
/// across the images): the marker, level in the world, 595 mm along the hand's z.
fn relation() -> Isometry3<f64> {
    let r = Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Isometry3::from_parts(nalgebra::Translation3::new(0.0, 0.0, 0.595), rot.inverse())
}

fn ready(cell: &Cell) -> DVector<f64> {
    let mut q = cell.default_q.clone();
    cell.set_robot_q(
        &mut q,
        "panda",
        &[0.0, -0.3, 0.0, -2.0, 0.0, 1.7, 0.785, 0.0, 0.0, 0.0, 0.0],
    )
    .unwrap_or_else(|e| panic!("{e}: {:?}", cell.robot("panda").unwrap().q_names));
    q
}

/// With the target still, the hand settles at the relation and both optical axes meet on
/// the target: the gazing point within 3 mm of it (the estimate's own error), the hand's
/// point at the relation within 10 mm, the tracker at F ≈ 1 (the rendered discs are
/// tangent-cone ellipses, the model's rings circles: a few samples differ).
#[test]
fn still_target_hand_at_the_relation_and_the_eyes_meeting_on_it() {
    let cell = cell();
    let options = VergenceOptions {
        duration: 2.0,
        relation: relation(),
        ..VergenceOptions::default()
    };
    let still = Isometry3::translation(0.45, 0.1, 0.0);
    let run = servo(&cell, &ready(&cell), &options, &mut |_| Ok(still)).unwrap();
    assert_eq!(run.samples.len(), 61);
    let last = run.samples.last().unwrap();
    let gaze = last.gaze.unwrap();
    assert!((gaze - still.translation.vector).norm() < 3e-3, "{gaze}");
    // The hand's orientation follows the tracker's, whose tilt is its weakest component:
    // 0.6 m away, a degree of it is 10 mm.
    assert!(
        (last.hand - still.translation.vector).norm() < 10e-3,
        "{}",
        last.hand
    );
    assert!(last.estimate.fitness > 0.9, "{}", last.estimate.fitness);
    // The pans turned in by the half-angle of the baseline at 545 mm (5.2°, to 1.2° as
    // the hand is off by its few millimetres), the tilt near level.
    let verge = (0.05f64 / 0.545).atan();
    assert!(
        (last.eyes[1] - verge).abs() < 0.02 && (last.eyes[2] + verge).abs() < 0.02,
        "{:?}",
        last.eyes
    );
    assert!(last.eyes[0].abs() < 0.02, "{:?}", last.eyes);
}

/// Bad input is refused with the place named: a target out of reach, a joint that is
/// not there, a frame rate above the control rate, a target whose pose is not finite.
#[test]
fn bad_experiments_are_refused() {
    let cell = cell();
    let q = ready(&cell);
    let o = VergenceOptions {
        duration: 0.5,
        relation: relation(),
        ..VergenceOptions::default()
    };
    let far = servo(&cell, &q, &o, &mut |_| {
        Ok(Isometry3::translation(2.0, 0.0, 0.0))
    });
    assert!(far.unwrap_err().to_string().contains("cannot reach"));
    let joints = VergenceOptions {
        eye_joints: vec!["stereo_tilt".into(), "left_pan".into(), "nose".into()],
        ..o.clone()
    };
    let e = servo(&cell, &q, &joints, &mut |_| {
        Ok(Isometry3::translation(0.45, 0.0, 0.0))
    });
    assert!(e.unwrap_err().to_string().contains("nose"));
    let fps = VergenceOptions {
        fps: 500.0,
        ..o.clone()
    };
    let e = servo(&cell, &q, &fps, &mut |_| {
        Ok(Isometry3::translation(0.45, 0.0, 0.0))
    });
    assert!(e.unwrap_err().to_string().contains("fps"));
    let e = servo(&cell, &q, &o, &mut |t| {
        Ok(Isometry3::translation(
            0.45,
            if t > 0.2 { f64::NAN } else { 0.0 },
            0.0,
        ))
    });
    assert!(e.unwrap_err().to_string().contains("not finite"));
}
