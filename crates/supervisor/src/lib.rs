//! The supervisor: signals from the world -> every stakeholder's reasons -> trigger -> replan
//! -> explanation, and the closed loop that hosts it. Synchronous, deterministic, no I/O, no
//! clock.
//!
//! [`Supervisor`] is the one decision path; [`episode::Episode`] runs it in the closed loop
//! with the simulator, the planner and the tracker; [`offline`] scores trajectories from
//! elsewhere and [`explain`] answers "why (not)?" at a recorded step, both through it.

pub mod decision;
pub mod defaults;
pub mod episode;
pub mod explain;
pub mod measure;
pub mod noise;
pub mod offline;
pub mod overrides;
mod reasons;
pub mod records;
pub mod scenario;
mod signals;
mod supervisor;
pub mod trigger;

pub use supervisor::{Mode, Supervisor, Verdict, is_misaligned};
