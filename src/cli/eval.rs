//! `reasonable eval FILE... --signals TRACE`: score a recorded trace of signals step by step.
//!
//! The trace is CSV with a header row naming signals, or JSON lines (one object of
//! `signal: value` per step); chosen by extension (`.csv`; `.jsonl`, `.ndjson`, `.json`),
//! otherwise by content. Agent signals are `agent.<id>.<signal>` (columns or keys) and an
//! agent's kind `agent.<id>.kind` (or `--agent ID=KIND`): a run's own `steps.csv` is such a
//! trace, and so is its `steps.jsonl` (each line's `signals` and `agents`). Empty cells,
//! `nan`, `null` mean "not provided" (NaN). Bools may be `true`/`false`, `yes`/`no` or
//! numbers.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use reasonable_base::text::did_you_mean;
use reasonable_dsl::{
    AgentRef, Evaluation, Program, SignalFrame, SignalId, SignalScope, ValueType, Vocabulary,
    format_number,
};
use reasonable_episode::records::Explanation;
use reasonable_format::records::StepView;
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
    /// The recorded signals: CSV with a header, or JSON lines (a run's steps.csv or
    /// steps.jsonl included).
    #[arg(long, value_name = "TRACE")]
    pub signals: PathBuf,
    /// An agent's kind, when the trace does not give it (`--agent c1=cyclist`); repeatable.
    #[arg(long = "agent", value_name = "ID=KIND")]
    pub agents: Vec<String>,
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

/// An agent of a trace.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TraceAgent {
    pub id: String,
    pub kind: Option<String>,
    /// The agent signals the trace gives for it.
    pub provided: BTreeSet<SignalId>,
}

/// A trace: one frame per step (with a row per agent), and which signals it provides.
#[derive(Debug)]
pub(crate) struct Trace {
    pub frames: Vec<SignalFrame>,
    /// The ego signals it provides.
    pub provided: BTreeSet<SignalId>,
    /// In order of first appearance.
    pub agents: Vec<TraceAgent>,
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

/// What a column or key names.
#[derive(Debug, Clone, PartialEq)]
enum Field {
    Ego(SignalId),
    Agent(String, SignalId),
    AgentKind(String),
    Unknown,
}

fn field(vocab: &Vocabulary, name: &str) -> Field {
    if let Some(rest) = name.strip_prefix("agent.")
        && let Some((id, signal)) = rest.rsplit_once('.')
        && !id.is_empty()
    {
        if signal == "kind" {
            return Field::AgentKind(id.to_owned());
        }
        return match vocab.id(signal) {
            Some(sid)
                if vocab
                    .spec(sid)
                    .is_some_and(|s| s.scope == SignalScope::Agent) =>
            {
                Field::Agent(id.to_owned(), sid)
            }
            _ => Field::Unknown,
        };
    }
    match vocab.id(name) {
        Some(id) if vocab.spec(id).is_some_and(|s| s.scope == SignalScope::Ego) => Field::Ego(id),
        _ => Field::Unknown,
    }
}

/// Builds a trace step by step, agents as they first appear.
#[derive(Default)]
struct TraceBuilder {
    rows: Vec<Step>,
    provided: BTreeSet<SignalId>,
    agents: Vec<TraceAgent>,
    unknown: BTreeSet<String>,
}

#[derive(Default)]
struct Step {
    ego: Vec<(SignalId, f64)>,
    agents: Vec<(usize, SignalId, f64)>,
}

impl TraceBuilder {
    fn agent(&mut self, id: &str) -> usize {
        match self.agents.iter().position(|a| a.id == id) {
            Some(i) => i,
            None => {
                self.agents.push(TraceAgent {
                    id: id.to_owned(),
                    kind: None,
                    provided: BTreeSet::new(),
                });
                self.agents.len() - 1
            }
        }
    }

    /// Records agent `id`'s kind; `Err` when a step gives another.
    fn kind(&mut self, id: &str, kind: &str) -> Result<(), String> {
        let kind = kind.trim();
        if kind.is_empty() {
            return Ok(());
        }
        let i = self.agent(id);
        match &self.agents[i].kind {
            Some(k) if k != kind => Err(format!("agent `{id}` is a {k}, then a {kind}")),
            _ => {
                self.agents[i].kind = Some(kind.to_owned());
                Ok(())
            }
        }
    }

    fn set(&mut self, step: &mut Step, f: &Field, v: f64) {
        match f {
            Field::Ego(id) => {
                self.provided.insert(*id);
                step.ego.push((*id, v));
            }
            Field::Agent(agent, id) => {
                let i = self.agent(agent);
                self.agents[i].provided.insert(*id);
                step.agents.push((i, *id, v));
            }
            Field::AgentKind(_) | Field::Unknown => {}
        }
    }

