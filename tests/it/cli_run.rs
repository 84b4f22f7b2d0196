//! `reasonable run`: outputs and errors, through the real binary.

use std::process::Command;

fn reasonable(args: &[&str], dir: &std::path::Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_reasonable"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("runs")
}

#[test]
fn a_run_writes_every_output_file_and_the_summary_fields() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = reasonable(&["run", "--quiet", "--out", "o"], dir.path());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.stdout.is_empty(), "--quiet prints nothing");
    for f in [
        "steps.csv",
        "steps.jsonl",
        "replans.jsonl",
        "summary.json",
        "timings.csv",
    ] {
        assert!(dir.path().join("o").join(f).is_file(), "{f}");
    }
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("o/summary.json")).expect("read"),
    )
    .expect("json");
    for key in [
        "reached_goal",
        "time_to_goal_s",
        "collision",
        "replans",
        "min_score",
        "max_oncoming_intrusion_m",
        "time_in_oncoming_lane_s",
        "max_lateral_accel_mps2",
        "max_jerk_mps3",
        "lane_changes",
        "off_road",
        "agents",
    ] {
        assert!(summary.get(key).is_some(), "summary.json has {key}");
    }
    // The paper's pass, measured between the bodies: about half a metre, at about 28 km/h;
    // the paper's reference-point distance is larger (1.7 m).
    let c1 = &summary["agents"][0];
    assert_eq!(c1["id"], "c1");
    assert_eq!(c1["kind"], "cyclist");
    let clearance = c1["min_clearance_m"].as_f64().expect("a number");
    let reference = c1["min_ref_distance_m"].as_f64().expect("a number");
    assert!((0.3..0.8).contains(&clearance), "{clearance}");
    assert!(reference > clearance + 1.0, "{reference} vs {clearance}");
    let speed = c1["ego_speed_at_min_clearance_mps"]
        .as_f64()
        .expect("a number");
    assert!(speed * 3.6 > 20.0, "{speed}");
    let replan = &summary["replans"][0];
    for key in ["t_s", "stakeholder", "term", "score", "threshold"] {
        assert!(replan.get(key).is_some(), "a replan has {key}");
    }
    let steps = std::fs::read_to_string(dir.path().join("o/steps.jsonl")).expect("read");
    let first: serde_json::Value =
        serde_json::from_str(steps.lines().next().expect("a line")).expect("json");
    assert_eq!(first["stakeholders"][1]["name"], "cyclist[c1]");
    assert_eq!(first["stakeholders"][2]["name"], "driver");
    assert!(first["agents"][0]["signals"]["clearance"].is_number());
}

/// `eval` reads a run's own steps.csv and steps.jsonl, and scores them as the run did.
#[test]
fn eval_of_a_runs_own_steps_gives_the_runs_scores() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = reasonable(&["run", "--quiet", "--out", "o"], dir.path());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stakeholders = concat!(env!("CARGO_MANIFEST_DIR"), "/stakeholders");
    let steps = std::fs::read_to_string(dir.path().join("o/steps.jsonl")).expect("read");
    let recorded: Vec<f64> = steps
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).expect("json");
            v["stakeholders"]
                .as_array()
                .expect("scores")
                .iter()
                .find(|s| s["name"] == "cyclist[c1]")
                .and_then(|s| s["score"].as_f64())
                .expect("the cyclist's score")
        })
        .collect();
    for file in ["o/steps.csv", "o/steps.jsonl"] {
        let eval = reasonable(
            &["eval", stakeholders, "--signals", file, "--format", "csv"],
            dir.path(),
        );
        assert!(
            eval.status.success(),
            "{file}: {}",
            String::from_utf8_lossy(&eval.stderr)
        );
        let table = String::from_utf8_lossy(&eval.stdout).into_owned();
        let mut lines = table.lines();
        let header: Vec<&str> = lines.next().expect("header").split(',').collect();
        let col = header
            .iter()
            .position(|h| *h == "cyclist[c1]")
            .expect("column");
        let scores: Vec<f64> = lines
            .map(|l| {
                l.split(',')
                    .nth(col)
                    .expect("cell")
                    .parse()
                    .expect("number")
            })
            .collect();
        assert_eq!(scores.len(), recorded.len(), "{file}");
        // Same signals, same reasons, same steps: the same bits.
        for (k, (a, b)) in scores.iter().zip(&recorded).enumerate() {
            assert_eq!(a.to_bits(), b.to_bits(), "{file}, step {k}: {a} vs {b}");
        }
    }
}

#[test]
fn a_broken_scenario_is_reported_at_its_line_and_nothing_runs() {
    let dir = tempfile::tempdir().expect("tmp");
    std::fs::write(
        dir.path().join("s.toml"),
        "[time]\ndt_s = 0.0\n[vru]\nspeed_kmh = -3\n",
    )
    .expect("write");
    let out = reasonable(
        &["run", "s.toml", "--stakeholders", "x.reasons"],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--> s.toml:2:8") && err.contains("--> s.toml:4:13"),
        "{err}"
    );
    assert!(err.contains("allowed: 0.001 ..= 1"), "{err}");
    assert!(!dir.path().join("out").exists());
}

#[test]
fn broken_stakeholder_files_stop_the_run_with_their_diagnostics() {
    let dir = tempfile::tempdir().expect("tmp");
    std::fs::write(
        dir.path().join("bad.reasons"),
        "stakeholder me \"me\" {\n    reason r \"r\" = goal_distnce\n    score = product(r)\n}\n",
    )
    .expect("write");
    let out = reasonable(&["run", "--stakeholders", "bad.reasons"], dir.path());
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.reasons:2:20") && err.contains("did you mean `goal_distance`"),
        "{err}"
    );
    let missing = reasonable(&["run", "--stakeholders", "nowhere.reasons"], dir.path());
    assert_eq!(missing.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("cannot read `nowhere.reasons`"));
}
