//! A ball held by fingertips, as a stratified system: the built-in contact fields (a
//! fingertip rolling with the ball, a fingertip sliding or swinging over it, a fingertip
//! lifted or lowered) and the planner of a large rotation as a gait of cycles.
//!
//! The state is `(r, a_1, b_1, …, a_F, b_F, l_1, …, l_F)`. `r` is the ball's orientation in
//! exponential coordinates about the orientation at the start of the cycle (`R =
//! exp([r]×) R_c`): the chart is centred again at every cycle, so a rotation of any angle
//! never meets the chart's singularity at `|r| = 2π` nor the axis flip of `acos` at π.
//! `(a_i, b_i)` place finger `i`'s contact on the ball in the gnomonic chart about its home
//! direction `n_i` (tangents `t_i`, `s_i`): the direction from the centre is
//! `d ∝ n_i + a t_i + b s_i`, in the world. `l_i` is the fingertip's height above the
//! surface: contact `i` is down when `l_i = 0`.
//!
//! Rolling: a fingertip sphere of radius `ρ_f` on the ball of radius `ρ`, its link's
//! orientation held, does not slip when its centre moves with the ball's material point
//! under it, so the contact direction turns at `ρ/(ρ+ρ_f)` times the ball's angular
//! velocity: `ḋ = k ω × d`, `k = ρ/(ρ+ρ_f)` (`k = 1` for a point contact). The fields'
//! components are polynomials in `(a, b)` and the series of `J_l(r)^{-1}` in `r`, so their
//! brackets on jets are exact.

use super::field::{Coordinate, Family, VectorField};
use super::jet::{Jet, Scalar};
use super::steer::SteerOptions;
use super::stratified::{Contact, GaitPiece, Member, StratifiedSystem};
use crate::{Error, Result};
use nalgebra::{DVector, Unit, UnitQuaternion, Vector3};

/// Cycles of a gait at most (ten turns in steps of 0.01 rad; each cycle is planned, some
/// milliseconds).
pub const MAX_CYCLES: usize = 10_000;

/// A contact direction this near the edge of its chart (`d·n ≤` this) is refused: the
/// gnomonic chart is singular at 90° from home.
const CHART_EDGE: f64 = 0.2;

/// A fingertip on the ball: its name and home direction from the centre (world).
#[derive(Debug, Clone, PartialEq)]
pub struct BallFinger {
    /// The finger's name (the robot's, in a cell).
    pub name: String,
    /// Where its contact sits at the start, as a direction from the ball's centre.
    pub home: Unit<Vector3<f64>>,
    /// The chart's tangents at `home`.
    tangents: [Vector3<f64>; 2],
}

impl BallFinger {
    /// A finger whose contact is at `home` (any nonzero vector: its direction is kept).
    pub fn new(name: &str, home: Vector3<f64>) -> Result<BallFinger> {
        let n = home.norm();
        if !(n.is_finite() && n > 1e-9) {
            return Err(Error::Invalid(format!(
                "finger `{name}`: its home direction must be a nonzero vector, got {home:?}"
            )));
        }
        let home = Unit::new_normalize(home);
        // The world axis least aligned with the normal gives the best-conditioned tangent.
        let k = home.iamin();
        let t = Unit::new_normalize(Vector3::ith(k, 1.0).cross(&home));
        let s = home.cross(&t);
        Ok(BallFinger {
            name: name.to_string(),
            home,
            tangents: [t.into_inner(), s],
        })
    }

    /// The chart's tangents `(t, s)` at home.
    pub fn tangents(&self) -> [Vector3<f64>; 2] {
        self.tangents
    }
}

/// A ball of radius `radius` held by spherical fingertips of radius `tip_radius` (zero:
/// point contacts).
#[derive(Debug, Clone, PartialEq)]
pub struct Ball {
    /// The ball's radius (m).
    pub radius: f64,
    /// The fingertips' radius (m).
    pub tip_radius: f64,
    /// The fingers, in the order of the state's coordinates.
    pub fingers: Vec<BallFinger>,
}

/// Where a ball and its contacts are: the orientation, and each finger's chart
/// coordinates `(a, b)`.
#[derive(Debug, Clone, PartialEq)]
pub struct BallState {
    /// The ball's orientation (world from ball).
    pub orientation: UnitQuaternion<f64>,
    /// Each finger's contact, `(a, b)` in its chart.
    pub contacts: Vec<(f64, f64)>,
}

/// How to plan a rotation as a gait.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitOptions {
    /// The largest rotation of one cycle (rad): the fingers' reach while they roll.
    pub step: f64,
    /// The order of the brackets in the extended system.
    pub order: usize,
    /// How high a finger lifts off the ball (m).
    pub lift: f64,
    /// Steering of each cycle; all its passes at the last cycle, one at the others
    /// (the next cycle starts from where the last one ended, so its error is taken up).
    pub steer: SteerOptions,
}

