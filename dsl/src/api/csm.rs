//! Camera-space manipulation from a script: cameras known by their view parameters,
//! visual cues, estimating and using the parameters, and the approach of a finger to a
//! ball servoed in camera space.

use super::cell::{CellRef, ObjectRef, ObstacleRef, RobotRef};
use super::exec::SimRef;
use super::gaiting::HandRef;
use super::plan::{check_keys, opt_num};
use super::values::{vec3, Config, Pose};
use super::{numbers, script_error, whole, Fallible};
use crate::docs::Registry;
use rhai::{Array, Dynamic, Map};
use std::rc::Rc;
use strata_core::exec::csm::{
    approach, estimate_views, sample_images, ApproachOptions, ApproachRun,
};
use strata_core::vision::csm::{
    initialise, locate_cues, refine, triangulate_flattened, Flattening, Sample, ViewEstimate,
    ViewParameters, Weighting,
};
use strata_core::vision::{Cue, Pinhole, ViewCamera};

/// A camera known by its view parameters, as a script holds it.
#[derive(Clone)]
pub struct ViewCameraRef(Rc<ViewCamera>);

/// Estimated view parameters with their residual and deviations, the dots labelled by
/// the staged estimate, and the flattening they were fitted with.
#[derive(Clone)]
pub struct ViewEstimateRef {
    e: Rc<ViewEstimate>,
    labelled: usize,
    dots: usize,
    flattening: Option<Flattening>,
}

impl ViewEstimateRef {
    fn plain(e: ViewEstimate) -> ViewEstimateRef {
        ViewEstimateRef {
            e: Rc::new(e),
            labelled: 0,
            dots: 0,
            flattening: None,
        }
    }
}

/// What an approach did.
#[derive(Clone)]
pub struct ApproachRef(Rc<ApproachRun>);

fn floats(v: &[f64]) -> Array {
    v.iter().map(|&x| Dynamic::from_float(x)).collect()
}

fn array(m: &Map, key: &str, what: &str) -> Fallible<Option<Array>> {
    match m.get(key) {
        None => Ok(None),
        Some(v) => v
            .read_lock::<Array>()
            .map(|a| Some(a.clone()))
            .ok_or_else(|| script_error(format!("{what} `{key}`: expected an array"))),
    }
}

fn view_camera(c: &CellRef, name: &str, m: &Map) -> Fallible<ViewCameraRef> {
    check_keys(
        m,
        "csm camera",
        &[
            "width", "height", "distance", "pose", "fx", "fy", "cx", "cy",
        ],
    )?;
    for key in ["width", "height"] {
        if !m.contains_key(key) {
            return Err(script_error(format!(
                "csm camera `{name}`: `{key}` (px) is missing"
            )));
        }
    }
    let px = |key: &str| -> Fallible<u32> {
        let what = format!("csm camera `{name}`: `{key}`");
        Ok(whole(&m[key], &what, strata_core::bounds::CAMERA_PIXELS)? as u32)
    };
    let (width, height) = (px("width")?, px("height")?);
    let world = match m.get("pose") {
        None => {
            if let Some(k) = ["fx", "fy", "cx", "cy"]
                .iter()
                .find(|k| m.contains_key(**k))
            {
                return Err(script_error(format!(
                    "csm camera `{name}`: `{k}` describes the real lens for the simulator, with the camera's real `pose`; give both or neither"
                )));
            }
            None
        }
        Some(p) => {
            let pose = p.clone().try_cast::<Pose>().ok_or_else(|| {
                script_error(format!("csm camera `{name}`: `pose` must be a Pose"))
            })?;
            if !m.contains_key("fx") {
                return Err(script_error(format!(
                    "csm camera `{name}`: the simulator images through a real lens: give `fx` (px) with the `pose`"
                )));
            }
            let fx = opt_num(m, "fx", 0.0)?;
            let lens = Pinhole::new(
                fx,
                opt_num(m, "fy", fx)?,
                opt_num(m, "cx", width as f64 / 2.0)?,
                opt_num(m, "cy", height as f64 / 2.0)?,
                width,
                height,
            )
            .map_err(|e| script_error(format!("csm camera `{name}`: {e}")))?;
            Some((pose.0, lens))
        }
    };
    let camera = ViewCamera {
        name: name.into(),
        width,
        height,
        world,
        distance: match m.get("distance") {
            Some(_) => Some(opt_num(m, "distance", 0.0)?),
            None => None,
        },
    };
    c.declare(|b, _| b.view_camera(camera.clone()).map(|_| ()))?;
    Ok(ViewCameraRef(Rc::new(camera)))
}

