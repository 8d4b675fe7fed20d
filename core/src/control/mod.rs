//! Prioritised task control (algorithms.md §6): each level is a task `J q̇ = ė*`; levels
//! are solved in strict priority, each in the null space of the ones above.
//!
//! Two solvers: [`solve_nullspace`], the equality-only fast path (damped null-space
//! projection), and [`solve_cascade`], the cascade of QPs with bounds; they agree on
//! equality stacks.

mod qp;
pub mod task;

pub use qp::{solve_cascade, QpFailure};

use nalgebra::{DMatrix, DVector};

/// One priority level: `jacobian · q̇ = target`.
#[derive(Debug, Clone, PartialEq)]
pub struct Level {
    /// Task Jacobian, `m × n`.
    pub jacobian: DMatrix<f64>,
    /// Desired task velocity `ė*`, length `m`.
    pub target: DVector<f64>,
}

/// Damping of the least-squares inverse near singularities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Damping {
    /// Damping at a singularity (`μ0`; 0 for none).
    pub mu0: f64,
    /// Below this smallest singular value damping starts (`σ0`).
    pub sigma0: f64,
}

impl Damping {
    /// No damping: the plain pseudo-inverse.
    pub const NONE: Damping = Damping {
        mu0: 0.0,
        sigma0: 0.0,
    };
}

/// Eigenvalues of `A Aᵀ` (squared singular values) below this fraction of the largest
/// count as zero: singular values below 1e-6·σ_max. (Those eigenvalues carry rounding of
/// about 1e-16·λ_max, so a finer threshold would keep noise.)
const RANK_TOLERANCE: f64 = 1e-12;

/// `A^#`: the damped least-squares inverse `Aᵀ(AAᵀ + μ²I)⁻¹`, with
/// `μ² = μ0²(1 − (σ_min/σ0)²)` when `σ_min < σ0` (§6.2); undamped it is the pseudo-inverse
/// with singular values below 1e-6·σ_max truncated. Computed from the symmetric
/// eigen-decomposition of `AAᵀ`: nalgebra's SVD returned inconsistent singular vectors on
/// rank-deficient projectors, which broke strict priorities.
pub fn damped_inverse(a: &DMatrix<f64>, damping: Damping) -> DMatrix<f64> {
    inverses(a, damping).0
}

/// The damped inverse and the undamped pseudo-inverse of `a` from one eigen-decomposition.
fn inverses(a: &DMatrix<f64>, damping: Damping) -> (DMatrix<f64>, DMatrix<f64>) {
    let (m, n) = a.shape();
    if m == 0 || n == 0 {
        return (DMatrix::zeros(n, m), DMatrix::zeros(n, m));
    }
    let eig = (a * a.transpose()).symmetric_eigen();
    let lmax = eig.eigenvalues.max().max(0.0);
    let kept: Vec<usize> = (0..m)
        .filter(|&i| eig.eigenvalues[i] > RANK_TOLERANCE * lmax)
        .collect();
    let smin = kept
        .iter()
        .map(|&i| eig.eigenvalues[i].sqrt())
        .fold(f64::INFINITY, f64::min);
    let mu2 = if damping.mu0 > 0.0 && smin < damping.sigma0 {
        damping.mu0 * damping.mu0 * (1.0 - (smin / damping.sigma0).powi(2))
    } else {
        0.0
    };
    let (mut damped, mut plain) = (DMatrix::zeros(m, m), DMatrix::zeros(m, m));
    for &i in &kept {
        let w = eig.eigenvectors.column(i);
        let ww = w * w.transpose();
        damped += &ww / (eig.eigenvalues[i] + mu2);
        plain += ww / eig.eigenvalues[i];
    }
    let at = a.transpose();
    (&at * damped, at * plain)
}