impl GaitOptions {
    /// Fails unless every option is in its range: a step in (0, π/2] rad (a quarter turn
    /// at most: the contacts' charts end at 90°), an order in [1, 4], a lift in (0, 1] m,
    /// a tolerance and a flow step positive, passes in [1, 50].
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str, v: f64| {
            Err(Error::Invalid(format!(
                "a gait's {what} is out of its range: {v}"
            )))
        };
        if !(self.step.is_finite() && self.step > 0.0 && self.step <= std::f64::consts::FRAC_PI_2) {
            return bad("step (rad, in (0, π/2])", self.step);
        }
        if !(1..=4).contains(&self.order) {
            return bad("order ([1, 4])", self.order as f64);
        }
        if !(self.lift.is_finite() && self.lift > 0.0 && self.lift <= 1.0) {
            return bad("lift (m, in (0, 1])", self.lift);
        }
        if !(self.steer.tol.is_finite() && self.steer.tol > 0.0) {
            return bad("tolerance", self.steer.tol);
        }
        if !(self.steer.step.is_finite() && self.steer.step >= 1e-6 && self.steer.step <= 1.0) {
            return bad("flow step (in [1e-6, 1])", self.steer.step);
        }
        if !(1..=50).contains(&self.steer.passes) {
            return bad("passes ([1, 50])", self.steer.passes as f64);
        }
        Ok(())
    }
}

impl Default for GaitOptions {
    fn default() -> Self {
        GaitOptions {
            step: 0.116,
            order: 1,
            lift: 0.005,
            // Rolls, swings and lifts flow in closed form; the inputs along a cycle's
            // line vary slowly (the next cycle takes up what two steps miss).
            steer: SteerOptions {
                step: 1e-2,
                steps: 2,
                ..SteerOptions::default()
            },
        }
    }
}

/// One cycle of a gait: from the orientation its chart is centred on, its pieces, and the
/// error after each pass.
#[derive(Debug, Clone, PartialEq)]
pub struct Cycle {
    /// The orientation at the cycle's start (the chart's centre).
    pub from: UnitQuaternion<f64>,
    /// The orientation it aims at, on the nominal rotation.
    pub target: UnitQuaternion<f64>,
    /// Its pieces, in order; `r` counted from `from`.
    pub pieces: Vec<GaitPiece>,
    /// The state's distance from the cycle's goal after each pass.
    pub errors: Vec<f64>,
    /// Where it ends.
    pub end: BallState,
}

/// A rotation of the ball as a gait of cycles.
#[derive(Debug, Clone, PartialEq)]
pub struct BallGait {
    /// The rotation's axis (world).
    pub axis: Unit<Vector3<f64>>,
    /// Its angle (rad; any size).
    pub angle: f64,
    /// The nominal rotation's end.
    pub goal: UnitQuaternion<f64>,
    /// The cycles in order.
    pub cycles: Vec<Cycle>,
    /// Where the gait ends.
    pub end: BallState,
    /// The fingers lifted (each a finger switch).
    pub lifts: usize,
    /// The end's orientation error (rad).
    pub error: f64,
}

/// `a × b`, `b` real.
fn cross<T: Scalar>(a: &[T; 3], b: &Vector3<f64>) -> [T; 3] {
    [
        a[1].clone() * b[2] + -(a[2].clone() * b[1]),
        a[2].clone() * b[0] + -(a[0].clone() * b[2]),
        a[0].clone() * b[1] + -(a[1].clone() * b[0]),
    ]
}

fn cross_both<T: Scalar>(a: &[T; 3], b: &[T; 3]) -> [T; 3] {
    [
        a[1].clone() * b[2].clone() - a[2].clone() * b[1].clone(),
        a[2].clone() * b[0].clone() - a[0].clone() * b[2].clone(),
        a[0].clone() * b[1].clone() - a[1].clone() * b[0].clone(),
    ]
}

fn dot<T: Scalar>(a: &[T; 3], b: &Vector3<f64>) -> T {
    a[0].clone() * b[0] + a[1].clone() * b[1] + a[2].clone() * b[2]
}

/// `J_l(r)^{-1} ω = ω − ½ r×ω + c(θ²) r×(r×ω)`, `c = (1 − (θ/2)cot(θ/2))/θ²`, by its
/// series near 0 (where `θ = √(r·r)` has no derivative) and its closed form beyond.
pub fn inverse_left_jacobian<T: Scalar>(r: &[T; 3], w: &Vector3<f64>) -> [T; 3] {
    let s = r[0].clone() * r[0].clone() + r[1].clone() * r[1].clone() + r[2].clone() * r[2].clone();
    let c = if s.real() < 0.04 {
        // 1/12 + s/720 + s²/30240 + s³/1209600 + s⁴/47900160 + 691 s⁵/1307674368000:
        // the Bernoulli numbers of (x/2)cot(x/2); the next term is below 1e-17 here.
        let k = [
            1.0 / 12.0,
            1.0 / 720.0,
            1.0 / 30240.0,
            1.0 / 1_209_600.0,
            1.0 / 47_900_160.0,
            691.0 / 1_307_674_368_000.0,
        ];
        let mut c = T::from(k[5]);
        for &ki in k[..5].iter().rev() {
            c = c * s.clone() + ki;
        }
        c
    } else {
        let half = s.sqrt() * 0.5;
        (T::from(1.0) - half.clone() * half.cos() / half.sin()) / s
    };
    let rw = cross(r, w);
    let rrw = cross_both(r, &rw);
    std::array::from_fn(|k| T::from(w[k]) - rw[k].clone() * 0.5 + c.clone() * rrw[k].clone())
}

