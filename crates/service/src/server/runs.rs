//! `/v1/runs`: create, list, get, cancel; steps and replans.

// `#[utoipa::path(params(T))]` expands to fully qualified paths to `T`.
#![allow(unused_qualifications)]

use std::convert::Infallible;
use std::time::Duration;

use axum::Json;
use axum::body::{Body, Bytes};
use axum::extract::{FromRequest, Request, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use utoipa::{IntoParams, ToSchema};

use super::AppState;
use super::error::{ApiError, NOT_FOUND, Problem, RUN_ENDED};
use super::extract::{
    ApiPath, ApiQuery, BodyKind, FormPart, Representation, body_kind, form_parts, json_body,
    negotiate,
};
use super::wire::{
    CreateRunForm, CreateRunRequest, OverrideWire, PaceWire, PaceWord, RunCreated, RunPage,
    RunStatusWire, RunView, StepPage,
};
use crate::limits::Limits;
use crate::runtime::{CancelOutcome, Pace, RunSpec};
use crate::store::{RunId, RunQuery, RunRow, RunStatus, StepsPage, Store};
use reasonable_base::settings::SettingError;
use reasonable_base::text::{Diagnostic, Source};
use reasonable_dsl::{SourceFiles, Vocabulary, check_source_size, compile, source_from_bytes};
use reasonable_episode::defaults;
use reasonable_episode::overrides::{Override, apply_to_program};
use reasonable_episode::scenario::Scenario;
use reasonable_format::diagnostics::DiagnosticView;
use reasonable_format::records::{ReplanView, StepView};
use reasonable_format::table::steps_csv;
use reasonable_supervisor::Mode;

/// The largest id or event id a request may name (SQLite's integers are signed).
pub(super) const MAX_ID: u64 = i64::MAX as u64;

/// The name a scenario sent as JSON text goes by in diagnostics.
const JSON_SCENARIO_NAME: &str = "scenario.toml";

/// A run request, however it was sent, before it is checked.
#[derive(Debug, Default)]
pub(super) struct RunInput {
    pub scenario: Option<Source>,
    /// The stakeholder files (those refused as not text, with their diagnostics).
    pub stakeholders: SourceFiles,
    pub mode: Option<Mode>,
    pub pace: Option<Pace>,
    /// `KEY=VALUE` overrides as sent, in order (bounded by the limits before any is read).
    pub overrides: Vec<String>,
    /// Fields with bad values.
    pub errors: Vec<SettingError>,
}

/// A form's `pace`, exactly as the OpenAPI document's pattern has it: `max`, or a factor
/// 0.01 ..= 1000 in decimal digits (leading zeros allowed, no sign, exponent or spaces).
fn form_pace(text: &str) -> Result<Pace, SettingError> {
    let refuse = || {
        SettingError::new(
            "pace",
            format!(
                "`{}` is neither `max` nor a factor 0.01 ..= 1000 in decimal digits",
                text.chars().take(40).collect::<String>()
            ),
        )
        .with_allowed("`max`, or a real-time factor 0.01 ..= 1000 (`1`, `0.5`)")
    };
    if text == "max" {
        return Ok(Pace::Max);
    }
    let (int, frac) = match text.split_once('.') {
        Some((int, frac)) => (int, Some(frac)),
        None => (text, None),
    };
    let digits = |t: &str| t.bytes().all(|b| b.is_ascii_digit());
    if !digits(int) || frac.is_some_and(|f| f.is_empty() || !digits(f)) {
        return Err(refuse());
    }
    let int = int.trim_start_matches('0');
    let frac = frac.unwrap_or("");
    let in_range = match int.len() {
        0 => {
            let f = frac.as_bytes();
            matches!(f.first(), Some(b'1'..=b'9'))
                || (f.first() == Some(&b'0') && matches!(f.get(1), Some(b'1'..=b'9')))
        }
        1..=3 => true,
        4 => int == "1000" && frac.bytes().all(|b| b == b'0'),
        _ => false,
    };
    match text.parse::<f64>() {
        Ok(f) if in_range => Ok(Pace::RealTime(f)),
        // A number, but not a factor the server runs at (as a JSON number's error says).
        Ok(_) => Err(SettingError::new("pace", format!("{text} is out of range"))
            .with_allowed("0.01 ..= 1000")),
        Err(_) => Err(refuse()),
    }
}

/// Diagnostics name an override by its place in the request.
fn override_origin(i: usize) -> String {
    format!("overrides[{i}]")
}

/// The overrides stored with a run, to rebuild its scenario and program as they ran.
pub(super) fn stored_overrides(stored: &[(String, String)]) -> Vec<Override> {
    stored
        .iter()
        .enumerate()
        .map(|(i, (key, value))| Override::new(&override_origin(i), key, value))
        .collect()
}

impl FromRequest<AppState> for RunInput {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, ApiError> {
        let limits = state.limits();
        match body_kind(req.headers(), &[BodyKind::Json, BodyKind::Multipart])? {
            BodyKind::Json => {
                let body: CreateRunRequest = json_body(req, state).await?;
                RunInput::from_json(body, limits)
            }
            BodyKind::Multipart => RunInput::from_form(form_parts(req, state).await?, limits),
        }
    }
}

/// Stakeholder files sent as JSON, their names sanitised and bounded.
pub(super) fn json_sources(
    files: Vec<super::wire::SourceFile>,
    limits: &Limits,
) -> Result<Vec<Source>, ApiError> {
    if files.len() > limits.max_stakeholders {
        limits.check_sources(&vec![Source::new("", ""); files.len()])?;
    }
    files
        .into_iter()
        .enumerate()
        .map(|(i, f)| {
            let name = limits.file_name(&f.name, &format!("stakeholders[{i}]"))?;
            Ok(Source::new(name, f.text))
        })
        .collect()
}

impl RunInput {
    fn from_json(body: CreateRunRequest, limits: &Limits) -> Result<RunInput, ApiError> {
        if body.overrides.len() > limits.max_overrides {
            limits.check_overrides(body.overrides.iter().map(|_| ""))?;
        }
        let overrides = body
            .overrides
            .into_iter()
            .map(|o| match o {
                OverrideWire::Text(text) => text,
                OverrideWire::Pair { key, value } => format!("{key}={}", value.text()),
            })
            .collect();
        // The same bound as a file part's (a scenario sent as JSON text is a file too).
        check_source_size(JSON_SCENARIO_NAME, body.scenario.len())
            .map_err(|d| ApiError::invalid_scenario(&[*d], &[]))?;
        let mut input = RunInput {
            overrides,
            scenario: Some(Source::new(JSON_SCENARIO_NAME, body.scenario)),
            stakeholders: SourceFiles {
                sources: json_sources(body.stakeholders, limits)?,
                ..SourceFiles::default()
            },
            mode: body.mode.map(Mode::from),
            ..RunInput::default()
        };
        match body.pace {
            None => {}
            Some(PaceWire::Factor(f)) => match Pace::real_time(f) {
                Ok(p) => input.pace = Some(p),
                Err(e) => input.errors.push(e),
            },
            Some(PaceWire::Word(PaceWord::Max)) => input.pace = Some(Pace::Max),
        }
        Ok(input)
    }

    fn from_form(parts: Vec<FormPart>, limits: &Limits) -> Result<RunInput, ApiError> {
        let mut input = RunInput::default();
        let files = parts.iter().filter(|p| p.name == "stakeholders").count();
        if files > limits.max_stakeholders {
            limits.check_sources(&vec![Source::new("", ""); files])?;
        }
        let overrides = parts.iter().filter(|p| p.name == "overrides").count();
        if overrides > limits.max_overrides {
            limits.check_overrides((0..overrides).map(|_| ""))?;
        }
        for (i, part) in parts.iter().enumerate() {
            match part.name.as_str() {
                "scenario" => {
                    if input.scenario.is_some() {
                        input
                            .errors
                            .push(SettingError::new("scenario", "sent more than once"));
                        continue;
                    }
                    let name = limits
                        .file_name(part.file_name.as_deref().unwrap_or(""), JSON_SCENARIO_NAME)?;
                    match source_from_bytes(&name, &part.bytes) {
                        Ok(s) => input.scenario = Some(s),
                        Err(rejected) => {
                            return Err(ApiError::invalid_scenario(
                                &[rejected.diagnostic],
                                &[rejected.lossy],
                            ));
                        }
                    }
                }
                "stakeholders" => {
                    let name = limits
                        .file_name(part.require_file_name()?, &format!("stakeholders[{i}]"))?;
                    input.stakeholders.add_bytes(&name, &part.bytes);
                }
                "mode" => match part.text()? {
                    text if Mode::parse(text).is_some() => input.mode = Mode::parse(text),
                    other => input.errors.push(
                        SettingError::new("mode", format!("`{other}` is not a mode"))
                            .with_allowed("supervised, baseline"),
                    ),
                },
                "pace" => match form_pace(std::str::from_utf8(&part.bytes).unwrap_or("")) {
                    Ok(p) => input.pace = Some(p),
                    Err(e) => input.errors.push(e),
                },
                // Counted above; each one's length is checked with the others' in `into_spec`.
                "overrides" => input.overrides.push(part.text()?.to_owned()),
                other => input.errors.push(
                    SettingError::new(
                        other.chars().take(64).collect::<String>(),
                        "unknown form field",
                    )
                    .with_allowed("scenario, stakeholders, mode, pace, overrides"),
                ),
            }
        }
        Ok(input)
    }

    /// Parses the scenario and compiles the stakeholders (the paper's when none were sent):
    /// every problem becomes a 4xx with its diagnostics. Returns the spec and the warnings.
    pub(super) fn into_spec(
        self,
        limits: &Limits,
    ) -> Result<(RunSpec, Vec<DiagnosticView>), ApiError> {
        if !self.errors.is_empty() {
            return Err(
                ApiError::invalid("some fields have invalid values").with_errors(self.errors)
            );
        }
        let Some(scenario_source) = self.scenario else {
            return Err(
                ApiError::invalid("the scenario is missing").with_errors(vec![SettingError::new(
                    "scenario",
                    "required: the scenario file (TOML)",
                )]),
            );
        };
        let scenario = Scenario::parse(&scenario_source.name, &scenario_source.text)
            .map_err(|d| ApiError::invalid_scenario(&d, std::slice::from_ref(&scenario_source)))?;
        limits.check_overrides(self.overrides.iter().map(String::as_str))?;
        let default_stakeholders = self.stakeholders.is_empty();
        let mut files = self.stakeholders;
        if default_stakeholders {
            files.sources = defaults::stakeholder_sources();
        }
        limits.check_sources(&files.sources)?;
        let compiled = compile(&files.sources, &Vocabulary::standard());
        let all_sources = files.all_sources();
        let diagnostics: Vec<Diagnostic> = files.diagnostics(&compiled).cloned().collect();
        let program = match compiled.program {
            Some(p) if files.is_ok(&compiled) => p,
            _ => return Err(ApiError::invalid_stakeholders(&diagnostics, &all_sources)),
        };
        let (scenario, program, overrides) =
            with_overrides(&scenario_source, scenario, program, &self.overrides)?;
        limits.check_program(&program)?;
        let warnings = diagnostics
            .iter()
            .map(|d| DiagnosticView::rendered(d, &all_sources))
            .collect();
        let sources = files.sources;
        let mode = self.mode.unwrap_or(if scenario.supervision.enabled {
            Mode::Supervised
        } else {
            Mode::Baseline
        });
        let spec = RunSpec {
            scenario,
            scenario_file: scenario_source.name,
            scenario_text: scenario_source.text,
            stakeholder_sources: sources,
            default_stakeholders,
            program,
            mode,
            pace: self.pace.unwrap_or(Pace::Max),
            overrides,
        };
        Ok((spec, warnings))
    }
}

/// A scenario and program with overrides applied, and the overrides as (key, value).
type Applied = (Scenario, reasonable_dsl::Program, Vec<(String, String)>);

/// The scenario and the program with the overrides applied, as `reasonable run --set` does:
/// every problem of every override at once (422 `invalid-overrides`), each located in its
/// override. Returns the overrides as (key, value) to record.
fn with_overrides(
    file: &Source,
    scenario: Scenario,
    program: reasonable_dsl::Program,
    texts: &[String],
) -> Result<Applied, ApiError> {
    if texts.is_empty() {
        return Ok((scenario, program, Vec::new()));
    }
    let mut errors: Vec<Diagnostic> = Vec::new();
    let mut sources = Vec::with_capacity(texts.len());
    let mut overrides = Vec::with_capacity(texts.len());
    for (i, text) in texts.iter().enumerate() {
        let origin = override_origin(i);
        sources.push(Source::new(origin.clone(), text.clone()));
        match Override::parse(&origin, text) {
            Ok(o) => overrides.push(o),
            Err(d) => errors.push(*d),
        }
    }
    let scenario = Scenario::parse_with_overrides(&file.name, &file.text, &overrides)
        .map_err(|d| errors.extend(d))
        .ok();
    let program = apply_to_program(&program, &overrides)
        .map_err(|d| errors.extend(d))
        .ok();
    match (scenario, program) {
        (Some(s), Some(p)) if errors.is_empty() => {
            let recorded = overrides.into_iter().map(|o| (o.key, o.value)).collect();
            Ok((s, p, recorded))
        }
        _ => {
            // In the order of the request (a stable sort keeps each override's own order).
            errors.sort_by_key(|d| {
                d.file
                    .strip_prefix("overrides[")
                    .and_then(|r| r.trim_end_matches(']').parse::<usize>().ok())
                    .unwrap_or(usize::MAX)
            });
            Err(ApiError::invalid_overrides(&errors, &sources))
        }
    }
}

/// Start a run.
///
/// The scenario plus stakeholder files, as JSON or as a multipart form
/// (`curl -F scenario=@scenario.toml -F stakeholders=@driver.reasons`). Without stakeholder
/// files the paper's three are used (`stakeholder_files: embedded`, and a note). The run
/// executes in the background; follow it with `GET /v1/runs/{id}/events`.
#[utoipa::path(
    post,
    path = "/v1/runs",
    tag = "runs",
    request_body(content(
        (CreateRunRequest = "application/json"),
        (CreateRunForm = "multipart/form-data"),
    )),
    responses(
        (status = 201, description = "The run was started", body = RunCreated,
            headers(("Location" = String, description = "The run's URL"))),
        (status = 400, description = "The body is not JSON or not a multipart form", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "The body is too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Neither JSON nor multipart", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "A field, the scenario or a stakeholder file is invalid (with diagnostics), or a limit is exceeded (`limit-exceeded`)", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "At capacity or shutting down; see Retry-After", body = Problem, content_type = "application/problem+json",
            headers(("Retry-After" = u64, description = "Seconds until a slot should be free"))),
        (status = 507, description = "The database cannot grow (`--max-db-bytes` or a full disk)", body = Problem, content_type = "application/problem+json"),
    )
)]
pub(super) async fn create_run(
    State(app): State<AppState>,
    input: RunInput,
) -> Result<Response, ApiError> {
    let limits = app.limits().clone();
    let (spec, warnings) = app.compute(move || input.into_spec(&limits)).await??;
    let id = app.runtime().start(spec).await?;
    let row = app
        .db(move |s| s.run(id))
        .await?
        .ok_or_else(|| ApiError::run_not_found(id))?;
    let body = RunCreated {
        run: RunView::from(&row),
        warnings,
    };
    let location = body.run.links.self_.clone();
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        Json(body),
    )
        .into_response())
}

