//! Problems and plans as script values (grippers, handles and contacts: `parts`; the
//! constraint graph: `graph`).

use super::cell::CellRef;
use super::graph::{build_graph, GraphBuilderRef, GraphRef};
use super::parts::{GripperRef, HandleRef};
use super::values::{Config, Pose};
use super::{number, script_error, whole, Fallible, Shared};
use crate::docs::Registry;
use rhai::{Array, Dynamic, Map};
use std::cell::RefCell;
use std::rc::Rc;
use strata_core::cell::Cell;
use strata_core::graph::Graph;
use strata_core::plan::{quality, tools, Plan, PlanFailure, Problem, Quality, SolveOptions, Tour};

/// A manipulation problem.
#[derive(Clone)]
pub struct ProblemRef {
    pub(crate) problem: Rc<Goal>,
    cell: Rc<Cell>,
    shared: Rc<RefCell<Shared>>,
}

/// A plan.
#[derive(Clone)]
pub struct PlanRef {
    pub(crate) plan: Rc<Plan>,
    pub(crate) cell: Rc<Cell>,
    pub(crate) shared: Rc<RefCell<Shared>>,
    /// The graph it was planned on, or for a plan loaded from a file the graph its edges
    /// were checked against (none when the cell has no graph and none was given).
    pub(crate) graph: Option<Rc<Graph>>,
}

pub use strata_core::plan::Goal;

impl ProblemRef {
    /// The reach problem and its cell (for embedding and tests), if it is one.
    pub fn reach(&self) -> Option<(&Problem, &Cell)> {
        match &*self.problem {
            Goal::Reach(p) => Some((p, &self.cell)),
            Goal::Tour(_) => None,
        }
    }

    /// The graph it is posed on.
    pub fn graph(&self) -> Rc<Graph> {
        Rc::new(self.problem.graph().clone())
    }

    /// The tour and its cell, if it is one.
    pub fn tour(&self) -> Option<(&Tour, &Cell)> {
        match &*self.problem {
            Goal::Tour(t) => Some((t, &self.cell)),
            Goal::Reach(_) => None,
        }
    }
}

impl PlanRef {
    /// The plan and its cell (for embedding and tests).
    pub fn parts(&self) -> (&Plan, &Cell) {
        (&self.plan, &self.cell)
    }
}

/// Add a declaration; one with the same name (e.g. from an SRDF) is replaced, so a
/// script can correct what a description file declares.
pub(crate) fn opt_num(m: &Map, key: &str, default: f64) -> Fallible<f64> {
    m.get(key).map_or(Ok(default), |v| number(v, key))
}

pub(crate) fn check_keys(m: &Map, what: &str, allowed: &[&str]) -> Fallible<()> {
    for k in m.keys() {
        if !allowed.contains(&k.as_str()) {
            return Err(script_error(format!(
                "unknown {what} option `{k}`: use {}",
                allowed.join(", ")
            )));
        }
    }
    Ok(())
}

fn tour(
    c: &CellRef,
    g: &GraphRef,
    start: &Config,
    visits: &Array,
    end: Option<&Config>,
) -> Fallible<ProblemRef> {
    start.fits(&g.cell)?;
    if let Some(e) = end {
        e.fits(&g.cell)?;
    }
    let graph = &g.graph;
    let mut states = Vec::new();
    for (k, v) in visits.iter().enumerate() {
        let state = if let Some(h) = v.read_lock::<HandleRef>() {
            graph
                .grasped_state(&h.name)
                .map_err(|e| script_error(format!("visit {k}: {e}")))?
        } else if let Ok(name) = v.clone().into_immutable_string() {
            graph
                .state(&name)
                .map_err(|e| script_error(format!("visit {k}: {e}")))?
        } else {
            return Err(script_error(format!(
                "visit {k}: expected a state name or a handle, got {}",
                v.type_name()
            )));
        };
        states.push(state);
    }
    let shared = c.0.borrow().shared.clone();
    let t = Tour::new(
        &g.cell,
        (**graph).clone(),
        start.q.clone(),
        states,
        end.map(|e| e.q.clone()),
    )
    .map_err(script_error)?;
    Ok(ProblemRef {
        problem: Rc::new(Goal::Tour(t)),
        cell: g.cell.clone(),
        shared,
    })
}

