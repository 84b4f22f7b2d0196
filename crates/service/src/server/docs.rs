//! `GET /healthz`, `GET /openapi.json` and `GET /docs` (an API reference page that works
//! offline: one embedded HTML file whose script renders `/openapi.json`; no CDN).

use axum::Json;
use axum::extract::State;
use axum::http::header;
use axum::response::{Html, IntoResponse, Response};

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

/// This API's OpenAPI document (also committed as `api/openapi.json`).
#[utoipa::path(
    get,
    path = "/openapi.json",
    tag = "service",
    responses((status = 200, description = "The OpenAPI 3.1 document", content_type = "application/json", body = Object))
)]
pub(super) async fn openapi_json() -> Response {
    (
        [(header::CONTENT_TYPE, "application/json")],
        super::openapi_json(),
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
pub(super) async fn docs_page() -> Html<String> {
    Html(page())
}

const PAGE: &str = include_str!("docs.html");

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
        assert!(page.contains("fetch(\"/openapi.json\")"));
    }
}