fn add_cue(c: &CellRef, name: &str, link: String, point: &Array, m: &Map) -> Fallible<String> {
    check_keys(m, "cue", &["unique", "normal"])?;
    let unique = match m.get("unique") {
        Some(v) => v.as_bool().map_err(|t| {
            script_error(format!(
                "cue `{name}`: `unique` must be true or false, got {t}"
            ))
        })?,
        None => true,
    };
    let normal = match array(m, "normal", "cue")? {
        Some(a) => Some(vec3(&a, &format!("cue `{name}`: `normal`"))?),
        None => None,
    };
    let cue = Cue {
        name: name.into(),
        link: (),
        point: vec3(point, &format!("cue `{name}`: the point"))?.into(),
        unique,
        normal,
    };
    c.declare(|b, _| b.cue(cue, &link).map(|_| ()))?;
    Ok(name.into())
}

fn params(a: &Array) -> Fallible<ViewParameters> {
    let v = numbers(a, "view parameters")?;
    let c: [f64; 6] = v.try_into().map_err(|v: Vec<f64>| {
        script_error(format!(
            "view parameters: expected 6 numbers [C1, ..., C6], got {}",
            v.len()
        ))
    })?;
    Ok(ViewParameters(c))
}

/// Samples as a script gives them: `#{ point: [x, y, z], pixel: [x, y] }` each.
fn samples(a: &Array) -> Fallible<Vec<Sample>> {
    a.iter()
        .enumerate()
        .map(|(i, s)| {
            let m = s.read_lock::<Map>().ok_or_else(|| {
                script_error(format!(
                    "samples[{i}]: expected #{{ point: [x, y, z], pixel: [x, y] }}"
                ))
            })?;
            check_keys(&m, &format!("samples[{i}]"), &["point", "pixel", "cue"])?;
            let get = |key: &str| -> Fallible<Vec<f64>> {
                let a = m
                    .get(key)
                    .and_then(|v| v.read_lock::<Array>().map(|a| a.clone()));
                let a = a.ok_or_else(|| {
                    script_error(format!("samples[{i}]: `{key}` is missing or not an array"))
                })?;
                numbers(&a, &format!("samples[{i}].{key}"))
            };
            let (p, px) = (get("point")?, get("pixel")?);
            if p.len() != 3 || px.len() != 2 {
                return Err(script_error(format!(
                    "samples[{i}]: `point` needs 3 numbers and `pixel` 2"
                )));
            }
            Ok((
                nalgebra::Vector3::new(p[0], p[1], p[2]),
                nalgebra::Vector2::new(px[0], px[1]),
            ))
        })
        .collect()
}

fn sample_map(s: &Sample, cue: &str) -> Dynamic {
    let mut m = Map::new();
    m.insert("cue".into(), cue.into());
    m.insert("point".into(), floats(s.0.as_slice()).into());
    m.insert("pixel".into(), floats(s.1.as_slice()).into());
    Dynamic::from_map(m)
}

fn estimate(cam: &ViewCameraRef, s: &Array, m: &Map) -> Fallible<ViewEstimateRef> {
    check_keys(m, "estimate", &["weights", "start"])?;
    let samples = samples(s)?;
    let weights = match array(m, "weights", "estimate")? {
        Some(w) => Some(numbers(&w, "estimate `weights`")?),
        None => None,
    };
    let start = match array(m, "start", "estimate")? {
        Some(a) => params(&a)?,
        None => initialise(&samples)
            .map_err(|e| script_error(format!("camera `{}`: {e}", cam.0.name)))?,
    };
    let e = refine(&samples, weights.as_deref(), start)
        .map_err(|e| script_error(format!("camera `{}`: {e}", cam.0.name)))?;
    Ok(ViewEstimateRef::plain(e))
}

