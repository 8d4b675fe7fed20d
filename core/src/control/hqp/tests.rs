//! Unit tests of the hierarchical QP against closed forms and the other two solvers.

use super::super::{solve_cascade, solve_nullspace, tests::point, Damping};
use super::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const INF: f64 = f64::INFINITY;

fn eq(j: DMatrix<f64>, t: Vec<f64>) -> HqpLevel {
    HqpLevel::from(Level {
        jacobian: j,
        target: DVector::from_vec(t),
    })
}

/// The planar 3R levels of the book's "Tasks and priorities": EE to (1.5, 1.2) and posture to 0, gain λ.
fn arm_levels(lambda: f64) -> Vec<HqpLevel> {
    let q = [0.3, 0.5, -0.4];
    let (x, y, j) = point(&q, 3);
    vec![
        eq(j, vec![lambda * (1.5 - x), lambda * (1.2 - y)]),
        eq(
            DMatrix::identity(3, 3),
            q.iter().map(|v| -lambda * v).collect(),
        ),
    ]
}

fn close(x: &DVector<f64>, expect: &[f64], tol: f64) -> bool {
    x.len() == expect.len() && (0..x.len()).all(|i| (x[i] - expect[i]).abs() < tol)
}

/// Two compatible levels, no bounds: the undamped null-space result.
#[test]
fn planar_3r_equality_cascade() {
    let inf = DVector::from_element(3, INF);
    let mut hqp = Hqp::new(3);
    let x = hqp.solve(&arm_levels(1.0), &-&inf, &inf).unwrap().clone();
    assert!(
        close(&x, &[-0.9628634963, 2.2045663904, -0.6541190105], 1e-9),
        "{x}"
    );
    let l = arm_levels(1.0);
    assert!((&l[0].eq_jacobian * &x - &l[0].eq_target).norm() < 1e-12);
    let levels: Vec<Level> = l
        .iter()
        .map(|l| Level {
            jacobian: l.eq_jacobian.clone(),
            target: l.eq_target.clone(),
        })
        .collect();
    let ns = solve_nullspace(&levels, 3, Damping::NONE);
    assert!((&x - &ns).amax() < 1e-12, "{x} vs {ns}");
}

/// |q̇_i| ≤ 0.5 makes level 1 infeasible; its unique least-squares optimum holds.
#[test]
fn planar_3r_with_speed_bounds() {
    let b = DVector::from_element(3, 0.5);
    let mut hqp = Hqp::new(3);
    let x = hqp.solve(&arm_levels(1.0), &-&b, &b).unwrap().clone();
    assert!(close(&x, &[-0.0124518822, 0.5, -0.5], 1e-9), "{x}");
    let l = arm_levels(1.0);
    let residual = &l[0].eq_jacobian * &x - &l[0].eq_target;
    assert!(
        close(&residual, &[0.2921311411, 0.1560214173], 1e-9),
        "{residual}"
    );
    assert!((residual.norm_squared() - 0.1096832863).abs() < 1e-9);
    let x = hqp.solve(&arm_levels(0.2), &-&b, &b).unwrap();
    assert!(
        close(x, &[-0.1925726993, 0.4409132781, -0.1308238021], 1e-9),
        "{x}"
    );
}

/// A satisfied inequality task leaves the level below free; an active one constrains it
/// as an inequality (projection on the half-plane x0 + x1 ≤ 1).
#[test]
fn satisfied_inequality_leaves_the_next_level_free() {
    let limit = HqpLevel::inequality(
        DMatrix::from_row_slice(1, 2, &[1.0, 1.0]),
        DVector::from_element(1, -INF),
        DVector::from_element(1, 1.0),
    );
    let b = DVector::from_element(2, 1.0);
    let mut hqp = Hqp::new(2);
    let x = hqp
        .solve(
            &[limit.clone(), eq(DMatrix::identity(2, 2), vec![0.2, 0.3])],
            &-&b,
            &b,
        )
        .unwrap();
    assert!(close(x, &[0.2, 0.3], 1e-14), "{x}");
    // (0.9, 0.6) − ((1.5 − 1)/2)(1, 1).
    let x = hqp
        .solve(
            &[limit, eq(DMatrix::identity(2, 2), vec![0.9, 0.6])],
            &-&b,
            &b,
        )
        .unwrap();
    assert!(close(x, &[0.65, 0.35], 1e-14), "{x}");
}

