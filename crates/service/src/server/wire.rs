//! The HTTP-only parts of the JSON: request bodies, runs as resources, pages, the `end`
//! event and health. Records, explanations and diagnostics are the public format shared with
//! the command line (`reasonable-format`); nothing here is written to a file.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use reasonable_episode::offline::{AgentSample, EgoSample, TrajectoryPoint};
use reasonable_format::diagnostics::DiagnosticView;
use reasonable_format::records::{ModeView, StepView, SummaryView};

use crate::store::{RunEnd, RunRow, RunStatus};

// ---------------------------------------------------------------- requests

/// A file: its name (shown in diagnostics) and its text.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct SourceFile {
    /// E.g. `driver.reasons`: at most `--max-file-name-bytes` (255) bytes as sent; the
    /// server keeps its last path component, without control characters.
    #[schema(example = "driver.reasons", max_length = 255)]
    pub name: String,
    /// The file's text: at most 1 MiB.
    pub text: String,
}

/// `"max"` (as fast as possible) or a real-time factor (`1` = real time, `2` = twice as
/// fast), 0.01 ..= 1000: a number, in a request and in a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub(super) enum PaceWire {
    Factor(f64),
    Word(PaceWord),
}

/// As fast as the machine allows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub(super) enum PaceWord {
    Max,
}

// By hand: the derive cannot bound the number of an untagged variant.
impl utoipa::PartialSchema for PaceWire {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{ObjectBuilder, OneOfBuilder, Type};
        OneOfBuilder::new()
            .item(
                ObjectBuilder::new()
                    .schema_type(Type::Number)
                    .minimum(Some(crate::runtime::Pace::MIN_FACTOR))
                    .maximum(Some(crate::runtime::Pace::MAX_FACTOR)),
            )
            .item(
                ObjectBuilder::new()
                    .schema_type(Type::String)
                    .enum_values(Some(["max"])),
            )
            .description(Some(
                "`\"max\"` (as fast as possible) or a real-time factor (`1` = real time, `2` = \
                 twice as fast), 0.01 ..= 1000: a number, in a request and in a run.",
            ))
            .into()
    }
}

impl ToSchema for PaceWire {}

impl PaceWire {
    /// The pace as the store records it (`max`, or the factor's shortest decimal).
    fn from_stored(text: &str) -> PaceWire {
        match text.parse::<f64>() {
            Ok(f) => PaceWire::Factor(f),
            Err(_) => PaceWire::Word(PaceWord::Max),
        }
    }
}

/// Start a run (JSON form).
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct CreateRunRequest {
    /// The scenario file's text (TOML, docs/scenario.md); diagnostics call it `scenario.toml`.
    pub scenario: String,
    /// Stakeholder files (the DSL, docs/dsl.md), at most `--max-stakeholders` (32). Left
    /// out or empty: the paper's three (policymaker, cyclist, driver), and the response says
    /// so in `notes`.
    #[serde(default)]
    #[schema(max_items = 32)]
    pub stakeholders: Vec<SourceFile>,
    /// Default: `supervised`, unless the scenario sets `supervision.enabled = false`.
    pub mode: Option<ModeView>,
    /// Default: `"max"`.
    #[schema(value_type = Option<PaceWire>)]
    pub pace: Option<PaceWire>,
    /// Settings besides the files, as `reasonable run --set` takes them: a scenario key
    /// (`time.limit_s`, `agents.c1.speed_kmh`, `noise.seed`) or a stakeholder's `param` or
    /// `threshold` (`driver.t_th`, `cyclist.threshold`), each `"KEY=VALUE"` or `{"key",
    /// "value"}`, applied in order. At most `--max-overrides` of at most
    /// `--max-override-bytes` each. Recorded in the summary.
    #[serde(default)]
    #[schema(example = json!(["driver.t_th=8s", {"key": "agents.c1.speed_kmh", "value": "12"}]), max_items = 64)]
    pub overrides: Vec<OverrideWire>,
}

/// One override: `"KEY=VALUE"`, or its key and value (a value may be a string, a number or
/// a boolean; a number is in the key's unit, a string may carry a unit: `"3 m/s"`).
#[derive(Debug, Clone, PartialEq, Deserialize, ToSchema)]
#[serde(untagged)]
pub(super) enum OverrideWire {
    Text(String),
    Pair {
        #[schema(example = "driver.t_th")]
        key: String,
        value: OverrideValue,
    },
}

