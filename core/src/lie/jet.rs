//! Jets: numbers with independent infinitesimals `ε_1 … ε_k` (`ε_i² = 0`), one
//! coefficient per subset of them. Evaluating a vector field at `x + ε f(x)` and keeping
//! the `ε` coefficient gives the directional derivative `Dg(x) f(x)` exactly (to
//! rounding); nesting one infinitesimal per bracket level gives brackets of any depth
//! without the error that nested finite differences pile up.

use std::ops::{Add, Deref, DerefMut, Div, Mul, Neg, Sub};

/// Coefficients kept inline up to this many (three infinitesimals: a bracket three deep);
/// deeper jets go to the heap.
const INLINE: usize = 8;

/// A jet's coefficients: no allocation for the jets of brackets up to three deep, which
/// are most of the arithmetic a bracket does.
#[derive(Clone)]
enum Coeffs {
    Inline { len: u8, c: [f64; INLINE] },
    Heap(Vec<f64>),
}

impl Coeffs {
    fn zeros(n: usize) -> Coeffs {
        if n <= INLINE {
            Coeffs::Inline {
                len: n as u8,
                c: [0.0; INLINE],
            }
        } else {
            Coeffs::Heap(vec![0.0; n])
        }
    }

    fn from_fn(n: usize, mut f: impl FnMut(usize) -> f64) -> Coeffs {
        let mut c = Coeffs::zeros(n);
        for (s, v) in c.iter_mut().enumerate() {
            *v = f(s);
        }
        c
    }

    fn from_slice(v: &[f64]) -> Coeffs {
        Coeffs::from_fn(v.len(), |s| v[s])
    }
}

impl Deref for Coeffs {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        match self {
            Coeffs::Inline { len, c } => &c[..*len as usize],
            Coeffs::Heap(v) => v,
        }
    }
}

impl DerefMut for Coeffs {
    fn deref_mut(&mut self) -> &mut [f64] {
        match self {
            Coeffs::Inline { len, c } => &mut c[..*len as usize],
            Coeffs::Heap(v) => v,
        }
    }
}

impl PartialEq for Coeffs {
    fn eq(&self, o: &Coeffs) -> bool {
        **self == **o
    }
}

impl std::fmt::Debug for Coeffs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        (**self).fmt(f)
    }
}

/// A number with `k` independent nilpotent infinitesimals: `2^k` coefficients, the one of
/// subset `S` (a bit mask) multiplying `Π_{i∈S} ε_i`. A plain number has `k = 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct Jet {
    c: Coeffs,
}

impl Jet {
    /// A plain number.
    pub fn constant(v: f64) -> Jet {
        Jet {
            c: Coeffs::from_slice(&[v]),
        }
    }

    /// `v + ε_i`, with room for `k` infinitesimals.
    pub fn variable(v: f64, i: usize, k: usize) -> Jet {
        let mut c = Coeffs::zeros(1 << k);
        c[0] = v;
        c[1 << i] = 1.0;
        Jet { c }
    }

    /// The real part.
    pub fn value(&self) -> f64 {
        self.c[0]
    }

    /// How many infinitesimals it has room for.
    pub fn order(&self) -> usize {
        self.c.len().trailing_zeros() as usize
    }

    /// The coefficient of the subset `mask` of the infinitesimals.
    pub fn coefficient(&self, mask: usize) -> f64 {
        self.c.get(mask).copied().unwrap_or(0.0)
    }

    /// With room for `k` infinitesimals (`k ≥` its own).
    pub fn widened(&self, k: usize) -> Jet {
        let mut c = Coeffs::zeros(1 << k.max(self.order()));
        c[..self.c.len()].copy_from_slice(&self.c);
        Jet { c }
    }

    /// `self + ε_i · d`: `d` has no `ε_i` in it (`i` is past its infinitesimals).
    pub fn plus_eps(&self, i: usize, d: &Jet) -> Jet {
        let k = (i + 1).max(self.order()).max(d.order());
        let mut out = self.widened(k);
        for (s, &v) in d.c.iter().enumerate() {
            out.c[s | (1 << i)] += v;
        }
        out
    }

    /// The coefficient of `ε_i`: the part with `ε_i` in its subset, as a jet of the
    /// infinitesimals below `i`.
    pub fn eps_part(&self, i: usize) -> Jet {
        let n = 1usize << i;
        if self.c.len() <= n {
            return Jet::constant(0.0);
        }
        Jet {
            c: Coeffs::from_fn(n, |s| self.c[s | n]),
        }
    }

    /// The part without `ε_i` and above: a jet of the infinitesimals below `i`.
    pub fn below(&self, i: usize) -> Jet {
        let n = (1usize << i).min(self.c.len());
        Jet {
            c: Coeffs::from_slice(&self.c[..n]),
        }
    }

