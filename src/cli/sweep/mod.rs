//! `reasonable sweep SWEEP.toml --out DIR`: many closed-loop runs of one scenario over a
//! design of overrides, on every core, one row per run (docs/sweeps.md).
//!
//! The directory holds `sweep.json` (what the sweep is: the design's fingerprint, the shard),
//! `rows.jsonl` (one line per finished run, appended as runs finish: an interrupted sweep
//! resumes from it) and, once every run of the shard is done, `runs.csv` and `runs.parquet`
//! sorted by run. `reasonable sweep merge DIR... --out DIR` joins the shards of one design.

mod design;
mod table;

use std::collections::BTreeMap;
use std::fs;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::cli::run::{Inputs, Malformed};
use design::{Design, ModeName, RunSpec};
use reasonable_episode::episode::Episode;
use reasonable_format::records::{EndReasonView, SummaryView};
use reasonable_supervisor::Mode;
use table::{Row, Table};

#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub(crate) struct Args {
    #[command(subcommand)]
    pub command: Option<SweepCommand>,
    /// The sweep file (TOML, docs/sweeps.md).
    #[arg(value_name = "SWEEP", required = true)]
    pub file: Option<PathBuf>,
    /// The sweep's directory; run again with the same one to resume. Default:
    /// `out/<sweep file name>`.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Runs at once. Default: the number of cores.
    #[arg(long, short, value_name = "N")]
    pub jobs: Option<usize>,
    /// Run only shard K of N (1 <= K <= N): the runs whose number is K-1 modulo N. Each shard
    /// writes its own directory; `reasonable sweep merge` joins them.
    #[arg(long, value_name = "K/N", value_parser = parse_shard)]
    pub shard: Option<Shard>,
    /// Print nothing but errors (no progress bar, no summary).
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Debug, clap::Subcommand)]
pub(crate) enum SweepCommand {
    /// Join the directories of a sweep's shards into one table.
    Merge(MergeArgs),
}

#[derive(Debug, clap::Args)]
pub(crate) struct MergeArgs {
    /// The shards' directories (each from `sweep --shard K/N`).
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Where to write the merged rows.jsonl, runs.csv and runs.parquet.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// `--shard K/N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct Shard {
    pub k: u64,
    pub n: u64,
}

impl Shard {
    fn holds(self, run: u64) -> bool {
        run % self.n == self.k - 1
    }
}

fn parse_shard(text: &str) -> Result<Shard, String> {
    let bad = || format!("`{text}`: give K/N with 1 <= K <= N, e.g. 1/4");
    let (k, n) = text.split_once('/').ok_or_else(bad)?;
    let (k, n): (u64, u64) = (
        k.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if k == 0 || k > n {
        return Err(bad());
    }
    Ok(Shard { k, n })
}

/// What a sweep directory holds: checked when it resumes and when shards are merged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SweepInfo {
    /// The sweep file as given.
    sweep: String,
    /// A hash of the expanded design and the scenario's text: the same for every shard of one
    /// sweep, different when either changed.
    fingerprint: String,
    /// Runs in the whole design.
    runs: u64,
    shard: Option<Shard>,
    /// The swept keys, in column order.
    keys: Vec<String>,
}

pub(crate) fn run(args: Args) -> ExitCode {
    let result = match (&args.command, &args.file) {
        (Some(SweepCommand::Merge(m)), _) => merge(m),
        (None, Some(file)) => sweep(&args, file),
        (None, None) => Err("give a sweep file".to_owned()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::from(1)
        }
    }
}

