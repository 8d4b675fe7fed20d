//! From the trees' meeting to a plan: the path through both trees, cut into segments by
//! edge, shortened, its corners blended, and timed run by run (segments that meet where
//! nothing happens are passed through at speed).

use super::*;

/// Assemble the plan from the start tree's branch to `ends.0`, the connecting `edge`, and
/// the goal tree's branch from `ends.1` back to the goal; shorten and time it.
pub(super) fn finish(
    p: &mut Planner<'_>,
    trees: &[Vec<Node>; 2],
    ends: (usize, usize),
    edge: usize,
    options: &SolveOptions,
    started: Instant,
) -> Plan {
    let graph = p.graph;
    let planning_time = started.elapsed().as_secs_f64();
    // (edge into the configuration, configuration)
    let mut steps: Vec<(Option<usize>, DVector<f64>)> = Vec::new();
    let mut n = Some(ends.0);
    let mut back = Vec::new();
    while let Some(i) = n {
        let node = &trees[0][i];
        back.push((node.parent.map(|(_, e)| e), node.q.clone()));
        n = node.parent.map(|(pi, _)| pi);
    }
    back.reverse();
    steps.extend(back);
    let mut n = Some(ends.1);
    let mut prev_edge = Some(edge);
    while let Some(i) = n {
        let node = &trees[1][i];
        steps.push((prev_edge, node.q.clone()));
        prev_edge = node.parent.map(|(_, e)| graph.edges[e].reverse);
        n = node.parent.map(|(pi, _)| pi);
    }
    // Group into segments by edge.
    let mut raw: Vec<(usize, Vec<DVector<f64>>)> = Vec::new();
    for w in 1..steps.len() {
        let e = steps[w].0.expect("every step after the start has an edge");
        match raw.last_mut() {
            Some((le, pts)) if *le == e && graph.edges[e].kind != EdgeKind::Waypoint => {
                pts.push(steps[w].1.clone())
            }
            _ => raw.push((e, vec![steps[w - 1].1.clone(), steps[w].1.clone()])),
        }
    }
    let opt_started = Instant::now();
    if options.optimize {
        let deadline = deadline(started, options.timeout);
        p.shorten_all(&mut raw, options.shortcut_attempts, deadline);
    }
    assemble(p, raw, options, planning_time, opt_started)
}

/// Blend the corners of the segments `(edge, waypoints)`, time them along their paths and
/// make them a plan.
pub(in crate::plan) fn assemble(
    p: &mut Planner<'_>,
    mut raw: Vec<(usize, Vec<DVector<f64>>)>,
    options: &SolveOptions,
    planning_time: f64,
    opt_started: Instant,
) -> Plan {
    let graph = p.graph;
    let amax = vec![options.acceleration; p.cell.model.nv()];
    let vmax: Vec<f64> = p.vmax.iter().map(|v| v * options.velocity_scale).collect();
    let runs = p.pass_through(&mut raw, options.blend);
    let mut segments = Vec::new();
    for (e, pts) in raw {
        let ed = &graph.edges[e];
        let carry = p.edge_carried[e].clone();
        let carried_info = carry
            .iter()
            .map(|&g| {
                let at = p.attachment(g, &pts[0]);
                // By the grasp's handle, not the attachment's shapes: an object read from a
                // URDF may have none.
                let obj = &p.cell.objects[p.object_of_grasp(g)];
                let mut v = DVector::zeros(7);
                space::set_pose_in(&mut v, 0, &at.offset);
                let mut arr = [0.0; 7];
                arr.copy_from_slice(v.as_slice());
                (obj.q_index, at.link, arr)
            })
            .collect();
        let waypoints: Vec<Vec<f64>> = pts.iter().map(|q| q.as_slice().to_vec()).collect();
        // The approach onto a handle and the motions that leave it (the grasp chain's edges
        // to and from the state with the gripper on the handle) keep their corners, so they
        // go as slowly as they did rest to rest: the executor servos them onto the handle
        // by camera, and the deburring's drill, brought into its hole in a third of the
        // time along a blended approach, lost sight of its tag and did not converge.
        let kind = |st: usize| graph.states[st].kind;
        let onto =
            |a: usize, b: usize| kind(a) == StateKind::Pregrasp && rank(graph, b) > rank(graph, a);
        let at_handle = kind(ed.from) == StateKind::Intersec
            || kind(ed.to) == StateKind::Intersec
            || onto(ed.from, ed.to)
            || onto(ed.to, ed.from);
        let delta = if at_handle { 0.0 } else { options.blend };
        let blends = p.blends(e, &pts, &waypoints, delta);
        let seg = Segment {
            edge: ed.name.clone(),
            from: graph.states[ed.from].name.clone(),
            to: graph.states[ed.to].name.clone(),
            waypoints,
            times: Vec::new(),
            fractions: Vec::new(),
            blends,
            knots: Vec::new(),
            carried: carried_info,
            flow: None,
        };
        segments.push(seg);
    }
    time_runs(&p.cell.model, &mut segments, &runs, &vmax, &amax);
    Plan {
        segments,
        q_names: p.cell.model.q_names().to_vec(),
        planning_time,
        optimization_time: opt_started.elapsed().as_secs_f64(),
        seed: options.seed,
    }
}

