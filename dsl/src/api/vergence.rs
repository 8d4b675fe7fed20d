//! Pose tracking and eye-vergence from a script: a marker of coloured spheres and how it
//! moves, the 1-step GA pose tracker's settings, and the servoing experiment of a hand
//! with a stereo head on the simulator.

use super::cell::{CellRef, ObjectRef, RobotRef};
use super::exec::{record_files, recording_paths};
use super::plan::{check_keys, opt_num};
use super::values::{vec3, Config, Pose};
use super::{numbers, script_error, whole, Fallible};
use crate::docs::Registry;
use rhai::{Array, Dynamic, FnPtr, Map, NativeCallContext};
use std::rc::Rc;
use strata_core::bounds::{Range, SEED};
use strata_core::exec::vergence::{
    servo_recorded, Marker, VergenceOptions, VergenceRecordOptions, VergenceRecording,
    VergenceReport, VergenceRun,
};
use strata_core::vision::ga::{Encoding, TrackerOptions};
use strata_core::vision::tracking::{MarkerSolid, MarkerSphere};

/// A marker and, once given, how it moves.
#[derive(Clone)]
pub struct MarkerRef {
    marker: Rc<Marker>,
    path: Option<FnPtr>,
}

/// The tracker's settings.
#[derive(Clone)]
pub struct TrackerRef(TrackerOptions);

/// An experiment's frames.
#[derive(Clone)]
pub struct VergenceRunRef {
    run: Rc<VergenceRun>,
    /// The MCAP and Rerun recordings written, if any.
    record: Option<String>,
    rerun: Option<String>,
}

fn colour(d: &Dynamic, what: &str) -> Fallible<[u8; 3]> {
    let a = d
        .read_lock::<Array>()
        .ok_or_else(|| script_error(format!("{what}: expected [r, g, b]")))?;
    let v = numbers(&a, what)?;
    if v.len() != 3 || v.iter().any(|c| !(0.0..=255.0).contains(c)) {
        return Err(script_error(format!(
            "{what}: expected [r, g, b] of 0 to 255, got {v:?}"
        )));
    }
    Ok([v[0] as u8, v[1] as u8, v[2] as u8])
}

