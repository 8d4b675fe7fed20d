//! Vector fields on a chart of `R^n`, their Lie brackets of any depth, and the rank test.

use super::hall::{HallBasis, Word};
use super::jet::Jet;
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector};

/// A vector field `g: R^n → R^n`, evaluated on jets so that its brackets are exact.
pub trait VectorField {
    /// Its name, for reports.
    fn name(&self) -> &str;
    /// The dimension `n` of the state.
    fn dim(&self) -> usize;
    /// `g(x)`, `x` of length `n`.
    fn eval(&self, x: &[Jet]) -> Result<Vec<Jet>>;
}

/// A formula on jets.
type Formula = Box<dyn Fn(&[Jet]) -> Vec<Jet> + Send + Sync>;

/// Values at real points.
type Values<'a> = Box<dyn Fn(&[f64]) -> Result<Vec<f64>> + 'a>;

/// A field given by a formula on jets (the built-in fields: exact derivatives of any
/// order).
pub struct Analytic {
    name: String,
    dim: usize,
    f: Formula,
}

impl Analytic {
    /// The field `f` on `R^dim`.
    pub fn new(
        name: &str,
        dim: usize,
        f: impl Fn(&[Jet]) -> Vec<Jet> + Send + Sync + 'static,
    ) -> Analytic {
        Analytic {
            name: name.to_string(),
            dim,
            f: Box::new(f),
        }
    }
}

impl VectorField for Analytic {
    fn name(&self) -> &str {
        &self.name
    }
    fn dim(&self) -> usize {
        self.dim
    }
    fn eval(&self, x: &[Jet]) -> Result<Vec<Jet>> {
        let v = (self.f)(x);
        if v.len() != self.dim || v.iter().any(|j| !j.value().is_finite()) {
            return Err(Error::Invalid(format!(
                "field `{}` gave {} components for a state of {}, or one not finite",
                self.name,
                v.len(),
                self.dim
            )));
        }
        Ok(v)
    }
}

/// A field known by its values at real points only (a script's closure): its Jacobian by
/// central differences, each coordinate's step `∛ε · max(1, |x_j|)` (the step that
/// balances truncation and rounding). Good for brackets one deep: nested differences
/// lose digits at every level.
pub struct Sampled<'a> {
    name: String,
    dim: usize,
    f: Values<'a>,
}

impl<'a> Sampled<'a> {
    /// The field `f` on `R^dim`.
    pub fn new(name: &str, dim: usize, f: impl Fn(&[f64]) -> Result<Vec<f64>> + 'a) -> Sampled<'a> {
        Sampled {
            name: name.to_string(),
            dim,
            f: Box::new(f),
        }
    }

    fn value(&self, x: &[f64]) -> Result<Vec<f64>> {
        let v = (self.f)(x)?;
        if v.len() != self.dim || v.iter().any(|c| !c.is_finite()) {
            return Err(Error::Invalid(format!(
                "field `{}` gave {} components (of a state of {}), or one not finite",
                self.name,
                v.len(),
                self.dim
            )));
        }
        Ok(v)
    }
}

impl VectorField for Sampled<'_> {
    fn name(&self) -> &str {
        &self.name
    }
    fn dim(&self) -> usize {
        self.dim
    }
    fn eval(&self, x: &[Jet]) -> Result<Vec<Jet>> {
        let order = x.iter().map(Jet::order).max().unwrap_or(0);
        let a: Vec<f64> = x.iter().map(Jet::value).collect();
        let g = self.value(&a)?;
        if order == 0 {
            return Ok(g.into_iter().map(Jet::constant).collect());
        }
        if order > 1 {
            return Err(Error::Invalid(format!(
                "field `{}` is known only by its values: its brackets can be one deep (give the field a formula for deeper ones)",
                self.name
            )));
        }
        // g(a + ε d) = g(a) + ε Dg(a) d.
        let d: Vec<f64> = x.iter().map(|j| j.coefficient(1)).collect();
        let mut out: Vec<Jet> = g.iter().map(|&v| Jet::constant(v).widened(1)).collect();
        let step = f64::EPSILON.cbrt();
        let mut xp = a.clone();
        for (j, &dj) in d.iter().enumerate() {
            if dj == 0.0 {
                continue;
            }
            let h = step * a[j].abs().max(1.0);
            xp[j] = a[j] + h;
            let gp = self.value(&xp)?;
            xp[j] = a[j] - h;
            let gm = self.value(&xp)?;
            xp[j] = a[j];
            for (o, (p, m)) in out.iter_mut().zip(gp.iter().zip(&gm)) {
                *o = o.plus_eps(0, &Jet::constant((p - m) / (2.0 * h) * dj));
            }
        }
        Ok(out)
    }
}

