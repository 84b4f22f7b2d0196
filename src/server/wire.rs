//! The JSON wire format: request and response types of the API, with explicit conversions
//! from the core's records. The core's types never reach the wire directly, so the API's
//! shape is stated (and documented in the OpenAPI spec) here, in one place.
//!
//! Numbers: SI units, named in the field (`_m`, `_s`, `_mps`, `_rad`). A value that is not a
//! number (no reference at the run's last step, say) is `null`.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::dsl::{Diagnostic, Program, Severity};
use crate::settings::SettingError;
use crate::store::{RunEnd, RunRow, RunStatus};
use crate::supervisor::explain::Explain;
use crate::supervisor::offline::{EgoSample, Evaluated, TrajectoryPoint, VruSample, WouldReplan};
use crate::supervisor::records::{
    Explanation, NamedValues, ReplanRecord, StakeholderScore, StepRecord, Summary, decision_name,
};

/// Values by name, in their declaration order (a JSON object).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Numbers(pub Vec<(String, f64)>);

impl Serialize for Numbers {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            map.serialize_entry(k, v)?;
        }
        map.end()
    }
}

impl From<&NamedValues> for Numbers {
    fn from(v: &NamedValues) -> Numbers {
        Numbers(v.iter().map(|(k, x)| (k.to_owned(), x)).collect())
    }
}

// ---------------------------------------------------------------- requests

/// A file: its name (shown in diagnostics) and its text.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SourceFile {
    /// E.g. `driver.reasons`.
    #[schema(example = "driver.reasons")]
    pub name: String,
    pub text: String,
}

/// `supervised` (scores below their thresholds trigger replans) or `baseline` (scores are
/// recorded, never acted on: the paper's baseline controller).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ModeWire {
    Supervised,
    Baseline,
}

/// `"max"` (as fast as possible) or a real-time factor (`1` = real time, `2` = twice as
/// fast), 0.01 ..= 1000.
#[derive(Debug, Clone, PartialEq, Deserialize, ToSchema)]
#[serde(untagged)]
pub enum PaceWire {
    Factor(f64),
    Word(String),
}

/// Start a run (JSON form).
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateRunRequest {
    /// The scenario file's text (TOML, docs/scenario.md); diagnostics call it `scenario.toml`.
    pub scenario: String,
    /// Stakeholder files (the DSL, docs/dsl.md). Left out or empty: the paper's three
    /// (policymaker, cyclist, driver), and the response says so in `notes`.
    #[serde(default)]
    pub stakeholders: Vec<SourceFile>,
    /// Default: `supervised`, unless the scenario sets `supervision.enabled = false`.
    pub mode: Option<ModeWire>,
    /// Default: `"max"`.
    #[schema(value_type = Option<PaceWire>)]
    pub pace: Option<PaceWire>,
}

/// Start a run (multipart form, as `curl -F`): the same fields as the JSON form, files as
/// file parts.
#[derive(Debug, ToSchema)]
#[allow(dead_code)] // Documents the form; the parts are read one by one.
pub struct CreateRunForm {
    /// The scenario file (TOML).
    #[schema(value_type = String, format = Binary)]
    pub scenario: Vec<u8>,
    /// A stakeholder file; repeat the part for each file. Its file name is used in
    /// diagnostics. None: the paper's three.
    #[schema(value_type = Option<Vec<String>>, format = Binary)]
    pub stakeholders: Option<Vec<Vec<u8>>>,
    /// `supervised` or `baseline`.
    pub mode: Option<ModeWire>,
    /// `max` or a real-time factor.
    pub pace: Option<String>,
}

/// Check stakeholder files (JSON form).
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CheckRequest {
    pub stakeholders: Vec<SourceFile>,
}

/// Check stakeholder files (multipart form): repeat the `stakeholders` file part.
#[derive(Debug, ToSchema)]
#[allow(dead_code)] // Documents the form.
pub struct CheckForm {
    #[schema(value_type = Vec<String>, format = Binary)]
    pub stakeholders: Vec<Vec<u8>>,
}

// ---------------------------------------------------------------- diagnostics

/// A byte range in a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
pub struct SpanView {
    pub start: usize,
    pub end: usize,
}

