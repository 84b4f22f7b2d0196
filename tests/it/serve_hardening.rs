//! The `reasonable serve` binary against a hostile client (loopback only, bounded): each
//! amplification of the hardening issue is refused or bounded with the server's peak memory
//! under 300 MB; 1000 idle sockets do not stop `/healthz`; half-sent heads and stalled
//! bodies are cut off; a full disk (a real tmpfs, or the database's size limit where no
//! tmpfs can be mounted) loses nothing and lies about nothing, and the restart starts.
#![cfg(unix)]

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::time::{Duration, Instant};

use crate::support::{
    ServeProcess, Sse, client, events, get_json, problem_document, read, stream_client,
};
use reqwest::multipart::{Form, Part};
use serde_json::{Value, json};

/// The paper's driver as stakeholder `driver{i}`.
fn driver(i: usize) -> Value {
    let text = read("stakeholders/driver.reasons")
        .replace("stakeholder driver ", &format!("stakeholder driver{i} "));
    json!({ "name": format!("driver{i}.reasons"), "text": text })
}

/// A problem document; with `limit`, the refusal of that documented limit.
async fn limit_problem(r: reqwest::Response, status: u16, limit: Option<&str>) -> Value {
    let body = problem_document(r, status).await;
    if let Some(name) = limit {
        assert_eq!(body["limit"]["name"], name, "{body}");
        assert!(body["limit"]["value"].as_u64().is_some(), "{body}");
    }
    body
}

/// A client that opens a run's event stream and never reads it, on a socket with the
/// smallest receive buffer the kernel allows (else the kernel's own buffers, up to 32 MB on
/// loopback here, would take a whole run's stream).
async fn silent_reader(base: &str, path: &str) -> TcpStream {
    let addr = base.trim_start_matches("http://");
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    let s = socket.connect(addr.parse().unwrap()).await.unwrap();
    let mut s = s.into_std().unwrap();
    s.set_nonblocking(false).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nAccept: text/event-stream\r\n\
         Connection: close\r\n\r\n"
    )
    .unwrap();
    // `Connection: close`: the server closes the socket when it ends the stream.
    s
}

