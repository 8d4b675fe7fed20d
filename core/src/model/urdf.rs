//! Reading URDF robot descriptions.
//!
//! Errors name the file, the line and the element. Mesh files given as `package://pkg/...`
//! are found through the package paths the caller gives, `ROS_PACKAGE_PATH`, and the
//! folders above the URDF (a package is a folder called `pkg`); relative mesh paths are
//! taken from the URDF's folder. A mesh that cannot be found is a warning, not an error:
//! kinematics needs no meshes.

use super::{Geometry, JointKind, JointLimit, JointSpec, Model, ModelBuilder, ShapeSpec};
use crate::bounds::{self, MAX_LENGTH, MAX_LIMIT, MAX_MIMIC_MULTIPLIER};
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
    /// A sandbox: when given, mesh files are looked for only under these folders
    /// (resolved as by [`crate::fs::resolved`]). A mesh named by a path (relative,
    /// absolute, `file://`) whose place is outside them is an error, the same whether the
    /// file exists or not; `package://` looks only at places under them.
    pub allowed_roots: Option<Vec<PathBuf>>,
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

/// A rigid description read as one body: its root link, its collision shapes in the root's
/// frame, and each link's pose in the root frame.
pub type RigidBody = (
    String,
    Vec<(ShapeSpec, Isometry3<f64>)>,
    Vec<(String, Isometry3<f64>)>,
);

impl UrdfRobot {
    /// For a description without moving joints (a rigid object): its root link, every
    /// collision shape in the root's frame, and each link's pose in the root frame.
    pub fn rigid(&self) -> Result<RigidBody> {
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
    let text = bounds::read_description(path)?;
    parse_str(&text, path, options)
}

struct Ctx<'a> {
    doc: &'a roxmltree::Document<'a>,
    path: &'a Path,
}

