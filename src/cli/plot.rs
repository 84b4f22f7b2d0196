//! `reasonable plot RUN_DIR [--compare OTHER_RUN_DIR] --out DIR`: the paper's panels of a run
//! (docs/figures.md), and `reasonable plot SWEEP_DIR --out DIR`: the heat maps and lines of a
//! sweep. The drawing is `reasonable-figures`' (the service draws the same figures); this
//! reads the files and writes each figure as SVG and PNG.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use reasonable_episode::overrides::Override;
use reasonable_episode::scenario::Scenario;
use reasonable_figures::{
    RoadView, Run, RunBuilder, RunFigure, SweepOptions, SweepTable, png_from_svg, run_figure_svg,
    sweep_figures,
};
use reasonable_format::records::{ModeView, ReplanView, StepView, SummaryView};
use serde_json::Value;

use crate::cli::run::Inputs;

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// A run's directory (from `reasonable run --out`) or a sweep's (`reasonable sweep
    /// --out`: it holds `sweep.json`).
    #[arg(value_name = "RUN_DIR|SWEEP_DIR")]
    pub run: PathBuf,
    /// Another run of the same scenario, overlaid (e.g. the baseline).
    #[arg(long, value_name = "RUN_DIR")]
    pub compare: Option<PathBuf>,
    /// The scenario the runs are of, for the road. Default: the paper's experiment.
    #[arg(long, value_name = "SCENARIO")]
    pub scenario: Option<PathBuf>,
    /// A sweep: the swept key across. Default: the first swept key.
    #[arg(long, value_name = "KEY")]
    pub x: Option<String>,
    /// A sweep: the swept key up the heat map (one line per value). Default: the second.
    #[arg(long, value_name = "KEY")]
    pub y: Option<String>,
    /// A sweep: a column of the rows to draw (repeatable), or `replanned`,
    /// `entered_oncoming`. Default: time_to_goal_s, min_clearance_m, replanned,
    /// entered_oncoming.
    #[arg(long = "metric", value_name = "COLUMN")]
    pub metrics: Vec<String>,
    /// Where to write the figures, each as .svg and .png.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

