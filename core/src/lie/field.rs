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
    /// `g(x)` at a real point (the same as `eval` on plain numbers; a field may do it
    /// faster).
    fn value(&self, x: &[f64]) -> Result<Vec<f64>> {
        let xj: Vec<Jet> = x.iter().map(|&v| Jet::constant(v)).collect();
        Ok(self.eval(&xj)?.iter().map(Jet::value).collect())
    }
    /// The family closed under brackets this field is a member of, if any: brackets of
    /// members of one family are computed in its Lie algebra, in closed form, and
    /// evaluated once (the rolls of a ball form so(3) ⊕ so(3)).
    fn family(&self) -> Option<&dyn Family> {
        None
    }
    /// Its flow from `x` for time `t`, when known in closed form (`None`: integrate).
    fn flow(&self, x: &[f64], t: f64) -> Option<Result<Vec<f64>>> {
        let _ = (x, t);
        None
    }
}

/// The coordinate field `∂/∂x_i` on `R^n`: constant, its flow a translation.
#[derive(Debug, Clone, PartialEq)]
pub struct Coordinate {
    name: String,
    n: usize,
    i: usize,
}

impl Coordinate {
    /// `∂/∂x_i` on `R^n` (`i < n`).
    pub fn new(name: &str, n: usize, i: usize) -> Result<Coordinate> {
        if i >= n {
            return Err(Error::Invalid(format!(
                "field `{name}`: coordinate {i} of R^{n}"
            )));
        }
        Ok(Coordinate {
            name: name.to_string(),
            n,
            i,
        })
    }
}

impl VectorField for Coordinate {
    fn name(&self) -> &str {
        &self.name
    }
    fn dim(&self) -> usize {
        self.n
    }
    fn eval(&self, x: &[Jet]) -> Result<Vec<Jet>> {
        if x.len() != self.n {
            return Err(Error::Invalid(format!(
                "field `{}` on R^{} at a state of {}",
                self.name,
                self.n,
                x.len()
            )));
        }
        let mut v = vec![Jet::constant(0.0); self.n];
        v[self.i] = Jet::constant(1.0);
        Ok(v)
    }
    fn value(&self, x: &[f64]) -> Result<Vec<f64>> {
        let mut v = vec![0.0; self.n];
        if x.len() != self.n {
            return Err(Error::Invalid(format!(
                "field `{}` on R^{} at a state of {}",
                self.name,
                self.n,
                x.len()
            )));
        }
        v[self.i] = 1.0;
        Ok(v)
    }
    fn flow(&self, x: &[f64], t: f64) -> Option<Result<Vec<f64>>> {
        let mut y = x.to_vec();
        if let Some(c) = y.get_mut(self.i) {
            *c += t;
        }
        Some(Ok(y))
    }
}

/// A finite-dimensional family of fields closed under brackets: each member has
/// coordinates in the family's Lie algebra, the bracket of two members is the member of
/// the algebra's bracket of their coordinates.
pub trait Family {
    /// Members of the same family share it.
    fn id(&self) -> usize;
    /// This member's coordinates.
    fn coordinates(&self) -> Vec<f64>;
    /// The coordinates of the bracket `[a, b]` of the members with coordinates `a`, `b`.
    fn bracket(&self, a: &[f64], b: &[f64]) -> Vec<f64>;
    /// The member with coordinates `c`, at `x`.
    fn member_at(&self, c: &[f64], x: &[f64]) -> Result<Vec<f64>>;
}

