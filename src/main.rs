use std::process::ExitCode;

fn main() -> ExitCode {
    reasonable::cli::main()
}
