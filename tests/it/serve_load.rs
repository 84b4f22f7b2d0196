//! Load, against the binary on a database file: 200 runs started as fast as the server
//! accepts them (a 503 is retried after its `Retry-After`), 40 of them followed by 5
//! event-stream clients each, every stream complete, ordered and gap-free; then runs one
//! after another with the server's memory flat. Prints the figures of BENCHMARKS.md.
//!
//! The normal suite runs 200 in a row (under a minute); the 1000 of the issue are
//! `#[ignore]`d (about two minutes): `cargo test --test it serve_load -- --ignored --nocapture`,
//! which also runs the same load on three replicas sharing one PostgreSQL (requests spread
//! over them, each watcher on another replica than the one the run was posted to).

use std::path::Path;
use std::time::{Duration, Instant};

use crate::support::{ServeProcess, assert_complete, client, events};
use reasonable_service::testing::TestDatabase;
use serde_json::{Value, json};

const BURST: usize = 200;
/// Every this many runs of the burst is followed by `WATCHERS` clients: 40 of 200.
const WATCH_EVERY: usize = 5;
const WATCHERS: usize = 5;

/// Latencies of one kind of request, seconds.
#[derive(Default)]
struct Latencies(Vec<f64>);

impl Latencies {
    fn add(&mut self, since: Instant) {
        self.0.push(since.elapsed().as_secs_f64());
    }

    /// "p50 1.2 ms, p99 3.4 ms (n)"
    fn summary(&mut self) -> String {
        self.0.sort_by(f64::total_cmp);
        let at = |p: f64| {
            let i = ((self.0.len() as f64 - 1.0) * p).round() as usize;
            self.0[i] * 1e3
        };
        format!(
            "p50 {:.1} ms, p99 {:.1} ms ({})",
            at(0.5),
            at(0.99),
            self.0.len()
        )
    }
}

/// Starts the paper's run, honouring a 503's `Retry-After`; (id, number of 503s).
async fn start(http: &reqwest::Client, url: &str, posts: &mut Latencies) -> (u64, u32) {
    let mut refused = 0;
    loop {
        let started = Instant::now();
        let r = http
            .post(url)
            .json(&json!({ "scenario": "" }))
            .send()
            .await
            .unwrap();
        if r.status() == 503 {
            let wait: u64 = r.headers()["retry-after"]
                .to_str()
                .unwrap()
                .parse()
                .unwrap();
            assert!((1..=5).contains(&wait), "Retry-After: {wait}");
            refused += 1;
            assert!(refused < 100, "refused for ever");
            tokio::time::sleep(Duration::from_secs(wait)).await;
            continue;
        }
        posts.add(started);
        assert_eq!(r.status(), 201);
        let body: Value = r.json().await.unwrap();
        return (body["id"].as_u64().unwrap(), refused);
    }
}

