//! Reading URDF robot descriptions.
//!
//! Errors name the file, the line and the element. Mesh files given as `package://pkg/...`
//! are found through the package paths the caller gives, `ROS_PACKAGE_PATH`, and the
//! folders above the URDF (a package is a folder called `pkg`); relative mesh paths are
//! taken from the URDF's folder. A mesh that cannot be found is a warning, not an error:
//! kinematics needs no meshes.

use super::{JointKind, JointLimit, JointSpec, Model, ModelBuilder};
use crate::collision::{Geometry, ShapeSpec};
use crate::{Error, Result};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::path::{Path, PathBuf};

/// Where to look for `package://` URIs.
#[derive(Debug, Clone, Default)]
pub struct UrdfOptions {
    /// Explicit packages: name → folder.
    pub packages: Vec<(String, PathBuf)>,
    /// Folders that contain packages (as in `ROS_PACKAGE_PATH`).
    pub package_dirs: Vec<PathBuf>,
    /// Skip reading meshes (kinematics only).
    pub skip_meshes: bool,
}

/// A parsed URDF, before it is placed in a model.
#[derive(Debug, Clone)]
pub struct UrdfRobot {
    /// The robot's name.
    pub name: String,
    /// Link names and their collision geometry.
    pub links: Vec<(String, Vec<Geometry>)>,
    /// Joints, by link names.
    pub joints: Vec<JointSpec>,
    /// Problems that did not stop loading.
    pub warnings: Vec<String>,
}

impl UrdfRobot {
    /// For a description without moving joints (a rigid object): its root link, every
    /// collision shape in the root's frame, and each link's pose in the root frame.
    pub fn rigid(
        &self,
    ) -> Result<(
        String,
        Vec<(crate::collision::ShapeSpec, Isometry3<f64>)>,
        Vec<(String, Isometry3<f64>)>,
    )> {
        if let Some(j) = self.joints.iter().find(|j| j.kind != JointKind::Fixed) {
            return Err(Error::Invalid(format!(
                "`{}` is not rigid: joint `{}` is {}; load it as a robot",
                self.name,
                j.name,
                j.kind.as_str()
            )));
        }
        let root = self
            .root()
            .ok_or_else(|| Error::Invalid(format!("`{}` has no root link", self.name)))?
            .to_string();
        let mut poses = vec![(root.clone(), Isometry3::identity())];
        // Joints may come in any order: place a link once its parent is placed.
        let mut changed = true;
        while changed {
            changed = false;
            for j in &self.joints {
                if poses.iter().any(|(n, _)| *n == j.child) {
                    continue;
                }
                if let Some(p) = poses.iter().find(|(n, _)| *n == j.parent).map(|(_, p)| *p) {
                    poses.push((j.child.clone(), p * j.origin));
                    changed = true;
                }
            }
        }
        let mut shapes = Vec::new();
        for (name, geoms) in &self.links {
            let at = poses
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, p)| *p)
                .unwrap_or_else(Isometry3::identity);
            for g in geoms {
                shapes.push((g.spec.clone(), at * g.origin));
            }
        }
        Ok((root, shapes, poses))
    }

    /// The link that no joint has as child.
    pub fn root(&self) -> Option<&str> {
        self.links
            .iter()
            .map(|(n, _)| n.as_str())
            .find(|n| !self.joints.iter().any(|j| j.child == *n))
    }

    /// Add the robot's links, joints and geometry to `b`, every name prefixed with
    /// `prefix` (e.g. `"ur5/"`; empty for none).
    pub fn add_to(&self, b: &mut ModelBuilder, prefix: &str) {
        for (name, geoms) in &self.links {
            let lname = format!("{prefix}{name}");
            b.link(lname.clone());
            for g in geoms {
                let mut g = g.clone();
                g.name = format!("{prefix}{}", g.name);
                b.geometry(lname.clone(), g);
            }
        }
        for j in &self.joints {
            let mut j = j.clone();
            j.name = format!("{prefix}{}", j.name);
            j.parent = format!("{prefix}{}", j.parent);
            j.child = format!("{prefix}{}", j.child);
            if let Some((m, _, _)) = &mut j.mimic {
                *m = format!("{prefix}{m}");
            }
            b.joint(j);
        }
        for w in &self.warnings {
            b.warn(w.clone());
        }
    }
}