/// Box x0 ∈ [−1, 1], x1 ∈ [−10, 10]. Level 1: x0 ≥ 2 (cannot hold: best x0 = 1, slack 1,
/// frozen) and x1 − x0 ≥ 0 (satisfiable, stays an inequality). Level 2 wants (−1, 5),
/// then (−1, 0): x0 stays at 1 although level 2 pulls it to −1; x1 is free above x0.
#[test]
fn violated_inequality_is_minimised_and_frozen() {
    let level1 = HqpLevel::inequality(
        DMatrix::from_row_slice(2, 2, &[1.0, 0.0, -1.0, 1.0]),
        DVector::from_vec(vec![2.0, 0.0]),
        DVector::from_vec(vec![INF, INF]),
    );
    let lower = DVector::from_vec(vec![-1.0, -10.0]);
    let upper = DVector::from_vec(vec![1.0, 10.0]);
    let mut hqp = Hqp::new(2);
    for (target, expect) in [([-1.0, 5.0], [1.0, 5.0]), ([-1.0, 0.0], [1.0, 1.0])] {
        let levels = [level1.clone(), eq(DMatrix::identity(2, 2), target.to_vec())];
        let x = hqp.solve(&levels, &lower, &upper).unwrap();
        assert!(close(x, &expect, 1e-14), "{target:?}: {x}");
    }
    // Without level 1 the posture is reached as far as the box allows.
    let x = hqp
        .solve(
            &[eq(DMatrix::identity(2, 2), vec![-1.0, 5.0])],
            &lower,
            &upper,
        )
        .unwrap();
    assert!(close(x, &[-1.0, 5.0], 1e-14), "{x}");
    // A violated row with l = u is an equality task; two at level 1 conflict with the
    // box and freeze the least-squares compromise x0 = 1, x1 = 10.
    let level1 = HqpLevel::inequality(
        DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]),
        DVector::from_vec(vec![3.0, 20.0]),
        DVector::from_vec(vec![3.0, 20.0]),
    );
    let x = hqp
        .solve(
            &[level1, eq(DMatrix::identity(2, 2), vec![0.0, 0.0])],
            &lower,
            &upper,
        )
        .unwrap();
    assert!(close(x, &[1.0, 10.0], 1e-14), "{x}");
}

fn random_matrix(rng: &mut ChaCha8Rng, rows: usize, cols: usize) -> DMatrix<f64> {
    DMatrix::from_fn(rows, cols, |_, _| rng.random_range(-1.0..1.0))
}

fn random_vector(rng: &mut ChaCha8Rng, len: usize, a: f64) -> DVector<f64> {
    DVector::from_fn(len, |_, _| rng.random_range(-a..a))
}

/// Equality levels with box bounds, solved by Clarabel's cascade and by the HQP.
#[test]
fn agrees_with_the_clarabel_cascade_on_random_problems() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0006);
    let (mut compared, mut active_bounds, mut worst) = (0, 0, 0.0f64);
    let (mut clarabel_failed, mut relaxed, mut worst_relaxed) = (0, 0, 0.0f64);
    for problem in 0..240 {
        let n = rng.random_range(3..=10usize);
        let k = rng.random_range(2..=4usize);
        let mut rows: Vec<usize> = (0..k).map(|_| rng.random_range(1..=n)).collect();
        // At least n rows in all, so the hierarchical optimum is unique.
        let total: usize = rows.iter().sum();
        if total < n {
            rows[k - 1] += n - total;
        }
        let levels: Vec<Level> = rows
            .iter()
            .map(|&m| Level {
                jacobian: random_matrix(&mut rng, m, n),
                target: random_vector(&mut rng, m, 1.0),
            })
            .collect();
        let mut lower = DVector::zeros(n);
        let mut upper = DVector::zeros(n);
        for i in 0..n {
            lower[i] = rng.random_range(-1.2..0.1);
            upper[i] = lower[i] + rng.random_range(0.2..2.0);
            if rng.random_range(0.0..1.0) < 0.1 {
                lower[i] = -INF;
            }
            if rng.random_range(0.0..1.0) < 0.1 {
                upper[i] = INF;
            }
        }
        let hlevels: Vec<HqpLevel> = levels.iter().map(HqpLevel::equality).collect();
        let x = Hqp::new(n).solve(&hlevels, &lower, &upper).unwrap().clone();
        // Clarabel occasionally stops short (InsufficientProgress at 1e-12 tolerances).
        let Ok(reference) = solve_cascade(&levels, &lower, &upper) else {
            clarabel_failed += 1;
            continue;
        };
        let diff = (&x - &reference).amax() / (1.0 + reference.amax());
        if diff >= 1e-6 {
            // Clarabel holds higher levels only to ±1e-9 (qp.rs FREEZE), and a lower
            // level may profit from that slack through a weak direction. Accept only if
            // the HQP is lexicographically better: lower at the first level that differs.
            let first = levels.iter().find_map(|l| {
                let f = |v: &DVector<f64>| (&l.jacobian * v - &l.target).norm_squared();
                let (a, b) = (f(&x), f(&reference));
                ((a - b).abs() > 1e-12 * (1.0 + b)).then_some((a, b))
            });
            assert!(
                matches!(first, Some((a, b)) if a < b),
                "problem {problem} (n {n}, rows {rows:?}): {x} vs Clarabel {reference}"
            );
            relaxed += 1;
            worst_relaxed = worst_relaxed.max(diff);
        } else {
            worst = worst.max(diff);
        }
        assert!((0..n).all(|i| x[i] >= lower[i] - 1e-12 && x[i] <= upper[i] + 1e-12));
        compared += 1;
        active_bounds += (0..n)
            .filter(|&i| (x[i] - lower[i]).abs() < 1e-9 || (x[i] - upper[i]).abs() < 1e-9)
            .count();
    }
    eprintln!(
        "{compared} problems compared ({clarabel_failed} Clarabel failures skipped), \
         {active_bounds} active bounds, worst relative difference {worst:.2e}; \
         {relaxed} differ by up to {worst_relaxed:.2e} where the HQP is better at a \
         higher level"
    );
    assert!(compared >= 200 && active_bounds > 200 && relaxed * 20 <= compared);
}

