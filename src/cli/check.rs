//! `reasonable check FILE...`: compile stakeholder files, print every diagnostic.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use reasonable_base::text::Source;
use reasonable_dsl::{
    Compilation, RejectedSource, SourceFiles, Vocabulary, check_source_size, compile,
};
use reasonable_format::diagnostics::CheckReport;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum CheckFormat {
    /// Compiler-style messages on stderr.
    Human,
    /// One JSON object on stdout: diagnostics and the stakeholders found (the report of
    /// `POST /v1/stakeholders/check`, docs/outputs.md).
    Json,
}

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Stakeholder files, or directories (their `*.reasons` files are checked).
    #[arg(required = true, value_name = "FILE")]
    pub files: Vec<PathBuf>,
    /// How to print the diagnostics.
    #[arg(long, value_enum, default_value = "human")]
    pub format: CheckFormat,
}

/// Reads the files; a directory stands for its `*.reasons` files (sorted, not recursive).
pub(crate) fn load_sources(paths: &[PathBuf]) -> SourceFiles {
    let mut out = SourceFiles::default();
    for p in paths {
        if p.is_dir() {
            match reasons_files_in(p) {
                Ok(files) if files.is_empty() => out
                    .io_errors
                    .push(format!("`{}` holds no `.reasons` files", p.display())),
                Ok(files) => {
                    for f in files {
                        load_one(&f, &mut out);
                    }
                }
                Err(e) => out
                    .io_errors
                    .push(format!("cannot list `{}`: {e}", p.display())),
            }
        } else {
            load_one(p, &mut out);
        }
    }
    out
}

fn reasons_files_in(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        if path.is_file() && path.extension().is_some_and(|e| e == "reasons") {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

fn load_one(path: &Path, out: &mut SourceFiles) {
    let name = path.display().to_string();
    // Refuse huge files before reading them whole.
    if let Ok(meta) = std::fs::metadata(path)
        && let Err(d) = check_source_size(&name, usize::try_from(meta.len()).unwrap_or(usize::MAX))
    {
        out.rejected.push(RejectedSource {
            diagnostic: *d,
            lossy: Source::new(name, ""),
        });
        return;
    }
    match std::fs::read(path) {
        Ok(bytes) => out.add_bytes(&name, &bytes),
        Err(e) => out.io_errors.push(format!("cannot read `{name}`: {e}")),
    }
}

/// Compiles what was loaded and prints diagnostics (human form) to stderr. Returns the
/// compilation and whether everything is clean of errors.
pub(crate) fn compile_and_report(loaded: &SourceFiles, vocab: &Vocabulary) -> (Compilation, bool) {
    let compilation = compile(&loaded.sources, vocab);
    for e in &loaded.io_errors {
        eprintln!("error: {e}");
    }
    let render_sources = loaded.all_sources();
    for (i, d) in loaded.diagnostics(&compilation).enumerate() {
        if i > 0 || !loaded.io_errors.is_empty() {
            eprintln!();
        }
        eprint!("{}", d.render(&render_sources));
    }
    let ok = loaded.is_ok(&compilation);
    (compilation, ok)
}

fn plural(n: usize, word: &str) -> String {
    format!("{n} {word}{}", if n == 1 { "" } else { "s" })
}

pub(crate) fn run(args: Args) -> ExitCode {
    let vocab = Vocabulary::standard();
    let loaded = load_sources(&args.files);
    let ok = match args.format {
        CheckFormat::Human => {
            let (c, ok) = compile_and_report(&loaded, &vocab);
            let errors = c.error_count() + loaded.rejected.len() + loaded.io_errors.len();
            let warnings = c.warning_count();
            let stakeholders = c.program.as_ref().map_or(0, |p| p.declarations().len());
            if !c.diagnostics.is_empty()
                || !loaded.rejected.is_empty()
                || !loaded.io_errors.is_empty()
            {
                eprintln!();
            }
            if ok {
                eprintln!(
                    "checked {}: {}, {}",
                    plural(loaded.sources.len() + loaded.rejected.len(), "file"),
                    plural(stakeholders, "stakeholder"),
                    if warnings == 0 {
                        "no problems".to_string()
                    } else {
                        plural(warnings, "warning")
                    }
                );
            } else {
                eprintln!(
                    "checked {}: {}, {}",
                    plural(loaded.sources.len() + loaded.rejected.len(), "file"),
                    plural(errors, "error"),
                    plural(warnings, "warning")
                );
            }
            ok
        }
        CheckFormat::Json => {
            // The same report as `POST /v1/stakeholders/check`.
            let report = CheckReport::new(&loaded, &compile(&loaded.sources, &vocab));
            match serde_json::to_string_pretty(&report) {
                Ok(s) => println!("{s}"),
                Err(e) => eprintln!("error: cannot write JSON: {e}"),
            }
            report.ok
        }
    };
    if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}