/// Time the segments run by run (`runs`: first and last segment of each), each run as one
/// path, time-optimally, at rest only at its ends and kept corners: where one segment
/// passes into the next inside a run the path goes straight on (see
/// [`Planner::pass_through`]) and the robot does not stop. A run that has no finite
/// timing is timed segment by segment, as [`Segment::retime`] does.
fn time_runs(
    model: &crate::model::Model,
    segments: &mut [Segment],
    runs: &[(usize, usize)],
    vmax: &[f64],
    amax: &[f64],
) {
    let coords: Vec<usize> = topp::robot_coords(model).map(|(_, k)| k).collect();
    let v: Vec<f64> = coords.iter().map(|&k| vmax[k]).collect();
    let a: Vec<f64> = coords.iter().map(|&k| amax[k]).collect();
    let mut t = 0.0;
    for &(first, last) in runs {
        let run = &mut segments[first..=last];
        let mut w: Vec<Vec<f64>> = run[0].waypoints.clone();
        let mut blends: Vec<f64> = Vec::new();
        // Index in `w` of each segment's last waypoint.
        let mut ends = Vec::with_capacity(run.len());
        for (i, seg) in run.iter_mut().enumerate() {
            let n = seg.waypoints.len();
            seg.blends.resize(n.saturating_sub(2), 0.0);
            if i > 0 {
                // The waypoint between two segments goes straight on: no arc.
                blends.push(0.0);
                w.extend_from_slice(&seg.waypoints[1..]);
            }
            blends.extend_from_slice(&seg.blends);
            ends.push(w.len() - 1);
        }
        let knots = if run.len() > 1 && w.len() >= 2 {
            let path = topp::Blended::new(model, &w, &blends);
            path.time_optimal(&v, &a).map(|k| (path, k))
        } else {
            None
        };
        match knots {
            Some((path, knots)) => {
                let total = knots.last().map_or(0.0, |k| k[1]);
                let mut s0 = 0.0;
                for (seg, &end) in run.iter_mut().zip(&ends) {
                    // Corner `j` of the run's path is at waypoint `j + 1`.
                    let s1 = if end + 1 == w.len() {
                        total
                    } else {
                        path.corner_s[end - 1]
                    };
                    seg.set_timing(model, t, topp::knots_between(&knots, s0, s1));
                    t = seg.end();
                    s0 = s1;
                }
            }
            None => {
                for seg in run.iter_mut() {
                    seg.retime(model, t, vmax, amax);
                    t = seg.end();
                }
            }
        }
    }
}

