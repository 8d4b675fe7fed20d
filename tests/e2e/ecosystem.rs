//! Robot files from the ecosystem, unchanged: example-robot-data's UR5 and Panda (URDFs that
//! xacro generated, with STL collision meshes, and their SRDFs) and hpp_tutorial's box, read
//! as Pinocchio and HPP read them. The files are vendored under `tests/fixtures/` with
//! their licences.

use crate::file;
use crate::kinematics::{dh_frames, random_q, UR5_DH};
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use std::f64::consts::PI;
use strata_core::model::{forward_kinematics, Data, JointKind, Model, ShapeSpec};
use strata_core::srdf::Srdf;
use strata_core::Error;

const ERD: &str = "tests/fixtures/example-robot-data/robots";

fn erd(rel: &str) -> std::path::PathBuf {
    file(&format!("{ERD}/{rel}"))
}

/// Counts of what a file declares, read from its text without an XML reader: the
/// independent reference for what the model must hold.
fn declared(text: &str) -> (usize, usize, usize) {
    let links = text.matches("<link name=").count();
    let moving = ["revolute", "prismatic", "continuous"]
        .iter()
        .map(|t| text.matches(&format!("type=\"{t}\"")).count())
        .sum();
    let stl = text
        .lines()
        .filter(|l| l.contains("<mesh") && l.contains("/collision/") && l.contains(".stl"))
        .count();
    (links, moving, stl)
}

#[test]
fn generated_urdfs_with_a_xacro_namespace_load_with_their_meshes() {
    for (rel, dof, mimic) in [
        ("ur_description/urdf/ur5_robot.urdf", 6, 0),
        ("ur_description/urdf/ur5_gripper.urdf", 6, 0),
        ("panda_description/urdf/panda.urdf", 8, 1),
    ] {
        let path = erd(rel);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.contains("xmlns:xacro"),
            "{rel} keeps xacro's namespace"
        );
        let model = Model::from_urdf(&path).unwrap_or_else(|e| panic!("{e}"));
        let (links, moving, stl) = declared(&text);
        let names: Vec<&str> = text
            .split("<link name=\"")
            .skip(1)
            .filter_map(|r| r.split('"').next())
            .collect();
        assert_eq!(names.len(), links);
        for n in &names {
            assert!(model.link_id(n).is_ok(), "{rel}: link {n}");
        }
        assert_eq!(model.links().len(), links, "{rel}: its links");
        let actuated = model
            .joints()
            .iter()
            .filter(|j| j.kind != JointKind::Fixed && j.mimic.is_none())
            .count();
        assert_eq!(actuated + mimic, moving, "{rel}");
        assert_eq!(
            model.nq(),
            dof,
            "{rel}: a mimic joint has no coordinate of its own"
        );
        let meshes = model
            .geometries
            .iter()
            .filter(|g| matches!(g.spec, ShapeSpec::Mesh { .. }))
            .count();
        assert_eq!(
            meshes, stl,
            "{rel}: every collision STL found through package://"
        );
        assert!(
            model.warnings.is_empty(),
            "{rel}: no mesh missing: {:?}",
            model.warnings
        );
    }
}

#[test]
fn example_robot_data_ur5_matches_universal_robots_dh() {
    let model = Model::from_urdf(erd("ur_description/urdf/ur5_robot.urdf")).unwrap();
    let ee = model.link_id("ee_link").unwrap();
    let mut data = Data::new(&model);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI);
    for _ in 0..50 {
        let q = random_q(&model, &mut rng);
        forward_kinematics(&model, &mut data, &q);
        let frames = dh_frames(q.as_slice(), &UR5_DH);
        let expect = turn * frames[6].translation.vector;
        let got = data.pose(ee).translation.vector;
        assert!((got - expect).norm() < 1e-6, "{got} vs DH {expect}");
    }
}

