// box_flip.rhai — the box flip of "Performing manufacturing tasks with a mobile manipulator": the UR5 turns a 5 cm box upside down. One gripper
// cannot do it in one grasp (its body hangs 3 cm below its axis, so it cannot hold the box
// from the side at the table), so the plan needs an intermediate placement: on a narrow
// pillar it rolls the box a quarter turn, takes it again from above, and rolls it once more.
//
//   cargo run --release -- run scripts/box_flip.rhai

let cell = cell("box flip");
let ur5 = cell.robot("ur5", "robots/ur5_gripper.urdf");
let table = cell.obstacle("table", box(0.6, 1.0, 0.04), at(0.45, 0.0, -0.02));
let pillar = cell.obstacle("pillar", box(0.02, 0.02, 0.15), at(0.45, 0.0, 0.075));
let cube = cell.object("box", box(0.05, 0.05, 0.05), at(0.4, -0.25, 0.0251));

let gripper = ur5.gripper("gripper", "wrist_3_link", at(0.0, 0.1373, 0.0).rpy(PI, 0.0, PI / 2), #{ clearance: 0.03 });
// Handles at the box centre, approached through the +z, −z and +y faces. The fingers close
// along the box's x axis, the axis it is rolled about, so they stay level over the pillar.
cube.handle("top", identity().quat(0.5, 0.5, 0.5, -0.5), #{ clearance: 0.025 });       // approach −z: from above when upright
cube.handle("bottom", identity().quat(0.5, -0.5, -0.5, -0.5), #{ clearance: 0.025 });  // approach +z: from above when upside down
cube.handle("side", identity().rpy(0.0, 0.0, -PI / 2), #{ clearance: 0.025 });         // approach −y: from above lying on −y
let h = 0.025;
cube.contact("bottom", [[-h, -h, -h], [-h, h, -h], [h, h, -h], [h, -h, -h]]);
cube.contact("top", [[-h, -h, h], [h, -h, h], [h, h, h], [-h, h, h]]);
cube.contact("minus_y", [[-h, -h, -h], [h, -h, -h], [h, -h, h], [-h, -h, h]]);
table.contact("top", [[-0.3, -0.5, 0.02], [0.3, -0.5, 0.02], [0.3, 0.5, 0.02], [-0.3, 0.5, 0.02]]);
pillar.contact("top", [[-0.01, -0.01, 0.075], [0.01, -0.01, 0.075], [0.01, 0.01, 0.075], [-0.01, 0.01, 0.075]]);

let graph = cell.graph();
print(graph);
let home = [0.0, -PI / 2, PI / 2, -PI / 2, -PI / 2, 0.0];
let start = cell.config(#{ ur5: home, box: at(0.4, -0.25, 0.0251) });
let goal = cell.config(#{ ur5: home, box: at(0.4, 0.25, 0.0251).rpy(PI, 0.0, 0.0) });
let problem = cell.problem(graph, start, goal);
// Seed 11 (about 2 s): four grasps, so the open-loop run below shows the slip adding up.
// Some plans' approach of the bottom handle on the pillar does not converge under the
// camera (seed 1 of this planner, seeds 5 and 6 of the previous one).
let plan = problem.solve(#{ seed: 11, timeout: 120.0 });
print(plan);
for s in plan.segments { print(`  ${s.edge}`); }
print(`box at the end: ${cube.pose(plan.at(plan.duration))}`);

// Execution with the box slipping in the gripper (that paper's Fig. 6): each time the gripper
// closes, the box ends up 1 cm off and turned 0.1 rad from where the plan holds it. Two
// cameras see tags on every face of the box, on the table, around the pillar and on the
// gripper, with bodies hiding tags (occlusion on): one above the table, and one on the
// wrist, 9 cm out from the gripper's axis and looking past the fingers. The wrist camera
// is bolted to the gripper, so it locates the gripper by its mount in every image, and
// its own pose at each exposure comes from the arm's kinematics then, which chains what it
// sees with what the overhead camera sees. The relative-pose tasks (gripper in handle on
// approaches, box on its surface on lifts and put-downs) work from those measurements.
cell.camera("overhead", at(0.45, 0.0, 0.9).rpy(PI, 0.0, -PI / 2), #{ fx: 2000.0, width: 1920, height: 1440 });
// Optical axis toward a point 20 cm along the gripper's axis, a wide lens (fx 300 px).
ur5.camera("wrist", "wrist_3_link", at(0.0, 0.07, 0.09).rpy(-2.1763, 0.0, 0.0), #{ fx: 300.0, width: 1280, height: 960 });
let s = 0.04;
cube.tag(1, s, at(0.0, 0.0, h));                           // top
cube.tag(2, s, at(0.0, 0.0, -h).rpy(PI, 0.0, 0.0));        // bottom
cube.tag(3, s, at(0.0, -h, 0.0).rpy(PI / 2, 0.0, 0.0));     // −y
cube.tag(4, s, at(0.0, h, 0.0).rpy(-PI / 2, 0.0, 0.0));     // +y
cube.tag(5, s, at(h, 0.0, 0.0).rpy(0.0, PI / 2, 0.0));      // +x
cube.tag(6, s, at(-h, 0.0, 0.0).rpy(0.0, -PI / 2, 0.0));    // −x
table.tag(10, 0.08, at(0.15, -0.35, 0.02));
table.tag(12, 0.08, at(0.15, 0.35, 0.02));
pillar.tag(11, 0.06, at(0.0, 0.06, 0.0));                  // on brackets around the pillar
pillar.tag(13, 0.06, at(0.0, -0.06, 0.0));
pillar.tag(14, 0.06, at(0.06, 0.0, 0.0));
pillar.tag(15, 0.06, at(-0.06, 0.0, 0.0));
ur5.tag(20, "wrist_3_link", 0.05, at(0.0, 0.09, 0.0).rpy(PI / 2, 0.0, 0.0));    // gripper back
ur5.tag(21, "wrist_3_link", 0.05, at(0.0, 0.09, -0.045).rpy(PI, 0.0, 0.0));    // gripper side
// Without the wrist camera, no layout of fixed cameras tried sees the box and the gripper
// in one frame through every approach (see the book's section "The box flip with a
// slipping grasp").
let faults = #{ slip: [0.0, 0.01, 0.0, 0.0, 0.0, 0.1], camera_noise_px: 0.3, latency: 0.03, camera_rate: 30.0, occlusion: true, seed: 1 };
let open_loop = cell.execute(plan, rules(#{ servo: false }), sim(faults));
// A box is placed to a few millimetres: segments end once the measured error is below 4 mm.
let servoed = cell.execute(plan, rules(), sim(faults), #{ threshold: 4e-3 });
print(open_loop);
print(servoed);
let goal = cube.pose(plan.at(plan.duration));
for r in [["open loop", open_loop], ["servoed", servoed]] {
    let p = cube.pose(r[1].final_q);
    print(`${r[0]}: box ${fmt(p.distance(goal) * 1000.0, 2)} mm, ${fmt(p.angle(goal), 3)} rad off the goal`);
}
// Every moment of every grasp: the gripper on the handle as it closes, the box held after
// the lift, and the box on its surface before the gripper opens; how far the box really is
// from where the plan has it then. Open loop the slips add up; servoed, a slip shows only
// while the box is held, and each put-down takes it out.
print("grasp        moment     box off its plan: open loop    servoed");
let a = open_loop.final_errors();
let b = servoed.final_errors();
for k in 0..a.len() {
    print(`${a[k].handle}  ${a[k].at}   ${fmt(a[k].object_position * 1000.0, 1)} mm ${fmt(a[k].object_angle, 3)} rad   ${fmt(b[k].object_position * 1000.0, 1)} mm ${fmt(b[k].object_angle, 3)} rad`);
}
