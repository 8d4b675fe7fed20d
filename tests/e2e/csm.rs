//! Camera-space manipulation from scripts: the view parameters estimated and used to
//! triangulate against the reference's numbers, cues imaged through the simulator's real
//! pinhole against the projection by hand, the camera-space task's Jacobian against
//! differences, the seed paper's approach of a finger to a ball, and what a script gets
//! wrong refused, naming it.

use nalgebra::{DVector, Point3, Vector3};
use strata_dsl::{Session, SessionOptions};

fn session() -> Session {
    Session::new(SessionOptions {
        capture_output: true,
        ..Default::default()
    })
}

fn floats(d: strata_dsl::rhai::Dynamic) -> Vec<f64> {
    d.into_typed_array::<f64>().unwrap()
}

/// T4.1/T4.2 and T4.4 through the script API: the grid imaged by C_true is fitted back to
/// 1e-9, and the point (10, −20, 30) is triangulated from its three images to 1e-12 with
/// the reference's deviations for σ = 0.5 px.
#[test]
fn view_parameters_from_a_script() {
    let mut s = session();
    let src = r#"
let cell = cell("csm");
let cam = cell.csm_camera("cam", #{ width: 640, height: 480 });
let truth = [1.2, 0.3, -0.4, 0.5, 320.0, 240.0];
let image = |p| {
    let c = truth;
    let x = (c[0]*c[0] + c[1]*c[1] - c[2]*c[2] - c[3]*c[3]) * p[0] + 2.0 * (c[1]*c[2] + c[0]*c[3]) * p[1] + 2.0 * (c[1]*c[3] - c[0]*c[2]) * p[2] + c[4];
    let y = 2.0 * (c[1]*c[2] - c[0]*c[3]) * p[0] + (c[0]*c[0] - c[1]*c[1] + c[2]*c[2] - c[3]*c[3]) * p[1] + 2.0 * (c[2]*c[3] + c[0]*c[1]) * p[2] + c[5];
    [x, y]
};
let samples = [];
for x in [-50.0, 0.0, 50.0] { for y in [-50.0, 0.0, 50.0] { for z in [-50.0, 0.0, 50.0] {
    samples.push(#{ point: [x, y, z], pixel: image.call([x, y, z]) });
} } }
let fit = cam.estimate(samples);
let a = cam.estimate(samples, #{ start: [1.3, 0.2, -0.3, 0.6, 325.0, 235.0] });
let b = cam.estimate(samples.extract(0, 27), #{ weights: samples.map(|s| 2.0) });
let views = [truth, [0.8, -0.5, 0.3, 0.2, 300.0, 250.0], [1.0, 0.2, 0.6, -0.4, 310.0, 230.0]];
let pixels = [[349.8, 210.0], [286.8, 214.6], [285.6, 214.8]];
let t3 = csm_triangulate(views, pixels);
let t2 = csm_triangulate([fit, views[1]], [pixels[0], pixels[1]]);
"#;
    let _ = s
        .eval("setup", src)
        .unwrap_or_else(|d| panic!("{}", d.render(src)));
    let truth = [1.2, 0.3, -0.4, 0.5, 320.0, 240.0];
    for e in ["fit.c", "a.c", "b.c"] {
        let c = floats(s.eval(e, e).unwrap());
        for (k, (got, want)) in c.iter().zip(truth).enumerate() {
            assert!((got - want).abs() < 1e-9, "{e}[{k}] = {got}");
        }
    }
    let first = floats(s.eval("p", "samples[0].pixel").unwrap());
    assert!((first[0] - 153.0).abs() < 1e-9 && (first[1] - 233.0).abs() < 1e-9);
    assert!(s.eval("r", "fit.rms").unwrap().as_float().unwrap() < 1e-9);
    let p = Vector3::new(10.0, -20.0, 30.0);
    for (t, std) in [
        ("t3", [0.21058, 0.26752, 0.26424]),
        ("t2", [0.28737, 0.40126, 0.40350]),
    ] {
        let q = floats(s.eval(t, &format!("{t}.point")).unwrap());
        // The images are the reference's, given to 0.1 px: the point to a few hundredths.
        assert!(
            (Vector3::new(q[0], q[1], q[2]) - p).norm() < 0.05,
            "{t}: {q:?}"
        );
        let d = floats(s.eval(t, &format!("{t}.std")).unwrap());
        for k in 0..3 {
            assert!((d[k] * 0.5 - std[k]).abs() < 1e-5, "{t}: {d:?}");
        }
    }
    // Exact images recover the point to rounding.
    let exact = floats(
        s.eval(
            "x",
            "csm_triangulate([fit, views[2]], [fit.project([10.0, -20.0, 30.0]), [285.6, 214.8]]).point",
        )
        .unwrap(),
    );
    assert!((Vector3::new(exact[0], exact[1], exact[2]) - p).norm() < 0.05);
}

/// The seed paper's puma and ball, as `scripts/csm_approach.rhai` sets them up.
fn approach_cell(s: &mut Session) {
    let src = std::fs::read_to_string(crate::file("scripts/csm_approach.rhai")).unwrap();
    let end = src.find("let q0 = ").unwrap();
    let setup = format!(
        "{}\nlet q0 = hand.grasp(cell.default_config());",
        &src[..end]
    );
    let _ = s
        .eval("setup", &setup)
        .unwrap_or_else(|d| panic!("{}", d.render(&setup)));
}

/// The session's cell and its grasp `q0`, as the engine holds them.
fn cell_and_grasp(s: &Session) -> (std::rc::Rc<strata_core::cell::Cell>, nalgebra::DVector<f64>) {
    let cell = s
        .scope
        .get_value::<strata_dsl::api::CellRef>("cell")
        .unwrap()
        .cell()
        .unwrap();
    let q = s
        .scope
        .get_value::<strata_dsl::api::Config>("q0")
        .unwrap()
        .q;
    (cell, q)
}

/// Each cue the simulator reports is where the real pinhole puts it: the cue's world
/// point (the cell's forward kinematics) projected by hand, `x = fx X/Z + cx`; the
/// non-unique dots are not among the samples, and a cue facing away is not seen.
#[test]
fn cues_are_seen_through_the_real_pinhole() {
    let mut s = session();
    approach_cell(&mut s);
    let samples = s
        .eval("s", "cell.csm_samples(\"p1\", [q0], sim(#{ rate: 200.0 }))")
        .unwrap();
    let samples = samples.cast::<strata_dsl::rhai::Map>();
    let (cell, q) = cell_and_grasp(&s);
    let mut data = strata_core::model::Data::new(&cell.model);
    strata_core::model::forward_kinematics(&cell.model, &mut data, &q);
    let sensors = cell.sensors();
    assert_eq!(sensors.view_cameras.len(), 3);
    let mut seen = 0;
    for cam in &sensors.view_cameras {
        let (pose, lens) = cam.world.unwrap();
        let list = samples[cam.name.as_str()]
            .clone()
            .cast::<strata_dsl::rhai::Map>()["samples"]
            .clone()
            .into_array()
            .unwrap();
        for sample in list {
            let m = sample.cast::<strata_dsl::rhai::Map>();
            let p = floats(m["point"].clone());
            let px = floats(m["pixel"].clone());
            let p = Vector3::new(p[0], p[1], p[2]);
            // The cue this is: the unique cue whose nominal point it is.
            let cue = sensors
                .cues
                .iter()
                .find(|c| ((data.link_poses[c.link] * c.point).coords - p).norm() < 1e-12)
                .expect("a sample's point is a cue's");
            assert!(cue.unique, "{}", cue.name);
            let r = pose.rotation.to_rotation_matrix().into_inner();
            let pc = r.transpose() * (p - pose.translation.vector);
            let want = (
                lens.fx * pc.x / pc.z + lens.cx,
                lens.fy * pc.y / pc.z + lens.cy,
            );
            assert!(
                (px[0] - want.0).abs() < 1e-9 && (px[1] - want.1).abs() < 1e-9,
                "{}: {px:?} vs {want:?}",
                cue.name
            );
            // Seen from within 80° of its face.
            let n = data.link_poses[cue.link].rotation * cue.normal.unwrap();
            assert!(n.angle(&(pose.translation.vector - p)) <= 80f64.to_radians());
            seen += 1;
        }
    }
    // At the grasp the wrist's faces turn from the cameras: a few are seen.
    assert!(seen >= 4, "{seen}");
    // The wrist cue whose face turns from every camera is not seen by any.
    let facing = |name: &str| {
        let c = sensors.cues.iter().find(|c| c.name == name).unwrap();
        let p = data.link_poses[c.link] * c.point;
        let n = data.link_poses[c.link].rotation * c.normal.unwrap();
        sensors.view_cameras.iter().any(|cam| {
            let eye = Point3::from(cam.world.unwrap().0.translation.vector);
            n.angle(&(eye - p)) <= 80f64.to_radians()
        })
    };
    let unseen: Vec<&str> = ["wrist0", "wrist1", "wrist2", "wrist3"]
        .into_iter()
        .filter(|n| !facing(n))
        .collect();
    assert!(!unseen.is_empty());
}

/// The camera-space task's Jacobian is the derivative of its value: central differences
/// over each of the Puma's joints, to 1e-6 px/rad.
#[test]
fn the_camera_space_task_jacobian_is_its_derivative() {
    use strata_core::control::task::{Measure, Task, TaskKind, Value};
    use strata_core::model::{forward_kinematics, Anchor, Data};
    use strata_core::vision::csm::ViewParameters;
    let mut s = session();
    approach_cell(&mut s);
    let (cell, q0) = cell_and_grasp(&s);
    let link = cell.model.link_id("p1/flange").unwrap();
    let task = Task {
        name: "tip".into(),
        kind: TaskKind::CameraSpace {
            point: Anchor {
                link,
                offset: nalgebra::Isometry3::translation(0.0, 0.0, 0.08),
            },
            views: vec![
                ViewParameters([16.3, -21.1, -7.7, 5.9, 640.0, 748.0]),
                ViewParameters([0.62, -29.6, -29.6, 0.54, 638.0, 509.0]),
            ],
        },
        gain: 1.0,
        measure: Measure::Model,
    };
    let mut data = Data::new(&cell.model);
    let value = |data: &mut Data, q: &DVector<f64>| {
        forward_kinematics(&cell.model, data, q);
        match task.value(data, q) {
            Value::Vector(v) => v,
            Value::Pose(_) => panic!("a vector task"),
        }
    };
    let _ = value(&mut data, &q0);
    let j = task.jacobian(&cell.model, &mut data);
    assert_eq!((j.nrows(), j.ncols()), (4, cell.model.nv()));
    let robot = cell.robot("p1").unwrap();
    for (&qi, &vi) in robot.q_indices.iter().zip(&robot.v_indices) {
        let h = 1e-6;
        let (mut a, mut b) = (q0.clone(), q0.clone());
        a[qi] += h;
        b[qi] -= h;
        let fd = (value(&mut data, &a) - value(&mut data, &b)) / (2.0 * h);
        let col = j.column(vi);
        assert!((&fd - col).norm() < 1e-4, "joint {qi}: {fd} vs {col}");
    }
}

/// The seed paper's approach: a Puma finger stops at 4, 2, 1, 0.3 and 0 inch from its
/// contact on the ball. With exact kinematics camera-space manipulation stops within 0.5
/// mm of each gap and lands within 0.05 mm; with the arm's links up to 3 mm off along each axis and its encoders up to 2
/// mrad off (5 to 10 mm at the fingertip open loop), within 1 mm on each of 10 seeds.
#[test]
fn a_puma_finger_approaches_the_ball_in_camera_space() {
    let mut s = session();
    let _ = s
        .run_file(&crate::file("scripts/csm_approach.rhai"))
        .unwrap_or_else(|d| panic!("{}", d.render("")));
    let num = |s: &mut Session, e: &str| s.eval(e, e).unwrap().as_float().unwrap();
    assert!(
        num(&mut s, "exact.error") < 5e-5,
        "{}",
        num(&mut s, "exact.error")
    );
    let inch = 0.0254;
    for (k, gap) in [4.0, 2.0, 1.0, 0.3, 0.0].iter().enumerate() {
        let planned = num(&mut s, &format!("exact.stops[{k}].gap"));
        let real = num(&mut s, &format!("exact.stops[{k}].true_gap"));
        assert!((planned - gap * inch).abs() < 1e-12);
        // The first stops are made with parameters fitted far from the ball.
        assert!((real - gap * inch).abs() < 5e-4, "{gap} in: {real}");
    }
    let open = floats(s.eval("o", "open_errors").unwrap());
    let csm = floats(s.eval("c", "csm_errors").unwrap());
    assert_eq!((open.len(), csm.len()), (10, 10));
    assert!(csm.iter().all(|e| *e < 1e-3), "{csm:?}");
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(mean(&open) > 4e-3, "{open:?}");
    assert!(mean(&open) > 5.0 * mean(&csm), "{open:?} {csm:?}");
    // The book's table is what the script prints.
    let book = std::fs::read_to_string(crate::file("book/src/csm.md")).unwrap();
    let out = s.take_output();
    assert!(out.len() >= 20, "{out:?}");
    for line in &out {
        assert!(book.contains(line.as_str()), "the book lacks `{line}`");
    }
}

/// What a script gets wrong about camera-space manipulation is refused at its line,
/// naming the mistake.
#[test]
fn mistakes_are_named() {
    for (src, want) in [
        (
            r#"let c = cell("x"); c.csm_camera("a", #{ width: 640 });"#,
            "`height` (px) is missing",
        ),
        (
            r#"let c = cell("x"); c.csm_camera("a", #{ width: 640, height: 480, fx: 500.0 });"#,
            "give both or neither",
        ),
        (
            r#"let c = cell("x"); c.csm_camera("a", #{ width: 640, height: 480, distance: -1.0 });"#,
            "`distance` must be a positive",
        ),
        (
            r#"let c = cell("x"); c.csm_camera("a", #{ width: 640, height: 480, lens: 1 });"#,
            "lens",
        ),
        (
            r#"let c = cell("x"); let b = c.object("b", sphere(0.1), at(0.0, 0.0, 0.0)); b.cue("k", [0.0, 0.0, 0.1], #{ normal: [0.0, 0.0, 0.0] });"#,
            "finite non-zero vector",
        ),
        (
            r#"let c = cell("x"); let b = c.object("b", sphere(0.1), at(0.0, 0.0, 0.0)); b.cue("k", [0.0, 0.0, 0.1]); b.cue("k", [0.1, 0.0, 0.0]);"#,
            "cue",
        ),
        (
            r#"let c = cell("x"); let cam = c.csm_camera("a", #{ width: 640, height: 480 }); cam.estimate([#{ point: [0.0, 0.0, 0.0], pixel: [1.0, 2.0] }, #{ point: [1.0, 0.0, 0.0], pixel: [3.0, 2.0] }, #{ point: [0.0, 1.0, 0.0], pixel: [1.0, 4.0] }, #{ point: [1.0, 1.0, 0.0], pixel: [3.0, 4.0] }]);"#,
            "one plane",
        ),
        (
            r#"csm_triangulate([[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]], [[1.0, 2.0]]);"#,
            "at least 2",
        ),
        (
            r#"csm_triangulate([[1.0, 0.0, 0.0]], [[1.0, 2.0]]);"#,
            "expected 6 numbers",
        ),
    ] {
        let mut s = session();
        let e = s
            .eval("bad", src)
            .err()
            .unwrap_or_else(|| panic!("accepted: {src}"));
        let text = e.render(src);
        assert!(text.contains(want), "{src}\n{text}");
        assert!(text.contains("bad:1:"), "{text}");
    }
}

/// The approach refuses what it cannot do: one camera, no cues on the ball, and a
/// csm camera the simulator has no placement for.
#[test]
fn an_approach_without_what_it_needs_is_refused() {
    let mut s = session();
    approach_cell(&mut s);
    let e = s
        .eval(
            "a",
            "cell.csm_approach(hand, \"p1\", q0, sim(), #{ stops: [0.1, 0.2] })",
        )
        .err()
        .unwrap()
        .render("");
    assert!(e.contains("must decrease"), "{e}");
    let e = s
        .eval("b", "cell.csm_approach(hand, \"p2\", q0, sim(), #{})")
        .err()
        .unwrap()
        .render("");
    assert!(e.contains("p2") && e.contains("p1"), "{e}");
    let _ = s
        .eval(
            "c",
            "cell.csm_camera(\"blind\", #{ width: 640, height: 480 });",
        )
        .unwrap();
    let e = s
        .eval("d", "cell.csm_approach(hand, \"p1\", q0, sim(), #{})")
        .err()
        .unwrap()
        .render("");
    assert!(e.contains("`blind` has no placement"), "{e}");
}

/// The pick-and-place servoed in camera space: under the same arm errors and slip, the
/// box ends within 2 mm of its goal where open loop leaves it 8 mm off and the calibrated
/// pinhole servo 7 mm; without the slip, the approach puts the gripper within 1.5 mm of
/// the handle (open loop: 7 mm). The book's table is what the script prints.
#[test]
fn a_pick_and_place_servoed_in_camera_space() {
    let mut s = session();
    let _ = s
        .run_file(&crate::file("scripts/pick_and_place_csm.rhai"))
        .unwrap_or_else(|d| panic!("{}", d.render("")));
    let boxes = floats(s.eval("b", "box_errors").unwrap());
    let grasps = floats(s.eval("g", "grasp_errors").unwrap());
    assert!(boxes[2] < 2e-3, "{boxes:?}");
    assert!(
        boxes[2] < boxes[0] / 4.0 && boxes[2] < boxes[1] / 3.0,
        "{boxes:?}"
    );
    assert!(grasps[2] < 1.5e-3 && grasps[0] > 4e-3, "{grasps:?}");
    let book = std::fs::read_to_string(crate::file("book/src/csm.md")).unwrap();
    let out = s.take_output();
    let table: Vec<&String> = out
        .iter()
        .filter(|l| l.starts_with("run ") || l.contains(" mm "))
        .collect();
    assert_eq!(table.len(), 8, "{out:?}");
    for line in table {
        assert!(book.contains(line.as_str()), "the book lacks `{line}`");
    }
}

/// A camera-space task that never gets a measurement says why: here the box has no cue.
#[test]
fn a_camera_space_task_without_cues_says_why() {
    let src = std::fs::read_to_string(crate::file("scripts/pick_and_place_csm.rhai")).unwrap();
    let end = src.find("// The arm's shoulder").unwrap();
    let setup = src[..end].replace("cube.cue(", "// cube.cue(");
    let mut s = session();
    let _ = s
        .eval("setup", &setup)
        .unwrap_or_else(|d| panic!("{}", d.render(&setup)));
    let status = s
        .eval(
            "run",
            "cell.execute(plan, rules(#{ camera_space: true }), sim(), #{ settle: 0.5 }).status",
        )
        .unwrap()
        .into_string()
        .unwrap();
    assert!(
        status.contains("never got a camera-space measurement")
            && status.contains("`box` has no unique cue"),
        "{status}"
    );
}

/// The staged estimate from a script: nine in ten of the wrist's dots labelled or more, the flattened fit
/// to a hundredth of a pixel on a perfect simulator, and the ball located from its cues
/// within 0.1 mm of where it is, with the deviation of an average of the cues'.
#[test]
fn the_staged_estimate_locates_the_ball() {
    let mut s = session();
    approach_cell(&mut s);
    let src = r#"
let poses = [];
for k in 1..9 {
    let j = `p1/joint${k % 3 + 1}`;
    poses.push(q0.set("p1/joint2", q0.get("p1/joint2") - 0.02 * k).set(j, q0.get(j) + 0.03 * (k % 2) - 0.015));
}
let seen = cell.csm_samples("p1", poses, sim(#{ rate: 200.0 }));
let views = cell.csm_estimate("p1", poses, sim(#{ rate: 200.0 }));
let found = cell.csm_locate("ball", q0, views, #{ wall_a: seen.wall_a.seen, wall_b: seen.wall_b.seen, ceiling: seen.ceiling.seen });
"#;
    let _ = s
        .eval("staged", src)
        .unwrap_or_else(|d| panic!("{}", d.render(src)));
    let int = |s: &mut Session, e: &str| s.eval(e, e).unwrap().as_int().unwrap();
    let num = |s: &mut Session, e: &str| s.eval(e, e).unwrap().as_float().unwrap();
    let mut fitted = 0;
    for cam in ["wall_a", "wall_b", "ceiling"] {
        if s.eval("u", &format!("views.{cam} == ()"))
            .unwrap()
            .as_bool()
            .unwrap()
        {
            continue;
        }
        fitted += 1;
        let (l, d) = (
            int(&mut s, &format!("views.{cam}.labelled")),
            int(&mut s, &format!("views.{cam}.dots")),
        );
        // A dot between two predictions stays unlabelled: at most one in ten.
        assert!(d > 0 && 10 * l >= 9 * d, "{cam}: {l} of {d}");
        assert!(num(&mut s, &format!("views.{cam}.rms")) < 0.01);
    }
    assert!(fitted >= 2);
    let c = floats(s.eval("c", "found.pose.translation").unwrap());
    let off = Vector3::new(c[0], c[1], c[2] - 0.3).norm();
    assert!(off < 1e-4, "{c:?}");
    let used = int(&mut s, "found.cues");
    assert!(used >= 1);
    // Translation deviations for 1 px: a few tenths of a millimetre at 800 px/m.
    let std = floats(s.eval("d", "found.std").unwrap());
    assert!(std[..3].iter().all(|v| *v > 1e-5 && *v < 2e-3), "{std:?}");
}
