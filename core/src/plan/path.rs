//! Plans: ordered segments, each on one edge of the graph, timed.
//!
//! A segment follows its waypoints along straight pieces joined by circular arcs (its
//! `blends`), timed time-optimally under velocity and acceleration limits along that
//! path (its `knots`; the module `topp` says how): it stops only at its ends and at the corners
//! kept sharp. Plans saved before blends existed have no knots: there every piece between
//! two waypoints is a rest-to-rest move with a normalised trapezoid profile (accelerate for
//! a fraction `r` of its time, cruise, brake for `r`), and they play as they did.

use super::topp;
use crate::bounds;
use crate::cell::Cell;
use crate::graph::Graph;
use crate::model::{forward_kinematics, space, Data, Model};
use nalgebra::{DVector, Isometry3};

/// One segment of a plan: a motion along one edge.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Segment {
    /// The edge's name.
    pub edge: String,
    /// The state it starts in.
    pub from: String,
    /// The state it ends in.
    pub to: String,
    /// Waypoints of the whole cell (objects included); robots move along the path through
    /// them, resting objects stay, a carried object follows its gripper.
    pub waypoints: Vec<Vec<f64>>,
    /// Time at each waypoint (s), from the plan's start: the first is the segment's start,
    /// the last its end. With `knots`, an interior waypoint's time is when the path passes
    /// the middle of its corner's arc (the waypoint itself where the corner is kept).
    pub times: Vec<f64>,
    /// Acceleration fraction of each piece's trapezoid (segments without `knots`; with
    /// them, unused and 0.5, one per piece still).
    pub fractions: Vec<f64>,
    /// With `knots`: the blend of each interior waypoint (one per waypoint but the first
    /// and the last): the path leaves the incoming piece that far before the waypoint (in
    /// the norm of the robot coordinates, rad or m) for a circular arc tangent to both
    /// pieces, and joins the outgoing piece as far after it; 0 keeps the corner, where the
    /// path stops.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub blends: Vec<f64>,
    /// The time-optimal timing along the blended path: knots `[τ, s, ṡ]` — time since the
    /// segment's start (s), arc length along the path in the robot coordinates, and its
    /// rate — with `s̈` constant between two knots, at rest at both ends. Empty in plans
    /// saved before it existed: their pieces run rest-to-rest by their trapezoids.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub knots: Vec<[f64; 3]>,
    /// Each carried object: its first coordinate, the gripper's link, and the object's
    /// pose in that link (`x y z qx qy qz qw`). Plans saved when a segment carried at most
    /// one object (`null` or one triple) read back too.
    #[serde(default, deserialize_with = "carried_compat")]
    pub carried: Vec<(usize, usize, [f64; 7])>,
    /// For a segment of a gait (a stratified system's plan): the flow it follows. Its
    /// waypoints are that flow mapped to the robots' joints, tick by tick.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flow: Option<Flow>,
}

/// One flow of a gait: a field of a stratified system on its stratum, for a signed time.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Flow {
    /// The field (a switching field: `lift C` or `lower C`).
    pub field: String,
    /// The contacts down while it flows.
    pub stratum: Vec<String>,
    /// Its input: how long it flows (signed, in the field's units).
    pub time: f64,
}

/// One carried object of a segment: first coordinate, gripper link, pose in the link.
type Carried = (usize, usize, [f64; 7]);

fn carried_compat<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<Carried>, D::Error> {
    #[derive(serde::Deserialize)]
    #[serde(untagged)]
    enum Repr {
        One(Option<Carried>),
        Many(Vec<Carried>),
    }
    Ok(match serde::Deserialize::deserialize(d)? {
        Repr::One(c) => c.into_iter().collect(),
        Repr::Many(v) => v,
    })
}

impl Segment {
    /// Start time (s).
    pub fn start(&self) -> f64 {
        self.times[0]
    }
    /// End time (s).
    pub fn end(&self) -> f64 {
        *self.times.last().unwrap_or(&0.0)
    }

