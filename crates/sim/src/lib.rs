//! The simulated world: the road, the ego's kinematic bicycle, the VRU; deterministic
//! fixed-step integration. Knows nothing of planning, control, reasons or HTTP.

pub mod road;
pub mod vehicle;
pub mod vru;
pub mod world;
