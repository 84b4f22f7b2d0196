//! New values for stakeholders' `param`s and `threshold`s, given outside the files
//! (`reasonable run --set driver.t_th=8s`): checked like the files (the unit's dimension must
//! be the parameter's, a threshold lies in [0, 1]) and applied to the checked program, which
//! is then built again, so constant folding sees the new value.
//!
//! A parameter declared from other parameters (`param b = 2 * a`) keeps the value it had
//! from the file when only `a` is overridden.

use crate::eval::Program;
use crate::ir::Ty;
use crate::program::ProgramSource;
use crate::units::{Unit, parse_unit};
use reasonable_base::text::did_you_mean;

/// `stakeholder.name = value`: `name` is one of the stakeholder's `param`s or `threshold`;
/// `value` as a file writes it (`8 s`, `8s`, `30 km/h`, `0.6`, `true`).
#[derive(Debug, Clone, PartialEq)]
pub struct ParamOverride {
    pub stakeholder: String,
    pub name: String,
    pub value: String,
}

/// Which part of an override is wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OverridePart {
    /// `stakeholder.name`: no such stakeholder or parameter.
    Key,
    /// The value: not a number, the wrong unit, out of range.
    Value,
}

/// One problem with one override (`index` into the slice given).
#[derive(Debug, Clone, PartialEq)]
pub struct OverrideError {
    pub index: usize,
    pub part: OverridePart,
    pub message: String,
    pub hint: Option<String>,
}

impl Program {
    /// The program with these parameters and thresholds set, for the same agents; every
    /// problem at once otherwise.
    pub fn with_overrides(
        &self,
        overrides: &[ParamOverride],
    ) -> Result<Program, Vec<OverrideError>> {
        let mut stakeholders = self.source.stakeholders.clone();
        let mut errors = Vec::new();
        for (index, o) in overrides.iter().enumerate() {
            let err = |part, message: String, hint: Option<String>| OverrideError {
                index,
                part,
                message,
                hint,
            };
            let Some(st) = stakeholders.iter_mut().find(|s| s.name == o.stakeholder) else {
                let names: Vec<&str> = self
                    .source
                    .stakeholders
                    .iter()
                    .map(|s| s.name.as_str())
                    .collect();
                errors.push(err(
                    OverridePart::Key,
                    format!("no stakeholder `{}`", o.stakeholder),
                    Some(match did_you_mean(&o.stakeholder, names.iter().copied()) {
                        Some(m) => m,
                        None => format!("the stakeholders: {}", names.join(", ")),
                    }),
                ));
                continue;
            };
            if o.name == "threshold" {
                match parse_value(&o.value) {
                    Ok(Value::Number(v, u)) if u.is_dimensionless() && (0.0..=1.0).contains(&v) => {
                        st.threshold = v;
                    }
                    Ok(_) => errors.push(err(
                        OverridePart::Value,
                        format!("`{}`: a threshold is a number in [0, 1]", o.value),
                        Some("e.g. `0.6`".to_owned()),
                    )),
                    Err(m) => errors.push(err(OverridePart::Value, m, None)),
                }
                continue;
            }
            let Some(p) = st.params.iter_mut().find(|p| p.name == o.name) else {
                let mut names: Vec<&str> = vec!["threshold"];
                names.extend(st.params.iter().map(|p| p.name.as_str()));
                errors.push(err(
                    OverridePart::Key,
                    format!("stakeholder `{}` has no param `{}`", o.stakeholder, o.name),
                    Some(match did_you_mean(&o.name, names.iter().copied()) {
                        Some(m) => m,
                        None => format!("it has: {}", names.join(", ")),
                    }),
                ));
                continue;
            };
            match (parse_value(&o.value), p.ty) {
                (Err(m), _) => errors.push(err(OverridePart::Value, m, None)),
                (Ok(Value::Bool(b)), Ty::Bool) => p.value = f64::from(u8::from(b)),
                (Ok(Value::Number(v, _)), Ty::Zero) => p.value = v,
                (Ok(Value::Number(v, u)), Ty::Num(want)) if u == want => p.value = v,
                (Ok(_), ty) => {
                    let want = match ty {
                        Ty::Bool => "a yes/no value: `true` or `false`".to_owned(),
                        Ty::Num(u) => u.describe(),
                        Ty::Zero | Ty::Error => "a number".to_owned(),
                    };
                    let example = p
                        .display
                        .as_ref()
                        .map(|d| {
                            format!(
                                "{} {}",
                                crate::format_number(p.value / d.scale, None),
                                d.label
                            )
                        })
                        .unwrap_or_else(|| {
                            crate::format_quantity(
                                p.value,
                                match ty {
                                    Ty::Num(u) => u,
                                    _ => Unit::DIMENSIONLESS,
                                },
                            )
                        });
                    errors.push(err(
                        OverridePart::Value,
                        format!(
                            "`{}.{}` is {want}; `{}` is not",
                            o.stakeholder, o.name, o.value
                        ),
                        Some(format!("the file gives `{example}`")),
                    ));
                }
            }
        }
        if !errors.is_empty() {
            return Err(errors);
        }
        let s = &self.source;
        let declarations = crate::compile::build(
            &stakeholders,
            &s.source_names,
            &s.vocab,
            crate::compile::Instances::Declarations,
        )
        .info;
        let source = ProgramSource {
            stakeholders,
            source_names: s.source_names.clone(),
            vocab: s.vocab.clone(),
            declarations,
        };
        Ok(Program::from_source(source, &self.agents))
    }
}

