//! The command-line interface: `check`, `eval`, `run`, `serve`, `sweep`, `plot`. Each subcommand lives in its
//! own file with its own `Args` struct and a `run(args) -> ExitCode` function.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub(crate) mod check;
pub(crate) mod eval;
pub(crate) mod plot;
pub(crate) mod run;
pub(crate) mod serve;
pub(crate) mod sweep;

/// Human reasons-based supervision of an automated vehicle.
#[derive(Debug, Parser)]
#[command(name = "reasonable", version, about, long_about = None)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub(crate) enum Command {
    /// Check stakeholder files: print every diagnostic, exit 1 on any error.
    Check(check::Args),
    /// Score a recorded trace of signals with stakeholder files, step by step.
    Eval(eval::Args),
    /// Run a scenario in the closed loop (simulator, planner, MPC, supervisor).
    ///
    /// Exit status: 0 the goal was reached; 1 bad input or files that could not be written;
    /// 3 a collision; 4 the time limit passed first (docs/outputs.md).
    Run(run::Args),
    /// Serve the HTTP API and the dashboard.
    Serve(Box<serve::Args>),
    /// Draw a run's figures as SVG: the road from above, the scores against time with the
    /// thresholds and replans, the speed, the lateral deviation (docs/figures.md).
    Plot(plot::Args),
    /// Run a scenario many times over a design of overrides (grid, random, Latin hypercube,
    /// repetitions, baseline/supervised pairs) on every core; one row per run as CSV and
    /// Parquet (docs/sweeps.md). `sweep merge` joins the shards of `--shard K/N`.
    Sweep(sweep::Args),
}

/// Parses the command line and runs the chosen subcommand.
pub(crate) fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Check(args) => check::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Run(args) => run::run(args),
        Command::Serve(args) => serve::run(*args),
        Command::Sweep(args) => sweep::run(args),
        Command::Plot(args) => plot::run(args),
    }
}
