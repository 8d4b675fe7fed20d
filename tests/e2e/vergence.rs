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
        ("marker([#{ box: [0.03, -0.01, 0.02], colour: [1, 2, 3] }])", "size must be positive"),
        ("marker([#{ radius: 0.02, box: [0.03, 0.01, 0.02], colour: [1, 2, 3] }])", "one shape a part"),
        ("marker([#{ colour: [1, 2, 3] }])", "give its shape"),
        ("marker([#{ cylinder: [0.02], colour: [1, 2, 3] }])", "[radius, length]"),
        ("marker([#{ hull: [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.1, 0.1, 0.0]], colour: [1, 2, 3] }])", "flat"),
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
    // A marker of other solids: a box, a cylinder turned on its side, a hull.
    let solids = s
        .eval(
            "solids",
            "marker([#{ radius: 0.02, colour: [220, 40, 40] }, #{ box: [0.03, 0.03, 0.02], at: [0.06, 0.0, 0.0], colour: [40, 200, 40] }, #{ cylinder: [0.015, 0.03], at: [0.0, 0.05, 0.04], rpy: [1.5708, 0.0, 0.0], colour: [40, 70, 230] }, #{ hull: [[0.0, 0.0, 0.0], [0.02, 0.0, 0.0], [0.0, 0.02, 0.0], [0.0, 0.0, 0.02]], at: [-0.05, 0.0, 0.0], colour: [40, 70, 230] }]).solids",
        )
        .unwrap()
        .as_int()
        .unwrap();
    assert_eq!(solids, 3);
    // A marker of an object's collision shapes.
    let of_object = s
        .eval(
            "object",
            "let mc = cell(\"m\"); let part = mc.object(\"part\", box(0.04, 0.03, 0.02), at(0.45, 0.0, 0.0)); let ball = mc.object(\"ball\", sphere(0.02), at(0.3, 0.0, 0.0)); [marker(part, [220, 40, 40]).solids, marker(ball, [40, 200, 40]).spheres]",
        )
        .unwrap()
        .into_typed_array::<i64>()
        .unwrap();
    assert_eq!(of_object, [1, 1]);
}

