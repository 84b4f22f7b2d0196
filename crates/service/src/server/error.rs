//! The API's one error type and its mapping to HTTP: every failure is an
//! `application/problem+json` document (RFC 9457) with a `type` from [`PROBLEMS`], and, where
//! they apply, the DSL or scenario diagnostics (file, line, column, message, hint) or the
//! invalid settings.

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

use crate::limits::LimitExceeded;
use crate::runtime::StartError;
use crate::store::{RunId, StoreError};
use reasonable_base::settings::SettingError;
use reasonable_base::text::{Diagnostic, Source};

use reasonable_format::diagnostics::{DiagnosticView, SettingErrorView};

/// The media type of every error body.
pub(super) const PROBLEM_JSON: &str = "application/problem+json";

/// One kind of problem. Its `type` URI is `/docs#problem-<slug>`: relative to the server, so
/// it resolves to the problem's entry on the API reference page.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProblemType {
    pub slug: &'static str,
    pub status: StatusCode,
    pub title: &'static str,
    /// When it happens and what to do, for the reference page.
    pub description: &'static str,
}

macro_rules! problems {
    ($($name:ident = ($slug:literal, $status:ident, $title:literal, $description:literal);)*) => {
        $(pub(super) const $name: ProblemType = ProblemType {
            slug: $slug,
            status: StatusCode::$status,
            title: $title,
            description: $description,
        };)*
        /// Every problem type the API returns, for the reference page.
        pub const PROBLEMS: &[ProblemType] = &[$($name),*];
    };
}

