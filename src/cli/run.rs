//! `reasonable run [SCENARIO]`: one closed-loop run, written to files.

use std::fs;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use crate::cli::check::{compile_and_report, load_sources};
use reasonable_base::text::{Diagnostic, Source, render_all};
use reasonable_dsl::{Program, SourceFiles, Vocabulary};
use reasonable_episode::decision::Objective;
use reasonable_episode::defaults;
use reasonable_episode::episode::{Episode, StepOutcome};
use reasonable_episode::overrides::{Override, apply_to_program};
use reasonable_episode::records::{
    AgentSummary, DecisionRecord, EndReason, ReplanRecord, StepRecord, StepTiming, Summary,
};
use reasonable_episode::scenario::Scenario;
use reasonable_format::json_line;
use reasonable_format::records::{OverrideView, ReplanView, StepView, SummaryView};
use reasonable_format::table::steps_csv;
use reasonable_supervisor::Mode;

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// The scenario file (TOML). Without it, the paper's experiment built into the binary.
    #[arg(value_name = "SCENARIO")]
    pub scenario: Option<PathBuf>,
    /// Run the baseline controller: scores are recorded but never trigger a replan.
    #[arg(long)]
    pub baseline: bool,
    /// Stakeholder files or directories of `*.reasons` files, instead of the scenario's.
    #[arg(long, num_args = 1.., value_name = "DIR|FILE")]
    pub stakeholders: Vec<PathBuf>,
    /// Where to write steps.csv, steps.jsonl, replans.jsonl, summary.json and timings.csv.
    /// Default: `out/<scenario>-<supervised|baseline>`.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Set a scenario key or a stakeholder's `param` or `threshold` for this run, checked
    /// like the files: `--set driver.t_th=8s --set agents.c1.speed_kmh=12` (docs/sweeps.md).
    /// Repeatable; recorded in summary.json.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// The exit status of a run that did not reach the goal because of a collision.
pub(crate) const EXIT_COLLISION: u8 = 3;
/// The exit status of a run that did not reach the goal within `time.limit_s`.
pub(crate) const EXIT_TIME_LIMIT: u8 = 4;

/// 0: the goal was reached; 1: bad input or an I/O error (nothing ran, or the files could not
/// be written); 3: a collision; 4: the time ran out (docs/outputs.md).
pub(crate) fn run(args: Args) -> ExitCode {
    match run_inner(&args) {
        Ok(summary) => match summary.end {
            EndReason::Goal => ExitCode::SUCCESS,
            EndReason::Collision => ExitCode::from(EXIT_COLLISION),
            EndReason::TimeLimit | EndReason::Cancelled => ExitCode::from(EXIT_TIME_LIMIT),
        },
        Err(message) => {
            if !message.is_empty() {
                eprintln!("error: {message}");
            }
            ExitCode::from(1)
        }
    }
}

fn run_inner(args: &Args) -> Result<Summary, String> {
    let (overrides, malformed) = parse_overrides(&args.set);
    let inputs = Inputs::load(args.scenario.as_deref(), &args.stakeholders)?;
    let (scenario, program) = inputs.prepare(&overrides, malformed, true).map_err(|e| {
        if !args.set.is_empty() {
            // Every `--set`, as the diagnostics name them.
            let list: Vec<String> = args
                .set
                .iter()
                .enumerate()
                .map(|(i, s)| format!("#{} {s}", i + 1))
                .collect();
            return format!("{e} (--set {})", list.join(", "));
        }
        e
    })?;
    let mode = if args.baseline || !scenario.supervision.enabled {
        Mode::Baseline
    } else {
        Mode::Supervised
    };
    let name = scenario.scenario.name.clone();
    let out_dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(format!("{name}-{}", mode.as_str())));
    let max_steps = scenario.time.max_steps();
    let mut episode = Episode::new(scenario, Some(program), mode).map_err(|errors| {
        let lines: Vec<String> = errors.iter().map(ToString::to_string).collect();
        format!("invalid scenario:\n  {}", lines.join("\n  "))
    })?;

    let progress = (!args.quiet && std::io::stderr().is_terminal()).then(|| {
        let bar = indicatif::ProgressBar::new(max_steps);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{spinner} {msg} [{bar:30}] {pos}/{len} steps")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar
    });
    let mut steps: Vec<StepRecord> = Vec::new();
    let mut timings: Vec<StepTiming> = Vec::new();
    let mut replans: Vec<ReplanRecord> = Vec::new();
    let summary = episode.run(|o: &StepOutcome| {
        steps.push(o.record.clone());
        timings.push(o.timing);
        if let Some(r) = &o.replan {
            replans.push(r.clone());
        }
        if let Some(bar) = &progress {
            bar.set_position(o.record.step + 1);
            bar.set_message(format!("t = {:5.1} s", o.record.t_s));
        }
    });
    if let Some(bar) = progress {
        bar.finish_and_clear();
    }
    let summary = summary.ok_or("the run ended without a summary")?;
    write_outputs(&out_dir, &steps, &replans, &summary, &overrides, &timings)?;
    if !args.quiet {
        print_summary(&summary, &replans, &out_dir);
    }
    Ok(summary)
}

