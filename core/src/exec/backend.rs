//! What the executor runs on, as three ports: the robot (joint state with its time stamp,
//! velocity commands, gripper commands with their outcome), the cameras (what a tag
//! detector reports: corners in pixels, estimated into bodies' poses by the engine's one
//! [`Estimator`](crate::vision::Estimator)), and ground truth, which only a simulator
//! has. A simulator implements all three; a real robot's driver the first, a camera
//! driver the second.

use crate::model::Model;
use crate::vision::render::Image;
use crate::vision::{CueDetection, Sighting, TagCorners};
use nalgebra::{DVector, Isometry3};

/// What can go wrong with a robot link.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BackendError {
    /// The robot has not answered since `last` (s): the watchdog stops it.
    #[error("robot link lost (no state since t = {last:.3} s)")]
    LinkLost {
        /// Time of the last state received.
        last: f64,
    },
    /// The robot refused a command.
    #[error("command rejected: {0}")]
    Rejected(String),
    /// A gripper did not do what it was told.
    #[error("gripper `{gripper}` failed to {action}: {reason}")]
    Gripper {
        /// The gripper.
        gripper: String,
        /// "close" or "open".
        action: &'static str,
        /// What its driver says.
        reason: String,
    },
    /// The robot reported a fault of its own (an emergency stop, a protective stop).
    #[error("robot fault: {0}")]
    Fault(String),
}

/// Why a camera does not see a tag of a body, as the backend knows it (a simulator: at the
/// moment it is asked).
#[derive(Debug, Clone, PartialEq, serde::Serialize, thiserror::Error)]
#[serde(rename_all = "snake_case")]
pub enum TagUnseen {
    /// No tag is declared on the body (on its link, nor on a link bolted to it).
    #[error("no tag is on it, nor on a link bolted to it by fixed joints")]
    NoTag,
    /// The tag is behind the camera.
    #[error("tag {id} ({distance:.2} m away) is behind the camera")]
    Behind {
        /// The tag.
        id: u32,
        /// Its distance to the camera (m).
        distance: f64,
    },
    /// The tag is seen too obliquely to be decoded.
    #[error("tag {id} ({distance:.2} m away) is seen {angle:.0}° off its face, past the 80° a detector decodes")]
    Oblique {
        /// The tag.
        id: u32,
        /// Its distance to the camera (m).
        distance: f64,
        /// Angle between its normal and the direction to the camera (degrees).
        angle: f64,
    },
    /// Some corner images outside the picture.
    #[error("tag {id} ({distance:.2} m away) is out of the image")]
    OutOfImage {
        /// The tag.
        id: u32,
        /// Its distance to the camera (m).
        distance: f64,
    },
    /// A body hides some corner.
    #[error("tag {id} ({distance:.2} m away) is hidden by `{by}`")]
    Hidden {
        /// The tag.
        id: u32,
        /// Its distance to the camera (m).
        distance: f64,
        /// The link whose shape hides it.
        by: String,
    },
    /// The tag is in view now (it was not while the task waited, or its frames were
    /// dropped).
    #[error("tag {id} ({distance:.2} m away, {pixels:.0} px wide) is in view now")]
    InView {
        /// The tag.
        id: u32,
        /// Its distance to the camera (m).
        distance: f64,
        /// Its shortest side in the image (px).
        pixels: f64,
    },
}

/// A gripper command: close on, or open from, an object (or a fixed handle).
#[derive(Debug, Clone, PartialEq)]
pub struct GripCommand {
    /// The gripper's name.
    pub gripper: String,
    /// The link it is on.
    pub link: usize,
    /// The object it closes on or releases, by index in the cell's objects (None: a fixed
    /// handle, nothing to hold).
    pub object: Option<usize>,
    /// Close (`true`) or open.
    pub close: bool,
}