impl Ctx<'_> {
    fn line(&self, node: roxmltree::Node<'_, '_>) -> u32 {
        self.doc.text_pos_at(node.range().start).row
    }
    fn err(&self, node: roxmltree::Node<'_, '_>, message: impl Into<String>) -> Error {
        Error::Description {
            path: self.path.to_path_buf(),
            line: self.line(node),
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
    /// Checks that attribute `name`, when present, is `n` finite numbers within `±max`.
    fn numbers(&self, node: roxmltree::Node<'_, '_>, name: &str, n: usize, max: f64) -> Result<()> {
        let Some(text) = node.attribute(name) else {
            return Ok(());
        };
        // urdf-rs drops tokens that are not numbers ("0 x 0.1 0.2" reads as three
        // values); a typo must be an error, so every token is checked here.
        let vals: std::result::Result<Vec<f64>, _> =
            text.split_whitespace().map(str::parse::<f64>).collect();
        match vals {
            Ok(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => {
                match v.iter().find(|x| x.abs() > max) {
                    None => Ok(()),
                    Some(x) => Err(self.err(
                        node,
                        format!(
                            "<{}> attribute `{name}`: {x:?} is out of range (at most ±{max:e})",
                            node.tag_name().name()
                        ),
                    )),
                }
            }
            _ => Err(self.err(
                node,
                format!(
                    "<{}> attribute `{name}=\"{text}\"` must be {n} finite number(s)",
                    node.tag_name().name()
                ),
            )),
        }
    }
    fn number(&self, node: roxmltree::Node<'_, '_>, name: &str, max: f64) -> Result<Option<f64>> {
        self.numbers(node, name, 1, max)?;
        Ok(node.attribute(name).and_then(|t| t.trim().parse().ok()))
    }
    fn origin(&self, parent: roxmltree::Node<'_, '_>) -> Result<()> {
        if let Some(o) = child(parent, "origin") {
            self.numbers(o, "xyz", 3, MAX_LENGTH)?;
            self.numbers(o, "rpy", 3, MAX_LIMIT)?;
            self.numbers(o, "quat_xyzw", 4, MAX_LIMIT)?;
        }
        Ok(())
    }

    /// The first xacro construct: an element of the xacro namespace, or a `${…}` / `$(…)`
    /// substitution in an attribute or a text. The namespace declaration alone is not one:
    /// xacro leaves it on the `<robot>` of every URDF it generates.
    fn xacro(&self) -> Option<Error> {
        for n in self.doc.descendants() {
            let found = if n.is_element() {
                if n.tag_name()
                    .namespace()
                    .is_some_and(|ns| ns.contains("xacro"))
                {
                    Some(format!("<xacro:{}>", n.tag_name().name()))
                } else {
                    n.attributes()
                        .find(|a| substitution(a.value()))
                        .map(|a| format!("`{}=\"{}\"`", a.name(), a.value()))
                }
            } else if n.is_text() && n.text().is_some_and(substitution) {
                Some(format!("`{}`", n.text().unwrap_or("").trim()))
            } else {
                None
            };
            if let Some(what) = found {
                return Some(Error::Xacro {
                    path: self.path.to_path_buf(),
                    line: self.line(n),
                    what,
                });
            }
        }
        None
    }

    /// The checks urdf-rs does not make, or makes without saying where: required
    /// attributes, numbers, types, limits. Each error names the element and its line.
    fn validate(&self, robot: roxmltree::Node<'_, '_>) -> Result<()> {
        for l in children(robot, "link") {
            let lname = self.attr(l, "name")?;
            for tag in ["collision", "visual"] {
                for c in children(l, tag) {
                    self.origin(c)?;
                    let g = child(c, "geometry").ok_or_else(|| {
                        self.err(c, format!("<{tag}> of link `{lname}` has no <geometry>"))
                    })?;
                    let shape = g.children().find(|n| n.is_element()).ok_or_else(|| {
                        self.err(g, format!("<geometry> of link `{lname}` is empty"))
                    })?;
                    let need = |a: &str| -> Result<()> {
                        if shape.attribute(a).is_none() {
                            let s = shape.tag_name().name();
                            return Err(self.err(shape, format!("<{s}> needs `{a}`")));
                        }
                        Ok(())
                    };
                    match shape.tag_name().name() {
                        "box" => {
                            need("size")?;
                            self.numbers(shape, "size", 3, MAX_LENGTH)?;
                        }
                        "cylinder" | "capsule" => {
                            need("radius")?;
                            need("length")?;
                            self.numbers(shape, "radius", 1, MAX_LENGTH)?;
                            self.numbers(shape, "length", 1, MAX_LENGTH)?;
                        }
                        "sphere" => {
                            need("radius")?;
                            self.numbers(shape, "radius", 1, MAX_LENGTH)?;
                        }
                        "mesh" => {
                            self.attr(shape, "filename")?;
                            self.numbers(shape, "scale", 3, MAX_LENGTH)?;
                        }
                        other => {
                            return Err(self.err(
                                shape,
                                format!("unknown geometry <{other}> in link `{lname}`"),
                            ))
                        }
                    }
                }
            }
            if let Some(i) = child(l, "inertial") {
                self.origin(i)?;
            }
        }
        for j in children(robot, "joint") {
            let jname = self.attr(j, "name")?;
            let ty = self.attr(j, "type")?;
            let kind = joint_kind(ty).ok_or_else(|| {
                self.err(
                    j,
                    format!("joint `{jname}` has unknown type `{ty}` (fixed, revolute, continuous, prismatic, planar, floating)"),
                )
            })?;
            for tag in ["parent", "child"] {
                let n = child(j, tag)
                    .ok_or_else(|| self.err(j, format!("joint `{jname}` has no <{tag}>")))?;
                self.attr(n, "link")?;
            }
            self.origin(j)?;
            if let Some(a) = child(j, "axis") {
                self.numbers(a, "xyz", 3, MAX_LENGTH)?;
                if let Some(t) = a.attribute("xyz") {
                    let norm: f64 = t
                        .split_whitespace()
                        .filter_map(|v| v.parse::<f64>().ok())
                        .map(|v| v * v)
                        .sum();
                    if kind != JointKind::Fixed && norm.sqrt() < 1e-12 {
                        return Err(self.err(a, format!("joint `{jname}` has a zero axis")));
                    }
                }
            }
            match (kind, child(j, "limit")) {
                (JointKind::Revolute | JointKind::Prismatic, None) => {
                    return Err(self.err(
                        j,
                        format!("{ty} joint `{jname}` needs a <limit lower upper velocity effort>"),
                    ));
                }
                (_, Some(l)) => {
                    let lower = self.number(l, "lower", MAX_LIMIT)?;
                    let upper = self.number(l, "upper", MAX_LIMIT)?;
                    self.number(l, "velocity", f64::MAX)?;
                    self.number(l, "effort", f64::MAX)?;
                    if matches!(kind, JointKind::Revolute | JointKind::Prismatic) {
                        let (lo, up) = (lower.unwrap_or(0.0), upper.unwrap_or(0.0));
                        if lo > up {
                            return Err(self.err(
                                l,
                                format!(
                                    "joint `{jname}`: lower limit {lo} exceeds upper limit {up}"
                                ),
                            ));
                        }
                    }
                    // urdfdom (and so Pinocchio and HPP) refuse a limit without velocity.
                    if l.attribute("velocity").is_none() && version(robot) < (1, 2) {
                        return Err(self.err(
                            l,
                            format!("<limit> of joint `{jname}` needs the attribute `velocity`"),
                        ));
                    }
                }
                _ => {}
            }
            if let Some(m) = child(j, "mimic") {
                self.attr(m, "joint")?;
                self.number(m, "multiplier", MAX_MIMIC_MULTIPLIER)?;
                self.number(m, "offset", MAX_LIMIT)?;
            }
        }
        Ok(())
    }

    /// Where in the text an error urdf-rs reports (which carries no position) comes from:
    /// the line of the first quoted fragment of its message that the text contains.
    fn locate(&self, message: &str) -> Error {
        let text = self.doc.input_text();
        let fragments = quoted(message, '`', '`').chain(quoted(message, '[', ']'));
        let line = fragments
            .filter(|f| !f.trim().is_empty())
            .find_map(|f| text.find(f))
            .map(|at| self.doc.text_pos_at(at).row)
            .unwrap_or_else(|| self.line(self.doc.root_element()));
        Error::Description {
            path: self.path.to_path_buf(),
            line,
            message: format!("urdf-rs cannot read this URDF: {message}"),
        }
    }
}

fn quoted(message: &str, open: char, close: char) -> impl Iterator<Item = &str> + '_ {
    message
        .split(open)
        .skip(1)
        .filter_map(move |rest| rest.split_once(close).map(|(inside, _)| inside))
}

fn substitution(text: &str) -> bool {
    text.contains("${") || text.contains("$(")
}

/// The `version` attribute of `<robot>` as (major, minor); 1.0 when absent, as urdfdom.
fn version(robot: roxmltree::Node<'_, '_>) -> (u32, u32) {
    robot
        .attribute("version")
        .and_then(|v| v.trim().split_once('.'))
        .and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?)))
        .unwrap_or((1, 0))
}

