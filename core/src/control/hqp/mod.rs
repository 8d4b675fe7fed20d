//! Hierarchical QP with inequalities at every level (the book's "Tasks and priorities"; Kanoun et al.
//! 2011, Escande et al. 2014): a dense, preallocated primal active-set solver for small
//! problems (a few dozen variables and rows).
//!
//! Semantics. The hard level 0 is the box `lower ≤ x ≤ upper`. Level k (1-based) minimises
//! the violation of its own rows,
//! `½|J_k x − b_k|² + ½ Σ_i dist(C_k,i x, [l_k,i, u_k,i])²`,
//! over the points that are optimal for every level above it. Since the optimal slack of a
//! level is unique, that set is: the box, every higher equality row held at its reached
//! value `J_j x = J_j x*`, every higher inequality row that was violated at the optimum
//! held at its reached value (its slack frozen), and every higher inequality row that was
//! satisfied kept as the inequality `l ≤ C x ≤ u`. After the last level, the remaining
//! freedom (if any) is spent on the least-norm solution `min ½|x|²`, which makes the answer
//! unique; an equality-only stack without active bounds therefore gives exactly the
//! undamped null-space solution ([`super::solve_nullspace`] with [`super::Damping::NONE`]).
//!
//! Method. Frozen rows are never stored: `x` moves only in an orthonormal basis `Z` of
//! their null space, shrunk after each level by a rank-revealing QR. Within a level, a
//! primal active-set method keeps a working set of hard inequalities (box rows and
//! satisfied higher rows, held at one of their bounds) and a set of the level's own
//! inequality rows that are in the objective (violated, aimed at their nearer bound;
//! eliminating the slack variables of the textbook formulation). Each iteration solves the
//! equality-constrained least squares on the current face by Householder QR of the
//! working normals projected on `Z`, then a column-pivoted complete orthogonal
//! decomposition (least-norm step), then a ratio test. Everything is re-factorised each
//! iteration: at these sizes that costs about a microsecond. After the buffers have grown
//! to the problem's size, a solve allocates nothing.
//!
//! Degeneracy. Steps and corrections at rounding level are ignored by the ratio test (they
//! would appear blocked by rows dependent on the working set); once a stationary point
//! brings no decrease of the objective, the row to release is chosen by Bland's rule with a
//! looser multiplier tolerance, and after a few such points the (feasible) point is taken as
//! optimal: there the multipliers only flip with rounding. Tested on 600 000 degenerate
//! random problems (repeated, dependent, zero and badly scaled rows, fixed variables)
//! without hitting the cap.
//!
//! Warm start. The final sets of every level are kept between calls. The next call first
//! solves each level's face directly from the level's start point with the previous sets
//! and accepts the result if it passes the full optimality test (primal feasibility, the
//! signs of the multipliers and of the slacks); otherwise it runs the active-set method
//! from scratch. The cold path ends with that same face solve (its first iteration is
//! one), so a problem solved twice gives bitwise identical answers. The iteration cap is
//! fixed and nothing is random.
//!
//! There is no damping: near a singularity the least squares are solved exactly down to
//! singular values of 1e-10·σ_max, and it is the bounds that keep `x` finite.

use super::Level;
use nalgebra::{DMatrix, DVector};

/// Feasibility tolerance: a row is satisfied within `FEAS_TOL·(1 + |row|)`.
const FEAS_TOL: f64 = 1e-10;
/// Multipliers (per unit normal) above `−DUAL_TOL·(1 + Σ_i |a_i||r_i|)` count as
/// non-negative (the sum bounds the terms of the gradient `−Σ a_i r_i`).
const DUAL_TOL: f64 = 1e-10;
/// After a stationary point without decrease of the objective (degenerate or
/// rounding-driven cycling), multipliers down to `−STALL_DUAL_TOL·scale` are accepted and
/// the row to drop is chosen by Bland's rule (lowest index).
const STALL_DUAL_TOL: f64 = 1e-7;
/// Stationary points in a row without decrease after which the point is accepted.
const STALL_LIMIT: usize = 4;
/// A constraint whose normal, projected on the free directions, is shorter than this
/// fraction of its norm is dependent (and does not block a step).
const DEP_TOL: f64 = 1e-10;
/// Least-squares rank: diagonal entries of the pivoted QR below this fraction of the first
/// (or of the largest row norm, if larger) are treated as zero (singular values below about
/// 1e-10·σ_max).
const RANK_TOL: f64 = 1e-10;
/// Steps shorter than `ROUNDING·(1 + |x|∞)` along a row are rounding noise.
const ROUNDING: f64 = 1e-14;
/// Default cap on active-set iterations per level.
const DEFAULT_MAX_ITERATIONS: usize = 200;
const NONE: usize = usize::MAX;

/// One priority level of [`Hqp`]: equality rows `J x = b` and inequality rows
/// `l ≤ C x ≤ u`, whose violations the level minimises in the least-squares sense.
///
/// Either part may have zero rows. Inequality bounds may be infinite (one-sided rows);
/// a row with `l = u` acts as an equality.
#[derive(Debug, Clone, PartialEq)]
pub struct HqpLevel {
    /// Equality Jacobian `J`, `m_e × n`.
    pub eq_jacobian: DMatrix<f64>,
    /// Equality target `b`, length `m_e`.
    pub eq_target: DVector<f64>,
    /// Inequality Jacobian `C`, `m_i × n`.
    pub ineq_jacobian: DMatrix<f64>,
    /// Lower bounds `l`, length `m_i` (may be `−∞`).
    pub ineq_lower: DVector<f64>,
    /// Upper bounds `u`, length `m_i` (may be `+∞`).
    pub ineq_upper: DVector<f64>,
}

impl HqpLevel {
    /// An equality level `J x = ė*` from a [`Level`] (copies it; `From<Level>` moves).
    pub fn equality(level: &Level) -> Self {
        Self::from(level.clone())
    }