problems! {
    MALFORMED_REQUEST = ("malformed-request", BAD_REQUEST, "The request cannot be read",
        "The body is not valid JSON (the detail gives its line and column), a multipart form \
         cannot be parsed, a query parameter or header has the wrong form, or a required part \
         is missing. Fix the request; retrying it unchanged fails again.");
    NOT_FOUND = ("not-found", NOT_FOUND, "No such resource",
        "No run has this id, the run has no replan of this number, or the path is not part \
         of the API.");
    METHOD_NOT_ALLOWED = ("method-not-allowed", METHOD_NOT_ALLOWED, "Method not allowed",
        "The path exists but not with this method; the `Allow` header lists the methods it \
         accepts.");
    NOT_ACCEPTABLE = ("not-acceptable", NOT_ACCEPTABLE, "No acceptable representation",
        "The `Accept` header names no media type this resource can produce (JSON, and CSV \
         for steps).");
    RUN_ENDED = ("run-ended", CONFLICT, "The run has already ended",
        "A cancel of a run that is no longer running (there is nothing to stop; its records \
         are kept), or a delete of a run whose cancel has not been confirmed yet (retry).");
    NO_STEPS_YET = ("no-steps-yet", CONFLICT, "The run has no step yet",
        "A figure of a run that has recorded no step yet (it has only just started): there \
         is nothing to draw. Retry in a moment; a run still going is drawn as far as it got.");
    PAYLOAD_TOO_LARGE = ("payload-too-large", PAYLOAD_TOO_LARGE, "The body is too large",
        "The request body exceeds the server's limit (`--max-body-bytes`); the detail gives \
         the limit. Stakeholder and scenario files are each limited to 1 MiB as well.");
    UNSUPPORTED_MEDIA_TYPE = ("unsupported-media-type", UNSUPPORTED_MEDIA_TYPE,
        "Unsupported content type",
        "The `Content-Type` is not one this endpoint reads: `application/json`, or \
         `multipart/form-data` where documented.");
    INVALID_REQUEST = ("invalid-request", UNPROCESSABLE_ENTITY, "The request is invalid",
        "The body was read but does not describe a valid request: a field is missing, \
         unknown or out of range (see `errors`), or a time is outside the run.");
    INVALID_SCENARIO = ("invalid-scenario", UNPROCESSABLE_ENTITY, "The scenario is invalid",
        "The scenario file is not valid TOML, has an unknown key, or a value out of range; \
         `diagnostics` locates each problem (file, line, column) with a hint.");
    INVALID_OVERRIDES = ("invalid-overrides", UNPROCESSABLE_ENTITY, "The overrides are invalid",
        "An override of `POST /v1/runs` is not KEY=VALUE, names no scenario key or stakeholder \
         `param`/`threshold`, has a value of the wrong type or unit, or is out of range; \
         `diagnostics` lists every one, each located in its override (`overrides[2]`, line 1, \
         the column of the key or the value) with a hint, as `reasonable run --set` prints \
         them.");
    INVALID_STAKEHOLDERS = ("invalid-stakeholders", UNPROCESSABLE_ENTITY,
        "The stakeholder files have errors",
        "A stakeholder file does not compile; `diagnostics` lists every error and warning \
         with its file, line, column and a hint, as `reasonable check` prints them.");
    AT_CAPACITY = ("at-capacity", SERVICE_UNAVAILABLE, "Too many runs at once",
        "As many runs are executing as the server allows (`--max-runs`); `Retry-After` says \
         when a slot should be free.");
    SHUTTING_DOWN = ("shutting-down", SERVICE_UNAVAILABLE, "The server is shutting down",
        "The server is stopping and starts no new run; retry against its next instance.");
    INTERNAL = ("internal", INTERNAL_SERVER_ERROR, "Internal error",
        "The server failed; the detail says how. The request may be retried.");
    LIMIT_EXCEEDED = ("limit-exceeded", UNPROCESSABLE_ENTITY, "A limit is exceeded",
        "The request is well formed but would cost more than the server allows: too many \
         stakeholders, terms or instructions, a file name too long, a run with too many \
         outputs (steps x stakeholders) or too large a step. `limit` names the limit (its \
         flag is `--` and the name with dashes) and its value.");
    UNAUTHORIZED = ("unauthorized", UNAUTHORIZED, "A token is required",
        "The server has bearer tokens (`--token-file`): send `Authorization: Bearer <token>`. \
         Every write needs one; reads too when the server is started with `--auth-reads`.");
    CROSS_SITE = ("cross-site", FORBIDDEN, "Cross-site request refused",
        "A browser sent this write from another site (`Origin` or `Sec-Fetch-Site` say so). \
         Writes are accepted from the server's own pages and from non-browser clients.");
    HOST_NOT_ALLOWED = ("host-not-allowed", MISDIRECTED_REQUEST, "Host not allowed",
        "The `Host` header names no host this server answers for (`--allowed-hosts`; by \
         default the loopback names when bound to loopback): a defence against DNS \
         rebinding.");
    REQUEST_TIMEOUT = ("request-timeout", REQUEST_TIMEOUT, "The request took too long",
        "The body did not arrive within `--body-timeout-s`.");
    URI_TOO_LONG = ("uri-too-long", URI_TOO_LONG, "The URI is too long",
        "The request's path and query exceed `--max-uri-bytes`.");
    HEADERS_TOO_LARGE = ("headers-too-large", REQUEST_HEADER_FIELDS_TOO_LARGE,
        "The headers are too large",
        "The request's headers exceed `--max-header-bytes` in all, or there are more than \
         `--max-headers` of them.");
    STORAGE_FULL = ("storage-full", INSUFFICIENT_STORAGE, "The database cannot grow",
        "The run database reached `--max-db-bytes`, or its disk is full. Runs already \
         recorded stay readable; delete some (`DELETE /v1/runs/{id}`, or lower \
         `--retain-runs`) or free disk space, then retry.");
    TOO_MANY_CONNECTIONS = ("too-many-connections", SERVICE_UNAVAILABLE,
        "Too many connections",
        "The server holds `--max-connections` connections, none of them idle, and this \
         client holds its share (`--max-connections-per-client`) or no other client holds \
         more than its share; retry after `Retry-After` seconds.");
    BUSY = ("busy", SERVICE_UNAVAILABLE, "Too much heavy work at once",
        "Figures and evaluations are heavy: `--max-heavy` are worked on at once and \
         `--heavy-queue` wait for a turn (30 s at most). The queue is full, or the wait was \
         too long; retry after `Retry-After` seconds.");
}

