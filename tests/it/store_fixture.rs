//! A database written by an earlier build still reads: `tests/data/store/v1.db` was written by
//! the build before records carried their version (schema 1: a supervised paper run cut at
//! 13 s, with its replan at 11.7 s, and a 1 s baseline run), and `v1.expected.json` holds
//! what that build's API answered for it. Today's build migrates a copy and must answer the
//! same, field for field, but for what the public format changed since, stated here: format
//! 2 gives a step's agents (`agents: [{id, kind, x_m, y_m, heading_rad, speed_mps}]`) where
//! format 1 gave its one VRU's position (`vru: {x_m, y_m}`); records of that time knew the
//! VRU only as the cyclist `c1`, without its heading or speed (`null`).

use reasonable_service::runtime::RuntimeSettings;
use reasonable_service::server::ServerSettings;
use reasonable_service::store::Location;
use serde_json::Value;

use crate::support::{TestServer, client, get_json, repo};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_database_of_the_first_schema_reads_as_it_did() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("v1.db");
    std::fs::copy(repo().join("tests/data/store/v1.db"), &db).unwrap();
    let expected: Value = serde_json::from_str(
        &std::fs::read_to_string(repo().join("tests/data/store/v1.expected.json")).unwrap(),
    )
    .unwrap();
    let server = TestServer::start_with(
        &Location::File(db),
        RuntimeSettings::default(),
        ServerSettings::default(),
    )
    .await;
    let http = client();
    let url = |path: &str| format!("{}/v1/{path}", server.base);
    assert_eq!(get_json(&http, &url("runs/1")).await, expected["run_1"]);
    assert_eq!(get_json(&http, &url("runs/2")).await, expected["run_2"]);
    assert_eq!(
        get_json(&http, &url("runs/1/replans")).await,
        expected["replans_1"]
    );
    assert_eq!(
        get_json(&http, &url("runs/1/explain?t=5")).await,
        expected["explain_1_t5"]
    );
    let mut steps = get_json(&http, &url("runs/1/steps")).await;
    let all = steps["steps"].as_array().unwrap().len();
    assert_eq!(all, 131);
    let every_10th: Vec<Value> = steps["steps"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["step"].as_u64().unwrap() % 10 == 0)
        .cloned()
        .collect();
    steps["steps"] = Value::Array(every_10th);
    let mut then = expected["steps_1_every_10th"].clone();
    for step in then["steps"].as_array_mut().unwrap() {
        let step = step.as_object_mut().unwrap();
        let vru = step.remove("vru").unwrap();
        step.insert(
            "agents".into(),
            serde_json::json!([{
                "id": "c1", "kind": "cyclist", "x_m": vru["x_m"], "y_m": vru["y_m"],
                "heading_rad": null, "speed_mps": null,
            }]),
        );
    }
    assert_eq!(steps, then);
    server.stop().await;
}
