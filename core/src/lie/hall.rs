//! The P. Hall basis of the free Lie algebra on `m` generators, to a given order, and its
//! structure constants: every bracket of two basis elements written in the basis (the
//! free nilpotent Lie algebra of that step).

use crate::{Error, Result};
use nalgebra::DMatrix;

/// A basis element: a generator, or the bracket of two earlier elements (by position).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Word {
    /// Generator `X_{i+1}`.
    Gen(usize),
    /// `[B_l, B_r]`.
    Br(usize, usize),
}

/// The most elements a basis may have.
pub const MAX_ELEMENTS: usize = 200_000;

/// The highest order a basis may have.
pub const MAX_ORDER: usize = 16;

/// The most coefficients the polynomials of a [`LieAlgebra`] may take (Σ witt(m, k) m^k),
/// and the most elements it may have: its table and its steering grow as their square.
pub const MAX_ALGEBRA: (f64, usize) = (4.0e6, 400);

/// The P. Hall basis: elements by degree, within a degree in the lexicographic order of
/// their factors' positions.
#[derive(Debug, Clone, PartialEq)]
pub struct HallBasis {
    /// Generators.
    pub m: usize,
    /// Highest degree.
    pub order: usize,
    words: Vec<Word>,
    degrees: Vec<usize>,
}

impl HallBasis {
    /// The basis to degree `order` on `m` generators: `X_1 … X_m`, then for each degree
    /// `k` the brackets `[B_i, B_j]` with `deg B_i + deg B_j = k`, `i < j`, and `B_j` a
    /// generator or `[B_l, B_r]` with `l ≤ i`, in the order of `(i, j)`.
    pub fn new(m: usize, order: usize) -> Result<HallBasis> {
        if m == 0 || order == 0 || order > MAX_ORDER {
            return Err(Error::Invalid(format!(
                "a Hall basis needs at least one generator and an order from 1 to {MAX_ORDER} (got {m} generators, order {order})"
            )));
        }
        let mut expected = 0.0;
        for k in 1..=order {
            expected += witt_f64(m, k);
            if expected > MAX_ELEMENTS as f64 {
                break;
            }
        }
        if expected > MAX_ELEMENTS as f64 {
            return Err(Error::Invalid(format!(
                "a Hall basis of {m} generators to order {order} has {expected:.0} elements, more than {MAX_ELEMENTS}"
            )));
        }
        let mut words: Vec<Word> = (0..m).map(Word::Gen).collect();
        let mut degrees = vec![1; m];
        // Where each degree starts in the list.
        let mut start = vec![0, 0, m];
        for k in 2..=order {
            let mut pairs = Vec::new();
            for d in 1..k {
                let (ri, rj) = ((start[d], start[d + 1]), (start[k - d], start[k - d + 1]));
                for i in ri.0..ri.1 {
                    let from = rj.0.max(i + 1);
                    for (j, w) in words.iter().enumerate().take(rj.1).skip(from) {
                        let ok = match *w {
                            Word::Gen(_) => true,
                            Word::Br(l, _) => l <= i,
                        };
                        if ok {
                            pairs.push((i, j));
                        }
                    }
                }
            }
            pairs.sort_unstable();
            for (i, j) in pairs {
                words.push(Word::Br(i, j));
                degrees.push(k);
            }
            start.push(words.len());
        }
        Ok(HallBasis {
            m,
            order,
            words,
            degrees,
        })
    }

    /// How many elements.
    pub fn len(&self) -> usize {
        self.words.len()
    }

    /// Whether it has none (never: at least one generator).
    pub fn is_empty(&self) -> bool {
        self.words.is_empty()
    }

    /// Element `i`.
    pub fn word(&self, i: usize) -> Word {
        self.words[i]
    }

    /// Its degree.
    pub fn degree(&self, i: usize) -> usize {
        self.degrees[i]
    }

    /// How many elements of degree `k`.
    pub fn count(&self, k: usize) -> usize {
        self.degrees.iter().filter(|&&d| d == k).count()
    }

