//! Vector fields, Lie brackets, the P. Hall basis, driftless steering and stratified
//! systems from a script: the fields are closures, evaluated by the engine's `lie` core.

use super::plan::{check_keys, opt_num};
use super::{numbers, script_error, whole, Fallible};
use crate::docs::Registry;
use rhai::{Array, Dynamic, FnPtr, Map, NativeCallContext};
use std::rc::Rc;
use strata_core::lie::{
    bracket, rank, Contact, HallBasis, Jet, LieAlgebra, Member, Sampled, SteerOptions,
    StratifiedSystem, VectorField,
};

/// A vector field: a closure from the state (an array of numbers) to its velocity.
#[derive(Clone)]
pub struct FieldRef {
    pub(super) name: String,
    pub(super) dim: usize,
    pub(super) body: Body,
}

/// What computes a field: a script's closure, or one of the engine's built-in fields (a
/// ball's rolls, slides and lifts: exact derivatives, brackets in closed form).
#[derive(Clone)]
pub(super) enum Body {
    Closure(FnPtr),
    Builtin(Rc<dyn VectorField>),
}

/// A built-in field as the planner takes it: everything it knows is passed on.
struct Builtin(Rc<dyn VectorField>);

impl VectorField for Builtin {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn dim(&self) -> usize {
        self.0.dim()
    }
    fn eval(&self, x: &[Jet]) -> strata_core::Result<Vec<Jet>> {
        self.0.eval(x)
    }
    fn value(&self, x: &[f64]) -> strata_core::Result<Vec<f64>> {
        self.0.value(x)
    }
    fn family(&self) -> Option<&dyn strata_core::lie::Family> {
        self.0.family()
    }
    fn flow(&self, x: &[f64], t: f64) -> Option<strata_core::Result<Vec<f64>>> {
        self.0.flow(x, t)
    }
}

/// A driftless system: fields, the generators of its brackets.
#[derive(Clone)]
pub struct SystemRef {
    fields: Rc<Vec<FieldRef>>,
}

/// A stratified system: contacts with their gap coordinates, fields on strata, one
/// switching field per contact.
#[derive(Clone)]
pub struct StrataRef {
    names: Rc<Vec<String>>,
    contacts: Rc<Vec<Contact>>,
    members: Rc<Vec<(FieldRef, Vec<usize>)>>,
    switches: Rc<Vec<FieldRef>>,
}

/// A gait (or a driftless plan): pieces, errors per pass, where it ends.
#[derive(Clone)]
pub struct GaitRef {
    pieces: Rc<Array>,
    errors: Rc<Vec<f64>>,
    end: Rc<Vec<f64>>,
    mode_changes: usize,
}

/// The most coordinates a field's state may have.
const MAX_DIM: i64 = 1000;

/// A script's field: its closure run on jets (numbers carrying their derivatives) where
/// it uses only arithmetic, powers, `sin`, `cos`, `exp`, `sqrt` and comparisons (of the
/// values), so that its brackets are exact at any depth; a closure that needs another
/// function is differentiated by central differences, one deep.
struct Scripted<'a> {
    ctx: &'a NativeCallContext<'a>,
    field: &'a FieldRef,
    closure: &'a FnPtr,
    differences: Sampled<'a>,
}

impl VectorField for Scripted<'_> {
    fn name(&self) -> &str {
        &self.field.name
    }
    fn dim(&self) -> usize {
        self.field.dim
    }
    fn eval(&self, x: &[Jet]) -> strata_core::Result<Vec<Jet>> {
        if x.iter().all(|j| j.order() == 0) {
            return self.differences.eval(x);
        }
        let f = self.field;
        let arg: Array = x.iter().map(|j| Dynamic::from(j.clone())).collect();
        let out = self
            .closure
            .call_within_context::<Dynamic>(self.ctx, (arg,));
        let jets = out.ok().and_then(|out| {
            let a = out.read_lock::<Array>()?;
            a.iter()
                .map(|d| {
                    d.read_lock::<Jet>()
                        .map(|j| j.clone())
                        .or_else(|| d.as_float().ok().map(Jet::constant))
                        .or_else(|| d.as_int().ok().map(|i| Jet::constant(i as f64)))
                })
                .collect::<Option<Vec<Jet>>>()
        });
        match jets {
            Some(v) if v.len() == f.dim && v.iter().all(|j| j.value().is_finite()) => Ok(v),
            // Not a closure of jets (another function): differences, or the reason they
            // cannot do.
            _ => self.differences.eval(x),
        }
    }
}

