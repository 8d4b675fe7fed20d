//! Relocalisation: before a motion, the robot's cameras measure the parts fixed in the
//! cell relative to the robot, and so where its mobile base really is.

use super::backend::Backend;
use crate::cell::Cell;
use crate::model::{forward_kinematics, Data, JointKind};
use crate::vision::{Estimator, Sensors};
use crate::{Error, Result};
use nalgebra::{DVector, Isometry3, Vector3};

/// What a relocalisation measured.
#[derive(Debug, Clone, PartialEq)]
pub struct Relocalisation {
    /// The correction of the mobile bases' odometry frame of the cell measured on, in the
    /// world: the base really is at `correction ∘` the pose that cell's model gives it
    /// (for a cell already relocalised, on top of its `localisation`). Planar (a
    /// translation in x, y and a turn about z), as a base moves.
    pub correction: Isometry3<f64>,
    /// The same as `[dx, dy, dθ]` (m, m, rad).
    pub error: [f64; 3],
    /// The measurements averaged: one per camera, body and image.
    pub measurements: usize,
    /// Standard deviation of the measurements' `[dx, dy, dθ]` (m, m, rad): the noise of
    /// one image; the average's is this over √`measurements`.
    pub spread: [f64; 3],
    /// The fixed bodies seen, by their link's name.
    pub bodies: Vec<String>,
}

/// Hold the robot still at `q0` for `duration` seconds on `backend`, and measure, from
/// every image of a camera on a mobile robot that shows a body fixed in the cell, where
/// the base really is: with the base at `E ∘` its believed pose, the camera really is at
/// `E · C` (C: where the model puts it), and it sees a fixed body at `P` as
/// `(E · C)⁻¹ · P`; so each image gives `E = P · (C · seen)⁻¹`, averaged over the images
/// and projected onto the plane.
pub fn relocalise(
    cell: &Cell,
    sensors: &Sensors,
    backend: &mut dyn Backend,
    q0: &DVector<f64>,
    duration: f64,
) -> Result<Relocalisation> {
    crate::bounds::RELOCALISE_TIME.check("relocalisation time", duration)?;
    let model = &cell.model;
    // Only a camera carried by a mobile base sees its error: one on a fixed arm's wrist
    // would pull the average toward none.
    let on_base = |mut link: usize| {
        while let Some(j) = model.links().get(link).and_then(|l| l.parent_joint) {
            let joint = &model.joints()[j];
            if joint.kind == JointKind::Planar {
                return true;
            }
            link = joint.parent;
        }
        false
    };
    let on_robot: Vec<bool> = sensors.cameras.iter().map(|c| on_base(c.link)).collect();
    if !on_robot.iter().any(|&m| m) {
        return Err(Error::Invalid(
            "relocalisation: no camera is on a mobile robot (declare one with `robot.camera` on a link its base carries)".into(),
        ));
    }
    let mut estimator = Estimator::new(model, sensors)?;
    let mut data = Data::new(model);
    let mut q = q0.clone();
    let zero = DVector::zeros(model.nv());
    let (mut corners, mut sightings) = (Vec::new(), Vec::new());
    let mut samples: Vec<[f64; 3]> = Vec::new();
    let mut bodies: Vec<usize> = Vec::new();
    let ticks = (duration / backend.dt()).ceil() as usize;
    let mut still = None;
    for _ in 0..ticks {
        let fail = |e: super::BackendError| Error::Invalid(format!("relocalisation: {e}"));
        let now = backend.read(&mut q).map_err(fail)?;
        let since = *still.get_or_insert(now);
        corners.clear();
        if let Some(c) = backend.cameras() {
            c.observe(&mut corners);
        }
        // Images exposed before the robot was held still (still arriving, late) saw it
        // where it was then, not at the configuration read now.
        corners.retain(|c| c.time >= since - 1e-9);
        sightings.clear();
        estimator.estimate(&corners, &mut sightings);
        if !sightings.is_empty() {
            forward_kinematics(model, &mut data, &q);
        }
        for s in &sightings {
            let (Some(&true), Some(cam)) = (on_robot.get(s.camera), sensors.cameras.get(s.camera))
            else {
                continue;
            };
            if model.link_moves(s.link) {
                continue;
            }
            let camera = cam.pose(data.pose(cam.link));
            let e = data.pose(s.link) * (camera * s.pose).inverse();
            let yaw = {
                let x = e.rotation * Vector3::x();
                x.y.atan2(x.x)
            };
            samples.push([e.translation.x, e.translation.y, yaw]);
            if !bodies.contains(&s.link) {
                bodies.push(s.link);
            }
        }
        backend.command(&zero).map_err(fail)?;
        backend.step().map_err(fail)?;
    }
    backend.stop();
    if samples.is_empty() {
        return Err(Error::Invalid(format!(
            "relocalisation: in {duration} s no camera on a mobile robot saw a tag on a body fixed in the cell"
        )));
    }
    let n = samples.len() as f64;
    let mean = |k: usize| samples.iter().map(|s| s[k]).sum::<f64>() / n;
    // The turn's mean on the circle, so that ±π do not cancel.
    let (sin, cos) = samples
        .iter()
        .fold((0.0, 0.0), |(a, b), s| (a + s[2].sin(), b + s[2].cos()));
    let error = [mean(0), mean(1), sin.atan2(cos)];
    let spread = std::array::from_fn(|k| {
        let d = |s: &[f64; 3]| {
            let x = s[k] - error[k];
            if k == 2 {
                x.sin().atan2(x.cos())
            } else {
                x
            }
        };
        (samples.iter().map(|s| d(s).powi(2)).sum::<f64>() / n).sqrt()
    });
    Ok(Relocalisation {
        correction: crate::math::planar(error[0], error[1], error[2]),
        error,
        measurements: samples.len(),
        spread,
        bodies: bodies
            .iter()
            .map(|&l| model.links()[l].name.clone())
            .collect(),
    })
}
