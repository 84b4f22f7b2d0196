//! 20 runs started at once by 20 clients, each streamed by 5 SSE clients: every run
//! completes, and every client receives every event of its run once, in order.

use std::time::{Duration, Instant};

use crate::support::{TestServer, assert_complete, client, events, get_json, post_json, read};
use reasonable_service::runtime::RuntimeSettings;
use reasonable_service::server::ServerSettings;
use reasonable_service::store::Location;
use serde_json::json;

const RUNS: usize = 20;
const WATCHERS: usize = 5;

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn twenty_runs_with_five_watchers_each_deliver_every_event_in_order() {
    let dir = tempfile::tempdir().unwrap();
    // A file database, as in production (WAL, separate readers).
    let server = TestServer::start_with(
        &Location::File(dir.path().join("load.db")),
        RuntimeSettings {
            max_runs: RUNS,
            ..RuntimeSettings::default()
        },
        ServerSettings::default(),
    )
    .await;
    let started = Instant::now();
    let scenario = read("scenarios/cyclist_overtake.toml");
    let mut runs = Vec::new();
    for i in 0..RUNS {
        let base = server.base.clone();
        let scenario = scenario.clone();
        runs.push(tokio::spawn(async move {
            // Each client its own connection pool, as 20 separate clients.
            let http = client();
            let mode = if i % 2 == 0 { "supervised" } else { "baseline" };
            let created = post_json(
                &http,
                format!("{base}/v1/runs"),
                &json!({ "scenario": scenario, "mode": mode }),
            )
            .await;
            let url = format!("{base}/v1/runs/{}/events", created["id"]);
            let watchers: Vec<_> = (0..WATCHERS)
                .map(|_| {
                    let url = url.clone();
                    tokio::spawn(async move { events(&client(), &url, None, None).await })
                })
                .collect();
            let mut streams = Vec::new();
            for w in watchers {
                streams.push(w.await.unwrap());
            }
            (created["id"].as_u64().unwrap(), streams)
        }));
    }
    let http = client();
    for run in runs {
        let (id, streams) = tokio::time::timeout(Duration::from_secs(60), run)
            .await
            .expect("every run completes within 60 s")
            .unwrap();
        for stream in &streams {
            assert_complete(stream);
            assert_eq!(
                stream, &streams[0],
                "every watcher of run {id} saw the same events"
            );
        }
        let end = &streams[0].last().unwrap().data;
        assert_eq!(end["status"], "finished", "run {id}");
        let run = get_json(&http, format!("{}/v1/runs/{id}", server.base)).await;
        assert_eq!(
            run["last_event_id"].as_u64().unwrap(),
            streams[0].len() as u64
        );
    }
    let elapsed = started.elapsed();
    assert!(elapsed < Duration::from_secs(60), "took {elapsed:?}");
    eprintln!("{RUNS} runs x {WATCHERS} watchers in {elapsed:?}");
    server.stop().await;
}