fn joint_kind(ty: &str) -> Option<JointKind> {
    Some(match ty {
        "fixed" => JointKind::Fixed,
        "revolute" => JointKind::Revolute,
        "continuous" => JointKind::Continuous,
        "prismatic" => JointKind::Prismatic,
        "planar" => JointKind::Planar,
        "floating" => JointKind::Floating,
        _ => return None,
    })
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

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]),
        UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]),
    )
}

/// Parse URDF text; `path` names it in errors and anchors relative mesh paths.
///
/// urdf-rs reads the description (as the Rust robotics crates do); the text is also read
/// as an XML tree, which gives every error its line and element, refuses what urdfdom
/// refuses and urdf-rs lets through, and detects unexpanded xacro.
pub fn parse_str(text: &str, path: &Path, options: &UrdfOptions) -> Result<UrdfRobot> {
    let xml = roxmltree::ParsingOptions {
        allow_dtd: true,
        ..Default::default()
    };
    if let Some((line, message)) = bounds::xml_too_big(text) {
        return Err(Error::Description {
            path: path.to_path_buf(),
            line,
            message,
        });
    }
    let doc = roxmltree::Document::parse_with_options(text, xml).map_err(|e| {
        // A xacro element without its namespace declared is not even XML.
        if let Some(at) = text.find("<xacro:") {
            let line = text[..at].matches('\n').count() as u32 + 1;
            let what = text[at..]
                .split([' ', '>', '/'])
                .next()
                .unwrap_or("<xacro:");
            return Error::Xacro {
                path: path.to_path_buf(),
                line,
                what: format!("{what}>"),
            };
        }
        Error::Description {
            path: path.to_path_buf(),
            line: e.pos().row,
            message: format!("malformed XML: {e}"),
        }
    })?;
    let cx = Ctx { doc: &doc, path };
    if let Some(e) = cx.xacro() {
        return Err(e);
    }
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
    cx.validate(robot)?;
    let parsed = urdf_rs::read_from_string(text).map_err(|e| cx.locate(&e.to_string()))?;
    let link_nodes: Vec<_> = children(robot, "link").collect();
    let joint_nodes: Vec<_> = children(robot, "joint").collect();
    if parsed.links.len() != link_nodes.len() || parsed.joints.len() != joint_nodes.len() {
        return Err(cx.err(
            robot,
            format!(
                "urdf-rs read {} links and {} joints where the file has {} and {}",
                parsed.links.len(),
                parsed.joints.len(),
                link_nodes.len(),
                joint_nodes.len()
            ),
        ));
    }
    let base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut warnings = Vec::new();
    let mut links = Vec::new();
    for (l, node) in parsed.links.iter().zip(&link_nodes) {
        let lname = l.name.clone();
        let mut geoms = Vec::new();
        for (k, (c, cnode)) in l
            .collision
            .iter()
            .zip(children(*node, "collision"))
            .enumerate()
        {
            let snode = child(cnode, "geometry")
                .and_then(|g| g.children().find(|n| n.is_element()))
                .unwrap_or(cnode);
            let spec = match &c.geometry {
                urdf_rs::Geometry::Box { size } => ShapeSpec::Box {
                    size: [size[0], size[1], size[2]],
                },
                urdf_rs::Geometry::Cylinder { radius, length } => ShapeSpec::Cylinder {
                    radius: *radius,
                    length: *length,
                },
                urdf_rs::Geometry::Capsule { .. } => {
                    return Err(cx.err(
                        snode,
                        format!("<capsule> in link `{lname}`: capsules are not supported yet; use a <cylinder> and two <sphere>s"),
                    ))
                }
                urdf_rs::Geometry::Sphere { radius } => ShapeSpec::Sphere { radius: *radius },
                urdf_rs::Geometry::Mesh { filename, scale } => {
                    if options.skip_meshes {
                        continue;
                    }
                    let scale = scale.map(|s| s.0).unwrap_or([1.0; 3]);
                    let sandboxed = match options.allowed_roots {
                        Some(_) => " in the allowed folders",
                        None => "",
                    };
                    let found = resolve_uri(filename, &base_dir, options);
                    let found = found.map_err(|e| {
                        cx.err(snode, format!("mesh `{filename}` of link `{lname}`: {e}"))
                    })?;
                    match found {
                        Some(p) => ShapeSpec::Mesh { path: p, scale },
                        None => {
                            warnings.push(format!(
                                "{}:{}: mesh `{filename}` of link `{lname}` not found{}; the link has no collision geometry from it",
                                path.display(),
                                cx.line(snode),
                                sandboxed
                            ));
                            continue;
                        }
                    }
                }
            };
            let geometry = Geometry::new(format!("{lname}/{k}"), pose(&c.origin), spec).map_err(
                |e| match e {
                    Error::Invalid(m) => cx.err(snode, m),
                    other => other,
                },
            )?;
            geoms.push(geometry);
        }
        links.push((lname, geoms));
    }
    let mut joints = Vec::new();
    for (j, node) in parsed.joints.iter().zip(&joint_nodes) {
        let kind = match j.joint_type {
            urdf_rs::JointType::Fixed => JointKind::Fixed,
            urdf_rs::JointType::Revolute => JointKind::Revolute,
            urdf_rs::JointType::Continuous => JointKind::Continuous,
            urdf_rs::JointType::Prismatic => JointKind::Prismatic,
            urdf_rs::JointType::Planar => JointKind::Planar,
            urdf_rs::JointType::Floating => JointKind::Floating,
            urdf_rs::JointType::Spherical => {
                return Err(cx.err(
                    *node,
                    format!("joint `{}`: spherical joints are not supported", j.name),
                ))
            }
        };
        let mut spec = JointSpec::new(
            j.name.clone(),
            kind,
            j.parent.link.clone(),
            j.child.link.clone(),
            pose(&j.origin),
        );
        spec.axis = Vector3::from(j.axis.xyz.0);
        if let Some(l) = child(*node, "limit") {
            let mut lim = JointLimit::NONE;
            if matches!(kind, JointKind::Revolute | JointKind::Prismatic) {
                lim.lower = j.limit.lower;
                lim.upper = j.limit.upper;
            }
            // An attribute left out means "no limit" (urdf-rs reads it as 0).
            if l.attribute("velocity").is_some() {
                lim.velocity = j.limit.velocity;
            }
            if l.attribute("effort").is_some() {
                lim.effort = j.limit.effort;
            }
            spec.limit = lim;
        }
        if let Some(m) = &j.mimic {
            spec.mimic = Some((
                m.joint.clone(),
                m.multiplier.unwrap_or(1.0),
                m.offset.unwrap_or(0.0),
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

/// Resolve a mesh URI to an existing file, or `None`. With
/// [`UrdfOptions::allowed_roots`], only places under those folders are looked at (and
/// the resolved path is returned); a path-named mesh whose place is outside them is
/// [`Error::AccessDenied`], whether it exists or not.
pub fn resolve_uri(uri: &str, base_dir: &Path, options: &UrdfOptions) -> Result<Option<PathBuf>> {
    let roots = options.allowed_roots.as_deref();
    let existing = |p: PathBuf| match roots {
        None => p.is_file().then_some(p),
        Some(r) => {
            let place = crate::fs::resolved(&p);
            (crate::fs::is_inside(&place, r) && place.is_file()).then_some(place)
        }
    };
    if let Some(rest) = uri.strip_prefix("package://") {
        let Some((pkg, rel)) = rest.split_once('/') else {
            return Ok(None);
        };
        for (name, dir) in &options.packages {
            if name == pkg {
                if let Some(p) = existing(dir.join(rel)) {
                    return Ok(Some(p));
                }
            }
        }
        let env_dirs = std::env::var_os("ROS_PACKAGE_PATH")
            .map(|v| std::env::split_paths(&v).collect::<Vec<_>>())
            .unwrap_or_default();
        for dir in options.package_dirs.iter().chain(env_dirs.iter()) {
            if let Some(p) = existing(dir.join(pkg).join(rel)) {
                return Ok(Some(p));
            }
        }
        // The usual layout: <pkg>/urdf/robot.urdf with meshes in <pkg>/meshes; also a
        // folder holding <pkg> next to the URDF.
        for anc in base_dir.ancestors() {
            if anc.file_name().is_some_and(|n| n == pkg) {
                if let Some(p) = existing(anc.join(rel)) {
                    return Ok(Some(p));
                }
            }
            if let Some(p) = existing(anc.join(pkg).join(rel)) {
                return Ok(Some(p));
            }
        }
        return Ok(None);
    }
    let p = match uri.strip_prefix("file://") {
        Some(abs) => PathBuf::from(abs),
        None if Path::new(uri).is_absolute() => PathBuf::from(uri),
        None => base_dir.join(uri),
    };
    if let Some(r) = roots {
        crate::fs::inside(&p, r)?;
    }
    Ok(existing(p))
}