    fn zip(&self, o: &Jet, f: impl Fn(f64, f64) -> f64) -> Jet {
        let n = self.c.len().max(o.c.len());
        Jet {
            c: Coeffs::from_fn(n, |s| f(self.coefficient(s), o.coefficient(s))),
        }
    }

    fn map(&self, f: impl Fn(f64) -> f64) -> Jet {
        Jet {
            c: Coeffs::from_fn(self.c.len(), |s| f(self.c[s])),
        }
    }

    fn product(&self, o: &Jet) -> Jet {
        if self.c.len() == 1 {
            return o.map(|v| v * self.c[0]);
        }
        if o.c.len() == 1 {
            return self.map(|v| v * o.c[0]);
        }
        let n = self.c.len().max(o.c.len());
        let mut c = Coeffs::zeros(n);
        for (s, out) in c.iter_mut().enumerate() {
            // Every split of the subset s into a ∪ b, a ∩ b = ∅.
            let mut a = s;
            loop {
                *out += self.coefficient(a) * o.coefficient(s & !a);
                if a == 0 {
                    break;
                }
                a = (a - 1) & s;
            }
        }
        Jet { c }
    }

    /// `f(self)` from the derivatives `f(a), f'(a), f''(a), …` at the real part `a`:
    /// `Σ_j f⁽ʲ⁾(a) nʲ / j!` with `n` the nilpotent part (`n^{k+1} = 0`).
    fn apply(&self, derivatives: impl Fn(usize) -> f64) -> Jet {
        let k = self.order();
        let mut n = self.clone();
        n.c[0] = 0.0;
        let mut out = Jet {
            c: Coeffs::zeros(self.c.len()),
        };
        out.c[0] = derivatives(0);
        let mut power = Jet::constant(1.0);
        let mut factorial = 1.0;
        for j in 1..=k {
            power = power.product(&n);
            factorial *= j as f64;
            // A power of a zero nilpotent part adds nothing, whatever the derivative.
            if power.c.iter().all(|&v| v == 0.0) {
                break;
            }
            let d = derivatives(j) / factorial;
            if d != 0.0 {
                for (o, p) in out.c.iter_mut().zip(power.c.iter()) {
                    *o += d * p;
                }
            }
        }
        out
    }

    /// Sine.
    pub fn sin(&self) -> Jet {
        let (s, c) = self.c[0].sin_cos();
        self.apply(|j| [s, c, -s, -c][j % 4])
    }

    /// Cosine.
    pub fn cos(&self) -> Jet {
        let (s, c) = self.c[0].sin_cos();
        self.apply(|j| [c, -s, -c, s][j % 4])
    }

    /// `e^self`.
    pub fn exp(&self) -> Jet {
        let e = self.c[0].exp();
        self.apply(|_| e)
    }

    /// `self^p` for a real `p` (real part positive unless `p` is whole).
    pub fn powf(&self, p: f64) -> Jet {
        let a = self.c[0];
        self.apply(|j| {
            let falling: f64 = (0..j).map(|i| p - i as f64).product();
            // Past a whole power's degree the derivative is 0, not 0 · ∞ at a = 0.
            if falling == 0.0 {
                0.0
            } else {
                falling * a.powf(p - j as f64)
            }
        })
    }

    /// Square root.
    pub fn sqrt(&self) -> Jet {
        self.powf(0.5)
    }

    /// `1 / self`.
    pub fn recip(&self) -> Jet {
        self.powf(-1.0)
    }
}

/// The numbers the built-in fields compute on: `f64` for their values, [`Jet`] for their
/// derivatives; one formula serves both.
pub trait Scalar:
    Clone
    + From<f64>
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Mul<f64, Output = Self>
    + Add<f64, Output = Self>
    + Neg<Output = Self>
{
    /// The real part.
    fn real(&self) -> f64;
    /// Square root.
    fn sqrt(&self) -> Self;
    /// Sine.
    fn sin(&self) -> Self;
    /// Cosine.
    fn cos(&self) -> Self;
}

impl Scalar for f64 {
    fn real(&self) -> f64 {
        *self
    }
    fn sqrt(&self) -> f64 {
        f64::sqrt(*self)
    }
    fn sin(&self) -> f64 {
        f64::sin(*self)
    }
    fn cos(&self) -> f64 {
        f64::cos(*self)
    }
}

impl Scalar for Jet {
    fn real(&self) -> f64 {
        self.value()
    }
    fn sqrt(&self) -> Jet {
        Jet::sqrt(self)
    }
    fn sin(&self) -> Jet {
        Jet::sin(self)
    }
    fn cos(&self) -> Jet {
        Jet::cos(self)
    }
}

impl From<f64> for Jet {
    fn from(v: f64) -> Jet {
        Jet::constant(v)
    }
}