/// Equality stacks with fewer rows than variables and no bounds: the least-norm choice
/// equals the undamped null-space recursion.
#[test]
fn underdetermined_equality_stacks_match_the_nullspace_path() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0007);
    let mut worst = 0.0f64;
    for problem in 0..200 {
        let n = rng.random_range(3..=10usize);
        let k = rng.random_range(1..=4usize);
        // Fewer rows than variables in all: the least-norm choice matters.
        let mut left = n - 1;
        let mut levels = Vec::new();
        while levels.len() < k && left > 0 {
            let m = rng.random_range(1..=left);
            left -= m;
            levels.push(Level {
                jacobian: random_matrix(&mut rng, m, n),
                target: random_vector(&mut rng, m, 1.0),
            });
        }
        let inf = DVector::from_element(n, INF);
        let hlevels: Vec<HqpLevel> = levels.iter().map(HqpLevel::equality).collect();
        let x = Hqp::new(n).solve(&hlevels, &-&inf, &inf).unwrap().clone();
        let ns = solve_nullspace(&levels, n, Damping::NONE);
        let diff = (&x - &ns).amax() / (1.0 + ns.amax());
        assert!(diff < 1e-9, "problem {problem}: {x} vs {ns}");
        worst = worst.max(diff);
    }
    eprintln!("worst relative difference to the null-space path {worst:.2e}");
}

// ---- Brute-force reference for inequality tasks (tiny problems) ----

type Row = (DVector<f64>, f64, f64);

/// `min |A x − b|²` over `{K x = k}`, least-norm among the minimisers; `None` if
/// `K x = k` is inconsistent. By SVD pseudo-inverses.
fn constrained_ls(
    n: usize,
    k_rows: &[(DVector<f64>, f64)],
    a_rows: &[(DVector<f64>, f64)],
) -> Option<DVector<f64>> {
    let (xp, z) = if k_rows.is_empty() {
        (DVector::zeros(n), DMatrix::identity(n, n))
    } else {
        let km = DMatrix::from_fn(k_rows.len(), n, |i, j| k_rows[i].0[j]);
        let kv = DVector::from_iterator(k_rows.len(), k_rows.iter().map(|r| r.1));
        let xp = km.clone().pseudo_inverse(1e-9).unwrap() * &kv;
        if (&km * &xp - &kv).amax() > 1e-9 {
            return None;
        }
        let eig = (km.transpose() * &km).symmetric_eigen();
        let lmax = eig.eigenvalues.amax().max(1.0);
        let cols: Vec<usize> = (0..n)
            .filter(|&i| eig.eigenvalues[i] <= 1e-12 * lmax)
            .collect();
        let z = DMatrix::from_fn(n, cols.len(), |r, c| eig.eigenvectors[(r, cols[c])]);
        (xp, z)
    };
    if a_rows.is_empty() || z.ncols() == 0 {
        return Some(xp);
    }
    let am = DMatrix::from_fn(a_rows.len(), n, |i, j| a_rows[i].0[j]);
    let av = DVector::from_iterator(a_rows.len(), a_rows.iter().map(|r| r.1));
    let az = &am * &z;
    let y = az.pseudo_inverse(1e-9).unwrap() * (av - &am * &xp);
    Some(xp + z * y)
}

