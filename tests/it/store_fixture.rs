//! A database written by an earlier build still reads: `tests/data/store/v1.db` was written by
//! the build before records carried their version (schema 1: a supervised paper run cut at
//! 13 s, with its replan at 11.7 s, and a 1 s baseline run), and `v1.expected.json` holds
//! what that build's API answered for it. Today's build migrates a copy and must answer the
//! same, field for field, but for what the public format changed since, stated here: format
//! 2 gives a step's agents (`agents: [{id, kind, x_m, y_m, heading_rad, speed_mps}]`) where
//! format 1 gave its one VRU's position (`vru: {x_m, y_m}`); records of that time knew the
//! VRU only as the cyclist `c1`, without its heading or speed (`null`), nor how it stood to
//! the ego (its `signals` are empty). The summary's `min_distance_to_vru_m` (the only
//! distance then measured, between the reference points) is agent `c1`'s
//! `min_ref_distance_m`, its body clearances and the ego measures added since unknown
//! (`null`). A step's signals about the VRU are its agent's, under today's names
//! (`vru_distance` is `ref_distance`, `vru_gap` `ref_gap`, `vru_speed` `agent_speed`; the
//! others are dropped). An explanation now comes from today's paper stakeholders, whose
//! cyclist is bound to each cyclist: it is `cyclist[c1]`, "the cyclist c1".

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
    for run in ["run_1", "run_2"] {
        let mut then = expected[run].clone();
        if let Some(summary) = then.get_mut("summary").and_then(Value::as_object_mut) {
            let distance = summary.remove("min_distance_to_vru_m").unwrap();
            for key in [
                "time_in_oncoming_lane_s",
                "max_lateral_accel_mps2",
                "max_jerk_mps3",
            ] {
                summary.insert(key.into(), Value::Null);
            }
            summary.insert("lane_changes".into(), 0.into());
            summary.insert("plan_refreshes".into(), 0.into());
            summary.insert(
                "agents".into(),
                serde_json::json!([{
                    "id": "c1", "kind": "cyclist", "min_clearance_m": null,
                    "min_clearance_t_s": null, "ego_speed_at_min_clearance_mps": null,
                    "min_clearance_alongside_m": null, "min_ref_distance_m": distance,
                    "min_ttc_s": null,
                }]),
            );
        }
        // Schema 4 (replicas, issue 25) names the process that ran a run; a run of schema 1
        // has none.
        then["replica"] = Value::Null;
        let id = &run[4..];
        assert_eq!(
            get_json(&http, &url(&format!("runs/{id}"))).await,
            then,
            "{run}"
        );
    }
    // Replans of that time made no decision among candidates (the paper's policy).
    let mut then = expected["replans_1"].clone();
    for replan in then.as_array_mut().unwrap() {
        replan["decision"] = Value::Null;
    }
    assert_eq!(get_json(&http, &url("runs/1/replans")).await, then);
    let mut then = expected["explain_1_t5"].clone();
    let cyclist = &mut then["stakeholders"][1];
    assert_eq!(cyclist["name"], "cyclist");
    cyclist["name"] = "cyclist[c1]".into();
    cyclist["title"] = "the cyclist c1".into();
    assert_eq!(get_json(&http, &url("runs/1/explain?t=5")).await, then);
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
        let signals = step["signals"].as_object_mut().unwrap();
        let mut agent_signals = serde_json::Map::new();
        for (old, today) in [
            ("vru_distance", Some("ref_distance")),
            ("vru_gap", Some("ref_gap")),
            ("vru_speed", Some("agent_speed")),
            ("behind_vru", None),
            ("vru_lateral_distance", None),
        ] {
            let value = signals.remove(old).unwrap();
            if let Some(today) = today {
                agent_signals.insert(today.into(), value);
            }
        }
        step.insert(
            "agents".into(),
            serde_json::json!([{
                "id": "c1", "kind": "cyclist", "x_m": vru["x_m"], "y_m": vru["y_m"],
                "heading_rad": null, "speed_mps": null, "signals": agent_signals,
            }]),
        );
    }
    assert_eq!(steps, then);
    server.stop().await;
}