macro_rules! binary {
    ($tr:ident, $f:ident, $body:expr) => {
        impl $tr<&Jet> for &Jet {
            type Output = Jet;
            fn $f(self, o: &Jet) -> Jet {
                let g: fn(&Jet, &Jet) -> Jet = $body;
                g(self, o)
            }
        }
        impl $tr<Jet> for Jet {
            type Output = Jet;
            fn $f(self, o: Jet) -> Jet {
                (&self).$f(&o)
            }
        }
        impl $tr<&Jet> for Jet {
            type Output = Jet;
            fn $f(self, o: &Jet) -> Jet {
                (&self).$f(o)
            }
        }
        impl $tr<Jet> for &Jet {
            type Output = Jet;
            fn $f(self, o: Jet) -> Jet {
                self.$f(&o)
            }
        }
        impl $tr<f64> for &Jet {
            type Output = Jet;
            fn $f(self, o: f64) -> Jet {
                self.$f(&Jet::constant(o))
            }
        }
        impl $tr<f64> for Jet {
            type Output = Jet;
            fn $f(self, o: f64) -> Jet {
                (&self).$f(&Jet::constant(o))
            }
        }
        impl $tr<&Jet> for f64 {
            type Output = Jet;
            fn $f(self, o: &Jet) -> Jet {
                (&Jet::constant(self)).$f(o)
            }
        }
        impl $tr<Jet> for f64 {
            type Output = Jet;
            fn $f(self, o: Jet) -> Jet {
                (&Jet::constant(self)).$f(&o)
            }
        }
    };
}

binary!(Add, add, |a, b| a.zip(b, |x, y| x + y));
binary!(Sub, sub, |a, b| a.zip(b, |x, y| x - y));
binary!(Mul, mul, |a, b| a.product(b));
binary!(Div, div, |a, b| a.product(&b.recip()));

impl Neg for &Jet {
    type Output = Jet;
    fn neg(self) -> Jet {
        self.map(|v| -v)
    }
}

impl Neg for Jet {
    type Output = Jet;
    fn neg(self) -> Jet {
        self.map(|v| -v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Second derivatives by two infinitesimals: `d²/dx dy` of `sin(x) y² + e^{xy}` at
    /// (0.3, 0.7) against the closed form `2y cos x + e^{xy}(1 + xy)`.
    #[test]
    fn two_infinitesimals_give_the_mixed_derivative() {
        let (x0, y0) = (0.3, 0.7);
        let x = Jet::variable(x0, 0, 2);
        let y = Jet::variable(y0, 1, 2);
        let f = x.sin() * &y * &y + (&x * &y).exp();
        assert!((f.value() - (x0.sin() * y0 * y0 + (x0 * y0).exp())).abs() < 1e-15);
        let dx = y0 * y0 * x0.cos() + y0 * (x0 * y0).exp();
        assert!((f.coefficient(1) - dx).abs() < 1e-14);
        let dxy = 2.0 * y0 * x0.cos() + (x0 * y0).exp() * (1.0 + x0 * y0);
        assert!(
            (f.coefficient(3) - dxy).abs() < 1e-14,
            "{}",
            f.coefficient(3)
        );
    }

    /// With the same infinitesimal's shift nested three deep, `powf`, `sqrt`, `cos` and
    /// division give the third derivative: `d³/dx³ √x / cos x` against central
    /// differences of the closed-form second derivative.
    #[test]
    fn three_levels_give_the_third_derivative() {
        let x0 = 0.4;
        // x0 + ε1 + ε2 + ε3: the ε1ε2ε3 coefficient is the third derivative.
        let x = Jet::variable(x0, 0, 3)
            .plus_eps(1, &Jet::constant(1.0))
            .plus_eps(2, &Jet::constant(1.0));
        let f = x.sqrt() / x.cos();
        let g = |x: f64| x.sqrt() / x.cos();
        let h = 1e-3;
        let third = (g(x0 + 2.0 * h) - 2.0 * g(x0 + h) + 2.0 * g(x0 - h) - g(x0 - 2.0 * h))
            / (2.0 * h * h * h);
        assert!(
            (f.coefficient(7) - third).abs() < 1e-4,
            "{} {third}",
            f.coefficient(7)
        );
        assert!((x.powf(2.0).coefficient(7)).abs() < 1e-15);
        assert!((x.powf(3.0).coefficient(7) - 6.0).abs() < 1e-12);
        // At 0 a whole power's derivatives past its degree are 0, not 0 · ∞; a root of 0
        // with no nilpotent part is 0.
        let z = Jet::variable(0.0, 0, 3)
            .plus_eps(1, &Jet::constant(1.0))
            .plus_eps(2, &Jet::constant(1.0));
        let sq = z.powf(2.0);
        assert!((0..8).all(|s| sq.coefficient(s).is_finite()), "{sq:?}");
        assert_eq!(sq.coefficient(3), 2.0);
        assert_eq!(sq.coefficient(7), 0.0);
        assert_eq!(Jet::constant(0.0).widened(2).sqrt().value(), 0.0);
        assert!(Jet::constant(0.0).widened(2).sqrt().coefficient(3) == 0.0);
    }
}
