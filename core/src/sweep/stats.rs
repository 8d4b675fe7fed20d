//! What a sweep's rows say: the success rate with its confidence interval, the statuses,
//! and the error distribution of every grasp.

use super::table::Row;
use crate::{Error, Result};

/// The 97.5 % quantile of the standard normal: a two-sided 95 % interval.
const Z95: f64 = 1.959_963_984_540_054;

/// The Wilson score interval of `successes` out of `n` at 95 %: unlike p ± z·√(p(1−p)/n)
/// it stays inside [0, 1] and is not empty at 0 or n successes.
pub fn wilson(successes: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (n, p) = (n as f64, successes as f64 / n as f64);
    let z2 = Z95 * Z95;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z95 / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// The `p` quantile of sorted `x`, linear between order statistics (the default of R's
/// `quantile` and numpy's `percentile`); NaN when empty.
pub fn quantile(sorted: &[f64], p: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        n => {
            let h = (n - 1) as f64 * p.clamp(0.0, 1.0);
            let (lo, t) = (h.floor() as usize, h - h.floor());
            let hi = (lo + 1).min(n - 1);
            sorted[lo] + t * (sorted[hi] - sorted[lo])
        }
    }
}

/// When a run counts as a success.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    /// Largest gripper-to-handle distance at every grasp (m).
    pub position: f64,
    /// Largest angle at every grasp (rad); infinite to judge the position alone.
    pub angle: f64,
}

impl Default for Tolerance {
    fn default() -> Self {
        Tolerance {
            position: 2e-3,
            angle: f64::INFINITY,
        }
    }
}

/// A run succeeds when it completed and every grasp was reached within the tolerance.
pub fn succeeded(r: &Row, tol: &Tolerance) -> bool {
    r.status == "completed"
        && r.grasps
            .iter()
            .all(|g| g.reached && g.position <= tol.position && g.angle <= tol.angle)
}

/// The distribution of one grasp's error over the runs that reached it.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspStats {
    /// The grasp's label.
    pub label: String,
    /// Runs that reached it.
    pub reached: usize,
    /// Position error (m): median, 95th percentile, largest.
    pub position: [f64; 3],
    /// Angle (rad): median, 95th percentile, largest.
    pub angle: [f64; 3],
}

/// What one `cell.execute` of the script did over the draws.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Which `cell.execute` (1-based).
    pub execute: usize,
    /// The draws of the whole sweep.
    pub runs: usize,
    /// The draws with a row.
    pub rows: usize,
    /// Draws of the sweep with no row (a shard not merged).
    pub missing: Vec<usize>,
    /// Runs that succeeded.
    pub successes: usize,
    /// The 95 % Wilson interval of the success rate.
    pub interval: (f64, f64),
    /// How many runs ended how, in order of first appearance.
    pub statuses: Vec<(String, usize)>,
    /// Runs that planned again after a hand-back, and their hand-backs planned again.
    pub replanned: (usize, usize),
    /// The first reason of each kind a run stopped for (with its draw), at most five.
    pub reasons: Vec<(usize, String)>,
    /// Every grasp, in plan order.
    pub grasps: Vec<GraspStats>,
    /// The tolerance it was judged with.
    pub tolerance: Tolerance,
    /// The sweep's seed and fault space.
    pub seed: u64,
    /// The fault space.
    pub faults: String,
}

