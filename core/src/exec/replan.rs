//! Handing back to the planner: when a segment does not converge, the robot is stopped
//! where it is, its cameras measure the base there (a [`relocalise`]), what is left of
//! the task is planned again from that state on the cell as measured, and the new plan
//! runs on the same robot, within a bounded number of retries.

use super::{
    compile, execute, relocalise, Backend, CustomTasks, ExecOptions, OnFailure, Relocalisation,
    Rules, RunReport, RunStatus, SegmentController,
};
use crate::cell::Cell;
use crate::graph::Graph;
use crate::plan::{Goal, Plan, Segment, SolveOptions};
use crate::record::Recorder;
use crate::vision::Sensors;
use nalgebra::DVector;

/// How a run plans again when a segment hands back.
#[derive(Clone, Copy)]
pub struct Replan<'a> {
    /// What the run's plan was made for: what is left of it is planned again.
    pub goal: &'a Goal,
    /// The rules that compile each new plan's controllers.
    pub rules: &'a Rules,
    /// How to plan (the timeout is cut to what is left of the run's deadline).
    pub solve: &'a SolveOptions,
    /// How long the robot is held still to relocalise before planning again (s).
    pub hold: f64,
    /// At most this many plans after the first.
    pub retries: usize,
}

/// One hand-back planned again.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Replanned {
    /// The segment that handed back (numbered in the joined run).
    pub segment: usize,
    /// Its edge.
    pub edge: String,
    /// Why it handed back.
    pub reason: String,
    /// When the robot stopped (s, on the backend's clock).
    pub time: f64,
    /// What the relocalisation there measured, `[dx, dy, dθ]` (m, m, rad): the base's
    /// error on top of the correction the cell already had.
    pub error: [f64; 3],
    /// The camera measurements it averaged.
    pub measurements: usize,
    /// Planning time (s).
    pub planning: f64,
    /// The new plan's segments.
    pub segments: usize,
}

/// Run `plan` as [`execute`] does, and when a segment hands back (does not converge),
/// relocalise where the robot stands, plan the rest of `replan.goal` from there on the
/// cell as measured, and run that, at most `replan.retries` times. The report joins the
/// runs: every segment run, numbered on from one plan to the next (the one that handed
/// back included); the grasps reached before each hand-back and those of the last plan;
/// each hand-back in [`RunReport::replanned`]. It ends as the last run does; a hand-back
/// that cannot be planned again (no retries left, no tag seen, no plan found) ends the
/// run handed back, saying why.
// Each input a separate concern the caller owns, as for `execute`.
#[allow(clippy::too_many_arguments)]
pub fn execute_replanning(
    cell: &Cell,
    graph: &Graph,
    plan: &Plan,
    controllers: &[SegmentController],
    sensors: &Sensors,
    backend: &mut dyn Backend,
    options: &ExecOptions,
    mut recorder: Option<&mut Recorder>,
    mut custom: Option<&mut CustomTasks<'_>>,
    replan: &Replan<'_>,
) -> crate::Result<RunReport> {
    crate::bounds::RELOCALISE_TIME.check("relocalisation time", replan.hold)?;
    let options = ExecOptions {
        on_failure: OnFailure::HandBack,
        ..options.clone()
    };
    let mut reading = DVector::zeros(cell.model.nq());
    let started = backend.read(&mut reading).ok();
    let mut own: Option<(Cell, Plan, Vec<SegmentController>)> = None;
    let mut goal = replan.goal.clone();
    let mut joined: Option<RunReport> = None;
    let mut replanned = Vec::new();
    let mut held = 0.0;
    loop {
        let (c, p, k) = match &own {
            Some((c, p, k)) => (c, p, &k[..]),
            None => (cell, plan, controllers),
        };
        let report = execute(
            c,
            graph,
            p,
            k,
            sensors,
            backend,
            &options,
            recorder.as_deref_mut(),
            custom.as_deref_mut(),
        )?;
        let offset = joined.as_ref().map_or(0, |j| j.segments.len());
        let RunStatus::HandedBack { segment, reason, q } = report.status.clone() else {
            join(&mut joined, report, offset, usize::MAX);
            break;
        };
        let edge = p.segments.get(segment).map(|s| s.edge.clone());
        let time = report.segments.last().map_or(0.0, |s| s.end);
        // The grasps reached before the segment that handed back; the rest are planned
        // again.
        let visited = report.grasps.iter().filter(|g| g.segment < segment).count();
        let q = DVector::from_vec(q);
        let again = if replanned.len() >= replan.retries {
            Err(format!(
                "{} retries made, the most allowed",
                replanned.len()
            ))
        } else {
            let failed = p.segments.get(segment);
            plan_again(
                c, graph, sensors, backend, &options, replan, &goal, failed, q, visited,
            )
        };
        let (measured, rest, new_plan, compiled, r, planning) = match again {
            Ok(x) => x,
            Err(why) => {
                let mut report = report;
                if let RunStatus::HandedBack { reason, .. } = &mut report.status {
                    reason.push_str(&format!("; not planned again: {why}"));
                }
                // Every grasp of the plan stays listed, those not reached as such.
                join(&mut joined, report, offset, usize::MAX);
                break;
            }
        };
        held += (replan.hold / backend.dt()).ceil() * backend.dt();
        join(&mut joined, report, offset, segment);
        replanned.push(Replanned {
            segment: offset + segment,
            edge: edge.unwrap_or_default(),
            reason,
            time,
            error: r.error,
            measurements: r.measurements,
            planning,
            segments: new_plan.segments.len(),
        });
        own = Some((measured, new_plan, compiled));
        goal = rest;
    }
    let mut report = joined.ok_or_else(|| crate::Error::Invalid("no run was made".into()))?;
    let summed = report.duration + held;
    report.duration = match (started, backend.read(&mut reading)) {
        (Some(a), Ok(b)) if b >= a => b - a,
        _ => summed,
    };
    report.replanned = replanned;
    Ok(report)
}

