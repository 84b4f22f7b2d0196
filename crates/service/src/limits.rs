//! What one request may cost: the bounds on what a client may submit and on what a run may
//! produce. Each has a setting key that is also its command-line flag (`max_stakeholders` is
//! `--max-stakeholders`, env `REASONABLE_MAX_STAKEHOLDERS`); a refusal names the limit and
//! its value ([`LimitExceeded`]), and the API turns it into a problem document.

use reasonable_base::settings::{SettingError, Validator};
use reasonable_base::text::Source;
use reasonable_dsl::{AgentRef, Program};
use reasonable_episode::scenario::Scenario;

/// The bounds on what a request may submit and a run may produce.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// Stakeholders in one run, check or evaluation. Default 32.
    pub max_stakeholders: usize,
    /// Reason terms of one stakeholder. Default 64.
    pub max_terms: usize,
    /// Compiled instructions of one stakeholder, on average over a request's stakeholders
    /// (the program may have at most this many times the number of stakeholders). Default
    /// 2048.
    pub max_instructions: usize,
    /// Bytes of a submitted file name (after sanitising). Default 255.
    pub max_file_name_bytes: usize,
    /// A run's outputs: its longest possible number of steps times its stakeholders (an
    /// evaluation: points times stakeholders). Default 250 000.
    pub max_run_outputs: u64,
    /// Bytes of one step event's JSON (an SSE `step` event, a row of `/steps`). Default
    /// 64 KiB.
    pub max_step_event_bytes: usize,
    /// Overrides (`KEY=VALUE`) of one run. Default 64: each is checked against the scenario
    /// or the stakeholders, and more than a few dozen is a file, not an override.
    pub max_overrides: usize,
    /// Bytes of one override, `KEY=VALUE` as written. Default 256 (the longest key is well
    /// under 100 bytes).
    pub max_override_bytes: usize,
    /// Bytes of a run's step events (their JSON, as `/steps` and the event stream send
    /// them): checked before the run is accepted, as its step records (its step limit and
    /// the initial state) times the size of its first one, and again as it runs. Default
    /// 128 MiB, so that ten of the largest runs fit in the default 2 GiB database.
    pub max_run_bytes: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_stakeholders: 32,
            max_terms: 64,
            max_instructions: 2048,
            max_file_name_bytes: 255,
            max_run_outputs: 250_000,
            max_step_event_bytes: 64 << 10,
            max_overrides: 64,
            max_override_bytes: 256,
            max_run_bytes: 128 << 20,
        }
    }
}

/// A request over one of the [`Limits`] (or another documented bound).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what}: {actual} exceeds the limit of {value} (`{name}`)")]
pub struct LimitExceeded {
    /// The setting's key (its flag without the dashes, e.g. `max_stakeholders`).
    pub name: &'static str,
    /// The limit in force.
    pub value: u64,
    /// What the request asked for.
    pub actual: u64,
    /// What was counted, in words.
    pub what: String,
}

impl LimitExceeded {
    pub fn new(name: &'static str, value: u64, actual: u64, what: impl Into<String>) -> Self {
        Self {
            name,
            value,
            actual,
            what: what.into(),
        }
    }

    /// The command-line flag that sets the limit.
    pub fn flag(&self) -> String {
        format!("--{}", self.name.replace('_', "-"))
    }
}

/// `program` as evaluated in `scenario`: a stakeholder bound to agents (`for each cyclist`)
/// is one instance per matching agent, so 32 bound stakeholders and 64 cyclists are 2048.
pub fn as_evaluated(program: &Program, scenario: &Scenario) -> Program {
    let agents: Vec<AgentRef> = scenario
        .agents()
        .iter()
        .map(|a| AgentRef {
            id: a.id.clone(),
            kind: a.kind.as_str().to_owned(),
        })
        .collect();
    program.with_agents(&agents)
}

fn count(n: usize) -> u64 {
    u64::try_from(n).unwrap_or(u64::MAX)
}

