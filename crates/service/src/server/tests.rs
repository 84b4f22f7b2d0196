//! The app as a value, driven with `oneshot` (the contract tests in `tests/api_*.rs` use a
//! real listener).

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use http_body_util::BodyExt;
use tower::ServiceExt;

use super::*;
use crate::runtime::RuntimeSettings;

fn app() -> Router {
    let store = Arc::new(Store::open_in_memory().expect("in-memory store"));
    let (runtime, _) = Runtime::new(store, RuntimeSettings::default()).expect("runtime");
    router(AppState::new(runtime, ServerSettings::default()).expect("valid settings"))
}

async fn call(request: Request<Body>) -> (StatusCode, String, String) {
    let response = app().oneshot(request).await.expect("infallible");
    let status = response.status();
    let content_type = response
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_owned();
    let body = response
        .into_body()
        .collect()
        .await
        .expect("body")
        .to_bytes();
    (
        status,
        content_type,
        String::from_utf8_lossy(&body).into_owned(),
    )
}

fn get(uri: &str) -> Request<Body> {
    Request::get(uri)
        .body(Body::empty())
        .expect("valid request")
}

#[tokio::test]
async fn health_and_unknown_paths() {
    let (status, _, body) = call(get("/healthz")).await;
    assert_eq!(status, StatusCode::OK);
    assert!(body.contains("\"status\":\"ok\""), "{body}");

    let (status, content_type, body) = call(get("/v2/nothing")).await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    assert_eq!(content_type, error::PROBLEM_JSON);
    assert!(body.contains("/docs#problem-not-found"), "{body}");
}

#[tokio::test]
async fn a_wrong_method_lists_the_allowed_ones() {
    let request = Request::put("/v1/runs/3")
        .body(Body::empty())
        .expect("valid request");
    let response = app().oneshot(request).await.expect("infallible");
    assert_eq!(response.status(), StatusCode::METHOD_NOT_ALLOWED);
    assert_eq!(
        response
            .headers()
            .get(header::ALLOW)
            .and_then(|v| v.to_str().ok()),
        Some("GET, DELETE")
    );
}

#[tokio::test]
async fn a_non_numeric_run_id_names_no_run() {
    let (status, _, body) = call(get("/v1/runs/abc")).await;
    assert_eq!(status, StatusCode::NOT_FOUND, "{body}");
}

#[test]
fn settings_are_validated() {
    let bad = ServerSettings {
        max_body_bytes: 10,
        explain_horizon_s: 0.0,
        ..ServerSettings::default()
    };
    let keys: Vec<String> = bad
        .validate()
        .expect_err("invalid")
        .into_iter()
        .map(|e| e.key)
        .collect();
    assert_eq!(keys, ["max_body_bytes", "explain_horizon_s"]);
}
