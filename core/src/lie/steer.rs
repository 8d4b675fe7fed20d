//! Steering a driftless system `ẋ = Σ g_i(x) u_i` with Lie brackets (Lafferriere and
//! Sussmann): an extended system with one fictitious input per bracket follows a straight
//! line to the goal; its inputs become backward P. Hall coordinates `h`, integrated along
//! the line; each coordinate becomes flows of the real fields (a bracket by its
//! commutator sequence); executed, planned again from where they end, until the error is
//! under a tolerance.

use super::field::{bracket, rank, VectorField};
use super::hall::{LieAlgebra, Word};
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector};

/// The most integration steps the flows of one plan may take.
const MAX_FLOW_STEPS: f64 = 1.0e7;

/// One flow of a real field: field `field` for the signed time `time`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Piece {
    /// The field (a generator's index).
    pub field: usize,
    /// How long (s; negative: backwards).
    pub time: f64,
}

/// How to steer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteerOptions {
    /// Stop once the error is under this.
    pub tol: f64,
    /// At most this many passes.
    pub passes: usize,
    /// Steps of the P. Hall coordinates' integration along the line.
    pub steps: usize,
    /// Longest step of a flow's integration.
    pub step: f64,
}

impl Default for SteerOptions {
    fn default() -> Self {
        SteerOptions {
            tol: 1e-10,
            passes: 8,
            steps: 400,
            step: 1e-3,
        }
    }
}

/// One pass: the P. Hall coordinates, the elements chosen to span, the flows, where
/// they end and how far from the goal.
#[derive(Debug, Clone, PartialEq)]
pub struct Pass {
    /// `h(T)`, one per element of the basis.
    pub h: Vec<f64>,
    /// The basis elements of the extended system (generators first, then the brackets
    /// that raise the rank).
    pub chosen: Vec<usize>,
    /// The flows, in the order executed.
    pub pieces: Vec<Piece>,
    /// Where they end.
    pub reached: DVector<f64>,
    /// Its distance from the goal.
    pub error: f64,
}

/// What steering did: each pass, and where the last one ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Steering {
    /// The passes in order.
    pub passes: Vec<Pass>,
}

impl Steering {
    /// Every pass's flows, in order.
    pub fn pieces(&self) -> Vec<Piece> {
        self.passes.iter().flat_map(|p| p.pieces.clone()).collect()
    }

    /// The error after each pass.
    pub fn errors(&self) -> Vec<f64> {
        self.passes.iter().map(|p| p.error).collect()
    }
}

/// The value of every chosen element at `x`, as columns.
fn columns(
    fields: &[&dyn VectorField],
    lie: &LieAlgebra,
    chosen: &[usize],
    x: &[f64],
) -> Result<Vec<DVector<f64>>> {
    chosen
        .iter()
        .map(|&w| bracket(fields, &lie.basis, w, x).map(|(v, _)| v))
        .collect()
}

/// The basis elements, in order, that raise the rank at `x` until it is `n`.
pub fn spanning(fields: &[&dyn VectorField], lie: &LieAlgebra, x: &[f64]) -> Result<Vec<usize>> {
    let n = x.len();
    // As many generators as directions, spanning: no brackets needed, one rank test.
    let m = lie.basis.m;
    if m == n {
        let cols = (0..m)
            .map(|w| bracket(fields, &lie.basis, w, x).map(|(v, _)| v))
            .collect::<Result<Vec<_>>>()?;
        if rank(&cols).rank == n {
            return Ok((0..m).collect());
        }
    }
    let mut chosen = Vec::new();
    let mut cols: Vec<DVector<f64>> = Vec::new();
    let mut have = 0;
    for w in 0..lie.basis.len() {
        let (v, _) = bracket(fields, &lie.basis, w, x)?;
        cols.push(v);
        let r = rank(&cols).rank;
        if r > have {
            have = r;
            chosen.push(w);
            if have == n {
                return Ok(chosen);
            }
        } else {
            cols.pop();
        }
    }
    Err(Error::Invalid(format!(
        "the fields and their brackets to order {} span {have} of the {n} directions at {:?}: the system is not controllable there at this order",
        lie.basis.order, x
    )))
}