/// A camera's parameters from a script value: an estimate (with its flattening) or the
/// six numbers.
fn view(v: &Dynamic, what: &str) -> Fallible<(ViewParameters, Option<Flattening>)> {
    match v.clone().try_cast::<ViewEstimateRef>() {
        Some(e) => Ok((e.e.c, e.flattening)),
        None => {
            let a = v.read_lock::<Array>().map(|a| a.clone()).ok_or_else(|| {
                script_error(format!("{what} must be an estimate or [C1, ..., C6]"))
            })?;
            Ok((params(&a)?, None))
        }
    }
}

fn pixel(v: &Dynamic, what: &str) -> Fallible<nalgebra::Vector2<f64>> {
    let a = v
        .read_lock::<Array>()
        .map(|a| a.clone())
        .ok_or_else(|| script_error(format!("{what} must be [x, y]")))?;
    let px = numbers(&a, what)?;
    if px.len() != 2 {
        return Err(script_error(format!("{what} must be [x, y]")));
    }
    Ok(nalgebra::Vector2::new(px[0], px[1]))
}

/// Each csm camera's parameters for `robot` by the staged estimate, from images taken at
/// `configurations` on the simulator.
fn staged(c: &CellRef, robot: &str, qs: &Array, s: &SimRef, m: &Map) -> Fallible<Map> {
    check_keys(
        m,
        "csm_estimate",
        &["frames", "gate", "near", "near_length", "half_life"],
    )?;
    let frames = match m.get("frames") {
        Some(v) => whole(
            v,
            "csm_estimate `frames`",
            strata_core::bounds::Range::closed(1.0, 100.0, ""),
        )? as usize,
        None => 1,
    };
    let near = match array(m, "near", "csm_estimate")? {
        Some(a) => Some((
            vec3(&a, "csm_estimate `near`")?,
            opt_num(m, "near_length", 0.05)?,
        )),
        None => None,
    };
    let weighting = Weighting {
        near,
        half_life: match m.get("half_life") {
            Some(_) => Some(opt_num(m, "half_life", 0.0)?),
            None => None,
        },
    };
    let gate = opt_num(m, "gate", 8.0)?;
    let cell = c.cell()?;
    let configs = configurations(&cell, qs, "csm_estimate")?;
    let sensors = cell.sensors();
    let mut sim = s.simulator(&cell, &sensors, &configs[0])?;
    let looks = sample_images(&cell, robot, &configs, &mut sim, frames).map_err(script_error)?;
    let views = estimate_views(&cell, &looks, gate, &weighting).map_err(script_error)?;
    let mut out = Map::new();
    for (cam, v) in sensors.view_cameras.iter().zip(views) {
        let value = match v {
            None => Dynamic::UNIT,
            Some(v) => Dynamic::from(ViewEstimateRef {
                e: Rc::new(v.estimate),
                labelled: v.labelled,
                dots: v.dots,
                flattening: v.flattening,
            }),
        };
        out.insert(cam.name.as_str().into(), value);
    }
    Ok(out)
}

/// Where body `body` is, from its cues seen by the csm cameras (`seen`: per camera, the
/// cue pixels by name, as `csm_samples` gives them) through `views` (per camera, an
/// estimate), its model points where `q` has it.
fn locate_body(c: &CellRef, body: &str, q: &Config, views: &Map, seen: &Map) -> Fallible<Map> {
    let cell = c.cell()?;
    q.fits(&cell)?;
    let link = cell.model.link_id(body).map_err(script_error)?;
    let root = cell.model.rigid_root(link).0;
    let mut data = strata_core::model::Data::new(&cell.model);
    strata_core::model::forward_kinematics(&cell.model, &mut data, &q.q);
    let sensors = cell.sensors();
    let mut cues = Vec::new();
    let on_body = sensors
        .cues
        .iter()
        .filter(|k| cell.model.rigid_root(k.link).0 == root && k.unique);
    for cue in on_body {
        let model = (data.link_poses[cue.link] * cue.point).coords;
        let mut list = Vec::new();
        for (cam, v) in views {
            let (vp, flat) = view(v, &format!("csm_locate: views.{cam}"))?;
            let px = seen.get(cam.as_str()).and_then(|m| {
                m.read_lock::<Map>()
                    .and_then(|m| m.get(cue.name.as_str()).cloned())
            });
            if let Some(px) = px {
                let what = format!("csm_locate: seen.{cam}.{}", cue.name);
                list.push((vp, flat, pixel(&px, &what)?));
            }
        }
        cues.push((model, list));
    }
    let l = locate_cues(&cues).map_err(|e| script_error(format!("csm_locate `{body}`: {e}")))?;
    let believed = data.link_poses[root];
    let mut m = Map::new();
    m.insert("pose".into(), Dynamic::from(Pose(l.motion * believed)));
    m.insert("motion".into(), Dynamic::from(Pose(l.motion)));
    let std: [f64; 6] = std::array::from_fn(|k| l.covariance[(k, k)].sqrt());
    m.insert("std".into(), floats(&std).into());
    m.insert("rms".into(), l.rms.into());
    let used = cues.iter().filter(|c| c.1.len() >= 2).count() as i64;
    m.insert("cues".into(), used.into());
    Ok(m)
}

