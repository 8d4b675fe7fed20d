//! A robot cell: robots (fixed or on a mobile base), free objects and static obstacles,
//! assembled into one [`Model`] under a `world` link, with one configuration space and one
//! collision checker.
//!
//! Names inside the cell are prefixed with their owner: `ur5/wrist_3_link`,
//! `box/root_joint`. A robot's coordinates are contiguous in the cell configuration; a
//! free object's are `x y z qx qy qz qw`. The cell also owns the parts its tasks are
//! stated with (see [`parts`]).

pub mod parts;

pub use parts::{Contact, GraphParts};

use crate::collision::{AllowedCollisions, CollisionChecker, CollisionData};
use crate::model::urdf::{self, UrdfOptions, UrdfRobot};
use crate::model::{
    space, ConfigSpace, Geometry, JointKind, JointSpec, Model, ModelBuilder, ShapeSpec,
};
use crate::srdf::Srdf;
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector, Isometry3};
use std::path::{Path, PathBuf};

/// The name of the cell's root link.
pub const WORLD: &str = "world";

/// How a robot is attached to the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Base {
    /// Bolted at a pose.
    Fixed(Isometry3<f64>),
    /// On a mobile base moving in the world's xy plane (`x, y, θ` coordinates come first),
    /// starting from a pose.
    Planar(Isometry3<f64>),
}

#[derive(Debug, Clone)]
struct RobotEntry {
    name: String,
    urdf: UrdfRobot,
    base: Base,
    srdf: Option<Srdf>,
    source: PathBuf,
}

#[derive(Debug, Clone)]
struct BodyEntry {
    name: String,
    shapes: Vec<(ShapeSpec, Isometry3<f64>)>,
    pose: Isometry3<f64>,
    upright: Option<f64>,
}

/// Collects the parts of a cell; [`CellBuilder::build`] checks and assembles them.
#[derive(Debug, Clone, Default)]
pub struct CellBuilder {
    name: String,
    robots: Vec<RobotEntry>,
    objects: Vec<BodyEntry>,
    obstacles: Vec<BodyEntry>,
    allowed: Vec<(String, String)>,
    bounds: Vec<(String, f64, f64)>,
    grippers: Vec<parts::GripperDecl>,
    handles: Vec<parts::HandleDecl>,
    contacts: Vec<Contact<String>>,
    cameras: Vec<parts::CameraDecl>,
    tags: Vec<parts::TagDecl>,
    view_cameras: Vec<crate::vision::ViewCamera>,
    cues: Vec<parts::CueDecl>,
}

/// A robot inside a cell.
#[derive(Debug, Clone)]
pub struct RobotInfo {
    /// The robot's name (its prefix in the cell).
    pub name: String,
    /// The URDF it came from.
    pub source: PathBuf,
    /// Its configuration coordinates in the cell's `q`, in order.
    pub q_indices: Vec<usize>,
    /// Names of those coordinates, without the robot prefix.
    pub q_names: Vec<String>,
    /// Its velocity coordinates (Jacobian columns) in the cell, in order.
    pub v_indices: Vec<usize>,
    /// Its link names, without prefix.
    pub links: Vec<String>,
    /// Whether it has a mobile base.
    pub mobile: bool,
    /// Named configurations from its SRDF (`<group_state>`): name, then (coordinate
    /// name, value) pairs; several groups' states of one name are one entry.
    pub states: Vec<(String, Vec<(String, f64)>)>,
    /// Coordinates of its end effectors' own joints (fingers, from the SRDF's
    /// `<end_effector>` groups): the planner holds them where the start has them, as
    /// they move no gripper frame and are not part of a path a robot follows.
    pub gripper_coordinates: Vec<usize>,
}

/// A free object inside a cell.
#[derive(Debug, Clone)]
pub struct ObjectInfo {
    /// The object's name (also its link's name).
    pub name: String,
    /// Index of its first coordinate (`x`) in the cell's `q`.
    pub q_index: usize,
    /// Its link.
    pub link: usize,
    /// When held, its z axis stays within this angle (rad) of the world's z axis.
    pub upright: Option<f64>,
}

