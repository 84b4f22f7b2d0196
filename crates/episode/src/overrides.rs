//! `KEY=VALUE` settings given outside the files (`reasonable run --set`, a sweep's design,
//! `overrides` of `POST /v1/runs`): a scenario key (`time.limit_s=30`,
//! `agents.c1.speed_kmh=12`, `planner.weights.traffic_rule=inf`) or a stakeholder's `param`
//! or `threshold` (`driver.t_th=8s`, `cyclist.threshold=0.6`).
//!
//! Checked like the files, every problem at once, each located in the override's own text:
//! an unknown key (with the nearest known one), a value of the wrong type or unit, a value
//! out of range. A scenario key's unit is in its name (`_m`, `_s`, `_kmh`, `_deg`, ...): a
//! bare number is in that unit, a number with a unit is converted from any unit of the same
//! dimension (`agents.c1.speed_kmh=3 m/s`) and refused in another (`time.limit_s=30 m`).

use std::ops::Range;

use reasonable_base::text::{Diagnostic, Severity, did_you_mean};
use reasonable_dsl::{OverridePart, ParamOverride, Program};
use toml::{Table, Value};

use crate::scenario::{CODE_RANGE, CODE_SCHEMA, Scenario};

/// A value of the wrong type or unit.
pub const CODE_VALUE: &str = "S0004";

/// The scenario file's top-level sections; any other first part names a stakeholder.
pub const SCENARIO_SECTIONS: &[&str] = &[
    "scenario",
    "time",
    "road",
    "ego",
    "agents",
    "vru",
    "goal",
    "planner",
    "speed_profile",
    "following",
    "mpc",
    "supervision",
    "noise",
];

/// One `KEY=VALUE`, with the source it is located in.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    pub key: String,
    pub value: String,
    /// The name diagnostics show (`--set`, `sweep.toml point 3`).
    pub origin: String,
    /// The text diagnostics point into: `KEY=VALUE`.
    pub text: String,
}

impl Override {
    /// `KEY=VALUE` (spaces around `=` allowed).
    pub fn parse(origin: &str, text: &str) -> Result<Override, Box<Diagnostic>> {
        let Some((key, value)) = text.split_once('=') else {
            let mut d = Diagnostic::at(
                Severity::Error,
                CODE_SCHEMA,
                origin,
                text,
                0..text.len(),
                format!("`{text}` is not KEY=VALUE"),
            );
            d.hint = Some("e.g. `driver.t_th=8s` or `agents.c1.speed_kmh=12`".to_owned());
            return Err(Box::new(d));
        };
        Ok(Override {
            key: key.trim().to_owned(),
            value: value.trim().to_owned(),
            origin: origin.to_owned(),
            text: text.to_owned(),
        })
    }

    /// `key=value`, shown as `origin`.
    pub fn new(origin: &str, key: &str, value: &str) -> Override {
        Override {
            key: key.to_owned(),
            value: value.to_owned(),
            origin: origin.to_owned(),
            text: format!("{key}={value}"),
        }
    }

    /// Whether the key is a scenario key (else a stakeholder's).
    pub fn is_scenario_key(&self) -> bool {
        let first = self.key.split(['.', '[']).next().unwrap_or_default();
        SCENARIO_SECTIONS.contains(&first)
    }

    fn span(&self, part: OverridePart) -> Range<usize> {
        let eq = self.text.find('=').unwrap_or(self.text.len());
        let (key, value) = self.text.split_at(eq);
        match part {
            OverridePart::Key => {
                let start = key.len() - key.trim_start().len();
                start..key.trim_end().len()
            }
            OverridePart::Value => {
                let rest = value.get(1..).unwrap_or_default();
                let start = eq + 1 + (rest.len() - rest.trim_start().len());
                start..(eq + 1 + rest.trim_end().len()).max(start)
            }
        }
    }

