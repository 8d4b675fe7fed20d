//! Manipulation planning on the constraint graph: a bidirectional RRT on leaves
//! (after HPP's ManipulationPlanner; the book's "Manipulation planning"), shortening that keeps each
//! segment on its edge (`shorten`), and time parameterisation under velocity and acceleration limits.
//!
//! Objects that rest are locked; an object that a gripper holds is carried by it and
//! its coordinates are computed, not solved for. Every projection therefore solves for
//! the robots' coordinates only.

mod goal;
mod path;
mod quality;
mod rrt;
mod shorten;
mod topp;
mod tour;

pub use goal::{pose_goal, PoseGoalFailure, PoseGoalOptions};

pub use path::{Flow, Plan, Segment};
pub use quality::{
    joint_length, quality, tools, ObjectQuality, Quality, Tool, ToolQuality, QUALITY_SAMPLES,
};
pub use rrt::{
    check_motions, solve, ConfigCollision, EdgeStats, FailureDetails, GraspBlocked, GraspReport,
    PlanFailure, RestingContact, SolveOptions, StateStats, StepFailure,
};
pub use tour::{solve_tour, Tour};

use crate::cell::Cell;
use crate::graph::Grasp;
use crate::graph::{resting, Graph, StateKind};
use crate::model::{forward_kinematics, Data};
use crate::{Error, Result};
use nalgebra::DVector;

/// Bring the revolute angles at `indices` of `q` into the bounds of `space` by whole turns
/// where that helps; whether they are all within them then.
pub(crate) fn into_limits(
    space: &crate::model::ConfigSpace,
    q: &mut DVector<f64>,
    indices: impl IntoIterator<Item = usize>,
) -> bool {
    let tau = std::f64::consts::TAU;
    let mut inside = true;
    for i in indices {
        let (lo, hi) = (space.lower[i], space.upper[i]);
        while q[i] > hi && q[i] - tau >= lo {
            q[i] -= tau;
        }
        while q[i] < lo && q[i] + tau <= hi {
            q[i] += tau;
        }
        inside &= q[i] >= lo - 1e-12 && q[i] <= hi + 1e-12;
    }
    inside
}

impl SolveOptions {
    /// Fails unless every option lies in its range ([`crate::bounds`]): a finite
    /// positive timeout of at most a day, at least one iteration, an acceleration that
    /// gives finite durations, a velocity scale in [0.001, 1] and a blend deviation of at most
    /// 1 rad. [`solve`] and [`solve_tour`] check it first.
    pub fn validate(&self) -> Result<()> {
        use crate::bounds::*;
        SOLVE_TIMEOUT.check("solve option `timeout`", self.timeout)?;
        SOLVE_ITERATIONS.check("solve option `max_iterations`", self.max_iterations as f64)?;
        SOLVE_SHORTCUTS.check(
            "solve option `shortcut_attempts`",
            self.shortcut_attempts as f64,
        )?;
        SOLVE_ACCELERATION.check("solve option `acceleration`", self.acceleration)?;
        SOLVE_VELOCITY_SCALE.check("solve option `velocity_scale`", self.velocity_scale)?;
        SOLVE_BLEND.check("solve option `blend`", self.blend)?;
        Ok(())
    }
}

impl PlanFailure {
    /// A failure before any search: the request itself is wrong.
    pub fn refused(reason: String) -> PlanFailure {
        PlanFailure {
            reason,
            iterations: 0,
            elapsed: 0.0,
            nodes: [0, 0],
            edges: Vec::new(),
            states: Vec::new(),
            details: Box::default(),
        }
    }
}

/// What a problem asks: reach a goal configuration, or visit states in order.
#[derive(Debug, Clone)]
pub enum Goal {
    /// From start to a goal configuration.
    Reach(Problem),
    /// A tour of grasp states of fixed handles.
    Tour(Tour),
}

impl Goal {
    /// The graph it is posed on.
    pub fn graph(&self) -> &Graph {
        match self {
            Goal::Reach(p) => &p.graph,
            Goal::Tour(t) => &t.graph,
        }
    }

