//! Contract tests of the run resources against the real server (a listener on a free port)
//! with reqwest and an SSE client: creation by multipart and JSON, streaming to the end,
//! resuming with Last-Event-ID, explanations, steps, cancel, restart on the same database.

use std::time::Duration;

use crate::support::{TestServer, assert_complete, client, events, get_json, post_json, read};
use reasonable_service::runtime::RuntimeSettings;
use reasonable_service::server::ServerSettings;
use reasonable_service::store::Location;
use reqwest::multipart::{Form, Part};
use serde_json::{Value, json};

fn file_part(path: &str) -> Part {
    let name = path.rsplit('/').next().unwrap().to_owned();
    Part::text(read(path)).file_name(name)
}

/// The paper's run, as `curl -F scenario=@… -F stakeholders=@…` sends it.
fn paper_form() -> Form {
    Form::new()
        .part("scenario", file_part("scenarios/cyclist_overtake.toml"))
        .part(
            "stakeholders",
            file_part("stakeholders/policymaker.reasons"),
        )
        .part("stakeholders", file_part("stakeholders/cyclist.reasons"))
        .part("stakeholders", file_part("stakeholders/driver.reasons"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_paper_run_by_multipart_streams_to_its_end_and_explains_its_replan() {
    let server = TestServer::start().await;
    let http = client();
    let response = http
        .post(server.url("/v1/runs"))
        .multipart(paper_form())
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 201);
    let location = response.headers()["location"].to_str().unwrap().to_owned();
    let created: Value = response.json().await.unwrap();
    let id = created["id"].as_u64().unwrap();
    assert_eq!(location, format!("/v1/runs/{id}"));
    assert_eq!(created["mode"], "supervised");
    assert_eq!(created["stakeholder_files"], "submitted");
    assert_eq!(
        created["stakeholders"],
        json!(["policymaker", "cyclist[c1]", "driver"])
    );
    assert_eq!(created["scenario_file"], "cyclist_overtake.toml");

    let stream = events(
        &http,
        &server.url(&format!("{location}/events")),
        None,
        None,
    )
    .await;
    assert_complete(&stream);
    let steps: Vec<&Value> = stream
        .iter()
        .filter(|e| e.event == "step")
        .map(|e| &e.data)
        .collect();
    assert!(steps.len() > 100, "{} steps", steps.len());
    let first = steps[0];
    assert_eq!(first["t_s"], 0.0);
    let scores: Vec<&str> = first["stakeholders"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    assert_eq!(scores, ["policymaker", "cyclist[c1]", "driver"]);
    assert!(
        first["stakeholders"][2]["terms"]["efficiency"].is_number(),
        "{first}"
    );

    // The paper: the driver's score falls below 0.7 at about 11.5 s and triggers a replan.
    let replans: Vec<&Value> = stream
        .iter()
        .filter(|e| e.event == "replan")
        .map(|e| &e.data)
        .collect();
    assert_eq!(replans.len(), 1, "{replans:?}");
    let replan = replans[0];
    assert_eq!(replan["stakeholder"], "driver");
    let t_s = replan["t_s"].as_f64().unwrap();
    assert!((11.0..=12.5).contains(&t_s), "replan at {t_s} s");
    assert!(replan["score"].as_f64().unwrap() < replan["threshold"].as_f64().unwrap());
    assert!(
        replan["sentence"].as_str().unwrap().contains("driver"),
        "{replan}"
    );

    let end = &stream.last().unwrap().data;
    assert_eq!(end["status"], "finished");
    assert_eq!(end["summary"]["reached_goal"], true);
    assert_eq!(end["summary"]["collision"], false);

    // The run, its replans and steps, read back.
    let run = get_json(&http, server.url(&location)).await;
    assert_eq!(run["status"], "finished");
    assert_eq!(run["steps"].as_u64().unwrap(), steps.len() as u64);
    assert_eq!(run["last_event_id"].as_u64().unwrap(), stream.len() as u64);
    let listed = get_json(&http, server.url(&format!("{location}/replans"))).await;
    assert_eq!(&listed[0], replan);
    let one = get_json(&http, server.url(&format!("{location}/replans/1"))).await;
    assert_eq!(&one, replan);
    for key in [
        "inputs",
        "also_below",
        "scores",
        "planner",
        "falling_since_s",
        "term_title",
    ] {
        assert!(
            !one[key].is_null(),
            "the explanation carries `{key}`: {one}"
        );
    }
    assert_eq!(one["planner"]["adopted"], true);

    // Explain: at the replan, and at 5 s (no replan: why not).
    let at_replan = get_json(&http, server.url(&format!("{location}/explain?t={t_s}"))).await;
    assert_eq!(at_replan["decision"], "replan");
    assert_eq!(at_replan["replan"]["stakeholder"], "driver");
    let early = get_json(&http, server.url(&format!("{location}/explain?t=5"))).await;
    assert_eq!(early["t_s"], 5.0, "{early}");
    assert_eq!(early["decision"], "aligned");
    assert_eq!(early["stakeholders"].as_array().unwrap().len(), 3);
    assert!(early["replan"].is_null());
    let why_not = &early["why_not"];
    assert_eq!(why_not["nearest"], "driver", "{early}");
    assert!(why_not["margin"].as_f64().unwrap() > 0.0);
    // Following the cyclist, the driver's timer passes 10 s a little before the replan.
    let crossing = why_not["would_cross_at_s"].as_f64().unwrap();
    assert!(
        (10.0..=13.0).contains(&crossing),
        "would cross at {crossing} s"
    );

    // Steps: JSON with a time range, CSV as `reasonable run` writes it.
    let page = get_json(
        &http,
        server.url(&format!("{location}/steps?from_s=1&to_s=2")),
    )
    .await;
    assert_eq!(page["count"], 11);
    assert_eq!(page["steps"][0]["step"], 10);
    let csv = http
        .get(server.url(&format!("{location}/steps")))
        .header("accept", "text/csv")
        .send()
        .await
        .unwrap();
    assert_eq!(csv.headers()["content-type"], "text/csv; charset=utf-8");
    let csv = csv.text().await.unwrap();
    assert!(csv.starts_with("step,t_s,x_m,y_m"), "{}", &csv[..80]);
    assert_eq!(csv.lines().count(), steps.len() + 1);
    // `?format=` for a link (which cannot send `Accept`): the same bytes, whatever `Accept`.
    let linked = http
        .get(server.url(&format!("{location}/steps?format=csv")))
        .header("accept", "application/json")
        .send()
        .await
        .unwrap();
    assert_eq!(linked.headers()["content-type"], "text/csv; charset=utf-8");
    assert_eq!(linked.text().await.unwrap(), csv);
    let json_link = http
        .get(server.url(&format!("{location}/steps?format=json&from_s=1&to_s=2")))
        .header("accept", "text/csv")
        .send()
        .await
        .unwrap();
    assert_eq!(json_link.json::<Value>().await.unwrap(), page);
    let bad = http
        .get(server.url(&format!("{location}/steps?format=xml")))
        .send()
        .await
        .unwrap();
    assert_eq!(bad.status(), 400, "an unknown format is a bad query");

    // A finished run replays from the start, identically.
    let replay = events(
        &http,
        &server.url(&format!("{location}/events")),
        None,
        None,
    )
    .await;
    assert_eq!(replay, stream);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_json_run_without_stakeholders_uses_the_papers_and_says_so() {
    let server = TestServer::start().await;
    let http = client();
    let body = json!({
        "scenario": read("scenarios/cyclist_overtake.toml"),
        "mode": "baseline",
        "pace": "max",
    });
    let response = http
        .post(server.url("/v1/runs"))
        .json(&body)
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 201);
    let created: Value = response.json().await.unwrap();
    assert_eq!(created["stakeholder_files"], "embedded");
    assert_eq!(created["mode"], "baseline");
    let note = created["notes"][0].as_str().unwrap();
    assert!(note.contains("paper's stakeholders"), "{note}");
    let url = server.url(&format!("/v1/runs/{}/events", created["id"]));
    let stream = events(&http, &url, None, None).await;
    assert_complete(&stream);
    // The baseline follows the cyclist: never replans, reaches the goal late (about 35 s).
    assert!(stream.iter().all(|e| e.event != "replan"));
    let summary = &stream.last().unwrap().data["summary"];
    assert_eq!(summary["mode"], "baseline");
    let t = summary["time_to_goal_s"].as_f64().unwrap();
    assert!(t > 25.0, "baseline reached the goal at {t} s");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_resuming_with_last_event_id_gets_no_gap_and_no_duplicate() {
    let server = TestServer::start().await;
    let http = client();
    // 20x real time: the paper's ~14 s run takes about 0.7 s, so the reconnect is mid-run.
    let body = json!({ "scenario": read("scenarios/cyclist_overtake.toml"), "pace": 20 });
    let created = post_json(&http, server.url("/v1/runs"), &body).await;
    let url = server.url(&format!("/v1/runs/{}/events", created["id"]));
    let head = events(&http, &url, None, Some(25)).await;
    assert_eq!(head.len(), 25);
    let run = get_json(&http, server.url(&format!("/v1/runs/{}", created["id"]))).await;
    assert_eq!(run["status"], "running", "the reconnect happens mid-run");
    let tail = events(&http, &url, Some(head.last().unwrap().id), None).await;
    let mut joined = head.clone();
    joined.extend(tail);
    assert_complete(&joined);
    // The same events as a replay of the whole log.
    assert_eq!(events(&http, &url, None, None).await, joined);
    // `?after=` does the same for clients that cannot set headers.
    let after = events(&http, &format!("{url}?after=100"), None, None).await;
    assert_eq!(after.first().unwrap().id, 101);
    // Resuming at or past the end gives the `end` again, so that a browser's EventSource
    // stops instead of reconnecting for ever.
    let n = joined.len() as u64;
    for resume in [n, n + 1000] {
        let again = events(&http, &url, Some(resume), None).await;
        assert_eq!(again, [joined.last().unwrap().clone()], "after {resume}");
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancel_stops_the_run_and_keeps_its_records() {
    let server = TestServer::start().await;
    let http = client();
    let body = json!({ "scenario": read("scenarios/cyclist_overtake.toml"), "pace": 1 });
    let created = post_json(&http, server.url("/v1/runs"), &body).await;
    let run_url = server.url(&format!("/v1/runs/{}", created["id"]));
    let events_url = format!("{run_url}/events");
    let watcher = {
        let http = http.clone();
        let url = events_url.clone();
        tokio::spawn(async move { events(&http, &url, None, None).await })
    };
    tokio::time::sleep(Duration::from_millis(400)).await;
    // The cancel is `POST …/cancel` (it was `DELETE /v1/runs/{id}` until DELETE came to
    // delete the run, as the API checks expect of a DELETE).
    let cancel_url = format!("{run_url}/cancel");
    let response = http.post(&cancel_url).send().await.unwrap();
    assert_eq!(response.status(), 200);
    let cancelled: Value = response.json().await.unwrap();
    assert_eq!(cancelled["status"], "cancelled");
    assert_eq!(cancelled["summary"]["end"], "cancelled");
    assert_eq!(cancelled["detail"], "cancelled by a client");
    assert!(cancelled["steps"].as_u64().unwrap() >= 2, "{cancelled}");

    // The live watcher saw the end; the records stay.
    let seen = tokio::time::timeout(Duration::from_secs(10), watcher)
        .await
        .unwrap()
        .unwrap();
    assert_complete(&seen);
    assert_eq!(seen.last().unwrap().data["status"], "cancelled");
    let steps = get_json(&http, format!("{run_url}/steps")).await;
    assert_eq!(steps["count"], cancelled["steps"]);

    // Cancelling again: the run has ended.
    let again = http.post(&cancel_url).send().await.unwrap();
    assert_eq!(again.status(), 409);
    assert_eq!(again.headers()["content-type"], "application/problem+json");
    let problem: Value = again.json().await.unwrap();
    assert_eq!(problem["type"], "/docs#problem-run-ended");

    // Deleting it: every URL of the run is gone, the id is not reused.
    let deleted = http.delete(&run_url).send().await.unwrap();
    assert_eq!(deleted.status(), 204);
    for url in [
        run_url.clone(),
        events_url.clone(),
        format!("{run_url}/steps"),
    ] {
        assert_eq!(http.get(&url).send().await.unwrap().status(), 404, "{url}");
    }
    assert_eq!(http.delete(&run_url).send().await.unwrap().status(), 404);
    let next = post_json(&http, server.url("/v1/runs"), &json!({ "scenario": "" })).await;
    assert!(next["id"].as_u64() > created["id"].as_u64(), "{next}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn runs_are_listed_newest_first_by_pages() {
    let server = TestServer::start().await;
    let http = client();
    let body = json!({ "scenario": "[time]\nlimit_s = 1.0\n", "mode": "baseline" });
    for _ in 0..3 {
        let r = http
            .post(server.url("/v1/runs"))
            .json(&body)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 201);
    }
    let page = get_json(&http, server.url("/v1/runs?limit=2")).await;
    let ids: Vec<u64> = page["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["id"].as_u64().unwrap())
        .collect();
    assert_eq!(ids, [3, 2]);
    let next = page["next"].as_str().unwrap();
    assert_eq!(next, "/v1/runs?limit=2&before=2");
    let rest = get_json(&http, server.url(next)).await;
    assert_eq!(rest["runs"][0]["id"], 1);
    assert!(rest["next"].is_null());
    let bad = http
        .get(server.url("/v1/runs?limit=0"))
        .send()
        .await
        .unwrap();
    assert_eq!(bad.status(), 400);
    let bad = http
        .get(server.url("/v1/runs?status=done"))
        .send()
        .await
        .unwrap();
    assert_eq!(bad.status(), 400);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarted_server_serves_the_earlier_runs_and_marks_cut_off_ones_interrupted() {
    let dir = tempfile::tempdir().unwrap();
    let location = Location::File(dir.path().join("runs.db"));
    let http = client();
    let scenario = read("scenarios/cyclist_overtake.toml");

    let server = TestServer::start_with(
        &location,
        RuntimeSettings::default(),
        ServerSettings::default(),
    )
    .await;
    let finished = post_json(
        &http,
        server.url("/v1/runs"),
        &json!({ "scenario": scenario }),
    )
    .await;
    let finished_url = server.url(&format!("/v1/runs/{}", finished["id"]));
    let before = events(&http, &format!("{finished_url}/events"), None, None).await;
    assert_complete(&before);
    // A slow run, cut off by the shutdown.
    let paced = post_json(
        &http,
        server.url("/v1/runs"),
        &json!({ "scenario": scenario, "pace": 1 }),
    )
    .await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    server.stop().await;

    let server = TestServer::start_with(
        &location,
        RuntimeSettings::default(),
        ServerSettings::default(),
    )
    .await;
    let list = get_json(&http, server.url("/v1/runs")).await;
    let statuses: Vec<(u64, String)> = list["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["id"].as_u64().unwrap(),
                r["status"].as_str().unwrap().to_owned(),
            )
        })
        .collect();
    assert_eq!(
        statuses,
        [
            (paced["id"].as_u64().unwrap(), "interrupted".to_owned()),
            (finished["id"].as_u64().unwrap(), "finished".to_owned())
        ]
    );
    // The finished run: the same events, steps, replans and explanations as before.
    let finished_url = server.url(&format!("/v1/runs/{}", finished["id"]));
    let after = events(&http, &format!("{finished_url}/events"), None, None).await;
    assert_eq!(after, before);
    let replan = get_json(&http, format!("{finished_url}/replans/1")).await;
    assert_eq!(replan["stakeholder"], "driver");
    let explained = http
        .get(format!("{finished_url}/explain?t=3"))
        .send()
        .await
        .unwrap();
    assert_eq!(explained.status(), 200);
    // The interrupted run's log is closed by an `end` event.
    let cut = events(
        &http,
        &server.url(&format!("/v1/runs/{}/events", paced["id"])),
        None,
        None,
    )
    .await;
    assert_complete(&cut);
    assert_eq!(cut.last().unwrap().data["status"], "interrupted");
    // New runs get new ids.
    let next = post_json(
        &http,
        server.url("/v1/runs"),
        &json!({ "scenario": "[time]\nlimit_s = 0.5\n" }),
    )
    .await;
    assert!(next["id"].as_u64().unwrap() > paced["id"].as_u64().unwrap());
    server.stop().await;
}
