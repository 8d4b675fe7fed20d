//! A run's Foxglove channels: the cell as a TF tree and a 3D scene, the log, the camera
//! sightings, and the robots' URDFs.
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransforms` | every link in its parent link (the tree's root is `world`), and every camera frame in its link, at [`SCENE_RATE`] |
//! | `/scene/shapes` | `foxglove.SceneUpdate` | each link's collision shapes, once, locked to the link's frame: robots grey, objects orange, the environment brown |
//! | `/scene/planned` | `foxglove.SceneUpdate` | the planned path of each gripper frame (blue lines in `world`), once |
//! | `/scene/executed` | `foxglove.SceneUpdate` | the path each gripper frame took (green), in pieces of [`PIECE`] scene ticks |
//! | `/log` | `foxglove.Log` | segment starts and ends, gripper events, aborts |
//! | `/sightings/<camera>` | `foxglove.PosesInFrame` | the bodies one exposure of a camera saw, in the camera's frame |
//! | `/sightings/<camera>/<link>` | `foxglove.PoseInFrame` | one body as a camera saw it |
//! | `/<robot>/robot_description` | `std_msgs/String` | the robot's URDF, once, for Foxglove's URDF layer (frame prefix `<robot>/`) |
//!
//! The URDFs are also attachments of the file (`<robot>.urdf`), and the metadata record
//! `strata` gives their paths.

use std::collections::BTreeMap;

use nalgebra::Isometry3;

use super::foxglove::{
    Color, CubePrimitive, CylinderPrimitive, FrameTransform, LinePrimitive, Log, LogLevel, Pose,
    PoseInFrame, PosesInFrame, RobotDescription, SceneEntity, SceneUpdate, SpherePrimitive, Time,
    TriangleListPrimitive, Vector3,
};
use super::{ChannelId, Recorder};
use crate::cell::Cell;
use crate::graph::Graph;
use crate::model::{forward_kinematics, Data, Model, ShapeSpec};
use crate::plan::Plan;
use crate::vision::{Sensors, Sighting};
use crate::Result;

/// Scene ticks (transforms of every frame, points of the executed paths) per second of
/// run: a viewer needs no more, and the file stays small. The first control tick is one.
pub const SCENE_RATE: f64 = 50.0;
/// Samples per second of the planned gripper paths.
const PLAN_RATE: f64 = 100.0;
/// Scene ticks per piece of an executed path: a piece is written when it is full, and at
/// the end of each segment.
pub const PIECE: usize = 10;

const ROBOT: Color = rgb(170, 174, 186);
const OBJECT: Color = rgb(235, 140, 40);
const ENVIRONMENT: Color = rgb(150, 122, 92);
const PLANNED: Color = rgb(60, 120, 235);
const EXECUTED: Color = rgb(40, 190, 90);

const fn rgb(r: u8, g: u8, b: u8) -> Color {
    Color {
        r: r as f64 / 255.0,
        g: g as f64 / 255.0,
        b: b as f64 / 255.0,
        a: 1.0,
    }
}

/// The topics of a run's Foxglove channels (see the module's table).
pub mod topic {
    /// The TF tree.
    pub const TF: &str = "/tf";
    /// Collision shapes.
    pub const SHAPES: &str = "/scene/shapes";
    /// Planned gripper paths.
    pub const PLANNED: &str = "/scene/planned";
    /// Executed gripper paths.
    pub const EXECUTED: &str = "/scene/executed";
    /// The log.
    pub const LOG: &str = "/log";
}

/// The frame name of camera `name` in the TF tree.
pub fn camera_frame(name: &str) -> String {
    format!("camera/{name}")
}

/// A camera frame of the TF tree: fixed on a link.
struct CameraFrame {
    frame: String,
    link: usize,
    offset: Isometry3<f64>,
}

/// A run's Foxglove channels on one recorder, and what writing them needs between ticks.
pub struct SceneChannels<'a> {
    cell: &'a Cell,
    graph: &'a Graph,
    tf: ChannelId,
    executed: ChannelId,
    log: ChannelId,
    /// Per camera: its exposures.
    exposures: Vec<ChannelId>,
    /// Per camera and link (`camera * links + link`): the link's sightings, when it has tags.
    sightings: Vec<Option<ChannelId>>,
    cameras: Vec<CameraFrame>,
    /// Parent link of each link (`None`: the root).
    parents: Vec<Option<usize>>,
    data: Data,
    next_tick: f64,
    /// The current piece of each gripper's executed path, its number, its scene ticks.
    piece: Vec<Vec<Vector3>>,
    pieces: usize,
    // Which registration on the recorder this is, and its run time.
    scene_run: usize,
    start: f64,
    piece_ticks: usize,
    poses: Vec<Pose>,
}

impl std::fmt::Debug for SceneChannels<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SceneChannels")
            .field("cell", &self.cell.name)
            .field("next_tick", &self.next_tick)
            .finish_non_exhaustive()
    }
}

/// `Serialize` for one `/tf` message, computed while it is written: no list of transforms
/// is built.
struct Transforms<'s, 'a> {
    model: &'s Model,
    scene: &'s SceneChannels<'a>,
    time: Time,
}

impl serde::Serialize for Transforms<'_, '_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::{SerializeSeq, SerializeStruct};
        struct List<'t, 'a>(&'t Transforms<'t, 'a>);
        impl serde::Serialize for List<'_, '_> {
            fn serialize<S: serde::Serializer>(
                &self,
                s: S,
            ) -> std::result::Result<S::Ok, S::Error> {
                let Transforms { model, scene, time } = self.0;
                let links = model.links();
                let poses = &scene.data.link_poses;
                let mut seq = s.serialize_seq(None)?;
                for (l, parent) in scene.parents.iter().enumerate() {
                    if let Some(p) = *parent {
                        let rel = poses[p].inverse() * poses[l];
                        let name = &links[l].name;
                        seq.serialize_element(&FrameTransform::new(
                            *time,
                            &links[p].name,
                            name,
                            &rel,
                        ))?;
                    }
                }
                for c in &scene.cameras {
                    seq.serialize_element(&FrameTransform::new(
                        *time,
                        &links[c.link].name,
                        &c.frame,
                        &c.offset,
                    ))?;
                }
                seq.end()
            }
        }
        let mut st = s.serialize_struct("FrameTransforms", 1)?;
        st.serialize_field("transforms", &List(self))?;
        st.end()
    }
}

impl<'a> SceneChannels<'a> {
    /// Registers the channels of a run of `plan` in `cell` on `rec`, and writes at run time
    /// `start` what does not change: the collision shapes, the planned paths, the URDFs. A
    /// run planned again after a hand-back registers again from its own start: its cell
    /// and plan replace the ones before.
    pub fn register(
        rec: &mut Recorder,
        cell: &'a Cell,
        graph: &'a Graph,
        plan: &Plan,
        sensors: &Sensors,
        start: f64,
    ) -> Result<Self> {
        let model = &cell.model;
        let n_links = model.links().len();
        // Registered again: the URDFs and the metadata are in the file already, and the
        // executed path's pieces are named apart from the earlier runs'.
        let again = rec.has_channel(topic::TF);
        let scene_run = rec.next_scene();
        let tf = rec.channel(
            topic::TF,
            super::foxglove::FrameTransforms::SCHEMA_NAME,
            &super::foxglove::FrameTransforms::schema(),
        )?;
        let scene = SceneUpdate::schema();
        let shapes = rec.channel(topic::SHAPES, SceneUpdate::SCHEMA_NAME, &scene)?;
        let planned = rec.channel(topic::PLANNED, SceneUpdate::SCHEMA_NAME, &scene)?;
        let executed = rec.channel(topic::EXECUTED, SceneUpdate::SCHEMA_NAME, &scene)?;
        let log = rec.channel(topic::LOG, Log::SCHEMA_NAME, &Log::schema())?;
        let mut exposures = Vec::new();
        let mut sightings = vec![None; sensors.cameras.len() * n_links];
        let (poses_schema, pose_schema) = (PosesInFrame::schema(), PoseInFrame::schema());
        for (c, camera) in sensors.cameras.iter().enumerate() {
            let base = format!("/sightings/{}", camera.name);
            exposures.push(rec.channel(&base, PosesInFrame::SCHEMA_NAME, &poses_schema)?);
            for tag in &sensors.tags {
                let slot = c * n_links + tag.link;
                if tag.link < n_links && sightings[slot].is_none() {
                    let topic = format!("{base}/{}", model.links()[tag.link].name);
                    sightings[slot] =
                        Some(rec.channel(&topic, PoseInFrame::SCHEMA_NAME, &pose_schema)?);
                }
            }
        }
        let parents = link_parents(model);
        let cameras = sensors
            .cameras
            .iter()
            .filter(|c| c.link < n_links)
            .map(|c| CameraFrame {
                frame: camera_frame(&c.name),
                link: c.link,
                offset: c.offset,
            })
            .collect();
        let scene = SceneChannels {
            cell,
            graph,
            tf,
            executed,
            log,
            exposures,
            sightings,
            cameras,
            parents,
            data: Data::new(model),
            next_tick: 0.0,
            piece: vec![Vec::new(); graph.grippers.len()],
            pieces: 0,
            scene_run,
            start,
            piece_ticks: 0,
            poses: Vec::new(),
        };
        let at = rec.log_time(start);
        let start = Time::from_ns(at);
        let entities = scene.shapes(start);
        rec.write(
            shapes,
            at,
            &SceneUpdate {
                deletions: Default::default(),
                entities: &entities,
            },
        )?;
        let entities = scene.planned(plan, start);
        rec.write(
            planned,
            at,
            &SceneUpdate {
                deletions: Default::default(),
                entities: &entities,
            },
        )?;
        if !again {
            scene.robots(rec, at)?;
        }
        Ok(scene)
    }

    /// Whether run time `t` is a scene tick: the first tick, then [`SCENE_RATE`] a second.
    pub fn due(&self, t: f64) -> bool {
        t >= self.next_tick - 1e-9
    }

    /// A scene tick at run time `t` with the cell at `q`: the transforms of every frame,
    /// the grippers' positions on their executed paths.
    pub fn tick(&mut self, rec: &mut Recorder, t: f64, q: &nalgebra::DVector<f64>) -> Result<()> {
        let cell = self.cell;
        let model = &cell.model;
        forward_kinematics(model, &mut self.data, q);
        let log_time = rec.log_time(t);
        rec.write(
            self.tf,
            log_time,
            &Transforms {
                model,
                scene: &*self,
                time: Time::from_ns(log_time),
            },
        )?;
        for (g, gripper) in self.graph.grippers.iter().enumerate() {
            let p = (self.data.pose(gripper.link) * gripper.frame)
                .translation
                .vector;
            self.piece[g].push(p.into());
        }
        self.piece_ticks += 1;
        if self.piece_ticks >= PIECE {
            self.flush_paths(rec, t)?;
        }
        // Ticks at multiples of the period, whatever the control rate; in closed form, as
        // a robot's clock starts far from 0 (ROS time is Unix time).
        if self.next_tick <= t + 1e-9 {
            let period = 1.0 / SCENE_RATE;
            self.next_tick = ((t + 1e-9) / period).floor() * period + period;
        }
        Ok(())
    }

    /// Writes the executed paths' current pieces (at a segment's end: they show up to it).
    pub fn flush_paths(&mut self, rec: &mut Recorder, t: f64) -> Result<()> {
        if self.piece.iter().all(|p| p.len() < 2) {
            return Ok(());
        }
        let stamp = Time::from_ns(rec.log_time(t));
        let entities: Vec<SceneEntity> = self
            .graph
            .grippers
            .iter()
            .zip(&self.piece)
            .filter(|(_, p)| p.len() >= 2)
            .map(|(g, p)| {
                let mut e = SceneEntity::new(
                    stamp,
                    crate::cell::WORLD,
                    &if self.scene_run == 0 {
                        format!("{}/{}", g.name, self.pieces)
                    } else {
                        format!("{}/{}.{}", g.name, self.scene_run, self.pieces)
                    },
                    false,
                );
                e.lines.push(strip(p.clone(), EXECUTED));
                e
            })
            .collect();
        rec.write(
            self.executed,
            rec.log_time(t),
            &SceneUpdate {
                deletions: Default::default(),
                entities: &entities,
            },
        )?;
        // The next piece starts where this one ends, so the path has no gaps.
        for p in &mut self.piece {
            if let Some(&last) = p.last() {
                p.clear();
                p.push(last);
            }
        }
        self.pieces += 1;
        self.piece_ticks = 0;
        Ok(())
    }

    /// A line of the log panel, from `name` (`segment`, `gripper`, `run`).
    pub fn log(
        &self,
        rec: &mut Recorder,
        t: f64,
        level: LogLevel,
        name: &str,
        message: &str,
    ) -> Result<()> {
        let log_time = rec.log_time(t);
        rec.write(
            self.log,
            log_time,
            &Log {
                timestamp: Time::from_ns(log_time),
                level,
                message,
                name,
                file: "",
                line: 0,
            },
        )
    }

    /// The sightings that arrived in a tick: each on its body's channel, and each
    /// exposure's together, in the camera's frame, stamped with the exposure time and
    /// logged when they became available.
    pub fn sightings(&mut self, rec: &mut Recorder, arrived: &[Sighting]) -> Result<()> {
        let n_links = self.cell.model.links().len();
        for (i, s) in arrived.iter().enumerate() {
            let Some(camera) = self.cameras.get(s.camera) else {
                continue;
            };
            let frame = camera.frame.as_str();
            let stamp = Time::from_ns(rec.log_time(s.time));
            let at = rec.log_time(s.available);
            let pose = Pose::from(&s.pose);
            if let Some(Some(ch)) = self.sightings.get(s.camera * n_links + s.link) {
                rec.write(
                    *ch,
                    at,
                    &PoseInFrame {
                        timestamp: stamp,
                        frame_id: frame,
                        pose,
                    },
                )?;
            }
            // An exposure is written with its first sighting in the list.
            let same = |o: &Sighting| o.camera == s.camera && o.time == s.time;
            if arrived[..i].iter().any(same) {
                continue;
            }
            self.poses.clear();
            self.poses.extend(
                arrived[i..]
                    .iter()
                    .filter(|o| same(o))
                    .map(|o| Pose::from(&o.pose)),
            );
            if let Some(&ch) = self.exposures.get(s.camera) {
                rec.write(
                    ch,
                    at,
                    &PosesInFrame {
                        timestamp: stamp,
                        frame_id: frame,
                        poses: &self.poses,
                    },
                )?;
            }
        }
        Ok(())
    }

    /// Every link's collision shapes, one entity per link locked to its frame.
    fn shapes(&self, stamp: Time) -> Vec<SceneEntity> {
        shape_entities(self.cell, stamp)
    }

    /// The planned path of each gripper frame, sampled at [`PLAN_RATE`].
    fn planned(&self, plan: &Plan, stamp: Time) -> Vec<SceneEntity> {
        let model = &self.cell.model;
        let mut data = Data::new(model);
        let mut paths = vec![Vec::new(); self.graph.grippers.len()];
        let duration = plan.duration();
        let samples = (duration * PLAN_RATE).ceil().max(1.0) as usize;
        for i in 0..=samples {
            let t = duration * i as f64 / samples as f64;
            forward_kinematics(model, &mut data, &plan.at(self.cell, t));
            for (g, gripper) in self.graph.grippers.iter().enumerate() {
                paths[g].push(
                    (data.pose(gripper.link) * gripper.frame)
                        .translation
                        .vector
                        .into(),
                );
            }
        }
        self.graph
            .grippers
            .iter()
            .zip(paths)
            .map(|(g, points)| {
                let mut e = SceneEntity::new(stamp, crate::cell::WORLD, &g.name, false);
                e.lines.push(strip(points, PLANNED));
                e
            })
            .collect()
    }

    /// Each robot's URDF: an attachment, a message for Foxglove's URDF layer, its path in
    /// the metadata. A URDF that cannot be read any more is a warning in the log.
    fn robots(&self, rec: &mut Recorder, at: u64) -> Result<()> {
        let mut meta = BTreeMap::new();
        meta.insert("cell".to_string(), self.cell.name.clone());
        meta.insert("start_unix_ns".to_string(), rec.start_ns().to_string());
        let schema = RobotDescription::schema();
        for robot in &self.cell.robots {
            let path = std::fs::canonicalize(&robot.source).unwrap_or(robot.source.clone());
            meta.insert(format!("{}/urdf", robot.name), path.display().to_string());
            meta.insert(
                format!("{}/frame_prefix", robot.name),
                format!("{}/", robot.name),
            );
            let text = match std::fs::read_to_string(&path) {
                Ok(text) => text,
                Err(e) => {
                    let why = format!(
                        "robot `{}`: URDF {} not attached: {e}",
                        robot.name,
                        path.display()
                    );
                    self.log(rec, self.start, LogLevel::Warning, "record", &why)?;
                    continue;
                }
            };
            let topic = format!("/{}/robot_description", robot.name);
            let ch = rec.channel(&topic, RobotDescription::SCHEMA_NAME, &schema)?;
            rec.write(ch, at, &RobotDescription { data: &text })?;
            rec.attach(
                &format!("{}.urdf", robot.name),
                "application/xml",
                text.into_bytes(),
            )?;
        }
        rec.metadata("strata", meta)
    }
}

fn strip(points: Vec<Vector3>, color: Color) -> LinePrimitive {
    LinePrimitive {
        kind: 0,
        pose: Pose::from(&Isometry3::identity()),
        thickness: 0.004,
        scale_invariant: false,
        points,
        color,
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

/// The parent link of each link of `model` (`None`: the root), as the TF tree has them.
pub(crate) fn link_parents(model: &Model) -> Vec<Option<usize>> {
    model
        .links()
        .iter()
        .map(|l| {
            l.parent_joint
                .and_then(|j| model.joints().get(j))
                .map(|j| j.parent)
        })
        .collect()
}

/// Every link of `cell` with its collision shapes, one entity per link locked to its
/// frame: robots grey, objects orange, the environment brown.
pub(crate) fn shape_entities(cell: &Cell, stamp: Time) -> Vec<SceneEntity> {
    let model = &cell.model;
    let object_links: Vec<usize> = cell.objects.iter().map(|o| o.link).collect();
    let robot_links: Vec<String> = cell
        .robots
        .iter()
        .flat_map(|r| r.links.iter().map(move |l| format!("{}/{l}", r.name)))
        .collect();
    let mut entities = Vec::new();
    for (l, link) in model.links().iter().enumerate() {
        let (kind, color) = if object_links.contains(&l) {
            ("object", OBJECT)
        } else if robot_links.contains(&link.name) {
            ("robot", ROBOT)
        } else {
            ("environment", ENVIRONMENT)
        };
        let mut e = SceneEntity::new(stamp, &link.name, &link.name, true);
        e.metadata.push(super::foxglove::KeyValuePair {
            key: "kind".into(),
            value: kind.into(),
        });
        for g in model.geometries.iter().filter(|g| g.link == l) {
            let pose = Pose::from(&g.origin);
            match &g.spec {
                ShapeSpec::Box { size } => e.cubes.push(CubePrimitive {
                    pose,
                    size: Vector3 {
                        x: size[0],
                        y: size[1],
                        z: size[2],
                    },
                    color,
                }),
                ShapeSpec::Sphere { radius } => e.spheres.push(SpherePrimitive {
                    pose,
                    size: Vector3 {
                        x: 2.0 * radius,
                        y: 2.0 * radius,
                        z: 2.0 * radius,
                    },
                    color,
                }),
                ShapeSpec::Cylinder { radius, length } => e.cylinders.push(CylinderPrimitive {
                    pose,
                    size: Vector3 {
                        x: 2.0 * radius,
                        y: 2.0 * radius,
                        z: *length,
                    },
                    bottom_scale: 1.0,
                    top_scale: 1.0,
                    color,
                }),
                // The convex hull, which is what collisions are checked against.
                ShapeSpec::Mesh { .. } => {
                    if let Some(mesh) = g.hull_triangles() {
                        e.triangles.push(TriangleListPrimitive {
                            pose,
                            points: mesh
                                .vertices
                                .iter()
                                .map(|p| Vector3 {
                                    x: p[0],
                                    y: p[1],
                                    z: p[2],
                                })
                                .collect(),
                            color,
                            colors: Vec::new(),
                            indices: mesh.triangles.iter().flatten().copied().collect(),
                        })
                    }
                }
            }
        }
        let empty = e.cubes.is_empty()
            && e.spheres.is_empty()
            && e.cylinders.is_empty()
            && e.triangles.is_empty();
        if !empty {
            entities.push(e);
        }
    }
    entities
}
