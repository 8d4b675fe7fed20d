//! One executor tick as the deburring controller runs it on the mobile manipulator
//! (planar base + torso + 7-DoF arm + finger, nv = 12): forward kinematics of the robot's
//! state and of the plan's reference and next reference, the three levels (base
//! trajectory, drill-in-hole relative pose, posture) with their Jacobians, and the stack
//! solved by the null-space path and by the cascade of QPs with speed and position bounds.
//!
//! cargo bench -p strata-core --bench exec

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{DVector, Isometry3, Translation3};
use std::hint::black_box;
use std::path::PathBuf;
use strata_core::cell::{Base, CellBuilder};
use strata_core::control::task::{Measure, Task, TaskKind};
use strata_core::control::{solve_cascade, solve_nullspace, Damping, Hqp, HqpLevel, Level};
use strata_core::graph::Anchor;
use strata_core::model::urdf::UrdfOptions;
use strata_core::model::{forward_kinematics, Data, Model};

fn tasks(model: &Model) -> Vec<Task> {
    let link = |n: &str| model.link_id(&format!("tiago/{n}")).unwrap();
    let tip = Anchor {
        link: link("drill_tip"),
        offset: Isometry3::identity(),
    };
    let hole = Anchor {
        link: 0,
        offset: Isometry3::from_parts(Translation3::new(1.5, -0.3, 0.95), Default::default()),
    };
    vec![
        Task {
            name: "base".into(),
            kind: TaskKind::Posture(vec![(0, 0), (1, 1), (2, 2)]),
            gain: 10.0,
            measure: Measure::Model,
        },
        Task {
            name: "gripper-rel-object".into(),
            kind: TaskKind::Relative {
                a: hole,
                b: tip,
                measured: None,
            },
            gain: 4.0,
            measure: Measure::Model,
        },
        Task {
            name: "posture".into(),
            kind: TaskKind::Posture((3..12).map(|k| (k, k)).collect()),
            gain: 10.0,
            measure: Measure::Model,
        },
    ]
}

fn levels(
    model: &Model,
    data: &mut Data,
    refd: &mut Data,
    tasks: &[Task],
    q: &DVector<f64>,
    qr: &DVector<f64>,
    qn: &DVector<f64>,
) -> Vec<Level> {
    forward_kinematics(model, data, q);
    let mut out = Vec::with_capacity(tasks.len());
    for t in tasks {
        let current = t.value(data, q);
        forward_kinematics(model, refd, qr);
        let r0 = t.value(refd, qr);
        forward_kinematics(model, refd, qn);
        let r1 = t.value(refd, qn);
        out.push(t.level(model, data, &current, &r0, &r1, 1e-3).0);
    }
    out
}

fn exec(c: &mut Criterion) {
    let mut b = CellBuilder::new("bench");
    b.robot(
        "tiago",
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../robots/mobile_manipulator.urdf"),
        Base::Planar(Isometry3::identity()),
        &UrdfOptions::default(),
    )
    .unwrap();
    let cell = b.build().unwrap();
    let model = cell.model.clone();
    assert_eq!(model.nv(), 12);
    let mut data = Data::new(&model);
    let mut refd = Data::new(&model);
    let q = DVector::from_vec(vec![
        0.6, -0.2, 0.05, 0.15, 0.9, -0.3, -1.0, 1.4, -0.6, 0.4, 0.3, 0.02,
    ]);
    let qr = q.map(|x| x + 0.001);
    let qn = q.map(|x| x + 0.0011);
    let t = tasks(&model);
    let vmax = model.velocity_limits();
    let damping = Damping {
        mu0: 0.02,
        sigma0: 0.05,
    };
    c.bench_function("tiago/executor tick: levels only (3 tasks, 3 FK)", |b| {
        b.iter(|| levels(&model, &mut data, &mut refd, &t, black_box(&q), &qr, &qn))
    });
    c.bench_function("tiago/executor tick: null space (3 levels)", |b| {
        b.iter(|| {
            let l = levels(&model, &mut data, &mut refd, &t, black_box(&q), &qr, &qn);
            solve_nullspace(&l, model.nv(), damping)
        })
    });
    let mut hqp = Hqp::new(model.nv());
    c.bench_function(
        "tiago/executor tick: hierarchical QP (3 levels, speed bounds)",
        |b| {
            b.iter(|| {
                let l = levels(&model, &mut data, &mut refd, &t, black_box(&q), &qr, &qn);
                let h: Vec<HqpLevel> = l.iter().map(HqpLevel::equality).collect();
                hqp.solve(&h, &-&vmax, &vmax).unwrap().clone()
            })
        },
    );
    // With the joint-limit inequality first (every joint with limits, 5/s damper).
    let (lo, hi) = (model.lower_limits(), model.upper_limits());
    let limited: Vec<usize> = (0..model.nq())
        .filter(|&i| lo[i].is_finite() && hi[i].is_finite())
        .collect();
    let mut hqp2 = Hqp::new(model.nv());
    c.bench_function(
        "tiago/executor tick: hierarchical QP (joint limits + 3 levels)",
        |b| {
            b.iter(|| {
                let l = levels(&model, &mut data, &mut refd, &t, black_box(&q), &qr, &qn);
                let mut jl = nalgebra::DMatrix::zeros(limited.len(), model.nv());
                for (r, &i) in limited.iter().enumerate() {
                    jl[(r, i)] = 1.0;
                }
                let l0 = DVector::from_iterator(
                    limited.len(),
                    limited.iter().map(|&i| (lo[i] - q[i]) * 5.0),
                );
                let u0 = DVector::from_iterator(
                    limited.len(),
                    limited.iter().map(|&i| (hi[i] - q[i]) * 5.0),
                );
                let mut h = vec![HqpLevel::inequality(jl, l0, u0)];
                h.extend(l.iter().map(HqpLevel::equality));
                hqp2.solve(&h, &-&vmax, &vmax).unwrap().clone()
            })
        },
    );
    c.bench_function(
        "tiago/executor tick: QP cascade (3 levels, speed bounds)",
        |b| {
            b.iter(|| {
                let l = levels(&model, &mut data, &mut refd, &t, black_box(&q), &qr, &qn);
                solve_cascade(&l, &-&vmax, &vmax).unwrap()
            })
        },
    );
}

criterion_group!(benches, exec);
criterion_main!(benches);