/// `Retry-After` of a 507: the store looks for room at most once a second, and deleting
/// runs (by a client or the retention) takes a few.
const STORAGE_RETRY_AFTER_S: u64 = 10;

/// The most diagnostics a problem document lists (the detail counts them all).
pub(super) const MAX_DIAGNOSTICS: usize = 100;
/// The longest text of a diagnostic's field in a problem document, bytes: a diagnostic may
/// quote a line of the submitted file, which may be a megabyte long.
const MAX_DIAGNOSTIC_TEXT: usize = 1024;

/// The error of every handler (boxed: it travels through many `Result`s).
#[derive(Debug, Clone, PartialEq)]
pub struct ApiError(Box<ErrorParts>);

/// What an [`ApiError`] says.
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorParts {
    pub problem: ProblemType,
    pub detail: String,
    pub diagnostics: Vec<DiagnosticView>,
    pub errors: Vec<SettingError>,
    pub retry_after_s: Option<u64>,
    /// For 405: the methods the path accepts.
    pub allow: Option<String>,
    /// The limit a request exceeded.
    pub limit: Option<LimitExceeded>,
}

/// An RFC 9457 problem document.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Problem {
    /// `/docs#problem-<slug>`: which kind of problem (documented on the reference page).
    #[serde(rename = "type")]
    pub type_uri: String,
    /// The kind's summary, the same for every occurrence.
    pub title: String,
    /// The HTTP status code.
    pub status: u16,
    /// What went wrong in this case.
    pub detail: String,
    /// Located findings in the submitted scenario or stakeholder files.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub diagnostics: Vec<DiagnosticView>,
    /// Invalid fields or settings, by dotted key.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub errors: Vec<SettingErrorView>,
    /// The limit exceeded (`limit-exceeded`, `payload-too-large` and the other bounds).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limit: Option<LimitView>,
}

/// A limit of the server: its name (the flag is `--` and the name with dashes) and value.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct LimitView {
    #[schema(example = "max_stakeholders")]
    pub name: String,
    /// The limit in force.
    pub value: u64,
    /// What the request asked for, when it was counted.
    pub actual: Option<u64>,
}

impl std::ops::Deref for ApiError {
    type Target = ErrorParts;

    fn deref(&self) -> &ErrorParts {
        &self.0
    }
}

impl std::ops::DerefMut for ApiError {
    fn deref_mut(&mut self) -> &mut ErrorParts {
        &mut self.0
    }
}

impl ApiError {
    pub fn new(problem: ProblemType, detail: impl Into<String>) -> ApiError {
        ApiError(Box::new(ErrorParts {
            problem,
            detail: detail.into(),
            diagnostics: Vec::new(),
            errors: Vec::new(),
            retry_after_s: None,
            allow: None,
            limit: None,
        }))
    }

    /// A refusal by a limit: which one, and its value.
    pub fn limit(problem: ProblemType, limit: LimitExceeded) -> ApiError {
        let detail = format!(
            "{}: {} exceeds the limit of {} (`{}`)",
            limit.what,
            limit.actual,
            limit.value,
            limit.flag()
        );
        let mut err = ApiError::new(problem, detail);
        err.limit = Some(limit);
        err
    }

    pub fn malformed(detail: impl Into<String>) -> ApiError {
        ApiError::new(MALFORMED_REQUEST, detail)
    }

    pub fn invalid(detail: impl Into<String>) -> ApiError {
        ApiError::new(INVALID_REQUEST, detail)
    }

    pub fn run_not_found(id: RunId) -> ApiError {
        ApiError::new(NOT_FOUND, format!("no run has id {id}"))
    }

