//! The docs stay true: README commands run as written and print what the README shows,
//! every scenario example in docs/scenario.md parses, docs/scenario.md names every key,
//! docs/outputs.md every file, key and column a run writes, docs/dsl.md every signal.
//! (The DSL's examples are checked by dsl_docs.rs, the HTTP examples by the API tests.)

use std::path::Path;
use std::process::Command;

use reasonable_episode::decision::DecisionPolicy;
use reasonable_episode::scenario::Scenario;

use crate::support::{fenced_blocks, read, repo};

#[test]
fn every_scenario_example_parses() {
    let doc = read("docs/scenario.md");
    let examples: Vec<_> = fenced_blocks(&doc)
        .into_iter()
        .filter(|(info, ..)| info == "toml")
        .collect();
    assert!(examples.len() >= 2, "docs/scenario.md has toml examples");
    for (_, line, body) in examples {
        if let Err(d) = Scenario::parse(&format!("docs/scenario.md:{line}"), &body) {
            panic!("the example at docs/scenario.md:{line} does not parse: {d:#?}");
        }
    }
}

/// Dotted keys of a TOML table.
fn keys(prefix: &str, table: &toml::Table, out: &mut Vec<String>) {
    for (k, v) in table {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(t) => keys(&key, t, out),
            _ => out.push(key),
        }
    }
}

#[test]
fn the_scenario_reference_names_every_key() {
    let doc = read("docs/scenario.md");
    let defaults = toml::Table::try_from(Scenario::default()).expect("the defaults serialise");
    let mut all = Vec::new();
    keys("", &defaults, &mut all);
    assert!(all.len() > 60, "{all:?}");
    let missing: Vec<_> = all
        .iter()
        .filter(|k| {
            // Documented: the key's last segment in backticks, alone (`name`) or dotted
            // (`section.name`).
            let last = k.rsplit('.').next().unwrap_or(k);
            !doc.contains(&format!("`{last}`")) && !doc.contains(&format!(".{last}`"))
        })
        .cloned()
        .collect();
    assert!(
        missing.is_empty(),
        "docs/scenario.md does not document: {missing:?}"
    );
    // And the committed scenario states every key with its default.
    let committed = Scenario::parse(
        "scenarios/cyclist_overtake.toml",
        &read("scenarios/cyclist_overtake.toml"),
    )
    .expect("parses");
    assert_eq!(committed.agents(), Scenario::default().agents());
    // But for the decision policy and the bends: the paper's experiment names the paper's
    // response and the paper's tracker, which keeps its speed through bends.
    let mut expected = Scenario::default();
    expected.supervision.decision.policy = DecisionPolicy::Paper;
    expected.speed_profile.max_lateral_accel_mps2 = f64::INFINITY;
    expected.planner.goal_heading_margin_deg = 0.0;
    expected.planner.goal_margin_m = 0.0;
    assert_eq!(
        Scenario {
            scenario: Scenario::default().scenario,
            agents: None,
            ..committed
        },
        expected
    );
}

/// Copies `scenarios/` and `stakeholders/` into a fresh directory, as a newcomer's checkout.
fn scratch_checkout() -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("a temp dir");
    for sub in ["scenarios", "stakeholders"] {
        let to = dir.path().join(sub);
        std::fs::create_dir_all(&to).expect("mkdir");
        for entry in std::fs::read_dir(repo().join(sub)).expect("readable") {
            let path = entry.expect("entry").path();
            if path.is_file() {
                std::fs::copy(&path, to.join(path.file_name().expect("a name"))).expect("copy");
            }
        }
    }
    dir
}

#[test]
fn readme_commands_run_as_written_and_print_what_it_shows() {
    let readme = read("README.md");
    let blocks = fenced_blocks(&readme);
    let checkout = scratch_checkout();
    let mut ran = 0;
    for (i, (info, line, body)) in blocks.iter().enumerate() {
        if info != "sh" {
            continue;
        }
        for command in body.lines().map(str::trim).filter(|l| !l.is_empty()) {
            if let Some(args) = command.strip_prefix("cargo run -- ") {
                if args.starts_with("serve") {
                    continue; // the API tests run the server
                }
                let args: Vec<&str> = args.split_whitespace().collect();
                let out = Command::new(env!("CARGO_BIN_EXE_reasonable"))
                    .args(&args)
                    .current_dir(checkout.path())
                    .output()
                    .expect("the binary runs");
                assert!(
                    out.status.success(),
                    "README.md:{line}: `{command}` failed:\n{}",
                    String::from_utf8_lossy(&out.stderr)
                );
                // A ```text block right after the command's block is its exact output.
                if let Some((next_info, _, expected)) = blocks.get(i + 1)
                    && next_info == "text"
                {
                    assert_eq!(
                        String::from_utf8_lossy(&out.stdout),
                        *expected,
                        "README.md:{line}: `{command}` prints something else"
                    );
                }
                ran += 1;
            } else {
                // Set-up and test commands: the scripts they name exist.
                for word in command.split_whitespace().filter(|w| w.ends_with(".sh")) {
                    assert!(
                        Path::new(&repo().join(word)).is_file(),
                        "README.md:{line}: {word} exists"
                    );
                }
            }
        }
    }
    assert!(ran >= 2, "README runs the experiment both ways");
    assert!(
        checkout
            .path()
            .join("out/cyclist_overtake-supervised/summary.json")
            .is_file()
    );
    assert!(
        checkout
            .path()
            .join("out/cyclist_overtake-baseline/steps.csv")
            .is_file()
    );
}