    /// A diagnostic about the key or the value.
    pub fn diagnostic(
        &self,
        code: &str,
        part: OverridePart,
        message: impl Into<String>,
        hint: Option<String>,
    ) -> Diagnostic {
        let mut d = Diagnostic::at(
            Severity::Error,
            code,
            &self.origin,
            &self.text,
            self.span(part),
            message,
        );
        d.hint = hint;
        d
    }
}

/// The stakeholder overrides applied to `program`, or a diagnostic for each problem.
pub fn apply_to_program(
    program: &Program,
    overrides: &[Override],
) -> Result<Program, Vec<Diagnostic>> {
    let mut errors = Vec::new();
    let mut params = Vec::new();
    let mut origin = Vec::new();
    for o in overrides.iter().filter(|o| !o.is_scenario_key()) {
        match o.key.split_once('.') {
            Some((stakeholder, name)) if !name.contains('.') => {
                params.push(ParamOverride {
                    stakeholder: stakeholder.to_owned(),
                    name: name.to_owned(),
                    value: o.value.clone(),
                });
                origin.push(o);
            }
            _ => errors.push(o.diagnostic(
                CODE_SCHEMA,
                OverridePart::Key,
                format!(
                    "`{}` is neither a scenario key nor STAKEHOLDER.PARAM",
                    o.key
                ),
                Some(format!(
                    "a scenario key starts with one of {}; a stakeholder's with its name \
                     (`driver.t_th`, `cyclist.threshold`)",
                    SCENARIO_SECTIONS.join(", ")
                )),
            )),
        }
    }
    let program = match program.with_overrides(&params) {
        Ok(p) => Some(p),
        Err(list) => {
            errors.extend(list.into_iter().map(|e| {
                let code = match e.part {
                    OverridePart::Key => CODE_SCHEMA,
                    OverridePart::Value => CODE_VALUE,
                };
                origin[e.index].diagnostic(code, e.part, e.message, e.hint)
            }));
            None
        }
    };
    match program {
        Some(p) if errors.is_empty() => Ok(p),
        _ => Err(errors),
    }
}

impl Scenario {
    /// Parses a scenario file with the scenario overrides applied (stakeholder ones are
    /// ignored here: [`apply_to_program`]). File errors are located in the file, override
    /// errors in the override.
    pub fn parse_with_overrides(
        file: &str,
        text: &str,
        overrides: &[Override],
    ) -> Result<Scenario, Vec<Diagnostic>> {
        let overrides: Vec<&Override> = overrides.iter().filter(|o| o.is_scenario_key()).collect();
        if overrides.is_empty() {
            return Scenario::parse(file, text);
        }
        // The file's own errors first, as without overrides.
        let base = Scenario::parse(file, text)?;
        let mut table: Table = match text.parse() {
            Ok(t) => t,
            Err(_) => return Scenario::parse(file, text),
        };
        let mut known = Table::try_from(&base).unwrap_or_default();
        // `[noise]` is optional: its keys are known (and an override of one turns it on).
        if !known.contains_key("noise")
            && let Ok(noise) = Table::try_from(crate::noise::NoiseSettings::default())
        {
            known.insert("noise".to_owned(), Value::Table(noise));
        }
        let mut errors = Vec::new();
        // The dotted key of each override as validation names it (`agents[0].speed_kmh`).
        let mut applied: Vec<(String, &Override)> = Vec::new();
        for &o in &overrides {
            match set(&mut table, &known, &base, o) {
                Ok(key) => applied.push((key, o)),
                Err(d) => errors.push(*d),
            }
        }
        // The valid ones are checked for range even when others are wrong: every problem
        // at once.
        let scenario: Scenario = match Value::Table(table).try_into() {
            Ok(s) => s,
            Err(e) => {
                // A type the key check let through (e.g. an array of the wrong items).
                let o = applied.last().map(|(_, o)| *o).unwrap_or(overrides[0]);
                errors.push(o.diagnostic(
                    CODE_VALUE,
                    OverridePart::Value,
                    e.to_string().trim().to_owned(),
                    None,
                ));
                return Err(errors);
            }
        };
        match scenario.validate() {
            Ok(()) if errors.is_empty() => Ok(scenario),
            Ok(()) => Err(errors),
            Err(list) => Err(errors
                .into_iter()
                .chain(list.into_iter().map(|e| {
                    let hint = e.allowed.as_ref().map(|a| format!("allowed: {a}"));
                    let message = format!("`{}`: {}", e.key, e.message);
                    match applied.iter().find(|(k, _)| *k == e.key) {
                        Some((_, o)) => {
                            o.diagnostic(CODE_RANGE, OverridePart::Value, message, hint)
                        }
                        // Another key made invalid by an override (e.g. two agents' ids).
                        None => applied.first().map_or(overrides[0], |a| a.1).diagnostic(
                            CODE_RANGE,
                            OverridePart::Key,
                            message,
                            hint,
                        ),
                    }
                }))
                .collect()),
        }
    }
}