fn marker_of(parts: &Array) -> Fallible<MarkerRef> {
    let mut m = Marker {
        spheres: Vec::new(),
        solids: Vec::new(),
        colours: Vec::new(),
    };
    for (k, d) in parts.iter().enumerate() {
        let what = format!("marker: part {k}");
        let s = d.read_lock::<Map>().ok_or_else(|| {
            script_error(format!(
                "{what}: expected #{{ at, radius, colour }} (or `box`, `cylinder`, `hull` for `radius`)"
            ))
        })?;
        check_keys(
            &s,
            "marker part",
            &["at", "rpy", "radius", "box", "cylinder", "hull", "colour"],
        )?;
        let triple = |key: &str| -> Fallible<Option<nalgebra::Vector3<f64>>> {
            match s.get(key) {
                Some(a) => {
                    let arr = a.read_lock::<Array>().ok_or_else(|| {
                        script_error(format!("{what} `{key}`: expected [x, y, z]"))
                    })?;
                    Ok(Some(vec3(&arr, &format!("{what} `{key}`"))?))
                }
                None => Ok(None),
            }
        };
        let at = triple("at")?.unwrap_or_else(nalgebra::Vector3::zeros);
        let rpy = triple("rpy")?.unwrap_or_else(nalgebra::Vector3::zeros);
        let pose = nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::from(at),
            nalgebra::UnitQuaternion::from_euler_angles(rpy.x, rpy.y, rpy.z),
        );
        let c = colour(
            s.get("colour")
                .ok_or_else(|| script_error(format!("{what}: `colour` is missing")))?,
            &format!("{what} `colour`"),
        )?;
        let index = m.colours.iter().position(|x| *x == c).unwrap_or_else(|| {
            m.colours.push(c);
            m.colours.len() - 1
        });
        let shapes = ["radius", "box", "cylinder", "hull"];
        let given: Vec<&str> = shapes
            .iter()
            .copied()
            .filter(|k| s.contains_key(*k))
            .collect();
        let solid = |r: strata_core::Result<MarkerSolid>| {
            r.map_err(|e| script_error(format!("{what}: {e}")))
        };
        match given.as_slice() {
            ["radius"] => {
                let radius = super::number(&s["radius"], &format!("{what} `radius`"))?;
                m.spheres.push(MarkerSphere {
                    centre: at,
                    radius,
                    colour: index,
                });
            }
            ["box"] => {
                let size = triple("box")?.unwrap_or_default();
                m.solids.push(solid(MarkerSolid::cuboid(
                    [size.x, size.y, size.z],
                    &pose,
                    index,
                ))?);
            }
            ["cylinder"] => {
                let a = s["cylinder"].read_lock::<Array>().ok_or_else(|| {
                    script_error(format!("{what} `cylinder`: expected [radius, length]"))
                })?;
                let v = numbers(&a, &format!("{what} `cylinder`"))?;
                let [radius, length] = v[..] else {
                    return Err(script_error(format!(
                        "{what} `cylinder`: expected [radius, length], got {v:?}"
                    )));
                };
                m.solids
                    .push(solid(MarkerSolid::cylinder(radius, length, 24, &pose, index))?);
            }
            ["hull"] => {
                let a = s["hull"].read_lock::<Array>().ok_or_else(|| {
                    script_error(format!("{what} `hull`: expected [[x, y, z], ...]"))
                })?;
                let mut points = Vec::with_capacity(a.len());
                for (i, p) in a.iter().enumerate() {
                    let arr = p.read_lock::<Array>().ok_or_else(|| {
                        script_error(format!("{what} `hull` point {i}: expected [x, y, z]"))
                    })?;
                    points.push(pose * nalgebra::Point3::from(vec3(&arr, &format!("{what} `hull` point {i}"))?));
                }
                let points: Vec<nalgebra::Vector3<f64>> = points.iter().map(|p| p.coords).collect();
                m.solids.push(solid(MarkerSolid::hull(&points, index))?);
            }
            [] => {
                return Err(script_error(format!(
                    "{what}: give its shape: `radius` (a sphere), `box: [x, y, z]`, `cylinder: [radius, length]` or `hull: [[x, y, z], ...]`"
                )))
            }
            more => {
                return Err(script_error(format!(
                    "{what}: one shape a part, got {}",
                    more.join(" and ")
                )))
            }
        }
    }
    m.check().map_err(script_error)?;
    Ok(MarkerRef {
        marker: Rc::new(m),
        path: None,
    })
}

fn marker_of_object(object: &ObjectRef, c: &Array) -> Fallible<MarkerRef> {
    let cell = object.cell.cell()?;
    let info = cell
        .objects
        .iter()
        .find(|o| o.name == object.name)
        .ok_or_else(|| script_error(format!("marker: no object `{}` in the cell", object.name)))?;
    let colour = colour(&Dynamic::from_array(c.clone()), "marker `colour`")?;
    let marker = Marker::of_link(&cell, info.link, colour).map_err(script_error)?;
    Ok(MarkerRef {
        marker: Rc::new(marker),
        path: None,
    })
}

const TRACKER_KEYS: [&str; 14] = [
    "population",
    "elites",
    "genes",
    "mutation",
    "local",
    "position_range",
    "rotation_range",
    "centre",
    "steps",
    "step_length",
    "predict",
    "average",
    "lost",
    "seed",
];

fn flag(m: &Map, key: &str, what: &str, default: bool) -> Fallible<bool> {
    match m.get(key) {
        None => Ok(default),
        Some(v) => v
            .as_bool()
            .map_err(|t| script_error(format!("{what} `{key}`: expected true or false, got {t}"))),
    }
}

