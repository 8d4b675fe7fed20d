//! A sweep's results: one row per run, written to and read from CSV, so that shards run
//! on different machines join into one table.

use super::space::{Draw, FaultSpace};
use crate::exec::{GraspMoment, RunReport, RunStatus};
use crate::{Error, Result};

/// One grasp of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspCell {
    /// `handle`, with the moment when not the grasp itself (`box/top:held`,
    /// `box/top:put_down`) and `#2`, `#3`, ... when the plan reaches it again.
    pub label: String,
    /// Gripper-to-handle distance (m), NaN where the segment did not run.
    pub position: f64,
    /// Angle on the components the handle constrains (rad), NaN where it did not run.
    pub angle: f64,
    /// Whether the segment ran to its end.
    pub reached: bool,
}

/// One run of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Which `cell.execute` of the script (1-based).
    pub execute: usize,
    /// The draw (0-based).
    pub draw: usize,
    /// How many draws the whole sweep has (every shard).
    pub runs: usize,
    /// The sweep's seed.
    pub seed: u64,
    /// The simulator's seed of this draw.
    pub sim_seed: u64,
    /// The fault space, as written.
    pub faults: String,
    /// `completed`, `aborted`, `handed_back`, or `error` (the run could not start or
    /// failed; see `reason`).
    pub status: String,
    /// Why it stopped, when it did not complete.
    pub reason: String,
    /// Run time (s).
    pub duration: f64,
    /// Hand-backs planned again during the run.
    pub replans: usize,
    /// The drawn numbers: `(column, value)`.
    pub values: Vec<(String, f64)>,
    /// Every grasp of the plan, in order.
    pub grasps: Vec<GraspCell>,
}

impl Row {
    /// The row of draw `draw` of execute `execute`, from what the run gave.
    pub fn new(
        execute: usize,
        space: &FaultSpace,
        draw: &Draw,
        runs: usize,
        seed: u64,
        outcome: &Result<RunReport>,
    ) -> Row {
        let values = space
            .columns()
            .into_iter()
            .zip(draw.values.iter().copied())
            .collect();
        let (status, reason, duration, replans, grasps) = match outcome {
            Ok(r) => {
                let (status, reason) = match &r.status {
                    RunStatus::Completed => ("completed", String::new()),
                    RunStatus::Aborted { reason, .. } => ("aborted", reason.clone()),
                    RunStatus::HandedBack { reason, .. } => ("handed_back", reason.clone()),
                };
                (
                    status,
                    reason,
                    r.duration,
                    r.replanned.len(),
                    grasp_cells(r),
                )
            }
            Err(e) => ("error", e.to_string(), 0.0, 0, Vec::new()),
        };
        Row {
            execute,
            draw: draw.index,
            runs,
            seed,
            sim_seed: draw.sim_seed,
            faults: space.text().to_string(),
            status: status.to_string(),
            reason,
            duration,
            replans,
            values,
            grasps,
        }
    }
}

/// A run's grasps, labelled so that the same label means the same grasp in every run of
/// the plan.
fn grasp_cells(r: &RunReport) -> Vec<GraspCell> {
    let mut out: Vec<GraspCell> = Vec::new();
    for e in r.grasp_errors() {
        let mut label = e.handle.clone();
        match e.moment {
            GraspMoment::Grasp => {}
            GraspMoment::Held => label.push_str(":held"),
            GraspMoment::PutDown => label.push_str(":put_down"),
        }
        let again = out
            .iter()
            .filter(|c| c.label == label || c.label.starts_with(&format!("{label}#")))
            .count();
        if again > 0 {
            label = format!("{label}#{}", again + 1);
        }
        out.push(GraspCell {
            label,
            position: e.position,
            angle: e.angle,
            reached: e.reached,
        });
    }
    out
}

const FIXED: [&str; 10] = [
    "execute",
    "draw",
    "runs",
    "seed",
    "sim_seed",
    "faults",
    "status",
    "reason",
    "duration_s",
    "replans",
];
const POSITION: &str = ".position_m";
const ANGLE: &str = ".angle_rad";
const REACHED: &str = ".reached";

/// Push `name` unless there.
fn add(names: &mut Vec<String>, name: &str) {
    if !names.iter().any(|n| n == name) {
        names.push(name.to_string());
    }
}