impl Model {
    /// Load a URDF file (meshes resolved as the module docs say).
    pub fn from_urdf(path: impl AsRef<Path>) -> Result<Model> {
        Self::from_urdf_with(path, &UrdfOptions::default())
    }
    /// Load a URDF file with explicit package paths.
    pub fn from_urdf_with(path: impl AsRef<Path>, options: &UrdfOptions) -> Result<Model> {
        let robot = parse_file(path.as_ref(), options)?;
        let mut b = ModelBuilder::new(robot.name.clone());
        robot.add_to(&mut b, "");
        b.build()
    }
    /// Load a URDF from text (relative mesh paths against the current folder).
    pub fn from_urdf_str(text: &str) -> Result<Model> {
        let robot = parse_str(text, Path::new("<string>"), &UrdfOptions::default())?;
        let mut b = ModelBuilder::new(robot.name.clone());
        robot.add_to(&mut b, "");
        b.build()
    }
}

/// Parse the URDF file at `path`.
pub fn parse_file(path: &Path, options: &UrdfOptions) -> Result<UrdfRobot> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_str(&text, path, options)
}

struct Ctx<'a> {
    doc: &'a roxmltree::Document<'a>,
    path: &'a Path,
}

impl Ctx<'_> {
    fn err(&self, node: roxmltree::Node<'_, '_>, message: impl Into<String>) -> Error {
        let line = self.doc.text_pos_at(node.range().start).row;
        Error::Description {
            path: self.path.to_path_buf(),
            line,
            message: message.into(),
        }
    }
    fn attr<'n>(&self, node: roxmltree::Node<'n, '_>, name: &str) -> Result<&'n str> {
        node.attribute(name).ok_or_else(|| {
            self.err(
                node,
                format!("<{}> needs the attribute `{name}`", node.tag_name().name()),
            )
        })
    }
    fn floats(
        &self,
        node: roxmltree::Node<'_, '_>,
        name: &str,
        n: usize,
    ) -> Result<Option<Vec<f64>>> {
        let Some(text) = node.attribute(name) else {
            return Ok(None);
        };
        let vals: std::result::Result<Vec<f64>, _> =
            text.split_whitespace().map(str::parse::<f64>).collect();
        match vals {
            Ok(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(Some(v)),
            _ => Err(self.err(
                node,
                format!(
                    "<{}> attribute `{name}=\"{text}\"` must be {n} finite number(s)",
                    node.tag_name().name()
                ),
            )),
        }
    }
    fn float(&self, node: roxmltree::Node<'_, '_>, name: &str) -> Result<Option<f64>> {
        Ok(self.floats(node, name, 1)?.map(|v| v[0]))
    }
    fn origin(&self, parent: roxmltree::Node<'_, '_>) -> Result<Isometry3<f64>> {
        let Some(o) = child(parent, "origin") else {
            return Ok(Isometry3::identity());
        };
        let xyz = self.floats(o, "xyz", 3)?.unwrap_or_else(|| vec![0.0; 3]);
        let rpy = self.floats(o, "rpy", 3)?.unwrap_or_else(|| vec![0.0; 3]);
        Ok(Isometry3::from_parts(
            Translation3::new(xyz[0], xyz[1], xyz[2]),
            UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
        ))
    }
}

fn child<'a, 'i>(node: roxmltree::Node<'a, 'i>, name: &str) -> Option<roxmltree::Node<'a, 'i>> {
    node.children()
        .find(|c| c.is_element() && c.tag_name().name() == name)
}

fn children<'a, 'i>(
    node: roxmltree::Node<'a, 'i>,
    name: &'a str,
) -> impl Iterator<Item = roxmltree::Node<'a, 'i>> + 'a {
    node.children()
        .filter(move |c| c.is_element() && c.tag_name().name() == name)
}

