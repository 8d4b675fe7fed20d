// stack.rhai — stacking: the UR5 of pick_and_place.rhai puts 5 cm box `b` on top of 5 cm
// box `a`, both movable. Box `a`'s top face is a support contact: a face `a` rests on
// that other objects may be placed on too (it moves with `a`). While `b` rests on it,
// `a` is locked: the planner does not grasp it.
//
//   cargo run --release -- run scripts/stack.rhai
//   cargo run --release -- bench scripts/stack.rhai --seeds 1..20

let cell = cell("stack");
let ur5 = cell.robot("ur5", "robots/ur5_gripper.urdf");
let table = cell.obstacle("table", box(0.6, 1.0, 0.04), at(0.45, 0.0, -0.02));
// 0.1 mm above the table top (z = 0), as in HPP's problem.
let box_a = cell.object("a", box(0.05, 0.05, 0.05), at(0.45, 0.2, 0.0251));
let box_b = cell.object("b", box(0.05, 0.05, 0.05), at(0.45, -0.2, 0.0251));

// The gripper frame: x along the fingers, as HPP's ur5_gripper.
ur5.gripper("gripper", "wrist_3_link", at(0.0, 0.1373, 0.0).rpy(PI, 0.0, PI / 2), #{ clearance: 0.03 });
let h = 0.025;
for o in [box_a, box_b] {
    // At the box centre, its x axis pointing down: grasped from above.
    o.handle("handle", identity().rpy(0.0, PI / 2, 0.0), #{ clearance: 0.025 });
    o.contact("bottom", [[-h, -h, -h], [-h, h, -h], [h, h, -h], [h, -h, -h]]);
}
// The top of `a` (counter-clockwise seen from above): `b` may be put down on it.
box_a.contact("top", [[-h, -h, h], [h, -h, h], [h, h, h], [-h, h, h]], #{ support: true });
table.contact("top", [[-0.3, -0.5, 0.02], [0.3, -0.5, 0.02], [0.3, 0.5, 0.02], [-0.3, 0.5, 0.02]]);

let graph = cell.graph();
print(graph);

let home = [0.0, -PI / 2, PI / 2, -PI / 2, -PI / 2, 0.0];
let start = cell.config(#{ ur5: home });
// `b` on `a`: its bottom 0.1 mm above `a`'s top, so z = 0.0251 + 0.05 + 0.0001.
let goal = cell.config(#{ ur5: home, b: at(0.45, 0.2, 0.0752) });
let problem = cell.problem(graph, start, goal);
print(`b rests on ${graph.resting(start, box_b)} at the start, on ${graph.resting(goal, box_b)} in the goal`);

let plan = problem.solve(#{ seed: 1, timeout: 30.0 });
print(plan);
for s in plan.segments {
    print(`  ${fmt(s.start, 2)} s .. ${fmt(s.end, 2)} s   ${s.edge}`);
}
print(`b at the end: ${box_b.pose(plan.at(plan.duration))}, resting on ${graph.resting(plan.at(plan.duration), box_b)}`);
