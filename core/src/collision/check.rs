//! Which geometry pairs are checked, and the collision / distance queries.

use crate::model::{forward_kinematics, to_parry, Data, Geometry, JointKind, Model};
use nalgebra::{DVector, Isometry3, Vector3};
use std::collections::HashSet;

/// Link pairs that may touch: never checked against each other.
///
/// Pairs of links joined by a chain of fixed joints, and links adjacent through one moving
/// joint, are allowed without being listed; add pairs from an SRDF's
/// `<disable_collisions>` or by hand.
#[derive(Debug, Clone, Default)]
pub struct AllowedCollisions {
    pairs: HashSet<(String, String)>,
}

fn ordered(a: &str, b: &str) -> (String, String) {
    if a <= b {
        (a.to_string(), b.to_string())
    } else {
        (b.to_string(), a.to_string())
    }
}

impl AllowedCollisions {
    /// No extra pairs.
    pub fn new() -> Self {
        Self::default()
    }
    /// Allow links `a` and `b` to touch.
    pub fn allow(&mut self, a: &str, b: &str) {
        self.pairs.insert(ordered(a, b));
    }
    /// Whether `a` and `b` were allowed.
    pub fn is_allowed(&self, a: &str, b: &str) -> bool {
        self.pairs.contains(&ordered(a, b))
    }
    /// Number of allowed pairs listed.
    pub fn len(&self) -> usize {
        self.pairs.len()
    }
    /// Whether no pair is listed.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }
}

/// The result of a distance query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proximity {
    /// Smallest distance between checked pairs (m); 0 or less when in contact.
    pub distance: f64,
    /// The geometry pair that realises it (`None` when nothing is checked).
    pub pair: Option<(usize, usize)>,
}

/// A colliding geometry pair, named for reports.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Contact {
    /// Geometry indices in [`Model::geometries`].
    pub geometries: (usize, usize),
    /// The two links' names.
    pub links: (String, String),
}

/// Geometries carried rigidly by a link: an object held by a gripper. `offset` is the
/// object link's pose in `link`'s frame.
#[derive(Debug, Clone)]
pub struct Attachment {
    /// The carrying link.
    pub link: usize,
    /// Pose of the object's link in the carrying link.
    pub offset: Isometry3<f64>,
    /// The carried geometries.
    pub geometries: Vec<usize>,
}

/// The checked pairs of a model and the bounds used to validate paths.
#[derive(Debug, Clone)]
pub struct CollisionChecker {
    pairs: Vec<(usize, usize)>,
    /// Per geometry: `(joint, lever)` for every joint that moves it, where `lever` bounds
    /// the distance from the joint's frame origin to any point of the geometry, over all
    /// configurations.
    pub(crate) levers: Vec<Vec<(usize, f64)>>,
    /// Distance under which a pair counts as colliding (m).
    pub tolerance: f64,
}

/// Buffers of collision queries: kinematics plus world poses of geometries.
#[derive(Debug, Clone)]
pub struct CollisionData {
    /// Kinematic buffers, valid after any query.
    pub kinematics: Data,
    poses: Vec<Isometry3<f64>>,
    centers: Vec<Vector3<f64>>,
    pub(crate) rates: Vec<(f64, f64)>,
}

impl CollisionData {
    /// Buffers sized for `model`.
    pub fn new(model: &Model) -> Self {
        CollisionData {
            kinematics: Data::new(model),
            poses: vec![Isometry3::identity(); model.geometries.len()],
            centers: vec![Vector3::zeros(); model.geometries.len()],
            rates: vec![(0.0, 0.0); model.joints().len()],
        }
    }
    /// World pose of geometry `g`'s shape frame after the last query.
    pub fn geometry_pose(&self, g: usize) -> &Isometry3<f64> {
        &self.poses[g]
    }
}

/// Rigid bodies: links joined by fixed joints share one id. Fixed joints on the root are
/// not followed, so a robot's base and an obstacle bolted to the same world stay apart
/// (their pair is skipped as static against static instead, see below).
fn rigid_bodies(model: &Model) -> Vec<usize> {
    let mut body: Vec<usize> = (0..model.links().len()).collect();
    for j in model.joints() {
        if j.kind == JointKind::Fixed && j.parent != 0 {
            body[j.child] = body[j.parent];
        }
    }
    body
}

