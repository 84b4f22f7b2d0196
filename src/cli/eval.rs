//! `reasonable eval FILE... --signals TRACE`: score a recorded trace of signals step by step.
//!
//! The trace is CSV with a header row naming signals, or JSON lines (one object of
//! `signal: value` per step); chosen by extension (`.csv`; `.jsonl`, `.ndjson`, `.json`),
//! otherwise by content. Empty cells, `nan`, `null` mean "not provided" (NaN). Bools may be
//! `true`/`false`, `yes`/`no` or numbers.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use reasonable_base::text::did_you_mean;
use reasonable_dsl::{
    Evaluation, Program, SignalFrame, SignalId, ValueType, Vocabulary, format_number,
};
use reasonable_supervisor::records::Explanation;
use reasonable_supervisor::trigger::ReplanPolicy;
use reasonable_supervisor::{Mode, Supervisor, Verdict};

use super::check::{compile_and_report, load_sources};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum EvalFormat {
    /// Aligned columns for reading.
    Table,
    /// Comma-separated, full precision.
    Csv,
}

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Stakeholder files, or directories of `*.reasons` files.
    #[arg(required = true, value_name = "FILE")]
    pub files: Vec<PathBuf>,
    /// The recorded signals: CSV with a header, or JSON lines.
    #[arg(long, value_name = "TRACE")]
    pub signals: PathBuf,
    /// Output format (stdout).
    #[arg(long, value_enum, default_value = "table")]
    pub format: EvalFormat,
    /// Time step in seconds, used when the trace has no `t` column.
    #[arg(long = "dt-s", default_value_t = 0.1, value_name = "SECONDS")]
    pub dt_s: f64,
    /// Print (stderr) where the supervisor would replan and why, with the default replan
    /// policy: the same decision path as a run.
    #[arg(long)]
    pub explain: bool,
}

/// A trace: one frame per step, and which signals it provides.
#[derive(Debug)]
pub(crate) struct Trace {
    pub frames: Vec<SignalFrame>,
    pub provided: BTreeSet<SignalId>,
    /// Column names that are not signals (ignored).
    pub unknown: Vec<String>,
}

fn parse_value(raw: &str, is_bool: bool) -> Result<f64, String> {
    let v = raw.trim();
    match v.to_ascii_lowercase().as_str() {
        "" | "nan" | "na" | "null" | "none" => return Ok(f64::NAN),
        "true" | "yes" => return Ok(1.0),
        "false" | "no" => return Ok(0.0),
        _ => {}
    }
    let x: f64 = v.parse().map_err(|_| {
        format!(
            "`{v}` is not a number{}",
            if is_bool { " or true/false" } else { "" }
        )
    })?;
    Ok(x)
}

enum Kind {
    Csv,
    JsonLines,
}

fn detect(path: &Path, text: &str) -> Kind {
    match path.extension().and_then(|e| e.to_str()) {
        Some("csv") => Kind::Csv,
        Some("jsonl" | "ndjson" | "json") => Kind::JsonLines,
        _ if text.trim_start().starts_with('{') => Kind::JsonLines,
        _ => Kind::Csv,
    }
}

pub(crate) fn load_trace(path: &Path, vocab: &Vocabulary) -> Result<Trace, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read `{}`: {e}", path.display()))?;
    let name = path.display().to_string();
    match detect(path, &text) {
        Kind::Csv => load_csv(&name, &text, vocab),
        Kind::JsonLines => load_jsonl(&name, &text, vocab),
    }
}

fn is_bool(vocab: &Vocabulary, id: SignalId) -> bool {
    vocab.spec(id).is_some_and(|s| s.ty == ValueType::Bool)
}