fn dist(v: f64, l: f64, u: f64) -> f64 {
    if v > u {
        v - u
    } else if v < l {
        l - v
    } else {
        0.0
    }
}

/// One level by enumeration of every state (free / at lower / at upper) of the hard
/// and objective inequality rows: the feasible candidate of least true objective.
fn reference_level(
    n: usize,
    frozen: &[(DVector<f64>, f64)],
    hard: &[Row],
    eqs: &[(DVector<f64>, f64)],
    soft: &[Row],
) -> DVector<f64> {
    let rows = hard.len() + soft.len();
    let mut best: Option<(f64, DVector<f64>)> = None;
    let mut state = vec![0u8; rows];
    'codes: for code in 0..3usize.pow(rows as u32) {
        let mut c = code;
        let mut active = 0;
        for s in state.iter_mut() {
            *s = (c % 3) as u8;
            c /= 3;
        }
        for (i, &s) in state.iter().enumerate() {
            let (l, u) = if i < hard.len() {
                (hard[i].1, hard[i].2)
            } else {
                (soft[i - hard.len()].1, soft[i - hard.len()].2)
            };
            if (s == 1 && !l.is_finite()) || (s == 2 && !u.is_finite()) {
                continue 'codes;
            }
            if i < hard.len() && s > 0 {
                active += 1;
            }
        }
        if active > n {
            continue;
        }
        let mut k_rows: Vec<(DVector<f64>, f64)> = frozen.to_vec();
        for (i, row) in hard.iter().enumerate() {
            match state[i] {
                1 => k_rows.push((row.0.clone(), row.1)),
                2 => k_rows.push((row.0.clone(), row.2)),
                _ => {}
            }
        }
        let mut a_rows: Vec<(DVector<f64>, f64)> = eqs.to_vec();
        for (i, row) in soft.iter().enumerate() {
            match state[hard.len() + i] {
                1 => a_rows.push((row.0.clone(), row.1)),
                2 => a_rows.push((row.0.clone(), row.2)),
                _ => {}
            }
        }
        let Some(x) = constrained_ls(n, &k_rows, &a_rows) else {
            continue;
        };
        if hard.iter().any(|(a, l, u)| {
            let v = a.dot(&x);
            v < l - 1e-9 || v > u + 1e-9
        }) {
            continue;
        }
        let f: f64 = eqs
            .iter()
            .map(|(a, b)| (a.dot(&x) - b).powi(2))
            .sum::<f64>()
            + soft
                .iter()
                .map(|(c, l, u)| dist(c.dot(&x), *l, *u).powi(2))
                .sum::<f64>();
        if best.as_ref().is_none_or(|(bf, _)| f < *bf - 1e-13) {
            best = Some((f, x));
        }
    }
    best.expect("the hard rows are feasible").1
}

/// The hierarchy by brute force: each level enumerated, then frozen (equality rows and
/// violated inequality rows at their reached values; satisfied rows become hard).
fn reference(levels: &[HqpLevel], lower: &DVector<f64>, upper: &DVector<f64>) -> DVector<f64> {
    let n = lower.len();
    let mut frozen: Vec<(DVector<f64>, f64)> = Vec::new();
    let mut hard: Vec<Row> = (0..n)
        .map(|i| {
            (
                DVector::from_fn(n, |r, _| if r == i { 1.0 } else { 0.0 }),
                lower[i],
                upper[i],
            )
        })
        .collect();
    for level in levels {
        let eqs: Vec<(DVector<f64>, f64)> = (0..level.eq_target.len())
            .map(|r| (level.eq_jacobian.row(r).transpose(), level.eq_target[r]))
            .collect();
        let soft: Vec<Row> = (0..level.ineq_lower.len())
            .map(|r| {
                (
                    level.ineq_jacobian.row(r).transpose(),
                    level.ineq_lower[r],
                    level.ineq_upper[r],
                )
            })
            .collect();
        let x = reference_level(n, &frozen, &hard, &eqs, &soft);
        for (a, _) in eqs {
            let v = a.dot(&x);
            frozen.push((a, v));
        }
        for (c, l, u) in soft {
            let v = c.dot(&x);
            if dist(v, l, u) > 1e-9 {
                frozen.push((c, v));
            } else {
                hard.push((c, l, u));
            }
        }
    }
    let least: Vec<(DVector<f64>, f64)> = (0..n)
        .map(|i| {
            (
                DVector::from_fn(n, |r, _| if r == i { 1.0 } else { 0.0 }),
                0.0,
            )
        })
        .collect();
    reference_level(n, &frozen, &hard, &least, &[])
}