    /// With the diagnostics, each rendered against `sources` (the files it points into):
    /// the first [`MAX_DIAGNOSTICS`], each text cut to [`MAX_DIAGNOSTIC_TEXT`] bytes, so
    /// that a problem document stays small whatever was sent.
    pub fn with_diagnostics(mut self, diagnostics: &[Diagnostic], sources: &[Source]) -> ApiError {
        self.diagnostics = diagnostics
            .iter()
            .take(MAX_DIAGNOSTICS)
            .map(|d| bounded(DiagnosticView::rendered(d, sources)))
            .collect();
        self
    }

    pub fn with_detail(mut self, detail: impl Into<String>) -> ApiError {
        self.detail = detail.into();
        self
    }

    pub fn with_errors(mut self, errors: Vec<SettingError>) -> ApiError {
        self.errors = errors;
        self
    }

    /// 422 with the scenario's diagnostics.
    pub fn invalid_scenario(diagnostics: &[Diagnostic], sources: &[Source]) -> ApiError {
        let n = diagnostics.len();
        ApiError::new(
            INVALID_SCENARIO,
            format!(
                "the scenario has {n} error{}",
                if n == 1 { "" } else { "s" }
            ),
        )
        .with_diagnostics(diagnostics, sources)
    }

    /// 422 with every problem of the overrides.
    pub fn invalid_overrides(diagnostics: &[Diagnostic], sources: &[Source]) -> ApiError {
        let n = diagnostics.len();
        ApiError::new(
            INVALID_OVERRIDES,
            format!(
                "{n} error{} in the overrides",
                if n == 1 { "" } else { "s" }
            ),
        )
        .with_diagnostics(diagnostics, sources)
    }

    /// 422 with every diagnostic of the stakeholder files (warnings included).
    pub fn invalid_stakeholders(diagnostics: &[Diagnostic], sources: &[Source]) -> ApiError {
        let n = diagnostics.iter().filter(|d| d.is_error()).count();
        ApiError::new(
            INVALID_STAKEHOLDERS,
            format!(
                "the stakeholder files have {n} error{}",
                if n == 1 { "" } else { "s" }
            ),
        )
        .with_diagnostics(diagnostics, sources)
    }

    pub fn too_large(limit_bytes: usize) -> ApiError {
        let mut err = ApiError::new(
            PAYLOAD_TOO_LARGE,
            format!(
                "the request body exceeds the limit of {limit_bytes} bytes (`--max-body-bytes`)"
            ),
        );
        // The body's size is not known (it was cut off at the limit): `actual` 0.
        err.limit = Some(LimitExceeded::new(
            "max_body_bytes",
            limit_bytes as u64,
            0,
            "bytes of the body",
        ));
        err
    }

    pub fn internal(detail: impl std::fmt::Display) -> ApiError {
        ApiError::new(INTERNAL, detail.to_string())
    }

    fn body(&self) -> Problem {
        Problem {
            type_uri: format!("/docs#problem-{}", self.problem.slug),
            title: self.problem.title.to_owned(),
            status: self.problem.status.as_u16(),
            detail: self.detail.clone(),
            diagnostics: self.diagnostics.clone(),
            errors: self.errors.iter().map(SettingErrorView::from).collect(),
            limit: self.limit.as_ref().map(|l| LimitView {
                name: l.name.to_owned(),
                value: l.value,
                actual: (l.actual > 0).then_some(l.actual),
            }),
        }
    }
}

/// `text` cut to at most `max` bytes (at a character boundary), with `…` when cut.
fn cut(text: &mut String, max: usize) {
    if text.len() > max {
        let mut end = max;
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        text.truncate(end);
        text.push('…');
    }
}

/// A diagnostic's texts within [`MAX_DIAGNOSTIC_TEXT`]: a rendered line longer than that is
/// cut around the span's column, so that the caret still points at it.
pub(super) fn bounded(mut d: DiagnosticView) -> DiagnosticView {
    cut(&mut d.message, MAX_DIAGNOSTIC_TEXT);
    cut(&mut d.label, MAX_DIAGNOSTIC_TEXT);
    cut(&mut d.file, MAX_DIAGNOSTIC_TEXT);
    if let Some(hint) = &mut d.hint {
        cut(hint, MAX_DIAGNOSTIC_TEXT);
    }
    if let Some(rendered) = &mut d.rendered {
        let column = d.column;
        let lines: Vec<String> = rendered
            .lines()
            .map(|line| window(line, column, 160))
            .collect();
        *rendered = lines.join("\n");
        cut(rendered, MAX_DIAGNOSTIC_TEXT * 4);
    }
    d
}