    /// An inequality level `lower ≤ C x ≤ upper` without equality rows.
    pub fn inequality(jacobian: DMatrix<f64>, lower: DVector<f64>, upper: DVector<f64>) -> Self {
        let n = jacobian.ncols();
        HqpLevel {
            eq_jacobian: DMatrix::zeros(0, n),
            eq_target: DVector::zeros(0),
            ineq_jacobian: jacobian,
            ineq_lower: lower,
            ineq_upper: upper,
        }
    }

    /// Adds inequality rows `lower ≤ C x ≤ upper` to this level (replacing any it had).
    pub fn with_inequalities(
        mut self,
        jacobian: DMatrix<f64>,
        lower: DVector<f64>,
        upper: DVector<f64>,
    ) -> Self {
        self.ineq_jacobian = jacobian;
        self.ineq_lower = lower;
        self.ineq_upper = upper;
        self
    }
}

impl From<Level> for HqpLevel {
    fn from(level: Level) -> Self {
        let n = level.jacobian.ncols();
        HqpLevel {
            eq_jacobian: level.jacobian,
            eq_target: level.target,
            ineq_jacobian: DMatrix::zeros(0, n),
            ineq_lower: DVector::zeros(0),
            ineq_upper: DVector::zeros(0),
        }
    }
}