fn random_inequality_problem(
    rng: &mut ChaCha8Rng,
    n: usize,
    k: usize,
    max_eq: usize,
    max_ineq: usize,
) -> (Vec<HqpLevel>, DVector<f64>, DVector<f64>) {
    let levels = (0..k)
        .map(|_| {
            let me = rng.random_range(0..=max_eq);
            let mi = rng.random_range(if me == 0 { 1 } else { 0 }..=max_ineq);
            let mut lower = DVector::zeros(mi);
            let mut upper = DVector::zeros(mi);
            for r in 0..mi {
                let centre = rng.random_range(-1.0..1.0);
                let width = rng.random_range(0.0..1.0);
                lower[r] = centre - width / 2.0;
                upper[r] = centre + width / 2.0;
                match rng.random_range(0..6) {
                    0 => lower[r] = -INF,
                    1 => upper[r] = INF,
                    2 => upper[r] = lower[r],
                    _ => {}
                }
            }
            HqpLevel {
                eq_jacobian: random_matrix(rng, me, n),
                eq_target: random_vector(rng, me, 1.5),
                ineq_jacobian: random_matrix(rng, mi, n),
                ineq_lower: lower,
                ineq_upper: upper,
            }
        })
        .collect();
    let lower = DVector::from_fn(n, |_, _| rng.random_range(-1.0..0.2));
    let upper = DVector::from_fn(n, |i, _| lower[i] + rng.random_range(0.3..1.5));
    (levels, lower, upper)
}

/// Inequality tasks at every level against the brute-force enumeration.
#[test]
fn inequality_tasks_match_an_exhaustive_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0008);
    let (mut worst, mut frozen_violations) = (0.0f64, 0);
    for problem in 0..150 {
        let n = rng.random_range(2..=3usize);
        let k = rng.random_range(2..=3usize);
        let (levels, lower, upper) = random_inequality_problem(&mut rng, n, k, 1, 2);
        let x = Hqp::new(n).solve(&levels, &lower, &upper).unwrap().clone();
        let r = reference(&levels, &lower, &upper);
        let diff = (&x - &r).amax();
        assert!(
            diff < 1e-7,
            "problem {problem}: HQP {x} vs reference {r}\n{levels:?}\n{lower} {upper}"
        );
        worst = worst.max(diff);
        let x = &x;
        frozen_violations += levels
            .iter()
            .flat_map(|l| {
                (0..l.ineq_lower.len()).map(move |i| {
                    dist(
                        (l.ineq_jacobian.row(i) * x)[0],
                        l.ineq_lower[i],
                        l.ineq_upper[i],
                    )
                })
            })
            .filter(|&d| d > 1e-6)
            .count();
    }
    eprintln!("worst difference to the reference {worst:.2e}; {frozen_violations} violated inequality rows at the optimum");
    assert!(frozen_violations > 20, "the set exercises violated rows");
}

/// Larger random problems with inequality tasks: no failure, bounds hold, a reused
/// (warm) solver agrees with a cold one, and a repeated solve is bitwise identical.
#[test]
fn larger_inequality_problems_are_consistent() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0009);
    let mut warm = Hqp::new(12);
    let mut worst = 0.0f64;
    for problem in 0..300 {
        let n = 12;
        let k = rng.random_range(2..=4usize);
        let (levels, lower, upper) = random_inequality_problem(&mut rng, n, k, 6, 6);
        let cold = Hqp::new(n).solve(&levels, &lower, &upper).unwrap().clone();
        assert!(
            (0..n).all(|i| cold[i] >= lower[i] - 1e-12 && cold[i] <= upper[i] + 1e-12),
            "problem {problem}"
        );
        let first = warm.solve(&levels, &lower, &upper).unwrap().clone();
        let again = warm.solve(&levels, &lower, &upper).unwrap().clone();
        assert_eq!(first, again, "problem {problem}: repeated solve");
        worst = worst.max((&first - &cold).amax());
        assert!(
            (&first - &cold).amax() < 1e-8,
            "problem {problem}: {first} vs {cold}"
        );
    }
    eprintln!("worst warm/cold difference {worst:.2e}");
}

