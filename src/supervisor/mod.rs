//! (placeholder until this layer lands; see ARCHITECTURE.md)