fn tracker(m: &Map) -> Fallible<TrackerRef> {
    check_keys(m, "pose_tracker", &TRACKER_KEYS)?;
    let encoding = match m.get("genes") {
        None => Encoding::Real,
        Some(g) => match g.clone().into_string().as_deref() {
            Ok("real") => Encoding::Real,
            Ok("binary") => Encoding::Binary,
            _ => {
                return Err(script_error(format!(
                    "pose_tracker `genes`: \"real\" or \"binary\", got {g}"
                )))
            }
        },
    };
    let d = TrackerOptions::with_encoding(encoding);
    let count = |key: &str, default: usize| -> Fallible<usize> {
        m.get(key).map_or(Ok(default), |v| {
            whole(
                v,
                &format!("pose_tracker `{key}`"),
                Range::closed(1.0, 100_000.0, ""),
            )
            .map(|x| x as usize)
        })
    };
    let pair = |key: &str, default: (f64, f64)| -> Fallible<(f64, f64)> {
        match m.get(key) {
            None => Ok(default),
            Some(v) => {
                let a = v.read_lock::<Array>().ok_or_else(|| {
                    script_error(format!(
                        "pose_tracker `{key}`: expected [smallest, largest]"
                    ))
                })?;
                match numbers(&a, &format!("pose_tracker `{key}`"))?[..] {
                    [a, b] => Ok((a, b)),
                    _ => Err(script_error(format!(
                        "pose_tracker `{key}`: expected [smallest, largest]"
                    ))),
                }
            }
        }
    };
    let centre = match m.get("centre") {
        None => None,
        Some(v) => {
            let a = v
                .read_lock::<Array>()
                .ok_or_else(|| script_error("pose_tracker `centre`: expected [x, y, z]"))?;
            let c = vec3(&a, "pose_tracker `centre`")?;
            Some([c.x, c.y, c.z])
        }
    };
    let o = TrackerOptions {
        population: count("population", d.population)?,
        elites: count("elites", d.elites)?,
        encoding,
        mutation: opt_num(m, "mutation", d.mutation)?,
        local: opt_num(m, "local", d.local)?,
        position_range: opt_num(m, "position_range", d.position_range)?,
        rotation_range: opt_num(m, "rotation_range", d.rotation_range)?,
        centre,
        steps: pair("steps", d.steps)?,
        step_length: opt_num(m, "step_length", d.step_length)?,
        predict: flag(m, "predict", "pose_tracker", d.predict)?,
        average: count("average", d.average)?,
        lost: opt_num(m, "lost", d.lost)?,
        seed: m
            .get("seed")
            .map_or(Ok(d.seed), |v| whole(v, "pose_tracker `seed`", SEED))?,
    };
    o.check().map_err(script_error)?;
    Ok(TrackerRef(o))
}

const VERGENCE_KEYS: [&str; 22] = [
    "record",
    "rerun",
    "image_rate",
    "quality",
    "vergence",
    "start",
    "relation",
    "duration",
    "rate",
    "fps",
    "lag",
    "eye_lag",
    "hand_gains",
    "eye_gain",
    "posture_gain",
    "smoothing",
    "hand",
    "cameras",
    "eye_joints",
    "noise",
    "distractors",
    "seed",
];

fn strings(m: &Map, key: &str, n: usize) -> Fallible<Option<Vec<String>>> {
    match m.get(key) {
        None => Ok(None),
        Some(v) => {
            let a = v
                .read_lock::<Array>()
                .ok_or_else(|| script_error(format!("eye_vergence `{key}`: expected {n} names")))?;
            let names: Vec<String> = a
                .iter()
                .map(|d| {
                    d.clone().into_string().map_err(|t| {
                        script_error(format!("eye_vergence `{key}`: expected names, got {t}"))
                    })
                })
                .collect::<Fallible<_>>()?;
            if names.len() != n {
                return Err(script_error(format!(
                    "eye_vergence `{key}`: expected {n} names, got {}",
                    names.len()
                )));
            }
            Ok(Some(names))
        }
    }
}