/// One finding about one place in one file.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct DiagnosticView {
    /// `error` or `warning`.
    #[schema(example = "error")]
    pub severity: String,
    /// Stable code: `E…` for the DSL (docs/dsl.md), `S…` for scenario files.
    #[schema(example = "E0201")]
    pub code: String,
    pub message: String,
    pub file: String,
    /// 1-based.
    pub line: usize,
    /// 1-based, in characters.
    pub column: usize,
    pub span: SpanView,
    /// A short note about the marked span.
    pub label: String,
    /// How to fix it ("did you mean …?").
    pub hint: Option<String>,
    /// The diagnostic as `reasonable check` prints it, with the source line and a caret.
    pub rendered: Option<String>,
}

impl From<&Diagnostic> for DiagnosticView {
    fn from(d: &Diagnostic) -> DiagnosticView {
        DiagnosticView {
            severity: match d.severity {
                Severity::Error => "error",
                Severity::Warning => "warning",
            }
            .to_owned(),
            code: d.code.clone(),
            message: d.message.clone(),
            file: d.file.clone(),
            line: d.line,
            column: d.column,
            span: SpanView {
                start: d.span.start,
                end: d.span.end,
            },
            label: d.label.clone(),
            hint: d.hint.clone(),
            rendered: None,
        }
    }
}

impl DiagnosticView {
    /// With the rendering against the files it points into.
    pub fn rendered(d: &Diagnostic, sources: &[crate::dsl::Source]) -> DiagnosticView {
        DiagnosticView {
            rendered: Some(d.render(sources)),
            ..DiagnosticView::from(d)
        }
    }
}

/// An invalid field or setting.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct SettingErrorView {
    /// Dotted key, e.g. `pace` or `time.dt_s`.
    pub key: String,
    pub message: String,
    /// The allowed range or values, in words.
    pub allowed: Option<String>,
}

impl From<&SettingError> for SettingErrorView {
    fn from(e: &SettingError) -> SettingErrorView {
        SettingErrorView {
            key: e.key.clone(),
            message: e.message.clone(),
            allowed: e.allowed.clone(),
        }
    }
}

// ---------------------------------------------------------------- runs

/// Where to find a run's parts.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct RunLinks {
    #[serde(rename = "self")]
    pub self_: String,
    pub events: String,
    pub steps: String,
    pub replans: String,
    pub explain: String,
}

/// `running`, or how the run ended: `finished` (goal, collision or time limit: see the
/// summary), `cancelled`, `interrupted` (the server stopped), `failed`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum RunStatusWire {
    Running,
    Finished,
    Cancelled,
    Interrupted,
    Failed,
}

impl From<RunStatus> for RunStatusWire {
    fn from(s: RunStatus) -> RunStatusWire {
        match s {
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
pub struct RunView {
    #[schema(example = 1)]
    pub id: u64,
    pub status: RunStatusWire,
    pub mode: ModeWire,
    /// `max` or the real-time factor.
    #[schema(example = "max")]
    pub pace: String,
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
    /// Plain-language remarks, e.g. that the paper's stakeholders were used.
    pub notes: Vec<String>,
    pub links: RunLinks,
}

/// A created run, with the stakeholder files' warnings.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct RunCreated {
    #[serde(flatten)]
    pub run: RunView,
    /// Warnings of the stakeholder compiler (the run started regardless).
    pub warnings: Vec<DiagnosticView>,
}

/// A page of runs, newest first.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct RunPage {
    pub runs: Vec<RunView>,
    /// The next page (older runs), when there may be one.
    pub next: Option<String>,
}

/// Formats ms since the Unix epoch as RFC 3339 UTC with milliseconds.
pub fn rfc3339(ms: i64) -> String {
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
            mode: match r.mode {
                crate::supervisor::episode::Mode::Supervised => ModeWire::Supervised,
                crate::supervisor::episode::Mode::Baseline => ModeWire::Baseline,
            },
            pace: r.pace.clone(),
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

// ---------------------------------------------------------------- records

/// A pose and speed (the ego's reference point: its rear axle).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct EgoView {
    pub x_m: f64,
    pub y_m: f64,
    /// Counter-clockwise from +x.
    pub heading_rad: f64,
    pub speed_mps: f64,
}

/// The VRU's reference point (a cyclist's rear wheel).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct VruView {
    pub x_m: f64,
    pub y_m: f64,
}