/// The field as the engine evaluates it: a closure within the script's context, or a
/// built-in field as it is.
fn scripted<'a>(ctx: &'a NativeCallContext<'a>, f: &'a FieldRef) -> Box<dyn VectorField + 'a> {
    match &f.body {
        Body::Closure(closure) => Box::new(Scripted {
            ctx,
            field: f,
            closure,
            differences: sampled(ctx, f, closure),
        }),
        Body::Builtin(b) => Box::new(Builtin(b.clone())),
    }
}

fn sampled<'a>(ctx: &'a NativeCallContext<'a>, f: &'a FieldRef, closure: &'a FnPtr) -> Sampled<'a> {
    Sampled::new(&f.name, f.dim, move |x: &[f64]| {
        let arg: Array = x.iter().map(|&v| Dynamic::from_float(v)).collect();
        let out: Dynamic = closure
            .call_within_context(ctx, (arg,))
            .map_err(|e| strata_core::Error::Invalid(format!("field `{}`: {e}", f.name)))?;
        let a = out.read_lock::<Array>().ok_or_else(|| {
            strata_core::Error::Invalid(format!(
                "field `{}`: the closure must return an array of {} numbers",
                f.name, f.dim
            ))
        })?;
        numbers(&a, &format!("field `{}`", f.name))
            .map_err(|e| strata_core::Error::Invalid(e.to_string()))
    })
}

fn state(a: &Array, n: usize, what: &str) -> Fallible<Vec<f64>> {
    let v = numbers(a, what)?;
    if v.len() != n {
        return Err(script_error(format!(
            "{what}: {} numbers for a state of {n}",
            v.len()
        )));
    }
    Ok(v)
}

fn field(name: &str, dim: i64, f: FnPtr) -> Fallible<FieldRef> {
    if !(1..=MAX_DIM).contains(&dim) {
        return Err(script_error(format!(
            "field `{name}`: a state of 1 to {MAX_DIM} coordinates, not {dim}"
        )));
    }
    Ok(FieldRef {
        name: name.to_string(),
        dim: dim as usize,
        body: Body::Closure(f),
    })
}

impl FieldRef {
    /// A built-in field of the engine.
    pub(super) fn builtin(f: Rc<dyn VectorField>) -> FieldRef {
        FieldRef {
            name: f.name().to_string(),
            dim: f.dim(),
            body: Body::Builtin(f),
        }
    }
}

impl StrataRef {
    /// The script's handle on a stratified system of built-in fields.
    pub(super) fn builtin(sys: StratifiedSystem<'static>) -> StrataRef {
        StrataRef {
            names: Rc::new(sys.names),
            contacts: Rc::new(sys.contacts),
            members: Rc::new(
                sys.members
                    .into_iter()
                    .map(|m| (FieldRef::builtin(Rc::from(m.field)), m.stratum))
                    .collect(),
            ),
            switches: Rc::new(
                sys.switches
                    .into_iter()
                    .map(|f| FieldRef::builtin(Rc::from(f)))
                    .collect(),
            ),
        }
    }
}

fn fields_of(a: &Array, what: &str) -> Fallible<Vec<FieldRef>> {
    let fields: Vec<FieldRef> = a
        .iter()
        .enumerate()
        .map(|(i, d)| {
            d.read_lock::<FieldRef>()
                .map(|f| f.clone())
                .ok_or_else(|| script_error(format!("{what}[{i}]: expected a Field")))
        })
        .collect::<Fallible<_>>()?;
    if fields.is_empty() {
        return Err(script_error(format!("{what}: no field")));
    }
    if let Some(f) = fields.iter().find(|f| f.dim != fields[0].dim) {
        return Err(script_error(format!(
            "{what}: field `{}` is on R^{}, `{}` on R^{}",
            f.name, f.dim, fields[0].name, fields[0].dim
        )));
    }
    Ok(fields)
}

