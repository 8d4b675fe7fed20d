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

/// A marker of other solids than spheres: a red sphere, a green box and a blue cylinder
/// (a 24-face prism) raised towards the cameras, rendered as they are and tracked by the
/// rings of their silhouettes. At ω = 1.256 over cluttered images for 20 s, the verging
/// eyes' gazing point follows the target within 0.5 dB and 0.15 s, and the tracker keeps
/// lock: its worst position error after the first 5 s under 50 mm (measured 26 mm; RMS
/// 9.6 mm and 5.3°; the gazing point −0.05 dB and 75 ms, the hand −1.4 dB and 0.58 s).
#[test]
fn a_marker_of_a_box_a_cylinder_and_a_sphere_is_tracked_and_followed() {
    use strata_core::exec::vergence::Marker;
    use strata_core::vision::tracking::{MarkerSolid, MarkerSphere};
    let cell = cell();
    let marker = Marker {
        spheres: vec![MarkerSphere {
            centre: nalgebra::Vector3::zeros(),
            radius: 0.02,
            colour: 0,
        }],
        solids: vec![
            MarkerSolid::cuboid(
                [0.03, 0.03, 0.02],
                &Isometry3::translation(0.06, 0.0, 0.0),
                1,
            )
            .unwrap(),
            MarkerSolid::cylinder(0.015, 0.03, 24, &Isometry3::translation(0.0, 0.05, 0.04), 2)
                .unwrap(),
        ],
        colours: vec![[220, 40, 40], [40, 200, 40], [40, 70, 230]],
    };
    let omega = 1.256;
    let options = VergenceOptions {
        duration: 20.0,
        relation: relation(),
        marker,
        ..VergenceOptions::default()
    };
    let run = servo(&cell, &ready(&cell), &options, &mut |t| {
        Ok(Isometry3::translation(0.45, 0.15 * (omega * t).cos(), 0.0))
    })
    .unwrap();
    let axis = run.motion_axis().unwrap();
    let r = run.report(&axis, omega, 5.0).unwrap();
    println!("{r:?}");
    assert!(r.worst < 0.050, "{r:?}");
    assert!(
        r.gaze.gain_db.abs() < 0.5 && r.gaze.delay.abs() < 0.15,
        "{r:?}"
    );
    // The hand lags behind the eyes, as with spheres.
    assert!(r.hand.delay > 3.0 * r.gaze.delay, "{r:?}");
}

/// A marker of a link's collision shapes: the rigid body of the Panda's hand (the hand
/// bolted to the flange and the last link) has a cylinder on the last link (r 40 mm,
/// 187 mm long, 13.5 mm up) and a box on the hand (60 × 200 × 58 mm, 29 mm up): they
/// become a prism and a box, in the hand's frame, where forward kinematics puts the
/// shapes.
#[test]
fn a_marker_of_a_link_is_its_bodys_shapes() {
    use strata_core::exec::vergence::Marker;
    use strata_core::model::{forward_kinematics, Data};
    let cell = cell();
    let model = &cell.model;
    let hand = model.link_id("panda/panda_hand").unwrap();
    let link7 = model.link_id("panda/panda_link7").unwrap();
    let m = Marker::of_link(&cell, hand, [200, 200, 40]).unwrap();
    assert!(m.spheres.is_empty() && m.solids.len() == 2, "{m:?}");
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &cell.default_q);
    let world = |v: &nalgebra::Vector3<f64>| data.link_poses[hand] * nalgebra::Point3::from(*v);
    let (prism, cuboid) = if m.solids[0].vertices.len() == 8 {
        (&m.solids[1], &m.solids[0])
    } else {
        (&m.solids[0], &m.solids[1])
    };
    assert_eq!(prism.vertices.len(), 48);
    for v in &prism.vertices {
        let p = data.link_poses[link7].inverse() * world(v);
        assert!((p.x.hypot(p.y) - 0.04).abs() < 1e-9, "{p}");
        assert!(((p.z - 0.0135).abs() - 0.187 / 2.0).abs() < 1e-9, "{p}");
    }
    for v in &cuboid.vertices {
        let p = data.link_poses[hand].inverse() * world(v);
        let d = [
            p.x.abs() - 0.03,
            p.y.abs() - 0.1,
            (p.z - 0.029).abs() - 0.029,
        ];
        assert!(d.iter().all(|x| x.abs() < 1e-9), "{p}");
    }
    let none = Marker::of_link(&cell, 0, [1, 2, 3]);
    assert!(none.unwrap_err().to_string().contains("no collision shape"));
}
