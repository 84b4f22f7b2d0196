//! `reasonable check FILE...`: compile stakeholder files, print every diagnostic.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use crate::dsl::{self, Compilation, Diagnostic, Source, Vocabulary};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CheckFormat {
    /// Compiler-style messages on stderr.
    Human,
    /// One JSON object on stdout: diagnostics and the stakeholders found.
    Json,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Stakeholder files, or directories (their `*.reasons` files are checked).
    #[arg(required = true, value_name = "FILE")]
    pub files: Vec<PathBuf>,
    /// How to print the diagnostics.
    #[arg(long, value_enum, default_value = "human")]
    pub format: CheckFormat,
}

/// Sources read from disk, plus the problems met while reading them.
#[derive(Debug, Default)]
pub(crate) struct Loaded {
    /// Readable, valid files: what is compiled.
    pub sources: Vec<Source>,
    /// Files that could not be turned into a source (too large, not UTF-8); each comes with
    /// a lossy copy of the file so the caret can still be shown.
    pub rejected: Vec<(Diagnostic, Source)>,
    /// Paths that could not be read at all.
    pub io_errors: Vec<String>,
}

impl Loaded {
    pub fn file_count(&self) -> usize {
        self.sources.len() + self.rejected.len()
    }
}

/// Reads the files; a directory stands for its `*.reasons` files (sorted, not recursive).
pub(crate) fn load_sources(paths: &[PathBuf]) -> Loaded {
    let mut out = Loaded::default();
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

fn load_one(path: &Path, out: &mut Loaded) {
    let name = path.display().to_string();
    // Refuse huge files before reading them whole.
    if let Ok(meta) = std::fs::metadata(path)
        && let Err(d) = Source::check_size(&name, usize::try_from(meta.len()).unwrap_or(usize::MAX))
    {
        out.rejected.push((*d, Source::new(name, "")));
        return;
    }
    match std::fs::read(path) {
        Ok(bytes) => match Source::from_bytes(&name, &bytes) {
            Ok(src) => out.sources.push(src),
            Err(d) => {
                let lossy = String::from_utf8_lossy(&bytes).into_owned();
                out.rejected.push((*d, Source::new(name, lossy)));
            }
        },
        Err(e) => out.io_errors.push(format!("cannot read `{name}`: {e}")),
    }
}

/// Compiles what was loaded and prints diagnostics (human form) to stderr. Returns the
/// compilation and whether everything is clean of errors.
pub(crate) fn compile_and_report(loaded: &Loaded, vocab: &Vocabulary) -> (Compilation, bool) {
    let compilation = dsl::compile(&loaded.sources, vocab);
    for e in &loaded.io_errors {
        eprintln!("error: {e}");
    }
    let mut all: Vec<&Diagnostic> = loaded.rejected.iter().map(|(d, _)| d).collect();
    all.extend(compilation.diagnostics.iter());
    let mut render_sources: Vec<Source> = loaded.sources.clone();
    render_sources.extend(loaded.rejected.iter().map(|(_, s)| s.clone()));
    for (i, d) in all.iter().enumerate() {
        if i > 0 || !loaded.io_errors.is_empty() {
            eprintln!();
        }
        eprint!("{}", d.render(&render_sources));
    }
    let ok = loaded.io_errors.is_empty() && loaded.rejected.is_empty() && !compilation.has_errors();
    (compilation, ok)
}

fn plural(n: usize, word: &str) -> String {
    format!("{n} {word}{}", if n == 1 { "" } else { "s" })
}

pub fn run(args: Args) -> ExitCode {
    let vocab = Vocabulary::standard();
    let loaded = load_sources(&args.files);
    let ok = match args.format {
        CheckFormat::Human => {
            let (c, ok) = compile_and_report(&loaded, &vocab);
            let errors = c.error_count() + loaded.rejected.len() + loaded.io_errors.len();
            let warnings = c.warning_count();
            let stakeholders = c.program.as_ref().map_or(0, |p| p.stakeholders().len());
            if !c.diagnostics.is_empty()
                || !loaded.rejected.is_empty()
                || !loaded.io_errors.is_empty()
            {
                eprintln!();
            }
            if ok {
                eprintln!(
                    "checked {}: {}, {}",
                    plural(loaded.file_count(), "file"),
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
                    plural(loaded.file_count(), "file"),
                    plural(errors, "error"),
                    plural(warnings, "warning")
                );
            }
            ok
        }
        CheckFormat::Json => {
            let c = dsl::compile(&loaded.sources, &vocab);
            let mut diags: Vec<&Diagnostic> = loaded.rejected.iter().map(|(d, _)| d).collect();
            diags.extend(c.diagnostics.iter());
            let report = serde_json::json!({
                "ok": loaded.io_errors.is_empty() && loaded.rejected.is_empty() && !c.has_errors(),
                "io_errors": loaded.io_errors,
                "diagnostics": diags,
                "stakeholders": c.program.as_ref().map(|p| p.stakeholders()),
            });
            match serde_json::to_string_pretty(&report) {
                Ok(s) => println!("{s}"),
                Err(e) => eprintln!("error: cannot write JSON: {e}"),
            }
            report["ok"].as_bool().unwrap_or(false)
        }
    };
    if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}
