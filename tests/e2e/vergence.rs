//! The eye-vergence experiment of `scripts/eye_vergence.rhai`, run as a user runs it: the
//! paper's finding (the gazing point of the verging eyes tracks the target with a gain
//! closer to 1 and less delay than the end effector, and than the fixed cameras'), and
//! lock held over all 60 s at every ω; and the script API's bad input refused.

use strata_dsl::{Session, SessionOptions};

fn session() -> Session {
    Session::new(SessionOptions {
        capture_output: true,
        ..Default::default()
    })
}

/// The six runs (ω = 0.314, 0.628, 1.256 rad/s; eyes verging, then fixed), 60 s each.
/// Lock: the tracker's position error never above 60 mm (three radii of the big sphere)
/// after the first 5 s; measured at most 40 mm.
#[test]
fn the_gazing_point_of_verging_eyes_leads_the_hand_and_fixed_cameras() {
    let mut s = session();
    let _ = s
        .run_file(&crate::file("scripts/eye_vergence.rhai"))
        .unwrap_or_else(|d| panic!("{}", d.render("")));
    let get = |s: &mut Session, k: usize, key: &str| {
        s.eval("r", &format!("results[{k}].{key}"))
            .unwrap()
            .as_float()
            .unwrap()
    };
    assert_eq!(s.eval("n", "results.len()").unwrap().as_int().unwrap(), 6);
    for (i, omega) in [0.314, 0.628, 1.256].iter().enumerate() {
        let (v, f) = (2 * i, 2 * i + 1);
        assert_eq!(get(&mut s, v, "omega"), *omega);
        for k in [v, f] {
            let worst = get(&mut s, k, "worst");
            assert!(worst < 0.060, "ω {omega}, run {k}: worst {worst}");
            assert!((get(&mut s, k, "amplitude") - 0.150).abs() < 1e-6);
        }
        let gaze = (get(&mut s, v, "gaze_gain_db"), get(&mut s, v, "gaze_delay"));
        let hand = (get(&mut s, v, "hand_gain_db"), get(&mut s, v, "hand_delay"));
        let fixed = (get(&mut s, f, "gaze_gain_db"), get(&mut s, f, "gaze_delay"));
        // Verging: the gazing point within 0.2 dB and 0.1 s of the target; the hand lags
        // several times longer.
        assert!(
            gaze.0.abs() < 0.2 && gaze.1 > 0.0 && gaze.1 < 0.1,
            "ω {omega}: {gaze:?}"
        );
        // Gains: at ω = 0.314 all track (within 0.1 dB, a tie allowed); above it the
        // gazing point is strictly closer to unity. Delays: strictly, at every ω.
        let slack = if *omega < 0.5 { 0.1 } else { 0.0 };
        assert!(
            gaze.0.abs() <= hand.0.abs() + slack && gaze.1 < 0.5 * hand.1,
            "ω {omega}: {gaze:?} {hand:?}"
        );
        assert!(
            gaze.0.abs() <= fixed.0.abs() + slack && gaze.1 < 0.5 * fixed.1,
            "ω {omega}: {gaze:?} {fixed:?}"
        );
        // Fixed cameras: the gazing point is the hand's.
        let fixed_hand = (get(&mut s, f, "hand_gain_db"), get(&mut s, f, "hand_delay"));
        assert!((fixed.0 - fixed_hand.0).abs() < 0.05 && (fixed.1 - fixed_hand.1).abs() < 0.01);
    }
}

/// Bad input is refused with the option named, and a path that does not return a pose
/// stops the run with a message saying so.
#[test]
fn bad_experiments_are_refused_by_name() {
    let mut s = session();
    let setup = r#"
let cell = cell("v");
let panda = cell.robot("panda", "robots/panda_stereo.urdf");
let q = panda.config([0.0, -0.3, 0.0, -2.0, 0.0, 1.7, 0.785, 0.0, 0.0, 0.0, 0.0]);
let rel = at(0.0, 0.0, 0.595).rpy(PI, 0.0, PI / 2);
let m = marker();
"#;
    let _ = s.eval("setup", setup).unwrap();
    for (src, says) in [
        ("pose_tracker(#{ population: 2 })", "population"),
        ("pose_tracker(#{ genes: \"gray\" })", "genes"),
        ("pose_tracker(#{ nope: 1 })", "nope"),
        ("marker([#{ radius: -1.0, colour: [1, 2, 3] }])", "radius"),
        ("marker([#{ radius: 0.02, colour: [1, 2] }])", "colour"),
        ("cell.eye_vergence(panda, m, pose_tracker(), #{ start: q, relation: rel, duration: 1.0 })", "does not move"),
        ("m.moves(|t| 3); cell.eye_vergence(panda, m, pose_tracker(), #{ start: q, relation: rel, duration: 1.0 })", "must return a pose"),
        ("m.moves(|t| at(0.45, 0.0, 0.0)); cell.eye_vergence(panda, m, pose_tracker(), #{ start: q, relation: rel, fps: 0.0 })", "fps"),
    ] {
        let e = s.eval("bad", src).unwrap_err().to_string();
        assert!(e.contains(says), "{src}: {e}");
    }
    let frames = s
        .eval("ok", "m.moves(|t| at(0.45, 0.1, 0.0)); cell.eye_vergence(panda, m, pose_tracker(), #{ start: q, relation: rel, duration: 1.0 }).frames")
        .unwrap()
        .as_int()
        .unwrap();
    assert_eq!(frames, 31);
}