/// An assembled cell.
#[derive(Debug, Clone)]
pub struct Cell {
    /// The cell's name.
    pub name: String,
    /// Kinematic tree of everything in the cell.
    pub model: Model,
    /// Bounds and metric of the cell's configurations.
    pub space: ConfigSpace,
    /// Which pairs are checked, and how.
    pub checker: CollisionChecker,
    /// Robots, in the order they were added.
    pub robots: Vec<RobotInfo>,
    /// Free objects, in the order they were added.
    pub objects: Vec<ObjectInfo>,
    /// Obstacle names.
    pub obstacles: Vec<String>,
    /// The configuration the parts were declared in: robots at zero (clamped into their
    /// limits), mobile bases and objects at their declared poses.
    pub default_q: DVector<f64>,
    /// Grippers, in the order they were declared (a robot's SRDF's first).
    pub grippers: Vec<crate::graph::Gripper>,
    /// Handles, in the order they were declared.
    pub handles: Vec<crate::graph::Handle>,
    /// Contact surfaces, in the order they were declared.
    pub contacts: Vec<Contact>,
    /// Cameras.
    pub cameras: Vec<crate::vision::Camera>,
    /// Fiducial tags on bodies.
    pub tags: Vec<crate::vision::Tag>,
    /// Cameras known by their view parameters only.
    pub view_cameras: Vec<crate::vision::ViewCamera>,
    /// Visual cues on links and objects.
    pub cues: Vec<crate::vision::Cue>,
    /// The correction relocalisation has applied to the mobile bases' odometry frame (see
    /// [`Cell::relocalised`]): identity for a cell as declared.
    pub localisation: Isometry3<f64>,
}

/// The collision geometries of an object or obstacle `owner` made of `shapes` (each at its
/// pose in the body's frame), named `owner/k`.
fn body_geometries(owner: &str, shapes: &[(ShapeSpec, Isometry3<f64>)]) -> Result<Vec<Geometry>> {
    shapes
        .iter()
        .enumerate()
        .map(|(k, (spec, at))| Geometry::new(format!("{owner}/{k}"), *at, spec.clone()))
        .collect()
}

fn check_name(kind: &str, name: &str) -> Result<()> {
    if name.is_empty() || name.contains('/') || name == WORLD {
        return Err(Error::Invalid(format!(
            "{kind} name `{name}`: use a non-empty name without `/`, other than `{WORLD}`"
        )));
    }
    Ok(())
}

impl CellBuilder {
    /// An empty cell.
    pub fn new(name: impl Into<String>) -> Self {
        CellBuilder {
            name: name.into(),
            ..Default::default()
        }
    }