/// One summary per `cell.execute`, from rows in any order (shards joined in any order
/// give the same summaries). Refuses rows of different sweeps and a draw given twice.
pub fn summarize(rows: &[Row], tol: &Tolerance) -> Result<Vec<Summary>> {
    let Some(first) = rows.first() else {
        return Ok(Vec::new());
    };
    for r in rows {
        if (r.runs, r.seed, &r.faults) != (first.runs, first.seed, &first.faults) {
            return Err(Error::Invalid(format!(
                "rows of different sweeps: draw {} of execute {} is of {} runs, seed {}, faults `{}`; draw {} of execute {} is of {} runs, seed {}, faults `{}`",
                first.draw, first.execute, first.runs, first.seed, first.faults,
                r.draw, r.execute, r.runs, r.seed, r.faults
            )));
        }
        if r.runs == 0 || r.runs > super::MAX_RUNS || r.draw >= r.runs {
            return Err(Error::Invalid(format!(
                "draw {} of execute {}: a sweep of {} runs has draws 0 to {}",
                r.draw,
                r.execute,
                r.runs,
                r.runs.saturating_sub(1)
            )));
        }
    }
    let mut executes: Vec<usize> = rows.iter().map(|r| r.execute).collect();
    executes.sort_unstable();
    executes.dedup();
    let mut out = Vec::new();
    for e in executes {
        let mut mine: Vec<&Row> = rows.iter().filter(|r| r.execute == e).collect();
        mine.sort_by_key(|r| r.draw);
        if let Some(w) = mine.windows(2).find(|w| w[0].draw == w[1].draw) {
            return Err(Error::Invalid(format!(
                "draw {} of execute {e} is given twice (a shard joined twice?)",
                w[0].draw
            )));
        }
        let mut have = vec![false; first.runs];
        for r in &mine {
            have[r.draw] = true;
        }
        let missing = (0..first.runs).filter(|&d| !have[d]).collect();
        let successes = mine.iter().filter(|r| succeeded(r, tol)).count();
        let mut statuses: Vec<(String, usize)> = Vec::new();
        let mut reasons: Vec<(usize, String)> = Vec::new();
        for r in &mine {
            match statuses.iter_mut().find(|(s, _)| *s == r.status) {
                Some(s) => s.1 += 1,
                None => statuses.push((r.status.clone(), 1)),
            }
            // The kind of a reason: its words, without the numbers that vary per run.
            let kind = |s: &str| -> String {
                s.chars()
                    .filter(|c| !c.is_ascii_digit() && *c != '.')
                    .collect()
            };
            if !r.reason.is_empty()
                && reasons.len() < 5
                && !reasons.iter().any(|(_, x)| kind(x) == kind(&r.reason))
            {
                reasons.push((r.draw, r.reason.clone()));
            }
        }
        let mut labels: Vec<String> = Vec::new();
        for r in &mine {
            for g in &r.grasps {
                if !labels.contains(&g.label) {
                    labels.push(g.label.clone());
                }
            }
        }
        let grasps = labels
            .into_iter()
            .map(|l| {
                let cells: Vec<_> = mine
                    .iter()
                    .filter_map(|r| r.grasps.iter().find(|g| g.label == l))
                    .filter(|g| g.reached)
                    .collect();
                let three = |f: &dyn Fn(&super::table::GraspCell) -> f64| {
                    let mut v: Vec<f64> =
                        cells.iter().map(|g| f(g)).filter(|x| !x.is_nan()).collect();
                    v.sort_by(f64::total_cmp);
                    [
                        quantile(&v, 0.5),
                        quantile(&v, 0.95),
                        v.last().copied().unwrap_or(f64::NAN),
                    ]
                };
                GraspStats {
                    reached: cells.len(),
                    position: three(&|g| g.position),
                    angle: three(&|g| g.angle),
                    label: l,
                }
            })
            .collect();
        out.push(Summary {
            execute: e,
            runs: first.runs,
            rows: mine.len(),
            missing,
            successes,
            interval: wilson(successes, mine.len()),
            statuses,
            replanned: (
                mine.iter().filter(|r| r.replans > 0).count(),
                mine.iter().map(|r| r.replans).sum(),
            ),
            reasons,
            grasps,
            tolerance: *tol,
            seed: first.seed,
            faults: first.faults.clone(),
        });
    }
    Ok(out)
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let pct = |x: f64| format!("{:.1} %", 100.0 * x);
        let angle = if self.tolerance.angle.is_finite() {
            format!(" and {:.2} mrad", self.tolerance.angle * 1e3)
        } else {
            String::new()
        };
        writeln!(
            f,
            "sweep, execute {}: {} of {} runs succeeded ({}, 95 % interval {} to {}): completed with every grasp within {:.2} mm{angle}",
            self.execute,
            self.successes,
            self.rows,
            pct(if self.rows == 0 { f64::NAN } else { self.successes as f64 / self.rows as f64 }),
            pct(self.interval.0),
            pct(self.interval.1),
            self.tolerance.position * 1e3,
        )?;
        let statuses: Vec<String> = self
            .statuses
            .iter()
            .map(|(s, n)| format!("{s} {n}"))
            .collect();
        let again = match self.replanned {
            (0, _) => String::new(),
            (runs, n) => format!("; {runs} planned again after a hand-back ({n} hand-backs)"),
        };
        writeln!(f, "  runs: {}{again}", statuses.join(", "))?;
        if !self.missing.is_empty() {
            let shown: Vec<String> = self
                .missing
                .iter()
                .take(10)
                .map(|d| d.to_string())
                .collect();
            writeln!(
                f,
                "  {} of the sweep's {} draws have no row (draws {}{}): a shard not run or not merged",
                self.missing.len(),
                self.runs,
                shown.join(", "),
                if self.missing.len() > 10 { ", ..." } else { "" }
            )?;
        }
        for (d, r) in &self.reasons {
            writeln!(f, "  e.g. draw {d}: {r}")?;
        }
        let width = self
            .grasps
            .iter()
            .map(|g| g.label.chars().count())
            .max()
            .unwrap_or(5)
            .max(5);
        writeln!(
            f,
            "  {:<width$}  reached   position mm: median    p95    max   angle mrad: median    p95    max",
            "grasp"
        )?;
        for g in &self.grasps {
            let mm = |x: f64| format!("{:7.2}", x * 1e3);
            writeln!(
                f,
                "  {:<width$}  {:>7}               {} {} {}               {} {} {}",
                g.label,
                format!("{}/{}", g.reached, self.rows),
                mm(g.position[0]),
                mm(g.position[1]),
                mm(g.position[2]),
                mm(g.angle[0]),
                mm(g.angle[1]),
                mm(g.angle[2]),
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::table::GraspCell;
    use super::*;

    #[test]
    fn the_wilson_interval_matches_its_closed_forms() {
        let z2 = Z95 * Z95;
        // All successes: the lower end is n / (n + z²), the upper 1.
        let (lo, hi) = wilson(50, 50);
        assert!((lo - 50.0 / (50.0 + z2)).abs() < 1e-15 && hi == 1.0);
        assert!((lo - 0.928_652).abs() < 1e-6);
        // None: 0 to z² / (n + z²).
        let (lo, hi) = wilson(0, 20);
        assert!(lo == 0.0 && (hi - z2 / (20.0 + z2)).abs() < 1e-15);
        // Half: centred on 1/2, half-width z·√(n/4 + z²/4) / (n + z²).
        let (lo, hi) = wilson(25, 50);
        let half = Z95 * (50.0_f64 / 4.0 + z2 / 4.0).sqrt() / (50.0 + z2);
        assert!(((lo + hi) / 2.0 - 0.5).abs() < 1e-15);
        assert!(((hi - lo) / 2.0 - half).abs() < 1e-15);
        // 48 of 50 (a 95 % target): 0.8654 to 0.9890, as tables of the Wilson interval give.
        let (lo, hi) = wilson(48, 50);
        assert!(
            (lo - 0.8654).abs() < 1e-4 && (hi - 0.9890).abs() < 1e-4,
            "{lo} {hi}"
        );
    }

    #[test]
    fn quantiles_interpolate_between_order_statistics() {
        let x = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&x, 0.5), 2.5);
        // numpy.percentile([1, 2, 3, 4], 95) = 3.85.
        assert!((quantile(&x, 0.95) - 3.85).abs() < 1e-12);
        assert_eq!(quantile(&x, 1.0), 4.0);
        assert_eq!(quantile(&[7.0], 0.95), 7.0);
        assert!(quantile(&[], 0.5).is_nan());
    }

    fn row(execute: usize, draw: usize, status: &str, p: f64) -> Row {
        Row {
            execute,
            draw,
            runs: 6,
            seed: 1,
            sim_seed: draw as u64,
            faults: "latency = 0.03".into(),
            status: status.into(),
            reason: if status == "completed" {
                String::new()
            } else {
                format!("segment 1: did not converge within 5 s, {draw}0 mm off")
            },
            duration: 1.0,
            replans: 0,
            values: vec![("latency".into(), 0.03)],
            grasps: vec![GraspCell {
                label: "part/hole_1".into(),
                position: p,
                angle: 0.0,
                reached: status == "completed",
            }],
        }
    }

    #[test]
    fn a_summary_counts_successes_and_distributions_whatever_the_order() {
        let mut rows = vec![
            row(1, 0, "completed", 1e-3),
            row(1, 1, "completed", 3e-3),
            row(1, 2, "aborted", f64::NAN),
            row(1, 3, "completed", 0.5e-3),
            row(1, 4, "aborted", f64::NAN),
            row(2, 0, "completed", 0.1e-3),
        ];
        let s = summarize(&rows, &Tolerance::default()).unwrap();
        assert_eq!(s.len(), 2);
        let a = &s[0];
        assert_eq!((a.rows, a.successes), (5, 2));
        assert_eq!(a.missing, [5]);
        assert_eq!(
            a.statuses,
            [("completed".to_string(), 3), ("aborted".to_string(), 2)]
        );
        // Two aborts for the same reason but other numbers: one example.
        assert_eq!(a.reasons.len(), 1);
        let g = &a.grasps[0];
        assert_eq!(g.reached, 3);
        assert!((g.position[0] - 1e-3).abs() < 1e-15 && (g.position[2] - 3e-3).abs() < 1e-15);
        // p95 of (0.5, 1, 3) mm: 1 + 0.9 · 2.
        assert!((g.position[1] - 2.8e-3).abs() < 1e-15);
        assert_eq!(s[1].missing, [1, 2, 3, 4, 5]);
        rows.reverse();
        assert_eq!(summarize(&rows, &Tolerance::default()).unwrap(), s);
        let text = a.to_string();
        assert!(
            text.contains("2 of 5 runs succeeded (40.0 %, 95 % interval 11.8 % to 76.9 %)"),
            "{text}"
        );
        // Twice the same draw, or rows of another sweep, are refused.
        rows.push(row(1, 3, "completed", 1e-3));
        assert!(summarize(&rows, &Tolerance::default())
            .unwrap_err()
            .to_string()
            .contains("draw 3 of execute 1 is given twice"));
        rows.pop();
        let mut other = row(1, 5, "completed", 1e-3);
        other.seed = 2;
        rows.push(other);
        assert!(summarize(&rows, &Tolerance::default())
            .unwrap_err()
            .to_string()
            .contains("rows of different sweeps"));
    }
}
