//! Pose goals: a configuration of the cell where a gripper's frame is at a given pose.
//! The projector (inverse kinematics by Gauss–Newton on the gripper's pose) is started
//! from the configuration given and from seeded random ones; of the solutions within the
//! joint limits and free of collision, the one nearest the given configuration is kept, as
//! the robot would move the least to reach it.

use crate::cell::Cell;
use crate::graph::{ConstraintSet, RelativePose};
use crate::model::{Anchor, JointKind};
use crate::solve::{project, ProjectorOptions};
use crate::{Error, Result};
use nalgebra::{DVector, Isometry3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// How to search for a pose goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseGoalOptions {
    /// Seed of the random starts.
    pub seed: u64,
    /// Starts tried (the given configuration first).
    pub attempts: usize,
    /// Solutions to gather before choosing the nearest (distinct by 1e-3 rad or m).
    pub solutions: usize,
}

impl Default for PoseGoalOptions {
    fn default() -> Self {
        PoseGoalOptions {
            seed: 1,
            attempts: 64,
            solutions: 8,
        }
    }
}

/// Why a pose goal was not found: how many starts ended in each way.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PoseGoalFailure {
    /// Starts whose projection did not converge (out of reach, or a singular arm).
    pub unreachable: usize,
    /// Solutions outside the joint limits.
    pub out_of_limits: usize,
    /// Solutions in collision, with the pair met most often.
    pub in_collision: usize,
    /// The link pair most often in collision.
    pub pair: Option<(String, String)>,
}

/// A configuration of `cell` where `gripper` (a frame on a link) is at `pose` in the
/// world, moving only the joints that move that link (every other coordinate as in
/// `near`), within limits and free of collision; the solution nearest `near` among those
/// found.
pub fn pose_goal(
    cell: &Cell,
    gripper: &Anchor,
    pose: &Isometry3<f64>,
    near: &DVector<f64>,
    options: &PoseGoalOptions,
) -> Result<DVector<f64>> {
    let model = &cell.model;
    cell.model.check_configuration(near)?;
    let world = model.link_id(crate::cell::WORLD)?;
    let constraint = RelativePose {
        name: "pose goal".into(),
        a: Anchor {
            link: world,
            offset: Isometry3::identity(),
        },
        b: *gripper,
        target: *pose,
        mask: [true; 6],
    };
    let mut set = ConstraintSet::new(model, vec![constraint]);
    let rhs = DVector::zeros(6);
    // Only the gripper's own chain moves; objects (floating joints) never do.
    let mut free = vec![false; model.nv()];
    let mut chain_q: Vec<(usize, f64, f64)> = Vec::new();
    for &j in model.support(gripper.link) {
        let joint = &model.joints()[j];
        if joint.kind == JointKind::Floating || joint.nv() == 0 {
            continue;
        }
        free[joint.v_index..joint.v_index + joint.nv()].fill(true);
        for i in joint.q_index..joint.q_index + joint.nq() {
            let (lo, hi) = (cell.space.lower[i], cell.space.upper[i]);
            let (lo, hi) = if lo.is_finite() && hi.is_finite() {
                (lo, hi)
            } else {
                (-std::f64::consts::PI, std::f64::consts::PI)
            };
            chain_q.push((i, lo, hi));
        }
    }
    if chain_q.is_empty() {
        return Err(Error::Invalid(format!(
            "pose goal: no joint moves link `{}`",
            model.links()[gripper.link].name
        )));
    }
    let projector = ProjectorOptions {
        tolerance: 1e-9,
        max_iterations: 60,
        ..Default::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let mut data = cell.data();
    let mut failure = PoseGoalFailure::default();
    let mut pairs: Vec<((usize, usize), usize)> = Vec::new();
    let mut found: Vec<DVector<f64>> = Vec::new();
    let distance = |a: &DVector<f64>, b: &DVector<f64>| {
        chain_q
            .iter()
            .map(|&(i, _, _)| (a[i] - b[i]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    for attempt in 0..options.attempts {
        let mut q0 = near.clone();
        if attempt > 0 {
            for &(i, lo, hi) in &chain_q {
                q0[i] = rng.random_range(lo..=hi);
            }
        }
        let Ok(p) = project(
            &mut set,
            &rhs,
            &q0,
            &free,
            &|q, v| cell.space.integrate(q, v),
            &projector,
        ) else {
            failure.unreachable += 1;
            continue;
        };
        let mut q = p.q;
        // Whole turns bring a revolute angle into its limits where they can; the limit
        // check below judges the rest.
        super::into_limits(&cell.space, &mut q, chain_q.iter().map(|&(i, _, _)| i));
        if model.check_configuration(&q).is_err() {
            failure.out_of_limits += 1;
            continue;
        }
        if let Some(pair) = cell.checker.first_collision(model, &mut data, &q) {
            failure.in_collision += 1;
            match pairs.iter_mut().find(|(p, _)| *p == pair) {
                Some((_, n)) => *n += 1,
                None => pairs.push((pair, 1)),
            }
            continue;
        }
        if found.iter().all(|f| distance(f, &q) > 1e-3) {
            found.push(q);
        }
        if found.len() >= options.solutions {
            break;
        }
    }
    if let Some(best) = found
        .into_iter()
        .min_by(|a, b| distance(a, near).total_cmp(&distance(b, near)))
    {
        return Ok(best);
    }
    if let Some(&((a, b), _)) = pairs.iter().max_by_key(|(_, n)| *n) {
        let name = |g: usize| model.links()[model.geometries[g].link].name.clone();
        failure.pair = Some((name(a), name(b)));
    }
    let mut why = Vec::new();
    if failure.unreachable > 0 {
        why.push(format!(
            "{} did not converge (out of reach, or not with that orientation)",
            failure.unreachable
        ));
    }
    if failure.out_of_limits > 0 {
        why.push(format!(
            "{} outside the joint limits",
            failure.out_of_limits
        ));
    }
    if failure.in_collision > 0 {
        let pair = failure
            .pair
            .as_ref()
            .map(|(a, b)| format!(", most often `{a}` with `{b}`"))
            .unwrap_or_default();
        why.push(format!("{} in collision{pair}", failure.in_collision));
    }
    Err(Error::Invalid(format!(
        "pose goal of `{}`: no configuration reaches the pose within limits and free of collision; of {} starts, {}",
        model.links()[gripper.link].name,
        options.attempts,
        why.join(", ")
    )))
}
