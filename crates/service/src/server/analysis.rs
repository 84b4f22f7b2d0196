//! Endpoints that run nothing on the closed loop: checking stakeholder files, explaining a
//! recorded step, scoring an external trajectory.

// `#[utoipa::path(params(T))]` expands to fully qualified paths to `T`.
#![allow(unused_qualifications)]

use axum::Json;
use axum::extract::{FromRequest, Request, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use utoipa::IntoParams;

use super::AppState;
use super::error::{ApiError, NO_STEPS_YET, Problem};
use super::extract::{ApiPath, ApiQuery, BodyKind, body_kind, form_parts, json_body};
use super::heavy::Turn;
use super::runs::json_sources;
use super::wire::{CheckForm, CheckRequest, EvaluateRequest};
use crate::limits::Limits;
use crate::store::{RunId, RunRow};
use reasonable_base::settings::{SettingError, Validator};
use reasonable_base::text::Source;
use reasonable_dsl::{SourceFiles, Vocabulary, compile};
use reasonable_episode::defaults;
use reasonable_episode::explain::explain_step;
use reasonable_episode::offline::{TrajectoryPoint, evaluate_trajectory};
use reasonable_episode::scenario::Scenario;
use reasonable_format::diagnostics::CheckReport;
use reasonable_format::explain::{EvaluationView, ExplainView};

/// Stakeholder files to check, however they were sent.
#[derive(Debug, Default)]
pub(super) struct CheckInput(SourceFiles);

impl FromRequest<AppState> for CheckInput {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, ApiError> {
        let limits = state.limits();
        let mut files = SourceFiles::default();
        match body_kind(req.headers(), &[BodyKind::Json, BodyKind::Multipart])? {
            BodyKind::Json => {
                let body: CheckRequest = json_body(req, state).await?;
                files.sources = json_sources(body.stakeholders, limits)?;
            }
            BodyKind::Multipart => {
                let parts = form_parts(req, state).await?;
                if parts.len() > limits.max_stakeholders {
                    limits.check_sources(&vec![Source::new("", ""); parts.len()])?;
                }
                for (i, part) in parts.into_iter().enumerate() {
                    if part.name != "stakeholders" {
                        let field: String = part.name.chars().take(64).collect();
                        return Err(ApiError::invalid("unknown form field").with_errors(vec![
                            SettingError::new(field, "unknown form field")
                                .with_allowed("stakeholders"),
                        ]));
                    }
                    let name = limits
                        .file_name(part.require_file_name()?, &format!("stakeholders[{i}]"))?;
                    files.add_bytes(&name, &part.bytes);
                }
            }
        }
        limits.check_sources(&files.sources)?;
        if files.is_empty() {
            return Err(
                ApiError::invalid("no stakeholder file was sent").with_errors(vec![
                    SettingError::new("stakeholders", "required: one or more stakeholder files"),
                ]),
            );
        }
        Ok(CheckInput(files))
    }
}

impl CheckInput {
    fn report(self, limits: &Limits) -> Result<CheckReport, ApiError> {
        let compiled = compile(&self.0.sources, &Vocabulary::standard());
        if let Some(program) = &compiled.program {
            limits.check_program(program)?;
        }
        let mut report = CheckReport::new(&self.0, &compiled);
        // Bounded as a problem document's are: a diagnostic may quote a megabyte-long line.
        report.diagnostics = std::mem::take(&mut report.diagnostics)
            .into_iter()
            .take(super::error::MAX_DIAGNOSTICS)
            .map(super::error::bounded)
            .collect();
        Ok(report)
    }
}

/// Check stakeholder files.
///
/// Compiles them as `reasonable check` does and reports every diagnostic (file, line,
/// column, message, hint, and the rendering with a caret); runs nothing. A file with errors
/// is a successful check with `ok: false`.
#[utoipa::path(
    post,
    path = "/v1/stakeholders/check",
    tag = "stakeholders",
    request_body(content(
        (CheckRequest = "application/json"),
        (CheckForm = "multipart/form-data"),
    )),
    responses(
        (status = 200, description = "The diagnostics, and the stakeholders found", body = CheckReport),
        (status = 400, description = "The body is not JSON or not a multipart form", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "The body is too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Neither JSON nor multipart", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "No file, an unknown field, or a limit exceeded", body = Problem, content_type = "application/problem+json"),
    )
)]
pub(super) async fn check_stakeholders(
    State(app): State<AppState>,
    input: CheckInput,
) -> Result<Json<CheckReport>, ApiError> {
    let limits = app.limits().clone();
    Ok(Json(app.compute(move || input.report(&limits)).await??))
}

