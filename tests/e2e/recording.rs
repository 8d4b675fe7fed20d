//! Recordings as Foxglove reads them: a run of the pick-and-place cell recorded to MCAP
//! and read back with two independent readers, the `mcap` crate's and (when installed)
//! the Python `mcap` package's. Every link has a transform at every scene tick, and the
//! tree they make puts every link where the engine's forward kinematics does.

use crate::file;
use nalgebra::{DVector, Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use strata_core::cell::Cell;
use strata_core::exec::{execute, ExecOptions};
use strata_core::model::{forward_kinematics, Data};
use strata_core::record::{Recorder, SCENE_RATE};
use strata_core::vision::Sensors;

/// The run's recording and what the test needs to check it.
struct Recorded {
    bytes: Vec<u8>,
    path: std::path::PathBuf,
    start_ns: u64,
    ticks: usize,
    segments: usize,
    events: usize,
    /// The first gripper's link and frame.
    tool: (usize, Isometry3<f64>),
}

impl Drop for Recorded {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Records the pick-and-place plan run open loop at 500 Hz, and hands the cell and the
/// recording to `check`.
fn with_recording(name: &str, check: impl FnOnce(&Cell, &Recorded)) {
    crate::exec::open_loop_pick_and_place(|cell, problem, plan, ctrl, mut sim| {
        let path = std::env::temp_dir().join(format!("strata-{name}-{}.mcap", std::process::id()));
        let mut rec = Recorder::create(&path).unwrap();
        let start_ns = rec.start_ns();
        let report = execute(
            cell,
            &problem.graph,
            plan,
            ctrl,
            &Sensors::default(),
            &mut sim,
            &ExecOptions::default(),
            Some(&mut rec),
            None,
        )
        .unwrap();
        rec.finish().unwrap();
        let recorded = Recorded {
            bytes: std::fs::read(&path).unwrap(),
            path,
            start_ns,
            ticks: report.ticks,
            segments: plan.segments.len(),
            events: report.events.len(),
            tool: (
                problem.graph.grippers[0].link,
                problem.graph.grippers[0].frame,
            ),
        };
        check(cell, &recorded);
    });
}

fn pose_of(t: &Value) -> Isometry3<f64> {
    let (p, r) = (&t["translation"], &t["rotation"]);
    let f = |v: &Value| v.as_f64().unwrap();
    Isometry3::from_parts(
        Translation3::new(f(&p["x"]), f(&p["y"]), f(&p["z"])),
        UnitQuaternion::new_unchecked(Quaternion::new(
            f(&r["w"]),
            f(&r["x"]),
            f(&r["y"]),
            f(&r["z"]),
        )),
    )
}

/// How far two poses are apart: translation (m) and rotation angle (rad).
fn apart(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

/// The world poses of every frame of one `/tf` message, composed from the root down.
fn compose(transforms: &[Value]) -> BTreeMap<String, Isometry3<f64>> {
    let mut world = BTreeMap::from([("world".to_string(), Isometry3::identity())]);
    let mut left: Vec<&Value> = transforms.iter().collect();
    while !left.is_empty() {
        let before = left.len();
        left.retain(|t| {
            let parent = t["parent_frame_id"].as_str().unwrap();
            match world.get(parent).copied() {
                Some(p) => {
                    world.insert(t["child_frame_id"].as_str().unwrap().into(), p * pose_of(t));
                    false
                }
                None => true,
            }
        });
        assert!(
            left.len() < before,
            "frames not connected to `world`: {left:?}"
        );
    }
    world
}

#[test]
fn recordings_carry_foxglove_channels_equal_to_the_engines_kinematics() {
    with_recording("foxglove", |cell, rec| {
        let model = &cell.model;
        let links = model.links();
        let mut schemas = BTreeMap::<String, String>::new();
        let mut counts = BTreeMap::<String, usize>::new();
        // Joint states by log time, and the /tf messages.
        let mut states = BTreeMap::<u64, (f64, DVector<f64>)>::new();
        let mut tfs = Vec::<(u64, Value)>::new();
        let mut logs = Vec::<Value>::new();
        let mut executed = Vec::<Value>::new();
        let (mut shapes, mut planned) = (None, None);
        for m in mcap::MessageStream::new(&rec.bytes).unwrap() {
            let m = m.unwrap();
            let schema = m.channel.schema.as_ref().unwrap();
            assert_eq!(m.channel.message_encoding, "json");
            assert_eq!(schema.encoding, "jsonschema");
            schemas.insert(m.channel.topic.clone(), schema.name.clone());
            *counts.entry(m.channel.topic.clone()).or_default() += 1;
            assert!(
                m.log_time >= rec.start_ns,
                "{}: {}",
                m.channel.topic,
                m.log_time
            );
            let v: Value = serde_json::from_slice(&m.data).unwrap();
            match m.channel.topic.as_str() {
                "/joint_state" => {
                    let q: Vec<f64> = v["position"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|x| x.as_f64().unwrap())
                        .collect();
                    // The bug of issue 9: as many names as entries, for both vectors.
                    assert_eq!(v["names"].as_array().unwrap().len(), model.nq());
                    assert_eq!(q.len(), model.nq());
                    assert_eq!(v["velocity"].as_array().unwrap().len(), model.nv());
                    assert_eq!(v["velocity_names"].as_array().unwrap().len(), model.nv());
                    let t = v["t"].as_f64().unwrap();
                    assert_eq!(m.log_time, rec.start_ns + (t * 1e9).round() as u64);
                    states.insert(m.log_time, (t, DVector::from_vec(q)));
                }
                "/task_error" => {
                    // Each task in priority order with its level: the first at 0, each
                    // next at the same level or the one below.
                    let levels: Vec<u64> = v["levels"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|l| l["level"].as_u64().unwrap())
                        .collect();
                    assert_eq!(levels.first(), Some(&0), "{v}");
                    assert!(
                        levels.windows(2).all(|w| w[1] == w[0] || w[1] == w[0] + 1),
                        "{v}"
                    );
                }
                "/tf" => tfs.push((m.log_time, v)),
                "/log" => logs.push(v),
                "/scene/shapes" => shapes = Some(v),
                "/scene/planned" => planned = Some(v),
                "/scene/executed" => executed.push(v),
                _ => {}
            }
        }
        for (topic, name) in [
            ("/tf", "foxglove.FrameTransforms"),
            ("/scene/shapes", "foxglove.SceneUpdate"),
            ("/scene/planned", "foxglove.SceneUpdate"),
            ("/scene/executed", "foxglove.SceneUpdate"),
            ("/log", "foxglove.Log"),
            ("/ur5/robot_description", "std_msgs/String"),
            ("/joint_state", "strata.JointState"),
            ("/command", "strata.Command"),
            ("/task_error", "strata.TaskError"),
            ("/segment", "strata.SegmentEvent"),
            ("/event", "strata.Event"),
        ] {
            assert_eq!(
                schemas.get(topic).map(String::as_str),
                Some(name),
                "{topic}"
            );
        }
        assert_eq!(counts["/joint_state"], rec.ticks);
        // A pose of the box has 7 coordinates, its velocity 6; each entry is named.
        let v_names = model.v_names();
        assert_eq!(model.nq(), model.nv() + 1);
        assert!(
            v_names.iter().any(|n| n.ends_with("root_joint/wz")),
            "{v_names:?}"
        );
        assert!(model.q_names().iter().any(|n| n.ends_with("root_joint/qw")));

        // Scene ticks: the first tick, then one per 1/SCENE_RATE of run time.
        let mut want_ticks = Vec::new();
        let mut next = 0.0;
        for (&log, (t, _)) in &states {
            if *t >= next - 1e-9 {
                want_ticks.push(log);
                while next <= t + 1e-9 {
                    next += 1.0 / SCENE_RATE;
                }
            }
        }
        let got_ticks: Vec<u64> = tfs.iter().map(|(l, _)| *l).collect();
        assert_eq!(got_ticks, want_ticks);
        assert!(tfs.len() > 100, "{} scene ticks", tfs.len());

        // Every link but the root, in its parent link, at every tick; the composed tree
        // equals forward kinematics of the state recorded at the same time.
        let root = links.iter().position(|l| l.parent_joint.is_none()).unwrap();
        assert_eq!(links[root].name, "world");
        let mut data = Data::new(model);
        let mut worst = (0.0f64, 0.0f64);
        for (log, tf) in &tfs {
            let list = tf["transforms"].as_array().unwrap();
            let children: BTreeSet<&str> = list
                .iter()
                .map(|t| t["child_frame_id"].as_str().unwrap())
                .collect();
            assert_eq!(children.len(), list.len(), "a frame twice");
            assert_eq!(children.len(), links.len() - 1);
            for t in list {
                assert_eq!(t["timestamp"]["sec"].as_u64(), Some(log / 1_000_000_000));
                assert_eq!(t["timestamp"]["nsec"].as_u64(), Some(log % 1_000_000_000));
                let child = model
                    .link_id(t["child_frame_id"].as_str().unwrap())
                    .unwrap();
                let joint = &model.joints()[links[child].parent_joint.unwrap()];
                assert_eq!(t["parent_frame_id"], links[joint.parent].name.as_str());
            }
            let world = compose(list);
            forward_kinematics(model, &mut data, &states[log].1);
            for (l, link) in links.iter().enumerate() {
                let (dp, da) = apart(&world[&link.name], data.pose(l));
                worst = (worst.0.max(dp), worst.1.max(da));
            }
        }
        assert!(worst.0 < 1e-9 && worst.1 < 1e-9, "{worst:?}");

        // The log: a start and an end per segment, the gripper closing and opening.
        assert_eq!(logs.len(), 2 * rec.segments + rec.events);
        assert_eq!(rec.events, 2);
        for l in &logs {
            assert_eq!(l["level"], 2, "{l}");
            assert!(l["timestamp"]["sec"].as_u64().unwrap() >= rec.start_ns / 1_000_000_000);
        }
        assert!(logs.iter().any(|l| l["name"] == "gripper"));

        // The shapes: one entity per link with collision geometry, on the link's frame.
        let shapes = shapes.unwrap();
        let entities = shapes["entities"].as_array().unwrap();
        let with_shapes: BTreeSet<&str> = model
            .geometries
            .iter()
            .map(|g| links[g.link].name.as_str())
            .collect();
        let ids: BTreeSet<&str> = entities.iter().map(|e| e["id"].as_str().unwrap()).collect();
        assert_eq!(ids, with_shapes);
        let n_prims: usize = entities
            .iter()
            .map(|e| {
                ["cubes", "spheres", "cylinders", "triangles"]
                    .iter()
                    .map(|k| e[k].as_array().unwrap().len())
                    .sum::<usize>()
            })
            .sum();
        assert_eq!(n_prims, model.geometries.len());
        for e in entities {
            assert_eq!(e["frame_id"], e["id"]);
            assert_eq!(e["frame_locked"], true);
        }

        // The planned tool path starts and ends where the plan's FK puts the gripper; the
        // executed one is continuous, piece to piece, and starts where the plan does.
        let planned = &planned.unwrap()["entities"][0]["lines"][0]["points"];
        let points = planned.as_array().unwrap();
        let point = |p: &Value| {
            nalgebra::Vector3::new(
                p["x"].as_f64().unwrap(),
                p["y"].as_f64().unwrap(),
                p["z"].as_f64().unwrap(),
            )
        };
        assert!(points.len() > 100);
        let (_, first_q) = states.values().next().unwrap();
        forward_kinematics(model, &mut data, first_q);
        let g = &rec.tool;
        let tool0 = (data.pose(g.0) * g.1).translation.vector;
        assert!((point(&points[0]) - tool0).norm() < 1e-6);
        let mut prev: Option<nalgebra::Vector3<f64>> = None;
        let mut n_points = 0;
        for u in &executed {
            let line = &u["entities"][0]["lines"][0]["points"];
            let pts = line.as_array().unwrap();
            if let Some(p) = prev {
                assert_eq!(point(&pts[0]), p, "a gap between pieces");
            }
            prev = pts.last().map(point);
            n_points += pts.len() - 1;
        }
        assert_eq!(n_points + 1, tfs.len());

        // The robot's URDF, attached as it is on disk.
        let summary = mcap::Summary::read(&rec.bytes).unwrap().unwrap();
        let names: Vec<String> = summary
            .attachment_indexes
            .iter()
            .map(|a| mcap::read::attachment(&rec.bytes, a).unwrap().name)
            .collect();
        assert_eq!(names, ["ur5.urdf"]);
        let a = mcap::read::attachment(&rec.bytes, &summary.attachment_indexes[0]).unwrap();
        assert_eq!(
            &a.data[..],
            &std::fs::read(&cell.robots[0].source).unwrap()[..]
        );
    });
}

/// Says so on the test's own output: the harness captures `println!` of passing tests,
/// not what is written to the stderr handle itself.
fn skipped(why: &str) {
    use std::io::Write;
    let _ = writeln!(
        std::io::stderr(),
        "SKIPPED the_python_mcap_reader_agrees: {why}"
    );
}

/// The Python reader (`pip install mcap==1.6.0`) cross-checks the Rust one: the
/// same schema names and message counts, and its own composition of the last `/tf`
/// message's tree puts every link where forward kinematics does.
#[test]
fn the_python_mcap_reader_agrees() {
    let probe = std::process::Command::new("python3")
        .args(["-c", "import mcap.reader, zstandard"])
        .output();
    match probe {
        Ok(out) if out.status.success() => {}
        Ok(_) => {
            skipped("python3 has no `mcap` package (pip install mcap==1.6.0)");
            return;
        }
        Err(e) => {
            skipped(&format!("no python3 ({e})"));
            return;
        }
    }
    with_recording("python", |cell, rec| {
        let out = std::process::Command::new("python3")
            .arg(file("tests/e2e/read_mcap.py"))
            .arg(&rec.path)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let py: Value = serde_json::from_slice(&out.stdout).unwrap();
        // The Rust reader's view of the same file.
        let mut counts = BTreeMap::<String, u64>::new();
        let mut schemas = BTreeMap::<String, String>::new();
        let mut last = BTreeMap::<u64, DVector<f64>>::new();
        for m in mcap::MessageStream::new(&rec.bytes).unwrap() {
            let m = m.unwrap();
            *counts.entry(m.channel.topic.clone()).or_default() += 1;
            schemas.insert(
                m.channel.topic.clone(),
                m.channel.schema.as_ref().unwrap().name.clone(),
            );
            if m.channel.topic == "/joint_state" {
                let v: Value = serde_json::from_slice(&m.data).unwrap();
                let q: Vec<f64> = v["position"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect();
                last.insert(m.log_time, DVector::from_vec(q));
            }
        }
        let py_counts: BTreeMap<String, u64> =
            serde_json::from_value(py["counts"].clone()).unwrap();
        let py_schemas: BTreeMap<String, String> =
            serde_json::from_value(py["schemas"].clone()).unwrap();
        assert_eq!(py_counts, counts);
        assert_eq!(py_schemas, schemas);
        assert_eq!(py["compression"], serde_json::json!(["zstd"]));
        assert_eq!(py["attachments"], serde_json::json!(["ur5.urdf"]));
        let time = py["last_tf_log_time"].as_u64().unwrap();
        let model = &cell.model;
        let mut data = Data::new(model);
        forward_kinematics(model, &mut data, &last[&time]);
        let world = py["world"].as_object().unwrap();
        assert_eq!(world.len(), model.links().len());
        for (l, link) in model.links().iter().enumerate() {
            let p = world[&link.name].as_array().unwrap();
            let f = |i: usize| p[i].as_f64().unwrap();
            let got = Isometry3::from_parts(
                Translation3::new(f(0), f(1), f(2)),
                UnitQuaternion::new_unchecked(Quaternion::new(f(6), f(3), f(4), f(5))),
            );
            let (dp, da) = apart(&got, data.pose(l));
            assert!(dp < 1e-9 && da < 1e-9, "{}: {dp} m, {da} rad", link.name);
        }
    });
}