/// Paging of `GET /v1/runs`.
#[derive(Debug, Clone, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct ListParams {
    /// Runs per page, 1 ..= 100 (default 20).
    #[param(minimum = 1, maximum = 100)]
    pub limit: Option<u32>,
    /// Only runs older than this id: the cursor from the previous page's `next`.
    #[param(minimum = 0, maximum = 9_223_372_036_854_775_807_i64)]
    pub before: Option<u64>,
    /// Only runs with this status.
    #[param(value_type = Option<RunStatusWire>)]
    pub status: Option<String>,
}

/// List runs, newest first.
#[utoipa::path(
    get,
    path = "/v1/runs",
    tag = "runs",
    params(ListParams),
    responses(
        (status = 200, description = "A page of runs", body = RunPage),
        (status = 400, description = "A bad parameter", body = Problem, content_type = "application/problem+json"),
    )
)]
pub(super) async fn list_runs(
    State(app): State<AppState>,
    ApiQuery(params): ApiQuery<ListParams>,
) -> Result<Json<RunPage>, ApiError> {
    let query = params.query(app.settings().max_page)?;
    let rows = app.db(move |s| s.runs(query)).await?;
    Ok(Json(RunPage::new(&rows, query)))
}

impl ListParams {
    fn query(&self, max_page: u32) -> Result<RunQuery, ApiError> {
        let limit = self.limit.unwrap_or(20);
        if limit == 0 || limit > max_page {
            return Err(ApiError::malformed(format!(
                "`limit` must be 1 ..= {max_page}"
            )));
        }
        let status = match self.status.as_deref() {
            None => None,
            Some(s) => Some(RunStatus::parse(s).ok_or_else(|| {
                ApiError::malformed(format!(
                    "`status` must be one of queued, running, finished, cancelled, \
                     interrupted, failed, not `{s}`"
                ))
            })?),
        };
        if self.before.is_some_and(|b| b > MAX_ID) {
            return Err(ApiError::malformed(format!(
                "`before` must be 0 ..= {MAX_ID}"
            )));
        }
        Ok(RunQuery {
            before: self.before,
            limit,
            status,
        })
    }
}