/// The input applied from this step to the next.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct InputView {
    pub accel_mps2: f64,
    pub steer_rad: f64,
}

/// One stakeholder's evaluation at one step.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct ScoreView {
    pub name: String,
    /// In [0, 1].
    pub score: f64,
    pub threshold: f64,
    /// Every reason term, in declaration order.
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub terms: Numbers,
    /// Every accumulator (timer), s.
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub accumulators: Numbers,
}

impl From<&StakeholderScore> for ScoreView {
    fn from(s: &StakeholderScore) -> ScoreView {
        ScoreView {
            name: s.name.clone(),
            score: s.score,
            threshold: s.threshold,
            terms: (&s.terms).into(),
            accumulators: (&s.accumulators).into(),
        }
    }
}

/// The tracker's solve at one step.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct SolverView {
    /// `solved`, `max_iterations`, … (`idle` at the last step).
    pub status: String,
    pub iterations: u32,
    /// The safe fallback (brake, hold the steering) was applied.
    pub fallback: bool,
}

/// The reference the tracker followed.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct ReferenceView {
    /// 0 = the initial plan, n = the plan of replan n.
    pub path: u32,
    pub progress_m: f64,
    pub lateral_error_m: f64,
    pub stop_at_m: f64,
    pub conflict_predicted: bool,
}

/// One control step: the state at its start, every stakeholder's score and terms, the
/// trigger's decision, and the input then applied.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct StepView {
    pub step: u64,
    pub t_s: f64,
    pub ego: EgoView,
    pub vru: VruView,
    pub input: InputView,
    /// The signals of the DSL vocabulary, with their units in the names' docs (docs/dsl.md).
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub signals: Numbers,
    pub stakeholders: Vec<ScoreView>,
    /// `aligned`, `replan`, or `held:<why>` (`held:disarmed`, `held:too_soon`,
    /// `held:max_replans`, `held:supervision_off`, `held:run_ended`).
    #[schema(example = "aligned")]
    pub decision: String,
    pub solver: SolverView,
    pub reference: ReferenceView,
}

impl From<&StepRecord> for StepView {
    fn from(r: &StepRecord) -> StepView {
        StepView {
            step: r.step,
            t_s: r.t_s,
            ego: EgoView {
                x_m: r.ego.x_m,
                y_m: r.ego.y_m,
                heading_rad: r.ego.heading_rad,
                speed_mps: r.ego.speed_mps,
            },
            vru: VruView {
                x_m: r.vru_x_m,
                y_m: r.vru_y_m,
            },
            input: InputView {
                accel_mps2: r.input.accel_mps2,
                steer_rad: r.input.steer_rad,
            },
            signals: (&r.signals).into(),
            stakeholders: r.stakeholders.iter().map(ScoreView::from).collect(),
            decision: decision_name(&r.decision).to_owned(),
            solver: SolverView {
                status: r.solver.status.clone(),
                iterations: r.solver.iterations,
                fallback: r.solver.fallback,
            },
            reference: ReferenceView {
                path: r.reference.path,
                progress_m: r.reference.progress_m,
                lateral_error_m: r.reference.lateral_error_m,
                stop_at_m: r.reference.stop_at_m,
                conflict_predicted: r.reference.conflict_predicted,
            },
        }
    }
}

/// Step records of a run.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct StepPage {
    pub run: u64,
    pub count: usize,
    pub steps: Vec<StepView>,
}

/// A value a reason term read, with its unit.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct InputValueView {
    pub name: String,
    pub value: f64,
    pub unit: String,
}

/// Another stakeholder below its threshold at the moment.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct BelowView {
    pub stakeholder: String,
    pub score: f64,
    pub threshold: f64,
}

/// What the planner was asked to change and what came of it.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct PlannerChangeView {
    /// `found`, `no_path` or `budget_exhausted`.
    pub status: String,
    /// The traffic-rule weight w4 before and after (`null` = infinite: the oncoming lane
    /// forbidden).
    pub traffic_rule_weight_before: Option<f64>,
    pub traffic_rule_weight_after: Option<f64>,
    /// The VRU's predicted occupancy was made an obstacle.
    pub vru_as_obstacle: bool,
    pub nodes_expanded: u64,
    /// The new path's cost terms, when one was found.
    #[schema(value_type = Option<std::collections::HashMap<String, f64>>)]
    pub cost: Option<Numbers>,
    /// The new path was adopted (else the old one is kept: the safe fallback).
    pub adopted: bool,
}

