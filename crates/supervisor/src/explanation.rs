//! What the supervisor records of its reasons: each stakeholder's evaluation at a step
//! ([`StakeholderScore`]) and, when it replans, the [`Explanation`]: who, which reason, the
//! values that drove it and the sentence. The closed loop embeds these in its step and replan
//! records; their serde form is part of the store's encoding.

use serde::{Deserialize, Serialize};

/// Values keyed by name, in a meaningful order (declaration order), serialised as a JSON
/// object whose keys keep that order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NamedValues(pub Vec<(String, f64)>);

impl NamedValues {
    pub fn get(&self, name: &str) -> Option<f64> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }

    pub fn iter(&self) -> impl Iterator<Item = (&str, f64)> {
        self.0.iter().map(|(n, v)| (n.as_str(), *v))
    }
}

impl Serialize for NamedValues {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            map.serialize_entry(k, v)?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for NamedValues {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = NamedValues;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("an object of numbers (or null)")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut map: A,
            ) -> Result<Self::Value, A::Error> {
                // JSON has no NaN or infinity: serde_json writes them as `null`, read back as
                // NaN (and written as `null` again).
                let mut out = Vec::new();
                while let Some((k, v)) = map.next_entry::<String, Option<f64>>()? {
                    out.push((k, v.unwrap_or(f64::NAN)));
                }
                Ok(NamedValues(out))
            }
        }
        deserializer.deserialize_map(Visitor)
    }
}

/// One stakeholder's evaluation at one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StakeholderScore {
    pub name: String,
    /// The score in [0, 1] (clamped).
    pub score: f64,
    pub threshold: f64,
    /// Every reason term's value, in declaration order.
    pub terms: NamedValues,
    /// Every accumulator's value, s.
    pub accumulators: NamedValues,
}

/// A value a reason term read when it fired, with its unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputValue {
    pub name: String,
    pub value: f64,
    pub unit: String,
}

/// Another stakeholder below its threshold at the moment of a replan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BelowThreshold {
    pub stakeholder: String,
    pub score: f64,
    pub threshold: f64,
}

/// Why the supervisor found the behaviour misaligned at one step: the stakeholder and the
/// reason term responsible, the values that drove it, and one plain-language sentence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Explanation {
    pub stakeholder: String,
    pub stakeholder_title: String,
    pub term: String,
    pub term_title: String,
    pub score: f64,
    pub threshold: f64,
    pub term_value: f64,
    /// The signals, accumulators, lets and parameters the responsible term read.
    pub inputs: Vec<InputValue>,
    /// Since when this stakeholder's score had been falling, s (None: it dropped at once).
    pub falling_since_s: Option<f64>,
    /// The other stakeholders below their thresholds at that moment.
    pub also_below: Vec<BelowThreshold>,
    /// Every stakeholder's score at that moment.
    pub scores: NamedValues,
    /// One plain-language sentence.
    pub sentence: String,
}