pub(crate) fn run(args: Args) -> ExitCode {
    match plot(&args) {
        Ok(written) => {
            println!("wrote {}/{{{}}}", args.out.display(), written.join(", "));
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

fn plot(args: &Args) -> Result<Vec<String>, String> {
    let figures: Vec<(String, String)> = if args.run.join("sweep.json").is_file() {
        if args.compare.is_some() || args.scenario.is_some() {
            return Err(format!(
                "`{}` is a sweep: `--compare` and `--scenario` are for runs",
                args.run.display()
            ));
        }
        let table = load_sweep(&args.run)?;
        let options = SweepOptions {
            x: args.x.clone(),
            y: args.y.clone(),
            metrics: args.metrics.clone(),
        };
        sweep_figures(&table, &options)
            .map_err(|e| format!("`{}`: {e}", args.run.display()))?
            .into_iter()
            .map(|f| (f.name, f.svg))
            .collect()
    } else {
        if args.x.is_some() || args.y.is_some() || !args.metrics.is_empty() {
            return Err(format!(
                "`{}` is a run (no sweep.json): `--x`, `--y` and `--metric` are for sweeps",
                args.run.display()
            ));
        }
        let mut runs = vec![load(&args.run)?];
        if let Some(other) = &args.compare {
            runs.push(load(other)?);
            if runs[0].label == runs[1].label {
                runs[0].label = format!("{} ({})", runs[0].label, args.run.display());
                runs[1].label = format!("{} ({})", runs[1].label, other.display());
            }
        }
        // The road the run was made on: the scenario with the overrides its summary records
        // (`--set road.lane_width_m=...` moves the lanes).
        let inputs = Inputs::load(args.scenario.as_deref(), &[])?;
        let overrides = recorded_overrides(&args.run)?;
        let scenario = Scenario::parse_with_overrides(
            &inputs.scenario_name,
            &inputs.scenario_text,
            &overrides,
        )
        .map_err(|d| {
            format!(
                "the overrides in `{}/summary.json` do not apply to `{}`: {}",
                args.run.display(),
                inputs.scenario_name,
                d.first().map_or("no detail", |d| d.message.as_str())
            )
        })?;
        let road = RoadView::of(&scenario);
        RunFigure::ALL
            .into_iter()
            .map(|f| Ok((f.name().to_owned(), run_figure_svg(f, &runs, &road)?)))
            .collect::<Result<_, reasonable_figures::FigureError>>()
            .map_err(|e| e.to_string())?
    };
    fs::create_dir_all(&args.out)
        .map_err(|e| format!("cannot create `{}`: {e}", args.out.display()))?;
    let mut written = Vec::new();
    for (name, svg) in figures {
        let png = png_from_svg(&svg).map_err(|e| format!("{name}: {e}"))?;
        for (file, bytes) in [
            (format!("{name}.svg"), svg.into_bytes()),
            (format!("{name}.png"), png),
        ] {
            let path = args.out.join(&file);
            fs::write(&path, bytes)
                .map_err(|e| format!("cannot write `{}`: {e}", path.display()))?;
            written.push(file);
        }
    }
    Ok(written)
}

fn read(dir: &Path, file: &str) -> Result<String, String> {
    let path = dir.join(file);
    fs::read_to_string(&path).map_err(|e| format!("cannot read `{}`: {e}", path.display()))
}

/// A sweep's rows (`runs.csv`, written once every run is done) and swept keys.
fn load_sweep(dir: &Path) -> Result<SweepTable, String> {
    let info: Value = serde_json::from_str(&read(dir, "sweep.json")?)
        .map_err(|e| format!("`{}/sweep.json`: {e}", dir.display()))?;
    let keys = info["keys"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|k| k.as_str().map(str::to_owned))
        .collect();
    let path = dir.join("runs.csv");
    if !path.is_file() {
        return Err(format!(
            "`{}` has no runs.csv: the sweep has not finished (run it again to resume, or merge \
             its shards)",
            dir.display()
        ));
    }
    let mut reader =
        csv::Reader::from_path(&path).map_err(|e| format!("`{}`: {e}", path.display()))?;
    let columns = reader
        .headers()
        .map_err(|e| format!("`{}`: {e}", path.display()))?
        .iter()
        .map(str::to_owned)
        .collect();
    let rows = reader
        .records()
        .map(|r| {
            r.map(|r| r.iter().map(str::to_owned).collect())
                .map_err(|e| format!("`{}`: {e}", path.display()))
        })
        .collect::<Result<_, _>>()?;
    Ok(SweepTable {
        columns,
        rows,
        keys,
    })
}

/// The overrides a run's `summary.json` records (`"overrides": [{"key", "value"}]`).
fn recorded_overrides(dir: &Path) -> Result<Vec<Override>, String> {
    let summary: SummaryView = serde_json::from_str(&read(dir, "summary.json")?)
        .map_err(|e| format!("`{}/summary.json`: {e}", dir.display()))?;
    summary
        .overrides
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let text = format!("{}={}", o.key, o.value);
            Override::parse(&format!("summary.json override #{}", i + 1), &text)
                .map_err(|d| format!("`{}/summary.json`: {}", dir.display(), d.message))
        })
        .collect()
}

/// A run's records as the figures need them, from its directory.
fn load(dir: &Path) -> Result<Run, String> {
    fn lines<T: serde::de::DeserializeOwned>(dir: &Path, file: &str) -> Result<Vec<T>, String> {
        read(dir, file)?
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| {
                serde_json::from_str(l)
                    .map_err(|e| format!("`{}/{file}` line {}: {e}", dir.display(), i + 1))
            })
            .collect()
    }
    let summary: SummaryView = serde_json::from_str(&read(dir, "summary.json")?)
        .map_err(|e| format!("`{}/summary.json`: {e}", dir.display()))?;
    let mode = match summary.mode {
        ModeView::Supervised => "supervised",
        ModeView::Baseline => "baseline",
    };
    let mut run = RunBuilder::new(mode);
    for step in lines::<StepView>(dir, "steps.jsonl")? {
        run.step(&step);
    }
    for replan in lines::<ReplanView>(dir, "replans.jsonl")? {
        run.replan(&replan);
    }
    run.finish()
        .map_err(|e| format!("`{}/steps.jsonl`: {e}", dir.display()))
}