/// Who and why: the stakeholder and reason term responsible for a misalignment, the values
/// that drove it, and one plain-language sentence.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct ExplanationView {
    /// The stakeholder whose score fell below its threshold.
    #[schema(example = "driver")]
    pub stakeholder: String,
    pub stakeholder_title: String,
    /// The reason term responsible.
    #[schema(example = "efficiency")]
    pub term: String,
    pub term_title: String,
    pub score: f64,
    pub threshold: f64,
    pub term_value: f64,
    /// The signals, accumulators, lets and parameters the term read.
    pub inputs: Vec<InputValueView>,
    /// Since when the score had been falling, s (`null`: it dropped at once).
    pub falling_since_s: Option<f64>,
    /// The other stakeholders below their thresholds then.
    pub also_below: Vec<BelowView>,
    /// Every stakeholder's score then.
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub scores: Numbers,
    /// One plain-language sentence.
    pub sentence: String,
}

impl From<&Explanation> for ExplanationView {
    fn from(e: &Explanation) -> ExplanationView {
        ExplanationView {
            stakeholder: e.stakeholder.clone(),
            stakeholder_title: e.stakeholder_title.clone(),
            term: e.term.clone(),
            term_title: e.term_title.clone(),
            score: e.score,
            threshold: e.threshold,
            term_value: e.term_value,
            inputs: e
                .inputs
                .iter()
                .map(|i| InputValueView {
                    name: i.name.clone(),
                    value: i.value,
                    unit: i.unit.clone(),
                })
                .collect(),
            falling_since_s: e.falling_since_s,
            also_below: e
                .also_below
                .iter()
                .map(|b| BelowView {
                    stakeholder: b.stakeholder.clone(),
                    score: b.score,
                    threshold: b.threshold,
                })
                .collect(),
            scores: (&e.scores).into(),
            sentence: e.sentence.clone(),
        }
    }
}

/// Why the supervisor replanned: who, which reason, the numbers, and what changed.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct ReplanView {
    /// 1 for the run's first replan.
    pub index: u32,
    pub step: u64,
    pub t_s: f64,
    /// Who and why (its fields appear at the top level).
    #[serde(flatten)]
    pub reason: ExplanationView,
    pub planner: PlannerChangeView,
    /// The path followed before and after, sampled about every metre, `[x_m, y_m]`.
    pub old_path: Vec<[f64; 2]>,
    pub new_path: Vec<[f64; 2]>,
}

impl From<&ReplanRecord> for ReplanView {
    fn from(r: &ReplanRecord) -> ReplanView {
        ReplanView {
            index: r.index,
            step: r.step,
            t_s: r.t_s,
            reason: (&r.reason).into(),
            planner: PlannerChangeView {
                status: r.planner.status.clone(),
                traffic_rule_weight_before: r.planner.traffic_rule_weight_before,
                traffic_rule_weight_after: r.planner.traffic_rule_weight_after,
                vru_as_obstacle: r.planner.vru_as_obstacle,
                nodes_expanded: r.planner.nodes_expanded,
                cost: r.planner.cost.as_ref().map(Numbers::from),
                adopted: r.planner.adopted,
            },
            old_path: r.old_path.clone(),
            new_path: r.new_path.clone(),
        }
    }
}

/// A replan, briefly.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct ReplanBriefView {
    pub t_s: f64,
    pub stakeholder: String,
    pub term: String,
    pub score: f64,
    pub threshold: f64,
}

/// A run's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct SummaryView {
    pub scenario: String,
    /// `supervised` or `baseline`.
    pub mode: String,
    /// `goal`, `collision`, `time_limit` or `cancelled`.
    #[schema(example = "goal")]
    pub end: String,
    pub reached_goal: bool,
    /// Simulated time at which the goal was reached, s.
    pub time_to_goal_s: Option<f64>,
    pub collision: bool,
    /// Some body corner left the carriageway.
    pub off_road: bool,
    pub steps: u64,
    pub simulated_s: f64,
    pub replans: Vec<ReplanBriefView>,
    /// Each stakeholder's lowest score.
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub min_score: Numbers,
    /// Each stakeholder's score at the last step.
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub final_score: Numbers,
    /// How far the body went into the oncoming lane, m (0 = never).
    pub max_oncoming_intrusion_m: f64,
    pub min_distance_to_vru_m: f64,
    /// Steps whose tracker solve failed and used the fallback.
    pub mpc_fallbacks: u64,
}

