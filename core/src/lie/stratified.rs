//! Stratified systems (Goodwine and Burdick): a state space cut by contacts. Contact `i`
//! is active on the stratum where its gap is zero; each field lives on the stratum of the
//! contacts it needs; a switching field lifts a contact off (or, backwards, lowers it).
//! When every switching field commutes with every other field (decoupling), fields of
//! different strata combine into one system on the bottom stratum (every contact active),
//! steered as a driftless system; the gait is its flows, each on its stratum, with the
//! switching flows between them that lower the next contacts before lifting the last.

use super::field::{bracket, rank, Family, VectorField};
use super::hall::{HallBasis, LieAlgebra};
use super::jet::Jet;
use super::steer::{flow, steer, Piece, SteerOptions};
use crate::{Error, Result};
use nalgebra::DVector;

/// A contact: its name and the coordinate that is its gap (zero when in contact).
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    /// Its name.
    pub name: String,
    /// The state's coordinate that measures its gap.
    pub gap: usize,
}

/// A field of the system and the contacts that must be active while it flows.
pub struct Member<'a> {
    /// The field.
    pub field: Box<dyn VectorField + 'a>,
    /// The contacts active on its stratum (sorted).
    pub stratum: Vec<usize>,
}

/// A stratified system on `R^n`.
pub struct StratifiedSystem<'a> {
    /// The state's coordinate names.
    pub names: Vec<String>,
    /// The contacts.
    pub contacts: Vec<Contact>,
    /// The fields that move the system, each on its stratum: the planner's generators, in
    /// this order.
    pub members: Vec<Member<'a>>,
    /// Per contact, the field that lifts it (its gap grows along it).
    pub switches: Vec<Box<dyn VectorField + 'a>>,
}

/// A bracket that should vanish and does not.
#[derive(Debug, Clone, PartialEq)]
pub struct Coupling {
    /// The switching field.
    pub switch: String,
    /// The other field.
    pub field: String,
    /// The bracket's largest norm over the points tried.
    pub norm: f64,
}

/// What `check` found at a point of the bottom stratum.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// The brackets of switching fields with other fields that do not vanish.
    pub coupled: Vec<Coupling>,
    /// Per stratum (its contacts' names), the rank on the bottom stratum's coordinates of
    /// its own fields and their brackets.
    pub strata: Vec<(Vec<String>, usize)>,
    /// The rank of every field of every stratum, without brackets.
    pub stacked: usize,
    /// With brackets to the order asked.
    pub with_brackets: usize,
    /// The brackets the full rank needed, written as brackets of the fields' names.
    pub needed: Vec<String>,
    /// The bottom stratum's dimension.
    pub dim: usize,
}

impl Report {
    /// Whether the method applies: decoupled, and controllable with brackets.
    pub fn controllable(&self) -> bool {
        self.coupled.is_empty() && self.with_brackets == self.dim
    }
}

/// One piece of a gait: a field (or a switching field) flowing for a signed time, on the
/// stratum of the contacts active while it does.
#[derive(Debug, Clone, PartialEq)]
pub struct GaitPiece {
    /// The member's index, or for a switch `None`.
    pub field: Option<usize>,
    /// For a switch: the contact lifted (time > 0) or lowered (time < 0).
    pub contact: Option<usize>,
    /// Signed time (s).
    pub time: f64,
    /// The contacts active during it.
    pub stratum: Vec<usize>,
}

/// A gait: its pieces, the errors of each pass, where it ends and how many times the
/// contacts change.
#[derive(Debug, Clone, PartialEq)]
pub struct Gait {
    /// The pieces in order, switches included.
    pub pieces: Vec<GaitPiece>,
    /// The error on the bottom stratum after each pass.
    pub errors: Vec<f64>,
    /// Where the gait ends (the whole state).
    pub end: DVector<f64>,
    /// Changes of stratum, from the start's (every contact active) into each piece's.
    pub mode_changes: usize,
    /// Per pass: its fields' pieces (without switches).
    pub passes: Vec<Vec<Piece>>,
}