/// The basis element written `text` (`X1`, `[X1,[X1,X2]]`) among `m` generators.
fn element(text: &str, m: usize) -> Fallible<(HallBasis, usize)> {
    let degree = text.matches('X').count().max(1);
    if degree as f64 > ORDER.max {
        return Err(script_error(format!(
            "`{}`: brackets of degree {degree}, more than {}",
            text.chars().take(40).collect::<String>(),
            ORDER.max
        )));
    }
    let basis = HallBasis::new(m, degree).map_err(script_error)?;
    let clean: String = text.chars().filter(|c| !c.is_whitespace()).collect();
    (0..basis.len())
        .find(|&i| basis.text(i) == clean)
        .map(|i| (basis, i))
        .ok_or_else(|| {
            script_error(format!(
                "`{text}` is not an element of the P. Hall basis of {m} generators (see `hall_basis({m}, {degree})`)"
            ))
        })
}

fn steer_options(m: &Map, what: &str) -> Fallible<(usize, SteerOptions, f64)> {
    check_keys(m, what, &["order", "tol", "passes", "lift"])?;
    let d = SteerOptions::default();
    let order = match m.get("order") {
        Some(v) => whole(v, &format!("{what} `order`"), ORDER)? as usize,
        None => 2,
    };
    let passes = match m.get("passes") {
        Some(v) => whole(v, &format!("{what} `passes`"), PASSES)? as usize,
        None => d.passes,
    };
    let tol = opt_num(m, "tol", d.tol)?;
    if tol <= 0.0 {
        return Err(script_error(format!(
            "{what} `tol` must be positive, got {tol}"
        )));
    }
    let lift = opt_num(m, "lift", 0.05)?;
    Ok((order, SteerOptions { tol, passes, ..d }, lift))
}

const ORDER: strata_core::bounds::Range = strata_core::bounds::Range::closed(1.0, 8.0, "");
const PASSES: strata_core::bounds::Range = strata_core::bounds::Range::closed(1.0, 50.0, "");

fn to_array(v: &[f64]) -> Array {
    v.iter().map(|&x| Dynamic::from_float(x)).collect()
}

fn system_plan(
    ctx: &NativeCallContext,
    s: &SystemRef,
    start: &Array,
    goal: &Array,
    m: &Map,
) -> Fallible<GaitRef> {
    let (order, options, _) = steer_options(m, "plan")?;
    let n = s.fields[0].dim;
    let (x0, xg) = (state(start, n, "start")?, state(goal, n, "goal")?);
    let owned: Vec<Box<dyn VectorField + '_>> = s.fields.iter().map(|f| scripted(ctx, f)).collect();
    let f: Vec<&dyn VectorField> = owned.iter().map(|f| &**f as &dyn VectorField).collect();
    let lie = LieAlgebra::new(HallBasis::new(f.len(), order).map_err(script_error)?)
        .map_err(script_error)?;
    let steering = strata_core::lie::steer(
        &f,
        &lie,
        &nalgebra::DVector::from_vec(x0),
        &nalgebra::DVector::from_vec(xg),
        &options,
    )
    .map_err(script_error)?;
    let end = steering
        .passes
        .last()
        .map(|p| p.reached.iter().copied().collect())
        .unwrap_or_else(|| start.iter().filter_map(|d| d.as_float().ok()).collect());
    let pieces = steering
        .pieces()
        .iter()
        .map(|p| {
            let mut m = Map::new();
            m.insert("field".into(), s.fields[p.field].name.clone().into());
            m.insert("time".into(), p.time.into());
            Dynamic::from_map(m)
        })
        .collect();
    Ok(GaitRef {
        pieces: Rc::new(pieces),
        errors: Rc::new(steering.errors()),
        end: Rc::new(end),
        mode_changes: 0,
    })
}