fn configurations(
    cell: &strata_core::cell::Cell,
    qs: &Array,
    what: &str,
) -> Fallible<Vec<nalgebra::DVector<f64>>> {
    let mut configs = Vec::new();
    for (i, q) in qs.iter().enumerate() {
        let q = q
            .clone()
            .try_cast::<Config>()
            .ok_or_else(|| script_error(format!("{what}: configurations[{i}] must be a Config")))?;
        q.fits(cell)?;
        configs.push(q.q);
    }
    if configs.is_empty() {
        return Err(script_error(format!("{what}: no configurations")));
    }
    Ok(configs)
}

fn triangulate_cue(views: &Array, pixels: &Array) -> Fallible<Map> {
    if views.len() != pixels.len() {
        return Err(script_error(format!(
            "csm_triangulate: {} view parameters and {} pixels",
            views.len(),
            pixels.len()
        )));
    }
    let mut seen = Vec::new();
    for (i, (v, p)) in views.iter().zip(pixels).enumerate() {
        let (c, flat) = view(v, &format!("csm_triangulate: views[{i}]"))?;
        let px = numbers(
            &p.read_lock::<Array>().map(|a| a.clone()).ok_or_else(|| {
                script_error(format!("csm_triangulate: pixels[{i}] must be [x, y]"))
            })?,
            &format!("csm_triangulate: pixels[{i}]"),
        )?;
        if px.len() != 2 {
            return Err(script_error(format!(
                "csm_triangulate: pixels[{i}] must be [x, y]"
            )));
        }
        seen.push((c, flat, nalgebra::Vector2::new(px[0], px[1])));
    }
    let (p, cov) = triangulate_flattened(&seen).map_err(script_error)?;
    let mut m = Map::new();
    m.insert("point".into(), floats(p.as_slice()).into());
    m.insert(
        "std".into(),
        floats(&[0, 1, 2].map(|k| cov[(k, k)].sqrt())).into(),
    );
    Ok(m)
}

fn cue_samples(c: &CellRef, robot: &str, qs: &Array, s: &SimRef, m: &Map) -> Fallible<Map> {
    check_keys(m, "csm_samples", &["frames"])?;
    let frames = match m.get("frames") {
        Some(v) => whole(
            v,
            "csm_samples `frames`",
            strata_core::bounds::Range::closed(1.0, 100.0, ""),
        )? as usize,
        None => 1,
    };
    let cell = c.cell()?;
    let configs = configurations(&cell, qs, "csm_samples")?;
    let sensors = cell.sensors();
    let mut sim = s.simulator(&cell, &sensors, &configs[0])?;
    let looks = sample_images(&cell, robot, &configs, &mut sim, frames).map_err(script_error)?;
    let mut out = Map::new();
    for (k, cam) in sensors.view_cameras.iter().enumerate() {
        let mut samples = Array::new();
        let mut seen = Map::new();
        for look in looks.iter().filter(|l| l.camera == k) {
            for (s, &cue) in look.image.unique.iter().zip(&look.cues) {
                samples.push(sample_map(s, &sensors.cues[cue].name));
            }
            // Other bodies stand still: their latest image is kept.
            for &(cue, px) in &look.others {
                seen.insert(
                    sensors.cues[cue].name.as_str().into(),
                    floats(px.as_slice()).into(),
                );
            }
        }
        let mut m = Map::new();
        m.insert("samples".into(), samples.into());
        m.insert("seen".into(), seen.into());
        out.insert(cam.name.as_str().into(), m.into());
    }
    Ok(out)
}

