//! Validation of settings structs: every component has one settings struct with documented
//! defaults and units, validated in one place (its `validate` method), which reports *all*
//! problems as [`SettingError`]s naming the offending key.

use std::fmt;

/// One invalid setting: the dotted key (`mpc.horizon_steps`), what is wrong and what is allowed.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SettingError {
    pub key: String,
    pub message: String,
    /// The allowed range or values, in words (`"1 ..= 200"`), when there is one.
    pub allowed: Option<String>,
}

impl SettingError {
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            message: message.into(),
            allowed: None,
        }
    }

    pub fn with_allowed(mut self, allowed: impl Into<String>) -> Self {
        self.allowed = Some(allowed.into());
        self
    }

    /// The same error with `prefix.` in front of its key (for nesting component settings).
    pub fn prefixed(mut self, prefix: &str) -> Self {
        if !prefix.is_empty() {
            self.key = format!("{prefix}.{}", self.key);
        }
        self
    }
}

impl fmt::Display for SettingError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "`{}`: {}", self.key, self.message)?;
        if let Some(allowed) = &self.allowed {
            write!(f, " (allowed: {allowed})")?;
        }
        Ok(())
    }
}

/// Collects setting errors; the `check_*` helpers push an error when a value is out of range.
#[derive(Debug, Default)]
pub struct Validator {
    pub errors: Vec<SettingError>,
}

impl Validator {
    pub fn new() -> Self {
        Self::default()
    }

    /// `value` must be finite and within `[min, max]`.
    pub fn check_range(&mut self, key: &str, value: f64, min: f64, max: f64) {
        if !value.is_finite() || value < min || value > max {
            self.errors.push(
                SettingError::new(key, format!("{value} is out of range"))
                    .with_allowed(format!("{min} ..= {max}")),
            );
        }
    }

    /// `value` must be within `[min, max]`, or `+inf` (no limit).
    pub fn check_range_or_inf(&mut self, key: &str, value: f64, min: f64, max: f64) {
        if value != f64::INFINITY {
            self.check_range(key, value, min, max);
        }
    }

    /// `value` must be finite and strictly positive.
    pub fn check_positive(&mut self, key: &str, value: f64) {
        if !value.is_finite() || value <= 0.0 {
            self.errors.push(
                SettingError::new(key, format!("{value} must be positive"))
                    .with_allowed("a finite number > 0"),
            );
        }
    }

    /// `value` must be finite and >= 0.
    pub fn check_non_negative(&mut self, key: &str, value: f64) {
        if !value.is_finite() || value < 0.0 {
            self.errors.push(
                SettingError::new(key, format!("{value} must not be negative"))
                    .with_allowed("a finite number >= 0"),
            );
        }
    }

    pub fn check_count(&mut self, key: &str, value: usize, min: usize, max: usize) {
        if value < min || value > max {
            self.errors.push(
                SettingError::new(key, format!("{value} is out of range"))
                    .with_allowed(format!("{min} ..= {max}")),
            );
        }
    }

    pub fn push(&mut self, error: SettingError) {
        self.errors.push(error);
    }

    /// Adds another component's errors under `prefix`.
    pub fn extend_prefixed(&mut self, prefix: &str, errors: Vec<SettingError>) {
        self.errors
            .extend(errors.into_iter().map(|e| e.prefixed(prefix)));
    }

    pub fn finish(self) -> Result<(), Vec<SettingError>> {
        if self.errors.is_empty() {
            Ok(())
        } else {
            Err(self.errors)
        }
    }
}

/// Serde for a number that may be `+inf` (a forbidding weight, a limit that is off): JSON has
/// no infinity, so `inf` is also accepted (and written) as the string `"inf"`; TOML's native
/// `inf` float works as well. Use with `#[serde(with = "number_or_inf")]`.
pub mod number_or_inf {
    use serde::{Deserializer, Serializer, de};
    use std::fmt;

    pub fn serialize<S: Serializer>(value: &f64, serializer: S) -> Result<S::Ok, S::Error> {
        if *value == f64::INFINITY {
            serializer.serialize_str("inf")
        } else {
            serializer.serialize_f64(*value)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
        deserializer.deserialize_any(WeightVisitor)
    }

    struct WeightVisitor;

    impl de::Visitor<'_> for WeightVisitor {
        type Value = f64;

        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            f.write_str("a number >= 0 or \"inf\"")
        }

        fn visit_f64<E: de::Error>(self, v: f64) -> Result<f64, E> {
            Ok(v)
        }

        fn visit_i64<E: de::Error>(self, v: i64) -> Result<f64, E> {
            Ok(v as f64)
        }

        fn visit_u64<E: de::Error>(self, v: u64) -> Result<f64, E> {
            Ok(v as f64)
        }

        fn visit_str<E: de::Error>(self, v: &str) -> Result<f64, E> {
            match v.trim().to_ascii_lowercase().as_str() {
                "inf" | "+inf" | "infinity" | "+infinity" => Ok(f64::INFINITY),
                _ => Err(E::invalid_value(de::Unexpected::Str(v), &self)),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn collects_every_error_with_prefixed_keys() {
        let mut v = Validator::new();
        v.check_range("horizon_s", 12.0, 0.0, 10.0);
        v.check_positive("dt_s", 0.0);
        v.check_positive("speed_mps", f64::NAN);
        let errors = v.finish().expect_err("three invalid settings");
        assert_eq!(errors.len(), 3);
        let nested: Vec<_> = errors.into_iter().map(|e| e.prefixed("mpc")).collect();
        assert_eq!(nested[0].key, "mpc.horizon_s");
        assert_eq!(
            nested[0].to_string(),
            "`mpc.horizon_s`: 12 is out of range (allowed: 0 ..= 10)"
        );
    }

    #[test]
    fn a_range_or_inf_takes_infinity_but_no_other_non_finite_number() {
        let mut v = Validator::new();
        v.check_range_or_inf("a", f64::INFINITY, 0.1, 100.0);
        v.check_range_or_inf("b", 3.0, 0.1, 100.0);
        assert!(v.finish().is_ok());
        let mut v = Validator::new();
        v.check_range_or_inf("c", f64::NAN, 0.1, 100.0);
        v.check_range_or_inf("d", f64::NEG_INFINITY, 0.1, 100.0);
        v.check_range_or_inf("e", 0.0, 0.1, 100.0);
        let keys: Vec<_> = v
            .finish()
            .expect_err("three")
            .into_iter()
            .map(|e| e.key)
            .collect();
        assert_eq!(keys, ["c", "d", "e"]);
    }
}
