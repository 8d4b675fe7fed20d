//! The allowed-collision matrix, and collision / distance queries on configurations and on
//! straight paths between them, over the shapes of a model ([`crate::model::Geometry`]).
//!
//! parry speaks glam; poses go to it through `model`'s one conversion.

mod check;
mod path;

pub use check::{
    AllowedCollisions, Attachment, CollisionChecker, CollisionData, Contact, Proximity,
};
pub use path::{PathCheck, PathValidation};