fn progress(iteration: usize, nodes: usize) {
    use std::io::Write;
    eprint!("\rplanning: iteration {iteration:>7}, {nodes:>6} nodes");
    let _ = std::io::stderr().flush();
}

/// `o` with its timeout cut to what is left of the run's time limit.
fn within_deadline(p: &ProblemRef, mut o: SolveOptions) -> Fallible<SolveOptions> {
    if let Some(left) = p.shared.borrow().remaining()? {
        o.timeout = o.timeout.min(left);
    }
    Ok(o)
}

pub(super) fn options(m: &Map) -> Fallible<SolveOptions> {
    check_keys(
        m,
        "solve",
        &[
            "seed",
            "timeout",
            "max_iterations",
            "optimize",
            "shortcuts",
            "acceleration",
            "velocity_scale",
            "blend",
        ],
    )?;
    use strata_core::bounds;
    let d = SolveOptions::default();
    let int = |key: &str, range: bounds::Range, default: u64| -> Fallible<u64> {
        m.get(key).map_or(Ok(default), |v| {
            whole(v, &format!("solve option `{key}`"), range)
        })
    };
    let float = |key: &str, range: bounds::Range, default: f64| -> Fallible<f64> {
        let what = format!("solve option `{key}`");
        let v = m
            .get(key)
            .map_or(Ok(default), |v| super::number_or_infinite(v, &what))?;
        range.check(&what, v).map_err(script_error)
    };
    let seed = int("seed", bounds::SEED, d.seed)?;
    let timeout = float("timeout", bounds::SOLVE_TIMEOUT, d.timeout)?;
    let optimize = match m.get("optimize") {
        Some(v) => v
            .as_bool()
            .map_err(|t| script_error(format!("optimize: expected true or false, got {t}")))?,
        None => d.optimize,
    };
    let progress_bar = std::io::IsTerminal::is_terminal(&std::io::stderr())
        && std::env::var_os("STRATA_NO_PROGRESS").is_none();
    let o = SolveOptions {
        seed,
        timeout,
        max_iterations: int(
            "max_iterations",
            bounds::SOLVE_ITERATIONS,
            d.max_iterations as u64,
        )? as usize,
        optimize,
        shortcut_attempts: int(
            "shortcuts",
            bounds::SOLVE_SHORTCUTS,
            d.shortcut_attempts as u64,
        )? as usize,
        acceleration: float("acceleration", bounds::SOLVE_ACCELERATION, d.acceleration)?,
        velocity_scale: float(
            "velocity_scale",
            bounds::SOLVE_VELOCITY_SCALE,
            d.velocity_scale,
        )?,
        blend: float("blend", bounds::SOLVE_BLEND, d.blend)?,
        progress: if progress_bar { Some(progress) } else { None },
    };
    o.validate().map_err(script_error)?;
    Ok(o)
}

/// Read and check a plan file; attach the graph it runs on: `graph`, or the cell's own
/// graph when its edges are those of the plan.
fn load_plan(c: &CellRef, file: &str, graph: Option<&GraphRef>) -> Fallible<PlanRef> {
    let shared = c.0.borrow().shared.clone();
    let path = shared.borrow().files.resolve(file).map_err(script_error)?;
    let text = strata_core::bounds::read_text(
        &path,
        strata_core::bounds::MAX_DESCRIPTION_BYTES,
        "a plan file",
    )
    .map_err(script_error)?;
    let at = |e: strata_core::Error| script_error(format!("{}: {e}", path.display()));
    let plan = Plan::from_json(&text).map_err(at)?;
    let cell = c.cell()?;
    plan.check(&cell).map_err(at)?;
    let graph = match graph {
        Some(g) => {
            plan.check_graph(&g.graph).map_err(at)?;
            Some(g.graph.clone())
        }
        // A cell that declares no gripper or handle has no graph: the plan can be sampled,
        // and executed with a graph given to `cell.execute`.
        None => match build_graph(c, &Map::new()) {
            Ok(g) => {
                plan.check_graph(&g.graph).map_err(|e| {
                    script_error(format!(
                        "{}: {e} (the cell's graph); for a plan made on a graph of your own, give it: `cell.load_plan(file, graph)`",
                        path.display()
                    ))
                })?;
                Some(g.graph)
            }
            Err(_) => None,
        },
    };
    Ok(PlanRef {
        plan: Rc::new(plan),
        cell,
        shared,
        graph,
    })
}

