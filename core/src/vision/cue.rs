//! Camera-space manipulation's sensors: cameras known only by the image size (their pose
//! and lens are what the view parameters absorb), and visual cues, points on links and
//! objects that a detector finds in their images.

use super::Pinhole;
use crate::{Error, Result};
use nalgebra::{Isometry3, Point3, Vector2, Vector3};

/// A fixed camera whose pose and intrinsics the engine does not know: its images are
/// related to a robot's nominal kinematics by view parameters estimated at run time
/// ([`super::csm`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ViewCamera {
    /// Its name.
    pub name: String,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Where the camera really is and its real lens, for a simulator to image the world
    /// through (a pinhole, so the orthographic model's own error is part of what is
    /// simulated). The engine never reads it.
    pub world: Option<(Isometry3<f64>, Pinhole)>,
    /// Roughly how far it is from the work along its optical axis (m), when known: its
    /// samples are then flattened (see [`super::csm::Flattening`]).
    pub distance: Option<f64>,
}

impl ViewCamera {
    /// Whether a pixel position falls on the image.
    pub fn contains(&self, px: &Vector2<f64>) -> bool {
        let (w, h) = (f64::from(self.width) - 1.0, f64::from(self.height) - 1.0);
        px.x >= 0.0 && px.x <= w && px.y >= 0.0 && px.y <= h
    }
}

/// A visual cue: a point on a link that a detector finds in an image. A unique cue is
/// recognised (a detector knows which it is); a non-unique one is found as a dot among
/// others and labelled by where it is predicted to be. `L` is how its link is named: an
/// index in a cell's model (`()` while declared).
#[derive(Debug, Clone, PartialEq)]
pub struct Cue<L = usize> {
    /// Its name.
    pub name: String,
    /// The link it is on.
    pub link: L,
    /// The point in the link frame.
    pub point: Point3<f64>,
    /// Whether a detector recognises it.
    pub unique: bool,
    /// The normal of the face it is painted on (link frame), if it is on one: seen only
    /// from within 80° of it.
    pub normal: Option<Vector3<f64>>,
}

impl<L> Cue<L> {
    /// Fails unless the point is finite and the normal, if any, non-zero and finite.
    pub fn check(&self) -> Result<()> {
        if !self.point.iter().all(|v| v.is_finite()) {
            return Err(Error::Invalid(format!(
                "cue `{}`: the point is not finite",
                self.name
            )));
        }
        if let Some(n) = self.normal {
            if !(n.iter().all(|v| v.is_finite()) && n.norm() > 1e-9) {
                return Err(Error::Invalid(format!(
                    "cue `{}`: the normal must be a finite non-zero vector",
                    self.name
                )));
            }
        }
        Ok(())
    }
}

/// A cue found in an image: what a dot detector reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CueDetection {
    /// Exposure time (s).
    pub time: f64,
    /// When the detection became available (s).
    pub available: f64,
    /// Index of the camera in [`super::Sensors::view_cameras`].
    pub camera: usize,
    /// The cue, by index in [`super::Sensors::cues`], when it is unique; `None` for a
    /// non-unique dot, which the engine labels.
    pub cue: Option<usize>,
    /// Where it is (px).
    pub pixel: Vector2<f64>,
}