    /// The cell's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    fn taken(&self, name: &str) -> bool {
        self.robots.iter().any(|r| r.name == name)
            || self.objects.iter().any(|o| o.name == name)
            || self.obstacles.iter().any(|o| o.name == name)
    }

    fn fresh(&self, kind: &str, name: &str) -> Result<()> {
        check_name(kind, name)?;
        if self.taken(name) {
            return Err(Error::Duplicate {
                kind: "name in the cell",
                name: name.to_string(),
            });
        }
        Ok(())
    }

    /// Add the robot described by the URDF at `path`, called `name` in the cell. An SRDF
    /// next to it (same stem, `.srdf`) is read for its `<disable_collisions>`; with
    /// `options.allowed_roots`, only if it lies under them (see [`crate::fs::companion`]).
    pub fn robot(
        &mut self,
        name: &str,
        path: &Path,
        base: Base,
        options: &UrdfOptions,
    ) -> Result<&mut Self> {
        self.fresh("robot", name)?;
        let urdf = urdf::parse_file(path, options)?;
        let srdf = match crate::fs::companion(path, "srdf", options.allowed_roots.as_deref())? {
            Some(srdf_path) => Some(Srdf::from_file(&srdf_path)?),
            None => None,
        };
        if let Some(s) = &srdf {
            self.srdf_parts(name, s);
        }
        self.robots.push(RobotEntry {
            name: name.into(),
            urdf,
            base,
            srdf,
            source: path.to_path_buf(),
        });
        Ok(self)
    }

    /// Read another SRDF for robot `robot`: its `<disable_collisions>`, `<gripper>`s and
    /// `<contact>`s join those of the SRDF beside the URDF (its grippers and contacts are
    /// declared as parts).
    pub fn robot_srdf(&mut self, robot: &str, path: &Path) -> Result<&mut Self> {
        let srdf = Srdf::from_file(path)?;
        let known: Vec<String> = self.robots.iter().map(|r| r.name.clone()).collect();
        if !known.iter().any(|r| r == robot) {
            return Err(Error::unknown(
                "robot",
                robot,
                known.iter().map(String::as_str),
            ));
        }
        self.srdf_parts(robot, &srdf);
        let r = self
            .robots
            .iter_mut()
            .find(|r| r.name == robot)
            .expect("checked above");
        match &mut r.srdf {
            Some(s) => {
                s.disabled.extend(srdf.disabled);
                s.grippers.extend(srdf.grippers);
                s.handles.extend(srdf.handles);
                s.contacts.extend(srdf.contacts);
                s.groups.extend(srdf.groups);
                s.group_states.extend(srdf.group_states);
                s.end_effectors.extend(srdf.end_effectors);
            }
            None => r.srdf = Some(srdf),
        }
        Ok(self)
    }

    /// The semantic description read for robot `robot` (beside its URDF, plus any given).
    pub fn srdf(&self, robot: &str) -> Option<&Srdf> {
        self.robots
            .iter()
            .find(|r| r.name == robot)
            .and_then(|r| r.srdf.as_ref())
    }

    /// Add a free object made of `shapes` (each at a pose in the object's frame), starting at `pose`.
    pub fn object(
        &mut self,
        name: &str,
        shapes: Vec<(ShapeSpec, Isometry3<f64>)>,
        pose: Isometry3<f64>,
    ) -> Result<&mut Self> {
        self.fresh("object", name)?;
        self.objects.push(BodyEntry {
            name: name.into(),
            shapes,
            pose,
            upright: None,
        });
        Ok(self)
    }

    /// Add a static obstacle made of `shapes`, placed at `pose`.
    pub fn obstacle(
        &mut self,
        name: &str,
        shapes: Vec<(ShapeSpec, Isometry3<f64>)>,
        pose: Isometry3<f64>,
    ) -> Result<&mut Self> {
        self.fresh("obstacle", name)?;
        self.obstacles.push(BodyEntry {
            name: name.into(),
            shapes,
            pose,
            upright: None,
        });
        Ok(self)
    }

    /// The shapes of the object or obstacle called `name` (each at its pose in the body's
    /// frame), as declared; `None` for another name.
    pub fn shapes(&self, name: &str) -> Option<&[(ShapeSpec, Isometry3<f64>)]> {
        self.objects
            .iter()
            .chain(&self.obstacles)
            .find(|o| o.name == name)
            .map(|o| o.shapes.as_slice())
    }

    /// Keep object `name` upright while a gripper holds it: its z axis within `tolerance`
    /// (rad) of the world's z axis on every transfer (a cup of liquid, a tray).
    pub fn upright(&mut self, name: &str, tolerance: f64) -> Result<&mut Self> {
        let tolerance =
            crate::bounds::UPRIGHT.check(&format!("upright tolerance of `{name}`"), tolerance)?;
        let known: Vec<String> = self.objects.iter().map(|o| o.name.clone()).collect();
        let o = self
            .objects
            .iter_mut()
            .find(|o| o.name == name)
            .ok_or_else(|| Error::unknown("object", name, known.iter().map(String::as_str)))?;
        o.upright = Some(tolerance);
        Ok(self)
    }

    /// Let two links (full cell names, e.g. `ur5/gripper_base_link` and `box`) touch.
    pub fn allow_collision(&mut self, a: &str, b: &str) -> &mut Self {
        self.allowed.push((a.into(), b.into()));
        self
    }

    /// Bound a configuration coordinate by its cell name (e.g. `box/root_joint/x`).
    pub fn bounds(&mut self, coordinate: &str, lower: f64, upper: f64) -> &mut Self {
        self.bounds.push((coordinate.into(), lower, upper));
        self
    }

    /// Check the parts and assemble the cell.
    pub fn build(&self) -> Result<Cell> {
        let mut b = ModelBuilder::new(self.name.clone());
        b.link(WORLD);
        for r in &self.robots {
            let prefix = format!("{}/", r.name);
            r.urdf.add_to(&mut b, &prefix);
            let root = r.urdf.root().ok_or_else(|| Error::Model {
                model: r.name.clone(),
                message: "its URDF has no root link".into(),
            })?;
            let root = format!("{prefix}{root}");
            b.joint(match r.base {
                Base::Fixed(at) => {
                    JointSpec::fixed(format!("{prefix}base_placement"), WORLD, root, at)
                }
                Base::Planar(at) => JointSpec::new(
                    format!("{prefix}base_joint"),
                    JointKind::Planar,
                    WORLD,
                    root,
                    at,
                ),
            });
        }
        for o in &self.objects {
            b.link(o.name.clone());
            for g in body_geometries(&o.name, &o.shapes)? {
                b.geometry(o.name.clone(), g);
            }
            b.joint(JointSpec::new(
                format!("{}/root_joint", o.name),
                JointKind::Floating,
                WORLD,
                o.name.clone(),
                Isometry3::identity(),
            ));
        }
        for o in &self.obstacles {
            b.link(o.name.clone());
            for g in body_geometries(&o.name, &o.shapes)? {
                b.geometry(o.name.clone(), g);
            }
            b.joint(JointSpec::fixed(
                format!("{}/placement", o.name),
                WORLD,
                o.name.clone(),
                o.pose,
            ));
        }
        let model = b.build()?;

        let mut allowed = AllowedCollisions::new();
        for r in &self.robots {
            if let Some(s) = &r.srdf {
                s.allow_into(&mut allowed, &format!("{}/", r.name));
            }
        }
        for (a, c) in &self.allowed {
            model.link_id(a)?;
            model.link_id(c)?;
            allowed.allow(a, c);
        }
        let checker = CollisionChecker::new(&model, &allowed);
        let mut space = ConfigSpace::new(&model);
        for (name, lo, hi) in &self.bounds {
            space.set_bounds(name, *lo, *hi)?;
        }

        // Planar bases start at their declared pose: it is the planar joint's origin.
        let mut default_q = model.neutral();
        let robots = self
            .robots
            .iter()
            .map(|r| {
                let prefix = format!("{}/", r.name);
                let mut q_indices = Vec::new();
                let mut q_names = Vec::new();
                for (i, n) in model.q_names().iter().enumerate() {
                    if let Some(local) = n.strip_prefix(&prefix) {
                        q_indices.push(i);
                        q_names.push(local.to_string());
                    }
                }
                let v_indices = model
                    .actuated_joints()
                    .filter(|(_, j)| j.name.starts_with(&prefix))
                    .flat_map(|(_, j)| j.v_index..j.v_index + j.nv())
                    .collect();
                let (states, gripper_coordinates) = match &r.srdf {
                    Some(s) => (
                        named_states(s),
                        end_effector_coordinates(&model, s, &prefix),
                    ),
                    None => (Vec::new(), Vec::new()),
                };
                RobotInfo {
                    v_indices,
                    name: r.name.clone(),
                    source: r.source.clone(),
                    q_indices,
                    q_names,
                    links: r.urdf.links.iter().map(|(n, _)| n.clone()).collect(),
                    mobile: matches!(r.base, Base::Planar(_)),
                    states,
                    gripper_coordinates,
                }
            })
            .collect();
        let mut objects = Vec::new();
        for o in &self.objects {
            let j = model.joint_id(&format!("{}/root_joint", o.name))?;
            let qi = model.joints()[j].q_index;
            space::set_pose_in(&mut default_q, qi, &o.pose);
            objects.push(ObjectInfo {
                name: o.name.clone(),
                q_index: qi,
                link: model.link_id(&o.name)?,
                upright: o.upright,
            });
        }
        let mut cell = Cell {
            name: self.name.clone(),
            space,
            checker,
            robots,
            objects,
            obstacles: self.obstacles.iter().map(|o| o.name.clone()).collect(),
            default_q,
            model,
            grippers: Vec::new(),
            handles: Vec::new(),
            contacts: Vec::new(),
            cameras: Vec::new(),
            tags: Vec::new(),
            view_cameras: Vec::new(),
            cues: Vec::new(),
            localisation: Isometry3::identity(),
        };
        self.resolve_parts(&mut cell)?;
        Ok(cell)
    }
}