/// Solve once, or, in bench mode, over every bench seed (printing the statistics) and
/// return the plan of the script's own seed.
fn solve_checked(p: &ProblemRef, opts: &SolveOptions) -> Result<Plan, PlanFailure> {
    let seeds = p.shared.borrow().bench_seeds.clone();
    let run = |o: &SolveOptions| p.problem.solve(&p.cell, o);
    if let Some(seeds) = seeds {
        let tools = tools(&p.graph());
        let measure = |plan: &Plan| quality(&p.cell, plan, &tools);
        bench(&run, &measure, opts, &seeds);
    }
    let out = run(opts);
    if opts.progress.is_some() {
        eprintln!();
    }
    out
}

/// Planning time over seeds without and with path optimisation, and what the plans do:
/// per option the success rate, the time and the plan's duration, then the median, min and
/// max of each moved object's travel and tilt and of each tool's travel
/// ([`Quality`], measured by `measure`).
pub fn bench(
    solve: &dyn Fn(&SolveOptions) -> Result<Plan, PlanFailure>,
    measure: &dyn Fn(&Plan) -> Quality,
    opts: &SolveOptions,
    seeds: &[u64],
) {
    for optimize in [false, true] {
        let mut times = Vec::new();
        let mut qualities = Vec::new();
        for &seed in seeds {
            let o = SolveOptions {
                seed,
                optimize,
                progress: None,
                ..opts.clone()
            };
            let t = std::time::Instant::now();
            if let Ok(plan) = solve(&o) {
                times.push(t.elapsed().as_secs_f64());
                qualities.push(measure(&plan));
            }
        }
        let mut durations: Vec<f64> = qualities.iter().map(|q| q.duration).collect();
        println!(
            "bench {}: {}/{} solved; time median {:.3} s, min {:.3} s, max {:.3} s; plan duration median {:.2} s",
            if optimize { "plan + shortcut + timing" } else { "plan, no shortcut       " },
            times.len(),
            seeds.len(),
            median(&mut times),
            times.first().copied().unwrap_or(f64::NAN),
            times.last().copied().unwrap_or(f64::NAN),
            median(&mut durations)
        );
        if let Some(line) = quality_line(&qualities) {
            println!("      {line}");
        }
    }
}

/// The median of `v` (sorted in place), NaN when it is empty.
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else if v.len() % 2 == 1 {
        v[v.len() / 2]
    } else {
        (v[v.len() / 2 - 1] + v[v.len() / 2]) / 2.0
    }
}

/// `box travel 0.93 m (0.88–1.10), tilt 0.05 rad (…); ur5/gripper travel …; duration …`:
/// median (min–max) over the plans of each object that moved in one of them, each tool,
/// and the duration; none without plans.
fn quality_line(qs: &[Quality]) -> Option<String> {
    let first = qs.first()?;
    let stat = |mut v: Vec<f64>, unit: &str| {
        let m = median(&mut v);
        format!(
            "{m:.2} {unit} ({:.2}–{:.2})",
            v.first().copied().unwrap_or(f64::NAN),
            v.last().copied().unwrap_or(f64::NAN)
        )
    };
    let mut parts = Vec::new();
    for (i, o) in first.objects.iter().enumerate() {
        let travel: Vec<f64> = qs.iter().map(|q| q.objects[i].travel).collect();
        if travel.iter().all(|&d| d < 1e-6) {
            continue;
        }
        let tilt: Vec<f64> = qs.iter().map(|q| q.objects[i].max_tilt).collect();
        parts.push(format!(
            "{} travel {}, tilt {}",
            o.name,
            stat(travel, "m"),
            stat(tilt, "rad")
        ));
    }
    for (i, t) in first.tools.iter().enumerate() {
        let travel = qs.iter().map(|q| q.tools[i].travel).collect();
        parts.push(format!("{} travel {}", t.name, stat(travel, "m")));
    }
    parts.push(format!(
        "duration {}",
        stat(qs.iter().map(|q| q.duration).collect(), "s")
    ));
    Some(parts.join("; "))
}

