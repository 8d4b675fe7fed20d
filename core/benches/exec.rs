//! One executor tick as the deburring controller runs it on the mobile manipulator
//! (planar base + torso + 7-DoF arm + finger, nv = 12): forward kinematics of the robot's
//! state and of the plan's reference and next reference, the three levels (base
//! trajectory, drill-in-hole relative pose, posture) with their Jacobians, and the stack
//! solved by the null-space path and by the cascade of QPs with speed and position bounds.
//!
//! The recording's share of a tick: the three per-tick messages (joint state, command,
//! task error) serialised and queued for the writer thread, zstd and uncompressed, and a
//! scene tick (forward kinematics and the `/tf` message of every frame, 50 a second).
//! They are written to `/dev/null`, so that the file does not grow with the iterations;
//! the writer thread still compresses everything, and when it falls behind, the queue
//! makes the loop wait, which the times then show.
//!
//! The executor itself: `Executor::tick` with its outcomes reported back, driving a
//! perfect arm (commands integrated exactly) through the pick-and-place plan, open loop,
//! as a robot's control timer would; averaged over the whole run, segment switches and
//! gripper steps included.
//!
//! cargo bench -p strata-core --bench exec

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{DVector, Isometry3, Translation3};
use std::hint::black_box;
use std::path::PathBuf;
use strata_core::cell::{Base, CellBuilder};
use strata_core::control::task::{Measure, Task, TaskKind};
use strata_core::control::{solve_cascade, solve_nullspace, Damping, Hqp, HqpLevel, Level};
use strata_core::model::urdf::UrdfOptions;
use strata_core::model::{forward_kinematics, Anchor, Data, Model};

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

/// The mobile manipulator on a planar base, alone in a cell.
fn tiago_cell() -> strata_core::cell::Cell {
    let mut b = CellBuilder::new("bench");
    b.robot(
        "tiago",
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../robots/mobile_manipulator.urdf"),
        Base::Planar(Isometry3::identity()),
        &UrdfOptions::default(),
    )
    .unwrap();
    b.build().unwrap()
}

