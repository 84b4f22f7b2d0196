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

/// What a signal is about: the ego (one value per step) or another road user (one value per
/// agent and step, read in a stakeholder bound to agents or inside an aggregate).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SignalScope {
    #[default]
    Ego,
    Agent,
}

/// One signal: its name in files, its type and unit, the range it can take (for the checker's
/// interval analysis; bools are [0, 1]), what it is about and what it means.
#[derive(Debug, Clone, PartialEq)]
pub struct SignalSpec {
    pub name: String,
    pub ty: ValueType,
    pub min: f64,
    pub max: f64,
    pub scope: SignalScope,
    pub description: String,
}

/// The signals a program may read, and the kinds of agents a stakeholder may be bound to or
/// aggregate over. [`Vocabulary::standard`] is the one the simulator fills.
#[derive(Debug, Clone)]
pub struct Vocabulary {
    signals: Vec<SignalSpec>,
    by_name: HashMap<String, SignalId>,
    /// Agent kinds (`cyclist`, ...).
    kinds: Vec<String>,
    /// Named groups of kinds (`vru`: cyclists and pedestrians).
    groups: Vec<(String, Vec<String>)>,
}

/// Which agents a binding (`for each cyclist`) or an aggregate (`any(cyclists: ...)`)
/// ranges over.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AgentSelector {
    /// Every agent.
    All,
    /// Agents of these kinds.
    Kinds(Vec<String>),
}

