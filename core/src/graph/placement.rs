//! Placement constraints: an object's face resting on a contact surface, the twin of a
//! grasp's ([`Graph::grasp_constraint`]), and which contact an object rests on.

use super::{ContactSurface, Graph, RelativePose};
use crate::model::{forward_kinematics, Anchor, Data, Model};
use crate::{Error, Result};
use nalgebra::{DVector, Isometry3, Translation3, UnitQuaternion, Vector2, Vector3};

/// The resting contact of an object: which object face lies on which surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Resting {
    /// Index in [`Graph::env_surfaces`].
    pub env: usize,
    /// Index in [`Graph::object_surfaces`].
    pub face: usize,
}

/// The placement constraint of `face` on `env`, lifted by `lift` along the surface
/// normal, with the face expressed on `carrier` (its own object link, or the link of a
/// gripper that holds the object).
pub fn placement(
    env: &ContactSurface,
    face: &ContactSurface,
    carrier: Anchor,
    lift: f64,
) -> RelativePose {
    // The face's outward normal points into the surface: its frame is the surface frame
    // turned half a turn about x.
    let flip = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    RelativePose {
        name: format!("place {} on {}", face.name, env.name),
        a: Anchor {
            link: env.link,
            offset: env.frame,
        },
        b: Anchor {
            link: carrier.link,
            offset: carrier.offset * face.frame,
        },
        target: Isometry3::from_parts(Translation3::new(0.0, 0.0, lift), flip),
        mask: [true; 6],
    }
}

/// The contact `object` (an object of the cell `model` describes: its link has its name)
/// rests on at `q`, or why it does not rest.
pub fn resting(
    model: &Model,
    graph: &Graph,
    data: &mut Data,
    q: &DVector<f64>,
    object: &str,
) -> Result<Resting> {
    forward_kinematics(model, data, q);
    let link = model.link_id(object)?;
    let mut best: Option<(f64, String)> = None;
    for (fi, face) in graph
        .object_surfaces
        .iter()
        .enumerate()
        .filter(|(_, s)| s.owner == object)
    {
        // An object's own support surfaces move with it: it never rests on them.
        for (ei, env) in graph
            .env_surfaces
            .iter()
            .enumerate()
            .filter(|(_, s)| s.owner != object)
        {
            let c = placement(
                env,
                face,
                Anchor {
                    link,
                    offset: Isometry3::identity(),
                },
                0.0,
            );
            let e = c.error(data);
            let off = e[2].abs().max(e[3].abs()).max(e[4].abs());
            let inside = env.contains(&Vector2::new(e[0], -e[1]));
            if off < 1e-3 && inside {
                return Ok(Resting { env: ei, face: fi });
            }
            // Resting, the face's outward normal points into the surface, against the
            // surface's: pointing the same way, one of them has its corners clockwise.
            let up =
                |s: &ContactSurface| (data.link_poses[s.link] * s.frame).rotation * Vector3::z();
            let same_way = up(face).dot(&up(env)) > 0.5;
            let why = if same_way {
                // In the surface's plane the corners are at fault; elsewhere the object may
                // also be turned over.
                let cause = if e[2].abs() < 1e-3 {
                    String::new()
                } else {
                    format!("`{object}` is turned over, or ")
                };
                format!(
                    "face `{}` is {:.4} m / rad off `{}`: the normals of `{}` and `{}` point the same way, where a face resting on a surface has its normal pointing into it: {cause}the corners of one of them go clockwise seen from outside (list them counter-clockwise)",
                    face.name, off, env.name, face.name, env.name
                )
            } else if inside {
                format!(
                    "face `{}` is {:.4} m / rad off `{}`",
                    face.name, off, env.name
                )
            } else {
                format!(
                    "face `{}` is outside the polygon of `{}`",
                    face.name, env.name
                )
            };
            if best.as_ref().is_none_or(|(b, _)| off < *b) {
                best = Some((off, why));
            }
        }
    }
    Err(Error::Invalid(format!(
        "object `{object}` does not rest on any contact surface{}",
        best.map(|(_, w)| format!(" (closest: {w})"))
            .unwrap_or_default()
    )))
}
