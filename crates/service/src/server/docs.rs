//! `GET /healthz`, `GET /openapi.json` and `GET /docs` (an API reference page that works
//! offline: one embedded HTML file whose script renders `/openapi.json`; no CDN).

use axum::extract::State;
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};

use super::AppState;
use super::error::PROBLEMS;
use super::wire::Health;

/// Liveness and load.
#[utoipa::path(
    get,
    path = "/healthz",
    tag = "service",
    responses((status = 200, description = "The server is up", body = Health))
)]
pub(super) async fn healthz(State(app): State<AppState>) -> Json<Health> {
    Json(Health {
        status: "ok".to_owned(),
        version: env!("CARGO_PKG_VERSION").to_owned(),
        runs_executing: app.runtime().running(),
        max_runs: app.runtime().settings().max_runs,
    })
}

/// This API's OpenAPI document (also committed as `api/openapi.json`, for a server without
/// tokens; a server with tokens requires the bearer scheme where it needs one).
#[utoipa::path(
    get,
    path = "/openapi.json",
    tag = "service",
    responses((status = 200, description = "The OpenAPI 3.1 document", content_type = "application/json", body = Object))
)]
pub(super) async fn openapi_json(State(app): State<AppState>) -> Response {
    (
        [(header::CONTENT_TYPE, "application/json")],
        super::openapi_json_for(&app.settings().access),
    )
        .into_response()
}

/// The API reference, as a web page (works offline).
#[utoipa::path(
    get,
    path = "/docs",
    tag = "service",
    responses((status = 200, description = "An HTML page", content_type = "text/html", body = String))
)]
pub(super) async fn docs_page() -> Response {
    let mut response =
        ([(header::CONTENT_TYPE, "text/html; charset=utf-8")], page()).into_response();
    secure(&mut response, true);
    response
}

/// The page's script and style sheet (separate files: the page allows no inline script).
pub(super) fn routes() -> Router<AppState> {
    Router::new()
        .route(
            "/docs/docs.js",
            get(|| async { asset("text/javascript; charset=utf-8", SCRIPT) }),
        )
        .route(
            "/docs/docs.css",
            get(|| async { asset("text/css; charset=utf-8", STYLE) }),
        )
}

fn asset(content_type: &'static str, body: &'static str) -> Response {
    let mut response = ([(header::CONTENT_TYPE, content_type)], body).into_response();
    secure(&mut response, false);
    response
}

/// The page may load its parts from this server only, and run no inline script.
const CONTENT_SECURITY_POLICY: &str = "default-src 'none'; script-src 'self'; \
     style-src 'self'; img-src 'self' data:; connect-src 'self'; base-uri 'none'; \
     form-action 'none'; frame-ancestors 'none'";

fn secure(response: &mut Response, html: bool) {
    let headers = response.headers_mut();
    headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    if html {
        headers.insert(
            header::CONTENT_SECURITY_POLICY,
            HeaderValue::from_static(CONTENT_SECURITY_POLICY),
        );
    }
}

const PAGE: &str = include_str!("docs.html");
const SCRIPT: &str = include_str!("docs.js");
const STYLE: &str = include_str!("docs.css");

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The page with the problem types filled in (they are not part of the OpenAPI document).
fn page() -> String {
    let mut rows = String::new();
    for p in PROBLEMS {
        rows.push_str(&format!(
            "<tr id=\"problem-{slug}\"><td><code>/docs#problem-{slug}</code></td><td>{status}</td>\
             <td><b>{title}</b><br>{description}</td></tr>\n",
            slug = p.slug,
            status = p.status.as_u16(),
            title = escape(p.title),
            description = code_spans(&escape(p.description)),
        ));
    }
    PAGE.replace("<!--PROBLEMS-->", &rows)
}

/// `` `x` `` to `<code>x</code>`.
fn code_spans(text: &str) -> String {
    let mut out = String::new();
    for (i, piece) in text.split('`').enumerate() {
        if i % 2 == 1 {
            out.push_str("<code>");
            out.push_str(piece);
            out.push_str("</code>");
        } else {
            out.push_str(piece);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_lists_every_problem_and_loads_nothing_from_elsewhere() {
        let page = page();
        for p in PROBLEMS {
            assert!(
                page.contains(&format!("id=\"problem-{}\"", p.slug)),
                "{}",
                p.slug
            );
        }
        assert!(!page.contains("<!--PROBLEMS-->"));
        // Offline: no external scripts, styles or fonts.
        for needle in ["http://", "https://", "//cdn", "@import"] {
            assert!(!page.contains(needle), "the page refers to `{needle}`");
        }
        assert!(SCRIPT.contains("fetch(\"/openapi.json\")"));
        // No inline script or style: the CSP allows neither.
        assert!(page.contains("<script src=\"/docs/docs.js\"></script>"));
        assert_eq!(page.matches("<script").count(), 1);
        assert!(!page.contains("<style") && !page.contains(" style="));
        assert!(!SCRIPT.contains("style:"));
    }
}
