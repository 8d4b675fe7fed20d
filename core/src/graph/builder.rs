//! Building a constraint graph by hand, as HPP users do with `ConstraintGraph` when the
//! factory is not what they want: choose which grasps it has, forbid edges, rename states
//! and edges. [`Graph::factory`] is built with it, so a grasp's chain is made in one place.

use super::Grasp;
use super::{ContactSurface, Edge, EdgeKind, Graph, Gripper, Handle, State, StateKind};
use crate::{Error, Result};

/// A constraint graph under construction.
///
/// It starts with the state `free` (first, as the planner's trees are rooted there) and
/// its transit loop `Loop | f`. [`GraphBuilder::grasp`] adds the chain of one (gripper,
/// handle) exactly as the factory makes it; [`GraphBuilder::forbid_edge`] removes an edge
/// with its reverse; [`GraphBuilder::build`] checks the result and makes the [`Graph`].
#[derive(Debug, Clone)]
pub struct GraphBuilder {
    grippers: Vec<Gripper>,
    handles: Vec<Handle>,
    env_surfaces: Vec<ContactSurface>,
    object_surfaces: Vec<ContactSurface>,
    states: Vec<State>,
    edges: Vec<Edge>,
    /// Per edge: removed by [`GraphBuilder::forbid_edge`] (always with its reverse).
    forbidden: Vec<bool>,
}

impl GraphBuilder {
    /// A graph of `free` and `Loop | f` over these parts; grasps are added one by one.
    pub fn new(
        grippers: Vec<Gripper>,
        handles: Vec<Handle>,
        env_surfaces: Vec<ContactSurface>,
        object_surfaces: Vec<ContactSurface>,
    ) -> Self {
        let mut b = GraphBuilder {
            grippers,
            handles,
            env_surfaces,
            object_surfaces,
            states: vec![State {
                name: "free".into(),
                kind: StateKind::Free,
                grasp: None,
                held: Vec::new(),
            }],
            edges: Vec::new(),
            forbidden: Vec::new(),
        };
        b.add("Loop | f".into(), String::new(), 0, 0, EdgeKind::Transit, 0);
        b
    }

    /// The grippers a grasp may use.
    pub fn grippers(&self) -> &[Gripper] {
        &self.grippers
    }

    /// The handles a grasp may use.
    pub fn handles(&self) -> &[Handle] {
        &self.handles
    }

    /// The states so far, `free` first.
    pub fn states(&self) -> &[State] {
        &self.states
    }

