//! The simulated world: the road, the ego's kinematic bicycle, the other road users (the
//! agents); deterministic fixed-step integration. Knows nothing of planning, control,
//! reasons or HTTP.

pub mod agent;
pub mod road;
pub mod vehicle;
pub mod world;
