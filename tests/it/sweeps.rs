//! `reasonable run --set` and `reasonable sweep`: overrides checked and recorded, the sweep's
//! table as CSV and Parquet, shards merged, an interrupted sweep resumed; through the real
//! binary, on small designs of the paper's experiment.

use std::path::Path;
use std::process::{Command, Output};

use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::record::Field;

fn reasonable(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_reasonable"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("runs")
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("read"))
        .expect("json")
}

#[test]
fn set_changes_the_run_and_is_recorded_in_the_summary() {
    let dir = tempfile::tempdir().expect("tmp");
    ok(&reasonable(
        &["run", "--quiet", "--out", "base"],
        dir.path(),
    ));
    ok(&reasonable(
        &[
            "run",
            "--quiet",
            "--out",
            "set",
            "--set",
            "driver.t_th=8s",
            "--set",
            "agents.c1.speed_kmh = 7 km/h",
        ],
        dir.path(),
    ));
    let (base, set) = (
        summary(&dir.path().join("base")),
        summary(&dir.path().join("set")),
    );
    assert!(base.get("overrides").is_none(), "no override, no key");
    assert_eq!(
        set["overrides"],
        serde_json::json!([
            {"key": "driver.t_th", "value": "8s"},
            {"key": "agents.c1.speed_kmh", "value": "7 km/h"},
        ])
    );
    // The driver runs out of patience 2 s earlier.
    let t = |s: &serde_json::Value| s["replans"][0]["t_s"].as_f64().expect("a replan");
    assert!(t(&set) < t(&base) - 1.5, "{} vs {}", t(&set), t(&base));
}

#[test]
fn set_errors_are_located_and_listed_together() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = reasonable(
        &[
            "run",
            "--set",
            "time.limt_s=30",
            "--set",
            "driver.t_th=8m",
            "--set",
            "time.dt_s=3",
            "--set",
            "cyclist.d_thh=3m",
            "--set",
            "oops",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    for expected in [
        "error[S0002]: unknown scenario key `time.limt_s`",
        " --> --set #1:1:1",
        "did you mean `limit_s`?",
        "error[S0004]: `driver.t_th` is time in s; `8m` is not",
        " --> --set #2:1:13",
        "error[S0003]: `time.dt_s`: 3 is out of range",
        " --> --set #3:1:11",
        "error[S0002]: stakeholder `cyclist` has no param `d_thh`",
        "error[S0002]: `oops` is not KEY=VALUE",
        "5 errors in the overrides",
    ] {
        assert!(err.contains(expected), "missing {expected:?} in:\n{err}");
    }
    assert!(!dir.path().join("out").exists(), "nothing ran");
}

const SWEEP: &str = "scenario = \"scenario.toml\"\nrepetitions = 2\n\
    [grid]\n\"driver.threshold\" = [0.6, 0.8]\n\"agents.c1.speed_kmh\" = [5, 9]\n";

/// A sweep of 8 short runs: the paper's experiment with a 25 s time limit.
pub(crate) fn sweep_dir() -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("tmp");
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scenario = std::fs::read_to_string(repo.join("scenarios/cyclist_overtake.toml"))
        .expect("scenario")
        .replace("limit_s = 60.0", "limit_s = 25.0")
        .replace(
            "\"../stakeholders/",
            &format!("\"{}/stakeholders/", repo.display()),
        );
    std::fs::write(dir.path().join("scenario.toml"), scenario).expect("write");
    std::fs::write(dir.path().join("sweep.toml"), SWEEP).expect("write");
    dir
}

/// The CSV without its wall-time column, rows sorted: what two sweeps of one design share.
pub(crate) fn content(csv: &str) -> Vec<String> {
    let header: Vec<&str> = csv.lines().next().expect("header").split(',').collect();
    let wall = header.iter().position(|h| *h == "wall_s").expect("wall_s");
    let mut rows: Vec<String> = csv
        .lines()
        .map(|l| {
            let mut cells: Vec<&str> = l.split(',').collect();
            cells.remove(wall);
            cells.join(",")
        })
        .collect();
    rows.sort();
    rows
}

