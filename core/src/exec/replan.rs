//! Handing back to the planner: when a segment does not converge, the robot is stopped,
//! backs off to where the segment started as planned, holds still there while its cameras
//! measure the base (a [`relocalise`]), what is left of the task is planned again from
//! that state on the cell as measured, and the new plan runs on the same robot, within a
//! bounded number of retries.

use super::{
    compile, execute_numbered, relocalise, Backend, CustomTasks, ExecOptions, OnFailure,
    Relocalisation, Rules, Run, RunReport, RunStatus, SegmentController,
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
    /// How to plan (the timeout is cut to what is left of the run's deadline); its
    /// `velocity_scale` and `acceleration` also time the way back.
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
    /// Whether it backed off to the segment's start (else it relocalised where it
    /// stopped: the way back was not free in the model).
    pub backed_off: bool,
    /// What the relocalisation measured, `[dx, dy, dθ]` (m, m, rad): the base's error on
    /// top of the correction the cell already had.
    pub error: [f64; 3],
    /// The camera measurements it averaged.
    pub measurements: usize,
    /// Planning time (s).
    pub planning: f64,
    /// The new plan's segments.
    pub segments: usize,
}

/// Run `plan` as [`super::execute`] does, and when a segment hands back (does not
/// converge), back off to its start, relocalise there, plan the rest of `replan.goal`
/// from there on the cell as measured, and run that, at most `replan.retries` times. The
/// report joins the runs: every segment run, numbered on from one plan to the next (the
/// one that handed back included), as the recording numbers them; the grasps reached
/// before each hand-back and those of the last plan; each hand-back in
/// [`RunReport::replanned`]. It ends as the last run does; a hand-back that cannot be
/// planned again (no retries left, no tag seen, no plan found, the way back failed) ends
/// the run handed back, saying why, every grasp of the last plan listed.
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
    // Time spent outside the runs (backing off, held still), for a backend whose clock
    // cannot be read at the end.
    let mut between = 0.0;
    loop {
        let (c, p, k) = match &own {
            Some((c, p, k)) => (c, p, &k[..]),
            None => (cell, plan, controllers),
        };
        let offset = joined.as_ref().map_or(0, |j| j.segments.len());
        let run = Run {
            cell: c,
            graph,
            plan: p,
            controllers: k,
            sensors,
            options: &options,
        };
        let report = execute_numbered(
            &run,
            backend,
            recorder.as_deref_mut(),
            custom.as_deref_mut(),
            offset,
        )?;
        let RunStatus::HandedBack { segment, reason, q } = report.status.clone() else {
            join(&mut joined, report, offset, usize::MAX);
            break;
        };
        let time = report.segments.last().map_or(0.0, |s| s.end);
        // The grasps reached before the segment that handed back; the rest are planned
        // again.
        let visited = report.grasps.iter().filter(|g| g.segment < segment).count();
        let failed = p.segments.get(segment);
        let q = DVector::from_vec(q);
        let mut again = Again {
            cell: c,
            graph,
            sensors,
            options: &options,
            replan,
            between: 0.0,
            reading: None,
        };
        let outcome = if replanned.len() >= replan.retries {
            Err(format!(
                "{} retries made, the most allowed",
                replanned.len()
            ))
        } else {
            again.plan(backend, &goal, failed, q, visited)
        };
        between += again.between;
        let mut report = report;
        let made = match outcome {
            Ok(made) => made,
            Err(why) => {
                if let RunStatus::HandedBack { reason, .. } = &mut report.status {
                    reason.push_str(&format!("; not planned again: {why}"));
                }
                if let Some(r) = again.reading {
                    report.final_q = r.iter().copied().collect();
                }
                // Every grasp of the plan stays listed, those not reached as such.
                join(&mut joined, report, offset, usize::MAX);
                break;
            }
        };
        join(&mut joined, report, offset, segment);
        replanned.push(Replanned {
            segment: offset + segment,
            edge: failed.map(|s| s.edge.clone()).unwrap_or_default(),
            reason,
            time,
            backed_off: made.backed_off,
            error: made.relocalisation.error,
            measurements: made.relocalisation.measurements,
            planning: made.planning,
            segments: made.plan.segments.len(),
        });
        own = Some((made.cell, made.plan, made.controllers));
        goal = made.goal;
    }
    let mut report = joined.ok_or_else(|| crate::Error::Invalid("no run was made".into()))?;
    let summed = report.duration + between;
    report.duration = match (started, backend.read(&mut reading)) {
        (Some(a), Ok(b)) if b >= a => b - a,
        _ => summed,
    };
    report.replanned = replanned;
    Ok(report)
}

/// A hand-back planned again: the cell as measured, the rest of the goal, its plan and
/// controllers.
struct Made {
    cell: Cell,
    goal: Goal,
    plan: Plan,
    controllers: Vec<SegmentController>,
    relocalisation: Relocalisation,
    planning: f64,
    backed_off: bool,
}