/// Largest distance the parent's origin can be from the child's along one joint, over
/// its range (translation ranges of unbounded joints are taken as 10 m).
fn joint_reach(model: &Model, ji: usize) -> f64 {
    let j = &model.joints()[ji];
    let range = |lo: f64, hi: f64| {
        if lo.is_finite() && hi.is_finite() {
            lo.abs().max(hi.abs())
        } else {
            10.0
        }
    };
    let slide = match j.kind {
        JointKind::Prismatic => {
            let m = j.mimic.map_or(1.0, |m| m.multiplier.abs());
            let (lo, hi) = match j.mimic {
                Some(mm) => (
                    model.joints()[mm.joint].limit.lower,
                    model.joints()[mm.joint].limit.upper,
                ),
                None => (j.limit.lower, j.limit.upper),
            };
            m * range(lo, hi) + j.mimic.map_or(0.0, |mm| mm.offset.abs())
        }
        JointKind::Planar | JointKind::Floating => 10.0 * 2.0_f64.sqrt(),
        _ => 0.0,
    };
    j.origin.translation.vector.norm() + slide
}

impl CollisionChecker {
    /// Check every geometry pair except those on one rigid body, on bodies adjacent
    /// through one hinge or slider, on two static bodies, or allowed in `allowed` (by
    /// link name).
    pub fn new(model: &Model, allowed: &AllowedCollisions) -> Self {
        let body = rigid_bodies(model);
        // Bodies joined by one hinge or slider may touch at the joint. Planar and floating
        // joints do not make neighbours: a mobile base or a free object must not pass
        // through what it moves over.
        let mut adjacent = HashSet::new();
        for j in model.joints() {
            if matches!(
                j.kind,
                JointKind::Revolute | JointKind::Continuous | JointKind::Prismatic
            ) {
                let (a, b) = (body[j.parent], body[j.child]);
                adjacent.insert((a.min(b), a.max(b)));
            }
        }
        let geoms = &model.geometries;
        let mut pairs = Vec::new();
        for a in 0..geoms.len() {
            for b in a + 1..geoms.len() {
                let (la, lb) = (geoms[a].link, geoms[b].link);
                let (ba, bb) = (body[la], body[lb]);
                if ba == bb || adjacent.contains(&(ba.min(bb), ba.max(bb))) {
                    continue;
                }
                // Nothing moves either: their relation never changes.
                if model.support(la).is_empty() && model.support(lb).is_empty() {
                    continue;
                }
                if allowed.is_allowed(&model.links()[la].name, &model.links()[lb].name) {
                    continue;
                }
                pairs.push((a, b));
            }
        }
        let levers = geoms.iter().map(|g| Self::levers_of(model, g)).collect();
        CollisionChecker {
            pairs,
            levers,
            tolerance: 1e-4,
        }
    }

    fn levers_of(model: &Model, g: &Geometry) -> Vec<(usize, f64)> {
        Self::levers_at(model, g.link, g.center().norm() + g.bounding_radius())
    }

    /// `(joint, lever)` for a body fixed to `link` whose points lie within `extent` of
    /// the link's origin.
    pub(crate) fn levers_at(model: &Model, link: usize, extent: f64) -> Vec<(usize, f64)> {
        let support = model.support(link);
        let mut out = Vec::with_capacity(support.len());
        for &j in support {
            // Walk from the link up to joint j, adding the reach of each joint passed.
            let mut reach = 0.0;
            let mut l = link;
            while let Some(pj) = model.links()[l].parent_joint {
                if pj == j {
                    break;
                }
                reach += joint_reach(model, pj);
                l = model.joints()[pj].parent;
            }
            out.push((j, reach + extent));
        }
        out
    }

    /// Whether geometry pair `(a, b)` collides at the poses of the last update.
    pub(crate) fn hit(model: &Model, data: &CollisionData, a: usize, b: usize) -> bool {
        Self::pair_hit(model, data, a, b, 0.0)
    }

    /// World poses of all geometry for `q`, with the geometries of each attachment placed
    /// at `link pose × offset × their own placement` instead of on their own link
    /// (objects held by grippers).
    pub fn update_attached(
        &self,
        model: &Model,
        data: &mut CollisionData,
        q: &DVector<f64>,
        attached: &[Attachment],
    ) {
        self.update(model, data, q);
        for at in attached {
            let base = data.kinematics.link_poses[at.link] * at.offset;
            for &g in &at.geometries {
                let geo = &model.geometries[g];
                data.poses[g] = base * geo.placement;
                data.centers[g] = (base * nalgebra::Point3::from(geo.center)).coords;
            }
        }
    }

    /// The checked geometry pairs.
    pub fn pairs(&self) -> &[(usize, usize)] {
        &self.pairs
    }

    /// Forward kinematics and world poses of all geometry at `q`.
    pub fn update(&self, model: &Model, data: &mut CollisionData, q: &DVector<f64>) {
        forward_kinematics(model, &mut data.kinematics, q);
        for (i, g) in model.geometries.iter().enumerate() {
            let link = &data.kinematics.link_poses[g.link];
            data.poses[i] = link * g.placement;
            // A point, not a direction: the centre moves with the link's translation too.
            data.centers[i] = link
                .transform_point(&nalgebra::Point3::from(g.center))
                .coords;
        }
    }

