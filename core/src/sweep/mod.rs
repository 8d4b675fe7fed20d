//! Fault sweeps: a plan run on the simulator over many random draws of its faults, in
//! parallel, to measure how often it succeeds and how its errors spread.
//!
//! A sweep is `runs` draws from a [`FaultSpace`], draw `d` a function of the sweep's seed
//! and `d` alone. A [`Shard`] `k/N` runs the draws `d ≡ k (mod N)`, so that the array jobs
//! of a scheduler share a large sweep; the shards' [`Row`]s, joined in any order, give the
//! same [`Summary`] as one machine running every draw.
//!
//! ```
//! use strata_core::sweep::{wilson, FaultSpace};
//! let space = FaultSpace::parse("base_error = uniform(-0.1, 0.1); camera_noise_px = uniform(0, 1)").unwrap();
//! assert_eq!(space.draw(1, 7), space.draw(1, 7));
//! let (lo, hi) = wilson(50, 50);
//! assert!(lo > 0.928 && hi == 1.0);
//! ```

mod space;
mod stats;
mod table;

pub use space::{Axis, Dist, Draw, FaultSpace, Key};
pub use stats::{quantile, succeeded, summarize, wilson, GraspStats, Summary, Tolerance};
pub use table::{from_csv, to_csv, GraspCell, Row};

use crate::cell::Cell;
use crate::exec::{
    execute, execute_replanning, CustomTasks, ExecOptions, Faults, Replan, SegmentController,
    Simulator,
};
use crate::graph::Graph;
use crate::plan::Plan;
use crate::vision::Sensors;
use crate::{Error, Result};
use rayon::prelude::*;

/// Which share of a sweep's draws a process runs: `index` of `count` (0-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This share (0 to `count - 1`).
    pub index: usize,
    /// How many shares.
    pub count: usize,
}

impl Default for Shard {
    fn default() -> Self {
        Shard { index: 0, count: 1 }
    }
}

impl Shard {
    /// `k/N`, with `0 ≤ k < N`: what `$SLURM_ARRAY_TASK_ID` or a Kubernetes Job's
    /// `$JOB_COMPLETION_INDEX` gives, over `N` tasks.
    pub fn parse(text: &str) -> Result<Shard> {
        let bad = |why: &str| Error::Invalid(format!("shard `{text}`: {why}"));
        let (k, n) = text
            .split_once('/')
            .ok_or_else(|| bad("write K/N, this share K (from 0) of N"))?;
        let (k, n): (usize, usize) = (
            k.trim()
                .parse()
                .map_err(|_| bad("K is not a whole number"))?,
            n.trim()
                .parse()
                .map_err(|_| bad("N is not a whole number"))?,
        );
        if n == 0 {
            return Err(bad("N is the number of shares, at least 1"));
        }
        if k >= n {
            return Err(bad(&format!("K counts from 0 to N - 1 = {}", n - 1)));
        }
        Ok(Shard { index: k, count: n })
    }
}

/// Most draws a sweep has.
pub const MAX_RUNS: usize = 1_000_000;

/// A sweep: how many draws, from which space, with which seed, which share of them here.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    /// The faults drawn.
    pub space: FaultSpace,
    /// Draws of the whole sweep.
    pub runs: usize,
    /// Its seed.
    pub seed: u64,
    /// The share run here.
    pub shard: Shard,
}

impl Sweep {
    /// A sweep of `runs` draws (1 to [`MAX_RUNS`]).
    pub fn new(space: FaultSpace, runs: usize, seed: u64, shard: Shard) -> Result<Sweep> {
        if runs == 0 || runs > MAX_RUNS {
            return Err(Error::Invalid(format!(
                "a sweep has 1 to {MAX_RUNS} runs, not {runs}"
            )));
        }
        if shard.count == 0 || shard.index >= shard.count {
            return Err(Error::Invalid(format!(
                "shard {}/{}: K counts from 0 to N - 1",
                shard.index, shard.count
            )));
        }
        Ok(Sweep {
            space,
            runs,
            seed,
            shard,
        })
    }

    /// The draws this share runs.
    pub fn draws(&self) -> Vec<usize> {
        (self.shard.index..self.runs)
            .step_by(self.shard.count)
            .collect()
    }
}

