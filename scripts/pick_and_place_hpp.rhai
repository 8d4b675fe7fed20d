// pick_and_place_hpp.rhai — the same problem as pick_and_place.rhai, but every part comes
// from HPP-format descriptions, unchanged: the table (URDF + SRDF <contact>), the box
// (URDF + SRDF <handle> and <contact>), the UR5's SRDF <gripper>.
//
//   cargo run --release -- run scripts/pick_and_place_hpp.rhai

let cell = cell("pick and place, HPP descriptions");
let ur5 = cell.robot("ur5", "robots/ur5_gripper.urdf");      // ur5_gripper.srdf: <gripper name="gripper">
cell.robot("table", "robots/hpp/table.urdf");                // static: links `top` and `wall`; <contact name="top">
let cube = cell.object("box", "robots/hpp/box.urdf", at(0.45, -0.25, 0.0251));

let graph = cell.graph();
print(graph.states());

let home = [0.0, -PI / 2, PI / 2, -PI / 2, -PI / 2, 0.0];
let start = cell.config(#{ ur5: home, box: at(0.45, -0.25, 0.0251) });
let goal = cell.config(#{ ur5: home, box: at(0.45, 0.25, 0.0251) });
let problem = cell.problem(graph, start, goal);
let plan = problem.solve(#{ seed: 1, timeout: 10.0 });
print(plan);
print(`box at the end: ${cube.pose(plan.at(plan.duration))}`);
