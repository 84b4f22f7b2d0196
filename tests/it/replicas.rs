//! Replicas on one PostgreSQL (docs/deploy.md): three `reasonable serve` processes on
//! loopback ports share a database; 200 runs are started across them, each watched by an
//! event-stream client on another replica than the one running it; one replica is
//! SIGKILLed mid-load. Afterwards every finished run reads back byte-identical from every
//! replica (and equals what its watcher saw, resumed with `Last-Event-ID` on another replica
//! when its own was killed), every run that was live on the killed one is finished or closed
//! as `interrupted` within 30 s, and the database's integrity holds. Tokens hold on every
//! replica. PostgreSQL comes from `bash scripts/services.sh start` (`REASONABLE_TEST_POSTGRES`).

use std::collections::HashMap;
use std::path::Path;
use std::time::{Duration, Instant};

use futures::StreamExt;
use reasonable_service::testing::TestDatabase;
use serde_json::{Value, json};

use crate::support::{ServeProcess, Sse, assert_complete, parse_block};

const TOKEN: &str = "replica-token-0123456789";

/// An HTTP client with the token.
fn client() -> reqwest::Client {
    let mut headers = reqwest::header::HeaderMap::new();
    headers.insert(
        reqwest::header::AUTHORIZATION,
        format!("Bearer {TOKEN}").parse().unwrap(),
    );
    reqwest::Client::builder()
        .timeout(Duration::from_secs(120))
        .default_headers(headers)
        .build()
        .unwrap()
}

/// Three replicas on `db`, sharing a token file.
async fn replicas(db: &TestDatabase, dir: &Path, extra: &[&str]) -> Vec<ServeProcess> {
    let tokens = dir.join("tokens");
    std::fs::write(&tokens, format!("{TOKEN}\n")).unwrap();
    let mut args = vec![
        "--token-file",
        tokens.to_str().unwrap(),
        "--retain-runs",
        "0",
    ];
    args.extend_from_slice(extra);
    let mut out = Vec::new();
    for _ in 0..3 {
        out.push(ServeProcess::start_with(Path::new(&db.url), &args).await);
    }
    out
}

/// The replica of `servers` whose process runs `run` (its name is `host:pid:start`).
fn runner(servers: &[ServeProcess], run: &Value) -> Option<usize> {
    let name = run["replica"].as_str()?;
    let pid: u32 = name.split(':').nth(1)?.parse().ok()?;
    servers.iter().position(|s| s.pid() == Some(pid))
}