/// The value at `x` of basis element `word` of the fields `fields` (generator `i` is
/// `fields[i]`), and how many field evaluations it took.
pub fn bracket(
    fields: &[&dyn VectorField],
    basis: &HallBasis,
    word: usize,
    x: &[f64],
) -> Result<(DVector<f64>, usize)> {
    let n = check(fields, basis, x.len())?;
    if x.iter().any(|v| !v.is_finite()) {
        return Err(Error::Invalid(format!(
            "a bracket at a state not finite: {x:?}"
        )));
    }
    let xj: Vec<Jet> = x.iter().map(|&v| Jet::constant(v)).collect();
    let mut count = 0;
    let v = eval_word(fields, basis, word, &xj, 0, &mut count)?;
    Ok((DVector::from_iterator(n, v.iter().map(Jet::value)), count))
}

/// Field evaluations a bracket takes: 1 for a generator, `2 (N(L) + N(R))` for `[L, R]`.
pub fn evaluations(basis: &HallBasis, word: usize) -> usize {
    match basis.word(word) {
        Word::Gen(_) => 1,
        Word::Br(l, r) => 2 * (evaluations(basis, l) + evaluations(basis, r)),
    }
}

fn check(fields: &[&dyn VectorField], basis: &HallBasis, n: usize) -> Result<usize> {
    if fields.len() != basis.m {
        return Err(Error::Invalid(format!(
            "{} fields for a Hall basis of {} generators",
            fields.len(),
            basis.m
        )));
    }
    if let Some(f) = fields.iter().find(|f| f.dim() != n) {
        return Err(Error::Invalid(format!(
            "field `{}` is on R^{}, the state has {n} coordinates",
            f.name(),
            f.dim()
        )));
    }
    Ok(n)
}

/// `[L, R](x) = DR(x) L(x) − DL(x) R(x)`: each directional derivative by evaluating the
/// field at `x + ε_level · direction` and keeping the `ε_level` coefficient. The result
/// has only the infinitesimals below `level` (those of `x`).
fn eval_word(
    fields: &[&dyn VectorField],
    basis: &HallBasis,
    word: usize,
    x: &[Jet],
    level: usize,
    count: &mut usize,
) -> Result<Vec<Jet>> {
    match basis.word(word) {
        Word::Gen(i) => {
            *count += 1;
            fields[i].eval(x)
        }
        Word::Br(l, r) => {
            let fl = eval_word(fields, basis, l, x, level, count)?;
            let fr = eval_word(fields, basis, r, x, level, count)?;
            let along = |d: &[Jet]| -> Vec<Jet> {
                x.iter()
                    .zip(d)
                    .map(|(xi, di)| xi.plus_eps(level, di))
                    .collect()
            };
            let dr = eval_word(fields, basis, r, &along(&fl), level + 1, count)?;
            let dl = eval_word(fields, basis, l, &along(&fr), level + 1, count)?;
            Ok(dr
                .iter()
                .zip(&dl)
                .map(|(a, b)| a.eps_part(level) - b.eps_part(level))
                .collect())
        }
    }
}

/// What the rank test found.
#[derive(Debug, Clone, PartialEq)]
pub struct Rank {
    /// The rank.
    pub rank: usize,
    /// The singular values, largest first.
    pub singular: Vec<f64>,
    /// The tolerance under which a singular value counts as zero:
    /// `max(n, p) · σ_max · 1e-10`.
    pub tolerance: f64,
}

