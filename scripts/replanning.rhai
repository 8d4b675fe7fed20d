// replanning.rhai — handing back to the planner, as in "Performing manufacturing tasks
// with a mobile manipulator": when the servoed approach to a hole does not converge (the
// base holds its plan and the arm cannot absorb the base's error), the robot backs off to
// where the approach started, its camera measures the part relative to the robot there,
// and what is left of the task is planned again from that state and run, within a bounded
// number of retries.
//
//   cargo run --release -- run scripts/replanning.rhai

let cell = cell("replanning");
let tiago = cell.robot("tiago", "robots/mobile_manipulator.urdf", #{ mobile: true });
cell.bounds("tiago/base_joint/x", -0.5, 1.2);
cell.bounds("tiago/base_joint/y", -1.2, 1.2);
cell.bounds("tiago/base_joint/theta", -PI, PI);
let part = cell.obstacle("part", box(0.1, 1.6, 0.8), at(1.6, 0.0, 0.9));
let drill = tiago.gripper("drill", "drill_tip", identity(), #{ clearance: 0.05 });
let spots = [[-0.5, -0.05], [-0.3, 0.1], [0.3, 0.1], [0.5, -0.05]];
let holes = [];
for h in spots {
    let n = holes.len() + 1;
    holes.push(part.handle(`hole_${n}`, at(-0.045, h[0], h[1]), #{ clearance: 0.05, approach: [1.0, 0.0, 0.0] }));
}
let home = tiago.config(#{ "torso_lift_joint": 0.15, "arm_1_joint": 0.2, "arm_2_joint": -1.34, "arm_3_joint": -0.2, "arm_4_joint": 1.94, "arm_5_joint": -1.57, "arm_6_joint": 1.37, "arm_7_joint": 0.0 });
let problem = cell.problem(cell.graph(), home, holes, home);
let plan = problem.solve(#{ seed: 1, timeout: 60.0 });

// The torso camera and the tags of the deburring cell.
tiago.camera("head", "torso_lift_link", at(0.05, 0.0, 0.35).rpy(-PI / 2 - 0.6, 0.0, -PI / 2) * identity().rpy(0.0, 0.28, 0.0), #{ fx: 3000.0, width: 1920, height: 1440 });
for k in 0..spots.len() {
    part.tag(10 + k, 0.12, at(-0.05, spots[k][0], spots[k][1] + 0.11).rpy(0.0, -PI / 2, 0.0));
}
tiago.tag(1, "drill_tip", 0.08, at(-0.06, 0.0, 0.045).rpy(0.0, -0.6, 0.0));

// The base is 8 cm and 0.04 rad off where its odometry says.
// The base 8 cm off: too far for the arm alone on the first approach.
let faults = #{ base_error: [-0.08, 0.02, -0.03], camera_noise_px: 0.5, latency: 0.03, drop_rate: 0.1, camera_rate: 30.0, seed: 1 };
let held = rules(#{ whole_body: false });
let aborted = cell.execute(plan, held, sim(faults));
let replan = #{ problem: problem, retries: 2, duration: 1.0, seed: 1 };
let replanned = cell.execute(plan, held, sim(faults), #{ replan: replan });
// Whole-body servoing, the other lever, planning again too when it does not converge.
let both = cell.execute(plan, rules(), sim(faults), #{ replan: replan });
print(aborted);
print(replanned);
print(both);
for r in replanned.replanned {
    let e = r.error;
    print(`hand-back at ${fmt(r.time, 2)} s, segment ${r.segment} (${r.edge}): base measured (${fmt(e[0], 4)}, ${fmt(e[1], 4)}) m, ${fmt(e[2], 4)} rad from ${r.measurements} images; planned again: ${r.segments} segments`);
}
// A hole's error, or why there is none, in a column `width` wide.
fn error_at(e, width) {
    let text = if e.reached { `${fmt(e.position * 1000.0, 2)} mm` } else { "not reached" };
    text.pad(width, ' ');
    text
}
print("hole          base held     base held, planned again   whole body, planned again");
let a = aborted.final_errors();
let b = replanned.final_errors();
let c = both.final_errors();
for k in 0..a.len() {
    print(`${a[k].handle}   ${error_at(a[k], 11)}   ${error_at(b[k], 24)}   ${error_at(c[k], 0)}`);
}
