//! Gauss–Newton projection with a backtracking line search.

use super::Function;
use nalgebra::{DMatrix, DVector};

/// Tuning of the projector.
#[derive(Debug, Clone, Copy)]
pub struct ProjectorOptions {
    /// Success when `|f(q) − rhs| < tolerance`.
    pub tolerance: f64,
    /// Iterations before giving up.
    pub max_iterations: usize,
    /// Halve the step while `|r(q ⊕ αδ)| > (1 − α/2)|r(q)|`; off gives full Newton steps.
    pub line_search: bool,
    /// Smallest step fraction of the line search.
    pub min_step: f64,
}

impl Default for ProjectorOptions {
    fn default() -> Self {
        ProjectorOptions {
            tolerance: 1e-9,
            max_iterations: 40,
            line_search: true,
            min_step: 1e-3,
        }
    }
}

/// Why a projection failed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Failure {
    /// The iteration budget ran out.
    MaxIterations {
        /// Residual norm at the end.
        residual: f64,
    },
    /// No step along the Newton direction reduced the residual: a local minimum of |f|
    /// that is not a solution, or a singular Jacobian.
    LineSearch {
        /// Residual norm where it stalled.
        residual: f64,
    },
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::MaxIterations { residual } => write!(
                f,
                "no convergence within the iteration limit (residual {residual:.3e})"
            ),
            Failure::LineSearch { residual } => {
                write!(f, "stalled: no step reduces the residual {residual:.3e} (unreachable or singular)")
            }
        }
    }
}

/// A successful projection.
#[derive(Debug, Clone, PartialEq)]
pub struct Projection {
    /// The configuration on the constraints.
    pub q: DVector<f64>,
    /// Residual norm after each iteration, the initial one first.
    pub residuals: Vec<f64>,
}

/// The minimum-norm step `δ = −Jᵀ (J Jᵀ + εI)⁻¹ r` over the columns `cols`, with `ε` a
/// 1e-12 fraction of the trace so rank-deficient sets stay bounded. Written with plain
/// loops in a fixed order: the same inputs give the same bits wherever the buffers lie
/// (a library kernel whose rounding followed memory layout broke plan determinism).
fn min_norm_step(jac: &DMatrix<f64>, r: &DVector<f64>, cols: &[usize], nv: usize) -> DVector<f64> {
    let m = r.len();
    let mut a = vec![0.0; m * m];
    for i in 0..m {
        for j in 0..=i {
            let mut s = 0.0;
            for &c in cols {
                s += jac[(i, c)] * jac[(j, c)];
            }
            a[i * m + j] = s;
            a[j * m + i] = s;
        }
    }
    let trace: f64 = (0..m).map(|i| a[i * m + i]).sum();
    let eps = 1e-12 * trace / m.max(1) as f64 + 1e-300;
    for i in 0..m {
        a[i * m + i] += eps;
    }
    // Cholesky A = L Lᵀ in place (lower triangle), then two triangular solves.
    for j in 0..m {
        let mut d = a[j * m + j];
        for k in 0..j {
            d -= a[j * m + k] * a[j * m + k];
        }
        let d = d.max(1e-300).sqrt();
        a[j * m + j] = d;
        for i in j + 1..m {
            let mut s = a[i * m + j];
            for k in 0..j {
                s -= a[i * m + k] * a[j * m + k];
            }
            a[i * m + j] = s / d;
        }
    }
    let mut y = r.as_slice().to_vec();
    for i in 0..m {
        for k in 0..i {
            y[i] -= a[i * m + k] * y[k];
        }
        y[i] /= a[i * m + i];
    }
    for i in (0..m).rev() {
        for k in i + 1..m {
            y[i] -= a[k * m + i] * y[k];
        }
        y[i] /= a[i * m + i];
    }
    let mut delta = DVector::zeros(nv);
    for &c in cols {
        let mut s = 0.0;
        for i in 0..m {
            s += jac[(i, c)] * y[i];
        }
        delta[c] = -s;
    }
    delta
}