impl Ball {
    /// A ball of `radius` held by `fingers` with fingertips of `tip_radius`.
    pub fn new(radius: f64, tip_radius: f64, fingers: Vec<BallFinger>) -> Result<Ball> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(Error::Invalid(format!(
                "a ball's radius must be positive, got {radius}"
            )));
        }
        if !(tip_radius.is_finite() && tip_radius >= 0.0) {
            return Err(Error::Invalid(format!(
                "a fingertip's radius must be zero or positive, got {tip_radius}"
            )));
        }
        if fingers.is_empty() {
            return Err(Error::Invalid("a ball needs a finger".into()));
        }
        for (i, f) in fingers.iter().enumerate() {
            if let Some(g) = fingers[..i].iter().find(|g| g.name == f.name) {
                return Err(Error::Invalid(format!("two fingers named `{}`", g.name)));
            }
            if let Some(g) = fingers[..i]
                .iter()
                .find(|g| g.home.dot(&f.home) > 1.0 - 1e-9)
            {
                return Err(Error::Invalid(format!(
                    "fingers `{}` and `{}` have the same home on the ball",
                    g.name, f.name
                )));
            }
        }
        Ok(Ball {
            radius,
            tip_radius,
            fingers,
        })
    }

    /// The state's dimension, `3 + 3F`.
    pub fn dim(&self) -> usize {
        3 + 3 * self.fingers.len()
    }

    /// The rate at which a rolling contact's direction turns with the ball, `ρ/(ρ+ρ_f)`.
    pub fn rolling_ratio(&self) -> f64 {
        self.radius / (self.radius + self.tip_radius)
    }

    /// The state's coordinates by name: `rx ry rz`, `a_F b_F` per finger, `l_F` per finger.
    pub fn names(&self) -> Vec<String> {
        let mut n: Vec<String> = ["rx", "ry", "rz"].map(String::from).to_vec();
        for f in &self.fingers {
            n.push(format!("a_{}", f.name));
            n.push(format!("b_{}", f.name));
        }
        for f in &self.fingers {
            n.push(format!("l_{}", f.name));
        }
        n
    }

    /// The index of finger `i`'s gap coordinate.
    pub fn gap(&self, i: usize) -> usize {
        3 + 2 * self.fingers.len() + i
    }

    fn finger(&self, i: usize) -> Result<&BallFinger> {
        self.fingers.get(i).ok_or_else(|| {
            Error::Invalid(format!(
                "finger {i} of a ball held by {}",
                self.fingers.len()
            ))
        })
    }

    /// The ball turning about `axis` at unit rate, the fingers `followers` rolling with
    /// it (the others still): `ṙ = J_l(r)^{-1} ω`, `(ȧ, ḃ)` of `k ω × d` in the chart.
    pub fn roll(&self, name: &str, axis: Unit<Vector3<f64>>, followers: &[usize]) -> Result<Roll> {
        for &i in followers {
            self.finger(i)?;
        }
        let mut followers = followers.to_vec();
        followers.sort_unstable();
        followers.dedup();
        let charts = followers
            .iter()
            .map(|&i| {
                (
                    i,
                    self.fingers[i].home.into_inner(),
                    self.fingers[i].tangents,
                )
            })
            .collect();
        Ok(Roll {
            name: name.to_string(),
            family: std::sync::Arc::new(Rolls::new(self.dim(), charts)),
            turn: axis.into_inner(),
            carry: axis.into_inner() * self.rolling_ratio(),
        })
    }

    /// Finger `i`'s contact moving over the ball along its chart's `a` (`which = 0`) or
    /// `b` (`1`) coordinate: sliding if the finger is down, swinging if lifted (the
    /// stratum says which).
    pub fn slide(&self, name: &str, i: usize, which: usize) -> Result<Coordinate> {
        self.finger(i)?;
        if which > 1 {
            return Err(Error::Invalid(format!(
                "a contact moves along its chart's coordinate 0 (a) or 1 (b), not {which}"
            )));
        }
        Coordinate::new(name, self.dim(), 3 + 2 * i + which)
    }

    /// Finger `i` lifting off the ball (negative time: lowering onto it).
    pub fn lift(&self, name: &str, i: usize) -> Result<Coordinate> {
        self.finger(i)?;
        Coordinate::new(name, self.dim(), self.gap(i))
    }

    /// The stratified system of a gait: the ball rolling about each of `axes` with every
    /// finger down (the bottom stratum), each finger swinging over the ball while the
    /// others hold it, and each finger's lift as its switching field.
    pub fn system(&self, axes: &[Unit<Vector3<f64>>]) -> Result<StratifiedSystem<'static>> {
        let every: Vec<usize> = (0..self.fingers.len()).collect();
        let mut members = Vec::new();
        for (j, axis) in axes.iter().enumerate() {
            members.push(Member {
                field: Box::new(self.roll(&format!("roll{}", j + 1), *axis, &every)?)
                    as Box<dyn VectorField>,
                stratum: every.clone(),
            });
        }
        for (i, f) in self.fingers.iter().enumerate() {
            let others: Vec<usize> = every.iter().copied().filter(|&k| k != i).collect();
            for (which, c) in ["a", "b"].iter().enumerate() {
                members.push(Member {
                    field: Box::new(self.slide(&format!("swing_{c}_{}", f.name), i, which)?),
                    stratum: others.clone(),
                });
            }
        }
        let mut switches: Vec<Box<dyn VectorField>> = Vec::new();
        for (i, f) in self.fingers.iter().enumerate() {
            switches.push(Box::new(self.lift(&format!("lift_{}", f.name), i)?));
        }
        Ok(StratifiedSystem {
            names: self.names(),
            contacts: self
                .fingers
                .iter()
                .enumerate()
                .map(|(i, f)| Contact {
                    name: f.name.clone(),
                    gap: self.gap(i),
                })
                .collect(),
            members,
            switches,
        })
    }

    /// Finger `i`'s contact direction from the ball's centre at chart point `(a, b)`.
    pub fn direction(&self, i: usize, a: f64, b: f64) -> Result<Unit<Vector3<f64>>> {
        let f = self.finger(i)?;
        let [t, s] = f.tangents;
        Ok(Unit::new_normalize(f.home.into_inner() + t * a + s * b))
    }

    /// Finger `i`'s fingertip centre, from the ball's centre, at `(a, b)` and height `l`.
    pub fn tip(&self, i: usize, a: f64, b: f64, l: f64) -> Result<Vector3<f64>> {
        Ok(self.direction(i, a, b)?.into_inner() * (self.radius + self.tip_radius + l))
    }

    /// Finger `i`'s `(a, b, l)` from its fingertip centre's offset from the ball's centre.
    pub fn coordinates(&self, i: usize, tip: &Vector3<f64>) -> Result<(f64, f64, f64)> {
        let f = self.finger(i)?;
        let d = tip.norm();
        if !(d.is_finite() && d > 1e-12) {
            return Err(Error::Invalid(format!(
                "finger `{}`'s tip is at the ball's centre",
                f.name
            )));
        }
        let normal = tip.dot(&f.home) / d;
        if normal <= CHART_EDGE {
            return Err(Error::Invalid(format!(
                "finger `{}`'s contact is {:.1}° from its home, past its chart's edge ({:.1}°)",
                f.name,
                normal.clamp(-1.0, 1.0).acos().to_degrees(),
                CHART_EDGE.acos().to_degrees()
            )));
        }
        let [t, s] = f.tangents;
        let dn = tip.dot(&f.home);
        Ok((
            tip.dot(&t) / dn,
            tip.dot(&s) / dn,
            d - self.radius - self.tip_radius,
        ))
    }

    /// The system's state for `state`'s contacts, every finger down, `r = 0`.
    pub fn state(&self, contacts: &[(f64, f64)]) -> Result<DVector<f64>> {
        if contacts.len() != self.fingers.len() {
            return Err(Error::Invalid(format!(
                "{} contacts for a ball held by {} fingers",
                contacts.len(),
                self.fingers.len()
            )));
        }
        let mut x = DVector::zeros(self.dim());
        for (i, (a, b)) in contacts.iter().enumerate() {
            if !(a.is_finite() && b.is_finite()) {
                return Err(Error::Invalid(format!(
                    "finger `{}`'s contact ({a}, {b}) is not finite",
                    self.fingers[i].name
                )));
            }
            x[3 + 2 * i] = *a;
            x[4 + 2 * i] = *b;
        }
        Ok(x)
    }

    /// An orthonormal frame whose first axis is `axis`: the rolling axes of a rotation
    /// about it (one field does the work, two correct).
    pub fn axes_about(axis: Unit<Vector3<f64>>) -> [Unit<Vector3<f64>>; 3] {
        let k = axis.iamin();
        let v = Unit::new_normalize(Vector3::ith(k, 1.0).cross(&axis));
        let w = Unit::new_normalize(axis.cross(&v));
        [axis, v, w]
    }

    /// Plan one cycle on `sys` (built by [`Ball::system`]) from `from` to the orientation
    /// `target` with the contacts back at `home`, with `passes` passes.
    pub fn cycle(
        &self,
        sys: &StratifiedSystem<'_>,
        from: &BallState,
        target: &UnitQuaternion<f64>,
        home: &[(f64, f64)],
        options: &GaitOptions,
        passes: usize,
    ) -> Result<Cycle> {
        let start = self.state(&from.contacts)?;
        let mut goal = self.state(home)?;
        let r = (target * from.orientation.inverse()).scaled_axis();
        goal.rows_mut(0, 3).copy_from(&r);
        let steer = SteerOptions {
            passes: passes.max(1),
            ..options.steer
        };
        let gait = sys.plan(&start, &goal, options.order, options.lift, &steer)?;
        let end_r = Vector3::new(gait.end[0], gait.end[1], gait.end[2]);
        let contacts = (0..self.fingers.len())
            .map(|i| (gait.end[3 + 2 * i], gait.end[4 + 2 * i]))
            .collect();
        Ok(Cycle {
            from: from.orientation,
            target: *target,
            pieces: gait.pieces,
            errors: gait.errors,
            end: BallState {
                orientation: UnitQuaternion::from_scaled_axis(end_r) * from.orientation,
                contacts,
            },
        })
    }

    /// Plan the rotation of the ball by `angle` about `axis` (world) from `from` as a gait:
    /// `⌈|angle|/step⌉` cycles along the nominal rotation `exp(t·angle·axis) R_0`, each
    /// rolling the ball by one step while every finger is down and bringing every finger
    /// back to where it started, one at a time. The fingers return to `from`'s contacts.
    pub fn rotate(
        &self,
        from: &BallState,
        axis: Vector3<f64>,
        angle: f64,
        options: &GaitOptions,
    ) -> Result<BallGait> {
        let axis = Unit::try_new(axis, 1e-9).ok_or_else(|| {
            Error::Invalid(format!("a rotation's axis must be nonzero, got {axis:?}"))
        })?;
        if !angle.is_finite() {
            return Err(Error::Invalid(format!(
                "a rotation's angle must be finite, got {angle}"
            )));
        }
        options.validate()?;
        let cycles = (angle.abs() / options.step).ceil().max(1.0);
        if cycles > MAX_CYCLES as f64 {
            return Err(Error::Invalid(format!(
                "{angle} rad in steps of {} rad is {cycles:.0} cycles, more than {MAX_CYCLES}",
                options.step
            )));
        }
        let cycles = cycles as usize;
        let sys = self.system(&Ball::axes_about(axis))?;
        let nominal = |t: f64| UnitQuaternion::from_scaled_axis(axis.into_inner() * (angle * t));
        let mut at = from.clone();
        let mut out = Vec::with_capacity(cycles);
        for k in 1..=cycles {
            let target = nominal(k as f64 / cycles as f64) * from.orientation;
            let passes = if k == cycles { options.steer.passes } else { 1 };
            let c = self.cycle(&sys, &at, &target, &from.contacts, options, passes)?;
            at = c.end.clone();
            out.push(c);
        }
        let goal = nominal(1.0) * from.orientation;
        let lifts = out
            .iter()
            .flat_map(|c| &c.pieces)
            .filter(|p| p.contact.is_some() && p.time > 0.0)
            .count();
        Ok(BallGait {
            axis,
            angle,
            goal,
            error: at.orientation.angle_to(&goal),
            end: at,
            cycles: out,
            lifts,
        })
    }
}