/// A line of at most about `width` characters around character `column` (1-based): the
/// whole line when it is not much longer (the rendering's own lines), else `…` and the
/// window (a quoted line of the file, and its caret line).
fn window(line: &str, column: usize, width: usize) -> String {
    let chars = line.chars().count();
    if chars <= width * 3 {
        return line.to_owned();
    }
    let start = column.saturating_sub(width / 2).min(chars - width);
    let mut out: String = line.chars().skip(start).take(width).collect();
    if start > 0 {
        out.insert(0, '…');
    }
    if start + width < chars {
        out.push('…');
    }
    out
}

impl From<LimitExceeded> for ApiError {
    fn from(e: LimitExceeded) -> ApiError {
        ApiError::limit(LIMIT_EXCEEDED, e)
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> ApiError {
        match e {
            StoreError::Full(_) => {
                let mut err = ApiError::new(STORAGE_FULL, e.to_string());
                // The store looks for room again at the next write a second later.
                err.retry_after_s = Some(STORAGE_RETRY_AFTER_S);
                err
            }
            _ => ApiError::internal(e),
        }
    }
}

impl From<StartError> for ApiError {
    fn from(e: StartError) -> ApiError {
        match e {
            StartError::AtCapacity { retry_after_s, .. } => {
                let mut err = ApiError::new(AT_CAPACITY, e.to_string());
                err.retry_after_s = Some(retry_after_s);
                err
            }
            StartError::ShuttingDown => {
                let mut err = ApiError::new(SHUTTING_DOWN, e.to_string());
                err.retry_after_s = Some(5);
                err
            }
            StartError::Invalid(errors) => {
                ApiError::new(INVALID_SCENARIO, "the scenario's settings are invalid")
                    .with_errors(errors)
            }
            StartError::TooLong { .. } => ApiError::new(INVALID_SCENARIO, e.to_string())
                .with_errors(vec![
                    SettingError::new("time.limit_s", e.to_string())
                        .with_allowed("a shorter time limit or a longer time step"),
                ]),
            StartError::Limit(l) => l.into(),
            StartError::Store(s) => s.into(),
            StartError::Internal(_) => ApiError::internal(e),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = self.problem.status;
        // The one log line of a refusal (the trace layer logs no failures of its own).
        if status == StatusCode::INTERNAL_SERVER_ERROR {
            tracing::error!(status = status.as_u16(), problem = self.problem.slug, detail = %self.detail, "request failed");
        } else if status.is_server_error()
            || self.limit.is_some()
            || matches!(
                status,
                StatusCode::UNAUTHORIZED | StatusCode::FORBIDDEN | StatusCode::MISDIRECTED_REQUEST
            )
        {
            // Refusals of who may act are warnings too: they are how a probe shows.
            tracing::warn!(status = status.as_u16(), problem = self.problem.slug, detail = %self.detail, "request refused");
        } else {
            tracing::debug!(status = status.as_u16(), problem = self.problem.slug, detail = %self.detail, "request refused");
        }
        let body = serde_json::to_vec(&self.body()).unwrap_or_default();
        let mut response = (status, body).into_response();
        let headers = response.headers_mut();
        headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
        if status == StatusCode::UNAUTHORIZED {
            headers.insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        if let Some(s) = self.retry_after_s {
            headers.insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        if let Some(allow) = self
            .allow
            .as_deref()
            .and_then(|a| HeaderValue::from_str(a).ok())
        {
            headers.insert(header::ALLOW, allow);
        }
        response
    }
}