    /// The checks of [`Plan::validate`] on `blends` and `knots` (segment `k`).
    fn validate_timing(&self, k: usize) -> crate::Result<()> {
        use crate::Error::PlanMismatch;
        let n = self.waypoints.len();
        if self.knots.is_empty() {
            if !self.blends.is_empty() {
                return Err(PlanMismatch(format!(
                    "segment {k} has {} blends and no knots: blends shape only a path timed along it by knots",
                    self.blends.len()
                )));
            }
            return Ok(());
        }
        if self.blends.len() != n.saturating_sub(2) {
            return Err(PlanMismatch(format!(
                "segment {k} has {n} waypoints and {} blends (one per waypoint but the first and the last)",
                self.blends.len()
            )));
        }
        for (i, &b) in self.blends.iter().enumerate() {
            bounds::PLAN_BLEND.check(&format!("segment {k}: blends[{i}]"), b)?;
        }
        let what = |i: usize, f: &str| format!("segment {k}: knots[{i}] {f}");
        for (i, &[t, s, v]) in self.knots.iter().enumerate() {
            bounds::PLAN_DURATION.check(&what(i, "time"), t)?;
            bounds::PLAN_ARC_LENGTH.check(&what(i, "arc length"), s)?;
            bounds::PLAN_PATH_SPEED.check(&what(i, "speed"), v)?;
            if i == 0 && [t, s] != [0.0; 2] {
                return Err(PlanMismatch(format!(
                    "segment {k}: knots[0] is [{t}, {s}, {v}]: a segment's timing starts at time 0 and arc length 0 (its start)"
                )));
            }
            if i == 0 {
                continue;
            }
            let [t0, s0, v0] = self.knots[i - 1];
            if t < t0 || s < s0 {
                return Err(PlanMismatch(format!(
                    "segment {k}: knots[{i}] is [{t}, {s}, {v}], before knots[{}] = [{t0}, {s0}, {v0}]: time and arc length must not decrease",
                    i - 1
                )));
            }
            // s̈ constant between knots: the arc length covered is the mean speed times the
            // time. Rounding in the timing is far below this tolerance.
            let covered = 0.5 * (v0 + v) * (t - t0);
            if (covered - (s - s0)).abs() > 1e-6 * (1.0 + (s - s0)) {
                return Err(PlanMismatch(format!(
                    "segment {k}: knots[{i}]: from knots[{}], {} of arc length at speeds from {v0} to {v} takes {} s, not {} s",
                    i - 1,
                    s - s0,
                    2.0 * (s - s0) / (v0 + v),
                    t - t0
                )));
            }
        }
        let [t, _, _] = self.knots[self.knots.len() - 1];
        let (start, end) = (self.times.first().copied().unwrap_or(0.0), self.end());
        if (start + t - end).abs() > 1e-9 * end.max(1.0) {
            return Err(PlanMismatch(format!(
                "segment {k}: knots end {t} s after the segment's start ({start} s), its times at {end} s"
            )));
        }
        Ok(())
    }

    /// The checks of [`Plan::check`] on `blends` and `knots` (segment `k`): no blend
    /// reaches past half of a piece beside it, and the knots end where the path does.
    /// (Sampling does not need them: it caps blends at half a piece and clamps `s`.)
    fn fits_timing(&self, model: &Model, k: usize) -> crate::Result<()> {
        use crate::Error::PlanMismatch;
        // Counts and ranges first: the lengths below index the waypoints by them.
        self.validate_timing(k)?;
        if self.knots.is_empty() {
            return Ok(());
        }
        let w = &self.waypoints;
        for (i, &b) in self.blends.iter().enumerate() {
            let half =
                0.5 * topp::piece_length(model, w, i).min(topp::piece_length(model, w, i + 1));
            if b > half * (1.0 + 1e-9) {
                return Err(PlanMismatch(format!(
                    "segment {k}: blends[{i}] is {b}, more than half ({half}) of a piece beside waypoint {}",
                    i + 1
                )));
            }
        }
        let length = topp::path_length(model, w, &self.blends);
        let [_, s, _] = self.knots[self.knots.len() - 1];
        if (s - length).abs() > 1e-6 * (1.0 + length) {
            return Err(PlanMismatch(format!(
                "segment {k}: knots end at arc length {s}, where the path through its waypoints is {length} long"
            )));
        }
        Ok(())
    }

