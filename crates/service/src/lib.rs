//! The service: durable runs ([`store`], SQLite), the [`runtime`] that executes them on
//! blocking threads and broadcasts their events, and the HTTP API ([`server`]: axum routes,
//! SSE, OpenAPI, problem+json errors, the dashboard).

pub mod limits;
pub mod runtime;
pub mod server;
pub mod store;
