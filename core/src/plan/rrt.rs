//! The bidirectional manipulation RRT.
//!
//! Each iteration grows one tree from its node nearest to a random sample, along an edge
//! drawn among its state's (loops and grasps, releases where regrasping can help), and
//! tries to connect every new node to the other tree's nearest nodes on the same leaf.
//! Targets are projections of the sample onto the edge's target state with the leaf of
//! the node (the book's "Manipulation planning"); a grasp's or a release's waypoints are generated in one
//! go. Two refinements make the trees meet where leaves form a continuum:
//!
//! * **Leaf-aware targets** ([`Hint`]): a grasp of a handle with free components, or a
//!   release, may aim at a leaf only the other tree has — held as it holds the handle, or
//!   resting where it rests the object — instead of one drawn at random, which two trees
//!   would share with probability zero.
//! * **Regrasps that use their resting place**: releases skip faces the gripper holds the
//!   object from, end by retreating along the approach, and go on with up to
//!   [`REGRASP_TRIES`] grasps by other handles from the new resting place.
//!
//! With several grippers a target moves only the arm the edge concerns (see
//! `Planner::moving`). A **handover** (a grasp of an object another gripper carries) is
//! generated in one go too: the taking arm to its pre-grasp and onto the handle with the
//! carrying arm and the object still, then at once the release of the carrying grasp. The
//! state where both hold the object is a closed chain; it is only passed through (its
//! configurations satisfy both grasps; every motion in and out lies in a one-grasp state,
//! the object carried by the gripper that keeps it).
//!
//! Grippers may also each carry an object of their own: a node's leaf is then the pose of
//! every carried object in its gripper, a grasp of a resting object leaves the carrying
//! arms still, and every motion carries each object with its gripper (collisions checked
//! for all of them, between themselves too).
//!
//! This file holds the planner's shared context, the tree growth and the search loop;
//! where each kind of step goes is in `target`, how the trees' meeting becomes a plan in
//! `assembly`, and what keeps a held object upright in `upright`.

mod assembly;
mod target;
mod upright;

use crate::graph::Grasp;
pub(in crate::plan) use assembly::assemble;
use assembly::finish;

use super::path::{Plan, Segment};
use super::topp::{self, Corner};
use super::{carried_all, closed, edge_carried, edge_carried_all, Problem};
use crate::cell::Cell;
use crate::collision::{Attachment, CollisionData, PathValidation};

use crate::graph::{
    placement, resting, ConstraintSet, ContactSurface, EdgeKind, Graph, RelativePose, Resting,
    StateKind,
};
use crate::model::{forward_kinematics, space, Anchor, Data, JointKind};
use crate::solve::{project, ProjectorOptions};
use nalgebra::{DVector, Isometry3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::time::Instant;

/// How to solve.
#[derive(Debug, Clone)]
pub struct SolveOptions {
    /// Seed of every random choice: the same seed gives the same plan.
    pub seed: u64,
    /// Wall-clock budget of the RRT (s).
    pub timeout: f64,
    /// Iteration budget of the RRT.
    pub max_iterations: usize,
    /// Shorten the path before timing it (random and partial shortcuts, pruning; see the
    /// book's "Manipulation planning").
    pub optimize: bool,
    /// Random shortcut attempts per round of shortening of each stretch of the path.
    pub shortcut_attempts: usize,
    /// Acceleration limit of every robot coordinate (rad/s² or m/s²).
    pub acceleration: f64,
    /// Fraction of the URDF velocity limits the timing uses, in [0.001, 1].
    pub velocity_scale: f64,
    /// Largest deviation of a corner's arc from the corner it replaces (rad or m, in the
    /// norm of the robot coordinates); halved until the arc is free of collisions, the
    /// corner kept (a stop) when even an eighth of it is not. 0 keeps every corner.
    pub blend: f64,
    /// Called every 100 iterations with (iteration, nodes in both trees).
    pub progress: Option<fn(usize, usize)>,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            seed: 1,
            timeout: 10.0,
            max_iterations: 200_000,
            optimize: true,
            shortcut_attempts: 100,
            acceleration: 3.0,
            velocity_scale: 1.0,
            blend: DEFAULT_BLEND,
            progress: None,
        }
    }
}

/// The default largest deviation of a corner's arc from the corner (rad, in the norm of
/// the robot coordinates). It keeps the arc within 0.1 rad of the validated corner — at
/// most about 0.1 m at the gripper of a metre-long arm, and the arc is checked for
/// collisions like every motion — and makes a right-angle corner an arc of radius 0.24 rad,
/// passed at up to √(a r) ≈ 0.85 rad/s under 3 rad/s² instead of stopping. Smaller
/// deviations gain less time; larger ones collide more often and are halved (the book's
/// performance page has the durations for 0.05, 0.1 and 0.2).
pub const DEFAULT_BLEND: f64 = 0.1;

/// Tries of a corner's blend: the deviation, then half of it, a quarter and an eighth.
const BLEND_TRIES: usize = 4;

/// Largest distance (rad or m, robot coordinates' norm) between a corner's arc and the
/// chords it is checked along: with arms' Jacobians under 1.5 m per rad, a quarter of a
/// millimetre at the gripper, well inside the margins collision checks are made with.
const CHORD_SAGITTA: f64 = 2.5e-4;

/// What happened on one edge while planning.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct EdgeStats {
    /// The edge.
    pub edge: String,
    /// Times it was chosen.
    pub attempts: usize,
    /// Target configurations that could not be projected onto its constraints.
    pub projection_failures: usize,
    /// Targets outside the joint limits.
    pub out_of_bounds: usize,
    /// Targets in collision.
    pub collisions: usize,
    /// Motions blocked by a collision on the way.
    pub path_collisions: usize,
    /// Motions added to a tree.
    pub successes: usize,
    /// Of those, motions added to the goal tree.
    pub goal_tree: usize,
    /// Times it was left out of the draw (a grasp from the side of the face its object
    /// rests on, or of an object something else rests on).
    pub skipped: usize,
    /// Motions refused because an upright object held on them would tilt past its
    /// tolerance.
    pub tilts: usize,
    /// Link pairs of its targets in collision, with their counts, most frequent first
    /// (filled in a [`PlanFailure`]).
    pub collision_pairs: Vec<((String, String), usize)>,
    /// Link pairs that blocked its motions, with their counts, most frequent first
    /// (filled in a [`PlanFailure`]).
    pub blocked_pairs: Vec<((String, String), usize)>,
}

/// How far the search got into one state.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct StateStats {
    /// The state.
    pub state: String,
    /// Nodes in it, in the start and the goal tree.
    pub nodes: [usize; 2],
}

/// Why planning failed, with what each edge went through and which states each tree
/// reached.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PlanFailure {
    /// What stopped the search.
    pub reason: String,
    /// RRT iterations done.
    pub iterations: usize,
    /// Time spent (s).
    pub elapsed: f64,
    /// Nodes in the start and the goal tree.
    pub nodes: [usize; 2],
    /// Per edge statistics.
    pub edges: Vec<EdgeStats>,
    /// Per state: nodes of each tree in it (every state of the graph, in its order; empty
    /// for a tour, which grows no trees).
    pub states: Vec<StateStats>,
    /// What the statistics say, for a person: the collision that refused the start or the
    /// goal, the grasps that never held their object (boxed: a failure is made once per
    /// failed solve, and a `Result` carrying it stays small).
    pub details: Box<FailureDetails>,
}

/// The diagnosis of a [`PlanFailure`].
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct FailureDetails {
    /// When the start or the goal configuration is refused for a collision: which pair,
    /// how close, and how to free it.
    pub collision: Option<ConfigCollision>,
    /// Per grasp out of `free` that never got its object held: why (never tried, or
    /// which step of its chain failed and how). Empty when the search did not start.
    pub grasps: Vec<GraspReport>,
}

/// An object resting on a surface of the body it collides with: the pair a resting
/// contact puts in collision.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RestingContact {
    /// The object.
    pub object: String,
    /// The surface it rests on.
    pub surface: String,
    /// How far to lift it along the surface's normal to clear it by 0.1 mm (m).
    pub lift: f64,
}

