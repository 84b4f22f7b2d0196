//! The dashboard over HTTP, without a browser: `GET /` is the page, every file it refers to
//! (followed as a browser would: links, scripts, module imports) is served with its content
//! type, the scene helper answers for a run, and errors are problem+json like the API's.

use std::collections::BTreeMap;

use crate::support::{TestServer, client};
use serde_json::{Value, json};

/// The quoted values in `text` that start with `prefix`.
fn quoted_refs<'a>(text: &'a str, prefix: &str) -> Vec<&'a str> {
    text.split(['"', '\''])
        .filter(|piece| piece.starts_with(prefix) && !piece.contains(char::is_whitespace))
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_and_every_file_it_loads_are_served_with_their_types() {
    let server = TestServer::start().await;
    let http = client();

    for path in ["/", "/?run=3", "/?start=supervised&pace=max"] {
        let page = http.get(server.url(path)).send().await.unwrap();
        assert_eq!(page.status(), 200, "{path}");
        let headers = page.headers().clone();
        assert_eq!(headers["content-type"], "text/html; charset=utf-8");
        let csp = headers["content-security-policy"].to_str().unwrap();
        assert!(csp.contains("default-src 'self'"), "{csp}");
        assert!(csp.contains("script-src 'self'"), "{csp}");
        let html = page.text().await.unwrap();
        assert!(html.starts_with("<!doctype html>"), "{html}");
        assert!(html.contains("<html lang=\"en\">"));
        assert!(html.contains(r#"<script type="module" src="/dashboard/app.js"></script>"#));
    }

    // Crawl: the page's /dashboard/ references, then every module's relative imports.
    let html = http
        .get(server.url("/"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let mut todo: Vec<String> = quoted_refs(&html, "/dashboard/")
        .into_iter()
        .map(str::to_owned)
        .collect();
    let mut served: BTreeMap<String, String> = BTreeMap::new();
    while let Some(path) = todo.pop() {
        if served.contains_key(&path) {
            continue;
        }
        let response = http.get(server.url(&path)).send().await.unwrap();
        assert_eq!(response.status(), 200, "{path}");
        assert_eq!(response.headers()["x-content-type-options"], "nosniff");
        let content_type = response.headers()["content-type"]
            .to_str()
            .unwrap()
            .to_owned();
        let body = response.text().await.unwrap();
        if path.ends_with(".js") {
            for import in quoted_refs(&body, "./") {
                todo.push(format!("/dashboard/{}", import.trim_start_matches("./")));
            }
        }
        served.insert(path, content_type);
    }
    let expected = [
        ("/dashboard/app.js", "text/javascript; charset=utf-8"),
        ("/dashboard/api.js", "text/javascript; charset=utf-8"),
        ("/dashboard/chart.js", "text/javascript; charset=utf-8"),
        ("/dashboard/road.js", "text/javascript; charset=utf-8"),
        ("/dashboard/views.js", "text/javascript; charset=utf-8"),
        ("/dashboard/playback.js", "text/javascript; charset=utf-8"),
        ("/dashboard/export.js", "text/javascript; charset=utf-8"),
        ("/dashboard/style.css", "text/css; charset=utf-8"),
        ("/dashboard/icon.svg", "image/svg+xml"),
    ];
    assert_eq!(
        served,
        expected
            .iter()
            .map(|(p, t)| ((*p).to_owned(), (*t).to_owned()))
            .collect::<BTreeMap<_, _>>(),
        "the files the page loads"
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_scene_of_a_run_comes_from_its_scenario_and_errors_are_problems() {
    let server = TestServer::start().await;
    let http = client();

    // A scenario with a wider road: the scene must follow the run's file, not the paper.
    let created: Value = http
        .post(server.url("/v1/runs"))
        .json(&json!({
            "scenario": "[road]\nlane_width_m = 3.5\nlanes_each_way = 2\n",
            "mode": "baseline",
            "pace": "max",
        }))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let id = created["id"].as_u64().unwrap();
    let scene: Value = http
        .get(server.url(&format!("/dashboard/runs/{id}/scene")))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(scene["run"], id);
    // The road as shapes: four 3.5 m lanes (two each way) between two 3 m pavements.
    let surfaces = scene["road"]["surfaces"].as_array().unwrap();
    let widths = |kind: &str| -> Vec<f64> {
        surfaces
            .iter()
            .filter(|s| s["kind"] == kind)
            .map(|s| {
                let xs: Vec<f64> = s["polygon"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|p| p[0].as_f64().unwrap())
                    .collect();
                xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
                    - xs.iter().cloned().fold(f64::INFINITY, f64::min)
            })
            .collect()
    };
    assert_eq!(widths("lane"), [3.5; 4]);
    assert_eq!(widths("pavement"), [3.0; 2]);
    assert_eq!(scene["road"]["bounds"]["min_x_m"], -10.0);
    assert!(
        scene["road"]["markings"]
            .as_array()
            .unwrap()
            .iter()
            .any(|m| m["kind"] == "centre_line")
    );
    assert_eq!(scene["ego"]["width_m"], 2.0);
    assert_eq!(
        scene["agents"][0]["prediction"]["model"],
        "constant_velocity"
    );
    assert_eq!(scene["agents"][0]["kind"], "cyclist");
    assert_eq!(scene["goal"]["y_m"], 22.0);

    let problem = |status: u16, needle: &'static str, path: &'static str| {
        let http = http.clone();
        let url = server.url(path);
        async move {
            let response = http.get(&url).send().await.unwrap();
            assert_eq!(response.status(), status, "{path}");
            assert_eq!(
                response.headers()["content-type"],
                "application/problem+json"
            );
            let body = response.text().await.unwrap();
            assert!(body.contains(needle), "{path}: {body}");
        }
    };
    problem(404, "no run has id 999", "/dashboard/runs/999/scene").await;
    problem(404, "no file `nope.js`", "/dashboard/nope.js").await;
    problem(404, "/docs#problem-not-found", "/dashboard/runs/x/scene").await;

    let post = http.post(server.url("/")).send().await.unwrap();
    assert_eq!(post.status(), 405);
    assert_eq!(post.headers()["allow"], "GET, HEAD");
    assert_eq!(post.headers()["content-type"], "application/problem+json");

    // The page is not part of the API's contract; its session is (a client with a token
    // opens it: `POST /dashboard/session`), and nothing else of the dashboard.
    let spec: Value = http
        .get(server.url("/openapi.json"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let paths = spec["paths"].as_object().unwrap();
    assert!(
        paths
            .keys()
            .all(|p| p != "/" && (p == "/dashboard/session" || !p.starts_with("/dashboard"))),
        "{:?}",
        paths.keys()
    );
    server.stop().await;
}
