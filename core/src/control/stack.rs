//! The stack a controller solves at one tick: every task of every priority level made into
//! its level against the plan's reference, `J q̇ = gain · e + ṙ` (the book's "Tasks and
//! priorities"). The joint-limit task is an inequality of its own; custom tasks are
//! evaluated by the caller; camera-measured tasks take the caller's measurement, and wait
//! (their level left out) while there is none.

use super::task::{Measure, Task, TaskKind, Value};
use super::{HqpLevel, Level};
use crate::model::{forward_kinematics, Data, Model};
use nalgebra::{DMatrix, DVector};

/// Evaluates custom tasks: `(task id, configuration) → (value, Jacobian)`, or a message
/// that stops the run.
pub type CustomTasks<'a> =
    dyn FnMut(usize, &DVector<f64>) -> Result<(DVector<f64>, DMatrix<f64>), String> + 'a;

/// One task's error at a tick.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskReading {
    /// The task.
    pub name: String,
    /// Its priority level, by index in the controller's levels (0 is the highest).
    pub priority: usize,
    /// Its error vector (for the joint-limit task: the smallest margin to a limit).
    pub error: Vec<f64>,
    /// The norm judged against thresholds: the position part of a pose error.
    pub norm: f64,
    /// Whether a camera measured it.
    pub camera: bool,
}

/// The plan's reference at a tick and one period later.
#[derive(Debug, Clone, Copy)]
pub struct Reference<'r> {
    /// The configuration the plan is at now.
    pub now: &'r DVector<f64>,
    /// ... and one period later.
    pub next: &'r DVector<f64>,
    /// The period (s).
    pub dt: f64,
}

/// The levels of one tick, in priority order.
#[derive(Debug, Clone, Default)]
pub struct TickStack {
    /// The equality levels (every task of a priority level stacked into one).
    pub levels: Vec<Level>,
    /// The same levels for the hierarchical QP, with the joint-limit inequality in its
    /// place.
    pub hqp: Vec<HqpLevel>,
    /// Every task's error, in the order of the controller.
    pub readings: Vec<TaskReading>,
    /// Some camera-measured task had no measurement: its level is left out.
    pub waiting: bool,
}

/// Builds a controller's stack tick after tick; holds what does not change over a run.
#[derive(Debug, Clone)]
pub struct StackBuilder {
    lower: DVector<f64>,
    upper: DVector<f64>,
    /// Velocity coordinates that have actuators (the robots'): objects never move by
    /// themselves, so their Jacobian columns are zeroed.
    actuated: Vec<bool>,
    data: Data,
    ref_data: Data,
}

impl StackBuilder {
    /// A builder for `model`, whose velocity coordinates `actuated` are driven.
    pub fn new(model: &Model, actuated: Vec<bool>) -> StackBuilder {
        StackBuilder {
            lower: model.lower_limits(),
            upper: model.upper_limits(),
            actuated,
            data: Data::new(model),
            ref_data: Data::new(model),
        }
    }