    /// Element `i` written as brackets: `X1`, `[X1,[X1,X2]]`.
    pub fn text(&self, i: usize) -> String {
        match self.words[i] {
            Word::Gen(g) => format!("X{}", g + 1),
            Word::Br(l, r) => format!("[{},{}]", self.text(l), self.text(r)),
        }
    }

    /// Its leaves, left to right (its foliage).
    pub fn foliage(&self, i: usize) -> Vec<usize> {
        match self.words[i] {
            Word::Gen(g) => vec![g],
            Word::Br(l, r) => {
                let mut f = self.foliage(l);
                f.extend(self.foliage(r));
                f
            }
        }
    }

    /// The most nested brackets on a path from the root to a leaf.
    pub fn depth(&self, i: usize) -> usize {
        match self.words[i] {
            Word::Gen(_) => 0,
            Word::Br(l, r) => 1 + self.depth(l).max(self.depth(r)),
        }
    }
}

/// Witt's formula: the dimension of the degree-`k` part of the free Lie algebra on `m`
/// generators, `(1/k) Σ_{d|k} μ(d) m^{k/d}` (saturating where it does not fit).
pub fn witt(m: usize, k: usize) -> usize {
    let mut sum: i128 = 0;
    for d in (1..=k).filter(|d| k.is_multiple_of(*d)) {
        let Some(p) = (m as i128).checked_pow((k / d) as u32) else {
            return usize::MAX;
        };
        sum += mobius(d) as i128 * p;
    }
    usize::try_from(sum / k as i128).unwrap_or(usize::MAX)
}

/// [`witt`] as a float, for bounds.
fn witt_f64(m: usize, k: usize) -> f64 {
    let w = witt(m, k);
    if w == usize::MAX {
        f64::INFINITY
    } else {
        w as f64
    }
}

fn mobius(n: usize) -> i32 {
    let (mut n, mut out, mut p) = (n, 1, 2);
    while p * p <= n {
        if n % p == 0 {
            n /= p;
            if n % p == 0 {
                return 0;
            }
            out = -out;
        }
        p += 1;
    }
    if n > 1 {
        out = -out;
    }
    out
}

/// The free nilpotent Lie algebra of a basis's order: the bracket of two elements in the
/// basis, `[B_a, B_b] = Σ_c C[a][b][c] B_c` (zero past the order).
#[derive(Debug, Clone)]
pub struct LieAlgebra {
    /// The basis.
    pub basis: HallBasis,
    // For a < b with deg a + deg b ≤ order: the nonzero coordinates of [B_a, B_b].
    table: Vec<Vec<Vec<(usize, f64)>>>,
}

impl LieAlgebra {
    /// The structure constants of `basis`, from the elements' polynomials in the free
    /// associative algebra (`[A, B] = AB − BA`), each bracket written back in the basis
    /// of its degree.
    pub fn new(basis: HallBasis) -> Result<LieAlgebra> {
        let (m, order, n) = (basis.m, basis.order, basis.len());
        let coefficients: f64 = (1..=order)
            .map(|k| witt_f64(m, k) * (m as f64).powi(k as i32))
            .sum();
        if n > MAX_ALGEBRA.1 || coefficients > MAX_ALGEBRA.0 {
            return Err(Error::Invalid(format!(
                "the Lie algebra of {m} generators to order {order} has {n} elements (at most {}): take a lower order",
                MAX_ALGEBRA.1
            )));
        }
        let mut polys: Vec<Vec<f64>> = Vec::with_capacity(n);
        for i in 0..n {
            let p = match basis.word(i) {
                Word::Gen(g) => {
                    let mut p = vec![0.0; m];
                    p[g] = 1.0;
                    p
                }
                Word::Br(l, r) => {
                    commutator(&polys[l], basis.degree(l), &polys[r], basis.degree(r), m)
                }
            };
            polys.push(p);
        }
        // Per degree: the elements' polynomials, and a solver for coordinates.
        let mut solvers = Vec::new();
        for k in 1..=order {
            let members: Vec<usize> = (0..n).filter(|&i| basis.degree(i) == k).collect();
            let rows = m.pow(k as u32);
            let a = DMatrix::from_fn(rows, members.len(), |w, c| polys[members[c]][w]);
            let svd = a.clone().svd(true, true);
            solvers.push((members, svd));
        }
        let mut table = vec![Vec::new(); n];
        for a in 0..n {
            table[a] = vec![Vec::new(); n];
            for b in a + 1..n {
                let k = basis.degree(a) + basis.degree(b);
                if k > order {
                    continue;
                }
                let p = commutator(&polys[a], basis.degree(a), &polys[b], basis.degree(b), m);
                let (members, svd) = &solvers[k - 1];
                let rhs = nalgebra::DVector::from_vec(p);
                let c = svd
                    .solve(&rhs, 1e-12)
                    .map_err(|e| Error::Invalid(format!("Hall basis coordinates: {e}")))?;
                // The constants of a Hall basis are integers: snapped, then the zeros left out.
                let mut entries = Vec::new();
                for (&i, &v) in members.iter().zip(c.iter()) {
                    let r = v.round();
                    if (v - r).abs() > 1e-9 {
                        return Err(Error::Invalid(format!(
                            "Hall basis coordinates of [{}, {}]: {v} is not an integer",
                            basis.text(a),
                            basis.text(b)
                        )));
                    }
                    if r != 0.0 {
                        entries.push((i, r));
                    }
                }
                table[a][b] = entries;
            }
        }
        Ok(LieAlgebra { basis, table })
    }

