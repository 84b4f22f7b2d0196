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
        "min_distance_to_vru_m",
    ] {
        assert!(summary.get(key).is_some(), "summary.json has {key}");
    }
    let replan = &summary["replans"][0];
    for key in ["t_s", "stakeholder", "term", "score", "threshold"] {
        assert!(replan.get(key).is_some(), "a replan has {key}");
    }
    let steps = std::fs::read_to_string(dir.path().join("o/steps.jsonl")).expect("read");
    let first: serde_json::Value =
        serde_json::from_str(steps.lines().next().expect("a line")).expect("json");
    assert_eq!(first["stakeholders"][2]["name"], "driver");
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
        "stakeholder me \"me\" {\n    reason r \"r\" = vru_distnce\n    score = product(r)\n}\n",
    )
    .expect("write");
    let out = reasonable(&["run", "--stakeholders", "bad.reasons"], dir.path());
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.reasons:2:20") && err.contains("did you mean `vru_distance`"),
        "{err}"
    );
    let missing = reasonable(&["run", "--stakeholders", "nowhere.reasons"], dir.path());
    assert_eq!(missing.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("cannot read `nowhere.reasons`"));
}
