//! One controller tick on the 7-DoF arm: forward kinematics, two 6-D task Jacobians and
//! a posture task, solved by the null-space fast path, by the cascade of QPs with
//! velocity bounds (Clarabel) and by the active-set HQP with velocity and position bounds
//! (and, in a second case, a joint-limit inequality task on top; also from a cold solver).
//! Issue targets: a bounded tick ≤ 50 µs, null space ≤ 10 µs. Before timing, the HQP
//! cases print their iteration counts, active bounds and (equality case) the distance to
//! the Clarabel cascade.
//!
//! cargo bench -p strata-core --bench control

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{DMatrix, DVector};
use std::hint::black_box;
use std::path::PathBuf;
use strata_core::control::{solve_cascade, solve_nullspace, Damping, Hqp, HqpLevel, Level};
use strata_core::model::{forward_kinematics, frame_jacobian, Data, Model, ReferenceFrame};

fn tick(model: &Model, data: &mut Data, q: &DVector<f64>, tool: usize, elbow: usize) -> Vec<Level> {
    forward_kinematics(model, data, q);
    frame_jacobian(model, data, tool, ReferenceFrame::LocalWorldAligned);
    let j1 = DMatrix::from_fn(6, model.nv(), |r, c| data.jacobian[(r, c)]);
    frame_jacobian(model, data, elbow, ReferenceFrame::LocalWorldAligned);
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

/// Control period for the position-derived bounds `(q_min − q)/dt ≤ q̇ ≤ (q_max − q)/dt`.
const DT: f64 = 0.01;

fn list(v: &DVector<f64>) -> String {
    let items: Vec<String> = v.iter().map(|x| format!("{x:.4}")).collect();
    format!("[{}]", items.join(", "))
}

/// The arm's limits, read once.
struct Limits {
    vmax: DVector<f64>,
    qmin: DVector<f64>,
    qmax: DVector<f64>,
}

/// Velocity bounds intersected with the position limits reachable within one period.
fn bounds(l: &Limits, q: &DVector<f64>) -> (DVector<f64>, DVector<f64>) {
    let nv = l.vmax.len();
    let lower = DVector::from_fn(nv, |i, _| (-l.vmax[i]).max((l.qmin[i] - q[i]) / DT));
    let upper = DVector::from_fn(nv, |i, _| l.vmax[i].min((l.qmax[i] - q[i]) / DT));
    (lower, upper)
}

/// Joint-limit avoidance as an inequality task: for each joint within `ZONE` of a limit,
/// `(q_min + ZONE − q)·GAIN ≤ q̇ ≤ (q_max − ZONE − q)·GAIN` (the side away from the far
/// limit left open), which pushes such joints back out of the zone.
fn joint_limit_level(l: &Limits, q: &DVector<f64>) -> HqpLevel {
    const ZONE: f64 = 0.3;
    const GAIN: f64 = 2.0;
    let (qmin, qmax, nv) = (&l.qmin, &l.qmax, l.vmax.len());
    let near: Vec<usize> = (0..nv)
        .filter(|&i| q[i] - qmin[i] < ZONE || qmax[i] - q[i] < ZONE)
        .filter(|&i| qmax[i] - qmin[i] > 2.0 * ZONE)
        .collect();
    let jacobian = DMatrix::from_fn(near.len(), nv, |r, c| f64::from(u8::from(near[r] == c)));
    let lower = DVector::from_fn(near.len(), |r, _| {
        let i = near[r];
        if q[i] - qmin[i] < ZONE {
            (qmin[i] + ZONE - q[i]) * GAIN
        } else {
            f64::NEG_INFINITY
        }
    });
    let upper = DVector::from_fn(near.len(), |r, _| {
        let i = near[r];
        if qmax[i] - q[i] < ZONE {
            (qmax[i] - ZONE - q[i]) * GAIN
        } else {
            f64::INFINITY
        }
    });
    HqpLevel::inequality(jacobian, lower, upper)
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
    c.bench_function("panda/tick_levels (kinematics and Jacobians only)", |b| {
        b.iter(|| tick(&model, &mut data, black_box(&q), tool, elbow))
    });
    let limits = Limits {
        vmax: vmax.clone(),
        qmin: model.lower_limits(),
        qmax: model.upper_limits(),
    };
    let q_near = DVector::from_vec(vec![0.1, -0.4, 0.2, -0.2, 0.1, 1.6, 2.7, 0.02]);
    let hqp_tick = |data: &mut Data, q: &DVector<f64>, limit_task: bool| {
        let mut levels = Vec::new();
        if limit_task {
            levels.push(joint_limit_level(&limits, q));
        }
        levels.extend(
            tick(&model, data, q, tool, elbow)
                .into_iter()
                .map(HqpLevel::from),
        );
        let (lower, upper) = bounds(&limits, q);
        (levels, lower, upper)
    };
    // What the timed cases solve: iterations cold and warm, and active rows.
    for (name, q, limit_task) in [("tick", &q, false), ("near limits", &q_near, true)] {
        let (levels, lower, upper) = hqp_tick(&mut data, q, limit_task);
        let mut hqp = Hqp::new(model.nv());
        let x = hqp.solve(&levels, &lower, &upper).unwrap().clone();
        let cold = hqp.iterations();
        hqp.solve(&levels, &lower, &upper).unwrap();
        let at_bound = (0..x.len())
            .filter(|&i| (x[i] - lower[i]).abs() < 1e-9 || (x[i] - upper[i]).abs() < 1e-9)
            .count();
        eprintln!(
            "{name}: {cold} face solves cold, {} warm; {at_bound} bounds active; q̇ = {}",
            hqp.iterations(),
            list(&x)
        );
        if let Some(limit) = levels.first().filter(|_| limit_task) {
            eprintln!(
                "  joint-limit rows: C q̇ = {}, l = {}, u = {}",
                list(&(&limit.ineq_jacobian * &x)),
                list(&limit.ineq_lower),
                list(&limit.ineq_upper)
            );
        } else {
            let eq: Vec<Level> = levels
                .iter()
                .map(|l| Level {
                    jacobian: l.eq_jacobian.clone(),
                    target: l.eq_target.clone(),
                })
                .collect();
            let clarabel = solve_cascade(&eq, &lower, &upper).unwrap();
            eprintln!(
                "  |HQP − Clarabel cascade|∞ = {:.2e}",
                (&x - clarabel).amax()
            );
        }
    }
    let mut hqp = Hqp::new(model.nv());
    c.bench_function(
        "panda/tick_hqp (3 levels, velocity + position bounds)",
        |b| {
            b.iter(|| {
                let (levels, lower, upper) = hqp_tick(&mut data, black_box(&q), false);
                hqp.solve(&levels, &lower, &upper).unwrap().clone()
            })
        },
    );
    // Joints 4 and 7 within 0.3 rad of their upper limits: a 2-row inequality task on top.
    let mut hqp = Hqp::new(model.nv());
    c.bench_function(
        "panda/tick_hqp (joint-limit inequalities + 3 levels, velocity + position bounds)",
        |b| {
            b.iter(|| {
                let (levels, lower, upper) = hqp_tick(&mut data, black_box(&q_near), true);
                hqp.solve(&levels, &lower, &upper).unwrap().clone()
            })
        },
    );
    // The same tick with a fresh solver each time (no warm-start active sets).
    c.bench_function(
        "panda/tick_hqp cold (joint-limit inequalities + 3 levels)",
        |b| {
            b.iter(|| {
                let (levels, lower, upper) = hqp_tick(&mut data, black_box(&q_near), true);
                Hqp::new(model.nv())
                    .solve(&levels, &lower, &upper)
                    .unwrap()
                    .clone()
            })
        },
    );
}

criterion_group!(benches, control);
criterion_main!(benches);
