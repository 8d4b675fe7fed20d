//! Segment controllers compiled from a plan by rules (Mirabel et al., "Performing manufacturing tasks with a
//! mobile manipulator", §III-B; the book's "Segment controllers and execution").
//!
//! The default rule: level 1 the system task (the planned base trajectory of a mobile
//! manipulator), level 2 the relative pose of the gripper in the handle on the edges
//! between pre-grasp and grasp, and of the object on its surface on the edges between
//! grasp-while-placed and pre-place, both measured by cameras; last level the posture
//! along the planned trajectory. Scripts override it per edge or per state.

use crate::cell::Cell;
use crate::control::task::{Measure, Task, TaskKind};
use crate::graph::Grasp;
use crate::graph::{placement, resting, Graph, StateKind};
use crate::model::Anchor;
use crate::plan::Plan;
use crate::{Error, Result};
use nalgebra::DVector;

/// The controller of one plan segment: its levels, highest priority first; the tasks of
/// one level are stacked into one.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentController {
    /// The segment's index in the plan.
    pub segment: usize,
    /// Its edge.
    pub edge: String,
    /// The states the edge goes from and to, by index in the graph the controller was
    /// compiled on: the executor's gripper events and grasp errors read them, resolved
    /// once here.
    pub states: (usize, usize),
    /// Levels of tasks.
    pub levels: Vec<Vec<Task>>,
    /// Whether the segment ends only once its camera-measured tasks have converged: on
    /// edges that make contact (the approach into a grasp, the descent onto a surface);
    /// the others end on time.
    pub converge: bool,
}

impl SegmentController {
    /// The levels' names, e.g. `[["base"], ["gripper-rel-object"], ["posture"]]` as
    /// `"base | gripper-rel-object | posture"`.
    pub fn describe(&self) -> String {
        self.levels
            .iter()
            .map(|l| {
                l.iter()
                    .map(|t| t.name.as_str())
                    .collect::<Vec<_>>()
                    .join(" + ")
            })
            .collect::<Vec<_>>()
            .join(" | ")
    }
}

/// The tasks the rules build themselves, by the names overrides use (each on a priority
/// level of its own): a task given to the rules may not take one of them, or the built-in
/// task would be the one used.
pub const BUILT_IN_TASKS: [&str; 5] = [
    "joint-limits",
    "base",
    "gripper-rel-object",
    "object-rel-surface",
    "posture",
];

/// Gains and choices of the default rule.
#[derive(Debug, Clone, PartialEq)]
pub struct Rules {
    /// Gain of the system (base) task (1/s).
    pub system_gain: f64,
    /// Gain of the camera-measured relative-pose tasks (1/s); keep it well below the
    /// camera rate (Mirabel et al. use a small one because of the slow visual loop).
    pub servo_gain: f64,
    /// Gain of the posture task (1/s).
    pub posture_gain: f64,
    /// Use the relative-pose level at all (false: open loop, posture only).
    pub servo: bool,
    /// Rate at which the `joint-limits` level lets a joint close on its limit (1/s).
    pub limits_gain: f64,
    /// Put the `joint-limits` inequality level first in every default controller.
    pub joint_limits: bool,
    /// Whole-body servoing (the default): on a servoed segment, the camera-measured task
    /// ranks above the `base` task, so the base moves when the arm alone cannot absorb the
    /// error (a base localised centimetres off drives the arm into its limits); elsewhere
    /// the base follows its plan first. Off, the base holds its plan everywhere.
    pub whole_body: bool,
    /// Measure the relative-pose tasks in camera space (view-parameter cameras and cues,
    /// nothing calibrated) instead of by the pinhole cameras' tags.
    pub camera_space: bool,
    /// Per edge or state name: the controller's levels by name, highest first (`base`,
    /// `gripper-rel-object`, `object-rel-surface`, `posture`).
    pub overrides: Vec<(String, Vec<String>)>,
    /// User-defined tasks usable in overrides by name: `(name, dimension, gain)`; the
    /// k-th is evaluated by the run's callback as task k.
    pub custom: Vec<(String, usize, f64)>,
    /// Tasks of the built-in kinds usable in overrides by name.
    pub named: Vec<Task>,
}

impl Default for Rules {
    fn default() -> Self {
        Rules {
            system_gain: 10.0,
            servo_gain: 4.0,
            posture_gain: 10.0,
            servo: true,
            limits_gain: 5.0,
            whole_body: true,
            joint_limits: false,
            camera_space: false,
            overrides: Vec::new(),
            custom: Vec::new(),
            named: Vec::new(),
        }
    }
}