/// `--set` arguments as overrides, each its own source for diagnostics (`--set #2`), and a
/// diagnostic for each that is not KEY=VALUE.
pub(crate) fn parse_overrides(sets: &[String]) -> (Vec<Override>, Malformed) {
    let mut overrides = Vec::new();
    let mut malformed = Malformed::default();
    for (i, text) in sets.iter().enumerate() {
        let origin = format!("--set #{}", i + 1);
        match Override::parse(&origin, text) {
            Ok(o) => overrides.push(o),
            Err(d) => {
                malformed.0.push(*d);
                malformed.1.push(Source::new(origin, text.clone()));
            }
        }
    }
    (overrides, malformed)
}

/// The diagnostics of overrides that are not KEY=VALUE, and their sources.
#[derive(Debug, Default)]
pub(crate) struct Malformed(Vec<Diagnostic>, Vec<Source>);

fn count_errors(n: usize, what: &str) -> String {
    format!("{what} has {n} error{}", if n == 1 { "" } else { "s" })
}

/// A run's files, read once: the scenario's text and the stakeholder program, for as many
/// runs (with different overrides) as wanted.
#[derive(Debug)]
pub(crate) struct Inputs {
    /// The scenario's name in diagnostics and its text.
    pub scenario_name: String,
    pub scenario_text: String,
    /// The scenario as written (no override).
    pub scenario: Scenario,
    pub program: Program,
}

impl Inputs {
    /// Reads and checks the scenario (the embedded paper experiment without one) and its
    /// stakeholder files (`stakeholders` instead, if given); prints the diagnostics.
    pub(crate) fn load(path: Option<&Path>, stakeholders: &[PathBuf]) -> Result<Inputs, String> {
        let (scenario_name, scenario_text) = match path {
            Some(p) => {
                let name = p.display().to_string();
                let text =
                    fs::read_to_string(p).map_err(|e| format!("cannot read `{name}`: {e}"))?;
                (name, text)
            }
            None => (
                defaults::SCENARIO_NAME.to_owned(),
                defaults::SCENARIO_TOML.to_owned(),
            ),
        };
        let scenario = Scenario::parse(&scenario_name, &scenario_text).map_err(|d| {
            eprint!(
                "{}",
                render_all(
                    &d,
                    &[Source::new(scenario_name.clone(), scenario_text.clone())]
                )
            );
            format!(
                "`{scenario_name}` {}",
                count_errors(d.len(), "").trim_start_matches(' ')
            )
        })?;
        let dir = path.map(|p| p.parent().map(Path::to_path_buf).unwrap_or_default());
        let loaded = stakeholder_files(stakeholders, &scenario, dir.as_deref())?;
        let (compilation, ok) = compile_and_report(&loaded, &Vocabulary::standard());
        let Some(program) = compilation.program.filter(|_| ok) else {
            return Err("the stakeholder files have errors (see above)".to_owned());
        };
        Ok(Inputs {
            scenario_name,
            scenario_text,
            scenario,
            program,
        })
    }

