//! One controller tick on the 7-DoF arm: forward kinematics, two 6-D task Jacobians and
//! a posture task, solved by the null-space fast path and by the cascade of QPs with
//! velocity bounds. Issue targets: cascade ≤ 50 µs, null space ≤ 10 µs.
//!
//! cargo bench -p strata-core --bench control

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{DMatrix, DVector};
use std::hint::black_box;
use std::path::PathBuf;
use strata_core::control::{solve_cascade, solve_nullspace, Damping, Level};
use strata_core::model::{forward_kinematics, frame_jacobian, Data, Frame, Model};

fn tick(model: &Model, data: &mut Data, q: &DVector<f64>, tool: usize, elbow: usize) -> Vec<Level> {
    forward_kinematics(model, data, q);
    frame_jacobian(model, data, tool, Frame::LocalWorldAligned);
    let j1 = DMatrix::from_fn(6, model.nv(), |r, c| data.jacobian[(r, c)]);
    frame_jacobian(model, data, elbow, Frame::LocalWorldAligned);
    let j2 = DMatrix::from_fn(6, model.nv(), |r, c| data.jacobian[(r, c)]);
    vec![
        Level {
            jacobian: j1,
            target: DVector::from_element(6, 0.05),
        },
        Level {
            jacobian: j2,
            target: DVector::from_element(6, -0.02),
        },
        Level {
            jacobian: DMatrix::identity(model.nv(), model.nv()),
            target: -q * 0.5,
        },
    ]
}

fn control(c: &mut Criterion) {
    let model =
        Model::from_urdf(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../robots/panda.urdf"))
            .unwrap();
    let mut data = Data::new(&model);
    let q = DVector::from_vec(vec![0.1, -0.4, 0.2, -2.0, 0.1, 1.6, 0.7, 0.02]);
    let (tool, elbow) = (
        model.link_id("panda_hand_tcp").unwrap(),
        model.link_id("panda_link5").unwrap(),
    );
    let vmax = model.velocity_limits();
    c.bench_function("panda/tick_nullspace (3 levels)", |b| {
        b.iter(|| {
            let levels = tick(&model, &mut data, black_box(&q), tool, elbow);
            solve_nullspace(
                &levels,
                model.nv(),
                Damping {
                    mu0: 0.05,
                    sigma0: 0.05,
                },
            )
        })
    });
    c.bench_function("panda/tick_cascade (3 levels, velocity bounds)", |b| {
        b.iter(|| {
            let levels = tick(&model, &mut data, black_box(&q), tool, elbow);
            solve_cascade(&levels, &-&vmax, &vmax).unwrap()
        })
    });
}

criterion_group!(benches, control);
criterion_main!(benches);
