//! Assembling a [`Model`] from links and joints given by name, in any order.

use super::{Geometry, Joint, JointKind, JointLimit, Link, Mimic, Model};
use crate::bounds::{MAX_CHAIN, MAX_LENGTH, MAX_LIMIT, MAX_LINKS, MAX_MIMIC_MULTIPLIER};
use crate::{Error, Result};
use nalgebra::{Isometry3, Unit, UnitQuaternion, Vector3};
use std::collections::HashMap;

/// A joint described by the names of its links, before the tree is sorted.
#[derive(Debug, Clone)]
pub struct JointSpec {
    /// Unique joint name.
    pub name: String,
    /// How it moves.
    pub kind: JointKind,
    /// Parent link name.
    pub parent: String,
    /// Child link name.
    pub child: String,
    /// Joint frame in the parent link frame.
    pub origin: Isometry3<f64>,
    /// Axis in the joint frame (need not be normalised; must not be zero for moving joints).
    pub axis: Vector3<f64>,
    /// Limits (one-DoF joints).
    pub limit: JointLimit,
    /// `(master joint name, multiplier, offset)` for a mimic joint.
    pub mimic: Option<(String, f64, f64)>,
}

impl JointSpec {
    /// A fixed joint placing `child` at `origin` in `parent`.
    pub fn fixed(
        name: impl Into<String>,
        parent: impl Into<String>,
        child: impl Into<String>,
        origin: Isometry3<f64>,
    ) -> Self {
        Self::new(name, JointKind::Fixed, parent, child, origin)
    }
    /// A joint of `kind` with axis z and no limits.
    pub fn new(
        name: impl Into<String>,
        kind: JointKind,
        parent: impl Into<String>,
        child: impl Into<String>,
        origin: Isometry3<f64>,
    ) -> Self {
        JointSpec {
            name: name.into(),
            kind,
            parent: parent.into(),
            child: child.into(),
            origin,
            axis: Vector3::z(),
            limit: JointLimit::NONE,
            mimic: None,
        }
    }
}

/// Collects links, joints and geometry, then sorts and checks them into a [`Model`].
#[derive(Debug, Default, Clone)]
pub struct ModelBuilder {
    name: String,
    links: Vec<String>,
    joints: Vec<JointSpec>,
    geometries: Vec<(String, Geometry)>,
    warnings: Vec<String>,
}

impl ModelBuilder {
    /// An empty model called `name`.
    pub fn new(name: impl Into<String>) -> Self {
        ModelBuilder {
            name: name.into(),
            ..Default::default()
        }
    }
    /// Add a link.
    pub fn link(&mut self, name: impl Into<String>) -> &mut Self {
        self.links.push(name.into());
        self
    }
    /// Add a joint.
    pub fn joint(&mut self, joint: JointSpec) -> &mut Self {
        self.joints.push(joint);
        self
    }
    /// Attach collision geometry to the link called `link`.
    pub fn geometry(&mut self, link: impl Into<String>, geometry: Geometry) -> &mut Self {
        self.geometries.push((link.into(), geometry));
        self
    }
    /// Record a problem that does not stop the build.
    pub fn warn(&mut self, message: impl Into<String>) -> &mut Self {
        self.warnings.push(message.into());
        self
    }
    /// Whether a link of that name was added.
    pub fn has_link(&self, name: &str) -> bool {
        self.links.iter().any(|l| l == name)
    }