impl Cell {
    /// The robot (by index in [`Cell::robots`]) that link `link` belongs to, if a robot's:
    /// its name is the robot's prefix, `robot/`.
    pub fn robot_of_link(&self, link: usize) -> Option<usize> {
        let name = &self.model.links().get(link)?.name;
        self.robots.iter().position(|r| {
            name.strip_prefix(r.name.as_str())
                .is_some_and(|rest| rest.starts_with('/'))
        })
    }

    /// The cell as a relocalisation measured it: every mobile base's odometry frame moved
    /// by `correction`, a pose in the world frame (the base really is at `correction ∘`
    /// the pose its odometry gives). Plans made on it from the same readings go where the
    /// parts really are; a simulator of it keeps the world as it was (see
    /// [`crate::exec::Simulator::new`]). Fails for a cell without a mobile base.
    pub fn relocalised(&self, correction: &Isometry3<f64>) -> Result<Cell> {
        let mut cell = self.clone();
        let planar: Vec<usize> = self
            .model
            .actuated_joints()
            .filter(|(_, j)| j.kind == JointKind::Planar)
            .map(|(ji, _)| ji)
            .collect();
        if planar.is_empty() {
            return Err(Error::Invalid(
                "relocalisation: the cell has no mobile base to relocalise".into(),
            ));
        }
        for ji in planar {
            let origin = cell.model.joints()[ji].origin;
            cell.model = cell.model.with_joint_origin(ji, correction * origin);
        }
        cell.localisation = correction * self.localisation;
        Ok(cell)
    }

