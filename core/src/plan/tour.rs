//! Tours: visit grasp states of fixed handles in a given order (the deburring of Mirabel et al.:
//! the tool's gripper "grasps" the virtual handle of each hole in turn).
//!
//! Each visit is the chain of its handle: a transit in `free` to a pre-grasp, the straight
//! approach along the handle's axis into the grasp, and the same way back out. Transits
//! between visits are bidirectional RRT-Connect searches in `free`; the first step out of a
//! pre-grasp is labelled with the chain's `_10` edge and the rest with the next visit's
//! `_01`, so every segment is an edge of the graph.

use super::rrt::{assemble, EdgeStats, PlanFailure, Planner, SolveOptions};
use super::Plan;
use crate::cell::Cell;
use crate::graph::Grasp;
use crate::graph::{Graph, RelativePose, StateKind};
use crate::{Error, Result};
use nalgebra::DVector;
use rand::RngExt;
use std::time::Instant;

/// Visit `visits` (grasp states of fixed handles) in order from `start`, and end at `end`
/// when given (else at the last visit's pre-grasp).
#[derive(Debug, Clone)]
pub struct Tour {
    /// The constraint graph.
    pub graph: Graph,
    /// Start configuration.
    pub start: DVector<f64>,
    /// States to reach, in order.
    pub visits: Vec<usize>,
    /// Where to finish, if anywhere in particular.
    pub end: Option<DVector<f64>>,
}

/// The edges of a fixed handle's chain: free → pre-grasp, pre-grasp → grasp, and back.
#[derive(Debug, Clone, Copy)]
struct Chain {
    grasp: Grasp,
    pregrasp: usize,
    state: usize,
    e01: usize,
    e12: usize,
    e21: usize,
    e10: usize,
}

fn chain(graph: &Graph, state: usize) -> Result<Chain> {
    let s = &graph.states[state];
    let name = &s.name;
    let grasp = s
        .grasp
        .filter(|&Grasp { handle: h, .. }| s.kind == StateKind::Grasped && graph.handles[h].fixed)
        .ok_or_else(|| {
            Error::Invalid(format!(
                "visit `{name}`: a tour visits grasps of handles on the environment (`obstacle.handle`)"
            ))
        })?;
    let e12 = graph
        .edges
        .iter()
        .position(|e| e.to == state && graph.states[e.from].kind == StateKind::Pregrasp)
        .ok_or_else(|| Error::Invalid(format!("visit `{name}`: no pre-grasp leads to it")))?;
    let pregrasp = graph.edges[e12].from;
    let e01 = graph
        .edges
        .iter()
        .position(|e| e.to == pregrasp && e.from == 0)
        .ok_or_else(|| Error::Invalid(format!("visit `{name}`: no edge from free")))?;
    Ok(Chain {
        grasp,
        pregrasp,
        state,
        e01,
        e12,
        e21: graph.edges[e12].reverse,
        e10: graph.edges[e01].reverse,
    })
}

impl Tour {
    /// Check the tour: configurations and visits.
    pub fn new(
        cell: &Cell,
        graph: Graph,
        start: DVector<f64>,
        visits: Vec<usize>,
        end: Option<DVector<f64>>,
    ) -> Result<Tour> {
        cell.model.check_configuration(&start)?;
        if let Some(e) = &end {
            cell.model.check_configuration(e)?;
        }
        if visits.is_empty() {
            return Err(Error::Invalid(
                "a tour needs at least one state to visit".into(),
            ));
        }
        for &v in &visits {
            if v >= graph.states.len() {
                return Err(Error::Invalid(format!("visit: no state {v}")));
            }
            chain(&graph, v)?;
        }
        Ok(Tour {
            graph,
            start,
            visits,
            end,
        })
    }
}

/// Longest robot-space step of one RRT-Connect extension (rad, or m for a base).
const STEP: f64 = 0.6;
/// Samples of a straight approach projected onto the handle's axis.
const APPROACH_SAMPLES: usize = 8;
/// Grasps tried per visit; the nearest of the first few valid ones is kept.
const GRASP_ATTEMPTS: usize = 400;
const GRASP_CANDIDATES: usize = 4;