fn load_csv(name: &str, text: &str, vocab: &Vocabulary) -> Result<Trace, String> {
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let headers = rdr
        .headers()
        .map_err(|e| format!("{name}: cannot read the header row: {e}"))?
        .clone();
    let mut columns = Vec::with_capacity(headers.len());
    let mut provided = BTreeSet::new();
    let mut unknown = Vec::new();
    for h in headers.iter() {
        let id = vocab.id(h);
        match id {
            Some(id) => {
                if !provided.insert(id) {
                    return Err(format!("{name}: column `{h}` appears twice in the header"));
                }
            }
            None => unknown.push(h.to_string()),
        }
        columns.push(id);
    }
    let mut frames = Vec::new();
    for (row, rec) in rdr.records().enumerate() {
        // Row numbers as a spreadsheet shows them: the header is row 1.
        let line = row + 2;
        let rec = rec.map_err(|e| format!("{name}: row {line}: {e}"))?;
        let mut f = SignalFrame::new(vocab);
        for (k, field) in rec.iter().enumerate() {
            if let Some(Some(id)) = columns.get(k) {
                let v = parse_value(field, is_bool(vocab, *id))
                    .map_err(|e| format!("{name}: row {line}, column `{}`: {e}", &headers[k]))?;
                f.set(*id, v);
            }
        }
        frames.push(f);
    }
    Ok(Trace {
        frames,
        provided,
        unknown,
    })
}

fn load_jsonl(name: &str, text: &str, vocab: &Vocabulary) -> Result<Trace, String> {
    let mut frames = Vec::new();
    let mut provided = BTreeSet::new();
    let mut unknown = BTreeSet::new();
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let obj: serde_json::Map<String, serde_json::Value> = serde_json::from_str(line)
            .map_err(|e| format!("{name}: line {line_no}: not a JSON object of signals: {e}"))?;
        let mut f = SignalFrame::new(vocab);
        for (k, v) in &obj {
            let Some(id) = vocab.id(k) else {
                unknown.insert(k.clone());
                continue;
            };
            let x = match v {
                serde_json::Value::Number(n) => n.as_f64().unwrap_or(f64::NAN),
                serde_json::Value::Bool(b) => {
                    if *b {
                        1.0
                    } else {
                        0.0
                    }
                }
                serde_json::Value::Null => f64::NAN,
                serde_json::Value::String(s) => parse_value(s, is_bool(vocab, id))
                    .map_err(|e| format!("{name}: line {line_no}, `{k}`: {e}"))?,
                _ => {
                    return Err(format!(
                        "{name}: line {line_no}, `{k}`: expected a number or a bool"
                    ));
                }
            };
            provided.insert(id);
            f.set(id, x);
        }
        frames.push(f);
    }
    Ok(Trace {
        frames,
        provided,
        unknown: unknown.into_iter().collect(),
    })
}

/// The time step of each row: from consecutive `t` values when the trace has them (the
/// first row takes the second's step), else `default_dt_s`.
pub(crate) fn steps_dt(
    trace: &Trace,
    vocab: &Vocabulary,
    default_dt_s: f64,
) -> Result<Vec<f64>, String> {
    let n = trace.frames.len();
    let Some(t_id) = vocab.id("t").filter(|id| trace.provided.contains(id)) else {
        return Ok(vec![default_dt_s; n]);
    };
    let ts: Vec<f64> = trace.frames.iter().map(|f| f.get(t_id)).collect();
    for (i, t) in ts.iter().enumerate() {
        if !t.is_finite() {
            return Err(format!("step {}: `t` is missing or not a number", i + 1));
        }
    }
    let mut dts = Vec::with_capacity(n);
    for i in 1..n {
        let dt = ts[i] - ts[i - 1];
        if dt <= 0.0 {
            return Err(format!(
                "step {}: `t` must increase, but goes from {} to {}",
                i + 1,
                ts[i - 1],
                ts[i]
            ));
        }
        dts.push(dt);
    }
    let first = dts.first().copied().unwrap_or(default_dt_s);
    dts.insert(0, first);
    dts.truncate(n);
    Ok(dts)
}

/// A clear error listing the signals the program reads but the trace lacks.
pub(crate) fn missing_signals(program: &Program, trace: &Trace) -> Option<String> {
    let missing: Vec<_> = program
        .signals_used()
        .iter()
        .filter(|s| !trace.provided.contains(&s.id))
        .collect();
    if missing.is_empty() {
        return None;
    }
    let mut msg = format!(
        "the trace lacks {} the stakeholders read:",
        if missing.len() == 1 {
            "a signal"
        } else {
            "signals"
        }
    );
    for s in &missing {
        let ty = match s.ty {
            ValueType::Bool => "bool".to_string(),
            ValueType::Number(u) => u.to_string(),
        };
        msg.push_str(&format!("\n  {} ({ty})", s.name));
        if let Some(h) = did_you_mean(&s.name, trace.unknown.iter().map(String::as_str)) {
            msg.push_str(&format!(
                " — the trace has a column that looks like it: {h}"
            ));
        }
    }
    Some(msg)
}