fn fixed<const N: usize>(m: &Map, key: &str, default: [f64; N]) -> Fallible<[f64; N]> {
    match m.get(key) {
        None => Ok(default),
        Some(v) => {
            let a = v.read_lock::<Array>().ok_or_else(|| {
                script_error(format!("eye_vergence `{key}`: expected {N} numbers"))
            })?;
            let x = numbers(&a, &format!("eye_vergence `{key}`"))?;
            x.try_into().map_err(|x: Vec<f64>| {
                script_error(format!(
                    "eye_vergence `{key}`: expected {N} numbers, got {}",
                    x.len()
                ))
            })
        }
    }
}

fn vergence_options(
    robot: &RobotRef,
    marker: &MarkerRef,
    tracker: &TrackerRef,
    m: &Map,
) -> Fallible<(VergenceOptions, Option<Config>)> {
    check_keys(m, "eye_vergence", &VERGENCE_KEYS)?;
    let d = VergenceOptions::default();
    let mut backdrop = d.backdrop.clone();
    backdrop.noise = opt_num(m, "noise", backdrop.noise)?;
    backdrop.distractors = opt_num(m, "distractors", backdrop.distractors)?;
    if let Some(v) = m.get("seed") {
        backdrop.seed = whole(v, "eye_vergence `seed`", SEED)?;
    }
    let relation = match m.get("relation") {
        None => d.relation,
        Some(v) => v
            .clone()
            .try_cast::<Pose>()
            .ok_or_else(|| script_error("eye_vergence `relation`: expected a pose (the marker in the desired hand frame)"))?
            .0,
    };
    let start = match m.get("start") {
        None => None,
        Some(v) => Some(
            v.clone()
                .try_cast::<Config>()
                .ok_or_else(|| script_error("eye_vergence `start`: expected a configuration"))?,
        ),
    };
    let cameras = strings(m, "cameras", 2)?;
    let o = VergenceOptions {
        robot: robot.name.clone(),
        hand: match m.get("hand") {
            None => d.hand.clone(),
            Some(h) => h.clone().into_string().map_err(|t| {
                script_error(format!(
                    "eye_vergence `hand`: expected a link name, got {t}"
                ))
            })?,
        },
        cameras: cameras.map_or(d.cameras.clone(), |c| [c[0].clone(), c[1].clone()]),
        eye_joints: strings(m, "eye_joints", 3)?.unwrap_or(d.eye_joints.clone()),
        lens: d.lens,
        relation,
        vergence: flag(m, "vergence", "eye_vergence", d.vergence)?,
        duration: opt_num(m, "duration", d.duration)?,
        rate: opt_num(m, "rate", d.rate)?,
        fps: opt_num(m, "fps", d.fps)?,
        lag: opt_num(m, "lag", d.lag)?,
        eye_lag: opt_num(m, "eye_lag", d.eye_lag)?,
        hand_gains: fixed(m, "hand_gains", d.hand_gains)?,
        eye_gain: opt_num(m, "eye_gain", d.eye_gain)?,
        posture_gain: opt_num(m, "posture_gain", d.posture_gain)?,
        smoothing: fixed(m, "smoothing", d.smoothing)?,
        tracker: tracker.0.clone(),
        backdrop,
        marker: (*marker.marker).clone(),
    };
    o.check().map_err(script_error)?;
    Ok((o, start))
}

