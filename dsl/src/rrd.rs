//! Rerun recordings (`.rrd`) of runs, for the Rerun viewer.
//!
//! Written after the run from its MCAP recording, so the control loop never waits on the
//! Rerun SDK (its batcher and file thread) and a run records nothing it would not have
//! recorded in MCAP. The recording holds, on the `time` timeline (seconds of the run):
//!
//! - `world/<link>`: every moving link's pose, at [`SCENE_RATE`], with its collision
//!   shapes (static, children `world/<link>/<k>`), coloured robot / object / environment;
//! - `plan/<gripper>` and `executed/<gripper>`: the planned and the executed path of each
//!   gripper frame (static line strips, blue and green);
//! - `errors/level <k>/<task>`: each task's error norm at every recorded tick (m or rad);
//! - `log`: segment starts and ends, gripper events, aborts (a text log).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{DVector, Isometry3};
use rerun::{EntityPath, EntityPathPart, RecordingStream};
use serde::Deserialize;
use strata_core::cell::Cell;
use strata_core::graph::Graph;
use strata_core::model::{forward_kinematics, Data, ShapeSpec};
use strata_core::plan::Plan;
use strata_core::record::{Event, JointState, SegmentEvent, TaskError};
use strata_core::Error;

/// Poses of the scene per second of run: a viewer needs no more, and the file stays
/// small (the error series keep every tick).
pub const SCENE_RATE: f64 = 50.0;
/// Samples per second of the planned gripper paths.
const PLAN_RATE: f64 = 100.0;

const ROBOT: [u8; 4] = [170, 174, 186, 255];
const OBJECT: [u8; 4] = [235, 140, 40, 255];
const ENVIRONMENT: [u8; 4] = [150, 122, 92, 255];
const PLANNED: [u8; 4] = [60, 120, 235, 255];
const EXECUTED: [u8; 4] = [40, 190, 90, 255];

/// What a written `.rrd` holds.
#[derive(Debug, Clone, PartialEq)]
pub struct RrdSummary {
    /// The file.
    pub path: PathBuf,
    /// Scene frames written (poses of every moving link at one time).
    pub frames: usize,
    /// Error samples written, over all tasks.
    pub error_samples: usize,
    /// Size of the file (bytes).
    pub bytes: u64,
}

#[derive(Deserialize)]
struct JointStateMsg {
    t: f64,
    position: Vec<f64>,
}

#[derive(Deserialize)]
struct TaskLevelMsg {
    level: usize,
    task: String,
    norm: f64,
}

#[derive(Deserialize)]
struct TaskErrorMsg {
    t: f64,
    levels: Vec<TaskLevelMsg>,
}

#[derive(Deserialize)]
struct SegmentMsg {
    t: f64,
    index: usize,
    edge: String,
    event: String,
    reason: String,
}

#[derive(Deserialize)]
struct EventMsg {
    t: f64,
    level: String,
    text: String,
}