pub(super) fn register(reg: &mut Registry<'_>) {
    reg.engine()
        .register_type_with_name::<GripperRef>("Gripper")
        .register_type_with_name::<HandleRef>("Handle")
        .register_type_with_name::<GraphRef>("Graph")
        .register_type_with_name::<GraphBuilderRef>("GraphBuilder")
        .register_type_with_name::<ProblemRef>("Problem")
        .register_type_with_name::<PlanRef>("Plan");
    super::parts::register(reg);
    super::graph::register(reg);
    reg.section("Manipulation: problems and plans");
    reg.doc(
        "cell.problem(graph: Graph, start: Config, goal: Config) -> Problem",
        "A problem: from start to goal (every object resting on a contact surface in both).",
    )
    .register_fn(
        "problem",
        |c: &mut CellRef, g: GraphRef, start: Config, goal: Config| -> Fallible<ProblemRef> {
            let shared = c.0.borrow().shared.clone();
            start.fits(&g.cell)?;
            goal.fits(&g.cell)?;
            let problem =
                Problem::new(&g.cell, (*g.graph).clone(), start.q.clone(), goal.q.clone())
                    .map_err(script_error)?;
            Ok(ProblemRef {
                problem: Rc::new(Goal::Reach(problem)),
                cell: g.cell.clone(),
                shared,
            })
        },
    );
    reg.doc(
        "cell.problem(graph: Graph, start: Config, goal: Config, goal_state: string) -> Problem",
        "A problem whose goal lies in a grasped state (each gripper holding its own object): the robots as in `goal`, every object the state holds put in its gripper as the grasp says, the others resting as in `goal`.",
    )
    .register_fn(
        "problem",
        |c: &mut CellRef,
         g: GraphRef,
         start: Config,
         goal: Config,
         goal_state: &str|
         -> Fallible<ProblemRef> {
            let shared = c.0.borrow().shared.clone();
            start.fits(&g.cell)?;
            goal.fits(&g.cell)?;
            let problem = Problem::in_state(
                &g.cell,
                (*g.graph).clone(),
                start.q.clone(),
                goal.q.clone(),
                goal_state,
            )
            .map_err(script_error)?;
            Ok(ProblemRef {
                problem: Rc::new(Goal::Reach(problem)),
                cell: g.cell.clone(),
                shared,
            })
        },
    );
    reg.doc(
        "cell.problem(graph: Graph, start: Config, visits: array) -> Problem",
        "A tour: from start, reach each state of `visits` in order (state names, or handles on the environment), going in and out along each handle's approach; ends at the last pre-grasp.",
    )
    .register_fn(
        "problem",
        |c: &mut CellRef, g: GraphRef, start: Config, visits: Array| -> Fallible<ProblemRef> {
            tour(c, &g, &start, &visits, None)
        },
    );
    reg.doc(
        "cell.problem(graph: Graph, start: Config, visits: array, end: Config) -> Problem",
        "A tour that ends at `end`.",
    )
    .register_fn(
        "problem",
        |c: &mut CellRef,
         g: GraphRef,
         start: Config,
         visits: Array,
         end: Config|
         -> Fallible<ProblemRef> { tour(c, &g, &start, &visits, Some(&end)) },
    );
    reg.doc("problem.relocalised(r: Relocalisation) -> Problem", "The same problem on the cell as the relocalisation measured it: the mobile base's odometry frame corrected, the same start and goals (configurations: an object a gripper holds in them stays where the configuration puts it, not where the corrected gripper is). A plan solved from it goes where the parts really are; `cell.execute` runs it on a simulator of the world as it was.")
        .register_fn("relocalised", |p: &mut ProblemRef, r: super::exec::RelocalisationRef| -> Fallible<ProblemRef> {
            let relative = r.0.correction * p.cell.localisation.inverse();
            let cell = p.cell.relocalised(&relative).map_err(script_error)?;
            Ok(ProblemRef { problem: p.problem.clone(), cell: Rc::new(cell), shared: p.shared.clone() })
        });
    reg.doc("problem.solve(options: map) -> Plan", "Plan: options `seed`, `timeout` (s, (0, 86400]), `max_iterations` ([1, 1e8]), `optimize` (shorten the path: random and partial shortcuts, pruning; default true), `shortcuts` (random shortcuts per round, [0, 1e6]), `acceleration` (limit of every joint, rad/s² or m/s², [0.001, 1000], default 3), `velocity_scale` (fraction of the URDF velocity limits, [0.001, 1], default 1), `blend` (largest deviation of a corner's arc from the corner, rad or m in joint space, [0, 1], default 0.1; 0 stops at every waypoint). Each segment is timed time-optimally along its path, its corners blended by arcs checked for collisions (halved, then kept, where they collide): it stops only at its ends and kept corners. Fails with a report per edge.")
        .register_fn("solve", |p: &mut ProblemRef, m: Map| -> Fallible<PlanRef> {
            let o = within_deadline(p, options(&m)?)?;
            let plan = solve_checked(p, &o).map_err(script_error)?;
            Ok(PlanRef { plan: Rc::new(plan), cell: p.cell.clone(), shared: p.shared.clone(), graph: Some(p.graph()) })
        });
    reg.doc("problem.try_solve(options: map) -> map", "Plan without failing: `#{solved, plan, report, edges, states, grasps}` where `edges` holds each edge's statistics, `states` each state's nodes `#{state, start, goal}` (of the start and the goal tree) and `grasps`, per grasp out of `free` that never held its object, `#{gripper, handle, edge, why}`: the first edge of its chain that never succeeded and why (never tried: its approach comes through the surface the object rests on; or its target's most frequent failure).")
        .register_fn("try_solve", |p: &mut ProblemRef, m: Map| -> Fallible<Map> {
            let o = within_deadline(p, options(&m)?)?;
            let mut out = Map::new();
            match solve_checked(p, &o) {
                Ok(plan) => {
                    out.insert("solved".into(), true.into());
                    out.insert("plan".into(), Dynamic::from(PlanRef { plan: Rc::new(plan), cell: p.cell.clone(), shared: p.shared.clone(), graph: Some(p.graph()) }));
                    out.insert("report".into(), "".into());
                    out.insert("edges".into(), Dynamic::from_array(Array::new()));
                    out.insert("states".into(), Dynamic::from_array(Array::new()));
                    out.insert("grasps".into(), Dynamic::from_array(Array::new()));
                }
                Err(f) => {
                    out.insert("solved".into(), false.into());
                    out.insert("plan".into(), Dynamic::UNIT);
                    out.insert("report".into(), f.to_string().into());
                    // Every field of the statistics, as the engine names them.
                    let edges = f
                        .edges
                        .iter()
                        .map(rhai::serde::to_dynamic)
                        .collect::<Result<Array, _>>()?;
                    out.insert("edges".into(), Dynamic::from_array(edges));
                    let states = f
                        .states
                        .iter()
                        .map(|s| {
                            let mut m = Map::new();
                            m.insert("state".into(), s.state.clone().into());
                            m.insert("start".into(), (s.nodes[0] as i64).into());
                            m.insert("goal".into(), (s.nodes[1] as i64).into());
                            Dynamic::from_map(m)
                        })
                        .collect();
                    out.insert("states".into(), Dynamic::from_array(states));
                    let grasps = f
                        .details
                        .grasps
                        .iter()
                        .map(|g| {
                            let mut m = Map::new();
                            m.insert("gripper".into(), g.gripper.clone().into());
                            m.insert("handle".into(), g.handle.clone().into());
                            m.insert("edge".into(), g.edge.clone().into());
                            m.insert("why".into(), g.why.to_string().into());
                            Dynamic::from_map(m)
                        })
                        .collect();
                    out.insert("grasps".into(), Dynamic::from_array(grasps));
                }
            }
            Ok(out)
        });
    reg.doc(
        "plan.segments: array",
        "The segments as maps `#{edge, from, to, start, end, start_speed, end_speed}` (times in s; the path speeds at the segment's ends, 0 where it starts or ends at rest, in the norm of the robots' coordinates per s); a gait's segments (`hand.plan`) also have `flow`: #{ field, stratum (the contacts down), time (its signed input) }.",
    )
    .register_get("segments", |p: &mut PlanRef| {
        p.plan
            .segments
            .iter()
            .map(|s| {
                let mut m = Map::new();
                m.insert("edge".into(), s.edge.clone().into());
                m.insert("from".into(), s.from.clone().into());
                m.insert("to".into(), s.to.clone().into());
                m.insert("start".into(), s.start().into());
                m.insert("end".into(), s.end().into());
                m.insert("start_speed".into(), s.start_speed().into());
                m.insert("end_speed".into(), s.end_speed().into());
                if let Some(f) = &s.flow {
                    let mut flow = Map::new();
                    flow.insert("field".into(), f.field.clone().into());
                    let stratum: Array = f.stratum.iter().map(|c| c.clone().into()).collect();
                    flow.insert("stratum".into(), stratum.into());
                    flow.insert("time".into(), f.time.into());
                    m.insert("flow".into(), flow.into());
                }
                Dynamic::from_map(m)
            })
            .collect::<Array>()
    });
    reg.doc(
        "plan.duration: float",
        "Total duration of the timed plan (s).",
    )
    .register_get("duration", |p: &mut PlanRef| p.plan.duration());
    reg.doc("plan.planning_time: float", "Time the RRT took (s).")
        .register_get("planning_time", |p: &mut PlanRef| p.plan.planning_time);
    reg.doc(
        "plan.optimization_time: float",
        "Time spent shortening and timing the path after the search (s).",
    )
    .register_get("optimization_time", |p: &mut PlanRef| {
        p.plan.optimization_time
    });
    reg.doc(
        "plan.at(t: number) -> Config",
        "The whole cell at time t: robots on their profile, carried objects with their grippers.",
    )
    .register_fn("at", |p: &mut PlanRef, t: Dynamic| -> Fallible<Config> {
        let t = number(&t, "t")?;
        Ok(Config {
            q: p.plan.at(&p.cell, t),
            names: Rc::new(p.cell.model.q_names().to_vec()),
        })
    });
    reg.doc(
        "plan.to_json() -> string",
        "The plan as JSON, to execute later or elsewhere.",
    )
    .register_fn("to_json", |p: &mut PlanRef| p.plan.to_json());
    reg.doc(
        "cell.load_plan(file: string) -> Plan",
        "Read a plan saved with `plan.save`, for a cell with the same coordinates: times, fractions, poses and joint limits are checked, and its edges against the cell's graph (`cell.graph()`), so that `cell.execute` runs it.",
    )
    .register_fn(
        "load_plan",
        |c: &mut CellRef, file: &str| -> Fallible<PlanRef> { load_plan(c, file, None) },
    );
    reg.doc(
        "cell.load_plan(file: string, graph: Graph) -> Plan",
        "The same, for a plan made on a graph of your own (options of `cell.graph`, or built by hand): its edges are checked against `graph`, which `cell.execute` then uses.",
    )
    .register_fn(
        "load_plan",
        |c: &mut CellRef, file: &str, g: GraphRef| -> Fallible<PlanRef> {
            load_plan(c, file, Some(&g))
        },
    );
    reg.doc(
        "plan.save(file: string)",
        "Write the plan as JSON to a file in the script's folder (or a --path folder).",
    )
    .register_fn("save", |p: &mut PlanRef, file: &str| -> Fallible<()> {
        let path = p
            .shared
            .borrow()
            .files
            .writable(file)
            .map_err(script_error)?;
        strata_core::fs::write_replacing(&path, p.plan.to_json().as_bytes())
            .map_err(|e| script_error(format!("{}: cannot write: {e}", path.display())))
    });
    reg.doc(
        "plan.quality() -> map",
        "What the plan does, from `plan.at` sampled 2001 times: `#{duration, joint_length, tools, objects}`: the duration (s), the path's length in the robots' coordinates (exact), per gripper of its graph its frame's travel (m) (`tools[\"ur5/gripper\"]`), per object `#{travel, max_tilt, max_height}`: its travel (m), the largest angle of its z axis from its z axis at the start (rad) and the highest its origin went (m, world z).",
    )
    .register_fn("quality", |p: &mut PlanRef| quality_map(&plan_quality(p)));
    reg.doc(
        "to_string(plan: Plan) -> string",
        "A summary: segments, duration, planning time, and each carried object's travel and tilt and each gripper's travel (see `plan.quality()`).",
    )
    .register_fn("to_string", |p: &mut PlanRef| {
        let q = plan_quality(p);
        format!(
            "Plan: {} segments, {:.2} s long, planned in {:.3} s{}",
            p.plan.segments.len(),
            p.plan.duration(),
            p.plan.planning_time,
            quality_summary(&q)
        )
    });
}

