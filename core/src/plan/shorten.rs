//! Shortening a segment's path in the robots' coordinates, keeping it on its edge.
//!
//! The RRT's paths zigzag: every extension goes all the way to a random sample, so a
//! transfer's few waypoints lie far apart and the arm swings its wrist through whole turns
//! between them, and a carried object, which follows the gripper, travels metres to be moved
//! half of one. Three moves shorten a segment, in rounds, until a round gains less than
//! [`MIN_GAIN`] of the length (at most [`MAX_ROUNDS`] rounds):
//!
//! * **Random shortcuts** between two random points of the path, anywhere on its pieces
//!   (not only at waypoints: the pieces are split where the shortcut leaves and rejoins
//!   the path, so it can cut a corner), as HPP's `RandomShortcut` does.
//! * **Partial shortcuts** (HPP's `PartialShortcut`): between two random points, only some
//!   of the robots' coordinates (one, or a random subset) go in a straight line while the
//!   others keep their path; taken when the whole path gets shorter and every new piece is
//!   valid. A joint that swings back and forth while another must go around an obstacle
//!   is straightened without the detour being lost.
//! * **Pruning**: a waypoint is dropped when the motion between its neighbours is valid.
//!
//! First of all the straight motion from the first waypoint to the last is tried: when it
//! is valid nothing is shorter.
//!
//! Every move is checked by [`Planner::motion`], the continuous collision check along the
//! segment's edge, so the segment stays valid and on its leaf: its objects rest as they did
//! or are carried as they were held, and its first and last waypoints (the configurations
//! of the states it joins: grasps, placements) never move. The random draws come from the
//! planner's seeded generator: the same seed gives the same plan, unless the time budget
//! runs out first (the deadline is the only thing that reads the clock).

use super::rrt::Planner;
use nalgebra::DVector;
use rand::RngExt;
use std::time::Instant;

/// A round that shortens a segment by less than this fraction of its length ends the
/// shortening: the paths left are blocked corners, where more rounds cost motion checks
/// (a few milliseconds each for long motions) for little.
pub(super) const MIN_GAIN: f64 = 0.01;

/// Rounds of shortening of one segment at most.
pub(super) const MAX_ROUNDS: usize = 5;

/// Partial shortcuts per round: the random shortcuts' attempts divided by this (each
/// checks every piece it changes, a random one a single motion).
pub(super) const PARTIAL_SHARE: usize = 10;

/// Random shortcuts failed in a row that end a round's random shortcuts: the corners
/// left are blocked.
pub(super) const STALL: usize = 20;

/// Shorter than this (in the robots' coordinates) a shortcut is not worth a check.
const TINY: f64 = 1e-9;