    /// Plan it in `cell`.
    pub fn solve(
        &self,
        cell: &Cell,
        options: &SolveOptions,
    ) -> std::result::Result<Plan, PlanFailure> {
        match self {
            Goal::Reach(p) => solve(cell, p, options),
            Goal::Tour(t) => solve_tour(cell, t, options),
        }
    }

    /// What is left of it from `q`, once the first `visited` grasps of a tour are done: the
    /// same goal from `q` (a reach problem, checked as [`Problem::new`] checks a start:
    /// every object resting), or the visits after those (a tour), to the same end. Fails
    /// for a `q` that does not fit the cell or its limits.
    pub fn rest(&self, cell: &Cell, q: DVector<f64>, visited: usize) -> Result<Goal> {
        cell.model.check_configuration(&q)?;
        Ok(match self {
            Goal::Reach(p) => Goal::Reach(Problem::checked(
                cell,
                p.graph.clone(),
                q,
                p.goal.clone(),
                p.goal_state,
            )?),
            Goal::Tour(t) => Goal::Tour(Tour {
                start: q,
                visits: t.visits.iter().skip(visited).copied().collect(),
                ..t.clone()
            }),
        })
    }
}

/// A manipulation problem: a cell, its graph, a start and a goal configuration.
#[derive(Debug, Clone)]
pub struct Problem {
    /// The constraint graph.
    pub graph: Graph,
    /// Start configuration (every object resting on a surface).
    pub start: DVector<f64>,
    /// Goal configuration: every object resting on a surface, or, in a grasped goal
    /// state, held as that state's grasps say.
    pub goal: DVector<f64>,
    /// The state the goal lies in: `free` (index 0), or a grasped state.
    pub goal_state: usize,
}

impl Problem {
    /// Check the problem: sizes, and every object resting on a surface at start and goal.
    pub fn new(
        cell: &Cell,
        graph: Graph,
        start: DVector<f64>,
        goal: DVector<f64>,
    ) -> Result<Problem> {
        cell.model.check_configuration(&start)?;
        cell.model.check_configuration(&goal)?;
        for h in graph.handles.iter().filter(|h| !h.fixed) {
            let o = cell
                .object(&h.object)
                .map_err(|e| Error::Invalid(format!("handle `{}`: {e}", h.name)))?;
            if o.link != h.link {
                return Err(Error::Invalid(format!(
                    "handle `{}` is not on the link of object `{}`",
                    h.name, h.object
                )));
            }
        }
        for g in &graph.grippers {
            if g.link >= cell.model.links().len() {
                return Err(Error::Invalid(format!(
                    "gripper `{}` names link {} of a {}-link cell",
                    g.name,
                    g.link,
                    cell.model.links().len()
                )));
            }
        }
        Self::checked(cell, graph, start, goal, 0)
    }

    /// A problem whose goal lies in the grasped state `state`: the robots as in `goal`,
    /// every object the state holds put in its gripper exactly as the grasp says, the
    /// others resting as in `goal` (a goal where grippers carry their objects).
    pub fn in_state(
        cell: &Cell,
        graph: Graph,
        start: DVector<f64>,
        goal: DVector<f64>,
        state: &str,
    ) -> Result<Problem> {
        cell.model.check_configuration(&goal)?;
        let si = graph.state(state)?;
        let s = &graph.states[si];
        if s.kind != StateKind::Grasped || closed(&graph, si) {
            return Err(Error::Invalid(format!(
                "goal state `{state}`: a goal lies in `free` or in a grasped state where each gripper holds its own object"
            )));
        }
        if s.held
            .iter()
            .any(|&Grasp { handle: h, .. }| graph.handles[h].fixed)
        {
            return Err(Error::Invalid(format!(
                "goal state `{state}` holds a handle on the environment (a tour's goal, not a problem's)"
            )));
        }
        let mut goal = goal;
        let mut data = Data::new(&cell.model);
        forward_kinematics(&cell.model, &mut data, &goal);
        for &Grasp {
            gripper: g,
            handle: h,
        } in &s.held
        {
            let (gr, ha) = (&graph.grippers[g], &graph.handles[h]);
            let o = cell
                .object(&ha.object)
                .map_err(|e| Error::Invalid(format!("handle `{}`: {e}", ha.name)))?;
            // The grasp puts the handle frame on the gripper frame (grasp_constraint).
            let pose = data.link_poses[gr.link] * gr.frame * ha.frame.inverse();
            crate::model::space::set_pose_in(&mut goal, o.q_index, &pose);
        }
        Self::checked(cell, graph, start, goal, si)
    }