/// Planning again after a hand-back, and what it spent on the robot.
struct Again<'a> {
    cell: &'a Cell,
    graph: &'a Graph,
    sensors: &'a Sensors,
    options: &'a ExecOptions,
    replan: &'a Replan<'a>,
    /// Backend time spent backing off and held still (s).
    between: f64,
    /// The last reading, once the robot has moved after the hand-back.
    reading: Option<DVector<f64>>,
}

impl Again<'_> {
    /// Back off from `q`, where `failed` handed back, relocalise, and plan the rest of
    /// `goal` after `visited` grasps; or why not.
    fn plan(
        &mut self,
        backend: &mut dyn Backend,
        goal: &Goal,
        failed: Option<&Segment>,
        q: DVector<f64>,
        visited: usize,
    ) -> Result<Made, String> {
        let (cell, graph) = (self.cell, self.graph);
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
        let backed = self.back_off(backend, failed, &q)?;
        let backed_off = backed.is_some();
        let q = backed.unwrap_or(q);
        let r = relocalise(cell, self.sensors, backend, &q, self.replan.hold)
            .map_err(|e| e.to_string())?;
        self.between += (self.replan.hold / backend.dt()).ceil() * backend.dt();
        let measured = cell.relocalised(&r.correction).map_err(|e| e.to_string())?;
        let mut solve = self.replan.solve.clone();
        if let Some(d) = self.options.deadline {
            let left = d.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Err("the run's time limit was reached".into());
            }
            solve.timeout = solve.timeout.min(left.as_secs_f64());
        }
        let rest = goal
            .rest(&measured, q, visited)
            .map_err(|e| format!("the state it stopped in: {e}"))?;
        let clock = std::time::Instant::now();
        let plan = rest
            .solve(&measured, &solve)
            .map_err(|f| format!("planning again failed: {}", f.reason))?;
        let planning = clock.elapsed().as_secs_f64();
        let controllers =
            compile(&measured, graph, &plan, self.replan.rules).map_err(|e| e.to_string())?;
        Ok(Made {
            cell: measured,
            goal: rest,
            plan,
            controllers,
            relocalisation: r,
            planning,
            backed_off,
        })
    }

    /// Drive the robot from `q`, where `failed` handed back, to that segment's start as
    /// planned (before an approach: the pre-grasp, clear of the part, where the cameras
    /// see it), straight in the joint space, timed as the planner times its motions: the
    /// line's velocity fed forward, its position error fed back, every command within the
    /// speed limits, the readings watched as the executor watches them. The reading there;
    /// `None` where the line collides in the model as the segment's motions are checked
    /// (the robot then stays). A lost link, a stale reading or a robot that does not get
    /// there is an error.
    fn back_off(
        &mut self,
        backend: &mut dyn Backend,
        failed: Option<&Segment>,
        q: &DVector<f64>,
    ) -> Result<Option<DVector<f64>>, String> {
        let Some(failed) = failed else {
            return Ok(None);
        };
        let (cell, graph) = (self.cell, self.graph);
        let model = &cell.model;
        let to = one(cell, failed.clone()).at(cell, failed.start());
        let solve = self.replan.solve;
        let vmax: Vec<f64> = model
            .velocity_limits()
            .iter()
            .map(|v| v * solve.velocity_scale)
            .collect();
        let path = {
            let mut segment = Segment {
                waypoints: vec![q.iter().copied().collect(), to.iter().copied().collect()],
                times: Vec::new(),
                fractions: Vec::new(),
                blends: Vec::new(),
                knots: Vec::new(),
                ..failed.clone()
            };
            segment.retime(model, 0.0, &vmax, &vec![solve.acceleration; model.nv()]);
            one(cell, segment)
        };
        // Checked as the segment's own motions are: on an approach the tool may touch the
        // part it approaches (the model puts the part where the base's error does, so
        // where the servo stopped the tool may be in it), nothing else may collide.
        if crate::plan::check_motions(cell, graph, &path).is_err() {
            return Ok(None);
        }
        let actuated = cell.actuated();
        // A speed limit the model leaves open (a mobile base's) is held to the line's own.
        let end = path.duration();
        let fail = |e: super::BackendError| format!("backing off: {e}");
        let dt = backend.dt();
        let mut reading = q.clone();
        let mut data = crate::model::Data::new(model);
        let (mut now, mut next) = (q.clone(), q.clone());
        let mut velocity = DVector::zeros(model.nv());
        let span = cell.space.difference(q, &to);
        let cap: Vec<f64> = (0..model.nv())
            .map(|i| {
                let own = 2.0 * span[i].abs() / end.max(dt);
                if vmax[i].is_finite() {
                    vmax[i]
                } else {
                    own.max(1e-3)
                }
            })
            .collect();
        // The line's gain: a tenth of a second to halve an error, well below the period.
        let gain = (1.0 / (10.0 * dt)).min(10.0);
        let mut t0 = None;
        let ticks = ((end + 1.0) / dt).ceil() as usize;
        let mut images = Vec::new();
        for k in 0..ticks {
            let stamp = backend.read(&mut reading).map_err(fail)?;
            let t0 = *t0.get_or_insert(stamp);
            let late = t0 + k as f64 * dt - stamp;
            if late > self.options.watchdog {
                backend.stop();
                return Err(format!("backing off: the robot's state is {late:.3} s old"));
            }
            // Images taken on the way are of no use (the relocalisation takes its own).
            if let Some(c) = backend.cameras() {
                images.clear();
                c.observe(&mut images);
            }
            let t = k as f64 * dt;
            path.at_into(cell, &mut data, t.min(end), &mut now);
            path.at_into(cell, &mut data, (t + dt).min(end), &mut next);
            let feed = cell.space.difference(&now, &next);
            let error = cell.space.difference(&reading, &now);
            let mut off = 0.0_f64;
            for (i, v) in velocity.iter_mut().enumerate() {
                *v = if actuated[i] {
                    off = off.max(error[i].abs());
                    (feed[i] / dt + gain * error[i]).clamp(-cap[i], cap[i])
                } else {
                    0.0
                };
            }
            if t >= end && off < 1e-4 {
                break;
            }
            backend.command(&velocity).map_err(fail)?;
            backend.step().map_err(fail)?;
            self.between += dt;
        }
        backend.stop();
        backend.read(&mut reading).map_err(fail)?;
        self.reading = Some(reading.clone());
        let off = cell.space.difference(&reading, &to);
        let worst = (0..off.len())
            .filter(|&i| actuated[i])
            .fold(0.0_f64, |m, i| m.max(off[i].abs()));
        if worst > 1e-2 {
            return Err(format!(
                "backing off: the robot stopped {worst:.3} (rad or m) from the segment's start"
            ));
        }
        Ok(Some(reading))
    }
}