    /// `[B_a, B_b]` in the basis (empty past the order).
    pub fn bracket(&self, a: usize, b: usize) -> Vec<(usize, f64)> {
        match a.cmp(&b) {
            std::cmp::Ordering::Less => self.table[a][b].clone(),
            std::cmp::Ordering::Greater => self.table[b][a].iter().map(|&(i, v)| (i, -v)).collect(),
            std::cmp::Ordering::Equal => Vec::new(),
        }
    }

    /// `ad_{B_a} y = [B_a, y]` for `y` in coordinates, added into `out`.
    pub fn ad(&self, a: usize, y: &[f64], out: &mut [f64]) {
        for (b, &yb) in y.iter().enumerate() {
            if yb == 0.0 || a == b {
                continue;
            }
            let (lo, hi, sign) = if a < b { (a, b, 1.0) } else { (b, a, -1.0) };
            for &(c, v) in &self.table[lo][hi] {
                out[c] += sign * v * yb;
            }
        }
    }

    /// Whether `ad_{B_a}` is zero in the truncated algebra (every bracket with `B_a` is
    /// past the order or vanishes): then `Ad_{e^{t B_a}}` is the identity.
    pub fn central(&self, a: usize) -> bool {
        (0..self.basis.len()).all(|b| {
            let (lo, hi) = if a < b { (a, b) } else { (b, a) };
            a == b
                || self
                    .table
                    .get(lo)
                    .and_then(|r| r.get(hi))
                    .is_none_or(|v| v.is_empty())
        })
    }

    /// `Ad_{e^{t B_a}} y = Σ_j tʲ/j! ad_{B_a}ʲ y`, truncated at the order.
    pub fn exp_ad(&self, a: usize, t: f64, y: &[f64]) -> Vec<f64> {
        let mut out = y.to_vec();
        let mut term = y.to_vec();
        let steps = self.basis.order / self.basis.degree(a);
        for j in 1..=steps {
            let mut next = vec![0.0; y.len()];
            self.ad(a, &term, &mut next);
            let f = t / j as f64;
            for v in next.iter_mut() {
                *v *= f;
            }
            if next.iter().all(|&v| v == 0.0) {
                break;
            }
            for (o, v) in out.iter_mut().zip(&next) {
                *o += v;
            }
            term = next;
        }
        out
    }
}