/// A field of the bottom stratum's coordinates: `field` of the whole state with the gaps
/// at zero, its gap components dropped.
struct OnBottom<'f> {
    field: &'f dyn VectorField,
    bottom: Vec<usize>,
    n: usize,
}

impl VectorField for OnBottom<'_> {
    fn name(&self) -> &str {
        self.field.name()
    }
    fn dim(&self) -> usize {
        self.bottom.len()
    }
    fn eval(&self, x: &[Jet]) -> Result<Vec<Jet>> {
        let mut full = vec![Jet::constant(0.0); self.n];
        for (&i, xi) in self.bottom.iter().zip(x) {
            full[i] = xi.clone();
        }
        let v = self.field.eval(&full)?;
        Ok(self.bottom.iter().map(|&i| v[i].clone()).collect())
    }
    fn value(&self, x: &[f64]) -> Result<Vec<f64>> {
        let v = self.field.value(&self.embed(x))?;
        Ok(self
            .bottom
            .iter()
            .map(|&i| v.get(i).copied().unwrap_or(f64::NAN))
            .collect())
    }
    fn family(&self) -> Option<&dyn Family> {
        self.field.family().map(|_| self as &dyn Family)
    }
    fn flow(&self, x: &[f64], t: f64) -> Option<Result<Vec<f64>>> {
        let end = self.field.flow(&self.embed(x), t)?;
        Some(end.map(|y| self.bottom.iter().map(|&i| y[i]).collect()))
    }
}

impl OnBottom<'_> {
    /// The whole state of a bottom state: the gaps at zero.
    fn embed(&self, x: &[f64]) -> Vec<f64> {
        let mut full = vec![0.0; self.n];
        for (&i, xi) in self.bottom.iter().zip(x) {
            full[i] = *xi;
        }
        full
    }
}

/// A field of the bottom stratum is in its whole-state field's family.
impl Family for OnBottom<'_> {
    fn id(&self) -> usize {
        self.field.family().map_or(0, |f| f.id())
    }
    fn coordinates(&self) -> Vec<f64> {
        self.field
            .family()
            .map_or_else(Vec::new, |f| f.coordinates())
    }
    fn bracket(&self, a: &[f64], b: &[f64]) -> Vec<f64> {
        self.field
            .family()
            .map_or_else(Vec::new, |f| f.bracket(a, b))
    }
    fn member_at(&self, c: &[f64], x: &[f64]) -> Result<Vec<f64>> {
        let f = self.field.family().ok_or_else(|| {
            Error::Invalid(format!("field `{}` has no family", self.field.name()))
        })?;
        let v = f.member_at(c, &self.embed(x))?;
        Ok(self
            .bottom
            .iter()
            .map(|&i| v.get(i).copied().unwrap_or(f64::NAN))
            .collect())
    }
}

impl<'a> StratifiedSystem<'a> {
    fn validate(&self) -> Result<()> {
        let n = self.names.len();
        if self.switches.len() != self.contacts.len() {
            return Err(Error::Invalid(format!(
                "{} contacts and {} switching fields: one per contact",
                self.contacts.len(),
                self.switches.len()
            )));
        }
        for c in &self.contacts {
            if c.gap >= n {
                return Err(Error::Invalid(format!(
                    "contact `{}`: gap coordinate {} of a state of {n}",
                    c.name, c.gap
                )));
            }
        }
        for f in self
            .members
            .iter()
            .map(|m| &*m.field)
            .chain(self.switches.iter().map(|s| &**s))
        {
            if f.dim() != n {
                return Err(Error::Invalid(format!(
                    "field `{}` is on R^{}, the state has {n} coordinates",
                    f.name(),
                    f.dim()
                )));
            }
        }
        for m in &self.members {
            if let Some(&c) = m.stratum.iter().find(|&&c| c >= self.contacts.len()) {
                return Err(Error::Invalid(format!(
                    "field `{}` lives on contact {c} of {}",
                    m.field.name(),
                    self.contacts.len()
                )));
            }
        }
        if self.members.is_empty() {
            return Err(Error::Invalid("a stratified system needs a field".into()));
        }
        Ok(())
    }