fn approach_options(m: &Map) -> Fallible<ApproachOptions> {
    check_keys(
        m,
        "csm_approach",
        &[
            "csm",
            "stops",
            "start_gap",
            "samples",
            "spread",
            "frames",
            "gate",
            "near",
            "half_life",
            "speed",
            "gain",
            "seed",
        ],
    )?;
    let d = ApproachOptions::default();
    let count = |key: &str, default: usize, hi: f64| -> Fallible<usize> {
        match m.get(key) {
            Some(v) => Ok(whole(
                v,
                &format!("csm_approach `{key}`"),
                strata_core::bounds::Range::closed(0.0, hi, ""),
            )? as usize),
            None => Ok(default),
        }
    };
    let stops = match array(m, "stops", "csm_approach")? {
        Some(a) => numbers(&a, "csm_approach `stops`")?,
        None => d.stops.clone(),
    };
    let csm = match m.get("csm") {
        Some(v) => v.as_bool().map_err(|t| {
            script_error(format!(
                "csm_approach `csm`: expected true or false, got {t}"
            ))
        })?,
        None => d.csm,
    };
    let o = ApproachOptions {
        csm,
        stops,
        start_gap: opt_num(m, "start_gap", d.start_gap)?,
        samples: count("samples", d.samples, 1000.0)?,
        spread: opt_num(m, "spread", d.spread)?,
        frames: count("frames", d.frames, 100.0)?,
        gate: opt_num(m, "gate", d.gate)?,
        near: opt_num(m, "near", d.near)?,
        half_life: match m.get("half_life") {
            Some(_) => Some(opt_num(m, "half_life", 0.0)?),
            None => d.half_life,
        },
        speed: opt_num(m, "speed", d.speed)?,
        gain: opt_num(m, "gain", d.gain)?,
        seed: count("seed", d.seed as usize, u32::MAX as f64)? as u64,
    };
    o.validate().map_err(script_error)?;
    Ok(o)
}

fn run_approach(
    c: &CellRef,
    h: &HandRef,
    finger: &str,
    q: &Config,
    s: &SimRef,
    m: &Map,
) -> Fallible<ApproachRef> {
    let o = approach_options(m)?;
    let cell = c.cell()?;
    q.fits(&cell)?;
    let i = h
        .hand
        .ball
        .fingers
        .iter()
        .position(|f| f.name == finger)
        .ok_or_else(|| {
            script_error(strata_core::Error::unknown(
                "finger",
                finger,
                h.hand.ball.fingers.iter().map(|f| f.name.as_str()),
            ))
        })?;
    let sensors = cell.sensors();
    let mut sim = s.simulator(&cell, &sensors, &q.q)?;
    let r = approach(&cell, &h.hand, i, &mut sim, &o).map_err(script_error)?;
    Ok(ApproachRef(Rc::new(r)))
}