#[test]
fn a_sweep_writes_one_row_per_run_as_csv_and_parquet_and_shards_merge_to_the_same_rows() {
    let dir = sweep_dir();
    let p = dir.path();
    let printed = ok(&reasonable(
        &["sweep", "sweep.toml", "--out", "all", "--jobs", "2"],
        p,
    ));
    assert!(
        printed.starts_with("8 runs: ") && printed.contains("\n  8 run now, 2 at a time, in "),
        "{printed}"
    );
    let csv = std::fs::read_to_string(p.join("all/runs.csv")).expect("csv");
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 9, "{csv}");
    let header: Vec<&str> = lines[0].split(',').collect();
    for column in [
        "run",
        "mode",
        "seed",
        "driver.threshold",
        "agents.c1.speed_kmh",
        "end",
        "time_to_goal_s",
        "replans",
        "first_replan_stakeholder",
        "first_replan_t_s",
        "min_score.driver",
        "min_score.cyclist[c1]",
        "min_clearance_m",
        "max_oncoming_intrusion_m",
        "wall_s",
    ] {
        assert!(header.contains(&column), "{column} in {header:?}");
    }
    let col = |name: &str| header.iter().position(|h| *h == name).expect("column");
    let cells: Vec<Vec<&str>> = lines[1..].iter().map(|l| l.split(',').collect()).collect();
    // Runs in order; the last key varies fastest, repetitions innermost.
    let runs: Vec<&str> = cells.iter().map(|c| c[col("run")]).collect();
    assert_eq!(runs, ["0", "1", "2", "3", "4", "5", "6", "7"]);
    // Keys in alphabetical order, the last varying fastest.
    assert_eq!(cells[2][col("driver.threshold")], "0.8");
    assert_eq!(cells[4][col("agents.c1.speed_kmh")], "9");
    // Repetitions of a deterministic run agree; a higher threshold replans earlier (the
    // driver's score falls through 0.8 before 0.6).
    let outcome = |c: &Vec<&str>| -> Vec<String> {
        [
            "end",
            "time_to_goal_s",
            "first_replan_t_s",
            "min_score.driver",
            "min_clearance_m",
        ]
        .iter()
        .map(|n| c[col(n)].to_owned())
        .collect()
    };
    assert_eq!(outcome(&cells[0]), outcome(&cells[1]));
    assert_eq!((cells[0][col("seed")], cells[1][col("seed")]), ("1", "2"));
    assert_ne!(
        outcome(&cells[0]),
        outcome(&cells[2]),
        "the cyclist's speed matters"
    );
    let first = |c: &Vec<&str>| c[col("first_replan_t_s")].parse::<f64>().expect("a replan");
    assert!(first(&cells[2]) < first(&cells[0]), "{csv}");
    assert!(
        cells[..4]
            .iter()
            .all(|c| c[col("first_replan_stakeholder")] == "driver")
    );

    // The Parquet file holds the same rows and columns.
    let file = std::fs::File::open(p.join("all/runs.parquet")).expect("parquet");
    let reader = SerializedFileReader::new(file).expect("a parquet file");
    assert_eq!(reader.metadata().file_metadata().num_rows(), 8);
    let names: Vec<String> = reader
        .metadata()
        .file_metadata()
        .schema_descr()
        .columns()
        .iter()
        .map(|c| c.name().to_owned())
        .collect();
    assert_eq!(names, header);
    for (i, row) in reader.get_row_iter(None).expect("rows").enumerate() {
        let row = row.expect("a row");
        let fields: Vec<(&String, &Field)> = row.get_column_iter().collect();
        assert_eq!(fields[col("run")].1, &Field::Long(i as i64));
        let threshold: f64 = cells[i][col("driver.threshold")].parse().expect("number");
        assert_eq!(fields[col("driver.threshold")].1, &Field::Double(threshold));
        assert_eq!(
            fields[col("end")].1,
            &Field::Str(cells[i][col("end")].to_owned())
        );
        match (
            fields[col("first_replan_t_s")].1,
            cells[i][col("first_replan_t_s")],
        ) {
            (Field::Double(v), text) => assert_eq!(v.to_string(), text),
            (other, text) => panic!("{other:?} for {text}"),
        }
    }

    // Four shards, run apart (in any order), merged: the same rows.
    for k in [3, 1, 4, 2] {
        let out = format!("shard-{k}");
        ok(&reasonable(
            &[
                "sweep",
                "sweep.toml",
                "--out",
                &out,
                "--shard",
                &format!("{k}/4"),
                "-q",
            ],
            p,
        ));
        let shard = std::fs::read_to_string(p.join(&out).join("runs.csv")).expect("csv");
        assert_eq!(shard.lines().count(), 3, "2 runs in shard {k}");
    }
    let merged = ok(&reasonable(
        &[
            "sweep", "merge", "shard-2", "shard-4", "shard-1", "shard-3", "--out", "merged",
        ],
        p,
    ));
    assert!(
        merged.starts_with("merged 8 runs from 4 directories"),
        "{merged}"
    );
    let merged = std::fs::read_to_string(p.join("merged/runs.csv")).expect("csv");
    assert_eq!(content(&merged), content(&csv));
    // A shard missing: no merge.
    let out = reasonable(
        &["sweep", "merge", "shard-1", "shard-2", "--out", "part"],
        p,
    );
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("4 of 8 runs are in none"));
}