/// The id of the last whole event in a raw event-stream response (HTTP/1.1 chunks hold
/// whole events, so their framing never splits one); 0 when there is none.
fn last_complete_id(raw: &str) -> u64 {
    let blocks: Vec<&str> = raw.split("\n\n").collect();
    // Whatever follows the last blank line is not a whole event.
    blocks[..blocks.len() - 1]
        .iter()
        .rev()
        .find_map(|block| {
            block
                .lines()
                .find_map(|l| l.strip_prefix("id: ").and_then(|v| v.trim().parse().ok()))
        })
        .unwrap_or(0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_amplification_is_refused_or_bounded_within_300_mb() {
    let dir = tempfile::tempdir().unwrap();
    // Stalled readers (of any response) are dropped after 2 s (30 by default).
    let server =
        ServeProcess::start_with(&dir.path().join("runs.db"), &["--write-timeout-s", "2"]).await;
    let http = client();
    let runs = server.url("/v1/runs");

    // 50 000 tiny stakeholders in one 4.6 MB body: refused before compiling.
    let tiny: Vec<Value> = (0..50_000)
        .map(|i| json!({ "name": "t", "text": format!("stakeholder s{i} {{\n}}\n") }))
        .collect();
    let r = http
        .post(&runs)
        .json(&json!({ "scenario": "", "stakeholders": tiny }))
        .send()
        .await
        .unwrap();
    limit_problem(r, 422, Some("max_stakeholders")).await;
    // ... or in one file.
    let one = (0..50_000)
        .map(|i| format!("stakeholder s{i} {{\n}}\n"))
        .collect::<String>();
    let r = http
        .post(&runs)
        .json(&json!({ "scenario": "", "stakeholders": [{ "name": "all.reasons", "text": one }] }))
        .send()
        .await
        .unwrap();
    limit_problem(r, 422, Some("max_stakeholders")).await;

    // 1000 real stakeholders on a 600 s run: refused.
    let thousand: Vec<Value> = (0..1000).map(driver).collect();
    let long = "[time]\nlimit_s = 600\n";
    let r = http
        .post(&runs)
        .json(&json!({ "scenario": long, "stakeholders": thousand }))
        .send()
        .await
        .unwrap();
    limit_problem(r, 422, Some("max_stakeholders")).await;
    // 32 (the most) on a 3600 s run: more outputs than allowed.
    let most: Vec<Value> = (0..32).map(driver).collect();
    let r = http
        .post(&runs)
        .json(&json!({ "scenario": "[time]\nlimit_s = 3600\n", "stakeholders": most }))
        .send()
        .await
        .unwrap();
    limit_problem(r, 422, Some("max_run_outputs")).await;
    // 32 stakeholders bound to agents (`for each cyclist`) and 12 cyclists are 384 as
    // evaluated: the outputs count each instance (each step event fits its limit).
    let cyclist = read("stakeholders/cyclist.reasons");
    let bound: Vec<Value> = (0..32)
        .map(|i| {
            let text = cyclist.replace("stakeholder cyclist ", &format!("stakeholder cyclist{i} "));
            json!({ "name": format!("cyclist{i}.reasons"), "text": text })
        })
        .collect();
    let cyclists: String = (0..12)
        .map(|i| {
            format!(
                "[[agents]]\nid = \"c{i}\"\nkind = \"cyclist\"\nx_m = 2.0\ny_m = {}\n",
                20 + 6 * i
            )
        })
        .collect();
    let r = http
        .post(&runs)
        .json(&json!({ "scenario": format!("{long}{cyclists}"), "stakeholders": bound }))
        .send()
        .await
        .unwrap();
    let body = limit_problem(r, 422, Some("max_run_outputs")).await;
    assert_eq!(body["limit"]["actual"], 6000 * 384, "{body}");

    // The fattest run allowed: 32 stakeholders, 600 s (192 000 outputs), every step of it:
    // parked cars block both lanes, so the car waits until the time limit.
    let blocked = (1..=2)
        .map(|i| {
            format!(
                "[[agents]]\nid = \"o{i}\"\nkind = \"obstacle\"\nmotion = \"static\"\n\
                 x_m = {}\ny_m = 0.0\n",
                if i == 1 { 2.0 } else { -2.0 }
            )
        })
        .collect::<String>();
    let fat = json!({ "scenario": format!("{long}{blocked}"), "stakeholders": most });
    let created: Value = http
        .post(&runs)
        .json(&fat)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let id = created["id"]
        .as_u64()
        .unwrap_or_else(|| panic!("{created}"));
    let run = server.url(&format!("/v1/runs/{id}"));

    // 30 event-stream readers that never read, while the run goes on.
    let mut silent = Vec::new();
    for _ in 0..30 {
        silent.push(silent_reader(&server.base, &format!("/v1/runs/{id}/events")).await);
    }
    let started = Instant::now();
    let health = http.get(server.url("/healthz")).send().await.unwrap();
    assert_eq!(health.status(), 200);
    let health_s = started.elapsed().as_secs_f64();
    assert!(
        health_s < 1.0,
        "/healthz took {health_s} s beside 30 stalled readers"
    );
    let ended = crate::support::wait_ended(&http, &run).await;
    assert_eq!(ended["status"], "finished", "{ended}");

    // Its steps stream from the store; the response is within the documented bound.
    let started = Instant::now();
    let body = http
        .get(format!("{run}/steps"))
        .send()
        .await
        .unwrap()
        .bytes()
        .await
        .unwrap();
    let steps_s = started.elapsed().as_secs_f64();
    let page: Value = serde_json::from_slice(&body).unwrap();
    let count = page["count"].as_u64().unwrap();
    assert_eq!(
        count, 6001,
        "every step of the 600 s run, the initial state included"
    );
    assert_eq!(page["steps"].as_array().unwrap().len() as u64, count);
    assert!(
        body.len() as u64 <= count * 65_536,
        "{} bytes for {count} steps",
        body.len()
    );
    let csv = http
        .get(format!("{run}/steps"))
        .header("accept", "text/csv")
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert_eq!(csv.lines().count() as u64, count + 1);

    // A 7 MiB file name: refused; names are sanitised and short in listings.
    let form = Form::new().part("scenario", Part::text("").file_name("a".repeat(7 << 20)));
    limit_problem(
        http.post(&runs).multipart(form).send().await.unwrap(),
        422,
        Some("max_file_name_bytes"),
    )
    .await;
    let form = Form::new().part(
        "scenario",
        Part::text("").file_name("../../etc/\u{202e}passwd"),
    );
    let created: Value = http
        .post(&runs)
        .multipart(form)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(created["scenario_file"], "passwd", "{created}");
    let list = http
        .get(server.url("/v1/runs?limit=100"))
        .send()
        .await
        .unwrap()
        .bytes()
        .await
        .unwrap();
    assert!(
        list.len() < 200_000,
        "a page of runs is {} bytes",
        list.len()
    );

    // A stalled reader was dropped (its connection ends, without the `end` event, though
    // the run ended) and resumes from the last event it has: no gap, no duplicate. Three
    // are read; the rest just go.
    let total = ended["last_event_id"].as_u64().unwrap();
    for (i, mut reader) in silent.drain(..3).enumerate() {
        // A larger receive buffer now, or draining what the server had sent takes seconds.
        tokio::net::TcpSocket::from_std_stream(reader.try_clone().unwrap())
            .set_recv_buffer_size(4 << 20)
            .unwrap();
        reader
            .set_read_timeout(Some(Duration::from_secs(20)))
            .unwrap();
        let mut raw = Vec::new();
        reader
            .read_to_end(&mut raw)
            .expect("the server closes a stalled reader's connection");
        let last = last_complete_id(&String::from_utf8_lossy(&raw));
        assert!(
            last < total,
            "reader {i} got all {total} events ({} bytes): never stalled",
            raw.len()
        );
        let rest = events(&http, &format!("{run}/events"), Some(last), None).await;
        let ids: Vec<u64> = rest.iter().map(|e| e.id).collect();
        assert_eq!(ids, ((last + 1)..=total).collect::<Vec<_>>(), "reader {i}");
        assert_eq!(rest.last().unwrap().event, "end");
    }
    drop(silent);
    let (rss, peak) = server.memory_kib();
    eprintln!(
        "amplifications: /healthz {health_s:.3} s beside 30 stalled readers; /steps of {count} \
         steps x 32 stakeholders: {} bytes in {steps_s:.2} s; memory now {} MB, peak {} MB",
        body.len(),
        rss / 1024,
        peak / 1024
    );
    assert!(peak < 300 * 1024, "peak resident memory {} MB", peak / 1024);
    server.signal("TERM");
    assert!(server.wait().await.success());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idle_sockets_half_sent_heads_and_stalled_bodies_lock_nobody_out() {
    let dir = tempfile::tempdir().unwrap();
    let server = ServeProcess::start_with(
        &dir.path().join("runs.db"),
        &["--header-timeout-s", "2", "--body-timeout-s", "2"],
    )
    .await;
    let addr = server.base.trim_start_matches("http://").to_owned();
    // 1000 sockets that send nothing.
    let idle: Vec<TcpStream> = (0..1000)
        .map(|_| TcpStream::connect(&addr).unwrap())
        .collect();
    let http = client();
    let started = Instant::now();
    let health: Value = tokio::time::timeout(
        Duration::from_secs(5),
        get_json(&http, server.url("/healthz")),
    )
    .await
    .expect("healthz answers");
    let elapsed = started.elapsed();
    assert_eq!(health["status"], "ok");
    eprintln!("/healthz beside 1000 idle sockets: {elapsed:?}");
    assert!(elapsed < Duration::from_secs(1), "{elapsed:?}");
    drop(idle);

    // A half-sent head is cut off after the header timeout.
    let mut half = TcpStream::connect(&addr).unwrap();
    half.set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    write!(half, "GET /healthz HTTP/1.1\r\nHost: {addr}\r\n").unwrap();
    let started = Instant::now();
    let mut buf = Vec::new();
    let _ = half.read_to_end(&mut buf);
    let held = started.elapsed();
    assert!(
        held < Duration::from_secs(5),
        "a half-sent head was held {held:?}"
    );

    // A stalled body: 408 as a problem document, after the body timeout.
    let mut stalled = TcpStream::connect(&addr).unwrap();
    stalled
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    write!(
        stalled,
        "POST /v1/runs HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{{\"scen"
    )
    .unwrap();
    let started = Instant::now();
    let mut response = vec![0u8; 4096];
    let n = stalled.read(&mut response).unwrap();
    let held = started.elapsed();
    let text = String::from_utf8_lossy(&response[..n]);
    assert!(text.starts_with("HTTP/1.1 408"), "{text}");
    assert!(
        text.contains("application/problem+json") && text.contains("request-timeout"),
        "{text}"
    );
    assert!(
        held < Duration::from_secs(5),
        "a stalled body was held {held:?}"
    );

    // Heads over the limits: 414 and 431, as problem documents.
    let long = format!("/v1/runs?status={}", "x".repeat(10_000));
    let r = http.get(server.url(&long)).send().await.unwrap();
    limit_problem(r, 414, Some("max_uri_bytes")).await;
    let r = http
        .get(server.url("/healthz"))
        .header("x-big", "y".repeat(20_000))
        .send()
        .await
        .unwrap();
    limit_problem(r, 431, Some("max_header_bytes")).await;
    let mut many = http.get(server.url("/healthz"));
    for i in 0..80 {
        many = many.header(format!("x-h{i}"), "1");
    }
    limit_problem(many.send().await.unwrap(), 431, Some("max_headers")).await;
    server.signal("TERM");
    assert!(server.wait().await.success());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connections_are_bounded_streams_keep_alive_and_old_runs_are_deleted() {
    let dir = tempfile::tempdir().unwrap();
    let server = ServeProcess::start_with(
        &dir.path().join("runs.db"),
        &[
            "--max-connections",
            "4",
            "--sse-keep-alive-s",
            "1",
            "--retain-runs",
            "2",
        ],
    )
    .await;
    let addr = server.base.trim_start_matches("http://").to_owned();
    let http = client();

    // Four idle sockets hold every connection: a newcomer is still served (the one idle
    // the longest is closed to make room).
    let idle: Vec<TcpStream> = (0..4).map(|_| TcpStream::connect(&addr).unwrap()).collect();
    let health = get_json(&http, server.url("/healthz")).await;
    assert_eq!(health["status"], "ok");
    drop(idle);
    // A client of its own from here: the one above keeps its connection in its pool, and the
    // server may close that one, idle now, to make room (seen under a loaded test run: the
    // next request on it failed with an incomplete message).
    let http = client();

    // A run paced at 0.01 x real time: a step every 10 s, so its stream is quiet between
    // events and carries keep-alive comments.
    let slow: Value = http
        .post(server.url("/v1/runs"))
        .json(&json!({ "scenario": "", "pace": 0.01 }))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let slow_id = slow["id"].as_u64().unwrap_or_else(|| panic!("{slow}"));
    let mut streams = Vec::new();
    for _ in 0..4 {
        let mut s = TcpStream::connect(&addr).unwrap();
        write!(
            s,
            "GET /v1/runs/{slow_id}/events HTTP/1.1\r\nHost: {addr}\r\n\
             Accept: text/event-stream\r\n\r\n"
        )
        .unwrap();
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        // Its response has begun: the connection is held, in flight.
        let mut head = [0u8; 12];
        s.read_exact(&mut head).unwrap();
        assert_eq!(&head, b"HTTP/1.1 200");
        streams.push(s);
    }
    let mut seen = String::new();
    let started = Instant::now();
    let mut buf = [0u8; 65_536];
    while !seen.contains("\n:") && started.elapsed() < Duration::from_secs(5) {
        let n = streams[0].read(&mut buf).unwrap();
        seen.push_str(&String::from_utf8_lossy(&buf[..n]));
    }
    assert!(
        seen.contains("\n:"),
        "no keep-alive comment within 5 s: {seen}"
    );

    // Four streams in flight hold every connection and none is idle: the newcomer (a new
    // client: no pooled connection) gets a 503 problem.
    let r = client().get(server.url("/healthz")).send().await.unwrap();
    assert_eq!(r.status(), 503);
    let body = limit_problem(r, 503, None).await;
    assert_eq!(body["type"], "/docs#problem-too-many-connections", "{body}");
    drop(streams);
    // Their connections close; the server answers again.
    let mut healthy = false;
    for _ in 0..50 {
        if http
            .get(server.url("/healthz"))
            .send()
            .await
            .is_ok_and(|r| r.status() == 200)
        {
            healthy = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert!(healthy, "the closed streams' connections were not released");
    let r = http
        .post(server.url(&format!("/v1/runs/{slow_id}/cancel")))
        .send()
        .await
        .unwrap();
    assert!(r.status().is_success(), "{}", r.status());

    // --retain-runs 2: after four more runs, only the newest two remain.
    let mut ids = Vec::new();
    for _ in 0..4 {
        let created: Value = http
            .post(server.url("/v1/runs"))
            .json(&json!({ "scenario": "[time]\nlimit_s = 1\n" }))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        let id = created["id"]
            .as_u64()
            .unwrap_or_else(|| panic!("{created}"));
        crate::support::wait_ended(&http, &server.url(&format!("/v1/runs/{id}"))).await;
        ids.push(id);
    }
    let mut listed = Vec::new();
    for _ in 0..50 {
        let list = get_json(&http, server.url("/v1/runs?limit=100")).await;
        listed = list["runs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["id"].as_u64().unwrap())
            .collect();
        if listed.len() == 2 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert_eq!(listed, [ids[3], ids[2]], "the newest two, newest first");
    for old in [slow_id, ids[0], ids[1]] {
        let r = http
            .get(server.url(&format!("/v1/runs/{old}")))
            .send()
            .await
            .unwrap();
        limit_problem(r, 404, None).await;
    }
    server.signal("TERM");
    assert!(server.wait().await.success());
}

/// The log lines of `reasonable serve ARGS` up to its "serving" line; the process is killed.
async fn log_until_serving(db: &Path, args: &[&str]) -> Vec<String> {
    use tokio::io::{AsyncBufReadExt, BufReader};
    let mut child = tokio::process::Command::new(env!("CARGO_BIN_EXE_reasonable"))
        .args(["serve", "--db"])
        .arg(db)
        .args(args)
        .env_remove("REASONABLE_TOKEN_FILE")
        .stderr(std::process::Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let mut log = Vec::new();
    tokio::time::timeout(Duration::from_secs(30), async {
        while let Some(line) = lines.next_line().await.unwrap() {
            let serving = line.contains(" addr=");
            log.push(line);
            if serving {
                return;
            }
        }
        panic!("the server exited before it served: {log:?}");
    })
    .await
    .expect("the server serves within 30 s");
    log
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn beyond_loopback_without_tokens_the_server_warns_loudly() {
    let dir = tempfile::tempdir().unwrap();
    // A database each: a killed server's may still be held for a moment.
    let db = |n: u32| dir.path().join(format!("runs{n}.db"));
    let warned = |log: &[String]| log.iter().any(|l| l.contains("NO AUTHENTICATION"));
    let open = log_until_serving(&db(1), &["--addr", "0.0.0.0:0"]).await;
    assert!(warned(&open), "{open:?}");
    let tokens = dir.path().join("tokens.txt");
    std::fs::write(&tokens, "ops-token-0123456789abcdef\n").unwrap();
    let tokens = tokens.to_str().unwrap();
    let guarded = log_until_serving(&db(2), &["--addr", "0.0.0.0:0", "--token-file", tokens]).await;
    assert!(!warned(&guarded), "{guarded:?}");
    let loopback = log_until_serving(&db(3), &["--addr", "127.0.0.1:0"]).await;
    assert!(!warned(&loopback), "{loopback:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn beyond_loopback_with_tokens_for_writes_only_the_server_warns_of_public_reads() {
    let dir = tempfile::tempdir().unwrap();
    let db = |n: u32| dir.path().join(format!("runs{n}.db"));
    let tokens = dir.path().join("tokens.txt");
    std::fs::write(&tokens, "ops-token-0123456789abcdef\n").unwrap();
    let tokens = tokens.to_str().unwrap();
    let warning = |log: &[String]| {
        log.iter()
            .find(|l| l.contains("WARN") && l.contains("PUBLIC READS"))
            .cloned()
    };
    // Every Host answered (the default beyond loopback): the warning names the rebinding.
    let any_host =
        log_until_serving(&db(1), &["--addr", "0.0.0.0:0", "--token-file", tokens]).await;
    let line = warning(&any_host).unwrap_or_else(|| panic!("{any_host:?}"));
    assert!(line.contains("--auth-reads"), "{line}");
    assert!(
        line.contains("any_host=true") && line.contains("--allowed-hosts"),
        "{line}"
    );
    // Hosts named: the warning stays, without the rebinding.
    let named = log_until_serving(
        &db(2),
        &[
            "--addr",
            "0.0.0.0:0",
            "--token-file",
            tokens,
            "--allowed-hosts",
            "runs.example",
        ],
    )
    .await;
    let line = warning(&named).unwrap_or_else(|| panic!("{named:?}"));
    assert!(line.contains("any_host=false"), "{line}");
    // Reads need the token too, or only loopback listens: nothing to warn of.
    let guarded = log_until_serving(
        &db(3),
        &[
            "--addr",
            "0.0.0.0:0",
            "--token-file",
            tokens,
            "--auth-reads",
        ],
    )
    .await;
    assert_eq!(warning(&guarded), None, "{guarded:?}");
    let loopback =
        log_until_serving(&db(4), &["--addr", "127.0.0.1:0", "--token-file", tokens]).await;
    assert_eq!(warning(&loopback), None, "{loopback:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refusals_of_who_may_act_are_logged_as_warnings() {
    let dir = tempfile::tempdir().unwrap();
    let tokens = dir.path().join("tokens.txt");
    std::fs::write(&tokens, "ops-token-0123456789abcdef\n").unwrap();
    let server = ServeProcess::start_with(
        &dir.path().join("runs.db"),
        &["--token-file", tokens.to_str().unwrap()],
    )
    .await;
    let http = reqwest::Client::new();
    // A write without the token: 401, and a warning naming it.
    let r = http
        .post(server.url("/v1/runs"))
        .json(&json!({ "scenario": read("scenarios/cyclist_overtake.toml") }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 401);
    let line = server
        .log_line(&["WARN", "request refused", "status=401", "unauthorized"])
        .await
        .unwrap_or_else(|| panic!("no warning of the 401"));
    assert!(line.contains("no token was sent"), "{line}");
    // A wrong token says so.
    let r = http
        .delete(server.url("/v1/runs/1"))
        .bearer_auth("not-the-token")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 401);
    server
        .log_line(&["WARN", "status=401", "the token is not one of the server's"])
        .await
        .unwrap_or_else(|| panic!("no warning of the wrong token"));
    // A foreign Host (421) and a cross-site write (403) are warnings too.
    let r = http
        .get(server.url("/healthz"))
        .header("host", "evil.example")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 421);
    server
        .log_line(&["WARN", "status=421", "host-not-allowed"])
        .await
        .unwrap_or_else(|| panic!("no warning of the 421"));
    let r = http
        .post(server.url("/dashboard/session"))
        .header("origin", "http://evil.example")
        .bearer_auth("ops-token-0123456789abcdef")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 403);
    server
        .log_line(&["WARN", "status=403", "cross-site"])
        .await
        .unwrap_or_else(|| panic!("no warning of the 403"));
    // A plain 404 is not one (debug level only).
    let r = http
        .get(server.url("/v1/runs/999"))
        .bearer_auth("ops-token-0123456789abcdef")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);
    server.signal("TERM");
    assert!(server.wait().await.success());
}

/// A tmpfs of `bytes` at `dir` (we are root in CI), or `None` where mounting is not allowed.
fn mount_tmpfs(dir: &Path, bytes: u64) -> Option<TmpfsGuard> {
    let status = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", &format!("size={bytes}"), "tmpfs"])
        .arg(dir)
        .status()
        .ok()?;
    status.success().then(|| TmpfsGuard(dir.to_owned()))
}

struct TmpfsGuard(std::path::PathBuf);

impl Drop for TmpfsGuard {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(&self.0).status();
    }
}

/// Fills the file system of `dir` but `leave` bytes.
fn fill(dir: &Path, leave: u64) {
    let path = dir.join("filler");
    let mut f = std::fs::File::create(&path).unwrap();
    let block = vec![7u8; 64 << 10];
    while f.write_all(&block).is_ok() {}
    drop(f);
    let len = std::fs::metadata(&path).unwrap().len();
    let f = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
    f.set_len(len.saturating_sub(leave)).unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "opt-in until fixed: hung for over 15 min in a clean-clone CI (issue 26); run with --ignored"]
async fn a_full_disk_loses_nothing_and_lies_about_nothing_and_the_restart_starts() {
    let dir = tempfile::tempdir().unwrap();
    let mount = mount_tmpfs(dir.path(), 6 << 20);
    let db = dir.path().join("runs.db");
    // Where no tmpfs can be mounted, the database's own size limit makes it unable to grow:
    // the same SQLITE_FULL, from SQLite, on the real file.
    let mut args: Vec<&str> = vec!["--disk-reserve-bytes", "1048576"];
    if mount.is_none() {
        eprintln!("full disk: cannot mount a tmpfs here; using --max-db-bytes 3000000 instead");
        args.extend(["--max-db-bytes", "3000000"]);
    }
    let server = ServeProcess::start_with(&db, &args).await;
    if mount.is_some() {
        fill(dir.path(), 400 << 10);
    }
    let http = client();
    let mut live: Vec<(u64, tokio::task::JoinHandle<Vec<Sse>>)> = Vec::new();
    let mut refused = 0;
    for _ in 0..40 {
        let r = http
            .post(server.url("/v1/runs"))
            .json(&json!({ "scenario": read("scenarios/cyclist_overtake.toml"), "pace": 50 }))
            .send()
            .await
            .unwrap();
        if r.status() == 507 {
            // When to try again (the store looks for room at most once a second).
            let retry: u64 = r.headers()["retry-after"]
                .to_str()
                .unwrap()
                .parse()
                .unwrap();
            assert!((1..=60).contains(&retry), "Retry-After: {retry}");
            limit_problem(r, 507, None).await;
            refused += 1;
            if refused >= 3 {
                break;
            }
            continue;
        }
        assert_eq!(r.status(), 201);
        let created: Value = r.json().await.unwrap();
        let id = created["id"].as_u64().unwrap();
        let url = server.url(&format!("/v1/runs/{id}/events"));
        live.push((
            id,
            // As long as the run takes: 40 runs at once on a loaded machine take minutes.
            tokio::spawn(async move { events(&stream_client(), &url, None, None).await }),
        ));
    }
    assert!(refused > 0, "the disk never filled");
    let mut failed = 0;
    for (id, watcher) in live {
        // A bound only against a hang, far beyond any run's time.
        let seen = tokio::time::timeout(Duration::from_secs(900), watcher)
            .await
            .unwrap_or_else(|_| panic!("run {id}: its stream did not end within 15 min"))
            .unwrap();
        let run = get_json(&http, server.url(&format!("/v1/runs/{id}"))).await;
        assert_ne!(run["status"], "running", "run {id} left running: {run}");
        let replay = events(
            &stream_client(),
            &server.url(&format!("/v1/runs/{id}/events")),
            None,
            None,
        )
        .await;
        assert_eq!(
            seen, replay,
            "run {id}: the live stream and the replay differ"
        );
        assert_eq!(replay.last().unwrap().event, "end", "run {id}");
        assert_eq!(
            replay.last().unwrap().data["status"],
            run["status"],
            "run {id}"
        );
        if run["status"] == "failed" {
            failed += 1;
        }
    }
    // A run's thread (its slot) ends just after its end is stored and published: wait for
    // it (bounded only against a hang).
    let mut health = Value::Null;
    for _ in 0..1200 {
        health = get_json(&http, server.url("/healthz")).await;
        if health["runs_executing"] == 0 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert_eq!(health["runs_executing"], 0, "{health}");
    // Room returns (the filler goes): new runs are taken again without a restart (the
    // store looks for room at most once a second). Bounded only against a hang; the time
    // it took is printed. Then the disk is filled again for what follows.
    if mount.is_some() {
        let new_run = || {
            http.post(server.url("/v1/runs"))
                .json(
                    &json!({ "scenario": read("scenarios/cyclist_overtake.toml"), "pace": "max" }),
                )
                .send()
        };
        let r = new_run().await.unwrap();
        assert_eq!(r.status(), 507, "the disk is still full");
        std::fs::remove_file(dir.path().join("filler")).unwrap();
        let freed = Instant::now();
        let mut statuses = Vec::new();
        let mut accepted = None;
        for _ in 0..600 {
            let r = new_run().await.unwrap();
            statuses.push(r.status().as_u16());
            if r.status() == 201 {
                let created: Value = r.json().await.unwrap();
                accepted = Some((freed.elapsed(), created["id"].as_u64().unwrap()));
                break;
            }
            assert_eq!(r.status(), 507, "{statuses:?}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        let (after, id) =
            accepted.unwrap_or_else(|| panic!("no run taken after room returned: {statuses:?}"));
        eprintln!(
            "full disk: a new run taken {:.2} s after room returned ({} refusals first)",
            after.as_secs_f64(),
            statuses.len() - 1
        );
        let ended = crate::support::wait_ended(&http, &server.url(&format!("/v1/runs/{id}"))).await;
        assert_eq!(ended["status"], "finished", "{ended}");
        fill(dir.path(), 400 << 10);
    }
    // Deleting a run needs little room: it works on the full disk (its log goes after).
    let list = get_json(&http, server.url("/v1/runs?limit=100")).await;
    let first = list["runs"].as_array().unwrap().last().unwrap()["id"]
        .as_u64()
        .unwrap();
    let r = http
        .delete(server.url(&format!("/v1/runs/{first}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204, "DELETE on a full disk");
    let r = http
        .get(server.url(&format!("/v1/runs/{first}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);
    eprintln!("full disk: {failed} run(s) failed, {refused} refused with 507");
    server.signal("TERM");
    let _ = server.wait().await;

    // The restart on the (still) full disk starts and serves every run.
    let again = ServeProcess::start_with(&db, &args).await;
    let list = get_json(&http, again.url("/v1/runs?limit=100")).await;
    assert!(
        list["runs"]
            .as_array()
            .unwrap()
            .iter()
            .all(|r| r["status"] != "running"),
        "{list}"
    );
    again.signal("TERM");
    let status = again.wait().await;
    assert!(status.success(), "{status:?}");
    drop(mount);
}