fn exec(c: &mut Criterion) {
    let cell = tiago_cell();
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

fn record(c: &mut Criterion) {
    use strata_core::graph::{Graph, Gripper};
    use strata_core::plan::{Plan, Segment};
    use strata_core::record::{
        Command, ExecutorChannels, JointState, RecordOptions, Recorder, SceneChannels, TaskEntry,
        TaskError,
    };
    let cell = tiago_cell();
    let model = &cell.model;
    let (names, v_names) = (model.q_names().to_vec(), model.v_names());
    let q = DVector::from_vec(vec![
        0.6, -0.2, 0.05, 0.15, 0.9, -0.3, -1.0, 1.4, -0.6, 0.4, 0.3, 0.02,
    ]);
    let v = q.map(|x| x * 0.1);
    let errors = [0.001, -0.002, 0.0005, 0.01, -0.02, 0.003];
    let null = std::path::Path::new("/dev/null");
    for zstd in [true, false] {
        let mut rec = Recorder::with_options(
            null,
            &RecordOptions {
                zstd,
                start_ns: None,
            },
        )
        .unwrap();
        let ch = ExecutorChannels::register(&mut rec).unwrap();
        let mut t = 0.0;
        let what = if zstd { "zstd" } else { "uncompressed" };
        c.bench_function(
            &format!("tiago/recording a tick: joint state, command, task error ({what})"),
            |b| {
                b.iter(|| {
                    t += 1e-3;
                    let at = rec.log_time(t);
                    rec.write(
                        ch.joint_state,
                        at,
                        &JointState {
                            t,
                            names: &names,
                            position: q.as_slice(),
                            velocity_names: &v_names,
                            velocity: v.as_slice(),
                        },
                    )
                    .unwrap();
                    rec.write(
                        ch.command,
                        at,
                        &Command {
                            t,
                            velocity: v.as_slice(),
                        },
                    )
                    .unwrap();
                    let levels = [
                        TaskEntry {
                            level: 1,
                            task: "base",
                            error: &errors[..3],
                            norm: 0.002,
                        },
                        TaskEntry {
                            level: 2,
                            task: "gripper-rel-object",
                            error: &errors,
                            norm: 0.002,
                        },
                        TaskEntry {
                            level: 3,
                            task: "posture",
                            error: &v.as_slice()[3..],
                            norm: 0.1,
                        },
                    ];
                    rec.write(
                        ch.task_error,
                        at,
                        &TaskError {
                            t,
                            segment: 2,
                            edge: "transfer",
                            levels: &levels,
                        },
                    )
                    .unwrap()
                })
            },
        );
        // Waits for the writer thread to compress what is queued.
        rec.finish().unwrap();
    }
    // A scene tick: a one-segment plan and one gripper are enough to set the scene up.
    let graph = Graph {
        grippers: vec![Gripper {
            name: "tiago/drill".into(),
            link: model.link_id("tiago/drill_tip").unwrap(),
            frame: Isometry3::identity(),
            clearance: 0.05,
        }],
        handles: vec![],
        env_surfaces: vec![],
        object_surfaces: vec![],
        states: vec![],
        edges: vec![],
    };
    let plan = Plan {
        segments: vec![Segment {
            edge: "move".into(),
            from: "free".into(),
            to: "free".into(),
            waypoints: vec![q.iter().copied().collect(), v.iter().copied().collect()],
            times: vec![0.0, 1.0],
            fractions: vec![0.25],
            blends: vec![],
            knots: vec![],
            carried: vec![],
            flow: None,
        }],
        q_names: names.clone(),
        planning_time: 0.0,
        optimization_time: 0.0,
        seed: 0,
    };
    let mut rec = Recorder::create(null).unwrap();
    let mut scene =
        SceneChannels::register(&mut rec, &cell, &graph, &plan, &Default::default(), 0.0).unwrap();
    let mut t = 0.0;
    c.bench_function(
        &format!(
            "tiago/recording a scene tick: FK and /tf of {} frames (zstd)",
            model.links().len() - 1
        ),
        |b| {
            b.iter(|| {
                t += 0.02;
                scene.tick(&mut rec, t, black_box(&q)).unwrap()
            })
        },
    );
    drop(scene);
    rec.finish().unwrap();
}

#[path = "../examples/pick_and_place/mod.rs"]
#[allow(dead_code)] // the examples' shared cell: this bench uses the problem only
mod pick_and_place;

/// `Executor::tick` on the pick-and-place plan, open loop, on a perfect arm.
fn executor(c: &mut Criterion) {
    use strata_core::exec::{compile, ExecOptions, Executor, Observation, Rules, Step};
    use strata_core::plan::{solve, SolveOptions};
    let robots = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../robots");
    let (cell, problem) = pick_and_place::problem(&robots).unwrap();
    let plan = solve(&cell, &problem, &SolveOptions::default()).unwrap();
    let rules = Rules {
        servo: false,
        ..Rules::default()
    };
    let ctrl = compile(&cell, &problem.graph, &plan, &rules).unwrap();
    let sensors = strata_core::vision::Sensors::default();
    let options = ExecOptions::default();
    let dt = 1e-3;
    let joints: Vec<(usize, usize)> = cell
        .robots
        .iter()
        .flat_map(|r| r.q_indices.iter().copied().zip(r.v_indices.iter().copied()))
        .collect();
    let start = || {
        Executor::new(
            &cell,
            &problem.graph,
            &plan,
            &ctrl,
            &sensors,
            &options,
            dt,
            None,
        )
    };
    let mut ex = start().unwrap();
    let mut q = ex.belief().clone();
    let mut arm = q.clone();
    let mut t = 0.0;
    let (mut ticks, mut runs) = (0usize, 0usize);
    c.bench_function(
        "pick_and_place/Executor::tick, open loop, perfect arm (UR5 + box, nv = 12)",
        |b| {
            b.iter(|| {
                // The robot reads its joints into the executor's belief.
                q.copy_from(ex.belief());
                for &(qi, _) in &joints {
                    q[qi] = arm[qi];
                }
                let obs = Observation {
                    stamp: Ok(t),
                    q: &q,
                    objects_measured: false,
                    tags: &[],
                    cues: &[],
                    poses: &[],
                    truth: None,
                };
                match ex.tick(obs, &mut ()).unwrap() {
                    Step::Move => {
                        ex.commanded(Ok(()), &mut ()).unwrap();
                        let v = ex.velocity();
                        for &(qi, vi) in &joints {
                            arm[qi] += v[vi] * dt;
                        }
                        ex.stepped(Ok(()));
                        t += dt;
                        ticks += 1;
                    }
                    Step::Stop => panic!("the run stopped: {:?}", ex.report().status),
                    Step::Grip => ex.gripped(Ok(()), None, &mut ()).unwrap(),
                    Step::Done => {
                        ex = start().unwrap();
                        arm.copy_from(ex.belief());
                        t = 0.0;
                        runs += 1;
                    }
                }
            })
        },
    );
    println!(
        "({ticks} ticks over {runs} whole runs of {:.2} s)",
        plan.duration()
    );
}

criterion_group!(benches, exec, record, executor);
criterion_main!(benches);
