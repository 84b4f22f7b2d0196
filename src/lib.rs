//! `reasonable`: human reasons-based supervision of an automated vehicle.
//!
//! Layers, each depending only on those above it (see `ARCHITECTURE.md`):
//!
//! ```text
//! geom -> dsl -> sim -> plan -> control -> supervisor -> runtime/store -> server -> cli
//! ```
//!
//! Everything above `runtime` is synchronous, deterministic and free of I/O and clocks.

pub mod geom;

pub mod settings;

pub mod dsl;

pub mod sim;

pub mod plan;

pub mod control;

pub mod supervisor;

pub mod store;

pub mod runtime;

pub mod server;

pub mod cli;