    /// Sort the tree from its single root and number the coordinates.
    pub fn build(self) -> Result<Model> {
        let err = |message: String| Error::Model {
            model: self.name.clone(),
            message,
        };
        let mut link_index: HashMap<&str, usize> = HashMap::new();
        for (i, l) in self.links.iter().enumerate() {
            if link_index.insert(l.as_str(), i).is_some() {
                return Err(err(format!("two links are called `{l}`")));
            }
        }
        if self.links.is_empty() {
            return Err(err("it has no links".into()));
        }
        if self.links.len() > MAX_LINKS {
            return Err(err(format!(
                "it has {} links; a model may have at most {MAX_LINKS}",
                self.links.len()
            )));
        }
        for j in &self.joints {
            check_joint(j).map_err(|m| err(format!("joint `{}`: {m}", j.name)))?;
        }
        let mut parent_of: Vec<Option<usize>> = vec![None; self.links.len()];
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); self.links.len()];
        let mut joint_names: HashMap<&str, usize> = HashMap::new();
        for (ji, j) in self.joints.iter().enumerate() {
            if joint_names.insert(j.name.as_str(), ji).is_some() {
                return Err(err(format!("two joints are called `{}`", j.name)));
            }
            let p = *link_index.get(j.parent.as_str()).ok_or_else(|| {
                err(format!(
                    "joint `{}` names parent link `{}`, which does not exist",
                    j.name, j.parent
                ))
            })?;
            let c = *link_index.get(j.child.as_str()).ok_or_else(|| {
                err(format!(
                    "joint `{}` names child link `{}`, which does not exist",
                    j.name, j.child
                ))
            })?;
            if let Some(other) = parent_of[c] {
                return Err(err(format!(
                    "link `{}` is the child of two joints, `{}` and `{}`",
                    j.child, self.joints[other].name, j.name
                )));
            }
            parent_of[c] = Some(ji);
            children[p].push(ji);
        }
        let roots: Vec<usize> = (0..self.links.len())
            .filter(|&i| parent_of[i].is_none())
            .collect();
        let root = match roots.as_slice() {
            [r] => *r,
            [] => {
                return Err(err(
                    "its joints form a cycle: no link is without a parent".into()
                ))
            }
            many => {
                let names: Vec<&str> = many.iter().map(|&i| self.links[i].as_str()).collect();
                return Err(err(format!(
                    "it has several root links ({}); connect them with joints",
                    names.join(", ")
                )));
            }
        };
        // Depth-first preorder puts every parent before its children and keeps each
        // subtree (one robot of a cell) contiguous, so its coordinates are too.
        let mut order = Vec::with_capacity(self.links.len());
        let mut stack = vec![root];
        while let Some(l) = stack.pop() {
            order.push(l);
            for &ji in children[l].iter().rev() {
                stack.push(link_index[self.joints[ji].child.as_str()]);
            }
        }
        if order.len() != self.links.len() {
            return Err(err(
                "some links are in a cycle of joints and unreachable from the root".into(),
            ));
        }
        let mut new_link = vec![0; self.links.len()];
        for (n, &o) in order.iter().enumerate() {
            new_link[o] = n;
        }
        // Number the coordinates in link order; mimic joints take their master's.
        let mut links = Vec::with_capacity(order.len());
        let mut joints: Vec<Joint> = Vec::with_capacity(self.joints.len());
        let mut new_joint: HashMap<&str, usize> = HashMap::new();
        let (mut nq, mut nv) = (0, 0);
        let mut q_names = Vec::new();
        for &o in &order {
            let parent_joint = parent_of[o].map(|ji| {
                let s = &self.joints[ji];
                let axis_norm = s.axis.norm();
                let axis = if axis_norm > 1e-12 {
                    Unit::new_normalize(s.axis)
                } else {
                    Vector3::z_axis()
                };
                let plane =
                    UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap_or_else(|| {
                        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                    });
                let j = Joint {
                    name: s.name.clone(),
                    kind: s.kind,
                    parent: new_link[link_index[s.parent.as_str()]],
                    child: new_link[o],
                    origin: s.origin,
                    axis,
                    limit: s.limit,
                    mimic: None,
                    q_index: nq,
                    v_index: nv,
                    plane,
                };
                if s.mimic.is_none() {
                    match s.kind.nq() {
                        0 => {}
                        1 => q_names.push(s.name.clone()),
                        _ => {
                            let suffixes: &[&str] = if s.kind == JointKind::Planar {
                                &["x", "y", "theta"]
                            } else {
                                &["x", "y", "z", "qx", "qy", "qz", "qw"]
                            };
                            q_names.extend(suffixes.iter().map(|x| format!("{}/{x}", s.name)));
                        }
                    }
                    nq += s.kind.nq();
                    nv += s.kind.nv();
                }
                new_joint.insert(s.name.as_str(), joints.len());
                joints.push(j);
                joints.len() - 1
            });
            links.push(Link {
                name: self.links[o].clone(),
                parent_joint,
            });
        }
        // Resolve mimic joints now that every master has its coordinates.
        for s in &self.joints {
            let Some((master, multiplier, offset)) = &s.mimic else {
                continue;
            };
            let me = new_joint[s.name.as_str()];
            let m = *new_joint.get(master.as_str()).ok_or_else(|| {
                err(format!(
                    "joint `{}` mimics `{master}`, which does not exist",
                    s.name
                ))
            })?;
            let mj = &joints[m];
            if mj.kind.nq() != 1
                || mj.mimic.is_some()
                || self.joints[joint_names[master.as_str()]].mimic.is_some()
            {
                return Err(err(format!(
                    "joint `{}` mimics `{master}`, which is not a one-DoF, non-mimic joint",
                    s.name
                )));
            }
            if s.kind.nq() != 1 {
                return Err(err(format!(
                    "joint `{}` is {} and cannot mimic another joint",
                    s.name,
                    s.kind.as_str()
                )));
            }
            let (qi, vi) = (mj.q_index, mj.v_index);
            let j = &mut joints[me];
            j.mimic = Some(Mimic {
                joint: m,
                multiplier: *multiplier,
                offset: *offset,
            });
            j.q_index = qi;
            j.v_index = vi;
        }
        let link_by_name: HashMap<String, usize> = links
            .iter()
            .enumerate()
            .map(|(i, l)| (l.name.clone(), i))
            .collect();
        let joint_by_name: HashMap<String, usize> = joints
            .iter()
            .enumerate()
            .map(|(i, j)| (j.name.clone(), i))
            .collect();
        let mut support: Vec<Vec<usize>> = vec![Vec::new(); links.len()];
        for i in 0..links.len() {
            if let Some(ji) = links[i].parent_joint {
                if joints[ji].kind != JointKind::Fixed
                    && support[joints[ji].parent].len() >= MAX_CHAIN
                {
                    return Err(err(format!(
                        "link `{}` is moved by more than {MAX_CHAIN} joints in a chain",
                        links[i].name
                    )));
                }
                let mut s = support[joints[ji].parent].clone();
                if joints[ji].kind != JointKind::Fixed {
                    s.push(ji);
                }
                support[i] = s;
            }
        }
        let mut geometries = Vec::with_capacity(self.geometries.len());
        for (link, mut g) in self.geometries {
            g.link = *link_by_name.get(&link).ok_or_else(|| {
                err(format!(
                    "geometry `{}` is attached to link `{link}`, which does not exist",
                    g.name
                ))
            })?;
            geometries.push(g);
        }
        Ok(Model {
            name: self.name,
            links,
            joints,
            geometries,
            nq,
            nv,
            link_by_name,
            joint_by_name,
            support,
            q_names,
            warnings: self.warnings,
        })
    }
}

