//! Endpoints that run nothing on the closed loop: checking stakeholder files, explaining a
//! recorded step, scoring an external trajectory.

use axum::Json;
use axum::extract::{FromRequest, Request, State};

use super::AppState;
use super::error::{ApiError, Problem};
use super::extract::{BodyKind, body_kind, form_parts, json_body};
use super::wire::{CheckForm, CheckReport, CheckRequest, DiagnosticView, stakeholder_views};
use crate::dsl::{Diagnostic, Source, Vocabulary, compile};
use crate::settings::SettingError;

/// Stakeholder files to check, however they were sent.
#[derive(Debug, Default)]
pub struct CheckInput {
    pub sources: Vec<Source>,
    /// Files that are not text, with their diagnostics (and a lossy copy for the caret).
    pub rejected: Vec<(Diagnostic, Source)>,
}

impl FromRequest<AppState> for CheckInput {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, ApiError> {
        let mut input = CheckInput::default();
        match body_kind(req.headers(), &[BodyKind::Json, BodyKind::Multipart])? {
            BodyKind::Json => {
                let body: CheckRequest = json_body(req, state).await?;
                input.sources = body
                    .stakeholders
                    .into_iter()
                    .map(|f| Source::new(f.name, f.text))
                    .collect();
            }
            BodyKind::Multipart => {
                for (i, part) in form_parts(req, state).await?.into_iter().enumerate() {
                    if part.name != "stakeholders" {
                        return Err(ApiError::invalid("unknown form field").with_errors(vec![
                            SettingError::new(part.name, "unknown form field")
                                .with_allowed("stakeholders"),
                        ]));
                    }
                    let name = part.file_name.unwrap_or_else(|| format!("stakeholders[{i}]"));
                    match Source::from_bytes(&name, &part.bytes) {
                        Ok(s) => input.sources.push(s),
                        Err(d) => input.rejected.push((
                            *d,
                            Source::new(name, String::from_utf8_lossy(&part.bytes)),
                        )),
                    }
                }
            }
        }
        if input.sources.is_empty() && input.rejected.is_empty() {
            return Err(ApiError::invalid("no stakeholder file was sent").with_errors(vec![
                SettingError::new("stakeholders", "required: one or more stakeholder files"),
            ]));
        }
        Ok(input)
    }
}

impl CheckInput {
    fn report(self) -> CheckReport {
        let compiled = compile(&self.sources, &Vocabulary::standard());
        let mut all = self.sources;
        let mut diagnostics = Vec::new();
        for (d, lossy) in self.rejected {
            diagnostics.push(d);
            all.push(lossy);
        }
        diagnostics.extend(compiled.diagnostics);
        let errors = diagnostics.iter().filter(|d| d.is_error()).count();
        let program = compiled.program.filter(|_| errors == 0);
        CheckReport {
            ok: errors == 0,
            errors,
            warnings: diagnostics.len() - errors,
            diagnostics: diagnostics
                .iter()
                .map(|d| DiagnosticView::rendered(d, &all))
                .collect(),
            stakeholders: program.as_ref().map(stakeholder_views).unwrap_or_default(),
        }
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
        (status = 422, description = "No file, or an unknown field", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn check_stakeholders(
    State(app): State<AppState>,
    input: CheckInput,
) -> Result<Json<CheckReport>, ApiError> {
    Ok(Json(app.compute(move || input.report()).await?))
}