    /// The path speed `ṡ` the segment starts with: 0 (at rest) but where the plan passes
    /// from the segment before without stopping.
    pub fn start_speed(&self) -> f64 {
        self.knots.first().map_or(0.0, |k| k[2])
    }

    /// The path speed `ṡ` the segment ends with (0: at rest).
    pub fn end_speed(&self) -> f64 {
        self.knots.last().map_or(0.0, |k| k[2])
    }

    /// The robot coordinates' velocity where the segment starts (`end` false) or ends: the
    /// path speed along the unit direction of its first or last piece (an arc at a corner
    /// is tangent to both of its pieces and never takes a whole one, so the path leaves
    /// and reaches the ends along them).
    fn end_velocity(&self, model: &Model, end: bool) -> Vec<f64> {
        let (speed, w) = if end {
            let n = self.waypoints.len();
            (self.end_speed(), &self.waypoints[n.saturating_sub(2)..])
        } else {
            (
                self.start_speed(),
                &self.waypoints[..self.waypoints.len().min(2)],
            )
        };
        let len = if w.len() == 2 {
            topp::piece_length(model, w, 0)
        } else {
            0.0
        };
        topp::robot_coords(model)
            .map(|(q, _)| {
                if len > 0.0 && speed != 0.0 {
                    speed * (w[1][q] - w[0][q]) / len
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// Take `knots` (a timing along the path through the waypoints with the segment's
    /// blends) from `start` (s): sets `knots`, and the waypoints' `times` where the path
    /// passes their corners.
    pub(crate) fn set_timing(&mut self, model: &Model, start: f64, knots: Vec<[f64; 3]>) {
        let n = self.waypoints.len();
        let path = topp::Blended::new(model, &self.waypoints, &self.blends);
        let end = knots.last().map_or(0.0, |k| k[0]);
        self.times = std::iter::once(start)
            .chain(
                path.corner_s
                    .iter()
                    .map(|&s| start + topp::tau_at(&knots, s)),
            )
            .chain(std::iter::once(start + end))
            .collect();
        self.fractions = vec![0.5; n.saturating_sub(1)];
        self.knots = knots;
    }

    /// Time the segment from `start` (s) along the path through its waypoints with its
    /// `blends` (missing ones are 0: corners kept), time-optimally under `vmax` and `amax`
    /// (per velocity coordinate of `model`; only the robot coordinates count): sets
    /// `knots`, `times` and `fractions`. Where no finite timing exists along the path (a
    /// zero velocity limit on a coordinate that moves), the pieces are timed rest-to-rest
    /// with trapezoids instead, as before blends existed.
    pub fn retime(&mut self, model: &Model, start: f64, vmax: &[f64], amax: &[f64]) {
        let n = self.waypoints.len();
        let coords: Vec<(usize, usize)> = topp::robot_coords(model).collect();
        let v: Vec<f64> = coords.iter().map(|&(_, k)| vmax[k]).collect();
        let a: Vec<f64> = coords.iter().map(|&(_, k)| amax[k]).collect();
        self.blends.resize(n.saturating_sub(2), 0.0);
        let path = topp::Blended::new(model, &self.waypoints, &self.blends);
        let knots = if n >= 2 {
            path.time_optimal(&v, &a)
        } else {
            None
        };
        if let Some(knots) = knots {
            self.set_timing(model, start, knots);
            return;
        }
        self.blends.clear();
        self.knots.clear();
        let mut t = start;
        self.times = vec![t];
        self.fractions.clear();
        for w in self.waypoints.windows(2) {
            let mut delta = vec![0.0; vmax.len()];
            for &(q, k) in &coords {
                delta[k] = w[1][q] - w[0][q];
            }
            let (dt, r) = timing(&delta, vmax, amax);
            t += dt;
            self.times.push(t);
            self.fractions.push(r);
        }
    }
}

/// A time-parameterised path of the whole cell, split into segments labelled by edge.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Plan {
    /// Segments in order.
    pub segments: Vec<Segment>,
    /// Names of the configuration coordinates.
    pub q_names: Vec<String>,
    /// Time spent by the RRT (s).
    pub planning_time: f64,
    /// Time spent shortening and timing the path (s).
    pub optimization_time: f64,
    /// The seed that produced it.
    pub seed: u64,
}

/// Fraction of the way done at fraction `u` of a piece's time.
///
/// In the ramps `u / r` (and `(1 − u) / r`) is below 1, so it is formed first: `v / r`
/// alone overflows for a subnormal `r` (a plan file may hold `1e-320`), and `∞ · 0` at the
/// ramp's start would be a NaN.
pub fn profile(u: f64, r: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    let v = 1.0 / (1.0 - r);
    if r <= 0.0 {
        u
    } else if u < r {
        0.5 * v * u * (u / r)
    } else if u <= 1.0 - r {
        0.5 * v * r + v * (u - r)
    } else {
        let w = 1.0 - u;
        1.0 - 0.5 * v * w * (w / r)
    }
}

/// Duration and acceleration fraction of a rest-to-rest move by `delta`: with fraction
/// `r` a coordinate moving `d` in time `T` peaks at speed `d/(T(1−r))` and accelerates at
/// `d/(T² r(1−r))`; the smallest `T` over a grid of `r` is taken.
pub fn timing(delta: &[f64], vmax: &[f64], amax: &[f64]) -> (f64, f64) {
    let mut best = (0.0, 0.5);
    for step in 1..=10 {
        let r = 0.05 * step as f64;
        let mut t = 0.0f64;
        for k in 0..delta.len() {
            let d = delta[k].abs();
            if d > 0.0 {
                t = t
                    .max(d / (vmax[k] * (1.0 - r)))
                    .max((d / (amax[k] * r * (1.0 - r))).sqrt());
            }
        }
        if step == 1 || t < best.0 {
            best = (t, r);
        }
    }
    best
}

fn pose_from(p: &[f64; 7]) -> Isometry3<f64> {
    space::pose_in_slice(p, 0)
}

impl Plan {
    /// Total duration (s).
    pub fn duration(&self) -> f64 {
        self.segments.last().map_or(0.0, Segment::end)
    }

    /// Index of the segment running at time `t`.
    pub fn segment_at(&self, t: f64) -> usize {
        self.segments
            .iter()
            .position(|s| t <= s.end())
            .unwrap_or(self.segments.len().saturating_sub(1))
    }

    /// The configuration of the whole cell at time `t` (clamped to the plan).
    pub fn at(&self, cell: &Cell, t: f64) -> DVector<f64> {
        self.at_with(cell, &mut Data::new(&cell.model), t)
    }

    /// [`Plan::at`] with the caller's kinematic buffers, for sampling every tick without
    /// allocating them again.
    pub fn at_with(&self, cell: &Cell, data: &mut Data, t: f64) -> DVector<f64> {
        let mut q = DVector::zeros(cell.model.nq());
        self.at_into(cell, data, t, &mut q);
        q
    }

    /// [`Plan::at`] written into `q` (of the cell's size), allocating nothing.
    pub fn at_into(&self, cell: &Cell, data: &mut Data, t: f64, q: &mut DVector<f64>) {
        let t = t.clamp(0.0, self.duration());
        let seg = &self.segments[self.segment_at(t)];
        if seg.knots.is_empty() {
            let k = seg.times.windows(2).position(|w| t <= w[1]).unwrap_or(0);
            let last = seg.waypoints.len() - 1;
            let (a, b) = (
                &seg.waypoints[k.min(last)],
                &seg.waypoints[(k + 1).min(last)],
            );
            let (t0, t1) = (seg.times[k.min(last)], seg.times[(k + 1).min(last)]);
            let u = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
            let s = profile(u, seg.fractions.get(k).copied().unwrap_or(0.5));
            cell.space.interpolate_into(a, b, s, q.as_mut_slice());
        } else {
            let s = topp::s_at(&seg.knots, t - seg.start());
            topp::point_at(
                &cell.space,
                &cell.model,
                &seg.waypoints,
                &seg.blends,
                s,
                q.as_mut_slice(),
            );
        }
        if !seg.carried.is_empty() {
            forward_kinematics(&cell.model, data, q);
        }
        for &(qi, link, pose) in &seg.carried {
            space::set_pose_in(q, qi, &(data.link_poses[link] * pose_from(&pose)));
        }
    }

    /// The plan as JSON (to execute later or elsewhere).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// A plan read back from [`Plan::to_json`], checked with [`Plan::validate`].
    pub fn from_json(text: &str) -> crate::Result<Plan> {
        let plan: Plan = serde_json::from_str(text)
            .map_err(|e| crate::Error::PlanMismatch(format!("not a plan: {e}")))?;
        plan.validate()
            .map_err(|e| crate::Error::PlanMismatch(format!("not a plan: {e}")))?;
        Ok(plan)
    }

    /// Check the plan on its own (a plan read from a file, or made by hand): at least one
    /// segment; in each, as many times as waypoints and one acceleration fraction per
    /// piece; each segment starting in the state the one before ends in; every waypoint of
    /// `q_names.len()` finite values; times finite, the first at 0, each segment starting
    /// when the one before ends, never decreasing, the whole at
    /// most [`bounds::PLAN_DURATION`]; fractions in [`bounds::PLAN_FRACTION`]; every
    /// carried object held at a finite pose, at most [`bounds::MAX_LENGTH`] from its link
    /// on each axis, whose quaternion is neither zero nor too long to normalise; blends
    /// only with knots, one per interior waypoint, in [`bounds::PLAN_BLEND`]; knots from
    /// `[0, 0, 0]`, times, arc lengths and speeds in range and never decreasing, each
    /// consistent with the one before at constant `s̈`, the last at rest when the
    /// segment's times end. Errors name the segment and the field.
    pub fn validate(&self) -> crate::Result<()> {
        use crate::Error::PlanMismatch;
        if self.segments.is_empty() {
            return Err(PlanMismatch("it has no segments".into()));
        }
        for (what, v) in [
            ("planning_time", self.planning_time),
            ("optimization_time", self.optimization_time),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(crate::Error::out_of_range(what, v, "[0, ∞) s, finite"));
            }
        }
        let nq = self.q_names.len();
        let mut previous_end = 0.0;
        for (k, s) in self.segments.iter().enumerate() {
            let n = s.waypoints.len();
            if n == 0 || s.times.len() != n || s.fractions.len() + 1 != n {
                return Err(PlanMismatch(format!(
                    "segment {k} has {n} waypoints, {} times and {} fractions (one time per waypoint, one fraction per piece between them)",
                    s.times.len(),
                    s.fractions.len()
                )));
            }
            for field in [("edge", &s.edge), ("from", &s.from), ("to", &s.to)] {
                if field.1.trim().is_empty() {
                    return Err(PlanMismatch(format!("segment {k}: `{}` is empty", field.0)));
                }
            }
            if k > 0 && s.from != self.segments[k - 1].to {
                return Err(PlanMismatch(format!(
                    "segment {k}: `from` is `{}`, but segment {} ends in `{}`",
                    s.from,
                    k - 1,
                    self.segments[k - 1].to
                )));
            }
            for (i, w) in s.waypoints.iter().enumerate() {
                if w.len() != nq {
                    return Err(PlanMismatch(format!(
                        "segment {k}: waypoints[{i}] has {} values for {nq} coordinates",
                        w.len()
                    )));
                }
                if let Some(c) = w.iter().position(|v| !v.is_finite()) {
                    return Err(PlanMismatch(format!(
                        "segment {k}: waypoints[{i}][{c}] (`{}`) is {}, not a finite number",
                        self.q_names[c], w[c]
                    )));
                }
            }
            for (i, &t) in s.times.iter().enumerate() {
                let what = || format!("segment {k}: times[{i}]");
                bounds::PLAN_DURATION.check(&what(), t)?;
                let before = if i == 0 { previous_end } else { s.times[i - 1] };
                if i == 0 && t != before {
                    return Err(PlanMismatch(format!(
                        "{}: the segment starts at {t} s, {}",
                        what(),
                        if k == 0 {
                            "a plan starts at 0 s".to_string()
                        } else {
                            format!("where segment {} ends at {before} s", k - 1)
                        }
                    )));
                }
                if t < before {
                    return Err(PlanMismatch(format!(
                        "{}: {t} s comes before times[{}] = {before} s: times must not decrease",
                        what(),
                        i - 1
                    )));
                }
            }
            previous_end = s.end();
            for (i, &r) in s.fractions.iter().enumerate() {
                bounds::PLAN_FRACTION.check(&format!("segment {k}: fractions[{i}]"), r)?;
            }
            s.validate_timing(k)?;
            for (i, (_, _, pose)) in s.carried.iter().enumerate() {
                let quat = &pose[3..];
                // Finite entries can still square past f64 (1e308): such a quaternion
                // normalises to zero.
                let norm = quat.iter().map(|v| v * v).sum::<f64>().sqrt();
                if pose.iter().any(|v| !v.is_finite())
                    || !norm.is_finite()
                    || norm < bounds::MIN_QUATERNION_NORM
                {
                    return Err(PlanMismatch(format!(
                        "segment {k}: carried[{i}] holds its object at {pose:?}: not a pose (x y z qx qy qz qw, finite, the quaternion not zero)"
                    )));
                }
                // An object held 1e308 m from its link would sample to infinite positions.
                for (c, &v) in pose[..3].iter().enumerate() {
                    if v.abs() > bounds::MAX_LENGTH {
                        return Err(crate::Error::out_of_range(
                            format!("segment {k}: carried[{i}] position {}", ["x", "y", "z"][c]),
                            bounds::show(v),
                            format!("[-{0}, {0}] m", bounds::MAX_LENGTH),
                        ));
                    }
                }
            }
        }
        // A plan passes from one segment to the next without stopping only at the speed
        // the one before ends with; it starts and ends at rest.
        for (k, s) in self.segments.iter().enumerate() {
            let before = if k == 0 {
                0.0
            } else {
                self.segments[k - 1].end_speed()
            };
            let after = if k + 1 == self.segments.len() {
                0.0
            } else {
                self.segments[k + 1].start_speed()
            };
            let (v0, v1) = (s.start_speed(), s.end_speed());
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()));
            if !close(v0, before) || !close(v1, after) {
                let (which, v, other, i) = if close(v0, before) {
                    ("ends", v1, after, s.knots.len().saturating_sub(1))
                } else {
                    ("starts", v0, before, 0)
                };
                return Err(PlanMismatch(format!(
                "segment {k}: knots[{i}]: the segment {which} at path speed {v}, where {}: the plan would jump in speed (it starts and ends at rest, and passes from a segment to the next at the speed they share)",
                if other == 0.0 {
                    "the plan is at rest".to_string()
                } else {
                    format!("the segment beside it is at {other}")
                }
            )));
            }
        }
        Ok(())
    }