impl Planner<'_> {
    /// `q0` projected onto `constraint`, within limits and collision-free in `state`;
    /// a failure is counted on `edge`.
    fn feasible(
        &mut self,
        q0: &DVector<f64>,
        constraint: &RelativePose,
        state: usize,
        edge: usize,
    ) -> Option<DVector<f64>> {
        let Some(mut q) = self.project(
            q0,
            vec![constraint.clone()],
            DVector::zeros(constraint.dim()),
        ) else {
            self.stats[edge].projection_failures += 1;
            return None;
        };
        if !self.within_limits(&mut q) {
            self.stats[edge].out_of_bounds += 1;
            return None;
        }
        if !self.config_free(&q, state) {
            self.stats[edge].collisions += 1;
            return None;
        }
        Some(q)
    }

    fn with_robot_of(&self, base: &DVector<f64>, robot: &DVector<f64>) -> DVector<f64> {
        let mut q = base.clone();
        for &i in &self.robot_q {
            q[i] = robot[i];
        }
        q
    }

    /// A grasp of the chain's handle near `near`: its pre-grasp and the approach
    /// waypoints from the pre-grasp to the grasp.
    fn fixed_grasp(
        &mut self,
        c: &Chain,
        near: &DVector<f64>,
        deadline: f64,
        started: Instant,
    ) -> Option<Vec<DVector<f64>>> {
        let grasp = self.graph.grasp_constraint(c.grasp, false);
        let pre = self.graph.grasp_constraint(c.grasp, true);
        let h = &self.graph.handles[c.grasp.handle];
        // The approach keeps every constrained component but the one along the approach.
        let axis = (0..3).find(|&k| (h.approach[k].abs() - 1.0).abs() < 1e-9);
        let line = axis.map(|k| {
            let mut l = grasp.clone();
            l.name = format!(
                "{} on the approach of {}",
                self.graph.grippers[c.grasp.gripper].name, h.name
            );
            l.mask[k] = false;
            l
        });
        let mut found: Vec<(f64, Vec<DVector<f64>>)> = Vec::new();
        for attempt in 0..GRASP_ATTEMPTS {
            if found.len() >= GRASP_CANDIDATES || started.elapsed().as_secs_f64() > deadline {
                break;
            }
            self.stats[c.e12].attempts += 1;
            // Alternate local seeds (short moves from where the robot is) and global ones.
            let q0 = if attempt % 2 == 0 {
                let scale = 0.1 + 0.5 * (attempt as f64 / GRASP_ATTEMPTS as f64);
                let mut q = near.clone();
                for k in 0..self.robot_q.len() {
                    let i = self.robot_q[k];
                    q[i] += self.rng.random_range(-scale..=scale);
                }
                q
            } else {
                let r = self.sample();
                self.with_robot_of(near, &r)
            };
            let Some(qg) = self.feasible(&q0, &grasp, c.state, c.e12) else {
                continue;
            };
            let Some(qp) = self.feasible(&qg, &pre, c.pregrasp, c.e12) else {
                continue;
            };
            let Some(pts) = self.approach(&qp, &qg, line.as_ref()) else {
                self.stats[c.e12].projection_failures += 1;
                continue;
            };
            if pts
                .windows(2)
                .any(|w| self.motion(c.e12, &w[0], &w[1]).is_err())
            {
                self.stats[c.e12].path_collisions += 1;
                continue;
            }
            self.stats[c.e12].successes += 1;
            found.push((self.robot_distance(near, &qp), pts));
        }
        found
            .into_iter()
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, pts)| pts)
    }

    /// Waypoints from `qp` to `qg` with the gripper on the handle's approach line
    /// (path projection: each waypoint projected onto the line), or the straight line when the approach is
    /// not along an axis of the handle frame.
    fn approach(
        &mut self,
        qp: &DVector<f64>,
        qg: &DVector<f64>,
        line: Option<&RelativePose>,
    ) -> Option<Vec<DVector<f64>>> {
        let Some(line) = line else {
            return Some(vec![qp.clone(), qg.clone()]);
        };
        let straight = self.robot_distance(qp, qg) / APPROACH_SAMPLES as f64;
        let mut pts = vec![qp.clone()];
        for k in 1..APPROACH_SAMPLES {
            let s = k as f64 / APPROACH_SAMPLES as f64;
            let guess = self.cell.space.interpolate(qp, qg, s);
            let mut q = self.project(&guess, vec![line.clone()], DVector::zeros(line.dim()))?;
            if !self.within_limits(&mut q) {
                return None;
            }
            // A kink means the projection jumped to another branch of the solutions.
            let prev = pts.last().expect("starts with the pre-grasp");
            if self.robot_distance(prev, &q) > 3.0 * straight + 1e-9 {
                return None;
            }
            pts.push(q);
        }
        if self.robot_distance(pts.last().expect("non-empty"), qg) > 3.0 * straight + 1e-9 {
            return None;
        }
        pts.push(qg.clone());
        Some(pts)
    }

    fn steer(&self, a: &DVector<f64>, b: &DVector<f64>) -> DVector<f64> {
        let d = self.robot_distance(a, b);
        if d <= STEP {
            b.clone()
        } else {
            self.cell.space.interpolate(a, b, STEP / d)
        }
    }

    /// A collision-free path from `a` to `b` in `free` (RRT-Connect), validated on `edge`.
    fn connect(
        &mut self,
        a: &DVector<f64>,
        b: &DVector<f64>,
        edge: usize,
        deadline: f64,
        started: Instant,
        budget: usize,
    ) -> std::result::Result<Vec<DVector<f64>>, String> {
        if self.motion(edge, a, b).is_ok() {
            self.stats[edge].successes += 1;
            return Ok(vec![a.clone(), b.clone()]);
        }
        let mut trees: [Vec<(DVector<f64>, Option<usize>)>; 2] =
            [vec![(a.clone(), None)], vec![(b.clone(), None)]];
        for it in 0..budget {
            if started.elapsed().as_secs_f64() > deadline {
                return Err("timeout reached".into());
            }
            let t = it % 2;
            self.stats[edge].attempts += 1;
            let r = self.sample();
            let rand = self.with_robot_of(a, &r);
            let nearest =
                |tree: &Vec<(DVector<f64>, Option<usize>)>, q: &DVector<f64>, p: &Self| {
                    (0..tree.len())
                        .min_by(|&i, &j| {
                            p.robot_distance(&tree[i].0, q)
                                .total_cmp(&p.robot_distance(&tree[j].0, q))
                        })
                        .expect("trees have a root")
                };
            let near = nearest(&trees[t], &rand, self);
            let new = self.steer(&trees[t][near].0, &rand);
            if !self.config_free(&new, 0) {
                self.stats[edge].collisions += 1;
                continue;
            }
            if self.motion(edge, &trees[t][near].0, &new).is_err() {
                self.stats[edge].path_collisions += 1;
                continue;
            }
            trees[t].push((new.clone(), Some(near)));
            self.stats[edge].successes += 1;
            // Greedy: grow the other tree toward the new node until blocked or joined.
            let o = 1 - t;
            let mut from = nearest(&trees[o], &new, self);
            loop {
                let step = self.steer(&trees[o][from].0, &new);
                let joined = self.robot_distance(&step, &new) < 1e-12;
                if !self.config_free(&step, 0)
                    || self.motion(edge, &trees[o][from].0, &step).is_err()
                {
                    break;
                }
                if joined {
                    let branch = |tree: &Vec<(DVector<f64>, Option<usize>)>,
                                  mut n: Option<usize>| {
                        let mut out = Vec::new();
                        while let Some(i) = n {
                            out.push(tree[i].0.clone());
                            n = tree[i].1;
                        }
                        out
                    };
                    let (ta, na, tb, nb) = if t == 0 {
                        (0, trees[0].len() - 1, 1, from)
                    } else {
                        (0, from, 1, trees[1].len() - 1)
                    };
                    let mut path = branch(&trees[ta], Some(na));
                    path.reverse();
                    let rest = branch(&trees[tb], Some(nb));
                    // The joining node is in both branches when it was reached from tree 1.
                    let skip = usize::from(
                        self.robot_distance(path.last().expect("root"), &rest[0]) < 1e-12,
                    );
                    path.extend(rest.into_iter().skip(skip));
                    return Ok(path);
                }
                trees[o].push((step, Some(from)));
                from = trees[o].len() - 1;
            }
        }
        Err(format!("iteration budget of {budget} reached"))
    }
}

