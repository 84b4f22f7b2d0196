//! Reading requests: bodies (JSON or multipart, with the size limit), path and query
//! parameters, and content negotiation. Every rejection becomes an [`ApiError`].

use std::time::Duration;

use axum::body::Bytes;
use axum::extract::{
    FromRequest, FromRequestParts, Multipart, Path, Query, RawPathParams, Request,
};
use axum::http::request::Parts;
use axum::http::{HeaderMap, StatusCode, header};
use serde::de::DeserializeOwned;

use super::AppState;
use super::error::{ApiError, NOT_ACCEPTABLE, NOT_FOUND, REQUEST_TIMEOUT, UNSUPPORTED_MEDIA_TYPE};

/// `read` within the body timeout (408 after it).
async fn in_time<T>(
    state: &AppState,
    read: impl Future<Output = Result<T, ApiError>>,
) -> Result<T, ApiError> {
    let limit = state.settings().body_timeout_s;
    tokio::time::timeout(Duration::from_secs(limit), read)
        .await
        .unwrap_or_else(|_| {
            Err(ApiError::new(
                REQUEST_TIMEOUT,
                format!("the body did not arrive within {limit} s (`--body-timeout-s`)"),
            ))
        })
}

/// The body forms an endpoint reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum BodyKind {
    Json,
    Multipart,
}

/// The body's form by its `Content-Type`, if `allowed`; else 415.
pub(super) fn body_kind(headers: &HeaderMap, allowed: &[BodyKind]) -> Result<BodyKind, ApiError> {
    let content_type = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    let essence = content_type
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    let kind = match essence.as_str() {
        "application/json" => Some(BodyKind::Json),
        "multipart/form-data" => Some(BodyKind::Multipart),
        _ => None,
    };
    match kind {
        Some(k) if allowed.contains(&k) => Ok(k),
        _ => {
            let expected: Vec<&str> = allowed
                .iter()
                .map(|k| match k {
                    BodyKind::Json => "application/json",
                    BodyKind::Multipart => "multipart/form-data",
                })
                .collect();
            let got = if content_type.is_empty() {
                "no Content-Type".to_owned()
            } else {
                format!("Content-Type `{content_type}`")
            };
            Err(ApiError::new(
                UNSUPPORTED_MEDIA_TYPE,
                format!("{got}; this endpoint reads {}", expected.join(" or ")),
            ))
        }
    }
}

/// Buffers the body within the limit (413 beyond it).
async fn body_bytes(req: Request, state: &AppState) -> Result<Bytes, ApiError> {
    in_time(state, async {
        Bytes::from_request(req, state).await.map_err(|e| {
            if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
                ApiError::too_large(state.settings().max_body_bytes)
            } else {
                ApiError::malformed(format!("cannot read the body: {}", e.body_text()))
            }
        })
    })
    .await
}

/// Reads the body and throws it away (at most `--max-body-bytes` of it, within the body
/// timeout): a request refused before its body was read (503 `busy`) then gets its answer,
/// rather than a reset connection while it is still sending. Nothing is kept.
pub(super) async fn discard_body(req: Request, state: &AppState) {
    use http_body_util::BodyExt;
    let max = state.settings().max_body_bytes;
    let mut body = req.into_body();
    let _ = in_time(state, async {
        let mut seen = 0usize;
        while let Some(Ok(frame)) = body.frame().await {
            seen = seen.saturating_add(frame.data_ref().map_or(0, Bytes::len));
            if seen > max {
                break;
            }
        }
        Ok(())
    })
    .await;
}

/// Parses a JSON body: 400 with line and column when it is not JSON, 422 when it is JSON of
/// the wrong shape.
pub(super) async fn json_body<T: DeserializeOwned>(
    req: Request,
    state: &AppState,
) -> Result<T, ApiError> {
    let bytes = body_bytes(req, state).await?;
    serde_json::from_slice(&bytes).map_err(|e| {
        let at = format!("line {} column {}", e.line(), e.column());
        match e.classify() {
            serde_json::error::Category::Data => ApiError::invalid(format!(
                "the JSON body does not fit the request ({at}): {e}"
            )),
            _ => ApiError::malformed(format!("the body is not valid JSON ({at}): {e}")),
        }
    })
}