pub(super) fn register(reg: &mut Registry<'_>) {
    reg.engine()
        .register_type_with_name::<ViewCameraRef>("CsmCamera")
        .register_type_with_name::<ViewEstimateRef>("ViewEstimate")
        .register_type_with_name::<ApproachRef>("Approach");
    reg.section("Camera-space manipulation");
    reg.doc("cell.csm_camera(name: string, options: map) -> CsmCamera", "A fixed camera whose pose and lens the engine does not know (camera-space manipulation): its images are related to each arm's nominal kinematics by six view parameters estimated from samples. `width`, `height` (px), `distance` (roughly how far it is from the work along its optical axis, m: its samples are then flattened, Skaar's correction of the perspective the orthographic model leaves out); for the simulator only, where it really is and its real lens: `pose` (the camera frame, z along the optical axis) with `fx` (px) and optionally `fy`, `cx`, `cy`.")
        .register_fn("csm_camera", |c: &mut CellRef, name: &str, m: Map| view_camera(c, name, &m));
    reg.doc(
        "to_string(camera: CsmCamera) -> string",
        "`CsmCamera(name, W×H)`.",
    )
    .register_fn("to_string", |c: &mut ViewCameraRef| {
        format!("CsmCamera({}, {}×{})", c.0.name, c.0.width, c.0.height)
    });
    reg.doc("robot.cue(name: string, link: string, point: array) -> string", "A unique visual cue (one a detector recognises) at `point` [x, y, z] in the frame of the robot's `link`.")
        .register_fn("cue", |r: &mut RobotRef, name: &str, link: &str, p: Array| add_cue(&r.cell, name, format!("{}/{link}", r.name), &p, &Map::new()));
    reg.doc("robot.cue(name: string, link: string, point: array, options: map) -> string", "Options: `unique` (false: a dot a detector finds among others, labelled by where the view parameters predict it; default true), `normal` ([x, y, z] in the link frame: the cue is on a face and seen only from within 80° of its normal).")
        .register_fn("cue", |r: &mut RobotRef, name: &str, link: &str, p: Array, m: Map| add_cue(&r.cell, name, format!("{}/{link}", r.name), &p, &m));
    reg.doc(
        "object.cue(name: string, point: array) -> string",
        "A unique visual cue at `point` in the object's frame.",
    )
    .register_fn("cue", |o: &mut ObjectRef, name: &str, p: Array| {
        add_cue(&o.cell, name, o.name.clone(), &p, &Map::new())
    });
    reg.doc(
        "object.cue(name: string, point: array, options: map) -> string",
        "Options as for a robot's cue.",
    )
    .register_fn("cue", |o: &mut ObjectRef, name: &str, p: Array, m: Map| {
        add_cue(&o.cell, name, o.name.clone(), &p, &m)
    });
    reg.doc(
        "obstacle.cue(name: string, point: array) -> string",
        "A unique visual cue at `point` in the obstacle's frame.",
    )
    .register_fn("cue", |o: &mut ObstacleRef, name: &str, p: Array| {
        add_cue(&o.cell, name, o.name.clone(), &p, &Map::new())
    });
    reg.doc(
        "obstacle.cue(name: string, point: array, options: map) -> string",
        "Options as for a robot's cue.",
    )
    .register_fn(
        "cue",
        |o: &mut ObstacleRef, name: &str, p: Array, m: Map| {
            add_cue(&o.cell, name, o.name.clone(), &p, &m)
        },
    );
    reg.doc("camera.estimate(samples: array, options: map) -> ViewEstimate", "The camera's view parameters fitted to `samples` (each #{ point: [x, y, z] in the arm's frame from its nominal kinematics, pixel: [x, y] where it was seen, and optionally the cue's name }) by the linear affine initialisation and weighted Gauss–Newton damped on a rising cost. Options: `weights` (one per sample, ≥ 0), `start` ([C1..C6]: refine from there instead of the initialisation). Samples in one plane are refused: a camera and its reflection image them alike.")
        .register_fn("estimate", |c: &mut ViewCameraRef, s: Array, m: Map| estimate(c, &s, &m));
    reg.doc(
        "camera.estimate(samples: array) -> ViewEstimate",
        "Unweighted.",
    )
    .register_fn("estimate", |c: &mut ViewCameraRef, s: Array| {
        estimate(c, &s, &Map::new())
    });
    reg.doc("cell.csm_estimate(robot: string, configurations: array, sim: Sim, options: map) -> map", "Each csm camera's view parameters for `robot` (by camera name; () for a camera that saw fewer than 4 of its unique cues) by the staged estimate, from images of its cues taken holding it at each of `configurations` on the simulator: the unique cues first, then the non-unique dots labelled by where those parameters predict them (within `gate` px, default 8), then all of them, flattened when the camera's `distance` is known (`csm_triangulate` and `csm_locate` flatten the pixels they are given the same way). Options: `frames` (images per configuration, default 1), `gate`, `near` ([x, y, z]: an image weighs 1/(1 + (d/near_length)²), d from its cues' centroid), `near_length` (m, default 0.05), `half_life` (s: older images weigh less).")
        .register_fn("csm_estimate", |c: &mut CellRef, r: &str, qs: Array, s: SimRef, m: Map| staged(c, r, &qs, &s, &m));
    reg.doc(
        "cell.csm_estimate(robot: string, configurations: array, sim: Sim) -> map",
        "The same, one image per configuration, unweighted.",
    )
    .register_fn(
        "csm_estimate",
        |c: &mut CellRef, r: &str, qs: Array, s: SimRef| staged(c, r, &qs, &s, &Map::new()),
    );
    reg.doc("cell.csm_locate(body: string, q: Config, views: map, seen: map) -> map", "Where `body` (an object or obstacle) is, from its unique cues seen by the csm cameras: `seen` per camera the cue pixels by name (as `csm_samples` gives them), `views` per camera its estimate. Each cue seen by two cameras or more is triangulated and the body fitted to them from where `q` has it (a rigid fit from three cues, a translation from fewer): #{ pose (the body's, located), motion (from where q has it), std (the 6 deviations of the motion for 1 px of noise: translation, then rotation about the cues' centroid), rms (m), cues (used) }.")
        .register_fn("csm_locate", |c: &mut CellRef, b: &str, q: Config, v: Map, seen: Map| locate_body(c, b, &q, &v, &seen));
    reg.doc("view_estimate.labelled: int", "Non-unique dots labelled and used (by the staged estimate of `csm_estimate`; 0 otherwise).")
        .register_get("labelled", |e: &mut ViewEstimateRef| e.labelled as i64);
    reg.doc(
        "view_estimate.dots: int",
        "Non-unique dots found (by `csm_estimate`).",
    )
    .register_get("dots", |e: &mut ViewEstimateRef| e.dots as i64);
    reg.doc(
        "view_estimate.c: array",
        "The view parameters [C1, ..., C6], C1 ≥ 0.",
    )
    .register_get("c", |e: &mut ViewEstimateRef| floats(&e.e.c.0));
    reg.doc(
        "view_estimate.rms: float",
        "The weighted RMS residual (px).",
    )
    .register_get("rms", |e: &mut ViewEstimateRef| e.e.rms);
    reg.doc(
        "view_estimate.std: array",
        "The predicted standard deviation of each parameter for the residual's own pixel noise.",
    )
    .register_get("std", |e: &mut ViewEstimateRef| floats(&e.e.std));
    reg.doc("view_estimate.iterations: int", "Gauss–Newton iterations.")
        .register_get("iterations", |e: &mut ViewEstimateRef| {
            e.e.iterations as i64
        });
    reg.doc(
        "view_estimate.scale: float",
        "C1² + C2² + C3² + C4²: pixels per unit length.",
    )
    .register_get("scale", |e: &mut ViewEstimateRef| e.e.c.scale());
    reg.doc(
        "view_estimate.project(point: array) -> array",
        "Where the camera sees `point` [x, y, z] (px).",
    )
    .register_fn(
        "project",
        |e: &mut ViewEstimateRef, p: Array| -> Fallible<Array> {
            Ok(floats(e.e.c.project(&vec3(&p, "project")?).as_slice()))
        },
    );
    reg.doc("to_string(view_estimate: ViewEstimate) -> string", "`ViewEstimate: C = [...], rms R px, N Gauss–Newton steps`.")
        .register_fn("to_string", |e: &mut ViewEstimateRef| {
            let c = e.e.c.0;
            format!("ViewEstimate: C = [{:.4}, {:.4}, {:.4}, {:.4}, {:.2}, {:.2}], rms {:.3} px, {} Gauss–Newton step{}", c[0], c[1], c[2], c[3], c[4], c[5], e.e.rms, e.e.iterations, if e.e.iterations == 1 { "" } else { "s" })
        });
    reg.doc("csm_triangulate(views: array, pixels: array) -> map", "The point seen at `pixels[k]` ([x, y]) by the camera of `views[k]` (a ViewEstimate or [C1..C6]), two or more, in one linear step (the orthographic model is affine): #{ point: [x, y, z], std: the standard deviation of each coordinate for 1 px of noise (scale by the pixel noise) }.")
        .register_fn("csm_triangulate", |v: Array, p: Array| triangulate_cue(&v, &p));
    reg.doc("cell.csm_samples(robot: string, configurations: array, sim: Sim) -> map", "Move `robot` through `configurations` (Configs) on the simulator, holding it still at each for a camera frame, and return per csm camera (by name) #{ samples: the robot's unique cues seen, each #{ cue (its name), point (the nominal kinematics'), pixel }, for `camera.estimate`; seen: the other bodies' unique cues in its last image, #{ name: [x, y] }, for `csm_triangulate` }.")
        .register_fn("csm_samples", |c: &mut CellRef, r: &str, qs: Array, s: SimRef| cue_samples(c, r, &qs, &s, &Map::new()));
    reg.doc(
        "cell.csm_samples(robot: string, configurations: array, sim: Sim, options: map) -> map",
        "Options: `frames` (images per configuration, 1 to 100, default 1).",
    )
    .register_fn(
        "csm_samples",
        |c: &mut CellRef, r: &str, qs: Array, s: SimRef, m: Map| cue_samples(c, r, &qs, &s, &m),
    );
    reg.doc("cell.csm_approach(hand: Hand, finger: string, q: Config, sim: Sim, options: map) -> Approach", "Approach the hand's `finger` to its contact at home on the ball from `q`, on the simulator, the way camera-space manipulation does: the arm is moved to `start_gap` from the contact, `samples` poses about it are imaged to fit each csm camera's view parameters (staged: unique cues, then the labelled dots; weighted by nearness to the contact), the ball is located from its cues through them, and the fingertip is servoed in camera space (the images predicted through the parameters, no calibration) along the straight line to the contact, stopping at each of `stops` to image itself and refit. Options: `csm` (false: open loop on the nominal kinematics, the ball where the cell believes it), `stops` (m, decreasing to 0, default 4, 2, 1, 0.3, 0 inch), `start_gap` (m, default 0.15), `samples` (default 12), `spread` (rad, default 0.08), `frames` (per pose, default 3), `gate` (px, default 8), `near` (m, default 0.03), `speed` (m/s, default 0.05), `gain` (1/s, default 20), `seed`.")
        .register_fn("csm_approach", |c: &mut CellRef, h: HandRef, f: &str, q: Config, s: SimRef, m: Map| run_approach(c, &h, f, &q, &s, &m));
    reg.doc("approach.error: float", "The terminal error (m): the real fingertip centre against where it touches the real ball at its contact.")
        .register_get("error", |a: &mut ApproachRef| a.0.error);
    reg.doc("approach.stops: array", "Per stop: #{ gap (planned, m), true_gap (m), error (the real fingertip from where it should be, m), time (s), rms (per camera, px, or () open loop) }.")
        .register_get("stops", |a: &mut ApproachRef| -> Array {
            a.0.stops.iter().map(|s| {
                let mut m = Map::new();
                m.insert("gap".into(), s.gap.into());
                m.insert("true_gap".into(), s.true_gap.into());
                m.insert("error".into(), s.error.into());
                m.insert("time".into(), s.time.into());
                m.insert("rms".into(), s.rms.iter().map(|r| r.map_or(Dynamic::UNIT, Dynamic::from_float)).collect::<Array>().into());
                Dynamic::from_map(m)
            }).collect()
        });
    reg.doc("approach.views: array", "Per csm camera, its final view parameters [C1..C6] (() open loop or for a camera that saw too little of the arm).")
        .register_get("views", |a: &mut ApproachRef| -> Array {
            a.0.views.iter().map(|v| v.as_ref().map_or(Dynamic::UNIT, |v| floats(&v.estimate.c.0).into())).collect()
        });
    reg.doc(
        "approach.labelled: int",
        "Non-unique dots labelled and used in the final fits, all cameras.",
    )
    .register_get("labelled", |a: &mut ApproachRef| {
        a.0.views
            .iter()
            .flatten()
            .map(|v| v.labelled as i64)
            .sum::<i64>()
    });
    reg.doc(
        "approach.centre: array",
        "The ball's centre as located (the arm's nominal frame).",
    )
    .register_get("centre", |a: &mut ApproachRef| {
        floats(a.0.centre.as_slice())
    });
    reg.doc("approach.images: int", "Images of the arm taken.")
        .register_get("images", |a: &mut ApproachRef| a.0.images as i64);
    reg.doc("approach.duration: float", "How long it took (s).")
        .register_get("duration", |a: &mut ApproachRef| a.0.duration);
    reg.doc(
        "to_string(approach: Approach) -> string",
        "`Approach: terminal error E mm after N stops (M images), D s`.",
    )
    .register_fn("to_string", |a: &mut ApproachRef| {
        format!(
            "Approach: terminal error {:.3} mm after {} stops ({} images), {:.1} s",
            a.0.error * 1e3,
            a.0.stops.len(),
            a.0.images,
            a.0.duration
        )
    });
}