impl Limits {
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_count("max_stakeholders", self.max_stakeholders, 1, 100_000);
        v.check_count("max_terms", self.max_terms, 1, 100_000);
        v.check_count("max_instructions", self.max_instructions, 16, 10_000_000);
        v.check_count("max_file_name_bytes", self.max_file_name_bytes, 16, 4096);
        v.check_count(
            "max_run_outputs",
            usize::try_from(self.max_run_outputs).unwrap_or(usize::MAX),
            1,
            1_000_000_000,
        );
        v.check_count(
            "max_step_event_bytes",
            self.max_step_event_bytes,
            1024,
            1 << 30,
        );
        v.check_count("max_overrides", self.max_overrides, 0, 10_000);
        v.check_count("max_override_bytes", self.max_override_bytes, 16, 1 << 16);
        v.check_count(
            "max_run_bytes",
            usize::try_from(self.max_run_bytes).unwrap_or(usize::MAX),
            1 << 16,
            1 << 40,
        );
        v.finish()
    }

    /// A run's overrides, before any is parsed: their number, and each one's length.
    pub fn check_overrides<'a>(
        &self,
        overrides: impl ExactSizeIterator<Item = &'a str>,
    ) -> Result<(), LimitExceeded> {
        if overrides.len() > self.max_overrides {
            return Err(LimitExceeded::new(
                "max_overrides",
                count(self.max_overrides),
                count(overrides.len()),
                "overrides",
            ));
        }
        for (i, o) in overrides.enumerate() {
            if o.len() > self.max_override_bytes {
                return Err(LimitExceeded::new(
                    "max_override_bytes",
                    count(self.max_override_bytes),
                    count(o.len()),
                    format!("bytes of override {i}"),
                ));
            }
        }
        Ok(())
    }

    /// Before compiling: the number of files, and an upper bound of the stakeholder blocks
    /// (the word `stakeholder` where a block can start), so that compiling stays cheap.
    pub fn check_sources(&self, sources: &[Source]) -> Result<(), LimitExceeded> {
        let max = self.max_stakeholders;
        if sources.len() > max {
            return Err(LimitExceeded::new(
                "max_stakeholders",
                count(max),
                count(sources.len()),
                "stakeholder files (each declares at least one stakeholder)",
            ));
        }
        let blocks: usize = sources.iter().map(|s| block_starts(&s.text)).sum();
        if blocks > max.saturating_mul(4).max(64) {
            return Err(LimitExceeded::new(
                "max_stakeholders",
                count(max),
                count(blocks),
                "stakeholder declarations (lines starting with `stakeholder`)",
            ));
        }
        Ok(())
    }

    /// After compiling: stakeholders, terms per stakeholder and instructions.
    pub fn check_program(&self, program: &Program) -> Result<(), LimitExceeded> {
        let stakeholders = program.stakeholders();
        if stakeholders.len() > self.max_stakeholders {
            return Err(LimitExceeded::new(
                "max_stakeholders",
                count(self.max_stakeholders),
                count(stakeholders.len()),
                "stakeholders",
            ));
        }
        if let Some(s) = stakeholders.iter().find(|s| s.terms.len() > self.max_terms) {
            return Err(LimitExceeded::new(
                "max_terms",
                count(self.max_terms),
                count(s.terms.len()),
                format!("reason terms of stakeholder `{}`", s.name),
            ));
        }
        let budget = self
            .max_instructions
            .saturating_mul(stakeholders.len().max(1));
        if program.instruction_count() > budget {
            return Err(LimitExceeded::new(
                "max_instructions",
                count(self.max_instructions),
                count(
                    program
                        .instruction_count()
                        .div_ceil(stakeholders.len().max(1)),
                ),
                "compiled instructions per stakeholder (on average)",
            ));
        }
        Ok(())
    }

    /// `steps` (at most) times the program's stakeholders. Pass the program as evaluated
    /// ([`as_evaluated`]): a bound stakeholder produces outputs once per matching agent.
    pub fn check_outputs(
        &self,
        steps: u64,
        program: &Program,
        what: &str,
    ) -> Result<(), LimitExceeded> {
        let outputs = steps.saturating_mul(count(program.stakeholders().len()));
        if outputs > self.max_run_outputs {
            return Err(LimitExceeded::new(
                "max_run_outputs",
                self.max_run_outputs,
                outputs,
                format!(
                    "{what} ({steps} x {} stakeholders as evaluated)",
                    program.stakeholders().len()
                ),
            ));
        }
        Ok(())
    }

    /// A run's size before it runs: `records` step records (the step limit and the initial
    /// state) of `step_bytes` each, the size of its first step event (the same agents and
    /// stakeholders every step). `what` describes the run for the detail (its agents,
    /// stakeholders and terms).
    pub fn check_run_bytes(
        &self,
        records: u64,
        step_bytes: u64,
        what: &str,
    ) -> Result<(), LimitExceeded> {
        let bytes = records.saturating_mul(step_bytes);
        if bytes > self.max_run_bytes {
            return Err(LimitExceeded::new(
                "max_run_bytes",
                self.max_run_bytes,
                bytes,
                format!(
                    "bytes of the run's step events ({records} step records x {step_bytes} \
                     bytes, {what}; {} MiB against {} MiB)",
                    mib(bytes),
                    mib(self.max_run_bytes)
                ),
            ));
        }
        Ok(())
    }

    /// A submitted file name, sanitised: the last path component, without control
    /// characters, trimmed; `fallback` when nothing is left. Refused beyond
    /// `max_file_name_bytes` as sent (so that the bound is the same whatever the name
    /// holds: the OpenAPI document can say it).
    pub fn file_name(&self, raw: &str, fallback: &str) -> Result<String, LimitExceeded> {
        if raw.len() > self.max_file_name_bytes {
            return Err(self.name_too_long(raw.len()));
        }
        let name = sanitise_file_name(raw);
        Ok(if name.is_empty() {
            fallback.to_owned()
        } else {
            name
        })
    }

    fn name_too_long(&self, len: usize) -> LimitExceeded {
        LimitExceeded::new(
            "max_file_name_bytes",
            count(self.max_file_name_bytes),
            count(len),
            "bytes of a file name",
        )
    }
}

