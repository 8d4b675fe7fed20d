//! Prioritised task control (the book's "Tasks and priorities"): each level is a task `J q̇ = ė*`; levels
//! are solved in strict priority, each in the null space of the ones above.
//!
//! Three solvers: [`solve_nullspace`], the equality-only fast path (damped null-space
//! projection); [`solve_cascade`], the cascade of QPs with bounds (Clarabel); and [`Hqp`],
//! a dense active-set hierarchical QP with bounds and inequality rows at every level,
//! fast enough for a controller tick. They agree on equality stacks.

mod hqp;
mod qp;
mod stack;
pub mod task;

pub use hqp::{Hqp, HqpError, HqpLevel};
pub use qp::{solve_cascade, QpFailure};
pub use stack::{CustomTasks, Reference, StackBuilder, TaskReading, TickStack};

use nalgebra::{DMatrix, DVector, Dyn, SymmetricEigen};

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

/// The eigen-decomposition of `A Aᵀ`, the threshold above which an eigenpair is kept,
/// and the damping `μ²`.
fn spectrum(a: &DMatrix<f64>, damping: Damping) -> (SymmetricEigen<f64, Dyn>, f64, f64) {
    gram_spectrum(a * a.transpose(), damping)
}

/// The eigen-decomposition of a Gram matrix (`A Aᵀ` or `Aᵀ A`), the threshold above which
/// an eigenpair is kept, and the damping `μ²` from its smallest kept singular value.
fn gram_spectrum(gram: DMatrix<f64>, damping: Damping) -> (SymmetricEigen<f64, Dyn>, f64, f64) {
    let eig = gram.symmetric_eigen();
    let lmax = eig.eigenvalues.max().max(0.0);
    let threshold = RANK_TOLERANCE * lmax;
    let smin = eig
        .eigenvalues
        .iter()
        .filter(|&&l| l > threshold)
        .map(|l| l.sqrt())
        .fold(f64::INFINITY, f64::min);
    let mu2 = if damping.mu0 > 0.0 && smin < damping.sigma0 {
        damping.mu0 * damping.mu0 * (1.0 - (smin / damping.sigma0).powi(2))
    } else {
        0.0
    };
    (eig, threshold, mu2)
}