    /// Per velocity coordinate, whether a robot drives it (objects' are not).
    pub fn actuated(&self) -> Vec<bool> {
        let mut actuated = vec![false; self.model.nv()];
        for r in &self.robots {
            for &v in &r.v_indices {
                actuated[v] = true;
            }
        }
        actuated
    }

    /// The cameras and tags declared on the cell, as the executor and the simulator take
    /// them.
    pub fn sensors(&self) -> crate::vision::Sensors {
        crate::vision::Sensors {
            cameras: self.cameras.clone(),
            tags: self.tags.clone(),
            view_cameras: self.view_cameras.clone(),
            cues: self.cues.clone(),
        }
    }

    /// `jacobian` on the cell's velocity columns: a Jacobian over the coordinates of the
    /// cell's only robot (as that robot's own Jacobian has them) is spread onto its
    /// columns, zero elsewhere; any other matrix is returned as it is.
    pub fn on_cell_columns(&self, jacobian: DMatrix<f64>) -> DMatrix<f64> {
        let nv = self.model.nv();
        match &self.robots[..] {
            [r] if jacobian.ncols() == r.v_indices.len() && jacobian.ncols() != nv => {
                let mut full = DMatrix::zeros(jacobian.nrows(), nv);
                for (k, &c) in r.v_indices.iter().enumerate() {
                    full.set_column(c, &jacobian.column(k));
                }
                full
            }
            _ => jacobian,
        }
    }