/// The numbers of a joint, checked where a model is built (from a URDF or by hand): a NaN
/// or a huge origin would make every pose downstream NaN or infinite without an error.
fn check_joint(j: &JointSpec) -> std::result::Result<(), String> {
    let t = j.origin.translation.vector;
    if !t.iter().all(|x| x.is_finite() && x.abs() <= MAX_LENGTH) {
        return Err(format!(
            "origin ({:?}, {:?}, {:?}) must be finite and within ±{MAX_LENGTH:e} m",
            t.x, t.y, t.z
        ));
    }
    if !j.origin.rotation.coords.iter().all(|x| x.is_finite()) {
        return Err("origin rotation is not finite".into());
    }
    if !j.axis.iter().all(|x| x.is_finite()) {
        return Err("axis is not finite".into());
    }
    let l = &j.limit;
    for (what, v) in [("lower", l.lower), ("upper", l.upper)] {
        if v.is_nan() || (v.is_finite() && v.abs() > MAX_LIMIT) {
            return Err(format!(
                "{what} limit {v:?} is out of range: at most ±{MAX_LIMIT:e}, or none"
            ));
        }
    }
    if l.lower > l.upper {
        return Err(format!(
            "lower limit {} exceeds upper limit {}",
            l.lower, l.upper
        ));
    }
    if l.velocity.is_nan() || l.velocity < 0.0 || l.effort.is_nan() || l.effort < 0.0 {
        return Err("velocity and effort limits must be non-negative".into());
    }
    if let Some((_, m, o)) = &j.mimic {
        if !(m.is_finite() && m.abs() <= MAX_MIMIC_MULTIPLIER) {
            return Err(format!(
                "mimic multiplier {m:?} is out of range (at most ±{MAX_MIMIC_MULTIPLIER:e})"
            ));
        }
        if !(o.is_finite() && o.abs() <= MAX_LIMIT) {
            return Err(format!(
                "mimic offset {o:?} is out of range (at most ±{MAX_LIMIT:e})"
            ));
        }
    }
    Ok(())
}