/// A start or goal configuration in collision: the pair of links, and how to free it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, thiserror::Error)]
#[error("{}{}", self.summary(), self.advice().map(|a| format!(". {a}")).unwrap_or_default())]
pub struct ConfigCollision {
    /// `start` or `goal` (a tour's `end`).
    pub which: String,
    /// The two links.
    pub links: (String, String),
    /// Their signed distance (m): 0 when they touch, negative when they overlap by as much.
    pub distance: f64,
    /// When one of them is an object resting on a surface of the other.
    pub resting: Option<RestingContact>,
}

impl ConfigCollision {
    /// `the start configuration is in collision: `a` touches `b` (distance 0.00 mm)`.
    pub fn summary(&self) -> String {
        let (a, b) = (&self.links.0, &self.links.1);
        let contact = if self.distance < -1e-9 {
            format!("`{a}` overlaps `{b}` by {:.2} mm", -self.distance * 1e3)
        } else {
            format!(
                "`{a}` touches `{b}` (distance {:.2} mm)",
                self.distance.max(0.0) * 1e3
            )
        };
        format!(
            "the {} configuration is in collision: {contact}",
            self.which
        )
    }

    /// For an object resting on the other body: the rule, and how far to lift it.
    pub fn advice(&self) -> Option<String> {
        self.resting.as_ref().map(|r| {
            format!(
                "An object resting on a surface is checked against the surface's body like any other pair, and shapes that touch collide: lift `{}` by {:.2} mm along the normal of `{}` (the planner puts objects down {:.1} mm above their surface; up to 1 mm off still counts as resting on it)",
                r.object,
                r.lift * 1e3,
                r.surface,
                PLACE_GAP * 1e3
            )
        })
    }
}

/// Why a grasp out of `free` never got its object held.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GraspReport {
    /// The gripper.
    pub gripper: String,
    /// The handle.
    pub handle: String,
    /// The first edge of its chain that never succeeded.
    pub edge: String,
    /// Why.
    pub why: GraspBlocked,
}

impl std::fmt::Display for GraspReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} grasping {}: {}", self.gripper, self.handle, self.why)
    }
}

/// Why one step of a grasp's chain never succeeded.
#[derive(Debug, Clone, PartialEq, serde::Serialize, thiserror::Error)]
#[serde(rename_all = "snake_case")]
pub enum GraspBlocked {
    /// Never tried: the gripper would come to the handle from the side of the face the
    /// object rests on, through the surface under it.
    #[error("never tried ({skipped} times left out): its approach comes from the side of face `{face}`, which `{object}` rests on (on `{surface}`): the gripper would have to come through `{surface}`. Turn the handle's frame or its `approach` (the direction, in the handle frame, along which the gripper moves in) so that the gripper comes from another side")]
    ApproachThroughSupport {
        /// The object.
        object: String,
        /// Its face resting on the surface.
        face: String,
        /// The surface.
        surface: String,
        /// Times the planner left the grasp out.
        skipped: usize,
    },
    /// Never tried: another object rests on a support surface of the object, which is
    /// locked while it does (lifting it would leave what rests on it floating).
    #[error("never tried ({skipped} times left out): `{above}` rests on `{surface}`, and `{object}` is not taken while something rests on it (`{above}` would float). Take `{above}` off first: give it a handle a gripper can take, or a goal that leaves `{object}` where it is")]
    Locked {
        /// The object that cannot be taken.
        object: String,
        /// The object resting on it.
        above: String,
        /// The support surface of `object` it rests on.
        surface: String,
        /// Times the planner left the grasp out.
        skipped: usize,
    },
    /// Never tried, for another reason (no node of the search was where it starts).
    #[error("never tried: no node of the search reached the state it starts from")]
    NeverTried,
    /// Its target was tried and never found or valid: the dominant failure.
    #[error("{target}: {failure} ({count} of {tried} tries)")]
    Failed {
        /// The waypoint aimed at: `pre-grasp`, `grasp`, `lift` or `held`.
        target: String,
        /// What went wrong most often.
        failure: StepFailure,
        /// How often it went wrong so.
        count: usize,
        /// Tries of the step.
        tried: usize,
    },
}

/// What went wrong with a target of an edge.
#[derive(Debug, Clone, PartialEq, serde::Serialize, thiserror::Error)]
#[serde(rename_all = "snake_case")]
pub enum StepFailure {
    /// No configuration satisfies its constraints (no inverse-kinematics solution near
    /// the tries: out of reach, or the approach direction unreachable).
    #[error("no configuration reaches it (the projection onto its constraints failed: out of reach, or not in that direction)")]
    NoSolution,
    /// Its solutions lie outside the joint limits.
    #[error("out of joint limits")]
    OutOfLimits,
    /// Its configurations collide, most often this pair of links.
    #[error("in collision, most often `{}` with `{}`", .0.0, .0.1)]
    InCollision((String, String)),
    /// The motion to it is blocked, most often by this pair of links.
    #[error("the motion there is blocked, most often `{}` by `{}`", .0.0, .0.1)]
    Blocked((String, String)),
}

impl std::fmt::Display for PlanFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "no plan: {} after {} iterations ({:.2} s; trees of {} and {} nodes)",
            self.reason, self.iterations, self.elapsed, self.nodes[0], self.nodes[1]
        )?;
        if let Some(advice) = self
            .details
            .collision
            .as_ref()
            .and_then(ConfigCollision::advice)
        {
            writeln!(f, "  {advice}")?;
        }
        if !self.details.grasps.is_empty() {
            writeln!(f, "  grasps that never held their object:")?;
        }
        for g in &self.details.grasps {
            writeln!(f, "  {g}")?;
        }
        for e in self.edges.iter().filter(|e| e.attempts > 0) {
            writeln!(
                f,
                "  {:<45} tried {:>6}  projection failed {:>6}  out of limits {:>5}  in collision {:>6}  blocked {:>6}  added {:>5} (start {:>5}, goal {:>5}){}",
                e.edge, e.attempts, e.projection_failures, e.out_of_bounds, e.collisions, e.path_collisions, e.successes,
                e.successes - e.goal_tree, e.goal_tree,
                if e.successes == 0 { "  <- never succeeded" } else if e.goal_tree == 0 { "  <- never in the goal tree" } else if e.goal_tree == e.successes { "  <- never in the start tree" } else { "" }
            )?;
        }
        if !self.states.is_empty() {
            writeln!(f, "  states reached (nodes of the start / goal tree):")?;
        }
        for s in &self.states {
            let [a, b] = s.nodes;
            writeln!(
                f,
                "  {:<45} {a:>6} / {b:>6}{}",
                s.state,
                match (a, b) {
                    (0, 0) => "  <- neither tree got here",
                    (0, _) => "  <- the start tree never got here",
                    (_, 0) => "  <- the goal tree never got here",
                    _ => "",
                }
            )?;
        }
        Ok(())
    }
}

/// So that `?` turns a failed plan into a `Box<dyn Error>` (or an `anyhow::Error`) in an app.
impl std::error::Error for PlanFailure {}

#[derive(Debug, Clone)]
struct Node {
    q: DVector<f64>,
    state: usize,
    parent: Option<(usize, usize)>,
    /// In a carried state, each carried object's pose in its gripper's link (the leaf),
    /// in the order of `carried_all`.
    held: Vec<Isometry3<f64>>,
    /// In a free or grasped state, the leaf it lies on (an index in `Planner::leaves`).
    leaf: Option<usize>,
}

/// A leaf of a free or grasped state (its objects at fixed resting poses, or held as
/// they are held): where the trees can meet along the state's loop edge.
#[derive(Debug, Clone)]
struct Leaf {
    /// The node that found it first: (tree, index).
    first: (usize, usize),
    /// Per tree, the nodes on it.
    nodes: [Vec<usize>; 2],
}

/// A leaf of the other tree that a target should land on, so that the two trees can meet
/// there (HPP connects by projecting onto the other tree's leaf).
#[derive(Debug, Clone, Copy)]
enum Hint {
    /// Take `grasp` held as the other tree holds it: `err` is the gripper-in-handle error
    /// of the grasp constraint at one of its grasped nodes (its free components are the
    /// leaf of a symmetric handle).
    Grasp { grasp: Grasp, err: [f64; 6] },
    /// Put the object down where the other tree has it resting: face `face` on surface
    /// `env`, `err` the placement error (at no lift) of that resting pose.
    Place {
        env: usize,
        face: usize,
        err: [f64; 6],
    },
}

