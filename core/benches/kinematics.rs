//! Kinematics and collision speed: FK of all frames and one frame Jacobian for the 6-DoF
//! and 7-DoF arms, and a full collision check of the 6-DoF arm against a table and a box.
//!
//! cargo bench -p strata-core --bench kinematics

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{DVector, Isometry3};
use std::hint::black_box;
use std::path::PathBuf;
use strata_core::cell::{Base, CellBuilder};
use strata_core::model::urdf::UrdfOptions;
use strata_core::model::{
    forward_kinematics, frame_jacobian, Data, Model, ReferenceFrame, ShapeSpec,
};

fn robot(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../robots")
        .join(name)
}

fn kinematics(c: &mut Criterion) {
    for (file, tool, q) in [
        (
            "ur5_gripper.urdf",
            "gripper_frame",
            vec![0.3, -1.2, 1.4, -1.6, -1.5, 0.4],
        ),
        (
            "panda.urdf",
            "panda_hand_tcp",
            vec![0.1, -0.4, 0.2, -2.0, 0.1, 1.6, 0.7, 0.02],
        ),
    ] {
        let model = Model::from_urdf(robot(file)).unwrap();
        let mut data = Data::new(&model);
        let q = DVector::from_vec(q);
        let link = model.link_id(tool).unwrap();
        let name = model.name.clone();
        c.bench_function(
            &format!("{name}/fk_all_frames ({} links)", model.links().len()),
            |b| b.iter(|| forward_kinematics(&model, &mut data, black_box(&q))),
        );
        forward_kinematics(&model, &mut data, &q);
        c.bench_function(&format!("{name}/frame_jacobian"), |b| {
            b.iter(|| {
                frame_jacobian(
                    &model,
                    &mut data,
                    black_box(link),
                    ReferenceFrame::LocalWorldAligned,
                )
            })
        });
        c.bench_function(&format!("{name}/fk_plus_jacobian"), |b| {
            b.iter(|| {
                forward_kinematics(&model, &mut data, black_box(&q));
                frame_jacobian(&model, &mut data, link, ReferenceFrame::LocalWorldAligned)
            })
        });
    }
}

fn collision(c: &mut Criterion) {
    let mut b = CellBuilder::new("bench");
    b.robot(
        "ur5",
        &robot("ur5_gripper.urdf"),
        Base::Fixed(Isometry3::identity()),
        &UrdfOptions::default(),
    )
    .unwrap();
    b.obstacle(
        "table",
        vec![(
            ShapeSpec::Box {
                size: [0.6, 1.0, 0.04],
            },
            Isometry3::identity(),
        )],
        Isometry3::translation(0.45, 0.0, -0.02),
    )
    .unwrap();
    b.object(
        "box",
        vec![(ShapeSpec::Box { size: [0.05; 3] }, Isometry3::identity())],
        Isometry3::translation(0.45, -0.25, 0.0251),
    )
    .unwrap();
    let cell = b.build().unwrap();
    let mut data = cell.data();
    let mut free = cell.default_q.clone();
    let h = std::f64::consts::FRAC_PI_2;
    cell.set_robot_q(&mut free, "ur5", &[0.0, -h, h, -h, -h, 0.0])
        .unwrap();
    let mut near = cell.default_q.clone();
    // A second, free configuration with the arm turned toward the box and reaching down.
    cell.set_robot_q(&mut near, "ur5", &[-0.55, -0.75, 1.95, -2.77, -h, 0.0])
        .unwrap();
    assert!(!cell.checker.in_collision(&cell.model, &mut data, &free));
    c.bench_function(
        &format!(
            "ur5+table+box/collision_check_free ({} pairs)",
            cell.checker.pairs().len()
        ),
        |b| {
            b.iter(|| {
                cell.checker
                    .in_collision(&cell.model, &mut data, black_box(&free))
            })
        },
    );
    c.bench_function("ur5+table+box/collision_check_reaching", |b| {
        b.iter(|| {
            cell.checker
                .in_collision(&cell.model, &mut data, black_box(&near))
        })
    });
    c.bench_function("ur5+table+box/distance", |b| {
        b.iter(|| {
            cell.checker
                .distance(&cell.model, &mut data, black_box(&free))
        })
    });
}

criterion_group!(benches, kinematics, collision);
criterion_main!(benches);