impl RunPage {
    /// The page, and the link to the next one when this one is full.
    fn new(rows: &[RunRow], query: RunQuery) -> RunPage {
        let next = (rows.len() == query.limit as usize).then(|| {
            let last = rows.last().map_or(0, |r| r.id);
            let status = query
                .status
                .map(|s| format!("&status={}", s.as_str()))
                .unwrap_or_default();
            format!("/v1/runs?limit={}&before={last}{status}", query.limit)
        });
        RunPage {
            runs: rows.iter().map(RunView::from).collect(),
            next,
        }
    }
}

/// A run: status, progress and, once ended, its summary.
#[utoipa::path(
    get,
    path = "/v1/runs/{id}",
    tag = "runs",
    params(("id" = u64, Path, description = "The run's id")),
    responses(
        (status = 200, description = "The run", body = RunView),
        (status = 404, description = "No such run", body = Problem, content_type = "application/problem+json"),
    )
)]
pub(super) async fn get_run(
    State(app): State<AppState>,
    ApiPath(id): ApiPath<RunId>,
) -> Result<Json<RunView>, ApiError> {
    Ok(Json(RunView::from(&app.run_row(id).await?)))
}

/// Cancel a run.
///
/// Stops it between two steps and waits until its log is closed (an `end` event with status
/// `cancelled`). What was recorded stays: steps, replans, events and the summary so far.
#[utoipa::path(
    post,
    path = "/v1/runs/{id}/cancel",
    tag = "runs",
    params(("id" = u64, Path, description = "The run's id")),
    responses(
        (status = 200, description = "The run, cancelled (or `running` if it has not confirmed yet: it stops at its next step)", body = RunView),
        (status = 404, description = "No such run", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The run has already ended", body = Problem, content_type = "application/problem+json"),
    )
)]
pub(super) async fn cancel_run(
    State(app): State<AppState>,
    ApiPath(id): ApiPath<RunId>,
) -> Result<Json<RunView>, ApiError> {
    let wait = Duration::from_millis(app.settings().cancel_wait_ms);
    if app.runtime().cancel(id, wait).await == CancelOutcome::NotRunning {
        let row = app.run_row(id).await?;
        return Err(ApiError::new(
            RUN_ENDED,
            format!("run {id} has already ended ({})", row.status.as_str()),
        ));
    }
    Ok(Json(RunView::from(&app.run_row(id).await?)))
}