/// Bytes in MiB, one decimal.
fn mib(bytes: u64) -> String {
    format!("{:.1}", bytes as f64 / f64::from(1u32 << 20))
}

/// Lines whose first word is `stakeholder`: where a block may start.
fn block_starts(text: &str) -> usize {
    text.lines()
        .filter(|l| {
            let l = l.trim_start();
            l.strip_prefix("stakeholder")
                .is_some_and(|rest| rest.starts_with(|c: char| c.is_whitespace() || c == '{'))
                || l == "stakeholder"
        })
        .count()
}

/// The last component of a path (`/` or `\` separated), without control or formatting
/// characters, and trimmed of spaces and dots (no `..`, no hidden-file tricks in listings).
pub fn sanitise_file_name(raw: &str) -> String {
    let last = raw.rsplit(['/', '\\']).next().unwrap_or("");
    let clean: String = last
        .chars()
        .filter(|c| !c.is_control() && !is_invisible_format(*c))
        .collect();
    clean
        .trim_matches(|c: char| c.is_whitespace() || c == '.')
        .to_owned()
}

/// Bidirectional overrides and zero-width characters, which make a name display as another.
fn is_invisible_format(c: char) -> bool {
    matches!(c, '\u{200B}'..='\u{200F}' | '\u{202A}'..='\u{202E}' | '\u{2066}'..='\u{2069}' | '\u{FEFF}')
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_names_are_sanitised_and_bounded() {
        let limits = Limits::default();
        assert_eq!(
            limits.file_name("../../etc/passwd", "x").as_deref(),
            Ok("passwd")
        );
        assert_eq!(
            limits.file_name("C:\\a\\b.reasons", "x").as_deref(),
            Ok("b.reasons")
        );
        assert_eq!(
            limits.file_name("a\u{202E}b\nc.reasons", "x").as_deref(),
            Ok("abc.reasons")
        );
        assert_eq!(
            limits.file_name(" .. ", "fallback").as_deref(),
            Ok("fallback")
        );
        let long = "a".repeat(256);
        let err = limits.file_name(&long, "x").expect_err("too long");
        assert_eq!(
            (err.name, err.value, err.actual),
            ("max_file_name_bytes", 255, 256)
        );
        assert_eq!(err.flag(), "--max-file-name-bytes");
        let huge = "a".repeat(7 << 20);
        assert!(limits.file_name(&huge, "x").is_err());
    }

    #[test]
    fn stakeholder_blocks_are_counted_before_compiling() {
        let limits = Limits {
            max_stakeholders: 2,
            ..Limits::default()
        };
        let one = Source::new("a", "stakeholder a \"A\" {\n}\n");
        assert!(limits.check_sources(&[one.clone(), one.clone()]).is_ok());
        let err = limits
            .check_sources(&[one.clone(), one.clone(), one])
            .expect_err("three files");
        assert_eq!(
            (err.name, err.value, err.actual),
            ("max_stakeholders", 2, 3)
        );
        let many = Source::new("m", "stakeholder x {}\n".repeat(65));
        assert!(limits.check_sources(&[many]).is_err());
        assert!(Limits::default().validate().is_ok());
    }

    #[test]
    fn overrides_are_bounded_in_number_and_length() {
        let limits = Limits {
            max_overrides: 2,
            max_override_bytes: 16,
            ..Limits::default()
        };
        assert!(limits.check_overrides(["a=1", "b=2"].into_iter()).is_ok());
        let err = limits
            .check_overrides(["a=1", "b=2", "c=3"].into_iter())
            .expect_err("three");
        assert_eq!((err.name, err.value, err.actual), ("max_overrides", 2, 3));
        let long = format!("time.limit_s={}", "1".repeat(4));
        assert_eq!(long.len(), 17);
        let err = limits
            .check_overrides(["a=1", long.as_str()].into_iter())
            .expect_err("too long");
        assert_eq!(
            (err.name, err.value, err.actual, err.what.as_str()),
            ("max_override_bytes", 16, 17, "bytes of override 1")
        );
    }
}
