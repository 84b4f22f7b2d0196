//! Control: the MPC tracker that turns a reference path into steering and acceleration.
//!
//! [`mpc`] is the paper's linear time-varying MPC solved by Clarabel; [`qp_pattern`] keeps the
//! QP's sparsity fixed so that Clarabel's data can be updated in place every step;
//! [`tracking`] is the cheap path tracker that predicts the MPC's closed loop for judged
//! decisions.

pub mod mpc;
mod qp_pattern;
pub mod reference;
pub mod tracking;

pub use mpc::{Mpc, MpcOutcome, MpcSettings, MpcStatus, MpcWeights, ReferencePoint};
pub use tracking::PathTracker;
