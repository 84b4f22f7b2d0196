//! One run of a scenario in the closed loop, and what it records: the scenario file, the
//! world's signals, the supervisor's reasons, the decisions among candidates judged by
//! predicted reasons, the ego's driving stack stepping the simulator, records and the summary.
//! Synchronous, deterministic, no I/O, no clock.
//!
//! [`episode::Episode`] runs one scenario; [`offline`] scores trajectories from elsewhere
//! and [`explain`] answers "why (not)?" at a recorded step, both through the
//! [`reasonable_supervisor::Supervisor`].

pub mod decision;
pub mod defaults;
pub mod episode;
pub mod explain;
pub mod measure;
pub mod noise;
pub mod offline;
pub mod overrides;
pub mod records;
pub mod scenario;
mod signals;
