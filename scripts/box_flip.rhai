// box_flip.rhai — seed 002's box flip: the UR5 turns a 5 cm box upside down. One gripper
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
let plan = problem.solve(#{ seed: 1, timeout: 120.0 });
print(plan);
for s in plan.segments { print(`  ${s.edge}`); }
print(`box at the end: ${cube.pose(plan.at(plan.duration))}`);