/// The damped inverse and the undamped pseudo-inverse of `a` from one eigen-decomposition.
fn inverses(a: &DMatrix<f64>, damping: Damping) -> (DMatrix<f64>, DMatrix<f64>) {
    let (m, n) = a.shape();
    if m == 0 || n == 0 {
        return (DMatrix::zeros(n, m), DMatrix::zeros(n, m));
    }
    let (eig, threshold, mu2) = spectrum(a, damping);
    let kept = (0..m).filter(|&i| eig.eigenvalues[i] > threshold);
    let (mut damped, mut plain) = (DMatrix::zeros(m, m), DMatrix::zeros(m, m));
    for i in kept {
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
///
/// Computed with an orthonormal basis `Z` of the remaining null space (`P = Z Zᵀ`) instead of
/// `P`: with `B = J Z`, the inverses act through the smaller of the Gram matrices `B Bᵀ`
/// and `Bᵀ B`, which have the same nonzero spectrum as `J P (J P)ᵀ`, so the rank
/// truncation and the damping are the same as with `P`. A Gram matrix that a Cholesky
/// factorisation shows to exceed the rank threshold (and, with damping on, `σ0²`) is
/// inverted by Cholesky; otherwise by its eigen-decomposition. After each level but the
/// last, `Z` shrinks to the null space of the kept directions.
pub fn solve_nullspace(levels: &[Level], n: usize, damping: Damping) -> DVector<f64> {
    let mut qd = DVector::zeros(n);
    // `None`: the identity (nothing frozen yet).
    let mut z: Option<DMatrix<f64>> = None;
    for (k, level) in levels.iter().enumerate() {
        let m = level.jacobian.nrows();
        let d = z.as_ref().map_or(n, |z| z.ncols());
        if m == 0 || d == 0 {
            continue;
        }
        let last = k + 1 == levels.len();
        let b = match &z {
            None => level.jacobian.clone(),
            Some(z) => &level.jacobian * z,
        };
        let mut residual = level.target.clone();
        residual.gemv(-1.0, &level.jacobian, &qd, 1.0);
        let (step, null) = level_step(&b, &residual, damping, !last);
        match &z {
            None => qd += &step,
            Some(z) => qd.gemv(1.0, z, &step, 1.0),
        }
        if let Some(null) = null {
            z = Some(match &z {
                None => null,
                Some(z) => z * null,
            });
        }
    }
    qd
}

/// One level in the coordinates of `Z`: the step `B^# r` (damped, rank-truncated) and, if
/// asked, an orthonormal basis (`d × d'`) of what remains of `R^d` after the kept directions.
fn level_step(
    b: &DMatrix<f64>,
    r: &DVector<f64>,
    damping: Damping,
    want_null: bool,
) -> (DVector<f64>, Option<DMatrix<f64>>) {
    let (m, d) = b.shape();
    let wide = m <= d;
    // The smaller Gram matrix: B Bᵀ (m × m) or Bᵀ B (d × d).
    let gram = if wide { b * b.transpose() } else { b.tr_mul(b) };
    let size = gram.nrows();
    let mut tau = RANK_TOLERANCE * gram.trace();
    if damping.mu0 > 0.0 {
        tau = tau.max(damping.sigma0 * damping.sigma0);
    }
    let shifted = DMatrix::from_fn(size, size, |i, j| {
        gram[(i, j)] - if i == j { tau } else { 0.0 }
    });
    if tau > 0.0 && shifted.cholesky().is_some() {
        if let Some(chol) = gram.clone().cholesky() {
            // Every direction kept, no damping.
            return if wide {
                let step = b.tr_mul(&chol.solve(r));
                (step, want_null.then(|| complement(&b.transpose())))
            } else {
                let step = chol.solve(&b.tr_mul(r));
                (step, want_null.then(|| DMatrix::zeros(d, 0)))
            };
        }
    }
    let (eig, threshold, mu2) = gram_spectrum(gram, damping);
    let kept: Vec<usize> = (0..size)
        .filter(|&i| eig.eigenvalues[i] > threshold)
        .collect();
    if wide {
        // Eigenvectors v of B Bᵀ: step Bᵀ Σ v (vᵀ r)/(λ + μ²); kept directions Bᵀ v/√λ.
        let mut y = DVector::zeros(m);
        for &i in &kept {
            let v = eig.eigenvectors.column(i);
            y.axpy(v.dot(r) / (eig.eigenvalues[i] + mu2), &v, 1.0);
        }
        let step = b.tr_mul(&y);
        let null = want_null.then(|| {
            let mut u = DMatrix::zeros(d, kept.len());
            for (c, &i) in kept.iter().enumerate() {
                let col = b.tr_mul(&eig.eigenvectors.column(i)) / eig.eigenvalues[i].sqrt();
                u.set_column(c, &col);
            }
            complement(&u)
        });
        (step, null)
    } else {
        // Eigenvectors u of Bᵀ B: step Σ u (uᵀ Bᵀ r)/(λ + μ²); the others span the rest.
        let g = b.tr_mul(r);
        let mut step = DVector::zeros(d);
        for &i in &kept {
            let u = eig.eigenvectors.column(i);
            step.axpy(u.dot(&g) / (eig.eigenvalues[i] + mu2), &u, 1.0);
        }
        let null = want_null.then(|| {
            let rest: Vec<usize> = (0..d)
                .filter(|&i| eig.eigenvalues[i] <= threshold)
                .collect();
            DMatrix::from_fn(d, rest.len(), |r, c| eig.eigenvectors[(r, rest[c])])
        });
        (step, null)
    }
}

/// An orthonormal basis of the orthogonal complement of the columns of `u` (`d × r`, full
/// column rank): the last `d − r` columns of the Householder `Q` of `u`.
fn complement(u: &DMatrix<f64>) -> DMatrix<f64> {
    let (d, r) = u.shape();
    let mut a = u.clone();
    let mut betas = Vec::with_capacity(r);
    for j in 0..r.min(d) {
        let norm = a.view((j, j), (d - j, 1)).norm();
        if norm == 0.0 {
            betas.push(0.0);
            continue;
        }
        let alpha = if a[(j, j)] >= 0.0 { -norm } else { norm };
        betas.push(1.0 / (norm * (norm + a[(j, j)].abs())));
        a[(j, j)] -= alpha;
        for c in j + 1..r {
            let t = betas[j] * a.view((j, j), (d - j, 1)).dot(&a.view((j, c), (d - j, 1)));
            for i in j..d {
                a[(i, c)] -= t * a[(i, j)];
            }
        }
    }
    let k = r.min(d);
    let mut q = DMatrix::zeros(d, d - k);
    for c in 0..d - k {
        q[(k + c, c)] = 1.0;
        for j in (0..k).rev() {
            let t = betas[j] * a.view((j, j), (d - j, 1)).dot(&q.view((j, c), (d - j, 1)));
            for i in j..d {
                q[(i, c)] -= t * a[(i, j)];
            }
        }
    }
    q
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

    /// The straightforward form of [`solve_nullspace`] (explicit inverses and the projector
    /// `P`), as it was before the null-space-basis rewrite.
    fn nullspace_by_inverses(levels: &[Level], n: usize, damping: Damping) -> DVector<f64> {
        let mut qd = DVector::zeros(n);
        let mut p = DMatrix::<f64>::identity(n, n);
        for (k, level) in levels.iter().enumerate() {
            let jp = &level.jacobian * &p;
            let residual = &level.target - &level.jacobian * &qd;
            let (damped, plain) = inverses(&jp, damping);
            qd += damped * residual;
            if k + 1 < levels.len() {
                p -= plain * jp;
            }
        }
        qd
    }

    /// The null-space-basis form equals the explicit inverses to rounding, damped or not,
    /// on random stacks, including levels that repeat a row of a higher level. (A level lying wholly
    /// in the span of the levels above has a projected Jacobian of pure rounding noise,
    /// which both forms invert relative to its own size; such stacks are left out.)
    #[test]
    fn nullspace_rewrite_matches_explicit_inverses() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5eed_0005);
        let (mut worst, mut worst_ratio) = (0.0f64, 0.0f64);
        for _ in 0..2000 {
            let n = rng.random_range(1..=10usize);
            let k = rng.random_range(1..=4usize);
            let mut left = n;
            let mut levels: Vec<Level> = Vec::new();
            while levels.len() < k && left > 0 {
                let m = rng.random_range(1..=left);
                left -= m;
                let mut jacobian = DMatrix::from_fn(m, n, |_, _| rng.random_range(-1.0..1.0));
                if let Some(first) = levels.first().filter(|_| rng.random_range(0..3) == 0) {
                    // Repeat a row of level 1 on top of the fresh ones.
                    jacobian = jacobian.insert_row(0, 0.0);
                    jacobian.row_mut(0).copy_from(&first.jacobian.row(0));
                }
                let rows = jacobian.nrows();
                levels.push(Level {
                    jacobian,
                    target: DVector::from_fn(rows, |_, _| rng.random_range(-1.0..1.0)),
                });
            }
            let damping = if rng.random_range(0..2) == 0 {
                Damping::NONE
            } else {
                Damping {
                    mu0: 0.05,
                    sigma0: rng.random_range(0.0..0.5),
                }
            };
            let a = solve_nullspace(&levels, n, damping);
            let b = nullspace_by_inverses(&levels, n, damping);
            let d = (&a - &b).amax() / (1.0 + b.amax());
            // Rounding in either form grows with κ² of each projected Jacobian (the largest
            // eigenvalue of J Jᵀ over the smallest kept one of J P (J P)ᵀ), compounded over
            // the levels through P.
            let mut p = DMatrix::<f64>::identity(n, n);
            let mut kappa2 = 1.0f64;
            for level in &levels {
                let jp = &level.jacobian * &p;
                let (eig, threshold, _) = spectrum(&jp, Damping::NONE);
                let kept = eig.eigenvalues.iter().filter(|&&l| l > threshold);
                let lo = kept.fold(f64::INFINITY, |a, &l| a.min(l));
                let hi = (&level.jacobian * level.jacobian.transpose())
                    .symmetric_eigen()
                    .eigenvalues
                    .max();
                kappa2 *= (hi / lo).max(1.0);
                p -= inverses(&jp, Damping::NONE).1 * jp;
            }
            assert!(d < 1e-15 * kappa2, "Πκ² {kappa2:.1e}: {a} vs {b}");
            worst_ratio = worst_ratio.max(d / (f64::EPSILON * kappa2));
            if kappa2 <= 100.0 {
                worst = worst.max(d);
            }
        }
        eprintln!(
            "explicit inverses vs null-space basis: worst relative difference {worst:.1e} \
             for Πκ ≤ 10, at most {worst_ratio:.2} ε·Πκ² overall"
        );
        assert!(worst < 1e-13);
    }

    /// The bench tick (Panda, three levels, damping μ0 = σ0 = 0.05): the two forms agree.
    #[test]
    fn nullspace_rewrite_matches_on_the_panda_tick() {
        use crate::model::{forward_kinematics, frame_jacobian, Data, Model, ReferenceFrame};
        let model = Model::from_urdf(
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../robots/panda.urdf"),
        )
        .unwrap();
        let mut data = Data::new(&model);
        let q = DVector::from_vec(vec![0.1, -0.4, 0.2, -2.0, 0.1, 1.6, 0.7, 0.02]);
        forward_kinematics(&model, &mut data, &q);
        let nv = model.nv();
        let mut jac = |link: &str| {
            frame_jacobian(
                &model,
                &mut data,
                model.link_id(link).unwrap(),
                ReferenceFrame::LocalWorldAligned,
            );
            DMatrix::from_fn(6, nv, |r, c| data.jacobian[(r, c)])
        };
        let levels = [
            Level {
                jacobian: jac("panda_hand_tcp"),
                target: DVector::from_element(6, 0.05),
            },
            Level {
                jacobian: jac("panda_link5"),
                target: DVector::from_element(6, -0.02),
            },
            Level {
                jacobian: DMatrix::identity(nv, nv),
                target: -&q * 0.5,
            },
        ];
        for damping in [
            Damping::NONE,
            Damping {
                mu0: 0.05,
                sigma0: 0.05,
            },
        ] {
            let a = solve_nullspace(&levels, nv, damping);
            let b = nullspace_by_inverses(&levels, nv, damping);
            assert!((&a - &b).amax() < 1e-12, "{damping:?}: {a} vs {b}");
            eprintln!("Panda tick {damping:?}: |Δ|∞ = {:.1e}", (&a - &b).amax());
        }
    }

    #[test]
    fn planar_3r_kinematics() {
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
    fn two_compatible_levels() {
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

    /// The tip must reach p1, the elbow p2; they conflict. Euler at 1 kHz for 20 s.
    #[test]
    fn conflict_keeps_the_higher_level() {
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
    fn convergence_and_damping() {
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