/// Sets one override in the file's table; returns its dotted key as validation names it.
fn set(
    table: &mut Table,
    known: &Table,
    base: &Scenario,
    o: &Override,
) -> Result<String, Box<Diagnostic>> {
    let key_error = |message: String, hint: Option<String>| {
        Box::new(o.diagnostic(CODE_SCHEMA, OverridePart::Key, message, hint))
    };
    let mut parts: Vec<String> = o.key.split('.').map(str::to_owned).collect();
    if parts.iter().any(String::is_empty) {
        return Err(key_error(format!("`{}` has an empty part", o.key), None));
    }
    // `agents.c1.x` and `agents[0].x`: the agent by id or index, materialised in the table
    // when the file relies on the default cyclist.
    let (mut node, mut known_node, mut dotted): (&mut Table, Table, String);
    if parts[0] == "agents" || parts[0].starts_with("agents[") {
        let agents = base.agent_settings();
        if base.vru.is_some() {
            return Err(key_error(
                "this scenario gives its VRU as `[vru]`".to_owned(),
                Some(format!("use `vru.{}`", parts[1..].join("."))),
            ));
        }
        let index = if let Some(rest) = parts[0].strip_prefix("agents[") {
            let i = rest.trim_end_matches(']').parse::<usize>().ok();
            parts.remove(0);
            i.filter(|&i| i < agents.len())
        } else {
            parts.remove(0);
            if parts.len() < 2 {
                return Err(key_error(
                    "`agents.ID.KEY` names an agent and one of its keys".to_owned(),
                    Some("e.g. `agents.c1.speed_kmh`".to_owned()),
                ));
            }
            let id = parts.remove(0);
            agents.iter().position(|a| a.id == id)
        };
        let ids: Vec<&str> = agents.iter().map(|a| a.id.as_str()).collect();
        let Some(index) = index else {
            return Err(key_error(
                format!("no such agent in `{}`", o.key),
                Some(format!(
                    "the agents: {} (or agents[0], ...)",
                    ids.join(", ")
                )),
            ));
        };
        if !table.contains_key("agents") {
            let list: Vec<Value> = agents
                .iter()
                .map(|a| Value::Table(Table::try_from(a).unwrap_or_default()))
                .collect();
            table.insert("agents".to_owned(), Value::Array(list));
        }
        let Some(Value::Array(list)) = table.get_mut("agents") else {
            return Err(key_error(
                "`agents` is not an array of tables".to_owned(),
                None,
            ));
        };
        let Some(Value::Table(agent)) = list.get_mut(index) else {
            return Err(key_error(
                "`agents` is not an array of tables".to_owned(),
                None,
            ));
        };
        let mut k = Table::try_from(&agents[index]).unwrap_or_default();
        // Keys without a default (the agent's size: from its kind) are known all the same.
        for optional in ["width_m", "length_m"] {
            k.entry(optional).or_insert(Value::Float(f64::NAN));
        }
        node = agent;
        known_node = k;
        dotted = format!("agents[{index}]");
    } else {
        node = table;
        known_node = known.clone();
        dotted = String::new();
    }
    let (leaf, path) = parts
        .split_last()
        .map(|(l, p)| (l.clone(), p.to_vec()))
        .unwrap_or_default();
    for part in path {
        let Some(Value::Table(k)) = known_node.get(&part).cloned() else {
            return Err(unknown(o, &dotted, &part, &known_node));
        };
        known_node = k;
        dotted = join(&dotted, &part);
        let entry = node
            .entry(part.clone())
            .or_insert_with(|| Value::Table(Table::new()));
        let Value::Table(t) = entry else {
            return Err(key_error(format!("`{dotted}` is not a table"), None));
        };
        node = t;
    }
    let Some(default) = known_node.get(&leaf) else {
        return Err(unknown(o, &dotted, &leaf, &known_node));
    };
    if matches!(default, Value::Table(_)) {
        return Err(key_error(
            format!(
                "`{}` is a section; give one of its keys",
                join(&dotted, &leaf)
            ),
            Some(format!(
                "its keys: {}",
                keys(default.as_table().unwrap_or(&Table::new())).join(", ")
            )),
        ));
    }
    let value = parse_value(o, &leaf, default)?;
    node.insert(leaf.clone(), value);
    Ok(join(&dotted, &leaf))
}