impl Planner<'_> {
    /// Shorten the path `pts` of a segment along `edge`: the straight motion if valid,
    /// else per round up to `attempts` random shortcuts (fewer after
    /// [`STALL`] failures in a row), pruning, `attempts / PARTIAL_SHARE`
    /// partial ones and pruning again; stops early at `deadline`.
    pub(super) fn shorten(
        &mut self,
        edge: usize,
        pts: &mut Vec<DVector<f64>>,
        attempts: usize,
        deadline: Instant,
    ) {
        if pts.len() < 3 || attempts == 0 {
            return;
        }
        // The straight motion, when valid, is the shortest: one check.
        let (a, b) = (pts[0].clone(), pts[pts.len() - 1].clone());
        if self.motion_free(edge, &a, &b) {
            pts.drain(1..pts.len() - 1);
            return;
        }
        let partial = (attempts / PARTIAL_SHARE).max(1);
        self.prune(edge, pts, deadline);
        for _ in 0..MAX_ROUNDS {
            let before = self.path_length(pts);
            // A run of failures says the corners left are blocked: stop the round there.
            let mut failures = 0;
            for _ in 0..attempts {
                if Instant::now() >= deadline || pts.len() < 3 || failures >= STALL {
                    break;
                }
                failures = if self.random_shortcut(edge, pts) {
                    0
                } else {
                    failures + 1
                };
            }
            self.prune(edge, pts, deadline);
            for _ in 0..partial {
                if Instant::now() >= deadline || pts.len() < 3 {
                    break;
                }
                self.partial_shortcut(edge, pts);
            }
            self.prune(edge, pts, deadline);
            let after = self.path_length(pts);
            if pts.len() < 3 || Instant::now() >= deadline || before - after <= MIN_GAIN * before {
                break;
            }
        }
    }

    /// Length of a path in the robots' coordinates.
    pub(super) fn path_length(&self, pts: &[DVector<f64>]) -> f64 {
        pts.windows(2)
            .map(|w| self.robot_distance(&w[0], &w[1]))
            .sum()
    }

    /// Cumulative lengths: `out[k]` from the start to waypoint `k`.
    fn arc(&self, pts: &[DVector<f64>]) -> Vec<f64> {
        let mut out = Vec::with_capacity(pts.len());
        let mut s = 0.0;
        out.push(0.0);
        for w in pts.windows(2) {
            s += self.robot_distance(&w[0], &w[1]);
            out.push(s);
        }
        out
    }

    /// The point at length `u` along the path (`arc` its cumulative lengths), with the
    /// piece it lies on: the robots' coordinates interpolated on the piece, everything else
    /// as at the piece's start, carried objects put back in their grippers (held as at the
    /// path's start, which the whole segment keeps).
    pub(super) fn point_at(
        &mut self,
        edge: usize,
        pts: &[DVector<f64>],
        arc: &[f64],
        u: f64,
    ) -> (usize, DVector<f64>) {
        let last = pts.len() - 2;
        let k = arc[1..]
            .iter()
            .position(|&s| u < s)
            .unwrap_or(last)
            .min(last);
        let len = arc[k + 1] - arc[k];
        let s = if len > 0.0 {
            ((u - arc[k]) / len).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q = self.with_robot(edge, &pts[0], &pts[k], |i| {
            pts[k][i] + s * (pts[k + 1][i] - pts[k][i])
        });
        (k, q)
    }

    /// `base` with each robot coordinate `i` set to `value(i)`, the objects `edge` carries
    /// put where their grippers then hold them (as in `held`).
    fn with_robot(
        &mut self,
        edge: usize,
        held: &DVector<f64>,
        base: &DVector<f64>,
        value: impl Fn(usize) -> f64,
    ) -> DVector<f64> {
        let mut q = base.clone();
        for &i in &self.robot_q {
            q[i] = value(i);
        }
        let grasps = self.edge_carried[edge].clone();
        self.carry_all(&mut q, &grasps, held);
        q
    }

    /// Two random lengths along a path of length `total`, in order and apart.
    fn two_points(&mut self, total: f64) -> Option<(f64, f64)> {
        if total <= TINY {
            return None;
        }
        let a = self.rng.random_range(0.0..total);
        let b = self.rng.random_range(0.0..total);
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        (b - a > TINY).then_some((a, b))
    }

    /// One random shortcut: the straight motion between two random points of the path,
    /// taken if valid. Whether it was.
    fn random_shortcut(&mut self, edge: usize, pts: &mut Vec<DVector<f64>>) -> bool {
        let arc = self.arc(pts);
        let Some((u1, u2)) = self.two_points(arc[arc.len() - 1]) else {
            return false;
        };
        let (i, q1) = self.point_at(edge, pts, &arc, u1);
        let (j, q2) = self.point_at(edge, pts, &arc, u2);
        // On one straight piece there is nothing to cut.
        if i == j || !self.motion_free(edge, &q1, &q2) {
            return false;
        }
        let mut out: Vec<DVector<f64>> = pts[..=i].to_vec();
        // A point at a waypoint is that waypoint (only exactly: the motion checked starts
        // at the point).
        if q1 != pts[i] {
            out.push(q1);
        }
        if q2 != pts[j + 1] {
            out.push(q2);
        }
        out.extend_from_slice(&pts[j + 1..]);
        *pts = out;
        true
    }

    /// The robot coordinates a partial shortcut straightens: one drawn at random, or each
    /// with probability ½ (at least one).
    fn partial_coordinates(&mut self) -> Vec<usize> {
        let n = self.robot_q.len();
        if n == 0 {
            return Vec::new();
        }
        if self.rng.random_bool(0.5) {
            return vec![self.robot_q[self.rng.random_range(0..n)]];
        }
        let mut out: Vec<usize> = Vec::new();
        for k in 0..n {
            if self.rng.random_bool(0.5) {
                out.push(self.robot_q[k]);
            }
        }
        if out.is_empty() {
            out.push(self.robot_q[self.rng.random_range(0..n)]);
        }
        out
    }

    /// One partial shortcut: between two random points of the path, some coordinates go
    /// in a straight line (at the pace of the path's length), the others as they did; taken
    /// if the path gets shorter and every new piece is valid.
    fn partial_shortcut(&mut self, edge: usize, pts: &mut Vec<DVector<f64>>) {
        let coords = self.partial_coordinates();
        let arc = self.arc(pts);
        let total = arc[arc.len() - 1];
        let Some((u1, u2)) = self.two_points(total) else {
            return;
        };
        let (i, q1) = self.point_at(edge, pts, &arc, u1);
        let (j, q2) = self.point_at(edge, pts, &arc, u2);
        if i == j {
            return;
        }
        // The new stretch: q1, the waypoints between, q2, at their lengths along the path.
        let mut stretch = vec![q1];
        stretch.extend_from_slice(&pts[i + 1..=j]);
        stretch.push(q2);
        let mut at = vec![u1];
        at.extend_from_slice(&arc[i + 1..=j]);
        at.push(u2);
        let (a, b) = (stretch[0].clone(), stretch[stretch.len() - 1].clone());
        for k in 1..stretch.len() - 1 {
            let s = (at[k] - u1) / (u2 - u1);
            let base = stretch[k].clone();
            stretch[k] = self.with_robot(edge, &pts[0], &base, |c| {
                if coords.contains(&c) {
                    a[c] + s * (b[c] - a[c])
                } else {
                    base[c]
                }
            });
        }
        let old = u2 - u1;
        let new = self.path_length(&stretch);
        if new >= old * (1.0 - 1e-9) - TINY {
            return;
        }
        // The pieces from the path's waypoint before q1 and to the one after q2 lie on the
        // old pieces; the new ones are checked.
        for w in stretch.windows(2) {
            if !self.motion_free(edge, &w[0], &w[1]) {
                return;
            }
        }
        let mut out: Vec<DVector<f64>> = pts[..=i].to_vec();
        if stretch[0] == pts[i] {
            stretch.remove(0);
        }
        if stretch.last() == Some(&pts[j + 1]) {
            stretch.pop();
        }
        out.extend(stretch);
        out.extend_from_slice(&pts[j + 1..]);
        *pts = out;
    }

    /// Drop every waypoint whose neighbours the edge joins by a valid motion.
    fn prune(&mut self, edge: usize, pts: &mut Vec<DVector<f64>>, deadline: Instant) {
        let mut k = 1;
        while k + 1 < pts.len() && Instant::now() < deadline {
            let (a, b) = (pts[k - 1].clone(), pts[k + 1].clone());
            if self.motion_free(edge, &a, &b) {
                pts.remove(k);
            } else {
                k += 1;
            }
        }
    }
}