    pub(crate) fn checked(
        cell: &Cell,
        graph: Graph,
        start: DVector<f64>,
        goal: DVector<f64>,
        goal_state: usize,
    ) -> Result<Problem> {
        let held: Vec<String> = graph.states[goal_state]
            .held
            .iter()
            .map(|&Grasp { handle: h, .. }| graph.handles[h].object.clone())
            .collect();
        let p = Problem {
            graph,
            start,
            goal,
            goal_state,
        };
        let mut data = Data::new(&cell.model);
        for (which, q) in [("start", &p.start), ("goal", &p.goal)] {
            for o in &cell.objects {
                if which == "goal" && held.contains(&o.name) {
                    continue;
                }
                if p.graph.object_surfaces.iter().any(|s| s.owner == o.name) {
                    resting(&cell.model, &p.graph, &mut data, q, &o.name)
                        .map_err(|e| Error::Invalid(format!("{which}: {e}")))?;
                }
            }
        }
        Ok(p)
    }
}

/// The grasps whose objects are carried by their grippers in `state` (held and off the
/// surface), one per object: a lifted object's grasp first, then the grasps held
/// throughout; where two grippers hold one object, the first gripper's (both are
/// satisfied, one carries).
pub fn carried_all(graph: &Graph, state: usize) -> Vec<Grasp> {
    let s = &graph.states[state];
    let object = |g: &Grasp| !graph.handles[g.handle].fixed;
    let mut out: Vec<Grasp> = Vec::new();
    let mut push = |g: Grasp| {
        let o = &graph.handles[g.handle].object;
        if !out.iter().any(|x| &graph.handles[x.handle].object == o) {
            out.push(g);
        }
    };
    match s.kind {
        StateKind::Free => {}
        StateKind::Preplace => {
            s.grasp.filter(object).into_iter().for_each(&mut push);
            s.held.iter().copied().filter(object).for_each(&mut push);
        }
        StateKind::Grasped if s.grasp.is_some() => {
            s.grasp.filter(object).into_iter().for_each(&mut push)
        }
        _ => s.held.iter().copied().filter(object).for_each(&mut push),
    }
    out
}

/// The first of [`carried_all`]: the carried grasp of a state that carries one object.
pub fn carried(graph: &Graph, state: usize) -> Option<Grasp> {
    carried_all(graph, state).first().copied()
}

/// Whether two grippers hold one object in `state` (a closed chain: every configuration
/// satisfies both grasps).
pub fn closed(graph: &Graph, state: usize) -> bool {
    let all = graph.states[state].grasps();
    all.iter().enumerate().any(|(i, &Grasp { handle: a, .. })| {
        all[i + 1..].iter().any(|&Grasp { handle: b, .. }| {
            !graph.handles[a].fixed && graph.handles[a].object == graph.handles[b].object
        })
    })
}

/// The grasps whose objects move with their grippers along edge `e`: those of the state
/// the edge lies in, or of its target when that carries (the last step of a grasp's
/// chain).
pub fn edge_carried_all(graph: &Graph, e: &crate::graph::Edge) -> Vec<Grasp> {
    let along = carried_all(graph, e.along);
    if !along.is_empty() || e.kind == crate::graph::EdgeKind::Transit {
        return along;
    }
    carried_all(graph, e.to)
}

/// The first of [`edge_carried_all`].
pub fn edge_carried(graph: &Graph, e: &crate::graph::Edge) -> Option<Grasp> {
    edge_carried_all(graph, e).first().copied()
}