    /// The edges so far, forbidden ones left out (until [`GraphBuilder::build`] their
    /// `reverse` counts the forbidden edges too).
    pub fn edges(&self) -> impl Iterator<Item = &Edge> + '_ {
        self.live().map(|i| &self.edges[i])
    }

    fn edge_names(&self) -> impl Iterator<Item = &str> + '_ {
        self.edges().map(|e| e.name.as_str())
    }

    /// Add the chain of `gripper` holding `handle` (full names, e.g. `ur5/gripper` and
    /// `box/handle`), as the factory makes it: free → pre-grasp → grasp while placed →
    /// pre-place → grasped, the reverse edges and the transfer loop; for a handle on the
    /// environment, free → pre-grasp → grasped.
    pub fn grasp(&mut self, gripper: &str, handle: &str) -> Result<&mut Self> {
        let gi = self
            .grippers
            .iter()
            .position(|g| g.name == gripper)
            .ok_or_else(|| {
                Error::unknown(
                    "gripper",
                    gripper,
                    self.grippers.iter().map(|g| g.name.as_str()),
                )
            })?;
        let hi = self
            .handles
            .iter()
            .position(|h| h.name == handle)
            .ok_or_else(|| {
                Error::unknown(
                    "handle",
                    handle,
                    self.handles.iter().map(|h| h.name.as_str()),
                )
            })?;
        if let Some(s) = self
            .states
            .iter()
            .find(|s| s.grasp == Some(Grasp::new(gi, hi)) && s.kind == StateKind::Grasped)
        {
            return Err(Error::Graph(format!(
                "the grasp of `{handle}` by `{gripper}` is already in the graph (state `{}`)",
                s.name
            )));
        }
        self.check_faces(hi)?;
        self.check_env(hi)?;
        self.chain(gi, hi);
        Ok(self)
    }

    /// Remove the edge called `name` and its reverse: the planner never takes either.
    pub fn forbid_edge(&mut self, name: &str) -> Result<&mut Self> {
        let i = self.live_edge(name)?;
        self.forbidden[i] = true;
        self.forbidden[self.edges[i].reverse] = true;
        Ok(self)
    }

    /// Call state `old` `new` (names must stay unique).
    pub fn rename_state(&mut self, old: &str, new: &str) -> Result<&mut Self> {
        let i = self
            .states
            .iter()
            .position(|s| s.name == old)
            .ok_or_else(|| {
                Error::unknown("state", old, self.states.iter().map(|s| s.name.as_str()))
            })?;
        check_new_name("state", new, self.states.iter().map(|s| s.name.as_str()))?;
        self.states[i].name = new.into();
        Ok(self)
    }

    /// Call edge `old` `new` (names must stay unique; its reverse keeps its own name).
    pub fn rename_edge(&mut self, old: &str, new: &str) -> Result<&mut Self> {
        let i = self.live_edge(old)?;
        check_new_name("edge", new, self.edge_names())?;
        self.edges[i].name = new.into();
        Ok(self)
    }

    /// Check the graph and make it: state and edge names unique, every edge's reverse
    /// present, every state reachable from `free` and able to return to it.
    pub fn build(self) -> Result<Graph> {
        self.grippers.iter().try_for_each(Gripper::validate)?;
        self.handles.iter().try_for_each(Handle::validate)?;
        self.check_names()?;
        self.check_reverses()?;
        self.check_connected()?;
        Ok(self.into_graph())
    }

    /// Refuse a handle on an object that has no face to rest on.
    pub(super) fn check_faces(&self, hi: usize) -> Result<()> {
        let h = &self.handles[hi];
        if !h.fixed && !self.object_surfaces.iter().any(|s| s.owner == h.object) {
            return Err(Error::Graph(format!(
                "object `{}` (handle `{}`) has no contact surface to rest on: give it one with `contact`",
                h.object, h.name
            )));
        }
        Ok(())
    }

    /// Refuse a handle on an object when nothing in the environment can hold objects.
    pub(super) fn check_env(&self, hi: usize) -> Result<()> {
        if self.env_surfaces.is_empty() && !self.handles[hi].fixed {
            return Err(Error::Graph(
                "no environment contact surface: objects have nowhere to be placed".into(),
            ));
        }
        Ok(())
    }

    /// The chain of grasp `(gi, hi)` from `free`: its states, its edges both ways and, for
    /// an object, the transfer loop (HPP's names).
    pub(super) fn chain(&mut self, gi: usize, hi: usize) {
        self.chain_from(0, gi, hi, None);
    }

    /// HPP's id of a combination of grasps: `f` for none, else `gripper-handle` indices
    /// joined by `:`.
    fn grasps_id(grasps: &[Grasp]) -> String {
        if grasps.is_empty() {
            return "f".into();
        }
        let ids: Vec<String> = grasps
            .iter()
            .map(
                |Grasp {
                     gripper: g,
                     handle: h,
                 }| format!("{g}-{h}"),
            )
            .collect();
        ids.join(":")
    }

    /// The chain that adds grasp `(gi, hi)` to the grasps of state `base` (free or
    /// grasped), into `target` when that state exists already (another chain made it);
    /// the target's index. With the object resting: pre-grasp, grasp while placed,
    /// pre-place; with the object held by another gripper (a handover) or the handle on
    /// the environment: the pre-grasp only, nothing being placed or lifted.
    pub(super) fn chain_from(
        &mut self,
        base: usize,
        gi: usize,
        hi: usize,
        target: Option<usize>,
    ) -> usize {
        let (g, h) = (&self.grippers[gi], &self.handles[hi]);
        let held = self.states[base].held.clone();
        let mut set = held.clone();
        set.push(Grasp::new(gi, hi));
        set.sort();
        let base_id = Self::grasps_id(&held);
        let target_id = Self::grasps_id(&set);
        let from = format!("{} > {} | {base_id}", g.name, h.name);
        let back = format!("{} < {} | {target_id}", g.name, h.name);
        let fixed = h.fixed;
        let handover = !fixed
            && held.iter().any(|&Grasp { handle: x, .. }| {
                !self.handles[x].fixed && self.handles[x].object == h.object
            });
        let waypoints: &[(StateKind, &str)] = if fixed || handover {
            &[(StateKind::Pregrasp, "_pregrasp")]
        } else {
            &[
                (StateKind::Pregrasp, "_pregrasp"),
                (StateKind::Intersec, "_intersec"),
                (StateKind::Preplace, "_preplace"),
            ]
        };
        let s0 = self.states.len();
        for &(kind, suffix) in waypoints {
            self.states.push(State {
                name: format!("{from}{suffix}"),
                kind,
                grasp: Some(Grasp::new(gi, hi)),
                held: held.clone(),
            });
        }
        let made = target.is_none();
        let target = target.unwrap_or_else(|| {
            let names: Vec<String> = set
                .iter()
                .map(
                    |&Grasp {
                         gripper: a,
                         handle: b,
                     }| {
                        format!("{} grasps {}", self.grippers[a].name, self.handles[b].name)
                    },
                )
                .collect();
            self.states.push(State {
                name: names.join(" : "),
                kind: StateKind::Grasped,
                grasp: (set.len() == 1).then_some(Grasp::new(gi, hi)),
                held: set.clone(),
            });
            self.states.len() - 1
        });
        let n = waypoints.len() + 1;
        let chain: Vec<usize> = std::iter::once(base)
            .chain(s0..s0 + waypoints.len())
            .chain(std::iter::once(target))
            .collect();
        for k in 0..n {
            // On a fixed handle's or a handover's chain nothing is placed: every motion
            // lies in the state it leaves (objects held there carried, the others at
            // rest). On a placed object's, the approach happens with the object resting
            // (along the base and the pre-grasp), the lift and what follows with it held.
            let along = match (fixed || handover, k) {
                (true, _) | (false, 0) => base,
                (false, 1) => s0,
                _ => target,
            };
            self.add(
                format!("{from}_{k}{}", k + 1),
                format!("{back}_{}{k}", k + 1),
                chain[k],
                chain[k + 1],
                EdgeKind::Waypoint,
                along,
            );
        }
        // A loop where the robots can move with what they hold: not with a handle on the
        // environment held (the robot is on its task), nor with one object held by two
        // grippers (a closed chain: its motions are the waypoint edges in and out).
        let closed = set.iter().enumerate().any(|(i, &Grasp { handle: a, .. })| {
            set[i + 1..]
                .iter()
                .any(|&Grasp { handle: b, .. }| self.handles[a].object == self.handles[b].object)
        });
        if made
            && !closed
            && set
                .iter()
                .all(|&Grasp { handle: x, .. }| !self.handles[x].fixed)
        {
            self.add(
                format!("Loop | {target_id}"),
                String::new(),
                target,
                target,
                EdgeKind::Transfer,
                target,
            );
        }
        target
    }

    /// Add an edge and, unless it is a loop (its own reverse), its reverse `rname`.
    fn add(
        &mut self,
        name: String,
        rname: String,
        from: usize,
        to: usize,
        kind: EdgeKind,
        along: usize,
    ) {
        let i = self.edges.len();
        let reverse = if from == to { i } else { i + 1 };
        self.edges.push(Edge {
            name,
            from,
            to,
            kind,
            along,
            reverse,
        });
        if from != to {
            self.edges.push(Edge {
                name: rname,
                from: to,
                to: from,
                kind,
                along,
                reverse: i,
            });
        }
        self.forbidden.resize(self.edges.len(), false);
    }

    /// Indices of the edges not forbidden.
    fn live(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.edges.len()).filter(|&i| !self.forbidden[i])
    }

    /// The edge called `name`, not forbidden.
    fn live_edge(&self, name: &str) -> Result<usize> {
        if let Some(i) = self.live().find(|&i| self.edges[i].name == name) {
            return Ok(i);
        }
        if self.edges.iter().any(|e| e.name == name) {
            return Err(Error::Graph(format!(
                "edge `{name}` is forbidden (with its reverse)"
            )));
        }
        Err(Error::unknown("edge", name, self.edge_names()))
    }

    fn check_names(&self) -> Result<()> {
        if let Some(n) = first_repeated(self.states.iter().map(|s| s.name.as_str())) {
            return Err(Error::Graph(format!(
                "two states are named `{n}`: names must be unique"
            )));
        }
        if let Some(n) = first_repeated(self.edge_names()) {
            return Err(Error::Graph(format!(
                "two edges are named `{n}`: names must be unique"
            )));
        }
        Ok(())
    }

    /// Every edge has a reverse between the same states, the other way, of its kind: the
    /// planner follows the goal tree's edges backwards.
    fn check_reverses(&self) -> Result<()> {
        for i in self.live() {
            let e = &self.edges[i];
            let ok = self.edges.get(e.reverse).is_some_and(|r| {
                !self.forbidden[e.reverse]
                    && r.from == e.to
                    && r.to == e.from
                    && r.kind == e.kind
                    && r.reverse == i
            });
            if !ok {
                return Err(Error::Graph(format!(
                    "edge `{}` has no reverse from `{}` to `{}`",
                    e.name, self.states[e.to].name, self.states[e.from].name
                )));
            }
        }
        Ok(())
    }

    /// `free` has an edge; every state can be reached from it and can get back to it.
    fn check_connected(&self) -> Result<()> {
        let free = &self.states[0].name;
        if !self
            .live()
            .any(|i| self.edges[i].from == 0 || self.edges[i].to == 0)
        {
            return Err(Error::Graph(format!(
                "state `{free}` has no edge: nothing can move"
            )));
        }
        let reached = self.reach(true);
        let lost: Vec<usize> = (0..self.states.len()).filter(|&s| !reached[s]).collect();
        if let Some(&s) = lost.first() {
            // The forbidden edges that led into the part cut off.
            let cut: Vec<String> = (0..self.edges.len())
                .filter(|&i| self.forbidden[i])
                .filter(|&i| reached[self.edges[i].from] && !reached[self.edges[i].to])
                .map(|i| format!("`{}`", self.edges[i].name))
                .collect();
            let mut msg = format!(
                "state `{}` cannot be reached from `{free}`",
                self.states[s].name
            );
            if !cut.is_empty() {
                msg.push_str(&format!(" (forbidden: {})", cut.join(", ")));
            }
            if lost.len() > 1 {
                let more: Vec<String> = lost[1..]
                    .iter()
                    .map(|&x| format!("`{}`", self.states[x].name))
                    .collect();
                msg.push_str(&format!("; neither can {}", more.join(", ")));
            }
            msg.push_str(": leave the grasp out rather than cut its chain");
            return Err(Error::Graph(msg));
        }
        let back = self.reach(false);
        if let Some(s) = (0..self.states.len()).find(|&s| !back[s]) {
            return Err(Error::Graph(format!(
                "from state `{}` there is no way back to `{free}`",
                self.states[s].name
            )));
        }
        Ok(())
    }

    /// States reached from `free` along the edges (`forward`), or against them.
    fn reach(&self, forward: bool) -> Vec<bool> {
        let mut seen = vec![false; self.states.len()];
        seen[0] = true;
        let mut todo = vec![0];
        while let Some(s) = todo.pop() {
            for i in self.live() {
                let e = &self.edges[i];
                let (a, b) = if forward {
                    (e.from, e.to)
                } else {
                    (e.to, e.from)
                };
                if a == s && !seen[b] {
                    seen[b] = true;
                    todo.push(b);
                }
            }
        }
        seen
    }

    /// The graph without the forbidden edges, reverses renumbered.
    fn into_graph(self) -> Graph {
        let mut index = vec![usize::MAX; self.edges.len()];
        for (new, old) in self.live().enumerate() {
            index[old] = new;
        }
        let edges = self
            .live()
            .map(|i| Edge {
                reverse: index[self.edges[i].reverse],
                ..self.edges[i].clone()
            })
            .collect();
        Graph {
            grippers: self.grippers,
            handles: self.handles,
            env_surfaces: self.env_surfaces,
            object_surfaces: self.object_surfaces,
            states: self.states,
            edges,
        }
    }
}

/// Refuse an empty name, or one another `kind` already has.
fn check_new_name<'a>(
    kind: &str,
    new: &str,
    mut taken: impl Iterator<Item = &'a str>,
) -> Result<()> {
    if new.trim().is_empty() {
        return Err(Error::Graph(format!("a {kind} name cannot be empty")));
    }
    if taken.any(|n| n == new) {
        return Err(Error::Graph(format!("a {kind} is already named `{new}`")));
    }
    Ok(())
}

/// The first name that occurs twice.
fn first_repeated<'a>(names: impl Iterator<Item = &'a str>) -> Option<&'a str> {
    let mut seen = std::collections::HashSet::new();
    names.into_iter().find(|n| !seen.insert(*n))
}