    /// Member `i`'s stratum, its contacts in order, each once.
    fn stratum_of(&self, i: usize) -> Vec<usize> {
        let mut s = self.members[i].stratum.clone();
        s.sort_unstable();
        s.dedup();
        s
    }

    /// Fails unless at `x` every member leaves every gap alone (a field of a stratum
    /// keeps its contacts where they are) and every switching field moves its own gap at
    /// unit rate (a lift of height `h` flows for `h`), naming the field.
    fn check_gaps(&self, x: &[f64]) -> Result<()> {
        for m in &self.members {
            let v = m.field.value(x)?;
            for c in &self.contacts {
                let g = v.get(c.gap).copied().unwrap_or(f64::NAN);
                if g.is_nan() || g.abs() >= 1e-9 {
                    return Err(Error::Invalid(format!(
                        "field `{}` moves contact `{}`'s gap (at rate {g}): a field of a stratum must keep the contacts where they are; moving them is a switching field's work",
                        m.field.name(),
                        c.name
                    )));
                }
            }
        }
        for (s, c) in self.switches.iter().zip(&self.contacts) {
            let v = s.value(x)?;
            let g = v.get(c.gap).copied().unwrap_or(f64::NAN);
            if g.is_nan() || (g - 1.0).abs() >= 1e-9 {
                return Err(Error::Invalid(format!(
                    "switching field `{}` moves contact `{}`'s gap at rate {g}: it must lift at rate 1 (a lift of height h flows for h)",
                    s.name(),
                    c.name
                )));
            }
        }
        Ok(())
    }

    /// The brackets of each switching field with every other field whose norm at `x` is
    /// over `tol`: where decoupling fails.
    fn couplings(&self, x: &[f64], tol: f64) -> Result<Vec<Coupling>> {
        let pair = HallBasis::new(2, 2)?;
        let mut coupled = Vec::new();
        let others: Vec<&dyn VectorField> = self
            .members
            .iter()
            .map(|m| &*m.field)
            .chain(self.switches.iter().map(|s| &**s))
            .collect();
        for (k, s) in self.switches.iter().enumerate() {
            for (j, &f) in others.iter().enumerate() {
                if j == self.members.len() + k {
                    continue;
                }
                let (b, _) = bracket(&[&**s, f], &pair, 2, x)?;
                if b.norm() > tol {
                    coupled.push(Coupling {
                        switch: s.name().to_string(),
                        field: f.name().to_string(),
                        norm: b.norm(),
                    });
                }
            }
        }
        Ok(coupled)
    }

    /// The bottom stratum's coordinates: every coordinate that is no contact's gap.
    pub fn bottom(&self) -> Vec<usize> {
        (0..self.names.len())
            .filter(|i| !self.contacts.iter().any(|c| c.gap == *i))
            .collect()
    }

