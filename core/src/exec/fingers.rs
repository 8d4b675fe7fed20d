//! Closing a gripper's fingers on what it takes. The planner holds the fingers of an SRDF
//! end effector where the start has them (open: they are not arm joints); in execution a
//! gripper that closes on a handle brings its fingers, in the reference the controller
//! tracks, toward the end effector's closed state until they touch the object, and opens
//! them again to the plan's value when it lets go. The simulator is kinematic: nothing would
//! stop a finger at the object, so the stop is computed here, on the planning model at the
//! configuration the plan grasps in.

use crate::cell::Cell;
use crate::collision::CollisionData;
use crate::model::Model;
use nalgebra::DVector;

/// Steps of the closing motion searched for the first contact.
const STEPS: usize = 200;

/// A finger stops this far (m) from the object: touching, not in it.
const TOUCH: f64 = 1e-4;

/// The end-effector coordinates (the robot's `gripper_coordinates`) whose joints move a
/// part of the gripper on `link`: the links they move hang below it.
pub(crate) fn of_gripper(cell: &Cell, link: usize) -> Vec<usize> {
    let model = &cell.model;
    let above = model.support(link);
    cell.robots
        .iter()
        .flat_map(|r| r.gripper_coordinates.iter().copied())
        .filter(|&qi| {
            model.actuated_joints().any(|(ji, j)| {
                j.q_index == qi
                    && model.support(j.child).starts_with(above)
                    && model.support(j.child).contains(&ji)
            })
        })
        .collect()
}

/// The value each finger coordinate closes to: the robot's SRDF state `close` or `closed`
/// where it names it, else the limit farther from where the finger is.
fn closed_value(cell: &Cell, qi: usize, at: f64) -> f64 {
    let model = &cell.model;
    let Some((_, j)) = model.actuated_joints().find(|(_, j)| j.q_index == qi) else {
        return at;
    };
    for r in &cell.robots {
        let Some(local) = j.name.strip_prefix(&format!("{}/", r.name)) else {
            continue;
        };
        for (name, values) in &r.states {
            if name.eq_ignore_ascii_case("close") || name.eq_ignore_ascii_case("closed") {
                if let Some((_, v)) = values.iter().find(|(n, _)| n == local) {
                    return *v;
                }
            }
        }
    }
    let (lo, hi) = (j.limit.lower, j.limit.upper);
    let far = if (at - lo).abs() >= (hi - at).abs() {
        lo
    } else {
        hi
    };
    if far.is_finite() {
        far
    } else {
        at
    }
}

/// Whether any geometry moved by the coordinates `fingers` comes within [`TOUCH`] of a
/// geometry of `object_link` at `q`.
fn touches(
    cell: &Cell,
    data: &mut CollisionData,
    fingers: &[usize],
    object_link: usize,
    q: &DVector<f64>,
) -> bool {
    let model: &Model = &cell.model;
    cell.checker.update(model, data, q);
    let moved = |link: usize| {
        model.support(link).iter().any(|&ji| {
            let j = &model.joints()[ji];
            let master = j.mimic.map_or(ji, |m| m.joint);
            fingers.contains(&model.joints()[master].q_index)
        })
    };
    let geoms = &model.geometries;
    geoms.iter().enumerate().any(|(a, ga)| {
        moved(ga.link)
            && geoms.iter().enumerate().any(|(b, gb)| {
                gb.link == object_link && cell.checker.separation(model, data, a, b) < TOUCH
            })
    })
}

/// The finger coordinates `fingers` (a gripper's, [`of_gripper`]) closed on the object
/// on `object_link` from `q` (the configuration of the grasp): each moved toward its
/// closed value together, stopped at the last step before a finger touches the object.
/// `(coordinate, value)`.
pub(crate) fn closed_on(
    cell: &Cell,
    fingers: &[usize],
    object_link: usize,
    q: &DVector<f64>,
) -> Vec<(usize, f64)> {
    if fingers.is_empty() {
        return Vec::new();
    }
    let open: Vec<f64> = fingers.iter().map(|&qi| q[qi]).collect();
    let closed: Vec<f64> = fingers
        .iter()
        .zip(&open)
        .map(|(&qi, &v)| closed_value(cell, qi, v))
        .collect();
    let mut data = CollisionData::new(&cell.model);
    let mut x = q.clone();
    let mut reached = 0.0;
    for i in 1..=STEPS {
        let s = i as f64 / STEPS as f64;
        for (k, &qi) in fingers.iter().enumerate() {
            x[qi] = open[k] + s * (closed[k] - open[k]);
        }
        if touches(cell, &mut data, fingers, object_link, &x) {
            break;
        }
        reached = s;
    }
    fingers
        .iter()
        .enumerate()
        .map(|(k, &qi)| (qi, open[k] + reached * (closed[k] - open[k])))
        .collect()
}