/// The edge-specific task of the default rule on an edge from `from` to `to`.
enum Level2 {
    GripperRelObject,
    ObjectRelSurface,
    None,
}

fn level2(from: StateKind, to: StateKind) -> Level2 {
    use StateKind::*;
    match (from, to) {
        (Pregrasp, Intersec) | (Intersec, Pregrasp) => Level2::GripperRelObject,
        // A fixed handle's approach, or a handover's (the object held by another gripper):
        // the only chains with no placement waypoint.
        (Pregrasp, Grasped) | (Grasped, Pregrasp) => Level2::GripperRelObject,
        (Intersec, Preplace) | (Preplace, Intersec) => Level2::ObjectRelSurface,
        _ => Level2::None,
    }
}

/// Coordinates as `(q index, v index)` pairs.
type Coords = Vec<(usize, usize)>;

/// Robot coordinates as posture pairs: the base's and the others'.
fn posture_coords(cell: &Cell) -> (Coords, Coords) {
    let (mut base, mut rest) = (Vec::new(), Vec::new());
    for r in &cell.robots {
        for (k, (&q, &v)) in r.q_indices.iter().zip(&r.v_indices).enumerate() {
            if r.mobile && k < 3 {
                base.push((q, v));
            } else {
                rest.push((q, v));
            }
        }
    }
    (base, rest)
}

impl Rules {
    /// Fails if a task given to the rules has the name of a built-in task
    /// ([`BUILT_IN_TASKS`]) or of another task given to them.
    pub fn validate(&self) -> Result<()> {
        let names = self
            .custom
            .iter()
            .map(|(n, _, _)| n.as_str())
            .chain(self.named.iter().map(|t| t.name.as_str()));
        let mut seen: Vec<&str> = Vec::new();
        for name in names {
            if BUILT_IN_TASKS.contains(&name) {
                return Err(Error::Invalid(format!(
                    "task `{name}`: the name is a built-in task's ({})",
                    BUILT_IN_TASKS.join(", ")
                )));
            }
            if seen.contains(&name) {
                return Err(Error::Duplicate {
                    kind: "task",
                    name: name.to_string(),
                });
            }
            seen.push(name);
        }
        Ok(())
    }
}