/// Whether the floating-joint blocks at `i` of two configurations are one pose: equal
/// translations, and quaternions equal up to sign (q and −q are one rotation).
fn same_pose(a: &DVector<f64>, b: &DVector<f64>, i: usize) -> bool {
    if (0..3).any(|k| (a[i + k] - b[i + k]).abs() > 1e-9) {
        return false;
    }
    let dot: f64 = (3..7).map(|k| a[i + k] * b[i + k]).sum();
    dot.abs() > 1.0 - 1e-12
}

/// Weight of a release edge against 1 for loops and grasps (box flip, seeds 1–3, measured
/// before regrasps used their resting place: 0.25 gave 30 / 15 / 8 s, 1.0 gave 9 / 14 / 5 s,
/// 2.0 no faster with longer plans).
const RELEASE_WEIGHT: f64 = 1.0;

/// Probability that a grasp of a handle with free components, or a release, aims at a
/// leaf of the other tree when it has one (see [`Hint`]).
const HINT_PROBABILITY: f64 = 0.5;

/// Probability that a pre-grasp target is solved for from the node's arm rather than from
/// the sample's. From the sample, the UR5 of the pick-and-place problem grasped with its
/// shoulder turned back (2.85 rad) on every seed and carried the box 2.7 m around its
/// back; from the node, on the branch nearest the arm, 0.7 m over the wall (seeds 1–20,
/// 0.75 keeps the median at 0.8 m; 1.0 gains little and leaves a blocked branch untried).
const LOCAL_IK_PROBABILITY: f64 = 0.75;

/// Grasps tried from a new resting place a release reached before giving it up (box flip,
/// 30 seeds: with 1 try planning takes a median of 3000 iterations, with 4 tries 1850, 8
/// tries 1320, 16 tries 1570).
const REGRASP_TRIES: usize = 8;

/// How far above its surface the planner puts an object down (m): resting exactly on it
/// would be a contact; HPP's problems use the same 0.1 mm.
const PLACE_GAP: f64 = 1e-4;

/// The points of a motion [`Planner::motion_free`] looks at before marching along it, in
/// bisection order.
const PROBES: [f64; 3] = [0.5, 0.25, 0.75];

/// Pairs unchecked while grippers approach or hold handles: each gripper's body × its
/// handle's body (an object, or the obstacle a fixed handle is on), `info` holding
/// (gripper, handle link) pairs.
fn skip_fn<'s>(
    geom_link: &'s [usize],
    gripper_geoms: &'s [Vec<bool>],
    info: Vec<(usize, usize)>,
) -> impl Fn(usize, usize) -> bool + 's {
    move |a: usize, b: usize| {
        info.iter().any(|&(g, link)| {
            let gg = &gripper_geoms[g];
            (geom_link[a] == link && gg[b]) || (geom_link[b] == link && gg[a])
        })
    }
}

pub(super) struct Planner<'a> {
    pub(super) cell: &'a Cell,
    pub(super) graph: &'a Graph,
    data: CollisionData,
    pub(super) kin: Data,
    pub(super) rng: ChaCha8Rng,
    pub(super) robot_q: Vec<usize>,
    robot_cols: Vec<bool>,
    /// Coordinates held still for the whole plan, with their values: end effectors' own
    /// joints (fingers), which move no gripper frame; set from the start by [`Self::hold`].
    held: Vec<(usize, f64)>,
    /// Coordinates a sample draws, held ones included.
    sampled_q: Vec<usize>,
    vmax: Vec<f64>,
    /// Per geometry: the object (index in cell.objects) it belongs to.
    object_of: Vec<Option<usize>>,
    /// Per geometry: its link.
    geom_link: Vec<usize>,
    /// Per gripper, per geometry: whether it is on the gripper's body.
    gripper_geoms: Vec<Vec<bool>>,
    /// Per gripper, the robot coordinates that move it.
    gripper_q: Vec<Vec<usize>>,
    /// Per gripper, the velocity columns that move it.
    gripper_v: Vec<Vec<usize>>,
    /// While a handover's target is made: the gripper that carries the object, whose
    /// coordinates projections leave as they are (moving them would move the object).
    keep: Option<usize>,
    pub(super) stats: Vec<EdgeStats>,
    projector: ProjectorOptions,
    /// The leaf the grasp or release chain being generated aims at.
    hint: Option<Hint>,
    /// Leaves of free and grasped states met so far.
    leaves: Vec<Leaf>,
    /// Per state, `carried_all` (asked on every collision check and leaf comparison).
    carried: Vec<Vec<Grasp>>,
    /// Per state, the objects it carries, by index in `cell.objects`.
    carried_objects: Vec<Vec<usize>>,
    /// Per edge, `edge_carried_all`.
    pub(super) edge_carried: Vec<Vec<Grasp>>,
    /// Per edge: counts of the link pairs (lower index first) of its targets in collision
    /// and of its blocked motions.
    pair_counts: Vec<[HashMap<(usize, usize), usize>; 2]>,
    /// Whether an object has a support surface (objects may be stacked): the searches
    /// made for stacking only (and their random draws) are skipped otherwise.
    stacking: bool,
    /// Whether an object with a support surface is somewhere else in the goal: what rests
    /// on it may have to be put down elsewhere for a while, so releases are offered.
    unstack: bool,
}

/// How far along the grasps a state is: four steps per grasp held, and a waypoint state
/// one to three steps past the state its chain starts from. An edge to a higher rank
/// takes a grasp, to a lower one releases.
fn rank(graph: &Graph, state: usize) -> usize {
    let s = &graph.states[state];
    let step = match s.kind {
        StateKind::Free | StateKind::Grasped => 0,
        StateKind::Pregrasp => 1,
        StateKind::Intersec => 2,
        StateKind::Preplace => 3,
    };
    4 * s.held.len() + step
}

/// Whether the planner can move in `state`: its grasps (and the one its chain takes) are
/// of objects, either all of one (a handover) or each of its own (every gripper carries
/// its object). States that combine a grasp of the environment with another, or a closed
/// chain with a second object, are left out.
fn plannable(graph: &Graph, state: usize) -> bool {
    let s = &graph.states[state];
    let mut all = s.held.clone();
    all.extend(s.grasp);
    if all.len() <= 1 {
        return true;
    }
    let objects: Vec<&str> = all
        .iter()
        .map(|&Grasp { handle: h, .. }| graph.handles[h].object.as_str())
        .collect();
    let one = objects.iter().all(|o| *o == objects[0]);
    let distinct = (0..objects.len()).all(|i| !objects[i + 1..].contains(&objects[i]));
    all.iter()
        .all(|&Grasp { handle: h, .. }| !graph.handles[h].fixed)
        && (one || distinct)
}