fn sweep(args: &Args, file: &Path) -> Result<(), String> {
    let started = Instant::now();
    let text =
        fs::read_to_string(file).map_err(|e| format!("cannot read `{}`: {e}", file.display()))?;
    let design = Design::parse(file, &text)?;
    let inputs = Inputs::load(design.scenario.as_deref(), &design.stakeholders)?;
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = file.file_stem().unwrap_or_default().to_string_lossy();
        PathBuf::from("out").join(stem.as_ref())
    });
    let info = SweepInfo {
        sweep: file.display().to_string(),
        fingerprint: fingerprint(&design, &inputs.scenario_text),
        runs: design.runs.len() as u64,
        shard: args.shard,
        keys: design.keys.clone(),
    };
    let mine: Vec<&RunSpec> = design
        .runs
        .iter()
        .filter(|r| args.shard.is_none_or(|s| s.holds(r.run)))
        .collect();
    validate(&inputs, &mine)?;

    fs::create_dir_all(&out).map_err(|e| format!("cannot create `{}`: {e}", out.display()))?;
    let info_path = out.join("sweep.json");
    if info_path.exists() {
        let before: SweepInfo = read_json(&info_path)?;
        if before.fingerprint != info.fingerprint || before.shard != info.shard {
            return Err(format!(
                "`{}` holds another sweep (or another shard, or the scenario changed): give a \
                 new --out, or remove the directory",
                out.display()
            ));
        }
    } else {
        write_file(&info_path, &to_json(&info)?)?;
    }
    let rows_path = out.join("rows.jsonl");
    let mut done = read_rows(&rows_path)?;
    done.retain(|run, _| mine.iter().any(|r| r.run == *run));
    let todo: Vec<&RunSpec> = mine
        .iter()
        .copied()
        .filter(|r| !done.contains_key(&r.run))
        .collect();
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, usize::from))
        .clamp(1, 256)
        .min(todo.len().max(1));
    let progress =
        (!args.quiet && std::io::stderr().is_terminal() && !todo.is_empty()).then(|| {
            let bar = indicatif::ProgressBar::new(mine.len() as u64);
            bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} [{bar:30}] {pos}/{len} runs, {per_sec}, {elapsed} elapsed, ETA {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
            bar.set_position(done.len() as u64);
            bar
        });
    if !args.quiet && !done.is_empty() && !todo.is_empty() {
        eprintln!(
            "resuming: {} of {} runs already done",
            done.len(),
            mine.len()
        );
    }

    let mut log = fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&rows_path)
        .map_err(|e| format!("cannot open `{}`: {e}", rows_path.display()))?;
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let (tx, rx) = mpsc::channel::<Result<Row, String>>();
    let mut failure = None;
    std::thread::scope(|s| {
        for _ in 0..jobs {
            let tx = tx.clone();
            let (todo, inputs, next, stop) = (&todo, &inputs, &next, &stop);
            s.spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(spec) = todo.get(i) else { break };
                    if tx.send(run_one(inputs, spec)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        for result in rx {
            match result.and_then(|row| {
                let mut line = serde_json::to_vec(&row).map_err(|e| e.to_string())?;
                line.push(b'\n');
                // One write per row, so an interruption leaves whole lines (and at most a
                // partial last one, dropped on resume).
                log.write_all(&line)
                    .map_err(|e| format!("cannot write `{}`: {e}", rows_path.display()))?;
                done.insert(row.run, row);
                Ok(())
            }) {
                Ok(()) => {
                    if let Some(bar) = &progress {
                        bar.inc(1);
                    }
                }
                Err(e) => {
                    stop.store(true, Ordering::Relaxed);
                    failure.get_or_insert(e);
                }
            }
        }
    });
    if let Some(bar) = &progress {
        bar.finish_and_clear();
    }
    if let Some(e) = failure {
        return Err(format!(
            "{e} (the finished runs are kept; run again to resume)"
        ));
    }
    let rows: Vec<Row> = done.into_values().collect();
    write_tables(&out, &rows, &design.keys)?;
    if !args.quiet {
        report(
            &rows,
            &out,
            started.elapsed().as_secs_f64(),
            jobs,
            todo.len(),
        );
    }
    Ok(())
}

/// Every point's overrides checked before anything runs: the first points' problems shown in
/// full, the rest counted.
fn validate(inputs: &Inputs, runs: &[&RunSpec]) -> Result<(), String> {
    let mut bad = 0;
    let mut points = 0;
    let mut last = None;
    for r in runs {
        if last == Some(r.point) {
            continue;
        }
        last = Some(r.point);
        points += 1;
        let overrides = r.overrides();
        if let Err(e) = inputs.prepare(&overrides, Malformed::default(), bad < 3) {
            if bad < 3 {
                eprintln!("point {}: {e}\n", r.point);
            }
            bad += 1;
        }
    }
    if bad > 0 {
        return Err(format!(
            "{bad} of {points} points have invalid overrides (see above)"
        ));
    }
    Ok(())
}

fn run_one(inputs: &Inputs, spec: &RunSpec) -> Result<Row, String> {
    let started = Instant::now();
    let overrides = spec.overrides();
    let (mut scenario, program) = inputs
        .prepare(&overrides, Malformed::default(), false)
        .map_err(|e| format!("run {}: {e}", spec.run))?;
    // A stochastic scenario's repetitions are different draws: repetition `r` runs with
    // `noise.seed` (the file's, or the point's override) + `r`.
    if let Some(noise) = &mut scenario.noise {
        noise.seed = noise.seed.saturating_add(spec.repetition);
    }
    let mode = match spec.mode {
        ModeName::Supervised if scenario.supervision.enabled => Mode::Supervised,
        _ => Mode::Baseline,
    };
    let mut episode = Episode::new(scenario, Some(program), mode).map_err(|errors| {
        let lines: Vec<String> = errors.iter().map(ToString::to_string).collect();
        format!("run {}: invalid scenario: {}", spec.run, lines.join("; "))
    })?;
    let summary = episode
        .run(|_| {})
        .ok_or_else(|| format!("run {}: the run ended without a summary", spec.run))?;
    let view = SummaryView::from(&summary);
    let closest = view
        .agents
        .iter()
        .filter_map(|a| a.min_clearance_m.map(|c| (c, a.id.clone())))
        .min_by(|a, b| a.0.total_cmp(&b.0));
    Ok(Row {
        run: spec.run,
        point: spec.point,
        mode: spec.mode.as_str().to_owned(),
        repetition: spec.repetition,
        seed: spec.seed,
        noise_seed: view.noise_seed,
        inputs: spec.inputs.clone(),
        end: end_name(view.end),
        reached_goal: view.reached_goal,
        time_to_goal_s: view.time_to_goal_s,
        collision: view.collision,
        off_road: view.off_road,
        simulated_s: view.simulated_s,
        replans: view.replans.len() as u64,
        first_replan_stakeholder: view.replans.first().map(|r| r.stakeholder.clone()),
        first_replan_t_s: view.replans.first().map(|r| r.t_s),
        min_score: summary
            .min_score
            .iter()
            .map(|(name, v)| (name.to_string(), Some(v).filter(|v| v.is_finite())))
            .collect(),
        min_clearance_m: closest.as_ref().map(|c| c.0),
        min_clearance_agent: closest.map(|c| c.1),
        max_oncoming_intrusion_m: view.max_oncoming_intrusion_m,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

fn end_name(end: EndReasonView) -> String {
    serde_json::to_value(end)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default()
}

fn merge(args: &MergeArgs) -> Result<(), String> {
    let mut info: Option<SweepInfo> = None;
    let mut rows: BTreeMap<u64, Row> = BTreeMap::new();
    for dir in &args.dirs {
        let this: SweepInfo = read_json(&dir.join("sweep.json"))?;
        if let Some(first) = &info
            && first.fingerprint != this.fingerprint
        {
            return Err(format!(
                "`{}` is from another sweep than `{}` (or its scenario changed)",
                dir.display(),
                args.dirs[0].display()
            ));
        }
        for (run, row) in read_rows(&dir.join("rows.jsonl"))? {
            if let Some(before) = rows.get(&run)
                && !same_but_wall(before, &row)
            {
                return Err(format!("run {run} differs between the shards"));
            }
            rows.insert(run, row);
        }
        info.get_or_insert(this);
    }
    let Some(mut info) = info else {
        return Err("no directory to merge".to_owned());
    };
    let missing = info.runs - rows.len() as u64;
    if missing > 0 {
        return Err(format!(
            "{missing} of {} runs are in none of the directories: run the missing shards (or \
             resume the interrupted ones) first",
            info.runs
        ));
    }
    info.shard = None;
    let out = &args.out;
    fs::create_dir_all(out).map_err(|e| format!("cannot create `{}`: {e}", out.display()))?;
    write_file(&out.join("sweep.json"), &to_json(&info)?)?;
    let rows: Vec<Row> = rows.into_values().collect();
    let mut lines = Vec::new();
    for r in &rows {
        lines.extend(serde_json::to_vec(r).map_err(|e| e.to_string())?);
        lines.push(b'\n');
    }
    write_file(&out.join("rows.jsonl"), &lines)?;
    write_tables(out, &rows, &info.keys)?;
    println!(
        "merged {} runs from {} directories into {}/{{runs.csv, runs.parquet}}",
        rows.len(),
        args.dirs.len(),
        out.display()
    );
    Ok(())
}

fn same_but_wall(a: &Row, b: &Row) -> bool {
    let mut b = b.clone();
    b.wall_s = a.wall_s;
    *a == b
}

fn write_tables(out: &Path, rows: &[Row], keys: &[String]) -> Result<(), String> {
    let table = Table::of(rows, keys);
    write_file(&out.join("runs.csv"), &table.to_csv()?)?;
    table.to_parquet(&out.join("runs.parquet"))
}

fn report(rows: &[Row], out: &Path, elapsed_s: f64, jobs: usize, ran: usize) {
    let goal = rows.iter().filter(|r| r.reached_goal).count();
    let collisions = rows.iter().filter(|r| r.collision).count();
    let replanned = rows.iter().filter(|r| r.replans > 0).count();
    println!(
        "{} runs: {goal} reached the goal, {collisions} collided, {replanned} replanned",
        rows.len()
    );
    println!("  {ran} run now, {jobs} at a time, in {elapsed_s:.1} s");
    println!("  wrote {}/{{runs.csv, runs.parquet}}", out.display());
}

/// The finished runs in `rows.jsonl`; a partial last line (an interrupted write) is dropped
/// from the file.
fn read_rows(path: &Path) -> Result<BTreeMap<u64, Row>, String> {
    let mut rows = BTreeMap::new();
    let text = match fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(rows),
        Err(e) => return Err(format!("cannot read `{}`: {e}", path.display())),
    };
    let mut good = 0;
    for (i, line) in text.split_inclusive('\n').enumerate() {
        match serde_json::from_str::<Row>(line) {
            Ok(row) if line.ends_with('\n') => {
                rows.insert(row.run, row);
                good += line.len();
            }
            _ if good + line.len() == text.len() => {
                // The last line, cut short: drop it.
                let f = fs::OpenOptions::new()
                    .write(true)
                    .open(path)
                    .map_err(|e| format!("cannot open `{}`: {e}", path.display()))?;
                f.set_len(good as u64)
                    .map_err(|e| format!("cannot truncate `{}`: {e}", path.display()))?;
            }
            _ => {
                return Err(format!(
                    "`{}` line {}: not a row of this build's sweeps",
                    path.display(),
                    i + 1
                ));
            }
        }
    }
    Ok(rows)
}

/// FNV-1a of the design and the scenario text, as 16 hex digits.
fn fingerprint(design: &Design, scenario_text: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let json = serde_json::to_vec(design).unwrap_or_default();
    for b in json.iter().chain(scenario_text.as_bytes()) {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

fn to_json<T: Serialize>(value: &T) -> Result<Vec<u8>, String> {
    let mut v = serde_json::to_vec_pretty(value).map_err(|e| e.to_string())?;
    v.push(b'\n');
    Ok(v)
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, String> {
    let text =
        fs::read_to_string(path).map_err(|e| format!("cannot read `{}`: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("`{}`: {e}", path.display()))
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), String> {
    fs::write(path, bytes).map_err(|e| format!("cannot write `{}`: {e}", path.display()))
}