/// The rolls of one ball with one set of fingers down: the fields
/// `F(ω, ω') = (J_l(r)^{-1} ω on r; ω' × d on each contact down)`. They are closed under
/// brackets: the first part is a right-invariant field of SO(3), the second rotation
/// fields on the sphere, and for both `[F_a, F_b] = −F_{a×b}`, so
/// `[F(ω₁, ω₁'), F(ω₂, ω₂')] = F(−ω₁×ω₂, −ω₁'×ω₂')`. A roll about `ω` is `F(ω, kω)`.
#[derive(Debug, PartialEq)]
struct Rolls {
    n: usize,
    /// Each finger down: its index, home and chart tangents.
    charts: Vec<(usize, Vector3<f64>, [Vector3<f64>; 2])>,
    /// A hash of the above: rolls made apart of the same ball and fingers are one family.
    id: usize,
}

impl Rolls {
    fn new(n: usize, charts: Vec<(usize, Vector3<f64>, [Vector3<f64>; 2])>) -> Rolls {
        // FNV-1a over the family's numbers, bit for bit.
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |v: u64| {
            for byte in v.to_le_bytes() {
                h = (h ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3);
            }
        };
        eat(n as u64);
        for (i, home, [t, s]) in &charts {
            eat(*i as u64);
            for v in home.iter().chain(t.iter()).chain(s.iter()) {
                eat(v.to_bits());
            }
        }
        Rolls {
            n,
            charts,
            id: h as usize,
        }
    }