struct Column {
    header: String,
    decimals: usize,
}

pub(crate) fn run(args: Args) -> ExitCode {
    let vocab = Vocabulary::standard();
    if !(args.dt_s.is_finite() && args.dt_s > 0.0) {
        eprintln!(
            "error: --dt-s must be a positive number of seconds, got {}",
            args.dt_s
        );
        return ExitCode::from(1);
    }
    let loaded = load_sources(&args.files);
    let (compilation, ok) = compile_and_report(&loaded, &vocab);
    let (true, Some(program)) = (ok, compilation.program) else {
        eprintln!("error: the stakeholder files do not compile");
        return ExitCode::from(1);
    };
    let trace = match load_trace(&args.signals, &vocab) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    if let Some(msg) = missing_signals(&program, &trace) {
        eprintln!("error: {msg}");
        return ExitCode::from(1);
    }
    let dts = match steps_dt(&trace, &vocab, args.dt_s) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("error: {}: {e}", args.signals.display());
            return ExitCode::from(1);
        }
    };

    let mut columns = vec![
        Column {
            header: "step".into(),
            decimals: 0,
        },
        Column {
            header: "t".into(),
            decimals: 2,
        },
    ];
    for st in program.stakeholders() {
        columns.push(Column {
            header: st.name.clone(),
            decimals: 4,
        });
        for t in &st.terms {
            columns.push(Column {
                header: format!("{}.{}", st.name, t.name),
                decimals: 4,
            });
        }
        for a in &st.accumulators {
            columns.push(Column {
                header: format!("{}.{}", st.name, a.name),
                decimals: 2,
            });
        }
    }
    let t_id = vocab.id("t").filter(|id| trace.provided.contains(id));
    // The closed loop's decision path, with the default replan policy: `--explain` says where
    // the supervisor would replan, and why, as a run would.
    let mut supervisor =
        Supervisor::new(program.clone(), ReplanPolicy::default(), Mode::Supervised);
    let mut rows: Vec<Vec<f64>> = Vec::with_capacity(trace.frames.len());
    let mut clock_s = 0.0;
    for (k, (frame, &dt)) in trace.frames.iter().zip(&dts).enumerate() {
        let t = match t_id {
            Some(id) => frame.get(id),
            None => {
                clock_s = if k == 0 { 0.0 } else { clock_s + dt };
                clock_s
            }
        };
        let verdict = supervisor.step(frame, t, dt);
        let e = supervisor.evaluation();
        let mut row = vec![(k + 1) as f64, t];
        for (si, st) in program.stakeholders().iter().enumerate() {
            row.push(e.score(si));
            for ti in 0..st.terms.len() {
                row.push(e.term(si, ti));
            }
            for (_, v) in e.accumulators(si) {
                row.push(v);
            }
        }
        if args.explain
            && let Verdict::Replan(why) = &verdict
        {
            print_explanation(&program, e, why, t);
        }
        rows.push(row);
    }

    match args.format {
        EvalFormat::Table => print_table(&columns, &rows),
        EvalFormat::Csv => {
            if let Err(e) = print_csv(&columns, &rows) {
                eprintln!("error: cannot write CSV: {e}");
                return ExitCode::from(1);
            }
        }
    }
    ExitCode::SUCCESS
}

/// Where the supervisor would replan (stderr): the stakeholder to blame, its score against
/// its threshold, and the term to blame with what its explanation template says.
fn print_explanation(program: &Program, e: &Evaluation, why: &Explanation, t_s: f64) {
    eprintln!(
        "t = {} s: {}'s score {} fell below its threshold {}",
        format_number(t_s, Some(2)),
        why.stakeholder_title,
        format_number(why.score, Some(3)),
        format_number(why.threshold, None)
    );
    let Some(si) = program.stakeholder_index(&why.stakeholder) else {
        return;
    };
    let Some(ti) = program.stakeholders()[si]
        .terms
        .iter()
        .position(|t| t.name == why.term)
    else {
        return;
    };
    let because = program
        .explain_term(si, ti, e)
        .map(|x| format!(": {x}"))
        .unwrap_or_default();
    eprintln!(
        "  {} = {}{because}",
        why.term_title,
        format_number(why.term_value, Some(3))
    );
}