/// `ḣ` for the inputs `v` (one per element) at coordinates `h`: the columns
/// `Ad_{e^{−h_1 B_1}} ⋯ Ad_{e^{−h_{k−1} B_{k−1}}} B_k` form a unit lower-triangular
/// matrix `A(h)`, and `A(h) ḣ = v` is solved by forward substitution.
fn h_dot(lie: &LieAlgebra, central: &[bool], h: &[f64], v: &[f64]) -> Vec<f64> {
    let n = h.len();
    let mut dh = vec![0.0; n];
    let mut cols = Vec::with_capacity(n);
    for k in 0..n {
        let mut y = vec![0.0; n];
        y[k] = 1.0;
        for i in (0..k).rev() {
            if h[i] != 0.0 && !central[i] {
                y = lie.exp_ad(i, -h[i], &y);
            }
        }
        cols.push(y);
    }
    for k in 0..n {
        let mut s = v[k];
        for (j, col) in cols.iter().enumerate().take(k) {
            s -= col[k] * dh[j];
        }
        dh[k] = s;
    }
    dh
}

/// The commutator sequence of element `w` with step `eps`:
/// `seq([L, R]) = seq(L) seq(R) seq(L)⁻¹ seq(R)⁻¹`, which flows `e^{eps^k [L, R]}` to
/// leading order; with `swap`, the top-level factors exchanged (`e^{−eps^k [L, R]}`).
fn sequence(lie: &LieAlgebra, w: usize, eps: f64, swap: bool, out: &mut Vec<Piece>) {
    match lie.basis.word(w) {
        Word::Gen(i) => out.push(Piece {
            field: i,
            time: eps,
        }),
        Word::Br(l, r) => {
            let (l, r) = if swap { (r, l) } else { (l, r) };
            let start = out.len();
            sequence(lie, l, eps, false, out);
            let mid = out.len();
            sequence(lie, r, eps, false, out);
            let end = out.len();
            let inverse = |s: &[Piece]| {
                s.iter()
                    .rev()
                    .map(|p| Piece {
                        field: p.field,
                        time: -p.time,
                    })
                    .collect::<Vec<_>>()
            };
            let (il, ir) = (inverse(&out[start..mid]), inverse(&out[mid..end]));
            out.extend(il);
            out.extend(ir);
        }
    }
}

/// The flows that realise `e^{h B_w}`: a generator's own flow, a bracket's commutator
/// sequence with `eps = |h|^{1/k}` (its factors swapped when `h < 0`).
fn pieces_of(lie: &LieAlgebra, w: usize, h: f64, out: &mut Vec<Piece>) {
    match lie.basis.word(w) {
        Word::Gen(i) => out.push(Piece { field: i, time: h }),
        Word::Br(..) => {
            let eps = h.abs().powf(1.0 / lie.basis.degree(w) as f64);
            sequence(lie, w, eps, h < 0.0, out);
        }
    }
}

/// Flow `x` along `pieces` in order (RK4, steps of at most `step`).
pub fn flow(
    fields: &[&dyn VectorField],
    pieces: &[Piece],
    x: &DVector<f64>,
    step: f64,
) -> Result<DVector<f64>> {
    if !(step.is_finite() && step > 0.0) {
        return Err(Error::Invalid(format!(
            "a flow's step must be positive, got {step}"
        )));
    }
    let total: f64 = pieces.iter().map(|p| (p.time.abs() / step).ceil()).sum();
    if total > MAX_FLOW_STEPS || total.is_nan() {
        return Err(Error::Invalid(format!(
            "the flows take {total:.3e} integration steps, more than {MAX_FLOW_STEPS:.0e}: the goal is too far, or the fields chosen nearly dependent"
        )));
    }
    let mut x = x.clone();
    let eval = |i: usize, x: &DVector<f64>| -> Result<DVector<f64>> {
        let v = fields[i].value(x.as_slice())?;
        if v.len() != x.len() {
            return Err(Error::Invalid(format!(
                "field `{}` gave {} components for a state of {}",
                fields[i].name(),
                v.len(),
                x.len()
            )));
        }
        Ok(DVector::from_vec(v))
    };
    for p in pieces {
        let f = fields.get(p.field).ok_or_else(|| {
            Error::Invalid(format!(
                "a piece flows field {} of {}",
                p.field,
                fields.len()
            ))
        })?;
        if let Some(end) = f.flow(x.as_slice(), p.time) {
            let end = end?;
            if end.len() != x.len() || end.iter().any(|v| !v.is_finite()) {
                return Err(Error::Invalid(format!(
                    "field `{}`'s flow gave {} coordinates of {}, or one not finite",
                    f.name(),
                    end.len(),
                    x.len()
                )));
            }
            x = DVector::from_vec(end);
            continue;
        }
        let n = (p.time.abs() / step).ceil().max(1.0) as usize;
        let dt = p.time / n as f64;
        for _ in 0..n {
            let k1 = eval(p.field, &x)?;
            let k2 = eval(p.field, &(&x + &k1 * (dt / 2.0)))?;
            let k3 = eval(p.field, &(&x + &k2 * (dt / 2.0)))?;
            let k4 = eval(p.field, &(&x + &k3 * dt))?;
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
        }
    }
    Ok(x)
}