impl AgentSelector {
    pub fn matches(&self, kind: &str) -> bool {
        match self {
            AgentSelector::All => true,
            AgentSelector::Kinds(kinds) => kinds.iter().any(|k| k == kind),
        }
    }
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
        Ok(Vocabulary {
            signals,
            by_name,
            kinds: Vec::new(),
            groups: Vec::new(),
        })
    }

    /// With these agent kinds and groups of kinds (for bindings and aggregates).
    pub fn with_agent_kinds(mut self, kinds: &[&str], groups: &[(&str, &[&str])]) -> Self {
        self.kinds = kinds.iter().map(|k| (*k).to_owned()).collect();
        self.groups = groups
            .iter()
            .map(|(g, ks)| {
                (
                    (*g).to_owned(),
                    ks.iter().map(|k| (*k).to_owned()).collect(),
                )
            })
            .collect();
        self
    }

    /// The agents a word selects: a kind (`cyclist`), a group (`vru`), or `agent`, each also
    /// in the plural (`cyclists`, `vrus`, `agents`). `None` for any other word.
    pub fn selector(&self, word: &str) -> Option<AgentSelector> {
        let singular = word.strip_suffix('s').filter(|w| !w.is_empty());
        let is = |name: &str| word == name || singular == Some(name);
        if is("agent") {
            return Some(AgentSelector::All);
        }
        if let Some(k) = self.kinds.iter().find(|k| is(k)) {
            return Some(AgentSelector::Kinds(vec![k.clone()]));
        }
        self.groups
            .iter()
            .find(|(g, _)| is(g))
            .map(|(_, ks)| AgentSelector::Kinds(ks.clone()))
    }

    /// The agent kinds (`cyclist`, ...).
    pub fn kinds(&self) -> &[String] {
        &self.kinds
    }

    /// Every word [`Self::selector`] accepts, singular (for hints).
    pub fn selector_words(&self) -> impl Iterator<Item = &str> {
        std::iter::once("agent")
            .chain(self.kinds.iter().map(String::as_str))
            .chain(self.groups.iter().map(|(g, _)| g.as_str()))
    }

    /// The signals the simulator fills (documented in docs/dsl.md; the measurements are
    /// those of docs/outputs.md, the paper's choices in docs/paper.md): the ego's, and for
    /// every agent how it stands to the ego, between the bodies unless a name says otherwise.
    pub fn standard() -> Self {
        let inf = f64::INFINITY;
        let pi = std::f64::consts::PI;
        let (ego, agent) = (SignalScope::Ego, SignalScope::Agent);
        let num = |name: &str, unit: Unit, min: f64, max: f64, scope, d: &str| SignalSpec {
            name: name.to_string(),
            ty: ValueType::Number(unit),
            min,
            max,
            scope,
            description: d.to_string(),
        };
        let flag = |name: &str, scope, d: &str| SignalSpec {
            name: name.to_string(),
            ty: ValueType::Bool,
            min: 0.0,
            max: 1.0,
            scope,
            description: d.to_string(),
        };
        let m = Unit::METRE;
        let mps = Unit::METRE_PER_SECOND;
        let mps2 = Unit::METRE_PER_SECOND_SQUARED;
        let s = Unit::SECOND;
        let signals = vec![
            num(
                "t",
                s,
                0.0,
                inf,
                ego,
                "simulated time since the run started",
            ),
            num(
                "ego_x",
                m,
                -inf,
                inf,
                ego,
                "ego reference point (rear axle), world x (lateral)",
            ),
            num(
                "ego_y",
                m,
                -inf,
                inf,
                ego,
                "ego reference point, world y (along the road)",
            ),
            num("ego_speed", mps, -5.0, 50.0, ego, "ego speed (signed)"),
            num(
                "ego_accel",
                mps2,
                -20.0,
                20.0,
                ego,
                "ego acceleration applied this step",
            ),
            num(
                "ego_steer",
                Unit::RADIAN,
                -1.0,
                1.0,
                ego,
                "ego steering angle applied this step",
            ),
            num(
                "ego_heading",
                Unit::RADIAN,
                -pi,
                pi,
                ego,
                "ego heading, world frame",
            ),
            num(
                "lateral_offset",
                m,
                -10.0,
                10.0,
                ego,
                "the paper's d_veh: signed lateral displacement of the ego's left edge from the \
                 centre line; positive on its own side, negative once the body crosses into the \
                 oncoming lane",
            ),
            flag(
                "in_oncoming_lane",
                ego,
                "any part of the ego's body is in the oncoming lane",
            ),
            num(
                "goal_distance",
                m,
                0.0,
                inf,
                ego,
                "ego reference point to the goal point",
            ),
            num(
                "ego_jerk",
                Unit::new(1, -3, 0),
                -500.0,
                500.0,
                ego,
                "change of the applied acceleration per second, over the last step",
            ),
            num(
                "ego_lateral_accel",
                mps2,
                -50.0,
                50.0,
                ego,
                "lateral (centripetal) acceleration, v times the yaw rate; positive to the left",
            ),
            num(
                "ego_yaw_rate",
                Unit::new(0, -1, 1),
                -10.0,
                10.0,
                ego,
                "heading rate of the kinematic bicycle, v cos(beta) tan(delta) / L",
            ),
            num(
                "time_in_oncoming_lane",
                s,
                0.0,
                inf,
                ego,
                "how long any part of the ego's body has been in the oncoming lane so far",
            ),
            num(
                "lane_index",
                Unit::DIMENSIONLESS,
                -4.0,
                4.0,
                ego,
                "the ego's lane: 1 the kerb lane of its direction, up to the lane next to the \
                 centre line; -1 the oncoming lane next to the centre line; 0 off the road",
            ),
            num(
                "speed_over_limit",
                mps,
                0.0,
                50.0,
                ego,
                "how much faster than the road's speed limit the ego drives (0 at or below it)",
            ),
            num(
                "clearance",
                m,
                0.0,
                inf,
                agent,
                "the least distance between the ego's body and the agent's (0 when they touch)",
            ),
            num(
                "lateral_clearance",
                m,
                0.0,
                inf,
                agent,
                "the gap across the road between the two bodies (0 when one is behind the other)",
            ),
            num(
                "gap",
                m,
                0.0,
                inf,
                agent,
                "the bumper-to-bumper gap along the road (0 while alongside)",
            ),
            num(
                "ref_distance",
                m,
                0.0,
                inf,
                agent,
                "the paper's distance: from the ego's rear axle to the agent's reference point \
                 (a cyclist's rear wheel), not between the bodies",
            ),
            num(
                "ref_gap",
                m,
                -inf,
                inf,
                agent,
                "along the road from the ego's reference point to the agent's, positive while \
                 the agent's is ahead (the paper's \"behind the cyclist\" is ref_gap > 0 m)",
            ),
            num(
                "relative_speed",
                mps,
                0.0,
                100.0,
                agent,
                "the length of the difference of the two velocities",
            ),
            num(
                "ttc",
                s,
                0.0,
                inf,
                agent,
                "time to contact of the bodies if both kept their velocities (infinite: not \
                 within 10 s)",
            ),
            num("agent_speed", mps, 0.0, 60.0, agent, "the agent's speed"),
            flag(
                "ahead",
                agent,
                "the agent's body is wholly ahead of the ego's front",
            ),
            flag(
                "behind",
                agent,
                "the agent's body is wholly behind the ego's rear",
            ),
            flag(
                "alongside",
                agent,
                "neither: the bodies overlap along the road",
            ),
            flag(
                "same_direction",
                agent,
                "the agent heads with the ego's traffic (within 45 degrees)",
            ),
            flag("oncoming", agent, "the agent heads against it"),
            flag("crossing", agent, "the agent heads across the road"),
            flag(
                "on_road",
                agent,
                "some of the agent's body is on the carriageway",
            ),
            flag(
                "in_ego_lane",
                agent,
                "some of the agent's body is across the ego's lane",
            ),
            flag(
                "following",
                agent,
                "the ego follows the agent: ahead, same direction, in the ego's lane",
            ),
        ];
        // The table above is fixed and valid; a failure would be a bug caught by the tests.
        Vocabulary::new(signals)
            .unwrap_or_else(|_| Vocabulary {
                signals: Vec::new(),
                by_name: HashMap::new(),
                kinds: Vec::new(),
                groups: Vec::new(),
            })
            .with_agent_kinds(
                &["cyclist", "pedestrian", "car", "obstacle"],
                &[("vru", &["cyclist", "pedestrian"])],
            )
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

/// One step's signal values, one `f64` per vocabulary signal (bools as 0/1), and for every
/// agent a row of its agent-scope signals (same ids). NaN means "not provided"; see
/// docs/dsl.md for how the reasons treat it. The agents are in the order the program was
/// given them ([`crate::Program::with_agents`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SignalFrame {
    values: Vec<f64>,
    agents: Vec<Vec<f64>>,
}