/// `PQ − QP` of homogeneous polynomials of degrees `dp`, `dq` (dense over words in base `m`).
fn commutator(p: &[f64], dp: usize, q: &[f64], dq: usize, m: usize) -> Vec<f64> {
    let (np, nq) = (m.pow(dp as u32), m.pow(dq as u32));
    let mut out = vec![0.0; np * nq];
    for (i, &a) in p.iter().enumerate().filter(|(_, a)| **a != 0.0) {
        for (j, &b) in q.iter().enumerate().filter(|(_, b)| **b != 0.0) {
            out[i * nq + j] += a * b;
            out[j * np + i] -= a * b;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_basis_is_hall_s_with_witt_s_counts() {
        let b = HallBasis::new(2, 4).unwrap();
        let texts: Vec<String> = (0..b.len()).map(|i| b.text(i)).collect();
        assert_eq!(
            texts,
            [
                "X1",
                "X2",
                "[X1,X2]",
                "[X1,[X1,X2]]",
                "[X2,[X1,X2]]",
                "[X1,[X1,[X1,X2]]]",
                "[X2,[X1,[X1,X2]]]",
                "[X2,[X2,[X1,X2]]]"
            ]
        );
        let b = HallBasis::new(3, 2).unwrap();
        let texts: Vec<String> = (0..b.len()).map(|i| b.text(i)).collect();
        assert_eq!(texts, ["X1", "X2", "X3", "[X1,X2]", "[X1,X3]", "[X2,X3]"]);
        let b = HallBasis::new(2, 6).unwrap();
        assert_eq!(
            (1..=6).map(|k| b.count(k)).collect::<Vec<_>>(),
            [2, 1, 2, 3, 6, 9]
        );
        let b = HallBasis::new(3, 4).unwrap();
        assert_eq!(
            (1..=4).map(|k| b.count(k)).collect::<Vec<_>>(),
            [3, 3, 8, 18]
        );
        for (m, k) in [(2, 6), (3, 4), (4, 6)] {
            let b = HallBasis::new(m, k).unwrap();
            for d in 1..=k {
                assert_eq!(b.count(d), witt(m, d), "m {m} degree {d}");
            }
        }
        assert_eq!(witt(4, 6), 670);
        assert!(HallBasis::new(0, 3).is_err());
        assert!(HallBasis::new(20, 8).is_err());
        assert!(HallBasis::new(1, 1000).is_err());
        assert_eq!(witt(70_000, 200), usize::MAX);
        // Too big to steer with: refused, not a memory exhausted.
        assert!(LieAlgebra::new(HallBasis::new(4, 8).unwrap()).is_err());
    }

    /// The structure constants against brackets worked by hand: a bracket of basis
    /// elements that is one, its opposite, one written back through the Jacobi identity
    /// (`[X1,[X2,[X1,X2]]] = [X2,[X1,[X1,X2]]]`), and `Ad` as its series.
    #[test]
    fn brackets_are_written_back_in_the_basis() {
        let lie = LieAlgebra::new(HallBasis::new(2, 4).unwrap()).unwrap();
        // [X1, X2] = B3, [X1, B3] = B4, [X2, B3] = B5, [B3, X1] = −B4.
        assert_eq!(lie.bracket(0, 1), [(2, 1.0)]);
        assert_eq!(lie.bracket(0, 2), [(3, 1.0)]);
        assert_eq!(lie.bracket(1, 2), [(4, 1.0)]);
        assert_eq!(lie.bracket(2, 0), [(3, -1.0)]);
        // [X1, [X2,[X1,X2]]] is not a basis element: by Jacobi it is [X2,[X1,[X1,X2]]].
        assert_eq!(lie.bracket(0, 4), [(6, 1.0)]);
        // Past the order: nothing.
        assert!(lie.bracket(2, 3).is_empty());
        // Ad_{e^{-h X1}} X2 = X2 − h [X1,X2] + h²/2 [X1,[X1,X2]] − h³/6 [X1,[X1,[X1,X2]]].
        let h = 0.3;
        let mut e2 = vec![0.0; lie.basis.len()];
        e2[1] = 1.0;
        let y = lie.exp_ad(0, -h, &e2);
        let want = [0.0, 1.0, -h, h * h / 2.0, 0.0, -h * h * h / 6.0, 0.0, 0.0];
        for (a, b) in y.iter().zip(want) {
            assert!((a - b).abs() < 1e-15, "{y:?}");
        }
    }
}
