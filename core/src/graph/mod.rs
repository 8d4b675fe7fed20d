//! Grippers, handles, contact surfaces, the constraint graph built from them, and the
//! constraints that hold in its modes: grasps ([`Graph::grasp_constraint`]) and placements
//! ([`placement`]).
//!
//! A state of the graph is a mode of the cell: a combination of grasps (each gripper holds
//! at most one handle, each handle is held by at most one gripper), every object no gripper
//! holds resting on a surface. Edges are the motions between modes; the waypoint states of
//! a grasp (pre-grasp, grasp while placed, pre-place) keep the approach and the lift short
//! and straight (Fig. 4 of Mirabel et al., "Performing manufacturing tasks with a mobile
//! manipulator"). A grasp of an object another gripper already holds (a
//! handover) has only the pre-grasp: nothing rests, so nothing is placed or lifted. Names
//! follow HPP's factory.

pub mod builder;
pub mod constraint;
mod placement;

pub use builder::GraphBuilder;
pub use constraint::{ConstraintSet, RelativePose};
pub use placement::{placement, resting, Resting};

use crate::model::{Anchor, Geometry};
use crate::{Error, Result};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};

/// A frame on a robot link that can hold handles.
#[derive(Debug, Clone, PartialEq)]
pub struct Gripper {
    /// Name, e.g. `ur5/gripper`.
    pub name: String,
    /// The link it is fixed to.
    pub link: usize,
    /// Its frame in the link; at a grasp it coincides with the handle's frame.
    pub frame: Isometry3<f64>,
    /// Distance kept free in front of it when approaching (m).
    pub clearance: f64,
}

/// A frame on an object (or the environment) that a gripper can hold.
#[derive(Debug, Clone, PartialEq)]
pub struct Handle {
    /// Name, e.g. `box/handle`.
    pub name: String,
    /// The object it belongs to.
    pub object: String,
    /// The object's link.
    pub link: usize,
    /// Its frame in the object's link.
    pub frame: Isometry3<f64>,
    /// Distance kept free in front of it when approaching (m).
    pub clearance: f64,
    /// Direction, in the handle frame, along which the gripper moves in to grasp.
    pub approach: Vector3<f64>,
    /// Constrained components `x y z rx ry rz` of the grasp (false: free, e.g. a
    /// rotation about the approach axis for a symmetric handle).
    pub mask: [bool; 6],
    /// On the environment (a static obstacle): a grasp of it is a task for the robot
    /// (a hole to deburr, a point to touch) and nothing is carried; its chain is
    /// free → pre-grasp → grasp, with no placement waypoints.
    pub fixed: bool,
}

/// Fails unless `frame` is a finite pose (a unit quaternion) and `clearance` lies in
/// [`crate::bounds::CLEARANCE`].
fn check_part(kind: &str, name: &str, frame: &Isometry3<f64>, clearance: f64) -> Result<()> {
    check_frame(kind, name, frame)?;
    crate::bounds::CLEARANCE.check(&format!("{kind} `{name}`: `clearance`"), clearance)?;
    Ok(())
}

/// Fails unless `frame` of part `name` (a `kind`: gripper, camera, ...) is a finite pose
/// with a unit quaternion.
pub(crate) fn check_frame(kind: &str, name: &str, frame: &Isometry3<f64>) -> Result<()> {
    let t = frame.translation.vector;
    let q = frame.rotation.quaternion();
    if !(t.iter().all(|v| v.is_finite())
        && q.coords.iter().all(|v| v.is_finite())
        && (q.norm() - 1.0).abs() < 1e-6)
    {
        return Err(Error::Invalid(format!(
            "{kind} `{name}`: the frame is not a finite pose"
        )));
    }
    Ok(())
}

impl Gripper {
    /// Fails unless the frame is a finite pose and the clearance in range.
    pub fn validate(&self) -> Result<()> {
        check_part("gripper", &self.name, &self.frame, self.clearance)
    }
}

