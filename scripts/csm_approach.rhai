// csm_approach.rhai — a Puma 560 finger approaches a ball with camera-space manipulation,
// as in "Vision-Based Stratified Robotic Manipulation":
// three cameras whose pose and lens the engine never learns, six view parameters per
// camera fitted to images of the arm's cues, the ball found from its own cues, and the
// fingertip servoed in camera space along the line to the contact, stopping at 4, 2, 1,
// 0.3 and 0 inch from it to image itself and refit. The arm's links are a few mm off
// their nominal lengths and its encoders a few mrad off: open loop on the nominal
// kinematics the fingertip misses by about a centimetre, in camera space it does not.
//
//   cargo run --release -- run scripts/csm_approach.rhai

let cell = cell("csm_approach");
let radius = 0.08;
let ball = cell.object("ball", sphere(radius), at(0.0, 0.0, 0.3));
let puma = cell.robot("p1", "robots/puma560.urdf", #{ base: at(0.7, 0.0, 0.0).rpy(0.0, 0.0, PI) });

// Cues on the wrist that carries the fingertip, where the work is: unique ones (a
// detector tells them apart) and dots (non-unique: labelled by where the first estimate
// predicts them), each on the face of the link and seen only from within 80° of its
// normal. Cues on other links would fit their own links' errors, not the fingertip's.
for k in 0..4 {
    let a = k * PI / 2;
    puma.cue(`wrist${k}`, "link6", [0.03 * cos(a), 0.03 * sin(a), 0.038 + 0.005 * k], #{ normal: [cos(a), sin(a), 0.0] });
}
for k in 0..8 {
    let a = k * PI / 4 + PI / 8;
    puma.cue(`dot${k}`, "link6", [0.03 * cos(a), 0.03 * sin(a), 0.046 + 0.006 * (k % 2)], #{ unique: false, normal: [cos(a), sin(a), 0.0] });
}
// Cues on the ball, facing out from its centre.
for el in [-0.5, 0.0, 0.5] {
    for j in 0..4 {
        let az = j * PI / 2 + el;
        let d = [cos(el) * cos(az), cos(el) * sin(az), sin(el)];
        ball.cue(`ball_${el}_${j}`, [d[0] * radius, d[1] * radius, d[2] * radius], #{ normal: d });
    }
}
// Three cameras (f = 25 mm): two on the walls about 3 m away and 100° apart, one on the
// ceiling. Their poses and lens are the simulator's; the engine knows the image size.
let lens = #{ width: 1280, height: 1024, fx: 2500.0 };
cell.csm_camera("wall_a", lens + #{ distance: 3.0, pose: at(1.9605, -2.3364, 1.1).rpy(-1.827313, 0.0, 0.698132) });
cell.csm_camera("wall_b", lens + #{ distance: 3.0, pose: at(1.9605, 2.3364, 1.1).rpy(-1.827313, 0.0, 2.443461) });
cell.csm_camera("ceiling", lens + #{ distance: 1.5, pose: at(0.3, 0.0, 1.8).rpy(-2.944197, 0.0, PI / 2) });

// The finger: an 8 cm fingertip of 1 cm radius on the wrist, its contact on the ball
// facing the arm, 0.3 rad above the equator, approached horizontally.
let hand = cell.hand("ball", #{ radius: radius, tip_radius: 0.01, fingers: [
    #{ robot: "p1", link: "flange", point: [0.0, 0.0, 0.08], home: [cos(0.3), 0.0, sin(0.3)], approach: [-1.0, 0.0, 0.0] },
] });
let q0 = hand.grasp(cell.default_config());

// Kinematic errors drawn per seed: links 2 to 6 off by up to 3 mm along each axis, the
// encoders off by up to 2 mrad; 0.3 px of pixel noise.
fn draw(seed) {
    let s = seed * 7919 + 17;
    let next = || { s = (s * 1103515245 + 12345) % 2147483648; s / 2147483648.0 * 2.0 - 1.0 };
    let origin = #{};
    let offsets = #{};
    for j in 2..7 {
        origin[`p1/joint${j}`] = at(0.003 * next.call(), 0.003 * next.call(), 0.003 * next.call());
    }
    for j in 1..7 {
        offsets[`p1/joint${j}`] = 0.002 * next.call();
    }
    #{ origin_errors: origin, joint_offsets: offsets, camera_noise_px: 0.3, rate: 200.0, seed: seed }
}

let exact = cell.csm_approach(hand, "p1", q0, sim(#{ rate: 200.0 }), #{});
print(`exact kinematics: ${exact}`);
print("stop (in)   gap (mm)   error (mm)");
for s in exact.stops {
    print(`${fmt(s.gap / 0.0254, 1)}         ${fmt(s.true_gap * 1000.0, 3)}     ${fmt(s.error * 1000.0, 3)}`);
}
print("seed   open loop (mm)   camera space (mm)");
let open_errors = [];
let csm_errors = [];
let seeds = 10;
for seed in 1..(seeds + 1) {
    let faults = sim(draw(seed));
    let open = cell.csm_approach(hand, "p1", q0, faults, #{ csm: false });
    let csm = cell.csm_approach(hand, "p1", q0, faults, #{ seed: seed });
    open_errors.push(open.error);
    csm_errors.push(csm.error);
    print(`${seed}      ${fmt(open.error * 1000.0, 2)}            ${fmt(csm.error * 1000.0, 3)}`);
}
let mean = |v| { let s = 0.0; for x in v { s += x; } s / v.len() };
let worst = |v| { let m = 0.0; for x in v { if x > m { m = x; } } m };
print(`mean   ${fmt(mean.call(open_errors) * 1000.0, 2)}            ${fmt(mean.call(csm_errors) * 1000.0, 3)}`);
print(`worst  ${fmt(worst.call(open_errors) * 1000.0, 2)}            ${fmt(worst.call(csm_errors) * 1000.0, 3)}`);
