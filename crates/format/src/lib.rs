//! The public format of `reasonable`'s outputs: the JSON a user reads is the same in the
//! command line's files (`steps.jsonl`, `replans.jsonl`, `summary.json`, `check --format
//! json`) and over HTTP, because both serialise these types. Each is converted explicitly
//! from the core's records (`reasonable-episode`, `reasonable-supervisor`), so the public shape is stated here, in
//! one place, and a change in the core cannot change it silently.
//!
//! Numbers: SI units, named in the field (`_m`, `_s`, `_mps`, `_rad`). A value that is not a
//! number (no reference at the run's last step, say) is `null`. Statuses are enums of
//! snake_case strings. [`FORMAT_VERSION`] names this shape; docs/outputs.md documents it.
//!
//! The format reads as well as it writes: every view is `Deserialize`, and a record read and
//! written again gives the same bytes (`null` reads back as NaN; serde_json's
//! `float_roundtrip` reads every number back as the `f64` that was written). The figures, `plot`
//! and `eval` read run files through these types, never through untyped JSON.
//!
//! - [`diagnostics`]: located diagnostics, setting errors, the check report;
//! - [`records`]: step records, replans (the explanation), the run's summary;
//! - [`explain`]: "why (not)?" at a step, and the scoring of an external trajectory;
//! - [`scene`]: a run's scene for drawing: the road as shapes, the bodies, the agents'
//!   predictions, the goal;
//! - [`table`]: the step records as CSV (`steps.csv`).

pub mod diagnostics;
pub mod explain;
pub mod records;
pub mod scene;
pub mod table;

/// The version of the public format. Bumped when a field is renamed or removed (adding a
/// field is compatible). 1: one VRU (`vru: {x_m, y_m}` in a step); 2: any number of agents
/// (`agents: [{id, kind, x_m, y_m, heading_rad, speed_mps}]`).
pub const FORMAT_VERSION: u32 = 2;

/// `value` as one line of JSON with its newline (a line of a `.jsonl` file).
pub fn json_line<T: serde::Serialize>(value: &T) -> Result<Vec<u8>, serde_json::Error> {
    let mut line = serde_json::to_vec(value)?;
    line.push(b'\n');
    Ok(line)
}

/// Reads a number that JSON could not hold as one: serde_json writes NaN and the infinities as
/// `null`, and a reader of the records takes `null` back as NaN (written as `null` again, so a
/// record read and written again gives the same bytes). Used on every plain `f64` of the views.
pub(crate) fn number_or_null<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
) -> Result<f64, D::Error> {
    use serde::Deserialize;
    Ok(Option::<f64>::deserialize(deserializer)?.unwrap_or(f64::NAN))
}
