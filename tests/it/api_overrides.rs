//! `overrides` of `POST /v1/runs` against the real server on a socket, with reqwest: the
//! same rules and diagnostics as `reasonable run --set`, recorded in the run's summary and
//! used by its explanations, and bounded by `--max-overrides` and `--max-override-bytes`.

use crate::support::{TestServer, client, get_json, read, wait_ended};
use reasonable_service::limits::Limits;
use reasonable_service::runtime::RuntimeSettings;
use reasonable_service::server::ServerSettings;
use reasonable_service::store::Location;
use reqwest::multipart::{Form, Part};
use serde_json::{Value, json};

/// The paper's scenario with a 25 s limit (the replan is at about 10 s).
fn scenario() -> String {
    read("scenarios/cyclist_overtake.toml").replace("limit_s = 60.0", "limit_s = 25.0")
}

async fn create(http: &reqwest::Client, server: &TestServer, body: &Value) -> (u16, Value) {
    let response = http
        .post(server.url("/v1/runs"))
        .json(body)
        .send()
        .await
        .unwrap();
    let status = response.status().as_u16();
    let content_type = response
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_owned());
    let body: Value = response.json().await.unwrap();
    if status >= 400 {
        assert_eq!(
            content_type.as_deref(),
            Some("application/problem+json"),
            "{body}"
        );
    }
    (status, body)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn overrides_change_the_run_and_are_recorded_in_its_summary() {
    let server = TestServer::start().await;
    let http = client();
    let (status, base) = create(&http, &server, &json!({"scenario": scenario()})).await;
    assert_eq!(status, 201, "{base}");
    let (status, set) = create(
        &http,
        &server,
        &json!({
            "scenario": scenario(),
            "overrides": [
                "driver.t_th=8s",
                {"key": "agents.c1.speed_kmh", "value": 7},
                {"key": "noise.seed", "value": "3"},
            ],
        }),
    )
    .await;
    assert_eq!(status, 201, "{set}");
    let base = wait_ended(&http, &server.url(&format!("/v1/runs/{}", base["id"]))).await;
    let set_url = server.url(&format!("/v1/runs/{}", set["id"]));
    let set = wait_ended(&http, &set_url).await;
    assert!(base["summary"].get("overrides").is_none(), "{base}");
    assert!(base["summary"].get("noise_seed").is_none(), "{base}");
    assert_eq!(
        set["summary"]["overrides"],
        json!([
            {"key": "driver.t_th", "value": "8s"},
            {"key": "agents.c1.speed_kmh", "value": "7"},
            {"key": "noise.seed", "value": "3"},
        ])
    );
    // A `[noise]` made by an override: the run records its seed.
    assert_eq!(set["summary"]["noise_seed"], 3);
    // The driver runs out of patience 2 s earlier, as with `--set`.
    let t = |run: &Value| {
        run["summary"]["replans"][0]["t_s"]
            .as_f64()
            .expect("a replan")
    };
    assert!(t(&set) < t(&base) - 1.5, "{} vs {}", t(&set), t(&base));
    // Explanations rebuild the stakeholders with the overrides: at 5 s the overridden
    // driver's timer is projected to run out about when the run did replan, 2 s before the
    // paper driver's.
    let crossing = |why: &Value| {
        assert_eq!(why["why_not"]["nearest"], "driver", "{why}");
        why["why_not"]["would_cross_at_s"]
            .as_f64()
            .expect("a crossing")
    };
    let base_url = server.url(&format!("/v1/runs/{}", base["id"]));
    let early_base = crossing(&get_json(&http, format!("{base_url}/explain?t=5")).await);
    let early_set = crossing(&get_json(&http, format!("{set_url}/explain?t=5")).await);
    assert!(
        early_set < early_base - 1.5 && (early_set - t(&set)).abs() < 1.5,
        "projected {early_set} s (replanned at {} s) vs {early_base} s",
        t(&set)
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_bad_override_is_located_and_listed_in_one_problem() {
    let server = TestServer::start().await;
    let http = client();
    let (status, problem) = create(
        &http,
        &server,
        &json!({
            "scenario": scenario(),
            "overrides": [
                "time.limt_s=30",
                {"key": "driver.t_th", "value": "8m"},
                "time.dt_s=3",
                "oops",
                {"key": "noise.perception.position_m", "value": -1},
            ],
        }),
    )
    .await;
    assert_eq!(status, 422, "{problem}");
    assert_eq!(
        problem["type"], "/docs#problem-invalid-overrides",
        "{problem}"
    );
    assert_eq!(problem["detail"], "5 errors in the overrides", "{problem}");
    let found: Vec<(String, String, u64, u64)> = problem["diagnostics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| {
            (
                d["file"].as_str().unwrap().to_owned(),
                d["code"].as_str().unwrap().to_owned(),
                d["line"].as_u64().unwrap(),
                d["column"].as_u64().unwrap(),
            )
        })
        .collect();
    let expected: Vec<(String, String, u64, u64)> = [
        ("overrides[0]", "S0002", 1, 1),
        ("overrides[1]", "S0004", 1, 13),
        ("overrides[2]", "S0003", 1, 11),
        ("overrides[3]", "S0002", 1, 1),
        ("overrides[4]", "S0003", 1, 29),
    ]
    .iter()
    .map(|(f, c, l, col)| ((*f).to_owned(), (*c).to_owned(), *l, *col))
    .collect();
    assert_eq!(found, expected, "{problem:#}");
    let text = problem.to_string();
    for expected in [
        "unknown scenario key `time.limt_s`",
        "did you mean `limit_s`?",
        "`time.dt_s`: 3 is out of range",
        "`oops` is not KEY=VALUE",
        "`noise.perception.position_m`: -1 is out of range",
    ] {
        assert!(
            text.contains(expected),
            "missing {expected:?} in {problem:#}"
        );
    }
    // Nothing was started.
    let runs = get_json(&http, server.url("/v1/runs")).await;
    assert_eq!(runs["runs"], json!([]));

    // The multipart form takes the same, one part per override.
    let form = Form::new()
        .part(
            "scenario",
            Part::text(scenario()).file_name("scenario.toml"),
        )
        .text("overrides", "agents.c9.speed_kmh=3")
        .text("overrides", "driver.t_th=8s");
    let response = http
        .post(server.url("/v1/runs"))
        .multipart(form)
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 422);
    let problem: Value = response.json().await.unwrap();
    assert_eq!(problem["diagnostics"].as_array().unwrap().len(), 1);
    assert_eq!(problem["diagnostics"][0]["file"], "overrides[0]");
    assert!(
        problem["diagnostics"][0]["message"]
            .as_str()
            .unwrap()
            .contains("no such agent"),
        "{problem}"
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_number_and_length_of_overrides_are_bounded() {
    let settings = RuntimeSettings {
        limits: Limits {
            max_overrides: 3,
            max_override_bytes: 32,
            ..Limits::default()
        },
        ..RuntimeSettings::default()
    };
    let server =
        TestServer::start_with(&Location::Memory, settings, ServerSettings::default()).await;
    let http = client();
    let many: Vec<String> = (0..4).map(|i| format!("time.limit_s={}", 20 + i)).collect();
    let (status, problem) = create(
        &http,
        &server,
        &json!({"scenario": scenario(), "overrides": many}),
    )
    .await;
    assert_eq!(status, 422, "{problem}");
    assert_eq!(problem["type"], "/docs#problem-limit-exceeded");
    assert_eq!(
        problem["limit"],
        json!({"name": "max_overrides", "value": 3, "actual": 4}),
        "{problem}"
    );
    let long = format!("scenario.description={}", "x".repeat(40));
    let (status, problem) = create(
        &http,
        &server,
        &json!({"scenario": scenario(), "overrides": ["time.limit_s=20", long]}),
    )
    .await;
    assert_eq!(status, 422, "{problem}");
    assert_eq!(problem["limit"]["name"], "max_override_bytes", "{problem}");
    assert_eq!(problem["limit"]["actual"], 61, "{problem}");
    // Within the bounds: accepted.
    let (status, created) = create(
        &http,
        &server,
        &json!({"scenario": scenario(), "overrides": ["time.limit_s=5"]}),
    )
    .await;
    assert_eq!(status, 201, "{created}");
    server.stop().await;
}