fn fail(path: &Path, message: impl std::fmt::Display) -> Error {
    Error::Record {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

fn entity(parts: &[&str]) -> EntityPath {
    // Parts are taken literally: a link called `ur5/base` stays one part.
    EntityPath::new(parts.iter().map(|p| EntityPathPart::new(*p)).collect())
}

fn transform(pose: &Isometry3<f64>) -> rerun::Transform3D {
    let t = pose.translation.vector;
    let q = pose.rotation.coords;
    rerun::Transform3D::from_translation_rotation(
        [t.x as f32, t.y as f32, t.z as f32],
        rerun::Quaternion::from_xyzw([q.x as f32, q.y as f32, q.z as f32, q.w as f32]),
    )
}

/// Write `out` from the MCAP recording `mcap` of a run of `plan` in `cell`.
pub fn write(
    cell: &Cell,
    graph: &Graph,
    plan: &Plan,
    mcap: &Path,
    out: &Path,
) -> strata_core::Result<RrdSummary> {
    let bytes = std::fs::read(mcap).map_err(|e| fail(mcap, format!("cannot read: {e}")))?;
    let stream =
        mcap::MessageStream::new(&bytes).map_err(|e| fail(mcap, format!("not MCAP: {e}")))?;
    let rec = rerun::RecordingStreamBuilder::new("strata")
        .save(out)
        .map_err(|e| fail(out, format!("cannot create: {e}")))?;
    let r = |e: rerun::RecordingStreamError| fail(out, e);
    let model = &cell.model;
    let mut data = Data::new(model);

    let moving = log_scene(&rec, cell, &plan.at(cell, 0.0), &mut data).map_err(r)?;

    // The planned gripper paths.
    let tool_points = |data: &Data| -> Vec<[f32; 3]> {
        graph
            .grippers
            .iter()
            .map(|g| {
                let p = (data.pose(g.link) * g.frame).translation.vector;
                [p.x as f32, p.y as f32, p.z as f32]
            })
            .collect()
    };
    let mut planned: Vec<Vec<[f32; 3]>> = vec![Vec::new(); graph.grippers.len()];
    let duration = plan.duration();
    let samples = (duration * PLAN_RATE).ceil().max(1.0) as usize;
    for i in 0..=samples {
        let t = duration * i as f64 / samples as f64;
        forward_kinematics(model, &mut data, &plan.at(cell, t));
        for (g, p) in tool_points(&data).into_iter().enumerate() {
            planned[g].push(p);
        }
    }

    // The run.
    let mut executed: Vec<Vec<[f32; 3]>> = vec![Vec::new(); graph.grippers.len()];
    let mut next_frame = 0.0;
    let (mut frames, mut error_samples) = (0, 0);
    let mut q = DVector::zeros(model.nq());
    for m in stream {
        let m = m.map_err(|e| fail(mcap, format!("damaged: {e}")))?;
        let json = |what: &str| fail(mcap, format!("a {what} message that is not valid"));
        match m.channel.topic.as_str() {
            JointState::TOPIC => {
                let s: JointStateMsg =
                    serde_json::from_slice(&m.data).map_err(|_| json("joint state"))?;
                if s.position.len() != model.nq() || s.t < next_frame {
                    continue;
                }
                next_frame = s.t + 1.0 / SCENE_RATE;
                q.copy_from_slice(&s.position);
                log_links(&rec, model, &mut data, &moving, s.t, &q).map_err(r)?;
                for (g, p) in tool_points(&data).into_iter().enumerate() {
                    executed[g].push(p);
                }
                frames += 1;
            }
            TaskError::TOPIC => {
                let e: TaskErrorMsg =
                    serde_json::from_slice(&m.data).map_err(|_| json("task error"))?;
                rec.set_duration_secs("time", e.t);
                for l in &e.levels {
                    let level = format!("level {}", l.level);
                    rec.log(
                        entity(&["errors", &level, &l.task]),
                        &rerun::Scalars::single(l.norm),
                    )
                    .map_err(r)?;
                    error_samples += 1;
                }
            }
            SegmentEvent::TOPIC => {
                let s: SegmentMsg = serde_json::from_slice(&m.data).map_err(|_| json("segment"))?;
                rec.set_duration_secs("time", s.t);
                let mut text = format!("segment {} {}: {}", s.index, s.event, s.edge);
                if !s.reason.is_empty() {
                    text.push_str(&format!(" ({})", s.reason));
                }
                rec.log("log", &rerun::TextLog::new(text)).map_err(r)?;
            }
            Event::TOPIC => {
                let e: EventMsg = serde_json::from_slice(&m.data).map_err(|_| json("event"))?;
                rec.set_duration_secs("time", e.t);
                let level = match e.level.as_str() {
                    "error" => rerun::TextLogLevel::ERROR,
                    "warn" => rerun::TextLogLevel::WARN,
                    _ => rerun::TextLogLevel::INFO,
                };
                rec.log("log", &rerun::TextLog::new(e.text).with_level(level))
                    .map_err(r)?;
            }
            _ => {}
        }
    }
    for (g, gripper) in graph.grippers.iter().enumerate() {
        for (root, path, colour) in [
            ("plan", &planned[g], PLANNED),
            ("executed", &executed[g], EXECUTED),
        ] {
            if path.len() > 1 {
                rec.log_static(
                    entity(&[root, &gripper.name]),
                    &rerun::LineStrips3D::new([path.clone()])
                        .with_colors([rerun::Color::from_unmultiplied_rgba(
                            colour[0], colour[1], colour[2], colour[3],
                        )])
                        .with_radii([0.002f32]),
                )
                .map_err(r)?;
            }
        }
    }
    close(rec, out, frames, error_samples)
}

/// Flushes `rec` to `out` and says what it holds.
fn close(
    rec: RecordingStream,
    out: &Path,
    frames: usize,
    error_samples: usize,
) -> strata_core::Result<RrdSummary> {
    rec.flush_blocking()
        .map_err(|e| fail(out, format!("cannot finish: {e}")))?;
    drop(rec);
    let bytes = std::fs::metadata(out)
        .map_err(|e| fail(out, format!("not written: {e}")))?
        .len();
    Ok(RrdSummary {
        path: out.to_path_buf(),
        frames,
        error_samples,
        bytes,
    })
}

/// The scene, once: every link's collision shapes (static, coloured robot / object /
/// environment) and the poses of the links that never move (at `q`). Returns which links
/// move.
fn log_scene(
    rec: &RecordingStream,
    cell: &Cell,
    q: &DVector<f64>,
    data: &mut Data,
) -> rerun::RecordingStreamResult<Vec<bool>> {
    let model = &cell.model;
    let object_links: Vec<usize> = cell.objects.iter().map(|o| o.link).collect();
    // Robot links are named `robot/link` in the cell.
    let robot_links: Vec<String> = cell
        .robots
        .iter()
        .flat_map(|r| r.links.iter().map(move |l| format!("{}/{l}", r.name)))
        .collect();
    let moving: Vec<bool> = (0..model.links().len())
        .map(|l| model.link_moves(l))
        .collect();
    rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
    for (l, link) in model.links().iter().enumerate() {
        let colour = if object_links.contains(&l) {
            OBJECT
        } else if robot_links.contains(&link.name) {
            ROBOT
        } else {
            ENVIRONMENT
        };
        for (k, g) in model.geometries.iter().filter(|g| g.link == l).enumerate() {
            let path = entity(&["world", &link.name, &k.to_string()]);
            rec.log_static(path.clone(), &transform(&g.origin))?;
            log_shape(rec, path, g, colour)?;
        }
    }
    forward_kinematics(model, data, q);
    for (l, link) in model.links().iter().enumerate() {
        if !moving[l] {
            rec.log_static(entity(&["world", &link.name]), &transform(data.pose(l)))?;
        }
    }
    Ok(moving)
}

/// The moving links' poses at `q`, at run time `t`.
fn log_links(
    rec: &RecordingStream,
    model: &strata_core::model::Model,
    data: &mut Data,
    moving: &[bool],
    t: f64,
    q: &DVector<f64>,
) -> rerun::RecordingStreamResult<()> {
    forward_kinematics(model, data, q);
    rec.set_duration_secs("time", t);
    for (l, link) in model.links().iter().enumerate() {
        if moving[l] {
            rec.log(entity(&["world", &link.name]), &transform(data.pose(l)))?;
        }
    }
    Ok(())
}

#[derive(Deserialize)]
struct PictureMsg {
    frame_id: String,
    data: String,
}

#[derive(Deserialize)]
struct Point2Msg {
    x: f64,
    y: f64,
}

#[derive(Deserialize)]
struct ColourMsg {
    r: f64,
    g: f64,
    b: f64,
    a: f64,
}

#[derive(Deserialize)]
struct CircleMsg {
    position: Point2Msg,
    diameter: f64,
    thickness: f64,
    outline_color: ColourMsg,
}

#[derive(Deserialize)]
struct OutlineMsg {
    points: Vec<Point2Msg>,
    thickness: f64,
    outline_color: ColourMsg,
}

#[derive(Deserialize)]
struct AnnotationsMsg {
    circles: Vec<CircleMsg>,
    points: Vec<OutlineMsg>,
}

#[derive(Deserialize)]
struct CalibrationMsg {
    frame_id: String,
    width: u32,
    height: u32,
    #[serde(rename = "K")]
    k: [f64; 9],
}

#[derive(Deserialize)]
struct VergenceMsg {
    t: f64,
    target: Option<[f64; 3]>,
    estimate: [f64; 3],
    fitness: f64,
    hand: [f64; 3],
    gaze: Option<[f64; 3]>,
    position_error: Option<f64>,
    orientation_error: Option<f64>,
}

/// Write `out` from the MCAP recording `mcap` of an eye-vergence run in `cell` (see the
/// book's "Pose tracking and eye-vergence"). On the `time` timeline:
///
/// - `world/<link>`: the robot, as in [`write`];
/// - `world/<camera>/image`: each camera's pinhole (so the picture stands in the 3D view
///   at the camera) and its pictures, with `model`, the estimated spheres' outlines in
///   their colours, and `truth`, the true ones in white;
/// - `plots/x`, `plots/y`, `plots/z`: the target's, the estimate's, the end effector's
///   and the gazing point's positions along each world axis (m): the frequency
///   response's signals, one plot per axis;
/// - `tracker/position_error` (m), `tracker/orientation_error` (rad), `tracker/fitness`.
pub fn write_vergence(cell: &Cell, mcap: &Path, out: &Path) -> strata_core::Result<RrdSummary> {
    use strata_core::exec::vergence::VergenceFrame;
    let bytes = std::fs::read(mcap).map_err(|e| fail(mcap, format!("cannot read: {e}")))?;
    let stream =
        mcap::MessageStream::new(&bytes).map_err(|e| fail(mcap, format!("not MCAP: {e}")))?;
    let rec = rerun::RecordingStreamBuilder::new("strata")
        .save(out)
        .map_err(|e| fail(out, format!("cannot create: {e}")))?;
    let r = |e: rerun::RecordingStreamError| fail(out, e);
    let model = &cell.model;
    let mut data = Data::new(model);
    let moving = log_scene(&rec, cell, &cell.default_q, &mut data).map_err(r)?;
    let (mut frames, mut error_samples) = (0, 0);
    let mut q = DVector::zeros(model.nq());
    // Per camera topic, its frame, once its first picture or calibration is read.
    let mut frame_of: BTreeMap<String, String> = BTreeMap::new();
    let mut calibrated: Vec<String> = Vec::new();
    let mut now = 0.0;
    let base = |topic: &str| topic.rsplit_once('/').map(|(b, _)| b.to_string());
    for m in stream {
        let m = m.map_err(|e| fail(mcap, format!("damaged: {e}")))?;
        let json = |what: &str| fail(mcap, format!("a {what} message that is not valid"));
        let topic = m.channel.topic.as_str();
        if topic == JointState::TOPIC {
            let s: JointStateMsg =
                serde_json::from_slice(&m.data).map_err(|_| json("joint state"))?;
            if s.position.len() != model.nq() {
                continue;
            }
            q.copy_from_slice(&s.position);
            log_links(&rec, model, &mut data, &moving, s.t, &q).map_err(r)?;
            frames += 1;
        } else if topic == VergenceFrame::TOPIC {
            let v: VergenceMsg = serde_json::from_slice(&m.data).map_err(|_| json("vergence"))?;
            now = v.t;
            rec.set_duration_secs("time", v.t);
            for (k, axis) in ["x", "y", "z"].iter().enumerate() {
                for (name, p) in [
                    ("target", v.target),
                    ("estimate", Some(v.estimate)),
                    ("hand", Some(v.hand)),
                    ("gaze", v.gaze),
                ] {
                    if let Some(p) = p {
                        rec.log(
                            entity(&["plots", axis, name]),
                            &rerun::Scalars::single(p[k]),
                        )
                        .map_err(r)?;
                        error_samples += 1;
                    }
                }
            }
            for (name, x) in [
                ("position_error", v.position_error),
                ("orientation_error", v.orientation_error),
                ("fitness", Some(v.fitness)),
            ] {
                if let Some(x) = x {
                    rec.log(entity(&["tracker", name]), &rerun::Scalars::single(x))
                        .map_err(r)?;
                }
            }
        } else if topic.starts_with("/stereo/") && topic.ends_with("/calibration") {
            let c: CalibrationMsg =
                serde_json::from_slice(&m.data).map_err(|_| json("camera calibration"))?;
            if !calibrated.contains(&c.frame_id) {
                // The annotations' coordinates: a pixel's centre at half-integers.
                let pinhole = rerun::Pinhole::from_focal_length_and_resolution(
                    [c.k[0] as f32, c.k[4] as f32],
                    [c.width as f32, c.height as f32],
                )
                .with_principal_point([c.k[2] as f32 + 0.5, c.k[5] as f32 + 0.5]);
                rec.log_static(entity(&["world", &c.frame_id, "image"]), &pinhole)
                    .map_err(r)?;
                calibrated.push(c.frame_id.clone());
            }
            if let Some(b) = base(topic) {
                frame_of.insert(b, c.frame_id);
            }
        } else if topic.starts_with("/stereo/") && topic.ends_with("/image") {
            let p: PictureMsg = serde_json::from_slice(&m.data).map_err(|_| json("picture"))?;
            let jpeg = base64_decode(&p.data).ok_or_else(|| json("picture (its base64)"))?;
            // A picture belongs to the frame whose signals were written just before it.
            rec.set_duration_secs("time", now);
            rec.log(
                entity(&["world", &p.frame_id, "image"]),
                &rerun::EncodedImage::from_file_contents(jpeg),
            )
            .map_err(r)?;
            if let Some(b) = base(topic) {
                frame_of.insert(b, p.frame_id);
            }
        } else if topic.starts_with("/stereo/") && topic.ends_with("/annotations") {
            let a: AnnotationsMsg =
                serde_json::from_slice(&m.data).map_err(|_| json("image annotations"))?;
            let Some(frame) = base(topic).and_then(|b| frame_of.get(&b).cloned()) else {
                continue;
            };
            rec.set_duration_secs("time", now);
            // The estimate's outlines are drawn 2 px thick, the truth's 1 px.
            for (name, estimate) in [("truth", false), ("model", true)] {
                let mut strips: Vec<Vec<[f32; 2]>> = Vec::new();
                let mut colours: Vec<rerun::Color> = Vec::new();
                let colour = |o: &ColourMsg| {
                    let u = |x: f64| (x.clamp(0.0, 1.0) * 255.0).round() as u8;
                    rerun::Color::from_unmultiplied_rgba(u(o.r), u(o.g), u(o.b), u(o.a))
                };
                for c in a.circles.iter().filter(|c| (c.thickness > 1.5) == estimate) {
                    let rad = 0.5 * c.diameter;
                    strips.push(
                        (0..=32)
                            .map(|k| {
                                let a = std::f64::consts::TAU * k as f64 / 32.0;
                                [
                                    (c.position.x + rad * a.cos()) as f32,
                                    (c.position.y + rad * a.sin()) as f32,
                                ]
                            })
                            .collect(),
                    );
                    colours.push(colour(&c.outline_color));
                }
                for o in a.points.iter().filter(|o| (o.thickness > 1.5) == estimate) {
                    let mut strip: Vec<[f32; 2]> =
                        o.points.iter().map(|p| [p.x as f32, p.y as f32]).collect();
                    if let Some(&first) = strip.first() {
                        strip.push(first);
                    }
                    strips.push(strip);
                    colours.push(colour(&o.outline_color));
                }
                rec.log(
                    entity(&["world", &frame, "image", name]),
                    &rerun::LineStrips2D::new(strips).with_colors(colours),
                )
                .map_err(r)?;
            }
        }
    }
    close(rec, out, frames, error_samples)
}

/// RFC 4648 base64 (with padding), `None` on a character outside it.
fn base64_decode(s: &str) -> Option<Vec<u8>> {
    let value = |c: u8| -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        } as u32)
    };
    let mut out = Vec::with_capacity(s.len() / 4 * 3);
    for chunk in s.as_bytes().chunks(4) {
        let n = chunk.iter().filter(|&&c| c != b'=').count();
        if n < 2 {
            return None;
        }
        let mut acc = 0u32;
        for (i, &c) in chunk.iter().enumerate() {
            let v = if c == b'=' { 0 } else { value(c)? };
            acc |= v << (18 - 6 * i);
        }
        out.extend_from_slice(&acc.to_be_bytes()[1..n]);
    }
    Some(out)
}