    /// The stack of `levels` at `q` against `reference`. `measure` gives a camera-measured
    /// task's current value from the kinematics at `q` and its value there in the model
    /// (None: no measurement yet);
    /// `custom` evaluates custom tasks. Fails with the message of the last
    /// custom task that failed.
    pub fn build(
        &mut self,
        model: &Model,
        levels: &[Vec<Task>],
        q: &DVector<f64>,
        reference: Reference<'_>,
        measure: &mut dyn FnMut(&Task, &Data, &Value) -> Option<Value>,
        mut custom: Option<&mut CustomTasks<'_>>,
    ) -> Result<TickStack, String> {
        let nv = model.nv();
        let (lower, upper) = (&self.lower, &self.upper);
        let Reference {
            now: q_ref,
            next: q_next,
            dt,
        } = reference;
        forward_kinematics(model, &mut self.data, q);
        let data = &mut self.data;
        let mut out = TickStack::default();
        let mut custom_error: Option<String> = None;
        for (priority, level) in levels.iter().enumerate() {
            let mut parts: Vec<Level> = Vec::new();
            for task in level {
                if let TaskKind::JointLimits(c) = &task.kind {
                    // An inequality of its own: the QP keeps it, the null space skips it.
                    let j = task.jacobian(model, data);
                    let lo = DVector::from_iterator(
                        c.len(),
                        c.iter().map(|&(qi, _)| (lower[qi] - q[qi]) * task.gain),
                    );
                    let hi = DVector::from_iterator(
                        c.len(),
                        c.iter().map(|&(qi, _)| (upper[qi] - q[qi]) * task.gain),
                    );
                    let margin = c
                        .iter()
                        .map(|&(qi, _)| (q[qi] - lower[qi]).min(upper[qi] - q[qi]))
                        .fold(f64::INFINITY, f64::min);
                    out.readings.push(TaskReading {
                        name: task.name.clone(),
                        priority,
                        error: vec![margin],
                        norm: margin,
                        camera: false,
                    });
                    out.hqp.push(HqpLevel::inequality(j, lo, hi));
                    continue;
                }
                if let TaskKind::Custom { id, dim } = task.kind {
                    let mut eval =
                        |q: &DVector<f64>| -> Result<(DVector<f64>, DMatrix<f64>), String> {
                            let f = custom
                                .as_deref_mut()
                                .ok_or("a custom task needs its evaluator")?;
                            let (v, j) = f(id, q)?;
                            if v.len() != dim || j.shape() != (dim, nv) {
                                return Err(format!("task `{}`: expected a value of {dim} and a {dim}×{nv} Jacobian, got {} and {}×{}", task.name, v.len(), j.nrows(), j.ncols()));
                            }
                            Ok((v, j))
                        };
                    let got =
                        eval(q).and_then(|(v, j)| Ok((v, j, eval(q_ref)?.0, eval(q_next)?.0)));
                    match got {
                        Ok((v, j, r0, r1)) => {
                            let e = &r0 - &v;
                            let target = &e * task.gain + (&r1 - &r0) / dt;
                            out.readings.push(TaskReading {
                                name: task.name.clone(),
                                priority,
                                norm: e.norm(),
                                error: e.iter().copied().collect(),
                                camera: false,
                            });
                            parts.push(Level {
                                jacobian: j,
                                target,
                            });
                        }
                        Err(why) => custom_error = Some(why),
                    }
                    continue;
                }
                let current = match task.measure {
                    Measure::Model => Some(task.value(data, q)),
                    Measure::Camera | Measure::CameraSpace => {
                        measure(task, data, &task.value(data, q))
                    }
                };
                let Some(current) = current else {
                    out.waiting = true;
                    continue;
                };
                forward_kinematics(model, &mut self.ref_data, q_ref);
                let r0 = task.value(&self.ref_data, q_ref);
                forward_kinematics(model, &mut self.ref_data, q_next);
                let r1 = task.value(&self.ref_data, q_next);
                let (lvl, e) = task.level(model, data, &current, &r0, &r1, dt);
                let norm = match task.kind {
                    TaskKind::Pose(_) | TaskKind::Relative { .. } => e.rows(0, 3).norm(),
                    _ => e.norm(),
                };
                out.readings.push(TaskReading {
                    name: task.name.clone(),
                    priority,
                    error: e.iter().copied().collect(),
                    norm,
                    camera: task.measure.is_camera(),
                });
                parts.push(lvl);
            }
            if !parts.is_empty() {
                let mut l = stack(&parts, nv);
                for (c, _) in self.actuated.iter().enumerate().filter(|(_, a)| !**a) {
                    l.jacobian.column_mut(c).fill(0.0);
                }
                out.hqp.push(HqpLevel::equality(&l));
                out.levels.push(l);
            }
        }
        match custom_error {
            Some(why) => Err(why),
            None => Ok(out),
        }
    }
}

/// Tasks of one priority level stacked into one level.
fn stack(levels: &[Level], nv: usize) -> Level {
    let m: usize = levels.iter().map(|l| l.target.len()).sum();
    let mut jacobian = DMatrix::zeros(m, nv);
    let mut target = DVector::zeros(m);
    let mut r = 0;
    for l in levels {
        let k = l.target.len();
        jacobian.view_mut((r, 0), (k, nv)).copy_from(&l.jacobian);
        target.rows_mut(r, k).copy_from(&l.target);
        r += k;
    }
    Level { jacobian, target }
}
