//! docs/sweeps.md and docs/figures.md stay true: their commands run as written in a fresh
//! checkout and print the lines they show, the sweep example is a valid sweep, and the table
//! of results is the sweep's own.

use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

use crate::support::{fenced_blocks, repo};

/// `scenarios/`, `stakeholders/` and `sweeps/` in a fresh directory, as a newcomer's checkout.
fn scratch_checkout() -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("a temp dir");
    for sub in ["scenarios", "stakeholders", "sweeps"] {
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

/// Runs every `cargo run -- ...` line of the doc's `sh` blocks in `dir`; a `text` block right
/// after a command's block lists lines the block's last command prints, in order (it may
/// print others: timings differ from machine to machine). Returns how many commands ran.
fn run_commands(doc: &str, name: &str, dir: &Path) -> usize {
    let blocks = fenced_blocks(doc);
    let mut ran = 0;
    for (i, (info, line, body)) in blocks.iter().enumerate() {
        if info != "sh" {
            continue;
        }
        let commands: Vec<&str> = body
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect();
        for (c, command) in commands.iter().enumerate() {
            let args = command
                .strip_prefix("cargo run -- ")
                .unwrap_or_else(|| panic!("{name}:{line}: `{command}` is not `cargo run -- ...`"));
            let args: Vec<&str> = args.split_whitespace().collect();
            let out = Command::new(env!("CARGO_BIN_EXE_reasonable"))
                .args(&args)
                .current_dir(dir)
                .output()
                .expect("the binary runs");
            let stdout = String::from_utf8_lossy(&out.stdout);
            assert!(
                out.status.success(),
                "{name}:{line}: `{command}` failed:\n{}",
                String::from_utf8_lossy(&out.stderr)
            );
            if let Some((next_info, _, expected)) = blocks.get(i + 1)
                && next_info == "text"
                && c + 1 == commands.len()
            {
                let mut printed = stdout.lines();
                for want in expected.lines() {
                    assert!(
                        printed.any(|l| l == want),
                        "{name}:{line}: `{command}` does not print {want:?} (in order):\n{stdout}"
                    );
                }
            }
            ran += 1;
        }
    }
    ran
}

/// The markdown table whose header holds `column`: its header and rows.
fn table_with(doc: &str, column: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let cells = |l: &str| -> Vec<String> {
        l.trim()
            .trim_matches('|')
            .split('|')
            .map(|c| c.trim().to_owned())
            .collect()
    };
    let lines: Vec<&str> = doc.lines().collect();
    let start = lines
        .iter()
        .position(|l| l.starts_with('|') && cells(l).iter().any(|c| c == column))
        .expect("the table");
    let header = cells(lines[start]);
    let rows = lines[start + 2..]
        .iter()
        .take_while(|l| l.starts_with('|'))
        .map(|l| cells(l))
        .collect();
    (header, rows)
}

/// Whether `shown` is `actual` as displayed: the same text, or the number rounded to the
/// digits shown.
fn shows(shown: &str, actual: &str) -> bool {
    if shown == actual {
        return true;
    }
    let (Ok(s), Ok(a)) = (shown.parse::<f64>(), actual.parse::<f64>()) else {
        return false;
    };
    let decimals = shown.split_once('.').map_or(0, |(_, d)| d.len());
    (s - a).abs() <= 0.5 * 10f64.powi(-(decimals as i32)) + 1e-12
}

#[test]
fn the_sweeps_doc_runs_as_written_and_its_table_is_the_sweeps_own() {
    let doc = std::fs::read_to_string(repo().join("docs/sweeps.md")).expect("docs/sweeps.md");
    let checkout = scratch_checkout();
    let ran = run_commands(&doc, "docs/sweeps.md", checkout.path());
    assert_eq!(ran, 2, "the --set example and the worked example");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(checkout.path().join("out/set-example/summary.json"))
            .expect("the --set example ran"),
    )
    .expect("json");
    assert_eq!(summary["overrides"][0]["key"], "driver.t_th");

    // The table: each row is the CSV's row of the same mode and swept values.
    let csv = std::fs::read_to_string(checkout.path().join("out/threshold_speed/runs.csv"))
        .expect("the worked example ran");
    let mut lines = csv.lines();
    let names: Vec<&str> = lines.next().expect("header").split(',').collect();
    let rows: Vec<HashMap<&str, &str>> = lines
        .map(|l| names.iter().copied().zip(l.split(',')).collect())
        .collect();
    let (header, shown) = table_with(&doc, "driver.threshold");
    assert!(shown.len() >= 5);
    for row in &shown {
        let value = |name: &str| &row[header.iter().position(|h| h == name).expect("column")];
        let actual = rows
            .iter()
            .find(|r| {
                ["mode", "driver.threshold", "agents.c1.speed_kmh"]
                    .iter()
                    .all(|k| r[k] == value(k))
            })
            .unwrap_or_else(|| panic!("no run for {row:?}"));
        for (name, cell) in header.iter().zip(row) {
            assert!(
                shows(cell, actual[name.as_str()]),
                "docs/sweeps.md shows {name} = {cell:?}, the sweep wrote {:?}",
                actual[name.as_str()]
            );
        }
    }
}

