//! `reasonable check` (lands with its layer).

use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> ExitCode {
    eprintln!("reasonable check: not available in this build yet");
    ExitCode::from(2)
}
