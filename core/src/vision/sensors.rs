//! A cell's cameras and tags, and what a camera makes of the bodies it sees.

use super::{Camera, Cue, Tag, ViewCamera};
use nalgebra::Isometry3;

/// Cameras and fiducial tags of a cell, and the view-parameter cameras and visual cues of
/// camera-space manipulation.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Sensors {
    /// Cameras.
    pub cameras: Vec<Camera>,
    /// Tags on bodies.
    pub tags: Vec<Tag>,
    /// Cameras known by their view parameters only.
    pub view_cameras: Vec<ViewCamera>,
    /// Visual cues on links and objects.
    pub cues: Vec<Cue>,
}

/// A body seen by a camera: its link's pose in the camera frame, fitted to the corners of
/// every tag on it in one image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sighting {
    /// Exposure time (s).
    pub time: f64,
    /// When the measurement became available (s).
    pub available: f64,
    /// Index of the camera in [`Sensors::cameras`].
    pub camera: usize,
    /// The body's link.
    pub link: usize,
    /// The smallest id of its tags seen (for recordings).
    pub tag: u32,
    /// How many of its tags were seen.
    pub tags: usize,
    /// The link's pose in the camera frame.
    pub pose: Isometry3<f64>,
    /// Reprojection residual of the estimate (px).
    pub rms: f64,
}