/// An override's value: text as `--set` takes it (`"8 s"`), a number or a boolean.
#[derive(Debug, Clone, PartialEq, Deserialize, ToSchema)]
#[serde(untagged)]
pub(super) enum OverrideValue {
    Text(String),
    Number(f64),
    Bool(bool),
}

impl OverrideValue {
    /// As `--set` would have it after the `=`.
    pub(super) fn text(&self) -> String {
        match self {
            OverrideValue::Text(t) => t.clone(),
            OverrideValue::Number(f) => f.to_string(),
            OverrideValue::Bool(b) => b.to_string(),
        }
    }
}

/// Start a run (multipart form, as `curl -F`): the same fields as the JSON form, files as
/// file parts (with a file name).
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[allow(dead_code)] // Documents the form; the parts are read one by one.
pub(super) struct CreateRunForm {
    /// The scenario file (TOML).
    #[schema(value_type = String, format = Binary)]
    pub scenario: Vec<u8>,
    /// A stakeholder file; repeat the part for each file. Its file name is used in
    /// diagnostics. None: the paper's three.
    #[schema(value_type = Option<Vec<String>>, format = Binary, nullable = false, max_items = 32)]
    pub stakeholders: Option<Vec<Vec<u8>>>,
    /// `supervised` or `baseline`.
    #[schema(nullable = false)]
    pub mode: Option<ModeView>,
    /// `max` or a real-time factor 0.01 ..= 1000, in decimal digits (`1`, `0.5`).
    #[schema(
        nullable = false,
        pattern = r"^(max|0*(1000(\.0+)?|[1-9][0-9]{0,2}(\.[0-9]+)?|\.(0[1-9]|[1-9])[0-9]*))$"
    )]
    pub pace: Option<String>,
    /// One `KEY=VALUE` override; repeat the part for each (as `--set`), at most 64.
    #[schema(nullable = false, max_items = 64)]
    pub overrides: Option<Vec<String>>,
}

/// Check stakeholder files (JSON form).
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct CheckRequest {
    /// One or more files, at most `--max-stakeholders` (32).
    #[schema(min_items = 1, max_items = 32)]
    pub stakeholders: Vec<SourceFile>,
}

/// Check stakeholder files (multipart form): repeat the `stakeholders` file part (each
/// with a file name).
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[allow(dead_code)] // Documents the form.
pub(super) struct CheckForm {
    #[schema(value_type = Vec<String>, format = Binary, min_items = 1, max_items = 32)]
    pub stakeholders: Vec<Vec<u8>>,
}

// ---------------------------------------------------------------- runs

/// Where to find a run's parts.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub(super) struct RunLinks {
    #[serde(rename = "self")]
    pub self_: String,
    pub events: String,
    pub steps: String,
    pub replans: String,
    pub explain: String,
}

/// `queued` (waiting for a replica with a free slot), `running`, or how the run ended:
/// `finished` (goal, collision or time limit: see the summary), `cancelled`, `interrupted`
/// (the server, or the replica that ran it, stopped), `failed`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub(super) enum RunStatusWire {
    Queued,
    Running,
    Finished,
    Cancelled,
    Interrupted,
    Failed,
}

impl From<RunStatus> for RunStatusWire {
    fn from(s: RunStatus) -> RunStatusWire {
        match s {
            RunStatus::Queued => RunStatusWire::Queued,
            RunStatus::Running => RunStatusWire::Running,
            RunStatus::Finished => RunStatusWire::Finished,
            RunStatus::Cancelled => RunStatusWire::Cancelled,
            RunStatus::Interrupted => RunStatusWire::Interrupted,
            RunStatus::Failed => RunStatusWire::Failed,
        }
    }
}