/// One part of a multipart form.
#[derive(Debug, Clone)]
pub(super) struct FormPart {
    pub name: String,
    pub file_name: Option<String>,
    pub bytes: Bytes,
}

impl FormPart {
    /// The part's file name: a file part must have one (`curl -F name=@file` and a
    /// browser's `FormData` send it), so that a text field is not taken for a file.
    pub(super) fn require_file_name(&self) -> Result<&str, ApiError> {
        self.file_name.as_deref().ok_or_else(|| {
            ApiError::invalid(format!("`{}` must be a file part", self.name)).with_errors(vec![
                reasonable_base::settings::SettingError::new(
                    self.name.clone(),
                    "sent as a text field, without a file name",
                )
                .with_allowed(
                    "a file part: `Content-Disposition: form-data; name=...; filename=...`",
                ),
            ])
        })
    }

    pub(super) fn text(&self) -> Result<&str, ApiError> {
        std::str::from_utf8(&self.bytes)
            .map(str::trim)
            .map_err(|_| ApiError::malformed(format!("form field `{}` is not UTF-8", self.name)))
    }
}

/// Reads every part of a multipart form (within the body limit).
pub(super) async fn form_parts(req: Request, state: &AppState) -> Result<Vec<FormPart>, ApiError> {
    in_time(state, read_form(req, state)).await
}

async fn read_form(req: Request, state: &AppState) -> Result<Vec<FormPart>, ApiError> {
    let limit = state.settings().max_body_bytes;
    let mut form = Multipart::from_request(req, state)
        .await
        .map_err(|e| ApiError::malformed(format!("not a multipart form: {}", e.body_text())))?;
    let mut parts = Vec::new();
    loop {
        let field = form.next_field().await.map_err(|e| form_error(&e, limit))?;
        let Some(field) = field else {
            return Ok(parts);
        };
        let name = field.name().unwrap_or("").to_owned();
        let file_name = field.file_name().map(str::to_owned);
        let bytes = field.bytes().await.map_err(|e| form_error(&e, limit))?;
        parts.push(FormPart {
            name,
            file_name,
            bytes,
        });
    }
}

fn form_error(e: &axum::extract::multipart::MultipartError, limit: usize) -> ApiError {
    if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
        ApiError::too_large(limit)
    } else {
        ApiError::malformed(format!("cannot read the multipart form: {}", e.body_text()))
    }
}

/// A path parameter. A segment that does not parse names no resource: 404. Ids (`id`,
/// `n`) are written in one way only, plain decimal digits: `+1` and `01` name nothing.
#[derive(Debug, Clone, Copy)]
pub(super) struct ApiPath<T>(pub T);

/// `0`, or digits without a leading zero.
fn canonical_number(text: &str) -> bool {
    !text.is_empty()
        && text.bytes().all(|b| b.is_ascii_digit())
        && (text == "0" || !text.starts_with('0'))
}

impl<S: Send + Sync, T: DeserializeOwned + Send> FromRequestParts<S> for ApiPath<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, ApiError> {
        if let Ok(raw) = RawPathParams::from_request_parts(parts, state).await {
            for (key, value) in &raw {
                if matches!(key, "id" | "n") && !canonical_number(value) {
                    let shown: String = value.chars().take(40).collect();
                    return Err(ApiError::new(
                        NOT_FOUND,
                        format!("no such resource: `{shown}` is not a {key} (decimal digits)"),
                    ));
                }
            }
        }
        Path::<T>::from_request_parts(parts, state)
            .await
            .map(|Path(t)| ApiPath(t))
            .map_err(|e| ApiError::new(NOT_FOUND, format!("no such resource: {}", e.body_text())))
    }
}

/// Query parameters; a wrong one is 400 with the reason.
#[derive(Debug, Clone)]
pub(super) struct ApiQuery<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned + Send> FromRequestParts<S> for ApiQuery<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, ApiError> {
        Query::<T>::from_request_parts(parts, state)
            .await
            .map(|Query(t)| ApiQuery(t))
            .map_err(|e| ApiError::malformed(format!("bad query: {}", e.body_text())))
    }
}

