//! The `check` and `eval` subcommands, run as the real binary.

use std::path::Path;
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_reasonable"))
        .current_dir(Path::new(env!("CARGO_MANIFEST_DIR")))
        .args(args)
        .output()
        .expect("run reasonable")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn check_the_paper_stakeholders_by_glob_and_by_directory() {
    // What `reasonable check stakeholders/*` expands to.
    let mut files: Vec<String> =
        std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("stakeholders"))
            .expect("dir")
            .map(|e| {
                format!(
                    "stakeholders/{}",
                    e.expect("entry").file_name().to_string_lossy()
                )
            })
            .collect();
    files.sort();
    let mut args = vec!["check"];
    args.extend(files.iter().map(String::as_str));
    let out = run(&args);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let out = run(&["check", "stakeholders"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
}

#[test]
fn check_json_lists_stakeholders_and_diagnostics() {
    let out = run(&[
        "check",
        "--format",
        "json",
        "stakeholders",
        "tests/data/warn/printed_vru_formula.reasons",
    ]);
    // The warn file redeclares `cyclist`: an error.
    assert_eq!(out.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(v["ok"], false);
    let codes: Vec<&str> = v["diagnostics"]
        .as_array()
        .expect("array")
        .iter()
        .filter_map(|d| d["code"].as_str())
        .collect();
    assert!(codes.contains(&"E0101"), "{codes:?}");
    let d = &v["diagnostics"][0];
    for key in [
        "severity", "code", "message", "file", "line", "column", "span", "label", "hint",
    ] {
        assert!(d.get(key).is_some(), "missing {key} in {d}");
    }

    let out = run(&["check", "--format", "json", "stakeholders"]);
    assert_eq!(out.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let names: Vec<&str> = v["stakeholders"]
        .as_array()
        .expect("array")
        .iter()
        .filter_map(|s| s["name"].as_str())
        .collect();
    assert_eq!(names, vec!["cyclist", "driver", "policymaker"]);
    assert_eq!(v["stakeholders"][1]["terms"][0]["title"], "time efficiency");
}

#[test]
fn check_missing_file_is_an_error() {
    let out = run(&["check", "no/such/file.reasons"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("cannot read `no/such/file.reasons`"));
}

#[test]
fn eval_table_matches_the_equations() {
    let out = run(&[
        "eval",
        "stakeholders",
        "--signals",
        "tests/data/traces/following.csv",
    ]);
    let stdout = text(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let lines: Vec<&str> = stdout.lines().collect();
    let header: Vec<&str> = lines[0].split_whitespace().collect();
    assert_eq!(
        header,
        vec![
            "step",
            "t",
            "cyclist[c1]",
            "cyclist[c1].safety",
            "cyclist[c1].comfort",
            "cyclist[c1].t_close",
            "driver",
            "driver.efficiency",
            "driver.t_behind",
            "policymaker",
            "policymaker.lane"
        ]
    );
    assert_eq!(lines.len(), 16);
    // Row of t = 11 s: t_behind = 12 s (1 s steps, counted at each step), so the driver
    // scores e^(-0.2 · 2) = 0.6703; the cyclist is 7.5 m away: e^(0.2 · (7.5 - 8)) = 0.9048.
    let row: Vec<&str> = lines[12].split_whitespace().collect();
    assert_eq!(row[1], "11.00");
    assert_eq!(row[6], format!("{:.4}", (-0.4f64).exp()));
    assert_eq!(row[3], format!("{:.4}", (-0.1f64).exp()));
    // Last row: in the oncoming lane by 0.5 m: e^(-0.1); no longer behind: driver back to 1.
    let last: Vec<&str> = lines[15].split_whitespace().collect();
    assert_eq!(last[9], format!("{:.4}", (-0.1f64).exp()));
    assert_eq!(last[6], "1.0000");
}

#[test]
fn eval_csv_and_json_lines_traces_agree() {
    let a = run(&[
        "eval",
        "stakeholders",
        "--signals",
        "tests/data/traces/following.csv",
        "--format",
        "csv",
    ]);
    let b = run(&[
        "eval",
        "stakeholders",
        "--signals",
        "tests/data/traces/following.jsonl",
        "--format",
        "csv",
    ]);
    assert_eq!(a.status.code(), Some(0), "{}", text(&a.stderr));
    assert_eq!(b.status.code(), Some(0), "{}", text(&b.stderr));
    assert_eq!(text(&a.stdout), text(&b.stdout));
    let first_data = text(&a.stdout)
        .lines()
        .nth(1)
        .map(str::to_string)
        .unwrap_or_default();
    assert!(
        first_data.starts_with("1,0,1,1,1,0,1,1,1,1,1"),
        "{first_data}"
    );
}

#[test]
fn eval_explains_why_a_score_fell() {
    let out = run(&[
        "eval",
        "stakeholders",
        "--signals",
        "tests/data/traces/following.csv",
        "--explain",
    ]);
    assert_eq!(out.status.code(), Some(0));
    let stderr = text(&out.stderr);
    assert!(
        stderr.contains("t = 11.00 s: the driver's score 0.670 fell below its threshold 0.7"),
        "{stderr}"
    );
    assert!(
        stderr.contains(
            "time efficiency = 0.670: the car had been held up behind the road user ahead for 12 s, more than the 10 s tolerated"
        ),
        "{stderr}"
    );
}

#[test]
fn eval_names_the_missing_signals() {
    let out = run(&[
        "eval",
        "stakeholders",
        "--signals",
        "tests/data/traces/missing_signal.csv",
    ]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = text(&out.stderr);
    assert!(
        stderr.contains("the trace lacks a signal the stakeholders read"),
        "{stderr}"
    );
    assert!(stderr.contains("agent.c1.ref_gap (m)"), "{stderr}");
    assert!(
        stderr.contains("did you mean `agent.c1.refgap`?"),
        "{stderr}"
    );
}

#[test]
fn eval_refuses_broken_stakeholders_and_bad_dt() {
    let out = run(&[
        "eval",
        "tests/data/err/unknown_signal.reasons",
        "--signals",
        "tests/data/traces/following.csv",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("error[E0201]"));
    let out = run(&[
        "eval",
        "stakeholders",
        "--signals",
        "tests/data/traces/following.csv",
        "--dt-s=-1",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("--dt-s must be a positive number"));
}