    /// Whether this plan (read from a file, say) fits `cell`: the same coordinates, every
    /// waypoint a configuration of the cell (floating joints' quaternions not zero) within
    /// its joint limits, and every carried object an object of the cell, held by one of
    /// its links at a finite pose with a non-zero quaternion; no blend past half of a piece
    /// beside it, knots ending where the path ends. Sampling a plan that does not fit would
    /// index past the cell's links and coordinates.
    pub fn check(&self, cell: &Cell) -> crate::Result<()> {
        let bad =
            |m: String| crate::Error::PlanMismatch(format!("the plan does not fit this cell: {m}"));
        self.fits(cell).map_err(|e| bad(e.to_string()))?;
        self.validate().map_err(|e| bad(e.to_string()))?;
        for (k, s) in self.segments.iter().enumerate() {
            for (i, w) in s.waypoints.iter().enumerate() {
                cell.model
                    .check_limits(&DVector::from_column_slice(w), bounds::PLAN_LIMIT_TOLERANCE)
                    .map_err(|e| bad(format!("segment {k}: waypoints[{i}]: {e}")))?;
            }
            s.fits_timing(&cell.model, k)
                .map_err(|e| bad(e.to_string()))?;
            // Passed without stopping: the same configuration, the same joint velocities.
            if let Some(next) = self.segments.get(k + 1) {
                if s.end_speed() > 0.0 {
                    let (a, b) = (s.waypoints.last(), next.waypoints.first());
                    let same = matches!((a, b), (Some(a), Some(b)) if a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-9 * (1.0 + x.abs())));
                    let (va, vb) = (
                        s.end_velocity(&cell.model, true),
                        next.end_velocity(&cell.model, false),
                    );
                    let jump = va
                        .iter()
                        .zip(&vb)
                        .map(|(x, y)| (x - y).abs())
                        .fold(0.0, f64::max);
                    if !same || jump > 1e-6 * (1.0 + s.end_speed()) {
                        return Err(bad(format!(
                            "segment {k} ends moving (path speed {}), but segment {} does not go on from there at the same joint velocities ({})",
                            s.end_speed(),
                            k + 1,
                            if same { format!("they differ by up to {jump:.3e}") } else { "it starts elsewhere".to_string() }
                        )));
                    }
                }
            }
        }
        Ok(())
    }

    /// What sampling and executing the plan on `cell` needs, short of the joint limits:
    /// the same coordinates, every waypoint a configuration of the cell, carried objects
    /// objects of the cell held by its links.
    pub(crate) fn fits(&self, cell: &Cell) -> crate::Result<()> {
        let bad = |m: String| crate::Error::PlanMismatch(m);
        if self.q_names != cell.model.q_names() {
            return Err(bad(format!(
                "it has coordinates {:?}, the cell {:?}",
                self.q_names,
                cell.model.q_names()
            )));
        }
        for (k, s) in self.segments.iter().enumerate() {
            for (i, w) in s.waypoints.iter().enumerate() {
                cell.model
                    .check_configuration(&DVector::from_column_slice(w))
                    .map_err(|e| bad(format!("segment {k}: waypoints[{i}]: {e}")))?;
            }
            for (i, &(qi, link, _)) in s.carried.iter().enumerate() {
                if !cell.objects.iter().any(|o| o.q_index == qi) {
                    return Err(bad(format!(
                        "segment {k}: carried[{i}] is an object at coordinate {qi}, where the cell has none"
                    )));
                }
                if link >= cell.model.links().len() {
                    return Err(bad(format!(
                        "segment {k}: carried[{i}] is an object held on link {link}, the cell has {} links",
                        cell.model.links().len()
                    )));
                }
            }
        }
        Ok(())
    }

    /// Whether this plan runs on `graph`: every segment's edge is an edge of the graph,
    /// from and to the states the segment names. Errors name the segment.
    pub fn check_graph(&self, graph: &Graph) -> crate::Result<()> {
        for (k, s) in self.segments.iter().enumerate() {
            let e = graph
                .edge(&s.edge)
                .map_err(|e| crate::Error::PlanMismatch(format!("segment {k}: `edge`: {e}")))?;
            let e = &graph.edges[e];
            let (from, to) = (&graph.states[e.from].name, &graph.states[e.to].name);
            if *from != s.from || *to != s.to {
                return Err(crate::Error::PlanMismatch(format!(
                    "segment {k}: edge `{}` goes from `{from}` to `{to}` in the graph, the plan says from `{}` to `{}`",
                    s.edge, s.from, s.to
                )));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn carried_objects_read_back_in_both_formats() {
        let seg = |carried: &str| {
            format!(
                r#"{{"segments": [{{"edge": "e", "from": "a", "to": "b", "waypoints": [[0.0], [1.0]],
                "times": [0.0, 1.0], "fractions": [0.5], "carried": {carried}}}],
                "q_names": ["x"], "planning_time": 0.0, "optimization_time": 0.0, "seed": 1}}"#
            )
        };
        let pose = [0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 1.0];
        // Before several objects could be carried: none, or one triple.
        let none = Plan::from_json(&seg("null")).unwrap();
        assert!(none.segments[0].carried.is_empty());
        let one = Plan::from_json(&seg("[7, 3, [0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 1.0]]")).unwrap();
        assert_eq!(one.segments[0].carried, vec![(7, 3, pose)]);
        // Now: a list, written and read back unchanged.
        let mut two = one.clone();
        two.segments[0].carried.push((14, 9, pose));
        let back = Plan::from_json(&two.to_json()).unwrap();
        assert_eq!(back.segments[0].carried, vec![(7, 3, pose), (14, 9, pose)]);
        assert!(Plan::from_json(&seg("[1, 2]")).is_err());
    }

    #[test]
    fn profile_is_monotone_and_respects_limits() {
        // One joint, 1 rad, 1 rad/s, 2 rad/s²: the optimum trapezoid takes d/v + v/a = 1.5 s;
        // the grid of fractions gets within 3 %.
        let (t, r) = timing(&[1.0], &[1.0], &[2.0]);
        assert!((1.5..1.5 * 1.03).contains(&t), "{t} {r}");
        let v = 1.0 / (t * (1.0 - r));
        let a = 1.0 / (t * t * r * (1.0 - r));
        assert!(v <= 1.0 + 1e-12 && a <= 2.0 + 1e-12);
        let mut prev = 0.0;
        for i in 0..=100 {
            let s = profile(i as f64 / 100.0, r);
            assert!(s >= prev - 1e-15);
            prev = s;
        }
        assert!((profile(1.0, r) - 1.0).abs() < 1e-15 && profile(0.0, r) == 0.0);
        assert!((profile(0.5, 0.3) - 0.5).abs() < 1e-15);
    }

    /// Found by the plan-file fuzzer: a carried object held 1e308 m from its link (finite,
    /// so accepted) sampled to infinite coordinates; a quaternion of 1e308 entries, whose
    /// norm overflows, normalised to zero.
    #[test]
    fn carried_poses_far_away_or_too_long_to_normalise_are_refused() {
        let plan = |pose: &str| {
            format!(
                r#"{{"segments": [{{"edge": "e", "from": "a", "to": "b", "waypoints": [[0.0], [1.0]],
                "times": [0.0, 1.0], "fractions": [0.5], "carried": [[7, 3, {pose}]]}}],
                "q_names": ["x"], "planning_time": 0.0, "optimization_time": 0.0, "seed": 1}}"#
            )
        };
        let e = Plan::from_json(&plan("[0.0, 1e308, 0.0, 0.0, 0.0, 0.0, 1.0]")).unwrap_err();
        assert!(
            e.to_string().contains(
                "segment 0: carried[0] position y must be in [-10000, 10000] m, got 1e308"
            ),
            "{e}"
        );
        let e = Plan::from_json(&plan("[0.0, 0.0, 0.0, 1e308, 1e308, 0.0, 0.0]")).unwrap_err();
        assert!(e.to_string().contains("not a pose"), "{e}");
        assert!(Plan::from_json(&plan("[0.0, 1e4, -1e4, 0.0, 0.0, 0.0, 2.0]")).is_ok());
    }

    /// Found by the plan-file fuzzer: a fraction of 1e-320 (in range) made `profile(0, r)`
    /// a NaN, `∞ · 0`, and so the loaded plan's first configuration.
    #[test]
    fn profile_is_finite_for_subnormal_fractions() {
        for r in [1e-320, 5e-324, 1e-310, f64::MIN_POSITIVE, 1e-300] {
            for u in [0.0, 1e-323, r / 2.0, r, 0.5, 1.0 - r, 1.0 - 1e-16, 1.0] {
                let s = profile(u, r);
                assert!((0.0..=1.0).contains(&s), "profile({u:e}, {r:e}) = {s}");
            }
            assert_eq!((profile(0.0, r), profile(1.0, r)), (0.0, 1.0));
        }
    }
}
