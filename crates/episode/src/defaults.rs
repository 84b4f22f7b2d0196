//! The paper's experiment, embedded in the binary so that `reasonable run` and the server
//! work from any directory with no files at hand.

use crate::scenario::Scenario;
use reasonable_base::text::{Diagnostic, Source};

/// The name the embedded scenario goes by in diagnostics and summaries.
pub const SCENARIO_NAME: &str = "scenarios/cyclist_overtake.toml";

/// `scenarios/cyclist_overtake.toml`.
pub const SCENARIO_TOML: &str = include_str!("../../../scenarios/cyclist_overtake.toml");

/// The paper's three stakeholder files, `(name, text)`.
pub const STAKEHOLDERS: [(&str, &str); 3] = [
    (
        "stakeholders/policymaker.reasons",
        include_str!("../../../stakeholders/policymaker.reasons"),
    ),
    (
        "stakeholders/cyclist.reasons",
        include_str!("../../../stakeholders/cyclist.reasons"),
    ),
    (
        "stakeholders/driver.reasons",
        include_str!("../../../stakeholders/driver.reasons"),
    ),
];

/// The embedded scenario (a test keeps it valid).
pub fn scenario() -> Result<Scenario, Vec<Diagnostic>> {
    Scenario::parse(SCENARIO_NAME, SCENARIO_TOML)
}

/// The embedded stakeholder files as DSL sources.
pub fn stakeholder_sources() -> Vec<Source> {
    STAKEHOLDERS
        .iter()
        .map(|(name, text)| Source::new(*name, *text))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::decision::DecisionPolicy;
    use reasonable_dsl::{Vocabulary, compile};

    #[test]
    fn the_embedded_experiment_is_valid_and_is_the_default() {
        let scenario = scenario().expect("the embedded scenario parses");
        // The file lists the agent that a file without `[[agents]]` gets (with its size
        // written out).
        assert_eq!(scenario.agents(), Scenario::default().agents());
        let mut expected = Scenario {
            scenario: scenario.scenario.clone(),
            agents: scenario.agents.clone(),
            ..Scenario::default()
        };
        // But for the decision policy and the bends: the paper's experiment keeps the paper's
        // response (the default is `reasons`) and the paper's tracker, which does not slow
        // for bends (the default keeps to 3 m/s²).
        assert_eq!(
            expected.supervision.decision.policy,
            DecisionPolicy::Reasons
        );
        assert_eq!(scenario.supervision.decision.policy, DecisionPolicy::Paper);
        expected.supervision.decision.policy = DecisionPolicy::Paper;
        assert_eq!(expected.speed_profile.max_lateral_accel_mps2, 3.0);
        assert_eq!(scenario.speed_profile.max_lateral_accel_mps2, f64::INFINITY);
        expected.speed_profile.max_lateral_accel_mps2 = f64::INFINITY;
        // And the paper's planner, which arrives at the goal's very edges.
        assert_eq!(expected.planner.goal_heading_margin_deg, 4.0);
        assert_eq!(expected.planner.goal_margin_m, 0.25);
        expected.planner.goal_heading_margin_deg = 0.0;
        expected.planner.goal_margin_m = 0.0;
        assert_eq!(
            scenario, expected,
            "the committed scenario states the documented defaults"
        );
        let compiled = compile(&stakeholder_sources(), &Vocabulary::standard());
        assert!(!compiled.has_errors(), "{:?}", compiled.diagnostics);
        let names: Vec<_> = compiled
            .program
            .expect("compiles")
            .declarations()
            .iter()
            .map(|s| s.name.clone())
            .collect();
        assert_eq!(names, ["policymaker", "cyclist", "driver"]);
    }
}