impl Handle {
    /// Fails unless the frame is a finite pose, the clearance in range and the approach a
    /// finite unit vector.
    pub fn validate(&self) -> Result<()> {
        check_part("handle", &self.name, &self.frame, self.clearance)?;
        if !(self.approach.iter().all(|v| v.is_finite())
            && (self.approach.norm() - 1.0).abs() < 1e-6)
        {
            return Err(Error::Invalid(format!(
                "handle `{}`: `approach` must be a finite unit vector, got {:?}",
                self.name,
                self.approach.as_slice()
            )));
        }
        Ok(())
    }

    /// Pose of the gripper frame in the handle frame at the pre-grasp: backed off along
    /// the approach by both clearances.
    pub fn pregrasp(&self, gripper: &Gripper) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(-self.approach * (self.clearance + gripper.clearance)),
            UnitQuaternion::identity(),
        )
    }
}

/// A flat convex polygon on a link: where objects rest, or the face they rest on.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactSurface {
    /// Name, e.g. `table/top`.
    pub name: String,
    /// Owner: an object's or an obstacle's name.
    pub owner: String,
    /// The link it is fixed to.
    pub link: usize,
    /// Its frame in the link: origin at the centroid, z along the outward normal.
    pub frame: Isometry3<f64>,
    /// The polygon's corners in its own frame's xy plane, counter-clockwise.
    pub polygon: Vec<Vector2<f64>>,
}

impl ContactSurface {
    /// A surface from corners given in the link frame, counter-clockwise seen from the
    /// outside (the normal points out of the body, as in HPP's `<contact>`).
    pub fn new(name: &str, owner: &str, link: usize, corners: &[Vector3<f64>]) -> Result<Self> {
        let bad = |m: &str| Error::Invalid(format!("contact surface `{name}`: {m}"));
        if corners.len() < 3 {
            return Err(bad("needs at least 3 corners"));
        }
        let c = corners.iter().fold(Vector3::zeros(), |a, p| a + p) / corners.len() as f64;
        // Newell's normal: robust for any planar polygon.
        let mut n = Vector3::zeros();
        for i in 0..corners.len() {
            let (p, q) = (corners[i], corners[(i + 1) % corners.len()]);
            n += Vector3::new(
                (p.y - q.y) * (p.z + q.z),
                (p.z - q.z) * (p.x + q.x),
                (p.x - q.x) * (p.y + q.y),
            );
        }
        let n = n
            .try_normalize(1e-12)
            .ok_or_else(|| bad("its corners are collinear"))?;
        if corners.iter().any(|p| (p - c).dot(&n).abs() > 1e-6) {
            return Err(bad("its corners are not in one plane"));
        }
        let x = (corners[1] - corners[0])
            .try_normalize(1e-12)
            .ok_or_else(|| bad("two corners coincide"))?;
        let x = (x - n * x.dot(&n)).normalize();
        let rot = UnitQuaternion::from_basis_unchecked(&[x, n.cross(&x), n]);
        let frame = Isometry3::from_parts(Translation3::from(c), rot);
        let polygon: Vec<Vector2<f64>> = corners
            .iter()
            .map(|p| {
                let l = frame.inverse_transform_point(&Point3::from(*p));
                Vector2::new(l.x, l.y)
            })
            .collect();
        for i in 0..polygon.len() {
            let (a, b, d) = (
                polygon[i],
                polygon[(i + 1) % polygon.len()],
                polygon[(i + 2) % polygon.len()],
            );
            let cross = (b - a).perp(&(d - b));
            if cross < -1e-12 {
                return Err(bad(
                    "the polygon is not convex (or not counter-clockwise about its outward normal)",
                ));
            }
        }
        Ok(ContactSurface {
            name: name.into(),
            owner: owner.into(),
            link,
            frame,
            polygon,
        })
    }

    /// The outward normal (the frame's z) in the link frame.
    pub fn normal(&self) -> Vector3<f64> {
        self.frame.rotation * Vector3::z()
    }

