// deburring.rhai — the Tiago task of "Performing manufacturing tasks with a mobile
// manipulator" (Mirabel et al.): a mobile manipulator holds a drill with a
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

// Holes 5 mm deep in the face, x into the part, z up: the drill comes in level, with its
// camera tag on top.
let spots = [[-0.5, -0.05], [-0.3, 0.1], [0.3, 0.1], [0.5, -0.05]];
let holes = [];
for h in spots {
    let n = holes.len() + 1;
    holes.push(part.handle(`hole_${n}`, at(-0.045, h[0], h[1]), #{ clearance: 0.05, approach: [1.0, 0.0, 0.0] }));
}

let graph = cell.graph();
print(graph);

let home = tiago.config(#{ "torso_lift_joint": 0.15, "arm_1_joint": 0.2, "arm_2_joint": -1.34, "arm_3_joint": -0.2, "arm_4_joint": 1.94, "arm_5_joint": -1.57, "arm_6_joint": 1.37, "arm_7_joint": 0.0 });
let start = home;
let problem = cell.problem(graph, start, holes, home);
let plan = problem.solve(#{ seed: 1, timeout: 60.0 });
print(plan);
for s in plan.segments {
    print(`  ${fmt(s.start, 2)} s .. ${fmt(s.end, 2)} s   ${s.edge}`);
}

// Execution (that paper's §III): a camera on the torso sees fiducial tags on the part (one
// above each hole, facing the robot) and on top of the drill. The simulated base is 5 cm
// off where it believes it is; corners are detected with 0.5 px noise, 30 frames/s, 30 ms late.
// It looks 34° down and 16° to the right, where the arm works.
tiago.camera("head", "torso_lift_link", at(0.05, 0.0, 0.35).rpy(-PI / 2 - 0.6, 0.0, -PI / 2) * identity().rpy(0.0, 0.28, 0.0), #{ fx: 3000.0, width: 1920, height: 1440 });
for k in 0..spots.len() {
    part.tag(10 + k, 0.12, at(-0.05, spots[k][0], spots[k][1] + 0.11).rpy(0.0, -PI / 2, 0.0));
}
// The drill's tag stands on a mount 4.5 cm above the bit's axis, tilted back to the camera:
// lower, the gripper's fingers would hide its back corners (the simulator models occlusion).
tiago.tag(1, "drill_tip", 0.08, at(-0.06, 0.0, 0.045).rpy(0.0, -0.6, 0.0));
let faults = #{ base_error: [0.05, -0.03, 0.02], camera_noise_px: 0.5, latency: 0.03, camera_rate: 30.0, seed: 1 };
// Three controllers: open loop (the posture task alone), servoed with the base holding
// its plan, and servoed with the whole body (the default: the base moves too when the arm
// cannot absorb the error). `strata sweep` runs each over random draws of the faults.
let open_loop = cell.execute(plan, rules(#{ servo: false }), sim(faults));
let base_held = cell.execute(plan, rules(#{ whole_body: false }), sim(faults));
let servoed = cell.execute(plan, rules(), sim(faults));
print(open_loop);
print(base_held);
print(servoed);
print("hole          open loop   base held   whole body (tool-to-hole position error)");
let a = open_loop.final_errors();
let h = base_held.final_errors();
let b = servoed.final_errors();
for k in 0..a.len() {
    print(`${a[k].handle}   ${fmt(a[k].position * 1000.0, 2)} mm    ${fmt(h[k].position * 1000.0, 2)} mm     ${fmt(b[k].position * 1000.0, 2)} mm`);
}