/// One pass from `x0` toward `goal`: the extended system follows the straight line in
/// unit time, its inputs solved at each instant from the chosen elements' values; `h` is
/// integrated along it (RK4); every coordinate whose element's field does not vanish on
/// the line becomes flows, executed from the last element to the first.
pub fn plan_pass(
    fields: &[&dyn VectorField],
    lie: &LieAlgebra,
    x0: &DVector<f64>,
    goal: &DVector<f64>,
    options: &SteerOptions,
) -> Result<Pass> {
    let n = x0.len();
    if goal.len() != n {
        return Err(Error::Invalid(format!(
            "the goal has {} coordinates, the state {n}",
            goal.len()
        )));
    }
    let chosen = spanning(fields, lie, x0.as_slice())?;
    let size = lie.basis.len();
    let velocity = goal - x0;
    let inputs = |t: f64| -> Result<Vec<f64>> {
        let x = x0 + &velocity * t;
        let cols = columns(fields, lie, &chosen, x.as_slice())?;
        let m = DMatrix::from_columns(&cols);
        if cols.iter().any(|c| c.iter().any(|v| !v.is_finite())) {
            return Err(Error::Invalid(format!(
                "the chosen fields are not finite on the line to the goal, at t = {t:.3}"
            )));
        }
        // One SVD for the rank (the rule of `rank`) and the solve.
        let svd = m.svd(true, true);
        let top = svd.singular_values.max();
        let tolerance = n.max(cols.len()) as f64 * top * 1e-10;
        let have = svd
            .singular_values
            .iter()
            .filter(|&&s| s > tolerance)
            .count();
        if have < n {
            return Err(Error::Invalid(format!(
                "the chosen fields lose rank ({have} of {n}) on the line to the goal, at t = {t:.3}"
            )));
        }
        let v = svd
            .solve(&velocity, tolerance)
            .map_err(|e| Error::Invalid(format!("extended inputs: {e}")))?;
        let mut full = vec![0.0; size];
        for (&w, &vi) in chosen.iter().zip(v.iter()) {
            full[w] = vi;
        }
        Ok(full)
    };
    let steps = options.steps.max(1);
    let dt = 1.0 / steps as f64;
    let mut h = vec![0.0; size];
    let central: Vec<bool> = (0..size).map(|a| lie.central(a)).collect();
    let mut next: Option<Vec<f64>> = None;
    for s in 0..steps {
        let t = s as f64 * dt;
        // The step's end is the next step's start: solved once.
        let va = match next.take() {
            Some(v) => v,
            None => inputs(t)?,
        };
        let (vm, vb) = (inputs(t + dt / 2.0)?, inputs(t + dt)?);
        next = Some(vb.clone());
        let add = |h: &[f64], k: &[f64], f: f64| -> Vec<f64> {
            h.iter().zip(k).map(|(a, b)| a + f * b).collect()
        };
        let k1 = h_dot(lie, &central, &h, &va);
        let k2 = h_dot(lie, &central, &add(&h, &k1, dt / 2.0), &vm);
        let k3 = h_dot(lie, &central, &add(&h, &k2, dt / 2.0), &vm);
        let k4 = h_dot(lie, &central, &add(&h, &k3, dt), &vb);
        for i in 0..size {
            h[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    // An element whose field vanishes on the line contributes nothing: no flows for it.
    let mut pieces = Vec::new();
    for w in (0..size).rev() {
        // Rounding leaves traces where the line needs none of an element.
        if h[w].abs() < 1e-13 {
            continue;
        }
        let alive = chosen.contains(&w)
            || [0.0, 0.5, 1.0].iter().try_fold(false, |any, &t| {
                let x = x0 + &velocity * t;
                bracket(fields, &lie.basis, w, x.as_slice()).map(|(v, _)| any || v.norm() > 1e-12)
            })?;
        if alive {
            pieces_of(lie, w, h[w], &mut pieces);
        }
    }
    let reached = flow(fields, &pieces, x0, options.step)?;
    let error = (&reached - goal).norm();
    Ok(Pass {
        h,
        chosen,
        pieces,
        reached,
        error,
    })
}

/// Steer from `x0` to `goal`: passes planned from where the last one ended, until the
/// error is under `options.tol`, stops shrinking, or `options.passes` are done (the
/// errors say how far it got); none where the start is the goal. A first pass that ends
/// no nearer than the start is an error: the goal is too far for one straight line.
pub fn steer(
    fields: &[&dyn VectorField],
    lie: &LieAlgebra,
    x0: &DVector<f64>,
    goal: &DVector<f64>,
    options: &SteerOptions,
) -> Result<Steering> {
    let mut passes: Vec<Pass> = Vec::new();
    let mut x = x0.clone();
    let start = (x0 - goal).norm();
    if start < options.tol {
        return Ok(Steering { passes });
    }
    for _ in 0..options.passes.max(1) {
        let pass = plan_pass(fields, lie, &x, goal, options)?;
        let before = passes.last().map_or(start, |p| p.error);
        if pass.error >= before || pass.error.is_nan() {
            if passes.is_empty() {
                return Err(Error::Invalid(format!(
                    "the first pass ends {:.3e} from the goal, no nearer than the start ({start:.3e}): the goal is too far for one straight line; give nearer goals",
                    pass.error
                )));
            }
            break;
        }
        x = pass.reached.clone();
        let done = pass.error < options.tol;
        passes.push(pass);
        if done {
            break;
        }
    }
    Ok(Steering { passes })
}

#[cfg(test)]
mod tests {
    use super::super::field::Analytic;
    use super::super::hall::HallBasis;
    use super::super::jet::Jet;
    use super::*;

    fn c(v: f64) -> Jet {
        Jet::constant(v)
    }

    fn v(x: &[f64]) -> DVector<f64> {
        DVector::from_column_slice(x)
    }

    fn brockett() -> (Analytic, Analytic) {
        (
            Analytic::new("g1", 3, |x| vec![c(1.0), c(0.0), -&x[1]]),
            Analytic::new("g2", 3, |x| vec![c(0.0), c(1.0), x[0].clone()]),
        )
    }

    /// T2.1–T2.3: the Brockett integrator is nilpotent of step 2, so one pass at order 2
    /// is exact; the pieces are the commutator first, then `g2`, then `g1`, and executed
    /// the other way round they end at (1, 1, 3).
    #[test]
    fn the_brockett_integrator_is_steered_exactly_in_one_pass() {
        let (g1, g2) = brockett();
        let fields: [&dyn VectorField; 2] = [&g1, &g2];
        let lie = LieAlgebra::new(HallBasis::new(2, 2).unwrap()).unwrap();
        let (b, _) = bracket(&fields, &lie.basis, 2, &[1.0, 2.0, 3.0]).unwrap();
        assert_eq!(b.as_slice(), [0.0, 0.0, 2.0]);
        let o = SteerOptions::default();
        let p = plan_pass(&fields, &lie, &v(&[0.0; 3]), &v(&[1.0, 1.0, 1.0]), &o).unwrap();
        for (a, b) in p.h.iter().zip([1.0, 1.0, 1.0]) {
            assert!((a - b).abs() < 1e-12, "{:?}", p.h);
        }
        let times: Vec<(usize, f64)> = p.pieces.iter().map(|q| (q.field, q.time)).collect();
        let want = [(0, 1.0), (1, 1.0), (0, -1.0), (1, -1.0), (1, 1.0), (0, 1.0)];
        assert_eq!(times.len(), want.len());
        for (a, b) in times.iter().zip(want) {
            assert!(a.0 == b.0 && (a.1 - b.1).abs() < 1e-12, "{times:?}");
        }
        assert!(p.error < 1e-12, "{}", p.error);
        let mut wrong = p.pieces.clone();
        wrong.reverse();
        // B1, B2, then B3's commutator.
        let wrong = [wrong[0], wrong[1]]
            .into_iter()
            .chain(p.pieces[..4].iter().copied())
            .collect::<Vec<_>>();
        let x = flow(&fields, &wrong, &v(&[0.0; 3]), 1e-3).unwrap();
        assert!((x - v(&[1.0, 1.0, 3.0])).norm() < 1e-12);
        // T2.3: h3 < 0, so the commutator starts with g2; ε = √1.625.
        let p = plan_pass(
            &fields,
            &lie,
            &v(&[0.5, -1.0, 2.0]),
            &v(&[-1.0, 0.5, 0.25]),
            &o,
        )
        .unwrap();
        for (a, b) in p.h.iter().zip([-1.5, 1.5, -1.625]) {
            assert!((a - b).abs() < 1e-12, "{:?}", p.h);
        }
        assert_eq!(p.pieces[0].field, 1);
        assert!((p.pieces[0].time - 1.625_f64.sqrt()).abs() < 1e-12);
        assert!(p.error < 1e-12, "{}", p.error);
    }

    /// T2.4: the free nilpotent system of step 3 from 0: `h(1)` is the goal itself, the
    /// 26 flows leave exactly `ε³/2` in x4 and x5 (error 0.1161895004), and a second pass
    /// is exact.
    #[test]
    fn the_step_3_system_takes_two_passes() {
        let g1 = Analytic::new("g1", 5, |_| vec![c(1.0), c(0.0), c(0.0), c(0.0), c(0.0)]);
        let g2 = Analytic::new("g2", 5, |x| {
            vec![
                c(0.0),
                c(1.0),
                x[0].clone(),
                &x[0] * &x[0] * 0.5,
                &x[0] * &x[1],
            ]
        });
        let fields: [&dyn VectorField; 2] = [&g1, &g2];
        let lie = LieAlgebra::new(HallBasis::new(2, 3).unwrap()).unwrap();
        let goal = v(&[1.0, -0.5, 0.3, 0.2, -0.4]);
        let o = SteerOptions::default();
        let s = steer(&fields, &lie, &v(&[0.0; 5]), &goal, &o).unwrap();
        let first = &s.passes[0];
        for (a, b) in first.h.iter().zip(goal.iter()) {
            assert!((a - b).abs() < 1e-12, "{:?}", first.h);
        }
        assert_eq!(first.pieces.len(), 26);
        let e = 0.3_f64.powf(1.5) / 2.0;
        let want = v(&[1.0, -0.5, 0.3, 0.2 + e, -0.4 + e]);
        assert!((&first.reached - &want).norm() < 1e-10, "{}", first.reached);
        assert!(
            (first.error - 0.116_189_500_4).abs() < 1e-9,
            "{}",
            first.error
        );
        assert_eq!(s.passes.len(), 2);
        assert!(s.passes[1].error < 1e-10, "{:?}", s.errors());
    }

    /// T2.5: the unicycle. Parallel parking by d = 0.1 ends at the closed form
    /// (ε(cos ε − 1), ε sin ε, 0), ε = √d; the general goal's h and its errors per pass.
    #[test]
    fn the_unicycle_parks_and_converges_pass_by_pass() {
        let g1 = Analytic::new("drive", 3, |x| vec![x[2].cos(), x[2].sin(), c(0.0)]);
        let g2 = Analytic::new("turn", 3, |_| vec![c(0.0), c(0.0), c(1.0)]);
        // [drive, turn] = (sin θ, −cos θ, 0) points −y at θ = 0: parking by +d is
        // h3 = −d, the commutator started by the turn.
        let fields: [&dyn VectorField; 2] = [&g1, &g2];
        let lie = LieAlgebra::new(HallBasis::new(2, 2).unwrap()).unwrap();
        let o = SteerOptions::default();
        for (d, want, err) in [
            (0.1, [-0.015_680_065_2, 0.098_341_646_9], 0.015_767_516_6),
            (0.4, [-0.122_330_554_7, 0.373_861_615_4], 0.125_091_885_3),
        ] {
            let p = plan_pass(&fields, &lie, &v(&[0.0; 3]), &v(&[0.0, d, 0.0]), &o).unwrap();
            assert!((p.h[2] + d).abs() < 1e-12, "{:?}", p.h);
            assert!(p.h[0].abs() < 1e-12 && p.h[1].abs() < 1e-12);
            assert_eq!(p.pieces.len(), 4);
            assert_eq!((p.pieces[0].field, p.pieces[1].field), (1, 0));
            assert!((p.reached[0] - want[0]).abs() < 1e-9, "{}", p.reached);
            assert!((p.reached[1] - want[1]).abs() < 1e-9, "{}", p.reached);
            assert!((p.error - err).abs() < 1e-9, "{}", p.error);
        }
        let goal = v(&[0.3, 0.2, 0.4]);
        let s = steer(&fields, &lie, &v(&[0.0; 3]), &goal, &o).unwrap();
        for (a, b) in s.passes[0]
            .h
            .iter()
            .zip([0.331_533_259_7, 0.4, -0.071_009_833_3])
        {
            assert!((a - b).abs() < 1e-9, "{:?}", s.passes[0].h);
        }
        let e = s.errors();
        assert!((e[0] - 4.107_066e-3).abs() < 1e-8, "{e:?}");
        assert!((e[1] - 1.370_273e-5).abs() < 1e-10, "{e:?}");
        assert!(e[2] < 1e-10 && e[2] > 1e-12, "{e:?}");
    }
}
