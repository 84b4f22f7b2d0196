//! Shared by the contract tests: a real server on a free port, and a small SSE client.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use futures::StreamExt;
use reasonable_service::runtime::{Runtime, RuntimeSettings};
use reasonable_service::server::{AppState, ServerSettings, serve};
use reasonable_service::store::{Location, Store};
use serde_json::Value;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

/// An external program a test needs (Chromium, curl): the first of `candidates` that is a
/// file, or `None` with a plain "skipped" line on stderr. Under `REASONABLE_REQUIRE_TOOLS=1`
/// (set by `.ci/run`) a missing tool fails the test instead, so CI never skips silently.
/// A candidate without a `/` is looked up on the PATH.
pub(crate) fn external_tool(test: &str, candidates: &[&str], install: &str) -> Option<PathBuf> {
    let path_dirs: Vec<PathBuf> = std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).collect())
        .unwrap_or_default();
    let found = candidates
        .iter()
        .flat_map(|c| {
            if c.contains('/') {
                vec![PathBuf::from(c)]
            } else {
                path_dirs.iter().map(|d| d.join(c)).collect()
            }
        })
        .find(|p| p.is_file());
    if found.is_none() {
        skipped(
            test,
            &format!("{} not found ({install})", candidates.join(" or ")),
        );
    }
    found
}

/// Says that `test` is skipped for want of `what` (a tool, a database, a cluster), or fails
/// it under `REASONABLE_REQUIRE_TOOLS=1`, so that CI never skips silently.
pub(crate) fn skipped(test: &str, what: &str) {
    let message = format!("{test}: skipped, {what}");
    assert!(
        std::env::var_os("REASONABLE_REQUIRE_TOOLS").is_none_or(|v| v != "1"),
        "{message}; REASONABLE_REQUIRE_TOOLS=1 requires it"
    );
    eprintln!("{message}");
}

/// `curl` and `sh`, for the tests that run the docs' shell examples.
pub(crate) fn curl_and_sh(test: &str) -> bool {
    let install = "run `bash scripts/setup.sh`, which installs it";
    external_tool(test, &["curl"], install).is_some()
        && external_tool(test, &["sh"], install).is_some()
}

/// The repository root (the curl examples and file uploads are relative to it).
pub(crate) fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