/// A recorded run, as Foxglove reads it: every frame on `/vergence` (31 in 1 s at 30
/// fps) and the scene; pictures at the image rate (every third frame at 10 Hz: 11) that
/// an independent JPEG decoder reads as 640×480, and over each the estimated spheres'
/// circles on pixels of their colours (the overlay is where the marker is in the
/// picture). The Python reader counts what the Rust one does.
#[test]
fn a_recorded_run_has_the_pictures_with_the_tracked_model_over_them() {
    use std::collections::BTreeMap;
    let dir = std::env::temp_dir().join(format!("strata-vergence-rec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("run.mcap");
    let mut s = Session::new(SessionOptions {
        capture_output: true,
        paths: vec![dir.clone()],
        ..Default::default()
    });
    let src = format!(
        r#"
let cell = cell("v");
let panda = cell.robot("panda", "robots/panda_stereo.urdf");
let q = panda.config([0.0, -0.3, 0.0, -2.0, 0.0, 1.7, 0.785, 0.0, 0.0, 0.0, 0.0]);
let rel = at(0.0, 0.0, 0.595).rpy(PI, 0.0, PI / 2);
let m = marker();
m.moves(|t| at(0.45, 0.15 * cos(1.256 * t), 0.0));
let run = cell.eye_vergence(panda, m, pose_tracker(), #{{ start: q, relation: rel, duration: 1.0, record: "{}", image_rate: 10.0 }});
run.record
"#,
        path.display()
    );
    let got = s.eval("rec", &src).unwrap().into_string().unwrap();
    assert_eq!(got, path.display().to_string());
    let bytes = std::fs::read(&path).unwrap();
    let mut counts = BTreeMap::<String, usize>::new();
    let mut schemas = BTreeMap::<String, String>::new();
    let mut pictures = Vec::new();
    let mut circles = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let topic = m.channel.topic.clone();
        *counts.entry(topic.clone()).or_default() += 1;
        schemas.insert(
            topic.clone(),
            m.channel.schema.as_ref().unwrap().name.clone(),
        );
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        if topic == "/stereo/left/image" {
            assert_eq!(v["format"], "jpeg");
            assert_eq!(v["frame_id"], "panda/left_camera");
            pictures.push(base64_decode(v["data"].as_str().unwrap()));
        }
        if topic == "/stereo/left/annotations" {
            circles.push(v["circles"].as_array().unwrap().clone());
        }
    }
    assert_eq!(counts["/vergence"], 31);
    assert_eq!(counts["/joint_state"], 31);
    assert_eq!(counts["/tf"], 31);
    assert_eq!(counts["/scene/shapes"], 1);
    for side in ["left", "right"] {
        assert_eq!(counts[&format!("/stereo/{side}/image")], 11);
        assert_eq!(counts[&format!("/stereo/{side}/annotations")], 11);
        assert_eq!(counts[&format!("/stereo/{side}/calibration")], 11);
    }
    assert_eq!(schemas["/stereo/left/image"], "foxglove.CompressedImage");
    assert_eq!(
        schemas["/stereo/left/annotations"],
        "foxglove.ImageAnnotations"
    );
    assert_eq!(
        schemas["/stereo/left/calibration"],
        "foxglove.CameraCalibration"
    );
    assert_eq!(schemas["/vergence"], "strata.VergenceFrame");
    // The marker's colours, as the scene renders them (see `marker()`).
    let colours = [[220u8, 40, 40], [40, 200, 40], [40, 70, 230]];
    for (jpeg, circles) in pictures.iter().zip(&circles) {
        let mut d = zune_jpeg::JpegDecoder::new(std::io::Cursor::new(jpeg.clone()));
        let rgb = d.decode().unwrap();
        assert_eq!(d.dimensions(), Some((640, 480)));
        // Three spheres estimated, three true (white); the estimate's circles come last.
        assert_eq!(circles.len(), 6);
        for (k, c) in circles[3..].iter().enumerate() {
            let (x, y) = (
                c["position"]["x"].as_f64().unwrap(),
                c["position"]["y"].as_f64().unwrap(),
            );
            let (u, v) = ((x - 0.5).round() as usize, (y - 0.5).round() as usize);
            let p = &rgb[3 * (v * 640 + u)..][..3];
            // The pixel under the circle's centre is nearer its sphere's colour than the
            // other two's (shading darkens; chromaticity stays).
            let chroma = |c: &[u8]| {
                let s = (c[0] as f64 + c[1] as f64 + c[2] as f64).max(1.0);
                [c[0] as f64 / s, c[1] as f64 / s]
            };
            let d2 = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
            let here = chroma(p);
            let nearest = (0..3)
                .min_by(|&i, &j| {
                    d2(here, chroma(&colours[i])).total_cmp(&d2(here, chroma(&colours[j])))
                })
                .unwrap();
            assert_eq!(nearest, k, "circle {k} at ({x:.1}, {y:.1}) is on {p:?}");
            assert!(c["diameter"].as_f64().unwrap() > 30.0);
        }
    }
    // The Python reader (when installed) counts the same messages per topic.
    let probe = std::process::Command::new("python3")
        .args(["-c", "import mcap.reader, zstandard"])
        .output();
    if probe.is_ok_and(|o| o.status.success()) {
        let out = std::process::Command::new("python3")
            .arg(crate::file("tests/e2e/read_mcap.py"))
            .arg(&path)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let py: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let py_counts: BTreeMap<String, usize> =
            serde_json::from_value(py["counts"].clone()).unwrap();
        assert_eq!(py_counts, counts);
    }
    // At the frame rate, every frame's pictures (exposures fall a control period after
    // their frames' times: the image grid does not skip them).
    let every = dir.join("every.mcap");
    let src = format!(
        "cell.eye_vergence(panda, m, pose_tracker(), #{{ start: q, relation: rel, duration: 1.0, record: \"{}\", image_rate: 30.0 }}).frames",
        every.display()
    );
    assert_eq!(s.eval("every", &src).unwrap().as_int().unwrap(), 31);
    let bytes = std::fs::read(&every).unwrap();
    let left = mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter(|m| m.as_ref().unwrap().channel.topic == "/stereo/left/image")
        .count();
    assert_eq!(left, 31);
    // A run that fails half-way still leaves a whole file: its frames up to the failure.
    let broken = dir.join("broken.mcap");
    let src = format!(
        r#"
let m2 = marker();
m2.moves(|t| if t < 0.5 {{ at(0.45, 0.1, 0.0) }} else {{ 3 }});
cell.eye_vergence(panda, m2, pose_tracker(), #{{ start: q, relation: rel, duration: 1.0, record: "{}" }})
"#,
        broken.display()
    );
    let e = s.eval("broken", &src).unwrap_err().to_string();
    assert!(e.contains("must return a pose"), "{e}");
    let bytes = std::fs::read(&broken).unwrap();
    let mut frames = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        if m.unwrap().channel.topic == "/vergence" {
            frames += 1;
        }
    }
    // Frames at 0, 1/30, ..., up to the tick before 0.5 s.
    assert_eq!(frames, 15);
    let _ = std::fs::remove_dir_all(&dir);
}

/// RFC 4648 base64, the reader's own.
fn base64_decode(s: &str) -> Vec<u8> {
    let value = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("not base64: {c}"),
    };
    let mut out = Vec::new();
    for chunk in s.as_bytes().chunks(4) {
        let n = chunk.iter().filter(|&&c| c != b'=').count();
        let mut acc = 0u32;
        for (i, &c) in chunk.iter().enumerate() {
            let v = if c == b'=' { 0 } else { value(c) as u32 };
            acc |= v << (18 - 6 * i);
        }
        out.extend_from_slice(&acc.to_be_bytes()[1..n]);
    }
    out
}