/// What a hand-back at `q` is planned again into: the cell as the relocalisation there
/// measured it, the rest of `goal` after `visited` grasps, its plan and controllers, the
/// relocalisation, and the planning time; or why it cannot be.
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn plan_again(
    cell: &Cell,
    graph: &Graph,
    sensors: &Sensors,
    backend: &mut dyn Backend,
    options: &ExecOptions,
    replan: &Replan<'_>,
    goal: &Goal,
    failed: Option<&Segment>,
    q: DVector<f64>,
    visited: usize,
) -> Result<
    (
        Cell,
        Goal,
        Plan,
        Vec<SegmentController>,
        Relocalisation,
        f64,
    ),
    String,
> {
    if let (Goal::Reach(_), Some(seg)) = (goal, failed) {
        // The planner starts with every object resting.
        let state = graph.state(&seg.from).map_err(|e| e.to_string())?;
        if let Some(g) = graph.states[state]
            .grasps()
            .iter()
            .find(|g| !graph.handles[g.handle].fixed)
        {
            return Err(format!(
                "the robot holds `{}` (state `{}`): a problem is planned again only from a state where every object rests",
                graph.handles[g.handle].object, seg.from
            ));
        }
    }
    let q = match back_off(cell, graph, backend, failed, &q, replan.solve)? {
        Some(q) => q,
        None => q,
    };
    let r = relocalise(cell, sensors, backend, &q, replan.hold).map_err(|e| e.to_string())?;
    let measured = cell.relocalised(&r.correction).map_err(|e| e.to_string())?;
    let mut solve = replan.solve.clone();
    if let Some(d) = options.deadline {
        let left = d.saturating_duration_since(std::time::Instant::now());
        if left.is_zero() {
            return Err("the run's time limit was reached".into());
        }
        solve.timeout = solve.timeout.min(left.as_secs_f64());
    }
    let rest = goal.rest(q, visited);
    let clock = std::time::Instant::now();
    let plan = rest
        .solve(&measured, &solve)
        .map_err(|f| format!("planning again failed: {}", f.reason))?;
    let planning = clock.elapsed().as_secs_f64();
    let compiled = compile(&measured, graph, &plan, replan.rules).map_err(|e| e.to_string())?;
    Ok((measured, rest, plan, compiled, r, planning))
}