/// A robot, as its driver sees it. A networked robot fits it: `read` returns the latest
/// state received with its time stamp (the executor's watchdog stops the robot when it is
/// older than allowed, or when the link reports it lost), `command` queues the velocity for
/// the next send, and `step` waits for the next tick.
pub trait Robot {
    /// Write the latest state received into `q` (the cell layout) and return its time
    /// stamp. `q` arrives holding the executor's beliefs; a robot writes the coordinates it
    /// measures (its joints) and leaves the others.
    fn read(&mut self, q: &mut DVector<f64>) -> Result<f64, BackendError>;
    /// Joint velocities (cell velocity layout) to apply until the next command.
    fn command(&mut self, velocity: &DVector<f64>) -> Result<(), BackendError>;
    /// Close or open a gripper; returns when it has been told (the executor waits for the
    /// fingers by their joint readings), or why it could not be.
    fn grip(&mut self, command: &GripCommand) -> Result<(), BackendError>;
    /// Stop moving now.
    fn stop(&mut self);
    /// Advance one control period (a real robot: wait for the next tick).
    fn step(&mut self) -> Result<(), BackendError>;
    /// The control period (s).
    fn dt(&self) -> f64;
    /// Whether `read` also writes the objects' poses (a simulator; a motion-capture
    /// system). When not, the executor carries the objects its grippers hold.
    fn measures_objects(&self) -> bool {
        false
    }
    /// Append what the driver has to say since the last call (a command held at a joint's
    /// limit): the run logs each as a warning, in its events and its recording.
    fn notices(&mut self, out: &mut Vec<String>) {
        let _ = out;
    }
}

/// A source of camera measurements.
pub trait Cameras {
    /// Append the tag detections that have become available since the last call, in the
    /// order of their exposures (all the tags of one image together).
    fn observe(&mut self, out: &mut Vec<TagCorners>);
    /// Append the visual-cue detections (camera-space manipulation's dots) that have
    /// become available since the last call, in the order of their exposures. A camera
    /// without a dot detector has none.
    fn observe_cues(&mut self, out: &mut Vec<CueDetection>) {
        let _ = out;
    }
    /// Append the bodies' poses that a perception process of its own has estimated since
    /// the last call (a networked robot's pose topics: `camera → body` transforms), as
    /// sightings in the camera's frame. A camera that reports tag corners has none.
    fn observe_poses(&mut self, out: &mut Vec<Sighting>) {
        let _ = out;
    }
    /// Append the pictures exposed since the last call, in the order of their exposures
    /// (a camera that streams images, for the engine's own trackers to read). A camera
    /// that reports detections has none.
    fn images(&mut self, out: &mut Vec<CameraImage>) {
        let _ = out;
    }
}

/// A picture, as a camera driver delivers it.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraImage {
    /// The link of the camera's optical frame (z out of the lens), by index in the cell's
    /// model.
    pub link: usize,
    /// Time of the exposure (s, the robot's clock).
    pub exposure: f64,
    /// The pixels.
    pub image: Image,
}

/// What only a simulator knows.
pub trait GroundTruth {
    /// The real model and configuration.
    fn truth(&self) -> (&Model, DVector<f64>);
    /// Why camera `camera` does not see the body of `link`, per tag on it or on a link
    /// bolted to it.
    fn unseen(&mut self, camera: usize, link: usize) -> Vec<TagUnseen>;
    /// The real pose of the moving target it scripts outside the cell's model (the
    /// marker an eye-vergence run tracks), if it has one.
    fn target(&self) -> Option<Isometry3<f64>> {
        None
    }
}

/// Everything a run executes on: a robot, and the cameras and ground truth it may have.
pub trait Backend: Robot {
    /// Its cameras, if any.
    fn cameras(&mut self) -> Option<&mut dyn Cameras> {
        None
    }
    /// Its ground truth, if it has one (a simulator).
    fn ground_truth(&mut self) -> Option<&mut dyn GroundTruth> {
        None
    }
}