    fn on_bottom(&self) -> Vec<OnBottom<'_>> {
        let (bottom, n) = (self.bottom(), self.names.len());
        self.members
            .iter()
            .map(|m| OnBottom {
                field: &*m.field,
                bottom: bottom.clone(),
                n,
            })
            .collect()
    }

    /// Decoupling and stratified controllability at `x` (the whole state, gaps zero):
    /// every switching field's bracket with every other field (`tol` on its norm), the
    /// rank of each stratum's own fields and brackets to `order`, of all fields stacked,
    /// and of all with brackets, naming the brackets the full rank needed.
    pub fn check(&self, x: &[f64], order: usize, tol: f64) -> Result<Report> {
        self.validate()?;
        let n = self.names.len();
        if x.len() != n {
            return Err(Error::Invalid(format!(
                "a state of {} coordinates for a system of {n}",
                x.len()
            )));
        }
        let coupled = self.couplings(x, tol)?;
        let bottom = self.bottom();
        let xb: Vec<f64> = bottom.iter().map(|&i| x[i]).collect();
        let fields = self.on_bottom();
        let rank_of = |members: &[usize], order: usize| -> Result<(usize, Vec<String>)> {
            let f: Vec<&dyn VectorField> = members
                .iter()
                .map(|&i| &fields[i] as &dyn VectorField)
                .collect();
            let basis = HallBasis::new(f.len(), order)?;
            let mut cols = Vec::new();
            let mut needed = Vec::new();
            let mut have = 0;
            for w in 0..basis.len() {
                let (v, _) = bracket(&f, &basis, w, &xb)?;
                cols.push(v);
                let r = rank(&cols).rank;
                if r > have {
                    have = r;
                    if basis.degree(w) > 1 {
                        needed.push(name_of(&basis, w, &f));
                    }
                } else {
                    cols.pop();
                }
            }
            Ok((have, needed))
        };
        let mut strata: Vec<Vec<usize>> = Vec::new();
        for i in 0..self.members.len() {
            let s = self.stratum_of(i);
            if !strata.contains(&s) {
                strata.push(s);
            }
        }
        let mut per = Vec::new();
        for s in &strata {
            let own: Vec<usize> = (0..self.members.len())
                .filter(|&i| &self.stratum_of(i) == s)
                .collect();
            let names = s.iter().map(|&c| self.contacts[c].name.clone()).collect();
            per.push((names, rank_of(&own, order)?.0));
        }
        let all: Vec<usize> = (0..self.members.len()).collect();
        let (stacked, _) = rank_of(&all, 1)?;
        let (with_brackets, needed) = rank_of(&all, order)?;
        Ok(Report {
            coupled,
            strata: per,
            stacked,
            with_brackets,
            needed,
            dim: bottom.len(),
        })
    }

    /// Plan a gait from `start` to `goal` (whole states, gaps zero: every contact active)
    /// on the bottom stratum, with brackets to `order`, passes as `options` says; each
    /// member's flows on its stratum, switching flows `lift` long between strata (the next
    /// stratum's contacts lowered, then the last one's lifted), every contact lowered at
    /// the end.
    pub fn plan(
        &self,
        start: &DVector<f64>,
        goal: &DVector<f64>,
        order: usize,
        lift: f64,
        options: &SteerOptions,
    ) -> Result<Gait> {
        self.validate()?;
        let n = self.names.len();
        if start.len() != n || goal.len() != n {
            return Err(Error::Invalid(format!(
                "start and goal must have the system's {n} coordinates"
            )));
        }
        if !(lift.is_finite() && lift > 0.0) {
            return Err(Error::Invalid(format!(
                "the lift must be a positive height, got {lift}"
            )));
        }
        self.check_gaps(start.as_slice())?;
        // Without decoupling, switching moves what the gait was planned to keep.
        if let Some(c) = self.couplings(start.as_slice(), 1e-9)?.first() {
            return Err(Error::Invalid(format!(
                "the switching fields are not decoupled: [{}, {}] = {:.3e} at the start; the stratified planner does not apply as it is (see `check`)",
                c.switch, c.field, c.norm
            )));
        }
        let bottom = self.bottom();
        let fields = self.on_bottom();
        let f: Vec<&dyn VectorField> = fields.iter().map(|f| f as &dyn VectorField).collect();
        let lie = LieAlgebra::new(HallBasis::new(f.len(), order)?)?;
        let project =
            |x: &DVector<f64>| DVector::from_iterator(bottom.len(), bottom.iter().map(|&i| x[i]));
        let steering = steer(&f, &lie, &project(start), &project(goal), options)?;
        let every: Vec<usize> = (0..self.contacts.len()).collect();
        let mut active = every.clone();
        let mut pieces = Vec::new();
        let mut mode_changes = 0;
        let switch = |pieces: &mut Vec<GaitPiece>, active: &mut Vec<usize>, to: &[usize]| {
            // Lower the contacts the next stratum needs, then lift those it does not.
            let lower: Vec<usize> = to.iter().copied().filter(|c| !active.contains(c)).collect();
            for c in lower {
                // Active once down: not while it is lowered.
                pieces.push(GaitPiece {
                    field: None,
                    contact: Some(c),
                    time: -lift,
                    stratum: active.clone(),
                });
                active.push(c);
                active.sort_unstable();
            }
            for c in active.clone().into_iter().filter(|c| !to.contains(c)) {
                active.retain(|&a| a != c);
                pieces.push(GaitPiece {
                    field: None,
                    contact: Some(c),
                    time: lift,
                    stratum: active.clone(),
                });
            }
        };
        for p in steering.pieces() {
            let to = &self.stratum_of(p.field);
            if *to != active {
                mode_changes += 1;
                switch(&mut pieces, &mut active, to);
            }
            pieces.push(GaitPiece {
                field: Some(p.field),
                contact: None,
                time: p.time,
                stratum: active.clone(),
            });
        }
        switch(&mut pieces, &mut active, &every);
        let end = self.run(&pieces, start, options.step)?;
        Ok(Gait {
            pieces,
            errors: steering.errors(),
            end,
            mode_changes,
            passes: steering.passes.iter().map(|p| p.pieces.clone()).collect(),
        })
    }

    /// Flow the whole state along a gait's pieces.
    pub fn run(&self, pieces: &[GaitPiece], x: &DVector<f64>, step: f64) -> Result<DVector<f64>> {
        let all: Vec<&dyn VectorField> = self
            .members
            .iter()
            .map(|m| &*m.field)
            .chain(self.switches.iter().map(|s| &**s))
            .collect();
        let k = self.members.len();
        let flat: Vec<Piece> = pieces
            .iter()
            .map(|p| Piece {
                field: p.field.unwrap_or_else(|| k + p.contact.unwrap_or(0)),
                time: p.time,
            })
            .collect();
        flow(&all, &flat, x, step)
    }
}

