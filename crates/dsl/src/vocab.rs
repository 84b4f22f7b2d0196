//! The signal vocabulary (what the world tells the reasons each step) and signal frames.

use std::collections::HashMap;

use crate::units::Unit;

/// Index of a signal in its [`Vocabulary`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SignalId(pub u16);

impl SignalId {
    pub fn index(self) -> usize {
        usize::from(self.0)
    }
}

/// What a value is: a yes/no value or a number with a unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ValueType {
    Bool,
    Number(Unit),
}

impl ValueType {
    pub fn describe(self) -> String {
        match self {
            ValueType::Bool => "a yes/no value (bool)".to_string(),
            ValueType::Number(u) => u.describe(),
        }
    }
}

/// One signal: its name in files, its type and unit, the range it can take (for the checker's
/// interval analysis; bools are [0, 1]) and what it means.
#[derive(Debug, Clone, PartialEq)]
pub struct SignalSpec {
    pub name: String,
    pub ty: ValueType,
    pub min: f64,
    pub max: f64,
    pub description: String,
}

/// The signals a program may read. [`Vocabulary::standard`] is the one the simulator fills.
#[derive(Debug, Clone)]
pub struct Vocabulary {
    signals: Vec<SignalSpec>,
    by_name: HashMap<String, SignalId>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VocabularyError {
    #[error("signal `{0}` is declared twice")]
    Duplicate(String),
    #[error(
        "signal `{0}` is not a valid name (letters, digits and `_`, not starting with a digit)"
    )]
    BadName(String),
    #[error("signal `{name}` has an empty or inverted range [{min}, {max}]")]
    BadRange { name: String, min: f64, max: f64 },
    #[error("a vocabulary holds at most 65535 signals")]
    TooMany,
}

impl Vocabulary {
    /// A custom vocabulary (e.g. for another planner's state stream).
    pub fn new(signals: Vec<SignalSpec>) -> Result<Self, VocabularyError> {
        if signals.len() > usize::from(u16::MAX) {
            return Err(VocabularyError::TooMany);
        }
        let mut by_name = HashMap::new();
        for (i, s) in signals.iter().enumerate() {
            let valid = s
                .name
                .chars()
                .next()
                .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
                && s.name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_');
            if !valid {
                return Err(VocabularyError::BadName(s.name.clone()));
            }
            if s.min.is_nan() || s.max.is_nan() || s.min > s.max {
                return Err(VocabularyError::BadRange {
                    name: s.name.clone(),
                    min: s.min,
                    max: s.max,
                });
            }
            let id = SignalId(u16::try_from(i).map_err(|_| VocabularyError::TooMany)?);
            if by_name.insert(s.name.clone(), id).is_some() {
                return Err(VocabularyError::Duplicate(s.name.clone()));
            }
        }
        Ok(Vocabulary { signals, by_name })
    }

    /// The signals of the paper's scenario, filled by the simulator (documented in
    /// docs/dsl.md; the meanings follow docs/paper.md).
    pub fn standard() -> Self {
        let inf = f64::INFINITY;
        let pi = std::f64::consts::PI;
        let num = |name: &str, unit: Unit, min: f64, max: f64, d: &str| SignalSpec {
            name: name.to_string(),
            ty: ValueType::Number(unit),
            min,
            max,
            description: d.to_string(),
        };
        let flag = |name: &str, d: &str| SignalSpec {
            name: name.to_string(),
            ty: ValueType::Bool,
            min: 0.0,
            max: 1.0,
            description: d.to_string(),
        };
        let m = Unit::METRE;
        let signals = vec![
            num(
                "t",
                Unit::SECOND,
                0.0,
                inf,
                "simulated time since the run started",
            ),
            num(
                "ego_x",
                m,
                -inf,
                inf,
                "ego reference point (rear axle), world x (lateral)",
            ),
            num(
                "ego_y",
                m,
                -inf,
                inf,
                "ego reference point (rear axle), world y (along the road)",
            ),
            num(
                "ego_speed",
                Unit::METRE_PER_SECOND,
                -5.0,
                50.0,
                "ego speed (signed)",
            ),
            num(
                "ego_accel",
                Unit::METRE_PER_SECOND_SQUARED,
                -20.0,
                20.0,
                "ego acceleration applied this step",
            ),
            num(
                "ego_steer",
                Unit::RADIAN,
                -1.0,
                1.0,
                "ego steering angle applied this step",
            ),
            num(
                "ego_heading",
                Unit::RADIAN,
                -pi,
                pi,
                "ego heading, world frame",
            ),
            num(
                "lateral_offset",
                m,
                -10.0,
                10.0,
                "the paper's d_veh: signed lateral displacement of the ego's left edge from the \
                 centre line; positive on its own side, negative once the body crosses into the \
                 oncoming lane",
            ),
            flag(
                "in_oncoming_lane",
                "any part of the ego's body is in the oncoming lane",
            ),
            num(
                "vru_distance",
                m,
                0.0,
                inf,
                "Euclidean distance from the ego's rear axle to the VRU's rear wheel",
            ),
            num(
                "vru_gap",
                m,
                -inf,
                inf,
                "signed longitudinal gap along the road, VRU minus ego; positive while the VRU \
                 is ahead",
            ),
            num(
                "vru_lateral_distance",
                m,
                0.0,
                inf,
                "lateral distance between the two reference points",
            ),
            flag("behind_vru", "the ego is behind the VRU (vru_gap > 0)"),
            num("vru_speed", Unit::METRE_PER_SECOND, 0.0, 20.0, "VRU speed"),
            num(
                "goal_distance",
                m,
                0.0,
                inf,
                "ego reference point to the goal point",
            ),
        ];
        // The table above is fixed and valid; a failure would be a bug caught by the tests.
        Vocabulary::new(signals).unwrap_or_else(|_| Vocabulary {
            signals: Vec::new(),
            by_name: HashMap::new(),
        })
    }