fn eye_vergence(
    ctx: &NativeCallContext,
    cell: &CellRef,
    robot: &RobotRef,
    marker: &MarkerRef,
    tracker: &TrackerRef,
    m: &Map,
) -> Fallible<VergenceRunRef> {
    let c = cell.cell()?;
    let (options, start) = vergence_options(robot, marker, tracker, m)?;
    let q0 = match start {
        Some(q) => {
            q.fits(&c)?;
            q.q
        }
        None => c.default_q.clone(),
    };
    let path = marker.path.clone().ok_or_else(|| {
        script_error("eye_vergence: the marker does not move yet: give `marker.moves(|t| pose)`")
    })?;
    // The closure's error, kept whole for the message (the core sees a typed error).
    let mut failure: Option<String> = None;
    let mut target = |t: f64| -> strata_core::Result<nalgebra::Isometry3<f64>> {
        let out: Result<Dynamic, _> = path.call_within_context(ctx, (t,));
        match out.map(|d| d.try_cast::<Pose>()) {
            Ok(Some(p)) => Ok(p.0),
            Ok(None) => {
                failure = Some(format!("the marker's path at t = {t} s must return a pose"));
                Err(strata_core::Error::Invalid("path".into()))
            }
            Err(e) => {
                failure = Some(format!("the marker's path at t = {t} s: {e}"));
                Err(strata_core::Error::Invalid("path".into()))
            }
        }
    };
    let shared = cell.0.borrow().shared.clone();
    let files = record_files(m)?;
    let image_rate = opt_num(m, "image_rate", VergenceRecordOptions::default().image_rate)?;
    let quality = match m.get("quality") {
        None => VergenceRecordOptions::default().quality,
        Some(v) => whole(v, "eye_vergence `quality`", Range::closed(1.0, 100.0, ""))? as u8,
    };
    let record_options = VergenceRecordOptions {
        image_rate,
        quality,
    };
    record_options.check().map_err(script_error)?;
    let (path, rrd, scratch) = recording_paths(&shared, &files)?;
    let mut recording = match &path {
        Some(p) => Some(
            VergenceRecording::create(
                p,
                &c,
                [
                    &format!("{}/{}", options.robot, options.cameras[0]),
                    &format!("{}/{}", options.robot, options.cameras[1]),
                ],
                &record_options,
            )
            .map_err(script_error)?,
        ),
        None => None,
    };
    let run = servo_recorded(&c, &q0, &options, &mut target, recording.as_mut());
    // The recording is closed however the run ended: what it holds up to a failure is
    // what shows why.
    let finished = recording.map(|r| r.finish());
    let run = match (run, failure) {
        (Ok(r), _) => r,
        (Err(_), Some(f)) => return Err(script_error(format!("eye_vergence: {f}"))),
        (Err(e), None) => return Err(script_error(format!("eye_vergence: {e}"))),
    };
    if let Some(f) = finished {
        f.map_err(script_error)?;
    }
    let rerun = match (&rrd, &path) {
        (Some(out), Some(mcap)) => {
            write_rrd_vergence(&c, mcap, out)?;
            Some(out.display().to_string())
        }
        _ => None,
    };
    let record = path
        .filter(|p| Some(p) != scratch.as_ref().map(|s| s.path()))
        .map(|p| p.display().to_string());
    Ok(VergenceRunRef {
        run: Rc::new(run),
        record,
        rerun,
    })
}

#[cfg(feature = "rerun")]
fn write_rrd_vergence(
    cell: &strata_core::cell::Cell,
    mcap: &std::path::Path,
    out: &std::path::Path,
) -> Fallible<()> {
    strata_core::fs::clear_for_writing(out).map_err(script_error)?;
    crate::rrd::write_vergence(cell, mcap, out)
        .map(|_| ())
        .map_err(script_error)
}

#[cfg(not(feature = "rerun"))]
fn write_rrd_vergence(
    _: &strata_core::cell::Cell,
    _: &std::path::Path,
    _: &std::path::Path,
) -> Fallible<()> {
    Err(script_error(super::exec::NO_RERUN))
}

fn report_map(r: &VergenceReport) -> Map {
    let mut m = Map::new();
    let mut put = |k: &str, v: f64| {
        m.insert(k.into(), Dynamic::from_float(v));
    };
    put("amplitude", r.amplitude);
    put("hand_gain_db", r.hand.gain_db);
    put("hand_delay", r.hand.delay);
    put("gaze_gain_db", r.gaze.gain_db);
    put("gaze_delay", r.gaze.delay);
    put("position_rms", r.position_rms);
    put("orientation_rms", r.orientation_rms);
    put("worst", r.worst);
    m
}

