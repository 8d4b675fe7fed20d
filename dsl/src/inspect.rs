//! `strata inspect`: the kinematic tree of a URDF, and with a configuration the world
//! pose of every link and a frame's Jacobian, as text or as one JSON object.

use nalgebra::DVector;
use serde_json::{json, Value};
use std::fmt::Write;
use std::path::{Path, PathBuf};
use strata_core::model::urdf::UrdfOptions;
use strata_core::model::{
    forward_kinematics, frame_jacobian, Data, JointKind, Model, ReferenceFrame,
};
use strata_core::{Error, Result};

/// What `inspect` found.
#[derive(Debug, Clone)]
pub struct Inspection {
    /// The report for people.
    pub text: String,
    /// The report for programs (keys `q_names`, `joints`, and with a configuration `frames`
    /// and `jacobian`).
    pub json: Value,
    /// Problems that did not stop loading (missing meshes).
    pub warnings: Vec<String>,
}

fn finite(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}

/// Parse `v1,v2,...` (negative values allowed).
pub fn parse_q(text: &str) -> Result<Vec<f64>> {
    text.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .enumerate()
        .map(|(i, s)| {
            s.parse::<f64>()
                .map_err(|_| Error::Invalid(format!("--q value {} (`{s}`) is not a number", i + 1)))
        })
        .collect()
}

/// Inspect the URDF at `path`.
pub fn inspect(
    path: &Path,
    q: Option<&[f64]>,
    frame: Option<&str>,
    packages: &[(String, PathBuf)],
) -> Result<Inspection> {
    let options = UrdfOptions {
        packages: packages.to_vec(),
        ..Default::default()
    };
    let model = Model::from_urdf_with(path, &options)?;
    let mut text = String::new();
    let _ = writeln!(
        text,
        "robot `{}`: {} links, {} joints, nq = {}, nv = {}",
        model.name,
        model.links().len(),
        model.joints().len(),
        model.nq(),
        model.nv()
    );
    let joints: Vec<Value> = model
        .joints()
        .iter()
        .map(|j| {
            let mimic = j.mimic.map(|m| json!({"joint": model.joints()[m.joint].name, "multiplier": m.multiplier, "offset": m.offset}));
            json!({
                "name": j.name, "type": j.kind.as_str(),
                "parent": model.links()[j.parent].name, "child": model.links()[j.child].name,
                "axis": [j.axis.x, j.axis.y, j.axis.z],
                "lower": finite(j.limit.lower), "upper": finite(j.limit.upper),
                "velocity": finite(j.limit.velocity), "effort": finite(j.limit.effort),
                "mimic": mimic.unwrap_or(Value::Null),
            })
        })
        .collect();
    // The tree, indented by depth.
    fn tree(model: &Model, link: usize, depth: usize, out: &mut String) {
        let _ = writeln!(out, "{}{}", "  ".repeat(depth), model.links()[link].name);
        for j in model.joints().iter().filter(|j| j.parent == link) {
            let mut desc = format!(
                "{}└ {} ({})",
                "  ".repeat(depth + 1),
                j.name,
                j.kind.as_str()
            );
            if j.kind != JointKind::Fixed {
                let _ = write!(desc, " axis [{}, {}, {}]", j.axis.x, j.axis.y, j.axis.z);
            }
            if matches!(j.kind, JointKind::Revolute | JointKind::Prismatic) {
                let _ = write!(desc, " limits [{}, {}]", j.limit.lower, j.limit.upper);
            }
            if j.limit.velocity.is_finite() {
                let _ = write!(desc, " velocity {}", j.limit.velocity);
            }
            if j.limit.effort.is_finite() {
                let _ = write!(desc, " effort {}", j.limit.effort);
            }
            if let Some(m) = j.mimic {
                let _ = write!(
                    desc,
                    " mimic {} × {} + {}",
                    model.joints()[m.joint].name,
                    m.multiplier,
                    m.offset
                );
            }
            let _ = writeln!(out, "{desc}");
            tree(model, j.child, depth + 2, out);
        }
    }
    tree(&model, 0, 0, &mut text);
    let mut out = json!({ "q_names": model.q_names(), "joints": joints });
    if let Some(values) = q {
        let qv = DVector::from_column_slice(values);
        // Beyond its limits a joint is somewhere the robot cannot be: say which and where.
        model
            .check_limits(&qv, 0.0)
            .map_err(|e| Error::Invalid(format!("--q: {e}")))?;
        let mut data = Data::new(&model);
        forward_kinematics(&model, &mut data, &qv);
        let mut frames = serde_json::Map::new();
        let _ = writeln!(text, "\nlink poses (world) at q = {values:?}:");
        for (i, l) in model.links().iter().enumerate() {
            let p = data.pose(i);
            let r = p.rotation.to_rotation_matrix();
            let t = p.translation.vector;
            let rows: Vec<[f64; 3]> = (0..3).map(|a| [r[(a, 0)], r[(a, 1)], r[(a, 2)]]).collect();
            frames.insert(
                l.name.clone(),
                json!({"translation": [t.x, t.y, t.z], "rotation": rows}),
            );
            let (ro, pi, ya) = p.rotation.euler_angles();
            let _ = writeln!(
                text,
                "  {:<28} xyz [{:>9.5}, {:>9.5}, {:>9.5}]  rpy [{:>8.5}, {:>8.5}, {:>8.5}]",
                l.name, t.x, t.y, t.z, ro, pi, ya
            );
        }
        out["frames"] = Value::Object(frames);
        if let Some(name) = frame {
            let link = model.link_id(name)?;
            frame_jacobian(&model, &mut data, link, ReferenceFrame::LocalWorldAligned);
            let rows: Vec<Vec<f64>> = (0..6)
                .map(|r| data.jacobian.row(r).iter().map(|x| x + 0.0).collect())
                .collect();
            let _ = writeln!(text, "\nJacobian of `{name}` (rows vx vy vz wx wy wz, world axes at the frame origin; columns {:?}):", model.q_names());
            for row in &rows {
                let _ = writeln!(
                    text,
                    "  [{}]",
                    row.iter()
                        .map(|x| format!("{x:>9.5}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                );
            }
            out["jacobian"] = json!({"frame": name, "rows": rows});
        }
    } else if frame.is_some() {
        return Err(Error::Invalid(
            "--frame needs --q: a Jacobian is taken at a configuration".into(),
        ));
    }
    Ok(Inspection {
        text,
        json: out,
        warnings: model.warnings.clone(),
    })
}