/// A run: what it runs, how far it got, and how it ended.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub(super) struct RunView {
    #[schema(example = 1)]
    pub id: u64,
    pub status: RunStatusWire,
    pub mode: ModeView,
    /// `max` or the real-time factor (a number, as it was sent).
    pub pace: PaceWire,
    /// RFC 3339, UTC.
    pub created_at: String,
    pub updated_at: String,
    /// `scenario.name` from the file.
    pub scenario: String,
    /// The scenario's file name as submitted.
    pub scenario_file: String,
    /// The stakeholders, in declaration order.
    pub stakeholders: Vec<String>,
    /// `submitted`, or `embedded` when no stakeholder file was sent and the paper's three
    /// were used.
    pub stakeholder_files: String,
    /// Steps recorded so far.
    pub steps: u64,
    pub replans: u64,
    /// Simulated time of the last recorded step, s.
    pub t_s: Option<f64>,
    /// The id of the last event recorded (for `Last-Event-ID`).
    pub last_event_id: u64,
    /// Once ended (absent when a crash cut the run off).
    pub summary: Option<SummaryView>,
    /// Why it ended, when not `finished`.
    pub detail: Option<String>,
    /// The server process (`host:pid:start_ms`) that executes the run, or did: one of the
    /// replicas when several share a database. Absent while queued.
    pub replica: Option<String>,
    /// Plain-language remarks, e.g. that the paper's stakeholders were used.
    pub notes: Vec<String>,
    pub links: RunLinks,
}

/// A created run, with the stakeholder files' warnings.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub(super) struct RunCreated {
    #[serde(flatten)]
    pub run: RunView,
    /// Warnings of the stakeholder compiler (the run started regardless).
    pub warnings: Vec<DiagnosticView>,
}

/// A page of runs, newest first.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub(super) struct RunPage {
    pub runs: Vec<RunView>,
    /// The next page (older runs), when there may be one.
    pub next: Option<String>,
}

/// Formats ms since the Unix epoch as RFC 3339 UTC with milliseconds.
pub(super) fn rfc3339(ms: i64) -> String {
    let secs = ms.div_euclid(1000);
    let millis = ms.rem_euclid(1000);
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    // Civil date from days since 1970-01-01 (proleptic Gregorian; H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{millis:03}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

impl From<&RunRow> for RunView {
    fn from(r: &RunRow) -> RunView {
        let base = format!("/v1/runs/{}", r.id);
        let mut notes = Vec::new();
        if r.default_stakeholders {
            notes.push(format!(
                "no stakeholder file was sent: the paper's stakeholders are used ({})",
                r.stakeholders.join(", ")
            ));
        }
        RunView {
            id: r.id,
            status: r.status.into(),
            mode: r.mode.into(),
            pace: PaceWire::from_stored(&r.pace),
            created_at: rfc3339(r.created_ms),
            updated_at: rfc3339(r.updated_ms),
            scenario: r.scenario_name.clone(),
            scenario_file: r.scenario_file.clone(),
            stakeholders: r.stakeholders.clone(),
            stakeholder_files: if r.default_stakeholders {
                "embedded"
            } else {
                "submitted"
            }
            .to_owned(),
            steps: r.steps,
            replans: r.replans,
            t_s: r.last_t_s,
            last_event_id: r.last_seq,
            summary: r.summary.as_ref().map(SummaryView::from),
            detail: r.detail.clone(),
            replica: r.replica.clone(),
            notes,
            links: RunLinks {
                events: format!("{base}/events"),
                steps: format!("{base}/steps"),
                replans: format!("{base}/replans"),
                explain: format!("{base}/explain?t="),
                self_: base,
            },
        }
    }
}

/// Step records of a run (streamed from the store: the handler writes this shape itself).
#[derive(Debug, Clone, Serialize, ToSchema)]
#[allow(dead_code)] // Documents the streamed body.
pub(super) struct StepPage {
    pub run: u64,
    pub count: usize,
    pub steps: Vec<StepView>,
}

/// The `end` event: how the run ended.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub(super) struct EndView {
    pub status: RunStatusWire,
    pub summary: Option<SummaryView>,
    pub detail: Option<String>,
}

impl From<&RunEnd> for EndView {
    fn from(e: &RunEnd) -> EndView {
        EndView {
            status: e.status.into(),
            summary: e.summary.as_ref().map(SummaryView::from),
            detail: e.detail.clone(),
        }
    }
}

// ---------------------------------------------------------------- evaluate

/// The ego at one instant (reference point: the rear axle).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct EgoSampleWire {
    pub x_m: f64,
    pub y_m: f64,
    /// Counter-clockwise from +x.
    pub heading_rad: f64,
    pub speed_mps: f64,
    /// Default 0.
    #[serde(default)]
    pub accel_mps2: f64,
    /// Default 0.
    #[serde(default)]
    pub steer_rad: f64,
}

