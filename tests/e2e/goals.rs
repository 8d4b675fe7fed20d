//! Goals users state: named configurations of the SRDF, a pose of a gripper (inverse
//! kinematics with collision checks), and fingers that keep their opening while planning.

use crate::{file, root};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use strata_core::cell::{Base, CellBuilder};
use strata_core::model::{forward_kinematics, Anchor};
use strata_core::plan::{pose_goal, PoseGoalOptions};
use strata_core::srdf::Srdf;
use strata_dsl::{Session, SessionOptions};

fn session() -> Session {
    Session::new(SessionOptions {
        script_dir: root(),
        capture_output: true,
        ..Default::default()
    })
}

fn eval(s: &mut Session, src: &str) {
    if let Err(d) = s.eval("goals.rhai", src) {
        panic!("{}", d.render(src));
    }
}

#[test]
fn the_srdf_groups_states_and_end_effectors_are_read() {
    let s = Srdf::from_file(&file("robots/panda.srdf")).unwrap();
    let names: Vec<&str> = s.groups.iter().map(|g| g.name.as_str()).collect();
    assert_eq!(names, ["panda_arm", "hand"]);
    assert_eq!(
        s.groups[0].chains,
        [("panda_link0".to_string(), "panda_hand_tcp".to_string())]
    );
    assert_eq!(
        s.groups[1].joints,
        ["panda_finger_joint1", "panda_finger_joint2"]
    );
    let ready = s.group_states.iter().find(|g| g.name == "ready").unwrap();
    assert_eq!(ready.group, "panda_arm");
    assert_eq!(ready.values.len(), 7);
    assert_eq!(ready.values[3], ("panda_joint4".to_string(), -2.35619449));
    assert_eq!(s.end_effectors.len(), 1);
    assert_eq!(
        (
            s.end_effectors[0].parent_link.as_str(),
            s.end_effectors[0].group.as_str()
        ),
        ("panda_link8", "hand")
    );
    // A value that is not one number is refused with its line.
    let bad = r#"<robot name="r"><group_state name="s" group="g">
<joint name="j" value="1 2"/></group_state></robot>"#;
    let e = Srdf::parse(bad, std::path::Path::new("bad.srdf")).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("bad.srdf:2: <joint value=\"1 2\">"),
        "{e}"
    );
}