/// The rank of the vectors `columns` (each of the state's dimension), by SVD.
pub fn rank(columns: &[DVector<f64>]) -> Rank {
    let n = columns.first().map_or(0, |c| c.len());
    // An SVD of what is not finite may not end.
    if n == 0 || columns.iter().any(|c| c.iter().any(|v| !v.is_finite())) {
        return Rank {
            rank: 0,
            singular: Vec::new(),
            tolerance: 0.0,
        };
    }
    let m = DMatrix::from_columns(columns);
    let mut singular: Vec<f64> = m.singular_values().iter().copied().collect();
    singular.sort_by(|a, b| b.total_cmp(a));
    let top = singular.first().copied().unwrap_or(0.0);
    let tolerance = n.max(columns.len()) as f64 * top * 1e-10;
    Rank {
        rank: singular.iter().filter(|&&s| s > tolerance).count(),
        singular,
        tolerance,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(v: f64) -> Jet {
        Jet::constant(v)
    }

    /// The free nilpotent system of step 3 on R^5: its brackets have closed forms, and
    /// three deep (where nested differences return 8.7e3 instead of 0) they vanish.
    #[test]
    fn brackets_of_the_step_3_system_match_their_closed_forms() {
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
        let basis = HallBasis::new(2, 4).unwrap();
        let p = [0.3, -0.7, 0.1, 0.2, 0.5];
        let (b3, n3) = bracket(&fields, &basis, 2, &p).unwrap();
        assert_eq!(b3.as_slice(), [0.0, 0.0, 1.0, 0.3, -0.7]);
        assert_eq!(n3, 4);
        let (b4, _) = bracket(&fields, &basis, 3, &p).unwrap();
        assert_eq!(b4.as_slice(), [0.0, 0.0, 0.0, 1.0, 0.0]);
        let (b5, n5) = bracket(&fields, &basis, 4, &p).unwrap();
        assert_eq!(b5.as_slice(), [0.0, 0.0, 0.0, 0.0, 1.0]);
        assert_eq!(n5, 10);
        assert_eq!(evaluations(&basis, 4), 10);
        for w in 5..8 {
            let (b, n) = bracket(&fields, &basis, w, &p).unwrap();
            assert!(b.norm() < 1e-14, "{}: {b}", basis.text(w));
            assert_eq!(n, evaluations(&basis, w));
        }
    }

    /// The unicycle: `[g1,g2] = (sin θ, −cos θ, 0)`, `[g1,[g1,g2]] = 0`,
    /// `[g2,[g1,g2]] = g1`, and the three span at every point; a closure's one-deep
    /// bracket by differences agrees to 1e-9.
    #[test]
    fn the_unicycle_s_brackets_and_rank() {
        let g1 = Analytic::new("drive", 3, |x| vec![x[2].cos(), x[2].sin(), c(0.0)]);
        let g2 = Analytic::new("turn", 3, |_| vec![c(0.0), c(0.0), c(1.0)]);
        let fields: [&dyn VectorField; 2] = [&g1, &g2];
        let basis = HallBasis::new(2, 3).unwrap();
        let p = [1.0, 2.0, std::f64::consts::FRAC_PI_3];
        let (b3, _) = bracket(&fields, &basis, 2, &p).unwrap();
        assert!((b3[0] - 0.866_025_403_8).abs() < 1e-10 && (b3[1] + 0.5).abs() < 1e-15);
        let (b4, _) = bracket(&fields, &basis, 3, &p).unwrap();
        assert!(b4.norm() < 1e-15);
        let (b5, _) = bracket(&fields, &basis, 4, &p).unwrap();
        let (g, _) = bracket(&fields, &basis, 0, &p).unwrap();
        assert!((b5 - g).norm() < 1e-15);
        let cols: Vec<DVector<f64>> = (0..3)
            .map(|w| bracket(&fields, &basis, w, &p).unwrap().0)
            .collect();
        assert_eq!(rank(&cols).rank, 3);
        assert_eq!(rank(&cols[..2]).rank, 2);
        let s1 = Sampled::new("drive", 3, |x: &[f64]| {
            Ok(vec![x[2].cos(), x[2].sin(), 0.0])
        });
        let s2 = Sampled::new("turn", 3, |_: &[f64]| Ok(vec![0.0, 0.0, 1.0]));
        let sampled: [&dyn VectorField; 2] = [&s1, &s2];
        let (fd, _) = bracket(&sampled, &basis, 2, &p).unwrap();
        assert!((&fd - &b3).norm() < 1e-9, "{fd}");
        let deep = bracket(&sampled, &basis, 3, &p).unwrap_err().to_string();
        assert!(deep.contains("one deep"), "{deep}");
    }
}