    fn finish(self, vocab: &Vocabulary) -> Trace {
        let n = self.agents.len();
        let frames = self
            .rows
            .into_iter()
            .map(|step| {
                let mut f = SignalFrame::with_agents(vocab, n);
                for (id, v) in step.ego {
                    f.set(id, v);
                }
                for (a, id, v) in step.agents {
                    f.set_agent(a, id, v);
                }
                f
            })
            .collect();
        Trace {
            frames,
            provided: self.provided,
            agents: self.agents,
            unknown: self.unknown.into_iter().collect(),
        }
    }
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
    let mut b = TraceBuilder::default();
    let mut columns = Vec::with_capacity(headers.len());
    let mut seen = BTreeSet::new();
    for h in headers.iter() {
        if !seen.insert(h) {
            return Err(format!("{name}: column `{h}` appears twice in the header"));
        }
        let f = field(vocab, h);
        match &f {
            Field::Unknown => {
                b.unknown.insert(h.to_owned());
            }
            Field::Agent(id, _) | Field::AgentKind(id) => {
                b.agent(id);
            }
            Field::Ego(_) => {}
        }
        columns.push(f);
    }
    for (row, rec) in rdr.records().enumerate() {
        // Row numbers as a spreadsheet shows them: the header is row 1.
        let line = row + 2;
        let rec = rec.map_err(|e| format!("{name}: row {line}: {e}"))?;
        let mut step = Step::default();
        for (k, cell) in rec.iter().enumerate() {
            let Some(f) = columns.get(k) else {
                continue;
            };
            match f {
                Field::AgentKind(id) => b
                    .kind(id, cell)
                    .map_err(|e| format!("{name}: row {line}: {e}"))?,
                Field::Ego(id) | Field::Agent(_, id) => {
                    let v = parse_value(cell, is_bool(vocab, *id)).map_err(|e| {
                        format!("{name}: row {line}, column `{}`: {e}", &headers[k])
                    })?;
                    b.set(&mut step, f, v);
                }
                Field::Unknown => {}
            }
        }
        b.rows.push(step);
    }
    Ok(b.finish(vocab))
}

fn json_number(
    vocab: &Vocabulary,
    id: SignalId,
    v: &serde_json::Value,
    at: &str,
) -> Result<f64, String> {
    Ok(match v {
        serde_json::Value::Number(n) => n.as_f64().unwrap_or(f64::NAN),
        serde_json::Value::Bool(b) => f64::from(u8::from(*b)),
        serde_json::Value::Null => f64::NAN,
        serde_json::Value::String(s) => {
            parse_value(s, is_bool(vocab, id)).map_err(|e| format!("{at}: {e}"))?
        }
        _ => return Err(format!("{at}: expected a number or a bool")),
    })
}

fn load_jsonl(name: &str, text: &str, vocab: &Vocabulary) -> Result<Trace, String> {
    use serde_json::{Map, Value};
    let mut b = TraceBuilder::default();
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let obj: Map<String, Value> = serde_json::from_str(line)
            .map_err(|e| format!("{name}: line {line_no}: not a JSON object of signals: {e}"))?;
        let mut step = Step::default();
        // A run's steps.jsonl, read through the public format: the ego's signals under
        // `signals`, each agent's under its entry of `agents`.
        if obj.contains_key("signals") {
            let view: StepView = serde_json::from_value(Value::Object(obj)).map_err(|e| {
                format!("{name}: line {line_no}: not a step of a run's steps.jsonl: {e}")
            })?;
            for (k, x) in view.signals.iter() {
                match field(vocab, k) {
                    f @ Field::Ego(_) => b.set(&mut step, &f, x),
                    _ => {
                        b.unknown.insert(k.to_owned());
                    }
                }
            }
            for a in &view.agents {
                b.kind(&a.id, a.kind.as_str())
                    .map_err(|e| format!("{name}: line {line_no}: {e}"))?;
                b.agent(&a.id);
                for (k, x) in a.signals.iter() {
                    let f = field(vocab, &format!("agent.{}.{k}", a.id));
                    if let Field::Agent(..) = f {
                        b.set(&mut step, &f, x);
                    }
                }
            }
            b.rows.push(step);
            continue;
        }
        for (k, v) in &obj {
            match field(vocab, k) {
                Field::AgentKind(id) => match v {
                    Value::String(kind) => b
                        .kind(&id, kind)
                        .map_err(|e| format!("{name}: line {line_no}: {e}"))?,
                    _ => {
                        return Err(format!(
                            "{name}: line {line_no}, `{k}`: expected a kind, e.g. \"cyclist\""
                        ));
                    }
                },
                Field::Unknown => {
                    b.unknown.insert(k.clone());
                }
                f @ (Field::Ego(_) | Field::Agent(..)) => {
                    let (Field::Ego(id) | Field::Agent(_, id)) = f else {
                        continue;
                    };
                    let x = json_number(vocab, id, v, &format!("{name}: line {line_no}, `{k}`"))?;
                    b.set(&mut step, &f, x);
                }
            }
        }
        b.rows.push(step);
    }
    Ok(b.finish(vocab))
}