/// Parse URDF text; `path` names it in errors and anchors relative mesh paths.
pub fn parse_str(text: &str, path: &Path, options: &UrdfOptions) -> Result<UrdfRobot> {
    if text.contains("xmlns:xacro") || text.contains("<xacro:") {
        return Err(Error::Xacro {
            path: path.to_path_buf(),
        });
    }
    let doc = roxmltree::Document::parse(text).map_err(|e| {
        let pos = e.pos();
        Error::Description {
            path: path.to_path_buf(),
            line: pos.row,
            message: format!("malformed XML: {e}"),
        }
    })?;
    let cx = Ctx { doc: &doc, path };
    let robot = doc.root_element();
    if robot.tag_name().name() != "robot" {
        return Err(cx.err(
            robot,
            format!(
                "the root element is <{}>, expected <robot>",
                robot.tag_name().name()
            ),
        ));
    }
    let name = cx.attr(robot, "name")?.to_string();
    let base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut warnings = Vec::new();
    let mut links = Vec::new();
    for l in children(robot, "link") {
        let lname = cx.attr(l, "name")?.to_string();
        let mut geoms = Vec::new();
        for (k, c) in children(l, "collision").enumerate() {
            let origin = cx.origin(c)?;
            let g = child(c, "geometry").ok_or_else(|| {
                cx.err(
                    c,
                    format!("<collision> of link `{lname}` has no <geometry>"),
                )
            })?;
            let shape = g
                .children()
                .find(|n| n.is_element())
                .ok_or_else(|| cx.err(g, format!("<geometry> of link `{lname}` is empty")))?;
            let gname = format!("{lname}/{k}");
            let spec = match shape.tag_name().name() {
                "box" => {
                    let s = cx
                        .floats(shape, "size", 3)?
                        .ok_or_else(|| cx.err(shape, "<box> needs `size`"))?;
                    ShapeSpec::Box {
                        size: [s[0], s[1], s[2]],
                    }
                }
                "cylinder" => ShapeSpec::Cylinder {
                    radius: cx
                        .float(shape, "radius")?
                        .ok_or_else(|| cx.err(shape, "<cylinder> needs `radius`"))?,
                    length: cx
                        .float(shape, "length")?
                        .ok_or_else(|| cx.err(shape, "<cylinder> needs `length`"))?,
                },
                "sphere" => ShapeSpec::Sphere {
                    radius: cx
                        .float(shape, "radius")?
                        .ok_or_else(|| cx.err(shape, "<sphere> needs `radius`"))?,
                },
                "mesh" => {
                    let uri = cx.attr(shape, "filename")?;
                    let scale = cx
                        .floats(shape, "scale", 3)?
                        .unwrap_or_else(|| vec![1.0; 3]);
                    if options.skip_meshes {
                        continue;
                    }
                    match resolve_uri(uri, &base_dir, options) {
                        Some(p) => ShapeSpec::Mesh {
                            path: p,
                            scale: [scale[0], scale[1], scale[2]],
                        },
                        None => {
                            let line = doc.text_pos_at(shape.range().start).row;
                            warnings.push(format!(
                                "{}:{line}: mesh `{uri}` of link `{lname}` not found; the link has no collision geometry from it",
                                path.display()
                            ));
                            continue;
                        }
                    }
                }
                other => {
                    return Err(cx.err(
                        shape,
                        format!("unknown geometry <{other}> in link `{lname}`"),
                    ))
                }
            };
            let geometry = Geometry::new(gname, origin, spec).map_err(|e| match e {
                Error::Invalid(m) => cx.err(shape, m),
                other => other,
            })?;
            geoms.push(geometry);
        }
        links.push((lname, geoms));
    }
    let mut joints = Vec::new();
    for j in children(robot, "joint") {
        let jname = cx.attr(j, "name")?.to_string();
        let ty = cx.attr(j, "type")?;
        let kind = match ty {
            "fixed" => JointKind::Fixed,
            "revolute" => JointKind::Revolute,
            "continuous" => JointKind::Continuous,
            "prismatic" => JointKind::Prismatic,
            "planar" => JointKind::Planar,
            "floating" => JointKind::Floating,
            other => {
                return Err(cx.err(
                    j,
                    format!("joint `{jname}` has unknown type `{other}` (fixed, revolute, continuous, prismatic, planar, floating)"),
                ))
            }
        };
        let link_of = |tag: &str| -> Result<String> {
            let n = child(j, tag)
                .ok_or_else(|| cx.err(j, format!("joint `{jname}` has no <{tag}>")))?;
            Ok(cx.attr(n, "link")?.to_string())
        };
        let mut spec = JointSpec::new(
            jname.clone(),
            kind,
            link_of("parent")?,
            link_of("child")?,
            cx.origin(j)?,
        );
        if let Some(a) = child(j, "axis") {
            let v = cx
                .floats(a, "xyz", 3)?
                .unwrap_or_else(|| vec![1.0, 0.0, 0.0]);
            let v = Vector3::new(v[0], v[1], v[2]);
            if kind != JointKind::Fixed && v.norm() < 1e-12 {
                return Err(cx.err(a, format!("joint `{jname}` has a zero axis")));
            }
            spec.axis = v;
        } else {
            // URDF's default axis.
            spec.axis = Vector3::x();
        }
        let limit = child(j, "limit");
        match (kind, limit) {
            (JointKind::Revolute | JointKind::Prismatic, None) => {
                return Err(cx.err(
                    j,
                    format!("{ty} joint `{jname}` needs a <limit lower upper velocity effort>"),
                ));
            }
            (_, Some(l)) => {
                let mut lim = JointLimit::NONE;
                if matches!(kind, JointKind::Revolute | JointKind::Prismatic) {
                    lim.lower = cx.float(l, "lower")?.unwrap_or(0.0);
                    lim.upper = cx.float(l, "upper")?.unwrap_or(0.0);
                    if lim.lower > lim.upper {
                        return Err(cx.err(
                            l,
                            format!(
                                "joint `{jname}`: lower limit {} exceeds upper limit {}",
                                lim.lower, lim.upper
                            ),
                        ));
                    }
                }
                if let Some(v) = cx.float(l, "velocity")? {
                    lim.velocity = v;
                }
                if let Some(e) = cx.float(l, "effort")? {
                    lim.effort = e;
                }
                spec.limit = lim;
            }
            _ => {}
        }
        if let Some(m) = child(j, "mimic") {
            let master = cx.attr(m, "joint")?.to_string();
            spec.mimic = Some((
                master,
                cx.float(m, "multiplier")?.unwrap_or(1.0),
                cx.float(m, "offset")?.unwrap_or(0.0),
            ));
        }
        joints.push(spec);
    }
    Ok(UrdfRobot {
        name,
        links,
        joints,
        warnings,
    })
}