/// Delete a run.
///
/// Its description, submitted files and log are deleted (a running run is cancelled
/// first); its id is never used again, and every URL of the run answers 404 after.
#[utoipa::path(
    delete,
    path = "/v1/runs/{id}",
    tag = "runs",
    params(("id" = u64, Path, description = "The run's id")),
    responses(
        (status = 204, description = "The run's data was deleted"),
        (status = 404, description = "No such run", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The run is running and did not stop in time; retry", body = Problem, content_type = "application/problem+json"),
        (status = 507, description = "The disk is too full even to delete", body = Problem, content_type = "application/problem+json"),
    )
)]
pub(super) async fn delete_run(
    State(app): State<AppState>,
    ApiPath(id): ApiPath<RunId>,
) -> Result<StatusCode, ApiError> {
    let wait = Duration::from_millis(app.settings().cancel_wait_ms);
    app.runtime().cancel(id, wait).await;
    match app.db(move |s| s.delete_run(id)).await? {
        None => Err(ApiError::run_not_found(id)),
        Some(false) => Err(ApiError::new(
            RUN_ENDED,
            format!("run {id} is still running (its cancel is pending): retry the delete"),
        )),
        Some(true) => {
            tracing::info!(run = id, "deleted the run");
            app.runtime().reclaim();
            Ok(StatusCode::NO_CONTENT)
        }
    }
}