fn stratified(m: &Map) -> Fallible<StrataRef> {
    check_keys(
        m,
        "stratified",
        &["names", "contacts", "fields", "switches"],
    )?;
    let list = |key: &str| -> Fallible<Array> {
        m.get(key)
            .and_then(|v| v.read_lock::<Array>().map(|a| a.clone()))
            .ok_or_else(|| script_error(format!("stratified: `{key}` must be an array")))
    };
    let names: Vec<String> = list("names")?
        .iter()
        .map(|d| {
            d.clone().into_string().map_err(|_| {
                script_error("stratified: `names` are the state's coordinates, as strings")
            })
        })
        .collect::<Fallible<_>>()?;
    let coordinate = |name: &str, what: &str| -> Fallible<usize> {
        names.iter().position(|n| n == name).ok_or_else(|| {
            script_error(format!(
                "{what}: `{name}` is not one of the state's coordinates {names:?}"
            ))
        })
    };
    let mut contacts = Vec::new();
    for (i, c) in list("contacts")?.iter().enumerate() {
        let c = c
            .read_lock::<Map>()
            .ok_or_else(|| script_error(format!("contacts[{i}]: expected #{{ name, gap }}")))?;
        check_keys(&c, "contact", &["name", "gap"])?;
        let get = |k: &str| -> Fallible<String> {
            c.get(k)
                .and_then(|v| v.clone().into_string().ok())
                .ok_or_else(|| script_error(format!("contacts[{i}].{k}: expected a string")))
        };
        let name = get("name")?;
        let gap = coordinate(&get("gap")?, &format!("contact `{name}`"))?;
        contacts.push(Contact { name, gap });
    }
    let contact = |name: &str, what: &str| -> Fallible<usize> {
        contacts
            .iter()
            .position(|c| c.name == name)
            .ok_or_else(|| script_error(format!("{what}: `{name}` is not a contact")))
    };
    let mut members = Vec::new();
    for (i, f) in list("fields")?.iter().enumerate() {
        let f = f.read_lock::<Map>().ok_or_else(|| {
            script_error(format!(
                "fields[{i}]: expected #{{ field, stratum: [contacts] }}"
            ))
        })?;
        check_keys(&f, "field", &["field", "stratum"])?;
        let field = f
            .get("field")
            .and_then(|v| v.read_lock::<FieldRef>().map(|x| x.clone()))
            .ok_or_else(|| script_error(format!("fields[{i}].field: expected a Field")))?;
        let on = f
            .get("stratum")
            .and_then(|v| v.read_lock::<Array>().map(|a| a.clone()))
            .ok_or_else(|| {
                script_error(format!(
                    "fields[{i}].stratum: the contacts active while it flows, an array of names"
                ))
            })?;
        let mut stratum = Vec::new();
        for c in on.iter() {
            let name = c.clone().into_string().map_err(|_| {
                script_error(format!("fields[{i}].stratum: contact names, as strings"))
            })?;
            stratum.push(contact(&name, &format!("field `{}`", field.name))?);
        }
        stratum.sort_unstable();
        stratum.dedup();
        members.push((field, stratum));
    }
    let switches = fields_of(&list("switches")?, "switches")?;
    let n = names.len();
    if let Some((f, _)) = members.iter().find(|(f, _)| f.dim != n) {
        return Err(script_error(format!(
            "field `{}` is on R^{}, the state has {n} coordinates",
            f.name, f.dim
        )));
    }
    Ok(StrataRef {
        names: Rc::new(names),
        contacts: Rc::new(contacts),
        members: Rc::new(members),
        switches: Rc::new(switches),
    })
}

/// The core system, its fields calling the script's closures.
fn core_system<'a>(ctx: &'a NativeCallContext<'a>, s: &'a StrataRef) -> StratifiedSystem<'a> {
    StratifiedSystem {
        names: s.names.to_vec(),
        contacts: s.contacts.to_vec(),
        members: s
            .members
            .iter()
            .map(|(f, stratum)| Member {
                field: scripted(ctx, f),
                stratum: stratum.clone(),
            })
            .collect(),
        switches: s.switches.iter().map(|f| scripted(ctx, f)).collect(),
    }
}

/// What `check` found: decoupling and stratified controllability, readable in the REPL.
#[derive(Clone)]
pub struct CheckRef(pub(super) Rc<strata_core::lie::Report>);

impl std::fmt::Display for CheckRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = &self.0;
        if r.coupled.is_empty() {
            writeln!(
                f,
                "decoupled: every switching field commutes with every other field"
            )?;
        } else {
            writeln!(f, "not decoupled:")?;
            for c in &r.coupled {
                writeln!(f, "  [{}, {}] = {:.3e}", c.switch, c.field, c.norm)?;
            }
        }
        for (names, rank) in &r.strata {
            writeln!(f, "stratum {names:?}: rank {rank} of {}", r.dim)?;
        }
        write!(
            f,
            "all fields: rank {}; with brackets: {} of {}{}; {}",
            r.stacked,
            r.with_brackets,
            r.dim,
            if r.needed.is_empty() {
                String::new()
            } else {
                format!(", needing {}", r.needed.join(", "))
            },
            if r.controllable() {
                "stratified controllable"
            } else {
                "not stratified controllable"
            }
        )
    }
}

