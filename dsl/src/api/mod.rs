//! The Rhai bindings: thin wrappers that convert values and call the engine.

mod cell;
mod csm;
mod exec;
mod gaiting;
mod graph;
mod lie;
mod parts;
mod plan;
mod ros2;
mod sensors;
mod stacks;
mod values;
mod vergence;

pub use cell::{CellRef, ObjectRef, RobotRef};
pub use exec::{RulesRef, RunRef, NO_RERUN, SIM_NODE_SERVED};
pub use graph::{GraphBuilderRef, GraphRef};
pub use plan::{bench, Goal, PlanRef, ProblemRef};
pub use ros2::Ros2Ref;
pub use values::{Config, Matrix, Pose, Shape};

use crate::docs::{FnDoc, Registry};
use crate::sandbox::FileAccess;
use rhai::{Dynamic, Engine, EvalAltResult, Position};
use std::cell::RefCell;
use std::rc::Rc;

/// A failed call, as Rhai wants it; Rhai fills in the script position of the call.
pub type Fallible<T> = Result<T, Box<EvalAltResult>>;

/// Turn any error into a script error at the call site.
pub fn script_error(e: impl std::fmt::Display) -> Box<EvalAltResult> {
    EvalAltResult::ErrorRuntime(e.to_string().into(), Position::NONE).into()
}

/// A finite number given as an integer or a float: NaN and infinities are refused, so
/// that no pose, configuration or option of a script is ever NaN.
pub fn number(d: &Dynamic, what: &str) -> Fallible<f64> {
    let v = any_number(d, what)?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(script_error(format!(
            "{what}: expected a finite number, got {v}"
        )))
    }
}

/// A number that may be infinite (a bound that is not there), never NaN.
pub fn number_or_infinite(d: &Dynamic, what: &str) -> Fallible<f64> {
    let v = any_number(d, what)?;
    if v.is_nan() {
        Err(script_error(format!("{what}: expected a number, got NaN")))
    } else {
        Ok(v)
    }
}

pub(crate) fn any_number(d: &Dynamic, what: &str) -> Fallible<f64> {
    if let Some(f) = d.clone().try_cast::<f64>() {
        Ok(f)
    } else if let Some(i) = d.clone().try_cast::<i64>() {
        Ok(i as f64)
    } else {
        Err(script_error(format!(
            "{what}: expected a number, got {}",
            d.type_name()
        )))
    }
}

/// A whole number within `range` (an integer, or a float with no fraction).
pub fn whole(d: &Dynamic, what: &str, range: strata_core::bounds::Range) -> Fallible<u64> {
    let v = any_number(d, what)?;
    let v = range.check(what, v).map_err(script_error)?;
    if v.fract() != 0.0 {
        return Err(script_error(format!(
            "{what}: expected a whole number, got {v}"
        )));
    }
    Ok(v as u64)
}

/// An array of numbers.
pub fn numbers(a: &rhai::Array, what: &str) -> Fallible<Vec<f64>> {
    a.iter()
        .enumerate()
        .map(|(i, d)| number(d, &format!("{what}[{i}]")))
        .collect()
}

/// State shared by all bindings of one session.
#[derive(Debug, Default)]
pub struct Shared {
    /// Where scripts may open files (the sandbox).
    pub files: FileAccess,
    /// In bench mode, the seeds every `solve` is run with (statistics printed).
    pub bench_seeds: Option<Vec<u64>>,
    /// Record every run to this MCAP file (`strata run --record`, a path chosen by the
    /// user, not the script); later runs get `.2`, `.3`, ...
    pub record: Option<std::path::PathBuf>,
    /// Record every run to this Rerun file too (`strata run --rerun`; same numbering).
    pub rerun: Option<std::path::PathBuf>,
    /// Runs executed so far.
    pub runs: usize,
    /// When the whole run must end (`strata run --timeout`), and its length in seconds.
    pub deadline: Option<(std::time::Instant, f64)>,
    /// In sweep mode (`strata sweep`), the sweep every `cell.execute` is run over and the
    /// rows so far.
    pub sweep: Option<SweepState>,
    /// `strata run --backend ros2`: every `cell.execute` on a simulator runs on this ROS 2
    /// robot instead.
    pub backend: Option<strata_ros2::Ros2Options>,
    /// `strata sim-node`: the first `cell.execute` serves its simulator as a ROS 2 robot
    /// instead of running, and the script ends there.
    pub sim_node: Option<strata_ros2::SimNodeOptions>,
    /// What the simulator node served, once it has.
    pub served: Option<strata_ros2::NodeReport>,
}

/// A sweep in progress: what to run, on how many threads, judged how, and the rows of
/// every `cell.execute` so far.
#[derive(Debug, Clone)]
pub struct SweepState {
    /// The draws.
    pub sweep: strata_core::sweep::Sweep,
    /// Threads (0: one per core).
    pub threads: usize,
    /// What counts as a success.
    pub tolerance: strata_core::sweep::Tolerance,
    /// `cell.execute` calls swept so far.
    pub executes: usize,
    /// Their rows.
    pub rows: Vec<strata_core::sweep::Row>,
}

impl Shared {
    /// Seconds left before the run's deadline, if it has one; an error once it passed.
    pub fn remaining(&self) -> Result<Option<f64>, Box<rhai::EvalAltResult>> {
        match self.deadline {
            None => Ok(None),
            Some((at, t)) => {
                let left = at.saturating_duration_since(std::time::Instant::now());
                if left.is_zero() {
                    Err(format!("the run's time limit of {t} s was reached").into())
                } else {
                    Ok(Some(left.as_secs_f64()))
                }
            }
        }
    }
}

/// Register every type and function of the DSL into `engine`, returning their docs.
pub fn register(engine: &mut Engine, shared: Rc<RefCell<Shared>>) -> Vec<FnDoc> {
    let mut docs = Vec::new();
    let mut reg = Registry::new(engine, &mut docs);
    values::register(&mut reg);
    cell::register(&mut reg, shared);
    plan::register(&mut reg);
    exec::register(&mut reg);
    lie::register(&mut reg);
    gaiting::register(&mut reg);
    csm::register(&mut reg);
    ros2::register(&mut reg);
    vergence::register(&mut reg);
    docs
}
