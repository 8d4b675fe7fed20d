//! Validation of the straight path between two configurations, without tunnelling.
//!
//! Conservative advancement: at each checked point every pair's distance `d` is known,
//! and no point of either geometry moves faster than `B` per unit of path parameter
//! (levers × joint rates, see [`CollisionChecker::new`]). The pair cannot touch before
//! `s + d / (B_a + B_b)`, so stepping by the smallest such amount over all pairs misses
//! nothing. A pair closer than the checker's tolerance counts as a collision.

use super::check::{Attachment, CollisionChecker, CollisionData};
use crate::model::{ConfigSpace, JointKind, Model};
use nalgebra::{DVector, Quaternion, UnitQuaternion};

/// The outcome of validating a path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PathValidation {
    /// No checked pair comes closer than the tolerance anywhere on the path.
    Free {
        /// Configurations checked.
        steps: usize,
    },
    /// The path is blocked.
    Collision {
        /// Path parameter in [0, 1] of the first configuration found in collision.
        s: f64,
        /// The pair in collision there.
        pair: (usize, usize),
        /// Configurations checked.
        steps: usize,
    },
}

impl PathValidation {
    /// Whether the path is free.
    pub fn is_free(&self) -> bool {
        matches!(self, PathValidation::Free { .. })
    }
}

/// Straight-path validation for a model.
pub trait PathCheck {
    /// Validate the interpolated path from `a` to `b` (see the module docs).
    fn validate_path(
        &self,
        model: &Model,
        space: &ConfigSpace,
        data: &mut CollisionData,
        a: &DVector<f64>,
        b: &DVector<f64>,
    ) -> PathValidation;
}

fn quat(q: &DVector<f64>, i: usize) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q[i + 3], q[i], q[i + 1], q[i + 2]))
}

/// Per joint, the (linear, angular) speed of its motion per unit of path parameter.
fn joint_rates(model: &Model, a: &DVector<f64>, b: &DVector<f64>, rates: &mut [(f64, f64)]) {
    for (ji, j) in model.joints().iter().enumerate() {
        let m = j.mimic.map_or(1.0, |m| m.multiplier.abs());
        let i = j.q_index;
        rates[ji] = match j.kind {
            JointKind::Fixed => (0.0, 0.0),
            JointKind::Revolute | JointKind::Continuous => (0.0, m * (b[i] - a[i]).abs()),
            JointKind::Prismatic => (m * (b[i] - a[i]).abs(), 0.0),
            JointKind::Planar => (
                ((b[i] - a[i]).powi(2) + (b[i + 1] - a[i + 1]).powi(2)).sqrt(),
                (b[i + 2] - a[i + 2]).abs(),
            ),
            JointKind::Floating => {
                let dt = ((b[i] - a[i]).powi(2)
                    + (b[i + 1] - a[i + 1]).powi(2)
                    + (b[i + 2] - a[i + 2]).powi(2))
                .sqrt();
                (dt, quat(a, i + 3).angle_to(&quat(b, i + 3)))
            }
        };
    }
}

impl PathCheck for CollisionChecker {
    fn validate_path(
        &self,
        model: &Model,
        space: &ConfigSpace,
        data: &mut CollisionData,
        a: &DVector<f64>,
        b: &DVector<f64>,
    ) -> PathValidation {
        self.validate_motion(
            model,
            data,
            a,
            b,
            &mut |s| space.interpolate(a, b, s),
            &[],
            &|_, _| false,
            &[],
        )
    }
}