/// Plan `tour` in `cell`.
pub fn solve_tour(
    cell: &Cell,
    tour: &Tour,
    options: &SolveOptions,
) -> std::result::Result<Plan, PlanFailure> {
    let started = Instant::now();
    options
        .validate()
        .map_err(|e| PlanFailure::refused(e.to_string()))?;
    let graph = &tour.graph;
    let mut p = Planner::new(cell, graph, options.seed);
    let end = tour.end.as_ref().map(|e| p.hold(&tour.start, e));
    let fail = |p: &Planner<'_>, reason: String| PlanFailure {
        reason,
        iterations: p.stats.iter().map(|e: &EdgeStats| e.attempts).sum(),
        elapsed: started.elapsed().as_secs_f64(),
        nodes: [0, 0],
        edges: p.edge_stats(),
        states: Vec::new(),
        details: Box::default(),
    };
    let chains: Vec<Chain> = match tour.visits.iter().map(|&v| chain(graph, v)).collect() {
        Ok(c) => c,
        Err(e) => return Err(fail(&p, e.to_string())),
    };
    for (what, q) in std::iter::once(("start", &tour.start)).chain(end.iter().map(|e| ("end", e))) {
        if let Some(pair) = p.config_collision(q, 0) {
            let c = p.endpoint_collision(what, q, 0, pair);
            let mut f = fail(&p, c.summary());
            f.details.collision = Some(c);
            return Err(f);
        }
    }
    let Some(transit) = p.loop_edge(0) else {
        return Err(fail(
            &p,
            format!(
                "state `{}` has no loop: a tour moves between visits along it",
                graph.states[0].name
            ),
        ));
    };
    let mut raw: Vec<(usize, Vec<DVector<f64>>)> = Vec::new();
    let mut q = tour.start.clone();
    let mut leaving: Option<usize> = None;
    // A path out of a pre-grasp: its first step is the chain's way back to free.
    let push_transit = |p: &mut Planner<'_>,
                        raw: &mut Vec<(usize, Vec<DVector<f64>>)>,
                        leaving: Option<usize>,
                        edge: usize,
                        mut path: Vec<DVector<f64>>| {
        if options.optimize {
            let deadline = super::rrt::deadline(started, options.timeout);
            p.shorten(transit, &mut path, options.shortcut_attempts, deadline);
        }
        match leaving {
            Some(e10) => {
                if path.len() == 2 {
                    let mid = p.cell.space.interpolate(&path[0], &path[1], 0.5);
                    path.insert(1, mid);
                }
                let rest = path.split_off(1);
                raw.push((e10, vec![path[0].clone(), rest[0].clone()]));
                raw.push((edge, rest));
            }
            None => raw.push((edge, path)),
        }
    };
    for (k, c) in chains.iter().enumerate() {
        let name = &graph.states[c.state].name;
        let Some(approach) = p.fixed_grasp(c, &q, options.timeout, started) else {
            return Err(fail(&p, format!("visit {} (`{name}`): no reachable, collision-free grasp with a free approach found", k + 1)));
        };
        let qp = approach[0].clone();
        let path = match p.connect(
            &q,
            &qp,
            c.e01,
            options.timeout,
            started,
            options.max_iterations,
        ) {
            Ok(path) => path,
            Err(why) => {
                return Err(fail(
                    &p,
                    format!(
                        "visit {} (`{name}`): no transit to its pre-grasp: {why}",
                        k + 1
                    ),
                ))
            }
        };
        push_transit(&mut p, &mut raw, leaving, c.e01, path);
        let mut back = approach.clone();
        back.reverse();
        raw.push((c.e12, approach));
        raw.push((c.e21, back));
        q = qp;
        leaving = Some(c.e10);
    }
    if let Some(end) = &end {
        let path = match p.connect(
            &q,
            end,
            transit,
            options.timeout,
            started,
            options.max_iterations,
        ) {
            Ok(path) => path,
            Err(why) => {
                return Err(fail(
                    &p,
                    format!("no transit to the end configuration: {why}"),
                ))
            }
        };
        push_transit(&mut p, &mut raw, leaving, transit, path);
    }
    let planning_time = started.elapsed().as_secs_f64();
    Ok(assemble(
        &mut p,
        raw,
        options,
        planning_time,
        Instant::now(),
    ))
}
