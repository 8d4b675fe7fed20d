// relocalisation.rhai — relocalising a mobile manipulator before it works, as in
// "Performing manufacturing tasks with a mobile manipulator": the Tiago-like robot stops
// in front of the part, its camera measures the part relative to the robot, and the rest
// of the task is planned again from where the robot really is.
//
//   cargo run --release -- run scripts/relocalisation.rhai

let cell = cell("relocalisation");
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
let faults = #{ base_error: [0.06, -0.05, 0.04], camera_noise_px: 0.5, latency: 0.03, camera_rate: 30.0, seed: 1 };

// Where the first approach starts the camera sees the part's tags: held still there for
// 3 s (90 images), the robot measures where its base really is.
let at = plan.segments[0].end;
let measured = cell.relocalise(plan, sim(faults), #{ at: at, duration: 3.0 });
print(measured);
// `relocalise`: each run first measures so on its own simulator, then runs the task
// planned again on the cell as measured (from the same odometry readings); in
// `strata sweep`, every draw does.
let relocalise = #{ problem: problem, at: at, duration: 3.0, seed: 1 };
let open_loop = cell.execute(plan, rules(#{ servo: false }), sim(faults));
let relocalised = cell.execute(plan, rules(#{ servo: false }), sim(faults), #{ relocalise: relocalise });
let both = cell.execute(plan, rules(), sim(faults), #{ relocalise: relocalise });
print("hole          open loop   relocalised, open loop   relocalised and servoed");
let a = open_loop.final_errors();
let b = relocalised.final_errors();
let c = both.final_errors();
for k in 0..a.len() {
    print(`${a[k].handle}   ${fmt(a[k].position * 1000.0, 2)} mm    ${fmt(b[k].position * 1000.0, 2)} mm                  ${fmt(c[k].position * 1000.0, 2)} mm`);
}