fn check(ctx: &NativeCallContext, s: &StrataRef, x: &Array, m: &Map) -> Fallible<CheckRef> {
    check_keys(m, "check", &["order", "tol"])?;
    let order = match m.get("order") {
        Some(v) => whole(v, "check `order`", ORDER)? as usize,
        None => 2,
    };
    let tol = opt_num(m, "tol", 1e-9)?;
    let x = state(x, s.names.len(), "check")?;
    let sys = core_system(ctx, s);
    let r = sys.check(&x, order, tol).map_err(script_error)?;
    Ok(CheckRef(Rc::new(r)))
}

/// A check's report as a script map.
fn report_map(r: &strata_core::lie::Report) -> Map {
    let mut out = Map::new();
    let coupled: Array = r
        .coupled
        .iter()
        .map(|c| format!("[{}, {}] = {:.3e}", c.switch, c.field, c.norm).into())
        .collect();
    out.insert("coupled".into(), coupled.into());
    let strata: Array = r
        .strata
        .iter()
        .map(|(names, rank)| {
            let mut m = Map::new();
            let names: Array = names.iter().map(|n| n.clone().into()).collect();
            m.insert("contacts".into(), names.into());
            m.insert("rank".into(), (*rank as i64).into());
            Dynamic::from_map(m)
        })
        .collect();
    out.insert("strata".into(), strata.into());
    out.insert("stacked".into(), (r.stacked as i64).into());
    out.insert("with_brackets".into(), (r.with_brackets as i64).into());
    let needed: Array = r.needed.iter().map(|n| n.clone().into()).collect();
    out.insert("needed".into(), needed.into());
    out.insert("dim".into(), (r.dim as i64).into());
    out.insert("controllable".into(), r.controllable().into());
    out
}

fn strata_plan(
    ctx: &NativeCallContext,
    s: &StrataRef,
    start: &Array,
    goal: &Array,
    m: &Map,
) -> Fallible<GaitRef> {
    let (order, options, lift) = steer_options(m, "plan")?;
    let n = s.names.len();
    let (x0, xg) = (state(start, n, "start")?, state(goal, n, "goal")?);
    let sys = core_system(ctx, s);
    let g = sys
        .plan(
            &nalgebra::DVector::from_vec(x0),
            &nalgebra::DVector::from_vec(xg),
            order,
            lift,
            &options,
        )
        .map_err(script_error)?;
    let pieces = g
        .pieces
        .iter()
        .map(|p| {
            let mut m = Map::new();
            let name = match (p.field, p.contact) {
                (Some(f), _) => s.members[f].0.name.clone(),
                (None, Some(c)) => format!(
                    "{} {}",
                    if p.time > 0.0 { "lift" } else { "lower" },
                    s.contacts[c].name
                ),
                (None, None) => String::new(),
            };
            m.insert("field".into(), name.into());
            m.insert("time".into(), p.time.into());
            let on: Array = p
                .stratum
                .iter()
                .map(|&c| s.contacts[c].name.clone().into())
                .collect();
            m.insert("stratum".into(), on.into());
            Dynamic::from_map(m)
        })
        .collect();
    Ok(GaitRef {
        pieces: Rc::new(pieces),
        errors: Rc::new(g.errors),
        end: Rc::new(g.end.iter().copied().collect()),
        mode_changes: g.mode_changes,
    })
}

/// A jet from arithmetic, or an error where it is not finite (a root of a negative
/// number, a division by zero).
fn finite(j: Jet, op: &str) -> Fallible<Jet> {
    if (0..1usize << j.order()).all(|s| j.coefficient(s).is_finite()) {
        Ok(j)
    } else {
        Err(script_error(format!(
            "`{op}` on a field's numbers gives no finite value"
        )))
    }
}

