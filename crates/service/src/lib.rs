//! The service: durable runs ([`store`], SQLite or PostgreSQL), the [`runtime`] that executes
//! them on blocking threads, broadcasts their events and shares a database with other
//! replicas, and the HTTP API ([`server`]: axum routes, SSE, OpenAPI, problem+json errors,
//! the dashboard).

pub mod limits;
pub mod runtime;
pub mod server;
pub mod store;
pub mod testing;