#[test]
fn the_sweep_file_example_is_a_valid_sweep() {
    let doc = std::fs::read_to_string(repo().join("docs/sweeps.md")).expect("docs/sweeps.md");
    let (_, line, example) = fenced_blocks(&doc)
        .into_iter()
        .find(|(info, ..)| info == "toml")
        .expect("a sweep file example");
    // Placed where its relative scenario path holds; a dry check: every point's overrides
    // are valid, so the sweep gets as far as running (a time limit of 0.1 s keeps it short).
    let checkout = scratch_checkout();
    let file = checkout.path().join("sweeps/example.toml");
    std::fs::write(
        &file,
        example.replace("\"time.limit_s\" = 60", "\"time.limit_s\" = 0.1"),
    )
    .expect("write");
    let out = Command::new(env!("CARGO_BIN_EXE_reasonable"))
        .args(["sweep", "sweeps/example.toml", "--out", "o", "--quiet"])
        .current_dir(checkout.path())
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "docs/sweeps.md:{line}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(checkout.path().join("o/runs.csv")).expect("csv");
    // 3 x 3 grid points x 4 samples x 2 modes.
    assert_eq!(csv.lines().count(), 1 + 3 * 3 * 4 * 2);
    assert!(
        csv.lines()
            .next()
            .is_some_and(|h| h.contains(",driver.t_th,"))
    );
}

#[test]
fn the_figures_doc_runs_as_written_and_its_figure_is_what_the_command_draws_today() {
    let doc = std::fs::read_to_string(repo().join("docs/figures.md")).expect("docs/figures.md");
    let checkout = scratch_checkout();
    let ran = run_commands(&doc, "docs/figures.md", checkout.path());
    assert_eq!(ran, 5, "two runs and their plot, a sweep and its plot");
    for name in ["trajectory", "scores", "speed", "lateral"] {
        let svg = std::fs::read_to_string(checkout.path().join(format!("out/figures/{name}.svg")))
            .expect("the figure");
        roxmltree::Document::parse(&svg).unwrap_or_else(|e| panic!("{name}.svg: {e}"));
        let png = std::fs::read(checkout.path().join(format!("out/figures/{name}.png")))
            .expect("the PNG");
        assert!(png.starts_with(b"\x89PNG"), "{name}.png");
    }
    for metric in [
        "time_to_goal_s",
        "min_clearance_m",
        "replanned",
        "entered_oncoming",
    ] {
        let path = checkout
            .path()
            .join(format!("out/sweep-figures/heatmap-{metric}.svg"));
        let svg = std::fs::read_to_string(&path).expect("the heat map");
        let doc = roxmltree::Document::parse(&svg).unwrap_or_else(|e| panic!("{metric}: {e}"));
        let texts: Vec<&str> = doc
            .descendants()
            .filter_map(|n| n.text())
            .map(str::trim)
            .collect();
        for panel in ["baseline", "supervised"] {
            assert!(
                texts.contains(&panel),
                "heatmap-{metric}.svg has no panel {panel}"
            );
        }
    }
    // The figure the README and this page show is what the documented command draws today
    // (`BLESS=1` rewrites it when a change of the figures is intended).
    let drawn = std::fs::read_to_string(checkout.path().join("out/figures/scores.svg"))
        .expect("scores.svg");
    let shown = repo().join("docs/img/paper-scores.svg");
    if std::env::var_os("BLESS").is_some() {
        std::fs::write(&shown, &drawn).expect("bless docs/img/paper-scores.svg");
    }
    let committed = std::fs::read_to_string(&shown).expect("docs/img/paper-scores.svg");
    assert!(
        committed == drawn,
        "docs/img/paper-scores.svg is not what `reasonable plot` draws today (BLESS=1 rewrites it)"
    );
    let readme = std::fs::read_to_string(repo().join("README.md")).expect("README.md");
    assert!(
        readme.contains("](docs/img/paper-scores.svg)"),
        "the README shows the figure"
    );
}