/// The rows as CSV (RFC 4180): the fixed columns, then every drawn number, then
/// `LABEL.position_m`, `LABEL.angle_rad`, `LABEL.reached` for every grasp label any row
/// has (empty where a row's plan has no such grasp). Numbers are written so that they
/// read back exactly.
pub fn to_csv(rows: &[Row]) -> String {
    let mut values: Vec<String> = Vec::new();
    let mut labels: Vec<String> = Vec::new();
    for r in rows {
        for (c, _) in &r.values {
            add(&mut values, c);
        }
        for g in &r.grasps {
            add(&mut labels, &g.label);
        }
    }
    let mut header: Vec<String> = FIXED.iter().map(|s| s.to_string()).collect();
    header.extend(values.iter().cloned());
    for l in &labels {
        header.extend([
            format!("{l}{POSITION}"),
            format!("{l}{ANGLE}"),
            format!("{l}{REACHED}"),
        ]);
    }
    let mut out = String::new();
    line(&mut out, &header);
    for r in rows {
        let mut cells = vec![
            r.execute.to_string(),
            r.draw.to_string(),
            r.runs.to_string(),
            r.seed.to_string(),
            r.sim_seed.to_string(),
            r.faults.clone(),
            r.status.clone(),
            r.reason.clone(),
            r.duration.to_string(),
            r.replans.to_string(),
        ];
        for c in &values {
            cells.push(
                r.values
                    .iter()
                    .find(|(n, _)| n == c)
                    .map(|(_, v)| v.to_string())
                    .unwrap_or_default(),
            );
        }
        for l in &labels {
            match r.grasps.iter().find(|g| &g.label == l) {
                Some(g) => cells.extend([
                    g.position.to_string(),
                    g.angle.to_string(),
                    g.reached.to_string(),
                ]),
                None => cells.extend([String::new(), String::new(), String::new()]),
            }
        }
        line(&mut out, &cells);
    }
    out
}

fn line(out: &mut String, cells: &[String]) {
    for (i, c) in cells.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        if c.contains([',', '"', '\n', '\r']) {
            out.push('"');
            out.push_str(&c.replace('"', "\"\""));
            out.push('"');
        } else {
            out.push_str(c);
        }
    }
    out.push('\n');
}

/// The records of an RFC 4180 text, with the line each starts on.
fn records(text: &str, file: &str) -> Result<Vec<(usize, Vec<String>)>> {
    let mut out = Vec::new();
    let mut cells = Vec::new();
    let mut cell = String::new();
    let mut quoted = false;
    let mut line = 1;
    let mut start = 1;
    let mut chars = text.chars().peekable();
    let mut any = false;
    while let Some(c) = chars.next() {
        if quoted {
            match c {
                '"' if chars.peek() == Some(&'"') => {
                    chars.next();
                    cell.push('"');
                }
                '"' => quoted = false,
                '\n' => {
                    line += 1;
                    cell.push(c);
                }
                _ => cell.push(c),
            }
            continue;
        }
        match c {
            '"' if cell.is_empty() => {
                quoted = true;
                any = true;
            }
            ',' => {
                cells.push(std::mem::take(&mut cell));
                any = true;
            }
            '\r' if chars.peek() == Some(&'\n') => {}
            '\n' => {
                if any || !cell.is_empty() {
                    cells.push(std::mem::take(&mut cell));
                    out.push((start, std::mem::take(&mut cells)));
                }
                any = false;
                line += 1;
                start = line;
            }
            _ => {
                cell.push(c);
                any = true;
            }
        }
    }
    if quoted {
        return Err(Error::Invalid(format!(
            "{file}: line {start}: a quoted cell is never closed"
        )));
    }
    if any || !cell.is_empty() {
        cells.push(cell);
        out.push((start, cells));
    }
    Ok(out)
}