fn log_shape(
    rec: &RecordingStream,
    path: EntityPath,
    g: &strata_core::model::Geometry,
    colour: [u8; 4],
) -> rerun::RecordingStreamResult<()> {
    let c = rerun::Color::from_unmultiplied_rgba(colour[0], colour[1], colour[2], colour[3]);
    match &g.spec {
        ShapeSpec::Box { size } => rec.log_static(
            path,
            &rerun::Boxes3D::from_sizes([[size[0] as f32, size[1] as f32, size[2] as f32]])
                .with_colors([c])
                .with_fill_mode(rerun::FillMode::Solid),
        ),
        ShapeSpec::Cylinder { radius, length } => rec.log_static(
            path,
            &rerun::Cylinders3D::from_lengths_and_radii([*length as f32], [*radius as f32])
                .with_colors([c])
                .with_fill_mode(rerun::FillMode::Solid),
        ),
        ShapeSpec::Sphere { radius } => rec.log_static(
            path,
            &rerun::Ellipsoids3D::from_radii([*radius as f32])
                .with_colors([c])
                .with_fill_mode(rerun::FillMode::Solid),
        ),
        ShapeSpec::Mesh { .. } => match g.hull_triangles() {
            Some(mesh) => rec.log_static(
                path,
                &rerun::Mesh3D::new(
                    mesh.vertices
                        .iter()
                        .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]),
                )
                .with_triangle_indices(mesh.triangles)
                .with_albedo_factor(
                    rerun::datatypes::Rgba32::from_unmultiplied_rgba(
                        colour[0], colour[1], colour[2], colour[3],
                    ),
                ),
            ),
            None => Ok(()),
        },
    }
}

/// Rows logged per entity path in an `.rrd` file, read back with Rerun's own decoder
/// (what a viewer would load).
pub fn read_rows(path: &Path) -> strata_core::Result<BTreeMap<String, usize>> {
    use rerun::log::{Chunk, LogMsg};
    let file = std::fs::File::open(path).map_err(|e| fail(path, format!("cannot read: {e}")))?;
    let mut rows = BTreeMap::new();
    let decoder = re_log_encoding::Decoder::<LogMsg>::decode_lazy(std::io::BufReader::new(file));
    for msg in decoder {
        let msg = msg.map_err(|e| fail(path, format!("not a Rerun recording: {e}")))?;
        if let LogMsg::ArrowMsg(_, arrow) = msg {
            let chunk = Chunk::from_arrow_msg(&arrow)
                .map_err(|e| fail(path, format!("damaged chunk: {e}")))?;
            *rows.entry(chunk.entity_path().to_string()).or_insert(0) += chunk.num_rows();
        }
    }
    Ok(rows)
}