fn report(run: &VergenceRunRef, omega: f64, settle: f64) -> Fallible<Map> {
    let axis = run.run.motion_axis().map_err(script_error)?;
    let r = run.run.report(&axis, omega, settle).map_err(script_error)?;
    Ok(report_map(&r))
}

pub(super) fn register(reg: &mut Registry<'_>) {
    reg.engine()
        .register_type_with_name::<MarkerRef>("Marker")
        .register_type_with_name::<TrackerRef>("PoseTracker")
        .register_type_with_name::<VergenceRunRef>("VergenceRun");
    reg.section("Pose tracking and eye-vergence");
    reg.doc("marker() -> Marker", "The marker of the eye-vergence experiments: a red sphere of 20 mm radius at its origin, a green one of 15 mm 60 mm along its x, a blue one of 15 mm 50 mm along its y and raised 40 mm along its z (towards the cameras, so that a tilt moves it across the images).")
        .register_fn("marker", || MarkerRef { marker: Rc::new(Marker::three_spheres()), path: None });
    reg.doc("marker(parts: array) -> Marker", "A marker of coloured solids, each `#{ at: [x, y, z] (m, in the marker's frame, default the origin), colour: [r, g, b] (0–255) }` with its shape: `radius` (m: a sphere), `box: [x, y, z]` (its size, m), `cylinder: [radius, length]` (m, along its z; a prism of 24 faces), or `hull: [[x, y, z], ...]` (the convex hull of the points: a mesh's, at most 64 vertices on it); boxes, cylinders and hulls turned by `rpy: [roll, pitch, yaw]` (rad) about `at`. Parts of one colour share the tracker's colour map.")
        .register_fn("marker", |a: Array| marker_of(&a));
    reg.doc("marker(object: Object, colour: array) -> Marker", "The marker of an object's collision shapes (and those of the links fixed to its own), all of `colour` ([r, g, b]), in the object's frame: its boxes, cylinders and meshes (their convex hulls) as solids, its spheres as spheres.")
        .register_fn("marker", |o: ObjectRef, c: Array| marker_of_object(&o, &c));
    reg.doc("marker.moves(path: closure)", "How the marker moves: `path` is called with the time (s) and returns its world pose, e.g. `|t| at(0.45, 0.15 * cos(0.628 * t), 0.0)`.")
        .register_fn("moves", |m: &mut MarkerRef, f: FnPtr| {
            m.path = Some(f);
        });
    reg.doc("marker.spheres: int", "Its spheres.")
        .register_get("spheres", |m: &mut MarkerRef| m.marker.spheres.len() as i64);
    reg.doc("marker.solids: int", "Its boxes, cylinders and hulls.")
        .register_get("solids", |m: &mut MarkerRef| m.marker.solids.len() as i64);
    reg.doc("pose_tracker(options: map) -> PoseTracker", "The 1-step GA pose tracker's settings (the book's \"Pose tracking and eye-vergence\"): `population` (100), `elites` (6), `genes` (\"real\", or \"binary\": 12 bits a gene), `mutation` (0.3: real, the chance a crossed child's gene steps; binary 0.005: per-bit flips), `local` (0.8: share bred from the elites by local steps), `position_range` (0.25 m), `rotation_range` (0.5, of ε), `centre` ([x, y, z]: of the position range, default the first guess), `steps` ([0.0005, 0.05] m: the smallest and largest step), `step_length` (0.5 m: a position step over it is the ε step), `predict` (true: the population moved by the estimated velocity), `average` (6: best individuals averaged into the estimate), `lost` (0.3: the best fitness under which the target counts as lost: the search widens, the prediction stops and immigrants are seeded from pixels of the marker's colour), `seed` (1).")
        .register_fn("pose_tracker", |m: Map| tracker(&m));
    reg.doc(
        "pose_tracker() -> PoseTracker",
        "The tracker's default settings.",
    )
    .register_fn("pose_tracker", || TrackerRef(TrackerOptions::default()));
    reg.doc("pose_tracker.population: int", "Its individuals.")
        .register_get("population", |t: &mut TrackerRef| t.0.population as i64);
    reg.doc("cell.eye_vergence(robot: Robot, marker: Marker, tracker: PoseTracker, options: map) -> VergenceRun", "Servo `robot`'s hand to the moving `marker` on the simulator: every frame the cameras' images are rendered at their poses at the exposure and the tracker runs one generation on them; the hand follows the estimate at the desired relation (PD on the position and quaternion errors, the arm's redundancy to a posture task) through a first-order lag per joint; with `vergence` the camera joints keep the estimated target centred in both images at their own gain. Options: `vergence` (true), `start` (Config: the posture, and the seed of the hand's placement at the relation; default the cell's), `relation` (Pose: the marker in the desired hand frame, default 595 mm along its z), `duration` (60 s), `rate` (250 Hz), `fps` (30), `lag` (0.15 s), `eye_lag` (0.01 s), `hand_gains` ([K_Pp, K_Vp, K_Po, K_Vo], default [2, 0.3, 4, 0.3]), `eye_gain` (20/s), `posture_gain` (1/s), `smoothing` ([0.1, 1.0] s: the estimate's position and orientation filters for the hand), `hand` (\"stereo_head\"), `cameras` ([\"left_camera\", \"right_camera\"]), `eye_joints` ([\"stereo_tilt\", \"left_pan\", \"right_pan\"]), `noise` (6 grey levels), `distractors` (0.1: share of saturated clutter blocks), `seed` (1: the clutter and noise), `record` (MCAP file: the pictures with the tracked model over them, the plots, the scene; see the book's \"Pose tracking and eye-vergence\"), `rerun` (Rerun `.rrd` file of the same; needs a build with the `rerun` feature), `image_rate` (5 pictures/s of each camera in the recording), `quality` (80: their JPEG quality, 1–100).")
        .register_fn("eye_vergence", |ctx: NativeCallContext, c: &mut CellRef, r: RobotRef, m: MarkerRef, t: TrackerRef, o: Map| eye_vergence(&ctx, c, &r, &m, &t, &o));
    reg.doc(
        "vergence_run.record: string",
        "The MCAP file it was recorded to (\"\" if none).",
    )
    .register_get("record", |r: &mut VergenceRunRef| {
        r.record.clone().unwrap_or_default()
    });
    reg.doc(
        "vergence_run.rerun: string",
        "The Rerun file it was recorded to (\"\" if none).",
    )
    .register_get("rerun", |r: &mut VergenceRunRef| {
        r.rerun.clone().unwrap_or_default()
    });
    reg.doc("vergence_run.frames: int", "Its frames.")
        .register_get("frames", |r: &mut VergenceRunRef| {
            r.run.samples.len() as i64
        });
    reg.doc("vergence_run.vergence: bool", "Whether the cameras verged.")
        .register_get("vergence", |r: &mut VergenceRunRef| r.run.vergence);
    reg.doc("vergence_run.report(omega: float) -> map", "The frequency response at `omega` (rad/s) along the target's motion, from 5 s on: `#{ amplitude (m), hand_gain_db, hand_delay (s), gaze_gain_db, gaze_delay (s), position_rms (m), orientation_rms (rad), worst (m) }`: the end effector's and the gazing point's gain 20 log10(B/A) and delay behind the target, and the tracker's errors.")
        .register_fn("report", |r: &mut VergenceRunRef, omega: f64| report(r, omega, 5.0));
    reg.doc(
        "vergence_run.report(omega: float, settle: float) -> map",
        "The same from `settle` seconds on.",
    )
    .register_fn(
        "report",
        |r: &mut VergenceRunRef, omega: f64, settle: f64| report(r, omega, settle),
    );
    reg.doc(
        "vergence_run.fitness: array",
        "The tracker's best fitness at each frame.",
    )
    .register_get("fitness", |r: &mut VergenceRunRef| -> Array {
        r.run
            .samples
            .iter()
            .map(|s| Dynamic::from_float(s.estimate.fitness))
            .collect()
    });
}