/// Read rows written by [`to_csv`]. `file` names the text in messages.
pub fn from_csv(text: &str, file: &str) -> Result<Vec<Row>> {
    let recs = records(text, file)?;
    let Some(((_, header), body)) = recs.split_first() else {
        return Err(Error::Invalid(format!("{file}: empty, not a sweep's rows")));
    };
    if header.len() < FIXED.len() || header[..FIXED.len()] != FIXED {
        return Err(Error::Invalid(format!(
            "{file}: line 1: not a sweep's rows (the header starts `{}`)",
            FIXED.join(",")
        )));
    }
    enum Col {
        Value(String),
        Grasp(String, usize),
    }
    let mut cols = Vec::new();
    for h in &header[FIXED.len()..] {
        let grasp = [POSITION, ANGLE, REACHED]
            .iter()
            .position(|s| h.ends_with(s))
            .map(|k| {
                (
                    h[..h.len() - [POSITION, ANGLE, REACHED][k].len()].to_string(),
                    k,
                )
            });
        cols.push(match grasp {
            Some((l, k)) => Col::Grasp(l, k),
            None => Col::Value(h.clone()),
        });
    }
    let mut rows = Vec::new();
    for (line, r) in body {
        let bad = |what: String| Error::Invalid(format!("{file}: line {line}: {what}"));
        if r.len() != header.len() {
            return Err(bad(format!(
                "{} cells, the header has {}",
                r.len(),
                header.len()
            )));
        }
        let int = |k: usize| -> Result<u64> {
            r[k].parse()
                .map_err(|_| bad(format!("`{}`: `{}` is not a whole number", FIXED[k], r[k])))
        };
        let num = |name: &str, s: &str| -> Result<f64> {
            s.parse()
                .map_err(|_| bad(format!("`{name}`: `{s}` is not a number")))
        };
        let mut row = Row {
            execute: int(0)? as usize,
            draw: int(1)? as usize,
            runs: int(2)? as usize,
            seed: int(3)?,
            sim_seed: int(4)?,
            faults: r[5].clone(),
            status: r[6].clone(),
            reason: r[7].clone(),
            duration: num(FIXED[8], &r[8])?,
            replans: int(9)? as usize,
            values: Vec::new(),
            grasps: Vec::new(),
        };
        if row.runs == 0 || row.runs > super::MAX_RUNS || row.draw >= row.runs {
            return Err(bad(format!(
                "draw {} of a sweep of {} runs: a sweep has 1 to {} runs, its draws from 0",
                row.draw,
                row.runs,
                super::MAX_RUNS
            )));
        }
        if !["completed", "aborted", "handed_back", "error"].contains(&row.status.as_str()) {
            return Err(bad(format!(
                "`status`: `{}` is not a run's status",
                row.status
            )));
        }
        for (c, (col, s)) in cols.iter().zip(&r[FIXED.len()..]).enumerate() {
            if s.is_empty() {
                continue;
            }
            let name = &header[FIXED.len() + c];
            match col {
                Col::Value(n) => row.values.push((n.clone(), num(name, s)?)),
                Col::Grasp(l, k) => {
                    let g = match row.grasps.iter().position(|g| &g.label == l) {
                        Some(i) => &mut row.grasps[i],
                        None => {
                            row.grasps.push(GraspCell {
                                label: l.clone(),
                                position: f64::NAN,
                                angle: f64::NAN,
                                reached: false,
                            });
                            let n = row.grasps.len() - 1;
                            &mut row.grasps[n]
                        }
                    };
                    match k {
                        0 => g.position = num(name, s)?,
                        1 => g.angle = num(name, s)?,
                        _ => {
                            g.reached = match s.as_str() {
                                "true" => true,
                                "false" => false,
                                _ => {
                                    return Err(bad(format!(
                                        "`{name}`: `{s}` is not true or false"
                                    )))
                                }
                            }
                        }
                    }
                }
            }
        }
        rows.push(row);
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(draw: usize, status: &str, reason: &str, p: f64) -> Row {
        Row {
            execute: 1,
            draw,
            runs: 4,
            seed: 9,
            sim_seed: 123456789,
            faults: "base_error = uniform(-0.1, 0.1); latency = 0.03".into(),
            status: status.into(),
            reason: reason.into(),
            duration: 21.125,
            replans: 0,
            values: vec![
                ("base_error[0]".into(), 0.1 / 3.0),
                ("latency".into(), 0.03),
            ],
            grasps: vec![
                GraspCell {
                    label: "part/hole_1".into(),
                    position: p,
                    angle: 1e-3,
                    reached: p.is_finite(),
                },
                GraspCell {
                    label: "box/top:put_down".into(),
                    position: f64::NAN,
                    angle: f64::NAN,
                    reached: false,
                },
            ],
        }
    }

    fn same(a: &Row, b: &Row) -> bool {
        let num = |x: f64, y: f64| x == y || (x.is_nan() && y.is_nan());
        a.execute == b.execute
            && a.draw == b.draw
            && a.faults == b.faults
            && a.reason == b.reason
            && a.replans == b.replans
            && a.values == b.values
            && a.grasps.len() == b.grasps.len()
            && a.grasps.iter().zip(&b.grasps).all(|(g, h)| {
                g.label == h.label
                    && num(g.position, h.position)
                    && num(g.angle, h.angle)
                    && g.reached == h.reached
            })
    }

    #[test]
    fn rows_read_back_exactly_quotes_and_all() {
        let mut rows = vec![
            row(0, "completed", "", 0.000_351_234_567_891_2),
            row(
                3,
                "aborted",
                "segment 1: \"f_12\" did not converge, 92 mm\noff",
                f64::NAN,
            ),
        ];
        rows[0].replans = 2;
        let text = to_csv(&rows);
        assert!(text.starts_with("execute,draw,runs,seed,sim_seed,faults,status,reason,duration_s,replans,base_error[0],latency,part/hole_1.position_m,"));
        let back = from_csv(&text, "rows.csv").unwrap();
        assert_eq!(back.len(), 2);
        assert!(rows.iter().zip(&back).all(|(a, b)| same(a, b)));
    }

    #[test]
    fn broken_tables_are_refused_naming_the_line() {
        let text = to_csv(&[row(0, "completed", "", 1e-4)]);
        let e = |t: &str| from_csv(t, "r.csv").unwrap_err().to_string();
        assert!(e("").contains("r.csv: empty"));
        assert!(e("a,b\n1,2\n").contains("line 1: not a sweep's rows"));
        let short = text.replace(",true,", ",");
        assert!(e(&short).contains("r.csv: line 2: "));
        assert!(e(&text.replace("completed", "finished")).contains("line 2: `status`"));
        assert!(e(&text.replace(",21.125,", ",fast,")).contains("`duration_s`: `fast`"));
        assert!(e("\"open").contains("never closed"));
        // A sweep of no runs, or a draw past its end, from a file edited by hand.
        let zero = text.replacen("\n1,0,4,", "\n1,0,0,", 1);
        assert!(
            e(&zero).contains("line 2: draw 0 of a sweep of 0 runs"),
            "{}",
            e(&zero)
        );
        let past = text.replacen("\n1,0,4,", "\n1,4,4,", 1);
        assert!(e(&past).contains("draw 4 of a sweep of 4 runs"));
    }
}