/// Why [`Hqp::solve`] failed. Levels are 1-based; level 0 is the hard bounds and level
/// `K + 1` the final least-norm selection.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HqpError {
    /// A matrix or vector has the wrong size.
    #[error("level {level}: {what} has size {found}, expected {expected}")]
    Dimension {
        /// The level (0: the bounds).
        level: usize,
        /// Which input.
        what: &'static str,
        /// The size the solver needs.
        expected: usize,
        /// The size given.
        found: usize,
    },
    /// A NaN or infinite entry where a finite one is needed (targets, Jacobians), or a NaN
    /// bound.
    #[error("level {level}: non-finite entry in {what}")]
    NonFinite {
        /// The level (0: the bounds).
        level: usize,
        /// Which input.
        what: &'static str,
    },
    /// The hard bounds are empty: `lower > upper` (or `lower = +∞`, `upper = −∞`).
    #[error("hard bound {index} is infeasible: lower {lower} > upper {upper}")]
    InfeasibleBounds {
        /// The variable.
        index: usize,
        /// Its lower bound.
        lower: f64,
        /// Its upper bound.
        upper: f64,
    },
    /// An inequality row with `lower > upper` (or `lower = +∞`, `upper = −∞`).
    #[error("level {level}: inequality row {row} is empty: lower {lower} > upper {upper}")]
    InvertedInequality {
        /// The level.
        level: usize,
        /// The row.
        row: usize,
        /// Its lower bound.
        lower: f64,
        /// Its upper bound.
        upper: f64,
    },
    /// The active-set method hit its iteration cap ([`Hqp::with_max_iterations`]).
    #[error("level {level}: no optimum after {iterations} active-set iterations")]
    IterationLimit {
        /// The level.
        level: usize,
        /// Iterations spent on it.
        iterations: usize,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Side {
    Lower,
    Upper,
}

impl Side {
    fn sign(self) -> f64 {
        match self {
            Side::Lower => -1.0,
            Side::Upper => 1.0,
        }
    }
}

/// The final sets of one level, kept for the next call: working hard rows by global id
/// (`i < n`: box row of variable i; then the inequality rows of all levels in order) and
/// objective inequality rows by row index.
#[derive(Debug, Clone, Default)]
struct Warm {
    valid: bool,
    hard: Vec<(usize, Side)>,
    soft: Vec<(usize, Side)>,
}

enum Block {
    Hard(usize, Side),
    Soft(usize, Side),
}

/// Hierarchical QP solver with preallocated buffers and warm-start active sets.
///
/// ```
/// use nalgebra::{DMatrix, DVector};
/// use strata_core::control::{Hqp, HqpLevel};
/// // Level 1: x0 + x1 ≤ 1; level 2: x = (0.9, 0.6). The box is |x_i| ≤ 1.
/// let levels = [
///     HqpLevel::inequality(
///         DMatrix::from_row_slice(1, 2, &[1.0, 1.0]),
///         DVector::from_element(1, f64::NEG_INFINITY),
///         DVector::from_element(1, 1.0),
///     ),
///     HqpLevel::equality(&strata_core::control::Level {
///         jacobian: DMatrix::identity(2, 2),
///         target: DVector::from_vec(vec![0.9, 0.6]),
///     }),
/// ];
/// let bound = DVector::from_element(2, 1.0);
/// let mut hqp = Hqp::new(2);
/// let x = hqp.solve(&levels, &-&bound, &bound).unwrap();
/// assert!((x[0] - 0.65).abs() < 1e-12 && (x[1] - 0.35).abs() < 1e-12);
/// ```
#[derive(Debug, Clone)]
pub struct Hqp {
    n: usize,
    max_iterations: usize,
    iterations: usize,
    x: DVector<f64>,
    // Hard rows (row-major, n per row): bounds, then satisfied higher inequality rows.
    g: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    gnorm: Vec<f64>,
    gid: Vec<usize>,
    in_w: Vec<bool>,
    id_to_hard: Vec<usize>,
    /// Working set: hard rows held at a bound.
    w: Vec<(usize, Side)>,
    w_in: Vec<(usize, Side)>,
    /// Orthonormal basis of the null space of the frozen rows, row-major `n × d0`.
    z: Vec<f64>,
    d0: usize,
    // The current level: equality rows, then inequality ("soft") rows.
    me: usize,
    ea: Vec<f64>,
    eb: Vec<f64>,
    enorm: Vec<f64>,
    ms: usize,
    sc: Vec<f64>,
    sl: Vec<f64>,
    su: Vec<f64>,
    snorm: Vec<f64>,
    sstate: Vec<Option<Side>>,
    /// Inequality rows of the level in the objective, aimed at a bound.
    s: Vec<(usize, Side)>,
    // Scratch.
    xs: Vec<f64>,
    xf: Vec<f64>,
    xh: Vec<f64>,
    p: Vec<f64>,
    oa: Vec<f64>,
    ob: Vec<f64>,
    onorm: Vec<f64>,
    nt: Vec<f64>,
    nbeta: Vec<f64>,
    ndiag: Vec<f64>,
    bf: Vec<f64>,
    mm: Vec<f64>,
    mbeta: Vec<f64>,
    mdiag: Vec<f64>,
    perm: Vec<usize>,
    cv: Vec<f64>,
    cod: Vec<f64>,
    codbeta: Vec<f64>,
    yt: Vec<f64>,
    y: Vec<f64>,
    rf: Vec<f64>,
    grad: Vec<f64>,
    gz: Vec<f64>,
    lam: Vec<f64>,
    sv: Vec<f64>,
    dual_scale: f64,
    fr: Vec<f64>,
    fnorm: Vec<f64>,
    warm: Vec<Warm>,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// Householder reflector `H = I − β u uᵀ` with `H v = α e₁`; `u` overwrites `v`.
fn reflector(v: &mut [f64]) -> (f64, f64) {
    let nv = norm(v);
    if nv == 0.0 {
        return (0.0, 0.0);
    }
    let alpha = if v[0] >= 0.0 { -nv } else { nv };
    let beta = 1.0 / (nv * (nv + v[0].abs()));
    v[0] -= alpha;
    (beta, alpha)
}

/// `y ← (I − β u uᵀ) y`.
fn reflect(u: &[f64], beta: f64, y: &mut [f64]) {
    let t = beta * dot(u, y);
    for (yi, ui) in y.iter_mut().zip(u) {
        *yi -= t * ui;
    }
}

fn tol(norm: f64) -> f64 {
    FEAS_TOL * (1.0 + norm)
}

impl Hqp {
    /// A solver for `n` variables. Buffers grow to the problem's size on first use.
    pub fn new(n: usize) -> Self {
        Hqp {
            n,
            max_iterations: DEFAULT_MAX_ITERATIONS,
            iterations: 0,
            x: DVector::zeros(n),
            g: Vec::new(),
            lo: Vec::new(),
            hi: Vec::new(),
            gnorm: Vec::new(),
            gid: Vec::new(),
            in_w: Vec::new(),
            id_to_hard: Vec::new(),
            w: Vec::new(),
            w_in: Vec::new(),
            z: Vec::new(),
            d0: 0,
            me: 0,
            ea: Vec::new(),
            eb: Vec::new(),
            enorm: Vec::new(),
            ms: 0,
            sc: Vec::new(),
            sl: Vec::new(),
            su: Vec::new(),
            snorm: Vec::new(),
            sstate: Vec::new(),
            s: Vec::new(),
            xs: vec![0.0; n],
            xf: vec![0.0; n],
            xh: vec![0.0; n],
            p: vec![0.0; n],
            oa: Vec::new(),
            ob: Vec::new(),
            onorm: Vec::new(),
            nt: Vec::new(),
            nbeta: Vec::new(),
            ndiag: Vec::new(),
            bf: Vec::new(),
            mm: Vec::new(),
            mbeta: Vec::new(),
            mdiag: Vec::new(),
            perm: Vec::new(),
            cv: Vec::new(),
            cod: Vec::new(),
            codbeta: Vec::new(),
            yt: Vec::new(),
            y: Vec::new(),
            rf: Vec::new(),
            grad: vec![0.0; n],
            gz: Vec::new(),
            lam: Vec::new(),
            sv: Vec::new(),
            dual_scale: 1.0,
            fr: Vec::new(),
            fnorm: Vec::new(),
            warm: Vec::new(),
        }
    }

    /// Sets the cap on active-set iterations per level (default 200).
    pub fn with_max_iterations(mut self, cap: usize) -> Self {
        self.max_iterations = cap.max(1);
        self
    }

    /// Number of variables.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Face solves (active-set iterations plus warm-start and final solves) of the last
    /// call to [`Hqp::solve`].
    pub fn iterations(&self) -> usize {
        self.iterations
    }

    /// The last solution.
    pub fn solution(&self) -> &DVector<f64> {
        &self.x
    }

    /// Forgets the warm-start active sets (the next call starts cold).
    pub fn reset(&mut self) {
        for w in &mut self.warm {
            w.valid = false;
        }
    }

    /// Solves the hierarchy `levels` (highest priority first) under the hard bounds
    /// `lower ≤ x ≤ upper` (entries may be infinite). Warm-starts from the previous call's
    /// active sets.
    pub fn solve(
        &mut self,
        levels: &[HqpLevel],
        lower: &DVector<f64>,
        upper: &DVector<f64>,
    ) -> Result<&DVector<f64>, HqpError> {
        self.validate(levels, lower, upper)?;
        let n = self.n;
        self.iterations = 0;
        if self.warm.len() < levels.len() + 1 {
            self.warm.resize_with(levels.len() + 1, Warm::default);
        }
        let total: usize = levels.iter().map(|l| l.ineq_lower.len()).sum();
        self.id_to_hard.clear();
        self.id_to_hard.resize(n + total, NONE);
        self.g.clear();
        self.lo.clear();
        self.hi.clear();
        self.gnorm.clear();
        self.gid.clear();
        self.in_w.clear();
        self.w.clear();
        // Start at the point of the box nearest the origin; fixed variables leave the basis.
        let mut free = 0;
        for i in 0..n {
            let (l, u) = (lower[i], upper[i]);
            self.x[i] = 0.0f64.max(l).min(u);
            if u - l > tol(1.0) {
                free += 1;
            }
        }
        self.d0 = free;
        self.z.clear();
        self.z.resize(n * free, 0.0);
        let mut c = 0;
        for i in 0..n {
            let (l, u) = (lower[i], upper[i]);
            if u - l <= tol(1.0) {
                continue;
            }
            self.z[i * free + c] = 1.0;
            c += 1;
            if l == f64::NEG_INFINITY && u == f64::INFINITY {
                continue;
            }
            let h = self.gid.len();
            self.g
                .extend((0..n).map(|r| if r == i { 1.0 } else { 0.0 }));
            self.lo.push(l);
            self.hi.push(u);
            self.gnorm.push(1.0);
            self.gid.push(i);
            self.id_to_hard[i] = h;
            let side = if self.x[i] == l {
                Some(Side::Lower)
            } else if self.x[i] == u {
                Some(Side::Upper)
            } else {
                None
            };
            self.in_w.push(side.is_some());
            if let Some(side) = side {
                self.w.push((h, side));
            }
        }
        let mut offset = n;
        for (k, level) in levels.iter().enumerate() {
            if self.d0 == 0 {
                return Ok(&self.x);
            }
            self.load(level);
            self.run_level(k, k + 1)?;
            self.freeze_level(offset);
            offset += level.ineq_lower.len();
        }
        if self.d0 > 0 {
            self.load_least_norm();
            self.run_level(levels.len(), levels.len() + 1)?;
        }
        Ok(&self.x)
    }

    fn validate(
        &self,
        levels: &[HqpLevel],
        lower: &DVector<f64>,
        upper: &DVector<f64>,
    ) -> Result<(), HqpError> {
        let n = self.n;
        let dim = |level, what, expected, found: usize| {
            if found == expected {
                Ok(())
            } else {
                Err(HqpError::Dimension {
                    level,
                    what,
                    expected,
                    found,
                })
            }
        };
        dim(0, "lower bound", n, lower.len())?;
        dim(0, "upper bound", n, upper.len())?;
        for i in 0..n {
            let (l, u) = (lower[i], upper[i]);
            if l.is_nan() || u.is_nan() {
                return Err(HqpError::NonFinite {
                    level: 0,
                    what: "bounds",
                });
            }
            if l > u || l == f64::INFINITY || u == f64::NEG_INFINITY {
                return Err(HqpError::InfeasibleBounds {
                    index: i,
                    lower: l,
                    upper: u,
                });
            }
        }
        for (k, level) in levels.iter().enumerate() {
            let k = k + 1;
            let (me, mi) = (level.eq_jacobian.nrows(), level.ineq_jacobian.nrows());
            if me > 0 {
                dim(k, "equality Jacobian columns", n, level.eq_jacobian.ncols())?;
            }
            dim(k, "equality target", me, level.eq_target.len())?;
            if mi > 0 {
                dim(
                    k,
                    "inequality Jacobian columns",
                    n,
                    level.ineq_jacobian.ncols(),
                )?;
            }
            dim(k, "inequality lower bound", mi, level.ineq_lower.len())?;
            dim(k, "inequality upper bound", mi, level.ineq_upper.len())?;
            let finite = |m: &DMatrix<f64>| m.iter().all(|v| v.is_finite());
            if !finite(&level.eq_jacobian) || !level.eq_target.iter().all(|v| v.is_finite()) {
                return Err(HqpError::NonFinite {
                    level: k,
                    what: "equality rows",
                });
            }
            if !finite(&level.ineq_jacobian) {
                return Err(HqpError::NonFinite {
                    level: k,
                    what: "inequality Jacobian",
                });
            }
            for r in 0..mi {
                let (l, u) = (level.ineq_lower[r], level.ineq_upper[r]);
                if l.is_nan() || u.is_nan() {
                    return Err(HqpError::NonFinite {
                        level: k,
                        what: "inequality bounds",
                    });
                }
                if l > u || l == f64::INFINITY || u == f64::NEG_INFINITY {
                    return Err(HqpError::InvertedInequality {
                        level: k,
                        row: r,
                        lower: l,
                        upper: u,
                    });
                }
            }
        }
        Ok(())
    }

    /// Copies a level's rows into the row-major buffers.
    fn load(&mut self, level: &HqpLevel) {
        let n = self.n;
        self.me = level.eq_jacobian.nrows();
        self.ea.clear();
        self.eb.clear();
        self.enorm.clear();
        for r in 0..self.me {
            self.ea.extend((0..n).map(|c| level.eq_jacobian[(r, c)]));
            self.eb.push(level.eq_target[r]);
            self.enorm.push(norm(&self.ea[r * n..]));
        }
        self.ms = level.ineq_jacobian.nrows();
        self.sc.clear();
        self.sl.clear();
        self.su.clear();
        self.snorm.clear();
        for r in 0..self.ms {
            self.sc.extend((0..n).map(|c| level.ineq_jacobian[(r, c)]));
            self.sl.push(level.ineq_lower[r]);
            self.su.push(level.ineq_upper[r]);
            self.snorm.push(norm(&self.sc[r * n..]));
        }
        self.sstate.clear();
        self.sstate.resize(self.ms, None);
        self.s.clear();
    }

    /// The final selection: `min ½|x|²`.
    fn load_least_norm(&mut self) {
        let n = self.n;
        self.me = n;
        self.ea.clear();
        self.ea.resize(n * n, 0.0);
        for i in 0..n {
            self.ea[i * n + i] = 1.0;
        }
        self.eb.clear();
        self.eb.resize(n, 0.0);
        self.enorm.clear();
        self.enorm.resize(n, 1.0);
        self.ms = 0;
        self.sc.clear();
        self.sl.clear();
        self.su.clear();
        self.snorm.clear();
        self.sstate.clear();
        self.s.clear();
    }

    /// Whether the level's objective is already zero at `x` (then `x` is optimal).
    fn objective_is_zero(&self) -> bool {
        let n = self.n;
        let x = self.x.as_slice();
        (0..self.me).all(|i| {
            (dot(&self.ea[i * n..(i + 1) * n], x) - self.eb[i]).abs() <= tol(self.enorm[i])
        }) && (0..self.ms).all(|i| {
            let cx = dot(&self.sc[i * n..(i + 1) * n], x);
            let t = tol(self.snorm[i]);
            cx <= self.su[i] + t && cx >= self.sl[i] - t
        })
    }

    fn set_working(&mut self, from_warm: Option<usize>) {
        for &(h, _) in &self.w {
            self.in_w[h] = false;
        }
        for i in 0..self.ms {
            self.sstate[i] = None;
        }
        self.s.clear();
        self.w.clear();
        match from_warm {
            Some(k) => {
                for &(id, side) in &self.warm[k].hard {
                    let h = self.id_to_hard.get(id).copied().unwrap_or(NONE);
                    if h == NONE || self.in_w[h] {
                        continue;
                    }
                    let bound = if side == Side::Upper {
                        self.hi[h]
                    } else {
                        self.lo[h]
                    };
                    if bound.is_finite() {
                        self.in_w[h] = true;
                        self.w.push((h, side));
                    }
                }
                for &(i, side) in &self.warm[k].soft {
                    if i >= self.ms || self.sstate[i].is_some() {
                        continue;
                    }
                    let bound = if side == Side::Upper {
                        self.su[i]
                    } else {
                        self.sl[i]
                    };
                    if bound.is_finite() {
                        self.sstate[i] = Some(side);
                        self.s.push((i, side));
                    }
                }
            }
            None => {
                for &(h, side) in &self.w_in {
                    self.in_w[h] = true;
                    self.w.push((h, side));
                }
            }
        }
    }

    fn store_warm(&mut self, k: usize) {
        let warm = &mut self.warm[k];
        warm.valid = true;
        warm.hard.clear();
        warm.hard
            .extend(self.w.iter().map(|&(h, side)| (self.gid[h], side)));
        warm.soft.clear();
        warm.soft.extend_from_slice(&self.s);
    }

    fn run_level(&mut self, k: usize, level_no: usize) -> Result<(), HqpError> {
        if self.objective_is_zero() {
            self.s.clear();
            self.store_warm(k);
            return Ok(());
        }
        self.w_in.clear();
        self.w_in.extend_from_slice(&self.w);
        self.xs.copy_from_slice(self.x.as_slice());
        if self.warm[k].valid {
            self.set_working(Some(k));
            if self.final_solve() {
                self.store_warm(k);
                return Ok(());
            }
            self.set_working(None);
        }
        // Cold: the inherited working set, and the rows violated at the start in the objective.
        let n = self.n;
        for i in 0..self.ms {
            let cx = dot(&self.sc[i * n..(i + 1) * n], &self.xs);
            let t = tol(self.snorm[i]);
            let side = if cx > self.su[i] + t {
                Some(Side::Upper)
            } else if cx < self.sl[i] - t {
                Some(Side::Lower)
            } else {
                None
            };
            if let Some(side) = side {
                self.sstate[i] = Some(side);
                self.s.push((i, side));
            }
        }
        self.w.sort_unstable();
        self.s.sort_unstable();
        // Converged at once: that face solve was the final solve (same start, same sets).
        if self.primal(level_no)? > 1 {
            self.w.sort_unstable();
            self.s.sort_unstable();
            self.final_solve();
        }
        self.store_warm(k);
        Ok(())
    }

    /// Solves the current face from the level's start point and takes the result if it is
    /// optimal. The same computation serves warm starts and ends cold solves, which makes
    /// repeated solves bitwise identical.
    fn final_solve(&mut self) -> bool {
        self.iterations += 1;
        self.xf.copy_from_slice(&self.xs);
        if self.face_solve().is_err() {
            return false;
        }
        self.multipliers();
        if self.optimal_at_xh() {
            self.x.as_mut_slice().copy_from_slice(&self.xh);
            true
        } else {
            false
        }
    }

    /// The active-set method from `x` (= `xs`) with the current sets; returns the number
    /// of iterations. Face solves include the correction onto the working rows, so the
    /// first iteration computes exactly what [`Hqp::final_solve`] would.
    fn primal(&mut self, level_no: usize) -> Result<usize, HqpError> {
        let n = self.n;
        let mut it = 0;
        let mut last = f64::INFINITY;
        let (mut stalled, mut flat) = (false, 0);
        loop {
            if it >= self.max_iterations {
                return Err(HqpError::IterationLimit {
                    level: level_no,
                    iterations: it,
                });
            }
            it += 1;
            self.iterations += 1;
            self.xf.copy_from_slice(self.x.as_slice());
            if let Err(j) = self.face_solve() {
                let (h, _) = self.w.remove(j);
                self.in_w[h] = false;
                continue;
            }
            for i in 0..n {
                self.p[i] = self.xh[i] - self.x[i];
            }
            // Rows move along p by more than rounding only if |a·p| exceeds a relative and
            // an absolute floor; below it a step of rounding noise could look blocked.
            let pnorm = norm(&self.p);
            let floor = ROUNDING * (1.0 + self.x.amax());
            let mut t = 1.0;
            let mut block = None;
            let x = self.x.as_slice();
            for h in 0..self.gid.len() {
                if self.in_w[h] {
                    continue;
                }
                let a = &self.g[h * n..(h + 1) * n];
                let ap = dot(a, &self.p);
                if ap.abs() <= self.gnorm[h] * (DEP_TOL * pnorm + floor) {
                    continue;
                }
                let (bound, side) = if ap > 0.0 {
                    (self.hi[h], Side::Upper)
                } else {
                    (self.lo[h], Side::Lower)
                };
                if !bound.is_finite() {
                    continue;
                }
                let th = ((bound - dot(a, x)) / ap).max(0.0);
                if th < t {
                    t = th;
                    block = Some(Block::Hard(h, side));
                }
            }
            for i in 0..self.ms {
                if self.sstate[i].is_some() {
                    continue;
                }
                let c = &self.sc[i * n..(i + 1) * n];
                let cp = dot(c, &self.p);
                if cp.abs() <= self.snorm[i] * (DEP_TOL * pnorm + floor) {
                    continue;
                }
                let (bound, side) = if cp > 0.0 {
                    (self.su[i], Side::Upper)
                } else {
                    (self.sl[i], Side::Lower)
                };
                if !bound.is_finite() {
                    continue;
                }
                let th = ((bound - dot(c, x)) / cp).max(0.0);
                if th < t {
                    t = th;
                    block = Some(Block::Soft(i, side));
                }
            }
            if let Some(block) = block {
                for i in 0..n {
                    self.x[i] += t * self.p[i];
                }
                match block {
                    Block::Hard(h, side) => {
                        self.in_w[h] = true;
                        self.w.push((h, side));
                    }
                    Block::Soft(i, side) => {
                        self.sstate[i] = Some(side);
                        self.s.push((i, side));
                    }
                }
                continue;
            }
            self.x.as_mut_slice().copy_from_slice(&self.xh);
            self.multipliers();
            // Objective rows that are no longer violated leave (or aim at the other bound).
            let mut changed = false;
            for j in 0..self.s.len() {
                let (i, side) = self.s[j];
                if self.sv[j] >= -tol(self.snorm[i]) {
                    continue;
                }
                changed = true;
                let cx = dot(&self.sc[i * n..(i + 1) * n], self.x.as_slice());
                let t = tol(self.snorm[i]);
                self.sstate[i] = if side == Side::Upper && cx < self.sl[i] - t {
                    Some(Side::Lower)
                } else if side == Side::Lower && cx > self.su[i] + t {
                    Some(Side::Upper)
                } else {
                    None
                };
            }
            if changed {
                last = f64::INFINITY;
                let sstate = &self.sstate;
                self.s.retain_mut(|(i, side)| match sstate[*i] {
                    Some(new) => {
                        *side = new;
                        true
                    }
                    None => false,
                });
                continue;
            }
            // A stationary point no better than the previous one: from now on, Bland's rule
            // with a looser tolerance (the multipliers are then at rounding level, or the
            // face is degenerate).
            let f: f64 = self.rf.iter().map(|r| r * r).sum();
            if f >= last - 1e-13 * (1.0 + last) {
                stalled = true;
                flat += 1;
                // Several stationary points in a row without decrease: the multipliers
                // only flip with rounding; the (feasible) point is optimal to rounding.
                if flat > STALL_LIMIT {
                    return Ok(it);
                }
            } else {
                flat = 0;
            }
            last = f;
            let mut drop = None;
            if stalled {
                let limit = -STALL_DUAL_TOL * self.dual_scale;
                for (j, &l) in self.lam.iter().enumerate() {
                    if l < limit && drop.is_none_or(|d: usize| self.w[j].0 < self.w[d].0) {
                        drop = Some(j);
                    }
                }
            } else {
                let mut worst = -DUAL_TOL * self.dual_scale;
                for (j, &l) in self.lam.iter().enumerate() {
                    if l < worst {
                        worst = l;
                        drop = Some(j);
                    }
                }
            }
            match drop {
                Some(j) => {
                    let (h, _) = self.w.remove(j);
                    self.in_w[h] = false;
                }
                None => return Ok(it),
            }
        }
    }

    /// Minimises the level's objective over the current face
    /// `{x ∈ xf + span Z : a_j x = bound_j, j ∈ W}` (least-norm step), writing `xh`. The
    /// working rows need not be active at `xf` (a least-norm correction puts them there).
    /// Fails with the index of the first working row dependent on the earlier ones.
    fn face_solve(&mut self) -> Result<(), usize> {
        let n = self.n;
        let d0 = self.d0;
        let w = self.w.len();
        // Objective rows: equalities, then the inequality rows aimed at a bound.
        let m = self.me + self.s.len();
        self.oa.clear();
        self.oa.extend_from_slice(&self.ea);
        self.ob.clear();
        self.ob.extend_from_slice(&self.eb);
        self.onorm.clear();
        self.onorm.extend_from_slice(&self.enorm);
        for &(i, side) in &self.s {
            self.oa.extend_from_slice(&self.sc[i * n..(i + 1) * n]);
            self.ob.push(if side == Side::Upper {
                self.su[i]
            } else {
                self.sl[i]
            });
            self.onorm.push(self.snorm[i]);
        }
        // Working normals projected on Z: columns of Nt (d0 × w), QR without pivoting.
        self.nt.clear();
        self.nt.resize(d0 * w, 0.0);
        for (j, &(h, _)) in self.w.iter().enumerate() {
            let col = &mut self.nt[j * d0..(j + 1) * d0];
            for r in 0..n {
                let a = self.g[h * n + r];
                if a != 0.0 {
                    for (ci, zi) in col.iter_mut().zip(&self.z[r * d0..(r + 1) * d0]) {
                        *ci += a * zi;
                    }
                }
            }
        }
        self.nbeta.clear();
        self.ndiag.clear();
        if w > d0 {
            return Err(d0);
        }
        for j in 0..w {
            let (head, tail) = self.nt.split_at_mut((j + 1) * d0);
            let col = &mut head[j * d0 + j..];
            if norm(col) <= DEP_TOL * self.gnorm[self.w[j].0] {
                return Err(j);
            }
            let (beta, alpha) = reflector(col);
            self.nbeta.push(beta);
            self.ndiag.push(alpha);
            for jj in 0..w - j - 1 {
                reflect(col, beta, &mut tail[jj * d0 + j..(jj + 1) * d0]);
            }
        }
        // Z Q, row by row: its first w columns span the working normals, the rest the face.
        self.bf.clear();
        self.bf.extend_from_slice(&self.z);
        for r in 0..n {
            let row = &mut self.bf[r * d0..(r + 1) * d0];
            for j in 0..w {
                reflect(
                    &self.nt[j * d0 + j..(j + 1) * d0],
                    self.nbeta[j],
                    &mut row[j..],
                );
            }
        }
        // Particular point on the working rows: R1ᵀ u = bound − a·xf, x_p = xf + (ZQ)[:, ..w] u.
        self.xh.copy_from_slice(&self.xf);
        if w > 0 {
            self.y.clear();
            for j in 0..w {
                let (h, side) = self.w[j];
                let bound = if side == Side::Upper {
                    self.hi[h]
                } else {
                    self.lo[h]
                };
                let mut u = bound - dot(&self.g[h * n..(h + 1) * n], &self.xf);
                // Rows already held (to rounding) get no correction: a step made of
                // rounding noise would look blocked by rows dependent on the working set.
                if u.abs() <= tol(self.gnorm[h]) {
                    u = 0.0;
                }
                for i in 0..j {
                    u -= self.nt[j * d0 + i] * self.y[i];
                }
                self.y.push(u / self.ndiag[j]);
            }
            for r in 0..n {
                self.xh[r] += dot(&self.bf[r * d0..r * d0 + w], &self.y);
            }
        }
        let d = d0 - w;
        if m == 0 || d == 0 {
            return Ok(());
        }
        // M = Â (ZQ)[:, w..] (m × d, column-major) and the residual b̂ − Â x_p.
        self.mm.clear();
        self.mm.resize(m * d, 0.0);
        for i in 0..m {
            let a = &self.oa[i * n..(i + 1) * n];
            for (r, &ar) in a.iter().enumerate() {
                if ar != 0.0 {
                    let brow = &self.bf[r * d0 + w..(r + 1) * d0];
                    for (k, b) in brow.iter().enumerate() {
                        self.mm[k * m + i] += ar * b;
                    }
                }
            }
        }
        self.cv.clear();
        for i in 0..m {
            self.cv
                .push(self.ob[i] - dot(&self.oa[i * n..(i + 1) * n], &self.xh));
        }
        // Column-pivoted Householder QR of M.
        self.perm.clear();
        self.perm.extend(0..d);
        self.mbeta.clear();
        self.mdiag.clear();
        let mut rank = 0;
        // Rank relative to the first pivot and to the rows themselves: a column of rounding
        // noise (the objective flat along a face direction) is no pivot.
        let mut r00 = self.onorm.iter().fold(0.0f64, |a, &v| a.max(v));
        for j in 0..m.min(d) {
            let mut best = j;
            let mut best_norm = -1.0;
            for k in j..d {
                let nk = dot(
                    &self.mm[k * m + j..(k + 1) * m],
                    &self.mm[k * m + j..(k + 1) * m],
                );
                if nk > best_norm {
                    best_norm = nk;
                    best = k;
                }
            }
            let nrm = best_norm.sqrt();
            if j == 0 {
                r00 = r00.max(nrm);
            }
            if nrm == 0.0 || nrm <= RANK_TOL * r00 {
                break;
            }
            if best != j {
                for i in 0..m {
                    self.mm.swap(j * m + i, best * m + i);
                }
                self.perm.swap(j, best);
            }
            let (head, tail) = self.mm.split_at_mut((j + 1) * m);
            let col = &mut head[j * m + j..];
            let (beta, alpha) = reflector(col);
            for k in 0..d - j - 1 {
                reflect(col, beta, &mut tail[k * m + j..(k + 1) * m]);
            }
            reflect(col, beta, &mut self.cv[j..]);
            self.mbeta.push(beta);
            self.mdiag.push(alpha);
            rank += 1;
        }
        // Complete orthogonal decomposition: fold R12 into R11 from the right, bottom row up.
        let extra = d - rank;
        let len = 1 + extra;
        self.cod.clear();
        self.cod.resize(rank * len, 0.0);
        self.codbeta.clear();
        self.codbeta.resize(rank, 0.0);
        if extra > 0 {
            for i in (0..rank).rev() {
                let u = &mut self.cod[i * len..(i + 1) * len];
                u[0] = self.mdiag[i];
                for t in 0..extra {
                    u[1 + t] = self.mm[(rank + t) * m + i];
                }
                let (beta, alpha) = reflector(u);
                self.codbeta[i] = beta;
                self.mdiag[i] = alpha;
                for ii in 0..i {
                    let mut s = u[0] * self.mm[i * m + ii];
                    for t in 0..extra {
                        s += u[1 + t] * self.mm[(rank + t) * m + ii];
                    }
                    let s = beta * s;
                    self.mm[i * m + ii] -= s * u[0];
                    for t in 0..extra {
                        self.mm[(rank + t) * m + ii] -= s * u[1 + t];
                    }
                }
            }
        }
        // T z = (Qᵀ c)[..rank], then ỹ = G [z; 0] and undo the pivoting.
        self.yt.clear();
        self.yt.resize(d, 0.0);
        for i in (0..rank).rev() {
            let mut s = self.cv[i];
            for k in i + 1..rank {
                s -= self.mm[k * m + i] * self.yt[k];
            }
            self.yt[i] = s / self.mdiag[i];
        }
        for i in 0..if extra > 0 { rank } else { 0 } {
            let u = &self.cod[i * len..(i + 1) * len];
            let mut s = u[0] * self.yt[i];
            for t in 0..extra {
                s += u[1 + t] * self.yt[rank + t];
            }
            let s = self.codbeta[i] * s;
            self.yt[i] -= s * u[0];
            for t in 0..extra {
                self.yt[rank + t] -= s * u[1 + t];
            }
        }
        self.y.clear();
        self.y.resize(d, 0.0);
        for k in 0..d {
            self.y[self.perm[k]] = self.yt[k];
        }
        for r in 0..n {
            self.xh[r] += dot(&self.bf[r * d0 + w..(r + 1) * d0], &self.y);
        }
        Ok(())
    }

    /// Multipliers of the working rows at `xh` (non-negative at an optimum, signed by the
    /// side held) and slacks of the objective inequality rows (non-negative when violated).
    fn multipliers(&mut self) {
        let n = self.n;
        let d0 = self.d0;
        let w = self.w.len();
        let m = self.me + self.s.len();
        self.rf.clear();
        for i in 0..m {
            self.rf
                .push(self.ob[i] - dot(&self.oa[i * n..(i + 1) * n], &self.xh));
        }
        self.grad.fill(0.0);
        // Rounding in the multipliers scales with the terms of the gradient, not its
        // (cancelling) sum.
        let mut terms = 0.0;
        for i in 0..m {
            let ri = self.rf[i];
            terms += ri.abs() * self.onorm[i];
            for (gr, ar) in self.grad.iter_mut().zip(&self.oa[i * n..(i + 1) * n]) {
                *gr -= ar * ri;
            }
        }
        self.gz.clear();
        self.gz.resize(d0, 0.0);
        for r in 0..n {
            let gr = self.grad[r];
            if gr != 0.0 {
                for (gzi, zi) in self.gz.iter_mut().zip(&self.z[r * d0..(r + 1) * d0]) {
                    *gzi += gr * zi;
                }
            }
        }
        self.dual_scale = 1.0 + terms;
        for j in 0..w {
            reflect(
                &self.nt[j * d0 + j..(j + 1) * d0],
                self.nbeta[j],
                &mut self.gz[j..],
            );
        }
        // R1 ν = −(Qᵀ Zᵀ g)[..w]; λ_j = σ_j ν_j.
        self.lam.clear();
        self.lam.resize(w, 0.0);
        for j in (0..w).rev() {
            let mut s = -self.gz[j];
            for jj in j + 1..w {
                s -= self.nt[jj * d0 + j] * self.lam[jj];
            }
            self.lam[j] = s / self.ndiag[j];
        }
        // Per unit normal, comparable across rows of different scales.
        for j in 0..w {
            let (h, side) = self.w[j];
            self.lam[j] *= side.sign() * self.gnorm[h];
        }
        self.sv.clear();
        for (t, &(_, side)) in self.s.iter().enumerate() {
            self.sv.push(-side.sign() * self.rf[self.me + t]);
        }
    }

    /// Whether `xh` (with the multipliers just computed) is optimal for the current sets.
    fn optimal_at_xh(&self) -> bool {
        let n = self.n;
        let x = &self.xh;
        for h in 0..self.gid.len() {
            if self.in_w[h] {
                continue;
            }
            let ax = dot(&self.g[h * n..(h + 1) * n], x);
            let t = tol(self.gnorm[h]);
            if ax > self.hi[h] + t || ax < self.lo[h] - t {
                return false;
            }
        }
        for i in 0..self.ms {
            if self.sstate[i].is_some() {
                continue;
            }
            let cx = dot(&self.sc[i * n..(i + 1) * n], x);
            let t = tol(self.snorm[i]);
            if cx > self.su[i] + t || cx < self.sl[i] - t {
                return false;
            }
        }
        let slacks = self
            .s
            .iter()
            .zip(&self.sv)
            .all(|(&(i, _), &v)| v >= -tol(self.snorm[i]));
        slacks && self.lam.iter().all(|&l| l >= -DUAL_TOL * self.dual_scale)
    }

    /// After a level: freezes its equality rows and its violated inequality rows (and rows
    /// with `l = u`), and keeps the other inequality rows as hard rows, held if active.
    fn freeze_level(&mut self, id_offset: usize) {
        let n = self.n;
        self.fr.clear();
        self.fnorm.clear();
        self.fr.extend_from_slice(&self.ea);
        self.fnorm.extend_from_slice(&self.enorm);
        let x = self.x.as_slice();
        for i in 0..self.ms {
            let (l, u) = (self.sl[i], self.su[i]);
            if l == f64::NEG_INFINITY && u == f64::INFINITY {
                continue;
            }
            let row = &self.sc[i * n..(i + 1) * n];
            let t = tol(self.snorm[i]);
            let state = self.sstate[i];
            let violation = match state {
                Some(Side::Upper) => dot(row, x) - u,
                Some(Side::Lower) => l - dot(row, x),
                None => 0.0,
            };
            if u - l <= t || violation > t {
                self.fr.extend_from_slice(row);
                self.fnorm.push(self.snorm[i]);
                continue;
            }
            let h = self.gid.len();
            self.g.extend_from_slice(row);
            self.lo.push(l);
            self.hi.push(u);
            self.gnorm.push(self.snorm[i]);
            self.gid.push(id_offset + i);
            self.id_to_hard[id_offset + i] = h;
            self.in_w.push(state.is_some());
            if let Some(side) = state {
                self.w.push((h, side));
            }
        }
        self.freeze();
    }

    /// Restricts `Z` to the null space of the rows in `fr`: pivoted QR of `Zᵀ Fᵀ`.
    fn freeze(&mut self) {
        let n = self.n;
        let d0 = self.d0;
        let f = self.fnorm.len();
        if f == 0 || d0 == 0 {
            return;
        }
        // Columns of `nt` (d0 × f): projected rows.
        self.nt.clear();
        self.nt.resize(d0 * f, 0.0);
        for j in 0..f {
            let col = &mut self.nt[j * d0..(j + 1) * d0];
            for r in 0..n {
                let a = self.fr[j * n + r];
                if a != 0.0 {
                    for (ci, zi) in col.iter_mut().zip(&self.z[r * d0..(r + 1) * d0]) {
                        *ci += a * zi;
                    }
                }
            }
        }
        self.nbeta.clear();
        let mut rank = 0;
        for j in 0..d0.min(f) {
            let mut best = j;
            let mut best_ratio = 0.0;
            for k in j..f {
                if self.fnorm[k] > 0.0 {
                    let ratio = norm(&self.nt[k * d0 + j..(k + 1) * d0]) / self.fnorm[k];
                    if ratio > best_ratio {
                        best_ratio = ratio;
                        best = k;
                    }
                }
            }
            if best_ratio <= DEP_TOL {
                break;
            }
            if best != j {
                for i in 0..d0 {
                    self.nt.swap(j * d0 + i, best * d0 + i);
                }
                self.fnorm.swap(j, best);
            }
            let (head, tail) = self.nt.split_at_mut((j + 1) * d0);
            let col = &mut head[j * d0 + j..];
            let (beta, _) = reflector(col);
            for k in 0..f - j - 1 {
                reflect(col, beta, &mut tail[k * d0 + j..(k + 1) * d0]);
            }
            self.nbeta.push(beta);
            rank += 1;
        }
        if rank == 0 {
            return;
        }
        self.bf.clear();
        self.bf.extend_from_slice(&self.z);
        for r in 0..n {
            let row = &mut self.bf[r * d0..(r + 1) * d0];
            for j in 0..rank {
                reflect(
                    &self.nt[j * d0 + j..(j + 1) * d0],
                    self.nbeta[j],
                    &mut row[j..],
                );
            }
        }
        let d = d0 - rank;
        self.z.clear();
        for r in 0..n {
            self.z
                .extend_from_slice(&self.bf[r * d0 + rank..(r + 1) * d0]);
        }
        self.d0 = d;
    }
}

#[cfg(test)]
mod stress;
#[cfg(test)]
mod tests;