    /// Fails with [`Error::ContactInward`] when the normal points into the body whose
    /// collision `shapes` (in the frame of the surface's link, called `link`) the surface
    /// lies on: just behind the surface's centroid there is no shape and just in front of
    /// it there is, as when the corners of a face are listed clockwise seen from outside.
    /// A surface that lies on no shape (or inside one) is not judged.
    pub fn check_outward(&self, link: &str, shapes: &[&Geometry]) -> Result<()> {
        let n = self.normal();
        let c = Point3::from(self.frame.translation.vector);
        let extent = self.polygon.iter().map(|p| p.norm()).fold(0.0, f64::max);
        // A millimetre, or less on a small surface: the corners are declared on the face.
        let eps = 1e-3_f64.min(0.1 * extent);
        let solid = |p: Point3<f64>| {
            shapes
                .iter()
                .any(|g| g.touches(&Isometry3::identity(), &p, 0.0))
        };
        if solid(c + n * eps) && !solid(c - n * eps) {
            return Err(Error::ContactInward {
                contact: self.name.clone(),
                link: link.to_string(),
            });
        }
        Ok(())
    }

    /// Whether the point (in the surface frame's xy plane) lies inside the polygon.
    pub fn contains(&self, p: &Vector2<f64>) -> bool {
        (0..self.polygon.len()).all(|i| {
            let (a, b) = (self.polygon[i], self.polygon[(i + 1) % self.polygon.len()]);
            (b - a).perp(&(p - a)) >= -1e-12
        })
    }
}

/// What a state of the graph means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StateKind {
    /// No grasp: every object rests on a surface.
    Free,
    /// The gripper is backed off from the handle along its approach; the object rests.
    Pregrasp,
    /// The gripper holds the handle and the object still rests.
    Intersec,
    /// The gripper holds the handle and the object is lifted by the clearance.
    Preplace,
    /// The gripper holds the handle.
    Grasped,
}

/// A grasp: a gripper holding a handle, both by index in the graph's lists. Ordered by
/// gripper, then handle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Grasp {
    /// The gripper, in [`Graph::grippers`].
    pub gripper: usize,
    /// The handle, in [`Graph::handles`].
    pub handle: usize,
}

impl Grasp {
    /// Gripper `gripper` holding handle `handle`.
    pub fn new(gripper: usize, handle: usize) -> Grasp {
        Grasp { gripper, handle }
    }
}

/// Written as `[gripper, handle]`, as graphs have always been.
impl serde::Serialize for Grasp {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        (self.gripper, self.handle).serialize(s)
    }
}

/// A state (mode) of the graph.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct State {
    /// HPP-style name: `free`, `ur5/gripper grasps box/handle`, `... | f_pregrasp`, and
    /// for several grasps `a/gripper grasps box/top : b/gripper grasps box/bottom`.
    pub name: String,
    /// What it means.
    pub kind: StateKind,
    /// The grasp it concerns: for a waypoint state the one its chain takes or releases,
    /// for a grasped state its only grasp (none when it has several: see `held`).
    pub grasp: Option<Grasp>,
    /// The grasps held throughout, by gripper index: all of a grasped state's; for a
    /// waypoint state, those of the state its chain starts from (`grasp` is not among them).
    pub held: Vec<Grasp>,
}

impl State {
    /// The grasps whose constraints hold in the state: `held`, and `grasp` once the
    /// gripper is on its handle (grasp while placed, pre-place).
    pub fn grasps(&self) -> Vec<Grasp> {
        let mut out = self.held.clone();
        if let Some(g) = self.grasp {
            if matches!(self.kind, StateKind::Intersec | StateKind::Preplace) && !out.contains(&g) {
                out.push(g);
                out.sort();
            }
        }
        out
    }
}

/// How an edge moves the cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EdgeKind {
    /// The robots move, every object rests where it is (path constraint: objects fixed).
    Transit,
    /// The robots move, the held object moves with its gripper.
    Transfer,
    /// A short motion between a state and the next waypoint of a grasp.
    Waypoint,
}

