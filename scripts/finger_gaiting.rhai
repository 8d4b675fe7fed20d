// finger_gaiting.rhai — four Puma 560 arms as fingers turn a ball by 7.308 rad about
// (0.287, 0, −0.958), as in "Vision-Based Stratified Robotic Manipulation": a gait of 63
// cycles, each rolling the ball 0.116 rad with every finger down and then relocating the
// four fingers one at a time (252 finger switches).
// Open loop, the arms' calibration errors and the slip at each switch pile up; planned
// again each cycle from the ball's pose measured by three cameras, they do not: whether
// the cameras are calibrated and see tags, or are known only by their view parameters
// and see cues (camera-space manipulation).
//
//   cargo run --release -- run scripts/finger_gaiting.rhai

let cell = cell("finger_gaiting");
let radius = 0.08;
let centre = [0.0, 0.0, 0.3];
let ball = cell.object("ball", sphere(radius), at(centre[0], centre[1], centre[2]));
// Each finger's contact: four directions around the ball, two above its equator and two
// below, far from the rotation's axis. Each arm stands 0.55 m out along its finger's
// azimuth, facing the ball.
let homes = [[0.0, 0.3], [PI / 2, -0.3], [PI, 0.3], [3 * PI / 2, -0.3]];
let fingers = [];
for k in 0..4 {
    let az = homes[k][0];
    let el = homes[k][1];
    let name = `p${k + 1}`;
    let arm = cell.robot(name, "robots/puma560.urdf", #{ base: at(0.55 * cos(az), 0.55 * sin(az), 0.0).rpy(0.0, 0.0, az + PI) });
    // Cues on its wrist, on the faces, for camera-space manipulation.
    for j in 0..4 {
        let a = j * PI / 2;
        arm.cue(`${name}_wrist${j}`, "link6", [0.03 * cos(a), 0.03 * sin(a), 0.038 + 0.005 * j], #{ normal: [cos(a), sin(a), 0.0] });
    }
    fingers.push(#{ robot: name, link: "flange", home: [cos(el) * cos(az), cos(el) * sin(az), sin(el)], approach: [-cos(az), -sin(az), 0.0] });
}
// Tags on the ball, each facing out from its centre; three cameras (f = 25 mm): two on
// the walls about 3 m away and 100° apart, one on the ceiling.
let id = 20;
for el in [-0.9, 0.0, 0.9] {
    for j in 0..6 {
        let az = j * PI / 3 + el;
        let d = [cos(el) * cos(az), cos(el) * sin(az), sin(el)];
        ball.tag(id, 0.04, at(d[0] * radius, d[1] * radius, d[2] * radius).rpy(0.0, PI / 2 - el, az));
        id += 1;
    }
}
let lens = #{ fx: 2500.0, width: 1280, height: 1024 };
let walls = [["wall_a", at(1.9605, -2.3364, 1.1).rpy(-1.827313, 0.0, 0.698132), 3.1], ["wall_b", at(1.9605, 2.3364, 1.1).rpy(-1.827313, 0.0, 2.443461), 3.1], ["ceiling", at(0.3, 0.0, 1.8).rpy(-2.944197, 0.0, PI / 2), 1.5]];
for w in walls {
    cell.camera(w[0], w[1], lens);
    // The same camera as camera-space manipulation sees it: its image size and rough
    // distance; the pose and lens are the simulator's.
    cell.csm_camera(`csm_${w[0]}`, lens + #{ pose: w[1], distance: w[2] });
}
// Cues on the ball, between its tags.
for el in [-0.6, -0.3, 0.3, 0.6] {
    for j in 0..6 {
        let az = j * PI / 3 + el + 0.5;
        let d = [cos(el) * cos(az), cos(el) * sin(az), sin(el)];
        ball.cue(`ball_${el}_${j}`, [d[0] * radius, d[1] * radius, d[2] * radius], #{ normal: d });
    }
}

let hand = cell.hand("ball", #{ radius: radius, fingers: fingers });
let q0 = hand.grasp(cell.default_config());

// Decoupled and controllable only by mixing strata: rolling alone moves the 3 angles of
// the ball, each finger's swing its 2 contact coordinates.
let axis = [0.287, 0.0, -0.958];
let report = hand.check(axis);
print(`decoupled: ${report.coupled.len() == 0}, rank ${report.stacked} of ${report.dim}, controllable: ${report.controllable}`);

let task = #{ axis: axis, angle: 7.308, step: 0.116 };
let gait = hand.gait(task);
print(gait);

// Faults drawn per seed: every arm's links 1 mm off in length (joints 3 and 4 moved along
// the link), encoders off by up to 1 mrad, the ball slipping 0.5° at every switch, and
// 0.5 px of corner noise.
fn draw(seed) {
    let s = seed * 7919 + 13;
    let next = || { s = (s * 1103515245 + 12345) % 2147483648; s / 2147483648.0 * 2.0 - 1.0 };
    let origin = #{};
    let offsets = #{};
    for k in 1..5 {
        origin[`p${k}/joint3`] = at(0.001 * next.call(), 0.0, 0.0);
        origin[`p${k}/joint4`] = at(0.0, 0.0, 0.001 * next.call());
        for j in 1..7 {
            offsets[`p${k}/joint${j}`] = 0.001 * next.call();
        }
    }
    #{ origin_errors: origin, joint_offsets: offsets, contact_slip: 0.5 * PI / 180.0, camera_noise_px: 0.5, occlusion: false, rate: 100.0, seed: seed }
}
let speeds = #{ turn_rate: 1.0, swing_rate: 2.0, lift_rate: 0.05 };
let exact = cell.gaiting(hand, q0, sim(#{ rate: 100.0 }), task + speeds);
print(`exact kinematics, no slip: ${exact}`);
// The angle accumulated tick by tick goes on past π where acos((tr R − 1)/2) folds back.
for h in exact.history {
    if h.time > 0.0 && (h.angle % 1.15) < 0.116 {
        print(`  at ${fmt(h.time, 1)} s: turned ${fmt(h.angle, 4)} rad, acos of the trace ${fmt(h.folded, 4)} rad`);
    }
}
print("seed   open loop (°)   replanned: tags (°)   camera space (°)");
let open_errors = [];
let replanned_errors = [];
let csm_errors = [];
let seeds = 10;
let last_runs = [];
for seed in 1..(seeds + 1) {
    let faults = sim(draw(seed));
    let open = cell.gaiting(hand, q0, faults, task + speeds);
    let replanned = cell.gaiting(hand, q0, faults, task + speeds + #{ replan: true });
    let csm = cell.gaiting(hand, q0, faults, task + speeds + #{ replan: true, camera_space: true });
    open_errors.push(open.error);
    replanned_errors.push(replanned.error);
    csm_errors.push(csm.error);
    print(`${seed}      ${fmt(open.error * 180.0 / PI, 2)}            ${fmt(replanned.error * 180.0 / PI, 2)}                 ${fmt(csm.error * 180.0 / PI, 2)}`);
    if seed == 1 {
        last_runs = [open, replanned, csm];
    }
}
let mean = |v| { let s = 0.0; for x in v { s += x; } s / v.len() };
print(`mean   ${fmt(mean.call(open_errors) * 180.0 / PI, 2)}            ${fmt(mean.call(replanned_errors) * 180.0 / PI, 2)}                 ${fmt(mean.call(csm_errors) * 180.0 / PI, 2)}`);
// Over the motion (seed 1): the ball's orientation and position errors every 9 cycles.
print("cycle   orientation error (°): open  tags  camera space   position error (mm): open  tags  camera space");
for c in [9, 18, 27, 36, 45, 54, 63] {
    let h = last_runs.map(|r| r.history[c]);
    print(`${c}      ${fmt(h[0].orientation_error * 180.0 / PI, 2)}  ${fmt(h[1].orientation_error * 180.0 / PI, 2)}  ${fmt(h[2].orientation_error * 180.0 / PI, 2)}      ${fmt(h[0].position_error * 1000.0, 2)}  ${fmt(h[1].position_error * 1000.0, 2)}  ${fmt(h[2].position_error * 1000.0, 2)}`);
}