fn join(a: &str, b: &str) -> String {
    if a.is_empty() {
        b.to_owned()
    } else {
        format!("{a}.{b}")
    }
}

fn keys(t: &Table) -> Vec<&str> {
    t.keys().map(String::as_str).collect()
}

fn unknown(o: &Override, dotted: &str, part: &str, known: &Table) -> Box<Diagnostic> {
    let names = keys(known);
    let hint = match did_you_mean(part, names.iter().copied()) {
        Some(m) => m,
        None => format!("the keys here: {}", names.join(", ")),
    };
    let whole = join(dotted, part);
    Box::new(o.diagnostic(
        CODE_SCHEMA,
        OverridePart::Key,
        format!("unknown scenario key `{whole}`"),
        Some(hint),
    ))
}

/// The value, of the type of the key's default; a number in the key's unit.
fn parse_value(o: &Override, leaf: &str, default: &Value) -> Result<Value, Box<Diagnostic>> {
    let bad = |message: String, hint: Option<String>| {
        Box::new(o.diagnostic(CODE_VALUE, OverridePart::Value, message, hint))
    };
    let text = o.value.trim();
    let literal: Option<Value> = format!("v = {text}")
        .parse::<Table>()
        .ok()
        .and_then(|mut t| t.remove("v"));
    match default {
        Value::Float(_) | Value::Integer(_) => {
            let want_int = matches!(default, Value::Integer(_));
            let number = match &literal {
                Some(Value::Float(f)) => *f,
                Some(Value::Integer(i)) => *i as f64,
                _ => with_unit(text, leaf).map_err(|m| bad(m, Some(unit_hint(leaf))))?,
            };
            if want_int {
                if number.fract() != 0.0 || !number.is_finite() {
                    return Err(bad(format!("`{text}` is not a whole number"), None));
                }
                Ok(Value::Integer(number as i64))
            } else {
                Ok(Value::Float(number))
            }
        }
        Value::Boolean(_) => match literal {
            Some(Value::Boolean(b)) => Ok(Value::Boolean(b)),
            _ => Err(bad(format!("`{text}` is not `true` or `false`"), None)),
        },
        Value::String(_) => Ok(match literal {
            Some(Value::String(s)) => Value::String(s),
            _ => Value::String(text.to_owned()),
        }),
        Value::Array(_) => match literal {
            Some(Value::Array(a)) => Ok(Value::Array(a)),
            _ => Err(bad(
                format!("`{text}` is not an array"),
                Some("e.g. `[0.68, 2.18]`".to_owned()),
            )),
        },
        _ => Err(bad(format!("`{leaf}` cannot be set with --set"), None)),
    }
}

