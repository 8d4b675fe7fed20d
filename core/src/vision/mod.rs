//! Cameras and square fiducial tags: pinhole projection with its Jacobians, visibility,
//! tag pose estimation (PnP), simulated pixel noise, and a cell's [`Sensors`] with the
//! [`Sighting`]s they make.
//!
//! Conventions (OpenCV): a camera frame has its optical axis along +z, x to the right
//! and y down in the image; pixel `(0, 0)` is the centre of the top-left pixel. A pose
//! named `cam_pose` is the world pose of the camera frame (`p_world = cam_pose · p_cam`);
//! an attached camera or tag sits at `link pose · offset`. Twists are `(v, ω)`, linear
//! part first, and perturb a pose on the right (`T · exp(ξ)`), as in [`crate::math`].
//!
//! Every function here is pure over fixed-size nalgebra types: nothing allocates, and
//! everything random takes the caller's RNG so simulations replay exactly.

pub mod blobs;
mod bundle;
mod camera;
pub mod csm;
mod cue;
mod estimator;
pub mod ga;
mod noise;
mod pnp;
pub mod render;
mod sensors;
mod tag;
pub mod tracking;

pub use bundle::{estimate_body_pose, BundleEstimate, BundleTag};
pub use camera::{
    point_jacobian, pose_jacobian, project, project_world, visible, Camera, Pinhole, MIN_DEPTH,
};
pub use cue::{Cue, CueDetection, ViewCamera};
pub use estimator::{Estimator, TagCorners};
pub use noise::{add_pixel_noise, standard_normal_pair};
pub use pnp::{estimate_tag_pose, tag_pose_covariance, PnpEstimate, PNP_MAX_ITERATIONS};
pub use sensors::{Sensors, Sighting};
pub use tag::{
    project_tag, relative_body_pose, tag_corners, tag_visible, Tag, TAG_MAX_VIEWING_ANGLE,
};
