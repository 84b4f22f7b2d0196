//! Control: the MPC tracker that turns a reference path into steering and acceleration.
//!
//! [`mpc`] is the paper's linear time-varying MPC, its QP solved by a dual active-set method
//! on the condensed problem ([`active_set`]) or, for reference, by Clarabel on the sparse one;
//! [`tracking`] is the cheap path tracker that predicts the MPC's closed loop for judged
//! decisions.

mod active_set;
pub mod mpc;
pub mod reference;
pub mod tracking;

pub use mpc::{Mpc, MpcOutcome, MpcSettings, MpcSolver, MpcStatus, MpcWeights, ReferencePoint};
pub use tracking::PathTracker;