/// Polls the run until it ended (every 20 ms, each GET timed).
async fn wait_ended(http: &reqwest::Client, url: &str, gets: &mut Latencies) -> Value {
    for _ in 0..6000 {
        let started = Instant::now();
        let run: Value = http.get(url).send().await.unwrap().json().await.unwrap();
        gets.add(started);
        if run["status"] != "running" && run["status"] != "queued" {
            return run;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!("{url} did not end within 2 min");
}

fn file_bytes(path: &Path) -> u64 {
    std::fs::metadata(path).map_or(0, |m| m.len())
}

/// One server on a SQLite file, or three replicas on one PostgreSQL database.
async fn load(in_a_row: usize, postgres: Option<&TestDatabase>) {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("runs.db");
    // Keep every run: the database's size per run is one of the figures.
    let servers = match postgres {
        None => vec![ServeProcess::start_with(&db, &["--retain-runs", "0"]).await],
        Some(pg) => {
            let mut servers = Vec::new();
            for _ in 0..3 {
                servers.push(
                    ServeProcess::start_with(Path::new(&pg.url), &["--retain-runs", "0"]).await,
                );
            }
            servers
        }
    };
    let server = &servers[0];
    let bases: Vec<String> = servers.iter().map(|s| s.base.clone()).collect();
    let runs_url = server.url("/v1/runs");

    // The burst: every client at once, its own connections; with replicas, posted round
    // them and watched from the next one.
    let started = Instant::now();
    let mut tasks = Vec::new();
    for i in 0..BURST {
        let base = bases[i % bases.len()].clone();
        let watch_base = bases[(i + 1) % bases.len()].clone();
        let url = format!("{base}/v1/runs");
        tasks.push(tokio::spawn(async move {
            let http = client();
            let (mut posts, mut gets) = (Latencies::default(), Latencies::default());
            let (id, refused) = start(&http, &url, &mut posts).await;
            let watchers: Vec<_> = (0..if i % WATCH_EVERY == 0 { WATCHERS } else { 0 })
                .map(|_| {
                    let url = format!("{watch_base}/v1/runs/{id}/events");
                    tokio::spawn(async move { events(&client(), &url, None, None).await })
                })
                .collect();
            let run = wait_ended(&http, &format!("{base}/v1/runs/{id}"), &mut gets).await;
            let mut streams = Vec::new();
            for w in watchers {
                streams.push(w.await.unwrap());
            }
            (id, posts, refused, gets, run, streams)
        }));
    }
    let (mut posts, mut gets) = (Latencies::default(), Latencies::default());
    let (mut refused, mut watched, mut ids) = (0, 0, Vec::new());
    for task in tasks {
        let (id, p, r, g, run, streams) = tokio::time::timeout(Duration::from_secs(600), task)
            .await
            .expect("the burst ends within 10 min")
            .unwrap();
        assert_eq!(run["status"], "finished", "run {id}: {run}");
        for s in &streams {
            assert_complete(s);
            assert_eq!(s.len() as u64, run["last_event_id"].as_u64().unwrap());
            assert_eq!(s, &streams[0], "every watcher of run {id} saw the same");
        }
        watched += streams.len();
        posts.0.extend(p.0);
        gets.0.extend(g.0);
        refused += r;
        ids.push(id);
    }
    let burst_s = started.elapsed().as_secs_f64();
    assert_eq!(watched, BURST / WATCH_EVERY * WATCHERS);
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), BURST, "every run its own id");
    let burst_peak = servers.iter().map(|s| s.memory_kib().1).max().unwrap_or(0);
    eprintln!(
        "load ({}): {BURST} runs ({} watched by {WATCHERS}) in {burst_s:.1} s, {refused} x 503 \
         honoured; POST {}; GET run (while runs execute) {}; peak memory {} MB (the largest \
         replica)",
        if postgres.is_some() {
            "PostgreSQL, 3 replicas"
        } else {
            "SQLite, 1 server"
        },
        BURST / WATCH_EVERY,
        posts.summary(),
        gets.summary(),
        burst_peak / 1024
    );

    // The reads of ended runs, with nothing executing.
    let http = client();
    let (mut list, mut steps, mut replay) = (
        Latencies::default(),
        Latencies::default(),
        Latencies::default(),
    );
    for (k, id) in ids.iter().step_by(4).enumerate() {
        let server = &servers[k % servers.len()];
        let t = Instant::now();
        let page: Value = http
            .get(server.url("/v1/runs?limit=20"))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        list.add(t);
        assert_eq!(page["runs"].as_array().unwrap().len(), 20);
        let t = Instant::now();
        let body = http
            .get(server.url(&format!("/v1/runs/{id}/steps")))
            .send()
            .await
            .unwrap()
            .bytes()
            .await
            .unwrap();
        steps.add(t);
        let body: Value = serde_json::from_slice(&body).unwrap();
        assert!(body["count"].as_u64().unwrap() > 100, "run {id}");
        let t = Instant::now();
        let seen = events(
            &http,
            &server.url(&format!("/v1/runs/{id}/events")),
            None,
            None,
        )
        .await;
        replay.add(t);
        assert_complete(&seen);
    }
    eprintln!(
        "load: GET /v1/runs?limit=20 {}; GET /steps (JSON) {}; replay of /events {}",
        list.summary(),
        steps.summary(),
        replay.summary()
    );

    // One after another: resident memory sampled every tenth of the way stays flat.
    let (mut posts, mut gets, mut samples) = (Latencies::default(), Latencies::default(), vec![]);
    let started = Instant::now();
    for i in 0..in_a_row {
        let (id, _) = start(&http, &runs_url, &mut posts).await;
        let run = wait_ended(&http, &server.url(&format!("/v1/runs/{id}")), &mut gets).await;
        assert_eq!(run["status"], "finished", "run {id}: {run}");
        if (i + 1) % (in_a_row / 10) == 0 {
            samples.push(server.memory_kib().0 / 1024);
        }
    }
    let row_s = started.elapsed().as_secs_f64();
    let peak = server.memory_kib().1;
    for s in &servers {
        s.signal("TERM");
    }
    for s in servers {
        assert!(s.wait().await.success());
    }
    // After a clean stop the write-ahead log is folded into the database file.
    let total = BURST + in_a_row;
    let db_bytes = match postgres {
        None => file_bytes(&db) + file_bytes(&dir.path().join("runs.db-wal")),
        Some(pg) => pg.size_bytes().unwrap(),
    };
    eprintln!(
        "load: {in_a_row} runs in a row in {row_s:.1} s; POST {}; GET run {}; resident memory \
         every {} runs (MB): {samples:?}; peak {} MB; database {} MB for {total} runs, {} KB \
         per run",
        posts.summary(),
        gets.summary(),
        in_a_row / 10,
        peak / 1024,
        db_bytes >> 20,
        db_bytes / total as u64 / 1024
    );
    // Flat: the last sample within 10 % (and 8 MB of allocator noise) of the first; a leak
    // of one run's records (~0.5 MB) per run grows by far more.
    let (first, last) = (samples[0], *samples.last().unwrap());
    assert!(
        last <= first + first / 10 + 8,
        "memory grew: {samples:?} MB"
    );
    assert!(peak < 300 * 1024, "peak resident memory {} MB", peak / 1024);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn two_hundred_runs_forty_watched_then_two_hundred_in_a_row() {
    load(200, None).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
#[ignore = "about two minutes: cargo test --test it serve_load -- --ignored --nocapture"]
async fn two_hundred_runs_forty_watched_then_a_thousand_in_a_row() {
    load(1000, None).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
#[ignore = "about three minutes: cargo test --test it serve_load -- --ignored --nocapture"]
async fn the_same_on_three_replicas_sharing_postgresql() {
    if let Some(db) = TestDatabase::create("serve_load") {
        load(1000, Some(&db)).await;
    }
}
