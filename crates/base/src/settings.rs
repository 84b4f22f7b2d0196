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
}