impl From<&Summary> for SummaryView {
    fn from(s: &Summary) -> SummaryView {
        SummaryView {
            scenario: s.scenario.clone(),
            mode: s.mode.clone(),
            end: serde_json::to_value(s.end)
                .ok()
                .and_then(|v| v.as_str().map(str::to_owned))
                .unwrap_or_default(),
            reached_goal: s.reached_goal,
            time_to_goal_s: s.time_to_goal_s,
            collision: s.collision,
            off_road: s.off_road,
            steps: s.steps,
            simulated_s: s.simulated_s,
            replans: s
                .replans
                .iter()
                .map(|r| ReplanBriefView {
                    t_s: r.t_s,
                    stakeholder: r.stakeholder.clone(),
                    term: r.term.clone(),
                    score: r.score,
                    threshold: r.threshold,
                })
                .collect(),
            min_score: (&s.min_score).into(),
            final_score: (&s.final_score).into(),
            max_oncoming_intrusion_m: s.max_oncoming_intrusion_m,
            min_distance_to_vru_m: s.min_distance_to_vru_m,
            mpc_fallbacks: s.mpc_fallbacks,
        }
    }
}

/// The `end` event: how the run ended.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct EndView {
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

// ---------------------------------------------------------------- check

/// A stakeholder found in the files.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct StakeholderView {
    pub name: String,
    pub title: String,
    pub threshold: f64,
    /// The reason terms, in declaration order.
    pub terms: Vec<String>,
}

/// The outcome of a check: every diagnostic, and the stakeholders when it compiles.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CheckReport {
    /// No error (warnings allowed).
    pub ok: bool,
    pub errors: usize,
    pub warnings: usize,
    pub diagnostics: Vec<DiagnosticView>,
    /// Empty when there is an error.
    pub stakeholders: Vec<StakeholderView>,
}

pub fn stakeholder_views(program: &Program) -> Vec<StakeholderView> {
    program
        .stakeholders()
        .iter()
        .map(|s| StakeholderView {
            name: s.name.clone(),
            title: s.title.clone(),
            threshold: s.threshold,
            terms: s.terms.iter().map(|t| t.name.clone()).collect(),
        })
        .collect()
}

// ---------------------------------------------------------------- explain

/// One stakeholder at the explained step.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct StakeholderStateView {
    pub name: String,
    pub title: String,
    pub score: f64,
    pub threshold: f64,
    /// `score - threshold`: above (positive) or below (negative) the threshold.
    pub margin: f64,
    pub below: bool,
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub terms: Numbers,
    /// Timers, s.
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub accumulators: Numbers,
    /// If the signals stayed as they are: when the score would first drop below its
    /// threshold, s (`null`: not within the horizon, or already below).
    pub would_cross_at_s: Option<f64>,
}

/// Why no replan happened although the run went on: the stakeholder nearest its threshold.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct WhyNotView {
    pub nearest: String,
    pub margin: f64,
    pub would_cross_at_s: Option<f64>,
}

/// The explanation of a run at one time.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct ExplainView {
    pub run: u64,
    /// The time asked about, s.
    pub requested_t_s: f64,
    /// The recorded step nearest to it.
    pub step: u64,
    pub t_s: f64,
    /// The trigger's decision then (as in the step records).
    pub decision: String,
    pub stakeholders: Vec<StakeholderStateView>,
    /// Present when every score was at or above its threshold.
    pub why_not: Option<WhyNotView>,
    /// How far ahead crossings were projected, s.
    pub horizon_s: f64,
    /// One plain-language sentence.
    pub sentence: String,
    /// The replan made at this step, if one was.
    pub replan: Option<ReplanView>,
}