/// Franka's published kinematics (Craig's modified DH: a, d, alpha per joint, then the
/// flange 0.107 m along z7).
fn panda_flange(q: &[f64]) -> Isometry3<f64> {
    let table = [
        (0.0, 0.333, 0.0),
        (0.0, 0.0, -PI / 2.0),
        (0.0, 0.316, PI / 2.0),
        (0.0825, 0.0, PI / 2.0),
        (-0.0825, 0.384, -PI / 2.0),
        (0.0, 0.0, PI / 2.0),
        (0.088, 0.0, PI / 2.0),
    ];
    let rx = |a: f64| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), a);
    let rz = |a: f64| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a);
    let mut t = Isometry3::identity();
    for (i, &(a, d, alpha)) in table.iter().enumerate() {
        t = t
            * Isometry3::from_parts(Translation3::identity(), rx(alpha))
            * Isometry3::translation(a, 0.0, 0.0)
            * Isometry3::from_parts(Translation3::identity(), rz(q[i]))
            * Isometry3::translation(0.0, 0.0, d);
    }
    t * Isometry3::translation(0.0, 0.0, 0.107)
}

#[test]
fn example_robot_data_panda_matches_frankas_dh_and_mimics_its_finger() {
    let model = Model::from_urdf(erd("panda_description/urdf/panda.urdf")).unwrap();
    let flange = model.link_id("panda_link8").unwrap();
    let left = model.link_id("panda_leftfinger").unwrap();
    let right = model.link_id("panda_rightfinger").unwrap();
    let mut data = Data::new(&model);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    for _ in 0..50 {
        let q = random_q(&model, &mut rng);
        forward_kinematics(&model, &mut data, &q);
        let expect = panda_flange(q.as_slice());
        let got = data.pose(flange);
        assert!(
            (got.to_homogeneous() - expect.to_homogeneous()).abs().max() < 1e-6,
            "{got} vs DH {expect}"
        );
        // The right finger mimics the left: both open by the same amount.
        let gap = (data.pose(left).translation.vector - data.pose(right).translation.vector).norm();
        let opening = q[7];
        assert!(
            (gap - 2.0 * opening).abs() < 1e-9,
            "gap {gap}, opening {opening}"
        );
    }
}

/// HPP reads `<position> x y z qw qx qy qz </position>`. On example-robot-data's
/// ur5_gripper.srdf HPP 9.0.2 places the gripper in `wrist_3_joint` at translation
/// (0, 0.1373, 0) with rotation rows (0 1 0; 1 0 0; 0 0 -1).
#[test]
fn hpps_srdf_position_text_puts_the_ur5_gripper_where_hpp_does() {
    let srdf = Srdf::from_file(&erd("ur_description/srdf/ur5_gripper.srdf")).unwrap();
    let g = &srdf.grippers[0];
    assert_eq!((g.name.as_str(), g.link.as_str()), ("gripper", "tool0"));
    assert_eq!(g.clearance, 0.03);
    let model = Model::from_urdf(erd("ur_description/urdf/ur5_gripper.urdf")).unwrap();
    let (w3, tool0) = (
        model.link_id("wrist_3_link").unwrap(),
        model.link_id("tool0").unwrap(),
    );
    let mut data = Data::new(&model);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let expect_r = Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    for _ in 0..5 {
        let q = random_q(&model, &mut rng);
        forward_kinematics(&model, &mut data, &q);
        let in_w3 = data.pose(w3).inverse() * data.pose(tool0) * g.frame;
        let t = in_w3.translation.vector;
        assert!((t - Vector3::new(0.0, 0.1373, 0.0)).norm() < 1e-6, "{t}");
        let r = in_w3.rotation.to_rotation_matrix().into_inner();
        assert!((r - expect_r).abs().max() < 1e-6, "{r}");
    }
}