pub(crate) fn read(path: &str) -> String {
    std::fs::read_to_string(repo().join(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

pub(crate) struct TestServer {
    pub base: String,
    stop: Option<oneshot::Sender<()>>,
    task: Option<JoinHandle<std::io::Result<()>>>,
}

impl TestServer {
    pub(crate) async fn start() -> TestServer {
        TestServer::start_with(
            &Location::Memory,
            RuntimeSettings::default(),
            ServerSettings::default(),
        )
        .await
    }

    pub(crate) async fn start_with(
        location: &Location,
        runtime: RuntimeSettings,
        server: ServerSettings,
    ) -> TestServer {
        let store = Store::open(location).unwrap();
        let (runtime, _) = Runtime::new(Arc::new(store), runtime).unwrap();
        let mut server = server;
        if let Some(token) = test_token().filter(|_| server.access.tokens.is_empty()) {
            server.access.tokens = vec![token];
        }
        let state = AppState::new(runtime, server).unwrap();
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let base = format!("http://{}", listener.local_addr().unwrap());
        let (stop, stopped) = oneshot::channel::<()>();
        let task = tokio::spawn(serve(
            listener,
            state,
            async move {
                let _ = stopped.await;
            },
            Duration::from_secs(10),
        ));
        TestServer {
            base,
            stop: Some(stop),
            task: Some(task),
        }
    }

    pub(crate) fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    /// Graceful shutdown, as on SIGTERM.
    pub(crate) async fn stop(mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(task) = self.task.take() {
            tokio::time::timeout(Duration::from_secs(20), task)
                .await
                .expect("the server stops within 20 s")
                .unwrap()
                .unwrap();
        }
    }
}

/// `REASONABLE_TEST_TOKEN`: the contract tests run against servers with this token, and
/// their client sends it (`.ci/run` runs them so once more; the token's own tests are in
/// `api_access.rs`).
pub(crate) fn test_token() -> Option<String> {
    std::env::var("REASONABLE_TEST_TOKEN")
        .ok()
        .filter(|t| !t.is_empty())
}

pub(crate) fn client() -> reqwest::Client {
    let mut headers = reqwest::header::HeaderMap::new();
    if let Some(token) = test_token() {
        headers.insert(
            reqwest::header::AUTHORIZATION,
            format!("Bearer {token}").parse().unwrap(),
        );
    }
    reqwest::Client::builder()
        .timeout(Duration::from_secs(60))
        .default_headers(headers)
        .build()
        .unwrap()
}

/// A client for streams that last as long as their run does (many runs on a loaded
/// machine): no bound on the whole response, only on a silence between its reads (an
/// event stream sends a keep-alive every few seconds).
pub(crate) fn stream_client() -> reqwest::Client {
    let mut headers = reqwest::header::HeaderMap::new();
    if let Some(token) = test_token() {
        headers.insert(
            reqwest::header::AUTHORIZATION,
            format!("Bearer {token}").parse().unwrap(),
        );
    }
    reqwest::Client::builder()
        .connect_timeout(Duration::from_secs(60))
        .read_timeout(Duration::from_secs(120))
        .default_headers(headers)
        .build()
        .unwrap()
}

/// GET `url`, its body as JSON (whatever the status: the caller asserts on the body).
pub(crate) async fn get_json(client: &reqwest::Client, url: impl reqwest::IntoUrl) -> Value {
    client.get(url).send().await.unwrap().json().await.unwrap()
}

/// POST `body` as JSON to `url`, the response's body as JSON.
pub(crate) async fn post_json(
    client: &reqwest::Client,
    url: impl reqwest::IntoUrl,
    body: &Value,
) -> Value {
    client
        .post(url)
        .json(body)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap()
}

/// One server-sent event.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Sse {
    pub id: u64,
    pub event: String,
    pub data: Value,
}

/// Reads a run's event stream: to its end, or until `max` events were read (then the
/// connection is dropped, as by a client going away).
pub(crate) async fn events(
    client: &reqwest::Client,
    url: &str,
    last_event_id: Option<u64>,
    max: Option<usize>,
) -> Vec<Sse> {
    let mut request = client.get(url).header("accept", "text/event-stream");
    if let Some(id) = last_event_id {
        request = request.header("last-event-id", id.to_string());
    }
    let response = request.send().await.unwrap();
    assert_eq!(response.status(), 200, "{url}");
    assert_eq!(
        response.headers()["content-type"].to_str().unwrap(),
        "text/event-stream"
    );
    let mut stream = response.bytes_stream();
    let mut buffer = String::new();
    let mut out = Vec::new();
    while let Some(chunk) = stream.next().await {
        buffer.push_str(std::str::from_utf8(&chunk.unwrap()).unwrap());
        while let Some(end) = buffer.find("\n\n") {
            let block: String = buffer.drain(..end + 2).collect();
            if let Some(event) = parse_block(&block) {
                out.push(event);
                if max.is_some_and(|m| out.len() >= m) {
                    return out;
                }
            }
        }
    }
    out
}

pub(crate) fn parse_block(block: &str) -> Option<Sse> {
    let (mut id, mut event, mut data) = (None, String::from("message"), String::new());
    for line in block.lines() {
        if let Some(v) = line.strip_prefix("id:") {
            id = Some(v.trim().parse().unwrap());
        } else if let Some(v) = line.strip_prefix("event:") {
            event = v.trim().to_owned();
        } else if let Some(v) = line.strip_prefix("data:") {
            data.push_str(v.strip_prefix(' ').unwrap_or(v));
        }
    }
    // Keep-alive comments have no id.
    Some(Sse {
        id: id?,
        event,
        data: serde_json::from_str(&data).unwrap(),
    })
}

/// The ids are 1, 2, …, n and the last event is `end`.
pub(crate) fn assert_complete(events: &[Sse]) {
    let ids: Vec<u64> = events.iter().map(|e| e.id).collect();
    let expected: Vec<u64> = (1..=events.len() as u64).collect();
    assert_eq!(ids, expected, "every event once, in order");
    assert_eq!(events.last().map(|e| e.event.as_str()), Some("end"));
}

/// Polls the run until it is no longer `queued` or `running` (for up to 2 min: the fattest run the
/// hardening tests start takes about 10 s alone, longer beside other tests on 2 cores).
pub(crate) async fn wait_ended(client: &reqwest::Client, run_url: &str) -> Value {
    for _ in 0..2400 {
        let run: Value = client
            .get(run_url)
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        if run["status"] != "running" && run["status"] != "queued" {
            return run;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("{run_url} did not end within 2 min");
}

/// Log lines a [`ServeProcess`] keeps (the newest).
const LOG_LINES_KEPT: usize = 10_000;

/// A `reasonable serve` process on a free port.
pub(crate) struct ServeProcess {
    child: tokio::process::Child,
    pub base: String,
    log: Arc<std::sync::Mutex<std::collections::VecDeque<String>>>,
}

impl ServeProcess {
    /// Starts the binary on `db` and waits for its "serving" log line, which names the port.
    pub(crate) async fn start(db: &Path) -> ServeProcess {
        ServeProcess::start_with(db, &[]).await
    }

    /// The same, with more arguments (limits, tokens, ...).
    pub(crate) async fn start_with(db: &Path, args: &[&str]) -> ServeProcess {
        use tokio::io::{AsyncBufReadExt, BufReader};
        let mut child = tokio::process::Command::new(env!("CARGO_BIN_EXE_reasonable"))
            .args(["serve", "--addr", "127.0.0.1:0", "--db"])
            .arg(db)
            .args(["--shutdown-grace-s", "5"])
            .args(args)
            .env_remove("REASONABLE_ADDR")
            .env_remove("REASONABLE_DB")
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .kill_on_drop(true)
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
        let addr = tokio::time::timeout(Duration::from_secs(30), async {
            while let Some(line) = lines.next_line().await.unwrap() {
                if let Some(rest) = line.split(" addr=").nth(1) {
                    return rest.split_whitespace().next().unwrap().to_owned();
                }
                eprintln!("serve: {line}");
            }
            panic!("the server exited before it served");
        })
        .await
        .expect("the server logs its address within 30 s");
        // Keep draining the log so that the process never blocks on a full pipe; its last
        // lines are kept for the tests of what it logs.
        let log = Arc::new(std::sync::Mutex::new(std::collections::VecDeque::new()));
        let kept = log.clone();
        tokio::spawn(async move {
            while let Ok(Some(line)) = lines.next_line().await {
                let mut kept = kept.lock().unwrap();
                if kept.len() >= LOG_LINES_KEPT {
                    kept.pop_front();
                }
                kept.push_back(line);
            }
        });
        ServeProcess {
            child,
            base: format!("http://{addr}"),
            log,
        }
    }

    /// Waits (up to 60 s) for a log line after the "serving" line that contains every one
    /// of `parts`; the line, or `None`.
    pub(crate) async fn log_line(&self, parts: &[&str]) -> Option<String> {
        for _ in 0..600 {
            let found = self
                .log
                .lock()
                .unwrap()
                .iter()
                .find(|l| parts.iter().all(|p| l.contains(p)))
                .cloned();
            if found.is_some() {
                return found;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        None
    }

    pub(crate) fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    /// The process's id, until it has been waited for.
    pub(crate) fn pid(&self) -> Option<u32> {
        self.child.id()
    }

    pub(crate) fn signal(&self, name: &str) {
        let pid = self.child.id().unwrap().to_string();
        let status = std::process::Command::new("kill")
            .args([&format!("-{name}"), &pid])
            .status()
            .unwrap();
        assert!(status.success());
    }

    /// The process's memory, from `/proc/<pid>/status`: (resident now, peak resident), KiB.
    pub(crate) fn memory_kib(&self) -> (u64, u64) {
        let pid = self.child.id().unwrap();
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
        let field = |name: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(name))
                .and_then(|v| v.split_whitespace().next())
                .and_then(|v| v.parse().ok())
                .unwrap_or(0)
        };
        (field("VmRSS:"), field("VmHWM:"))
    }

    pub(crate) async fn wait(mut self) -> std::process::ExitStatus {
        tokio::time::timeout(Duration::from_secs(20), self.child.wait())
            .await
            .expect("the server exits within 20 s")
            .unwrap()
    }
}

/// Fenced blocks as `(info string, first line number, body)`.
pub(crate) fn fenced_blocks(text: &str) -> Vec<(String, usize, String)> {
    let mut blocks = Vec::new();
    let mut current: Option<(String, usize, String)> = None;
    for (i, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        match (&mut current, trimmed.strip_prefix("```")) {
            (None, Some(info)) => current = Some((info.trim().to_owned(), i + 2, String::new())),
            (Some(_), Some(_)) => blocks.extend(current.take()),
            (Some((_, _, body)), None) => {
                body.push_str(line);
                body.push('\n');
            }
            (None, None) => {}
        }
    }
    blocks
}

/// Checks that `response` is a problem document (RFC 9457, docs/api.md) with `status`, and
/// returns it.
pub(crate) async fn problem_document(response: reqwest::Response, status: u16) -> Value {
    assert_eq!(response.status(), status, "{:?}", response.url().path());
    assert_eq!(
        response.headers()["content-type"],
        "application/problem+json"
    );
    let body: Value = response.json().await.unwrap();
    assert!(
        body["type"].as_str().unwrap().starts_with("/docs#problem-"),
        "{body}"
    );
    assert_eq!(body["status"], status);
    assert!(!body["title"].as_str().unwrap().is_empty(), "{body}");
    assert!(!body["detail"].as_str().unwrap().is_empty(), "{body}");
    body
}

/// A problem document of the kind `/docs#problem-<slug>`.
pub(crate) async fn problem(response: reqwest::Response, status: u16, slug: &str) -> Value {
    let body = problem_document(response, status).await;
    assert_eq!(body["type"], format!("/docs#problem-{slug}"), "{body}");
    body
}