/// The unit a scenario key is in, from its name: (suffix, dimension, SI per unit).
const KEY_UNITS: &[(&str, &str, f64)] = &[
    ("_deg_per_s", "angular speed", std::f64::consts::PI / 180.0),
    ("_mps2", "acceleration", 1.0),
    ("_kmh", "speed", 1.0 / 3.6),
    ("_mps", "speed", 1.0),
    ("_per_s", "rate", 1.0),
    ("_deg", "angle", std::f64::consts::PI / 180.0),
    ("_rad", "angle", 1.0),
    ("_m", "length", 1.0),
    ("_s", "time", 1.0),
];

/// Units a value may be written in: (word, dimension, SI per unit).
const VALUE_UNITS: &[(&str, &str, f64)] = &[
    ("m", "length", 1.0),
    ("cm", "length", 0.01),
    ("km", "length", 1000.0),
    ("s", "time", 1.0),
    ("ms", "time", 0.001),
    ("min", "time", 60.0),
    ("km/h", "speed", 1.0 / 3.6),
    ("m/s", "speed", 1.0),
    ("mph", "speed", 0.44704),
    ("m/s^2", "acceleration", 1.0),
    ("m/s²", "acceleration", 1.0),
    ("deg", "angle", std::f64::consts::PI / 180.0),
    ("rad", "angle", 1.0),
    ("deg/s", "angular speed", std::f64::consts::PI / 180.0),
    ("rad/s", "angular speed", 1.0),
    ("/s", "rate", 1.0),
];

fn key_unit(leaf: &str) -> Option<(&'static str, &'static str, f64)> {
    KEY_UNITS
        .iter()
        .find(|(suffix, _, _)| leaf.ends_with(suffix))
        .copied()
}

fn unit_hint(leaf: &str) -> String {
    match key_unit(leaf) {
        Some((suffix, dimension, _)) => {
            let words: Vec<&str> = VALUE_UNITS
                .iter()
                .filter(|(_, d, _)| *d == dimension)
                .map(|(w, _, _)| *w)
                .collect();
            format!(
                "`{leaf}` is a {dimension} (`{suffix}`): a number, or a number with one of {}",
                words.join(", ")
            )
        }
        None => format!("`{leaf}` is a plain number"),
    }
}