/// The time range and representation of `GET /v1/runs/{id}/steps`.
#[derive(Debug, Clone, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct StepsParams {
    /// Only steps at or after this simulated time, s.
    pub from_s: Option<f64>,
    /// Only steps at or before this simulated time, s.
    pub to_s: Option<f64>,
    /// `json` or `csv`, whatever `Accept` says: for a link, which cannot send a header.
    #[param(inline)]
    pub format: Option<StepsFormat>,
}

/// A representation of the steps named in the query.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub(super) enum StepsFormat {
    Json,
    Csv,
}

impl StepsParams {
    /// `format` when given, else what `Accept` prefers (JSON first).
    fn representation(&self, headers: &HeaderMap) -> Result<Representation, ApiError> {
        match self.format {
            Some(StepsFormat::Json) => Ok(Representation::Json),
            Some(StepsFormat::Csv) => Ok(Representation::Csv),
            None => negotiate(headers, &[Representation::Json, Representation::Csv]),
        }
    }
}

/// A run's step records.
///
/// JSON, or with `Accept: text/csv` (or `?format=csv`, for a link) the CSV that
/// `reasonable run` writes (`steps.csv`: one row per step, one column per scalar).
#[utoipa::path(
    get,
    path = "/v1/runs/{id}/steps",
    tag = "runs",
    params(("id" = u64, Path, description = "The run's id"), StepsParams),
    responses(
        (status = 200, description = "The steps recorded (so far)", content(
            (StepPage = "application/json"),
            (String = "text/csv"),
        )),
        (status = 400, description = "A time that is not a number", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such run", body = Problem, content_type = "application/problem+json"),
        (status = 406, description = "Neither JSON nor CSV is acceptable (and no `format`)", body = Problem, content_type = "application/problem+json"),
    )
)]
pub(super) async fn run_steps(
    State(app): State<AppState>,
    ApiPath(id): ApiPath<RunId>,
    ApiQuery(range): ApiQuery<StepsParams>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let representation = range.representation(&headers)?;
    let (from_s, to_s) = (
        range.from_s.unwrap_or(f64::NEG_INFINITY),
        range.to_s.unwrap_or(f64::INFINITY),
    );
    if from_s.is_nan() || to_s.is_nan() {
        return Err(ApiError::malformed("`from_s` and `to_s` must be numbers"));
    }
    // A reversed range holds no step: an empty page (the query does the same).
    let row = app.run_row(id).await?;
    // Half a microsecond of slack: recorded times are sums of `dt` and not exact decimals.
    let range = if from_s > to_s {
        (f64::INFINITY, f64::NEG_INFINITY)
    } else {
        (from_s - 5e-7, to_s + 5e-7)
    };
    // The steps recorded up to now: the count and the rows agree even while the run goes on.
    let max_seq = row.last_seq;
    let count = app.db(move |s| s.count_steps(id, range, max_seq)).await?;
    let content_type = match representation {
        Representation::Csv => "text/csv; charset=utf-8",
        Representation::Json => "application/json",
    };
    // Rows stream from the store a page at a time: the run is never whole in memory, and a
    // client that reads slowly (or never) holds a task, not a thread (the store is read a
    // page at a time on the blocking pool), and a few chunks of bounded size.
    let (tx, rx) = mpsc::channel::<Result<Bytes, Infallible>>(2);
    let stream = StepStream {
        id,
        range,
        max_seq,
        count,
        representation,
    };
    tokio::spawn(stream.send(app, tx));
    Ok((
        [(header::CONTENT_TYPE, content_type)],
        Body::from_stream(ReceiverStream::new(rx)),
    )
        .into_response())
}