    /// The scenario and the program with the overrides applied, or every problem with them
    /// (printed if `report`).
    pub(crate) fn prepare(
        &self,
        overrides: &[Override],
        earlier: Malformed,
        report: bool,
    ) -> Result<(Scenario, Program), String> {
        if overrides.is_empty() && earlier.0.is_empty() {
            return Ok((self.scenario.clone(), self.program.clone()));
        }
        let mut sources: Vec<Source> = overrides
            .iter()
            .map(|o| Source::new(o.origin.clone(), o.text.clone()))
            .collect();
        sources.extend(earlier.1);
        let mut errors = earlier.0;
        let scenario = match Scenario::parse_with_overrides(
            &self.scenario_name,
            &self.scenario_text,
            overrides,
        ) {
            Ok(s) => Some(s),
            Err(d) => {
                errors.extend(d);
                None
            }
        };
        let program = match apply_to_program(&self.program, overrides) {
            Ok(p) => Some(p),
            Err(d) => {
                errors.extend(d);
                None
            }
        };
        match (scenario, program) {
            (Some(s), Some(p)) if errors.is_empty() => Ok((s, p)),
            _ => {
                if report {
                    errors.sort_by_key(|d| origin_number(&d.file));
                    eprint!("{}", render_all(&errors, &sources));
                }
                let first: Vec<String> = errors
                    .iter()
                    .take(3)
                    .map(|d| format!("{}: {}", d.file, d.message))
                    .collect();
                let mut message = format!(
                    "{} error{} in the overrides",
                    errors.len(),
                    if errors.len() == 1 { "" } else { "s" }
                );
                if !report {
                    message.push_str(&format!(": {}", first.join("; ")));
                }
                Err(message)
            }
        }
    }
}

/// `--set #3` → 3, to list the diagnostics in the order of the command line.
fn origin_number(origin: &str) -> usize {
    origin
        .rsplit('#')
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or(usize::MAX)
}

/// `--stakeholders` if given; else the scenario's files (relative to it); for the embedded
/// scenario, the embedded files.
fn stakeholder_files(
    stakeholders: &[PathBuf],
    scenario: &Scenario,
    scenario_dir: Option<&Path>,
) -> Result<SourceFiles, String> {
    let loaded = if !stakeholders.is_empty() {
        load_sources(stakeholders)
    } else if let Some(dir) = scenario_dir {
        let paths: Vec<PathBuf> = scenario
            .supervision
            .stakeholders
            .iter()
            .map(|p| dir.join(p))
            .collect();
        load_sources(&paths)
    } else {
        SourceFiles {
            sources: defaults::stakeholder_sources(),
            ..SourceFiles::default()
        }
    };
    if loaded.is_empty() && loaded.io_errors.is_empty() {
        return Err(
            "no stakeholder files: list them in `supervision.stakeholders` or pass --stakeholders"
                .to_owned(),
        );
    }
    Ok(loaded)
}

/// The public summary, with the overrides the run was made with.
pub(crate) fn summary_view(summary: &Summary, overrides: &[Override]) -> SummaryView {
    let mut view = SummaryView::from(summary);
    view.overrides = overrides
        .iter()
        .map(|o| OverrideView {
            key: o.key.clone(),
            value: o.value.clone(),
        })
        .collect();
    view
}

fn write_outputs(
    dir: &Path,
    steps: &[StepRecord],
    replans: &[ReplanRecord],
    summary: &Summary,
    overrides: &[Override],
    timings: &[StepTiming],
) -> Result<(), String> {
    fs::create_dir_all(dir).map_err(|e| format!("cannot create `{}`: {e}", dir.display()))?;
    let write = |file: &str, bytes: &[u8]| {
        let path = dir.join(file);
        fs::File::create(&path)
            .and_then(|mut f| f.write_all(bytes))
            .map_err(|e| format!("cannot write `{}`: {e}", path.display()))
    };
    // The public format: the same JSON as the API's steps, replans and summary.
    write("steps.csv", steps_csv(steps).as_bytes())?;
    write(
        "steps.jsonl",
        &json_lines(steps.iter().map(StepView::from))?,
    )?;
    write(
        "replans.jsonl",
        &json_lines(replans.iter().map(ReplanView::from))?,
    )?;
    let mut summary_json =
        serde_json::to_vec_pretty(&summary_view(summary, overrides)).map_err(|e| e.to_string())?;
    summary_json.push(b'\n');
    write("summary.json", &summary_json)?;
    // Wall-clock times differ from run to run: apart, so the files above are reproducible.
    let mut timing_csv = String::from("step,mpc_solve_s,plan_s\n");
    for t in timings {
        let plan = t.plan_s.map(|p| p.to_string()).unwrap_or_default();
        timing_csv.push_str(&format!("{},{},{plan}\n", t.step, t.mpc_solve_s));
    }
    write("timings.csv", timing_csv.as_bytes())
}

fn json_lines<T: serde::Serialize>(items: impl Iterator<Item = T>) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    for item in items {
        out.extend(json_line(&item).map_err(|e| e.to_string())?);
    }
    Ok(out)
}

