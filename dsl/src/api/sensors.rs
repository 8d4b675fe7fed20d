//! Cameras and fiducial tags as script values: declared on the cell's builder, handed to
//! a run on the cell a plan was made on.

use super::cell::{CellRef, ObjectRef, ObstacleRef, RobotRef};
use super::plan::{check_keys, opt_num};
use super::values::Pose;
use super::{number, script_error, whole, Fallible};
use crate::docs::Registry;
use rhai::{Dynamic, Map};
use strata_core::cell::Cell;
use strata_core::vision::{Camera, Pinhole, Sensors, Tag};

fn intrinsics(name: &str, m: &Map) -> Fallible<Pinhole> {
    check_keys(m, "camera", &["fx", "fy", "cx", "cy", "width", "height"])?;
    // No silent default camera: the focal length and the image size are the user's.
    for key in ["fx", "width", "height"] {
        if !m.contains_key(key) {
            return Err(script_error(format!(
                "camera `{name}`: the intrinsics need `fx`, `width` and `height` (`fy` defaults to `fx`, `cx`, `cy` to the image centre); `{key}` is missing"
            )));
        }
    }
    let px = |key: &str| -> Fallible<u32> {
        let what = format!("camera `{name}`: `{key}`");
        Ok(whole(&m[key], &what, strata_core::bounds::CAMERA_PIXELS)? as u32)
    };
    let (width, height) = (px("width")?, px("height")?);
    let fx = opt_num(m, "fx", 0.0)?;
    let fy = opt_num(m, "fy", fx)?;
    let cx = opt_num(m, "cx", width as f64 / 2.0)?;
    let cy = opt_num(m, "cy", height as f64 / 2.0)?;
    Pinhole::new(fx, fy, cx, cy, width, height)
        .map_err(|e| script_error(format!("camera `{name}`: {e}")))
}

fn add_camera(c: &CellRef, name: &str, link: String, frame: &Pose, m: &Map) -> Fallible<String> {
    let intr = intrinsics(name, m)?;
    c.declare(|b, _| b.camera(name, &link, frame.0, intr).map(|_| ()))?;
    Ok(name.into())
}

fn add_tag(c: &CellRef, id: i64, size: f64, link: String, frame: &Pose) -> Fallible<i64> {
    if !(0..=u32::MAX as i64).contains(&id) {
        return Err(script_error(format!(
            "tag id must be a non-negative 32-bit number, got {id}"
        )));
    }
    c.declare(|b, _| b.tag(id as u32, size, &link, frame.0).map(|_| ()))?;
    Ok(id)
}

/// The cameras and tags declared on the cell now, on the links of `cell` (the cell a plan
/// was made on: cameras are often declared after planning).
pub(super) fn sensors(c: &CellRef, cell: &Cell) -> Fallible<Sensors> {
    let now = c.cell()?;
    let link = |l: usize| {
        cell.model
            .link_id(&now.model.links()[l].name)
            .map_err(script_error)
    };
    let mut out = Sensors::default();
    for cam in &now.cameras {
        out.cameras.push(Camera {
            link: link(cam.link)?,
            ..cam.clone()
        });
    }
    for t in &now.tags {
        out.tags.push(Tag {
            link: link(t.link)?,
            ..*t
        });
    }
    out.view_cameras = now.view_cameras.clone();
    for c in &now.cues {
        out.cues.push(strata_core::vision::Cue {
            link: link(c.link)?,
            ..c.clone()
        });
    }
    Ok(out)
}

pub(super) fn register(reg: &mut Registry<'_>) {
    reg.section("Execution: cameras and tags");
    reg.doc("robot.camera(name: string, link: string, frame: Pose, intrinsics: map) -> string", "Mount a pinhole camera on a robot link (optical axis +z, x right, y down): `fx`, `fy`, `cx`, `cy` (px), `width`, `height`.")
        .register_fn("camera", |r: &mut RobotRef, name: &str, link: &str, f: Pose, m: Map| add_camera(&r.cell, name, format!("{}/{link}", r.name), &f, &m));
    reg.doc(
        "cell.camera(name: string, frame: Pose, intrinsics: map) -> string",
        "A camera fixed in the cell.",
    )
    .register_fn("camera", |c: &mut CellRef, name: &str, f: Pose, m: Map| {
        add_camera(c, name, "world".into(), &f, &m)
    });
    reg.doc(
        "robot.tag(id: int, link: string, size: number, frame: Pose) -> int",
        "A square fiducial tag of side `size` (m) on a robot link, facing its frame's +z.",
    )
    .register_fn(
        "tag",
        |r: &mut RobotRef, id: i64, link: &str, size: Dynamic, f: Pose| {
            add_tag(
                &r.cell,
                id,
                number(&size, "size")?,
                format!("{}/{link}", r.name),
                &f,
            )
        },
    );
    reg.doc(
        "object.tag(id: int, size: number, frame: Pose) -> int",
        "A fiducial tag on an object.",
    )
    .register_fn(
        "tag",
        |o: &mut ObjectRef, id: i64, size: Dynamic, f: Pose| {
            add_tag(&o.cell, id, number(&size, "size")?, o.name.clone(), &f)
        },
    );
    reg.doc(
        "obstacle.tag(id: int, size: number, frame: Pose) -> int",
        "A fiducial tag on an obstacle.",
    )
    .register_fn(
        "tag",
        |o: &mut ObstacleRef, id: i64, size: Dynamic, f: Pose| {
            add_tag(&o.cell, id, number(&size, "size")?, o.name.clone(), &f)
        },
    );
}