/// A page of a steps response: rows of the store read at once (at most this many, and
/// about [`STEPS_PAGE_BYTES`] of stored data), encoded in chunks of about
/// [`STEPS_CHUNK_BYTES`].
const STEPS_PAGE: u32 = 256;
const STEPS_PAGE_BYTES: usize = 64 << 10;
const STEPS_CHUNK_BYTES: usize = 32 << 10;

/// A steps response, written page by page to a channel.
struct StepStream {
    id: RunId,
    range: (f64, f64),
    max_seq: u64,
    count: u64,
    representation: Representation,
}

/// One page, encoded: its chunks and the cursor of the next (`None`: the last page).
type EncodedPage = (Vec<Bytes>, Option<u64>);

impl StepStream {
    /// Stops quietly when the client is gone; a store error ends the body early (the
    /// client sees a truncated response, never a wrong one).
    async fn send(self, app: AppState, tx: mpsc::Sender<Result<Bytes, Infallible>>) {
        let json = self.representation == Representation::Json;
        if json {
            let head = format!("{{\"run\":{},\"count\":{},\"steps\":[", self.id, self.count);
            if tx.send(Ok(Bytes::from(head))).await.is_err() {
                return;
            }
        }
        let mut after = Some(0);
        let mut first = true;
        while let Some(after_seq) = after {
            let (id, range, max_seq, representation) =
                (self.id, self.range, self.max_seq, self.representation);
            let page = app
                .bulk_db(move |s| {
                    encode_page(s, id, range, (after_seq, max_seq), representation, first)
                })
                .await;
            let (chunks, next) = match page {
                Ok(page) => page,
                Err(e) => {
                    tracing::warn!(run = id, error = %e.detail, "the steps response was cut short: store read failed");
                    return;
                }
            };
            for chunk in chunks {
                if tx.send(Ok(chunk)).await.is_err() {
                    return;
                }
            }
            first = false;
            after = next;
        }
        if json {
            let _ = tx.send(Ok(Bytes::from_static(b"]}"))).await;
        }
    }
}

