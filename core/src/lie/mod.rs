//! Lie brackets and steering of driftless systems: vector fields evaluated on jets (so
//! that brackets of any depth are exact), the P. Hall basis of the free Lie algebra and
//! its structure constants, the rank test, and the Lafferriere–Sussmann planner that
//! steers `ẋ = Σ g_i(x) u_i` with commutators of the fields' flows (the book's
//! "Stratified systems").
//!
//! ```
//! use strata_core::lie::{HallBasis};
//! let b = HallBasis::new(2, 3).unwrap();
//! let texts: Vec<String> = (0..b.len()).map(|i| b.text(i)).collect();
//! assert_eq!(texts, ["X1", "X2", "[X1,X2]", "[X1,[X1,X2]]", "[X2,[X1,X2]]"]);
//! ```

mod ball;
mod field;
mod hall;
mod jet;
mod steer;
mod stratified;

pub use ball::{
    inverse_left_jacobian, unwrapped_angle, Ball, BallFinger, BallGait, BallState, Cycle,
    GaitOptions, MAX_CYCLES,
};
pub use field::{
    bracket, evaluations, rank, Analytic, Coordinate, Family, Rank, Sampled, VectorField,
};
pub use hall::{witt, HallBasis, LieAlgebra, Word, MAX_ELEMENTS};
pub use jet::{Jet, Scalar};
pub use steer::{flow, plan_pass, spanning, steer, Pass, Piece, SteerOptions, Steering};
pub use stratified::{Contact, Coupling, Gait, GaitPiece, Member, Report, StratifiedSystem};