impl Planner<'_> {
    /// The runs of `raw` the robot passes through without stopping (first and last
    /// segment of each): segments that meet at a configuration of a free or grasped state
    /// both lie in, checked alike ([`Planner::joinable`]: a transit into a grasp's first
    /// step, a transfer into a release). Nothing happens there, so the robot need not
    /// stop; but the two segments' pieces meet at a corner, and a corner is passed only on
    /// an arc, which would belong to neither segment. So the segments' meeting point is
    /// moved back to the middle of the last piece before it (a point of a motion already
    /// checked, carried objects in their grippers): the path goes straight on through it,
    /// and the corner becomes the next segment's own, blended like its others. With
    /// `blend` 0 every corner stops anyway, and nothing is moved.
    fn pass_through(
        &mut self,
        raw: &mut [crate::plan::shorten::RawSegment],
        blend: f64,
    ) -> Vec<(usize, usize)> {
        let mut runs = Vec::new();
        let mut k = 0;
        while k < raw.len() {
            let mut j = k;
            while blend > 0.0 && j + 1 < raw.len() && self.joinable(raw[j].0, raw[j + 1].0) {
                let n = raw[j].1.len();
                let piece = [raw[j].1[n - 2].clone(), raw[j].1[n - 1].clone()];
                let len = self.robot_distance(&piece[0], &piece[1]);
                if len.is_nan() || len <= 0.0 {
                    break;
                }
                let (_, mid) = self.point_at(raw[j].0, &piece, &[0.0, len], 0.5 * len);
                raw[j].1[n - 1] = mid.clone();
                raw[j + 1].1.insert(0, mid);
                j += 1;
            }
            runs.push((k, j));
            k = j + 1;
        }
        runs
    }

    /// The blend of each interior waypoint of the segment `pts` (and its rows `w`) on
    /// `edge`: for a deviation `delta` from the corner, then half of it, down to an eighth,
    /// the first whose arc is free of collisions along `edge` (checked as
    /// [`Planner::motion`] checks the straight pieces, along chords); 0 — the corner kept,
    /// the path stopping there — if none is. Deterministic: no random draw.
    fn blends(
        &mut self,
        edge: usize,
        pts: &[DVector<f64>],
        w: &[Vec<f64>],
        delta: f64,
    ) -> Vec<f64> {
        let cell = self.cell;
        let carry = self.edge_carried[edge].clone();
        let mut out = Vec::new();
        for j in 1..w.len().saturating_sub(1) {
            let mut ell = match topp::turn(&cell.model, w, j) {
                Some((alpha, li, lo))
                    if (topp::STRAIGHT..=std::f64::consts::PI - topp::REVERSAL)
                        .contains(&alpha) =>
                {
                    topp::blend_for(delta, alpha).min(0.5 * li.min(lo))
                }
                _ => 0.0,
            };
            let mut kept = 0.0;
            for _ in 0..BLEND_TRIES {
                if ell.is_nan() || ell <= 0.0 {
                    break;
                }
                let c = topp::corner(&cell.model, w, j, ell);
                if self.arc_free(edge, &carry, pts, w, j, &c) {
                    kept = ell;
                    break;
                }
                // The deviation is proportional to the blend.
                ell *= 0.5;
            }
            out.push(kept);
        }
        out
    }

    /// Whether the arc of corner `c` at waypoint `j` is free of collisions along `edge`,
    /// checked along chords within [`CHORD_SAGITTA`] of it, carried objects held as at the
    /// segment's start.
    fn arc_free(
        &mut self,
        edge: usize,
        carry: &[Grasp],
        pts: &[DVector<f64>],
        w: &[Vec<f64>],
        j: usize,
        c: &Corner,
    ) -> bool {
        let Corner::Arc { r, alpha, .. } = *c else {
            return true;
        };
        let cell = self.cell;
        // A chord turning by Δθ is at most r (1 − cos(Δθ/2)) from its arc.
        let step = 2.0 * (1.0 - CHORD_SAGITTA / r).max(-1.0).acos();
        let m = ((alpha / step).ceil() as usize).clamp(2, 1024);
        let mut prev: Option<DVector<f64>> = None;
        for i in 0..=m {
            let mut q = pts[j].clone();
            let theta = alpha * i as f64 / m as f64;
            topp::arc_point(&cell.space, &cell.model, w, j, c, theta, q.as_mut_slice());
            self.carry_all(&mut q, carry, &pts[0]);
            if let Some(a) = &prev {
                if !self.motion_free(edge, a, &q) {
                    return false;
                }
            }
            prev = Some(q);
        }
        true
    }
}