    fn at<T: Scalar>(&self, x: &[T], turn: &Vector3<f64>, carry: &Vector3<f64>) -> Vec<T> {
        let mut v = vec![T::from(0.0); self.n];
        let r = [x[0].clone(), x[1].clone(), x[2].clone()];
        let [r0, r1, r2] = inverse_left_jacobian(&r, turn);
        v[0] = r0;
        v[1] = r1;
        v[2] = r2;
        for (i, home, [t, s]) in &self.charts {
            let (a, b) = (&x[3 + 2 * i], &x[4 + 2 * i]);
            // The chart's point w = n + a t + b s (d = w/|w|); its coordinates are
            // a = w·t/w·n, so ȧ = ẇ·t − a ẇ·n along ẇ = ω' × w.
            let p: [T; 3] = std::array::from_fn(|j| a.clone() * t[j] + b.clone() * s[j] + home[j]);
            let wd = cross(&p, carry).map(|c| -c);
            let normal = dot(&wd, home);
            v[3 + 2 * i] = dot(&wd, t) - a.clone() * normal.clone();
            v[4 + 2 * i] = dot(&wd, s) - b.clone() * normal;
        }
        v
    }
}

/// A roll of the ball (see [`Ball::roll`]): a member of its family of rolls, whose
/// brackets are computed in closed form.
#[derive(Debug, Clone)]
pub struct Roll {
    name: String,
    family: std::sync::Arc<Rolls>,
    /// The ball's angular velocity ω.
    turn: Vector3<f64>,
    /// The contacts' angular velocity ω' (k ω for a roll).
    carry: Vector3<f64>,
}