impl SignalFrame {
    /// A frame with every signal unset (NaN) and no agent.
    pub fn new(vocabulary: &Vocabulary) -> Self {
        SignalFrame {
            values: vec![f64::NAN; vocabulary.len()],
            agents: Vec::new(),
        }
    }

    /// A frame with rows for `agents` agents, every value unset.
    pub fn with_agents(vocabulary: &Vocabulary, agents: usize) -> Self {
        SignalFrame {
            values: vec![f64::NAN; vocabulary.len()],
            agents: vec![vec![f64::NAN; vocabulary.len()]; agents],
        }
    }

    pub fn agent_count(&self) -> usize {
        self.agents.len()
    }

    /// Sets agent `agent`'s value of a signal; an agent or id outside the frame is ignored.
    pub fn set_agent(&mut self, agent: usize, id: SignalId, value: f64) {
        if let Some(v) = self
            .agents
            .get_mut(agent)
            .and_then(|row| row.get_mut(id.index()))
        {
            *v = value;
        }
    }

    /// Agent `agent`'s value, or NaN outside the frame.
    pub fn get_agent(&self, agent: usize, id: SignalId) -> f64 {
        self.agents
            .get(agent)
            .and_then(|row| row.get(id.index()))
            .copied()
            .unwrap_or(f64::NAN)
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
        for row in &mut self.agents {
            row.fill(f64::NAN);
        }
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
        let scoped = |scope: SignalScope| {
            v.signals()
                .iter()
                .filter(|s| s.scope == scope)
                .map(|s| s.name.as_str())
                .collect::<Vec<_>>()
        };
        assert_eq!(
            scoped(SignalScope::Ego),
            [
                "t",
                "ego_x",
                "ego_y",
                "ego_speed",
                "ego_accel",
                "ego_steer",
                "ego_heading",
                "lateral_offset",
                "in_oncoming_lane",
                "goal_distance",
                "ego_jerk",
                "ego_lateral_accel",
                "ego_yaw_rate",
                "time_in_oncoming_lane",
                "lane_index",
                "speed_over_limit",
            ]
        );
        assert_eq!(
            scoped(SignalScope::Agent),
            [
                "clearance",
                "lateral_clearance",
                "gap",
                "ref_distance",
                "ref_gap",
                "relative_speed",
                "ttc",
                "agent_speed",
                "ahead",
                "behind",
                "alongside",
                "same_direction",
                "oncoming",
                "crossing",
                "on_road",
                "in_ego_lane",
                "following",
            ]
        );
        let id = v.id("following").expect("present");
        assert_eq!(v.spec(id).map(|s| s.ty), Some(ValueType::Bool));
        assert_eq!(
            v.selector("cyclists"),
            Some(AgentSelector::Kinds(vec!["cyclist".into()]))
        );
        assert_eq!(
            v.selector("vru"),
            Some(AgentSelector::Kinds(vec![
                "cyclist".into(),
                "pedestrian".into()
            ]))
        );
        assert_eq!(v.selector("agents"), Some(AgentSelector::All));
        assert_eq!(v.selector("bikes"), None);
    }

    #[test]
    fn custom_vocabulary_rejects_duplicates_and_bad_ranges() {
        let s = |n: &str, min: f64, max: f64| SignalSpec {
            name: n.into(),
            ty: ValueType::Number(Unit::METRE),
            min,
            max,
            scope: SignalScope::Ego,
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
        f.set_by_name(&v, "goal_distance", 3.0).expect("known");
        assert_eq!(f.get(v.id("goal_distance").expect("known")), 3.0);
        let e = f.set_by_name(&v, "goal_distanc", 3.0).expect_err("unknown");
        assert!(e.contains("did you mean `goal_distance`"));
        let mut f = SignalFrame::with_agents(&v, 2);
        let clearance = v.id("clearance").expect("known");
        f.set_agent(1, clearance, 1.5);
        f.set_agent(7, clearance, 1.5);
        assert_eq!((f.get_agent(1, clearance), f.agent_count()), (1.5, 2));
        assert!(f.get_agent(0, clearance).is_nan());
    }
}