    /// The robot called `name`.
    pub fn robot(&self, name: &str) -> Result<&RobotInfo> {
        self.robots.iter().find(|r| r.name == name).ok_or_else(|| {
            Error::unknown("robot", name, self.robots.iter().map(|r| r.name.as_str()))
        })
    }
    /// The object called `name`.
    pub fn object(&self, name: &str) -> Result<&ObjectInfo> {
        self.objects.iter().find(|o| o.name == name).ok_or_else(|| {
            Error::unknown("object", name, self.objects.iter().map(|o| o.name.as_str()))
        })
    }
    /// Write a robot's own coordinates (in the order of [`RobotInfo::q_names`]) into `q`.
    pub fn set_robot_q(&self, q: &mut DVector<f64>, robot: &str, values: &[f64]) -> Result<()> {
        let r = self.robot(robot)?;
        if values.len() != r.q_indices.len() {
            return Err(Error::Dimension {
                what: format!(
                    "configuration of robot `{robot}` ({})",
                    r.q_names.join(", ")
                ),
                expected: r.q_indices.len(),
                got: values.len(),
            });
        }
        for (&i, &v) in r.q_indices.iter().zip(values) {
            q[i] = v;
        }
        Ok(())
    }
    /// A robot's own coordinates read from a cell configuration.
    pub fn robot_q(&self, q: &DVector<f64>, robot: &str) -> Result<Vec<f64>> {
        Ok(self.robot(robot)?.q_indices.iter().map(|&i| q[i]).collect())
    }
    /// Write an object's pose into `q`.
    pub fn set_object_pose(
        &self,
        q: &mut DVector<f64>,
        object: &str,
        pose: &Isometry3<f64>,
    ) -> Result<()> {
        let o = self.object(object)?;
        space::set_pose_in(q, o.q_index, pose);
        Ok(())
    }
    /// An object's pose read from a cell configuration.
    pub fn object_pose(&self, q: &DVector<f64>, object: &str) -> Result<Isometry3<f64>> {
        Ok(space::pose_in(q, self.object(object)?.q_index))
    }
    /// Buffers for queries on this cell.
    pub fn data(&self) -> CollisionData {
        CollisionData::new(&self.model)
    }
}

/// The SRDF's `<group_state>`s by name, the groups' values of one name merged (a later
/// value of a joint wins, as a later declaration does).
fn named_states(s: &Srdf) -> Vec<(String, Vec<(String, f64)>)> {
    let mut out: Vec<(String, Vec<(String, f64)>)> = Vec::new();
    for st in &s.group_states {
        let i = match out.iter().position(|(n, _)| *n == st.name) {
            Some(i) => i,
            None => {
                out.push((st.name.clone(), Vec::new()));
                out.len() - 1
            }
        };
        for (j, v) in &st.values {
            let values = &mut out[i].1;
            values.retain(|(k, _)| k != j);
            values.push((j.clone(), *v));
        }
    }
    out
}

/// Configuration coordinates of the joints of every end effector's group (its `<joint>`s,
/// the joints into its `<link>`s, its subgroups'), of robot `prefix` in `model`.
fn end_effector_coordinates(model: &crate::model::Model, s: &Srdf, prefix: &str) -> Vec<usize> {
    let mut groups: Vec<&str> = s.end_effectors.iter().map(|e| e.group.as_str()).collect();
    let mut joints: Vec<String> = Vec::new();
    let mut k = 0;
    // Subgroups are followed breadth first; a group named twice is read once.
    while k < groups.len() {
        if let Some(g) = s.groups.iter().find(|g| g.name == groups[k]) {
            joints.extend(g.joints.iter().map(|j| format!("{prefix}{j}")));
            for l in &g.links {
                if let Ok(link) = model.link_id(&format!("{prefix}{l}")) {
                    joints.extend(
                        model
                            .joints()
                            .iter()
                            .filter(|j| j.child == link)
                            .map(|j| j.name.clone()),
                    );
                }
            }
            for sub in &g.subgroups {
                if !groups.contains(&sub.as_str()) {
                    groups.push(sub);
                }
            }
        }
        k += 1;
    }
    let mut out: Vec<usize> = model
        .actuated_joints()
        .filter(|(_, j)| joints.contains(&j.name))
        .flat_map(|(_, j)| j.q_index..j.q_index + j.nq())
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}
