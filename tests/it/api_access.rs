//! Who may act: with tokens every write needs one (401 without), reads too under
//! `--auth-reads` (the dashboard's session cookie, set `HttpOnly` by the server for a token,
//! is accepted for reads, never for writes); a
//! browser's cross-site write is 403; a `Host` that is not the server's is 421 (DNS
//! rebinding). The contract tests themselves run with a token too: `.ci/run` sets
//! `REASONABLE_TEST_TOKEN` for a second pass of `api_*`.

use crate::support::{TestServer, problem, read};
use reasonable_service::runtime::RuntimeSettings;
use reasonable_service::server::{AccessSettings, ServerSettings};
use reasonable_service::store::Location;
use reqwest::multipart::{Form, Part};
use serde_json::json;

const TOKEN: &str = "test-token-0123456789abcdef";

async fn server(auth_reads: bool) -> TestServer {
    TestServer::start_with(
        &Location::Memory,
        RuntimeSettings::default(),
        ServerSettings {
            access: AccessSettings {
                tokens: vec![TOKEN.to_owned()],
                auth_reads,
                ..AccessSettings::default()
            },
            ..ServerSettings::default()
        },
    )
    .await
}

/// A client that sends no token (the support client may send the test token).
fn bare() -> reqwest::Client {
    reqwest::Client::new()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_a_token_every_write_is_401_and_with_it_it_works() {
    let server = server(false).await;
    let http = bare();
    let run = json!({ "scenario": "[time]\nlimit_s = 1\n" });
    let check = json!({ "stakeholders": [{ "name": "d.reasons", "text": read("stakeholders/driver.reasons") }] });
    let evaluate = json!({ "trajectory": [{ "t_s": 0.0,
        "ego": { "x_m": 2, "y_m": -22, "heading_rad": std::f64::consts::FRAC_PI_2, "speed_mps": 1.389 },
        "vru": { "x_m": 2, "y_m": -12, "heading_rad": std::f64::consts::FRAC_PI_2, "speed_mps": 1.389 } }] });
    let writes = [
        http.post(server.url("/v1/runs")).json(&run),
        http.post(server.url("/v1/stakeholders/check")).json(&check),
        http.post(server.url("/v1/evaluate")).json(&evaluate),
        http.post(server.url("/v1/runs/1/cancel")),
        http.delete(server.url("/v1/runs/1")),
    ];
    for (i, write) in writes.into_iter().enumerate() {
        let r = write.send().await.unwrap();
        assert_eq!(r.headers()["www-authenticate"], "Bearer", "write {i}");
        problem(r, 401, "unauthorized").await;
    }
    // A wrong token, and a session cookie (accepted for reads only), are refused for writes.
    let session = open_session(&server).await;
    let r = http
        .post(server.url("/v1/runs"))
        .bearer_auth("not-the-token-0123456789")
        .json(&run)
        .send()
        .await
        .unwrap();
    problem(r, 401, "unauthorized").await;
    let r = http
        .post(server.url("/v1/runs"))
        .header("cookie", session.clone())
        .json(&run)
        .send()
        .await
        .unwrap();
    problem(r, 401, "unauthorized").await;
    // Reads are open by default; with the token the write works.
    assert_eq!(
        http.get(server.url("/v1/runs"))
            .send()
            .await
            .unwrap()
            .status(),
        200
    );
    let r = http
        .post(server.url("/v1/runs"))
        .bearer_auth(TOKEN)
        .json(&run)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    server.stop().await;
}

/// `POST /dashboard/session` with the token: the `Cookie` header its `Set-Cookie` makes.
async fn open_session(server: &TestServer) -> String {
    let r = bare()
        .post(server.url("/dashboard/session"))
        .bearer_auth(TOKEN)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    let set = r.headers()["set-cookie"].to_str().unwrap().to_owned();
    // Set by the server, out of reach of any page's script, and never the token itself.
    for attribute in ["HttpOnly", "SameSite=Strict", "Path=/"] {
        assert!(set.contains(attribute), "{set}");
    }
    assert!(!set.contains(TOKEN), "{set}");
    set.split(';').next().unwrap().to_owned()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_auth_reads_run_data_needs_the_token_or_the_dashboards_session() {
    let server = server(true).await;
    let http = bare();
    problem(
        http.get(server.url("/v1/runs")).send().await.unwrap(),
        401,
        "unauthorized",
    )
    .await;
    let ok = http
        .get(server.url("/v1/runs"))
        .bearer_auth(TOKEN)
        .send()
        .await
        .unwrap();
    assert_eq!(ok.status(), 200);
    // The old script-set cookie holding the token is no longer a way in.
    let r = http
        .get(server.url("/v1/runs"))
        .header("cookie", format!("reasonable_token={TOKEN}"))
        .send()
        .await
        .unwrap();
    problem(r, 401, "unauthorized").await;
    // Opening a session needs the token (it is a write).
    let r = http
        .post(server.url("/dashboard/session"))
        .send()
        .await
        .unwrap();
    problem(r, 401, "unauthorized").await;
    let session = open_session(&server).await;
    let cookie = http
        .get(server.url("/v1/runs"))
        .header("cookie", format!("theme=dark; {session}"))
        .send()
        .await
        .unwrap();
    assert_eq!(cookie.status(), 200);
    // A made-up session id is refused; an ended session no longer reads.
    let r = http
        .get(server.url("/v1/runs"))
        .header("cookie", format!("reasonable_session={}", "0".repeat(64)))
        .send()
        .await
        .unwrap();
    problem(r, 401, "unauthorized").await;
    let r = http
        .delete(server.url("/dashboard/session"))
        .bearer_auth(TOKEN)
        .header("cookie", session.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    assert!(
        r.headers()["set-cookie"]
            .to_str()
            .unwrap()
            .contains("Max-Age=0")
    );
    let r = http
        .get(server.url("/v1/runs"))
        .header("cookie", session)
        .send()
        .await
        .unwrap();
    problem(r, 401, "unauthorized").await;
    // The page, its files, the docs and the health check hold no run data: public.
    for path in [
        "/",
        "/dashboard/app.js",
        "/docs",
        "/docs/docs.js",
        "/openapi.json",
        "/healthz",
    ] {
        assert_eq!(
            http.get(server.url(path)).send().await.unwrap().status(),
            200,
            "{path}"
        );
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cross_site_form_post_is_403_and_a_foreign_host_is_421() {
    // No tokens: the browser checks hold by themselves.
    let server = TestServer::start().await;
    let http = bare();
    let form = || {
        Form::new().part(
            "scenario",
            Part::text("[time]\nlimit_s = 1\n").file_name("s.toml"),
        )
    };
    // A page on another site posting a form to the loopback server.
    let r = http
        .post(server.url("/v1/runs"))
        .header("origin", "http://evil.example")
        .multipart(form())
        .send()
        .await
        .unwrap();
    problem(r, 403, "cross-site").await;
    let r = http
        .post(server.url("/v1/runs"))
        .header("sec-fetch-site", "cross-site")
        .multipart(form())
        .send()
        .await
        .unwrap();
    problem(r, 403, "cross-site").await;
    let r = http
        .delete(server.url("/v1/runs/1"))
        .header("origin", "null")
        .send()
        .await
        .unwrap();
    problem(r, 403, "cross-site").await;
    // The same page's own origin (the dashboard) is fine.
    let host = server.base.trim_start_matches("http://").to_owned();
    let r = http
        .post(server.url("/v1/runs"))
        .header("origin", format!("http://{host}"))
        .header("sec-fetch-site", "same-origin")
        .multipart(form())
        .send()
        .await
        .unwrap();
    let status = r.status();
    // (201, or 401 when the contract tests run with REASONABLE_TEST_TOKEN.)
    assert!(status == 201 || status == 401, "{status}");
    // DNS rebinding: evil.example resolving to 127.0.0.1 reaches the port with its own Host.
    let port = host.rsplit(':').next().unwrap();
    for path in ["/v1/runs", "/v1/runs/1/events", "/healthz"] {
        let r = http
            .get(server.url(path))
            .header("host", format!("evil.example:{port}"))
            .send()
            .await
            .unwrap();
        problem(r, 421, "host-not-allowed").await;
    }
    let r = http
        .get(server.url("/healthz"))
        .header("host", format!("localhost:{port}"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    server.stop().await;
}