impl<'a> Planner<'a> {
    pub(super) fn new(cell: &'a Cell, graph: &'a Graph, seed: u64) -> Self {
        let model = &cell.model;
        let object_links: Vec<usize> = cell.objects.iter().map(|o| o.link).collect();
        let mut robot_cols = vec![true; model.nv()];
        let mut robot_q = Vec::new();
        for (_, j) in model.actuated_joints() {
            if j.kind == JointKind::Floating {
                robot_cols[j.v_index..j.v_index + 6].fill(false);
            } else {
                robot_q.extend(j.q_index..j.q_index + j.nq());
            }
        }
        let object_of = model
            .geometries
            .iter()
            .map(|g| object_links.iter().position(|&l| l == g.link))
            .collect();
        let gripper_geoms = graph
            .grippers
            .iter()
            .map(|gr| {
                let support = model.support(gr.link);
                model
                    .geometries
                    .iter()
                    .map(|g| model.support(g.link) == support)
                    .collect()
            })
            .collect();
        let gripper_q: Vec<Vec<usize>> = graph
            .grippers
            .iter()
            .map(|gr| {
                let mut q: Vec<usize> = model
                    .support(gr.link)
                    .iter()
                    .map(|&j| &model.joints()[j])
                    .filter(|j| j.kind != JointKind::Floating)
                    .flat_map(|j| j.q_index..j.q_index + j.nq())
                    .collect();
                q.sort();
                q
            })
            .collect();
        let gripper_v = graph
            .grippers
            .iter()
            .map(|gr| {
                model
                    .support(gr.link)
                    .iter()
                    .map(|&j| &model.joints()[j])
                    .filter(|j| j.kind != JointKind::Floating)
                    .flat_map(|j| j.v_index..j.v_index + j.nv())
                    .collect()
            })
            .collect();
        // Fingers are held where the start has them (a gripper's joints are planned only
        // where they move its frame: those are in its support).
        let support_q: Vec<usize> = gripper_q.iter().flatten().copied().collect();
        let held: Vec<(usize, f64)> = cell
            .robots
            .iter()
            .flat_map(|r| r.gripper_coordinates.iter().copied())
            .filter(|i| !support_q.contains(i))
            .map(|i| (i, cell.default_q[i]))
            .collect();
        // Samples still draw a value for held coordinates (then overwritten), so the
        // random sequence, and every plan of a cell without fingers, stays as it was.
        let sampled_q = robot_q.clone();
        robot_q.retain(|i| !held.iter().any(|(h, _)| h == i));
        for (_, j) in model.actuated_joints() {
            if held.iter().any(|&(h, _)| h == j.q_index) && j.nq() == j.nv() {
                robot_cols[j.v_index..j.v_index + j.nv()].fill(false);
            }
        }
        let vl = model.velocity_limits();
        let vmax = (0..model.nv())
            .map(|k| if vl[k].is_finite() { vl[k] } else { 1.0 })
            .collect();
        Planner {
            cell,
            graph,
            data: cell.data(),
            kin: Data::new(model),
            rng: ChaCha8Rng::seed_from_u64(seed),
            robot_q,
            sampled_q,
            robot_cols,
            held,
            vmax,
            object_of,
            geom_link: model.geometries.iter().map(|g| g.link).collect(),
            gripper_geoms,
            gripper_q,
            gripper_v,
            keep: None,
            stats: graph
                .edges
                .iter()
                .map(|e| EdgeStats {
                    edge: e.name.clone(),
                    ..Default::default()
                })
                .collect(),
            projector: ProjectorOptions {
                tolerance: 1e-9,
                max_iterations: 30,
                ..Default::default()
            },
            hint: None,
            leaves: Vec::new(),
            carried: (0..graph.states.len())
                .map(|s| carried_all(graph, s))
                .collect(),
            carried_objects: (0..graph.states.len())
                .map(|s| {
                    carried_all(graph, s)
                        .iter()
                        .map(|&Grasp { handle: h, .. }| {
                            let name = &graph.handles[h].object;
                            cell.objects
                                .iter()
                                .position(|o| &o.name == name)
                                .expect("handles name objects of the cell")
                        })
                        .collect()
                })
                .collect(),
            edge_carried: graph
                .edges
                .iter()
                .map(|e| edge_carried_all(graph, e))
                .collect(),
            pair_counts: vec![Default::default(); graph.edges.len()],
            stacking: graph
                .env_surfaces
                .iter()
                .any(|s| cell.objects.iter().any(|o| o.name == s.owner)),
            unstack: false,
        }
    }

    /// The object of a grasp, as an index into `cell.objects`.
    fn object_of_grasp(&self, grasp: Grasp) -> usize {
        let h = &self.graph.handles[grasp.handle];
        self.cell
            .objects
            .iter()
            .position(|o| o.name == h.object)
            .expect("handles name objects of the cell")
    }

    /// Pose of the held object's link in the gripper's link, read from `q`: the leaf of a
    /// carried state (with a free rotation about the approach it is not the handle frame).
    fn held_offset(&mut self, q: &DVector<f64>, grasp: Grasp) -> Isometry3<f64> {
        forward_kinematics(&self.cell.model, &mut self.kin, q);
        let obj = &self.cell.objects[self.object_of_grasp(grasp)];
        let link = self.graph.grippers[grasp.gripper].link;
        self.kin.link_poses[link].inverse() * space::pose_in(q, obj.q_index)
    }

    /// The held object's link as the gripper of `grasp` carries it at `q` (an anchor for
    /// placement constraints).
    fn carrier(&mut self, q: &DVector<f64>, grasp: Grasp) -> Anchor {
        Anchor {
            link: self.graph.grippers[grasp.gripper].link,
            offset: self.held_offset(q, grasp),
        }
    }

    /// The objects of `grasps` carried by their grippers as they are held in `from`.
    fn attachments(&mut self, grasps: &[Grasp], from: &DVector<f64>) -> Vec<Attachment> {
        grasps.iter().map(|&g| self.attachment(g, from)).collect()
    }

    /// The held object carried by its gripper as it is held in `from`.
    fn attachment(&mut self, grasp: Grasp, from: &DVector<f64>) -> Attachment {
        let offset = self.held_offset(from, grasp);
        let obj = self.object_of_grasp(grasp);
        Attachment {
            link: self.graph.grippers[grasp.gripper].link,
            offset,
            geometries: (0..self.cell.model.geometries.len())
                .filter(|&i| self.object_of[i] == Some(obj))
                .collect(),
        }
    }

    /// The grippers and handle bodies whose pairs go unchecked while `grasps` are
    /// approached or held.
    fn skip_info(&self, grasps: &[Grasp]) -> Vec<(usize, usize)> {
        grasps
            .iter()
            .map(
                |&Grasp {
                     gripper: g,
                     handle: h,
                 }| (g, self.graph.handles[h].link),
            )
            .collect()
    }

    /// The grasps whose gripper–object pairs are unchecked in `state`: those it holds,
    /// with its chain's own once the gripper is on the handle.
    pub(super) fn contact_grasps(&self, state: usize) -> Vec<Grasp> {
        let s = &self.graph.states[state];
        let mut out = s.held.clone();
        if let Some(g) = s.grasp {
            if s.kind != StateKind::Pregrasp && !out.contains(&g) {
                out.push(g);
            }
        }
        out
    }

    /// Whether the object held by `grasp` can be put down on `face` at all: not when the
    /// gripper comes to the handle from that face's side (within 45° of its outward
    /// normal), through the surface the face would rest on.
    fn face_open(&self, grasp: Grasp, face: usize) -> bool {
        let h = &self.graph.handles[grasp.handle];
        let gripper_side = -(h.frame.rotation * h.approach);
        let normal = self.graph.object_surfaces[face].frame.rotation * nalgebra::Vector3::z();
        gripper_side.dot(&normal) < std::f64::consts::FRAC_1_SQRT_2
    }

    /// Whether `grasp` can be taken with its object resting as at `q`: not from the side
    /// of the face it rests on (see [`Self::face_open`]).
    fn grasp_open(&mut self, grasp: Grasp, q: &DVector<f64>) -> bool {
        let object = &self.graph.handles[grasp.handle].object;
        match resting(&self.cell.model, self.graph, &mut self.kin, q, object) {
            Ok(rest) => self.face_open(grasp, rest.face),
            Err(_) => true,
        }
    }

    /// An object resting at `q` on a support surface of `object` (both indices in
    /// `cell.objects`), with that surface's index in `env_surfaces`; objects `state`
    /// carries rest on nothing.
    fn resting_on(
        &mut self,
        q: &DVector<f64>,
        object: usize,
        state: usize,
    ) -> Option<(usize, usize)> {
        let name = &self.cell.objects[object].name;
        if !self.graph.env_surfaces.iter().any(|s| &s.owner == name) {
            return None;
        }
        for (i, o) in self.cell.objects.iter().enumerate() {
            if i == object
                || self.carried_objects[state].contains(&i)
                || !self.graph.object_surfaces.iter().any(|f| f.owner == o.name)
            {
                continue;
            }
            if let Ok(r) = resting(&self.cell.model, self.graph, &mut self.kin, q, &o.name) {
                if &self.graph.env_surfaces[r.env].owner == name {
                    return Some((i, r.env));
                }
            }
        }
        None
    }

    /// The surfaces the object `released` (an index in `cell.objects`) may be put down on
    /// from a node at `q` in `state`: not its own, nor those of an object `state` carries
    /// (they move with their gripper), and an object's only while its normal points up
    /// (within 60° of the world's z): nothing rests on a face turned aside or down.
    fn placeable(&mut self, q: &DVector<f64>, state: usize, released: usize) -> Vec<usize> {
        let graph = self.graph;
        let on_object =
            |s: &ContactSurface| self.cell.objects.iter().position(|o| o.name == s.owner);
        if graph.env_surfaces.iter().all(|s| on_object(s).is_none()) {
            return (0..graph.env_surfaces.len()).collect();
        }
        forward_kinematics(&self.cell.model, &mut self.kin, q);
        (0..graph.env_surfaces.len())
            .filter(|&k| {
                let s = &graph.env_surfaces[k];
                match on_object(s) {
                    None => true,
                    Some(o) => {
                        let up = (self.kin.link_poses[s.link] * s.frame).rotation
                            * nalgebra::Vector3::z();
                        o != released && !self.carried_objects[state].contains(&o) && up.z > 0.5
                    }
                }
            })
            .collect()
    }