/// The time of `GET /v1/runs/{id}/explain`.
#[derive(Debug, Clone, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct ExplainParams {
    /// Simulated time, s: the recorded step nearest to it is explained.
    pub t: f64,
    /// How far ahead to project "if nothing changed", s (default 30).
    #[param(minimum = 0.1, maximum = 3600.0)]
    pub horizon_s: Option<f64>,
}

/// Explain a run at a time: why it replanned, or why not.
///
/// Every stakeholder's state at the recorded step nearest to `t` (score, threshold, margin,
/// terms, timers) and, when no replan happened then, why not: the stakeholder nearest its
/// threshold, by how much, and when it would cross if nothing changed. Works for finished,
/// running and earlier (stored) runs alike.
#[utoipa::path(
    get,
    path = "/v1/runs/{id}/explain",
    tag = "explanations",
    params(("id" = u64, Path, description = "The run's id"), ExplainParams),
    responses(
        (status = 200, description = "The explanation", body = ExplainView),
        (status = 400, description = "`t` is missing or not a number", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such run", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The run has no step yet", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "The run's stakeholder files no longer compile with this build", body = Problem, content_type = "application/problem+json"),
    )
)]
pub(super) async fn explain_run(
    State(app): State<AppState>,
    ApiPath(id): ApiPath<RunId>,
    ApiQuery(params): ApiQuery<ExplainParams>,
) -> Result<Json<ExplainView>, ApiError> {
    let row = app.run_row(id).await?;
    let (t, horizon_s) = params.checked(&row, app.settings().explain_horizon_s)?;
    let program = app.program(id).await?;
    let (record, replans) = app
        .db(move |s| Ok((s.step_nearest(id, t)?, s.replans(id)?)))
        .await?;
    let record = record.ok_or_else(|| {
        ApiError::new(
            NO_STEPS_YET,
            format!("run {id} has no step yet: nothing to explain"),
        )
    })?;
    let dt_s = row.dt_s;
    let replan = replans.into_iter().find(|r| r.step == record.step);
    let (explained, replan) = app
        .compute(move || {
            let why = replan.as_ref().map(|r| &r.reason);
            let explained = explain_step(&program, &record, why, dt_s, horizon_s);
            (explained, replan)
        })
        .await?;
    Ok(Json(ExplainView::new(id, t, &explained, replan.as_ref())))
}

impl ExplainParams {
    /// `t` finite and the horizon in range; a run with a step. A `t` outside the recorded
    /// run is explained at the step nearest to it, its first or its last (the view says
    /// which: `requested_t_s` and `t_s`).
    fn checked(&self, row: &RunRow, default_horizon_s: f64) -> Result<(f64, f64), ApiError> {
        let horizon_s = self.horizon_s.unwrap_or(default_horizon_s);
        let mut v = Validator::new();
        v.check_range("horizon_s", horizon_s, 0.1, 3600.0);
        if let Err(errors) = v.finish() {
            return Err(ApiError::invalid("`horizon_s` is out of range").with_errors(errors));
        }
        if !self.t.is_finite() {
            return Err(ApiError::malformed(
                "`t` must be a finite number of seconds",
            ));
        }
        if row.steps == 0 {
            return Err(ApiError::new(
                NO_STEPS_YET,
                format!("run {} has no step yet: nothing to explain", row.id),
            ));
        }
        Ok((self.t, horizon_s))
    }
}

/// A trajectory to score, and the turn of heavy work it holds (taken before its body is
/// read: a request waiting for a turn holds nothing).
#[derive(Debug)]
pub(super) struct EvaluateInput(EvaluateRequest, Turn);