/// Resolve a mesh URI to an existing file, or `None`.
pub fn resolve_uri(uri: &str, base_dir: &Path, options: &UrdfOptions) -> Option<PathBuf> {
    let existing = |p: PathBuf| if p.is_file() { Some(p) } else { None };
    if let Some(rest) = uri.strip_prefix("package://") {
        let (pkg, rel) = rest.split_once('/')?;
        for (name, dir) in &options.packages {
            if name == pkg {
                if let Some(p) = existing(dir.join(rel)) {
                    return Some(p);
                }
            }
        }
        let env_dirs = std::env::var_os("ROS_PACKAGE_PATH")
            .map(|v| std::env::split_paths(&v).collect::<Vec<_>>())
            .unwrap_or_default();
        for dir in options.package_dirs.iter().chain(env_dirs.iter()) {
            if let Some(p) = existing(dir.join(pkg).join(rel)) {
                return Some(p);
            }
        }
        // The usual layout: <pkg>/urdf/robot.urdf with meshes in <pkg>/meshes; also a
        // folder holding <pkg> next to the URDF.
        for anc in base_dir.ancestors() {
            if anc.file_name().is_some_and(|n| n == pkg) {
                if let Some(p) = existing(anc.join(rel)) {
                    return Some(p);
                }
            }
            if let Some(p) = existing(anc.join(pkg).join(rel)) {
                return Some(p);
            }
        }
        return None;
    }
    if let Some(abs) = uri.strip_prefix("file://") {
        return existing(PathBuf::from(abs));
    }
    let p = Path::new(uri);
    existing(if p.is_absolute() {
        p.to_path_buf()
    } else {
        base_dir.join(p)
    })
}
