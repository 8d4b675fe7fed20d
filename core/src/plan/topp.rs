//! Blended paths and their time-optimal timing.
//!
//! **Geometry.** A segment's waypoints are joined by straight pieces in the robot
//! coordinates (every coordinate but floating joints': objects rest, or are carried by
//! their gripper). A corner between two pieces cannot be passed at a finite acceleration
//! without stopping, so each interior corner may be replaced by a circular arc tangent to
//! both pieces, after Kunz & Stilman, "Time-Optimal Trajectory Generation for Path
//! Following with Bounded Acceleration and Velocity" (RSS 2012): the arc leaves the
//! incoming piece `ℓ` before the waypoint and joins the outgoing one `ℓ` after it (`ℓ`: the
//! segment's `blends`), so with turning angle α its radius is `r = ℓ / tan(α/2)` and it
//! passes `ℓ · tan(α/4)` from the waypoint. `ℓ = 0` keeps the corner: the path stops there.
//! The arc lies in the triangle of the waypoint and its neighbours, so within joint limits
//! that hold at the waypoints.
//!
//! **Timing.** Along the path, parameterised by its arc length `s`, every robot
//! coordinate `k` must keep `|q'_k(s) ṡ| ≤ v_k` and `|q'_k(s) s̈ + q''_k(s) ṡ²| ≤ a_k`, starting
//! and ending at rest. This is TOPP-RA (Pham & Pham, "A New Approach to Time-Optimal Path
//! Parameterization Based on Reachability Analysis", 2018): on a grid `s_0 < … < s_N` with
//! `x = ṡ²` and `u = s̈` constant over each interval (`x_{i+1} = x_i + 2 Δ_i u`), every
//! constraint is linear in `(u, x_i)`; a backward pass computes the controllable sets
//! `K_i = [0, hi_i]` (the `x_i` from which the end can still be reached at rest), a forward
//! pass takes at each step the largest `u` that stays within them. With box constraints per
//! coordinate each set is an interval whose upper end is a minimum over pairs of a lower
//! and an upper bound on `u`: no LP solver. The result is stored as knots `[τ, s, ṡ]`,
//! `s̈` constant between two knots.

use crate::model::{ConfigSpace, JointKind, Model};
use std::f64::consts::PI;

/// Turning angles below this go straight on: neither an arc nor a stop (a velocity jump
/// of `ṡ · α`, a millionth of the speed, is below what a controller sees).
pub const STRAIGHT: f64 = 1e-6;
/// Turning angles within this of π turn back: an arc there would have almost no radius
/// (and an ill-conditioned plane), so the path stops instead.
pub const REVERSAL: f64 = 1e-3;
/// Largest grid step on a straight piece (rad or m of path). The constraints hold exactly
/// on straight pieces whatever the step; it only sets how close to optimal the switch
/// from accelerating to cruising or braking is (a step loses under a millisecond).
const LINE_STEP: f64 = 0.01;
/// Largest turn of an arc between two grid points (rad). Limits are imposed at both ends
/// and the middle of each interval; between them the acceleration on an arc can exceed
/// them by a fraction of the order of `(ARC_STEP / 2)²` (measured: below 1e-4).
const ARC_STEP: f64 = 0.01;
/// At most this many intervals per piece or arc (a path is at most a few radians long;
/// a plan file of absurd lengths must not make the grid unbounded).
const MAX_STEPS: usize = 20_000;

/// The robot coordinates of `model`: `(q index, v index)` of every coordinate of a joint
/// that is not floating (floating joints are objects).
pub(crate) fn robot_coords(model: &Model) -> impl Iterator<Item = (usize, usize)> + '_ {
    model
        .joints()
        .iter()
        .filter(|j| j.kind != JointKind::Floating && j.nq() > 0)
        .flat_map(|j| (0..j.nq()).map(move |d| (j.q_index + d, j.v_index + d)))
}

