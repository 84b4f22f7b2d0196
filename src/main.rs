//! `reasonable`: the command line (`check`, `eval`, `run`, `serve`) over the workspace's
//! crates. See ARCHITECTURE.md for the layers.

use std::process::ExitCode;

mod cli;

fn main() -> ExitCode {
    cli::main()
}