fn name_of(basis: &HallBasis, w: usize, f: &[&dyn VectorField]) -> String {
    match basis.word(w) {
        super::hall::Word::Gen(i) => f[i].name().to_string(),
        super::hall::Word::Br(l, r) => {
            format!("[{},{}]", name_of(basis, l, f), name_of(basis, r, f))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::field::Analytic;
    use super::*;

    fn c(v: f64) -> Jet {
        Jet::constant(v)
    }

    /// The two-contact sweep-and-turn system on (x, y, θ, φ1, φ2, l1, l2): contact i is
    /// down when l_i = 0.
    fn sweep_and_turn() -> StratifiedSystem<'static> {
        let field = |name: &str, body: f64, phi: [f64; 2], turn: f64| -> Box<dyn VectorField> {
            Box::new(Analytic::new(name, 7, move |x| {
                let (s, co) = (x[2].sin(), x[2].cos());
                vec![
                    co * body,
                    s * body,
                    c(turn),
                    c(phi[0]),
                    c(phi[1]),
                    c(0.0),
                    c(0.0),
                ]
            }))
        };
        let unit = |name: &str, i: usize| -> Box<dyn VectorField> {
            Box::new(Analytic::new(name, 7, move |_| {
                let mut v = vec![c(0.0); 7];
                v[i] = c(1.0);
                v
            }))
        };
        StratifiedSystem {
            names: ["x", "y", "theta", "phi1", "phi2", "l1", "l2"]
                .map(String::from)
                .to_vec(),
            contacts: vec![
                Contact {
                    name: "1".into(),
                    gap: 5,
                },
                Contact {
                    name: "2".into(),
                    gap: 6,
                },
            ],
            members: vec![
                Member {
                    field: field("sweep1", 1.0, [1.0, 0.0], 1.0),
                    stratum: vec![0],
                },
                Member {
                    field: field("sweep2", 1.0, [0.0, 1.0], -1.0),
                    stratum: vec![1],
                },
                Member {
                    field: unit("swing1", 3),
                    stratum: vec![1],
                },
                Member {
                    field: unit("swing2", 4),
                    stratum: vec![0],
                },
            ],
            switches: vec![unit("lift1", 5), unit("lift2", 6)],
        }
    }

    fn state(b: &[f64]) -> DVector<f64> {
        let mut x = DVector::zeros(7);
        x.rows_mut(0, 5).copy_from_slice(b);
        x
    }

    #[test]
    fn the_sweep_and_turn_system_is_decoupled_and_controllable_only_across_strata() {
        let sys = sweep_and_turn();
        let p = state(&[0.1, 0.2, 0.7, 0.3, -0.2]);
        let r = sys.check(p.as_slice(), 2, 1e-9).unwrap();
        assert!(r.coupled.is_empty(), "{:?}", r.coupled);
        assert_eq!(r.strata.len(), 2);
        assert_eq!(r.strata[0], (vec!["1".to_string()], 2));
        assert_eq!(r.strata[1], (vec!["2".to_string()], 2));
        assert_eq!((r.stacked, r.with_brackets, r.dim), (4, 5, 5));
        assert_eq!(r.needed, ["[sweep1,sweep2]"]);
        assert!(r.controllable());
        // [g11, g21] = 2(−sin θ, cos θ, 0, …) at θ = 0.7.
        let f: Vec<&dyn VectorField> = sys.members.iter().map(|m| &*m.field).collect();
        let (b, _) = bracket(&f[..2], &HallBasis::new(2, 2).unwrap(), 2, p.as_slice()).unwrap();
        assert!((b[0] + 1.288_435_374_5).abs() < 1e-9 && (b[1] - 1.529_684_374_6).abs() < 1e-9);
        // A switching field that moves the body is coupled, and named.
        let mut bad = sweep_and_turn();
        bad.switches[0] = Box::new(Analytic::new("lift1", 7, |x| {
            let mut v = vec![c(0.0); 7];
            v[5] = c(1.0);
            v[0] = x[2].clone();
            v
        }));
        let r = bad.check(p.as_slice(), 2, 1e-9).unwrap();
        assert!(
            r.coupled
                .iter()
                .any(|k| k.switch == "lift1" && k.field == "sweep1"),
            "{:?}",
            r.coupled
        );
        assert!(!r.controllable());
        // Planning refuses a system not decoupled, a field that moves a gap, and a switch
        // not at unit rate.
        let refused = |sys: &StratifiedSystem<'_>| {
            let (x0, goal) = (state(&[0.0; 5]), state(&[0.0, 0.1, 0.0, 0.0, 0.0]));
            sys.plan(&x0, &goal, 2, 0.05, &SteerOptions::default())
                .map(|_| ())
                .unwrap_err()
                .to_string()
        };
        let e = refused(&bad);
        assert!(e.contains("not decoupled: [lift1, sweep1]"), "{e}");
        let mut pushy = sweep_and_turn();
        pushy.members[2].field = Box::new(Analytic::new("swing1", 7, |_| {
            let mut v = vec![c(0.0); 7];
            v[3] = c(1.0);
            v[6] = c(0.5);
            v
        }));
        let e = refused(&pushy);
        assert!(e.contains("`swing1` moves contact `2`"), "{e}");
        let mut fast = sweep_and_turn();
        fast.switches[1] = Box::new(Analytic::new("lift2", 7, |_| {
            let mut v = vec![c(0.0); 7];
            v[6] = c(2.0);
            v
        }));
        let e = refused(&fast);
        assert!(
            e.contains("`lift2` moves contact `2`'s gap at rate 2"),
            "{e}"
        );
    }

    /// The sideways step: four pieces, four changes of stratum, the closed-form end
    /// state (0, 4(1 − cos ε), 0, 0, 0) with ε = √(d/2), and the iterated errors for d = 1.
    #[test]
    fn the_sideways_step_and_its_iterations() {
        let sys = sweep_and_turn();
        let one = SteerOptions {
            passes: 1,
            ..SteerOptions::default()
        };
        for (d, y) in [(0.2, 0.198_338_879_0), (0.1, 0.099_584_027_2)] {
            let g = sys
                .plan(
                    &state(&[0.0; 5]),
                    &state(&[0.0, d, 0.0, 0.0, 0.0]),
                    2,
                    0.05,
                    &one,
                )
                .unwrap();
            assert_eq!(g.passes[0].len(), 4);
            assert_eq!(g.mode_changes, 4);
            assert!((g.end[1] - y).abs() < 1e-9, "{}", g.end);
            assert!(g.end[0].abs() < 1e-9 && g.end[2].abs() < 1e-9);
            // Every contact down at the end.
            assert!(g.end[5].abs() < 1e-12 && g.end[6].abs() < 1e-12);
        }
        let g = sys
            .plan(
                &state(&[0.0; 5]),
                &state(&[0.0, 1.0, 0.0, 0.0, 0.0]),
                2,
                0.05,
                &SteerOptions::default(),
            )
            .unwrap();
        let want = [4.098e-2, 6.992e-5, 2.04e-10];
        for (e, w) in g.errors.iter().zip(want) {
            assert!((e - w).abs() < 0.002 * w, "{:?}", g.errors);
        }
    }

    /// The general goal: h, eight pieces and seven changes of stratum a pass, the state
    /// after the first pass (θ and φ exact), and the errors per pass.
    #[test]
    fn the_general_goal_converges_in_three_passes() {
        let sys = sweep_and_turn();
        let goal = state(&[0.5, 0.3, 0.2, 0.1, -0.1]);
        let bottom: Vec<OnBottom<'_>> = sys.on_bottom();
        let f: Vec<&dyn VectorField> = bottom.iter().map(|f| f as &dyn VectorField).collect();
        let lie = LieAlgebra::new(HallBasis::new(4, 2).unwrap()).unwrap();
        let o = SteerOptions::default();
        let pass = super::super::steer::plan_pass(
            &f,
            &lie,
            &DVector::zeros(5),
            &goal.rows(0, 5).into_owned(),
            &o,
        )
        .unwrap();
        let h = [
            0.363_286_730_1,
            0.163_286_730_1,
            -0.263_286_730_1,
            -0.263_286_730_1,
            0.154_159_064_9,
        ];
        for (a, b) in pass.h.iter().zip(h) {
            assert!((a - b).abs() < 1e-9, "{:?}", pass.h);
        }
        assert_eq!(pass.pieces.len(), 8);
        let after = [0.523_793_510_6, 0.297_707_645_3, 0.2, 0.1, -0.1];
        for (a, b) in pass.reached.iter().zip(after) {
            assert!((a - b).abs() < 1e-9, "{}", pass.reached);
        }
        let one = SteerOptions { passes: 1, ..o };
        let g = sys.plan(&state(&[0.0; 5]), &goal, 2, 0.05, &one).unwrap();
        assert_eq!(g.mode_changes, 7);
        let g = sys.plan(&state(&[0.0; 5]), &goal, 2, 0.05, &o).unwrap();
        let want = [2.390_368_2e-2, 2.159_547_6e-6, 1.84e-13];
        assert!((g.errors[0] - want[0]).abs() < 1e-9, "{:?}", g.errors);
        assert!((g.errors[1] - want[1]).abs() < 1e-12, "{:?}", g.errors);
        assert!(g.errors[2] < 1e-11, "{:?}", g.errors);
        assert!((g.end.rows(0, 5) - goal.rows(0, 5)).norm() < 1e-11);
    }
}
