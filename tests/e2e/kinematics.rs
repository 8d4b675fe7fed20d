//! Forward kinematics and Jacobians against closed forms and finite differences.

use crate::{allocations, file};
use nalgebra::{DVector, Isometry3, Matrix3, Matrix6, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use std::f64::consts::PI;
use strata_core::math;
use strata_core::model::{
    forward_kinematics, frame_jacobian, ConfigSpace, Data, JointKind, Model, ReferenceFrame,
};

/// Standard DH: Rz(θ) Tz(d) Tx(a) Rx(α).
fn dh(theta: f64, d: f64, a: f64, alpha: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta),
    ) * Isometry3::translation(a, 0.0, d)
        * Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha),
        )
}

/// Frames 0..=n of a DH chain.
pub(crate) fn dh_frames(q: &[f64], table: &[(f64, f64, f64)]) -> Vec<Isometry3<f64>> {
    let mut frames = vec![Isometry3::identity()];
    for (i, &(d, a, alpha)) in table.iter().enumerate() {
        let last = *frames.last().unwrap();
        frames.push(last * dh(q[i], d, a, alpha));
    }
    frames
}

/// The geometric Jacobian of a revolute DH chain at its last frame, world axes.
fn dh_jacobian(frames: &[Isometry3<f64>]) -> nalgebra::Matrix6xX<f64> {
    let n = frames.len() - 1;
    let pe = frames[n].translation.vector;
    let mut j = nalgebra::Matrix6xX::zeros(n);
    for (i, f) in frames[..n].iter().enumerate() {
        let z = f.rotation * Vector3::z();
        let o = f.translation.vector;
        j.fixed_view_mut::<3, 1>(0, i)
            .copy_from(&z.cross(&(pe - o)));
        j.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
    }
    j
}

/// Universal Robots' published DH parameters of the UR5 (d, a, alpha).
pub(crate) const UR5_DH: [(f64, f64, f64); 6] = [
    (0.089159, 0.0, PI / 2.0),
    (0.0, -0.425, 0.0),
    (0.0, -0.39225, 0.0),
    (0.10915, 0.0, PI / 2.0),
    (0.09465, 0.0, -PI / 2.0),
    (0.0823, 0.0, 0.0),
];

const PUMA: [(f64, f64, f64); 6] = [
    (0.0, 0.0, PI / 2.0),
    (0.0, 0.4318, 0.0),
    (0.15005, 0.0203, -PI / 2.0),
    (0.4318, 0.0, PI / 2.0),
    (0.0, 0.0, -PI / 2.0),
    (0.0, 0.0, 0.0),
];

pub(crate) fn random_q(model: &Model, rng: &mut rand_chacha::ChaCha8Rng) -> DVector<f64> {
    let space = ConfigSpace::new(model);
    space.sample(rng).expect("robots are bounded")
}

fn max_diff(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    (a.to_homogeneous() - b.to_homogeneous()).abs().max()
}

#[test]
fn puma560_matches_dh_closed_form() {
    let model = Model::from_urdf(file("robots/puma560.urdf")).unwrap();
    assert_eq!(model.nq(), 6);
    let flange = model.link_id("flange").unwrap();
    let mut data = Data::new(&model);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(560);
    for _ in 0..50 {
        let q = random_q(&model, &mut rng);
        forward_kinematics(&model, &mut data, &q);
        let frames = dh_frames(q.as_slice(), &PUMA);
        assert!(
            max_diff(data.pose(flange), &frames[6]) < 1e-12,
            "FK differs at {q}"
        );
        frame_jacobian(&model, &mut data, flange, ReferenceFrame::LocalWorldAligned);
        let reference = dh_jacobian(&frames);
        assert!(
            (&data.jacobian - reference).abs().max() < 1e-12,
            "Jacobian differs at {q}"
        );
    }
}