/// Reads one page of steps after `seqs.0` (up to `seqs.1`) and encodes it: JSON rows
/// (comma-separated, a comma first unless `first`), or CSV rows (the header on the first
/// page only).
fn encode_page(
    store: &Store,
    id: RunId,
    range: (f64, f64),
    seqs: (u64, u64),
    representation: Representation,
    first: bool,
) -> Result<EncodedPage, crate::store::StoreError> {
    let page = store.steps_page(
        id,
        range,
        StepsPage {
            after_seq: seqs.0,
            max_seq: seqs.1,
            limit: STEPS_PAGE,
            max_bytes: STEPS_PAGE_BYTES,
        },
    )?;
    let Some(&(last, _)) = page.last() else {
        return Ok((Vec::new(), None));
    };
    let mut chunks = Vec::new();
    let mut chunk = Vec::new();
    match representation {
        Representation::Json => {
            for (i, (_, record)) in page.iter().enumerate() {
                if !(first && i == 0) {
                    chunk.push(b',');
                }
                // Serialising the public view cannot fail (string keys only).
                let _ = serde_json::to_writer(&mut chunk, &StepView::from(record));
                if chunk.len() >= STEPS_CHUNK_BYTES {
                    chunks.push(Bytes::from(std::mem::take(&mut chunk)));
                }
            }
        }
        Representation::Csv => {
            let records: Vec<_> = page.into_iter().map(|(_, r)| r).collect();
            let csv = steps_csv(&records);
            // Every page repeats the header (the run's columns); keep the first.
            let body = if first {
                csv.as_str()
            } else {
                csv.split_once('\n').map_or("", |(_, rows)| rows)
            };
            for line in body.split_inclusive('\n') {
                chunk.extend_from_slice(line.as_bytes());
                if chunk.len() >= STEPS_CHUNK_BYTES {
                    chunks.push(Bytes::from(std::mem::take(&mut chunk)));
                }
            }
        }
    }
    if !chunk.is_empty() {
        chunks.push(Bytes::from(chunk));
    }
    Ok((chunks, Some(last)))
}

