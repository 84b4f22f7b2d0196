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

use crate::support::{ServeProcess, Sse, client, events, get_json, read};
use reqwest::multipart::{Form, Part};
use serde_json::{Value, json};

/// The paper's driver as stakeholder `driver{i}`.
fn driver(i: usize) -> Value {
    let text = read("stakeholders/driver.reasons")
        .replace("stakeholder driver ", &format!("stakeholder driver{i} "));
    json!({ "name": format!("driver{i}.reasons"), "text": text })
}

async fn problem(r: reqwest::Response, status: u16, limit: Option<&str>) -> Value {
    assert_eq!(r.status(), status, "{}", r.url());
    assert_eq!(r.headers()["content-type"], "application/problem+json");
    let body: Value = r.json().await.unwrap();
    if let Some(name) = limit {
        assert_eq!(body["limit"]["name"], name, "{body}");
        assert!(body["limit"]["value"].as_u64().is_some(), "{body}");
    }
    body
}

/// A client that opens a run's event stream and never reads it.
fn silent_reader(base: &str, path: &str) -> TcpStream {
    let addr = base.trim_start_matches("http://");
    let mut s = TcpStream::connect(addr).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nAccept: text/event-stream\r\n\r\n"
    )
    .unwrap();
    // Never read: once the socket buffers are full, the server's writes stall.
    s
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_amplification_is_refused_or_bounded_within_300_mb() {
    let dir = tempfile::tempdir().unwrap();
    let server = ServeProcess::start(&dir.path().join("runs.db")).await;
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
    problem(r, 422, Some("max_stakeholders")).await;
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
    problem(r, 422, Some("max_stakeholders")).await;

    // 1000 real stakeholders on a 600 s run: refused.
    let thousand: Vec<Value> = (0..1000).map(driver).collect();
    let long = "[time]\nlimit_s = 600\n";
    let r = http
        .post(&runs)
        .json(&json!({ "scenario": long, "stakeholders": thousand }))
        .send()
        .await
        .unwrap();
    problem(r, 422, Some("max_stakeholders")).await;
    // 32 (the most) on a 3600 s run: more outputs than allowed.
    let most: Vec<Value> = (0..32).map(driver).collect();
    let r = http
        .post(&runs)
        .json(&json!({ "scenario": "[time]\nlimit_s = 3600\n", "stakeholders": most }))
        .send()
        .await
        .unwrap();
    problem(r, 422, Some("max_run_outputs")).await;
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
    let body = problem(r, 422, Some("max_run_outputs")).await;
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
    let silent: Vec<TcpStream> = (0..30)
        .map(|_| silent_reader(&server.base, &format!("/v1/runs/{id}/events")))
        .collect();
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
    problem(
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
    problem(r, 414, Some("max_uri_bytes")).await;
    let r = http
        .get(server.url("/healthz"))
        .header("x-big", "y".repeat(20_000))
        .send()
        .await
        .unwrap();
    problem(r, 431, Some("max_header_bytes")).await;
    let mut many = http.get(server.url("/healthz"));
    for i in 0..80 {
        many = many.header(format!("x-h{i}"), "1");
    }
    problem(many.send().await.unwrap(), 431, Some("max_headers")).await;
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
            problem(r, 507, None).await;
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
            tokio::spawn(async move { events(&client(), &url, None, None).await }),
        ));
    }
    assert!(refused > 0, "the disk never filled");
    let mut failed = 0;
    for (id, watcher) in live {
        let seen = tokio::time::timeout(Duration::from_secs(60), watcher)
            .await
            .unwrap()
            .unwrap();
        let run = get_json(&http, server.url(&format!("/v1/runs/{id}"))).await;
        assert_ne!(run["status"], "running", "run {id} left running: {run}");
        let replay = events(
            &http,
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
    let health = get_json(&http, server.url("/healthz")).await;
    assert_eq!(health["runs_executing"], 0);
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