    /// Whether putting the object of `state` down and taking it again can reach a leaf a
    /// direct transfer cannot: another handle, another face to rest on, a handle with
    /// free components, another object's support surface, or (see `unstack`) a place out
    /// of the way of a stacked object.
    fn regrasp_helps(&self, state: usize) -> bool {
        let Some(Grasp { handle: h, .. }) = self.graph.states[state].grasp else {
            return false;
        };
        let object = &self.graph.handles[h].object;
        // Handles of the object that some state of the graph grasps (a graph built by hand,
        // or with rules, need not grasp every declared handle).
        let handles = (0..self.graph.handles.len())
            .filter(|&x| {
                &self.graph.handles[x].object == object
                    && self
                        .graph
                        .states
                        .iter()
                        .any(|s| s.grasp.is_some_and(|Grasp { handle: y, .. }| y == x))
            })
            .count();
        let faces = self
            .graph
            .object_surfaces
            .iter()
            .filter(|f| &f.owner == object)
            .count();
        // Another object's support surface is a resting place of its own (the trees meet
        // there, where the other tree has it stacked); and putting it down elsewhere for
        // a while can free an object it rested on (locked while it did).
        let supports = self
            .graph
            .env_surfaces
            .iter()
            .any(|s| &s.owner != object && self.cell.objects.iter().any(|o| o.name == s.owner));
        handles > 1
            || faces > 1
            || supports
            || self.unstack
            || self.graph.handles[h].mask.iter().any(|m| !m)
    }

    fn node(&mut self, q: DVector<f64>, state: usize, parent: Option<(usize, usize)>) -> Node {
        let held = self.carried[state]
            .clone()
            .into_iter()
            .map(|g| self.held_offset(&q, g))
            .collect();
        Node {
            q,
            state,
            parent,
            held,
            leaf: None,
        }
    }

    /// Put a carried object where its gripper holds it, held as in `from`.
    fn carry(&mut self, q: &mut DVector<f64>, grasp: Grasp, from: &DVector<f64>) {
        let offset = self.held_offset(from, grasp);
        forward_kinematics(&self.cell.model, &mut self.kin, q);
        let obj = &self.cell.objects[self.object_of_grasp(grasp)];
        let pose = self.kin.link_poses[self.graph.grippers[grasp.gripper].link] * offset;
        space::set_pose_in(q, obj.q_index, &pose);
    }

    /// Put every object of `grasps` where its gripper holds it, held as in `from`.
    pub(super) fn carry_all(
        &mut self,
        q: &mut DVector<f64>,
        grasps: &[Grasp],
        from: &DVector<f64>,
    ) {
        for &g in grasps {
            self.carry(q, g, from);
        }
    }

    /// Hold the fingers where `start` has them; `goal` with its fingers set so.
    pub(super) fn hold(&mut self, start: &DVector<f64>, goal: &DVector<f64>) -> DVector<f64> {
        let mut goal = goal.clone();
        for (i, v) in self.held.iter_mut() {
            *v = start[*i];
            goal[*i] = *v;
        }
        goal
    }

    pub(super) fn sample(&mut self) -> DVector<f64> {
        let mut q = self.cell.default_q.clone();
        for &i in &self.sampled_q {
            let (lo, hi) = (self.cell.space.lower[i], self.cell.space.upper[i]);
            let (lo, hi) = if lo.is_finite() && hi.is_finite() {
                (lo, hi)
            } else {
                (-std::f64::consts::PI, std::f64::consts::PI)
            };
            q[i] = self.rng.random_range(lo..=hi);
        }
        for &(i, v) in &self.held {
            q[i] = v;
        }
        q
    }

    /// Bring revolute angles into their limits by whole turns where that helps.
    pub(super) fn within_limits(&self, q: &mut DVector<f64>) -> bool {
        super::into_limits(&self.cell.space, q, self.robot_q.iter().copied())
    }

