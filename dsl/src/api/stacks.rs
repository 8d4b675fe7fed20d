//! Priority stacks solved from a script: `priority_solve` on levels given as matrices.

use super::plan::{check_keys, opt_num};
use super::values::Matrix;
use super::{numbers, script_error, Fallible};
use crate::docs::Registry;
use rhai::{Array, Dynamic, Map};

fn matrix_of(d: &Dynamic, what: &str) -> Fallible<nalgebra::DMatrix<f64>> {
    if let Some(m) = d.read_lock::<Matrix>() {
        return Ok(m.0.clone());
    }
    let rows = d
        .read_lock::<Array>()
        .ok_or_else(|| script_error(format!("{what}: expected a Matrix or an array of rows")))?;
    let mut out = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        let a = r
            .read_lock::<Array>()
            .ok_or_else(|| script_error(format!("{what}[{i}]: expected an array of numbers")))?;
        out.push(numbers(&a, &format!("{what}[{i}]"))?);
    }
    let c = out.first().map_or(0, Vec::len);
    if out.iter().any(|r| r.len() != c) {
        return Err(script_error(format!("{what}: rows of different lengths")));
    }
    Ok(nalgebra::DMatrix::from_fn(out.len(), c, |i, k| out[i][k]))
}

/// `priority_solve(levels, options)`: the stack solvers on levels given in the script.
/// A level is `#{ jacobian, target }` (equality) or `#{ jacobian, lower, upper }`
/// (inequality `lower ≤ J q̇ ≤ upper`, hierarchical QP only).
fn priority_solve(levels: &Array, m: &Map) -> Fallible<Array> {
    use strata_core::control::{solve_cascade, solve_nullspace, Damping, Hqp, HqpLevel, Level};
    check_keys(
        m,
        "priority_solve",
        &["solver", "lower", "upper", "mu0", "sigma0"],
    )?;
    let vector = |l: &Map, key: &str, k: usize| -> Fallible<Option<nalgebra::DVector<f64>>> {
        match l.get(key) {
            Some(v) => {
                let a = v
                    .read_lock::<Array>()
                    .ok_or_else(|| script_error(format!("levels[{k}].{key}: expected an array")))?;
                Ok(Some(nalgebra::DVector::from_vec(numbers(
                    &a,
                    &format!("levels[{k}].{key}"),
                )?)))
            }
            None => Ok(None),
        }
    };
    let mut eq: Vec<Level> = Vec::new();
    let mut hl: Vec<HqpLevel> = Vec::new();
    let mut n = None;
    let mut any_ineq = false;
    for (k, l) in levels.iter().enumerate() {
        let l = l.read_lock::<Map>().ok_or_else(|| {
            script_error(format!(
                "levels[{k}]: expected #{{ jacobian, target }} or #{{ jacobian, lower, upper }}"
            ))
        })?;
        let j = matrix_of(
            l.get("jacobian")
                .ok_or_else(|| script_error(format!("levels[{k}]: no jacobian")))?,
            &format!("levels[{k}].jacobian"),
        )?;
        if *n.get_or_insert(j.ncols()) != j.ncols() {
            return Err(script_error(format!(
                "levels[{k}]: {} columns, the first level has {}",
                j.ncols(),
                n.unwrap_or(0)
            )));
        }
        match (vector(&l, "target", k)?, vector(&l, "lower", k)?, vector(&l, "upper", k)?) {
            (Some(t), None, None) if t.len() == j.nrows() => {
                let level = Level { jacobian: j, target: t };
                hl.push(HqpLevel::equality(&level));
                eq.push(level);
            }
            (None, Some(lo), Some(hi)) if lo.len() == j.nrows() && hi.len() == j.nrows() => {
                any_ineq = true;
                hl.push(HqpLevel::inequality(j, lo, hi));
            }
            _ => return Err(script_error(format!("levels[{k}]: give `target` (equality) or `lower` and `upper` (inequality), one number per Jacobian row ({})", j.nrows()))),
        }
    }
    let n = n.unwrap_or(0);
    let bound = |k: &str, dv: f64| -> Fallible<nalgebra::DVector<f64>> {
        match m.get(k) {
            Some(v) => {
                let a = v
                    .read_lock::<Array>()
                    .ok_or_else(|| script_error(format!("{k}: expected an array")))?;
                let x = numbers(&a, k)?;
                if x.len() != n {
                    return Err(script_error(format!(
                        "{k}: expected {n} numbers, got {}",
                        x.len()
                    )));
                }
                Ok(nalgebra::DVector::from_vec(x))
            }
            None => Ok(nalgebra::DVector::from_element(n, dv)),
        }
    };
    let solver = match m.get("solver").map(|v| v.clone().into_string()) {
        None => {
            if any_ineq {
                "qp".to_string()
            } else {
                "nullspace".to_string()
            }
        }
        Some(Ok(s)) => s,
        Some(Err(t)) => return Err(script_error(format!("solver: expected a name, got {t}"))),
    };
    if any_ineq && solver != "qp" {
        return Err(script_error(format!(
            "inequality levels need solver \"qp\", not \"{solver}\""
        )));
    }
    let qd = match solver.as_str() {
        "nullspace" => solve_nullspace(
            &eq,
            n,
            Damping {
                mu0: opt_num(m, "mu0", 0.0)?,
                sigma0: opt_num(m, "sigma0", 0.0)?,
            },
        ),
        "qp" => Hqp::new(n)
            .solve(&hl, &bound("lower", -1e3)?, &bound("upper", 1e3)?)
            .map_err(script_error)?
            .clone(),
        "clarabel" => solve_cascade(&eq, &bound("lower", -1e3)?, &bound("upper", 1e3)?)
            .map_err(script_error)?,
        other => {
            return Err(script_error(format!(
                "solver: expected \"nullspace\", \"qp\" or \"clarabel\", got \"{other}\""
            )))
        }
    };
    Ok(qd.iter().map(|&x| Dynamic::from(x)).collect())
}

pub(super) fn register(reg: &mut Registry<'_>) {
    reg.section("Control: priority stacks");
    reg.doc("matrix(rows: array) -> Matrix", "A matrix from its rows.")
        .register_fn("matrix", |rows: Array| -> Fallible<Matrix> {
            Ok(Matrix(matrix_of(&Dynamic::from_array(rows), "matrix")?))
        });
    reg.doc("priority_solve(levels: array, options: map) -> array", "Velocities for levels in strict priority (first highest): `#{ jacobian, target }` (equality) or `#{ jacobian, lower, upper }` (inequality). Solvers: damped null-space projection (`nullspace`, default for equality stacks; `mu0`, `sigma0`, default undamped), the hierarchical QP (`qp`, default with inequalities) or Clarabel's cascade (`clarabel`), within `lower` ≤ q̇ ≤ `upper` (default ±1000).")
        .register_fn("priority_solve", |levels: Array, m: Map| priority_solve(&levels, &m));
    reg.doc(
        "priority_solve(levels: array) -> array",
        "The same, undamped null-space projection.",
    )
    .register_fn("priority_solve", |levels: Array| {
        priority_solve(&levels, &Map::new())
    });
}