impl CollisionChecker {
    /// Validate a motion whose configuration at `s ∈ [0, 1]` is `at(s)`, with joint
    /// coordinates moving linearly from `a` to `b` (their rates bound the speeds), an
    /// the held objects carried by links, and pairs `skip` leaves unchecked.
    ///
    /// The path parameters `probes` are looked at first, each with an overlap test of the
    /// pairs the march would measure: most motions a shortcut tries are blocked somewhere
    /// in their middle, and the march from `a` would measure every step up to there. An
    /// overlap there is one the march finds too (its steps keep every pair's distance
    /// above half the tolerance), so free or not is the same answer, only sooner; a
    /// collision found at a probe reports that probe's `s`, not the first colliding one.
    #[allow(clippy::too_many_arguments)] // the motion, what it carries and what it skips
    pub fn validate_motion(
        &self,
        model: &Model,
        data: &mut CollisionData,
        a: &DVector<f64>,
        b: &DVector<f64>,
        at: &mut dyn FnMut(f64) -> DVector<f64>,
        attached: &[Attachment],
        skip: &dyn Fn(usize, usize) -> bool,
        probes: &[f64],
    ) -> PathValidation {
        let mut rates = std::mem::take(&mut data.rates);
        joint_rates(model, a, b, &mut rates);
        let speed = |levers: &[(usize, f64)]| -> f64 {
            levers
                .iter()
                .map(|&(j, lever)| rates[j].0 + lever * rates[j].1)
                .sum()
        };
        let mut speeds: Vec<f64> = self.levers.iter().map(|l| speed(l)).collect();
        for att in attached {
            for &g in &att.geometries {
                let geo = &model.geometries[g];
                let c = att.offset * nalgebra::Point3::from(geo.center());
                let levers = CollisionChecker::levers_at(
                    model,
                    att.link,
                    c.coords.norm() + geo.bounding_radius(),
                );
                speeds[g] = speed(&levers);
            }
        }
        // Each pair is safe up to the path parameter its last distance allows; it is
        // measured again only when the path gets there.
        let mut safe_until: Vec<f64> = self
            .pairs()
            .iter()
            .map(|&(ga, gb)| {
                if skip(ga, gb) || speeds[ga] + speeds[gb] == 0.0 {
                    f64::INFINITY
                } else {
                    0.0
                }
            })
            .collect();
        let mut steps = 0;
        for &p in probes {
            let q = at(p);
            self.update_attached(model, data, &q, attached);
            steps += 1;
            let pairs = self.pairs();
            if let Some(k) = (0..pairs.len())
                .find(|&k| safe_until[k] == 0.0 && Self::hit(model, data, pairs[k].0, pairs[k].1))
            {
                data.rates = rates;
                return PathValidation::Collision {
                    s: p,
                    pair: pairs[k],
                    steps,
                };
            }
        }
        let mut s = 0.0;
        let result = loop {
            let q = at(s);
            self.update_attached(model, data, &q, attached);
            steps += 1;
            let mut hit = None;
            for (k, &(ga, gb)) in self.pairs().iter().enumerate() {
                if safe_until[k] > s {
                    continue;
                }
                let v = speeds[ga] + speeds[gb];
                // Far pairs need no exact distance: the sphere gap already allows the
                // whole remaining path.
                let cutoff = v * (1.0 - s) + self.tolerance;
                let d = CollisionChecker::pair_distance(model, data, ga, gb, cutoff);
                if d < self.tolerance {
                    hit = Some((ga, gb));
                    break;
                }
                safe_until[k] = s + (d - self.tolerance * 0.5) / v;
            }
            if let Some(pair) = hit {
                break PathValidation::Collision { s, pair, steps };
            }
            if s >= 1.0 {
                break PathValidation::Free { steps };
            }
            // Pairs whose bodies do not move on this motion are as the endpoints are (the
            // caller checks those exactly), so a resting contact stays allowed.
            let next = safe_until.iter().copied().fold(f64::INFINITY, f64::min);
            s = next.min(1.0);
        };
        data.rates = rates;
        result
    }

    /// The first colliding pair at `q` with held objects and skipped pairs, if any.
    pub fn first_collision_with(
        &self,
        model: &Model,
        data: &mut CollisionData,
        q: &DVector<f64>,
        attached: &[Attachment],
        skip: &dyn Fn(usize, usize) -> bool,
    ) -> Option<(usize, usize)> {
        self.update_attached(model, data, q, attached);
        self.pairs()
            .iter()
            .copied()
            .find(|&(a, b)| !skip(a, b) && CollisionChecker::hit(model, data, a, b))
    }
}