#[test]
fn an_interrupted_sweep_resumes_where_it_stopped() {
    let dir = sweep_dir();
    let p = dir.path();
    std::fs::write(
        p.join("sweep.toml"),
        SWEEP.replace("repetitions = 2", "repetitions = 1"),
    )
    .expect("write");
    ok(&reasonable(&["sweep", "sweep.toml", "--out", "s", "-q"], p));
    let full = std::fs::read_to_string(p.join("s/runs.csv")).expect("csv");
    // As if killed after two runs and in the middle of writing the third.
    let rows = std::fs::read_to_string(p.join("s/rows.jsonl")).expect("rows");
    let kept: Vec<&str> = rows.split_inclusive('\n').take(3).collect();
    let cut = format!("{}{}", kept[0..2].concat(), &kept[2][..kept[2].len() / 2]);
    std::fs::write(p.join("s/rows.jsonl"), cut).expect("write");
    std::fs::remove_file(p.join("s/runs.csv")).expect("rm");
    let out = reasonable(&["sweep", "sweep.toml", "--out", "s"], p);
    let printed = ok(&out);
    assert!(printed.contains("\n  2 run now, "), "{printed}");
    let resumed = std::fs::read_to_string(p.join("s/runs.csv")).expect("csv");
    assert_eq!(content(&resumed), content(&full));
    let lines = std::fs::read_to_string(p.join("s/rows.jsonl")).expect("rows");
    assert_eq!(lines.lines().count(), 4);
    // Another design in the same directory is refused.
    std::fs::write(p.join("sweep.toml"), SWEEP).expect("write");
    let out = reasonable(&["sweep", "sweep.toml", "--out", "s"], p);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("holds another sweep"));
}

#[test]
fn a_sweep_with_invalid_points_runs_nothing() {
    let dir = sweep_dir();
    let p = dir.path();
    std::fs::write(
        p.join("sweep.toml"),
        "scenario = \"scenario.toml\"\n[grid]\n\"driver.threshold\" = [0.5, 1.5]\n\"time.dt_s\" = [0.1, 7]\n",
    )
    .expect("write");
    let out = reasonable(&["sweep", "sweep.toml", "--out", "s"], p);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("3 of 4 points have invalid overrides"),
        "{err}"
    );
    assert!(err.contains("--> point 1 #2:1:11"), "{err}");
    assert!(!p.join("s/rows.jsonl").exists());
}

#[test]
fn repetitions_of_a_stochastic_scenario_are_different_draws_recorded_by_seed() {
    let dir = sweep_dir();
    let p = dir.path();
    let scenario = std::fs::read_to_string(p.join("scenario.toml")).expect("scenario");
    std::fs::write(
        p.join("scenario.toml"),
        format!(
            "{scenario}\n[noise]\nseed = 10\n[noise.perception]\nposition_m = 0.3\n\
             [noise.motion]\nspeed_change_kmh = 2.0\nheading_jitter_deg = 5.0\n"
        ),
    )
    .expect("write");
    std::fs::write(
        p.join("sweep.toml"),
        "scenario = \"scenario.toml\"\nrepetitions = 3\n[grid]\n\"noise.seed\" = [10, 20]\n",
    )
    .expect("write");
    ok(&reasonable(&["sweep", "sweep.toml", "--out", "s", "-q"], p));
    let csv = std::fs::read_to_string(p.join("s/runs.csv")).expect("csv");
    let lines: Vec<&str> = csv.lines().collect();
    let header: Vec<&str> = lines[0].split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let cells: Vec<Vec<&str>> = lines[1..].iter().map(|l| l.split(',').collect()).collect();
    let seeds: Vec<&str> = cells.iter().map(|c| c[col("noise_seed")]).collect();
    // The point's `noise.seed` plus the repetition.
    assert_eq!(seeds, ["10", "11", "12", "20", "21", "22"], "{csv}");
    let clearances: std::collections::BTreeSet<&str> =
        cells.iter().map(|c| c[col("min_clearance_m")]).collect();
    assert_eq!(clearances.len(), 6, "six draws, six outcomes: {csv}");
    // A deterministic sweep leaves the column empty.
    let plain = sweep_dir();
    std::fs::write(
        plain.path().join("sweep.toml"),
        "scenario = \"scenario.toml\"\n[grid]\n\"driver.threshold\" = [0.7]\n",
    )
    .expect("write");
    ok(&reasonable(
        &["sweep", "sweep.toml", "--out", "s", "-q"],
        plain.path(),
    ));
    let csv = std::fs::read_to_string(plain.path().join("s/runs.csv")).expect("csv");
    let header: Vec<&str> = csv.lines().next().expect("header").split(',').collect();
    let row: Vec<&str> = csv.lines().nth(1).expect("a row").split(',').collect();
    let at = header
        .iter()
        .position(|h| *h == "noise_seed")
        .expect("noise_seed");
    assert_eq!(row[at], "");
}