enum Value {
    Bool(bool),
    /// In SI units, with the dimension of the unit written.
    Number(f64, Unit),
}

/// `8 s`, `8s`, `-0.5`, `30 km/h`, `1e-2 /m`, `true`.
fn parse_value(text: &str) -> Result<Value, String> {
    let t = text.trim();
    match t {
        "true" | "yes" => return Ok(Value::Bool(true)),
        "false" | "no" => return Ok(Value::Bool(false)),
        _ => {}
    }
    let end = number_end(t);
    let (number, unit) = t.split_at(end);
    let value: f64 = number
        .parse()
        .map_err(|_| format!("`{t}` is not a number with an optional unit (e.g. `8 s`)"))?;
    if !value.is_finite() {
        return Err(format!("`{t}` is not a finite number"));
    }
    let unit = unit.trim();
    if unit.is_empty() {
        return Ok(Value::Number(value, Unit::DIMENSIONLESS));
    }
    let parsed = parse_unit(unit).map_err(|e| format!("`{unit}`: {}", e.message))?;
    Ok(Value::Number(value * parsed.scale, parsed.unit))
}

/// The length of the leading number: sign, digits, fraction, exponent.
fn number_end(t: &str) -> usize {
    let b = t.as_bytes();
    let mut i = 0;
    if i < b.len() && (b[i] == b'-' || b[i] == b'+') {
        i += 1;
    }
    while i < b.len() && (b[i].is_ascii_digit() || b[i] == b'.') {
        i += 1;
    }
    if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
        let mut j = i + 1;
        if j < b.len() && (b[j] == b'-' || b[j] == b'+') {
            j += 1;
        }
        if j < b.len() && b[j].is_ascii_digit() {
            while j < b.len() && b[j].is_ascii_digit() {
                j += 1;
            }
            i = j;
        }
    }
    i
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Vocabulary, compile};
    use reasonable_base::text::Source;

    fn program() -> Program {
        let src = Source::new(
            "d.reasons",
            "stakeholder driver \"the driver\" {\n threshold 0.7\n param t_th = 10 s\n \
             param v = 30 km/h\n timer fast while ego_speed > v\n \
             reason e \"e\" = decay(fast, above: t_th, rate: 1 /s)\n score = product(e)\n}\n",
        );
        compile(&[src], &Vocabulary::standard())
            .program
            .expect("compiles")
    }

    fn set(stakeholder: &str, name: &str, value: &str) -> ParamOverride {
        ParamOverride {
            stakeholder: stakeholder.into(),
            name: name.into(),
            value: value.into(),
        }
    }

    #[test]
    fn values_in_any_unit_of_the_dimension_are_set_in_si() {
        let p = program()
            .with_overrides(&[
                set("driver", "t_th", "8s"),
                set("driver", "v", "5 m/s"),
                set("driver", "threshold", "0.6"),
            ])
            .expect("valid overrides");
        let info = &p.declarations()[0];
        assert_eq!(info.threshold, 0.6);
        assert_eq!((info.params[0].value, info.params[1].value), (8.0, 5.0));
        assert_eq!(info.params[1].display, "18 km/h");
        assert_eq!(p.stakeholders()[0].threshold, 0.6);
    }

    #[test]
    fn every_problem_is_reported_with_its_part() {
        let errors = program()
            .with_overrides(&[
                set("drivr", "t_th", "8 s"),
                set("driver", "t_thh", "8 s"),
                set("driver", "t_th", "8 m"),
                set("driver", "threshold", "1.5"),
                set("driver", "t_th", "eight"),
            ])
            .expect_err("all invalid");
        let found: Vec<(usize, OverridePart)> = errors.iter().map(|e| (e.index, e.part)).collect();
        use OverridePart::{Key, Value};
        assert_eq!(
            found,
            [(0, Key), (1, Key), (2, Value), (3, Value), (4, Value)]
        );
        assert_eq!(errors[0].hint.as_deref(), Some("did you mean `driver`?"));
        assert!(errors[2].message.contains("time"), "{}", errors[2].message);
        assert_eq!(errors[2].hint.as_deref(), Some("the file gives `10 s`"));
    }
}