/// Strict-priority velocities: `q̇_k = q̇_{k−1} + (J_k P_{k−1})^# (ė*_k − J_k q̇_{k−1})`,
/// `P_k = P_{k−1} − (J_k P_{k−1})⁺ (J_k P_{k−1})` with the undamped, rank-truncated inverse.
pub fn solve_nullspace(levels: &[Level], n: usize, damping: Damping) -> DVector<f64> {
    let mut qd = DVector::zeros(n);
    let mut p = DMatrix::<f64>::identity(n, n);
    for (k, level) in levels.iter().enumerate() {
        let jp = &level.jacobian * &p;
        let residual = &level.target - &level.jacobian * &qd;
        let (damped, plain) = inverses(&jp, damping);
        qd += damped * residual;
        // Nothing below the last level needs its null space.
        if k + 1 < levels.len() {
            p -= plain * jp;
        }
    }
    qd
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    const L: [f64; 3] = [1.0, 0.8, 0.6];

    /// Planar 3R: tip of link `k` (1-based) and its 2×3 Jacobian.
    pub(crate) fn point(q: &[f64], k: usize) -> (f64, f64, DMatrix<f64>) {
        let mut angle = 0.0;
        let (mut x, mut y) = (0.0, 0.0);
        let mut angles = [0.0; 3];
        for i in 0..k {
            angle += q[i];
            angles[i] = angle;
            x += L[i] * angle.cos();
            y += L[i] * angle.sin();
        }
        let mut j = DMatrix::zeros(2, 3);
        for c in 0..k {
            for i in c..k {
                j[(0, c)] -= L[i] * angles[i].sin();
                j[(1, c)] += L[i] * angles[i].cos();
            }
        }
        (x, y, j)
    }

    #[test]
    fn t6_1_kinematics() {
        let (x, y, j) = point(&[0.3, 0.5, -0.4], 3);
        assert!((x - 2.065338453).abs() < 1e-9 && (y - 1.1030560848).abs() < 1e-9);
        let expect = [
            [-1.1030560848, -0.8075358781, -0.2336510054],
            [2.065338453, 1.1100019639, 0.5526365964],
        ];
        for r in 0..2 {
            for c in 0..3 {
                assert!((j[(r, c)] - expect[r][c]).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn t6_2_two_compatible_levels() {
        let q = [0.3, 0.5, -0.4];
        let (x, y, j) = point(&q, 3);
        let e1 = DVector::from_vec(vec![1.5 - x, 1.2 - y]);
        let level1 = Level {
            jacobian: j.clone(),
            target: e1.clone(),
        };
        let alone = solve_nullspace(std::slice::from_ref(&level1), 3, Damping::NONE);
        let expect1 = [-0.8346276323, 2.1174245858, -0.9583386154];
        assert!(
            (0..3).all(|i| (alone[i] - expect1[i]).abs() < 1e-9),
            "{alone}"
        );
        let posture = Level {
            jacobian: DMatrix::identity(3, 3),
            target: DVector::from_vec(q.iter().map(|v| -v).collect()),
        };
        let both = solve_nullspace(&[level1, posture], 3, Damping::NONE);
        let expect2 = [-0.9628634963, 2.2045663904, -0.6541190105];
        assert!(
            (0..3).all(|i| (both[i] - expect2[i]).abs() < 1e-9),
            "{both} j {j} e1 {e1} alone {alone}"
        );
        assert!(
            (&j * &both - e1).norm() < 1e-12,
            "level 1 still holds exactly"
        );
    }

    /// T6.4: the tip must reach p1, the elbow p2; they conflict. Euler at 1 kHz for 20 s.
    #[test]
    fn t6_4_conflict_keeps_the_higher_level() {
        let run = |tip_first: bool| {
            let mut q = vec![0.3, 0.5, -0.4];
            for _ in 0..20_000 {
                let (tx, ty, tj) = point(&q, 3);
                let (ex, ey, ej) = point(&q, 2);
                let tip = Level {
                    jacobian: tj,
                    target: DVector::from_vec(vec![1.2 - tx, 1.0 - ty]),
                };
                let elbow = Level {
                    jacobian: ej,
                    target: DVector::from_vec(vec![0.0 - ex, 1.5 - ey]),
                };
                let levels = if tip_first {
                    [tip, elbow]
                } else {
                    [elbow, tip]
                };
                let qd = solve_nullspace(&levels, 3, Damping::NONE);
                for i in 0..3 {
                    q[i] += 1e-3 * qd[i];
                }
            }
            q
        };
        let q = run(true);
        let expect = [0.4859183784, 1.3870721722, -2.2677816703];
        assert!((0..3).all(|i| (q[i] - expect[i]).abs() < 1e-8), "{q:?}");
        let (tx, ty, _) = point(&q, 3);
        let (ex, ey, _) = point(&q, 2);
        // After 20 s at λ = 1 the error is e^−20 ≈ 2e-9 of its start.
        assert!(
            (tx - 1.2).abs() < 1e-8 && (ty - 1.0).abs() < 1e-8,
            "the tip level holds"
        );
        assert!(
            (ex - 42.0 / 65.0).abs() < 1e-8 && (ey - 16.0 / 13.0).abs() < 1e-8,
            "elbow at the closest point ({ex}, {ey})"
        );
        assert!(
            ((ex - 0.0f64).hypot(ey - 1.5) - 0.7).abs() < 1e-8,
            "level-2 residual |p1 − p2| − l3 = 0.7"
        );
        let q = run(false);
        let (tx, ty, _) = point(&q, 3);
        let (ex, ey, _) = point(&q, 2);
        assert!(ex.abs() < 1e-8 && (ey - 1.5).abs() < 1e-8);
        assert!(
            (tx - 36.0 / 65.0).abs() < 1e-8 && (ty - 33.0 / 26.0).abs() < 1e-8,
            "({tx}, {ty})"
        );
    }

    #[test]
    fn t6_5_convergence_and_damping() {
        let mut q = vec![0.3, 0.5, -0.4];
        let goal = (1.5, 1.2);
        let (x0, y0, _) = point(&q, 3);
        let e0 = (goal.0 - x0).hypot(goal.1 - y0);
        for _ in 0..1000 {
            let (x, y, j) = point(&q, 3);
            let qd = solve_nullspace(
                &[Level {
                    jacobian: j,
                    target: DVector::from_vec(vec![goal.0 - x, goal.1 - y]),
                }],
                3,
                Damping::NONE,
            );
            for i in 0..3 {
                q[i] += 1e-3 * qd[i];
            }
        }
        let (x, y, _) = point(&q, 3);
        assert!(((goal.0 - x).hypot(goal.1 - y) / e0 - 0.367592).abs() < 1e-6);
        // Near the stretched-out singularity.
        let (_, _, j) = point(&[0.0, 0.01, 0.0], 3);
        let xd = DVector::from_vec(vec![0.1, 0.0]);
        let plain = damped_inverse(&j, Damping::NONE) * &xd;
        let expect = [9.99967, -14.48258, -6.20682];
        assert!(
            (0..3).all(|i| (plain[i] - expect[i]).abs() < 1e-4),
            "{plain}"
        );
        assert!((plain.norm() - 18.66).abs() < 5e-3);
        // DLS with μ = 0.1 (damping on: σ0 above the smallest singular value).
        let dls = damped_inverse(
            &j,
            Damping {
                mu0: 0.1,
                sigma0: 1e9,
            },
        ) * &xd;
        let expect = [0.0284214, -0.0415854, -0.0178223];
        assert!((0..3).all(|i| (dls[i] - expect[i]).abs() < 1e-6), "{dls}");
        let (_, _, j) = point(&[0.0, 1e-4, 0.0], 3);
        assert!(((damped_inverse(&j, Damping::NONE) * &xd).norm() - 1866.2).abs() < 0.1);
    }
}
