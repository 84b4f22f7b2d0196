//! Contract tests of the endpoints that run no closed loop: checking stakeholder files and
//! scoring an external trajectory, plus the service endpoints.

use crate::support::{TestServer, client, get_json, post_json, read};
use reqwest::multipart::{Form, Part};
use serde_json::{Value, json};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn check_reports_stakeholders_or_every_diagnostic() {
    let server = TestServer::start().await;
    let http = client();
    let url = server.url("/v1/stakeholders/check");
    let form = Form::new()
        .part(
            "stakeholders",
            Part::text(read("stakeholders/driver.reasons")).file_name("driver.reasons"),
        )
        .part(
            "stakeholders",
            Part::text(read("stakeholders/cyclist.reasons")).file_name("cyclist.reasons"),
        );
    let report: Value = http
        .post(&url)
        .multipart(form)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(report["ok"], true, "{report}");
    assert_eq!(report["errors"], 0);
    let names: Vec<&str> = report["stakeholders"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["driver", "cyclist"]);
    assert_eq!(report["stakeholders"][0]["threshold"], 0.7);

    // Two errors in one file, both reported, located, with hints: still a 200 (the check ran).
    let text =
        "stakeholder a \"A\" {\n    reason r \"R\" = vru_distanse\n    score = product(r, q)\n}\n";
    let body = json!({ "stakeholders": [{ "name": "a.reasons", "text": text }] });
    let r = http.post(&url).json(&body).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let report: Value = r.json().await.unwrap();
    assert_eq!(report["ok"], false);
    assert!(report["errors"].as_u64().unwrap() >= 2, "{report}");
    let located: Vec<(u64, u64)> = report["diagnostics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| (d["line"].as_u64().unwrap(), d["column"].as_u64().unwrap()))
        .collect();
    assert!(located.contains(&(2, 20)), "{located:?}");
    assert!(report["stakeholders"].as_array().unwrap().is_empty());

    // Nothing to check: 422.
    let r = http
        .post(&url)
        .json(&json!({ "stakeholders": [] }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    let form = Form::new().text("scenario", "");
    let r = http.post(&url).multipart(form).send().await.unwrap();
    assert_eq!(r.status(), 422);
    server.stop().await;
}

/// The ego following the cyclist 9.7 m behind, both at 5 km/h, for `seconds`: the paper's
/// baseline situation, from "another planner".
fn following(seconds: f64) -> Vec<Value> {
    let v = 5.0 / 3.6;
    let n = (seconds / 0.1).round() as usize;
    (0..=n)
        .map(|i| {
            let t = i as f64 * 0.1;
            json!({
                "t_s": t,
                "ego": { "x_m": 2.0, "y_m": -22.0 + v * t, "heading_rad": std::f64::consts::FRAC_PI_2, "speed_mps": v },
                "vru": { "x_m": 2.0, "y_m": -12.3 + v * t, "heading_rad": std::f64::consts::FRAC_PI_2, "speed_mps": v },
            })
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn evaluate_scores_an_external_trajectory_and_finds_the_replan() {
    let server = TestServer::start().await;
    let http = client();
    let url = server.url("/v1/evaluate");
    let trajectory = following(15.0);
    let r = http
        .post(&url)
        .json(&json!({ "trajectory": trajectory }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let e: Value = r.json().await.unwrap();
    assert_eq!(e["steps"].as_array().unwrap().len(), trajectory.len());
    assert_eq!(
        e["notes"].as_array().unwrap().len(),
        2,
        "defaults said: {}",
        e["notes"]
    );
    let replan = &e["replans"][0];
    assert_eq!(replan["stakeholder"], "driver", "{e}");
    // Following within 12 m, the driver's time efficiency decays after 10 s and crosses 0.7
    // about 1.8 s later (e^(-0.2 x 1.8) = 0.70).
    let t = replan["t_s"].as_f64().unwrap();
    assert!((11.4..=12.2).contains(&t), "would replan at {t} s");
    assert_eq!(
        e["steps"][replan["step"].as_u64().unwrap() as usize]["decision"],
        "replan"
    );
    assert!(e["min_score"]["driver"].as_f64().unwrap() < 0.7);

    // With explicit files: a driver with a longer tolerance does not trigger in 15 s.
    let patient = read("stakeholders/driver.reasons").replace("t_th = 10 s", "t_th = 30 s");
    assert_ne!(
        patient,
        read("stakeholders/driver.reasons"),
        "the parameter is in the file"
    );
    let body = json!({
        "scenario": read("scenarios/cyclist_overtake.toml"),
        "stakeholders": [{ "name": "driver.reasons", "text": patient }],
        "trajectory": trajectory,
    });
    let e = post_json(&http, &url, &body).await;
    assert!(
        e["replans"].as_array().unwrap().is_empty(),
        "{}",
        e["replans"]
    );
    assert!(e["notes"].as_array().unwrap().is_empty());

    // A bad trajectory is 422, naming the point.
    let mut bad = following(1.0);
    bad[3]["t_s"] = json!(0.1);
    let r = http
        .post(&url)
        .json(&json!({ "trajectory": bad }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    let p: Value = r.json().await.unwrap();
    assert!(p["detail"].as_str().unwrap().contains("point 3"), "{p}");
    let r = http
        .post(&url)
        .json(&json!({ "trajectory": [] }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    // An unknown field in a point is 422 too.
    let mut odd = following(0.2);
    odd[0]["ego"]["yaw"] = json!(0.0);
    let r = http
        .post(&url)
        .json(&json!({ "trajectory": odd }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_service_endpoints() {
    let server = TestServer::start().await;
    let http = client();
    let health = get_json(&http, server.url("/healthz")).await;
    assert_eq!(health["status"], "ok");
    let spec = http.get(server.url("/openapi.json")).send().await.unwrap();
    assert_eq!(spec.headers()["content-type"], "application/json");
    let spec: Value = spec.json().await.unwrap();
    assert!(spec["paths"]["/v1/runs/{id}/events"]["get"].is_object());
    let docs = http.get(server.url("/docs")).send().await.unwrap();
    assert_eq!(docs.headers()["content-type"], "text/html; charset=utf-8");
    // A CSP that allows no inline script; the page's script is a file of its own.
    let csp = docs.headers()["content-security-policy"]
        .to_str()
        .unwrap()
        .to_owned();
    assert!(
        csp.contains("script-src 'self'") && !csp.contains("unsafe-inline"),
        "{csp}"
    );
    let page = docs.text().await.unwrap();
    assert!(page.contains("problem-invalid-stakeholders"));
    let script = http.get(server.url("/docs/docs.js")).send().await.unwrap();
    assert_eq!(script.status(), 200);
    assert!(
        script
            .text()
            .await
            .unwrap()
            .contains("fetch(\"/openapi.json\")")
    );
    // `GET /` is the dashboard (tests/dashboard_*.rs test it).
    let root = http.get(server.url("/")).send().await.unwrap();
    assert_eq!(root.status(), 200);
    assert_eq!(root.headers()["content-type"], "text/html; charset=utf-8");
    server.stop().await;
}