/// An edge (transition) of the graph.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Edge {
    /// HPP-style name: `Loop | f`, `ur5/gripper > box/handle | f_01`, `... < ... | 0-0_10`.
    pub name: String,
    /// State it leaves.
    pub from: usize,
    /// State it reaches.
    pub to: usize,
    /// How it moves.
    pub kind: EdgeKind,
    /// The state whose constraints hold along the motion.
    pub along: usize,
    /// The edge that undoes it.
    pub reverse: usize,
}

/// Which gripper may hold which handle, and which grasps may not be held together.
#[derive(Debug, Clone, Default)]
pub struct GraspRules {
    /// `(gripper name, handle name)` pairs that are forbidden.
    pub forbid: Vec<(String, String)>,
    /// Combinations of `(gripper name, handle name)` grasps that are forbidden: the factory
    /// makes no state that holds all the grasps of one of them (nor the chains into it).
    pub forbid_together: Vec<Vec<(String, String)>>,
}

/// The constraint graph of a cell.
#[derive(Debug, Clone)]
pub struct Graph {
    /// Grippers.
    pub grippers: Vec<Gripper>,
    /// Handles.
    pub handles: Vec<Handle>,
    /// Surfaces of the environment objects may rest on.
    pub env_surfaces: Vec<ContactSurface>,
    /// Faces of the objects they may rest on.
    pub object_surfaces: Vec<ContactSurface>,
    /// States, `free` first.
    pub states: Vec<State>,
    /// Edges.
    pub edges: Vec<Edge>,
}