/// The decision's candidate table: one line each, the chosen one starred, with each
/// stakeholder's least predicted score and each agent's least predicted body clearance.
fn print_candidates(d: &DecisionRecord) {
    println!(
        "    candidates over {:.0} s ({}; least predicted score, least body clearance):",
        d.horizon_s,
        match d.objective {
            Objective::Maximin => "maximin",
            Objective::Lexicographic => "lexicographic",
            Objective::Weighted => "weighted",
        }
    );
    let width = d.candidates.iter().map(|c| c.name.len()).max().unwrap_or(0);
    for c in &d.candidates {
        let mark = if c.chosen { "*" } else { " " };
        if !c.planned {
            println!("    {mark} {:width$}  no path found", c.name);
            continue;
        }
        let scores: Vec<String> = c
            .predicted
            .iter()
            .map(|p| format!("{} {:.2}", p.stakeholder, p.least))
            .collect();
        let clearances: Vec<String> = c
            .least_clearance_m
            .iter()
            .map(|(id, m)| format!("{id} {m:.2} m"))
            .collect();
        let broken = if c.floors_broken.is_empty() {
            String::new()
        } else {
            format!("; breaks {}", c.floors_broken.join(", "))
        };
        println!(
            "    {mark} {:width$}  {}; {}{broken}",
            c.name,
            scores.join(", "),
            clearances.join(", ")
        );
    }
}

fn print_summary(summary: &Summary, replans: &[ReplanRecord], dir: &Path) {
    let outcome = match (summary.reached_goal, summary.time_to_goal_s) {
        (true, Some(t)) => format!("reached the goal at {t:.1} s"),
        _ => format!(
            "ended at {:.1} s without reaching the goal: {}",
            summary.simulated_s,
            match summary.end {
                EndReason::Collision => "a collision",
                EndReason::TimeLimit => "the time limit (time.limit_s)",
                EndReason::Cancelled => "cancelled",
                EndReason::Goal => "",
            }
        ),
    };
    let collision = if summary.collision {
        "COLLISION"
    } else {
        "no collision"
    };
    println!(
        "{} ({}): {outcome}, {collision}",
        summary.scenario,
        summary.mode.as_str()
    );
    if replans.is_empty() {
        println!("  no replan");
    }
    for r in replans {
        println!("  replan {}: {}", r.index, r.reason.sentence);
        if let Some(d) = &r.decision {
            print_candidates(d);
        }
    }
    let lowest: Vec<String> = summary
        .min_score
        .iter()
        .map(|(name, v)| format!("{name} {v:.2}"))
        .collect();
    if !lowest.is_empty() {
        println!("  lowest scores: {}", lowest.join(", "));
    }
    println!(
        "  oncoming lane: {:.2} m deep at most, for {:.1} s; lateral acceleration up to \
         {:.2} m/s², jerk up to {:.1} m/s³; {}off the road; {} lane change{}",
        summary.max_oncoming_intrusion_m,
        summary.time_in_oncoming_lane_s,
        summary.max_lateral_accel_mps2,
        summary.max_jerk_mps3,
        if summary.off_road { "" } else { "never " },
        summary.lane_changes,
        if summary.lane_changes == 1 { "" } else { "s" },
    );
    for a in &summary.agents {
        println!("  {}", agent_line(a));
    }
    println!(
        "  wrote {}/{{steps.csv, steps.jsonl, replans.jsonl, summary.json, timings.csv}}",
        dir.display()
    );
}

/// One agent's closest approach as a person reads it: between the bodies, when, at what
/// speed, how close while alongside (the pass), the paper's reference-point distance, and the
/// shortest time to contact.
fn agent_line(a: &AgentSummary) -> String {
    let mut parts = Vec::new();
    if let (Some(c), Some(t), Some(v)) = (
        a.min_clearance_m,
        a.min_clearance_t_s,
        a.ego_speed_at_min_clearance_mps,
    ) {
        parts.push(format!(
            "closest {c:.2} m between the bodies at {t:.1} s, the ego at {:.1} km/h",
            v * 3.6
        ));
    }
    parts.push(match a.min_clearance_alongside_m {
        Some(d) => format!("{d:.2} m while alongside"),
        None => "never alongside".to_owned(),
    });
    if let Some(d) = a.min_ref_distance_m {
        parts.push(format!("reference points {d:.2} m apart at least"));
    }
    parts.push(match a.min_ttc_s {
        Some(t) => format!("time to contact {t:.1} s at least"),
        None => "never on a collision course".to_owned(),
    });
    format!("{} {}: {}", a.kind.as_str(), a.id, parts.join("; "))
}