/// A run made for its own draw (a relocalisation and a plan made from what it measured):
/// the cell as measured, its plan, and their controllers.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The cell.
    pub cell: Cell,
    /// The plan, made on it.
    pub plan: Plan,
    /// One controller per segment.
    pub controllers: Vec<SegmentController>,
}

/// Makes a draw's run from the draw's faults.
pub type Prepare<'a> = dyn Fn(&Faults) -> Result<Prepared> + Sync + 'a;

/// What one `cell.execute` needs, borrowed for every draw.
#[derive(Clone, Copy)]
pub struct Job<'a> {
    /// The cell the plan was made on.
    pub cell: &'a Cell,
    /// Its graph.
    pub graph: &'a Graph,
    /// The plan.
    pub plan: &'a Plan,
    /// One controller per segment.
    pub controllers: &'a [SegmentController],
    /// The cameras and tags.
    pub sensors: &'a Sensors,
    /// The faults not drawn (the script's `sim`), and the encoder and joint-origin errors.
    pub faults: &'a Faults,
    /// The simulator's control period (s).
    pub dt: f64,
    /// How segments end.
    pub options: &'a ExecOptions,
    /// When each draw makes its own run (relocalised and replanned) instead of running
    /// `plan` on `cell`.
    pub prepare: Option<&'a Prepare<'a>>,
    /// When a segment that hands back is planned again ([`execute_replanning`]).
    pub replan: Option<&'a Replan<'a>>,
}

/// Run draw `draw` of `sweep` as `execute`: a fresh simulator with the draw's faults, no
/// recording. A run that cannot start gives a row with status `error`.
pub fn run_draw(
    sweep: &Sweep,
    execute_index: usize,
    job: Job<'_>,
    draw: usize,
    custom: Option<&mut CustomTasks<'_>>,
) -> Row {
    let d = sweep.space.draw(sweep.seed, draw);
    let faults = sweep.space.apply(&d, job.faults);
    let prepared = job.prepare.map(|f| f(&faults)).transpose();
    let outcome = prepared.and_then(|prepared| {
        let (cell, plan, controllers) = match &prepared {
            Some(p) => (&p.cell, &p.plan, &p.controllers[..]),
            None => (job.cell, job.plan, job.controllers),
        };
        let q0 = plan.at(cell, 0.0);
        let mut sim = Simulator::new(cell, job.sensors.clone(), faults.clone(), &q0, job.dt)?;
        match job.replan {
            Some(replan) => execute_replanning(
                cell,
                job.graph,
                plan,
                controllers,
                job.sensors,
                &mut sim,
                job.options,
                None,
                custom,
                replan,
            ),
            None => execute(
                cell,
                job.graph,
                plan,
                controllers,
                job.sensors,
                &mut sim,
                job.options,
                None,
                custom,
            ),
        }
    });
    Row::new(
        execute_index,
        &sweep.space,
        &d,
        sweep.runs,
        sweep.seed,
        &outcome,
    )
}

/// Run this share's draws of `sweep` as `execute` on `threads` threads (0: one per core),
/// rows in draw order. The rows do not depend on the number of threads.
pub fn run(sweep: &Sweep, execute_index: usize, job: Job<'_>, threads: usize) -> Result<Vec<Row>> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Invalid(format!("sweep: cannot start its threads: {e}")))?;
    let draws = sweep.draws();
    Ok(pool.install(|| {
        draws
            .par_iter()
            .map(|&d| run_draw(sweep, execute_index, job, d, None))
            .collect()
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_split_the_draws_without_overlap() {
        let space = FaultSpace::parse("latency = uniform(0, 0.05)").unwrap();
        let all = Sweep::new(space.clone(), 10, 1, Shard::default())
            .unwrap()
            .draws();
        assert_eq!(all, (0..10).collect::<Vec<_>>());
        let mut joined: Vec<usize> = (0..3)
            .flat_map(|k| {
                Sweep::new(space.clone(), 10, 1, Shard { index: k, count: 3 })
                    .unwrap()
                    .draws()
            })
            .collect();
        assert_eq!(
            Sweep::new(space.clone(), 10, 1, Shard::parse("1/3").unwrap())
                .unwrap()
                .draws(),
            [1, 4, 7]
        );
        joined.sort_unstable();
        assert_eq!(joined, all);
        for bad in ["3/3", "1", "a/2", "0/0", "-1/2"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        assert!(Sweep::new(space, 0, 1, Shard::default()).is_err());
    }
}