/// Drive the robot from `q`, where a segment handed back, to that segment's start as
/// planned (before an approach: the pre-grasp, clear of the part, where the cameras see
/// it), straight in the joint space, timed as the planner times its motions, tracking the
/// line open loop on the readings; the reading there. `None` where the line collides in
/// the model (the robot then stays). A lost link or a rejected command is an error.
fn back_off(
    cell: &Cell,
    graph: &Graph,
    backend: &mut dyn Backend,
    failed: Option<&Segment>,
    q: &DVector<f64>,
    solve: &SolveOptions,
) -> Result<Option<DVector<f64>>, String> {
    let Some(failed) = failed else {
        return Ok(None);
    };
    let model = &cell.model;
    let to = Plan {
        segments: vec![failed.clone()],
        q_names: model.q_names().to_vec(),
        planning_time: 0.0,
        optimization_time: 0.0,
        seed: 0,
    }
    .at(cell, failed.start());
    let vmax: Vec<f64> = model
        .velocity_limits()
        .iter()
        .map(|v| v * solve.velocity_scale)
        .collect();
    let line = |from: &DVector<f64>| {
        let mut segment = Segment {
            waypoints: vec![from.iter().copied().collect(), to.iter().copied().collect()],
            times: Vec::new(),
            fractions: Vec::new(),
            blends: Vec::new(),
            knots: Vec::new(),
            ..failed.clone()
        };
        segment.retime(model, 0.0, &vmax, &vec![solve.acceleration; model.nv()]);
        Plan {
            segments: vec![segment],
            q_names: model.q_names().to_vec(),
            planning_time: 0.0,
            optimization_time: 0.0,
            seed: 0,
        }
    };
    let path = line(q);
    // Where the tool stopped against the part it may touch it in the model (the model has
    // the part where the base's error puts it): the line need be free past its first
    // quarter.
    let free = [0.0, 0.25].iter().any(|&s| {
        let from = cell.space.interpolate(q, &to, s);
        crate::plan::check_motions(cell, graph, &line(&from)).is_ok()
    });
    if !free {
        return Ok(None);
    }
    let mut actuated = vec![false; model.nv()];
    for r in &cell.robots {
        for &v in &r.v_indices {
            actuated[v] = true;
        }
    }
    let fail = |e: super::BackendError| format!("backing off: {e}");
    let dt = backend.dt();
    let end = path.duration();
    let mut reading = q.clone();
    let mut data = crate::model::Data::new(model);
    let mut reference = q.clone();
    let mut velocity = DVector::zeros(model.nv());
    // Past the line's end, a second to settle on its last point.
    let ticks = ((end + 1.0) / dt).ceil() as usize;
    let mut images = Vec::new();
    for k in 0..ticks {
        backend.read(&mut reading).map_err(fail)?;
        // Images taken on the way are of no use (the relocalisation takes its own).
        if let Some(c) = backend.cameras() {
            images.clear();
            c.observe(&mut images);
        }
        path.at_into(
            cell,
            &mut data,
            ((k + 1) as f64 * dt).min(end),
            &mut reference,
        );
        let d = cell.space.difference(&reading, &reference);
        for (i, v) in velocity.iter_mut().enumerate() {
            *v = if actuated[i] {
                (d[i] / dt).clamp(-vmax[i], vmax[i])
            } else {
                0.0
            };
        }
        let off = (0..d.len())
            .filter(|&i| actuated[i])
            .fold(0.0_f64, |m, i| m.max(d[i].abs()));
        if k as f64 * dt >= end && off < 1e-6 {
            break;
        }
        backend.command(&velocity).map_err(fail)?;
        backend.step().map_err(fail)?;
    }
    backend.stop();
    backend.read(&mut reading).map_err(fail)?;
    Ok(Some(reading))
}

/// Add `run` to `joined`, its segments numbered on from `offset`, keeping its grasps
/// before segment `upto` (the one that handed back: its grasps are planned again).
fn join(joined: &mut Option<RunReport>, mut run: RunReport, offset: usize, upto: usize) {
    for s in &mut run.segments {
        s.index += offset;
    }
    run.grasps.retain(|g| g.segment < upto);
    for g in &mut run.grasps {
        g.segment += offset;
    }
    match &mut run.status {
        RunStatus::Completed => {}
        RunStatus::Aborted { segment, .. } | RunStatus::HandedBack { segment, .. } => {
            *segment += offset
        }
    }
    let Some(j) = joined else {
        *joined = Some(run);
        return;
    };
    j.status = run.status;
    j.segments.extend(run.segments);
    j.duration += run.duration;
    j.ticks += run.ticks;
    j.sightings += run.sightings;
    if !run.final_q.is_empty() {
        j.final_q = run.final_q;
    }
    j.events.extend(run.events);
    j.grasps.extend(run.grasps);
}