/// The same problem twice: bitwise identical, and the second call is one face solve
/// per level. A slowly varying sequence (3R arm under Euler integration, bounds and a
/// joint-limit inequality task) matches cold solves with fewer iterations.
#[test]
fn warm_start_is_deterministic_and_tracks_a_sequence() {
    let b = DVector::from_element(3, 0.5);
    let mut hqp = Hqp::new(3);
    let first = hqp.solve(&arm_levels(1.0), &-&b, &b).unwrap().clone();
    let cold_iterations = hqp.iterations();
    let second = hqp.solve(&arm_levels(1.0), &-&b, &b).unwrap().clone();
    assert_eq!(first, second);
    assert!(
        hqp.iterations() <= 2 && cold_iterations > 2,
        "{cold_iterations} then {}",
        hqp.iterations()
    );

    let mut q = vec![0.3, 0.5, -0.4];
    let (mut warm_it, mut cold_it) = (0, 0);
    let mut warm = Hqp::new(3);
    let dt = 0.02;
    for step in 0..1000 {
        let (x, y, j) = point(&q, 3);
        // Joint 3 stays above −0.9 (gain 5); the tip goes to (1.5, 1.2); posture to 0.
        let limit = HqpLevel::inequality(
            DMatrix::from_row_slice(1, 3, &[0.0, 0.0, 1.0]),
            DVector::from_element(1, 5.0 * (-0.9 - q[2])),
            DVector::from_element(1, INF),
        );
        let levels = [
            limit,
            eq(j, vec![1.5 - x, 1.2 - y]),
            eq(DMatrix::identity(3, 3), q.iter().map(|v| -v).collect()),
        ];
        let qd = warm.solve(&levels, &-&b, &b).unwrap().clone();
        warm_it += warm.iterations();
        let mut cold = Hqp::new(3);
        let reference = cold.solve(&levels, &-&b, &b).unwrap().clone();
        cold_it += cold.iterations();
        assert!(
            (&qd - &reference).amax() < 1e-12,
            "step {step}: {qd} vs {reference}"
        );
        for i in 0..3 {
            q[i] += dt * qd[i];
        }
    }
    let (x, y, _) = point(&q, 3);
    eprintln!("q {q:?} tip ({x}, {y})");
    assert!((x - 1.5).hypot(y - 1.2) < 1e-6, "the tip converges");
    assert!(q[2] > -0.9 - 1e-9);
    eprintln!("sequence: {warm_it} warm vs {cold_it} cold face solves");
    assert!(warm_it < cold_it);
}

#[test]
fn errors_are_reported_not_panics() {
    let mut hqp = Hqp::new(3);
    let lower = DVector::from_vec(vec![-1.0, 0.5, -1.0]);
    let upper = DVector::from_vec(vec![1.0, 0.4, 1.0]);
    assert_eq!(
        hqp.solve(&arm_levels(1.0), &lower, &upper),
        Err(HqpError::InfeasibleBounds {
            index: 1,
            lower: 0.5,
            upper: 0.4
        })
    );
    let b = DVector::from_element(3, 0.5);
    let short = DVector::from_element(2, 0.5);
    assert!(matches!(
        hqp.solve(&arm_levels(1.0), &-&short, &short),
        Err(HqpError::Dimension { level: 0, .. })
    ));
    let mut nan = arm_levels(1.0);
    nan[1].eq_target[0] = f64::NAN;
    assert!(matches!(
        hqp.solve(&nan, &-&b, &b),
        Err(HqpError::NonFinite { level: 2, .. })
    ));
    let inverted = HqpLevel::inequality(
        DMatrix::identity(1, 3),
        DVector::from_element(1, 1.0),
        DVector::from_element(1, 0.0),
    );
    assert!(matches!(
        hqp.solve(&[inverted], &-&b, &b),
        Err(HqpError::InvertedInequality {
            level: 1,
            row: 0,
            ..
        })
    ));
    // The bounded 3R problem needs three iterations at level 1 from a cold start.
    let mut capped = Hqp::new(3).with_max_iterations(1);
    assert_eq!(
        capped.solve(&arm_levels(1.0), &-&b, &b),
        Err(HqpError::IterationLimit {
            level: 1,
            iterations: 1
        })
    );
    // The solver is still usable after an error.
    let x = hqp.solve(&arm_levels(1.0), &-&b, &b).unwrap();
    assert!(close(x, &[-0.0124518822, 0.5, -0.5], 1e-9));
}