/// The family and coordinates of `word` when every generator in it is of one family.
fn in_family<'f>(
    fields: &[&'f dyn VectorField],
    basis: &HallBasis,
    word: usize,
) -> Option<(&'f dyn Family, Vec<f64>)> {
    match basis.word(word) {
        Word::Gen(i) => fields[i].family().map(|f| (f, f.coordinates())),
        Word::Br(l, r) => {
            let ((f, a), (g, b)) = (in_family(fields, basis, l)?, in_family(fields, basis, r)?);
            (f.id() == g.id()).then(|| (f, f.bracket(&a, &b)))
        }
    }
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
    fn value(&self, x: &[f64]) -> Result<Vec<f64>> {
        Sampled::value(self, x)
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
    if let Some((f, c)) = in_family(fields, basis, word) {
        let v = f.member_at(&c, x)?;
        if v.len() != n || v.iter().any(|c| !c.is_finite()) {
            return Err(Error::Invalid(format!(
                "a bracket in the family of `{}` gave {} components for a state of {n}, or one not finite",
                fields[0].name(),
                v.len()
            )));
        }
        return Ok((DVector::from_vec(v), 1));
    }
    if let Word::Gen(i) = basis.word(word) {
        let v = fields[i].value(x)?;
        if v.len() != n || v.iter().any(|c| !c.is_finite()) {
            return Err(Error::Invalid(format!(
                "field `{}` gave {} components for a state of {n}, or one not finite",
                fields[i].name(),
                v.len()
            )));
        }
        return Ok((DVector::from_vec(v), 1));
    }
    let xj: Vec<Jet> = x.iter().map(|&v| Jet::constant(v)).collect();
    let mut count = 0;
    let v = eval_word(fields, basis, word, &xj, 0, &mut count)?;
    Ok((DVector::from_iterator(n, v.iter().map(Jet::value)), count))
}

/// Field evaluations a bracket takes: 1 for a generator, `N(L) + N(R) + min(N(L), N(R))`
/// for `[L, R]` (the cheaper side is evaluated twice, once at `x` and once along the
/// other's direction; the dearer side's value at `x` comes with its derivative).
pub fn evaluations(basis: &HallBasis, word: usize) -> usize {
    match basis.word(word) {
        Word::Gen(_) => 1,
        Word::Br(l, r) => {
            let (a, b) = (evaluations(basis, l), evaluations(basis, r));
            a + b + a.min(b)
        }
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
/// field at `x + ε_level · direction` and keeping the `ε_level` coefficient; the part
/// without `ε_level` of that evaluation is the field's value at `x`, so the side that
/// costs more is evaluated once. The result has only the infinitesimals below `level`
/// (those of `x`).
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
            let along = |d: &[Jet]| -> Vec<Jet> {
                x.iter()
                    .zip(d)
                    .map(|(xi, di)| xi.plus_eps(level, di))
                    .collect()
            };
            // `first` is the cheaper side: its value at x, then the other side along it
            // (value and derivative at once), then the first along the other.
            let swap = evaluations(basis, l) > evaluations(basis, r);
            let (first, second) = if swap { (r, l) } else { (l, r) };
            let f1 = eval_word(fields, basis, first, x, level, count)?;
            let d2 = eval_word(fields, basis, second, &along(&f1), level + 1, count)?;
            let f2: Vec<Jet> = d2.iter().map(|j| j.below(level)).collect();
            let d1 = eval_word(fields, basis, first, &along(&f2), level + 1, count)?;
            // [first, second] = D(second)·first − D(first)·second.
            let sign = if swap { -1.0 } else { 1.0 };
            Ok(d2
                .iter()
                .zip(&d1)
                .map(|(a, b)| (a.eps_part(level) - b.eps_part(level)) * sign)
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
        assert_eq!(n3, 3);
        let (b4, _) = bracket(&fields, &basis, 3, &p).unwrap();
        assert_eq!(b4.as_slice(), [0.0, 0.0, 0.0, 1.0, 0.0]);
        let (b5, n5) = bracket(&fields, &basis, 4, &p).unwrap();
        assert_eq!(b5.as_slice(), [0.0, 0.0, 0.0, 0.0, 1.0]);
        assert_eq!(n5, 5);
        assert_eq!(evaluations(&basis, 4), 5);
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
