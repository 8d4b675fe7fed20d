// eye_vergence.rhai — the frequency-response experiment of "6-dof Eye-Vergence Visual
// Servoing by 1-step GA Pose Tracking", on the simulator: a 7-DoF arm (the Panda, the
// paper's PA-10 stand-in) carries a stereo head on its hand, each camera on its own pan
// joint, both on a common tilt. A marker of three coloured spheres moves sideways as
// 150 cos(ωt) mm under it; the 1-step GA tracks its pose in the rendered images (640×480,
// shaded, over a cluttered table, with pixel noise), the hand follows the estimate at a
// fixed relation (545 mm from the cameras, looking down), and with eye-vergence the
// cameras' joints keep the target centred in both images faster than the arm can.
// For ω = 0.314, 0.628, 1.256 rad/s, 60 s each, with the eyes verging and fixed: the gain
// and delay of the end effector and of the gazing point, and the tracker's errors.
//
//   cargo run --release -- run scripts/eye_vergence.rhai

let cell = cell("eye_vergence");
let panda = cell.robot("panda", "robots/panda_stereo.urdf");
// Arm bent over the table (the posture its seventh degree of freedom is kept near), the
// camera joints at zero, the fingers closed.
let posture = panda.config([0.0, -0.3, 0.0, -2.0, 0.0, 1.7, 0.785, 0.0, 0.0, 0.0, 0.0]);
// The marker 595 mm along the hand's z (545 mm from the cameras), level, its x across
// the hand: the hand looks straight down at it.
let relation = at(0.0, 0.0, 0.595).rpy(PI, 0.0, PI / 2);
let tracker = pose_tracker(#{ population: 100, elites: 6, genes: "real", seed: 1 });

let results = [];
print("  ω (rad/s)  eyes      end effector        gazing point        tracker");
print("                       gain (dB) delay (s)  gain (dB) delay (s)  RMS (mm) RMS (°) worst (mm)");
for w in [0.314, 0.628, 1.256] {
    for vergence in [true, false] {
        let target = marker();
        target.moves(|t| at(0.45, 0.15 * cos(w * t), 0.0));
        let run = cell.eye_vergence(panda, target, tracker, #{
            vergence: vergence, start: posture, relation: relation, duration: 60.0,
        });
        let r = run.report(w);
        r.omega = w;
        r.vergence = vergence;
        results.push(r);
        let eyes = if vergence { "verging" } else { "fixed  " };
        print(`  ${fmt(w, 3)}      ${eyes}   ${fmt(r.hand_gain_db, 2)}    ${fmt(r.hand_delay, 3)}     ${fmt(r.gaze_gain_db, 2)}    ${fmt(r.gaze_delay, 3)}      ${fmt(r.position_rms * 1000.0, 1)}    ${fmt(r.orientation_rms * 180.0 / PI, 1)}    ${fmt(r.worst * 1000.0, 1)}`);
    }
}