impl Graph {
    /// HPP's factory: the states are the combinations of allowed grasps (each gripper
    /// holds at most one handle, each handle is held by at most one gripper); from each
    /// combination, in the order they are found (`free` first, then by number of grasps),
    /// every grasp that can be added has its chain: free → pre-grasp → grasp-while-placed
    /// → pre-place → grasped when its object rests, pre-grasp → grasped when another
    /// gripper holds the object (a handover) or the handle is on the environment; the
    /// reverse edges, and the transit and transfer loops (grasps gripper-major). A cell
    /// with one gripper gets exactly the chains of a [`GraphBuilder`] from `free`.
    pub fn factory(
        grippers: Vec<Gripper>,
        handles: Vec<Handle>,
        env_surfaces: Vec<ContactSurface>,
        object_surfaces: Vec<ContactSurface>,
        rules: &GraspRules,
    ) -> Result<Graph> {
        if grippers.is_empty() || handles.is_empty() {
            return Err(Error::Graph(
                "a graph needs at least one gripper and one handle".into(),
            ));
        }
        grippers.iter().try_for_each(Gripper::validate)?;
        handles.iter().try_for_each(Handle::validate)?;
        let mut b = GraphBuilder::new(grippers, handles, env_surfaces, object_surfaces);
        let n = b.handles().len();
        for hi in 0..n {
            b.check_faces(hi)?;
        }
        for hi in 0..n {
            b.check_env(hi)?;
        }
        let index = |what: &'static str, names: Vec<&str>, name: &str| {
            names
                .iter()
                .position(|x| *x == name)
                .ok_or_else(|| Error::unknown(what, name, names.iter().copied()))
        };
        let mut together: Vec<Vec<Grasp>> = Vec::new();
        for combo in &rules.forbid_together {
            let gn: Vec<&str> = b.grippers().iter().map(|g| g.name.as_str()).collect();
            let hn: Vec<&str> = b.handles().iter().map(|h| h.name.as_str()).collect();
            let mut set = Vec::new();
            for (g, h) in combo {
                set.push(Grasp::new(
                    index("gripper", gn.clone(), g)?,
                    index("handle", hn.clone(), h)?,
                ));
            }
            together.push(set);
        }
        let mut allowed = Vec::new();
        for gi in 0..b.grippers().len() {
            for hi in 0..n {
                let (g, h) = (&b.grippers()[gi].name, &b.handles()[hi].name);
                if !rules.forbid.iter().any(|(a, c)| a == g && c == h) {
                    allowed.push((gi, hi));
                }
            }
        }
        // Combinations in the order they are found: a breadth-first walk from `free`, so
        // the one-grasp chains come first and in the order one gripper alone gives them.
        let mut todo = vec![0];
        let mut k = 0;
        while k < todo.len() {
            let s = todo[k];
            k += 1;
            let held = b.states()[s].held.clone();
            for &(gi, hi) in &allowed {
                if held.iter().any(
                    |&Grasp {
                         gripper: g,
                         handle: h,
                     }| g == gi || h == hi,
                ) {
                    continue;
                }
                let mut set = held.clone();
                set.push(Grasp::new(gi, hi));
                set.sort();
                if together
                    .iter()
                    .any(|c| !c.is_empty() && c.iter().all(|x| set.contains(x)))
                {
                    continue;
                }
                let known = b
                    .states()
                    .iter()
                    .position(|x| x.kind == StateKind::Grasped && x.held == set);
                let target = b.chain_from(s, gi, hi, known);
                if known.is_none() {
                    todo.push(target);
                }
            }
        }
        b.build()
    }

    /// The grasp of `grasp = (gripper, handle)` as a constraint: the gripper frame on the
    /// handle frame (`pre`: backed off along the approach by both clearances), on the
    /// handle's mask.
    pub fn grasp_constraint(&self, grasp: Grasp, pre: bool) -> RelativePose {
        let (g, h) = (&self.grippers[grasp.gripper], &self.handles[grasp.handle]);
        RelativePose {
            name: format!(
                "{} {} {}",
                g.name,
                if pre { "pregrasps" } else { "grasps" },
                h.name
            ),
            a: Anchor {
                link: h.link,
                offset: h.frame,
            },
            b: Anchor {
                link: g.link,
                offset: g.frame,
            },
            target: if pre {
                h.pregrasp(g)
            } else {
                Isometry3::identity()
            },
            mask: h.mask,
        }
    }

    /// The state called `name`.
    pub fn state(&self, name: &str) -> Result<usize> {
        self.states
            .iter()
            .position(|s| s.name == name)
            .ok_or_else(|| {
                Error::unknown("state", name, self.states.iter().map(|s| s.name.as_str()))
            })
    }

    /// The grasped state where handle `handle` (full name) is held alone: the state a
    /// visit of that handle goes to. Fails when the graph has no such handle, or when no
    /// gripper, or several, may hold it (then the state has to be named).
    pub fn grasped_state(&self, handle: &str) -> Result<usize> {
        let hi = self
            .handles
            .iter()
            .position(|x| x.name == handle)
            .ok_or_else(|| Error::Graph(format!("handle `{handle}` is not in the graph")))?;
        let grasps: Vec<usize> = (0..self.states.len())
            .filter(|&s| {
                self.states[s].kind == StateKind::Grasped
                    && self.states[s].grasp.map(|x| x.handle) == Some(hi)
            })
            .collect();
        match grasps[..] {
            [s] => Ok(s),
            [] => Err(Error::Graph(format!("no gripper may hold `{handle}`"))),
            _ => Err(Error::Graph(format!(
                "several grippers may hold `{handle}`: name the state, e.g. `{}`",
                self.states[grasps[0]].name
            ))),
        }
    }

    /// The edge called `name`.
    pub fn edge(&self, name: &str) -> Result<usize> {
        self.edges
            .iter()
            .position(|e| e.name == name)
            .ok_or_else(|| Error::unknown("edge", name, self.edges.iter().map(|e| e.name.as_str())))
    }

    /// The edges leaving `state`.
    pub fn out_edges(&self, state: usize) -> impl Iterator<Item = usize> + '_ {
        self.edges
            .iter()
            .enumerate()
            .filter(move |(_, e)| e.from == state)
            .map(|(i, _)| i)
    }

    /// The constraints that hold along edge `e` and at its target, described for people.
    pub fn describe_edge(&self, e: &Edge) -> Vec<String> {
        let target = &self.states[e.to];
        let mut out = Vec::new();
        match e.kind {
            EdgeKind::Transit => {
                out.push("path: every object fixed at its start pose (leaf)".to_string())
            }
            EdgeKind::Transfer => {
                out.push("path: the held object moves with its gripper".to_string())
            }
            EdgeKind::Waypoint => {
                let along = &self.states[e.along];
                let carrier = along
                    .held
                    .iter()
                    .find(|&&Grasp { handle: x, .. }| !self.handles[x].fixed);
                let handover = matches!(target.kind, StateKind::Pregrasp | StateKind::Grasped)
                    && matches!(
                        self.states[e.from].kind,
                        StateKind::Pregrasp | StateKind::Grasped
                    )
                    && carrier.is_some();
                if let (
                    true,
                    Some(&Grasp {
                        gripper: ci,
                        handle: chi,
                    }),
                ) = (handover, carrier)
                {
                    out.push(format!(
                        "path: {} carried by {}",
                        self.handles[chi].object, self.grippers[ci].name
                    ));
                } else if let Some(Grasp {
                    gripper: gi,
                    handle: hi,
                }) = target.grasp.or(self.states[e.from].grasp)
                {
                    let (gr, h) = (&self.grippers[gi], &self.handles[hi]);
                    let placed = matches!(
                        self.states[e.along].kind,
                        StateKind::Free | StateKind::Pregrasp
                    );
                    let into = self.states[e.to].kind == StateKind::Grasped
                        || self.states[e.from].kind == StateKind::Grasped;
                    out.push(if h.fixed && into {
                        format!(
                            "path: {} moves straight along the approach of {}",
                            gr.name, h.name
                        )
                    } else if h.fixed {
                        "path: every object fixed at its start pose (leaf)".into()
                    } else if placed {
                        "path: the object rests, fixed at its pose (leaf)".into()
                    } else {
                        format!("path: {} held by {}", h.name, gr.name)
                    });
                }
            }
        }
        if let Some(Grasp {
            gripper: gi,
            handle: hi,
        }) = target.grasp
        {
            let (gr, h) = (&self.grippers[gi], &self.handles[hi]);
            out.push(match target.kind {
                StateKind::Pregrasp => format!(
                    "target: {} at {:.3} m before {} along its approach",
                    gr.name,
                    h.clearance + gr.clearance,
                    h.name
                ),
                StateKind::Intersec => format!(
                    "target: {} on {} (mask {:?}), object resting",
                    gr.name, h.name, h.mask
                ),
                StateKind::Preplace => format!(
                    "target: object held, lifted {:.3} m off its surface along the normal",
                    h.clearance
                ),
                _ => format!("target: {} holds {}", gr.name, h.name),
            });
        } else if target.held.len() > 1 {
            let all: Vec<String> = target
                .held
                .iter()
                .map(
                    |&Grasp {
                         gripper: gi,
                         handle: hi,
                     }| {
                        format!("{} holds {}", self.grippers[gi].name, self.handles[hi].name)
                    },
                )
                .collect();
            out.push(format!("target: {}", all.join(" and ")));
        }
        out
    }

    /// Graphviz DOT text of the graph: waypoint states as boxes, loops as self-edges.
    pub fn to_dot(&self) -> String {
        let mut out = String::from("digraph constraint_graph {\n  rankdir=LR;\n");
        for (i, s) in self.states.iter().enumerate() {
            let shape = if matches!(s.kind, StateKind::Free | StateKind::Grasped) {
                "ellipse"
            } else {
                "box"
            };
            out.push_str(&format!(
                "  s{i} [label=\"{}\", shape={shape}];\n",
                s.name.replace('"', "\\\"")
            ));
        }
        for e in &self.edges {
            out.push_str(&format!(
                "  s{} -> s{} [label=\"{}\"];\n",
                e.from,
                e.to,
                e.name.replace('"', "\\\"")
            ));
        }
        out.push_str("}\n");
        out
    }
}