/// Arithmetic on jets (numbers carrying derivatives), so that a field's closure runs on
/// them: documented once per operator.
fn register_jets(reg: &mut Registry<'_>) {
    reg.engine().register_type_with_name::<Jet>("Jet");
    macro_rules! op {
        ($op:literal, $sig:literal, $f:expr) => {{
            let f: fn(&Jet, &Jet) -> Jet = $f;
            reg.doc($sig, "Arithmetic on the numbers a field's closure is given when its brackets are taken (they carry derivatives); with plain numbers on either side.")
                .register_fn($op, move |a: Jet, b: Jet| finite(f(&a, &b), $op))
                .register_fn($op, move |a: Jet, b: f64| finite(f(&a, &Jet::constant(b)), $op))
                .register_fn($op, move |a: f64, b: Jet| finite(f(&Jet::constant(a), &b), $op))
                .register_fn($op, move |a: Jet, b: i64| finite(f(&a, &Jet::constant(b as f64)), $op))
                .register_fn($op, move |a: i64, b: Jet| finite(f(&Jet::constant(a as f64), &b), $op));
        }};
    }
    op!("+", "+(a: Jet, b: Jet) -> Jet", |a, b| a + b);
    op!("-", "-(a: Jet, b: Jet) -> Jet", |a, b| a - b);
    op!("*", "*(a: Jet, b: Jet) -> Jet", |a, b| a * b);
    op!("/", "/(a: Jet, b: Jet) -> Jet", |a, b| a / b);
    // Comparisons compare the values: a piecewise field takes the branch its state is on
    // (its derivatives are that branch's, exact away from the switch).
    macro_rules! compare {
        ($op:literal, $sig:literal, $f:expr) => {{
            let f: fn(f64, f64) -> bool = $f;
            reg.doc($sig, "A comparison of a field's numbers by their values.")
                .register_fn($op, move |a: Jet, b: Jet| f(a.value(), b.value()))
                .register_fn($op, move |a: Jet, b: f64| f(a.value(), b))
                .register_fn($op, move |a: f64, b: Jet| f(a, b.value()))
                .register_fn($op, move |a: Jet, b: i64| f(a.value(), b as f64))
                .register_fn($op, move |a: i64, b: Jet| f(a as f64, b.value()));
        }};
    }
    compare!("<", "<(a: Jet, b: Jet) -> bool", |a, b| a < b);
    compare!(">", ">(a: Jet, b: Jet) -> bool", |a, b| a > b);
    compare!("<=", "<=(a: Jet, b: Jet) -> bool", |a, b| a <= b);
    compare!(">=", ">=(a: Jet, b: Jet) -> bool", |a, b| a >= b);
    compare!("==", "==(a: Jet, b: Jet) -> bool", |a, b| a == b);
    compare!("!=", "!=(a: Jet, b: Jet) -> bool", |a, b| a != b);
    reg.doc("-(a: Jet) -> Jet", "The opposite of a field's number.")
        .register_fn("-", |a: Jet| -a);
    reg.doc(
        "**(a: Jet, p: float) -> Jet",
        "A field's number to a power (an integer or a float).",
    )
    .register_fn("**", |a: Jet, p: f64| finite(a.powf(p), "**"))
    .register_fn("**", |a: Jet, p: i64| finite(a.powf(p as f64), "**"));
    for (name, sig, f) in [
        ("sin", "sin(a: Jet) -> Jet", Jet::sin as fn(&Jet) -> Jet),
        ("cos", "cos(a: Jet) -> Jet", Jet::cos),
        ("exp", "exp(a: Jet) -> Jet", Jet::exp),
        ("sqrt", "sqrt(a: Jet) -> Jet", Jet::sqrt),
    ] {
        reg.doc(
            sig,
            "The function of a field's number, its derivatives carried.",
        )
        .register_fn(name, move |a: Jet| finite(f(&a), name));
    }
    // Rhai's own functions of plain numbers, so that a static check of a call with a
    // number is not held to the Jet overloads above.
    for sig in [
        "sin(x: number) -> float",
        "cos(x: number) -> float",
        "exp(x: number) -> float",
        "sqrt(x: number) -> float",
    ] {
        reg.doc(sig, "Rhai's function of a number (an integer or a float).");
    }
    reg.doc("to_string(a: Jet) -> string", "A field's number's value.")
        .register_fn("to_string", |a: &mut Jet| format!("{}", a.value()));
}

