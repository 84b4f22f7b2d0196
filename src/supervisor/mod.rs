//! The supervisor: signals from the world -> evaluate every stakeholder -> trigger -> replan
//! -> record explanations. Synchronous, deterministic, no I/O, no clock.

pub mod defaults;
pub mod episode;
pub mod explain;
pub mod offline;
pub mod reasons;
pub mod records;
pub mod scenario;
pub mod signals;
pub mod trigger;