impl FromRequest<AppState> for EvaluateInput {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, ApiError> {
        body_kind(req.headers(), &[BodyKind::Json])?;
        let turn = match state.heavy().turn("an evaluation").await {
            Ok(turn) => turn,
            Err(busy) => {
                super::extract::discard_body(req, state).await;
                return Err(busy);
            }
        };
        Ok(EvaluateInput(json_body(req, state).await?, turn))
    }
}

impl EvaluateInput {
    fn evaluate(request: EvaluateRequest, limits: &Limits) -> Result<EvaluationView, ApiError> {
        let mut notes = Vec::new();
        let scenario_source = match request.scenario {
            Some(text) => {
                reasonable_dsl::check_source_size("scenario.toml", text.len())
                    .map_err(|d| ApiError::invalid_scenario(&[*d], &[]))?;
                Source::new("scenario.toml", text)
            }
            None => {
                notes.push(
                    "no scenario was sent: the paper's road, vehicle and goal are used".into(),
                );
                Source::new(defaults::SCENARIO_NAME, defaults::SCENARIO_TOML)
            }
        };
        let scenario = Scenario::parse(&scenario_source.name, &scenario_source.text)
            .map_err(|d| ApiError::invalid_scenario(&d, std::slice::from_ref(&scenario_source)))?;
        let sources: Vec<Source> = if request.stakeholders.is_empty() {
            notes.push(
                "no stakeholder file was sent: the paper's stakeholders are used \
                 (policymaker, cyclist, driver)"
                    .into(),
            );
            defaults::stakeholder_sources()
        } else {
            json_sources(request.stakeholders, limits)?
        };
        limits.check_sources(&sources)?;
        let compiled = compile(&sources, &Vocabulary::standard());
        let Some(program) = compiled.program else {
            return Err(ApiError::invalid_stakeholders(
                &compiled.diagnostics,
                &sources,
            ));
        };
        limits.check_program(&program)?;
        let points = request.trajectory.len() as u64;
        let evaluated = crate::limits::as_evaluated(&program, &scenario);
        limits.check_outputs(points, &evaluated, "the evaluation's outputs (points)")?;
        let agents = scenario.agents();
        let ids: Vec<&str> = agents.iter().map(|a| a.id.as_str()).collect();
        let points: Vec<TrajectoryPoint> = request
            .trajectory
            .iter()
            .enumerate()
            .map(|(i, p)| {
                p.to_point(&ids).map_err(|e| {
                    ApiError::invalid(format!(
                        "the trajectory is invalid: point {i} (t_s = {}) {e}",
                        p.t_s
                    ))
                })
            })
            .collect::<Result<_, _>>()?;
        let evaluated = evaluate_trajectory(&program, &scenario, &points).map_err(|message| {
            ApiError::invalid(format!("the trajectory is invalid: {message}"))
        })?;
        Ok(EvaluationView::new(&evaluated, notes))
    }
}

/// Score a trajectory from any planner.
///
/// Given stakeholder files and the ego's and every agent's states over time, every instant's
/// signals, scores and terms, and where (and why) the supervisor would trigger a replan,
/// with the same trigger policy as the closed loop. This is how to supervise your own
/// planner. Without a scenario or stakeholder files, the paper's are used (see `notes`).
#[utoipa::path(
    post,
    path = "/v1/evaluate",
    tag = "evaluation",
    request_body(content = EvaluateRequest, content_type = "application/json"),
    responses(
        (status = 200, description = "The evaluation", body = EvaluationView),
        (status = 400, description = "The body is not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "The body is too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "An invalid scenario, stakeholder file or trajectory (with diagnostics), or a limit exceeded", body = Problem, content_type = "application/problem+json"),
    )
)]
pub(super) async fn evaluate(
    State(app): State<AppState>,
    EvaluateInput(request, turn): EvaluateInput,
) -> Result<Response, ApiError> {
    let limits = app.limits().clone();
    // Encoded on the blocking pool too: the response of a long trajectory is large.
    let body = app
        .compute(move || {
            EvaluateInput::evaluate(request, &limits)
                .map(|view| serde_json::to_vec(&view).unwrap_or_default())
        })
        .await??;
    let response = ([(header::CONTENT_TYPE, "application/json")], body).into_response();
    Ok(super::heavy::hold(response, turn))
}