fn print_table(columns: &[Column], rows: &[Vec<f64>]) {
    let cells: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            r.iter()
                .zip(columns)
                .map(|(v, c)| format!("{v:.prec$}", prec = c.decimals))
                .collect()
        })
        .collect();
    let widths: Vec<usize> = columns
        .iter()
        .enumerate()
        .map(|(i, c)| {
            cells
                .iter()
                .map(|r| r.get(i).map_or(0, String::len))
                .max()
                .unwrap_or(0)
                .max(c.header.len())
        })
        .collect();
    let line = |items: Vec<&str>| {
        items
            .iter()
            .zip(&widths)
            .map(|(s, w)| format!("{s:>w$}"))
            .collect::<Vec<_>>()
            .join("  ")
    };
    println!(
        "{}",
        line(columns.iter().map(|c| c.header.as_str()).collect())
    );
    for r in &cells {
        println!("{}", line(r.iter().map(String::as_str).collect()));
    }
}

fn print_csv(columns: &[Column], rows: &[Vec<f64>]) -> Result<(), csv::Error> {
    let mut w = csv::Writer::from_writer(std::io::stdout().lock());
    w.write_record(columns.iter().map(|c| c.header.as_str()))?;
    for r in rows {
        w.write_record(r.iter().enumerate().map(|(i, v)| {
            if i == 0 {
                format!("{v:.0}")
            } else {
                format!("{v}")
            }
        }))?;
    }
    w.flush()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace_from(csv: &str) -> Trace {
        load_csv("t.csv", csv, &Vocabulary::standard()).expect("valid trace")
    }

    #[test]
    fn csv_values_bools_and_gaps() {
        let tr = trace_from("t,vru_distance,behind_vru,foo\n0,9.7,true,1\n0.1,,no,2\n");
        let v = Vocabulary::standard();
        let d = v.id("vru_distance").expect("signal");
        let b = v.id("behind_vru").expect("signal");
        assert_eq!(tr.frames.len(), 2);
        assert_eq!(tr.frames[0].get(d), 9.7);
        assert_eq!(tr.frames[0].get(b), 1.0);
        assert!(tr.frames[1].get(d).is_nan());
        assert_eq!(tr.frames[1].get(b), 0.0);
        assert_eq!(tr.unknown, vec!["foo".to_string()]);
    }

    #[test]
    fn dt_from_time_column() {
        let v = Vocabulary::standard();
        let tr = trace_from("t\n0\n0.1\n0.3\n");
        let dts = steps_dt(&tr, &v, 0.5).expect("increasing");
        // Tolerance: float subtraction, 1e-12 s.
        assert!((dts[0] - 0.1).abs() < 1e-12);
        assert!((dts[2] - 0.2).abs() < 1e-12);
        let bad = trace_from("t\n0\n0\n");
        assert!(steps_dt(&bad, &v, 0.1).is_err());
        let no_t = trace_from("vru_distance\n1\n2\n");
        assert_eq!(steps_dt(&no_t, &v, 0.5).expect("default"), vec![0.5, 0.5]);
    }

    #[test]
    fn bad_cells_name_row_and_column() {
        let e = load_csv("t.csv", "vru_distance\n1\nabc\n", &Vocabulary::standard())
            .expect_err("not a number");
        assert!(e.contains("row 3, column `vru_distance`"), "{e}");
    }

    #[test]
    fn json_lines() {
        let v = Vocabulary::standard();
        let tr = load_jsonl(
            "t.jsonl",
            "{\"t\": 0, \"behind_vru\": true, \"vru_distance\": null}\n\n{\"t\": 0.1}\n",
            &v,
        )
        .expect("valid");
        assert_eq!(tr.frames.len(), 2);
        assert_eq!(tr.frames[0].get(v.id("behind_vru").expect("signal")), 1.0);
        assert!(tr.provided.contains(&v.id("vru_distance").expect("signal")));
        assert!(load_jsonl("t.jsonl", "[1,2]\n", &v).is_err());
    }
}