    fn pair_hit(model: &Model, data: &CollisionData, a: usize, b: usize, margin: f64) -> bool {
        let (ga, gb) = (&model.geometries[a], &model.geometries[b]);
        let reach = ga.bounding_radius() + gb.bounding_radius() + margin;
        if (data.centers[a] - data.centers[b]).norm_squared() > reach * reach {
            return false;
        }
        if margin > 0.0 {
            return Self::pair_distance(model, data, a, b, f64::INFINITY) <= margin;
        }
        let (pa, pb) = (to_parry(&data.poses[a]), to_parry(&data.poses[b]));
        // Unsupported pairs cannot happen for convex shapes; count them as colliding.
        parry3d_f64::query::intersection_test(&pa, &*ga.shape, &pb, &*gb.shape)
            .map_or(true, |r| r.intersecting)
    }

    /// Distance of a pair; the bounding-sphere gap when that already exceeds `cutoff`.
    pub(crate) fn pair_distance(
        model: &Model,
        data: &CollisionData,
        a: usize,
        b: usize,
        cutoff: f64,
    ) -> f64 {
        let (ga, gb) = (&model.geometries[a], &model.geometries[b]);
        let gap = (data.centers[a] - data.centers[b]).norm()
            - ga.bounding_radius()
            - gb.bounding_radius();
        if gap > cutoff {
            return gap;
        }
        let (pa, pb) = (to_parry(&data.poses[a]), to_parry(&data.poses[b]));
        // GJK on the support maps, not parry's default dispatch: its cuboid–cuboid closest
        // points (0.31.1) overestimate some edge–face distances by centimetres, which would
        // break the path bound. Every shape here is convex, hence a support map.
        match (ga.shape.as_support_map(), gb.shape.as_support_map()) {
            (Some(sa), Some(sb)) => parry3d_f64::query::details::distance_support_map_support_map(
                &pa.inv_mul(&pb),
                sa,
                sb,
            ),
            _ => parry3d_f64::query::distance(&pa, &*ga.shape, &pb, &*gb.shape)
                .map_or(0.0, |d| d.distance),
        }
    }

    /// Signed distance of geometry pair `(a, b)` at the poses of the last update (m):
    /// positive apart, 0 touching, negative overlapping by that depth.
    pub fn separation(&self, model: &Model, data: &CollisionData, a: usize, b: usize) -> f64 {
        let (ga, gb) = (&model.geometries[a], &model.geometries[b]);
        let (pa, pb) = (to_parry(&data.poses[a]), to_parry(&data.poses[b]));
        match parry3d_f64::query::contact(&pa, &*ga.shape, &pb, &*gb.shape, 0.0) {
            Ok(Some(c)) => c.dist,
            _ => Self::pair_distance(model, data, a, b, f64::INFINITY),
        }
    }

    /// The first colliding pair at `q`, if any.
    pub fn first_collision(
        &self,
        model: &Model,
        data: &mut CollisionData,
        q: &DVector<f64>,
    ) -> Option<(usize, usize)> {
        self.update(model, data, q);
        self.pairs
            .iter()
            .copied()
            .find(|&(a, b)| Self::pair_hit(model, data, a, b, 0.0))
    }

    /// Whether `q` is in collision.
    pub fn in_collision(&self, model: &Model, data: &mut CollisionData, q: &DVector<f64>) -> bool {
        self.first_collision(model, data, q).is_some()
    }

    /// Every colliding pair at `q` (pairs closer than `margin` when `margin > 0`).
    pub fn collisions(
        &self,
        model: &Model,
        data: &mut CollisionData,
        q: &DVector<f64>,
        margin: f64,
    ) -> Vec<Contact> {
        self.update(model, data, q);
        self.pairs
            .iter()
            .filter(|&&(a, b)| Self::pair_hit(model, data, a, b, margin))
            .map(|&(a, b)| Contact {
                geometries: (a, b),
                links: (
                    model.links()[model.geometries[a].link].name.clone(),
                    model.links()[model.geometries[b].link].name.clone(),
                ),
            })
            .collect()
    }

    /// Smallest distance between checked pairs at `q` (0 when two shapes overlap).
    pub fn distance(&self, model: &Model, data: &mut CollisionData, q: &DVector<f64>) -> Proximity {
        self.update(model, data, q);
        let mut best = Proximity {
            distance: f64::INFINITY,
            pair: None,
        };
        for &(a, b) in &self.pairs {
            let d = Self::pair_distance(model, data, a, b, best.distance);
            if d < best.distance {
                best = Proximity {
                    distance: d,
                    pair: Some((a, b)),
                };
            }
        }
        best
    }
}