/// Why a run replanned, every time it did.
#[utoipa::path(
    get,
    path = "/v1/runs/{id}/replans",
    tag = "explanations",
    params(("id" = u64, Path, description = "The run's id")),
    responses(
        (status = 200, description = "The replans so far, in order", body = Vec<ReplanView>),
        (status = 404, description = "No such run", body = Problem, content_type = "application/problem+json"),
    )
)]
pub(super) async fn run_replans(
    State(app): State<AppState>,
    ApiPath(id): ApiPath<RunId>,
) -> Result<Json<Vec<ReplanView>>, ApiError> {
    app.run_row(id).await?;
    let replans = app.db(move |s| s.replans(id)).await?;
    Ok(Json(replans.iter().map(ReplanView::from).collect()))
}

/// Why a run replanned the `n`-th time.
///
/// The stakeholder and reason term, the score against the threshold, the signal and
/// accumulator values, since when the score had been falling, the other stakeholders' scores,
/// what the planner changed, and one plain-language sentence.
#[utoipa::path(
    get,
    path = "/v1/runs/{id}/replans/{n}",
    tag = "explanations",
    params(
        ("id" = u64, Path, description = "The run's id"),
        ("n" = u32, Path, description = "1 for the first replan"),
    ),
    responses(
        (status = 200, description = "The replan's explanation", body = ReplanView),
        (status = 404, description = "No such run or replan", body = Problem, content_type = "application/problem+json"),
    )
)]
pub(super) async fn run_replan(
    State(app): State<AppState>,
    ApiPath((id, n)): ApiPath<(RunId, u32)>,
) -> Result<Json<ReplanView>, ApiError> {
    let row = app.run_row(id).await?;
    let replan = app.db(move |s| s.replan(id, n)).await?.ok_or_else(|| {
        ApiError::new(
            NOT_FOUND,
            format!(
                "run {id} has {} replan(s); there is no replan {n}",
                row.replans
            ),
        )
    })?;
    Ok(Json(ReplanView::from(&replan)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_forms_pace_is_max_or_a_decimal_factor_in_range() {
        for (text, pace) in [
            ("max", Some(Pace::Max)),
            ("1", Some(Pace::RealTime(1.0))),
            ("0.5", Some(Pace::RealTime(0.5))),
            (".01", Some(Pace::RealTime(0.01))),
            ("0.01", Some(Pace::RealTime(0.01))),
            ("007", Some(Pace::RealTime(7.0))),
            ("999.999", Some(Pace::RealTime(999.999))),
            ("1000.000", Some(Pace::RealTime(1000.0))),
            ("0", None),
            ("0.009", None),
            ("0.00999999999999999999999", None),
            ("1000.0000000000000000001", None),
            ("1000.5", None),
            ("1e1", None),
            ("+5", None),
            (" 5", None),
            ("5.", None),
            ("MAX", None),
            ("inf", None),
            ("", None),
        ] {
            assert_eq!(form_pace(text).ok(), pace, "{text:?}");
        }
    }
}
