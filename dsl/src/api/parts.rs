//! Grippers, handles and contact surfaces as script values: each declaration is one call
//! to the cell's builder.

use super::cell::{CellRef, ObjectRef, ObstacleRef, RobotRef};
use super::plan::{check_keys, opt_num, pose_goal};
use super::values::{vec3, Pose};
use super::{script_error, Fallible};
use crate::docs::Registry;
use nalgebra::Vector3;
use rhai::{Array, Map};

/// A gripper declared on a robot.
#[derive(Clone)]
pub struct GripperRef {
    pub(super) name: String,
}

/// A handle declared on an object.
#[derive(Clone)]
pub struct HandleRef {
    pub(super) name: String,
}

fn corners(a: &Array) -> Fallible<Vec<Vector3<f64>>> {
    a.iter()
        .enumerate()
        .map(|(i, p)| {
            let arr = p
                .read_lock::<Array>()
                .ok_or_else(|| script_error(format!("corner {i}: expected [x, y, z]")))?;
            vec3(&arr, &format!("corner {i}"))
        })
        .collect()
}

fn add_contact(
    cell: &CellRef,
    owner: &str,
    name: &str,
    pts: &Array,
    support: bool,
) -> Fallible<()> {
    let corners = corners(pts)?;
    // Judged now, so the error points at this line: convex, flat, and its normal (the
    // corners' right-hand rule) out of the body's shapes.
    cell.declare(|b, _| b.contact(owner, name, corners, support).map(|_| ()))
}

/// The options of `object.contact`: `support` (bool) lets other objects be placed on the face.
fn contact_options(m: &Map) -> Fallible<bool> {
    check_keys(m, "contact", &["support"])?;
    match m.get("support") {
        None => Ok(false),
        Some(v) => v.as_bool().map_err(|t| {
            script_error(format!(
                "contact option `support`: expected true or false, got {t}"
            ))
        }),
    }
}

