//! Every documented error, against the real server: each is `application/problem+json`
//! (RFC 9457) with its `type`, `status`, `detail`, and the diagnostics or field errors where
//! they apply.

use crate::support::{TestServer, client, get_json, post_json, problem, read};
use reasonable_service::runtime::RuntimeSettings;
use reasonable_service::server::ServerSettings;
use reasonable_service::store::Location;
use reqwest::multipart::{Form, Part};
use serde_json::{Value, json};

const DRIVER_WITH_A_TYPO: &str = "stakeholder driver \"the driver\" {\n    param d_th = 12 m\n    reason efficiency \"time efficiency\" =\n        if goal_distanse < d_th then 0.5 else 1\n    score = product(efficiency)\n}\n";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_documents_are_422_with_located_diagnostics() {
    let server = TestServer::start().await;
    let http = client();
    let runs = server.url("/v1/runs");

    // Malformed TOML: the scenario's diagnostic carries the line and column.
    let body = json!({ "scenario": "[time]\ndt_s = = 0.1\n" });
    let p = problem(
        http.post(&runs).json(&body).send().await.unwrap(),
        422,
        "invalid-scenario",
    )
    .await;
    let d = &p["diagnostics"][0];
    assert_eq!(
        (d["file"].as_str(), d["line"].as_u64()),
        (Some("scenario.toml"), Some(2))
    );
    assert!(d["column"].as_u64().unwrap() >= 1);
    assert_eq!(d["code"], "S0001");
    assert!(
        d["rendered"].as_str().unwrap().contains("dt_s = = 0.1"),
        "{d}"
    );

    // Out-of-range values: every one, at its key.
    let body = json!({ "scenario": "[time]\ndt_s = 0.0\nlimit_s = -1\n" });
    let p = problem(
        http.post(&runs).json(&body).send().await.unwrap(),
        422,
        "invalid-scenario",
    )
    .await;
    let lines: Vec<u64> = p["diagnostics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["line"].as_u64().unwrap())
        .collect();
    assert_eq!(lines, [2, 3]);

    // A DSL error, sent by multipart: line, column, message and a "did you mean".
    let form = Form::new()
        .part(
            "scenario",
            Part::text(read("scenarios/cyclist_overtake.toml")).file_name("s.toml"),
        )
        .part(
            "stakeholders",
            Part::text(DRIVER_WITH_A_TYPO).file_name("driver.reasons"),
        );
    let p = problem(
        http.post(&runs).multipart(form).send().await.unwrap(),
        422,
        "invalid-stakeholders",
    )
    .await;
    let d = &p["diagnostics"][0];
    assert_eq!(d["file"], "driver.reasons");
    assert_eq!(
        (d["line"].as_u64(), d["column"].as_u64()),
        (Some(4), Some(12)),
        "{d}"
    );
    assert_eq!(d["severity"], "error");
    assert!(
        d["message"].as_str().unwrap().contains("goal_distanse"),
        "{d}"
    );
    assert!(d["hint"].as_str().unwrap().contains("goal_distance"), "{d}");

    // The same by JSON.
    let body = json!({
        "scenario": "",
        "stakeholders": [{ "name": "driver.reasons", "text": DRIVER_WITH_A_TYPO }],
    });
    let p = problem(
        http.post(&runs).json(&body).send().await.unwrap(),
        422,
        "invalid-stakeholders",
    )
    .await;
    assert_eq!(p["diagnostics"][0]["line"], 4);

    // A stakeholder file that is not UTF-8.
    let form = Form::new().part("scenario", Part::text("")).part(
        "stakeholders",
        Part::bytes(vec![b'a', 0xFF, b'\n']).file_name("bin.reasons"),
    );
    let p = problem(
        http.post(&runs).multipart(form).send().await.unwrap(),
        422,
        "invalid-stakeholders",
    )
    .await;
    assert_eq!(p["diagnostics"][0]["code"], "E0002");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_requests_are_400_413_415_or_422() {
    let server = TestServer::start_with(
        &Location::Memory,
        RuntimeSettings::default(),
        ServerSettings {
            max_body_bytes: 64 * 1024,
            ..ServerSettings::default()
        },
    )
    .await;
    let http = client();
    let runs = server.url("/v1/runs");

    // Not JSON: 400 with where.
    let r = http
        .post(&runs)
        .header("content-type", "application/json")
        .body("{\"scenario\": ")
        .send()
        .await
        .unwrap();
    let p = problem(r, 400, "malformed-request").await;
    assert!(
        p["detail"].as_str().unwrap().contains("line 1 column"),
        "{p}"
    );
    // JSON of the wrong shape: 422.
    let p = problem(
        http.post(&runs)
            .json(&json!({ "scenario": "", "colour": 1 }))
            .send()
            .await
            .unwrap(),
        422,
        "invalid-request",
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("colour"), "{p}");
    let p = problem(
        http.post(&runs)
            .json(&json!({ "stakeholders": [] }))
            .send()
            .await
            .unwrap(),
        422,
        "invalid-request",
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("scenario"), "{p}");
    // Bad field values: 422 with each field.
    let p = problem(
        http.post(&runs)
            .json(&json!({ "scenario": "", "pace": 0 }))
            .send()
            .await
            .unwrap(),
        422,
        "invalid-request",
    )
    .await;
    assert_eq!(p["errors"][0]["key"], "pace");
    let form = Form::new()
        .text("scenario", "")
        .text("mode", "fast")
        .text("colour", "red");
    let p = problem(
        http.post(&runs).multipart(form).send().await.unwrap(),
        422,
        "invalid-request",
    )
    .await;
    let keys: Vec<&str> = p["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["key"].as_str().unwrap())
        .collect();
    assert_eq!(keys, ["mode", "colour"]);
    // A multipart form without its scenario.
    let form = Form::new().text("mode", "baseline");
    problem(
        http.post(&runs).multipart(form).send().await.unwrap(),
        422,
        "invalid-request",
    )
    .await;
    // Too long a run for the server.
    let body = json!({ "scenario": "[time]\ndt_s = 0.001\nlimit_s = 3600\n" });
    let p = problem(
        http.post(&runs).json(&body).send().await.unwrap(),
        422,
        "invalid-scenario",
    )
    .await;
    assert_eq!(p["errors"][0]["key"], "time.limit_s");

    // Oversize body: 413, by JSON and by multipart.
    let big = "#".repeat(100 * 1024);
    let r = http
        .post(&runs)
        .json(&json!({ "scenario": big }))
        .send()
        .await
        .unwrap();
    let p = problem(r, 413, "payload-too-large").await;
    assert!(p["detail"].as_str().unwrap().contains("65536"), "{p}");
    let form = Form::new().part("scenario", Part::text(big.clone()).file_name("big.toml"));
    problem(
        http.post(&runs).multipart(form).send().await.unwrap(),
        413,
        "payload-too-large",
    )
    .await;
    let evaluate = server.url("/v1/evaluate");
    problem(
        http.post(&evaluate)
            .json(&json!({ "scenario": big, "trajectory": [] }))
            .send()
            .await
            .unwrap(),
        413,
        "payload-too-large",
    )
    .await;

    // Unsupported content types: 415.
    let r = http
        .post(&runs)
        .header("content-type", "text/plain")
        .body("hello")
        .send()
        .await
        .unwrap();
    let p = problem(r, 415, "unsupported-media-type").await;
    assert!(p["detail"].as_str().unwrap().contains("text/plain"), "{p}");
    problem(
        http.post(&runs).send().await.unwrap(),
        415,
        "unsupported-media-type",
    )
    .await;
    let form = Form::new().text("trajectory", "[]");
    problem(
        http.post(&evaluate).multipart(form).send().await.unwrap(),
        415,
        "unsupported-media-type",
    )
    .await;
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_runs_paths_and_methods() {
    let server = TestServer::start().await;
    let http = client();
    for path in [
        "/v1/runs/999",
        "/v1/runs/999/steps",
        "/v1/runs/999/events",
        "/v1/runs/999/replans",
        "/v1/runs/999/replans/1",
        "/v1/runs/999/explain?t=1",
        "/v1/runs/not-a-number",
        "/v1/nothing",
    ] {
        let p = problem(
            http.get(server.url(path)).send().await.unwrap(),
            404,
            "not-found",
        )
        .await;
        if path.contains("999") {
            assert_eq!(p["detail"], "no run has id 999", "{path}");
        }
    }
    problem(
        http.delete(server.url("/v1/runs/999"))
            .send()
            .await
            .unwrap(),
        404,
        "not-found",
    )
    .await;
    let r = http.put(server.url("/v1/runs")).send().await.unwrap();
    assert_eq!(r.headers()["allow"], "GET, POST");
    problem(r, 405, "method-not-allowed").await;
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn errors_about_a_runs_parts() {
    let server = TestServer::start().await;
    let http = client();
    let body = json!({ "scenario": "[time]\nlimit_s = 2.0\n" });
    let created = post_json(&http, server.url("/v1/runs"), &body).await;
    let run = server.url(&format!("/v1/runs/{}", created["id"]));
    crate::support::wait_ended(&http, &run).await;

    let p = problem(
        http.get(format!("{run}/replans/1")).send().await.unwrap(),
        404,
        "not-found",
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("no replan 1"), "{p}");
    problem(
        http.get(format!("{run}/replans/x")).send().await.unwrap(),
        404,
        "not-found",
    )
    .await;
    // explain: `t` missing or not a number (400), a bad horizon (422); a `t` outside the
    // recorded run is explained at the nearest step (the schema allows any number: it was
    // 422 until the contract had to accept every schema-valid request).
    problem(
        http.get(format!("{run}/explain")).send().await.unwrap(),
        400,
        "malformed-request",
    )
    .await;
    problem(
        http.get(format!("{run}/explain?t=soon"))
            .send()
            .await
            .unwrap(),
        400,
        "malformed-request",
    )
    .await;
    for (t, nearest) in [("99", 2.0), ("-5", 0.0)] {
        let r = http
            .get(format!("{run}/explain?t={t}"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "t = {t}");
        let e: Value = r.json().await.unwrap();
        assert_eq!(e["requested_t_s"], t.parse::<f64>().unwrap(), "{e}");
        let t_s = e["t_s"].as_f64().unwrap();
        assert!(
            (t_s - nearest).abs() < 0.15,
            "t = {t}: explained at {t_s} s"
        );
    }
    problem(
        http.get(format!("{run}/explain?t=1&horizon_s=0"))
            .send()
            .await
            .unwrap(),
        422,
        "invalid-request",
    )
    .await;
    // steps: a reversed range holds no step (an empty page, as the query would give: it
    // was 422 until the contract had to accept every schema-valid request), an
    // unacceptable representation (406).
    let r = http
        .get(format!("{run}/steps?from_s=2&to_s=1"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let page: Value = r.json().await.unwrap();
    assert_eq!(page["count"], 0, "{page}");
    assert_eq!(page["steps"], serde_json::json!([]), "{page}");
    let r = http
        .get(format!("{run}/steps"))
        .header("accept", "text/html")
        .send()
        .await
        .unwrap();
    problem(r, 406, "not-acceptable").await;
    // events: a bad Last-Event-ID.
    let r = http
        .get(format!("{run}/events"))
        .header("last-event-id", "abc")
        .send()
        .await
        .unwrap();
    problem(r, 400, "malformed-request").await;
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn at_capacity_a_run_is_refused_with_retry_after() {
    let server = TestServer::start_with(
        &Location::Memory,
        RuntimeSettings {
            max_runs: 1,
            ..RuntimeSettings::default()
        },
        ServerSettings::default(),
    )
    .await;
    let http = client();
    let slow = json!({ "scenario": read("scenarios/cyclist_overtake.toml"), "pace": 5 });
    let r = http
        .post(server.url("/v1/runs"))
        .json(&slow)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let id = r.json::<Value>().await.unwrap()["id"].clone();
    let r = http
        .post(server.url("/v1/runs"))
        .json(&slow)
        .send()
        .await
        .unwrap();
    let retry: u64 = r.headers()["retry-after"]
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    // The 60 s limit at 5x: a slot frees within 12 s.
    assert!((1..=12).contains(&retry), "Retry-After: {retry}");
    problem(r, 503, "at-capacity").await;
    let health = get_json(&http, server.url("/healthz")).await;
    assert_eq!(
        (
            health["runs_executing"].as_u64(),
            health["max_runs"].as_u64()
        ),
        (Some(1), Some(1))
    );
    let r = http
        .post(server.url(&format!("/v1/runs/{id}/cancel")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    server.stop().await;
}