#[test]
fn a_file_that_uses_xacro_is_refused_at_its_first_xacro_line() {
    let err = Model::from_urdf(file("tests/fixtures/robot.urdf.xacro")).unwrap_err();
    match &err {
        Error::Xacro { line, what, .. } => {
            assert_eq!(*line, 4, "{err}");
            assert_eq!(what, "<xacro:property>", "{err}");
        }
        other => panic!("{other}"),
    }
    assert!(err.to_string().contains("run xacro first"), "{err}");
    // A substitution in a plain element, with the namespace declared or not.
    let sub = "<robot name=\"r\">\n<link name=\"a\">\n<collision><geometry>\n<box size=\"${s} 1 1\"/></geometry></collision></link>\n</robot>";
    match Model::from_urdf_str(sub).unwrap_err() {
        Error::Xacro { line, what, .. } => {
            assert_eq!(line, 4);
            assert!(what.contains("${s}"), "{what}");
        }
        other => panic!("{other}"),
    }
    let undeclared =
        "<robot name=\"r\">\n<link name=\"a\"/>\n  <xacro:include filename=\"x.xacro\"/>\n</robot>";
    match Model::from_urdf_str(undeclared).unwrap_err() {
        Error::Xacro { line, what, .. } => {
            assert_eq!((line, what.as_str()), (3, "<xacro:include>"))
        }
        other => panic!("{other}"),
    }
}

#[test]
fn what_urdf_rs_lets_through_or_cannot_place_is_named_with_its_line() {
    let cases = [
        // urdf-rs skips the `x` and reads three numbers.
        (
            "<robot name=\"r\">\n<link name=\"a\"/>\n<link name=\"b\"/>\n<joint name=\"j\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/>\n<origin xyz=\"0 x 0.1 0.2\"/></joint></robot>",
            5,
            "must be 3 finite number(s)",
        ),
        // urdfdom refuses a limit without velocity; urdf-rs's message has no position.
        (
            "<robot name=\"r\">\n<link name=\"a\"/>\n<link name=\"b\"/>\n<joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/>\n<limit lower=\"0\" upper=\"1\" effort=\"1\"/></joint></robot>",
            5,
            "needs the attribute `velocity`",
        ),
        (
            "<robot name=\"r\">\n<link name=\"a\">\n<collision>\n<geometry>\n<capsule radius=\"0.1\" length=\"0.2\"/></geometry></collision></link></robot>",
            5,
            "capsules are not supported",
        ),
    ];
    for (text, line, expect) in cases {
        match Model::from_urdf_str(text).unwrap_err() {
            Error::Description {
                line: l, message, ..
            } => {
                assert!(
                    message.contains(expect),
                    "expected `{expect}` in: {message}"
                );
                assert_eq!(l, line, "{message}");
            }
            other => panic!("{other}"),
        }
    }
}

#[test]
fn urdf_1_1_quaternions_give_the_pose_of_the_same_rpy() {
    let joint = |origin: &str| {
        format!(
            "<robot name=\"r\" version=\"1.1\"><link name=\"a\"/><link name=\"b\"/><joint name=\"j\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/><origin xyz=\"0.1 0.2 0.3\" {origin}/></joint></robot>"
        )
    };
    // rpy (0.3, -0.2, 1.1) as a quaternion x y z w, computed here from its definition.
    let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
    let (a, b) = (
        Model::from_urdf_str(&joint("rpy=\"0.3 -0.2 1.1\"")).unwrap(),
        Model::from_urdf_str(&joint(&format!(
            "quat_xyzw=\"{} {} {} {}\"",
            q.i, q.j, q.k, q.w
        )))
        .unwrap(),
    );
    let (ja, jb) = (&a.joints()[0].origin, &b.joints()[0].origin);
    assert!((ja.to_homogeneous() - jb.to_homogeneous()).abs().max() < 1e-12);
}

#[test]
fn deeply_nested_xml_is_an_error_not_a_stack_overflow() {
    let depth = 15_000;
    let text = format!(
        "<robot name=\"r\"><link name=\"a\"/>{}{}</robot>",
        "<gazebo>".repeat(depth),
        "</gazebo>".repeat(depth)
    );
    let err = Model::from_urdf_str(&text).unwrap_err().to_string();
    assert!(
        err.contains("nested") && err.contains("at most 128"),
        "{err}"
    );
}