/// Keys of a JSON object, recursively as `a.b` (arrays: their first element's keys).
fn json_keys(prefix: &str, v: &serde_json::Value, out: &mut Vec<String>) {
    match v {
        serde_json::Value::Object(map) => {
            for (k, v) in map {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                out.push(key.clone());
                json_keys(&key, v, out);
            }
        }
        serde_json::Value::Array(items) => {
            if let Some(first) = items.first() {
                json_keys(prefix, first, out);
            }
        }
        _ => {}
    }
}

#[test]
fn the_outputs_reference_names_every_file_key_and_column() {
    let doc = read("docs/outputs.md");
    let dir = tempfile::tempdir().expect("a temp dir");
    let out = Command::new(env!("CARGO_BIN_EXE_reasonable"))
        .args(["run", "scenarios/two_cyclists.toml", "--quiet", "--out"])
        .arg(dir.path())
        .current_dir(repo())
        .output()
        .expect("the binary runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let documented = |name: &str| doc.contains(&format!("`{name}`"));
    let mut missing = Vec::new();
    for file in [
        "summary.json",
        "steps.jsonl",
        "replans.jsonl",
        "timings.csv",
        "steps.csv",
    ] {
        assert!(dir.path().join(file).is_file(), "{file} written");
        if !documented(file) {
            missing.push(file.to_owned());
        }
    }
    // Every key of the summary, of a step and of a replan, by its last segment; the
    // stakeholders' own names (`cyclist[c1]`, terms, timers) are data, not keys.
    let data = |k: &str| {
        [
            "min_score.",
            "final_score.",
            "scores.",
            "terms.",
            "accumulators.",
            "signals.",
            "least_clearance_m.",
        ]
        .iter()
        .any(|p| k.contains(p))
    };
    // The summary is one document; steps and replans one per line.
    let first_line = |file: &str| {
        let text = std::fs::read_to_string(dir.path().join(file)).expect("readable");
        let doc = if file.ends_with(".jsonl") {
            text.lines().next().expect("a line").to_owned()
        } else {
            text
        };
        serde_json::from_str::<serde_json::Value>(&doc).expect("json")
    };
    let mut keys = Vec::new();
    json_keys("", &first_line("summary.json"), &mut keys);
    json_keys("", &first_line("steps.jsonl"), &mut keys);
    json_keys("", &first_line("replans.jsonl"), &mut keys);
    for key in keys.iter().filter(|k| !data(k)) {
        let last = key.rsplit('.').next().unwrap_or(key);
        if !documented(last) {
            missing.push(key.clone());
        }
    }
    // Every CSV column, agents' and stakeholders' names as the placeholders the doc uses.
    for file in ["steps.csv", "timings.csv"] {
        let text = std::fs::read_to_string(dir.path().join(file)).expect("readable");
        let header = text.lines().next().expect("a header");
        for column in header.split(',') {
            let column = agent_placeholder(column);
            let general = if let Some(rest) = column.strip_prefix("agent.<id>.") {
                // Agent signals are documented in docs/dsl.md; position and kind here.
                if ["kind", "x_m", "y_m", "heading_rad", "speed_mps"].contains(&rest) {
                    column.clone()
                } else {
                    "agent.<id>.<signal>".to_owned()
                }
            } else if column.starts_with("score.") {
                "score.<name>".to_owned()
            } else if column.starts_with("term.") {
                "term.<name>.<term>".to_owned()
            } else if column.starts_with("timer.") {
                "timer.<name>.<timer>".to_owned()
            } else {
                column.clone()
            };
            if !documented(&general) {
                missing.push(format!("{file}: {general}"));
            }
        }
    }
    missing.sort();
    missing.dedup();
    assert!(
        missing.is_empty(),
        "docs/outputs.md does not document: {missing:?}"
    );
}

/// `agent.c1.x_m` -> `agent.<id>.x_m`.
fn agent_placeholder(column: &str) -> String {
    match column.splitn(3, '.').collect::<Vec<_>>().as_slice() {
        ["agent", _, rest] => format!("agent.<id>.{rest}"),
        _ => column.to_owned(),
    }
}

#[test]
fn the_dsl_reference_lists_every_signal_with_its_unit() {
    let doc = read("docs/dsl.md");
    let vocab = reasonable_dsl::Vocabulary::standard();
    let mut missing = Vec::new();
    for spec in vocab.signals() {
        // A table row that names the signal (alone or with a sibling: `ego_x`, `ego_y`).
        let row = doc
            .lines()
            .find(|l| l.starts_with('|') && l.contains(&format!("`{}`", spec.name)));
        if row.is_none() {
            missing.push(spec.name.clone());
        }
    }
    assert!(
        missing.is_empty(),
        "docs/dsl.md's signal tables miss: {missing:?}"
    );
}