/// The trace's agents as the program is built for them: kinds from the trace, or from
/// `--agent ID=KIND` (which wins). `Err` names an agent without a kind, or a bad flag.
pub(crate) fn trace_agents(
    trace: &Trace,
    flags: &[String],
    vocab: &Vocabulary,
) -> Result<Vec<AgentRef>, String> {
    let mut given = Vec::new();
    for flag in flags {
        let Some((id, kind)) = flag.split_once('=') else {
            return Err(format!(
                "--agent {flag}: write ID=KIND, e.g. --agent c1=cyclist"
            ));
        };
        given.push((id.trim().to_owned(), kind.trim().to_owned()));
    }
    for (id, _) in &given {
        if !trace.agents.iter().any(|a| &a.id == id) {
            return Err(format!(
                "--agent {id}=...: the trace has no agent `{id}` (its agents: {})",
                if trace.agents.is_empty() {
                    "none".to_owned()
                } else {
                    trace
                        .agents
                        .iter()
                        .map(|a| a.id.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                }
            ));
        }
    }
    trace
        .agents
        .iter()
        .map(|a| {
            let kind = given
                .iter()
                .find(|(id, _)| *id == a.id)
                .map(|(_, k)| k.clone())
                .or_else(|| a.kind.clone())
                .ok_or_else(|| {
                    format!(
                        "the kind of agent `{0}` is not known: add a column `agent.{0}.kind` \
                         or pass --agent {0}=cyclist (or another kind)",
                        a.id
                    )
                })?;
            if !vocab.kinds().contains(&kind) {
                return Err(format!(
                    "agent `{}`: `{kind}` is not a kind of agent (the kinds: {})",
                    a.id,
                    vocab.kinds().join(", ")
                ));
            }
            Ok(AgentRef {
                id: a.id.clone(),
                kind,
            })
        })
        .collect()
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

/// A clear error listing the signals the program reads but the trace lacks (an agent signal
/// must be there for every agent whose instance or aggregate reads it).
pub(crate) fn missing_signals(
    program: &Program,
    trace: &Trace,
    vocab: &Vocabulary,
) -> Option<String> {
    let mut missing: Vec<(String, ValueType)> = Vec::new();
    for s in program.signals_used() {
        match vocab.spec(s.id).map(|spec| spec.scope) {
            Some(SignalScope::Agent) => {
                for (i, a) in trace.agents.iter().enumerate() {
                    if program.reads_agent_signal(i, s.id) && !a.provided.contains(&s.id) {
                        missing.push((format!("agent.{}.{}", a.id, s.name), s.ty));
                    }
                }
            }
            _ => {
                if !trace.provided.contains(&s.id) {
                    missing.push((s.name.clone(), s.ty));
                }
            }
        }
    }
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
    for (name, ty) in &missing {
        let ty = match ty {
            ValueType::Bool => "bool".to_string(),
            ValueType::Number(u) => u.to_string(),
        };
        msg.push_str(&format!("\n  {name} ({ty})"));
        if let Some(h) = did_you_mean(name, trace.unknown.iter().map(String::as_str)) {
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
    let program = match trace_agents(&trace, &args.agents, &vocab) {
        Ok(agents) => program.with_agents(&agents),
        Err(e) => {
            eprintln!("error: {}: {e}", args.signals.display());
            return ExitCode::from(1);
        }
    };
    if let Some(msg) = missing_signals(&program, &trace, &vocab) {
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
        let tr = trace_from(
            "t,ego_speed,in_oncoming_lane,agent.c1.ref_distance,agent.c1.kind,foo\n\
             0,1.4,true,9.7,cyclist,1\n0.1,,no,,cyclist,2\n",
        );
        let v = Vocabulary::standard();
        let speed = v.id("ego_speed").expect("signal");
        let b = v.id("in_oncoming_lane").expect("signal");
        let d = v.id("ref_distance").expect("signal");
        assert_eq!(tr.frames.len(), 2);
        assert_eq!(tr.frames[0].get(speed), 1.4);
        assert_eq!(tr.frames[0].get(b), 1.0);
        assert_eq!(tr.frames[0].get_agent(0, d), 9.7);
        assert!(tr.frames[1].get(speed).is_nan());
        assert!(tr.frames[1].get_agent(0, d).is_nan());
        assert_eq!(tr.frames[1].get(b), 0.0);
        assert_eq!(tr.unknown, vec!["foo".to_string()]);
        assert_eq!(tr.agents.len(), 1);
        assert_eq!(tr.agents[0].kind.as_deref(), Some("cyclist"));
        let refs = trace_agents(&tr, &[], &v).expect("kinds known");
        assert_eq!(refs[0].id, "c1");
        let e = trace_agents(&tr, &["c2=car".into()], &v).expect_err("no c2");
        assert!(e.contains("no agent `c2`"), "{e}");
    }

    #[test]
    fn an_agent_without_a_kind_is_named() {
        let v = Vocabulary::standard();
        let tr = trace_from("t,agent.c1.clearance\n0,3\n");
        let e = trace_agents(&tr, &[], &v).expect_err("kind unknown");
        assert!(
            e.contains("agent.c1.kind") && e.contains("--agent c1="),
            "{e}"
        );
        let refs = trace_agents(&tr, &["c1=pedestrian".into()], &v).expect("given");
        assert_eq!(refs[0].kind, "pedestrian");
        let e = trace_agents(&tr, &["c1=unicorn".into()], &v).expect_err("not a kind");
        assert!(e.contains("not a kind of agent"), "{e}");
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
        let no_t = trace_from("ego_speed\n1\n2\n");
        assert_eq!(steps_dt(&no_t, &v, 0.5).expect("default"), vec![0.5, 0.5]);
    }

    #[test]
    fn bad_cells_name_row_and_column() {
        let e = load_csv("t.csv", "agent.c1.gap\n1\nabc\n", &Vocabulary::standard())
            .expect_err("not a number");
        assert!(e.contains("row 3, column `agent.c1.gap`"), "{e}");
        let e = load_csv(
            "t.csv",
            "agent.c1.kind\ncyclist\ncar\n",
            &Vocabulary::standard(),
        )
        .expect_err("two kinds");
        assert!(
            e.contains("row 3") && e.contains("is a cyclist, then a car"),
            "{e}"
        );
    }

    #[test]
    fn json_lines_flat_and_as_a_run_writes_them() {
        let v = Vocabulary::standard();
        let tr = load_jsonl(
            "t.jsonl",
            "{\"t\": 0, \"in_oncoming_lane\": true, \"agent.p1.gap\": null, \"agent.p1.kind\": \"pedestrian\"}\n\n{\"t\": 0.1}\n",
            &v,
        )
        .expect("valid");
        assert_eq!(tr.frames.len(), 2);
        assert_eq!(
            tr.frames[0].get(v.id("in_oncoming_lane").expect("signal")),
            1.0
        );
        assert!(
            tr.agents[0]
                .provided
                .contains(&v.id("gap").expect("signal"))
        );
        assert!(load_jsonl("t.jsonl", "[1,2]\n", &v).is_err());
        // A line of a run's steps.jsonl, read through the public format (`ttc` is `null`:
        // no collision course).
        let step = concat!(
            r#"{"step":0,"t_s":0.0,"ego":{"x_m":1.5,"y_m":-22.0,"heading_rad":1.5707963267948966,"speed_mps":1.4},"#,
            r#""agents":[{"id":"c1","kind":"cyclist","x_m":2.0,"y_m":-12.3,"heading_rad":1.5707963267948966,"speed_mps":1.4,"signals":{"ref_distance":9.7,"following":1.0,"ttc":null}}],"#,
            r#""input":{"accel_mps2":0.0,"steer_rad":0.0},"signals":{"t":0.0,"ego_speed":1.4},"stakeholders":[],"decision":"aligned","#,
            r#""solver":{"status":"solved","iterations":9,"fallback":false},"#,
            r#""reference":{"path":0,"progress_m":0.0,"lateral_error_m":0.0,"stop_at_m":1e9,"conflict_predicted":false}}"#
        );
        let tr = load_jsonl("steps.jsonl", step, &v).expect("a step line");
        assert_eq!(tr.frames[0].get(v.id("ego_speed").expect("signal")), 1.4);
        assert_eq!(
            tr.frames[0].get_agent(0, v.id("following").expect("signal")),
            1.0
        );
        assert_eq!(tr.agents[0].kind.as_deref(), Some("cyclist"));
        assert!(
            tr.frames[0]
                .get_agent(0, v.id("ttc").expect("signal"))
                .is_nan()
        );
        // Half a step is not a step: the error says so and where.
        let half = r#"{"step":0,"t_s":0.0,"signals":{"t":0.0}}"#;
        let err = load_jsonl("steps.jsonl", half, &v).expect_err("not a step");
        assert!(
            err.starts_with(
                "steps.jsonl: line 1: not a step of a run's steps.jsonl: missing field"
            ),
            "{err}"
        );
    }
}