/// The UR5's published DH table (Universal Robots). ur_description's `base_link` is the
/// DH base turned by π about z, and `ee_link`'s origin is the DH flange.
#[test]
fn ur5_matches_universal_robots_dh() {
    let table = UR5_DH;
    let model = Model::from_urdf(file("robots/ur5_gripper.urdf")).unwrap();
    assert_eq!(model.nq(), 6);
    let ee = model.link_id("ee_link").unwrap();
    let mut data = Data::new(&model);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI);
    for _ in 0..50 {
        let q = random_q(&model, &mut rng);
        forward_kinematics(&model, &mut data, &q);
        let frames = dh_frames(q.as_slice(), &table);
        let expect = turn * frames[6].translation.vector;
        let got = data.pose(ee).translation.vector;
        assert!(
            (got - expect).norm() < 1e-9,
            "ee_link at {q}: {got} vs DH {expect}"
        );
        // Tool axis: DH z6 is ur_description's ee_link x.
        let z6 = turn * (frames[6].rotation * Vector3::z());
        assert!((data.pose(ee).rotation * Vector3::x() - z6).norm() < 1e-9);
    }
}

/// Column k of the Jacobian of every link by central differences of FK along v_k.
fn fd_check(model: &Model, q: &DVector<f64>) {
    let space = ConfigSpace::new(model);
    let mut data = Data::new(model);
    let (mut dp, mut dm) = (Data::new(model), Data::new(model));
    let h = 1e-6;
    forward_kinematics(model, &mut data, q);
    for link in 0..model.links().len() {
        frame_jacobian(model, &mut data, link, ReferenceFrame::LocalWorldAligned);
        for k in 0..model.nv() {
            let mut e = DVector::zeros(model.nv());
            e[k] = h;
            forward_kinematics(model, &mut dp, &space.integrate(q, &e));
            forward_kinematics(model, &mut dm, &space.integrate(q, &(-&e)));
            let (tp, tm) = (dp.pose(link), dm.pose(link));
            let v = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
            let w = math::log_so3(&(tp.rotation * tm.rotation.inverse())) / (2.0 * h);
            let col = data.jacobian.column(k);
            let err = (col.fixed_rows::<3>(0) - v)
                .abs()
                .max()
                .max((col.fixed_rows::<3>(3) - w).abs().max());
            assert!(
                err < 1e-7,
                "{}: link `{}` column {k} ({}) differs by {err}",
                model.name,
                model.links()[link].name,
                model.q_names().get(k).map_or("", |s| s)
            );
        }
    }
}

#[test]
fn jacobians_match_finite_differences_for_every_robot() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut robots = 0;
    for entry in std::fs::read_dir(file("robots")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "urdf") {
            let model = Model::from_urdf(&path).unwrap();
            for _ in 0..3 {
                fd_check(&model, &random_q(&model, &mut rng));
            }
            robots += 1;
        }
    }
    assert!(robots >= 4, "robots/ holds {robots} URDFs");
}

