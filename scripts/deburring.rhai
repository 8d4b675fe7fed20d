// deburring.rhai — seed 002's Tiago task: a mobile manipulator holds a drill with a
// deburring bit and visits the holes of an aircraft part. Each hole is a virtual handle
// on the part; the drill tip is a gripper. Reaching a hole is a grasp: the planner goes to
// the hole's pre-grasp (10 cm out along its axis), straight in, and straight back out, with
// base and arm motions between holes.
//
//   cargo run --release -- run scripts/deburring.rhai

let cell = cell("deburring");
let tiago = cell.robot("tiago", "robots/mobile_manipulator.urdf", #{ mobile: true });
// Where the base may go (m, rad): the floor in front of the part.
cell.bounds("tiago/base_joint/x", -0.5, 1.2);
cell.bounds("tiago/base_joint/y", -1.2, 1.2);
cell.bounds("tiago/base_joint/theta", -PI, PI);

// The part: a 10 cm thick plate standing 1.55 m in front of the robot, its face at x = 1.55.
let part = cell.obstacle("part", box(0.1, 1.6, 0.8), at(1.6, 0.0, 0.9));

// The drill tip, x along the bit.
let drill = tiago.gripper("drill", "drill_tip", identity(), #{ clearance: 0.05 });

// Holes 5 mm deep in the face, their x axis into the part; the bit is round, so the
// rotation about its axis is free.
let holes = [];
for h in [[-0.5, -0.05], [-0.3, 0.1], [0.3, 0.1], [0.5, -0.05]] {
    let n = holes.len() + 1;
    holes.push(part.handle(`hole_${n}`, at(-0.045, h[0], h[1]), #{ clearance: 0.05, approach: [1.0, 0.0, 0.0], free_rotation: true }));
}

let graph = cell.graph();
print(graph);

let home = tiago.config(#{ "torso_lift_joint": 0.15, "arm_1_joint": 0.2, "arm_2_joint": -1.34, "arm_3_joint": -0.2, "arm_4_joint": 1.94, "arm_5_joint": -1.57, "arm_6_joint": 1.37, "arm_7_joint": 0.0 });
let start = home;
let problem = cell.problem(graph, start, holes, home);
let plan = problem.solve(#{ seed: 1, timeout: 60.0 });
print(plan);
for s in plan.segments {
    print(`  ${s.start.to_string().sub_string(0, 5)} s .. ${s.end.to_string().sub_string(0, 5)} s   ${s.edge}`);
}
