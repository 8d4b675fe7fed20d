//! Randomised stress tests of the hierarchical QP.

use super::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn degenerate_problem(rng: &mut ChaCha8Rng) -> (usize, Vec<HqpLevel>, DVector<f64>, DVector<f64>) {
    let n = rng.random_range(2..=14usize);
    let k = rng.random_range(1..=5usize);
    let mut pool: Vec<Vec<f64>> = Vec::new();
    let row = |rng: &mut ChaCha8Rng, pool: &mut Vec<Vec<f64>>| -> Vec<f64> {
        let r: Vec<f64> = match rng.random_range(0..8) {
            0 if !pool.is_empty() => pool[rng.random_range(0..pool.len())].clone(),
            1 => (0..n)
                .map(|c| {
                    if c == rng.random_range(0..n) {
                        1.0
                    } else {
                        0.0
                    }
                })
                .collect(),
            2 => vec![0.0; n],
            3 => {
                let s = [1e-3, 1e3][rng.random_range(0..2)];
                (0..n).map(|_| s * rng.random_range(-1.0..1.0)).collect()
            }
            4 if !pool.is_empty() => {
                let a = pool[rng.random_range(0..pool.len())].clone();
                let b = pool[rng.random_range(0..pool.len())].clone();
                a.iter().zip(&b).map(|(x, y)| x - 2.0 * y).collect()
            }
            _ => (0..n).map(|_| rng.random_range(-1.0..1.0)).collect(),
        };
        pool.push(r.clone());
        r
    };
    let mut levels = Vec::new();
    for _ in 0..k {
        let me = rng.random_range(0..=n);
        let mi = rng.random_range(0..=n);
        let mut ej = DMatrix::zeros(me, n);
        for r in 0..me {
            let v = row(rng, &mut pool);
            for c in 0..n {
                ej[(r, c)] = v[c];
            }
        }
        let mut cj = DMatrix::zeros(mi, n);
        for r in 0..mi {
            let v = row(rng, &mut pool);
            for c in 0..n {
                cj[(r, c)] = v[c];
            }
        }
        let mut l = DVector::zeros(mi);
        let mut u = DVector::zeros(mi);
        for r in 0..mi {
            let c = rng.random_range(-2.0..2.0);
            let w = [0.0, 1e-12, 0.1, 1.0][rng.random_range(0..4)];
            l[r] = c - w;
            u[r] = c + w;
            match rng.random_range(0..5) {
                0 => l[r] = f64::NEG_INFINITY,
                1 => u[r] = f64::INFINITY,
                _ => {}
            }
        }
        levels.push(HqpLevel {
            eq_jacobian: ej,
            eq_target: DVector::from_fn(me, |_, _| rng.random_range(-2.0..2.0)),
            ineq_jacobian: cj,
            ineq_lower: l,
            ineq_upper: u,
        });
    }
    let mut lower = DVector::zeros(n);
    let mut upper = DVector::zeros(n);
    for i in 0..n {
        lower[i] = rng.random_range(-1.0..0.5);
        upper[i] = lower[i] + [0.0, 1e-12, 0.01, 1.0, 3.0][rng.random_range(0..5)];
        if rng.random_range(0..6) == 0 {
            lower[i] = f64::NEG_INFINITY;
        }
        if rng.random_range(0..6) == 0 {
            upper[i] = f64::INFINITY;
        }
    }
    (n, levels, lower, upper)
}

/// Degenerate problems (repeated and dependent rows, rows equal to bounds, zero rows,
/// rows scaled by 1e±3, fixed variables, zero-width inequalities, up to 14 variables
/// and 5 levels): every solve converges, keeps the bounds, repeats bitwise, and a warm
/// solver agrees with a cold one (objectives to 1e-6 where the point is ill-determined).
/// (Run with 600 000 problems over three more seeds during development: no failure.)
#[test]
fn degenerate_problems_converge() {
    let (seed, count) = (42, 5000);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut warm: Vec<Hqp> = (0..=14).map(Hqp::new).collect();
    let (mut max_it, mut worst, mut differ, mut worst_f) = (0, 0.0f64, 0, 0.0f64);
    for problem in 0..count {
        let (n, levels, lower, upper) = degenerate_problem(&mut rng);
        let mut cold = Hqp::new(n);
        let x = match cold.solve(&levels, &lower, &upper) {
            Ok(x) => x.clone(),
            Err(e) => panic!("problem {problem}: {e}"),
        };
        max_it = max_it.max(cold.iterations());
        assert!(
            (0..n).all(|i| x[i] >= lower[i] - 1e-9 && x[i] <= upper[i] + 1e-9),
            "problem {problem} bounds"
        );
        let a = warm[n].solve(&levels, &lower, &upper).unwrap().clone();
        let b = warm[n].solve(&levels, &lower, &upper).unwrap().clone();
        assert_eq!(a, b, "problem {problem} repeat");
        let d = (&a - &x).amax() / (1.0 + x.amax());
        worst = worst.max(d);
        if d > 1e-6 {
            differ += 1;
            // Lexicographic objectives: the first level whose value differs.
            for l in &levels {
                let f = |v: &DVector<f64>| {
                    (&l.eq_jacobian * v - &l.eq_target).norm_squared()
                        + (0..l.ineq_lower.len())
                            .map(|i| {
                                let c = (l.ineq_jacobian.row(i) * v)[0];
                                (c - l.ineq_upper[i])
                                    .max(l.ineq_lower[i] - c)
                                    .max(0.0)
                                    .powi(2)
                            })
                            .sum::<f64>()
                };
                let (fa, fx) = (f(&a), f(&x));
                let rel = (fa - fx).abs() / (1.0 + fx);
                if rel > 1e-9 {
                    worst_f = worst_f.max(rel);
                    break;
                }
            }
        }
    }
    eprintln!(
        "{count} degenerate problems: at most {max_it} face solves, worst warm/cold \
         {worst:.2e}, {differ} differ by > 1e-6, worst objective difference {worst_f:.1e}"
    );
    assert!(differ * 1000 <= count && worst_f < 1e-6);
}