/// HPP's benchmark cell from the files HPP loaded (tests/fixtures/hpp_benchmark/cell.rhai):
/// the gripper comes out of example-robot-data's SRDF where pick_and_place.rhai writes it by
/// hand, and the planner solves the problem with the UR5's STL meshes.
#[test]
fn hpps_benchmark_cell_from_its_original_files_plans() {
    use strata_dsl::api::{PlanRef, ProblemRef};
    use strata_dsl::{Session, SessionOptions};
    let script = file("tests/fixtures/hpp_benchmark/cell.rhai");
    let mut s = Session::new(SessionOptions {
        script_dir: file("tests/fixtures/hpp_benchmark"),
        paths: vec![file("tests/fixtures")],
        capture_output: true,
        ..Default::default()
    });
    if let Err(d) = s.run_file(&script) {
        panic!("{}", d.render(&std::fs::read_to_string(&script).unwrap()));
    }
    let problem = s.scope.get_value::<ProblemRef>("problem").unwrap();
    let plan = s.scope.get_value::<PlanRef>("plan").unwrap();
    let (p, cell) = problem.reach().expect("a reach problem");
    let (_, mine, _) = crate::planning::run_scenario("scripts/pick_and_place.rhai");
    let (mp, _) = mine.reach().unwrap();
    let (a, b) = (&p.graph.grippers[0], &mp.graph.grippers[0]);
    assert_eq!(a.name, "ur5/gripper");
    // The SRDF places the gripper on tool0, the script on wrist_3_link: compare in the world.
    let mut data = Data::new(&cell.model);
    forward_kinematics(
        &cell.model,
        &mut data,
        &p.start.rows(0, cell.model.nq()).into(),
    );
    let mcell = mine.reach().unwrap().1;
    let mut mdata = Data::new(&mcell.model);
    forward_kinematics(
        &mcell.model,
        &mut mdata,
        &mp.start.rows(0, mcell.model.nq()).into(),
    );
    let world_a = data.pose(a.link) * a.frame;
    let world_b = mdata.pose(b.link) * b.frame;
    assert!(
        (world_a.to_homogeneous() - world_b.to_homogeneous())
            .abs()
            .max()
            < 1e-6,
        "SRDF gripper {world_a} vs hand-written {world_b}"
    );
    assert!(cell
        .model
        .geometries
        .iter()
        .any(|g| matches!(g.spec, ShapeSpec::Mesh { .. })));
    crate::planning::check_plan(cell, p, plan.parts().0);
}

/// Constructs valid URDFs use that neither urdf-rs nor the checks around it may trip on: a
/// byte-order mark, a DOCTYPE, CDATA in a `<gazebo>` block, materials, sensors, elements of
/// other namespaces, whitespace around numbers. Each loads with the same two links.
#[test]
fn valid_urdf_constructs_load() {
    let body = r#"<link name="a"><collision><geometry><box size="1 1 1"/></geometry></collision></link><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/><limit lower=" -1 " upper="1" effort="1" velocity="1 "/></joint>"#;
    let cases = [
        format!("\u{feff}<?xml version=\"1.0\"?><robot name=\"r\">{body}</robot>"),
        format!("<?xml version=\"1.0\" encoding=\"UTF-8\"?><!DOCTYPE robot><robot name=\"r\">{body}</robot>"),
        format!("<robot name=\"r\"><gazebo><![CDATA[ x < y ]]></gazebo>{body}</robot>"),
        format!("<robot name=\"r\"><material name=\"m\"><color rgba=\"1 0 0 1\"/></material>{body}</robot>"),
        format!("<robot name=\"r\">{body}<sensor name=\"s\"><parent link=\"a\"/><camera><image width=\"640\"/></camera></sensor></robot>"),
        format!("<robot name='r' xmlns:xacro=\"http://www.ros.org/wiki/xacro\" xmlns:foo=\"urn:x\"><foo:bar/>{body}</robot>"),
    ];
    for text in cases {
        let model = Model::from_urdf_str(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
        assert_eq!(model.links().len(), 2, "{text}");
        let j = &model.joints()[0];
        assert_eq!(
            (j.limit.lower, j.limit.upper, j.limit.velocity),
            (-1.0, 1.0, 1.0)
        );
    }
}