pub(super) fn register(reg: &mut Registry<'_>) {
    reg.engine()
        .register_type_with_name::<FieldRef>("Field")
        .register_type_with_name::<SystemRef>("System")
        .register_type_with_name::<StrataRef>("StratifiedSystem")
        .register_type_with_name::<GaitRef>("Gait");
    reg.section("Stratified systems: vector fields, brackets, gaits");
    register_jets(reg);
    reg.doc("field(name: string, dim: int, f: closure) -> Field", "A vector field on R^dim: `f` takes the state (an array of `dim` numbers) and returns its velocity. Brackets run the closure on numbers that carry their derivatives: with only + − * /, `**`, `sin`, `cos`, `exp`, `sqrt` and comparisons (of the values) its brackets are exact at any depth; a closure that needs another function is differentiated by central differences (each coordinate's step ∛ε · max(1, |x|)), good for brackets one deep (`order` 2).")
        .register_fn("field", |name: &str, dim: i64, f: FnPtr| field(name, dim, f));
    reg.doc("hall_basis(m: int, order: int) -> array", "The P. Hall basis of the free Lie algebra on `m` generators to degree `order`, as brackets written `X1`, `[X1,X2]`, `[X1,[X1,X2]]`, ...: by degree, Witt's formula's count of each (m = 2: 2, 1, 2, 3, 6, 9).")
        .register_fn("hall_basis", |m: i64, order: i64| -> Fallible<Array> {
            let range = strata_core::bounds::Range::closed(1.0, 1e6, "");
            let m = whole(&Dynamic::from_int(m), "hall_basis `m`", range)? as usize;
            let order = whole(&Dynamic::from_int(order), "hall_basis `order`", ORDER)? as usize;
            let b = HallBasis::new(m, order).map_err(script_error)?;
            Ok((0..b.len()).map(|i| b.text(i).into()).collect())
        });
    reg.doc(
        "system(fields: array) -> System",
        "The driftless system ẋ = Σ u_i · fields[i] (each field at x): generator `X{i+1}` is `fields[i]`.",
    )
    .register_fn("system", |a: Array| -> Fallible<SystemRef> {
        Ok(SystemRef {
            fields: Rc::new(fields_of(&a, "system")?),
        })
    });
    reg.doc("system.bracket(element: string, x: array) -> array", "The value at `x` of a P. Hall basis element of the system's fields, written as `hall_basis` writes it (`[X1,X2]`).")
        .register_fn("bracket", |ctx: NativeCallContext, s: &mut SystemRef, text: &str, x: Array| -> Fallible<Array> {
            let n = s.fields[0].dim;
            let x = state(&x, n, "bracket")?;
            let (basis, w) = element(text, s.fields.len())?;
            let owned: Vec<Box<dyn VectorField + '_>> = s.fields.iter().map(|f| scripted(&ctx, f)).collect();
            let f: Vec<&dyn VectorField> = owned.iter().map(|f| &**f as &dyn VectorField).collect();
            let (v, _) = bracket(&f, &basis, w, &x).map_err(script_error)?;
            Ok(to_array(v.as_slice()))
        });
    reg.doc("system.rank(x: array, order: int) -> int", "The rank at `x` of the fields and their brackets to `order` (SVD, singular values under max(n, p) · σ_max · 1e-10 count as zero): the state's dimension where the system is controllable (LARC).")
        .register_fn("rank", |ctx: NativeCallContext, s: &mut SystemRef, x: Array, order: i64| -> Fallible<i64> {
            let x = state(&x, s.fields[0].dim, "rank")?;
            let order = whole(&Dynamic::from_int(order), "rank `order`", ORDER)? as usize;
            let basis = HallBasis::new(s.fields.len(), order).map_err(script_error)?;
            let owned: Vec<Box<dyn VectorField + '_>> = s.fields.iter().map(|f| scripted(&ctx, f)).collect();
            let f: Vec<&dyn VectorField> = owned.iter().map(|f| &**f as &dyn VectorField).collect();
            let cols = (0..basis.len())
                .map(|w| bracket(&f, &basis, w, &x).map(|(v, _)| v))
                .collect::<strata_core::Result<Vec<_>>>()
                .map_err(script_error)?;
            Ok(rank(&cols).rank as i64)
        });
    reg.doc("system.plan(start: array, goal: array, options: map) -> Gait", "Steer from `start` to `goal` (Lafferriere and Sussmann): the extended system with one input per bracket that raises the rank follows the straight line, its inputs become backward P. Hall coordinates, each a flow of a field (a bracket by its commutator sequence), executed and planned again from where they end. Options: `order` (of the brackets, [1, 8], default 2), `tol` (stop under this error, default 1e-10), `passes` ([1, 50], default 8).")
        .register_fn("plan", |ctx: NativeCallContext, s: &mut SystemRef, a: Array, b: Array, m: Map| system_plan(&ctx, s, &a, &b, &m));
    reg.doc("stratified(spec: map) -> StratifiedSystem", "A stratified system: `#{ names: [coordinates], contacts: [#{ name, gap }] (contact `name` is active where coordinate `gap` is 0), fields: [#{ field, stratum: [contacts active while it flows] }] (the planner's generators, in order), switches: [one Field per contact, lifting it] }`.")
        .register_fn("stratified", |m: Map| stratified(&m));
    reg.doc("stratified.check(x: array, options: map) -> CheckReport", "Decoupling and stratified controllability at `x` (every gap 0): `coupled` (the switching fields' brackets with other fields that do not vanish, with their norms), `strata` (per stratum, the rank on the bottom stratum's coordinates of its own fields and brackets), `stacked` (all fields, no brackets), `with_brackets`, `needed` (the brackets the full rank needs), `dim`, `controllable`; printed, a readable report. Options: `order` (default 2), `tol` (on a bracket's norm, default 1e-9).")
        .register_fn("check", |ctx: NativeCallContext, s: &mut StrataRef, x: Array, m: Map| check(&ctx, s, &x, &m));
    reg.engine()
        .register_type_with_name::<CheckRef>("CheckReport");
    for (key, doc) in [
        ("coupled", "check_report.coupled: array|The switching fields' brackets with other fields that do not vanish, as `[switch, field] = norm`."),
        ("strata", "check_report.strata: array|Per stratum: #{ contacts, rank } (the rank on the bottom stratum's coordinates of its own fields and brackets)."),
        ("stacked", "check_report.stacked: int|The rank of all fields, no brackets."),
        ("with_brackets", "check_report.with_brackets: int|The rank of all fields and their brackets to the order."),
        ("needed", "check_report.needed: array|The brackets the full rank needs."),
        ("dim", "check_report.dim: int|The bottom stratum's dimension."),
        ("controllable", "check_report.controllable: bool|Decoupled, and of full rank with brackets: stratified controllable."),
    ] {
        let (sig, text) = doc.split_once('|').unwrap_or((doc, ""));
        reg.doc(sig, text).register_get(key, move |c: &mut CheckRef| {
            report_map(&c.0).get(key).cloned().unwrap_or(Dynamic::UNIT)
        });
    }
    reg.doc("to_string(check_report: CheckReport) -> string", "The report as the REPL prints it: decoupled or the brackets that fail with their norms, each stratum's rank, the stacked rank with brackets and those needed, controllable or not.")
        .register_fn("to_string", |c: &mut CheckRef| c.to_string());
    reg.doc("stratified.plan(start: array, goal: array, options: map) -> Gait", "The gait from `start` to `goal` (every gap 0): steered on the bottom stratum as `system.plan` steers, each field's flows on its stratum, between strata the next stratum's contacts lowered then the last one's lifted (each switching field flowing `lift` long, default 0.05), every contact lowered at the end. Options as `system.plan`, and `lift`.")
        .register_fn("plan", |ctx: NativeCallContext, s: &mut StrataRef, a: Array, b: Array, m: Map| strata_plan(&ctx, s, &a, &b, &m));
    reg.doc("gait.pieces: array", "Each flow in order: #{field (its name, or `lift C` / `lower C` for a switch), time (signed, s), stratum (the contacts active while it flows, for a stratified system: a contact being lowered is not yet)}.")
        .register_get("pieces", |g: &mut GaitRef| (*g.pieces).clone());
    reg.doc(
        "gait.errors: array",
        "The distance from the goal after each pass.",
    )
    .register_get("errors", |g: &mut GaitRef| to_array(&g.errors));
    reg.doc("gait.end: array", "Where the gait ends.")
        .register_get("end", |g: &mut GaitRef| to_array(&g.end));
    reg.doc("gait.mode_changes: int", "Changes of stratum, from the start's (every contact active) into each piece's (0 for a driftless system).")
        .register_get("mode_changes", |g: &mut GaitRef| g.mode_changes as i64);
    reg.doc(
        "to_string(gait: Gait) -> string",
        "`Gait: N pieces, M mode changes, errors per pass [...]`.",
    )
    .register_fn("to_string", |g: &mut GaitRef| {
        let e: Vec<String> = g.errors.iter().map(|e| format!("{e:.3e}")).collect();
        format!(
            "Gait: {} pieces, {} mode changes, errors per pass [{}]",
            g.pieces.len(),
            g.mode_changes,
            e.join(", ")
        )
    });
    reg.doc("to_string(field: Field) -> string", "`Field(name on R^n)`.")
        .register_fn("to_string", |f: &mut FieldRef| {
            format!("Field({} on R^{})", f.name, f.dim)
        });
}
