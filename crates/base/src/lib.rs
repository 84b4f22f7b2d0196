//! The base layer of `reasonable`: what every other crate may use and nothing else defines.
//!
//! - [`geom`]: nalgebra aliases, poses and frames, boxes and polygons;
//! - [`frame`]: the road frame, a reference line with arc length `s` and lateral offset `d`
//!   ([`frame::ReferenceLine`]), in which the road answers every question about lanes;
//! - [`body`]: the ego's geometry ([`body::VehicleGeometry`]: wheelbase, body box, collision
//!   circles), owned by the simulated vehicle and borrowed by the planner;
//! - [`settings`]: validation of settings structs ([`settings::SettingError`]);
//! - [`text`]: source files and located diagnostics ([`text::Diagnostic`]), for the
//!   stakeholder language and the scenario files alike.
//!
//! It knows nothing of the language, the simulator, planning, control or I/O.

pub mod body;
pub mod frame;
pub mod geom;
pub mod settings;
pub mod text;