/// Length of piece `j` (from waypoint `j` to `j + 1`) in the robot coordinates.
pub(crate) fn piece_length(model: &Model, w: &[Vec<f64>], j: usize) -> f64 {
    robot_coords(model)
        .map(|(c, _)| (w[j + 1][c] - w[j][c]).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// What the path does at an interior waypoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Corner {
    /// The pieces are aligned: straight on.
    Straight,
    /// A corner kept (no blend, a piece of zero length, or a reversal): the path stops.
    Sharp,
    /// A circular arc from `ell` before the waypoint to `ell` after it.
    Arc {
        ell: f64,
        r: f64,
        alpha: f64,
        cos_a: f64,
        sin_a: f64,
        len_in: f64,
        len_out: f64,
    },
}

impl Corner {
    /// How much of each adjacent piece the corner takes.
    pub(crate) fn ell(&self) -> f64 {
        match *self {
            Corner::Arc { ell, .. } => ell,
            _ => 0.0,
        }
    }
    /// Arc length of the corner's arc.
    pub(crate) fn length(&self) -> f64 {
        match *self {
            Corner::Arc { r, alpha, .. } => r * alpha,
            _ => 0.0,
        }
    }
}

/// Turning angle at interior waypoint `j` with its two pieces' lengths; `None` when a
/// piece has no length (no direction to turn from).
pub(crate) fn turn(model: &Model, w: &[Vec<f64>], j: usize) -> Option<(f64, f64, f64)> {
    let (li, lo) = (piece_length(model, w, j - 1), piece_length(model, w, j));
    if !(li > 0.0 && lo > 0.0) {
        return None;
    }
    // α = 2 atan2(|ŷ1 − ŷ2|, |ŷ1 + ŷ2|): accurate for small and large angles alike, where
    // acos of the dot product loses half the digits.
    let (mut dm, mut dp) = (0.0, 0.0);
    for (c, _) in robot_coords(model) {
        let (y1, y2) = ((w[j][c] - w[j - 1][c]) / li, (w[j + 1][c] - w[j][c]) / lo);
        dm += (y1 - y2).powi(2);
        dp += (y1 + y2).powi(2);
    }
    Some((2.0 * dm.sqrt().atan2(dp.sqrt()), li, lo))
}

/// The corner at interior waypoint `j` with blend `blend`, capped at half of each piece
/// so that two arcs never overlap.
pub(crate) fn corner(model: &Model, w: &[Vec<f64>], j: usize, blend: f64) -> Corner {
    let Some((alpha, len_in, len_out)) = turn(model, w, j) else {
        return Corner::Sharp;
    };
    if alpha < STRAIGHT {
        return Corner::Straight;
    }
    let ell = blend.min(0.5 * len_in.min(len_out));
    if alpha > PI - REVERSAL || ell.is_nan() || ell <= 0.0 {
        return Corner::Sharp;
    }
    Corner::Arc {
        ell,
        r: ell / (0.5 * alpha).tan(),
        alpha,
        cos_a: alpha.cos(),
        sin_a: alpha.sin(),
        len_in,
        len_out,
    }
}

/// The blend `ℓ` that keeps an arc within `delta` of the corner it replaces (turning
/// angle `alpha`): the arc passes `ℓ · tan(α/4)` from it.
pub(crate) fn blend_for(delta: f64, alpha: f64) -> f64 {
    delta / (0.25 * alpha).tan()
}

/// The corners of a segment's interior waypoints.
#[cfg(test)]
pub(crate) fn corners(model: &Model, w: &[Vec<f64>], blends: &[f64]) -> Vec<Corner> {
    (1..w.len().saturating_sub(1))
        .map(|j| corner(model, w, j, blends.get(j - 1).copied().unwrap_or(0.0)))
        .collect()
}

/// Total arc length of the blended path.
pub(crate) fn path_length(model: &Model, w: &[Vec<f64>], blends: &[f64]) -> f64 {
    let mut total = 0.0;
    let mut ell_in = 0.0;
    for j in 0..w.len().saturating_sub(1) {
        let c = if j + 2 < w.len() {
            corner(model, w, j + 1, blends.get(j).copied().unwrap_or(0.0))
        } else {
            Corner::Sharp
        };
        total += (piece_length(model, w, j) - ell_in - c.ell()).max(0.0) + c.length();
        ell_in = c.ell();
    }
    total
}

/// The point of the arc of corner `i` (an interior waypoint) at turn `theta`, written into
/// `out`. Coordinates other than the robot's are interpolated along the piece the arc's
/// point faces (objects that rest are the same at both ends; carried ones are placed by
/// their gripper afterwards).
#[allow(clippy::too_many_arguments)]
pub(crate) fn arc_point(
    space: &ConfigSpace,
    model: &Model,
    w: &[Vec<f64>],
    i: usize,
    c: &Corner,
    theta: f64,
    out: &mut [f64],
) {
    let Corner::Arc {
        ell,
        r,
        alpha,
        cos_a,
        sin_a,
        len_in,
        len_out,
    } = *c
    else {
        out.copy_from_slice(&w[i]);
        return;
    };
    let theta = theta.clamp(0.0, alpha);
    let along = ell * (2.0 * theta / alpha - 1.0);
    if along < 0.0 {
        space.interpolate_into(&w[i - 1], &w[i], (len_in + along) / len_in, out);
    } else {
        space.interpolate_into(&w[i], &w[i + 1], along / len_out, out);
    }
    // p(θ) = start + r sin θ ŷ1 + r (1 − cos θ) n̂, n̂ the unit normal toward the inside of
    // the turn in the plane of the two pieces: (ŷ2 − cos α ŷ1) / sin α.
    let (st, vers) = (theta.sin(), 2.0 * (0.5 * theta).sin().powi(2));
    for (k, _) in robot_coords(model) {
        let y1 = (w[i][k] - w[i - 1][k]) / len_in;
        let y2 = (w[i + 1][k] - w[i][k]) / len_out;
        let n = (y2 - cos_a * y1) / sin_a;
        out[k] = w[i][k] - ell * y1 + r * st * y1 + r * vers * n;
    }
}

/// The configuration at arc length `s` of the blended path through `w`, written into
/// `out` (nothing allocated: it runs every control tick).
pub(crate) fn point_at(
    space: &ConfigSpace,
    model: &Model,
    w: &[Vec<f64>],
    blends: &[f64],
    s: f64,
    out: &mut [f64],
) {
    let n = w.len();
    if n < 2 {
        if let Some(w0) = w.first() {
            out.copy_from_slice(w0);
        }
        return;
    }
    let mut acc = 0.0;
    let mut ell_in = 0.0;
    for j in 0..n - 1 {
        let len = piece_length(model, w, j);
        let last = j + 2 == n;
        let c = if last {
            Corner::Sharp
        } else {
            corner(model, w, j + 1, blends.get(j).copied().unwrap_or(0.0))
        };
        let line = (len - ell_in - c.ell()).max(0.0);
        if s <= acc + line || last {
            let d = (ell_in + (s - acc).clamp(0.0, line)).min(len);
            let f = if len > 0.0 { d / len } else { 0.0 };
            space.interpolate_into(&w[j], &w[j + 1], f, out);
            return;
        }
        acc += line;
        if let Corner::Arc { r, alpha, .. } = c {
            if s <= acc + r * alpha {
                arc_point(space, model, w, j + 1, &c, (s - acc) / r, out);
                return;
            }
            acc += r * alpha;
        }
        ell_in = c.ell();
    }
}

/// The knot interval `[i, i + 1]` that holds `x` in field `f` of the knots (0: time,
/// 1: arc length); `None` at or before the first knot, or with fewer than two.
fn interval(knots: &[[f64; 3]], f: usize, x: f64) -> Option<usize> {
    let first = knots.first()?;
    if knots.len() < 2 || x <= first[f] {
        return None;
    }
    Some(
        knots
            .partition_point(|k| k[f] <= x)
            .saturating_sub(1)
            .min(knots.len() - 2),
    )
}

/// Path speed at arc length `s` between knots `a` and `b`: `ṡ²` is linear in `s` there.
/// At `b` (or past it), `b`'s own speed exactly: a path timed to rest ends at 0, not at
/// the rounding of a square root.
fn speed_in(a: &[f64; 3], b: &[f64; 3], s: f64) -> f64 {
    let ([_, s0, v0], [_, s1, v1]) = (*a, *b);
    let ds = s1 - s0;
    if ds.is_nan() || ds <= 0.0 || s >= s1 {
        return v1;
    }
    let d = (s - s0).clamp(0.0, ds);
    (v0 * v0 + (v1 * v1 - v0 * v0) * d / ds).max(0.0).sqrt()
}

/// Arc length at time `tau` (since the segment's start) of the timing `knots`: `s̈`
/// constant between two knots, the quadratic through both knots' `s` so that the path
/// is continuous even for knots whose `ṡ` disagree (a plan file is untrusted).
pub(crate) fn s_at(knots: &[[f64; 3]], tau: f64) -> f64 {
    let Some(i) = interval(knots, 0, tau) else {
        return knots.first().map_or(0.0, |k| k[1]);
    };
    let ([t0, s0, v0], [t1, s1, _]) = (knots[i], knots[i + 1]);
    let dt = t1 - t0;
    if dt.is_nan() || dt <= 0.0 {
        return s1;
    }
    let h = (tau - t0).clamp(0.0, dt);
    let f = h / dt;
    (s0 + v0 * h + (s1 - s0 - v0 * dt) * f * f).clamp(s0.min(s1), s1.max(s0))
}

/// Path speed `ṡ` of the timing `knots` at arc length `s`.
pub(crate) fn speed_at(knots: &[[f64; 3]], s: f64) -> f64 {
    match interval(knots, 1, s) {
        Some(i) => speed_in(&knots[i], &knots[i + 1], s),
        None => knots.first().map_or(0.0, |k| k[2]),
    }
}

/// The part of the timing `knots` between arc lengths `s0` and `s1`, from time and arc
/// length 0: the timing of one segment of a path timed whole. Where `s0` or `s1` falls
/// between two knots the interval is cut; its `s̈` stays the same on both sides.
pub(crate) fn knots_between(knots: &[[f64; 3]], s0: f64, s1: f64) -> Vec<[f64; 3]> {
    let t0 = tau_at(knots, s0);
    let mut out = vec![[0.0, 0.0, speed_at(knots, s0)]];
    for &[t, s, v] in knots {
        if s > s0 && s < s1 {
            out.push([t - t0, s - s0, v]);
        }
    }
    out.push([tau_at(knots, s1) - t0, s1 - s0, speed_at(knots, s1)]);
    out
}

/// Time (since the segment's start) at which the timing `knots` reach arc length `s`.
pub(crate) fn tau_at(knots: &[[f64; 3]], s: f64) -> f64 {
    let Some(i) = interval(knots, 1, s) else {
        return knots.first().map_or(0.0, |k| k[0]);
    };
    let ([t0, s0, v0], [t1, s1, _]) = (knots[i], knots[i + 1]);
    let ds = s1 - s0;
    if ds.is_nan() || ds <= 0.0 {
        return t1;
    }
    let d = (s - s0).clamp(0.0, ds);
    // The time is distance over mean speed (s̈ constant between knots).
    let v = speed_in(&knots[i], &knots[i + 1], s);
    if v0 + v <= 0.0 {
        return t0;
    }
    (t0 + 2.0 * d / (v0 + v)).min(t1)
}

/// One element of a blended path as the timing sees it, in the order of
/// [`robot_coords`].
#[derive(Debug, Clone)]
enum Element {
    /// A straight piece of length `len` along unit `dir`.
    Line { dir: Vec<f64>, len: f64 },
    /// An arc of radius `r` turning by `alpha`, starting along unit `y1`, turning toward
    /// unit `n`.
    Arc {
        y1: Vec<f64>,
        n: Vec<f64>,
        r: f64,
        alpha: f64,
    },
    /// A kept corner: the path stops there.
    Stop,
}

impl Element {
    fn length(&self) -> f64 {
        match self {
            Element::Line { len, .. } => *len,
            Element::Arc { r, alpha, .. } => r * alpha,
            Element::Stop => 0.0,
        }
    }

    /// `q'_k` and `q''_k` at arc length `sigma` into the element.
    fn derivatives(&self, k: usize, sigma: f64) -> (f64, f64) {
        match self {
            Element::Line { dir, .. } => (dir[k], 0.0),
            Element::Arc { y1, n, r, .. } => {
                let (s, c) = (sigma / r).sin_cos();
                (c * y1[k] + s * n[k], (c * n[k] - s * y1[k]) / r)
            }
            Element::Stop => (0.0, 0.0),
        }
    }

    /// The largest `|q'_k|` between arc lengths `a` and `b` of the element, exactly: on an
    /// arc `q'_k = A cos(θ − φ)`, whose extremes lie at `φ` modulo π.
    fn max_tangent(&self, k: usize, a: f64, b: f64) -> f64 {
        match self {
            Element::Line { dir, .. } => dir[k].abs(),
            Element::Arc { y1, n, r, .. } => {
                let (ta, tb) = (a / r, b / r);
                let ends = (y1[k] * ta.cos() + n[k] * ta.sin())
                    .abs()
                    .max((y1[k] * tb.cos() + n[k] * tb.sin()).abs());
                let phi = n[k].atan2(y1[k]);
                // The first extreme at or after ta.
                let m = ((ta - phi) / PI).ceil();
                if phi + m * PI <= tb {
                    y1[k].hypot(n[k])
                } else {
                    ends
                }
            }
            Element::Stop => 0.0,
        }
    }
}

/// A segment's blended path for the timing: its elements, and the arc length at each
/// interior waypoint's corner (the middle of its arc).
pub(crate) struct Blended {
    elements: Vec<Element>,
    /// Arc length at the middle of each interior waypoint's corner.
    pub(crate) corner_s: Vec<f64>,
}

impl Blended {
    /// The path through `w` with `blends` (one per interior waypoint).
    pub(crate) fn new(model: &Model, w: &[Vec<f64>], blends: &[f64]) -> Blended {
        let coords: Vec<usize> = robot_coords(model).map(|(q, _)| q).collect();
        let unit = |a: &[f64], b: &[f64], len: f64| -> Vec<f64> {
            coords.iter().map(|&c| (b[c] - a[c]) / len).collect()
        };
        let mut elements = Vec::new();
        let mut corner_s = Vec::new();
        let mut acc = 0.0;
        let mut ell_in = 0.0;
        for j in 0..w.len().saturating_sub(1) {
            let len = piece_length(model, w, j);
            let c = if j + 2 < w.len() {
                corner(model, w, j + 1, blends.get(j).copied().unwrap_or(0.0))
            } else {
                Corner::Sharp
            };
            let line = (len - ell_in - c.ell()).max(0.0);
            if line > 0.0 {
                elements.push(Element::Line {
                    dir: unit(&w[j], &w[j + 1], len),
                    len: line,
                });
                acc += line;
            }
            if j + 2 < w.len() {
                match c {
                    Corner::Arc {
                        r,
                        alpha,
                        cos_a,
                        sin_a,
                        len_in,
                        len_out,
                        ..
                    } => {
                        let y1 = unit(&w[j], &w[j + 1], len_in);
                        let y2 = unit(&w[j + 1], &w[j + 2], len_out);
                        let n = y1
                            .iter()
                            .zip(&y2)
                            .map(|(a, b)| (b - cos_a * a) / sin_a)
                            .collect();
                        corner_s.push(acc + 0.5 * r * alpha);
                        acc += r * alpha;
                        elements.push(Element::Arc { y1, n, r, alpha });
                    }
                    Corner::Sharp => {
                        corner_s.push(acc);
                        elements.push(Element::Stop);
                    }
                    Corner::Straight => corner_s.push(acc),
                }
            }
            ell_in = c.ell();
        }
        Blended { elements, corner_s }
    }

    /// Total arc length.
    #[cfg(test)]
    pub(crate) fn length(&self) -> f64 {
        self.elements.iter().map(Element::length).sum()
    }

    /// The time-optimal timing under `vmax` and `amax` (per robot coordinate, in the
    /// order of [`robot_coords`]), at rest at both ends and at every kept corner: knots
    /// `[τ, s, ṡ]`. `None` when a limit leaves no finite timing (a zero velocity limit
    /// on a coordinate that moves).
    pub(crate) fn time_optimal(&self, vmax: &[f64], amax: &[f64]) -> Option<Vec<[f64; 3]>> {
        // The grid: per interval its start, length, element and offset in the element.
        struct Step {
            s: f64,
            ds: f64,
            e: usize,
            sigma: f64,
        }
        let mut steps: Vec<Step> = Vec::new();
        // Upper bound of x = ṡ² at each grid point, from velocities and stops.
        let mut xmax = vec![f64::INFINITY];
        let mut s = 0.0;
        for (e, el) in self.elements.iter().enumerate() {
            let len = el.length();
            let n = match el {
                Element::Line { .. } => (len / LINE_STEP).ceil(),
                Element::Arc { alpha, .. } => (alpha / ARC_STEP).ceil(),
                Element::Stop => {
                    if let Some(x) = xmax.last_mut() {
                        *x = 0.0;
                    }
                    continue;
                }
            };
            if len.is_nan() || len <= 0.0 {
                continue;
            }
            // At least two intervals: one interval between two stops could not leave
            // rest and come back to it.
            let n = (n as usize).clamp(2, MAX_STEPS);
            for i in 0..n {
                let ds = len / n as f64;
                steps.push(Step {
                    s: s + ds * i as f64,
                    ds,
                    e,
                    sigma: ds * i as f64,
                });
                xmax.push(f64::INFINITY);
            }
            s += len;
        }
        let nk = vmax.len();
        let last = steps.len();
        xmax[0] = 0.0;
        xmax[last] = 0.0;
        // Speed limits, with the exact largest tangent over each interval (on an arc the
        // tangent turns between grid points), imposed at both of its ends.
        for (i, st) in steps.iter().enumerate() {
            let el = &self.elements[st.e];
            for (k, &v) in vmax.iter().enumerate() {
                let m = el.max_tangent(k, st.sigma, st.sigma + st.ds);
                if m > 0.0 {
                    let x = (v / m).powi(2);
                    xmax[i] = xmax[i].min(x);
                    xmax[i + 1] = xmax[i + 1].min(x);
                }
            }
        }
        // Rows |α u + β x_i| ≤ lim of interval i: acceleration at its start, middle and end
        // (x there is x_i + 2 σ u), once on a straight piece where they are all one.
        let rows = |st: &Step, out: &mut Vec<(f64, f64, f64)>| {
            out.clear();
            let el = &self.elements[st.e];
            let at: &[f64] = match el {
                Element::Line { .. } => &[0.0],
                _ => &[0.0, 0.5, 1.0],
            };
            for &f in at {
                let sig = f * st.ds;
                for (k, &a) in amax.iter().enumerate().take(nk) {
                    let (d1, d2) = el.derivatives(k, st.sigma + sig);
                    out.push((d1 + 2.0 * sig * d2, d2, a));
                }
            }
        };
        // Bounds on u linear in x: lower ones `c x + d ≤ u`, upper ones `u ≤ e x + f`.
        let bounds = |rows: &[(f64, f64, f64)],
                      ds: f64,
                      next_hi: f64,
                      lo: &mut Vec<(f64, f64)>,
                      up: &mut Vec<(f64, f64)>,
                      xcap: &mut f64| {
            lo.clear();
            up.clear();
            for &(al, be, lim) in rows {
                if al.abs() > 1e-12 {
                    let (c, b) = (-be / al, lim / al.abs());
                    up.push((c, b));
                    lo.push((c, -b));
                } else if be.abs() > 0.0 {
                    *xcap = xcap.min(lim / be.abs());
                }
            }
            // x_{i+1} = x + 2 Δ u within K_{i+1} = [0, next_hi].
            let w = 0.5 / ds;
            lo.push((-w, 0.0));
            up.push((-w, next_hi * w));
        };
        let mut hi = vec![0.0f64; last + 1];
        let (mut rbuf, mut lo, mut up) = (Vec::new(), Vec::new(), Vec::new());
        for i in (0..last).rev() {
            rows(&steps[i], &mut rbuf);
            let mut cap = xmax[i];
            bounds(&rbuf, steps[i].ds, hi[i + 1], &mut lo, &mut up, &mut cap);
            // x = 0 is always controllable (stay at rest), so K_i = [0, hi_i] with hi_i the
            // least x where some lower bound on u passes some upper one.
            for &(c, d) in &lo {
                for &(e, f) in &up {
                    if c - e > 0.0 {
                        cap = cap.min((f - d).max(0.0) / (c - e));
                    }
                }
            }
            hi[i] = cap.max(0.0);
        }
        // Forward: the greatest acceleration that stays controllable.
        let mut x = vec![0.0f64; last + 1];
        for i in 0..last {
            let xi = x[i].min(hi[i]);
            x[i] = xi;
            rows(&steps[i], &mut rbuf);
            let mut cap = f64::INFINITY;
            bounds(&rbuf, steps[i].ds, hi[i + 1], &mut lo, &mut up, &mut cap);
            let u = up
                .iter()
                .map(|&(e, f)| e * xi + f)
                .fold(f64::INFINITY, f64::min);
            x[i + 1] = (xi + 2.0 * steps[i].ds * u).clamp(0.0, hi[i + 1]);
        }
        // Knots, merging intervals of one straight piece with the same acceleration (the
        // constraints there do not depend on s, so a merged interval keeps them).
        let mut knots = vec![[0.0, 0.0, 0.0]];
        let mut prev: Option<(usize, f64)> = None;
        for (i, st) in steps.iter().enumerate() {
            let u = (x[i + 1] - x[i]) / (2.0 * st.ds);
            let line = matches!(self.elements[st.e], Element::Line { .. });
            let same = prev.is_some_and(|(e, pu)| {
                line && e == st.e && (u - pu).abs() <= 1e-9 * u.abs().max(pu.abs()).max(1e-9)
            });
            if same {
                knots.pop();
            }
            let [t0, s0, v0] = *knots.last()?;
            let (s1, v1) = (st.s + st.ds, x[i + 1].sqrt());
            let dt = 2.0 * (s1 - s0) / (v0 + v1);
            if !dt.is_finite() || dt < 0.0 {
                return None;
            }
            knots.push([t0 + dt, s1, v1]);
            prev = Some((st.e, u));
        }
        Some(knots)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Phase-plane integration as in the classic time-optimal methods (Bobrow; Shin &
    /// McKay), independent of TOPP-RA: forward at the largest acceleration, backward at the
    /// largest deceleration, under the velocity limit curve, on a fine grid of `s`; the
    /// profile is the least of the three, its time `∫ ds / ṡ`.
    fn phase_plane(p: &Blended, vmax: &[f64], amax: &[f64], n: usize) -> f64 {
        let len = p.length();
        let ds = len / n as f64;
        // (element, sigma) at s.
        let locate = |s: f64| {
            let mut acc = 0.0;
            for (e, el) in p.elements.iter().enumerate() {
                let l = el.length();
                if s <= acc + l && l > 0.0 {
                    return (e, s - acc);
                }
                acc += l;
            }
            (p.elements.len() - 1, p.elements.last().unwrap().length())
        };
        // u range at (s, x): intersection over coordinates.
        let urange = |s: f64, x: f64| {
            let (e, sig) = locate(s);
            let el = &p.elements[e];
            let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
            for (k, &am) in amax.iter().enumerate() {
                let (d1, d2) = el.derivatives(k, sig);
                if d1.abs() > 1e-12 {
                    let (a, b) = ((-am - d2 * x) / d1, (am - d2 * x) / d1);
                    lo = lo.max(a.min(b));
                    hi = hi.min(a.max(b));
                } else if (d2 * x).abs() > am {
                    return (1.0, 0.0);
                }
            }
            (lo, hi)
        };
        // The maximum velocity curve: the speed limits, then the largest x at which some u
        // keeps every acceleration within its limit (by bisection: that set of x is an
        // interval from 0).
        let limit_curve = |s: f64| {
            let (e, sig) = locate(s);
            let el = &p.elements[e];
            let mut xv = f64::INFINITY;
            for (k, &v) in vmax.iter().enumerate() {
                let (d1, _) = el.derivatives(k, sig);
                if d1.abs() > 0.0 {
                    xv = xv.min((v / d1).powi(2));
                }
            }
            let ok = |x: f64| {
                let (lo, hi) = urange(s, x);
                lo <= hi
            };
            if ok(xv) {
                return xv;
            }
            let (mut a, mut b) = (0.0, xv);
            for _ in 0..60 {
                let m = 0.5 * (a + b);
                if ok(m) {
                    a = m;
                } else {
                    b = m;
                }
            }
            a
        };
        let mut fwd = vec![0.0; n + 1];
        for i in 0..n {
            let s = i as f64 * ds;
            let (_, hi) = urange(s + 0.5 * ds, fwd[i]);
            fwd[i + 1] = (fwd[i] + 2.0 * ds * hi)
                .min(limit_curve((i + 1) as f64 * ds))
                .max(0.0);
        }
        let mut bwd = vec![0.0; n + 1];
        for i in (0..n).rev() {
            let s = i as f64 * ds;
            let (lo, _) = urange(s + 0.5 * ds, bwd[i + 1]);
            bwd[i] = (bwd[i + 1] - 2.0 * ds * lo).min(limit_curve(s)).max(0.0);
        }
        let x: Vec<f64> = (0..=n).map(|i| fwd[i].min(bwd[i])).collect();
        (0..n)
            .map(|i| 2.0 * ds / (x[i].sqrt() + x[i + 1].sqrt()))
            .sum()
    }

    fn model(n: usize) -> Model {
        let mut urdf = String::from("<robot name=\"r\"><link name=\"l0\"/>");
        for i in 0..n {
            urdf += &format!(
                "<link name=\"l{}\"/><joint name=\"j{i}\" type=\"prismatic\"><parent link=\"l{i}\"/><child link=\"l{}\"/><axis xyz=\"1 0 0\"/><limit lower=\"-10\" upper=\"10\" velocity=\"1\" effort=\"1\"/></joint>",
                i + 1,
                i + 1
            );
        }
        urdf += "</robot>";
        crate::model::Model::from_urdf_str(&urdf).unwrap()
    }

    /// A straight piece of 2 m under 1 m/s and 1 m/s², timed rest to rest: 1 s
    /// accelerating over 0.5 m, 1 s cruising, 1 s braking (3 s). Cut at 0.25 m
    /// (accelerating), 1 m (cruising) and 1.75 m (braking), the parts start and end at
    /// the closed-form speeds √(2 a s), 1 and √(2 a (2 − s)), take the closed-form times,
    /// and add up to the whole.
    #[test]
    fn a_timing_cut_into_parts_keeps_its_speeds_and_times() {
        let m = model(1);
        let w = vec![vec![0.0], vec![2.0]];
        let knots = Blended::new(&m, &w, &[])
            .time_optimal(&[1.0], &[1.0])
            .unwrap();
        let total = knots.last().unwrap()[0];
        assert!((total - 3.0).abs() < 1e-9, "{total}");
        let cuts = [0.0, 0.25, 1.0, 1.75, 2.0];
        let speed = |s: f64| (2.0 * s).sqrt().min(1.0).min((2.0 * (2.0 - s)).sqrt());
        // Time to reach s: √(2s) accelerating, then 1 + (s − 0.5) cruising, braking after.
        let time = |s: f64| {
            if s <= 0.5 {
                (2.0 * s).sqrt()
            } else if s <= 1.5 {
                0.5 + s
            } else {
                3.0 - (2.0 * (2.0 - s)).sqrt()
            }
        };
        let mut sum = 0.0;
        for c in cuts.windows(2) {
            let part = knots_between(&knots, c[0], c[1]);
            let first = part[0];
            let last = *part.last().unwrap();
            assert_eq!([first[0], first[1]], [0.0, 0.0]);
            assert!((first[2] - speed(c[0])).abs() < 1e-9, "{c:?}: {first:?}");
            assert!((last[2] - speed(c[1])).abs() < 1e-9, "{c:?}: {last:?}");
            assert!((last[1] - (c[1] - c[0])).abs() < 1e-12, "{c:?}: {last:?}");
            let dt = time(c[1]) - time(c[0]);
            assert!((last[0] - dt).abs() < 1e-9, "{c:?}: {} vs {dt}", last[0]);
            // Each interval still covers its arc length at its mean speed (constant s̈).
            for k in part.windows(2) {
                let covered = 0.5 * (k[0][2] + k[1][2]) * (k[1][0] - k[0][0]);
                assert!((covered - (k[1][1] - k[0][1])).abs() < 1e-9, "{k:?}");
            }
            sum += last[0];
        }
        assert!((sum - total).abs() < 1e-9, "{sum} vs {total}");
    }

    #[test]
    fn blended_paths_are_continuous_at_unit_speed_through_their_arcs() {
        let m = model(3);
        let space = ConfigSpace::new(&m);
        let w = vec![
            vec![0.0, 0.0, 0.0],
            vec![1.0, 0.2, -0.3],
            vec![1.1, 1.0, 0.4],
            vec![0.3, 1.4, 0.0],
            vec![0.3, 1.4, 0.0],
            vec![-0.5, 1.0, 0.2],
        ];
        // An arc, one more, a corner kept beside a piece of zero length, and the last.
        let blends = [0.3, 0.2, 0.1, 0.2];
        let p = Blended::new(&m, &w, &blends);
        let len = path_length(&m, &w, &blends);
        assert!((p.length() - len).abs() < 1e-12, "{} {len}", p.length());
        let n = 100_000;
        let ds = len / n as f64;
        let mut prev = vec![0.0; 3];
        point_at(&space, &m, &w, &blends, 0.0, &mut prev);
        assert_eq!(prev, w[0]);
        let mut q = vec![0.0; 3];
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        let stop = p.corner_s[2];
        for i in 1..=n {
            point_at(&space, &m, &w, &blends, ds * i as f64, &mut q);
            // A step across the kept corner cuts it.
            let across = (ds * (i - 1) as f64..ds * i as f64).contains(&stop);
            let step = if across {
                ds
            } else {
                prev.iter()
                    .zip(&q)
                    .map(|(a, b)| (b - a).powi(2))
                    .sum::<f64>()
                    .sqrt()
            };
            (lo, hi) = (lo.min(step / ds), hi.max(step / ds));
            prev.copy_from_slice(&q);
        }
        // Chords of an arc are a little shorter than it: (Δθ)²/24 relative, at most 1e-9.
        assert!(lo > 1.0 - 1e-8 && hi < 1.0 + 1e-8, "{lo} {hi}");
        assert!(prev.iter().zip(&w[5]).all(|(a, b)| (a - b).abs() < 1e-12));
        // The arc at the first corner passes δ = ℓ tan(α/4) from it, at its middle.
        let (alpha, _, _) = turn(&m, &w, 1).unwrap();
        point_at(&space, &m, &w, &blends, p.corner_s[0], &mut q);
        let dev = q
            .iter()
            .zip(&w[1])
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!((dev - 0.3 * (alpha / 4.0).tan()).abs() < 1e-12, "{dev}");
        assert!((blend_for(dev, alpha) - 0.3).abs() < 1e-12);
        assert_eq!(corners(&m, &w, &blends)[2], Corner::Sharp);
        // Timing knots invert: τ(s(τ)) = τ.
        let knots = p.time_optimal(&[1.0, 0.5, 2.0], &[2.0, 3.0, 1.0]).unwrap();
        let t = knots.last().unwrap()[0];
        for i in 0..=1000 {
            let tau = t * i as f64 / 1000.0;
            let back = tau_at(&knots, s_at(&knots, tau));
            assert!((back - tau).abs() < 1e-9, "{tau} {back}");
        }
        // At rest at the kept corner.
        let stop = p.corner_s[2];
        let k = knots.iter().find(|k| (k[1] - stop).abs() < 1e-12).unwrap();
        assert_eq!(k[2], 0.0);
    }

    #[test]
    fn a_blended_corner_times_like_phase_plane_integration() {
        let m = model(2);
        let w = vec![vec![0.0, 0.0], vec![1.0, 0.0], vec![1.0, 1.0]];
        let ell = blend_for(0.1, std::f64::consts::FRAC_PI_2);
        let p = Blended::new(&m, &w, &[ell]);
        let (v, a) = ([1.0, 0.7], [2.0, 3.0]);
        let knots = p.time_optimal(&v, &a).unwrap();
        let t = knots.last().unwrap()[0];
        let reference = phase_plane(&p, &v, &a, 200_000);
        eprintln!("one corner: TOPP-RA {t} s, phase plane {reference} s");
        assert!(
            (t - reference).abs() < 0.01 * reference,
            "{t} vs {reference}"
        );
        // Three coordinates, two arcs of other angles and a straight piece at full speed.
        let m = model(3);
        let w = vec![
            vec![0.0, 0.0, 0.0],
            vec![3.0, 0.5, 0.0],
            vec![3.5, 2.0, 1.0],
            vec![2.0, 2.5, 1.5],
        ];
        let p = Blended::new(&m, &w, &[0.5, 0.4]);
        let (v, a) = ([1.0, 0.8, 0.6], [2.0, 1.5, 3.0]);
        let t = p.time_optimal(&v, &a).unwrap().last().unwrap()[0];
        let reference = phase_plane(&p, &v, &a, 200_000);
        eprintln!("two corners: TOPP-RA {t} s, phase plane {reference} s");
        assert!(
            (t - reference).abs() < 0.01 * reference,
            "{t} vs {reference}"
        );
    }
}