/// Reads a run's event stream from `bases[first]`, and when a replica goes away, resumes
/// with `Last-Event-ID` on the next one: the whole log and how many times it resumed.
/// Never on `avoid` (the replica that runs it).
async fn follow(
    http: &reqwest::Client,
    bases: &[String],
    first: usize,
    avoid: usize,
    id: u64,
) -> (Vec<Sse>, u32) {
    let mut out: Vec<Sse> = Vec::new();
    let mut at = first;
    for resumed in 0..20 {
        let url = format!("{}/v1/runs/{id}/events", bases[at]);
        let mut request = http.get(&url).header("accept", "text/event-stream");
        if let Some(last) = out.last() {
            request = request.header("last-event-id", last.id.to_string());
        }
        if let Ok(response) = request.send().await
            && response.status() == 200
        {
            let mut stream = response.bytes_stream();
            let mut buffer = String::new();
            while let Some(Ok(chunk)) = stream.next().await {
                buffer.push_str(std::str::from_utf8(&chunk).unwrap());
                while let Some(end) = buffer.find("\n\n") {
                    let block: String = buffer.drain(..end + 2).collect();
                    if let Some(event) = parse_block(&block) {
                        let done = event.event == "end";
                        out.push(event);
                        if done {
                            return (out, resumed);
                        }
                    }
                }
            }
        }
        // The replica went away (or refused): the next one, after the last event seen.
        at = (at + 1) % bases.len();
        if at == avoid {
            at = (at + 1) % bases.len();
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    panic!(
        "run {id}: the stream never reached its end ({} events)",
        out.len()
    );
}

/// Starts the paper's run on one of `bases` (the first that answers, from `at`), retrying a
/// 503 after its `Retry-After`: (id, replica index it was posted to, POST latency).
async fn start(http: &reqwest::Client, bases: &[String], mut at: usize) -> (u64, usize, f64) {
    for _ in 0..200 {
        let started = Instant::now();
        let sent = http
            .post(format!("{}/v1/runs", bases[at]))
            .json(&json!({ "scenario": "" }))
            .send()
            .await;
        match sent {
            Ok(r) if r.status() == 201 => {
                let body: Value = r.json().await.unwrap();
                return (
                    body["id"].as_u64().unwrap(),
                    at,
                    started.elapsed().as_secs_f64(),
                );
            }
            Ok(r) if r.status() == 503 => {
                let wait: u64 = r.headers()["retry-after"]
                    .to_str()
                    .unwrap()
                    .parse()
                    .unwrap();
                tokio::time::sleep(Duration::from_secs(wait.min(5))).await;
            }
            Ok(r) => panic!("POST /v1/runs: {} {}", r.status(), r.text().await.unwrap()),
            // A killed replica: another one.
            Err(_) => at = (at + 1) % bases.len(),
        }
    }
    panic!("no replica accepted the run");
}

async fn get(http: &reqwest::Client, url: &str) -> Value {
    http.get(url).send().await.unwrap().json().await.unwrap()
}

/// GET `path` from the first of `bases` (from `at` on) that answers: a killed replica does
/// not.
async fn get_any(http: &reqwest::Client, bases: &[String], at: usize, path: &str) -> Value {
    for k in 0..bases.len() {
        let base = &bases[(at + k) % bases.len()];
        if let Ok(r) = http.get(format!("{base}{path}")).send().await
            && let Ok(body) = r.json::<Value>().await
        {
            return body;
        }
    }
    panic!("no replica answers {path}");
}

/// The whole replay of a run's stream, as bytes.
async fn replay(http: &reqwest::Client, base: &str, id: u64) -> Vec<u8> {
    let r = http
        .get(format!("{base}/v1/runs/{id}/events"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    r.bytes().await.unwrap().to_vec()
}

fn parse_all(body: &[u8]) -> Vec<Sse> {
    let text = std::str::from_utf8(body).unwrap();
    text.split("\n\n")
        .filter_map(|b| parse_block(&format!("{b}\n\n")))
        .collect()
}

/// The store's invariants, checked in the database itself (each query raises on a breach).
fn integrity(db: &TestDatabase) {
    let check = |what: &str, violation: &str| {
        let sql = format!(
            "DO $$ BEGIN IF EXISTS ({violation}) THEN RAISE EXCEPTION '{what}'; END IF; END $$;"
        );
        db.execute(&sql)
            .unwrap_or_else(|e| panic!("integrity: {what}: {e}"));
    };
    check(
        "a log with a gap, a duplicate or a counter that disagrees",
        "SELECT 1 FROM runs r LEFT JOIN LATERAL (SELECT count(*) AS n, max(seq) AS top, \
         count(*) FILTER (WHERE kind = 'step') AS steps, \
         count(*) FILTER (WHERE kind = 'replan') AS replans FROM events e \
         WHERE e.run_id = r.id) l ON TRUE \
         WHERE l.n <> r.last_seq OR coalesce(l.top, 0) <> r.last_seq \
         OR l.steps <> r.steps OR l.replans <> r.replans",
    );
    check(
        "an ended run whose log does not end with its end event, or one end too many",
        "SELECT 1 FROM runs r WHERE r.status NOT IN ('queued', 'running') AND \
         (SELECT count(*) FROM events e WHERE e.run_id = r.id AND e.kind = 'end') <> 1 \
         OR r.status NOT IN ('queued', 'running') AND NOT EXISTS (SELECT 1 FROM events e \
         WHERE e.run_id = r.id AND e.seq = r.last_seq AND e.kind = 'end') \
         OR r.status IN ('queued', 'running') AND EXISTS (SELECT 1 FROM events e \
         WHERE e.run_id = r.id AND e.kind = 'end')",
    );
    check(
        "a run left queued or running after every replica was stopped",
        "SELECT 1 FROM runs WHERE status IN ('queued', 'running')",
    );
    check(
        "a run without its documents",
        "SELECT 1 FROM runs r WHERE NOT EXISTS (SELECT 1 FROM sources s WHERE s.run_id = r.id)",
    );
}

async fn load(runs: usize) {
    let Some(db) = TestDatabase::create("replicas") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mut servers = replicas(
        &db,
        dir.path(),
        &["--max-runs", "8", "--max-queued", "1000"],
    )
    .await;
    let bases: Vec<String> = servers.iter().map(|s| s.base.clone()).collect();
    let http = client();

    // Tokens hold on every replica.
    for base in &bases {
        let r = reqwest::Client::new()
            .post(format!("{base}/v1/runs"))
            .json(&json!({ "scenario": "" }))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 401, "{base} without a token");
    }

    // The burst: every run posted round the replicas at once, each watched from a replica
    // that does not run it.
    let started = Instant::now();
    let mut tasks = Vec::new();
    for i in 0..runs {
        let (http, bases) = (http.clone(), bases.clone());
        let pids: Vec<Option<u32>> = servers.iter().map(ServeProcess::pid).collect();
        tasks.push(tokio::spawn(async move {
            let (id, posted, post_s) = start(&http, &bases, i % 3).await;
            // Where it runs, once claimed (a queued run has no replica yet).
            let mut owner = None;
            for _ in 0..6000 {
                let run = get_any(&http, &bases, posted, &format!("/v1/runs/{id}")).await;
                if let Some(name) = run["replica"].as_str() {
                    let pid: u32 = name.split(':').nth(1).unwrap().parse().unwrap();
                    owner = pids.iter().position(|p| *p == Some(pid));
                    break;
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            let owner = owner.expect("the run is claimed by a replica");
            let watcher = (owner + 1 + i % 2) % 3;
            let (stream, resumed) = follow(&http, &bases, watcher, owner, id).await;
            (id, owner, watcher, post_s, stream, resumed)
        }));
    }

    // Mid-load: once a third of the runs have ended, replica 1 is killed.
    let killed = 1;
    let kill_at = loop {
        let page = get(
            &http,
            &format!("{}/v1/runs?limit=100&status=finished", bases[0]),
        )
        .await;
        if page["runs"].as_array().unwrap().len() >= (runs / 3).min(100) {
            break Instant::now();
        }
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "the load does not progress"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    servers[killed].signal("KILL");
    let live_on_killed: Vec<u64> = {
        let page = get(
            &http,
            &format!("{}/v1/runs?limit=100&status=running", bases[0]),
        )
        .await;
        page["runs"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| runner(&servers, r) == Some(killed))
            .map(|r| r["id"].as_u64().unwrap())
            .collect()
    };
    eprintln!(
        "replicas: killed replica {killed} after {:.1} s with {} runs live on it",
        kill_at.duration_since(started).as_secs_f64(),
        live_on_killed.len()
    );
    assert!(!live_on_killed.is_empty(), "the kill must cut runs off");

    // Those runs end (finished before the kill took effect, or closed as interrupted by
    // another replica) within 30 s.
    let survivors = [0, 2];
    for id in &live_on_killed {
        loop {
            let run = get(&http, &format!("{}/v1/runs/{id}", bases[survivors[0]])).await;
            let status = run["status"].as_str().unwrap().to_owned();
            if status != "running" {
                assert!(
                    ["finished", "interrupted"].contains(&status.as_str()),
                    "run {id}: {run}"
                );
                break;
            }
            assert!(
                kill_at.elapsed() < Duration::from_secs(30),
                "run {id} of the killed replica still running 30 s after the kill"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
    let closed_s = kill_at.elapsed().as_secs_f64();
    eprintln!(
        "replicas: every run live on the killed replica ended {closed_s:.1} s after the kill"
    );

    let mut results = Vec::new();
    for task in tasks {
        results.push(
            tokio::time::timeout(Duration::from_secs(600), task)
                .await
                .expect("every run ends within 10 min")
                .unwrap(),
        );
    }
    let burst_s = started.elapsed().as_secs_f64();
    let mut posts: Vec<f64> = results.iter().map(|r| r.3).collect();
    posts.sort_by(f64::total_cmp);
    let resumed: u32 = results.iter().map(|r| r.5).sum();
    let per_replica: HashMap<usize, usize> = results.iter().fold(HashMap::new(), |mut m, r| {
        *m.entry(r.1).or_default() += 1;
        m
    });
    eprintln!(
        "replicas: {runs} runs in {burst_s:.1} s over 3 replicas (ran: {per_replica:?}); POST \
         p50 {:.0} ms, p99 {:.0} ms; {resumed} streams resumed on another replica",
        posts[posts.len() / 2] * 1e3,
        posts[posts.len() * 99 / 100] * 1e3
    );

    // Every run: its watcher saw its whole log; a finished one reads back byte-identical
    // from both surviving replicas, and as its watcher saw it.
    let (mut finished, mut interrupted) = (0, 0);
    for (id, owner, watcher, _, stream, _) in &results {
        assert_ne!(owner, watcher, "run {id} watched from another replica");
        assert_complete(stream);
        let a = replay(&http, &bases[survivors[0]], *id).await;
        let b = replay(&http, &bases[survivors[1]], *id).await;
        assert_eq!(a, b, "run {id} reads the same bytes from every replica");
        assert_eq!(
            &parse_all(&a),
            stream,
            "run {id}: the replay is what its watcher saw"
        );
        let end = &stream.last().unwrap().data;
        match end["status"].as_str().unwrap() {
            "finished" => finished += 1,
            "interrupted" => {
                assert_eq!(
                    *owner, killed,
                    "only the killed replica's runs are interrupted"
                );
                interrupted += 1;
            }
            other => panic!("run {id} ended {other}"),
        }
        for base in [&bases[0], &bases[2]] {
            let steps = http
                .get(format!("{base}/v1/runs/{id}/steps"))
                .send()
                .await
                .unwrap();
            assert_eq!(steps.status(), 200);
        }
    }
    eprintln!("replicas: {finished} finished, {interrupted} interrupted");
    assert_eq!(finished + interrupted, runs);
    assert!(finished >= runs / 2, "most runs finish");

    // The survivors stop cleanly; then the database is checked.
    for i in survivors {
        servers[i].signal("TERM");
    }
    for s in servers.drain(..) {
        let _ = s.wait().await;
    }
    integrity(&db);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn two_hundred_runs_on_three_replicas_one_killed_lose_nothing_completed() {
    load(200).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
#[ignore = "about three minutes: cargo test --test it replicas -- --ignored --nocapture"]
async fn a_thousand_runs_on_three_replicas_one_killed() {
    load(1000).await;
}

/// Arrival time of every event of run `id` at `base`, s since `t0`, read live.
async fn arrivals(http: reqwest::Client, url: String, t0: Instant) -> Vec<(u64, f64)> {
    let response = http
        .get(&url)
        .header("accept", "text/event-stream")
        .send()
        .await
        .unwrap();
    let mut stream = response.bytes_stream();
    let (mut buffer, mut out) = (String::new(), Vec::new());
    while let Some(Ok(chunk)) = stream.next().await {
        let now = t0.elapsed().as_secs_f64();
        buffer.push_str(std::str::from_utf8(&chunk).unwrap());
        while let Some(end) = buffer.find("\n\n") {
            let block: String = buffer.drain(..end + 2).collect();
            if let Some(event) = parse_block(&block) {
                out.push((event.id, now));
                if event.event == "end" {
                    return out;
                }
            }
        }
    }
    out
}

/// How much later a client of another replica gets each event than a client of the replica
/// running it: the store's `NOTIFY` at commit, not the fallback poll (`--sse-poll-ms`, 1 s).
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn another_replica_streams_a_live_run_within_milliseconds_of_its_own() {
    let Some(db) = TestDatabase::create("replica_latency") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let servers = replicas(&db, dir.path(), &[]).await;
    let http = client();
    // Ten times real time: a step event every 10 ms, each committed and published alone.
    let created: Value = http
        .post(format!("{}/v1/runs", servers[0].base))
        .json(&json!({ "scenario": "", "pace": 10 }))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let id = created["id"].as_u64().unwrap();
    let t0 = Instant::now();
    let url = |s: &ServeProcess| format!("{}/v1/runs/{id}/events", s.base);
    let own = tokio::spawn(arrivals(http.clone(), url(&servers[0]), t0));
    let other = tokio::spawn(arrivals(http.clone(), url(&servers[1]), t0));
    let (own, other) = (own.await.unwrap(), other.await.unwrap());
    let own: HashMap<u64, f64> = own.into_iter().collect();
    // Events the own client got in its first read (the replay of what came before it
    // connected) are left out: only the live ones are compared.
    let first_live = own.values().copied().fold(f64::INFINITY, f64::min) + 0.05;
    let mut lags_ms: Vec<f64> = other
        .iter()
        .filter_map(|(seq, t)| {
            own.get(seq)
                .filter(|o| **o > first_live)
                .map(|o| (t - o) * 1e3)
        })
        .collect();
    lags_ms.sort_by(f64::total_cmp);
    assert!(
        lags_ms.len() > 100,
        "{} live events compared",
        lags_ms.len()
    );
    let at = |p: f64| lags_ms[((lags_ms.len() - 1) as f64 * p) as usize];
    eprintln!(
        "replicas: another replica's client lags the running replica's by p50 {:.1} ms, p99 \
         {:.1} ms, max {:.1} ms ({} live events)",
        at(0.5),
        at(0.99),
        lags_ms[lags_ms.len() - 1],
        lags_ms.len()
    );
    // Not a timed bound (the machine is shared): a fallback poll alone (every second) would
    // hand the other client its events in one burst a second (the chunks of one burst come
    // within a millisecond or so of each other), so the live events must arrive in more
    // bursts (reads more than 5 ms after the one before) than the run lasted seconds, twice
    // over.
    let run_s = other.last().map_or(0.0, |(_, t)| *t) - first_live;
    let live: Vec<f64> = other
        .iter()
        .filter(|(_, t)| *t > first_live)
        .map(|(_, t)| *t)
        .collect();
    let bursts = 1 + live.windows(2).filter(|w| w[1] - w[0] > 0.005).count();
    assert!(
        bursts as f64 > 2.0 * (run_s + 1.0),
        "{bursts} bursts in {run_s:.1} s: the events came by the poll, not as they were committed"
    );
    let own_seqs: Vec<u64> = {
        let mut s: Vec<u64> = own.keys().copied().collect();
        s.sort_unstable();
        s
    };
    let other_seqs: Vec<u64> = other.iter().map(|(seq, _)| *seq).collect();
    assert_eq!(
        other_seqs, own_seqs,
        "both clients get every event, in order"
    );
}