/// Compile one controller per segment of `plan` with `rules`; fails if the rules do not
/// validate ([`Rules::validate`]).
pub fn compile(
    cell: &Cell,
    graph: &Graph,
    plan: &Plan,
    rules: &Rules,
) -> Result<Vec<SegmentController>> {
    rules.validate()?;
    let (base, rest) = posture_coords(cell);
    let mut data = crate::model::Data::new(&cell.model);
    let mut out = Vec::new();
    let servo_measure = if rules.camera_space {
        Measure::CameraSpace
    } else {
        Measure::Camera
    };
    for (k, seg) in plan.segments.iter().enumerate() {
        let e = graph
            .edge(&seg.edge)
            .map_err(|e| Error::PlanMismatch(format!("segment {k}: {e}")))?;
        let edge = &graph.edges[e];
        let (from, to) = (&graph.states[edge.from], &graph.states[edge.to]);
        let grasp = to.grasp.or(from.grasp);
        let names: Vec<String> = match rules
            .overrides
            .iter()
            .find(|(name, _)| *name == seg.edge || *name == seg.to || *name == seg.from)
        {
            Some((_, levels)) => levels.clone(),
            None => {
                let mut n = Vec::new();
                if rules.joint_limits {
                    n.push("joint-limits".to_string());
                }
                let servoed = match (rules.servo, level2(from.kind, to.kind)) {
                    (true, Level2::GripperRelObject) => Some("gripper-rel-object"),
                    (true, Level2::ObjectRelSurface) => Some("object-rel-surface"),
                    _ => None,
                };
                let base_first = !(rules.whole_body && servoed.is_some());
                if !base.is_empty() && base_first {
                    n.push("base".to_string());
                }
                if let Some(s) = servoed {
                    n.push(s.into());
                }
                if !base.is_empty() && !base_first {
                    n.push("base".to_string());
                }
                n.push("posture".into());
                n
            }
        };
        let mut levels = Vec::new();
        for name in &names {
            let bad = |why: &str| {
                Error::Invalid(format!("segment {k} `{}`: task `{name}`: {why}", seg.edge))
            };
            let task = match name.as_str() {
                "base" if !base.is_empty() => Task {
                    name: "base".into(),
                    kind: TaskKind::Posture(base.clone()),
                    gain: rules.system_gain,
                    measure: Measure::Model,
                },
                "base" => return Err(bad("the cell has no mobile base")),
                "joint-limits" => Task {
                    name: "joint-limits".into(),
                    kind: TaskKind::JointLimits(
                        base.iter()
                            .chain(&rest)
                            .copied()
                            .filter(|&(qi, _)| {
                                cell.model.lower_limits()[qi].is_finite()
                                    && cell.model.upper_limits()[qi].is_finite()
                            })
                            .collect(),
                    ),
                    gain: rules.limits_gain,
                    measure: Measure::Model,
                },
                "posture" => Task {
                    name: "posture".into(),
                    // Without a base level the base follows the plan with the rest.
                    kind: TaskKind::Posture(if names.iter().any(|n| n == "base") {
                        rest.clone()
                    } else {
                        base.iter().chain(&rest).copied().collect()
                    }),
                    gain: rules.posture_gain,
                    measure: Measure::Model,
                },
                "gripper-rel-object" => {
                    let Grasp {
                        gripper: gi,
                        handle: hi,
                    } = grasp.ok_or_else(|| bad("the edge concerns no grasp"))?;
                    let c = graph.grasp_constraint(Grasp::new(gi, hi), false);
                    Task {
                        name: name.clone(),
                        kind: TaskKind::Relative {
                            a: c.a,
                            b: c.b,
                            measured: None,
                        },
                        gain: rules.servo_gain,
                        measure: servo_measure,
                    }
                }
                "object-rel-surface" => {
                    let Grasp { handle: hi, .. } =
                        grasp.ok_or_else(|| bad("the edge concerns no grasp"))?;
                    let h = &graph.handles[hi];
                    if h.fixed {
                        return Err(bad("the handle is on the environment"));
                    }
                    // The surface it rests on at the segment's grasp-while-placed end.
                    let placed = if from.kind == StateKind::Intersec {
                        &seg.waypoints[0]
                    } else {
                        seg.waypoints.last().ok_or_else(|| bad("no waypoints"))?
                    };
                    let q = DVector::from_column_slice(placed);
                    let r = resting(&cell.model, graph, &mut data, &q, &h.object)
                        .map_err(|e| bad(&e.to_string()))?;
                    let link = cell.object(&h.object)?.link;
                    let c = placement(
                        &graph.env_surfaces[r.env],
                        &graph.object_surfaces[r.face],
                        Anchor {
                            link,
                            offset: nalgebra::Isometry3::identity(),
                        },
                        0.0,
                    );
                    // Held: the gripper moves the face as the plan holds it; the camera
                    // sees the object itself.
                    let oq = cell.object(&h.object)?.q_index;
                    let (b, measured) = match seg.carried.iter().find(|c| c.0 == oq) {
                        Some(&(_, glink, pose)) => {
                            let held = nalgebra::Isometry3::from_parts(
                                nalgebra::Translation3::new(pose[0], pose[1], pose[2]),
                                nalgebra::UnitQuaternion::from_quaternion(
                                    nalgebra::Quaternion::new(pose[6], pose[3], pose[4], pose[5]),
                                ),
                            );
                            (
                                Anchor {
                                    link: glink,
                                    offset: held * c.b.offset,
                                },
                                Some(c.b),
                            )
                        }
                        None => (c.b, None),
                    };
                    Task {
                        name: name.clone(),
                        kind: TaskKind::Relative {
                            a: c.a,
                            b,
                            measured,
                        },
                        gain: rules.servo_gain,
                        measure: servo_measure,
                    }
                }
                other if rules.named.iter().any(|t| t.name == other) => rules
                    .named
                    .iter()
                    .find(|t| t.name == other)
                    .cloned()
                    .expect("just found"),
                other => match rules.custom.iter().position(|(n, _, _)| n == other) {
                    Some(id) => Task {
                        name: name.clone(),
                        kind: TaskKind::Custom {
                            id,
                            dim: rules.custom[id].1,
                        },
                        gain: rules.custom[id].2,
                        measure: Measure::Model,
                    },
                    None => {
                        return Err(bad(&format!(
                            "unknown level: use {}, or a task given to the rules",
                            BUILT_IN_TASKS.join(", ")
                        )))
                    }
                },
            };
            levels.push(vec![task]);
        }
        use StateKind::*;
        let converge = matches!(
            (from.kind, to.kind),
            (Pregrasp, Intersec) | (Preplace, Intersec)
        ) || (from.kind == Pregrasp && to.kind == Grasped);
        out.push(SegmentController {
            segment: k,
            edge: seg.edge.clone(),
            states: (edge.from, edge.to),
            levels,
            converge,
        });
    }
    Ok(out)
}
