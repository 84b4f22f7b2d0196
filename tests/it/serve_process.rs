//! The `reasonable serve` binary as a process, on a database file: a crash (SIGKILL) and a
//! stop (SIGTERM) in the middle of a run lose nothing a client was sent, and the cut-off run
//! is served as `interrupted` by the next process on the same file.
#![cfg(unix)]

use crate::support::{
    ServeProcess, Sse, assert_complete, client, events, get_json, post_json, read, wait_ended,
};
use serde_json::json;

/// Starts the paper's run at real-time pace and reads its first `count` events.
async fn start_paced_run(server: &ServeProcess, count: usize) -> (String, Vec<Sse>) {
    let http = client();
    let created = post_json(
        &http,
        server.url("/v1/runs"),
        &json!({ "scenario": read("scenarios/cyclist_overtake.toml"), "pace": 1 }),
    )
    .await;
    let run = format!("/v1/runs/{}", created["id"]);
    let seen = events(
        &http,
        &server.url(&format!("{run}/events")),
        None,
        Some(count),
    )
    .await;
    assert_eq!(seen.len(), count);
    (run, seen)
}

/// What the next process serves of a run cut off after `seen` was streamed: `seen` itself,
/// then (perhaps) more steps committed before the cut, then one `end` with `interrupted`.
async fn assert_served_as_interrupted(server: &ServeProcess, run: &str, seen: &[Sse]) {
    let http = client();
    let status = wait_ended(&http, &server.url(run)).await;
    assert_eq!(status["status"], "interrupted", "{status}");
    let replay = events(&http, &server.url(&format!("{run}/events")), None, None).await;
    assert_complete(&replay);
    assert_eq!(
        &replay[..seen.len()],
        seen,
        "every event a client was sent survives"
    );
    let end = replay.last().unwrap();
    assert_eq!(end.data["status"], "interrupted");
    assert!(
        replay[..replay.len() - 1]
            .iter()
            .all(|e| e.event == "step" || e.event == "replan"),
        "only the final event is an `end`"
    );
    // The steps resource agrees with the stream.
    let steps = get_json(&http, server.url(&format!("{run}/steps"))).await;
    let streamed_steps = replay.iter().filter(|e| e.event == "step").count();
    assert_eq!(
        steps["steps"].as_array().unwrap().len(),
        streamed_steps,
        "{steps}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_server_loses_no_sent_event_and_the_next_one_marks_the_run_interrupted() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("runs.db");

    let first = ServeProcess::start(&db).await;
    let (run, seen) = start_paced_run(&first, 15).await;
    first.signal("KILL");
    let status = first.wait().await;
    assert!(!status.success(), "killed: {status:?}");

    let second = ServeProcess::start(&db).await;
    assert_served_as_interrupted(&second, &run, &seen).await;
    // The database is still usable: a new run completes on it.
    let http = client();
    let created = post_json(
        &http,
        second.url("/v1/runs"),
        &json!({ "scenario": "[time]\nlimit_s = 0.5\n" }),
    )
    .await;
    let next = format!("/v1/runs/{}", created["id"]);
    assert_ne!(next, run);
    assert_eq!(
        wait_ended(&http, &second.url(&next)).await["status"],
        "finished"
    );
    second.signal("TERM");
    assert!(second.wait().await.success());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_stops_the_server_cleanly_and_closes_the_running_run_as_interrupted() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("runs.db");

    let first = ServeProcess::start(&db).await;
    let (run, seen) = start_paced_run(&first, 5).await;
    first.signal("TERM");
    let status = first.wait().await;
    assert!(status.success(), "a graceful stop exits 0: {status:?}");

    let second = ServeProcess::start(&db).await;
    assert_served_as_interrupted(&second, &run, &seen).await;
    second.signal("TERM");
    assert!(second.wait().await.success());
}