/// An agent at one instant (reference point: the middle of its box's rear edge, a cyclist's
/// rear wheel).
#[derive(Debug, Clone, PartialEq, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct AgentSampleWire {
    /// The scenario's id of the agent (`c1`); may be left out in the older `vru` field.
    #[schema(example = "c1")]
    pub id: Option<String>,
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
    pub speed_mps: f64,
}

/// One instant of a trajectory.
#[derive(Debug, Clone, PartialEq, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct TrajectoryPointWire {
    /// Time since the start, s; strictly increasing.
    pub t_s: f64,
    pub ego: EgoSampleWire,
    /// Every agent of the scenario, by id, in any order (their bodies are the scenario's).
    #[serde(default)]
    pub agents: Vec<AgentSampleWire>,
    /// The older form for a scenario with one agent: its state. Not together with `agents`.
    pub vru: Option<AgentSampleWire>,
}

impl TrajectoryPointWire {
    /// The point with its agents in the order of the scenario's `ids`; `Err` says what does
    /// not match.
    pub(super) fn to_point(&self, ids: &[&str]) -> Result<TrajectoryPoint, String> {
        let sample = |a: &AgentSampleWire| AgentSample {
            x_m: a.x_m,
            y_m: a.y_m,
            heading_rad: a.heading_rad,
            speed_mps: a.speed_mps,
        };
        let agents = match (&self.vru, self.agents.is_empty()) {
            (Some(_), false) => {
                return Err("has both `vru` and `agents`; send `agents` only".to_owned());
            }
            (Some(vru), true) => {
                if ids.len() != 1 {
                    return Err(format!(
                        "gives `vru`, which is for a scenario with one agent; this scenario \
                         has {}: send `agents` with the ids {}",
                        ids.len(),
                        ids.join(", ")
                    ));
                }
                vec![sample(vru)]
            }
            (None, _) => {
                if let Some(extra) = self
                    .agents
                    .iter()
                    .find(|a| a.id.as_deref().is_none_or(|id| !ids.contains(&id)))
                {
                    return Err(match &extra.id {
                        Some(id) => format!(
                            "has agent `{id}`, which the scenario does not (its agents: {})",
                            ids.join(", ")
                        ),
                        None => "has an agent without an `id`".to_owned(),
                    });
                }
                let mut ordered = Vec::with_capacity(ids.len());
                for id in ids {
                    let mut matching = self.agents.iter().filter(|a| a.id.as_deref() == Some(id));
                    match (matching.next(), matching.next()) {
                        (Some(a), None) => ordered.push(sample(a)),
                        (None, _) => return Err(format!("has no state for agent `{id}`")),
                        (Some(_), Some(_)) => {
                            return Err(format!("has agent `{id}` twice"));
                        }
                    }
                }
                ordered
            }
        };
        Ok(TrajectoryPoint {
            t_s: self.t_s,
            ego: EgoSample {
                x_m: self.ego.x_m,
                y_m: self.ego.y_m,
                heading_rad: self.ego.heading_rad,
                speed_mps: self.ego.speed_mps,
                accel_mps2: self.ego.accel_mps2,
                steer_rad: self.ego.steer_rad,
            },
            agents,
        })
    }
}

/// Score a trajectory from any planner.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct EvaluateRequest {
    /// The scenario (TOML) for the road, the ego's body, the goal and the replan policy.
    /// Default: the paper's experiment.
    pub scenario: Option<String>,
    /// Stakeholder files, at most `--max-stakeholders` (32). Default: the paper's three.
    #[serde(default)]
    #[schema(max_items = 32)]
    pub stakeholders: Vec<SourceFile>,
    /// The states over time (at most 100 000 points).
    #[schema(min_items = 1, max_items = 100_000)]
    pub trajectory: Vec<TrajectoryPointWire>,
}

// ---------------------------------------------------------------- health

/// Liveness and load.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub(super) struct Health {
    #[schema(example = "ok")]
    pub status: String,
    pub version: String,
    /// Runs executing now.
    pub runs_executing: usize,
    pub max_runs: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_matches_known_instants() {
        assert_eq!(rfc3339(0), "1970-01-01T00:00:00.000Z");
        // 2024-02-29T12:34:56.789Z (a leap day), from `date -u -d @1709210096`.
        assert_eq!(rfc3339(1_709_210_096_789), "2024-02-29T12:34:56.789Z");
        assert_eq!(rfc3339(-1), "1969-12-31T23:59:59.999Z");
    }
}