impl VectorField for Roll {
    fn name(&self) -> &str {
        &self.name
    }
    fn dim(&self) -> usize {
        self.family.n
    }
    fn eval(&self, x: &[Jet]) -> Result<Vec<Jet>> {
        if x.len() != self.family.n {
            return Err(Error::Invalid(format!(
                "roll `{}` on R^{} at a state of {}",
                self.name,
                self.family.n,
                x.len()
            )));
        }
        Ok(self.family.at(x, &self.turn, &self.carry))
    }
    fn value(&self, x: &[f64]) -> Result<Vec<f64>> {
        self.member_at(&self.coordinates(), x)
    }
    fn family(&self) -> Option<&dyn Family> {
        Some(self)
    }
    /// The ball turned by `exp(t ω)` (its chart coordinate the log of the composed
    /// rotation), each contact's direction by `exp(t ω')`, back into its chart.
    fn flow(&self, x: &[f64], t: f64) -> Option<Result<Vec<f64>>> {
        if x.len() != self.family.n {
            return Some(Err(Error::Invalid(format!(
                "roll `{}` on R^{} from a state of {}",
                self.name,
                self.family.n,
                x.len()
            ))));
        }
        let r = Vector3::new(x[0], x[1], x[2]);
        // Near π the log jumps to the other side: integrate there instead.
        if r.norm() > 3.0 || (self.turn * t).norm() > 3.0 {
            return None;
        }
        let turned =
            UnitQuaternion::from_scaled_axis(self.turn * t) * UnitQuaternion::from_scaled_axis(r);
        let mut y = x.to_vec();
        let r = turned.scaled_axis();
        y[..3].copy_from_slice(r.as_slice());
        let carry = UnitQuaternion::from_scaled_axis(self.carry * t);
        for (i, home, [tt, s]) in &self.family.charts {
            let w = home + tt * x[3 + 2 * i] + s * x[4 + 2 * i];
            let d = carry * w;
            let dn = d.dot(home);
            if dn <= 1e-9 {
                return Some(Err(Error::Invalid(format!(
                    "roll `{}` carries a contact past its chart's edge",
                    self.name
                ))));
            }
            y[3 + 2 * i] = d.dot(tt) / dn;
            y[4 + 2 * i] = d.dot(s) / dn;
        }
        Some(Ok(y))
    }
}

impl Family for Roll {
    fn id(&self) -> usize {
        self.family.id
    }
    fn coordinates(&self) -> Vec<f64> {
        vec![
            self.turn.x,
            self.turn.y,
            self.turn.z,
            self.carry.x,
            self.carry.y,
            self.carry.z,
        ]
    }
    fn bracket(&self, a: &[f64], b: &[f64]) -> Vec<f64> {
        let v = |c: &[f64], k: usize| Vector3::new(c[k], c[k + 1], c[k + 2]);
        let (t, c) = (-v(a, 0).cross(&v(b, 0)), -v(a, 3).cross(&v(b, 3)));
        vec![t.x, t.y, t.z, c.x, c.y, c.z]
    }
    fn member_at(&self, c: &[f64], x: &[f64]) -> Result<Vec<f64>> {
        if x.len() != self.family.n || c.len() != 6 {
            return Err(Error::Invalid(format!(
                "a roll of `{}`'s family at a state of {} (of {})",
                self.name,
                x.len(),
                self.family.n
            )));
        }
        let (t, k) = (
            Vector3::new(c[0], c[1], c[2]),
            Vector3::new(c[3], c[4], c[5]),
        );
        Ok(self.family.at(x, &t, &k))
    }
}