    pub(super) fn robot_distance(&self, a: &DVector<f64>, b: &DVector<f64>) -> f64 {
        self.robot_q
            .iter()
            .map(|&i| (a[i] - b[i]).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    pub(super) fn project(
        &mut self,
        q0: &DVector<f64>,
        constraints: Vec<RelativePose>,
        rhs: DVector<f64>,
    ) -> Option<DVector<f64>> {
        let space = &self.cell.space;
        let mut set = ConstraintSet::new(&self.cell.model, constraints);
        let kept;
        let cols = match self.keep {
            None => &self.robot_cols,
            Some(g) => {
                let mut c = self.robot_cols.clone();
                for &k in &self.gripper_v[g] {
                    c[k] = false;
                }
                kept = c;
                &kept
            }
        };
        project(
            &mut set,
            &rhs,
            q0,
            cols,
            &|q, v| space.integrate(q, v),
            &self.projector,
        )
        .ok()
        .map(|p| p.q)
    }

    /// [`Self::project`], then polished to 1e-12 where that converges: a target aimed at
    /// a leaf of the other tree must land on it well within [`Self::same_leaf`]'s 1e-9.
    fn project_precise(
        &mut self,
        q0: &DVector<f64>,
        constraints: Vec<RelativePose>,
        rhs: DVector<f64>,
    ) -> Option<DVector<f64>> {
        let q = self.project(q0, constraints.clone(), rhs.clone())?;
        let coarse = self.projector;
        self.projector.tolerance = 1e-12;
        let fine = self.project(&q, constraints, rhs);
        self.projector = coarse;
        Some(fine.unwrap_or(q))
    }

    /// Validate the motion from `a` to `b` along `edge`; the last free path parameter.
    pub(super) fn motion(
        &mut self,
        edge: usize,
        a: &DVector<f64>,
        b: &DVector<f64>,
    ) -> Result<(), (f64, (usize, usize))> {
        self.check_motion(edge, a, b, &[])
    }

    /// Whether the motion from `a` to `b` along `edge` is valid, as [`Planner::motion`]
    /// says, looking at [`PROBES`] first (see `CollisionChecker::validate_motion`): for
    /// the shortening and the blends, whose tries are mostly blocked in their middle.
    pub(super) fn motion_free(&mut self, edge: usize, a: &DVector<f64>, b: &DVector<f64>) -> bool {
        self.check_motion(edge, a, b, &PROBES).is_ok()
    }

    fn check_motion(
        &mut self,
        edge: usize,
        a: &DVector<f64>,
        b: &DVector<f64>,
        probes: &[f64],
    ) -> Result<(), (f64, (usize, usize))> {
        let e = &self.graph.edges[edge];
        let carry = self.edge_carried[edge].clone();
        let mut contact = self.contact_grasps(e.to);
        for g in self.contact_grasps(e.from) {
            if !contact.contains(&g) {
                contact.push(g);
            }
        }
        let attachments = self.attachments(&carry, a);
        let info = self.skip_info(&contact);
        let cell = self.cell;
        let skip = skip_fn(&self.geom_link, &self.gripper_geoms, info);
        let mut at = |s: f64| cell.space.interpolate(a, b, s);
        let v = cell.checker.validate_motion(
            &cell.model,
            &mut self.data,
            a,
            b,
            &mut at,
            &attachments,
            &skip,
            probes,
        );
        if let PathValidation::Collision { s, pair, .. } = v {
            return Err((s, pair));
        }
        // The skip rule borrows the planner; the tilt check needs it back.
        drop(skip);
        self.upright_along(edge, a, b, &attachments)
            .map_err(|s| (s, upright::TILTED))
    }

    pub(super) fn config_free(&mut self, q: &DVector<f64>, state: usize) -> bool {
        self.config_collision(q, state).is_none()
    }

    /// The first geometry pair in collision at `q` in `state`, if any (the collision
    /// buffers are left at `q`).
    pub(super) fn config_collision(
        &mut self,
        q: &DVector<f64>,
        state: usize,
    ) -> Option<(usize, usize)> {
        let grasps = self.carried[state].clone();
        let attachments = self.attachments(&grasps, q);
        let info = self.skip_info(&self.contact_grasps(state));
        let cell = self.cell;
        let skip = skip_fn(&self.geom_link, &self.gripper_geoms, info);
        cell.checker
            .first_collision_with(&cell.model, &mut self.data, q, &attachments, &skip)
    }

    /// Count a colliding geometry pair against `edge` (`blocked`: on the motion).
    fn count_pair(&mut self, edge: usize, pair: (usize, usize), blocked: bool) {
        if pair == upright::TILTED {
            self.stats[edge].tilts += 1;
            return;
        }
        let (a, b) = (self.geom_link[pair.0], self.geom_link[pair.1]);
        let key = (a.min(b), a.max(b));
        *self.pair_counts[edge][usize::from(blocked)]
            .entry(key)
            .or_insert(0) += 1;
    }

    /// Why `which` (`start`, `goal`, a tour's `end`) in `state` collides, by pair `pair`.
    pub(super) fn endpoint_collision(
        &mut self,
        which: &str,
        q: &DVector<f64>,
        state: usize,
        pair: (usize, usize),
    ) -> ConfigCollision {
        let cell = self.cell;
        let model = &cell.model;
        // The buffers are at `q` (with what the state carries) after `config_collision`.
        let distance = cell.checker.separation(model, &self.data, pair.0, pair.1);
        let (la, lb) = (self.geom_link[pair.0], self.geom_link[pair.1]);
        let name = |l: usize| model.links()[l].name.clone();
        // An object resting on a surface of the other body: how far to lift it.
        let mut resting_on = None;
        for (obj, other) in [(la, lb), (lb, la)] {
            let Some(o) = cell.objects.iter().find(|o| o.link == obj) else {
                continue;
            };
            if self.carried_objects[state]
                .iter()
                .any(|&i| cell.objects[i].link == obj)
            {
                continue;
            }
            let Ok(r) = resting(&cell.model, self.graph, &mut self.kin, q, &o.name) else {
                continue;
            };
            let env = &self.graph.env_surfaces[r.env];
            if env.link != other {
                continue;
            }
            let c = placement(
                env,
                &self.graph.object_surfaces[r.face],
                Anchor {
                    link: obj,
                    offset: Isometry3::identity(),
                },
                0.0,
            );
            // Height of the face above the surface along its normal.
            let height = -c.error(&self.kin)[2];
            resting_on = Some(RestingContact {
                object: o.name.clone(),
                surface: env.name.clone(),
                lift: PLACE_GAP - height.min(distance),
            });
            break;
        }
        let links = match &resting_on {
            // The object first.
            Some(r) if name(lb) == r.object => (name(lb), name(la)),
            _ => (name(la), name(lb)),
        };
        ConfigCollision {
            which: which.to_string(),
            links,
            distance,
            resting: resting_on,
        }
    }

    /// Try `edge` from node `near` of `tree`; new node indices.
    fn expand(
        &mut self,
        trees: &mut [Vec<Node>; 2],
        tree: usize,
        near: usize,
        edge: usize,
        rand: &DVector<f64>,
    ) -> Vec<usize> {
        let mut added = Vec::new();
        let mut from = near;
        let mut e = edge;
        let mut rand = rand.clone();
        // After a release: the new resting place, the grasps to go on with, tries left.
        let mut regrasp: Option<(usize, Vec<usize>, usize)> = None;
        loop {
            let Some(n) = self.step(trees, tree, from, e, &rand, &mut added) else {
                // A regrasp that failed is tried again from the same resting place, with
                // another sample: reaching that place was the expensive part.
                match &mut regrasp {
                    Some((free, grasps, tries)) if *tries > 0 => {
                        *tries -= 1;
                        from = *free;
                        e = grasps[self.rng.random_range(0..grasps.len())];
                        rand = self.sample();
                        continue;
                    }
                    _ => break,
                }
            };
            // A grasp's (or a release's) waypoints are generated in one go, as HPP's
            // waypoint edges are.
            let to = self.graph.edges[e].to;
            let rising =
                |ed: &crate::graph::Edge| rank(self.graph, ed.to) > rank(self.graph, ed.from);
            let up = rising(&self.graph.edges[e]);
            let next = if self.graph.edges[e].kind != EdgeKind::Waypoint {
                None
            } else {
                self.graph.out_edges(to).find(|&x| {
                    let ed = &self.graph.edges[x];
                    ed.kind == EdgeKind::Waypoint && rising(ed) == up && ed.from != ed.to
                })
            };
            // A handover goes on at once with the release of the grasp that carried the
            // object: the closed chain of two grippers on it is only passed through.
            let next = next.or_else(|| {
                if !up || !closed(self.graph, to) {
                    return None;
                }
                let taken = self.graph.states[self.graph.edges[e].from].grasp;
                self.graph.out_edges(to).find(|&x| {
                    let ed = &self.graph.edges[x];
                    ed.kind == EdgeKind::Waypoint
                        && !rising(ed)
                        && self.graph.states[ed.to].grasp != taken
                })
            });
            if let Some(x) = next {
                from = n;
                e = x;
                continue;
            }
            // A release that reached a new resting place goes on with a grasp by another
            // handle from there, one that can be taken with the object resting so:
            // regrasping is why it was released.
            let released = self.graph.edges[e].kind == EdgeKind::Waypoint
                && !up
                && self.graph.states[to].kind == StateKind::Free;
            if !released || regrasp.is_some() {
                break;
            }
            let old = self.graph.states[self.graph.edges[e].from].grasp;
            let q = trees[tree][n].q.clone();
            let grasps: Vec<usize> = self
                .graph
                .out_edges(to)
                .filter(|&x| {
                    let ed = &self.graph.edges[x];
                    ed.kind == EdgeKind::Waypoint
                        && rising(ed)
                        && self.graph.states[ed.to].grasp != old
                })
                .collect::<Vec<_>>()
                .into_iter()
                .filter(|&x| {
                    let g = self.graph.states[self.graph.edges[x].to].grasp;
                    g.is_none_or(|g| self.grasp_open(g, &q))
                })
                .collect();
            if grasps.is_empty() {
                break;
            }
            from = n;
            e = grasps[self.rng.random_range(0..grasps.len())];
            regrasp = Some((n, grasps, REGRASP_TRIES - 1));
        }
        self.hint = None;
        added
    }

    /// One motion along `e` from node `from` toward `rand`: the node it adds (also pushed
    /// on `added`), or `None` if it failed (a blocked loop still keeps its valid prefix).
    fn step(
        &mut self,
        trees: &mut [Vec<Node>; 2],
        tree: usize,
        from: usize,
        e: usize,
        rand: &DVector<f64>,
        added: &mut Vec<usize>,
    ) -> Option<usize> {
        self.stats[e].attempts += 1;
        let qn = trees[tree][from].q.clone();
        // A chain that starts here (a grasp, a release) may aim at the other tree.
        let ed = &self.graph.edges[e];
        let to = ed.to;
        if matches!(
            (
                self.graph.states[ed.from].kind,
                self.graph.states[ed.to].kind
            ),
            (StateKind::Free, StateKind::Pregrasp) | (StateKind::Grasped, StateKind::Preplace)
        ) {
            self.hint = self.choose_hint(trees, tree, e, &qn);
        }
        let Some(target) = self.target(e, &qn, rand) else {
            self.stats[e].projection_failures += 1;
            return None;
        };
        if let Some(pair) = self.config_collision(&target, to) {
            self.stats[e].collisions += 1;
            self.count_pair(e, pair, false);
            return None;
        }
        if let Err((s, pair)) = self.motion(e, &qn, &target) {
            self.stats[e].path_collisions += 1;
            self.count_pair(e, pair, true);
            // Keep the valid prefix of loops (everything before s is free).
            if self.graph.edges[e].kind != EdgeKind::Waypoint && s > 0.2 {
                // Only the robots' coordinates: interpolating a resting object's pose
                // between two equal poses moves it by rounding (a (1 − s) + a s ≠ a), and a
                // motion out of the node would then move it too, by 1e-17 m, which makes
                // the path check measure it against the surface it rests on.
                let mut q = qn.clone();
                for &i in &self.robot_q {
                    q[i] += 0.8 * s * (target[i] - qn[i]);
                }
                let grasps = self.carried[to].clone();
                self.carry_all(&mut q, &grasps, &qn);
                let node = self.node(q, to, Some((from, e)));
                added.push(self.push(trees, tree, node));
                self.stats[e].successes += 1;
                self.stats[e].goal_tree += tree;
            }
            return None;
        }
        let node = self.node(target, to, Some((from, e)));
        let n = self.push(trees, tree, node);
        added.push(n);
        self.stats[e].successes += 1;
        self.stats[e].goal_tree += tree;
        Some(n)
    }

    /// An edge out of `state` for a node at `q`, drawn at random: loops and grasps weigh
    /// 1, releases (to regrasp elsewhere) [`RELEASE_WEIGHT`] and only where regrasping can
    /// help; grasps that cannot be taken with the object resting as it does at `q` (from
    /// the face it rests on) and grasps of fixed handles (goals of a tour, not steps of a
    /// transfer) are left out.
    fn choose_edge(&mut self, state: usize, q: &DVector<f64>) -> Option<usize> {
        let graph = self.graph;
        let mut choices: Vec<(usize, f64)> = Vec::new();
        for e in graph.out_edges(state) {
            let ed = &graph.edges[e];
            let (rf, rt) = (rank(graph, ed.from), rank(graph, ed.to));
            let target_grasp = graph.states[ed.to].grasp;
            if target_grasp.is_some_and(|Grasp { handle: h, .. }| graph.handles[h].fixed)
                || !plannable(graph, ed.to)
            {
                continue;
            }
            if ed.from == ed.to {
                choices.push((e, 1.0));
            } else if rt > rf {
                let fresh = graph.states[state].kind == StateKind::Free || self.other_object(ed.to);
                // An object something rests on is locked: lifting it would leave what
                // rests on it floating.
                let locked = fresh
                    && target_grasp.is_some_and(|g| {
                        let o = self.object_of_grasp(g);
                        self.resting_on(q, o, state).is_some()
                    });
                let closed =
                    locked || (fresh && target_grasp.is_some_and(|g| !self.grasp_open(g, q)));
                if closed {
                    self.stats[e].skipped += 1;
                } else {
                    choices.push((e, 1.0));
                }
            } else if graph.states[ed.from].kind == StateKind::Grasped
                && (closed(graph, ed.from)
                    || self.regrasp_helps(ed.from)
                    || self.carried[ed.from].len() > 1)
            {
                choices.push((e, RELEASE_WEIGHT));
            }
        }
        if choices.is_empty() {
            return None;
        }
        let total: f64 = choices.iter().map(|c| c.1).sum();
        let mut pick = self.rng.random_range(0.0..total);
        for &(e, w) in &choices {
            if pick < w {
                return Some(e);
            }
            pick -= w;
        }
        Some(choices[0].0)
    }

    /// Add `node` to `tree`, on its leaf: its parent's along a loop, else the leaf of an
    /// earlier node it shares one with, else a new one. Its index.
    fn push(&mut self, trees: &mut [Vec<Node>; 2], tree: usize, mut node: Node) -> usize {
        let looped = node
            .parent
            .filter(|&(_, e)| self.graph.edges[e].from == self.graph.edges[e].to);
        node.leaf = if !matches!(
            self.graph.states[node.state].kind,
            StateKind::Free | StateKind::Grasped
        ) {
            None
        } else if let Some((pi, _)) = looped {
            trees[tree][pi].leaf
        } else {
            let known = self
                .leaves
                .iter()
                .position(|l| self.same_leaf(&trees[l.first.0][l.first.1], &node));
            Some(known.unwrap_or_else(|| {
                self.leaves.push(Leaf {
                    first: (tree, trees[tree].len()),
                    nodes: [Vec::new(), Vec::new()],
                });
                self.leaves.len() - 1
            }))
        };
        let leaf = node.leaf;
        trees[tree].push(node);
        let n = trees[tree].len() - 1;
        if let Some(l) = leaf {
            self.leaves[l].nodes[tree].push(n);
        }
        n
    }

    /// Whether two nodes lie on one leaf of a state with a loop: the same free or grasped
    /// state, and every object that is not carried resting at the same pose.
    fn same_leaf(&self, a: &Node, b: &Node) -> bool {
        if a.state != b.state
            || !matches!(
                self.graph.states[a.state].kind,
                StateKind::Free | StateKind::Grasped
            )
        {
            return false;
        }
        // One leaf per way of holding: each object's pose in its gripper must agree.
        if a.held
            .iter()
            .zip(&b.held)
            .any(|(oa, ob)| (oa.to_homogeneous() - ob.to_homogeneous()).abs().max() > 1e-9)
        {
            return false;
        }
        let held = &self.carried_objects[a.state];
        self.cell
            .objects
            .iter()
            .enumerate()
            .filter(|(i, _)| !held.contains(i))
            .map(|(_, o)| o)
            // Poses, not coordinates: q and −q are one rotation.
            .all(|o| same_pose(&a.q, &b.q, o.q_index))
    }

    /// The edge statistics with their link pairs named, most frequent first.
    pub(super) fn edge_stats(&self) -> Vec<EdgeStats> {
        let names = self.cell.model.links();
        let named = |m: &HashMap<(usize, usize), usize>| {
            let mut v: Vec<((String, String), usize)> = m
                .iter()
                .map(|(&(a, b), &n)| ((names[a].name.clone(), names[b].name.clone()), n))
                .collect();
            v.sort_by(|x, y| y.1.cmp(&x.1).then_with(|| x.0.cmp(&y.0)));
            v
        };
        self.stats
            .iter()
            .zip(&self.pair_counts)
            .map(|(s, [hit, blocked])| EdgeStats {
                collision_pairs: named(hit),
                blocked_pairs: named(blocked),
                ..s.clone()
            })
            .collect()
    }

    /// Per grasp chain out of `free` whose object was never held: the first edge of the
    /// chain that never succeeded, and why (with the object resting as at `start`).
    pub(super) fn grasp_reports(&mut self, start: &DVector<f64>) -> Vec<GraspReport> {
        let graph = self.graph;
        let stats = self.edge_stats();
        let mut out = Vec::new();
        for first in graph.out_edges(0) {
            let ed = &graph.edges[first];
            if ed.kind != EdgeKind::Waypoint || graph.states[ed.to].kind != StateKind::Pregrasp {
                continue;
            }
            let Some(Grasp {
                gripper: gi,
                handle: hi,
            }) = graph.states[ed.to].grasp
            else {
                continue;
            };
            if graph.handles[hi].fixed {
                continue;
            }
            // Up the chain: free → pre-grasp → grasp → lift → held.
            let mut chain = vec![first];
            while let Some(next) = graph
                .out_edges(graph.edges[*chain.last().expect("one")].to)
                .find(|&x| {
                    let e = &graph.edges[x];
                    e.kind == EdgeKind::Waypoint
                        && e.from != e.to
                        && rank(graph, e.to) > rank(graph, e.from)
                })
            {
                if chain.contains(&next) || chain.len() > 8 {
                    break;
                }
                chain.push(next);
            }
            let Some(k) = chain.iter().position(|&x| stats[x].successes == 0) else {
                continue;
            };
            let e = chain[k];
            let st = &stats[e];
            let why = if st.attempts == 0 {
                let object = &graph.handles[hi].object;
                let rest = resting(&self.cell.model, graph, &mut self.kin, start, object).ok();
                let oi = self.object_of_grasp(Grasp::new(gi, hi));
                let above = if k == 0 && st.skipped > 0 {
                    self.resting_on(start, oi, 0)
                } else {
                    None
                };
                match (rest, above) {
                    (_, Some((i, env))) => GraspBlocked::Locked {
                        object: object.clone(),
                        above: self.cell.objects[i].name.clone(),
                        surface: graph.env_surfaces[env].name.clone(),
                        skipped: st.skipped,
                    },
                    (Some(r), None)
                        if k == 0
                            && st.skipped > 0
                            && !self.face_open(Grasp::new(gi, hi), r.face) =>
                    {
                        GraspBlocked::ApproachThroughSupport {
                            object: object.clone(),
                            face: graph.object_surfaces[r.face].name.clone(),
                            surface: graph.env_surfaces[r.env].name.clone(),
                            skipped: st.skipped,
                        }
                    }
                    _ => GraspBlocked::NeverTried,
                }
            } else {
                let target = match graph.states[graph.edges[e].to].kind {
                    StateKind::Pregrasp => "pre-grasp",
                    StateKind::Intersec => "grasp",
                    StateKind::Preplace => "lift",
                    _ => "held",
                };
                let top = |v: &[((String, String), usize)]| {
                    v.first().map(|(p, _)| p.clone()).unwrap_or_default()
                };
                let options = [
                    (st.projection_failures, StepFailure::NoSolution),
                    (st.out_of_bounds, StepFailure::OutOfLimits),
                    (
                        st.collisions,
                        StepFailure::InCollision(top(&st.collision_pairs)),
                    ),
                    (
                        st.path_collisions,
                        StepFailure::Blocked(top(&st.blocked_pairs)),
                    ),
                ];
                let (count, failure) = options
                    .into_iter()
                    .fold(None::<(usize, StepFailure)>, |best, (n, f)| match best {
                        Some((b, _)) if b >= n => best,
                        _ => Some((n, f)),
                    })
                    .expect("four options");
                GraspBlocked::Failed {
                    target: target.to_string(),
                    failure,
                    count,
                    tried: st.attempts,
                }
            };
            out.push(GraspReport {
                gripper: graph.grippers[gi].name.clone(),
                handle: graph.handles[hi].name.clone(),
                edge: graph.edges[e].name.clone(),
                why,
            });
        }
        out
    }

    /// The loop of `state`: the factory gives one to `free` and to every grasp of an
    /// object, a graph built by hand may not have it.
    pub(super) fn loop_edge(&self, state: usize) -> Option<usize> {
        self.graph
            .out_edges(state)
            .find(|&e| self.graph.edges[e].to == state)
    }
}

/// Solve `problem` in `cell`.
pub fn solve(cell: &Cell, problem: &Problem, options: &SolveOptions) -> Result<Plan, PlanFailure> {
    let started = Instant::now();
    options
        .validate()
        .map_err(|e| PlanFailure::refused(e.to_string()))?;
    let graph = &problem.graph;
    let mut p = Planner::new(cell, graph, options.seed);
    let goal = p.hold(&problem.start, &problem.goal);
    p.unstack = p.stacking
        && cell.objects.iter().any(|o| {
            graph.env_surfaces.iter().any(|s| s.owner == o.name)
                && !same_pose(&problem.start, &goal, o.q_index)
        });
    let free = 0;
    let roots = [free, problem.goal_state];
    // `Problem`'s fields are public: a goal state set by hand is checked here too.
    let plannable = graph
        .states
        .get(problem.goal_state)
        .is_some_and(|s| matches!(s.kind, StateKind::Free | StateKind::Grasped));
    if !plannable {
        return Err(PlanFailure {
            reason: format!(
                "goal state {} is not a free or grasped state of the graph ({} states)",
                problem.goal_state,
                graph.states.len()
            ),
            iterations: 0,
            elapsed: started.elapsed().as_secs_f64(),
            nodes: [0, 0],
            edges: p.stats.clone(),
            states: Vec::new(),
            details: Box::default(),
        });
    }
    let mut trees = [Vec::new(), Vec::new()];
    for (tree, q) in [&problem.start, &goal].into_iter().enumerate() {
        let root = p.node(q.clone(), roots[tree], None);
        p.push(&mut trees, tree, root);
    }
    let fail =
        |p: &Planner<'_>, trees: &[Vec<Node>; 2], reason: String, iterations: usize| PlanFailure {
            reason,
            iterations,
            elapsed: started.elapsed().as_secs_f64(),
            nodes: [trees[0].len(), trees[1].len()],
            edges: p.edge_stats(),
            states: state_stats(graph, trees),
            details: Box::default(),
        };
    for (i, q) in [&problem.start, &goal].into_iter().enumerate() {
        if let Some(pair) = p.config_collision(q, roots[i]) {
            let c = p.endpoint_collision(["start", "goal"][i], q, roots[i], pair);
            let mut f = fail(&p, &trees, c.summary(), 0);
            f.details.collision = Some(c);
            return Err(f);
        }
    }
    // Start and goal on one leaf: try the direct motion first.
    if let Some(transit) = p.loop_edge(free) {
        if p.same_leaf(&trees[0][0], &trees[1][0])
            && p.motion(transit, &problem.start, &goal).is_ok()
        {
            return Ok(finish(&mut p, &trees, (0, 0), transit, options, started));
        }
    }
    for iteration in 0..options.max_iterations {
        if started.elapsed().as_secs_f64() > options.timeout {
            let mut f = fail(
                &p,
                &trees,
                format!("timeout of {} s reached", options.timeout),
                iteration,
            );
            f.details.grasps = p.grasp_reports(&problem.start);
            return Err(f);
        }
        if let Some(cb) = options.progress {
            if iteration % 100 == 0 {
                cb(iteration, trees[0].len() + trees[1].len());
            }
        }
        let tree = iteration % 2;
        let other = 1 - tree;
        let rand = p.sample();
        let near = (0..trees[tree].len())
            .min_by(|&a, &b| {
                p.robot_distance(&trees[tree][a].q, &rand)
                    .total_cmp(&p.robot_distance(&trees[tree][b].q, &rand))
            })
            .expect("trees have a root");
        let state = trees[tree][near].state;
        let Some(edge) = p.choose_edge(state, &trees[tree][near].q) else {
            continue;
        };
        let added = p.expand(&mut trees, tree, near, edge, &rand);
        // Connect each new node to the nearest nodes of the other tree on its leaf.
        for &n in &added {
            // Nodes meet along the loop of their state: without one they cannot.
            let Some(e) = p.loop_edge(trees[tree][n].state) else {
                continue;
            };
            let Some(l) = trees[tree][n].leaf else {
                continue;
            };
            let mut cands: Vec<(f64, usize)> = p.leaves[l].nodes[other]
                .iter()
                .map(|&m| (p.robot_distance(&trees[other][m].q, &trees[tree][n].q), m))
                .collect();
            cands.sort_by(|a, b| a.0.total_cmp(&b.0));
            for &(_, m) in cands.iter().take(3) {
                let (qa, qb) = (trees[tree][n].q.clone(), trees[other][m].q.clone());
                if p.motion(e, &qa, &qb).is_ok() {
                    let pair = if tree == 0 { (n, m) } else { (m, n) };
                    return Ok(finish(&mut p, &trees, pair, e, options, started));
                }
            }
        }
    }
    let mut f = fail(
        &p,
        &trees,
        format!("iteration budget of {} reached", options.max_iterations),
        options.max_iterations,
    );
    f.details.grasps = p.grasp_reports(&problem.start);
    Err(f)
}

/// Check every piece of `plan` again as the planner checks its motions (continuous
/// collision checking along the segment's edge, carried objects held as at the segment's
/// first waypoint): the first piece that collides is an error naming the segment, the
/// piece and the pair of links. A plan that does not fit `cell` or `graph` is refused as
/// [`Plan::check`] and [`Plan::check_graph`] refuse it.
pub fn check_motions(cell: &Cell, graph: &Graph, plan: &Plan) -> crate::Result<()> {
    plan.fits(cell)?;
    plan.check_graph(graph)?;
    let mut p = Planner::new(cell, graph, 0);
    let links = cell.model.links();
    for (k, s) in plan.segments.iter().enumerate() {
        let e = graph.edge(&s.edge)?;
        for (i, w) in s.waypoints.windows(2).enumerate() {
            let a = DVector::from_column_slice(&w[0]);
            let b = DVector::from_column_slice(&w[1]);
            if let Err((at, (g1, g2))) = p.motion(e, &a, &b) {
                return Err(crate::Error::Invalid(format!(
                    "segment {k} (`{}`): the motion from waypoint {i} to {} collides {:.1} % of the way, `{}` with `{}`",
                    s.edge,
                    i + 1,
                    at * 100.0,
                    links[p.geom_link[g1]].name,
                    links[p.geom_link[g2]].name
                )));
            }
        }
    }
    Ok(())
}

/// When the time budget of a solve started at `started` runs out.
pub(super) fn deadline(started: Instant, timeout: f64) -> Instant {
    // `SolveOptions::validate` bounds the timeout to a day: the sum cannot overflow.
    started + std::time::Duration::from_secs_f64(timeout.max(0.0))
}

/// Nodes of each tree per state of `graph`.
fn state_stats(graph: &Graph, trees: &[Vec<Node>; 2]) -> Vec<StateStats> {
    let mut stats: Vec<StateStats> = graph
        .states
        .iter()
        .map(|s| StateStats {
            state: s.name.clone(),
            nodes: [0, 0],
        })
        .collect();
    for (t, tree) in trees.iter().enumerate() {
        for n in tree {
            if let Some(s) = stats.get_mut(n.state) {
                s.nodes[t] += 1;
            }
        }
    }
    stats
}