impl ExplainView {
    pub fn new(
        run: u64,
        requested_t_s: f64,
        e: &Explain,
        replan: Option<&ReplanRecord>,
    ) -> ExplainView {
        ExplainView {
            run,
            requested_t_s,
            step: e.step,
            t_s: e.t_s,
            decision: decision_name(&e.decision).to_owned(),
            stakeholders: e
                .stakeholders
                .iter()
                .map(|s| StakeholderStateView {
                    name: s.name.clone(),
                    title: s.title.clone(),
                    score: s.score,
                    threshold: s.threshold,
                    margin: s.margin,
                    below: s.below,
                    terms: (&s.terms).into(),
                    accumulators: (&s.accumulators).into(),
                    would_cross_at_s: s.would_cross_at_s,
                })
                .collect(),
            why_not: e.why_not.as_ref().map(|w| WhyNotView {
                nearest: w.nearest.clone(),
                margin: w.margin,
                would_cross_at_s: w.would_cross_at_s,
            }),
            horizon_s: e.horizon_s,
            sentence: e.sentence.clone(),
            replan: replan.map(ReplanView::from),
        }
    }
}

// ---------------------------------------------------------------- evaluate

/// The ego at one instant (reference point: the rear axle).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct EgoSampleWire {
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

/// The VRU at one instant (reference point: a cyclist's rear wheel).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct VruSampleWire {
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
    pub speed_mps: f64,
}

/// One instant of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryPointWire {
    /// Time since the start, s; strictly increasing.
    pub t_s: f64,
    pub ego: EgoSampleWire,
    pub vru: VruSampleWire,
}

impl From<&TrajectoryPointWire> for TrajectoryPoint {
    fn from(p: &TrajectoryPointWire) -> TrajectoryPoint {
        TrajectoryPoint {
            t_s: p.t_s,
            ego: EgoSample {
                x_m: p.ego.x_m,
                y_m: p.ego.y_m,
                heading_rad: p.ego.heading_rad,
                speed_mps: p.ego.speed_mps,
                accel_mps2: p.ego.accel_mps2,
                steer_rad: p.ego.steer_rad,
            },
            vru: VruSample {
                x_m: p.vru.x_m,
                y_m: p.vru.y_m,
                heading_rad: p.vru.heading_rad,
                speed_mps: p.vru.speed_mps,
            },
        }
    }
}

/// Score a trajectory from any planner.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct EvaluateRequest {
    /// The scenario (TOML) for the road, the ego's body, the goal and the replan policy.
    /// Default: the paper's experiment.
    pub scenario: Option<String>,
    /// Stakeholder files. Default: the paper's three.
    #[serde(default)]
    pub stakeholders: Vec<SourceFile>,
    /// The states over time (at most 100 000 points).
    pub trajectory: Vec<TrajectoryPointWire>,
}

/// One evaluated instant.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct EvaluatedStepView {
    pub step: u64,
    pub t_s: f64,
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub signals: Numbers,
    pub stakeholders: Vec<ScoreView>,
    /// What the supervisor would decide (as in the step records).
    pub decision: String,
}

/// Where a replan would have been triggered, and why.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct WouldReplanView {
    pub step: u64,
    pub t_s: f64,
    /// Who and why (its fields appear at the top level).
    #[serde(flatten)]
    pub reason: ExplanationView,
}

impl From<&WouldReplan> for WouldReplanView {
    fn from(r: &WouldReplan) -> WouldReplanView {
        WouldReplanView {
            step: r.step,
            t_s: r.t_s,
            reason: (&r.explanation).into(),
        }
    }
}

/// Every instant's scores and where a replan would trigger.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct EvaluationView {
    pub steps: Vec<EvaluatedStepView>,
    pub replans: Vec<WouldReplanView>,
    /// Each stakeholder's lowest score.
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub min_score: Numbers,
    /// Plain-language remarks, e.g. that the paper's scenario or stakeholders were used.
    pub notes: Vec<String>,
}

impl EvaluationView {
    pub fn new(e: &Evaluated, notes: Vec<String>) -> EvaluationView {
        EvaluationView {
            steps: e
                .steps
                .iter()
                .map(|s| EvaluatedStepView {
                    step: s.step,
                    t_s: s.t_s,
                    signals: (&s.signals).into(),
                    stakeholders: s.stakeholders.iter().map(ScoreView::from).collect(),
                    decision: decision_name(&s.decision).to_owned(),
                })
                .collect(),
            replans: e.replans.iter().map(WouldReplanView::from).collect(),
            min_score: (&e.min_score).into(),
            notes,
        }
    }
}

// ---------------------------------------------------------------- health

/// Liveness and load.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Health {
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