#[test]
fn named_states_are_starts_and_goals() {
    let mut s = session();
    eval(
        &mut s,
        r#"let cell = cell("named");
let ur5 = cell.robot("ur5", "robots/ur5_gripper.urdf");
print(ur5.states);
let home = ur5.state("home");
let q = cell.config(#{ ur5: home });
print(q.to_array());
print(ur5.config(ur5.state("zero")).to_array());"#,
    );
    let out = s.take_output();
    assert_eq!(out[0], r#"["home", "zero"]"#);
    // The values of robots/ur5_gripper.srdf's `home`, in joint order.
    assert_eq!(
        out[1],
        "[0.0, -1.5707963, 1.5707963, -1.5707963, -1.5707963, 0.0]"
    );
    assert_eq!(out[2], "[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]");
    let e = s.eval("x.rhai", r#"ur5.state("hom")"#).unwrap_err().message;
    assert_eq!(
        e,
        "robot `ur5`: unknown named state `hom`; did you mean `home`?"
    );
}

fn panda_cell() -> strata_core::cell::Cell {
    let mut b = CellBuilder::new("panda");
    b.robot(
        "panda",
        &file("robots/panda.urdf"),
        Base::Fixed(Isometry3::identity()),
        &Default::default(),
    )
    .unwrap();
    b.build().unwrap()
}

#[test]
fn a_pose_goal_puts_the_gripper_frame_on_the_pose() {
    let cell = panda_cell();
    let link = cell.model.link_id("panda/panda_hand_tcp").unwrap();
    let gripper = Anchor {
        link,
        offset: Isometry3::identity(),
    };
    // Tool pointing down, 0.5 m in front, 0.3 m up.
    let pose = Isometry3::from_parts(
        Translation3::new(0.5, 0.1, 0.3),
        UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.3),
    );
    let near = cell.default_q.clone();
    let q = pose_goal(&cell, &gripper, &pose, &near, &PoseGoalOptions::default()).unwrap();
    let mut data = strata_core::model::Data::new(&cell.model);
    forward_kinematics(&cell.model, &mut data, &q);
    let reached = data.link_poses[link];
    assert!((reached.translation.vector - pose.translation.vector).norm() < 1e-8);
    assert!(reached.rotation.angle_to(&pose.rotation) < 1e-8);
    cell.model.check_configuration(&q).unwrap();
    let mut cd = cell.data();
    assert!(!cell.checker.in_collision(&cell.model, &mut cd, &q));
    // The fingers (not in the hand frame's chain) are left as they were.
    let finger = cell
        .model
        .q_names()
        .iter()
        .position(|n| n == "panda/panda_finger_joint1")
        .unwrap();
    assert_eq!(q[finger], near[finger]);
    // Of the solutions found, the nearest to `near` is kept: no other start finds a
    // solution nearer than it by more than the distinctness threshold.
    let d = |a: &nalgebra::DVector<f64>| (a - &near).norm();
    for seed in 2..5 {
        let other = pose_goal(
            &cell,
            &gripper,
            &pose,
            &near,
            &PoseGoalOptions {
                seed,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(d(&q) <= d(&other) + 0.5, "{} vs {}", d(&q), d(&other));
    }
    // 2 m away: no start converges, and the error says so.
    let far = Isometry3::translation(2.0, 0.0, 0.3);
    let e = pose_goal(&cell, &gripper, &far, &near, &PoseGoalOptions::default()).unwrap_err();
    assert!(
        e.to_string()
            .contains("of 64 starts, 64 did not converge (out of reach"),
        "{e}"
    );
}

#[test]
fn a_pose_goal_in_a_script_plans_and_fingers_keep_their_opening() {
    let mut s = session();
    eval(
        &mut s,
        r#"let cell = cell("panda goal");
let panda = cell.robot("panda", "robots/panda.urdf");
let table = cell.obstacle("table", box(0.5, 1.0, 0.04), at(0.55, 0.0, -0.02));
let g = panda.gripper("gripper", "panda_hand_tcp", identity());
// A box to pick another time: a graph needs a gripper and a handle.
let cube = cell.object("box", box(0.04, 0.04, 0.04), at(0.5, -0.2, 0.0201));
cube.handle("handle", identity().rpy(0.0, PI / 2, 0.0));
cube.contact("bottom", [[-0.02, -0.02, -0.02], [-0.02, 0.02, -0.02], [0.02, 0.02, -0.02], [0.02, -0.02, -0.02]]);
table.contact("top", [[-0.25, -0.5, 0.02], [0.25, -0.5, 0.02], [0.25, 0.5, 0.02], [-0.25, 0.5, 0.02]]);
let start = cell.config(#{ panda: panda.state("ready") }).set("panda/panda_finger_joint1", 0.035);
let goal = cell.goal(g, at(0.5, 0.2, 0.25).rpy(PI, 0.0, 0.0), #{ near: start });
let graph = cell.graph();
let plan = cell.problem(graph, start, goal).solve(#{ seed: 3 });
let tcp = panda.fk("panda_hand_tcp", plan.at(plan.duration));
print(`${fmt(tcp.x, 6)} ${fmt(tcp.y, 6)} ${fmt(tcp.z, 6)}`);
let fingers = [];
for k in 0..=100 {
    fingers.push(plan.at(plan.duration * k.to_float() / 100.0).get("panda/panda_finger_joint1"));
}
print(fmt(fingers.reduce(|m, x| if x > m { x } else { m }, 0.0), 12));
print(fmt(fingers.reduce(|m, x| if x < m { x } else { m }, 1.0), 12));"#,
    );
    let out = s.take_output();
    assert_eq!(out[0], "0.500000 0.200000 0.250000");
    // The finger joint stays at the start's 0.035 m the whole plan.
    assert_eq!(out[1], "0.035000000000");
    assert_eq!(out[2], "0.035000000000");
}

/// The box's largest tilt (angle of its z axis from the world's) over a plan, sampled.
fn max_tilt(s: &Session) -> f64 {
    let plan = s
        .scope
        .get_value::<strata_dsl::api::PlanRef>("plan")
        .unwrap();
    let (plan, cell) = plan.parts();
    let qi = cell.objects[0].q_index;
    (0..=2000)
        .map(|k| {
            let q = plan.at(cell, plan.duration() * k as f64 / 2000.0);
            // A free joint's coordinates: x y z, then the quaternion qx qy qz qw.
            let r = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                q[qi + 6],
                q[qi + 3],
                q[qi + 4],
                q[qi + 5],
            ));
            (r * nalgebra::Vector3::z()).z.clamp(-1.0, 1.0).acos()
        })
        .fold(0.0, f64::max)
}

#[test]
fn an_upright_object_stays_upright_on_every_plan() {
    let script = std::fs::read_to_string(file("scripts/pick_and_place.rhai")).unwrap();
    let head = &script[..script.find("let plan =").unwrap()];
    // Every seed the pick-and-place benchmark uses keeps the box within 0.1 rad; without
    // the constraint seeds 6 and 8 lay it on its side (a quarter turn, shortened paths).
    for seed in 1..=20 {
        let upright_src = head.replace(
            "let graph = cell.graph();",
            "cube.upright(0.1);\nlet graph = cell.graph();",
        );
        assert_ne!(upright_src, head, "the script builds its graph elsewhere");
        let mut upright = session();
        eval(
            &mut upright,
            &format!("{upright_src}\nlet plan = problem.solve(#{{ seed: {seed} }});"),
        );
        let t_up = max_tilt(&upright);
        assert!(t_up <= 0.1 + 1e-6, "seed {seed}: tilt {t_up} rad");
        if seed == 6 || seed == 8 {
            let mut free = session();
            eval(
                &mut free,
                &format!("{head}\nlet plan = problem.solve(#{{ seed: {seed} }});"),
            );
            let t_free = max_tilt(&free);
            assert!(t_free > 0.3, "seed {seed}: {t_free}");
        }
    }
    // Out of range, named.
    let mut s = session();
    let e = s
        .eval("u.rhai", &format!("{head}\ncube.upright(2.0);"))
        .unwrap_err();
    assert!(
        e.message
            .contains("upright tolerance of `box` must be in [0, 1.5707963267948966] rad"),
        "{}",
        e.message
    );
}

/// The Panda picks a 4 cm box with its fingers open at 0.035 m and puts it 0.4 m further.
/// Planned, the fingers stay at 0.035 m; executed, they close when the gripper closes on the
/// handle, to where the pads touch the box (inner pad faces 0.5 mm outside the finger
/// coordinate, so touching at 0.0195 m; stopped 0.1 mm short, within one 0.175 mm step of
/// the closing search), hold there while the box is carried, and open to 0.035 m at the
/// release.
#[test]
fn the_fingers_close_on_the_box_in_execution_and_open_at_the_release() {
    use strata_core::exec::RunStatus;
    use strata_core::graph::StateKind;
    let mut s = session();
    eval(
        &mut s,
        r#"let cell = cell("panda pick");
let panda = cell.robot("panda", "robots/panda.urdf");
let table = cell.obstacle("table", box(0.5, 1.0, 0.04), at(0.55, 0.0, -0.02));
// The gripper frame's x axis along the fingers (the tcp's z).
let g = panda.gripper("gripper", "panda_hand_tcp", identity().rpy(0.0, -PI / 2, 0.0), #{ clearance: 0.03 });
let cube = cell.object("box", box(0.04, 0.04, 0.04), at(0.5, -0.2, 0.0201));
cube.handle("handle", identity().rpy(0.0, PI / 2, 0.0), #{ clearance: 0.03 });
cube.contact("bottom", [[-0.02, -0.02, -0.02], [-0.02, 0.02, -0.02], [0.02, 0.02, -0.02], [0.02, -0.02, -0.02]]);
table.contact("top", [[-0.25, -0.5, 0.02], [0.25, -0.5, 0.02], [0.25, 0.5, 0.02], [-0.25, 0.5, 0.02]]);
let ready = panda.state("ready");
let start = cell.config(#{ panda: ready, box: at(0.5, -0.2, 0.0201) }).set("panda/panda_finger_joint1", 0.035);
let goal = cell.config(#{ panda: ready, box: at(0.5, 0.2, 0.0201) }).set("panda/panda_finger_joint1", 0.035);
let problem = cell.problem(cell.graph(), start, goal);
let plan = problem.solve(#{ seed: 1 });"#,
    );
    let problem = s
        .scope
        .get_value::<strata_dsl::api::ProblemRef>("problem")
        .unwrap();
    let (problem, cell) = problem.reach().unwrap();
    let plan = s
        .scope
        .get_value::<strata_dsl::api::PlanRef>("plan")
        .unwrap();
    let (plan, _) = plan.parts();
    let finger = cell
        .model
        .q_names()
        .iter()
        .position(|n| n == "panda/panda_finger_joint1")
        .unwrap();
    for k in 0..=200 {
        let q = plan.at(cell, plan.duration() * k as f64 / 200.0);
        assert_eq!(q[finger], 0.035, "planned at sample {k}");
    }
    let run = |plan| crate::exec::run_open_loop(cell, &problem.graph, plan);
    // Up to the lift (the box just off the table): the executor waited for the fingers
    // to close (within 0.1 mm) before lifting.
    let kind = |name: &str| problem.graph.states[problem.graph.state(name).unwrap()].kind;
    let lift = plan
        .segments
        .iter()
        .position(|s| kind(&s.to) == StateKind::Preplace)
        .unwrap();
    let mut held = plan.clone();
    held.segments.truncate(lift + 1);
    let r = run(&held);
    assert_eq!(r.status, RunStatus::Completed);
    let w = r.final_q[finger];
    assert!(
        (0.0195 + 1e-4 - 1e-4..=0.0195 + 1e-4 + 0.000175 + 1e-4).contains(&w),
        "closed at {w}"
    );
    // The wait: the run is longer than the plan by the fingers' closing, under the 1 s
    // the executor waits at most (0.0155 m at the posture gain of 10/s: about 0.5 s).
    let wait = r.duration - held.duration();
    eprintln!("fingers closed at {w} m after a wait of {wait} s");
    assert!((0.2..1.0).contains(&wait), "waited {wait} s");
    let texts: Vec<&str> = r.events.iter().map(|(_, t)| t.as_str()).collect();
    assert_eq!(texts, ["panda/gripper closes on box/handle"]);
    // The whole plan: open again at the end, the box at its goal.
    let r = run(plan);
    assert_eq!(r.status, RunStatus::Completed);
    assert!(
        (r.final_q[finger] - 0.035).abs() < 1e-6,
        "{}",
        r.final_q[finger]
    );
    let q = nalgebra::DVector::from_column_slice(&r.final_q);
    let b = cell.object_pose(&q, "box").unwrap();
    assert!(
        (b.translation.vector - nalgebra::Vector3::new(0.5, 0.2, 0.0201)).norm() < 1e-3,
        "{b}"
    );
}
