//! # strata-core
//!
//! The Strata engine without scripting: rigid-body math, kinematic models loaded from
//! URDF, collision checking, and the configuration space of a whole robot cell.
//!
//! The style follows Pinocchio: a [`model::Model`] is an immutable description and a
//! [`model::Data`] holds the buffers of one evaluation; algorithms are free functions
//! over `(model, data, q)` and allocate nothing per call.
//!
//! ```
//! use strata_core::model::{self, Model, Data, ReferenceFrame};
//! let model = Model::from_urdf_str(r#"
//!   <robot name="pendulum">
//!     <link name="base"/><link name="arm"/>
//!     <joint name="j" type="revolute"><parent link="base"/><child link="arm"/>
//!       <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
//!   </robot>"#).unwrap();
//! let mut data = Data::new(&model);
//! let q = nalgebra::DVector::from_vec(vec![0.5]);
//! model::forward_kinematics(&model, &mut data, &q);
//! let arm = model.link_id("arm").unwrap();
//! assert!((data.pose(arm).rotation.angle() - 0.5).abs() < 1e-15);
//! ```

#![warn(missing_docs)]

pub mod bounds;
pub mod cell;
pub mod collision;
pub mod control;
pub mod error;
pub mod exec;
pub mod fs;
pub mod graph;
pub mod lie;
pub mod math;
pub mod model;
pub mod plan;
pub mod record;
pub mod solve;
pub mod srdf;
pub mod sweep;
pub mod vision;

pub use error::{Error, Result};