/// `12 km/h` for a `_kmh` key: 12; `3 m/s`: 10.8; `30 m` for a `_s` key: an error.
fn with_unit(text: &str, leaf: &str) -> Result<f64, String> {
    let split = text
        .find(|c: char| c.is_alphabetic() || c == '/')
        .filter(|&i| {
            // An exponent (`1e-3`) is part of the number.
            !(text[i..].starts_with(['e', 'E'])
                && text[i + 1..].starts_with(|c: char| c.is_ascii_digit() || c == '-' || c == '+'))
        })
        .unwrap_or(text.len());
    let (number, unit) = text.split_at(split);
    let number: f64 = number
        .trim()
        .parse()
        .map_err(|_| format!("`{text}` is not a number"))?;
    let unit = unit.trim();
    let Some((_, want, key_scale)) = key_unit(leaf) else {
        return Err(format!("`{leaf}` takes a plain number, not `{unit}`"));
    };
    let Some((_, dimension, scale)) = VALUE_UNITS.iter().find(|(w, _, _)| *w == unit) else {
        return Err(format!("unknown unit `{unit}`"));
    };
    if *dimension != want {
        return Err(format!(
            "`{unit}` is a {dimension} unit; `{leaf}` is a {want}"
        ));
    }
    Ok(number * scale / key_scale)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn o(text: &str) -> Override {
        Override::parse("--set", text).expect("KEY=VALUE")
    }

    #[test]
    fn scenario_keys_take_bare_numbers_and_units_of_their_dimension() {
        let s = Scenario::parse_with_overrides(
            "s.toml",
            "",
            &[
                o("time.limit_s=30"),
                o("agents.c1.speed_kmh = 3 m/s"),
                o("planner.weights.traffic_rule=inf"),
                o("supervision.policy.max_replans=2"),
                o("ego.heading_deg=1.5 rad"),
                o("driver.t_th=8s"),
            ],
        )
        .expect("valid");
        assert_eq!(s.time.limit_s, 30.0);
        let agents = s.agent_settings();
        assert!((agents[0].speed_kmh - 10.8).abs() < 1e-9);
        assert!(s.planner.weights.traffic_rule.is_infinite());
        assert_eq!(s.supervision.policy.max_replans, 2);
        assert!((s.ego.heading_deg - 1.5_f64.to_degrees()).abs() < 1e-9);
    }

    #[test]
    fn noise_keys_turn_noise_on_and_are_checked_like_the_file() {
        let s = Scenario::parse_with_overrides(
            "s.toml",
            "",
            &[o("noise.seed=7"), o("noise.perception.position_m=20 cm")],
        )
        .expect("valid");
        let noise = s.noise.expect("`[noise]` made by the overrides");
        assert_eq!(noise.seed, 7);
        assert!((noise.perception.position_m - 0.2).abs() < 1e-12);
        assert_eq!(noise.motion, crate::noise::MotionNoise::default());
        let errors = Scenario::parse_with_overrides(
            "s.toml",
            "",
            &[
                o("noise.motion.heading_jitter_deg=90"),
                o("noise.sed=1"),
                o("noise.seed=1.5"),
                o("noise.perception.speed_kmh=3 m"),
            ],
        )
        .expect_err("invalid");
        let found: Vec<(&str, usize, &str)> = errors
            .iter()
            .map(|d| (d.code.as_str(), d.column, d.message.as_str()))
            .collect();
        assert_eq!(
            found,
            [
                (CODE_SCHEMA, 1, "unknown scenario key `noise.sed`"),
                (CODE_VALUE, 12, "`1.5` is not a whole number"),
                (
                    CODE_VALUE,
                    28,
                    "`m` is a length unit; `speed_kmh` is a speed"
                ),
                (
                    CODE_RANGE,
                    33,
                    "`noise.motion.heading_jitter_deg`: 90 is out of range"
                ),
            ],
            "{errors:#?}"
        );
    }

    #[test]
    fn every_problem_is_located_in_its_override() {
        let list = [
            o("time.limit=30"),
            o("agents.c9.speed_kmh=3"),
            o("time.dt_s=2 m"),
            o("road.lanes_each_way=1.5"),
        ];
        let errors = Scenario::parse_with_overrides("s.toml", "", &list).expect_err("invalid");
        let found: Vec<(&str, &str, usize)> = errors
            .iter()
            .map(|d| (d.file.as_str(), d.code.as_str(), d.column))
            .collect();
        assert_eq!(
            found,
            [
                ("--set", CODE_SCHEMA, 1),
                ("--set", CODE_SCHEMA, 1),
                ("--set", CODE_VALUE, 11),
                ("--set", CODE_VALUE, 21),
            ],
            "{errors:#?}"
        );
        assert_eq!(errors[0].hint.as_deref(), Some("did you mean `limit_s`?"));
        // In range only after the other checks: a range error points at the value.
        let errors = Scenario::parse_with_overrides("s.toml", "", &[o("time.dt_s=5")])
            .expect_err("out of range");
        assert_eq!(
            (errors[0].code.as_str(), errors[0].column),
            (CODE_RANGE, 11)
        );
        assert!(
            errors[0].message.starts_with("`time.dt_s`"),
            "{}",
            errors[0].message
        );
    }
}
