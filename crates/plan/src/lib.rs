//! The global planner: A* over the lattice of motion primitives (arcs of the kinematic
//! bicycle model), minimising the paper's path cost (eq. 7)
//! `J = w1 J_length + w2 J_smoothness + w3 J_obstacle_clearance + w4 J_traffic_rule`.
//!
//! - [`primitives`]: the arcs, generated from the model's exact constant-steering solution;
//! - [`map`]: the planning map, obstacles (static and constant-velocity moving), the goal
//!   region and the collision check of a pose;
//! - [`search`]: the A* search, its cost terms, heuristic and outcome;
//! - [`path`]: the output path (dense samples, interpolation, projection).
//!
//! The ego's body is the simulated vehicle's own
//! ([`reasonable_base::body::VehicleGeometry`]); the planner knows nothing of `sim`.
//!
//! Searches are deterministic: the same request gives the same path, bit for bit. Bad
//! requests are `Err`; failed searches are [`PlanStatus`] values.

pub mod map;
pub mod path;
pub mod primitives;
pub mod search;
pub mod settings;

pub use map::{GoalRegion, Obstacle, PlanningMap, PoseCheck, check_pose};
pub use path::{Path, PathError, PathPoint, PathSegment, Projection};
pub use primitives::{LocalSample, Primitive};
pub use search::{
    CostBreakdown, PlanError, PlanOutcome, PlanRequest, PlanStats, PlanStatus, Planner, heuristic,
};
pub use settings::{CostWeights, PlannerSettings, TimingModel};