/// One segment of a path being assembled: its edge and its waypoints.
pub(super) type RawSegment = (usize, Vec<DVector<f64>>);

impl Planner<'_> {
    /// Whether the motion checks of `a` and `b` are one: the same constraints along them,
    /// the same objects carried, the same gripper–handle pairs left unchecked.
    fn same_motion(&self, a: usize, b: usize) -> bool {
        let (ea, eb) = (&self.graph.edges[a], &self.graph.edges[b]);
        let contact = |e: &crate::graph::Edge| {
            let mut c = self.contact_grasps(e.from);
            c.extend(self.contact_grasps(e.to));
            c.sort();
            c.dedup();
            c
        };
        ea.along == eb.along
            && self.edge_carried[a] == self.edge_carried[b]
            && contact(ea) == contact(eb)
    }

    /// Whether the configuration where segment `a` ends and `b` starts may move: it lies
    /// in a free or grasped state that both motions lie in (any configuration of their
    /// leaf is in it, so it is no grasp, placement or other waypoint of a chain) and the
    /// two motions are checked alike. A closed chain (a handover's state) is only passed
    /// through and stays.
    pub(super) fn joinable(&self, a: usize, b: usize) -> bool {
        let (ea, eb) = (&self.graph.edges[a], &self.graph.edges[b]);
        let s = ea.to;
        eb.from == s
            && ea.along == s
            && eb.along == s
            && matches!(
                self.graph.states[s].kind,
                crate::graph::StateKind::Free | crate::graph::StateKind::Grasped
            )
            && !super::closed(self.graph, s)
            && self.same_motion(a, b)
    }

    /// Shorten every segment of `raw`, each run of segments that meet at configurations
    /// that may move ([`Self::joinable`]: a grasp chain's last step into the transfer, the
    /// transfer, and the first step out of it) as one path, then cut back into the same
    /// segments on the same edges; configurations where a chain's waypoints are (grasps,
    /// placements, pre-grasps, lifts) and the plan's start and goal do not move.
    pub(super) fn shorten_all(
        &mut self,
        raw: &mut [RawSegment],
        attempts: usize,
        deadline: Instant,
    ) {
        let mut k = 0;
        while k < raw.len() {
            let mut j = k;
            while j + 1 < raw.len() && self.joinable(raw[j].0, raw[j + 1].0) {
                j += 1;
            }
            let edges: Vec<usize> = raw[k..=j].iter().map(|r| r.0).collect();
            let mut path = raw[k].1.clone();
            for r in &raw[k + 1..=j] {
                path.extend_from_slice(&r.1[1..]);
            }
            // The run's loop checks its motions (all of them are checked alike).
            let edge = edges
                .iter()
                .copied()
                .find(|&e| self.graph.edges[e].from == self.graph.edges[e].to)
                .unwrap_or(edges[0]);
            self.shorten(edge, &mut path, attempts, deadline);
            for (r, pts) in raw[k..=j].iter_mut().zip(self.split(&edges, path)) {
                r.1 = pts;
            }
            k = j + 1;
        }
    }

    /// Cut a run's path back into one path per edge of `edges`: a chain's step (a
    /// waypoint edge) takes one piece at its end of the run, the loop the rest (with no
    /// loop, the first step takes what the last does not); pieces are halved, longest
    /// first, until there are enough.
    fn split(&mut self, edges: &[usize], mut path: Vec<DVector<f64>>) -> Vec<Vec<DVector<f64>>> {
        let m = edges.len();
        if m == 1 {
            return vec![path];
        }
        while path.len() - 1 < m {
            let k = (0..path.len() - 1)
                .max_by(|&a, &b| {
                    self.robot_distance(&path[a], &path[a + 1])
                        .total_cmp(&self.robot_distance(&path[b], &path[b + 1]))
                })
                .expect("a path has a piece");
            let arc = vec![0.0, self.robot_distance(&path[k], &path[k + 1])];
            let (_, mid) = self.point_at(edges[0], &path[k..=k + 1], &arc, 0.5 * arc[1]);
            path.insert(k + 1, mid);
        }
        let is_loop = |e: usize| self.graph.edges[e].from == self.graph.edges[e].to;
        let looped = edges.iter().position(|&e| is_loop(e));
        // Pieces per edge: one per chain step, the rest to the loop (or the first step).
        let mut pieces = vec![1; m];
        pieces[looped.unwrap_or(0)] += path.len() - 1 - m;
        let mut out = Vec::with_capacity(m);
        let mut at = 0;
        for n in pieces {
            out.push(path[at..=at + n].to_vec());
            at += n;
        }
        out
    }
}