pub(super) fn pose_goal(c: &CellRef, g: &GripperRef, pose: &Pose, m: &Map) -> Fallible<Config> {
    use strata_core::bounds;
    check_keys(m, "goal", &["near", "seed", "attempts"])?;
    let mut options = strata_core::plan::PoseGoalOptions::default();
    if let Some(v) = m.get("seed") {
        options.seed = super::whole(v, "goal: seed", bounds::SEED)?;
    }
    if let Some(v) = m.get("attempts") {
        options.attempts =
            super::whole(v, "goal: attempts", bounds::Range::closed(1.0, 1e4, ""))? as usize;
    }
    c.query(|cell, _, names| {
        let near = match m.get("near") {
            None => cell.default_q.clone(),
            Some(v) => {
                let q = v.read_lock::<Config>().ok_or_else(|| {
                    script_error(format!(
                        "goal: `near` must be a Config, got {}",
                        v.type_name()
                    ))
                })?;
                q.fits(cell)?;
                q.q.clone()
            }
        };
        let spec = cell
            .gripper(&g.name)
            .map_err(|_| script_error(format!("gripper `{}` is not in this cell", g.name)))?;
        let anchor = strata_core::model::Anchor {
            link: spec.link,
            offset: spec.frame,
        };
        let q = strata_core::plan::pose_goal(cell, &anchor, &pose.0, &near, &options)
            .map_err(script_error)?;
        Ok(Config {
            q,
            names: names.clone(),
        })
    })
}