#[test]
fn every_joint_kind_differentiates_correctly() {
    let model = Model::from_urdf(file("tests/fixtures/mixed.urdf")).unwrap();
    let kinds: Vec<JointKind> = model.joints().iter().map(|j| j.kind).collect();
    for k in [
        JointKind::Fixed,
        JointKind::Revolute,
        JointKind::Continuous,
        JointKind::Prismatic,
        JointKind::Floating,
        JointKind::Planar,
    ] {
        assert!(kinds.contains(&k), "mixed.urdf lacks a {k:?} joint");
    }
    assert!(model.joints().iter().any(|j| j.mimic.is_some()));
    let mut space = ConfigSpace::new(&model);
    for n in model.q_names().to_vec() {
        let i = model.q_names().iter().position(|x| *x == n).unwrap();
        if space.lower[i].is_infinite() && !n.contains("/q") {
            space.set_bounds(&n, -1.0, 1.0).unwrap();
        }
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for _ in 0..5 {
        fd_check(&model, &space.sample(&mut rng).unwrap());
    }
}

#[test]
fn mimic_joint_follows_its_master() {
    let model = Model::from_urdf(file("tests/fixtures/mixed.urdf")).unwrap();
    let (ji, j) = model
        .joints()
        .iter()
        .enumerate()
        .find(|(_, j)| j.mimic.is_some())
        .unwrap();
    let m = j.mimic.unwrap();
    let mut q = model.neutral();
    q[model.joints()[m.joint].q_index] = 0.3;
    assert!((model.joint_position(ji, &q) - (m.multiplier * 0.3 + m.offset)).abs() < 1e-15);
}

#[test]
fn world_local_and_aligned_jacobians_are_related_by_the_adjoint() {
    let model = Model::from_urdf(file("robots/panda.urdf")).unwrap();
    let mut data = Data::new(&model);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let tcp = model.link_id("panda_hand_tcp").unwrap();
    for _ in 0..10 {
        let q = random_q(&model, &mut rng);
        forward_kinematics(&model, &mut data, &q);
        frame_jacobian(&model, &mut data, tcp, ReferenceFrame::World);
        let world = data.jacobian.clone();
        frame_jacobian(&model, &mut data, tcp, ReferenceFrame::Local);
        let local = data.jacobian.clone();
        frame_jacobian(&model, &mut data, tcp, ReferenceFrame::LocalWorldAligned);
        let aligned = data.jacobian.clone();
        let pose = *data.pose(tcp);
        assert!((math::adjoint(&pose) * &local - &world).abs().max() < 1e-12);
        let r = pose.rotation.to_rotation_matrix().into_inner();
        let mut rot = Matrix6::zeros();
        rot.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        rot.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
        assert!((rot * &local - &aligned).abs().max() < 1e-12);
    }
}

#[test]
fn forward_kinematics_and_jacobians_allocate_nothing() {
    let model = Model::from_urdf(file("robots/panda.urdf")).unwrap();
    let mut data = Data::new(&model);
    let q = model.neutral();
    let tcp = model.link_id("panda_hand_tcp").unwrap();
    forward_kinematics(&model, &mut data, &q);
    let before = allocations();
    for _ in 0..100 {
        forward_kinematics(&model, &mut data, &q);
        frame_jacobian(&model, &mut data, tcp, ReferenceFrame::LocalWorldAligned);
        frame_jacobian(&model, &mut data, tcp, ReferenceFrame::World);
        frame_jacobian(&model, &mut data, tcp, ReferenceFrame::Local);
    }
    assert_eq!(allocations() - before, 0);
}

#[test]
fn robots_load_with_their_published_parameters() {
    let ur5 = Model::from_urdf(file("robots/ur5_gripper.urdf")).unwrap();
    assert_eq!(
        ur5.q_names(),
        [
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint"
        ]
    );
    // The URDF's limits as written: eight decimals of π, not π.
    #[allow(clippy::approx_constant)]
    const WRITTEN_PI: f64 = 3.14159265;
    for (_, j) in ur5.actuated_joints() {
        assert_eq!(
            (j.limit.lower, j.limit.upper, j.limit.velocity),
            (-WRITTEN_PI, WRITTEN_PI, 3.15)
        );
    }
    let panda = Model::from_urdf(file("robots/panda.urdf")).unwrap();
    assert_eq!(
        panda.nq(),
        8,
        "7 arm joints and one finger (the other mimics it)"
    );
    let j4 = &panda.joints()[panda.joint_id("panda_joint4").unwrap()];
    assert_eq!((j4.limit.lower, j4.limit.upper), (-3.0718, -0.0698));
    // Hand-derived: at q = 0 the flange sits 0.088 m forward, at 0.333 + 0.316 + 0.384 − 0.107 m.
    let mut data = Data::new(&panda);
    forward_kinematics(&panda, &mut data, &DVector::zeros(8));
    let flange = data
        .pose(panda.link_id("panda_link8").unwrap())
        .translation
        .vector;
    // The URDF writes π/2 with nine digits, hence 1e-9.
    assert!(
        (flange - Vector3::new(0.088, 0.0, 0.926)).norm() < 1e-9,
        "{flange}"
    );
    let puma = Model::from_urdf(file("robots/puma560.urdf")).unwrap();
    assert_eq!(puma.nq(), 6);
    let mm = Model::from_urdf(file("robots/mobile_manipulator.urdf")).unwrap();
    assert!(mm.joint_id("torso_lift_joint").is_ok());
    assert_eq!(
        mm.q_names()
            .iter()
            .filter(|n| n.starts_with("arm_"))
            .count(),
        7
    );
    // The UR5 tool frame: 0.1373 m beyond wrist_3 along its y, rotated [[0,1,0],[1,0,0],[0,0,-1]].
    let mut d = Data::new(&ur5);
    forward_kinematics(&ur5, &mut d, &DVector::zeros(6));
    let w3 = d.pose(ur5.link_id("wrist_3_link").unwrap());
    let tool = d.pose(ur5.link_id("gripper_frame").unwrap());
    let rel = w3.inverse() * tool;
    assert!((rel.translation.vector - Vector3::new(0.0, 0.1373, 0.0)).norm() < 1e-12);
    let expect = Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    assert!(
        (rel.rotation.to_rotation_matrix().into_inner() - expect)
            .abs()
            .max()
            < 1e-9
    );
}

#[test]
fn configuration_space_sampling_is_seeded_and_geodesic() {
    let model = Model::from_urdf(file("tests/fixtures/mixed.urdf")).unwrap();
    let mut space = ConfigSpace::new(&model);
    for n in model.q_names().to_vec() {
        if !n.contains("/q") {
            let i = model.q_names().iter().position(|x| *x == n).unwrap();
            if space.lower[i].is_infinite() {
                space.set_bounds(&n, -2.0, 2.0).unwrap();
            }
        }
    }
    let a = space
        .sample(&mut rand_chacha::ChaCha8Rng::seed_from_u64(1))
        .unwrap();
    let a2 = space
        .sample(&mut rand_chacha::ChaCha8Rng::seed_from_u64(1))
        .unwrap();
    let b = space
        .sample(&mut rand_chacha::ChaCha8Rng::seed_from_u64(2))
        .unwrap();
    assert_eq!(a, a2);
    assert!(space.contains(&a) && space.contains(&b));
    // integrate ∘ difference = identity, and the midpoint halves the distance.
    let back = space.integrate(&a, &space.difference(&a, &b));
    assert!(space.distance(&back, &b) < 1e-9);
    let mid = space.interpolate(&a, &b, 0.5);
    let (d, d1, d2) = (
        space.distance(&a, &b),
        space.distance(&a, &mid),
        space.distance(&mid, &b),
    );
    assert!(
        (d1 - d / 2.0).abs() < 1e-9 && (d2 - d / 2.0).abs() < 1e-9,
        "{d} {d1} {d2}"
    );
    // An unbounded coordinate cannot be sampled.
    let err = ConfigSpace::new(&model)
        .sample(&mut rand_chacha::ChaCha8Rng::seed_from_u64(1))
        .unwrap_err();
    assert!(err.to_string().contains("unbounded"), "{err}");
}

#[test]
fn known_poses_of_the_puma_and_the_mobile_base() {
    // Puma 560 at zero, from its DH table: flange at (a2 + a3, −d3, d4).
    let puma = Model::from_urdf(file("robots/puma560.urdf")).unwrap();
    let mut data = Data::new(&puma);
    forward_kinematics(&puma, &mut data, &DVector::zeros(6));
    let p = data
        .pose(puma.link_id("flange").unwrap())
        .translation
        .vector;
    assert!(
        (p - Vector3::new(0.4318 + 0.0203, -0.15005, 0.4318)).norm() < 1e-12,
        "{p}"
    );
    // The Tiago-like torso slides straight up: its link rises by exactly the joint value.
    let mm = Model::from_urdf(file("robots/mobile_manipulator.urdf")).unwrap();
    let mut data = Data::new(&mm);
    let torso = mm.link_id("torso_lift_link").unwrap();
    let i = mm.joints()[mm.joint_id("torso_lift_joint").unwrap()].q_index;
    let mut q = mm.neutral();
    forward_kinematics(&mm, &mut data, &q);
    let low = data.pose(torso).translation.vector;
    q[i] = 0.3;
    forward_kinematics(&mm, &mut data, &q);
    let high = data.pose(torso).translation.vector;
    assert!((high - low - Vector3::new(0.0, 0.0, 0.3)).norm() < 1e-12);
}

#[test]
fn a_cell_with_two_robots_and_an_object_keeps_each_part_contiguous() {
    use strata_core::cell::{Base, CellBuilder};
    use strata_core::model::ShapeSpec;
    let mut b = CellBuilder::new("two arms");
    let opts = strata_core::model::urdf::UrdfOptions::default();
    b.robot(
        "left",
        &file("robots/ur5_gripper.urdf"),
        Base::Fixed(Isometry3::translation(0.0, 0.5, 0.0)),
        &opts,
    )
    .unwrap();
    b.robot(
        "right",
        &file("robots/panda.urdf"),
        Base::Fixed(Isometry3::translation(0.0, -0.5, 0.0)),
        &opts,
    )
    .unwrap();
    b.robot(
        "mobile",
        &file("robots/mobile_manipulator.urdf"),
        Base::Planar(Isometry3::translation(2.0, 0.0, 0.0)),
        &opts,
    )
    .unwrap();
    b.object(
        "cube",
        vec![(ShapeSpec::Box { size: [0.05; 3] }, Isometry3::identity())],
        Isometry3::translation(0.4, 0.0, 0.5),
    )
    .unwrap();
    let cell = b.build().unwrap();
    let left = cell.robot("left").unwrap();
    let right = cell.robot("right").unwrap();
    let mobile = cell.robot("mobile").unwrap();
    assert_eq!(left.q_indices, (0..6).collect::<Vec<_>>());
    assert_eq!(right.q_indices, (6..14).collect::<Vec<_>>());
    assert_eq!(
        &mobile.q_names[..3],
        ["base_joint/x", "base_joint/y", "base_joint/theta"]
    );
    assert_eq!(cell.object("cube").unwrap().q_index, cell.model.nq() - 7);
    // Each robot's FK in the cell is its own FK moved by its base pose.
    let mut q = cell.default_q.clone();
    cell.set_robot_q(&mut q, "left", &[0.3, -1.0, 1.2, -0.5, 0.4, 0.2])
        .unwrap();
    let mut data = Data::new(&cell.model);
    forward_kinematics(&cell.model, &mut data, &q);
    let alone = Model::from_urdf(file("robots/ur5_gripper.urdf")).unwrap();
    let mut d1 = Data::new(&alone);
    forward_kinematics(
        &alone,
        &mut d1,
        &DVector::from_vec(vec![0.3, -1.0, 1.2, -0.5, 0.4, 0.2]),
    );
    let expect =
        Isometry3::translation(0.0, 0.5, 0.0) * d1.pose(alone.link_id("gripper_frame").unwrap());
    assert!(
        max_diff(
            data.pose(cell.model.link_id("left/gripper_frame").unwrap()),
            &expect
        ) < 1e-12
    );
    // The object's pose is its coordinates; the mobile base starts where it was placed.
    assert!(
        (cell.object_pose(&q, "cube").unwrap().translation.vector - Vector3::new(0.4, 0.0, 0.5))
            .norm()
            < 1e-15
    );
    let foot = data
        .pose(cell.model.link_id("mobile/base_footprint").unwrap())
        .translation
        .vector;
    assert!((foot - Vector3::new(2.0, 0.0, 0.0)).norm() < 1e-15);
    // Jacobians of the cell: a robot's link moves only with its own columns.
    frame_jacobian(
        &cell.model,
        &mut data,
        cell.model.link_id("left/gripper_frame").unwrap(),
        ReferenceFrame::LocalWorldAligned,
    );
    let others: f64 = (6..cell.model.nv())
        .map(|c| data.jacobian.column(c).norm())
        .sum();
    assert_eq!(others, 0.0);
}
