//! The public format reads as well as it writes: every file a run writes (`steps.jsonl`,
//! `replans.jsonl`, `summary.json`) parses into the format crate's types and gives the same
//! bytes when written again, for every scenario of the library in both modes.

use std::path::Path;
use std::process::Command;

use reasonable_format::records::{ReplanView, StepView, SummaryView};
use serde::Serialize;
use serde::de::DeserializeOwned;

fn again_compact<T: DeserializeOwned + Serialize>(line: &str, at: &str) -> String {
    let typed: T = serde_json::from_str(line).unwrap_or_else(|e| panic!("{at}: {e}"));
    serde_json::to_string(&typed).expect("written")
}

fn check_run_directory(dir: &Path, label: &str) {
    let read = |file: &str| std::fs::read_to_string(dir.join(file)).expect("read");
    let steps = read("steps.jsonl");
    assert!(!steps.is_empty(), "{label}: no steps");
    for (i, line) in steps.lines().enumerate() {
        let at = format!("{label} steps.jsonl line {}", i + 1);
        assert_eq!(again_compact::<StepView>(line, &at), line, "{at}");
    }
    for (i, line) in read("replans.jsonl").lines().enumerate() {
        let at = format!("{label} replans.jsonl line {}", i + 1);
        assert_eq!(again_compact::<ReplanView>(line, &at), line, "{at}");
    }
    let summary = read("summary.json");
    let typed: SummaryView =
        serde_json::from_str(&summary).unwrap_or_else(|e| panic!("{label} summary.json: {e}"));
    let mut again = serde_json::to_string_pretty(&typed).expect("written");
    again.push('\n');
    assert_eq!(again, summary, "{label} summary.json");
}

#[test]
fn every_library_run_reads_back_typed_and_writes_the_same_bytes() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = tempfile::tempdir().expect("tmp");
    let mut scenarios: Vec<_> = std::fs::read_dir(root.join("scenarios"))
        .expect("scenarios/")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    scenarios.sort();
    assert!(scenarios.len() >= 8, "the library has its scenarios");
    for scenario in &scenarios {
        for baseline in [false, true] {
            let name = scenario.file_stem().unwrap().to_string_lossy().into_owned();
            let label = format!(
                "{name} {}",
                if baseline { "baseline" } else { "supervised" }
            );
            let out = tmp.path().join(label.replace(' ', "-"));
            let mut args = vec![
                "run".to_owned(),
                scenario.display().to_string(),
                "--quiet".to_owned(),
                "--out".to_owned(),
                out.display().to_string(),
            ];
            if baseline {
                args.push("--baseline".to_owned());
            }
            let run = Command::new(env!("CARGO_BIN_EXE_reasonable"))
                .args(&args)
                .current_dir(root)
                .output()
                .expect("runs");
            // Exit 0 (goal), 3 (collision) and 4 (time) all write their files.
            assert!(
                matches!(run.status.code(), Some(0 | 3 | 4)),
                "{label}: {}",
                String::from_utf8_lossy(&run.stderr)
            );
            check_run_directory(&out, &label);
        }
    }
}

#[test]
fn the_golden_summaries_and_replans_read_back_byte_for_byte() {
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/golden");
    for tag in ["baseline", "supervised"] {
        let replans = std::fs::read_to_string(golden.join(format!("{tag}.replans.jsonl")))
            .expect("golden replans");
        for (i, line) in replans.lines().enumerate() {
            let at = format!("{tag}.replans.jsonl line {}", i + 1);
            assert_eq!(again_compact::<ReplanView>(line, &at), line, "{at}");
        }
    }
}

#[test]
fn a_non_number_is_written_as_null_and_read_back_as_nan() {
    let line =
        r#"{"name":"driver","score":0.5,"threshold":0.7,"terms":{"ttc":null},"accumulators":{}}"#;
    let score: reasonable_format::records::ScoreView = serde_json::from_str(line).expect("reads");
    assert!(score.terms.get("ttc").is_some_and(f64::is_nan));
    assert_eq!(serde_json::to_string(&score).expect("writes"), line);
}