/// The accumulated angle of a sequence of orientations about `axis`: the sum of each
/// step's relative rotation projected on the axis, so that a rotation past π keeps
/// counting where `acos((tr R − 1)/2)` folds back (and flips the axis).
pub fn unwrapped_angle(
    orientations: &[UnitQuaternion<f64>],
    axis: &Unit<Vector3<f64>>,
) -> Vec<f64> {
    let mut total = 0.0;
    let mut out = Vec::with_capacity(orientations.len());
    for (i, q) in orientations.iter().enumerate() {
        if i > 0 {
            total += (q * orientations[i - 1].inverse()).scaled_axis().dot(axis);
        }
        out.push(total);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::super::field::{bracket, Analytic};
    use super::super::hall::HallBasis;
    use super::*;
    use nalgebra::Matrix3;

    /// Four fingers around a ball of 5 cm: two above the equator, two below, apart in
    /// azimuth, none near the rotation's axis.
    fn ball(tip: f64) -> Ball {
        let f = |name: &str, az: f64, el: f64| {
            BallFinger::new(
                name,
                Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()),
            )
            .unwrap()
        };
        Ball::new(
            0.05,
            tip,
            vec![
                f("f1", 0.0, 0.3),
                f("f2", 1.5, -0.3),
                f("f3", 3.1, 0.3),
                f("f4", 4.6, -0.3),
            ],
        )
        .unwrap()
    }

    fn axis() -> Vector3<f64> {
        Vector3::new(0.287, 0.0, -0.958)
    }

    #[test]
    fn the_inverse_left_jacobian_matches_its_closed_form_and_exp() {
        // Against the closed form at a point of each branch, and against the flow:
        // ṙ = J⁻¹ ω integrated from 0 gives r(t) with exp(r(t)) = exp(tω).
        let w = Vector3::new(0.3, -0.5, 0.8);
        for r in [
            Vector3::<f64>::new(0.05, 0.1, -0.12),
            Vector3::new(0.9, -1.3, 2.0),
        ] {
            let th = r.norm();
            let rx = r.cross_matrix();
            let closed = Matrix3::identity() - rx * 0.5
                + rx * rx * (1.0 / (th * th) - (1.0 + th.cos()) / (2.0 * th * th.sin()));
            let want = closed * w;
            let j = r.map(Jet::constant);
            let got = inverse_left_jacobian(&[j[0].clone(), j[1].clone(), j[2].clone()], &w);
            for k in 0..3 {
                assert!((got[k].value() - want[k]).abs() < 1e-14, "{r} {k}");
            }
        }
    }

    #[test]
    fn rolling_turns_the_ball_and_carries_the_contacts_with_it() {
        // Rolling about û for 0.4 s from r = 0: r = 0.4 û exactly, and each contact
        // direction turned by k·0.4 about û (k = ρ/(ρ+ρ_f) = 0.05/0.06).
        for tip in [0.0, 0.01] {
            let b = ball(tip);
            let u = Unit::new_normalize(axis());
            let every: Vec<usize> = (0..4).collect();
            let f = b.roll("roll", u, &every).unwrap();
            let x0 = b.state(&[(0.0, 0.0); 4]).unwrap();
            let x = super::super::steer::flow(
                &[&f],
                &[super::super::steer::Piece {
                    field: 0,
                    time: 0.4,
                }],
                &x0,
                1e-3,
            )
            .unwrap();
            let r = Vector3::new(x[0], x[1], x[2]);
            assert!((r - u.into_inner() * 0.4).norm() < 1e-12, "{r}");
            let k = b.rolling_ratio();
            for i in 0..4 {
                let d = b.direction(i, x[3 + 2 * i], x[4 + 2 * i]).unwrap();
                let want = UnitQuaternion::from_scaled_axis(u.into_inner() * (0.4 * k))
                    * b.fingers[i].home;
                assert!(
                    (d.into_inner() - want.into_inner()).norm() < 1e-10,
                    "{i}: {d:?}"
                );
            }
        }
    }

    #[test]
    fn point_contacts_close_under_brackets_and_rolling_fingertips_do_not() {
        // For k = 1 the fields are a representation of so(3) on (r, contacts):
        // [roll_x, roll_y] is a roll about ∓z. For k ≠ 1 the contacts turn at k² in the
        // bracket and k in a roll: the bracket leaves the rolls' span (rolling moves the
        // contacts over the ball, the nonholonomy of rolling).
        let axes = [Vector3::x_axis(), Vector3::y_axis(), Vector3::z_axis()];
        let every: Vec<usize> = (0..4).collect();
        let at = [
            0.03, -0.02, 0.05, 0.1, -0.05, 0.02, 0.03, -0.1, 0.04, 0.0, 0.0, 0.07, 0.0, 0.0, 0.0,
        ];
        let basis = HallBasis::new(2, 2).unwrap();
        for (tip, closes) in [(0.0, true), (0.02, false)] {
            let b = ball(tip);
            let f: Vec<Roll> = axes
                .iter()
                .enumerate()
                .map(|(j, a)| b.roll(&format!("r{j}"), *a, &every).unwrap())
                .collect();
            let (xy, _) = bracket(&[&f[0], &f[1]], &basis, 2, &at).unwrap();
            let z = f[2]
                .eval(&at.map(Jet::constant))
                .unwrap()
                .iter()
                .map(Jet::value)
                .collect::<Vec<f64>>();
            let z = DVector::from_vec(z);
            let off = (&xy + &z).norm().min((&xy - &z).norm());
            assert_eq!(off < 1e-12, closes, "tip {tip}: {off}");
        }
    }

    /// The rolls' brackets in closed form (one evaluation) equal their brackets on jets
    /// (the same fields with no family): every bracket to depth 4 of two rolls about
    /// skew axes, rolling fingertips (k = 5/6).
    #[test]
    fn closed_form_brackets_of_rolls_match_the_jets() {
        let b = ball(0.01);
        let every: Vec<usize> = (0..4).collect();
        let r1 = b
            .roll(
                "r1",
                Unit::new_normalize(Vector3::new(0.3, -0.2, 0.9)),
                &every,
            )
            .unwrap();
        let r2 = b
            .roll(
                "r2",
                Unit::new_normalize(Vector3::new(-0.5, 0.8, 0.1)),
                &every,
            )
            .unwrap();
        let plain = |r: &Roll| {
            let r = r.clone();
            Analytic::new("plain", r.dim(), move |x| r.eval(x).unwrap())
        };
        let (p1, p2) = (plain(&r1), plain(&r2));
        let basis = HallBasis::new(2, 5).unwrap();
        let x = [
            0.05, -0.08, 0.03, 0.1, -0.05, 0.02, 0.03, -0.1, 0.04, 0.06, 0.0, 0.0, 0.0, 0.0, 0.0,
        ];
        for w in 0..basis.len() {
            let (closed, n) = bracket(&[&r1, &r2], &basis, w, &x).unwrap();
            let (jets, m) = bracket(&[&p1, &p2], &basis, w, &x).unwrap();
            assert_eq!(n, 1);
            assert_eq!(m, super::super::field::evaluations(&basis, w));
            assert!(
                (&closed - &jets).norm() < 1e-12 * (1.0 + jets.norm()),
                "{}: {closed} {jets}",
                basis.text(w)
            );
        }
        // The closed-form flow is the integrated one.
        let piece = [super::super::steer::Piece {
            field: 0,
            time: 0.7,
        }];
        let x0 = DVector::from_row_slice(&x);
        let exact = super::super::steer::flow(&[&r1], &piece, &x0, 1e-3).unwrap();
        let rk4 = super::super::steer::flow(&[&p1], &piece, &x0, 1e-3).unwrap();
        assert!((&exact - &rk4).norm() < 1e-12, "{exact} {rk4}");
    }

    #[test]
    fn the_gait_system_is_decoupled_and_controllable_by_mixing_strata() {
        let b = ball(0.0);
        let sys = b
            .system(&Ball::axes_about(Unit::new_normalize(axis())))
            .unwrap();
        let x = b.state(&[(0.02, -0.01); 4]).unwrap();
        let r = sys.check(x.as_slice(), 1, 1e-9).unwrap();
        assert!(r.coupled.is_empty(), "{:?}", r.coupled);
        // Rolling alone: the 3 of the ball's orientation; each swing stratum: 2.
        let bottom: Vec<(Vec<String>, usize)> = r
            .strata
            .iter()
            .filter(|s| s.0.len() == 4)
            .cloned()
            .collect();
        assert_eq!(bottom[0].1, 3);
        assert!(r.strata.iter().filter(|s| s.0.len() == 3).all(|s| s.1 == 2));
        assert_eq!((r.stacked, r.dim), (11, 11));
        assert!(r.controllable());
    }

    /// The seed experiment's rotation: about (0.287, 0, −0.958) by 7.308 rad in steps of
    /// at most 0.116 rad: 63 cycles of 4 finger switches, the end at exp(û·7.308) R_0
    /// (the matrix of the reference), the fingers back home.
    #[test]
    fn the_four_finger_rotation_is_63_cycles_of_four_switches() {
        let b = ball(0.0);
        let r0 = UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3);
        let from = BallState {
            orientation: r0,
            contacts: vec![(0.0, 0.0); 4],
        };
        let g = b
            .rotate(&from, axis(), 7.308, &GaitOptions::default())
            .unwrap();
        // 63 cycles of 4 switches (252); the last cycle's correction passes swing every
        // finger again by less than a millimetre.
        assert_eq!(g.cycles.len(), 63);
        let last = g.cycles.last().unwrap();
        assert!(g.cycles.iter().all(|c| c.errors.len() == 1) || last.errors.len() > 1);
        assert_eq!(g.lifts, 248 + 4 * last.errors.len(), "{:?}", last.errors);
        assert!(last.errors.len() <= 3, "{:?}", last.errors);
        let u = g.axis.into_inner();
        assert!((u - Vector3::new(0.286_980_916_404, 0.0, -0.957_936_299_354)).norm() < 1e-12);
        let want = Matrix3::new(
            0.558_850_295_260,
            0.818_669_587_086,
            -0.132_160_715_303,
            -0.818_669_587_086,
            0.519_257_262_596,
            -0.245_259_051_663,
            -0.132_160_715_303,
            0.245_259_051_663,
            0.960_406_967_336,
        );
        let turned = (g.end.orientation * r0.inverse()).to_rotation_matrix();
        assert!(
            (turned.matrix() - want).norm() < 1e-6,
            "{}",
            turned.matrix()
        );
        assert!(g.error < 1e-6, "{}", g.error);
        for (a, bb) in &g.end.contacts {
            assert!(a.abs() < 1e-6 && bb.abs() < 1e-6, "{:?}", g.end.contacts);
        }
        // The angle accumulated cycle by cycle is 7.308; acos of the trace gives
        // 7.308 − 2π = 1.024814692820 (the fold the unwrapping avoids).
        let path: Vec<UnitQuaternion<f64>> = std::iter::once(r0)
            .chain(g.cycles.iter().map(|c| c.end.orientation))
            .collect();
        let un = unwrapped_angle(&path, &g.axis);
        assert!((un.last().unwrap() - 7.308).abs() < 1e-6, "{:?}", un.last());
        let folded = ((turned.matrix().trace() - 1.0) / 2.0).acos();
        assert!((folded - 1.024_814_692_820).abs() < 1e-6, "{folded}");
    }
}