/// Build the graph from the declared parts (all of them, or those named in `opts`).
pub(super) fn register(reg: &mut Registry<'_>) {
    reg.section("Manipulation: grippers, handles, contacts");
    let gripper =
        |r: &RobotRef, name: &str, link: &str, frame: &Pose, m: &Map| -> Fallible<GripperRef> {
            check_keys(m, "gripper", &["clearance"])?;
            let clearance = strata_core::bounds::CLEARANCE
                .check("gripper option `clearance`", opt_num(m, "clearance", 0.0)?)
                .map_err(script_error)?;
            let full = format!("{}/{name}", r.name);
            r.cell.declare(|b, _| {
                b.gripper(&r.name, name, link, frame.0, clearance)
                    .map(|_| ())
            })?;
            Ok(GripperRef { name: full })
        };
    reg.doc("robot.gripper(name: string, link: string, frame: Pose, options: map) -> Gripper", "Declare a gripper: a frame on a link (at a grasp it coincides with the handle's); option `clearance` (m).")
        .register_fn("gripper", move |r: &mut RobotRef, name: &str, link: &str, f: Pose, m: Map| gripper(r, name, link, &f, &m));
    reg.doc(
        "robot.gripper(name: string, link: string, frame: Pose) -> Gripper",
        "Declare a gripper with no clearance.",
    )
    .register_fn(
        "gripper",
        move |r: &mut RobotRef, name: &str, link: &str, f: Pose| {
            gripper(r, name, link, &f, &Map::new())
        },
    );
    let handle =
        |cell: &CellRef, owner: &str, name: &str, frame: &Pose, m: &Map| -> Fallible<HandleRef> {
            check_keys(
                m,
                "handle",
                &["clearance", "approach", "mask", "free_rotation"],
            )?;
            let clearance = strata_core::bounds::CLEARANCE
                .check("handle option `clearance`", opt_num(m, "clearance", 0.0)?)
                .map_err(script_error)?;
            let approach = match m.get("approach") {
                Some(v) => vec3(
                    &*v.read_lock::<Array>()
                        .ok_or_else(|| script_error("approach: expected [x, y, z]"))?,
                    "approach",
                )?,
                None => Vector3::x(),
            };
            let approach = approach
                .try_normalize(1e-12)
                .ok_or_else(|| script_error("approach must not be zero"))?;
            let mut mask = [true; 6];
            if let Some(v) = m.get("mask") {
                let a = v
                    .read_lock::<Array>()
                    .ok_or_else(|| script_error("mask: expected 6 bools [x, y, z, rx, ry, rz]"))?;
                if a.len() != 6 {
                    return Err(script_error(format!(
                        "mask: expected 6 bools, got {}",
                        a.len()
                    )));
                }
                for (k, b) in a.iter().enumerate() {
                    mask[k] = b.as_bool().map_err(|t| {
                        script_error(format!("mask[{k}]: expected a bool, got {t}"))
                    })?;
                }
            }
            if m.get("free_rotation").and_then(|v| v.as_bool().ok()) == Some(true) {
                // Free rotation about the approach axis: only valid for an axis of the frame.
                let k = (0..3)
                    .find(|&k| (approach[k].abs() - 1.0).abs() < 1e-9)
                    .ok_or_else(|| {
                        script_error(
                            "free_rotation needs the approach along x, y or z of the handle frame",
                        )
                    })?;
                mask[3 + k] = false;
            }
            let full = format!("{owner}/{name}");
            cell.declare(|b, _| {
                b.handle(owner, name, frame.0, clearance, approach, mask)
                    .map(|_| ())
            })?;
            Ok(HandleRef { name: full })
        };
    reg.doc(
        "object.handle(name: string, frame: Pose, options: map) -> Handle",
        "Declare a handle: options `clearance` (m), `approach` (direction in the handle frame, default x), `mask` (6 bools), `free_rotation` (about the approach).",
    )
    .register_fn("handle", move |o: &mut ObjectRef, name: &str, f: Pose, m: Map| handle(&o.cell, &o.name, name, &f, &m));
    reg.doc(
        "object.handle(name: string, frame: Pose) -> Handle",
        "Declare a handle approached along its x axis, no clearance.",
    )
    .register_fn("handle", move |o: &mut ObjectRef, name: &str, f: Pose| {
        handle(&o.cell, &o.name, name, &f, &Map::new())
    });
    reg.doc(
        "obstacle.handle(name: string, frame: Pose, options: map) -> Handle",
        "Declare a handle on the environment (a hole to deburr, a point to touch): grasping it is a task for the robot, nothing is carried. Options as for `object.handle`.",
    )
    .register_fn("handle", move |o: &mut ObstacleRef, name: &str, f: Pose, m: Map| handle(&o.cell, &o.name, name, &f, &m));
    reg.doc("object.contact(name: string, corners: array) -> string", "Declare a face the object rests on: convex polygon corners [x, y, z] in the object frame, counter-clockwise seen from outside.")
        .register_fn("contact", |o: &mut ObjectRef, name: &str, pts: Array| -> Fallible<String> {
            add_contact(&o.cell, &o.name, name, &pts, false)?;
            Ok(format!("{}/{name}", o.name))
        });
    reg.doc("object.contact(name: string, corners: array, options: map) -> string", "Declare a face the object rests on, with options: `support: true` makes it also a surface other objects may be placed on (box B stacked on box A, both movable); while something rests on it, the object is not grasped (what rests on it would float).")
        .register_fn("contact", |o: &mut ObjectRef, name: &str, pts: Array, m: Map| -> Fallible<String> {
            let support = contact_options(&m)?;
            add_contact(&o.cell, &o.name, name, &pts, support)?;
            Ok(format!("{}/{name}", o.name))
        });
    reg.doc("obstacle.contact(name: string, corners: array) -> string", "Declare a surface objects rest on: convex polygon corners [x, y, z] in the obstacle frame, counter-clockwise seen from above.")
        .register_fn("contact", |o: &mut ObstacleRef, name: &str, pts: Array| -> Fallible<String> {
            add_contact(&o.cell, &o.name, name, &pts, false)?;
            Ok(format!("{}/{name}", o.name))
        });
    reg.doc(
        "gripper.name: string",
        "The gripper's full name (`robot/name`).",
    )
    .register_get("name", |g: &mut GripperRef| g.name.clone());
    reg.doc(
        "handle.name: string",
        "The handle's full name (`object/name`).",
    )
    .register_get("name", |h: &mut HandleRef| h.name.clone());
    reg.doc(
        "cell.goal(gripper: Gripper, pose: Pose) -> Config",
        "A configuration with the gripper's frame at `pose` in the world (inverse kinematics from the cell's declared configuration and from random starts; within limits, free of collision, the solution nearest the declared configuration): a goal for `cell.problem`.",
    )
    .register_fn("goal", |c: &mut CellRef, g: GripperRef, pose: Pose| {
        pose_goal(c, &g, &pose, &Map::new())
    });
    reg.doc(
        "cell.goal(gripper: Gripper, pose: Pose, options: map) -> Config",
        "The same with options `near` (Config: the other coordinates, and the solution kept is the nearest to it), `seed`, `attempts` (starts tried, [1, 10000], default 64).",
    )
    .register_fn("goal", |c: &mut CellRef, g: GripperRef, pose: Pose, m: Map| {
        pose_goal(c, &g, &pose, &m)
    });
    reg.doc("to_string(gripper: Gripper) -> string", "`Gripper(name)`.")
        .register_fn("to_string", |g: &mut GripperRef| {
            format!("Gripper({})", g.name)
        });
    reg.doc("to_string(handle: Handle) -> string", "`Handle(name)`.")
        .register_fn("to_string", |h: &mut HandleRef| {
            format!("Handle({})", h.name)
        });
}