/// A plan of one segment on `cell`.
fn one(cell: &Cell, segment: Segment) -> Plan {
    Plan {
        segments: vec![segment],
        q_names: cell.model.q_names().to_vec(),
        planning_time: 0.0,
        optimization_time: 0.0,
        seed: 0,
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::exec::{GraspMoment, PlannedGrasp, SegmentResult};

    fn segment(index: usize, ended_by: &str) -> SegmentResult {
        SegmentResult {
            index,
            edge: format!("e{index}"),
            controller: String::new(),
            start: index as f64,
            end: index as f64 + 1.0,
            ended_by: ended_by.into(),
            errors: Vec::new(),
            grasp_error: None,
            grasp_moment: None,
            object_error: None,
            unseen: Vec::new(),
        }
    }

    fn report(segments: Vec<SegmentResult>, grasps: &[usize], status: RunStatus) -> RunReport {
        RunReport {
            status,
            segments,
            duration: 2.0,
            ticks: 10,
            sightings: 3,
            final_q: vec![1.0],
            events: vec![(0.5, "e".into())],
            grasps: grasps
                .iter()
                .map(|&s| PlannedGrasp {
                    segment: s,
                    edge: format!("e{s}"),
                    handle: format!("h{s}"),
                    moment: GraspMoment::Grasp,
                })
                .collect(),
            replanned: Vec::new(),
        }
    }

    /// Two runs joined: the first handed back at its segment 1 (its grasp at 1 planned
    /// again, the one at 0 kept); the second's segments and grasps numbered on from 2.
    #[test]
    fn runs_join_numbered_on() {
        let mut joined = None;
        let first = report(
            vec![segment(0, "converged"), segment(1, "not converged")],
            &[0, 1, 3],
            RunStatus::HandedBack {
                segment: 1,
                reason: "r".into(),
                q: vec![],
            },
        );
        join(&mut joined, first, 0, 1);
        let second = report(
            vec![segment(0, "time"), segment(1, "converged")],
            &[1],
            RunStatus::Aborted {
                segment: 1,
                reason: "a".into(),
            },
        );
        join(&mut joined, second, 2, usize::MAX);
        let j = joined.unwrap();
        let idx: Vec<usize> = j.segments.iter().map(|s| s.index).collect();
        assert_eq!(idx, [0, 1, 2, 3]);
        let g: Vec<usize> = j.grasps.iter().map(|g| g.segment).collect();
        assert_eq!(g, [0, 3]);
        assert_eq!(
            j.status,
            RunStatus::Aborted {
                segment: 3,
                reason: "a".into()
            }
        );
        assert_eq!((j.ticks, j.sightings, j.events.len()), (20, 6, 2));
        // The grasp at the joined segment 3 is the second run's segment 1, reached.
        let e = j.grasp_errors();
        assert_eq!(e.len(), 2);
        assert!(e[1].reached && e[1].segment == 3);
    }
}