/// The quality measures of a plan, its graph's grippers as the tools.
fn plan_quality(p: &PlanRef) -> Quality {
    let tools = p.graph.as_deref().map(tools).unwrap_or_default();
    quality(&p.cell, &p.plan, &tools)
}

/// `plan.quality()`'s map.
fn quality_map(q: &Quality) -> Map {
    let mut m = Map::new();
    m.insert("duration".into(), q.duration.into());
    m.insert("joint_length".into(), q.joint_length.into());
    let mut tools = Map::new();
    for t in &q.tools {
        tools.insert(t.name.as_str().into(), t.travel.into());
    }
    m.insert("tools".into(), Dynamic::from_map(tools));
    let mut objects = Map::new();
    for o in &q.objects {
        let mut om = Map::new();
        om.insert("travel".into(), o.travel.into());
        om.insert("max_tilt".into(), o.max_tilt.into());
        om.insert("max_height".into(), o.max_height.into());
        objects.insert(o.name.as_str().into(), Dynamic::from_map(om));
    }
    m.insert("objects".into(), Dynamic::from_map(objects));
    m
}

/// `; box travels 0.91 m (tilts 2°, up to 0.31 m); ur5/gripper 1.20 m; joint path 5.1`:
/// objects that moved, then tools.
fn quality_summary(q: &Quality) -> String {
    let mut out = String::new();
    for o in q.objects.iter().filter(|o| o.travel > 1e-6) {
        out += &format!(
            "; {} travels {:.2} m (tilts {:.0}°, up to {:.2} m)",
            o.name,
            o.travel,
            o.max_tilt.to_degrees(),
            o.max_height
        );
    }
    for t in &q.tools {
        out += &format!("; {} {:.2} m", t.name, t.travel);
    }
    out += &format!("; joint path {:.2}", q.joint_length);
    out
}