    pub fn id(&self, name: &str) -> Option<SignalId> {
        self.by_name.get(name).copied()
    }

    pub fn spec(&self, id: SignalId) -> Option<&SignalSpec> {
        self.signals.get(id.index())
    }

    pub fn signals(&self) -> &[SignalSpec] {
        &self.signals
    }

    pub fn len(&self) -> usize {
        self.signals.len()
    }

    pub fn is_empty(&self) -> bool {
        self.signals.is_empty()
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.signals.iter().map(|s| s.name.as_str())
    }
}

/// One step's signal values, one `f64` per vocabulary signal (bools as 0/1). NaN means "not
/// provided"; see docs/dsl.md for how the reasons treat it.
#[derive(Debug, Clone, PartialEq)]
pub struct SignalFrame {
    values: Vec<f64>,
}

impl SignalFrame {
    /// A frame with every signal unset (NaN).
    pub fn new(vocabulary: &Vocabulary) -> Self {
        SignalFrame {
            values: vec![f64::NAN; vocabulary.len()],
        }
    }

    /// Sets a signal. An id outside this frame (from a larger vocabulary) is ignored.
    pub fn set(&mut self, id: SignalId, value: f64) {
        if let Some(v) = self.values.get_mut(id.index()) {
            *v = value;
        }
    }

    pub fn set_bool(&mut self, id: SignalId, value: bool) {
        self.set(id, if value { 1.0 } else { 0.0 });
    }

    /// The value, or NaN for an id outside this frame.
    pub fn get(&self, id: SignalId) -> f64 {
        self.values.get(id.index()).copied().unwrap_or(f64::NAN)
    }

    /// Sets a signal by name; an unknown name is an error that suggests the nearest one.
    pub fn set_by_name(
        &mut self,
        vocabulary: &Vocabulary,
        name: &str,
        value: f64,
    ) -> Result<(), String> {
        match vocabulary.id(name) {
            Some(id) => {
                self.set(id, value);
                Ok(())
            }
            None => {
                let hint = reasonable_base::text::did_you_mean(name, vocabulary.names())
                    .map(|h| format!("; {h}"))
                    .unwrap_or_default();
                Err(format!("unknown signal `{name}`{hint}"))
            }
        }
    }

    /// Every signal back to NaN.
    pub fn clear(&mut self) {
        self.values.fill(f64::NAN);
    }

    pub fn values(&self) -> &[f64] {
        &self.values
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standard_vocabulary_has_the_documented_signals() {
        let v = Vocabulary::standard();
        assert_eq!(v.len(), 15);
        for name in [
            "t",
            "ego_x",
            "ego_y",
            "ego_speed",
            "ego_accel",
            "ego_steer",
            "ego_heading",
            "lateral_offset",
            "in_oncoming_lane",
            "vru_distance",
            "vru_gap",
            "vru_lateral_distance",
            "behind_vru",
            "vru_speed",
            "goal_distance",
        ] {
            assert!(v.id(name).is_some(), "{name}");
        }
        let id = v.id("behind_vru").expect("present");
        assert_eq!(v.spec(id).map(|s| s.ty), Some(ValueType::Bool));
    }

    #[test]
    fn custom_vocabulary_rejects_duplicates_and_bad_ranges() {
        let s = |n: &str, min: f64, max: f64| SignalSpec {
            name: n.into(),
            ty: ValueType::Number(Unit::METRE),
            min,
            max,
            description: String::new(),
        };
        assert!(matches!(
            Vocabulary::new(vec![s("a", 0.0, 1.0), s("a", 0.0, 1.0)]),
            Err(VocabularyError::Duplicate(_))
        ));
        assert!(matches!(
            Vocabulary::new(vec![s("a", 2.0, 1.0)]),
            Err(VocabularyError::BadRange { .. })
        ));
        assert!(matches!(
            Vocabulary::new(vec![s("1a", 0.0, 1.0)]),
            Err(VocabularyError::BadName(_))
        ));
    }

    #[test]
    fn frames_default_to_nan_and_ignore_foreign_ids() {
        let v = Vocabulary::standard();
        let mut f = SignalFrame::new(&v);
        assert!(f.get(SignalId(0)).is_nan());
        f.set(SignalId(999), 1.0);
        assert!(f.get(SignalId(999)).is_nan());
        f.set_by_name(&v, "vru_distance", 3.0).expect("known");
        assert_eq!(f.get(v.id("vru_distance").expect("known")), 3.0);
        let e = f.set_by_name(&v, "vru_distanc", 3.0).expect_err("unknown");
        assert!(e.contains("did you mean `vru_distance`"));
    }
}
