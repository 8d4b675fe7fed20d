// pick_and_place_csm.rhai — the pick-and-place of `pick_and_place.rhai`, its UR5's links a
// few millimetres off their nominal lengths and its encoders a few mrad off, the box
// slipping in the gripper as it closes; executed three ways under the same faults:
// open loop, servoed by calibrated pinhole cameras that see tags, and servoed in camera
// space by three cameras the engine knows only by their image size, whose view
// parameters it fits during the run to images of cues on the gripper (camera-space
// manipulation, as in "Vision-Based Stratified Robotic Manipulation").
//
//   cargo run --release -- run scripts/pick_and_place_csm.rhai

let cell = cell("pick and place in camera space");
let ur5 = cell.robot("ur5", "robots/ur5_gripper.urdf");
let table = cell.obstacle("table", box(0.6, 1.0, 0.04), at(0.45, 0.0, -0.02));
cell.obstacle("wall", box(0.2, 0.04, 0.2), at(0.45, 0.0, 0.1));
let cube = cell.object("box", box(0.05, 0.05, 0.05), at(0.45, -0.25, 0.0251));
let gripper = ur5.gripper("gripper", "wrist_3_link", at(0.0, 0.1373, 0.0).rpy(PI, 0.0, PI / 2), #{ clearance: 0.03 });
let handle = cube.handle("handle", identity().rpy(0.0, PI / 2, 0.0), #{ clearance: 0.025, approach: [1.0, 0.0, 0.0] });
cube.contact("surface", [[-0.025, -0.025, -0.025], [-0.025, 0.025, -0.025], [0.025, 0.025, -0.025], [0.025, -0.025, -0.025]]);
table.contact("top", [[-0.3, -0.5, 0.02], [0.3, -0.5, 0.02], [0.3, 0.5, 0.02], [-0.3, 0.5, 0.02]]);

// Cues: on the gripper body's faces (0.08 × 0.04 × 0.06 m, its frame's y from 0 to 0.04),
// on the box's faces, and on the table around both places; each seen from within 80° of
// its face's normal.
for sx in [-1.0, 1.0] {
    for sy in [0.01, 0.03] {
        ur5.cue(`grip_z${sx}_${sy}`, "gripper_base_link", [0.03 * sx, sy, 0.03], #{ normal: [0.0, 0.0, 1.0] });
        ur5.cue(`grip_mz${sx}_${sy}`, "gripper_base_link", [0.03 * sx, sy, -0.03], #{ normal: [0.0, 0.0, -1.0] });
    }
    ur5.cue(`grip_x${sx}_a`, "gripper_base_link", [0.04 * sx, 0.02, 0.015], #{ normal: [sx, 0.0, 0.0] });
    ur5.cue(`grip_x${sx}_b`, "gripper_base_link", [0.04 * sx, 0.03, -0.015], #{ normal: [sx, 0.0, 0.0] });
}
let h = 0.025;
for f in [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]] {
    // Two cues per face, off its centre along another axis.
    let u = if f[2] != 0.0 { [1.0, 0.0, 0.0] } else { [0.0, 0.0, 1.0] };
    for s in [-0.012, 0.012] {
        cube.cue(`box_${f}_${s}`, [h * f[0] + s * u[0], h * f[1] + s * u[1], h * f[2] + s * u[2]], #{ normal: f });
    }
}
for y in [-0.25, 0.25] {
    for c in [[-0.08, -0.06], [0.08, -0.06], [-0.08, 0.06], [0.08, 0.06]] {
        table.cue(`table_${y}_${c}`, [c[0], y + c[1], 0.02], #{ normal: [0.0, 0.0, 1.0] });
    }
}

// A camera's frame at `eye` looking at `target` (z forward, x right, y down).
fn look(eye, target) {
    let z = [target[0] - eye[0], target[1] - eye[1], target[2] - eye[2]];
    let n = (z[0] * z[0] + z[1] * z[1] + z[2] * z[2]) ** 0.5;
    z = [z[0] / n, z[1] / n, z[2] / n];
    let x = [z[1], -z[0], 0.0];
    let m = (x[0] * x[0] + x[1] * x[1]) ** 0.5;
    x = [x[0] / m, x[1] / m, 0.0];
    let y = [z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]];
    // The rotation [x y z] (columns) as a quaternion (w largest branch: no camera here
    // is turned by π).
    let w = (1.0 + x[0] + y[1] + z[2]) ** 0.5 / 2.0;
    at(eye[0], eye[1], eye[2]).quat(w, (y[2] - z[1]) / (4.0 * w), (z[0] - x[2]) / (4.0 * w), (x[1] - y[0]) / (4.0 * w))
}
let work = [0.45, 0.0, 0.05];
for c in [["csm_a", [1.3, -0.9, 0.9]], ["csm_b", [1.3, 0.9, 0.9]], ["csm_c", [-0.3, -0.6, 1.0]]] {
    let e = c[1];
    let d = ((e[0] - work[0]) ** 2 + (e[1] - work[1]) ** 2 + (e[2] - work[2]) ** 2) ** 0.5;
    cell.csm_camera(c[0], #{ width: 1280, height: 1024, distance: d, pose: look(e, work), fx: 1500.0 });
}

// The calibrated pinhole cameras and tags of the box flip: overhead and on the wrist.
cell.camera("overhead", at(0.45, 0.0, 0.9).rpy(PI, 0.0, -PI / 2), #{ fx: 2000.0, width: 1920, height: 1440 });
ur5.camera("wrist", "wrist_3_link", at(0.0, 0.07, 0.09).rpy(-2.1763, 0.0, 0.0), #{ fx: 300.0, width: 1280, height: 960 });
let s = 0.04;
cube.tag(1, s, at(0.0, 0.0, h));
cube.tag(3, s, at(0.0, -h, 0.0).rpy(PI / 2, 0.0, 0.0));
cube.tag(4, s, at(0.0, h, 0.0).rpy(-PI / 2, 0.0, 0.0));
cube.tag(5, s, at(h, 0.0, 0.0).rpy(0.0, PI / 2, 0.0));
cube.tag(6, s, at(-h, 0.0, 0.0).rpy(0.0, -PI / 2, 0.0));
table.tag(10, 0.08, at(0.15, -0.35, 0.02));
table.tag(12, 0.08, at(0.15, 0.35, 0.02));
ur5.tag(20, "wrist_3_link", 0.05, at(0.0, 0.09, 0.0).rpy(PI / 2, 0.0, 0.0));
ur5.tag(21, "wrist_3_link", 0.05, at(0.0, 0.09, -0.045).rpy(PI, 0.0, 0.0));

let graph = cell.graph();
let home = [0.0, -PI / 2, PI / 2, -PI / 2, -PI / 2, 0.0];
let start = cell.config(#{ ur5: home, box: at(0.45, -0.25, 0.0251) });
let goal = cell.config(#{ ur5: home, box: at(0.45, 0.25, 0.0251) });
let plan = cell.problem(graph, start, goal).solve(#{ seed: 1, timeout: 10.0 });
print(plan);

// The arm's shoulder, elbow and first wrist links 3 mm off, two encoders 2 mrad off, the
// box slipping 1 cm and 0.1 rad as the gripper closes; 0.3 px of pixel noise.
let faults = #{
    origin_errors: #{ "ur5/shoulder_lift_joint": at(0.003, -0.002, 0.002), "ur5/elbow_joint": at(-0.002, 0.003, 0.0), "ur5/wrist_1_joint": at(0.0, 0.002, -0.003) },
    joint_offsets: #{ "ur5/shoulder_lift_joint": 0.002, "ur5/elbow_joint": -0.002 },
    slip: [0.0, 0.01, 0.0, 0.0, 0.0, 0.1], camera_noise_px: 0.3, latency: 0.03, occlusion: true, seed: 1,
};
// Servoed segments end once the measured error is below 1 mm (open loop, by time).
let ways = [
    #{ name: "open loop   ", rules: rules(#{ servo: false }) },
    #{ name: "pinhole     ", rules: rules() },
    #{ name: "camera space", rules: rules(#{ camera_space: true }) },
];
let goal = cube.pose(plan.at(plan.duration));
// The approach's own error is the gripper off the handle at the grasp less the slip
// (1 cm): see it without the slip below.
print("run            box off its goal     put down: box off its plan");
let box_errors = [];
for w in ways {
    let run = cell.execute(plan, w.rules, sim(faults), #{ threshold: 1e-3 });
    let p = cube.pose(run.final_q);
    let e = run.final_errors();
    box_errors.push(p.distance(goal));
    print(`${w.name}   ${fmt(p.distance(goal) * 1000.0, 2)} mm ${fmt(p.angle(goal), 3)} rad   ${fmt(e[2].object_position * 1000.0, 2)} mm (${run.status})`);
}
// Without the slip, the approach: the gripper off the handle as it closes.
let still = faults + #{ slip: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0] };
print("run            grasp: gripper off the handle");
let grasp_errors = [];
for w in ways {
    let g = cell.execute(plan, w.rules, sim(still), #{ threshold: 1e-3 }).final_errors()[0];
    grasp_errors.push(g.position);
    print(`${w.name}   ${fmt(g.position * 1000.0, 2)} mm ${fmt(g.angle, 4)} rad`);
}
