//! (placeholder until this layer lands; see ARCHITECTURE.md)

pub mod vehicle;