/// The representations a resource offers, best first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Representation {
    Json,
    Csv,
}

impl Representation {
    fn media_type(self) -> &'static str {
        match self {
            Representation::Json => "application/json",
            Representation::Csv => "text/csv",
        }
    }
}

/// Picks the representation the `Accept` header prefers among `offered` (the first offered
/// wins ties and a missing header); 406 when it accepts none of them.
pub(super) fn negotiate(
    headers: &HeaderMap,
    offered: &[Representation],
) -> Result<Representation, ApiError> {
    let Some(first) = offered.first().copied() else {
        return Err(ApiError::internal("no representation offered"));
    };
    let accept: Vec<&str> = headers
        .get_all(header::ACCEPT)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .collect();
    if accept.is_empty() {
        return Ok(first);
    }
    // (quality, specificity) of each offered type; q=0 refuses it.
    let mut best: Option<(f32, u8, usize)> = None;
    for (i, rep) in offered.iter().enumerate() {
        let media = rep.media_type();
        let (kind, _) = media.split_once('/').unwrap_or((media, ""));
        let mut score: Option<(f32, u8)> = None;
        for range in accept.iter().flat_map(|a| a.split(',')) {
            let mut items = range.split(';');
            let pattern = items.next().unwrap_or("").trim().to_ascii_lowercase();
            let q = items
                .filter_map(|p| p.trim().strip_prefix("q="))
                .find_map(|q| q.trim().parse::<f32>().ok())
                .unwrap_or(1.0);
            let specificity = if pattern == media {
                2
            } else if pattern == format!("{kind}/*") {
                1
            } else if pattern == "*/*" {
                0
            } else {
                continue;
            };
            if score.is_none_or(|(_, s)| specificity > s) {
                score = Some((q, specificity));
            }
        }
        if let Some((q, s)) = score.filter(|(q, _)| *q > 0.0) {
            let better = match best {
                None => true,
                Some((bq, bs, _)) => q > bq || (q == bq && s > bs),
            };
            if better {
                best = Some((q, s, i));
            }
        }
    }
    match best {
        Some((_, _, i)) => Ok(offered[i]),
        None => Err(ApiError::new(
            NOT_ACCEPTABLE,
            format!(
                "`Accept: {}` names none of {}",
                accept.join(", "),
                offered
                    .iter()
                    .map(|r| r.media_type())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    fn accept(v: &str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert(
            header::ACCEPT,
            HeaderValue::from_str(v).expect("valid header"),
        );
        h
    }

    #[test]
    fn accept_headers_choose_json_or_csv() {
        use Representation::{Csv, Json};
        let both = [Json, Csv];
        assert_eq!(negotiate(&HeaderMap::new(), &both), Ok(Json));
        assert_eq!(negotiate(&accept("text/csv"), &both), Ok(Csv));
        assert_eq!(negotiate(&accept("*/*"), &both), Ok(Json));
        assert_eq!(negotiate(&accept("text/*"), &both), Ok(Csv));
        assert_eq!(
            negotiate(&accept("application/json;q=0.5, text/csv"), &both),
            Ok(Csv)
        );
        assert_eq!(negotiate(&accept("text/csv;q=0, */*"), &both), Ok(Json));
        let err = negotiate(&accept("text/html"), &both).expect_err("406");
        assert_eq!(err.problem.status, StatusCode::NOT_ACCEPTABLE);
    }

    #[test]
    fn content_types_are_matched_by_essence() {
        let mut h = HeaderMap::new();
        h.insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("Application/JSON; charset=utf-8"),
        );
        assert_eq!(
            body_kind(&h, &[BodyKind::Json, BodyKind::Multipart]),
            Ok(BodyKind::Json)
        );
        let err = body_kind(&h, &[BodyKind::Multipart]).expect_err("415");
        assert_eq!(err.problem.status, StatusCode::UNSUPPORTED_MEDIA_TYPE);
        assert!(err.detail.contains("multipart/form-data"), "{}", err.detail);
        let err = body_kind(&HeaderMap::new(), &[BodyKind::Json]).expect_err("415");
        assert!(err.detail.contains("no Content-Type"), "{}", err.detail);
    }
}