/// Project `q` onto `f(q) = rhs` by minimum-norm Gauss–Newton steps
/// `δ = −J⁺ (f(q) − rhs)` restricted to the velocity coordinates where `free` is true,
/// moving by `integrate(q, α δ)`.
pub fn project(
    f: &mut dyn Function,
    rhs: &DVector<f64>,
    q: &DVector<f64>,
    free: &[bool],
    integrate: &dyn Fn(&DVector<f64>, &DVector<f64>) -> DVector<f64>,
    options: &ProjectorOptions,
) -> Result<Projection, Failure> {
    let m = f.dim();
    let nv = free.len();
    let mut value = DVector::zeros(m);
    let mut jac = DMatrix::zeros(m, nv);
    let mut q = q.clone();
    f.eval(&q, &mut value, &mut jac);
    let mut r = &value - rhs;
    let mut norm = r.norm();
    let mut residuals = vec![norm];
    let cols: Vec<usize> = (0..nv).filter(|&k| free[k]).collect();
    for _ in 0..options.max_iterations {
        if norm < options.tolerance {
            return Ok(Projection { q, residuals });
        }
        let delta = min_norm_step(&jac, &r, &cols, nv);
        let mut alpha = 1.0;
        loop {
            let trial = integrate(&q, &(&delta * alpha));
            f.eval(&trial, &mut value, &mut jac);
            let tr = &value - rhs;
            let tn = tr.norm();
            if !options.line_search || tn <= (1.0 - alpha / 2.0) * norm {
                q = trial;
                r = tr;
                norm = tn;
                break;
            }
            alpha /= 2.0;
            if alpha < options.min_step {
                // Leave `jac` consistent with q for the caller's next attempt.
                f.eval(&q, &mut value, &mut jac);
                return Err(Failure::LineSearch { residual: norm });
            }
        }
        residuals.push(norm);
    }
    if norm < options.tolerance {
        Ok(Projection { q, residuals })
    } else {
        Err(Failure::MaxIterations { residual: norm })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A function from closures over plain vectors (Euclidean configuration).
    struct Closure<F: FnMut(&DVector<f64>, &mut DVector<f64>, &mut DMatrix<f64>)>(usize, F);
    impl<F: FnMut(&DVector<f64>, &mut DVector<f64>, &mut DMatrix<f64>)> Function for Closure<F> {
        fn dim(&self) -> usize {
            self.0
        }
        fn eval(&mut self, q: &DVector<f64>, v: &mut DVector<f64>, j: &mut DMatrix<f64>) {
            (self.1)(q, v, j)
        }
    }

    fn add(q: &DVector<f64>, d: &DVector<f64>) -> DVector<f64> {
        q + d
    }

    fn two_r(q1: f64, q2: f64) -> (f64, f64, [f64; 4]) {
        let (x, y) = (q1.cos() + (q1 + q2).cos(), q1.sin() + (q1 + q2).sin());
        let j = [
            -q1.sin() - (q1 + q2).sin(),
            -(q1 + q2).sin(),
            q1.cos() + (q1 + q2).cos(),
            (q1 + q2).cos(),
        ];
        (x, y, j)
    }

    /// T7.1: the unit circle from (2, 1), quadratic convergence along the ray.
    #[test]
    fn t7_1_unit_circle() {
        let mut f = Closure(
            1,
            |q: &DVector<f64>, v: &mut DVector<f64>, j: &mut DMatrix<f64>| {
                v[0] = q.norm_squared() - 1.0;
                j[(0, 0)] = 2.0 * q[0];
                j[(0, 1)] = 2.0 * q[1];
            },
        );
        let opts = ProjectorOptions {
            tolerance: 1e-12,
            ..Default::default()
        };
        let p = project(
            &mut f,
            &DVector::zeros(1),
            &DVector::from_vec(vec![2.0, 1.0]),
            &[true, true],
            &add,
            &opts,
        )
        .unwrap();
        let expect = [4.0, 0.8, 0.0888889, 1.81406e-3, 8.2121e-7];
        for (k, e) in expect.iter().enumerate() {
            assert!(
                (p.residuals[k] - e).abs() < 1e-6 * e.max(1e-3),
                "iteration {k}: {}",
                p.residuals[k]
            );
        }
        assert!(p.residuals[5] < 1e-12);
        assert_eq!(p.residuals.len(), 6, "5 steps");
        assert!((p.q[0] - 0.894427191).abs() < 1e-9 && (p.q[1] - 0.4472135955).abs() < 1e-9);
    }

    fn arm_to(target: (f64, f64)) -> impl Function {
        Closure(
            2,
            move |q: &DVector<f64>, v: &mut DVector<f64>, j: &mut DMatrix<f64>| {
                let (x, y, jj) = two_r(q[0], q[1]);
                v[0] = x - target.0;
                v[1] = y - target.1;
                j.copy_from_slice(&[jj[0], jj[2], jj[1], jj[3]]);
            },
        )
    }

    /// T7.2: the 2R arm reaching (1.2, 0.8). Full Newton from (0.3, 0.3) first climbs
    /// (0.584 → 2.250) and lands on the elbow-up solution; with the line search the
    /// residual never rises.
    #[test]
    fn t7_2_two_link_arm() {
        let full = ProjectorOptions {
            line_search: false,
            tolerance: 1e-12,
            ..Default::default()
        };
        let p = project(
            &mut arm_to((1.2, 0.8)),
            &DVector::zeros(2),
            &DVector::from_vec(vec![0.3, 0.3]),
            &[true; 2],
            &add,
            &full,
        )
        .unwrap();
        assert!(
            (p.residuals[0] - 0.584).abs() < 1e-3 && (p.residuals[1] - 2.250).abs() < 1e-3,
            "{:?}",
            p.residuals
        );
        assert!(
            (p.q[0] + 0.177390222673).abs() < 1e-9 && (p.q[1] - 1.530785652441).abs() < 1e-9,
            "{}",
            p.q
        );
        let p = project(
            &mut arm_to((1.2, 0.8)),
            &DVector::zeros(2),
            &DVector::from_vec(vec![1.0, -0.5]),
            &[true; 2],
            &add,
            &full,
        )
        .unwrap();
        assert!(
            (p.q[0] - 1.353395429768).abs() < 1e-9 && (p.q[1] + 1.530785652441).abs() < 1e-9,
            "{}",
            p.q
        );
        let searched = ProjectorOptions {
            tolerance: 1e-12,
            ..Default::default()
        };
        let p = project(
            &mut arm_to((1.2, 0.8)),
            &DVector::zeros(2),
            &DVector::from_vec(vec![0.3, 0.3]),
            &[true; 2],
            &add,
            &searched,
        )
        .unwrap();
        assert!(
            p.residuals.windows(2).all(|w| w[1] < w[0]),
            "{:?}",
            p.residuals
        );
        assert!(
            (p.q[1].abs() - 0.04f64.acos()).abs() < 1e-9,
            "q2 = ±acos(0.04): {}",
            p.q
        );
        // Out of reach: the projector says so instead of looping.
        let far = project(
            &mut arm_to((3.0, 0.0)),
            &DVector::zeros(2),
            &DVector::from_vec(vec![0.3, 0.3]),
            &[true; 2],
            &add,
            &searched,
        );
        assert!(
            matches!(
                far,
                Err(Failure::LineSearch { .. }) | Err(Failure::MaxIterations { .. })
            ),
            "{far:?}"
        );
    }

    /// T7.3: a grasp of a free point object: the minimum-norm step moves arm and object;
    /// with the object locked (its leaf fixed) the answer is the arm's IK.
    #[test]
    fn t7_3_grasp_with_a_free_object() {
        let mut f = Closure(
            2,
            |q: &DVector<f64>, v: &mut DVector<f64>, j: &mut DMatrix<f64>| {
                let (x, y, jj) = two_r(q[0], q[1]);
                v[0] = x - (q[2] + 0.1);
                v[1] = y - q[3];
                j.copy_from_slice(&[jj[0], jj[2], jj[1], jj[3], -1.0, 0.0, 0.0, -1.0]);
            },
        );
        let opts = ProjectorOptions {
            tolerance: 1e-12,
            ..Default::default()
        };
        let q0 = DVector::from_vec(vec![0.3, 0.3, 1.0, 0.5]);
        let p = project(&mut f, &DVector::zeros(2), &q0, &[true; 4], &add, &opts).unwrap();
        let expect = [
            0.253104022611,
            0.389184622493,
            1.668866697758,
            0.849439876894,
        ];
        for k in 0..4 {
            assert!((p.q[k] - expect[k]).abs() < 1e-9, "{}", p.q);
        }
        assert_eq!(p.residuals.len() - 1, 3, "3 steps");
        let locked = project(
            &mut f,
            &DVector::zeros(2),
            &q0,
            &[true, true, false, false],
            &add,
            &opts,
        )
        .unwrap();
        assert_eq!((locked.q[2], locked.q[3]), (1.0, 0.5));
        let (x, y, _) = two_r(locked.q[0], locked.q[1]);
        assert!((x - 1.1).abs() < 1e-9 && (y - 0.5).abs() < 1e-9);
    }
}
